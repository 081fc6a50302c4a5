//! # Lockstep: the simulator's twin over a network
//!
//! In lockstep every node runs the same core
//! [`Simulation`](skein_core::simulate::Simulation) of the same
//! scenario, but its integrator ([`LockstepRk4`]) computes only the node's
//! own agent and takes every other agent's numbers from the network. One
//! RK4 step of agent `i` (`rk4`, skein-core's `Rk4`, the same operations in
//! the same order per component):
//!
//! ```text
//! k1_i = u_i(t_n, Y1)            Y1 = y_n                  (everyone has y_n)
//! Y2_i = y_n,i + h/2 k1_i        publish, receive Y2 of every agent   round K2
//! k2_i = u_i(t_n + h/2, Y2)
//! Y3_i = y_n,i + h/2 k2_i        publish, receive                     round K3
//! k3_i = u_i(t_n + h/2, Y3)
//! Y4_i = y_n,i + h k3_i          publish, receive                     round K4
//! k4_i = u_i(t_n + h, Y4)
//! y_n+1,i = y_n,i + h/6 (k1_i + 2 (k2_i + k3_i) + k4_i)   publish, receive   round END
//! ```
//!
//! where `u_i(t, Y)` is agent `i`'s rows of the simulator's right-hand side
//! ([`skein_core::model::Dynamics`]) at the assembled stage state `Y`: the
//! agent's own state, the positions it senses, its neighbours' states or,
//! with a `[comm]` radio model, the beacons it holds, and the leader's
//! message if it is an AA. Output samples inside a step are one more round
//! (`SAMPLE`): each node interpolates its own rows by RK4's dense output and
//! publishes them. Since every agent's numbers are computed by the same
//! operations as in the simulator and every node assembles the same states,
//! each node's bookkeeping (events, the seeded radio schedule of
//! [`skein_core::comm`], collisions, output samples) is the simulator's, and
//! a recorder node that owns no agent writes the same `trajectory.csv` bytes
//! as `skein run`.
//!
//! **The radio is emulated.** With `[comm]`, every node applies the seeded
//! schedule (beacon times, loss draws, jitter, staleness: skein-core's
//! `Comm`) to the step-end states it received, exactly as the simulator
//! does, and its controller reads only its own inbox. Each node evaluates
//! the right-hand side over the assembled state and keeps its own rows:
//! `N` times the arithmetic of one agent's control (a few microseconds per
//! stage for the swarms that lockstep runs), and no row but its own is
//! used.
//!
//! **Deadlines.** A node waits at most [`Lockstep::deadline`] for a round;
//! a node that has not published by then counts as lost, the step fails
//! and the run ends with the name of the missing agents
//! ([`Lockstep::failure`]).
//!
//! Lockstep needs what a replicated run can reproduce: the `rk4`
//! integrator and a fixed topology; bit-identity with the simulator holds
//! for the all-pairs neighbour search (fewer than 64 agents, or
//! `neighbor_search = "all-pairs"`), whose sums run in agent order.

use std::cell::RefCell;
use std::collections::HashMap;
use std::ops::ControlFlow;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use skein_core::integrate::{IntegrateError, Integrator, OdeSystem, Stats};
use skein_core::simulate::{Observer, Sample, StepInfo};
use skein_core::structure::Role;

use crate::bus::Endpoint;
use crate::wire::{self, FORMAT_VERSION, Message, StateMsg, stage};

/// Relative size below which the remainder to `t_stop` after a full step is
/// absorbed into that step (skein-core's `Rk4`).
const ABSORB: f64 = 1e-9;

/// Default [`Lockstep::deadline`]: 10 s (a loaded machine starting Zenoh
/// sessions; a lost node still ends the run in bounded time).
pub const DEFAULT_DEADLINE: Duration = Duration::from_secs(10);

/// What a node tells the others about itself besides its state.
#[derive(Debug, Clone, PartialEq)]
pub struct Tag {
    /// `aa`, `follower` or `failed`.
    pub role: &'static str,
    /// 1-based alliance.
    pub alliance: u32,
    /// Slot in the alliance's frame, if shaped.
    pub slot: Option<Vec<f64>>,
}

