//! # Control law
//!
//! MODEL.md §6, the paper's eq. 7 in its no-collision form eq. 13:
//!
//! ```text
//! u_i =   Σ_{j ∈ P_i}  φ_a'(d_ij) n_ij          pairwise potential (sensing)
//!       + g_i φ_l'(d_il) n_il                   AA only: leader potential
//!       − Σ_{j ∈ C_i}  a_ij (v_i − v_j)         velocity consensus (messages)
//!       − b_i (v_i − v_l)                       AA only: leader velocity
//!       + u_l                                   leader feed-forward
//! ```
//!
//! with `d_ij = ‖x_j − x_i‖_σ`, `n_ij = σ_ε(x_j − x_i)`, `d_il`, `n_il` on the
//! anchor error `x_l + c_a − x_i`. `P_i` is every other agent within the
//! interaction range (physical sensing, independent of the graph); between
//! agents of different alliances only the repulsive part acts by default (a
//! **\[choice\]**, [`BetweenAlliances`]). Obstacles add their force (MODEL.md §8).
//!
//! [`ControlLaw::control`] is the controller of one agent as a pure function
//! of what that agent knows: its own state, the states it senses, the
//! velocities its neighbours sent, and the leader's message if it is an AA.
//! The simulation's right-hand side calls exactly this function for every
//! agent, and so can a process running on one vehicle.

use crate::math::Vector;
use crate::obstacle::Obstacles;
use crate::potential::{LeaderPotential, PairPotential, select_min};

/// Sensed agents per chunk of the pair term (a power of two and a multiple
/// of [`PAIR_LANES`]).
const PAIR_CHUNK: usize = 32;

/// Interleaved partial sums of the pair term (the sum is `((s_0 + s_1) +
/// (s_2 + s_3))` of the sums `s_l` over pairs `k ≡ l mod 4`): four
/// independent additions in flight instead of one chain.
const PAIR_LANES: usize = 4;

/// Which part of φ_a acts between agents of different alliances (a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BetweenAlliances {
    /// Only the repulsive part, `min(φ_a', 0)` (default): alliances avoid
    /// each other without merging into one cluster.
    #[default]
    Repulsive,
    /// The full φ_a, as the paper writes it.
    Full,
}

/// Position and velocity of one agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentState<const D: usize> {
    /// Position `x_i`.
    pub x: Vector<D>,
    /// Velocity `v_i`.
    pub v: Vector<D>,
}

/// What the virtual leader tells an AA: its anchor `x_l + c_a` and `v_l`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderMessage<const D: usize> {
    /// The AA's anchor `x_l + c_a`.
    pub anchor: Vector<D>,
    /// The leader's velocity `v_l`.
    pub v: Vector<D>,
}

/// Another agent as sensed: its position and whether it shares our alliance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensed<const D: usize> {
    /// Position `x_j`.
    pub x: Vector<D>,
    /// Whether `j` is in the same alliance as the sensing agent.
    pub same_alliance: bool,
}

/// The gains and potentials of eq. 13, shared by every agent.
#[derive(Debug, Clone)]
pub struct ControlLaw {
    /// The pairwise potential φ_a.
    pub pair: PairPotential,
    /// The leader potential φ_l.
    pub leader: LeaderPotential,
    /// Velocity-consensus weight `a* = a_ij` (symmetric).
    pub a: f64,
    /// Leader-velocity gain `b* = b_i` of an AA.
    pub b: f64,
    /// What acts between alliances.
    pub between_alliances: BetweenAlliances,
}

impl ControlLaw {
    /// The pair term `φ_a'(d_ij) n_ij` of agent `i` at `x_i` from agent `j` at
    /// `x_j` (zero beyond the range; repulsive only across alliances by default).
    #[inline(always)]
    pub fn pair_force<const D: usize>(&self, x_i: &Vector<D>, x_j: &Vector<D>, same_alliance: bool) -> Vector<D> {
        let z = x_j - x_i;
        let z2 = z.norm_squared();
        let p = &self.pair;
        if z2 >= p.range * p.range {
            return Vector::<D>::zeros();
        }
        // One square root serves both the σ-norm and σ_ε(z) = z / s.
        let s = (1.0 + p.sigma * z2).sqrt();
        let d = z2 / (s + 1.0);
        let phi = if same_alliance || self.between_alliances == BetweenAlliances::Full {
            p.action(d)
        } else {
            p.action_repulsive(d)
        };
        z * (phi / s)
    }

