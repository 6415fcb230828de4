"""The instruction-count gate's arithmetic, its budget file, and the shape of bench.json.

The gate itself (valgrind on the release build) runs as ``make gate`` inside ``make test``; these
tests check, without valgrind, that it computes and compares what it says: the per-step figure is
the difference of two totals over the difference of two step counts, a count over budget fails,
and the committed files have the documented form (bench.json with exactly the keys of issue 6).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from callgrind import CallgrindError, InstructionCount, parse_totals  # noqa: E402
from gate import HEADROOM, TARGETS, check  # noqa: E402

CALLGRIND_OUT = """# callgrind format
version: 1
creator: callgrind-3.19.0
cmd:  orthosis-bench count --target bundle --steps 4500
events: Ir
fn=(1) main
0 10
summary: 78529978
totals: 78529978
"""


def test_parse_totals_reads_the_ir_total() -> None:
    assert parse_totals(CALLGRIND_OUT) == 78_529_978
    assert parse_totals("events: Ir\nsummary: 12\n") == 12
    with pytest.raises(CallgrindError):
        parse_totals("events: Ir\nfn=(1) main\n")


def test_per_step_removes_the_setup() -> None:
    # 1000 instructions of set-up, 4537.5 per step
    c = InstructionCount("bundle", (4500, 40500), (1000 + 4500 * 4537.5, 1000 + 40500 * 4537.5))
    assert c.per_step == pytest.approx(4537.5, abs=1e-9)
    assert c.setup == pytest.approx(1000.0, abs=1e-6)


def _budget(limit: float, measured: float) -> dict[str, object]:
    return {
        "cpu": "test cpu",
        "budget_instructions_per_step": {t: limit for t in TARGETS},
        "measured_instructions_per_step": {t: measured for t in TARGETS},
    }


def test_check_fails_over_budget_and_passes_under() -> None:
    ok, lines = check(dict.fromkeys(TARGETS, 5000.0), _budget(5461, 4550))
    assert ok and all(line.endswith("ok") for line in lines)
    ok, lines = check(
        {TARGETS[0]: 5462.0, TARGETS[1]: 100.0, **dict.fromkeys(TARGETS[2:], 5000.0)},
        _budget(5461, 4550),
    )
    assert not ok
    assert "FAILED" in lines[0]
    # far below the measurement the budget came from: still passes, asks for a lower budget
    assert "lower it" in lines[1]
    # NaN never passes
    ok, _ = check(dict.fromkeys(TARGETS, float("nan")), _budget(5461, 4550))
    assert not ok


def test_committed_budget_is_measured_times_headroom() -> None:
    budget = json.loads((ROOT / "benchmarks" / "budget.json").read_text())
    assert budget["cpu"]
    assert budget["headroom"] == HEADROOM
    for t in TARGETS:
        measured = budget["measured_instructions_per_step"][t]
        limit = budget["budget_instructions_per_step"][t]
        assert measured > 0
        assert limit == pytest.approx(measured * HEADROOM, abs=1.0)


def test_bench_json_has_exactly_the_keys_of_issue_6() -> None:
    path = ROOT / "bench.json"
    if not path.exists():
        pytest.fail("bench.json is missing: run `make bench` and commit it")
    bench = json.loads(path.read_text())
    assert set(bench) == {
        "core_step_ns",
        "core_ekf_step_ns",
        "core_cycle_ns",
        "core_allocations_per_step",
        "core_instructions_per_step",
        "python_step_ns",
        "batch_samples_per_s",
        "filterpy_ekf_step_ns",
        "numpy_ekf_step_ns",
        "hil",
    }
    stats = {"min", "p50", "p99", "p999", "max"}
    for key in (
        "core_step_ns",
        "core_ekf_step_ns",
        "python_step_ns",
        "batch_samples_per_s",
        "filterpy_ekf_step_ns",
        "numpy_ekf_step_ns",
    ):
        s = bench[key]
        assert set(s) == stats, key
        assert s["min"] <= s["p50"] <= s["p99"] <= s["p999"] <= s["max"], key
    assert bench["core_cycle_ns"] is None or set(bench["core_cycle_ns"]) == stats
    assert bench["core_allocations_per_step"] == 0
    assert bench["core_instructions_per_step"] > 0
    assert set(bench["hil"]) == {
        "latency_us",
        "cycles",
        "deadline_misses",
        "max_consecutive_misses",
        "max_lockstep_rate_hz",
    }
