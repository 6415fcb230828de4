//! The physical ranges of the estimator's inputs: the one table that the API (`Estimator.run` and
//! `Estimator.step` of the binding) and the CLI's checks of a recording
//! (`python/orthosis/io/checks.py`) read. Implausible input is an error or a flagged sample,
//! never an estimate (docs/design.md section 3a).
//!
//! Three checks, each on the samples with their inputs flagged valid only:
//!
//! * **ranges** ([`check_sample`]): an angle outside its physical range, and larger than
//!   [`DEGREES_ABOVE_RAD`] in magnitude: "values look like degrees"; a force beyond
//!   [`force_limit_n`]: not a force in N;
//! * **continuity** ([`Continuity`]): an angle that moved further than [`MAX_JOINT_SPEED_RAD_S`]
//!   times the time since the last accepted sample, plus [`JUMP_MARGIN_RAD`], is a jump: its
//!   sample's angles are not used (flagged, predict-only), as the node's supervisor treats an
//!   encoder jump (`Verdict::Implausible`, `node/rx.rs`). A jump that the following samples
//!   continue (the jumped value persists until the bound, growing with the time, reaches it) is a
//!   [`Discontinuity`]: a sensor fault or another recording, an error for the caller;
//! * **quiet load** ([`QuietWindows`]): in every window of [`QUIET_WINDOW_S`] with every input
//!   valid and both angles steady to [`STEADY_RAD`], the insole's total normal force against the
//!   leg's share of the body weight ([`leg_weight_n`]): standing still within
//!   [`STANDING_LOAD_LEG_WEIGHTS`], sitting still at least [`SITTING_LOAD_MIN_LEG_WEIGHTS`]
//!   (which catches forces in kg).
//!
//! The node's real-time path does not use this module: it keeps its own per-frame checks
//! (`SupervisorConfig::max_joint_speed_rad_s`, `normal_force_body_weights`) and flagged reactions.
//! Nothing here allocates or panics; it runs in the binding's batch loop beside the step.

use core::f64::consts::PI;

use crate::grf::FootParams;
use crate::params::BodyParams;

const DEG: f64 = PI / 180.0;

/// A closed range `lo..=hi`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lowest plausible value.
    pub lo: f64,
    /// Highest plausible value.
    pub hi: f64,
}

impl Range {
    /// `lo <= x <= hi`.
    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    /// `lo < x < hi`.
    pub fn contains_open(&self, x: f64) -> bool {
        self.lo < x && x < self.hi
    }
}

/// The ankle angle `phi1` (rad): the shank between lying forward and lying back on the ground.
pub const ANKLE_ANGLE_RAD: Range = Range { lo: 0.0, hi: PI };
/// The knee flexion (rad): 34 deg of hyperextension to 166 deg of flexion, beyond the joint's
/// range of motion (about -10..160 deg).
pub const KNEE_FLEXION_RAD: Range = Range { lo: -0.6, hi: 2.9 };
/// An out-of-range angle larger than this in magnitude (rad) looks like degrees: no angle of the
/// model exceeds a full turn.
pub const DEGREES_ABOVE_RAD: f64 = 2.0 * PI;
/// The force limit is at least this (N) ...
pub const FORCE_LIMIT_MIN_N: f64 = 5000.0;
/// ... and at least this many leg weights ([`leg_weight_n`]): a jump lands with a few body weights.
pub const FORCE_LIMIT_LEG_WEIGHTS: f64 = 6.0;

/// A recording's or a batch's sample interval may differ from a whole number `n >= 1` of periods
/// `dt` by this fraction of `dt` (timestamp jitter): `orthosis estimate` places such an interval
/// on the grid as one step (`n = 1`) or `n - 1` lost samples, `Estimator.run(time_s=...)` accepts
/// an interval within `dt (1 - f) < d <= dt (1 + f)`. Below one half, an interval never lies within
/// the tolerance of two whole numbers of periods.
pub const TIME_JITTER_FRACTION: f64 = 0.45;

