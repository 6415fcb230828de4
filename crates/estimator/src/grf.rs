//! Ground-reaction-force statics, eqs. (21)-(27), and the foot/insole geometry.
//!
//! Foot distances are positive toward the toe, which points to -x (the subject faces -x,
//! DESIGN.md section 3): the toe sensor lies at `x = -s_T`, the heel sensor at `x = +s_H`, the
//! sole at `z = -h_A`. The foot is static and fixed to the ground.

use crate::params::{BodyParams, ParamError};
use crate::settings::{Field, Rule, Settings};
use crate::Vector2;

/// Foot and insole geometry (DESIGN.md section 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootParams {
    /// Foot mass `m_Foot` (kg).
    pub mass_kg: f64,
    /// Height of the ankle above the sole `h_A` (m).
    pub ankle_height_m: f64,
    /// Toe sensor ahead of the ankle `s_T` (m).
    pub toe_m: f64,
    /// Heel sensor behind the ankle `s_H` (m).
    pub heel_m: f64,
    /// Foot centre of mass ahead of the ankle `s_CoM` (m).
    pub com_m: f64,
}

/// Ground reaction on the foot summarized at the centre of pressure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundReaction {
    /// Shear `F_GRF,x` (N), eq. (21).
    pub shear_n: f64,
    /// Normal force `F_GRF,z` (N), eq. (22).
    pub normal_n: f64,
    /// Centre of pressure `s_CoP` (m, toward the toe), eq. (23).
    pub cop_m: f64,
}

/// The four insole readings (N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsoleForces {
    /// Toe normal force `F_T,z` (N).
    pub toe_normal_n: f64,
    /// Heel normal force `F_H,z` (N).
    pub heel_normal_n: f64,
    /// Toe shear force `F_T,x` (N).
    pub toe_shear_n: f64,
    /// Heel shear force `F_H,x` (N).
    pub heel_shear_n: f64,
}

impl FootParams {
    /// The foot of DESIGN.md section 6: 1.45 kg, `h_A` 0.08 m, `s_T` 0.15 m, `s_H` 0.05 m,
    /// `s_CoM` 0.05 m.
    pub const DEFAULT: FootParams = FootParams {
        mass_kg: 1.45,
        ankle_height_m: 0.08,
        toe_m: 0.15,
        heel_m: 0.05,
        com_m: 0.05,
    };

    /// Validates a foot ([`Settings::validate`]): finite, non-negative mass and height, sensors on
    /// both sides of a sole of positive length.
    pub fn new(f: FootParams) -> Result<Self, ParamError> {
        f.validate().map(|()| f)
    }

    /// Centre of pressure, eq. (23) (m); NaN-free: `None` when the total normal force is zero.
    pub fn centre_of_pressure(&self, toe_normal_n: f64, heel_normal_n: f64) -> Option<f64> {
        let fz = toe_normal_n + heel_normal_n;
        if fz == 0.0 || !fz.is_finite() {
            return None;
        }
        Some((toe_normal_n * self.toe_m - heel_normal_n * self.heel_m) / fz)
    }

    /// Ankle torque, eq. (26): `M_A = F_x h_A - F_z s_CoP + m_Foot g s_CoM` (N m).
    #[inline]
    pub fn ankle_torque(&self, shear_n: f64, normal_n: f64, cop_m: f64, g: f64) -> f64 {
        shear_n * self.ankle_height_m - normal_n * cop_m + self.mass_kg * g * self.com_m
    }

    /// Eq. (26) from the insole readings directly: `F_z s_CoP = F_T,z s_T - F_H,z s_H` (eq. 23
    /// times eq. 22), defined even when the total normal force vanishes.
    #[inline]
    pub fn ankle_torque_from_insole(
        &self,
        shear_n: f64,
        toe_normal_n: f64,
        heel_normal_n: f64,
        g: f64,
    ) -> f64 {
        shear_n * self.ankle_height_m - (toe_normal_n * self.toe_m - heel_normal_n * self.heel_m)
            + self.mass_kg * g * self.com_m
    }

    /// The ground reaction that holds the static foot given the force of the foot on the shank
    /// `F_A` (N) and the ankle torque `M_A` (N m): eqs. (24)-(25) and (26) solved for `s_CoP`.
    /// `None` when the normal force vanishes (the CoP is undefined).
    pub fn ground_reaction(
        &self,
        ankle_force: &Vector2,
        ankle_torque_nm: f64,
        g: f64,
    ) -> Option<GroundReaction> {
        let shear_n = ankle_force.x;
        let normal_n = ankle_force.y + self.mass_kg * g;
        if normal_n == 0.0 || !normal_n.is_finite() {
            return None;
        }
        let cop_m = (shear_n * self.ankle_height_m + self.mass_kg * g * self.com_m
            - ankle_torque_nm)
            / normal_n;
        Some(GroundReaction {
            shear_n,
            normal_n,
            cop_m,
        })
    }

