//! The OBS estimator: an extended Kalman filter on the leg model whose two extra,
//! piecewise-constant states estimate the error `z` of the GRF torques (eqs. 28-36).
//!
//! State `x = [phi1, phi2, w1, w2, z1, z2]` ([`PHI1`] .. [`Z2`]). With `u~` the GRF torques
//! (eq. 28, `u~ = u + z`), the model (33) with DESIGN.md erratum 4 reads
//!
//! ```text
//! q'  = w
//! w'  = M(q)^-1 (F_u (u~ - z) + F_f(q) f_seat(q) - K(q, w))
//! z'  = 0
//! y   = q = C x,  C = [I 0]
//! ```
//!
//! and the estimate is `u^ = u~ - z^` (29). The Riccati equation (35)-(36) is printed in control
//! form (erratum 5); this is the discrete, fixed-step EKF of DESIGN.md section 5: the state is
//! propagated by RK4 over the step with `u~` interpolated linearly between the previous and the
//! current sample, the covariance with `Phi = I + A dt` at the previous posterior and
//! `Q_d = Q dt`, and updated (Joseph form, one scalar row at a time, exact for the diagonal
//! `R_d = S / dt`) with the encoder angles. `Q` and `S` are continuous-time densities, defaults
//! from section 5.1 read as powers of ten (erratum 6): `Q = diag(1, 1, 1, 1, 1e13, 1e13)`,
//! `S = diag(1e2, 1e2)`. The initial covariance is the steady state at the seated pose, iterated
//! at construction, never on the step path.

use nalgebra::{SMatrix, SVector};

use crate::linalg::{all_finite, symmetrize, symmetrize_finite};
use crate::model::{Model, Trig};
use crate::params::ParamError;
use crate::settings::{Field, Rule, Settings, Slot};
use crate::Vector2;

/// Dimension of the observer state.
pub const STATE_DIM: usize = 6;
/// Index of `phi1` (rad).
pub const PHI1: usize = 0;
/// Index of `phi2` (rad).
pub const PHI2: usize = 1;
/// Index of `w1 = phi1'` (rad/s).
pub const W1: usize = 2;
/// Index of `w2 = phi2'` (rad/s).
pub const W2: usize = 3;
/// Index of `z1`, the ankle-torque disturbance (N m).
pub const Z1: usize = 4;
/// Index of `z2`, the knee-torque disturbance (N m).
pub const Z2: usize = 5;

/// Observer state vector.
pub type State = SVector<f64, STATE_DIM>;
/// Observer covariance.
pub type Covariance = SMatrix<f64, STATE_DIM, STATE_DIM>;

/// Noise densities of the observer (the step is the estimator's, [`Observer::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverConfig {
    /// Continuous process-noise density `Q` (diagonal), in the state's units squared per second.
    pub process_noise: [f64; STATE_DIM],
    /// Continuous measurement-noise density `S` (diagonal) of `[phi1, phi2]` (rad^2 s).
    pub measurement_noise: [f64; 2],
}

impl ObserverConfig {
    /// The paper's `Q` (section 5.1).
    pub const PAPER_PROCESS_NOISE: [f64; STATE_DIM] = [1.0, 1.0, 1.0, 1.0, 1e13, 1e13];
    /// The paper's `S` (section 5.1).
    pub const PAPER_MEASUREMENT_NOISE: [f64; 2] = [1e2, 1e2];
}

impl Default for ObserverConfig {
    fn default() -> Self {
        Self {
            process_noise: Self::PAPER_PROCESS_NOISE,
            measurement_noise: Self::PAPER_MEASUREMENT_NOISE,
        }
    }
}

/// The densities by name; every entry finite and positive (S is inverted in the gain).
impl Settings for ObserverConfig {
    fn fields(&mut self, visit: &mut dyn FnMut(Field<'_>)) {
        let q = "EKF continuous process-noise density Q, diagonal (6,).";
        visit(Field::new(
            "process_noise",
            q,
            Rule::Positive,
            Slot::Floats(&mut self.process_noise),
        ));
        let s = "EKF continuous measurement-noise density S, diagonal (2,) (rad^2 s).";
        visit(Field::new(
            "measurement_noise",
            s,
            Rule::Positive,
            Slot::Floats(&mut self.measurement_noise),
        ));
    }
}

/// The encoder readings of one cycle; `None` where a reading is invalid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderMeasurement {
    /// Ankle angle `phi1` (rad).
    pub ankle_rad: Option<f64>,
    /// Knee flexion `phi1 - phi2` (rad).
    pub knee_flexion_rad: Option<f64>,
}

