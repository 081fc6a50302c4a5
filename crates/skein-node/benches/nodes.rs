//! The real-time node's costs on this machine, printed (docs/network.md
//! §Cost of real time):
//!
//! 1. message latency publish → receive over loopback TCP between two
//!    Zenoh sessions (p50, p99), with and without authentication (Ed25519
//!    signatures checked at the receiver);
//! 2. control-loop jitter at 50 Hz: the lateness quantiles of the ticks of
//!    a launched paper-fig4 at `--speed 1`;
//! 3. the largest swarm of node processes that holds 20 Hz with every
//!    node meeting every deadline, with authentication off and on, and the
//!    CPU per node, in two topologies: a full mesh of peers, and a hub
//!    (one Zenoh router, every node its client: the `[network]` section
//!    of docs/deployment.md).
//!
//! Run: `cargo bench -p skein-node --bench nodes` (a few minutes; set
//! `SKEIN_BENCH_NODES=10,20,40` to choose the swarm sizes tried and
//! `SKEIN_BENCH_TOPOLOGY=hub` to try one topology).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use skein_node::auth::{self, Policy};
use skein_node::bus::Endpoint;
use skein_node::zenoh_bus::{ZenohEndpoint, ZenohOptions};

const EXE: &str = env!("CARGO_BIN_EXE_skein-node");

fn main() {
    let dir = tempfile::tempdir().unwrap();
    latency(dir.path(), false);
    latency(dir.path(), true);
    jitter(dir.path());
    let sizes: Vec<usize> = std::env::var("SKEIN_BENCH_NODES")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![10, 25, 35, 50, 75, 100, 150]);
    let topologies: Vec<Topology> = std::env::var("SKEIN_BENCH_TOPOLOGY")
        .unwrap_or_else(|_| "mesh,hub".into())
        .split(',')
        .filter_map(|t| match t.trim() {
            "mesh" => Some(Topology::Mesh),
            "hub" => Some(Topology::Hub),
            _ => None,
        })
        .collect();
    for &topology in &topologies {
        for keys in [false, true] {
            let mut largest = 0;
            for &n in &sizes {
                match swarm(dir.path(), n, keys, topology) {
                    Some(true) => largest = largest.max(n),
                    Some(false) => break,
                    None => break,
                }
            }
            println!(
                "largest swarm at 20 Hz with every deadline met ({}, auth {}): {largest} nodes of {sizes:?} tried",
                topology.name(),
                if keys { "on" } else { "off" }
            );
        }
    }
}

/// How the swarm's nodes are linked.
#[derive(Clone, Copy, PartialEq)]
enum Topology {
    /// `launch`'s default: every node a peer of every other.
    Mesh,
    /// One Zenoh router, every node (leader, recorder, agents) its client.
    Hub,
}

impl Topology {
    fn name(self) -> &'static str {
        match self {
            Topology::Mesh => "full mesh",
            Topology::Hub => "hub router",
        }
    }
}

fn free_port() -> u16 {
    skein_node::ports::free_ports(1).unwrap()
}

/// Publish → receive latency between two sessions on loopback.
fn latency(dir: &Path, sealed: bool) {
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let a_opts = ZenohOptions { listen: vec![ep.clone()], ..ZenohOptions::default() };
    let b_opts = ZenohOptions { connect: vec![ep], ..ZenohOptions::default() };
    let a: Box<dyn Endpoint> = Box::new(ZenohEndpoint::open(&a_opts, "lat", "agent-1").unwrap());
    let b: Box<dyn Endpoint> = Box::new(ZenohEndpoint::open(&b_opts, "lat", "agent-2").unwrap());
    let (mut a, mut b) = if sealed {
        let keys = dir.join("lat-keys");
        if !keys.exists() {
            let ok = Command::new(EXE)
                .args(["keys", "gen", "--swarm", "lat", "--agents", "2", "--out"])
                .arg(&keys)
                .status()
                .unwrap();
            assert!(ok.success());
        }
        (
            auth::seal_from_dir(a, &keys, "lat", "agent-1", 2, Policy::real_time()).unwrap().0,
            auth::seal_from_dir(b, &keys, "lat", "agent-2", 2, Policy::real_time()).unwrap().0,
        )
    } else {
        (a, b)
    };
    std::thread::sleep(Duration::from_millis(500));
    let key = skein_node::wire::state_key("lat", 1);
    let msg = |seq: u64| {
        skein_node::wire::encode(&skein_node::wire::Message::State(skein_node::wire::StateMsg {
            version: skein_node::wire::FORMAT_VERSION,
            id: 1,
            seq,
            step: seq,
            stage: skein_node::wire::stage::BEACON,
            t: seq as f64 * 0.01,
            x: vec![1.0, 2.0],
            v: vec![0.5, 0.5],
            role: "follower".into(),
            alliance: 1,
            slot: None,
        }))
    };
    let mut samples = Vec::new();
    for seq in 0..2000u64 {
        let start = Instant::now();
        a.publish(&key, msg(seq)).unwrap();
        if b.recv(Duration::from_secs(1)).unwrap().is_some() {
            samples.push(start.elapsed().as_secs_f64() * 1e6);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    samples.sort_by(f64::total_cmp);
    let q = |p: f64| samples[((samples.len() - 1) as f64 * p) as usize];
    println!(
        "latency publish -> receive, loopback TCP, auth {}: p50 {:.0} us, p99 {:.0} us ({} of 2000 received)",
        if sealed { "on (Ed25519)" } else { "off" },
        q(0.5),
        q(0.99),
        samples.len()
    );
}

/// The children's CPU time so far (s): utime + stime of waited-for
/// descendants, from /proc/self/stat.
fn children_cpu() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    // Fields 16 and 17 of stat(5) (cutime, cstime) are 13 and 14 after ')'.
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(13) + ticks(14)) / 100.0
}