impl Tag {
    /// Agent `i`'s tag in a model.
    pub fn of<const D: usize>(model: &skein_core::Model<D>, i: usize) -> Tag {
        let s = &model.structure;
        let role = match s.role(i) {
            Role::Aa => "aa",
            Role::Failed => "failed",
            _ => "follower",
        };
        Tag { role, alliance: s.alliance_of(i) as u32 + 1, slot: s.slot(i).map(|p| p.as_slice().to_vec()) }
    }
}

/// The round a state belongs to: step, stage, and the time's bits (samples
/// of one step differ only by their time).
type RoundKey = (u64, u8, u64);

/// Each agent's `(x, v)` of one round, as far as it has come.
type Rows = Vec<Option<(Vec<f64>, Vec<f64>)>>;

/// One node's side of the lockstep rounds: publishes its agent's rows and
/// collects every other agent's.
pub struct Lockstep {
    endpoint: Box<dyn Endpoint>,
    swarm: String,
    n: usize,
    d: usize,
    /// 0-based agent this node computes; `None`: a recorder.
    own: Option<usize>,
    /// Longest wait for one round.
    pub deadline: Duration,
    /// States received ahead of the round that needs them.
    pending: HashMap<RoundKey, Rows>,
    seq: u64,
    tag: Arc<Mutex<Tag>>,
    failure: Arc<Mutex<Option<String>>>,
    /// Payloads rejected by the decoder (logged).
    pub rejected: u64,
}

impl Lockstep {
    /// A node of a swarm of `n` agents in `d` dimensions on `endpoint`,
    /// computing agent `own` (0-based; `None` for a recorder).
    pub fn new(endpoint: Box<dyn Endpoint>, swarm: &str, n: usize, d: usize, own: Option<usize>, tag: Tag) -> Self {
        Self {
            endpoint,
            swarm: swarm.to_string(),
            n,
            d,
            own,
            deadline: DEFAULT_DEADLINE,
            pending: HashMap::new(),
            seq: 0,
            tag: Arc::new(Mutex::new(tag)),
            failure: Arc::new(Mutex::new(None)),
            rejected: 0,
        }
    }

    /// The shared tag the node's observer keeps up to date ([`TagKeeper`]).
    pub fn tag(&self) -> Arc<Mutex<Tag>> {
        self.tag.clone()
    }

    /// Where the first network failure is written (`None`: none so far).
    pub fn failure(&self) -> Arc<Mutex<Option<String>>> {
        self.failure.clone()
    }

    /// Whether this node wants the states of `stage` (a recorder needs no
    /// stage arguments).
    fn wants(&self, s: u8) -> bool {
        self.own.is_some() || matches!(s, stage::INITIAL | stage::END | stage::SAMPLE)
    }

