//! # Metrics
//!
//! What a run is judged by, at each output sample (the columns of
//! `metrics.csv`) and over the whole run:
//!
//! ```text
//! max_velocity_error  = max_i |v_i − v_l|                       (agents that have not failed)
//! aa_position_error   = max over alliances of |x_AA − (x_l + c_a + p_AA)|   (p_AA = 0 in a lattice)
//! min_pair_distance   = min_{i<j} |x_i − x_j|            (Euclidean)
//! min_obstacle_clearance = min_{i, o} |x_i − q_o(x_i)| − r_crit,o   (q_o: centre, or nearest point of a wall)
//! ```
//!
//! and the energy `J` and its parts ([`crate::energy`]). [`Tracker`] adds
//! what needs the controls, the graph or the whole history:
//!
//! ```text
//! sum_u2            = Σ_i |u_i|²                    (u from Model::controls)
//! max_u             = max_i |u_i|
//! control_effort    = ∫_0^t Σ_i |u_i|² dt           (trapezoid rule on the output grid)
//! formation_error_a = sqrt( mean over graph edges i–j inside alliance a of (|x_i − x_j| − d_a)² )   lattice
//!                   = sqrt( mean over graph edges i–j inside alliance a of |x_j − x_i − (p_j − p_i)|² )  shape
//! lambda_min_La     = λ_min(L + B) of the graph in effect (recomputed whenever it changes:
//!                     each dwell re-sampling that changes it and each r_s crossing;
//!                     up to TRACKER_SPECTRUM_MAX = 2000 agents)
//! settling time     = the first output time after which the error stays below its tolerance
//! obstacle collisions = agents reaching a critical ring (clearance ≤ 0), checked at every
//!                     accepted step and output sample, once per contact
//! max_speed         = max over samples and agents of |v_i|
//! ```
//!
//! With a communication model ([`crate::comm`]) it also folds the ages of
//! the information used and the time without news ([`CommTrack`]).

use crate::analysis::Eigenvalue;
use crate::comm::{Comm, CommSample};
use crate::energy::Energy;
use crate::math::vector_at;
use crate::model::Model;
use crate::obstacle::ObstacleContacts;
use crate::sigma::length_of_sigma_norm;
use crate::simulation::{Sample, StepInfo};

/// The metrics at one output time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleMetrics {
    /// Time.
    pub t: f64,
    /// `J` and its parts.
    pub energy: Energy,
    /// `max_i |v_i − v_l|`.
    pub max_velocity_error: f64,
    /// `max_a |x_AA(a) − (x_l + c_a)|`.
    pub aa_position_error: f64,
    /// Smallest Euclidean distance over all pairs (infinity for one agent).
    pub min_pair_distance: f64,
    /// Smallest clearance to an obstacle's critical ring (infinity with none).
    pub min_obstacle_clearance: f64,
}

impl<const D: usize> Model<D> {
    /// `|x_AA − (x_l + c_a + p_AA)|` of alliance `a` with the leader in state
    /// `l` and the formation frame `frame`; `None` if it has no AA.
    pub fn aa_error(&self, y: &[f64], a: usize, l: &crate::leader::LeaderState<D>, frame: (f64, f64)) -> Option<f64> {
        let s = &self.structure;
        if !s.is_led(a) {
            return None;
        }
        let aa = s.alliances()[a].aa;
        Some((self.position(y, aa) - self.anchor_of(aa, l, frame)).norm())
    }

    /// Per alliance, its AA's position error at time `t` ([`Model::aa_error`];
    /// NaN for an alliance with no AA), into `out`.
    pub fn aa_errors(&self, t: f64, y: &[f64], out: &mut [f64]) {
        let l = self.leader.state(t);
        let frame = self.frame(&l);
        for (a, e) in out.iter_mut().enumerate() {
            *e = self.aa_error(y, a, &l, frame).unwrap_or(f64::NAN);
        }
    }

