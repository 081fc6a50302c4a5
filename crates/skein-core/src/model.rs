//! # The formation model
//!
//! docs/model.md §Dynamics: `N` double integrators `ẋ_i = v_i, v̇_i = u_i` in `R^D`, with
//! `u_i` from the control law of §6 ([`crate::control`]), the hierarchy of §1
//! ([`crate::structure`]), the communication graph of §2
//! ([`crate::topology`]) and the analytic virtual leader
//! ([`crate::leader`]). The state is the flat slice `y = [x; v]`
//! ([`crate::math`]).
//!
//! [`Model`] is the *configuration* a run starts from; a
//! [`crate::simulation::Simulation`] clones it into a working model that
//! events change, and keeps everything else a run mutates (the event
//! cursor, the messages of [`crate::comm::Comm`], the integrator). The
//! right-hand side is [`Dynamics`]: a model and, with a communication
//! model, the messages its agents hold; it calls [`Model::agent_control`]'s
//! code ([`ControlLaw::control`]) for every agent, and only reads the graph,
//! so it is smooth between the graph switches that the driver stops on. A
//! [`Model`] alone is an [`OdeSystem`] with ideal communication (every
//! agent reads its neighbours' true states).
//!
//! The agents an agent senses come from Verlet lists with a skin
//! ([`crate::neighbors::VerletList`], rebuilt only when some agent has moved
//! more than half the skin), from a cell grid rebuilt at every evaluation,
//! or from the all-pairs loop for small swarms ([`NeighborSearch`]). The
//! Verlet lists hand each agent the others in ascending index, as the
//! all-pairs loop does, so both give the same bits; the grid's order is its
//! cell order (the same sum to rounding). With sampled sensing (held
//! positions, [`crate::comm`]) the grid serves instead of the lists, whose
//! skin bounds the distances between listed positions only, while an
//! agent's own position is its true one. Each agent's sum runs over its
//! candidates in a fixed order, so agents can be computed in parallel
//! (feature `parallel`, rayon) with results bit-identical for any number of
//! threads.

use std::any::Any;
use std::cell::RefCell;
use std::sync::Mutex;

use crate::comm::{Comm, CommConfig, Network, Received};
use crate::control::{
    AgentInputs, AgentState, ControlLaw, LeaderMessage, Limits, Listed, NeighborMessage, PairChunk, Sensed,
};
use crate::error::ModelError;
use crate::events::{Action, Event, Record};
use crate::integrate::OdeSystem;
use crate::leader::{Leader, LeaderState};
use crate::math::{Vector, vector_at};
use crate::neighbors::{
    CellCandidates, CellGrid, CellKey, PAIR_CHUNK, PARALLEL_COPY_MIN, VerletList, pairs_within_where,
};
use crate::obstacle::Obstacles;
pub use crate::parallel::PARALLEL_MIN_AGENTS;
use crate::shape::{SlotFrame, heading, to_world};
use crate::slot_graph::SlotGraph;
use crate::structure::{Structure, TakeoverRule};
use crate::topology::{Topology, TopologyMode};

/// Grid tag of a failed agent (no alliance has it): never sensed.
const FAILED_TAG: u32 = u32::MAX;

/// The tag the neighbour search keeps per agent: its alliance, or
/// [`FAILED_TAG`] for a failed agent (not sensed).
fn search_tag<const D: usize>(s: &Structure<D>) -> impl Fn(usize) -> u32 + Sync + '_ {
    |i| if s.is_failed(i) { FAILED_TAG } else { s.alliance_of(i) as u32 }
}

