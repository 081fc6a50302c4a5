//! `skein-node launch` on the real-time clock: one process per agent and a
//! leader process over Zenoh on loopback, each node on its own control
//! timer, faster than real time (`--speed`: simulated seconds per wall
//! second; [`HIERARCHY_12_SPEED`] says why the 12-agent runs go slower
//! than the 4-agent ones). The runs
//! converge and end where the simulator's matching radio model ends
//! (`[comm]` with sampled sensing and extrapolated messages at the
//! beacon rate); killing an AA elects one new AA over the network, and the
//! alliance recovers; SIGTERM makes a node leave cleanly. The runs go one
//! at a time (each starts a process per agent).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use skein_cli::outdir::Target;
use skein_node::launch::load_scenario;

mod common;

const EXE: &str = env!("CARGO_BIN_EXE_skein-node");

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios").join(format!("{name}.toml"))
}

/// One launched run at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The speed of the 12-agent runs. `scripts/realtime-load` measured on
/// the 2-core host (2026-12-25, 11:00): their 14 processes use 0.72 of its
/// cores at speed 2 and 1.25 at speed 5 (start-up included). On a busy
/// host the nodes compute and hear late in wall time, and each wall
/// millisecond is `speed` simulated ones: with two busy loops beside the
/// run, speed 5 missed up to 109 of 2001 ticks per node and ended at
/// velocity errors of 1.6e-9, 5.9e-9 and 6.2e-2 (not converged), where
/// speed 2 missed at most 7 and ended at 1.2e-11 to 2.6e-11 (the
/// simulator: 3.7e-12). A converging run's final error falls
/// exponentially, so a slower convergence shows at t = 40 as orders of
/// magnitude. The 4-agent paper-fig4 ended within 0.2 % of its quiet run
/// at speed 5 under the same load.
const HIERARCHY_12_SPEED: f64 = 2.0;

/// `name` with `t_end` replaced, written into `dir`.
fn cut(name: &str, t_end: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario(name)).unwrap();
    let lines = text.lines().map(|l| if l.starts_with("t_end =") { format!("t_end = {t_end:?}") } else { l.into() });
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, lines.collect::<Vec<String>>().join("\n")).unwrap();
    p
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

fn number(s: &serde_json::Value, key: &str) -> f64 {
    s[key].as_f64().unwrap_or_else(|| panic!("summary.json has no number {key}: {s}"))
}

/// Launches `path` in real time at `speed` into `dir/net` and runs the
/// simulator on it into `dir/sim`; returns both summaries.
fn real_time_and_simulator(path: &Path, dir: &Path, speed: f64) -> (serde_json::Value, serde_json::Value) {
    let (s, built) = load_scenario(path).unwrap();
    let sim = dir.join("sim");
    skein_cli::run::run_to(&s, built, &Target::Exact { path: sim.clone(), force: false }, true).unwrap();
    let net = dir.join("net");
    let out = Command::new(EXE)
        .args(["launch", "--quiet", "--speed", &speed.to_string(), "--out"])
        .arg(&net)
        .arg(path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "launch failed: {stderr}");
    // Every agent ran to the end; late ticks are reported (the benchmark
    // measures deadlines on a quiet machine: `cargo bench --bench nodes`).
    let ends: Vec<&str> = stderr.lines().filter(|l| l.contains(" ticks, ")).collect();
    assert_eq!(ends.len(), s_agents(path), "{stderr}");
    for line in ends {
        let (ticks, missed) = (field_before(line, " ticks,"), field_before(line, " missed"));
        eprintln!("{}", &line[line.find("agent-").unwrap_or(0)..]);
        assert!(missed <= 0.5 * ticks, "a node missed most of its deadlines: {line}");
        // The oldest state used: ordered quantiles, below the staleness
        // (1 s: older states are dropped), and one tick (0.02 s) old or
        // more at some tick: a neighbour sends at most once a tick, and
        // its newest state is a tick old whenever this node computes first.
        let age = |q: &str| field_before(&line[line.find("oldest state used").expect(line)..], &format!(" s{q}"));
        let (p50, p99, max) = (age(" p99"), age(" max"), age(","));
        assert!(0.0 <= p50 && p50 <= p99 && p99 <= max && max < 1.0, "{line}");
        assert!(max >= 0.02 - 1e-9, "{line}");
    }
    (summary(&net), summary(&sim))
}

/// The number of agents of the scenario at `path`.
fn s_agents(path: &Path) -> usize {
    match load_scenario(path).unwrap().1 {
        skein_scenario::scenario::BuiltModel::D2(b) => b.model.n(),
        skein_scenario::scenario::BuiltModel::D3(b) => b.model.n(),
    }
}

