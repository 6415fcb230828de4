//! The fault ladder: the supervisor's state machine (the module documentation of
//! [`crate::supervisor`] states its rules).

use super::{CycleHealth, InputCause, InputHealth, SupervisorConfig};
use crate::params::ParamError;
use crate::settings::{Rule, Settings};
use crate::wire::{EstimatorState, FaultCode};

/// What the node must do after [`Supervisor::update`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisorAction {
    /// Nothing.
    None,
    /// A re-enable started the self-check: restart the filters now, so that the self-check
    /// judges fresh filters (a diverged observer would otherwise fail it for ever).
    RestartFilters,
    /// The self-check passed: the node leaves SAFE_STOP (reset the bus limit, acknowledge).
    Enabled,
}

/// The state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervisor {
    cfg: SupervisorConfig,
    dt: f64,
    state: EstimatorState,
    fault: FaultCode,
    gain: f64,
    good_cycles: u16,
    overrun_mask: u64,
    cycles_since_start: u32,
    self_check: Option<u16>,
    ramp_rate_nm_s: f64,
    ramp_s: f64,
}

impl Supervisor {
    /// A supervisor for cycles of `dt` seconds; validates the thresholds.
    pub fn new(cfg: SupervisorConfig, dt: f64) -> Result<Self, ParamError> {
        cfg.validate()?;
        Rule::Positive.check("dt", dt)?;
        Ok(Self {
            cfg,
            dt,
            state: EstimatorState::Init,
            fault: FaultCode::None,
            gain: 0.0,
            good_cycles: 0,
            overrun_mask: 0,
            cycles_since_start: 0,
            self_check: None,
            ramp_rate_nm_s: 0.0,
            ramp_s: 0.0,
        })
    }

    /// The thresholds.
    pub fn config(&self) -> &SupervisorConfig {
        &self.cfg
    }

    /// Current state.
    pub fn state(&self) -> EstimatorState {
        self.state
    }

    /// Active or latched fault.
    pub fn fault(&self) -> FaultCode {
        self.fault
    }

    /// Assist gain 0..1 (ramps in ASSIST/DEGRADED).
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// Rate (N m/s) at which the command ramps to zero in SAFE_STOP.
    pub fn safe_stop_rate_nm_s(&self) -> f64 {
        self.ramp_rate_nm_s
    }

    /// The ramp time chosen at the last safe stop (s).
    pub fn safe_stop_ramp_s(&self) -> f64 {
        self.ramp_s
    }

    /// A self-check is running after a re-enable request.
    pub fn self_check_running(&self) -> bool {
        self.self_check.is_some()
    }

    /// Overruns within the last [`super::OVERRUN_WINDOW_CYCLES`] cycles.
    pub fn recent_overruns(&self) -> u32 {
        self.overrun_mask.count_ones()
    }

    fn safe_stop(&mut self, fault: FaultCode, command_nm: f64, force_static: bool) {
        if self.state == EstimatorState::SafeStop {
            // Already latched. An e-stop during a slow ramp makes it the fast one: the operator
            // asked for the torque to go now.
            if force_static {
                let t = self.cfg.safe_stop_ramp_static_s.max(self.dt);
                let c = libm::fabs(command_nm);
                if c.is_finite() && c / t > self.ramp_rate_nm_s {
                    self.ramp_rate_nm_s = c / t;
                    self.ramp_s = t;
                }
                self.fault = FaultCode::Estop;
            }
            // A fault during a running self-check fails it (an e-stop is reported as such).
            if self.self_check.is_some() {
                self.self_check = None;
                self.fault = if fault == FaultCode::Estop {
                    FaultCode::Estop
                } else {
                    FaultCode::SelfCheckFailed
                };
            }
            return;
        }
        let c = libm::fabs(command_nm);
        let supported = c >= self.cfg.support_threshold_nm && !force_static;
        let t = if supported {
            self.cfg.safe_stop_ramp_rising_s
        } else {
            self.cfg.safe_stop_ramp_static_s
        };
        let t = t.max(self.dt);
        self.ramp_s = t;
        self.ramp_rate_nm_s = if c.is_finite() { c / t } else { 0.0 };
        self.state = EstimatorState::SafeStop;
        self.fault = fault;
        self.gain = 0.0;
        self.self_check = None;
    }

    fn input_fault(&self, h: &CycleHealth) -> Option<FaultCode> {
        let n = self.cfg.safe_stop_after;
        let code = |i: &InputHealth, timeout: FaultCode, invalid: FaultCode| match i.cause {
            InputCause::Missing => timeout,
            InputCause::Invalid => invalid,
            InputCause::Implausible => FaultCode::ImplausibleInput,
        };
        if h.encoder.bad_cycles >= n {
            return Some(code(
                &h.encoder,
                FaultCode::EncoderTimeout,
                FaultCode::EncoderInvalid,
            ));
        }
        if h.insole.bad_cycles >= n {
            return Some(code(
                &h.insole,
                FaultCode::InsoleTimeout,
                FaultCode::InsoleInvalid,
            ));
        }
        if self.cfg.require_drive_feedback && h.drive.bad_cycles >= n {
            return Some(FaultCode::DriveTimeout);
        }
        None
    }

