//! The cell grid gives the all-pairs result, and the parallel right-hand
//! side gives bit-identical trajectories for any number of threads.

use std::ops::ControlFlow;

use skein_core::comm::{CommConfig, Link, Sensing};
use skein_core::events::{Action, Event};
use skein_core::integrate::{OdeSystem, SemiImplicitEuler};
use skein_core::model::SearchMode;
use skein_core::potential::LeaderPotentialKind;
use skein_core::simulate::{Observer, RunSettings, Sample, simulate};
use skein_core::test_models::formation::{random_formation, shape_alliances};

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

impl<const D: usize> Observer<D> for Last {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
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
            let (m, y0) = random_formation::<2>(7, 1500, 10, true, true, LeaderPotentialKind::Sigma);
            let integ = Box::new(SemiImplicitEuler::new(y0.len(), 0.01));
            let mut last = Last(Vec::new());
            let (_, sim) = simulate(&m, integ, &y0, RunSettings { t_end: 0.5, output_dt: 0.25 }, &mut last).unwrap();
            // The default search at this size: Verlet lists, rebuilt along the run.
            let builds = sim.model().neighbors.verlet_builds();
            assert!(builds >= 2, "{builds} builds");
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

#[test]
fn trajectories_are_identical_at_every_simd_width() {
    // The pair kernel compiled for SSE2, AVX2 and AVX-512 (those this
    // processor runs) computes the same operations in the same order: the
    // same trajectory to the last bit, in 2-D and 3-D. The level is the
    // process's, and other tests running meanwhile see only a different speed.
    fn run<const D: usize>(level: skein_core::simd::Level) -> Vec<f64> {
        skein_core::simd::set_level(Some(level)).unwrap();
        let (m, y0) = random_formation::<D>(11, 1200, 10, true, true, LeaderPotentialKind::Sigma);
        let integ = Box::new(SemiImplicitEuler::new(y0.len(), 0.01));
        let mut last = Last(Vec::new());
        simulate(&m, integ, &y0, RunSettings { t_end: 0.3, output_dt: 0.3 }, &mut last).unwrap();
        last.0
    }
    let levels = skein_core::simd::available();
    assert_eq!(levels[0], skein_core::simd::Level::Sse2);
    let (base2, base3) = (run::<2>(levels[0]), run::<3>(levels[0]));
    assert!(base2.iter().chain(&base3).all(|v| v.is_finite()));
    for &level in &levels[1..] {
        assert_eq!(first_difference(&base2, &run::<2>(level)), None, "2-D, {level}");
        assert_eq!(first_difference(&base3, &run::<3>(level)), None, "3-D, {level}");
    }
    skein_core::simd::set_level(None).unwrap();
    eprintln!("compared: {levels:?}");
}

/// Bit patterns of a slice, for exact comparisons that name the first difference.
fn first_difference(a: &[f64], b: &[f64]) -> Option<(usize, f64, f64)> {
    a.iter().zip(b).enumerate().find(|(_, (x, y))| x.to_bits() != y.to_bits()).map(|(k, (x, y))| (k, *x, *y))
}

#[test]
fn verlet_right_hand_side_equals_all_pairs_bit_for_bit_before_and_after_moves() {
    // Each agent senses the others of its list in ascending index, as in the
    // all-pairs loop, so the sums agree in every bit: at the build, after
    // moves inside the skin (no rebuild, pairs entering and leaving range)
    // and after a move that forces a rebuild.
    for (proximity, seed) in [(false, 3), (true, 4)] {
        let (mut m, mut y) = random_formation::<2>(seed, 2000, 20, proximity, true, LeaderPotentialKind::Sigma);
        m.resample_topology(&y);
        let n = m.n();
        let half_skin = 0.5 * m.neighbors.skin * m.law.pair.range;
        let mut rng = skein_core::initial::Uniform::new(seed + 100);
        let (mut verlet, mut brute) = (vec![0.0; y.len()], vec![0.0; y.len()]);
        let mut check = |m: &mut skein_core::Model<2>, y: &[f64]| {
            m.neighbors.mode = SearchMode::Verlet;
            m.rhs(0.3, y, &mut verlet);
            m.neighbors.mode = SearchMode::AllPairs;
            m.rhs(0.3, y, &mut brute);
            assert_eq!(first_difference(&verlet, &brute), None);
            m.neighbors.verlet_builds()
        };
        assert_eq!(check(&mut m, &y), 1);
        let y0 = y.clone();
        let pairs0 = m.pairs_in_range(&y0[..n * 2]);
        // Every agent moved by 0.9 of the half skin in a random direction.
        for i in 0..n {
            let a = std::f64::consts::TAU * rng.unit();
            y[2 * i] = y0[2 * i] + 0.9 * half_skin * a.cos();
            y[2 * i + 1] = y0[2 * i + 1] + 0.9 * half_skin * a.sin();
        }
        assert_eq!(check(&mut m, &y), 1, "moves inside the skin keep the lists");
        // The moves changed which pairs are in range: the lists did real work.
        let mut before = Vec::new();
        let mut after = Vec::new();
        m.neighbors.mode = SearchMode::AllPairs;
        m.for_each_pair_in_range(&y0[..n * 2], |i, j, _| before.push([i, j]));
        m.for_each_pair_in_range(&y[..n * 2], |i, j, _| after.push([i, j]));
        let entered = after.iter().filter(|p| before.binary_search(p).is_err()).count();
        assert!(entered > 100, "only {entered} pairs entered range");
        assert!(2 * before.len() as u64 == pairs0);
        // One agent beyond the half skin: the lists are rebuilt.
        y[0] = y0[0] + 1.01 * half_skin;
        y[1] = y0[1];
        assert_eq!(check(&mut m, &y), 2, "a move beyond half the skin rebuilds");
    }
}

#[test]
fn verlet_pairs_equal_all_pairs_and_grid_to_the_bit() {
    let (mut m, y0) = random_formation::<3>(5, 1200, 7, true, false, LeaderPotentialKind::Quadratic);
    let x = &y0[..1200 * 3];
    let collect = |m: &mut skein_core::Model<3>, mode| {
        m.neighbors.mode = mode;
        let mut out = Vec::new();
        m.for_each_pair_in_range(x, |i, j, d2| out.push((i, j, d2.to_bits())));
        out
    };
    let verlet = collect(&mut m, SearchMode::Verlet);
    let brute = collect(&mut m, SearchMode::AllPairs);
    assert!(verlet.len() > 1200 * 3, "{}", verlet.len());
    assert_eq!(verlet, brute, "same pairs, same order, same distances");
    let mut grid = collect(&mut m, SearchMode::Grid);
    grid.sort_unstable();
    assert_eq!(grid, brute, "the grid finds the same set");
}

#[test]
fn energy_and_metrics_are_the_same_for_every_search_and_thread_count_and_equal_the_plain_sums() {
    // 10 000 agents: three blocks of the pair folds, with failed agents
    // (an AA among them) left out of every sum.
    let n = 10_000;
    let (mut m, y0) = random_formation::<2>(11, n, 40, true, true, LeaderPotentialKind::Sigma);
    for i in [0, 17, 4095, 4096, 9999] {
        m.structure.fail(i);
    }
    let x = &y0[..n * 2];
    let sample = |m: &mut skein_core::Model<2>, mode, threads: usize| {
        m.neighbors.mode = mode;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| (m.energy(0.7, &y0), m.sample_metrics(0.7, &y0)))
    };
    let (e, s) = sample(&mut m, SearchMode::AllPairs, 1);
    for (mode, threads) in
        [(SearchMode::Verlet, 1), (SearchMode::Verlet, 2), (SearchMode::Verlet, 4), (SearchMode::AllPairs, 2)]
    {
        let (e2, s2) = sample(&mut m, mode, threads);
        assert_eq!(e.j.to_bits(), e2.j.to_bits(), "{mode:?} on {threads} threads: J");
        assert_eq!(e.v_a.to_bits(), e2.v_a.to_bits(), "{mode:?} on {threads} threads: V_a");
        assert_eq!(s.energy.j.to_bits(), s2.energy.j.to_bits());
        assert_eq!(s.min_pair_distance.to_bits(), s2.min_pair_distance.to_bits());
    }
    // Against one plain sum over the pairs in all-pairs order.
    let st = &m.structure;
    let (mut v_a, mut min_d2, mut pairs) = (0.0, f64::INFINITY, 0);
    m.for_each_pair_in_range(x, |i, j, d2| {
        if !st.is_failed(i) && !st.is_failed(j) {
            let a = st.alliance_of(i);
            v_a += m.pair_energy(d2, m.law.attracts(a == st.alliance_of(j), st.is_shaped(a)));
            min_d2 = min_d2.min(d2);
            pairs += 1;
        }
    });
    assert!(pairs > n * 5, "{pairs}");
    assert!((e.v_a - v_a).abs() <= 1e-12 * v_a.abs(), "{} against {v_a}", e.v_a);
    assert_ne!(e.v_a, 0.0);
    assert_eq!(s.min_pair_distance, min_d2.sqrt());
}

