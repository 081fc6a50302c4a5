//! Every decoder of the node against random and mutated messages: the
//! message decoder (`wire::decode`, on every key of the layout and random
//! keys), the envelope decoder (`auth::Envelope::decode`) and the whole
//! check of a received envelope (`auth::Sealed::open`). Nothing may panic;
//! a payload over the size cap is refused by size before it is parsed;
//! and no mutation of a sealed message is ever accepted with a body or a
//! key other than the one signed. Proptest draws the messages and the
//! seeds; each case then feeds [`PER_CASE`] mutations of its message, so a
//! run feeds `CASES × PER_CASE` ≥ 10⁶ inputs to each decoder.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use proptest::prelude::*;
use skein_node::auth::{Envelope, Policy, Reason, Sealed};
use skein_node::bus::{MemoryBus, MemoryEndpoint};
use skein_node::keys::{Mode, Roster, member_names};
use skein_node::wire::{self, ClockMsg, FORMAT_VERSION, HelloMsg, LeaderMsg, Message, StateMsg, WireError, stage};

const CASES: u32 = 1000;
const PER_CASE: usize = 1000;

/// A small deterministic generator for the mutations (splitmix64).
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Floats that decoders must treat with care.
const SPECIAL: [f64; 7] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e8, f64::MIN_POSITIVE, -0.0];

/// One mutation of `base`.
fn mutate(base: &[u8], g: &mut Mix) -> Vec<u8> {
    let mut m = base.to_vec();
    match g.below(9) {
        0 => {
            for _ in 0..1 + g.below(3) {
                let i = g.below(m.len());
                if let Some(b) = m.get_mut(i) {
                    *b ^= 1 << g.below(8);
                }
            }
        }
        1 => m.truncate(g.below(m.len())),
        2 => {
            let i = g.below(m.len());
            if let Some(b) = m.get_mut(i) {
                *b = g.next() as u8;
            }
        }
        3 => {
            let at = g.below(m.len() + 1);
            let extra: Vec<u8> = (0..1 + g.below(16)).map(|_| g.next() as u8).collect();
            m.splice(at..at, extra);
        }
        4 => {
            let (a, b) = (g.below(m.len()), g.below(m.len()));
            let (a, b) = (a.min(b), a.max(b));
            let dup = m[a..b].to_vec();
            let at = g.below(m.len() + 1);
            m.splice(at..at, dup);
        }
        5 => m = (0..g.below(300)).map(|_| g.next() as u8).collect(),
        6 => m.resize(wire::MAX_MESSAGE_BYTES + 1 + g.below(64), g.next() as u8),
        7 => {
            // A float of the message (CBOR 0xfb: 8 bytes follow) made special.
            let floats: Vec<usize> = (0..m.len().saturating_sub(8)).filter(|&i| m[i] == 0xfb).collect();
            if !floats.is_empty() {
                let i = floats[g.below(floats.len())];
                m[i + 1..i + 9].copy_from_slice(&SPECIAL[g.below(SPECIAL.len())].to_be_bytes());
            }
        }
        _ => {
            // Deep nesting: arrays of arrays.
            m = vec![0x81; 1 + g.below(3000)];
        }
    }
    m
}

fn state(id: u32, x: Vec<f64>, v: Vec<f64>, stage: u8, step: u64) -> Message {
    Message::State(StateMsg {
        version: FORMAT_VERSION,
        id,
        seq: step,
        step,
        stage,
        t: step as f64 * 0.01,
        x,
        v,
        role: "follower".into(),
        alliance: 1,
        slot: None,
    })
}

struct Peers {
    keys: Vec<String>,
    sender: Sealed<MemoryEndpoint>,
    receiver: Sealed<MemoryEndpoint>,
}

