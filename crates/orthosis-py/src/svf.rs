//! `Svf`: one channel of the state-variable filter, batch over a 1-D signal.

use numpy::{AllowTypeChange, PyArray2, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::Svf;
use pyo3::prelude::*;

use crate::error::{py_err, ShapeError};

/// Third-order Butterworth state-variable filter with exact first-order-hold discretization.
///
/// Parameters
/// ----------
/// cutoff_hz : float
///     Cut-off frequency (Hz), default 40.
/// dt : float
///     Sample period (s), default 0.001.
#[pyclass(name = "Svf", module = "orthosis._core", frozen, skip_from_py_object)]
pub struct PySvf(pub Svf);

#[pymethods]
impl PySvf {
    #[new]
    #[pyo3(signature = (cutoff_hz=40.0, dt=0.001))]
    fn new(cutoff_hz: f64, dt: f64) -> PyResult<Self> {
        Svf::new(cutoff_hz, dt).map(Self).map_err(py_err)
    }

    /// `Svf(cutoff_hz=..., dt=...)`, with the settling window it gives (samples).
    fn __repr__(&self) -> String {
        format!(
            "Svf(cutoff_hz={:?}, dt={:?}, settle_samples={})",
            self.0.cutoff_hz(),
            self.0.dt(),
            self.0.settle_samples()
        )
    }

    /// Filters the 1-D signal `x` from rest at its first sample; returns (N, 3): the filtered
    /// signal and its first and second derivatives (units of x per s, per s^2).
    fn run<'py>(
        &self,
        py: Python<'py>,
        x: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if x.ndim() != 1 {
            return Err(ShapeError::new_err(format!(
                "`x` must be 1-D, got shape {:?}",
                x.shape()
            )));
        }
        let v = x.as_array();
        let mut f = self.0;
        f.reset();
        let mut out = numpy::ndarray::Array2::<f64>::zeros((v.len(), 3));
        for (i, xi) in v.iter().enumerate() {
            let y = f.update(*xi);
            out[[i, 0]] = y.x;
            out[[i, 1]] = y.y;
            out[[i, 2]] = y.z;
        }
        Ok(PyArray2::from_owned_array(py, out))
    }
}
