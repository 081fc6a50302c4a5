//! Benchmark of the vehicle layer: the cost of a formation step when
//! quadrotors fly it, against point masses. The swarm of `skein bench`
//! (the swarm-10k set-up) at 10⁴ agents, flown for 1 s of simulated time
//! (50 formation steps):
//!
//! - **point**: the double integrator, classical RK4 at dt = 0.02 s (one
//!   step per formation period, four right-hand sides);
//! - **quadrotor**: [`skein_core::integrate::Fleet`] with the Crazyflie,
//!   the formation controller at 50 Hz and the attitude loop at 500 Hz
//!   (ten inner steps, one right-hand side, per formation step).
//!
//! Old and new alternate, five times each; the medians and their ratio are
//! printed. Run with `cargo bench -p skein-cli --bench vehicles`
//! (`SKEIN_BENCH_N` sets the agent count).

use std::time::Instant;

use skein_cli::bench::swarm_scenario;
use skein_cli::scenario::{IntegratorKind, Scenario};
use skein_core::simulate::{Observer, Sample, simulate};
use skein_scenario::vehicle::{VehicleModelKey, VehicleSection};

/// Discards the samples.
struct Nothing;

impl Observer<2> for Nothing {
    fn sample(&mut self, _: &Sample<'_, 2>) -> std::ops::ControlFlow<()> {
        std::ops::ControlFlow::Continue(())
    }
}

/// Wall time of one run of `s`, and its formation steps (one per 0.02 s).
fn run(s: &Scenario) -> f64 {
    let b = s.build::<2>().expect("builds");
    let start = Instant::now();
    let (report, _) = simulate(&b.model, b.integrator, &b.y0, b.settings, &mut Nothing).expect("starts");
    let wall = start.elapsed().as_secs_f64();
    assert_eq!(report.t, s.sim.t_end, "the run completes");
    wall
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let quick = std::env::args().any(|a| a == "--test");
    let n: usize = std::env::var("SKEIN_BENCH_N").ok().and_then(|v| v.parse().ok()).unwrap_or(10_000);
    let (n, t_end, repeats) = if quick { (200, 0.1, 1) } else { (n, 1.0, 5) };
    let mut point = swarm_scenario(n).expect("the bench swarm");
    point.sim.t_end = t_end;
    point.sim.output_dt = t_end;
    point.sim.integrator = IntegratorKind::Rk4;
    point.sim.dt = 0.02;
    let mut quad = point.clone();
    quad.vehicle = Some(VehicleSection { model: VehicleModelKey::Quadrotor, ..VehicleSection::default() });
    let (mut tp, mut tq) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        tp.push(run(&point));
        tq.push(run(&quad));
    }
    let steps = (t_end / 0.02).round();
    let (mp, mq) = (median(tp), median(tq));
    let rate = |wall: f64| n as f64 * steps / wall;
    println!(
        "vehicles bench: N = {n}, {steps} formation steps of 0.02 s, {} threads, medians of {repeats}",
        rayon::current_num_threads()
    );
    println!("  point (rk4, dt 0.02)              {:>9.3} s  {:>12.0} agent-steps/s", mp, rate(mp));
    println!("  quadrotor (fleet, 50 Hz / 500 Hz) {:>9.3} s  {:>12.0} agent-steps/s", mq, rate(mq));
    println!("  quadrotor / point cost per formation step: {:.2}x (target ≤ 5x)", mq / mp);
}
