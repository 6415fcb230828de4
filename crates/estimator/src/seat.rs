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
}

labelled!(SeatKind, "seat", {
    Balanced => "balanced",
    Literal => "literal",
    None => "none",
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
