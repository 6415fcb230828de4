"""Subject files for ``orthosis estimate``: who wore the orthosis, and how to estimate.

A subject file is TOML; every table is optional::

    [anthropometry]          # body mass and height -> Winter's segment tables (anthropometry.py)
    body_mass_kg = 80.0
    height_m = 1.80

    [body]                   # explicit values override the tables (SI units, angles in degrees)
    m3 = 30.2
    phi1_0_deg = 100.0       # the seated angles the seat model assumes
    phi2_0_deg = 5.0

    [foot]                   # insole geometry: positions positive toward the toe, m
    toe_m = 0.15
    heel_m = 0.05

    [estimator]
    seat_calibration = true  # build the seat model from the seated pose measured at start-up
    # seat = "fitted"        # a seat law given by its coefficients (orthosis calibrate writes it)
    # seat_law = [62615.4, -1932.5, 0.616]   # c_v (N/m^2), c_h (N/m^2), h_SO (m)
    # model_shear = true     # without shear sensing, the GRF input takes the model's shear

    [svf]
    cutoff_hz = 40.0

    [observer]
    process_noise = [1.0, 1.0, 1.0, 1.0, 1e13, 1e13]
    measurement_noise = [100.0, 100.0]

    [calibration]            # provenance, written by `orthosis calibrate` (calibration/subject.py)
    orthosis_version = "0.1.0"
    date = "2025-01-01T12:00:00+00:00"
    sources = [{file = "sts.csv", sha256 = "...", samples = 4001, rate_hz = 1000.0}]
    ...

Without ``[anthropometry]`` and ``[body]`` the subject is the paper's Table 1 "Ref." (100 kg). A
file written by ``orthosis calibrate`` has ``[body]``, ``[foot]``, ``[estimator]`` and
``[calibration]``; :func:`orthosis.calibration.check_subject` is what the node applies to it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from orthosis._core import BodyParams, EstimatorConfig, FootParams
from orthosis.errors import ConfigError
from orthosis.sim.anthropometry import subject_from_anthropometry
from orthosis.sim.scenarios import (
    BODY_PARAM_KEYS,
    DEFAULTS,
    estimator_arguments,
    foot_arguments,
)

_SECTIONS: dict[str, tuple[str, ...]] = {
    "anthropometry": ("body_mass_kg", "height_m"),
    "body": BODY_PARAM_KEYS,
    "foot": tuple(DEFAULTS["foot"]),
    "estimator": (
        "seat",
        "seat_clearance_m",
        "seat_law",
        "grf_shear",
        "grf_inertia",
        "model_shear",
        "model_shear_cutoff_hz",
        "seat_calibration",
        "calibration_samples",
    ),
    "svf": ("cutoff_hz",),
    "observer": ("process_noise", "measurement_noise"),
    "calibration": (
        "orthosis_version",
        "date",
        "sources",
        "method",
        "prior",
        "base_parameters",
        "lengths_m",
        "seat_law",
        "cop_offsets_m",
        "residual_rms",
        "condition_number",
        "unexcited",
        "prior_accepted",
        "std_rel",
        "bias_check",
        "notes",
    ),
}


@dataclass(frozen=True)
class SubjectSpec:
    """What ``orthosis estimate`` needs besides the recording.

    Attributes
    ----------
    body_mass_kg, height_m : float or None
        Anthropometric inputs, if any.
    body : dict
        Explicit body parameters (``BODY_PARAM_KEYS``).
    foot : dict
        Insole geometry overrides (keys of the scenario ``[foot]`` table).
    estimator : dict
        Estimator options (seat, seat_clearance_m, seat_law, grf_shear, grf_inertia, model_shear,
        model_shear_cutoff_hz, seat_calibration, calibration_samples, cutoff_hz, process_noise,
        measurement_noise).
    calibration : dict or None
        The ``[calibration]`` table (provenance and identifiability) of a file written by
        ``orthosis calibrate``; None for a file without it.
    source : str
        Where the spec was read from ("" when built in code).
    """

    body_mass_kg: float | None = None
    height_m: float | None = None
    body: dict[str, float] = field(default_factory=dict)
    foot: dict[str, float] = field(default_factory=dict)
    estimator: dict[str, Any] = field(default_factory=dict)
    calibration: dict[str, Any] | None = None
    source: str = ""

    def body_and_foot(self) -> tuple[BodyParams, FootParams]:
        """Build the estimators' body and foot parameters."""
        f = {**DEFAULTS["foot"], **self.foot}
        if (self.body_mass_kg is None) != (self.height_m is None):
            raise ConfigError("give both body mass and height, or neither")
        if self.body_mass_kg is not None and self.height_m is not None:
            subj = subject_from_anthropometry(
                self.body_mass_kg,
                self.height_m,
                toe_m=f["toe_m"],
                heel_m=f["heel_m"],
                foot_com_m=f["com_m"],
            )
            body = subj.body
            mass = self.foot.get("mass_kg", subj.foot.mass)
            ankle_height = self.foot.get("ankle_height_m", subj.foot.ankle_height)
        else:
            body = BodyParams.reference()
            mass = f["mass_kg"]
            ankle_height = f["ankle_height_m"]
        changes = {k: v for k, v in self.body.items() if not k.endswith("_deg")}
        for name in ("phi1_0", "phi2_0"):
            if f"{name}_deg" in self.body:
                changes[name] = math.radians(self.body[f"{name}_deg"])
        if changes:
            body = body.replace(**changes)
        foot = FootParams(**{**foot_arguments(f), "mass": mass, "ankle_height": ankle_height})
        return body, foot

    def config(self, dt_s: float, has_shear: bool) -> EstimatorConfig:
        """Build the estimator configuration for a recording.

        Parameters
        ----------
        dt_s : float
            The recording's sample period, s.
        has_shear : bool
            Whether the recording has shear forces (without them the GRF estimator runs without
            shear).

        Returns
        -------
        orthosis.EstimatorConfig
            Configuration of the bundle.
        """
        body, foot = self.body_and_foot()
        e = {**DEFAULTS["estimator"], **DEFAULTS["svf"], **DEFAULTS["observer"], **self.estimator}
        args = estimator_arguments(e, e, e)
        args["grf_shear"] = bool(args["grf_shear"]) and has_shear
        law = e.get("seat_law")
        if law is not None:
            if not (
                isinstance(law, list | tuple)
                and len(law) == 3
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in law)
            ):
                raise ConfigError(
                    f"{self.source or 'subject'}: estimator.seat_law must be "
                    f"[c_v, c_h, h_SO], got {law!r}"
                )
            args["seat_law"] = np.array([float(v) for v in law])
        return EstimatorConfig(body=body, foot=foot, dt=dt_s, **args)


