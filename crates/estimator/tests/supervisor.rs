//! Tests of the fault ladder (`Supervisor`) and the command shaper (`Shaper`) on their own, with
//! the default thresholds (`SupervisorConfig::default`, `ShapingConfig::default`) at 1 ms.

use orthosis_estimator::supervisor::{
    CycleHealth, InputCause, Shaper, ShapingConfig, Supervisor, SupervisorAction, SupervisorConfig,
    OVERRUN_WINDOW_CYCLES,
};
use orthosis_estimator::wire::{EstimatorState, FaultCode};
use proptest::prelude::*;

const DT: f64 = 1e-3;
const DEG: f64 = core::f64::consts::PI / 180.0;

fn healthy() -> CycleHealth {
    CycleHealth::nominal(true)
}

/// A supervisor that has passed its start-up and assists with the full gain.
fn assisting() -> Supervisor {
    let cfg = SupervisorConfig::default();
    let mut s = Supervisor::new(cfg, DT).unwrap();
    let h = healthy();
    for _ in 0..cfg.startup_cycles {
        s.update(&h, 0.0);
    }
    assert_eq!(s.state(), EstimatorState::Assist);
    for _ in 0..200 {
        s.update(&h, 0.0);
    }
    assert_eq!(s.gain(), 1.0);
    s
}

#[test]
fn startup_waits_the_configured_cycles() {
    let cfg = SupervisorConfig::default();
    let mut s = Supervisor::new(cfg, DT).unwrap();
    let mut h = healthy();
    h.started = false;
    s.update(&h, 0.0);
    assert_eq!(s.state(), EstimatorState::Init);
    h.started = true;
    for n in 1..=cfg.startup_cycles {
        s.update(&h, 0.0);
        let want = if n < cfg.startup_cycles {
            EstimatorState::Standby
        } else {
            EstimatorState::Assist
        };
        assert_eq!(s.state(), want, "cycle {n}");
    }
}

fn ladder(cause: InputCause, input: usize) -> (u16, u16, FaultCode) {
    let mut s = assisting();
    let mut h = healthy();
    let mut degraded = 0;
    for n in 1..=20u16 {
        let slot = match input {
            0 => &mut h.encoder,
            1 => &mut h.insole,
            _ => &mut h.drive,
        };
        slot.record(Some(cause));
        s.update(&h, 50.0);
        if degraded == 0 && s.state() == EstimatorState::Degraded {
            degraded = n;
        }
        if s.state() == EstimatorState::SafeStop {
            return (degraded, n, s.fault());
        }
    }
    panic!("no safe stop");
}

#[test]
fn ladder_degrades_at_4_and_stops_at_10_with_the_cause() {
    use InputCause::*;
    for (cause, input, fault) in [
        (Missing, 0, FaultCode::EncoderTimeout),
        (Invalid, 0, FaultCode::EncoderInvalid),
        (Implausible, 0, FaultCode::ImplausibleInput),
        (Missing, 1, FaultCode::InsoleTimeout),
        (Invalid, 1, FaultCode::InsoleInvalid),
        (Implausible, 1, FaultCode::ImplausibleInput),
        (Missing, 2, FaultCode::DriveTimeout),
        (Invalid, 2, FaultCode::DriveTimeout),
    ] {
        assert_eq!(ladder(cause, input), (4, 10, fault), "{cause:?} on {input}");
    }
}

#[test]
fn degraded_recovers_after_20_good_cycles_and_the_gain_ramps() {
    let mut s = assisting();
    let mut h = healthy();
    for _ in 0..4 {
        h.insole.record(Some(InputCause::Missing));
        s.update(&h, 0.0);
    }
    assert_eq!(s.state(), EstimatorState::Degraded);
    assert!((s.gain() - 0.99).abs() < 1e-12);
    h.insole.record(None);
    for n in 1..=20 {
        s.update(&h, 0.0);
        let want = if n < 20 {
            EstimatorState::Degraded
        } else {
            EstimatorState::Assist
        };
        assert_eq!(s.state(), want, "good cycle {n}");
    }
    // 19 more steps down, then one up
    assert!(
        (s.gain() - (0.99 - 0.19 + 0.01)).abs() < 1e-9,
        "{}",
        s.gain()
    );
}

