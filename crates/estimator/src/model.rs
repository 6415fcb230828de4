//! The leg model: kinematics (1), `M` (11), `K` (13) with damping, `F_u` and `F_f` (12), forward
//! dynamics in the consistent form `M q'' + K = F_u u + F_f f_seat` (DESIGN.md erratum 1, the sign
//! of (15) is wrong), inverse dynamics (20) and the ankle joint reaction force.
//!
//! With `b = (m2/2 + m3) l1 l2`, `g1 = (m1/2 + m2 + m3) g l1`, `g2 = (m2/2 + m3) g l2`:
//!
//! ```text
//! M = [[J1 + (m2 + m3) l1^2,  b cos(phi1 - phi2)],
//!      [b cos(phi1 - phi2),   J2 + (m2/4 + m3) l2^2]]
//! K = [ b sin(phi1 - phi2) w2^2 + g1 cos phi1 + d1 w1 - d2 (w2 - w1),
//!      -b sin(phi1 - phi2) w1^2 + g2 cos phi2 + d2 (w2 - w1)]
//! F_u = [[1, -1], [0, 1]]      F_f = [[l1 cos phi1, l1 sin phi1], [l2 cos phi2, 0]]
//! ```
//!
//! The model is linear in the base parameters `theta = [a11, a22, b, g1, g2, d1, d2, w]` with
//! `a11 = J1 + (m2 + m3) l1^2`, `a22 = J2 + (m2/4 + m3) l2^2` and the total weight of the chain
//! `w = (m1 + m2 + m3) g`: [`Model::regressor`] gives `Y(q, q', q'')` with
//! `[u; F_A] = Y theta + (the seat's part)` for the inverse dynamics (20) and the ankle reaction, and
//! [`Model::seat_regressor`] the seat's part per unit `c_v` and `c_h`. The identification of a
//! wearer from a calibration recording (the Python package's `orthosis.calibration`) is built on
//! these two.

use crate::params::{BodyParams, BodyValues, ParamError};
use crate::seat::{SeatForces, SeatKind, SeatModel};
use crate::{Matrix2, Vector2};

/// Number of base parameters ([`Model::base_parameters`]).
pub const BASE_PARAMETERS: usize = 8;
/// Names of the base parameters, in the order of [`Model::base_parameters`] and the regressor's
/// columns: `a11 = J1 + (m2 + m3) l1^2`, `a22 = J2 + (m2/4 + m3) l2^2` (kg m^2),
/// `b = (m2/2 + m3) l1 l2` (kg m^2), `g1 = (m1/2 + m2 + m3) g l1`, `g2 = (m2/2 + m3) g l2` (N m),
/// `d1`, `d2` (N m s/rad), `w = (m1 + m2 + m3) g` (N).
pub const BASE_PARAMETER_NAMES: [&str; BASE_PARAMETERS] =
    ["a11", "a22", "b", "g1", "g2", "d1", "d2", "w"];
/// Rows of a regressor: ankle torque `M_A`, knee torque `M_K` (N m) and the force of the foot on
/// the shank `F_Ax`, `F_Az` (N).
pub const WRENCH_ROWS: usize = 4;
/// `Y(q, q', q'')`: rows [`WRENCH_ROWS`], columns [`BASE_PARAMETER_NAMES`].
pub type Regressor = [[f64; BASE_PARAMETERS]; WRENCH_ROWS];
/// The seat's part of the wrench per unit coefficient: rows [`WRENCH_ROWS`], columns `c_v`, `c_h`.
pub type SeatRegressor = [[f64; 2]; WRENCH_ROWS];

/// Sines and cosines of one configuration, computed once.
#[derive(Debug, Clone, Copy)]
pub struct Trig {
    /// `sin phi1`.
    pub s1: f64,
    /// `cos phi1`.
    pub c1: f64,
    /// `sin phi2`.
    pub s2: f64,
    /// `cos phi2`.
    pub c2: f64,
    /// `sin(phi1 - phi2)`.
    pub s12: f64,
    /// `cos(phi1 - phi2)`.
    pub c12: f64,
}

impl Trig {
    /// Evaluates the trigonometry of `q = [phi1, phi2]` (rad).
    #[inline]
    pub fn new(q: &Vector2) -> Self {
        let (s1, c1) = libm::sincos(q.x);
        let (s2, c2) = libm::sincos(q.y);
        Self {
            s1,
            c1,
            s2,
            c2,
            s12: s1 * c2 - c1 * s2,
            c12: c1 * c2 + s1 * s2,
        }
    }
}

/// The double inverted pendulum with seat forces, for one parameter set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    body: BodyParams,
    seat: SeatModel,
    a11: f64,
    a22: f64,
    b: f64,
    g1: f64,
    g2: f64,
}