#[test]
fn verlet_close_pairs_are_the_collisions_of_the_brute_force_search() {
    // Agents moved toward their nearest neighbour after the lists were built
    // (inside the skin: no rebuild) end at distances below, at and above
    // d_safe: the close pairs kept at the build still find every collided
    // pair. Then an agent dropped onto another far away (a rebuild).
    let (mut m, mut y) = random_formation::<2>(6, 1000, 5, false, true, LeaderPotentialKind::Quadratic);
    let d_safe = 0.3;
    m.law.pair = skein_core::potential::PairPotential::new(10.0, 1.0, 0.2, d_safe, 1.0, 5.0, 0.01).unwrap();
    m.neighbors.mode = SearchMode::Verlet;
    let n = m.n();
    let brute = |x: &[f64]| {
        let mut out = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let d2 = (x[2 * i] - x[2 * j]).powi(2) + (x[2 * i + 1] - x[2 * j + 1]).powi(2);
                if d2 <= d_safe * d_safe {
                    out.push([i as u32, j as u32]);
                }
            }
        }
        out
    };
    let mut close = Vec::new();
    assert!(m.collided_pairs_into(&y[..2 * n], &mut close));
    assert!(close.is_empty(), "initial pairs are 0.4 apart: {close:?}");
    let half_skin = 0.5 * m.neighbors.skin * m.law.pair.range;
    let mut moved = vec![false; n];
    for i in 0..n {
        let nearest = (0..n)
            .filter(|&j| j != i)
            .map(|j| (j, (y[2 * i] - y[2 * j]).hypot(y[2 * i + 1] - y[2 * j + 1])))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        let (j, d) = nearest;
        if moved[i] || moved[j] || d > 0.9 * half_skin + d_safe {
            continue;
        }
        // Stop short of d_safe, on it, or past it, in turn.
        let target = [0.5, 1.0, 1.5][i % 3] * d_safe;
        let step = (d - target).min(0.9 * half_skin);
        let (ux, uy) = ((y[2 * j] - y[2 * i]) / d, (y[2 * j + 1] - y[2 * i + 1]) / d);
        y[2 * i] += ux * step;
        y[2 * i + 1] += uy * step;
        moved[i] = true;
        moved[j] = true;
    }
    let expected = brute(&y[..2 * n]);
    assert!(m.collided_pairs_into(&y[..2 * n], &mut close));
    assert!(expected.len() >= 20, "{expected:?}");
    assert_eq!(close, expected);
    assert_eq!(m.neighbors.verlet_builds(), 1);
    // Agent 0 onto agent n − 1: a move far beyond the skin.
    y[0] = y[2 * (n - 1)];
    y[1] = y[2 * (n - 1) + 1];
    let expected = brute(&y[..2 * n]);
    assert!(expected.contains(&[0, n as u32 - 1]));
    assert!(m.collided_pairs_into(&y[..2 * n], &mut close));
    assert_eq!(close, expected);
    assert_eq!(m.neighbors.verlet_builds(), 2);
}

