//! # The formation model
//!
//! MODEL.md §3: `N` double integrators `ẋ_i = v_i, v̇_i = u_i` in `R^D`, with
//! `u_i` from the control law of §6 ([`crate::control`]), the hierarchy of §1
//! ([`crate::structure`]), the communication graph of §2
//! ([`crate::topology`]) and the analytic virtual leader
//! ([`crate::leader`]). The state is the flat slice `y = [x; v]`
//! ([`crate::math`]).
//!
//! [`Model`] is an [`OdeSystem`]: its right-hand side calls
//! [`ControlLaw::control`] for every agent, and only reads the graph, so it
//! is smooth between the graph switches that the driver
//! ([`crate::simulate`]) stops on.
//!
//! The agents an agent senses come from a cell grid ([`crate::neighbors`])
//! rebuilt at every evaluation, or from the all-pairs loop for small swarms
//! ([`NeighborSearch`]). Each agent's sum runs over its candidates in a
//! fixed order, so agents can be computed in parallel (feature `parallel`,
//! rayon) with results bit-identical for any number of threads.

use std::sync::Mutex;

use crate::comm::Comm;
use crate::control::{AgentState, ControlLaw, LeaderMessage, Limits, NeighborMessage, Sensed};
use crate::events::Schedule;
use crate::integrate::OdeSystem;
use crate::leader::{Leader, LeaderState};
use crate::math::{Vector, vector_at};
use crate::neighbors::CellGrid;
use crate::obstacle::Obstacles;
use crate::shape::{SlotFrame, heading, to_world};
use crate::structure::{Structure, TakeoverRule};
use crate::topology::Topology;

/// Grid tag of a failed agent (no alliance has it): never sensed.
const FAILED_TAG: u32 = u32::MAX;

/// The whole model: law, hierarchy, graph, leader, obstacles.
#[derive(Debug, Clone)]
pub struct Model<const D: usize> {
    /// Gains and potentials.
    pub law: ControlLaw,
    /// Alliances and roles.
    pub structure: Structure<D>,
    /// Communication graph (mutated only between steps, by the driver).
    pub topology: Topology,
    /// The virtual leader.
    pub leader: Leader<D>,
    /// Obstacles.
    pub obstacles: Obstacles<D>,
    /// How sensed agents are found.
    pub neighbors: NeighborSearch<D>,
    /// Slots' frame, take-over rule and delay.
    pub formation: Formation,
    /// Vehicle limits: empty (none), one for every agent, or one per agent.
    pub limits: Vec<Limits>,
    /// Events (failures, formation and leader changes) the driver stops on.
    pub events: Schedule<D>,
    /// Radio links and their messages (`None`: every agent knows its
    /// neighbours' true states, MODEL.md §6).
    pub comm: Option<Box<Comm<D>>>,
}

/// How shaped alliances and take-overs behave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Formation {
    /// Whether slots turn with the leader's heading (default: fixed).
    pub frame: SlotFrame,
    /// `(cos θ_0, sin θ_0)` of the leader's initial heading, the frame of
    /// [`SlotFrame::World`].
    pub heading0: (f64, f64),
    /// How an alliance that lost its AA elects a new one.
    pub takeover: TakeoverRule,
    /// Seconds from an AA's failure to the election (default 0: at once).
    pub takeover_delay: f64,
}

impl Default for Formation {
    fn default() -> Self {
        Self { frame: SlotFrame::World, heading0: (1.0, 0.0), takeover: TakeoverRule::default(), takeover_delay: 0.0 }
    }
}

/// How the agents within the interaction range are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SearchMode {
    /// The cell grid from [`GRID_MIN_AGENTS`] agents on, all pairs below (default).
    #[default]
    Auto,
    /// Always the cell grid.
    Grid,
    /// Always the all-pairs loop (the reference).
    AllPairs,
}

/// Swarms at least this large use the cell grid in [`SearchMode::Auto`].
pub const GRID_MIN_AGENTS: usize = 64;

/// Swarms at least this large compute their agents in parallel.
pub const PARALLEL_MIN_AGENTS: usize = 512;

