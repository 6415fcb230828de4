"""Run the soft-HIL rig: plant node and estimator node on one python-can ``virtual`` channel.

:func:`run` wires the pieces together (issue 4): the plant node (:mod:`hil.plant`) on its own
``Bus``, the estimator node (:class:`orthosis.node.EstimatorNode`) on another, optionally behind the
fault injector (:mod:`hil.faults`), the recorder (:class:`orthosis.node.FrameLog` and the sidecar of
:mod:`hil.recorder`), and one of the two clocks (:mod:`hil.clock`):

- **lockstep** (default): one thread; per cycle the plant sends at ``t_n``, the node runs its cycle,
  the drive takes the command and the plant integrates the step. Deterministic.
- **paced**: the plant in the calling thread, the node in its own; both on one wall clock with
  absolute deadlines. While a paced run lasts, the interpreter's thread switch interval is
  shortened (a waiting thread gets the GIL within 100 us instead of 5 ms) and the cyclic garbage
  collector is paused (reference counting still frees everything; the pauses of a full
  collection would otherwise be deadline misses that say nothing about the node).

It returns a :class:`RunResult` with the accuracy over the wire against the offline estimates
(the same readings through :meth:`orthosis.Estimator.run`), the timing, the bus load, the frame
counts and the assist figures; :meth:`RunResult.to_json` is the ``--json`` document of issue 4
item 7.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, cast

import can
import numpy as np
from numpy.typing import NDArray

from hil.clock import LockstepClock, PacedClock
from hil.faults import FaultInjectingBus, FaultSpec
from hil.plant import ClosedLoopPlant, Drive, DriveParams, OpenLoopPlant, PlantNode
from hil.recorder import run_metadata, write_sidecar
from hil.timing import bus_load_pct, longest_run, percentiles_us
from orthosis import _core
from orthosis.errors import ConfigError, ShapeError
from orthosis.metrics import METRIC_NAMES, knee_metrics
from orthosis.node import (
    DEFAULT_CLOSE_GUARD_US,
    EstimatorNode,
    FrameLog,
    reduce_timer_slack,
    set_realtime_priority,
)
from orthosis.sim.scenarios import Scenario, load_scenario

__all__ = ["ESTIMATORS", "RigConfig", "RunResult", "hf_ratio", "node_config", "run"]

#: The estimators, with the node history's column of each.
ESTIMATORS: dict[str, str] = {"ID": "id_nm", "GRF": "grf_nm", "OBS": "obs_nm"}
_OFFLINE_KEYS = {"ID": "id", "GRF": "grf", "OBS": "obs"}

#: In a paced run the plant's sensors wait this long after the sample instant for the node's
#: SYNC (its command frame, sent at the instant) before they sample on the last one, us.
PLANT_SYNC_WAIT_US = 400

#: Thread switch interval during a paced run, s (CPython's default is 5 ms).
PACED_SWITCH_INTERVAL_S = 1e-4

#: The stability criterion of the assist loop: RMS of the command above this frequency...
HF_CUTOFF_HZ = 50.0
#: ... below this fraction of its RMS.
HF_LIMIT = 0.01


@dataclass(frozen=True)
class RigConfig:
    """One rig run.

    Attributes
    ----------
    scenario : str
        Scenario name or TOML path (:func:`orthosis.sim.scenarios.load_scenario`).
    overrides : tuple of (str, object)
        ``--set`` overrides of the scenario (dotted keys).
    seed : int, optional
        Overrides the scenario's seed (sensor noise; the faults' decisions use it too).
    duration_s : float, optional
        Overrides the scenario's duration, s.
    paced : bool
        Wall clock at 1 kHz instead of lockstep.
    closed_loop : bool
        The motor torque reaches the knee (otherwise the drive runs on the bench).
    assist_ratio : float
        ``a = motor / wearer``; the command is ``a / (1 + a) * T^``.
    source : str
        Estimate the command follows: ``"ID"``, ``"GRF"`` or ``"OBS"``.
    neural_delay_s : float
        The wearer's neural delay in the closed loop, s.
    faults : tuple of FaultSpec
        Faults injected on the node's receiving side.
    log_path : pathlib.Path, optional
        CAN log of the node's frames (``.blf``, ``.asc``, ``.log``) with its sidecar JSON.
    close_guard_us : int
        The node closes an incomplete cycle this long before its deadline, us.
    drive : DriveParams
        The drive's lag, watchdog and saturation.
    call_cost_us : float
        Lockstep only: the simulated duration of each core call given to the overrun check, us.
    node_options : tuple of (str, object)
        Further keyword arguments of :class:`orthosis.NodeConfig` (limits, thresholds).
    realtime : bool
        Paced only: run the plant's and the node's threads under SCHED_FIFO where permitted
        (:func:`orthosis.node.set_realtime_priority`); :attr:`RunResult.realtime` says whether
        they got it.
    subject : pathlib.Path, optional
        A subject file (``orthosis calibrate``) whose model the estimators use instead of the
        scenario's; checked as ``orthosis node --subject`` checks it.
    """

    scenario: str = "cop-step"
    overrides: tuple[tuple[str, Any], ...] = ()
    seed: int | None = None
    duration_s: float | None = None
    paced: bool = False
    closed_loop: bool = False
    assist_ratio: float = 0.5
    source: str = "OBS"
    neural_delay_s: float = 0.0
    faults: tuple[FaultSpec, ...] = ()
    log_path: Path | None = None
    close_guard_us: int = DEFAULT_CLOSE_GUARD_US
    drive: DriveParams = field(default_factory=DriveParams)
    call_cost_us: float = 0.0
    node_options: tuple[tuple[str, Any], ...] = ()
    realtime: bool = True
    subject: Path | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.assist_ratio) and self.assist_ratio >= 0.0):
            raise ConfigError(f"--assist must be a finite ratio >= 0, got {self.assist_ratio}")
        if self.source not in ESTIMATORS:
            raise ConfigError(f"--source must be one of {', '.join(ESTIMATORS)}, got {self.source}")
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0.0
        ):
            raise ConfigError(f"--duration must be > 0 s, got {self.duration_s}")
        if self.paced and self.call_cost_us != 0.0:
            raise ConfigError("call_cost_us is simulated time: lockstep only")

    def load_scenario(self) -> Scenario:
        """Resolve the scenario with the overrides, duration and seed."""
        overrides = dict(self.overrides)
        if self.duration_s is not None:
            overrides["controller.duration_s"] = float(self.duration_s)
        return load_scenario(self.scenario, overrides, seed=self.seed)

    def estimator_config(self, scenario: Scenario) -> Any:
        """Build the estimators' configuration: the scenario's, or the checked subject file's."""
        if self.subject is None:
            return scenario.estimator_config()
        from orthosis.calibration.subject import check_subject, subject_config

        return subject_config(check_subject(self.subject), scenario.estimator_config())

    def node_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`orthosis.NodeConfig` besides the estimator."""
        return {"assist_ratio": self.assist_ratio, "source": self.source, **dict(self.node_options)}

    def to_dict(self) -> dict[str, Any]:
        """Return the configuration for the sidecar (JSON values)."""
        d = dataclasses.asdict(self)
        d["faults"] = [f.to_dict() for f in self.faults]
        d["log_path"] = None if self.log_path is None else str(self.log_path)
        d["overrides"] = [list(kv) for kv in self.overrides]
        d["node_options"] = [list(kv) for kv in self.node_options]
        d["subject"] = None if self.subject is None else str(self.subject)
        return d


def node_config(scenario: Scenario, kwargs: dict[str, Any], estimator: Any = None) -> Any:
    """Build the node core's configuration: the scenario's estimators and the node settings.

    Parameters
    ----------
    scenario : Scenario
        Gives the estimators' model (:meth:`Scenario.estimator_config`).
    kwargs : dict
        Keyword arguments of :class:`orthosis.NodeConfig` (assist ratio, source, limits, ...).
    estimator : orthosis.EstimatorConfig, optional
        The estimators' configuration instead of the scenario's (a subject file's).

    Returns
    -------
    orthosis.NodeConfig
    """
    if estimator is None:
        estimator = scenario.estimator_config()
    return _core.NodeConfig(estimator=estimator, **kwargs)


def hf_ratio(
    command_nm: NDArray[np.float64], dt_s: float, cutoff_hz: float = HF_CUTOFF_HZ
) -> float:
    """RMS of a signal above `cutoff_hz` relative to its RMS (the assist loop's stability figure).

    The straight line from the first to the last sample is removed before the FFT, so the jump
    of the periodic extension does not leak into the high frequencies; Parseval's theorem gives
    the RMS of the bins above the cutoff.

    Parameters
    ----------
    command_nm : ndarray
        The command, one value per cycle, N m.
    dt_s : float
        Sample period, s.
    cutoff_hz : float
        Cutoff, Hz.

    Returns
    -------
    float
        ``rms_above_cutoff / rms`` (NaN for a zero signal).
    """
    x = np.asarray(command_nm, dtype=np.float64)
    n = x.size
    rms = math.sqrt(float(np.mean(x * x))) if n else 0.0
    if n < 4 or rms == 0.0:
        return float("nan")
    y = x - np.linspace(x[0], x[-1], n)
    spec = np.fft.rfft(y)
    freq = np.fft.rfftfreq(n, dt_s)
    weight = np.full(spec.size, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    hf = freq > cutoff_hz
    hf_ms = float(np.sum(weight[hf] * np.abs(spec[hf]) ** 2)) / n**2
    return math.sqrt(hf_ms) / rms


def _metrics(time_us: NDArray[np.int64], ref: NDArray[Any], est: NDArray[Any]) -> dict[str, float]:
    try:
        return knee_metrics(time_us, ref, est).to_dict()
    except ShapeError:
        # Shorter than the metrics' windows (3 s): only the RMSE and the peak are defined.
        err = est - ref
        out = dict.fromkeys(METRIC_NAMES, float("nan"))
        out["rmse_nm"] = float(np.sqrt(np.mean(err**2)))
        out["peak_error_nm"] = float(np.max(np.abs(err)))
        return out


@dataclass
class RunResult:
    """Everything a rig run produced (see :meth:`to_json` for the summary).

    Attributes
    ----------
    config : RigConfig
        The run's configuration.
    scenario : Scenario
        The resolved scenario.
    history : dict of str to ndarray
        The node's per-cycle record (:meth:`orthosis.node.NodeHistory.arrays`).
    truth : dict of str to ndarray
        The plant's record (``time_us``, ``q``, ``q_reference``, ``wearer_nm``, ``motor_nm``,
        ``knee_torque_nm`` = wearer + applied motor torque, ``samples``, ``valid``).
    drive_nm : ndarray
        The drive's output per cycle (applied to the knee only in the closed loop), N m.
    offline : dict of str to ndarray
        :meth:`orthosis.Estimator.run` over the same readings.
    plant_send_ns : ndarray
        When the plant's last sensor frame of each cycle was sent (perf_counter_ns).
    frames_sent, frames_received, frames_rejected, node_frames_sent : int
        Frame counts: by the plant; by the node (received, rejected, sent).
    sent_lengths : list of int
        Data length of every frame on the bus (plant and node), for the bus load.
    sent_frames : list of (int, bytes)
        ID and data of every frame on the bus (plant, then node), for the actual stuffing.
    unassisted_peak_nm : float
        Peak wearer knee torque of the same scenario without assist, N m.
    injected : dict of str to int
        Frames each fault acted on.
    log_path : pathlib.Path, optional
        The log written.
    wall_s : float
        Wall time of the run (without the setup), s.
    node_errors : dict of str to int
        The node's bus and core error counts.
    realtime : bool
        The paced run's threads had SCHED_FIFO.
    """

    config: RigConfig
    scenario: Scenario
    history: dict[str, NDArray[Any]]
    truth: dict[str, NDArray[Any]]
    drive_nm: NDArray[np.float64]
    offline: dict[str, NDArray[Any]]
    plant_send_ns: NDArray[np.int64]
    frames_sent: int
    frames_received: int
    frames_rejected: int
    node_frames_sent: int
    sent_lengths: list[int]
    sent_frames: list[tuple[int, bytes]]
    unassisted_peak_nm: float
    injected: dict[str, int]
    log_path: Path | None
    wall_s: float
    node_errors: dict[str, int]
    realtime: bool = False
    #: The node core's sample totals (``stepped``, ``lost``, ...) and verdict counts.
    sample_counts: dict[str, int] = field(default_factory=dict)
    verdict_counts: dict[str, int] = field(default_factory=dict)
    #: The samples as the plant's frames carry them (quantized), and their validity.
    decoded: NDArray[np.float64] | None = None
    decoded_valid: NDArray[np.bool_] | None = None

    @property
    def cycles(self) -> int:
        """Cycles run."""
        return int(self.history["cycle"].size)

    @property
    def dt_s(self) -> float:
        """Cycle period, s."""
        return self.scenario.dt_s

    @property
    def time_us(self) -> NDArray[np.int64]:
        """Sample instants of the cycles, us."""
        return np.asarray(self.truth["time_us"][: self.cycles], dtype=np.int64)

    @property
    def reference_nm(self) -> NDArray[np.float64]:
        """The reference knee torque: the total torque applied to the knee, N m."""
        return np.asarray(self.truth["knee_torque_nm"][: self.cycles], dtype=np.float64)

    def stepped(self) -> dict[str, NDArray[Any]]:
        """The node's estimate of every sample it stepped, by sample index.

        Returns
        -------
        dict of str to ndarray
            ``stepped`` (bool, N), ``complete`` (bool, N: every reading arrived within the
            horizon), ``torque_nm`` (N, 3: ID, GRF, OBS knee torque), ``valid`` (N, 3).
        """
        n = self.cycles
        stepped = np.zeros(n, dtype=bool)
        complete = np.zeros(n, dtype=bool)
        torque = np.full((n, 3), np.nan)
        valid = np.zeros((n, 3), dtype=bool)
        for s, comp, _inputs, nm, ok in self.history.get("stepped", []):
            if 0 <= s < n:
                stepped[s] = True
                complete[s] = comp
                torque[s] = nm
                valid[s] = ok
        return {"stepped": stepped, "complete": complete, "torque_nm": torque, "valid": valid}

    def wire_estimate(self, name: str) -> NDArray[np.float64]:
        """Knee torque of one estimator as the node computed it over the wire, by sample, N m.

        The node's estimate of each sample (whatever the cycle it was stepped in); the last few
        samples of a run that the node had not stepped yet (they were still inside the delay
        horizon) take the cycle's newest estimate.
        """
        st = self.stepped()
        col = list(ESTIMATORS).index(name)
        per_cycle = np.asarray(self.history[ESTIMATORS[name]], dtype=np.float64)
        return np.where(st["stepped"], st["torque_nm"][:, col], per_cycle)

    def wire_vs_decoded_max_nm(self) -> dict[str, float | None]:
        """Largest |node - offline| over the decoded readings of the same samples, per estimator.

        The offline run is :meth:`orthosis.Estimator.run` over the readings the plant's frames
        carry (quantized as on the wire). The samples compared are those the node stepped with
        every reading present, outside the settling window (the estimator's
        ``id_settle_samples``) after a sample with a reading lost. None when no sample qualifies.
        """
        if self.decoded is None or self.decoded_valid is None:
            return {name: None for name in ESTIMATORS}
        st = self.stepped()
        est = _core.Estimator(self.scenario.estimator_config())
        window = est.id_settle_samples
        n = min(self.cycles, self.decoded.shape[0])
        off = est.run(self.decoded[:n], self.decoded_valid[:n], t0_us=0)
        lost = st["stepped"][:n] & ~st["complete"][:n]
        near_lost = np.zeros(n, dtype=bool)
        for k in np.nonzero(lost)[0]:
            near_lost[k : k + window + 1] = True
        use = st["stepped"][:n] & st["complete"][:n] & ~near_lost
        out: dict[str, float | None] = {}
        for col, (name, key) in enumerate(_OFFLINE_KEYS.items()):
            if not use.any():
                out[name] = None
                continue
            d = np.abs(st["torque_nm"][:n, col] - np.asarray(off[key][:n, 1]))
            out[name] = float(np.max(d[use]))
        return out

    def samples(self) -> dict[str, int]:
        """Samples the node stepped, readings rejected as LATE, samples stepped with one lost."""
        return {
            "stepped": int(self.sample_counts.get("stepped", 0)),
            "late_rejected": int(self.verdict_counts.get("LATE", 0)),
            "lost": int(self.sample_counts.get("lost", 0)),
        }

    def estimate_age_cycles(self) -> dict[str, float | None]:
        """Age of the newest stepped sample per cycle (cycles): p50, p99, max."""
        age = np.asarray(self.history.get("age", np.zeros(0)), dtype=np.float64)
        age = age[age >= 0]
        if age.size == 0:
            return {"p50": None, "p99": None, "max": None}
        return {
            "p50": float(np.percentile(age, 50)),
            "p99": float(np.percentile(age, 99)),
            "max": float(np.max(age)),
        }

    def states(self) -> dict[str, int]:
        """Cycles spent in each supervisor state."""
        out: dict[str, int] = {}
        for state in self.history["state"]:
            out[str(state)] = out.get(str(state), 0) + 1
        return out

    def faults_raised(self) -> list[str]:
        """Fault codes the node reported, in the order they first came (NONE left out)."""
        seen: list[str] = []
        for fault in self.history["fault"]:
            f = str(fault)
            if f not in ("NONE", "") and f not in seen:
                seen.append(f)
        return seen

    def offline_estimate(self, name: str) -> NDArray[np.float64]:
        """Knee torque of one estimator offline (same readings, no wire), N m."""
        return np.asarray(self.offline[_OFFLINE_KEYS[name]][: self.cycles, 1], dtype=np.float64)

    def accuracy(self) -> dict[str, dict[str, float]]:
        """Per estimator: the metrics over the wire and offline, and their differences.

        Returns
        -------
        dict
            ``{name: {"wire": metrics, "offline": metrics, "rmse_difference_nm": |wire - offline|
            RMSE, "rms_difference_nm": RMS(wire - offline), "max_difference_nm": ...}}``.
        """
        out: dict[str, dict[str, Any]] = {}
        t, ref = self.time_us, self.reference_nm
        for name in ESTIMATORS:
            w, o = self.wire_estimate(name), self.offline_estimate(name)
            mw, mo = _metrics(t, ref, w), _metrics(t, ref, o)
            d = w - o
            out[name] = {
                "wire": mw,
                "offline": mo,
                "rmse_difference_nm": abs(mw["rmse_nm"] - mo["rmse_nm"]),
                "rms_difference_nm": float(np.sqrt(np.mean(d * d))),
                "max_difference_nm": float(np.max(np.abs(d))),
            }
        return out

    def latency_us(self) -> NDArray[np.float64]:
        """Per-cycle latency (DESIGN.md 3a), us (NaN where a send is missing)."""
        node_ns = self.history["send_ns"].astype(np.float64)
        plant_ns = self.plant_send_ns[: self.cycles].astype(np.float64)
        lat = (node_ns - plant_ns) * 1e-3
        lat[(node_ns == 0) | (plant_ns == 0)] = np.nan
        return lat

    def bus_load(self) -> dict[str, float]:
        """Bus load of the frames actually sent, percent (nominal, worst-case stuffing)."""
        return bus_load_pct(self.sent_lengths, self.cycles * self.dt_s)

    def stuffed_bus_load(self) -> float:
        """Bus load with the stuff bits the frames actually sent needed, percent (slow-ish)."""
        from hil.timing import stuffed_bus_load_pct

        return stuffed_bus_load_pct(self.sent_frames, self.cycles * self.dt_s)

    def assist(self) -> dict[str, Any]:
        """Return the assist figures of issue 4 item 5."""
        q = self.truth["q"][: self.cycles]
        q_ref = self.truth["q_reference"][: self.cycles]
        command = np.asarray(self.history["command_nm"], dtype=np.float64)
        applied = np.asarray(self.truth["motor_nm"][: self.cycles], dtype=np.float64)
        motor = applied if self.config.closed_loop else self.drive_nm[: self.cycles]
        return {
            "ratio": self.config.assist_ratio,
            "source": self.config.source,
            "wearer_peak_nm": float(np.max(np.abs(self.truth["wearer_nm"][: self.cycles]))),
            "wearer_peak_unassisted_nm": self.unassisted_peak_nm,
            "motor_peak_nm": float(np.max(np.abs(motor))) if motor.size else 0.0,
            "max_tracking_error_deg": math.degrees(float(np.max(np.abs(q - q_ref)))),
            "hf_ratio": hf_ratio(command, self.dt_s),
        }

    def to_json(self) -> dict[str, Any]:
        """Return the ``--json`` document: the keys of issue 4 item 7 (NaN written as null)."""
        late = self.history["late"]
        acc = self.accuracy()
        doc = {
            "cycles": self.cycles,
            "deadline_misses": int(np.count_nonzero(late)),
            "max_consecutive_misses": longest_run(late),
            "latency_us": percentiles_us(self.latency_us()),
            "cycle_call_us": percentiles_us(self.history["call_us"]),
            "bus_load_pct": self.bus_load(),
            "frames": {
                "sent": self.frames_sent,
                "received": self.frames_received,
                "rejected": self.frames_rejected,
            },
            "estimators": {name: a["wire"] for name, a in acc.items()},
            "assist": self.assist(),
            "samples": self.samples(),
            "estimate_age_cycles": self.estimate_age_cycles(),
            "states": self.states(),
            "faults_raised": self.faults_raised(),
            "wire_vs_decoded_max_nm": self.wire_vs_decoded_max_nm(),
        }
        out: dict[str, Any] = _finite(doc)
        return out


def _finite(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _unassisted_peak(scenario: Scenario, plant: Any) -> float:
    if not plant.closed_loop:
        return float(np.max(np.abs(plant.record()["wearer_nm"])))
    from orthosis.sim.runner import simulate_truth

    return simulate_truth(scenario).reference_peak_nm


def run(config: RigConfig) -> RunResult:
    """Run the rig once.

    Parameters
    ----------
    config : RigConfig
        What to run.

    Returns
    -------
    RunResult
        Histories, truth, offline estimates, counts; the log and its sidecar are written when
        ``config.log_path`` is set.
    """
    scenario = config.load_scenario()
    plant: Any = (
        ClosedLoopPlant(scenario, config.neural_delay_s)
        if config.closed_loop
        else OpenLoopPlant(scenario)
    )
    n_cycles = plant.n_cycles
    dt_us = round(scenario.dt_s * 1e6)
    node_kwargs = config.node_kwargs()
    estimator = config.estimator_config(scenario)
    core = _core.NodeCore(node_config(scenario, node_kwargs, estimator))
    clock: Any = PacedClock(dt_us) if config.paced else LockstepClock(dt_us, config.call_cost_us)
    channel = f"orthosis-hil-{uuid.uuid4().hex[:12]}"
    plant_bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    node_raw = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    node_bus: can.BusABC = node_raw
    faulty: FaultInjectingBus | None = None
    if config.faults:
        seed = scenario.seed if config.seed is None else config.seed
        faulty = FaultInjectingBus(node_raw, config.faults, clock, seed)
        node_bus = faulty
    log = FrameLog(config.log_path, deferred=True) if config.log_path is not None else None
    node = EstimatorNode(
        node_bus,
        core,
        clock=clock,
        listeners=[log] if log is not None else [],
        close_guard_us=config.close_guard_us,
        channel=channel,
    )
    drive = Drive(config.drive, scenario.dt_s)
    plant_node = PlantNode(plant_bus, plant, drive, clock.log_timestamp)
    plant_send_ns = np.zeros(n_cycles, dtype=np.int64)
    wall0 = time.perf_counter()
    realtime = False
    try:
        if config.paced:
            realtime = _run_paced(node, plant_node, clock, n_cycles, plant_send_ns, config.realtime)
        else:
            _run_lockstep(node, plant_node, clock, n_cycles, plant_send_ns)
    finally:
        wall_s = time.perf_counter() - wall0
        if log is not None:
            log.stop()
        if faulty is not None:
            faulty.shutdown()
        node_raw.shutdown()
        plant_bus.shutdown()

    truth = plant.record()
    offline = _core.Estimator(estimator).run(
        truth["samples"], truth["valid"], t0_us=0
    )
    history = node.history.arrays()
    # Every stepped sample, in order (tuples; see orthosis.node.NodeHistory.stepped).
    history["stepped"] = cast(Any, node.history.stepped)
    result = RunResult(
        config=config,
        scenario=scenario,
        history=history,
        truth=truth,
        drive_nm=np.asarray(plant_node.motor_nm, dtype=np.float64),
        offline=offline,
        plant_send_ns=plant_send_ns,
        frames_sent=plant_node.sent,
        frames_received=node.frames_received,
        frames_rejected=node.frames_rejected,
        node_frames_sent=node.frames_sent,
        sent_lengths=plant_node.sent_lengths + [len(d) for _, d in node.history.sent],
        sent_frames=plant_node.sent_frames + node.history.sent,
        unassisted_peak_nm=_unassisted_peak(scenario, plant),
        injected=faulty.injected if faulty is not None else {},
        log_path=config.log_path,
        wall_s=wall_s,
        node_errors=dict(node.errors),
        realtime=realtime,
        sample_counts=dict(core.sample_counts()),
        verdict_counts=dict(core.verdict_counts()),
        decoded=np.asarray(plant_node.decoded, dtype=np.float64).reshape(-1, 6),
        decoded_valid=np.asarray(truth["valid"], dtype=bool)[: len(plant_node.decoded)],
    )
    if config.log_path is not None and log is not None:
        late_cycles = [int(c) for c in history["cycle"][history["late"]]]
        write_sidecar(
            config.log_path,
            {
                "kind": "orthosis soft-HIL run",
                "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                "scenario": {
                    "name": scenario.name,
                    "source": scenario.source,
                    "table": scenario.table,
                },
                "seed": scenario.seed,
                "parameters": {
                    "rig": config.to_dict(),
                    "node_config_kwargs": node_kwargs,
                    "node_config": core.config.to_dict(),
                },
                "clock": {
                    "kind": "paced" if config.paced else "lockstep",
                    "dt_us": dt_us,
                    "call_cost_us": config.call_cost_us,
                    "close_guard_us": config.close_guard_us,
                    "epoch_s": getattr(clock, "epoch_s", None),
                    "realtime": realtime,
                },
                "log": {
                    "file": config.log_path.name,
                    "format": config.log_path.suffix.lower().lstrip("."),
                    "received": log.received,
                    "sent": log.sent,
                    "frames": log.received + log.sent,
                },
                "cycles": result.cycles,
                "first_cycle": 0,
                "late_cycles": late_cycles,
                "summary": result.to_json(),
                **run_metadata(),
            },
        )
    return result


def _run_lockstep(
    node: EstimatorNode,
    plant_node: PlantNode,
    clock: LockstepClock,
    n_cycles: int,
    plant_send_ns: NDArray[np.int64],
) -> None:
    dt_us = clock.dt_us
    for n in range(n_cycles):
        t_us = n * dt_us
        clock.set_time_us(t_us)
        # SYNC n (the command of cycle n - 1): the drive applies it, the sensors sample on it.
        node.send_sync(n)
        plant_node.take_commands(t_us)
        plant_send_ns[n] = plant_node.send_sensors(n)
        node.run_cycle(n, sync_sent=True)
        plant_node.advance(n, t_us)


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
) -> bool:
    dt_us = clock.dt_us
    failure: list[BaseException] = []

    def node_loop() -> None:
        try:
            node.run(cycles=n_cycles, realtime=realtime)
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
            # wait for it up to PLANT_SYNC_WAIT_US; when it is late they sample on the last one
            # (and the node finds a second reading of that sample: REPEATED, this one lost).
            until = n * dt_us + PLANT_SYNC_WAIT_US
            plant_node.take_commands(clock.now_us(), timeout_s=clock.recv_timeout_s(until))
            plant_node.prepare(n)
            plant_send_ns[n] = plant_node.transmit()
            plant_node.advance(n, clock.now_us())
            if failure:
                break
        thread.join(timeout=5.0)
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
