//! # Simulation: a run you can step
//!
//! A [`Simulation`] runs a [`Model`] (the configuration, never changed)
//! with any [`Integrator`]: it keeps everything a run mutates — a working
//! copy of the model that events change, the event cursor, the messages of
//! the communication model, the collision record, the integrator, the time
//! and the state — so one model starts any number of simulations. As in
//! diffsol, the user writes the loop:
//!
//! ```
//! use skein_core::prelude::*;
//!
//! let (model, y0) = skein_core::test_models::paper_fig4();
//! let integrator = Box::new(Dopri5::new(y0.len(), Dopri5Options::default()));
//! let mut sim = Simulation::new(&model, integrator, &y0).unwrap();
//! sim.set_stop_time(1.0);
//! while sim.t() < 1.0 {
//!     sim.step().unwrap();
//! }
//! assert_eq!(sim.t(), 1.0);
//! ```
//!
//! and [`Simulation::run`] is that loop with output samples (on the grid
//! `k · output_dt`, by dense output) handed to an [`Observer`]. Each step
//! ends exactly on every discontinuity of the right-hand side
//! (docs/model.md §Integration):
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
//! What is due at the end of a step (a graph switch, events, a dwell
//! re-sampling, communication) is applied when the next step starts, so
//! that between two steps the dense output of the last one
//! ([`Simulation::interpolate`]) is there to sample; [`Simulation::run`]
//! applies it right after the step's samples, as before each
//! [`Observer::step`].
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

use crate::comm::{Comm, CommSample};
use crate::crossings::CrossingWatch;
use crate::events::{Event, Record, Reported, Schedule};
use crate::integrate::Fleet;
use crate::integrate::{IntegrateError, Integrator, Stats};
use crate::math::vector_at;
use crate::model::{Dynamics, Model};
use crate::neighbors::{CellGrid, pairs_within_into};
use crate::structure::Role;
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
    /// The messages the agents hold (with a communication model).
    pub comm: Option<&'a Comm<D>>,
    /// The vehicles, when a [`Fleet`] flies the run: their state at the
    /// end of the step that holds `t` (at `t` itself when `t` ends a step,
    /// else within one attitude period after it).
    pub fleet: Option<&'a Fleet>,
}

impl<const D: usize> Sample<'_, D> {
    /// The ages of the information the controllers use now and the
    /// longest time without news ([`Comm::sample`]); `None` without a
    /// communication model.
    pub fn comm_sample(&self) -> Option<CommSample> {
        self.comm.map(|c| c.sample(self.model.network(), self.t))
    }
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
    /// The messages the agents hold (with a communication model).
    pub comm: Option<&'a Comm<D>>,
    /// The vehicles at `t`, when a [`Fleet`] flies the run.
    pub fleet: Option<&'a Fleet>,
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
    /// The model or the initial state cannot start a simulation.
    #[error("cannot start the simulation: {message}")]
    Setup {
        /// Why.
        message: String,
    },
    /// A step was asked for at the stop time (raise it with
    /// [`Simulation::set_stop_time`]).
    #[error("at t = {t}: the stop time {stop} is reached (raise it to step on)")]
    AtStopTime {
        /// Time reached.
        t: f64,
        /// The stop time.
        stop: f64,
    },
    /// Dense output was asked for outside the last step.
    #[error("t = {t} is outside the last step [{from}, {to}]")]
    OutsideStep {
        /// The time asked for.
        t: f64,
        /// Start of the last step.
        from: f64,
        /// End of the last step.
        to: f64,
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

/// What one [`Simulation::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Start of the step.
    pub t_prev: f64,
    /// End of the step.
    pub t: f64,
    /// The step ends on an `r_s` crossing (the graph switches there).
    pub crossing: bool,
    /// The step ends on an event time (events apply there).
    pub event: bool,
    /// The step ends on a dwell instant (the graph is re-sampled there).
    pub dwell: bool,
    /// The step ends on a breakpoint of the leader's motion.
    pub breakpoint: bool,
    /// The step ends on a communication instant.
    pub comm: bool,
    /// Collisions that began at the end of the step.
    pub new_collisions: usize,
}

/// What is due at the current time and not applied yet.
#[derive(Debug, Clone, Copy, Default)]
struct Pending {
    crossing: bool,
    event: bool,
    dwell: bool,
    breakpoint: bool,
    comm: bool,
}