#[test]
fn immediate_faults() {
    type Set = fn(&mut CycleHealth);
    let cases: [(Set, FaultCode); 4] = [
        (|h| h.estop = true, FaultCode::Estop),
        (|h| h.drive_fault = true, FaultCode::DriveFault),
        (|h| h.observer_finite = false, FaultCode::NonFinite),
        (|h| h.divergence = true, FaultCode::Divergence),
    ];
    for (set, fault) in cases {
        let mut s = assisting();
        let mut h = healthy();
        set(&mut h);
        s.update(&h, 80.0);
        assert_eq!(s.state(), EstimatorState::SafeStop);
        assert_eq!(s.fault(), fault);
        // latched
        for _ in 0..1000 {
            s.update(&healthy(), 0.0);
        }
        assert_eq!(s.state(), EstimatorState::SafeStop);
        assert_eq!(s.fault(), fault);
    }
}

#[test]
fn overruns_counted_over_64_cycles() {
    let mut s = assisting();
    let mut h = healthy();
    // 4 in a row: nothing
    for _ in 0..4 {
        h.overrun = true;
        s.update(&h, 0.0);
    }
    assert_eq!(s.state(), EstimatorState::Assist);
    // the 5th within 64 cycles, 50 cycles later
    h.overrun = false;
    for _ in 0..50 {
        s.update(&h, 0.0);
    }
    h.overrun = true;
    s.update(&h, 0.0);
    assert_eq!(s.fault(), FaultCode::Overrun);
    // 4 overruns every 64 cycles never stop
    let mut s = assisting();
    for n in 0..1000u32 {
        let mut h = healthy();
        h.overrun = n % 16 == 0;
        s.update(&h, 0.0);
    }
    assert_eq!(s.state(), EstimatorState::Assist);
}

#[test]
fn ramp_time_depends_on_the_support_given() {
    let cfg = SupervisorConfig::default();
    for (command, estop, ramp) in [
        (80.0, false, cfg.safe_stop_ramp_rising_s),
        (-40.0, false, cfg.safe_stop_ramp_rising_s),
        (10.0, false, cfg.safe_stop_ramp_rising_s),
        (9.99, false, cfg.safe_stop_ramp_static_s),
        (0.0, false, cfg.safe_stop_ramp_static_s),
        (80.0, true, cfg.safe_stop_ramp_static_s),
    ] {
        let mut s = assisting();
        let mut h = healthy();
        if estop {
            h.estop = true;
        } else {
            h.divergence = true;
        }
        s.update(&h, command);
        assert_eq!(s.safe_stop_ramp_s(), ramp, "{command} {estop}");
        let f: f64 = command;
        assert!((s.safe_stop_rate_nm_s() - f.abs() / ramp).abs() < 1e-9);
    }
}

fn stopped() -> Supervisor {
    let mut s = assisting();
    let mut h = healthy();
    h.divergence = true;
    s.update(&h, 30.0);
    assert_eq!(s.state(), EstimatorState::SafeStop);
    s
}

#[test]
fn re_enable_restarts_the_filters_and_passes_after_the_self_check() {
    let cfg = SupervisorConfig::default();
    let mut s = stopped();
    let mut h = healthy();
    h.re_enable = true;
    assert_eq!(s.update(&h, 0.0), SupervisorAction::RestartFilters);
    assert!(s.self_check_running());
    h.re_enable = false;
    for n in 1..cfg.self_check_cycles {
        assert_eq!(s.update(&h, 0.0), SupervisorAction::None, "cycle {n}");
        assert_eq!(s.state(), EstimatorState::SafeStop);
        assert_eq!(s.fault(), FaultCode::Divergence);
    }
    assert_eq!(s.update(&h, 0.0), SupervisorAction::Enabled);
    assert_eq!(s.state(), EstimatorState::Standby);
    assert_eq!(s.fault(), FaultCode::None);
    for _ in 0..cfg.startup_cycles {
        s.update(&h, 0.0);
    }
    assert_eq!(s.state(), EstimatorState::Assist);
}

#[test]
fn self_check_needs_the_command_at_zero() {
    let cfg = SupervisorConfig::default();
    let mut s = stopped();
    let mut h = healthy();
    h.re_enable = true;
    s.update(&h, 5.0);
    h.re_enable = false;
    for _ in 0..500 {
        assert_eq!(s.update(&h, 5.0), SupervisorAction::None);
    }
    assert!(
        s.self_check_running(),
        "a ramping command holds the check, it does not fail it"
    );
    // 49 cycles at zero are not enough, the 50th is.
    for n in 1..cfg.self_check_cycles {
        assert_eq!(s.update(&h, 0.0), SupervisorAction::None, "zero cycle {n}");
        assert_eq!(s.state(), EstimatorState::SafeStop);
    }
    assert_eq!(s.update(&h, 0.0), SupervisorAction::Enabled);
    assert_eq!(s.state(), EstimatorState::Standby);
}

