//! Physics checks of the core in Rust: energy conservation, the observer's analytic Jacobian
//! against central differences, GRF statics against the model, the EKF's disturbance recovery and
//! covariance health.

use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::linalg::is_positive_definite;
use orthosis_estimator::observer::{Observer, ObserverConfig, State};
use orthosis_estimator::{
    BodyParams, BodyValues, Estimator, EstimatorConfig, FootParams, GrfEstimator, InputValidity,
    Model, Sample, SeatKind, Vector2,
};
use proptest::prelude::*;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn rk4(m: &Model, q: Vector2, w: Vector2, u: Vector2, h: f64) -> (Vector2, Vector2) {
    let f = |q: Vector2, w: Vector2| (w, m.forward(&q, &w, &u));
    let (k1q, k1w) = f(q, w);
    let (k2q, k2w) = f(q + k1q * (h / 2.0), w + k1w * (h / 2.0));
    let (k3q, k3w) = f(q + k2q * (h / 2.0), w + k2w * (h / 2.0));
    let (k4q, k4w) = f(q + k3q * h, w + k3w * h);
    (
        q + (k1q + (k2q + k3q) * 2.0 + k4q) * (h / 6.0),
        w + (k1w + (k2w + k3w) * 2.0 + k4w) * (h / 6.0),
    )
}

#[test]
fn energy_is_conserved_without_torque_damping_or_seat() {
    for body in [BodyParams::reference(), BodyParams::modified()] {
        let m = Model::new(body, SeatKind::None, 0.08).unwrap();
        let (mut q, mut w) = (
            Vector2::new(100.0 * DEG, 5.0 * DEG),
            Vector2::new(0.3, -0.5),
        );
        let e0 = m.energy(&q, &w);
        let mut worst = 0.0_f64;
        for _ in 0..100_000 {
            (q, w) = rk4(&m, q, w, Vector2::zeros(), 1e-4);
            worst = worst.max((m.energy(&q, &w) - e0).abs());
        }
        // The pendulum swings through large angles (it falls from the seated pose); RK4 at
        // 0.1 ms keeps the energy to far better than 1e-6 relative.
        let scale = e0.abs().max(1.0);
        assert!(worst / scale < 1e-6, "energy drift {worst} J of {e0} J");
    }
}

#[test]
fn seated_pose_is_balanced_and_literal_seat_leaves_ankle_torque() {
    for body in [BodyParams::reference(), BodyParams::modified()] {
        let v = *body.values();
        let m = Model::new(body, SeatKind::Balanced, 0.08).unwrap();
        let q = Vector2::new(v.phi1_0, v.phi2_0);
        let u = m.inverse(&q, &Vector2::zeros(), &Vector2::zeros());
        assert!(u.x.abs() < 1e-9 && u.y.abs() < 1e-9, "{u}");
    }
    let m = Model::new(BodyParams::reference(), SeatKind::Literal, 0.08).unwrap();
    let u = m.inverse(
        &Vector2::new(100.0 * DEG, 5.0 * DEG),
        &Vector2::zeros(),
        &Vector2::zeros(),
    );
    // DESIGN.md erratum 2: -42.4 N m at the ankle, nothing at the knee.
    assert!((u.x + 42.37).abs() < 0.05, "{u}");
    assert!(u.y.abs() < 1e-9);
}

fn random_body(r: &mut impl FnMut() -> f64) -> BodyParams {
    let base = BodyParams::REFERENCE;
    let f = |x: f64, r: &mut dyn FnMut() -> f64| x * (0.7 + 0.6 * r());
    BodyParams::new(BodyValues {
        m1: f(base.m1, r),
        m2: f(base.m2, r),
        m3: f(base.m3, r),
        j1: f(base.j1, r),
        j2: f(base.j2, r),
        l1: f(base.l1, r),
        l2: f(base.l2, r),
        d1: r() * 2.0,
        d2: r() * 2.0,
        ..base
    })
    .unwrap()
}

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn observer_jacobian_matches_central_differences() {
    let mut rng = Lcg(7);
    let mut r = || rng.next();
    for _ in 0..200 {
        let body = random_body(&mut r);
        let m = Model::new(body, SeatKind::Balanced, 0.08).unwrap();
        let obs = Observer::new(m, &ObserverConfig::default(), 1e-3).unwrap();
        // states around the seated pose (seat active) and up to standing (seat off)
        let x = State::from([
            (88.0 + 14.0 * r()) * DEG,
            (0.0 + 95.0 * r()) * DEG,
            4.0 * r() - 2.0,
            4.0 * r() - 2.0,
            40.0 * r() - 20.0,
            40.0 * r() - 20.0,
        ]);
        let u = Vector2::new(200.0 * r() - 100.0, 200.0 * r() - 100.0);
        let a = obs.jacobian(&x, &u);
        for j in 0..6 {
            let h = 1e-6 * (1.0 + x[j].abs());
            let mut xp = x;
            let mut xm = x;
            xp[j] += h;
            xm[j] -= h;
            let fd = (obs.derivative(&xp, &u) - obs.derivative(&xm, &u)) / (2.0 * h);
            for i in 0..6 {
                let err = (a[(i, j)] - fd[i]).abs();
                // central differences: O(h^2) truncation plus O(eps f / h) rounding
                assert!(
                    err < 1e-5 * (1.0 + fd[i].abs()),
                    "A[{i},{j}] = {} vs {}",
                    a[(i, j)],
                    fd[i]
                );
            }
        }
    }
}

