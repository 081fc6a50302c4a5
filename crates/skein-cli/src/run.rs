//! # `skein run`
//!
//! Builds a scenario, runs it and writes into the output folder:
//!
//! - `trajectory.csv`: `t,id,role,x,y,vx,vy` (3-D: `t,id,role,x,y,z,vx,vy,vz`),
//!   one row per agent per output time, id 0 the virtual leader;
//! - `metrics.csv`: `t,J,V_a,V_l,H,max_velocity_error,aa_position_error,min_pair_distance`
//!   (plus `min_obstacle_clearance` when there are obstacles), then
//!   `lambda_min_La,graph_switches,control_effort,sum_u2,max_u,formation_error_1,…`
//!   (one formation error per alliance; [`skein_core::metrics::Tracker`]),
//!   and with `[comm]` the [`COMM_COLUMNS`];
//! - with `[output] format = "parquet"` `trajectory.parquet` and
//!   `metrics.parquet` instead, with `"both"` both; same columns, typed
//!   (`id` and `graph_switches` integers, `role` a string, the rest `f64`),
//!   written in row groups ([`crate::table`]);
//! - `summary.json`: the run's figures and `status` (`ok` | `failed` |
//!   `interrupted`, with a `reason` when not `ok`), the skein version, the
//!   scenario's SHA-256 and the seed;
//! - `scenario.toml`: the scenario as it ran (seed included), which
//!   `skein plot` and `skein view` read back.
//!
//! A progress bar ([`crate::progress::Progress`]) runs beside the writer
//! on stderr unless `quiet` or stderr is not a terminal.
//!
//! - `.skein-output.json`: the folder's marker ([`crate::outdir::Marker`]).
//!
//! Rows are streamed as the run goes, so memory does not grow with its
//! length. Everything is written into a staging folder beside the target
//! and published when the run ends — completed, failed (non-finite state,
//! step size below its floor: the rows before the fault are kept) or
//! interrupted (SIGINT/SIGTERM after [`stop_on_signals`]: the rows so far
//! are flushed) — by the rules of [`crate::outdir`]: nothing is ever
//! replaced but, with `force`, a folder skein wrote.
//!
//! A run is **converged** ([`Summary::converged`]) when it completed, some
//! agent is alive, the final velocity error `max_i |v_i − v_l|` is below
//! [`CONVERGED_VELOCITY_ERROR`] and no agent met another agent or an
//! obstacle: velocity consensus with the leader, safely. It says nothing
//! of positions: the AA position error and its settling time are reported
//! beside it ([`describe`]).

use std::fs;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use skein_core::Model;
use skein_core::analysis::DENSE_MAX;
use skein_core::comm::{Comm, Counts, Tier};
use skein_core::events::Record;
use skein_core::integrate::IntegrateError;
use skein_core::metrics::{CommTrack, RunMetrics, Tracker};
use skein_core::simulate::{
    Observer, Outcome, RunReport, RunSettings, Sample, SimError, Simulation, StepInfo, simulate,
};

use crate::outdir::{Marker, Placed, Staging, Target, io_failure};
use crate::progress::{Progress, Tee};
use crate::scenario::{Built, BuiltModel, Scenario};
use crate::table::{Column, Table};

/// Where and how to write a run into one folder ([`run`]; [`run_to`] takes
/// any [`Target`]).
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Replace an existing output folder that skein wrote.
    pub force: bool,
    /// No progress bar.
    pub quiet: bool,
}

/// A collision as written to `summary.json` (ids 1-based).
#[derive(Debug, Clone, Serialize)]
pub struct CollisionRecord {
    /// Time.
    pub t: f64,
    /// First agent id.
    pub i: usize,
    /// Second agent id.
    pub j: usize,
    /// Distance.
    pub distance: f64,
}

/// An agent failure as written to `summary.json` (ids 1-based).
#[derive(Debug, Clone, Serialize)]
pub struct FailureRecord {
    /// Time.
    pub t: f64,
    /// Agent id.
    pub agent: usize,
    /// Its alliance (1-based) if it was that alliance's AA.
    pub aa_of: Option<usize>,
}

/// An AA take-over as written to `summary.json` (ids 1-based).
#[derive(Debug, Clone, Serialize)]
pub struct TakeoverRecord {
    /// Time of the election.
    pub t: f64,
    /// Alliance (1-based, file order).
    pub alliance: usize,
    /// The failed AA.
    pub old_aa: usize,
    /// The new AA (null: no member survives).
    pub new_aa: Option<usize>,
    /// From the failure to the first sample from which the velocity and AA
    /// position errors stay below their tolerances (until the next failure;
    /// null: not recovered by then).
    pub recovery_time: Option<f64>,
}

