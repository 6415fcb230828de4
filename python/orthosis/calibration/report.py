r"""What a calibration could and could not tell: the identifiability report and the bias check.

**Excitation of the base parameters.** The inertial base parameters ``a11 a22 b g1 g2 w`` enter
the rows of the identification through the core's regressor; a motion excites them all when the
regressor's columns (scaled to unit norm) are far from dependent. The report's **condition
number** is ``s_max / s_min`` of that matrix, and a direction ``v_i`` (a right singular vector) is
**unexcited** when ``s_i / s_max`` is below ``1 / UNEXCITED_CONDITION``: there the prior, not the
recording, sets the estimate. The regressor is evaluated on angles smoothed harder
(``Smoothing.excitation_cutoff_hz``, 2 Hz) than for the fit: the encoders' noise, differentiated
twice, looks like independent accelerations and would make a degenerate motion look excited
(measured, Fig. 7 noise: condition number 55 at 8 Hz, 1.4e3 at 2 Hz, 8e8 without noise, for a
sit-to-stand on one time law). Measured at 2 Hz: about 11 for the thigh-leading calibration at any
noise up to 30 times Fig. 7's, 1.4e2 or more for one time law at up to 10 times; the weakest
direction of the latter is ``a11 + a22`` (with unit-norm columns: the accelerations of shank and
thigh are proportional).

**Formal uncertainty** of every identified quantity from the data alone, in the coordinates the
estimators depend on (the base parameters, ``c_v c_h h_SO``, ``l2`` through the seat, each CoP
offset; ``l1 = g b / g2`` follows from the base parameters): ``c (J^T J)^+`` with ``J`` the weighted
rows' Jacobian at the solution and ``c`` the residuals' variance against their weights, inflated by
the ratio of rows to independent rows (smoothed at ``f_c`` and sampled at ``f_s``, about
``2 f_c / f_s`` of them are independent). It describes noise, not bias; the errors of this method
are dominated by bias (smoothing, structural errors of the model), which the bias check looks for.

**Bias check.** Two recordings identified separately should agree within their noise: a
disagreement of a base parameter beyond :data:`BIAS_REL_LIMIT` (relative), of a length beyond
:data:`BIAS_LENGTH_LIMIT_M`, or of the seat-off height beyond :data:`BIAS_SEAT_OFF_LIMIT_M` flags a
bias (a CoP offset not estimated, a foot-geometry error, a structural error of the model). Two
recordings biased the same way agree and are not flagged: the check catches what differs between
recordings, not what they share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis._core import BodyParams, Model
from orthosis.calibration.data import CalibrationData
from orthosis.calibration.identify import (
    BASE_PARAMETER_NAMES,
    BASE_PARAMETER_UNITS,
    IDENTIFIED_BASE,
    UNITS,
    Identification,
    base_parameters,
)

#: A direction of the base parameters is unexcited when its singular value is below the largest
#: over this (between the measured 21 of the thigh-leading motion and 1.5e3 of one time law).
UNEXCITED_CONDITION = 100.0
#: The inertial base parameters the excitation is judged on, and their regressor columns.
EXCITATION_PARAMETERS: tuple[str, ...] = ("a11", "a22", "b", "g1", "g2", "w")
#: Base parameters of two recordings disagreeing by more than this (relative) flag a bias.
BIAS_REL_LIMIT = 0.02
#: Lengths of two recordings disagreeing by more than this flag a bias, m.
BIAS_LENGTH_LIMIT_M = 0.002
#: Seat-off heights of two recordings disagreeing by more than this flag a bias, m.
BIAS_SEAT_OFF_LIMIT_M = 0.005
#: Components below this share of a direction are not printed.
_COMPONENT_SHOWN = 0.1
#: The report's coordinates, in column order (then one CoP offset per recording).
REPORT_PARAMETERS: tuple[str, ...] = (
    "a11",
    "a22",
    "b",
    "g1",
    "g2",
    "w",
    "c_v",
    "c_h",
    "h_so",
    "l2",
)
_REGRESSOR_COLUMN = {"a11": 0, "a22": 1, "b": 2, "g1": 3, "g2": 4, "w": 7}
_MA, _MK, _FX, _FZ = 0, 1, 2, 3


@dataclass(frozen=True)
class Direction:
    """One weakly excited direction of the parameter space.

    Attributes
    ----------
    components : dict
        Parameter name to component (relative units), normalized so the largest is 1, largest
        first.
    ratio : float
        ``s_i / s_max``.
    """

    components: dict[str, float]
    ratio: float

    def describe(self) -> str:
        """One line: the combination and how weak it is."""
        terms = [
            f"{'+' if c >= 0 else '-'} {abs(c):.2f} {name}"
            for name, c in self.components.items()
            if abs(c) >= _COMPONENT_SHOWN
        ]
        combo = " ".join(terms).lstrip("+ ")
        return f"{combo} (s/s_max = {self.ratio:.1e}: set by the prior)"


@dataclass(frozen=True)
class Identifiability:
    """The identifiability report of one identification.

    Attributes
    ----------
    condition_number : float
        ``s_max / s_min`` of the inertial base parameters' regressor (unit-norm columns).
    singular_values : ndarray
        Its ``s_i / s_max``, largest first.
    unexcited : list of Direction
        Directions of the base parameters below ``1 / UNEXCITED_CONDITION``.
    std_rel : dict
        Formal relative standard deviation of each identified quantity from the data alone
        (noise only; ``inf`` along an unexcited direction); ``h_so`` and the CoP offsets in m.
    names : tuple of str
        The coordinates of :attr:`std_rel`.
    """

    condition_number: float
    singular_values: NDArray[np.float64]
    unexcited: list[Direction]
    std_rel: dict[str, float]
    names: tuple[str, ...]

    @property
    def all_excited(self) -> bool:
        """True when the recording excites every direction."""
        return not self.unexcited

    def to_dict(self) -> dict[str, Any]:
        """Return the report as plain data."""
        return {
            "condition_number": self.condition_number,
            "singular_values": [float(s) for s in self.singular_values],
            "unexcited": [
                {"components": d.components, "ratio": d.ratio, "description": d.describe()}
                for d in self.unexcited
            ],
            "std_rel": dict(self.std_rel),
        }


def _scales(ident: Identification, n_rec: int) -> NDArray[np.float64]:
    th = ident.base_parameters
    c_v, c_h, _ = ident.seat_law
    v = [th[n] for n in ("a11", "a22", "b", "g1", "g2", "w")]
    v += [abs(c_v), abs(c_h), 0.08, ident.values["l2"]]
    v += [0.01] * n_rec
    return np.array([abs(x) if x != 0.0 else 1.0 for x in v])


def jacobian(ident: Identification) -> tuple[NDArray[np.float64], tuple[str, ...]]:
    """Compute the weighted rows' Jacobian in the report's coordinates, scaled to magnitudes.

    Returns ``(jac, names)``: the Jacobian of ``ident``'s rows, ``(rows, parameters)``, and its
    column names (:data:`REPORT_PARAMETERS`, then ``cop_offset[k]``).
    """
    opt = ident.options
    c_v, c_h, h_so = ident.seat_law
    law = np.array([c_v, c_h])
    n_rec = len(ident.data)
    names = list(REPORT_PARAMETERS) + [f"cop_offset[{k}]" for k in range(n_rec)]
    n_par = len(names)
    body = ident.prior.body  # only its lengths are used, replaced below

    def seat(d: CalibrationData, l1: float, l2: float, h: float) -> NDArray[np.float64]:
        m = Model(body.replace(l1=l1, l2=l2), seat="fitted", seat_law=(0.0, 0.0, h))
        return m.seat_regressor(np.vstack([d.q, np.array(d.seated_pose_rad)]))

    blocks = []
    l1, l2 = ident.values["l1"], ident.values["l2"]
    for k, d in enumerate(ident.data):
        s0 = seat(d, l1, l2, h_so)
        nl = {}
        for name, (dl2, dh) in {"h_so": (0.0, 1e-5), "l2": (1e-5, 0.0)}.items():
            sp = seat(d, l1, l2 + dl2, h_so + dh)
            sm = seat(d, l1, l2 - dl2, h_so - dh)
            nl[name] = (sp - sm) @ law / (2e-5)
        h_a = d.foot.ankle_height
        reg = d.regressor
        rows: list[tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any], float, bool]]
        if d.has_shear:
            rows = [
                (reg[:, _MA], s0[:-1, _MA], {n: v[:-1, _MA] for n, v in nl.items()}, 0.0, True),
                (reg[:, _FX], s0[:-1, _FX], {n: v[:-1, _FX] for n, v in nl.items()}, 0.0, False),
            ]
        else:
            rows = [
                (
                    reg[:, _MA] - h_a * reg[:, _FX],
                    s0[:-1, _MA] - h_a * s0[:-1, _FX],
                    {n: v[:-1, _MA] - h_a * v[:-1, _FX] for n, v in nl.items()},
                    0.0,
                    True,
                )
            ]
        rows.append(
            (reg[:, _FZ], s0[:-1, _FZ], {n: v[:-1, _FZ] for n, v in nl.items()}, 0.0, False)
        )
        weights = [opt.sigma_ankle_nm] + ([opt.sigma_force_n] if d.has_shear else [])
        weights.append(opt.sigma_force_n)
        for (r, s, dnl, _, ankle), w in zip(rows, weights, strict=True):
            j = np.zeros((r.shape[0], n_par))
            for i, n in enumerate(REPORT_PARAMETERS[:6]):
                j[:, i] = r[:, _REGRESSOR_COLUMN[n]]
            j[:, 6:8] = s
            for i, n in enumerate(("h_so", "l2")):
                j[:, 8 + i] = dnl[n]
            if ankle and opt.estimate_cop_offset:
                j[:, 10 + k] = -d.normal_n
            blocks.append(j / w)
        # the seated knee rest condition
        j = np.zeros((1, n_par))
        rr = d.rest_regressor[_MK]
        for i, n in enumerate(REPORT_PARAMETERS[:6]):
            j[0, i] = rr[_REGRESSOR_COLUMN[n]]
        j[0, 6:8] = s0[-1, _MK]
        for i, n in enumerate(("h_so", "l2")):
            j[0, 8 + i] = nl[n][-1, _MK]
        blocks.append(j / opt.sigma_rest_nm)
    jac = np.vstack(blocks) * _scales(ident, n_rec)
    keep = [
        i
        for i, n in enumerate(names)
        if (opt.fit_seat or n not in ("c_v", "c_h", "h_so"))
        and (opt.estimate_cop_offset or not n.startswith("cop_offset"))
    ]
    return jac[:, keep], tuple(names[i] for i in keep)


def excitation(ident: Identification) -> tuple[float, NDArray[np.float64], list[Direction]]:
    """Condition number and unexcited directions of the inertial base parameters.

    Parameters
    ----------
    ident : Identification
        An identification.

    Returns
    -------
    condition_number : float
        ``s_max / s_min`` (unit-norm columns).
    ratios : ndarray
        ``s_i / s_max``, largest first.
    unexcited : list of Direction
        Directions below ``1 / UNEXCITED_CONDITION``.
    """
    opt = ident.options
    cols = [_REGRESSOR_COLUMN[n] for n in EXCITATION_PARAMETERS]
    blocks = []
    for d in ident.data:
        reg = d.excitation_regressor
        if d.has_shear:
            blocks += [reg[:, _MA] / opt.sigma_ankle_nm, reg[:, _FX] / opt.sigma_force_n]
        else:
            blocks.append((reg[:, _MA] - d.foot.ankle_height * reg[:, _FX]) / opt.sigma_ankle_nm)
        blocks.append(reg[:, _FZ] / opt.sigma_force_n)
    a = np.vstack(blocks)[:, cols]
    a = a / np.linalg.norm(a, axis=0)
    _, s, vt = np.linalg.svd(a, full_matrices=False)
    ratios = s / s[0]
    cond = float(s[0] / s[-1]) if s[-1] > 0.0 else float("inf")
    unexcited = []
    for i in np.flatnonzero(ratios < 1.0 / UNEXCITED_CONDITION):
        v = vt[i]
        v = v / v[int(np.argmax(np.abs(v)))]
        order = np.argsort(-np.abs(v))
        comps = {EXCITATION_PARAMETERS[j]: float(v[j]) for j in order}
        unexcited.append(Direction(comps, float(ratios[i])))
    return cond, ratios, unexcited


def identifiability(ident: Identification) -> Identifiability:
    """Compute the identifiability report of an identification.

    Parameters
    ----------
    ident : Identification
        The result of :func:`orthosis.calibration.identify`.

    Returns
    -------
    Identifiability
        Condition number, unexcited directions, formal uncertainty from the data alone.
    """
    cond, ratios, unexcited = excitation(ident)
    jac, names = jacobian(ident)
    opt = ident.options
    weights = {
        "ankle_nm": opt.sigma_ankle_nm,
        "normal_n": opt.sigma_force_n,
        "shear_n": opt.sigma_force_n,
    }
    kinds = [k for k in weights if k in ident.residual_rms]
    variance = sum((ident.residual_rms[k] / weights[k]) ** 2 for k in kinds) / max(len(kinds), 1)
    c = variance / ident.independent_fraction
    cov = c * np.linalg.pinv(jac.T @ jac, rcond=1e-12)
    scales = dict(zip(names, _scales(ident, len(ident.data)), strict=False))
    weak = {n for d in unexcited for n, v in d.components.items() if abs(v) >= 0.5}
    std = {}
    for j, n in enumerate(names):
        rel = float(np.sqrt(max(cov[j, j], 0.0)))
        if n in weak:
            std[n] = float("inf")
        elif n.startswith("cop_offset") or n == "h_so":
            std[n] = rel * scales[n]
        else:
            std[n] = rel
    return Identifiability(cond, ratios, unexcited, std, names)


@dataclass(frozen=True)
class BiasCheck:
    """Two identifications of the same wearer compared.

    Attributes
    ----------
    recordings : tuple of str
        The two recordings' names.
    relative : dict
        Base parameter name to ``(b - a) / a``.
    lengths_m : dict
        ``l1``, ``l2``, ``h_so`` to ``b - a``, m.
    cop_offsets_m : tuple of float
        Each recording's CoP offset, m.
    flagged : list of str
        What disagrees beyond the limits, one line each.
    """

    recordings: tuple[str, str]
    relative: dict[str, float]
    lengths_m: dict[str, float]
    cop_offsets_m: tuple[float, float]
    flagged: list[str]

    @property
    def consistent(self) -> bool:
        """True when nothing was flagged."""
        return not self.flagged

    def to_dict(self) -> dict[str, Any]:
        """Return the check as plain data."""
        return {
            "recordings": list(self.recordings),
            "relative": dict(self.relative),
            "lengths_m": dict(self.lengths_m),
            "cop_offsets_m": list(self.cop_offsets_m),
            "flagged": list(self.flagged),
            "consistent": self.consistent,
        }


def bias_check(a: Identification, b: Identification) -> BiasCheck:
    """Compare two identifications of the same wearer from different recordings.

    Parameters
    ----------
    a, b : Identification
        Each from one recording.

    Returns
    -------
    BiasCheck
        The disagreements and what is flagged.
    """
    rel = {
        n: (b.base_parameters[n] - a.base_parameters[n]) / a.base_parameters[n]
        for n in IDENTIFIED_BASE
    }
    lengths = {n: b.values[n] - a.values[n] for n in ("l1", "l2", "h_so")}
    flagged = [
        f"{n} differs by {100 * r:+.1f} % (limit {100 * BIAS_REL_LIMIT:.0f} %)"
        for n, r in rel.items()
        if abs(r) > BIAS_REL_LIMIT
    ]
    for n in ("l1", "l2"):
        if abs(lengths[n]) > BIAS_LENGTH_LIMIT_M:
            flagged.append(
                f"{n} differs by {1e3 * lengths[n]:+.1f} mm "
                f"(limit {1e3 * BIAS_LENGTH_LIMIT_M:.0f} mm)"
            )
    if abs(lengths["h_so"]) > BIAS_SEAT_OFF_LIMIT_M:
        flagged.append(
            f"h_so differs by {1e3 * lengths['h_so']:+.1f} mm "
            f"(limit {1e3 * BIAS_SEAT_OFF_LIMIT_M:.0f} mm)"
        )
    return BiasCheck(
        recordings=(a.recordings[0], b.recordings[0]),
        relative=rel,
        lengths_m=lengths,
        cop_offsets_m=(a.cop_offsets_m[0], b.cop_offsets_m[0]),
        flagged=flagged,
    )


def format_identification(
    ident: Identification,
    report: Identifiability,
    truth: BodyParams | None = None,
) -> str:
    """Format what ``orthosis calibrate`` prints: values, identifiability, warnings.

    Parameters
    ----------
    ident : Identification
        The identification.
    report : Identifiability
        Its report.
    truth : BodyParams, optional
        The true body (simulations only): adds the errors.

    Returns
    -------
    str
        Lines ending with a newline.
    """
    lines = [f"calibration from {', '.join(ident.recordings)}"]
    true_base = base_parameters(truth) if truth is not None else None
    lines.append("base parameters (what the estimators use):")
    for n in IDENTIFIED_BASE:
        v = ident.base_parameters[n]
        unit = BASE_PARAMETER_UNITS[BASE_PARAMETER_NAMES.index(n)]
        std = report.std_rel.get(n, float("nan"))
        std_text = "set by the prior" if math.isinf(std) else f"+-{100 * std:.2f} % (noise)"
        extra = ""
        if true_base is not None:
            extra = f"   error {100 * (v / true_base[n] - 1.0):+.2f} %"
        lines.append(f"  {n:<4} {v:>12.5g} {unit:<7} {std_text}{extra}")
    lines.append("lengths, seat, offsets:")
    for n in ("l1", "l2"):
        v = ident.values[n]
        extra = f"   error {1e3 * (v - getattr(truth, n)):+.2f} mm" if truth is not None else ""
        lines.append(f"  {n:<4} {1e3 * v:>10.1f} mm{extra}")
    c_v, c_h, h_so = ident.seat_law
    lines.append(f"  seat c_v {c_v:.5g} N/m^2, c_h {c_h:.5g} N/m^2, h_SO {1e3 * h_so:.1f} mm")
    for name, off in zip(ident.recordings, ident.cop_offsets_m, strict=True):
        lines.append(f"  CoP offset {1e3 * off:+.2f} mm ({name})")
    pose = np.degrees(ident.data[0].seated_pose_rad)
    lines.append(f"  seated pose ({pose[0]:.2f}, {pose[1]:.2f}) deg")
    lines.append("individual masses and inertias (fragile: differences of large numbers):")
    lines.append(
        "  "
        + ", ".join(f"{n} {ident.values[n]:.4g} {UNITS[n]}" for n in ("m1", "m2", "m3", "j1", "j2"))
    )
    rms = ", ".join(f"{k} {v:.3g}" for k, v in ident.residual_rms.items())
    lines.append(f"residual RMS: {rms}")
    lines.append(
        f"identifiability: condition number {report.condition_number:.3g} "
        f"(unexcited below 1/{UNEXCITED_CONDITION:g} of the strongest direction)"
    )
    for d in report.unexcited:
        lines.append(f"  warning: unexcited direction {d.describe()}")
    if report.all_excited:
        lines.append("  every base parameter is excited by the recording")
    for off, name in zip(ident.cop_offsets_m, ident.recordings, strict=True):
        if abs(off) > 0.005:
            lines.append(
                f"  warning: CoP offset {1e3 * off:+.1f} mm in {name}: check the insole's "
                "position against the ankle (estimated, so the parameters are not biased by it)"
            )
    for note in ident.notes:
        lines.append(f"  note: {note}")
    if not ident.physical:
        lines.append(f"  error: {ident.problem}")
    return "\n".join(lines) + "\n"


def format_bias(check: BiasCheck) -> str:
    """Format the bias check's lines of the printed report.

    Parameters
    ----------
    check : BiasCheck
        One check.

    Returns
    -------
    str
        Lines ending with a newline.
    """
    worst = max(check.relative, key=lambda k: abs(check.relative[k]))
    lines = [
        f"bias check ({check.recordings[0]} against {check.recordings[1]}, each alone): largest "
        f"disagreement {worst} {100 * check.relative[worst]:+.2f} %, l1 "
        f"{1e3 * check.lengths_m['l1']:+.2f} mm, l2 {1e3 * check.lengths_m['l2']:+.2f} mm, "
        f"h_SO {1e3 * check.lengths_m['h_so']:+.2f} mm"
    ]
    lines += [
        f"  warning: {f}: a bias (CoP offset, foot geometry, model error)" for f in check.flagged
    ]
    if check.consistent:
        lines.append("  consistent")
    return "\n".join(lines) + "\n"
