//! Core errors -> the exception tree of `orthosis.errors`, by type: each class is imported once
//! (`pyo3::import_exception!`; the classes are defined in Python so that each can derive from both
//! `OrthosisError` and the fitting builtin), and each core error type has one conversion,
//! [`IntoPyErr`]. [`check`] runs when `_core` is imported, so a misspelt class name fails the
//! import instead of turning into another exception later.

use orthosis_estimator::settings::LabelError;
use orthosis_estimator::{ParamError, StepError};
use pyo3::prelude::*;

macro_rules! imported {
    ($($name:ident),+ $(,)?) => {
        $( pyo3::import_exception!(orthosis.errors, $name); )+

        /// Imports every exception class the binding raises (at module import).
        pub fn check(py: Python<'_>) -> PyResult<()> {
            let module = py.import("orthosis.errors")?;
            $( module.getattr(stringify!($name))?; )+
            Ok(())
        }
    };
}

imported!(
    ParameterError,
    ShapeError,
    NumericalError,
    ConfigError,
    FrameError,
    SampleTimeError,
    PlausibilityError,
);

/// The one conversion of a core error type into its Python exception.
pub trait IntoPyErr {
    /// The exception.
    fn into_py_err(self) -> PyErr;
}

/// A number outside its range: `ParameterError`.
impl IntoPyErr for ParamError {
    fn into_py_err(self) -> PyErr {
        ParameterError::new_err(self.to_string())
    }
}

/// An unknown option label: `ConfigError`.
impl IntoPyErr for LabelError<'_> {
    fn into_py_err(self) -> PyErr {
        ConfigError::new_err(self.to_string())
    }
}

/// A sample time the estimator refuses: `SampleTimeError`.
impl IntoPyErr for StepError {
    fn into_py_err(self) -> PyErr {
        SampleTimeError::new_err(self.to_string())
    }
}

/// `e.into_py_err()`, for `map_err`.
pub fn py_err<E: IntoPyErr>(e: E) -> PyErr {
    e.into_py_err()
}

/// An exception of `orthosis.errors` by class name: only for the wire module's `FrameError`
/// (crates/orthosis-py/src/wire.rs, which is being regenerated on its own branch; new code uses
/// the imported types above). A name that is not one of them is a `RuntimeError` saying so.
pub fn error(_py: Python<'_>, kind: &str, msg: impl Into<String>) -> PyErr {
    let msg = msg.into();
    match kind {
        "FrameError" => FrameError::new_err(msg),
        "ParameterError" => ParameterError::new_err(msg),
        "ShapeError" => ShapeError::new_err(msg),
        "NumericalError" => NumericalError::new_err(msg),
        "ConfigError" => ConfigError::new_err(msg),
        "SampleTimeError" => SampleTimeError::new_err(msg),
        "PlausibilityError" => PlausibilityError::new_err(msg),
        other => pyo3::exceptions::PyRuntimeError::new_err(format!(
            "internal: no exception class `{other}` in orthosis.errors ({msg})"
        )),
    }
}
