//! # Wire format: key expressions and messages
//!
//! Every message is one CBOR map (RFC 8949) with named fields, the first
//! of which is `version` ([`FORMAT_VERSION`]). CBOR is compact (a 2-D state
//! message is under 120 bytes), self-describing (a reader needs no schema
//! file), carries `f64` without loss, and has well-kept decoders in every
//! language (`ciborium` here, `cbor2` in Python). docs/network.md lists
//! every key and field.
//!
//! | key expression                    | message          |
//! |-----------------------------------|------------------|
//! | `skein/<swarm>/agent/<id>/state`  | [`StateMsg`]     |
//! | `skein/<swarm>/leader/state`      | [`LeaderMsg`]    |
//! | `skein/<swarm>/clock`             | [`ClockMsg`]     |
//! | `skein/<swarm>/node/<name>/hello` | [`HelloMsg`]     |
//! | `skein/<swarm>/alliance/<a>/aa`   | [`AaMsg`]        |
//!
//! A reader decodes a payload with [`decode`]: payloads over
//! [`MAX_MESSAGE_BYTES`], malformed CBOR, a missing field, a version other
//! than [`FORMAT_VERSION`], vectors of the wrong length and keys outside the
//! layout are errors ([`WireError`]), never a panic, and the work is
//! bounded by the size cap. Every number must be finite, and every
//! coordinate, velocity and input at most [`MAX_MAGNITUDE`] in magnitude.
//!
//! ## References
//! - C. Bormann, P. Hoffman, "Concise Binary Object Representation (CBOR)",
//!   RFC 8949 (2020), doi:10.17487/RFC8949.

use serde::{Deserialize, Serialize};

/// The format version every message carries; a reader rejects any other.
pub const FORMAT_VERSION: u32 = 1;

/// The largest payload a reader decodes (bytes): a state message of a 3-D
/// agent is under 200 bytes.
pub const MAX_MESSAGE_BYTES: usize = 4096;

/// The largest magnitude of a coordinate, velocity or input a reader
/// accepts: 10⁷ (m, m/s, m/s²), beyond any swarm's extent on Earth
/// (the Earth's diameter is 1.3·10⁷ m) and far beyond any vehicle's
/// speed, so a valid message never reaches it and a huge one is an error.
pub const MAX_MAGNITUDE: f64 = 1.0e7;

/// The longest swarm name or node name in a key (bytes).
pub const MAX_NAME_BYTES: usize = 64;

/// Why a payload was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// The payload is larger than [`MAX_MESSAGE_BYTES`].
    #[error("{key}: payload of {bytes} bytes is over the limit of {MAX_MESSAGE_BYTES}")]
    TooLarge {
        /// Key expression it came on.
        key: String,
        /// Its size.
        bytes: usize,
    },
    /// Not CBOR, or not the message the key calls for.
    #[error("{key}: malformed message: {reason}")]
    Malformed {
        /// Key expression it came on.
        key: String,
        /// The decoder's words.
        reason: String,
    },
    /// A format version this reader does not know.
    #[error("{key}: format version {found}, this reader knows only {FORMAT_VERSION}")]
    Version {
        /// Key expression it came on.
        key: String,
        /// The version found.
        found: u64,
    },
    /// A field with a value outside its range.
    #[error("{key}: field {field}: {reason}")]
    Field {
        /// Key expression it came on.
        key: String,
        /// The field.
        field: &'static str,
        /// What is expected.
        reason: String,
    },
    /// A number that is NaN or infinite.
    #[error("{key}: field {field}: {value} is not a finite number")]
    NonFinite {
        /// Key expression it came on.
        key: String,
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A number beyond [`MAX_MAGNITUDE`].
    #[error("{key}: field {field}: {value:e} is beyond ±{MAX_MAGNITUDE:e}")]
    OutOfRange {
        /// Key expression it came on.
        key: String,
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A key expression outside the layout of this module.
    #[error(
        "{key}: not a key of skein's layout (skein/<swarm>/agent/<id>/state, …/leader/state, …/clock, …/node/<name>/hello, …/alliance/<a>/aa)"
    )]
    UnknownKey {
        /// The key.
        key: String,
    },
}

