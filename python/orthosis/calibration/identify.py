r"""Identify the wearer's model from calibration recordings.

The leg model is linear in its base parameters ``theta = [a11, a22, b, g1, g2, d1, d2, w]`` (the
core's :data:`orthosis.calibration.BASE_PARAMETER_NAMES`), and these are linear in the masses and
inertias once the lengths are fixed:

.. math::
    a_{11} = J_1 + (m_2 + m_3) l_1^2, \quad a_{22} = J_2 + (m_2/4 + m_3) l_2^2, \quad
    b = (m_2/2 + m_3) l_1 l_2, \\
    g_1 = (m_1/2 + m_2 + m_3) g l_1, \quad g_2 = (m_2/2 + m_3) g l_2, \quad
    w = (m_1 + m_2 + m_3) g,

and the seat (16)-(17) is linear in ``c_v`` and ``c_h`` once the lengths and the seat-off height
``h_SO`` are fixed. The unknowns are therefore split:

* linear: ``m1 m2 m3 j1 j2`` (kg, kg m^2), ``c_v c_h`` (N/m^2) and one centre-of-pressure offset
  per recording (m, optional);
* nonlinear: ``l1 l2`` (m) and ``h_SO`` (m).

For given nonlinear values the linear ones solve a weighted linear least-squares problem on the
rows of :mod:`orthosis.calibration.data` (ankle torque, normal force, shear where measured), the
condition that the knee torque vanishes at the seated rest pose, and the prior's rows, within
physical bounds (masses and inertias above a tenth of the prior's, ``c_v >= 0``:
:func:`scipy.optimize.lsq_linear` when the unbounded solution leaves them); the nonlinear ones
minimize what is left (variable projection, :func:`scipy.optimize.least_squares`). Damping ``d1
d2`` is held at the prior's (zero by default). A bias the model cannot absorb (a CoP offset left
unestimated, a structural error) then shows as parameters pressed against their bounds and poor
accuracy, which the bias check and the tests of docs/calibration.md measure.

The prior (:class:`Prior`) is a Gaussian on every parameter around the assumed body (Table 1,
anthropometry, or the Monte Carlo draw), wide enough to leave every excited direction to the data
(relative sigma 25 % on masses, 30 % on inertias, 10 % on lengths): it pins the directions the
motion does not excite, and :mod:`orthosis.calibration.report` says which those are. With the
paper's sit-to-stand both joints move on one time law, their accelerations are proportional and
``a11`` and ``a22`` (``j1`` and ``j2``) are not separable: the prior sets that direction. A motion
in which the thigh leads the shank excites all of them (docs/calibration.md).

Individual masses and inertias follow from the base parameters through differences of large
numbers (``m1 = 2 (w/g - g1/(g l1))``, ``J1 = a11 - (m2 + m3) l1^2``): they are fragile, the base
parameters are not, and only the base parameters, the lengths and the seat matter to the
estimators.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, lsq_linear

from orthosis._core import BodyParams, EstimatorConfig, Model
from orthosis.calibration.data import CalibrationData
from orthosis.errors import ConfigError, ParameterError, check_finite_fields

#: The core's base parameters, in the order of :meth:`orthosis.Model.base_parameters`.
BASE_PARAMETER_NAMES: tuple[str, ...] = ("a11", "a22", "b", "g1", "g2", "d1", "d2", "w")
#: Units of the base parameters.
BASE_PARAMETER_UNITS: tuple[str, ...] = (
    "kg m^2",
    "kg m^2",
    "kg m^2",
    "N m",
    "N m",
    "N m s/rad",
    "N m s/rad",
    "N",
)
#: The base parameters that carry the model (damping is not identified).
IDENTIFIED_BASE: tuple[str, ...] = ("a11", "a22", "b", "g1", "g2", "w")
#: Linear unknowns shared by all recordings.
LINEAR: tuple[str, ...] = ("m1", "m2", "m3", "j1", "j2", "c_v", "c_h")
#: Nonlinear unknowns.
NONLINEAR: tuple[str, ...] = ("l1", "l2", "h_so")
#: Units of every unknown (the CoP offsets are ``cop_offset[k]``, m).
UNITS: dict[str, str] = {
    "m1": "kg",
    "m2": "kg",
    "m3": "kg",
    "j1": "kg m^2",
    "j2": "kg m^2",
    "c_v": "N/m^2",
    "c_h": "N/m^2",
    "l1": "m",
    "l2": "m",
    "h_so": "m",
    "cop_offset": "m",
}
# rows of the core's regressor
_MA, _MK, _FX, _FZ = 0, 1, 2, 3
_D1, _D2 = 5, 6


@dataclass(frozen=True)
class Prior:
    """The physical prior: what is assumed about the wearer before the calibration.

    Attributes
    ----------
    body : BodyParams
        The assumed body (Table 1, anthropometry, a draw); its seated pose is not used (the
        recording's rest pose is).
    mass_rel, inertia_rel, length_rel : float
        Relative standard deviations of the masses, the inertias and the lengths.
    seat_rel : float
        Relative standard deviation of ``c_v`` and ``c_h`` around the balanced seat of `body` at
        the measured seated pose.
    seat_clearance_m : float
        Assumed ``h_SO - z3,0``, m (the prior's seat-off height).
    seat_off_sigma_m : float
        Standard deviation of ``h_SO``, m.
    cop_offset_sigma_m : float
        Standard deviation of each recording's CoP offset around zero, m.
    """

    body: BodyParams = field(default_factory=BodyParams.reference)
    mass_rel: float = 0.25
    inertia_rel: float = 0.30
    length_rel: float = 0.10
    seat_rel: float = 0.5
    seat_clearance_m: float = 0.08
    seat_off_sigma_m: float = 0.05
    cop_offset_sigma_m: float = 0.03

    def __post_init__(self) -> None:
        check_finite_fields("prior", self)  # every float field


@dataclass(frozen=True)
class Options:
    """Settings of the identification.

    Attributes
    ----------
    estimate_cop_offset : bool
        Estimate a constant CoP offset per recording (default True). Without it an offset in a
        recording biases the parameters (the bias check then flags the disagreement).
    fit_seat : bool
        Fit ``c_v``, ``c_h`` and ``h_SO`` (default True); False holds the seat at the balanced
        law of the identified body with the prior's clearance (the seat the estimators would
        otherwise assume).
    sigma_ankle_nm : float
        Weight of the ankle-torque rows: their assumed error, N m.
    sigma_force_n : float
        Weight of the force rows: their assumed error, N.
    sigma_rest_nm : float
        Weight of the condition that the knee torque vanishes at the seated rest pose, N m.
    """

    estimate_cop_offset: bool = True
    fit_seat: bool = True
    sigma_ankle_nm: float = 0.5
    sigma_force_n: float = 2.0
    sigma_rest_nm: float = 0.01


@dataclass(frozen=True)
class Identification:
    """The identified model and what the data said about it.

    Attributes
    ----------
    body : BodyParams or None
        The identified body, with the seated pose measured in the (first) recording; None when the
        identified values are not a physical body (:attr:`problem` says why: a bias the model
        cannot absorb, such as a CoP offset left unestimated).
    seat_law : tuple of float
        ``(c_v, c_h, h_SO)`` (N/m^2, N/m^2, m) of the fitted seat.
    cop_offsets_m : tuple of float
        One CoP offset per recording, m (zero where not estimated).
    values : dict
        Every unknown by name (``LINEAR``, ``NONLINEAR``, ``cop_offset[k]``), SI.
    prior_values : dict
        The prior's value of each unknown.
    prior_sigmas : dict
        The prior's standard deviation of each unknown.
    base_parameters : dict
        The identified base parameters by name (as the core defines them, from :attr:`values`).
    residual_rms : dict
        RMS residual of each kind of row (``ankle_nm``, ``normal_n``, ``shear_n``).
    data : tuple of CalibrationData
        The prepared recordings (for the identifiability report).
    recordings : tuple of str
        Names of the recordings.
    has_shear : bool
        Whether every recording had shear sensing.
    options : Options
        The settings used.
    prior : Prior
        The prior used.
    notes : list of str
        Notes from the recordings' preparation.
    independent_fraction : float
        Share of the rows that are independent after smoothing (``2 f_c`` over the row rate,
        at most 1): the formal uncertainty's correction for correlated residuals.
    problem : str
        Why :attr:`body` is None ("" when it is not).
    """

    body: BodyParams | None
    seat_law: tuple[float, float, float]
    cop_offsets_m: tuple[float, ...]
    values: dict[str, float]
    prior_values: dict[str, float]
    prior_sigmas: dict[str, float]
    base_parameters: dict[str, float]
    residual_rms: dict[str, float]
    data: tuple[CalibrationData, ...]
    recordings: tuple[str, ...]
    has_shear: bool
    options: Options
    prior: Prior
    notes: list[str]
    independent_fraction: float
    problem: str = ""

    @property
    def physical(self) -> bool:
        """True when the identified values form a valid body."""
        return self.body is not None

    def physical_body(self) -> BodyParams:
        """Return the identified body; raise :class:`ParameterError` when it is not physical."""
        if self.body is None:
            raise ParameterError(self.problem)
        return self.body

    def model(self) -> Model:
        """Build the identified model with its fitted seat."""
        return Model(self.physical_body(), seat="fitted", seat_law=self.seat_law)

    def estimator_config(
        self, template: EstimatorConfig | None = None, *, has_shear: bool | None = None
    ) -> EstimatorConfig:
        """Build the estimators' configuration with the identified model.

        Parameters
        ----------
        template : EstimatorConfig, optional
            Settings to keep (foot, SVF, observer noise, dt); default the core's.
        has_shear : bool, optional
            Whether the recording to estimate has shear (default: the template's ``grf_shear``);
            without it the GRF input takes the identified model's shear.

        Returns
        -------
        EstimatorConfig
            The identified body, the fitted seat, and the model shear where there is no shear.
        """
        t = template or EstimatorConfig()
        shear = t.grf_shear if has_shear is None else has_shear
        return EstimatorConfig(
            body=self.physical_body(),
            foot=t.foot,
            seat="fitted",
            seat_law=self.seat_law,
            cutoff_hz=t.cutoff_hz,
            dt=t.dt,
            process_noise=t.process_noise,
            measurement_noise=t.measurement_noise,
            grf_shear=shear,
            grf_inertia=t.grf_inertia,
            seat_calibration=False,
            calibration_samples=t.calibration_samples,
            model_shear=not shear,
            model_shear_cutoff_hz=t.model_shear_cutoff_hz,
        )

    def to_dict(self) -> dict[str, Any]:
        """Return the values as plain data (for JSON and the subject file)."""
        return {
            "recordings": list(self.recordings),
            "values": dict(self.values),
            "prior": dict(self.prior_values),
            "prior_sigma": dict(self.prior_sigmas),
            "base_parameters": dict(self.base_parameters),
            "seat_law": list(self.seat_law),
            "cop_offsets_m": list(self.cop_offsets_m),
            "residual_rms": dict(self.residual_rms),
            "has_shear": self.has_shear,
        }


def base_parameters(body: BodyParams) -> dict[str, float]:
    """Return the core's base parameters of a body, by name.

    Parameters
    ----------
    body : BodyParams
        The body.

    Returns
    -------
    dict
        ``BASE_PARAMETER_NAMES`` to values (SI).
    """
    th = Model(body, seat="none").base_parameters()
    return {n: float(v) for n, v in zip(BASE_PARAMETER_NAMES, th, strict=True)}


def base_from_values(values: dict[str, float], g: float) -> dict[str, float]:
    """Compute the base parameters of identified masses, inertias and lengths (no body needed).

    Parameters
    ----------
    values : dict
        ``m1 m2 m3 j1 j2 l1 l2`` (and optionally ``d1 d2``), SI.
    g : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    dict
        ``BASE_PARAMETER_NAMES`` to values, by the formulas of the core's model.
    """
    m1, m2, m3 = values["m1"], values["m2"], values["m3"]
    l1, l2 = values["l1"], values["l2"]
    return {
        "a11": values["j1"] + (m2 + m3) * l1 * l1,
        "a22": values["j2"] + (0.25 * m2 + m3) * l2 * l2,
        "b": (0.5 * m2 + m3) * l1 * l2,
        "g1": (0.5 * m1 + m2 + m3) * g * l1,
        "g2": (0.5 * m2 + m3) * g * l2,
        "d1": values.get("d1", 0.0),
        "d2": values.get("d2", 0.0),
        "w": (m1 + m2 + m3) * g,
    }


def _theta_jacobian(l1: float, l2: float, g: float) -> NDArray[np.float64]:
    """``d theta / d [m1, m2, m3, j1, j2]`` at fixed lengths, ``(8, 5)`` (damping rows zero)."""
    t = np.zeros((8, 5))
    t[0] = [0.0, l1 * l1, l1 * l1, 1.0, 0.0]
    t[1] = [0.0, 0.25 * l2 * l2, l2 * l2, 0.0, 1.0]
    t[2] = [0.0, 0.5 * l1 * l2, l1 * l2, 0.0, 0.0]
    t[3] = [0.5 * g * l1, g * l1, g * l1, 0.0, 0.0]
    t[4] = [0.0, 0.5 * g * l2, g * l2, 0.0, 0.0]
    t[7] = [g, g, g, 0.0, 0.0]
    return t


@dataclass
class _Problem:
    """The stacked rows of all recordings and the prior, for one identification."""

    data: Sequence[CalibrationData]
    prior: Prior
    options: Options
    g: float
    d_prior: NDArray[np.float64]
    lin_names: list[str]
    lin_prior: NDArray[np.float64]
    lin_sigma: NDArray[np.float64]
    lin_lower: NDArray[np.float64]
    nl_prior: NDArray[np.float64]
    nl_sigma: NDArray[np.float64]
    # per recording: rows of the regressor combined for the measured quantities
    blocks: list[dict[str, NDArray[np.float64]]] = field(default_factory=list)

    def seat_rows(self, k: int, l1: float, l2: float, h_so: float) -> NDArray[np.float64]:
        """Seat regressor of recording `k`, ``(n + 1, 4, 2)``: its rows, then the rest pose."""
        body = self.prior.body.replace(l1=l1, l2=l2)
        model = Model(body, seat="fitted", seat_law=(0.0, 0.0, h_so))
        d = self.data[k]
        return model.seat_regressor(np.vstack([d.q, np.array(d.seated_pose_rad)]))

    def design(
        self, p: NDArray[np.float64], fit_seat_law: tuple[float, float] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str]]:
        """Weighted data design matrix and right-hand side at nonlinear values `p`.

        Returns ``(A, y, kinds)``: ``A`` has one column per linear unknown.
        """
        l1, l2, h_so = (float(v) for v in p)
        tj = _theta_jacobian(l1, l2, self.g)
        n_lin = len(self.lin_names)
        a_rows, y_rows, kinds = [], [], []
        for k, blk in enumerate(self.blocks):
            d = self.data[k]
            s = self.seat_rows(k, l1, l2, h_so)
            for kind, reg, seat, y, sigma in self._rows(d, blk, s[:-1]):
                a = np.zeros((reg.shape[0], n_lin))
                a[:, 0:5] = reg @ tj
                if fit_seat_law is None:
                    a[:, 5:7] = seat
                else:
                    y = y - seat @ np.asarray(fit_seat_law)
                y = y - reg[:, [_D1, _D2]] @ self.d_prior
                if kind == "ankle_nm" and self.options.estimate_cop_offset:
                    a[:, 7 + k] = -d.normal_n
                a_rows.append(a / sigma)
                y_rows.append(y / sigma)
                kinds += [kind] * reg.shape[0]
            # the seated knee torque vanishes at rest (the insole cannot see the knee)
            reg = d.rest_regressor[_MK][None, :]
            seat = s[-1, _MK][None, :]
            a = np.zeros((1, n_lin))
            a[:, 0:5] = reg @ tj
            y = -reg[:, [_D1, _D2]] @ self.d_prior
            if fit_seat_law is None:
                a[:, 5:7] = seat
            else:
                y = y - seat @ np.asarray(fit_seat_law)
            sigma = self.options.sigma_rest_nm
            a_rows.append(a / sigma)
            y_rows.append(y / sigma)
            kinds.append("rest_knee_nm")
        return np.vstack(a_rows), np.concatenate(y_rows), kinds

    def _rows(
        self, d: CalibrationData, blk: dict[str, NDArray[np.float64]], seat: NDArray[np.float64]
    ) -> list[tuple[str, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]]:
        o = self.options
        h_a = d.foot.ankle_height
        out = []
        reg = d.regressor
        if d.has_shear:
            out.append(("ankle_nm", reg[:, _MA], seat[:, _MA], d.y_ankle, o.sigma_ankle_nm))
            assert d.y_shear is not None
            out.append(("shear_n", reg[:, _FX], seat[:, _FX], d.y_shear, o.sigma_force_n))
        else:
            out.append(
                (
                    "ankle_nm",
                    reg[:, _MA] - h_a * reg[:, _FX],
                    seat[:, _MA] - h_a * seat[:, _FX],
                    d.y_ankle,
                    o.sigma_ankle_nm,
                )
            )
        out.append(("normal_n", reg[:, _FZ], seat[:, _FZ], d.y_normal, o.sigma_force_n))
        return out

    def solve_linear(
        self, p: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], list[str]]:
        """Linear unknowns at nonlinear `p`: returns ``(x, data residual, A, kinds)``."""
        fixed = None if self.options.fit_seat else self.balanced_seat(p)
        a, y, kinds = self.design(p, fixed)
        sigma = self.lin_sigma
        cols = np.arange(a.shape[1])
        if fixed is not None:
            cols = np.array([i for i in cols if i not in (5, 6)])
        a_s = a[:, cols] * sigma[cols]
        prior_rows = np.eye(cols.size)
        lhs = np.vstack([a_s, prior_rows])
        rhs = np.concatenate([y - a[:, cols] @ self.lin_prior[cols], np.zeros(cols.size)])
        dz, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
        lower = (self.lin_lower[cols] - self.lin_prior[cols]) / sigma[cols]
        if np.any(dz < lower):
            # physical bounds (positive masses, inertias, c_v): the bounded problem
            fit = lsq_linear(lhs, rhs, bounds=(lower, np.full(cols.size, np.inf)), method="bvls")
            dz = fit.x
        x = self.lin_prior.copy()
        x[cols] += dz * sigma[cols]
        if fixed is not None:
            x[5], x[6] = fixed
        resid = y - a @ x if fixed is None else y - a[:, cols] @ x[cols]
        return x, resid, a, kinds

    def balanced_seat(self, p: NDArray[np.float64]) -> tuple[float, float]:
        """``(c_v, c_h)`` of the balanced law at the prior's masses (the assumed-law case)."""
        body = self.prior.body.replace(
            l1=float(p[0]),
            l2=float(p[1]),
            phi1_0=self.data[0].seated_pose_rad[0],
            phi2_0=self.data[0].seated_pose_rad[1],
        )
        c_v, c_h, _ = Model(body, seat_clearance=self.prior.seat_clearance_m).seat_coefficients
        return float(c_v), float(c_h)

    def outer_residual(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        x, resid, _, _ = self.solve_linear(p)
        lin_prior = (x - self.lin_prior) / self.lin_sigma
        nl_prior = (p - self.nl_prior) / self.nl_sigma
        return np.concatenate([resid, lin_prior, nl_prior])


def _build(data: Sequence[CalibrationData], prior: Prior, options: Options) -> _Problem:
    body = prior.body
    pose = data[0].seated_pose_rad
    g = body.g
    seated = body.replace(phi1_0=pose[0], phi2_0=pose[1])
    c_v, c_h, h_so = Model(seated, seat_clearance=prior.seat_clearance_m).seat_coefficients
    lin_names = list(LINEAR)
    lin_prior = [body.m1, body.m2, body.m3, body.j1, body.j2, c_v, c_h]
    lin_sigma = [
        prior.mass_rel * body.m1,
        prior.mass_rel * body.m2,
        prior.mass_rel * body.m3,
        prior.inertia_rel * body.j1,
        prior.inertia_rel * body.j2,
        prior.seat_rel * abs(c_v),
        prior.seat_rel * max(abs(c_h), 0.1 * abs(c_v)),
    ]
    for k in range(len(data)):
        lin_names.append(f"cop_offset[{k}]")
        lin_prior.append(0.0)
        lin_sigma.append(prior.cop_offset_sigma_m)
    # physical lower bounds: masses and inertias above a tenth of the prior's, c_v >= 0
    lin_lower = np.array(
        [0.1 * v for v in lin_prior[:5]] + [0.0, -np.inf] + [-np.inf] * len(data)
    )
    nl_prior = np.array([body.l1, body.l2, h_so])
    nl_sigma = np.array(
        [prior.length_rel * body.l1, prior.length_rel * body.l2, prior.seat_off_sigma_m]
    )
    return _Problem(
        data=data,
        prior=prior,
        options=options,
        g=g,
        d_prior=np.array([body.d1, body.d2]),
        lin_names=lin_names,
        lin_prior=np.array(lin_prior),
        lin_sigma=np.array(lin_sigma),
        lin_lower=lin_lower,
        nl_prior=nl_prior,
        nl_sigma=nl_sigma,
        blocks=[{} for _ in data],
    )


def identify(
    data: CalibrationData | Sequence[CalibrationData],
    prior: Prior | None = None,
    options: Options | None = None,
) -> Identification:
    """Identify the wearer's model from one or more calibration recordings.

    Parameters
    ----------
    data : CalibrationData or sequence of CalibrationData
        The prepared recordings (one wearer, one seat, one insole); identified together, with a
        CoP offset each.
    prior : Prior, optional
        The physical prior (default: Table 1 "Ref." with the default widths).
    options : Options, optional
        Settings.

    Returns
    -------
    Identification
        The identified body, seat and offsets, and what the identifiability report needs.
    """
    recs = [data] if isinstance(data, CalibrationData) else list(data)
    if not recs:
        raise ConfigError("identify: no recording")
    pr = prior or Prior()
    opt = options or Options()
    prob = _build(recs, pr, opt)
    fit = least_squares(
        prob.outer_residual,
        prob.nl_prior,
        x_scale=prob.nl_sigma,
        method="lm",
        xtol=1e-12,
        ftol=1e-12,
    )
    p = fit.x
    x, resid, _, kinds = prob.solve_linear(p)
    kinds_arr = np.array(kinds)
    rms: dict[str, float] = {}
    scale = {
        "ankle_nm": opt.sigma_ankle_nm,
        "normal_n": opt.sigma_force_n,
        "shear_n": opt.sigma_force_n,
        "rest_knee_nm": opt.sigma_rest_nm,
    }
    for kind in scale:
        m = kinds_arr == kind
        if np.any(m):
            rms[kind] = float(np.sqrt(np.mean((resid[m] * scale[kind]) ** 2)))

    values = {n: float(v) for n, v in zip(prob.lin_names, x, strict=True)}
    values.update({n: float(v) for n, v in zip(NONLINEAR, p, strict=True)})
    if not opt.fit_seat:
        values["h_so"] = float(
            p[0] * math.sin(recs[0].seated_pose_rad[0])
            + p[1] * math.sin(recs[0].seated_pose_rad[1])
            + pr.seat_clearance_m
        )
    prior_values = {n: float(v) for n, v in zip(prob.lin_names, prob.lin_prior, strict=True)}
    prior_values.update({n: float(v) for n, v in zip(NONLINEAR, prob.nl_prior, strict=True)})
    all_names = list(prob.lin_names) + list(NONLINEAR)
    sig = np.concatenate([prob.lin_sigma, prob.nl_sigma])
    prior_sigmas = {n: float(s) for n, s in zip(all_names, sig, strict=True)}

    pose = recs[0].seated_pose_rad
    body: BodyParams | None
    problem = ""
    try:
        body = pr.body.replace(
            m1=values["m1"],
            m2=values["m2"],
            m3=values["m3"],
            j1=values["j1"],
            j2=values["j2"],
            l1=values["l1"],
            l2=values["l2"],
            phi1_0=pose[0],
            phi2_0=pose[1],
        )
    except ParameterError as exc:
        body = None
        problem = (
            f"identification gave a non-physical body ({exc}): "
            + ", ".join(f"{k} = {values[k]:.4g}" for k in ("m1", "m2", "m3", "j1", "j2"))
            + ": a bias the model cannot absorb (a CoP offset not estimated? a structural error?)"
        )
    seat_law = (values["c_v"], values["c_h"], values["h_so"])
    offsets = tuple(values[f"cop_offset[{k}]"] for k in range(len(recs)))
    if not opt.estimate_cop_offset:
        offsets = tuple(0.0 for _ in recs)
    notes = [f"{d.name}: {n}" for d in recs for n in d.notes]
    row_period = float(np.median(np.diff(recs[0].time_s)))
    independent = min(1.0, 2.0 * recs[0].smoothing.cutoff_hz * row_period)
    return Identification(
        body=body,
        seat_law=seat_law,
        cop_offsets_m=offsets,
        values=values,
        prior_values=prior_values,
        prior_sigmas=prior_sigmas,
        base_parameters=base_from_values(
            {**values, "d1": pr.body.d1, "d2": pr.body.d2}, pr.body.g
        ),
        residual_rms=rms,
        data=tuple(recs),
        recordings=tuple(d.name for d in recs),
        has_shear=all(d.has_shear for d in recs),
        options=opt,
        prior=pr,
        notes=notes,
        independent_fraction=independent,
        problem=problem,
    )


def with_prior_body(prior: Prior, body: BodyParams) -> Prior:
    """Return `prior` around another body (the Monte Carlo study's draws).

    Parameters
    ----------
    prior : Prior
        The widths to keep.
    body : BodyParams
        The new assumed body.

    Returns
    -------
    Prior
        The same widths around `body`.
    """
    return replace(prior, body=body)
