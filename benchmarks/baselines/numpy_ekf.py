"""Baseline: the OBS estimator's EKF step in plain numpy (not used by the product).

The filter of DESIGN.md section 5 as a numpy user writes it: RK4 over the step with ``u~``
linear between the samples, ``Phi = I + A dt`` at the previous posterior, ``P = Phi P Phi^T +
Q dt``, then one Joseph-form update with both encoder rows (``H = [I 0]``, ``R = S / dt``,
``K = P H^T (H P H^T + R)^-1``) and a symmetrization. The estimate is ``u^ = u~ - z^`` (29).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from baselines.leg_model import Array, LegModel

#: The paper's continuous densities (section 5.1, erratum 6): Q (state units^2 / s) and S (rad^2 s).
PAPER_PROCESS_NOISE = (1.0, 1.0, 1.0, 1.0, 1e13, 1e13)
PAPER_MEASUREMENT_NOISE = (1e2, 1e2)

#: Measurement Jacobian: the encoders give ``q = [phi1, phi2]``.
H = np.hstack((np.eye(2), np.zeros((2, 4))))


def steady_state_covariance(
    model: LegModel, q_d: Array, r_d: Array, dt: float
) -> NDArray[np.float64]:
    """Posterior steady-state covariance at the seated pose, at rest, from the DARE.

    The core iterates the Riccati recursion at construction; a Python user calls
    :func:`scipy.linalg.solve_discrete_are` for the prior ``X`` and takes the posterior
    ``X - X H^T (H X H^T + R)^-1 H X``.

    Parameters
    ----------
    model : LegModel
        The model (its seated pose is the linearization point).
    q_d : ndarray, shape (6, 6)
        Discrete process noise ``Q dt``.
    r_d : ndarray, shape (2, 2)
        Discrete measurement noise ``S / dt`` in rad^2.
    dt : float
        Step in s.

    Returns
    -------
    ndarray, shape (6, 6)
        The posterior covariance.
    """
    x = np.array([model.phi1_0, model.phi2_0, 0.0, 0.0, 0.0, 0.0])
    phi = np.eye(6) + model.jacobian(x, np.zeros(2)) * dt
    prior = scipy.linalg.solve_discrete_are(phi.T, H.T, q_d, r_d)
    s = H @ prior @ H.T + r_d
    post = prior - prior @ H.T @ np.linalg.solve(s, H @ prior)
    return np.asarray(0.5 * (post + post.T), dtype=np.float64)


def discrete_noise(
    model: LegModel,
    dt: float,
    process_noise: tuple[float, ...],
    measurement_noise: tuple[float, ...],
    initial_covariance: Array | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Discretize the noise densities and choose ``P0`` for both baselines (constructor args).

    ``P0`` is ``initial_covariance`` or, by default, :func:`steady_state_covariance`.
    """
    q_d = np.diag(process_noise) * dt
    r_d = np.diag(measurement_noise) / dt
    p0 = (
        steady_state_covariance(model, q_d, r_d, dt)
        if initial_covariance is None
        else np.array(initial_covariance, dtype=np.float64)
    )
    return q_d, r_d, p0


class NumpyEkf:
    """The EKF of the OBS estimator in plain numpy.

    Parameters
    ----------
    model : LegModel
        The estimator's own model.
    dt : float
        Fixed step in s.
    process_noise : sequence of float
        Continuous ``Q`` (diagonal).
    measurement_noise : sequence of float
        Continuous ``S`` (diagonal) of ``[phi1, phi2]`` in rad^2 s.
    initial_covariance : ndarray, shape (6, 6), optional
        ``P0``; the DARE's steady state at the seated pose by default.
    """

    def __init__(
        self,
        model: LegModel,
        dt: float = 1e-3,
        process_noise: tuple[float, ...] = PAPER_PROCESS_NOISE,
        measurement_noise: tuple[float, ...] = PAPER_MEASUREMENT_NOISE,
        initial_covariance: Array | None = None,
    ) -> None:
        self.model = model
        self.dt = dt
        self.q_d, self.r_d, self.p0 = discrete_noise(
            model, dt, process_noise, measurement_noise, initial_covariance
        )
        self.x = np.zeros(6)
        self.p = self.p0.copy()
        self.u_prev = np.zeros(2)

    def start(self, ankle_angle: float, knee_flexion: float, u_tilde: Array) -> None:
        """Start at ``x0 = [q, 0, 0, 0, 0]`` with ``P0`` on the first sample.

        Parameters
        ----------
        ankle_angle, knee_flexion : float
            The first encoder readings in rad.
        u_tilde : ndarray, shape (2,)
            The first GRF torques in N m.
        """
        self.x = np.array([ankle_angle, ankle_angle - knee_flexion, 0.0, 0.0, 0.0, 0.0])
        self.p = self.p0.copy()
        self.u_prev = np.asarray(u_tilde, dtype=np.float64)

    def step(self, u_tilde: Array, ankle_angle: float, knee_flexion: float) -> Array:
        """One predict-update cycle; returns ``u^ = u~ - z^`` in N m.

        Parameters
        ----------
        u_tilde : ndarray, shape (2,)
            This sample's GRF torques in N m.
        ankle_angle, knee_flexion : float
            This sample's encoder readings in rad.

        Returns
        -------
        ndarray, shape (2,)
            The torque estimate ``[M_A, M_K]`` in N m.
        """
        u1 = np.asarray(u_tilde, dtype=np.float64)
        a = self.model.jacobian(self.x, self.u_prev)
        phi = np.eye(6) + a * self.dt
        x = self.model.rk4(self.x, self.u_prev, u1, self.dt)
        p = phi @ self.p @ phi.T + self.q_d
        y = np.array([ankle_angle, ankle_angle - knee_flexion])
        s = H @ p @ H.T + self.r_d
        k = p @ H.T @ np.linalg.inv(s)
        x = x + k @ (y - H @ x)
        i_kh = np.eye(6) - k @ H
        p = i_kh @ p @ i_kh.T + k @ self.r_d @ k.T
        self.p = 0.5 * (p + p.T)
        self.x = x
        self.u_prev = u1
        return np.asarray(u1 - x[4:6], dtype=np.float64)