/// The neighbour-search mode and its scratch grid (rebuilt per evaluation;
/// behind a mutex so that the right-hand side can take `&self`).
#[derive(Debug, Default)]
pub struct NeighborSearch<const D: usize> {
    /// Which search.
    pub mode: SearchMode,
    grid: Mutex<CellGrid<D>>,
    /// Controls in the grid's cell order, scattered to agent order after.
    sorted_u: Mutex<Vec<f64>>,
}

impl<const D: usize> Clone for NeighborSearch<D> {
    fn clone(&self) -> Self {
        Self::new(self.mode)
    }
}

impl<const D: usize> NeighborSearch<D> {
    /// A search in the given mode.
    pub fn new(mode: SearchMode) -> Self {
        Self { mode, grid: Mutex::new(CellGrid::new()), sorted_u: Mutex::new(Vec::new()) }
    }

    /// Whether `n` agents use the grid.
    pub fn uses_grid(&self, n: usize) -> bool {
        match self.mode {
            SearchMode::Auto => n >= GRID_MIN_AGENTS,
            SearchMode::Grid => true,
            SearchMode::AllPairs => false,
        }
    }

    /// Runs `f` with the grid rebuilt on positions `x` for `cutoff` (with
    /// `tag(i)` kept per point), or with `None` for the all-pairs loop.
    pub fn with_grid<R>(
        &self,
        x: &[f64],
        n: usize,
        cutoff: f64,
        tag: impl Fn(usize) -> u32,
        f: impl FnOnce(Option<&CellGrid<D>>) -> R,
    ) -> R {
        if self.uses_grid(n) {
            let mut g = self.grid.lock().unwrap_or_else(|e| e.into_inner());
            g.rebuild_tagged(x, n, cutoff, tag);
            f(Some(&g))
        } else {
            f(None)
        }
    }

    /// Bytes held by the scratch grid.
    pub fn bytes(&self) -> usize {
        self.grid.lock().map(|g| g.bytes()).unwrap_or(0)
    }
}

impl<const D: usize> Model<D> {
    /// A model with the default search, no shapes' frame turning, no limits
    /// and no events; the slots' world frame is the leader's initial heading.
    pub fn new(
        law: ControlLaw,
        structure: Structure<D>,
        topology: Topology,
        leader: Leader<D>,
        obstacles: Obstacles<D>,
    ) -> Self {
        let formation = Formation { heading0: heading(&leader.state(0.0).v), ..Formation::default() };
        Self {
            law,
            structure,
            topology,
            leader,
            obstacles,
            neighbors: NeighborSearch::default(),
            formation,
            limits: Vec::new(),
            events: Schedule::default(),
            comm: None,
        }
    }

    /// Number of agents `N`.
    pub fn n(&self) -> usize {
        self.structure.len()
    }

    /// `(cos θ, sin θ)` of the formation frame when the leader is in state `l`.
    #[inline]
    pub fn frame(&self, l: &LeaderState<D>) -> (f64, f64) {
        match self.formation.frame {
            SlotFrame::World => self.formation.heading0,
            SlotFrame::Heading => heading(&l.v),
        }
    }

    /// Agent `i`'s slot in the world frame `(cos θ, sin θ)`, if its alliance flies a shape.
    #[inline(always)]
    pub fn world_slot(&self, i: usize, frame: (f64, f64)) -> Option<Vector<D>> {
        self.structure.slot(i).map(|p| to_world(p, frame.0, frame.1))
    }

    /// The point agent `i` aims at if it is an AA: `x_l + c_a`, plus its
    /// slot in a shaped alliance.
    #[inline(always)]
    pub fn anchor_of(&self, i: usize, l: &LeaderState<D>, frame: (f64, f64)) -> Vector<D> {
        let anchor = l.x + self.structure.offset_of(i);
        match self.world_slot(i, frame) {
            Some(p) => anchor + p,
            None => anchor,
        }
    }

    /// The leader's message to agent `i` if it is an AA: its anchor
    /// ([`Model::anchor_of`]) and `v_l`.
    #[inline(always)]
    pub fn leader_message(&self, i: usize, l: &LeaderState<D>) -> Option<LeaderMessage<D>> {
        self.structure.is_aa(i).then(|| LeaderMessage { anchor: self.anchor_of(i, l, self.frame(l)), v: l.v })
    }

