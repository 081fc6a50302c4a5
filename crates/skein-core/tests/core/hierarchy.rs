//! The hierarchy at work: formation shapes, failures, AA take-over and
//! timed events (docs/model.md §2, §8, §14).

use skein_core::Vector;
use skein_core::control::Limits;
use skein_core::events::{Action, Event, Record, Reported};
use skein_core::integrate::OdeSystem;
use skein_core::integrate::{Dopri5, Dopri5Options, IntegrateError, Integrator, Stats};
use skein_core::leader::{Leader, Mission};
use skein_core::model::Model;
use skein_core::obstacle::Obstacles;
use skein_core::potential::LeaderPotentialKind;
use skein_core::shape::{SlotFrame, heading};
use skein_core::simulate::{Observer, Outcome, RunReport, RunSettings, Sample, simulate};
use skein_core::simulation::Simulation;
use skein_core::structure::{Alliance, Structure, TakeoverRule};
use skein_core::test_models::formation::{paper_law, random_formation, shape_alliances, shape_number};
use skein_core::topology::{Proximity, Topology};
use std::ops::ControlFlow;

/// One alliance of `n` agents (agent 0 the AA) on a complete graph, the
/// paper's gains with the quadratic leader potential, the leader at the
/// origin flying at `v_l`; agents scattered within 3 m behind it.
fn alliance<const D: usize>(n: usize, v_l: Vector<D>) -> (Model<D>, Vec<f64>) {
    let members: Vec<usize> = (0..n).collect();
    let structure = Structure::new(n, vec![Alliance { aa: 0, members, offset: Vector::<D>::zeros() }]).unwrap();
    let edges: Vec<[usize; 2]> = (0..n).flat_map(|i| (i + 1..n).map(move |j| [i, j])).collect();
    let leader = Leader::constant(Vector::<D>::zeros(), v_l, Vector::<D>::zeros());
    let model = Model::new(
        paper_law(LeaderPotentialKind::Quadratic),
        structure,
        Topology::fixed(n, &edges).unwrap(),
        leader,
        Obstacles::none(1.0),
    );
    let mut y0 = Vec::new();
    for i in 0..n {
        let mut x = Vector::<D>::zeros();
        x[0] = -1.0 - (i % 3) as f64;
        x[1] = 1.5 * (i / 3) as f64 - 0.7 * (i % 2) as f64;
        y0.extend_from_slice(x.as_slice());
    }
    y0.extend(std::iter::repeat_n(0.0, n * D));
    (model, y0)
}

/// The largest `|x_i − (x_l + c_a + p_i)|` over the agents at state `y`, time `t`.
fn slot_error<const D: usize>(model: &Model<D>, t: f64, y: &[f64]) -> f64 {
    let l = model.leader.state(t);
    let frame = model.frame(&l);
    (0..model.n())
        .filter(|&i| !model.structure.is_failed(i))
        .map(|i| {
            let target =
                l.x + model.structure.offset_of(i) + model.world_slot(i, frame).unwrap_or_else(Vector::<D>::zeros);
            (model.position(y, i) - target).norm()
        })
        .fold(0.0, f64::max)
}

#[test]
fn every_shape_converges_to_its_slots() {
    // The leader flies along (1, 2): the world frame turns the shapes so
    // that "forward" is that heading.
    for k in 0..6 {
        for n in [4, 5, 7] {
            let (mut model, y0) = alliance::<2>(n, Vector::<2>::new(1.0, 2.0));
            shape_alliances(&mut model, k);
            let (report, j, end) = run_to_end(&mut model, &y0, 60.0);
            assert_eq!(report.outcome, Outcome::Completed);
            let mut formation = [0.0];
            model.formation_errors(60.0, &end, &mut formation);
            let shape = shape_number::<2>(k, n);
            assert!(formation[0] < 1e-2, "{shape:?}, {n} agents: formation error {}", formation[0]);
            let e = slot_error(&model, 60.0, &end);
            assert!(e < 1e-2, "{shape:?}, {n} agents: an agent is {e} from its slot");
            assert!(report.collisions.is_empty());
            // J never increases with constant slots.
            let scale = 1.0 + j[0].abs();
            let rise = j.windows(2).map(|w| (w[1] - w[0]) / scale).fold(0.0, f64::max);
            assert!(rise < 1e-8, "{shape:?}: J rose by {rise:e}");
        }
    }
}

