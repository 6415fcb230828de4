//! The configuration classes, all from the core's one table (`orthosis_estimator::settings`):
//! keyword and positional arguments are set onto the core's defaults field by field, the
//! properties, `__signature__`, `to_dict` and `__repr__` are generated from the same fields, and the
//! core validates. The binding holds no default, no name and no check of its own.

use numpy::{AllowTypeChange, PyArray1, PyArrayLikeDyn, PyUntypedArrayMethods};
use orthosis_estimator::settings::{Field, Settings, Slot};
use orthosis_estimator::ParamError;
use pyo3::exceptions::{PyOverflowError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyCFunction, PyDict, PyList, PyString, PyTuple, PyType};

use crate::error::{py_err, ShapeError};
use crate::estimator::PyEstimatorConfig;
use crate::params::{PyBodyParams, PyFootParams};

/// A Python class around one core configuration (see [`config_class!`]).
pub trait Config: pyo3::PyClass<Frozen = pyo3::pyclass::boolean_struct::True> + Sync {
    /// The core configuration.
    type Core: Settings + Send + Sync + 'static;
    /// Where arguments start from: the core's defaults.
    fn base() -> Self::Core;
    /// The wrapped configuration's fields.
    fn values(&self) -> &Self::Core;
    /// The class around a complete configuration, after the core constructor's validation.
    fn wrap(core: Self::Core) -> Result<Self, ParamError>;
}

/// `x` itself: the fields of a configuration that is its own table.
pub fn same<T>(x: &T) -> &T {
    x
}

/// Defines a configuration class: the frozen pyclass around the core's `$inner`, its [`Config`]
/// (`$core` the table, from `$base`, read with `$values`, validated into `$inner` by `$wrap`) and
/// its methods: the constructor (positional in field order, or keywords), `to_dict`, `__repr__`,
/// and `$methods`.
macro_rules! config_class {
    (
        $(#[$doc:meta])*
        $py:ident($inner:ty) as $name:literal {
            core: $core:ty,
            base: $base:expr,
            values: $values:expr,
            wrap: $wrap:expr $(,)?
        }
        $($methods:tt)*
    ) => {
        $(#[$doc])*
        #[pyclass(name = $name, module = "orthosis._core", frozen, skip_from_py_object)]
        #[derive(Clone)]
        pub struct $py(pub $inner);

        impl $crate::settings::Config for $py {
            type Core = $core;
            fn base() -> $core {
                $base
            }
            fn values(&self) -> &$core {
                $values(&self.0)
            }
            fn wrap(core: $core) -> Result<Self, orthosis_estimator::ParamError> {
                $wrap(core).map(Self)
            }
        }

        #[pymethods]
        impl $py {
            #[new]
            #[pyo3(signature = (*args, **kwargs))]
            fn new(
                args: &Bound<'_, pyo3::types::PyTuple>,
                kwargs: Option<&Bound<'_, pyo3::types::PyDict>>,
            ) -> PyResult<Self> {
                use $crate::settings::{build, unexpected, Config};
                build::<Self>(Self::base(), false, args, kwargs, unexpected::<Self>)
            }

            /// Every value by name, as plain Python values (for sidecars and JSON).
            fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
                $crate::settings::dict(py, *$crate::settings::Config::values(self))
            }

            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                $crate::settings::repr::<Self>(py, *$crate::settings::Config::values(self))
            }

            $($methods)*
        }
    };
}
pub(crate) use config_class;

/// Every field's name, in order.
fn names<C: Settings>(mut core: C) -> Vec<&'static str> {
    let mut out = Vec::new();
    core.fields(&mut |f| out.push(f.name));
    out
}

