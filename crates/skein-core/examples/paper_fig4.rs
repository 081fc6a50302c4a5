//! The paper's 5-agent case built in code (its §5, Fig. 4–6): a virtual
//! leader and four agents in one alliance, AA = {1}, the fixed graph 1-2,
//! 1-3, 1-4, 2-4, 3-4, `a* = b* = 10`, `k_l = 10`, Dormand–Prince for 50 s.
//! Prints the velocity error and the AA's distance to the leader every 10 s.
//!
//! `cargo run -p skein-core --example paper_fig4`

use std::ops::ControlFlow;

use skein_core::prelude::*;

/// Prints a line every 10 s of simulated time.
struct Every10s;

impl Observer<2> for Every10s {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        if s.index.is_multiple_of(1000) {
            let m = s.model.sample_metrics(s.t, s.y);
            println!(
                "t = {:>4.1} s   max |v_i − v_l| = {:.3e}   |x_AA − x_l| = {:.3e}",
                s.t, m.max_velocity_error, m.aa_position_error
            );
        }
        ControlFlow::Continue(())
    }
}

fn main() {
    let structure = Structure::single(4, 0).expect("four agents, AA 1");
    let topology = Topology::fixed(4, &[[0, 1], [0, 2], [0, 3], [1, 3], [2, 3]]).expect("the paper's graph");
    let leader = Leader::constant(Vector::<2>::new(9.0, 11.0), Vector::<2>::new(1.0, 1.0), Vector::<2>::zeros());
    let law = ControlLaw::builder().a(10.0).b(10.0).k_l(10.0).build().expect("the paper's gains");
    let model = ModelBuilder::new(structure, topology, leader).law(law).build();
    let y0 = [
        3.0, 4.0, 15.0, 6.0, 7.0, 17.0, 12.0, 13.0, // positions
        0.2, -0.3, -0.4, 0.1, 0.5, 0.5, -0.1, 0.0, // velocities
    ];
    let options = Dopri5Options { rtol: 1e-6, atol: 1e-9, ..Default::default() };
    let mut sim = Simulation::new(&model, Box::new(Dopri5::new(y0.len(), options)), &y0).expect("the run starts");
    let report = sim.run(RunSettings { t_end: 50.0, output_dt: 0.01 }, &mut Every10s);
    println!("{:?} at t = {} s after {} steps", report.outcome, report.t, report.stats.steps_accepted);
    assert_eq!(report.outcome, Outcome::Completed);
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_example_runs() {
        super::main();
    }
}
