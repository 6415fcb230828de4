"""``orthosis estimate``: the three estimators over a recording of your own.

Reads encoder and insole signals (CSV with the columns of :mod:`orthosis.io.stream`, OpenSim
``.mot``/``.sto``, C3D, or a CAN log through the node core), prints a summary (rows, rate, gaps,
valid fractions, peak torques, metrics against a reference column) and writes the estimates
(CSV, ``.sto`` or standard output) and a figure.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, TextIO

import orthosis.cli.app as app
from orthosis.cli.app import Command, UsageError


def configure(p: argparse.ArgumentParser) -> None:
    """Add the ``estimate`` arguments to the subcommand's parser (:attr:`Command.configure`)."""
    p.add_argument(
        "input",
        type=Path,
        metavar="INPUT",
        help="the recording: CSV (columns below), OpenSim .mot/.sto, C3D, or a CAN log "
        "(.blf, .asc, candump .log)",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="OUT.csv|OUT.sto|-",
        help="the estimates: CSV, OpenSim .sto, or - for standard output (default: none, only "
        "the summary)",
    )
    app.add_sample_rate(
        p,
        "sample rate; required if the input has no time column (otherwise the median "
        "interval of the timestamps gives it)",
    )
    app.add_subject(p, "subject and estimator parameters (see orthosis.sim.subject)")
    app.add_body_mass_height(
        p,
        mass_help="body mass: segment parameters from Winter's tables",
        height_help="body height (with --body-mass)",
        unit_aliases=True,
    )
    p.add_argument(
        "--seat-calibration",
        action="store_true",
        help="build the seat model from the seated pose measured at start-up",
    )
    app.add_number(
        p,
        "--cutoff-hz",
        metavar="HZ",
        help="SVF cutoff (default 40 Hz; must be below half the sample rate)",
    )
    app.add_overrides(
        p,
        "an estimator setting, as in a subject file: svf.cutoff_hz=20, "
        "estimator.grf_shear=false, body.m3=30, foot.toe_m=0.16, observer.measurement_noise=[50, "
        "50] (repeatable; the value is TOML)",
    )
    app.add_number(p, "--start", metavar="S", help="first time to estimate (s)")
    app.add_number(p, "--end", metavar="S", help="last time to estimate (s)")
    p.add_argument(
        "--columns",
        default=None,
        metavar="OURS=THEIRS,...",
        help="map the file's column names to ours, e.g. "
        "knee_flexion_deg=KneeAngle,toe_normal_n=Fz_toe",
    )
    app.add_path(
        p,
        "--figure",
        metavar="FILE",
        help="draw the knee estimates over time (lost samples shaded): .png, .svg or .pdf",
    )
    app.add_json(p, "print the summary as JSON")


EPILOG = """\
input columns (header row; --columns maps other names onto these):
  time_s | time_ms | time_us      s    optional; the median interval gives the rate (any rate),
                                       jitter up to +-45 % of a period is accepted, a longer
                                       interval is lost samples (estimated as invalid)
  ankle_angle_rad | _deg          rad  shank angle phi1 from the horizontal (90 deg upright)
  knee_flexion_rad | _deg         rad  knee flexion phi1 - phi2 (0 straight, about 95 deg seated)
  toe_normal_n, heel_normal_n     N    insole normal forces, signed
  | normal_force_n, cop_m          N, m or the total normal force and its centre of pressure
                                       (toward the toe from the ankle), split onto the cells
  toe_shear_n, heel_shear_n       N    optional insole shear forces (GRF without shear if absent)
  | shear_force_n                 N    or the total shear
  ankle_valid, knee_valid,        0/1  optional validity flags; an empty or NaN cell also marks
  insole_valid                         that input invalid on its row
  reference_knee_nm               N m  optional: the summary adds the metrics of `simulate`
  other columns are not used; a column of ours the chosen form does not use (shear_force_n
  beside toe_normal_n), or one empty in every row, is an error
  a column filled in < 60 % of the rows at a steady interval of >= 1.5 periods is a slower
  stream, interpolated linearly in time; empty cells at random are invalid samples
  separators: , ; or tab (from the header), decimal commas beside ; or tab
output columns: time_s, {id,grf,obs}_{ankle,knee}_nm, obs_disturbance_{ankle,knee}_nm,
  {id,grf,obs}_valid, sample_lost   (torques in N m, M_K > 0 extends the knee)
other inputs: OpenSim .mot/.sto (orthosis.io.opensim), C3D (orthosis.io.c3d), CAN logs
  estimated through the node core (orthosis.io.canlog)
subject: --subject FILE.toml (tables [anthropometry] body_mass_kg/height_m, [body] m1 m2 m3 j1 j2
  l1 l2 d1 d2 g phi1_0_deg phi2_0_deg, [foot] mass_kg ankle_height_m toe_m heel_m com_m,
  [estimator] seat seat_clearance_m grf_shear grf_inertia seat_calibration calibration_samples,
  [svf] cutoff_hz, [observer] process_noise measurement_noise), or --body-mass/--height through
  Winter's segment tables (Biomechanics and Motor Control of Human Movement, 4th ed., 2009,
  Table 4.1 and Fig. 4.1); without either, the paper's 100 kg subject (Table 1 "Ref.").
"""