#[test]
fn self_check_counts_only_consecutive_cycles_at_zero() {
    // The defect of issue 9: the check counted healthy cycles from the re-enable and needed zero
    // only on the last one (4 cycles at zero were enough).
    let cfg = SupervisorConfig::default();
    let mut s = stopped();
    let mut h = healthy();
    h.re_enable = true;
    s.update(&h, 7.0);
    h.re_enable = false;
    for _ in 0..46 {
        s.update(&h, 0.5);
    }
    for _ in 0..4 {
        assert_eq!(s.update(&h, 0.0), SupervisorAction::None);
    }
    assert_eq!(s.state(), EstimatorState::SafeStop);
    // A non-zero cycle in the middle restarts the count.
    for _ in 0..30 {
        s.update(&h, 0.0);
    }
    s.update(&h, 1e-3);
    for n in 1..cfg.self_check_cycles {
        assert_eq!(s.update(&h, 0.0), SupervisorAction::None, "zero cycle {n}");
    }
    assert_eq!(s.update(&h, 0.0), SupervisorAction::Enabled);
}

#[test]
fn a_re_enable_with_an_immediate_fault_in_its_cycle_starts_nothing() {
    type Set = fn(&mut CycleHealth);
    let cases: [Set; 4] = [
        |h| h.drive_fault = true,
        |h| h.estop = true,
        |h| h.divergence = true,
        |h| h.observer_finite = false,
    ];
    for set in cases {
        let mut s = stopped();
        let mut h = healthy();
        h.re_enable = true;
        set(&mut h);
        assert_eq!(s.update(&h, 0.0), SupervisorAction::None);
        assert!(!s.self_check_running());
        for _ in 0..100 {
            s.update(&healthy(), 0.0);
        }
        assert_eq!(s.state(), EstimatorState::SafeStop);
    }
}

/// Every wait the docs state ("N consecutive cycles with X") at N - 1 (not enough) and N.
#[test]
fn every_stated_wait_at_n_minus_1_and_n() {
    let cfg = SupervisorConfig::default();
    // degrade_after and safe_stop_after: consecutive invalid cycles of one input.
    for input in 0..3 {
        let mut s = assisting();
        let mut h = healthy();
        for n in 1..=cfg.safe_stop_after {
            match input {
                0 => h.encoder.record(Some(InputCause::Missing)),
                1 => h.insole.record(Some(InputCause::Missing)),
                _ => h.drive.record(Some(InputCause::Missing)),
            }
            s.update(&h, 50.0);
            let want = if n < cfg.degrade_after {
                EstimatorState::Assist
            } else if n < cfg.safe_stop_after {
                EstimatorState::Degraded
            } else {
                EstimatorState::SafeStop
            };
            assert_eq!(s.state(), want, "input {input} invalid cycle {n}");
        }
        // not consecutive: 9 invalid, 1 valid, 9 invalid never stops
        let mut s = assisting();
        let mut h = healthy();
        for n in 0..100u16 {
            let bad = n % 10 != 9;
            let cause = if bad { Some(InputCause::Missing) } else { None };
            match input {
                0 => h.encoder.record(cause),
                1 => h.insole.record(cause),
                _ => h.drive.record(cause),
            }
            s.update(&h, 50.0);
            assert_ne!(s.state(), EstimatorState::SafeStop, "cycle {n}");
        }
    }
    // recover_after: consecutive all-valid cycles in DEGRADED (one bad cycle restarts it).
    let mut s = assisting();
    let mut h = healthy();
    for _ in 0..cfg.degrade_after {
        h.insole.record(Some(InputCause::Missing));
        s.update(&h, 0.0);
    }
    assert_eq!(s.state(), EstimatorState::Degraded);
    h.insole.record(None);
    for _ in 1..cfg.recover_after {
        s.update(&h, 0.0);
    }
    h.insole.record(Some(InputCause::Missing));
    s.update(&h, 0.0);
    h.insole.record(None);
    for n in 1..cfg.recover_after {
        s.update(&h, 0.0);
        assert_eq!(s.state(), EstimatorState::Degraded, "good cycle {n}");
    }
    s.update(&h, 0.0);
    assert_eq!(s.state(), EstimatorState::Assist);
    // overrun_cycles within the window: N - 1 never stops, N does.
    let mut s = assisting();
    let mut h = healthy();
    for n in 0..OVERRUN_WINDOW_CYCLES {
        h.overrun = n < u32::from(cfg.overrun_cycles) - 1;
        s.update(&h, 0.0);
    }
    assert_eq!(s.state(), EstimatorState::Assist);
    h.overrun = true;
    s.update(&h, 0.0);
    assert_eq!(
        s.state(),
        EstimatorState::Assist,
        "the first overruns left the window"
    );
    let mut s = assisting();
    for n in 0..u32::from(cfg.overrun_cycles) {
        h.overrun = true;
        s.update(&h, 0.0);
        let want = if n + 1 < u32::from(cfg.overrun_cycles) {
            EstimatorState::Assist
        } else {
            EstimatorState::SafeStop
        };
        assert_eq!(s.state(), want, "overrun {}", n + 1);
    }
}

