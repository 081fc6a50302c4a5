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
//!   with `[comm]` the [`COMM_COLUMNS`], and with quadrotors the
//!   [`VEHICLE_METRICS`];
//! - with `[output] format = "parquet"` `trajectory.parquet` and
//!   `metrics.parquet` instead, with `"both"` both; same columns, typed
//!   (`id` and `graph_switches` integers, `role` a string, the rest `f64`),
//!   written in row groups ([`crate::table`]);
//! - with quadrotors (`[vehicle]`), `vehicles.csv` (or `.parquet`):
//!   `t,id,model,` then [`VEHICLE_COLUMNS`], one row per agent per output
//!   time;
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
use skein_core::Model;
use skein_core::integrate::Fleet;
use skein_core::metrics::{RunMetrics, Tracker};
use skein_core::simulate::{Observer, Sample, StepInfo, simulate_owned};
use skein_core::vehicle::VehicleModel;

pub use skein_scenario::summary::{
    CONVERGED_VELOCITY_ERROR, CollisionRecord, CommSummary, FailureRecord, ObstacleCollisionRecord, Summary,
    TakeoverRecord, TierCounts, VEHICLE_METRICS, VehicleSample, format_time,
};
use skein_scenario::summary::{initial_lambda_min, new_tracker, summarize};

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