fn peers() -> Peers {
    let (roster, ids) = Roster::generate("fz", Mode::Hmac, &member_names(3)).unwrap();
    let roster = Arc::new(roster);
    let e = || MemoryBus::endpoints(1).pop().unwrap();
    let leader = ids.iter().find(|i| i.name == "leader").unwrap().clone();
    let rec = ids.iter().find(|i| i.name == "recorder").unwrap().clone();
    Peers {
        keys: vec![
            wire::state_key("fz", 2),
            wire::leader_key("fz"),
            wire::clock_key("fz"),
            wire::hello_key("fz", "leader"),
            "skein/fz/agent/x/state".into(),
            "skein/fz/leader/state/more".into(),
        ],
        sender: Sealed::new(e(), roster.clone(), leader, 2, Policy::lockstep()).unwrap(),
        receiver: Sealed::new(e(), roster, rec, 2, Policy::lockstep()).unwrap(),
    }
}

/// One case: `PER_CASE` mutations of the message drawn; returns how many
/// inputs each decoder got.
fn case(seed: u64, kind: usize, x: Vec<f64>, v: Vec<f64>, st: u8, step: u64) -> Result<u64, TestCaseError> {
    let mut p = peers();
    let msg = match kind {
        0 => state(2, x.clone(), v.clone(), st, step),
        1 => Message::Leader(LeaderMsg { version: FORMAT_VERSION, seq: step, step, t: 1.0, x: x.clone(), v, u: x }),
        2 => {
            Message::Clock(ClockMsg { version: FORMAT_VERSION, command: "start".into(), nodes: 4, epoch: Some(1.8e9) })
        }
        _ => Message::Hello(HelloMsg { version: FORMAT_VERSION, name: "leader".into(), heard: 3 }),
    };
    let key = wire::key_of("fz", &msg);
    let body = wire::encode(&msg);
    prop_assert!(wire::decode(&key, &body, 2).is_ok());
    let mut g = Mix(seed);
    for _ in 0..PER_CASE {
        let sealed = p.sender.seal(&key, body.clone());
        let bare_or_sealed = if g.below(2) == 0 { &body } else { &sealed };
        let input = mutate(bare_or_sealed, &mut g);
        let on = if g.below(4) == 0 { p.keys[g.below(p.keys.len())].clone() } else { key.clone() };
        let w = wire::decode(&on, &input, 2);
        let e = Envelope::decode(&input);
        let o = p.receiver.open(&on, &input);
        if input.len() > wire::MAX_MESSAGE_BYTES {
            let too_large = matches!(w, Err(WireError::TooLarge { .. }));
            prop_assert!(too_large, "wire::decode of an oversized input");
            let too_large = matches!(e, Err((Reason::TooLarge, _)));
            prop_assert!(too_large, "Envelope::decode of an oversized input");
        }
        if let Ok(b) = &o {
            prop_assert_eq!(b, &body, "a mutated envelope was accepted with another body");
            prop_assert_eq!(&on, &key, "a sealed message was accepted on another key");
        }
    }
    Ok(PER_CASE as u64)
}

#[test]
fn no_input_panics_or_passes_unsigned() {
    let config = ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() };
    let mut runner = proptest::test_runner::TestRunner::new(config);
    let strategy = (
        any::<u64>(),
        0usize..4,
        prop::collection::vec(-1e3f64..1e3, 2),
        prop::collection::vec(-10f64..10.0, 2),
        0u8..=stage::MAX,
        0u64..1000,
    );
    let fed = AtomicU64::new(0);
    let start = Instant::now();
    runner
        .run(&strategy, |(seed, kind, x, v, st, step)| {
            fed.fetch_add(case(seed, kind, x, v, st, step)?, Ordering::Relaxed);
            Ok(())
        })
        .unwrap();
    let fed = fed.load(Ordering::Relaxed);
    eprintln!(
        "fuzz: {fed} inputs each to wire::decode, Envelope::decode and Sealed::open in {:.1} s; no panic, no forgery accepted",
        start.elapsed().as_secs_f64()
    );
    assert!(fed >= 1_000_000, "only {fed} inputs ran");
}