/// The number just before `tag` in `line`.
fn field_before(line: &str, tag: &str) -> f64 {
    let head = &line[..line.find(tag).unwrap_or_else(|| panic!("no {tag:?} in {line}"))];
    head.rsplit([' ', ':']).next().unwrap().parse().unwrap()
}

/// Both runs converge (velocity error < 1e-2, every AA within 0.3 of its
/// anchor) and the real-time errors end within 5 % of the simulator's
/// (or 1e-6 where both are at round-off).
fn converge_alike(net: &serde_json::Value, sim: &serde_json::Value) {
    for (what, s) in [("real time", net), ("simulator", sim)] {
        assert!(number(s, "final_max_velocity_error") < 1e-2, "{what}: {s}");
        for e in s["final_aa_position_errors"].as_array().unwrap() {
            assert!(e.as_f64().unwrap() < 0.3, "{what}: AA error {e}");
        }
        assert_eq!(s["collision_count"], 0, "{what}");
    }
    for key in ["final_max_velocity_error", "final_aa_position_error"] {
        let (a, b) = (number(net, key), number(sim, key));
        eprintln!("{key}: real time {a:.6e}, simulator {b:.6e}");
        assert!((a - b).abs() <= 0.05 * b + 1e-6, "{key}: real time {a}, simulator {b}");
    }
}

#[test]
fn paper_fig4_in_real_time_ends_where_the_simulator_does() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (net, sim) = real_time_and_simulator(&scenario("paper-fig4-realtime"), dir.path(), 5.0);
    assert_eq!(net["integrator"], "real-time");
    converge_alike(&net, &sim);
}

/// The same flight with every node placed by the scenario's `[network]`:
/// UDP links (as on a radio) in a full mesh of peers on fixed loopback
/// ports below the ephemeral range, the leader's node among them.
#[test]
fn paper_fig4_in_real_time_over_a_udp_mesh_placed_by_the_scenario() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let port = |k: usize| format!("\"udp/127.0.0.1:{}\"", 17440 + k);
    let node = |k: usize| {
        let earlier: Vec<String> = (0..k).map(port).collect();
        format!("listen = [{}]\nconnect = [{}]\n", port(k), earlier.join(", "))
    };
    let mut network = format!("[network]\nlease_ms = 1000\n[network.recorder]\n{}", node(0));
    for id in 1..=4 {
        network.push_str(&format!("[[network.agents]]\nid = {id}\n{}", node(id)));
    }
    network.push_str(&format!("[network.leader]\n{}", node(5)));
    let text = std::fs::read_to_string(scenario("paper-fig4-realtime")).unwrap();
    let path = dir.path().join("paper-fig4-udp-mesh.toml");
    std::fs::write(&path, format!("{text}\n{network}")).unwrap();
    let (net, sim) = real_time_and_simulator(&path, dir.path(), 5.0);
    converge_alike(&net, &sim);
}

#[test]
fn hierarchy_12_in_real_time_ends_where_the_simulator_does() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (net, sim) = real_time_and_simulator(&scenario("hierarchy-12-realtime"), dir.path(), HIERARCHY_12_SPEED);
    converge_alike(&net, &sim);
}

/// hierarchy-12 through a hub: one Zenoh router placed by the scenario,
/// every node (leader, recorder, the 12 agents) its client, so the router
/// forwards every state (batched: the topology of the benchmark's largest
/// swarms).
#[test]
fn hierarchy_12_in_real_time_through_a_hub_router_placed_by_the_scenario() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let hub = "[\"tcp/127.0.0.1:17450\"]";
    let client = format!("mode = \"client\"\nconnect = {hub}\n");
    let mut network = format!("[network]\n[[network.routers]]\nname = \"hub\"\nlisten = {hub}\n");
    network.push_str(&format!("[network.recorder]\n{client}[network.leader]\n{client}"));
    for id in 1..=12 {
        network.push_str(&format!("[[network.agents]]\nid = {id}\n{client}"));
    }
    let text = std::fs::read_to_string(scenario("hierarchy-12-realtime")).unwrap();
    let path = dir.path().join("hierarchy-12-hub.toml");
    std::fs::write(&path, format!("{text}\n{network}")).unwrap();
    let (net, sim) = real_time_and_simulator(&path, dir.path(), HIERARCHY_12_SPEED);
    converge_alike(&net, &sim);
}

/// The pid of agent `id`'s process of a launch whose parent is `launcher`.
fn agent_pid(launcher: u32, id: usize) -> Option<u32> {
    let out = Command::new("pgrep")
        .args(["-P", &launcher.to_string(), "-f"])
        .arg(format!("agent .*id {id} "))
        .output()
        .ok()?;
    String::from_utf8_lossy(&out.stdout).lines().next()?.trim().parse().ok()
}

