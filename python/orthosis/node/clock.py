"""Where the node's time comes from: the :class:`CycleClock` protocol and :class:`WallClock`.

Times are integer microseconds since the clock's origin ``t0``; cycle ``n``'s sample instant is
``t_n = n * dt_us`` and its deadline ``t_n + dt_us``. The soft-HIL rig adds a simulated lockstep
clock (``hil.clock.LockstepClock``) and a paced one on this wall clock (``hil.clock.PacedClock``).
"""

from __future__ import annotations

import time
from typing import Protocol

from orthosis.errors import ConfigError

__all__ = ["CycleClock", "WallClock"]


class CycleClock(Protocol):
    """Where the node's time comes from (wall clock or simulated).

    Times are integer microseconds since the clock's origin ``t0``; cycle ``n``'s sample instant
    is ``t_n = n * dt_us`` and its deadline ``t_n + dt_us``.
    """

    #: Cycle period, us.
    dt_us: int
    #: True for a simulated clock (no waiting; the core call costs simulated time only).
    simulated: bool

    def start(self) -> None:
        """Fix the origin ``t0`` if it is not fixed yet (called once, before the first cycle)."""

    def begin_cycle(self, n: int) -> None:
        """Wait for (a simulated clock: move to) cycle ``n``'s sample instant ``t_n``.

        The node sends the SYNC of cycle ``n`` then, before any computation.
        """

    def now_us(self) -> int:
        """Return the current time, us since ``t0``."""

    def recv_timeout_s(self, until_us: int) -> float:
        """Timeout for one ``bus.recv`` call that must return by ``until_us``, s (>= 0)."""

    def expired(self, until_us: int) -> bool:
        """Whether ``until_us`` has come, after the bus had nothing to deliver.

        A simulated clock advances to ``until_us`` and answers False once (the bus gets a last
        chance to deliver what became due), then True.
        """

    def call_charge_us(self, measured_us: float) -> float:
        """Duration of the core call to report to the core (its overrun check), us."""

    def log_timestamp(self) -> float:
        """Timestamp of a frame logged now, s (python-can convention: Unix time)."""


class WallClock:
    """The real clock: absolute deadlines on :func:`time.perf_counter_ns` (CLOCK_MONOTONIC).

    Parameters
    ----------
    dt_us : int
        Cycle period, us (1000 for the 1 kHz bus).
    t0_ns : int, optional
        Origin on :func:`time.perf_counter_ns`; when omitted, :meth:`start` takes "now". The rig
        gives the plant and the node the same origin.
    """

    simulated = False

    def __init__(self, dt_us: int = 1000, t0_ns: int | None = None) -> None:
        if dt_us <= 0:
            raise ConfigError(f"clock: dt_us must be > 0, got {dt_us}")
        self.dt_us = int(dt_us)
        self.t0_ns = t0_ns
        # The offset between time.time() and perf_counter, for log timestamps in Unix time.
        self._unix_offset_s = time.time() - time.perf_counter()

    def start(self) -> None:
        """Fix the origin at the current instant unless it was given."""
        if self.t0_ns is None:
            self.t0_ns = time.perf_counter_ns()

    def begin_cycle(self, n: int) -> None:
        """Sleep until cycle ``n``'s sample instant ``t_n`` (at once when it has passed)."""
        if self.t0_ns is None:
            raise ConfigError("clock: start() was not called")
        target_ns = self.t0_ns + n * self.dt_us * 1000
        while True:
            left_ns = target_ns - time.perf_counter_ns()
            if left_ns <= 0:
                return
            time.sleep(left_ns * 1e-9)

    def now_us(self) -> int:
        """Microseconds since ``t0``."""
        if self.t0_ns is None:
            raise ConfigError("clock: start() was not called")
        return (time.perf_counter_ns() - self.t0_ns) // 1000

    def recv_timeout_s(self, until_us: int) -> float:
        """Time left until `until_us`, s (0 once it has passed)."""
        return max(0.0, (until_us - self.now_us()) * 1e-6)

    def expired(self, until_us: int) -> bool:
        """Whether `until_us` has passed."""
        return self.now_us() >= until_us

    def call_charge_us(self, measured_us: float) -> float:
        """Return the measured duration: the core's overrun check judges the real call."""
        return measured_us

    def log_timestamp(self) -> float:
        """Unix time now, s."""
        return self._unix_offset_s + time.perf_counter()

    def shift_origin_us(self, delta_us: float) -> None:
        """Move the origin ``t0`` (and with it every sample instant and deadline) by `delta_us`.

        Parameters
        ----------
        delta_us : float
            Shift, us (positive: later).
        """
        if self.t0_ns is None:
            raise ConfigError("clock: start() was not called")
        self.t0_ns += round(delta_us * 1000.0)

    def wait_until(self, t_us: int) -> None:
        """Sleep until `t_us` (absolute, us since ``t0``); returns at once if it has passed.

        Parameters
        ----------
        t_us : int
            Target instant, us since ``t0``.
        """
        remaining = (t_us - self.now_us()) * 1e-6
        if remaining > 0.0:
            time.sleep(remaining)