#[test]
fn verlet_trajectory_equals_all_pairs_bit_for_bit_through_rebuilds() {
    let run = |mode: SearchMode| {
        let (mut m, y0) = random_formation::<2>(8, 1500, 10, true, true, LeaderPotentialKind::Sigma);
        m.neighbors.mode = mode;
        let integ = Box::new(SemiImplicitEuler::new(y0.len(), 0.01));
        let mut last = Last(Vec::new());
        let (report, sim) = simulate(&m, integ, &y0, RunSettings { t_end: 0.5, output_dt: 0.25 }, &mut last).unwrap();
        (last.0, sim.model().neighbors.verlet_builds(), report.collisions)
    };
    let (verlet, builds, collisions) = run(SearchMode::Verlet);
    let (brute, _, brute_collisions) = run(SearchMode::AllPairs);
    assert!(builds >= 3, "the lists were rebuilt {builds} times");
    assert_eq!(first_difference(&verlet, &brute), None);
    assert_eq!(collisions, brute_collisions);
}

#[test]
fn verlet_trajectory_equals_all_pairs_with_failures_shapes_and_delayed_messages() {
    // The Verlet path passes the same hooks as the all-pairs loop: failed
    // agents are not sensed and send nothing (one of them an AA, so a
    // take-over happens along the run), shaped alliances switch the
    // attraction off and add the slot springs, and with a communication
    // model the neighbours' and the leader's messages are the received ones.
    // Sampled sensing takes the grid (the lists hold true positions only),
    // whose sums differ from the all-pairs loop's by rounding, which a shaped
    // swarm amplifies (measured: 1e-13 at the start, 5e-3 after 0.5 s), so
    // that run is compared with the grid's instead, to the bit.
    let cases = [(false, false, false), (true, false, false), (false, true, false), (true, true, true)];
    for (shapes, comm, sampled) in cases {
        let run = |mode: SearchMode| {
            let (mut m, y0) = random_formation::<2>(9, 600, 6, true, true, LeaderPotentialKind::Sigma);
            if shapes {
                shape_alliances(&mut m, 0);
            }
            if comm {
                let link = Link { rate: 10.0, latency: 0.03, jitter: 0.01, loss: 0.1, ..Link::CONTINUOUS };
                let sensing = if sampled { Sensing::Sampled { rate: 10.0 } } else { Sensing::Exact };
                let (leader, intra, inter) = (link.clone(), link.clone(), link);
                let config = CommConfig { leader, intra, inter, sensing, seed: 5, ..CommConfig::default() };
                m.comm = Some(config);
            }
            let aa = m.structure.alliances()[0].aa;
            let doomed = [aa, 17, 300, 599];
            m.events = doomed.iter().map(|&i| Event { t: 0.2, action: Action::Fail(i) }).collect();
            m.neighbors.mode = mode;
            let integ = Box::new(SemiImplicitEuler::new(y0.len(), 0.01));
            let mut last = Last(Vec::new());
            let (report, sim) =
                simulate(&m, integ, &y0, RunSettings { t_end: 0.4, output_dt: 0.2 }, &mut last).unwrap();
            let m = sim.model();
            assert_eq!(m.structure.alive(), 600 - doomed.len());
            assert_ne!(m.structure.alliances()[0].aa, aa, "alliance 0 elected a new AA");
            (last.0, m.neighbors.verlet_builds(), report.records.len())
        };
        let (verlet, builds, records) = run(SearchMode::Verlet);
        let reference = if sampled { SearchMode::Grid } else { SearchMode::AllPairs };
        let (other, _, other_records) = run(reference);
        assert_eq!(records, other_records);
        assert!(builds >= 2, "the lists were rebuilt {builds} times");
        assert_eq!(first_difference(&verlet, &other), None, "shapes {shapes}, comm {comm}, sampled {sampled}");
    }
}