/// The configuration of a run: law, hierarchy, graph, leader, obstacles,
/// search, formation, limits, events and communication parameters. It holds
/// no run state: one model starts any number of
/// [`crate::simulation::Simulation`]s.
#[derive(Debug, Clone)]
pub struct Model<const D: usize> {
    /// Gains and potentials.
    pub law: ControlLaw,
    /// Alliances and roles.
    pub structure: Structure<D>,
    /// Communication graph (a simulation's working copy is switched
    /// between steps by the driver).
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
    /// Events (failures, formation and leader changes) the driver stops
    /// on; any order (a simulation sorts them by time, stably).
    pub events: Vec<Event<D>>,
    /// Radio links' parameters (`None`: every agent knows its neighbours'
    /// true states, docs/model.md §Control). A simulation keeps the
    /// messages ([`crate::comm::Comm`]).
    pub comm: Option<CommConfig>,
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
    /// Verlet lists from [`GRID_MIN_AGENTS`] agents on, all pairs below (default).
    #[default]
    Auto,
    /// Always Verlet lists (a cell grid for an evaluation where no list can
    /// be built: non-finite positions, a collapsed swarm).
    Verlet,
    /// Always the cell grid, rebuilt at every evaluation.
    Grid,
    /// Always the all-pairs loop (the reference).
    AllPairs,
}

/// Swarms at least this large use Verlet lists in [`SearchMode::Auto`].
pub const GRID_MIN_AGENTS: usize = 64;

/// Default Verlet skin as a fraction of the interaction range: 0.2 (at
/// range 2.5, a skin of 0.5 m). Measured on `skein bench` at 10⁵ agents
/// (docs/performance.md): the lists then hold about 1.45 candidates per pair
/// within range and are rebuilt every few steps; the result does not depend
/// on it.
pub const DEFAULT_SKIN: f64 = 0.2;

/// The neighbour-search mode and its scratch structures (Verlet lists kept
/// between evaluations, a grid rebuilt per evaluation; behind mutexes so
/// that the right-hand side can take `&self`).
#[derive(Debug)]
pub struct NeighborSearch<const D: usize> {
    /// Which search.
    pub mode: SearchMode,
    /// Verlet skin as a fraction of the interaction range (default [`DEFAULT_SKIN`]).
    pub skin: f64,
    grid: Mutex<CellGrid<D>>,
    verlet: Mutex<VerletList<D>>,
    /// The communication graph in the lists' slot order.
    slot_graph: Mutex<SlotGraph>,
    /// Controls in the grid's or the lists' order, scattered to agent order after.
    sorted_u: Mutex<Vec<f64>>,
}

impl<const D: usize> Default for NeighborSearch<D> {
    fn default() -> Self {
        Self::new(SearchMode::default())
    }
}

impl<const D: usize> Clone for NeighborSearch<D> {
    fn clone(&self) -> Self {
        Self { skin: self.skin, ..Self::new(self.mode) }
    }
}

impl<const D: usize> NeighborSearch<D> {
    /// A search in the given mode.
    pub fn new(mode: SearchMode) -> Self {
        Self {
            mode,
            skin: DEFAULT_SKIN,
            grid: Mutex::new(CellGrid::new()),
            verlet: Mutex::new(VerletList::new()),
            slot_graph: Mutex::new(SlotGraph::new()),
            sorted_u: Mutex::new(Vec::new()),
        }
    }

    /// Whether `n` agents use the cell grid rebuilt per evaluation (in
    /// grid mode, and where Verlet lists cannot be built).
    pub fn uses_grid(&self, n: usize) -> bool {
        self.mode == SearchMode::Grid || self.uses_verlet(n)
    }

    /// Whether `n` agents use Verlet lists (where they can be built; the
    /// grid otherwise).
    pub fn uses_verlet(&self, n: usize) -> bool {
        match self.mode {
            SearchMode::Auto => n >= GRID_MIN_AGENTS,
            SearchMode::Verlet => true,
            SearchMode::Grid | SearchMode::AllPairs => false,
        }
    }

    /// Runs `f` with the Verlet lists brought up to date for positions `x`
    /// (interaction range `cutoff`, close pairs within `near`, `tag(i)` per
    /// agent), or returns `None` where the mode uses none or none can be built.
    pub fn with_verlet<R>(
        &self,
        x: &[f64],
        n: usize,
        cutoff: f64,
        near: f64,
        tag: impl Fn(usize) -> u32 + Sync,
        f: impl FnOnce(&mut VerletList<D>) -> R,
    ) -> Option<R> {
        if !self.uses_verlet(n) {
            return None;
        }
        let mut list = self.verlet.lock().unwrap_or_else(|e| e.into_inner());
        list.update(x, n, cutoff, near, self.skin * cutoff, tag).then(|| f(&mut list))
    }

