//! # Communication: beacons, latency, loss and staleness
//!
//! docs/model.md §7 lets every agent read its neighbours' exact states at every
//! instant. Real vehicles share state by radio. With a communication model
//! ([`Comm`], the scenario's `[comm]`) each agent's controller uses only the
//! latest message it has *received* from each neighbour, never the true
//! state. Links come in three tiers ([`Tier`]), each with its own
//! parameters ([`Link`]): `leader` (virtual leader → AA), `intra` (inside
//! an alliance) and `inter` (between alliances). Only communication
//! neighbours `C_i` exchange consensus messages, as in docs/model.md §3; the
//! leader talks to the AAs.
//!
//! ```text
//! beacons of sender j     t_{j,k} = (k + φ_j) / rate,  k = 0, 1, …     φ_j ∈ [0, 1) from the seed (phase = random)
//!                                                                      or φ_j = 0 (phase = aligned)
//! copy j → i is lost      with probability p = 1 − (1 − loss)(1 − p_d(|x_i − x_j|)), and always in an outage window
//!                         p_d(d) = clamp((d − d_0) / (d_1 − d_0), 0, 1),  d_0 = loss_start, d_1 = loss_range
//! else it arrives at      t_{j,k} + latency + jitter · w,   w uniform in [0, 1)
//! receiver i keeps        the newest message of each sender (by send time; an older one arriving late is dropped)
//! and uses                x̂_j(t) = x_j(t_{j,k})                               hold = zoh (default)
//!                         x̂_j(t) = x_j(t_{j,k}) + v_j(t_{j,k}) (t − t_{j,k})   hold = extrapolate
//!                         v̂_j(t) = v_j(t_{j,k})
//! until its age           t − t_{j,k} reaches staleness: then j leaves i's sums
//! ```
//!
//! in place of `x_j, v_j` in the consensus and shape terms of eq. 13. The
//! leader's message is `(x_l, v_l)` at its send time; an AA builds its
//! anchor `x̂_l + c_a (+ p_i)` from it (extrapolated the same way), and an AA
//! whose leader message is stale, or which has none yet, loses both leader
//! terms. **\[choice\]** The leader's feed-forward `u_l` is a mission plan
//! known to every agent, not a message. For the leader tier `d` is the
//! distance from the virtual leader's position `x_l` to the AA.
//!
//! - A link with `rate = inf` is **continuous** (the default of every tier):
//!   the receiver reads the true state, the ideal of docs/model.md §11 (exact shared states), except inside an
//!   outage window, where it holds the state of the window's start (aged
//!   and dropped like a message). Latency, jitter and loss need a finite rate.
//! - **Sensing** for the pair potential is `exact` (default: the true
//!   positions) or `sampled`: every agent's position and velocity is read
//!   at `sensing_rate` Hz, at `t = k / sensing_rate`, without loss or delay,
//!   and held by the same `hold` rule.
//! - Messages start empty: an agent has no message from anybody at
//!   `t = 0` **\[choice\]**; with a continuous tier nothing changes.
//!
//! The right-hand side then changes only at beacons, arrivals, expiries,
//! outage boundaries of continuous tiers and sensing instants; between them
//! it is smooth (in `t` through the extrapolation). The driver
//! ([`crate::simulate`]) makes the integrator land on each of them
//! ([`Comm::next_time`]), applies what is due ([`Comm::apply`])
//! and restarts it there, so the integration is exact for the sampled system.
//!
//! **Reproducible**: each loss draw and each jitter is a counter-based hash
//! (the SplitMix64 finaliser) of the seed and the message's identity
//! `(tier, sender, receiver, k)`, and each phase of `(seed, sender)`, so the
//! schedule depends on nothing but the scenario: never on processing order
//! or threads. Events of one instant are applied in a fixed order (outage
//! boundaries, arrivals, expiries, beacons, sensing; then by ids).
//!
//! **Counts** are per copy: a beacon heard by three neighbours is three
//! messages `sent`, each then `lost` (at its send time) or, at its
//! arrival, `delivered` (those that arrive after a newer one from the same
//! sender are also counted `out_of_order` and dropped); `sent = delivered +
//! lost + in_flight`. Continuous links send no messages.
//!
//! **News**: each message carries the time stamp of the newest leader
//! information upstream of its sender. An agent's stamp is the newest it has
//! received: the send time of a leader message (an AA), any stamp a
//! message brought it, and on continuous links at once the stamps of its
//! neighbours (an AA on a continuous leader link: `t` itself). The figure
//! `t − stamp` (from `t = 0` for an agent that has none) is the time an
//! agent has had no news from its AA path ([`Comm::sample`]).
//!
//! ## References
//! - G. L. Steele, D. Lea, C. H. Flood, "Fast splittable pseudorandom number
//!   generators", OOPSLA 2014, doi:10.1145/2660193.2660195 (SplitMix64).
//! - J. K. Salmon, M. A. Moraes, R. O. Dror, D. E. Shaw, "Parallel random
//!   numbers: as easy as 1, 2, 3", SC 2011, doi:10.1145/2063384.2063405
//!   (counter-based generators).

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::ops::Deref;
use std::sync::{Mutex, MutexGuard};

use crate::error::ModelError;
use crate::leader::Leader;
use crate::math::{Vector, vector_at};
use crate::structure::Structure;
use crate::topology::Topology;

/// A link tier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Tier {
    /// Virtual leader → AA.
    Leader,
    /// Between two agents of one alliance.
    Intra,
    /// Between agents of different alliances.
    Inter,
}

impl Tier {
    /// The three tiers, in index order.
    pub const ALL: [Tier; 3] = [Tier::Leader, Tier::Intra, Tier::Inter];