/// An obstacle collision as written to `summary.json`: an agent that
/// reached an obstacle's critical ring (checked at every accepted step and
/// output sample; recorded once per contact).
#[derive(Debug, Clone, Serialize)]
pub struct ObstacleCollisionRecord {
    /// Time.
    pub t: f64,
    /// Agent id (1-based).
    pub agent: usize,
    /// The obstacle's index `k` in the scenario's `obstacles[k]` (0-based, as in key paths).
    pub obstacle: usize,
    /// Its clearance `|x − q| − r_crit ≤ 0` then.
    pub clearance: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// `ok`, `failed` or `interrupted`.
    pub status: &'static str,
    /// Why a run failed or stopped: time, agent and cause.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Scenario name.
    pub name: String,
    /// skein's version.
    pub skein_version: &'static str,
    /// SHA-256 of the scenario file's text (lowercase hex).
    pub scenario_sha256: String,
    /// Scenario seed.
    pub seed: u64,
    /// Dimension.
    pub dim: usize,
    /// Number of agents.
    pub agents: usize,
    /// Integrator name.
    pub integrator: &'static str,
    /// End time asked for.
    pub t_end: f64,
    /// Time reached.
    pub t_reached: f64,
    /// `max_i |v_i − v_l|` at the last sample.
    pub final_max_velocity_error: f64,
    /// `max_a |x_AA − (x_l + c_a)|` at the last sample.
    pub final_aa_position_error: f64,
    /// Smallest pair distance over all samples.
    pub min_pair_distance: f64,
    /// Smallest obstacle clearance over all samples (null without obstacles).
    pub min_obstacle_clearance: Option<f64>,
    /// `J` at t = 0.
    pub energy_initial: f64,
    /// `J` at the last sample.
    pub energy_final: f64,
    /// Largest `J(t_{n+1}) − J(t_n)` over the output grid, 0 if none.
    pub energy_max_increase: f64,
    /// `λ_min(L + B)` at t = 0 (null above 2000 agents).
    #[serde(rename = "lambda_min_La")]
    pub lambda_min_la: Option<f64>,
    /// `λ_m = min_t λ_min(La(t))` over every graph of the run (null above 2000 agents).
    #[serde(rename = "lambda_min_La_min")]
    pub lambda_min_la_min: Option<f64>,
    /// How many distinct graphs `λ_min(La)` was computed for.
    #[serde(rename = "lambda_min_La_evaluations")]
    pub lambda_min_la_evaluations: u64,
    /// `∫ Σ_i |u_i|² dt` (trapezoid rule on the output grid).
    pub control_effort: f64,
    /// `max_{t, i} |u_i|` over the output samples.
    pub max_u: f64,
    /// `max_{t, i} |v_i|` over the output samples.
    pub max_speed: f64,
    /// Tolerance of `velocity_settling_time` (`[analysis] settle_tolerance`).
    pub settle_tolerance: f64,
    /// First output time after which `max_i |v_i − v_l|` stays below the tolerance (null: not settled).
    pub velocity_settling_time: Option<f64>,
    /// Tolerance of `aa_position_settling_time` (`[analysis] aa_settle_tolerance`).
    pub aa_settle_tolerance: f64,
    /// First output time after which the AA position error stays below its tolerance (null: not settled).
    pub aa_position_settling_time: Option<f64>,
    /// Per alliance, `|x_AA − (x_l + c_a + p_AA)|` at the last sample (null: no AA left).
    pub final_aa_position_errors: Vec<Option<f64>>,
    /// Per alliance, the RMS formation error over its graph edges at the last
    /// sample (lattice: distance deviation from `d_a`; shape: deviation from the slots).
    pub final_formation_error: Vec<Option<f64>>,
    /// Agents that have not failed at the end.
    pub agents_alive: usize,
    /// Agent failures.
    pub failures: Vec<FailureRecord>,
    /// AA take-overs.
    pub takeovers: Vec<TakeoverRecord>,
    /// Number of collisions.
    pub collision_count: usize,
    /// Collisions (ids 1-based).
    pub collisions: Vec<CollisionRecord>,
    /// Number of obstacle collisions (agents reaching a critical ring).
    pub obstacle_collision_count: usize,
    /// Obstacle collisions, in the order they began.
    pub obstacle_collisions: Vec<ObstacleCollisionRecord>,
    /// Graph switches.
    pub graph_switches: u64,
    /// Accepted steps.
    pub steps_accepted: u64,
    /// Rejected steps.
    pub steps_rejected: u64,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: u64,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
    /// Completed, some agent alive, final velocity error below
    /// [`CONVERGED_VELOCITY_ERROR`], no collision and no obstacle collision
    /// (velocity consensus; positions are not part of it).
    pub converged: bool,
    /// Messages and information ages, with a `[comm]` section only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub comm: Option<CommSummary>,
}

