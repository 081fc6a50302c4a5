//! # The summary of a run
//!
//! What `summary.json` holds, computed in one place for every front end
//! (`skein run`, the Python package, the distributed launcher) from the
//! run metrics folded over a simulation's samples and steps
//! ([`skein_core::metrics::RunMetrics`], [`skein_core::metrics::Tracker`]):
//! status and reason, the errors at the end, the energy, `λ_min(La)`,
//! settling times, failures, take-overs, collisions and message counts.
//!
//! A run is **converged** ([`Summary::converged`]) when it completed, some
//! agent is alive, the final velocity error `max_i |v_i − v_l|` is below
//! [`CONVERGED_VELOCITY_ERROR`] and no agent met another agent or an
//! obstacle: velocity consensus with the leader, safely.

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
use std::ops::ControlFlow;

use crate::Scenario;
use crate::scenario::{Built, BuiltModel};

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
    /// Distributed runs with authenticated messages: the received messages
    /// every node dropped, summed over the nodes, by reason
    /// (docs/security.md); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropped: Option<std::collections::BTreeMap<String, u64>>,
    /// What the vehicles did, when quadrotors fly the run (`[vehicle]`); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicles: Option<VehicleSummary>,
}

/// The vehicles of a run flown by quadrotors, in `summary.json`
/// (docs/vehicles.md).
#[derive(Debug, Clone, Serialize)]
pub struct VehicleSummary {
    /// Agents flown as quadrotors.
    pub quadrotors: usize,
    /// Rate of the formation controller (Hz).
    pub formation_rate: f64,
    /// Rate of the attitude loop (Hz).
    pub attitude_rate: f64,
    /// Largest tilt of any vehicle at the end of any step (degrees).
    pub max_tilt_deg: f64,
    /// Time during which some rotor of some vehicle was saturated (s).
    pub saturated_time_s: f64,
    /// Largest `|u_i − v̇_i|` between the formation's command and the
    /// achieved acceleration at the end of any step (m/s²).
    pub max_acceleration_gap: f64,
}

/// The swarm's vehicles at one sample: the [`VEHICLE_METRICS`] columns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSample {
    /// Largest tilt of a quadrotor (degrees).
    pub max_tilt_deg: f64,
    /// Largest `|u_i − v̇_i|` (m/s²).
    pub max_tracking_error: f64,
    /// Quadrotors whose last rotor command saturated.
    pub saturated: usize,
}

impl VehicleSample {
    /// The figures of `fleet` now.
    pub fn of(fleet: &skein_core::integrate::Fleet) -> Self {
        use skein_core::vehicle::quadrotor::{attitude, tilt};
        let mut out = Self { max_tilt_deg: 0.0, max_tracking_error: 0.0, saturated: 0 };
        for (i, m) in fleet.config().models.iter().enumerate() {
            if *m != skein_core::vehicle::VehicleModel::Quadrotor {
                continue;
            }
            out.max_tilt_deg = out.max_tilt_deg.max(tilt(&attitude(fleet.state(i))).to_degrees());
            out.max_tracking_error = out.max_tracking_error.max(fleet.tracking_error(i));
            out.saturated += usize::from(fleet.saturated(i));
        }
        out
    }
}

/// The extra `metrics.csv` columns of a run flown by quadrotors
/// ([`VehicleSample`]), as `skein run` writes them and Python returns them.
pub const VEHICLE_METRICS: &str = "max_tilt_deg,max_tracking_error,saturated_vehicles";

