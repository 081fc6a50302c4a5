//! Integration tests of the core, one crate with submodules (one link).

mod comm;
mod controller;
mod energy;
mod gradient;
mod hierarchy;
mod lone_aa;
mod missions;
mod model_doc;
mod modules;
mod scale;
mod spectrum;
mod stepping;
mod switching;
mod theorems;
mod vehicles;

use std::ops::ControlFlow;

use skein_core::Model;
use skein_core::integrate::{Dopri5, Dopri5Options};
use skein_core::simulate::{Observer, RunReport, RunSettings, Sample, simulate};

/// Records `J` at every output sample.
#[derive(Default)]
pub struct EnergyTrace {
    pub j: Vec<f64>,
}

impl<const D: usize> Observer<D> for EnergyTrace {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        self.j.push(s.model.energy(s.t, s.y).j);
        ControlFlow::Continue(())
    }
}

/// Runs with Dopri5 at the given tolerances and returns the report and J trace.
pub fn run_dopri5<const D: usize>(
    model: &mut Model<D>,
    y0: &[f64],
    t_end: f64,
    output_dt: f64,
    rtol: f64,
    atol: f64,
) -> (RunReport, EnergyTrace) {
    let integ = Dopri5::new(y0.len(), Dopri5Options { rtol, atol, ..Default::default() });
    let mut trace = EnergyTrace::default();
    let (report, sim) = simulate(model, Box::new(integ), y0, RunSettings { t_end, output_dt }, &mut trace).unwrap();
    // The model as the run left it (events applied).
    *model = sim.model().clone();
    (report, trace)
}
