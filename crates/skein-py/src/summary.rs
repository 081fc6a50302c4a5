//! # The summary of a run, as `skein run` writes `summary.json`
//!
//! The same keys, in the same order, computed from the same folds
//! ([`skein_core::metrics::RunMetrics`], [`skein_core::metrics::Tracker`])
//! over the same samples and steps, so that a run from Python and `skein
//! run` agree to the bit but for `wall_time_s`. The test
//! `test_summary_matches_cli` holds the two to each other key by key.

use std::collections::BTreeMap;

use serde::Serialize;
use skein_core::Model;
use skein_core::analysis::DENSE_MAX;
use skein_core::comm::Tier;
use skein_core::events::Record;
use skein_core::integrate::IntegrateError;
use skein_core::metrics::{RunMetrics, Tracker};
use skein_core::simulate::{Outcome, RunReport, RunSettings, SimError, Simulation};
use skein_scenario::Scenario;

/// The final velocity error below which a completed run is `converged`
/// (as `skein run`).
pub const CONVERGED_VELOCITY_ERROR: f64 = 1e-2;

/// Magnitude above which a state is out of the range the model can compute
/// with (as `skein run`'s failure reasons).
const REPRESENTABLE: f64 = 1e150;

#[derive(Serialize)]
struct CollisionRecord {
    t: f64,
    i: usize,
    j: usize,
    distance: f64,
}

#[derive(Serialize)]
struct FailureRecord {
    t: f64,
    agent: usize,
    aa_of: Option<usize>,
}

#[derive(Serialize)]
struct TakeoverRecord {
    t: f64,
    alliance: usize,
    old_aa: usize,
    new_aa: Option<usize>,
    recovery_time: Option<f64>,
}

#[derive(Serialize)]
struct ObstacleCollisionRecord {
    t: f64,
    agent: usize,
    obstacle: usize,
    clearance: f64,
}

#[derive(Serialize)]
struct TierCounts {
    sent: u64,
    delivered: u64,
    lost: u64,
    in_flight: u64,
    out_of_order: u64,
}

#[derive(Serialize)]
struct CommSummary {
    messages_sent: u64,
    messages_delivered: u64,
    messages_lost: u64,
    messages_in_flight: u64,
    tiers: BTreeMap<&'static str, TierCounts>,
    information_age_mean: Option<f64>,
    information_age_max: f64,
    max_no_news: f64,
}

/// `summary.json`'s fields, in its order.
#[derive(Serialize)]
struct Summary {
    status: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
    name: String,
    skein_version: &'static str,
    scenario_sha256: String,
    seed: u64,
    dim: usize,
    agents: usize,
    integrator: &'static str,
    t_end: f64,
    t_reached: f64,
    final_max_velocity_error: f64,
    final_aa_position_error: f64,
    min_pair_distance: f64,
    min_obstacle_clearance: Option<f64>,
    energy_initial: f64,
    energy_final: f64,
    energy_max_increase: f64,
    #[serde(rename = "lambda_min_La")]
    lambda_min_la: Option<f64>,
    #[serde(rename = "lambda_min_La_min")]
    lambda_min_la_min: Option<f64>,
    #[serde(rename = "lambda_min_La_evaluations")]
    lambda_min_la_evaluations: u64,
    control_effort: f64,
    max_u: f64,
    max_speed: f64,
    settle_tolerance: f64,
    velocity_settling_time: Option<f64>,
    aa_settle_tolerance: f64,
    aa_position_settling_time: Option<f64>,
    final_aa_position_errors: Vec<Option<f64>>,
    final_formation_error: Vec<Option<f64>>,
    agents_alive: usize,
    failures: Vec<FailureRecord>,
    takeovers: Vec<TakeoverRecord>,
    collision_count: usize,
    collisions: Vec<CollisionRecord>,
    obstacle_collision_count: usize,
    obstacle_collisions: Vec<ObstacleCollisionRecord>,
    graph_switches: u64,
    steps_accepted: u64,
    steps_rejected: u64,
    rhs_evaluations: u64,
    wall_time_s: f64,
    converged: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    comm: Option<CommSummary>,
}

/// The run-metrics tracker of a scenario's model (as `skein run`'s).
pub fn new_tracker<const D: usize>(scenario: &Scenario, model: &Model<D>) -> Tracker {
    Tracker::new(
        model.n(),
        D,
        model.structure.alliances().len(),
        scenario.analysis.settle_tolerance,
        scenario.analysis.aa_settle_tolerance,
    )
}

/// `λ_min(La)` on the graph sampled at `y0` (null above 2000 agents), as
/// `skein run` reports it.
pub fn initial_lambda_min<const D: usize>(model: &Model<D>, y0: &[f64]) -> Option<f64> {
    if model.n() > DENSE_MAX {
        return None;
    }
    let mut probe = model.clone();
    probe.resample_topology(y0);
    Some(probe.lambda_min_la(DENSE_MAX).value).filter(|v| v.is_finite())
}

/// A time as `skein run` prints it in messages: at most 9 decimals,
/// trailing zeros dropped.
fn format_time(t: f64) -> String {
    let s = format!("{t:.9}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The `reason` of a failed run: time, agent and cause (as `skein run`).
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

/// `summary.json` of a finished run as JSON text: `run` and `tracker`
/// folded over its samples and steps, `lambda` the initial `λ_min(La)`.
pub fn summary_json<const D: usize>(
    scenario: &Scenario,
    sim: &Simulation<D>,
    settings: RunSettings,
    report: &RunReport,
    run: &RunMetrics,
    tracker: &Tracker,
    lambda: Option<f64>,
    wall_time_s: f64,
) -> String {
    let model = sim.model();
    let Some(last) = run.last else {
        return "{}".to_string();
    };
    let t = format_time(report.t);
    let (status, reason) = match &report.outcome {
        Outcome::Completed => ("ok", None),
        Outcome::Stopped => ("interrupted", Some(format!("interrupted by KeyboardInterrupt at t = {t}"))),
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
    let comm = sim.comm().map(|c| {
        let total = c.total();
        let track = tracker.comm.unwrap_or_default();
        let mean = track.age_mean();
        CommSummary {
            messages_sent: total.sent,
            messages_delivered: total.delivered,
            messages_lost: total.lost,
            messages_in_flight: total.in_flight,
            tiers: Tier::ALL
                .iter()
                .map(|&tier| {
                    let k = c.counts(tier);
                    let counts = TierCounts {
                        sent: k.sent,
                        delivered: k.delivered,
                        lost: k.lost,
                        in_flight: k.in_flight,
                        out_of_order: k.out_of_order,
                    };
                    (tier.name(), counts)
                })
                .collect(),
            information_age_mean: mean.is_finite().then_some(mean),
            information_age_max: track.age_max,
            max_no_news: track.no_news_max,
        }
    });
    let summary = Summary {
        status,
        reason,
        name: scenario.name.clone(),
        skein_version: env!("CARGO_PKG_VERSION"),
        scenario_sha256: scenario.sha256.clone(),
        seed: scenario.seed,
        dim: D,
        agents: model.n(),
        integrator: sim.integrator().name(),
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
        comm,
    };
    serde_json::to_string(&summary).unwrap_or_else(|_| "{}".to_string())
}