    /// One round: publishes the own agent's `(x, v)` (if any) for
    /// `(step, stage, t)`, then waits until every other agent's has come,
    /// and writes all of them into the full state `y = [x; v]`.
    pub fn round(&mut self, step: u64, s: u8, t: f64, y: &mut [f64]) -> Result<(), String> {
        let (n, d) = (self.n, self.d);
        if let Some(i) = self.own {
            let tag = self.tag.lock().unwrap_or_else(|e| e.into_inner()).clone();
            let msg = Message::State(StateMsg {
                version: FORMAT_VERSION,
                id: i as u32 + 1,
                seq: self.seq,
                step,
                stage: s,
                t,
                x: y[i * d..(i + 1) * d].to_vec(),
                v: y[(n + i) * d..(n + i + 1) * d].to_vec(),
                role: tag.role.to_string(),
                alliance: tag.alliance,
                slot: tag.slot,
            });
            self.seq += 1;
            let key = wire::key_of(&self.swarm, &msg);
            self.endpoint.publish(&key, wire::encode(&msg)).map_err(|e| e.to_string())?;
        }
        let key: RoundKey = (step, s, t.to_bits());
        let start = Instant::now();
        loop {
            let have = self.pending.get(&key);
            let missing: Vec<usize> =
                (0..n).filter(|&j| Some(j) != self.own && have.is_none_or(|h| h[j].is_none())).collect();
            if missing.is_empty() {
                break;
            }
            let left = self.deadline.saturating_sub(start.elapsed());
            if left.is_zero() {
                let ids: Vec<String> = missing.iter().map(|j| (j + 1).to_string()).collect();
                return Err(format!(
                    "step {step}, stage {s} at t = {t}: agent(s) {} missed the deadline of {:?} and count as lost",
                    ids.join(", "),
                    self.deadline
                ));
            }
            let Some((k, payload)) = self.endpoint.recv(left).map_err(|e| e.to_string())? else { continue };
            match wire::decode(&k, &payload, d) {
                Ok(Message::State(m)) if self.wants(m.stage) && (m.id as usize) <= n => {
                    let slot = self.pending.entry((m.step, m.stage, m.t.to_bits())).or_insert_with(|| vec![None; n]);
                    slot[m.id as usize - 1] = Some((m.x, m.v));
                }
                Ok(_) => {}
                Err(e) => {
                    self.rejected += 1;
                    eprintln!("skein-node: rejected a message: {e}");
                }
            }
        }
        let rows = self.pending.remove(&key).unwrap_or_default();
        for (j, row) in rows.into_iter().enumerate() {
            if let Some((x, v)) = row {
                y[j * d..(j + 1) * d].copy_from_slice(&x);
                y[(n + j) * d..(n + j + 1) * d].copy_from_slice(&v);
            }
        }
        // Rounds are in order: whatever belongs to an earlier step is a
        // duplicate or was never needed (a recorder's stage arguments).
        self.pending.retain(|&(st, _, _), _| st >= step);
        Ok(())
    }
}

/// The `rk4` integrator of one lockstep node (module docs): the fixed step
/// `dt` of skein-core's `Rk4`, with the own agent's rows computed here and
/// every other agent's taken from its node.
pub struct LockstepRk4 {
    dt: f64,
    n: usize,
    d: usize,
    own: Option<usize>,
    t: f64,
    t_prev: f64,
    h_last: f64,
    step: u64,
    y: Vec<f64>,
    y_prev: Vec<f64>,
    y_tmp: Vec<f64>,
    /// The right-hand side at a stage (every row; only the own ones are kept).
    f: Vec<f64>,
    /// The own agent's stages `k1..k4` (full length, own rows only).
    k: [Vec<f64>; 4],
    stats: Stats,
    net: RefCell<Lockstep>,
    scratch: RefCell<Vec<f64>>,
}

impl LockstepRk4 {
    /// The integrator of a node with step `dt` on `net`, at `t = 0`.
    pub fn new(dt: f64, net: Lockstep) -> Self {
        let (n, d, own) = (net.n, net.d, net.own);
        let len = 2 * n * d;
        let v = || vec![0.0; len];
        Self {
            dt,
            n,
            d,
            own,
            t: 0.0,
            t_prev: 0.0,
            h_last: 0.0,
            step: 0,
            y: v(),
            y_prev: v(),
            y_tmp: v(),
            f: v(),
            k: [v(), v(), v(), v()],
            stats: Stats::default(),
            net: RefCell::new(net),
            scratch: RefCell::new(v()),
        }
    }

    /// The indices of the own agent's rows in `[x; v]` (none for a recorder).
    fn own_rows(&self) -> impl Iterator<Item = usize> + use<> {
        let (n, d) = (self.n, self.d);
        self.own.into_iter().flat_map(move |i| (i * d..(i + 1) * d).chain((n + i) * d..(n + i + 1) * d))
    }

