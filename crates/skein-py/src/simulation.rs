//! # `Simulation`: a run you can step from Python
//!
//! The core's steppable [`skein_core::simulation::Simulation`] behind a
//! mutex: every method takes `&self`, long calls release the GIL and poll
//! Python's signal handlers ([`crate::interrupt`]), and what is handed out
//! is a copy (numpy arrays marked read-only). `run` records what `skein
//! run` writes — the trajectory rows, the metrics rows, the summary — into
//! columns that the Python side turns into tables.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use skein_core::Model;
use skein_core::metrics::{RunMetrics, Tracker};
use skein_core::simulate::{Observer, RunSettings, Sample, SimError, StepInfo};
use skein_scenario::{Built, BuiltModel};

use crate::SimulationError;
use crate::interrupt::Poll;
use crate::scenario::{Scenario, validated};
use crate::summary::{initial_lambda_min, new_tracker, summary_json};
use skein_scenario::summary::{VEHICLE_METRICS, VehicleSample};

/// One dimension's simulation and what its runs need.
struct State<const D: usize> {
    sim: skein_core::simulation::Simulation<D>,
    scenario: skein_scenario::Scenario,
    settings: RunSettings,
    /// `λ_min(La)` at the start, computed as `skein run` does.
    lambda0: Option<f64>,
}

enum Engine {
    D2(State<2>),
    D3(State<3>),
}

/// `$body` with `$s` the engine's [`State`] in its dimension.
macro_rules! with_state {
    ($engine:expr, $s:ident => $body:expr) => {
        match $engine {
            Engine::D2($s) => $body,
            Engine::D3($s) => $body,
        }
    };
}

fn sim_error(e: SimError) -> PyErr {
    SimulationError::new_err(e.to_string())
}

/// A read-only float64 array of shape `(rows, cols)` holding a copy of `data`.
fn matrix<'py>(py: Python<'py>, data: &[f64], rows: usize, cols: usize) -> PyResult<Bound<'py, PyAny>> {
    let a = PyArray1::from_slice(py, data).reshape([rows, cols])?.into_any();
    a.getattr("flags")?.setattr("writeable", false)?;
    Ok(a)
}

/// A read-only 1-D array holding `data`.
fn vector<'py, T: numpy::Element>(py: Python<'py>, data: Vec<T>) -> PyResult<Bound<'py, PyAny>> {
    let a = PyArray1::from_vec(py, data).into_any();
    a.getattr("flags")?.setattr("writeable", false)?;
    Ok(a)
}

impl<const D: usize> State<D> {
    fn new(scenario: skein_scenario::Scenario, built: Built<D>) -> Result<Self, SimError> {
        let Built { model, y0, integrator, settings } = built;
        let lambda0 = initial_lambda_min(&model, &y0);
        let sim = skein_core::simulation::Simulation::new(&model, integrator, &y0)?;
        Ok(Self { sim, scenario, settings, lambda0 })
    }

    fn n(&self) -> usize {
        self.sim.model().n()
    }

    /// `n` steps, polling signals; stops at the first error.
    fn steps(&mut self, n: u64, clock: &AtomicU64) -> PyResult<()> {
        let mut poll = Poll::new();
        for _ in 0..n {
            let stepped = self.sim.step();
            clock.store(self.sim.t().to_bits(), Ordering::Relaxed);
            stepped.map_err(sim_error)?;
            poll.check()?;
        }
        Ok(())
    }

    /// Steps until `t` (the last step ending on `t`), as the core's `advance_to`.
    fn advance_to(&mut self, t: f64, clock: &AtomicU64) -> PyResult<()> {
        let saved = self.sim.stop_time();
        self.sim.set_stop_time(t.min(saved));
        let mut poll = Poll::new();
        let mut result = Ok(());
        while self.sim.t() < t {
            let stepped = self.sim.step();
            clock.store(self.sim.t().to_bits(), Ordering::Relaxed);
            if let Err(e) = stepped.map_err(sim_error).and_then(|_| poll.check()) {
                result = Err(e);
                break;
            }
        }
        self.sim.set_stop_time(saved);
        result
    }

