r"""The "human brain": computed-torque (exact-linearization) control of the leg model.

Paper section 2.2: the system (10) has relative degree 2 in each output ``q``, so the input

.. math:: u = F_u^{-1}\,[M(q)\,v + K(q, \dot q) - F_f(q)\,f_{seat}(q)],
          \quad v = \ddot q_r + K_D (\dot q_r - \dot q) + K_P (q_r - q),

which is the inverse dynamics (20) of the commanded acceleration ``v``, makes the closed loop
``e'' + K_D e' + K_P e = 0`` for the tracking error ``e = q_r - q``. The inverse dynamics are the
core's :meth:`orthosis._core.Model.inverse` (with the model's own seat), so no physics lives here.
DESIGN.md section 6 pins ``K_P = 400 1/s^2`` and ``K_D = 40 1/s`` (a critically damped double pole
at ``-20 1/s``) and the Ref model with the Ref seat.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from orthosis._core import Model
from orthosis.errors import ConfigError
from orthosis.sim.reference import MinimumJerkReference


class ComputedTorqueController:
    """Continuous computed-torque controller tracking a :class:`MinimumJerkReference`.

    Parameters
    ----------
    model : orthosis.Model
        The controller's internal model (the Ref body with its balanced seat in the paper).
    reference : MinimumJerkReference
        The trajectory to track.
    kp : float
        Position gain ``K_P`` in 1/s^2 (default 400).
    kd : float
        Rate gain ``K_D`` in 1/s (default 40).
    """

    def __init__(
        self,
        model: Model,
        reference: MinimumJerkReference,
        kp: float = 400.0,
        kd: float = 40.0,
    ) -> None:
        if not (math.isfinite(kp) and math.isfinite(kd) and kp > 0.0 and kd > 0.0):
            raise ConfigError(
                f"controller: gains must be finite and positive, got kp={kp}, kd={kd}"
            )
        self.model = model
        self.reference = reference
        self.kp = float(kp)
        self.kd = float(kd)

    def commanded_acceleration(
        self, t_s: float, q: NDArray[np.float64], qd: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Commanded acceleration ``v`` (rad/s^2) at time `t_s` in state (`q`, `qd`).

        Parameters
        ----------
        t_s : float
            Time in s.
        q : ndarray
            Angles ``[phi1, phi2]`` in rad.
        qd : ndarray
            Rates in rad/s.

        Returns
        -------
        ndarray
            ``[phi1'', phi2'']`` in rad/s^2.
        """
        (r0, r1), (rd0, rd1), (rdd0, rdd1) = self.reference.at(t_s)
        return np.array(
            [
                rdd0 + self.kd * (rd0 - qd[0]) + self.kp * (r0 - q[0]),
                rdd1 + self.kd * (rd1 - qd[1]) + self.kp * (r1 - q[1]),
            ]
        )

    def torque(
        self, t_s: float, q: NDArray[np.float64], qd: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Joint torques ``u = [M_A, M_K]`` in N m (``M_K > 0`` extends the knee).

        The arguments are those of :meth:`commanded_acceleration`; the torques are the inverse
        dynamics (20) of the commanded acceleration.
        """
        return self.model.inverse(q, qd, self.commanded_acceleration(t_s, q, qd))
