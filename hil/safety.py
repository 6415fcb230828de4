"""The measured figures of the hazard table (docs/safety.md), on the rig in lockstep.

Every figure is measured by running the rig (:mod:`hil.rig`: the plant node replaying the
``cop-step`` sit-to-stand, the knee drive with its 3 ms lag and watchdog, python-can's virtual
bus, the estimator node) with a fault of the rig's vocabulary (:mod:`hil.faults`, the
``--fault`` specs of ``python -m hil run``) from 1.0 s, mid-rise: never written down by hand.
:func:`figures` measures them, :func:`render` writes the generated section of docs/safety.md,
and ``tests/test_supervisor.py`` checks that the page is what :func:`render` gives now.
``python tools/safety_figures.py --write`` regenerates the page.

Cycle ``n`` is at ``t_n = n * 1 ms``; a fault "at cycle k" affects the frames of cycle k. A
reaction time of ``m`` cycles means the state changed in the result of cycle ``k + m - 1``
(the first faulty cycle counts as the first millisecond).

Sample time (issue 11): the node is the bus's time master, every reading goes into the sample
whose SYNC it echoes, and each sample is stepped once, in sample order, when all its readings are
in or when it leaves the delay horizon ``H`` (``delay_horizon_cycles``). The supervisor counts bad
samples as they are stepped, so a reading that never comes is counted ``H`` cycles after its SYNC
and the ladder reacts ``H`` ms later than at arrival time. The estimate figures compare the node's
estimate of each *sample* with the clean run's estimate of the same sample (whatever the cycle it
was stepped in): a delay costs latency, which these differences leave out and the estimate age
and the held command show.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import orthosis
from hil.rig import Record, lockstep, lockstep_record

__all__ = [
    "FIGURE_FAULTS",
    "FIGURE_OPTIONS",
    "MID_RISE",
    "SEATED",
    "STANDING",
    "figures",
    "largest_horizon",
    "main",
    "render",
]

#: Cycle period, s.
DT_S = 1e-3
#: Cycle the faults of the figures start at: 1.0 s, mid-rise (flexion 75 deg, knee torque
#: 213 N m, command about 80 N m in cop-step).
MID_RISE = 1000
#: A cycle while seated and assisting (0.45 s: the assist is on since 0.25 s, torque ~0).
SEATED = 450
#: A cycle while standing (2.5 s).
STANDING = 2500

#: The faults of the reaction figures, as ``--fault`` specs: figure name -> (start cycle, specs).
#: The overrun makes the calls from 0.999 s slow, since the node reports a call's duration to the
#: core in the cycle after it (the first report at 1.0 s). A stuck alive counter keeps the counter
#: of the frame of 0.999 s.
FIGURE_FAULTS: dict[str, tuple[int, tuple[str, ...]]] = {
    "insole_silence_mid_rise": (MID_RISE, ("silence:insole@1s",)),
    "encoder_silence_mid_rise": (MID_RISE, ("silence:encoder@1s",)),
    "drive_silence_mid_rise": (MID_RISE, ("silence:drive@1s",)),
    "insole_silence_mid_rise_h8": (MID_RISE, ("silence:insole@1s",)),
    "encoder_silence_mid_rise_h8": (MID_RISE, ("silence:encoder@1s",)),
    "insole_silence_seated": (SEATED, ("silence:insole@450ms",)),
    "insole_silence_standing": (STANDING, ("silence:insole@2.5s",)),
    "encoder_delay_2ms": (MID_RISE, ("delay=2ms:encoder@1s",)),
    "all_delay_3ms_burst": (1100, ("delay=3ms:all@1.1s+10ms",)),
    "encoder_constant_latency_2ms": (0, ("delay=2ms:encoder@0s",)),
    "reorder_5_percent": (0, ("reorder:0.05",)),
    "encoder_delay_10ms": (MID_RISE, ("delay=10ms:encoder@1s",)),
    "encoder_delay_10ms_h8": (MID_RISE, ("delay=10ms:encoder@1s",)),
    "encoder_repeated": (MID_RISE, ("repeat:encoder@1s",)),
    "drive_delay_9ms": (MID_RISE, ("delay=9ms:drive@1s",)),
    "encoder_stuck_counter": (MID_RISE, ("freeze:encoder@999ms",)),
    "insole_corrupt_all": (MID_RISE, ("corrupt:insole@1s",)),
    "insole_fault_flag": (MID_RISE, ("set=InsoleFault=1:insole@1s",)),
    "insole_implausible": (
        MID_RISE,
        ("set=ToeNormalForce=700,HeelNormalForce=1800,ToeShearForce=0,HeelShearForce=0:insole@1s",),
    ),
    "encoder_jump": (MID_RISE, ("offset=AnkleAngle+0.1:encoder@1s",)),
    "encoder_drift_2rad_s": (MID_RISE, ("drift=KneeFlexion+2/s:encoder@1s",)),
    "encoder_drift_0p5rad_s": (MID_RISE, ("drift=KneeFlexion+0.5/s:encoder@1s",)),
    "drive_fault": (MID_RISE, ("set=DriveState=FAULT:drive@1s+1ms",)),
    "estop_mid_rise": (MID_RISE, ("send=EStop:drive@1s+1ms",)),
    "overrun": (MID_RISE, ("overrun=800us@999ms",)),
    "re_enable": (
        2100,
        ("silence:insole@1s+50ms", "send=ReEnableRequest,ReEnableRequestId=42:drive@2.1s+1ms"),
    ),
    "loss_and_corruption": (0, ("drop:0.05", "corrupt:0.01")),
}

#: The node settings of a figure that are not the defaults (:class:`orthosis.NodeConfig`
#: keywords; ``RigConfig(node_options=...)`` in :func:`hil.runner.run`). The ``_h8`` figures run
#: at the largest delay horizon (:func:`largest_horizon`, checked by :func:`figures`).
FIGURE_OPTIONS: dict[str, tuple[tuple[str, Any], ...]] = {
    "insole_silence_mid_rise_h8": (("delay_horizon_cycles", 8),),
    "encoder_silence_mid_rise_h8": (("delay_horizon_cycles", 8),),
    "encoder_delay_10ms_h8": (("delay_horizon_cycles", 8),),
}

#: The figures of a delay, a reordering or a repetition that the node absorbs: measured for what
#: they cost (:func:`latency_effect`), not for a reaction.
LATENCY_FIGURES: frozenset[str] = frozenset(
    {
        "encoder_delay_2ms",
        "all_delay_3ms_burst",
        "encoder_constant_latency_2ms",
        "reorder_5_percent",
        "encoder_repeated",
    }
)

#: Every core call but the overrun's costs this much simulated time, us (well within budget).
CALL_COST_US = 5.0


def largest_horizon() -> int:
    """Return the largest ``delay_horizon_cycles`` :class:`orthosis.NodeConfig` accepts (8)."""
    h = int(orthosis.NodeConfig().delay_horizon_cycles)
    while h < 255:
        try:
            orthosis.NodeConfig(delay_horizon_cycles=h + 1)
        except orthosis.ParameterError:
            return h
        h += 1
    return h


def _options(name: str) -> dict[str, Any]:
    return dict(FIGURE_OPTIONS.get(name, ()))


def _by_sample(rec: Record) -> dict[int, tuple[float, float, float]]:
    """Return the node's (ID, GRF, OBS) knee torque of each sample it stepped, by sample."""
    return {int(row[0]): tuple(row[3]) for row in rec.history.stepped}


