"""Subject calibration: identify the wearer's model from a calibration sit-to-stand.

The estimators' weak point is model mismatch: with Table 1's "Mod." parameters (about +-20 %)
against the wearer's, the OBS knee torque is off by up to 48.7 N m in ``mismatch``. This package
identifies, from one separate calibration recording of the same wearer (same sensors, the orthosis
in zero-torque mode; docs/calibration.md), the model the estimators need: the base inertial
parameters, the segment lengths, a constant centre-of-pressure offset and the seat law, with a
physical prior for the directions the recording does not excite, and says what was identifiable.

>>> from orthosis.calibration import CalibrationData, identify, identifiability
>>> data = CalibrationData.from_samples(samples, dt_s=0.001, has_shear=False)  # doctest: +SKIP
>>> ident = identify(data)                                                     # doctest: +SKIP
>>> identifiability(ident).unexcited                                           # doctest: +SKIP
>>> config = ident.estimator_config(has_shear=False)                          # doctest: +SKIP

The regressor comes from the core (:meth:`orthosis.Model.regressor`, checked against the inverse
dynamics to 1e-9), so the physics stays in Rust once. Modules: :mod:`~orthosis.calibration.data`
(a recording made ready), :mod:`~orthosis.calibration.identify` (the fit),
:mod:`~orthosis.calibration.report` (identifiability, bias check, the printed report),
:mod:`~orthosis.calibration.subject` (subject files with provenance, the node's check),
:mod:`~orthosis.calibration.simulated` (calibration recordings in the simulator).
"""

from __future__ import annotations

from orthosis.calibration.data import CalibrationData, Smoothing
from orthosis.calibration.identify import (
    BASE_PARAMETER_NAMES,
    IDENTIFIED_BASE,
    Identification,
    Options,
    Prior,
    base_parameters,
    identify,
)
from orthosis.calibration.report import (
    BiasCheck,
    Identifiability,
    bias_check,
    format_bias,
    format_identification,
    identifiability,
)
from orthosis.calibration.subject import (
    SubjectError,
    check_subject,
    subject_config,
    subject_table,
    write_subject,
)

__all__ = [
    "BASE_PARAMETER_NAMES",
    "IDENTIFIED_BASE",
    "BiasCheck",
    "CalibrationData",
    "Identifiability",
    "Identification",
    "Options",
    "Prior",
    "Smoothing",
    "SubjectError",
    "base_parameters",
    "bias_check",
    "check_subject",
    "format_bias",
    "format_identification",
    "identifiability",
    "identify",
    "subject_config",
    "subject_table",
    "write_subject",
]
