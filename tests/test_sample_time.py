"""Sample time, not arrival time (issue 11).

A late or reordered frame inside the delay horizon changes no estimate and raises no fault;
beyond it the sample is lost, and the ladder counts lost samples, H cycles later than at arrival
time.

Lockstep runs of the soft-HIL rig (``hil.runner``) on ``cop-step``: the node sends each cycle's
SYNC first, the plant's sensors sample on it and echo its counter, and the node steps each sample
once, in sample order. ``wire_vs_decoded_max_nm`` compares the node's estimate of every sample
stepped with all its readings (outside the settling window after a lost one) with
``Estimator.run`` over the decoded readings of the same samples.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hil.faults import parse_fault
from hil.runner import RigConfig, RunResult, run

import orthosis
from orthosis import _core

pytestmark = pytest.mark.hil

H = _core.NodeConfig().delay_horizon_cycles
LADDER = _core.NodeConfig()


def _run(*faults: str, **kw: Any) -> RunResult:
    return run(RigConfig(scenario="cop-step", faults=tuple(parse_fault(f) for f in faults), **kw))


@pytest.mark.parametrize(
    "fault",
    [
        "delay=2ms:encoder@0s",  # a constant latency: the counters could not tell it
        "delay=2ms:encoder@1s",  # a latency step mid-rise
        "delay=3ms:all@1.1s+10ms",  # a burst on every frame, the drive's included
        "reorder:0.05",
    ],
)
def test_a_late_or_reordered_frame_inside_the_horizon_changes_no_estimate(fault: str) -> None:
    res = _run(fault)
    assert res.injected[fault] > 0
    doc = res.to_json()
    assert set(doc["states"]) <= {"INIT", "STANDBY", "ASSIST"}, doc["states"]
    assert doc["faults_raised"] == []
    assert doc["samples"]["lost"] == 0 and doc["samples"]["late_rejected"] == 0
    # Every sample the run holds was stepped (but the last ones still inside the horizon).
    assert doc["samples"]["stepped"] >= res.cycles - H
    for name, d in doc["wire_vs_decoded_max_nm"].items():
        assert d is not None and d <= 1e-9, (fault, name, d)
    # The estimates are those of the run without the fault: the latency costs latency only.
    clean = _run()
    for name in ("ID", "GRF", "OBS"):
        a, b = res.wire_estimate(name), clean.wire_estimate(name)
        n = doc["samples"]["stepped"]
        assert np.max(np.abs(a[:n] - b[:n])) <= 1e-9, name


def test_a_latency_step_holds_the_command_for_its_length_and_never_grows_it() -> None:
    res = _run("delay=2ms:encoder@1s")
    age = res.history["age"]
    assert set(age[:1000]) == {0} and set(age[1002:]) == {2}
    assert list(age[1000:1002]) == [1, 2]
    held = res.history["held"]
    assert held[1000] and held[1001] and not held[1002]
    c = np.abs(res.history["command_nm"])
    assert c[1000] <= c[999] + 1e-12 and c[1001] <= c[1000] + 1e-12


def test_a_delay_beyond_the_horizon_loses_the_samples_and_stops_h_cycles_later() -> None:
    # 10 ms > H: from 1 s every encoder reading comes after its sample has left the horizon.
    res = _run("delay=10ms:encoder@1s")
    doc = res.to_json()
    # LATE, but every 15th: its alive counter repeats the last placed frame's (a repetition)
    assert doc["samples"]["late_rejected"] > 1800 and doc["samples"]["lost"] > 1900
    assert doc["faults_raised"] == ["ENCODER_TIMEOUT"]
    state = list(res.history["state"])
    # The last reading before the delay is sample 999 (it arrives at 1009, too late: the
    # readings of 1000.. are the first lost): DEGRADED when the 4th lost sample leaves the
    # horizon, SAFE_STOP the 10th.
    first_lost = 1000
    assert state.index("DEGRADED") == first_lost + LADDER.degrade_after - 1 + H
    assert state.index("SAFE_STOP") == first_lost + LADDER.safe_stop_after - 1 + H
    # Each lost sample was stepped predict-only: ID flagged, the observer not updated.
    st = res.stepped()
    assert not st["complete"][1000:1100].any() and not st["valid"][1000:1100, 0].any()


def test_a_true_loss_is_a_lost_sample_and_the_ladder_counts_it() -> None:
    res = _run("silence:encoder@1.0s+3ms")
    doc = res.to_json()
    assert doc["samples"]["lost"] == 3 and doc["samples"]["late_rejected"] == 0
    assert doc["faults_raised"] == [] and "DEGRADED" not in doc["states"]
    st = res.stepped()
    assert list(np.nonzero(~st["complete"])[0]) == [1000, 1001, 1002]
    # The settling: ID invalid from the loss until the SVF has settled again; OBS valid through
    # the 3 predict-only samples (at most 5).
    settle = _core.Estimator(res.scenario.estimator_config()).id_settle_samples
    assert not st["valid"][1000 : 1003 + settle - 1, 0].any() and st["valid"][1003 + settle - 1, 0]
    assert st["valid"][995:1100, 2].all()
    silent = _run("silence:encoder@1.0s+4ms")
    assert silent.to_json()["states"].get("DEGRADED", 0) > 0
    assert list(silent.history["state"]).index("DEGRADED") == 1000 + 3 + H


@pytest.mark.wallclock
@pytest.mark.parametrize("closed_loop", [False, True])
def test_paced_wire_estimates_match_offline_whatever_was_lost(closed_loop: bool) -> None:
    # Paced at 1 kHz on a shared machine: frames are late all the time; the key excludes the
    # lost samples and their settling, and everything else must agree within 1 N m (the issue's
    # bound; in practice it is 0 unless a sample was lost).
    res = run(RigConfig(scenario="cop-step", paced=True, closed_loop=closed_loop))
    d = res.to_json()["wire_vs_decoded_max_nm"]
    assert all(v is not None and v <= 1.0 for v in d.values()), d


def test_a_constant_sensor_delay_costs_latency_not_assist() -> None:
    clean = run(RigConfig(scenario="cop-step", closed_loop=True)).assist()
    late = run(
        RigConfig(
            scenario="cop-step",
            closed_loop=True,
            faults=(parse_fault("delay=3ms:encoder@0s"), parse_fault("delay=3ms:insole@0s")),
        )
    ).assist()
    assert late["wearer_peak_nm"] == pytest.approx(clean["wearer_peak_nm"], rel=0.05)
    assert late["max_tracking_error_deg"] <= clean["max_tracking_error_deg"] + 0.5
    assert late["hf_ratio"] < 0.01 and clean["hf_ratio"] < 0.01


def test_offline_id_is_not_valid_until_the_filter_has_settled_after_a_gap() -> None:
    # The example: 20 NaN ankle angles mid-rise; before, ID read 392 N m against 208 for
    # 25 ms while flagged valid.
    from orthosis.sim.runner import run_scenario
    from orthosis.sim.scenarios import load_scenario

    r = run_scenario(load_scenario("cop-step"))
    samples = np.asarray(r.sensors.samples, dtype=float)
    cfg = r.scenario.estimator_config()
    base = orthosis.Estimator(cfg).run(samples)
    gap = samples.copy()
    gap[1000:1020, 0] = np.nan
    out = orthosis.Estimator(cfg).run(gap)
    valid = out["valid"][:, 0]
    assert not valid[1000:1083].any() and valid[1083:].all()
    after = np.abs(out["id"][:, 1] - base["id"][:, 1])
    assert after[1020:1083].max() > 100.0  # the transient the flag hides
    assert after[valid].max() <= 1.0  # the documented bound, where flagged valid
