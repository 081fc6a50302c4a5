//! The communication model (`skein_core::comm`) and the vehicle limits, run
//! by run:
//!
//! - continuous links are the ideal run, bit for bit; finite rates with no
//!   delay or loss converge to it as the rate grows (ZOH error ∝ 1/rate);
//! - same seed, same run; another seed, another schedule;
//! - counts balance (`sent = delivered + lost + in_flight`), the loss rate is
//!   the configured one, a 100 % lossy leader link delivers nothing;
//! - a lost leader link: the alliance keeps its consensus while its AA
//!   drifts from the anchor, and recovers when the link returns;
//! - staleness drops a neighbour from the controller; held messages and
//!   sampled sensing are what the controller uses, exactly;
//! - after a take-over the new AA hears the leader from the next message;
//! - saturation is never exceeded on a dopri5 run, ideal or with radio.

use std::ops::ControlFlow;

use skein_core::Model;
use skein_core::comm::{Comm, CommConfig, Hold, Link, Sensing, Tier};
use skein_core::control::{Limits, NeighborMessage, Sensed};
use skein_core::events::{Action, Event};
use skein_core::integrate::{Dopri5, Dopri5Options, Rk4};
use skein_core::leader::Leader;
use skein_core::math::vector_at;
use skein_core::model::{NeighborSearch, SearchMode};
use skein_core::obstacle::Obstacles;
use skein_core::potential::LeaderPotentialKind;
use skein_core::simulate::{Observer, Outcome, RunReport, RunSettings, Sample, Simulation, StepInfo, simulate};
use skein_core::structure::{Alliance, Structure};
use skein_core::test_models::formation::{lone_aa, paper_law, random_formation};
use skein_core::topology::Topology;
use skein_core::{ModelError, Vector};

/// The paper's Fig. 4 set-up (docs/model.md §16): AA 1 and three followers, edges
/// 1-2, 1-3, 1-4, 2-4, 3-4, leader velocity (1, 1); fixed start points in
/// [0, 20]², the quadratic leader potential (exponential convergence).
fn fig4() -> (Model<2>, Vec<f64>) {
    let structure =
        Structure::new(4, vec![Alliance { aa: 0, members: vec![0, 1, 2, 3], offset: Vector::<2>::zeros() }]).unwrap();
    let topology = Topology::fixed(4, &[[0, 1], [0, 2], [0, 3], [1, 3], [2, 3]]).unwrap();
    let leader = Leader::constant(Vector::<2>::new(9.0, 11.0), Vector::<2>::new(1.0, 1.0), Vector::<2>::zeros());
    let model =
        Model::new(paper_law(LeaderPotentialKind::Quadratic), structure, topology, leader, Obstacles::none(1.0));
    let y0 = vec![
        3.0, 4.0, 15.0, 6.0, 7.0, 17.0, 12.0, 13.0, // positions
        0.2, -0.3, -0.4, 0.1, 0.5, 0.5, -0.1, 0.0, // velocities
    ];
    (model, y0)
}

/// A radio on every tier: `rate` Hz, no delay, no loss.
fn radio(rate: f64, seed: u64) -> CommConfig {
    let link = Link { rate, ..Link::CONTINUOUS };
    CommConfig { leader: link.clone(), intra: link.clone(), inter: link, seed, ..CommConfig::default() }
}

/// The paper-fig4-radio link: 10 Hz, 50 ms latency, 10 ms jitter, 5 % loss.
fn realistic(seed: u64) -> CommConfig {
    let link = Link { rate: 10.0, latency: 0.05, jitter: 0.01, loss: 0.05, ..Link::CONTINUOUS };
    CommConfig { leader: link.clone(), intra: link.clone(), inter: link, seed, ..CommConfig::default() }
}

fn with_comm(mut model: Model<2>, config: CommConfig) -> Model<2> {
    model.comm = Some(config);
    model
}

