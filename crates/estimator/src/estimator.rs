//! The estimator bundle: one fixed-step `step(sample) -> estimates` running the SVF + ID, the
//! GRF and the OBS estimators on the same sample (DESIGN.md section 3a).
//!
//! Invalid inputs never inject a step: with an invalid angle the EKF predicts without an update,
//! the SVF propagates on an extrapolated input and the ID estimate is flagged invalid; with
//! invalid insole forces the GRF torque and the EKF input hold the last valid value.

use nalgebra::Vector3;

use crate::grf::{FootParams, GrfEstimator, InsoleForces};
use crate::model::{Model, Trig};
use crate::observer::{EncoderMeasurement, Observer, ObserverConfig, State, STATE_DIM};
use crate::params::{BodyParams, ParamError};
use crate::seat::{SeatKind, SeatLaw, SeatModel};
use crate::settings::{Count, Field, Rule, Settings, Slot};
use crate::svf::Svf;
pub use crate::svf::SETTLE_TIME_CONSTANTS;
use crate::Vector2;

/// How far a sample interval may stray from `dt` in [`Estimator::try_step`], as a fraction of
/// `dt`: an interval in `(dt (1 - f), dt (1 + f)]` is one step with jitter; anything shorter or
/// longer is refused (a lost sample is stepped with its inputs flagged invalid, not skipped).
/// The recordings' tolerance, [`crate::ranges::TIME_JITTER_FRACTION`] (one number for the core's
/// step, the binding's `run(time_s=...)` and `orthosis estimate`).
pub const STEP_JITTER_FRACTION: f64 = crate::ranges::TIME_JITTER_FRACTION;

/// Why [`Estimator::try_step`] refused a sample: its time does not follow the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepError {
    /// The sample's time is not after the previous sample's.
    TimeNotIncreasing {
        /// The previous sample's time (us).
        previous_us: u64,
        /// This sample's time (us).
        time_us: u64,
    },
    /// The interval to the previous sample is outside `dt` +- [`STEP_JITTER_FRACTION`].
    TimeJump {
        /// The previous sample's time (us).
        previous_us: u64,
        /// This sample's time (us).
        time_us: u64,
        /// The configured step, rounded to whole microseconds.
        dt_us: u64,
    },
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::TimeNotIncreasing {
                previous_us,
                time_us,
            } => write!(
                f,
                "sample time {time_us} us is not after the previous sample's {previous_us} us \
                 (time must increase; reset() to start a new recording)"
            ),
            Self::TimeJump {
                previous_us,
                time_us,
                dt_us,
            } => write!(
                f,
                "sample time {time_us} us is {} us after the previous sample's {previous_us} us, \
                 but dt is {dt_us} us (+-50 %): step lost samples with their inputs flagged \
                 invalid, or reset() to start over",
                time_us.saturating_sub(previous_us)
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for StepError {}

/// Configuration of the bundle. All three estimators share the body model (their "own" model,
/// possibly mismatched against the plant), the foot and the seat built from the body's seated
/// pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// The estimators' body parameters, including the assumed seated pose for the seat model.
    pub body: BodyParams,
    /// Foot and insole geometry.
    pub foot: FootParams,
    /// Form of eq. (19); [`SeatKind::Fitted`] takes the coefficients from `seat_law`.
    pub seat: SeatKind,
    /// The seat's coefficients `[c_v, c_h, h_SO]` (N/m^2, N/m^2, m) when `seat` is
    /// [`SeatKind::Fitted`] (e.g. identified from a calibration recording); all zero otherwise.
    pub seat_law: [f64; 3],
    /// `h_SO - z3,0` (m).
    pub seat_clearance_m: f64,
    /// SVF cut-off (Hz).
    pub cutoff_hz: f64,
    /// Fixed step (s).
    pub dt: f64,
    /// EKF noise densities (its step is `dt` above).
    pub observer: ObserverConfig,
    /// GRF uses the insole's shear readings.
    pub grf_shear: bool,
    /// GRF keeps the `phi1''` term of (27), with the SVF's acceleration.
    pub grf_inertia: bool,
    /// Where the insole gives no shear (`grf_shear` false), the GRF input takes the model's shear
    /// instead of zero: `F_x` of the ankle reaction ([`Model::ground_shear_t`]) on the angles, with
    /// rates and accelerations from an own SVF pair at `model_shear_cutoff_hz`. Without effect
    /// when `grf_shear` is true.
    pub model_shear: bool,
    /// Cut-off of the model shear's SVF pair (Hz): below the ID's, since accelerations carry the
    /// encoders' noise straight into the shear.
    pub model_shear_cutoff_hz: f64,
    /// Build the seat from the seated pose measured at start-up (mean of the first
    /// `calibration_samples` valid encoder samples) instead of `body`'s assumed pose.
    pub seat_calibration: bool,
    /// Number of samples averaged for the seat calibration (>= 1).
    pub calibration_samples: u32,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            body: BodyParams::reference(),
            foot: FootParams::DEFAULT,
            seat: SeatKind::Balanced,
            seat_law: [0.0; 3],
            seat_clearance_m: 0.08,
            cutoff_hz: 40.0,
            dt: 1e-3,
            observer: ObserverConfig::default(),
            grf_shear: true,
            grf_inertia: false,
            model_shear: false,
            model_shear_cutoff_hz: 15.0,
            seat_calibration: false,
            calibration_samples: 50,
        }
    }
}

