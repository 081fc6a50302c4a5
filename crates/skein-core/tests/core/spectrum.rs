//! Spectra against hand-computed cases (path, cycle, star, complete graph,
//! hypercube), and the sparse methods (Lanczos, shift-invert Lanczos)
//! against the dense solver and each other on random and plane graphs.

use std::f64::consts::PI;

use skein_core::analysis::{EigenMethod, algebraic_connectivity, lambda_min_la, symmetric_eigenvalues};
use skein_core::initial::Uniform;
use skein_core::spectrum::{LanczosOptions, SparseSymmetric, smallest_eigenvalue, smallest_eigenvalue_shift_invert};
use skein_core::topology::{Topology, random_geometric};

fn path(n: usize) -> Vec<[usize; 2]> {
    (0..n - 1).map(|i| [i, i + 1]).collect()
}

fn cycle(n: usize) -> Vec<[usize; 2]> {
    let mut e = path(n);
    e.push([n - 1, 0]);
    e
}

fn star(n: usize) -> Vec<[usize; 2]> {
    (1..n).map(|i| [0, i]).collect()
}

/// The edges of the hypercube `Q_bits`: agents that differ in one bit.
fn hypercube(bits: usize) -> Vec<[usize; 2]> {
    let n = 1usize << bits;
    (0..n).flat_map(|i| (0..bits).map(move |b| [i, i ^ (1 << b)])).filter(|[i, j]| i < j).collect()
}

fn complete(n: usize) -> Vec<[usize; 2]> {
    (0..n).flat_map(|i| (i + 1..n).map(move |j| [i, j])).collect()
}

/// `λ_2` by the dense solver (`dense_max = usize::MAX`) and by a sparse
/// method (`dense_max = 0`).
fn both_lambda_2(t: &Topology, a: f64) -> (f64, f64) {
    let dense = algebraic_connectivity(t, a, usize::MAX).unwrap();
    let sparse = algebraic_connectivity(t, a, 0).unwrap();
    assert_eq!(dense.method, EigenMethod::Dense);
    assert!(matches!(sparse.method, EigenMethod::Lanczos | EigenMethod::ShiftInvert), "{sparse:?}");
    assert!(sparse.converged, "{sparse:?}");
    (dense.value, sparse.value)
}

#[test]
fn known_algebraic_connectivities() {
    // (graph, n, closed-form λ_2 of the unit-weight Laplacian)
    let cases: Vec<(&str, Vec<[usize; 2]>, usize, f64)> = vec![
        ("path", path(40), 40, 2.0 - 2.0 * (PI / 40.0).cos()),
        ("cycle", cycle(41), 41, 2.0 - 2.0 * (2.0 * PI / 41.0).cos()),
        // Star S_n: 0, 1 (n − 2 times), n.
        ("star", star(30), 30, 1.0),
        // Complete K_n: 0, n (n − 1 times).
        ("complete", complete(25), 25, 25.0),
    ];
    for (name, edges, n, want) in cases {
        let t = Topology::fixed(n, &edges).unwrap();
        // Weights scale the spectrum: a = 10 gives 10 λ.
        let (dense, sparse) = both_lambda_2(&t, 10.0);
        assert!((dense - 10.0 * want).abs() < 1e-10 * want.max(1.0), "{name}: dense {dense} vs {}", 10.0 * want);
        assert!((sparse - 10.0 * want).abs() < 1e-8 * want.max(1.0), "{name}: lanczos {sparse} vs {}", 10.0 * want);
    }
    // The whole spectra of the dense solver too.
    let t = Topology::fixed(6, &star(6)).unwrap();
    let ev = symmetric_eigenvalues(&t.la_matrix(1.0, 0.0, |_| false), 6);
    for (got, want) in ev.iter().zip([0.0, 1.0, 1.0, 1.0, 1.0, 6.0]) {
        assert!((got - want).abs() < 1e-12, "{ev:?}");
    }
}

#[test]
fn known_lambda_min_of_la() {
    // Path with the AA at one end, a = b = 1: La = tridiag(−1, 2, −1) with a
    // last diagonal entry 1, eigenvalues 2 − 2 cos((2k − 1)π/(2n + 1)).
    let n = 50;
    let t = Topology::fixed(n, &path(n)).unwrap();
    let want = 2.0 - 2.0 * (PI / (2.0 * n as f64 + 1.0)).cos();
    let dense = lambda_min_la(&t, 1.0, 1.0, |i| i == 0, usize::MAX);
    let sparse = lambda_min_la(&t, 1.0, 1.0, |i| i == 0, 0);
    assert_eq!(dense.method, EigenMethod::Dense);
    assert!((dense.value - want).abs() < 1e-13, "{} vs {want}", dense.value);
    assert!(sparse.converged && (sparse.value - want).abs() < 1e-10, "{sparse:?} vs {want}");
    // Complete graph with every agent an AA: La = L + b I, λ_min = b.
    let t = Topology::fixed(20, &complete(20)).unwrap();
    let e = lambda_min_la(&t, 3.0, 0.5, |_| true, 0);
    assert!((e.value - 0.5).abs() < 1e-10, "{e:?}");
    // An agent cut off from the AA: exactly 0, by the graph alone.
    let t = Topology::fixed(4, &[[0, 1], [1, 2]]).unwrap();
    let e = lambda_min_la(&t, 1.0, 1.0, |i| i == 0, usize::MAX);
    assert_eq!((e.value, e.method), (0.0, EigenMethod::Graph));
    // A disconnected graph: λ_2 = 0 by the graph alone.
    let e = algebraic_connectivity(&t, 1.0, usize::MAX).unwrap();
    assert_eq!((e.value, e.method), (0.0, EigenMethod::Graph));
}

