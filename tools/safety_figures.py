"""Measured figures of the hazard table (docs/safety.md), on the lockstep clock.

Usage::

    python tools/safety_figures.py            # print the figures as a markdown table
    python tools/safety_figures.py --json     # the same as JSON (what the doc test compares)

The module is also the harness the fault tests use (``tests/test_faults.py``,
``tests/test_supervisor.py``, ``tests/test_safety_properties.py``): :class:`Rig` drives
:class:`orthosis.NodeCore` cycle by cycle with the frames of a simulated sit-to-stand (the
``cop-step`` scenario's sensor samples, encoded with ``orthosis.wire.sample_frames``), feeds the
drive feedback back (the drive applies the last command exactly: ``MotorTorque`` = the previous
command), and lets a test change, drop or add frames per cycle. Every figure here is measured
by running the node, never written down by hand; ``tests/test_safety_doc.py``-style checks in
``tests/test_supervisor.py`` compare the numbers quoted in docs/safety.md with :func:`figures`.

Cycle ``n`` is at ``t_n = n * 1 ms``; a fault "at cycle k" affects the frames of cycle k. A
reaction time of ``m`` cycles means the state changed in the result of cycle ``k + m - 1``
(the first faulty cycle counts as the first millisecond).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import orthosis
from orthosis import _core, wire

#: CAN IDs of the contract (from the DBC).
ENC = wire.frame_id("JointEncoder")
INS = wire.frame_id("Insole")
DRV = wire.frame_id("DriveFeedback")
ESTOP = wire.frame_id("EStop")
LIMIT = wire.frame_id("TorqueLimitRequest")
RE_ENABLE = wire.frame_id("ReEnableRequest")
COMMAND = wire.frame_id("KneeTorqueCommand")
STATUS = wire.frame_id("EstimatorStatus")

#: Cycle period, s.
DT_S = 1e-3
#: Verdict codes by name (``orthosis.NodeCore.VERDICTS``).
VERDICT = {name: code for code, name in enumerate(orthosis.NodeCore.VERDICTS)}

Frame = tuple[int, bytes]


@functools.lru_cache(maxsize=4)
def scenario_run(name: str = "cop-step") -> tuple[np.ndarray, Any, np.ndarray, np.ndarray]:
    """Return a scenario's sensor samples, estimator config, reference and offline OBS torque.

    Parameters
    ----------
    name : str
        Scenario name.

    Returns
    -------
    samples : ndarray, shape (N, 6)
        ``[ankle, knee_flexion, toe_n, heel_n, toe_shear, heel_shear]`` (rad, rad, N, ...).
    config : orthosis.EstimatorConfig
        The scenario's estimator configuration.
    torque_nm : ndarray, shape (N,)
        The reference knee torque (the controller's output), N m.
    offline_obs_nm : ndarray, shape (N,)
        The offline (batch) OBS knee torque, N m.
    """
    from orthosis.sim.runner import run_scenario
    from orthosis.sim.scenarios import load_scenario

    r = run_scenario(load_scenario(name))
    return (
        np.asarray(r.sensors.samples, dtype=float),
        r.scenario.estimator_config(),
        np.asarray(r.truth.torque_nm[:, 1], dtype=float),
        np.asarray(r.estimates["obs"][:, 1], dtype=float),
    )


def encoder_frame(
    ankle_rad: float, knee_rad: float, counter: int, faults: tuple[int, int] = (0, 0)
) -> bytes:
    """Encode the ``counter``-th JointEncoder frame (angles in rad) through the sample encoder.

    The insole frame of the same sample (with zero forces) is not used.
    """
    sample = (ankle_rad, knee_rad, 0.0, 0.0, 0.0, 0.0)
    valid = (not faults[0], not faults[1], True)
    return wire.sample_frames(sample, wire.alive_counter(counter), valid)[0][1]


def insole_frame(forces_n: Iterable[float], counter: int, fault: int = 0) -> bytes:
    """Encode the ``counter``-th Insole frame through the sample encoder.

    ``forces_n`` are ``[toe_n, heel_n, toe_shear, heel_shear]`` (N). The encoder frame of the
    same sample (with zero angles) is not used.
    """
    sample = (0.0, 0.0, *(float(x) for x in forces_n))
    return wire.sample_frames(sample, wire.alive_counter(counter), (True, True, not fault))[1][1]


def drive_frame(motor_nm: float, counter: int, state: int = 1, last_command: int = 15) -> bytes:
    """Encode a DriveFeedback frame (``state`` 1 = ENABLED, 3 = FAULT)."""
    return _core.wire_encode(
        "DriveFeedback",
        {"DriveState": state, "MotorTorque": motor_nm, "LastCommandCounter": last_command},
        wire.alive_counter(counter),
    )


def estop_frame(counter: int = 0) -> Frame:
    """Build an EStop frame (source BUTTON)."""
    return ESTOP, _core.wire_encode("EStop", {"EStopSource": 0}, wire.alive_counter(counter))


def limit_frame(limit_nm: float, counter: int = 0) -> Frame:
    """Build a TorqueLimitRequest frame."""
    return LIMIT, _core.wire_encode(
        "TorqueLimitRequest", {"TorqueLimitRequested": limit_nm}, wire.alive_counter(counter)
    )


def re_enable_frame(request_id: int, counter: int = 0, key: int | None = None) -> Frame:
    """Build a ReEnableRequest frame; a ``key`` other than the contract's gives a wrong-key one."""
    good = _core.wire_encode(
        "ReEnableRequest",
        {"ReEnableKey": _core.WIRE_RE_ENABLE_KEY, "ReEnableRequestId": request_id},
        wire.alive_counter(counter),
    )
    if key is None or key == _core.WIRE_RE_ENABLE_KEY:
        return RE_ENABLE, good
    data = bytearray(good)
    data[2:6] = int(key).to_bytes(4, "little")
    return RE_ENABLE, _core.wire_protect(RE_ENABLE, wire.alive_counter(counter), bytes(data))


def flip_bits(data: bytes, bits: Iterable[int]) -> bytes:
    """Invert the given bit positions (0 = LSB of byte 0) of ``data``."""
    b = bytearray(data)
    for bit in bits:
        b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


@dataclass
class Record:
    """What a run produced, one entry per cycle."""

    state: list[str] = field(default_factory=list)
    fault: list[str] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)
    command_nm: list[float] = field(default_factory=list)
    limit_nm: list[float] = field(default_factory=list)
    id_nm: list[float] = field(default_factory=list)
    grf_nm: list[float] = field(default_factory=list)
    obs_nm: list[float] = field(default_factory=list)
    inputs: list[tuple[bool, bool, bool]] = field(default_factory=list)
    verdicts: list[list[int]] = field(default_factory=list)
    frames_in: int = 0
    results: list[Any] = field(default_factory=list)

    def first(self, what: str, value: str, start: int = 0) -> int | None:
        """First cycle >= ``start`` whose ``what`` (state, fault, mode) equals ``value``."""
        seq = getattr(self, what)
        for n in range(start, len(seq)):
            if seq[n] == value:
                return n
        return None

    def array(self, what: str) -> np.ndarray:
        """Return a per-cycle list as an array."""
        return np.asarray(getattr(self, what), dtype=float)


