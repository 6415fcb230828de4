"""Progress bars of long runs: tqdm on stderr, for ``orthosis simulate`` and ``python -m hil``.

The simulator and the rig report progress through plain callbacks, ``progress(done, total)``
(:mod:`orthosis.sim.plant`, :mod:`orthosis.sim.sensors`, :mod:`orthosis.sim.montecarlo`,
:mod:`hil.rig`), called every :data:`orthosis.sim.plant.PROGRESS_EVERY` samples or so; this
module turns them into tqdm bars. A bar is drawn only when stderr is a terminal, or when the user
asks with ``--progress`` (``--no-progress`` turns it off), so logs, pipes and tests stay clean. On
a terminal a bar appears only once a stage has run :data:`SHOW_AFTER_S`: short runs print nothing.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any, TextIO

__all__ = ["SHOW_AFTER_S", "Bars", "add_progress"]

#: On a terminal (not asked for), a stage's bar appears once it has run this long, s.
SHOW_AFTER_S = 1.0


def add_progress(p: argparse.ArgumentParser) -> None:
    """Add ``--progress`` / ``--no-progress`` (``progress``: None = only on a terminal)."""
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="draw the progress of long runs on stderr (default: only when stderr is a terminal)",
    )


class Bars:
    """Progress bars on one stream, one per stage of a run; each callback draws its own.

    Parameters
    ----------
    wanted : bool or None
        True: always draw (``--progress``); False: never; None: only when `stream` is a
        terminal, and then only for a stage that runs longer than :data:`SHOW_AFTER_S`.
    stream : file, optional
        Where to draw (default: ``sys.stderr``).
    """

    def __init__(self, wanted: bool | None, stream: TextIO | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        tty = bool(isatty()) if callable(isatty) else False
        self.enabled = tty if wanted is None else bool(wanted)
        self.delay_s = SHOW_AFTER_S if wanted is None else 0.0
        self._open: list[Any] = []

    def stage(self, label: str, unit: str = "sample") -> Callable[[int, int], None] | None:
        """Return the ``progress(done, total)`` callback of one stage (None when disabled).

        Parameters
        ----------
        label : str
            The bar's description (``"noise: plant"``).
        unit : str
            What is counted.
        """
        if not self.enabled:
            return None
        bar: list[Any] = []

        def progress(done: int, total: int) -> None:
            if not bar:
                from tqdm import tqdm  # type: ignore[import-untyped]

                bar.append(
                    tqdm(
                        total=total,
                        desc=label,
                        unit=unit,
                        unit_scale=unit != "draw",
                        file=self.stream,
                        delay=self.delay_s,
                        dynamic_ncols=True,
                    )
                )
                self._open.append(bar[0])
            b = bar[0]
            b.update(done - b.n)
            if done >= total:
                b.close()

        return progress

    def close(self) -> None:
        """Close every bar still open (a run stopped early: Ctrl-C, an error); idempotent."""
        while self._open:
            self._open.pop().close()

    def __enter__(self) -> Bars:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