    fn degraded(&self, h: &CycleHealth) -> bool {
        let n = self.cfg.degrade_after;
        h.encoder.bad_cycles >= n
            || h.insole.bad_cycles >= n
            || h.estimate.bad_cycles >= n
            || (self.cfg.require_drive_feedback && h.drive.bad_cycles >= n)
    }

    fn all_valid(&self, h: &CycleHealth) -> bool {
        h.encoder.bad_cycles == 0
            && h.insole.bad_cycles == 0
            && (!self.cfg.require_drive_feedback || h.drive.bad_cycles == 0)
    }

    /// The immediate fault of this cycle, if any, in the documented order of precedence
    /// (e-stop, drive fault, non-finite observer, divergence, overruns).
    fn immediate_fault(&self, h: &CycleHealth) -> Option<FaultCode> {
        if h.estop {
            Some(FaultCode::Estop)
        } else if h.drive_fault {
            Some(FaultCode::DriveFault)
        } else if h.started && !h.observer_finite {
            Some(FaultCode::NonFinite)
        } else if h.started && h.divergence {
            Some(FaultCode::Divergence)
        } else if self.overrun_mask.count_ones() >= u32::from(self.cfg.overrun_cycles) {
            Some(FaultCode::Overrun)
        } else {
            None
        }
    }

    /// Advances one cycle. `command_nm` is the last command sent (for the safe-stop ramp and
    /// the self-check, which counts only cycles with the command at zero).
    pub fn update(&mut self, h: &CycleHealth, command_nm: f64) -> SupervisorAction {
        self.overrun_mask = (self.overrun_mask << 1) | u64::from(h.overrun);
        if self.all_valid(h) && h.estimate.bad_cycles == 0 {
            self.good_cycles = self.good_cycles.saturating_add(1);
        } else {
            self.good_cycles = 0;
        }
        // Immediate faults, any state.
        let overruns = self.overrun_mask.count_ones();
        let immediate = self.immediate_fault(h);
        if let Some(f) = immediate {
            self.safe_stop(f, command_nm, f == FaultCode::Estop);
        } else if let Some(f) = self.input_fault(h) {
            if h.started || self.state != EstimatorState::Init {
                self.safe_stop(f, command_nm, false);
            }
        }

        let step = self.dt / self.cfg.degraded_ramp_s.max(self.dt);
        let mut action = SupervisorAction::None;
        match self.state {
            EstimatorState::SafeStop => {
                if h.re_enable && immediate.is_none() && self.self_check.is_none() {
                    // The self-check judges fresh filters: they restart from this cycle on. A
                    // re-enable in a cycle that carries an immediate fault (e-stop, drive fault,
                    // ...) starts nothing, whatever the order of the frames: the fault acts.
                    self.self_check = Some(0);
                    action = SupervisorAction::RestartFilters;
                } else if let Some(n) = self.self_check {
                    let healthy = self.all_valid(h)
                        && h.observer_finite
                        && !h.divergence
                        && !h.drive_fault
                        && overruns == 0;
                    if !healthy {
                        self.self_check = None;
                        self.fault = FaultCode::SelfCheckFailed;
                    } else if command_nm != 0.0 {
                        // Only consecutive cycles at zero command count: the ramp still runs.
                        self.self_check = Some(0);
                    } else if n.saturating_add(1) >= self.cfg.self_check_cycles {
                        self.self_check = None;
                        self.state = EstimatorState::Standby;
                        self.fault = FaultCode::None;
                        self.cycles_since_start = 0;
                        action = SupervisorAction::Enabled;
                    } else {
                        self.self_check = Some(n.saturating_add(1));
                    }
                }
            }
            EstimatorState::Init | EstimatorState::Calibrating | EstimatorState::Standby => {
                if h.started {
                    self.cycles_since_start = self.cycles_since_start.saturating_add(1);
                }
                self.state = if !h.started {
                    EstimatorState::Init
                } else if h.calibrating {
                    EstimatorState::Calibrating
                } else if self.cycles_since_start >= self.cfg.startup_cycles
                    && self.all_valid(h)
                    && h.estimate.bad_cycles == 0
                {
                    // (and the estimate the command follows valid: after a start that is not at
                    // rest the observer's window, OBS_START_SETTLE_S, outlasts the wait)
                    EstimatorState::Assist
                } else {
                    EstimatorState::Standby
                };
                self.gain = 0.0;
            }
            EstimatorState::Assist => {
                if self.degraded(h) {
                    self.state = EstimatorState::Degraded;
                    self.gain = (self.gain - step).max(0.0);
                } else {
                    self.gain = (self.gain + step).min(1.0);
                }
            }
            EstimatorState::Degraded => {
                if self.good_cycles >= self.cfg.recover_after {
                    self.state = EstimatorState::Assist;
                    self.gain = (self.gain + step).min(1.0);
                } else {
                    self.gain = (self.gain - step).max(0.0);
                }
            }
        }
        action
    }
}