    /// Runs to `settings.t_end` recording what `skein run` writes.
    fn run(&mut self, settings: RunSettings, clock: &AtomicU64) -> PyResult<Recorded> {
        let model = self.sim.model();
        let fresh = self.sim.stats().steps_accepted == 0 && self.sim.t() == 0.0;
        let lambda = if fresh { self.lambda0 } else { initial_lambda_min(model, self.sim.y()) };
        let out = &self.scenario.output;
        let agents = if out.trajectory { out.trajectory_agents.unwrap_or(usize::MAX).min(model.n()) } else { 0 };
        let vehicles = self.sim.integrator().fleet().is_some();
        let mut rec = Recorder::<D>::new(&self.scenario, model, vehicles, out.trajectory, agents, settings, clock);
        let start = Instant::now();
        let report = self.sim.run(settings, &mut rec);
        let wall = start.elapsed().as_secs_f64();
        clock.store(self.sim.t().to_bits(), Ordering::Relaxed);
        if let Some(e) = rec.interrupt.take() {
            return Err(e);
        }
        let summary = summary_json(&self.scenario, &self.sim, settings, &report, &rec.run, &rec.tracker, lambda, wall);
        Ok(Recorded { trajectory: rec.trajectory, metrics: rec.metrics, summary, dim: D })
    }

    /// The run settings of `t_end` (None: the scenario's) and `record_every`
    /// (None: `sim.output_dt`), checked against the current time.
    fn settings(&self, t_end: Option<f64>, every: Option<f64>) -> PyResult<RunSettings> {
        let t_end = t_end.unwrap_or(self.settings.t_end);
        let output_dt = every.unwrap_or(self.settings.output_dt.min(t_end));
        if !(t_end.is_finite() && t_end > self.sim.t()) {
            return Err(PyValueError::new_err(format!(
                "t_end: found {t_end}, expected a finite time after the current t = {}",
                self.sim.t()
            )));
        }
        if !(output_dt.is_finite() && output_dt > 0.0 && output_dt <= t_end) {
            return Err(PyValueError::new_err(format!(
                "record_every: found {output_dt}, expected a time in (0, t_end = {t_end}]"
            )));
        }
        Ok(RunSettings { t_end, output_dt })
    }
}

/// The columns of a run: the trajectory and the metrics, in the order of
/// `skein run`'s files, and the summary as JSON.
struct Recorded {
    trajectory: Trajectory,
    metrics: Metrics,
    summary: String,
    dim: usize,
}

/// `t,id,role,x,y[,z],vx,vy[,vz]`, one row per agent (and the leader, id 0) per sample.
#[derive(Default)]
struct Trajectory {
    t: Vec<f64>,
    id: Vec<i64>,
    /// Index into [`ROLES`].
    role: Vec<u8>,
    /// Positions then velocities, `2·D` columns.
    columns: Vec<Vec<f64>>,
}

/// The role names of the trajectory, in the order of its codes.
const ROLES: [&str; 4] = ["leader", "aa", "follower", "failed"];

/// `metrics.csv`'s columns: names, values (integers kept apart).
#[derive(Default)]
struct Metrics {
    names: Vec<String>,
    /// Whether each column holds integers.
    ints: Vec<bool>,
    values: Vec<Vec<f64>>,
}

