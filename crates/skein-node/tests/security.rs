//! Authenticated lockstep runs against hostile peers. Every node (agents
//! and recorder) talks through an `auth::Sealed` endpoint; an intruder on
//! the same bus publishes at about 1 kHz for the whole run. The recorder's
//! `trajectory.csv` must equal `skein run`'s byte for byte, and its drop
//! counters must count exactly the intruder's messages it read (a tap
//! under its `Sealed` endpoint counts those independently). The last
//! tests launch the nodes as processes over Zenoh, one with a rogue peer
//! of its own dialling every node.

use std::collections::HashSet;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use skein_cli::outdir::Target;
use skein_node::auth::{DropCounts, Policy, Reason, Sealed};
use skein_node::bus::{Endpoint, MemoryBus, MemoryEndpoint, TransportError};
use skein_node::keys::{Identity, Mode, Roster, member_names};
use skein_node::node::{NodeOptions, record, run_agent};
use skein_node::wire::{self, FORMAT_VERSION, LeaderMsg, Message, StateMsg};
use skein_scenario::scenario::Scenario;
use skein_scenario::validate::{ValidateOptions, validate};

mod common;

const SWARM: &str = "sec";

/// paper-fig4-rk4 cut to `t_end` seconds.
fn scenario(t_end: f64) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/paper-fig4-rk4.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let cut: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with("t_end =") { format!("t_end = {t_end:?}") } else { l.to_string() })
        .collect();
    validate(&cut.join("\n"), "paper-fig4-rk4 (cut)", &ValidateOptions::default()).into_result().unwrap().scenario
}

/// The payloads the intruder sent, and those a tap has seen.
#[derive(Default)]
struct Ledger {
    sent: HashSet<Vec<u8>>,
}

/// An endpoint that counts the payloads it hands on that the intruder sent
/// or that it has handed on before (replays).
struct Tap {
    inner: MemoryEndpoint,
    ledger: Arc<Mutex<Ledger>>,
    seen: HashSet<Vec<u8>>,
    foreign: Arc<Mutex<u64>>,
}

