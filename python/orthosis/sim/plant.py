"""The plant: the leg model integrated with fixed-step RK4 at 1 kHz (DESIGN.md section 6).

State ``x = [q, qd]``; ``qd' = Model.forward(q, qd, u)`` with the controller evaluated at every RK4
stage (the human controller is continuous, not sampled). At each sample instant ``t_n = n dt`` the
simulated truth is recorded: angles, rates, accelerations, the reference torques (the
controller's output at ``t_n``), the seat forces (16)-(17), the ankle reaction from Newton on the
whole chain, and the ground reaction ``(F_x, F_z, s_CoP)`` of eqs. (24)-(26) solved for the centre
of pressure. Every physical quantity comes from the Rust core.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from orthosis._core import FootParams, Model
from orthosis.errors import ConfigError
from orthosis.sim.controller import ComputedTorqueController

#: A long run's progress callback: ``progress(done, total)`` (samples, for the plant and the
#: sensors; cycles for the rig; draws for a Monte Carlo study).
Progress = Callable[[int, int], None]
#: The simulator and the rig call their progress callback every this many samples (and at the
#: end): at 1 kHz about 20 calls per second of wall time, which costs nothing measurable.
PROGRESS_EVERY = 2048


@dataclass(frozen=True)
class PlantRecord:
    """The simulated truth at the sample instants (all arrays have ``N`` rows).

    Attributes
    ----------
    time_us : ndarray of int64
        Sample instants ``n dt`` in microseconds, shape ``(N,)``.
    q : ndarray
        Angles ``[phi1, phi2]`` in rad, ``(N, 2)``.
    qd : ndarray
        Rates in rad/s, ``(N, 2)``.
    qdd : ndarray
        Accelerations in rad/s^2, ``(N, 2)`` (forward dynamics at the sample instant).
    q_reference : ndarray
        The reference trajectory at the sample instants in rad, ``(N, 2)``.
    torque_nm : ndarray
        Reference torques ``[M_A, M_K]`` in N m, ``(N, 2)``: the controller's output.
    seat_force_n : ndarray
        Seat forces ``[F_v, F_h]`` in N, ``(N, 2)``.
    ankle_force_n : ndarray
        Force of the foot on the shank at the ankle ``[F_Ax, F_Az]`` in N, ``(N, 2)``.
    ground_force_n : ndarray
        Ground reaction on the foot ``[F_x, F_z]`` in N, ``(N, 2)``.
    cop_m : ndarray
        Centre of pressure ``s_CoP`` in m, positive toward the toe, ``(N,)``.
    dt_s : float
        Sample period in s.
    """

    time_us: NDArray[np.int64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]
    q_reference: NDArray[np.float64]
    torque_nm: NDArray[np.float64]
    seat_force_n: NDArray[np.float64]
    ankle_force_n: NDArray[np.float64]
    ground_force_n: NDArray[np.float64]
    cop_m: NDArray[np.float64]
    dt_s: float

    @property
    def time_s(self) -> NDArray[np.float64]:
        """Sample instants in s, ``(N,)``."""
        return self.time_us.astype(np.float64) * 1e-6

    @property
    def knee_flexion(self) -> NDArray[np.float64]:
        """True knee flexion ``phi1 - phi2`` in rad, ``(N,)``."""
        return self.q[:, 0] - self.q[:, 1]

    @property
    def tracking_error_rad(self) -> float:
        """Largest ``|q - q_reference|`` over the run, in rad."""
        return float(np.max(np.abs(self.q - self.q_reference)))

    @property
    def seat_off_s(self) -> float | None:
        """Seat-off: the first sample at which both seat forces have vanished, in s (or None)."""
        off = np.flatnonzero(np.all(self.seat_force_n == 0.0, axis=1))
        if off.size == 0:
            return None
        return float(self.time_us[off[0]]) * 1e-6

    @property
    def reference_peak_nm(self) -> float:
        """Peak ``|M_K|`` of the reference knee torque in N m."""
        return float(np.max(np.abs(self.torque_nm[:, 1])))


@dataclass(frozen=True)
class PlantSample:
    """The truth at one sample instant (what :class:`Plant` reports each cycle).

    Attributes
    ----------
    time_us : int
        Sample instant ``n dt``, microseconds.
    q, qd, qdd : ndarray
        Angles (rad), rates (rad/s) and accelerations (rad/s^2) of ``[phi1, phi2]``.
    torque_nm : ndarray
        The human controller's torques ``[M_A, M_K]``, N m (the reference torques).
    motor_torque_nm : float
        The knee motor torque held over the step that starts here, N m (``> 0`` extends).
    seat_force_n : ndarray
        ``[F_v, F_h]``, N.
    ankle_force_n : ndarray
        Force of the foot on the shank ``[F_Ax, F_Az]``, N.
    ground_force_n : ndarray
        Ground reaction on the foot ``[F_x, F_z]``, N.
    cop_m : float
        Centre of pressure, m, positive toward the toe.
    """

    time_us: int
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]
    torque_nm: NDArray[np.float64]
    motor_torque_nm: float
    seat_force_n: NDArray[np.float64]
    ankle_force_n: NDArray[np.float64]
    ground_force_n: NDArray[np.float64]
    cop_m: float


class Plant:
    """The leg under its human controller, advanced one sample period at a time.

    The controller is evaluated at every RK4 stage (continuous); an optional knee motor torque is
    held constant over each step (zero-order hold: it arrives once per cycle, DESIGN.md section 9)
    and added to the human's knee torque. The controller does not know the motor torque; it feels
    it only through the tracking error. :func:`simulate_plant` is this class with no motor torque.

    Parameters
    ----------
    model : orthosis.Model
        The plant.
    controller : ComputedTorqueController
        The human controller.
    foot : orthosis.FootParams
        Foot geometry, for the ground reaction.
    dt_s : float
        Step and sample period, s (a whole number of microseconds).
    """

    def __init__(
        self,
        model: Model,
        controller: ComputedTorqueController,
        foot: FootParams,
        dt_s: float = 0.001,
    ) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError(f"plant: invalid dt_s={dt_s}")
        dt_us = round(dt_s * 1e6)
        if dt_us < 1 or abs(dt_us * 1e-6 - dt_s) > 1e-12:
            raise ConfigError(f"plant: dt_s={dt_s} is not a whole number of microseconds")
        self.model = model
        self.controller = controller
        self.foot = foot
        self.dt_s = dt_s
        self._dt_us = dt_us
        self._k = 0
        self._q = np.array(controller.reference.start_rad, dtype=np.float64)
        self._qd = np.zeros(2)
        self.motor_torque_nm = 0.0

    @property
    def index(self) -> int:
        """Index ``n`` of the current sample instant."""
        return self._k

    @property
    def time_us(self) -> int:
        """Current sample instant ``n dt``, microseconds."""
        return self._k * self._dt_us

    def _torque(
        self, t_s: float, q: NDArray[np.float64], qd: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        u = self.controller.torque(t_s, q, qd)
        if self.motor_torque_nm != 0.0:
            u = u + np.array([0.0, self.motor_torque_nm])
        return u

    def sample(self) -> PlantSample:
        """Report the truth at the current sample instant (under the held motor torque).

        Returns
        -------
        PlantSample
            The state, torques, seat forces and ground reaction at ``t_n``.
        """
        t = self._k * self._dt_us * 1e-6
        q, qd = self._q, self._qd
        u_human = self.controller.torque(t, q, qd)
        u = self._torque(t, q, qd) if self.motor_torque_nm != 0.0 else u_human
        qdd = self.model.forward(q, qd, u)
        ankle = self.model.ankle_reaction(q, qd, qdd)
        fx, fz, cop = self.foot.ground_reaction(ankle, float(u[0]), self.model.body.g)
        return PlantSample(
            time_us=self.time_us,
            q=q.copy(),
            qd=qd.copy(),
            qdd=qdd,
            torque_nm=u_human,
            motor_torque_nm=float(self.motor_torque_nm),
            seat_force_n=self.model.seat_forces(q),
            ankle_force_n=ankle,
            ground_force_n=np.array([fx, fz]),
            cop_m=float(cop),
        )

    def step(self) -> None:
        """Advance one sample period with classic RK4 (the controller sees every stage)."""
        forward, ctrl = self.model.forward, self._torque
        dt = self.dt_s
        half = 0.5 * dt
        q, qd = self._q, self._qd
        t = self._k * self._dt_us * 1e-6
        a1 = forward(q, qd, ctrl(t, q, qd))
        th = t + half
        q2 = q + half * qd
        qd2 = qd + half * a1
        a2 = forward(q2, qd2, ctrl(th, q2, qd2))
        q3 = q + half * qd2
        qd3 = qd + half * a2
        a3 = forward(q3, qd3, ctrl(th, q3, qd3))
        q4 = q + dt * qd3
        qd4 = qd + dt * a3
        t4 = (self._k + 1) * self._dt_us * 1e-6
        a4 = forward(q4, qd4, ctrl(t4, q4, qd4))
        q = q + (dt / 6.0) * (qd + 2.0 * qd2 + 2.0 * qd3 + qd4)
        qd = qd + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ConfigError(f"plant: the simulation diverged at t = {t4:.3f} s")
        self._q, self._qd = q, qd
        self._k += 1


def simulate_plant(
    model: Model,
    controller: ComputedTorqueController,
    foot: FootParams,
    duration_s: float = 3.0,
    dt_s: float = 0.001,
    progress: Progress | None = None,
) -> PlantRecord:
    """Integrate the closed loop with RK4 and record the truth at every sample.

    Parameters
    ----------
    model : orthosis.Model
        The plant (the Ref body with its balanced seat in the paper).
    controller : ComputedTorqueController
        The human controller; evaluated at every RK4 stage.
    foot : orthosis.FootParams
        Foot geometry, for the ground reaction.
    duration_s : float
        Simulated time in s; ``round(duration_s / dt_s) + 1`` samples are recorded (3001 for 3 s).
    dt_s : float
        Step and sample period in s (1 ms).
    progress : callable, optional
        Called as ``progress(done, total)`` (samples) every :data:`PROGRESS_EVERY` samples and
        at the end.

    Returns
    -------
    PlantRecord
        The simulated truth. The plant starts at rest in the reference's start posture.
    """
    plant = Plant(model, controller, foot, dt_s)
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ConfigError(f"plant: invalid duration_s={duration_s}")
    n_steps = round(duration_s / dt_s)
    if abs(n_steps * dt_s - duration_s) > 1e-9 * max(1.0, duration_s):
        raise ConfigError(f"plant: duration_s={duration_s} is not a multiple of dt_s={dt_s}")
    n = n_steps + 1
    # Written in place, row by row: a list of per-sample records (eight small arrays each) took
    # about ten times the memory of these arrays.
    time_us = np.empty(n, dtype=np.int64)
    q, qd, qdd, torque, seat, ankle, ground = (np.empty((n, 2)) for _ in range(7))
    cop = np.empty(n)
    for k in range(n):
        s = plant.sample()
        time_us[k] = s.time_us
        q[k] = s.q
        qd[k] = s.qd
        qdd[k] = s.qdd
        torque[k] = s.torque_nm
        seat[k] = s.seat_force_n
        ankle[k] = s.ankle_force_n
        ground[k] = s.ground_force_n
        cop[k] = s.cop_m
        if k < n_steps:
            plant.step()
        if progress is not None and ((k + 1) % PROGRESS_EVERY == 0 or k + 1 == n):
            progress(k + 1, n)
    q_ref, _, _ = controller.reference.evaluate(time_us.astype(np.float64) * 1e-6)
    return PlantRecord(
        time_us=time_us,
        q=q,
        qd=qd,
        qdd=qdd,
        q_reference=q_ref,
        torque_nm=torque,
        seat_force_n=seat,
        ankle_force_n=ankle,
        ground_force_n=ground,
        cop_m=cop,
        dt_s=dt_s,
    )
