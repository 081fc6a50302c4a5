//! One right-hand side of the `swarm-*` set-up at N = 10⁵ (density 1
//! agent/m², range 2.5), by each neighbour search, on 1 and 2 threads:
//! median of 15 evaluations at the same state, interleaved, and the
//! nanoseconds per ordered pair within range.
//! Run with `cargo bench -p skein-cli --bench rhs` (`-- N` for another size).

use std::time::Instant;

use skein_core::integrate::OdeSystem;
use skein_core::model::SearchMode;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let quick = std::env::args().any(|a| a == "--test");
    let n: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(if quick { 2_000 } else { 100_000 });
    let repeats = if quick { 3 } else { 15 };
    let s = skein_cli::bench::swarm_scenario(n).expect("the swarm scenario");
    let b = s.build::<2>().expect("builds");
    let (mut model, y0) = (b.model, b.y0);
    model.resample_topology(&y0);
    let pairs = model.pairs_in_range(&y0[..n * 2]) as f64;
    let modes = [("grid", SearchMode::Grid), ("verlet", SearchMode::Verlet)];
    println!("N = {n}, {:.1} ordered pairs within range per agent", pairs / n as f64);
    println!("| search | threads | one RHS (ms) | ns per pair |\n|---|---:|---:|---:|");
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a pool");
        let mut times = vec![Vec::new(); modes.len()];
        let mut dy = vec![0.0; y0.len()];
        pool.install(|| {
            for (_, mode) in &modes {
                model.neighbors.mode = *mode;
                model.rhs(0.0, &y0, &mut dy); // warm-up (and list build)
            }
            for _ in 0..repeats {
                for (k, (_, mode)) in modes.iter().enumerate() {
                    model.neighbors.mode = *mode;
                    let t = Instant::now();
                    model.rhs(0.0, &y0, &mut dy);
                    times[k].push(t.elapsed().as_secs_f64());
                }
            }
        });
        for (k, (name, _)) in modes.iter().enumerate() {
            let m = median(&mut times[k]);
            println!("| {name} | {threads} | {:.2} | {:.1} |", m * 1e3, m * 1e9 / pairs);
        }
    }
}
