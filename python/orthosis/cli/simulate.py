"""``orthosis simulate``: the paper's sit-to-stand experiments, or a Monte Carlo study.

Runs the paper's experiments (``--scenario noise|mismatch|cop-step|initial-angles|all`` or a
scenario file), prints the metrics table, writes one figure per scenario (PNG and SVG) and
``OUT/metrics.json``; ``--json`` prints the same JSON to stdout. ``--monte-carlo N`` runs the
robustness study instead (``OUT/monte-carlo.json`` and a box plot). Heavy imports (the simulator,
matplotlib) happen inside :func:`run`, so ``orthosis --help`` stays quick.

``--calibrate [NAME|PATH]`` (beyond the paper, docs/calibration.md) first runs a calibration
recording of each scenario's wearer (the packaged ``calibration`` scenario by default: another
motion, seed and speed), identifies the model from it (:mod:`orthosis.calibration`) and evaluates
the scenario with the identified model too: the JSON keeps ``estimators`` as it is (so
``--check-claims`` judges the paper's claims as before) and adds ``estimators_calibrated`` with the
same keys and ``calibration`` (what was identified); the table and the figures show both. With
``--monte-carlo N`` each drawn model is also the prior of a calibration. ``--subject FILE`` runs
the estimators with a subject file's model instead of the scenario's.

Bounded work (issue 12, item 5): the caps on simulated time and Monte Carlo draws are
:mod:`orthosis.sim.limits`' (checked before any work, one-line error, exit 2); long runs draw
their progress with tqdm on stderr (:mod:`orthosis.cli.progress`); the outputs appear in ``--out``
only when the run has succeeded (:mod:`orthosis.cli.outdir`).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import orthosis.cli.app as app
from orthosis.cli.app import Command, UsageError
from orthosis.sim.limits import (
    MAX_DURATION_S,
    MAX_MONTE_CARLO,
    check_draws,
    check_duration,
    duration_cap_help,
    monte_carlo_cap_help,
)

__all__ = ["COMMAND", "MAX_DURATION_S", "MAX_MONTE_CARLO", "configure", "run"]

log = logging.getLogger("orthosis.cli")


def _seed(text: str) -> int:
    """Parse a seed for numpy's generators: a whole number >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed must be >= 0, got {value}")
    return value


def configure(p: argparse.ArgumentParser) -> None:
    """Add the ``simulate`` arguments to the subcommand's parser (:attr:`Command.configure`)."""
    p.add_argument(
        "--scenario",
        default=None,
        metavar="NAME|PATH|all",
        help="noise, mismatch, cop-step, initial-angles, all (default), or a scenario TOML file; "
        "with --monte-carlo the default is mismatch",
    )
    app.add_out_dir(
        p,
        default=Path("out"),
        help="output directory for figures and metrics.json (default: out; a directory, so not -)",
    )
    p.add_argument(
        "--json", action="store_true", help="print the metrics JSON to stdout instead of the table"
    )
    app.add_overrides(
        p,
        "override a scenario value, e.g. svf.cutoff_hz=20 or "
        "sensors.insole_rate_hz=100 (repeatable; the value is TOML); controller.duration_s: "
        f"{duration_cap_help()}",
    )
    p.add_argument(
        "--seed",
        type=_seed,
        default=None,
        help="seed of the sensor noise (and of the Monte Carlo draws)",
    )
    p.add_argument(
        "--seat-calibration",
        action="store_true",
        help="the estimators measure the seated pose at start-up "
        "(= --set estimator.seat_calibration=true)",
    )
    p.add_argument(
        "--monte-carlo",
        type=int,
        default=None,
        metavar="N",
        help="robustness study: N estimator models with Table 1's masses, inertias and "
        f"lengths off by up to +-20 %% (uniform), against one plant; {monte_carlo_cap_help()}",
    )
    p.add_argument(
        "--calibrate",
        nargs="?",
        const="calibration",
        default=None,
        metavar="NAME|PATH",
        help="also evaluate with the model identified from a calibration recording of the same "
        "wearer (default scenario: calibration; or calibration-gentle, or a file): adds "
        "estimators_calibrated",
    )
    app.add_subject(
        p, "the estimators use this subject file's model (e.g. from `orthosis calibrate`)"
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument(
        "--record",
        action="store_true",
        help="also write each scenario's sensor readings as OUT/NAME-sensors.csv "
        "(the input format of `orthosis estimate`)",
    )
    p.add_argument(
        "--check-claims",
        action="store_true",
        help="exit with status 1 if any of the paper's claims does not hold in this run",
    )
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the resolved scenario as TOML to stdout (a starting point for your own file) "
        "and exit; with several scenarios (all, the default) write each as OUT/NAME.toml "
        "instead (one TOML file holds one scenario) and list them on stderr",
    )
    from orthosis.cli.progress import add_progress  # plumbing beside app (no import cycle)

    add_progress(p)