    /// The metrics at time `t`, state `y`.
    pub fn sample_metrics(&self, t: f64, y: &[f64]) -> SampleMetrics {
        let n = self.n();
        let l = self.leader.state(t);
        let mut max_velocity_error: f64 = 0.0;
        let mut min_d2 = f64::INFINITY;
        let mut min_obstacle_clearance = f64::INFINITY;
        let x = &y[..n * D];
        for i in (0..n).filter(|&i| !self.structure.is_failed(i)) {
            let xi = vector_at::<D>(y, i);
            max_velocity_error = max_velocity_error.max((self.velocity(y, i) - l.v).norm());
            min_obstacle_clearance = min_obstacle_clearance.min(self.obstacles.clearance(&xi));
        }
        let failed = |i: usize| self.structure.is_failed(i);
        let pairs = self.pair_sums(x);
        min_d2 = min_d2.min(pairs.min_d2);
        if min_d2.is_infinite() {
            // No pair within range: the closest pair is farther; find it by all pairs.
            for i in (0..n).filter(|&i| !failed(i)) {
                let xi = vector_at::<D>(y, i);
                for j in (i + 1..n).filter(|&j| !failed(j)) {
                    min_d2 = min_d2.min((vector_at::<D>(y, j) - xi).norm_squared());
                }
            }
        }
        let frame = self.frame(&l);
        let aa_position_error =
            (0..self.structure.alliances().len()).filter_map(|a| self.aa_error(y, a, &l, frame)).fold(0.0, f64::max);
        SampleMetrics {
            t,
            energy: self.energy_with(t, y, pairs.v_a),
            max_velocity_error,
            aa_position_error,
            min_pair_distance: min_d2.sqrt(),
            min_obstacle_clearance,
        }
    }
}

/// Run-wide figures folded from the samples in time order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunMetrics {
    /// `J` at the first sample.
    pub energy_initial: f64,
    /// `J` at the last sample.
    pub energy_final: f64,
    /// `max_n (J(t_{n+1}) − J(t_n))` over the output grid, 0 if J never rises.
    pub energy_max_increase: f64,
    /// Smallest pair distance over all samples.
    pub min_pair_distance: f64,
    /// Smallest obstacle clearance over all samples.
    pub min_obstacle_clearance: f64,
    /// The last sample's metrics.
    pub last: Option<SampleMetrics>,
    /// Samples folded.
    pub samples: u64,
}

impl Default for RunMetrics {
    fn default() -> Self {
        Self {
            energy_initial: f64::NAN,
            energy_final: f64::NAN,
            energy_max_increase: 0.0,
            min_pair_distance: f64::INFINITY,
            min_obstacle_clearance: f64::INFINITY,
            last: None,
            samples: 0,
        }
    }
}

impl RunMetrics {
    /// Folds in the next sample.
    pub fn add(&mut self, m: &SampleMetrics) {
        match self.last {
            None => self.energy_initial = m.energy.j,
            Some(prev) => self.energy_max_increase = self.energy_max_increase.max(m.energy.j - prev.energy.j),
        }
        self.energy_final = m.energy.j;
        self.min_pair_distance = self.min_pair_distance.min(m.min_pair_distance);
        self.min_obstacle_clearance = self.min_obstacle_clearance.min(m.min_obstacle_clearance);
        self.last = Some(*m);
        self.samples += 1;
    }
}

/// The control figures at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlSample {
    /// `Σ_i |u_i|²`.
    pub sum_u2: f64,
    /// `max_i |u_i|`.
    pub max_u: f64,
}

impl<const D: usize> Model<D> {
    /// `Σ_i |u_i|²` and `max_i |u_i|` at time `t`, state `y`; `u` (length
    /// `N·D`) receives the controls.
    pub fn control_sample(&self, t: f64, y: &[f64], u: &mut [f64]) -> ControlSample {
        self.control_sample_with(None, t, y, u)
    }

    /// [`Model::control_sample`] with the messages of `comm` (`None`: ideal communication).
    pub fn control_sample_with(&self, comm: Option<&Comm<D>>, t: f64, y: &[f64], u: &mut [f64]) -> ControlSample {
        self.controls_with(comm, t, y, u);
        let mut c = ControlSample::default();
        for ui in u.chunks_exact(D) {
            let u2: f64 = ui.iter().map(|x| x * x).sum();
            c.sum_u2 += u2;
            c.max_u = c.max_u.max(u2.sqrt());
        }
        c
    }