def sample_differences(faulty: Record, clean: Record) -> NDArray[np.float64]:
    """``|faulty - clean|`` of ID, GRF and OBS per sample both runs stepped, shape (N, 3), N m."""
    a, b = _by_sample(faulty), _by_sample(clean)
    common = sorted(set(a) & set(b))
    if not common:
        return np.zeros((0, 3))
    return np.abs(np.array([a[s] for s in common]) - np.array([b[s] for s in common]))


def reaction(
    specs: tuple[str, ...], start: int, cycles: int = 700, **options: Any
) -> dict[str, Any]:
    """Run until ``start + cycles`` with the faults `specs` and time the reaction.

    The first cycles of each state, when the command reached zero, and how it held before.

    Parameters
    ----------
    specs : tuple of str
        ``--fault`` specs.
    start : int
        The first faulty cycle.
    cycles : int
        Cycles run after `start`.
    **options
        :class:`orthosis.NodeConfig` keywords (``delay_horizon_cycles``).

    Returns
    -------
    dict
        ``degraded_ms``, ``safe_stop_ms`` (reaction times, ms, counting the first faulty cycle
        as 1 ms; None if never), ``fault``, ``command_at_stop_nm``, ``zero_ms`` (from the safe
        stop to the command being exactly zero, ms), ``max_step_nm`` (largest per-cycle change),
        ``held_ms`` (the first cycle from `start` whose command holds, ms; None if none),
        ``held_to_stop`` (the command held in every cycle from then to the safe stop) and
        ``hold_growth_nm`` (the largest increase of ``|command|`` from the cycle before
        `start` to the safe stop: <= 0 when the held command never grows).
    """
    rec = lockstep_record(*specs, cycles=start + cycles, call_cost_us=CALL_COST_US, **options)
    return _reaction_of(rec, start)


