//! `EstimatorConfig`, `Estimates` and the `Estimator` bundle, single step and batch.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray3, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::observer::ObserverConfig;
use orthosis_estimator::{
    Estimates, Estimator, EstimatorConfig, InputValidity, Sample, SeatKind, StepError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyDictMethods};

use crate::convert::repr_from_dict;
use crate::error::{error, param_error, shape_error};
use crate::model::{seat_kind, seat_name};
use crate::params::{PyBodyParams, PyFootParams};

/// Configuration of the estimator bundle (ID, GRF, OBS).
///
/// Parameters
/// ----------
/// body : BodyParams, optional
///     The estimators' own model (default Table 1 "Ref."); its phi1_0, phi2_0 build the seat.
/// foot : FootParams, optional
///     Foot and insole geometry (default DESIGN.md section 6).
/// seat : {"balanced", "literal", "none", "fitted"}
///     Form of eq. (19); "fitted" takes the coefficients from `seat_law`.
/// seat_law : tuple of float, optional
///     (c_v, c_h, h_SO) in (N/m^2, N/m^2, m), with seat="fitted" only.
/// seat_clearance : float
///     h_SO - z3,0 (m).
/// cutoff_hz : float
///     SVF cut-off (Hz), default 40.
/// dt : float
///     Fixed step (s), default 0.001.
/// process_noise : array_like, shape (6,), optional
///     EKF continuous process-noise density Q (diagonal), default (1, 1, 1, 1, 1e13, 1e13).
/// measurement_noise : array_like, shape (2,), optional
///     EKF continuous measurement-noise density S (diagonal, rad^2 s), default (1e2, 1e2).
/// grf_shear : bool
///     GRF uses the shear readings (default True).
/// grf_inertia : bool
///     GRF keeps the phi1'' term of eq. (27) with the SVF acceleration (default False).
/// model_shear : bool
///     Without measured shear (grf_shear False) the GRF input takes the model's shear (default
///     False).
/// model_shear_cutoff_hz : float
///     Cut-off of the model shear's own SVF pair (Hz), default 15.
/// seat_calibration : bool
///     Build the seat from the seated pose measured at start-up (default False).
/// calibration_samples : int
///     Samples averaged for the seat calibration (default 50).
#[pyclass(
    name = "EstimatorConfig",
    module = "orthosis._core",
    frozen,
    skip_from_py_object
)]
#[derive(Clone)]
pub struct PyEstimatorConfig(pub EstimatorConfig);

fn fixed<const N: usize>(
    py: Python<'_>,
    name: &str,
    a: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
    default: [f64; N],
) -> PyResult<[f64; N]> {
    let Some(a) = a else {
        return Ok(default);
    };
    if a.shape() != [N] {
        return Err(shape_error(
            py,
            format!("`{name}` must have shape ({N},), got {:?}", a.shape()),
        ));
    }
    let mut out = [0.0; N];
    for (o, v) in out.iter_mut().zip(a.as_array().iter()) {
        *o = *v;
    }
    Ok(out)
}

