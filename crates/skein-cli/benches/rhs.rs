//! One right-hand side of the `swarm-*` set-up at N = 10⁵ (density 1
//! agent/m², range 2.5), by the cell grid rebuilt per evaluation and by the
//! Verlet lists (built in the warm-up) with the pair kernel at every SIMD
//! width the processor runs, on 1 and 2 threads: the median wall time of 21
//! evaluations at the same state, all variants interleaved,
//! the process CPU time per evaluation (all threads; robust when other
//! processes share the machine), and the nanoseconds per ordered pair
//! within range. Run with `cargo bench -p skein-cli --bench rhs` (`-- N`
//! for another size).

use std::time::Instant;

use skein_core::integrate::OdeSystem;
use skein_core::model::SearchMode;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// CPU time of this process so far, all threads (s), from `/proc/self/stat`
/// (clock ticks of 10 ms; NaN where unavailable).
fn cpu_time() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return f64::NAN };
    // Fields after the command name in parentheses, from field 3 on; utime and stime are 14 and 15.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (tick(11) + tick(12)) / 100.0
}

fn main() {
    let quick = std::env::args().any(|a| a == "--test");
    let n: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(if quick { 2_000 } else { 100_000 });
    let repeats = if quick { 3 } else { 21 };
    let s = skein_cli::bench::swarm_scenario(n).expect("the swarm scenario");
    let b = s.build::<2>().expect("builds");
    let (mut model, y0) = (b.model, b.y0);
    model.resample_topology(&y0);
    let pairs = model.pairs_in_range(&y0[..n * 2]) as f64;
    use skein_core::simd::{Level, available, best, set_level};
    let mut modes: Vec<(String, SearchMode, Level)> = vec![(format!("grid, {}", best()), SearchMode::Grid, best())];
    modes.extend(available().into_iter().map(|l| (format!("verlet, {l}"), SearchMode::Verlet, l)));
    println!("N = {n}, {:.1} ordered pairs within range per agent", pairs / n as f64);
    println!(
        "| search, SIMD | threads | one RHS, median wall (ms) | fastest (ms) | CPU (ms) | ns per pair (median) |\n|---|---:|---:|---:|---:|---:|"
    );
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a pool");
        let mut wall = vec![Vec::new(); modes.len()];
        let mut cpu = vec![0.0; modes.len()];
        let mut dy = vec![0.0; y0.len()];
        pool.install(|| {
            let mut first: Option<Vec<f64>> = None;
            for (name, mode, level) in &modes {
                model.neighbors.mode = *mode;
                set_level(Some(*level)).expect("an available level");
                model.rhs(0.0, &y0, &mut dy); // warm-up (and the lists' build)
                // Every SIMD width gives the Verlet path's bits.
                if *mode == SearchMode::Verlet {
                    match &first {
                        None => first = Some(dy.clone()),
                        Some(f) => {
                            assert!(f.iter().zip(&dy).all(|(a, b)| a.to_bits() == b.to_bits()), "{name}: other bits")
                        }
                    }
                }
            }
            for _ in 0..repeats {
                for (k, (_, mode, level)) in modes.iter().enumerate() {
                    model.neighbors.mode = *mode;
                    set_level(Some(*level)).expect("an available level");
                    let (t, c) = (Instant::now(), cpu_time());
                    model.rhs(0.0, &y0, &mut dy);
                    wall[k].push(t.elapsed().as_secs_f64());
                    cpu[k] += cpu_time() - c;
                }
            }
        });
        set_level(None).expect("the default");
        for (k, (name, _, _)) in modes.iter().enumerate() {
            let m = median(&mut wall[k]);
            let fastest = wall[k][0];
            let c = cpu[k] / repeats as f64;
            println!(
                "| {name} | {threads} | {:.2} | {:.2} | {:.1} | {:.1} |",
                m * 1e3,
                fastest * 1e3,
                c * 1e3,
                m * 1e9 / pairs
            );
        }
    }
}