    /// The name used in scenario files and output (`leader`, `intra`, `inter`).
    pub fn name(self) -> &'static str {
        match self {
            Tier::Leader => "leader",
            Tier::Intra => "intra",
            Tier::Inter => "inter",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Default [`Link::staleness`]: 1 s, ten beacons at 10 Hz (our choice).
pub const DEFAULT_STALENESS: f64 = 1.0;

/// The parameters of one link tier (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Beacon rate (Hz); `inf` (default) is a continuous link.
    pub rate: f64,
    /// Fixed delay from send to arrival (s, default 0).
    pub latency: f64,
    /// Extra random delay, uniform in `[0, jitter]` (s, default 0).
    pub jitter: f64,
    /// Bernoulli loss probability of each copy (default 0).
    pub loss: f64,
    /// Distance `d_0` where the distance loss starts rising (default 0).
    pub loss_start: f64,
    /// Distance `d_1 > d_0` where the distance loss reaches 1 (default
    /// `inf`: no distance loss). `r_s` gives the issue's example.
    pub loss_range: f64,
    /// Age at which a held message is dropped (s, default
    /// [`DEFAULT_STALENESS`]; `inf`: never).
    pub staleness: f64,
    /// Windows `[t_0, t_1)` of 100 % loss, in time order, not overlapping.
    pub outages: Vec<[f64; 2]>,
}

impl Default for Link {
    fn default() -> Self {
        Self::CONTINUOUS
    }
}

impl Link {
    /// The continuous, lossless link: the ideal of docs/model.md §11 (exact shared states).
    pub const CONTINUOUS: Link = Link {
        rate: f64::INFINITY,
        latency: 0.0,
        jitter: 0.0,
        loss: 0.0,
        loss_start: 0.0,
        loss_range: f64::INFINITY,
        staleness: DEFAULT_STALENESS,
        outages: Vec::new(),
    };

    /// Whether the link is continuous (`rate = inf`).
    pub fn is_continuous(&self) -> bool {
        self.rate == f64::INFINITY
    }

    /// The loss probability of a copy sent over distance `d` (module docs).
    pub fn loss_probability(&self, d: f64) -> f64 {
        let p_d = if self.loss_range.is_finite() {
            ((d - self.loss_start) / (self.loss_range - self.loss_start)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        1.0 - (1.0 - self.loss) * (1.0 - p_d)
    }

    /// Whether `t` lies in an outage window `[t_0, t_1)`.
    pub fn in_outage(&self, t: f64) -> bool {
        self.outages.iter().any(|&[a, b]| a <= t && t < b)
    }

    /// Checks every value; `key` names the tier in errors (`comm.leader`).
    pub fn check(&self, key: &str) -> Result<(), ModelError> {
        self.problems(key).into_iter().next().map_or(Ok(()), Err)
    }

    /// Every value out of its admissible set, in key order (the validator
    /// reports them all; [`Link::check`] the first).
    pub fn problems(&self, key: &str) -> Vec<ModelError> {
        let mut out = Vec::new();
        let mut bad = |field: &str, value: f64, expected: &str| {
            out.push(ModelError::Comm { key: format!("{key}.{field}"), value, expected: expected.to_string() })
        };
        if self.rate.is_nan() || self.rate <= 0.0 {
            bad("rate", self.rate, "> 0 (Hz; inf: continuous)");
        }
        for (field, value) in [("latency", self.latency), ("jitter", self.jitter), ("loss_start", self.loss_start)] {
            if !(value.is_finite() && value >= 0.0) {
                bad(field, value, "a finite number >= 0");
            }
        }
        if !(0.0..=1.0).contains(&self.loss) {
            bad("loss", self.loss, "a probability in [0, 1]");
        }
        if self.loss_range.is_nan() || self.loss_range <= self.loss_start {
            bad("loss_range", self.loss_range, "more than loss_start (inf: no distance loss)");
        }
        if self.staleness.is_nan() || self.staleness <= 0.0 {
            bad("staleness", self.staleness, "> 0 (s; inf: never)");
        }
        let mut end = 0.0;
        for (k, &[a, b]) in self.outages.iter().enumerate() {
            if !(a.is_finite() && b.is_finite() && a >= end && a < b) {
                bad(
                    &format!("outages[{k}]"),
                    a,
                    "a window [t0, t1] with t0 < t1, t0 >= 0 and not before the previous window's end",
                );
            }
            end = end.max(b);
        }
        if self.is_continuous() {
            for (field, value, zero) in [
                ("latency", self.latency, 0.0),
                ("jitter", self.jitter, 0.0),
                ("loss", self.loss, 0.0),
                ("loss_range", self.loss_range, f64::INFINITY),
            ] {
                if value != zero {
                    bad(field, value, "its default on a continuous link (rate = inf): give a finite rate");
                }
            }
        }
        out
    }
}

/// How a receiver uses a held message between arrivals (a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Hold {
    /// Zero-order hold: the message's position and velocity as sent (default).
    #[default]
    Zoh,
    /// The position extrapolated with the message's velocity.
    Extrapolate,
}

/// What the pair potential (collision avoidance) reads (a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Sensing {
    /// The true positions (default).
    #[default]
    Exact,
    /// Every agent's state sampled at `rate` Hz, held by [`Hold`].
    Sampled {
        /// Sensing rate (Hz, finite, > 0).
        rate: f64,
    },
}

/// Phases `φ_j` of the senders' beacons (a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Phase {
    /// Uniform in `[0, 1)` per sender, from the seed (default).
    #[default]
    Random,
    /// Zero: every sender beacons at `k / rate` (fewer stops in a large swarm).
    Aligned,
}