#[pymethods]
impl PyEstimatorConfig {
    #[new]
    #[pyo3(signature = (body=None, foot=None, seat="balanced", seat_clearance=0.08, cutoff_hz=40.0, dt=0.001, process_noise=None, measurement_noise=None, grf_shear=true, grf_inertia=false, seat_calibration=false, calibration_samples=50, seat_law=None, model_shear=false, model_shear_cutoff_hz=15.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        body: Option<&PyBodyParams>,
        foot: Option<&PyFootParams>,
        seat: &str,
        seat_clearance: f64,
        cutoff_hz: f64,
        dt: f64,
        process_noise: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
        measurement_noise: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
        grf_shear: bool,
        grf_inertia: bool,
        seat_calibration: bool,
        calibration_samples: i64,
        seat_law: Option<(f64, f64, f64)>,
        model_shear: bool,
        model_shear_cutoff_hz: f64,
    ) -> PyResult<Self> {
        let d = EstimatorConfig::default();
        let cfg = EstimatorConfig {
            body: body.map_or(d.body, |b| b.0),
            foot: foot.map_or(d.foot, |f| f.0),
            seat: seat_kind(py, seat)?,
            seat_law: seat_law.map_or([0.0; 3], |(c_v, c_h, h_so)| [c_v, c_h, h_so]),
            seat_clearance_m: seat_clearance,
            cutoff_hz,
            dt,
            observer: ObserverConfig {
                process_noise: fixed(
                    py,
                    "process_noise",
                    process_noise,
                    ObserverConfig::PAPER_PROCESS_NOISE,
                )?,
                measurement_noise: fixed(
                    py,
                    "measurement_noise",
                    measurement_noise,
                    ObserverConfig::PAPER_MEASUREMENT_NOISE,
                )?,
            },
            grf_shear,
            grf_inertia,
            model_shear,
            model_shear_cutoff_hz,
            seat_calibration,
            calibration_samples: u32::try_from(calibration_samples).map_err(|_| {
                crate::error::error(
                    py,
                    "ParameterError",
                    format!("parameter `calibration_samples` must be between 0 and {}, got {calibration_samples}", u32::MAX),
                )
            })?,
        };
        // Validate everything now (the estimator's constructor is the one validator).
        Estimator::new(cfg).map_err(|e| param_error(py, e))?;
        Ok(Self(cfg))
    }

    /// The estimators' body parameters.
    #[getter]
    fn body(&self) -> PyBodyParams {
        PyBodyParams(self.0.body)
    }
    /// Foot and insole geometry.
    #[getter]
    fn foot(&self) -> PyFootParams {
        PyFootParams(self.0.foot)
    }
    /// Seat form of eq. (19).
    #[getter]
    fn seat(&self) -> &'static str {
        seat_name(self.0.seat)
    }
    /// h_SO - z3,0 (m).
    #[getter]
    fn seat_clearance(&self) -> f64 {
        self.0.seat_clearance_m
    }
    /// SVF cut-off (Hz).
    #[getter]
    fn cutoff_hz(&self) -> f64 {
        self.0.cutoff_hz
    }
    /// Fixed step (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.0.dt
    }
    /// EKF process-noise density Q, diagonal (6,).
    #[getter]
    fn process_noise<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.0.observer.process_noise)
    }
    /// EKF measurement-noise density S, diagonal (2,) (rad^2 s).
    #[getter]
    fn measurement_noise<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.0.observer.measurement_noise)
    }
    /// GRF uses the shear readings.
    #[getter]
    fn grf_shear(&self) -> bool {
        self.0.grf_shear
    }
    /// GRF keeps the phi1'' term of eq. (27).
    #[getter]
    fn grf_inertia(&self) -> bool {
        self.0.grf_inertia
    }
    /// The fitted seat's `(c_v, c_h, h_SO)` (N/m^2, N/m^2, m), None unless seat is "fitted".
    #[getter]
    fn seat_law(&self) -> Option<(f64, f64, f64)> {
        let [c_v, c_h, h_so] = self.0.seat_law;
        (self.0.seat == SeatKind::Fitted).then_some((c_v, c_h, h_so))
    }
    /// Without measured shear, the GRF input takes the model's shear.
    #[getter]
    fn model_shear(&self) -> bool {
        self.0.model_shear
    }
    /// Cut-off of the model shear's SVF pair (Hz).
    #[getter]
    fn model_shear_cutoff_hz(&self) -> f64 {
        self.0.model_shear_cutoff_hz
    }
    /// Seat built from the seated pose measured at start-up.
    #[getter]
    fn seat_calibration(&self) -> bool {
        self.0.seat_calibration
    }
    /// Samples averaged by the seat calibration.
    #[getter]
    fn calibration_samples(&self) -> u32 {
        self.0.calibration_samples
    }

    /// Every setting as plain Python values (for sidecars and JSON).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item(
            "body",
            PyBodyParams(self.0.body)
                .into_pyobject(py)?
                .call_method0("to_dict")?,
        )?;
        d.set_item(
            "foot",
            PyFootParams(self.0.foot)
                .into_pyobject(py)?
                .call_method0("to_dict")?,
        )?;
        d.set_item("seat", seat_name(self.0.seat))?;
        d.set_item("seat_clearance", self.0.seat_clearance_m)?;
        d.set_item("cutoff_hz", self.0.cutoff_hz)?;
        d.set_item("dt", self.0.dt)?;
        d.set_item("process_noise", self.0.observer.process_noise.to_vec())?;
        d.set_item(
            "measurement_noise",
            self.0.observer.measurement_noise.to_vec(),
        )?;
        d.set_item("grf_shear", self.0.grf_shear)?;
        d.set_item("grf_inertia", self.0.grf_inertia)?;
        d.set_item("seat_calibration", self.0.seat_calibration)?;
        d.set_item("calibration_samples", self.0.calibration_samples)?;
        d.set_item("seat_law", self.seat_law())?;
        d.set_item("model_shear", self.0.model_shear)?;
        d.set_item("model_shear_cutoff_hz", self.0.model_shear_cutoff_hz)?;
        Ok(d)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let body = PyBodyParams(self.0.body)
            .into_pyobject(py)?
            .repr()?
            .to_string();
        let foot = PyFootParams(self.0.foot)
            .into_pyobject(py)?
            .repr()?
            .to_string();
        repr_from_dict(
            "EstimatorConfig",
            &self.to_dict(py)?,
            &[("body", body), ("foot", foot)],
        )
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
}