    /// How many times the Verlet lists were built.
    pub fn verlet_builds(&self) -> u64 {
        self.verlet.lock().map(|l| l.builds()).unwrap_or(0)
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

    /// Bytes held by the scratch grid, the Verlet lists and the slot-order graph.
    pub fn bytes(&self) -> usize {
        self.grid.lock().map(|g| g.bytes()).unwrap_or(0)
            + self.verlet.lock().map(|l| l.bytes()).unwrap_or(0)
            + self.slot_graph.lock().map(|g| g.bytes()).unwrap_or(0)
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
            events: Vec::new(),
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
    pub fn neighbor_message(&self, i: usize, j: usize, x: &[f64], v: &[f64], frame: (f64, f64)) -> NeighborMessage<D> {
        let s = &self.structure;
        let same_shape = s.alliance_of(j) == s.alliance_of(i) && s.is_shaped(s.alliance_of(i));
        NeighborMessage {
            x: vector_at::<D>(x, j),
            v: vector_at::<D>(v, j),
            slot: if same_shape { self.world_slot(j, frame) } else { None },
        }
    }

    /// Runs `f` with the Verlet lists of the model at positions `x` (range
    /// `r_2`'s Euclidean `range`, close pairs within `d_safe`, alliance
    /// tags, [`FAILED_TAG`] for a failed agent), or returns `None` where the
    /// search uses none. Every caller passes the same parameters, so that
    /// the lists are shared.
    fn with_verlet<R>(&self, x: &[f64], f: impl FnOnce(&mut VerletList<D>) -> R) -> Option<R> {
        let p = &self.law.pair;
        self.neighbors.with_verlet(x, self.n(), p.range, p.d_safe, search_tag(&self.structure), f)
    }

    /// The leader's message AA `i` uses at `t` (leader in state `l`, frame
    /// `frame`): the true one without a communication model, the received
    /// one otherwise; `None` for a follower.
    #[inline(always)]
    pub fn leader_input(
        &self,
        comm: Option<&Comm<D>>,
        i: usize,
        t: f64,
        l: &LeaderState<D>,
        frame: (f64, f64),
    ) -> Option<LeaderMessage<D>> {
        if !self.structure.is_aa(i) {
            return None;
        }
        let input = comm.map_or(Received::Live, |c| c.leader_input(i, t));
        match input {
            Received::Live => Some(LeaderMessage { anchor: self.anchor_of(i, l, frame), v: l.v }),
            Received::Held { x, v, .. } => {
                let held = LeaderState { x, v, u: l.u };
                Some(LeaderMessage { anchor: self.anchor_of(i, &held, self.frame(&held)), v })
            }
            Received::Nothing => None,
        }
    }

    /// The messages agent `i` uses from its neighbours at `t`, in the
    /// order of `topology.neighbors(i)` (`comm`: the messages held; `None`:
    /// the true states).
    #[inline(always)]
    pub fn neighbor_inputs<'a>(
        &'a self,
        comm: Option<&'a Comm<D>>,
        i: usize,
        t: f64,
        x: &'a [f64],
        v: &'a [f64],
        frame: (f64, f64),
    ) -> impl Iterator<Item = NeighborMessage<D>> + 'a {
        let ideal = comm.is_none();
        self.topology.neighbors(i).filter_map(move |j| match ideal {
            true => Some(self.neighbor_message(i, j, x, v, frame)),
            false => self.received_message(comm, i, j, t, x, v, frame),
        })
    }

    /// The message agent `i` uses from its neighbour `j` at `t`: the true one
    /// without a communication model or on a live continuous link, the held
    /// one otherwise, `None` if it has none usable.
    #[inline(always)]
    pub fn received_message(
        &self,
        comm: Option<&Comm<D>>,
        i: usize,
        j: usize,
        t: f64,
        x: &[f64],
        v: &[f64],
        frame: (f64, f64),
    ) -> Option<NeighborMessage<D>> {
        let m = self.neighbor_message(i, j, x, v, frame);
        let Some(c) = comm else { return Some(m) };
        let same = self.structure.alliance_of(i) == self.structure.alliance_of(j);
        match c.neighbor_input(i, j, same, t) {
            Received::Live => Some(m),
            Received::Held { x, v, .. } => Some(NeighborMessage { x, v, ..m }),
            Received::Nothing => None,
        }
    }