/// What a lockstep state message is a sample of ([`StateMsg::stage`]).
pub mod stage {
    /// The initial state, before the first step.
    pub const INITIAL: u8 = 0;
    /// The argument of the second RK4 stage, `y_n + h/2 k1`.
    pub const K2: u8 = 1;
    /// The argument of the third RK4 stage, `y_n + h/2 k2`.
    pub const K3: u8 = 2;
    /// The argument of the fourth RK4 stage, `y_n + h k3`.
    pub const K4: u8 = 3;
    /// The state at the end of the step, `y_{n+1}`.
    pub const END: u8 = 4;
    /// An output sample inside the step (dense output at `t`).
    pub const SAMPLE: u8 = 5;
    /// A real-time state beacon (no lockstep round).
    pub const BEACON: u8 = 6;
    /// The node is leaving (SIGTERM): its last message.
    pub const LEAVING: u8 = 7;
    /// The largest stage number.
    pub const MAX: u8 = LEAVING;
}

/// An agent's state: `skein/<swarm>/agent/<id>/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateMsg {
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// The agent's 1-based id (as in scenario files and `trajectory.csv`).
    pub id: u32,
    /// The sender's message counter, from 0, one per message.
    pub seq: u64,
    /// Lockstep: the step this state belongs to (0 before the first);
    /// real time: the control tick.
    pub step: u64,
    /// What the state is ([`stage`]).
    pub stage: u8,
    /// The sender's time of the state (s, simulation clock).
    pub t: f64,
    /// Position (`dim` numbers).
    pub x: Vec<f64>,
    /// Velocity (`dim` numbers).
    pub v: Vec<f64>,
    /// `aa`, `follower` or `failed`.
    pub role: String,
    /// The agent's 1-based alliance.
    pub alliance: u32,
    /// Its slot in the alliance's formation frame (`dim` numbers), if the
    /// alliance flies a shape.
    pub slot: Option<Vec<f64>>,
}

/// The virtual leader's state: `skein/<swarm>/leader/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeaderMsg {
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// The sender's message counter.
    pub seq: u64,
    /// Lockstep step (or real-time tick).
    pub step: u64,
    /// Time of the state (s).
    pub t: f64,
    /// `x_l`.
    pub x: Vec<f64>,
    /// `v_l`.
    pub v: Vec<f64>,
    /// `u_l`, the mission's feed-forward.
    pub u: Vec<f64>,
}

/// The coordinator's clock: `skein/<swarm>/clock`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClockMsg {
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// `start`: every node is connected, begin; `stop`: end now.
    pub command: String,
    /// Number of nodes taking part (agents and recorder).
    pub nodes: u32,
    /// Real time: the UNIX time (s) of `t = 0` (absent in lockstep).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epoch: Option<f64>,
}

/// A node announcing itself: `skein/<swarm>/node/<name>/hello`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HelloMsg {
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// The node's name (`agent-3`, `leader`, `recorder`).
    pub name: String,
    /// How many other nodes it has heard a hello from.
    pub heard: u32,
}

/// An AA's claim on its alliance, or its resignation:
/// `skein/<swarm>/alliance/<a>/aa` (the election of [`crate::election`]).
///
/// `dist2` and `degree` are the claimant's standing by the takeover rule
/// when it claimed, frozen for the claim's life: every reader ranks two
/// claims of one alliance by them alone, ties to the lower id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AaMsg {
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// The alliance (1-based, the key's `<a>`).
    pub alliance: u32,
    /// The claimant, the AA it announces (1-based agent id).
    pub aa: u32,
    /// The sender's counter of alliance messages, from 0.
    pub seq: u64,
    /// The sender's time of this message (s, its clock).
    pub t: f64,
    /// `claim`: the sender leads the alliance; `resign`: it no longer does.
    pub status: String,
    /// When the claim was made (s; 0 for the scenario's AA).
    pub elected_t: f64,
    /// The claimant's squared distance to the alliance's anchor
    /// `x_l + c_a` at `elected_t` (m², finite, ≥ 0).
    pub dist2: f64,
    /// Its number of communication neighbours in the alliance at `elected_t`.
    pub degree: u32,
    /// The AA whose loss the claim follows (1-based id; 0: none, the
    /// scenario's AA).
    pub replaces: u32,
}

