"""Physical ranges of the inputs: implausible values are an error, not an estimate.

The ranges and thresholds have one home, the core (``crates/estimator/src/ranges.rs``, read here
as ``orthosis._core.INPUT_RANGES``), and the quiet-load rule one implementation there
(``_core.quiet_load_check``), which ``Estimator.run`` applies to its batch too. Each check names the
column (as the file calls it), the line and the likely cause:

* an angle in a ``_rad`` column outside its range (ankle 0..pi, knee flexion -0.6..2.9 rad) and
  larger than 2 pi in magnitude: "values look like degrees"; an ankle angle in a ``_deg`` column
  whose block median is below pi: "values look like radians";
* a force beyond six times the leg's weight (at least 5 kN): out of range;
* in every 0.25 s window of a block with every input valid and both angles steady to 1 deg:

  - standing still (the knee within 20 deg of straight, the shank within 15 deg of upright), the
    insole's total normal force must be at least a quarter and at most three times the leg's share
    of the body weight (``m1 + m2 + m3 + m_foot`` times g, about half the body weight): below,
    "forces look like kg" (or the body mass is wrong), above, the body mass or the force unit is
    wrong;
  - sitting still (the knee flexion within 60..120 deg, the shank within 60..130 deg), it must be
    at least 0.05 of that share, or "forces look like kg". The rule from the model: seated, the
    foot carries the shank, the foot and the half of the thigh the seat does not, ``(m1 + m2/2 +
    m_foot) g`` (erratum 2): 104 N with Table 1 "Ref." (``orthosis simulate --scenario noise
    --record`` reads 103 N on the insole), 0.206 leg shares (504.7 N); with the whole thigh on the
    seat it would still carry the shank and the foot, ``(m1 + m_foot) g`` = 53.5 N, 0.106 leg
    shares. The bound is half of that, 0.05: the margin covers a foot partly unloaded and body
    parameters 2x off, while forces in kg (10.5 N, 0.021 leg shares) are 2.4 times below it. A foot
    off the ground while seated reads as kg too (the message says so);

  - in either posture a negative load is not kg but the sign: compression is positive here,
    while a force plate's export gives the reaction on the body or the plate with the other sign
    ("the forces are negative: negate them").
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from orthosis import _core
from orthosis.errors import PlausibilityError

if TYPE_CHECKING:
    from orthosis.io.stream import RecordingStream, StreamBlock

__all__ = ["ANGLE_RANGES_RAD", "Checker"]

#: The core's ranges and thresholds (``orthosis._core.INPUT_RANGES``).
RANGES = _core.INPUT_RANGES


def _pair(name: str) -> tuple[float, float]:
    v = RANGES[name]
    assert isinstance(v, tuple)
    return v


def _number(name: str) -> float:
    v = RANGES[name]
    assert isinstance(v, float)
    return v


#: Physical range of each angle input (rad), from the core.
ANGLE_RANGES_RAD = {name: _pair(name) for name in ("ankle_angle_rad", "knee_flexion_rad")}


class Checker:
    """The checks of one stream.

    Parameters
    ----------
    stream : RecordingStream
        The stream whose blocks are checked (its column names, rate and subject).
    """

    def __init__(self, stream: RecordingStream) -> None:
        self.path = stream.path
        self.dt_s = stream.dt_s
        self.angles = stream.angle_columns
        self.total_form = stream.total_form
        self.leg_weight_n = stream.options.leg_weight_n
        self.theirs = {ours: theirs for theirs, ours in stream.options.columns.items()}

    def _name(self, ours: str) -> str:
        theirs = self.theirs.get(ours)
        return f"{ours!r} (the file's {theirs!r})" if theirs else repr(ours)

    def check(self, b: StreamBlock) -> None:
        """Raise :class:`orthosis.PlausibilityError` for the first implausible value.

        Parameters
        ----------
        b : StreamBlock
            The block.
        """
        for j, (name, deg) in enumerate(self.angles):
            ours = ("ankle_angle_rad", "knee_flexion_rad")[j]
            lo, hi = ANGLE_RANGES_RAD[ours]
            v = b.samples[:, j]
            ok = b.valid[:, j]
            bad = ok & ((v < lo) | (v > hi))
            if bad.any():
                i = int(np.argmax(bad))
                shown = math.degrees(v[i]) if deg else v[i]
                unit = "deg" if deg else "rad"
                cause = (
                    "values look like degrees (use the _deg column name)"
                    if not deg and abs(v[i]) > _number("degrees_above_rad")
                    else f"outside {lo:.2f}..{hi:.2f} rad"
                )
                raise PlausibilityError(
                    f"{self.path}:{b.line[i]}: column {self._name(name)}: {shown:g} {unit}: {cause}"
                )
            if deg and j == 0 and ok.sum() >= 10 and float(np.median(np.degrees(v[ok]))) < math.pi:
                i = int(np.argmax(ok))
                raise PlausibilityError(
                    f"{self.path}:{b.line[i]}: column {self._name(name)}: the ankle angle's median "
                    f"is {np.median(np.degrees(v[ok])):.3g} deg: values look like radians "
                    "(use the _rad column name)"
                )
        forces = b.samples[:, 2:6]
        per_leg = _number("force_limit_leg_weights") * (self.leg_weight_n or 0.0)
        limit = max(_number("force_limit_min_n"), per_leg)
        bad = b.valid[:, 2:3] & (np.abs(forces) > limit)
        if bad.any():
            i, j = (int(x) for x in np.unravel_index(int(np.argmax(bad)), bad.shape))
            name = ("toe_normal_n", "heel_normal_n", "toe_shear_n", "heel_shear_n")[j]
            if self.total_form:
                name = "normal_force_n" if j < 2 else "shear_force_n"
            raise PlausibilityError(
                f"{self.path}:{b.line[i]}: column {self._name(name)}: {forces[i, j]:g} N is beyond "
                f"{limit:g} N: not a force in N (mN? a raw sensor count?)"
            )
        self._standing(b)

    def _standing(self, b: StreamBlock) -> None:
        """Run the core's quiet-load check (standing and sitting still) over the block."""
        if self.leg_weight_n is None:
            return
        hit = _core.quiet_load_check(b.samples, b.valid, self.dt_s, self.leg_weight_n)
        if hit is None:
            return
        posture, i, j, load, frac, low = hit
        first = b.line[i]
        last = b.line[j]
        weight = self.leg_weight_n
        name = "normal_force_n" if self.total_form else "toe_normal_n + heel_normal_n"
        if load < 0:
            raise PlausibilityError(
                f"{self.path}:{first}-{last}: {name}: {posture} still, the insole carries "
                f"{load:.1f} N: the forces are negative, but compression is positive here (a "
                "force plate's reaction sign?): negate them"
            )
        if posture == "sitting":
            raise PlausibilityError(
                f"{self.path}:{first}-{last}: {name}: sitting still, the insole carries "
                f"{load:.1f} N, {100 * frac:.1f} % of the leg's share of the body weight "
                f"({weight:.0f} N), below {100 * _number('sitting_load_min_leg_weights'):.0f} %: "
                "the forces look like kg (multiply by 9.81), or the foot is off the ground"
            )
        cause = (
            "the forces look like kg (multiply by 9.81), or the body mass is wrong"
            if low
            else "the body mass is too low for these forces, or they are not in N"
        )
        raise PlausibilityError(
            f"{self.path}:{first}-{last}: {name}: standing still, the insole carries "
            f"{load:.1f} N, {100 * frac:.0f} % of the leg's share of the body weight "
            f"({weight:.0f} N): {cause}"
        )
