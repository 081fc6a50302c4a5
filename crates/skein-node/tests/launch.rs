//! `skein-node launch --lockstep`: one OS process per agent over Zenoh on
//! loopback, and the folder it records equals `skein run`'s: the same
//! `trajectory.csv` and `metrics.csv` bytes, and a summary that `skein`
//! reads back. The runs go one at a time (each starts a process per agent).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use skein_cli::outdir::Target;
use skein_node::launch::load_scenario;

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios").join(format!("{name}.toml"))
}

/// One launched run at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Launches scenario `name` (cut to `t_end` if given) and compares its
/// folder with `skein run`'s.
fn launched_equals_skein_run(name: &str, t_end: Option<f64>) {
    launched_with_equals_skein_run(name, t_end, &[]);
}

/// [`launched_equals_skein_run`] with `extra` arguments to `launch`.
fn launched_with_equals_skein_run(name: &str, t_end: Option<f64>, extra: &[&str]) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let path = match t_end {
        None => scenario(name),
        Some(t) => {
            let text = std::fs::read_to_string(scenario(name)).unwrap();
            let cut =
                text.lines().map(|l| if l.starts_with("t_end =") { format!("t_end = {t:?}") } else { l.to_string() });
            let p = dir.path().join(format!("{name}.toml"));
            std::fs::write(&p, cut.collect::<Vec<_>>().join("\n")).unwrap();
            p
        }
    };
    let summary = launch_equals_skein_run(&path, dir.path(), extra);
    assert_eq!(summary["status"], "ok");
    assert_eq!(summary["integrator"], "rk4");
}