def _reaction_of(rec: Record, start: int) -> dict[str, Any]:
    """Return the :func:`reaction` figures of a run whose fault starts at cycle `start`."""
    deg = rec.first("state", "DEGRADED", start)
    stop = rec.first("state", "SAFE_STOP", start)
    c = rec.array("command_nm")
    held = np.asarray(rec.held, dtype=bool)
    first_held = next((n for n in range(start, len(held)) if held[n]), None)
    end = len(c) if stop is None else stop + 1
    out: dict[str, Any] = {
        "degraded_ms": None if deg is None else deg - start + 1,
        "safe_stop_ms": None if stop is None else stop - start + 1,
        "fault": None if stop is None else rec.fault[stop],
        "command_at_stop_nm": None,
        "zero_ms": None,
        "max_step_nm": float(np.abs(np.diff(c)).max()),
        "recovered_ms": (
            None
            if deg is None or stop is not None
            else next(
                (n - start + 1 for n in range(deg, len(rec.state)) if rec.state[n] == "ASSIST"),
                None,
            )
        ),
        "held_ms": None if first_held is None else first_held - start + 1,
        "held_to_stop": bool(
            first_held is not None and stop is not None and held[first_held:stop].all()
        ),
        "hold_growth_nm": float(np.diff(np.abs(c[max(start - 1, 0) : end])).max()),
    }
    if stop is not None:
        out["command_at_stop_nm"] = float(c[stop - 1])
        zero = np.nonzero(c[stop:] == 0.0)[0]
        out["zero_ms"] = None if zero.size == 0 else int(zero[0]) + 1
    return out


def latency_effect(specs: tuple[str, ...], start: int, **options: Any) -> dict[str, Any]:
    """Measure what a delay, a reordering or a repetition the node absorbs costs (whole run).

    Returns
    -------
    dict
        The :func:`reaction` keys, and ``max_sample_difference_nm`` (the largest difference of
        ID, GRF or OBS against the clean run's estimate of the same sample, N m),
        ``samples_compared``, ``estimate_age_max`` (cycles, from `start` on), ``held_extra``
        (cycles the command held that it did not hold in the clean run), ``late`` (readings
        rejected as LATE), ``lost`` (samples stepped without a reading), ``rejected`` (frames
        with any verdict but ACCEPTED) and ``states`` (those seen from `start` on).
    """
    rec = lockstep_record(*specs, call_cost_us=CALL_COST_US, **options)
    out = _reaction_of(rec, start)
    clean = clean_run(**options)
    d = sample_differences(rec, clean)
    age = np.asarray(rec.age[start:], dtype=np.int64)
    held = np.asarray(rec.held, dtype=bool) & ~np.asarray(clean.held, dtype=bool)
    verdicts = orthosis.NodeCore.VERDICTS
    out.update(
        {
            "max_sample_difference_nm": float(d.max()) if d.size else 0.0,
            "samples_compared": int(d.shape[0]),
            "estimate_age_max": int(age.max()) if age.size else 0,
            "held_extra": int(held[start:].sum()),
            "late": sum(verdicts[v] == "LATE" for vs in rec.verdicts for v in vs),
            "lost": sum(not row[1] for row in rec.history.stepped),
            "rejected": sum(v != 0 for vs in rec.verdicts for v in vs),
            "rejected_by_verdict": {
                name: n for name, n in rec_counts(rec).items() if name != "ACCEPTED" and n > 0
            },
            "states": sorted(set(rec.state[start:])),
        }
    )
    return out


def rec_counts(rec: Record) -> dict[str, int]:
    """Count the verdicts of every frame the core was given in a run, by name."""
    names = orthosis.NodeCore.VERDICTS
    out = dict.fromkeys(names, 0)
    for vs in rec.verdicts:
        for v in vs:
            out[names[v]] += 1
    return out