/// Runs `model` from `y0` to `t_end` (Dopri5 at rtol 1e-9, samples every
/// 0.1 s); returns the report, `J` at every sample and the final state.
fn run_to_end<const D: usize>(model: &mut Model<D>, y0: &[f64], t_end: f64) -> (RunReport, Vec<f64>, Vec<f64>) {
    struct Last(Vec<f64>, Vec<f64>);
    impl<const D: usize> Observer<D> for Last {
        fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
            self.0.push(s.model.energy(s.t, s.y).j);
            self.1 = s.y.to_vec();
            ControlFlow::Continue(())
        }
    }
    let integ = Dopri5::new(y0.len(), Dopri5Options { rtol: 1e-9, atol: 1e-11, ..Default::default() });
    let mut last = Last(Vec::new(), Vec::new());
    let settings = RunSettings { t_end, output_dt: 0.1 };
    let (report, sim) = simulate(model, Box::new(integ), y0, settings, &mut last).unwrap();
    // The model as the run left it (failures and take-overs applied).
    *model = sim.model().clone();
    (report, last.0, last.1)
}

#[test]
fn wedge_points_along_the_leader_heading() {
    let v = Vector::<2>::new(0.0, 1.5);
    let (mut model, y0) = alliance::<2>(5, v);
    shape_alliances(&mut model, 2); // the wedge
    let (_, _, end) = run_to_end(&mut model, &y0, 60.0);
    // The AA (the tip) is the agent farthest along the heading; the others
    // trail symmetrically behind it.
    let (c, s) = heading(&v);
    let along = |i: usize| model.position(&end, i).dot(&Vector::<2>::new(c, s));
    for i in 1..5 {
        assert!(along(i) < along(0) - 0.5, "agent {i} is not behind the tip");
    }
    let lateral = |i: usize| {
        model.position(&end, i).dot(&Vector::<2>::new(-s, c)) - model.position(&end, 0).dot(&Vector::<2>::new(-s, c))
    };
    assert!((lateral(1) + lateral(2)).abs() < 1e-6, "first pair not symmetric: {} {}", lateral(1), lateral(2));
}

#[test]
fn j_never_increases_with_constant_shapes_on_random_scenarios() {
    for seed in 0..40 {
        let n = 4 + (seed % 6) as usize;
        let alliances = 1 + (seed % 3) as usize;
        let (mut model, y0) = random_formation::<2>(seed, n, alliances, false, false, LeaderPotentialKind::Sigma);
        shape_alliances(&mut model, seed as usize);
        let (report, j, _) = run_to_end(&mut model, &y0, 20.0);
        assert_eq!(report.outcome, Outcome::Completed, "seed {seed}");
        let scale = 1.0 + j[0].abs();
        let rise = j.windows(2).map(|w| (w[1] - w[0]) / scale).fold(0.0, f64::max);
        assert!(rise < 1e-7, "seed {seed}: J rose by {rise:e}");
    }
    for seed in 0..10 {
        let (mut model, y0) = random_formation::<3>(seed, 6, 2, false, false, LeaderPotentialKind::Quadratic);
        shape_alliances(&mut model, seed as usize);
        let (_, j, _) = run_to_end(&mut model, &y0, 20.0);
        let scale = 1.0 + j[0].abs();
        let rise = j.windows(2).map(|w| (w[1] - w[0]) / scale).fold(0.0, f64::max);
        assert!(rise < 1e-7, "3-D seed {seed}: J rose by {rise:e}");
    }
}

