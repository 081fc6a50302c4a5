//! # Reference formations
//!
//! Formation models with known behaviour, shared by tests and benches:
//!
//! - [`lone_aa`]: one AA and the leader, nothing else. With the quadratic
//!   leader potential the error `e = x_l − x` obeys `ë + b ė + k_l e = 0`
//!   (any constant `u_l` cancels), a damped oscillator with a closed form
//!   ([`lone_aa_error`]).
//! - [`random_formation`]: seeded random swarms of a few alliances, in
//!   either topology mode, with initial pairs well apart; the energy J of
//!   any of them never increases (docs/model.md §8).

use crate::control::{BetweenAlliances, ControlLaw};
use crate::initial::Uniform;
use crate::leader::Leader;
use crate::math::Vector;
use crate::model::Model;
use crate::obstacle::Obstacles;
use crate::potential::{LeaderPotential, LeaderPotentialKind, PairPotential};
use crate::shape::{DEFAULT_WEDGE_HALF_ANGLE, ShapeKind};
use crate::structure::{Alliance, Structure};
use crate::topology::{Proximity, Topology};

/// The paper's gains: `k = 10, σ = 1, h = 0.2, d_safe = 0, d_a = 1, range = 10,
/// a = b = k_l = 10` (docs/model.md §16), with the given leader potential.
pub fn paper_law(leader: LeaderPotentialKind) -> ControlLaw {
    ControlLaw {
        pair: PairPotential::new(10.0, 1.0, 0.2, 0.0, 1.0, 10.0, 0.01).expect("paper parameters are valid"),
        leader: LeaderPotential::new(leader, 10.0, 1.0).expect("paper parameters are valid"),
        a: 10.0,
        b: 10.0,
        between_alliances: BetweenAlliances::Repulsive,
        k_shape: crate::control::DEFAULT_K_SHAPE,
    }
}

/// The paper's 5-agent case (its §5, Fig. 4–6): a virtual leader at
/// (9, 11) moving with velocity (1, 1), AA 1 and followers 2–4 in one
/// alliance, edges 1-2, 1-3, 1-4, 2-4, 3-4, the paper's gains ([`paper_law`]
/// with the σ-norm leader potential), and fixed start points in `[0, 20]²`
/// with velocities in `[−0.5, 0.5]²`. Returns the model and its initial state.
pub fn paper_fig4() -> (Model<2>, Vec<f64>) {
    let structure = Structure::single(4, 0).expect("four agents in one alliance");
    let topology = Topology::fixed(4, &[[0, 1], [0, 2], [0, 3], [1, 3], [2, 3]]).expect("valid edges");
    let leader = Leader::constant(Vector::<2>::new(9.0, 11.0), Vector::<2>::new(1.0, 1.0), Vector::<2>::zeros());
    let model = Model::new(paper_law(LeaderPotentialKind::Sigma), structure, topology, leader, Obstacles::none(1.0));
    let y0 = vec![
        3.0, 4.0, 15.0, 6.0, 7.0, 17.0, 12.0, 13.0, // positions
        0.2, -0.3, -0.4, 0.1, 0.5, 0.5, -0.1, 0.0, // velocities
    ];
    (model, y0)
}

/// One AA at `x0` with velocity `v0`, and a leader at the origin moving with
/// `v_l` and acceleration `u_l`; quadratic leader potential, paper gains.
/// Returns the model and its initial state.
pub fn lone_aa<const D: usize>(x0: Vector<D>, v0: Vector<D>, v_l: Vector<D>, u_l: Vector<D>) -> (Model<D>, Vec<f64>) {
    let structure = Structure::new(1, vec![Alliance { aa: 0, members: vec![0], offset: Vector::<D>::zeros() }])
        .expect("one agent in one alliance");
    let model = Model {
        law: paper_law(LeaderPotentialKind::Quadratic),
        structure,
        topology: Topology::fixed(1, &[]).expect("no edges"),
        leader: Leader::constant(Vector::<D>::zeros(), v_l, u_l),
        obstacles: Obstacles::none(1.0),
        neighbors: Default::default(),
        formation: Default::default(),
        limits: Vec::new(),
        events: Vec::new(),
        comm: None,
    };
    let mut y0 = x0.as_slice().to_vec();
    y0.extend_from_slice(v0.as_slice());
    (model, y0)
}

