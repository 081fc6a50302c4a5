//! # Simulation driver
//!
//! Runs a [`Model`] with any [`Integrator`] from `t = 0` to `t_end`, hands
//! every output sample (on the grid `k · output_dt`, by dense output) to an
//! [`Observer`], and makes the integrator stop exactly on every
//! discontinuity of the right-hand side (MODEL.md §11):
//!
//! - **dwell instants** `t_k = k τ_d` (proximity mode): the step ends on
//!   `t_k`, the graph `N_i(t_k)` is re-sampled, the integrator restarts;
//! - **`r_s` crossings** (proximity mode): after each accepted step, each
//!   sampled edge whose oriented switching function
//!   ([`crate::topology::Topology::switching_value`]) went from negative to
//!   non-negative is located by the Illinois method on the dense output;
//!   the step is then *redone* to end on the earliest crossing (so that no
//!   stage uses values from beyond it), the edge is switched, and the
//!   integrator restarts. With [`Crossings::StepEnd`] every crossed edge is
//!   switched at the end of its step instead (large swarms, fixed steps).
//!
//! - **events** ([`crate::events`]: failures, formation and leader
//!   changes): the step ends on the event time, the events due are applied
//!   to the model and the state, the integrator restarts.
//! - **communication instants** ([`crate::comm`]: beacons, arrivals,
//!   expiries, outage boundaries, sensing): the step ends on the instant,
//!   what is due is applied after the events and the dwell re-sampling of
//!   the same instant (beacons send the state there), the integrator
//!   restarts.
//!
//! A collision (a pair at Euclidean distance `≤ d_safe`) is recorded at the
//! end of the step where it starts; the capped barrier keeps the state
//! finite. A failing step (non-finite state, step size below its floor)
//! ends the run with what was computed so far.
//!
//! ## References
//! - M. Dowell, P. Jarratt, "A modified regula falsi method for computing the
//!   root of an equation", BIT 11 (1971) 168–174, doi:10.1007/BF01934364.
//! - L. F. Shampine, S. Thompson, "Event location for ordinary differential
//!   equations", Comput. Math. Appl. 39 (2000) 43–54,
//!   doi:10.1016/S0898-1221(99)00331-5.

use std::ops::ControlFlow;

use crate::events::Record;
use crate::integrate::{IntegrateError, Integrator, Stats};
use crate::math::vector_at;
use crate::model::Model;
use crate::neighbors::{CellGrid, pairs_within_into};
use crate::topology::{Crossings, TopologyMode};

/// End time and output grid of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSettings {
    /// End time `t_end > 0`.
    pub t_end: f64,
    /// Output grid spacing `0 < output_dt ≤ t_end`.
    pub output_dt: f64,
}

impl RunSettings {
    /// Number of grid intervals: `round(t_end/output_dt)` when that lands on
    /// `t_end` to 1e-9 relative, else the floor (then `t_end` is a last,
    /// off-grid sample).
    pub fn intervals(&self) -> u64 {
        let r = self.t_end / self.output_dt;
        let k = r.round();
        if (k - r).abs() <= 1e-9 * r.max(1.0) { k as u64 } else { r.floor() as u64 }
    }

    /// Number of output samples, `t = 0` and `t_end` included.
    pub fn samples(&self) -> u64 {
        let k = self.intervals();
        if self.on_grid(k) { k + 1 } else { k + 2 }
    }

    fn on_grid(&self, k: u64) -> bool {
        (k as f64 * self.output_dt - self.t_end).abs() <= 1e-9 * self.t_end
    }

    /// The `k`-th output time: `k · output_dt`, and exactly `t_end` for the last.
    pub fn output_time(&self, k: u64) -> f64 {
        if k + 1 >= self.samples() { self.t_end } else { k as f64 * self.output_dt }
    }
}

/// One output sample as handed to observers.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a, const D: usize> {
    /// Index on the output grid.
    pub index: u64,
    /// Time.
    pub t: f64,
    /// State `[x; v]`.
    pub y: &'a [f64],
    /// The model, with its graph as it is at `t`.
    pub model: &'a Model<D>,
}

/// The end of one accepted step as handed to observers.
#[derive(Debug, Clone, Copy)]
pub struct StepInfo<'a, const D: usize> {
    /// Time at the end of the step.
    pub t: f64,
    /// State at `t`.
    pub y: &'a [f64],
    /// The model, with the graph that holds from `t` on.
    pub model: &'a Model<D>,
    /// Integrator work so far.
    pub stats: Stats,
}