    /// The limits of agent `i`.
    #[inline(always)]
    pub fn limits_of(&self, i: usize) -> Limits {
        match self.limits.len() {
            0 => Limits::NONE,
            1 => self.limits[0],
            _ => self.limits[i],
        }
    }

    /// What agent `i` knows of itself at state `(x, v)` in frame `frame`.
    #[inline(always)]
    fn own_state(&self, i: usize, x: &[f64], v: &[f64], frame: (f64, f64)) -> AgentState<D> {
        AgentState {
            x: vector_at::<D>(x, i),
            v: vector_at::<D>(v, i),
            slot: self.world_slot(i, frame),
            limits: self.limits_of(i),
        }
    }

    /// The message agent `j` sends to its neighbour `i` (its state, and its
    /// slot if both fly the same shape).
    #[inline(always)]
    pub(crate) fn neighbor_message(
        &self,
        i: usize,
        j: usize,
        x: &[f64],
        v: &[f64],
        frame: (f64, f64),
    ) -> NeighborMessage<D> {
        let s = &self.structure;
        let same_shape = s.alliance_of(j) == s.alliance_of(i) && s.is_shaped(s.alliance_of(i));
        NeighborMessage {
            x: vector_at::<D>(x, j),
            v: vector_at::<D>(v, j),
            slot: if same_shape { self.world_slot(j, frame) } else { None },
        }
    }

    /// The control input `u_i(t)` of every agent at state `y`, into `u` (flat `N·D`).
    pub fn controls(&self, t: f64, y: &[f64], u: &mut [f64]) {
        let n = self.n();
        let (x, v) = y.split_at(n * D);
        let l = self.leader.state(t);
        let frame = self.frame(&l);
        let range = self.law.pair.range;
        let s = &self.structure;
        let tag = |i: usize| if s.is_failed(i) { FAILED_TAG } else { s.alliance_of(i) as u32 };
        // Without a communication model the true states are read directly
        // (a loop-invariant branch: measured as fast as before the model).
        // Sampled sensing reads held positions (crate::comm); own states stay true.
        let ideal = self.comm.is_none();
        let sensing = self.comm.as_ref().and_then(|c| c.sensed_positions(t));
        let sensed_x: &[f64] = sensing.as_deref().unwrap_or(x);
        self.neighbors.with_grid(sensed_x, n, range, tag, |grid| {
            let agent = |i: usize, u_i: &mut [f64]| {
                if s.is_failed(i) {
                    u_i.fill(0.0);
                    return;
                }
                let own = self.own_state(i, x, v, frame);
                let a_i = s.alliance_of(i);
                let shaped = s.is_shaped(a_i);
                let sensed = |j: usize| Sensed {
                    x: vector_at::<D>(sensed_x, j),
                    attract: self.law.attracts(s.alliance_of(j) == a_i, shaped),
                };
                let neighbors = self.topology.neighbors(i).filter_map(|j| match ideal {
                    true => Some(self.neighbor_message(i, j, x, v, frame)),
                    false => self.received_message(i, j, t, x, v, frame),
                });
                let msg = match ideal {
                    true => s.is_aa(i).then(|| LeaderMessage { anchor: self.anchor_of(i, &l, frame), v: l.v }),
                    false => s.is_aa(i).then(|| self.received_leader_message(i, t, &l, frame)).flatten(),
                };
                let u = match grid {
                    Some(g) => {
                        let a_tag = a_i as u32;
                        let sensed = g.sorted_candidates(&x[i * D..(i + 1) * D]).filter_map(|k| {
                            let (j, x_j, tag) = g.sorted(k);
                            (j != i && tag != FAILED_TAG)
                                .then_some(Sensed { x: x_j, attract: self.law.attracts(tag == a_tag, shaped) })
                        });
                        self.law.control(&own, sensed, neighbors, msg.as_ref(), &l.u, &self.obstacles)
                    }
                    None => self.law.control(
                        &own,
                        (0..n).filter(|&j| j != i && !s.is_failed(j)).map(sensed),
                        neighbors,
                        msg.as_ref(),
                        &l.u,
                        &self.obstacles,
                    ),
                };
                u_i.copy_from_slice(u.as_slice());
            };
            match grid {
                // Agents in cell order, so that neighbouring agents, which
                // read the same cells, run one after another (cache reuse).
                Some(g) => {
                    let mut sorted = self.neighbors.sorted_u.lock().unwrap_or_else(|e| e.into_inner());
                    sorted.resize(n * D, 0.0);
                    for_each_agent::<D>(&mut sorted, |k, u_k| agent(g.sorted(k).0, u_k));
                    for k in 0..n {
                        let i = g.sorted(k).0;
                        u[i * D..(i + 1) * D].copy_from_slice(&sorted[k * D..(k + 1) * D]);
                    }
                }
                None => for_each_agent::<D>(u, agent),
            }
        });
    }