/// Records every sample's state, its [`spread_and_errors`] and, with a
/// communication model, the longest time without news (all computed with the
/// model as it is at the sample: events change the leader's motion).
#[derive(Default)]
struct Trace {
    t: Vec<f64>,
    y: Vec<Vec<f64>>,
    errors: Vec<(f64, f64, f64)>,
    no_news: Vec<f64>,
}

impl<const D: usize> Observer<D> for Trace {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        self.t.push(s.t);
        self.y.push(s.y.to_vec());
        self.errors.push(spread_and_errors(s.model, s.t, s.y));
        self.no_news.push(s.comm_sample().map_or(f64::NAN, |c| c.no_news_max));
        ControlFlow::Continue(())
    }
}

fn run(model: &Model<2>, y0: &[f64], t_end: f64, output_dt: f64) -> (RunReport, Trace, Simulation<2>) {
    let integ = Dopri5::new(y0.len(), Dopri5Options { rtol: 1e-9, atol: 1e-12, ..Default::default() });
    let mut trace = Trace::default();
    let (report, sim) = simulate(model, Box::new(integ), y0, RunSettings { t_end, output_dt }, &mut trace).unwrap();
    assert_eq!(report.outcome, Outcome::Completed);
    (report, trace, sim)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max)
}

#[test]
fn continuous_links_are_the_ideal_run_bit_for_bit() {
    let (ideal, y0) = fig4();
    let (_, a, _sim) = run(&ideal, &y0, 10.0, 0.5);
    let (m, _) = fig4();
    let comm = with_comm(m, CommConfig::default());
    let (report, b, sim) = run(&comm, &y0, 10.0, 0.5);
    assert_eq!(a.y, b.y);
    let c = sim.comm().unwrap();
    assert_eq!(c.total().sent, 0, "continuous links send no messages");
    assert!(report.stats.steps_accepted > 0);
}

#[test]
fn zero_delay_beacons_converge_to_the_ideal_run_as_the_rate_grows() {
    // No delay, no loss: the only difference from the ideal run is the
    // sampling, so the error at t = 4 s falls like 1/rate for a zero-order
    // hold, and faster with the extrapolating hold.
    let t_end = 4.0;
    let (ideal, y0) = fig4();
    let (_, exact, _sim) = run(&ideal, &y0, t_end, t_end);
    let exact = exact.y.last().unwrap().clone();
    let error = |rate: f64, hold: Hold| {
        let (m, _) = fig4();
        let m = with_comm(m, CommConfig { hold, ..radio(rate, 3) });
        let (_, tr, _sim) = run(&m, &y0, t_end, t_end);
        max_diff(tr.y.last().unwrap(), &exact)
    };
    // Measured: 0.66, 0.053, 0.0048 at 10, 100, 1000 Hz; the extrapolating
    // hold gives 0.058 at 100 Hz: with the lattice only the held velocity
    // enters the followers' consensus, and it is held either way.
    let e: Vec<f64> = [10.0, 100.0, 1000.0].iter().map(|&r| error(r, Hold::Zoh)).collect();
    assert!(e[2] < 1e-2, "{e:?}");
    for w in e.windows(2) {
        let ratio = w[0] / w[1];
        assert!(ratio > 7.0 && ratio < 14.0, "ZOH error ratio for 10× the rate: {ratio} ({e:?})");
    }
    let x100 = error(100.0, Hold::Extrapolate);
    assert!((x100 / e[1] - 1.0).abs() < 0.3, "extrapolated {x100} vs {}", e[1]);
}