    /// Per alliance `a`, the RMS formation error over its graph neighbour
    /// pairs (active edges with both ends in `a`): in a lattice the deviation
    /// of their distances from `d_a`, `sqrt(mean (|x_i − x_j| − d_a)²)`; in a
    /// shape the deviation from the slots' displacement, `sqrt(mean |x_j − x_i
    /// − (p_j − p_i)|²)` at time `t`. Into `out` (one entry per alliance; NaN
    /// for an alliance without such a pair).
    pub fn formation_errors(&self, t: f64, y: &[f64], out: &mut [f64]) {
        let p = &self.law.pair;
        let d_a = length_of_sigma_norm(p.r1, p.sigma);
        let s = &self.structure;
        let frame = self.frame(&self.leader.state(t));
        for (a, (al, e)) in s.alliances().iter().zip(out.iter_mut()).enumerate() {
            let (mut sum, mut pairs) = (0.0, 0usize);
            for &i in &al.members {
                let xi = vector_at::<D>(y, i);
                for j in self.topology.neighbors(i) {
                    if j > i && s.alliance_of(j) == a {
                        let dx = vector_at::<D>(y, j) - xi;
                        let dev2 = match (self.world_slot(i, frame), self.world_slot(j, frame)) {
                            (Some(p_i), Some(p_j)) => (dx - (p_j - p_i)).norm_squared(),
                            _ => (dx.norm() - d_a).powi(2),
                        };
                        sum += dev2;
                        pairs += 1;
                    }
                }
            }
            *e = if pairs == 0 { f64::NAN } else { (sum / pairs as f64).sqrt() };
        }
    }
}

/// The settling time of one error: the first output time after which it
/// stays below `tolerance` (strictly), up to the last sample seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settling {
    /// The tolerance.
    pub tolerance: f64,
    since: Option<f64>,
}

impl Settling {
    /// A settling tracker with the given tolerance.
    pub fn new(tolerance: f64) -> Self {
        Self { tolerance, since: None }
    }

    /// Folds in the error `e` at time `t` (times in order).
    pub fn add(&mut self, t: f64, e: f64) {
        if e < self.tolerance {
            self.since.get_or_insert(t);
        } else {
            self.since = None;
        }
    }

    /// The settling time, `None` if the last error seen is not below the tolerance.
    pub fn time(&self) -> Option<f64> {
        self.since
    }
}

/// The information figures of a run with a communication model, folded
/// over the output samples ([`crate::comm::Comm::sample`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CommTrack {
    /// The last sample's figures.
    pub last: CommSample,
    /// Uses of information over all samples.
    pub uses: u64,
    /// Sum of their ages.
    pub age_sum: f64,
    /// Largest age over all samples.
    pub age_max: f64,
    /// Largest time without news over all samples.
    pub no_news_max: f64,
}

impl CommTrack {
    /// Folds in one sample.
    pub fn add(&mut self, c: CommSample) {
        self.last = c;
        self.uses += c.uses;
        self.age_sum += c.age_sum;
        self.age_max = self.age_max.max(c.age_max);
        self.no_news_max = self.no_news_max.max(c.no_news_max);
    }

    /// Mean age over every use at every sample (NaN if none).
    pub fn age_mean(&self) -> f64 {
        if self.uses == 0 { f64::NAN } else { self.age_sum / self.uses as f64 }
    }
}

/// Default tolerance of the settling times (velocity and AA position error).
pub const DEFAULT_SETTLE_TOLERANCE: f64 = 1e-2;

/// Largest `N` for which [`Tracker`] uses the dense eigen-solver (Lanczos above).
pub const TRACKER_DENSE_MAX: usize = 400;

/// Largest `N` for which [`Tracker`] follows `λ_min(La(t))` at all: above
/// it a proximity run would solve a large eigenproblem at every dwell
/// instant (seconds each at 10⁵ agents); `skein analyze` gives the t0 value.
pub const TRACKER_SPECTRUM_MAX: usize = 2000;