/// A connected random graph: a random tree plus `extra` random edges.
fn random_graph(rng: &mut Uniform, n: usize, extra: usize) -> Topology {
    let mut seen = std::collections::HashSet::new();
    let mut edges = Vec::new();
    for i in 1..n {
        let p = (rng.unit() * i as f64) as usize;
        seen.insert([p, i]);
        edges.push([p, i]);
    }
    while edges.len() < n - 1 + extra {
        let i = (rng.unit() * n as f64) as usize;
        let j = (rng.unit() * n as f64) as usize;
        let key = [i.min(j), i.max(j)];
        if i != j && seen.insert(key) {
            edges.push(key);
        }
    }
    Topology::fixed(n, &edges).unwrap()
}

#[test]
fn lanczos_agrees_with_the_dense_solver_on_random_graphs() {
    let mut rng = Uniform::new(42);
    for case in 0..12 {
        let n = 30 + 40 * case;
        let t = random_graph(&mut rng, n, n / 2 + case * 20);
        let aas: Vec<bool> = (0..n).map(|i| i % (7 + case) == 0).collect();
        let dense = lambda_min_la(&t, 10.0, 10.0, |i| aas[i], usize::MAX);
        let sparse = lambda_min_la(&t, 10.0, 10.0, |i| aas[i], 0);
        assert!(sparse.converged, "case {case}: {sparse:?}");
        assert!(
            (dense.value - sparse.value).abs() <= 1e-8 * dense.value.max(1e-3),
            "case {case} (n = {n}): λ_min(La) dense {} lanczos {}",
            dense.value,
            sparse.value
        );
        // The Ritz value is a Rayleigh quotient: never below λ_min (to rounding).
        assert!(sparse.value >= dense.value - 1e-10);
        let (d2, s2) = both_lambda_2(&t, 10.0);
        assert!((d2 - s2).abs() <= 1e-8 * d2.max(1e-3), "case {case}: λ_2 dense {d2} lanczos {s2}");
    }
}

#[test]
fn hypercube_of_131072_agents() {
    // Q_17: 2^17 agents, each linked to the 17 that differ in one bit. Its
    // Laplacian has the eigenvalues 2k, k = 0..=17, so λ_2 = 2 (a = 1).
    let bits = 17;
    let n = 1usize << bits;
    let edges = hypercube(bits);
    let t = Topology::fixed(n, &edges).unwrap();
    let l2 = algebraic_connectivity(&t, 1.0, 0).unwrap();
    assert_eq!(l2.method, EigenMethod::Lanczos);
    assert!(l2.converged && (l2.value - 2.0).abs() < 1e-8, "{l2:?}");
    // One AA: λ_min(La) is certified by its residual, and Ritz values from
    // another start vector agree.
    let la = SparseSymmetric::la(&t, 1.0, 1.0, |i| i == 0);
    let e1 = smallest_eigenvalue(&la, &[], &LanczosOptions::default());
    let e2 = smallest_eigenvalue(&la, &[], &LanczosOptions { seed: 7, ..Default::default() });
    assert!(e1.converged && e2.converged, "{e1:?} {e2:?}");
    assert!(e1.value > 0.0 && e1.value < 2.0, "{e1:?}");
    assert!((e1.value - e2.value).abs() < 1e-8 * e1.value, "{e1:?} {e2:?}");
}

#[test]
fn dense_spectrum_of_2000_agents() {
    // The largest N the analysis solves densely: the cycle C_2000, every
    // eigenvalue against 2 − 2 cos(2πk/n) (double for 0 < k < n/2).
    let n = 2000;
    let t = Topology::fixed(n, &cycle(n)).unwrap();
    let ev = symmetric_eigenvalues(&t.la_matrix(1.0, 0.0, |_| false), n);
    let mut want: Vec<f64> = (0..n).map(|k| 2.0 - 2.0 * (2.0 * PI * k as f64 / n as f64).cos()).collect();
    want.sort_by(f64::total_cmp);
    let worst = ev.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-12, "largest error {worst:e}");
}

/// A plane graph like a swarm's: density `1/1.44` per unit area, linked
/// below 2.8 (mean degree about 17).
fn plane_graph(n: usize, seed: u64) -> Topology {
    random_geometric(n, 1.0 / 1.44, 2.8, seed).unwrap()
}