/// The extra `metrics.csv` columns of a run with `[comm]`: messages so far
/// (all tiers), the mean and largest age of the information used at the
/// sample, and `max_i (t − stamp_i)` there ([`skein_core::comm`]).
pub const COMM_COLUMNS: &str =
    "messages_sent,messages_delivered,messages_lost,information_age_mean,information_age_max,no_news_max";

/// Message counts of one tier in `summary.json`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TierCounts {
    /// Copies sent (a beacon heard by k neighbours is k copies).
    pub sent: u64,
    /// Copies arrived (out-of-order ones included).
    pub delivered: u64,
    /// Copies lost.
    pub lost: u64,
    /// Copies still on their way at the end (`sent = delivered + lost + in_flight`).
    pub in_flight: u64,
    /// Copies that arrived after a newer one from the same sender and were dropped.
    pub out_of_order: u64,
}

impl From<Counts> for TierCounts {
    fn from(c: Counts) -> Self {
        Self {
            sent: c.sent,
            delivered: c.delivered,
            lost: c.lost,
            in_flight: c.in_flight,
            out_of_order: c.out_of_order,
        }
    }
}

/// The `comm` object of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct CommSummary {
    /// Copies sent, all tiers.
    pub messages_sent: u64,
    /// Copies delivered, all tiers.
    pub messages_delivered: u64,
    /// Copies lost, all tiers.
    pub messages_lost: u64,
    /// Copies in flight at the end, all tiers.
    pub messages_in_flight: u64,
    /// Per tier: `leader`, `intra`, `inter`.
    pub tiers: std::collections::BTreeMap<&'static str, TierCounts>,
    /// Mean age of the information the controllers used, over every use at every sample (null: none used).
    pub information_age_mean: Option<f64>,
    /// Largest age of the information used at a sample.
    pub information_age_max: f64,
    /// The largest time, at a sample, that an agent had no news from its AA path.
    pub max_no_news: f64,
}

impl CommSummary {
    fn of<const D: usize>(comm: &Comm<D>, track: Option<&CommTrack>) -> Self {
        let total = comm.total();
        let track = track.copied().unwrap_or_default();
        let mean = track.age_mean();
        Self {
            messages_sent: total.sent,
            messages_delivered: total.delivered,
            messages_lost: total.lost,
            messages_in_flight: total.in_flight,
            tiers: Tier::ALL.iter().map(|&t| (t.name(), comm.counts(t).into())).collect(),
            information_age_mean: mean.is_finite().then_some(mean),
            information_age_max: track.age_max,
            max_no_news: track.no_news_max,
        }
    }
}

/// Tolerance on the final velocity error for `converged` (the settling
/// tolerance drawn on the `errors` plot).
pub const CONVERGED_VELOCITY_ERROR: f64 = 1e-2;

/// Set by SIGINT/SIGTERM once [`stop_on_signals`] has run. Signals are
/// process-wide, so the flag is too.
static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// Makes SIGINT (Ctrl-C) and SIGTERM stop a run cleanly: the run ends after
/// the step in progress, its rows are flushed and `summary.json` says
/// `"status": "interrupted"`. A second signal while the first is pending
/// exits at once (status 1), leaving the temporary folder behind.
pub fn stop_on_signals() -> std::io::Result<()> {
    if STOP.get().is_some() {
        return Ok(());
    }
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // Registered first, so it sees the flag before this signal sets it.
        signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&flag))?;
        signal_hook::flag::register(sig, Arc::clone(&flag))?;
    }
    let _ = STOP.set(flag);
    Ok(())
}

pub(crate) fn stop_requested() -> bool {
    STOP.get().is_some_and(|f| f.load(Ordering::Relaxed))
}

/// Streams trajectory and metrics rows, folds the run metrics.
struct Writer {
    trajectory: Option<Table>,
    /// Agents written to the trajectory (the first ones).
    agents: usize,
    metrics: Table,
    run: RunMetrics,
    tracker: Tracker,
    obstacles: bool,
    error: Option<std::io::Error>,
    interrupted: bool,
}

