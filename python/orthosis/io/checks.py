"""Physical ranges of the inputs: implausible values are an error, not an estimate.

Each check names the column (as the file calls it), the line and the likely cause:

* an angle in a ``_rad`` column outside its range (ankle 0..pi, knee flexion -0.6..2.9 rad) and
  larger than 2 pi in magnitude: "values look like degrees"; an ankle angle in a ``_deg`` column
  whose block median is below pi: "values look like radians";
* a force beyond six times the leg's weight (at least 5 kN): out of range;
* while standing still (every 0.25 s window with the knee within 20 deg of straight, the shank
  within 15 deg of upright and both angles steady to 1 deg), the insole's total normal force must be
  at least a quarter and at most three times the leg's share of the body weight (``m1 + m2 + m3 +
  m_foot`` times g, about half the body weight): below, "forces look like kg" (or the body mass is
  wrong), above, the body mass or the force unit is wrong.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from orthosis.errors import PlausibilityError

if TYPE_CHECKING:
    from orthosis.io.stream import RecordingStream, StreamBlock

__all__ = ["ANGLE_RANGES_RAD", "Checker"]

#: Physical range of each angle input (rad).
ANGLE_RANGES_RAD = {"ankle_angle_rad": (0.0, math.pi), "knee_flexion_rad": (-0.6, 2.9)}
#: Quiet-standing window (s) and its criteria.
QUIET_WINDOW_S = 0.25
STANDING_KNEE_RAD = math.radians(20.0)
STANDING_ANKLE_RAD = (math.radians(75.0), math.radians(105.0))
STEADY_RAD = math.radians(1.0)
STANDING_LOAD_FRACTION = (0.25, 3.0)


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
                    if not deg and abs(v[i]) > 2 * math.pi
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
        limit = max(5000.0, 6.0 * (self.leg_weight_n or 0.0))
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
        if self.leg_weight_n is None:
            return
        w = max(10, round(QUIET_WINDOW_S / self.dt_s))
        n = b.samples.shape[0] // w
        if n == 0:
            return
        s = b.samples[: n * w].reshape(n, w, 6)
        ok = b.valid[: n * w].reshape(n, w, 3).all(axis=(1, 2))
        ankle, knee = s[:, :, 0], s[:, :, 1]
        quiet = (
            ok
            & (np.abs(knee).max(axis=1) < STANDING_KNEE_RAD)
            & (ankle.min(axis=1) > STANDING_ANKLE_RAD[0])
            & (ankle.max(axis=1) < STANDING_ANKLE_RAD[1])
            & (np.ptp(ankle, axis=1) < STEADY_RAD)
            & (np.ptp(knee, axis=1) < STEADY_RAD)
        )
        if not quiet.any():
            return
        load = (s[:, :, 2] + s[:, :, 3]).mean(axis=1)
        lo, hi = STANDING_LOAD_FRACTION
        weight = self.leg_weight_n
        for i in np.flatnonzero(quiet):
            frac = load[i] / weight
            if lo <= frac <= hi:
                continue
            first = b.line[i * w]
            last = b.line[i * w + w - 1]
            cause = (
                "the forces look like kg (multiply by 9.81), or the body mass is wrong"
                if frac < lo
                else "the body mass is too low for these forces, or they are not in N"
            )
            name = "normal_force_n" if self.total_form else "toe_normal_n + heel_normal_n"
            raise PlausibilityError(
                f"{self.path}:{first}-{last}: {name}: standing still, the insole carries "
                f"{load[i]:.1f} N, {100 * frac:.0f} % of the leg's share of the body weight "
                f"({weight:.0f} N): {cause}"
            )
