//! Authenticated lockstep runs against hostile peers. Every node (agents
//! and recorder) talks through an `auth::Sealed` endpoint; an intruder on
//! the same bus publishes at about 1 kHz for the whole run. The recorder's
//! `trajectory.csv` must equal `skein run`'s byte for byte, and its drop
//! counters must count exactly the intruder's messages it read (a tap
//! under its `Sealed` endpoint counts those independently).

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
    use std::process::Command;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fig4.toml");
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/paper-fig4-rk4.toml");
    let text = std::fs::read_to_string(src).unwrap();
    let cut: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with("t_end =") { "t_end = 2.0".to_string() } else { l.to_string() })
        .collect();
    std::fs::write(&path, cut.join("\n")).unwrap();
    let exe = env!("CARGO_BIN_EXE_skein-node");
    let keys = dir.path().join("keys");
    let made = Command::new(exe)
        .args(["keys", "gen", "--swarm", "paper-fig4-rk4", "--agents", "4", "--out"])
        .arg(&keys)
        .output()
        .unwrap();
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let secret = std::fs::read_to_string(keys.join("agent-1.key")).unwrap();
    assert!(!String::from_utf8_lossy(&made.stdout).contains(secret.trim()));
    assert!(!String::from_utf8_lossy(&made.stderr).contains(secret.trim()));
    // Never replaced.
    let again = Command::new(exe)
        .args(["keys", "gen", "--swarm", "paper-fig4-rk4", "--agents", "4", "--out"])
        .arg(&keys)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert_eq!(std::fs::read_to_string(keys.join("agent-1.key")).unwrap(), secret);

    let (s, built) = skein_node::launch::load_scenario(&path).unwrap();
    let sim = dir.path().join("sim");
    skein_cli::run::run_to(&s, built, &Target::Exact { path: sim.clone(), force: false }, true).unwrap();
    let net = dir.path().join("net");
    let out = Command::new(exe)
        .args(["launch", "--lockstep", "--quiet", "--keys"])
        .arg(&keys)
        .arg("--out")
        .arg(&net)
        .arg(&path)
        .output()
        .unwrap();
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
    let out = Command::new(exe)
        .args(["launch", "--lockstep", "--quiet", "--deadline-ms", "3000", "--keys"])
        .arg(&keys)
        .arg("--out")
        .arg(dir.path().join("refused"))
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("agent-2.key") && stderr.contains("mode 0644"), "{stderr}");
}
