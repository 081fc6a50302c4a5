//! The paper's theorems (docs/model.md §8), checked from the runs themselves over
//! 240 seeded random scenarios: both topology modes, one and several
//! alliances, 2-D and 3-D.
//!
//! - Theorem 2: J never increases (beyond the integration tolerance); no
//!   pair comes within `d_safe` when every initial pair starts beyond it; in
//!   proximity mode with `τ_d < τ_d*`, no sampled neighbour leaves `r_s`
//!   during its dwell interval (no `r_s` crossing at all).
//! - Theorem 3: when `λ_m = min_t λ_min(La(t)) > 0`, every `|v_i − v_l| → 0`.
//! - Theorem 4: with one AA, its position error tends to 0.
//!
//! The leader potential is the quadratic one (docs/model.md §6), with which the
//! errors fall exponentially, so that "tends to 0" can be checked at a
//! finite time; with the paper's σ-norm potential they fall only like a
//! power of t (checked on paper-fig4 by the CLI tests).

use std::ops::ControlFlow;

use skein_core::Model;
use skein_core::analysis::analyze;
use skein_core::initial::Uniform;
use skein_core::integrate::{Dopri5, Dopri5Options};
use skein_core::metrics::{RunMetrics, Tracker};
use skein_core::potential::{LeaderPotentialKind, PairPotential};
use skein_core::simulate::{Observer, Outcome, RunSettings, Sample, StepInfo, simulate};
use skein_core::test_models::formation::{random_formation, spreading_formation};
use skein_core::topology::{Proximity, TopologyMode};

/// Scenarios checked.
const CASES: u64 = 240;
/// Safety distance of the test law (initial pairs are ≥ 0.4 apart).
const D_SAFE: f64 = 0.2;
/// Run length and the tolerances at its end. A case with `λ_m > 0` whose
/// errors are not yet below them (slow drifts of alliances apart against
/// the consensus damping) is run again for `5·T_END`, where they must be,
/// and smaller than at `T_END`.
const T_END: f64 = 60.0;
const VELOCITY_TOL: f64 = 1e-3;
const AA_TOL: f64 = 1e-3;

struct Watch {
    j: Vec<f64>,
    run: RunMetrics,
    tracker: Tracker,
}

impl<const D: usize> Observer<D> for Watch {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        let m = s.model.sample_metrics(s.t, s.y);
        self.j.push(m.energy.j);
        self.run.add(&m);
        self.tracker.sample(s, &m);
        ControlFlow::Continue(())
    }

    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        self.tracker.step(s);
        ControlFlow::Continue(())
    }
}

struct Case {
    label: String,
    alliances: usize,
    proximity: bool,
    dwell_ok: bool,
    rise: f64,
    min_distance: f64,
    collisions: usize,
    crossings: u64,
    lambda_m: f64,
    velocity_error: f64,
    aa_error: f64,
}

fn run_case<const D: usize>(seed: u64, t_end: f64) -> Case {
    let mut rng = Uniform::new(1000 + seed);
    let n = 2 + (rng.unit() * 7.0) as usize;
    let alliances = if seed.is_multiple_of(3) { 1 } else { 1 + (rng.unit() * 3.0) as usize };
    let proximity = seed % 2 == 1;
    let within = rng.unit() < 0.5;
    let (mut model, y0): (Model<D>, _) =
        random_formation::<D>(seed, n, alliances, proximity, within, LeaderPotentialKind::Quadratic);
    model.law.pair = PairPotential::new(10.0, 1.0, 0.2, D_SAFE, 1.0, 5.0, 0.01).unwrap();
    // Half the proximity cases get a dwell below Theorem 2's bound.
    let mut dwell_ok = false;
    if let TopologyMode::Proximity(p) = model.topology.mode
        && seed % 4 == 1
    {
        let bound = analyze(&model, &y0).dwell.unwrap().bound;
        let dwell = (0.9 * bound).min(p.dwell);
        model.topology.mode = TopologyMode::Proximity(Proximity::new(p.r_s, p.r_nb, p.r_a, dwell, within).unwrap());
        dwell_ok = true;
    }
    let mut watch = Watch {
        j: Vec::new(),
        run: RunMetrics::default(),
        tracker: Tracker::new(n, D, model.structure.alliances().len(), 1e-2, 1e-2),
    };
    let integ = Dopri5::new(y0.len(), Dopri5Options { rtol: 1e-9, atol: 1e-11, ..Default::default() });
    let (r, _sim) = simulate(&model, Box::new(integ), &y0, RunSettings { t_end, output_dt: 0.05 }, &mut watch).unwrap();
    assert_eq!(r.outcome, Outcome::Completed, "seed {seed}");
    let scale = 1.0 + watch.j[0].abs();
    let rise = watch.j.windows(2).map(|w| (w[1] - w[0]) / scale).fold(0.0, f64::max);
    let last = watch.run.last.unwrap();
    Case {
        label: format!("seed {seed}: {D}-D, n {n}, {alliances} alliances, proximity {proximity}, within {within}"),
        alliances: model.structure.alliances().len(),
        proximity,
        dwell_ok,
        rise,
        min_distance: watch.run.min_pair_distance,
        collisions: r.collisions.len(),
        crossings: model.topology.crossings(),
        lambda_m: watch.tracker.lambda_m,
        velocity_error: last.max_velocity_error,
        aa_error: last.aa_position_error,
    }
}