/// The largest angular speed of a human joint (rad/s) for the continuity check. The fastest knee
/// motions recorded, the knee extension of a kick, stay below about 30 rad/s (sprinting's swing
/// about 20 rad/s, a sit-to-stand about 3 rad/s); 50 rad/s leaves a margin for any recording while
/// a restart from standing to seated (1.66 rad of knee flexion in one sample, 1660 rad/s at 1 kHz)
/// or an encoder spike of 3 deg at 1 kHz is caught. The node's supervisor uses its own, tighter
/// and configurable threshold for the orthosis (`SupervisorConfig::max_joint_speed_rad_s`).
pub const MAX_JOINT_SPEED_RAD_S: f64 = 50.0;
/// Added to the continuity bound (rad): the node's margin, far above the encoders' noise.
pub const JUMP_MARGIN_RAD: f64 = crate::node::ANGLE_CHECK_MARGIN_RAD;

/// The quiet-load windows (s) ...
pub const QUIET_WINDOW_S: f64 = 0.25;
/// ... of at least this many samples.
pub const QUIET_WINDOW_MIN_SAMPLES: usize = 10;
/// Both angles steady within a window: their range within the window below this (rad).
pub const STEADY_RAD: f64 = 1.0 * DEG;
/// Standing: the knee within this of straight (rad) ...
pub const STANDING_KNEE_RAD: f64 = 20.0 * DEG;
/// ... the shank within 15 deg of upright (rad, open range).
pub const STANDING_ANKLE_RAD: Range = Range {
    lo: 75.0 * DEG,
    hi: 105.0 * DEG,
};
/// Standing still, the insole's total normal force in leg weights: a quarter (the other leg takes
/// most) to three times (a quiet stance never presses harder).
pub const STANDING_LOAD_LEG_WEIGHTS: Range = Range { lo: 0.25, hi: 3.0 };
/// Sitting: the knee flexion near 90 deg (rad, open range) ...
pub const SITTING_KNEE_RAD: Range = Range {
    lo: 60.0 * DEG,
    hi: 120.0 * DEG,
};
/// ... the shank from 30 deg behind to 40 deg ahead of upright (rad, open range).
pub const SITTING_ANKLE_RAD: Range = Range {
    lo: 60.0 * DEG,
    hi: 130.0 * DEG,
};
/// Sitting still, the insole carries at least this many leg weights. The model's seated foot
/// carries the shank, the foot and the half of the thigh the seat does not
/// (`(m1 + m2/2 + m_foot) g`, erratum 2): 104 N for Table 1 "Ref." (the `noise` scenario's insole
/// reads 103 N), 0.206 leg weights (504.7 N); with the whole thigh on the seat it would still carry
/// the shank and the foot, `(m1 + m_foot) g` = 53.5 N, 0.106 leg weights. The bound is half of
/// that: forces in kg read 10.5 N, 0.021 leg weights, 2.4 times below it.
pub const SITTING_LOAD_MIN_LEG_WEIGHTS: f64 = 0.05;

/// The leg's share of the body weight (N) that one foot carries standing: `(m1 + m2 + m3 +
/// m_foot) g` (`m3` is one leg's share of the upper body).
pub fn leg_weight_n(body: &BodyParams, foot: &FootParams) -> f64 {
    let b = body.values();
    (b.m1 + b.m2 + b.m3 + foot.mass_kg) * b.g
}

/// The largest plausible |force| (N) of an insole cell: [`FORCE_LIMIT_MIN_N`] or
/// [`FORCE_LIMIT_LEG_WEIGHTS`] leg weights, whichever is larger (the minimum without a weight).
pub fn force_limit_n(leg_weight_n: Option<f64>) -> f64 {
    (FORCE_LIMIT_LEG_WEIGHTS * leg_weight_n.unwrap_or(0.0)).max(FORCE_LIMIT_MIN_N)
}

/// An input of a sample, in the order of the binding's `(N, 6)` rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// `ankle_angle_rad`.
    AnkleAngle = 0,
    /// `knee_flexion_rad`.
    KneeFlexion = 1,
    /// `toe_normal_n`.
    ToeNormal = 2,
    /// `heel_normal_n`.
    HeelNormal = 3,
    /// `toe_shear_n`.
    ToeShear = 4,
    /// `heel_shear_n`.
    HeelShear = 5,
}

