//! numpy/array-like argument conversion with shape checks that raise `ShapeError`.

use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::Vector2;
use pyo3::prelude::*;

use crate::error::{NumericalError, ShapeError};

/// A length-2 float vector from any array-like; finite entries required.
pub fn vec2(name: &str, a: PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Vector2> {
    let shape = a.shape();
    if shape != [2] {
        return Err(ShapeError::new_err(format!(
            "`{name}` must have shape (2,), got {shape:?}"
        )));
    }
    let v = a.as_array();
    let out = Vector2::new(v[[0]], v[[1]]);
    if !(out.x.is_finite() && out.y.is_finite()) {
        return Err(NumericalError::new_err(format!(
            "`{name}` must be finite, got {out:?}"
        )));
    }
    Ok(out)
}

/// A float scalar that must be finite.
pub fn finite(name: &str, x: f64) -> PyResult<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(NumericalError::new_err(format!(
            "`{name}` must be finite, got {x}"
        )))
    }
}