/// The lateness quantiles at 50 Hz, from a launched paper-fig4 at speed 1.
fn jitter(dir: &Path) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/paper-fig4-realtime.toml");
    let text = std::fs::read_to_string(src).unwrap();
    let cut: Vec<String> =
        text.lines().map(|l| if l.starts_with("t_end =") { "t_end = 20.0".into() } else { l.to_string() }).collect();
    let path = dir.join("jitter.toml");
    std::fs::write(&path, cut.join("\n")).unwrap();
    let (lines, _) = launch(&path, &dir.join("jitter-out"), 1.0, 50.0, None);
    let p99: Vec<f64> = lines.iter().filter_map(|l| after(l, "p99 ")).collect();
    let max: Vec<f64> = lines.iter().filter_map(|l| after(l, "max ")).collect();
    let missed: f64 = lines.iter().filter_map(|l| before(l, " missed")).sum();
    println!(
        "control-loop lateness at 50 Hz (paper-fig4, 4 agent processes, 20 s): p99 {:.3} ms (worst node), max {:.3} ms, {missed} deadlines missed",
        p99.iter().copied().fold(0.0, f64::max),
        max.iter().copied().fold(0.0, f64::max)
    );
}

/// The number after `tag` in `line` (up to a space).
fn after(line: &str, tag: &str) -> Option<f64> {
    let at = line.find(tag)? + tag.len();
    line[at..].split(' ').next()?.parse().ok()
}

/// The number just before `tag` in `line`.
fn before(line: &str, tag: &str) -> Option<f64> {
    let head = &line[..line.find(tag)?];
    head.rsplit([' ', ':']).next()?.parse().ok()
}

/// Launches `path` in real time; returns the agents' last lines and the
/// wall time.
fn launch(path: &Path, out: &Path, speed: f64, rate: f64, keys: Option<&Path>) -> (Vec<String>, f64) {
    let start = Instant::now();
    let mut cmd = Command::new(EXE);
    cmd.args(["launch", "--quiet", "--force", "--speed", &speed.to_string(), "--rate", &rate.to_string()]);
    if let Some(k) = keys {
        cmd.arg("--keys").arg(k);
    }
    let o = cmd.arg("--out").arg(out).arg(path).output().unwrap();
    let wall = start.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    if !o.status.success() {
        eprintln!("launch of {} failed: {}", path.display(), stderr.lines().last().unwrap_or(""));
    }
    (stderr.lines().filter(|l| l.contains(" ticks, ")).map(String::from).collect(), wall)
}

