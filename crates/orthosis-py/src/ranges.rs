//! The core's physical ranges of the inputs (`orthosis_estimator::ranges`): the table
//! `INPUT_RANGES` and the quiet-load check that `orthosis.io.checks` calls on a recording's blocks
//! (the same check `Estimator.run` makes on its batch).

use numpy::ndarray::{ArrayView2, Ix2};
use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::ranges::{self as r, QuietLoad, QuietWindows};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::error::{ParameterError, ShapeError};

/// Row `i` of an `(N, 6)` sample array and of its `(N, 3)` validity (all valid without one); the
/// caller has checked the shapes.
pub(crate) fn row_of(
    x: &ArrayView2<'_, f64>,
    v: Option<&ArrayView2<'_, bool>>,
    i: usize,
) -> ([f64; 6], [bool; 3]) {
    let row = [
        x[[i, 0]],
        x[[i, 1]],
        x[[i, 2]],
        x[[i, 3]],
        x[[i, 4]],
        x[[i, 5]],
    ];
    let ok = match v {
        Some(v) => [v[[i, 0]], v[[i, 1]], v[[i, 2]]],
        None => [true; 3],
    };
    (row, ok)
}

/// A quiet window's verdict: `(posture, first_row, last_row, load_n, fraction, low)`.
type QuietVerdict = (&'static str, usize, usize, f64, f64, bool);

/// `INPUT_RANGES`: every number of the checks by name (rad, N, s, leg weights; pairs are ranges).
pub fn table(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let pair = |x: r::Range| (x.lo, x.hi);
    d.set_item("ankle_angle_rad", pair(r::ANKLE_ANGLE_RAD))?;
    d.set_item("knee_flexion_rad", pair(r::KNEE_FLEXION_RAD))?;
    d.set_item("degrees_above_rad", r::DEGREES_ABOVE_RAD)?;
    d.set_item("force_limit_min_n", r::FORCE_LIMIT_MIN_N)?;
    d.set_item("force_limit_leg_weights", r::FORCE_LIMIT_LEG_WEIGHTS)?;
    d.set_item("jitter_fraction", r::TIME_JITTER_FRACTION)?;
    d.set_item("max_joint_speed_rad_s", r::MAX_JOINT_SPEED_RAD_S)?;
    d.set_item("jump_margin_rad", r::JUMP_MARGIN_RAD)?;
    d.set_item("quiet_window_s", r::QUIET_WINDOW_S)?;
    d.set_item("steady_rad", r::STEADY_RAD)?;
    d.set_item("standing_knee_rad", r::STANDING_KNEE_RAD)?;
    d.set_item("standing_ankle_rad", pair(r::STANDING_ANKLE_RAD))?;
    d.set_item(
        "standing_load_leg_weights",
        pair(r::STANDING_LOAD_LEG_WEIGHTS),
    )?;
    d.set_item("sitting_knee_rad", pair(r::SITTING_KNEE_RAD))?;
    d.set_item("sitting_ankle_rad", pair(r::SITTING_ANKLE_RAD))?;
    d.set_item(
        "sitting_load_min_leg_weights",
        r::SITTING_LOAD_MIN_LEG_WEIGHTS,
    )?;
    Ok(d)
}

/// The first implausible quiet window of `samples`, windows from row 0.
pub fn first_quiet_load(
    rows: impl Iterator<Item = ([f64; 6], [bool; 3])>,
    dt_s: f64,
    leg_weight_n: f64,
) -> Option<QuietLoad> {
    let mut q = QuietWindows::new(dt_s, leg_weight_n);
    rows.into_iter().find_map(|(row, ok)| q.push(&row, ok))
}

/// The quiet-load check of `orthosis_estimator::ranges` over `samples` (N, 6) with `valid`
/// (N, 3), in windows of ``INPUT_RANGES["quiet_window_s"]`` from row 0 (at least 10 samples).
///
/// Returns None, or ``(posture, first_row, last_row, load_n, fraction, low)`` of the first quiet
/// window (standing or sitting still, every input valid, both angles steady) whose insole load is
/// implausible: ``fraction`` is ``load_n`` in leg weights (``leg_weight_n``, N), ``low`` True when
/// below the posture's bound (forces in kg).
#[pyfunction]
#[pyo3(signature = (samples, valid, dt_s, leg_weight_n))]
pub fn quiet_load_check<'py>(
    samples: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    valid: PyArrayLikeDyn<'py, bool, AllowTypeChange>,
    dt_s: f64,
    leg_weight_n: f64,
) -> PyResult<Option<QuietVerdict>> {
    if !(dt_s.is_finite() && dt_s > 0.0 && leg_weight_n.is_finite() && leg_weight_n > 0.0) {
        return Err(ParameterError::new_err(format!(
            "`dt_s` and `leg_weight_n` must be finite and > 0, got {dt_s} and {leg_weight_n}"
        )));
    }
    let n = samples.shape().first().copied().unwrap_or(0);
    if samples.shape() != [n, 6] || valid.shape() != [n, 3] {
        return Err(ShapeError::new_err(format!(
            "`samples` must have shape (N, 6) and `valid` (N, 3), got {:?} and {:?}",
            samples.shape(),
            valid.shape()
        )));
    }
    let x = samples
        .as_array()
        .into_dimensionality::<Ix2>()
        .map_err(|e| ShapeError::new_err(e.to_string()))?;
    let v = valid
        .as_array()
        .into_dimensionality::<Ix2>()
        .map_err(|e| ShapeError::new_err(e.to_string()))?;
    let rows = (0..n).map(|i| row_of(&x, Some(&v), i));
    Ok(first_quiet_load(rows, dt_s, leg_weight_n).map(|q| {
        (
            q.posture.label(),
            q.first,
            q.last,
            q.load_n,
            q.fraction,
            q.low,
        )
    }))
}
