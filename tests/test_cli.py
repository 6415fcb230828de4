"""The command line: simulate (table, JSON, figures), estimate from CSV, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import orthosis
from orthosis.cli import COMMANDS, Command, build_parser, main, register, register_module
from orthosis.metrics import METRIC_NAMES
from orthosis.recording import ESTIMATE_COLUMNS, read_recording, sensor_columns, write_csv
from orthosis.sim.anthropometry import subject_from_anthropometry
from orthosis.sim.runner import run_scenario
from orthosis.sim.scenarios import SCENARIO_NAMES, load_scenario


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict[str, object]:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)  # type: ignore[no-any-return]


def test_simulate_all_json_shape_and_metrics_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = _json(capsys, ["simulate", "--scenario", "all", "--out", str(tmp_path), "--json"])
    assert set(doc) >= {"scenarios"}
    scenarios = doc["scenarios"]
    assert isinstance(scenarios, dict)
    assert list(scenarios) == list(SCENARIO_NAMES)
    for entry in scenarios.values():
        assert isinstance(entry["reference_peak_nm"], float) and entry["reference_peak_nm"] > 100.0
        assert list(entry["estimators"]) == ["ID", "GRF", "OBS"]
        for metrics in entry["estimators"].values():
            assert set(metrics) >= set(METRIC_NAMES)
            assert all(isinstance(metrics[m], float) for m in METRIC_NAMES)
    # metrics.json holds the same JSON that --json printed.
    assert json.loads((tmp_path / "metrics.json").read_text()) == doc
    # One figure per scenario, PNG and SVG.
    for name in SCENARIO_NAMES:
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in (tmp_path / f"{name}.svg").read_bytes()[:2000]


def test_claims_hold_and_check_claims_exit_status(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["simulate", "--out", str(tmp_path), "--no-figures", "--check-claims"]
    assert main([*base, "--seat-calibration"]) == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    claims = doc["claims"]
    # 8 noise, 2 mismatch, 2 cop-step; initial-angles with calibration: GRF, OBS standing, 2 cal.
    assert len(claims) == 16
    assert all(c["holds"] for c in claims)
    assert "16 of 16 hold" in capsys.readouterr().out
    # A 20 Hz SVF doubles ID's lag: that claim fails, and --check-claims says so.
    assert main([*base, "--scenario", "noise", "--set", "svf.cutoff_hz=20"]) == 1
    out = capsys.readouterr().out
    assert "FAIL  noise           ID lags by 7-9 ms" in out


def test_simulate_prints_a_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--scenario", "mismatch", "--out", str(tmp_path), "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "mismatch" in out and "reference peak" in out
    for name in ("ID", "GRF", "OBS", *METRIC_NAMES):
        assert name in out
    assert not list(tmp_path.glob("*.png"))


def test_simulate_set_and_seed_and_seat_calibration_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["simulate", "--scenario", "noise", "--out", str(tmp_path), "--json", "--no-figures"]
    a = _json(capsys, [*base, "--seed", "5"])
    b = _json(capsys, [*base, "--seed", "5"])
    c = _json(capsys, [*base, "--seed", "6", "--set", "svf.cutoff_hz=20"])
    assert a == b  # bit-identical for the same seed
    id_a = a["scenarios"]["noise"]["estimators"]["ID"]  # type: ignore[index]
    id_c = c["scenarios"]["noise"]["estimators"]["ID"]  # type: ignore[index]
    assert id_c["lag_ms"] > 1.8 * id_a["lag_ms"]
    assert c["scenarios"]["noise"]["config"]["svf"]["cutoff_hz"] == 20.0  # type: ignore[index]
    cal = [
        "simulate",
        "--scenario",
        "initial-angles",
        "--out",
        str(tmp_path),
        "--json",
        "--no-figures",
    ]
    off = _json(capsys, cal)["scenarios"]["initial-angles"]  # type: ignore[index]
    on = _json(capsys, [*cal, "--seat-calibration"])["scenarios"]["initial-angles"]  # type: ignore[index]
    same = _json(capsys, [*cal, "--set", "estimator.seat_calibration=true"])["scenarios"]
    assert on == same["initial-angles"]  # type: ignore[index]
    assert abs(off["estimators"]["OBS"]["seated_mean_nm"]) > 5.0
    assert abs(on["estimators"]["OBS"]["seated_mean_nm"]) < 0.1
    assert abs(on["estimators"]["ID"]["seated_mean_nm"]) < 0.1


def test_simulate_print_config_is_a_loadable_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", "--scenario", "cop-step", "--print-config", "--set", "seed=3"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "copy.toml"
    path.write_text(text)
    sc = load_scenario(path)
    assert sc.table == load_scenario("cop-step", seed=3).table


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--scenario", "nope"], "neither a known name"),
        (["simulate", "--scenario", "noise", "--set", "svf.cutof_hz=20"], "unknown scenario key"),
        (["simulate", "--scenario", "noise", "--set", "sensors.shear=maybe"], "true or false"),
        (["simulate", "--monte-carlo", "0"], "N >= 1"),
        (["simulate", "--monte-carlo", "3", "--scenario", "all"], "one scenario"),
        (["estimate", "missing.csv", "--out", "x.csv"], "cannot read"),
        (["estimate", "missing.csv", "--out", "x.csv", "--body-mass", "80"], "together"),
    ],
)
def test_user_errors_exit_2_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    argv = [*argv, "--out", str(tmp_path / "o")] if argv[0] == "simulate" else argv
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1


def test_estimate_round_trip_is_bit_identical(tmp_path: Path) -> None:
    """Simulate --record writes the sensors; estimate reads them back and gives the same numbers."""
    assert (
        main(
            ["simulate", "--scenario", "noise", "--out", str(tmp_path), "--record", "--no-figures"]
        )
        == 0
    )
    out_csv = tmp_path / "est.csv"
    assert main(["estimate", str(tmp_path / "noise-sensors.csv"), "--out", str(out_csv)]) == 0
    direct = run_scenario(load_scenario("noise"))
    rows = np.genfromtxt(out_csv, delimiter=",", names=True)
    assert rows.dtype.names == ESTIMATE_COLUMNS
    for key in ("id", "grf", "obs", "disturbance"):
        prefix = "obs_disturbance" if key == "disturbance" else key
        assert np.array_equal(rows[f"{prefix}_ankle_nm"], direct.estimates[key][:, 0])
        assert np.array_equal(rows[f"{prefix}_knee_nm"], direct.estimates[key][:, 1])
    assert np.array_equal(np.round(rows["time_s"] * 1e6), direct.estimates["time_us"])
    settle = orthosis.Estimator().id_settle_samples  # the start is at rest: OBS valid with ID
    assert np.all(rows["obs_valid"][settle - 1 :] == 1)
    assert not rows["obs_valid"][: settle - 1].any()


def test_estimate_with_anthropometry_degrees_no_shear_and_sample_rate(tmp_path: Path) -> None:
    direct = run_scenario(load_scenario("mismatch"))
    s = direct.sensors
    path = tmp_path / "lab.csv"
    write_csv(
        path,
        {
            "ankle_angle_deg": np.degrees(s.samples[:, 0]),
            "knee_flexion_deg": np.degrees(s.samples[:, 1]),
            "toe_normal_n": s.samples[:, 2],
            "heel_normal_n": s.samples[:, 3],
        },
    )
    out = tmp_path / "est.csv"
    argv = ["estimate", str(path), "--out", str(out), "--body-mass", "100", "--height", "1.8"]
    assert main(argv) == 2  # no time_s column: the rate is required
    assert main([*argv, "--sample-rate-hz", "1000"]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    # Same subject through the library: identical estimates.
    subj = subject_from_anthropometry(100.0, 1.8)
    config = orthosis.EstimatorConfig(body=subj.body, foot=subj.foot, grf_shear=False)
    rec = read_recording(path, 1000.0)
    expect = orthosis.Estimator(config).run(rec.samples, rec.valid)
    assert np.array_equal(rows["obs_knee_nm"], expect["obs"][:, 1])
    assert np.array_equal(rows["grf_knee_nm"], expect["grf"][:, 1])
    # A 100 kg subject from the tables still reads the rise's large knee torque.
    assert np.max(rows["obs_knee_nm"]) > 100.0


def test_estimate_with_subject_file_and_invalid_cells(tmp_path: Path) -> None:
    direct = run_scenario(load_scenario("noise"))
    s = direct.sensors
    cols = sensor_columns(s.time_us, s.samples, s.valid)
    cols["knee_flexion_rad"] = cols["knee_flexion_rad"].copy()
    cols["knee_flexion_rad"][1500] = np.nan  # a lost encoder sample
    path = tmp_path / "rec.csv"
    write_csv(path, cols)
    subject = tmp_path / "subject.toml"
    subject.write_text(
        "[body]\nm3 = 35.7\nphi1_0_deg = 100.0\nphi2_0_deg = 5.0\n"
        "[estimator]\nseat_calibration = true\n[svf]\ncutoff_hz = 40.0\n"
    )
    out = tmp_path / "est.csv"
    assert main(["estimate", str(path), "--out", str(out), "--subject", str(subject)]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert rows["id_valid"][1500] == 0 and rows["id_valid"][1499] == 1
    assert np.all(np.isfinite(rows["obs_knee_nm"]))
    # One lost sample leaves OBS within a fraction of a N m of the uninterrupted run.
    assert np.max(np.abs(rows["obs_knee_nm"] - direct.estimates["obs"][:, 1])) < 0.5
    bad = tmp_path / "bad.toml"
    bad.write_text("[body]\nmass = 3\n")
    assert main(["estimate", str(path), "--out", str(out), "--subject", str(bad)]) == 2


def test_recording_rejects_malformed_files(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text("time_s,ankle_angle_rad\n0.0,1.7\n")
    with pytest.raises(orthosis.ShapeError, match="knee_flexion"):
        read_recording(path)
    path.write_text(
        "time_s,ankle_angle_rad,knee_flexion_rad,toe_normal_n,heel_normal_n\n"
        "0.0,1.7,1.6,100,200\n0.001,1.7,x,100,200\n"
    )
    with pytest.raises(orthosis.ShapeError, match="not a number"):
        read_recording(path)
    path.write_text(
        "time_s,ankle_angle_rad,knee_flexion_rad,toe_normal_n,heel_normal_n\n"
        + "".join(f"{t},1.7,1.6,100,200\n" for t in (0.0, 0.001, 0.002, 0.0035, 0.0045))
    )
    with pytest.raises(orthosis.SampleTimeError, match=r":5: time_s jumps by 1\.5 ms"):
        read_recording(path)


def test_anthropometry_of_the_papers_subject() -> None:
    subj = subject_from_anthropometry(100.0, 1.8)
    b = subj.body
    assert (b.m1, b.m2, b.m3) == pytest.approx((4.65, 10.0, 33.9))
    # m3 is one leg's share of the mass above the hips: M/2 - shank - thigh - foot (Winter).
    assert b.m3 == pytest.approx(50.0 - b.m1 - b.m2 - subj.foot.mass)
    assert (b.l1, b.l2) == pytest.approx((0.246 * 1.8, 0.245 * 1.8))
    assert b.j1 == pytest.approx(b.m1 * (0.643 * b.l1) ** 2)
    # J1 about the ankle exceeds the parallel-axis term of a centroid at mid-shank (physical).
    assert b.j1 > b.m1 * b.l1**2 / 4
    assert subj.foot.mass == pytest.approx(1.45) and subj.foot.ankle_height == pytest.approx(0.0702)
    with pytest.raises(orthosis.ParameterError):
        subject_from_anthropometry(5.0, 1.8)


def test_estimate_help_documents_every_column(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["estimate", "--help"])
    text = capsys.readouterr().out
    for name in (
        "time_s",
        "ankle_angle_rad",
        "knee_flexion_rad",
        "toe_normal_n",
        "heel_normal_n",
        "toe_shear_n",
        "heel_shear_n",
        "ankle_valid",
        "knee_valid",
        "insole_valid",
    ):
        assert name in text
    assert "Winter" in text and "--sample-rate-hz" in text


def test_python_dash_m_and_help() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "orthosis", "--help"],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert proc.returncode == 0
    assert "simulate" in proc.stdout and "estimate" in proc.stdout


def test_json_is_bit_identical_across_processes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["simulate", "--scenario", "noise", "--json", "--no-figures", "--seed", "21"]
    here = _json(capsys, [*argv, "--out", str(tmp_path / "a")])
    proc = subprocess.run(
        [sys.executable, "-m", "orthosis", *argv, "--out", str(tmp_path / "b")],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    assert json.loads(proc.stdout) == here


def test_subcommands_register_cleanly(capsys: pytest.CaptureFixture[str]) -> None:
    before = list(COMMANDS)
    try:
        register(
            Command(
                "hello",
                "say hello",
                "Say hello.",
                lambda p: p.add_argument("--name", default="world"),
                lambda a: print(f"hello {a.name}") or 0,
            )
        )
        assert "hello" in build_parser().format_help()
        assert main(["hello", "--name", "knee"]) == 0
        assert capsys.readouterr().out == "hello knee\n"
    finally:
        COMMANDS[:] = before


def test_subcommand_from_another_module(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "orthosis_cli_plugin_probe.py").write_text(
        "def add_arguments(parser):\n    parser.add_argument('--n', type=int, default=1)\n"
        "def run(args):\n    print('probe', args.n * 2)\n    return 3\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    before = list(COMMANDS)
    try:
        register_module("probe", "a probe", "A probe.", "orthosis_cli_plugin_probe")
        assert main(["probe", "--n", "21"]) == 3
        assert capsys.readouterr().out == "probe 42\n"
    finally:
        COMMANDS[:] = before
