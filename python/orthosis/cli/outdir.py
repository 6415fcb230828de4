"""An output directory that holds a run's files only once the run has succeeded.

``with staged_output(out) as staging:`` checks that `out` can become a writable directory, and the
run writes its files into `staging`, a hidden directory beside or inside `out` on the same file
system. On success the files move into `out` (each with an atomic ``os.replace``; `out` and its
missing parents are created only then); on an error or Ctrl-C the staging directory is removed.
So an interrupted or failed run leaves no empty, half-written or half-replaced output behind, and
never touches what was in `out` before.
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from orthosis.cli.app import UsageError

__all__ = ["check_out_dir", "staged_output"]


def _existing_ancestor(path: Path) -> Path:
    parent = path.absolute()
    while not parent.exists():
        parent = parent.parent
    return parent


def check_out_dir(out: Path) -> None:
    """Fail before any work if `out` cannot become a directory we can write (nothing is created).

    Raises
    ------
    UsageError
        `out` is a file, or its nearest existing ancestor is not writable.
    """
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    parent = _existing_ancestor(out)
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: {parent} is not writable")


@contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """Give a staging directory whose files land in `out` only if the block succeeds.

    Parameters
    ----------
    out : pathlib.Path
        The output directory (it may exist, with files of its own, or not).

    Yields
    ------
    pathlib.Path
        The staging directory to write into (flat: files only).
    """
    check_out_dir(out)
    existed = out.is_dir()
    anchor = out if existed else _existing_ancestor(out)
    # os.mkdir, not tempfile.mkdtemp: the directory gets the umask's mode, as `out` would.
    staging = anchor / f".{out.absolute().name or 'out'}.partial-{uuid.uuid4().hex[:12]}"
    os.mkdir(staging)
    try:
        yield staging
        if existed:
            for entry in sorted(staging.iterdir()):
                os.replace(entry, out / entry.name)
            staging.rmdir()
        else:
            out.absolute().parent.mkdir(parents=True, exist_ok=True)
            os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
