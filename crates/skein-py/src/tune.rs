//! # `tune`: the gains that settle fastest, from Python
//!
//! `skein tune`'s search ([`skein_tune`]: CMA-ES over scenario keys against
//! the tuning objective, over seeds) for the Python side, which turns the
//! table into a pandas DataFrame. The same keys, ranges, seeds, budget,
//! population and CMA-ES seed give the same rows as `tune.csv`, to the bit.
//!
//! The search runs on its own thread with the GIL released; the calling
//! thread checks Python's signal handlers every [`POLL`], and Ctrl-C stops
//! the search after the runs in progress and raises `KeyboardInterrupt`.

use std::sync::atomic::{AtomicBool, Ordering};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use serde::Serialize;
use skein_tune::{Evaluation, MAX_BUDGET, Param, Problem, best, search};

use crate::interrupt::POLL;

/// Set by Ctrl-C during a tune: every tune of this process stops.
static STOP: AtomicBool = AtomicBool::new(false);

fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// What the Python side reads.
#[derive(Serialize)]
struct Tuned<'a> {
    params: &'a [Param],
    rows: &'a [Evaluation],
    /// Index of the best row in `rows` (null: none).
    best: Option<usize>,
    stopped_by: &'a str,
    population: usize,
}

/// Tunes the keys `params` (`KEY=LOW..HIGH`; those in `log` on a log scale)
/// of the scenario `text` over `seeds` with at most `budget` evaluations
/// (whole generations of `population` points, default `4 + ⌊3 ln n⌋`),
/// CMA-ES drawing from `tune_seed`; returns the table as JSON text.
#[pyfunction]
#[pyo3(signature = (text, origin, params, log, seeds, budget, population = None, tune_seed = 0))]
#[allow(clippy::too_many_arguments)]
pub fn tune_json(
    py: Python<'_>,
    text: String,
    origin: String,
    params: Vec<String>,
    log: Vec<String>,
    seeds: Vec<u64>,
    budget: usize,
    population: Option<usize>,
    tune_seed: u64,
) -> PyResult<String> {
    if budget == 0 || budget > MAX_BUDGET {
        return Err(PyValueError::new_err(format!(
            "budget: found {budget}, expected a number of evaluations from 1 to {MAX_BUDGET}"
        )));
    }
    if seeds.is_empty() {
        return Err(PyValueError::new_err("seeds: found none, expected at least one seed"));
    }
    let problem = py
        .detach(|| Problem::new(&text, &origin, &params, &log, stop_requested))
        .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
    let n = problem.params.len();
    let population =
        skein_tune::population(population, n).map_err(|e| PyValueError::new_err(format!("population: {e}")))?;
    STOP.store(false, Ordering::Relaxed);
    let (searched, interrupt) = py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| {
                search(
                    &problem.start(),
                    population,
                    tune_seed,
                    budget,
                    &[],
                    |y| problem.assess(&problem.values(y), &seeds),
                    |_| {},
                    stop_requested,
                )
            });
            let mut interrupt = None;
            while !worker.is_finished() {
                std::thread::sleep(POLL);
                if interrupt.is_none()
                    && let Err(e) = Python::attach(|py| py.check_signals())
                {
                    STOP.store(true, Ordering::Relaxed);
                    interrupt = Some(e);
                }
            }
            (worker.join(), interrupt)
        })
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    let searched = searched
        .map_err(|_| pyo3::exceptions::PyRuntimeError::new_err("the tune's search thread panicked"))?
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("{e:#}")))?;
    let best = best(&searched.rows).and_then(|b| searched.rows.iter().position(|r| std::ptr::eq(r, b)));
    let tuned =
        Tuned { params: &problem.params, rows: &searched.rows, best, stopped_by: &searched.stopped_by, population };
    serde_json::to_string(&tuned).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
}
