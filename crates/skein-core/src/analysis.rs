//! # Graph spectra and the theorems' conditions
//!
//! docs/model.md §3: the connectivity assumption holds iff `La = L + B` is
//! positive definite, `λ_min(La) > 0`; `λ_m = min_t λ_min(La(t))` is the
//! convergence-rate figure of Theorem 3. The algebraic connectivity
//! `λ_2(L)` (second smallest eigenvalue of the Laplacian) is positive iff the
//! communication graph is connected.
//!
//! Eigenvalues come from nalgebra's dense symmetric QR up to
//! [`DENSE_MAX`] agents, above from thick-restart Lanczos on the inverse of
//! a sparse Cholesky factor (shift-invert, [`crate::spectrum`]). Two cases are exact by the graph alone: `xᵀ La x =
//! Σ_{edges} a (x_i − x_j)² + b Σ_{i ∈ W} x_i²` vanishes for the indicator of a
//! component without an AA, so `λ_min(La) = 0` iff some agent has no path to
//! an AA; and `λ_2(L) = 0` iff the graph has more than one component.
//!
//! [`analyze`] gathers what `skein analyze` reports before a run (docs/model.md
//! §3, §6, §8): the spectra, the agents and alliances cut off from every AA,
//! `J(t_0)` and its parts, Theorem 2's dwell bound
//! `τ_d* = min(r_s − r_nb, r_nb − r_a) √σ / (2 √(2 J⁺(t_0)))`, the closest
//! initial pair and its margin over `d_safe`, and the potential's lengths in
//! both units.

use nalgebra::DMatrix;

use crate::energy::{Energy, theorem2_dwell_bound};
use crate::math::vector_at;
use crate::model::Model;
use crate::sigma::length_of_sigma_norm;
use crate::spectrum::{
    LanczosOptions, SparseSymmetric, components, smallest_eigenvalue, smallest_eigenvalue_shift_invert,
};
use crate::topology::{Topology, TopologyMode};

/// Largest `N` solved with the dense solver by [`analyze`] (above: Lanczos).
pub const DENSE_MAX: usize = 2000;

/// Eigenvalues, ascending, of a symmetric `n×n` row-major matrix.
pub fn symmetric_eigenvalues(m: &[f64], n: usize) -> Vec<f64> {
    if n == 0 {
        return Vec::new();
    }
    let a = DMatrix::from_row_slice(n, n, m);
    let mut ev: Vec<f64> = a.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ev
}

/// `λ_min` of a symmetric `n×n` row-major matrix (NaN for `n = 0`).
pub fn lambda_min(m: &[f64], n: usize) -> f64 {
    symmetric_eigenvalues(m, n).first().copied().unwrap_or(f64::NAN)
}

/// How an eigenvalue was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EigenMethod {
    /// Zero by the graph's connectivity alone (see the module docs).
    Graph,
    /// Dense symmetric QR (nalgebra).
    Dense,
    /// Thick-restart Lanczos on the matrix itself ([`crate::spectrum`]).
    Lanczos,
    /// Thick-restart Lanczos on the inverse of a sparse Cholesky factor
    /// (shift-invert, [`crate::spectrum::smallest_eigenvalue_shift_invert`]).
    ShiftInvert,
}

impl EigenMethod {
    /// `graph`, `dense`, `lanczos` or `shift-invert`.
    pub fn as_str(self) -> &'static str {
        match self {
            EigenMethod::Graph => "graph",
            EigenMethod::Dense => "dense",
            EigenMethod::Lanczos => "lanczos",
            EigenMethod::ShiftInvert => "shift-invert",
        }
    }
}

/// An eigenvalue and how far it can be trusted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eigenvalue {
    /// The value.
    pub value: f64,
    /// Lanczos: `‖A y − θ y‖` of its Ritz vector (an eigenvalue lies within
    /// it); 0 for the graph and dense methods.
    pub residual: f64,
    /// Whether Lanczos met its tolerance (always true otherwise).
    pub converged: bool,
    /// The method.
    pub method: EigenMethod,
}

impl Eigenvalue {
    fn exact(value: f64, method: EigenMethod) -> Self {
        Self { value, residual: 0.0, converged: true, method }
    }
}