def clean_run(cycles: int | None = None, seed: int | None = None, **options: Any) -> Record:
    """Run cop-step without a fault (to the end, or `cycles` cycles)."""
    return lockstep_record(cycles=cycles, seed=seed, call_cost_us=CALL_COST_US, **options)


def loss_and_corruption(
    seed: int | None = None, drop: float = 0.05, corrupt: float = 0.01
) -> dict[str, Any]:
    """cop-step with random frame loss and corruption (``drop:RATE``, ``corrupt:RATE``).

    Parameters
    ----------
    seed : int, optional
        Overrides the scenario's seed (its sensor noise and the faults' draws); the clean run
        has the same.

    Returns
    -------
    dict
        ``states`` seen, ``safe_stop`` (bool), RMS and largest differences of ID, GRF, OBS
        against the clean run's estimate of the same sample (N m), the frames sent, received
        and rejected, ``samples_lost`` (stepped with a reading missing), ``held_share`` (of the
        cycles from the start of the assist, those whose command held: each missing reading
        holds it while its sample waits out the horizon) and ``command_max_nm`` (the largest
        difference of the command to the clean run's in the same cycle).
    """
    clean = clean_run(seed=seed)
    with lockstep(
        f"drop:{drop:g}", f"corrupt:{corrupt:g}", seed=seed, call_cost_us=CALL_COST_US
    ) as rig:
        faulty = rig.run()
    assist = faulty.first("state", "ASSIST") or 0
    out: dict[str, Any] = {
        "states": sorted(set(faulty.state)),
        "safe_stop": "SAFE_STOP" in faulty.state,
        "frames_sent": rig.plant_node.sent,
        "frames_received": faulty.frames_in,
        "frames_rejected": int(sum(v != 0 for vs in faulty.verdicts for v in vs)),
        "samples_lost": int(sum(not row[1] for row in faulty.history.stepped)),
        "held_share": float(np.mean(np.asarray(faulty.held[assist:], dtype=bool))),
        "command_max_nm": float(
            np.abs(faulty.array("command_nm") - clean.array("command_nm")).max()
        ),
    }
    d = sample_differences(faulty, clean)
    for col, name in enumerate(("id", "grf", "obs")):
        out[f"{name}_rms_nm"] = float(np.sqrt(np.mean(d[:, col] ** 2)))
        out[f"{name}_max_nm"] = float(d[:, col].max())
    return out


def drift_effect(
    specs: tuple[str, ...], start: int = MID_RISE, cycles: int = 700
) -> dict[str, Any]:
    """Measure a slow knee-encoder drift.

    The reaction, and the command's deviation from the clean run while the drift lasts
    undetected (the residual risk of a plausible, slowly wrong sensor).
    """
    out = reaction(specs, start, cycles)
    end = start + cycles
    clean = clean_run(end)
    rec = lockstep_record(*specs, cycles=end, call_cost_us=CALL_COST_US)
    stop = rec.first("state", "SAFE_STOP", start)
    upto = end if stop is None else stop
    d = rec.array("command_nm")[start:upto] - clean.array("command_nm")[start:upto]
    out["command_deviation_nm"] = float(np.abs(d).max()) if d.size else 0.0
    return out


def re_enable_timing(specs: tuple[str, ...], at: int) -> dict[str, Any]:
    """Time a re-enable: the cycles to STANDBY and to ASSIST after the re-enable frame at `at`."""
    rec = lockstep_record(*specs, call_cost_us=CALL_COST_US)
    standby = rec.first("state", "STANDBY", at)
    assist = rec.first("state", "ASSIST", at)
    return {
        "standby_ms": None if standby is None else standby - at,
        "assist_ms": None if assist is None else assist - at,
    }


def overrun_reaction(specs: tuple[str, ...], start: int) -> dict[str, Any]:
    """Core calls over budget: the reaction time (ms) to SAFE_STOP OVERRUN."""
    rec = lockstep_record(*specs, cycles=start + 100, call_cost_us=CALL_COST_US)
    stop = rec.first("state", "SAFE_STOP", start)
    return {
        "safe_stop_ms": None if stop is None else stop - start + 1,
        "fault": None if stop is None else rec.fault[stop],
        "command_at_stop_nm": float(rec.command_nm[stop - 1]) if stop is not None else None,
    }