/// The bundle's settings by name (the Python keywords); the observer's densities are flattened in.
impl Settings for EstimatorConfig {
    fn fields(&mut self, visit: &mut dyn FnMut(Field<'_>)) {
        use Rule::{Any, Positive};
        let body = "The estimators' own body parameters; their seated pose builds the seat.";
        visit(Field::new("body", body, Any, Slot::Body(&mut self.body)));
        let foot = "Foot and insole geometry.";
        visit(Field::new("foot", foot, Any, Slot::Foot(&mut self.foot)));
        let seat = "Form of eq. (19); \"fitted\" takes the coefficients from seat_law.";
        visit(Field::choice("seat", seat, &mut self.seat));
        let law =
            "Fitted seat (c_v, c_h, h_SO) in (N/m^2, N/m^2, m); all zero unless seat is fitted.";
        visit(Field::new(
            "seat_law",
            law,
            Rule::Finite,
            Slot::Floats(&mut self.seat_law),
        ));
        let clearance = "h_SO - z3,0 (m).";
        visit(Field::float(
            "seat_clearance",
            clearance,
            Positive,
            &mut self.seat_clearance_m,
        ));
        visit(Field::float(
            "cutoff_hz",
            "SVF cut-off (Hz).",
            Positive,
            &mut self.cutoff_hz,
        ));
        visit(Field::float(
            "dt",
            "Fixed step (s).",
            Positive,
            &mut self.dt,
        ));
        self.observer.fields(visit);
        visit(Field::flag(
            "grf_shear",
            "GRF uses the shear readings.",
            &mut self.grf_shear,
        ));
        let inertia = "GRF keeps the phi1'' term of eq. (27), with the SVF acceleration.";
        visit(Field::flag("grf_inertia", inertia, &mut self.grf_inertia));
        let shear =
            "Without measured shear (grf_shear false) the GRF input takes the model's shear.";
        visit(Field::flag("model_shear", shear, &mut self.model_shear));
        visit(Field::float(
            "model_shear_cutoff_hz",
            "Cut-off of the model shear's own SVF pair (Hz).",
            Positive,
            &mut self.model_shear_cutoff_hz,
        ));
        let calibration = "Build the seat from the seated pose measured at start-up.";
        visit(Field::flag(
            "seat_calibration",
            calibration,
            &mut self.seat_calibration,
        ));
        visit(Field::new(
            "calibration_samples",
            "Samples averaged by the seat calibration (>= 1).",
            Positive,
            Slot::Count(Count::U32(&mut self.calibration_samples)),
        ));
    }

    fn check(&self) -> Result<(), ParamError> {
        // The SVF's cut-off below the Nyquist frequency, a step of whole microseconds.
        if self.cutoff_hz * self.dt >= 0.5 {
            return Err(ParamError::AboveNyquist("cutoff_hz"));
        }
        if !(1.0..=1e9).contains(&libm::round(self.dt * 1e6)) {
            return Err(ParamError::OutOfRange("dt"));
        }
        if self.model_shear_cutoff_hz * self.dt >= 0.5 {
            return Err(ParamError::OutOfRange("model_shear_cutoff_hz"));
        }
        // A fitted seat has its coefficients and needs no seat calibration (which rebuilds a
        // seat of eq. (19) from the measured pose); the other forms take none.
        let given = self.seat_law != [0.0; 3];
        match self.seat {
            SeatKind::Fitted if !given => {
                return Err(ParamError::OutOfRange("seat (fitted needs seat_law)"))
            }
            SeatKind::Fitted if self.seat_calibration => {
                return Err(ParamError::OutOfRange(
                    "seat_calibration (a fitted seat needs none)",
                ))
            }
            SeatKind::Fitted => {
                SeatModel::from_law(&SeatLaw::from_array(self.seat_law))?;
            }
            _ if given => return Err(ParamError::OutOfRange("seat_law (needs seat fitted)")),
            _ => {}
        }
        Ok(())
    }
}

/// Validity of each input of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputValidity {
    /// Ankle encoder.
    pub ankle: bool,
    /// Knee encoder.
    pub knee: bool,
    /// Insole (all four forces).
    pub insole: bool,
}