/// `λ_min(La)`, `La = L + B`, of the active graph with weights `a` and `b`
/// on the AAs; dense up to `dense_max` agents, above by shift-invert Lanczos
/// on the sparse Cholesky factor of `La` (positive definite when every agent
/// is connected to an AA), or by Lanczos on `La` itself should the
/// factorisation fail. NaN for no agents.
pub fn lambda_min_la(
    topology: &Topology,
    a: f64,
    b: f64,
    is_aa: impl Fn(usize) -> bool,
    dense_max: usize,
) -> Eigenvalue {
    let n = topology.len();
    if n == 0 {
        return Eigenvalue::exact(f64::NAN, EigenMethod::Graph);
    }
    if !topology.cut_off_from(&is_aa).is_empty() {
        return Eigenvalue::exact(0.0, EigenMethod::Graph);
    }
    if n <= dense_max {
        return Eigenvalue::exact(lambda_min(&topology.la_matrix(a, b, is_aa), n), EigenMethod::Dense);
    }
    sparse_smallest(&SparseSymmetric::la(topology, a, b, is_aa), 0.0, &[])
}

/// The algebraic connectivity `λ_2(L)` of the active graph with weight `a`;
/// dense up to `dense_max` agents, above by shift-invert Lanczos on `1^⊥`
/// (the factor of `L + σI` with `σ = 10⁻¹⁰ ‖L‖`: far below `λ_2` of a
/// swarm-like graph, and `0.4 λ_2` of a path of 10⁵ agents, whose
/// `(λ_3 + σ)/(λ_2 + σ) ≈ 3` still separates well). `None` below two agents.
pub fn algebraic_connectivity(topology: &Topology, a: f64, dense_max: usize) -> Option<Eigenvalue> {
    let n = topology.len();
    if n < 2 {
        return None;
    }
    if components(topology) > 1 {
        return Some(Eigenvalue::exact(0.0, EigenMethod::Graph));
    }
    let l = SparseSymmetric::laplacian(topology, a);
    if n <= dense_max {
        return Some(Eigenvalue::exact(symmetric_eigenvalues(&l.to_dense(), n)[1], EigenMethod::Dense));
    }
    let one = vec![1.0 / (n as f64).sqrt(); n];
    Some(sparse_smallest(&l, SHIFT * l.norm_bound(), &[one]))
}

/// The relative shift `σ/‖L‖` of [`algebraic_connectivity`].
const SHIFT: f64 = 1e-10;

/// The smallest eigenvalue of `m` on the complement of `deflate`: shift-invert
/// Lanczos with shift `shift`, plain Lanczos where the factorisation fails.
fn sparse_smallest(m: &SparseSymmetric, shift: f64, deflate: &[Vec<f64>]) -> Eigenvalue {
    let opts = LanczosOptions::default();
    let (e, method) = match smallest_eigenvalue_shift_invert(m, shift, deflate, &opts) {
        Some(e) => (e, EigenMethod::ShiftInvert),
        None => (smallest_eigenvalue(m, deflate, &opts), EigenMethod::Lanczos),
    };
    Eigenvalue { value: e.value, residual: e.residual, converged: e.converged, method }
}

/// A length in both units: Euclidean `s` and `‖s‖_σ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Length {
    /// Euclidean.
    pub euclidean: f64,
    /// σ-norm.
    pub sigma: f64,
}

/// The pair potential's lengths (docs/model.md §6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spacing {
    /// Safety distance `d_safe` ↔ `r_0`.
    pub d_safe: Length,
    /// Equilibrium spacing of one pair `d_a` ↔ `r_1` (φ_a' = 0).
    pub d_a: Length,
    /// Where the bump starts, `h r_2` in σ-norm.
    pub bump_start: Length,
    /// Interaction range ↔ `r_2`.
    pub range: Length,
}

/// The closest pair of agents at `t_0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPair {
    /// First agent (0-based).
    pub i: usize,
    /// Second agent (0-based).
    pub j: usize,
    /// Euclidean distance `|x_i − x_j|`.
    pub distance: f64,
    /// `distance − d_safe`: Theorem 2 needs every pair `> 0`.
    pub margin: f64,
}

