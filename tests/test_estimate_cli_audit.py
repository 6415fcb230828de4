"""The audit of ``orthosis estimate``: each defect found, with the behaviour that replaces it.

1. a reference column on any sample grid (1024/300 Hz, jitter, lost samples) gives the metrics of
   ``simulate``, not a lag_s error with the output left behind;
2. a window the recording does not reach is "not available" with a note, not an error;
3. ``--set`` values are typed as ``simulate --set`` types them;
4. an unsupported ``--figure`` format is refused before any work;
5. a ``--start/--end`` window that holds no row is an error naming the file's span;
6. the README's estimate commands print what the README shows.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest

import orthosis
from orthosis.cli import main
from orthosis.metrics import METRIC_NAMES
from orthosis.recording import write_csv

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory, noise_record: Path) -> dict:
    """``simulate --scenario noise --record``: its sensor file and the metrics simulate printed."""
    out = tmp_path_factory.mktemp("sim")
    for name in ("noise-sensors.csv", "metrics.json"):
        shutil.copy(noise_record / name, out / name)
    path = out / "noise-sensors.csv"
    rows = np.genfromtxt(path, delimiter=",", names=True)
    metrics = json.loads((out / "metrics.json").read_text())["scenarios"]["noise"]["estimators"]
    return {"path": path, "rows": rows, "metrics": metrics}


def _on_grid(recorded: dict, rate: float, jitter_s: float, seed: int) -> dict[str, np.ndarray]:
    """Resample the recording at `rate`, its stamps jittered uniformly by +-jitter_s."""
    rows = recorded["rows"]
    rng = np.random.default_rng(seed)
    t = np.arange(int(3.0 * rate) + 1) / rate
    cols = {"time_s": t + rng.uniform(-jitter_s, jitter_s, t.size)}
    cols["time_s"][0] = 0.0
    for name in (*orthosis.recording.SAMPLE_COLUMNS, "reference_knee_nm"):
        cols[name] = np.interp(t, rows["time_s"], rows[name])
    return cols


def _estimate(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict]:
    status = main(["estimate", *argv, "--json"])
    cap = capsys.readouterr()
    text = cap.err if "-" in argv else cap.out
    return status, (json.loads(text) if status == 0 else {"error": cap.err})


# --- 1. metrics on the recording's sample grid ----------------------------------------------------


def test_the_simulators_recording_gives_simulates_metrics(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, doc = _estimate([str(recorded["path"])], capsys)
    assert status == 0
    for est, m in recorded["metrics"].items():
        for name in METRIC_NAMES:
            assert doc["metrics"][est][name] == pytest.approx(m[name], rel=1e-9, abs=1e-9)
    assert doc["metric_notes"] == []


@pytest.mark.parametrize(
    ("rate", "jitter_s", "lost"),
    [(1024.0, 0.0, 0), (300.0, 0.0, 0), (1000.0, 2e-4, 0), (2000.0, 1e-4, 0), (1000.0, 0.0, 10)],
)
def test_any_grid_gives_the_metrics_of_simulate(
    recorded: dict,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    rate: float,
    jitter_s: float,
    lost: int,
) -> None:
    cols = _on_grid(recorded, rate, jitter_s, seed=int(rate) + lost)
    if lost:
        keep = np.ones(cols["time_s"].size, dtype=bool)
        keep[1500 : 1500 + lost] = False  # 10 rows missing mid-rise
        cols = {k: v[keep] for k, v in cols.items()}
    path = tmp_path / "rec.csv"
    write_csv(path, cols)
    out = tmp_path / "est.csv"
    status, doc = _estimate([str(path), "--out", str(out)], capsys)
    assert status == 0, doc
    assert out.exists() and doc["lost_samples"] == lost
    sim = recorded["metrics"]
    for est in ("GRF", "OBS"):
        m = doc["metrics"][est]
        assert all(np.isfinite(m[k]) for k in METRIC_NAMES), m
        # GRF and OBS follow the reference without lag at any rate; the means are the same
        # motion's (resampling by interpolation smooths the 1 N force noise: a lower RMSE).
        assert abs(m["lag_ms"] - sim[est]["lag_ms"]) < 0.1, (est, m)
        assert abs(m["seated_mean_nm"] - sim[est]["seated_mean_nm"]) < 0.1, (est, m)
        assert abs(m["standing_mean_nm"] - sim[est]["standing_mean_nm"]) < 0.1, (est, m)
        assert 0.3 < m["rmse_nm"] < sim[est]["rmse_nm"] + 0.05, (est, m)
    if not lost:  # ID's lag is its filter's, 2/w = 7.96 ms, at every rate
        assert abs(doc["metrics"]["ID"]["lag_ms"] - 7.96) < 0.1, doc["metrics"]["ID"]


def test_lost_samples_with_out_dash_exit_0(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = _on_grid(recorded, 1000.0, 0.0, seed=0)
    keep = np.ones(cols["time_s"].size, dtype=bool)
    keep[1500:1510] = False
    path = tmp_path / "gap.csv"
    write_csv(path, {k: v[keep] for k, v in cols.items()})
    assert main(["estimate", str(path), "--out", "-"]) == 0
    cap = capsys.readouterr()
    assert cap.out.startswith("time_s,") and cap.out.count("\n") == 1 + 3001
    assert "10 lost samples in 1 gaps" in cap.err and "against reference_knee_nm" in cap.err


# --- 2. windows the recording does not reach ------------------------------------------------------


def test_a_window_without_the_metrics_windows_is_not_available(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "w.csv"
    argv = [str(recorded["path"]), "--start", "1", "--end", "2", "--out", str(out)]
    status, doc = _estimate(argv, capsys)
    assert status == 0 and out.exists()
    assert doc["samples"] == 1001
    for m in doc["metrics"].values():
        assert m["seated_mean_nm"] is None and m["standing_mean_nm"] is None
        assert m["noise_std_nm"] is None
        assert m["rmse_nm"] > 0 and m["peak_error_nm"] > 0 and m["lag_ms"] is not None
    # GRF is static: right from its first sample, over what there is.
    assert doc["metrics"]["GRF"]["rmse_nm"] < 1.0 and abs(doc["metrics"]["GRF"]["lag_ms"]) < 1.0
    assert doc["metric_notes"] == [
        "seated_mean_nm: not available (no sample in the seated window [0.25, 0.5) s)",
        "standing_mean_nm, noise_std_nm: not available (no sample in the standing window "
        "[2.5, 3] s)",
        "lag_ms: over 1 to 2 s only (the lag window is [0.3, 2.3] s and +-100 ms)",
    ]
    # The printed table: "-" in those cells and the notes under it.
    assert main(["estimate", *argv]) == 0
    text = capsys.readouterr().out
    grf = next(line for line in text.splitlines() if line.startswith("  GRF   "))
    assert grf.split()[2:4] == ["-", "-"] and grf.split()[-1] == "-"
    assert "  note: seated_mean_nm: not available" in text


def test_a_short_recording_reports_what_is_there(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = _on_grid(recorded, 1000.0, 0.0, seed=0)
    path = tmp_path / "seated.csv"
    write_csv(path, {k: v[:450] for k, v in cols.items()})  # 0.45 s, seated only
    out = tmp_path / "s.csv"
    status, doc = _estimate([str(path), "--out", str(out)], capsys)
    assert status == 0 and out.exists()
    grf = doc["metrics"]["GRF"]
    assert grf["seated_mean_nm"] == pytest.approx(
        recorded["metrics"]["GRF"]["seated_mean_nm"], abs=0.05
    )
    assert grf["standing_mean_nm"] is None and grf["noise_std_nm"] is None
    assert grf["lag_ms"] is None  # a constant reference has no lag
    assert any(n.startswith("lag_ms: not available (undefined") for n in doc["metric_notes"])
    assert doc["metric_notes"][0] == (
        "seated_mean_nm: over 0.25 to 0.449 s only (the seated window is [0.25, 0.5) s)"
    )


def test_a_mot_file_window_with_a_reference(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = recorded["rows"]
    lines = ["walk", "version=1", f"nRows={rows.size}", "nColumns=8", "inDegrees=no", "endheader"]
    names = ("time", *orthosis.recording.SAMPLE_COLUMNS, "reference_knee_nm")
    lines.append("\t".join(names))
    keys = ("time_s", *names[1:])
    lines += ["\t".join(repr(float(r[k])) for k in keys) for r in rows]
    path = tmp_path / "walk.mot"
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "est.sto"
    status, doc = _estimate([str(path), "--start", "1", "--end", "2", "--out", str(out)], capsys)
    assert status == 0 and out.exists()
    assert doc["metrics"]["GRF"]["seated_mean_nm"] is None
    assert doc["metrics"]["GRF"]["rmse_nm"] < 1.0


# --- 3. --set values typed as simulate types them -------------------------------------------------


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("svf.cutoff_hz=abc", "svf.cutoff_hz: expected a number, got 'abc'"),
        ("foot.toe_m=abc", "foot.toe_m: expected a number, got 'abc'"),
        ("estimator.grf_shear=3", "estimator.grf_shear: expected true or false, got 3"),
        ("estimator.calibration_samples=2.5", "expected an integer, got 2.5"),
        ("body.m3=heavy", "body.m3: expected a number, got 'heavy'"),
        ("anthropometry.height_m=tall", "anthropometry.height_m: expected a number"),
        ("observer.measurement_noise=[1]", "expected a list of 2 numbers, got [1]"),
        ("calibration.date=x", "unknown estimator setting 'calibration.date'"),
        ("svf.cutoff_hz=-5", "cutoff_hz"),
    ],
)
def test_set_values_are_typed(
    recorded: dict,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    setting: str,
    message: str,
) -> None:
    out = tmp_path / "o.csv"
    assert main(["estimate", str(recorded["path"]), "--set", setting, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("orthosis estimate: error: ") and err.count("\n") == 1, err
    assert message in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("[svf]\ncutoff_hz = 'abc'", "svf.cutoff_hz: expected a number, got 'abc'"),
        ("[foot]\ntoe_m = 'abc'", "foot.toe_m: expected a number, got 'abc'"),
        ("[estimator]\ngrf_shear = 3", "estimator.grf_shear: expected true or false, got 3"),
        ("[body]\nm3 = 'heavy'", "body.m3: expected a number, got 'heavy'"),
        ("[anthropometry]\nheight_m = true", "anthropometry.height_m: expected a number"),
    ],
)
def test_subject_file_values_are_typed_as_set_values_are(
    recorded: dict,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    table: str,
    message: str,
) -> None:
    """A subject file's value of the wrong type is the same one-line error as a --set's."""
    subject = tmp_path / "subject.toml"
    subject.write_text(table + "\n")
    out = tmp_path / "o.csv"
    argv = ["estimate", str(recorded["path"]), "--subject", str(subject), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("orthosis estimate: error: ") and err.count("\n") == 1, err
    assert f"{subject}: {message}" in err
    assert not out.exists()


def test_set_message_is_simulates(recorded: dict, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--scenario", "noise", "--set", "svf.cutoff_hz=abc"]) == 2
    sim = capsys.readouterr().err.split("error: ", 1)[1]
    assert main(["estimate", str(recorded["path"]), "--set", "svf.cutoff_hz=abc"]) == 2
    assert capsys.readouterr().err.split("error: ", 1)[1] == sim


def test_set_a_valid_value_takes_effect(recorded: dict, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [str(recorded["path"]), "--set", "estimator.grf_shear=false", "--set", "foot.toe_m=0.16"]
    status, doc = _estimate(argv, capsys)
    assert status == 0 and doc["shear"] is False


# --- 4. the figure's format, before any work ------------------------------------------------------


def test_an_unsupported_figure_format_is_refused_up_front(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, fig = tmp_path / "o.csv", tmp_path / "f.xyz"
    assert main(["estimate", str(recorded["path"]), "--figure", str(fig), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--figure {fig}: the format '.xyz'" in err
    assert ".png" in err and ".svg" in err and ".pdf" in err
    assert list(tmp_path.iterdir()) == []


def test_a_figure_that_cannot_be_written_leaves_no_output(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, fig = tmp_path / "o.csv", tmp_path / "f.png"
    fig.mkdir()  # a directory where the image should go: savefig fails after all the work
    assert main(["estimate", str(recorded["path"]), "--figure", str(fig), "--out", str(out)]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]


# --- 5. a window that holds no row ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("window", "shown"),
    [
        (["--start", "10"], "--start 10"),
        (["--start", "1.0003", "--end", "1.0007"], "--start 1.0003 --end 1.0007"),
    ],
)
def test_a_window_without_rows_is_an_error_naming_the_span(
    recorded: dict,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    window: list[str],
    shown: str,
) -> None:
    out = tmp_path / "o.csv"
    assert main(["estimate", str(recorded["path"]), *window, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"orthosis estimate: error: {recorded['path']}: no rows in the window {shown} s (its rows "
        "span 0 to 3 s): give a window inside the recording\n"
    )
    assert list(tmp_path.iterdir()) == []


# --- 6. the README's estimate commands, as printed ------------------------------------------------


def _readme_session() -> list[tuple[str, str]]:
    """Return the README's estimate session: each ``$`` command and the output shown under it."""
    section = README.read_text().split("## Your own recordings", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```sh\n(.*?)```", section, re.S)
    assert block is not None
    session: list[tuple[str, str]] = []
    for line in block.group(1).splitlines(keepends=True):
        if line.startswith("$ "):
            session.append((line[2:].rstrip(), ""))
        elif session and session[-1][0].endswith("\\"):
            session[-1] = (session[-1][0][:-1] + line.strip(), "")
        else:
            session[-1] = (session[-1][0], session[-1][1] + line)
    return session


def _readme_files(recorded: dict, where: Path) -> None:
    """Write the recordings the README's commands read, from the simulator's (``noise``).

    ``lab.csv``: a lab's export at 500 Hz with +-0.2 ms jitter, its own names for time and the
    angles (in degrees), no reference; ``rec.csv``: the recording with 10 rows missing (lost
    samples); ``walk.mot``: OpenSim's coordinates (degrees, its ankle and knee conventions).
    ``bus.blf`` is the rig's, made by the README's own ``python -m hil run`` command.
    """
    rows = recorded["rows"]
    rng = np.random.default_rng(5)
    t = np.arange(1501) / 500.0
    lab = {
        "Time": t + np.concatenate(([0.0], rng.uniform(-2e-4, 2e-4, t.size - 1))),
        "Ankle": np.degrees(np.interp(t, rows["time_s"], rows["ankle_angle_rad"])),
        "Knee": np.degrees(np.interp(t, rows["time_s"], rows["knee_flexion_rad"])),
    }
    for name in orthosis.recording.SAMPLE_COLUMNS[2:]:
        lab[name] = np.interp(t, rows["time_s"], rows[name])
    write_csv(where / "lab.csv", lab)
    keep = np.ones(rows.size, dtype=bool)
    keep[1500:1510] = False
    write_csv(where / "rec.csv", {k: rows[k][keep] for k in rows.dtype.names})
    mot = {
        "time": rows["time_s"],
        "ankle_angle_r": 90.0 - np.degrees(rows["ankle_angle_rad"]),
        "knee_angle_r": -np.degrees(rows["knee_flexion_rad"]),
        **{k: rows[k] for k in orthosis.recording.SAMPLE_COLUMNS[2:]},
    }
    lines = ["walk", "version=1", f"nRows={rows.size}", f"nColumns={len(mot)}", "inDegrees=yes"]
    lines += ["endheader", "\t".join(mot)]
    lines += ["\t".join(repr(float(v[i])) for v in mot.values()) for i in range(rows.size)]
    (where / "walk.mot").write_text("\n".join(lines) + "\n")


def test_readme_estimate_commands_print_what_the_readme_shows(
    recorded: dict,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Run every command of the README's session on files the test makes: each prints what is shown.

    When the estimates go to ``> FILE``, what is shown is the summary, on stderr.
    """
    from hil.__main__ import main as hil_main

    monkeypatch.chdir(tmp_path)
    _readme_files(recorded, tmp_path)
    session = _readme_session()
    estimates = [(cmd, shown) for cmd, shown in session if " estimate " in cmd]
    assert len(estimates) >= 5 and all(shown for _, shown in estimates), session
    for cmd, shown in session:
        argv = shlex.split(cmd.split("#", 1)[0])
        redirect = argv[-2] if len(argv) > 2 and argv[-2] in (">", ">/dev/null") else None
        target = None
        if argv[-1] == ">/dev/null":
            argv, target = argv[:-1], "/dev/null"
        elif redirect == ">":
            argv, target = argv[:-2], argv[-1]
        if argv[:3] == [".venv/bin/python", "-m", "hil"]:
            status = hil_main(argv[3:])
        else:
            assert argv[0] == ".venv/bin/orthosis", cmd
            status = main(argv[1:])
        assert status == 0, cmd
        cap = capsys.readouterr()
        if target not in (None, "/dev/null"):
            Path(target).write_text(cap.out)
        printed = cap.err if target not in (None, "/dev/null") else cap.out
        if target == "/dev/null":
            assert shown == "", cmd
        else:
            assert printed == shown, cmd
    assert (tmp_path / "est.csv").exists() and (tmp_path / "est.png").exists()
    assert (tmp_path / "est.sto").exists()