impl Writer {
    fn check_stop(&mut self) -> ControlFlow<()> {
        if stop_requested() {
            self.interrupted = true;
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

impl Writer {
    fn write_sample<const D: usize>(&mut self, s: &Sample<'_, D>) -> std::io::Result<()> {
        let m = s.model;
        if let Some(w) = &mut self.trajectory {
            write_trajectory_rows(w, m, s.t, s.y, self.agents)?;
        }
        let sm = m.sample_metrics(s.t, s.y);
        self.run.add(&sm);
        let e = sm.energy;
        let w = &mut self.metrics;
        for v in [s.t, e.j, e.v_a, e.v_l, e.h, sm.max_velocity_error, sm.aa_position_error, sm.min_pair_distance] {
            w.float(v)?;
        }
        if self.obstacles {
            w.float(sm.min_obstacle_clearance)?;
        }
        let tr = &mut self.tracker;
        tr.sample(s, &sm);
        w.float(tr.lambda.map_or(f64::NAN, |e| e.value))?;
        // A count of switches, far below 2⁶³.
        w.int(m.topology.switches() as i64)?;
        for v in [tr.control_effort, tr.control.sum_u2, tr.control.max_u] {
            w.float(v)?;
        }
        for e in &tr.formation {
            w.float(*e)?;
        }
        if let (Some(c), Some(track)) = (s.comm, &tr.comm) {
            let (total, last) = (c.total(), track.last);
            // Message counts, far below 2⁶³.
            for count in [total.sent, total.delivered, total.lost] {
                w.int(count as i64)?;
            }
            for v in [last.age_mean(), last.age_max, last.no_news_max] {
                w.float(v)?;
            }
        }
        w.end_row()
    }
}

impl<const D: usize> Observer<D> for Writer {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        match self.write_sample(s) {
            Ok(()) => self.check_stop(),
            Err(e) => {
                self.error = Some(e);
                ControlFlow::Break(())
            }
        }
    }

    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        self.tracker.step(s);
        self.check_stop()
    }
}

/// A time as printed in messages: at most 9 decimals, trailing zeros
/// dropped (`3.67`, not `3.6699999999999964`).
pub fn format_time(t: f64) -> String {
    let s = format!("{t:.9}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Magnitude above which a state is out of the range the model can compute
/// with: squared distances overflow `f64` (largest ≈ 1.8e308) beyond ≈ 1.3e154.
const REPRESENTABLE: f64 = 1e150;

/// The `reason` of a failed run: time, agent and cause. `largest` is the
/// largest magnitude seen (leader position and velocity at the failure,
/// agent speeds at the samples): beyond [`REPRESENTABLE`] the cause is said
/// to be the state leaving the representable range, whatever the
/// integrator noticed first.
fn failure_reason(e: &SimError, largest: f64) -> String {
    let (agent, quantity, source) = match e {
        SimError::Integrator { agent, quantity, source, .. } => (agent, quantity, source),
        _ => return e.to_string(),
    };
    let t = match source {
        IntegrateError::NonFinite { t, .. } | IntegrateError::StepTooSmall { t, .. } => format_time(*t),
    };
    if largest.is_nan() || largest > REPRESENTABLE {
        return format!(
            "at t = {t}: the state left the range a 64-bit float can represent (a position or velocity of magnitude {largest:.3e}; squared distances overflow beyond about 1.3e154): check the scenario's magnitudes (leader velocity, positions, gains)"
        );
    }
    match source {
        IntegrateError::NonFinite { index, .. } => format!(
            "at t = {t}: the {quantity} of agent {agent} became non-finite (NaN or infinite) in the step that starts there (state component {index}): the state diverged, or the gains are too large for this step size"
        ),
        IntegrateError::StepTooSmall { h, h_min, .. } => format!(
            "at t = {t}: the step size {h:e} fell below its floor {h_min:e} (the problem is stiff or singular there; no single agent is to blame)"
        ),
    }
}

/// The trajectory rows of one sample at `t`, state `y`: the leader's, then
/// those of the first `agents` agents with their roles in `model`.
pub fn write_trajectory_rows<const D: usize>(
    w: &mut Table,
    model: &Model<D>,
    t: f64,
    y: &[f64],
    agents: usize,
) -> std::io::Result<()> {
    let n = model.n();
    let l = model.leader.state(t);
    w.float(t)?;
    w.int(0)?;
    w.text("leader")?;
    for k in 0..D {
        w.float(l.x[k])?;
    }
    for k in 0..D {
        w.float(l.v[k])?;
    }
    w.end_row()?;
    for i in 0..agents {
        w.float(t)?;
        w.int(i as i64 + 1)?;
        w.text(model.structure.role(i).as_str())?;
        for k in 0..D {
            w.float(y[i * D + k])?;
        }
        for k in 0..D {
            w.float(y[(n + i) * D + k])?;
        }
        w.end_row()?;
    }
    Ok(())
}

/// `t,id,role,x,y,vx,vy` (3-D: `t,id,role,x,y,z,vx,vy,vz`).
pub fn trajectory_columns(dim: usize) -> Vec<Column> {
    let axes = &["x", "y", "z"][..dim];
    let mut columns = vec![Column::float("t").repeating(), Column::int("id"), Column::text("role")];
    columns.extend(axes.iter().map(|a| Column::float(*a)));
    columns.extend(axes.iter().map(|a| Column::float(format!("v{a}"))));
    columns
}

/// `t,J,…,min_pair_distance[,min_obstacle_clearance],lambda_min_La,graph_switches,…,formation_error_A`.
fn metrics_columns(obstacles: bool, alliances: usize, comm: bool) -> Vec<Column> {
    let mut columns: Vec<Column> =
        ["t", "J", "V_a", "V_l", "H", "max_velocity_error", "aa_position_error", "min_pair_distance"]
            .into_iter()
            .map(Column::float)
            .collect();
    if obstacles {
        columns.push(Column::float("min_obstacle_clearance"));
    }
    // Constant between graph changes.
    columns.push(Column::float("lambda_min_La").repeating());
    columns.push(Column::int("graph_switches"));
    columns.extend(["control_effort", "sum_u2", "max_u"].into_iter().map(Column::float));
    columns.extend((1..=alliances).map(|a| Column::float(format!("formation_error_{a}"))));
    if comm {
        let names: Vec<&str> = COMM_COLUMNS.split(',').collect();
        columns.extend(names[..3].iter().map(|&c| Column::int(c)));
        columns.extend(names[3..].iter().map(|&c| Column::float(c)));
    }
    columns
}

/// Runs `scenario` and writes its output folder `opts.out`; returns the
/// summary. A folder that appeared at `opts.out` during the run is an error
/// (the result is then kept beside it, under the name the error gives).
pub fn run(scenario: &Scenario, opts: &RunOptions) -> Result<Summary> {
    let target = Target::Exact { path: opts.out.clone(), force: opts.force };
    match run_to(scenario, scenario.build_model()?, &target, opts.quiet)? {
        (summary, Placed::At(_)) => Ok(summary),
        (_, Placed::Kept { wanted, kept, why }) => Err(io_failure(
            anyhow::anyhow!(
                "{} was taken during the run by {why}; the result is in {}",
                wanted.display(),
                kept.display()
            ),
            "publishing the run",
        )),
    }
}

/// Runs `scenario` from the model that validation built into `target`
/// ([`crate::outdir`]): the summary and where the result was placed. Errors
/// before the run (the target may not be written) write nothing; an error
/// writing the output removes the staging folder and carries
/// [`crate::outdir::IoFailure`].
pub fn run_to(scenario: &Scenario, built: BuiltModel, target: &Target, quiet: bool) -> Result<(Summary, Placed)> {
    match built {
        BuiltModel::D2(b) => run_dim::<2>(scenario, b, target, quiet),
        BuiltModel::D3(b) => run_dim::<3>(scenario, b, target, quiet),
    }
}

fn run_dim<const D: usize>(
    scenario: &Scenario,
    built: Built<D>,
    target: &Target,
    quiet: bool,
) -> Result<(Summary, Placed)> {
    let staging = Staging::begin(target, &Marker::now("run", &scenario.name, &scenario.sha256))?;
    match run_into::<D>(scenario, built, staging.dir(), quiet) {
        Ok(summary) => Ok((summary, staging.publish()?)),
        Err(e) => {
            let what = format!("writing the run's output in {}", staging.dir().display());
            staging.discard();
            Err(io_failure(e, what))
        }
    }
}

fn run_into<const D: usize>(scenario: &Scenario, built: Built<D>, dir: &Path, quiet: bool) -> Result<Summary> {
    let Built { mut model, y0, integrator, settings } = built;
    fs::write(dir.join("scenario.toml"), scenario.to_toml()).context("writing scenario.toml")?;
    let out = &scenario.output;
    let obstacles = !model.obstacles.list.is_empty();
    let alliances = model.structure.alliances().len();
    let table = |stem: &str, columns| Table::create(dir, stem, columns, out.format, out.row_group_rows);
    let writer = Writer {
        trajectory: if out.trajectory { Some(table("trajectory", trajectory_columns(D))?) } else { None },
        agents: out.trajectory_agents.unwrap_or(usize::MAX).min(model.n()),
        metrics: table("metrics", metrics_columns(obstacles, alliances, model.comm.is_some()))?,
        run: RunMetrics::default(),
        tracker: new_tracker(scenario, &model),
        obstacles,
        error: None,
        interrupted: false,
    };

    let lambda = initial_lambda_min(&mut model, &y0);
    let start = Instant::now();
    let mut observers = Tee(writer, Progress::new(settings.t_end, quiet));
    let (report, sim) = simulate(&model, integrator, &y0, settings, &mut observers)?;
    let wall_time_s = start.elapsed().as_secs_f64();
    let Tee(writer, progress) = observers;
    progress.finish();
    let Writer { trajectory, metrics, run, tracker, error, interrupted, .. } = writer;
    if let Some(e) = error {
        return Err(e).context("writing the trajectory and metrics");
    }
    // Completed, failed or interrupted alike: the rows so far, and the
    // Parquet footers, so that what is published is complete.
    if let Some(w) = trajectory {
        w.finish().context("writing the trajectory")?;
    }
    metrics.finish().context("writing the metrics")?;

    let summary = summarize(
        scenario,
        &sim,
        sim.integrator().name(),
        settings,
        &report,
        &run,
        &tracker,
        interrupted,
        lambda,
        wall_time_s,
    );
    let json = serde_json::to_string_pretty(&summary)?;
    fs::write(dir.join("summary.json"), json + "\n").context("writing summary.json")?;
    Ok(summary)
}

/// Runs `scenario` and returns its summary, writing nothing: the same
/// computation as [`run`] (same model, integrator and metrics, so the same
/// summary to the bit but for `wall_time_s`) without the trajectory,
/// `metrics.csv` or progress bar. `skein sweep` runs each of its points so.
pub fn run_summary(scenario: &Scenario) -> Result<Summary> {
    run_summary_built(scenario, scenario.build_model()?)
}

/// [`run_summary`] from the model that validation built.
pub fn run_summary_built(scenario: &Scenario, built: BuiltModel) -> Result<Summary> {
    match built {
        BuiltModel::D2(b) => run_summary_dim::<2>(scenario, b),
        BuiltModel::D3(b) => run_summary_dim::<3>(scenario, b),
    }
}

fn run_summary_dim<const D: usize>(scenario: &Scenario, built: Built<D>) -> Result<Summary> {
    let Built { mut model, y0, integrator, settings } = built;
    let mut fold = Fold { run: RunMetrics::default(), tracker: new_tracker(scenario, &model), interrupted: false };
    let lambda = initial_lambda_min(&mut model, &y0);
    let start = Instant::now();
    let (report, sim) = simulate(&model, integrator, &y0, settings, &mut fold)?;
    let wall_time_s = start.elapsed().as_secs_f64();
    let Fold { run, tracker, interrupted } = fold;
    Ok(summarize(
        scenario,
        &sim,
        sim.integrator().name(),
        settings,
        &report,
        &run,
        &tracker,
        interrupted,
        lambda,
        wall_time_s,
    ))
}

/// The observer of [`run_summary`]: the run metrics of [`Writer`], nothing written.
struct Fold {
    run: RunMetrics,
    tracker: Tracker,
    interrupted: bool,
}

impl Fold {
    fn check_stop(&mut self) -> ControlFlow<()> {
        self.interrupted = stop_requested();
        if self.interrupted { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
    }
}

impl<const D: usize> Observer<D> for Fold {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        let sm = s.model.sample_metrics(s.t, s.y);
        self.run.add(&sm);
        self.tracker.sample(s, &sm);
        self.check_stop()
    }

    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        self.tracker.step(s);
        self.check_stop()
    }
}

/// The run-metrics tracker of a scenario's model.
fn new_tracker<const D: usize>(scenario: &Scenario, model: &Model<D>) -> Tracker {
    Tracker::new(
        model.n(),
        D,
        model.structure.alliances().len(),
        scenario.analysis.settle_tolerance,
        scenario.analysis.aa_settle_tolerance,
    )
}

/// The summary of a finished simulation: `run` and `tracker` folded over
/// its samples and steps, `lambda` the initial `λ_min(La)`.
fn summarize<const D: usize>(
    scenario: &Scenario,
    sim: &Simulation<D>,
    integrator: &'static str,
    settings: RunSettings,
    report: &RunReport,
    run: &RunMetrics,
    tracker: &Tracker,
    interrupted: bool,
    lambda: Option<f64>,
    wall_time_s: f64,
) -> Summary {
    let model = sim.model();
    let last = run.last.expect("the initial sample is always written");
    let t = format_time(report.t);
    let (status, reason) = match &report.outcome {
        Outcome::Completed => ("ok", None),
        Outcome::Stopped if interrupted => {
            ("interrupted", Some(format!("interrupted by SIGINT or SIGTERM at t = {t}")))
        }
        Outcome::Stopped => ("interrupted", Some(format!("stopped by an observer at t = {t}"))),
        Outcome::Failed(e) => {
            let leader = model.leader.state(report.t);
            let largest = [leader.x.amax(), leader.v.amax(), tracker.max_speed]
                .into_iter()
                .fold(0.0, |m: f64, x| if x.is_nan() || m.is_nan() { f64::NAN } else { m.max(x) });
            ("failed", Some(failure_reason(e, largest)))
        }
    };
    let collisions: Vec<CollisionRecord> = report
        .collisions
        .iter()
        .map(|c| CollisionRecord { t: c.t, i: c.i + 1, j: c.j + 1, distance: c.distance })
        .collect();
    let failures: Vec<FailureRecord> = report
        .records
        .iter()
        .filter_map(|r| match *r {
            Record::Failure { t, agent, aa_of } => {
                Some(FailureRecord { t, agent: agent + 1, aa_of: aa_of.map(|a| a + 1) })
            }
            _ => None,
        })
        .collect();
    let takeovers: Vec<TakeoverRecord> = report
        .records
        .iter()
        .filter_map(|r| match *r {
            Record::Takeover { t, alliance, old, new } => {
                let failed_at = failures.iter().rev().find(|f| f.agent == old + 1).map_or(t, |f| f.t);
                Some(TakeoverRecord {
                    t,
                    alliance: alliance + 1,
                    old_aa: old + 1,
                    new_aa: new.map(|i| i + 1),
                    recovery_time: tracker.recovery_time(failed_at),
                })
            }
            _ => None,
        })
        .collect();
    let obstacle_collisions: Vec<ObstacleCollisionRecord> = tracker
        .obstacle_contacts
        .contacts
        .iter()
        .map(|c| ObstacleCollisionRecord { t: c.t, agent: c.agent + 1, obstacle: c.obstacle, clearance: c.clearance })
        .collect();
    Summary {
        status,
        reason,
        name: scenario.name.clone(),
        skein_version: env!("CARGO_PKG_VERSION"),
        scenario_sha256: scenario.sha256.clone(),
        seed: scenario.seed,
        dim: D,
        agents: model.n(),
        integrator,
        t_end: settings.t_end,
        t_reached: report.t,
        final_max_velocity_error: last.max_velocity_error,
        final_aa_position_error: last.aa_position_error,
        min_pair_distance: run.min_pair_distance,
        min_obstacle_clearance: (!model.obstacles.list.is_empty()).then_some(run.min_obstacle_clearance),
        energy_initial: run.energy_initial,
        energy_final: run.energy_final,
        energy_max_increase: run.energy_max_increase,
        lambda_min_la: lambda,
        lambda_min_la_min: tracker.lambda_m.is_finite().then_some(tracker.lambda_m),
        lambda_min_la_evaluations: tracker.lambda_evaluations,
        control_effort: tracker.control_effort,
        max_u: tracker.max_u,
        max_speed: tracker.max_speed,
        settle_tolerance: tracker.velocity.tolerance,
        velocity_settling_time: tracker.velocity.time(),
        aa_settle_tolerance: tracker.aa_position.tolerance,
        aa_position_settling_time: tracker.aa_position.time(),
        final_aa_position_errors: tracker.aa_errors.iter().map(|e| e.is_finite().then_some(*e)).collect(),
        final_formation_error: tracker.formation.iter().map(|e| e.is_finite().then_some(*e)).collect(),
        agents_alive: model.structure.alive(),
        failures,
        takeovers,
        collision_count: collisions.len(),
        converged: status == "ok"
            && model.structure.alive() > 0
            && last.max_velocity_error < CONVERGED_VELOCITY_ERROR
            && collisions.is_empty()
            && obstacle_collisions.is_empty(),
        collisions,
        obstacle_collision_count: obstacle_collisions.len(),
        obstacle_collisions,
        graph_switches: report.graph_switches,
        steps_accepted: report.stats.steps_accepted,
        steps_rejected: report.stats.steps_rejected,
        rhs_evaluations: report.stats.rhs_evaluations,
        wall_time_s,
        comm: sim.comm().map(|c| CommSummary::of(c, tracker.comm.as_ref())),
    }
}

/// `λ_min(La)` at t = 0 on the graph the run starts with (null above
/// 2000 agents: `skein analyze` computes it for large swarms).
fn initial_lambda_min<const D: usize>(model: &mut Model<D>, y0: &[f64]) -> Option<f64> {
    if model.n() > DENSE_MAX {
        return None;
    }
    let mut probe = model.clone();
    probe.resample_topology(y0);
    Some(probe.lambda_min_la(DENSE_MAX).value).filter(|v| v.is_finite())
}

/// The short human summary printed after a run: the verdict and what it
/// measured (the velocity error against [`CONVERGED_VELOCITY_ERROR`], its
/// settling time, the AA position error against its tolerance), or in
/// words why the run did not converge.
pub fn describe(s: &Summary, out: &Path) -> String {
    let verdict = if s.status != "ok" {
        format!("{}: {}", s.status.to_uppercase(), s.reason.as_deref().unwrap_or(""))
    } else if s.converged {
        format!(
            "converged (velocity consensus: final max velocity error {:.3e} < {CONVERGED_VELOCITY_ERROR:e}{}; no collision)",
            s.final_max_velocity_error,
            s.velocity_settling_time.map_or(String::new(), |t| format!(
                ", below {:e} from t = {}",
                s.settle_tolerance,
                format_time(t)
            )),
        )
    } else {
        format!("not converged: {}", not_converged_because(s))
    };
    let aa = match s.aa_position_settling_time {
        Some(t) => format!("settled below {:e} from t = {}", s.aa_settle_tolerance, format_time(t)),
        None => format!("not settled below its tolerance {:e}", s.aa_settle_tolerance),
    };
    let rise = if s.energy_max_increase > 0.0 {
        format!("largest rise {:.2e}", s.energy_max_increase)
    } else {
        "never rose".to_string()
    };
    let roles = if s.agents == 1 { "agent" } else { "agents" };
    format!(
        "{name}: {verdict}\n  {n} {roles}, t = {t}, {integ}: {acc} steps ({rej} rejected), {rhs} RHS evaluations, {wall:.3} s\n  final max velocity error {ve:.3e}, final AA position error {ae:.3e} ({aa})\n  min pair distance {md:.4}, collisions {c}, J {j0:.4} -> {j1:.4} ({rise}){obs}\n  output: {out}",
        name = s.name,
        n = s.agents,
        t = format_time(s.t_reached),
        integ = s.integrator,
        acc = s.steps_accepted,
        rej = s.steps_rejected,
        rhs = s.rhs_evaluations,
        wall = s.wall_time_s,
        ve = s.final_max_velocity_error,
        ae = s.final_aa_position_error,
        md = s.min_pair_distance,
        c = s.collision_count,
        j0 = s.energy_initial,
        j1 = s.energy_final,
        obs = match s.min_obstacle_clearance {
            Some(c) => format!("\n  min obstacle clearance {c:.4}, obstacle collisions {}", s.obstacle_collision_count),
            None => String::new(),
        },
        out = out.display(),
    ) + &describe_comm(s)
}

/// Why a completed run is not [`Summary::converged`], in words.
fn not_converged_because(s: &Summary) -> String {
    let mut why = Vec::new();
    if s.agents_alive == 0 {
        let last = s.failures.iter().map(|f| f.t).fold(f64::NAN, f64::max);
        why.push(format!("every agent failed (the last at t = {})", format_time(last)));
    } else if s.final_max_velocity_error.is_nan() || s.final_max_velocity_error >= CONVERGED_VELOCITY_ERROR {
        let settle = if s.velocity_settling_time.is_none() {
            format!("; it never stayed below {:e} in the {} s run", s.settle_tolerance, format_time(s.t_end))
        } else {
            String::new()
        };
        why.push(format!(
            "the final max velocity error {:.3e} is above {CONVERGED_VELOCITY_ERROR:e}{settle}: the agents have not yet matched the leader's velocity (a longer t_end may let them)",
            s.final_max_velocity_error
        ));
    }
    if s.collision_count > 0 {
        let first = s.collisions.first().map_or(String::new(), |c| format!(", the first at t = {}", format_time(c.t)));
        why.push(format!("{} collision{}{first}", s.collision_count, if s.collision_count == 1 { "" } else { "s" }));
    }
    if s.obstacle_collision_count > 0 {
        why.push(format!(
            "{} obstacle collision{}",
            s.obstacle_collision_count,
            if s.obstacle_collision_count == 1 { "" } else { "s" }
        ));
    }
    why.join("; ")
}

/// The radio line of [`describe`] (empty without `[comm]`).
fn describe_comm(s: &Summary) -> String {
    let Some(c) = &s.comm else { return String::new() };
    let age = c.information_age_mean.map_or("-".to_string(), |a| format!("{a:.3}"));
    format!(
        "\n  radio: {} messages sent, {} lost, {} in flight; information used {age} s old on average, {:.3} s at most; longest without news {:.3} s",
        c.messages_sent, c.messages_lost, c.messages_in_flight, c.information_age_max, c.max_no_news
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failure_reasons_give_time_agent_and_cause() {
        let nan = SimError::Integrator {
            t: 0.31,
            agent: 2,
            quantity: "velocity",
            source: IntegrateError::NonFinite { t: 0.31, index: 10 },
        };
        let r = failure_reason(&nan, 10.0);
        assert!(r.starts_with("at t = 0.31: the velocity of agent 2 became non-finite"), "{r}");
        assert!(r.contains("state component 10"), "{r}");
        let small = SimError::Integrator {
            t: 1.5,
            agent: 0,
            quantity: "state",
            source: IntegrateError::StepTooSmall { t: 1.5, h: 1e-16, h_min: 2e-15 },
        };
        let r = failure_reason(&small, 10.0);
        assert!(r.starts_with("at t = 1.5: the step size 1e-16 fell below its floor 2e-15"), "{r}");
        let r = failure_reason(&small, 1e300);
        assert!(r.starts_with("at t = 1.5: the state left the range"), "{r}");
        assert!(r.contains("1.000e300"), "{r}");
    }

    #[test]
    fn times_print_at_the_output_precision() {
        assert_eq!(format_time(3.6699999999999964), "3.67");
        assert_eq!(format_time(50.0), "50");
        assert_eq!(format_time(0.0), "0");
        assert_eq!(format_time(1.25e-3), "0.00125");
    }
}
