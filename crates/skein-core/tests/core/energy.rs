//! J never increases (docs/model.md §8): along any solution with symmetric weights
//! and no obstacles, `dJ/dt = −ṽᵀ (La ⊗ I) ṽ ≤ 0`, whatever the switching.

use proptest::prelude::*;
use skein_core::potential::LeaderPotentialKind;
use skein_core::simulate::Outcome;
use skein_core::test_models::formation::random_formation;

use crate::run_dopri5;

/// The largest rise of J between output samples, relative to `1 + |J(0)|`.
fn max_relative_rise(j: &[f64]) -> f64 {
    let scale = 1.0 + j[0].abs();
    j.windows(2).map(|w| (w[1] - w[0]) / scale).fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    #[test]
    fn energy_never_increases(
        seed in 0u64..1_000_000,
        n in 2usize..10,
        alliances in 1usize..4,
        proximity in any::<bool>(),
        within in any::<bool>(),
        quadratic in any::<bool>(),
        three_d in any::<bool>(),
    ) {
        let leader = if quadratic { LeaderPotentialKind::Quadratic } else { LeaderPotentialKind::Sigma };
        let (rise, drop, switches) = if three_d {
            let (mut m, y0) = random_formation::<3>(seed, n, alliances, proximity, within, leader);
            let (r, tr) = run_dopri5(&mut m, &y0, 4.0, 0.02, 1e-9, 1e-11);
            prop_assert_eq!(r.outcome, Outcome::Completed);
            (max_relative_rise(&tr.j), tr.j[0] - tr.j[tr.j.len() - 1], r.graph_switches)
        } else {
            let (mut m, y0) = random_formation::<2>(seed, n, alliances, proximity, within, leader);
            let (r, tr) = run_dopri5(&mut m, &y0, 4.0, 0.02, 1e-9, 1e-11);
            prop_assert_eq!(r.outcome, Outcome::Completed);
            (max_relative_rise(&tr.j), tr.j[0] - tr.j[tr.j.len() - 1], r.graph_switches)
        };
        prop_assert!(rise <= 1e-7, "J rose by {rise:e} (relative), switches {switches}");
        prop_assert!(drop > 0.0, "J did not decrease at all");
    }
}

/// Without the 'J must not jump' constants of docs/model.md §6 the energy would
/// jump by `F(h r_2) + Q` whenever a pair crosses `h r_2`; with them a run
/// where pairs cross it keeps J monotone to integration accuracy.
#[test]
fn energy_is_monotone_through_bump_crossings() {
    let (mut m, mut y0) = random_formation::<2>(11, 6, 1, false, false, LeaderPotentialKind::Quadratic);
    // Spread the agents so that pairs start beyond h·r_2 and come together.
    y0[..12].iter_mut().for_each(|x| *x *= 3.0);
    let (r, tr) = run_dopri5(&mut m, &y0, 10.0, 0.01, 1e-10, 1e-12);
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(max_relative_rise(&tr.j) < 1e-8, "{:e}", max_relative_rise(&tr.j));
}
