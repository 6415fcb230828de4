//! Body segment parameters (paper Table 1) with validated construction.

use core::fmt;

use crate::ranges::{ANKLE_ANGLE_RAD, KNEE_FLEXION_RAD};
use crate::settings::{Field, Rule, Settings};

/// Why a parameter set was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamError {
    /// The named value is NaN or infinite.
    NotFinite(&'static str),
    /// The named value must be strictly positive.
    NotPositive(&'static str),
    /// The named value must not be negative.
    Negative(&'static str),
    /// The named value lies outside its physically meaningful range.
    OutOfRange(&'static str),
    /// The named count is negative or larger than its field holds.
    Count {
        /// The field.
        name: &'static str,
        /// The largest value it holds.
        max: u64,
    },
    /// The first named value must be less than the second.
    Order {
        /// The value that must be smaller.
        lower: &'static str,
        /// The value that must be larger.
        upper: &'static str,
    },
    /// The named frequency is not below the Nyquist frequency `1 / (2 dt)` of the step.
    AboveNyquist(&'static str),
}

impl ParamError {
    /// The (first) field the error names.
    pub fn name(&self) -> &'static str {
        match *self {
            Self::NotFinite(n)
            | Self::NotPositive(n)
            | Self::Negative(n)
            | Self::OutOfRange(n)
            | Self::AboveNyquist(n) => n,
            Self::Count { name, .. } => name,
            Self::Order { lower, .. } => lower,
        }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotFinite(n) => write!(f, "parameter `{n}` must be finite"),
            Self::NotPositive(n) => write!(f, "parameter `{n}` must be positive"),
            Self::Negative(n) => write!(f, "parameter `{n}` must not be negative"),
            Self::OutOfRange(n) => write!(f, "parameter `{n}` is out of its physical range"),
            Self::Count { name, max } => {
                write!(f, "parameter `{name}` must be a whole number in 0..={max}")
            }
            Self::Order { lower, upper } => {
                write!(f, "parameter `{lower}` must be less than `{upper}`")
            }
            Self::AboveNyquist(n) => write!(
                f,
                "parameter `{n}` must be below the Nyquist frequency 1 / (2 dt) of the sample \
                 rate: lower it, or check dt (a time in ms read as s gives a 1000 times lower rate)"
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ParamError {}

/// Raw body parameter values (Table 1); validate them with [`BodyParams::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyValues {
    /// Shank mass `m1` (kg).
    pub m1: f64,
    /// Thigh mass `m2` (kg).
    pub m2: f64,
    /// Upper-body point mass at the hip `m3` (kg).
    pub m3: f64,
    /// Shank moment of inertia about the ankle `J1` (kg m^2).
    pub j1: f64,
    /// Thigh moment of inertia about its centre of mass `J2` (kg m^2).
    pub j2: f64,
    /// Shank length `l1` (m).
    pub l1: f64,
    /// Thigh length `l2` (m).
    pub l2: f64,
    /// Ankle damping `d1` (N m s/rad).
    pub d1: f64,
    /// Knee damping `d2` (N m s/rad).
    pub d2: f64,
    /// Gravitational acceleration `g` (m/s^2).
    pub g: f64,
    /// Seated shank angle `phi1,0` (rad).
    pub phi1_0: f64,
    /// Seated thigh angle `phi2,0` (rad).
    pub phi2_0: f64,
}

/// A validated body parameter set: finite, positive masses, inertias and lengths, non-negative
/// damping, positive gravity, and a seated pose with the shank off the horizontal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyParams(BodyValues);

const DEG: f64 = core::f64::consts::PI / 180.0;

/// Table 1's parameters by name; defaults (where a value may be left out) from "Ref.".
impl Settings for BodyValues {
    fn fields(&mut self, visit: &mut dyn FnMut(Field<'_>)) {
        use Rule::{NonNegative, Positive};
        let f = Field::float;
        visit(f("m1", "Shank mass (kg).", Positive, &mut self.m1).required());
        visit(f("m2", "Thigh mass (kg).", Positive, &mut self.m2).required());
        let m3 = "Upper-body point mass at the hip (kg).";
        visit(f("m3", m3, Positive, &mut self.m3).required());
        let j1 = "Shank moment of inertia about the ankle (kg m^2).";
        visit(f("j1", j1, Positive, &mut self.j1).required());
        let j2 = "Thigh moment of inertia about its centre of mass (kg m^2).";
        visit(f("j2", j2, Positive, &mut self.j2).required());
        visit(f("l1", "Shank length (m).", Positive, &mut self.l1).required());
        visit(f("l2", "Thigh length (m).", Positive, &mut self.l2).required());
        visit(f(
            "d1",
            "Ankle damping (N m s/rad).",
            NonNegative,
            &mut self.d1,
        ));
        visit(f(
            "d2",
            "Knee damping (N m s/rad).",
            NonNegative,
            &mut self.d2,
        ));
        visit(f(
            "g",
            "Gravitational acceleration (m/s^2).",
            Positive,
            &mut self.g,
        ));
        let p1 = "Seated shank angle phi1,0 (rad): within the ankle angle's physical range \
                  (INPUT_RANGES), off the horizontal (sin phi1,0 >= 0.1).";
        visit(f("phi1_0", p1, Rule::Finite, &mut self.phi1_0));
        let p2 = "Seated thigh angle phi2,0 (rad): within +-pi/2, with the knee flexion \
                  phi1,0 - phi2,0 within its physical range (INPUT_RANGES).";
        visit(f("phi2_0", p2, Rule::Finite, &mut self.phi2_0));
    }

    fn check(&self) -> Result<(), ParamError> {
        // The seated pose is a pose of the leg: the ankle angle within the ankle's physical range
        // and the knee flexion within the knee's, the inputs' ranges of `ranges` (one table for
        // the samples and the pose); an angle a full turn away is another number, not a pose.
        // The seat model (19) needs cot(phi1,0): the seated shank must not lie flat either.
        if !ANKLE_ANGLE_RAD.contains(self.phi1_0) || libm::sin(self.phi1_0) < 0.1 {
            return Err(ParamError::OutOfRange("phi1_0"));
        }
        if libm::fabs(self.phi2_0) > core::f64::consts::FRAC_PI_2
            || !KNEE_FLEXION_RAD.contains(self.phi1_0 - self.phi2_0)
        {
            return Err(ParamError::OutOfRange("phi2_0"));
        }
        Ok(())
    }
}

impl BodyParams {
    /// Table 1, column "Ref." (a 100 kg subject after Nigg and Herzog, 1995).
    pub const REFERENCE: BodyValues = BodyValues {
        m1: 4.0,
        m2: 10.3,
        m3: 35.7,
        j1: 0.367,
        j2: 0.551,
        l1: 0.5,
        l2: 0.5,
        d1: 0.0,
        d2: 0.0,
        g: 9.81,
        phi1_0: 100.0 * DEG,
        phi2_0: 5.0 * DEG,
    };

    /// Table 1, column "Mod." (the reference randomly modified by up to +-20 %).
    pub const MODIFIED: BodyValues = BodyValues {
        m1: 4.36,
        m2: 11.35,
        m3: 32.5,
        j1: 0.393,
        j2: 0.585,
        l1: 0.55,
        l2: 0.59,
        d1: 0.0,
        d2: 0.0,
        g: 9.81,
        phi1_0: 97.5 * DEG,
        phi2_0: 4.76 * DEG,
    };

    /// Validates a parameter set ([`BodyValues`]' rules and checks, [`Settings::validate`]).
    pub fn new(v: BodyValues) -> Result<Self, ParamError> {
        v.validate().map(|()| Self(v))
    }

    /// Table 1 "Ref.".
    pub fn reference() -> Self {
        Self(Self::REFERENCE)
    }

    /// Table 1 "Mod.".
    pub fn modified() -> Self {
        Self(Self::MODIFIED)
    }

    /// The validated values.
    pub fn values(&self) -> &BodyValues {
        &self.0
    }

    /// The same parameters with another seated pose (rad); validated.
    pub fn with_seated_pose(&self, phi1_0: f64, phi2_0: f64) -> Result<Self, ParamError> {
        Self::new(BodyValues {
            phi1_0,
            phi2_0,
            ..self.0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_validate() {
        assert!(BodyParams::new(BodyParams::REFERENCE).is_ok());
        assert!(BodyParams::new(BodyParams::MODIFIED).is_ok());
    }

    #[test]
    fn rejects_bad_values() {
        let bad = BodyValues {
            m1: -1.0,
            ..BodyParams::REFERENCE
        };
        assert_eq!(BodyParams::new(bad), Err(ParamError::NotPositive("m1")));
        let nan = BodyValues {
            l2: f64::NAN,
            ..BodyParams::REFERENCE
        };
        assert_eq!(BodyParams::new(nan), Err(ParamError::NotFinite("l2")));
        let damp = BodyValues {
            d2: -0.1,
            ..BodyParams::REFERENCE
        };
        assert_eq!(BodyParams::new(damp), Err(ParamError::Negative("d2")));
        let flat = BodyValues {
            phi1_0: 0.0,
            ..BodyParams::REFERENCE
        };
        assert_eq!(BodyParams::new(flat), Err(ParamError::OutOfRange("phi1_0")));
    }

    #[test]
    fn the_seated_pose_is_within_the_joints_ranges() {
        let pose = |phi1_0: f64, phi2_0: f64| {
            BodyParams::new(BodyValues {
                phi1_0,
                phi2_0,
                ..BodyParams::REFERENCE
            })
        };
        // 400 deg is 40 deg a turn further on: sin() alone accepted it, the ankle's range does not
        assert_eq!(
            pose(400.0 * DEG, 5.0 * DEG),
            Err(ParamError::OutOfRange("phi1_0"))
        );
        assert_eq!(
            pose(-400.0 * DEG, 5.0 * DEG),
            Err(ParamError::OutOfRange("phi1_0"))
        );
        assert!(pose(40.0 * DEG, 5.0 * DEG).is_ok());
        // the knee flexion phi1_0 - phi2_0 beyond the knee's range (2.9 rad, 166 deg)
        let too_flexed = 100.0 * DEG - (KNEE_FLEXION_RAD.hi + 0.01);
        assert!(too_flexed.abs() < core::f64::consts::FRAC_PI_2);
        assert_eq!(
            pose(100.0 * DEG, too_flexed),
            Err(ParamError::OutOfRange("phi2_0"))
        );
        let hyper = 30.0 * DEG - (KNEE_FLEXION_RAD.lo - 0.01);
        assert!(hyper < core::f64::consts::FRAC_PI_2);
        assert_eq!(
            pose(30.0 * DEG, hyper),
            Err(ParamError::OutOfRange("phi2_0"))
        );
    }
}