impl Endpoint for Tap {
    fn publish(&mut self, key: &str, payload: Vec<u8>) -> Result<(), TransportError> {
        self.inner.publish(key, payload)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<(String, Vec<u8>)>, TransportError> {
        let got = self.inner.recv(timeout)?;
        if let Some((_, p)) = &got {
            let from_intruder = self.ledger.lock().unwrap().sent.contains(p);
            if !self.seen.insert(p.clone()) || from_intruder {
                *self.foreign.lock().unwrap() += 1;
            }
        }
        Ok(got)
    }
}

/// What an intruder does with what it hears and what it publishes.
type Intruder = Box<dyn FnMut(&[(String, Vec<u8>)], u64) -> Vec<(String, Vec<u8>)> + Send>;

struct Outcome {
    trajectory: Vec<u8>,
    reference: Vec<u8>,
    recorder: Arc<DropCounts>,
    agents: Vec<Arc<DropCounts>>,
    foreign: u64,
    sent: usize,
}

fn identity(ids: &[Identity], name: &str) -> Identity {
    ids.iter().find(|i| i.name == name).unwrap().clone()
}

/// Runs the cut scenario with sealed nodes and `intruder` publishing
/// every millisecond until the run ends.
fn run_with(roster: Arc<Roster>, ids: &[Identity], mut intruder: Intruder) -> Outcome {
    let s = scenario(3.0);
    let n = s.agent_count();
    let dir = tempfile::tempdir().unwrap();
    let (sim, net) = (dir.path().join("sim"), dir.path().join("net"));
    skein_cli::run::run_to(&s, s.build_model().unwrap(), &Target::Exact { path: sim.clone(), force: false }, true)
        .unwrap();

    let mut endpoints = MemoryBus::endpoints(n + 2);
    let mut rogue = endpoints.pop().unwrap();
    let recorder = endpoints.remove(0);
    let opts = NodeOptions { swarm: SWARM.into(), deadline: Duration::from_secs(60) };
    let mut agent_counts = Vec::new();
    let agents: Vec<_> = endpoints
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            let sealed =
                Sealed::new(e, roster.clone(), identity(ids, &format!("agent-{}", i + 1)), 2, Policy::lockstep())
                    .unwrap();
            agent_counts.push(sealed.counts());
            let (s, opts) = (s.clone(), opts.clone());
            std::thread::spawn(move || run_agent(&s, s.build_model().unwrap(), i, Box::new(sealed), &opts).unwrap())
        })
        .collect();

    let ledger = Arc::new(Mutex::new(Ledger::default()));
    let stop = Arc::new(AtomicBool::new(false));
    let rogue_thread = {
        let (ledger, stop) = (ledger.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut heard = Vec::new();
            let mut all_heard = HashSet::new();
            let mut sent = 0usize;
            let start = Instant::now();
            for tick in 0u64.. {
                if stop.load(Ordering::Relaxed) || start.elapsed() > Duration::from_secs(120) {
                    break;
                }
                while let Ok(Some(m)) = rogue.recv(Duration::ZERO) {
                    all_heard.insert(m.1.clone());
                    heard.push(m);
                }
                for (key, payload) in intruder(&heard, tick) {
                    // A replay is counted by the tap as a repeat, not as the intruder's own.
                    if !all_heard.contains(&payload) {
                        ledger.lock().unwrap().sent.insert(payload.clone());
                    }
                    rogue.publish(&key, payload).unwrap();
                    sent += 1;
                }
                if heard.len() > 256 {
                    heard.drain(..heard.len() - 64);
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            sent
        })
    };

    let foreign = Arc::new(Mutex::new(0));
    let tap = Tap { inner: recorder, ledger, seen: HashSet::new(), foreign: foreign.clone() };
    let sealed = Sealed::new(tap, roster, identity(ids, "recorder"), 2, Policy::lockstep()).unwrap();
    let recorder_counts = sealed.counts();
    let (summary, _) = record(
        &s,
        s.build_model().unwrap(),
        Box::new(sealed),
        &opts,
        &Target::Exact { path: net.clone(), force: false },
        true,
    )
    .unwrap();
    assert_eq!(summary.status, "ok");
    for a in agents {
        a.join().unwrap();
    }
    stop.store(true, Ordering::Relaxed);
    let sent = rogue_thread.join().unwrap();
    let foreign = *foreign.lock().unwrap();
    Outcome {
        trajectory: std::fs::read(net.join("trajectory.csv")).unwrap(),
        reference: std::fs::read(sim.join("trajectory.csv")).unwrap(),
        recorder: recorder_counts,
        agents: agent_counts,
        foreign,
        sent,
    }
}

/// The run is the unauthenticated simulator's, and the recorder dropped
/// exactly the intruder's messages it read.
fn check(o: &Outcome) {
    assert!(o.reference.len() > 10_000, "{} bytes", o.reference.len());
    assert!(o.trajectory == o.reference, "trajectory.csv differs from skein run's");
    assert!(o.sent > 100, "the intruder sent only {} messages", o.sent);
    assert!(o.foreign > 100, "the recorder read only {} intruder messages", o.foreign);
    assert_eq!(o.recorder.total(), o.foreign, "recorder drops {:?}", o.recorder.snapshot());
    for a in &o.agents {
        assert!(a.total() > 0, "an agent dropped nothing: {:?}", a.snapshot());
    }
    eprintln!(
        "intruder sent {}, the recorder read {} of them and dropped {:?}",
        o.sent,
        o.foreign,
        o.recorder.snapshot().into_iter().filter(|(_, c)| *c > 0).collect::<Vec<_>>()
    );
}

/// The last state message heard (a template for forgeries).
fn last_state(heard: &[(String, Vec<u8>)]) -> Option<StateMsg> {
    heard.iter().rev().find_map(|(k, p)| {
        let env = skein_node::auth::Envelope::decode(p).ok()?;
        match wire::decode(k, &env.body, 2) {
            Ok(Message::State(m)) => Some(m),
            _ => None,
        }
    })
}