/// Result of one observer step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverOutput {
    /// `u^ = u~ - z^` (N m), eq. (29).
    pub torque: Vector2,
    /// `z^` (N m).
    pub disturbance: Vector2,
    /// Innovations of the rows used (rad): `[phi1 or kappa, phi2]`, zero where not updated.
    pub innovation: Vector2,
    /// True when at least one encoder row updated the state.
    pub updated: bool,
    /// True when the state and covariance are finite.
    pub healthy: bool,
}

/// Extended Kalman filter for the GRF-torque disturbance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observer {
    model: Model,
    dt: f64,
    q_d: State,
    r_d: [f64; 2],
    x: State,
    p: Covariance,
    p0: Covariance,
    u_prev: Vector2,
    started: bool,
}

impl Observer {
    /// Builds the observer on `model` for steps of `dt` seconds and computes the steady-state
    /// covariance at the model's seated pose (at rest, zero torque), by iterating the discrete
    /// Riccati recursion.
    pub fn new(model: Model, cfg: &ObserverConfig, dt: f64) -> Result<Self, ParamError> {
        Rule::Positive.check("dt", dt)?;
        cfg.validate()?;
        let q_d = State::from_column_slice(&cfg.process_noise) * dt;
        let [s1, s2] = cfg.measurement_noise;
        let r_d = [s1 / dt, s2 / dt];
        let mut obs = Self {
            model,
            dt,
            q_d,
            r_d,
            x: State::zeros(),
            p: Covariance::zeros(),
            p0: Covariance::zeros(),
            u_prev: Vector2::zeros(),
            started: false,
        };
        obs.p0 = obs.steady_state_covariance()?;
        obs.p = obs.p0;
        Ok(obs)
    }

    fn steady_state_covariance(&self) -> Result<Covariance, ParamError> {
        let b = self.model.p();
        let xs = State::from([b.phi1_0, b.phi2_0, 0.0, 0.0, 0.0, 0.0]);
        let u0 = Vector2::zeros();
        let phi = Covariance::identity() + self.jacobian(&xs, &u0) * self.dt;
        let mut p = Covariance::from_diagonal(&self.q_d);
        let mut last = p;
        for k in 0..200_000 {
            p = phi * p * phi.transpose() + Covariance::from_diagonal(&self.q_d);
            update_row(&mut p, None, &row(PHI1, None), self.r_d[0], 0.0);
            update_row(&mut p, None, &row(PHI2, None), self.r_d[1], 0.0);
            symmetrize(&mut p);
            if k % 100 == 99 {
                let mut worst = 0.0_f64;
                for (d, l) in p.diagonal().iter().zip(last.diagonal().iter()) {
                    let change = libm::fabs(d - l) / libm::fabs(*d).max(f64::MIN_POSITIVE);
                    worst = worst.max(change);
                }
                if worst < 1e-12 {
                    return Ok(p);
                }
                last = p;
            }
        }
        if all_finite(&p) {
            Ok(p)
        } else {
            Err(ParamError::OutOfRange(
                "observer noise (Riccati did not converge)",
            ))
        }
    }

    /// The model the observer runs on.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Replaces the model's seat (seat calibration).
    pub fn set_seat(&mut self, seat: crate::seat::SeatModel) {
        self.model.set_seat(seat);
    }

    /// Right-hand side of (33) with `u~` given: `[w, M^-1 (F_u (u~ - z) + F_f f - K), 0]`.
    #[inline]
    pub fn derivative(&self, x: &State, u_tilde: &Vector2) -> State {
        let [[phi1, phi2, w1, w2, z1, z2]] = x.data.0;
        let w = Vector2::new(w1, w2);
        let z = Vector2::new(z1, z2);
        let t = Trig::new(&Vector2::new(phi1, phi2));
        let r = Model::apply_torque_matrix(&(u_tilde - z)) + self.model.seat_torques_t(&t)
            - self.model.bias_t(&t, &w);
        let a = self.model.solve_mass(&t, &r);
        State::from([w.x, w.y, a.x, a.y, 0.0, 0.0])
    }

    /// Analytic Jacobian `A = d(derivative)/dx` at `x` with input `u~` (eq. 36, corrected: it
    /// contains the derivatives of the `u~`, `z` and seat terms).
    pub fn jacobian(&self, x: &State, u_tilde: &Vector2) -> Covariance {
        let (rows, _) = self.linearize(x, u_tilde);
        let cols = rows.0;
        Covariance::from_fn(|r, c| match (r, c) {
            (PHI1, W1) | (PHI2, W2) => 1.0,
            (W1, c) => cols.get(c).map_or(0.0, |d| d.x),
            (W2, c) => cols.get(c).map_or(0.0, |d| d.y),
            _ => 0.0,
        })
    }

