//! `EstimatorConfig`, `Estimates` and the `Estimator` bundle, single step and batch.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray3, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::ranges::{
    self, Cause, Continuity, Discontinuity, OutOfRange, QuietLoad, QuietWindows,
    MAX_JOINT_SPEED_RAD_S,
};
use orthosis_estimator::{Estimates, Estimator, EstimatorConfig, InputValidity, Labelled, Sample};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyDictMethods};

use crate::error::{py_err, ParameterError, PlausibilityError, SampleTimeError, ShapeError};
use crate::settings::{self, config_class};

config_class! {
    /// Configuration of the estimator bundle (ID, GRF, OBS).
    PyEstimatorConfig(EstimatorConfig) as "EstimatorConfig" {
        core: EstimatorConfig,
        base: EstimatorConfig::default(),
        values: settings::same,
        // The estimator's constructor, which also runs the observer's Riccati iteration.
        wrap: |c| Estimator::new(c).map(|_| c),
    }
}

/// One cycle's estimates; torques `(M_A, M_K)` in N m.
#[pyclass(
    name = "Estimates",
    module = "orthosis._core",
    frozen,
    skip_from_py_object
)]
pub struct PyEstimates(pub Estimates);

#[pymethods]
impl PyEstimates {
    /// Sample instant (us).
    #[getter]
    fn time_us(&self) -> u64 {
        self.0.time_us
    }
    /// Inverse dynamics estimate (N m).
    #[getter]
    fn id(&self) -> (f64, f64) {
        (self.0.id.x, self.0.id.y)
    }
    /// GRF estimate `u~` (N m).
    #[getter]
    fn grf(&self) -> (f64, f64) {
        (self.0.grf.x, self.0.grf.y)
    }
    /// Observer estimate `u^ = u~ - z^` (N m).
    #[getter]
    fn obs(&self) -> (f64, f64) {
        (self.0.obs.x, self.0.obs.y)
    }
    /// `z^` (N m).
    #[getter]
    fn disturbance(&self) -> (f64, f64) {
        (self.0.disturbance.x, self.0.disturbance.y)
    }
    /// ID computed from fresh angles.
    #[getter]
    fn id_valid(&self) -> bool {
        self.0.id_valid
    }
    /// GRF computed from fresh forces and a fresh ankle angle.
    #[getter]
    fn grf_valid(&self) -> bool {
        self.0.grf_valid
    }
    /// Observer finite and fed with GRF torques.
    #[getter]
    fn obs_valid(&self) -> bool {
        self.0.obs_valid
    }
    /// The observer used the encoders this cycle (False: predict only).
    #[getter]
    fn obs_updated(&self) -> bool {
        self.0.obs_updated
    }
    fn __repr__(&self) -> String {
        let e = &self.0;
        format!(
            "Estimates(time_us={}, id=({:.4}, {:.4}), grf=({:.4}, {:.4}), obs=({:.4}, {:.4}), valid=({}, {}, {}))",
            e.time_us, e.id.x, e.id.y, e.grf.x, e.grf.y, e.obs.x, e.obs.y, e.id_valid, e.grf_valid, e.obs_valid
        )
    }
}

/// The estimator bundle: SVF + ID, GRF and the EKF observer, stepped at a fixed dt.
///
/// The sample rate is the configuration's: ``EstimatorConfig(dt=...)`` (s, 1 ms by default);
/// the API cannot know the data's rate without its times (``run(time_s=...)`` checks them, and
/// ``orthosis estimate`` takes the rate from a file's timestamps). Implausible input raises
/// ``PlausibilityError`` (the physical ranges of ``orthosis._core.INPUT_RANGES``: angles in
/// degrees, forces in kg while standing or sitting still, a jump no joint can make that persists);
/// an encoder spike is stepped with its angles flagged invalid, as the node treats it.
///
/// Parameters
/// ----------
/// config : EstimatorConfig, optional
///     Defaults to ``EstimatorConfig()``.
#[pyclass(name = "Estimator", module = "orthosis._core", skip_from_py_object)]
pub struct PyEstimator {
    inner: Box<Estimator>,
    cfg: EstimatorConfig,
    /// Where `run()` continues: the time grid's origin (us) and the next sample's index on it
    /// (`None` after `reset()` or a `step()`).
    grid: Option<(u64, u64)>,
    /// The angles' continuity from sample to sample, across calls (cleared by `reset()`).
    continuity: Continuity,
    /// Samples stepped since the start or `reset()`.
    steps: u64,
    /// The last `time_s` given to `run()` (its interval to the next call's first is checked).
    last_time_s: Option<f64>,
    /// `step()`'s quiet-load windows, across calls (cleared by `reset()` and by a `run()`, whose
    /// batch has windows of its own from its row 0).
    quiet: QuietWindows,
}

