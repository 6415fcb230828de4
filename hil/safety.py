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
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

import orthosis
from hil.rig import Record, lockstep, lockstep_record

__all__ = ["FIGURE_FAULTS", "MID_RISE", "SEATED", "STANDING", "figures", "main", "render"]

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
#: A stuck counter keeps the counter of the last good frame (0.999 s), so the first repeated
#: frame is the one of 1.0 s; the overrun makes the calls from 0.999 s slow, since the node
#: reports a call's duration to the core in the cycle after it (the first report at 1.0 s).
FIGURE_FAULTS: dict[str, tuple[int, tuple[str, ...]]] = {
    "insole_silence_mid_rise": (MID_RISE, ("silence:insole@1s",)),
    "encoder_silence_mid_rise": (MID_RISE, ("silence:encoder@1s",)),
    "drive_silence_mid_rise": (MID_RISE, ("silence:drive@1s",)),
    "insole_silence_seated": (SEATED, ("silence:insole@450ms",)),
    "insole_silence_standing": (STANDING, ("silence:insole@2.5s",)),
    "encoder_stuck_counter": (MID_RISE, ("freeze:encoder@999ms",)),
    "encoder_delay_2ms": (MID_RISE, ("delay=2ms:encoder@1s",)),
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

#: Every core call but the overrun's costs this much simulated time, us (well within budget).
CALL_COST_US = 5.0


def reaction(specs: tuple[str, ...], start: int, cycles: int = 700) -> dict[str, Any]:
    """Run until ``start + cycles`` with the faults `specs` and time the reaction.

    The first cycles of each state, and when the command reached zero.

    Returns
    -------
    dict
        ``degraded_ms``, ``safe_stop_ms`` (reaction times, ms, counting the first faulty cycle
        as 1 ms; None if never), ``fault``, ``command_at_stop_nm``, ``zero_ms`` (from the safe
        stop to the command being exactly zero, ms), ``max_step_nm`` (largest per-cycle change).
    """
    rec = lockstep_record(*specs, cycles=start + cycles, call_cost_us=CALL_COST_US)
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


def clean_run(cycles: int | None = None, seed: int | None = None) -> Record:
    """Run cop-step without a fault (to the end, or `cycles` cycles)."""
    return lockstep_record(cycles=cycles, seed=seed, call_cost_us=CALL_COST_US)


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
        against the clean run (N m), the frames sent, received and rejected.
    """
    clean = clean_run(seed=seed)
    with lockstep(
        f"drop:{drop:g}", f"corrupt:{corrupt:g}", seed=seed, call_cost_us=CALL_COST_US
    ) as rig:
        faulty = rig.run()
    out: dict[str, Any] = {
        "states": sorted(set(faulty.state)),
        "safe_stop": "SAFE_STOP" in faulty.state,
        "frames_sent": rig.plant_node.sent,
        "frames_received": faulty.frames_in,
        "frames_rejected": int(sum(v != 0 for vs in faulty.verdicts for v in vs)),
    }
    for name in ("id_nm", "grf_nm", "obs_nm"):
        d = faulty.array(name) - clean.array(name)
        out[f"{name[:-3]}_rms_nm"] = float(np.sqrt(np.mean(d**2)))
        out[f"{name[:-3]}_max_nm"] = float(np.abs(d).max())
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
    f: dict[str, Any] = {}
    special = {"encoder_drift_0p5rad_s", "overrun", "re_enable", "loss_and_corruption"}
    for name, (start, specs) in FIGURE_FAULTS.items():
        if name not in special:
            cycles = 400 if start == STANDING else 700
            f[name] = reaction(specs, start, cycles)
    f["encoder_drift_0p5rad_s"] = drift_effect(FIGURE_FAULTS["encoder_drift_0p5rad_s"][1])
    f["overrun"] = overrun_reaction(FIGURE_FAULTS["overrun"][1], FIGURE_FAULTS["overrun"][0])
    at, specs = FIGURE_FAULTS["re_enable"]
    f["re_enable"] = re_enable_timing(specs, at)
    f["loss_and_corruption"] = loss_and_corruption()
    f["phases"] = phases()
    f["gate_margins"] = gate_margins()
    f["thresholds"] = {k: v for k, v in orthosis.NodeConfig().to_dict().items() if k != "estimator"}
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
        "The faults of the measurements, as `python -m hil run --fault` specs (the same run: "
        "`python -m hil run --scenario cop-step --fault SPEC ...`):",
        "",
        "| measurement | `--fault` |",
        "|---|---|",
    ]
    out += [
        f"| {name} | {' '.join(f'`{spec}`' for spec in specs)} |"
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
