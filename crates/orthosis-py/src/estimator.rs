//! `EstimatorConfig`, `Estimates` and the `Estimator` bundle, single step and batch.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray3, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::{Estimates, Estimator, EstimatorConfig, InputValidity, Sample};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyDictMethods};

use crate::error::{py_err, ParameterError, SampleTimeError, ShapeError};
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
        let e = self.inner.try_step(&s).map_err(py_err)?;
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
    /// innovation (N, 2) (rad), obs_updated (N,), state (N, 6), svf (N, 2, 3); with
    /// `full=False` only time_us, id, grf, obs, disturbance and valid (less to allocate and fill).
    /// The GIL is released while the samples are stepped.
    #[pyo3(signature = (samples, valid=None, t0_us=None, full=true))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        samples: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
        valid: Option<PyArrayLikeDyn<'py, bool, AllowTypeChange>>,
        t0_us: Option<i64>,
        full: bool,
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
        let dt_us = self.cfg.dt * 1e6;
        let (origin, k0) = match (t0_us, self.grid, self.inner.previous_time_us()) {
            (Some(t), _, previous) => {
                let t = u64::try_from(t).map_err(|_| {
                    ParameterError::new_err(format!("`t0_us` must be a time >= 0 us, got {t}"))
                })?;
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
            (None, None, None) => (0, 0),
        };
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
        // The loop is pure Rust over borrowed views and owned outputs: other Python threads (the
        // reader and writer of the neighbouring blocks) run meanwhile.
        py.detach(|| {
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
        });
        self.grid = Some((origin, k0 + n as u64));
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
