//! # Sparse spectra: thick-restart Lanczos
//!
//! docs/model.md §3: the connectivity assumption is `λ_min(La) > 0` with
//! `La = L + B`, and the algebraic connectivity of the graph is `λ_2(L)`.
//! For large swarms (up to `N = 10⁵` agents and beyond) the dense solver of
//! [`crate::analysis`] is out of reach (`O(N³)` time, `O(N²)` memory); both
//! figures are extreme eigenvalues of a sparse symmetric positive
//! semi-definite matrix, which a Krylov method finds from matrix–vector
//! products alone.
//!
//! [`smallest_eigenvalue`] is the thick-restart Lanczos method (Wu & Simon)
//! with full reorthogonalisation (Gram–Schmidt against every basis vector,
//! repeated when needed, DGKS):
//! with an orthonormal basis `V_m` of the Krylov space and
//! `T_m = V_mᵀ A V_m`, a Ritz pair `(θ, y = V_m s)` of `T_m` has the residual
//! `‖A y − θ y‖ = β_m |s_m|`. After `m` vectors the `keep` smallest Ritz
//! vectors and the residual direction are kept and the space is rebuilt from
//! them, so memory stays at `(m + 1)·N` numbers. The search runs in the
//! orthogonal complement of optional *deflation* vectors: `λ_2(L)` is the
//! smallest eigenvalue of `L` on `1^⊥` (the constant vector spans the null
//! space of a connected graph's Laplacian).
//!
//! What the result guarantees, for a symmetric `A`: `θ` is a Rayleigh
//! quotient, so `θ ≥ λ_min`, and some eigenvalue lies within the returned
//! residual `‖A y − θ y‖` of `θ` (it is computed afresh from the Ritz vector,
//! not taken from the recurrence). Lanczos needs about
//! `sqrt((λ_max − λ_1)/(λ_2 − λ_1))` products per digit, so long thin graphs
//! (a path of `10⁵` agents has `λ_2 ≈ 10⁻⁹`) do not converge within the
//! default budget; the result then says `converged = false`.
//!
//! No crate was used: of the candidates found (`lanczos`, the LOBPCG of
//! `linfa-linalg` on `ndarray`, `scirs2-sparse` inside a large framework),
//! none was established to be both well kept and built on nalgebra 0.35;
//! this module is small and is tested against closed forms and the dense
//! solver.
//!
//! ## References
//! - K. Wu, H. Simon, "Thick-restart Lanczos method for large symmetric
//!   eigenvalue problems", SIAM J. Matrix Anal. Appl. 22 (2000) 602–616,
//!   doi:10.1137/S0895479898334605.
//! - J. W. Daniel, W. B. Gragg, L. Kaufman, G. W. Stewart,
//!   "Reorthogonalization and stable algorithms for updating the Gram–Schmidt
//!   QR factorization", Math. Comp. 30 (1976) 772–795,
//!   doi:10.1090/S0025-5718-1976-0431641-8.
//! - B. N. Parlett, *The Symmetric Eigenvalue Problem*, SIAM 1998, §4.5
//!   (residual bounds), doi:10.1137/1.9781611971163.

use nalgebra::DMatrix;

use crate::topology::Topology;

/// A sparse symmetric matrix in compressed sparse row form.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseSymmetric {
    n: usize,
    offsets: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

impl SparseSymmetric {
    /// `L + diag(d)` of the active graph of `topology` with weight `a` on
    /// every edge: `m_ii = a·deg(i) + d_i`, `m_ij = −a` for an edge `i–j`.
    fn laplacian_plus(topology: &Topology, a: f64, diag: impl Fn(usize) -> f64) -> Self {
        let n = topology.len();
        let mut offsets = Vec::with_capacity(n + 1);
        let mut cols = Vec::new();
        let mut vals = Vec::new();
        offsets.push(0);
        for i in 0..n {
            let mut degree = 0usize;
            let mut placed = false;
            for j in topology.neighbors(i) {
                if j > i && !placed {
                    cols.push(i as u32);
                    vals.push(0.0);
                    placed = true;
                }
                cols.push(j as u32);
                vals.push(-a);
                degree += 1;
            }
            if !placed {
                cols.push(i as u32);
                vals.push(0.0);
            }
            let at = offsets[i] + cols[offsets[i]..].iter().position(|&c| c as usize == i).expect("diagonal placed");
            vals[at] = a * degree as f64 + diag(i);
            offsets.push(cols.len());
        }
        Self { n, offsets, cols, vals }
    }

