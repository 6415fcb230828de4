"""orthosis: real-time knee-torque estimation for active knee orthoses.

The leg model and the three estimators of Hollstein et al. (ID: inverse dynamics after a
state-variable filter; GRF: statics from insole forces; OBS: an extended Kalman filter that
estimates and removes the GRF error) live in the Rust core; this package is their Python front.

Units are SI, angles in radians. ``q = [phi1, phi2]`` are the absolute shank and thigh angles
from the horizontal; torques ``u = [M_A, M_K]`` in N m with ``M_K > 0`` extending the knee.

Examples
--------
>>> import orthosis
>>> model = orthosis.Model(orthosis.BodyParams.reference())
>>> est = orthosis.Estimator(orthosis.EstimatorConfig())
"""

from __future__ import annotations

from orthosis._core import (
    BodyParams,
    CycleResult,
    Estimates,
    Estimator,
    EstimatorConfig,
    FootParams,
    Grf,
    Model,
    NodeConfig,
    NodeCore,
    Svf,
    __version__,
)
from orthosis.errors import (
    ConfigError,
    FrameError,
    LogError,
    NumericalError,
    OrthosisError,
    ParameterError,
    PlausibilityError,
    SampleTimeError,
    ShapeError,
)

__all__ = [
    "BodyParams",
    "ConfigError",
    "CycleResult",
    "Estimates",
    "Estimator",
    "EstimatorConfig",
    "FootParams",
    "FrameError",
    "Grf",
    "LogError",
    "Model",
    "NodeConfig",
    "NodeCore",
    "NumericalError",
    "OrthosisError",
    "ParameterError",
    "PlausibilityError",
    "SampleTimeError",
    "ShapeError",
    "Svf",
    "__version__",
]