/// A smooth sit-to-stand path (quintic in both angles) with exact derivatives.
fn path(t: f64) -> (Vector2, Vector2, Vector2) {
    let (t0, t1) = (0.5, 2.0);
    let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    let inside = t > t0 && t < t1;
    let p = 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
    let dp = if inside {
        (30.0 * s * s - 60.0 * s.powi(3) + 30.0 * s.powi(4)) / (t1 - t0)
    } else {
        0.0
    };
    let ddp = if inside {
        (60.0 * s - 180.0 * s * s + 120.0 * s.powi(3)) / (t1 - t0).powi(2)
    } else {
        0.0
    };
    let a = Vector2::new(100.0 * DEG, 5.0 * DEG);
    let b = Vector2::new(90.0 * DEG, 90.0 * DEG);
    (a + (b - a) * p, (b - a) * dp, (b - a) * ddp)
}

#[test]
fn grf_statics_reproduce_model_torques() {
    let m = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08).unwrap();
    let foot = FootParams::DEFAULT;
    let g = BodyParams::REFERENCE.g;
    let exact = GrfEstimator::new(&BodyParams::reference(), foot, true, true);
    let plain = GrfEstimator::new(&BodyParams::reference(), foot, true, false);
    let mut worst_plain = 0.0_f64;
    for k in 0..=3000 {
        let (q, qd, qdd) = path(k as f64 * 1e-3);
        let u = m.inverse(&q, &qd, &qdd);
        let fa = m.ankle_reaction(&q, &qd, &qdd);
        let r = foot.ground_reaction(&fa, u.x, g).unwrap();
        let s = foot.split(&r);
        let e = exact.torques(&s, q.x, qdd.x);
        assert!((e - u).abs().max() < 1e-9, "t={k} ms: {e} vs {u}");
        let p = plain.torques(&s, q.x, 0.0);
        worst_plain = worst_plain.max((p - u).abs().max());
    }
    // The dropped inertia term (J1 - m1 l1^2/2) phi1'' is small over the STS (erratum 3).
    assert!(worst_plain < 0.1, "{worst_plain}");
    assert!(
        worst_plain > 1e-4,
        "the inertia term should be visible: {worst_plain}"
    );
}

fn static_sample(k: u64, body: &BodyParams, bias_nm: f64) -> Sample {
    // Seated at rest, the GRF torque offset by `bias_nm` at the knee through the toe force: the
    // knee torque (27) depends on the toe force through M_A (-s_T) and F_Az (-l1 cos phi1).
    let v = body.values();
    let m = Model::new(*body, SeatKind::Balanced, 0.08).unwrap();
    let q = Vector2::new(v.phi1_0, v.phi2_0);
    let fa = m.ankle_reaction(&q, &Vector2::zeros(), &Vector2::zeros());
    let foot = FootParams::DEFAULT;
    let r = foot.ground_reaction(&fa, 0.0, v.g).unwrap();
    let mut s = foot.split(&r);
    let dmk_dtoe = -foot.toe_m - v.l1 * v.phi1_0.cos();
    s.toe_normal_n += bias_nm / dmk_dtoe;
    Sample {
        time_us: k * 1000,
        ankle_angle_rad: q.x,
        knee_flexion_rad: q.x - q.y,
        insole: InsoleForces { ..s },
        valid: InputValidity::ALL,
    }
}

