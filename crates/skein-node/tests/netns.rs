//! Failures and partitions across real network namespaces: every node of a
//! real-time run in its own namespace (`skein-node launch --netns`), the
//! namespaces joined by veth pairs on one bridge, faults made with
//! nftables rules on each namespace's input hook (no `tc netem` on these
//! machines: `numgen random` drops give loss, plain drops a partition).
//!
//! Needs root and a kernel that allows namespaces, and iproute2 and
//! nftables (`.ci/run` installs them); where namespaces are forbidden each
//! test says so and returns.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod common;

const EXE: &str = env!("CARGO_BIN_EXE_skein-node");

/// One namespace run at a time (they share names).
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios").join(format!("{name}.toml"))
}

fn sh(args: &[&str]) -> Result<(), String> {
    let o = Command::new(args[0]).args(&args[1..]).output().map_err(|e| format!("{}: {e}", args[0]))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!("{}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim()))
    }
}

/// The namespaces of one run: `<prefix>0..<prefix>{count-1}` on the bridge
/// of `<prefix>hub`, node k at 10.77.0.(k+1). Removed on drop.
struct Net {
    prefix: String,
    count: usize,
}

impl Net {
    /// Makes them, or says why it cannot.
    fn new(count: usize) -> Result<Net, String> {
        let prefix = format!("skt{}n", std::process::id() % 10_000);
        let net = Net { prefix, count };
        let hub = net.hub();
        sh(&["ip", "netns", "add", &hub])?;
        sh(&["ip", "-n", &hub, "link", "add", "br0", "type", "bridge"])?;
        sh(&["ip", "-n", &hub, "link", "set", "br0", "up"])?;
        for k in 0..count {
            let ns = net.ns(k);
            let port = format!("v{k}");
            sh(&["ip", "netns", "add", &ns])?;
            sh(&["ip", "-n", &hub, "link", "add", &port, "type", "veth", "peer", "name", "eth0", "netns", &ns])?;
            sh(&["ip", "-n", &hub, "link", "set", &port, "master", "br0", "up"])?;
            sh(&["ip", "-n", &ns, "addr", "add", &format!("{}/24", Net::addr(k)), "dev", "eth0"])?;
            sh(&["ip", "-n", &ns, "link", "set", "eth0", "up"])?;
            sh(&["ip", "-n", &ns, "link", "set", "lo", "up"])?;
        }
        Ok(net)
    }

    fn hub(&self) -> String {
        format!("{}hub", self.prefix)
    }

    fn ns(&self, k: usize) -> String {
        format!("{}{k}", self.prefix)
    }

    fn addr(k: usize) -> String {
        format!("10.77.0.{}", k + 1)
    }

    /// Adds `rule` to the input hook of namespace `k` (table `skeinfault`).
    fn rule(&self, k: usize, rule: &str) {
        let ns = self.ns(k);
        let nft = |args: &[&str]| {
            let mut all = vec!["ip", "netns", "exec", &ns, "nft"];
            all.extend_from_slice(args);
            sh(&all)
        };
        nft(&["add", "table", "inet", "skeinfault"]).unwrap();
        nft(&["add", "chain", "inet", "skeinfault", "input", "{ type filter hook input priority 0; }"]).unwrap();
        let mut args = vec!["add", "rule", "inet", "skeinfault", "input"];
        args.extend(rule.split(' '));
        nft(&args).unwrap();
    }

    /// Drops, in namespace `k`, every packet from the nodes `from`.
    fn cut_off(&self, k: usize, from: &[usize]) {
        let set: Vec<String> = from.iter().map(|&j| Net::addr(j)).collect();
        self.rule(k, &format!("ip saddr {{ {} }} drop", set.join(", ")));
    }

    /// Drops `percent` % of the packets namespace `k` receives, at random.
    fn lossy(&self, k: usize, percent: u32) {
        self.rule(k, &format!("iifname eth0 numgen random mod 100 < {percent} drop"));
    }

    /// Removes every fault rule of namespace `k`.
    fn heal(&self, k: usize) {
        let _ = sh(&["ip", "netns", "exec", &self.ns(k), "nft", "delete", "table", "inet", "skeinfault"]);
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for k in 0..self.count {
            let _ = sh(&["ip", "netns", "delete", &self.ns(k)]);
        }
        let _ = sh(&["ip", "netns", "delete", &self.hub()]);
    }
}

/// The namespaces for `count` nodes, or `None` (with a notice) where the
/// kernel or the user cannot make them.
fn net(count: usize) -> Option<Net> {
    match Net::new(count) {
        Ok(n) => Some(n),
        Err(e) => {
            eprintln!("NOTICE: network namespaces are not available here, test skipped: {e}");
            None
        }
    }
}

/// `skein-node launch --netns` of `path` at `speed` into `out`, started
/// from the recorder's namespace.
fn launch(net: &Net, path: &Path, out: &Path, speed: f64) -> Child {
    Command::new("ip")
        .args(["netns", "exec", &net.ns(0), EXE, "launch", "--quiet", "--speed", &speed.to_string()])
        .args(["--netns", &net.prefix, "--netns-subnet", "10.77.0", "--udp"])
        .arg("--out")
        .arg(out)
        .arg(path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for the run's start (the launcher's clock is published once every
/// node is up: the first agent line of a run comes after it), then `after`.
fn wait_for_run(started: Instant, after: Duration) {
    // Start-up of 14 Zenoh sessions in namespaces takes a few seconds.
    let until = started + Duration::from_secs(4) + after;
    std::thread::sleep(until.saturating_duration_since(Instant::now()));
}

fn finish(child: Child) -> Vec<String> {
    let o = child.wait_with_output().unwrap();
    let lines: Vec<String> = String::from_utf8_lossy(&o.stderr).lines().map(String::from).collect();
    assert!(o.status.success(), "launch failed:\n{}", lines.join("\n"));
    lines
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap()
}

/// `name` with `t_end` replaced, written into `dir`.
fn cut(name: &str, t_end: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario(name)).unwrap();
    let lines = text.lines().map(|l| if l.starts_with("t_end =") { format!("t_end = {t_end:?}") } else { l.into() });
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, lines.collect::<Vec<String>>().join("\n")).unwrap();
    p
}