Injector = Callable[[int, list[Frame]], list[Frame]]


class Rig:
    """Lockstep driver of :class:`orthosis.NodeCore` on a simulated sit-to-stand.

    Parameters
    ----------
    scenario : str
        Scenario whose sensor samples are sent (default ``cop-step``).
    keep_results : bool
        Keep every :class:`orthosis.CycleResult` in :attr:`record` (``results``).
    **config : Any
        Keyword arguments of :class:`orthosis.NodeConfig` (the scenario's estimator config is
        used unless ``estimator`` is given).
    """

    def __init__(
        self, scenario: str = "cop-step", keep_results: bool = False, **config: Any
    ) -> None:
        self.samples, est_cfg, self.reference_nm, self.offline_obs_nm = scenario_run(scenario)
        config.setdefault("estimator", est_cfg)
        self.config = orthosis.NodeConfig(**config)
        self.core = orthosis.NodeCore(self.config)
        self.keep_results = keep_results
        self.record = Record()
        self.command_nm = 0.0
        self.command_counter = 15
        self.n = 0

    @property
    def cycles(self) -> int:
        """Number of samples of the scenario."""
        return int(self.samples.shape[0])

    def genuine(self, n: int) -> list[Frame]:
        """Build the frames the sensors and the drive send for cycle ``n`` (each its ``n``-th)."""
        sample = self.samples[min(n, self.cycles - 1)]
        return [
            *wire.sample_frames(sample, wire.alive_counter(n)),
            (DRV, drive_frame(self.command_nm, n, last_command=self.command_counter)),
        ]

    def step(self, frames: list[Frame], last_call_us: float = 0.0) -> Any:
        """Feed one cycle's frames; records and returns the :class:`orthosis.CycleResult`."""
        res = self.core.cycle(self.n, frames, last_call_us=last_call_us)
        rec = self.record
        rec.frames_in += len(frames)
        rec.state.append(res.state)
        rec.fault.append(res.fault)
        rec.mode.append(res.mode)
        rec.command_nm.append(res.command_nm)
        rec.limit_nm.append(res.limit_nm)
        rec.id_nm.append(res.id_nm)
        rec.grf_nm.append(res.grf_nm)
        rec.obs_nm.append(res.obs_nm)
        rec.inputs.append(res.inputs_valid)
        rec.verdicts.append(list(res.verdicts))
        if self.keep_results:
            rec.results.append(res)
        self.command_nm = res.command_nm
        self.command_counter = res.command[1] & 0x0F
        self.n += 1
        return res

    def run(
        self,
        cycles: int | None = None,
        inject: Injector | None = None,
        call_us: Callable[[int], float] | None = None,
    ) -> Record:
        """Run ``cycles`` cycles (default: the whole scenario) from the current one.

        Parameters
        ----------
        cycles : int, optional
            Number of cycles.
        inject : callable, optional
            ``inject(n, frames) -> frames``: the fault, applied to cycle ``n``'s genuine frames.
        call_us : callable, optional
            ``call_us(n)``: the ``last_call_us`` reported in cycle ``n`` (default 0).
        """
        end = self.cycles if cycles is None else self.n + cycles
        while self.n < end:
            frames = self.genuine(self.n)
            if inject is not None:
                frames = inject(self.n, frames)
            self.step(frames, 0.0 if call_us is None else call_us(self.n))
        return self.record


