//! The core's support of the subject calibration: the regressor against the inverse dynamics and
//! the ankle reaction it claims to reproduce, the fitted seat, and the model shear in the GRF
//! input (where the insole gives none).

use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::model::{BASE_PARAMETERS, BASE_PARAMETER_NAMES, WRENCH_ROWS};
use orthosis_estimator::{
    BodyParams, BodyValues, Estimator, EstimatorConfig, InputValidity, Model, ParamError, Sample,
    SeatKind, SeatLaw, SeatModel, Vector2,
};
use proptest::prelude::*;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// `Y theta + S [c_v, c_h]` at one configuration.
fn from_regressor(m: &Model, q: &Vector2, qd: &Vector2, qdd: &Vector2) -> [f64; WRENCH_ROWS] {
    let y = m.regressor(q, qd, qdd);
    let s = m.seat_regressor(q);
    let theta = m.base_parameters();
    let (c_v, c_h, _) = m.seat().coefficients();
    let mut out = [0.0; WRENCH_ROWS];
    for (i, o) in out.iter_mut().enumerate() {
        *o = (0..BASE_PARAMETERS)
            .map(|j| y[i][j] * theta[j])
            .sum::<f64>()
            + s[i][0] * c_v
            + s[i][1] * c_h;
    }
    out
}

fn direct(m: &Model, q: &Vector2, qd: &Vector2, qdd: &Vector2) -> [f64; WRENCH_ROWS] {
    let u = m.inverse(q, qd, qdd);
    let f = m.ankle_reaction(q, qd, qdd);
    [u.x, u.y, f.x, f.y]
}

fn body(scale: [f64; 7], d1: f64, d2: f64) -> BodyParams {
    let r = BodyParams::REFERENCE;
    BodyParams::new(BodyValues {
        m1: r.m1 * scale[0],
        m2: r.m2 * scale[1],
        m3: r.m3 * scale[2],
        j1: r.j1 * scale[3],
        j2: r.j2 * scale[4],
        l1: r.l1 * scale[5],
        l2: r.l2 * scale[6],
        d1,
        d2,
        ..r
    })
    .unwrap()
}

proptest! {
    /// The regressor reproduces the inverse dynamics (20) and the ankle reaction to 1e-9, with
    /// damping, every seat form, seated (seat active) and standing.
    #[test]
    fn regressor_reproduces_inverse_dynamics_and_ankle_reaction(
        scale in proptest::array::uniform7(0.7..1.3_f64),
        d in (0.0..2.0_f64, 0.0..2.0_f64),
        q in (60.0..120.0_f64, -10.0..100.0_f64),
        qd in (-4.0..4.0_f64, -4.0..4.0_f64),
        qdd in (-40.0..40.0_f64, -40.0..40.0_f64),
        seat in 0..3_usize,
    ) {
        let kind = [SeatKind::Balanced, SeatKind::Literal, SeatKind::None][seat];
        let m = Model::new(body(scale, d.0, d.1), kind, 0.08).unwrap();
        let (q, qd, qdd) = (
            Vector2::new(q.0 * DEG, q.1 * DEG),
            Vector2::new(qd.0, qd.1),
            Vector2::new(qdd.0, qdd.1),
        );
        let a = from_regressor(&m, &q, &qd, &qdd);
        let b = direct(&m, &q, &qd, &qdd);
        for (x, y) in a.iter().zip(b.iter()) {
            prop_assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()), "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn regressor_does_not_depend_on_the_body() {
    let q = Vector2::new(97.0 * DEG, 20.0 * DEG);
    let (qd, qdd) = (Vector2::new(-0.2, 1.1), Vector2::new(-3.0, 9.0));
    let a = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08).unwrap();
    let b = Model::new(BodyParams::modified(), SeatKind::Literal, 0.12).unwrap();
    assert_eq!(a.regressor(&q, &qd, &qdd), b.regressor(&q, &qd, &qdd));
    assert_eq!(BASE_PARAMETER_NAMES.len(), BASE_PARAMETERS);
}

#[test]
fn base_parameters_are_the_model_coefficients() {
    let m = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08).unwrap();
    let p = BodyParams::REFERENCE;
    let th = m.base_parameters();
    let (g1, g2) = m.gravity_coefficients();
    assert!((th[0] - (p.j1 + (p.m2 + p.m3) * p.l1 * p.l1)).abs() < 1e-12);
    assert!((th[1] - (p.j2 + (0.25 * p.m2 + p.m3) * p.l2 * p.l2)).abs() < 1e-12);
    assert_eq!(th[2], m.coupling());
    assert_eq!((th[3], th[4]), (g1, g2));
    assert!((th[7] - (p.m1 + p.m2 + p.m3) * p.g).abs() < 1e-12);
}