/// The run metrics that need the controls, the graph or the history:
/// feed it every output sample ([`Tracker::sample`]) and every accepted step
/// ([`Tracker::step`]). Its buffers are allocated once, in [`Tracker::new`].
#[derive(Debug, Clone)]
pub struct Tracker {
    /// Settling of `max_i |v_i − v_l|`.
    pub velocity: Settling,
    /// Settling of the AA position error.
    pub aa_position: Settling,
    /// The controls at the last sample (flat `N·D`).
    pub u: Vec<f64>,
    /// The formation error per alliance at the last sample.
    pub formation: Vec<f64>,
    /// The AA position error per alliance at the last sample (NaN: no AA).
    pub aa_errors: Vec<f64>,
    /// One recovery window per time agents failed: its start and since when
    /// both errors have been below their tolerances ([`Tracker::recovery_time`]).
    recoveries: Vec<(f64, Option<f64>)>,
    alive_seen: Option<usize>,
    /// Control figures at the last sample.
    pub control: ControlSample,
    /// `∫ Σ|u_i|² dt` up to the last sample (trapezoid rule).
    pub control_effort: f64,
    /// `max_{t, i} |u_i|` over the samples.
    pub max_u: f64,
    /// `max_{t, i} |v_i|` over the samples (agents that have not failed).
    pub max_speed: f64,
    /// Information ages and news over the samples, with a communication model.
    pub comm: Option<CommTrack>,
    /// `λ_min(La)` of the graph in effect (`None` above [`TRACKER_SPECTRUM_MAX`] agents).
    pub lambda: Option<Eigenvalue>,
    /// `λ_m = min_t λ_min(La(t))` over every graph in effect so far.
    pub lambda_m: f64,
    /// Times `λ_min(La)` was computed (one per distinct graph).
    pub lambda_evaluations: u64,
    /// Agents that reached an obstacle's critical ring.
    pub obstacle_contacts: ObstacleContacts,
    seen_switches: Option<u64>,
    last: Option<(f64, f64)>,
}

impl Tracker {
    /// A tracker for `n` agents in `D` dimensions and `alliances` alliances.
    pub fn new(n: usize, dim: usize, alliances: usize, velocity_tolerance: f64, position_tolerance: f64) -> Self {
        Self {
            velocity: Settling::new(velocity_tolerance),
            aa_position: Settling::new(position_tolerance),
            u: vec![0.0; n * dim],
            formation: vec![f64::NAN; alliances],
            aa_errors: vec![f64::NAN; alliances],
            recoveries: Vec::new(),
            alive_seen: None,
            control: ControlSample::default(),
            control_effort: 0.0,
            max_u: 0.0,
            max_speed: 0.0,
            comm: None,
            lambda: None,
            lambda_m: f64::INFINITY,
            lambda_evaluations: 0,
            obstacle_contacts: ObstacleContacts::default(),
            seen_switches: None,
            last: None,
        }
    }

    fn refresh_lambda<const D: usize>(&mut self, model: &Model<D>) {
        let switches = model.topology.switches();
        if self.seen_switches != Some(switches) && model.n() <= TRACKER_SPECTRUM_MAX {
            let e = model.lambda_min_la(TRACKER_DENSE_MAX);
            self.lambda_m = self.lambda_m.min(e.value);
            self.lambda = Some(e);
            self.lambda_evaluations += 1;
            self.seen_switches = Some(switches);
        }
    }

    /// Folds in an output sample; `m` is its [`Model::sample_metrics`].
    pub fn sample<const D: usize>(&mut self, s: &Sample<'_, D>, m: &SampleMetrics) {
        self.refresh_lambda(s.model);
        self.control = s.model.control_sample_with(s.comm, s.t, s.y, &mut self.u);
        if let Some((t0, r0)) = self.last {
            self.control_effort += 0.5 * (s.t - t0) * (r0 + self.control.sum_u2);
        }
        self.last = Some((s.t, self.control.sum_u2));
        self.max_u = self.max_u.max(self.control.max_u);
        let n = s.model.n();
        for i in (0..n).filter(|&i| !s.model.structure.is_failed(i)) {
            self.max_speed = self.max_speed.max(s.model.velocity(s.y, i).norm());
        }
        if let Some(c) = s.comm_sample() {
            self.comm.get_or_insert_default().add(c);
        }
        s.model.formation_errors(s.t, s.y, &mut self.formation);
        s.model.aa_errors(s.t, s.y, &mut self.aa_errors);
        self.alive_seen.get_or_insert(s.model.structure.alive());
        if let Some((_, since)) = self.recoveries.last_mut() {
            if m.max_velocity_error < self.velocity.tolerance && m.aa_position_error < self.aa_position.tolerance {
                since.get_or_insert(s.t);
            } else {
                *since = None;
            }
        }
        self.velocity.add(s.t, m.max_velocity_error);
        self.aa_position.add(s.t, m.aa_position_error);
        let n = s.model.n();
        self.obstacle_contacts.check(&s.model.obstacles, s.t, &s.y[..n * D]);
    }