def silence(target: int, start: int, length: int | None = None) -> Injector:
    """Remove every frame of ``target`` from cycle ``start`` for ``length`` cycles."""

    def inject(n: int, frames: list[Frame]) -> list[Frame]:
        if n >= start and (length is None or n < start + length):
            return [f for f in frames if f[0] != target]
        return frames

    return inject


def replace(
    target: int, start: int, make: Callable[[int, bytes], bytes], length: int | None = None
) -> Injector:
    """Replace the data of ``target`` frames by ``make(n, data)`` from ``start``."""

    def inject(n: int, frames: list[Frame]) -> list[Frame]:
        if n >= start and (length is None or n < start + length):
            return [(i, make(n, d)) if i == target else (i, d) for i, d in frames]
        return frames

    return inject


def random_faults(seed: int, drop: float, corrupt: float) -> Injector:
    """Drop and corrupt frames at random (seeded).

    Each input frame is dropped with probability ``drop``, and one random bit of each kept frame
    is flipped with probability ``corrupt``, independently per frame.
    """
    rng = np.random.default_rng(seed)

    def inject(n: int, frames: list[Frame]) -> list[Frame]:
        out: list[Frame] = []
        for i, d in frames:
            u = rng.random(2)
            if u[0] < drop:
                continue
            if u[1] < corrupt:
                d = flip_bits(d, [int(rng.integers(0, 64))])
            out.append((i, d))
        return out

    return inject


# --- Measurements --------------------------------------------------------------------------------

#: Cycle the faults of the figures start at: 1.0 s, mid-rise (flexion 75 deg, knee torque
#: 213 N m, command about 80 N m in cop-step).
MID_RISE = 1000
#: A cycle while seated and assisting (0.45 s: the assist is on since 0.25 s, torque ~0).
SEATED = 450
#: A cycle while standing (2.5 s).
STANDING = 2500


def reaction(
    rig_kw: dict[str, Any], inject: Injector, start: int, cycles: int = 700
) -> dict[str, Any]:
    """Run until ``start + cycles`` with a fault from ``start`` and time the reaction.

    The first cycles of each state, and when the command reached zero.

    Returns
    -------
    dict
        ``degraded_ms``, ``safe_stop_ms`` (reaction times, ms, counting the first faulty cycle
        as 1 ms; None if never), ``fault``, ``command_at_stop_nm``, ``zero_ms`` (from the safe
        stop to the command being exactly zero, ms), ``max_step_nm`` (largest per-cycle change).
    """
    rig = Rig(**rig_kw)
    rec = rig.run(start + cycles, inject)
    deg = rec.first("state", "DEGRADED", start)
    stop = rec.first("state", "SAFE_STOP", start)
    out: dict[str, Any] = {
        "degraded_ms": None if deg is None else deg - start + 1,
        "safe_stop_ms": None if stop is None else stop - start + 1,
        "fault": None if stop is None else rec.fault[stop],
        "command_at_stop_nm": None,
        "zero_ms": None,
        "max_step_nm": float(np.abs(np.diff(rec.array("command_nm"))).max()),
    }
    if stop is not None:
        c = rec.array("command_nm")
        out["command_at_stop_nm"] = float(c[stop - 1])
        zero = np.nonzero(c[stop:] == 0.0)[0]
        out["zero_ms"] = None if zero.size == 0 else int(zero[0]) + 1
    return out


