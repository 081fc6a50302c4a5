//! # Energy
//!
//! docs/model.md §8 (the paper's eq. 14–25):
//!
//! ```text
//! V_a = ½ Σ_i Σ_{j≠i} ψ_ij(d_ij)      V_l = Σ_{i ∈ W} φ_l(d_il)
//! H   = ½ Σ_i |v_i − v_l|²            J   = V_a + V_l + H
//! ```
//!
//! `ψ_ij = φ_a` inside a lattice alliance (or between alliances with
//! `between_alliances = "full"`), and the potential of the clipped force
//! otherwise (between alliances, and inside an alliance that flies a shape).
//! A shaped alliance adds its springs ([`crate::shape`]) to `V_a`,
//!
//! ```text
//! V_f = Σ_{edges i–j inside a shaped alliance} ½ k_f |x_j − x_i − (p_j − p_i)|²
//! ```
//!
//! and its AA's `φ_l` is on the error to `x_l + c_a + p_AA`. Failed agents
//! are out of every sum. With symmetric
//! weights and no obstacles, `dJ/dt = −ṽᵀ (La ⊗ I) ṽ ≤ 0` along any solution,
//! for any `u_l` and any dwell-time switching: J never increases.
//!
//! Theorem 2 needs a non-negative energy; [`theorem2_dwell_bound`] evaluates
//! its bound with `J⁺ = J − V_min`, `V_min = Σ_pairs min ψ_ij`.

use crate::control::BetweenAlliances;
use crate::math::vector_at;
use crate::model::Model;
use crate::sigma::sigma_norm_of_squared;

/// The pair sums of [`Model::pair_sums`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct PairSums {
    /// `Σ_{i<j} ψ_ij(d_ij)` over the pairs within range.
    pub v_a: f64,
    /// The smallest squared distance of a pair within range (∞ if none).
    pub min_d2: f64,
}

/// The energy and its parts at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// Pair potential `V_a`.
    pub v_a: f64,
    /// Leader potential `V_l`.
    pub v_l: f64,
    /// Kinetic energy relative to the leader `H`.
    pub h: f64,
    /// `J = V_a + V_l + H`.
    pub j: f64,
}

impl<const D: usize> Model<D> {
    /// `ψ_ij` for a pair at squared Euclidean distance `z2`: φ_a if
    /// `attract` ([`crate::control::ControlLaw::attracts`]), else the
    /// potential of its repulsive part.
    #[inline]
    pub fn pair_energy(&self, z2: f64, attract: bool) -> f64 {
        let p = &self.law.pair;
        if z2 >= p.range * p.range {
            return 0.0;
        }
        let d = sigma_norm_of_squared(z2, p.sigma);
        if attract { p.potential(d) } else { p.potential_repulsive(d) }
    }

    /// `J(t)` and its parts at state `y`.
    pub fn energy(&self, t: f64, y: &[f64]) -> Energy {
        let pairs = self.pair_sums(&y[..self.n() * D]);
        self.energy_with(t, y, pairs.v_a)
    }

    /// The pair sums of one state in one pass over the pairs within range
    /// (failed agents left out): `Σ_{i<j} ψ_ij(d_ij)`, summed in blocks
    /// of agents ([`Model::fold_pairs_in_range`]), and `min_{i<j} |x_i − x_j|²`.
    pub(crate) fn pair_sums(&self, x: &[f64]) -> PairSums {
        let s = &self.structure;
        self.fold_pairs_in_range(
            x,
            || PairSums { v_a: 0.0, min_d2: f64::INFINITY },
            |acc, i, j, z2| {
                if !s.is_failed(i) && !s.is_failed(j) {
                    let a = s.alliance_of(i);
                    acc.v_a += self.pair_energy(z2, self.law.attracts(a == s.alliance_of(j), s.is_shaped(a)));
                    acc.min_d2 = acc.min_d2.min(z2);
                }
            },
            |a, b| PairSums { v_a: a.v_a + b.v_a, min_d2: a.min_d2.min(b.min_d2) },
        )
    }

    /// [`Self::energy`] given the pair potentials' sum `v_pairs` from [`Self::pair_sums`].
    pub(crate) fn energy_with(&self, t: f64, y: &[f64], v_pairs: f64) -> Energy {
        let n = self.n();
        let (x, v) = y.split_at(n * D);
        let l = self.leader.state(t);
        let s = &self.structure;
        let mut v_a = v_pairs;
        let frame = self.frame(&l);
        for [i, j] in self.topology.active_edges().map(|e| e.map(|k| k as usize)) {
            let a = s.alliance_of(i);
            if a == s.alliance_of(j) && s.is_shaped(a) {
                let (Some(p_i), Some(p_j)) = (self.world_slot(i, frame), self.world_slot(j, frame)) else { continue };
                let e = vector_at::<D>(x, j) - vector_at::<D>(x, i) - (p_j - p_i);
                v_a += 0.5 * self.law.k_shape * e.norm_squared();
            }
        }
        let mut v_l = 0.0;
        let mut h = 0.0;
        for i in (0..n).filter(|&i| !s.is_failed(i)) {
            if let Some(m) = self.leader_message(i, &l) {
                v_l += self.law.leader.potential(&(m.anchor - vector_at::<D>(x, i)));
            }
            h += 0.5 * (vector_at::<D>(v, i) - l.v).norm_squared();
        }
        Energy { v_a, v_l, h, j: v_a + v_l + h }
    }

    /// `V_min = Σ_pairs min_z ψ_ij(z)`: `φ_a(r_1)` per pair in one lattice
    /// alliance (every pair across with `between_alliances = "full"`), 0 per
    /// other pair (the springs of a shape are ≥ 0).
    pub fn energy_floor(&self) -> f64 {
        let s = &self.structure;
        let full = self.law.between_alliances == BetweenAlliances::Full;
        let pairs_in = |a: usize| {
            let m = s.alliances()[a].members.len();
            m * m.saturating_sub(1) / 2
        };
        let inside: usize = (0..s.alliances().len()).filter(|&a| !s.is_shaped(a)).map(pairs_in).sum();
        let across = if full {
            s.len() * s.len().saturating_sub(1) / 2 - (0..s.alliances().len()).map(pairs_in).sum::<usize>()
        } else {
            0
        };
        let pairs = inside + across;
        pairs as f64 * self.law.pair.potential_min()
    }
}

/// Theorem 2's dwell bound `τ_d* = min(r_s − r_nb, r_nb − r_a) √σ / (2 √(2 J⁺))`
/// with `J⁺ = J(t_0) − V_min ≥ 0`; infinity when `J⁺ = 0`.
pub fn theorem2_dwell_bound(r_s: f64, r_nb: f64, r_a: f64, sigma: f64, j_plus: f64) -> f64 {
    let gap = (r_s - r_nb).min(r_nb - r_a);
    if j_plus <= 0.0 { f64::INFINITY } else { gap * sigma.sqrt() / (2.0 * (2.0 * j_plus).sqrt()) }
}
