//! # Ctrl-C during long calls
//!
//! A long call runs with the GIL released; Python runs its signal handlers
//! only on a thread that holds it. [`Poll`] re-attaches for a moment every
//! [`POLL`] of work and asks Python whether a handler raised
//! (`PyErr_CheckSignals`): Ctrl-C's `KeyboardInterrupt` comes back as the
//! error, and the caller stops after the step in progress.

use std::time::{Duration, Instant};

use pyo3::prelude::*;

/// Longest work between two checks of Python's signal handlers.
pub const POLL: Duration = Duration::from_millis(50);

/// The clock of the checks.
pub struct Poll {
    last: Instant,
}

impl Poll {
    /// A clock that first checks after [`POLL`].
    pub fn new() -> Self {
        Self { last: Instant::now() }
    }

    /// `Err` with what a signal handler raised (`KeyboardInterrupt`), at
    /// most every [`POLL`].
    pub fn check(&mut self) -> PyResult<()> {
        if self.last.elapsed() < POLL {
            return Ok(());
        }
        self.last = Instant::now();
        Python::attach(|py| py.check_signals())
    }
}