def loss_and_corruption(seed: int = 5, drop: float = 0.05, corrupt: float = 0.01) -> dict[str, Any]:
    """cop-step with random frame loss and corruption against the clean run.

    Returns
    -------
    dict
        ``states`` seen, ``safe_stop`` (bool), RMS and largest differences of ID, GRF, OBS (N m),
        the frames lost and rejected.
    """
    clean = Rig().run()
    faulty_rig = Rig()
    faulty = faulty_rig.run(inject=random_faults(seed, drop, corrupt))
    out: dict[str, Any] = {
        "states": sorted(set(faulty.state)),
        "safe_stop": "SAFE_STOP" in faulty.state,
        "frames_sent": 3 * faulty_rig.cycles,
        "frames_received": faulty.frames_in,
        "frames_rejected": int(sum(v != 0 for vs in faulty.verdicts for v in vs)),
    }
    for name in ("id_nm", "grf_nm", "obs_nm"):
        d = faulty.array(name) - clean.array(name)
        out[f"{name[:-3]}_rms_nm"] = float(np.sqrt(np.mean(d**2)))
        out[f"{name[:-3]}_max_nm"] = float(np.abs(d).max())
    return out


def delay_burst(target: int, start: int, delay_cycles: int) -> Injector:
    """Deliver every ``target`` frame from cycle ``start`` on ``delay_cycles`` cycles late."""
    held: dict[int, list[Frame]] = {}

    def inject(n: int, frames: list[Frame]) -> list[Frame]:
        out = []
        for f in frames:
            if f[0] == target and n >= start:
                held.setdefault(n + delay_cycles, []).append(f)
            else:
                out.append(f)
        return held.pop(n, []) + out

    return inject


def knee_drift(rate_rad_s: float, start: int = MID_RISE) -> Injector:
    """Make the knee encoder drift away from the truth at ``rate_rad_s`` from ``start``."""
    s = samples()

    def make(n: int, d: bytes) -> bytes:
        return encoder_frame(s[n, 0], s[n, 1] + rate_rad_s * (n - start + 1) * DT_S, n)

    return replace(ENC, start, make)


def drift_effect(rate_rad_s: float, cycles: int = 700) -> dict[str, Any]:
    """Measure a slow knee-encoder drift.

    The reaction, and the command's deviation from the clean run while the drift lasts
    undetected (the residual risk of a plausible, slowly wrong sensor).
    """
    out = reaction({}, knee_drift(rate_rad_s), MID_RISE, cycles)
    clean = Rig().run(MID_RISE + cycles)
    rec = Rig().run(MID_RISE + cycles, knee_drift(rate_rad_s))
    end = MID_RISE + cycles
    stop = rec.first("state", "SAFE_STOP", MID_RISE)
    upto = end if stop is None else stop
    d = rec.array("command_nm")[MID_RISE:upto] - clean.array("command_nm")[MID_RISE:upto]
    out["command_deviation_nm"] = float(np.abs(d).max()) if d.size else 0.0
    return out


def re_enable_timing() -> dict[str, Any]:
    """Time a re-enable.

    The insole is silent for 50 ms mid-rise, the re-enable comes at 2.1 s (standing): the cycles
    to STANDBY and to ASSIST after the re-enable frame.
    """
    at = 2100

    def inject(n: int, frames: list[Frame]) -> list[Frame]:
        frames = silence(INS, MID_RISE, 50)(n, frames)
        return [*frames, re_enable_frame(42)] if n == at else frames

    rec = Rig().run(None, inject)
    standby = rec.first("state", "STANDBY", at)
    assist = rec.first("state", "ASSIST", at)
    return {
        "standby_ms": None if standby is None else standby - at,
        "assist_ms": None if assist is None else assist - at,
    }


def phases() -> dict[str, dict[str, float]]:
    """Summarise the clean cop-step run by phase.

    Knee flexion, reference knee torque and command ranges, and the share of cycles where a
    fault would get the rising safe-stop ramp.
    """
    s, _, ref, _ = scenario_run("cop-step")
    rec = Rig().run()
    c = rec.array("command_nm")
    flex = np.degrees(s[:, 1])
    thr = float(orthosis.NodeConfig().to_dict()["support_threshold_nm"])
    spans = {
        "seated (0.25-0.55 s)": (250, 550),
        "rising (0.55-1.6 s)": (550, 1600),
        "end of rise (1.6-2.0 s)": (1600, 2000),
        "standing (2.0-3.0 s)": (2000, 3001),
    }
    out: dict[str, dict[str, float]] = {}
    for name, (a, b) in spans.items():
        supported = np.abs(c[a:b]) >= thr
        out[name] = {
            "flexion_min_deg": float(flex[a:b].min()),
            "flexion_max_deg": float(flex[a:b].max()),
            "torque_max_nm": float(np.abs(ref[a:b]).max()),
            "command_max_nm": float(np.abs(c[a:b]).max()),
            "rising_ramp_share": float(supported.mean()),
        }
    return out


