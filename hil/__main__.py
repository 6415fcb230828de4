"""``python -m hil``: the CAN soft-HIL rig from a checkout (issue 4).

``python -m hil run --scenario NAME [--paced] [--closed-loop] [--assist A] [--duration S]
[--log FILE] [--json] [--fault SPEC ...] [--assist-sweep] [--out DIR]``
    Runs the plant node and the estimator node over python-can's ``virtual`` bus (lockstep and open
    loop by default), prints the accuracy, timing, frame and assist tables (or, with ``--json``,
    the JSON document of issue 4 item 7), and writes a figure (and the log) into ``--out``.
``python -m hil replay FILE``
    Replays a log written by ``run --log`` through a fresh node core and checks that every command
    comes out bit for bit the same.

Errors in the user's input end with a one-line message on stderr and exit status 2; a run
longer than the simulator's cap (:data:`orthosis.sim.limits.MAX_DURATION_S`, ``--duration`` or
``--set controller.duration_s``) is refused so before any work. A long run draws its progress
with tqdm on stderr (on a terminal, or with ``--progress``), and ``--out`` receives its files only
when the run has succeeded.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from hil.faults import FAULT_HELP as _FAULT_HELP
from orthosis.cli import app
from orthosis.cli.app import EXIT_USAGE, Command, CommandLine
from orthosis.cli.outdir import staged_output
from orthosis.cli.progress import Bars, add_progress
from orthosis.errors import OrthosisError
from orthosis.sim.limits import duration_cap_help

__all__ = ["CLI", "EXIT_USAGE", "main", "print_tables"]

#: Ratios of ``--assist-sweep``.
SWEEP_RATIOS: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0)


def _configure_run(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        default="cop-step",
        metavar="NAME|PATH",
        help="noise, mismatch, cop-step (default), initial-angles, or a scenario TOML file",
    )
    p.add_argument("--paced", action="store_true", help="wall clock at 1 kHz (default: lockstep)")
    p.add_argument(
        "--no-realtime",
        dest="realtime",
        action="store_false",
        help="paced: keep the normal scheduler (default: SCHED_FIFO for the plant and node "
        "threads where permitted)",
    )
    p.add_argument(
        "--closed-loop",
        action="store_true",
        help="the motor torque reaches the knee (default: open loop, drive on the bench)",
    )
    app.add_assist(
        p,
        assist_help="assist ratio a = motor / wearer (default 0.5); command = a / (1 + a) * T^",
        hard_limit_help="hard torque limit of the node and saturation of the drive, N m "
        "(default 120)",
    )
    p.add_argument(
        "--assist-sweep",
        action="store_true",
        help="closed-loop lockstep runs over a range of ratios: where the loop stops being "
        "stable (command RMS above 50 Hz >= 1 %% of its RMS)",
    )
    app.add_number(
        p,
        "--duration",
        metavar="S",
        help=f"simulated duration, s (default: the scenario's, 3); {duration_cap_help()}",
    )
    p.add_argument(
        "--neural-delay",
        type=float,
        default=0.0,
        metavar="MS",
        help="the wearer's neural delay in the closed loop, ms (0 or >= 1)",
    )
    app.add_path(
        p,
        "--log",
        metavar="FILE",
        help="log every frame the node received and sent (.blf, .asc or .log) with FILE.json",
    )
    app.add_json(p, "print the JSON summary instead of tables")
    app.add_out_dir(
        p,
        help="write the figure (hil-SCENARIO.png/.svg) and hil-SCENARIO.json here (a "
        "directory, so not -)",
    )
    p.add_argument(
        "--fault", action="append", default=[], metavar="SPEC", help="inject a fault (below)"
    )
    app.add_overrides(
        p,
        "override a scenario value (as in `orthosis simulate`); controller.duration_s: "
        f"{duration_cap_help()}",
    )
    p.add_argument("--seed", type=int, default=None, help="seed of the noise and the faults")
    app.add_subject(
        p,
        "the estimators' model from a subject file (`orthosis calibrate`), checked as the "
        "node checks it",
    )
    app.add_close_guard(p)
    add_progress(p)


def _configure_replay(r: argparse.ArgumentParser) -> None:
    r.add_argument("log", type=Path, metavar="FILE", help="the log (.blf, .asc or .log)")
    app.add_json(r)


def _config(args: argparse.Namespace, **changes: Any) -> Any:
    from hil.faults import parse_fault
    from hil.plant import DriveParams
    from hil.runner import RigConfig
    from orthosis.node import DEFAULT_CLOSE_GUARD_US
    from orthosis.sim.scenarios import parse_override

    if args.neural_delay < 0.0 or not math.isfinite(args.neural_delay):
        raise OrthosisError("--neural-delay must be >= 0 ms")
    values: dict[str, Any] = {
        "scenario": args.scenario,
        "overrides": tuple(parse_override(t) for t in args.overrides),
        "seed": args.seed,
        "duration_s": args.duration,
        "paced": args.paced,
        "closed_loop": args.closed_loop,
        "assist_ratio": args.assist,
        "source": args.source,
        "neural_delay_s": args.neural_delay * 1e-3,
        "faults": tuple(parse_fault(t) for t in args.fault),
        "log_path": args.log,
        "realtime": args.realtime,
        "subject": args.subject,
        "close_guard_us": (
            DEFAULT_CLOSE_GUARD_US if args.close_guard_us is None else args.close_guard_us
        ),
    }
    if args.hard_limit is not None:
        if not (math.isfinite(args.hard_limit) and args.hard_limit > 0.0):
            raise OrthosisError("--hard-limit must be > 0 N m")
        values["node_options"] = (("hard_limit_nm", float(args.hard_limit)),)
        values["drive"] = DriveParams(limit_nm=float(args.hard_limit))
    values.update(changes)
    config = RigConfig(**values)
    _check_fault_windows(config)
    return config


def _check_fault_windows(config: Any) -> None:
    """Refuse a fault scheduled at or after the end of the run (it would inject nothing).

    Resolves the scenario as the rig will (:meth:`RigConfig.load_scenario`), so a duration above
    the cap is refused here too, before any work.
    """
    scenario = config.load_scenario()
    duration_s = float(scenario.table["controller"]["duration_s"])
    for fault in config.faults:
        start = getattr(fault, "start_us", None)
        if start is not None and start >= duration_s * 1e6:
            raise OrthosisError(
                f"--fault {fault.text}: starts at {start / 1e6:g} s, at or after the end of the "
                f"{duration_s:g} s run: it would inject nothing (give --duration or an earlier "
                "start)"
            )


def _fmt(x: Any, spec: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def print_tables(result: Any, stream: TextIO) -> None:
    """Write the accuracy, timing, frame and assist tables of a run.

    Parameters
    ----------
    result : hil.runner.RunResult
        The run.
    stream : file
        Where to write.
    """
    cfg = result.config
    doc = result.to_json()
    clock = "paced" if cfg.paced else "lockstep"
    if cfg.paced:
        clock += " (SCHED_FIFO)" if result.realtime else " (normal scheduler)"
    loop = "closed loop" if cfg.closed_loop else "open loop"
    stream.write(
        f"soft-HIL run: scenario {result.scenario.name}, {clock}, {loop}, "
        f"{doc['cycles']} cycles ({result.wall_s:.2f} s wall)\n\n"
    )
    acc = result.accuracy()
    stream.write("knee torque over the wire against the offline estimates (N m)\n")
    head = (
        f"{'est.':<6}{'RMSE wire':>11}{'RMSE off.':>11}{'|dRMSE|':>10}{'RMS diff':>10}"
        f"{'max diff':>10}{'peak err':>10}{'lag ms':>9}"
    )
    stream.write(head + "\n" + "-" * len(head) + "\n")
    for name, a in acc.items():
        w = a["wire"]
        stream.write(
            f"{name:<6}{_fmt(w['rmse_nm']):>11}{_fmt(a['offline']['rmse_nm']):>11}"
            f"{_fmt(a['rmse_difference_nm'], '.4f'):>10}{_fmt(a['rms_difference_nm'], '.4f'):>10}"
            f"{_fmt(a['max_difference_nm']):>10}{_fmt(w['peak_error_nm']):>10}"
            f"{_fmt(w['lag_ms'], '.2f'):>9}\n"
        )
    stream.write("\ntiming (us)\n")
    head = f"{'':<16}{'p50':>10}{'p99':>10}{'p99.9':>10}{'max':>10}"
    stream.write(head + "\n" + "-" * len(head) + "\n")
    for label, key in (("core call", "cycle_call_us"), ("latency", "latency_us")):
        t = doc[key]
        stream.write(
            f"{label:<16}{_fmt(t['p50'], '.1f'):>10}{_fmt(t['p99'], '.1f'):>10}"
            f"{_fmt(t['p999'], '.1f'):>10}{_fmt(t['max'], '.1f'):>10}\n"
        )
    stream.write(
        f"deadline misses {doc['deadline_misses']} of {doc['cycles']} "
        f"({100.0 * doc['deadline_misses'] / max(1, doc['cycles']):.2f} %), longest run "
        f"{doc['max_consecutive_misses']}\n"
    )
    bl = doc["bus_load_pct"]
    stream.write(
        f"bus load at 1 Mbit/s: {_fmt(bl['nominal'], '.1f')} % nominal, "
        f"{_fmt(bl['worst_case'], '.1f')} % with worst-case stuffing, "
        f"{_fmt(result.stuffed_bus_load(), '.1f')} % with the frames' actual stuff bits\n"
    )
    fr = doc["frames"]
    stream.write(
        f"frames: plant sent {fr['sent']}, node received {fr['received']} (rejected "
        f"{fr['rejected']}), node sent {result.node_frames_sent}\n"
    )
    if result.injected:
        stream.write(
            "faults injected: "
            + ", ".join(f"{k} -> {v} frames" for k, v in result.injected.items())
            + "\n"
        )
    stream.write(
        "node states: " + ", ".join(f"{k} {v}" for k, v in doc["states"].items()) + "; faults "
        "raised: " + (", ".join(doc["faults_raised"]) or "none") + "\n"
    )
    sm, age = doc["samples"], doc["estimate_age_cycles"]
    wvd = doc["wire_vs_decoded_max_nm"]
    stream.write(
        f"samples: {sm['stepped']} stepped, {sm['lost']} lost (a reading never came within the "
        f"horizon), {sm['late_rejected']} readings LATE; estimate age (cycles) p50 "
        f"{_fmt(age['p50'], '.0f')}, p99 {_fmt(age['p99'], '.0f')}, max {_fmt(age['max'], '.0f')}\n"
        "node vs Estimator.run on the decoded readings, largest difference (N m): "
        + ", ".join(f"{k} {_fmt(v, '.2g')}" for k, v in wvd.items())
        + "\n"
    )
    a = doc["assist"]
    stream.write(
        f"\nassist: ratio {a['ratio']}, source {a['source']}"
        + ("" if cfg.closed_loop else " (open loop: the motor torque does not reach the knee)")
        + "\n"
    )
    stream.write(
        f"  wearer peak knee torque {_fmt(a['wearer_peak_nm'], '.1f')} N m, without assist "
        f"{_fmt(a['wearer_peak_unassisted_nm'], '.1f')} N m"
    )
    if cfg.closed_loop and a["wearer_peak_unassisted_nm"]:
        fall = 1.0 - a["wearer_peak_nm"] / a["wearer_peak_unassisted_nm"]
        expect = cfg.assist_ratio / (1.0 + cfg.assist_ratio)
        stream.write(f" (falls by {100 * fall:.1f} %, a/(1+a) = {100 * expect:.1f} %)")
    stream.write("\n")
    stream.write(
        f"  motor peak {_fmt(a['motor_peak_nm'], '.1f')} N m, largest tracking error "
        f"{_fmt(a['max_tracking_error_deg'], '.2f')} deg, command RMS above 50 Hz "
        f"{_fmt(100 * (a['hf_ratio'] or 0.0), '.2f')} % of its RMS "
        f"({'stable' if (a['hf_ratio'] or 0.0) < 0.01 else 'NOT stable'} by the 1 % criterion)\n"
    )
    if result.log_path is not None:
        stream.write(f"log: {result.log_path} (+ {result.log_path.name}.json)\n")


def _run_rig(args: argparse.Namespace) -> int:
    from hil.runner import run

    if args.assist_sweep:
        return _run_sweep(args)
    config = _config(args)
    if args.out is not None:
        from orthosis.cli.outdir import check_out_dir

        check_out_dir(args.out)  # before the run, not after it
    with Bars(args.progress) as bars:
        result = run(config, progress=bars.stage)
    doc = result.to_json()
    figures: list[Path] = []
    if args.out is not None:
        from hil.report import save_figure

        name = result.scenario.name
        with staged_output(args.out) as staging:
            (staging / f"hil-{name}.json").write_text(json.dumps(doc, indent=2) + "\n")
            staged = save_figure(result, staging / f"hil-{name}")
        figures = [args.out / f.name for f in staged]
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        print_tables(result, sys.stdout)
        for f in figures:
            sys.stdout.write(f"figure: {f}\n")
    return 0


def _run_sweep(args: argparse.Namespace) -> int:
    from hil.runner import HF_LIMIT, run

    if args.paced or args.log is not None:
        raise OrthosisError("--assist-sweep runs closed-loop lockstep runs: no --paced or --log")
    rows: list[dict[str, Any]] = []
    configs = [
        _config(args, closed_loop=True, assist_ratio=ratio, paced=False, log_path=None)
        for ratio in SWEEP_RATIOS
    ]  # every run's configuration checked before the first one starts
    for ratio, cfg in zip(SWEEP_RATIOS, configs, strict=True):
        try:
            with Bars(args.progress) as bars:
                res = run(cfg, progress=bars.stage)
        except OrthosisError as exc:
            # The simulated leg itself diverged (the wearer's loop with a long neural delay).
            rows.append({"ratio": ratio, "source": args.source, "diverged": str(exc)})
            continue
        a = res.assist()
        faults = sorted({str(f) for f in res.history["fault"]} - {"NONE"})
        rows.append(
            {
                **a,
                "stable": bool(a["hf_ratio"] < HF_LIMIT) if math.isfinite(a["hf_ratio"]) else True,
                "safe_stop": "SAFE_STOP" in set(res.history["state"]),
                "faults": faults,
            }
        )
    if args.json:
        from hil.runner import _finite

        sys.stdout.write(json.dumps({"assist_sweep": _finite(rows)}, indent=2) + "\n")
        return 0
    sys.stdout.write(
        f"assist sweep, scenario {args.scenario}, closed loop, lockstep, source {args.source}, "
        f"neural delay {args.neural_delay:g} ms\n"
    )
    head = (
        f"{'ratio':>7}{'wearer pk':>11}{'expected':>10}{'motor pk':>10}{'track deg':>11}"
        f"{'HF %':>8}  verdict"
    )
    sys.stdout.write(head + "\n" + "-" * (len(head) + 8) + "\n")
    for row in rows:
        if "diverged" in row:
            sys.stdout.write(
                f"{row['ratio']:>7.2f}  the simulated leg diverged: {row['diverged']}\n"
            )
            continue
        expected = row["wearer_peak_unassisted_nm"] / (1.0 + row["ratio"])
        verdict = "stable" if row["stable"] else "NOT stable"
        if row["safe_stop"]:
            verdict += ", safe stop (" + ", ".join(row["faults"]) + ")"
        sys.stdout.write(
            f"{row['ratio']:>7.2f}{row['wearer_peak_nm']:>11.1f}{expected:>10.1f}"
            f"{row['motor_peak_nm']:>10.1f}{row['max_tracking_error_deg']:>11.2f}"
            f"{100 * (row['hf_ratio'] or 0.0):>8.2f}  {verdict}\n"
        )
    return 0


def _run_replay(args: argparse.Namespace) -> int:
    from hil.replay import replay

    res = replay(args.log)
    if args.json:
        sys.stdout.write(
            json.dumps(
                {
                    "cycles": res.cycles,
                    "clock": res.clock,
                    "identical": res.identical,
                    "command_mismatches": res.command_mismatches[:100],
                    "status_mismatches": res.status_mismatches[:100],
                },
                indent=2,
            )
            + "\n"
        )
    else:
        sys.stdout.write(
            f"replayed {res.cycles} cycles of a {res.clock} log: "
            + (
                "every command identical, bit for bit\n"
                if res.identical
                else f"{len(res.command_mismatches)} commands and "
                f"{len(res.status_mismatches)} status frames differ (first at cycle "
                f"{(res.command_mismatches or res.status_mismatches)[0]})\n"
            )
        )
    return 0 if res.identical else 1


#: The rig's command line, on the same plumbing as ``orthosis`` (:mod:`orthosis.cli.app`).
CLI = CommandLine(
    "python -m hil",
    "CAN soft-HIL rig: the simulated sit-to-stand streams sensor frames over python-can to the "
    "estimator node, which answers with knee-torque commands.",
    [
        Command(
            name="run",
            help="run the rig once (or an assist sweep)",
            description="Run the plant node and the estimator node over a virtual CAN bus.",
            configure=_configure_run,
            run=_run_rig,
            epilog=_FAULT_HELP,
        ),
        Command(
            name="replay",
            help="replay a lockstep log through the node and compare the commands",
            description="Replay a log written by `run --log` (needs its sidecar FILE.json).",
            configure=_configure_replay,
            run=_run_replay,
        ),
    ],
)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the rig's command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 for a replay that differs, 2 for an error in the user's input.
    """
    return CLI.main(argv)


if __name__ == "__main__":
    sys.exit(main())
