//! # Authenticated messages
//!
//! [`Sealed`] is an [`Endpoint`] around another: it wraps every payload it
//! publishes in an **envelope** and opens every envelope it receives before
//! handing the payload on, dropping (and counting, [`DropCounts`]) what
//! fails a check. The node above sees the same [`Endpoint`], so lockstep
//! and real-time nodes work unchanged. The envelope is one CBOR map:
//!
//! | field  | value                                                     |
//! |--------|-----------------------------------------------------------|
//! | `v`    | [`ENVELOPE_VERSION`]                                      |
//! | `from` | the sender's member name (`agent-3`, `leader`, `recorder`)|
//! | `seq`  | the sender's message counter (below)                      |
//! | `time` | the sender's clock ([`Freshness`])                        |
//! | `body` | the payload (a [`crate::wire`] message), bytes            |
//! | `tag`  | Ed25519 signature (64 bytes) or HMAC-SHA-256 (32 bytes)   |
//!
//! The tag covers a domain label, the swarm, the **key expression**, `from`,
//! `seq`, `time` and `body` (each length-prefixed), so a valid message
//! cannot be moved to another key, another swarm or another sender.
//!
//! A received envelope is accepted when, in this order (the first failure
//! names the [`Reason`]): it is at most [`wire::MAX_MESSAGE_BYTES`]; it is
//! CBOR with exactly the fields above; its version is known; `from` is a
//! roster member; `from` may publish on the key (**role**: an agent's keys
//! `…/agent/<id>/…` only from `agent-<id>`, `…/leader/…` only from
//! `leader`, `…/clock` only from `recorder`, the coordinator, `…/node/<name>/…`
//! only from `<name>`, `…/alliance/<k>/…` only from the member registered
//! as alliance `k`'s AA ([`Sealed::alliance_roles`]); any other key from
//! no one); the tag verifies; the body passes [`wire::decode`] (size,
//! version, fields, finite numbers within [`wire::MAX_MAGNITUDE`]); it is
//! fresh; and `seq` is above the last accepted from that sender.
//!
//! **Sequence numbers** start at the sender's wall clock in microseconds
//! since the Unix epoch when it opens the endpoint and grow by one per
//! message, so a restarted node's numbers stay above those of its earlier
//! runs; a receiver drops a `seq` below its own start minus
//! [`Policy::epoch_window`] (a message recorded in an earlier run).
//!
//! **Freshness** ([`Freshness`]): in real time, `time` is the sender's Unix
//! time (s), dropped when it differs from the receiver's by more than the
//! staleness limit. In lockstep, wall time would make results depend on
//! load, so `time` is the message's lockstep step (the `step` field of its
//! body) and the receiver's clock is the highest step it has published or
//! accepted: a message more than `max_behind` steps behind is dropped.
//! Lockstep rounds keep every agent within one step of the others (the
//! recorder, which does not publish, may lag, but reads each sender's
//! messages in order), so with the default of [`DEFAULT_STALE_STEPS`] no
//! valid message of a run is ever dropped and the run's numbers are those
//! of the unauthenticated run, bit for bit.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ciborium::Value;
use ed25519_dalek::{Signature, Signer};
use hmac::{Hmac, Mac};
use serde::Deserialize;
use sha2::Sha256;

use crate::bus::{Endpoint, TransportError};
use crate::keys::{Identity, Mode, Roster, Secret};
use crate::wire::{self, WireError};

/// The envelope format version.
pub const ENVELOPE_VERSION: u64 = 1;

/// Default lockstep staleness limit (steps behind the receiver's clock).
pub const DEFAULT_STALE_STEPS: u64 = 16;

/// Default real-time staleness limit: 2 s (clocks kept within a few ms by
/// NTP or GNSS; a radio's retries and queues take well under a second).
pub const DEFAULT_STALE_WALL: Duration = Duration::from_secs(2);

/// Default [`Policy::epoch_window`]: 10 minutes.
pub const DEFAULT_EPOCH_WINDOW: Duration = Duration::from_secs(600);

