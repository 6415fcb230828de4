//! `Model`: the leg model of the core, numpy in and out.

use numpy::ndarray::Array3;
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray3, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::model::{BASE_PARAMETERS, WRENCH_ROWS};
use orthosis_estimator::{Labelled, Matrix2, Model, SeatKind, SeatLaw, SeatModel, Vector2};
use pyo3::prelude::*;

use crate::convert::vec2;
use crate::error::{py_err, ConfigError, NumericalError, ShapeError};
use crate::params::PyBodyParams;

type Arr<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

/// `(N, 2)` rows of a float array-like, each finite.
fn rows2(name: &str, a: &Arr<'_>) -> PyResult<Vec<Vector2>> {
    let shape = a.shape();
    if shape.len() != 2 || shape.get(1) != Some(&2) {
        return Err(ShapeError::new_err(format!(
            "`{name}` must have shape (N, 2), got {shape:?}"
        )));
    }
    let mut out = Vec::with_capacity(shape[0]);
    for r in a.as_array().outer_iter() {
        let x = Vector2::new(r[0], r[1]);
        if !(x.x.is_finite() && x.y.is_finite()) {
            return Err(NumericalError::new_err(format!("`{name}` must be finite")));
        }
        out.push(x);
    }
    Ok(out)
}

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
/// seat : {"balanced", "literal", "none", "fitted"}
///     Eq. (19) balanced (default, both torques vanish seated), as printed, no seat, or fitted
///     (the coefficients of `seat_law`).
/// seat_clearance : float
///     h_SO - z3,0 (m), default 0.08.
/// seat_law : tuple of float, optional
///     (c_v, c_h, h_SO) in (N/m^2, N/m^2, m) with seat="fitted": the seat's coefficients given
///     directly (e.g. identified from a calibration recording) instead of derived from `body`.
#[pyclass(name = "Model", module = "orthosis._core", frozen, skip_from_py_object)]
pub struct PyModel(pub Model);

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (body, seat="balanced", seat_clearance=0.08, seat_law=None))]
    fn new(
        body: &PyBodyParams,
        seat: &str,
        seat_clearance: f64,
        seat_law: Option<[f64; 3]>,
    ) -> PyResult<Self> {
        let kind = SeatKind::parse(seat).map_err(py_err)?;
        match (kind, seat_law) {
            (SeatKind::Fitted, Some(law)) => SeatModel::from_law(&SeatLaw::from_array(law))
                .map(|s| Self(Model::with_seat(body.0, s)))
                .map_err(py_err),
            (SeatKind::Fitted, None) => Err(ConfigError::new_err(
                "seat=\"fitted\" needs seat_law=(c_v, c_h, h_SO)",
            )),
            (_, Some(_)) => Err(ConfigError::new_err("seat_law needs seat=\"fitted\"")),
            (kind, None) => Model::new(body.0, kind, seat_clearance)
                .map(Self)
                .map_err(py_err),
        }
    }

    /// The body parameters.
    #[getter]
    fn body(&self) -> PyBodyParams {
        PyBodyParams(*self.0.body())
    }

    /// Seat form: "balanced", "literal", "none" or "fitted".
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

    /// The base parameters `[a11, a22, b, g1, g2, d1, d2, w]` (see `BASE_PARAMETER_NAMES`).
    fn base_parameters<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.0.base_parameters())
    }

    /// Regressor of the inverse dynamics (20) and the ankle reaction without the seat, one per
    /// row of `q`, `qd`, `qdd` (each `(N, 2)`): shape `(N, 4, 8)`, rows `M_A, M_K` (N m),
    /// `F_Ax, F_Az` (N), columns the base parameters.
    fn regressor<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
        qd: Arr<'py>,
        qdd: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let (q, qd, qdd) = (rows2("q", &q)?, rows2("qd", &qd)?, rows2("qdd", &qdd)?);
        if qd.len() != q.len() || qdd.len() != q.len() {
            return Err(ShapeError::new_err(
                "`q`, `qd` and `qdd` must have the same number of rows",
            ));
        }
        let mut out = Array3::<f64>::zeros((q.len(), WRENCH_ROWS, BASE_PARAMETERS));
        for (((mut m, q), qd), qdd) in out.outer_iter_mut().zip(&q).zip(&qd).zip(&qdd) {
            for (i, row) in self.0.regressor(q, qd, qdd).iter().enumerate() {
                for (j, v) in row.iter().enumerate() {
                    m[[i, j]] = *v;
                }
            }
        }
        Ok(PyArray3::from_owned_array(py, out))
    }

    /// The seat's part of `[M_A, M_K, F_Ax, F_Az]` per unit `c_v` and `c_h` at this model's
    /// lengths and seat-off height, one per row of `q` `(N, 2)`: shape `(N, 4, 2)`.
    fn seat_regressor<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let q = rows2("q", &q)?;
        let mut out = Array3::<f64>::zeros((q.len(), WRENCH_ROWS, 2));
        for (mut m, q) in out.outer_iter_mut().zip(&q) {
            for (i, row) in self.0.seat_regressor(q).iter().enumerate() {
                for (j, v) in row.iter().enumerate() {
                    m[[i, j]] = *v;
                }
            }
        }
        Ok(PyArray3::from_owned_array(py, out))
    }

    /// Kinetic plus potential energy (J), eqs. (3)-(4), potential zero at the ankle.
    fn energy(&self, q: Arr<'_>, qd: Arr<'_>) -> PyResult<f64> {
        Ok(self.0.energy(&vec2("q", q)?, &vec2("qd", qd)?))
    }

    /// `Model(seat='...', seat_coefficients=(c_v, c_h, h_SO), body=BodyParams(...))`.
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let (c_v, c_h, h_so) = self.0.seat().coefficients();
        let body = crate::settings::repr::<PyBodyParams>(py, *self.0.body().values())?;
        Ok(format!(
            "Model(seat='{}', seat_coefficients=({c_v:?}, {c_h:?}, {h_so:?}), body={body})",
            self.0.seat().kind().label()
        ))
    }
}
