"""``sync``: a wall-clock node that takes its sample instants from the bus instead of its start.

The first cycle waits (without a deadline) for the first input frame and puts ``t_0``
:data:`SYNC_PHASE_US` before its arrival (:func:`origin_at_arrival`); afterwards
:class:`PhaseFollower` filters the arrival phase of each cycle's first input frame and moves the
origin when it has drifted by more than :data:`SYNC_TOLERANCE_US` (two oscillators never agree for
long). The rig's paced clock needs none of this: plant and node share one origin.
"""

from __future__ import annotations

import logging
import time

from orthosis.node.clock import CycleClock, WallClock

__all__ = [
    "SYNC_GAIN",
    "SYNC_OUTLIER_US",
    "SYNC_PHASE_US",
    "SYNC_REACQUIRE_CYCLES",
    "SYNC_TOLERANCE_US",
    "PhaseFollower",
    "origin_at_arrival",
]

log = logging.getLogger("orthosis.node")

#: With ``sync``, the node puts the sample instant this long before the first input frame's
#: arrival, us.
SYNC_PHASE_US = 50
#: With ``sync``, the origin follows when the filtered arrival phase is off by more than this, us.
SYNC_TOLERANCE_US = 100
#: Gain of the first-order filter of the arrival phase (per cycle).
SYNC_GAIN = 0.02
#: With ``sync``, an arrival this far from the filtered phase is a stall and left out, us.
SYNC_OUTLIER_US = 200
#: ... unless this many cycles in a row are such outliers: then the phase is re-acquired.
SYNC_REACQUIRE_CYCLES = 50


def origin_at_arrival(clock: WallClock) -> None:
    """Put the clock's origin :data:`SYNC_PHASE_US` before now (the first input frame's arrival)."""
    clock.t0_ns = time.perf_counter_ns() - SYNC_PHASE_US * 1000


class PhaseFollower:
    """The filtered arrival phase of the first input frame after ``t_n``; moves the origin.

    Parameters
    ----------
    clock : CycleClock
        The node's clock; only a :class:`WallClock`'s origin is moved.

    Attributes
    ----------
    phase_us : float
        Filtered arrival phase, us after ``t_n``.
    resyncs : int
        Times the origin was moved to follow the bus.
    """

    def __init__(self, clock: CycleClock) -> None:
        self.clock = clock
        self.phase_us = float(SYNC_PHASE_US)
        self.resyncs = 0
        self._outliers = 0

    def follow(self, offset_us: float) -> None:
        """Filter one arrival phase (us after ``t_n``); move the origin when it has drifted.

        Oscillators drift by parts per million, so an arrival far from the filtered phase is a
        stall of the sender or of this machine, not drift: it is left out, unless such arrivals
        go on for :data:`SYNC_REACQUIRE_CYCLES` cycles (the sender restarted with a new phase),
        which re-acquires the phase from the latest arrival.
        """
        if abs(offset_us - self.phase_us) > SYNC_OUTLIER_US:
            self._outliers += 1
            if self._outliers < SYNC_REACQUIRE_CYCLES:
                return
            self.phase_us = float(offset_us)
        self._outliers = 0
        self.phase_us += SYNC_GAIN * (offset_us - self.phase_us)
        error = self.phase_us - SYNC_PHASE_US
        if abs(error) > SYNC_TOLERANCE_US and isinstance(self.clock, WallClock):
            self.clock.shift_origin_us(error)
            self.phase_us = float(SYNC_PHASE_US)
            self.resyncs += 1
            log.info("sync: origin moved by %+.0f us to follow the bus", error)
