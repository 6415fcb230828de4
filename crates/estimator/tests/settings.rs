//! The configuration table (`settings`): every config validates in the core, whichever
//! constructor a Rust user calls; names are unique; labels round-trip.

use orthosis_estimator::node::{AssistSource, Node, NodeConfig, Verdict};
use orthosis_estimator::observer::{Observer, ObserverConfig};
use orthosis_estimator::settings::{Count, Field, Labelled, Rule, Settings, Slot};
use orthosis_estimator::supervisor::{Shaper, ShapingConfig, Supervisor, SupervisorConfig};
use orthosis_estimator::{
    BodyParams, Estimator, EstimatorConfig, FootParams, Model, ParamError, SeatKind,
};

const DT: f64 = 1e-3;

fn names<S: Settings>(mut s: S) -> Vec<&'static str> {
    let mut out = Vec::new();
    s.fields(&mut |f: Field<'_>| out.push(f.name));
    out
}

#[test]
fn defaults_validate() {
    assert_eq!(BodyParams::REFERENCE.validate(), Ok(()));
    assert_eq!(BodyParams::MODIFIED.validate(), Ok(()));
    assert_eq!(FootParams::DEFAULT.validate(), Ok(()));
    assert_eq!(ObserverConfig::default().validate(), Ok(()));
    assert_eq!(EstimatorConfig::default().validate(), Ok(()));
    assert_eq!(SupervisorConfig::default().validate(), Ok(()));
    assert_eq!(ShapingConfig::default().validate(), Ok(()));
    assert_eq!(NodeConfig::default().validate(), Ok(()));
}

#[test]
fn node_fields_are_unique_and_flat() {
    let n = names(NodeConfig::default());
    let mut sorted = n.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), n.len(), "duplicate names in {n:?}");
    // The node's own fields, then every field of the shaping and the supervisor.
    let expected =
        4 + names(ShapingConfig::default()).len() + names(SupervisorConfig::default()).len();
    assert_eq!(n.len(), expected);
    assert_eq!(
        &n[..5],
        [
            "estimator",
            "assist_ratio",
            "source",
            "delay_horizon_cycles",
            "hard_limit_nm"
        ]
    );
    assert!(n.contains(&"require_drive_feedback"));
    let e = names(EstimatorConfig::default());
    assert!(
        e.contains(&"process_noise")
            && e.contains(&"measurement_noise")
            && !e.contains(&"observer")
    );
    assert_eq!(names(BodyParams::REFERENCE).len(), 12);
}

/// `S::default()` changed by `f`.
fn with<S: Default>(f: impl FnOnce(&mut S)) -> S {
    let mut s = S::default();
    f(&mut s);
    s
}

#[test]
fn the_ladder_is_checked_by_the_core() {
    let order = ParamError::Order {
        lower: "degrade_after",
        upper: "safe_stop_after",
    };
    let bad = with(|s: &mut SupervisorConfig| s.safe_stop_after = s.degrade_after);
    assert_eq!(Supervisor::new(bad, DT).err(), Some(order));
    let node = with(|n: &mut NodeConfig| n.supervisor = bad);
    assert_eq!(Node::new(node).err(), Some(order));
    let zero = with(|s: &mut SupervisorConfig| s.degrade_after = 0);
    let e = ParamError::NotPositive("degrade_after");
    assert_eq!(Supervisor::new(zero, DT).err(), Some(e));
    let window = with(|s: &mut SupervisorConfig| s.overrun_cycles = 65);
    let e = ParamError::OutOfRange("overrun_cycles");
    assert_eq!(window.validate(), Err(e));
    let e = ParamError::NotPositive("dt");
    assert_eq!(
        Supervisor::new(SupervisorConfig::default(), 0.0).err(),
        Some(e)
    );
    assert!(Supervisor::new(SupervisorConfig::default(), DT).is_ok());
}

#[test]
fn shaping_and_node_limits_are_checked_by_the_core() {
    let s = with(|s: &mut ShapingConfig| s.rate_limit_nm_s = f64::NAN);
    let e = ParamError::NotFinite("rate_limit_nm_per_s");
    assert_eq!(Shaper::new(s, DT).err(), Some(e));
    let high = with(|n: &mut NodeConfig| n.shaping.hard_limit_nm = 301.0);
    let e = ParamError::OutOfRange("hard_limit_nm");
    assert_eq!(Node::new(high).err(), Some(e));
    let ratio = with(|n: &mut NodeConfig| n.assist_ratio = -0.5);
    let e = ParamError::Negative("assist_ratio");
    assert_eq!(Node::new(ratio).err(), Some(e));
}