/// `SampleTimeError` from the core's refusal of a sample time.
fn time_error(py: Python<'_>, e: StepError) -> PyErr {
    error(py, "SampleTimeError", e.to_string())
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
    fn new(py: Python<'_>, config: Option<&PyEstimatorConfig>) -> PyResult<Self> {
        let cfg = config.map_or_else(EstimatorConfig::default, |c| c.0);
        let inner = Estimator::new(cfg).map_err(|e| param_error(py, e))?;
        Ok(Self {
            inner: Box::new(inner),
            cfg,
            grid: None,
        })
    }

    /// The configuration.
    #[getter]
    fn config(&self) -> PyEstimatorConfig {
        PyEstimatorConfig(self.cfg)
    }

    /// Back to the state before the first sample (the next `run()` starts its time at `t0_us`).
    fn reset(&mut self) {
        self.inner.reset();
        self.grid = None;
    }

    /// Time of the last sample stepped (us), or None before the first and after `reset()`.
    #[getter]
    fn last_time_us(&self) -> Option<u64> {
        self.inner.previous_time_us()
    }

    /// One cycle: angles (rad), insole forces (N), validity flags; returns `Estimates`.
    /// `time_us` must follow the previous sample's by `dt` +- 50 % (`SampleTimeError` otherwise:
    /// a lost sample is stepped with its flags False, a new recording starts after `reset()`).
    #[pyo3(signature = (time_us, ankle_angle, knee_flexion, toe_normal, heel_normal, toe_shear, heel_shear, ankle_valid=true, knee_valid=true, insole_valid=true))]
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        py: Python<'_>,
        time_us: u64,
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
        let s = sample(
            time_us,
            [
                ankle_angle,
                knee_flexion,
                toe_normal,
                heel_normal,
                toe_shear,
                heel_shear,
            ],
            [ankle_valid, knee_valid, insole_valid],
        );
        let e = self.inner.try_step(&s).map_err(|e| time_error(py, e))?;
        self.grid = None;
        Ok(PyEstimates(e))
    }

    /// Batch over `samples` (N, 6) = [ankle_angle, knee_flexion, toe_normal, heel_normal,
    /// toe_shear, heel_shear] with optional `valid` (N, 3) bool [ankle, knee, insole]; row n is
    /// at `t0_us + round(n * dt)` us (dt from the config, any positive rate). Continues from the
    /// current state: without `t0_us` the time continues the previous call's (0 on a fresh or
    /// reset estimator); a `t0_us` that does not follow the previous sample by dt raises
    /// `SampleTimeError` (call `reset()` first to start a new recording).
    /// Returns a dict of arrays: time_us, id, grf, obs, disturbance (N, 2), valid (N, 3),
    /// innovation (N, 2) (rad), obs_updated (N,), state (N, 6), svf (N, 2, 3).
    #[pyo3(signature = (samples, valid=None, t0_us=None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        samples: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
        valid: Option<PyArrayLikeDyn<'py, bool, AllowTypeChange>>,
        t0_us: Option<i64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let shape = samples.shape().to_vec();
        if shape.len() != 2 || shape[1] != 6 {
            return Err(shape_error(
                py,
                format!("`samples` must have shape (N, 6), got {shape:?}"),
            ));
        }
        let n = shape[0];
        let x = samples
            .as_array()
            .into_dimensionality::<numpy::ndarray::Ix2>()
            .map_err(|e| shape_error(py, e.to_string()))?;
        let v = match &valid {
            Some(v) => {
                if v.shape() != [n, 3] {
                    return Err(shape_error(
                        py,
                        format!("`valid` must have shape ({n}, 3), got {:?}", v.shape()),
                    ));
                }
                Some(
                    v.as_array()
                        .into_dimensionality::<numpy::ndarray::Ix2>()
                        .map_err(|e| shape_error(py, e.to_string()))?,
                )
            }
            None => None,
        };
        let dt_us = self.cfg.dt * 1e6;
        let (origin, k0) = match (t0_us, self.grid, self.inner.previous_time_us()) {
            (Some(t), _, previous) => {
                let t = u64::try_from(t).map_err(|_| {
                    error(
                        py,
                        "ParameterError",
                        format!("`t0_us` must be a time >= 0 us, got {t}"),
                    )
                })?;
                if let Some(previous) = previous {
                    self.inner.check_time(t).map_err(|e| {
                        error(
                            py,
                            "SampleTimeError",
                            format!(
                                "run(t0_us={t}) does not continue the previous samples (the \
                                 last at {previous} us): {e}; omit t0_us to continue"
                            ),
                        )
                    })?;
                }
                (t, 0)
            }
            (None, Some(grid), _) => grid,
            (None, None, Some(previous)) => (grid_time(previous, 1, dt_us), 0),
            (None, None, None) => (0, 0),
        };
        let mut time = Array1::<i64>::zeros(n);
        let mut id = Array2::<f64>::zeros((n, 2));
        let mut grf = Array2::<f64>::zeros((n, 2));
        let mut obs = Array2::<f64>::zeros((n, 2));
        let mut dist = Array2::<f64>::zeros((n, 2));
        let mut innov = Array2::<f64>::zeros((n, 2));
        let mut flags = Array2::<bool>::from_elem((n, 3), false);
        let mut updated = Array1::<bool>::from_elem(n, false);
        let mut state = Array2::<f64>::zeros((n, 6));
        let mut svf = Array3::<f64>::zeros((n, 2, 3));
        let est = &mut self.inner;
        for i in 0..n {
            let row = [
                x[[i, 0]],
                x[[i, 1]],
                x[[i, 2]],
                x[[i, 3]],
                x[[i, 4]],
                x[[i, 5]],
            ];
            let ok = match &v {
                Some(v) => [v[[i, 0]], v[[i, 1]], v[[i, 2]]],
                None => [true; 3],
            };
            let t = grid_time(origin, k0 + i as u64, dt_us);
            let e = est.step(&sample(t, row, ok));
            time[i] = t as i64;
            for (arr, val) in [
                (&mut id, e.id),
                (&mut grf, e.grf),
                (&mut obs, e.obs),
                (&mut dist, e.disturbance),
                (&mut innov, e.innovation),
            ] {
                arr[[i, 0]] = val.x;
                arr[[i, 1]] = val.y;
            }
            flags[[i, 0]] = e.id_valid;
            flags[[i, 1]] = e.grf_valid;
            flags[[i, 2]] = e.obs_valid;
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
        self.grid = Some((origin, k0 + n as u64));
        let d = PyDict::new(py);
        d.set_item("time_us", PyArray1::from_owned_array(py, time))?;
        d.set_item("id", PyArray2::from_owned_array(py, id))?;
        d.set_item("grf", PyArray2::from_owned_array(py, grf))?;
        d.set_item("obs", PyArray2::from_owned_array(py, obs))?;
        d.set_item("disturbance", PyArray2::from_owned_array(py, dist))?;
        d.set_item("innovation", PyArray2::from_owned_array(py, innov))?;
        d.set_item("valid", PyArray2::from_owned_array(py, flags))?;
        d.set_item("obs_updated", PyArray1::from_owned_array(py, updated))?;
        d.set_item("state", PyArray2::from_owned_array(py, state))?;
        d.set_item("svf", PyArray3::from_owned_array(py, svf))?;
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