impl Metrics {
    fn new<const D: usize>(model: &Model<D>, vehicles: bool) -> Self {
        let mut m = Metrics::default();
        let mut add = |name: &str, int: bool| {
            m.names.push(name.to_string());
            m.ints.push(int);
            m.values.push(Vec::new());
        };
        for c in ["t", "J", "V_a", "V_l", "H", "max_velocity_error", "aa_position_error", "min_pair_distance"] {
            add(c, false);
        }
        if !model.obstacles.list.is_empty() {
            add("min_obstacle_clearance", false);
        }
        add("lambda_min_La", false);
        add("graph_switches", true);
        for c in ["control_effort", "sum_u2", "max_u"] {
            add(c, false);
        }
        for a in 1..=model.structure.alliances().len() {
            add(&format!("formation_error_{a}"), false);
        }
        if model.comm.is_some() {
            for c in ["messages_sent", "messages_delivered", "messages_lost"] {
                add(c, true);
            }
            for c in ["information_age_mean", "information_age_max", "no_news_max"] {
                add(c, false);
            }
        }
        if vehicles {
            let names: Vec<&str> = VEHICLE_METRICS.split(',').collect();
            add(names[0], false);
            add(names[1], false);
            add(names[2], true);
        }
        m
    }
}

/// The observer of `run`: trajectory and metrics rows as `skein run`
/// writes them, the run metrics, and the signal poll.
struct Recorder<'a, const D: usize> {
    trajectory: Trajectory,
    record_trajectory: bool,
    agents: usize,
    metrics: Metrics,
    run: RunMetrics,
    tracker: Tracker,
    obstacles: bool,
    poll: Poll,
    interrupt: Option<PyErr>,
    clock: &'a AtomicU64,
}

impl<'a, const D: usize> Recorder<'a, D> {
    fn new(
        scenario: &skein_scenario::Scenario,
        model: &Model<D>,
        // A fleet flies the run: the vehicle metrics columns too.
        vehicles: bool,
        record_trajectory: bool,
        agents: usize,
        settings: RunSettings,
        clock: &'a AtomicU64,
    ) -> Self {
        let rows = (settings.samples() as usize).saturating_mul(agents + 1).min(1 << 24);
        let mut trajectory = Trajectory { columns: vec![Vec::with_capacity(rows); 2 * D], ..Default::default() };
        trajectory.t.reserve(rows);
        trajectory.id.reserve(rows);
        trajectory.role.reserve(rows);
        Self {
            trajectory,
            record_trajectory,
            agents,
            metrics: Metrics::new(model, vehicles),
            run: RunMetrics::default(),
            tracker: new_tracker(scenario, model),
            obstacles: !model.obstacles.list.is_empty(),
            poll: Poll::new(),
            interrupt: None,
            clock,
        }
    }

    fn check(&mut self) -> ControlFlow<()> {
        match self.poll.check() {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                self.interrupt = Some(e);
                ControlFlow::Break(())
            }
        }
    }

    fn record(&mut self, s: &Sample<'_, D>) {
        let m = s.model;
        let n = m.n();
        if self.record_trajectory {
            let tr = &mut self.trajectory;
            let l = m.leader.state(s.t);
            tr.t.push(s.t);
            tr.id.push(0);
            tr.role.push(0);
            for k in 0..D {
                tr.columns[k].push(l.x[k]);
                tr.columns[D + k].push(l.v[k]);
            }
            for i in 0..self.agents {
                tr.t.push(s.t);
                tr.id.push(i as i64 + 1);
                let role = m.structure.role(i).as_str();
                tr.role.push(ROLES.iter().position(|r| *r == role).unwrap_or(3) as u8);
                for k in 0..D {
                    tr.columns[k].push(s.y[i * D + k]);
                    tr.columns[D + k].push(s.y[(n + i) * D + k]);
                }
            }
        }
        let sm = m.sample_metrics(s.t, s.y);
        self.run.add(&sm);
        let e = sm.energy;
        let mut row: Vec<f64> =
            vec![s.t, e.j, e.v_a, e.v_l, e.h, sm.max_velocity_error, sm.aa_position_error, sm.min_pair_distance];
        if self.obstacles {
            row.push(sm.min_obstacle_clearance);
        }
        let tr = &mut self.tracker;
        tr.sample(s, &sm);
        row.push(tr.lambda.map_or(f64::NAN, |e| e.value));
        row.push(m.topology.switches() as f64);
        row.extend([tr.control_effort, tr.control.sum_u2, tr.control.max_u]);
        row.extend(tr.formation.iter().copied());
        if let (Some(c), Some(track)) = (s.comm, &tr.comm) {
            let (total, last) = (c.total(), track.last);
            // Counts far below 2⁵³: exact as f64, handed out as int64.
            row.extend([total.sent as f64, total.delivered as f64, total.lost as f64]);
            row.extend([last.age_mean(), last.age_max, last.no_news_max]);
        }
        if let Some(fleet) = s.fleet {
            let v = VehicleSample::of(fleet);
            row.extend([v.max_tilt_deg, v.max_tracking_error, v.saturated as f64]);
        }
        for (column, v) in self.metrics.values.iter_mut().zip(row) {
            column.push(v);
        }
    }
}

