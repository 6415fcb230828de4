//! `orthosis._core`: the thin pyo3 binding of the Rust core `orthosis_estimator`. One file per
//! core module; errors map to the exception tree of `orthosis.errors` in [`error`].

use pyo3::prelude::*;

mod convert;
mod csv;
mod error;
mod estimator;
mod grf;
mod model;
mod node;
mod params;
mod ranges;
mod settings;
mod svf;
mod wire;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    error::check(m.py())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(csv::format_csv, m)?)?;
    m.add_function(wrap_pyfunction!(csv::write_csv, m)?)?;
    m.add_function(wrap_pyfunction!(csv::csv_bad_field_count, m)?)?;
    m.add_function(wrap_pyfunction!(ranges::quiet_load_check, m)?)?;
    m.add("INPUT_RANGES", ranges::table(m.py())?)?;
    m.add_class::<params::PyBodyParams>()?;
    m.add_class::<params::PyFootParams>()?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<grf::PyGrf>()?;
    m.add_class::<svf::PySvf>()?;
    m.add_class::<estimator::PyEstimatorConfig>()?;
    m.add_class::<estimator::PyEstimates>()?;
    m.add_class::<estimator::PyEstimator>()?;
    m.add_class::<node::PyNodeConfig>()?;
    m.add_class::<node::PyCycleResult>()?;
    m.add_class::<node::PyNodeCore>()?;
    wire::register(m)?;
    let py = m.py();
    settings::install::<params::PyBodyParams>(py, &py.get_type::<params::PyBodyParams>())?;
    settings::install::<params::PyFootParams>(py, &py.get_type::<params::PyFootParams>())?;
    settings::install::<estimator::PyEstimatorConfig>(
        py,
        &py.get_type::<estimator::PyEstimatorConfig>(),
    )?;
    settings::install::<node::PyNodeConfig>(py, &py.get_type::<node::PyNodeConfig>())?;
    Ok(())
}