def _table(doc: dict[str, Any], stream: TextIO) -> None:
    from orthosis.metrics import METRIC_NAMES

    head = f"{'scenario':<16}{'est.':<6}" + "".join(f"{m:>18}" for m in METRIC_NAMES)
    stream.write(head + "\n" + "-" * len(head) + "\n")
    for name, entry in doc["scenarios"].items():
        stream.write(f"{name:<16}reference peak {entry['reference_peak_nm']:.2f} N m\n")
        for est, metrics in entry["estimators"].items():
            cells = "".join(f"{metrics[m]:>18.4f}" for m in METRIC_NAMES)
            stream.write(f"{'':<16}{est:<6}{cells}\n")
        calibrated = entry.get("estimators_calibrated")
        if calibrated:
            stream.write(f"{'':<16}calibrated ({entry['calibration']['recording']}):\n")
            for est, metrics in calibrated.items():
                cells = "".join(f"{metrics[m]:>18.4f}" for m in METRIC_NAMES)
                stream.write(f"{'':<16}{est + '*':<6}{cells}\n")


def _claims_table(claims: list[dict[str, Any]], stream: TextIO) -> None:
    if not claims:
        return
    held = sum(c["holds"] for c in claims)
    stream.write(f"\npaper claims (issue 3 thresholds): {held} of {len(claims)} hold\n")
    for c in claims:
        mark = "ok  " if c["holds"] else "FAIL"
        stream.write(
            f"  {mark}  {c['scenario']:<16}{c['claim']:<52}{c['value']:>10.3f} {c['unit']}\n"
        )


def _monte_carlo_table(doc: dict[str, Any], stream: TextIO) -> None:
    from orthosis.metrics import METRIC_NAMES

    mc = doc["monte_carlo"]
    stream.write(
        f"Monte Carlo: scenario {mc['scenario']}, {mc['draws']} draws, seed {mc['seed']}, "
        f"reference peak {mc['reference_peak_nm']:.2f} N m; p5 / p50 / p95\n"
    )
    head = f"{'est.':<6}{'metric':<18}{'p5':>12}{'p50':>12}{'p95':>12}"
    calibrated = mc.get("estimators_calibrated")
    if calibrated:
        head += f"   {'calibrated: p5':>14}{'p50':>12}{'p95':>12}"
    stream.write(head + "\n" + "-" * len(head) + "\n")
    for est, per in mc["estimators"].items():
        for i, m in enumerate(METRIC_NAMES):
            p = per[m]
            label = est if i == 0 else ""
            line = f"{label:<6}{m:<18}{p['p5']:>12.4f}{p['p50']:>12.4f}{p['p95']:>12.4f}"
            if calibrated:
                c = calibrated[est][m]
                line += f"   {c['p5']:>14.4f}{c['p50']:>12.4f}{c['p95']:>12.4f}"
            stream.write(line + "\n")


def _check_duration(scenario: Any) -> None:
    duration = float(scenario.table["controller"]["duration_s"])
    check_duration(duration, f"scenario {scenario.name}: controller.duration_s")


def _parse_overrides(args: argparse.Namespace) -> dict[str, Any]:
    from orthosis.sim.scenarios import parse_override

    overrides = dict(parse_override(text) for text in args.overrides)
    if args.seat_calibration:
        overrides["estimator.seat_calibration"] = True
    return overrides