fn leader_msg(x: f64) -> Vec<u8> {
    wire::encode(&Message::Leader(LeaderMsg {
        version: FORMAT_VERSION,
        seq: 0,
        step: 1,
        t: 0.01,
        x: vec![x, x],
        v: vec![1.0, 1.0],
        u: vec![0.0, 0.0],
    }))
}

/// A sealer of `who` (the intruder seals with it, then publishes the
/// bytes itself).
fn sealer(roster: Arc<Roster>, who: Identity) -> Sealed<MemoryEndpoint> {
    Sealed::new(MemoryBus::endpoints(1).pop().unwrap(), roster, who, 2, Policy::lockstep()).unwrap()
}

#[test]
fn an_outsider_without_the_keys_moves_nothing() {
    let (roster, ids) = Roster::generate(SWARM, Mode::Ed25519, &member_names(4)).unwrap();
    // The intruder's own keys, under the members' names and its own.
    let mut names = member_names(4);
    names.push("mallory".into());
    let (fake_roster, fake_ids) = Roster::generate(SWARM, Mode::Ed25519, &names).unwrap();
    let fake_roster = Arc::new(fake_roster);
    let mut forgers: Vec<Sealed<MemoryEndpoint>> =
        fake_ids.iter().map(|i| sealer(fake_roster.clone(), i.clone())).collect();
    let intruder: Intruder = Box::new(move |heard, tick| {
        let Some(mut m) = last_state(heard) else { return vec![] };
        m.x = m.x.iter().map(|x| x + 5.0).collect();
        let id = m.id;
        let key = wire::state_key(SWARM, id);
        let body = wire::encode(&Message::State(m));
        let forger = |name: &str| fake_ids.iter().position(|i| i.name == name).unwrap();
        match tick % 5 {
            // A forged state and leader state "signed" by the member's name.
            0 => vec![(key.clone(), forgers[forger(&format!("agent-{id}"))].seal(&key, body))],
            1 => vec![(
                wire::leader_key(SWARM),
                forgers[forger("leader")].seal(&wire::leader_key(SWARM), leader_msg(9.0)),
            )],
            // Signed by a name outside the roster.
            2 => vec![(key.clone(), forgers[forger("mallory")].seal(&key, body))],
            // A bare message with no envelope; garbage; oversized.
            3 => vec![(key, body), (wire::leader_key(SWARM), vec![0xa1, 0x61, 0x76, 0xff, tick as u8])],
            _ => vec![(wire::leader_key(SWARM), vec![0u8; wire::MAX_MESSAGE_BYTES + 1 + tick as usize % 7])],
        }
    });
    let o = run_with(Arc::new(roster), &ids, intruder);
    check(&o);
    for r in [Reason::BadTag, Reason::UnknownSender, Reason::Malformed, Reason::TooLarge] {
        assert!(o.recorder.get(r) > 0, "{}: {:?}", r.name(), o.recorder.snapshot());
    }
}

#[test]
fn replayed_valid_messages_are_dropped() {
    let (roster, ids) = Roster::generate(SWARM, Mode::Hmac, &member_names(4)).unwrap();
    let intruder: Intruder = Box::new(|heard, tick| {
        // Each millisecond: the oldest and the newest message still held.
        let pick = |k: usize| heard.get(k).cloned();
        let old = pick((tick as usize * 7) % heard.len().max(1));
        old.into_iter().chain(heard.last().cloned()).collect()
    });
    let o = run_with(Arc::new(roster), &ids, intruder);
    check(&o);
    assert_eq!(o.recorder.get(Reason::Replay) + o.recorder.get(Reason::Stale), o.recorder.total());
    assert!(o.recorder.get(Reason::Replay) > 0);
}