impl Input {
    /// Every input, in row order.
    pub const ALL: [Input; 6] = [
        Input::AnkleAngle,
        Input::KneeFlexion,
        Input::ToeNormal,
        Input::HeelNormal,
        Input::ToeShear,
        Input::HeelShear,
    ];

    /// The column name (a recording's, with its unit).
    pub fn name(self) -> &'static str {
        match self {
            Input::AnkleAngle => "ankle_angle_rad",
            Input::KneeFlexion => "knee_flexion_rad",
            Input::ToeNormal => "toe_normal_n",
            Input::HeelNormal => "heel_normal_n",
            Input::ToeShear => "toe_shear_n",
            Input::HeelShear => "heel_shear_n",
        }
    }

    /// The physical range of an angle input, `None` for a force.
    pub fn angle_range(self) -> Option<Range> {
        match self {
            Input::AnkleAngle => Some(ANKLE_ANGLE_RAD),
            Input::KneeFlexion => Some(KNEE_FLEXION_RAD),
            _ => None,
        }
    }
}

/// The likely cause of a value out of its range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cause {
    /// An angle beyond [`DEGREES_ABOVE_RAD`]: values look like degrees.
    Degrees,
    /// An angle out of its range, not large enough to be degrees.
    OutOfRange,
    /// A force beyond [`force_limit_n`]: not in N.
    NotNewtons,
}

impl Cause {
    /// Stable label (`"degrees"`, `"range"`, `"newtons"`).
    pub fn label(self) -> &'static str {
        match self {
            Cause::Degrees => "degrees",
            Cause::OutOfRange => "range",
            Cause::NotNewtons => "newtons",
        }
    }
}

/// A valid input out of its physical range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutOfRange {
    /// The input.
    pub input: Input,
    /// Its value (rad or N).
    pub value: f64,
    /// The likely cause.
    pub cause: Cause,
}

/// Checks the valid inputs of one row `[ankle, knee, toe_n, heel_n, toe_s, heel_s]` (flags
/// `[ankle, knee, insole]`) against their ranges, in row order; a non-finite value counts as
/// invalid (the estimator does not use it) and is not checked.
pub fn check_sample(
    row: &[f64; 6],
    valid: [bool; 3],
    force_limit_n: f64,
) -> Result<(), OutOfRange> {
    for (k, (&value, &ok)) in row.iter().zip(valid.iter()).take(2).enumerate() {
        let input = if k == 0 {
            Input::AnkleAngle
        } else {
            Input::KneeFlexion
        };
        let range = if k == 0 {
            ANKLE_ANGLE_RAD
        } else {
            KNEE_FLEXION_RAD
        };
        if ok && value.is_finite() && !range.contains(value) {
            let cause = if libm::fabs(value) > DEGREES_ABOVE_RAD {
                Cause::Degrees
            } else {
                Cause::OutOfRange
            };
            return Err(OutOfRange {
                input,
                value,
                cause,
            });
        }
    }
    if valid[2] {
        for (&value, input) in row.iter().zip(Input::ALL.iter()).skip(2) {
            if value.is_finite() && libm::fabs(value) > force_limit_n {
                return Err(OutOfRange {
                    input: *input,
                    value,
                    cause: Cause::NotNewtons,
                });
            }
        }
    }
    Ok(())
}

/// The largest plausible change (rad) of a joint angle moving at up to `speed_rad_s` for
/// `gap_s` seconds, plus [`JUMP_MARGIN_RAD`] for the sensors' noise and quantization: the node's
/// angle-change check uses it with its own speed (`SupervisorConfig::max_joint_speed_rad_s`).
pub fn angle_change_bound_rad(speed_rad_s: f64, gap_s: f64) -> f64 {
    speed_rad_s * gap_s + JUMP_MARGIN_RAD
}

/// The continuity bound (rad) after `gap_us` microseconds.
pub fn jump_bound_rad(gap_us: u64) -> f64 {
    angle_change_bound_rad(MAX_JOINT_SPEED_RAD_S, gap_us as f64 * 1e-6)
}

