//! # skein-py: the native module of the `skein_swarm` Python package
//!
//! The Rust half of the Python package `skein-swarm` (imported as
//! `skein_swarm`): PyO3 classes over `skein-scenario` (scenario files,
//! validation, key paths, presets) and `skein-core` (the steppable
//! simulation, the one-agent controller). The Python half
//! (`python/skein_swarm/`) turns what this module returns into pandas,
//! polars and Arrow tables and adds the sweeps, the gain tuning
//! (`skein-tune`) and the RL environments.
//!
//! ## Threads and signals
//!
//! Each `Simulation` keeps its state behind a mutex and
//! takes `&self`, so a property read from another Python thread waits for
//! the step in progress instead of failing. Long calls release the GIL;
//! they re-attach every 50 ms of work to run Python's signal
//! handlers, so Ctrl-C raises `KeyboardInterrupt` within a fraction of a
//! second and leaves the simulation at the end of its last step.
//!
//! The crate keeps the workspace's `unsafe_code = "forbid"`: the unsafe
//! code PyO3 0.30 needs lives in PyO3 and in its macros' expansions, which
//! the lint does not report; this crate's own code has none.

use pyo3::prelude::*;

mod analyze;
mod control;
mod convert;
mod interrupt;
mod scenario;
mod simulation;
mod summary;
mod tune;

pyo3::create_exception!(
    skein_swarm,
    ScenarioError,
    pyo3::exceptions::PyValueError,
    "A scenario that cannot be loaded, edited or built. `diagnostics` lists every problem: \
     key, line, column, found, expected (`Diagnostic`)."
);

pyo3::create_exception!(
    skein_swarm,
    SimulationError,
    pyo3::exceptions::PyRuntimeError,
    "A simulation that cannot go on: a failing step (non-finite state, step size below its floor), \
     an event that cannot be applied, or a step asked for at the stop time."
);

/// The native module `skein_swarm._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add_class::<scenario::Diagnostic>()?;
    m.add_class::<scenario::Scenario>()?;
    m.add_class::<simulation::Simulation>()?;
    m.add_function(wrap_pyfunction!(scenario::presets, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::run_summary, m)?)?;
    m.add_function(wrap_pyfunction!(control::control, m)?)?;
    m.add_function(wrap_pyfunction!(analyze::analyze_json, m)?)?;
    m.add_function(wrap_pyfunction!(tune::tune_json, m)?)?;
    Ok(())
}