impl<const D: usize> Observer<D> for Recorder<'_, D> {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        self.record(s);
        self.check()
    }

    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        self.tracker.step(s);
        self.clock.store(s.t.to_bits(), Ordering::Relaxed);
        self.check()
    }
}

impl Recorded {
    /// `{"trajectory": {column: array}, "roles": [...], "metrics": {column: array}, "summary": json}`.
    fn into_py(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let out = PyDict::new(py);
        let tr = PyDict::new(py);
        let axes = &["x", "y", "z"][..self.dim];
        let Trajectory { t, id, role, columns } = self.trajectory;
        tr.set_item("t", PyArray1::from_vec(py, t))?;
        tr.set_item("id", PyArray1::from_vec(py, id))?;
        tr.set_item("role", PyArray1::from_vec(py, role))?;
        let names: Vec<String> =
            axes.iter().map(|a| a.to_string()).chain(axes.iter().map(|a| format!("v{a}"))).collect();
        for (name, column) in names.iter().zip(columns) {
            tr.set_item(name, PyArray1::from_vec(py, column))?;
        }
        out.set_item("trajectory", tr)?;
        out.set_item("roles", ROLES.to_vec())?;
        let m = PyDict::new(py);
        for ((name, int), values) in self.metrics.names.iter().zip(self.metrics.ints).zip(self.metrics.values) {
            if int {
                let ints: Vec<i64> = values.iter().map(|&v| v as i64).collect();
                m.set_item(name, PyArray1::from_vec(py, ints))?;
            } else {
                m.set_item(name, PyArray1::from_vec(py, values))?;
            }
        }
        out.set_item("metrics", m)?;
        out.set_item("summary", self.summary)?;
        Ok(out)
    }
}

/// A simulation of a scenario: the core's steppable run (docs/model.md
/// §14) with the scenario's integrator, from its initial state
/// drawn with `seed` (None: the scenario's). Every method may be called
/// from any thread: the state is behind a lock, long calls release the GIL,
/// and Ctrl-C stops them after the step in progress with
/// `KeyboardInterrupt`, the simulation still usable.
#[pyclass(module = "skein_swarm")]
pub struct Simulation {
    inner: Mutex<Engine>,
    /// The time reached, readable while a step holds the lock.
    clock: AtomicU64,
    n: usize,
    dim: usize,
    seed: u64,
}

impl Simulation {
    /// The state, waiting for it with the GIL released if a step holds it.
    fn lock<'a>(&'a self, py: Python<'_>) -> MutexGuard<'a, Engine> {
        loop {
            match self.inner.try_lock() {
                Ok(g) => return g,
                Err(std::sync::TryLockError::Poisoned(p)) => return p.into_inner(),
                // A guard cannot cross threads' GIL states: wait for the lock
                // to be free without the GIL, then try again with it.
                Err(std::sync::TryLockError::WouldBlock) => py.detach(|| drop(self.inner.lock())),
            }
        }
    }
}