def run(args: argparse.Namespace) -> int:
    """Run ``orthosis simulate`` (:attr:`Command.run`); returns the exit status."""
    from orthosis.cli.outdir import staged_output
    from orthosis.cli.progress import Bars
    from orthosis.sim.scenarios import SCENARIO_NAMES, load_scenario

    overrides = _parse_overrides(args)
    if args.subject is not None and args.calibrate is not None:
        raise UsageError("give --subject or --calibrate, not both")
    if args.monte_carlo is not None:
        if args.subject is not None:
            raise UsageError("--monte-carlo draws the estimators' models: no --subject")
        return _run_monte_carlo(args, overrides)
    names: Sequence[str] = SCENARIO_NAMES if args.scenario in (None, "all") else [args.scenario]
    scenarios = [load_scenario(name, overrides, seed=args.seed) for name in names]
    for sc in scenarios:
        _check_duration(sc)
        sc.estimator_config()  # validates the estimators' settings before anything is written
    if args.print_config:
        if len(scenarios) == 1:
            sys.stdout.write(f"# scenario {scenarios[0].name} (from {scenarios[0].source})\n")
            sys.stdout.write(scenarios[0].to_toml() + "\n")
            return 0
        # One TOML file holds one scenario: several go into OUT/NAME.toml, each loadable.
        with staged_output(args.out) as staging:
            for sc in scenarios:
                path = staging / f"{sc.name}.toml"
                path.write_text(f"# scenario {sc.name} (from {sc.source})\n{sc.to_toml()}\n")
        # stdout stays empty: `--print-config > my.toml` must not hold these lines.
        for sc in scenarios:
            sys.stderr.write(f"wrote {args.out / f'{sc.name}.toml'}\n")
        return 0
    with Bars(args.progress) as bars, staged_output(args.out) as staging:
        doc, figures = _simulate(args, scenarios, staging, bars)
    _report(args, doc, figures)
    if args.check_claims and not all(c["holds"] for c in doc["claims"]):
        return 1
    return 0


def _simulate(
    args: argparse.Namespace, scenarios: Sequence[Any], out: Path, bars: Any
) -> tuple[dict[str, Any], list[Path]]:
    """Run the scenarios and write their outputs into `out` (the staging directory).

    `bars` is the run's :class:`orthosis.cli.progress.Bars`.
    """
    from orthosis.recording import sensor_columns, write_csv
    from orthosis.sim.plant import PlantRecord
    from orthosis.sim.runner import plant_key, run_scenario, simulate_truth

    doc: dict[str, Any] = {"scenarios": {}}
    figures: list[Path] = []
    plants: dict[str, PlantRecord] = {}  # the four paper scenarios share one plant run
    identified: dict[str, Any] = {}  # and one calibration, when their sensors agree
    for sc in scenarios:
        log.info("simulating %s", sc.name)
        key = plant_key(sc)
        if key not in plants:
            plants[key] = simulate_truth(sc, bars.stage(f"{sc.name}: plant"))
        config = None
        if args.subject is not None:
            from orthosis.calibration import subject_config

            config = subject_config(
                args.subject, sc.estimator_config(), has_shear=bool(sc.table["sensors"]["shear"])
            )
        result = run_scenario(sc, plants[key], config, bars.stage(f"{sc.name}: sensors"))
        entry = result.to_json()
        calibrated = None
        if args.calibrate is not None:
            calibrated, summary = _calibrated(sc, plants[key], args.calibrate, identified)
            entry["estimators_calibrated"] = {
                name: m.to_dict() for name, m in calibrated.metrics.items()
            }
            entry["calibration"] = summary
        doc["scenarios"][sc.name] = entry
        if not args.no_figures:
            from orthosis.plots import save_scenario_figure

            figures += save_scenario_figure(result, out, calibrated)
        if args.record:
            cols = sensor_columns(
                result.sensors.time_us, result.sensors.samples, result.sensors.valid
            )
            if not sc.table["sensors"]["shear"]:
                # an insole without shear sensing has no shear columns
                del cols["toe_shear_n"], cols["heel_shear_n"]
            cols["reference_ankle_nm"] = result.truth.torque_nm[:, 0]
            cols["reference_knee_nm"] = result.truth.torque_nm[:, 1]
            cols["true_phi1_rad"] = result.truth.q[:, 0]
            cols["true_phi2_rad"] = result.truth.q[:, 1]
            write_csv(out / f"{sc.name}-sensors.csv", cols)
    from orthosis.sim.claims import evaluate_claims

    doc["claims"] = evaluate_claims(doc["scenarios"])
    (out / "metrics.json").write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n")
    return doc, figures