/// A jump that the following samples continue: not one continuous recording.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discontinuity {
    /// The angle that jumped first.
    pub input: Input,
    /// Its last accepted value (rad) and that sample's time (us) ...
    pub from_rad: f64,
    /// ... its time.
    pub from_us: u64,
    /// The value it jumped to (rad) ...
    pub to_rad: f64,
    /// ... at this sample's time (us): where the discontinuity begins.
    pub at_us: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Jumped {
    first: Discontinuity,
    /// The last jumped sample's values and times, per angle.
    last: [Option<(f64, u64)>; 2],
}

/// The continuity check of the angles from sample to sample (see the module's documentation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Continuity {
    /// The last accepted value of each angle and its time (us).
    last: [Option<(f64, u64)>; 2],
    jumped: Option<Jumped>,
}

impl Continuity {
    /// No sample yet.
    pub const NEW: Self = Self {
        last: [None, None],
        jumped: None,
    };

    /// True when no angle has been accepted yet (the start, after a reset).
    pub fn is_empty(&self) -> bool {
        self.last == [None, None]
    }

    /// True while the last samples were jumps not yet resolved.
    pub fn jumping(&self) -> bool {
        self.jumped.is_some()
    }

    fn record(slots: &mut [Option<(f64, u64)>; 2], time_us: u64, angles: [f64; 2], ok: [bool; 2]) {
        for ((slot, &v), &fine) in slots.iter_mut().zip(angles.iter()).zip(ok.iter()) {
            if fine {
                *slot = Some((v, time_us));
            }
        }
    }

    /// Checks the angles `[ankle, knee]` (rad) of a sample at `time_us` with their flags (a
    /// non-finite angle counts as invalid). `Ok(true)`: the angles continue the last accepted
    /// ones (or there are none to continue); `Ok(false)`: a jump, the sample's angles are not to
    /// be used; `Err`: the jump has persisted. Times must increase.
    pub fn check(
        &mut self,
        time_us: u64,
        angles: [f64; 2],
        ok: [bool; 2],
    ) -> Result<bool, Discontinuity> {
        let [a, k] = angles;
        let ok = [ok[0] && a.is_finite(), ok[1] && k.is_finite()];
        let mut jump: Option<Discontinuity> = None;
        for ((input, (&v, &fine)), last) in [Input::AnkleAngle, Input::KneeFlexion]
            .into_iter()
            .zip(angles.iter().zip(ok.iter()))
            .zip(self.last.iter())
        {
            if let (true, None, Some((x, t))) = (fine, jump, last) {
                if libm::fabs(v - x) > jump_bound_rad(time_us.saturating_sub(*t)) {
                    jump = Some(Discontinuity {
                        input,
                        from_rad: *x,
                        from_us: *t,
                        to_rad: v,
                        at_us: time_us,
                    });
                }
            }
        }
        if let Some(first) = jump {
            let j = self.jumped.get_or_insert(Jumped {
                first,
                last: [None, None],
            });
            Self::record(&mut j.last, time_us, angles, ok);
            return Ok(false);
        }
        if let Some(j) = self.jumped.take() {
            // Accepted again: back near the last accepted value (a spike), or the jumped value
            // persisting until the bound reached it (a discontinuity).
            let i = usize::from(j.first.input == Input::KneeFlexion);
            if let (Some(true), Some(Some((xj, tj))), Some(v)) =
                (ok.get(i).copied(), j.last.get(i), angles.get(i))
            {
                if libm::fabs(v - xj) <= jump_bound_rad(time_us.saturating_sub(*tj)) {
                    self.jumped = Some(j);
                    return Err(j.first);
                }
            }
        }
        Self::record(&mut self.last, time_us, angles, ok);
        Ok(true)
    }
}

/// Which quiet posture a window was in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Posture {
    /// Standing still.
    Standing,
    /// Sitting still.
    Sitting,
}

impl Posture {
    /// `"standing"` or `"sitting"`.
    pub fn label(self) -> &'static str {
        match self {
            Posture::Standing => "standing",
            Posture::Sitting => "sitting",
        }
    }
}

/// A quiet window whose insole load is implausible.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuietLoad {
    /// The posture.
    pub posture: Posture,
    /// The window's first and last sample (indices as pushed).
    pub first: usize,
    /// The window's last sample.
    pub last: usize,
    /// The mean total normal force (N).
    pub load_n: f64,
    /// `load_n` in leg weights.
    pub fraction: f64,
    /// True when the load is below the posture's bound (kg), false above (standing only).
    pub low: bool,
}

