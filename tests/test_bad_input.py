"""Bad input everywhere else (issue 5 item 5).

The node core's Python API, the wire helpers, the CLI's options and files. Every rejection is an
``orthosis`` exception (or exit status 2 with a one-line message on stderr), never a traceback,
and never a half-read file.

The CLI is called in-process through :func:`orthosis.cli.main` (its exit status and stderr are
what ``python -m orthosis`` shows); one test runs the real command line once. Cases where the CLI
still misbehaves are marked ``xfail(strict=True)`` with the fix they need (they start failing as
XPASS, and must be unmarked, once it is made).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import orthosis
from orthosis import _core
from orthosis.cli import main

ENC = 0x100
GOOD_HEADER = "ankle_angle_rad,knee_flexion_rad,toe_normal_n,heel_normal_n\n"
GOOD_ROW = "1.7,1.6,100,200\n"


# --- NodeCore / NodeConfig ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("frames", "match"),
    [
        (5, "frames must be a list"),
        ([(ENC,)], "frame 0: each frame must be"),
        ([(ENC, bytes(8)), ("0x100", bytes(8))], "frame 1: each frame must be"),
        ([(-1, b"")], r"frame 0: .*0\.\.2\*\*32"),
        ([(2**32, b"")], "frame 0"),
        ([(ENC, "abcdefgh")], "frame 0"),
        ([(ENC, None)], "frame 0"),
    ],
)
def test_cycle_rejects_malformed_frames_with_a_frame_error(frames: object, match: str) -> None:
    core = orthosis.NodeCore()
    with pytest.raises(orthosis.FrameError, match=match):
        core.cycle(0, frames)  # type: ignore[arg-type]
    assert sum(core.verdict_counts().values()) == 0, "nothing was fed"


@pytest.mark.parametrize("cycle", [-1, 2**64, 1.5, "3"])
def test_cycle_rejects_a_bad_cycle_index(cycle: object) -> None:
    with pytest.raises(orthosis.ParameterError, match="cycle must be an integer"):
        orthosis.NodeCore().cycle(cycle, [])  # type: ignore[arg-type]


def test_cycle_accepts_any_bytes_like_data_and_any_sequence() -> None:
    core = orthosis.NodeCore()
    res = core.cycle(0, ((ENC, bytearray(8)), (ENC, memoryview(bytes(8)))))
    assert res.verdicts == [orthosis.NodeCore.VERDICTS.index("CRC")] * 2


@pytest.mark.parametrize(
    ("kw", "exc", "match"),
    [
        ({"degrade_after": -1}, orthosis.ParameterError, "degrade_after"),
        ({"startup_cycles": 2**40}, orthosis.ParameterError, "startup_cycles"),
        ({"source": "obs"}, orthosis.ConfigError, "assist source"),
        ({"hard_limit_nm": -1.0}, orthosis.ParameterError, "hard_limit_nm"),
        ({"max_disturbance_rate_nm_s": 0.0}, orthosis.ParameterError, "max_disturbance"),
    ],
)
def test_node_config_bad_values(kw: dict[str, object], exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        orthosis.NodeConfig(**kw)  # type: ignore[arg-type]


def test_node_config_bad_types() -> None:
    with pytest.raises(TypeError, match="EstimatorConfig"):
        orthosis.NodeConfig(estimator="cop-step")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="NodeConfig"):
        orthosis.NodeCore("x")  # type: ignore[arg-type]


# --- Wire helpers -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: _core.wire_encode("Nope", {}, 0), "Nope"),
        (lambda: _core.wire_encode("EStop", {"EStopSource": 0}, 15), "counter"),
        (lambda: _core.wire_encode("Insole", {"ToeNormalForce": 1.0}, 0), "missing"),
        (lambda: _core.wire_encode("EStop", {"EStopSource": 0, "Bogus": 1}, 0), "Bogus"),
        (lambda: _core.wire_decode(ENC, bytes(7)), "8"),
        (lambda: _core.wire_decode(0x123, bytes(8)), "0x123|291|unknown"),
        (lambda: _core.wire_decode(ENC, bytes(8)), "range"),
    ],
)
def test_wire_helpers_raise_frame_errors(call: object, match: str) -> None:
    with pytest.raises(orthosis.FrameError, match=match):
        call()  # type: ignore[operator]


# --- CLI: options -------------------------------------------------------------------------------


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own errors
        status = int(exc.code or 0)
    return status, capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--scenario", "nope"], "scenario 'nope' is neither a known name"),
        (
            ["simulate", "--scenario", "cop-step", "--set", "bad.key=1"],
            "unknown scenario key 'bad'",
        ),
        (["simulate", "--scenario", "cop-step", "--set", "svf.cutoff_hz=abc"], "expected a number"),
        (["simulate", "--scenario", "cop-step", "--set", "svf.cutoff_hz=-5"], "must be positive"),
        (["simulate", "--scenario", "cop-step", "--set", "noequals"], "KEY=VALUE"),
        (["simulate", "--monte-carlo", "0"], "N >= 1"),
        (["simulate", "--seed", "x"], "--seed must be a whole number"),
        (["simulate", "--bogus"], "unrecognized arguments"),
        ([], "required: COMMAND"),
    ],
)
def test_simulate_rejects_bad_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    if argv and argv[0] == "simulate" and "--bogus" not in argv:
        argv = [*argv, "--no-figures", "--out", str(tmp_path / "o")]
    status, err = _run(argv, capsys)
    assert status == 2
    assert message in err
    assert "Traceback" not in err


def test_simulate_rejects_a_negative_seed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "simulate",
        "--scenario",
        "cop-step",
        "--seed",
        "-1",
        "--no-figures",
        "--out",
        str(tmp_path),
    ]
    try:
        status, err = _run(argv, capsys)
    except ValueError:
        status, err = 1, "ValueError"
    assert status == 2 and "seed" in err


def test_simulate_with_a_bad_scenario_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("this is = not toml [[[")
    status, err = _run(
        ["simulate", "--scenario", str(bad), "--no-figures", "--out", str(tmp_path)], capsys
    )
    assert status == 2 and "invalid TOML" in err


# --- CLI: files ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "extra", "message"),
    [
        (None, [], "cannot read"),  # missing file
        ("", [], "expected a header row and at least one data row"),
        (GOOD_HEADER + GOOD_ROW + "1.7,1.6,100\n", [], ":3: 3 fields, the header has 4"),
        (GOOD_HEADER + GOOD_ROW + "1.7,1.6,abc,200\n", [], "not a number: 'abc'"),
        ("foo,bar\n1,2\n", [], "missing column 'ankle_angle_rad'"),
        (GOOD_HEADER + GOOD_ROW, ["--sample-rate-hz", "-1"], "must be a positive, finite number"),
        (GOOD_HEADER + GOOD_ROW, ["--sample-rate-hz", "3000000"], "sample times are whole micro"),
        (GOOD_HEADER + GOOD_ROW + GOOD_ROW, ["--body-mass", "-70", "--height", "1.8"], "body mass"),
        (GOOD_HEADER + GOOD_ROW + GOOD_ROW, ["--body-mass", "70"], "together"),
        (
            "time_s,"
            + GOOD_HEADER
            + "".join(f"{t}," + GOOD_ROW for t in ("0", "0.001", "0.002", "0.0035", "0.0045")),
            [],
            "jitter tolerance",
        ),
    ],
)
def test_estimate_rejects_bad_files_and_options(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    content: str | None,
    extra: list[str],
    message: str,
) -> None:
    src = tmp_path / "in.csv"
    if content is not None:
        src.write_text(content)
    out = tmp_path / "est.csv"
    rate = (
        []
        if "time_s" in (content or "") or "--sample-rate-hz" in extra
        else ["--sample-rate-hz", "1000"]
    )
    status, err = _run(["estimate", str(src), "--out", str(out), *rate, *extra], capsys)
    assert status == 2, err
    assert message in err
    assert "Traceback" not in err
    assert not out.exists(), "nothing is written for a rejected input"


@pytest.mark.parametrize("rate", ["0", "nan"])
def test_estimate_rejects_a_zero_or_nan_sample_rate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], rate: str
) -> None:
    src = tmp_path / "in.csv"
    src.write_text(GOOD_HEADER + GOOD_ROW + GOOD_ROW)
    try:
        status, err = _run(
            ["estimate", str(src), "--out", str(tmp_path / "e.csv"), "--sample-rate-hz", rate],
            capsys,
        )
    except (ZeroDivisionError, ValueError):
        status, err = 1, "traceback"
    assert status == 2 and "sample-rate" in err


def test_estimate_reports_a_file_cut_mid_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "cut.csv"
    src.write_text("time_s," + GOOD_HEADER + "0," + GOOD_ROW + "0.001,1.7,1.6,100,")
    status, err = _run(["estimate", str(src), "--out", str(tmp_path / "e.csv")], capsys)
    assert status == 2 and "truncated" in err


def test_command_line_exit_status_and_single_line_message(tmp_path: Path) -> None:
    # The real `python -m orthosis`: status 2, one line on stderr, nothing on stdout.
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "orthosis",
            "estimate",
            str(tmp_path / "missing.csv"),
            "--out",
            str(tmp_path / "e.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert p.returncode == 2
    assert p.stdout == ""
    assert (
        p.stderr.startswith("orthosis estimate: error: cannot read") and p.stderr.count("\n") == 1
    )