impl Model {
    /// Builds the model and its own seat (eqs. 18-19 from this body's parameters and seated pose).
    pub fn new(
        body: BodyParams,
        seat: SeatKind,
        seat_clearance_m: f64,
    ) -> Result<Self, ParamError> {
        let seat = SeatModel::new(&body, seat, seat_clearance_m)?;
        Ok(Self::with_seat(body, seat))
    }

    /// Builds the model with a given seat.
    pub fn with_seat(body: BodyParams, seat: SeatModel) -> Self {
        let p = body.values();
        Self {
            body,
            seat,
            a11: p.j1 + (p.m2 + p.m3) * p.l1 * p.l1,
            a22: p.j2 + (0.25 * p.m2 + p.m3) * p.l2 * p.l2,
            b: (0.5 * p.m2 + p.m3) * p.l1 * p.l2,
            g1: (0.5 * p.m1 + p.m2 + p.m3) * p.g * p.l1,
            g2: (0.5 * p.m2 + p.m3) * p.g * p.l2,
        }
    }

    /// The body parameters.
    pub fn body(&self) -> &BodyParams {
        &self.body
    }

    /// Parameter values, shorthand.
    #[inline]
    pub fn p(&self) -> &BodyValues {
        self.body.values()
    }

    /// The seat.
    pub fn seat(&self) -> &SeatModel {
        &self.seat
    }

    /// Replaces the seat (e.g. after measuring the seated pose).
    pub fn set_seat(&mut self, seat: SeatModel) {
        self.seat = seat;
    }

    /// Kinematics (1): centres of mass of shank `s1`, thigh `s2` and the hip `s3`, as (x, z) (m).
    pub fn positions(&self, q: &Vector2) -> [Vector2; 3] {
        let t = Trig::new(q);
        let p = self.p();
        let knee = Vector2::new(p.l1 * t.c1, p.l1 * t.s1);
        [
            knee * 0.5,
            knee + Vector2::new(0.5 * p.l2 * t.c2, 0.5 * p.l2 * t.s2),
            knee + Vector2::new(p.l2 * t.c2, p.l2 * t.s2),
        ]
    }

    /// Hip height `s3z` (m).
    #[inline]
    pub fn hip_height(&self, t: &Trig) -> f64 {
        let p = self.p();
        p.l1 * t.s1 + p.l2 * t.s2
    }

    /// `M(q)`, eq. (11) (kg m^2).
    #[inline]
    pub fn mass_matrix_t(&self, t: &Trig) -> Matrix2 {
        let m12 = self.b * t.c12;
        Matrix2::new(self.a11, m12, m12, self.a22)
    }

    /// `M(q)`, eq. (11) (kg m^2).
    pub fn mass_matrix(&self, q: &Vector2) -> Matrix2 {
        self.mass_matrix_t(&Trig::new(q))
    }

    /// `K(q, q')`, eq. (13): Coriolis/centrifugal, gravity and damping terms (N m).
    #[inline]
    pub fn bias_t(&self, t: &Trig, qd: &Vector2) -> Vector2 {
        let p = self.p();
        let (w1, w2) = (qd.x, qd.y);
        let rel = w2 - w1;
        Vector2::new(
            self.b * t.s12 * w2 * w2 + self.g1 * t.c1 + p.d1 * w1 - p.d2 * rel,
            -self.b * t.s12 * w1 * w1 + self.g2 * t.c2 + p.d2 * rel,
        )
    }

    /// `K(q, q')`, eq. (13) (N m).
    pub fn bias(&self, q: &Vector2, qd: &Vector2) -> Vector2 {
        self.bias_t(&Trig::new(q), qd)
    }

    /// `F_u`, eq. (12): generalized forces of `u = [M_A, M_K]`.
    #[inline]
    pub fn torque_matrix(&self) -> Matrix2 {
        Matrix2::new(1.0, -1.0, 0.0, 1.0)
    }

    /// `F_f(q)`, eq. (12): generalized forces of `[F_v, F_h]` (m).
    #[inline]
    pub fn seat_matrix_t(&self, t: &Trig) -> Matrix2 {
        let p = self.p();
        Matrix2::new(p.l1 * t.c1, p.l1 * t.s1, p.l2 * t.c2, 0.0)
    }

    /// `F_f(q)`, eq. (12) (m).
    pub fn seat_matrix(&self, q: &Vector2) -> Matrix2 {
        self.seat_matrix_t(&Trig::new(q))
    }

    /// Seat forces and their derivatives at this configuration, eqs. (16)-(17).
    #[inline]
    pub fn seat_forces_t(&self, t: &Trig) -> SeatForces {
        self.seat.forces(self.hip_height(t))
    }