#[test]
fn self_check_fails_on_any_bad_cycle_and_an_estop_aborts_it() {
    type Set = fn(&mut CycleHealth);
    let cases: [(Set, FaultCode); 6] = [
        (
            |h| h.insole.record(Some(InputCause::Missing)),
            FaultCode::SelfCheckFailed,
        ),
        (
            |h| h.encoder.record(Some(InputCause::Invalid)),
            FaultCode::SelfCheckFailed,
        ),
        (|h| h.divergence = true, FaultCode::SelfCheckFailed),
        (|h| h.overrun = true, FaultCode::SelfCheckFailed),
        (|h| h.drive_fault = true, FaultCode::SelfCheckFailed),
        (|h| h.estop = true, FaultCode::Estop),
    ];
    for (set, fault) in cases {
        let mut s = stopped();
        let mut h = healthy();
        h.re_enable = true;
        s.update(&h, 0.0);
        h.re_enable = false;
        for _ in 0..20 {
            s.update(&h, 0.0);
        }
        set(&mut h);
        s.update(&h, 0.0);
        assert!(!s.self_check_running());
        assert_eq!(s.fault(), fault);
        for _ in 0..100 {
            s.update(&healthy(), 0.0);
        }
        assert_eq!(
            s.state(),
            EstimatorState::SafeStop,
            "latched until a new re-enable"
        );
    }
}

// --- Shaper --------------------------------------------------------------------------------------

const FLEX: f64 = 45.0 * DEG;

#[test]
fn shaper_rate_and_hard_limits() {
    let cfg = ShapingConfig::default();
    let mut s = Shaper::new(cfg, DT).unwrap();
    let mut prev = 0.0;
    for n in 0..200 {
        let c = s.shape(1e6, FLEX, None);
        assert!((c - prev) <= cfg.rate_limit_nm_s * DT + 1e-12, "cycle {n}");
        assert!(c <= cfg.hard_limit_nm);
        prev = c;
    }
    assert_eq!(prev, cfg.hard_limit_nm);
    // NaN and infinite targets move the command toward zero
    let c = s.shape(f64::NAN, FLEX, None);
    assert!((c - (cfg.hard_limit_nm - 2.0)).abs() < 1e-12);
    let c2 = s.shape(f64::NEG_INFINITY, FLEX, None);
    assert!((c2 - (c - 2.0)).abs() < 1e-12);
}

#[test]
fn bus_limit_only_lowers_and_falls_at_the_rate_limit() {
    let cfg = ShapingConfig::default();
    let mut s = Shaper::new(cfg, DT).unwrap();
    for _ in 0..100 {
        s.shape(100.0, FLEX, None);
    }
    assert_eq!(s.command_nm(), 100.0);
    s.request_limit(20.0);
    s.request_limit(50.0); // above: ignored
    s.request_limit(f64::NAN);
    s.request_limit(-5.0);
    assert_eq!(s.requested_limit_nm(), 20.0);
    for n in 1..=60 {
        let c = s.shape(100.0, FLEX, None);
        let want_limit = (cfg.hard_limit_nm - 2.0 * n as f64).max(20.0);
        assert!((s.active_limit_nm() - want_limit).abs() < 1e-9, "{n}");
        assert!(c.abs() <= s.active_limit_nm() + 1e-12);
    }
    assert_eq!(s.command_nm(), 20.0);
    s.reset_limit();
    assert_eq!(s.active_limit_nm(), cfg.hard_limit_nm);
}