    /// The Laplacian `L` (`l_ii = Σ_k a_ik`, `l_ij = −a_ij`) of the active
    /// graph, `a_ij = a` on every edge.
    pub fn laplacian(topology: &Topology, a: f64) -> Self {
        Self::laplacian_plus(topology, a, |_| 0.0)
    }

    /// `La = L + B`, `B = diag(b_i)` with `b_i = b` on the AAs, else 0.
    pub fn la(topology: &Topology, a: f64, b: f64, is_aa: impl Fn(usize) -> bool) -> Self {
        Self::laplacian_plus(topology, a, |i| if is_aa(i) { b } else { 0.0 })
    }

    /// Order `n`.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the matrix is `0×0`.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Number of stored entries (the diagonal included).
    pub fn nnz(&self) -> usize {
        self.vals.len()
    }

    /// `y = M x`.
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        for i in 0..self.n {
            let r = self.offsets[i]..self.offsets[i + 1];
            y[i] = self.cols[r.clone()].iter().zip(&self.vals[r]).map(|(&c, &v)| v * x[c as usize]).sum();
        }
    }

    /// Gershgorin's bound `max_i Σ_j |m_ij| ≥ ‖M‖₂`.
    pub fn norm_bound(&self) -> f64 {
        (0..self.n)
            .map(|i| self.vals[self.offsets[i]..self.offsets[i + 1]].iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    }

    /// Whether the breadth-first levels of the matrix's graph stay narrow,
    /// at most `16 √n` rows each (from the first row of each connected
    /// component): true of the graphs of agents in a plane (a level is a ring
    /// about `2π ρ r` wide), whose small separators keep a Cholesky factor
    /// sparse; false of expanders, hypercubes and three-dimensional clouds,
    /// whose factors fill in — where even the fill-reducing ordering costs
    /// seconds at 10⁵ rows. `O(nnz)`.
    pub fn narrow_levels(&self) -> bool {
        let limit = 16.0 * (self.n as f64).sqrt();
        let mut seen = vec![false; self.n];
        let (mut current, mut next) = (Vec::new(), Vec::new());
        for start in 0..self.n {
            if seen[start] {
                continue;
            }
            seen[start] = true;
            current.clear();
            current.push(start as u32);
            while !current.is_empty() {
                if current.len() as f64 > limit {
                    return false;
                }
                for &i in &current {
                    for &j in &self.cols[self.offsets[i as usize]..self.offsets[i as usize + 1]] {
                        if !seen[j as usize] {
                            seen[j as usize] = true;
                            next.push(j);
                        }
                    }
                }
                std::mem::swap(&mut current, &mut next);
                next.clear();
            }
        }
        true
    }

    /// The dense row-major matrix (for small `n` and tests).
    pub fn to_dense(&self) -> Vec<f64> {
        let mut m = vec![0.0; self.n * self.n];
        for i in 0..self.n {
            for k in self.offsets[i]..self.offsets[i + 1] {
                m[i * self.n + self.cols[k] as usize] = self.vals[k];
            }
        }
        m
    }
}

/// Options of [`smallest_eigenvalue`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LanczosOptions {
    /// Basis size `m` before a restart (default 40).
    pub basis: usize,
    /// Ritz vectors kept at a restart (default 12).
    pub keep: usize,
    /// Stop when `‖A y − θ y‖ ≤ tol · ‖A‖` (Gershgorin bound; default 1e-10).
    pub tol: f64,
    /// Budget of matrix–vector products (default 20,000; one more computes
    /// the final residual).
    pub max_products: usize,
    /// Seed of the start vector (default 1).
    pub seed: u64,
}

impl Default for LanczosOptions {
    fn default() -> Self {
        Self { basis: 40, keep: 12, tol: 1e-10, max_products: 20_000, seed: 1 }
    }
}

/// An eigenvalue estimate with what certifies it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EigenEstimate {
    /// The Ritz value `θ` (a Rayleigh quotient: `θ ≥ λ_min` on the searched space).
    pub value: f64,
    /// `‖A y − θ y‖` of its unit Ritz vector: an eigenvalue lies within it of `θ`.
    pub residual: f64,
    /// Whether the residual met the tolerance.
    pub converged: bool,
    /// Matrix–vector products used.
    pub products: usize,
}

