"""Estimates out: CSV in blocks (polars) or OpenSim ``.sto``, in a file renamed on success.

:class:`AtomicOutput` opens ``.NAME.partial`` beside the target and renames it over the target only
when the whole run succeeded; on an error the partial file is removed, so a failed run leaves
nothing half-written. ``-`` writes to standard output instead.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["AtomicOutput", "BlockWriter"]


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
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.fh = self.partial.open("wb")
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
        self.fh.close()
        if kind is None:
            os.replace(self.partial, self.target)
        else:
            self.partial.unlink(missing_ok=True)


class BlockWriter:
    """Write equal-length columns block by block as CSV (or an OpenSim ``.sto``).

    Parameters
    ----------
    fh : binary file
        Where to write.
    sto : bool
        Write OpenSim's storage format (a header up to ``endheader``, tab-separated), whose row
        count goes into the header; the rows are then buffered (``.sto`` files are small).
    name : str
        The ``.sto`` header's first line.
    """

    def __init__(self, fh: IO[bytes], *, sto: bool = False, name: str = "orthosis") -> None:
        self.fh = fh
        self.sto = sto
        self.name = name
        self.header = True
        self._sto_blocks: list[dict[str, NDArray[Any]]] = []

    def write(self, columns: dict[str, NDArray[Any]]) -> None:
        """Write one block.

        Parameters
        ----------
        columns : dict of str to ndarray
            Column name to values; booleans are written as 0/1, floats in their shortest form that
            reads back to the same double.
        """
        if self.sto:
            self._sto_blocks.append(columns)
            return
        import polars as pl

        df = pl.DataFrame(
            {k: (v.astype(np.int8) if v.dtype == np.bool_ else v) for k, v in columns.items()}
        )
        df.write_csv(self.fh, include_header=self.header)
        self.header = False

    def close(self) -> None:
        """Finish the file (the ``.sto`` header and rows)."""
        if not self.sto:
            return
        from orthosis.io.opensim import write_sto

        cols: dict[str, NDArray[Any]] = {}
        for block in self._sto_blocks:
            for k, v in block.items():
                cols[k] = np.concatenate((cols[k], v)) if k in cols else v
        write_sto(self.fh, cols, name=self.name)