/// The whole communication model's parameters.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CommConfig {
    /// Virtual leader → AA.
    pub leader: Link,
    /// Inside an alliance.
    pub intra: Link,
    /// Between alliances.
    pub inter: Link,
    /// How held messages are used.
    pub hold: Hold,
    /// What the pair potential reads.
    pub sensing: Sensing,
    /// Beacon phases.
    pub phase: Phase,
    /// Seed of phases, losses and jitter (the scenario's seed).
    pub seed: u64,
}

impl CommConfig {
    /// The parameters of `tier`.
    pub fn link(&self, tier: Tier) -> &Link {
        match tier {
            Tier::Leader => &self.leader,
            Tier::Intra => &self.intra,
            Tier::Inter => &self.inter,
        }
    }

    /// Checks every tier and the sensing rate.
    pub fn check(&self) -> Result<(), ModelError> {
        self.problems().into_iter().next().map_or(Ok(()), Err)
    }

    /// Every problem of every tier and of the sensing rate ([`Link::problems`]).
    pub fn problems(&self) -> Vec<ModelError> {
        let mut out: Vec<ModelError> =
            Tier::ALL.iter().flat_map(|t| self.link(*t).problems(&format!("comm.{}", t.name()))).collect();
        if let Sensing::Sampled { rate } = self.sensing
            && !(rate.is_finite() && rate > 0.0)
        {
            out.push(ModelError::Comm {
                key: "comm.sensing_rate".into(),
                value: rate,
                expected: "finite and > 0".into(),
            });
        }
        out
    }
}

/// A message as held by its receiver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held<const D: usize> {
    /// The sender's position at the send time (the leader's `x_l`).
    pub x: Vector<D>,
    /// The sender's velocity at the send time (the leader's `v_l`).
    pub v: Vector<D>,
    /// Send time.
    pub sent: f64,
    /// The newest leader time stamp upstream of the sender when it was sent.
    pub news: f64,
    /// Whether its age is still below the staleness limit.
    pub fresh: bool,
    /// Whether the queue holds this slot's expiry entry (one per slot).
    pending: bool,
}

impl<const D: usize> Held<D> {
    /// A message sent at `sent` with the sender's state `(x, v)` and news stamp.
    pub fn new(x: Vector<D>, v: Vector<D>, sent: f64, news: f64) -> Self {
        Self { x, v, sent, news, fresh: true, pending: false }
    }
}

/// Message counts of one tier.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Copies sent.
    pub sent: u64,
    /// Copies arrived (out-of-order ones included).
    pub delivered: u64,
    /// Copies lost.
    pub lost: u64,
    /// Copies sent and not yet arrived.
    pub in_flight: u64,
    /// Arrived after a newer message of the same sender, and dropped.
    pub out_of_order: u64,
}

impl std::ops::Add for Counts {
    type Output = Counts;
    fn add(self, o: Counts) -> Counts {
        Counts {
            sent: self.sent + o.sent,
            delivered: self.delivered + o.delivered,
            lost: self.lost + o.lost,
            in_flight: self.in_flight + o.in_flight,
            out_of_order: self.out_of_order + o.out_of_order,
        }
    }
}

/// What a receiver has of a sender right now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Received<const D: usize> {
    /// A continuous link outside an outage: the true state.
    Live,
    /// A fresh held message, as used (extrapolated if so configured).
    Held {
        /// Position used.
        x: Vector<D>,
        /// Velocity used.
        v: Vector<D>,
        /// Its send time.
        sent: f64,
    },
    /// Nothing usable: no message yet, or a stale one.
    Nothing,
}

/// Sender id of the virtual leader in messages.
const LEADER: u32 = u32::MAX;

/// Hash streams.
const PHASE: u64 = 1;
const LOSS: u64 = 2;
const JITTER: u64 = 3;

/// The SplitMix64 finaliser.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform number in `[0, 1)` (53 bits) from the seed and the words.
fn draw(seed: u64, words: [u64; 5]) -> f64 {
    const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut h = mix(seed.wrapping_add(GOLDEN));
    for w in words {
        h = mix(h.wrapping_add(GOLDEN) ^ w);
    }
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

fn id(sender: u32) -> u64 {
    if sender == LEADER { u64::MAX } else { sender as u64 }
}

/// What is due at an instant. An arrival's message waits in
/// [`Comm`]'s `flight` slab at `slot`, so that queue entries stay small.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Due {
    Outage { tier: Tier, start: bool },
    Arrival { tier: Tier, sender: u32, receiver: u32, sent: f64, slot: u32 },
    Expiry { tier: Tier, receiver: u32, sender: u32, sent: f64 },
    Beacon { tier: Tier, sender: u32, k: u64 },
    Sense { k: u64 },
}

/// A queue entry (32 bytes): the time, then a total order of kinds and ids
/// for ties: `(t, kind, a, b, c)`.
#[derive(Debug, Clone, Copy)]
struct Entry {
    t: f64,
    c: u64,
    a: u32,
    b: u32,
    kind: u8,
    tier: u8,
    slot: u32,
}

impl Entry {
    fn new(t: f64, due: Due) -> Self {
        let (kind, tier, a, b, c, slot) = match due {
            Due::Outage { tier, start } => (0, tier, tier.index() as u32, start as u32, 0, 0),
            Due::Arrival { tier, sender, receiver, sent, slot } => (1, tier, receiver, sender, sent.to_bits(), slot),
            Due::Expiry { tier, receiver, sender, sent } => (2, tier, receiver, sender, sent.to_bits(), 0),
            Due::Beacon { tier, sender, k } => (3, tier, tier.index() as u32, sender, k, 0),
            Due::Sense { k } => (4, Tier::Leader, 0, 0, k, 0),
        };
        Self { t, c, a, b, kind, tier: tier.index() as u8, slot }
    }