#[test]
fn end_stop_limits_follow_the_knee_flexion() {
    let cfg = ShapingConfig::default();
    let mut s = Shaper::new(cfg, DT).unwrap();
    // extension near full extension: limit 120 * (flex + 2 deg) / 10 deg
    for (flex_deg, ext) in [
        (-5.0, 0.0),
        (-2.0, 0.0),
        (0.0, 24.0),
        (3.0, 60.0),
        (20.0, 120.0),
    ] {
        let mut s2 = Shaper::new(cfg, DT).unwrap();
        for _ in 0..500 {
            s2.shape(1e3, flex_deg * DEG, None);
        }
        assert!(
            (s2.command_nm() - ext).abs() < 1e-9,
            "{flex_deg}: {}",
            s2.command_nm()
        );
    }
    // flexion torque near full flexion: limit 120 * (130 deg - flex) / 10 deg
    for _ in 0..500 {
        s.shape(-1e3, 125.0 * DEG, None);
    }
    assert!((s.command_nm() + 60.0).abs() < 1e-9);
    // unknown flexion: no torque
    let mut s3 = Shaper::new(cfg, DT).unwrap();
    assert_eq!(s3.shape(50.0, f64::NAN, None), 0.0);
}

#[test]
fn safe_stop_ramp_reaches_zero_in_exactly_the_ramp_time() {
    let cfg = ShapingConfig::default();
    for (c0, ramp_s) in [(80.0, 0.3), (-37.5, 0.3), (5.0, 0.05), (1e-3, 0.05)] {
        let mut s = Shaper::new(cfg, DT).unwrap();
        for _ in 0..1000 {
            s.shape(c0, FLEX, None);
        }
        assert_eq!(s.command_nm(), c0);
        let rate = f64::abs(c0) / ramp_s;
        let cycles = (ramp_s / DT).round() as usize;
        for n in 1..=cycles {
            let c = s.shape(c0, FLEX, Some(rate));
            if n < cycles {
                assert!(
                    c != 0.0 && c.signum() == c0.signum(),
                    "{c0}: cycle {n} = {c}"
                );
            } else {
                assert_eq!(c, 0.0, "{c0}: zero after {cycles} cycles");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Whatever the targets, flexions, bus requests and ramps: `|c| <= limit in force <= hard
    /// limit` and `|dc| <= rate limit * dt`, and the command is finite.
    #[test]
    fn shaper_invariants(
        steps in proptest::collection::vec(
            (
                prop_oneof![-1e4..1e4f64, Just(f64::NAN), Just(f64::INFINITY), Just(-f64::INFINITY)],
                prop_oneof![-1.0..3.0f64, Just(f64::NAN)],
                proptest::option::of(-10.0..400.0f64),
                proptest::option::of(prop_oneof![0.0..1e5f64, Just(f64::NAN), Just(f64::INFINITY)]),
            ),
            1..300,
        )
    ) {
        let cfg = ShapingConfig::default();
        let mut s = Shaper::new(cfg, DT).unwrap();
        let mut prev = 0.0;
        for (target, flex, request, ramp) in steps {
            if let Some(r) = request {
                s.request_limit(r);
            }
            let c = s.shape(target, flex, ramp);
            prop_assert!(c.is_finite());
            prop_assert!(s.active_limit_nm() <= cfg.hard_limit_nm);
            prop_assert!(c.abs() <= s.active_limit_nm() + 1e-12);
            prop_assert!((c - prev).abs() <= cfg.rate_limit_nm_s * DT + 1e-9);
            prev = c;
        }
    }
}

#[test]
fn estop_during_a_slow_ramp_makes_it_fast() {
    let cfg = SupervisorConfig::default();
    let mut s = assisting();
    let mut h = healthy();
    h.divergence = true;
    s.update(&h, 90.0);
    assert_eq!(s.safe_stop_ramp_s(), cfg.safe_stop_ramp_rising_s);
    let mut h = healthy();
    h.estop = true;
    s.update(&h, 60.0);
    assert_eq!(s.fault(), FaultCode::Estop);
    assert_eq!(s.safe_stop_ramp_s(), cfg.safe_stop_ramp_static_s);
    assert!((s.safe_stop_rate_nm_s() - 60.0 / cfg.safe_stop_ramp_static_s).abs() < 1e-9);
}
