//! numpy/array-like argument conversion with shape checks that raise `ShapeError`.

use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::Vector2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyDictMethods};

use crate::error::{error, shape_error};

/// A length-2 float vector from any array-like; finite entries required.
pub fn vec2(
    py: Python<'_>,
    name: &str,
    a: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
) -> PyResult<Vector2> {
    let shape = a.shape();
    if shape != [2] {
        return Err(shape_error(
            py,
            format!("`{name}` must have shape (2,), got {shape:?}"),
        ));
    }
    let v = a.as_array();
    let out = Vector2::new(v[[0]], v[[1]]);
    if !(out.x.is_finite() && out.y.is_finite()) {
        return Err(error(
            py,
            "NumericalError",
            format!("`{name}` must be finite, got {out:?}"),
        ));
    }
    Ok(out)
}

/// A float scalar that must be finite.
pub fn finite(py: Python<'_>, name: &str, x: f64) -> PyResult<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(error(
            py,
            "NumericalError",
            format!("`{name}` must be finite, got {x}"),
        ))
    }
}

/// `Name(key=value, ...)` from a `to_dict()` dict, each value by its Python repr; the entries
/// named in `objects` are shown by the given text instead (a nested config's own repr).
pub fn repr_from_dict(
    name: &str,
    d: &Bound<'_, PyDict>,
    objects: &[(&str, String)],
) -> PyResult<String> {
    let mut parts = Vec::with_capacity(d.len());
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        let text = match objects.iter().find(|(n, _)| *n == key) {
            Some((_, r)) => r.clone(),
            None => v.repr()?.to_string(),
        };
        parts.push(format!("{key}={text}"));
    }
    Ok(format!("{name}({})", parts.join(", ")))
}