#[test]
fn theorems_2_3_4_on_random_scenarios() {
    let run = |seed: u64, t_end: f64| {
        if seed % 5 == 4 { run_case::<3>(seed, t_end) } else { run_case::<2>(seed, t_end) }
    };
    let mut extended = 0;
    let cases: Vec<Case> = (0..CASES)
        .map(|seed| {
            let c = run(seed, T_END);
            let pending = c.velocity_error >= VELOCITY_TOL || c.alliances == 1 && c.aa_error >= AA_TOL;
            if c.lambda_m > 0.0 && pending {
                extended += 1;
                let long = run(seed, 5.0 * T_END);
                assert!(long.velocity_error < c.velocity_error, "{}: velocity error grew", c.label);
                assert!(c.alliances > 1 || long.aa_error < c.aa_error, "{}: AA error grew", c.label);
                return long;
            }
            c
        })
        .collect();
    let (mut consensus, mut single, mut dwell, mut multi, mut prox) = (0, 0, 0, 0, 0);
    if std::env::var("THEOREMS_DEBUG").is_ok() {
        for c in &cases {
            eprintln!(
                "{} | rise {:.1e} lm {:.3} ve {:.2e} ae {:.2e} cross {} dwell_ok {}",
                c.label, c.rise, c.lambda_m, c.velocity_error, c.aa_error, c.crossings, c.dwell_ok
            );
        }
    }
    for c in &cases {
        // Theorem 2.
        assert!(c.rise <= 1e-7, "{}: J rose by {:e} (relative)", c.label, c.rise);
        assert_eq!(c.collisions, 0, "{}", c.label);
        assert!(c.min_distance > D_SAFE, "{}: min distance {}", c.label, c.min_distance);
        if c.dwell_ok {
            dwell += 1;
            assert_eq!(c.crossings, 0, "{}: τ_d < τ_d* but a neighbour left r_s", c.label);
        }
        // Theorem 3.
        if c.lambda_m > 0.0 {
            consensus += 1;
            assert!(
                c.velocity_error < VELOCITY_TOL,
                "{}: λ_m = {} but velocity error {}",
                c.label,
                c.lambda_m,
                c.velocity_error
            );
        }
        // Theorem 4.
        if c.alliances == 1 && c.lambda_m > 0.0 {
            single += 1;
            assert!(c.aa_error < AA_TOL, "{}: one AA, position error {}", c.label, c.aa_error);
        }
        multi += usize::from(c.alliances > 1);
        prox += usize::from(c.proximity);
    }
    // The sample must exercise every part.
    assert!(consensus >= 150, "only {consensus} cases with λ_m > 0");
    assert!(single >= 60, "only {single} one-AA cases");
    assert!(dwell >= 40 && multi >= 80 && prox >= 100, "{dwell} {multi} {prox}");
    assert!(extended <= 20, "{extended} cases needed the long run");
}

/// Theorem 2's dwell part where it matters: a swarm spreading out fast
/// (outward velocities 12·(x_i − x̄), weak consensus a = 2). With a dwell of
/// 0.25 s, far above τ_d*, sampled neighbours leave r_s between dwell
/// instants; with τ_d = 0.9 τ_d* from the same start, none does.
#[test]
fn theorem2_dwell_bound_prevents_the_rs_crossings_a_long_dwell_allows() {
    let start = |dwell: f64| spreading_formation(5, dwell);
    let run = |dwell: f64| {
        let (m, y0) = start(dwell);
        let check = analyze(&m, &y0).dwell.unwrap();
        let integ = Dopri5::new(y0.len(), Dopri5Options { rtol: 1e-8, atol: 1e-10, ..Default::default() });
        let mut watch = Watch { j: Vec::new(), run: RunMetrics::default(), tracker: Tracker::new(8, 2, 2, 1e-2, 1e-2) };
        let (r, sim) =
            simulate(&m, Box::new(integ), &y0, RunSettings { t_end: 1.0, output_dt: 0.1 }, &mut watch).unwrap();
        assert_eq!(r.outcome, Outcome::Completed);
        (check, sim.model().topology.crossings())
    };
    let (long, crossings) = run(0.25);
    assert!(!long.satisfied && long.bound < 0.25, "{long:?}");
    assert!(crossings >= 1, "the long dwell shows no crossing: the case does not exercise the bound");
    let (short, crossings) = run(0.9 * long.bound);
    assert!(short.satisfied, "{short:?}");
    assert_eq!(crossings, 0, "τ_d = 0.9 τ_d* = {}, yet a neighbour left r_s", short.dwell);
}