/// How many dropped payloads one [`Sealed`] `recv` checks after its timeout
/// has passed before it returns (so a caller draining with a zero timeout
/// gets through a backlog of garbage, in bounded time).
pub const MAX_DROPS_PAST_TIMEOUT: usize = 1024;

/// The label that opens every signed byte string.
const DOMAIN: &[u8] = b"skein-auth-1\0";

type HmacSha256 = Hmac<Sha256>;

/// How freshness is judged (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Freshness {
    /// Lockstep: `time` is the step; drop a message more than this many
    /// steps behind the receiver's clock.
    Steps(u64),
    /// Real time: `time` is Unix time; drop a message whose time differs
    /// from the receiver's by more than this.
    Wall(Duration),
}

/// What a [`Sealed`] endpoint accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Policy {
    /// The staleness rule.
    pub freshness: Freshness,
    /// How far before the receiver's start a sender may have started.
    pub epoch_window: Duration,
}

impl Policy {
    /// Lockstep with [`DEFAULT_STALE_STEPS`].
    pub fn lockstep() -> Self {
        Policy { freshness: Freshness::Steps(DEFAULT_STALE_STEPS), epoch_window: DEFAULT_EPOCH_WINDOW }
    }

    /// Real time with [`DEFAULT_STALE_WALL`].
    pub fn real_time() -> Self {
        Policy { freshness: Freshness::Wall(DEFAULT_STALE_WALL), epoch_window: DEFAULT_EPOCH_WINDOW }
    }
}

/// Why a received payload was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reason {
    /// Over the size cap.
    TooLarge,
    /// Not CBOR, or not an envelope / message of the key (a missing,
    /// extra or mistyped field, a truncation).
    Malformed,
    /// An envelope or message version this reader does not know.
    Version,
    /// `from` is not in the roster.
    UnknownSender,
    /// The sender may not publish on this key (or the key is outside the layout).
    Role,
    /// The signature or MAC does not verify.
    BadTag,
    /// A number in the message is NaN or infinite.
    NonFinite,
    /// A number beyond [`wire::MAX_MAGNITUDE`].
    OutOfRange,
    /// Another field outside its range (an id not matching its key, a
    /// vector of the wrong length, an unknown role).
    Field,
    /// Older than the staleness limit, or from before the receiver's epoch.
    Stale,
    /// A sequence number at or below the last accepted from that sender.
    Replay,
}

impl Reason {
    /// Every reason, in counter order.
    pub const ALL: [Reason; 11] = [
        Reason::TooLarge,
        Reason::Malformed,
        Reason::Version,
        Reason::UnknownSender,
        Reason::Role,
        Reason::BadTag,
        Reason::NonFinite,
        Reason::OutOfRange,
        Reason::Field,
        Reason::Stale,
        Reason::Replay,
    ];

    /// The counter's name (`summary.json`, docs/security.md).
    pub fn name(self) -> &'static str {
        match self {
            Reason::TooLarge => "too_large",
            Reason::Malformed => "malformed",
            Reason::Version => "version",
            Reason::UnknownSender => "unknown_sender",
            Reason::Role => "role",
            Reason::BadTag => "bad_tag",
            Reason::NonFinite => "non_finite",
            Reason::OutOfRange => "out_of_range",
            Reason::Field => "field",
            Reason::Stale => "stale",
            Reason::Replay => "replay",
        }
    }

    /// The reason of a decoder's error.
    pub fn of(e: &WireError) -> Reason {
        match e {
            WireError::TooLarge { .. } => Reason::TooLarge,
            WireError::Malformed { .. } => Reason::Malformed,
            WireError::Version { .. } => Reason::Version,
            WireError::Field { .. } => Reason::Field,
            WireError::NonFinite { .. } => Reason::NonFinite,
            WireError::OutOfRange { .. } => Reason::OutOfRange,
            WireError::UnknownKey { .. } => Reason::Role,
        }
    }
}