    /// The Jacobian's two dense rows (those of `w1'` and `w2'`) and the derivative at `x`, from
    /// one evaluation of the trigonometry: the derivative is exactly [`Observer::derivative`]
    /// (the same operations in the same order), so the step's first RK4 stage comes for free.
    #[inline]
    fn linearize(&self, x: &State, u_tilde: &Vector2) -> (DenseRows, State) {
        let m = &self.model;
        let p = m.p();
        let [[phi1, phi2, w1, w2, z1, z2]] = x.data.0;
        let z = Vector2::new(z1, z2);
        let t = Trig::new(&Vector2::new(phi1, phi2));
        let b = m.coupling();
        let (g1, g2) = m.gravity_coefficients();
        let seat = m.seat_forces_t(&t);
        let r = Model::apply_torque_matrix(&(u_tilde - z)) + m.seat_torques_t(&t)
            - m.bias_t(&t, &Vector2::new(w1, w2));
        let acc = m.solve_mass(&t, &r);

        // d(F_f f)/dq
        let dz1 = p.l1 * t.c1; // ds3z/dphi1
        let dz2 = p.l2 * t.c2; // ds3z/dphi2
        let (fv, fh, dfv, dfh) = (
            seat.vertical_n,
            seat.horizontal_n,
            seat.d_vertical,
            seat.d_horizontal,
        );
        let ds_dq1 = Vector2::new(
            dfv * dz1 * p.l1 * t.c1 - fv * p.l1 * t.s1 + dfh * dz1 * p.l1 * t.s1 + fh * p.l1 * t.c1,
            dfv * dz1 * p.l2 * t.c2,
        );
        let ds_dq2 = Vector2::new(
            dfv * dz2 * p.l1 * t.c1 + dfh * dz2 * p.l1 * t.s1,
            dfv * dz2 * p.l2 * t.c2 - fv * p.l2 * t.s2,
        );
        // dK/dq
        let dk_dq1 = Vector2::new(b * t.c12 * w2 * w2 - g1 * t.s1, -b * t.c12 * w1 * w1);
        let dk_dq2 = Vector2::new(-b * t.c12 * w2 * w2, b * t.c12 * w1 * w1 - g2 * t.s2);
        // dM/dq applied to the acceleration: dM/dphi1 = -b s12 [[0,1],[1,0]] = -dM/dphi2
        let dm_acc = Vector2::new(-b * t.s12 * acc.y, -b * t.s12 * acc.x);
        let da_dq1 = m.solve_mass(&t, &(ds_dq1 - dk_dq1 - dm_acc));
        let da_dq2 = m.solve_mass(&t, &(ds_dq2 - dk_dq2 + dm_acc));
        // dK/dw
        let dk_dw1 = Vector2::new(p.d1 + p.d2, -2.0 * b * t.s12 * w1 - p.d2);
        let dk_dw2 = Vector2::new(2.0 * b * t.s12 * w2 - p.d2, p.d2);
        let da_dw1 = m.solve_mass(&t, &(-dk_dw1));
        let da_dw2 = m.solve_mass(&t, &(-dk_dw2));
        // dz: -M^-1 F_u, columns F_u e1 = [1, 0], F_u e2 = [-1, 1]
        let da_dz1 = m.solve_mass(&t, &Vector2::new(-1.0, 0.0));
        let da_dz2 = m.solve_mass(&t, &Vector2::new(1.0, -1.0));

        (
            DenseRows([da_dq1, da_dq2, da_dw1, da_dw2, da_dz1, da_dz2]),
            State::from([w1, w2, acc.x, acc.y, 0.0, 0.0]),
        )
    }

    /// Starts the filter at `x0 = [q, 0, 0, 0, 0]` with the steady-state covariance; `u_tilde` is
    /// the GRF torque of the first sample.
    pub fn start(&mut self, q: &Vector2, u_tilde: &Vector2) {
        self.x = State::from([q.x, q.y, 0.0, 0.0, 0.0, 0.0]);
        self.p = self.p0;
        self.u_prev = *u_tilde;
        self.started = true;
    }

    /// True once started.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Forgets the state; the next [`Observer::start`] begins anew.
    pub fn reset(&mut self) {
        self.started = false;
        self.x = State::zeros();
        self.p = self.p0;
        self.u_prev = Vector2::zeros();
    }

