//! # Loading, building and running a scenario
//!
//! `cargo run -p skein-scenario --example load_scenario -- [FILE | PRESET]`
//! (default: the `paper-fig4` preset, shortened to 5 s): validates the
//! scenario, takes the model the validator built, runs it with the core's
//! `simulate` and prints the final errors.

use std::ops::ControlFlow;

use skein_core::simulate::{Observer, Sample, simulate};
use skein_scenario::{Built, BuiltModel, ValidateOptions, presets, validate};

/// The last sample's largest velocity error `max_i |v_i − v_l|` and AA position error.
#[derive(Default)]
struct Last {
    velocity_error: f64,
    aa_position_error: f64,
}

impl<const D: usize> Observer<D> for Last {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        let m = s.model.sample_metrics(s.t, s.y);
        self.velocity_error = m.max_velocity_error;
        self.aa_position_error = m.aa_position_error;
        ControlFlow::Continue(())
    }
}

fn run<const D: usize>(built: Built<D>) -> Result<Last, String> {
    let Built { model, y0, integrator, settings } = built;
    let mut last = Last::default();
    let (report, _) = simulate(&model, integrator, &y0, settings, &mut last).map_err(|e| e.to_string())?;
    println!("reached t = {} s ({:?})", report.t, report.outcome);
    Ok(last)
}

fn main() -> Result<(), String> {
    load_and_run(std::env::args().nth(1))
}

/// The example on `arg` (a file or a preset's name; `None`: the default).
fn load_and_run(arg: Option<String>) -> Result<(), String> {
    let (text, origin) = match arg {
        Some(a) if std::path::Path::new(&a).is_file() => {
            (std::fs::read_to_string(&a).map_err(|e| format!("reading {a}: {e}"))?, a)
        }
        Some(name) => (presets::lookup(&name).map_err(|e| e.to_string())?.toml.to_string(), format!("preset {name}")),
        None => {
            let fig4 = presets::find("paper-fig4").expect("the default preset").toml;
            (fig4.replace("t_end = 50.0", "t_end = 5.0"), "preset paper-fig4 (5 s)".to_string())
        }
    };
    let v = validate(&text, &origin, &ValidateOptions::default()).into_result().map_err(|e| e.to_string())?;
    for w in &v.diagnostics {
        eprintln!("{w}");
    }
    println!("{}: {} agents, dim {}", v.scenario.name, v.scenario.agent_count(), v.scenario.dim);
    let last = match v.built {
        BuiltModel::D2(b) => run(b)?,
        BuiltModel::D3(b) => run(b)?,
    };
    println!(
        "final max velocity error {:.3e}, final AA position error {:.3e}",
        last.velocity_error, last.aa_position_error
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_example_runs() {
        // Not `main`: the test binary's own arguments (`--quiet` under
        // `cargo test -q`) are not the example's.
        super::load_and_run(None).unwrap();
    }
}