/// Receives the output samples and accepted steps of a run.
pub trait Observer<const D: usize> {
    /// Called on each output sample, in order; `Break` stops the run.
    fn sample(&mut self, sample: &Sample<'_, D>) -> ControlFlow<()>;

    /// Called after each accepted step (after any graph switch at its end);
    /// `Break` stops the run.
    fn step(&mut self, _step: &StepInfo<'_, D>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// A pair that came within `d_safe`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    /// Time (end of the step where it was seen).
    pub t: f64,
    /// First agent (0-based).
    pub i: usize,
    /// Second agent (0-based).
    pub j: usize,
    /// Euclidean distance at `t`.
    pub distance: f64,
}

/// Why a run stopped before `t_end`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The integrator could not take a step.
    #[error("at t = {t}: {source} (agent {agent}, {quantity})")]
    Integrator {
        /// Time reached.
        t: f64,
        /// 1-based id of the agent whose component failed (0 if unknown).
        agent: usize,
        /// `position` or `velocity`, or `state`.
        quantity: &'static str,
        /// The integrator's error.
        source: IntegrateError,
    },
    /// An event could not be applied.
    #[error("at t = {t}: event: {message}")]
    Event {
        /// Its time.
        t: f64,
        /// Why.
        message: String,
    },
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Reached `t_end`.
    Completed,
    /// An observer asked to stop.
    Stopped,
    /// A step failed.
    Failed(SimError),
}

impl SimError {
    fn event(t: f64, e: crate::error::ModelError) -> Self {
        SimError::Event { t, message: e.to_string() }
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    /// How it ended.
    pub outcome: Outcome,
    /// Time reached.
    pub t: f64,
    /// Integrator work.
    pub stats: Stats,
    /// Collisions in the order they began.
    pub collisions: Vec<Collision>,
    /// Graph switches (dwell re-samplings that changed the graph, `r_s` crossings).
    pub graph_switches: u64,
    /// What the events did (failures, take-overs, changes), in time order.
    pub records: Vec<Record>,
}

/// Runs `model` from `y0` at `t = 0` to `settings.t_end`.
pub fn simulate<const D: usize>(
    model: &mut Model<D>,
    integrator: &mut dyn Integrator,
    y0: &[f64],
    settings: RunSettings,
    observer: &mut dyn Observer<D>,
) -> RunReport {
    let n = model.n();
    let proximity = matches!(model.topology.mode, TopologyMode::Proximity(_));
    let mut buf = vec![0.0; y0.len()];
    let mut collisions = Vec::new();
    let mut scratch = CollisionScratch { grid: CellGrid::<D>::new(), close: Vec::new(), colliding: Vec::new() };
    let last = settings.samples() - 1;
    let t_end = settings.t_end;

    model.comm_start();
    model.resample_topology(y0);
    integrator.reset(model, 0.0, y0);
    check_collisions(model, &mut scratch, 0.0, y0, &mut collisions);
    let mut records = Vec::new();
    let report = |outcome, integrator: &dyn Integrator, model: &Model<D>, collisions, records| RunReport {
        outcome,
        t: integrator.t(),
        stats: integrator.stats(),
        collisions,
        graph_switches: model.topology.switches(),
        records,
    };
    // Events at t = 0 apply before the first sample.
    if model.events.next_time() <= 0.0 {
        buf.copy_from_slice(y0);
        if let Err(e) = model.apply_due_events(0.0, &mut buf, &mut records) {
            return report(Outcome::Failed(SimError::event(0.0, e)), integrator, model, collisions, records);
        }
        model.resample_topology(&buf);
        integrator.reset(model, 0.0, &buf);
    }
    // So do communication instants at t = 0 (beacons of phase 0, sensing, outages).
    if model.comm_next_time() <= 0.0 {
        buf.copy_from_slice(integrator.y());
        model.apply_comm(0.0, &buf);
        integrator.reset(model, 0.0, &buf);
    }
    let y0 = integrator.y().to_vec();
    if observer.sample(&Sample { index: 0, t: 0.0, y: &y0, model }).is_break() {
        return report(Outcome::Stopped, integrator, model, collisions, records);
    }
    let mut k = 1;
    let mut crossed = Vec::new();
    while integrator.t() < t_end {
        let t_dwell = model.topology.next_dwell(integrator.t());
        let t_event = model.events.next_time();
        let t_break = model.leader.next_breakpoint(integrator.t());
        let t_comm = model.comm_next_time();
        let t_stop = t_dwell.min(t_event).min(t_break).min(t_comm).min(t_end);
        if let Err(e) = integrator.step(model, t_stop) {
            return report(Outcome::Failed(locate_failure(e, n, D)), integrator, model, collisions, records);
        }
        let crossing = if proximity { locate_crossing(model, integrator, &mut buf, &mut crossed) } else { None };
        if let Some(t_cross) = crossing
            && t_cross < integrator.t()
            && let Err(e) = integrator.redo(model, t_cross)
        {
            return report(Outcome::Failed(locate_failure(e, n, D)), integrator, model, collisions, records);
        }
        let switched = crossing.is_some();
        while k <= last && settings.output_time(k) <= integrator.t() {
            let tk = settings.output_time(k);
            let y = if tk == integrator.t() {
                integrator.y()
            } else {
                integrator.interpolate(tk, &mut buf);
                &buf
            };
            if observer.sample(&Sample { index: k, t: tk, y, model }).is_break() {
                return report(Outcome::Stopped, integrator, model, collisions, records);
            }
            k += 1;
        }
        let t = integrator.t();
        check_collisions(model, &mut scratch, t, integrator.y(), &mut collisions);
        if switched {
            for &e in &crossed {
                model.topology.toggle(e);
            }
        }
        let event = t == t_event && t < t_end;
        let dwell = proximity && t == t_dwell && t < t_end;
        // On a breakpoint of the leader's motion u_l jumps: restart there so
        // that the next step does not reuse the last stage of this one.
        let breakpoint = t == t_break && t < t_end;
        let comm = t == t_comm && t < t_end;
        if switched || dwell || event || breakpoint || comm {
            buf.copy_from_slice(integrator.y());
        }
        if event && let Err(e) = model.apply_due_events(t, &mut buf, &mut records) {
            return report(Outcome::Failed(SimError::event(t, e)), integrator, model, collisions, records);
        }
        if dwell {
            model.resample_topology(&buf);
        }
        if comm {
            model.apply_comm(t, &buf);
        }
        if switched || dwell || event || breakpoint || comm {
            integrator.reset(model, t, &buf);
        }
        let info = StepInfo { t, y: integrator.y(), model, stats: integrator.stats() };
        if observer.step(&info).is_break() {
            return report(Outcome::Stopped, integrator, model, collisions, records);
        }
    }
    report(Outcome::Completed, integrator, model, collisions, records)
}

/// Maps a failing state component to its agent and quantity.
fn locate_failure(e: IntegrateError, n: usize, d: usize) -> SimError {
    let t = match e {
        IntegrateError::StepTooSmall { t, .. } | IntegrateError::NonFinite { t, .. } => t,
    };
    let (agent, quantity) = match e {
        IntegrateError::NonFinite { index, .. } if index < n * d => (index / d + 1, "position"),
        IntegrateError::NonFinite { index, .. } if index < 2 * n * d => ((index - n * d) / d + 1, "velocity"),
        _ => (0, "state"),
    };
    SimError::Integrator { t, agent, quantity, source: e }
}

/// Finds the earliest `r_s` crossing in the last step. Fills `crossed` with
/// the edges to switch there and returns its time, or `None`.
fn locate_crossing<const D: usize>(
    model: &Model<D>,
    integrator: &dyn Integrator,
    buf: &mut [f64],
    crossed: &mut Vec<usize>,
) -> Option<f64> {
    let topo = &model.topology;
    let nd = model.n() * D;
    let (t0, t1) = (integrator.t_prev(), integrator.t());
    // The candidates, ascending (in parallel for large graphs, in order).
    let y = &integrator.y()[..nd];
    let crossing = |e: &usize| topo.switching_value::<D>(*e, y) >= 0.0;
    let edges = 0..topo.edges().len();
    crossed.clear();
    #[cfg(feature = "parallel")]
    let scanned = edges.len() >= crate::model::PARALLEL_MIN_AGENTS && {
        use rayon::prelude::*;
        crossed.par_extend(edges.clone().into_par_iter().filter(crossing));
        true
    };
    #[cfg(not(feature = "parallel"))]
    let scanned = false;
    if !scanned {
        crossed.extend(edges.filter(crossing));
    }
    if crossed.is_empty() {
        return None;
    }
    if let TopologyMode::Proximity(p) = topo.mode
        && p.crossings == Crossings::StepEnd
    {
        return Some(t1);
    }
    // Earliest root over the candidates; ties within the tolerance switch together.
    let tol = 4.0 * f64::EPSILON * t1.abs().max(1.0);
    let mut roots = Vec::with_capacity(crossed.len());
    for &e in crossed.iter() {
        // Only the two agents' positions are interpolated, not the whole state.
        let [i, j] = topo.edges()[e].map(|k| k as usize);
        let (a, b) = buf.split_at_mut(D);
        let mut g = |t: f64| {
            integrator.interpolate_range(t, i * D..(i + 1) * D, a);
            integrator.interpolate_range(t, j * D..(j + 1) * D, &mut b[..D]);
            let d2: f64 = a.iter().zip(&b[..D]).map(|(p, q)| (p - q) * (p - q)).sum();
            topo.switching_value_at(e, d2)
        };
        let g0 = g(t0);
        // A pair already on the far side at the start sits on r_s to rounding
        // after a switch: switch it at the end of this step.
        let root = if g0 >= 0.0 { t1 } else { illinois(&mut g, t0, g0, t1, tol) };
        roots.push(root);
    }
    let t_cross = roots.iter().copied().fold(f64::INFINITY, f64::min);
    let mut k = 0;
    crossed.retain(|_| {
        k += 1;
        roots[k - 1] <= t_cross + tol
    });
    Some(t_cross)
}

/// The right end `b` of a bracket `[a, b]` with `g(a) < 0 ≤ g(b)` and
/// `b − a ≤ tol`, by the Illinois variant of regula falsi.
fn illinois(g: &mut impl FnMut(f64) -> f64, mut a: f64, mut ga: f64, mut b: f64, tol: f64) -> f64 {
    let mut gb = g(b);
    let mut side = 0;
    for _ in 0..200 {
        if b - a <= tol {
            break;
        }
        let mut c = b - gb * (b - a) / (gb - ga);
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let gc = g(c);
        if gc >= 0.0 {
            b = c;
            gb = gc;
            if side == 1 {
                ga *= 0.5;
            }
            side = 1;
        } else {
            a = c;
            ga = gc;
            if side == -1 {
                gb *= 0.5;
            }
            side = -1;
        }
    }
    b
}

/// Records pairs that come within `d_safe` (once per contact: a pair is
/// recorded again only after it has separated). With `d_safe = 0` only
/// coincident agents count.
///
/// With the model's Verlet lists, only the pairs that were within
/// `d_safe + r_skin` at the lists' build are tested (no other pair can be
/// within `d_safe` before the next build), and the lists brought up to date
/// here are the ones the next step's right-hand side uses at this state;
/// otherwise a grid of its own finds the close pairs.
fn check_collisions<const D: usize>(
    model: &Model<D>,
    scratch: &mut CollisionScratch<D>,
    t: f64,
    y: &[f64],
    out: &mut Vec<Collision>,
) {
    let d_safe = model.law.pair.d_safe;
    let n = model.n();
    let x = &y[..n * D];
    let limit = d_safe * d_safe;
    let CollisionScratch { grid, close, colliding } = scratch;
    if !model.collided_pairs_into(x, close) {
        pairs_within_into(grid, x, n, d_safe.max(1e-9), close);
        close.retain(|&[i, j]| (vector_at::<D>(x, i as usize) - vector_at::<D>(x, j as usize)).norm_squared() <= limit);
    }
    for &[i, j] in close.iter() {
        if colliding.binary_search(&[i, j]).is_err() {
            let distance = (vector_at::<D>(x, i as usize) - vector_at::<D>(x, j as usize)).norm();
            out.push(Collision { t, i: i as usize, j: j as usize, distance });
        }
    }
    std::mem::swap(colliding, close);
}

/// Reused buffers of the collision check (no allocation per step).
struct CollisionScratch<const D: usize> {
    grid: CellGrid<D>,
    close: Vec<[u32; 2]>,
    colliding: Vec<[u32; 2]>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_grid_lands_on_t_end() {
        let s = RunSettings { t_end: 50.0, output_dt: 0.01 };
        assert_eq!(s.intervals(), 5000);
        assert_eq!(s.samples(), 5001);
        assert_eq!(s.output_time(5000), 50.0);
        assert_eq!(s.output_time(1234), 1234.0 * 0.01);
        let s = RunSettings { t_end: 1.05, output_dt: 0.1 };
        assert_eq!(s.intervals(), 10);
        assert_eq!(s.samples(), 12);
        assert_eq!(s.output_time(11), 1.05);
    }

    #[test]
    fn illinois_finds_a_root_bracket() {
        let mut g = |t: f64| t * t - 2.0;
        let b = illinois(&mut g, 0.0, -2.0, 2.0, 1e-14);
        assert!((b - 2f64.sqrt()).abs() < 1e-13);
        assert!(g(b) >= 0.0);
    }
}
