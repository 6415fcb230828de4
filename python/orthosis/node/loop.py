"""The node's loop: per cycle, collect the frames, call the core once, send, account.

:class:`EstimatorNode` owns a python-can bus (through :class:`~orthosis.node.canio.NodeBus`) and
one :class:`orthosis.NodeCore`; the package docstring (:mod:`orthosis.node`) describes a cycle.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Sequence

import can

from orthosis import _core, wire
from orthosis.errors import ConfigError, OrthosisError
from orthosis.node.canio import FrameListener, NodeBus, frames_of, is_contract_frame
from orthosis.node.clock import CycleClock, WallClock
from orthosis.node.history import DurationHistogram, NodeHistory
from orthosis.node.realtime import reduce_timer_slack, set_realtime_priority
from orthosis.node.sync import SYNC_PHASE_US, PhaseFollower, origin_at_arrival

__all__ = [
    "DEFAULT_CLOSE_GUARD_US",
    "INPUT_FRAMES",
    "MAX_DRAIN",
    "EstimatorNode",
    "drive_feedback_required",
]

log = logging.getLogger("orthosis.node")

#: The frames a cycle waits for (DBC names); DriveFeedback only when the core requires it.
INPUT_FRAMES: tuple[str, ...] = ("JointEncoder", "Insole", "DriveFeedback")

#: Close guard: a cycle closes this long before its deadline when an input is missing, us. It
#: covers the late wake-up of a timed wait (50-150 us on a loaded Linux machine), the core call
#: (about 10 us) and the send.
DEFAULT_CLOSE_GUARD_US = 300

#: A SYNC sent later than this after its sample instant is late (us): the sensors sampled on it at
#: an unknown time, so the core does not use their readings (`NodeCore.cycle(sync_late=True)`).
#: A quarter of the 1 ms period.
SYNC_LATE_US = 250

#: Frames taken without waiting into a cycle whose inputs are all in (the core processes at most
#: 32 per cycle and rejects the rest as OVERFLOW).
MAX_DRAIN = 32


def drive_feedback_required(config: _core.NodeConfig) -> bool:
    """Whether a node with this configuration waits for ``DriveFeedback`` in every cycle.

    Read from the configuration (``NodeConfig.require_drive_feedback``), never assumed: a node
    without a drive (``require_drive_feedback=False``) must not wait for a frame that never comes.

    Parameters
    ----------
    config : orthosis.NodeConfig
        The core's configuration.

    Returns
    -------
    bool
    """
    return bool(config.require_drive_feedback)


class EstimatorNode:
    """The estimator node: owns a python-can bus and one :class:`orthosis.NodeCore`.

    Parameters
    ----------
    bus : can.BusABC
        Any python-can bus (``virtual`` in the rig, ``socketcan`` on a device, a wrapper that
        injects faults, or a user's own :class:`can.BusABC` subclass). The node receives and sends
        on it; it does not shut it down.
    core : orthosis.NodeCore or orthosis.NodeConfig
        The per-cycle core, or its configuration (a core is built from it).
    clock : CycleClock, optional
        Time base; default a :class:`WallClock` at the core's sample period.
    listeners : sequence of FrameListener (e.g. can.Listener), optional
        Every frame received and sent is passed to each (``on_message_received``); sent frames
        have ``is_rx = False``.
    close_guard_us : int
        A cycle with a missing input closes this long before its deadline, us (see the package
        docstring). ``0 <= close_guard_us < dt``.
    channel : str, optional
        Channel written into the logged sent frames (python-can fills it for received ones).
    sync : bool
        Wall clock only: take the sample instants from the bus instead of the node's start
        (:mod:`orthosis.node.sync`). The first cycle waits (without a deadline) for the first
        input frame and puts ``t_0`` :data:`~orthosis.node.sync.SYNC_PHASE_US` before its
        arrival; afterwards the arrival phase of each cycle's first input frame is filtered,
        and when it has drifted by more than :data:`~orthosis.node.sync.SYNC_TOLERANCE_US` the
        origin follows. The rig's paced clock needs none of this: plant and node share one
        origin.
    keep_history : bool
        Keep the per-cycle :attr:`history` (the rig's analysis needs it). A node that runs for
        hours does without it: its counters, :attr:`state_counts` and :attr:`call_stats` stay
        bounded.
    """

    def __init__(
        self,
        bus: can.BusABC,
        core: _core.NodeCore | _core.NodeConfig,
        clock: CycleClock | None = None,
        listeners: Sequence[FrameListener] = (),
        close_guard_us: int = DEFAULT_CLOSE_GUARD_US,
        channel: str | None = None,
        sync: bool = False,
        keep_history: bool = True,
    ) -> None:
        if isinstance(core, _core.NodeConfig):
            core = _core.NodeCore(core)
        if not isinstance(core, _core.NodeCore):
            raise ConfigError(f"node: expected a NodeCore or a NodeConfig, got {type(core)!r}")
        self.bus = bus
        self.core = core
        config = core.config
        dt_us = round(float(config.estimator.dt) * 1e6)
        self.clock: CycleClock = clock if clock is not None else WallClock(dt_us)
        if self.clock.dt_us != dt_us:
            raise ConfigError(
                f"node: the clock's period {self.clock.dt_us} us differs from the core's {dt_us} us"
            )
        if not 0 <= int(close_guard_us) < self.clock.dt_us:
            raise ConfigError(
                f"node: close_guard_us must be in [0, {self.clock.dt_us}), got {close_guard_us}"
            )
        self.close_guard_us = int(close_guard_us)
        self.listeners = list(listeners)
        self.channel = channel
        names = INPUT_FRAMES if drive_feedback_required(config) else INPUT_FRAMES[:2]
        #: CAN IDs of the input frames a cycle waits for.
        self.input_ids: frozenset[int] = frozenset(wire.frame_id(name) for name in names)
        self.status_id = wire.frame_id("EstimatorStatus")
        self.command_id = wire.frame_id("KneeTorqueCommand")
        self.history = NodeHistory()
        #: Counters of bus errors (receive, send) and core errors.
        self.errors: dict[str, int] = {"recv": 0, "send": 0, "core": 0}
        self.port = NodeBus(bus, self.clock, self.listeners, channel, self.errors)
        self.frames_received = 0
        self.frames_rejected = 0
        self.frames_sent = 0
        if sync and not isinstance(self.clock, WallClock):
            raise ConfigError("node: sync needs a WallClock")
        self.sync = bool(sync)
        #: The arrival phase filter (sync only).
        self.phase = PhaseFollower(self.clock)
        self._carry: list[can.Message] = []
        self.keep_history = bool(keep_history)
        #: Cycles run, their longest run of deadline misses, states and core-call durations (kept
        #: whether or not the per-cycle history is).
        self.cycles_run = 0
        self.max_consecutive_misses = 0
        self._miss_run = 0
        self.state_counts: dict[str, int] = {}
        #: Fault codes the core reported, in the order they first came (NONE left out).
        self.faults_raised: list[str] = []
        self.call_stats = DurationHistogram()
        self._last_call_us = 0.0
        self._missed_previous = False
        self.deadline_misses = 0
        #: Whether the last :meth:`run` had SCHED_FIFO.
        self.realtime = False
        self._started = False
        self._sync_ns = 0
        self._sync_late_us = 0
        #: Cycles whose SYNC went out more than SYNC_LATE_US after the sample instant.
        self.sync_late_cycles = 0

    @property
    def phase_us(self) -> float:
        """Filtered arrival phase of the first input frame after ``t_n``, us (sync only)."""
        return self.phase.phase_us

    @property
    def resyncs(self) -> int:
        """Times the origin was moved to follow the bus (sync only)."""
        return self.phase.resyncs

    def _is_input(self, msg: can.Message) -> bool:
        return msg.arbitration_id in self.input_ids and is_contract_frame(msg)

    # --- one cycle ------------------------------------------------------------------------------

    def _collect(self, n: int) -> tuple[list[can.Message], bool]:
        clock, port = self.clock, self.port
        t_n = n * clock.dt_us
        close_at = t_n + clock.dt_us - self.close_guard_us
        missing = set(self.input_ids)
        frames: list[can.Message] = []
        first_arrival_us: int | None = None
        for carried in self._carry:
            frames.append(carried)
            port.emit(carried)
            missing.discard(carried.arbitration_id)
            first_arrival_us = t_n + SYNC_PHASE_US
        self._carry = []
        while missing:
            msg = port.receive(clock.recv_timeout_s(close_at), f"cycle {n}: ")
            if msg is None:
                if clock.expired(close_at):
                    break
                if port.failed and not clock.simulated:
                    # Do not spin on a failing bus: wait a little before the next attempt.
                    time.sleep(min(1e-4, clock.recv_timeout_s(close_at)))
                continue
            if not msg.is_rx:
                # An echo of our own transmission (receive_own_messages): not an input.
                continue
            frames.append(msg)
            port.emit(msg)
            # A frame that came before t_n is a late one of an earlier cycle: it goes to the core
            # with this cycle's frames, but it does not stand in for this cycle's input (else a
            # backlog would let the node close cycles ahead of the plant's sample instants).
            now = clock.now_us()
            is_input = self._is_input(msg)
            if is_input and first_arrival_us is None:
                first_arrival_us = now
            if is_input and now >= t_n:
                missing.discard(msg.arbitration_id)
            if not missing:
                self._drain(frames)
                break
        if self.sync and first_arrival_us is not None:
            self.phase.follow(first_arrival_us - t_n)
        return frames, not missing

    def _await_first_frame(self, stop: threading.Event | None) -> bool:
        """Wait, without a deadline, for the first input frame; set the origin from it (``sync``).

        Returns
        -------
        bool
            False if `stop` was set first.
        """
        while stop is None or not stop.is_set():
            msg = self.port.receive(0.1, "waiting for the first frame: ")
            if self.port.failed:
                time.sleep(0.01)
                continue
            if msg is None or not msg.is_rx or not self._is_input(msg):
                continue
            if not isinstance(self.clock, WallClock):
                return False
            origin_at_arrival(self.clock)
            self._started = True
            self._carry.append(msg)
            return True
        return False

    def _drain(self, frames: list[can.Message]) -> None:
        """Take what the bus already holds (without waiting) into the closing cycle.

        Frames that have arrived belong to the cycle that closes now; leaving them queued would
        let a stream of junk frames (which close a cycle as well as good ones, the node not
        judging them) build an ever longer backlog. Bounded by :data:`MAX_DRAIN`.
        """
        for _ in range(MAX_DRAIN):
            msg = self.port.receive(0.0, "")
            if msg is None:
                return
            if not msg.is_rx:
                continue
            frames.append(msg)
            self.port.emit(msg)

    def send_sync(self, n: int) -> int:
        """Wait for cycle `n`'s sample instant and send its SYNC.

        The node is the bus's time master: at the sample instant, before any computation, it
        sends the SYNC of the cycle, which is the command computed in the previous cycle (an OFF
        command before the first). The sensors sample on it and echo its counter; the drive
        applies it (a fixed one-cycle command delay).

        Parameters
        ----------
        n : int
            Cycle index.

        Returns
        -------
        int
            :func:`time.perf_counter_ns` when the ``send()`` returned (0: not sent).
        """
        if not self._started:
            self.clock.start()
            self._started = True
        self.clock.begin_cycle(n)
        self._sync_ns = self._send(n, self.command_id, self.core.sync_frame())
        self._sync_late_us = self.clock.now_us() - n * self.clock.dt_us
        self.sync_late_cycles += int(self._sync_late_us > SYNC_LATE_US)
        return self._sync_ns

    def run_cycle(self, n: int, sync_sent: bool = False) -> _core.CycleResult | None:
        """Run cycle `n`: send its SYNC, collect its frames, call the core, log.

        Parameters
        ----------
        n : int
            Cycle index; its sample instant is ``n * dt`` after the clock's origin.
        sync_sent : bool
            :meth:`send_sync` has already sent the cycle's SYNC (the lockstep rig lets the plant
            take it before the sensors sample).

        Returns
        -------
        orthosis.CycleResult or None
            The core's result (None if the core raised, which it does only for a broken call,
            never for a bad frame; the error is logged and counted).
        """
        if not self._started:
            self.clock.start()
            self._started = True
        sync_ns = self._sync_ns if sync_sent else self.send_sync(n)
        # A SYNC that went out later than SYNC_LATE_US after the sample instant: the sensors
        # sampled at an unknown time, and the core does not use their readings.
        sync_late = self._sync_late_us > SYNC_LATE_US
        frames, complete = self._collect(n)
        passed = frames_of(frames)
        local_rejects = len(frames) - len(passed)
        t0 = time.perf_counter_ns()
        res: _core.CycleResult | None
        try:
            res = self.core.cycle(
                n,
                passed,
                last_call_us=self._last_call_us,
                missed_deadline=self._missed_previous,
                sync_late=sync_late,
            )
        except OrthosisError as exc:
            self.errors["core"] += 1
            log.error("cycle %d: the core raised %s: %s", n, type(exc).__name__, exc)
            res = None
        t1 = time.perf_counter_ns()
        # The core call as timed inside Rust (DESIGN.md section 8: the overrun check judges the
        # core call, not the interpreter around it); the Python-side figure when the core raised.
        call_us = res.call_ns * 1e-3 if res is not None else (t1 - t0) * 1e-3
        self._last_call_us = self.clock.call_charge_us(call_us)
        rejected = local_rejects
        # The command is ready now; it goes out as the next cycle's SYNC.
        send_ns = time.perf_counter_ns() if res is not None else 0
        if res is not None:
            rejected += sum(1 for v in res.verdicts if v != 0)
            if res.status is not None:
                self._send(n, self.status_id, res.status)
        # Deadline (docs/design.md section 3a): the command of cycle n must be ready before
        # t_n + dt, when it goes out as SYNC n + 1.
        late = res is None or self.clock.now_us() >= (n + 1) * self.clock.dt_us
        self._missed_previous = late
        self.deadline_misses += int(late)
        self._miss_run = self._miss_run + 1 if late else 0
        self.max_consecutive_misses = max(self.max_consecutive_misses, self._miss_run)
        self.cycles_run += 1
        self.call_stats.add(call_us)
        state = res.state if res is not None else "CORE_ERROR"
        self.state_counts[state] = self.state_counts.get(state, 0) + 1
        fault = res.fault if res is not None else "CORE_ERROR"
        if fault != "NONE" and fault not in self.faults_raised:
            self.faults_raised.append(fault)
        self.frames_received += len(frames)
        self.frames_rejected += rejected
        if self.keep_history:
            self.history.append(n, res, call_us, send_ns, late, complete, len(frames), rejected)
            self.history.sync_ns.append(sync_ns)
        return res

    def _send(self, n: int, can_id: int, data: bytes) -> int:
        done = self.port.send(n, can_id, data)
        if done:
            self.frames_sent += 1
            if self.keep_history:
                self.history.sent.append((int(can_id), bytes(data)))
        return done

    # --- the loop -------------------------------------------------------------------------------

    def run(
        self,
        cycles: int | None = None,
        first_cycle: int = 0,
        stop: threading.Event | None = None,
        realtime: bool = False,
    ) -> NodeHistory:
        """Run cycles ``first_cycle, first_cycle + 1, ...``.

        Parameters
        ----------
        cycles : int, optional
            How many cycles; None runs until `stop` is set (or forever).
        first_cycle : int
            Index of the first cycle.
        stop : threading.Event, optional
            Checked before every cycle; the loop ends when it is set.
        realtime : bool
            Run the loop's thread under SCHED_FIFO (:func:`set_realtime_priority`) while it
            lasts, where permitted; :attr:`realtime` tells whether it was.

        Returns
        -------
        NodeHistory
            :attr:`history` (every cycle this node has run).
        """
        if not self.clock.simulated:
            reduce_timer_slack()
        self.realtime = bool(realtime) and set_realtime_priority()
        if self.sync and not self._started and not self._await_first_frame(stop):
            if self.realtime:
                set_realtime_priority(None)
            return self.history
        n = first_cycle
        end = None if cycles is None else first_cycle + int(cycles)
        try:
            while end is None or n < end:
                if stop is not None and stop.is_set():
                    break
                self.run_cycle(n)
                n += 1
        finally:
            if self.realtime:
                set_realtime_priority(None)
        return self.history
