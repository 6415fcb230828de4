//! What the supervisor sees of one cycle: each input's run of invalid cycles and the events.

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
    /// Every cycle valid so far.
    pub const OK: Self = Self {
        bad_cycles: 0,
        cause: InputCause::Missing,
    };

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
    /// Run of samples whose assist-source estimate was invalid (settling after a lost input):
    /// counts toward DEGRADED and delays the recovery from it, never a safe stop on its own.
    pub estimate: InputHealth,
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

impl CycleHealth {
    /// A cycle with every input valid, no event, the observer finite, no overrun and no seat
    /// calibration running; `started` says whether the estimator has started.
    pub const fn nominal(started: bool) -> Self {
        Self {
            encoder: InputHealth::OK,
            insole: InputHealth::OK,
            drive: InputHealth::OK,
            estimate: InputHealth::OK,
            drive_fault: false,
            estop: false,
            re_enable: false,
            observer_finite: true,
            divergence: false,
            overrun: false,
            started,
            calibrating: false,
        }
    }
}
