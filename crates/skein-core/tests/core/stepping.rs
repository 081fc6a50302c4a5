//! A [`Simulation`] steps as [`Simulation::run`] does, and a [`Model`] is
//! configuration only: simulations started from one model, stepped in
//! turn, each equal a run of a freshly built model bit for bit.

use std::ops::ControlFlow;

use skein_core::comm::{CommConfig, Link};
use skein_core::events::{Action, Event};
use skein_core::integrate::{Dopri5, Dopri5Options, Integrator};
use skein_core::model::Model;
use skein_core::potential::LeaderPotentialKind;
use skein_core::simulation::{Observer, Outcome, RunSettings, Sample, SimError, Simulation};
use skein_core::test_models::formation::random_formation;

/// A proximity swarm of two alliances with a radio, a failure of an AA
/// (elected after 0.2 s) and a spacing change: every kind of stop.
fn model(seed: u64) -> (Model<2>, Vec<f64>) {
    let (mut m, y0) = random_formation::<2>(seed, 12, 2, true, false, LeaderPotentialKind::Sigma);
    let link = Link { rate: 10.0, latency: 0.03, jitter: 0.01, loss: 0.1, ..Link::CONTINUOUS };
    m.comm = Some(CommConfig { leader: link.clone(), intra: link.clone(), inter: link, seed, ..CommConfig::default() });
    let aa = m.structure.alliances()[0].aa;
    m.formation.takeover_delay = 0.2;
    m.events = vec![Event { t: 0.7, action: Action::Fail(aa) }, Event { t: 1.1, action: Action::Spacing(1.3) }];
    (m, y0)
}

fn dopri(n: usize) -> Box<dyn Integrator> {
    Box::new(Dopri5::new(n, Dopri5Options { rtol: 1e-7, atol: 1e-9, ..Default::default() }))
}

/// Every output sample.
#[derive(Default)]
struct Samples(Vec<(u64, f64, Vec<f64>)>);

impl Observer<2> for Samples {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        self.0.push((s.index, s.t, s.y.to_vec()));
        ControlFlow::Continue(())
    }
}

#[test]
fn two_simulations_of_one_model_stepped_in_turn_equal_a_fresh_run() {
    let (m, y0) = model(3);
    let t_end = 2.0;
    let mut a = Simulation::new(&m, dopri(y0.len()), &y0).unwrap();
    let mut b = Simulation::new(&m, dopri(y0.len()), &y0).unwrap();
    a.set_stop_time(t_end);
    b.set_stop_time(t_end);
    let mut steps = 0;
    while a.t() < t_end {
        let (sa, sb) = (a.step().unwrap(), b.step().unwrap());
        assert_eq!(sa, sb);
        assert_eq!(a.y(), b.y());
        steps += 1;
    }
    assert_eq!(b.t(), t_end);
    // The configuration is untouched: a fresh model's run is the same.
    let (fresh, _) = model(3);
    let mut c = Simulation::new(&fresh, dopri(y0.len()), &y0).unwrap();
    let report = c.run(RunSettings { t_end, output_dt: 0.1 }, &mut Samples::default());
    assert_eq!(report.outcome, Outcome::Completed);
    assert_eq!(c.y(), a.y());
    assert_eq!(c.stats(), a.stats());
    assert_eq!(c.records(), a.records());
    assert_eq!(c.comm().unwrap().total(), a.comm().unwrap().total());
    assert_eq!(report.stats.steps_accepted, steps);
    assert!(report.records.len() >= 3, "failure, take-over, change: {:?}", report.records);
    assert!(c.model().structure.is_failed(m.structure.alliances()[0].aa));
    assert!(!m.structure.is_failed(m.structure.alliances()[0].aa), "the configuration never fails");
    assert!(report.graph_switches > 0 && c.comm().unwrap().total().sent > 0);
}

#[test]
fn a_hand_loop_sampling_by_dense_output_gives_the_run_s_samples() {
    let (m, y0) = model(5);
    let settings = RunSettings { t_end: 1.5, output_dt: 0.05 };
    let mut expected = Samples::default();
    Simulation::new(&m, dopri(y0.len()), &y0).unwrap().run(settings, &mut expected);
    let mut sim = Simulation::new(&m, dopri(y0.len()), &y0).unwrap();
    sim.set_stop_time(settings.t_end);
    let mut got = vec![(0, 0.0, sim.y().to_vec())];
    let mut k = 1;
    let mut buf = vec![0.0; y0.len()];
    while sim.t() < settings.t_end {
        sim.step().unwrap();
        while k < settings.samples() && settings.output_time(k) <= sim.t() {
            let tk = settings.output_time(k);
            sim.interpolate(tk, &mut buf).unwrap();
            got.push((k, tk, buf.clone()));
            k += 1;
        }
    }
    assert_eq!(got, expected.0);
    // Outside the last step there is no dense output.
    let (from, to) = (sim.integrator().t_prev(), sim.t());
    assert_eq!(sim.interpolate(from - 1e-3, &mut buf), Err(SimError::OutsideStep { t: from - 1e-3, from, to }));
    // At the stop time a step is refused until the stop is raised.
    assert!(matches!(sim.step(), Err(SimError::AtStopTime { .. })));
    sim.set_stop_time(2.0);
    assert!(sim.step().unwrap().t > settings.t_end);
}

#[test]
fn advance_to_a_stop_equals_the_uninterrupted_run() {
    // 0.7 s is an event time, so a stop anyway: advancing to it and on is
    // the uninterrupted run, step for step.
    let (m, y0) = model(7);
    let mut whole = Simulation::new(&m, dopri(y0.len()), &y0).unwrap();
    whole.advance_to(1.5).unwrap();
    let mut parts = Simulation::new(&m, dopri(y0.len()), &y0).unwrap();
    parts.advance_to(0.7).unwrap();
    assert_eq!(parts.t(), 0.7);
    assert!(parts.records().is_empty(), "the failure at 0.7 s applies when the next step starts");
    parts.advance_to(1.5).unwrap();
    assert_eq!((parts.y(), parts.stats(), parts.records()), (whole.y(), whole.stats(), whole.records()));
}

#[test]
fn bad_starts_are_errors() {
    let (m, y0) = model(1);
    let short = &y0[..y0.len() - 1];
    assert!(matches!(Simulation::new(&m, dopri(y0.len()), short), Err(SimError::Setup { .. })));
    let mut bad = m.clone();
    bad.comm.as_mut().unwrap().intra.loss = 2.0;
    match Simulation::new(&bad, dopri(y0.len()), &y0) {
        Err(SimError::Setup { message }) => assert!(message.contains("comm.intra.loss"), "{message}"),
        other => panic!("{other:?}"),
    }
    let mut bad = m.clone();
    bad.events = vec![Event { t: 0.0, action: Action::Fail(99) }];
    assert!(matches!(Simulation::new(&bad, dopri(y0.len()), &y0), Err(SimError::Event { t: 0.0, .. })));
}