#[test]
fn a_held_leader_message_makes_the_aa_trail_by_the_mean_age() {
    // A lone AA (quadratic leader potential: ë + b ė + k_l e = k_l δ(t)) on
    // a leader flying (1, 0), heard at 20 Hz 0.1 s late: with a zero-order
    // hold its target lags by δ = |v_l| · age, age sawtoothing over
    // [0.1, 0.15), and the velocity message is exact. The system has DC gain
    // 1, so the AA's mean error over whole periods is |v_l| · mean age =
    // 0.1 + 0.025 = 0.125 m behind. Extrapolating with the received velocity
    // removes the lag.
    for (hold, expected) in [(Hold::Zoh, 0.125), (Hold::Extrapolate, 0.0)] {
        let (m, y0) = lone_aa(
            Vector::<2>::new(-1.0, 2.0),
            Vector::<2>::zeros(),
            Vector::<2>::new(1.0, 0.0),
            Vector::<2>::zeros(),
        );
        let link = Link { rate: 20.0, latency: 0.1, ..Link::CONTINUOUS };
        let m = with_comm(m, CommConfig { leader: link, hold, seed: 9, ..CommConfig::default() });
        let (_, tr, _sim) = run(&m, &y0, 20.0, 0.001);
        // 100 periods of 0.05 s, from 15 s, when the start has died out (e^{−1.13 · 15}).
        let (mut along, mut across, mut count) = (0.0, 0.0, 0);
        for (t, y) in tr.t.iter().zip(&tr.y).filter(|(t, _)| **t >= 15.0 && **t < 20.0 - 1e-9) {
            let e = m.leader.state(*t).x - m.position(y, 0);
            along += e[0];
            across += e[1];
            count += 1;
        }
        assert_eq!(count, 5000);
        let (along, across) = (along / count as f64, across / count as f64);
        // Measured: 0.12500001 (ZOH), 1.4e-8 (extrapolated).
        assert!((along - expected).abs() < 1e-6, "{hold:?}: mean lag {along}, expected {expected}");
        assert!(across.abs() < 1e-6, "{hold:?}: {across}");
    }
}

#[test]
fn same_seed_same_run_other_seed_other_schedule() {
    let once = |seed: u64| {
        let (m, y0) = fig4();
        let m = with_comm(m, realistic(seed));
        let (_, tr, sim) = run(&m, &y0, 10.0, 0.5);
        let c = sim.comm().unwrap();
        (tr.y, Tier::ALL.map(|t| c.counts(t)), c.beacon_time(Tier::Intra, Some(2), 0))
    };
    let (a, b, c) = (once(11), once(11), once(12));
    assert_eq!(a, b);
    assert_ne!(a.2, c.2, "the phases come from the seed");
    assert_ne!(a.0.last(), c.0.last());
    assert_ne!(a.1, c.1, "the losses come from the seed");
}

#[test]
fn counts_balance_and_the_loss_rate_is_the_configured_one() {
    let (m, y0) = fig4();
    let lossy = Link { rate: 20.0, latency: 0.03, jitter: 0.2, loss: 0.3, staleness: 5.0, ..Link::CONTINUOUS };
    let config = CommConfig {
        leader: Link { rate: 5.0, loss: 1.0, ..Link::CONTINUOUS },
        intra: lossy.clone(),
        inter: lossy,
        seed: 5,
        ..CommConfig::default()
    };
    let m = with_comm(m, config);
    let (_, _, sim) = run(&m, &y0, 20.0, 1.0);
    let c = sim.comm().unwrap();
    for tier in Tier::ALL {
        let k = c.counts(tier);
        assert_eq!(k.sent, k.delivered + k.lost + k.in_flight, "{tier:?}: {k:?}");
    }
    let intra = c.counts(Tier::Intra);
    // 20 Hz × 20 s × 10 directed links = 4000 copies; 30 % lost, ±4σ of a binomial.
    assert_eq!(intra.sent, 4000, "{intra:?}");
    let p = intra.lost as f64 / intra.sent as f64;
    let sigma = (0.3f64 * 0.7 / intra.sent as f64).sqrt();
    assert!((p - 0.3).abs() < 4.0 * sigma, "loss rate {p}");
    // Jitter up to 0.2 s at 20 Hz reorders some messages.
    assert!(intra.out_of_order > 0 && intra.out_of_order < intra.delivered / 2, "{intra:?}");
    assert_eq!(c.counts(Tier::Inter).sent, 0, "one alliance: no inter-alliance link");
    // 5 Hz × 20 s to one AA, every copy lost: the AA never hears the leader.
    let leader = c.counts(Tier::Leader);
    assert!(leader.sent == 100 && leader.lost == 100 && leader.delivered == 0, "{leader:?}");
    assert!(c.held_leader(0).is_none());
}

