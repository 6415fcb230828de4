"""Bounded work (issue 12, item 5): the caps, where they are documented, progress, clean outputs.

- The caps on simulated time and Monte Carlo draws have one home (:mod:`orthosis.sim.limits`):
  ``orthosis simulate --help``, ``python -m hil run --help``, the README and docs/design.md say
  the constants' numbers, and the rig refuses a run above the cap before any work.
- Long runs draw their progress with tqdm on stderr only on a terminal or when asked.
- The simulator's memory follows its output (no per-sample Python objects kept).
- An interrupted or failed ``simulate --out DIR`` leaves DIR as it was (absent, or with exactly
  its earlier files).
"""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from orthosis.cli import main

ROOT = Path(__file__).resolve().parent.parent
DURATION_CAP = re.compile(r"at\s+most\s+([0-9.e+]+)\s+s\s+of\s+simulated\s+time")
DRAWS_CAP = re.compile(r"at\s+most\s+([0-9,]+)\s+draws")


def _caps() -> tuple[float, int]:
    """Return the caps (imported here: before the fix there was no orthosis.sim.limits)."""
    from orthosis.sim.limits import MAX_DURATION_S, MAX_MONTE_CARLO

    return MAX_DURATION_S, MAX_MONTE_CARLO


def _help(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    if argv[0] == "hil":
        from hil.__main__ import main as hil_main

        run = hil_main
        argv = argv[1:]
    else:
        run = main
    with pytest.raises(SystemExit) as exc:
        run([*argv, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def _caps_in(text: str) -> tuple[list[float], list[int]]:
    durations = [float(m) for m in DURATION_CAP.findall(text)]
    draws = [int(m.replace(",", "")) for m in DRAWS_CAP.findall(text)]
    return durations, draws


# --- 1. the caps, documented from the one constant ---------------------------------------------


def test_simulate_help_states_both_caps(capsys: pytest.CaptureFixture[str]) -> None:
    durations, draws = _caps_in(_help(["simulate"], capsys))
    # --set (controller.duration_s) and the epilog; --monte-carlo and the epilog.
    assert len(durations) >= 2 and len(draws) >= 2
    MAX_DURATION_S, MAX_MONTE_CARLO = _caps()
    assert set(durations) == {MAX_DURATION_S} and set(draws) == {MAX_MONTE_CARLO}


def test_hil_run_help_states_the_duration_cap(capsys: pytest.CaptureFixture[str]) -> None:
    durations, _ = _caps_in(_help(["hil", "run"], capsys))
    assert len(durations) >= 2  # --duration and --set
    MAX_DURATION_S, _ = _caps()
    assert set(durations) == {MAX_DURATION_S}


def _generated(doc: Path) -> str:
    text = doc.read_text()
    found = re.findall(r"<!-- caps:begin[^>]*-->\n(.*?)\n<!-- caps:end -->", text, re.S)
    assert len(found) == 1, f"{doc}: expected one caps:begin ... caps:end section"
    return str(found[0])


@pytest.mark.parametrize("doc", ["README.md", "docs/design.md"])
def test_docs_say_the_caps_of_the_constants(doc: str) -> None:
    """The README's and design note's caps paragraph is the generated one, numbers included."""
    from orthosis.sim import limits

    MAX_DURATION_S, MAX_MONTE_CARLO = _caps()
    section = _generated(ROOT / doc)
    assert section == limits.caps_markdown(), "stale: run python tools/gen_caps_doc.py"
    flat = " ".join(section.split())
    assert f"at most {MAX_DURATION_S:g} s" in flat
    assert _caps_in(flat)[1] == [MAX_MONTE_CARLO]


def test_the_doc_generator_checks_and_reports_a_stale_section(tmp_path: Path) -> None:
    from orthosis.sim import limits

    tool = ROOT / "tools" / "gen_caps_doc.py"
    ok = subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    stale = tmp_path / "README.md"
    stale.write_text(
        (ROOT / "README.md").read_text().replace(limits.caps_markdown(), "**Caps.** at most 5 s")
    )
    bad = subprocess.run(
        [sys.executable, str(tool), "--check", str(stale)], capture_output=True, text=True
    )
    assert bad.returncode == 1 and "stale" in bad.stderr


# --- 2. the rig's cap: one line, exit 2, before any work ---------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--duration", "1e9"], "--duration = 1e+09 s is above the cap"),
        (
            ["--set", "controller.duration_s=1e9"],
            "scenario cop-step: controller.duration_s = 1e+09 s is above the cap",
        ),
        (["--duration", "1e5", "--closed-loop"], "--duration = 100000 s is above the cap"),
    ],
)
def test_hil_run_refuses_a_duration_above_the_cap_before_any_work(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    message: str,
) -> None:
    import hil.runner
    from hil.__main__ import main as hil_main

    def no_work(*_args: Any, **_kwargs: Any) -> None:
        raise AssertionError("the rig was built: work started above the cap")

    monkeypatch.setattr(hil.runner, "Rig", no_work)
    assert hil_main(["run", *argv]) == 2
    err = capsys.readouterr().err
    MAX_DURATION_S, _ = _caps()
    assert err.count("\n") == 1, err
    assert message in err and f"cap of {MAX_DURATION_S:g} s of simulated time" in err


def test_hil_run_duration_1e9_exits_at_once_in_a_real_process() -> None:
    """Was: 650 MB after 12 s and still running."""
    proc = subprocess.run(
        [sys.executable, "-m", "hil", "run", "--duration", "1e9"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "above the cap" in proc.stderr
    assert proc.stdout == ""


@pytest.mark.hil
def test_hil_run_progress_only_when_asked(capsys: pytest.CaptureFixture[str]) -> None:
    from hil.__main__ import main as hil_main

    assert hil_main(["run", "--json", "--progress"]) == 0
    err = capsys.readouterr().err
    # 3001 cycles: one redraw at PROGRESS_EVERY cycles and the last one.
    assert re.search(r"cop-step: rig: +100%.*3\.00k/3\.00k", err), err
    assert "cop-step: plant" in err  # the open-loop plant's precomputation
    # Not a terminal and not asked: nothing on stderr (capsys is not a terminal).
    assert hil_main(["run", "--json"]) == 0
    assert capsys.readouterr().err == ""


# --- 3. progress of one long simulate; memory that follows the output --------------------------


def test_simulate_progress_only_when_asked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["simulate", "--scenario", "noise", "--no-figures", "--json"]
    assert main([*base, "--out", str(tmp_path / "a"), "--progress"]) == 0
    err = capsys.readouterr().err
    assert re.search(r"noise: plant: +100%.*3\.00k/3\.00k", err), err
    assert re.search(r"noise: sensors: +100%", err), err
    assert main([*base, "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""
    a = (tmp_path / "a" / "metrics.json").read_text()
    assert a == (tmp_path / "b" / "metrics.json").read_text()  # progress changes nothing


def test_monte_carlo_progress_only_when_asked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Was: the Monte Carlo bar was drawn on every stderr, a log file's or a pipe's too."""
    base = ["simulate", "--monte-carlo", "3", "--no-figures", "--json"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    assert capsys.readouterr().err == ""
    assert main([*base, "--out", str(tmp_path / "b"), "--progress"]) == 0
    assert "3/3" in capsys.readouterr().err


def test_bars_on_a_terminal_wait_before_drawing() -> None:
    from orthosis.cli.progress import SHOW_AFTER_S, Bars

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    assert Bars(None, io.StringIO()).stage("x") is None  # a pipe or a file: no bar
    assert Bars(False, Tty()).stage("x") is None
    tty = Tty()
    bars = Bars(None, tty)
    assert bars.enabled and bars.delay_s == SHOW_AFTER_S > 0.0
    progress = bars.stage("short")
    assert progress is not None
    progress(10, 10)  # done well within the delay: nothing drawn
    assert tty.getvalue() == ""
    asked = io.StringIO()
    progress = Bars(True, asked).stage("asked")
    assert progress is not None
    progress(5, 10)
    progress(10, 10)
    assert "asked: 100%" in asked.getvalue()


def test_plant_and_sensors_report_progress_in_chunks() -> None:
    from orthosis.sim.plant import PROGRESS_EVERY
    from orthosis.sim.runner import sense, simulate_truth
    from orthosis.sim.scenarios import load_scenario

    sc = load_scenario("noise")
    calls: list[tuple[int, int]] = []
    truth = simulate_truth(sc, lambda done, total: calls.append((done, total)))
    n = truth.time_us.shape[0]
    assert calls == [(PROGRESS_EVERY, n), (n, n)]
    calls.clear()
    sensors = sense(sc, truth, lambda done, total: calls.append((done, total)))
    assert calls == [(PROGRESS_EVERY, n), (n, n)]
    plain = simulate_truth(sc)
    assert np.array_equal(plain.q, truth.q) and np.array_equal(plain.torque_nm, truth.torque_nm)
    assert np.array_equal(sense(sc, plain).samples, sensors.samples)


def _nbytes(record: object) -> int:
    return sum(v.nbytes for v in vars(record).values() if isinstance(v, np.ndarray))


def test_simulator_memory_follows_its_output() -> None:
    """Was: a list of per-sample records, about 10 times the arrays (950 MB for 600 s)."""
    from orthosis.sim.runner import sense, simulate_truth
    from orthosis.sim.scenarios import load_scenario

    sc = load_scenario("noise", {"controller.duration_s": 20.0})
    tracemalloc.start()
    try:
        truth = simulate_truth(sc)
        _, plant_peak = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        base, _ = tracemalloc.get_traced_memory()
        sensors = sense(sc, truth)
        _, sensors_peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # The record itself plus the reference trajectory's temporaries; the old lists took ~10x.
    assert plant_peak < 2.0 * _nbytes(truth), (plant_peak, _nbytes(truth))
    assert sensors_peak - base < 2.0 * _nbytes(sensors), (sensors_peak - base, _nbytes(sensors))


# --- 4. an interrupted or failed run leaves --out as it was --------------------------------------


def _leftovers(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if "partial" in p.name)


@pytest.mark.parametrize("failure", [OSError("disk full"), KeyboardInterrupt()])
@pytest.mark.parametrize("existing", [False, True])
def test_a_failed_or_interrupted_simulate_leaves_out_as_it_was(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    failure: BaseException,
    existing: bool,
) -> None:
    import orthosis.plots

    out = tmp_path / "new" / "out"
    if existing:
        out.mkdir(parents=True)
        (out / "keep.txt").write_text("mine")
        (out / "metrics.json").write_text("an earlier run's")
    real = orthosis.plots.save_scenario_figure
    calls = []

    def second_fails(*args: Any, **kwargs: Any) -> list[Path]:
        calls.append(1)
        if len(calls) == 2:  # the first scenario's figures are written by now
            raise failure
        return real(*args, **kwargs)

    monkeypatch.setattr(orthosis.plots, "save_scenario_figure", second_fails)
    status = main(["simulate", "--scenario", "all", "--out", str(out)])
    assert status == (130 if isinstance(failure, KeyboardInterrupt) else 2)
    assert capsys.readouterr().err.count("\n") == 1
    assert len(calls) == 2
    if existing:
        assert sorted(p.name for p in out.iterdir()) == ["keep.txt", "metrics.json"]
        assert (out / "metrics.json").read_text() == "an earlier run's"
    else:
        assert not (tmp_path / "new").exists()
    assert _leftovers(tmp_path) == []


def test_a_successful_simulate_replaces_only_its_own_files(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    (out / "metrics.json").write_text("an earlier run's")
    assert main(["simulate", "--scenario", "noise", "--no-figures", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt", "metrics.json"]
    assert (out / "keep.txt").read_text() == "mine"
    assert '"noise"' in (out / "metrics.json").read_text()
    assert oct(out.stat().st_mode & 0o777) == oct(0o777 & ~_umask())
    fresh = tmp_path / "a" / "b"
    assert main(["simulate", "--scenario", "noise", "--no-figures", "--out", str(fresh)]) == 0
    assert (fresh / "metrics.json").exists() and _leftovers(tmp_path) == []
    assert oct(fresh.stat().st_mode & 0o777) == oct(0o777 & ~_umask())  # not mkdtemp's 0700


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Runs the rest of its command line with SIGINT's default disposition: a background job of a
#: non-interactive shell starts with SIGINT ignored, and Python keeps an ignored SIGINT ignored
#: (no KeyboardInterrupt); exec'd with the default, the child installs its own handler.
LAUNCHER = (
    "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
    "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])"
)


@pytest.mark.parametrize("existing", [False, True])
def test_ctrl_c_on_simulate_out_in_a_real_process(tmp_path: Path, existing: bool) -> None:
    """Was: exit 130 and one line, but an empty DIR left behind."""
    out = tmp_path / "new" / "out"
    if existing:
        out.mkdir(parents=True)
        (out / "keep.txt").write_text("mine")
    argv = [sys.executable, "-c", LAUNCHER, "-m", "orthosis", "-v", "simulate"]
    argv += ["--scenario", "noise", "--set", "controller.duration_s=120", "--no-figures"]
    proc = subprocess.Popen(
        [*argv, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stderr is not None
    first = ""
    for _ in range(20):  # "simulating noise" is logged once the run has started (inside --out)
        first += proc.stderr.readline()
        if "simulating noise" in first:
            break
    assert "simulating noise" in first, first
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, first + err
    assert err.strip().splitlines()[-1] == "orthosis simulate: interrupted"
    assert "Traceback" not in err
    if existing:
        assert [p.name for p in out.iterdir()] == ["keep.txt"]
    else:
        assert not (tmp_path / "new").exists()
    assert _leftovers(tmp_path) == []


@pytest.mark.hil
def test_a_failed_hil_run_leaves_out_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import hil.report
    from hil.__main__ import main as hil_main

    def fails(result: Any, stem: Path) -> list[Path]:
        stem.with_suffix(".png").write_bytes(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(hil.report, "save_figure", fails)
    out = tmp_path / "out"
    assert hil_main(["run", "--json", "--out", str(out)]) == 2
    assert "disk full" in capsys.readouterr().err
    assert not out.exists() and _leftovers(tmp_path) == []
