//! # The tuning objective (`[tune]`)
//!
//! What `skein tune` minimises, computed from the run summaries
//! ([`crate::summary::Summary`]) of one parameter point over its seeds.
//! Per seed `s` the **cost** is
//!
//! ```text
//! c_s = w_v · T_v + w_aa · T_aa + w_u · E
//! ```
//!
//! with `T_v` the velocity settling time (`velocity_settling_time`, to
//! `[analysis] settle_tolerance`), `T_aa` the AA position settling time
//! (`aa_position_settling_time`, to `[analysis] aa_settle_tolerance`) and
//! `E = ∫ Σ_i |u_i|² dt` the control effort (`control_effort`). The point's
//! cost aggregates the seeds: their mean, their worst case or a quantile
//! (`aggregate`).
//!
//! A point is **feasible** when every seed meets every constraint: the run
//! completed; no collision and `min_pair_distance ≥ d_safe + distance_margin`;
//! no obstacle collision and `min_obstacle_clearance ≥ clearance_margin`;
//! `max_u ≤ u_max` (when set); the final largest formation error
//! `≤ formation_tolerance` (when set); and converged by `t_end`: the
//! velocity error settled, and the AA position error too when `aa_weight >
//! 0`. Each unmet constraint adds its relative **violation** (how far the
//! figure is from its bound, divided by the bound's scale), so that
//! infeasible points are ordered by how badly they fail; a run that did not
//! complete adds [`FAILED_RUN`]. The **objective** is the cost of a feasible
//! point, and `INFEASIBLE + Σ violations` of an infeasible one, which is
//! above every feasible objective ([`INFEASIBLE`]; a feasible cost is capped
//! just below it).

use serde::{Deserialize, Serialize};

use crate::Scenario;
use crate::schema::{Bound, Field, Kind, opt};
use crate::summary::Summary;

/// The objective's offset for an infeasible point: every feasible cost is
/// below it.
pub const INFEASIBLE: f64 = 1e9;

/// The violation of a run that did not complete (failed or stopped).
pub const FAILED_RUN: f64 = 1e3;

/// How the seeds' costs make the point's cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Aggregate {
    /// The mean over the seeds.
    Mean,
    /// The largest over the seeds (robust).
    Worst,
    /// The `quantile` of the seeds' costs (robust; the nearest-rank quantile).
    Quantile,
}

/// `[tune]`: the objective of `skein tune`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TuneSection {
    /// Weight `w_v` of the velocity settling time (default 1).
    pub velocity_weight: f64,
    /// Weight `w_aa` of the AA position settling time (default 1; 0: the AA need not settle).
    pub aa_weight: f64,
    /// Weight `w_u` of the control effort `∫ Σ|u_i|² dt` (default 0).
    pub effort_weight: f64,
    /// The smallest pair distance must be `≥ d_safe + distance_margin` (default 0).
    pub distance_margin: f64,
    /// The smallest obstacle clearance must be `≥ clearance_margin` (default 0).
    pub clearance_margin: f64,
    /// Bound on `max_{t,i} |u_i|` (default: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub u_max: Option<f64>,
    /// Bound on the final largest formation error (default: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub formation_tolerance: Option<f64>,
    /// `mean` (default), `worst` or `quantile` over the seeds.
    pub aggregate: Aggregate,
    /// The quantile of `aggregate = "quantile"` (default 0.9).
    pub quantile: f64,
}

impl Default for TuneSection {
    fn default() -> Self {
        Self {
            velocity_weight: 1.0,
            aa_weight: 1.0,
            effort_weight: 0.0,
            distance_margin: 0.0,
            clearance_margin: 0.0,
            u_max: None,
            formation_tolerance: None,
            aggregate: Aggregate::Mean,
            quantile: 0.9,
        }
    }
}

/// `[tune]`'s keys.
pub const TUNE: &[Field] = &[
    opt("velocity_weight", NONNEG, "1.0", "Weight of the velocity settling time in the tuning cost."),
    opt("aa_weight", NONNEG, "1.0", "Weight of the AA position settling time (0: the AA need not settle)."),
    opt("effort_weight", NONNEG, "0.0", "Weight of the control effort ∫ Σ|u_i|² dt in the tuning cost."),
    opt("distance_margin", NONNEG, "0.0", "Every seed's smallest pair distance must be ≥ d_safe + distance_margin."),
    opt("clearance_margin", NONNEG, "0.0", "Every seed's smallest obstacle clearance must be ≥ clearance_margin."),
    opt("u_max", POS, "none", "Bound on max |u_i| over every seed's run."),
    opt("formation_tolerance", POS, "none", "Bound on every seed's final largest formation error."),
    opt(
        "aggregate",
        Kind::Choice(&["mean", "worst", "quantile"]),
        "\"mean\"",
        "The tuning cost over the seeds: their mean, worst case or quantile.",
    ),
    opt("quantile", Kind::Num(Bound::Unit), "0.9", "The quantile of aggregate = \"quantile\"."),
];

const POS: Kind = Kind::Num(Bound::Positive);
const NONNEG: Kind = Kind::Num(Bound::NonNegative);

/// The objective's terms of one seed's run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeedTerms {
    /// `w_v·T_v + w_aa·T_aa + w_u·E` (a settling time that never came counts as `t_end`).
    pub cost: f64,
    /// The velocity settling time (NaN: not settled).
    pub velocity_settling_time: f64,
    /// The AA position settling time (NaN: not settled).
    pub aa_settling_time: f64,
    /// The control effort.
    pub control_effort: f64,
    /// The smallest pair distance.
    pub min_pair_distance: f64,
    /// `max |u_i|`.
    pub max_u: f64,
    /// The sum of the relative violations of the constraints (0: feasible).
    pub violation: f64,
}