def gate_margins(draws: int = 200, seed: int = 1) -> dict[str, dict[str, float]]:
    """Measure what the divergence and plausibility gates face without a fault.

    The peaks over the four scenarios (offline estimates of the same readings) and over a Monte
    Carlo of ``draws`` estimator models with Table 1's masses, inertias and lengths off by up to
    +-20 % (``mismatch`` scenario), against each gate.
    """
    from orthosis.sim.montecarlo import draw_bodies
    from orthosis.sim.runner import estimate, run_scenario, sense, simulate_truth
    from orthosis.sim.scenarios import load_scenario

    th = orthosis.NodeConfig().to_dict()
    peaks: dict[str, list[float]] = {k: [] for k in ("innovation", "z", "z_rate")}
    mc: dict[str, list[float]] = {k: [] for k in ("innovation", "z", "z_rate")}
    force_bw: list[float] = []
    speed: list[float] = []

    def add(to: dict[str, list[float]], e: dict[str, Any]) -> None:
        z = np.asarray(e["disturbance"])
        to["innovation"].append(float(np.abs(e["innovation"][e["obs_updated"]]).max()))
        to["z"].append(float(np.abs(z).max()))
        to["z_rate"].append(float(np.abs(np.diff(z, axis=0)).max() / DT_S))

    for name in ("noise", "mismatch", "cop-step", "initial-angles"):
        r = run_scenario(load_scenario(name))
        add(peaks, r.estimates)
        s = np.asarray(r.sensors.samples)
        cfg = r.scenario.estimator_config()
        b = cfg.body
        bw = (b.m1 + b.m2 + b.m3 + cfg.foot.mass) * b.g
        force_bw += [float((s[:, 2] + s[:, 3]).min() / bw), float((s[:, 2] + s[:, 3]).max() / bw)]
        speed.append(float(np.abs(np.diff(s[:, :2], axis=0)).max() / DT_S))
    sc = load_scenario("mismatch")
    truth = simulate_truth(sc)
    sensors = sense(sc, truth)
    bodies, _ = draw_bodies(sc.estimator_body(), draws, seed)
    for body in bodies:
        e, _ = estimate(sc.estimator_config(body), sensors)
        add(mc, e)
    lo, hi = th["normal_force_body_weights"]
    return {
        "innovation_rad": {
            "gate": th["innovation_gate_rad"],
            "scenarios": max(peaks["innovation"]),
            "monte_carlo": max(mc["innovation"]),
        },
        "disturbance_nm": {
            "gate": th["max_disturbance_nm"],
            "scenarios": max(peaks["z"]),
            "monte_carlo": max(mc["z"]),
        },
        "disturbance_rate_nm_s": {
            "gate": th["max_disturbance_rate_nm_s"],
            "scenarios": max(peaks["z_rate"]),
            "monte_carlo": max(mc["z_rate"]),
        },
        "normal_force_min_bw": {"gate": lo, "scenarios": min(force_bw)},
        "normal_force_max_bw": {"gate": hi, "scenarios": max(force_bw)},
        "joint_speed_rad_s": {"gate": th["max_joint_speed_rad_s"], "scenarios": max(speed)},
    }


def figures() -> dict[str, Any]:
    """Every figure docs/safety.md quotes, measured now (a few seconds)."""
    f: dict[str, Any] = {}
    f["insole_silence_mid_rise"] = reaction({}, silence(INS, MID_RISE), MID_RISE)
    f["encoder_silence_mid_rise"] = reaction({}, silence(ENC, MID_RISE), MID_RISE)
    f["drive_silence_mid_rise"] = reaction({}, silence(DRV, MID_RISE), MID_RISE)
    f["insole_silence_seated"] = reaction({}, silence(INS, SEATED), SEATED)
    f["insole_silence_standing"] = reaction({}, silence(INS, STANDING), STANDING, cycles=400)
    frozen = wire.alive_counter(MID_RISE - 1)
    f["encoder_stuck_counter"] = reaction(
        {}, replace(ENC, MID_RISE, lambda n, d: _core.wire_protect(ENC, frozen, d)), MID_RISE
    )
    f["encoder_delay_2ms"] = reaction({}, delay_burst(ENC, MID_RISE, 2), MID_RISE)
    f["insole_corrupt_all"] = reaction(
        {}, replace(INS, MID_RISE, lambda n, d: flip_bits(d, [20])), MID_RISE
    )
    f["insole_fault_flag"] = reaction(
        {},
        replace(INS, MID_RISE, lambda n, d: insole_frame(samples()[n, 2:], n, fault=1)),
        MID_RISE,
    )
    f["insole_implausible"] = reaction(
        {},
        replace(INS, MID_RISE, lambda n, d: insole_frame((700.0, 1800.0, 0.0, 0.0), n)),
        MID_RISE,
    )
    f["encoder_jump"] = reaction(
        {},
        replace(
            ENC, MID_RISE, lambda n, d: encoder_frame(samples()[n, 0] + 0.1, samples()[n, 1], n)
        ),
        MID_RISE,
    )
    f["encoder_drift_2rad_s"] = reaction({}, knee_drift(2.0), MID_RISE)
    f["encoder_drift_0p5rad_s"] = drift_effect(0.5)
    f["drive_fault"] = reaction(
        {}, replace(DRV, MID_RISE, lambda n, d: drive_fault_frame(d, n), length=1), MID_RISE
    )
    f["estop_mid_rise"] = reaction({}, add_frames(MID_RISE, [estop_frame()]), MID_RISE)
    f["overrun"] = overrun_reaction()
    f["re_enable"] = re_enable_timing()
    f["loss_and_corruption"] = loss_and_corruption()
    f["phases"] = phases()
    f["gate_margins"] = gate_margins()
    f["thresholds"] = {k: v for k, v in orthosis.NodeConfig().to_dict().items() if k != "estimator"}
    return f


