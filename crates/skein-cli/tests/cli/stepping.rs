//! A `Simulation` driven by hand — `step()` until `t_end`, the output grid
//! sampled by `interpolate`, rows written by the CLI's own trajectory
//! writer — gives `skein run`'s `trajectory.csv` byte for byte.

use skein_cli::run::{trajectory_columns, write_trajectory_rows};
use skein_cli::scenario::OutputFormat;
use skein_cli::table::Table;
use skein_core::simulation::Simulation;

use crate::command::skein;
use crate::preset;

/// `trajectory.csv` of `name` from a loop of `step()` calls, into `dir`.
fn stepped_trajectory(name: &str, dir: &std::path::Path) -> Vec<u8> {
    let s = preset(name);
    let b = s.build::<2>().expect("the preset builds");
    let settings = b.settings;
    let agents = s.output.trajectory_agents.unwrap_or(usize::MAX).min(b.model.n());
    let mut table = Table::create(dir, "trajectory", trajectory_columns(2), OutputFormat::Csv, 1024).unwrap();
    let mut sim = Simulation::new(&b.model, b.integrator, &b.y0).expect("the run starts");
    sim.set_stop_time(settings.t_end);
    write_trajectory_rows(&mut table, sim.model(), 0.0, sim.y(), agents).unwrap();
    let mut y = vec![0.0; b.y0.len()];
    let mut k = 1;
    while sim.t() < settings.t_end {
        sim.step().expect("a step");
        while k < settings.samples() && settings.output_time(k) <= sim.t() {
            let t = settings.output_time(k);
            sim.interpolate(t, &mut y).expect("inside the last step");
            write_trajectory_rows(&mut table, sim.model(), t, &y, agents).unwrap();
            k += 1;
        }
    }
    table.finish().unwrap();
    std::fs::read(dir.join("trajectory.csv")).unwrap()
}

#[test]
fn a_hand_stepped_simulation_writes_the_run_s_trajectory() {
    for name in ["paper-fig4", "hierarchy-12", "paper-fig4-radio"] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("run");
        let o = skein(&["run", "--preset", name, "--out", out.to_str().unwrap(), "--quiet"], tmp.path());
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let expected = std::fs::read(out.join("trajectory.csv")).unwrap();
        let got = stepped_trajectory(name, tmp.path());
        assert!(expected.len() > 1000, "{name}: a trajectory was written");
        assert!(got == expected, "{name}: the stepped trajectory differs from skein run's");
    }
}
