//! `format_csv`: columns to CSV rows, formatted exactly as polars' `write_csv` does (the shortest
//! decimal that reads back to the same double, by zmij as polars' writer does; booleans and small
//! integers as digits), with the GIL released.

use numpy::ndarray::ArrayView1;
use numpy::{PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::error::ShapeError;

/// One column, borrowed from its numpy array.
enum Col<'a> {
    F64(ArrayView1<'a, f64>),
    I8(ArrayView1<'a, i8>),
    Bool(ArrayView1<'a, bool>),
}

/// Appends `x` as polars writes a Float64 cell (zmij's shortest round-trip form, the same
/// algorithm and layout as polars' writer: `1e-7`, `0.00001`, `1e+16`, `123.0`, `NaN`, `-inf`).
fn push_f64(out: &mut Vec<u8>, buf: &mut zmij::Buffer, x: f64) {
    out.extend_from_slice(buf.format(x).as_bytes());
}

fn push_int(out: &mut Vec<u8>, v: i8) {
    let mut m = i16::from(v);
    if m < 0 {
        out.push(b'-');
        m = -m;
    }
    let mut digits = [0u8; 3];
    let mut len = 0;
    loop {
        digits[len] = b'0' + (m % 10) as u8;
        len += 1;
        m /= 10;
        if m == 0 || len == digits.len() {
            break;
        }
    }
    out.extend(digits[..len].iter().rev());
}

fn format_rows(cols: &[Col<'_>], rows: std::ops::Range<usize>, out: &mut Vec<u8>) {
    let mut buf = zmij::Buffer::new();
    for i in rows {
        for (j, c) in cols.iter().enumerate() {
            if j > 0 {
                out.push(b',');
            }
            match c {
                Col::F64(a) => push_f64(out, &mut buf, a.get(i).copied().unwrap_or(f64::NAN)),
                Col::I8(a) => push_int(out, a.get(i).copied().unwrap_or(0)),
                Col::Bool(a) => out.push(if a.get(i).copied().unwrap_or(false) {
                    b'1'
                } else {
                    b'0'
                }),
            }
        }
        out.push(b'\n');
    }
}

/// The columns' numpy arrays, borrowed read-only, and their common length.
struct Columns<'py> {
    f64s: Vec<PyReadonlyArray1<'py, f64>>,
    i8s: Vec<PyReadonlyArray1<'py, i8>>,
    bools: Vec<PyReadonlyArray1<'py, bool>>,
    kinds: Vec<(u8, usize)>,
    n: usize,
}

impl<'py> Columns<'py> {
    fn new(columns: &[Bound<'py, PyAny>]) -> PyResult<Self> {
        let mut c = Columns {
            f64s: Vec::new(),
            i8s: Vec::new(),
            bools: Vec::new(),
            kinds: Vec::with_capacity(columns.len()),
            n: 0,
        };
        for (j, col) in columns.iter().enumerate() {
            let len = if let Ok(a) = col.extract::<PyReadonlyArray1<'py, f64>>() {
                c.kinds.push((0, c.f64s.len()));
                let len = a.len();
                c.f64s.push(a);
                len
            } else if let Ok(a) = col.extract::<PyReadonlyArray1<'py, i8>>() {
                c.kinds.push((1, c.i8s.len()));
                let len = a.len();
                c.i8s.push(a);
                len
            } else if let Ok(a) = col.extract::<PyReadonlyArray1<'py, bool>>() {
                c.kinds.push((2, c.bools.len()));
                let len = a.len();
                c.bools.push(a);
                len
            } else {
                return Err(ShapeError::new_err(format!(
                    "column {j}: expected a 1-D float64, int8 or bool array"
                )));
            };
            if j > 0 && len != c.n {
                return Err(ShapeError::new_err(format!(
                    "column {j} has {len} rows, the first has {}",
                    c.n
                )));
            }
            c.n = len;
        }
        Ok(c)
    }

    fn views(&self) -> Vec<Col<'_>> {
        self.kinds
            .iter()
            .map(|&(kind, k)| match kind {
                0 => Col::F64(self.f64s[k].as_array()),
                1 => Col::I8(self.i8s[k].as_array()),
                _ => Col::Bool(self.bools[k].as_array()),
            })
            .collect()
    }
}

