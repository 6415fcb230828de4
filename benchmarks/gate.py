"""The instruction-count regression gate of ``make test`` (issue 6, item 6).

Counts the instructions per step of the bundle step and of the node's full per-cycle call under
callgrind (deterministic: the same binary on the same input executes the same instructions) and
fails when a count exceeds its budget in ``benchmarks/budget.json``. The budget is the count
measured when it was set, times a headroom (:data:`HEADROOM`) for what moves the count without a
change of ours: glibc picks its ``memcpy`` by CPU features (a few calls per step), and a different
toolchain inlines differently. The CPU it was measured on is recorded beside it. valgrind must be
present (``make valgrind`` installs it); without it the gate fails, it never skips.

Usage: ``python benchmarks/gate.py`` (check), ``python benchmarks/gate.py --update`` (measure and
write a new budget: only for a deliberate change of the step's cost, said in the commit).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path
from typing import Any

from callgrind import (
    PERIOD,
    STEPS,
    CallgrindError,
    build_harness,
    count_instructions,
    valgrind_version,
)

ROOT = Path(__file__).resolve().parents[1]
BUDGET_FILE = ROOT / "benchmarks" / "budget.json"
#: Targets under the gate: the bundle step, the node's full per-cycle call, the node's worst
#: cycle (9 samples stepped at once after a delay, with the 8 waiting cycles before it: one step
#: of ``node_catchup`` is such a group of 9 cycles), and the bundle step with the model shear in
#: the GRF input (a calibrated model on an insole without shear).
TARGETS = ("bundle", "node_cycle", "node_catchup", "bundle_model_shear")
#: Step counts per target where they differ from the default (whole periods of the trajectory:
#: a ``node_catchup`` step is 9 cycles).
TARGET_STEPS = {"node_catchup": (PERIOD // 9, PERIOD)}
#: Budget = measured count x HEADROOM.
HEADROOM = 1.2
#: A count this far below its budget's measurement means the budget should be lowered.
STALE_BELOW = 0.8


def cpu_model() -> str:
    """Return the CPU model from ``/proc/cpuinfo``: name, family, model and stepping.

    A virtual machine often names only the vendor's line ("Intel(R) Xeon(R) Processor"); family,
    model and stepping identify the micro-architecture. Falls back to the platform's processor
    string.
    """
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("model name", "cpu family", "model", "stepping") and key not in fields:
                fields[key] = value.strip()
            if not line.strip() and fields:
                break
    except OSError:
        pass
    if "model name" not in fields:
        return platform.processor() or "unknown"
    return (
        f"{fields['model name']} (family {fields.get('cpu family', '?')}, "
        f"model {fields.get('model', '?')}, stepping {fields.get('stepping', '?')})"
    )


def check(measured: dict[str, float], budget: dict[str, Any]) -> tuple[bool, list[str]]:
    """Compare measured counts with the budget.

    Parameters
    ----------
    measured : dict of str to float
        Instructions per step by target.
    budget : dict
        The contents of ``budget.json``.

    Returns
    -------
    ok : bool
        True when every gated target is within its budget.
    lines : list of str
        One report line per target.
    """
    ok = True
    lines = []
    for target in TARGETS:
        limit = float(budget["budget_instructions_per_step"][target])
        when_set = float(budget["measured_instructions_per_step"][target])
        got = measured[target]
        verdict = "ok"
        if not got <= limit:
            ok = False
            verdict = "FAILED: over budget"
        elif got < STALE_BELOW * when_set:
            verdict = "ok (far below the count the budget was set from: lower it with --update)"
        lines.append(
            f"{target}: {got:.1f} instructions/step, budget {limit:.0f} "
            f"(set from {when_set:.1f} on {budget['cpu']}): {verdict}"
        )
    return ok, lines


def main(argv: list[str] | None = None) -> int:
    """Run the gate; return the process exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--update", action="store_true", help="measure and write a new budget")
    args = parser.parse_args(argv)
    try:
        print(valgrind_version())
        binary = build_harness(locked=os.environ.get("CI", "") in ("true", "1", "yes"))
        counts = {
            t: count_instructions(t, steps=TARGET_STEPS.get(t, STEPS), binary=binary)
            for t in TARGETS
        }
    except (CallgrindError, OSError) as e:
        print(f"gate: {e}", file=sys.stderr)
        print("0 passed, 1 failed")
        return 1
    measured = {t: c.per_step for t, c in counts.items()}
    print(f"cpu: {cpu_model()}")
    if args.update:
        budget = {
            "cpu": cpu_model(),
            "headroom": HEADROOM,
            "steps": list(counts[TARGETS[0]].steps),
            "measured_instructions_per_step": {t: round(v, 1) for t, v in measured.items()},
            "budget_instructions_per_step": {t: round(v * HEADROOM) for t, v in measured.items()},
        }
        BUDGET_FILE.write_text(json.dumps(budget, indent=2) + "\n")
        print(f"wrote {BUDGET_FILE.relative_to(ROOT)}: {budget['budget_instructions_per_step']}")
        return 0
    budget = json.loads(BUDGET_FILE.read_text())
    ok, lines = check(measured, budget)
    for line in lines:
        print(line)
    failed = sum(1 for line in lines if "FAILED" in line)
    print(f"{len(lines) - failed} passed, {failed} failed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