/// Counters of accepted and dropped payloads, shared with whoever reads
/// them (the node's log, the launcher's `summary.json`).
#[derive(Debug, Default)]
pub struct DropCounts {
    dropped: [AtomicU64; Reason::ALL.len()],
    accepted: AtomicU64,
}

impl DropCounts {
    /// Counts one payload dropped for `reason`.
    pub fn add(&self, reason: Reason) {
        self.dropped[reason as usize].fetch_add(1, Ordering::Relaxed);
    }

    /// Payloads dropped for `reason` so far.
    pub fn get(&self, reason: Reason) -> u64 {
        self.dropped[reason as usize].load(Ordering::Relaxed)
    }

    /// Payloads dropped for any reason.
    pub fn total(&self) -> u64 {
        Reason::ALL.iter().map(|&r| self.get(r)).sum()
    }

    /// Payloads accepted.
    pub fn accepted(&self) -> u64 {
        self.accepted.load(Ordering::Relaxed)
    }

    /// Every reason's counter by name (zeros included).
    pub fn snapshot(&self) -> BTreeMap<String, u64> {
        Reason::ALL.iter().map(|&r| (r.name().to_string(), self.get(r))).collect()
    }
}

/// A log line at most once per `period`, with the number of lines
/// suppressed since the last one.
#[derive(Debug)]
pub struct RateLimitedLog {
    period: Duration,
    last: Option<Instant>,
    suppressed: u64,
}

impl RateLimitedLog {
    /// At most one line per `period`.
    pub fn new(period: Duration) -> Self {
        Self { period, last: None, suppressed: 0 }
    }

    /// Writes `line()` to stderr unless a line was written within the
    /// period; returns whether it wrote.
    pub fn note(&mut self, line: impl FnOnce() -> String) -> bool {
        let now = Instant::now();
        if self.last.is_some_and(|t| now.duration_since(t) < self.period) {
            self.suppressed += 1;
            return false;
        }
        let more = match self.suppressed {
            0 => String::new(),
            k => format!(" ({k} more since the last line)"),
        };
        eprintln!("{}{more}", line());
        self.last = Some(now);
        self.suppressed = 0;
        true
    }
}

/// The sender's Unix time (s).
fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// The byte string the tag covers (module docs).
fn signed_bytes(out: &mut Vec<u8>, swarm: &str, key: &str, from: &str, seq: u64, time: f64, body: &[u8]) {
    out.clear();
    out.extend_from_slice(DOMAIN);
    for part in [swarm.as_bytes(), key.as_bytes(), from.as_bytes()] {
        out.extend_from_slice(&(part.len() as u32).to_be_bytes());
        out.extend_from_slice(part);
    }
    out.extend_from_slice(&seq.to_be_bytes());
    out.extend_from_slice(&time.to_bits().to_be_bytes());
    out.extend_from_slice(&(body.len() as u32).to_be_bytes());
    out.extend_from_slice(body);
}

/// A decoded envelope (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    /// Sender.
    pub from: String,
    /// Sequence number.
    pub seq: u64,
    /// Sender's clock.
    pub time: f64,
    /// The payload.
    pub body: Vec<u8>,
    /// Signature or MAC.
    pub tag: Vec<u8>,
}

impl Envelope {
    /// The CBOR encoding (version [`ENVELOPE_VERSION`]).
    pub fn encode(&self) -> Vec<u8> {
        let text = |s: &str| Value::Text(s.to_string());
        let map = Value::Map(vec![
            (text("v"), Value::Integer(ENVELOPE_VERSION.into())),
            (text("from"), text(&self.from)),
            (text("seq"), Value::Integer(self.seq.into())),
            (text("time"), Value::Float(self.time)),
            (text("body"), Value::Bytes(self.body.clone())),
            (text("tag"), Value::Bytes(self.tag.clone())),
        ]);
        let mut out = Vec::with_capacity(self.body.len() + 128);
        ciborium::into_writer(&map, &mut out).expect("CBOR encoding into memory");
        out
    }