/// A run of a [`Model`]: the working model, the event cursor, the
/// communication state, the collisions, the integrator, the time and the
/// state (module docs).
pub struct Simulation<const D: usize> {
    model: Model<D>,
    comm: Option<Comm<D>>,
    schedule: Schedule<D>,
    integrator: Box<dyn Integrator>,
    proximity: bool,
    stop: f64,
    pending: Pending,
    records: Vec<Record>,
    collisions: Vec<Collision>,
    scratch: CollisionScratch<D>,
    /// Edges crossing `r_s` in the last step, and their roots.
    crossed: Vec<usize>,
    /// The edges that may cross soon.
    watch: CrossingWatch,
    roots: Vec<f64>,
    buf: Vec<f64>,
    /// What the integrator reported in the last step ([`Reported`]).
    reported: Vec<Reported>,
}

impl<const D: usize> std::fmt::Debug for Simulation<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("integrator", &self.integrator.name())
            .field("t", &self.integrator.t())
            .field("stop", &self.stop)
            .field("records", &self.records)
            .field("collisions", &self.collisions)
            .finish_non_exhaustive()
    }
}

impl<const D: usize> Simulation<D> {
    /// Starts a run of `model` from the state `y0 = [x; v]` at `t = 0` with
    /// `integrator` (of length `2·N·D`). Applies what is due at `t = 0`
    /// exactly as every run does: the graph sampled at `y0`, the events at
    /// `t = 0`, then the communication instants at `t = 0` (beacons of
    /// phase 0, sensing, outages). The stop time is infinite
    /// ([`Simulation::set_stop_time`]).
    ///
    /// Errors: [`SimError::Setup`] for a state of the wrong length or an
    /// invalid communication model, [`SimError::Event`] for an event at
    /// `t = 0` that cannot be applied.
    pub fn new(model: &Model<D>, integrator: Box<dyn Integrator>, y0: &[f64]) -> Result<Self, SimError> {
        let (sim, started) = Self::start(model.clone(), integrator, y0)?;
        started.map(|()| sim)
    }

    /// [`Simulation::new`] on the model itself, with the simulation as it
    /// stands when an event at `t = 0` fails (for the report of
    /// [`crate::simulate::simulate`]).
    pub(crate) fn start(
        model: Model<D>,
        integrator: Box<dyn Integrator>,
        y0: &[f64],
    ) -> Result<(Self, Result<(), SimError>), SimError> {
        let n = model.n();
        if y0.len() != 2 * n * D {
            return Err(SimError::Setup {
                message: format!("the state has {} numbers, {n} agents in {D} dimensions need {}", y0.len(), 2 * n * D),
            });
        }
        let setup = |e: crate::error::ModelError| SimError::Setup { message: e.to_string() };
        let comm = match &model.comm {
            Some(c) => Some(Comm::new(c.clone(), n).map_err(setup)?),
            None => None,
        };
        let schedule = Schedule::new(model.events.clone());
        let proximity = matches!(model.topology.mode, TopologyMode::Proximity(_));
        let mut sim = Self {
            model,
            comm,
            schedule,
            integrator,
            proximity,
            stop: f64::INFINITY,
            pending: Pending::default(),
            records: Vec::new(),
            collisions: Vec::new(),
            scratch: CollisionScratch { grid: CellGrid::<D>::new(), close: Vec::new(), colliding: Vec::new() },
            crossed: Vec::new(),
            watch: CrossingWatch::new(),
            roots: Vec::new(),
            buf: vec![0.0; y0.len()],
            reported: Vec::new(),
        };
        sim.model.resample_topology(y0);
        sim.reset(0.0, y0);
        check_collisions(&sim.model, &mut sim.scratch, 0.0, y0, &mut sim.collisions);
        // Events at t = 0 apply before the first sample.
        if sim.schedule.next_time() <= 0.0 {
            sim.buf.copy_from_slice(y0);
            if let Err(e) = sim.apply_due_events(0.0) {
                return Ok((sim, Err(e)));
            }
            sim.model.resample_topology(&sim.buf);
            let buf = std::mem::take(&mut sim.buf);
            sim.reset(0.0, &buf);
            sim.buf = buf;
        }
        // So do communication instants at t = 0 (beacons of phase 0, sensing, outages).
        if sim.comm_next_time() <= 0.0 {
            sim.apply_comm(0.0, false);
            sim.restart(0.0);
        }
        Ok((sim, Ok(())))
    }

