"""Recordings at their own rate, with jitter, several rates, other formats, and the CAN log."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import orthosis
from orthosis.cli import main
from orthosis.io.c3d import write_c3d
from orthosis.io.opensim import write_sto
from orthosis.recording import read_recording, sensor_columns, write_csv
from orthosis.sim.runner import run_scenario
from orthosis.sim.scenarios import load_scenario

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def motion() -> dict[str, np.ndarray]:
    """Simulate the noise scenario at 1 kHz: the motion every other file is made of."""
    r = run_scenario(load_scenario("noise"))
    t = r.sensors.time_us * 1e-6
    return {
        "t": t,
        "samples": r.sensors.samples,
        "grf": r.estimates["grf"][:, 1],
        "obs": r.estimates["obs"][:, 1],
        "ref": r.truth.torque_nm[:, 1],
    }


def _resampled(motion: dict[str, np.ndarray], rate: float, jitter_s: float, seed: int) -> dict:
    """Resample the 1 kHz motion at another rate, the stamps jittered uniformly by +-jitter_s."""
    rng = np.random.default_rng(seed)
    n = int(motion["t"][-1] * rate)
    t = np.arange(n) / rate
    stamp = t + rng.uniform(-jitter_s, jitter_s, n)
    stamp[0] = 0.0
    cols = {"time_s": stamp}
    for j, name in enumerate(orthosis.recording.SAMPLE_COLUMNS):
        cols[name] = np.interp(t, motion["t"], motion["samples"][:, j])
    return cols


def _rms_vs_1khz(out_csv: Path, motion: dict[str, np.ndarray], key: str) -> float:
    rows = np.genfromtxt(out_csv, delimiter=",", names=True)
    keep = rows["time_s"] > 0.3  # after the filters settle
    ref = np.interp(rows["time_s"][keep], motion["t"], motion[key])
    return float(np.sqrt(np.mean((rows[f"{key}_knee_nm"][keep] - ref) ** 2)))


@pytest.mark.parametrize(("rate", "jitter_s"), [(1024.0, 2e-4), (300.0, 2e-4), (2000.0, 1e-4)])
def test_any_rate_with_jitter_matches_the_1khz_estimates(
    tmp_path: Path, motion: dict[str, np.ndarray], rate: float, jitter_s: float
) -> None:
    path = tmp_path / "rec.csv"
    write_csv(path, _resampled(motion, rate, jitter_s, seed=int(rate)))
    out = tmp_path / "est.csv"
    cutoff = ["--cutoff-hz", "40"] if rate > 100 else []
    assert main(["estimate", str(path), "--out", str(out), *cutoff]) == 0
    rec = read_recording(path)
    assert rec.dt_s == pytest.approx(1.0 / rate, rel=2e-3)
    assert rec.lost is not None and not rec.lost.any()
    for key in ("grf", "obs"):
        rms = _rms_vs_1khz(out, motion, key)
        print(f"{rate:g} Hz {key.upper()} RMS against 1 kHz: {rms:.3f} N m")
        assert rms < 2.0, (rate, key, rms)


def test_lost_samples_are_flagged_and_stepped_invalid(tmp_path: Path, motion: dict) -> None:
    cols = sensor_columns(
        np.round(motion["t"] * 1e6).astype(np.int64),
        motion["samples"],
        np.ones((motion["t"].size, 3), dtype=bool),
    )
    keep = np.ones(motion["t"].size, dtype=bool)
    keep[1500:1510] = False  # 10 rows missing: a gap of 11 ms
    path = tmp_path / "gap.csv"
    write_csv(path, {k: v[keep] for k, v in cols.items()})
    out = tmp_path / "est.csv"
    assert main(["estimate", str(path), "--out", str(out), "--json"]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert rows.shape[0] == motion["t"].size
    assert np.flatnonzero(rows["sample_lost"]).tolist() == list(range(1500, 1510))
    assert not rows["id_valid"][1500:1510].any()


def test_several_rates_in_one_file(tmp_path: Path, motion: dict[str, np.ndarray]) -> None:
    """Angles at 200 Hz (every fifth row) beside insole forces at 1 kHz."""
    cols = {"time_s": motion["t"]}
    for j, name in enumerate(orthosis.recording.SAMPLE_COLUMNS):
        v = motion["samples"][:, j].copy()
        if j < 2:
            v[np.arange(v.size) % 5 != 0] = np.nan
        cols[name] = v
    path = tmp_path / "multi.csv"
    write_csv(path, cols)
    out = tmp_path / "est.csv"
    assert main(["estimate", str(path), "--out", str(out)]) == 0
    for key in ("grf", "obs"):
        assert _rms_vs_1khz(out, motion, key) < 2.0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert rows["obs_valid"][500:].all()


def test_spreadsheet_csv_with_a_bom_and_own_column_names(tmp_path: Path, motion: dict) -> None:
    names = ["Time", "Ankle", "Knee", "Toe", "Heel"]
    text = ",".join(names) + "\r\n"
    for i in range(0, 3001):
        s = motion["samples"][i]
        text += f"{motion['t'][i]:.3f},{np.degrees(s[0])},{np.degrees(s[1])},{s[2]},{s[3]}\r\n"
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    out = tmp_path / "est.csv"
    mapping = (
        "time_s=Time,ankle_angle_deg=Ankle,knee_flexion_deg=Knee,toe_normal_n=Toe,"
        "heel_normal_n=Heel"
    )
    assert main(["estimate", str(path), "--out", str(out), "--columns", mapping]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert rows.shape[0] == 3001 and rows["obs_valid"][100:].all()


def test_total_force_and_cop_equals_the_toe_heel_file(tmp_path: Path, motion: dict) -> None:
    s = motion["samples"]
    foot = orthosis.FootParams()
    total = s[:, 2] + s[:, 3]
    cop = (s[:, 2] * foot.toe - s[:, 3] * foot.heel) / total
    base = {"time_s": motion["t"], "ankle_angle_rad": s[:, 0], "knee_flexion_rad": s[:, 1]}
    a, b = tmp_path / "cells.csv", tmp_path / "cop.csv"
    write_csv(
        a,
        {**base, "toe_normal_n": s[:, 2], "heel_normal_n": s[:, 3]},
    )
    write_csv(b, {**base, "normal_force_n": total, "cop_m": cop})
    ra, rb = read_recording(a), read_recording(b)
    np.testing.assert_allclose(rb.samples, ra.samples, rtol=0, atol=1e-9)
    oa = orthosis.Estimator(orthosis.EstimatorConfig(grf_shear=False)).run(ra.samples)
    ob = orthosis.Estimator(orthosis.EstimatorConfig(grf_shear=False)).run(rb.samples)
    assert np.max(np.abs(oa["grf"] - ob["grf"])) < 1e-9


def test_opensim_sto_written_and_read_back(tmp_path: Path, motion: dict) -> None:
    cols = sensor_columns(
        np.round(motion["t"] * 1e6).astype(np.int64), motion["samples"], np.ones((3001, 3), bool)
    )
    path = tmp_path / "rec.sto"
    with path.open("wb") as fh:
        write_sto(fh, cols)
    assert path.read_text().splitlines()[4] == "inDegrees=no"
    back = read_recording(path)
    np.testing.assert_array_equal(back.samples, motion["samples"])
    out = tmp_path / "est.sto"
    assert main(["estimate", str(path), "--out", str(out)]) == 0
    est = read_recording.__globals__["np"].genfromtxt(  # the .sto table: tab-separated
        out, delimiter="\t", names=True, skip_header=7
    )
    assert est["obs_knee_nm"].size == 3001


def test_opensim_mot_conventions(tmp_path: Path, motion: dict) -> None:
    """OpenSim's conventions are mapped onto ours.

    The ankle (dorsiflexion, 0 = foot at right angles), the knee (flexion negative), degrees and a
    lab-frame CoP.
    """
    s = motion["samples"]
    foot = orthosis.FootParams()
    total = s[:, 2] + s[:, 3]
    cop = (s[:, 2] * foot.toe - s[:, 3] * foot.heel) / total
    ankle_x = 0.31
    lines = [
        "walk",
        "version=1",
        "nRows=3001",
        "nColumns=6",
        "inDegrees=yes",
        f"ankle_x_m={ankle_x}",
        "endheader",
        "time\tankle_angle_r\tknee_angle_r\tground_force_vy\tground_force_px\tother",
    ]
    for i in range(3001):
        lines.append(
            f"{float(motion['t'][i])!r}\t{float(90.0 - np.degrees(s[i, 0]))!r}\t"
            f"{float(-np.degrees(s[i, 1]))!r}\t{float(total[i])!r}\t{float(cop[i] + ankle_x)!r}\t0"
        )
    path = tmp_path / "walk.mot"
    path.write_text("\n".join(lines) + "\n")
    rec = read_recording(path)
    np.testing.assert_allclose(rec.samples[:, :2], s[:, :2], atol=1e-12)
    np.testing.assert_allclose(rec.samples[:, 2:4], s[:, 2:4], atol=1e-9)


def test_c3d_written_by_ezc3d_and_read_back(tmp_path: Path, motion: dict) -> None:
    """Angles as motion-capture points at 200 Hz, insole forces as analog channels at 1 kHz."""
    s = motion["samples"]
    frames = slice(0, 3000, 5)
    path = tmp_path / "lab.c3d"
    write_c3d(
        path,
        {"ankle_angle_deg": np.degrees(s[frames, 0]), "knee_flexion_deg": np.degrees(s[frames, 1])},
        200.0,
        {
            "toe_normal_n": s[:3000, 2],
            "heel_normal_n": s[:3000, 3],
            "toe_shear_n": s[:3000, 4],
            "heel_shear_n": s[:3000, 5],
        },
        1000.0,
    )
    rec = read_recording(path)
    assert rec.dt_s == pytest.approx(1e-3) and rec.samples.shape[0] == 3000
    # float32 in the file: forces to 1e-4 N
    np.testing.assert_allclose(rec.samples[:, 2], s[:3000, 2], atol=1e-3)
    out = tmp_path / "est.csv"
    assert main(["estimate", str(path), "--out", str(out)]) == 0
    assert _rms_vs_1khz(out, motion, "obs") < 2.0


@pytest.mark.hil
def test_can_log_of_a_rig_run_equals_the_nodes_estimates(tmp_path: Path) -> None:
    from hil.runner import RigConfig, run

    log = tmp_path / "x.blf"
    res = run(RigConfig(scenario="cop-step", log_path=log))
    # The node's estimators are the scenario's ("Mod." body): the same subject offline.
    body = load_scenario("cop-step").estimator_config().body.to_dict()
    subject = tmp_path / "subject.toml"
    subject.write_text(
        "[body]\n"
        + "".join(f"{k} = {v!r}\n" for k, v in body.items() if k not in ("phi1_0", "phi2_0"))
    )
    out = tmp_path / "est.csv"
    assert main(["estimate", str(log), "--out", str(out), "--subject", str(subject)]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert rows.shape[0] == res.history["id_nm"].size
    for key in ("id", "grf", "obs"):
        diff = np.max(np.abs(rows[f"{key}_knee_nm"] - res.history[f"{key}_nm"]))
        assert diff <= 1e-9, (key, diff)


def test_can_log_window_without_frames_and_bad_figure_leave_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A CAN log's window holding no sample, or a figure that cannot be written: no output.

    The window is an error naming the log's span; the figure's format is refused before any work.
    """
    from hil.runner import RigConfig, run

    log = tmp_path / "x.asc"
    run(RigConfig(scenario="noise", log_path=log))
    out = tmp_path / "est.csv"
    assert main(["estimate", str(log), "--start", "50", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    span = "no samples in the window --start 50 s (the log's samples span 0 to 3 s)"
    assert err.count("\n") == 1 and span in err, err
    assert not out.exists()
    assert main(["estimate", str(log), "--figure", str(tmp_path / "f.xyz"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "f.xyz" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.asc", "x.asc.json"]  # the rig's


def test_can_log_of_another_protocol_version_is_refused(tmp_path: Path) -> None:
    import can

    from orthosis import _core, wire

    status = wire.frame_id("EstimatorStatus")
    fields = {
        "EstimatorState": 0,
        "FaultCode": 0,
        "ProtocolVersion": 9,
        "RejectedFrameCount": 0,
        "DeadlineMissCount": 0,
        "ReEnableAck": 0,
    }
    data = _core.wire_encode("EstimatorStatus", fields, 0)
    path = tmp_path / "old.asc"
    with can.Logger(str(path)) as logger:
        logger.on_message_received(
            can.Message(arbitration_id=status, data=data, timestamp=0.0, is_extended_id=False)
        )
    assert main(["estimate", str(path), "--out", str(tmp_path / "o.csv")]) == 2
    assert not (tmp_path / "o.csv").exists()


# --- implausible input: one line, exit 2, no output file -----------------------------------------


def _write(tmp_path: Path, motion: dict, change: dict[str, np.ndarray]) -> Path:
    cols = sensor_columns(
        np.round(motion["t"] * 1e6).astype(np.int64), motion["samples"], np.ones((3001, 3), bool)
    )
    cols.update(change)
    path = tmp_path / "rec.csv"
    write_csv(path, cols)
    return path


@pytest.mark.parametrize(
    ("change", "extra", "message"),
    [
        (lambda m: {"ankle_angle_rad": np.degrees(m["samples"][:, 0])}, [], "look like degrees"),
        (
            lambda m: {
                "toe_normal_n": m["samples"][:, 2] / 9.81,
                "heel_normal_n": m["samples"][:, 3] / 9.81,
            },
            [],
            "look like kg",
        ),
        (lambda m: {"time_s": m["t"] * 1e3}, [], "look like milliseconds"),
        (
            lambda m: {"time_s": np.where(np.arange(3001) == 700, 0.5, m["t"])},
            [],
            ":702: time_s does not increase",
        ),
        (lambda m: {}, ["--cutoff-hz", "600"], "Nyquist frequency 500 Hz"),
        (lambda m: {}, ["--columns", "ankle_angle_rad=nope"], "'nope', which the file does not"),
        (lambda m: {}, ["--set", "svf.cutof_hz=3"], "unknown estimator setting"),
    ],
)
def test_implausible_input_is_an_error_naming_column_row_and_cause(
    tmp_path: Path, motion: dict, capsys: pytest.CaptureFixture[str], change, extra, message
) -> None:
    path = _write(tmp_path, motion, change(motion))
    out = tmp_path / "out" / "est.csv"
    assert main(["estimate", str(path), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert (
        not out.exists() and not list((tmp_path / "out").glob("*")) if out.parent.exists() else True
    )


def test_out_dash_streams_to_stdout_and_window_and_set(
    tmp_path: Path, motion: dict, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, motion, {})
    argv = [
        "estimate",
        str(path),
        "--out",
        "-",
        "--start",
        "1",
        "--end",
        "2",
        "--set",
        "svf.cutoff_hz=20",
        "--json",
    ]
    assert main(argv) == 0
    cap = capsys.readouterr()
    lines = cap.out.splitlines()
    assert lines[0].startswith("time_s,") and len(lines) == 1 + 1001
    assert float(lines[1].split(",")[0]) == 1.0
    summary = json.loads(cap.err)
    assert summary["cutoff_hz"] == 20.0 and summary["samples"] == 1001
    assert not (tmp_path / "-").exists()


def test_figure_and_summary(tmp_path: Path, motion: dict, capsys) -> None:
    path = _write(tmp_path, motion, {"reference_knee_nm": motion["ref"]})
    fig = tmp_path / "f.png"
    assert main(["estimate", str(path), "--figure", str(fig)]) == 0
    out = capsys.readouterr().out
    assert "3001 rows, 3001 samples at 1000 Hz" in out and "against reference_knee_nm" in out
    assert fig.read_bytes()[:4] == b"\x89PNG"


# --- the API -------------------------------------------------------------------------------------


def test_step_refuses_a_time_jump_or_backwards() -> None:
    est = orthosis.Estimator()
    est.step(0, 1.74, 1.65, 25, 80, 0, 0)
    with pytest.raises(orthosis.SampleTimeError, match="5000000 us after"):
        est.step(5_000_000, 1.74, 1.65, 25, 80, 0, 0)
    with pytest.raises(orthosis.SampleTimeError, match="not after"):
        est.step(0, 1.74, 1.65, 25, 80, 0, 0)
    est.step(1000, 1.74, 1.65, 25, 80, 0, 0)


def test_run_continues_the_previous_call_or_says_it_was_not_reset() -> None:
    samples = np.tile([1.74, 1.65, 25.0, 80.0, 0.0, 0.0], (100, 1))
    est = orthosis.Estimator()
    a = est.run(samples)
    b = est.run(samples)
    assert b["time_us"][0] == a["time_us"][-1] + 1000
    with pytest.raises(orthosis.SampleTimeError, match="omit t0_us to continue"):
        est.run(samples, t0_us=0)
    est.reset()
    assert est.run(samples, t0_us=0)["time_us"][0] == 0
    with pytest.raises(orthosis.ParameterError, match="t0_us"):
        orthosis.Estimator().run(samples, t0_us=-5)
    # 1024 Hz: the grid does not drift (977 us rounded per step would be 448 us/s late).
    fast = orthosis.Estimator(orthosis.EstimatorConfig(dt=1 / 1024)).run(
        np.tile(samples[0], (1025, 1))
    )
    assert fast["time_us"][1024] == 1_000_000


def test_reprs_show_the_values_and_signatures_the_defaults() -> None:
    import inspect

    text = repr(orthosis.EstimatorConfig(cutoff_hz=25.0))
    assert text.startswith("EstimatorConfig(body=BodyParams(m1=") and "cutoff_hz=25.0" in text
    assert "assist_ratio=0.5" in repr(orthosis.NodeConfig())
    sig = inspect.signature(orthosis.BodyParams)
    ref = orthosis.BodyParams.reference()
    assert sig.parameters["phi1_0"].default == ref.phi1_0
    assert sig.parameters["phi2_0"].default == ref.phi2_0


def test_readme_python_example_runs_as_printed(capsys: pytest.CaptureFixture[str]) -> None:
    code = re.search(r"```python\n(.*?)```", README.read_text(), re.S)
    assert code is not None
    exec(compile(code.group(1), "README.md", "exec"), {})
    assert abs(float(capsys.readouterr().out)) < 1.0


def test_a_window_without_a_time_column_counts_the_rows_read(tmp_path: Path, motion: dict) -> None:
    """Without time_s a row's time is its index in the file: a window past the first block.

    The file is the 1 kHz motion repeated to 400,000 rows (several blocks of 131,072), every other
    copy reversed in time (sit down again) so that the angles are continuous (a copy joined to the
    next, standing to seated in one sample, is refused as not one recording); the window
    [150 s, 160 s] of the file without a time column (rate given) must give the estimates of the
    same window of the file with one, at the same times.
    """
    there_and_back = np.concatenate([motion["samples"], motion["samples"][::-1]])
    reps = -(-400_000 // there_and_back.shape[0])
    samples = np.tile(there_and_back, (reps, 1))[:400_000]
    cols = {n: samples[:, j] for j, n in enumerate(orthosis.recording.SAMPLE_COLUMNS)}
    timed, untimed = tmp_path / "timed.csv", tmp_path / "untimed.csv"
    for path, c in ((timed, {"time_s": np.arange(400_000) * 1e-3, **cols}), (untimed, cols)):
        write_csv(path, c)
    window = ["--start", "150", "--end", "160", "--sample-rate-hz", "1000"]
    out_t, out_u = tmp_path / "t.csv", tmp_path / "u.csv"
    assert main(["estimate", str(timed), "--out", str(out_t), *window]) == 0
    assert main(["estimate", str(untimed), "--out", str(out_u), *window]) == 0
    a = np.genfromtxt(out_t, delimiter=",", names=True)
    b = np.genfromtxt(out_u, delimiter=",", names=True)
    assert a.size == b.size == 10_001
    assert b["time_s"][0] == pytest.approx(150.0, abs=1e-9)
    assert b["time_s"][-1] == pytest.approx(160.0, abs=1e-9)
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_two_recordings_joined_name_the_file_line_of_the_join(
    tmp_path: Path, motion: dict, capsys: pytest.CaptureFixture[str]
) -> None:
    """A recording joined to another is refused at the join's file line, with no output file.

    Seated, then standing in the next sample, past the first block of 131,072 rows.
    """
    there_and_back = np.concatenate([motion["samples"], motion["samples"][::-1]])
    first = np.tile(there_and_back, (-(-150_000 // there_and_back.shape[0]), 1))[:150_000]
    standing = motion["samples"][-500:]
    assert np.abs(first[-1, :2] - standing[0, :2]).max() > 0.5  # a jump no joint makes in 1 ms
    samples = np.concatenate([first, standing])
    cols = {"time_s": np.arange(samples.shape[0]) * 1e-3}
    cols |= {c: samples[:, j] for j, c in enumerate(orthosis.recording.SAMPLE_COLUMNS)}
    path = tmp_path / "joined.csv"
    write_csv(path, cols)
    out = tmp_path / "est.csv"
    assert main(["estimate", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    # the header is line 1, row k is line k + 2: the join is row 150,000
    assert f"{path}:150002: " in err and "not one continuous recording" in err, err
    assert not out.exists()


def test_obs_flagged_valid_after_any_start_is_within_4_nm(motion: dict) -> None:
    """A recording cut anywhere (mid-rise too): OBS is valid only once its start has converged.

    The EKF starts at rest; a start at rest (both angles within 2 mrad over ID's 64-sample window)
    is valid from sample 63 on, any other after the 0.5 s window. Wherever the flag says valid, the
    OBS knee torque is within 4 N m of the truth (the run from the seated start: 2.7 N m); before
    the window a start at 1.0 s was 162 N m off while flagged valid.
    """
    worst = 0.0
    starts = {"rest": 0, "moving": 0}
    for start in range(0, motion["samples"].shape[0] - 600, 100):
        e = orthosis.Estimator().run(motion["samples"][start:])
        ok = e["valid"][:, 2]
        first = int(np.argmax(ok))
        assert first in (63, 500), (start, first)
        starts["rest" if first == 63 else "moving"] += 1
        err = np.abs(e["obs"][:, 1] - motion["ref"][start:])
        worst = max(worst, float(err[ok].max()))
    assert worst <= 4.0, worst
    assert starts["rest"] >= 5 and starts["moving"] >= 5, starts


@pytest.mark.parametrize("gap", [150, 500, 3000])
def test_after_a_long_loss_the_estimates_restart_as_a_fresh_estimator(
    motion: dict, gap: int
) -> None:
    """Every input lost for longer than 100 samples: from the first sample back, a fresh start.

    The filters restart there, so the estimates (and flags) are a fresh estimator's on the same
    samples; before, OBS read -591 N m flagged valid after a 0.5 s gap and ID -1e6 N m after 1 h.
    """
    s, v = motion["samples"], np.ones((motion["samples"].shape[0], 3), dtype=bool)
    back = 1300  # mid-rise
    est = orthosis.Estimator()
    est.run(s[:1000], v[:1000])
    est.run(np.zeros((gap, 6)), np.zeros((gap, 3), dtype=bool))
    after = est.run(s[back:], v[back:], full=True)
    fresh = orthosis.Estimator().run(s[back:], v[back:], full=True)
    for key in ("id", "grf", "obs", "disturbance", "valid", "state", "svf"):
        np.testing.assert_array_equal(after[key], fresh[key], err_msg=key)
    ok = after["valid"][:, 2]
    assert int(np.argmax(ok)) == 500  # moving: the start window
    assert np.abs(after["obs"][:, 1] - motion["ref"][back:])[ok].max() < 4.0


def test_held_forces_make_obs_invalid_until_it_recovers(motion: dict) -> None:
    """The insole lost for more than 5 samples: OBS invalid from the 6th, then recovering.

    Once the forces are back OBS is invalid for 3 n + 60 samples after a hold of n <= 100, and the
    observer restarts after a longer one (mid-rise: the 0.5 s window). Wherever OBS is
    flagged valid it is within 5.5 N m of the truth for insole losses of 3 to 1000 samples at any
    point (measured: 5.33 N m; before this rule 109 N m after a 1 s loss).
    """
    s, ref = motion["samples"], motion["ref"]
    worst = 0.0
    for length in (3, 6, 20, 300, 1000):
        for start in range(300, 2000, 100):
            v = np.ones((s.shape[0], 3), dtype=bool)
            v[start : start + length, 2] = False
            e = orthosis.Estimator().run(s, v)
            ok = e["valid"][:, 2]
            if length > 5:
                assert not ok[start + 5 : start + length].any()
            worst = max(worst, float(np.abs(e["obs"][:, 1] - ref)[ok].max()))
    assert worst < 5.5, worst


def test_a_long_loss_restarts_the_observer_when_the_forces_come_back_later(motion: dict) -> None:
    """The angles lost for 300 samples mid-rise, the insole for the last 53 and 3 more.

    OBS stays invalid until both are back and then restarts there, as a fresh estimator would on
    the samples from there on (before, the angles' long loss was forgotten when they came back
    without the forces, and the drifted observer only waited out the short hold's recovery).
    """
    s = motion["samples"]
    v = np.ones((s.shape[0], 3), dtype=bool)
    v[1000:1300, :2] = False
    v[1250:1303, 2] = False
    e = orthosis.Estimator().run(s, v)
    fresh = orthosis.Estimator().run(s[1303:])
    assert not e["valid"][1300:1303, 2].any()
    np.testing.assert_array_equal(e["obs"][1303:], fresh["obs"])
    np.testing.assert_array_equal(e["valid"][1303:, 2], fresh["valid"][:, 2])
