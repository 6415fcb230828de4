//! Supervision: the fault ladder of DESIGN.md section 8 and the command shaping.
//!
//! Every threshold is a documented field of [`SupervisorConfig`]; the defaults are the values
//! the hazard table (docs/safety.md) is measured with. Counts are in cycles (1 ms each by
//! default), so the reaction times are exact on the lockstep clock.
//!
//! Ladder, per input (encoder, insole, drive feedback), counted in consecutive invalid cycles
//! (no frame, only rejected frames, or a frame whose sensor reports a fault):
//! * 1 to `degrade_after - 1`: no state change; the estimator holds the forces or predicts the
//!   angles (DESIGN.md section 3a);
//! * `degrade_after` (default 4, i.e. 4 ms): DEGRADED, the assist gain ramps towards zero at
//!   `1 / degraded_ramp_s` per second; back to ASSIST after `recover_after` consecutive cycles
//!   with every input valid (the gain ramps back up at the same rate);
//! * `safe_stop_after` (default 10, i.e. 10 ms): SAFE_STOP with the input's TIMEOUT (no frame
//!   in the last invalid cycle), IMPLAUSIBLE_INPUT (the last frame failed a cross-signal check)
//!   or INVALID (any other rejection, or a sensor fault flag) code.
//!
//! Immediately to SAFE_STOP: an e-stop frame, a non-finite observer, divergence (innovation
//! above `innovation_gate_rad` for `innovation_cycles` updated cycles, |z^| above
//! `max_disturbance_nm`, |dz^/dt| above `max_disturbance_rate_nm_s`, a covariance that is not
//! symmetric positive definite), `overrun_cycles` core calls over `cycle_budget_us` within the
//! last [`OVERRUN_WINDOW_CYCLES`] cycles, a drive fault.
//!
//! SAFE_STOP ramps the command linearly to zero: over `safe_stop_ramp_rising_s` while the
//! wearer is supported (|command| at least `support_threshold_nm`: mid-rise), over
//! `safe_stop_ramp_static_s` otherwise (seated or standing, where the command is small) and
//! always for an e-stop; never faster than the rate limit. It reports ZERO_TORQUE with the fault
//! code and is latched: only an accepted re-enable frame starts a self-check, which restarts the
//! filters and then needs `self_check_cycles` consecutive cycles with every input valid, a
//! healthy observer and the command at zero (a cycle with a non-zero command restarts the count;
//! an unhealthy one fails the check); then the node goes to STANDBY, waits `startup_cycles` and
//! assists again, ramping the gain in. A re-enable in a cycle that carries an immediate fault
//! starts nothing.

use crate::wire::{EstimatorState, FaultCode};

/// Overruns are counted over this many most recent cycles (a bit mask of `u64`).
pub const OVERRUN_WINDOW_CYCLES: u32 = 64;

/// Thresholds of the supervisor and the command shaping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorConfig {
    /// Consecutive invalid cycles of one input before DEGRADED.
    pub degrade_after: u16,
    /// Consecutive invalid cycles of one input before SAFE_STOP.
    pub safe_stop_after: u16,
    /// Consecutive all-valid cycles to leave DEGRADED.
    pub recover_after: u16,
    /// Time for the assist gain to go from 1 to 0 in DEGRADED, and from 0 to 1 on ramp-in (s).
    pub degraded_ramp_s: f64,
    /// Safe-stop ramp of the command to zero while the wearer is supported (s): mid-rise the
    /// wearer relies on the assist and needs a reaction time to take the load over.
    pub safe_stop_ramp_rising_s: f64,
    /// Safe-stop ramp seated or standing (command below `support_threshold_nm`), and for an
    /// e-stop (s).
    pub safe_stop_ramp_static_s: f64,
    /// |command| (N m) at or above which the wearer counts as supported (the rising ramp).
    pub support_threshold_nm: f64,
    /// Cycles after the first valid sample before assisting (the observer's start-up transient).
    pub startup_cycles: u32,
    /// Largest plausible joint speed (rad/s) for the angle-change check.
    pub max_joint_speed_rad_s: f64,
    /// Plausible total insole normal force, in multiples of the body weight (min, max).
    pub normal_force_body_weights: (f64, f64),
    /// Innovation gate (rad): an encoder disagreeing with the observer by more than this...
    pub innovation_gate_rad: f64,
    /// ... for this many consecutive updated cycles is divergence.
    pub innovation_cycles: u16,
    /// Largest plausible |z^| (N m).
    pub max_disturbance_nm: f64,
    /// Largest plausible |dz^/dt| (N m/s).
    pub max_disturbance_rate_nm_s: f64,
    /// Budget of the per-cycle core call (us), as measured by the caller.
    pub cycle_budget_us: f64,
    /// Overruns of the budget within [`OVERRUN_WINDOW_CYCLES`] cycles before SAFE_STOP.
    pub overrun_cycles: u16,
    /// Consecutive healthy cycles the self-check needs before a re-enable takes effect.
    pub self_check_cycles: u16,
    /// Drive feedback is a required input (with the ladder above).
    pub require_drive_feedback: bool,
    /// Oldest acceptable periodic input frame, in cycles behind the cycle it arrives in (see
    /// `node::Verdict::Late`); 0: a frame must arrive in the cycle it was sampled for.
    pub max_frame_age_cycles: u8,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            degrade_after: 4,
            safe_stop_after: 10,
            recover_after: 20,
            degraded_ramp_s: 0.1,
            safe_stop_ramp_rising_s: 0.3,
            safe_stop_ramp_static_s: 0.05,
            support_threshold_nm: 10.0,
            startup_cycles: 250,
            max_joint_speed_rad_s: 15.0,
            normal_force_body_weights: (-0.2, 2.0),
            innovation_gate_rad: 0.01,
            innovation_cycles: 3,
            max_disturbance_nm: 150.0,
            max_disturbance_rate_nm_s: 5000.0,
            cycle_budget_us: 500.0,
            overrun_cycles: 5,
            self_check_cycles: 50,
            require_drive_feedback: true,
            max_frame_age_cycles: 0,
        }
    }
}