#[test]
fn constant_disturbance_is_recovered() {
    let body = BodyParams::reference();
    let mut est = Estimator::new(EstimatorConfig::default()).unwrap();
    let mut last = None;
    for k in 0..3000 {
        last = Some(est.step(&static_sample(k, &body, 10.0)));
    }
    let e = last.unwrap();
    // u~ carries the 10 N m knee bias (and the ankle share of the toe force); the observer
    // attributes it to z, so u^ returns to the true (zero) torques.
    assert!((e.grf.y - 10.0).abs() < 1e-9, "{}", e.grf);
    assert!(
        (e.disturbance - e.grf).abs().max() < 1e-3,
        "{} vs {}",
        e.disturbance,
        e.grf
    );
    assert!(e.obs.abs().max() < 1e-3, "{}", e.obs);
    assert_eq!(e.obs, e.grf - e.disturbance);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn covariance_stays_symmetric_positive_definite(seed in any::<u64>(), drop_rate in 0.0f64..0.5) {
        let mut rng = Lcg(seed);
        let mut est = Estimator::new(EstimatorConfig { body: BodyParams::modified(), ..EstimatorConfig::default() }).unwrap();
        let body = BodyParams::reference();
        let m = Model::new(body, SeatKind::Balanced, 0.08).unwrap();
        let foot = FootParams::DEFAULT;
        for k in 0..3001u64 {
            let (q, qd, qdd) = path(k as f64 * 1e-3);
            let u = m.inverse(&q, &qd, &qdd);
            let fa = m.ankle_reaction(&q, &qd, &qdd);
            let r = foot.ground_reaction(&fa, u.x, 9.81).unwrap();
            let mut s = foot.split(&r);
            s.toe_normal_n += 5.0 * (rng.next() - 0.5);
            s.heel_shear_n = 0.0;
            s.toe_shear_n = 0.0;
            let sample = Sample {
                time_us: k * 1000,
                ankle_angle_rad: q.x + 1e-4 * (rng.next() - 0.5),
                knee_flexion_rad: q.x - q.y + 1e-4 * (rng.next() - 0.5),
                insole: s,
                valid: InputValidity { ankle: rng.next() >= drop_rate, knee: rng.next() >= drop_rate, insole: rng.next() >= drop_rate },
            };
            let e = est.step(&sample);
            prop_assert!(e.obs.x.is_finite() && e.obs.y.is_finite());
            let p = est.covariance();
            prop_assert!((p - p.transpose()).abs().max() <= 1e-9 * p.abs().max());
            prop_assert!(is_positive_definite(p));
        }
    }
}

/// The OBS validity flags of 2000 samples when `angles(k)` (phi1, knee flexion) are fed from a
/// start, with the seated forces and `valid(k)` for both angles.
fn obs_valid_flags(angles: impl Fn(u64) -> (f64, f64), valid: impl Fn(u64) -> bool) -> Vec<bool> {
    let body = BodyParams::reference();
    let mut est = Estimator::new(EstimatorConfig::default()).unwrap();
    (0..2000)
        .map(|k| {
            let mut s = static_sample(k, &body, 0.0);
            (s.ankle_angle_rad, s.knee_flexion_rad) = angles(k);
            s.valid.ankle = valid(k);
            s.valid.knee = valid(k);
            est.step(&s).obs_valid
        })
        .collect()
}

fn first_valid(flags: &[bool]) -> Option<usize> {
    flags.iter().position(|&v| v)
}

#[test]
fn obs_is_valid_after_a_start_at_rest_with_id_and_after_its_window_otherwise() {
    let est = Estimator::new(EstimatorConfig::default()).unwrap();
    let (settle, window) = (
        est.id_settle_samples() as usize,
        est.obs_start_settle_samples() as usize,
    );
    assert_eq!((settle, window), (64, 500)); // 8 SVF time constants; 0.5 s at 1 kHz
    let body = BodyParams::reference();
    let v = body.values();
    let seated = (v.phi1_0, v.phi1_0 - v.phi2_0);
    // At rest (within the 2 mrad spread, here 1.5 mrad of noise-like wobble): valid with ID.
    let wobble = |k: u64| {
        let d = if k.is_multiple_of(2) {
            0.75e-3
        } else {
            -0.75e-3
        };
        (seated.0 + d, seated.1 + d) // phi1 spreads 1.5 mrad, phi2 = phi1 - flexion none
    };
    assert_eq!(
        first_valid(&obs_valid_flags(wobble, |_| true)),
        Some(settle - 1)
    );
    // Moving at 0.1 rad/s (6.4 mrad over the window): the whole window, then valid throughout.
    let moving = |k: u64| (seated.0 - 1e-4 * k as f64, seated.1 - 1e-4 * k as f64);
    let flags = obs_valid_flags(moving, |_| true);
    assert_eq!(first_valid(&flags), Some(window));
    assert!(flags[window..].iter().all(|&v| v));
    // At rest with an angle lost inside the rest window: the window counts the samples with
    // both angles (one more sample).
    assert_eq!(
        first_valid(&obs_valid_flags(|_| seated, |k| k != 10)),
        Some(settle)
    );
    // Moving with a lost angle: the start window counts valid samples too.
    let flags = obs_valid_flags(moving, |k| k != 10);
    assert_eq!(first_valid(&flags), Some(window + 1));
    // A lost run after the rest window (20 samples) costs its own recovery (as long as the run),
    // not a new start window.
    let flags = obs_valid_flags(|_| seated, |k| !(100..120).contains(&k));
    assert_eq!(first_valid(&flags), Some(settle - 1));
    assert!(!flags[119] && !flags[120 + 19] && flags[120 + 20]);
}
