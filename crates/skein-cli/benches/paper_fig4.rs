//! Benchmark of the core on the built-in presets: wall time of a whole run
//! (integration and output sampling, no file I/O) and RHS evaluations per
//! second. Run with `cargo bench -p skein-cli --bench paper_fig4`.

use std::ops::ControlFlow;
use std::time::Instant;

use skein_cli::presets;
use skein_cli::scenario::Scenario;
use skein_core::simulate::{Observer, Sample, simulate};

/// Computes the per-sample metrics, as `skein run` does, and discards them.
struct Metrics(f64);

impl Observer<2> for Metrics {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        self.0 += s.model.sample_metrics(s.t, s.y).energy.j;
        ControlFlow::Continue(())
    }
}

fn bench(name: &str, repeats: usize) {
    let mut s = Scenario::parse(presets::find(name).expect("preset").toml, name).expect("parses");
    // SKEIN_BENCH_RATE=50 runs the radio preset at another beacon rate.
    if let (Some(c), Ok(rate)) = (&mut s.comm, std::env::var("SKEIN_BENCH_RATE")) {
        c.rate = Some(rate.parse().expect("SKEIN_BENCH_RATE is a number"));
    }
    let mut times = Vec::with_capacity(repeats);
    let mut rhs = 0;
    let mut steps = 0;
    for _ in 0..repeats {
        let b = s.build::<2>().expect("builds");
        let (model, y0, integ, settings) = (b.model, b.y0, b.integrator, b.settings);
        let mut obs = Metrics(0.0);
        let start = Instant::now();
        let (report, _) = simulate(&model, integ, &y0, settings, &mut obs).expect("the run starts");
        times.push(start.elapsed().as_secs_f64());
        std::hint::black_box(obs.0);
        rhs = report.stats.rhs_evaluations;
        steps = report.stats.steps_accepted;
    }
    times.sort_by(f64::total_cmp);
    let median = times[repeats / 2];
    println!(
        "{name:<16} N = {:>3}  median wall {:>8.3} ms  (min {:.3} ms, {repeats} runs)  steps {steps:>6}  RHS evaluations {rhs:>7}  {:>10.0} RHS/s",
        s.agent_count(),
        median * 1e3,
        times[0] * 1e3,
        rhs as f64 / median,
    );
}

fn main() {
    // `cargo test --benches` passes `--bench`-less flags; keep it quick then.
    let quick = std::env::args().any(|a| a == "--test");
    let repeats = if quick { 1 } else { 21 };
    bench("paper-fig4", repeats);
    bench("paper-fig4-radio", repeats);
    bench("proximity-2x6", repeats);
}
