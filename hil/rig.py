"""The rig's wiring and its two loops: plant node and drive, bus, faults, estimator node, clock.

:class:`Rig` builds one run of the rig from a :class:`~hil.config.RigConfig`: the plant (the
open-loop replay or the closed loop, :mod:`hil.leg`) and the knee drive (:mod:`hil.drive`) on the
plant node's ``Bus`` (:mod:`hil.plant`), the estimator node (:class:`orthosis.node.EstimatorNode`)
on another ``Bus`` of the same python-can ``virtual`` channel, behind the fault injector
(:mod:`hil.faults`) when the run has faults, the frame log, and one of the two clocks
(:mod:`hil.clock`):

- **lockstep** (default): one thread; per cycle the node sends its SYNC (the command of the cycle
  before) at ``t_n``, the drive takes it, the sensors sample on it and the plant node sends, the
  node runs its cycle and the plant integrates the step (:meth:`Rig.step`). Deterministic.
- **paced**: the plant in the calling thread, the node in its own; both on one wall clock with
  absolute deadlines (:meth:`Rig.run_paced`). While a paced run lasts, the interpreter's thread
  switch interval is shortened (a waiting thread gets the GIL within 100 us instead of 5 ms) and
  the cyclic garbage collector is paused (reference counting still frees everything; the pauses
  of a full collection would otherwise be deadline misses that say nothing about the node).

A lockstep rig can be stepped one cycle at a time; its :class:`Record` keeps what the node core
returned in every cycle (states, faults, commands, limits, estimates, the verdict of every frame).
The safety figures (:mod:`hil.safety`) and the fault tests run on it; :func:`lockstep` builds one
from ``--fault`` specs and node settings. :func:`hil.runner.run` runs it to the end and analyses
the run.
"""

from __future__ import annotations

import gc
import json
import math
import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np
from numpy.typing import NDArray

from hil.clock import LockstepClock, PacedClock
from hil.config import RigConfig, node_config
from hil.drive import Drive
from hil.faults import BUS_FAULT_KINDS, FaultInjectingBus, FaultSpec, OverrunFaults, parse_fault
from hil.leg import ClosedLoopPlant, OpenLoopPlant
from hil.plant import PlantNode
from orthosis import _core
from orthosis.errors import ConfigError
from orthosis.node import (
    EstimatorNode,
    FrameLog,
    FrameMessage,
    NodeHistory,
    reduce_timer_slack,
    set_realtime_priority,
)
from orthosis.sim.plant import PROGRESS_EVERY, Progress
from orthosis.sim.scenarios import Scenario

__all__ = ["Edit", "Frame", "Record", "Rig", "Stages", "lockstep", "lockstep_record"]

#: A frame as the core takes it: ``(CAN ID, data)``.
Frame = tuple[int, bytes]
#: ``edit(n, frames) -> frames``: a test's own change to the frames the plant node sends in cycle
#: ``n`` (in sending order: DriveFeedback, JointEncoder, Insole).
Edit = Callable[[int, list[Frame]], list[Frame]]
#: ``stages(label, unit) -> progress or None``: the progress callback of each stage of a run (the
#: open-loop plant's precomputation, the cycles), e.g. :meth:`orthosis.cli.progress.Bars.stage`.
Stages = Callable[[str, str], Progress | None]

#: In a paced run the plant's sensors wait this long after the sample instant for the node's
#: SYNC (its command frame, sent at the instant); without it they take no sample that cycle, us.
PLANT_SYNC_WAIT_US = 400

#: Thread switch interval during a paced run, s (CPython's default is 5 ms).
PACED_SWITCH_INTERVAL_S = 1e-4

#: Open-loop plants (the simulator's precomputed run) by resolved scenario: a run of them is
#: stateless, and the safety figures and fault tests run the same scenario many times.
_OPEN_LOOP: dict[str, OpenLoopPlant] = {}
_OPEN_LOOP_KEEP = 8


def _open_loop_plant(scenario: Scenario, stages: Stages | None = None) -> OpenLoopPlant:
    key = json.dumps([scenario.name, scenario.table], sort_keys=True, default=str)
    plant = _OPEN_LOOP.get(key)
    if plant is None:
        plant = OpenLoopPlant(scenario, stages)
        if len(_OPEN_LOOP) >= _OPEN_LOOP_KEEP:
            _OPEN_LOOP.pop(next(iter(_OPEN_LOOP)))
        _OPEN_LOOP[key] = plant
    return plant


