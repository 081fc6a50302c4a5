//! # Nodes: one agent, or the recorder, of a lockstep run
//!
//! [`run_agent`] runs one agent's node: it builds the scenario (every node
//! reads the same file), keeps its own rows of the initial state, and steps
//! a core [`skein_core::simulate::Simulation`] whose integrator is a
//! [`LockstepRk4`] on the node's [`Endpoint`]. [`record`] runs the recorder:
//! a node that owns no agent, assembles every state from the network and
//! writes the output folder by skein-cli's own writer
//! ([`skein_cli::run::run_to`]), so the folder is the one `skein run`
//! writes and `skein plot`, `view` and `analyze` read it unchanged.

use std::time::Duration;

use anyhow::{Result, anyhow, bail};
use skein_cli::outdir::{Placed, Target};
use skein_cli::run::Summary;
use skein_core::simulate::{Observer, RunReport, simulate};
use skein_core::topology::TopologyMode;
use skein_scenario::scenario::{Built, BuiltModel, IntegratorKind, Scenario};

use crate::bus::Endpoint;
use crate::lockstep::{Lockstep, LockstepRk4, Tag, TagKeeper, initial_state};

/// How a node joins a lockstep run.
#[derive(Debug, Clone)]
pub struct NodeOptions {
    /// The swarm's name in key expressions (`skein/<swarm>/…`).
    pub swarm: String,
    /// Longest wait for one round ([`Lockstep::deadline`]).
    pub deadline: Duration,
}

/// The fixed step of a scenario that lockstep can run, or why it cannot:
/// it needs `integrator = "rk4"`, a fixed topology (module docs of
/// [`crate::lockstep`]) and point-mass agents (a node's vehicle is the
/// double integrator: a quadrotor scenario runs in `skein run` and Python,
/// docs/vehicles.md).
pub fn lockstep_dt(scenario: &Scenario, built: &BuiltModel) -> Result<f64> {
    if scenario.vehicle_models().contains(&skein_core::vehicle::VehicleModel::Quadrotor) {
        bail!(
            "{}: vehicle.model: a node flies its agent as a point mass (the double integrator); \
             quadrotors (docs/vehicles.md) fly in `skein run` and from Python, not yet on nodes",
            scenario.origin
        );
    }
    if scenario.sim.integrator != IntegratorKind::Rk4 {
        bail!(
            "{}: sim.integrator: lockstep runs need the fixed-step \"rk4\" (found {:?}); \
             every stage is one network round",
            scenario.origin,
            scenario.sim.integrator
        );
    }
    let proximity = match built {
        BuiltModel::D2(b) => matches!(b.model.topology.mode, TopologyMode::Proximity(_)),
        BuiltModel::D3(b) => matches!(b.model.topology.mode, TopologyMode::Proximity(_)),
    };
    if proximity {
        bail!(
            "{}: topology.mode: lockstep runs need a fixed topology (a proximity graph switches on \
             crossings located on every agent's dense output)",
            scenario.origin
        );
    }
    Ok(scenario.sim.dt)
}

/// The number of agents of a built scenario.
pub fn agent_count(built: &BuiltModel) -> usize {
    match built {
        BuiltModel::D2(b) => b.model.n(),
        BuiltModel::D3(b) => b.model.n(),
    }
}

/// The dimension of a built scenario.
pub fn dim(built: &BuiltModel) -> usize {
    match built {
        BuiltModel::D2(_) => 2,
        BuiltModel::D3(_) => 3,
    }
}

/// Runs agent `agent` (0-based) of the scenario on `endpoint` to the end
/// of the run; returns the run's report as this node saw it.
pub fn run_agent(
    scenario: &Scenario,
    built: BuiltModel,
    agent: usize,
    endpoint: Box<dyn Endpoint>,
    opts: &NodeOptions,
) -> Result<RunReport> {
    let dt = lockstep_dt(scenario, &built)?;
    match built {
        BuiltModel::D2(b) => agent_dim::<2>(b, dt, agent, endpoint, opts),
        BuiltModel::D3(b) => agent_dim::<3>(b, dt, agent, endpoint, opts),
    }
}

fn agent_dim<const D: usize>(
    built: Built<D>,
    dt: f64,
    agent: usize,
    endpoint: Box<dyn Endpoint>,
    opts: &NodeOptions,
) -> Result<RunReport> {
    let Built { model, y0, settings, .. } = built;
    let n = model.n();
    if agent >= n {
        bail!("--agent {}: the scenario has agents 1..={n}", agent + 1);
    }
    let mut net = Lockstep::new(endpoint, &opts.swarm, n, D, Some(agent), Tag::of(&model, agent));
    net.deadline = opts.deadline;
    let (tag, failure) = (net.tag(), net.failure());
    let y0 = initial_state(&mut net, &y0).map_err(|e| anyhow!("agent {}: initial state: {e}", agent + 1))?;
    let mut keeper = TagKeeper { agent, tag };
    let integrator = Box::new(LockstepRk4::new(dt, net));
    let (report, _sim) = simulate(&model, integrator, &y0, settings, &mut keeper)?;
    if let Some(why) = failure.lock().unwrap_or_else(|e| e.into_inner()).take() {
        bail!("agent {}: {why}", agent + 1);
    }
    Ok(report)
}