impl InputValidity {
    /// Everything valid.
    pub const ALL: Self = Self {
        ankle: true,
        knee: true,
        insole: true,
    };
}

/// One cycle's sensor readings, as a real orthosis has them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Sample instant (us).
    pub time_us: u64,
    /// Ankle angle `phi1` (rad).
    pub ankle_angle_rad: f64,
    /// Knee flexion `phi1 - phi2` (rad), 0 standing.
    pub knee_flexion_rad: f64,
    /// Insole forces (N).
    pub insole: InsoleForces,
    /// Validity flags of the inputs.
    pub valid: InputValidity,
}

/// One cycle's estimates. Torques are `[M_A, M_K]` (N m); an estimate flagged invalid holds its
/// last valid value (zero before the first), never NaN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimates {
    /// Sample instant (us).
    pub time_us: u64,
    /// Inverse dynamics on the SVF outputs (20).
    pub id: Vector2,
    /// Ground-reaction-force statics (26)-(27): `u~`.
    pub grf: Vector2,
    /// Observer estimate `u^ = u~ - z^` (29).
    pub obs: Vector2,
    /// `z^` (N m).
    pub disturbance: Vector2,
    /// SVF outputs `[angle, rate, acceleration]` of `phi1` and `phi2`.
    pub svf: [Vector3<f64>; 2],
    /// Observer innovation (rad).
    pub innovation: Vector2,
    /// ID computed from fresh angles.
    pub id_valid: bool,
    /// GRF computed from fresh forces and a fresh ankle angle.
    pub grf_valid: bool,
    /// Observer finite and started.
    pub obs_valid: bool,
    /// The observer used at least one encoder reading this cycle.
    pub obs_updated: bool,
    /// The sample's time was not the previous one plus `dt`.
    pub time_jump: bool,
}

impl Estimates {
    /// Before the first sample: every torque zero, every flag false.
    pub const EMPTY: Self = Self {
        time_us: 0,
        id: Vector2::new(0.0, 0.0),
        grf: Vector2::new(0.0, 0.0),
        obs: Vector2::new(0.0, 0.0),
        disturbance: Vector2::new(0.0, 0.0),
        svf: [Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.0)],
        innovation: Vector2::new(0.0, 0.0),
        id_valid: false,
        grf_valid: false,
        obs_valid: false,
        obs_updated: false,
        time_jump: false,
    };
}