#[test]
fn estimator_config_is_checked_by_the_core() {
    let nyquist = with(|c: &mut EstimatorConfig| c.cutoff_hz = 600.0);
    let e = ParamError::AboveNyquist("cutoff_hz");
    assert_eq!(Estimator::new(nyquist).err(), Some(e));
    let noise = with(|c: &mut EstimatorConfig| c.observer.measurement_noise = [100.0, 0.0]);
    let e = ParamError::NotPositive("measurement_noise");
    assert_eq!(Estimator::new(noise).err(), Some(e));
    let foot = with(|c: &mut EstimatorConfig| c.foot.mass_kg = -1.0);
    assert_eq!(
        Estimator::new(foot).err(),
        Some(ParamError::Negative("mass"))
    );
    let samples = with(|c: &mut EstimatorConfig| c.calibration_samples = 0);
    let e = ParamError::NotPositive("calibration_samples");
    assert_eq!(samples.validate(), Err(e));
}

#[test]
fn the_observer_takes_the_one_step() {
    let model = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08).unwrap();
    let cfg = ObserverConfig::default();
    assert_eq!(
        Observer::new(model, &cfg, -1e-3).err(),
        Some(ParamError::NotPositive("dt"))
    );
    // The steady-state covariance depends on the step: the step given is the step used.
    let fine = Observer::new(model, &cfg, 1e-3).unwrap();
    let coarse = Observer::new(model, &cfg, 2e-3).unwrap();
    assert_ne!(fine.initial_covariance(), coarse.initial_covariance());
    let cfg = with(|c: &mut EstimatorConfig| (c.dt, c.cutoff_hz) = (2e-3, 20.0));
    let est = Estimator::new(cfg).unwrap();
    assert_eq!(
        est.observer().initial_covariance(),
        coarse.initial_covariance()
    );
}

#[test]
fn body_values_check_required_and_rules() {
    let mut bad = BodyParams::REFERENCE;
    bad.g = 0.0;
    assert_eq!(BodyParams::new(bad), Err(ParamError::NotPositive("g")));
    let mut required = Vec::new();
    let mut v = BodyParams::REFERENCE;
    v.fields(&mut |f| {
        if f.required {
            required.push(f.name);
        }
    });
    assert_eq!(required, ["m1", "m2", "m3", "j1", "j2", "l1", "l2"]);
}

#[test]
fn counts_reject_what_does_not_fit() {
    let mut x = 0_u16;
    let mut c = Count::U16(&mut x);
    assert_eq!(c.set("n", 65_535), Ok(()));
    assert_eq!(
        c.set("n", 65_536),
        Err(ParamError::Count {
            name: "n",
            max: 65_535
        })
    );
    assert_eq!(
        c.set("n", -1),
        Err(ParamError::Count {
            name: "n",
            max: 65_535
        })
    );
    assert_eq!(c.get(), 65_535);
    assert_eq!(
        Rule::Positive.check("x", 0.0),
        Err(ParamError::NotPositive("x"))
    );
    assert_eq!(Rule::NonNegative.check("x", 0.0), Ok(()));
    assert_eq!(
        Rule::Finite.check("x", f64::INFINITY),
        Err(ParamError::NotFinite("x"))
    );
}

#[test]
fn labels_round_trip_and_errors_list_them() {
    for s in SeatKind::ALL {
        assert_eq!(SeatKind::from_label(s.label()), Some(*s));
    }
    for s in AssistSource::ALL {
        assert_eq!(AssistSource::parse(s.label()), Ok(*s));
    }
    for v in Verdict::ALL {
        assert_eq!(Verdict::from_label(v.label()), Some(v));
    }
    let e = AssistSource::parse("EMG").unwrap_err();
    assert_eq!(
        e.to_string(),
        "unknown assist source `EMG`: use \"OBS\", \"GRF\" or \"ID\""
    );
    let e = SeatKind::parse("paper").unwrap_err();
    assert_eq!(
        e.labels().collect::<Vec<_>>(),
        ["balanced", "literal", "none", "fitted"]
    );
}

#[test]
fn a_choice_field_sets_by_label() {
    let mut cfg = NodeConfig::default();
    let mut result = None;
    cfg.fields(&mut |f| {
        if let ("source", Slot::Choice(c)) = (f.name, f.slot) {
            result = Some(c.set_label("GRF").is_ok() && c.set_label("grf").is_err());
        }
    });
    assert_eq!(result, Some(true));
    assert_eq!(cfg.source, AssistSource::Grf);
}
