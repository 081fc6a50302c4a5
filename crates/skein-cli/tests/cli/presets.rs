//! The presets do what their comments promise, and the paper's §5 numbers
//! come out (docs/model.md §6, §16).

use skein_cli::presets::PRESETS;
use skein_cli::scenario::{LeaderPotentialKey, Scenario};
use skein_core::simulate::Outcome;

use crate::{Ran, preset, run_2d};

/// A formation still gathering after this time (an agent being drawn in
/// from near the range edge, where the bump makes the attraction weak) is
/// not expected to have settled by t = 50 s.
const GATHERED_BY: f64 = 25.0;

/// Runs paper-fig4 for `seed` with the given leader potential and checks,
/// from the run itself: no collision; J never rises beyond the integration
/// tolerance; and at t = 50 s the velocity and AA errors below the given
/// bounds. The bounds are met at 50 s by every seed whose formation had
/// gathered by [`GATHERED_BY`]; the few seeds where an agent started near
/// the range edge and joins late (measured: 3 of 100 with the paper's
/// potential) are run to 200 s and must meet them there. Returns whether
/// the seed gathered late.
fn check_paper_seed(seed: u64, quadratic: bool, velocity_bound: f64, aa_bound: f64) -> bool {
    let mut s = preset("paper-fig4");
    s.seed = seed;
    if quadratic {
        s.gains.leader_potential = LeaderPotentialKey::Quadratic;
        // With exponential convergence the errors fall to the integrator's
        // noise floor, which is ≈ rtol: measured on seed 3, velocity error
        // 1.8e-6 at the preset's rtol 1e-6, 3.2e-9 at 1e-9, 3.5e-12 at 1e-11.
        s.sim.rtol = 1e-9;
        s.sim.atol = 1e-12;
    }
    let Ran { report, metrics: m, gathering_until, .. } = run_2d(&s);
    assert_eq!(report.outcome, Outcome::Completed, "seed {seed}");
    assert!(report.collisions.is_empty(), "seed {seed}: {:?}", report.collisions);
    let rise = m.energy_max_increase / (1.0 + m.energy_initial.abs());
    assert!(rise < 1e-6, "seed {seed}: J rose by {rise:e}");
    let late = gathering_until > GATHERED_BY;
    let last = if late {
        s.sim.t_end = 200.0;
        run_2d(&s).metrics.last.unwrap()
    } else {
        m.last.unwrap()
    };
    assert!(
        last.max_velocity_error < velocity_bound,
        "seed {seed} (late {late}): velocity error {}",
        last.max_velocity_error
    );
    assert!(last.aa_position_error < aa_bound, "seed {seed} (late {late}): AA error {}", last.aa_position_error);
    late
}

#[test]
fn paper_fig4_over_100_seeds() {
    // The σ-norm leader potential converges only algebraically (docs/model.md §6):
    // AA error ≈ sqrt(b/(k_l t)) ≈ 0.14 at 50 s.
    let late = (0..100).filter(|&seed| check_paper_seed(seed, false, 5e-3, 0.25)).count();
    assert!(late <= 5, "{late} of 100 seeds gathered late");
}

#[test]
fn paper_fig4_with_quadratic_leader_potential_converges_exponentially() {
    let late = (0..100).filter(|&seed| check_paper_seed(seed, true, 1e-6, 1e-6)).count();
    assert!(late <= 5, "{late} of 100 seeds gathered late");
}

/// Snapshot of the paper's Fig. 4: with all four followers in range of one
/// another, they settle as a square of side 0.897 with diagonals 1.269
/// (docs/model.md §16), and AA 1 trails the leader by ≈ sqrt(b/(k_l t)).
#[test]
fn paper_fig4_settles_as_the_papers_square() {
    let Ran { metrics, model, last: y, .. } = run_2d(&preset("paper-fig4"));
    let last = metrics.last.unwrap();
    let mut d: Vec<f64> = Vec::new();
    for i in 0..4 {
        for j in i + 1..4 {
            d.push((model.position(&y, i) - model.position(&y, j)).norm());
        }
    }
    d.sort_by(f64::total_cmp);
    for side in &d[..4] {
        assert!((side - 0.897).abs() < 1e-3, "sides {d:?}");
    }
    for diag in &d[4..] {
        assert!((diag - 1.269).abs() < 1e-3, "diagonals {d:?}");
    }
    // Velocity error ≈ 1.5e-3 at 50 s, AA error ≈ 0.14 (docs/model.md §6).
    assert!((1e-3..2e-3).contains(&last.max_velocity_error), "{}", last.max_velocity_error);
    assert!((0.12..0.16).contains(&last.aa_position_error), "{}", last.aa_position_error);
}

#[test]
fn proximity_preset_converges_without_collision() {
    let s = preset("proximity-2x6");
    let Ran { report, metrics: m, .. } = run_2d(&s);
    assert_eq!(report.outcome, Outcome::Completed);
    assert!(report.collisions.is_empty());
    let last = m.last.unwrap();
    assert!(m.energy_max_increase / (1.0 + m.energy_initial.abs()) < 1e-7, "{}", m.energy_max_increase);
    assert!(last.max_velocity_error < 1e-3, "{}", last.max_velocity_error);
    assert!(last.aa_position_error < 1e-2, "{}", last.aa_position_error);
    assert!(report.graph_switches > 0);
}

#[test]
fn every_preset_parses_builds_and_round_trips() {
    for p in PRESETS {
        let s = Scenario::parse(p.toml, p.name).unwrap();
        assert_eq!(s.name, p.name);
        let again = Scenario::parse(&s.to_toml(), p.name).unwrap();
        assert_eq!(again.to_toml(), s.to_toml());
        // Building 10⁵–10⁶ agents takes seconds in a debug build; `skein bench`
        // and docs/performance.md run those.
        if s.agent_count() > 20_000 {
            continue;
        }
        match s.dim {
            2 => drop(s.build::<2>().unwrap()),
            _ => drop(s.build::<3>().unwrap()),
        }
    }
}