/// The closed-form error `e(t) = x_l(t) − x(t)` of [`lone_aa`] (paper gains,
/// `b = k_l = 10`): with roots `λ± = (−b ± sqrt(b² − 4 k_l))/2` of the
/// overdamped characteristic polynomial, `e = c₊ e^{λ₊ t} + c₋ e^{λ₋ t}`.
pub fn lone_aa_error<const D: usize>(t: f64, e0: Vector<D>, de0: Vector<D>) -> Vector<D> {
    let (b, k_l) = (10.0f64, 10.0f64);
    let disc = (b * b - 4.0 * k_l).sqrt();
    let (lp, lm) = (0.5 * (-b + disc), 0.5 * (-b - disc));
    // e(0) = c₊ + c₋, ė(0) = λ₊ c₊ + λ₋ c₋.
    let cp = (de0 - e0 * lm) / (lp - lm);
    let cm = e0 - cp;
    cp * (lp * t).exp() + cm * (lm * t).exp()
}

/// A seeded random swarm: `n` agents in `alliances` alliances (members dealt
/// round-robin, the first member the AA, anchors spread 3 apart), positions
/// in a box of side `1.2·sqrt(n)` with every initial pair at least 0.4
/// apart, velocities in `[−0.5, 0.5]^D`. Fixed mode: each alliance a random
/// spanning tree plus a few random extra edges (some across alliances).
/// Proximity mode: `r_s = 4, r_nb = 3, r_a = 1, τ_d = 0.05`, optionally only
/// inside alliances. The paper's gains, range 5, the given leader potential.
pub fn random_formation<const D: usize>(
    seed: u64,
    n: usize,
    alliances: usize,
    proximity: bool,
    within_alliance: bool,
    leader: LeaderPotentialKind,
) -> (Model<D>, Vec<f64>) {
    let mut rng = Uniform::new(seed);
    let side = 1.2 * (n as f64).sqrt();
    let lo = Vector::<D>::zeros();
    let hi = Vector::<D>::repeat(side);
    let mut x: Vec<Vector<D>> = Vec::with_capacity(n);
    while x.len() < n {
        let p = rng.in_box(&lo, &hi);
        if x.iter().all(|q| (p - q).norm() >= 0.4) {
            x.push(p);
        }
    }
    let vmax = Vector::<D>::repeat(0.5);
    let v: Vec<Vector<D>> = (0..n).map(|_| rng.in_box(&-vmax, &vmax)).collect();
    let alliances = alliances.clamp(1, n);
    let groups: Vec<Alliance<D>> = (0..alliances)
        .map(|a| {
            let members: Vec<usize> = (a..n).step_by(alliances).collect();
            let mut offset = Vector::<D>::zeros();
            offset[0] = 3.0 * a as f64;
            Alliance { aa: members[0], members, offset }
        })
        .collect();
    let topology = if proximity {
        Topology::proximity(n, Proximity::new(4.0, 3.0, 1.0, 0.05, within_alliance).expect("valid radii"))
    } else {
        let mut edges = Vec::new();
        for g in &groups {
            for (k, &m) in g.members.iter().enumerate().skip(1) {
                let parent = g.members[(rng.unit() * k as f64) as usize];
                edges.push([parent, m]);
            }
        }
        for _ in 0..n / 2 {
            let i = (rng.unit() * n as f64) as usize;
            let j = (rng.unit() * n as f64) as usize;
            let key = [i.min(j), i.max(j)];
            if i != j && !edges.iter().any(|e| [e[0].min(e[1]), e[0].max(e[1])] == key) {
                edges.push(key);
            }
        }
        Topology::fixed(n, &edges).expect("edges are valid by construction")
    };
    let mut law = paper_law(leader);
    law.pair = PairPotential::new(10.0, 1.0, 0.2, 0.0, 1.0, 5.0, 0.01).expect("valid");
    let model = Model {
        law,
        structure: Structure::new(n, groups).expect("round-robin alliances are valid"),
        topology,
        leader: Leader::constant(
            Vector::<D>::repeat(0.5 * side),
            Vector::<D>::from_fn(|k, _| if k == 0 { 1.0 } else { 0.5 }),
            Vector::<D>::from_fn(|k, _| if k == 1 { 0.1 } else { 0.0 }),
        ),
        obstacles: Obstacles::none(1.0),
        neighbors: Default::default(),
        formation: Default::default(),
        limits: Vec::new(),
        events: Vec::new(),
        comm: None,
    };
    let mut y0 = Vec::with_capacity(2 * n * D);
    x.iter().for_each(|p| y0.extend_from_slice(p.as_slice()));
    v.iter().for_each(|p| y0.extend_from_slice(p.as_slice()));
    (model, y0)
}