    /// One fixed step: predict from the previous posterior with `u~` moving linearly from the
    /// previous sample's value to `u_tilde`, then update with the valid encoder readings.
    pub fn step(&mut self, u_tilde: &Vector2, meas: &EncoderMeasurement) -> ObserverOutput {
        let h = self.dt;
        let u0 = self.u_prev;
        let u1 = *u_tilde;
        let um = (u0 + u1) * 0.5;
        let x = self.x;
        // The Jacobian at the previous posterior and the first RK4 stage share one evaluation.
        let (jac, k1) = self.linearize(&x, &u0);
        let k2 = self.derivative(&(x + k1 * (0.5 * h)), &um);
        let k3 = self.derivative(&(x + k2 * (0.5 * h)), &um);
        let k4 = self.derivative(&(x + k3 * h), &u1);
        let mut xn = x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        let mut pn = predict_covariance(&self.p, &jac, h, &self.q_d);

        let mut innovation = Vector2::zeros();
        let mut updated = false;
        match (meas.ankle_rad, meas.knee_flexion_rad) {
            (Some(a), Some(k)) => {
                innovation.x = update_unit_row::<PHI1>(&mut pn, &mut xn, self.r_d[0], a);
                innovation.y = update_unit_row::<PHI2>(&mut pn, &mut xn, self.r_d[1], a - k);
                updated = true;
            }
            (Some(a), None) => {
                innovation.x = update_unit_row::<PHI1>(&mut pn, &mut xn, self.r_d[0], a);
                updated = true;
            }
            (None, Some(k)) => {
                // kappa = phi1 - phi2, variance of the difference of the two angle channels
                innovation.x = update_row(
                    &mut pn,
                    Some(&mut xn),
                    &row(PHI1, Some(PHI2)),
                    self.r_d[0] + self.r_d[1],
                    k,
                );
                updated = true;
            }
            (None, None) => {}
        }
        let healthy = symmetrize_finite(&mut pn) && all_finite(&xn);
        if healthy {
            self.x = xn;
            self.p = pn;
        }
        self.u_prev = u1;
        let [[_, _, _, _, z1, z2]] = self.x.data.0;
        let disturbance = Vector2::new(z1, z2);
        ObserverOutput {
            torque: u1 - disturbance,
            disturbance,
            innovation,
            updated: updated && healthy,
            healthy,
        }
    }

    /// The state estimate.
    pub fn state(&self) -> &State {
        &self.x
    }

    /// The covariance.
    pub fn covariance(&self) -> &Covariance {
        &self.p
    }

    /// The steady-state covariance the filter starts with.
    pub fn initial_covariance(&self) -> &Covariance {
        &self.p0
    }
}

/// Measurement row `e_i` or `e_i - e_j`.
#[inline]
fn row(i: usize, minus: Option<usize>) -> State {
    let mut h = State::zeros();
    if let Some(v) = h.get_mut(i) {
        *v = 1.0;
    }
    if let Some(j) = minus {
        if let Some(v) = h.get_mut(j) {
            *v = -1.0;
        }
    }
    h
}

/// Scalar Joseph-form update with row `h`, variance `r` and measurement `y`; returns the
/// innovation. Updates the state when given.
#[inline]
fn update_row(p: &mut Covariance, x: Option<&mut State>, h: &State, r: f64, y: f64) -> f64 {
    let ph = *p * h;
    let s = h.dot(&ph) + r;
    let k = ph / s;
    let mut nu = 0.0;
    if let Some(x) = x {
        nu = y - h.dot(x);
        *x += k * nu;
    }
    let i_kh = Covariance::identity() - k * h.transpose();
    *p = i_kh * *p * i_kh.transpose() + k * k.transpose() * r;
    nu
}

/// The two dense rows of the Jacobian, by column: `DenseRows.0[c] = [A[W1][c], A[W2][c]]`. The
/// other rows of `A` are fixed: `A[PHI1] = e_W1`, `A[PHI2] = e_W2`, `A[Z1] = A[Z2] = 0`.
#[derive(Debug, Clone, Copy)]
struct DenseRows([Vector2; STATE_DIM]);

/// Columns of a covariance (column-major storage).
type Columns = [[f64; STATE_DIM]; STATE_DIM];

#[inline(always)]
fn col(c: [f64; STATE_DIM]) -> State {
    State::from(c)
}

#[inline(always)]
fn raw(v: State) -> [f64; STATE_DIM] {
    let [c] = v.data.0;
    c
}