def phases() -> dict[str, dict[str, float]]:
    """Summarise the clean cop-step run by phase.

    Knee flexion, reference knee torque and command ranges, and the share of cycles where a
    fault would get the rising safe-stop ramp.
    """
    with lockstep(call_cost_us=CALL_COST_US) as rig:
        rec = rig.run()
        truth = rig.plant.record()
    c = rec.array("command_nm")
    flex = np.degrees(np.asarray(truth["samples"])[:, 1])
    ref = np.asarray(truth["knee_torque_nm"], dtype=float)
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
    """Every figure docs/safety.md quotes, measured now (several seconds)."""
    largest = largest_horizon()
    for name, opts in FIGURE_OPTIONS.items():
        h = dict(opts).get("delay_horizon_cycles")
        if name.endswith("_h8") and h != largest:
            raise RuntimeError(f"{name}: runs at H = {h}, the largest horizon is {largest}")
    f: dict[str, Any] = {}
    special = {"encoder_drift_0p5rad_s", "overrun", "re_enable", "loss_and_corruption"}
    for name, (start, specs) in FIGURE_FAULTS.items():
        if name in special:
            continue
        if name in LATENCY_FIGURES:
            f[name] = latency_effect(specs, start, **_options(name))
        else:
            cycles = 400 if start == STANDING else 700
            f[name] = reaction(specs, start, cycles, **_options(name))
    f["encoder_drift_0p5rad_s"] = drift_effect(FIGURE_FAULTS["encoder_drift_0p5rad_s"][1])
    f["overrun"] = overrun_reaction(FIGURE_FAULTS["overrun"][1], FIGURE_FAULTS["overrun"][0])
    at, specs = FIGURE_FAULTS["re_enable"]
    f["re_enable"] = re_enable_timing(specs, at)
    f["loss_and_corruption"] = loss_and_corruption()
    f["phases"] = phases()
    f["gate_margins"] = gate_margins()
    f["thresholds"] = {k: v for k, v in orthosis.NodeConfig().to_dict().items() if k != "estimator"}
    f["largest_horizon"] = largest
    return f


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
    if v["safe_stop_ms"] is None:
        parts.append("no SAFE_STOP")
        if v.get("recovered_ms") is not None:
            parts.append(f"ASSIST again {_ms(v['recovered_ms'])}")
        return "; ".join(parts)
    parts.append(f"SAFE_STOP {v['fault']} {_ms(v['safe_stop_ms'])}")
    if v.get("zero_ms") is not None:
        parts.append(f"zero {_ms(v['zero_ms'])} later (from {_nm(v['command_at_stop_nm'])})")
    return "; ".join(parts)


def _hold(v: dict[str, Any]) -> str:
    """How the command held from the onset to the safe stop."""
    if v.get("held_ms") is None:
        return "the command never held"
    growth = v["hold_growth_nm"]
    how = "never growing" if growth <= 0.0 else f"growing by up to {growth:.2f} N m per cycle"
    until = " to the stop" if v.get("held_to_stop") else ""
    return f"the command held from {_ms(v['held_ms'])}{until}, {how}"


def _absorbed(v: dict[str, Any]) -> str:
    """Describe what an absorbed delay, reordering or repetition cost (or its reaction)."""
    if v["degraded_ms"] is not None or v["safe_stop_ms"] is not None:
        return _stop(v)
    same = v["max_sample_difference_nm"]
    est = (
        f"every sample's estimates identical to the run without it ({v['samples_compared']} "
        "samples)"
        if same == 0.0
        else f"the estimates of a sample differ by up to {same:.3g} N m"
    )
    rejected = v["rejected"]
    why = ", ".join(f"{k} {n}" for k, n in sorted(v["rejected_by_verdict"].items()))
    return (
        f"no DEGRADED, no SAFE_STOP; {est}; estimate age up to {_cycles(v['estimate_age_max'])}; "
        f"the command held {_cycles(v['held_extra'])} more; {rejected} frames rejected"
        + (f" ({why})" if rejected else "")
        + f", {v['lost']} samples lost"
    )


def _cycles(n: int) -> str:
    return f"{n} cycle" if n == 1 else f"{n} cycles"