#[test]
fn turning_slots_follow_the_heading() {
    // The leader turns (constant acceleration across its velocity); slots
    // in the heading frame keep the column behind it, world-frame ones do not.
    let mut result = Vec::new();
    for frame in [SlotFrame::Heading, SlotFrame::World] {
        let (mut model, y0) = alliance::<2>(4, Vector::<2>::new(1.0, 0.0));
        model.leader = Leader::constant(Vector::<2>::zeros(), Vector::<2>::new(1.0, 0.0), Vector::<2>::new(0.0, 0.05));
        model.formation.frame = frame;
        let al = &model.structure.alliances()[0];
        let slots = skein_core::shape::ShapeKind::<2>::Column.slots(&al.members, al.aa, 1.2).unwrap();
        model.structure.set_slots(0, slots.as_deref()).unwrap();
        let (_, _, end) = run_to_end(&mut model, &y0, 40.0);
        // Behind the leader's current heading?
        let l = model.leader.state(40.0);
        let (c, s) = heading(&l.v);
        let lateral = (1..4)
            .map(|i| (model.position(&end, i) - model.position(&end, 0)).dot(&Vector::<2>::new(-s, c)).abs())
            .fold(0.0, f64::max);
        result.push(lateral);
    }
    assert!(result[0] < 0.05, "heading frame: the column is {} off the heading", result[0]);
    assert!(result[1] > 1.0, "world frame: the column stays along x ({})", result[1]);
}

#[test]
fn a_failed_agent_exerts_no_force_and_stays_put() {
    let (mut model, mut y) = random_formation::<2>(3, 9, 2, false, false, LeaderPotentialKind::Sigma);
    model.resample_topology(&y);
    let mut records = Vec::new();
    model.apply(1.0, &Action::Fail(4), &mut y, &mut records).unwrap();
    assert!(matches!(records[0], Record::Failure { agent: 4, .. }));
    assert_eq!(model.velocity(&y, 4), Vector::<2>::zeros(), "its velocity is zeroed");
    let controls = |y: &[f64]| {
        let mut u = vec![0.0; 18];
        model.controls(1.0, y, &mut u);
        u
    };
    let u = controls(&y);
    // Move the failed agent onto another agent, and far away: nobody notices.
    for place in [model.position(&y, 2) + Vector::<2>::new(0.3, 0.0), Vector::<2>::new(1e6, 0.0)] {
        let mut moved = y.clone();
        moved[8..10].copy_from_slice(place.as_slice());
        moved[18 + 8..18 + 10].copy_from_slice(&[3.0, -2.0]);
        assert_eq!(controls(&moved), u, "the others' controls changed when the failed agent moved");
    }
    assert_eq!(&u[8..10], &[0.0, 0.0]);
    let mut dydt = vec![1.0; 36];
    model.rhs(1.0, &y, &mut dydt);
    assert_eq!(&dydt[8..10], &[0.0, 0.0], "it does not move");
    assert_eq!(&dydt[18 + 8..18 + 10], &[0.0, 0.0]);
    // No edge of the graph touches it any more.
    assert_eq!(model.topology.neighbors(4).count(), 0);
    assert!(model.topology.active_edges().all(|[i, j]| i != 4 && j != 4));
}

/// A proximity-topology alliance of 6 whose AA fails at `t_fail`; the
/// election comes `delay` later.
fn failing_proximity_alliance(delay: f64, rule: TakeoverRule) -> (Model<2>, Vec<f64>) {
    let (mut model, y0) = alliance::<2>(6, Vector::<2>::new(1.0, 0.0));
    model.topology = Topology::proximity(6, Proximity::new(6.0, 5.0, 1.0, 0.1, true).unwrap());
    model.formation.takeover = rule;
    model.formation.takeover_delay = delay;
    model.events = vec![Event { t: 12.3, action: Action::Fail(0) }];
    (model, y0)
}

#[test]
fn take_over_within_one_dwell_interval_and_the_new_aa_converges() {
    for (delay, rule) in [(0.0, TakeoverRule::NearestAnchor), (0.1, TakeoverRule::HighestDegree)] {
        let (mut model, y0) = failing_proximity_alliance(delay, rule);
        let (report, _, end) = run_to_end(&mut model, &y0, 60.0);
        assert_eq!(report.outcome, Outcome::Completed);
        let takeovers: Vec<_> = report.records.iter().filter(|r| matches!(r, Record::Takeover { .. })).collect();
        assert_eq!(takeovers.len(), 1, "{:?}", report.records);
        let Record::Takeover { t, old, new: Some(new), .. } = *takeovers[0] else { panic!("no new AA") };
        assert_eq!(old, 0);
        assert!(t - 12.3 <= 0.1 + 1e-12 && t >= 12.3, "take-over at {t}, failure at 12.3");
        assert!(model.structure.is_aa(new) && !model.structure.is_aa(0));
        let mut aa = [0.0];
        model.aa_errors(60.0, &end, &mut aa);
        assert!(aa[0] < 1e-2, "rule {rule:?}: the new AA {new} is {} from the anchor", aa[0]);
    }
}