/// Launches `path` in real time at `speed`, sends `signal` to agent `id`
/// after `after` of wall time, and returns the launcher's stderr lines and
/// the output folder.
fn launch_and_signal(path: &Path, out: &Path, speed: f64, id: usize, signal: &str, after: Duration) -> Vec<String> {
    let mut child = Command::new(EXE)
        .args(["launch", "--quiet", "--speed", &speed.to_string(), "--out"])
        .arg(out)
        .arg(path)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let launcher = child.id();
    let stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || BufReader::new(stderr).lines().map_while(Result::ok).collect::<Vec<_>>());
    // The run starts once every node is up: wait for the agent, then `after`.
    let start = Instant::now();
    let pid = loop {
        if let Some(p) = agent_pid(launcher, id) {
            break p;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "agent {id} never started");
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(after);
    let status = Command::new("kill").args([signal, &pid.to_string()]).status().unwrap();
    assert!(status.success());
    let status = child.wait().unwrap();
    let lines = reader.join().unwrap();
    assert!(status.success(), "launch failed:\n{}", lines.join("\n"));
    lines
}

#[test]
fn killing_an_aa_elects_one_new_aa_and_its_alliance_recovers() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let path = cut("hierarchy-12-realtime", 40.0, dir.path());
    let out = dir.path().join("net");
    // Agent 1, alliance 1's AA, is killed about 8 s (simulated) into the run.
    let lines = launch_and_signal(&path, &out, HIERARCHY_12_SPEED, 1, "-KILL", Duration::from_millis(5500));
    let log = lines.join("\n");
    // Every survivor of alliance 1 (agents 2, 3, 4) follows the same new AA.
    let (aa, elected) = common::new_aa_of_alliance_1(&lines);
    let gone = lines.iter().find(|l| l.contains("agent-1's liveliness token is gone")).expect(&log);
    eprintln!("AA 1 killed, seen gone at t = {:.3}, agent {aa} elected at t = {elected:.3}", common::time_in(gone));
    assert!(lines.iter().any(|l| l.contains("lost during the run: agent 1")), "{log}");

    common::alliance_1_recovered(&out, aa);
    common::recorder_followed_the_election(&out, aa, 0.0, elected);
}

#[test]
fn sigterm_makes_a_node_leave_and_hold() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let path = cut("paper-fig4-realtime", 20.0, dir.path());
    let out = dir.path().join("net");
    let lines = launch_and_signal(&path, &out, 4.0, 3, "-TERM", Duration::from_secs(2));
    let log = lines.join("\n");
    let left = lines.iter().find(|l| l.contains("agent-3: leaving at")).expect(&log);
    let t_left = common::time_in(left);
    // Every other node heard the leaving message.
    for id in [1, 2, 4] {
        assert!(lines.iter().any(|l| l.contains(&format!("agent-{id}: agent 3 left"))), "agent {id}:\n{log}");
    }
    // Its vehicle holds from then on: agent 3's recorded position no longer moves.
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let rows: Vec<(f64, f64, f64, f64)> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[1] == "3")
        .map(|f| (f[0].parse().unwrap(), f[3].parse().unwrap(), f[4].parse().unwrap(), f[5].parse().unwrap()))
        .filter(|r: &(f64, f64, f64, f64)| r.0 > t_left + 0.5)
        .collect();
    assert!(rows.len() > 10, "agent 3 left at {t_left}: too late in the run");
    let (x0, y0) = (rows[0].1, rows[0].2);
    for r in &rows {
        assert!((r.1 - x0).abs() < 1e-9 && (r.2 - y0).abs() < 1e-9, "agent 3 moved after leaving: {r:?}");
        assert!(r.3.abs() < 1e-9, "agent 3 has velocity after leaving: {r:?}");
    }
}

/// The failover preset's `[[events]] fail = [1]` at 15 s: agent 1's node
/// leaves at that time, and agents 2, 3 and 4 elect one new AA among
/// themselves within a few ticks (the simulator elects at the instant).
#[test]
fn a_scheduled_failure_is_acted_out_by_its_node() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../skein-scenario/presets/failover.toml");
    let out = Command::new(EXE)
        .args(["launch", "--quiet", "--speed", &HIERARCHY_12_SPEED.to_string(), "--out"])
        .arg(dir.path().join("net"))
        .arg(&path)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{log}");
    let left = log.lines().find(|l| l.contains("agent-1: leaving at")).expect(&log);
    assert!(left.contains("t = 15.000") && left.contains("scheduled failure"), "{left}");
    let lines: Vec<&str> = log.lines().collect();
    let (aa, elected) = common::new_aa_of_alliance_1(&lines);
    assert!((15.0..15.5).contains(&elected), "first election at t = {elected}");
    eprintln!("failover in real time: agent {aa} elected ({left})");
    common::recorder_followed_the_election(&dir.path().join("net"), aa, 15.0, elected);
}
