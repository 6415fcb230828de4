"""Subject files from a calibration: written with their provenance, checked before a node uses them.

:func:`write_subject` writes the existing subject-file format of :mod:`orthosis.sim.subject`
(``[body]``, ``[foot]``, ``[estimator]``), extended by a ``[calibration]`` table: the orthosis
version, the date, every source recording with its SHA-256, the prior, the identified base
parameters and seat, the identifiability report (condition number, unexcited directions), the
bias check, and whether a person accepted the prior's share (``prior_accepted``).

:func:`check_subject` is what ``orthosis node --subject`` applies before it runs; it raises
:class:`SubjectError` with one line saying why for

* values outside human ranges (:data:`RANGES`: masses, lengths, radii of gyration, the seated
  pose, the seat);
* values that contradict each other (the base parameters recorded in ``[calibration]`` against
  those of ``[body]``, the seat's force at the seated pose against the body's weight above the
  knee, a seat that is not active at the seated pose);
* an unexcited direction of the calibration, unless ``prior_accepted`` is true;
* no provenance (no ``[calibration]``, no sources or hashes, no date, no version).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from orthosis._core import BodyParams, EstimatorConfig, FootParams, Model, __version__
from orthosis.calibration.identify import IDENTIFIED_BASE, Identification, base_parameters
from orthosis.calibration.report import BiasCheck, Identifiability
from orthosis.errors import ConfigError, ParameterError
from orthosis.sim.subject import SubjectSpec, load_subject

#: Human ranges of the per-leg model (one leg plus half the body above the hips, as Table 1):
#: ``(low, high)`` in SI units; ``j1_ratio = J1 / (m1 l1^2)`` (about the ankle) and
#: ``j2_ratio = J2 / (m2 l2^2)`` (about the thigh's centre of mass) are radii of gyration squared
#: (Winter 2009: 0.41 and 0.10; Table 1: 0.37 and 0.21).
RANGES: dict[str, tuple[float, float]] = {
    "m1": (1.0, 12.0),
    "m2": (3.0, 30.0),
    "m3": (8.0, 120.0),
    "total_mass": (15.0, 150.0),
    "l1": (0.30, 0.65),
    "l2": (0.30, 0.70),
    "j1_ratio": (0.15, 0.65),
    "j2_ratio": (0.03, 0.40),
    "phi1_0_deg": (80.0, 125.0),
    "phi2_0_deg": (-20.0, 45.0),
    "seat_clearance_m": (0.01, 0.30),
}
#: The seat's vertical force at the seated pose must carry the weight above the knee,
#: ``(m2/2 + m3) g``, to this relative tolerance (the seated knee torque vanishes).
SEAT_BALANCE_TOLERANCE = 0.10
#: The base parameters in ``[calibration]`` must match ``[body]``'s to this relative tolerance.
BASE_TOLERANCE = 1e-6


class SubjectError(ConfigError):
    """A subject file the node must not use; the message is one line saying why."""


def sha256(path: Path) -> str:
    """Return the SHA-256 of the file ``path``: 64 hex digits."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _key(name: str) -> str:
    if name and all(c.isalnum() or c in "_-" for c in name):
        return name
    return _toml(name)


