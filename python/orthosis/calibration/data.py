r"""A calibration recording made ready for identification.

Smoothed kinematics, the insole's measurements of the ground reaction, the core's regressor, the
seated rest pose.

What the insole measures of the ground reaction on the static foot (eqs. 21-26), with the foot
geometry of the recording (``FootParams``: ``m_Foot``, ``h_A``, ``s_T``, ``s_H``, ``s_CoM``):

.. math::
    y_A &= -(F_{T,z} s_T - F_{H,z} s_H) + m_{Foot} g s_{CoM} + h_A F_x^{meas}
         = M_A + h_A (F_x^{meas} - F_x) - F_z \delta \\
    y_z &= F_{T,z} + F_{H,z} - m_{Foot} g = F_{A,z} \\
    y_x &= F_{T,x} + F_{H,x} = F_{A,x} \quad \text{(only with shear sensing)}

with ``M_A`` the ankle torque, ``F_A`` the force of the foot on the shank and ``delta`` a constant
offset of the centre of pressure (the insole's geometry against the ankle). Without shear sensing
``F_x^{meas} = 0`` and the model's ``F_x`` stands in the first row. The model side of each row is
linear in the base parameters through the core's :meth:`orthosis.Model.regressor`, evaluated here
once per recording on the smoothed kinematics (it does not depend on the body).

Smoothing: the angles and the three measurements are filtered by the same zero-phase Butterworth
low-pass (:func:`scipy.signal.sosfiltfilt`, order 4, ``cutoff_hz``), the rates and accelerations
are central differences of the filtered angles, and the rows are decimated to ``rate_hz``; the
first and last ``edge_s`` are dropped (the filter's edges), and so is every row within
``gap_margin_s`` of an invalid sample. The seated rest pose is the mean of the filtered angles
until the first joint moves (rate above ``rest_rate_rad_s``), less ``gap_margin_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, sosfiltfilt

from orthosis._core import BodyParams, FootParams, Model
from orthosis.errors import ConfigError, ShapeError, check_finite_fields

#: Gravitational acceleration assumed for the insole's foot term (the core's default).
G = 9.81


@dataclass(frozen=True)
class Smoothing:
    """How a recording is smoothed and thinned before identification.

    Attributes
    ----------
    cutoff_hz : float
        Cut-off of the zero-phase low-pass on the angles and the measurements, Hz.
    rate_hz : float
        Rate the rows are decimated to, Hz (the identification's cost is linear in the rows).
    edge_s : float
        Dropped at both ends (the filter's edge transients), s.
    gap_margin_s : float
        Rows this close to an invalid sample are dropped, s.
    rest_rate_rad_s : float
        A joint moves once its filtered rate exceeds this, rad/s (the end of the seated rest).
    excitation_cutoff_hz : float
        Cut-off of the stronger smoothing the identifiability report judges the excitation on,
        Hz: below the band where the encoders' noise fakes independent accelerations, above the
        sit-to-stand's own (report.py).
    """

    cutoff_hz: float = 8.0
    rate_hz: float = 250.0
    edge_s: float = 0.1
    gap_margin_s: float = 0.05
    rest_rate_rad_s: float = 0.02
    excitation_cutoff_hz: float = 2.0

    def __post_init__(self) -> None:
        check_finite_fields("smoothing", self)  # every float field


@dataclass(frozen=True)
class CalibrationData:
    """One calibration recording, smoothed, with the core's regressor on its rows.

    Build it with :meth:`from_samples` (arrays in the core's sample order) or
    :meth:`from_recording`. All arrays have one entry per kept row (``n``).

    Attributes
    ----------
    name : str
        Where the recording came from (a file name or a scenario), for the report.
    time_s : ndarray
        Row times, s, ``(n,)``.
    q, qd, qdd : ndarray
        Smoothed ``[phi1, phi2]`` (rad), rates (rad/s), accelerations (rad/s^2), ``(n, 2)``.
    y_ankle : ndarray
        ``y_A`` of the module docstring, N m, ``(n,)``.
    y_normal : ndarray
        ``y_z``, N, ``(n,)``.
    y_shear : ndarray or None
        ``y_x``, N, ``(n,)``, None without shear sensing.
    normal_n : ndarray
        Smoothed total normal force ``F_z``, N (the CoP offset's column), ``(n,)``.
    regressor : ndarray
        The core's regressor on the rows, ``(n, 4, 8)``.
    excitation_regressor : ndarray
        The core's regressor on the rows with the angles smoothed at
        ``smoothing.excitation_cutoff_hz``, ``(n, 4, 8)`` (the identifiability report's).
    rest_regressor : ndarray
        The core's regressor at the seated rest pose at rest, ``(4, 8)``: the seated knee torque
        must vanish (section 2.3 of the paper: all joint torques vanish while seated).
    seated_pose_rad : tuple of float
        Mean ``(phi1, phi2)`` of the seated rest at the start, rad.
    seated_rest_s : float
        Duration of that rest, s.
    foot : FootParams
        The insole geometry the measurements were computed with.
    smoothing : Smoothing
        The settings used.
    samples : int
        Rows of the raw recording.
    dt_s : float
        Sample period of the raw recording, s.
    notes : list of str
        What the preparation found worth saying (short rest, gaps).
    """

    name: str
    time_s: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]
    y_ankle: NDArray[np.float64]
    y_normal: NDArray[np.float64]
    y_shear: NDArray[np.float64] | None
    normal_n: NDArray[np.float64]
    regressor: NDArray[np.float64]
    excitation_regressor: NDArray[np.float64]
    rest_regressor: NDArray[np.float64]
    seated_pose_rad: tuple[float, float]
    seated_rest_s: float
    foot: FootParams
    smoothing: Smoothing
    samples: int
    dt_s: float
    notes: list[str] = field(default_factory=list)

    @property
    def has_shear(self) -> bool:
        """True when the insole measured shear."""
        return self.y_shear is not None

    @property
    def rows(self) -> int:
        """Kept rows."""
        return int(self.time_s.shape[0])

    @classmethod
    def from_samples(
        cls,
        samples: ArrayLike,
        dt_s: float,
        *,
        valid: ArrayLike | None = None,
        has_shear: bool = True,
        foot: FootParams | None = None,
        smoothing: Smoothing | None = None,
        name: str = "recording",
    ) -> CalibrationData:
        """Prepare a recording given as arrays.

        Parameters
        ----------
        samples : array_like
            ``(N, 6)`` in the core's order: ankle angle ``phi1``, knee flexion (rad), toe and heel
            normal, toe and heel shear forces (N).
        dt_s : float
            Sample period, s.
        valid : array_like of bool, optional
            ``(N, 3)`` validity ``[ankle, knee, insole]``; all valid by default.
        has_shear : bool
            Whether the insole measures shear (else the shear columns are ignored).
        foot : FootParams, optional
            Insole geometry (default: DESIGN.md section 6).
        smoothing : Smoothing, optional
            Filter and decimation settings.
        name : str
            Label for the report.

        Returns
        -------
        CalibrationData
            The prepared recording.
        """
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 6:
            raise ShapeError(f"calibration samples must be (N, 6), got {x.shape}")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError(f"calibration: invalid sample period {dt_s}")
        sm = smoothing or Smoothing()
        ft = foot or FootParams()
        n = x.shape[0]
        ok = np.ones((n, 3), dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
        if ok.shape != (n, 3):
            raise ShapeError(f"calibration validity must be ({n}, 3), got {ok.shape}")
        cols = [0, 1, 2, 3, 4, 5] if has_shear else [0, 1, 2, 3]
        good = ok.all(axis=1) & np.all(np.isfinite(x[:, cols]), axis=1)
        if np.count_nonzero(good) < 2:
            raise ConfigError(f"{name}: fewer than two valid samples")
        duration = n * dt_s
        if duration < 2.0:
            raise ConfigError(f"{name}: {duration:.2f} s is too short for a calibration (>= 2 s)")
        notes: list[str] = []
        t = np.arange(n, dtype=np.float64) * dt_s
        if not good.all():
            # fill the gaps linearly for the filter; the rows near them are dropped below
            idx = np.flatnonzero(good)
            x = x.copy()
            for c in cols:
                x[:, c] = np.interp(t, t[idx], x[idx, c])
            notes.append(f"{n - idx.size} invalid samples: rows within the gap margin dropped")
        phi1 = x[:, 0]
        q = np.column_stack([phi1, phi1 - x[:, 1]])
        toe, heel = x[:, 2], x[:, 3]
        shear = x[:, 4] + x[:, 5] if has_shear else np.zeros(n)
        y_ankle = -(toe * ft.toe - heel * ft.heel) + ft.mass * G * ft.com + ft.ankle_height * shear
        normal = toe + heel
        y_normal = normal - ft.mass * G

        nyquist = 0.5 / dt_s
        if not sm.cutoff_hz < nyquist:
            raise ConfigError(
                f"{name}: smoothing cut-off {sm.cutoff_hz} Hz must be below Nyquist {nyquist:g} Hz"
            )
        sos = butter(4, sm.cutoff_hz / nyquist, output="sos")

        def smooth(v: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray(sosfiltfilt(sos, v, axis=0), dtype=np.float64)

        def kinematics(
            cutoff_hz: float,
        ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
            f = np.asarray(
                sosfiltfilt(butter(4, cutoff_hz / nyquist, output="sos"), q, axis=0),
                dtype=np.float64,
            )
            fd = np.gradient(f, dt_s, axis=0)
            return f, fd, np.gradient(fd, dt_s, axis=0)

        qf, qdf, qddf = kinematics(sm.cutoff_hz)
        yaf, yzf, fzf = smooth(y_ankle), smooth(y_normal), smooth(normal)
        yxf = smooth(shear) if has_shear else None

        # the seated rest: until the first joint moves
        moving = np.flatnonzero(np.any(np.abs(qdf) > sm.rest_rate_rad_s, axis=1))
        rest_end = int(moving[0]) if moving.size else n
        margin = max(1, round(sm.gap_margin_s / dt_s))
        rest = slice(0, max(1, rest_end - margin))
        rest_s = rest_end * dt_s
        if rest_s < 0.3:
            notes.append(
                f"seated rest only {rest_s:.2f} s before the first movement (want >= 0.5 s): "
                "the seated pose and the seat are less certain"
            )
        pose = (float(np.mean(qf[rest, 0])), float(np.mean(qf[rest, 1])))

        keep = np.ones(n, dtype=bool)
        edge = round(sm.edge_s / dt_s)
        keep[:edge] = False
        keep[n - edge :] = False
        bad = np.flatnonzero(~good)
        if bad.size:
            near = np.zeros(n, dtype=bool)
            for k in bad:
                near[max(0, k - margin) : k + margin + 1] = True
            keep &= ~near
        step = max(1, round(1.0 / (sm.rate_hz * dt_s)))
        rows = np.flatnonzero(keep)[::step]
        if rows.size < 50:
            raise ConfigError(f"{name}: only {rows.size} usable rows after smoothing and gaps")
        # the regressor does not depend on the body: any model gives it (g only)
        model = Model(BodyParams.reference())
        reg = model.regressor(qf[rows], qdf[rows], qddf[rows])
        qe, qde, qdde = kinematics(min(sm.excitation_cutoff_hz, sm.cutoff_hz))
        exc_reg = model.regressor(qe[rows], qde[rows], qdde[rows])
        rest_reg = model.regressor(np.array([pose]), np.zeros((1, 2)), np.zeros((1, 2)))[0]
        return cls(
            name=name,
            time_s=t[rows],
            q=qf[rows],
            qd=qdf[rows],
            qdd=qddf[rows],
            y_ankle=yaf[rows],
            y_normal=yzf[rows],
            y_shear=None if yxf is None else yxf[rows],
            normal_n=fzf[rows],
            regressor=reg,
            excitation_regressor=exc_reg,
            rest_regressor=rest_reg,
            seated_pose_rad=pose,
            seated_rest_s=rest_s,
            foot=ft,
            smoothing=sm,
            samples=n,
            dt_s=dt_s,
            notes=notes,
        )
