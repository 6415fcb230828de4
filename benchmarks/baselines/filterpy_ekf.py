"""Baseline: the OBS estimator's EKF step on filterpy's ``ExtendedKalmanFilter``.

filterpy's EKF predicts the state linearly (``x = F x``); a nonlinear model overrides
``predict_x``, which is how the filterpy documentation and book handle it. Each step sets
``F = I + A dt`` from the analytic Jacobian at the previous posterior, ``predict`` propagates the
state by RK4 (``u~`` linear over the step) and the covariance by ``F P F^T + Q``, and ``update``
applies the Joseph form with both encoder rows. Not used by the product.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from baselines.leg_model import Array, LegModel
from baselines.numpy_ekf import (
    PAPER_MEASUREMENT_NOISE,
    PAPER_PROCESS_NOISE,
    H,
    discrete_noise,
)


def _h_jacobian(x: Array) -> Array:
    """Measurement Jacobian ``H = [I 0]`` (the encoders give ``q``)."""
    return H


def _hx(x: Array) -> Array:
    """Measurement function ``h(x) = q``, shape (2, 1) like filterpy's state."""
    return np.asarray(x[0:2], dtype=np.float64)


class _LegEkf(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF with the leg model's RK4 as the state prediction."""

    def __init__(self, model: LegModel, dt: float) -> None:
        super().__init__(dim_x=6, dim_z=2)
        self.model = model
        self.dt = dt
        self.u_prev = np.zeros(2)

    def predict_x(self, u: Array = 0) -> None:
        x = self.model.rk4(self.x[:, 0], self.u_prev, u, self.dt)
        self.x = x.reshape(6, 1)


class FilterpyEkf:
    """The EKF of the OBS estimator on ``filterpy.kalman.ExtendedKalmanFilter``.

    The parameters (``model``, ``dt``, ``process_noise``, ``measurement_noise``,
    ``initial_covariance``) are those of :class:`baselines.numpy_ekf.NumpyEkf`.
    """

    def __init__(
        self,
        model: LegModel,
        dt: float = 1e-3,
        process_noise: tuple[float, ...] = PAPER_PROCESS_NOISE,
        measurement_noise: tuple[float, ...] = PAPER_MEASUREMENT_NOISE,
        initial_covariance: Array | None = None,
    ) -> None:
        self.ekf = _LegEkf(model, dt)
        self.ekf.Q, self.ekf.R, self.p0 = discrete_noise(
            model, dt, process_noise, measurement_noise, initial_covariance
        )
        self.ekf.P = self.p0.copy()

    @property
    def x(self) -> Array:
        """The state estimate, shape (6,)."""
        return np.asarray(self.ekf.x[:, 0], dtype=np.float64)

    @property
    def p(self) -> Array:
        """The covariance, shape (6, 6)."""
        return np.asarray(self.ekf.P, dtype=np.float64)

    def start(self, ankle_angle: float, knee_flexion: float, u_tilde: Array) -> None:
        """Start at ``x0 = [q, 0, 0, 0, 0]`` with ``P0`` (arguments as :meth:`NumpyEkf.start`)."""
        x0 = [ankle_angle, ankle_angle - knee_flexion, 0.0, 0.0, 0.0, 0.0]
        self.ekf.x = np.array(x0).reshape(6, 1)
        self.ekf.P = self.p0.copy()
        self.ekf.u_prev = np.asarray(u_tilde, dtype=np.float64)

    def step(self, u_tilde: Array, ankle_angle: float, knee_flexion: float) -> Array:
        """One predict-update cycle (as :meth:`NumpyEkf.step`); returns ``u^ = u~ - z^``, N m."""
        ekf = self.ekf
        u1 = np.asarray(u_tilde, dtype=np.float64)
        ekf.F = np.eye(6) + ekf.model.jacobian(ekf.x[:, 0], ekf.u_prev) * ekf.dt
        ekf.predict(u=u1)
        z = np.array([[ankle_angle], [ankle_angle - knee_flexion]])
        ekf.update(z, _h_jacobian, _hx)
        ekf.P = 0.5 * (ekf.P + ekf.P.T)
        ekf.u_prev = u1
        return np.asarray(u1 - ekf.x[4:6, 0], dtype=np.float64)