/// Dopri5 that tells the driver, at its first step ending at or after
/// each time, what the outside world reported then (as the recorder of a
/// distributed run does).
struct Told {
    inner: Dopri5,
    news: Vec<(f64, Reported)>,
}

impl Integrator for Told {
    fn name(&self) -> &'static str {
        "told"
    }
    fn reset(&mut self, sys: &dyn OdeSystem, t: f64, y: &[f64]) {
        self.inner.reset(sys, t, y)
    }
    fn step(&mut self, sys: &dyn OdeSystem, t_stop: f64) -> Result<(), IntegrateError> {
        self.inner.step(sys, t_stop)
    }
    fn redo(&mut self, sys: &dyn OdeSystem, t_new: f64) -> Result<(), IntegrateError> {
        self.inner.redo(sys, t_new)
    }
    fn t(&self) -> f64 {
        self.inner.t()
    }
    fn t_prev(&self) -> f64 {
        self.inner.t_prev()
    }
    fn y(&self) -> &[f64] {
        self.inner.y()
    }
    fn interpolate_range(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
        self.inner.interpolate_range(t, range, out)
    }
    fn stats(&self) -> Stats {
        self.inner.stats()
    }
    fn workspace_bytes(&self) -> usize {
        self.inner.workspace_bytes()
    }
    fn take_reported(&mut self, out: &mut Vec<Reported>) {
        let now = self.inner.t();
        out.extend(self.news.iter().filter(|(t, _)| *t <= now).map(|(_, r)| *r));
        self.news.retain(|(t, _)| *t > now);
    }
}

/// An integrator that reports a failure and, later, the AA elected
/// outside the model: the driver applies both at the end of the step that
/// heard them, the model (whose own election never comes: an infinite
/// take-over delay) follows the appointed AA, and the run records the
/// failure and one take-over to it.
#[test]
fn reported_failures_and_appointed_aas_are_applied_where_they_are_heard() {
    let (mut model, y0) = alliance::<2>(6, Vector::<2>::new(1.0, 0.0));
    model.formation.takeover_delay = f64::INFINITY;
    let inner = Dopri5::new(y0.len(), Dopri5Options { rtol: 1e-9, atol: 1e-11, ..Default::default() });
    let news = vec![(12.3, Reported::Fail(0)), (12.5, Reported::Appoint(3)), (13.0, Reported::Appoint(3))];
    let mut sim = Simulation::new(&model, Box::new(Told { inner, news }), &y0).unwrap();
    sim.set_stop_time(60.0);
    let (mut failed_at, mut led_by_3_at) = (None, None);
    while sim.t() < 60.0 {
        let report = sim.step().unwrap();
        if report.event && failed_at.is_none() {
            failed_at = Some(report.t);
        }
        if led_by_3_at.is_none() && sim.model().structure.is_aa(3) {
            led_by_3_at = Some(sim.t());
        }
    }
    let (failed_at, led_by_3_at) = (failed_at.unwrap(), led_by_3_at.unwrap());
    assert!((12.3..12.5).contains(&failed_at), "failure applied at {failed_at}");
    // The appointment applies after the step that heard it (at 12.5 or the step after).
    assert!(led_by_3_at >= 12.5, "agent 4 leads from {led_by_3_at}");
    let records = sim.records();
    let failures: Vec<_> = records.iter().filter(|r| matches!(r, Record::Failure { .. })).collect();
    let takeovers: Vec<_> = records.iter().filter(|r| matches!(r, Record::Takeover { .. })).collect();
    assert!(matches!(failures[..], [Record::Failure { agent: 0, aa_of: Some(0), .. }]), "{records:?}");
    // The second report of the same AA changes nothing.
    assert!(
        matches!(takeovers[..], [Record::Takeover { old: 0, new: Some(3), alliance: 0, t }] if *t >= 12.5),
        "{records:?}"
    );
    let mut aa = [0.0];
    sim.model().aa_errors(60.0, sim.y(), &mut aa);
    assert!(aa[0] < 1e-2, "the appointed AA is {} from the anchor", aa[0]);
}

