//! `uvo._native`: the Rust half of the `uvo` Python package (its Python half,
//! stubs included, is `py_src/uvo`). Streaming odometry, the SE(3)
//! covariance compounding, the GPU training losses and the metrics of
//! `uvo eval`, on numpy arrays, with uvo's own error messages.

mod arrays;
mod compounding;
mod errors;
mod gpu;
mod json;
mod loss;
mod metrics;
mod odometry;

use pyo3::prelude::*;

#[pymodule]
#[pyo3(name = "_native")]
fn native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<odometry::Odometry>()?;
    m.add_class::<odometry::OdometryStep>()?;
    m.add_class::<loss::Loss>()?;
    m.add_function(wrap_pyfunction!(compounding::propagate, m)?)?;
    m.add_function(wrap_pyfunction!(compounding::compound, m)?)?;
    m.add_function(wrap_pyfunction!(loss::loss, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::kitti_metric, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::ate, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::calibration, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(gpu::adapter_info, m)?)?;
    Ok(())
}
