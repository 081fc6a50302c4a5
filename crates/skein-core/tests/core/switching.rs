//! Proximity mode: the driver stops exactly on every dwell instant, keeps
//! each edge's flag consistent with `r_s` at every step end, and locates the
//! `r_s` crossings so that the solution converges at the tolerance.

use std::ops::ControlFlow;

use skein_core::integrate::{Dopri5, Dopri5Options, Rk4};
use skein_core::simulate::{Observer, Outcome, RunSettings, Sample, StepInfo, simulate};
use skein_core::test_models::formation::spreading_formation;
use skein_core::topology::TopologyMode;

#[derive(Default)]
struct StepLog {
    ends: Vec<f64>,
    inconsistent: usize,
    last: Vec<f64>,
    crossings: u64,
    /// How far past r_s a flag may lag: the root is found on the dense
    /// output, and the redone step differs from it by the local error.
    slack: f64,
}

impl Observer<2> for StepLog {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        self.last = s.y.to_vec();
        ControlFlow::Continue(())
    }

    fn step(&mut self, s: &StepInfo<'_, 2>) -> ControlFlow<()> {
        self.ends.push(s.t);
        let topo = &s.model.topology;
        self.crossings = topo.crossings();
        let TopologyMode::Proximity(p) = topo.mode else { unreachable!() };
        for (e, &[i, j]) in topo.edges().iter().enumerate() {
            let d = (s.model.position(s.y, i as usize) - s.model.position(s.y, j as usize)).norm();
            // Flags agree with the geometry up to the root-finding tolerance.
            if topo.is_active(e) && d > p.r_s + self.slack || !topo.is_active(e) && d < p.r_s - self.slack {
                self.inconsistent += 1;
            }
        }
        ControlFlow::Continue(())
    }
}

/// The spreading swarm with a dwell of 0.25 s.
fn spreading(seed: u64) -> (skein_core::Model<2>, Vec<f64>) {
    spreading_formation(seed, 0.25)
}

#[test]
fn dwell_instants_and_crossings_are_stops() {
    let (m, y0) = spreading(5);
    let mut log = StepLog { slack: 1e-9, ..Default::default() };
    let integ = Dopri5::new(y0.len(), Dopri5Options { rtol: 1e-8, atol: 1e-10, ..Default::default() });
    let (r, _sim) = simulate(&m, Box::new(integ), &y0, RunSettings { t_end: 2.0, output_dt: 0.1 }, &mut log).unwrap();
    assert_eq!(r.outcome, Outcome::Completed);
    assert_eq!(log.inconsistent, 0);
    // Every dwell instant k·0.25 below t_end is a step end, exactly.
    for k in 1..8 {
        let tk = k as f64 * 0.25;
        assert!(log.ends.contains(&tk), "dwell instant {tk} missed");
    }
    assert!(log.crossings >= 3, "only {} r_s crossings: the case does not exercise them", log.crossings);
    // Fixed steps land on the dwell instants too.
    let (m, y0) = spreading(5);
    // RK4's dense output is of order 3, its steps of order 4.
    let mut log = StepLog { slack: 1e-6, ..Default::default() };
    let rk4 = Rk4::new(y0.len(), 0.003);
    simulate(&m, Box::new(rk4), &y0, RunSettings { t_end: 1.0, output_dt: 0.1 }, &mut log).unwrap();
    for k in 1..4 {
        assert!(log.ends.contains(&(k as f64 * 0.25)));
    }
    assert_eq!(log.inconsistent, 0);
}

#[test]
fn located_crossings_converge_at_the_tolerance() {
    let run = |rtol: f64| {
        let (m, y0) = spreading(5);
        let mut log = StepLog { slack: 1e-6, ..Default::default() };
        let integ = Dopri5::new(y0.len(), Dopri5Options { rtol, atol: rtol * 1e-2, ..Default::default() });
        let (r, _sim) =
            simulate(&m, Box::new(integ), &y0, RunSettings { t_end: 2.0, output_dt: 0.5 }, &mut log).unwrap();
        assert_eq!(r.outcome, Outcome::Completed);
        (log.last, log.crossings)
    };
    let (reference, crossings) = run(1e-12);
    assert!(crossings >= 3, "{crossings}");
    // Measured: 7.3e-7 and 1.6e-8; stepping over the crossings instead of
    // stopping on them gives 4.4e-3 at rtol 1e-7.
    for (rtol, bound) in [(1e-7, 1e-5), (1e-9, 2e-7)] {
        let (y, _) = run(rtol);
        let err = y.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(err < bound, "rtol {rtol:e}: error {err:e}");
    }
}

/// With `Crossings::StepEnd` no crossing ends a step: a fixed-step run
/// takes exactly `t_end / dt` steps, and the flags still agree with the
/// geometry at every step end.
#[test]
fn step_end_crossings_keep_the_fixed_steps() {
    let (mut m, y0) = spreading(5);
    let TopologyMode::Proximity(mut p) = m.topology.mode else { unreachable!() };
    p.crossings = skein_core::topology::Crossings::StepEnd;
    m.topology.mode = TopologyMode::Proximity(p);
    let mut log = StepLog { slack: 0.0, ..Default::default() };
    let rk4 = Rk4::new(y0.len(), 0.005);
    let (r, _sim) = simulate(&m, Box::new(rk4), &y0, RunSettings { t_end: 1.0, output_dt: 0.1 }, &mut log).unwrap();
    assert_eq!(r.outcome, Outcome::Completed);
    assert_eq!(r.stats.steps_accepted, 200);
    assert_eq!(log.inconsistent, 0);
    assert!(log.crossings >= 3, "{}", log.crossings);
}
