"""Subject parameters from body mass and height, through published anthropometric tables.

Source: D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley, 2009,
chapter 4: Table 4.1 (segment masses as fractions of body mass, centre-of-mass locations and radii
of gyration as fractions of segment length, after Dempster 1955) and Fig. 4.1 (segment lengths as
fractions of body height, after Drillis and Contini 1966). The values used:

==========  =============  ============================  =====================================
segment     mass / M       length / H                    radius of gyration / segment length
==========  =============  ============================  =====================================
foot        0.0145         ankle height 0.039            (not needed: the foot is static)
leg/shank   0.0465         knee 0.285 - ankle 0.039      0.643 about the distal end (ankle)
thigh       0.100          hip 0.530 - knee 0.285        0.323 about the centre of mass
HAT         0.678          (head, arms and trunk)
==========  =============  ============================  =====================================

The mapping onto the paper's model (eqs. 1-4, one leg, the two legs moving symmetrically):

- ``m1`` = shank mass ``0.0465 M``; ``l1`` = knee height - ankle height ``= 0.246 H``; ``J1`` about
  the ankle (the paper's ``Theta_1`` is about the ankle) ``= m1 (0.643 l1)^2``.
- ``m2`` = thigh mass ``0.100 M``; ``l2`` = hip height - knee height ``= 0.245 H``; ``J2`` about the
  thigh's centre of mass ``= m2 (0.323 l2)^2``.
- ``m3`` = the point mass at the hip = one leg's share of the body mass above the hips: half of
  HAT, ``0.339 M``. With Winter's fractions (which sum to one) this is exactly
  ``M / 2 - m1 - m2 - m_foot``: each leg carries half the upper body, its own thigh and shank, and
  its foot rests on the ground (the foot's mass is in :class:`orthosis.FootParams`). The paper's
  100 kg subject (Table 1 "Ref.", after Nigg and Herzog) has ``m1 + m2 + m3 = M / 2`` exactly, i.e.
  its ``m3 = 35.7 kg`` also holds the foot's 1.45 kg; for ``M = 100 kg`` this table gives
  ``m1, m2, m3 = 4.65, 10.0, 33.9 kg``.
- The model puts each segment's centre of mass at mid-length (eq. 1), where Winter finds it at 0.433
  of the length from the proximal end; the inertias are taken about the points the model uses (the
  ankle for ``J1``, the centre of mass for ``J2``) from Winter's radii, so the rotational inertia of
  each segment is right and only its gravity lever arm carries the mid-length simplification.
- Foot: ``m_foot = 0.0145 M``, ankle height ``h_A = 0.039 H``; the insole cells' positions (toe,
  heel) and the foot's centre of mass ahead of the ankle are properties of the shoe and the insole,
  not of the table: they default to DESIGN.md section 6's 0.15 m, 0.05 m and 0.05 m and should be
  measured.
- Damping 0, ``g = 9.81 m/s^2``; the seated angles default to the paper's (100, 5) deg: measure them
  (or use the estimators' seat calibration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from orthosis._core import BodyParams, FootParams
from orthosis.errors import ParameterError

#: The core's defaults of what the anthropometry does not derive: the seated pose and the insole.
_POSE = BodyParams.reference()
_INSOLE = FootParams()

#: Winter (2009) Table 4.1: segment mass fractions of body mass.
SHANK_MASS_FRACTION = 0.0465
THIGH_MASS_FRACTION = 0.100
FOOT_MASS_FRACTION = 0.0145
HAT_MASS_FRACTION = 0.678
#: Winter (2009) Fig. 4.1: joint heights as fractions of body height.
HIP_HEIGHT_FRACTION = 0.530
KNEE_HEIGHT_FRACTION = 0.285
ANKLE_HEIGHT_FRACTION = 0.039
#: Winter (2009) Table 4.1: radii of gyration as fractions of segment length.
SHANK_GYRATION_DISTAL = 0.643
THIGH_GYRATION_COM = 0.323


@dataclass(frozen=True)
class Subject:
    """A subject's model parameters derived from body mass and height.

    Attributes
    ----------
    body : orthosis.BodyParams
        Masses, inertias and lengths of one leg (paper Table 1's quantities).
    foot : orthosis.FootParams
        Foot mass and ankle height from the table; insole geometry as given.
    body_mass_kg : float
        Body mass the parameters were derived from, kg.
    height_m : float
        Body height the parameters were derived from, m.
    """

    body: BodyParams
    foot: FootParams
    body_mass_kg: float
    height_m: float


def subject_from_anthropometry(
    body_mass_kg: float,
    height_m: float,
    phi1_0_deg: float = math.degrees(_POSE.phi1_0),
    phi2_0_deg: float = math.degrees(_POSE.phi2_0),
    toe_m: float = _INSOLE.toe,
    heel_m: float = _INSOLE.heel,
    foot_com_m: float = _INSOLE.com,
) -> Subject:
    """Derive one leg's model parameters from body mass and height (Winter 2009, module docstring).

    Parameters
    ----------
    body_mass_kg : float
        Body mass M, kg (20 to 300).
    height_m : float
        Body height H, m (1.0 to 2.5).
    phi1_0_deg, phi2_0_deg : float
        Seated shank and thigh angles the seat model assumes, degrees.
    toe_m, heel_m : float
        Insole toe cell ahead of and heel cell behind the ankle, m.
    foot_com_m : float
        Foot centre of mass ahead of the ankle, m.

    Returns
    -------
    Subject
        The body and foot parameters.
    """
    if not (math.isfinite(body_mass_kg) and 20.0 <= body_mass_kg <= 300.0):
        raise ParameterError(f"body mass must be within 20..300 kg, got {body_mass_kg}")
    if not (math.isfinite(height_m) and 1.0 <= height_m <= 2.5):
        raise ParameterError(f"height must be within 1.0..2.5 m, got {height_m}")
    m1 = SHANK_MASS_FRACTION * body_mass_kg
    m2 = THIGH_MASS_FRACTION * body_mass_kg
    m3 = 0.5 * HAT_MASS_FRACTION * body_mass_kg
    l1 = (KNEE_HEIGHT_FRACTION - ANKLE_HEIGHT_FRACTION) * height_m
    l2 = (HIP_HEIGHT_FRACTION - KNEE_HEIGHT_FRACTION) * height_m
    body = BodyParams(
        m1=m1,
        m2=m2,
        m3=m3,
        j1=m1 * (SHANK_GYRATION_DISTAL * l1) ** 2,
        j2=m2 * (THIGH_GYRATION_COM * l2) ** 2,
        l1=l1,
        l2=l2,
        phi1_0=math.radians(phi1_0_deg),
        phi2_0=math.radians(phi2_0_deg),
    )
    foot = FootParams(
        mass=FOOT_MASS_FRACTION * body_mass_kg,
        ankle_height=ANKLE_HEIGHT_FRACTION * height_m,
        toe=toe_m,
        heel=heel_m,
        com=foot_com_m,
    )
    return Subject(body=body, foot=foot, body_mass_kg=body_mass_kg, height_m=height_m)
