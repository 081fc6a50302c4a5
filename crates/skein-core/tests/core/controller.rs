//! The one-agent controller ([`Model::agent_control`]) is the code the
//! simulator runs: fed with what an agent knows — built here from the
//! state, the graph and the messages held, agent by agent — it gives every
//! agent's `u_i` bit for bit as the right-hand side does, on every
//! neighbour-search path, with failed agents, shapes and a communication
//! model.

use skein_core::comm::{CommConfig, Link, Received};
use skein_core::control::{AgentInputs, LeaderMessage, NeighborMessage, SensedAgent};
use skein_core::events::{Action, Event};
use skein_core::integrate::{OdeSystem, Rk4};
use skein_core::leader::LeaderState;
use skein_core::math::vector_at;
use skein_core::model::{Model, NeighborSearch, SearchMode};
use skein_core::neighbors::CellGrid;
use skein_core::potential::LeaderPotentialKind;
use skein_core::simulation::Simulation;
use skein_core::test_models::formation::{random_formation, shape_alliances};

/// Agent `i`'s inputs at the simulation's current state: every other live
/// agent within range in ascending index (in the grid's cell order when
/// `grid` is given: that path sums in it), the messages of its neighbours
/// as held, and the leader's message as held if it is an AA.
fn control_of(sim: &Simulation<2>, i: usize, grid: Option<&CellGrid<2>>) -> [f64; 2] {
    let m = sim.model();
    let (t, y) = (sim.t(), sim.y());
    let n = m.n();
    let (x, v) = y.split_at(2 * n);
    let s = &m.structure;
    let own = m.agent_state(i, t, y);
    let range2 = m.law.pair.range * m.law.pair.range;
    let order: Vec<usize> = match grid {
        Some(g) => g.candidates(x, i).collect(),
        None => (0..n).filter(|&j| j != i).collect(),
    };
    let sensed: Vec<SensedAgent<2>> = order
        .into_iter()
        .filter(|&j| !s.is_failed(j))
        .map(|j| SensedAgent { x: vector_at::<2>(x, j), alliance: s.alliance_of(j) })
        .filter(|a| (a.x - own.x).norm_squared() < range2)
        .collect();
    let l = m.leader.state(t);
    let frame = m.frame(&l);
    let neighbors: Vec<NeighborMessage<2>> = m
        .topology
        .neighbors(i)
        .filter_map(|j| {
            let truth = m.neighbor_message(i, j, x, v, frame);
            let same = s.alliance_of(i) == s.alliance_of(j);
            match sim.comm().map_or(Received::Live, |c| c.neighbor_input(i, j, same, t)) {
                Received::Live => Some(truth),
                Received::Held { x, v, .. } => Some(NeighborMessage { x, v, ..truth }),
                Received::Nothing => None,
            }
        })
        .collect();
    let leader =
        s.is_aa(i).then(|| sim.comm().map_or(Received::Live, |c| c.leader_input(i, t))).and_then(|r| match r {
            Received::Live => Some(LeaderMessage { anchor: m.anchor_of(i, &l, frame), v: l.v }),
            Received::Held { x, v, .. } => {
                let held = LeaderState { x, v, u: l.u };
                Some(LeaderMessage { anchor: m.anchor_of(i, &held, m.frame(&held)), v })
            }
            Received::Nothing => None,
        });
    let u = m.agent_control(i, t, &AgentInputs { own, sensed: &sensed, neighbors: &neighbors, leader });
    [u[0], u[1]]
}

#[test]
fn the_per_agent_controller_is_the_right_hand_side_bit_for_bit() {
    let link = Link { rate: 10.0, latency: 0.03, jitter: 0.02, loss: 0.2, ..Link::CONTINUOUS };
    let radio = CommConfig { leader: link.clone(), intra: link.clone(), inter: link, seed: 3, ..CommConfig::default() };
    let mut checked = 0;
    for seed in 0..3 {
        for (comm, shapes) in [(false, false), (true, false), (false, true), (true, true)] {
            for mode in [SearchMode::AllPairs, SearchMode::Grid, SearchMode::Verlet] {
                let (mut m, y0) = random_formation::<2>(seed, 40, 3, seed == 1, false, LeaderPotentialKind::Sigma);
                if shapes {
                    shape_alliances(&mut m, seed as usize);
                }
                m.comm = comm.then(|| radio.clone());
                m.neighbors = NeighborSearch::new(mode);
                // A follower fails at once, an AA later (its alliance elects a new one).
                let aa = m.structure.alliances()[1].aa;
                let follower = (0..m.n()).find(|&i| !m.structure.is_aa(i)).unwrap();
                m.events =
                    vec![Event { t: 0.0, action: Action::Fail(follower) }, Event { t: 0.35, action: Action::Fail(aa) }];
                let mut sim = Simulation::new(&m, Box::new(Rk4::new(y0.len(), 0.01)), &y0).unwrap();
                // Random states along the run: messages held, lost and stale.
                for t in [0.1, 0.37, 0.8] {
                    sim.advance_to(t).unwrap();
                    let n = m.n();
                    let mut dydt = vec![0.0; 4 * n];
                    sim.system().rhs(sim.t(), sim.y(), &mut dydt);
                    let mut grid = CellGrid::<2>::new();
                    grid.rebuild(&sim.y()[..2 * n], n, m.law.pair.range);
                    let grid = (mode == SearchMode::Grid).then_some(&grid);
                    for i in 0..n {
                        let u = control_of(&sim, i, grid);
                        assert_eq!(
                            u,
                            [dydt[2 * n + 2 * i], dydt[2 * n + 2 * i + 1]],
                            "seed {seed}, comm {comm}, shapes {shapes}, {mode:?}, t = {t}, agent {i}"
                        );
                        checked += 1;
                    }
                    assert!(sim.failed().contains(&follower));
                }
                assert!(sim.failed().contains(&aa) && sim.active_agents()[1] != Some(aa));
            }
        }
    }
    assert_eq!(checked, 3 * 4 * 3 * 3 * 40);
}

#[test]
fn a_failed_agent_is_not_controlled() {
    let (mut m, y0) = random_formation::<2>(4, 10, 2, false, false, LeaderPotentialKind::Sigma);
    let mut y = y0.clone();
    m.apply(0.0, &Action::Fail(3), &mut y, &mut Vec::new()).unwrap();
    let inputs = AgentInputs { own: m.agent_state(3, 0.0, &y), sensed: &[], neighbors: &[], leader: None };
    assert_eq!(m.agent_control(3, 0.0, &inputs), skein_core::Vector::<2>::zeros());
    // A live agent with the same (empty) inputs is still pulled by the feed-forward only.
    let m: Model<2> = m;
    let u = m.agent_control(2, 0.0, &AgentInputs { own: m.agent_state(2, 0.0, &y), ..inputs });
    assert_eq!(u, m.leader.state(0.0).u);
}