@dataclass
class Record:
    """What the node core returned in every cycle of a lockstep rig.

    The states, faults, modes, commands and estimates are the node's :class:`NodeHistory`
    (:attr:`history`), read through the record (``record.state``, ``record.command_nm``, ...);
    the limit in force and the verdicts are the core's results'.

    Attributes
    ----------
    history : orthosis.node.NodeHistory
        The node's per-cycle record.
    limit_nm : list of float
        The torque limit in force (N m).
    verdicts : list of list of int
        The verdict of every frame the core was given, in order (``orthosis.NodeCore.VERDICTS``).
    results : list of orthosis.CycleResult
        Every result, when the rig keeps them.
    """

    history: NodeHistory
    limit_nm: list[float] = field(default_factory=list)
    verdicts: list[list[int]] = field(default_factory=list)
    results: list[_core.CycleResult] = field(default_factory=list)

    def __getattr__(self, name: str) -> Any:
        """Return the node history's per-cycle list `name` (``state``, ``command_nm``, ...)."""
        if name == "history":  # not set yet (a copy being made): no recursion
            raise AttributeError(name)
        return getattr(self.history, name)

    @property
    def inputs(self) -> list[tuple[bool, bool, bool]]:
        """Validity of ``(ankle, knee, insole)`` per cycle."""
        return self.history.inputs_valid

    @property
    def frames_in(self) -> int:
        """Frames the core was given (those the node did not reject itself)."""
        return sum(len(v) for v in self.verdicts)

    def first(self, what: str, value: str, start: int = 0) -> int | None:
        """Return the first cycle >= `start` whose `what` (state, fault, mode) is `value`."""
        seq = getattr(self, what)
        for n in range(start, len(seq)):
            if seq[n] == value:
                return n
        return None

    def array(self, what: str) -> NDArray[np.float64]:
        """Return a per-cycle list as a float array."""
        return np.asarray(getattr(self, what), dtype=np.float64)