/// Largest time (us) a sample may have: the output's `time_us` is int64.
const MAX_TIME_US: u64 = i64::MAX as u64;

/// An integer time (us) from Python: `ParameterError` outside 0..=int64 max (not a bare
/// OverflowError), `TypeError` for a non-integer.
fn time_arg(name: &str, t: &Bound<'_, PyAny>) -> PyResult<u64> {
    if let Ok(v) = t.extract::<u64>() {
        if v <= MAX_TIME_US {
            return Ok(v);
        }
    }
    let text = t.repr().map(|r| r.to_string()).unwrap_or_default();
    if t.extract::<i128>().is_ok() || t.is_instance_of::<pyo3::types::PyInt>() {
        return Err(ParameterError::new_err(format!(
            "`{name}` must be a time of 0..=2**63-1 us, got {text}"
        )));
    }
    Err(pyo3::exceptions::PyTypeError::new_err(format!(
        "`{name}` must be an integer time (us), got {text}"
    )))
}

/// The message of a value out of its physical range.
fn range_message(where_: &str, e: &OutOfRange, limit_n: f64) -> String {
    let name = e.input.name();
    let v = e.value;
    match (e.cause, e.input.angle_range()) {
        (Cause::Degrees, _) => format!(
            "{where_}: column {name}: {} rad: values look like degrees (the angles must be in \
             radians: np.radians)",
            g6(v)
        ),
        (_, Some(r)) => format!(
            "{where_}: column {name}: {} rad: outside its physical range {:.2}..{:.2} rad",
            g6(v),
            r.lo,
            r.hi
        ),
        (_, None) => format!(
            "{where_}: column {name}: {} N is beyond {} N: not a force in N (mN? a raw \
             sensor count?)",
            g6(v),
            g6(limit_n)
        ),
    }
}

/// `err` with the batch row it names as its `row` attribute and, for an angle jump, the jump as
/// `detail` (a caller that knows the rows' file lines names those: `orthosis estimate`).
fn at_row(py: Python<'_>, err: PyErr, row: usize, detail: Option<&str>) -> PyErr {
    let value = err.value(py);
    // Setting an attribute on a fresh exception instance cannot fail in practice; if it did, the
    // error would still carry its message.
    let _ = value.setattr("row", row);
    if let Some(d) = detail {
        let _ = value.setattr("detail", d);
    }
    err
}

/// The message of a quiet window whose load is implausible; `where_` names the window's samples.
fn quiet_message(where_: &str, q: &QuietLoad, weight_n: f64) -> String {
    let cause = match (q.low, q.posture) {
        (true, ranges::Posture::Sitting) => {
            "the forces look like kg (multiply by 9.81), or the foot is off the ground"
        }
        (true, _) => "the forces look like kg (multiply by 9.81), or the body parameters are wrong",
        (false, _) => "the body mass is too low for these forces, or they are not in N",
    };
    format!(
        "{where_}: toe_normal_n + heel_normal_n: {} still, the insole carries {:.1} N, \
         {:.0} % of the leg's share of the body weight ({weight_n:.0} N, from the configuration's \
         body and foot): {cause}",
        q.posture.label(),
        q.load_n,
        100.0 * q.fraction
    )
}

/// What a discontinuity is, after "where it begins".
fn jump_text(d: &Discontinuity) -> String {
    format!(
        "{} {:.4} rad at {} us -> {:.4} rad at {} us and stays there, faster than a joint moves \
         ({MAX_JOINT_SPEED_RAD_S} rad/s)",
        d.input.name(),
        d.from_rad,
        d.from_us,
        d.to_rad,
        d.at_us
    )
}