#[test]
fn a_member_cannot_speak_for_another_nor_send_bad_numbers() {
    let (roster, ids) = Roster::generate(SWARM, Mode::Ed25519, &member_names(4)).unwrap();
    let roster = Arc::new(roster);
    // The intruder holds agent 2's real key.
    let mut two = sealer(roster.clone(), identity(&ids, "agent-2"));
    let intruder: Intruder = Box::new(move |heard, tick| {
        let Some(mut m) = last_state(heard) else { return vec![] };
        let step_like = m.clone();
        match tick % 4 {
            // Agent 2's key on agent 1's key, and on the leader's.
            0 => {
                m.id = 1;
                m.x[0] += 3.0;
                let key = wire::state_key(SWARM, 1);
                vec![(key.clone(), two.seal(&key, wire::encode(&Message::State(m))))]
            }
            1 => vec![(wire::leader_key(SWARM), two.seal(&wire::leader_key(SWARM), leader_msg(4.0)))],
            // Agent 2's own key, validly signed, with NaN or a huge coordinate.
            k => {
                let mut own = step_like;
                own.id = 2;
                own.x[1] = if k == 2 { f64::NAN } else { -1e12 };
                let key = wire::state_key(SWARM, 2);
                vec![(key.clone(), two.seal(&key, wire::encode(&Message::State(own))))]
            }
        }
    });
    let o = run_with(roster, &ids, intruder);
    check(&o);
    for r in [Reason::Role, Reason::NonFinite, Reason::OutOfRange] {
        assert!(o.recorder.get(r) > 0, "{}: {:?}", r.name(), o.recorder.snapshot());
    }
    assert_eq!(
        o.recorder.get(Reason::Role) + o.recorder.get(Reason::NonFinite) + o.recorder.get(Reason::OutOfRange),
        o.recorder.total()
    );
}

/// The command line end to end: `keys gen`, then `launch --keys` over
/// Zenoh processes writes `skein run`'s trajectory and the summed counters;
/// a private key its group may read stops the run before it starts.
#[test]
fn launch_with_keys_over_processes() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let path = common::fig4_rk4(dir.path(), 2.0);
    let keys = dir.path().join("keys");
    let made = common::keys_gen(&keys, &[]);
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let secret = std::fs::read_to_string(keys.join("agent-1.key")).unwrap();
    assert!(!String::from_utf8_lossy(&made.stdout).contains(secret.trim()));
    assert!(!String::from_utf8_lossy(&made.stderr).contains(secret.trim()));
    // Never replaced.
    let again = common::keys_gen(&keys, &[]);
    assert!(!again.status.success());
    assert_eq!(std::fs::read_to_string(keys.join("agent-1.key")).unwrap(), secret);

    let sim = common::skein_run(&path, dir.path());
    let net = dir.path().join("net");
    let out = common::launch(&path, &net, [Path::new("--keys"), &keys]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (a, b) =
        (std::fs::read(sim.join("trajectory.csv")).unwrap(), std::fs::read(net.join("trajectory.csv")).unwrap());
    assert!(a.len() > 10_000 && a == b, "trajectory.csv differs from skein run's");
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(net.join("summary.json")).unwrap()).unwrap();
    let dropped = summary["dropped"].as_object().expect("summary.json: dropped");
    assert_eq!(dropped.len(), Reason::ALL.len());
    assert!(dropped.values().all(|v| v == 0), "{dropped:?}");
    let plain: serde_json::Value = serde_json::from_slice(&std::fs::read(sim.join("summary.json")).unwrap()).unwrap();
    assert!(plain.get("dropped").is_none());

    std::fs::set_permissions(keys.join("agent-2.key"), std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = common::launch(
        &path,
        &dir.path().join("refused"),
        [Path::new("--deadline-ms"), Path::new("3000"), Path::new("--keys"), &keys],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("agent-2.key") && stderr.contains("mode 0644"), "{stderr}");
}

/// `n` consecutive free loopback ports outside the ephemeral range, the
/// first returned.
fn free_ports(n: usize) -> u16 {
    skein_node::ports::free_ports(n).unwrap()
}

