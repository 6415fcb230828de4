//! `Grf`: the GRF estimator of the core on its own, eqs. (21)-(27).

use orthosis_estimator::grf::{GrfEstimator, InsoleForces};
use pyo3::prelude::*;

use crate::convert::finite;
use crate::params::{PyBodyParams, PyFootParams};

/// The GRF estimator alone: ankle torque (26) and knee torque (27) from the insole readings and
/// the ankle angle.
///
/// Parameters
/// ----------
/// body : BodyParams
///     The shank's mass, length and inertia (m1, l1, j1) and g are used.
/// foot : FootParams, optional
///     Foot and insole geometry (default DESIGN.md section 6).
/// shear : bool
///     Use the shear readings (default True).
/// inertia : bool
///     Keep the phi1'' term of (27) with the corrected coefficient J1 - m1 l1^2 / 2 (default False).
#[pyclass(name = "Grf", module = "orthosis._core", frozen, skip_from_py_object)]
pub struct PyGrf {
    inner: GrfEstimator,
    /// The shank values of `body` the estimator uses (for the repr): m1, l1, g.
    shank: (f64, f64, f64),
    shear: bool,
}

#[pymethods]
impl PyGrf {
    #[new]
    #[pyo3(signature = (body, foot=None, shear=true, inertia=false))]
    fn new(body: &PyBodyParams, foot: Option<&PyFootParams>, shear: bool, inertia: bool) -> Self {
        let foot = foot.map_or(orthosis_estimator::FootParams::DEFAULT, |f| f.0);
        let b = body.0.values();
        Self {
            inner: GrfEstimator::new(&body.0, foot, shear, inertia),
            shank: (b.m1, b.l1, b.g),
            shear,
        }
    }

    /// `Grf(m1=..., l1=..., g=..., shear=..., inertia=..., inertia_coefficient=..., foot=...)`:
    /// the shank values of `body` it uses, its flags and its foot geometry.
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let (m1, l1, g) = self.shank;
        let py_bool = |b: bool| if b { "True" } else { "False" };
        let foot = crate::settings::repr::<PyFootParams>(py, *self.inner.foot())?;
        Ok(format!(
            "Grf(m1={m1:?}, l1={l1:?}, g={g:?}, shear={}, inertia={}, \
             inertia_coefficient={:?}, foot={foot})",
            py_bool(self.shear),
            py_bool(self.inner.uses_inertia()),
            self.inner.inertia_coefficient()
        ))
    }

    /// `J1 - m1 l1^2 / 2` (kg m^2), the coefficient of phi1'' in (27).
    #[getter]
    fn inertia_coefficient(&self) -> f64 {
        self.inner.inertia_coefficient()
    }

    /// `(M_A, M_K)` (N m) from the toe/heel normal and shear forces (N), the ankle angle phi1
    /// (rad) and, for the inertia term, the ankle's angular acceleration phi1'' (rad/s^2).
    #[pyo3(signature = (toe_normal, heel_normal, toe_shear, heel_shear, ankle_angle, ankle_acceleration=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn torques(
        &self,
        toe_normal: f64,
        heel_normal: f64,
        toe_shear: f64,
        heel_shear: f64,
        ankle_angle: f64,
        ankle_acceleration: f64,
    ) -> PyResult<(f64, f64)> {
        let f = InsoleForces {
            toe_normal_n: finite("toe_normal", toe_normal)?,
            heel_normal_n: finite("heel_normal", heel_normal)?,
            toe_shear_n: finite("toe_shear", toe_shear)?,
            heel_shear_n: finite("heel_shear", heel_shear)?,
        };
        let u = self.inner.torques(
            &f,
            finite("ankle_angle", ankle_angle)?,
            finite("ankle_acceleration", ankle_acceleration)?,
        );
        Ok((u.x, u.y))
    }
}