def typed_value(section: str, name: str, value: Any, where: str) -> Any:
    """Check one subject value's type (a file's or a ``--set``'s); return it typed.

    The types are the scenario defaults' (:data:`orthosis.sim.scenarios.DEFAULTS`, read from the
    core), as ``simulate --set`` checks them; anthropometric and body parameters are numbers. The
    ranges are checked where the core builds the configuration.

    Parameters
    ----------
    section, name : str
        The table and key (:data:`_SECTIONS`).
    value : object
        The value as read.
    where : str
        What the message names (``FILE: body.m1``, ``body.m1``).

    Returns
    -------
    object
        The value (an integer number as a float).
    """
    from orthosis.sim.scenarios import DEFAULTS, _check_value

    if section in ("anthropometry", "body"):
        return _check_value(where, value, 0.0)
    if section in DEFAULTS and name in DEFAULTS[section]:
        return _check_value(where, value, DEFAULTS[section][name])
    return value  # estimator.seat_law, [calibration]: checked where they are used


def load_subject(path: Path) -> SubjectSpec:
    """Read a subject file (format in the module docstring).

    Parameters
    ----------
    path : pathlib.Path
        The TOML file.

    Returns
    -------
    SubjectSpec
        The subject.
    """
    try:
        with Path(path).open("rb") as fh:
            table = tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(f"cannot read subject file {path}: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc
    for section, values in table.items():
        if section not in _SECTIONS:
            raise ConfigError(f"{path}: unknown table [{section}] (known: {', '.join(_SECTIONS)})")
        if not isinstance(values, dict):
            raise ConfigError(f"{path}: {section} must be a table")
        for key in values:
            if key not in _SECTIONS[section]:
                raise ConfigError(
                    f"{path}: unknown key {section}.{key} (known: {', '.join(_SECTIONS[section])})"
                )
            if section != "calibration":
                values[key] = typed_value(section, key, values[key], f"{path}: {section}.{key}")
    a = table.get("anthropometry", {})
    estimator = {**table.get("estimator", {}), **table.get("svf", {}), **table.get("observer", {})}
    calibration = table.get("calibration")
    return SubjectSpec(
        body_mass_kg=a.get("body_mass_kg"),
        height_m=a.get("height_m"),
        body=dict(table.get("body", {})),
        foot=dict(table.get("foot", {})),
        estimator=estimator,
        calibration=None if calibration is None else dict(calibration),
        source=str(path),
    )
