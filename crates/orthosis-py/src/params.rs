//! `BodyParams` and `FootParams`.

use numpy::{AllowTypeChange, PyArrayLikeDyn};
use orthosis_estimator::grf::GroundReaction;
use orthosis_estimator::{BodyParams, BodyValues, FootParams};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyDictMethods};

use crate::convert::{finite, vec2};
use crate::error::{error, param_error};

/// Body segment parameters (paper Table 1), SI units, angles in rad.
///
/// Parameters
/// ----------
/// m1, m2, m3 : float
///     Shank, thigh and upper-body (point mass at the hip) masses (kg).
/// j1, j2 : float
///     Shank inertia about the ankle, thigh inertia about its centre of mass (kg m^2).
/// l1, l2 : float
///     Shank and thigh lengths (m).
/// d1, d2 : float
///     Ankle and knee damping (N m s/rad), default 0.
/// g : float
///     Gravity (m/s^2), default 9.81.
/// phi1_0, phi2_0 : float
///     Seated shank and thigh angles (rad), default 100 and 5 deg.
#[pyclass(
    name = "BodyParams",
    module = "orthosis._core",
    frozen,
    skip_from_py_object
)]
#[derive(Clone)]
pub struct PyBodyParams(pub BodyParams);

const NAMES: [&str; 12] = [
    "m1", "m2", "m3", "j1", "j2", "l1", "l2", "d1", "d2", "g", "phi1_0", "phi2_0",
];

fn to_array(v: &BodyValues) -> [f64; 12] {
    [
        v.m1, v.m2, v.m3, v.j1, v.j2, v.l1, v.l2, v.d1, v.d2, v.g, v.phi1_0, v.phi2_0,
    ]
}

fn from_array(a: [f64; 12]) -> BodyValues {
    let [m1, m2, m3, j1, j2, l1, l2, d1, d2, g, phi1_0, phi2_0] = a;
    BodyValues {
        m1,
        m2,
        m3,
        j1,
        j2,
        l1,
        l2,
        d1,
        d2,
        g,
        phi1_0,
        phi2_0,
    }
}

#[pymethods]
impl PyBodyParams {
    #[new]
    #[pyo3(signature = (m1, m2, m3, j1, j2, l1, l2, d1=0.0, d2=0.0, g=9.81, phi1_0=BodyParams::REFERENCE.phi1_0, phi2_0=BodyParams::REFERENCE.phi2_0))]
    #[pyo3(
        text_signature = "(m1, m2, m3, j1, j2, l1, l2, d1=0.0, d2=0.0, g=9.81, phi1_0=1.7453292519943295, phi2_0=0.08726646259971647)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        m1: f64,
        m2: f64,
        m3: f64,
        j1: f64,
        j2: f64,
        l1: f64,
        l2: f64,
        d1: f64,
        d2: f64,
        g: f64,
        phi1_0: f64,
        phi2_0: f64,
    ) -> PyResult<Self> {
        let v = from_array([m1, m2, m3, j1, j2, l1, l2, d1, d2, g, phi1_0, phi2_0]);
        BodyParams::new(v).map(Self).map_err(|e| param_error(py, e))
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

    /// Shank mass (kg).
    #[getter]
    fn m1(&self) -> f64 {
        self.0.values().m1
    }
    /// Thigh mass (kg).
    #[getter]
    fn m2(&self) -> f64 {
        self.0.values().m2
    }
    /// Upper-body point mass at the hip (kg).
    #[getter]
    fn m3(&self) -> f64 {
        self.0.values().m3
    }
    /// Shank inertia about the ankle (kg m^2).
    #[getter]
    fn j1(&self) -> f64 {
        self.0.values().j1
    }
    /// Thigh inertia about its centre of mass (kg m^2).
    #[getter]
    fn j2(&self) -> f64 {
        self.0.values().j2
    }
    /// Shank length (m).
    #[getter]
    fn l1(&self) -> f64 {
        self.0.values().l1
    }
    /// Thigh length (m).
    #[getter]
    fn l2(&self) -> f64 {
        self.0.values().l2
    }
    /// Ankle damping (N m s/rad).
    #[getter]
    fn d1(&self) -> f64 {
        self.0.values().d1
    }
    /// Knee damping (N m s/rad).
    #[getter]
    fn d2(&self) -> f64 {
        self.0.values().d2
    }
    /// Gravity (m/s^2).
    #[getter]
    fn g(&self) -> f64 {
        self.0.values().g
    }
    /// Seated shank angle (rad).
    #[getter]
    fn phi1_0(&self) -> f64 {
        self.0.values().phi1_0
    }
    /// Seated thigh angle (rad).
    #[getter]
    fn phi2_0(&self) -> f64 {
        self.0.values().phi2_0
    }

    /// All twelve values by name.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in NAMES.iter().zip(to_array(self.0.values())) {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// A validated copy with some values changed, e.g. ``p.replace(m1=5.0)``.
    #[pyo3(signature = (**changes))]
    fn replace(&self, py: Python<'_>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut a = to_array(self.0.values());
        if let Some(ch) = changes {
            for (k, v) in ch.iter() {
                let key: String = k.extract()?;
                let Some(i) = NAMES.iter().position(|n| *n == key) else {
                    return Err(error(
                        py,
                        "ParameterError",
                        format!(
                            "unknown body parameter `{key}`; known: {}",
                            NAMES.join(", ")
                        ),
                    ));
                };
                a[i] = v.extract()?;
            }
        }
        BodyParams::new(from_array(a))
            .map(Self)
            .map_err(|e| param_error(py, e))
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyBodyParams>()
            .map(|o| o.get().0 == self.0)
            .unwrap_or(false)
    }

    fn __repr__(&self) -> String {
        let parts: Vec<String> = NAMES
            .iter()
            .zip(to_array(self.0.values()))
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        format!("BodyParams({})", parts.join(", "))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Vec<f64>,))> {
        let cls = slf.get_type().into_any();
        Ok((cls, (to_array(slf.get().0.values()).to_vec(),)))
    }
}