/// Sets `T`'s fields from positional `args` (in field order) and `kwargs` onto `base`, then lets
/// the core validate ([`Config::wrap`]). `unknown` makes the error for a keyword that names no field; a field without
/// a default must be given unless `base` is a complete configuration already (`replace`).
pub fn build<T: Config>(
    base: T::Core,
    complete: bool,
    args: &Bound<'_, PyTuple>,
    kwargs: Option<&Bound<'_, PyDict>>,
    unknown: fn(&str, &[&'static str]) -> PyErr,
) -> PyResult<T> {
    let all = names(base);
    if args.len() > all.len() {
        return Err(PyTypeError::new_err(format!(
            "{}() takes at most {} positional arguments ({} given)",
            <T as pyo3::PyClass>::NAME,
            all.len(),
            args.len()
        )));
    }
    let mut given: Vec<(&'static str, Bound<'_, PyAny>)> = Vec::new();
    for (name, value) in all.iter().zip(args.iter()) {
        given.push((name, value));
    }
    if let Some(kwargs) = kwargs {
        for (key, value) in kwargs.iter() {
            let key: String = key.extract()?;
            let Some(name) = all.iter().find(|n| **n == key) else {
                return Err(unknown(&key, &all));
            };
            if given.iter().any(|(n, _)| n == name) {
                return Err(PyTypeError::new_err(format!(
                    "{}() got multiple values for argument '{key}'",
                    <T as pyo3::PyClass>::NAME
                )));
            }
            given.push((name, value));
        }
    }
    let mut core = base;
    let mut result = Ok(());
    core.fields(&mut |f| {
        if result.is_err() {
            return;
        }
        match given.iter().find(|(n, _)| *n == f.name) {
            Some((_, value)) => result = put(f, value),
            None if f.required && !complete => {
                result = Err(PyTypeError::new_err(format!(
                    "{}() missing required argument: '{}'",
                    <T as pyo3::PyClass>::NAME,
                    f.name
                )))
            }
            None => {}
        }
    });
    result?;
    T::wrap(core).map_err(py_err)
}

/// The `TypeError` of a keyword that is not an argument.
pub fn unexpected<T: Config>(key: &str, _names: &[&'static str]) -> PyErr {
    PyTypeError::new_err(format!(
        "{}() got an unexpected keyword argument '{key}'",
        <T as pyo3::PyClass>::NAME
    ))
}

/// Writes one Python value into one field; `None` leaves an array or a sub-configuration at its
/// default.
fn put(field: Field<'_>, value: &Bound<'_, PyAny>) -> PyResult<()> {
    let name = field.name;
    let keep = value.is_none();
    match field.slot {
        Slot::Float(x) => *x = value.extract()?,
        Slot::Flag(x) => *x = value.extract()?,
        Slot::Floats(x) if !keep => {
            let a: PyArrayLikeDyn<'_, f64, AllowTypeChange> = value.extract()?;
            if a.shape() != [x.len()] {
                return Err(ShapeError::new_err(format!(
                    "`{name}` must have shape ({},), got {:?}",
                    x.len(),
                    a.shape()
                )));
            }
            for (o, v) in x.iter_mut().zip(a.as_array().iter()) {
                *o = *v;
            }
        }
        Slot::Pair(x) => {
            let v: Vec<f64> = value.extract()?;
            let [lo, hi] = v[..] else {
                return Err(ShapeError::new_err(format!(
                    "`{name}` must be a pair (low, high), got {} values",
                    v.len()
                )));
            };
            *x = (lo, hi);
        }
        Slot::Count(mut c) => {
            let x: i128 = match value.extract() {
                Ok(x) => x,
                Err(e) if e.is_instance_of::<PyOverflowError>(value.py()) => -1,
                Err(e) => return Err(e),
            };
            c.set(name, x).map_err(py_err)?;
        }
        Slot::Choice(c) => {
            let label = value.cast::<PyString>().map_err(PyErr::from)?.to_cow()?;
            c.set_label(&label).map_err(py_err)?;
        }
        Slot::Body(b) if !keep => *b = value.cast::<PyBodyParams>().map_err(PyErr::from)?.get().0,
        Slot::Foot(f) if !keep => *f = value.cast::<PyFootParams>().map_err(PyErr::from)?.get().0,
        Slot::Estimator(e) if !keep => {
            *e = value
                .cast::<PyEstimatorConfig>()
                .map_err(PyErr::from)?
                .get()
                .0
        }
        Slot::Floats(_) | Slot::Body(_) | Slot::Foot(_) | Slot::Estimator(_) => {}
    }
    Ok(())
}

/// One field's value as Python sees it: arrays as numpy arrays, sub-configurations as objects;
/// `plain` gives lists and dicts instead (for `to_dict` and JSON).
fn value<'py>(py: Python<'py>, slot: Slot<'_>, plain: bool) -> PyResult<Bound<'py, PyAny>> {
    Ok(match slot {
        Slot::Float(x) => x.into_pyobject(py)?.into_any(),
        Slot::Flag(x) => x.into_pyobject(py)?.to_owned().into_any(),
        Slot::Floats(x) if plain => PyList::new(py, x.iter())?.into_any(),
        Slot::Floats(x) => PyArray1::from_slice(py, x).into_any(),
        Slot::Pair(x) => (x.0, x.1).into_pyobject(py)?.into_any(),
        Slot::Count(c) => c.get().into_pyobject(py)?.into_any(),
        Slot::Choice(c) => PyString::new(py, c.current()).into_any(),
        Slot::Body(b) if plain => dict(py, *b.values())?.into_any(),
        Slot::Body(b) => Bound::new(py, PyBodyParams(*b))?.into_any(),
        Slot::Foot(f) if plain => dict(py, *f)?.into_any(),
        Slot::Foot(f) => Bound::new(py, PyFootParams(*f))?.into_any(),
        Slot::Estimator(e) if plain => dict(py, *e)?.into_any(),
        Slot::Estimator(e) => Bound::new(py, PyEstimatorConfig(*e))?.into_any(),
    })
}

/// The value of the field `name`.
fn get<'py, C: Settings>(py: Python<'py>, mut core: C, name: &str) -> PyResult<Bound<'py, PyAny>> {
    let mut out = None;
    core.fields(&mut |f| {
        if f.name == name {
            out = Some(value(py, f.slot, false));
        }
    });
    out.unwrap_or_else(|| Err(PyTypeError::new_err(format!("no field `{name}`"))))
}

/// Every field by name, as plain Python values (nested configurations as dicts).
pub fn dict<C: Settings>(py: Python<'_>, mut core: C) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let mut result = Ok(());
    core.fields(&mut |f| {
        if result.is_ok() {
            result = value(py, f.slot, true).and_then(|v| d.set_item(f.name, v));
        }
    });
    result.map(|()| d)
}

/// `Name(field=value, ...)` of the scalar fields.
pub fn repr<T: Config>(py: Python<'_>, mut core: T::Core) -> PyResult<String> {
    let mut parts = Vec::new();
    let mut result = Ok(());
    core.fields(&mut |f| {
        let name = f.name;
        if result.is_ok() {
            result = value(py, f.slot, false)
                .and_then(|v| Ok(v.repr()?.to_string()))
                .map(|r| parts.push(format!("{name}={r}")));
        }
    });
    result.map(|()| format!("{}({})", <T as pyo3::PyClass>::NAME, parts.join(", ")))
}

/// The Python annotation of a field's argument.
fn annotation(slot: &Slot<'_>) -> String {
    match slot {
        Slot::Float(_) => "float".into(),
        Slot::Flag(_) => "bool".into(),
        Slot::Floats(_) => "ArrayLike | None".into(),
        Slot::Pair(_) => "tuple[float, float]".into(),
        Slot::Count(_) => "int".into(),
        Slot::Choice(c) => {
            let labels: Vec<String> = (0..)
                .map_while(|i| c.nth(i))
                .map(|l| format!("{l:?}"))
                .collect();
            format!("Literal[{}]", labels.join(", "))
        }
        Slot::Body(_) => "BodyParams | None".into(),
        Slot::Foot(_) => "FootParams | None".into(),
        Slot::Estimator(_) => "EstimatorConfig | None".into(),
    }
}

/// Adds to `T`'s class, from the table: one read-only property per field (its doc the field's),
/// `__signature__` (every field as an argument, in order, with the core's default and the
/// annotation of what it takes; an array or a sub-configuration defaults to `None`, the core's)
/// and the "Parameters" section of the class docstring.
pub fn install<T: Config>(py: Python<'_>, cls: &Bound<'_, PyType>) -> PyResult<()> {
    let builtins = py.import("builtins")?;
    let property = builtins.getattr("property")?;
    let inspect = py.import("inspect")?;
    let parameter = inspect.getattr("Parameter")?;
    let kind = parameter.getattr("POSITIONAL_OR_KEYWORD")?;
    let empty = parameter.getattr("empty")?;
    let mut params = Vec::new();
    let mut doc = cls
        .getattr("__doc__")?
        .extract::<Option<String>>()?
        .unwrap_or_default();
    doc.push_str("\n\nParameters\n----------\n");
    let mut result: PyResult<()> = Ok(());
    let mut base = T::base();
    base.fields(&mut |f| {
        if result.is_err() {
            return;
        }
        result = (|| {
            let name: &'static str = f.name;
            let getter = PyCFunction::new_closure(py, None, None, move |args, _kwargs| {
                let py = args.py();
                let slf = args.get_item(0)?;
                let slf = slf.cast::<T>().map_err(PyErr::from)?;
                get(py, *slf.get().values(), name).map(Bound::unbind)
            })?;
            let prop = property.call1((getter, py.None(), py.None(), f.doc))?;
            cls.setattr(name, prop)?;
            let ann = annotation(&f.slot);
            let optional = matches!(
                f.slot,
                Slot::Floats(_) | Slot::Body(_) | Slot::Foot(_) | Slot::Estimator(_)
            );
            let (required, doc_line) = (f.required, f.doc);
            let actual = value(py, f.slot, false)?;
            let shown = if required {
                String::from("required")
            } else {
                format!("default {}", actual.repr()?)
            };
            let default = match (required, optional) {
                (true, _) => empty.clone(),
                (false, true) => py.None().into_bound(py),
                (false, false) => actual,
            };
            doc.push_str(&format!("{name} : {ann}\n    {doc_line} ({shown})\n"));
            let kw = PyDict::new(py);
            kw.set_item("default", default)?;
            kw.set_item("annotation", ann)?;
            params.push(parameter.call((name, &kind), Some(&kw))?);
            Ok(())
        })();
    });
    result?;
    let signature = inspect.getattr("Signature")?.call1((params,))?;
    cls.setattr("__signature__", signature)?;
    cls.setattr("__doc__", doc)
}