/// Dot product.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `w ← w − c v` with `c = v·w`; returns `c`.
fn project_out(w: &mut [f64], v: &[f64]) -> f64 {
    let c = dot(v, w);
    w.iter_mut().zip(v).for_each(|(wi, vi)| *wi -= c * vi);
    c
}

/// Makes `w` orthogonal to the unit `deflate` vectors and the orthonormal
/// `basis` (`h.len()` contiguous vectors of `w.len()`), adding the basis
/// coefficients into `h`. First the last two basis vectors (the Lanczos
/// three-term recurrence: they hold nearly all of `w`), then one
/// Gram–Schmidt pass over everything, repeated once when that pass removed
/// more than `1 − 1/√2` of what was left (the DGKS criterion). The deflation
/// vectors are in every full pass: a component along one left at rounding
/// level would grow by `1/β` when `w` is normalised.
fn orthogonalise(w: &mut [f64], deflate: &[Vec<f64>], basis: &[f64], h: &mut [f64]) {
    let n = w.len();
    let count = h.len();
    for k in count.saturating_sub(2)..count {
        h[k] += project_out(w, &basis[k * n..(k + 1) * n]);
    }
    let mut before = dot(w, w);
    for _ in 0..2 {
        for d in deflate {
            project_out(w, d);
        }
        for (k, v) in basis.chunks_exact(n).enumerate() {
            h[k] += project_out(w, v);
        }
        let after = dot(w, w);
        if after > 0.5 * before {
            break;
        }
        before = after;
    }
}

/// How the stopping tolerance of [`lanczos`] scales.
#[derive(Debug, Clone, Copy)]
enum Scale {
    /// Relative to a bound on the operator's norm (`‖A y − θ y‖ ≤ tol·‖A‖`).
    Norm(f64),
    /// Relative to the Ritz value itself (`‖M y − μ y‖ ≤ tol·|μ|`): for the
    /// inverse operator of [`smallest_eigenvalue_shift_invert`], whose norm
    /// is the very `1/(λ_min + σ)` being sought.
    Ritz,
}

/// What [`lanczos`] ends with: the unit Ritz vector of the smallest Ritz
/// value, the operator products used, and whether the space became invariant.
struct Ritz {
    y: Vec<f64>,
    products: usize,
    invariant: bool,
}

