"""The rig's two clocks (issue 4 item 4): lockstep (simulated, the default) and paced (wall clock).

**Lockstep**: simulated time, as fast as the machine goes, deterministic. The runner drives one
cycle at a time: the plant sends cycle ``n``'s frames at ``t_n = n dt``, the node collects them
(first at ``t_n``, then once more at its close time, so a frame the fault injector delayed within
the cycle still arrives), calls the core, sends the command, and the plant integrates the step with
it. No wall time is charged: the core call costs zero simulated time (so its overrun check, which
judges the real call, never fires and a replay gives the same commands bit for bit), and a deadline
can only be missed for want of an input when the node's close guard is zero (DESIGN.md section 3a).

**Paced**: the wall clock at 1 kHz with absolute deadlines ``t0 + n dt`` on
:func:`time.perf_counter_ns`, shared by the plant's thread and the node's thread; this is
:class:`orthosis.node.WallClock` with a common origin.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from orthosis.errors import ConfigError
from orthosis.node import WallClock

if TYPE_CHECKING:
    from hil.faults import OverrunFaults

__all__ = ["LockstepClock", "PacedClock"]

#: Unix time the lockstep logs start at (simulated t = 0), s: 2026-01-01T00:00:00Z. A fixed
#: value keeps lockstep logs identical run to run (and BLF needs a plausible calendar date).
LOCKSTEP_EPOCH_S = 1_767_225_600.0


class LockstepClock:
    """Simulated time in whole microseconds.

    Parameters
    ----------
    dt_us : int
        Cycle period, us.
    call_cost_us : float
        Simulated duration of each core call reported to the core's overrun check, us (0: the
        simulated machine is infinitely fast). A test of the overrun reaction sets it above the
        core's budget.
    epoch_s : float
        Unix time of simulated t = 0, for log timestamps, s.
    overruns : hil.faults.OverrunFaults, optional
        The ``overrun`` faults: the call of a cycle they select costs their duration instead.
    """

    simulated = True

    def __init__(
        self,
        dt_us: int = 1000,
        call_cost_us: float = 0.0,
        epoch_s: float = LOCKSTEP_EPOCH_S,
        overruns: OverrunFaults | None = None,
    ) -> None:
        if dt_us <= 0:
            raise ConfigError(f"clock: dt_us must be > 0, got {dt_us}")
        if not call_cost_us >= 0.0:
            raise ConfigError(f"clock: call_cost_us must be >= 0, got {call_cost_us}")
        self.dt_us = int(dt_us)
        self.call_cost_us = float(call_cost_us)
        self.epoch_s = float(epoch_s)
        self.overruns = overruns
        #: Cycles whose call an overrun fault charged, with the cost, us.
        self.charged: dict[int, float] = {}
        self.t_us = 0
        self._cycle_us = 0

    def start(self) -> None:
        """Nothing to fix: simulated time starts at 0."""

    def begin_cycle(self, n: int) -> None:
        """Move to cycle `n`'s sample instant (time never goes back)."""
        self._cycle_us = n * self.dt_us
        self.t_us = max(self.t_us, n * self.dt_us)

    def set_time_us(self, t_us: int) -> None:
        """Move simulated time forward to `t_us` (the runner: the plant's send instant).

        Parameters
        ----------
        t_us : int
            New time, us; earlier values are ignored (time never goes back).
        """
        self.t_us = max(self.t_us, int(t_us))

    def now_us(self) -> int:
        """Return the simulated time, us."""
        return self.t_us

    def recv_timeout_s(self, until_us: int) -> float:
        """Return 0: in lockstep everything due is already in the bus's queue."""
        return 0.0

    def expired(self, until_us: int) -> bool:
        """Advance to `until_us` once (False: poll again), then True."""
        if self.t_us < until_us:
            self.t_us = until_us
            return False
        return True

    def call_charge_us(self, measured_us: float) -> float:
        """Return the simulated cost of the cycle's call, whatever the measured duration was."""
        if self.overruns is not None:
            cost = self.overruns.cost_us(self._cycle_us)
            if cost is not None:
                self.charged[self._cycle_us // self.dt_us] = cost
                return cost
        return self.call_cost_us

    def log_timestamp(self) -> float:
        """``epoch_s + t`` in s."""
        return self.epoch_s + self.t_us * 1e-6


class PacedClock(WallClock):
    """The wall clock at 1 kHz with absolute deadlines, one origin for the plant and the node.

    Parameters
    ----------
    dt_us : int
        Cycle period, us.
    start_delay_s : float
        The origin ``t0`` is this long after construction, so both threads are ready before the
        first sample instant, s.
    """

    def __init__(self, dt_us: int = 1000, start_delay_s: float = 0.05) -> None:
        super().__init__(dt_us, time.perf_counter_ns() + round(start_delay_s * 1e9))