#[pymethods]
impl Simulation {
    #[new]
    #[pyo3(signature = (scenario, seed = None))]
    fn new(py: Python<'_>, scenario: PyRef<'_, Scenario>, seed: Option<u64>) -> PyResult<Self> {
        let (text, origin) = (scenario.text.clone(), scenario.origin.clone());
        drop(scenario);
        let (parsed, _, built) = validated(py, &text, &origin, seed)?;
        let seed = parsed.seed;
        let engine = py
            .detach(move || match built {
                BuiltModel::D2(b) => State::new(parsed, b).map(Engine::D2),
                BuiltModel::D3(b) => State::new(parsed, b).map(Engine::D3),
            })
            .map_err(sim_error)?;
        let (n, dim) = match &engine {
            Engine::D2(s) => (s.n(), 2),
            Engine::D3(s) => (s.n(), 3),
        };
        Ok(Self { inner: Mutex::new(engine), clock: AtomicU64::new(0f64.to_bits()), n, dim, seed })
    }

    /// Takes `n` accepted integrator steps (each ends on the next event,
    /// dwell instant, leader breakpoint, communication instant, `r_s`
    /// crossing or the stop time); returns the time reached.
    #[pyo3(signature = (n = 1))]
    fn step(&self, py: Python<'_>, n: u64) -> PyResult<f64> {
        py.detach(|| {
            let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            with_state!(&mut *g, s => s.steps(n, &self.clock).map(|()| s.sim.t()))
        })
    }

    /// Steps until `t`, the last step ending on `t` exactly (an extra stop:
    /// adaptive steps after it differ from a run without it).
    fn advance_to(&self, py: Python<'_>, t: f64) -> PyResult<()> {
        py.detach(|| {
            let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            with_state!(&mut *g, s => s.advance_to(t, &self.clock))
        })
    }