def samples() -> np.ndarray:
    """Return the cop-step samples (cached)."""
    return scenario_run("cop-step")[0]


#: Kept for the tests' spelling.
Rig_samples = samples


def drive_fault_frame(data: bytes, n: int) -> bytes:
    """Re-encode the drive feedback ``data`` with DriveState FAULT."""
    sig = _core.wire_decode(DRV, data)
    return drive_frame(
        float(sig["MotorTorque"]), n, state=3, last_command=int(sig["LastCommandCounter"])
    )


def add_frames(at: int, extra: list[Frame]) -> Injector:
    """Append ``extra`` frames to cycle ``at``."""

    def inject(n: int, frames: list[Frame]) -> list[Frame]:
        return frames + extra if n == at else frames

    return inject


def overrun_reaction() -> dict[str, Any]:
    """Core calls over budget from mid-rise: the reaction time (ms) to SAFE_STOP OVERRUN."""
    rig = Rig()
    rec = rig.run(MID_RISE + 100, call_us=lambda n: 800.0 if n >= MID_RISE else 5.0)
    stop = rec.first("state", "SAFE_STOP", MID_RISE)
    return {
        "safe_stop_ms": None if stop is None else stop - MID_RISE + 1,
        "fault": None if stop is None else rec.fault[stop],
        "command_at_stop_nm": float(rec.command_nm[stop - 1]) if stop is not None else None,
    }


# --- The generated part of docs/safety.md ---------------------------------------------------------

DOC = Path(__file__).resolve().parent.parent / "docs" / "safety.md"
BEGIN = "<!-- safety_figures:begin (generated by tools/safety_figures.py --write; do not edit) -->"
END = "<!-- safety_figures:end -->"


def _ms(x: Any) -> str:
    return "-" if x is None else f"{x} ms"


def _nm(x: Any) -> str:
    return "-" if x is None else f"{x + 0.0:.1f} N m".replace("-0.0 ", "0.0 ")


def _stop(v: dict[str, Any]) -> str:
    parts = []
    if v.get("degraded_ms") is not None:
        parts.append(f"DEGRADED {_ms(v['degraded_ms'])}")
    parts.append(f"SAFE_STOP {v['fault']} {_ms(v['safe_stop_ms'])}")
    if v.get("zero_ms") is not None:
        parts.append(f"zero {_ms(v['zero_ms'])} later (from {_nm(v['command_at_stop_nm'])})")
    return "; ".join(parts)