    fn due(&self) -> Due {
        let tier = Tier::ALL[self.tier as usize];
        match self.kind {
            0 => Due::Outage { tier, start: self.b == 1 },
            1 => Due::Arrival { tier, sender: self.b, receiver: self.a, sent: f64::from_bits(self.c), slot: self.slot },
            2 => Due::Expiry { tier, receiver: self.a, sender: self.b, sent: f64::from_bits(self.c) },
            3 => Due::Beacon { tier, sender: self.b, k: self.c },
            _ => Due::Sense { k: self.c },
        }
    }

    fn key(&self) -> (u8, u32, u32, u64) {
        (self.kind, self.a, self.b, self.c)
    }
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

impl Ord for Entry {
    /// Reversed, so that the max-heap pops the earliest entry first.
    fn cmp(&self, o: &Self) -> Ordering {
        o.t.total_cmp(&self.t).then_with(|| o.key().cmp(&self.key()))
    }
}

/// The states every agent senses between sensing instants.
#[derive(Debug, Clone, Default)]
struct Snapshot {
    t: f64,
    x: Vec<f64>,
    v: Vec<f64>,
}

/// Scratch for extrapolated sensed positions (fresh on clone).
#[derive(Debug, Default)]
struct Scratch(Mutex<Vec<f64>>);

impl Clone for Scratch {
    fn clone(&self) -> Self {
        Self::default()
    }
}

/// The positions the pair potential reads (flat `N·D`).
pub enum SensedPositions<'a> {
    /// The snapshot as taken (zero-order hold).
    Held(&'a [f64]),
    /// The snapshot extrapolated to now.
    Extrapolated(MutexGuard<'a, Vec<f64>>),
}

impl Deref for SensedPositions<'_> {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        match self {
            SensedPositions::Held(x) => x,
            SensedPositions::Extrapolated(g) => g.as_slice(),
        }
    }
}

/// The communication model and its state during a run: the messages each
/// agent holds, those in flight, the counts and the instants to come.
#[derive(Debug, Clone)]
pub struct Comm<const D: usize> {
    config: CommConfig,
    n: usize,
    /// Per receiver, `(sender, message)` sorted by sender (never `None`
    /// once stored; the option gives one slot type with the leader's).
    inbox: Vec<Vec<(u32, Option<Held<D>>)>>,
    /// Per agent, the leader's last message to it.
    leader_inbox: Vec<Option<Held<D>>>,
    /// Per agent, the newest leader time stamp received.
    news: Vec<f64>,
    /// Per tier: a continuous tier inside an outage window.
    outage: [bool; 3],
    counts: [Counts; 3],
    queue: BinaryHeap<Entry>,
    /// Messages in flight, by the slot their arrival entry names.
    flight: Vec<Held<D>>,
    /// Free slots of `flight`.
    free: Vec<u32>,
    sensed: Option<Snapshot>,
    scratch: Scratch,
}

/// Information use and news at one time ([`Comm::sample`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CommSample {
    /// Messages (or continuous links) the controllers use now.
    pub uses: u64,
    /// Sum of their ages `t − t_sent` (0 on a live continuous link).
    pub age_sum: f64,
    /// Largest age (0 when nothing is used).
    pub age_max: f64,
    /// `max_i (t − stamp_i)` over the agents that have not failed.
    pub no_news_max: f64,
}

impl CommSample {
    /// Mean age of the information used (NaN when nothing is used).
    pub fn age_mean(&self) -> f64 {
        if self.uses == 0 { f64::NAN } else { self.age_sum / self.uses as f64 }
    }
}

impl<const D: usize> Comm<D> {
    /// The model for `n` agents; checks the parameters.
    pub fn new(config: CommConfig, n: usize) -> Result<Self, ModelError> {
        config.check()?;
        let mut c = Self {
            config,
            n,
            inbox: Vec::new(),
            leader_inbox: Vec::new(),
            news: Vec::new(),
            outage: [false; 3],
            counts: [Counts::default(); 3],
            queue: BinaryHeap::new(),
            flight: Vec::new(),
            free: Vec::new(),
            sensed: None,
            scratch: Scratch::default(),
        };
        c.reset();
        Ok(c)
    }

    /// The parameters.
    pub fn config(&self) -> &CommConfig {
        &self.config
    }

    /// Back to `t = 0`: no message held or in flight, counts zero, the first
    /// beacons, outage boundaries and sensing instant scheduled.
    pub fn reset(&mut self) {
        let n = self.n;
        self.inbox = vec![Vec::new(); n];
        self.leader_inbox = vec![None; n];
        self.news = vec![f64::NEG_INFINITY; n];
        self.outage = [false; 3];
        self.counts = [Counts::default(); 3];
        self.queue.clear();
        self.flight.clear();
        self.free.clear();
        self.sensed = None;
        for tier in Tier::ALL {
            let link = self.config.link(tier);
            if link.is_continuous() {
                let windows: Vec<[f64; 2]> = link.outages.clone();
                for [a, b] in windows {
                    self.queue.push(Entry::new(a, Due::Outage { tier, start: true }));
                    self.queue.push(Entry::new(b, Due::Outage { tier, start: false }));
                }
            } else if tier == Tier::Leader {
                self.schedule_beacon(tier, LEADER, 0);
            } else {
                for j in 0..n as u32 {
                    self.schedule_beacon(tier, j, 0);
                }
            }
        }
        if let Sensing::Sampled { .. } = self.config.sensing {
            self.queue.push(Entry::new(0.0, Due::Sense { k: 0 }));
        }
    }