/// The bundle of the three estimators.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimator {
    cfg: EstimatorConfig,
    model: Model,
    svf: [Svf; 2],
    shear_svf: [Svf; 2],
    use_model_shear: bool,
    grf: GrfEstimator,
    obs: Observer,
    last: Estimates,
    have_insole: bool,
    started: bool,
    last_time_us: u64,
    dt_us: u64,
    /// The time of the previous sample given to `step`, started or not (None after a reset).
    previous_time_us: Option<u64>,
    calib_sum: Vector2,
    calib_count: u32,
    seat_angles: Vector2,
    /// Consecutive samples with both angles valid (saturating).
    angles_run: u32,
    /// Samples the ID estimate needs after a start or a lost angle ([`Svf::settle_samples`]).
    id_settle: u32,
    /// Consecutive predict-only samples of the observer (saturating).
    predict_run: u32,
    /// Consecutive samples with the insole lost: the forces, and the EKF's input, held.
    held_run: u32,
    /// The forces were held too long: the observer restarts once angles and forces are back.
    obs_input_stale: bool,
    /// Valid samples the observer still needs after a long predict-only run.
    obs_recover: u32,
    /// Samples the observer's estimate is invalid after a start not at rest
    /// ([`OBS_START_SETTLE_S`]).
    obs_start_settle: u32,
    /// Valid samples the observer still needs after the start (0 once it proved at rest).
    obs_start_left: u32,
    /// While the start's rest window runs: its samples so far and the angles' range.
    rest_watch: Option<RestWatch>,
}

/// After forces held for `n` samples (`OBS_MAX_PREDICT_SAMPLES < n <= OBS_RECOVER_MAX_SAMPLES`)
/// the observer's estimate is invalid for `OBS_HELD_RECOVERY.0 * n + OBS_HELD_RECOVERY.1` valid
/// samples once they are back. Measured on the `noise` scenario at 1 kHz, every 20 samples from
/// 0.6 s to 2 s: after an insole loss of 20, 50 and 100 samples the OBS knee torque is back
/// within 1 N m of the run without the loss 117, 188 and 291 samples later (this gives 120, 210
/// and 360).
pub const OBS_HELD_RECOVERY: (u32, u32) = (3, 60);

fn held_recovery_samples(n: u32) -> u32 {
    n.saturating_mul(OBS_HELD_RECOVERY.0)
        .saturating_add(OBS_HELD_RECOVERY.1)
}

/// [`OBS_START_SETTLE_S`] in samples of `dt` (rounded up; at least one).
fn obs_start_settle_samples(dt: f64) -> u32 {
    let n = libm::ceil(OBS_START_SETTLE_S / dt - 1e-9);
    if n.is_finite() && n >= 1.0 {
        n.min(f64::from(u32::MAX / 2)) as u32
    } else {
        1
    }
}

/// The start's rest window ([`OBS_REST_SPREAD_RAD`]): samples so far and the angles' range.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RestWatch {
    samples: u32,
    min: Vector2,
    max: Vector2,
}

/// The observer's estimate stays valid through at most this many consecutive predict-only
/// samples (lost angles). Measured on `cop-step` mid-rise, where the torque changes fastest: the
/// OBS knee torque drifts from the run without the gap by about 0.18 N m per lost sample (0.90 N m
/// after 5). After a longer run it is invalid until as many valid samples as the run was long (at
/// most [`OBS_RECOVER_MAX_SAMPLES`]) have passed: after 20 lost samples it is back within 1 N m of
/// the run without the gap 4 samples later.
pub const OBS_MAX_PREDICT_SAMPLES: u32 = 5;

/// Upper bound of the observer's recovery window after a long predict-only run (samples); a
/// longer run without both angles restarts the observer on the first sample back (the start's
/// rule, [`OBS_START_SETTLE_S`], follows).
pub const OBS_RECOVER_MAX_SAMPLES: u32 = 100;

/// After a start that is not at rest the observer's estimate is invalid for this long (s;
/// samples: rounded up at the configured `dt`, [`Estimator::obs_start_settle_samples`]). The
/// EKF starts at rest on the first angles (`w = 0`, `z = 0`, section 5): a start mid-motion (a
/// recording cut mid-rise, a restart while moving) leaves it far off until it has converged.
/// Measured on every 20th start point of the `noise`, `mismatch`, `cop-step` and
/// `initial-angles` scenarios at 1 kHz: the OBS knee torque differs from the run started seated
/// by up to 111 N m 100 samples after the start, 20.7 N m after 200, 11.1 after 300, 2.0 after
/// 400 and 1.3 after 500 (the EKF's convergence is a time, so the window is one too).
pub const OBS_START_SETTLE_S: f64 = 0.5;