const DEG: f64 = core::f64::consts::PI / 180.0;

/// Why one input was invalid in its last invalid cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InputCause {
    /// No frame at all (timeout, silence, delay).
    #[default]
    Missing,
    /// Frames came but were rejected (CRC, counter, range, ...) or report a sensor fault.
    Invalid,
    /// The frame failed a cross-signal plausibility check.
    Implausible,
}

/// One input's run of invalid cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InputHealth {
    /// Consecutive invalid cycles.
    pub bad_cycles: u16,
    /// Why the last invalid cycle was invalid.
    pub cause: InputCause,
}

impl InputHealth {
    /// Records one cycle: valid (`cause` is `None`) or invalid for `cause`.
    pub fn record(&mut self, cause: Option<InputCause>) {
        match cause {
            None => self.bad_cycles = 0,
            Some(c) => {
                self.bad_cycles = self.bad_cycles.saturating_add(1);
                self.cause = c;
            }
        }
    }
}

/// What the supervisor sees of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleHealth {
    /// Encoder run.
    pub encoder: InputHealth,
    /// Insole run.
    pub insole: InputHealth,
    /// Drive feedback run.
    pub drive: InputHealth,
    /// The drive reported a fault this cycle.
    pub drive_fault: bool,
    /// An e-stop frame was accepted this cycle.
    pub estop: bool,
    /// A re-enable frame was accepted this cycle.
    pub re_enable: bool,
    /// The observer is finite (state finite, covariance symmetric positive definite).
    pub observer_finite: bool,
    /// A divergence gate fired this cycle.
    pub divergence: bool,
    /// The previous core call overran its budget.
    pub overrun: bool,
    /// The estimator has started (first valid angles seen).
    pub started: bool,
    /// Seat calibration still running.
    pub calibrating: bool,
}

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
    /// A supervisor for cycles of `dt` seconds.
    pub fn new(cfg: SupervisorConfig, dt: f64) -> Self {
        Self {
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
        }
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

    /// Overruns within the last [`OVERRUN_WINDOW_CYCLES`] cycles.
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
        if self.all_valid(h) {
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
                } else if self.cycles_since_start >= self.cfg.startup_cycles && self.all_valid(h) {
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

/// Magnitude and rate limits of the command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapingConfig {
    /// Hard magnitude limit (N m); a bus frame can only lower the active limit below it.
    pub hard_limit_nm: f64,
    /// Rate limit of the command and of a falling limit (N m/s).
    pub rate_limit_nm_s: f64,
    /// Knee flexion below which the extension torque (> 0) is cut linearly to zero at
    /// `extension_stop_rad` (rad): protects the knee from hyperextension near the end stop.
    pub extension_band_rad: f64,
    /// Flexion at which no extension torque remains (rad).
    pub extension_stop_rad: f64,
    /// Flexion above which the flexion torque (< 0) is cut linearly to zero at
    /// `flexion_stop_rad` (rad).
    pub flexion_band_rad: f64,
    /// Flexion at which no flexion torque remains (rad).
    pub flexion_stop_rad: f64,
}

impl Default for ShapingConfig {
    fn default() -> Self {
        Self {
            hard_limit_nm: 120.0,
            rate_limit_nm_s: 2000.0,
            extension_band_rad: 10.0 * DEG,
            extension_stop_rad: -2.0 * DEG,
            flexion_band_rad: 10.0 * DEG,
            flexion_stop_rad: 130.0 * DEG,
        }
    }
}

/// Clamps `x` into `[lo, hi]` without `f64::clamp` (which panics when `lo > hi` or either is
/// NaN); a NaN `x` gives `lo`.
fn bound(x: f64, lo: f64, hi: f64) -> f64 {
    let y = if x.is_nan() { lo } else { x };
    y.max(lo).min(hi)
}

/// The command shaper: `|c| <= limit in force <= hard limit`, `|dc/dt| <= rate limit`, and the
/// angle-dependent end-stop limits. Every limit falls at most at the rate limit, so that clamping
/// to it never makes the command step faster than the rate limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaper {
    cfg: ShapingConfig,
    dt: f64,
    bus_limit_nm: f64,
    limit_nm: f64,
    ext_limit_nm: f64,
    flex_limit_nm: f64,
    command_nm: f64,
}