    /// The phase `φ_j ∈ [0, 1)` of a sender's beacons (`None`: the leader).
    pub fn phase_of(&self, sender: Option<usize>) -> f64 {
        match self.config.phase {
            Phase::Aligned => 0.0,
            Phase::Random => draw(self.config.seed, [PHASE, sender.map_or(u64::MAX, |j| j as u64), 0, 0, 0]),
        }
    }

    /// The time of beacon `k` of `sender` (`None`: the leader) on `tier`
    /// (infinity on a continuous tier).
    pub fn beacon_time(&self, tier: Tier, sender: Option<usize>, k: u64) -> f64 {
        let rate = self.config.link(tier).rate;
        if rate.is_infinite() { f64::INFINITY } else { (k as f64 + self.phase_of(sender)) / rate }
    }

    fn schedule_beacon(&mut self, tier: Tier, sender: u32, k: u64) {
        let who = (sender != LEADER).then_some(sender as usize);
        let t = self.beacon_time(tier, who, k);
        self.queue.push(Entry::new(t, Due::Beacon { tier, sender, k }));
    }

    /// The next instant at which something is due (infinity if none).
    pub fn next_time(&self) -> f64 {
        self.queue.peek().map_or(f64::INFINITY, |e| e.t)
    }

    /// The counts of one tier.
    pub fn counts(&self, tier: Tier) -> Counts {
        self.counts[tier.index()]
    }

    /// The counts of all tiers together.
    pub fn total(&self) -> Counts {
        self.counts.iter().fold(Counts::default(), |a, &c| a + c)
    }

    /// Whether `tier` is continuous and outside an outage window now.
    #[inline(always)]
    pub fn is_live(&self, tier: Tier) -> bool {
        self.config.link(tier).is_continuous() && !self.outage[tier.index()]
    }

    /// The message receiver `i` holds from agent `j`, if any.
    pub fn held(&self, i: usize, j: usize) -> Option<&Held<D>> {
        let inbox = &self.inbox[i];
        inbox.binary_search_by_key(&(j as u32), |e| e.0).ok().and_then(|p| inbox[p].1.as_ref())
    }

    /// The leader's message agent `i` holds, if any.
    pub fn held_leader(&self, i: usize) -> Option<&Held<D>> {
        self.leader_inbox[i].as_ref()
    }

    /// A held message as used at `t` (module docs), or nothing if stale.
    #[inline]
    fn used(&self, h: Option<&Held<D>>, t: f64) -> Received<D> {
        match h {
            Some(h) if h.fresh => {
                let x = match self.config.hold {
                    Hold::Zoh => h.x,
                    Hold::Extrapolate => h.x + h.v * (t - h.sent),
                };
                Received::Held { x, v: h.v, sent: h.sent }
            }
            _ => Received::Nothing,
        }
    }

    /// What receiver `i` has of neighbour `j` at `t`.
    #[inline]
    pub fn neighbor_input(&self, i: usize, j: usize, same_alliance: bool, t: f64) -> Received<D> {
        let tier = if same_alliance { Tier::Intra } else { Tier::Inter };
        if self.is_live(tier) { Received::Live } else { self.used(self.held(i, j), t) }
    }

    /// What AA `i` has of the leader at `t` (`x`: `x̂_l`, `v`: `v_l`).
    #[inline]
    pub fn leader_input(&self, i: usize, t: f64) -> Received<D> {
        if self.is_live(Tier::Leader) { Received::Live } else { self.used(self.held_leader(i), t) }
    }