/// The samples of a quiet window: the number of samples in [`QUIET_WINDOW_S`] at `dt_s`, at least
/// [`QUIET_WINDOW_MIN_SAMPLES`].
pub fn quiet_window_samples(dt_s: f64) -> usize {
    let w = libm::round(QUIET_WINDOW_S / dt_s);
    if w.is_finite() && w > QUIET_WINDOW_MIN_SAMPLES as f64 {
        if w < 1e9 {
            w as usize
        } else {
            1_000_000_000
        }
    } else {
        QUIET_WINDOW_MIN_SAMPLES
    }
}

/// The quiet-load check over consecutive windows of samples, from the first sample pushed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuietWindows {
    window: usize,
    leg_weight_n: f64,
    index: usize,
    count: usize,
    all_valid: bool,
    ankle: (f64, f64),
    knee: (f64, f64),
    load_sum: f64,
}

impl QuietWindows {
    /// Windows of [`quiet_window_samples`] at `dt_s`, loads judged against `leg_weight_n` (N).
    pub fn new(dt_s: f64, leg_weight_n: f64) -> Self {
        Self {
            window: quiet_window_samples(dt_s),
            leg_weight_n,
            index: 0,
            count: 0,
            all_valid: true,
            ankle: (f64::INFINITY, f64::NEG_INFINITY),
            knee: (f64::INFINITY, f64::NEG_INFINITY),
            load_sum: 0.0,
        }
    }

    /// The window length (samples).
    pub fn window(&self) -> usize {
        self.window
    }

    /// Adds the next sample; at the end of a quiet window whose load is implausible, the window.
    pub fn push(&mut self, row: &[f64; 6], valid: [bool; 3]) -> Option<QuietLoad> {
        let [a, k, toe, heel, _, _] = *row;
        self.all_valid &= valid == [true; 3] && a.is_finite() && k.is_finite();
        self.ankle = (self.ankle.0.min(a), self.ankle.1.max(a));
        self.knee = (self.knee.0.min(k), self.knee.1.max(k));
        self.load_sum += toe + heel;
        self.count += 1;
        self.index += 1;
        if self.count < self.window {
            return None;
        }
        let out = self.judge();
        self.count = 0;
        self.all_valid = true;
        self.ankle = (f64::INFINITY, f64::NEG_INFINITY);
        self.knee = (f64::INFINITY, f64::NEG_INFINITY);
        self.load_sum = 0.0;
        out
    }

