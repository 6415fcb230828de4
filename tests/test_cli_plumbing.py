"""The plumbing every command line shares (orthosis.cli.app) and the API defects of the same audit.

Parser errors in one line, a closed stdout pipe, Ctrl-C on a paced rig and on the node, ``--out -``
of the commands that write a directory, ``--print-config`` of several scenarios, the binding
classes' reprs, ``Estimator.step``'s quiet-load check, ``run()``'s empty batch and ``time_s``
start, and the seated pose's physical range.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import orthosis
from orthosis import _core
from orthosis.cli import app, main
from orthosis.cli.app import EXIT_INTERRUPTED, EXIT_USAGE

#: The documented status of a closed stdout pipe (128 + SIGPIPE): `app.EXIT_BROKEN_PIPE`.
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SEATED = [math.radians(100), math.radians(95), 25.0, 80.0, 0.0, 0.0]


def _hil_main(argv: list[str]) -> int:
    sys.path.insert(0, str(REPO))
    try:
        from hil.__main__ import main as hil_main
    finally:
        sys.path.remove(str(REPO))
    return hil_main(argv)


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _read_until(stream: object, marker: str, count: int = 1) -> str:
    seen = ""
    while seen.count(marker) < count:
        c = stream.read(1)  # type: ignore[attr-defined]
        if not c:
            break
        seen += c
    return seen


# --- 1. argument-parser errors: one line, exit 2 ---


@pytest.mark.parametrize(
    ("argv", "prog", "message"),
    [
        (
            ["estimate", "--cutoff-hz", "abc"],
            "orthosis estimate",
            "argument --cutoff-hz: invalid float value: 'abc'",
        ),
        (["estimate"], "orthosis estimate", "the following arguments are required: INPUT"),
        (["simulate", "--seed", "-1"], "orthosis simulate", "argument --seed: --seed must be >= 0"),
        (["calibrate"], "orthosis calibrate", "the following arguments are required"),
        (["node", "--channel", "x"], "orthosis node", "the following arguments are required"),
        ([], "orthosis", "the following arguments are required: COMMAND"),
        (["nonsense"], "orthosis", "argument COMMAND: invalid choice: 'nonsense'"),
    ],
)
def test_parser_errors_are_one_line(
    argv: list[str], prog: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == EXIT_USAGE
    cap = capsys.readouterr()
    assert cap.out == ""
    assert cap.err.count("\n") == 1, cap.err
    assert cap.err.startswith(f"{prog}: error: {message}"), cap.err
    assert cap.err.endswith(f" ({prog} --help)\n"), cap.err


def test_the_example_error_exactly(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["estimate", "--cutoff-hz", "abc"])
    assert capsys.readouterr().err == (
        "orthosis estimate: error: argument --cutoff-hz: invalid float value: 'abc' "
        "(orthosis estimate --help)\n"
    )


@pytest.mark.parametrize(
    ("argv", "prog"),
    [
        (["run", "--duration", "abc"], "python -m hil run"),
        (["replay"], "python -m hil replay"),
        ([], "python -m hil"),
    ],
)
def test_hil_parser_errors_are_one_line(
    argv: list[str], prog: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        _hil_main(argv)
    assert exc.value.code == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"{prog}: error: "), err
    assert err.endswith(f"({prog} --help)\n"), err


# --- 2. a closed stdout pipe ends the program quietly ---


def _long_recording(path: Path, rows: int = 20000) -> Path:
    t = np.arange(rows) * 1e-3
    lines = [
        "time_s,ankle_angle_rad,knee_flexion_rad,toe_normal_n,heel_normal_n,"
        "toe_shear_n,heel_shear_n"
    ]
    lines += [f"{x:.3f},{SEATED[0]!r},{SEATED[1]!r},25.0,80.0,0.0,0.0" for x in t]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_estimate_to_a_closed_pipe_ends_quietly(tmp_path: Path) -> None:
    rec = _long_recording(tmp_path / "long.csv")
    with subprocess.Popen(
        [str(BIN / "orthosis"), "estimate", str(rec), "--out", "-"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    ) as proc:
        assert proc.stdout is not None and proc.stderr is not None
        head = [proc.stdout.readline() for _ in range(2)]  # `| head -2`
        proc.stdout.close()
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=120) == EXIT_BROKEN_PIPE, err
    assert getattr(app, "EXIT_BROKEN_PIPE", None) == EXIT_BROKEN_PIPE
    assert head[0].startswith(b"time_s,")
    assert "error" not in err and "Broken pipe" not in err and "Traceback" not in err, err


def test_buffered_output_to_a_closed_pipe_has_no_traceback_at_exit() -> None:
    # The reader is gone before the command writes: the flush at the end fails, inside main().
    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run(
            [str(BIN / "orthosis"), "simulate", "--scenario", "noise", "--print-config"],
            stdout=w,
            stderr=subprocess.PIPE,
            timeout=120,
        )
    finally:
        os.close(w)
    assert proc.returncode == EXIT_BROKEN_PIPE
    assert proc.stderr == b"", proc.stderr.decode()


# --- 3. Ctrl-C ---


def test_ctrl_c_on_a_paced_rig_prints_one_line() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil", "run", "--paced", "--duration", "20", "--progress"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_sigint_default,
    )
    assert proc.stdout is not None and proc.stderr is not None
    # Two progress updates of the paced cycles: the node's thread is running.
    seen = _read_until(proc.stderr, "cycle/s]", 2)
    assert seen.count("cycle/s]") == 2, seen
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert out == ""
    # Every line but the progress bars' ("cop-step: STAGE ...") is the interruption's one line.
    lines = [ln for ln in (seen + err).splitlines() if ln.strip() and not ln.startswith("cop-step")]
    assert lines == ["python -m hil run: interrupted"], lines


def test_ctrl_c_stops_the_node_normally() -> None:
    proc = subprocess.Popen(
        [str(BIN / "orthosis"), "node", "--interface", "virtual", "--channel", "plumbing"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_sigint_default,
    )
    assert proc.stdout is not None and proc.stderr is not None
    seen = _read_until(proc.stderr, "\n")
    assert seen.startswith("node: interface virtual, channel plumbing"), seen
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("node: stopped by Ctrl-C after "), err
    assert out.startswith("node: ") and " cycles, " in out


# --- 6. --out - and --print-config ---


def test_directory_commands_refuse_out_dash(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    for run, argv, prog in (
        (main, ["simulate", "--scenario", "noise", "--out", "-"], "orthosis simulate"),
        (_hil_main, ["run", "--out", "-"], "python -m hil run"),
    ):
        with pytest.raises(SystemExit) as exc:
            run(argv)
        assert exc.value.code == EXIT_USAGE
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        assert err.startswith(f"{prog}: error: argument --out: this command writes a directory")
        assert "`--out -`, standard output, is `orthosis estimate`'s" in err
    assert list(tmp_path.iterdir()) == []


def test_print_config_of_all_writes_nothing_to_stdout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main(["simulate", "--print-config", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert cap.out == ""  # `--print-config > my.toml` holds no "wrote" line
    names = sorted(p.name for p in out.iterdir())
    assert names == ["cop-step.toml", "initial-angles.toml", "mismatch.toml", "noise.toml"]
    assert sorted(cap.err.splitlines()) == sorted(f"wrote {out / n}" for n in names)


def test_print_config_help_says_what_it_does_for_all() -> None:
    from orthosis.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices["simulate"]  # type: ignore[union-attr]
    text = " ".join(sub.format_help().split())
    assert "with several scenarios (all, the default) write each as OUT/NAME.toml" in text


# --- 4. reprs of the binding classes ---


def test_repr_grf_shows_its_values() -> None:
    body = orthosis.BodyParams.modified()
    r = repr(_core.Grf(body, shear=False, inertia=True))
    assert r.startswith("Grf(m1=4.36, l1=0.55, g=9.81, shear=False, inertia=True, ")
    assert "inertia_coefficient=" in r and "foot=FootParams(mass=" in r
    assert "object at" not in r


def test_repr_svf_shows_its_values() -> None:
    assert repr(_core.Svf(20.0, 0.002)) == "Svf(cutoff_hz=20.0, dt=0.002, settle_samples=64)"
    assert repr(_core.Svf()) == "Svf(cutoff_hz=40.0, dt=0.001, settle_samples=64)"


def test_repr_model_shows_its_values() -> None:
    body = orthosis.BodyParams.reference()
    m = orthosis.Model(body, seat="literal")
    c_v, c_h, h_so = m.seat_coefficients
    assert repr(m) == (
        f"Model(seat='literal', seat_coefficients=({c_v!r}, {c_h!r}, {h_so!r}), body={body!r})"
    )


def test_repr_node_core_shows_its_settings_and_state() -> None:
    core = _core.NodeCore(_core.NodeConfig(assist_ratio=1.5, source="GRF", hard_limit_nm=80.0))
    r = repr(core)
    assert r == (
        "NodeCore(dt=0.001, assist_ratio=1.5, source='GRF', hard_limit_nm=80.0, "
        "delay_horizon_cycles=5, state='INIT', fault='NONE', samples_stepped=0, "
        "samples_lost=0, next_sample=0)"
    )
    for n in range(10):
        core.cycle(n, [])
    stepped = core.sample_counts()["stepped"]
    assert f"samples_stepped={stepped}," in repr(core) and stepped > 0


# --- 5. the API: step()'s quiet load, run()'s empty batch and time_s ---


def test_step_catches_forces_in_kg_as_run_does() -> None:
    kg = [*SEATED[:2], *(np.array(SEATED[2:]) / 9.81)]
    with pytest.raises(orthosis.PlausibilityError, match="look like kg"):
        orthosis.Estimator().run(np.tile(kg, (3000, 1)))
    est = orthosis.Estimator()
    with pytest.raises(orthosis.PlausibilityError, match=r"step\(time_us=249000\).*look like kg"):
        for k in range(3000):
            est.step(k * 1000, *kg)
    assert est.samples_stepped == 249  # the refused sample changed nothing
    # reset() clears the windows: 200 + 200 steps around it never fill one
    est.reset()
    for k in range(200):
        est.step(k * 1000, *kg)
    est.reset()
    for k in range(200):
        est.step(k * 1000, *kg)
    # in N: 3000 steps, no error
    est = orthosis.Estimator()
    for k in range(3000):
        est.step(k * 1000, *SEATED)


def test_run_of_an_empty_batch_returns_empty_arrays_and_changes_nothing() -> None:
    s = np.tile(SEATED, (100, 1))
    est = orthosis.Estimator()
    out = est.run(s[:0])
    assert out["time_us"].shape == (0,) and out["obs"].shape == (0, 2)
    assert est.samples_stepped == 0 and est.last_time_us is None
    est.run(s)
    out = est.run(s[:0], time_s=np.zeros(0))
    assert out["valid"].shape == (0, 3)
    assert est.run(s[:1])["time_us"][0] == 100_000  # continues after the empty batch


def test_run_starts_at_the_first_time_s() -> None:
    s = np.tile(SEATED, (100, 1))
    t = np.arange(100) * 1e-3
    est = orthosis.Estimator()
    out = est.run(s, time_s=t + 5)
    assert out["time_us"][0] == 5_000_000 and out["time_us"][-1] == 5_099_000
    assert est.run(s, time_s=t + 5.1)["time_us"][0] == 5_100_000  # continues
    # t0_us, when given, places the grid; time_s checks the intervals
    assert orthosis.Estimator().run(s, time_s=t + 5, t0_us=0)["time_us"][0] == 0
    # times that do not continue a previous run() without time_s are refused
    est = orthosis.Estimator()
    est.run(s)
    with pytest.raises(orthosis.SampleTimeError, match=r"time_s\[0\].*does not continue"):
        est.run(s, time_s=t + 5)
    assert est.run(s, time_s=t + 0.1)["time_us"][0] == 100_000
    with pytest.raises(orthosis.ParameterError, match=r"time_s\[0\] is -1 s"):
        orthosis.Estimator().run(s, time_s=t - 1)


def test_a_gap_in_time_s_is_named_a_gap() -> None:
    s = np.tile(SEATED, (200, 1))
    t = np.arange(200) * 1e-3
    t[100:] += 0.01
    with pytest.raises(orthosis.SampleTimeError) as exc:
        orthosis.Estimator().run(s, time_s=t)
    msg = str(exc.value)
    assert "row 100 is 11 ms after row 99" in msg
    assert "a gap in the times, about 10 missing samples" in msg
    assert "EstimatorConfig(dt=" not in msg  # dt already is the data's


# --- 7. the seated pose within the joints' ranges ---


def test_the_seated_pose_is_within_the_joints_ranges(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    body = orthosis.BodyParams.reference()
    for deg in (400.0, -400.0, 200.0):
        with pytest.raises(orthosis.ParameterError, match="`phi1_0` is out of its physical range"):
            body.replace(phi1_0=math.radians(deg))
    # the knee flexion phi1_0 - phi2_0 beyond the knee's range
    hi = _core.INPUT_RANGES["knee_flexion_rad"][1]
    with pytest.raises(orthosis.ParameterError, match="`phi2_0`"):
        body.replace(phi1_0=math.radians(100), phi2_0=math.radians(100) - hi - 0.01)
    body.replace(phi1_0=math.radians(40))  # a pose
    rec = _long_recording(tmp_path / "rec.csv", rows=500)
    argv = ["estimate", str(rec), "--set", "body.phi1_0_deg=400", "--out", str(tmp_path / "e.csv")]
    assert main(argv) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err == "orthosis estimate: error: parameter `phi1_0` is out of its physical range\n"
    assert not (tmp_path / "e.csv").exists()