    /// The positions the pair potential reads at `t`, when sensing is
    /// sampled and a snapshot has been taken.
    pub fn sensed_positions(&self, t: f64) -> Option<SensedPositions<'_>> {
        let s = self.sensed.as_ref()?;
        Some(match self.config.hold {
            Hold::Zoh => SensedPositions::Held(&s.x),
            Hold::Extrapolate => {
                let mut g = self.scratch.0.lock().unwrap_or_else(|e| e.into_inner());
                let dt = t - s.t;
                g.clear();
                g.extend(s.x.iter().zip(&s.v).map(|(x, v)| x + v * dt));
                SensedPositions::Extrapolated(g)
            }
        })
    }

    /// Counts an arrived message and stores it (module docs).
    fn deliver(&mut self, tier: Tier, sender: u32, receiver: u32, msg: Held<D>, t: f64) {
        let c = &mut self.counts[tier.index()];
        c.in_flight -= 1;
        c.delivered += 1;
        if !self.store(tier, sender, receiver, msg, t) {
            self.counts[tier.index()].out_of_order += 1;
        }
    }

    /// Stores `msg` at time `t` unless the receiver holds a newer one from
    /// the same sender; updates the receiver's news stamp and makes sure the
    /// slot's expiry is queued. Returns whether it was stored.
    fn store(&mut self, tier: Tier, sender: u32, receiver: u32, msg: Held<D>, t: f64) -> bool {
        let staleness = self.config.link(tier).staleness;
        let r = receiver as usize;
        let slot = if sender == LEADER {
            &mut self.leader_inbox[r]
        } else {
            let inbox = &mut self.inbox[r];
            let p = match inbox.binary_search_by_key(&sender, |e| e.0) {
                Ok(p) => p,
                Err(p) => {
                    inbox.insert(p, (sender, None));
                    p
                }
            };
            &mut inbox[p].1
        };
        if slot.is_some_and(|old| old.sent > msg.sent) {
            return false;
        }
        let pending = slot.is_some_and(|old| old.pending);
        let mut msg = Held { fresh: t - msg.sent < staleness, pending, ..msg };
        let queue_expiry = msg.fresh && staleness.is_finite() && !pending;
        msg.pending |= queue_expiry;
        *slot = Some(msg);
        if queue_expiry {
            let expiry = Due::Expiry { tier, receiver, sender, sent: msg.sent };
            self.queue.push(Entry::new(msg.sent + staleness, expiry));
        }
        let news = if sender == LEADER { msg.sent } else { msg.news };
        self.news[r] = self.news[r].max(news);
        true
    }

    fn slot_mut(&mut self, receiver: u32, sender: u32) -> Option<&mut Held<D>> {
        let r = receiver as usize;
        if sender == LEADER {
            self.leader_inbox[r].as_mut()
        } else {
            let inbox = &mut self.inbox[r];
            inbox.binary_search_by_key(&sender, |e| e.0).ok().and_then(|p| inbox[p].1.as_mut())
        }
    }

    /// An expiry entry for the message sent at `sent` has come up: the
    /// message goes stale, or, if a newer one has replaced it, the slot's
    /// expiry moves to the newer one's.
    fn expire(&mut self, tier: Tier, receiver: u32, sender: u32, sent: f64) {
        let staleness = self.config.link(tier).staleness;
        let Some(h) = self.slot_mut(receiver, sender) else { return };
        if h.sent == sent {
            h.fresh = false;
            h.pending = false;
        } else if h.fresh {
            let sent = h.sent;
            self.queue.push(Entry::new(sent + staleness, Due::Expiry { tier, receiver, sender, sent }));
        } else {
            h.pending = false;
        }
    }

    /// Moves the superseded expiry entries at the head of the queue to their
    /// slots' current messages, so that [`Comm::next_time`] is an instant
    /// where something changes.
    fn prune(&mut self) {
        while let Some(Due::Expiry { tier, receiver, sender, sent }) = self.queue.peek().map(Entry::due) {
            let live = self.slot_mut(receiver, sender).is_some_and(|h| h.sent == sent);
            if live {
                break;
            }
            self.queue.pop();
            self.expire(tier, receiver, sender, sent);
        }
    }
}

/// What the communication model reads of the formation: who is in which
/// alliance, who has failed, who leads (the structure), who talks to whom
/// (the graph) and where the virtual leader is.
#[derive(Debug, Clone, Copy)]
pub struct Network<'a, const D: usize> {
    /// Alliances, roles and failures.
    pub structure: &'a Structure<D>,
    /// The communication graph.
    pub topology: &'a Topology,
    /// The virtual leader.
    pub leader: &'a Leader<D>,
}

impl<const D: usize> Network<'_, D> {
    /// The tier of the link between agents `i` and `j`.
    #[inline(always)]
    pub fn tier_between(&self, i: usize, j: usize) -> Tier {
        if self.structure.alliance_of(i) == self.structure.alliance_of(j) { Tier::Intra } else { Tier::Inter }
    }

    fn n(&self) -> usize {
        self.structure.len()
    }
}

impl<const D: usize> Comm<D> {
    /// Applies everything due at or before `t` with the state `y` (module
    /// docs): outage boundaries, arrivals, expiries, beacons (sent from `y`),
    /// sensing snapshots; zero-delay arrivals of these beacons too.
    pub fn apply(&mut self, t: f64, y: &[f64], net: Network<'_, D>) {
        while self.queue.peek().is_some_and(|e| e.t <= t) {
            let e = self.queue.pop().expect("peeked");
            match e.due() {
                Due::Outage { tier, start } => {
                    if start {
                        self.snapshot_tier(net, tier, t, y);
                    }
                    self.outage[tier.index()] = start;
                }
                Due::Arrival { tier, sender, receiver, slot, .. } => {
                    let msg = self.flight[slot as usize];
                    self.free.push(slot);
                    self.deliver(tier, sender, receiver, msg, t)
                }
                Due::Expiry { tier, receiver, sender, sent } => self.expire(tier, receiver, sender, sent),
                Due::Beacon { tier, sender, k } => {
                    if self.beacon(net, tier, sender, k, t, y) {
                        self.schedule_beacon(tier, sender, k + 1);
                    }
                }
                Due::Sense { k } => {
                    let nd = net.n() * D;
                    let s = self.sensed.get_or_insert_with(Snapshot::default);
                    s.t = t;
                    s.x.clear();
                    s.x.extend_from_slice(&y[..nd]);
                    s.v.clear();
                    s.v.extend_from_slice(&y[nd..2 * nd]);
                    if let Sensing::Sampled { rate } = self.config.sensing {
                        self.queue.push(Entry::new((k + 1) as f64 / rate, Due::Sense { k: k + 1 }));
                    }
                }
            }
        }
        self.prune();
    }