#[test]
fn copies_go_to_the_tier_of_their_link() {
    // Random fixed graphs with edges inside and across two alliances; the
    // inter-alliance tier loses everything. Each sender beacons 40 times in
    // 4 s at 10 Hz, to each neighbour of the tier.
    for seed in 0..3 {
        let (m, y0) = random_formation::<2>(seed, 10, 2, false, false, LeaderPotentialKind::Quadratic);
        let (mut intra_links, mut inter_links) = (0, 0);
        for i in 0..m.n() {
            for j in m.topology.neighbors(i) {
                if m.tier_between(i, j) == Tier::Intra { intra_links += 1 } else { inter_links += 1 }
            }
        }
        assert!(inter_links > 0, "seed {seed}: no edge across the alliances");
        let link = Link { rate: 10.0, latency: 0.01, ..Link::CONTINUOUS };
        let config = CommConfig {
            leader: link.clone(),
            intra: link.clone(),
            inter: Link { loss: 1.0, ..link },
            seed,
            ..CommConfig::default()
        };
        let m = with_comm(m, config);
        let (_, _, sim) = run(&m, &y0, 4.0, 1.0);
        let c = sim.comm().unwrap();
        let (intra, inter, leader) = (c.counts(Tier::Intra), c.counts(Tier::Inter), c.counts(Tier::Leader));
        assert_eq!(intra.sent, 40 * intra_links, "seed {seed}");
        assert_eq!(inter.sent, 40 * inter_links, "seed {seed}");
        assert_eq!((inter.lost, inter.delivered), (inter.sent, 0), "seed {seed}");
        assert_eq!(leader.sent, 40 * 2, "seed {seed}: one leader beacon per AA");
        assert_eq!(intra.lost, 0);
    }
}

#[test]
fn sampled_sensing_builds_the_grid_on_the_sensed_positions() {
    // 80 agents, snapshot at t = 0, controls at t = 0.1 from a state whose
    // positions moved on exactly as the extrapolating hold assumes
    // (x + 0.1 v): then every sensed position is the true one, and the
    // controls are those of exact sensing, bit for bit in either search;
    // the cell grid (built on the sensed positions) and the all-pairs loop
    // agree to rounding (their sums run in different orders). A zero-order
    // hold senses the old positions and gives other controls.
    let controls = |mode: SearchMode, hold: Option<Hold>| {
        let (mut m, y0) = random_formation::<2>(4, 80, 4, false, false, LeaderPotentialKind::Quadratic);
        m.neighbors = NeighborSearch::new(mode);
        let n = m.n();
        if let Some(hold) = hold {
            m.comm = Some(CommConfig { sensing: Sensing::Sampled { rate: 5.0 }, hold, ..CommConfig::default() });
        }
        // A simulation applies the sensing instant at t = 0.
        let sim = Simulation::new(&m, Box::new(Rk4::new(y0.len(), 0.01)), &y0).unwrap();
        let mut y = y0.clone();
        for c in 0..2 * n {
            y[c] = y0[c] + y0[2 * n + c] * (0.1 - 0.0);
        }
        let mut u = vec![0.0; 2 * n];
        sim.model().controls_with(sim.comm(), 0.1, &y, &mut u);
        u
    };
    for mode in [SearchMode::Grid, SearchMode::AllPairs] {
        assert_eq!(controls(mode, Some(Hold::Extrapolate)), controls(mode, None), "{mode:?}");
        assert!(max_diff(&controls(mode, Some(Hold::Zoh)), &controls(mode, None)) > 1e-3, "{mode:?}");
    }
    let (grid, all) = (controls(SearchMode::Grid, Some(Hold::Zoh)), controls(SearchMode::AllPairs, Some(Hold::Zoh)));
    let scale = all.iter().fold(0.0f64, |a, u| a.max(u.abs()));
    assert!(max_diff(&grid, &all) <= 1e-12 * scale, "{} of {scale}", max_diff(&grid, &all));
}