impl Shaper {
    /// A shaper for cycles of `dt` seconds.
    pub fn new(cfg: ShapingConfig, dt: f64) -> Self {
        Self {
            cfg,
            dt,
            bus_limit_nm: cfg.hard_limit_nm,
            limit_nm: cfg.hard_limit_nm,
            ext_limit_nm: 0.0,
            flex_limit_nm: 0.0,
            command_nm: 0.0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &ShapingConfig {
        &self.cfg
    }

    /// Lowers the requested limit (a request above it changes nothing); the limit in force
    /// follows at the rate limit.
    pub fn request_limit(&mut self, limit_nm: f64) {
        if limit_nm.is_finite() && limit_nm >= 0.0 {
            self.bus_limit_nm = self.bus_limit_nm.min(limit_nm);
        }
    }

    /// Back to the hard limit (on re-enable).
    pub fn reset_limit(&mut self) {
        self.bus_limit_nm = self.cfg.hard_limit_nm;
        self.limit_nm = self.cfg.hard_limit_nm;
    }

    /// The limit requested over the bus (N m), at most the hard limit.
    pub fn requested_limit_nm(&self) -> f64 {
        self.bus_limit_nm.min(self.cfg.hard_limit_nm)
    }

    /// The magnitude limit in force (N m): follows the requested limit down at the rate limit;
    /// `|command| <=` it always.
    pub fn active_limit_nm(&self) -> f64 {
        self.limit_nm
    }

    /// The last command (N m).
    pub fn command_nm(&self) -> f64 {
        self.command_nm
    }

    /// Shapes `target_nm` at knee flexion `flexion_rad`; `zero_rate_nm_s`, when given, is the
    /// safe-stop ramp (the command moves toward zero at that rate, never away from it, and
    /// never faster than the rate limit).
    pub fn shape(&mut self, target_nm: f64, flexion_rad: f64, zero_rate_nm_s: Option<f64>) -> f64 {
        let c = &self.cfg;
        let fall = c.rate_limit_nm_s * self.dt;
        self.limit_nm = self
            .requested_limit_nm()
            .max(self.limit_nm - fall)
            .min(c.hard_limit_nm)
            .max(0.0);
        let lim = self.limit_nm;
        let ext_scale = bound(
            (flexion_rad - c.extension_stop_rad) / c.extension_band_rad,
            0.0,
            1.0,
        );
        let flex_scale = bound(
            (c.flexion_stop_rad - flexion_rad) / c.flexion_band_rad,
            0.0,
            1.0,
        );
        let (ext_target, flex_target) = if flexion_rad.is_finite() {
            (lim * ext_scale, lim * flex_scale)
        } else {
            (0.0, 0.0)
        };
        self.ext_limit_nm = ext_target.max(self.ext_limit_nm - fall).min(lim).max(0.0);
        self.flex_limit_nm = flex_target.max(self.flex_limit_nm - fall).min(lim).max(0.0);
        let prev = self.command_nm;
        let next = match zero_rate_nm_s {
            Some(rate) => {
                let r = if rate.is_finite() { rate } else { fall };
                let step = (r * self.dt).max(0.0).min(fall);
                // Snap the last step to zero: rounding must not leave a residue of 1e-14 N m
                // that takes an extra cycle.
                if libm::fabs(prev) <= step * (1.0 + 1e-9) {
                    0.0
                } else if prev > 0.0 {
                    prev - step
                } else {
                    prev + step
                }
            }
            None => {
                let t = if target_nm.is_finite() {
                    target_nm
                } else {
                    0.0
                };
                bound(t, prev - fall, prev + fall)
            }
        };
        self.command_nm = bound(next, -self.flex_limit_nm, self.ext_limit_nm);
        self.command_nm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_handles_nan_and_inverted() {
        assert_eq!(bound(f64::NAN, -1.0, 1.0), -1.0);
        assert_eq!(bound(5.0, -1.0, 1.0), 1.0);
        assert_eq!(bound(-5.0, -1.0, 1.0), -1.0);
        // inverted bounds: no panic, hi wins
        assert_eq!(bound(0.0, 1.0, -1.0), -1.0);
    }
}