impl SeedTerms {
    /// The terms of `summary`, a run of `scenario` (whose `[tune]`, or its
    /// defaults, gives the weights and constraints).
    pub fn of(scenario: &Scenario, summary: &Summary) -> Self {
        let tune = scenario.tune.clone().unwrap_or_default();
        let t_end = summary.t_end;
        let t_v = summary.velocity_settling_time;
        let t_aa = summary.aa_position_settling_time;
        let cost = tune.velocity_weight * t_v.unwrap_or(t_end)
            + tune.aa_weight * t_aa.unwrap_or(t_end)
            + tune.effort_weight * summary.control_effort;
        // Each term: how far past its bound, relative to the bound's scale.
        let over = |x: f64, bound: f64, scale: f64| {
            if x.is_nan() { 1.0 } else { ((x - bound) / scale).max(0.0) }
        };
        let mut violation = 0.0;
        if summary.status != "ok" {
            violation += FAILED_RUN;
        }
        let d_min = scenario.potential.d_safe + tune.distance_margin;
        violation += over(d_min, summary.min_pair_distance, d_min.max(1e-3));
        violation += summary.collision_count as f64 + summary.obstacle_collision_count as f64;
        if let Some(c) = summary.min_obstacle_clearance {
            violation += over(tune.clearance_margin, c, tune.clearance_margin.max(1e-3));
        }
        if let Some(u_max) = tune.u_max {
            violation += over(summary.max_u, u_max, u_max);
        }
        if let Some(tol) = tune.formation_tolerance {
            let worst = summary.final_formation_error.iter().flatten().copied().fold(0.0, f64::max);
            violation += over(worst, tol, tol);
        }
        // Not settled: the decades between the final error and its tolerance, at least one.
        let unsettled = |err: f64, tol: f64| if err.is_finite() { (err / tol).log10().max(0.0) + 1.0 } else { 1.0 };
        if t_v.is_none() {
            violation += unsettled(summary.final_max_velocity_error, summary.settle_tolerance);
        }
        if tune.aa_weight > 0.0 && t_aa.is_none() {
            violation += unsettled(summary.final_aa_position_error, summary.aa_settle_tolerance);
        }
        Self {
            cost,
            velocity_settling_time: t_v.unwrap_or(f64::NAN),
            aa_settling_time: t_aa.unwrap_or(f64::NAN),
            control_effort: summary.control_effort,
            min_pair_distance: summary.min_pair_distance,
            max_u: summary.max_u,
            violation,
        }
    }
}

/// The objective of one point from its seeds' terms: the aggregated cost
/// when every seed is feasible, else `INFEASIBLE + Σ violations`. NaN for
/// no seeds.
pub fn objective(tune: &TuneSection, seeds: &[SeedTerms]) -> f64 {
    if seeds.is_empty() {
        return f64::NAN;
    }
    let violation: f64 = seeds.iter().map(|s| s.violation).sum();
    if violation > 0.0 {
        return INFEASIBLE + violation;
    }
    let costs: Vec<f64> = seeds.iter().map(|s| s.cost).collect();
    aggregate(tune, &costs).min(INFEASIBLE * (1.0 - f64::EPSILON))
}

/// `costs` (not empty) aggregated as `tune.aggregate` says.
pub fn aggregate(tune: &TuneSection, costs: &[f64]) -> f64 {
    match tune.aggregate {
        Aggregate::Mean => costs.iter().sum::<f64>() / costs.len() as f64,
        Aggregate::Worst => costs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        Aggregate::Quantile => quantile(costs, tune.quantile),
    }
}

/// The nearest-rank `q`-quantile of `x` (not empty): the smallest value
/// with at least `q·n` values at or below it.
pub fn quantile(x: &[f64], q: f64) -> f64 {
    let mut sorted = x.to_vec();
    sorted.sort_by(f64::total_cmp);
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn terms(cost: f64, violation: f64) -> SeedTerms {
        SeedTerms {
            cost,
            velocity_settling_time: cost,
            aa_settling_time: f64::NAN,
            control_effort: 0.0,
            min_pair_distance: 1.0,
            max_u: 1.0,
            violation,
        }
    }

    #[test]
    fn aggregates_are_mean_worst_and_nearest_rank_quantile() {
        let costs = [4.0, 1.0, 3.0, 2.0];
        let mut t = TuneSection::default();
        assert_eq!(aggregate(&t, &costs), 2.5);
        t.aggregate = Aggregate::Worst;
        assert_eq!(aggregate(&t, &costs), 4.0);
        t.aggregate = Aggregate::Quantile;
        t.quantile = 0.5;
        assert_eq!(aggregate(&t, &costs), 2.0);
        t.quantile = 0.75;
        assert_eq!(aggregate(&t, &costs), 3.0);
        t.quantile = 0.0;
        assert_eq!(aggregate(&t, &costs), 1.0);
        t.quantile = 1.0;
        assert_eq!(aggregate(&t, &costs), 4.0);
    }

    #[test]
    fn an_infeasible_point_is_worse_than_any_feasible_one_and_ordered_by_its_violation() {
        let t = TuneSection::default();
        let feasible = objective(&t, &[terms(1e10, 0.0), terms(1e10, 0.0)]);
        let slightly = objective(&t, &[terms(0.1, 0.0), terms(0.1, 0.01)]);
        let badly = objective(&t, &[terms(0.1, 2.0), terms(0.1, 0.01)]);
        assert!(feasible < slightly, "{feasible} {slightly}");
        assert!(slightly < badly);
        assert_eq!(slightly, INFEASIBLE + 0.01);
        assert!(objective(&t, &[]).is_nan());
    }
}