def _report(args: argparse.Namespace, doc: dict[str, Any], figures: list[Path]) -> None:
    """Print what a finished run wrote into ``--out`` (the JSON, or the tables)."""
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2, sort_keys=False) + "\n")
        return
    _table(doc, sys.stdout)
    _claims_table(doc["claims"], sys.stdout)
    sys.stdout.write(f"\nwrote {args.out / 'metrics.json'}")
    if figures:
        sys.stdout.write(f" and {len(figures)} figures in {args.out}/")
    sys.stdout.write("\n")


def _calibrated(
    scenario: Any, truth: Any, calibration: str, cache: dict[str, Any]
) -> tuple[Any, dict[str, Any]]:
    """Evaluate the scenario with the model identified from a calibration of its wearer."""
    import json as _json

    from orthosis.calibration import identifiability
    from orthosis.calibration.simulated import calibrate, run_calibrated

    key = _json.dumps(
        [scenario.table["plant"], scenario.table["foot"], scenario.table["sensors"]["shear"]],
        sort_keys=True,
    ) + _json.dumps([calibration, _json.dumps(scenario.estimator_body().to_dict())])
    if key not in cache:
        log.info("calibrating the wearer of %s with %s", scenario.name, calibration)
        run, ident = calibrate(scenario, calibration)
        cache[key] = (run, ident, identifiability(ident))
    run, ident, report = cache[key]
    result = run_calibrated(scenario, ident, truth)
    summary = {
        "recording": f"{run.scenario.name} (seed {run.scenario.seed})",
        "identified": ident.to_dict(),
        "condition_number": report.condition_number,
        "unexcited": [d.describe() for d in report.unexcited],
    }
    return result, summary


def _run_monte_carlo(args: argparse.Namespace, overrides: dict[str, Any]) -> int:
    from orthosis.cli.outdir import staged_output
    from orthosis.cli.progress import Bars
    from orthosis.sim.montecarlo import run_monte_carlo
    from orthosis.sim.scenarios import load_scenario

    check_draws(args.monte_carlo)
    if args.scenario == "all":
        raise UsageError("--monte-carlo runs one scenario: give --scenario NAME")
    scenario = load_scenario(args.scenario or "mismatch", overrides, seed=args.seed)
    _check_duration(scenario)
    scenario.estimator_config()
    if args.print_config:
        sys.stdout.write(f"# scenario {scenario.name} (from {scenario.source})\n")
        sys.stdout.write(scenario.to_toml() + "\n")
        return 0
    seed = scenario.seed if args.seed is None else args.seed
    with Bars(args.progress) as bars, staged_output(args.out) as staging:
        result = run_monte_carlo(
            scenario,
            args.monte_carlo,
            seed,
            progress=bars.stage("Monte Carlo", unit="draw"),
            calibration=args.calibrate,
        )
        doc = {"monte_carlo": result.to_json()}
        text = json.dumps(doc, indent=2)
        (staging / "monte-carlo.json").write_text(text + "\n")
        figures: list[Path] = []
        if not args.no_figures:
            from orthosis.plots import save_monte_carlo_figure

            figures = save_monte_carlo_figure(result, staging)
    if args.json:
        sys.stdout.write(text + "\n")
    else:
        _monte_carlo_table(doc, sys.stdout)
        sys.stdout.write(
            f"\nwrote {args.out / 'monte-carlo.json'}"
            + (f" and {figures[0].stem}.png/.svg" if figures else "")
            + "\n"
        )
    return 0


COMMAND = Command(
    name="simulate",
    help="run the paper's sit-to-stand experiments (or a Monte Carlo study)",
    description="Simulate the sit-to-stand scenarios, estimate the knee torque with ID, GRF "
    "and OBS, print the metrics, write figures and OUT/metrics.json.",
    configure=configure,
    run=run,
    epilog=textwrap.fill(
        f"Caps: controller.duration_s {duration_cap_help()}; --monte-carlo N "
        f"{monte_carlo_cap_help()}. Above a cap the run stops before any work (exit status 2). "
        "OUT receives its files only when the run succeeds: an interrupted or failed run leaves "
        "OUT as it was.",
        width=79,
    ),
)