    /// `Σ_k φ_a'(d_k) n_k` over the first `len` relative positions
    /// `z_k = x_j − x_i` (component `c` of `z_k` at `z[c][k]`, `|z_k|²` at
    /// `z2[k]`, all within range; `clip[k]` is `+∞`, or 0 where only the
    /// repulsive part acts), branch-free: the weights by
    /// [`PairPotential::pair_weight`] for the `len` pairs rounded up to
    /// [`PAIR_LANES`] (the extra ones are set to `z = 0` here, so weigh
    /// nothing), then each component summed in [`PAIR_LANES`] interleaved
    /// partial sums `k mod 4`, added pairwise at the end. The order is fixed
    /// by the order of the pairs, so the sum is the same for the same sensed
    /// agents in the same order. Not inlined: the candidate loop that fills
    /// the chunk stays small and keeps its registers.
    #[inline(never)]
    fn pair_forces<const D: usize>(
        &self,
        z: &mut [[f64; PAIR_CHUNK]; D],
        z2: &mut [f64; PAIR_CHUNK],
        clip: &[f64; PAIR_CHUNK],
        len: usize,
    ) -> Vector<D> {
        let p = &self.pair;
        // A multiple of PAIR_LANES, at most PAIR_CHUNK: the loops below then
        // vectorise with no remainder.
        let padded = ((len + PAIR_LANES - 1) & !(PAIR_LANES - 1)).min(PAIR_CHUNK);
        for j in 0..PAIR_LANES - 1 {
            // Up to three lanes past `len` (harmless within a full chunk,
            // whose last group is complete).
            let k = (len + j).min(padded.max(1) - 1);
            if k >= len {
                z2[k] = 0.0;
                for zc in z.iter_mut() {
                    zc[k] = 0.0;
                }
            }
        }
        let mut w = [0.0; PAIR_CHUNK];
        for k in 0..padded {
            w[k] = select_min(p.pair_weight(z2[k]), clip[k]);
        }
        let mut f = Vector::<D>::zeros();
        for c in 0..D {
            let mut acc = [0.0; PAIR_LANES];
            for g in 0..padded / PAIR_LANES {
                for l in 0..PAIR_LANES {
                    let k = g * PAIR_LANES + l;
                    acc[l] += z[c][k] * w[k];
                }
            }
            f[c] = (acc[0] + acc[1]) + (acc[2] + acc[3]);
        }
        f
    }