/// CSV rows (no header) of equal-length 1-D columns: float64 as polars' ``write_csv`` writes
/// them (the shortest form that reads back to the same double), int8 and bool as digits.
///
/// Parameters
/// ----------
/// columns : list of ndarray
///     1-D float64, int8 or bool arrays of one length (strided views are fine).
///
/// Returns
/// -------
/// bytes
///     The rows, each ended by ``\n``.
#[pyfunction]
pub fn format_csv<'py>(
    py: Python<'py>,
    columns: Vec<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyBytes>> {
    let c = Columns::new(&columns)?;
    let cols = c.views();
    let n = c.n;
    let rows = py.detach(|| {
        let mut out = Vec::with_capacity(n * (cols.len() * 20 + 1));
        format_rows(&cols, 0..n, &mut out);
        out
    });
    Ok(PyBytes::new(py, &rows))
}

/// Rows formatted per piece written by [`write_csv`] (about 1 MB: the piece is still in the cache
/// when the kernel copies it).
const WRITE_ROWS: usize = 4096;

/// Write the CSV rows of :func:`format_csv` straight to an open file descriptor, piece by piece,
/// with the GIL released (no bytes object of the whole block).
///
/// Parameters
/// ----------
/// fd : int
///     A file descriptor open for writing (flush any Python buffer in front of it first).
/// columns : list of ndarray
///     As for :func:`format_csv`.
///
/// Returns
/// -------
/// int
///     Bytes written.
#[pyfunction]
pub fn write_csv<'py>(
    py: Python<'py>,
    fd: i32,
    columns: Vec<Bound<'py, PyAny>>,
) -> PyResult<usize> {
    use std::io::Write;
    use std::os::fd::FromRawFd;
    let c = Columns::new(&columns)?;
    let cols = c.views();
    let n = c.n;
    py.detach(|| -> std::io::Result<usize> {
        // SAFETY: the caller owns `fd` and keeps it open for this call; ManuallyDrop never
        // closes it.
        let mut file = std::mem::ManuallyDrop::new(unsafe { std::fs::File::from_raw_fd(fd) });
        let mut out = Vec::with_capacity(WRITE_ROWS * (cols.len() * 24 + 1));
        let mut written = 0;
        let mut start = 0;
        while start < n {
            let end = n.min(start + WRITE_ROWS);
            out.clear();
            format_rows(&cols, start..end, &mut out);
            file.write_all(&out)?;
            written += out.len();
            start = end;
        }
        Ok(written)
    })
    // (std's io::Error becomes its OSError subclass: BrokenPipeError for a closed pipe)
    .map_err(PyErr::from)
}

/// Whether every line of a CSV file has `want` separators: the first newline-ended line (the
/// header) is not checked, a line that is empty (but for a `\r`) is skipped, and a last line
/// without a line end is checked whatever its length.
///
/// Parameters
/// ----------
/// path : str
///     The file.
/// want : int
///     Separators per line (the header's fields less one).
/// separator : int
///     The separator byte (``ord(",")`` by default; ``;`` and tab for other exports).
///
/// Returns
/// -------
/// int or None
///     The 1-based number of the first line that has another count, or None.
#[pyfunction]
#[pyo3(signature = (path, want, separator = 44))] // b','
pub fn csv_bad_field_count(
    py: Python<'_>,
    path: std::path::PathBuf,
    want: u64,
    separator: u8,
) -> PyResult<Option<u64>> {
    use std::io::Read;
    py.detach(|| -> std::io::Result<Option<u64>> {
        let mut f = std::fs::File::open(&path)?;
        let mut buf = vec![0u8; 1 << 22];
        let mut counter = FieldCounter::new(want, separator);
        loop {
            let got = f.read(&mut buf)?;
            if got == 0 {
                break;
            }
            if let Some(line) = counter.feed(buf.get(..got).unwrap_or(&[])) {
                return Ok(Some(line));
            }
        }
        Ok(counter.finish())
    })
    .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", path.display())))
}