    /// `[F_v, F_h]` (N), eqs. (16)-(17).
    pub fn seat_forces(&self, q: &Vector2) -> Vector2 {
        let f = self.seat_forces_t(&Trig::new(q));
        Vector2::new(f.vertical_n, f.horizontal_n)
    }

    /// Generalized seat torques `F_f f_seat` (N m).
    #[inline]
    pub fn seat_torques_t(&self, t: &Trig) -> Vector2 {
        let f = self.seat_forces_t(t);
        let p = self.p();
        Vector2::new(
            f.vertical_n * p.l1 * t.c1 + f.horizontal_n * p.l1 * t.s1,
            f.vertical_n * p.l2 * t.c2,
        )
    }

    /// Generalized force of `u` (N m): `F_u u = [M_A - M_K, M_K]`.
    #[inline]
    pub fn apply_torque_matrix(u: &Vector2) -> Vector2 {
        Vector2::new(u.x - u.y, u.y)
    }

    /// Solves `M a = r` for the 2x2 mass matrix (always positive definite for valid parameters).
    #[inline]
    pub fn solve_mass(&self, t: &Trig, r: &Vector2) -> Vector2 {
        let m12 = self.b * t.c12;
        let det = self.a11 * self.a22 - m12 * m12;
        Vector2::new(
            (self.a22 * r.x - m12 * r.y) / det,
            (self.a11 * r.y - m12 * r.x) / det,
        )
    }

    /// Forward dynamics: `q'' = M^-1 (F_u u + F_f f_seat - K)` (rad/s^2).
    #[inline]
    pub fn forward(&self, q: &Vector2, qd: &Vector2, u: &Vector2) -> Vector2 {
        let t = Trig::new(q);
        let r = Self::apply_torque_matrix(u) + self.seat_torques_t(&t) - self.bias_t(&t, qd);
        self.solve_mass(&t, &r)
    }

    /// Inverse dynamics (20): `u = F_u^-1 (M q'' + K - F_f f_seat)` (N m).
    #[inline]
    pub fn inverse(&self, q: &Vector2, qd: &Vector2, qdd: &Vector2) -> Vector2 {
        let t = Trig::new(q);
        self.inverse_t(&t, qd, qdd)
    }

    /// Inverse dynamics (20) with precomputed trigonometry.
    #[inline]
    pub fn inverse_t(&self, t: &Trig, qd: &Vector2, qdd: &Vector2) -> Vector2 {
        let r = self.mass_matrix_t(t) * qdd + self.bias_t(t, qd) - self.seat_torques_t(t);
        // F_u^-1 = [[1, 1], [0, 1]]
        Vector2::new(r.x + r.y, r.y)
    }

    /// Force of the foot on the shank at the ankle, `[F_Ax, F_Az]` (N): Newton on the whole chain,
    /// `F_A = sum m_i a_i - f_seat_vector + (m1 + m2 + m3) g e_z`, with the seat's vertical force at
    /// the hip and its horizontal force at the knee toward -x.
    pub fn ankle_reaction(&self, q: &Vector2, qd: &Vector2, qdd: &Vector2) -> Vector2 {
        self.ankle_reaction_t(&Trig::new(q), qd, qdd)
    }

    /// [`Model::ankle_reaction`] with precomputed trigonometry.
    #[inline]
    pub fn ankle_reaction_t(&self, t: &Trig, qd: &Vector2, qdd: &Vector2) -> Vector2 {
        let p = self.p();
        let (w1, w2, a1, a2) = (qd.x, qd.y, qdd.x, qdd.y);
        // unit accelerations of the knee per l1 and of the thigh direction per l2
        let e1 = Vector2::new(-t.s1 * a1 - t.c1 * w1 * w1, t.c1 * a1 - t.s1 * w1 * w1);
        let e2 = Vector2::new(-t.s2 * a2 - t.c2 * w2 * w2, t.c2 * a2 - t.s2 * w2 * w2);
        let sum_ma = e1 * ((0.5 * p.m1 + p.m2 + p.m3) * p.l1) + e2 * ((0.5 * p.m2 + p.m3) * p.l2);
        let f = self.seat_forces_t(t);
        let seat = Vector2::new(-f.horizontal_n, f.vertical_n);
        let weight = Vector2::new(0.0, (p.m1 + p.m2 + p.m3) * p.g);
        sum_ma - seat + weight
    }

