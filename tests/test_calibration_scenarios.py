"""The paper's scenarios calibrated, with issue 13's thresholds.

``mismatch`` OBS peak error at most 12 N m with seated and standing |mean| at most 0.05 N m;
``cop-step``, ``initial-angles`` and ``noise`` no worse than uncalibrated by more than 0.3 N m peak;
the Monte Carlo p95 of the OBS peak error at least halved. Also the command line: ``simulate
--calibrate`` keeps ``estimators`` and adds ``estimators_calibrated``; ``calibrate`` then ``estimate
--subject`` on recordings.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orthosis.calibration import Identification
from orthosis.calibration.simulated import calibrate, run_calibrated
from orthosis.cli import main
from orthosis.sim.montecarlo import run_monte_carlo
from orthosis.sim.runner import ScenarioResult, run_scenario
from orthosis.sim.scenarios import SCENARIO_NAMES, load_scenario


@pytest.fixture(scope="module")
def results() -> dict[str, tuple[ScenarioResult, ScenarioResult]]:
    """Each paper scenario without and with calibration (one calibration per sensor setup)."""
    out = {}
    idents: dict[bool, Identification] = {}
    for name in SCENARIO_NAMES:
        sc = load_scenario(name)
        shear = bool(sc.table["sensors"]["shear"])
        if shear not in idents:
            idents[shear] = calibrate(sc)[1]
        before = run_scenario(sc)
        out[name] = (before, run_calibrated(sc, idents[shear], before.truth))
    return out


def test_mismatch_calibrated_reaches_a_quarter_of_the_peak_error(
    results: dict[str, tuple[ScenarioResult, ScenarioResult]],
) -> None:
    before, after = results["mismatch"]
    obs0, obs = before.metrics["OBS"], after.metrics["OBS"]
    assert obs0.peak_error_nm > 45.0  # the paper's weak point, today
    assert obs.peak_error_nm <= 12.0
    assert abs(obs.seated_mean_nm) <= 0.05 and abs(obs.standing_mean_nm) <= 0.05
    # measured: 3.9 N m, RMSE 0.58; the documentation quotes these
    assert obs.peak_error_nm < 5.0 and obs.rmse_nm < 1.0
    # ID and GRF gain too (the identified model, the model shear)
    assert after.metrics["ID"].peak_error_nm < 0.5 * before.metrics["ID"].peak_error_nm
    assert abs(after.metrics["GRF"].seated_mean_nm) < 0.05


@pytest.mark.parametrize("name", ["cop-step", "initial-angles", "noise"])
def test_other_scenarios_are_no_worse_calibrated(
    name: str, results: dict[str, tuple[ScenarioResult, ScenarioResult]]
) -> None:
    before, after = results[name]
    assert after.metrics["OBS"].peak_error_nm <= before.metrics["OBS"].peak_error_nm + 0.3
    assert abs(after.metrics["OBS"].standing_mean_nm) <= 0.05
    if name == "initial-angles":
        # the fitted seat no longer needs the assumed seated angles (Fig. 10's weakness)
        assert before.metrics["OBS"].seated_mean_nm < -5.0
        assert abs(after.metrics["OBS"].seated_mean_nm) <= 0.05


@pytest.mark.slow
def test_monte_carlo_p95_of_the_obs_peak_error_at_least_halved() -> None:
    result = run_monte_carlo(load_scenario("mismatch"), 30, 7, calibration="calibration")
    assert result.calibrated is not None
    p95 = np.percentile(result.values["OBS"]["peak_error_nm"], 95)
    p95_cal = np.percentile(result.calibrated["OBS"]["peak_error_nm"], 95)
    assert p95_cal <= 0.5 * p95, (p95, p95_cal)
    assert p95_cal < 12.0
    doc = result.to_json()
    assert set(doc["estimators_calibrated"]) == set(doc["estimators"])
    for est, per in doc["estimators"].items():
        assert set(doc["estimators_calibrated"][est]) == set(per)


def test_simulate_calibrate_keeps_estimators_and_adds_the_calibrated_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["simulate", "--scenario", "mismatch", "--no-figures", "--json", "--check-claims"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main([*args, "--out", str(tmp_path / "b"), "--calibrate"]) == 0
    calibrated = json.loads(capsys.readouterr().out)
    a, b = plain["scenarios"]["mismatch"], calibrated["scenarios"]["mismatch"]
    assert a["estimators"] == b["estimators"]  # unchanged, so the claims judge the same run
    assert plain["claims"] == calibrated["claims"]
    assert "estimators_calibrated" not in a
    assert set(b["estimators_calibrated"]) == set(b["estimators"])
    for est in b["estimators"]:
        assert set(b["estimators_calibrated"][est]) == set(b["estimators"][est])
    assert b["estimators_calibrated"]["OBS"]["peak_error_nm"] <= 12.0
    assert b["calibration"]["unexcited"] == [] and b["calibration"]["condition_number"] < 100


def test_simulate_calibrate_table_and_figure_show_both(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", "--scenario", "cop-step", "--calibrate", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "calibrated (calibration" in text and "OBS*" in text and "OBS " in text
    from matplotlib.image import imread

    image = imread(tmp_path / "cop-step.png")
    assert image.shape[1] > 1.5 * image.shape[0]  # two columns: assumed and identified model


def test_calibrate_then_estimate_with_the_subject_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`orthosis calibrate` on a recording, then `orthosis estimate --subject` on another."""
    rec = tmp_path / "rec"
    for name in ("calibration", "mismatch"):
        args = ["simulate", "--scenario", name, "--record", "--no-figures", "--out", str(rec)]
        assert main(args) == 0
    capsys.readouterr()
    subject = tmp_path / "subject.toml"
    assert main(["calibrate", str(rec / "calibration-sensors.csv"), "--out", str(subject)]) == 0
    printed = capsys.readouterr().out
    assert "base parameters" in printed and "condition number" in printed
    assert f"wrote {subject}" in printed
    out = tmp_path / "est.csv"
    cmd = ["estimate", str(rec / "mismatch-sensors.csv"), "--subject", str(subject)]
    assert main([*cmd, "--out", str(out)]) == 0
    est = np.genfromtxt(out, delimiter=",", names=True)
    truth = np.genfromtxt(rec / "mismatch-sensors.csv", delimiter=",", names=True)
    err = est["obs_knee_nm"] - truth["reference_knee_nm"]
    assert np.max(np.abs(err)) <= 12.0
    # the same recording with the assumed (Table 1 Ref.) model and no calibration is far worse
    plain = tmp_path / "plain.csv"
    assert main(["estimate", str(rec / "mismatch-sensors.csv"), "--out", str(plain)]) == 0
    est0 = np.genfromtxt(plain, delimiter=",", names=True)
    assert np.max(np.abs(est0["grf_knee_nm"] - truth["reference_knee_nm"])) > 2 * np.max(
        np.abs(est["grf_knee_nm"] - truth["reference_knee_nm"])
    )


def test_simulate_with_a_subject_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = tmp_path / "rec"
    args = ["simulate", "--scenario", "calibration", "--record", "--no-figures"]
    assert main([*args, "--out", str(rec)]) == 0
    subject = tmp_path / "subject.toml"
    assert main(["calibrate", str(rec / "calibration-sensors.csv"), "--out", str(subject)]) == 0
    capsys.readouterr()
    args = ["simulate", "--scenario", "mismatch", "--no-figures", "--json", "--out", str(tmp_path)]
    assert main([*args, "--subject", str(subject)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scenarios"]["mismatch"]["estimators"]["OBS"]["peak_error_nm"] <= 12.0
    assert main([*args, "--subject", str(subject), "--calibrate"]) == 2
    assert "not both" in capsys.readouterr().err
