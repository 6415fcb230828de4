"""Each CLI defect of issue 12, with the behaviour that replaces it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import orthosis
from orthosis.cli import COMMANDS, Command, main, register
from orthosis.sim.scenarios import SCENARIO_NAMES, load_scenario


def _err(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"orthosis {orthosis.__version__}"


def test_global_options_after_the_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["simulate", "--scenario", "noise", "--print-config"]
    assert main([*argv, "-v"]) == 0
    assert main(["-v", *argv]) == 0
    with pytest.raises(SystemExit):
        main(["simulate", "--version"])
    assert orthosis.__version__ in capsys.readouterr().out


def test_ctrl_c_exits_130_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    def interrupted(_args: object) -> int:
        raise KeyboardInterrupt

    before = list(COMMANDS)
    try:
        register(Command("sleepy", "h", "d", lambda p: None, interrupted))
        assert main(["sleepy"]) == 130
        assert _err(capsys) == "orthosis sleepy: interrupted\n"
    finally:
        COMMANDS[:] = before


def test_simulation_length_is_capped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    argv = ["simulate", "--set", "controller.duration_s=1e9", "--out", str(out)]
    assert main(argv) == 2
    assert "above the cap of 600 s" in _err(capsys)
    assert not out.exists()


def test_monte_carlo_size_is_capped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--monte-carlo", "1000000", "--out", str(tmp_path / "o")]) == 2
    assert "capped at 10000" in _err(capsys)


def test_monte_carlo_print_config_does_not_run_the_study(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main(["simulate", "--monte-carlo", "5", "--print-config", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "mc.toml"
    path.write_text(text)
    assert load_scenario(path).name == "mismatch"
    assert not out.exists()


def test_print_config_for_all_scenarios_gives_loadable_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", "--print-config", "--out", str(tmp_path)]) == 0
    for name in SCENARIO_NAMES:
        assert load_scenario(tmp_path / f"{name}.toml").table == load_scenario(name).table


def test_failed_validation_leaves_no_out_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    assert main(["simulate", "--set", "svf.cutoff_hz=-5", "--out", str(out)]) == 2
    assert "cutoff_hz" in _err(capsys)
    assert not out.exists()


def test_monte_carlo_checks_out_before_the_draws(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["simulate", "--monte-carlo", "10000", "--out", str(blocker)]) == 2
    assert "is not a directory" in _err(capsys)


def test_out_dash_is_standard_output_not_a_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    rec = tmp_path / "rec.csv"
    assert main(["simulate", "--scenario", "noise", "--record", "--no-figures", "--out", "."]) == 0
    (tmp_path / "noise-sensors.csv").rename(rec)
    capsys.readouterr()
    assert main(["estimate", str(rec), "--out", "-"]) == 0
    assert capsys.readouterr().out.startswith("time_s,id_ankle_nm")
    assert not (tmp_path / "-").exists()


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("silence:insole@99s", "at or after the end of the 3 s run"),
        ("delay=-3ms:encoder@1s", "must not be negative"),
    ],
)
def test_hil_faults_that_would_inject_nothing_or_are_negative(
    capsys: pytest.CaptureFixture[str], fault: str, message: str
) -> None:
    from hil.__main__ import main as hil_main

    assert hil_main(["run", "--fault", fault]) == 2
    assert message in _err(capsys)


def test_ctrl_c_in_a_real_process_is_one_line(tmp_path: Path) -> None:
    """SIGINT during a long Monte Carlo study: status 130, one line, no traceback, no --out.

    The child restores the default SIGINT handling (a background shell starts it ignored) and is
    interrupted once its progress bar has drawn, so the signal lands in the study, not in the
    imports, however slow the machine.
    """
    import signal

    out = tmp_path / "sigint-probe"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "orthosis",
            "simulate",
            "--monte-carlo",
            "5000",
            "--no-figures",
            "--progress",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stderr is not None
    first = proc.stderr.read(1)  # the bar's first character: the study runs
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = first + err
    assert proc.returncode == 130, err
    # After the progress bar's last redraw: the one line of the interruption.
    assert err.rstrip().endswith("orthosis simulate: interrupted")
    assert err.count("interrupted") == 1
    assert not out.exists()
    assert "Traceback" not in err