impl VehicleSummary {
    /// The figures of `fleet` so far.
    pub fn of(fleet: &skein_core::integrate::Fleet) -> Self {
        let c = fleet.config();
        let t = fleet.telemetry();
        Self {
            quadrotors: c.models.iter().filter(|m| **m == skein_core::vehicle::VehicleModel::Quadrotor).count(),
            formation_rate: c.formation_rate,
            attitude_rate: c.attitude_rate,
            max_tilt_deg: t.max_tilt.to_degrees(),
            saturated_time_s: t.saturated_time,
            max_acceleration_gap: t.max_acceleration_gap,
        }
    }
}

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
    /// The message counts of `comm` and the information ages of `track`.
    pub fn of<const D: usize>(comm: &Comm<D>, track: Option<&CommTrack>) -> Self {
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

/// A time as printed in messages: at most 9 decimals, trailing zeros
/// dropped (`3.67`, not `3.6699999999999964`).
pub fn format_time(t: f64) -> String {
    let s = format!("{t:.9}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Magnitude above which a state is out of the range the model can compute
/// with: squared distances overflow `f64` (largest ≈ 1.8e308) beyond ≈ 1.3e154.
pub const REPRESENTABLE: f64 = 1e150;

/// The `reason` of a failed run: time, agent and cause. `largest` is the
/// largest magnitude seen (leader position and velocity at the failure,
/// agent speeds at the samples): beyond [`REPRESENTABLE`] the cause is said
/// to be the state leaving the representable range, whatever the
/// integrator noticed first.
pub fn failure_reason(e: &SimError, largest: f64) -> String {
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

/// The run-metrics tracker of a scenario's model.
pub fn new_tracker<const D: usize>(scenario: &Scenario, model: &Model<D>) -> Tracker {
    Tracker::new(
        model.n(),
        D,
        model.structure.alliances().len(),
        scenario.analysis.settle_tolerance,
        scenario.analysis.aa_settle_tolerance,
    )
}

/// The summary of a finished simulation: `run` and `tracker` folded over
/// its samples and steps, `lambda` the initial `λ_min(La)`,
/// `interrupted_by` what stopped it if it was stopped (`SIGINT or
/// SIGTERM`, `KeyboardInterrupt`). `None` before its first sample.
pub fn summarize<const D: usize>(
    scenario: &Scenario,
    sim: &Simulation<D>,
    integrator: &'static str,
    settings: RunSettings,
    report: &RunReport,
    run: &RunMetrics,
    tracker: &Tracker,
    interrupted_by: Option<&str>,
    lambda: Option<f64>,
    wall_time_s: f64,
) -> Option<Summary> {
    let model = sim.model();
    let last = run.last?;
    let t = format_time(report.t);
    let (status, reason) = match &report.outcome {
        Outcome::Completed => ("ok", None),
        Outcome::Stopped => match interrupted_by {
            Some(by) => ("interrupted", Some(format!("interrupted by {by} at t = {t}"))),
            None => ("interrupted", Some(format!("stopped by an observer at t = {t}"))),
        },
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
    Some(Summary {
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
        dropped: None,
        vehicles: sim.integrator().fleet().map(VehicleSummary::of),
    })
}

/// `λ_min(La)` at t = 0 on the graph the run starts with (null above
/// 2000 agents: `skein analyze` computes it for large swarms).
pub fn initial_lambda_min<const D: usize>(model: &Model<D>, y0: &[f64]) -> Option<f64> {
    if model.n() > DENSE_MAX {
        return None;
    }
    let mut probe = model.clone();
    probe.resample_topology(y0);
    Some(probe.lambda_min_la(DENSE_MAX).value).filter(|v| v.is_finite())
}

/// Runs the model that `scenario` built and returns its [`Summary`],
/// writing nothing: the same model, integrator and metrics as `skein run`,
/// so the same summary to the bit but for `wall_time_s`. `stop` is asked
/// after every step and sample; once it answers true the run ends there and
/// its summary names `interrupted_by`. `Ok(None)`: the run took no sample.
pub fn run_summary(
    scenario: &Scenario,
    built: BuiltModel,
    stop: &dyn Fn() -> bool,
    interrupted_by: &str,
) -> Result<Option<Summary>, SimError> {
    match built {
        BuiltModel::D2(b) => run_summary_dim::<2>(scenario, b, stop, interrupted_by),
        BuiltModel::D3(b) => run_summary_dim::<3>(scenario, b, stop, interrupted_by),
    }
}

fn run_summary_dim<const D: usize>(
    scenario: &Scenario,
    built: Built<D>,
    stop: &dyn Fn() -> bool,
    interrupted_by: &str,
) -> Result<Option<Summary>, SimError> {
    let Built { model, y0, integrator, settings } = built;
    let mut fold =
        Fold { run: RunMetrics::default(), tracker: new_tracker(scenario, &model), stop, interrupted: false };
    let lambda = initial_lambda_min(&model, &y0);
    let start = std::time::Instant::now();
    let (report, sim) = simulate(&model, integrator, &y0, settings, &mut fold)?;
    let wall_time_s = start.elapsed().as_secs_f64();
    let Fold { run, tracker, interrupted, .. } = fold;
    Ok(summarize(
        scenario,
        &sim,
        sim.integrator().name(),
        settings,
        &report,
        &run,
        &tracker,
        interrupted.then_some(interrupted_by),
        lambda,
        wall_time_s,
    ))
}

/// The observer of [`run_summary`]: the run metrics, nothing written.
struct Fold<'a> {
    run: RunMetrics,
    tracker: Tracker,
    stop: &'a dyn Fn() -> bool,
    interrupted: bool,
}

impl Fold<'_> {
    fn check_stop(&mut self) -> ControlFlow<()> {
        self.interrupted = (self.stop)();
        if self.interrupted { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
    }
}

impl<const D: usize> Observer<D> for Fold<'_> {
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
