"""The estimator node: python-can bus I/O around the per-cycle call into the Rust core.

On a real orthosis the estimator is a node on a CAN bus (DESIGN.md sections 1, 3a, 7 and 8). Every
millisecond the plant's sensor frames arrive (``JointEncoder``, ``Insole``) together with the
drive's ``DriveFeedback``; the node answers with a ``KneeTorqueCommand`` (and, every tenth cycle,
an ``EstimatorStatus`` heartbeat). Everything that decides something - decoding, the E2E check,
plausibility, the three estimators, supervision, the assist law and the command shaping - is one
call into the core, :meth:`orthosis._core.NodeCore.cycle`; this package only moves frames:

1. **collect** the frames of cycle ``n`` from the bus, in arrival order, until every input frame
   (one of each ID in :attr:`EstimatorNode.input_ids`, received at or after ``t_n``) is in, plus
   whatever the bus already holds then, or until the cycle's close time ``t_n + dt -
   close_guard``;
2. **call** the core once with them (any contract frame, good or bad: the core checks everything
   and never raises for a bad frame); the call's duration is the core's own, timed inside Rust
   (``CycleResult.call_ns``);
3. **send** the command frame (and the status frame when the core returns one);
4. **log** every frame received and sent to the listeners (a :class:`can.Listener` each:
   python-can's ``BLFWriter``, ``ASCWriter``, ``CanutilsLogWriter``, or the rig's recorder).

The close guard (default 300 us) makes a cycle with a missing input still meet its deadline
``t_n + dt``: a late command is worse than one computed on held forces and predicted angles, which
is what the core does for a missing frame (DESIGN.md section 3a). With ``close_guard_us=0`` a cycle
waits for its inputs until the deadline itself, and every incomplete cycle is a deadline miss.

Time comes from a :class:`CycleClock`. :class:`WallClock` is the real one (absolute deadlines on the
monotonic clock, ``t_n = t0 + n dt``); the soft-HIL rig adds a simulated lockstep clock
(``hil.clock.LockstepClock``). The node never raises out of its loop for what the bus delivers:
receive and send errors of the bus are counted and logged, bad frames are the core's to reject.

The modules, one job each:

========================== ===========================================================
:mod:`orthosis.node.loop`     :class:`EstimatorNode`: collect, call the core, send, account
:mod:`orthosis.node.clock`    :class:`CycleClock` (the protocol) and :class:`WallClock`
:mod:`orthosis.node.canio`    the contract-frame filter, frame copies, receive and send
:mod:`orthosis.node.sync`     ``sync``: sample instants from the bus's arrival phase
:mod:`orthosis.node.history`  :class:`NodeHistory` (per cycle), :class:`DurationHistogram`
:mod:`orthosis.node.framelog` :class:`FrameLog`: BLF, ASC or candump files
:mod:`orthosis.node.realtime` SCHED_FIFO and the timer slack
========================== ===========================================================

Examples
--------
>>> import can, orthosis
>>> from orthosis.node import EstimatorNode, WallClock
>>> bus = can.Bus(interface="virtual", channel="orthosis")          # doctest: +SKIP
>>> node = EstimatorNode(bus, orthosis.NodeConfig(), clock=WallClock())  # doctest: +SKIP
>>> history = node.run(cycles=5000)                                   # doctest: +SKIP
"""

from __future__ import annotations

from orthosis.node.canio import NOT_A_CONTRACT_FRAME as NOT_A_CONTRACT_FRAME
from orthosis.node.canio import FrameMessage as FrameMessage
from orthosis.node.canio import NodeBus as NodeBus
from orthosis.node.canio import copy_frame as copy_frame
from orthosis.node.canio import frames_of as frames_of
from orthosis.node.canio import is_contract_frame as is_contract_frame
from orthosis.node.clock import CycleClock, WallClock
from orthosis.node.framelog import FrameLog
from orthosis.node.history import DurationHistogram as DurationHistogram
from orthosis.node.history import NodeHistory
from orthosis.node.loop import DEFAULT_CLOSE_GUARD_US as DEFAULT_CLOSE_GUARD_US
from orthosis.node.loop import INPUT_FRAMES, EstimatorNode
from orthosis.node.loop import MAX_DRAIN as MAX_DRAIN
from orthosis.node.loop import drive_feedback_required as drive_feedback_required
from orthosis.node.realtime import reduce_timer_slack, set_realtime_priority
from orthosis.node.sync import SYNC_GAIN as SYNC_GAIN
from orthosis.node.sync import SYNC_OUTLIER_US as SYNC_OUTLIER_US
from orthosis.node.sync import SYNC_PHASE_US as SYNC_PHASE_US
from orthosis.node.sync import SYNC_REACQUIRE_CYCLES as SYNC_REACQUIRE_CYCLES
from orthosis.node.sync import SYNC_TOLERANCE_US as SYNC_TOLERANCE_US
from orthosis.node.sync import PhaseFollower as PhaseFollower

# ``__all__`` is the list of before the package split; the other names above are importable from
# here as they were (explicit re-exports).
__all__ = [
    "INPUT_FRAMES",
    "CycleClock",
    "EstimatorNode",
    "FrameLog",
    "NodeHistory",
    "WallClock",
    "reduce_timer_slack",
    "set_realtime_priority",
]
