//! The node's configuration.

use crate::estimator::EstimatorConfig;
use crate::params::ParamError;
use crate::settings::{labelled, Count, Field, Labelled, Rule, Settings, Slot};
use crate::supervisor::{ShapingConfig, SupervisorConfig};

use super::Verdict;

/// Assist source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AssistSource {
    /// Inverse dynamics.
    Id,
    /// Ground reaction forces.
    Grf,
    /// The observer (default).
    Obs,
}

labelled!(AssistSource, "assist source", {
    Obs => "OBS",
    Grf => "GRF",
    Id => "ID",
});

impl Labelled for Verdict {
    const WHAT: &'static str = "verdict";
    const ALL: &'static [Self] = &Verdict::ALL;

    fn label(self) -> &'static str {
        self.name()
    }
}

/// The largest hard limit (N m): the range of the command frame's torque signal.
pub const MAX_HARD_LIMIT_NM: f64 = 300.0;

/// Node configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig {
    /// The estimators.
    pub estimator: EstimatorConfig,
    /// Assist ratio `a = motor / wearer` (>= 0).
    pub assist_ratio: f64,
    /// Which estimate the command follows.
    pub source: AssistSource,
    /// Supervisor thresholds.
    pub supervisor: SupervisorConfig,
    /// Command limits.
    pub shaping: ShapingConfig,
    /// Delay horizon `H` (cycles, 0..=[`super::MAX_DELAY_HORIZON_CYCLES`]): a sample waits up to `H`
    /// cycles after its SYNC for its readings; within it a late or reordered frame costs
    /// latency, not accuracy; a reading that comes later is LATE and the sample is stepped
    /// without it (predict-only for angles, hold for forces). 0 steps every sample in its own
    /// cycle.
    pub delay_horizon_cycles: u8,
}

impl Default for NodeConfig {
    fn default() -> Self {
        Self {
            estimator: EstimatorConfig::default(),
            assist_ratio: 0.5,
            source: AssistSource::Obs,
            supervisor: SupervisorConfig::default(),
            shaping: ShapingConfig::default(),
            delay_horizon_cycles: 5,
        }
    }
}

/// The node's settings by name, flat (the Python keywords and `to_dict` keys): the estimators, the
/// assist law, then the command limits and the supervisor thresholds.
impl Settings for NodeConfig {
    fn fields(&mut self, visit: &mut dyn FnMut(Field<'_>)) {
        let estimator = "The estimators' own model and settings.";
        visit(Field::new(
            "estimator",
            estimator,
            Rule::Any,
            Slot::Estimator(&mut self.estimator),
        ));
        let ratio = "a = motor / wearer torque; the command is a / (1 + a) * T^.";
        visit(Field::float(
            "assist_ratio",
            ratio,
            Rule::NonNegative,
            &mut self.assist_ratio,
        ));
        let source = "Estimate the command follows.";
        visit(Field::choice("source", source, &mut self.source));
        let horizon = "Delay horizon H (cycles, at most 8): a sample waits up to H cycles after \
                       its SYNC for its readings; a later reading is LATE and the sample is \
                       stepped without it.";
        visit(Field::new(
            "delay_horizon_cycles",
            horizon,
            Rule::NonNegative,
            Slot::Count(Count::U8(&mut self.delay_horizon_cycles)),
        ));
        self.shaping.fields(visit);
        self.supervisor.fields(visit);
    }

    fn check(&self) -> Result<(), ParamError> {
        if self.shaping.hard_limit_nm > MAX_HARD_LIMIT_NM {
            return Err(ParamError::OutOfRange("hard_limit_nm"));
        }
        if self.delay_horizon_cycles > super::MAX_DELAY_HORIZON_CYCLES {
            return Err(ParamError::Count {
                name: "delay_horizon_cycles",
                max: u64::from(super::MAX_DELAY_HORIZON_CYCLES),
            });
        }
        Ok(())
    }
}
