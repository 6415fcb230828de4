//! The optimized EKF step (`Observer::step`: structured `Phi P Phi^T`, O(n^2) Joseph updates,
//! the Jacobian and the first RK4 stage from one evaluation, one-pass symmetrize-and-check) gives
//! exactly what the textbook form gives: full 6x6 products `Phi P Phi^T + Q_d` and
//! `(I - K h^T) P (I - K h^T)^T + K R K^T`, written here from the observer's public pieces
//! (`jacobian`, `derivative`) the way the code read before the performance work.
//!
//! Equality is exact (`==` on every entry of the state, the covariance and the outputs): the
//! optimized forms skip only terms that are exact zeros and keep the order of every sum with more
//! than two terms (DESIGN: results must stay the same to 1e-12 relative; they stay the same to the
//! bit). Every branch of the update is exercised: both encoders, the ankle alone, the knee alone
//! (the row `e1 - e2`), no encoder.

use orthosis_bench::targets::Inputs;
use orthosis_bench::trajectory::TrajectoryOptions;
use orthosis_estimator::observer::{
    Covariance, EncoderMeasurement, Observer, ObserverConfig, State, PHI1, PHI2,
};
use orthosis_estimator::{BodyParams, Model, SeatKind, Vector2};

/// The observer step as a textbook EKF, on its own copy of the state.
struct Reference {
    obs: Observer,
    x: State,
    p: Covariance,
    u_prev: Vector2,
    q_d: State,
    r_d: [f64; 2],
    dt: f64,
}

fn unit(i: usize, minus: Option<usize>) -> State {
    let mut h = State::zeros();
    h[i] = 1.0;
    if let Some(j) = minus {
        h[j] = -1.0;
    }
    h
}

fn joseph(p: &mut Covariance, x: &mut State, h: &State, r: f64, y: f64) -> f64 {
    let ph = *p * h;
    let s = h.dot(&ph) + r;
    let k = ph / s;
    let nu = y - h.dot(x);
    *x += k * nu;
    let i_kh = Covariance::identity() - k * h.transpose();
    *p = i_kh * *p * i_kh.transpose() + k * k.transpose() * r;
    nu
}

fn symmetrize(p: &mut Covariance) {
    let t = p.transpose();
    *p = (*p + t) * 0.5;
}

impl Reference {
    fn new(obs: Observer, cfg: &ObserverConfig, dt: f64) -> Self {
        Self {
            obs,
            x: *obs.state(),
            p: *obs.covariance(),
            u_prev: Vector2::zeros(),
            q_d: State::from_column_slice(&cfg.process_noise) * dt,
            r_d: [cfg.measurement_noise[0] / dt, cfg.measurement_noise[1] / dt],
            dt,
        }
    }

    fn start(&mut self, q: &Vector2, u: &Vector2) {
        self.x = State::from([q.x, q.y, 0.0, 0.0, 0.0, 0.0]);
        self.p = *self.obs.initial_covariance();
        self.u_prev = *u;
    }

    fn step(&mut self, u1: &Vector2, m: &EncoderMeasurement) -> (Vector2, Vector2, bool) {
        let (h, o) = (self.dt, &self.obs);
        let u0 = self.u_prev;
        let um = (u0 + u1) * 0.5;
        let x = self.x;
        let phi = Covariance::identity() + o.jacobian(&x, &u0) * h;
        let k1 = o.derivative(&x, &u0);
        let k2 = o.derivative(&(x + k1 * (0.5 * h)), &um);
        let k3 = o.derivative(&(x + k2 * (0.5 * h)), &um);
        let k4 = o.derivative(&(x + k3 * h), u1);
        let mut xn = x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        let mut pn = phi * self.p * phi.transpose() + Covariance::from_diagonal(&self.q_d);
        let mut nu = Vector2::zeros();
        match (m.ankle_rad, m.knee_flexion_rad) {
            (Some(a), Some(k)) => {
                nu.x = joseph(&mut pn, &mut xn, &unit(PHI1, None), self.r_d[0], a);
                nu.y = joseph(&mut pn, &mut xn, &unit(PHI2, None), self.r_d[1], a - k);
            }
            (Some(a), None) => {
                nu.x = joseph(&mut pn, &mut xn, &unit(PHI1, None), self.r_d[0], a);
            }
            (None, Some(k)) => {
                nu.x = joseph(
                    &mut pn,
                    &mut xn,
                    &unit(PHI1, Some(PHI2)),
                    self.r_d[0] + self.r_d[1],
                    k,
                );
            }
            (None, None) => {}
        }
        symmetrize(&mut pn);
        let healthy = pn.iter().all(|v| v.is_finite()) && xn.iter().all(|v| v.is_finite());
        if healthy {
            self.x = xn;
            self.p = pn;
        }
        self.u_prev = *u1;
        (u1 - Vector2::new(self.x[4], self.x[5]), nu, healthy)
    }
}

fn check(body: BodyParams, opts: TrajectoryOptions) {
    let (cfg, dt) = (ObserverConfig::default(), 1e-3);
    let model = Model::new(body, SeatKind::Balanced, 0.08).unwrap();
    let mut obs = Observer::new(model, &cfg, dt).unwrap();
    let mut reference = Reference::new(obs, &cfg, dt);
    let inputs = Inputs::new(&opts);
    let s0 = inputs.samples[0];
    let q0 = Vector2::new(s0.ankle_angle_rad, s0.ankle_angle_rad - s0.knee_flexion_rad);
    obs.start(&q0, &inputs.u_tilde[0]);
    reference.start(&q0, &inputs.u_tilde[0]);
    let mut branches = [0_usize; 4];
    for (k, (s, u)) in inputs.samples.iter().zip(&inputs.u_tilde).enumerate() {
        // cycle through the four update branches, mostly both encoders as in operation
        let branch = match k % 10 {
            3 => 1,
            6 => 2,
            9 => 3,
            _ => 0,
        };
        branches[branch] += 1;
        let m = EncoderMeasurement {
            ankle_rad: (branch == 0 || branch == 1).then_some(s.ankle_angle_rad),
            knee_flexion_rad: (branch == 0 || branch == 2).then_some(s.knee_flexion_rad),
        };
        let out = obs.step(u, &m);
        let (torque, innovation, healthy) = reference.step(u, &m);
        assert_eq!(obs.state(), &reference.x, "state at step {k}");
        assert_eq!(obs.covariance(), &reference.p, "covariance at step {k}");
        assert_eq!(out.torque, torque, "torque at step {k}");
        assert_eq!(out.innovation, innovation, "innovation at step {k}");
        assert_eq!(out.healthy, healthy);
        assert!(healthy);
    }
    assert!(branches.iter().all(|&n| n > 400), "{branches:?}");
}

#[test]
fn optimized_step_equals_textbook_ekf_reference_body() {
    check(BodyParams::reference(), TrajectoryOptions::default());
}

#[test]
fn optimized_step_equals_textbook_ekf_modified_body_noisier() {
    check(
        BodyParams::modified(),
        TrajectoryOptions {
            angle_noise_rad: 1e-3,
            force_noise_n: 20.0,
            seed: 99,
            faults: false,
        },
    );
}