/// Per sample: the velocity spread inside the alliance, the AA's anchor error
/// and the largest velocity error from the leader.
fn spread_and_errors<const D: usize>(model: &Model<D>, t: f64, y: &[f64]) -> (f64, f64, f64) {
    let n = model.n();
    let v: Vec<Vector<D>> = (0..n).map(|i| model.velocity(y, i)).collect();
    let spread =
        (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).map(|(i, j)| (v[i] - v[j]).norm()).fold(0.0, f64::max);
    let l = model.leader.state(t);
    let aa = (model.position(y, 0) - model.anchor_of(0, &l, model.frame(&l))).norm();
    let verr = v.iter().map(|v| (v - l.v).norm()).fold(0.0, f64::max);
    (spread, aa, verr)
}

#[test]
fn a_lost_leader_link_keeps_the_consensus_drifts_and_recovers() {
    // The leader link is down over [18, 35) s and the leader turns at 20 s:
    // the AA's leader message goes stale at about 18.5 s and the alliance
    // flies on with its own consensus, not following the turn; from 35 s it
    // hears the leader again and catches up.
    // The extrapolating hold follows the straight-flying leader without lag.
    let (m, y0) = fig4();
    let link = Link { rate: 20.0, latency: 0.02, staleness: 0.5, ..Link::CONTINUOUS };
    let config = CommConfig {
        leader: Link { outages: vec![[18.0, 35.0]], ..link.clone() },
        intra: link.clone(),
        inter: link,
        hold: Hold::Extrapolate,
        seed: 1,
        ..CommConfig::default()
    };
    let mut m = with_comm(m, config);
    m.events = vec![Event {
        t: 20.0,
        action: Action::Leader(skein_core::leader::Mission::Constant {
            velocity: Some(Vector::<2>::new(1.0, -0.5)),
            acceleration: Vector::<2>::zeros(),
        }),
    }];
    let (_, tr, sim) = run(&m, &y0, 60.0, 0.1);
    assert!(tr.y.len() > 1);
    let tr = &tr;
    let at = |t0: f64, t1: f64| {
        (0..tr.t.len())
            .filter(move |&k| tr.t[k] >= t0 && tr.t[k] < t1)
            .map(move |k| (tr.t[k], tr.errors[k], tr.no_news[k]))
    };
    for (t, (spread, aa, _), news) in at(12.0, 18.0) {
        assert!(spread < 0.02 && aa < 0.05, "settled before the outage: t = {t}, spread {spread}, AA error {aa}");
        // Two hops of at most one period and the latency each.
        assert!(news < 2.0 * (0.05 + 0.02), "news at t = {t}: {news}");
    }
    let mut drift = 0.0;
    for (t, (spread, aa, _), news) in at(22.0, 35.0) {
        assert!(spread < 0.02, "consensus kept in the outage: t = {t}, spread {spread}");
        assert!(aa >= drift - 1e-9, "the drift grows: t = {t}, {aa} after {drift}");
        drift = aa;
        // The newest leader news left the leader before 18 s.
        assert!(news > t - 18.0 && news < t - 18.0 + 0.15, "news at t = {t}: {news}");
    }
    // It flies on at (1, 1) while the leader flies (1, −0.5): 1.5 m/s apart for 15 s.
    assert!((drift - 1.5 * 15.0).abs() < 0.5, "drift at the end of the outage: {drift}");
    for (t, (spread, aa, verr), news) in at(55.0, 60.1) {
        assert!(spread < 0.02 && aa < 0.05 && verr < 0.02, "recovered: t = {t}, {spread} {aa} {verr}");
        assert!(news < 0.14, "news at t = {t}: {news}");
    }
    // 20 Hz: 340 beacons fall in the 17 s window, all lost; none other.
    let lead = sim.comm().unwrap().counts(Tier::Leader);
    assert_eq!(lead.lost, 340, "{lead:?}");
}