/// The unit Ritz vector of the smallest eigenvalue of the symmetric operator
/// `op` (`op(x, y)` sets `y = M x`, order `n`) on the orthogonal complement of
/// `deflate`, by thick-restart Lanczos with full reorthogonalisation; `None`
/// for an empty search space.
fn lanczos(
    n: usize,
    mut op: impl FnMut(&[f64], &mut [f64]),
    scale: Scale,
    deflate: &[Vec<f64>],
    opts: &LanczosOptions,
) -> Option<Ritz> {
    let dim = n.saturating_sub(deflate.len());
    if dim == 0 {
        return None;
    }
    let m = opts.basis.clamp(2, dim.max(2)).min(dim);
    let keep = opts.keep.clamp(1, m.saturating_sub(1).max(1));
    // The basis: m + 1 vectors of length n, each contiguous.
    let mut v = vec![0.0; (m + 1) * n];
    let mut w = vec![0.0; n];
    let mut h = vec![0.0; m + 1];
    let mut t = DMatrix::<f64>::zeros(m, m);
    let mut products = 0usize;
    // The largest |α_j| seen: a lower bound on ‖M‖ for the invariance test
    // when no bound is known beforehand.
    let mut seen_norm = 0.0f64;

    // A deterministic start vector with every eigencomponent present (a.s.).
    let mut state = opts.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for x in v[..n].iter_mut() {
        // xorshift64*
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        *x = (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
    }
    orthogonalise(&mut v[..n], deflate, &[], &mut []);
    let norm = dot(&v[..n], &v[..n]).sqrt();
    v[..n].iter_mut().for_each(|x| *x /= norm);

    let mut k = 0; // Ritz vectors kept from the last restart
    loop {
        let mut beta = 0.0;
        let mut top = m;
        for j in k..m {
            op(&v[j * n..(j + 1) * n], &mut w);
            products += 1;
            h[..=j].iter_mut().for_each(|x| *x = 0.0);
            orthogonalise(&mut w, deflate, &v[..(j + 1) * n], &mut h[..=j]);
            for i in 0..=j {
                t[(i, j)] = h[i];
                t[(j, i)] = h[i];
            }
            seen_norm = seen_norm.max(h[j].abs());
            let norm_scale = match scale {
                Scale::Norm(s) => s,
                Scale::Ritz => seen_norm,
            };
            beta = dot(&w, &w).sqrt();
            if beta <= 1e-14 * norm_scale.max(f64::MIN_POSITIVE) {
                // An invariant subspace: the Ritz values of T_{j+1} are exact.
                top = j + 1;
                beta = 0.0;
                break;
            }
            let next = &mut v[(j + 1) * n..(j + 2) * n];
            next.iter_mut().zip(&w).for_each(|(x, wi)| *x = wi / beta);
            if products >= opts.max_products {
                top = j + 1;
                break;
            }
            // Shift-invert converges in a few products, each a solve: test
            // at every step rather than only when the basis is full.
            if matches!(scale, Scale::Ritz) && j + 1 < m && smallest_ritz(&t, j + 1, beta).converged(opts.tol) {
                top = j + 1;
                break;
            }
        }
        let tm = t.view((0, 0), (top, top)).into_owned();
        let eig = tm.symmetric_eigen();
        let mut order: Vec<usize> = (0..top).collect();
        order.sort_by(|&p, &q| eig.eigenvalues[p].total_cmp(&eig.eigenvalues[q]));
        let s0 = order[0];
        let estimate = (beta * eig.eigenvectors[(top - 1, s0)]).abs();
        let tol = match scale {
            Scale::Norm(s) => opts.tol * s,
            Scale::Ritz => opts.tol * eig.eigenvalues[s0].abs(),
        };
        if estimate <= tol || beta == 0.0 || products >= opts.max_products {
            let mut y = vec![0.0; n];
            for i in 0..top {
                let c = eig.eigenvectors[(i, s0)];
                y.iter_mut().zip(&v[i * n..(i + 1) * n]).for_each(|(yi, vi)| *yi += c * vi);
            }
            let ny = dot(&y, &y).sqrt();
            y.iter_mut().for_each(|x| *x /= ny);
            return Some(Ritz { y, products, invariant: beta == 0.0 });
        }
        // Thick restart: V_k ← V_m S_k, v_k ← v_{m+1}; T_k = diag(θ), arrow β s_m.
        let kept: Vec<usize> = order[..keep].to_vec();
        let mut fresh = vec![0.0; keep * n];
        for (c, &s) in kept.iter().enumerate() {
            let out = &mut fresh[c * n..(c + 1) * n];
            for i in 0..top {
                let coeff = eig.eigenvectors[(i, s)];
                out.iter_mut().zip(&v[i * n..(i + 1) * n]).for_each(|(o, vi)| *o += coeff * vi);
            }
        }
        v.copy_within(m * n..(m + 1) * n, keep * n);
        v[..keep * n].copy_from_slice(&fresh);
        t.fill(0.0);
        for (c, &s) in kept.iter().enumerate() {
            t[(c, c)] = eig.eigenvalues[s];
        }
        k = keep;
    }
}

/// The smallest Ritz value `μ` of the leading `top × top` block of `t` and
/// Lanczos's estimate `β |s_top|` of its residual.
struct RitzEstimate {
    value: f64,
    residual: f64,
}

impl RitzEstimate {
    /// `β |s_top| ≤ tol |μ|` (the test of [`Scale::Ritz`]).
    fn converged(&self, tol: f64) -> bool {
        self.residual <= tol * self.value.abs()
    }
}

fn smallest_ritz(t: &DMatrix<f64>, top: usize, beta: f64) -> RitzEstimate {
    let eig = t.view((0, 0), (top, top)).into_owned().symmetric_eigen();
    let s0 = (0..top).min_by(|&p, &q| eig.eigenvalues[p].total_cmp(&eig.eigenvalues[q])).unwrap_or(0);
    RitzEstimate { value: eig.eigenvalues[s0], residual: (beta * eig.eigenvectors[(top - 1, s0)]).abs() }
}

/// The Rayleigh quotient `θ = yᵀ A y` of the unit `y` and its residual
/// `‖A y − θ y‖`, computed afresh (one product).
fn rayleigh(a: &SparseSymmetric, y: &[f64]) -> (f64, f64) {
    let mut w = vec![0.0; y.len()];
    a.mul(y, &mut w);
    let theta = dot(y, &w);
    let residual = w.iter().zip(y).map(|(wi, yi)| (wi - theta * yi).powi(2)).sum::<f64>().sqrt();
    (theta, residual)
}

/// The smallest eigenvalue of the symmetric `a` on the orthogonal complement
/// of `deflate` (orthonormal vectors of length `a.len()`), by thick-restart
/// Lanczos with full reorthogonalisation. NaN for an empty search space.
pub fn smallest_eigenvalue(a: &SparseSymmetric, deflate: &[Vec<f64>], opts: &LanczosOptions) -> EigenEstimate {
    let scale = a.norm_bound().max(f64::MIN_POSITIVE);
    let Some(ritz) = lanczos(a.len(), |x, y| a.mul(x, y), Scale::Norm(scale), deflate, opts) else {
        return EigenEstimate { value: f64::NAN, residual: f64::NAN, converged: false, products: 0 };
    };
    let (value, residual) = rayleigh(a, &ritz.y);
    let converged = residual <= 10.0 * opts.tol * scale || ritz.invariant;
    EigenEstimate { value, residual, converged, products: ritz.products + 1 }
}

/// Largest size of the Cholesky factor, in stored numbers per stored entry
/// of the matrix, for which [`smallest_eigenvalue_shift_invert`] factorises
/// (4.5 for the plane graph of `cargo bench -p skein-core --bench spectrum`).
pub const FILL_LIMIT: usize = 40;

/// The smallest eigenvalue of the symmetric `a` on the orthogonal complement
/// of `deflate`, by Lanczos on the inverse `M = −(A + σ I)⁻¹` (shift-invert):
/// the eigenvalues `λ` of `A` become `−1/(λ + σ)`, and the smallest of `A`,
/// the hardest to separate for Lanczos on `A` itself (its gap to the next is
/// tiny against `‖A‖`), becomes the best separated of `M`. Each product is
/// one solve with the sparse Cholesky factor `(A + σI) = L Lᵀ` (`faer`,
/// fill-reducing AMD ordering), computed once. The value returned is the
/// Rayleigh quotient `yᵀ A y` of the Ritz vector and the residual
/// `‖A y − θ y‖` is computed with `A` itself, so both certify the result as
/// [`smallest_eigenvalue`]'s do. `EigenEstimate::products` counts the solves.
///
/// `σ ≥ 0` must make `A + σI` positive definite on the whole space: for a
/// Laplacian (singular along `1`, which `deflate` removes) any small `σ > 0`
/// does. `None` where the factor would fill in — the graph's levels are
/// wide ([`SparseSymmetric::narrow_levels`]) or the factor would hold more
/// than [`FILL_LIMIT`] numbers per entry of `A` — or the factorisation fails
/// (not positive definite); NaN for an empty search space.
pub fn smallest_eigenvalue_shift_invert(
    a: &SparseSymmetric,
    shift: f64,
    deflate: &[Vec<f64>],
    opts: &LanczosOptions,
) -> Option<EigenEstimate> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::sparse::linalg::cholesky::factorize_symbolic_cholesky;
    use faer::sparse::{SparseColMat, Triplet};
    use faer::{Conj, MatMut, Par, Side};
    let n = a.len();
    if n.saturating_sub(deflate.len()) == 0 {
        return Some(EigenEstimate { value: f64::NAN, residual: f64::NAN, converged: false, products: 0 });
    }
    if !a.narrow_levels() {
        return None;
    }
    // The lower triangle (the only side the factorisation reads), shifted.
    let mut lower = Vec::with_capacity(a.nnz() / 2 + n);
    for i in 0..n {
        for k in a.offsets[i]..a.offsets[i + 1] {
            let j = a.cols[k] as usize;
            if j <= i {
                lower.push(Triplet::new(i, j, a.vals[k] + if i == j { shift } else { 0.0 }));
            }
        }
    }
    let m = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &lower).ok()?;
    drop(lower);
    let symbolic =
        factorize_symbolic_cholesky(m.symbolic(), Side::Lower, Default::default(), Default::default()).ok()?;
    if symbolic.len_val() > FILL_LIMIT * a.nnz() {
        return None;
    }
    let mut values = vec![0.0; symbolic.len_val()];
    let mut scratch =
        MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())).ok()?;
    let llt = symbolic
        .factorize_numeric_llt(
            &mut values,
            m.as_ref(),
            Side::Lower,
            Default::default(),
            Par::Seq,
            MemStack::new(&mut scratch),
            Default::default(),
        )
        .ok()?;
    let mut scratch = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq)).ok()?;
    let solve = |x: &[f64], y: &mut [f64]| {
        y.copy_from_slice(x);
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(y, n, 1),
            Par::Seq,
            MemStack::new(&mut scratch),
        );
        y.iter_mut().for_each(|v| *v = -*v);
    };
    let ritz = lanczos(n, solve, Scale::Ritz, deflate, opts)?;
    let (value, residual) = rayleigh(a, &ritz.y);
    let converged = residual <= 10.0 * opts.tol * a.norm_bound().max(f64::MIN_POSITIVE) || ritz.invariant;
    Some(EigenEstimate { value, residual, converged, products: ritz.products })
}

