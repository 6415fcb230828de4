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
}

impl Default for NodeConfig {
    fn default() -> Self {
        Self {
            estimator: EstimatorConfig::default(),
            assist_ratio: 0.5,
            source: AssistSource::Obs,
            supervisor: SupervisorConfig::default(),
            shaping: ShapingConfig::default(),
        }
    }
}