/// Agent `i`'s control computed by hand from the law: the true own state,
/// every other agent's true position sensed, the given neighbour messages,
/// no leader message (the agents here are followers).
fn follower_control(model: &Model<2>, t: f64, y: &[f64], i: usize, msgs: &[NeighborMessage<2>]) -> Vector<2> {
    let n = model.n();
    let own = skein_core::control::AgentState::new(model.position(y, i), model.velocity(y, i));
    let sensed = (0..n).filter(|&j| j != i).map(|j| Sensed { x: model.position(y, j), attract: true });
    let l = model.leader.state(t);
    model.law.control(&own, sensed, msgs.iter().copied(), None, &l.u, &model.obstacles)
}

fn controls_of(sim: &Simulation<2>, t: f64, y: &[f64], i: usize) -> Vector<2> {
    let mut u = vec![0.0; sim.model().n() * 2];
    sim.model().controls_with(sim.comm(), t, y, &mut u);
    vector_at::<2>(&u, i)
}

#[test]
fn the_controller_uses_the_held_messages_until_they_are_stale() {
    // Intra-alliance messages at 10 Hz stop at 3 s (an outage); with a
    // staleness of 0.5 s agent 2 still uses the held ones at 3.2 s, and
    // none at 4 s: its consensus term is gone.
    let config = CommConfig {
        intra: Link { rate: 10.0, latency: 0.02, staleness: 0.5, outages: vec![[3.0, 10.0]], ..Link::CONTINUOUS },
        seed: 2,
        ..CommConfig::default()
    };
    for (t_end, fresh) in [(3.2, true), (4.0, false)] {
        let (m, y0) = fig4();
        let m = with_comm(m, config.clone());
        let (report, tr, sim) = run(&m, &y0, t_end, t_end);
        let y = tr.y.last().unwrap();
        let c = sim.comm().unwrap();
        let mut msgs = Vec::new();
        for j in m.topology.neighbors(1) {
            let h = c.held(1, j).expect("a message arrived before the outage");
            assert!(h.sent < 3.0 && h.sent > 2.8, "newest message before the outage: {}", h.sent);
            assert_eq!(h.fresh, fresh, "t = {t_end}");
            if h.fresh {
                msgs.push(NeighborMessage { x: h.x, v: h.v, slot: None });
            }
        }
        assert_eq!(msgs.len(), if fresh { 2 } else { 0 });
        assert_eq!(controls_of(&sim, report.t, y, 1), follower_control(&m, report.t, y, 1, &msgs), "t = {t_end}");
        // Without messages, the true states would have given another control.
        let truth: Vec<NeighborMessage<2>> = m
            .topology
            .neighbors(1)
            .map(|j| NeighborMessage { x: m.position(y, j), v: m.velocity(y, j), slot: None })
            .collect();
        assert_ne!(controls_of(&sim, report.t, y, 1), follower_control(&m, report.t, y, 1, &truth));
    }
}

#[test]
fn a_superseded_message_costs_no_stop() {
    // 10 Hz without delay or loss: every message is replaced after 0.1 s,
    // so with a staleness of 0.35 s none ever expires. The run must be the
    // one with no staleness limit, step for step: the expiry instants of
    // replaced messages are not stops.
    let once = |staleness: f64| {
        let (m, y0) = fig4();
        let link = Link { rate: 10.0, staleness, ..Link::CONTINUOUS };
        let m = with_comm(m, CommConfig { intra: link.clone(), inter: link, seed: 6, ..CommConfig::default() });
        let (report, tr, _sim) = run(&m, &y0, 5.0, 0.5);
        (report.stats, tr.y)
    };
    let (a, b) = (once(0.35), once(f64::INFINITY));
    assert_eq!(a, b);
    // At least a stop per beacon: 4 senders × 50.
    assert!(a.0.steps_accepted > 200, "{:?}", a.0);
}