    /// Decodes an envelope: at most [`wire::MAX_MESSAGE_BYTES`], exactly
    /// the fields of the module docs, version [`ENVELOPE_VERSION`].
    pub fn decode(bytes: &[u8]) -> Result<Envelope, (Reason, String)> {
        if bytes.len() > wire::MAX_MESSAGE_BYTES {
            return Err((Reason::TooLarge, format!("{} bytes, over {}", bytes.len(), wire::MAX_MESSAGE_BYTES)));
        }
        let bad = |why: String| (Reason::Malformed, why);
        let value: Value = ciborium::from_reader(bytes).map_err(|e| bad(format!("not CBOR: {e}")))?;
        let Value::Map(fields) = value else { return Err(bad("not a CBOR map".into())) };
        let (mut v, mut from, mut seq, mut time, mut body, mut tag) = (None, None, None, None, None, None);
        for (k, val) in fields {
            let Value::Text(k) = k else { return Err(bad("a field name that is not text".into())) };
            let dup = match (k.as_str(), val) {
                ("v", Value::Integer(i)) => v.replace(u64::try_from(i).unwrap_or(u64::MAX)).is_some(),
                ("from", Value::Text(s)) => from.replace(s).is_some(),
                ("seq", Value::Integer(i)) => {
                    let i = u64::try_from(i).map_err(|_| bad("seq: not a u64".into()))?;
                    seq.replace(i).is_some()
                }
                ("time", Value::Float(f)) => time.replace(f).is_some(),
                ("body", Value::Bytes(b)) => body.replace(b).is_some(),
                ("tag", Value::Bytes(b)) => tag.replace(b).is_some(),
                (k, _) => return Err(bad(format!("field {k:?}: unknown, or not of its type"))),
            };
            if dup {
                return Err(bad(format!("field {k:?} twice")));
            }
        }
        match v {
            Some(ENVELOPE_VERSION) => {}
            Some(other) => return Err((Reason::Version, format!("envelope version {other}"))),
            None => return Err(bad("no field v".into())),
        }
        let missing = |f: &str| bad(format!("no field {f}"));
        Ok(Envelope {
            from: from.ok_or_else(|| missing("from"))?,
            seq: seq.ok_or_else(|| missing("seq"))?,
            time: time.ok_or_else(|| missing("time"))?,
            body: body.ok_or_else(|| missing("body"))?,
            tag: tag.ok_or_else(|| missing("tag"))?,
        })
    }
}

/// The `step` field of a message, if it has one.
#[derive(Deserialize)]
struct Stepped {
    step: Option<u64>,
}

/// Who is registered as each alliance's AA (1-based alliance → member).
pub type AllianceRoles = Arc<Mutex<BTreeMap<u32, String>>>;

/// An endpoint that signs what it publishes and checks what it receives
/// (module docs).
pub struct Sealed<E: Endpoint> {
    inner: E,
    swarm: String,
    dim: usize,
    me: Identity,
    roster: Arc<Roster>,
    policy: Policy,
    seq: u64,
    floor: u64,
    last: HashMap<String, u64>,
    clock: u64,
    counts: Arc<DropCounts>,
    log: RateLimitedLog,
    alliances: AllianceRoles,
    scratch: Vec<u8>,
}

impl<E: Endpoint> Sealed<E> {
    /// `inner`, publishing as `me` and accepting the members of `roster`
    /// for a swarm of dimension `dim`. `me` must be a member; in mode
    /// ed25519 its key must be the roster's.
    pub fn new(inner: E, roster: Arc<Roster>, me: Identity, dim: usize, policy: Policy) -> Result<Self, String> {
        let fits = match (&me.secret, roster.mode) {
            (Secret::Ed25519(k), Mode::Ed25519) => roster.public_key(&me.name) == Some(&k.verifying_key()),
            (Secret::Hmac(_), Mode::Hmac) => roster.contains(&me.name),
            _ => false,
        };
        if !fits {
            return Err(format!(
                "{}: its key is not the one the roster of swarm {} lists (mode {})",
                me.name,
                roster.swarm,
                roster.mode.name()
            ));
        }
        let start_us = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
        Ok(Self {
            inner,
            swarm: roster.swarm.clone(),
            dim,
            me,
            roster,
            policy,
            seq: start_us,
            floor: start_us.saturating_sub(policy.epoch_window.as_micros() as u64),
            last: HashMap::new(),
            clock: 0,
            counts: Arc::new(DropCounts::default()),
            log: RateLimitedLog::new(Duration::from_secs(1)),
            alliances: Arc::new(Mutex::new(BTreeMap::new())),
            scratch: Vec::with_capacity(512),
        })
    }