#[test]
fn shift_invert_agrees_with_the_dense_solver_and_lanczos_on_plane_graphs() {
    let mut compared = 0;
    for (case, n) in [200, 700, 1900].into_iter().enumerate() {
        let t = plane_graph(n, case as u64);
        let aas = |i: usize| i.is_multiple_of(100);
        if !t.cut_off_from(aas).is_empty() {
            continue;
        }
        compared += 1;
        let la = SparseSymmetric::la(&t, 10.0, 10.0, aas);
        assert!(la.narrow_levels(), "n = {n}");
        let dense = lambda_min_la(&t, 10.0, 10.0, aas, usize::MAX).value;
        let inverted = smallest_eigenvalue_shift_invert(&la, 0.0, &[], &LanczosOptions::default()).unwrap();
        let direct = smallest_eigenvalue(&la, &[], &LanczosOptions::default());
        assert!(inverted.converged && direct.converged, "{inverted:?} {direct:?}");
        for (name, e) in [("shift-invert", inverted), ("lanczos", direct)] {
            assert!((e.value - dense).abs() <= 1e-8 * dense, "n = {n}: {name} {} vs dense {dense}", e.value);
            // A Rayleigh quotient of La: never below λ_min (to the rounding
            // of both, ε ‖La‖).
            assert!(e.value >= dense - 1e-12 * la.norm_bound(), "n = {n}: {name} {e:?} vs {dense}");
        }
        // Far fewer products, each a solve.
        assert!(inverted.products * 5 < direct.products, "{inverted:?} {direct:?}");
    }
    // The seeds give graphs connected to their AAs: the loop never skips them all.
    assert!(compared >= 2, "{compared} graphs compared");
}

#[test]
fn shift_invert_agrees_with_lanczos_on_a_plane_graph_of_8000_agents() {
    let t = plane_graph(8000, 9);
    let aas = |i: usize| i.is_multiple_of(1000);
    assert!(t.cut_off_from(aas).is_empty());
    let la = SparseSymmetric::la(&t, 10.0, 10.0, aas);
    let fast = lambda_min_la(&t, 10.0, 10.0, aas, 0);
    let direct = smallest_eigenvalue(&la, &[], &LanczosOptions::default());
    assert_eq!(fast.method, EigenMethod::ShiftInvert);
    assert!(fast.converged && direct.converged, "{fast:?} {direct:?}");
    assert!((fast.value - direct.value).abs() <= 1e-8 * direct.value, "{fast:?} {direct:?}");
    let l2 = algebraic_connectivity(&t, 10.0, 0).unwrap();
    let l = SparseSymmetric::laplacian(&t, 10.0);
    let one = vec![1.0 / 8000f64.sqrt(); 8000];
    let direct = smallest_eigenvalue(&l, &[one], &LanczosOptions::default());
    assert_eq!(l2.method, EigenMethod::ShiftInvert);
    assert!((l2.value - direct.value).abs() <= 1e-8 * direct.value, "{l2:?} {direct:?}");
}

#[test]
fn lambda_2_of_a_path_of_100000_agents_by_shift_invert() {
    // P_n: λ_2 = 2 − 2 cos(π/n) ≈ 9.87e-10 against ‖L‖ ≈ 4, out of reach of
    // Lanczos on L (√(4/λ_2) ≈ 6·10⁴ products per digit), a few solves of
    // the tridiagonal factor here.
    let n = 100_000;
    let t = Topology::fixed(n, &path(n)).unwrap();
    let l2 = algebraic_connectivity(&t, 1.0, 0).unwrap();
    let want = 2.0 - 2.0 * (PI / n as f64).cos();
    assert_eq!(l2.method, EigenMethod::ShiftInvert);
    assert!(l2.converged, "{l2:?}");
    assert!((l2.value - want).abs() <= 1e-6 * want, "{} vs {want}", l2.value);
}

#[test]
fn graphs_that_fill_in_keep_plain_lanczos() {
    // The hypercube Q_13 (8192 agents): its breadth-first levels are the
    // binomial coefficients, up to C(13, 6) = 1716 wide against
    // 16 √8192 ≈ 1448: refused, and Lanczos finds λ_2 = 2 as before.
    let bits = 13;
    let n = 1usize << bits;
    let edges = hypercube(bits);
    let t = Topology::fixed(n, &edges).unwrap();
    let l = SparseSymmetric::laplacian(&t, 1.0);
    assert!(!l.narrow_levels());
    // Every component is looked at: a path of 100 first, the cube after it.
    let joined: Vec<[usize; 2]> = path(100).into_iter().chain(edges.iter().map(|&[i, j]| [i + 100, j + 100])).collect();
    let joined = SparseSymmetric::laplacian(&Topology::fixed(n + 100, &joined).unwrap(), 1.0);
    assert!(!joined.narrow_levels());
    assert!(SparseSymmetric::laplacian(&Topology::fixed(100, &path(100)).unwrap(), 1.0).narrow_levels());
    assert!(smallest_eigenvalue_shift_invert(&l, 1e-9, &[], &LanczosOptions::default()).is_none());
    let l2 = algebraic_connectivity(&t, 1.0, 0).unwrap();
    assert_eq!(l2.method, EigenMethod::Lanczos);
    assert!(l2.converged && (l2.value - 2.0).abs() < 1e-8, "{l2:?}");
}
