//! A loop of one's own: the paper's 5-agent case
//! (`skein_core::test_models::paper_fig4`) driven step by step with
//! `Simulation::step`, printing the largest velocity error and the AA's
//! distance to the leader at the first step end past each whole second.
//!
//! `cargo run -p skein-core --example step_loop`

use skein_core::prelude::*;
use skein_core::test_models::paper_fig4;

fn main() -> Result<(), SimError> {
    let (model, y0) = paper_fig4();
    let integrator = Box::new(Dopri5::new(y0.len(), Dopri5Options::default()));
    let mut sim = Simulation::new(&model, integrator, &y0)?;
    let t_end = 10.0;
    sim.set_stop_time(t_end);
    let mut next_print = 1.0;
    while sim.t() < t_end {
        let step = sim.step()?;
        if step.t >= next_print {
            let m = sim.model().sample_metrics(sim.t(), sim.y());
            println!(
                "t = {:>7.4} s  (step {:.4} s)  max |v_i − v_l| = {:.3e}  |x_AA − x_l| = {:.3e}",
                step.t,
                step.t - step.t_prev,
                m.max_velocity_error,
                m.aa_position_error
            );
            next_print += 1.0;
        }
    }
    println!("{} steps, {} right-hand sides", sim.stats().steps_accepted, sim.stats().rhs_evaluations);
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_example_runs() {
        super::main().expect("the loop completes");
    }
}