/// [`random_formation`] (8 agents, 2 alliances, proximity mode) pushed to
/// spread out fast: outward velocities `12 (x_i − x̄)`, weak consensus
/// `a = 2`, radii `r_s = 4, r_nb = 3, r_a = 1` and the given dwell time.
/// With a dwell of 0.25 s sampled neighbours leave `r_s` between dwell
/// instants; the switching and Theorem 2 tests run it.
pub fn spreading_formation(seed: u64, dwell: f64) -> (Model<2>, Vec<f64>) {
    let (mut m, mut y0) = random_formation::<2>(seed, 8, 2, true, false, LeaderPotentialKind::Quadratic);
    let n = m.n();
    let mut centre = [0.0; 2];
    for i in 0..n {
        centre[0] += y0[2 * i] / n as f64;
        centre[1] += y0[2 * i + 1] / n as f64;
    }
    for i in 0..n {
        y0[2 * (n + i)] = 12.0 * (y0[2 * i] - centre[0]);
        y0[2 * (n + i) + 1] = 12.0 * (y0[2 * i + 1] - centre[1]);
    }
    m.law.a = 2.0;
    m.topology = Topology::proximity(n, Proximity::new(4.0, 3.0, 1.0, dwell, false).expect("valid radii"));
    (m, y0)
}

/// The shapes of [`ShapeKind`] other than the lattice, one per index
/// (cyclic): line, column, wedge, diamond, circle, and a custom zig-zag.
pub fn shape_number<const D: usize>(k: usize, members: usize) -> ShapeKind<D> {
    match k % 6 {
        0 => ShapeKind::Line,
        1 => ShapeKind::Column,
        2 => ShapeKind::Wedge { half_angle: DEFAULT_WEDGE_HALF_ANGLE },
        3 => ShapeKind::Diamond,
        4 => ShapeKind::Circle,
        _ => ShapeKind::Custom(
            (0..members)
                .map(|m| {
                    let mut p = Vector::<D>::zeros();
                    p[0] = -1.2 * m as f64;
                    p[1] = if m % 2 == 0 { 0.0 } else { 0.8 };
                    p
                })
                .collect(),
        ),
    }
}

/// Gives alliance `a` of `model` the shape [`shape_number`]`(a + first)` at
/// spacing 1.2 (above the test laws' `d_a = 1`).
pub fn shape_alliances<const D: usize>(model: &mut Model<D>, first: usize) {
    for a in 0..model.structure.alliances().len() {
        let al = &model.structure.alliances()[a];
        let slots = shape_number::<D>(a + first, al.members.len())
            .slots(&al.members, al.aa, 1.2)
            .expect("valid shapes")
            .expect("not the lattice");
        model.structure.set_slots(a, Some(&slots)).expect("one slot per member");
    }
}
