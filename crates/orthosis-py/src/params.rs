//! `BodyParams` and `FootParams`.

use numpy::{AllowTypeChange, PyArrayLikeDyn};
use orthosis_estimator::grf::GroundReaction;
use orthosis_estimator::{BodyParams, BodyValues, FootParams};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::convert::{finite, vec2};
use crate::error::{NumericalError, ParameterError};
use crate::settings::{self, config_class};

/// `ParameterError` for a change that names no body parameter.
fn unknown_body(key: &str, names: &[&'static str]) -> PyErr {
    ParameterError::new_err(format!(
        "unknown body parameter `{key}`; known: {}",
        names.join(", ")
    ))
}

config_class! {
    /// Body segment parameters (paper Table 1), SI units, angles in rad; validated at
    /// construction.
    ///
    /// The masses, inertias and lengths must be given; the damping, gravity and the seated pose
    /// default to Table 1 "Ref.".
    PyBodyParams(BodyParams) as "BodyParams" {
        core: BodyValues,
        base: BodyParams::REFERENCE,
        values: BodyParams::values,
        wrap: BodyParams::new,
    }

    /// Table 1 "Ref." (100 kg subject).
    #[staticmethod]
    fn reference() -> Self {
        Self(BodyParams::reference())
    }

    /// Table 1 "Mod." (randomly modified by up to +-20 %).
    #[staticmethod]
    fn modified() -> Self {
        Self(BodyParams::modified())
    }

    /// A validated copy with some values changed, e.g. ``p.replace(m1=5.0)``.
    #[pyo3(signature = (**changes))]
    fn replace(&self, py: Python<'_>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let none = PyTuple::empty(py);
        settings::build::<Self>(*self.0.values(), true, &none, changes, unknown_body)
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyBodyParams>()
            .map(|o| o.get().0 == self.0)
            .unwrap_or(false)
    }

    /// Pickles as the class called with the twelve values in order.
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let cls = slf.get_type().into_any();
        let values = settings::dict(slf.py(), *slf.get().0.values())?.values();
        Ok((cls, values.to_tuple()))
    }
}

config_class! {
    /// Foot and insole geometry (DESIGN.md section 6); distances (m) positive toward the toe.
    PyFootParams(FootParams) as "FootParams" {
        core: FootParams,
        base: FootParams::DEFAULT,
        values: settings::same,
        wrap: FootParams::new,
    }

    /// Centre of pressure (m, toward the toe), eq. (23), from the toe and heel normal forces (N).
    fn centre_of_pressure(&self, toe_normal: f64, heel_normal: f64) -> PyResult<f64> {
        self.0
            .centre_of_pressure(
                finite("toe_normal", toe_normal)?,
                finite("heel_normal", heel_normal)?,
            )
            .ok_or_else(|| {
                NumericalError::new_err("centre of pressure undefined: zero total normal force")
            })
    }

    /// Ankle torque (N m), eq. (26), from shear and normal force (N) and the CoP (m).
    #[pyo3(signature = (shear, normal, cop, g=9.81))]
    fn ankle_torque(&self, shear: f64, normal: f64, cop: f64, g: f64) -> f64 {
        self.0.ankle_torque(shear, normal, cop, g)
    }

    /// Ground reaction `(F_x, F_z, s_CoP)` (N, N, m) holding the static foot, from the force of
    /// the foot on the shank `ankle_force` = [F_Ax, F_Az] (N) and the ankle torque (N m):
    /// eqs. (24)-(25) and (26) solved for the CoP.
    #[pyo3(signature = (ankle_force, ankle_torque, g=9.81))]
    fn ground_reaction(
        &self,
        ankle_force: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        ankle_torque: f64,
        g: f64,
    ) -> PyResult<(f64, f64, f64)> {
        let f = vec2("ankle_force", ankle_force)?;
        let r = self
            .0
            .ground_reaction(&f, finite("ankle_torque", ankle_torque)?, finite("g", g)?)
            .ok_or_else(|| NumericalError::new_err("zero normal force: the CoP is undefined"))?;
        Ok((r.shear_n, r.normal_n, r.cop_m))
    }

    /// `(toe_normal, heel_normal, toe_shear, heel_shear)` (N) from the ground reaction, eqs.
    /// (22)-(23), shear split in proportion to the normal forces.
    fn split(&self, shear: f64, normal: f64, cop: f64) -> (f64, f64, f64, f64) {
        let s = self.0.split(&GroundReaction {
            shear_n: shear,
            normal_n: normal,
            cop_m: cop,
        });
        (
            s.toe_normal_n,
            s.heel_normal_n,
            s.toe_shear_n,
            s.heel_shear_n,
        )
    }
}