    fn judge(&self) -> Option<QuietLoad> {
        let steady =
            self.ankle.1 - self.ankle.0 < STEADY_RAD && self.knee.1 - self.knee.0 < STEADY_RAD;
        if !self.all_valid
            || !steady
            || self.leg_weight_n.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater)
        {
            return None;
        }
        let (a, k) = (self.ankle, self.knee);
        let standing = libm::fabs(k.0) < STANDING_KNEE_RAD
            && libm::fabs(k.1) < STANDING_KNEE_RAD
            && STANDING_ANKLE_RAD.contains_open(a.0)
            && STANDING_ANKLE_RAD.contains_open(a.1);
        let sitting = SITTING_KNEE_RAD.contains_open(k.0)
            && SITTING_KNEE_RAD.contains_open(k.1)
            && SITTING_ANKLE_RAD.contains_open(a.0)
            && SITTING_ANKLE_RAD.contains_open(a.1);
        let load_n = self.load_sum / self.count as f64;
        let fraction = load_n / self.leg_weight_n;
        let (posture, low) = if standing {
            if STANDING_LOAD_LEG_WEIGHTS.contains(fraction) {
                return None;
            }
            (Posture::Standing, fraction < STANDING_LOAD_LEG_WEIGHTS.lo)
        } else if sitting {
            if fraction >= SITTING_LOAD_MIN_LEG_WEIGHTS {
                return None;
            }
            (Posture::Sitting, true)
        } else {
            return None;
        };
        Some(QuietLoad {
            posture,
            first: self.index - self.count,
            last: self.index - 1,
            load_n,
            fraction,
            low,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degrees_are_named_as_degrees_and_forces_beyond_the_limit_as_not_newtons() {
        let row = [100.0, 1.6, 20.0, 80.0, 0.0, 0.0];
        let e = check_sample(&row, [true; 3], 5000.0).unwrap_err();
        assert_eq!((e.input, e.cause), (Input::AnkleAngle, Cause::Degrees));
        let row = [1.7, 3.0, 20.0, 80.0, 0.0, 0.0];
        let e = check_sample(&row, [true; 3], 5000.0).unwrap_err();
        assert_eq!((e.input, e.cause), (Input::KneeFlexion, Cause::OutOfRange));
        let row = [1.7, 1.6, 20.0, 8e4, 0.0, 0.0];
        let e = check_sample(&row, [true; 3], 5000.0).unwrap_err();
        assert_eq!((e.input, e.cause), (Input::HeelNormal, Cause::NotNewtons));
        // flagged invalid: not checked
        assert!(check_sample(&[100.0, 95.0, 1e9, 0.0, 0.0, 0.0], [false; 3], 5000.0).is_ok());
        assert_eq!(force_limit_n(Some(1000.0)), 6000.0);
        assert_eq!(force_limit_n(None), FORCE_LIMIT_MIN_N);
    }

    #[test]
    fn a_spike_is_flagged_and_a_persistent_jump_is_a_discontinuity() {
        let mut c = Continuity::NEW;
        assert_eq!(c.check(0, [1.7, 1.6], [true; 2]), Ok(true));
        assert_eq!(c.check(1000, [1.7, 1.62], [true; 2]), Ok(true));
        // a 0.5 rad spike for one sample, then back
        assert_eq!(c.check(2000, [1.7, 2.12], [true; 2]), Ok(false));
        assert_eq!(c.check(3000, [1.7, 1.62], [true; 2]), Ok(true));
        // a persistent jump of 1.0 rad: flagged until 50 rad/s reach it (20 ms), then an error
        let mut n = 0;
        let err = loop {
            n += 1;
            match c.check(3000 + n * 1000, [1.7, 0.62], [true; 2]) {
                Ok(false) => continue,
                Ok(true) => panic!("accepted"),
                Err(e) => break e,
            }
        };
        assert_eq!(
            (err.input, err.at_us, err.from_us),
            (Input::KneeFlexion, 4000, 3000)
        );
        assert!((19..=21).contains(&n), "{n}");
        // an invalid angle is not checked; the bound grows over the gap
        let mut c = Continuity::NEW;
        c.check(0, [1.7, 1.6], [true; 2]).unwrap();
        assert_eq!(c.check(1000, [9.0, 1.6], [false, true]), Ok(true));
        assert_eq!(c.check(100_000, [1.7, 0.0], [true; 2]), Ok(true));
    }

    #[test]
    fn quiet_sitting_with_forces_in_kg_is_caught_and_in_newtons_is_not() {
        let body = BodyParams::reference();
        let w = leg_weight_n(&body, &FootParams::DEFAULT);
        assert!((w - 504.7).abs() < 0.1);
        let seated = |f: f64| [100.0 * DEG, 95.0 * DEG, 24.3 * f, 78.8 * f, 0.0, 0.0];
        let mut q = QuietWindows::new(1e-3, w);
        assert_eq!(q.window(), 250);
        assert!((0..1000).all(|_| q.push(&seated(1.0), [true; 3]).is_none()));
        let mut q = QuietWindows::new(1e-3, w);
        let hit = (0..250)
            .find_map(|_| q.push(&seated(1.0 / 9.81), [true; 3]))
            .unwrap();
        assert_eq!(
            (hit.posture, hit.first, hit.last, hit.low),
            (Posture::Sitting, 0, 249, true)
        );
        let standing = [90.0 * DEG, 0.0, 250.0 / 9.81, 250.0 / 9.81, 0.0, 0.0];
        let mut q = QuietWindows::new(1e-3, w);
        let hit = (0..250).find_map(|_| q.push(&standing, [true; 3])).unwrap();
        assert_eq!(hit.posture, Posture::Standing);
    }
}