def _horizon_row(name: str, h: int, insole: dict[str, Any], encoder: dict[str, Any]) -> str:
    return (
        f"| {name} | {h} | {_ms(insole['degraded_ms'])} / {_ms(encoder['degraded_ms'])} | "
        f"{_ms(insole['safe_stop_ms'])} / {_ms(encoder['safe_stop_ms'])} | "
        f"{_ms(insole['held_ms'])} / {_ms(encoder['held_ms'])} | "
        f"{max(insole['hold_growth_nm'], encoder['hold_growth_nm']):.2f} N m |"
    )


def render(f: dict[str, Any]) -> str:
    """Render the generated section of docs/safety.md: the hazard and the phase tables."""
    lc = f["loss_and_corruption"]
    max_step = max(
        v["max_step_nm"] for v in f.values() if isinstance(v, dict) and "max_step_nm" in v
    )
    slow = f["encoder_drift_0p5rad_s"]
    th = f["thresholds"]
    h, h_max = th["delay_horizon_cycles"], f["largest_horizon"]
    deg, stop = th["degrade_after"], th["safe_stop_after"]
    rows = [
        (
            "H1 Loss of support mid-rise: an input goes silent",
            "sensor or drive node, cable, connector or bus-off; a silenced sender",
            "per input, in sample time: a sample whose encoder or insole reading has not come "
            f"within the delay horizon H (`delay_horizon_cycles`, default {h}, at most {h_max}) "
            "is stepped without it, H cycles after its SYNC, and counted as a bad sample; the "
            "drive feedback per cycle (no accepted frame)",
            "from the first missing sample the command holds (its magnitude never grows) while "
            "the estimators hold the forces / predict the angles; the "
            f"{deg}th bad sample in a row ({deg} + H ms after the onset): DEGRADED (gain ramps "
            f"down 10 %/10 ms); the {stop}th ({stop} + H ms): SAFE_STOP, command ramps to zero, "
            f"latched; drive feedback {deg} / {stop} ms",
            f"H = {h}: insole: "
            + _stop(f["insole_silence_mid_rise"])
            + "; "
            + _hold(f["insole_silence_mid_rise"])
            + "<br>encoder: "
            + _stop(f["encoder_silence_mid_rise"])
            + "; "
            + _hold(f["encoder_silence_mid_rise"])
            + "<br>drive feedback: "
            + _stop(f["drive_silence_mid_rise"])
            + f"<br>H = {h_max} (the largest): insole: "
            + _stop(f["insole_silence_mid_rise_h8"])
            + "; "
            + _hold(f["insole_silence_mid_rise_h8"])
            + "<br>encoder: "
            + _stop(f["encoder_silence_mid_rise_h8"])
            + "; "
            + _hold(f["encoder_silence_mid_rise_h8"]),
            f"for {stop} + H ms (up to {stop + h_max} ms) the wearer gets the held command of "
            "before the loss, then loses the assist over 300 ms and must take the load over "
            "(H9)",
        ),
        (
            "H2 A wrong torque from corrupted frames",
            "EMI, bit errors, a faulty transceiver",
            "CRC-8/SAE-J1850 over the data ID and bytes 1..7: every 1- and 2-bit error of a "
            "frame (tested exhaustively); then DBC range and plausibility",
            "frame not used (its sample as if the reading were lost: H1); sustained: SAFE_STOP "
            "INVALID",
            "every frame corrupted: "
            + _stop(f["insole_corrupt_all"])
            + "<br>5 % loss + 1 % corruption: no safe stop; against the run without faults, "
            f"per sample: OBS RMS {lc['obs_rms_nm']:.2f} N m, max {lc['obs_max_nm']:.2f} N m; "
            f"GRF RMS {lc['grf_rms_nm']:.2f} N m, max {lc['grf_max_nm']:.2f} N m; ID max "
            f"{lc['id_max_nm']:.2f} N m; {lc['samples_lost']} samples with a reading lost; the "
            f"command held in {100 * lc['held_share']:.0f} % of the cycles (each missing reading "
            "holds it while its sample waits out the horizon) and differed from the one without "
            f"faults by up to {lc['command_max_nm']:.2f} N m",
            "a random multi-bit error passes the CRC with probability 1/256 and then has to pass "
            "the range and plausibility checks",
        ),
        (
            "H3 Stale data used as current",
            "a delayed, reordered or repeated stream; a latency that grows; a stuck sender or "
            "alive counter",
            "sample time: every reading goes into the sample whose SYNC it echoes "
            "(`SyncCounter`); a second reading of a sample is REPEATED, one of a sample stepped "
            "without it or older than H LATE, one echoing no SYNC of the last 15 cycles "
            "WRONG_SEQUENCE, one repeating the last placed frame's alive counter REPEATED; the "
            "drive feedback (not part of a sample) keeps the E2E sequence check and is as old "
            "as the command it echoes: LATE when more than max(max_frame_age_cycles, H) cycles",
            "within H a delayed or reordered reading is put back in order: latency only, no "
            "fault, no estimate changes (the command holds while its sample waits); a constant "
            "latency within H is no fault; beyond H the sample is stepped without the reading "
            "and counted as in H1, so a growing delay becomes a timeout once it leaves H",
            "encoder 2 ms late from 1.0 s: "
            + _absorbed(f["encoder_delay_2ms"])
            + "<br>every frame 3 ms late for 10 ms from 1.1 s: "
            + _absorbed(f["all_delay_3ms_burst"])
            + "<br>encoder 2 ms late from the start (constant latency): "
            + _absorbed(f["encoder_constant_latency_2ms"])
            + "<br>5 % of the frames reordered: "
            + _absorbed(f["reorder_5_percent"])
            + f"<br>encoder 10 ms late from 1.0 s (beyond H): H = {h}: "
            + _stop(f["encoder_delay_10ms"])
            + f"; H = {h_max}: "
            + _stop(f["encoder_delay_10ms_h8"])
            + "<br>every encoder frame sent twice: "
            + _absorbed(f["encoder_repeated"])
            + "<br>stuck alive counter (readings and echo fresh): "
            + _stop(f["encoder_stuck_counter"])
            + "<br>drive feedback 9 ms late from 1.0 s: "
            + _stop(f["drive_delay_9ms"]),
            "a sensor frame repeating the alive counter of its input's last placed frame is "
            "REPEATED, so a sender stuck at its last frame is never taken for fresh (its 4-bit "
            "echo alone would name a newer sample every 15 cycles); a late frame with that "
            "counter is REPEATED rather than LATE (both are rejected); the drive feedback is as "
            "old as the command it echoes (LastCommandCounter), LATE beyond H up to 14 cycles; a "
            "latency within H costs up to H ms of command delay",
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
        "Worst-case reaction times at the largest delay horizon, H = "
        f"{h_max}: DEGRADED {_ms(f['insole_silence_mid_rise_h8']['degraded_ms'])} "
        f"({deg} + {h_max}) and SAFE_STOP {_ms(f['insole_silence_mid_rise_h8']['safe_stop_ms'])} "
        f"({stop} + {h_max}) after the onset of a silence, "
        + _hold(f["insole_silence_mid_rise_h8"])
        + ". The ladder by delay horizon, an input silent from 1.0 s (insole / encoder; the "
        "command held from the cycle shown, and the largest increase of its magnitude from the "
        "cycle before the onset to the safe stop):",
        "",
        "| horizon | H | DEGRADED | SAFE_STOP | command held from | largest growth of "
        "\\|command\\| |",
        "|---|---|---|---|---|---|",
        _horizon_row(
            "default",
            h,
            f["insole_silence_mid_rise"],
            f["encoder_silence_mid_rise"],
        ),
        _horizon_row(
            "largest",
            h_max,
            f["insole_silence_mid_rise_h8"],
            f["encoder_silence_mid_rise_h8"],
        ),
        "",
        "A reading that comes but is invalid (a sensor's fault flag, an implausible value) makes "
        "its sample complete: it is stepped and counted at once, so those rows (H5) keep the "
        f"{deg} / {stop} ms of the ladder whatever H; the drive feedback is judged per cycle.",
        "",
        "The faults of the measurements, as `python -m hil run --fault` specs (the same run: "
        "`python -m hil run --scenario cop-step --fault SPEC ...`); node settings that are not "
        "the defaults are `RigConfig(node_options=...)` of `hil.runner.run` (the command line "
        "has no option for them):",
        "",
        "| measurement | `--fault` | node settings |",
        "|---|---|---|",
    ]
    out += [
        f"| {name} | {' '.join(f'`{spec}`' for spec in specs)} | "
        + (
            ", ".join(f"`{k}={v}`" for k, v in FIGURE_OPTIONS[name])
            if name in FIGURE_OPTIONS
            else "-"
        )
        + " |"
        for name, (_, specs) in FIGURE_FAULTS.items()
    ]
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
