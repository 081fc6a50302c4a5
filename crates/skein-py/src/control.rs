//! # `control`: the one-agent controller as a function
use pyo3::prelude::*;

/// Placeholder.
#[pyfunction]
pub fn control() -> PyResult<()> {
    Ok(())
}