    /// What the communication model reads of the formation ([`Network`]).
    pub fn network(&self) -> Network<'_, D> {
        Network { structure: &self.structure, topology: &self.topology, leader: &self.leader }
    }

    /// The tier of the link between agents `i` and `j`.
    #[inline(always)]
    pub fn tier_between(&self, i: usize, j: usize) -> crate::comm::Tier {
        self.network().tier_between(i, j)
    }

    /// What agent `i` knows of itself at state `y` and time `t`: its
    /// position, velocity, slot in the formation frame and limits.
    pub fn agent_state(&self, i: usize, t: f64, y: &[f64]) -> AgentState<D> {
        let (x, v) = y.split_at(self.n() * D);
        self.own_state(i, x, v, self.frame(&self.leader.state(t)))
    }

    /// The control input `u_i` of agent `i` at time `t` from what it knows
    /// ([`AgentInputs`]: its own state, the agents it senses, its
    /// neighbours' messages, the leader's message for an AA), as the
    /// simulation's right-hand side computes it: the same
    /// [`ControlLaw::control`] on the same inputs, so the same bits when
    /// the inputs come in the simulation's order (the sensed agents in
    /// ascending index as by the all-pairs loop and the Verlet lists, the
    /// messages in the order of [`Topology::neighbors`]). A failed agent
    /// gets zero.
    ///
    /// ```
    /// use skein_core::prelude::*;
    ///
    /// // Two followers and an AA in one alliance, 1 m apart on a line.
    /// let model = ModelBuilder::<2>::new(
    ///     Structure::single(3, 0).unwrap(),
    ///     Topology::fixed(3, &[[0, 1], [1, 2]]).unwrap(),
    ///     Leader::constant(Vector::<2>::new(0.0, 0.0), Vector::<2>::new(1.0, 0.0), Vector::<2>::zeros()),
    /// )
    /// .build();
    /// let y = [0.0, 0.0, 1.0, 0.0, 2.0, 0.0, /* v */ 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    /// let (x, v) = y.split_at(6);
    /// let t = 0.0;
    /// let at = |j: usize| Vector::<2>::new(x[2 * j], x[2 * j + 1]);
    /// let l = model.leader.state(t);
    /// // Agent 1 senses 0 and 2 (alliance 0) and hears from both.
    /// let sensed = [SensedAgent { x: at(0), alliance: 0 }, SensedAgent { x: at(2), alliance: 0 }];
    /// let frame = model.frame(&l);
    /// let neighbors: Vec<NeighborMessage<2>> =
    ///     model.topology.neighbors(1).map(|j| model.neighbor_message(1, j, x, v, frame)).collect();
    /// let inputs = AgentInputs { own: model.agent_state(1, t, &y), sensed: &sensed, neighbors: &neighbors, leader: None };
    /// let u = model.agent_control(1, t, &inputs);
    ///
    /// let mut dydt = [0.0; 12];
    /// model.rhs(t, &y, &mut dydt);
    /// assert_eq!(u.as_slice(), &dydt[6 + 2..6 + 4]);
    /// ```
    pub fn agent_control(&self, i: usize, t: f64, inputs: &AgentInputs<'_, D>) -> Vector<D> {
        let s = &self.structure;
        if s.is_failed(i) {
            return Vector::<D>::zeros();
        }
        let a_i = s.alliance_of(i);
        let shaped = s.is_shaped(a_i);
        let a_tag = a_i as u32;
        let sensed = inputs
            .sensed
            .iter()
            .map(|a| Sensed { x: a.x, attract: self.law.attracts(a.alliance as u32 == a_tag, shaped) });
        let u_l = self.leader.state(t).u;
        self.control_of(&inputs.own, sensed, inputs.neighbors.iter().copied(), inputs.leader.as_ref(), &u_l)
    }

    /// One agent's `u_i` from its inputs: the call of the grid and all-pairs
    /// paths of the right-hand side and of [`Model::agent_control`] (the
    /// Verlet path makes its two halves' calls, the same arithmetic).
    #[inline(always)]
    fn control_of(
        &self,
        own: &AgentState<D>,
        sensed: impl IntoIterator<Item = Sensed<D>>,
        neighbors: impl IntoIterator<Item = NeighborMessage<D>>,
        leader: Option<&LeaderMessage<D>>,
        u_l: &Vector<D>,
    ) -> Vector<D> {
        self.law.control(own, sensed, neighbors, leader, u_l, &self.obstacles)
    }

    /// The control input `u_i(t)` of every agent at state `y`, into `u`
    /// (flat `N·D`), with ideal communication ([`Model::controls_with`]).
    pub fn controls(&self, t: f64, y: &[f64], u: &mut [f64]) {
        self.controls_with(None, t, y, u);
    }

    /// The control input `u_i(t)` of every agent at state `y`, into `u`
    /// (flat `N·D`), with the messages of `comm` (`None`: the true states).
    pub fn controls_with(&self, comm: Option<&Comm<D>>, t: f64, y: &[f64], u: &mut [f64]) {
        let n = self.n();
        let (x, v) = y.split_at(n * D);
        let l = self.leader.state(t);
        let frame = self.frame(&l);
        // Sampled sensing reads held positions (crate::comm); own states stay true.
        let sensing = comm.and_then(|c| c.sensed_positions(t));
        // The lists hold the sensed positions, and own positions are true
        // ones: exact sensing only, so that the skin bounds both.
        if sensing.is_none() && self.controls_by_verlet(comm, t, x, v, &l, frame, u) {
            return;
        }
        let sensed_x: &[f64] = sensing.as_deref().unwrap_or(x);
        let range = self.law.pair.range;
        let s = &self.structure;
        let tag = |i: usize| if s.is_failed(i) { FAILED_TAG } else { s.alliance_of(i) as u32 };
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
                let neighbors = self.neighbor_inputs(comm, i, t, x, v, frame);
                let msg = self.leader_input(comm, i, t, &l, frame);
                let u = match grid {
                    Some(g) => {
                        let a_tag = a_i as u32;
                        let sensed = g.sorted_candidates(&x[i * D..(i + 1) * D]).filter_map(|k| {
                            let (j, x_j, tag) = g.sorted(k);
                            (j != i && tag != FAILED_TAG)
                                .then_some(Sensed { x: x_j, attract: self.law.attracts(tag == a_tag, shaped) })
                        });
                        self.control_of(&own, sensed, neighbors, msg.as_ref(), &l.u)
                    }
                    None => self.control_of(
                        &own,
                        (0..n).filter(|&j| j != i && !s.is_failed(j)).map(sensed),
                        neighbors,
                        msg.as_ref(),
                        &l.u,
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

    /// [`Model::controls`] by the Verlet lists at true positions `x`, or
    /// `false` where the search uses none. Agents run in slot (cell) order
    /// for cache reuse, each sensing the others of its list in ascending
    /// index (the all-pairs order). Without a communication model or shapes,
    /// the neighbours' messages (velocities) and the communication graph are
    /// read in slot order too (an agent's neighbours are near it in space,
    /// so near it in slot order), not scattered over `v` and the graph's
    /// agent-order rows; the same agents in the same order.
    fn controls_by_verlet(
        &self,
        comm: Option<&Comm<D>>,
        t: f64,
        x: &[f64],
        v: &[f64],
        l: &LeaderState<D>,
        frame: (f64, f64),
        u: &mut [f64],
    ) -> bool {
        let n = self.n();
        let s = &self.structure;
        let plain = comm.is_none() && !s.any_shaped();
        self.with_verlet(x, |list| {
            let mut graph = self.neighbors.slot_graph.lock().unwrap_or_else(|e| e.into_inner());
            if plain {
                list.copy_velocities(v);
                graph.sync(list, self.topology.rows());
            }
            let (list, graph) = (&*list, &*graph);
            let mut sorted = self.neighbors.sorted_u.lock().unwrap_or_else(|e| e.into_inner());
            sorted.resize(n * D, 0.0);
            for_each_agent::<D>(&mut sorted, |k, u_k| {
                let (i, a_tag) = (list.point(k), list.tag(k));
                if a_tag == FAILED_TAG {
                    u_k.fill(0.0);
                    return;
                }
                let shaped = s.is_shaped(a_tag as usize);
                let own = match plain {
                    // The same numbers, read in slot order.
                    true => {
                        AgentState { x: list.position(k), v: list.velocity(k), slot: None, limits: self.limits_of(i) }
                    }
                    false => self.own_state(i, x, v, frame),
                };
                let msg = self.leader_input(comm, i, t, l, frame);
                // The agents of a cell, which run one after another on a
                // thread, share the copy of its candidates.
                let u_pairs = with_cell_copy(|copy: &mut CellCopy<D>| {
                    let key = Some(list.cell_key(k));
                    if copy.0 != key {
                        list.copy_cell(k, FAILED_TAG, &mut copy.1);
                        copy.0 = key;
                    }
                    let listed = Listed { mask: list.mask(k), cell: &copy.1, alliance: a_tag, shaped };
                    self.law.add_listed_pair_term(l.u, &own.x, listed, &mut copy.2)
                });
                let u = if plain {
                    let (row, on) = graph.row(k);
                    let neighbors = row.iter().zip(on).filter(|(_, on)| **on).map(|(&c, _)| NeighborMessage {
                        x: list.position(c as usize),
                        v: list.velocity(c as usize),
                        slot: None,
                    });
                    self.law.add_other_terms(&own, u_pairs, neighbors, msg.as_ref(), &self.obstacles)
                } else {
                    let neighbors = self.neighbor_inputs(comm, i, t, x, v, frame);
                    self.law.add_other_terms(&own, u_pairs, neighbors, msg.as_ref(), &self.obstacles)
                };
                u_k.copy_from_slice(u.as_slice());
            });
            let sorted = &*sorted;
            let gather = |i: usize, u_i: &mut [f64]| {
                let k = list.slot(i);
                u_i.copy_from_slice(&sorted[k * D..(k + 1) * D]);
            };
            if n >= PARALLEL_COPY_MIN {
                for_each_agent::<D>(u, gather);
            } else {
                u.chunks_mut(D).enumerate().for_each(|(i, u_i)| gather(i, u_i));
            }
        })
        .is_some()
    }

    /// Calls `f(i, j, d2)` for every pair `i < j` within the interaction
    /// range (`d2 = |x_i − x_j|²`), by the Verlet lists, the grid or all
    /// pairs; the order is fixed (with the lists and all pairs, `i` then `j`
    /// ascending).
    pub fn for_each_pair_in_range(&self, x: &[f64], mut f: impl FnMut(usize, usize, f64)) {
        let n = self.n();
        let range = self.law.pair.range;
        if self.with_verlet(x, |list| list.for_each_pair_within(range, &mut f)).is_some() {
            return;
        }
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

    /// [`Self::for_each_pair_in_range`] as a fold: one accumulator per block
    /// of [`PAIR_CHUNK`] agents `i` (from `zero()`, given `f(acc, i, j, d2)`
    /// for its pairs in the order of `for_each_pair_in_range`), combined in
    /// block order by `combine`. The blocks are the same for every search
    /// and thread count, so the result is too (with the lists and all pairs;
    /// the grid visits `j` in cell order); with the lists they run in
    /// parallel.
    pub fn fold_pairs_in_range<T: Send>(
        &self,
        x: &[f64],
        zero: impl Fn() -> T + Sync,
        f: impl Fn(&mut T, usize, usize, f64) + Sync,
        combine: impl Fn(T, T) -> T,
    ) -> T {
        let range = self.law.pair.range;
        let blocks = match self.with_verlet(x, |list| list.fold_pairs_within(range, &zero, &f)) {
            Some(blocks) => blocks,
            None => {
                let mut blocks: Vec<T> = (0..self.n().div_ceil(PAIR_CHUNK)).map(|_| zero()).collect();
                self.for_each_pair_in_range(x, |i, j, d2| f(&mut blocks[i / PAIR_CHUNK], i, j, d2));
                blocks
            }
        };
        blocks.into_iter().fold(zero(), combine)
    }

    /// The pairs `[i, j]`, `i < j`, at distance `≤ d_safe` (collided) at
    /// positions `x`, ascending, into `out`, from the close pairs of the
    /// Verlet lists; `false` where the search uses no lists (the caller
    /// searches itself).
    pub fn collided_pairs_into(&self, x: &[f64], out: &mut Vec<[u32; 2]>) -> bool {
        let d_safe = self.law.pair.d_safe;
        self.with_verlet(x, |list| list.close_pairs(d_safe, out)).unwrap_or(false)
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
        if let TopologyMode::Proximity(_) = self.topology.mode {
            // The slot-order copy of the graph is rebuilt from the new rows
            // anyway: freed first, so that it is not held beside the old
            // rows and the new edges (0.16 GB at 10⁶ agents).
            *self.neighbors.slot_graph.get_mut().unwrap_or_else(|e| e.into_inner()) = SlotGraph::new();
        }
        let n = self.n();
        let x = &y[..n * D];
        let (s, p) = (&self.structure, &self.law.pair);
        let tag = search_tag(s);
        let neighbors = &self.neighbors;
        self.topology.resample_by(
            |i, j| s.alliance_of(i) == s.alliance_of(j),
            |r_nb, keep, out| {
                // From the Verlet lists where they hold every pair within
                // r_nb (the same pairs, without a new grid), else a grid.
                let listed = r_nb <= p.range
                    && neighbors
                        .with_verlet(x, n, p.range, p.d_safe, tag, |list| list.pairs_within_where(r_nb, keep, out))
                        .is_some();
                if !listed {
                    pairs_within_where(&mut CellGrid::<D>::new(), x, n, r_nb, keep, out);
                }
            },
        );
    }

    /// `La = L + B` at the current graph, dense row-major.
    pub fn la_matrix(&self) -> Vec<f64> {
        self.topology.la_matrix(self.law.a, self.law.b, |i| self.structure.is_aa(i))
    }

    /// Applies one event's action at time `t` to the model and the state
    /// `y` (docs/model.md §Events, [`crate::events`]: a failed agent's
    /// velocity is set to zero), appending what happened to `records`.
    /// Returns the event it schedules, if any: the election of a new AA
    /// after the take-over delay.
    pub fn apply(
        &mut self,
        t: f64,
        action: &Action<D>,
        y: &mut [f64],
        records: &mut Vec<Record>,
    ) -> Result<Option<Event<D>>, ModelError> {
        let n = self.n();
        match action {
            Action::Fail(i) => {
                let i = *i;
                if i >= n {
                    return Err(ModelError::UnknownAgent { context: "events.fail".into(), id: i + 1, n });
                }
                if self.structure.is_failed(i) {
                    return Ok(None);
                }
                let aa_of = self.structure.fail(i);
                self.topology.fail(i);
                y[(n + i) * D..(n + i + 1) * D].fill(0.0);
                records.push(Record::Failure { t, agent: i, aa_of });
                if let Some(a) = aa_of {
                    if self.formation.takeover_delay > 0.0 {
                        let election = Event { t: t + self.formation.takeover_delay, action: Action::Elect(a) };
                        return Ok(Some(election));
                    } else {
                        self.elect(t, a, i, y, records);
                    }
                }
            }
            Action::Elect(a) => {
                let old = self.structure.alliances()[*a].aa;
                self.elect(t, *a, old, y, records);
            }
            Action::Appoint(i) => {
                let i = *i;
                if i >= n {
                    return Err(ModelError::UnknownAgent { context: "an appointed AA".into(), id: i + 1, n });
                }
                let a = self.structure.alliance_of(i);
                let old = self.structure.alliances()[a].aa;
                let led_by_i = self.structure.is_led(a) && old == i;
                if !self.structure.is_failed(i) && !led_by_i {
                    self.structure.set_aa(i);
                    records.push(Record::Takeover { t, alliance: a, old, new: Some(i) });
                }
            }
            Action::Spacing(d_a) => {
                self.law.pair = self.law.pair.with_spacing(*d_a)?;
                records.push(Record::Change { t });
            }
            Action::Shape { alliance, shape, spacing } => {
                let count = self.structure.alliances().len();
                let d = spacing.unwrap_or_else(|| self.law.pair.spacing());
                let which: Vec<usize> = match alliance {
                    Some(a) if *a >= count => {
                        return Err(ModelError::Structure(format!(
                            "events: alliance {} does not exist (alliances are 1..={count})",
                            a + 1
                        )));
                    }
                    Some(a) => vec![*a],
                    None => (0..count).collect(),
                };
                for a in which {
                    let al = &self.structure.alliances()[a];
                    let slots = shape.slots(&al.members, al.aa, d)?;
                    self.structure.set_slots(a, slots.as_deref())?;
                }
                records.push(Record::Change { t });
            }
            Action::Offset { alliance, offset } => {
                let count = self.structure.alliances().len();
                if *alliance >= count {
                    return Err(ModelError::Structure(format!(
                        "events: alliance {} does not exist (alliances are 1..={count})",
                        alliance + 1
                    )));
                }
                self.structure.set_offset(*alliance, *offset);
                records.push(Record::Change { t });
            }
            Action::Leader(mission) => {
                self.leader.change(t, mission)?;
                records.push(Record::Change { t });
            }
        }
        Ok(None)
    }

    /// Alliance `a`, whose AA `old` failed, elects a new AA at time `t`.
    fn elect(&mut self, t: f64, a: usize, old: usize, y: &[f64], records: &mut Vec<Record>) {
        if self.structure.is_led(a) {
            return;
        }
        let l = self.leader.state(t);
        let anchor = l.x + self.structure.alliances()[a].offset;
        let s = &self.structure;
        let topo = &self.topology;
        let degree = |i: usize| topo.neighbors(i).filter(|&j| s.alliance_of(j) == a).count();
        let new = s.elect(a, self.formation.takeover, &y[..self.n() * D], &anchor, degree);
        if let Some(i) = new {
            self.structure.set_aa(i);
        }
        records.push(Record::Takeover { t, alliance: a, old, new });
    }
}

/// A copy of a cell's candidates, the key of the cell it holds, and the
/// pair term's chunk (scratch).
type CellCopy<const D: usize> = (Option<CellKey>, CellCandidates<D>, PairChunk<D>);

thread_local! {
    /// The [`CellCopy`] of the cell whose agents this thread is computing
    /// ([`Model::controls`] by the Verlet lists), for the `D` it last ran.
    static CELL_COPY: RefCell<Option<Box<dyn Any>>> = const { RefCell::new(None) };
}

/// `f` on this thread's [`CellCopy`] for dimension `D` (a new one where
/// the thread last ran another `D`).
fn with_cell_copy<const D: usize, R>(f: impl FnOnce(&mut CellCopy<D>) -> R) -> R {
    CELL_COPY.with_borrow_mut(|held| match held.as_mut().and_then(|c| c.downcast_mut::<CellCopy<D>>()) {
        Some(copy) => f(copy),
        None => {
            let mut copy: CellCopy<D> = (None, CellCandidates::new(), PairChunk::new());
            let out = f(&mut copy);
            *held = Some(Box::new(copy));
            out
        }
    })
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

/// The right-hand side of a run: a model and the messages its agents
/// hold (`comm`; `None`: ideal communication).
#[derive(Debug, Clone, Copy)]
pub struct Dynamics<'a, const D: usize> {
    /// The (working) model.
    pub model: &'a Model<D>,
    /// The communication state, if the model has a communication model.
    pub comm: Option<&'a Comm<D>>,
}

impl<const D: usize> OdeSystem for Dynamics<'_, D> {
    fn len(&self) -> usize {
        2 * self.model.n() * D
    }

    /// `ẏ = [v; u(t, x, v)]`; a failed agent stays where it failed (`ẋ = 0`, `u = 0`).
    fn rhs(&self, t: f64, y: &[f64], dydt: &mut [f64]) {
        let nd = self.model.n() * D;
        let (dx, du) = dydt.split_at_mut(nd);
        dx.copy_from_slice(&y[nd..]);
        for &i in self.model.structure.failed() {
            dx[i * D..(i + 1) * D].fill(0.0);
        }
        self.model.controls_with(self.comm, t, y, du);
    }
}

impl<const D: usize> OdeSystem for Model<D> {
    fn len(&self) -> usize {
        2 * self.n() * D
    }

    /// [`Dynamics::rhs`] with ideal communication.
    fn rhs(&self, t: f64, y: &[f64], dydt: &mut [f64]) {
        Dynamics { model: self, comm: None }.rhs(t, y, dydt)
    }
}
