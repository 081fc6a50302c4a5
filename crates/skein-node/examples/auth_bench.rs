//! The cost of authenticated messages, printed (not a test):
//!
//! 1. µs per message sealed (signed) and opened (every check of
//!    `auth::Sealed`, the signature or MAC and the message decoder), in
//!    both modes, for a 2-D state message;
//! 2. a flood: a 50 Hz control loop whose `Sealed` endpoint receives
//!    10 000 hostile messages per second (a third garbage, a third
//!    oversized, a third forged envelopes under a member's name, each of
//!    which costs a full signature check) and one valid state per tick;
//!    prints the loop's wake-up lateness (p50, p99, max), the deadlines
//!    missed, and the process's CPU time.
//!
//! `cargo run --release -p skein-node --example auth_bench [-- SECONDS]`

use std::sync::Arc;
use std::time::{Duration, Instant};

use skein_node::auth::{Policy, Sealed};
use skein_node::bus::{Endpoint, MemoryBus};
use skein_node::keys::{Mode, Roster, member_names};
use skein_node::wire::{self, FORMAT_VERSION, Message, StateMsg, stage};

fn state(step: u64) -> Vec<u8> {
    wire::encode(&Message::State(StateMsg {
        version: FORMAT_VERSION,
        id: 1,
        seq: step,
        step,
        stage: stage::BEACON,
        t: step as f64 * 0.02,
        x: vec![12.25, -3.5],
        v: vec![1.0, 0.75],
        role: "aa".into(),
        alliance: 1,
        slot: Some(vec![0.5, 0.5]),
    }))
}

/// The process's CPU time (user + system) from /proc/self/stat.
fn cpu_time() -> Duration {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    // Fields 14 and 15 (utime, stime) are the 12th and 13th after the name
    // (the first after it is the state, a letter).
    let f: Vec<&str> = after.split_whitespace().collect();
    let field = |i: usize| f.get(i).and_then(|s| s.parse::<u64>().ok()).unwrap_or(0);
    let ticks = field(11) + field(12);
    Duration::from_secs_f64(ticks as f64 / 100.0)
}

fn cost(mode: Mode) {
    let (roster, ids) = Roster::generate("bench", mode, &member_names(1)).unwrap();
    let roster = Arc::new(roster);
    let e = || MemoryBus::endpoints(1).pop().unwrap();
    let me = ids.iter().find(|i| i.name == "agent-1").unwrap().clone();
    let rec = ids.iter().find(|i| i.name == "recorder").unwrap().clone();
    let mut a = Sealed::new(e(), roster.clone(), me, 2, Policy::lockstep()).unwrap();
    let mut b = Sealed::new(e(), roster, rec, 2, Policy::lockstep()).unwrap();
    let key = wire::state_key("bench", 1);
    let count = 20_000u64;
    let bodies: Vec<Vec<u8>> = (0..count).map(state).collect();
    let t = Instant::now();
    let sealed: Vec<Vec<u8>> = bodies.into_iter().map(|body| a.seal(&key, body)).collect();
    let seal_us = t.elapsed().as_secs_f64() * 1e6 / count as f64;
    let t = Instant::now();
    for s in &sealed {
        b.open(&key, s).unwrap();
    }
    let open_us = t.elapsed().as_secs_f64() * 1e6 / count as f64;
    let t = Instant::now();
    for k in 0..count {
        wire::decode(&key, &state(k), 2).unwrap();
    }
    let bare_us = t.elapsed().as_secs_f64() * 1e6 / count as f64;
    println!(
        "{:8}: seal {seal_us:6.2} µs, open {open_us:6.2} µs per message ({} bytes sealed, {} bare); \
         decoding the bare message alone {bare_us:.2} µs",
        mode.name(),
        sealed[0].len(),
        state(0).len()
    );
}

fn flood(seconds: f64) {
    let (roster, ids) = Roster::generate("bench", Mode::Ed25519, &member_names(1)).unwrap();
    let roster = Arc::new(roster);
    let (fake_roster, fake_ids) = Roster::generate("bench", Mode::Ed25519, &member_names(1)).unwrap();
    let mut endpoints = MemoryBus::endpoints(3);
    let mut rogue = endpoints.pop().unwrap();
    let peer = endpoints.pop().unwrap();
    let node = endpoints.pop().unwrap();
    let id = |ids: &[skein_node::keys::Identity], n: &str| ids.iter().find(|i| i.name == n).unwrap().clone();
    let mut node = Sealed::new(node, roster.clone(), id(&ids, "recorder"), 2, Policy::lockstep()).unwrap();
    let counts = node.counts();
    let mut peer = Sealed::new(peer, roster, id(&ids, "agent-1"), 2, Policy::lockstep()).unwrap();
    let mut forger = Sealed::new(
        MemoryBus::endpoints(1).pop().unwrap(),
        Arc::new(fake_roster),
        id(&fake_ids, "agent-1"),
        2,
        Policy::lockstep(),
    )
    .unwrap();
    let key = wire::state_key("bench", 1);
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let rate = 10_000.0;
    let flooder = {
        let (stop, key) = (stop.clone(), key.clone());
        std::thread::spawn(move || {
            let start = Instant::now();
            let mut sent = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let due = (start.elapsed().as_secs_f64() * rate) as u64;
                while sent < due {
                    let p = match sent % 3 {
                        0 => (0..64).map(|i| (sent as u8).wrapping_mul(31).wrapping_add(i)).collect(),
                        1 => vec![0xa5; wire::MAX_MESSAGE_BYTES + 1],
                        _ => forger.seal(&key, state(sent)),
                    };
                    rogue.publish(&key, p).unwrap();
                    sent += 1;
                }
                std::thread::sleep(Duration::from_micros(500));
            }
            sent
        })
    };
    let period = Duration::from_millis(20);
    let ticks = (seconds * 50.0) as u64;
    let mut late = Vec::with_capacity(ticks as usize);
    let mut missed = 0;
    let mut accepted = 0;
    let cpu0 = cpu_time();
    let start = Instant::now();
    for k in 0..ticks {
        let due = start + period * k as u32;
        if let Some(w) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
        late.push(Instant::now().duration_since(due));
        peer.publish(&key, state(k)).unwrap();
        // The tick's work: every message waiting, then the control step.
        while let Some(_m) = node.recv(Duration::ZERO).unwrap() {
            accepted += 1;
        }
        if Instant::now() > due + period {
            missed += 1;
        }
    }
    let wall = start.elapsed();
    let cpu = cpu_time() - cpu0;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = flooder.join().unwrap();
    late.sort();
    let q = |p: f64| late[((late.len() - 1) as f64 * p) as usize].as_secs_f64() * 1e3;
    println!(
        "flood: {ticks} ticks at 50 Hz, {sent} hostile messages ({:.0}/s), {} dropped, {accepted} valid accepted; \
         wake-up lateness p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; deadlines missed {missed}; \
         CPU {:.1} % of one core (the flooder's thread included)",
        sent as f64 / wall.as_secs_f64(),
        counts.total(),
        q(0.5),
        q(0.99),
        q(1.0),
        100.0 * cpu.as_secs_f64() / wall.as_secs_f64()
    );
}

fn main() {
    let seconds: f64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    cost(Mode::Ed25519);
    cost(Mode::Hmac);
    flood(seconds);
}
