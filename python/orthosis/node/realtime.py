"""Real-time helpers of a 1 kHz loop on Linux: SCHED_FIFO and the timer slack (best effort)."""

from __future__ import annotations

import ctypes
import os
import sys

__all__ = ["reduce_timer_slack", "set_realtime_priority"]


def set_realtime_priority(priority: int | None = 10) -> bool:
    """Run the calling thread under SCHED_FIFO at `priority` (Linux, needs the privilege).

    On a machine shared with CPU-bound work the default scheduler lets a woken thread wait for a
    time slice of several milliseconds, which a 1 kHz loop sees as a run of deadline misses. A
    FIFO thread runs as soon as it is woken. The loop blocks every cycle, and Linux keeps 5 % of
    each second for the other threads (``sched_rt_runtime_us``), so a FIFO loop cannot take the
    machine. With ``priority=None`` the thread returns to the normal scheduler.

    Parameters
    ----------
    priority : int or None
        FIFO priority 1..99, or None for the normal scheduler.

    Returns
    -------
    bool
        True if the policy was set (False without the privilege or off Linux).
    """
    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        if priority is None:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        else:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (OSError, ValueError):
        return False
    return True


def reduce_timer_slack() -> bool:
    """Ask Linux for 1 us timer slack on the calling thread (best effort).

    A timed wait (``time.sleep``, a queue's ``get(timeout)``) normally wakes up to 50 us late on
    purpose (the default timer slack, so wake-ups can be merged); a 1 kHz loop with absolute
    deadlines wants them on time. Per thread; other systems are left as they are.

    Returns
    -------
    bool
        True if the slack was set.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_timerslack = 29
        return int(libc.prctl(pr_set_timerslack, 1, 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False