class Rig:
    """One run of the rig, wired (see the module docstring); close it after the run.

    Parameters
    ----------
    config : RigConfig
        What to run.
    edit : Edit, optional
        Lockstep only: ``edit(n, frames) -> frames`` changes the frames the plant node sends in
        cycle ``n`` before they go on the bus, for a test that scripts frames the fault grammar
        does not say (an ID above 0x7FF goes out as an extended one). Faults in
        ``config.faults`` act on what arrives at the node after that.
    keep_results : bool
        Keep every cycle's :class:`orthosis.CycleResult` in :attr:`record`.
    stages : Stages, optional
        Progress callbacks of the run's stages (none by default).
    """

    def __init__(
        self,
        config: RigConfig,
        edit: Edit | None = None,
        keep_results: bool = False,
        stages: Stages | None = None,
    ) -> None:
        if config.paced and edit is not None:
            raise ConfigError("rig: a frame edit is lockstep only")
        self.config = config
        self.scenario = scenario = config.load_scenario()
        self.plant: OpenLoopPlant | ClosedLoopPlant = (
            ClosedLoopPlant(scenario, config.neural_delay_s)
            if config.closed_loop
            else _open_loop_plant(scenario, stages)
        )
        self.n_cycles = int(self.plant.n_cycles)
        self.dt_us = dt_us = round(scenario.dt_s * 1e6)
        self.node_kwargs = config.node_kwargs()
        self.estimator_config = config.estimator_config(scenario)
        self.core = _core.NodeCore(node_config(scenario, self.node_kwargs, self.estimator_config))
        seed = scenario.seed if config.seed is None else config.seed
        self.overruns = OverrunFaults(config.faults, seed)
        self.clock: LockstepClock | PacedClock = (
            PacedClock(dt_us)
            if config.paced
            else LockstepClock(dt_us, config.call_cost_us, overruns=self.overruns or None)
        )
        channel = f"orthosis-hil-{uuid.uuid4().hex[:12]}"
        self.plant_bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.node_raw = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        node_bus: can.BusABC = self.node_raw
        self.faulty: FaultInjectingBus | None = None
        if any(f.kind in BUS_FAULT_KINDS for f in config.faults):
            self.faulty = FaultInjectingBus(self.node_raw, config.faults, self.clock, seed)
            node_bus = self.faulty
        self.log = (
            FrameLog(config.log_path, deferred=True) if config.log_path is not None else None
        )
        self.node = EstimatorNode(
            node_bus,
            self.core,
            clock=self.clock,
            listeners=[self.log] if self.log is not None else [],
            close_guard_us=config.close_guard_us,
            channel=channel,
        )
        self.drive = Drive(config.drive, scenario.dt_s)
        self.plant_node = PlantNode(
            self.plant_bus, self.plant, self.drive, self.clock.log_timestamp
        )
        self.plant_send_ns = np.zeros(self.n_cycles, dtype=np.int64)
        self.edit = edit
        self.keep_results = bool(keep_results)
        self.record = Record(self.node.history)
        #: The next cycle a lockstep :meth:`step` runs.
        self.n = 0
        #: Whether the paced run's threads had SCHED_FIFO.
        self.realtime = False
        self._closed = False
        #: Progress of the cycles: ``progress(done, total)`` every PROGRESS_EVERY cycles.
        self.progress: Progress | None = (
            stages(f"{scenario.name}: rig", "cycle") if stages is not None else None
        )

    @property
    def cycles(self) -> int:
        """Cycles of the scenario."""
        return self.n_cycles

    @property
    def injected(self) -> dict[str, int]:
        """Frames (for ``overrun``: core calls) each fault acted on, by its spec text."""
        out = dict(self.faulty.injected) if self.faulty is not None else {}
        out.update(self.overruns.injected)
        return {f.text: out[f.text] for f in self.config.faults if f.text in out}

    def step(self) -> _core.CycleResult | None:
        """Run the next lockstep cycle: the plant sends, the node runs, the drive and plant follow.

        Returns
        -------
        orthosis.CycleResult or None
            The core's result (None if the core raised).
        """
        if self.config.paced:
            raise ConfigError("rig: step() is lockstep only")
        n = self.n
        if n >= self.n_cycles:
            raise ConfigError(f"rig: the scenario has {self.n_cycles} cycles")
        t_us = n * self.dt_us
        clock = self.clock
        assert isinstance(clock, LockstepClock)
        clock.set_time_us(t_us)
        # SYNC n (the command of cycle n - 1): the drive applies it, the sensors sample on it.
        self.node.send_sync(n)
        synced = self.plant_node.take_sync(n, t_us)
        pending = self.plant_node.prepare(n, synced)
        if self.edit is not None:
            # prepare() returns the list transmit() sends: the edit replaces its content.
            edited = self.edit(n, [(int(m.arbitration_id), bytes(m.data)) for m in pending])
            pending[:] = [
                FrameMessage(arbitration_id=i, is_extended_id=i > 0x7FF, data=d) for i, d in edited
            ]
        self.plant_send_ns[n] = self.plant_node.transmit()
        res = self.node.run_cycle(n, sync_sent=True)
        self.plant_node.advance(n, t_us)
        rec = self.record
        rec.limit_nm.append(res.limit_nm if res is not None else math.nan)
        rec.verdicts.append(list(res.verdicts) if res is not None else [])
        if self.keep_results and res is not None:
            rec.results.append(res)
        self.n += 1
        return res

    def run(self, cycles: int | None = None) -> Record:
        """Step `cycles` lockstep cycles (default: to the end of the scenario).

        Parameters
        ----------
        cycles : int, optional
            How many (at most to the end of the scenario).

        Returns
        -------
        Record
            :attr:`record` (every cycle stepped so far).
        """
        end = self.n_cycles if cycles is None else min(self.n_cycles, self.n + int(cycles))
        progress = self.progress
        while self.n < end:
            self.step()
            if progress is not None and (self.n % PROGRESS_EVERY == 0 or self.n == self.n_cycles):
                progress(self.n, self.n_cycles)
        return self.record

    def run_paced(self) -> bool:
        """Run the whole scenario paced (plant in this thread, node in its own).

        Returns
        -------
        bool
            Whether both threads had SCHED_FIFO (:attr:`realtime`).
        """
        clock = self.clock
        if not isinstance(clock, PacedClock):
            raise ConfigError("rig: run_paced() needs a paced configuration")
        self.realtime = _run_paced(
            self.node,
            self.plant_node,
            clock,
            self.n_cycles,
            self.plant_send_ns,
            self.config.realtime,
            self.progress,
        )
        self.n = self.n_cycles
        return self.realtime

    def close(self) -> None:
        """Write the log and shut the buses down (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.log is not None:
                self.log.stop()
        finally:
            if self.faulty is not None:
                self.faulty.shutdown()
            self.node_raw.shutdown()
            self.plant_bus.shutdown()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def lockstep(
    *faults: str | FaultSpec,
    scenario: str = "cop-step",
    edit: Edit | None = None,
    keep_results: bool = False,
    seed: int | None = None,
    call_cost_us: float = 0.0,
    closed_loop: bool = False,
    assist_ratio: float = 0.5,
    source: str = "OBS",
    **node_options: Any,
) -> Rig:
    """Build a lockstep rig from ``--fault`` specs and node settings (the tests' and figures').

    Parameters
    ----------
    *faults : str or FaultSpec
        Faults, as ``python -m hil run --fault`` takes them.
    scenario : str
        Scenario name or TOML path.
    edit : Edit, optional
        A test's own change to each cycle's frames (see :class:`Rig`).
    keep_results : bool
        Keep every :class:`orthosis.CycleResult`.
    seed : int, optional
        Overrides the scenario's seed (sensor noise and the faults' draws).
    call_cost_us : float
        Simulated duration of each core call, us.
    closed_loop : bool
        The motor torque reaches the knee.
    assist_ratio, source
        The assist law.
    **node_options
        Further keyword arguments of :class:`orthosis.NodeConfig`.

    Returns
    -------
    Rig
        Not started: :meth:`Rig.step` or :meth:`Rig.run` it.
    """
    config = RigConfig(
        scenario=scenario,
        seed=seed,
        closed_loop=closed_loop,
        assist_ratio=assist_ratio,
        source=source,
        faults=tuple(f if isinstance(f, FaultSpec) else parse_fault(f) for f in faults),
        call_cost_us=call_cost_us,
        node_options=tuple(node_options.items()),
    )
    return Rig(config, edit=edit, keep_results=keep_results)


def lockstep_record(*faults: str | FaultSpec, cycles: int | None = None, **kwargs: Any) -> Record:
    """Run a lockstep rig (:func:`lockstep`) for `cycles` cycles (default: all); its record.

    Parameters
    ----------
    *faults : str or FaultSpec
        Faults, as ``python -m hil run --fault`` takes them.
    cycles : int, optional
        How many cycles.
    **kwargs
        Keyword arguments of :func:`lockstep`.

    Returns
    -------
    Record
    """
    with lockstep(*faults, **kwargs) as rig:
        return rig.run(cycles)


#: Time between the paced run's set-up and its first sample instant, ns (the node thread starts
#: and reaches its first wait in it).
PACED_SETUP_MARGIN_NS = 20_000_000


def _run_paced(
    node: EstimatorNode,
    plant_node: PlantNode,
    clock: PacedClock,
    n_cycles: int,
    plant_send_ns: NDArray[np.int64],
    realtime: bool,
    progress: Progress | None = None,
) -> bool:
    dt_us = clock.dt_us
    failure: list[BaseException] = []
    # Set when the plant's loop ends early (Ctrl-C, an error): the node stops at its next cycle,
    # before the caller shuts the buses down under it (each of its sends and receives would
    # otherwise log "Cannot operate on a closed bus" after the one line of the interruption).
    stop = threading.Event()

    def node_loop() -> None:
        try:
            node.run(cycles=n_cycles, stop=stop, realtime=realtime)
        except BaseException as exc:  # reported in the caller's thread
            failure.append(exc)

    old_interval = sys.getswitchinterval()
    gc_was_enabled = gc.isenabled()
    thread = threading.Thread(target=node_loop, name="estimator-node", daemon=True)
    plant_rt = False
    try:
        plant_rt = realtime and set_realtime_priority()
        gc.collect()
        gc.disable()
        sys.setswitchinterval(PACED_SWITCH_INTERVAL_S)
        reduce_timer_slack()
        # The set-up above must not eat into the run: a full collection of a large heap (a long
        # test session) takes 100 ms and more, past the clock's start delay, and the node then
        # began some 100 cycles behind the plant. The first sample instant is at least
        # PACED_SETUP_MARGIN_NS after the set-up.
        earliest_t0_ns = time.perf_counter_ns() + PACED_SETUP_MARGIN_NS
        if clock.t0_ns is None or clock.t0_ns < earliest_t0_ns:
            clock.t0_ns = earliest_t0_ns
        clock.start()
        thread.start()
        for n in range(n_cycles):
            clock.wait_until(n * dt_us)
            # The sensors sample on the SYNC of cycle n (the node's command frame, sent at t_n):
            # they wait for it up to PLANT_SYNC_WAIT_US; without it they take no sample (the node
            # steps sample n without its readings once it leaves the horizon).
            until = n * dt_us + PLANT_SYNC_WAIT_US
            synced = plant_node.take_sync(n, clock.now_us(), clock.recv_timeout_s(until))
            plant_node.prepare(n, synced)
            plant_send_ns[n] = plant_node.transmit()
            plant_node.advance(n, clock.now_us())
            if failure:
                break
            # In the plant's slack after its cycle's frames are out, every PROGRESS_EVERY cycles
            # (tqdm redraws at most every 0.1 s): no deadline of the node is near.
            if progress is not None and ((n + 1) % PROGRESS_EVERY == 0 or n + 1 == n_cycles):
                progress(n + 1, n_cycles)
        thread.join(timeout=5.0)
    except BaseException:
        stop.set()
        if thread.is_alive():
            thread.join(timeout=5.0)
        raise
    finally:
        sys.setswitchinterval(old_interval)
        if gc_was_enabled:
            gc.enable()
        if plant_rt:
            set_realtime_priority(None)
    if failure:
        raise failure[0]
    if thread.is_alive():
        raise ConfigError("paced run: the node thread did not finish")
    return plant_rt and node.realtime
