"""Implausible input is caught by the API, not estimated (issue 12, item 4).

The recording is the `noise` scenario's (the simulator, 1 kHz, 3.001 s: seated 0.45 s, the rise,
standing). Each test feeds it to ``Estimator.run``/``step`` as a user would get it wrong: angles
in degrees, forces in kg (standing and sitting), the same recording twice without ``reset()``,
two recordings joined, an encoder spike, 500 Hz data at the default dt, a huge ``t0_us``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import orthosis
from orthosis import _core
from orthosis.sim.runner import run_scenario
from orthosis.sim.scenarios import load_scenario


@pytest.fixture(scope="module")
def rec() -> dict[str, np.ndarray]:
    run = run_scenario(load_scenario("noise", seed=0))
    s = run.sensors
    return {"samples": np.asarray(s.samples), "valid": np.asarray(s.valid), "time_us": s.time_us}


def test_degrees_in_run_and_step_name_the_column_the_row_and_the_cause(rec) -> None:
    deg = rec["samples"].copy()
    deg[:, :2] = np.degrees(deg[:, :2])
    with pytest.raises(
        orthosis.PlausibilityError, match=r"row 0: column ankle_angle_rad: .*look like degrees"
    ):
        orthosis.Estimator().run(deg)
    knee_only = rec["samples"].copy()
    knee_only[:, 1] = np.degrees(knee_only[:, 1])
    with pytest.raises(orthosis.PlausibilityError, match=r"row 0: column knee_flexion_rad: 95"):
        orthosis.Estimator().run(knee_only)
    with pytest.raises(orthosis.PlausibilityError, match="look like degrees"):
        orthosis.Estimator().step(0, *deg[0])
    est = orthosis.Estimator()
    est.step(0, *rec["samples"][0])
    with pytest.raises(orthosis.PlausibilityError, match="knee_flexion_rad"):
        est.step(1000, rec["samples"][1, 0], 95.0, *rec["samples"][1, 2:])
    assert est.samples_stepped == 1  # the refused sample left the state unchanged
    # flagged invalid: not checked
    valid = np.ones((len(deg), 3), bool)
    valid[:, :2] = False
    out = orthosis.Estimator().run(deg, valid)
    assert not out["valid"][:, 0].any()


def test_a_force_not_in_newtons_is_refused(rec) -> None:
    s = rec["samples"].copy()
    s[700, 3] *= 1000.0  # mN
    with pytest.raises(
        orthosis.PlausibilityError, match=r"row 700: column heel_normal_n: .* not a force in N"
    ):
        orthosis.Estimator().run(s)


def test_forces_in_kg_standing_and_sitting_are_refused(rec) -> None:
    kg = rec["samples"].copy()
    kg[:, 2:] /= 9.81
    with pytest.raises(
        orthosis.PlausibilityError, match=r"rows 0-249: .*sitting still.*look like kg"
    ):
        orthosis.Estimator().run(kg)
    # seated only, 0.45 s
    with pytest.raises(orthosis.PlausibilityError, match="sitting still"):
        orthosis.Estimator().run(kg[:450])
    # standing only (the last second)
    with pytest.raises(orthosis.PlausibilityError, match=r"standing still.*look like kg"):
        orthosis.Estimator().run(kg[2000:])
    # in N: every scenario's quiet windows pass
    for name in ("noise", "mismatch", "cop-step", "initial-angles"):
        s = run_scenario(load_scenario(name, seed=1)).sensors
        orthosis.Estimator().run(np.asarray(s.samples), np.asarray(s.valid))


def test_the_cli_catches_kg_while_sitting(
    tmp_path: Path, rec, capsys: pytest.CaptureFixture[str]
) -> None:
    from orthosis.cli import main
    from orthosis.recording import sensor_columns, write_csv

    n = 450
    s = rec["samples"][:n].copy()
    s[:, 2:] /= 9.81
    path = tmp_path / "seated.csv"
    write_csv(path, sensor_columns(rec["time_us"][:n], s, np.ones((n, 3), bool)))
    assert main(["estimate", str(path), "--out", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "sitting still" in err and "look like kg" in err and err.count("\n") == 1, err
    assert not (tmp_path / "o.csv").exists()
    hit = _core.quiet_load_check(s, np.ones((n, 3), bool), 1e-3, 504.7)
    assert hit is not None and hit[0] == "sitting" and hit[5]
    assert _core.quiet_load_check(rec["samples"][:n], np.ones((n, 3), bool), 1e-3, 504.7) is None


def test_running_a_recording_twice_without_reset_is_an_error(rec) -> None:
    est = orthosis.Estimator()
    est.run(rec["samples"])
    with pytest.raises(
        orthosis.PlausibilityError, match=r"row 0 does not continue the previous samples.*reset\(\)"
    ):
        est.run(rec["samples"])
    assert est.samples_stepped == len(rec["samples"])  # nothing stepped
    est.reset()
    again = est.run(rec["samples"])
    fresh = orthosis.Estimator().run(rec["samples"])
    np.testing.assert_array_equal(again["obs"], fresh["obs"])
    # in blocks, one recording continues: identical to one call
    est = orthosis.Estimator()
    parts = [
        est.run(rec["samples"][a:b])["obs"] for a, b in ((0, 1000), (1000, 1001), (1001, 3001))
    ]
    np.testing.assert_array_equal(np.vstack(parts), fresh["obs"])


def test_two_recordings_joined_in_one_batch_name_the_row(rec) -> None:
    joined = np.vstack([rec["samples"], rec["samples"]])
    n = len(rec["samples"])
    with pytest.raises(
        orthosis.PlausibilityError, match=f"row {n}: .*not one continuous recording"
    ):
        orthosis.Estimator().run(joined)


def test_step_refuses_a_restart_without_reset(rec) -> None:
    est = orthosis.Estimator()
    s = rec["samples"]
    for k in range(2000, 2100):
        est.step(1000 * (k - 2000), *s[k])
    with pytest.raises(orthosis.PlausibilityError, match="does not continue the previous samples"):
        for k in range(0, 100):
            est.step(1000 * (100 + k), *s[k])


def test_an_encoder_spike_is_flagged_and_the_valid_estimates_stay_true(rec) -> None:
    base = orthosis.Estimator().run(rec["samples"])
    spiked = rec["samples"].copy()
    spiked[1000, 1] += 0.3  # one sample, 17 deg, mid-rise
    spiked[1500, 0] -= 0.2
    out = orthosis.Estimator().run(spiked)
    assert not out["valid"][1000, 0] and not out["valid"][1500, 0]
    for key, col in (("id", 0), ("grf", 1), ("obs", 2)):
        ok = out["valid"][:, col]
        err = np.abs(out[key][ok, 1] - base[key][ok, 1]).max()
        assert err < 2.0, (key, err)
    assert base["valid"][1000].all() and base["valid"][1500].all()  # flagged for the spike
    # the spike's row is predict-only: the OBS flag stays honest through it
    assert out["valid"][1000, 2] and abs(out["obs"][1000, 1] - base["obs"][1000, 1]) < 2.0


def test_run_checks_the_data_rate_against_dt(rec) -> None:
    t = rec["time_us"] * 1e-6
    with pytest.raises(
        orthosis.SampleTimeError, match=r"500 Hz.*dt is 1 ms.*EstimatorConfig\(dt=0.002\)"
    ):
        orthosis.Estimator().run(rec["samples"][::2], time_s=t[::2])
    ok = orthosis.Estimator(orthosis.EstimatorConfig(dt=0.002)).run(
        rec["samples"][::2], time_s=t[::2]
    )
    assert np.abs(ok["obs"][ok["valid"][:, 2], 1]).max() < 240.0
    est = orthosis.Estimator()
    est.run(rec["samples"][:1000], time_s=t[:1000])
    gap = t[1000:].copy()
    gap[10:] += 0.003
    with pytest.raises(orthosis.SampleTimeError, match=r"row 10 is 4 ms after row 9"):
        est.run(rec["samples"][1000:], time_s=gap)
    with pytest.raises(orthosis.SampleTimeError, match="previous call's last time"):
        est.run(rec["samples"][1000:], time_s=t[1000:] + 1.0)
    est.run(rec["samples"][1000:], time_s=t[1000:])


def test_t0_us_and_time_us_out_of_range_are_parameter_errors(rec) -> None:
    for t0 in (2**70, -5, 2**63):
        with pytest.raises(orthosis.ParameterError, match="t0_us"):
            orthosis.Estimator().run(rec["samples"][:5], t0_us=t0)
    with pytest.raises(orthosis.ParameterError, match="time_us"):
        orthosis.Estimator().step(2**64, *rec["samples"][0])


def test_repr_shows_the_configuration_and_the_state(rec) -> None:
    est = orthosis.Estimator(orthosis.EstimatorConfig(cutoff_hz=20.0, seat_calibration=True))
    text = repr(est)
    assert text.startswith("Estimator(dt=0.001, cutoff_hz=20.0, grf_shear=True")
    assert "seat_calibration=True" in text and "samples_stepped=0, last_time_us=None" in text
    est.run(rec["samples"][:10])
    assert "samples_stepped=10, last_time_us=9000" in repr(est)


def test_the_ranges_are_the_cores() -> None:
    from orthosis.io import checks

    r = _core.INPUT_RANGES
    assert checks.ANGLE_RANGES_RAD == {
        "ankle_angle_rad": r["ankle_angle_rad"],
        "knee_flexion_rad": r["knee_flexion_rad"],
    }
    assert r["max_joint_speed_rad_s"] == 50.0 and r["sitting_load_min_leg_weights"] == 0.05
