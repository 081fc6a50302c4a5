//! # One call runs a model
//!
//! [`simulate`] is [`Simulation::new`] followed by [`Simulation::run`],
//! for a front end that runs a model from `t = 0` to `t_end` and reads the
//! outputs through an [`Observer`]. The driver's types live in
//! [`crate::simulation`] and are re-exported here.

use crate::integrate::Integrator;
use crate::model::Model;
pub use crate::simulation::{
    Collision, Observer, Outcome, RunReport, RunSettings, Sample, SimError, Simulation, StepInfo, StepReport,
};

/// Runs `model` from `y0` at `t = 0` to `settings.t_end` with `integrator`,
/// handing the output samples and the accepted steps to `observer`; returns
/// the report and the simulation as it ended (its working model, messages
/// and integrator). An event at `t = 0` that cannot be applied ends the
/// run at once with [`Outcome::Failed`]; a model or state that cannot start
/// a run is an error ([`SimError::Setup`]).
pub fn simulate<const D: usize>(
    model: &Model<D>,
    integrator: Box<dyn Integrator>,
    y0: &[f64],
    settings: RunSettings,
    observer: &mut dyn Observer<D>,
) -> Result<(RunReport, Simulation<D>), SimError> {
    simulate_owned(model.clone(), integrator, y0.to_vec(), settings, observer)
}

/// [`simulate`] of a model and initial state the caller gives away: the run
/// works on the model instead of a copy, and frees `y0` once it has its own
/// state (a large swarm's graph and state are then held once).
pub fn simulate_owned<const D: usize>(
    model: Model<D>,
    integrator: Box<dyn Integrator>,
    y0: Vec<f64>,
    settings: RunSettings,
    observer: &mut dyn Observer<D>,
) -> Result<(RunReport, Simulation<D>), SimError> {
    let (mut sim, started) = Simulation::start(model, integrator, &y0)?;
    drop(y0);
    let report = match started {
        Ok(()) => sim.run(settings, observer),
        Err(e) => sim.report(Outcome::Failed(e)),
    };
    Ok((report, sim))
}
