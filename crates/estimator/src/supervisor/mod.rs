//! Supervision: the fault ladder of DESIGN.md section 8 and the command shaping.
//!
//! Layout: this file (the thresholds, [`SupervisorConfig`]), `health` (what one cycle's inputs
//! were, [`CycleHealth`]), `ladder` (the state machine, [`Supervisor`]), `shaper` (the command
//! limits, [`ShapingConfig`] and [`Shaper`]).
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
//! an unhealthy one fails the check); then the node goes to STANDBY, waits `startup_cycles` (and
//! for the estimate it follows to be valid) and assists again, ramping the gain in. A re-enable in a cycle that carries an immediate fault
//! starts nothing.

mod health;
mod ladder;
mod shaper;

pub use health::{CycleHealth, InputCause, InputHealth};
pub use ladder::{Supervisor, SupervisorAction};
pub use shaper::{Shaper, ShapingConfig};

use crate::params::ParamError;
use crate::settings::{Count, Field, Rule, Settings, Slot};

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
    /// Cycles after the first valid sample before assisting (the observer's start-up transient);
    /// the node also waits for the estimate it follows to be valid (after a start that is not at
    /// rest, the observer's `OBS_START_SETTLE_S`).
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
    /// Oldest acceptable DriveFeedback frame, in cycles behind the cycle it arrives in (by its
    /// counter clock, see `node::Verdict::Late`), at least the node's delay horizon (the sensor
    /// readings are placed by their SYNC echo instead); 0: the horizon alone decides.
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

/// The thresholds by name (the Python keywords of `NodeConfig`), in the order of the struct.
impl Settings for SupervisorConfig {
    fn fields(&mut self, visit: &mut dyn FnMut(Field<'_>)) {
        use Rule::{Any, Finite, NonNegative, Positive};
        let f = Field::float;
        let c8 = |n, d, r, v| Field::new(n, d, r, Slot::Count(Count::U8(v)));
        let c16 = |n, d, r, v| Field::new(n, d, r, Slot::Count(Count::U16(v)));
        let c32 = |n, d, r, v| Field::new(n, d, r, Slot::Count(Count::U32(v)));
        let d = "Consecutive invalid cycles of one input before DEGRADED.";
        visit(c16("degrade_after", d, Positive, &mut self.degrade_after));
        let d = "Consecutive invalid cycles of one input before SAFE_STOP (> degrade_after).";
        visit(c16(
            "safe_stop_after",
            d,
            Positive,
            &mut self.safe_stop_after,
        ));
        let d = "Consecutive all-valid cycles to leave DEGRADED.";
        visit(c16("recover_after", d, Positive, &mut self.recover_after));
        let d = "Assist gain ramp 1 -> 0 in DEGRADED and 0 -> 1 on ramp-in (s).";
        visit(f("degraded_ramp_s", d, Positive, &mut self.degraded_ramp_s));
        let d = "Safe-stop ramp of the command to zero while the wearer is supported (s).";
        visit(f(
            "safe_stop_ramp_rising_s",
            d,
            Positive,
            &mut self.safe_stop_ramp_rising_s,
        ));
        let d = "Safe-stop ramp seated or standing, and for an e-stop (s).";
        visit(f(
            "safe_stop_ramp_static_s",
            d,
            Positive,
            &mut self.safe_stop_ramp_static_s,
        ));
        let d = "|command| at or above which the wearer counts as supported (N m).";
        visit(f(
            "support_threshold_nm",
            d,
            NonNegative,
            &mut self.support_threshold_nm,
        ));
        let d = "Cycles after the first valid sample before assisting.";
        visit(c32("startup_cycles", d, Any, &mut self.startup_cycles));
        let d = "Largest plausible joint speed for the angle-change check (rad/s).";
        visit(f(
            "max_joint_speed_rad_s",
            d,
            Positive,
            &mut self.max_joint_speed_rad_s,
        ));
        let d = "Plausible total insole normal force, in body weights (min, max).";
        let v = Slot::Pair(&mut self.normal_force_body_weights);
        visit(Field::new("normal_force_body_weights", d, Finite, v));
        let d = "Innovation gate of the divergence check (rad).";
        visit(f(
            "innovation_gate_rad",
            d,
            Positive,
            &mut self.innovation_gate_rad,
        ));
        let d = "Consecutive updated cycles above the innovation gate that are divergence.";
        visit(c16(
            "innovation_cycles",
            d,
            Positive,
            &mut self.innovation_cycles,
        ));
        let d = "Largest plausible |z^| (N m).";
        visit(f(
            "max_disturbance_nm",
            d,
            Positive,
            &mut self.max_disturbance_nm,
        ));
        let d = "Largest plausible |dz^/dt| (N m/s).";
        let v = &mut self.max_disturbance_rate_nm_s;
        visit(f("max_disturbance_rate_nm_s", d, Positive, v));
        let d = "Overrun budget of one core call, as measured by the caller (us).";
        visit(f("cycle_budget_us", d, Positive, &mut self.cycle_budget_us));
        let d = "Overruns within the last 64 cycles before SAFE_STOP (1..=64).";
        visit(c16("overrun_cycles", d, Positive, &mut self.overrun_cycles));
        let d = "Consecutive healthy cycles the self-check needs after a re-enable.";
        visit(c16(
            "self_check_cycles",
            d,
            Positive,
            &mut self.self_check_cycles,
        ));
        let d = "Drive feedback frames are a required input (with the ladder).";
        visit(Field::flag(
            "require_drive_feedback",
            d,
            &mut self.require_drive_feedback,
        ));
        let d = "Oldest acceptable DriveFeedback frame (cycles), at least the delay horizon.";
        visit(c8(
            "max_frame_age_cycles",
            d,
            Any,
            &mut self.max_frame_age_cycles,
        ));
    }

    fn check(&self) -> Result<(), ParamError> {
        if self.degrade_after >= self.safe_stop_after {
            return Err(ParamError::Order {
                lower: "degrade_after",
                upper: "safe_stop_after",
            });
        }
        if u32::from(self.overrun_cycles) > OVERRUN_WINDOW_CYCLES {
            return Err(ParamError::OutOfRange("overrun_cycles"));
        }
        let (lo, hi) = self.normal_force_body_weights;
        if lo >= hi {
            return Err(ParamError::OutOfRange("normal_force_body_weights"));
        }
        Ok(())
    }
}