def render(f: dict[str, Any]) -> str:
    """Render the generated section of docs/safety.md: the hazard and the phase tables."""
    lc = f["loss_and_corruption"]
    max_step = max(
        v["max_step_nm"] for v in f.values() if isinstance(v, dict) and "max_step_nm" in v
    )
    slow = f["encoder_drift_0p5rad_s"]
    th = f["thresholds"]
    rows = [
        (
            "H1 Loss of support mid-rise: an input goes silent",
            "sensor or drive node, cable, connector or bus-off; a silenced sender",
            "per-input timeout: no accepted frame in a cycle",
            "1-3 ms: hold the forces / predict the angles; 4 ms: DEGRADED (gain ramps down "
            "10 %/10 ms); 10 ms: SAFE_STOP, command ramps to zero, latched",
            "insole: "
            + _stop(f["insole_silence_mid_rise"])
            + "<br>encoder: "
            + _stop(f["encoder_silence_mid_rise"])
            + "<br>drive feedback: "
            + _stop(f["drive_silence_mid_rise"]),
            "the wearer loses the assist over 300 ms and must take the load over (H9)",
        ),
        (
            "H2 A wrong torque from corrupted frames",
            "EMI, bit errors, a faulty transceiver",
            "CRC-8/SAE-J1850 over the data ID and bytes 1..7: every 1- and 2-bit error of a "
            "frame (tested exhaustively); then DBC range and plausibility",
            "frame not used (as if lost); sustained: SAFE_STOP INVALID",
            "every frame corrupted: "
            + _stop(f["insole_corrupt_all"])
            + f"<br>5 % loss + 1 % corruption: no safe stop; OBS RMS {lc['obs_rms_nm']:.2f} N m, "
            f"max {lc['obs_max_nm']:.2f} N m; GRF RMS {lc['grf_rms_nm']:.2f} N m, max "
            f"{lc['grf_max_nm']:.2f} N m; ID max {lc['id_max_nm']:.2f} N m",
            "a random multi-bit error passes the CRC with probability 1/256 and then has to pass "
            "the range and plausibility checks",
        ),
        (
            "H3 Stale data used as current",
            "a stuck sender (frozen counter), a delayed or reordered stream",
            "alive counter: repetition, wrong sequence; the counter's age against the cycle (LATE)",
            "frame not used; sustained: SAFE_STOP",
            "stuck counter: "
            + _stop(f["encoder_stuck_counter"])
            + "<br>encoder 2 ms late: "
            + _stop(f["encoder_delay_2ms"]),
            "a latency that is constant from the start cannot be told from a counter offset "
            "(no time stamps in the frames)",
        ),
        (
            "H4 Frames from the wrong sender",
            "masquerade, misrouting, a babbling node, unknown IDs",
            "CRC over the data ID (a frame protected for another ID fails); the node's own "
            "IDs (UNEXPECTED_ID); IDs outside the contract (UNKNOWN_ID); length",
            "frame not used; the estimates are bit-identical to a run without it (tested)",
            "-",
            "a node that protects frames for an ID not its own is caught only by plausibility "
            "and divergence (H5, H6)",
        ),
        (
            "H5 Implausible sensor values",
            "sensor fault (flagged or not), an angle jump, a broken load cell",
            "sensor fault flags; total normal force outside "
            f"{th['normal_force_body_weights'][0]}..{th['normal_force_body_weights'][1]} body "
            f"weights; angle change above {th['max_joint_speed_rad_s']:.0f} rad/s",
            "frame not used; sustained: SAFE_STOP INVALID / IMPLAUSIBLE_INPUT / DIVERGENCE",
            "fault flag: "
            + _stop(f["insole_fault_flag"])
            + "<br>5 body weights: "
            + _stop(f["insole_implausible"])
            + "<br>0.1 rad angle offset: "
            + _stop(f["encoder_jump"]),
            "wrong but plausible values: H6",
        ),
        (
            "H6 The estimate drifts off (plausible but wrong frames, model error)",
            "an encoder drifting, a biased insole, a diverging observer",
            f"innovation above {th['innovation_gate_rad']} rad for "
            f"{th['innovation_cycles']} updated cycles; |z^| > {th['max_disturbance_nm']:.0f} "
            f"N m; |dz^/dt| > {th['max_disturbance_rate_nm_s']:.0f} N m/s; covariance not SPD "
            "or state not finite (NON_FINITE)",
            "SAFE_STOP DIVERGENCE",
            "knee encoder drifting at 2 rad/s: "
            + _stop(f["encoder_drift_2rad_s"])
            + "<br>at 0.5 rad/s: "
            + ("not detected within 700 ms" if slow["safe_stop_ms"] is None else _stop(slow))
            + f"; the command then differs by up to {slow['command_deviation_nm']:.1f} N m",
            "a slow drift or an insole bias inside the plausible range is not detected: the "
            "command stays within the limits (H7) but follows the wrong estimate",
        ),
        (
            "H7 Excessive or abrupt torque",
            "any estimator error, a wrong configuration, a request over the bus",
            "command shaper, every cycle",
            f"|c| <= limit in force <= hard limit {th['hard_limit_nm']:.0f} N m (a bus request "
            f"can only lower it, and it falls at the rate limit); |dc/dt| <= "
            f"{th['rate_limit_nm_per_s']:.0f} N m/s; extension torque cut to zero at the "
            "extension end stop (-2 deg flexion, over 10 deg), flexion torque at 130 deg",
            f"largest per-cycle change in every run above: {max_step:.2f} N m"
            " (property tests: never above the limit)",
            "120 N m is below the knee torque of the rise (231 N m) but not harmless against "
            "the wearer's intent; the limit is a configuration of the device",
        ),
        (
            "H8 The drive, the operator or the computer fails",
            "drive fault, e-stop, CPU overload",
            "DriveState FAULT; an e-stop frame; core call over "
            f"{th['cycle_budget_us']:.0f} us {th['overrun_cycles']} times in 64 cycles",
            "SAFE_STOP at once (DRIVE_FAULT, ESTOP with the 50 ms ramp, OVERRUN)",
            "drive fault: "
            + _stop(f["drive_fault"])
            + "<br>e-stop: "
            + _stop(f["estop_mid_rise"])
            + f"<br>overrun: SAFE_STOP {f['overrun']['fault']} {_ms(f['overrun']['safe_stop_ms'])}",
            "an e-stop mid-rise drops the support in 50 ms: the operator's choice",
        ),
        (
            "H9 The safe stop itself drops the wearer mid-rise",
            "any safe stop while the wearer relies on the assist",
            "|command| >= "
            f"{th['support_threshold_nm']:.0f} N m at the fault (the support the wearer gets)",
            f"ramp to zero over {th['safe_stop_ramp_rising_s'] * 1e3:.0f} ms instead of "
            f"{th['safe_stop_ramp_static_s'] * 1e3:.0f} ms (table below)",
            "seated: "
            + _stop(f["insole_silence_seated"])
            + "<br>standing: "
            + _stop(f["insole_silence_standing"]),
            "during the 300 ms the command is the last valid one decaying, not a fresh estimate",
        ),
        (
            "H10 Unintended restart of the assist",
            "a glitch, a stray or forged re-enable frame",
            "latched safe stop; re-enable frame with key 0x414E4552 (wrong key: RANGE) and its "
            "own E2E protection",
            f"filters restart; self-check {th['self_check_cycles']} consecutive healthy cycles "
            f"at zero command (after the ramp); STANDBY {th['startup_cycles']} cycles; gain "
            f"ramps in over {th['degraded_ramp_s'] * 1e3:.0f} ms",
            f"STANDBY {_ms(f['re_enable']['standby_ms'])} and ASSIST "
            f"{_ms(f['re_enable']['assist_ms'])} after the re-enable frame; a failed "
            "self-check latches SELF_CHECK_FAILED",
            "the HMI must make sure the wearer is ready (seated or standing still)",
        ),
    ]
    out = [
        "| hazard | cause | detection | reaction | measured (lockstep, cop-step, fault at 1.0 s) "
        "| residual risk |",
        "|---|---|---|---|---|---|",
    ]
    out += ["| " + " | ".join(cell.replace("|", "\\|") for cell in r) + " |" for r in rows]
    out += [
        "",
        "Phases of the `cop-step` sit-to-stand without faults (what a safe stop there meets):",
        "",
        "| phase | knee flexion (deg) | max reference knee torque (N m) | max command (N m) "
        "| cycles with the 300 ms ramp |",
        "|---|---|---|---|---|",
    ]
    for name, p in f["phases"].items():
        out.append(
            f"| {name} | {p['flexion_min_deg']:.1f} - {p['flexion_max_deg']:.1f} | "
            f"{p['torque_max_nm']:.1f} | {p['command_max_nm']:.1f} | "
            f"{100 * p['rising_ramp_share']:.0f} % |"
        )
    out += [
        "",
        "What the gates face without a fault: the peaks over the four scenarios, and over 200 "
        "estimator models with Table 1's masses, inertias and lengths off by up to +-20 % "
        "(`mismatch`, seed 1):",
        "",
        "| quantity | gate | peak, 4 scenarios | peak, 200 mismatched models |",
        "|---|---|---|---|",
    ]
    for name, g in f["gate_margins"].items():
        mc = g.get("monte_carlo")
        out.append(
            f"| {name} | {g['gate']:.4g} | {g['scenarios']:.4g} | "
            f"{'-' if mc is None else f'{mc:.4g}'} |"
        )
    return "\n".join(out) + "\n"


def write_doc(text: str, check: bool) -> int:
    """Put ``text`` between the markers of docs/safety.md (or check that it is there)."""
    doc = DOC.read_text()
    a, b = doc.index(BEGIN) + len(BEGIN), doc.index(END)
    new = doc[:a] + "\n" + text + doc[b:]
    if check:
        if new != doc:
            print("docs/safety.md is out of date: run python tools/safety_figures.py --write")
            return 1
        return 0
    DOC.write_text(new)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Print the figures (markdown or JSON), or write/check docs/safety.md."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--write", action="store_true", help="update docs/safety.md")
    p.add_argument("--check", action="store_true", help="exit 1 if docs/safety.md is stale")
    a = p.parse_args(argv)
    f = figures()
    if a.json:
        print(json.dumps(f, indent=2, sort_keys=True))
        return 0
    if a.write or a.check:
        return write_doc(render(f), check=a.check)
    print(render(f))
    return 0


if __name__ == "__main__":
    sys.exit(main())