/// `x` to 6 significant digits, without trailing zeros (Python's `:g` without the exponent).
fn g6(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (5 - x.abs().log10().floor() as i32).clamp(0, 20) as usize;
    let t = format!("{x:.digits$}");
    if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        t
    }
}

/// The median of `x` (not empty; reorders it).
fn median(x: &mut [f64]) -> f64 {
    let mid = x.len() / 2;
    x.select_nth_unstable_by(mid, f64::total_cmp);
    x[mid]
}

/// Why `run()` refuses a batch (its rows), found without the GIL; [`refusal_error`] words it.
enum Refusal {
    /// A valid input outside its physical range.
    Range { row: usize, e: OutOfRange },
    /// An angle jump the following rows continue: where it began (`None`: before this batch),
    /// and whether that is the batch's first checked row.
    Jump {
        row: Option<usize>,
        first: bool,
        d: Discontinuity,
    },
    /// A quiet stance or seat whose insole load is not the leg's share of the body weight.
    Quiet(QuietLoad),
}

/// `run()`'s checks of rows `0..n` (`row_at`, at times `time_at`) from the angles' continuity
/// `start`: the physical ranges, the continuity and the quiet-load windows from row 0.
fn check_batch(
    n: usize,
    row_at: impl Fn(usize) -> ([f64; 6], [bool; 3]),
    time_at: impl Fn(usize) -> u64,
    start: Continuity,
    dt: f64,
    weight: f64,
    limit: f64,
) -> Result<(), Refusal> {
    let mut continuity = start;
    let mut quiet = QuietWindows::new(dt, weight);
    let mut first_checked: Option<usize> = None;
    let mut jump_row: Option<usize> = None;
    for i in 0..n {
        let (row, ok) = row_at(i);
        ranges::check_sample(&row, ok, limit).map_err(|e| Refusal::Range { row: i, e })?;
        if (ok[0] || ok[1]) && first_checked.is_none() {
            first_checked = Some(i);
        }
        let was_jumping = continuity.jumping();
        match continuity.check(time_at(i), [row[0], row[1]], [ok[0], ok[1]]) {
            Ok(false) if !was_jumping => jump_row = Some(i),
            Ok(_) => {}
            Err(d) => {
                return Err(Refusal::Jump {
                    row: jump_row,
                    first: jump_row.is_some() && jump_row == first_checked,
                    d,
                })
            }
        }
        if let Some(q) = quiet.push(&row, ok) {
            return Err(Refusal::Quiet(q));
        }
    }
    Ok(())
}

/// The `PlausibilityError` of a refusal, with the row it names as `.row` (and a jump as
/// `.detail`); `continued`: the batch follows earlier samples.
fn refusal_error(py: Python<'_>, r: &Refusal, continued: bool, limit: f64, weight: f64) -> PyErr {
    match r {
        Refusal::Range { row, e } => {
            let msg = range_message(&format!("run(): row {row}"), e, limit);
            at_row(py, PlausibilityError::new_err(msg), *row, None)
        }
        Refusal::Jump { row, first, d } => {
            let detail = jump_text(d);
            let msg = match row {
                Some(r) if continued && *first => format!(
                    "run(): row {r} does not continue the previous samples: {detail}: call \
                     reset() between recordings"
                ),
                Some(r) => format!(
                    "run(): row {r}: {detail}: not one continuous recording (a faulty sensor: \
                     flag its rows invalid; recordings joined: run each after reset())"
                ),
                None => format!(
                    "run(): the previous call's samples do not continue: {detail}: call \
                     reset() between recordings"
                ),
            };
            let err = PlausibilityError::new_err(msg);
            match row {
                Some(r) => at_row(py, err, *r, Some(&detail)),
                None => err,
            }
        }
        Refusal::Quiet(q) => {
            let rows = format!("run(): rows {}-{}", q.first, q.last);
            let err = PlausibilityError::new_err(quiet_message(&rows, q, weight));
            at_row(py, err, q.first, None)
        }
    }
}

impl PyEstimator {
    /// The leg's share of the body weight (N) of the configuration's body and foot.
    fn leg_weight_n(&self) -> f64 {
        ranges::leg_weight_n(&self.cfg.body, &self.cfg.foot)
    }