    /// Calls `f(i, d2)` for every pair `i < j` within the interaction range
    /// (`d2 = |x_i − x_j|²`), by the grid or all pairs; `j` order is fixed.
    pub fn for_each_pair_in_range(&self, x: &[f64], mut f: impl FnMut(usize, usize, f64)) {
        let n = self.n();
        let range = self.law.pair.range;
        self.neighbors.with_grid(
            x,
            n,
            range,
            |_| 0,
            |grid| match grid {
                Some(g) => {
                    for i in 0..n {
                        g.for_each_within(x, i, range, |j, d2| {
                            if j > i {
                                f(i, j, d2)
                            }
                        });
                    }
                }
                None => {
                    let r2 = range * range;
                    for i in 0..n {
                        let xi = vector_at::<D>(x, i);
                        for j in i + 1..n {
                            let d2 = (vector_at::<D>(x, j) - xi).norm_squared();
                            if d2 < r2 {
                                f(i, j, d2);
                            }
                        }
                    }
                }
            },
        );
    }

    /// The number of ordered pairs `(i, j)` within the interaction range at
    /// positions `x`: the pair interactions of one right-hand side.
    pub fn pairs_in_range(&self, x: &[f64]) -> u64 {
        let mut count = 0u64;
        self.for_each_pair_in_range(x, |_, _, _| count += 2);
        count
    }

    /// Positions of agent `i` from a state `y`.
    #[inline(always)]
    pub fn position(&self, y: &[f64], i: usize) -> Vector<D> {
        vector_at::<D>(y, i)
    }

    /// Velocity of agent `i` from a state `y`.
    #[inline(always)]
    pub fn velocity(&self, y: &[f64], i: usize) -> Vector<D> {
        vector_at::<D>(&y[self.n() * D..], i)
    }

    /// Re-samples the proximity graph at a dwell instant from state `y`.
    pub fn resample_topology(&mut self, y: &[f64]) {
        let s = &self.structure;
        self.topology.resample::<D>(&y[..s.len() * D], |i, j| s.alliance_of(i) == s.alliance_of(j));
    }

    /// `La = L + B` at the current graph, dense row-major.
    pub fn la_matrix(&self) -> Vec<f64> {
        self.topology.la_matrix(self.law.a, self.law.b, |i| self.structure.is_aa(i))
    }
}

/// Calls `f(i, u_i)` for every agent's `D` numbers of `u`, in parallel for
/// large swarms when the `parallel` feature is on.
fn for_each_agent<const D: usize>(u: &mut [f64], f: impl Fn(usize, &mut [f64]) + Sync + Send) {
    #[cfg(feature = "parallel")]
    if u.len() >= PARALLEL_MIN_AGENTS * D {
        use rayon::prelude::*;
        u.par_chunks_mut(D).enumerate().with_min_len(256).for_each(|(i, u_i)| f(i, u_i));
        return;
    }
    u.chunks_mut(D).enumerate().for_each(|(i, u_i)| f(i, u_i));
}

impl<const D: usize> OdeSystem for Model<D> {
    fn len(&self) -> usize {
        2 * self.n() * D
    }

    /// `ẏ = [v; u(t, x, v)]`; a failed agent stays where it failed (`ẋ = 0`, `u = 0`).
    fn rhs(&self, t: f64, y: &[f64], dydt: &mut [f64]) {
        let nd = self.n() * D;
        let (dx, du) = dydt.split_at_mut(nd);
        dx.copy_from_slice(&y[nd..]);
        for &i in self.structure.failed() {
            dx[i * D..(i + 1) * D].fill(0.0);
        }
        self.controls(t, y, du);
    }
}