/// Node k of a launched hierarchy-12: 0 the recorder, 1..=12 the agents, 13 the leader.
const LEADER: usize = 13;

#[test]
fn twenty_percent_random_loss_still_converges() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(net) = net(14) else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("net");
    // The loss starts once the nodes have met (Zenoh's UDP handshakes are
    // not retried quickly enough to open through it) and lasts to the end.
    let started = Instant::now();
    let child = launch(&net, &cut("hierarchy-12-realtime", 40.0, dir.path()), &out, 4.0);
    wait_for_run(started, Duration::ZERO);
    for k in 1..=LEADER {
        net.lossy(k, 20);
    }
    let lines = finish(child);
    let s = summary(&out);
    eprintln!("20 % loss: {}", lines.iter().find(|l| l.contains("agent-1:") && l.contains("ticks")).unwrap());
    assert!(s["final_max_velocity_error"].as_f64().is_some_and(|e| e < 1e-2), "{s}\n{}", lines.join("\n"));
    for e in s["final_aa_position_errors"].as_array().unwrap() {
        assert!(e.as_f64().is_some_and(|e| e < 0.3), "{s}\n{}", lines.join("\n"));
    }
}

#[test]
fn a_partition_between_alliances_keeps_each_formation_and_heals() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(net) = net(14) else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("net");
    // Alliance 3 (agents 9..12) is cut off from the leader and alliances 1
    // and 2 for 10 s of wall time, 20 s of the run at speed 2; the recorder
    // (node 0) hears both sides.
    let started = Instant::now();
    let child = launch(&net, &cut("hierarchy-12-realtime", 60.0, dir.path()), &out, 2.0);
    wait_for_run(started, Duration::from_secs(5));
    let side_a: Vec<usize> = (1..=8).chain([LEADER]).collect();
    let side_b: Vec<usize> = (9..=12).collect();
    for &k in &side_a {
        net.cut_off(k, &side_b);
    }
    for &k in &side_b {
        net.cut_off(k, &side_a);
    }
    let cut_at = started.elapsed();
    std::thread::sleep(Duration::from_secs(10));
    for k in 1..=LEADER {
        net.heal(k);
    }
    eprintln!("partition from {:.1} s to {:.1} s of wall time", cut_at.as_secs_f64(), started.elapsed().as_secs_f64());
    let lines = finish(child);
    let log = lines.join("\n");
    // Alliance 3 lost the leader (its AA held nothing from it) but kept its
    // formation: its members' largest distance from the lattice square
    // stays small all through (metrics.csv: formation_error_3).
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let head: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let col = head.iter().position(|c| *c == "formation_error_3").expect("formation_error_3");
    let worst = metrics
        .lines()
        .skip(1)
        .filter_map(|l| {
            l.split(',').nth(col)?.parse::<f64>().ok().map(|e| (l.split(',').next().unwrap().to_string(), e))
        })
        .filter(|(t, _)| t.parse::<f64>().unwrap() > 15.0)
        .map(|(_, e)| e)
        .fold(0.0, f64::max);
    eprintln!("alliance 3's largest formation error after t = 15 s: {worst:.3} m");
    assert!(worst < 0.5, "alliance 3 lost its formation during the partition: {worst}\n{log}");
    // Both sides rejoin: every AA back at its anchor, every velocity the leader's.
    let s = summary(&out);
    assert!(s["final_max_velocity_error"].as_f64().is_some_and(|e| e < 1e-2), "{s}\n{log}");
    for e in s["final_aa_position_errors"].as_array().unwrap() {
        assert!(e.as_f64().is_some_and(|e| e < 0.3), "{s}\n{log}");
    }
    // One AA per alliance: no election happened where no AA was lost.
    assert!(!log.contains("alliance 3: AA 9 ->"), "alliance 3 changed its AA:\n{log}");
}

#[test]
fn killing_an_aa_in_its_namespace_elects_one_new_aa() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(net) = net(14) else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("net");
    let started = Instant::now();
    let child = launch(&net, &cut("hierarchy-12-realtime", 40.0, dir.path()), &out, 4.0);
    wait_for_run(started, Duration::from_secs(2));
    // Agent 1's process, in namespace 1.
    let pids = Command::new("ip").args(["netns", "pids", &net.ns(1)]).output().unwrap();
    let pids = String::from_utf8_lossy(&pids.stdout).to_string();
    for pid in pids.split_whitespace() {
        sh(&["kill", "-KILL", pid]).unwrap();
    }
    let lines = finish(child);
    let (aa, first) = common::new_aa_of_alliance_1(&lines);
    let gone: f64 = lines
        .iter()
        .filter(|l| l.contains("agent-1's liveliness token is gone"))
        .filter_map(|l| l.rsplit("t = ").next()?.trim().parse().ok())
        .fold(f64::INFINITY, f64::min);
    eprintln!("AA 1 killed; agent {aa} elected at t = {first:.3} (first token loss seen at t = {gone:.3})");
    common::alliance_1_recovered(&out, aa);
}