    /// Runs from the current time to `t_end` (None: the scenario's
    /// `sim.t_end`), recording every `record_every` (None: `sim.output_dt`)
    /// what `skein run` writes; returns a `skein_swarm.Run` (trajectory and
    /// metrics as pandas DataFrames with the columns of `trajectory.csv` and
    /// `metrics.csv`, and the summary as a dict with the keys of
    /// `summary.json`).
    #[pyo3(signature = (t_end = None, record_every = None))]
    fn run<'py>(&self, py: Python<'py>, t_end: Option<f64>, record_every: Option<f64>) -> PyResult<Bound<'py, PyAny>> {
        let rec = py.detach(|| {
            let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            with_state!(&mut *g, s => {
                let settings = s.settings(t_end, record_every)?;
                s.run(settings, &self.clock)
            })
        })?;
        let columns = rec.into_py(py)?;
        py.import("skein_swarm._run")?.getattr("Run")?.call_method1("_from_native", (columns,))
    }

    /// Current time (readable while another thread steps).
    #[getter]
    fn t(&self) -> f64 {
        f64::from_bits(self.clock.load(Ordering::Relaxed))
    }

    /// Number of agents `N`.
    #[getter]
    fn n_agents(&self) -> usize {
        self.n
    }

    /// Dimension, 2 or 3.
    #[getter]
    fn dim(&self) -> usize {
        self.dim
    }

    /// The seed of the initial state.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// Stop time: steps end on it and no step goes beyond (infinite unless set).
    #[getter]
    fn get_stop_time(&self, py: Python<'_>) -> f64 {
        with_state!(&*self.lock(py), s => s.sim.stop_time())
    }

    #[setter]
    fn set_stop_time(&self, py: Python<'_>, t: f64) {
        with_state!(&mut *self.lock(py), s => s.sim.set_stop_time(t))
    }

    /// Positions, a read-only float64 copy of shape `(N, dim)`.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g = self.lock(py);
        with_state!(&*g, s => matrix(py, s.sim.positions(), self.n, self.dim))
    }

    /// Velocities, a read-only float64 copy of shape `(N, dim)`.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g = self.lock(py);
        with_state!(&*g, s => matrix(py, s.sim.velocities(), self.n, self.dim))
    }

    /// Each agent's role now: `"aa"`, `"follower"` or `"failed"`.
    #[getter]
    fn roles(&self, py: Python<'_>) -> Vec<&'static str> {
        let g = self.lock(py);
        with_state!(&*g, s => (0..self.n).map(|i| s.sim.role(i).as_str()).collect())
    }

    /// Each agent's alliance (0-based, file order), an int64 array of length `N`.
    #[getter]
    fn alliances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g = self.lock(py);
        let a: Vec<i64> =
            with_state!(&*g, s => (0..self.n).map(|i| s.sim.model().structure.alliance_of(i) as i64).collect());
        vector(py, a)
    }

    /// The AA (0-based agent index) of each alliance now; None for an alliance with no member left.
    #[getter]
    fn active_agents(&self, py: Python<'_>) -> Vec<Option<usize>> {
        let g = self.lock(py);
        with_state!(&*g, s => s.sim.active_agents())
    }

    /// Whether each agent has not failed, a bool array of length `N`.
    #[getter]
    fn alive<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g = self.lock(py);
        let a: Vec<bool> = with_state!(&*g, s => (0..self.n).map(|i| !s.sim.model().structure.is_failed(i)).collect());
        vector(py, a)
    }

    /// The virtual leader now: `{"x": position, "v": velocity, "u": acceleration}` (arrays of length dim).
    #[getter]
    fn leader<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let g = self.lock(py);
        let (x, v, u) = with_state!(&*g, s => {
            let l = s.sim.model().leader.state(s.sim.t());
            (l.x.as_slice().to_vec(), l.v.as_slice().to_vec(), l.u.as_slice().to_vec())
        });
        let d = PyDict::new(py);
        d.set_item("x", vector(py, x)?)?;
        d.set_item("v", vector(py, v)?)?;
        d.set_item("u", vector(py, u)?)?;
        Ok(d)
    }

    /// The virtual leader of the working model at time `t` (its mission is a
    /// function of time): `{"x", "v", "u"}` as for `leader`.
    fn leader_at<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyDict>> {
        let g = self.lock(py);
        let (x, v, u) = with_state!(&*g, s => {
            let l = s.sim.model().leader.state(t);
            (l.x.as_slice().to_vec(), l.v.as_slice().to_vec(), l.u.as_slice().to_vec())
        });
        let d = PyDict::new(py);
        d.set_item("x", vector(py, x)?)?;
        d.set_item("v", vector(py, v)?)?;
        d.set_item("u", vector(py, u)?)?;
        Ok(d)
    }

    /// The energy now (docs/model.md §8): `{"J", "V_a", "V_l", "H"}`, `J = V_a + V_l + H`.
    fn energy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let g = self.lock(py);
        let e = with_state!(&*g, s => s.sim.model().energy(s.sim.t(), s.sim.y()));
        let d = PyDict::new(py);
        d.set_item("J", e.j)?;
        d.set_item("V_a", e.v_a)?;
        d.set_item("V_l", e.v_l)?;
        d.set_item("H", e.h)?;
        Ok(d)
    }

    /// The sample metrics now (the first columns of `metrics.csv`): t, J,
    /// V_a, V_l, H, max_velocity_error, aa_position_error,
    /// min_pair_distance, and min_obstacle_clearance with obstacles.
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let g = self.lock(py);
        let (m, obstacles) = with_state!(&*g, s => {
            (s.sim.model().sample_metrics(s.sim.t(), s.sim.y()), !s.sim.model().obstacles.list.is_empty())
        });
        let d = PyDict::new(py);
        d.set_item("t", m.t)?;
        d.set_item("J", m.energy.j)?;
        d.set_item("V_a", m.energy.v_a)?;
        d.set_item("V_l", m.energy.v_l)?;
        d.set_item("H", m.energy.h)?;
        d.set_item("max_velocity_error", m.max_velocity_error)?;
        d.set_item("aa_position_error", m.aa_position_error)?;
        d.set_item("min_pair_distance", m.min_pair_distance)?;
        if obstacles {
            d.set_item("min_obstacle_clearance", m.min_obstacle_clearance)?;
        }
        Ok(d)
    }

    /// Each agent's communication neighbours in the graph now (0-based
    /// indices, in the order the controller sums them): a list of N int64 arrays.
    fn neighbors<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        let g = self.lock(py);
        let lists: Vec<Vec<i64>> = with_state!(&*g, s => (0..self.n).map(|i| s.sim.model().topology.neighbors(i).map(|j| j as i64).collect()).collect());
        lists.into_iter().map(|l| vector(py, l)).collect()
    }

    /// Collisions so far: `(t, i, j, distance)` with 0-based agents.
    #[getter]
    fn collisions(&self, py: Python<'_>) -> Vec<(f64, usize, usize, f64)> {
        let g = self.lock(py);
        with_state!(&*g, s => s.sim.collisions().iter().map(|c| (c.t, c.i, c.j, c.distance)).collect())
    }

    /// Integrator work so far: `{"steps_accepted", "steps_rejected", "rhs_evaluations"}`.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let st = with_state!(&*self.lock(py), s => s.sim.stats());
        let d = PyDict::new(py);
        d.set_item("steps_accepted", st.steps_accepted)?;
        d.set_item("steps_rejected", st.steps_rejected)?;
        d.set_item("rhs_evaluations", st.rhs_evaluations)?;
        Ok(d)
    }

    /// The controls `u_i` now (the formation controller's accelerations), float64 `(N, dim)`.
    fn controls<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let g = self.lock(py);
        let u = with_state!(&*g, s => {
            let mut u = vec![0.0; self.n * self.dim];
            s.sim.model().controls_with(s.sim.comm(), s.sim.t(), s.sim.y(), &mut u);
            u
        });
        matrix(py, &u, self.n, self.dim)
    }

    fn __repr__(&self) -> String {
        format!("Simulation(n_agents={}, dim={}, seed={}, t={})", self.n, self.dim, self.seed, self.t())
    }
}