    /// The right-hand side as it stands.
    fn dynamics(&self) -> Dynamics<'_, D> {
        Dynamics { model: &self.model, comm: self.comm.as_ref() }
    }

    fn reset(&mut self, t: f64, y: &[f64]) {
        let sys = Dynamics { model: &self.model, comm: self.comm.as_ref() };
        self.integrator.reset(&sys, t, y);
    }

    /// [`Simulation::reset`] at the integrator's own state.
    fn restart(&mut self, t: f64) {
        let sys = Dynamics { model: &self.model, comm: self.comm.as_ref() };
        self.integrator.restart(&sys, t);
    }

    fn comm_next_time(&self) -> f64 {
        self.comm.as_ref().map_or(f64::INFINITY, |c| c.next_time())
    }

    /// The communication instants due at `t`, at the state in `buf` if
    /// `from_buf` (after events), else at the integrator's.
    fn apply_comm(&mut self, t: f64, from_buf: bool) {
        if let Some(c) = &mut self.comm {
            let y = if from_buf { &self.buf } else { self.integrator.y() };
            c.apply(t, y, self.model.network());
        }
    }

    /// Applies every event due at or before `t` to the working model and
    /// the state in `buf`, scheduling the elections they call for.
    fn apply_due_events(&mut self, t: f64) -> Result<(), SimError> {
        while let Some(e) = self.schedule.pop_due(t) {
            let next =
                self.model.apply(t, &e.action, &mut self.buf, &mut self.records).map_err(|e| SimError::event(t, e))?;
            if let Some(next) = next {
                self.schedule.push(next);
            }
        }
        Ok(())
    }

    /// The stop time: steps end on it exactly, and what is due there
    /// (events, a dwell re-sampling, communication) waits until a step
    /// goes beyond it. Infinite unless set.
    pub fn stop_time(&self) -> f64 {
        self.stop
    }

    /// Sets the stop time ([`Simulation::stop_time`]); `while sim.t() <
    /// t_end { sim.step()?; }` needs it at `t_end` to end on `t_end`.
    pub fn set_stop_time(&mut self, t: f64) {
        self.stop = t;
    }

    /// Applies what is due at the current time: the graph switches of a
    /// located crossing (always), then, below the stop time, the events,
    /// the dwell re-sampling and the communication instants, in that order,
    /// and restarts the integrator if anything changed.
    fn settle(&mut self) -> Result<(), SimError> {
        let t = self.integrator.t();
        let p = self.pending;
        let below = t < self.stop;
        let (event, dwell, breakpoint, comm) =
            (p.event && below, p.dwell && below, p.breakpoint && below, p.comm && below);
        let any = p.crossing || event || dwell || breakpoint || comm;
        if !any {
            return Ok(());
        }
        if p.crossing {
            for &e in &self.crossed {
                self.model.topology.toggle(e);
            }
        }
        // What waits for the stop time to be raised stays pending.
        self.pending = Pending { crossing: false, ..if below { Pending::default() } else { p } };
        // Only events change the state: they work on a copy in `buf`, and
        // the integrator restarts from it. Otherwise (switches, a
        // re-sampling, communication) it restarts where it stands, with no
        // copy of the state.
        if event {
            self.buf.copy_from_slice(self.integrator.y());
            self.apply_due_events(t)?;
        }
        if dwell {
            let y = if event { &self.buf } else { self.integrator.y() };
            self.model.resample_topology(y);
        }
        if comm {
            self.apply_comm(t, event);
        }
        if event {
            let buf = std::mem::take(&mut self.buf);
            self.reset(t, &buf);
            self.buf = buf;
        } else {
            self.restart(t);
        }
        Ok(())
    }

    /// Takes one accepted integrator step. It ends no later than the
    /// first of the next event, dwell instant, breakpoint of the leader's
    /// motion, communication instant and the stop time, and on the
    /// earliest `r_s` crossing inside it (located on the dense output, the
    /// step redone to end there), exactly as [`Simulation::run`] steps.
    /// What was due at the end of the previous step is applied first.
    ///
    /// Errors: the integrator's failure (with the agent and quantity that
    /// failed), an event that cannot be applied, or
    /// [`SimError::AtStopTime`].
    pub fn step(&mut self) -> Result<StepReport, SimError> {
        self.settle()?;
        let t0 = self.integrator.t();
        if t0 >= self.stop {
            return Err(SimError::AtStopTime { t: t0, stop: self.stop });
        }
        let (n, model) = (self.model.n(), &self.model);
        let t_dwell = model.topology.next_dwell(t0);
        let t_event = self.schedule.next_time();
        let t_break = model.leader.next_breakpoint(t0);
        let t_comm = self.comm_next_time();
        let t_stop = t_dwell.min(t_event).min(t_break).min(t_comm).min(self.stop);
        let sys = Dynamics { model: &self.model, comm: self.comm.as_ref() };
        self.integrator.step(&sys, t_stop).map_err(|e| locate_failure(e, n, D))?;
        let crossing = match self.proximity {
            true => locate_crossing(
                &self.model,
                &*self.integrator,
                &mut self.buf,
                &mut self.watch,
                &mut self.crossed,
                &mut self.roots,
            ),
            false => None,
        };
        if let Some(t_cross) = crossing
            && t_cross < self.integrator.t()
        {
            let sys = Dynamics { model: &self.model, comm: self.comm.as_ref() };
            self.integrator.redo(&sys, t_cross).map_err(|e| locate_failure(e, n, D))?;
        }
        let t = self.integrator.t();
        let before = self.collisions.len();
        check_collisions(&self.model, &mut self.scratch, t, self.integrator.y(), &mut self.collisions);
        // What an integrator that follows the outside world saw: events now.
        self.reported.clear();
        self.integrator.take_reported(&mut self.reported);
        for r in &self.reported {
            self.schedule.push(Event { t, action: r.action() });
        }
        let proximity = self.proximity;
        self.pending = Pending {
            crossing: crossing.is_some(),
            event: t == t_event || !self.reported.is_empty(),
            dwell: proximity && t == t_dwell,
            // On a breakpoint of the leader's motion u_l jumps: restart there so
            // that the next step does not reuse the last stage of this one.
            breakpoint: t == t_break,
            comm: t == t_comm,
        };
        let p = self.pending;
        Ok(StepReport {
            t_prev: self.integrator.t_prev(),
            t,
            crossing: p.crossing,
            event: p.event,
            dwell: p.dwell,
            breakpoint: p.breakpoint,
            comm: p.comm,
            new_collisions: self.collisions.len() - before,
        })
    }

    /// Steps until `t` is reached, the last step ending on `t` exactly.
    /// This adds `t` as a stop (for the steps up to it): the run equals an
    /// uninterrupted one only when `t` is a stop anyway (an event, a
    /// communication instant, …) or the steps are on a fixed grid that `t`
    /// is on; otherwise the adaptive steps after it differ. The stop time
    /// is restored afterwards; `t` beyond it is an error
    /// ([`SimError::AtStopTime`]).
    pub fn advance_to(&mut self, t: f64) -> Result<(), SimError> {
        let saved = self.stop;
        self.stop = t.min(saved);
        let mut result = Ok(());
        while self.integrator.t() < t {
            if let Err(e) = self.step() {
                result = Err(e);
                break;
            }
        }
        self.stop = saved;
        result
    }

    /// Runs to `settings.t_end` from the current time, handing the output
    /// samples (the grid `k · output_dt` from the current time on, by dense
    /// output) and the accepted steps to `observer`: the loop of
    /// [`Simulation::step`] with the stop time at `t_end` (restored after).
    pub fn run(&mut self, settings: RunSettings, observer: &mut dyn Observer<D>) -> RunReport {
        let saved = self.stop;
        self.stop = settings.t_end;
        let outcome = self.run_loop(settings, observer);
        self.stop = saved;
        self.report(outcome)
    }

    fn run_loop(&mut self, settings: RunSettings, observer: &mut dyn Observer<D>) -> Outcome {
        let last = settings.samples() - 1;
        let t_end = settings.t_end;
        let mut k = (0..=last).find(|&k| settings.output_time(k) >= self.t()).unwrap_or(last + 1);
        if k <= last && settings.output_time(k) == self.t() {
            let sample = Sample {
                index: k,
                t: self.t(),
                y: self.integrator.y(),
                model: &self.model,
                comm: self.comm.as_ref(),
                fleet: self.integrator.fleet(),
            };
            if observer.sample(&sample).is_break() {
                return Outcome::Stopped;
            }
            k += 1;
        }
        while self.integrator.t() < t_end {
            if let Err(e) = self.step() {
                return Outcome::Failed(e);
            }
            let t = self.integrator.t();
            while k <= last && settings.output_time(k) <= t {
                let tk = settings.output_time(k);
                let y = if tk == t {
                    self.integrator.y()
                } else {
                    self.integrator.interpolate(tk, &mut self.buf);
                    &self.buf
                };
                let fleet = self.integrator.fleet();
                if observer
                    .sample(&Sample { index: k, t: tk, y, model: &self.model, comm: self.comm.as_ref(), fleet })
                    .is_break()
                {
                    return Outcome::Stopped;
                }
                k += 1;
            }
            if let Err(e) = self.settle() {
                return Outcome::Failed(e);
            }
            let info = StepInfo {
                t,
                y: self.integrator.y(),
                model: &self.model,
                comm: self.comm.as_ref(),
                fleet: self.integrator.fleet(),
                stats: self.integrator.stats(),
            };
            if observer.step(&info).is_break() {
                return Outcome::Stopped;
            }
        }
        Outcome::Completed
    }

    /// The report of the run so far, with `outcome`.
    pub fn report(&self, outcome: Outcome) -> RunReport {
        RunReport {
            outcome,
            t: self.integrator.t(),
            stats: self.integrator.stats(),
            collisions: self.collisions.clone(),
            graph_switches: self.model.topology.switches(),
            records: self.records.clone(),
        }
    }

    /// Writes the dense-output state at `t` inside the last step
    /// (`[t_prev, t]` of the last [`Simulation::step`], until the next one
    /// starts) into `out` (length `2·N·D`).
    pub fn interpolate(&self, t: f64, out: &mut [f64]) -> Result<(), SimError> {
        let (from, to) = (self.integrator.t_prev(), self.integrator.t());
        if !(from <= t && t <= to) {
            return Err(SimError::OutsideStep { t, from, to });
        }
        if t == to {
            out.copy_from_slice(self.integrator.y());
        } else {
            self.integrator.interpolate(t, out);
        }
        Ok(())
    }

    /// Current time.
    pub fn t(&self) -> f64 {
        self.integrator.t()
    }

    /// Current state `[x; v]` (before what is due now is applied: a failed
    /// agent's velocity is zeroed when the next step starts).
    pub fn y(&self) -> &[f64] {
        self.integrator.y()
    }

    /// Current positions (flat `N·D`).
    pub fn positions(&self) -> &[f64] {
        &self.integrator.y()[..self.model.n() * D]
    }

    /// Current velocities (flat `N·D`).
    pub fn velocities(&self) -> &[f64] {
        &self.integrator.y()[self.model.n() * D..]
    }

    /// The working model as it is now (events applied so far, the graph in
    /// force); the configuration it started from is unchanged.
    pub fn model(&self) -> &Model<D> {
        &self.model
    }

    /// The communication state (messages held, counts), with a communication model.
    pub fn comm(&self) -> Option<&Comm<D>> {
        self.comm.as_ref()
    }

    /// The right-hand side now (the working model and its messages).
    pub fn system(&self) -> Dynamics<'_, D> {
        self.dynamics()
    }

    /// Agent `i`'s role now.
    pub fn role(&self, i: usize) -> Role {
        self.model.structure.role(i)
    }

    /// The AA of each alliance now (`None`: an alliance that lost every member).
    pub fn active_agents(&self) -> Vec<Option<usize>> {
        let s = &self.model.structure;
        (0..s.alliances().len()).map(|a| s.is_led(a).then(|| s.alliances()[a].aa)).collect()
    }

    /// The failed agents, in the order they failed.
    pub fn failed(&self) -> &[usize] {
        self.model.structure.failed()
    }

    /// Collisions so far, in the order they began.
    pub fn collisions(&self) -> &[Collision] {
        &self.collisions
    }

    /// What the events did so far, in time order.
    pub fn records(&self) -> &[Record] {
        &self.records
    }

    /// Integrator work so far.
    pub fn stats(&self) -> Stats {
        self.integrator.stats()
    }

    /// The integrator.
    pub fn integrator(&self) -> &dyn Integrator {
        &*self.integrator
    }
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
    watch: &mut CrossingWatch,
    crossed: &mut Vec<usize>,
    roots: &mut Vec<f64>,
) -> Option<f64> {
    let topo = &model.topology;
    let nd = model.n() * D;
    let (t0, t1) = (integrator.t_prev(), integrator.t());
    // The candidates, ascending.
    let s = &model.structure;
    let aa = |i: usize| s.alliances()[s.alliance_of(i)].aa;
    watch.scan::<D>(topo, &integrator.y()[..nd], aa, crossed);
    if crossed.is_empty() {
        return None;
    }
    if let TopologyMode::Proximity(p) = topo.mode
        && p.crossings == Crossings::StepEnd
    {
        watch.will_switch(crossed.len());
        return Some(t1);
    }
    // Earliest root over the candidates; ties within the tolerance switch together.
    let tol = 4.0 * f64::EPSILON * t1.abs().max(1.0);
    roots.clear();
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
    watch.will_switch(crossed.len());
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
