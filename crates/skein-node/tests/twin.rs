//! The lockstep twin equals the simulator bit for bit: every agent in its
//! own thread, exchanging encoded messages through the in-memory bus, and
//! a recorder that assembles the run, against `Simulation` in one process.

use std::ops::ControlFlow;
use std::path::Path;
use std::time::Duration;

use skein_core::simulate::{Observer, Sample, simulate};
use skein_node::bus::{Endpoint, MemoryBus};
use skein_node::node::{NodeOptions, lockstep_dt, record, record_with, run_agent};
use skein_scenario::scenario::{BuiltModel, Scenario};
use skein_scenario::validate::{ValidateOptions, validate};

fn load(name: &str) -> (Scenario, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios").join(format!("{name}.toml"));
    let text = std::fs::read_to_string(&path).unwrap();
    let origin = path.display().to_string();
    let v = validate(&text, &origin, &ValidateOptions::default()).into_result().unwrap();
    (v.scenario, text)
}

fn build(s: &Scenario) -> BuiltModel {
    s.build_model().unwrap()
}

/// Every output sample's time and state, as bits.
#[derive(Default)]
struct Bits(Vec<(u64, Vec<u64>)>);

impl<const D: usize> Observer<D> for Bits {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        self.0.push((s.t.to_bits(), s.y.iter().map(|v| v.to_bits()).collect()));
        ControlFlow::Continue(())
    }
}

fn opts() -> NodeOptions {
    NodeOptions { swarm: "twin".into(), deadline: Duration::from_secs(30) }
}

/// Starts one thread per agent on the endpoints `1..`; returns their handles.
fn spawn_agents(name: &str, endpoints: Vec<skein_node::bus::MemoryEndpoint>) -> Vec<std::thread::JoinHandle<()>> {
    endpoints
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            let name = name.to_string();
            std::thread::spawn(move || {
                let (s, _) = load(&name);
                let e: Box<dyn Endpoint> = Box::new(e);
                run_agent(&s, build(&s), i, e, &opts()).unwrap();
            })
        })
        .collect()
}

fn twin_equals_simulator(name: &str) {
    let (s, _) = load(name);
    let BuiltModel::D2(direct) = build(&s) else { panic!("2-D") };
    let mut want = Bits::default();
    simulate(&direct.model, direct.integrator, &direct.y0, direct.settings, &mut want).unwrap();

    let n = direct.model.n();
    let mut endpoints = MemoryBus::endpoints(n + 1);
    let recorder = endpoints.remove(0);
    let agents = spawn_agents(name, endpoints);
    let BuiltModel::D2(b) = build(&s) else { panic!("2-D") };
    let dt = lockstep_dt(&s, &build(&s)).unwrap();
    let mut got = Bits::default();
    record_with(b, dt, Box::new(recorder), &opts(), &mut got).unwrap();
    for a in agents {
        a.join().unwrap();
    }
    assert_eq!(got.0.len(), want.0.len(), "{name}: sample count");
    for (k, (g, w)) in got.0.iter().zip(&want.0).enumerate() {
        assert!(g == w, "{name}: sample {k} at t = {} differs", f64::from_bits(w.0));
    }
}

#[test]
fn a_quadrotor_scenario_is_refused_not_flown_as_point_masses() {
    let (mut s, _) = load("paper-fig4-rk4");
    s.vehicle = Some(skein_scenario::vehicle::VehicleSection {
        model: skein_scenario::vehicle::VehicleModelKey::Quadrotor,
        ..Default::default()
    });
    let e = lockstep_dt(&s, &build(&s)).unwrap_err().to_string();
    assert!(e.contains("vehicle.model") && e.contains("point mass"), "{e}");
}

#[test]
fn paper_fig4_rk4_ideal() {
    twin_equals_simulator("paper-fig4-rk4");
}

#[test]
fn paper_fig4_rk4_radio_latency_and_loss() {
    twin_equals_simulator("paper-fig4-rk4-radio");
}

#[test]
fn hierarchy_12_rk4_ideal() {
    twin_equals_simulator("hierarchy-12-rk4");
}

#[test]
fn hierarchy_12_rk4_radio_latency_and_loss() {
    twin_equals_simulator("hierarchy-12-rk4-radio");
}

/// The recorder writes the folder `skein run` writes: trajectory.csv and
/// metrics.csv byte for byte.
#[test]
fn recorder_folder_equals_skein_run() {
    let name = "paper-fig4-rk4-radio";
    let (s, _) = load(name);
    let dir = tempfile::tempdir().unwrap();
    let (sim_dir, net_dir) = (dir.path().join("sim"), dir.path().join("net"));
    let exact = |p: &Path| skein_cli::outdir::Target::Exact { path: p.to_path_buf(), force: false };
    skein_cli::run::run_to(&s, build(&s), &exact(&sim_dir), true).unwrap();

    let n = s.agent_count();
    let mut endpoints = MemoryBus::endpoints(n + 1);
    let recorder = endpoints.remove(0);
    let agents = spawn_agents(name, endpoints);
    let (summary, _) = record(&s, build(&s), Box::new(recorder), &opts(), &exact(&net_dir), true).unwrap();
    for a in agents {
        a.join().unwrap();
    }
    assert_eq!(summary.status, "ok");
    for f in ["trajectory.csv", "metrics.csv"] {
        let (a, b) = (std::fs::read(sim_dir.join(f)).unwrap(), std::fs::read(net_dir.join(f)).unwrap());
        assert!(a.len() > 1000, "{f}: {} bytes", a.len());
        assert!(a == b, "{f} differs");
    }
}

/// A node that never answers makes the others fail at the deadline with
/// its id, in bounded time, instead of hanging.
#[test]
fn a_silent_agent_is_lost_at_the_deadline() {
    let name = "paper-fig4-rk4";
    let (s, _) = load(name);
    let n = s.agent_count();
    let mut endpoints = MemoryBus::endpoints(n + 1);
    let recorder = endpoints.remove(0);
    let silent = endpoints.pop().unwrap(); // agent n never runs
    let handles: Vec<_> = endpoints
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            std::thread::spawn(move || {
                let (s, _) = load(name);
                let o = NodeOptions { deadline: Duration::from_millis(300), ..opts() };
                run_agent(&s, build(&s), i, Box::new(e), &o).unwrap_err().to_string()
            })
        })
        .collect();
    let o = NodeOptions { deadline: Duration::from_millis(300), ..opts() };
    let BuiltModel::D2(b) = build(&s) else { panic!("2-D") };
    let e = record_with(b, 0.01, Box::new(recorder), &o, &mut Bits::default()).unwrap_err().to_string();
    assert!(e.contains(&format!("agent(s) {n} missed the deadline")), "{e}");
    for h in handles {
        let e = h.join().unwrap();
        assert!(e.contains(&format!("{n} missed the deadline")), "{e}");
    }
    drop(silent);
}
