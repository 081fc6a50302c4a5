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
//! [`ControlLaw::control`] for every agent in a fixed order, and only reads
//! the graph, so it is smooth between the graph switches that the driver
//! ([`crate::simulate`]) stops on.

use crate::control::{AgentState, ControlLaw, LeaderMessage, Sensed};
use crate::integrate::OdeSystem;
use crate::leader::{Leader, LeaderState};
use crate::math::{Vector, set_vector_at, vector_at};
use crate::obstacle::Obstacles;
use crate::structure::Structure;
use crate::topology::Topology;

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
}

impl<const D: usize> Model<D> {
    /// Number of agents `N`.
    pub fn n(&self) -> usize {
        self.structure.len()
    }

    /// The leader's message to agent `i` if it is an AA: anchor `x_l + c_a`, `v_l`.
    #[inline(always)]
    pub fn leader_message(&self, i: usize, l: &LeaderState<D>) -> Option<LeaderMessage<D>> {
        self.structure.is_aa(i).then(|| LeaderMessage { anchor: l.x + self.structure.offset_of(i), v: l.v })
    }

    /// The control input `u_i(t)` of every agent at state `y`, into `u` (flat `N·D`).
    pub fn controls(&self, t: f64, y: &[f64], u: &mut [f64]) {
        let n = self.n();
        let (x, v) = y.split_at(n * D);
        let l = self.leader.state(t);
        for i in 0..n {
            let own = AgentState { x: vector_at::<D>(x, i), v: vector_at::<D>(v, i) };
            let a_i = self.structure.alliance_of(i);
            let sensed = (0..n)
                .filter(move |&j| j != i)
                .map(|j| Sensed { x: vector_at::<D>(x, j), same_alliance: self.structure.alliance_of(j) == a_i });
            let neighbors = self.topology.neighbors(i).map(|j| vector_at::<D>(v, j));
            let msg = self.leader_message(i, &l);
            let u_i = self.law.control(&own, sensed, neighbors, msg.as_ref(), &l.u, &self.obstacles);
            set_vector_at(u, i, &u_i);
        }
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

impl<const D: usize> OdeSystem for Model<D> {
    fn len(&self) -> usize {
        2 * self.n() * D
    }

    /// `ẏ = [v; u(t, x, v)]`.
    fn rhs(&self, t: f64, y: &[f64], dydt: &mut [f64]) {
        let nd = self.n() * D;
        let (dx, du) = dydt.split_at_mut(nd);
        dx.copy_from_slice(&y[nd..]);
        self.controls(t, y, du);
    }
}