    /// `run(time_s=...)`: the data's rate is the configuration's, every interval dt +-
    /// [`ranges::TIME_JITTER_FRACTION`] (from the previous call's last time too).
    fn check_times(&self, t: &[f64]) -> PyResult<()> {
        let dt = self.cfg.dt;
        let fix = |rate_hz: f64| {
            format!(
                "the estimator's dt is {} ms ({} Hz), set by the configuration: build it with \
                 EstimatorConfig(dt={})",
                g6(dt * 1e3),
                g6(1.0 / dt),
                g6(1.0 / rate_hz)
            )
        };
        if let Some(i) = t.iter().position(|x| !x.is_finite()) {
            return Err(SampleTimeError::new_err(format!(
                "run(): time_s[{i}] is {}: the times must be finite (s)",
                t[i]
            )));
        }
        let times: Vec<f64> = self.last_time_s.iter().chain(t.iter()).copied().collect();
        let intervals: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        if intervals.is_empty() {
            return Ok(());
        }
        let offset = usize::from(self.last_time_s.is_none());
        let mut sorted = intervals.clone();
        let med = median(&mut sorted);
        let f = ranges::TIME_JITTER_FRACTION;
        if !(med > dt * (1.0 - f) && med <= dt * (1.0 + f)) {
            let rate = if med > 0.0 {
                format!(
                    "{} Hz (median interval {} ms)",
                    g6(1.0 / med),
                    g6(med * 1e3)
                )
            } else {
                format!("not a rate (median interval {} s)", g6(med))
            };
            return Err(SampleTimeError::new_err(format!(
                "run(): time_s: the data's rate is {rate}, but {}",
                if med > 0.0 {
                    fix(1.0 / med)
                } else {
                    "the times must increase".to_string()
                }
            )));
        }
        if let Some(k) = intervals
            .iter()
            .position(|d| !(*d > dt * (1.0 - f) && *d <= dt * (1.0 + f)))
        {
            // interval k ends at row k + offset - 1 of this call (row 0: from the previous call)
            let row = k + offset;
            // The data's rate is dt (checked above): this interval alone is off it.
            let what = if intervals[k] <= 0.0 {
                "time must increase".to_string()
            } else if intervals[k] > dt * (1.0 + f) {
                let missing = (intervals[k] / dt).round() - 1.0;
                format!(
                    "a gap in the times, about {} missing samples: give every sample instant a \
                     row, the lost ones flagged invalid (valid=...), or run the parts separately \
                     with reset() between them",
                    g6(if missing > 1.0 { missing } else { 1.0 })
                )
            } else {
                "closer than the rate allows (a duplicated or an extra row?)".to_string()
            };
            let from = if row == 0 {
                "the previous call's last time".to_string()
            } else {
                format!("row {}", row - 1)
            };
            return Err(SampleTimeError::new_err(format!(
                "run(): time_s: row {row} is {} ms after {from}, not dt = {} ms +- {:.0} %: {what}",
                g6(intervals[k] * 1e3),
                g6(dt * 1e3),
                100.0 * f
            )));
        }
        Ok(())
    }
}

/// `run(time_s=...)`'s first time (s, finite) as the grid's origin (us): `ParameterError` outside
/// 0..=int64 max, as for `t0_us`.
fn time_s_us(first_s: f64) -> PyResult<u64> {
    let us = (first_s * 1e6).round();
    if us >= 0.0 && us <= MAX_TIME_US as f64 {
        Ok(us as u64)
    } else {
        Err(ParameterError::new_err(format!(
            "run(): time_s[0] is {} s: without t0_us it is the first sample's time, which must \
             be within 0..=2**63-1 us (shift the times, or give t0_us)",
            g6(first_s)
        )))
    }
}

/// Sample `k` of a time grid from `origin_us` with step `dt_us` (any positive rate: the times
/// are rounded to whole microseconds, the grid itself is not, so it does not drift).
fn grid_time(origin_us: u64, k: u64, dt_us: f64) -> u64 {
    origin_us + (k as f64 * dt_us).round() as u64
}

/// Builds a core sample.
pub fn sample(time_us: u64, row: [f64; 6], valid: [bool; 3]) -> Sample {
    let [ankle, knee, toe_n, heel_n, toe_s, heel_s] = row;
    Sample {
        time_us,
        ankle_angle_rad: ankle,
        knee_flexion_rad: knee,
        insole: InsoleForces {
            toe_normal_n: toe_n,
            heel_normal_n: heel_n,
            toe_shear_n: toe_s,
            heel_shear_n: heel_s,
        },
        valid: InputValidity {
            ankle: valid[0],
            knee: valid[1],
            insole: valid[2],
        },
    }
}