/// The number of connected components of the active graph.
pub fn components(topology: &Topology) -> usize {
    let n = topology.len();
    let mut seen = vec![false; n];
    let mut stack = Vec::new();
    let mut count = 0;
    for s in 0..n {
        if seen[s] {
            continue;
        }
        count += 1;
        seen[s] = true;
        stack.push(s);
        while let Some(i) = stack.pop() {
            for j in topology.neighbors(i) {
                if !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::symmetric_eigenvalues;
    use std::f64::consts::PI;

    fn path(n: usize) -> Topology {
        let e: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        Topology::fixed(n, &e).unwrap()
    }

    #[test]
    fn csr_matches_the_dense_la() {
        let t = Topology::fixed(5, &[[0, 1], [0, 2], [0, 3], [1, 3], [2, 3], [3, 4]]).unwrap();
        let s = SparseSymmetric::la(&t, 10.0, 10.0, |i| i == 0);
        assert_eq!(s.to_dense(), t.la_matrix(10.0, 10.0, |i| i == 0));
        assert_eq!(s.nnz(), 5 + 2 * 6);
        // Row of agent 4 (0-based 3): degree 4, |40| + 4·|−10|.
        assert_eq!(s.norm_bound(), 80.0);
    }

    #[test]
    fn an_exhausted_budget_is_reported() {
        // P_2000: λ_2 ≈ 2.5e-6 against ‖L‖ ≈ 4; 200 products are far too few.
        let n = 2000;
        let l = SparseSymmetric::laplacian(&path(n), 1.0);
        let one = vec![1.0 / (n as f64).sqrt(); n];
        let e = smallest_eigenvalue(&l, &[one], &LanczosOptions { max_products: 200, ..Default::default() });
        assert!(!e.converged, "{e:?}");
        let want = 2.0 - 2.0 * (PI / n as f64).cos();
        // Still a Rayleigh quotient on 1^⊥ (≥ λ_2), and the residual is honest:
        // an eigenvalue lies within it, so it cannot be below |θ − λ_2| unless
        // another eigenvalue (λ_3 = 4λ_2 …) is closer.
        assert!(e.value >= want * (1.0 - 1e-9) && e.residual > 1e-10, "{e:?}");
        assert!(e.products <= 201);
    }

    #[test]
    fn path_lambda_2_against_the_closed_form() {
        // Path P_n: λ_k = 2 − 2 cos(kπ/n); λ_2 on 1^⊥ is k = 1.
        let n = 60;
        let l = SparseSymmetric::laplacian(&path(n), 1.0);
        let one = vec![1.0 / (n as f64).sqrt(); n];
        let e = smallest_eigenvalue(&l, &[one], &LanczosOptions::default());
        let want = 2.0 - 2.0 * (PI / n as f64).cos();
        assert!(e.converged, "{e:?}");
        assert!((e.value - want).abs() < 1e-10, "{} vs {want}", e.value);
        let dense = symmetric_eigenvalues(&l.to_dense(), n);
        assert!((dense[1] - want).abs() < 1e-12);
    }
}
