//! Spectra against hand-computed cases (path, cycle, star, complete graph,
//! hypercube) and the sparse Lanczos method against the dense solver on
//! random graphs.

use std::f64::consts::PI;

use skein_core::analysis::{EigenMethod, algebraic_connectivity, lambda_min_la, symmetric_eigenvalues};
use skein_core::initial::Uniform;
use skein_core::spectrum::{LanczosOptions, SparseSymmetric, smallest_eigenvalue};
use skein_core::topology::Topology;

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

fn complete(n: usize) -> Vec<[usize; 2]> {
    (0..n).flat_map(|i| (i + 1..n).map(move |j| [i, j])).collect()
}

/// `λ_2` by the dense solver (`dense_max = usize::MAX`) and by Lanczos
/// (`dense_max = 0`).
fn both_lambda_2(t: &Topology, a: f64) -> (f64, f64) {
    let dense = algebraic_connectivity(t, a, usize::MAX).unwrap();
    let sparse = algebraic_connectivity(t, a, 0).unwrap();
    assert_eq!(dense.method, EigenMethod::Dense);
    assert_eq!(sparse.method, EigenMethod::Lanczos);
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
    let edges: Vec<[usize; 2]> =
        (0..n).flat_map(|i| (0..bits).map(move |b| [i, i ^ (1 << b)])).filter(|[i, j]| i < j).collect();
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