#[pymethods]
impl PyEstimator {
    #[new]
    #[pyo3(signature = (config=None))]
    fn new(config: Option<&PyEstimatorConfig>) -> PyResult<Self> {
        let cfg = config.map_or_else(EstimatorConfig::default, |c| c.0);
        let inner = Estimator::new(cfg).map_err(py_err)?;
        Ok(Self {
            inner: Box::new(inner),
            cfg,
            grid: None,
            continuity: Continuity::NEW,
            steps: 0,
            last_time_s: None,
            quiet: QuietWindows::new(cfg.dt, ranges::leg_weight_n(&cfg.body, &cfg.foot)),
        })
    }

    /// The configuration.
    #[getter]
    fn config(&self) -> PyEstimatorConfig {
        PyEstimatorConfig(self.cfg)
    }

    /// Samples the ID estimate needs with both angles valid, after the start or a lost angle,
    /// before it is flagged valid again: the SVF's settling window (8 of its slowest time
    /// constants 2 / w; 64 samples at 40 Hz and 1 kHz).
    #[getter]
    fn id_settle_samples(&self) -> u32 {
        self.inner.id_settle_samples()
    }

    /// Back to the state before the first sample (the next `run()` starts its time at `t0_us`,
    /// or at its first `time_s`, and its angles need not continue the previous samples'; the
    /// quiet-load windows of `step()` start again).
    fn reset(&mut self) {
        self.inner.reset();
        self.grid = None;
        self.continuity = Continuity::NEW;
        self.steps = 0;
        self.last_time_s = None;
        self.quiet = QuietWindows::new(self.cfg.dt, self.leg_weight_n());
    }

    /// Samples stepped since the start or the last `reset()`.
    #[getter]
    fn samples_stepped(&self) -> u64 {
        self.steps
    }

    fn __repr__(&self) -> String {
        let c = &self.cfg;
        let py_bool = |b: bool| if b { "True" } else { "False" };
        let last = self
            .inner
            .previous_time_us()
            .map_or_else(|| "None".to_string(), |t| t.to_string());
        format!(
            "Estimator(dt={:?}, cutoff_hz={:?}, grf_shear={}, model_shear={}, seat='{}', \
             seat_calibration={}, samples_stepped={}, last_time_us={last})",
            c.dt,
            c.cutoff_hz,
            py_bool(c.grf_shear),
            py_bool(c.model_shear),
            c.seat.label(),
            py_bool(c.seat_calibration),
            self.steps
        )
    }

    /// Time of the last sample stepped (us), or None before the first and after `reset()`.
    #[getter]
    fn last_time_us(&self) -> Option<u64> {
        self.inner.previous_time_us()
    }

