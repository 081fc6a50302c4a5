//! Wall time of the sparse spectra (thick-restart Lanczos, on the matrix or
//! shift-inverted) on graphs of 10⁵ agents and more. Prints one line per graph and figure: size, value,
//! residual, how it was obtained and seconds. (The matrix–vector products
//! behind a value are in `EigenEstimate::products` of
//! `skein_core::spectrum::smallest_eigenvalue`.)
//!
//! `cargo bench -p skein-core --bench spectrum`

use std::time::Instant;

use skein_core::analysis::{algebraic_connectivity, lambda_min_la};
use skein_core::initial::Uniform;
use skein_core::topology::{Topology, random_geometric};

fn report(name: &str, t: &Topology, aas: impl Fn(usize) -> bool) {
    let start = Instant::now();
    let l2 = algebraic_connectivity(t, 10.0, 0).expect("two agents or more");
    let t2 = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let lm = lambda_min_la(t, 10.0, 10.0, aas, 0);
    let tm = start.elapsed().as_secs_f64();
    for (fig, e, s) in [("lambda_2(L)", l2, t2), ("lambda_min(La)", lm, tm)] {
        println!(
            "{name:<34} N = {:>6}, {:>7} edges  {fig:<15} {:.9e}  residual {:.1e}  {} ({})  {s:.2} s",
            t.len(),
            t.edges().len(),
            e.value,
            e.residual,
            if e.converged { "converged" } else { "NOT converged" },
            e.method.as_str(),
        );
    }
}

fn main() {
    let bits = 17;
    let n = 1usize << bits;
    let cube: Vec<[usize; 2]> =
        (0..n).flat_map(|i| (0..bits).map(move |b| [i, i ^ (1 << b)])).filter(|[i, j]| i < j).collect();
    report("hypercube Q17 (lambda_2 = 20)", &Topology::fixed(n, &cube).unwrap(), |i| i == 0);

    let n = 100_000;
    let mut rng = Uniform::new(3);
    let mut ring: Vec<[usize; 2]> = (0..n).map(|i| [i, (i + 1) % n]).collect();
    let mut seen: std::collections::HashSet<[usize; 2]> = ring.iter().map(|&[i, j]| [i.min(j), i.max(j)]).collect();
    while ring.len() < 2 * n {
        let (i, j) = ((rng.unit() * n as f64) as usize, (rng.unit() * n as f64) as usize);
        if i != j && seen.insert([i.min(j), i.max(j)]) {
            ring.push([i, j]);
        }
    }
    report("ring + 100k random chords", &Topology::fixed(n, &ring).unwrap(), |i| i % 100 == 0);

    // A swarm-like graph (random_formation's density, 1/1.44 per unit area):
    // linked below 2.8, mean degree ≈ 17, one AA per 1000 agents. Its
    // smallest eigenvalues are tiny and clustered (≈ (π/side)², side 380).
    let geo = random_geometric(n, 1.0 / 1.44, 2.8, 5).unwrap();
    report("random geometric, mean degree ~17", &geo, |i| i % 1000 == 0);
}
