//! The node's configuration.

use crate::estimator::EstimatorConfig;
use crate::supervisor::{ShapingConfig, SupervisorConfig};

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