    /// The recovery time after the failures at `t0`: from `t0` to the first
    /// sample time from which both the velocity and the AA position errors
    /// stay below their tolerances until the next failure (or the last
    /// sample). `None` if they are not both below at the end of that window,
    /// or if no failure happened at `t0`. Kept in O(1) memory per failure
    /// time, not per sample.
    pub fn recovery_time(&self, t0: f64) -> Option<f64> {
        self.recoveries.iter().find(|r| r.0 == t0).and_then(|r| r.1).map(|t| t - t0)
    }

    /// Folds in an accepted step: the graph that holds from its end on, and
    /// the obstacle contacts at its end.
    pub fn step<const D: usize>(&mut self, s: &StepInfo<'_, D>) {
        let alive = s.model.structure.alive();
        if self.alive_seen.is_some_and(|seen| alive < seen) {
            self.recoveries.push((s.t, None));
        }
        self.alive_seen = Some(alive);
        self.refresh_lambda(s.model);
        let n = s.model.n();
        self.obstacle_contacts.check(&s.model.obstacles, s.t, &s.y[..n * D]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::leader::Leader;
    use crate::math::Vector;
    use crate::obstacle::Obstacles;
    use crate::potential::LeaderPotentialKind;
    use crate::structure::{Alliance, Structure};
    use crate::test_models::formation::{lone_aa, paper_law};
    use crate::topology::Topology;

    #[test]
    fn settling_time_is_the_start_of_the_last_stretch_below_tolerance() {
        let mut s = Settling::new(1e-2);
        for (t, e) in [(0.0, 0.5), (1.0, 0.005), (2.0, 0.02), (3.0, 0.001), (4.0, 0.002)] {
            s.add(t, e);
        }
        assert_eq!(s.time(), Some(3.0));
        s.add(5.0, 0.01); // not strictly below
        assert_eq!(s.time(), None);
    }

    #[test]
    fn control_of_a_lone_aa_by_hand() {
        // Quadratic leader potential: u = k_l (x_l − x) − b (v − v_l) + u_l with
        // x = (1, 0), v = 0, x_l = 0, v_l = (0, 2), u_l = (0.5, 0), k_l = b = 10:
        // u = (−10, 0) + (0, 20) + (0.5, 0) = (−9.5, 20).
        let (m, y0) = lone_aa::<2>(
            Vector::<2>::new(1.0, 0.0),
            Vector::<2>::zeros(),
            Vector::<2>::new(0.0, 2.0),
            Vector::<2>::new(0.5, 0.0),
        );
        let mut u = vec![0.0; 2];
        let c = m.control_sample(0.0, &y0, &mut u);
        assert_eq!(u, vec![-9.5, 20.0]);
        assert_eq!(c.sum_u2, 9.5 * 9.5 + 400.0);
        assert_eq!(c.max_u, (9.5f64 * 9.5 + 400.0).sqrt());
    }

    #[test]
    fn formation_error_over_graph_neighbours_inside_each_alliance() {
        // Alliance 0 = {0, 1, 2} on edges 0–1 (length 2) and 1–2 (length 1):
        // deviations from d_a = 1 are 1 and 0, RMS sqrt(1/2). Edge 2–3 crosses
        // alliances and is ignored; alliance 1 = {3} has no pair: NaN.
        let structure = Structure::new(
            4,
            vec![
                Alliance { aa: 0, members: vec![0, 1, 2], offset: Vector::<2>::zeros() },
                Alliance { aa: 3, members: vec![3], offset: Vector::<2>::zeros() },
            ],
        )
        .unwrap();
        let m = Model {
            law: paper_law(LeaderPotentialKind::Quadratic),
            structure,
            topology: Topology::fixed(4, &[[0, 1], [1, 2], [2, 3]]).unwrap(),
            leader: Leader::constant(Vector::<2>::zeros(), Vector::<2>::zeros(), Vector::<2>::zeros()),
            obstacles: Obstacles::none(1.0),
            neighbors: Default::default(),
            formation: Default::default(),
            limits: Vec::new(),
            events: Default::default(),
            comm: None,
        };
        let mut y = vec![0.0, 0.0, 2.0, 0.0, 2.0, 1.0, 5.0, 5.0];
        y.extend([0.0; 8]);
        let mut out = [0.0; 2];
        m.formation_errors(0.0, &y, &mut out);
        assert!((out[0] - 0.5f64.sqrt()).abs() < 1e-15, "{out:?}");
        assert!(out[1].is_nan());
    }
}