/// A start is at rest when both angles (`phi1`, `phi2`) stay within this spread (rad) over the
/// ID's settling window after it ([`Estimator::id_settle_samples`] samples with both angles
/// valid; a lost one is not counted); the observer's estimate is then valid from the window's
/// last sample on.
/// Measured on every 10th start point of `noise`, `initial-angles` and `cop-step` whose first 64
/// samples stay within 2 mrad (the `noise` scenario's encoder noise spreads 1.4 mrad at rest):
/// from the 64th sample on the OBS knee torque is within 4.2 N m of the truth (worst: standing,
/// against 2.8 N m for the run started seated there). Any other start waits out
/// [`OBS_START_SETTLE_S`].
pub const OBS_REST_SPREAD_RAD: f64 = 0.002;

impl Estimator {
    /// Builds the bundle; validates the configuration ([`Settings::validate`]).
    pub fn new(cfg: EstimatorConfig) -> Result<Self, ParamError> {
        cfg.validate()?;
        let model = match cfg.seat {
            SeatKind::Fitted => Model::with_seat(
                cfg.body,
                SeatModel::from_law(&SeatLaw::from_array(cfg.seat_law))?,
            ),
            kind => Model::new(cfg.body, kind, cfg.seat_clearance_m)?,
        };
        let svf = Svf::new(cfg.cutoff_hz, cfg.dt)?;
        let shear_svf = Svf::new(cfg.model_shear_cutoff_hz, cfg.dt)?;
        let obs = Observer::new(model, &cfg.observer, cfg.dt)?;
        let dt_us = libm::round(cfg.dt * 1e6);
        let b = cfg.body.values();
        Ok(Self {
            cfg,
            model,
            svf: [svf, svf],
            shear_svf: [shear_svf, shear_svf],
            use_model_shear: cfg.model_shear && !cfg.grf_shear,
            grf: GrfEstimator::new(&cfg.body, cfg.foot, cfg.grf_shear, cfg.grf_inertia),
            obs,
            last: Estimates::EMPTY,
            have_insole: false,
            started: false,
            last_time_us: 0,
            dt_us: dt_us as u64,
            previous_time_us: None,
            calib_sum: Vector2::zeros(),
            calib_count: 0,
            seat_angles: Vector2::new(b.phi1_0, b.phi2_0),
            angles_run: 0,
            id_settle: svf.settle_samples(),
            predict_run: 0,
            held_run: 0,
            obs_input_stale: false,
            obs_recover: 0,
            obs_start_settle: obs_start_settle_samples(cfg.dt),
            obs_start_left: 0,
            rest_watch: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    /// The ID model (also the observer's model).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The observer.
    pub fn observer(&self) -> &Observer {
        &self.obs
    }

    /// The seated pose `[phi1,0, phi2,0]` (rad) the seat model is built from (measured, with
    /// seat calibration).
    pub fn seat_angles(&self) -> Vector2 {
        self.seat_angles
    }

    /// Back to the state before the first sample (seat calibration restarts too).
    pub fn reset(&mut self) {
        self.restart();
        self.calib_sum = Vector2::zeros();
        self.calib_count = 0;
        let b = self.cfg.body.values();
        self.seat_angles = Vector2::new(b.phi1_0, b.phi2_0);
        if self.cfg.seat_calibration {
            self.apply_seat(self.seat_angles);
        }
    }

    fn apply_seat(&mut self, angles: Vector2) {
        if let Ok(body) = self.cfg.body.with_seated_pose(angles.x, angles.y) {
            if let Ok(seat) = SeatModel::new(&body, self.cfg.seat, self.cfg.seat_clearance_m) {
                self.model.set_seat(seat);
                self.obs.set_seat(seat);
                self.seat_angles = angles;
            }
        }
    }

    /// True once the first sample with both angles valid has started the filters.
    pub fn started(&self) -> bool {
        self.started
    }

    /// True while the seat calibration is still averaging the seated pose.
    pub fn calibrating(&self) -> bool {
        self.cfg.seat_calibration && self.calib_count < self.cfg.calibration_samples
    }

    /// Restarts the filters (SVF, ID, GRF hold, observer) from the next valid sample, keeping the
    /// seat model (measured or assumed): used after a re-enable.
    pub fn restart(&mut self) {
        for s in self.svf.iter_mut().chain(self.shear_svf.iter_mut()) {
            s.reset();
        }
        self.obs.reset();
        self.last = Estimates::EMPTY;
        self.have_insole = false;
        self.started = false;
        self.last_time_us = 0;
        self.previous_time_us = None;
        self.clear_runs();
    }

    fn clear_runs(&mut self) {
        self.angles_run = 0;
        self.predict_run = 0;
        self.held_run = 0;
        self.obs_input_stale = false;
        self.obs_recover = 0;
        self.obs_start_left = 0;
        self.rest_watch = None;
    }

    /// Samples the ID estimate needs with both angles valid, after the start or a lost angle,
    /// before it is flagged valid (the SVF's settling, [`Svf::settle_samples`]).
    pub fn id_settle_samples(&self) -> u32 {
        self.id_settle
    }

    /// Samples after a start not at rest during which the observer's estimate is invalid
    /// ([`OBS_START_SETTLE_S`] at the configured `dt`, rounded up): its first valid sample is
    /// then the one this many samples after the first. A start at rest
    /// ([`OBS_REST_SPREAD_RAD`]) is valid from sample `id_settle_samples() - 1` on.
    pub fn obs_start_settle_samples(&self) -> u32 {
        self.obs_start_settle
    }

    /// The time of the previous sample given to [`Self::step`] (us), `None` before the first
    /// sample and after [`Self::reset`] or [`Self::restart`].
    pub fn previous_time_us(&self) -> Option<u64> {
        self.previous_time_us
    }

    /// Checks that a sample at `time_us` follows the previous one by `dt` within
    /// [`STEP_JITTER_FRACTION`] (always true for the first sample).
    pub fn check_time(&self, time_us: u64) -> Result<(), StepError> {
        let Some(previous_us) = self.previous_time_us else {
            return Ok(());
        };
        if time_us <= previous_us {
            return Err(StepError::TimeNotIncreasing {
                previous_us,
                time_us,
            });
        }
        // Exact in f64 for any interval below 2^53 us (285 years).
        let interval = (time_us - previous_us) as f64;
        let dt = self.cfg.dt * 1e6;
        if interval <= dt * (1.0 - STEP_JITTER_FRACTION)
            || interval > dt * (1.0 + STEP_JITTER_FRACTION)
        {
            return Err(StepError::TimeJump {
                previous_us,
                time_us,
                dt_us: self.dt_us,
            });
        }
        Ok(())
    }

    /// One cycle after [`Self::check_time`]: refuses a sample whose time goes backwards or jumps,
    /// leaving the state unchanged; otherwise the same as [`Self::step`].
    pub fn try_step(&mut self, s: &Sample) -> Result<Estimates, StepError> {
        self.check_time(s.time_us)?;
        Ok(self.step(s))
    }

    /// The observer state `[phi1, phi2, w1, w2, z1, z2]`.
    pub fn state(&self) -> &State {
        self.obs.state()
    }

    /// The observer covariance.
    pub fn covariance(&self) -> &nalgebra::SMatrix<f64, STATE_DIM, STATE_DIM> {
        self.obs.covariance()
    }

    /// One cycle. Never panics, never allocates; every output is finite.
    pub fn step(&mut self, s: &Sample) -> Estimates {
        self.previous_time_us = Some(s.time_us);
        let ankle_ok = s.valid.ankle && s.ankle_angle_rad.is_finite();
        let knee_ok = s.valid.knee && s.knee_flexion_rad.is_finite();
        let f = &s.insole;
        let insole_ok = s.valid.insole
            && f.toe_normal_n.is_finite()
            && f.heel_normal_n.is_finite()
            && f.toe_shear_n.is_finite()
            && f.heel_shear_n.is_finite();
        let both = ankle_ok && knee_ok;

        if !self.started {
            // Start on the first sample with both angles; until then nothing is estimated.
            if !both {
                let mut e = self.last;
                e.time_us = s.time_us;
                e.id_valid = false;
                e.grf_valid = false;
                e.obs_valid = false;
                e.obs_updated = false;
                return e;
            }
        }
        let time_jump = self.started && s.time_us != self.last_time_us.wrapping_add(self.dt_us);
        self.last_time_us = s.time_us;

        let q_meas = Vector2::new(s.ankle_angle_rad, s.ankle_angle_rad - s.knee_flexion_rad);

        // Seat calibration: mean of the first valid samples (the wearer sits at rest).
        if self.cfg.seat_calibration && both && self.calib_count < self.cfg.calibration_samples {
            self.calib_sum += q_meas;
            self.calib_count += 1;
            let mean = self.calib_sum / f64::from(self.calib_count);
            self.apply_seat(mean);
        }

        // Back after a long loss of the angles: the filters restart on this sample, as at a start
        // (their extrapolated or predicted states say nothing about the leg any more).
        let back_after_long_loss = self.started && both && self.predict_run > self.id_settle;
        // Forces held (a lost insole) for more than a few samples leave the EKF's input stale:
        // mid-rise the held GRF torque is tens of N m off within 20 samples and z^ absorbs the
        // error, then needs hundreds of samples to give it back. Invalid while held; once the
        // forces are back, invalid for OBS_HELD_RECOVERY (a hold of up to
        // OBS_RECOVER_MAX_SAMPLES) or until the observer has restarted (a longer one).
        let held = self.held_run;
        self.held_run = if insole_ok {
            0
        } else {
            self.held_run.saturating_add(1)
        };
        if insole_ok && self.started && held > OBS_MAX_PREDICT_SAMPLES {
            if held > OBS_RECOVER_MAX_SAMPLES {
                self.obs_input_stale = true;
            } else {
                self.obs_recover = self.obs_recover.max(held_recovery_samples(held));
            }
        }
        if back_after_long_loss && self.predict_run > OBS_RECOVER_MAX_SAMPLES {
            self.obs_input_stale = true; // (the forces may come back later than the angles)
        }
        // The observer restarts once angles and forces are both back; invalid until then.
        let observer_restart = self.started && both && insole_ok && self.obs_input_stale;
        if observer_restart {
            self.obs_input_stale = false;
        }
        if back_after_long_loss {
            for f in self.svf.iter_mut().chain(self.shear_svf.iter_mut()) {
                f.reset();
            }
        }
        if observer_restart {
            self.obs.reset(); // started again on this sample below
        }

        // SVF on [phi1, phi2]; extrapolate a missing channel.
        let in1 = if ankle_ok {
            q_meas.x
        } else {
            self.svf[0].extrapolated_input()
        };
        let in2 = if both {
            q_meas.y
        } else {
            self.svf[1].extrapolated_input()
        };
        let y1 = self.svf[0].update(in1);
        let y2 = self.svf[1].update(in2);

        let mut e = self.last;
        e.time_us = s.time_us;
        e.time_jump = time_jump;
        e.svf = [y1, y2];

        // Settling (honest validity): ID is valid only once both angles have been valid for the
        // SVF's settling window; the observer through a short predict-only run only, and after a
        // long one once it has recovered.
        if !self.started || observer_restart {
            // The EKF starts (or restarted) at rest on this sample: valid once it proves to be at
            // rest, or once it has converged.
            self.predict_run = 0; // (the loss before a restart needs no recovery of its own)
            self.obs_start_left = self.obs_start_settle.saturating_add(1);
            self.rest_watch = Some(RestWatch {
                samples: 0,
                min: q_meas,
                max: q_meas,
            });
        }
        if both {
            self.angles_run = self.angles_run.saturating_add(1);
            if self.predict_run > OBS_MAX_PREDICT_SAMPLES {
                self.obs_recover = self
                    .obs_recover
                    .max(self.predict_run.min(OBS_RECOVER_MAX_SAMPLES));
            } else if self.obs_recover > 0 {
                self.obs_recover -= 1;
            }
            self.obs_start_left = self.obs_start_left.saturating_sub(1);
            self.predict_run = 0;
        } else {
            self.angles_run = 0;
            self.predict_run = self.predict_run.saturating_add(1);
        }
        if let Some(mut w) = self.rest_watch {
            // The window counts samples with both angles (a lost one is not evidence of motion:
            // the EKF predicts through it, and a long loss has its own recovery above).
            if both {
                w.samples = w.samples.saturating_add(1);
                w.min = w.min.inf(&q_meas);
                w.max = w.max.sup(&q_meas);
                let spread = (w.max - w.min).max();
                if spread > OBS_REST_SPREAD_RAD {
                    self.rest_watch = None; // moving: the start's full window stands
                } else if w.samples >= self.id_settle {
                    self.rest_watch = None;
                    self.obs_start_left = 0; // at rest throughout: the EKF started right
                } else {
                    self.rest_watch = Some(w);
                }
            }
        }
        let id_settled = self.angles_run >= self.id_settle;
        let obs_settled = self.predict_run <= OBS_MAX_PREDICT_SAMPLES
            && self.held_run <= OBS_MAX_PREDICT_SAMPLES
            && !self.obs_input_stale
            && self.obs_recover == 0
            && self.obs_start_left == 0;

        // ID (20) on the filtered angles.
        let trig = Trig::new(&Vector2::new(y1.x, y2.x));
        let id = self
            .model
            .inverse_t(&trig, &Vector2::new(y1.y, y2.y), &Vector2::new(y1.z, y2.z));
        if both && id.x.is_finite() && id.y.is_finite() {
            e.id = id;
            e.id_valid = id_settled;
        } else {
            e.id_valid = false;
        }

        // GRF (26)-(27) with the angle the SVF was fed (measured or extrapolated).
        // The shear of the GRF input: measured, the model's (on the ID's filtered angles, with the
        // rates and accelerations of the own SVF pair), or none.
        let shear_n = if self.cfg.grf_shear {
            f.toe_shear_n + f.heel_shear_n
        } else if self.use_model_shear {
            let z1 = self.shear_svf[0].update(in1);
            let z2 = self.shear_svf[1].update(in2);
            self.model
                .ground_shear_t(&trig, &Vector2::new(z1.y, z2.y), &Vector2::new(z1.z, z2.z))
        } else {
            0.0
        };
        if insole_ok {
            let g = self.grf.torques_with_shear(f, shear_n, in1, y1.z);
            if g.x.is_finite() && g.y.is_finite() {
                e.grf = g;
                self.have_insole = true;
                // with the (27) inertia term GRF uses the SVF's acceleration too
                e.grf_valid = ankle_ok && (!self.cfg.grf_inertia || id_settled);
            } else {
                e.grf_valid = false;
            }
        } else {
            e.grf_valid = false;
        }
        let u_tilde = e.grf;

        // OBS
        if !self.obs.started() {
            self.obs.start(&q_meas, &u_tilde);
        }
        // DESIGN.md section 3a: with an invalid angle the EKF predicts without an update (the
        // observer could use the remaining encoder alone; the contract keeps it predict-only).
        let meas = if both {
            EncoderMeasurement {
                ankle_rad: Some(s.ankle_angle_rad),
                knee_flexion_rad: Some(s.knee_flexion_rad),
            }
        } else {
            EncoderMeasurement {
                ankle_rad: None,
                knee_flexion_rad: None,
            }
        };
        let out = self.obs.step(&u_tilde, &meas);
        if out.healthy && out.torque.x.is_finite() && out.torque.y.is_finite() {
            e.obs = out.torque;
            e.disturbance = out.disturbance;
            e.obs_valid = self.have_insole && obs_settled;
        } else {
            e.obs_valid = false;
        }
        e.obs_updated = out.updated;
        e.innovation = out.innovation;
        self.started = true;
        self.last = e;
        e
    }
}
