"""Estimates out: CSV in blocks (polars) or OpenSim ``.sto``, in a file renamed on success.

:class:`AtomicOutput` opens ``.NAME.partial`` beside the target and renames it over the target only
when the whole run succeeded; on an error the partial file is removed, so a failed run leaves
nothing half-written. ``-`` writes to standard output instead.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from orthosis.errors import ConfigError

__all__ = ["AtomicOutput", "BlockWriter", "check_out", "format_block"]

#: Rows of a ``.sto`` formatted at a time (its cells are Python strings: a few MB).
_STO_CHUNK_ROWS = 8_192
#: The dtypes :func:`orthosis._core.format_csv` writes itself (others go through polars).
_NATIVE = (np.dtype(np.float64), np.dtype(np.int8), np.dtype(np.bool_))


def format_block(columns: dict[str, NDArray[Any]], *, header: bool) -> bytes:
    """Return one block of CSV exactly as polars' ``write_csv`` writes it (booleans as 0/1).

    Float64, int8 and bool columns (the estimates and their flags) are formatted by the core's
    ``format_csv`` (the same shortest round-trip digits as polars, with the GIL released, strided
    views without a copy); a block with another dtype goes through polars.

    Parameters
    ----------
    columns : dict of str to ndarray
        Column name to equal-length 1-D values.
    header : bool
        Start with the header line.

    Returns
    -------
    bytes
        The block's lines.
    """
    if _native(columns):
        from orthosis._core import format_csv

        rows = format_csv([np.asarray(v) for v in columns.values()])
        return (",".join(columns).encode() + b"\n" + rows) if header else rows
    import io

    import polars as pl

    buf = io.BytesIO()
    pl.DataFrame(
        {k: (v.astype(np.int8) if v.dtype == np.bool_ else v) for k, v in columns.items()}
    ).write_csv(buf, include_header=header)
    return buf.getvalue()


def _native(columns: dict[str, NDArray[Any]]) -> bool:
    """Tell whether the core formats these columns (dtypes and header names) as polars would."""
    return all(np.asarray(v).dtype in _NATIVE for v in columns.values()) and all(
        _plain(k) for k in columns
    )


def _plain(name: str) -> bool:
    """Tell whether polars writes this header name unquoted."""
    return bool(name) and not any(c in name for c in ',"\r\n') and name.strip() == name


def check_out(target: Path | str, *inputs: Path) -> None:
    """Refuse an output path before any work: a directory, an unwritable place, an input file.

    Parameters
    ----------
    target : pathlib.Path or str
        The ``--out`` path (``-``, standard output, is always fine).
    *inputs : pathlib.Path
        The files the run reads: writing over one would destroy the recording.
    """
    if str(target) == "-":
        return
    path = Path(target)
    if path.is_dir():
        raise ConfigError(
            f"--out {target}: is a directory; give a file name (for example {path / 'est.csv'})"
        )
    for source in inputs:
        if path.exists() and os.path.samefile(path, source):
            raise ConfigError(
                f"--out {target}: is the input file; writing it would overwrite the recording: "
                "give another name"
            )
    parent = path.absolute().parent
    while not parent.exists():  # AtomicOutput creates the missing folders
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"--out {target}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {target}: cannot write in {parent} (permission denied)")


class AtomicOutput:
    """A binary output file that appears only when complete (``-``: standard output).

    Parameters
    ----------
    target : pathlib.Path or str
        The file, or ``"-"``.
    """

    def __init__(self, target: Path | str) -> None:
        self.stdout = str(target) == "-"
        self.target = Path(target)
        self.partial = self.target.with_name(f".{self.target.name}.partial")
        self.fh: IO[bytes] | None = None

    def __enter__(self) -> IO[bytes]:
        if self.stdout:
            return sys.stdout.buffer
        check_out(self.target)
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
            self.fh = self.partial.open("wb")
        except OSError as exc:
            raise ConfigError(f"--out {self.target}: cannot write it: {exc.strerror}") from None
        return self.fh

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.stdout:
            sys.stdout.buffer.flush()
            return
        assert self.fh is not None
        try:
            self.fh.close()
            if kind is None:
                try:
                    os.replace(self.partial, self.target)
                except OSError as exc:
                    raise ConfigError(
                        f"--out {self.target}: cannot write it: {exc.strerror}"
                    ) from None
        finally:
            self.partial.unlink(missing_ok=True)


class BlockWriter:
    """Write equal-length columns block by block as CSV (or an OpenSim ``.sto``).

    Parameters
    ----------
    fh : binary file
        Where to write.
    sto : bool
        Write OpenSim's storage format (a header up to ``endheader``, tab-separated), whose row
        count goes into the header: the rows go to an anonymous temporary file beside ``fh``
        (removed by the system however the run ends) as they come, and :meth:`close` writes the
        header with the count and copies them after it, so memory does not grow with the rows.
    name : str
        The ``.sto`` header's first line.
    """

    def __init__(self, fh: IO[bytes], *, sto: bool = False, name: str = "orthosis") -> None:
        self.fh = fh
        self.sto = sto
        self.name = name
        self.header = True
        self._sto_rows: IO[bytes] | None = None
        self._sto_names: list[str] | None = None
        self._sto_count = 0

    def write(self, columns: dict[str, NDArray[Any]]) -> None:
        """Write one block.

        Parameters
        ----------
        columns : dict of str to ndarray
            Column name to values; booleans are written as 0/1, floats in their shortest form that
            reads back to the same double.
        """
        if self.sto:
            self._write_sto(columns)
            return
        fd = self._fd()
        if fd is not None and _native(columns):
            from orthosis._core import write_csv

            if self.header:
                self.fh.write(",".join(columns).encode() + b"\n")
            self.fh.flush()
            write_csv(fd, [np.asarray(v) for v in columns.values()])
        else:
            self.fh.write(format_block(columns, header=self.header))
        self.header = False

    def _fd(self) -> int | None:
        """Return the file descriptor under ``fh`` (the core writes to it directly), or None."""
        if not hasattr(self, "_fileno"):
            try:
                self._fileno: int | None = self.fh.fileno()
            except (AttributeError, OSError, ValueError):
                self._fileno = None
        return self._fileno

    def _write_sto(self, columns: dict[str, NDArray[Any]]) -> None:
        from orthosis.io.opensim import sto_rows

        if self._sto_rows is None:
            name = getattr(self.fh, "name", None)
            where = os.path.dirname(os.path.abspath(name)) if isinstance(name, str) else None
            self._sto_rows = tempfile.TemporaryFile(dir=where)
            self._sto_names = list(columns)
        n = len(next(iter(columns.values()))) if columns else 0
        for a in range(0, n, _STO_CHUNK_ROWS):  # formatted a slice at a time (Python strings)
            chunk = {k: v[a : a + _STO_CHUNK_ROWS] for k, v in columns.items()}
            self._sto_rows.write(sto_rows(chunk))
        self._sto_count += n

    def close(self) -> None:
        """Finish the file (the ``.sto`` header, then its rows)."""
        if not self.sto:
            return
        from orthosis.io.opensim import sto_header

        self.fh.write(sto_header(self._sto_names or [], self._sto_count, name=self.name))
        if self._sto_rows is not None:
            rows, self._sto_rows = self._sto_rows, None
            with rows:
                rows.seek(0)
                shutil.copyfileobj(rows, self.fh, 1 << 20)