    /// Sends beacon `k` of `sender` on `tier` at `t` from state `y`; returns
    /// whether the sender beacons on (a failed agent stops).
    fn beacon(&mut self, net: Network<'_, D>, tier: Tier, sender: u32, k: u64, t: f64, y: &[f64]) -> bool {
        let n = net.n();
        let s = net.structure;
        let (x, v, news, receivers): (Vector<D>, Vector<D>, f64, Vec<usize>) = if sender == LEADER {
            let l = net.leader.state(t);
            let aas = (0..s.alliances().len()).filter(|&a| s.is_led(a)).map(|a| s.alliances()[a].aa);
            (l.x, l.v, t, aas.filter(|&i| !s.is_failed(i)).collect())
        } else {
            let j = sender as usize;
            if s.is_failed(j) {
                return false;
            }
            let receivers =
                net.topology.neighbors(j).filter(|&i| !s.is_failed(i) && net.tier_between(i, j) == tier).collect();
            (vector_at::<D>(y, j), vector_at::<D>(&y[n * D..], j), self.news_with(net, j, t), receivers)
        };
        let link = self.config.link(tier);
        let outage = link.in_outage(t);
        let (latency, jitter, seed) = (link.latency, link.jitter, self.config.seed);
        for i in receivers {
            let c = &mut self.counts[tier.index()];
            c.sent += 1;
            let ids = |stream| [stream, tier.index() as u64, id(sender), i as u64, k];
            let p = self.config.link(tier).loss_probability((x - vector_at::<D>(y, i)).norm());
            if outage || draw(seed, ids(LOSS)) < p {
                c.lost += 1;
                continue;
            }
            c.in_flight += 1;
            let arrival = t + latency + jitter * draw(seed, ids(JITTER));
            let msg = Held::new(x, v, t, news);
            let slot = match self.free.pop() {
                Some(slot) => {
                    self.flight[slot as usize] = msg;
                    slot
                }
                None => {
                    self.flight.push(msg);
                    (self.flight.len() - 1) as u32
                }
            };
            self.queue.push(Entry::new(arrival, Due::Arrival { tier, sender, receiver: i as u32, sent: t, slot }));
        }
        true
    }

    /// At the start of an outage of continuous `tier`: every receiver holds
    /// its senders' true states at `t`.
    fn snapshot_tier(&mut self, net: Network<'_, D>, tier: Tier, t: f64, y: &[f64]) {
        let n = net.n();
        let s = net.structure;
        if tier == Tier::Leader {
            let l = net.leader.state(t);
            for a in (0..s.alliances().len()).filter(|&a| s.is_led(a)) {
                let i = s.alliances()[a].aa;
                if !s.is_failed(i) {
                    self.store(tier, LEADER, i as u32, Held::new(l.x, l.v, t, t), t);
                }
            }
            return;
        }
        let mut news = vec![f64::NEG_INFINITY; n];
        self.news_all_with(net, t, &mut news);
        for i in (0..n).filter(|&i| !s.is_failed(i)) {
            let senders: Vec<usize> = net.topology.neighbors(i).filter(|&j| net.tier_between(i, j) == tier).collect();
            for j in senders {
                let msg = Held::new(vector_at::<D>(y, j), vector_at::<D>(&y[n * D..], j), t, news[j]);
                self.store(tier, j as u32, i as u32, msg, t);
            }
        }
    }

    /// Agent `a`'s own stamp: what it has received, or `t` for an AA on a
    /// live continuous leader link.
    fn base_news(&self, net: Network<'_, D>, a: usize, t: f64) -> f64 {
        let own = self.news[a];
        if net.structure.is_aa(a) && self.is_live(Tier::Leader) { t } else { own }
    }

    /// Whether the link between `i` and `j` is live and continuous.
    fn live_between(&self, net: Network<'_, D>, i: usize, j: usize) -> bool {
        self.is_live(net.tier_between(i, j))
    }

    /// Agent `j`'s stamp at `t`: the newest base stamp over the agents it
    /// reaches by live continuous links (module docs).
    fn news_with(&self, net: Network<'_, D>, j: usize, t: f64) -> f64 {
        if !self.is_live(Tier::Intra) && !self.is_live(Tier::Inter) {
            return self.base_news(net, j, t);
        }
        let s = net.structure;
        let mut seen = vec![false; net.n()];
        let mut stack = vec![j];
        seen[j] = true;
        let mut best = f64::NEG_INFINITY;
        while let Some(a) = stack.pop() {
            best = best.max(self.base_news(net, a, t));
            for b in net.topology.neighbors(a) {
                if !seen[b] && !s.is_failed(b) && self.live_between(net, a, b) {
                    seen[b] = true;
                    stack.push(b);
                }
            }
        }
        best
    }

    /// Every agent's stamp at `t` into `out` (NaN for a failed agent).
    fn news_all_with(&self, net: Network<'_, D>, t: f64, out: &mut [f64]) {
        let n = net.n();
        let s = net.structure;
        let mut seen = vec![false; n];
        let mut members = Vec::new();
        for start in 0..n {
            if seen[start] {
                continue;
            }
            if s.is_failed(start) {
                out[start] = f64::NAN;
                continue;
            }
            members.clear();
            members.push(start);
            seen[start] = true;
            let mut best = f64::NEG_INFINITY;
            let mut k = 0;
            while k < members.len() {
                let a = members[k];
                k += 1;
                best = best.max(self.base_news(net, a, t));
                for b in net.topology.neighbors(a) {
                    if !seen[b] && !s.is_failed(b) && self.live_between(net, a, b) {
                        seen[b] = true;
                        members.push(b);
                    }
                }
            }
            for &a in &members {
                out[a] = best;
            }
        }
    }

    /// Every agent's newest leader time stamp at `t` into `out` (module
    /// docs; `-inf`: none yet, NaN: failed).
    pub fn news(&self, net: Network<'_, D>, t: f64, out: &mut [f64]) {
        self.news_all_with(net, t, out);
    }