    /// The control input `u_i` of eq. 13 for one agent.
    ///
    /// `sensed`: every other agent it senses (positions; those beyond range
    /// contribute nothing). `neighbor_velocities`: `v_j` for `j ∈ C_i`.
    /// `leader`: the leader's message, for an AA only. `u_l`: the leader's
    /// acceleration, fed forward by every agent.
    #[inline]
    pub fn control<const D: usize>(
        &self,
        own: &AgentState<D>,
        sensed: impl IntoIterator<Item = Sensed<D>>,
        neighbor_velocities: impl IntoIterator<Item = Vector<D>>,
        leader: Option<&LeaderMessage<D>>,
        u_l: &Vector<D>,
        obstacles: &Obstacles<D>,
    ) -> Vector<D> {
        let mut u = *u_l;
        // Sensed agents go through the pair term in chunks: a straight-line
        // loop over a chunk lets the processor overlap the pairs' square
        // roots, divisions and bump polynomials; the sum stays in order.
        let mut z = [[0.0; PAIR_CHUNK]; D];
        let mut z2 = [0.0; PAIR_CHUNK];
        let mut clip = [0.0; PAIR_CHUNK];
        let mut len = 0;
        let range2 = self.pair.range * self.pair.range;
        // The clip of a pair across alliances: none with the full φ_a.
        let across = if self.between_alliances == BetweenAlliances::Full { f64::INFINITY } else { 0.0 };
        for s in sensed {
            let zk = s.x - own.x;
            let zk2 = zk.norm_squared();
            // Only pairs within range stay in the chunk (beyond, φ_a' = 0);
            // written without a branch, as many candidates are out of range.
            // `len < PAIR_CHUNK` here; the mask tells the compiler so (no
            // bounds checks).
            let k = len & (PAIR_CHUNK - 1);
            for c in 0..D {
                z[c][k] = zk[c];
            }
            z2[k] = zk2;
            // A select on the bits: a branch here mispredicts at alliance borders.
            let same = (s.same_alliance as u64).wrapping_neg();
            clip[k] = f64::from_bits((f64::INFINITY.to_bits() & same) | (across.to_bits() & !same));
            len = k + (zk2 < range2) as usize;
            if len == PAIR_CHUNK {
                u += self.pair_forces(&mut z, &mut z2, &clip, len);
                len = 0;
            }
        }
        if len > 0 {
            u += self.pair_forces(&mut z, &mut z2, &clip, len);
        }
        for v_j in neighbor_velocities {
            u -= (own.v - v_j) * self.a;
        }
        if let Some(m) = leader {
            u += self.leader.force(&(m.anchor - own.x));
            u -= (own.v - m.v) * self.b;
        }
        if !obstacles.list.is_empty() {
            u += obstacles.force(&own.x);
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::potential::{DEFAULT_CAP_EPSILON, LeaderPotentialKind};
    use approx::assert_relative_eq;

    fn law(between: BetweenAlliances) -> ControlLaw {
        ControlLaw {
            pair: PairPotential::new(10.0, 1.0, 0.2, 0.0, 1.0, 10.0, DEFAULT_CAP_EPSILON).unwrap(),
            leader: LeaderPotential::new(LeaderPotentialKind::Sigma, 10.0, 1.0).unwrap(),
            a: 10.0,
            b: 10.0,
            between_alliances: between,
        }
    }

    #[test]
    fn hand_computed_control_of_one_aa() {
        // One AA at the origin with v = (1, 0); one neighbour at (2, 0) with v = (0, 1);
        // the anchor at (0, 1), v_l = (1, 1), u_l = (0.5, 0).
        let l = law(BetweenAlliances::Repulsive);
        let own = AgentState { x: Vector::<2>::zeros(), v: Vector::<2>::new(1.0, 0.0) };
        let sensed = [Sensed { x: Vector::<2>::new(2.0, 0.0), same_alliance: true }];
        let msg = LeaderMessage { anchor: Vector::<2>::new(0.0, 1.0), v: Vector::<2>::new(1.0, 1.0) };
        let u = l.control(
            &own,
            sensed,
            [Vector::<2>::new(0.0, 1.0)],
            Some(&msg),
            &Vector::<2>::new(0.5, 0.0),
            &Obstacles::none(1.0),
        );
        // Pair: d = √5 − 1 < h r2 so ρ = 1; φ' = 10 (1/(√2−1)² − 1/d²); n = (2,0)/√5.
        let r1 = 2f64.sqrt() - 1.0;
        let d = 5f64.sqrt() - 1.0;
        let pair_x = 10.0 * (1.0 / (r1 * r1) - 1.0 / (d * d)) * 2.0 / 5f64.sqrt();
        // Leader: e = (0,1), ‖e‖_σ = √2 − 1, σ_ε(e) = (0,1)/√2, φ_l' = 10 ‖e‖_σ.
        let lead_y = 10.0 * r1 / 2f64.sqrt();
        // Consensus: −10 ((1,0) − (0,1)) = (−10, 10); leader velocity: −10 ((1,0) − (1,1)) = (0, 10).
        assert_relative_eq!(u[0], 0.5 + pair_x - 10.0, max_relative = 1e-14);
        assert_relative_eq!(u[1], lead_y + 10.0 + 10.0, max_relative = 1e-14);
    }

    #[test]
    fn cross_alliance_pairs_only_repel() {
        let x_i = Vector::<2>::zeros();
        let far = Vector::<2>::new(3.0, 0.0); // beyond d_a = 1: attraction inside an alliance
        let near = Vector::<2>::new(0.5, 0.0);
        let rep = law(BetweenAlliances::Repulsive);
        assert!(rep.pair_force(&x_i, &far, true)[0] > 0.0);
        assert_eq!(rep.pair_force(&x_i, &far, false), Vector::<2>::zeros());
        assert!(rep.pair_force(&x_i, &near, false)[0] < 0.0);
        assert_eq!(rep.pair_force(&x_i, &near, false), rep.pair_force(&x_i, &near, true));
        assert!(law(BetweenAlliances::Full).pair_force(&x_i, &far, false)[0] > 0.0);
        // Exactly zero at and beyond the range.
        assert_eq!(rep.pair_force(&x_i, &Vector::<2>::new(10.0, 0.0), true), Vector::<2>::zeros());
    }
}
