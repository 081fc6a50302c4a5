//! The cell grid gives the all-pairs result, and the parallel right-hand
//! side gives bit-identical trajectories for any number of threads.

use std::ops::ControlFlow;

use skein_core::integrate::{OdeSystem, SemiImplicitEuler};
use skein_core::model::SearchMode;
use skein_core::potential::LeaderPotentialKind;
use skein_core::simulate::{Observer, RunSettings, Sample, simulate};
use skein_core::test_models::formation::random_formation;

#[test]
fn grid_right_hand_side_equals_all_pairs_at_2000_agents() {
    for (proximity, seed) in [(false, 1), (true, 2)] {
        let (mut m, y0) = random_formation::<2>(seed, 2000, 20, proximity, true, LeaderPotentialKind::Sigma);
        m.resample_topology(&y0);
        let mut grid = vec![0.0; y0.len()];
        let mut brute = vec![0.0; y0.len()];
        m.neighbors.mode = SearchMode::Grid;
        m.rhs(0.3, &y0, &mut grid);
        m.neighbors.mode = SearchMode::AllPairs;
        m.rhs(0.3, &y0, &mut brute);
        let scale = brute.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let diff = grid.iter().zip(&brute).fold(0.0f64, |a, (g, b)| a.max((g - b).abs()));
        assert!(diff <= 1e-12 * scale, "max difference {diff:e} at scale {scale:e}");
        // Each agent senses tens of others: the grid is doing real work.
        let pairs = m.pairs_in_range(&y0[..2000 * 2]);
        assert!(pairs > 2000 * 20, "{pairs}");
        // Energy and metrics agree too.
        m.neighbors.mode = SearchMode::Grid;
        let (eg, mg) = (m.energy(0.3, &y0), m.sample_metrics(0.3, &y0));
        m.neighbors.mode = SearchMode::AllPairs;
        let (eb, mb) = (m.energy(0.3, &y0), m.sample_metrics(0.3, &y0));
        assert!((eg.v_a - eb.v_a).abs() <= 1e-12 * eb.v_a.abs());
        assert_eq!(mg.min_pair_distance, mb.min_pair_distance);
    }
}

struct Last(Vec<f64>);

impl Observer<2> for Last {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        self.0.clear();
        self.0.extend_from_slice(s.y);
        ControlFlow::Continue(())
    }
}

#[test]
fn trajectories_are_identical_for_1_2_and_4_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let (mut m, y0) = random_formation::<2>(7, 1500, 10, true, true, LeaderPotentialKind::Sigma);
            let mut integ = SemiImplicitEuler::new(y0.len(), 0.01);
            let mut last = Last(Vec::new());
            simulate(&mut m, &mut integ, &y0, RunSettings { t_end: 0.5, output_dt: 0.25 }, &mut last);
            last.0
        })
    };
    let one = run(1);
    assert!(one.iter().all(|v| v.is_finite()));
    for threads in [2, 4] {
        let other = run(threads);
        assert!(one.iter().zip(&other).all(|(a, b)| a.to_bits() == b.to_bits()), "{threads} threads differ");
    }
}