/// The extra `metrics.csv` columns of a run with `[comm]`: messages so far
/// (all tiers), the mean and largest age of the information used at the
/// sample, and `max_i (t − stamp_i)` there ([`skein_core::comm`]).
pub const COMM_COLUMNS: &str =
    "messages_sent,messages_delivered,messages_lost,information_age_mean,information_age_max,no_news_max";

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
    /// `vehicles.csv`, when a fleet flies the run.
    vehicles: Option<Table>,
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
        if let (Some(w), Some(fleet)) = (&mut self.vehicles, s.fleet) {
            write_vehicle_rows(w, fleet, s.t, self.agents)?;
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
        if let Some(fleet) = s.fleet {
            let v = VehicleSample::of(fleet);
            w.float(v.max_tilt_deg)?;
            w.float(v.max_tracking_error)?;
            w.int(v.saturated as i64)?;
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

/// The [`VEHICLE_COLUMNS`] rows of one sample at `t`: one per agent of
/// the first `agents`.
pub fn write_vehicle_rows(w: &mut Table, fleet: &Fleet, t: f64, agents: usize) -> std::io::Result<()> {
    use skein_core::vehicle::quadrotor::{at, attitude, euler, tilt};
    let vehicle = &fleet.config().vehicle;
    for i in 0..agents.min(fleet.config().models.len()) {
        let s = fleet.state(i);
        let quad = fleet.config().models[i] == VehicleModel::Quadrotor;
        let q = attitude(s);
        w.float(t)?;
        w.int(i as i64 + 1)?;
        w.text(if quad { "quadrotor" } else { "point" })?;
        w.float(s[at::X + 2])?;
        w.float(s[at::V + 2])?;
        for c in q {
            w.float(c)?;
        }
        for angle in euler(&q) {
            w.float(angle.to_degrees())?;
        }
        w.float(tilt(&q).to_degrees())?;
        w.float(if quad { vehicle.thrust(s) } else { f64::NAN })?;
        for k in 0..4 {
            w.float(if quad { s[at::ROTOR + k] } else { f64::NAN })?;
        }
        let (u, a) = (fleet.command(i), fleet.acceleration(i));
        for c in u.iter().chain(&a) {
            w.float(*c)?;
        }
        w.float(fleet.tracking_error(i))?;
        w.int(i64::from(fleet.saturated(i)))?;
        w.end_row()?;
    }
    Ok(())
}

/// The columns of `vehicles.csv` after `t,id,model`: altitude and climb
/// rate, the attitude quaternion, roll, pitch, yaw and tilt (degrees), the
/// total thrust (N), the four rotor speeds (rad/s), the commanded and the
/// achieved acceleration, their distance (the tracking error) and whether
/// a rotor saturated at the last attitude tick.
pub const VEHICLE_COLUMNS: &str = "z,vz,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,tilt_deg,thrust,rotor_1,rotor_2,rotor_3,rotor_4,ax_cmd,ay_cmd,az_cmd,ax,ay,az,tracking_error,saturated";

/// `t,id,model,` then [`VEHICLE_COLUMNS`].
pub fn vehicle_columns() -> Vec<Column> {
    let mut columns = vec![Column::float("t").repeating(), Column::int("id"), Column::text("model")];
    let names: Vec<&str> = VEHICLE_COLUMNS.split(',').collect();
    columns.extend(names[..names.len() - 1].iter().map(|&c| Column::float(c)));
    columns.push(Column::int("saturated"));
    columns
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
fn metrics_columns(obstacles: bool, alliances: usize, comm: bool, vehicles: bool) -> Vec<Column> {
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
    if vehicles {
        let names: Vec<&str> = VEHICLE_METRICS.split(',').collect();
        columns.extend(names[..2].iter().map(|&c| Column::float(c)));
        columns.push(Column::int(names[2]));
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
    let Built { model, y0, integrator, settings } = built;
    fs::write(dir.join("scenario.toml"), scenario.to_toml()).context("writing scenario.toml")?;
    let out = &scenario.output;
    let obstacles = !model.obstacles.list.is_empty();
    let alliances = model.structure.alliances().len();
    let table = |stem: &str, columns| Table::create(dir, stem, columns, out.format, out.row_group_rows);
    let writer = Writer {
        trajectory: if out.trajectory { Some(table("trajectory", trajectory_columns(D))?) } else { None },
        vehicles: match integrator.fleet() {
            Some(_) if out.trajectory => Some(table("vehicles", vehicle_columns())?),
            _ => None,
        },
        agents: out.trajectory_agents.unwrap_or(usize::MAX).min(model.n()),
        metrics: table(
            "metrics",
            metrics_columns(obstacles, alliances, model.comm.is_some(), integrator.fleet().is_some()),
        )?,
        run: RunMetrics::default(),
        tracker: new_tracker(scenario, &model),
        obstacles,
        error: None,
        interrupted: false,
    };

    let lambda = initial_lambda_min(&model, &y0);
    let start = Instant::now();
    let mut observers = Tee(writer, Progress::new(settings.t_end, quiet));
    let (report, sim) = simulate_owned(model, integrator, y0, settings, &mut observers)?;
    let wall_time_s = start.elapsed().as_secs_f64();
    let Tee(writer, progress) = observers;
    progress.finish();
    let Writer { trajectory, vehicles, metrics, run, tracker, error, interrupted, .. } = writer;
    if let Some(e) = error {
        return Err(e).context("writing the trajectory and metrics");
    }
    // Completed, failed or interrupted alike: the rows so far, and the
    // Parquet footers, so that what is published is complete.
    if let Some(w) = trajectory {
        w.finish().context("writing the trajectory")?;
    }
    if let Some(w) = vehicles {
        w.finish().context("writing the vehicles")?;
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
        interrupted.then_some(SIGNALS),
        lambda,
        wall_time_s,
    )
    .context("the run wrote no sample")?;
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
    skein_scenario::summary::run_summary(scenario, built, &stop_requested, SIGNALS)?.context("the run wrote no sample")
}

/// What stops a run from outside ([`stop_on_signals`]), as its summary says.
const SIGNALS: &str = "SIGINT or SIGTERM";

/// The short human summary printed after a run: the verdict and what it
/// measured (the velocity error against [`CONVERGED_VELOCITY_ERROR`], its
/// settling time, the AA position error against its tolerance), or in
/// words why the run did not converge. `threads`: the worker threads the
/// run had, named after its wall time where given.
pub fn describe(s: &Summary, out: &Path, threads: Option<usize>) -> String {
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
        "{name}: {verdict}\n  {n} {roles}, t = {t}, {integ}: {acc} steps ({rej} rejected), {rhs} RHS evaluations, {wall:.3} s{on}\n  final max velocity error {ve:.3e}, final AA position error {ae:.3e} ({aa})\n  min pair distance {md:.4}, collisions {c}, J {j0:.4} -> {j1:.4} ({rise}){obs}\n  output: {out}",
        name = s.name,
        n = s.agents,
        t = format_time(s.t_reached),
        integ = s.integrator,
        acc = s.steps_accepted,
        rej = s.steps_rejected,
        rhs = s.rhs_evaluations,
        wall = s.wall_time_s,
        on = threads.map_or(String::new(), |n| format!(" on {n} thread{}", if n == 1 { "" } else { "s" })),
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