#[test]
fn sampled_sensing_reads_the_snapshot_and_extrapolates_it() {
    // Sensing at 2 Hz: at 1.3 s the pair potential reads the positions of
    // 1.0 s (zero-order hold) or those moved on by 0.3 s with the velocities
    // of 1.0 s (extrapolated); the consensus links are continuous.
    for hold in [Hold::Zoh, Hold::Extrapolate] {
        let (m, y0) = fig4();
        let m = with_comm(m, CommConfig { sensing: Sensing::Sampled { rate: 2.0 }, hold, ..CommConfig::default() });
        let (report, tr, sim) = run(&m, &y0, 1.3, 0.1);
        let k = tr.t.iter().position(|&t| t == 1.0).expect("a sample at 1.0 s");
        let snap = &tr.y[k];
        let y = tr.y.last().unwrap();
        let n = m.n();
        let expected: Vec<f64> = match hold {
            Hold::Zoh => snap[..2 * n].to_vec(),
            Hold::Extrapolate => (0..2 * n).map(|c| snap[c] + snap[2 * n + c] * (1.3 - 1.0)).collect(),
        };
        let sensed = sim.comm().unwrap().sensed_positions(report.t).expect("a snapshot");
        assert_eq!(&*sensed, expected.as_slice(), "{hold:?}");
        drop(sensed);
        let own = skein_core::control::AgentState::new(m.position(y, 1), m.velocity(y, 1));
        let sensed = (0..n).filter(|&j| j != 1).map(|j| Sensed { x: vector_at::<2>(&expected, j), attract: true });
        let msgs =
            m.topology.neighbors(1).map(|j| NeighborMessage { x: m.position(y, j), v: m.velocity(y, j), slot: None });
        let u = m.law.control(&own, sensed, msgs, None, &Vector::<2>::zeros(), &m.obstacles);
        assert_eq!(controls_of(&sim, report.t, y, 1), u, "{hold:?}");
    }
}

#[test]
fn after_a_takeover_the_new_aa_hears_the_leader_from_the_next_message() {
    // AA 1 fails at 5 s; the leader beacons at 2 Hz with 0.1 s latency.
    let config =
        CommConfig { leader: Link { rate: 2.0, latency: 0.1, ..Link::CONTINUOUS }, seed: 4, ..CommConfig::default() };
    let probe = Comm::<2>::new(config.clone(), 4).unwrap();
    let next = (0..).map(|k| probe.beacon_time(Tier::Leader, None, k)).find(|&t| t > 5.0).unwrap();
    for (t_end, heard) in [(next + 0.05, false), (next + 0.15, true)] {
        let (m, y0) = fig4();
        let mut m = with_comm(m, config.clone());
        m.events = vec![Event { t: 5.0, action: Action::Fail(0) }];
        let (report, tr, sim) = run(&m, &y0, t_end, t_end);
        let m = sim.model();
        let new = m.structure.alliances()[0].aa;
        assert_ne!(new, 0);
        let held = sim.comm().unwrap().held_leader(new).copied();
        assert_eq!(held.map(|h| h.sent), heard.then_some(next), "t = {t_end}");
        if !heard {
            // No leader message: its control has no leader terms.
            let y = tr.y.last().unwrap();
            let mut msgs = Vec::new();
            for j in m.topology.neighbors(new) {
                let h = sim.comm().unwrap();
                assert!(h.is_live(Tier::Intra));
                msgs.push(NeighborMessage { x: m.position(y, j), v: m.velocity(y, j), slot: None });
            }
            let n = m.n();
            let own = skein_core::control::AgentState::new(m.position(y, new), m.velocity(y, new));
            let sensed = (0..n)
                .filter(|&j| j != new && !m.structure.is_failed(j))
                .map(|j| Sensed { x: m.position(y, j), attract: true });
            let u = m.law.control(&own, sensed, msgs, None, &Vector::<2>::zeros(), &m.obstacles);
            assert_eq!(controls_of(&sim, report.t, y, new), u);
        }
    }
}