/// Theorem 2's dwell-time condition (proximity mode).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DwellCheck {
    /// The scenario's `τ_d`.
    pub dwell: f64,
    /// `τ_d* = min(r_s − r_nb, r_nb − r_a) √σ / (2 √(2 J⁺(t_0)))`.
    pub bound: f64,
    /// `τ_d < τ_d*`.
    pub satisfied: bool,
}

/// What [`analyze`] finds at `t_0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Analysis {
    /// Number of agents `N`.
    pub agents: usize,
    /// Active communication edges at `t_0`.
    pub edges: usize,
    /// Stored non-zeros of `La` (`N` + twice the edges).
    pub la_nonzeros: usize,
    /// `λ_min(La)` at `t_0`.
    pub lambda_min_la: Eigenvalue,
    /// `λ_2(L)` at `t_0` (`None` below two agents).
    pub lambda_2: Option<Eigenvalue>,
    /// Agents with no path to any AA (0-based, ascending).
    pub cut_off: Vec<usize>,
    /// Alliances with at least one such agent (0-based, ascending).
    pub cut_off_alliances: Vec<usize>,
    /// `J(t_0)` and its parts.
    pub energy: Energy,
    /// `V_min = Σ_pairs min ψ_ij`.
    pub energy_floor: f64,
    /// `J⁺ = J(t_0) − V_min ≥ 0`.
    pub j_plus: f64,
    /// Theorem 2's dwell condition, in proximity mode.
    pub dwell: Option<DwellCheck>,
    /// The closest initial pair (`None` for one agent).
    pub closest_pair: Option<ClosestPair>,
    /// The potential's lengths.
    pub spacing: Spacing,
}

impl Analysis {
    /// Whether the connectivity assumption holds at `t_0` (`λ_min(La) > 0`).
    pub fn connected_to_aa(&self) -> bool {
        self.cut_off.is_empty() && self.lambda_min_la.value > 0.0
    }

    /// Whether Theorem 2's hypotheses hold: every pair beyond `d_safe` and,
    /// in proximity mode, `τ_d < τ_d*`.
    pub fn theorem2_holds(&self) -> bool {
        self.closest_pair.is_none_or(|c| c.margin > 0.0) && self.dwell.is_none_or(|d| d.satisfied)
    }
}

impl<const D: usize> Model<D> {
    /// `λ_min(La)` of the current graph (dense up to `dense_max` agents).
    pub fn lambda_min_la(&self, dense_max: usize) -> Eigenvalue {
        lambda_min_la(&self.topology, self.law.a, self.law.b, |i| self.structure.is_aa(i), dense_max)
    }
}