    /// One cycle: angles (rad), insole forces (N), validity flags; returns `Estimates`.
    /// `time_us` must follow the previous sample's by `dt` +- 45 %
    /// (`INPUT_RANGES["jitter_fraction"]`; `SampleTimeError` otherwise: a lost sample is stepped
    /// with its flags False, a new recording starts after `reset()`);
    /// the rate is the configuration's `dt`. A valid input outside its physical range (an angle
    /// in degrees, a force not in N) raises `PlausibilityError`, and so does the sample that
    /// closes a quiet stance or seat whose insole load is not the leg's share of the body weight
    /// (forces in kg), as in `run()`: 0.25 s windows of consecutive steps from the start or
    /// `reset()` (`INPUT_RANGES`); an angle that jumps further than
    /// a joint can move since the last valid sample is stepped flagged invalid (a spike), and
    /// raises `PlausibilityError` when the following samples continue it (not a continuation:
    /// `reset()` between recordings). A refused sample leaves the state unchanged.
    #[pyo3(signature = (time_us, ankle_angle, knee_flexion, toe_normal, heel_normal, toe_shear, heel_shear, ankle_valid=true, knee_valid=true, insole_valid=true))]
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        time_us: &Bound<'_, PyAny>,
        ankle_angle: f64,
        knee_flexion: f64,
        toe_normal: f64,
        heel_normal: f64,
        toe_shear: f64,
        heel_shear: f64,
        ankle_valid: bool,
        knee_valid: bool,
        insole_valid: bool,
    ) -> PyResult<PyEstimates> {
        let time_us = time_arg("time_us", time_us)?;
        let row = [
            ankle_angle,
            knee_flexion,
            toe_normal,
            heel_normal,
            toe_shear,
            heel_shear,
        ];
        let given = [ankle_valid, knee_valid, insole_valid];
        let mut ok = given;
        self.inner.check_time(time_us).map_err(py_err)?;
        let limit = ranges::force_limit_n(Some(self.leg_weight_n()));
        // (worded only for an error: no string on the step's normal path)
        let at = || format!("step(time_us={time_us})");
        ranges::check_sample(&row, ok, limit)
            .map_err(|e| PlausibilityError::new_err(range_message(&at(), &e, limit)))?;
        let mut continuity = self.continuity;
        let continues = continuity
            .check(time_us, [ankle_angle, knee_flexion], [ok[0], ok[1]])
            .map_err(|d| {
                PlausibilityError::new_err(format!(
                    "{}: does not continue the previous samples: {}: call reset() between \
                     recordings (or step a faulty reading with its valid flag False)",
                    at(),
                    jump_text(&d)
                ))
            })?;
        if !continues {
            ok[0] = false;
            ok[1] = false;
        }
        // The quiet-load windows run over consecutive steps (the flags as given, as in run()).
        let mut quiet = self.quiet;
        if let Some(q) = quiet.push(&row, given) {
            let samples = format!("{}: the {} samples up to it", at(), q.last - q.first + 1);
            let msg = quiet_message(&samples, &q, self.leg_weight_n());
            return Err(PlausibilityError::new_err(msg));
        }
        let e = self
            .inner
            .try_step(&sample(time_us, row, ok))
            .map_err(py_err)?;
        self.continuity = continuity;
        self.quiet = quiet;
        self.steps += 1;
        self.grid = None;
        self.last_time_s = None;
        Ok(PyEstimates(e))
    }

    /// Batch over `samples` (N, 6) = [ankle_angle, knee_flexion, toe_normal, heel_normal,
    /// toe_shear, heel_shear] (rad, N) with optional `valid` (N, 3) bool [ankle, knee, insole];
    /// row n is at `t0_us + round(n * dt)` us. The rate comes from the configuration, not from
    /// the data: `EstimatorConfig(dt=...)` (s, 1 ms by default, any positive rate); give the
    /// rows' times as `time_s` (N,) (s) to have them checked against it: the data's rate must
    /// be the configuration's and every interval dt +- 45 % (`INPUT_RANGES["jitter_fraction"]`;
    /// `SampleTimeError` otherwise; lost samples are rows flagged invalid, a gap is named as
    /// one); the output times stay on the grid. Continues from the current state: without
    /// `t0_us` the time continues the previous call's (on a fresh or reset estimator it starts at
    /// the first `time_s`, or at 0 without them; given times that do not continue the previous
    /// samples raise `SampleTimeError`); a `t0_us` that does not follow the previous sample by dt
    /// raises `SampleTimeError` (call `reset()` first to start a new recording); with both,
    /// `t0_us` places the grid and `time_s` is checked. An empty batch (N = 0) returns empty
    /// arrays and changes nothing.
    /// Implausible input raises `PlausibilityError` naming the row, the column and the likely
    /// cause, and steps nothing: a valid input outside its physical range (angles in degrees,
    /// forces not in N), a quiet stance or seat whose insole load is not the leg's share of the
    /// body weight (forces in kg; 0.25 s windows from row 0, `INPUT_RANGES`), an angle jump no
    /// joint can make (50 rad/s) that the following rows continue: within the batch, not one
    /// continuous recording; at its first row, not a continuation of the previous call (call
    /// `reset()` between recordings). A jump the next rows do not continue (an encoder spike) is
    /// stepped with its angles flagged invalid, as the node does. Rows flagged invalid are not
    /// checked.
    /// Returns a dict of arrays: time_us, id, grf, obs, disturbance (N, 2), valid (N, 3),
    /// innovation (N, 2) (rad), obs_updated (N,), state (N, 6), svf (N, 2, 3); with
    /// `full=False` only time_us, id, grf, obs, disturbance and valid (less to allocate and fill).
    /// The GIL is released while the samples are stepped.
    #[pyo3(signature = (samples, valid=None, t0_us=None, full=true, time_s=None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        samples: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
        valid: Option<PyArrayLikeDyn<'py, bool, AllowTypeChange>>,
        t0_us: Option<&Bound<'py, PyAny>>,
        full: bool,
        time_s: Option<PyArrayLikeDyn<'py, f64, AllowTypeChange>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let shape = samples.shape().to_vec();
        if shape.len() != 2 || shape[1] != 6 {
            return Err(ShapeError::new_err(format!(
                "`samples` must have shape (N, 6), got {shape:?}"
            )));
        }
        let n = shape[0];
        let x = samples
            .as_array()
            .into_dimensionality::<numpy::ndarray::Ix2>()
            .map_err(|e| ShapeError::new_err(e.to_string()))?;
        let v = match &valid {
            Some(v) => {
                if v.shape() != [n, 3] {
                    return Err(ShapeError::new_err(format!(
                        "`valid` must have shape ({n}, 3), got {:?}",
                        v.shape()
                    )));
                }
                Some(
                    v.as_array()
                        .into_dimensionality::<numpy::ndarray::Ix2>()
                        .map_err(|e| ShapeError::new_err(e.to_string()))?,
                )
            }
            None => None,
        };
        let t0_us = t0_us.map(|t| time_arg("t0_us", t)).transpose()?;
        let dt_us = self.cfg.dt * 1e6;
        if let Some(t) = &time_s {
            if t.shape() != [n] {
                return Err(ShapeError::new_err(format!(
                    "`time_s` must have shape ({n},), got {:?}",
                    t.shape()
                )));
            }
            let t: Vec<f64> = t.as_array().iter().copied().collect();
            self.check_times(&t)?;
        }
        // Without t0_us, the first of the given times places the grid: it starts a fresh (or
        // reset) estimator's time, and must continue the previous samples' otherwise.
        let from_times = match (t0_us, time_s.as_ref()) {
            (None, Some(t)) => t
                .as_array()
                .iter()
                .next()
                .map(|&first| time_s_us(first))
                .transpose()?,
            _ => None,
        };
        let previous = self.inner.previous_time_us();
        if let (Some(t), Some(previous), None) = (from_times, previous, self.last_time_s) {
            self.inner.check_time(t).map_err(|e| {
                SampleTimeError::new_err(format!(
                    "run(): time_s[0] ({t} us) does not continue the previous samples (the last \
                     at {previous} us): {e}; call reset() to start a new recording"
                ))
            })?;
        }
        let (origin, k0) = match (t0_us, self.grid, previous) {
            (Some(t), _, previous) => {
                if let Some(previous) = previous {
                    self.inner.check_time(t).map_err(|e| {
                        SampleTimeError::new_err(format!(
                            "run(t0_us={t}) does not continue the previous samples (the last at \
                             {previous} us): {e}; omit t0_us to continue"
                        ))
                    })?;
                }
                (t, 0)
            }
            (None, Some(grid), _) => grid,
            (None, None, Some(previous)) => (grid_time(previous, 1, dt_us), 0),
            (None, None, None) => (from_times.unwrap_or(0), 0),
        };
        if n > 0 && grid_time(origin, k0 + n as u64 - 1, dt_us) > MAX_TIME_US {
            return Err(ParameterError::new_err(format!(
                "run(): the last row's time would be beyond 2**63-1 us (t0_us {origin}, {n} rows)"
            )));
        }
        let row_at = |i: usize| crate::ranges::row_of(&x, v.as_ref(), i);
        let weight = self.leg_weight_n();
        let limit = ranges::force_limit_n(Some(weight));
        let continued = !self.continuity.is_empty();
        let start = self.continuity;
        let dt = self.cfg.dt;
        let mut time = Array1::<i64>::zeros(n);
        let mut id = Array2::<f64>::zeros((n, 2));
        let mut grf = Array2::<f64>::zeros((n, 2));
        let mut obs = Array2::<f64>::zeros((n, 2));
        let mut dist = Array2::<f64>::zeros((n, 2));
        let mut flags = Array2::<bool>::from_elem((n, 3), false);
        // The diagnostics (innovation, obs_updated, state, svf) only when asked for.
        let m = if full { n } else { 0 };
        let mut innov = Array2::<f64>::zeros((m, 2));
        let mut updated = Array1::<bool>::from_elem(m, false);
        let mut state = Array2::<f64>::zeros((m, 6));
        let mut svf = Array3::<f64>::zeros((m, 2, 3));
        let est = &mut self.inner;
        let cont = &mut self.continuity;
        // Pure Rust over borrowed views and owned outputs: other Python threads (the reader and
        // writer of the neighbouring blocks) run meanwhile. The checks first, on a copy of the
        // continuity: a refused batch steps nothing.
        let checked = py.detach(|| -> Result<(), Refusal> {
            check_batch(
                n,
                row_at,
                |i| grid_time(origin, k0 + i as u64, dt_us),
                start,
                dt,
                weight,
                limit,
            )?;
            for i in 0..n {
                let (row, mut ok) = row_at(i);
                let t = grid_time(origin, k0 + i as u64, dt_us);
                // The same continuity as checked above: a spike's angles are not used.
                if cont.check(t, [row[0], row[1]], [ok[0], ok[1]]) != Ok(true) {
                    ok[0] = false;
                    ok[1] = false;
                }
                let e = est.step(&sample(t, row, ok));
                time[i] = t as i64;
                for (arr, val) in [
                    (&mut id, e.id),
                    (&mut grf, e.grf),
                    (&mut obs, e.obs),
                    (&mut dist, e.disturbance),
                ] {
                    arr[[i, 0]] = val.x;
                    arr[[i, 1]] = val.y;
                }
                flags[[i, 0]] = e.id_valid;
                flags[[i, 1]] = e.grf_valid;
                flags[[i, 2]] = e.obs_valid;
                if full {
                    innov[[i, 0]] = e.innovation.x;
                    innov[[i, 1]] = e.innovation.y;
                    updated[i] = e.obs_updated;
                    for (j, s) in est.state().iter().enumerate() {
                        state[[i, j]] = *s;
                    }
                    for c in 0..2 {
                        for k in 0..3 {
                            svf[[i, c, k]] = e.svf[c][k];
                        }
                    }
                }
            }
            Ok(())
        });
        if let Err(r) = checked {
            return Err(refusal_error(py, &r, continued, limit, weight));
        }
        // An empty batch returns empty arrays and leaves the state as it was.
        if n > 0 {
            self.grid = Some((origin, k0 + n as u64));
            self.steps += n as u64;
            if let Some(t) = &time_s {
                self.last_time_s = t.as_array().iter().last().copied().or(self.last_time_s);
            }
            // step()'s windows start after the batch (whose windows were its own).
            self.quiet = QuietWindows::new(self.cfg.dt, weight);
        }
        let d = PyDict::new(py);
        d.set_item("time_us", PyArray1::from_owned_array(py, time))?;
        d.set_item("id", PyArray2::from_owned_array(py, id))?;
        d.set_item("grf", PyArray2::from_owned_array(py, grf))?;
        d.set_item("obs", PyArray2::from_owned_array(py, obs))?;
        d.set_item("disturbance", PyArray2::from_owned_array(py, dist))?;
        d.set_item("valid", PyArray2::from_owned_array(py, flags))?;
        if full {
            d.set_item("innovation", PyArray2::from_owned_array(py, innov))?;
            d.set_item("obs_updated", PyArray1::from_owned_array(py, updated))?;
            d.set_item("state", PyArray2::from_owned_array(py, state))?;
            d.set_item("svf", PyArray3::from_owned_array(py, svf))?;
        }
        Ok(d)
    }

    /// EKF state `[phi1, phi2, w1, w2, z1, z2]` (rad, rad/s, N m).
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.state().as_slice())
    }

    /// EKF covariance (6, 6).
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let p = self.inner.covariance();
        let a = Array2::from_shape_fn((6, 6), |(r, c)| p[(r, c)]);
        PyArray2::from_owned_array(py, a)
    }

    /// Seated pose `(phi1_0, phi2_0)` (rad) the seat model is built from.
    fn seat_angles(&self) -> (f64, f64) {
        let a = self.inner.seat_angles();
        (a.x, a.y)
    }
}