/// Runs `scenario` (text and origin) with `seed` and returns its summary as
/// JSON text, writing nothing: what `skein sweep` computes for each point.
#[pyfunction]
#[pyo3(signature = (text, origin, seed = None))]
pub fn run_summary(py: Python<'_>, text: String, origin: String, seed: Option<u64>) -> PyResult<String> {
    let (parsed, _, built) = validated(py, &text, &origin, seed)?;
    let clock = AtomicU64::new(0);
    py.detach(move || {
        fn go<const D: usize>(parsed: skein_scenario::Scenario, b: Built<D>, clock: &AtomicU64) -> PyResult<String> {
            let settings = b.settings;
            let mut s = State::new(parsed, b).map_err(sim_error)?;
            let vehicles = s.sim.integrator().fleet().is_some();
            let mut rec = Recorder::<D>::new(&s.scenario, s.sim.model(), vehicles, false, 0, settings, clock);
            let lambda = s.lambda0;
            let start = Instant::now();
            let report = s.sim.run(settings, &mut rec);
            let wall = start.elapsed().as_secs_f64();
            if let Some(e) = rec.interrupt.take() {
                return Err(e);
            }
            Ok(summary_json(&s.scenario, &s.sim, settings, &report, &rec.run, &rec.tracker, lambda, wall))
        }
        match built {
            BuiltModel::D2(b) => go::<2>(parsed, b, &clock),
            BuiltModel::D3(b) => go::<3>(parsed, b, &clock),
        }
    })
}