    /// The counters of this endpoint.
    pub fn counts(&self) -> Arc<DropCounts> {
        self.counts.clone()
    }

    /// The alliance → AA registry the role check of `…/alliance/<k>/…`
    /// keys reads (the node's election keeps it up to date).
    pub fn alliance_roles(&self) -> AllianceRoles {
        self.alliances.clone()
    }

    /// The member allowed to publish on `key` (module docs: role).
    fn publisher_of(&self, key: &str) -> Option<String> {
        let rest = key.strip_prefix("skein/")?.strip_prefix(self.swarm.as_str())?.strip_prefix('/')?;
        let parts: Vec<&str> = rest.split('/').collect();
        match parts.as_slice() {
            ["agent", id, _, ..] => Some(format!("agent-{id}")),
            ["leader", _, ..] => Some("leader".into()),
            ["clock"] => Some("recorder".into()),
            ["node", name, _, ..] => Some(name.to_string()),
            ["alliance", k, _, ..] => {
                let k: u32 = k.parse().ok()?;
                self.alliances.lock().unwrap_or_else(|e| e.into_inner()).get(&k).cloned()
            }
            _ => None,
        }
    }

    /// The tag of the byte string in `self.scratch`.
    fn tag(&self) -> Vec<u8> {
        match &self.me.secret {
            Secret::Ed25519(k) => k.sign(&self.scratch).to_bytes().to_vec(),
            Secret::Hmac(b) => {
                let mut m = HmacSha256::new_from_slice(b).expect("HMAC takes any key length");
                m.update(&self.scratch);
                m.finalize().into_bytes().to_vec()
            }
        }
    }

    /// Whether `tag` is `from`'s tag of the byte string in `self.scratch`.
    fn verify(&self, from: &str, tag: &[u8]) -> bool {
        match &self.me.secret {
            Secret::Ed25519(_) => {
                let Some(key) = self.roster.public_key(from) else { return false };
                let Ok(sig) = Signature::from_slice(tag) else { return false };
                key.verify_strict(&self.scratch, &sig).is_ok()
            }
            Secret::Hmac(b) => {
                let mut m = HmacSha256::new_from_slice(b).expect("HMAC takes any key length");
                m.update(&self.scratch);
                m.verify_slice(tag).is_ok()
            }
        }
    }

