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

fn format_rows(cols: &[Col<'_>], n: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(n * (cols.len() * 20 + 1));
    let mut buf = zmij::Buffer::new();
    for i in 0..n {
        for (j, c) in cols.iter().enumerate() {
            if j > 0 {
                out.push(b',');
            }
            match c {
                Col::F64(a) => push_f64(&mut out, &mut buf, a.get(i).copied().unwrap_or(f64::NAN)),
                Col::I8(a) => push_int(&mut out, a.get(i).copied().unwrap_or(0)),
                Col::Bool(a) => out.push(if a.get(i).copied().unwrap_or(false) {
                    b'1'
                } else {
                    b'0'
                }),
            }
        }
        out.push(b'\n');
    }
    out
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
    let mut f64s: Vec<PyReadonlyArray1<'py, f64>> = Vec::new();
    let mut i8s: Vec<PyReadonlyArray1<'py, i8>> = Vec::new();
    let mut bools: Vec<PyReadonlyArray1<'py, bool>> = Vec::new();
    let mut kinds: Vec<(u8, usize)> = Vec::with_capacity(columns.len());
    let mut n: Option<usize> = None;
    for (j, c) in columns.iter().enumerate() {
        let len = if let Ok(a) = c.extract::<PyReadonlyArray1<'py, f64>>() {
            kinds.push((0, f64s.len()));
            let len = a.len();
            f64s.push(a);
            len
        } else if let Ok(a) = c.extract::<PyReadonlyArray1<'py, i8>>() {
            kinds.push((1, i8s.len()));
            let len = a.len();
            i8s.push(a);
            len
        } else if let Ok(a) = c.extract::<PyReadonlyArray1<'py, bool>>() {
            kinds.push((2, bools.len()));
            let len = a.len();
            bools.push(a);
            len
        } else {
            return Err(ShapeError::new_err(format!(
                "column {j}: expected a 1-D float64, int8 or bool array"
            )));
        };
        if n.is_some_and(|m| m != len) {
            return Err(ShapeError::new_err(format!(
                "column {j} has {len} rows, the first has {}",
                n.unwrap_or(0)
            )));
        }
        n = Some(len);
    }
    let n = n.unwrap_or(0);
    let mut cols: Vec<Col<'_>> = Vec::with_capacity(kinds.len());
    for &(kind, k) in &kinds {
        cols.push(match kind {
            0 => Col::F64(f64s[k].as_array()),
            1 => Col::I8(i8s[k].as_array()),
            _ => Col::Bool(bools[k].as_array()),
        });
    }
    let rows = py.detach(|| format_rows(&cols, n));
    Ok(PyBytes::new(py, &rows))
}

/// Whether every line of a CSV file has `want` commas: the first newline-ended line (the header)
/// is not checked, a line that is empty (but for a `\r`) is skipped, and a last line without a
/// line end is checked whatever its length.
///
/// Parameters
/// ----------
/// path : str
///     The file.
/// want : int
///     Commas per line (the header's fields less one).
///
/// Returns
/// -------
/// int or None
///     The 1-based number of the first line that has another count, or None.
#[pyfunction]
pub fn csv_bad_field_count(
    py: Python<'_>,
    path: std::path::PathBuf,
    want: u64,
) -> PyResult<Option<u64>> {
    use std::io::Read;
    py.detach(|| -> std::io::Result<Option<u64>> {
        let mut f = std::fs::File::open(&path)?;
        let mut buf = vec![0u8; 1 << 22];
        let mut line: u64 = 1;
        let mut commas: u64 = 0;
        let mut len: u64 = 0;
        let mut last: u8 = 0;
        loop {
            let got = f.read(&mut buf)?;
            if got == 0 {
                break;
            }
            for &c in buf.get(..got).unwrap_or(&[]) {
                if c == b'\n' {
                    let stripped = len - u64::from(last == b'\r');
                    if line > 1 && stripped > 0 && commas != want {
                        return Ok(Some(line));
                    }
                    line += 1;
                    commas = 0;
                    len = 0;
                    last = c;
                } else {
                    commas += u64::from(c == b',');
                    len += 1;
                    last = c;
                }
            }
        }
        Ok((len > 0 && commas != want).then_some(line))
    })
    .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", path.display())))
}