/// `Phi P Phi^T + Q_d` with `Phi = I + A h`, in O(n^2) for the rows that are not dense.
///
/// `Phi`'s rows `PHI1` and `PHI2` are `e_r + h e_(r+2)`, rows `Z1` and `Z2` are `e_r`, and only
/// rows `W1` and `W2` are dense. The result is bit for bit the full product
/// `(Phi P) Phi^T + diag(Q_d)` as nalgebra forms it (each entry a sum over `k = 0..6` in
/// order, where the skipped terms are exact zeros, and a two-term sum is exact in either order),
/// at about a third of the operations.
#[inline]
fn predict_covariance(p: &Covariance, a: &DenseRows, h: f64, q_d: &State) -> Covariance {
    let [d0, d1, d2, d3, d4, d5] = a.0;
    // Phi's dense rows W1 (x) and W2 (y): A h, plus the identity on the diagonal.
    let r2 = [
        d0.x * h,
        d1.x * h,
        1.0 + d2.x * h,
        d3.x * h,
        d4.x * h,
        d5.x * h,
    ];
    let r3 = [
        d0.y * h,
        d1.y * h,
        d2.y * h,
        1.0 + d3.y * h,
        d4.y * h,
        d5.y * h,
    ];
    let dense = |r: &[f64; STATE_DIM], v: &[f64; STATE_DIM]| -> f64 {
        let [a0, a1, a2, a3, a4, a5] = *r;
        let [v0, v1, v2, v3, v4, v5] = *v;
        a0 * v0 + a1 * v1 + a2 * v2 + a3 * v3 + a4 * v4 + a5 * v5
    };
    // M = Phi P, column by column.
    let pc: Columns = p.data.0;
    let m: Columns = pc.map(|c| {
        let [c0, c1, c2, c3, c4, c5] = c;
        [
            c0 + h * c2,
            c1 + h * c3,
            dense(&r2, &c),
            dense(&r3, &c),
            c4,
            c5,
        ]
    });
    // N = M Phi^T: column j of N combines the columns of M with the coefficients of Phi's row j.
    let [m0, m1, m2, m3, m4, m5] = m.map(col);
    let [a0, a1, a2, a3, a4, a5] = r2;
    let [b0, b1, b2, b3, b4, b5] = r3;
    let n0 = m0 + m2 * h;
    let n1 = m1 + m3 * h;
    let n2 = m0 * a0 + m1 * a1 + m2 * a2 + m3 * a3 + m4 * a4 + m5 * a5;
    let n3 = m0 * b0 + m1 * b1 + m2 * b2 + m3 * b3 + m4 * b4 + m5 * b5;
    let mut out = Covariance::from_array_storage(nalgebra::ArrayStorage([
        raw(n0),
        raw(n1),
        raw(n2),
        raw(n3),
        raw(m4),
        raw(m5),
    ]));
    for (i, q) in q_d.iter().enumerate() {
        if let Some(v) = out.get_mut((i, i)) {
            *v += q;
        }
    }
    out
}

/// Scalar Joseph-form update with the unit row `h = e_I`, variance `r` and measurement `y`;
/// returns the innovation. O(n^2): with `K = P e_I / s`, `(I - K e_I^T)` differs from the
/// identity in column `I` only, so `(I - K h^T) P (I - K h^T)^T` is two rank-one corrections.
/// Bit for bit the same as [`update_row`] with `h = e_I` (every entry of the full products has
/// at most two non-zero terms).
#[inline]
fn update_unit_row<const I: usize>(p: &mut Covariance, x: &mut State, r: f64, y: f64) -> f64 {
    let ph = p.data.0.get(I).map_or(State::zeros(), |c| col(*c));
    let s = ph.get(I).copied().unwrap_or(0.0) + r;
    let k = ph / s;
    let k_i = k.get(I).copied().unwrap_or(0.0);
    let nu = y - x.get(I).copied().unwrap_or(0.0);
    *x += k * nu;
    let one_minus_k_i = 1.0 - k_i;
    // T = (I - K e_I^T) P: rows other than I lose k_r P[I][c]; row I is scaled by (1 - k_I).
    let t_col = |c: &[f64; STATE_DIM]| -> State {
        let p_ic = c.get(I).copied().unwrap_or(0.0);
        let mut v = col(*c) - k * p_ic;
        if let Some(e) = v.get_mut(I) {
            *e = one_minus_k_i * p_ic;
        }
        v
    };
    // U = T (I - K e_I^T)^T + K K^T r: columns other than I lose k_c T[:, I]; column I is
    // scaled. Column c of U needs column c of T and T[:, I] only, so P is overwritten in place.
    let t_i = p.data.0.get(I).map_or(State::zeros(), t_col);
    for (c, (pc, kc)) in p.data.0.iter_mut().zip(k.iter()).enumerate() {
        let v = if c == I {
            t_i * one_minus_k_i
        } else {
            t_col(pc) - t_i * *kc
        };
        *pc = raw(v + (k * *kc) * r);
    }
    nu
}
