r"""The sit-to-stand reference: a quintic (minimum-jerk) move between two postures.

DESIGN.md section 6: seated from 0 to 0.5 s at (100, 5) deg, the rise from 0.5 to 2.0 s, standing
at (90, 90) deg until 3.0 s. The minimum-jerk profile (Flash and Hogan 1985) between rest states is

.. math:: q(t) = q_0 + (q_1 - q_0)\,(10 \tau^3 - 15 \tau^4 + 6 \tau^5), \quad
          \tau = (t - t_0) / (t_1 - t_0) \in [0, 1],

with zero velocity and acceleration at both ends.

Both joints follow one time law, as in the paper, unless ``thigh_lead_s`` shifts the thigh's
window earlier: ``phi2`` then rises over ``[rise_start_s - thigh_lead_s, rise_end_s -
thigh_lead_s]`` while ``phi1`` keeps ``[rise_start_s, rise_end_s]``. That is the calibration
motion of ``orthosis.calibration`` (docs/calibration.md): with one time law the accelerations of
the two joints are proportional, and two base parameters of the model cannot be told apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orthosis.errors import ConfigError


@dataclass(frozen=True)
class MinimumJerkReference:
    """Quintic minimum-jerk reference for ``q = [phi1, phi2]``.

    Parameters
    ----------
    start_rad : tuple of float
        Seated posture ``(phi1, phi2)`` in rad, held until `rise_start_s`.
    end_rad : tuple of float
        Standing posture ``(phi1, phi2)`` in rad, reached at `rise_end_s` and held afterwards.
    rise_start_s : float
        Start of the rise in s.
    rise_end_s : float
        End of the rise in s; must exceed `rise_start_s`.
    thigh_lead_s : float
        How much earlier the thigh's rise starts and ends than the shank's, s (default 0: one
        time law for both joints).
    """

    start_rad: tuple[float, float]
    end_rad: tuple[float, float]
    rise_start_s: float = 0.5
    rise_end_s: float = 2.0
    thigh_lead_s: float = 0.0

    def __post_init__(self) -> None:
        values = (
            *self.start_rad,
            *self.end_rad,
            self.rise_start_s,
            self.rise_end_s,
            self.thigh_lead_s,
        )
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"reference: non-finite value in {values}")
        if not self.rise_end_s > self.rise_start_s:
            raise ConfigError(
                f"reference: rise_end_s ({self.rise_end_s}) must exceed rise_start_s "
                f"({self.rise_start_s})"
            )

    @property
    def duration_s(self) -> float:
        """Duration of the rise in s."""
        return self.rise_end_s - self.rise_start_s

    def at(
        self, t_s: float
    ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """Evaluate the reference at one instant (scalar fast path, used at every RK4 stage).

        Parameters
        ----------
        t_s : float
            Time in s.

        Returns
        -------
        q, qd, qdd : tuple of (float, float)
            Angles (rad), rates (rad/s) and accelerations (rad/s^2) of ``[phi1, phi2]``.
        """
        s, sd, sdd = self._law(t_s)
        if self.thigh_lead_s == 0.0:
            s2, sd2, sdd2 = s, sd, sdd
        else:
            s2, sd2, sdd2 = self._law(t_s + self.thigh_lead_s)
        a0, b0 = self.start_rad
        d0 = self.end_rad[0] - a0
        d1 = self.end_rad[1] - b0
        return (a0 + d0 * s, b0 + d1 * s2), (d0 * sd, d1 * sd2), (d0 * sdd, d1 * sdd2)

    def _law(self, t_s: float) -> tuple[float, float, float]:
        """Evaluate the minimum-jerk time law and its two derivatives at `t_s` (shank's window)."""
        T = self.duration_s
        tau = (t_s - self.rise_start_s) / T
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if tau >= 1.0:
            return 1.0, 0.0, 0.0
        t2 = tau * tau
        t3 = t2 * tau
        return (
            t3 * (10.0 - 15.0 * tau + 6.0 * t2),
            30.0 * t2 * (1.0 - 2.0 * tau + t2) / T,
            60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (T * T),
        )

    def evaluate(
        self, t_s: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Evaluate the reference on an array of instants.

        Parameters
        ----------
        t_s : array_like
            Times in s, shape ``(N,)``.

        Returns
        -------
        q, qd, qdd : ndarray
            Shape ``(N, 2)``: angles (rad), rates (rad/s), accelerations (rad/s^2).
        """
        t = np.asarray(t_s, dtype=np.float64)
        T = self.duration_s
        # one column per joint: the thigh's window shifted by the lead
        shift = np.array([0.0, self.thigh_lead_s])
        tau = np.clip((t[:, None] + shift - self.rise_start_s) / T, 0.0, 1.0)
        inside = (tau > 0.0) & (tau < 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        sd = np.where(inside, 30.0 * tau**2 * (1.0 - tau) ** 2 / T, 0.0)
        sdd = np.where(inside, 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau**2) / T**2, 0.0)
        start = np.asarray(self.start_rad, dtype=np.float64)
        delta = np.asarray(self.end_rad, dtype=np.float64) - start
        q = start + s * delta
        return q, sd * delta, sdd * delta
