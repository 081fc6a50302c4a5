//! What the run-metrics tracker (control effort, settling times, formation
//! errors, `λ_min(La(t))`) adds to a run: the same preset with the
//! per-sample metrics alone and with the tracker too, interleaved, median
//! of 21 runs each. Run with `cargo bench -p skein-cli --bench tracker`.

use std::ops::ControlFlow;
use std::time::Instant;

use skein_cli::presets;
use skein_cli::scenario::Scenario;
use skein_core::metrics::{DEFAULT_SETTLE_TOLERANCE, Tracker};
use skein_core::simulate::{Observer, Sample, StepInfo, simulate};

struct Obs {
    tracker: Option<Tracker>,
    sink: f64,
}

impl Observer<2> for Obs {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        let m = s.model.sample_metrics(s.t, s.y);
        self.sink += m.energy.j;
        if let Some(t) = &mut self.tracker {
            t.sample(s, &m);
            self.sink += t.control_effort;
        }
        ControlFlow::Continue(())
    }

    fn step(&mut self, s: &StepInfo<'_, 2>) -> ControlFlow<()> {
        if let Some(t) = &mut self.tracker {
            t.step(s);
        }
        ControlFlow::Continue(())
    }
}

fn bench(name: &str, repeats: usize) {
    let s = Scenario::parse(presets::find(name).expect("preset").toml, name).expect("parses");
    let mut times = [Vec::with_capacity(repeats), Vec::with_capacity(repeats)];
    let mut evaluations = 0;
    for _ in 0..repeats {
        for (k, with) in [false, true].into_iter().enumerate() {
            let b = s.build::<2>().expect("builds");
            let (model, y0, integ, settings) = (b.model, b.y0, b.integrator, b.settings);
            let tol = DEFAULT_SETTLE_TOLERANCE;
            let tracker = with.then(|| Tracker::new(model.n(), 2, model.structure.alliances().len(), tol, tol));
            let mut obs = Obs { tracker, sink: 0.0 };
            let start = Instant::now();
            simulate(&model, integ, &y0, settings, &mut obs).expect("the run starts");
            times[k].push(start.elapsed().as_secs_f64());
            std::hint::black_box(obs.sink);
            if let Some(t) = &obs.tracker {
                evaluations = t.lambda_evaluations;
            }
        }
    }
    let [mut plain, mut tracked] = times;
    plain.sort_by(f64::total_cmp);
    tracked.sort_by(f64::total_cmp);
    let (p, t) = (plain[repeats / 2], tracked[repeats / 2]);
    println!(
        "{name:<16} metrics only {:>8.3} ms   with tracker {:>8.3} ms   (+{:.0} %, {evaluations} spectra, median of {repeats})",
        p * 1e3,
        t * 1e3,
        100.0 * (t / p - 1.0)
    );
}

fn main() {
    let quick = std::env::args().any(|a| a == "--test");
    let repeats = if quick { 1 } else { 21 };
    bench("paper-fig4", repeats);
    bench("proximity-2x6", repeats);
}