/// The values of [`AaMsg::status`].
pub const AA_STATUSES: [&str; 2] = ["claim", "resign"];

/// A decoded message.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// An agent's state.
    State(StateMsg),
    /// The virtual leader's state.
    Leader(LeaderMsg),
    /// The clock.
    Clock(ClockMsg),
    /// A hello.
    Hello(HelloMsg),
    /// An alliance's AA claim or resignation.
    Aa(AaMsg),
}

/// The key expression prefix of a swarm: `skein/<swarm>`.
pub fn prefix(swarm: &str) -> String {
    format!("skein/{swarm}")
}

/// `skein/<swarm>/agent/<id>/state` (`id` 1-based).
pub fn state_key(swarm: &str, id: u32) -> String {
    format!("skein/{swarm}/agent/{id}/state")
}

/// `skein/<swarm>/leader/state`.
pub fn leader_key(swarm: &str) -> String {
    format!("skein/{swarm}/leader/state")
}

/// `skein/<swarm>/clock`.
pub fn clock_key(swarm: &str) -> String {
    format!("skein/{swarm}/clock")
}

/// `skein/<swarm>/node/<name>/hello`.
pub fn hello_key(swarm: &str, name: &str) -> String {
    format!("skein/{swarm}/node/{name}/hello")
}

/// `skein/<swarm>/alliance/<a>/aa` (`a` 1-based).
pub fn aa_key(swarm: &str, alliance: u32) -> String {
    format!("skein/{swarm}/alliance/{alliance}/aa")
}

/// Checks a swarm or node name: 1 to [`MAX_NAME_BYTES`] bytes of ASCII
/// letters, digits, `-` and `_` (no key-expression syntax).
pub fn check_name(what: &str, name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_BYTES
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(format!("{what} {name:?}: expected 1 to {MAX_NAME_BYTES} ASCII letters, digits, '-' or '_'"))
    }
}

/// The CBOR encoding of `msg`.
pub fn encode(msg: &Message) -> Vec<u8> {
    let mut out = Vec::with_capacity(160);
    let written = match msg {
        Message::State(m) => ciborium::into_writer(m, &mut out),
        Message::Leader(m) => ciborium::into_writer(m, &mut out),
        Message::Clock(m) => ciborium::into_writer(m, &mut out),
        Message::Hello(m) => ciborium::into_writer(m, &mut out),
        Message::Aa(m) => ciborium::into_writer(m, &mut out),
    };
    // Writing plain structs into a Vec cannot fail.
    written.expect("CBOR encoding into memory");
    out
}

/// The key expression `msg` is published on.
pub fn key_of(swarm: &str, msg: &Message) -> String {
    match msg {
        Message::State(m) => state_key(swarm, m.id),
        Message::Leader(_) => leader_key(swarm),
        Message::Clock(_) => clock_key(swarm),
        Message::Hello(m) => hello_key(swarm, &m.name),
        Message::Aa(m) => aa_key(swarm, m.alliance),
    }
}

/// Only the version, read first so that a message of another version is
/// named as such and not as malformed.
#[derive(Deserialize)]
struct Versioned {
    version: u64,
}

/// What a key expression of the layout names.
#[derive(Debug, Clone, PartialEq)]
enum KeyKind {
    State(u32),
    Leader,
    Clock,
    Hello(String),
    Aa(u32),
}

fn key_kind(key: &str) -> Option<KeyKind> {
    let parts: Vec<&str> = key.split('/').collect();
    let name_ok = |s: &str| check_name("", s).is_ok();
    let number = |s: &str| s.parse::<u32>().ok().filter(|&i| i >= 1 && s.bytes().all(|b| b.is_ascii_digit()));
    match parts.as_slice() {
        ["skein", swarm, "agent", id, "state"] if name_ok(swarm) => number(id).map(KeyKind::State),
        ["skein", swarm, "alliance", a, "aa"] if name_ok(swarm) => number(a).map(KeyKind::Aa),
        ["skein", swarm, "leader", "state"] if name_ok(swarm) => Some(KeyKind::Leader),
        ["skein", swarm, "clock"] if name_ok(swarm) => Some(KeyKind::Clock),
        ["skein", swarm, "node", name, "hello"] if name_ok(swarm) && name_ok(name) => {
            Some(KeyKind::Hello(name.to_string()))
        }
        _ => None,
    }
}