    /// Opens an envelope received on `key`: its body, or why it is dropped.
    pub fn open(&mut self, key: &str, bytes: &[u8]) -> Result<Vec<u8>, (Reason, String)> {
        let env = Envelope::decode(bytes)?;
        if !self.roster.contains(&env.from) {
            return Err((Reason::UnknownSender, format!("{:?} is not in the roster", env.from)));
        }
        if self.publisher_of(key).as_deref() != Some(env.from.as_str()) {
            return Err((Reason::Role, format!("{} may not publish here", env.from)));
        }
        let mut scratch = std::mem::take(&mut self.scratch);
        signed_bytes(&mut scratch, &self.swarm, key, &env.from, env.seq, env.time, &env.body);
        self.scratch = scratch;
        if !self.verify(&env.from, &env.tag) {
            return Err((Reason::BadTag, format!("the tag of {} does not verify", env.from)));
        }
        match wire::decode(key, &env.body, self.dim) {
            Ok(_) | Err(WireError::UnknownKey { .. }) => {}
            Err(e) => return Err((Reason::of(&e), e.to_string())),
        }
        if env.seq < self.floor {
            return Err((Reason::Stale, format!("seq {} is from before this run", env.seq)));
        }
        match self.policy.freshness {
            Freshness::Steps(behind) => {
                if !(env.time.is_finite() && env.time >= 0.0) || env.time + (behind as f64) < self.clock as f64 {
                    return Err((Reason::Stale, format!("step {} with the clock at {}", env.time, self.clock)));
                }
            }
            Freshness::Wall(max) => {
                let age = unix_now() - env.time;
                if age.is_nan() || age.abs() > max.as_secs_f64() {
                    return Err((Reason::Stale, format!("sent {age:.3} s ago, limit {max:?}")));
                }
            }
        }
        if self.last.get(&env.from).is_some_and(|&s| env.seq <= s) {
            return Err((Reason::Replay, format!("seq {} of {} already seen", env.seq, env.from)));
        }
        self.last.insert(env.from, env.seq);
        if let Freshness::Steps(_) = self.policy.freshness {
            self.clock = self.clock.max(env.time as u64);
        }
        Ok(env.body)
    }

    /// The envelope of `body` published on `key` (advances `seq`).
    pub fn seal(&mut self, key: &str, body: Vec<u8>) -> Vec<u8> {
        let time = match self.policy.freshness {
            Freshness::Steps(_) => {
                let step = ciborium::from_reader::<Stepped, _>(body.as_slice()).ok().and_then(|s| s.step);
                self.clock = self.clock.max(step.unwrap_or(0));
                step.unwrap_or(self.clock) as f64
            }
            Freshness::Wall(_) => unix_now(),
        };
        self.seq += 1;
        let mut scratch = std::mem::take(&mut self.scratch);
        signed_bytes(&mut scratch, &self.swarm, key, &self.me.name, self.seq, time, &body);
        self.scratch = scratch;
        let tag = self.tag();
        Envelope { from: self.me.name.clone(), seq: self.seq, time, body, tag }.encode()
    }
}

impl<E: Endpoint> Endpoint for Sealed<E> {
    fn publish(&mut self, key: &str, payload: Vec<u8>) -> Result<(), TransportError> {
        let sealed = self.seal(key, payload);
        if sealed.len() > wire::MAX_MESSAGE_BYTES {
            return Err(TransportError(format!(
                "{key}: a sealed message of {} bytes is over the limit of {}",
                sealed.len(),
                wire::MAX_MESSAGE_BYTES
            )));
        }
        self.inner.publish(key, sealed)
    }

    /// The next payload that passes every check; the ones that do not are
    /// counted and logged (at most a line a second) while the wait goes on.
    /// After the timeout, at most [`MAX_DROPS_PAST_TIMEOUT`] more queued
    /// payloads are checked in one call (a flood cannot hold the caller).
    fn recv(&mut self, timeout: Duration) -> Result<Option<(String, Vec<u8>)>, TransportError> {
        let until = Instant::now() + timeout;
        let mut late = 0;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            let Some((key, bytes)) = self.inner.recv(left)? else { return Ok(None) };
            match self.open(&key, &bytes) {
                Ok(body) => {
                    self.counts.accepted.fetch_add(1, Ordering::Relaxed);
                    return Ok(Some((key, body)));
                }
                Err((reason, why)) => {
                    self.counts.add(reason);
                    let me = &self.me.name;
                    self.log.note(|| format!("skein-node: {me}: dropped a message on {key}: {}: {why}", reason.name()));
                    if Instant::now() >= until {
                        late += 1;
                        if late >= MAX_DROPS_PAST_TIMEOUT {
                            return Ok(None);
                        }
                    }
                }
            }
        }
    }

    fn departures(&mut self) -> Vec<String> {
        self.inner.departures()
    }
}

