//! # `analyze`: what a scenario promises before it is flown
//!
//! What `skein analyze --json` prints ([`skein_scenario::analysis`]:
//! docs/model.md §3, §6, §8), as JSON text for the Python side, which turns
//! the matrices into numpy arrays.

use pyo3::prelude::*;
use skein_scenario::analysis::{analyze_built, to_json};

use crate::scenario::validated;

/// `skein analyze --json` of the scenario `text` (with `seed`), as JSON text.
#[pyfunction]
#[pyo3(signature = (text, origin, seed = None))]
pub fn analyze_json(py: Python<'_>, text: String, origin: String, seed: Option<u64>) -> PyResult<String> {
    let (parsed, _, built) = validated(py, &text, &origin, seed)?;
    Ok(py.detach(move || to_json(&analyze_built(&parsed, built)).to_string()))
}