#: The inputs read as CAN logs (python-can's formats), through the node core.
CAN_LOG_SUFFIXES = (".blf", ".asc", ".log")

#: The subject file's tables that ``--set`` may change (``[calibration]`` is provenance).
SETTABLE = ("anthropometry", "body", "foot", "estimator", "svf", "observer")


def check_setting(key: str, value: Any) -> tuple[str, str, Any]:
    """Check one ``--set section.name=value`` against the subject schema; return it typed.

    The names are the subject file's (:mod:`orthosis.sim.subject`); each value's type is checked
    as ``simulate --set`` checks it (the scenario defaults of :mod:`orthosis.sim.scenarios`, read
    from the core; body and anthropometric parameters are numbers), its range where the core
    builds the configuration.

    Parameters
    ----------
    key : str
        ``section.name``.
    value : object
        The parsed value (:func:`orthosis.sim.scenarios.parse_override`).

    Returns
    -------
    section, name, value : str, str, object
        The setting and its checked value (an integer number as a float).
    """
    from orthosis.sim import subject as subject_module

    sections = subject_module._SECTIONS
    section, _, name = key.partition(".")
    if section not in SETTABLE or name not in sections[section]:
        known = ", ".join(f"{s}.{k}" for s in SETTABLE for k in sections[s])
        raise UsageError(f"--set: unknown estimator setting {key!r} (known: {known})")
    return section, name, subject_module.typed_value(section, name, value, key)


def _spec(args: argparse.Namespace) -> Any:
    import dataclasses

    from orthosis.sim.scenarios import parse_override
    from orthosis.sim.subject import SubjectSpec, load_subject

    spec = load_subject(args.subject) if args.subject is not None else SubjectSpec()
    if (args.body_mass_kg is None) != (args.height_m is None):
        raise UsageError("give --body-mass and --height together")
    if args.body_mass_kg is not None:
        spec = dataclasses.replace(spec, body_mass_kg=args.body_mass_kg, height_m=args.height_m)
    if args.seat_calibration:
        spec = dataclasses.replace(spec, estimator={**spec.estimator, "seat_calibration": True})
    for text in args.overrides:
        section, name, value = check_setting(*parse_override(text))
        if section == "anthropometry":
            spec = dataclasses.replace(spec, **{name: value})
        elif section in ("body", "foot"):
            merged = {**getattr(spec, section), name: value}
            spec = dataclasses.replace(spec, **{section: merged})  # type: ignore[arg-type]
        else:
            spec = dataclasses.replace(spec, estimator={**spec.estimator, name: value})
    return spec


def check_figure(path: Path) -> None:
    """Refuse a ``--figure`` whose suffix names no format matplotlib writes (before any work)."""
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = FigureCanvasBase.get_supported_filetypes()
    ext = path.suffix.lower().lstrip(".")
    if ext not in kinds:
        what = f"the format {path.suffix!r}" if ext else "no format suffix"
        raise UsageError(
            f"--figure {path}: {what} is not one matplotlib writes; name the file with one of "
            + ", ".join(f".{k}" for k in sorted(kinds))
        )


def _print_summary(doc: dict[str, Any], stream: TextIO) -> None:
    s = doc
    gaps = (
        f"{s['lost_samples']} lost samples in {s['gaps']} gaps (the longest "
        f"{s['largest_gap_samples']})"
        if s["gaps"]
        else "no lost samples"
    )
    if "frames_rejected" in s:  # a CAN log: what the node core saw, frame by frame
        rejected = s["frames_rejected"]
        why = ", ".join(f"{k} {n}" for k, n in rejected.items())
        gaps = (
            f"{s['samples_reading_lost']} samples lost a reading, {sum(rejected.values())} "
            f"frames rejected{f' ({why})' if why else ''}"
        )
        if s["lost_samples"]:
            gaps += f", {s['lost_samples']} cycles without a frame"
    stream.write(
        f"estimate: {s['input']}: {s['rows']} rows, {s['samples']} samples at "
        f"{s['rate_hz']:.6g} Hz, {gaps}\n"
    )
    for name, hz in s.get("resampled_columns_hz", {}).items():
        stream.write(f"  {name}: a slower stream at {hz:.4g} Hz, interpolated linearly\n")
    stream.write(
        f"  GRF {'with' if s['shear'] else 'without'} shear, seat calibration "
        f"{'on' if s['seat_calibration'] else 'off'}, SVF cutoff {s['cutoff_hz']:g} Hz\n"
    )
    v = s["valid_fraction"]
    stream.write("  valid: " + ", ".join(f"{k} {100 * f:.1f} %" for k, f in v.items()) + "\n")
    p = s["peak_knee_nm"]
    stream.write(
        "  peak |knee torque| while valid: "
        + ", ".join(f"{k} {x:.2f}" for k, x in p.items())
        + " N m\n"
    )
    if s.get("metrics"):
        from orthosis.metrics import METRIC_NAMES

        stream.write("  against reference_knee_nm:\n")
        stream.write("  " + f"{'est.':<6}" + "".join(f"{m:>18}" for m in METRIC_NAMES) + "\n")
        for est, m in s["metrics"].items():
            cells = "".join(
                f"{m[k]:>18.4f}" if math.isfinite(m[k]) else f"{'-':>18}" for k in METRIC_NAMES
            )
            stream.write(f"  {est:<6}{cells}\n")
        for note in s.get("metric_notes", []):
            stream.write(f"  note: {note}\n")
    if s.get("out"):
        stream.write(f"  wrote {s['out'] if s['out'] != '-' else 'the estimates to stdout'}\n")
    if s.get("figure"):
        stream.write(f"  figure: {s['figure']}\n")