/// Runs `path` with `skein run` into `dir/sim` and launches it in
/// lockstep with `extra` arguments into `dir/net`; checks that both write
/// the same `trajectory.csv` and `metrics.csv` bytes and returns the
/// launched run's summary.
fn launch_equals_skein_run(path: &Path, dir: &Path, extra: &[&str]) -> serde_json::Value {
    let (sim, net) = (dir.join("sim"), dir.join("net"));
    let (s, built) = load_scenario(path).unwrap();
    skein_cli::run::run_to(&s, built, &Target::Exact { path: sim.clone(), force: false }, true).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_skein-node"))
        .args(["launch", "--lockstep", "--quiet"])
        .args(extra)
        .arg("--out")
        .arg(&net)
        .arg(path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{}: launch failed: {stderr}", path.display());
    for f in ["trajectory.csv", "metrics.csv"] {
        let (a, b) = (std::fs::read(sim.join(f)).unwrap(), std::fs::read(net.join(f)).unwrap());
        assert!(a.len() > 10_000, "{f}: {} bytes", a.len());
        assert!(a == b, "{}: {f} differs between skein run and launch", path.display());
    }
    serde_json::from_slice(&std::fs::read(net.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn paper_fig4_over_processes_ideal() {
    launched_equals_skein_run("paper-fig4-rk4", None);
}

#[test]
fn paper_fig4_over_processes_radio() {
    launched_equals_skein_run("paper-fig4-rk4-radio", None);
}

/// The first 8 s of the 40 (13 processes and about 5 rounds a step take
/// minutes on a loaded 2-core machine; tests/twin.rs runs all 40 s in one
/// process).
#[test]
fn hierarchy_12_over_processes_radio() {
    launched_equals_skein_run("hierarchy-12-rk4-radio", Some(8.0));
}

/// The second topology that works: a Zenoh router per alliance, the
/// alliance's agents its clients, the routers connected to each other, the
/// recorder a client of the first. Every message between alliances crosses
/// two routers, and the run is still `skein run`'s to the byte.
#[test]
fn hierarchy_12_through_a_router_per_alliance() {
    launched_with_equals_skein_run("hierarchy-12-rk4-radio", Some(4.0), &["--routers"]);
}

/// paper-fig4-rk4 cut to 10 s with `network` appended, in `dir`.
fn fig4_with_network(dir: &Path, network: &str) -> PathBuf {
    let text = std::fs::read_to_string(scenario("paper-fig4-rk4")).unwrap();
    let cut = text.replace("t_end = 50.0", "t_end = 10.0");
    let p = dir.join("paper-fig4-network.toml");
    std::fs::write(&p, format!("{cut}\n{network}")).unwrap();
    p
}

/// A full mesh of peers placed by `[network]` on fixed loopback ports
/// (below the ephemeral range, so that no free port the other tests pick
/// collides): each node listens on its own port and connects to the nodes
/// before it. The agents read their links from the file (launch passes
/// none), and the run is `skein run`'s to the byte.
#[test]
fn a_full_mesh_placed_by_the_scenario() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let mut network = String::from(
        "[network]\nswarm = \"mesh-test\"\nlease_ms = 2000\n[network.recorder]\nlisten = [\"tcp/127.0.0.1:17410\"]\n",
    );
    for id in 1..=4 {
        let earlier: Vec<String> = (0..id).map(|k| format!("\"tcp/127.0.0.1:{}\"", 17410 + k)).collect();
        network.push_str(&format!(
            "[[network.agents]]\nid = {id}\nlisten = [\"tcp/127.0.0.1:{}\"]\nconnect = [{}]\n",
            17410 + id,
            earlier.join(", ")
        ));
    }
    launch_equals_skein_run(&fig4_with_network(dir.path(), &network), dir.path(), &[]);
}

/// Two routers placed by `[network]`, connected to each other; agents 1–2
/// and the recorder are clients of the first, agents 3–4 of the second:
/// every message between the halves crosses both routers.
#[test]
fn routers_placed_by_the_scenario() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = ("tcp/127.0.0.1:17421", "tcp/127.0.0.1:17422");
    let mut network = format!(
        "[network]\n[[network.routers]]\nname = \"west\"\nlisten = [\"{a}\"]\n\
         [[network.routers]]\nname = \"east\"\nlisten = [\"{b}\"]\nconnect = [\"{a}\"]\n\
         [network.recorder]\nmode = \"client\"\nconnect = [\"{a}\"]\n"
    );
    for id in 1..=4 {
        let router = if id <= 2 { a } else { b };
        network.push_str(&format!("[[network.agents]]\nid = {id}\nmode = \"client\"\nconnect = [\"{router}\"]\n"));
    }
    launch_equals_skein_run(&fig4_with_network(dir.path(), &network), dir.path(), &[]);
}

/// A `[network]` that places some nodes only, or an option that places
/// them too, is refused before any process starts; so is an agent with no
/// endpoint from either.
#[test]
fn a_partial_placement_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let network = "[network]\n[network.recorder]\nlisten = [\"tcp/127.0.0.1:17430\"]\n\
                   [[network.agents]]\nid = 1\nlisten = [\"tcp/127.0.0.1:17431\"]\n";
    let path = fig4_with_network(dir.path(), network);
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_skein-node")).args(args).arg(&path).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = run(&["launch", "--lockstep"]);
    assert!(e.contains("add [[network.agents]] id = 2, [[network.agents]] id = 3, [[network.agents]] id = 4"), "{e}");
    let e = run(&["launch", "--lockstep", "--routers"]);
    assert!(e.contains("--routers: the [network] section of") && e.contains("places every node"), "{e}");
    let e = run(&["agent", "--id", "3", "--scenario"]);
    assert!(e.contains("agent 3: no endpoint") && e.contains("[[network.agents]] id = 3"), "{e}");
}

/// A scenario lockstep cannot run is refused before any process starts.
#[test]
fn an_adaptive_integrator_is_refused() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../skein-scenario/presets/paper-fig4.toml");
    let out =
        Command::new(env!("CARGO_BIN_EXE_skein-node")).args(["launch", "--lockstep"]).arg(&path).output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("sim.integrator") && stderr.contains("rk4"), "{stderr}");
    // Real time takes any integrator, but not an impossible rate or speed.
    for (flag, value) in [("--rate", "0"), ("--speed", "nan"), ("--speed", "-1")] {
        let out = Command::new(env!("CARGO_BIN_EXE_skein-node"))
            .args(["launch", &format!("{flag}={value}")])
            .arg(scenario("paper-fig4-rk4"))
            .output()
            .unwrap();
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(flag) && stderr.contains("expected a number"), "{stderr}");
    }
    // Nor a proximity graph (it switches on every agent's exact position).
    let proximity = Path::new(env!("CARGO_MANIFEST_DIR")).join("../skein-scenario/presets/proximity-2x6.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_skein-node")).arg("launch").arg(&proximity).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("topology.mode"));
}

/// A `--base-port` whose block passes port 65535 is refused, naming the
/// last port it would need: the recorder and 4 agents from 65533 up, or
/// with `--routers` one router more (paper-fig4's one alliance).
#[test]
fn a_base_port_too_high_for_the_swarm_is_refused() {
    for (extra, want) in
        [(None, "5 nodes need ports up to 65537"), (Some("--routers"), "5 nodes and 1 router need ports up to 65538")]
    {
        let out = Command::new(env!("CARGO_BIN_EXE_skein-node"))
            .args(["launch", "--lockstep", "--quiet", "--base-port", "65533"])
            .args(extra)
            .arg(scenario("paper-fig4-rk4"))
            .output()
            .unwrap();
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains("--base-port 65533") && stderr.contains(want), "{stderr}");
    }
}