fn from_cbor<T: serde::de::DeserializeOwned>(key: &str, bytes: &[u8]) -> Result<T, WireError> {
    ciborium::from_reader(bytes).map_err(|e| WireError::Malformed { key: key.to_string(), reason: e.to_string() })
}

/// Decodes a payload received on `key` for a swarm of dimension `dim`
/// (module docs: every rejection is a [`WireError`]).
pub fn decode(key: &str, bytes: &[u8], dim: usize) -> Result<Message, WireError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(WireError::TooLarge { key: key.to_string(), bytes: bytes.len() });
    }
    let kind = key_kind(key).ok_or_else(|| WireError::UnknownKey { key: key.to_string() })?;
    let Versioned { version } = from_cbor(key, bytes)?;
    if version != FORMAT_VERSION as u64 {
        return Err(WireError::Version { key: key.to_string(), found: version });
    }
    let field = |field: &'static str, reason: String| WireError::Field { key: key.to_string(), field, reason };
    let vector = |field: &'static str, v: &[f64]| {
        if v.len() != dim {
            return Err(field_err(key, field, format!("{} numbers, the swarm is {dim}-D", v.len())));
        }
        v.iter().try_for_each(|&value| number(key, field, value, MAX_MAGNITUDE))
    };
    Ok(match kind {
        KeyKind::State(id) => {
            let m: StateMsg = from_cbor(key, bytes)?;
            if m.id != id {
                return Err(field("id", format!("{} on the key of agent {id}", m.id)));
            }
            number(key, "t", m.t, f64::MAX)?;
            if m.stage > stage::MAX {
                return Err(field("stage", format!("{}, expected 0..={}", m.stage, stage::MAX)));
            }
            if !matches!(m.role.as_str(), "aa" | "follower" | "failed") {
                return Err(field("role", format!("{:?}, expected aa, follower or failed", m.role)));
            }
            if m.alliance == 0 {
                return Err(field("alliance", "0, alliances are 1-based".into()));
            }
            vector("x", &m.x)?;
            vector("v", &m.v)?;
            if let Some(s) = &m.slot {
                vector("slot", s)?;
            }
            Message::State(m)
        }
        KeyKind::Leader => {
            let m: LeaderMsg = from_cbor(key, bytes)?;
            number(key, "t", m.t, f64::MAX)?;
            vector("x", &m.x)?;
            vector("v", &m.v)?;
            vector("u", &m.u)?;
            Message::Leader(m)
        }
        KeyKind::Clock => {
            let m: ClockMsg = from_cbor(key, bytes)?;
            if !matches!(m.command.as_str(), "start" | "stop") {
                return Err(field("command", format!("{:?}, expected start or stop", m.command)));
            }
            if let Some(e) = m.epoch {
                number(key, "epoch", e, 1.0e11)?;
            }
            Message::Clock(m)
        }
        KeyKind::Hello(name) => {
            let m: HelloMsg = from_cbor(key, bytes)?;
            if m.name != name {
                return Err(field("name", format!("{:?} on the key of node {name:?}", m.name)));
            }
            Message::Hello(m)
        }
        KeyKind::Aa(a) => {
            let m: AaMsg = from_cbor(key, bytes)?;
            if m.alliance != a {
                return Err(field("alliance", format!("{} on the key of alliance {a}", m.alliance)));
            }
            if m.aa == 0 {
                return Err(field("aa", "0, agent ids are 1-based".into()));
            }
            if !AA_STATUSES.contains(&m.status.as_str()) {
                return Err(field("status", format!("{:?}, expected claim or resign", m.status)));
            }
            if !(m.dist2.is_finite() && m.dist2 >= 0.0) {
                return Err(field("dist2", format!("{}, expected a finite number ≥ 0", m.dist2)));
            }
            for (name, v) in [("t", m.t), ("elected_t", m.elected_t)] {
                if !v.is_finite() {
                    return Err(field(name, format!("{v}, expected a finite time")));
                }
            }
            Message::Aa(m)
        }
    })
}