/// Analyses `model` at `t_0 = 0`, state `y0`: in proximity mode on the graph
/// sampled from `y0` (the model itself is left as it is).
pub fn analyze<const D: usize>(model: &Model<D>, y0: &[f64]) -> Analysis {
    let mut m = model.clone();
    m.resample_topology(y0);
    let n = m.n();
    let s = &m.structure;
    let is_aa = |i: usize| s.is_aa(i);
    let cut_off = m.topology.cut_off_from(is_aa);
    let mut cut_off_alliances: Vec<usize> = cut_off.iter().map(|&i| s.alliance_of(i)).collect();
    cut_off_alliances.sort_unstable();
    cut_off_alliances.dedup();
    let energy = m.energy(0.0, y0);
    let energy_floor = m.energy_floor();
    let j_plus = (energy.j - energy_floor).max(0.0);
    let p = &m.law.pair;
    let dwell = match m.topology.mode {
        TopologyMode::Fixed => None,
        TopologyMode::Proximity(q) => {
            let bound = theorem2_dwell_bound(q.r_s, q.r_nb, q.r_a, p.sigma, j_plus);
            Some(DwellCheck { dwell: q.dwell, bound, satisfied: q.dwell < bound })
        }
    };
    let mut closest: Option<ClosestPair> = None;
    for i in 0..n {
        let xi = vector_at::<D>(y0, i);
        for j in i + 1..n {
            let d = (vector_at::<D>(y0, j) - xi).norm();
            if closest.is_none_or(|c| d < c.distance) {
                closest = Some(ClosestPair { i, j, distance: d, margin: d - p.d_safe });
            }
        }
    }
    let length = |z: f64| Length { euclidean: length_of_sigma_norm(z, p.sigma), sigma: z };
    let spacing = Spacing {
        d_safe: Length { euclidean: p.d_safe, sigma: p.r0 },
        d_a: length(p.r1),
        bump_start: length(p.h * p.r2),
        range: Length { euclidean: p.range, sigma: p.r2 },
    };
    let edges = m.topology.active_edges().count();
    Analysis {
        agents: n,
        edges,
        la_nonzeros: n + 2 * edges,
        lambda_min_la: m.lambda_min_la(DENSE_MAX),
        lambda_2: algebraic_connectivity(&m.topology, m.law.a, DENSE_MAX),
        cut_off,
        cut_off_alliances,
        energy,
        energy_floor,
        j_plus,
        dwell,
        closest_pair: closest,
        spacing,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::Topology;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    #[test]
    fn path_and_cycle_laplacians_have_known_spectra() {
        // Path P_n: λ_k = 2 − 2 cos(kπ/n); cycle C_n: λ_k = 2 − 2 cos(2kπ/n).
        let n = 7;
        let path: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        let t = Topology::fixed(n, &path).unwrap();
        let ev = symmetric_eigenvalues(&t.la_matrix(1.0, 0.0, |_| false), n);
        let mut want: Vec<f64> = (0..n).map(|k| 2.0 - 2.0 * (k as f64 * PI / n as f64).cos()).collect();
        want.sort_by(f64::total_cmp);
        for (a, b) in ev.iter().zip(&want) {
            assert_relative_eq!(a, b, epsilon = 1e-12);
        }
        let mut cycle = path.clone();
        cycle.push([n - 1, 0]);
        let t = Topology::fixed(n, &cycle).unwrap();
        let ev = symmetric_eigenvalues(&t.la_matrix(1.0, 0.0, |_| false), n);
        let mut want: Vec<f64> = (0..n).map(|k| 2.0 - 2.0 * (2.0 * k as f64 * PI / n as f64).cos()).collect();
        want.sort_by(f64::total_cmp);
        for (a, b) in ev.iter().zip(&want) {
            assert_relative_eq!(a, b, epsilon = 1e-12);
        }
    }

    #[test]
    fn analysis_of_small_cases_by_hand() {
        use crate::math::Vector;
        use crate::test_models::formation::lone_aa;
        // One AA alone: La = [b] = [10]; no pair, no λ_2.
        let (m, y0) =
            lone_aa::<2>(Vector::<2>::new(1.0, 0.0), Vector::<2>::zeros(), Vector::<2>::zeros(), Vector::<2>::zeros());
        let a = analyze(&m, &y0);
        assert_eq!(a.lambda_min_la.value, 10.0);
        assert!(a.lambda_2.is_none() && a.closest_pair.is_none() && a.dwell.is_none());
        assert!(a.connected_to_aa() && a.theorem2_holds());
        // σ = 1: ‖1‖_σ = √2 − 1, ‖10‖_σ = √101 − 1; h r_2 back to Euclidean.
        assert!((a.spacing.d_a.sigma - (2f64.sqrt() - 1.0)).abs() < 1e-15);
        assert!((a.spacing.range.sigma - (101f64.sqrt() - 1.0)).abs() < 1e-13);
        let z = 0.2 * (101f64.sqrt() - 1.0);
        assert!((a.spacing.bump_start.euclidean - (z * (z + 2.0)).sqrt()).abs() < 1e-13);
        // J(t0) of a lone AA at distance 1, at rest, quadratic potential: ½ k_l = 5.
        assert!((a.energy.j - 5.0).abs() < 1e-14);
    }

    #[test]
    fn leader_gain_makes_la_definite() {
        // Star on 4 agents, AA at the centre, a = 1, b = 1: La has λ_min > 0;
        // with the AA cut off from a leaf, λ_min = 0.
        let t = Topology::fixed(4, &[[0, 1], [0, 2], [0, 3]]).unwrap();
        assert!(lambda_min(&t.la_matrix(1.0, 1.0, |i| i == 0), 4) > 0.0);
        let t = Topology::fixed(4, &[[0, 1], [0, 2]]).unwrap();
        assert_relative_eq!(lambda_min(&t.la_matrix(1.0, 1.0, |i| i == 0), 4), 0.0, epsilon = 1e-14);
    }
}