/// Foot and insole geometry; distances (m) positive toward the toe.
///
/// Parameters
/// ----------
/// mass : float
///     Foot mass (kg), default 1.45.
/// ankle_height : float
///     Ankle above the sole `h_A` (m), default 0.08.
/// toe, heel : float
///     Toe sensor ahead of / heel sensor behind the ankle, `s_T`, `s_H` (m), default 0.15, 0.05.
/// com : float
///     Foot centre of mass ahead of the ankle `s_CoM` (m), default 0.05.
#[pyclass(
    name = "FootParams",
    module = "orthosis._core",
    frozen,
    skip_from_py_object
)]
#[derive(Clone)]
pub struct PyFootParams(pub FootParams);

#[pymethods]
impl PyFootParams {
    #[new]
    #[pyo3(signature = (mass=1.45, ankle_height=0.08, toe=0.15, heel=0.05, com=0.05))]
    fn new(
        py: Python<'_>,
        mass: f64,
        ankle_height: f64,
        toe: f64,
        heel: f64,
        com: f64,
    ) -> PyResult<Self> {
        FootParams::new(FootParams {
            mass_kg: mass,
            ankle_height_m: ankle_height,
            toe_m: toe,
            heel_m: heel,
            com_m: com,
        })
        .map(Self)
        .map_err(|e| param_error(py, e))
    }
    /// Foot mass (kg).
    #[getter]
    fn mass(&self) -> f64 {
        self.0.mass_kg
    }
    /// Ankle height above the sole h_A (m).
    #[getter]
    fn ankle_height(&self) -> f64 {
        self.0.ankle_height_m
    }
    /// Toe sensor ahead of the ankle s_T (m).
    #[getter]
    fn toe(&self) -> f64 {
        self.0.toe_m
    }
    /// Heel sensor behind the ankle s_H (m).
    #[getter]
    fn heel(&self) -> f64 {
        self.0.heel_m
    }
    /// Foot centre of mass ahead of the ankle s_CoM (m).
    #[getter]
    fn com(&self) -> f64 {
        self.0.com_m
    }

    /// The five values by name.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("mass", self.0.mass_kg)?;
        d.set_item("ankle_height", self.0.ankle_height_m)?;
        d.set_item("toe", self.0.toe_m)?;
        d.set_item("heel", self.0.heel_m)?;
        d.set_item("com", self.0.com_m)?;
        Ok(d)
    }

    /// Centre of pressure (m, toward the toe), eq. (23), from the toe and heel normal forces (N).
    fn centre_of_pressure(
        &self,
        py: Python<'_>,
        toe_normal: f64,
        heel_normal: f64,
    ) -> PyResult<f64> {
        self.0
            .centre_of_pressure(
                finite(py, "toe_normal", toe_normal)?,
                finite(py, "heel_normal", heel_normal)?,
            )
            .ok_or_else(|| {
                error(
                    py,
                    "NumericalError",
                    "centre of pressure undefined: zero total normal force",
                )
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
        py: Python<'_>,
        ankle_force: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        ankle_torque: f64,
        g: f64,
    ) -> PyResult<(f64, f64, f64)> {
        let f = vec2(py, "ankle_force", ankle_force)?;
        let r = self
            .0
            .ground_reaction(
                &f,
                finite(py, "ankle_torque", ankle_torque)?,
                finite(py, "g", g)?,
            )
            .ok_or_else(|| {
                error(
                    py,
                    "NumericalError",
                    "zero normal force: the CoP is undefined",
                )
            })?;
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

    fn __repr__(&self) -> String {
        format!(
            "FootParams(mass={}, ankle_height={}, toe={}, heel={}, com={})",
            self.0.mass_kg, self.0.ankle_height_m, self.0.toe_m, self.0.heel_m, self.0.com_m
        )
    }
}