/// Checks that `value` is finite and at most `bound` in magnitude.
fn number(key: &str, field: &'static str, value: f64, bound: f64) -> Result<(), WireError> {
    if !value.is_finite() {
        return Err(WireError::NonFinite { key: key.to_string(), field, value });
    }
    if value.abs() > bound {
        return Err(WireError::OutOfRange { key: key.to_string(), field, value });
    }
    Ok(())
}

fn field_err(key: &str, field: &'static str, reason: String) -> WireError {
    WireError::Field { key: key.to_string(), field, reason }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(id: u32, x: Vec<f64>) -> StateMsg {
        StateMsg {
            version: FORMAT_VERSION,
            id,
            seq: 7,
            step: 3,
            stage: stage::K3,
            t: 0.125,
            v: vec![-0.0, f64::MIN_POSITIVE],
            x,
            role: "aa".into(),
            alliance: 1,
            slot: None,
        }
    }

    #[test]
    fn state_round_trips_bit_for_bit() {
        // Values whose bits a lossy float encoding would change.
        let x = vec![0.1 + 0.2, -1.0e-300_f64 / 3.0];
        let m = Message::State(state(2, x.clone()));
        let bytes = encode(&m);
        assert!(bytes.len() < 160, "{} bytes", bytes.len());
        let Message::State(back) = decode(&state_key("s", 2), &bytes, 2).unwrap() else { panic!("not a state") };
        assert_eq!(
            back.x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            x.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(back.v[0].to_bits(), (-0.0f64).to_bits());
        assert_eq!(Message::State(back), m);
    }

    #[test]
    fn unknown_version_is_rejected_by_name() {
        let mut s = state(1, vec![1.0, 2.0]);
        s.version = 2;
        let bytes = encode(&Message::State(s));
        let e = decode(&state_key("s", 1), &bytes, 2).unwrap_err();
        assert_eq!(e, WireError::Version { key: "skein/s/agent/1/state".into(), found: 2 });
    }

    #[test]
    fn malformed_and_oversized_payloads_are_errors() {
        let key = state_key("s", 1);
        assert!(matches!(decode(&key, b"\xff\x00garbage", 2), Err(WireError::Malformed { .. })));
        assert!(matches!(decode(&key, &[], 2), Err(WireError::Malformed { .. })));
        let big = vec![0u8; MAX_MESSAGE_BYTES + 1];
        assert!(
            matches!(decode(&key, &big, 2), Err(WireError::TooLarge { bytes, .. }) if bytes == MAX_MESSAGE_BYTES + 1)
        );
        // A valid leader message on an agent's key is not a state.
        let leader = encode(&Message::Leader(LeaderMsg {
            version: 1,
            seq: 0,
            step: 0,
            t: 0.0,
            x: vec![0.0; 2],
            v: vec![0.0; 2],
            u: vec![0.0; 2],
        }));
        assert!(matches!(decode(&key, &leader, 2), Err(WireError::Malformed { .. })));
        // Every truncation of a valid message is rejected, none panics.
        let bytes = encode(&Message::State(state(1, vec![1.0, 2.0])));
        for cut in 0..bytes.len() {
            assert!(decode(&key, &bytes[..cut], 2).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn fields_are_checked_against_the_key_and_the_dimension() {
        let bytes = encode(&Message::State(state(3, vec![1.0, 2.0])));
        assert!(matches!(decode(&state_key("s", 1), &bytes, 2), Err(WireError::Field { field: "id", .. })));
        assert!(matches!(decode(&state_key("s", 3), &bytes, 3), Err(WireError::Field { field: "x", .. })));
        assert!(matches!(decode("skein/s/agent/0/state", &bytes, 2), Err(WireError::UnknownKey { .. })));
        assert!(matches!(decode("skein/s/agent/+3/state", &bytes, 2), Err(WireError::UnknownKey { .. })));
        assert!(matches!(decode("other/s/clock", &bytes, 2), Err(WireError::UnknownKey { .. })));
        let mut s = state(3, vec![1.0, 2.0]);
        s.role = "king".into();
        let e = decode(&state_key("s", 3), &encode(&Message::State(s)), 2).unwrap_err();
        assert!(matches!(e, WireError::Field { field: "role", .. }));
    }

    #[test]
    fn non_finite_and_huge_numbers_are_rejected() {
        let key = state_key("s", 1);
        for (x, nonfinite) in [(f64::NAN, true), (f64::INFINITY, true), (f64::NEG_INFINITY, true), (-2e7, false)] {
            let e = decode(&key, &encode(&Message::State(state(1, vec![0.0, x]))), 2).unwrap_err();
            match nonfinite {
                true => assert!(matches!(e, WireError::NonFinite { field: "x", .. }), "{x}: {e}"),
                false => assert!(matches!(e, WireError::OutOfRange { field: "x", .. }), "{x}: {e}"),
            }
        }
        let mut s = state(1, vec![MAX_MAGNITUDE, -MAX_MAGNITUDE]);
        assert!(decode(&key, &encode(&Message::State(s.clone())), 2).is_ok());
        s.t = f64::NAN;
        let e = decode(&key, &encode(&Message::State(s)), 2).unwrap_err();
        assert!(matches!(e, WireError::NonFinite { field: "t", .. }), "{e}");
    }

    #[test]
    fn aa_claims_round_trip_and_are_checked() {
        let m = AaMsg {
            version: FORMAT_VERSION,
            alliance: 2,
            aa: 7,
            seq: 4,
            t: 15.25,
            status: "claim".into(),
            elected_t: 15.0,
            dist2: 0.1 + 0.2,
            degree: 3,
            replaces: 5,
        };
        let key = aa_key("s", 2);
        assert_eq!(key, "skein/s/alliance/2/aa");
        assert_eq!(key_of("s", &Message::Aa(m.clone())), key);
        let bytes = encode(&Message::Aa(m.clone()));
        assert!(bytes.len() < 160, "{} bytes", bytes.len());
        assert_eq!(decode(&key, &bytes, 2).unwrap(), Message::Aa(m.clone()));
        let bad = |f: fn(&mut AaMsg)| {
            let mut b = m.clone();
            f(&mut b);
            decode(&key, &encode(&Message::Aa(b)), 2).unwrap_err()
        };
        assert!(matches!(bad(|b| b.alliance = 3), WireError::Field { field: "alliance", .. }));
        assert!(matches!(bad(|b| b.aa = 0), WireError::Field { field: "aa", .. }));
        assert!(matches!(bad(|b| b.status = "abdicate".into()), WireError::Field { field: "status", .. }));
        assert!(matches!(bad(|b| b.dist2 = f64::NAN), WireError::Field { field: "dist2", .. }));
        assert!(matches!(bad(|b| b.dist2 = -1.0), WireError::Field { field: "dist2", .. }));
        assert!(matches!(bad(|b| b.elected_t = f64::INFINITY), WireError::Field { field: "elected_t", .. }));
        assert!(matches!(bad(|b| b.version = 2), WireError::Version { found: 2, .. }));
        assert!(matches!(decode("skein/s/alliance/0/aa", &bytes, 2), Err(WireError::UnknownKey { .. })));
        assert!(matches!(decode("skein/s/alliance/x/aa", &bytes, 2), Err(WireError::UnknownKey { .. })));
        // A state on the alliance key is not a claim.
        let state = encode(&Message::State(state(2, vec![1.0, 2.0])));
        assert!(matches!(decode(&key, &state, 2), Err(WireError::Malformed { .. })));
    }

    #[test]
    fn names_are_checked() {
        assert!(check_name("swarm", "paper-fig4_2").is_ok());
        for bad in ["", "a/b", "a*", "é", &"x".repeat(MAX_NAME_BYTES + 1)] {
            assert!(check_name("swarm", bad).is_err(), "{bad:?}");
        }
    }
}
