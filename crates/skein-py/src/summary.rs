//! # The summary of a run, as `skein run` writes `summary.json`
//!
//! [`skein_scenario::summary`] computes it for every front end; this
//! module hands it to Python as JSON text, a run stopped from Python
//! being one interrupted by `KeyboardInterrupt`.

use skein_core::metrics::{RunMetrics, Tracker};
use skein_core::simulate::{RunReport, RunSettings, Simulation};
use skein_scenario::Scenario;
pub use skein_scenario::summary::{initial_lambda_min, new_tracker};

/// `summary.json` of a finished run as JSON text (`{}` before its first
/// sample): `run` and `tracker` folded over its samples and steps,
/// `lambda` the initial `λ_min(La)`.
pub fn summary_json<const D: usize>(
    scenario: &Scenario,
    sim: &Simulation<D>,
    settings: RunSettings,
    report: &RunReport,
    run: &RunMetrics,
    tracker: &Tracker,
    lambda: Option<f64>,
    wall_time_s: f64,
) -> String {
    let summary = skein_scenario::summary::summarize(
        scenario,
        sim,
        sim.integrator().name(),
        settings,
        report,
        run,
        tracker,
        Some("KeyboardInterrupt"),
        lambda,
        wall_time_s,
    );
    summary.and_then(|s| serde_json::to_string(&s).ok()).unwrap_or_else(|| "{}".to_string())
}
