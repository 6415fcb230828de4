"""``orthosis estimate``: the three estimators over a recorded CSV file.

Reads encoder and insole signals (columns in :mod:`orthosis.recording`) and writes the estimates
as CSV.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from orthosis.cli.app import Command, UsageError


def configure(p: argparse.ArgumentParser) -> None:
    """Add the ``estimate`` arguments to a parser.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    """
    p.add_argument(
        "input",
        type=Path,
        metavar="INPUT.csv",
        help="recorded encoder and insole signals (columns: see `orthosis.recording`)",
    )
    p.add_argument("--out", type=Path, required=True, metavar="OUT.csv", help="estimates CSV")
    p.add_argument(
        "--sample-rate-hz",
        type=float,
        default=None,
        metavar="HZ",
        help="sample rate; required if the input has no time_s column",
    )
    p.add_argument(
        "--subject",
        type=Path,
        default=None,
        metavar="SUBJECT.toml",
        help="subject and estimator parameters (see orthosis.sim.subject)",
    )
    p.add_argument(
        "--body-mass",
        "--body-mass-kg",
        dest="body_mass_kg",
        type=float,
        default=None,
        metavar="KG",
        help="body mass: segment parameters from Winter's tables",
    )
    p.add_argument(
        "--height",
        "--height-m",
        dest="height_m",
        type=float,
        default=None,
        metavar="M",
        help="body height (with --body-mass)",
    )
    p.add_argument(
        "--seat-calibration",
        action="store_true",
        help="build the seat model from the seated pose measured at start-up",
    )


EPILOG = """\
input columns (header row; one row per sample at a fixed rate):
  time_s                          s    optional; uniform; gives the rate if present
  ankle_angle_rad | _deg          rad  shank angle phi1 from the horizontal (90 deg upright)
  knee_flexion_rad | _deg         rad  knee flexion phi1 - phi2 (0 straight, about 95 deg seated)
  toe_normal_n, heel_normal_n     N    insole normal forces, signed
  toe_shear_n, heel_shear_n       N    optional insole shear forces (GRF without shear if absent)
  ankle_valid, knee_valid,        0/1  optional validity flags; an empty or NaN cell also marks
  insole_valid                         that input invalid on its row
  other columns are ignored
output columns: time_s, {id,grf,obs}_{ankle,knee}_nm, obs_disturbance_{ankle,knee}_nm,
  {id,grf,obs}_valid   (torques in N m, M_K > 0 extends the knee)
subject: --subject FILE.toml (tables [anthropometry] body_mass_kg/height_m, [body] m1 m2 m3 j1 j2
  l1 l2 d1 d2 g phi1_0_deg phi2_0_deg, [foot] mass_kg ankle_height_m toe_m heel_m com_m,
  [estimator] seat seat_clearance_m grf_shear grf_inertia seat_calibration calibration_samples,
  [svf] cutoff_hz, [observer] process_noise measurement_noise), or --body-mass/--height through
  Winter's segment tables (Biomechanics and Motor Control of Human Movement, 4th ed., 2009,
  Table 4.1 and Fig. 4.1); without either, the paper's 100 kg subject (Table 1 "Ref.").
"""


def run(args: argparse.Namespace) -> int:
    """Run ``orthosis estimate``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (see :func:`configure`).

    Returns
    -------
    int
        Exit status.
    """
    import dataclasses

    from orthosis._core import Estimator
    from orthosis.recording import estimate_columns, read_recording, write_csv
    from orthosis.sim.subject import SubjectSpec, load_subject

    spec = load_subject(args.subject) if args.subject is not None else SubjectSpec()
    if (args.body_mass_kg is None) != (args.height_m is None):
        raise UsageError("give --body-mass and --height together")
    if args.body_mass_kg is not None:
        spec = dataclasses.replace(spec, body_mass_kg=args.body_mass_kg, height_m=args.height_m)
    if args.seat_calibration:
        spec = dataclasses.replace(spec, estimator={**spec.estimator, "seat_calibration": True})
    rec = read_recording(args.input, args.sample_rate_hz)
    config = spec.config(rec.dt_s, rec.has_shear)
    out = Estimator(config).run(rec.samples, rec.valid, t0_us=rec.t0_us)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(args.out, estimate_columns(out))
    sys.stderr.write(
        f"estimated {rec.samples.shape[0]} samples at {1.0 / rec.dt_s:g} Hz "
        f"({'with' if config.grf_shear else 'without'} shear, seat calibration "
        f"{'on' if config.seat_calibration else 'off'}) -> {args.out}\n"
    )
    return 0


COMMAND = Command(
    name="estimate",
    help="run the estimators over a recorded CSV file",
    description="Estimate knee and ankle torques (ID, GRF, OBS) from recorded encoder and "
    "insole signals; writes a CSV of the estimates.",
    configure=configure,
    run=run,
    epilog=EPILOG,
)
