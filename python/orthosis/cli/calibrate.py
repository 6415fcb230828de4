"""``orthosis calibrate``: identify the wearer's model from calibration recordings.

``orthosis calibrate RECORDING... --out SUBJECT.toml [--prior SUBJECT.toml | --body-mass KG
--height M] [--sample-rate-hz HZ] [--no-cop-offset] [--assumed-seat] [--accept-prior] [--json]``

Reads one or more calibration recordings (the CSV format of :mod:`orthosis.recording`, made as
docs/calibration.md describes: the orthosis in zero-torque mode, seated at rest, the thigh-leading
sit-to-stand, standing at rest), identifies the base parameters, the lengths, a CoP offset per
recording and the seat law from all of them together (:mod:`orthosis.calibration`), prints the
values, the identifiability report and a warning where a direction is not excited, runs the bias
check when there are two or more recordings (each identified alone against the first), and writes
the subject file with its provenance (the recordings' SHA-256, the date, the version), which
``orthosis estimate --subject``, ``simulate --subject``, ``node --subject`` and ``python -m hil run
--subject`` read.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import orthosis.cli.app as app
from orthosis.cli.app import Command, UsageError


def configure(p: argparse.ArgumentParser) -> None:
    """Add the ``calibrate`` arguments to the subcommand's parser (:attr:`Command.configure`)."""
    p.add_argument(
        "recordings",
        type=Path,
        nargs="+",
        metavar="RECORDING.csv",
        help="calibration recordings of one wearer (columns: see `orthosis.recording`)",
    )
    app.add_path(p, "--out", required=True, metavar="SUBJECT.toml", help="subject file to write")
    app.add_sample_rate(p, "sample rate; required if a recording has no time_s column")
    app.add_path(
        p,
        "--prior",
        metavar="SUBJECT.toml",
        help="the assumed subject (body and foot): the prior, and the insole geometry the "
        "recordings are read with (default: Table 1 Ref., DESIGN.md's foot)",
    )
    app.add_body_mass_height(
        p,
        mass_help="prior from Winter's tables: body mass (with --height)",
        height_help="body height",
    )
    p.add_argument(
        "--no-cop-offset",
        dest="cop_offset",
        action="store_false",
        help="do not estimate a constant CoP offset per recording (an offset then biases the "
        "parameters; the bias check shows it)",
    )
    p.add_argument(
        "--assumed-seat",
        dest="fit_seat",
        action="store_false",
        help="hold the seat at the balanced law of eq. (19) instead of fitting it",
    )
    p.add_argument(
        "--accept-prior",
        action="store_true",
        help="record that the prior may set unexcited directions (the node refuses the file "
        "otherwise)",
    )
    app.add_json(p)


def run(args: argparse.Namespace) -> int:
    """Run ``orthosis calibrate`` (:attr:`Command.run`); returns the exit status."""
    import dataclasses

    from orthosis.calibration import (
        CalibrationData,
        Options,
        Prior,
        bias_check,
        format_bias,
        format_identification,
        identifiability,
        identify,
        subject_table,
        write_subject,
    )
    from orthosis.calibration.subject import sha256
    from orthosis.recording import read_recording
    from orthosis.sim.subject import SubjectSpec, load_subject

    if (args.body_mass_kg is None) != (args.height_m is None):
        raise UsageError("give --body-mass and --height together")
    if args.prior is not None and args.body_mass_kg is not None:
        raise UsageError("give --prior or --body-mass/--height, not both")
    spec = load_subject(args.prior) if args.prior is not None else SubjectSpec()
    if args.body_mass_kg is not None:
        spec = dataclasses.replace(spec, body_mass_kg=args.body_mass_kg, height_m=args.height_m)
    body, foot = spec.body_and_foot()
    data = []
    sources: list[dict[str, Any]] = []
    for path in args.recordings:
        rec = read_recording(path, args.sample_rate_hz)
        data.append(
            CalibrationData.from_samples(
                rec.samples,
                rec.dt_s,
                valid=rec.valid,
                has_shear=rec.has_shear,
                foot=foot,
                name=path.name,
            )
        )
        sources.append(
            {
                "file": str(path),
                "sha256": sha256(path),
                "samples": int(rec.samples.shape[0]),
                "rate_hz": 1.0 / rec.dt_s,
                "shear": bool(rec.has_shear),
            }
        )
    if len({d.has_shear for d in data}) > 1:
        raise UsageError("the recordings must all have shear columns, or none")
    prior = Prior(body=body)
    options = Options(estimate_cop_offset=args.cop_offset, fit_seat=args.fit_seat)
    ident = identify(data, prior, options)
    report = identifiability(ident)
    alone = [identify(d, prior, options) for d in data] if len(data) > 1 else []
    checks = [bias_check(alone[0], other) for other in alone[1:]]
    bias = next((c for c in checks if not c.consistent), checks[0] if checks else None)
    if ident.physical:
        tables = subject_table(ident, report, sources, bias=bias, prior_accepted=args.accept_prior)
        write_subject(args.out, tables)
    if args.json:
        doc = {
            "identification": ident.to_dict(),
            "identifiability": report.to_dict(),
            "bias_checks": [c.to_dict() for c in checks],
            "subject": str(args.out),
        }
        sys.stdout.write(json.dumps(doc, indent=2, default=float) + "\n")
    else:
        sys.stdout.write(format_identification(ident, report))
        for c in checks:
            sys.stdout.write(format_bias(c))
        if report.unexcited and not args.accept_prior:
            sys.stdout.write(
                "warning: the node refuses this subject file until the prior is accepted "
                "(--accept-prior) or the wearer is calibrated with the thigh-leading motion\n"
            )
        if ident.physical:
            sys.stdout.write(f"wrote {args.out}\n")
    if not ident.physical:
        raise UsageError(f"no subject file written: {ident.problem}")
    return 0


COMMAND = Command(
    name="calibrate",
    help="identify the wearer's model from calibration recordings; write a subject file",
    description="Identify the base parameters, lengths, CoP offset and seat law from calibration "
    "sit-to-stand recordings (docs/calibration.md); print them with the identifiability report "
    "and the bias check; write SUBJECT.toml with its provenance.",
    configure=configure,
    run=run,
)