def run(args: argparse.Namespace) -> int:
    """Run ``orthosis estimate`` (:attr:`Command.run`); returns the exit status."""
    import dataclasses
    import json

    from orthosis.io.stream import StreamOptions, parse_columns

    spec = _spec(args)
    body, foot = spec.body_and_foot()

    def config_for(dt_s: float, has_shear: bool, cutoff_hz: float | None) -> Any:
        s = spec
        if cutoff_hz is not None:
            s = dataclasses.replace(s, estimator={**s.estimator, "cutoff_hz": cutoff_hz})
        from orthosis.io.estimate import check_cutoff

        check_cutoff(float(s.estimator.get("cutoff_hz", 40.0)), dt_s, args.input)
        return s.config(dt_s, has_shear)

    if args.cutoff_hz is not None and not (math.isfinite(args.cutoff_hz) and args.cutoff_hz > 0):
        raise UsageError(f"--cutoff-hz must be a positive frequency, got {args.cutoff_hz}")
    if args.start is not None and args.end is not None and args.end <= args.start:
        raise UsageError(f"--end {args.end} must be after --start {args.start}")
    if args.figure is not None:
        check_figure(args.figure)
    out = args.out
    if out is not None:
        from orthosis.io.output import check_out

        check_out(out, args.input)
    can_log = args.input.suffix.lower() in CAN_LOG_SUFFIXES
    if can_log:
        for flag, value in (("--sample-rate-hz", args.sample_rate_hz), ("--columns", args.columns)):
            if value is not None:
                raise UsageError(
                    f"{flag} does not apply to a CAN log ({args.input}): its frames are decoded "
                    "with the DBC, at the node's rate (its configuration)"
                )
    figure: dict[str, str] = {}

    def finish(result: Any) -> None:
        """Draw the figure before the output is renamed into place (a failure leaves none)."""
        if args.figure is not None:
            from orthosis.plots import save_recording_figure

            figure["figure"] = str(save_recording_figure(result.figure, args.figure))

    if can_log:
        from orthosis.io.canlog import estimate_can_log

        result = estimate_can_log(
            args.input,
            out,
            config_for=config_for,
            cutoff_hz=args.cutoff_hz,
            start_s=args.start,
            end_s=args.end,
            finish=finish,
        )
    else:
        from orthosis.io.estimate import estimate_file, reuse_freed_memory

        reuse_freed_memory()
        leg_weight = (body.m1 + body.m2 + body.m3 + foot.mass) * body.g
        options = StreamOptions(
            sample_rate_hz=args.sample_rate_hz,
            columns=parse_columns(args.columns),
            start_s=args.start,
            end_s=args.end,
            toe_m=foot.toe,
            heel_m=foot.heel,
            leg_weight_n=leg_weight,
        )
        result = estimate_file(
            args.input,
            out,
            config_for=config_for,
            options=options,
            cutoff_hz=args.cutoff_hz,
            sto=out is not None and str(out).lower().endswith((".sto", ".mot")),
            finish=finish,
        )
    doc = dict(result.summary)
    if result.metrics is not None:
        doc["metrics"] = result.metrics
        doc["metric_notes"] = result.metric_notes
    doc.update(figure)
    stream = sys.stderr if out == "-" else sys.stdout
    if args.json:
        stream.write(json.dumps(_json_ready(doc), indent=2) + "\n")
    else:
        _print_summary(doc, stream)
    return 0


def _json_ready(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_ready(v) for k, v in x.items()}
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


COMMAND = Command(
    name="estimate",
    help="run the estimators over a recording (CSV, .mot/.sto, C3D, CAN log)",
    description="Estimate knee and ankle torques (ID, GRF, OBS) from recorded encoder and "
    "insole signals; writes a CSV of the estimates.",
    configure=configure,
    run=run,
    epilog=EPILOG,
)