def _toml(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        value = float(value)
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        if math.isnan(value):
            return "nan"
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_key(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    raise ConfigError(f"cannot write {value!r} to a subject file")


def subject_table(
    ident: Identification,
    report: Identifiability,
    sources: Sequence[Mapping[str, Any]],
    *,
    bias: BiasCheck | None = None,
    prior_accepted: bool = False,
    date: str | None = None,
) -> dict[str, dict[str, Any]]:
    """Build the subject file's tables for an identification.

    Parameters
    ----------
    ident : Identification
        The identified model.
    report : Identifiability
        Its identifiability report.
    sources : sequence of mapping
        One entry per recording: ``file``, ``sha256`` and anything else to record (``samples``,
        ``rate_hz``, ``scenario``, ``seed``).
    bias : BiasCheck, optional
        The bias check of two of the recordings.
    prior_accepted : bool
        A person accepted that the prior sets the unexcited directions.
    date : str, optional
        ISO 8601 date and time (default: now, UTC).

    Returns
    -------
    dict
        ``{"body": ..., "foot": ..., "estimator": ..., "calibration": ...}``.
    """
    b = ident.physical_body()
    foot = ident.data[0].foot
    when = date or dt.datetime.now(dt.UTC).replace(microsecond=0).isoformat()
    calibration: dict[str, Any] = {
        "orthosis_version": __version__,
        "date": when,
        "sources": [dict(s) for s in sources],
        "method": (
            "orthosis.calibration: variable projection on the core's regressor, smoothing "
            f"{ident.data[0].smoothing.cutoff_hz:g} Hz, CoP offset "
            f"{'estimated' if ident.options.estimate_cop_offset else 'not estimated'}, seat "
            f"{'fitted' if ident.options.fit_seat else 'balanced law'}"
        ),
        "prior": {
            **{k: ident.prior_values[k] for k in ("m1", "m2", "m3", "j1", "j2", "l1", "l2")},
            "mass_rel": ident.prior.mass_rel,
            "inertia_rel": ident.prior.inertia_rel,
            "length_rel": ident.prior.length_rel,
        },
        "base_parameters": {k: ident.base_parameters[k] for k in IDENTIFIED_BASE},
        "lengths_m": {"l1": ident.values["l1"], "l2": ident.values["l2"]},
        "seat_law": list(ident.seat_law),
        "cop_offsets_m": list(ident.cop_offsets_m),
        "residual_rms": dict(ident.residual_rms),
        "condition_number": report.condition_number,
        "unexcited": [d.describe() for d in report.unexcited],
        "prior_accepted": bool(prior_accepted),
        "std_rel": dict(report.std_rel),
        "notes": list(ident.notes),
    }
    if bias is not None:
        calibration["bias_check"] = {
            "recordings": list(bias.recordings),
            "consistent": bias.consistent,
            "flagged": list(bias.flagged),
        }
    return {
        "body": {
            "m1": b.m1,
            "m2": b.m2,
            "m3": b.m3,
            "j1": b.j1,
            "j2": b.j2,
            "l1": b.l1,
            "l2": b.l2,
            "d1": b.d1,
            "d2": b.d2,
            "g": b.g,
            "phi1_0_deg": math.degrees(b.phi1_0),
            "phi2_0_deg": math.degrees(b.phi2_0),
        },
        "foot": {
            "mass_kg": foot.mass,
            "ankle_height_m": foot.ankle_height,
            "toe_m": foot.toe,
            "heel_m": foot.heel,
            "com_m": foot.com,
        },
        "estimator": {
            "seat": "fitted",
            "seat_law": list(ident.seat_law),
            "grf_shear": ident.has_shear,
            "model_shear": True,
            "seat_calibration": False,
        },
        "calibration": calibration,
    }


def dumps_subject(tables: Mapping[str, Mapping[str, Any]]) -> str:
    """Write subject tables as TOML text (tables of scalars, lists and inline tables).

    Parameters
    ----------
    tables : mapping
        As :func:`subject_table` returns.

    Returns
    -------
    str
        TOML that :func:`orthosis.sim.subject.load_subject` reads.
    """
    out = [
        "# Subject file written by `orthosis calibrate` (orthosis.calibration); format:",
        "# orthosis.sim.subject. [calibration] is the provenance the node checks.",
    ]
    for name, table in tables.items():
        out.append(f"\n[{name}]")
        out += [f"{k} = {_toml(v)}" for k, v in table.items()]
    return "\n".join(out) + "\n"


def write_subject(path: Path, tables: Mapping[str, Mapping[str, Any]]) -> Path:
    """Write a subject file (to a temporary file renamed on success).

    Parameters
    ----------
    path : pathlib.Path
        Destination.
    tables : mapping
        As :func:`subject_table` returns.

    Returns
    -------
    pathlib.Path
        `path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dumps_subject(tables))
    tmp.replace(path)
    return path


def _in_range(name: str, value: float, where: str) -> None:
    low, high = RANGES[name]
    if not (math.isfinite(value) and low <= value <= high):
        raise SubjectError(
            f"{where}: {name} = {value:.4g} is outside the human range [{low:g}, {high:g}]"
        )


def check_subject(path: Path) -> SubjectSpec:
    """Check a subject file before a node uses it; raise :class:`SubjectError` if it must not.

    Parameters
    ----------
    path : pathlib.Path
        The subject file.

    Returns
    -------
    SubjectSpec
        The checked subject.
    """
    where = str(path)
    try:
        spec = load_subject(Path(path))
    except ConfigError as exc:
        raise SubjectError(str(exc)) from exc
    cal = spec.calibration
    if cal is None:
        raise SubjectError(
            f"{where}: no provenance: no [calibration] table (write it with `orthosis calibrate`)"
        )
    for key in ("orthosis_version", "date", "sources"):
        if not cal.get(key):
            raise SubjectError(f"{where}: no provenance: [calibration] has no {key}")
    sources = cal["sources"]
    if not isinstance(sources, list) or not all(
        isinstance(s, Mapping) and isinstance(s.get("sha256"), str) and len(s["sha256"]) == 64
        for s in sources
    ):
        raise SubjectError(f"{where}: no provenance: every source needs a file and its sha256")
    try:
        dt.datetime.fromisoformat(str(cal["date"]))
    except ValueError:
        bad = cal["date"]
        raise SubjectError(f"{where}: no provenance: date {bad!r} is not ISO 8601") from None
    try:
        body, foot = spec.body_and_foot()
        FootParams(
            mass=foot.mass,
            ankle_height=foot.ankle_height,
            toe=foot.toe,
            heel=foot.heel,
            com=foot.com,
        )
    except (ConfigError, ParameterError) as exc:
        raise SubjectError(f"{where}: non-physical values: {exc}") from exc
    _check_body(body, where)
    _check_seat(spec, body, where)
    recorded = cal.get("base_parameters")
    if not isinstance(recorded, Mapping):
        raise SubjectError(f"{where}: no provenance: [calibration] has no base_parameters")
    actual = base_parameters(body)
    for name in IDENTIFIED_BASE:
        value = recorded.get(name)
        if not isinstance(value, int | float) or not math.isclose(
            float(value), actual[name], rel_tol=BASE_TOLERANCE
        ):
            raise SubjectError(
                f"{where}: inconsistent: [calibration] base parameter {name} = {value!r} but "
                f"[body] gives {actual[name]:.6g} (edited after calibration?)"
            )
    unexcited = cal.get("unexcited", [])
    if unexcited and not cal.get("prior_accepted", False):
        raise SubjectError(
            f"{where}: unexcited direction {unexcited[0]}; recalibrate with the thigh-leading "
            "motion or accept the prior (`orthosis calibrate --accept-prior`)"
        )
    bias = cal.get("bias_check")
    if isinstance(bias, Mapping) and not bias.get("consistent", True):
        flagged = bias.get("flagged") or ["the recordings disagree"]
        raise SubjectError(f"{where}: the bias check failed: {flagged[0]}")
    return spec


def _check_body(body: BodyParams, where: str) -> None:
    for name in ("m1", "m2", "m3", "l1", "l2"):
        _in_range(name, getattr(body, name), where)
    _in_range("total_mass", body.m1 + body.m2 + body.m3, where)
    _in_range("j1_ratio", body.j1 / (body.m1 * body.l1**2), where)
    _in_range("j2_ratio", body.j2 / (body.m2 * body.l2**2), where)
    _in_range("phi1_0_deg", math.degrees(body.phi1_0), where)
    _in_range("phi2_0_deg", math.degrees(body.phi2_0), where)
    if body.m1 >= body.m2:
        raise SubjectError(
            f"{where}: inconsistent: shank mass m1 = {body.m1:.3g} kg is not below the thigh's "
            f"m2 = {body.m2:.3g} kg"
        )


def _check_seat(spec: SubjectSpec, body: BodyParams, where: str) -> None:
    if spec.estimator.get("seat", "balanced") != "fitted":
        return
    law = spec.estimator.get("seat_law")
    if not (isinstance(law, list) and len(law) == 3):
        raise SubjectError(f"{where}: non-physical values: a fitted seat needs seat_law")
    c_v, c_h, h_so = (float(v) for v in law)
    z30 = body.l1 * math.sin(body.phi1_0) + body.l2 * math.sin(body.phi2_0)
    clearance = h_so - z30
    _in_range("seat_clearance_m", clearance, where)
    try:
        Model(body, seat="fitted", seat_law=(c_v, c_h, h_so))
    except (ConfigError, ParameterError) as exc:
        raise SubjectError(f"{where}: non-physical values: {exc}") from exc
    carried = c_v * clearance**2
    weight = (0.5 * body.m2 + body.m3) * body.g
    if abs(carried - weight) > SEAT_BALANCE_TOLERANCE * weight:
        raise SubjectError(
            f"{where}: inconsistent: the seat carries {carried:.0f} N at the seated pose, the "
            f"body above the knee weighs {weight:.0f} N"
        )


def subject_config(
    spec: SubjectSpec | Path, template: EstimatorConfig, *, has_shear: bool = True
) -> EstimatorConfig:
    """Build the estimators' configuration of a subject on a scenario's or a node's settings.

    The subject gives the body, the foot, the seat (its form, clearance and fitted law), the GRF
    options and the model shear; `template` keeps the rest (SVF cut-off, observer noise, dt) unless
    the subject sets them too.

    Parameters
    ----------
    spec : SubjectSpec or pathlib.Path
        The subject (or its file).
    template : EstimatorConfig
        The settings to keep.
    has_shear : bool
        Whether the data to estimate have shear sensing.

    Returns
    -------
    EstimatorConfig
        The combined configuration.
    """
    if not isinstance(spec, SubjectSpec):
        spec = load_subject(Path(spec))
    e = dict(spec.estimator)
    t = template.to_dict()
    for key, mine in (
        ("cutoff_hz", "cutoff_hz"),
        ("process_noise", "process_noise"),
        ("measurement_noise", "measurement_noise"),
    ):
        e.setdefault(mine, t[key])
    e.setdefault("seat", t["seat"])
    e.setdefault("seat_clearance_m", t["seat_clearance"])
    e.setdefault("grf_inertia", t["grf_inertia"])
    e.setdefault("calibration_samples", t["calibration_samples"])
    e.setdefault("seat_calibration", t["seat_calibration"] and e["seat"] != "fitted")
    e.setdefault("model_shear_cutoff_hz", t["model_shear_cutoff_hz"])
    if e["seat"] == "fitted":
        e["seat_calibration"] = False
    merged = SubjectSpec(
        body_mass_kg=spec.body_mass_kg,
        height_m=spec.height_m,
        body=spec.body,
        foot=spec.foot,
        estimator=e,
        calibration=spec.calibration,
        source=spec.source,
    )
    return merged.config(template.dt, has_shear)