#[test]
fn bad_comm_values_are_errors_naming_the_key() {
    let bad = CommConfig { inter: Link { rate: 10.0, loss: 2.0, ..Link::CONTINUOUS }, ..CommConfig::default() };
    match Comm::<2>::new(bad, 4) {
        Err(ModelError::Comm { key, value, .. }) => assert_eq!((key.as_str(), value), ("comm.inter.loss", 2.0)),
        other => panic!("{other:?}"),
    }
    let bad = CommConfig { sensing: Sensing::Sampled { rate: 0.0 }, ..CommConfig::default() };
    assert!(Comm::<2>::new(bad, 4).is_err());
}

/// The largest `|u_i|` and `|v_i|` over every accepted step and sample.
#[derive(Default)]
struct Extremes {
    u: f64,
    v: f64,
    buf: Vec<f64>,
}

impl Extremes {
    fn fold<const D: usize>(&mut self, model: &Model<D>, comm: Option<&Comm<D>>, t: f64, y: &[f64]) {
        self.buf.resize(y.len() / 2, 0.0);
        model.controls_with(comm, t, y, &mut self.buf);
        for i in 0..model.n() {
            self.u = self.u.max(vector_at::<D>(&self.buf, i).norm());
            self.v = self.v.max(model.velocity(y, i).norm());
        }
    }
}

impl<const D: usize> Observer<D> for Extremes {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        self.fold(s.model, s.comm, s.t, s.y);
        ControlFlow::Continue(())
    }
    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        self.fold(s.model, s.comm, s.t, s.y);
        ControlFlow::Continue(())
    }
}

#[test]
fn saturation_is_never_exceeded_on_a_dopri5_run() {
    // |u_i| ≤ u_max holds exactly (the saturation is applied to u in floating
    // point); |v_i| ≤ v_max holds for the exact flow, so to the integration
    // tolerance: the overshoot shrinks with rtol (seed 2 measured: 5.9e-7 at
    // rtol 1e-8, 7.1e-10 at 1e-9, 6.4e-11 at 1e-10, 3.6e-12 at 1e-11). Both
    // limits are reached, so neither check is vacuous.
    const RTOL: f64 = 1e-10;
    let (u_max, v_max) = (2.0, 1.2);
    for comm in [false, true] {
        for seed in 0..4 {
            let (mut m, y0) = random_formation::<2>(seed, 12, 2, false, false, LeaderPotentialKind::Quadratic);
            m.limits = vec![Limits { max_speed: v_max, max_acceleration: u_max, speed_band: 0.05 }];
            if comm {
                m.comm = Some(realistic(seed));
            }
            let integ = Dopri5::new(y0.len(), Dopri5Options { rtol: RTOL, atol: 1e-2 * RTOL, ..Default::default() });
            let mut ex = Extremes::default();
            let settings = RunSettings { t_end: 20.0, output_dt: 0.05 };
            let (report, _) = simulate(&m, Box::new(integ), &y0, settings, &mut ex).unwrap();
            assert_eq!(report.outcome, Outcome::Completed);
            assert!(ex.u <= u_max, "seed {seed}, comm {comm}: |u| = {}", ex.u);
            assert!(ex.u > u_max * (1.0 - 1e-12), "seed {seed}: the acceleration limit was not reached ({})", ex.u);
            assert!(ex.v <= v_max * (1.0 + 100.0 * RTOL), "seed {seed}, comm {comm}: |v| = {}", ex.v);
            assert!(ex.v > 0.95 * v_max, "seed {seed}: the speed limit was not approached ({})", ex.v);
        }
    }
}
