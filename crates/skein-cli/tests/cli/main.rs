//! Integration tests of the `skein` CLI, one crate with submodules.

mod analyze;
mod browser;
mod comm;
mod command;
mod faults;
mod fuzz;
mod hierarchy;
mod missions;
mod outdir;
mod parquet;
mod partial_outputs;
mod pictures;
mod presets;
mod readme;
mod stepping;
mod sweep;
mod tune;
mod validate;
mod vehicles;
mod video;

use std::ops::ControlFlow;

use skein_cli::scenario::Scenario;
use skein_core::metrics::RunMetrics;
use skein_core::simulate::{Observer, RunReport, Sample, simulate};

/// Folds the run metrics of every sample and keeps the last state.
#[derive(Default)]
pub struct Fold {
    pub metrics: RunMetrics,
    pub last: Vec<f64>,
    /// Last sample time at which some pair was between `2 d_a` and the
    /// range: an agent still being drawn into the formation.
    pub gathering_until: f64,
}

impl<const D: usize> Observer<D> for Fold {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        self.metrics.add(&s.model.sample_metrics(s.t, s.y));
        let p = &s.model.law.pair;
        let (near, far) = (2.0 * skein_core::sigma::length_of_sigma_norm(p.r1, p.sigma), p.range);
        let n = s.model.n();
        let gathering = (0..n).any(|i| {
            (i + 1..n).any(|j| {
                let d = (s.model.position(s.y, i) - s.model.position(s.y, j)).norm();
                d > near && d < far
            })
        });
        if gathering {
            self.gathering_until = s.t;
        }
        self.last.clear();
        self.last.extend_from_slice(s.y);
        ControlFlow::Continue(())
    }
}

/// A finished in-memory run.
pub struct Ran {
    pub report: RunReport,
    pub metrics: RunMetrics,
    pub model: skein_core::Model<2>,
    /// State at the last sample.
    pub last: Vec<f64>,
    /// See [`Fold::gathering_until`].
    pub gathering_until: f64,
}

/// Builds and runs a 2-D scenario in memory.
pub fn run_2d(s: &Scenario) -> Ran {
    let b = s.build::<2>().expect("scenario builds");
    let (model, y0, integ, settings) = (b.model, b.y0, b.integrator, b.settings);
    let mut fold = Fold::default();
    let (report, sim) = simulate(&model, integ, &y0, settings, &mut fold).expect("the run starts");
    let model = sim.model().clone();
    Ran { report, metrics: fold.metrics, model, last: fold.last, gathering_until: fold.gathering_until }
}

/// The preset called `name`, parsed.
pub fn preset(name: &str) -> Scenario {
    let p = skein_cli::presets::find(name).expect("preset exists");
    Scenario::parse(p.toml, name).expect("preset parses")
}