/// Runs the recorder on `endpoint`: assembles every agent's state and
/// writes the output folder into `target` exactly as `skein run` does.
pub fn record(
    scenario: &Scenario,
    built: BuiltModel,
    endpoint: Box<dyn Endpoint>,
    opts: &NodeOptions,
    target: &Target,
    quiet: bool,
) -> Result<(Summary, Placed)> {
    let dt = lockstep_dt(scenario, &built)?;
    let (rebuilt, failure) = match built {
        BuiltModel::D2(b) => recorder_built::<2>(b, dt, endpoint, opts).map(|(b, f)| (BuiltModel::D2(b), f))?,
        BuiltModel::D3(b) => recorder_built::<3>(b, dt, endpoint, opts).map(|(b, f)| (BuiltModel::D3(b), f))?,
    };
    let placed = skein_cli::run::run_to(scenario, rebuilt, target, quiet)?;
    if let Some(why) = failure.lock().unwrap_or_else(|e| e.into_inner()).take() {
        bail!("recorder: {why} (the output folder {} holds the run up to there)", placed.1.path().display());
    }
    Ok(placed)
}

/// The recorder's run of the scenario, handing samples to `observer`
/// instead of writing a folder (tests compare it with the simulator's).
pub fn record_with<const D: usize>(
    built: Built<D>,
    dt: f64,
    endpoint: Box<dyn Endpoint>,
    opts: &NodeOptions,
    observer: &mut dyn Observer<D>,
) -> Result<RunReport> {
    let (Built { model, y0, integrator, settings }, failure) = recorder_built(built, dt, endpoint, opts)?;
    let (report, _sim) = simulate(&model, integrator, &y0, settings, observer)?;
    if let Some(why) = failure.lock().unwrap_or_else(|e| e.into_inner()).take() {
        bail!("recorder: {why}");
    }
    Ok(report)
}

type Failure = std::sync::Arc<std::sync::Mutex<Option<String>>>;

/// The scenario's build with the recorder's integrator and the initial
/// state from the network.
fn recorder_built<const D: usize>(
    built: Built<D>,
    dt: f64,
    endpoint: Box<dyn Endpoint>,
    opts: &NodeOptions,
) -> Result<(Built<D>, Failure)> {
    let Built { model, y0, settings, .. } = built;
    let n = model.n();
    let tag = Tag { role: "follower", alliance: 1, slot: None };
    let mut net = Lockstep::new(endpoint, &opts.swarm, n, D, None, tag);
    net.deadline = opts.deadline;
    let failure = net.failure();
    let y0 = initial_state(&mut net, &y0).map_err(|e| anyhow!("recorder: initial state: {e}"))?;
    let integrator = Box::new(LockstepRk4::new(dt, net));
    Ok((Built { model, y0, integrator, settings }, failure))
}

/// Runs the recorder of a real-time run on `endpoint` (the payloads
/// `stash` already taken from it), on `clock`: records the swarm as heard
/// ([`crate::realtime::Feed`], at most `1 / rate` s between states) into
/// `target` with `skein run`'s writer; `lease` is the links' lease. The
/// radio is the real network, so the recorder's model has no `[comm]`
/// emulation.
#[allow(clippy::too_many_arguments)]
pub fn record_realtime(
    scenario: &Scenario,
    built: BuiltModel,
    endpoint: Box<dyn Endpoint>,
    stash: std::collections::VecDeque<(String, Vec<u8>)>,
    clock: crate::realtime::Clock,
    rate: f64,
    lease: std::time::Duration,
    target: &Target,
    quiet: bool,
) -> Result<(Summary, Placed)> {
    use skein_scenario::scenario::Built;
    fn feed<const D: usize>(
        b: Built<D>,
        endpoint: Box<dyn Endpoint>,
        stash: std::collections::VecDeque<(String, Vec<u8>)>,
        clock: crate::realtime::Clock,
        rate: f64,
        lease: std::time::Duration,
    ) -> Built<D> {
        let Built { mut model, y0, settings, .. } = b;
        model.comm = None;
        // The network elects the AAs (the feed reports them), not the model.
        model.formation.takeover_delay = f64::INFINITY;
        let n = model.n();
        let aas: Vec<usize> = model.structure.alliances().iter().map(|a| a.aa).collect();
        let dt = 1.0 / rate;
        let integrator =
            Box::new(crate::realtime::Feed::new(endpoint, stash, clock, n, D, dt, settings.t_end, &aas, lease));
        Built { model, y0, integrator, settings }
    }
    let rebuilt = match built {
        BuiltModel::D2(b) => BuiltModel::D2(feed(b, endpoint, stash, clock, rate, lease)),
        BuiltModel::D3(b) => BuiltModel::D3(feed(b, endpoint, stash, clock, rate, lease)),
    };
    skein_cli::run::run_to(scenario, rebuilt, target, quiet)
}