#[test]
fn an_alliance_that_loses_every_member_leaves_the_others_flying() {
    let (mut model, y0) = random_formation::<2>(5, 6, 2, false, false, LeaderPotentialKind::Quadratic);
    let doomed: Vec<usize> = model.structure.alliances()[0].members.clone();
    model.events = doomed.iter().map(|&i| Event { t: 5.0, action: Action::Fail(i) }).collect();
    let (report, _, end) = run_to_end(&mut model, &y0, 60.0);
    assert_eq!(report.outcome, Outcome::Completed);
    assert!(report.records.iter().any(|r| matches!(r, Record::Takeover { alliance: 0, new: None, .. })));
    assert!(!model.structure.is_led(0) && model.structure.is_led(1));
    let m = model.sample_metrics(60.0, &end);
    assert!(m.max_velocity_error < 1e-3, "the surviving alliance: velocity error {}", m.max_velocity_error);
    let mut aa = [0.0; 2];
    model.aa_errors(60.0, &end, &mut aa);
    assert!(aa[0].is_nan() && aa[1] < 1e-3, "{aa:?}");
}

#[test]
fn formation_and_leader_events_take_effect_at_their_time() {
    // Two agents settle at d_a; at t = 10 s d_a becomes 2, at t = 20 s the
    // leader turns to (0, 1) and the anchor moves 3 m to the left.
    let (mut model, y0) = alliance::<2>(2, Vector::<2>::new(1.0, 0.0));
    model.events = vec![
        Event { t: 10.0, action: Action::Spacing(2.0) },
        Event {
            t: 20.0,
            action: Action::Leader(Mission::Constant {
                velocity: Some(Vector::<2>::new(0.0, 1.0)),
                acceleration: Vector::<2>::zeros(),
            }),
        },
        Event { t: 20.0, action: Action::Offset { alliance: 0, offset: Vector::<2>::new(-3.0, 0.0) } },
    ];
    let before = model.leader.state(20.0).x;
    let (_, _, end) = run_to_end(&mut model, &y0, 60.0);
    let d = (model.position(&end, 0) - model.position(&end, 1)).norm();
    assert!((d - 2.0).abs() < 1e-6, "the pair settles at the new d_a: {d}");
    // The leader went on from where it was at t = 20 with the new velocity.
    let l = model.leader.state(60.0);
    assert!((l.x - (before + Vector::<2>::new(0.0, 40.0))).norm() < 1e-9, "{}", l.x);
    let m = model.sample_metrics(60.0, &end);
    assert!(m.max_velocity_error < 1e-6 && m.aa_position_error < 1e-6, "{m:?}");
    assert!((model.position(&end, 0) - (l.x + Vector::<2>::new(-3.0, 0.0))).norm() < 1e-6);
}

#[test]
fn limits_hold_along_a_run() {
    let (mut model, y0) = alliance::<2>(5, Vector::<2>::new(1.0, 0.0));
    let lim = Limits { max_speed: 1.3, max_acceleration: 2.0, speed_band: 0.05 };
    model.limits = vec![lim];
    struct Watch(f64, f64);
    impl Observer<2> for Watch {
        fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
            let mut u = vec![0.0; 10];
            s.model.controls(s.t, s.y, &mut u);
            for i in 0..5 {
                self.0 = self.0.max(s.model.velocity(s.y, i).norm());
                self.1 = self.1.max(Vector::<2>::from_column_slice(&u[2 * i..2 * i + 2]).norm());
            }
            ControlFlow::Continue(())
        }
    }
    let integ = Dopri5::new(y0.len(), Dopri5Options { rtol: 1e-9, atol: 1e-11, ..Default::default() });
    let mut w = Watch(0.0, 0.0);
    let settings = RunSettings { t_end: 30.0, output_dt: 0.01 };
    let (r, _) = simulate(&model, Box::new(integ), &y0, settings, &mut w).unwrap();
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(w.0 <= 1.3 * (1.0 + 1e-7), "speed {} above 1.3", w.0);
    assert!(w.0 > 1.2, "the limit was never approached ({}): the test checks nothing", w.0);
    assert!(w.1 <= 2.0 * (1.0 + 1e-12), "|u| {} above 2", w.1);
    assert!(w.1 > 1.9, "the acceleration limit was never reached ({})", w.1);
}
