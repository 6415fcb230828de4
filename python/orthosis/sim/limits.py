"""The caps on a run's work: simulated time and Monte Carlo draws (issue 12, item 5).

The one home of both numbers: ``orthosis simulate``, ``python -m hil run``, their ``--help`` and
the caps paragraph of the README and docs/design.md (:func:`caps_markdown`, written there by
``python tools/gen_caps_doc.py``) all read them from here, and ``tests/test_bounded_work.py``
fails if any of them says another number.

A run above a cap is refused before any work, with a one-line :class:`~orthosis.errors.ConfigError`
(exit status 2 on the command lines).
"""

from __future__ import annotations

import textwrap

from orthosis.errors import ConfigError

__all__ = [
    "MAX_DURATION_S",
    "MAX_MONTE_CARLO",
    "caps_markdown",
    "check_draws",
    "check_duration",
    "duration_cap_help",
    "monte_carlo_cap_help",
]

#: The longest simulated run, s of simulated time (``controller.duration_s``, ``hil run
#: --duration``). At the cap (1 kHz) ``orthosis simulate`` takes about 18 s and 313 MB, the
#: lockstep rig (whose node keeps a per-cycle history) about a minute and 2-3 GB, a paced rig the
#: cap in wall time; measured on 2 cores (docs/design.md, "Bounded work").
MAX_DURATION_S = 600.0
#: The largest Monte Carlo study, draws (``--monte-carlo N``): about 15 ms each for the paper's
#: 3 s scenarios without ``--calibrate``, so a study at the cap takes a few minutes.
MAX_MONTE_CARLO = 10_000


def check_duration(duration_s: float, what: str) -> None:
    """Refuse a run longer than :data:`MAX_DURATION_S` (NaN too).

    Parameters
    ----------
    duration_s : float
        The simulated time asked for, s.
    what : str
        Where it came from, for the message (``"--duration"``, ``"scenario noise:
        controller.duration_s"``).

    Raises
    ------
    ConfigError
        Above the cap: one line naming the value and the cap.
    """
    if not float(duration_s) <= MAX_DURATION_S:
        raise ConfigError(
            f"{what} = {float(duration_s):g} s is above the cap of {MAX_DURATION_S:g} s of "
            "simulated time"
        )


def check_draws(draws: int) -> None:
    """Refuse a Monte Carlo study of fewer than 1 or more than :data:`MAX_MONTE_CARLO` draws.

    Raises
    ------
    ConfigError
        Outside 1..MAX_MONTE_CARLO: one line.
    """
    if draws < 1:
        raise ConfigError("--monte-carlo N needs N >= 1")
    if draws > MAX_MONTE_CARLO:
        raise ConfigError(f"--monte-carlo N is capped at {MAX_MONTE_CARLO} draws, got {draws}")


def duration_cap_help() -> str:
    """Return the cap on simulated time as the ``--help`` texts say it (no ``%``)."""
    return f"at most {MAX_DURATION_S:g} s of simulated time"


def monte_carlo_cap_help() -> str:
    """Return the cap on Monte Carlo draws as the ``--help`` texts say it."""
    return f"at most {MAX_MONTE_CARLO} draws"


def caps_markdown() -> str:
    """Return the caps paragraph of the README and docs/design.md (``caps:begin`` to ``end``).

    Returns
    -------
    str
        One paragraph of Markdown wrapped at 99 columns, no trailing newline.
    """
    text = (
        f"**Caps.** A run simulates at most {MAX_DURATION_S:g} s "
        f"(`controller.duration_s`, `python -m hil run --duration`) and a Monte Carlo study has "
        f"at most {MAX_MONTE_CARLO} draws (`--monte-carlo N`); above a cap the command stops "
        "before any work with a one-line error and exit status 2 "
        "(`orthosis.sim.limits.MAX_DURATION_S`, `MAX_MONTE_CARLO`). A long run draws its "
        "progress with tqdm on stderr when stderr is a terminal (`--progress` forces it, "
        "`--no-progress` turns it off)."
    )
    return textwrap.fill(text, width=99, break_on_hyphens=False, break_long_words=False)