    /// The ground's shear on the static foot, `F_x = F_Ax` (N, eq. 24): the horizontal component
    /// of [`Model::ankle_reaction_t`] alone (what an insole without shear sensing misses).
    #[inline]
    pub fn ground_shear_t(&self, t: &Trig, qd: &Vector2, qdd: &Vector2) -> f64 {
        let (w1, w2, a1, a2) = (qd.x, qd.y, qdd.x, qdd.y);
        let g = self.p().g;
        let e1x = -t.s1 * a1 - t.c1 * w1 * w1;
        let e2x = -t.s2 * a2 - t.c2 * w2 * w2;
        (self.g1 * e1x + self.g2 * e2x) / g + self.seat_forces_t(t).horizontal_n
    }

    /// The base parameters `[a11, a22, b, g1, g2, d1, d2, w]` ([`BASE_PARAMETER_NAMES`]).
    pub fn base_parameters(&self) -> [f64; BASE_PARAMETERS] {
        let p = self.p();
        [
            self.a11,
            self.a22,
            self.b,
            self.g1,
            self.g2,
            p.d1,
            p.d2,
            (p.m1 + p.m2 + p.m3) * p.g,
        ]
    }

    /// The regressor `Y(q, q', q'')` of the inverse dynamics (20) and the ankle reaction without the
    /// seat: `[M_A, M_K, F_Ax, F_Az] = Y theta + S [c_v, c_h]` with `theta` the
    /// [`Model::base_parameters`] and `S` the [`Model::seat_regressor`]. It depends on the
    /// configuration and on `g` only, not on this model's masses, inertias or lengths.
    pub fn regressor(&self, q: &Vector2, qd: &Vector2, qdd: &Vector2) -> Regressor {
        let t = Trig::new(q);
        let g = self.p().g;
        let (w1, w2, a1, a2) = (qd.x, qd.y, qdd.x, qdd.y);
        let rel = w2 - w1;
        // M_K row (row 2 of M q'' + K) and row 1, per parameter; M_A = row 1 + row 2 (F_u^-1).
        let b_knee = t.c12 * a1 - t.s12 * w1 * w1;
        let b_row1 = t.c12 * a2 + t.s12 * w2 * w2;
        let e1 = Vector2::new(-t.s1 * a1 - t.c1 * w1 * w1, t.c1 * a1 - t.s1 * w1 * w1);
        let e2 = Vector2::new(-t.s2 * a2 - t.c2 * w2 * w2, t.c2 * a2 - t.s2 * w2 * w2);
        [
            [a1, a2, b_row1 + b_knee, t.c1, t.c2, w1, 0.0, 0.0],
            [0.0, a2, b_knee, 0.0, t.c2, 0.0, rel, 0.0],
            [0.0, 0.0, 0.0, e1.x / g, e2.x / g, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, e1.y / g, e2.y / g, 0.0, 0.0, 1.0],
        ]
    }

    /// The seat's part of `[M_A, M_K, F_Ax, F_Az]` per unit `c_v` and `c_h` (columns) at this
    /// model's lengths and seat-off height `h_SO`: `F_v = c_v d^2`, `F_h = c_h d^2` with
    /// `d = s3z - h_SO` below `h_SO`, zero above (eqs. 16-17).
    pub fn seat_regressor(&self, q: &Vector2) -> SeatRegressor {
        let t = Trig::new(q);
        let p = self.p();
        let (_, _, h_so) = self.seat.coefficients();
        let d = self.hip_height(&t) - h_so;
        let d2 = if d < 0.0 { d * d } else { 0.0 };
        // inverse dynamics: u = F_u^-1 (... - F_f f_seat); ankle reaction: F_A = ... - f_seat_vector
        // with f_seat_vector = [-F_h, F_v].
        let arm_v = p.l1 * t.c1 + p.l2 * t.c2;
        [
            [-d2 * arm_v, -d2 * p.l1 * t.s1],
            [-d2 * p.l2 * t.c2, 0.0],
            [0.0, d2],
            [-d2, 0.0],
        ]
    }

    /// Mechanical energy `E_kin + E_pot` (J), eqs. (3)-(4), potential zero at the ankle height.
    pub fn energy(&self, q: &Vector2, qd: &Vector2) -> f64 {
        let t = Trig::new(q);
        let kin = 0.5 * qd.dot(&(self.mass_matrix_t(&t) * qd));
        kin + self.g1 * t.s1 + self.g2 * t.s2
    }

    /// Coefficient `b = (m2/2 + m3) l1 l2` of the coupling terms (kg m^2).
    #[inline]
    pub fn coupling(&self) -> f64 {
        self.b
    }

    /// Gravity coefficients `(g1, g2)` (N m).
    #[inline]
    pub fn gravity_coefficients(&self) -> (f64, f64) {
        (self.g1, self.g2)
    }
}