    /// The ages of the information the controllers use at `t` and the
    /// longest time without news (module docs).
    pub fn sample(&self, net: Network<'_, D>, t: f64) -> CommSample {
        let n = net.n();
        let s = net.structure;
        let mut out = CommSample::default();
        let mut add = |r: Received<D>| {
            let age = match r {
                Received::Live => 0.0,
                Received::Held { sent, .. } => t - sent,
                Received::Nothing => return,
            };
            out.uses += 1;
            out.age_sum += age;
            out.age_max = out.age_max.max(age);
        };
        for i in (0..n).filter(|&i| !s.is_failed(i)) {
            for j in net.topology.neighbors(i) {
                add(self.neighbor_input(i, j, s.alliance_of(i) == s.alliance_of(j), t));
            }
            if s.is_aa(i) {
                add(self.leader_input(i, t));
            }
        }
        let mut news = vec![f64::NEG_INFINITY; n];
        self.news_all_with(net, t, &mut news);
        out.no_news_max = news.iter().filter(|s| !s.is_nan()).map(|&s| t - s.max(0.0)).fold(0.0, f64::max);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loss_probability_combines_bernoulli_and_distance() {
        let link = Link { rate: 10.0, loss: 0.2, loss_start: 2.0, loss_range: 4.0, ..Link::CONTINUOUS };
        assert!((link.loss_probability(1.0) - 0.2).abs() < 1e-15);
        // Half-way up the ramp: 1 − 0.8 · 0.5.
        assert!((link.loss_probability(3.0) - 0.6).abs() < 1e-15);
        assert_eq!(link.loss_probability(4.0), 1.0);
        assert_eq!(link.loss_probability(9.0), 1.0);
        assert_eq!(Link::CONTINUOUS.loss_probability(1e9), 0.0);
    }

    #[test]
    fn outage_windows_are_half_open() {
        let link = Link { rate: 1.0, outages: vec![[1.0, 2.0], [3.0, 3.5]], ..Link::CONTINUOUS };
        assert!(!link.in_outage(0.999));
        assert!(link.in_outage(1.0) && link.in_outage(1.999));
        assert!(!link.in_outage(2.0) && link.in_outage(3.2) && !link.in_outage(3.5));
    }

    #[test]
    fn bad_values_name_their_key() {
        let ok = Link { rate: 10.0, latency: 0.05, jitter: 0.01, loss: 0.05, ..Link::CONTINUOUS };
        assert!(ok.check("comm.intra").is_ok());
        let cases: [(Link, &str); 8] = [
            (Link { rate: 0.0, ..ok.clone() }, "comm.intra.rate"),
            (Link { latency: -1.0, ..ok.clone() }, "comm.intra.latency"),
            (Link { loss: 1.5, ..ok.clone() }, "comm.intra.loss"),
            (Link { loss: f64::NAN, ..ok.clone() }, "comm.intra.loss"),
            (Link { loss_start: 3.0, loss_range: 2.0, ..ok.clone() }, "comm.intra.loss_range"),
            (Link { staleness: 0.0, ..ok.clone() }, "comm.intra.staleness"),
            (Link { outages: vec![[2.0, 3.0], [2.5, 4.0]], ..ok.clone() }, "comm.intra.outages[1]"),
            (Link { latency: 0.1, ..Link::CONTINUOUS }, "comm.intra.latency"),
        ];
        for (link, key) in cases {
            match link.check("comm.intra") {
                Err(ModelError::Comm { key: k, .. }) => assert_eq!(k, key),
                other => panic!("{key}: {other:?}"),
            }
        }
        // A continuous link may have outages.
        assert!(Link { outages: vec![[1.0, 2.0]], ..Link::CONTINUOUS }.check("comm.leader").is_ok());
    }

    #[test]
    fn draws_are_uniform_and_depend_on_every_word() {
        let n = 20_000;
        let mean = (0..n).map(|k| draw(7, [LOSS, 1, 2, 3, k])).sum::<f64>() / n as f64;
        // Mean of n uniforms: 1/2 with standard deviation sqrt(1/(12 n)) ≈ 0.002.
        assert!((mean - 0.5).abs() < 0.01, "{mean}");
        let base = draw(7, [LOSS, 1, 2, 3, 4]);
        for k in 0..5 {
            let mut w = [LOSS, 1, 2, 3, 4];
            w[k] += 1;
            assert_ne!(draw(7, w), base, "word {k}");
        }
        assert_ne!(draw(8, [LOSS, 1, 2, 3, 4]), base);
        assert_eq!(draw(7, [LOSS, 1, 2, 3, 4]), base);
    }

    #[test]
    fn queue_pops_in_time_then_kind_order() {
        let mut q: BinaryHeap<Entry> = BinaryHeap::new();
        q.push(Entry::new(1.0, Due::Beacon { tier: Tier::Intra, sender: 0, k: 3 }));
        q.push(Entry::new(1.0, Due::Outage { tier: Tier::Leader, start: true }));
        q.push(Entry::new(0.5, Due::Sense { k: 1 }));
        q.push(Entry::new(1.0, Due::Expiry { tier: Tier::Intra, receiver: 1, sender: 0, sent: 0.0 }));
        let order: Vec<u8> = std::iter::from_fn(|| q.pop()).map(|e| e.kind).collect();
        assert_eq!(order, vec![4, 0, 2, 3]);
        // Every kind round-trips through the compact entry.
        for due in [
            Due::Outage { tier: Tier::Inter, start: true },
            Due::Arrival { tier: Tier::Intra, sender: 3, receiver: 7, sent: 1.25, slot: 9 },
            Due::Expiry { tier: Tier::Leader, receiver: 2, sender: LEADER, sent: 0.5 },
            Due::Beacon { tier: Tier::Inter, sender: 4, k: 11 },
            Due::Sense { k: 5 },
        ] {
            assert_eq!(Entry::new(1.0, due).due(), due);
        }
        assert_eq!(std::mem::size_of::<Entry>(), 32);
    }
}