/// `endpoint` sealed as member `name` of swarm `swarm`, with the roster
/// and the member's secret from a key folder written by
/// [`crate::keys::generate`] (`roster.toml`, the secret checked for its
/// mode); returns the endpoint and its counters.
pub fn seal_from_dir(
    endpoint: Box<dyn Endpoint>,
    dir: &std::path::Path,
    swarm: &str,
    name: &str,
    dim: usize,
    policy: Policy,
) -> anyhow::Result<(Box<dyn Endpoint>, Arc<DropCounts>)> {
    let roster = Roster::load(&crate::keys::roster_path(dir))?;
    if roster.swarm != swarm {
        anyhow::bail!("{}: the roster is swarm {:?}, this node's swarm is {swarm:?}", dir.display(), roster.swarm);
    }
    let me = crate::keys::load_identity(dir, &roster, name)?;
    let sealed = Sealed::new(endpoint, Arc::new(roster), me, dim, policy).map_err(|e| anyhow::anyhow!(e))?;
    let counts = sealed.counts();
    Ok((Box::new(sealed), counts))
}

/// Adds `counts` into a sum by reason name.
pub fn add_counts(sum: &mut BTreeMap<String, u64>, counts: &BTreeMap<String, u64>) {
    for (k, v) in counts {
        *sum.entry(k.clone()).or_insert(0) += v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::MemoryBus;
    use crate::keys::member_names;
    use crate::wire::{FORMAT_VERSION, LeaderMsg, Message};

    fn leader(step: u64, x: f64) -> Vec<u8> {
        wire::encode(&Message::Leader(LeaderMsg {
            version: FORMAT_VERSION,
            seq: step,
            step,
            t: 0.5,
            x: vec![x, 0.0],
            v: vec![0.0; 2],
            u: vec![0.0; 2],
        }))
    }

    fn pair(mode: Mode) -> (Sealed<crate::bus::MemoryEndpoint>, Sealed<crate::bus::MemoryEndpoint>, Vec<Identity>) {
        let (roster, ids) = Roster::generate("s", mode, &member_names(2)).unwrap();
        let roster = Arc::new(roster);
        let mut e = MemoryBus::endpoints(2);
        let b = e.pop().unwrap();
        let a = e.pop().unwrap();
        let by = |n: &str| ids.iter().find(|i| i.name == n).unwrap().clone();
        let sa = Sealed::new(a, roster.clone(), by("leader"), 2, Policy::lockstep()).unwrap();
        let sb = Sealed::new(b, roster, by("agent-1"), 2, Policy::lockstep()).unwrap();
        (sa, sb, ids)
    }

    const T: Duration = Duration::from_millis(20);

    #[test]
    fn a_sealed_message_opens_in_both_modes_and_any_changed_byte_is_dropped() {
        for mode in [Mode::Ed25519, Mode::Hmac] {
            let (mut a, mut b, _) = pair(mode);
            let key = wire::leader_key("s");
            let body = leader(3, 1.5);
            a.publish(&key, body.clone()).unwrap();
            assert_eq!(b.recv(T).unwrap(), Some((key.clone(), body.clone())));
            // Every single-bit change of the envelope is dropped, none accepted.
            let sealed = a.seal(&key, body.clone());
            for i in 0..sealed.len() {
                let mut m = sealed.clone();
                m[i] ^= 0x10;
                assert!(b.open(&key, &m).is_err(), "{mode:?}: byte {i} changed and accepted");
            }
            assert_eq!(b.open(&key, &sealed).unwrap(), body);
            // The same message again is a replay.
            assert_eq!(b.open(&key, &sealed).unwrap_err().0, Reason::Replay);
        }
    }

    #[test]
    fn a_member_may_publish_only_on_its_own_keys() {
        let (mut a, mut b, _) = pair(Mode::Ed25519);
        let sealed = a.seal(&wire::state_key("s", 2), leader(0, 0.0));
        assert_eq!(b.open(&wire::state_key("s", 2), &sealed).unwrap_err().0, Reason::Role);
        // A valid envelope moved to another key does not verify there.
        let sealed = a.seal(&wire::leader_key("s"), leader(0, 0.0));
        assert_eq!(b.open("skein/s/leader/other", &sealed).unwrap_err().0, Reason::BadTag);
        assert_eq!(b.open("skein/other/leader/state", &sealed).unwrap_err().0, Reason::Role);
        // Alliance keys: only the registered AA.
        let key = "skein/s/alliance/1/aa";
        let claim = wire::encode(&Message::Aa(wire::AaMsg {
            version: FORMAT_VERSION,
            alliance: 1,
            aa: 1,
            seq: 0,
            t: 0.0,
            status: "claim".into(),
            elected_t: 0.0,
            dist2: 0.0,
            degree: 1,
            replaces: 0,
        }));
        let sealed = a.seal(key, claim.clone());
        assert_eq!(b.open(key, &sealed).unwrap_err().0, Reason::Role);
        b.alliance_roles().lock().unwrap().insert(1, "leader".into());
        assert_eq!(b.open(key, &sealed).unwrap(), claim);
    }

    #[test]
    fn stale_steps_and_old_epochs_are_dropped() {
        let (mut a, mut b, _) = pair(Mode::Hmac);
        let key = wire::leader_key("s");
        let old = a.seal(&key, leader(1, 0.0));
        let new = a.seal(&key, leader(1 + DEFAULT_STALE_STEPS + 1, 0.0));
        b.open(&key, &new).unwrap();
        assert_eq!(b.open(&key, &old).unwrap_err().0, Reason::Stale);
        // A sender whose counter started long before the receiver's run.
        a.seq = b.floor - 10;
        let early = a.seal(&key, leader(40, 0.0));
        assert_eq!(b.open(&key, &early).unwrap_err().0, Reason::Stale);
    }

    #[test]
    fn wall_clock_freshness() {
        let (mut a, mut b, _) = pair(Mode::Hmac);
        a.policy = Policy::real_time();
        b.policy = Policy::real_time();
        let key = wire::leader_key("s");
        let ok = a.seal(&key, leader(0, 0.0));
        b.open(&key, &ok).unwrap();
        // Sealed 10 s in the past: re-signed by hand with the old time.
        let seq = a.seq + 1;
        let time = unix_now() - 10.0;
        signed_bytes(&mut a.scratch, "s", &key, "leader", seq, time, &leader(0, 0.0));
        let tag = a.tag();
        let env = Envelope { from: "leader".into(), seq, time, body: leader(0, 0.0), tag }.encode();
        assert_eq!(b.open(&key, &env).unwrap_err().0, Reason::Stale);
    }

    #[test]
    fn non_finite_and_huge_numbers_in_signed_messages_are_dropped() {
        let (mut a, mut b, _) = pair(Mode::Ed25519);
        let key = wire::leader_key("s");
        for (x, reason) in
            [(f64::NAN, Reason::NonFinite), (f64::INFINITY, Reason::NonFinite), (1e300, Reason::OutOfRange)]
        {
            let sealed = a.seal(&key, leader(0, x));
            assert_eq!(b.open(&key, &sealed).unwrap_err().0, reason, "x = {x}");
        }
    }

    #[test]
    fn drops_are_counted_by_reason_and_the_log_is_rate_limited() {
        let (_a, mut b, _) = pair(Mode::Hmac);
        let mut log = RateLimitedLog::new(Duration::from_secs(3600));
        assert!(log.note(|| "first".into()));
        assert!(!log.note(|| "second".into()));
        let key = wire::leader_key("s");
        for m in [vec![0xff], vec![0u8; wire::MAX_MESSAGE_BYTES + 1]] {
            let (reason, _) = b.open(&key, &m).unwrap_err();
            b.counts.add(reason);
        }
        let c = b.counts();
        assert_eq!((c.get(Reason::Malformed), c.get(Reason::TooLarge), c.total()), (1, 1, 2));
        assert_eq!(c.snapshot().len(), Reason::ALL.len());
    }
}