/// A swarm of `n` agents in alliances of 5 (a chain with chords in each),
/// flown for 10 s at 20 Hz; `Some(true)` if every node met every deadline.
fn swarm(dir: &Path, n: usize, keys: bool, topology: Topology) -> Option<bool> {
    let name = format!("nodes-{n}");
    let path = dir.join(format!("{name}.toml"));
    let mut text = scenario(&name, n);
    if topology == Topology::Hub {
        text += &hub(n, free_port());
    }
    std::fs::write(&path, text).unwrap();
    let key_dir: Option<PathBuf> = keys.then(|| dir.join(format!("{name}-keys")));
    if let Some(k) = &key_dir
        && !k.exists()
    {
        let ok = Command::new(EXE)
            .args(["keys", "gen", "--swarm", &name, "--agents", &n.to_string(), "--out"])
            .arg(k)
            .status()
            .unwrap();
        assert!(ok.success());
    }
    let cpu0 = children_cpu();
    let (lines, wall) = launch(&path, &dir.join(format!("{name}-out")), 1.0, 20.0, key_dir.as_deref());
    let cpu = children_cpu() - cpu0;
    if lines.len() < n {
        println!(
            "{n} nodes ({}, auth {}): only {} of {n} agents finished",
            topology.name(),
            if keys { "on" } else { "off" },
            lines.len()
        );
        return None;
    }
    let missed: f64 = lines.iter().filter_map(|l| before(l, " missed")).sum();
    let ticks: f64 = lines.iter().filter_map(|l| before(l, " ticks,")).sum();
    let p99 = lines.iter().filter_map(|l| after(l, "p99 ")).fold(0.0, f64::max);
    println!(
        "{n} nodes at 20 Hz ({}, auth {}): {missed} of {ticks} ticks late, worst p99 lateness {p99:.2} ms, \
         CPU {:.1} % of one core per node ({wall:.1} s wall with start-up)",
        topology.name(),
        if keys { "on" } else { "off" },
        100.0 * cpu / (n as f64 + 2.0) / 10.0
    );
    Some(missed == 0.0)
}

/// The `[network]` section of a hub: one router on loopback `port`, the
/// leader, the recorder and the `n` agents its clients.
fn hub(n: usize, port: u16) -> String {
    let ep = format!("[\"tcp/127.0.0.1:{port}\"]");
    let mut s = format!("\n[[network.routers]]\nname = \"hub\"\nlisten = {ep}\n\n");
    for node in ["leader", "recorder"] {
        s += &format!("[network.{node}]\nmode = \"client\"\nconnect = {ep}\n\n");
    }
    for i in 1..=n {
        s += &format!("[[network.agents]]\nid = {i}\nmode = \"client\"\nconnect = {ep}\n\n");
    }
    s
}

/// The scenario of [`swarm`]: alliances of 5 along a line, 6 m apart.
fn scenario(name: &str, n: usize) -> String {
    let mut s = format!(
        "name = \"{name}\"\ndim = 2\nseed = 1\n\n[sim]\nt_end = 10.0\noutput_dt = 0.1\nintegrator = \"rk4\"\ndt = 0.05\n\n\
         [potential]\nk = 10.0\nsigma = 1.0\nh = 0.2\nd_safe = 0.1\nd_a = 1.0\nrange = 4.0\nbetween_alliances = \"repulsive\"\n\n\
         [gains]\na = 10.0\nb = 10.0\nk_l = 10.0\nleader_potential = \"quadratic\"\n\n\
         [leader]\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.0]\n\n"
    );
    let alliances: Vec<Vec<usize>> = (1..=n).collect::<Vec<_>>().chunks(5).map(|c| c.to_vec()).collect();
    let mut edges = Vec::new();
    for a in &alliances {
        for (k, &i) in a.iter().enumerate() {
            for &j in a.iter().skip(k + 1).take(2) {
                edges.push(format!("[{i}, {j}]"));
            }
        }
    }
    s += &format!("[topology]\nmode = \"fixed\"\nedges = [{}]\n\n", edges.join(", "));
    for (k, a) in alliances.iter().enumerate() {
        let members: Vec<String> = a.iter().map(|i| i.to_string()).collect();
        s += &format!(
            "[[alliances]]\naa = {}\nmembers = [{}]\noffset = [{:.1}, 0.0]\n\n",
            a[0],
            members.join(", "),
            -6.0 * (k as f64 + 1.0)
        );
    }
    for (k, a) in alliances.iter().enumerate() {
        for (m, &i) in a.iter().enumerate() {
            s += &format!(
                "[[agents]]\nid = {i}\nposition = [{:.1}, {:.1}]\nvelocity = [0.0, 0.0]\n\n",
                -6.0 * (k as f64 + 1.0) + 0.9 * (m % 3) as f64,
                0.9 * (m / 3) as f64
            );
        }
    }
    s += "[comm]\nrate = 20.0\nlatency = 0.002\nstaleness = 1.0\nhold = \"extrapolate\"\nsensing = \"sampled\"\nsensing_rate = 20.0\n";
    s
}