    /// One step of size `h` from `(t0, y0)` into `y_tmp` (module docs).
    fn trial(
        &mut self,
        sys: &dyn OdeSystem,
        t0: f64,
        h: f64,
        t_end: f64,
        from_prev: bool,
    ) -> Result<(), IntegrateError> {
        self.step += 1;
        let step = self.step;
        let rows: Vec<usize> = self.own_rows().collect();
        let y0 = if from_prev { &self.y_prev } else { &self.y };
        let half = 0.5 * h;
        let stages = [(stage::K2, t0 + half, half), (stage::K3, t0 + half, half), (stage::K4, t_end, h)];
        let mut net = self.net.borrow_mut();
        // The step cannot be taken: reported as a step that cannot move t
        // (the cause is in `Lockstep::failure`).
        let lost = |net: &Lockstep, e: String| {
            record_failure(&net.failure, e);
            IntegrateError::StepTooSmall { t: t0, h: f64::NAN, h_min: f64::NAN }
        };
        self.y_tmp.copy_from_slice(y0);
        let mut arg_t = t0;
        if !rows.is_empty() {
            for (s, (id, t_next, c)) in stages.into_iter().enumerate() {
                sys.rhs(arg_t, &self.y_tmp, &mut self.f);
                for &r in &rows {
                    self.k[s][r] = self.f[r];
                    self.y_tmp[r] = y0[r] + c * self.k[s][r];
                }
                net.round(step, id, t_next, &mut self.y_tmp).map_err(|e| lost(&net, e))?;
                arg_t = t_next;
            }
            sys.rhs(arg_t, &self.y_tmp, &mut self.f);
            for &r in &rows {
                self.k[3][r] = self.f[r];
            }
        }
        let h6 = h / 6.0;
        let [k1, k2, k3, k4] = &self.k;
        for &r in &rows {
            self.y_tmp[r] = y0[r] + h6 * (k1[r] + 2.0 * (k2[r] + k3[r]) + k4[r]);
        }
        net.round(step, stage::END, t_end, &mut self.y_tmp).map_err(|e| lost(&net, e))?;
        match self.y_tmp.iter().position(|x| !x.is_finite()) {
            Some(index) => Err(IntegrateError::NonFinite { t: t0, index }),
            None => Ok(()),
        }
    }

    /// The own rows of the dense output at `t` into `out` (full length).
    fn dense_own(&self, t: f64, out: &mut [f64]) {
        let h = self.h_last;
        let th = (t - self.t_prev) / h;
        let (th2, th3) = (th * th, th * th * th);
        let b1 = h * (th - 1.5 * th2 + 2.0 / 3.0 * th3);
        let b23 = h * (th2 - 2.0 / 3.0 * th3);
        let b4 = h * (-0.5 * th2 + 2.0 / 3.0 * th3);
        let [k1, k2, k3, k4] = &self.k;
        for i in self.own_rows() {
            out[i] = self.y_prev[i] + b1 * k1[i] + b23 * (k2[i] + k3[i]) + b4 * k4[i];
        }
    }
}

