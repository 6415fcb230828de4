//! `Estimator::try_step`: the sample time must follow the previous one by dt (+-45 %, `TIME_JITTER_FRACTION`).

use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::{
    Estimator, EstimatorConfig, InputValidity, Sample, StepError, STEP_JITTER_FRACTION,
};

fn sample(time_us: u64) -> Sample {
    Sample {
        time_us,
        ankle_angle_rad: 1.74,
        knee_flexion_rad: 1.65,
        insole: InsoleForces {
            toe_normal_n: 25.0,
            heel_normal_n: 80.0,
            toe_shear_n: 0.0,
            heel_shear_n: 0.0,
        },
        valid: InputValidity::ALL,
    }
}

#[test]
fn jitter_within_the_tolerance_is_accepted_at_a_fractional_rate() {
    // 1024 Hz: 976.5625 us, rounded to whole microseconds by the caller.
    let cfg = EstimatorConfig {
        dt: 1.0 / 1024.0,
        ..EstimatorConfig::default()
    };
    let mut est = Estimator::new(cfg).expect("valid config");
    for k in 0..2048_u64 {
        let t = (k as f64 * 976.5625).round() as u64;
        assert!(est.try_step(&sample(t)).is_ok(), "k = {k}");
    }
    assert_eq!(STEP_JITTER_FRACTION, 0.45);
}

#[test]
fn backwards_equal_and_jumping_times_are_refused_without_a_step() {
    let mut est = Estimator::new(EstimatorConfig::default()).expect("valid config");
    assert!(est.try_step(&sample(1_000)).is_ok());
    let before = *est.state();
    assert_eq!(
        est.try_step(&sample(1_000)),
        Err(StepError::TimeNotIncreasing {
            previous_us: 1_000,
            time_us: 1_000
        })
    );
    assert_eq!(
        est.try_step(&sample(500)),
        Err(StepError::TimeNotIncreasing {
            previous_us: 1_000,
            time_us: 500
        })
    );
    assert_eq!(
        est.try_step(&sample(5_001_000)),
        Err(StepError::TimeJump {
            previous_us: 1_000,
            time_us: 5_001_000,
            dt_us: 1_000
        })
    );
    // Too early (half a period) and one lost sample (two periods) are jumps too.
    assert!(matches!(
        est.try_step(&sample(1_500)),
        Err(StepError::TimeJump { .. })
    ));
    assert!(matches!(
        est.try_step(&sample(3_000)),
        Err(StepError::TimeJump { .. })
    ));
    assert_eq!(*est.state(), before, "a refused sample changes nothing");
    assert!(est.try_step(&sample(2_400)).is_ok(), "+40 % is jitter");
    assert_eq!(est.previous_time_us(), Some(2_400));
    est.reset();
    assert_eq!(est.previous_time_us(), None);
    assert!(
        est.try_step(&sample(0)).is_ok(),
        "a reset starts a new recording"
    );
}

#[test]
fn the_message_says_what_to_do() {
    let e = StepError::TimeJump {
        previous_us: 0,
        time_us: 5_000_000,
        dt_us: 1_000,
    };
    let text = e.to_string();
    assert!(
        text.contains("5000000 us after") && text.contains("reset()"),
        "{text}"
    );
}
