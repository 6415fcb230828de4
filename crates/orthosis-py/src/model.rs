//! `Model`: the leg model of the core, numpy in and out.

use numpy::ndarray::Array3;
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray3, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::model::{BASE_PARAMETERS, WRENCH_ROWS};
use orthosis_estimator::{Matrix2, Model, SeatKind, SeatLaw, SeatModel, Vector2};
use pyo3::prelude::*;

use crate::convert::vec2;
use crate::error::{config_error, param_error};
use crate::params::PyBodyParams;

type Arr<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

/// Parses a seat name.
pub fn seat_kind(py: Python<'_>, name: &str) -> PyResult<SeatKind> {
    match name {
        "balanced" => Ok(SeatKind::Balanced),
        "literal" => Ok(SeatKind::Literal),
        "none" => Ok(SeatKind::None),
        "fitted" => Ok(SeatKind::Fitted),
        other => Err(config_error(
            py,
            format!(
                "unknown seat `{other}`: use \"balanced\", \"literal\", \"none\" or \"fitted\""
            ),
        )),
    }
}

/// The name of a seat kind.
pub fn seat_name(k: SeatKind) -> &'static str {
    match k {
        SeatKind::Balanced => "balanced",
        SeatKind::Literal => "literal",
        SeatKind::None => "none",
        SeatKind::Fitted => "fitted",
    }
}

/// A seat law from `(c_v, c_h, h_SO)` (N/m^2, N/m^2, m).
pub fn seat_law(law: (f64, f64, f64)) -> SeatLaw {
    SeatLaw {
        vertical_n_per_m2: law.0,
        horizontal_n_per_m2: law.1,
        seat_off_height_m: law.2,
    }
}

/// `(N, 2)` rows of a float array-like, each finite.
fn rows2(py: Python<'_>, name: &str, a: &Arr<'_>) -> PyResult<Vec<Vector2>> {
    let shape = a.shape();
    if shape.len() != 2 || shape.get(1) != Some(&2) {
        return Err(crate::error::shape_error(
            py,
            format!("`{name}` must have shape (N, 2), got {shape:?}"),
        ));
    }
    let v = a.as_array();
    let mut out = Vec::with_capacity(shape[0]);
    for r in v.outer_iter() {
        let x = Vector2::new(r[0], r[1]);
        if !(x.x.is_finite() && x.y.is_finite()) {
            return Err(crate::error::error(
                py,
                "NumericalError",
                format!("`{name}` must be finite"),
            ));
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
/// seat : {"balanced", "literal", "none"}
///     Eq. (19) balanced (default, both torques vanish seated), as printed, or no seat.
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
        py: Python<'_>,
        body: &PyBodyParams,
        seat: &str,
        seat_clearance: f64,
        seat_law: Option<(f64, f64, f64)>,
    ) -> PyResult<Self> {
        let kind = seat_kind(py, seat)?;
        match (kind, seat_law) {
            (SeatKind::Fitted, Some(law)) => SeatModel::from_law(&self::seat_law(law))
                .map(|s| Self(Model::with_seat(body.0, s)))
                .map_err(|e| param_error(py, e)),
            (SeatKind::Fitted, None) => Err(config_error(
                py,
                "seat=\"fitted\" needs seat_law=(c_v, c_h, h_SO)",
            )),
            (_, Some(_)) => Err(config_error(py, "seat_law needs seat=\"fitted\"")),
            (kind, None) => Model::new(body.0, kind, seat_clearance)
                .map(Self)
                .map_err(|e| param_error(py, e)),
        }
    }

    /// The body parameters.
    #[getter]
    fn body(&self) -> PyBodyParams {
        PyBodyParams(*self.0.body())
    }

    /// Seat form: "balanced", "literal" or "none".
    #[getter]
    fn seat(&self) -> &'static str {
        seat_name(self.0.seat().kind())
    }

    /// `(c_v, c_h, h_SO)` (N/m^2, N/m^2, m), eqs. (18)-(19).
    #[getter]
    fn seat_coefficients(&self) -> (f64, f64, f64) {
        self.0.seat().coefficients()
    }

    /// Kinematics (1): rows shank CoM, thigh CoM, hip; columns x, z (m). Shape (3, 2).
    fn positions<'py>(&self, py: Python<'py>, q: Arr<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vec2(py, "q", q)?;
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
        Ok(m2(py, self.0.mass_matrix(&vec2(py, "q", q)?)))
    }

    /// `K(q, qd)` (N m), eq. (13): Coriolis, gravity and damping. Shape (2,).
    fn bias<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
        qd: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(v2(
            py,
            self.0.bias(&vec2(py, "q", q)?, &vec2(py, "qd", qd)?),
        ))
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
        Ok(m2(py, self.0.seat_matrix(&vec2(py, "q", q)?)))
    }

    /// `[F_v, F_h]` (N), eqs. (16)-(17).
    fn seat_forces<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(v2(py, self.0.seat_forces(&vec2(py, "q", q)?)))
    }

    /// Forward dynamics `qdd` (rad/s^2) of `M qdd + K = F_u u + F_f f_seat`.
    fn forward<'py>(
        &self,
        py: Python<'py>,
        q: Arr<'py>,
        qd: Arr<'py>,
        u: Arr<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, qd, u) = (vec2(py, "q", q)?, vec2(py, "qd", qd)?, vec2(py, "u", u)?);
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
        let (q, qd, qdd) = (
            vec2(py, "q", q)?,
            vec2(py, "qd", qd)?,
            vec2(py, "qdd", qdd)?,
        );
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
        let (q, qd, qdd) = (
            vec2(py, "q", q)?,
            vec2(py, "qd", qd)?,
            vec2(py, "qdd", qdd)?,
        );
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
        let (q, qd, qdd) = (
            rows2(py, "q", &q)?,
            rows2(py, "qd", &qd)?,
            rows2(py, "qdd", &qdd)?,
        );
        if qd.len() != q.len() || qdd.len() != q.len() {
            return Err(crate::error::shape_error(
                py,
                "`q`, `qd` and `qdd` must have the same number of rows",
            ));
        }
        let mut out = Array3::<f64>::zeros((q.len(), WRENCH_ROWS, BASE_PARAMETERS));
        for (k, mut m) in out.outer_iter_mut().enumerate() {
            let y = self.0.regressor(&q[k], &qd[k], &qdd[k]);
            for (i, row) in y.iter().enumerate() {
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
        let q = rows2(py, "q", &q)?;
        let mut out = Array3::<f64>::zeros((q.len(), WRENCH_ROWS, 2));
        for (k, mut m) in out.outer_iter_mut().enumerate() {
            let y = self.0.seat_regressor(&q[k]);
            for (i, row) in y.iter().enumerate() {
                for (j, v) in row.iter().enumerate() {
                    m[[i, j]] = *v;
                }
            }
        }
        Ok(PyArray3::from_owned_array(py, out))
    }

    /// Kinetic plus potential energy (J), eqs. (3)-(4), potential zero at the ankle.
    fn energy(&self, py: Python<'_>, q: Arr<'_>, qd: Arr<'_>) -> PyResult<f64> {
        Ok(self.0.energy(&vec2(py, "q", q)?, &vec2(py, "qd", qd)?))
    }

    fn __repr__(&self) -> String {
        format!("Model(seat={:?})", seat_name(self.0.seat().kind()))
    }
}