/// The state of [`csv_bad_field_count`] between the pieces of a file.
struct FieldCounter {
    want: u64,
    /// The separator byte.
    sep: u8,
    /// The current line (1-based), its separators so far, its length so far, its last byte.
    line: u64,
    commas: u64,
    len: u64,
    last: u8,
}

impl FieldCounter {
    fn new(want: u64, sep: u8) -> Self {
        Self {
            want,
            sep,
            line: 1,
            commas: 0,
            len: 0,
            last: 0,
        }
    }

    /// A line end: the line's verdict (its number if its count is wrong), then the next line.
    fn end_line(&mut self) -> Option<u64> {
        let stripped = self.len - u64::from(self.last == b'\r');
        if self.line > 1 && stripped > 0 && self.commas != self.want {
            return Some(self.line);
        }
        self.line += 1;
        self.commas = 0;
        self.len = 0;
        self.last = b'\n';
        None
    }

    /// The next bytes of the file: line ends found by memchr, the separators of each line counted
    /// (a loop the compiler vectorizes).
    fn feed(&mut self, data: &[u8]) -> Option<u64> {
        let mut start = 0;
        for nl in memchr::memchr_iter(b'\n', data) {
            let part = data.get(start..nl).unwrap_or(&[]);
            self.add(part);
            if let Some(line) = self.end_line() {
                return Some(line);
            }
            start = nl + 1;
        }
        self.add(data.get(start..).unwrap_or(&[]));
        None
    }

    /// Bytes of the current line (no line end among them).
    fn add(&mut self, part: &[u8]) {
        if let Some(&c) = part.last() {
            self.last = c;
        }
        let sep = self.sep;
        self.commas += part.iter().map(|&c| u64::from(c == sep)).sum::<u64>();
        self.len += part.len() as u64;
    }

    /// The end of the file: a last line without a line end is checked whatever its length.
    fn finish(&self) -> Option<u64> {
        (self.len > 0 && self.commas != self.want).then_some(self.line)
    }
}

#[cfg(test)]
mod tests {
    use super::FieldCounter;

    /// The byte-by-byte rule the bit masks must follow.
    fn reference(data: &[u8], want: u64, sep: u8) -> Option<u64> {
        let (mut line, mut commas, mut len, mut last) = (1u64, 0u64, 0u64, 0u8);
        for &c in data {
            if c == b'\n' {
                let stripped = len - u64::from(last == b'\r');
                if line > 1 && stripped > 0 && commas != want {
                    return Some(line);
                }
                line += 1;
                commas = 0;
                len = 0;
                last = c;
            } else {
                commas += u64::from(c == sep);
                len += 1;
                last = c;
            }
        }
        (len > 0 && commas != want).then_some(line)
    }

    #[test]
    fn masks_agree_with_the_byte_rule() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        for trial in 0..3000 {
            let n = (trial % 300) + 1;
            let mut data = Vec::with_capacity(n);
            for _ in 0..n {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                data.push([b'1', b',', b'\n', b'\r', b';', b',', b'\t', b';'][(seed % 8) as usize]);
            }
            for sep in [b',', b';', b'\t'] {
                for split in [n / 3, n / 2, n] {
                    let mut c = FieldCounter::new(2, sep);
                    let (a, b) = data.split_at(split);
                    let got = c.feed(a).or_else(|| c.feed(b)).or_else(|| c.finish());
                    assert_eq!(
                        got,
                        reference(&data, 2, sep),
                        "{:?}",
                        String::from_utf8_lossy(&data)
                    );
                }
            }
        }
    }
}