    /// Splits a ground reaction onto the toe and heel sensors, eqs. (22)-(23); the shear is split
    /// in proportion to the normal forces.
    pub fn split(&self, r: &GroundReaction) -> InsoleForces {
        let span = self.toe_m + self.heel_m;
        let toe_share = (r.cop_m + self.heel_m) / span;
        let heel_share = (self.toe_m - r.cop_m) / span;
        InsoleForces {
            toe_normal_n: r.normal_n * toe_share,
            heel_normal_n: r.normal_n * heel_share,
            toe_shear_n: r.shear_n * toe_share,
            heel_shear_n: r.shear_n * heel_share,
        }
    }
}

impl Default for FootParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The foot by name (the Python keywords); defaults [`FootParams::DEFAULT`].
impl Settings for FootParams {
    fn fields(&mut self, visit: &mut dyn FnMut(Field<'_>)) {
        use Rule::{Finite, NonNegative};
        let f = Field::float;
        visit(f(
            "mass",
            "Foot mass m_Foot (kg).",
            NonNegative,
            &mut self.mass_kg,
        ));
        let h = "Ankle height above the sole h_A (m).";
        visit(f("ankle_height", h, NonNegative, &mut self.ankle_height_m));
        visit(f(
            "toe",
            "Toe sensor ahead of the ankle s_T (m).",
            Finite,
            &mut self.toe_m,
        ));
        visit(f(
            "heel",
            "Heel sensor behind the ankle s_H (m).",
            Finite,
            &mut self.heel_m,
        ));
        let com = "Foot centre of mass ahead of the ankle s_CoM (m).";
        visit(f("com", com, Finite, &mut self.com_m));
    }

    fn check(&self) -> Result<(), ParamError> {
        if self.toe_m + self.heel_m <= 0.0 {
            return Err(ParamError::NotPositive("toe + heel"));
        }
        Ok(())
    }
}

/// The GRF estimator: ankle torque (26) and knee torque (27) from the insole and the ankle angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrfEstimator {
    foot: FootParams,
    m1: f64,
    l1: f64,
    g: f64,
    /// `J1 - m1 l1^2 / 2` (kg m^2): the corrected coefficient of `phi1''` in (27), DESIGN.md
    /// erratum 3.
    inertia_coefficient: f64,
    use_shear: bool,
    use_inertia: bool,
}

impl GrfEstimator {
    /// A GRF estimator with the shank parameters of `body`. `use_shear = false` ignores the shear
    /// readings (as an insole without shear sensing); `use_inertia` keeps the `phi1''` term of (27).
    pub fn new(body: &BodyParams, foot: FootParams, use_shear: bool, use_inertia: bool) -> Self {
        let p = body.values();
        Self {
            foot,
            m1: p.m1,
            l1: p.l1,
            g: p.g,
            inertia_coefficient: p.j1 - 0.5 * p.m1 * p.l1 * p.l1,
            use_shear,
            use_inertia,
        }
    }

    /// The foot geometry.
    pub fn foot(&self) -> &FootParams {
        &self.foot
    }

    /// `J1 - m1 l1^2 / 2` (kg m^2).
    pub fn inertia_coefficient(&self) -> f64 {
        self.inertia_coefficient
    }

    /// True when the `phi1''` term of (27) is used.
    pub fn uses_inertia(&self) -> bool {
        self.use_inertia
    }

    /// `[M_A, M_K]` (N m) from the insole readings, the ankle angle `phi1` (rad) and, for the
    /// inertia term, the shank's angular acceleration `phi1''` (rad/s^2), eqs. (21)-(27).
    #[inline]
    pub fn torques(&self, insole: &InsoleForces, phi1: f64, phi1_dd: f64) -> Vector2 {
        let shear = if self.use_shear {
            insole.toe_shear_n + insole.heel_shear_n
        } else {
            0.0
        };
        self.torques_with_shear(insole, shear, phi1, phi1_dd)
    }

    /// [`GrfEstimator::torques`] with the shear `F_GRF,x` (N) given by the caller (the insole's
    /// sum, or the model's where the insole has no shear sensing), instead of the readings'.
    #[inline]
    pub fn torques_with_shear(
        &self,
        insole: &InsoleForces,
        shear: f64,
        phi1: f64,
        phi1_dd: f64,
    ) -> Vector2 {
        let normal = insole.toe_normal_n + insole.heel_normal_n;
        let m_a = self.foot.ankle_torque_from_insole(
            shear,
            insole.toe_normal_n,
            insole.heel_normal_n,
            self.g,
        );
        // (24)-(25): force of the foot on the shank
        let f_ax = shear;
        let f_az = normal - self.foot.mass_kg * self.g;
        let (s1, c1) = libm::sincos(phi1);
        let mut m_k =
            m_a + f_ax * self.l1 * s1 - f_az * self.l1 * c1 + self.m1 * self.g * 0.5 * self.l1 * c1;
        if self.use_inertia {
            m_k -= self.inertia_coefficient * phi1_dd;
        }
        Vector2::new(m_a, m_k)
    }
}