#[test]
fn fitted_seat_equals_the_derived_one_with_its_coefficients() {
    let m = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08).unwrap();
    let law = m.seat().law();
    let f = Model::with_seat(*m.body(), SeatModel::from_law(&law).unwrap());
    assert_eq!(f.seat().kind(), SeatKind::Fitted);
    for q in [(100.0, 5.0), (98.0, 30.0), (90.0, 90.0)] {
        let q = Vector2::new(q.0 * DEG, q.1 * DEG);
        let (qd, qdd) = (Vector2::new(0.1, 0.5), Vector2::new(-1.0, 4.0));
        assert_eq!(m.inverse(&q, &qd, &qdd), f.inverse(&q, &qd, &qdd));
    }
    let bad = SeatLaw {
        vertical_n_per_m2: -1.0,
        ..law
    };
    assert_eq!(
        SeatModel::from_law(&bad),
        Err(ParamError::Negative("seat_law.vertical"))
    );
    let nan = SeatLaw {
        seat_off_height_m: f64::NAN,
        ..law
    };
    assert!(matches!(
        SeatModel::from_law(&nan),
        Err(ParamError::NotFinite(_))
    ));
    assert!(SeatModel::new(m.body(), SeatKind::Fitted, 0.08).is_err());
}

#[test]
fn estimator_config_checks_the_fitted_seat() {
    let law = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08)
        .unwrap()
        .seat()
        .law();
    let ok = EstimatorConfig {
        seat: SeatKind::Fitted,
        seat_law: law.to_array(),
        ..EstimatorConfig::default()
    };
    assert!(Estimator::new(ok).is_ok());
    for bad in [
        EstimatorConfig {
            seat: SeatKind::Fitted,
            ..EstimatorConfig::default()
        },
        EstimatorConfig {
            seat_law: law.to_array(),
            ..EstimatorConfig::default()
        },
        EstimatorConfig {
            seat_calibration: true,
            ..ok
        },
        EstimatorConfig {
            model_shear_cutoff_hz: -1.0,
            ..EstimatorConfig::default()
        },
    ] {
        assert!(Estimator::new(bad).is_err(), "{bad:?}");
    }
}

/// A sample of the true model moving at constant acceleration from a pose, with the insole
/// readings of the static foot without shear.
fn samples(m: &Model, n: usize) -> Vec<(Sample, f64)> {
    let foot = orthosis_estimator::FootParams::DEFAULT;
    let dt = 1e-3;
    let q0 = Vector2::new(96.0 * DEG, 30.0 * DEG);
    let qdd = Vector2::new(-0.5, 2.0);
    (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let q = q0 + qdd * (0.5 * t * t);
            let qd = qdd * t;
            let u = m.inverse(&q, &qd, &qdd);
            let fa = m.ankle_reaction(&q, &qd, &qdd);
            let r = foot.ground_reaction(&fa, u.x, m.p().g).unwrap();
            let ins = foot.split(&r);
            let s = Sample {
                time_us: k as u64 * 1000,
                ankle_angle_rad: q.x,
                knee_flexion_rad: q.x - q.y,
                insole: InsoleForces {
                    toe_shear_n: 0.0,
                    heel_shear_n: 0.0,
                    ..ins
                },
                valid: InputValidity::ALL,
            };
            (s, r.shear_n)
        })
        .collect()
}

#[test]
fn model_shear_replaces_the_missing_shear() {
    let m = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08).unwrap();
    let base = EstimatorConfig {
        grf_shear: false,
        ..EstimatorConfig::default()
    };
    let mut without = Estimator::new(base).unwrap();
    let mut with = Estimator::new(EstimatorConfig {
        model_shear: true,
        ..base
    })
    .unwrap();
    let mut measured = Estimator::new(EstimatorConfig::default()).unwrap();
    let data = samples(&m, 600);
    let (mut worst_with, mut worst_without) = (0.0_f64, 0.0_f64);
    for (k, (s, shear)) in data.iter().enumerate() {
        let a = with.step(s);
        let b = without.step(s);
        // the same sample with the true shear on the toe
        let mut sm = *s;
        sm.insole.toe_shear_n = *shear;
        let c = measured.step(&sm);
        if k > 300 {
            // after the model shear's SVF has settled on the constant acceleration
            worst_with = worst_with.max((a.grf.y - c.grf.y).abs());
            worst_without = worst_without.max((b.grf.y - c.grf.y).abs());
        }
    }
    assert!(
        worst_without > 5.0,
        "the missing shear matters: {worst_without}"
    );
    eprintln!("model shear: {worst_with} N m off, without: {worst_without} N m off");
    assert!(
        worst_with < 0.05 * worst_without,
        "{worst_with} vs {worst_without}"
    );
}

#[test]
fn model_shear_has_no_effect_with_measured_shear() {
    let m = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08).unwrap();
    let mut a = Estimator::new(EstimatorConfig::default()).unwrap();
    let mut b = Estimator::new(EstimatorConfig {
        model_shear: true,
        ..EstimatorConfig::default()
    })
    .unwrap();
    for (s, _) in samples(&m, 200) {
        assert_eq!(a.step(&s), b.step(&s));
    }
}