/// A rogue *process* (this test's own, outside the launched run and
/// without the swarm's keys) dials every node of a `launch --keys` run over
/// Zenoh and publishes, at about 1 kHz for the whole run, forged envelopes
/// signed by its own keys under the members' names, bare messages and
/// garbage on the swarm's state, leader and clock keys: the trajectory is
/// `skein run`'s byte for byte and the nodes count the rogue's messages.
#[test]
fn a_rogue_peer_flooding_a_launched_run_moves_nothing() {
    use std::process::{Command, Stdio};
    use zenoh::Wait;
    let dir = tempfile::tempdir().unwrap();
    let path = common::fig4_rk4(dir.path(), 5.0);
    let keys = dir.path().join("keys");
    let made = common::keys_gen(&keys, &[]);
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let sim = common::skein_run(&path, dir.path());

    // The rogue: its own keys under the members' names.
    let swarm = common::FIG4_SWARM;
    let (fake_roster, fake_ids) = Roster::generate(swarm, Mode::Ed25519, &member_names(4)).unwrap();
    let fake_roster = Arc::new(fake_roster);
    let mut forgers: Vec<Sealed<MemoryEndpoint>> =
        fake_ids.iter().map(|i| sealer(fake_roster.clone(), i.clone())).collect();
    let base = free_ports(5);
    let net = dir.path().join("net");
    let mut child = Command::new(common::EXE)
        .args(["launch", "--lockstep", "--quiet", "--keys"])
        .arg(&keys)
        .args(["--base-port", &base.to_string(), "--out"])
        .arg(&net)
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The rogue dials every node once all of them listen (the nodes meet
    // and run for seconds after that).
    let start = Instant::now();
    while !(0..5).all(|k| std::net::TcpStream::connect(("127.0.0.1", base + k)).is_ok()) {
        assert!(start.elapsed() < Duration::from_secs(60), "the launched nodes never listened");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut config = zenoh::Config::default();
    let endpoints: Vec<String> = (0..5).map(|k| format!("tcp/127.0.0.1:{}", base + k)).collect();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("connect/endpoints", serde_json::to_string(&endpoints).unwrap()),
        ("connect/timeout_ms", "10000".into()),
    ] {
        config.insert_json5(k, &v).unwrap();
    }
    let rogue = zenoh::open(config).wait().unwrap();
    let state = |id: u32, x: f64| {
        wire::encode(&Message::State(StateMsg {
            version: FORMAT_VERSION,
            id,
            seq: 0,
            step: 1,
            stage: wire::stage::K2,
            t: 0.01,
            x: vec![x, x],
            v: vec![0.0, 0.0],
            role: "follower".into(),
            alliance: 1,
            slot: None,
        }))
    };
    let mut sent = 0u64;
    for tick in 0u64.. {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        let id = 1 + (tick / 4 % 4) as u32;
        let key = wire::state_key(swarm, id);
        let (key, payload) = match tick % 4 {
            0 => (key.clone(), forgers[1 + id as usize].seal(&key, state(id, 50.0))),
            1 => (wire::leader_key(swarm), forgers[0].seal(&wire::leader_key(swarm), leader_msg(9.0))),
            2 => (key, state(id, -50.0)),
            _ => (wire::clock_key(swarm), vec![0xa1, 0x61, 0x76, 0xff, tick as u8]),
        };
        rogue.put(key, payload).wait().unwrap();
        sent += 1;

        std::thread::sleep(Duration::from_millis(1));
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    drop(rogue);
    let (a, b) =
        (std::fs::read(sim.join("trajectory.csv")).unwrap(), std::fs::read(net.join("trajectory.csv")).unwrap());
    assert!(a.len() > 10_000 && a == b, "trajectory.csv differs from skein run's under the rogue's flood");
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(net.join("summary.json")).unwrap()).unwrap();
    let dropped = &summary["dropped"];
    for reason in ["bad_tag", "malformed"] {
        assert!(dropped[reason].as_u64().unwrap() > 0, "{reason}: {dropped} after {sent} rogue messages");
    }
    let total: u64 = dropped.as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    // Every node that heard a rogue message counted it; 5 nodes hear each.
    assert!(total <= 5 * sent, "{total} drops counted for {sent} messages sent");
    eprintln!("the rogue sent {sent} messages; the nodes dropped {total}: {dropped}");
}
