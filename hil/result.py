"""What a rig run produced: :class:`RunResult` and the figures drawn from it.

The accuracy over the wire against the offline estimates (the same readings through
:meth:`orthosis.Estimator.run`), the timing, the bus load, the frame counts, the assist figures
and the ``--json`` document of issue 4 item 7 (:meth:`RunResult.to_json`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hil.config import ESTIMATORS, RigConfig
from hil.timing import bus_load_pct, longest_run, percentiles_us
from orthosis import _core
from orthosis.errors import ShapeError
from orthosis.metrics import METRIC_NAMES, knee_metrics
from orthosis.sim.scenarios import Scenario

__all__ = ["HF_CUTOFF_HZ", "HF_LIMIT", "RunResult", "hf_ratio"]

_OFFLINE_KEYS = {"ID": "id", "GRF": "grf", "OBS": "obs"}

#: The stability criterion of the assist loop: RMS of the command above this frequency...
HF_CUTOFF_HZ = 50.0
#: ... below this fraction of its RMS.
HF_LIMIT = 0.01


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
        """Return the node's estimate of every sample it stepped, by sample index.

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
        est = _core.Estimator(self.config.estimator_config(self.scenario))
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
        """Count the samples stepped, the readings rejected as LATE, the samples with one lost."""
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