impl Integrator for LockstepRk4 {
    fn name(&self) -> &'static str {
        "rk4"
    }

    fn reset(&mut self, _sys: &dyn OdeSystem, t: f64, y: &[f64]) {
        self.y.copy_from_slice(y);
        self.y_prev.copy_from_slice(y);
        self.t = t;
        self.t_prev = t;
        self.h_last = 0.0;
    }

    fn step(&mut self, sys: &dyn OdeSystem, t_stop: f64) -> Result<(), IntegrateError> {
        let t = self.t;
        if t_stop <= t || t_stop.is_nan() {
            return Ok(());
        }
        let dt = self.dt;
        let landing = t_stop - t <= dt || t_stop - (t + dt) < ABSORB * dt;
        let (h, t_end) = if landing {
            (t_stop - t, t_stop)
        } else {
            let floor = 16.0 * f64::EPSILON * t.abs();
            if dt <= floor || dt.is_nan() {
                return Err(IntegrateError::StepTooSmall { t, h: dt, h_min: floor });
            }
            (dt, t + dt)
        };
        self.stats.rhs_evaluations += 4;
        self.trial(sys, t, h, t_end, false)?;
        std::mem::swap(&mut self.y_prev, &mut self.y);
        std::mem::swap(&mut self.y, &mut self.y_tmp);
        self.t_prev = t;
        self.t = t_end;
        self.h_last = h;
        self.stats.steps_accepted += 1;
        Ok(())
    }

    fn redo(&mut self, sys: &dyn OdeSystem, t_new: f64) -> Result<(), IntegrateError> {
        let t0 = self.t_prev;
        if t_new <= t0 || t_new.is_nan() {
            return Ok(());
        }
        let t_new = t_new.min(self.t);
        let h = t_new - t0;
        self.stats.rhs_evaluations += 4;
        self.trial(sys, t0, h, t_new, true)?;
        std::mem::swap(&mut self.y, &mut self.y_tmp);
        self.t = t_new;
        self.h_last = h;
        Ok(())
    }

    fn t(&self) -> f64 {
        self.t
    }

    fn t_prev(&self) -> f64 {
        self.t_prev
    }

    fn y(&self) -> &[f64] {
        &self.y
    }

    /// The dense output at `t`: the own rows by RK4's continuous extension,
    /// every other agent's from its node (a `SAMPLE` round). A failed round
    /// leaves NaN in the rows that did not come (the run then fails at its
    /// next step, whose round fails too).
    fn interpolate(&self, t: f64, out: &mut [f64]) {
        if t == self.t || self.h_last == 0.0 {
            out.copy_from_slice(&self.y);
            return;
        }
        if t == self.t_prev {
            out.copy_from_slice(&self.y_prev);
            return;
        }
        out.fill(f64::NAN);
        self.dense_own(t, out);
        let mut net = self.net.borrow_mut();
        if let Err(e) = net.round(self.step, stage::SAMPLE, t, out) {
            record_failure(&net.failure, e);
        }
    }

    /// [`LockstepRk4::interpolate`] of the whole state, then the rows asked for.
    fn interpolate_range(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
        let mut full = self.scratch.borrow_mut();
        self.interpolate(t, &mut full);
        out.copy_from_slice(&full[range]);
    }

    fn stats(&self) -> Stats {
        self.stats
    }

    fn workspace_bytes(&self) -> usize {
        8 * (self.y.len() * 9)
    }
}

/// Keeps the first network failure (and logs it).
fn record_failure(failure: &Mutex<Option<String>>, e: String) {
    let mut f = failure.lock().unwrap_or_else(|p| p.into_inner());
    if f.is_none() {
        eprintln!("skein-node: {e}");
        *f = Some(e);
    }
}

/// An observer that keeps a node's [`Tag`] up to date (role changes at
/// take-overs and failures) and does nothing else.
pub struct TagKeeper {
    /// The node's 0-based agent.
    pub agent: usize,
    /// The tag its integrator publishes.
    pub tag: Arc<Mutex<Tag>>,
}

impl<const D: usize> Observer<D> for TagKeeper {
    fn sample(&mut self, _s: &Sample<'_, D>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }

    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        *self.tag.lock().unwrap_or_else(|e| e.into_inner()) = Tag::of(s.model, self.agent);
        ControlFlow::Continue(())
    }
}

/// The initial state every node starts from: each agent publishes its own
/// rows of `y0` (round `INITIAL`), and the state is assembled from what
/// came. `mine` holds the node's own rows (the rest is ignored).
pub fn initial_state(net: &mut Lockstep, mine: &[f64]) -> Result<Vec<f64>, String> {
    let mut y = vec![f64::NAN; 2 * net.n * net.d];
    for r in (0..net.n).filter(|&j| Some(j) == net.own) {
        let d = net.d;
        y[r * d..(r + 1) * d].copy_from_slice(&mine[r * d..(r + 1) * d]);
        let n = net.n;
        y[(n + r) * d..(n + r + 1) * d].copy_from_slice(&mine[(n + r) * d..(n + r + 1) * d]);
    }
    net.round(0, stage::INITIAL, 0.0, &mut y)?;
    Ok(y)
}
