"""File readers: each yields :class:`Block` s of named float64 columns, in file order.

CSV is read in blocks with polars (chosen by measurement: ``make bench`` compares it with a plain
read; pyarrow's streaming reader parsed this project's files 3-4 times slower on this machine):
:data:`CHUNK_BYTES` of whole lines at a time, parsed by ``polars.read_csv`` and cut into blocks of
exactly ``block_rows`` rows;
OpenSim ``.mot``/``.sto`` and C3D files are read whole (they are small: a C3D file holds minutes,
not hours). A header's names are stripped of spaces and of a UTF-8 byte-order mark.

Spreadsheet exports
    The separator is the one of ``,``, ``;`` and tab that the header line holds most often (a
    comma on a tie or a one-column header). With ``;`` or tab, a comma in the first 64 KB of data
    means decimal commas (``1,5``), read as such; with ``,`` a row of more fields than the header
    and no ``.`` is reported as decimal commas (save with ``;`` as the separator). A header that
    is not UTF-8 is read as Windows-1252 (Latin-1's superset: ``°``, ``ä`` from older exports);
    the data rows are numbers. A file with NUL bytes (or an ``.xlsx`` workbook) is not text.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from orthosis.errors import ConfigError, LogError, ShapeError

__all__ = ["BLOCK_ROWS", "Block", "Source", "csv_source", "open_source"]

#: Rows per block of the streaming readers.
BLOCK_ROWS = 1 << 17
#: Bytes of whole lines the CSV reader parses at once (polars, on all cores), then cut into blocks:
#: memory stays bounded (polars' own streaming reader buffered most of a large file ahead).
CHUNK_BYTES = 1 << 24


@dataclass(frozen=True)
class Block:
    """Consecutive rows of a file.

    Attributes
    ----------
    columns : dict of str to ndarray
        Column name (the file's, stripped) to float64 values; empty cells are NaN.
    first_line : int
        The file line (1-based) of the block's first row, for messages.
    """

    columns: dict[str, NDArray[np.float64]]
    first_line: int

    @property
    def rows(self) -> int:
        """Number of rows."""
        return len(next(iter(self.columns.values()))) if self.columns else 0


@dataclass(frozen=True)
class Source:
    """A readable recording.

    Attributes
    ----------
    path : pathlib.Path
        The file.
    names : tuple of str
        Its column names.
    blocks : iterator of Block
        Its rows.
    line_word : str
        What a position is called in messages (``line`` for text files, ``row`` otherwise).
    metadata : dict
        Format-specific facts (OpenSim's ``inDegrees``, the C3D rates, ...).
    """

    path: Path
    names: tuple[str, ...]
    blocks: Iterator[Block]
    line_word: str = "line"
    metadata: dict[str, object] | None = None


#: The separators a header is searched for, the first winning a tie.
SEPARATORS = (",", ";", "\t")
#: Bytes of data after the header searched for a decimal comma.
DECIMAL_SAMPLE_BYTES = 1 << 16


@dataclass(frozen=True)
class Dialect:
    """How a CSV file is written (see the module docstring).

    Attributes
    ----------
    separator : str
        ``,``, ``;`` or a tab.
    decimal_comma : bool
        Numbers are written ``1,5``.
    encoding : str
        The header's encoding (``utf-8-sig`` or ``cp1252``).
    """

    separator: str = ","
    decimal_comma: bool = False
    encoding: str = "utf-8-sig"

    def describe(self) -> str:
        """Return the separator as a message shows it."""
        return "tab" if self.separator == "\t" else repr(self.separator)


def _header(path: Path) -> tuple[list[str], Dialect]:
    try:
        with Path(path).open("rb") as fh:
            raw = fh.readline()
            sample = fh.read(DECIMAL_SAMPLE_BYTES)
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from exc
    if raw.startswith(b"PK\x03\x04"):
        raise ShapeError(
            f"{path}: not a text (CSV) file: it looks like an Excel workbook (.xlsx); save it as "
            "CSV"
        )
    if b"\x00" in raw or b"\x00" in sample:
        raise ShapeError(f"{path}: not a text (CSV) file: it holds NUL bytes")
    encoding = "utf-8-sig"
    try:
        line = raw.decode(encoding)
    except UnicodeDecodeError:
        encoding = "cp1252"
        try:
            line = raw.decode(encoding)
        except UnicodeDecodeError:
            encoding = "latin-1"
            line = raw.decode(encoding)
    line = line.rstrip("\r\n")
    counts = [line.count(sep) for sep in SEPARATORS]
    separator = SEPARATORS[counts.index(max(counts))] if max(counts) else ","
    decimal_comma = separator != "," and b"," in sample
    names = [h.strip() for h in next(csv.reader([line], delimiter=separator), [])]
    if not names or names == [""]:
        raise ShapeError(f"{path}: expected a header row and at least one data row")
    if len(set(names)) != len(names):
        raise ShapeError(f"{path}: duplicate column names in the header")
    return names, Dialect(separator, decimal_comma, encoding)


def _check_tail(path: Path, separator: str = ",") -> None:
    """Refuse a file whose last line has no line end and an empty last cell (cut mid-write)."""
    with Path(path).open("rb") as fh:
        fh.seek(0, io.SEEK_END)
        size = fh.tell()
        fh.seek(max(0, size - 4096))
        tail = fh.read()
    if tail and not tail.endswith((b"\n", b"\r")):
        last = tail.rsplit(b"\n", 1)[-1]
        if last.rstrip(b"\r\n ").endswith(separator.encode()) or not last.strip():
            with Path(path).open("rb") as fh:
                line = sum(chunk.count(b"\n") for chunk in iter(lambda: fh.read(1 << 20), b"")) + 1
            raise ShapeError(
                f"{path}:{line}: the last line has no line end and an empty last cell: the file "
                "looks truncated"
            )


def _check_field_counts(path: Path, names: list[str], dialect: Dialect) -> Callable[[], None]:
    """Every non-blank line has as many fields as the header (polars pads a short row with nulls).

    The core counts the separators per line (one pass over the file, without the GIL) in a thread
    while the caller goes on (importing polars: the pass is then off the critical path); the
    returned function waits for the verdict and raises on a mismatch, located exactly by the csv
    module.
    """
    import threading

    from orthosis._core import csv_bad_field_count

    verdict: list[BaseException | int | None] = []

    def count() -> None:
        try:
            verdict.append(csv_bad_field_count(path, len(names) - 1, ord(dialect.separator)))
        except BaseException as exc:  # handed to the caller
            verdict.append(exc)

    worker = threading.Thread(target=count, name="orthosis-field-count", daemon=True)
    worker.start()

    def wait() -> None:
        worker.join()
        result = verdict[0]
        if isinstance(result, BaseException):
            raise result
        if result is not None:
            raise _locate_bad_cell(path, names, dialect)

    return wait


_DECIMAL_COMMA_HINT = (
    "the numbers look like they have decimal commas: save the file with ';' as the separator "
    "(read with decimal commas) or with '.' as the decimal mark"
)


def _locate_bad_cell(path: Path, names: list[str], dialect: Dialect | None = None) -> ShapeError:
    """Find the first malformed row or cell (the slow path, taken only after polars failed)."""
    d = dialect or Dialect()
    with Path(path).open(encoding=d.encoding, errors="replace", newline="") as fh:
        reader = csv.reader(fh, delimiter=d.separator)
        next(reader, None)
        for i, row in enumerate(reader, start=2):
            if not row or (len(row) == 1 and not row[0].strip()):
                continue
            if len(row) != len(names):
                msg = f"{path}:{i}: {len(row)} fields, the header has {len(names)}"
                if d.separator != ",":
                    msg += f" (separated by {d.describe()}, found in the header)"
                elif len(row) > len(names) and not any("." in c for c in row):
                    msg += f": {_DECIMAL_COMMA_HINT}"
                return ShapeError(msg)
            for j, cell in enumerate(row):
                text = cell.strip()
                if text:
                    try:
                        float(text.replace(",", ".") if d.decimal_comma else text)
                    except ValueError:
                        hint = ""
                        if not d.decimal_comma and re.fullmatch(r"[+-]?\d*,\d+", text):
                            hint = f": {_DECIMAL_COMMA_HINT}"
                        return ShapeError(
                            f"{path}:{i}: column {names[j]!r}: not a number: {cell!r}{hint}"
                        )
    return ShapeError(f"{path}: cannot parse the file as CSV")


def csv_source(path: Path, *, block_rows: int = BLOCK_ROWS) -> Source:
    """Open a CSV file with a header row.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    block_rows : int
        Rows per block.

    Returns
    -------
    Source
        Its blocks, read on demand.
    """
    path = Path(path)
    names, dialect = _header(path)
    _check_tail(path, dialect.separator)
    fields_checked = _check_field_counts(path, names, dialect)
    import polars as pl

    fields_checked()

    schema = {n: pl.Float64 for n in names}

    def parse(data: bytes) -> dict[str, NDArray[np.float64]]:
        df = pl.read_csv(
            data,
            has_header=False,
            schema=schema,
            encoding="utf8-lossy",
            separator=dialect.separator,
            decimal_comma=dialect.decimal_comma,
        )
        return {n: df.get_column(n).to_numpy().astype(np.float64, copy=False) for n in names}

    def chunks() -> Iterator[dict[str, NDArray[np.float64]]]:
        """Yield the rows after the header, parsed CHUNK_BYTES of whole lines at a time."""
        with path.open("rb") as fh:
            fh.readline()  # the header (read by _header)
            while data := fh.read(CHUNK_BYTES):
                while True:
                    cut = data.rfind(b"\n") + 1
                    # A cut inside a quoted field would split one row in two: cut earlier.
                    while cut > 0 and data.find(b'"', 0, cut) >= 0 and data.count(b'"', 0, cut) % 2:
                        cut = data.rfind(b"\n", 0, cut - 1) + 1
                    if cut > 0:
                        break
                    more = fh.read(CHUNK_BYTES)
                    if not more:
                        cut = len(data)  # the last line, without a line end
                        break
                    data += more
                if cut < len(data):
                    fh.seek(cut - len(data), io.SEEK_CUR)  # the next chunk starts at a line
                    data = data[:cut]
                if not data.isspace():
                    cols = parse(data)
                    if len(cols[names[0]]):
                        yield cols

    def blocks() -> Iterator[Block]:
        line = 2
        rest: dict[str, NDArray[np.float64]] | None = None
        try:
            for cols in chunks():
                if rest is not None:
                    cols = {n: np.concatenate((rest[n], cols[n])) for n in names}
                    rest = None
                rows = len(cols[names[0]])
                start = 0
                while rows - start >= block_rows:
                    yield Block({n: v[start : start + block_rows] for n, v in cols.items()}, line)
                    line += block_rows
                    start += block_rows
                if start < rows:
                    rest = {n: v[start:] for n, v in cols.items()}
            if rest is not None:
                yield Block(rest, line)
        except pl.exceptions.PolarsError:
            raise _locate_bad_cell(path, names, dialect) from None

    return Source(path, tuple(names), blocks())


def _read_opensim(path: Path) -> Source:
    """Read an OpenSim storage file: header lines up to ``endheader``, then a tab table."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from exc
    lines = text.splitlines()
    meta: dict[str, object] = {}
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    except StopIteration:
        raise ShapeError(f"{path}: no 'endheader' line: not an OpenSim .mot/.sto file") from None
    for ln in lines[:end]:
        key, sep, value = ln.partition("=")
        if sep:
            meta[key.strip()] = value.strip()
    if end + 1 >= len(lines):
        raise ShapeError(f"{path}: no column labels after 'endheader'")
    names = [n.strip() for n in lines[end + 1].split("\t" if "\t" in lines[end + 1] else None)]
    rows = []
    for i, ln in enumerate(lines[end + 2 :], start=end + 3):
        if not ln.strip():
            continue
        cells = ln.split("\t" if "\t" in ln else None)
        if len(cells) != len(names):
            raise ShapeError(f"{path}:{i}: {len(cells)} fields, the labels line has {len(names)}")
        try:
            rows.append([float(c) if c.strip() else math.nan for c in cells])
        except ValueError:
            raise ShapeError(f"{path}:{i}: not a number in {cells!r}") from None
    if not rows:
        raise ShapeError(f"{path}: no data rows")
    data = np.asarray(rows, dtype=np.float64)
    cols = {n: data[:, j].copy() for j, n in enumerate(names)}
    return Source(path, tuple(names), iter([Block(cols, end + 3)]), metadata=meta)


def open_source(path: Path) -> Source:
    """Open a recording by its extension: ``.csv`` (or any text), ``.mot``/``.sto``, ``.c3d``.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    Source
        Its blocks.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.exists():
        raise ConfigError(f"cannot read {path}: No such file or directory")
    if suffix in (".mot", ".sto"):
        from orthosis.io.opensim import opensim_to_ours

        return opensim_to_ours(_read_opensim(path))
    if suffix == ".c3d":
        from orthosis.io.c3d import read_c3d

        return read_c3d(path)
    if suffix in (".blf", ".asc", ".trc") or path.name.endswith((".log",)):
        raise LogError(f"{path}: a CAN log is estimated through the node core (orthosis.io.canlog)")
    return csv_source(path)
