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
pub struct PyGrf(pub GrfEstimator);

#[pymethods]
impl PyGrf {
    #[new]
    #[pyo3(signature = (body, foot=None, shear=true, inertia=false))]
    fn new(body: &PyBodyParams, foot: Option<&PyFootParams>, shear: bool, inertia: bool) -> Self {
        let foot = foot.map_or(orthosis_estimator::FootParams::DEFAULT, |f| f.0);
        Self(GrfEstimator::new(&body.0, foot, shear, inertia))
    }

    /// `J1 - m1 l1^2 / 2` (kg m^2), the coefficient of phi1'' in (27).
    #[getter]
    fn inertia_coefficient(&self) -> f64 {
        self.0.inertia_coefficient()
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
        let u = self.0.torques(
            &f,
            finite("ankle_angle", ankle_angle)?,
            finite("ankle_acceleration", ankle_acceleration)?,
        );
        Ok((u.x, u.y))
    }
}
