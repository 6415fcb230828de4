//! Seat forces, eqs. (16)-(19).
//!
//! Below the seat-off height `h_SO` the seat pushes with `F_v = c_v (s3z - h_SO)^2` vertically at
//! the hip and `F_h = c_h (s3z - h_SO)^2` horizontally at the knee (toward -x for `F_h > 0`);
//! above it both vanish. Both forces and their first derivatives are continuous at `h_SO`.

use crate::params::{BodyParams, ParamError};
use crate::settings::labelled;

/// How `c_h` of eq. (19) is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeatKind {
    /// `c_h = (m1/2 + m2/2) g cot(phi1,0) / (z3,0 - h_SO)^2`: both joint torques vanish in the
    /// seated pose (DESIGN.md erratum 2). The default.
    Balanced,
    /// Eq. (19) as printed, `arctan(phi1,0)` with `phi1,0` in radians: leaves about -42.4 N m at
    /// the ankle while seated (Ref parameters). For comparison only.
    Literal,
    /// No seat at all (free double pendulum).
    None,
    /// Coefficients given directly ([`SeatLaw`]), e.g. fitted to a calibration recording; they do
    /// not depend on the body or its seated pose. Build it with [`SeatModel::from_law`].
    Fitted,
}

/// A seat law of the form (16)-(17) given by its coefficients, not derived from a body: what the
/// identification of a calibration recording fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeatLaw {
    /// Vertical coefficient `c_v` (N/m^2), `>= 0`.
    pub vertical_n_per_m2: f64,
    /// Horizontal coefficient `c_h` (N/m^2), either sign (negative for a shank leaning back).
    pub horizontal_n_per_m2: f64,
    /// Seat-off height `h_SO` of the hip (m).
    pub seat_off_height_m: f64,
}

impl SeatLaw {
    /// From `[c_v, c_h, h_SO]` (the order of `EstimatorConfig::seat_law`).
    pub const fn from_array(a: [f64; 3]) -> Self {
        let [vertical_n_per_m2, horizontal_n_per_m2, seat_off_height_m] = a;
        Self {
            vertical_n_per_m2,
            horizontal_n_per_m2,
            seat_off_height_m,
        }
    }

    /// As `[c_v, c_h, h_SO]`.
    pub const fn to_array(&self) -> [f64; 3] {
        [
            self.vertical_n_per_m2,
            self.horizontal_n_per_m2,
            self.seat_off_height_m,
        ]
    }
}

labelled!(SeatKind, "seat", {
    Balanced => "balanced",
    Literal => "literal",
    None => "none",
    Fitted => "fitted",
});

/// The seat of one model, built from that model's own parameters and seated pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeatModel {
    kind: SeatKind,
    /// Vertical coefficient `c_v` (N/m^2), eq. (18).
    c_v: f64,
    /// Horizontal coefficient `c_h` (N/m^2), eq. (19).
    c_h: f64,
    /// Seat-off height `h_SO` (m).
    h_so: f64,
}

/// Seat forces and their derivatives with respect to the hip height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeatForces {
    /// Vertical force at the hip `F_v` (N).
    pub vertical_n: f64,
    /// Horizontal force at the knee `F_h` (N), toward -x when positive.
    pub horizontal_n: f64,
    /// `dF_v / ds3z` (N/m).
    pub d_vertical: f64,
    /// `dF_h / ds3z` (N/m).
    pub d_horizontal: f64,
}

impl SeatModel {
    /// Builds the seat from the body's parameters and seated pose, with `h_SO = z3,0 +
    /// clearance_m`, eqs. (18)-(19).
    pub fn new(body: &BodyParams, kind: SeatKind, clearance_m: f64) -> Result<Self, ParamError> {
        if !clearance_m.is_finite() {
            return Err(ParamError::NotFinite("seat_clearance"));
        }
        if clearance_m <= 0.0 {
            return Err(ParamError::NotPositive("seat_clearance"));
        }
        let b = body.values();
        let z30 = b.l1 * libm::sin(b.phi1_0) + b.l2 * libm::sin(b.phi2_0);
        let h_so = z30 + clearance_m;
        let d2 = clearance_m * clearance_m;
        let c_v = (0.5 * b.m2 + b.m3) * b.g / d2;
        let w = (0.5 * b.m1 + 0.5 * b.m2) * b.g / d2;
        let c_h = match kind {
            SeatKind::Balanced => w * libm::cos(b.phi1_0) / libm::sin(b.phi1_0),
            SeatKind::Literal => w * libm::atan(b.phi1_0),
            SeatKind::None => 0.0,
            // A fitted seat's coefficients do not come from a body.
            SeatKind::Fitted => return Err(ParamError::OutOfRange("seat (fitted needs seat_law)")),
        };
        let (c_v, h_so) = match kind {
            SeatKind::None => (0.0, f64::NEG_INFINITY),
            _ => (c_v, h_so),
        };
        Ok(Self {
            kind,
            c_v,
            c_h,
            h_so,
        })
    }

    /// A seat with the given coefficients ([`SeatKind::Fitted`]): finite, `c_v >= 0`.
    pub fn from_law(law: &SeatLaw) -> Result<Self, ParamError> {
        for (name, x) in [
            ("seat_law.vertical", law.vertical_n_per_m2),
            ("seat_law.horizontal", law.horizontal_n_per_m2),
            ("seat_law.seat_off_height", law.seat_off_height_m),
        ] {
            if !x.is_finite() {
                return Err(ParamError::NotFinite(name));
            }
        }
        if law.vertical_n_per_m2 < 0.0 {
            return Err(ParamError::Negative("seat_law.vertical"));
        }
        Ok(Self {
            kind: SeatKind::Fitted,
            c_v: law.vertical_n_per_m2,
            c_h: law.horizontal_n_per_m2,
            h_so: law.seat_off_height_m,
        })
    }

    /// The coefficients as a [`SeatLaw`] (`h_SO` is `-inf` without a seat).
    pub fn law(&self) -> SeatLaw {
        SeatLaw {
            vertical_n_per_m2: self.c_v,
            horizontal_n_per_m2: self.c_h,
            seat_off_height_m: self.h_so,
        }
    }

    /// Which form of eq. (19) this seat uses.
    pub fn kind(&self) -> SeatKind {
        self.kind
    }

    /// `(c_v, c_h, h_SO)` in (N/m^2, N/m^2, m); `h_SO` is `-inf` without a seat.
    pub fn coefficients(&self) -> (f64, f64, f64) {
        (self.c_v, self.c_h, self.h_so)
    }

    /// Seat forces at hip height `s3z` (m), eqs. (16)-(17).
    #[inline]
    pub fn forces(&self, s3z: f64) -> SeatForces {
        let d = s3z - self.h_so;
        if d < 0.0 {
            SeatForces {
                vertical_n: self.c_v * d * d,
                horizontal_n: self.c_h * d * d,
                d_vertical: 2.0 * self.c_v * d,
                d_horizontal: 2.0 * self.c_h * d,
            }
        } else {
            SeatForces {
                vertical_n: 0.0,
                horizontal_n: 0.0,
                d_vertical: 0.0,
                d_horizontal: 0.0,
            }
        }
    }
}
