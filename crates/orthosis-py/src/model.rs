//! `Model`: the leg model of the core, numpy in and out.

use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLikeDyn};
use orthosis_estimator::{Labelled, Matrix2, Model, SeatKind, Vector2};
use pyo3::prelude::*;

use crate::convert::vec2;
use crate::error::py_err;
use crate::params::PyBodyParams;

type Arr<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

pub fn v2<'py>(py: Python<'py>, v: Vector2) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, &[v.x, v.y])
}

pub fn m2<'py>(py: Python<'py>, m: Matrix2) -> Bound<'py, PyArray2<f64>> {
    let a = numpy::ndarray::arr2(&[[m.m11, m.m12], [m.m21, m.m22]]);
    PyArray2::from_owned_array(py, a)
}

/// The double-inverted-pendulum leg with seat forces (paper eqs. 1-20), for one body.
///
/// Parameters
/// ----------
/// body : BodyParams
///     Segment parameters; the seat is built from its seated pose (phi1_0, phi2_0).
/// seat : {"balanced", "literal", "none"}
///     Eq. (19) balanced (default, both torques vanish seated), as printed, or no seat.
/// seat_clearance : float
///     h_SO - z3,0 (m), default 0.08.
#[pyclass(name = "Model", module = "orthosis._core", frozen, skip_from_py_object)]
pub struct PyModel(pub Model);

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (body, seat="balanced", seat_clearance=0.08))]
    fn new(body: &PyBodyParams, seat: &str, seat_clearance: f64) -> PyResult<Self> {
        let kind = SeatKind::parse(seat).map_err(py_err)?;
        Model::new(body.0, kind, seat_clearance)
            .map(Self)
            .map_err(py_err)
    }

    /// The body parameters.
    #[getter]
    fn body(&self) -> PyBodyParams {
        PyBodyParams(*self.0.body())
    }

    /// Seat form: "balanced", "literal" or "none".
    #[getter]
    fn seat(&self) -> &'static str {
        self.0.seat().kind().label()
    }

    /// `(c_v, c_h, h_SO)` (N/m^2, N/m^2, m), eqs. (18)-(19).
    #[getter]
    fn seat_coefficients(&self) -> (f64, f64, f64) {
        self.0.seat().coefficients()
    }

    /// Kinematics (1): rows shank CoM, thigh CoM, hip; columns x, z (m). Shape (3, 2).
    fn positions<'py>(&self, py: Python<'py>, q: Arr<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vec2("q", q)?;
        let p = self.0.positions(&q);
        let a = numpy::ndarray::arr2(&[[p[0].x, p[0].y], [p[1].x, p[1].y], [p[2].x, p[2].y]]);
        Ok(PyArray2::from_owned_array(py, a))
    }

    /// Mass matrix `M(q)` (kg m^2), eq. (11). Shape (2, 2).
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(m2(py, self.0.mass_matrix(&vec2("q", q)?)))
    }

    /// `K(q, qd)` (N m), eq. (13): Coriolis, gravity and damping. Shape (2,).
    fn bias<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
        qd: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(v2(py, self.0.bias(&vec2("q", q)?, &vec2("qd", qd)?)))
    }

    /// `F_u` (eq. 12). Shape (2, 2).
    fn torque_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        m2(py, self.0.torque_matrix())
    }

    /// `F_f(q)` (m), eq. (12). Shape (2, 2).
    fn seat_matrix<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(m2(py, self.0.seat_matrix(&vec2("q", q)?)))
    }

    /// `[F_v, F_h]` (N), eqs. (16)-(17).
    fn seat_forces<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(v2(py, self.0.seat_forces(&vec2("q", q)?)))
    }

    /// Forward dynamics `qdd` (rad/s^2) of `M qdd + K = F_u u + F_f f_seat`.
    fn forward<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
        qd: Arr<'py>,
        u: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, u) = (vec2("q", q)?, vec2("qd", qd)?, vec2("u", u)?);
        Ok(v2(py, self.0.forward(&q, &qd, &u)))
    }

    /// Inverse dynamics `u = [M_A, M_K]` (N m), eq. (20).
    fn inverse<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
        qd: Arr<'py>,
        qdd: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, qdd) = (vec2("q", q)?, vec2("qd", qd)?, vec2("qdd", qdd)?);
        Ok(v2(py, self.0.inverse(&q, &qd, &qdd)))
    }

    /// Force of the foot on the shank at the ankle `[F_Ax, F_Az]` (N), Newton on the chain.
    fn ankle_reaction<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
        qd: Arr<'py>,
        qdd: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, qdd) = (vec2("q", q)?, vec2("qd", qd)?, vec2("qdd", qdd)?);
        Ok(v2(py, self.0.ankle_reaction(&q, &qd, &qdd)))
    }

    /// Kinetic plus potential energy (J), eqs. (3)-(4), potential zero at the ankle.
    fn energy(&self, q: Arr<'_>, qd: Arr<'_>) -> PyResult<f64> {
        Ok(self.0.energy(&vec2("q", q)?, &vec2("qd", qd)?))
    }

    fn __repr__(&self) -> String {
        format!("Model(seat={:?})", self.0.seat().kind().label())
    }
}
