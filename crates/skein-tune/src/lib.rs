//! # skein-tune: the gains that settle fastest, over many seeds
//!
//! Searches the values of some scenario keys that minimise the tuning
//! objective of [`skein_scenario::tune`] (settling times and control effort
//! under constraints that must hold on every seed) with CMA-ES (Hansen's
//! covariance matrix adaptation evolution strategy, the `cmaes` crate), for
//! every front end: `skein tune` writes its folder around [`search`], the
//! Python package returns the table.
//!
//! ```text
//! KEY=LOW..HIGH …  →  u ∈ [0,1]ⁿ  →  x_k = LOW + u_k·(HIGH − LOW)   (log scale: LOW·(HIGH/LOW)^u_k)
//! objective(u) = the tuning objective of the runs at x over the seeds
//! ```
//!
//! - Keys are key paths as `skein sweep --param` takes them
//!   ([`skein_scenario::keypath`]); each point is set into the parsed
//!   scenario and validated as a file is, then run once per seed
//!   ([`skein_scenario::summary::run_summary`]).
//! - CMA-ES searches the unbounded space; a candidate `y` is mapped into the
//!   box by reflection at its faces (`u = mirror(y)`, [`reflect`]), so every
//!   evaluated point lies in the box and no penalty for leaving it is
//!   needed. The search starts at the scenario's own values (the middle of
//!   a range that does not hold them) with step size [`SIGMA0`] in `u`.
//! - Deterministic: CMA-ES draws from its seed; a generation's points are
//!   evaluated in parallel (rayon), each over its seeds in parallel, and
//!   collected in the order they were drawn, so the result does not depend
//!   on the number of threads. Rows of a generation are ordered by
//!   objective, then by the candidate's coordinates.
//! - Resume: [`Evaluation::csv`] writes every candidate's coordinates `y`
//!   to the bit; [`search`] given the rows of an earlier run of the same
//!   search takes their objectives instead of running them, so it replays
//!   that run exactly and goes on from where it stopped.
#![warn(missing_docs)]

use std::collections::HashMap;
use std::fs;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, anyhow, bail};
use cmaes::{CMAESOptions, DVector};
use rayon::prelude::*;
use serde::Serialize;
use skein_scenario::keypath::{PathSegment, check_key_path, display_key_path, parse_key_path, set_path};
use skein_scenario::summary::run_summary;
use skein_scenario::tune::{INFEASIBLE, SeedTerms, TuneSection, objective};
use skein_scenario::validate::{Severity, ValidateOptions, validate};

/// Asked between runs and steps: true stops the search (SIGINT in a
/// command, an interrupt in Python).
pub type Stop = fn() -> bool;

/// A field of a CSV line: quoted when it holds a comma, a quote or a line break.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

/// The initial CMA-ES step size in the normalised coordinates.
pub const SIGMA0: f64 = 0.3;

/// The most evaluations one tune may have.
pub const MAX_BUDGET: usize = 100_000;

/// The points per generation: `asked`, or CMA-ES's default `4 + ⌊3 ln n⌋`
/// for `n` tuned keys; an error (the text after the option's name) below 2.
pub fn population(asked: Option<usize>, n: usize) -> Result<usize, String> {
    let p = asked.unwrap_or(4 + (3.0 * (n as f64).ln()).floor() as usize);
    if p < 2 { Err(format!("found {p}, expected at least 2 points per generation")) } else { Ok(p) }
}

/// Fresh seeds of the generalisation check by default.
pub const DEFAULT_TEST_SEEDS: usize = 100;

/// One tuned key.
#[derive(Debug, Clone, Serialize)]
pub struct Param {
    /// As the validator writes it.
    pub key: String,
    #[serde(skip)]
    path: Vec<PathSegment>,
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
    /// Searched on a log scale.
    pub log: bool,
}

impl Param {
    /// The key's value at `u ∈ [0, 1]`.
    pub fn value(&self, u: f64) -> f64 {
        if self.log { self.low * (self.high / self.low).powf(u) } else { self.low + u * (self.high - self.low) }
    }

    /// The `u ∈ [0, 1]` of a value (clamped into the range).
    pub fn unit(&self, x: f64) -> f64 {
        let u = if self.log {
            (x / self.low).ln() / (self.high / self.low).ln()
        } else {
            (x - self.low) / (self.high - self.low)
        };
        if u.is_finite() { u.clamp(0.0, 1.0) } else { 0.5 }
    }
}

/// `y` reflected into [0, 1] at its ends, as often as needed (a triangle
/// wave of period 2): the identity on [0, 1], continuous everywhere.
pub fn reflect(y: f64) -> f64 {
    let t = y.rem_euclid(2.0);
    if t > 1.0 { 2.0 - t } else { t }
}

/// Parses `--param KEY=LOW..HIGH` (and whether `--log` names the key).
pub fn parse_param(spec: &str, log: &[String]) -> Result<Param> {
    let Some((key, range)) = spec.split_once('=') else {
        bail!("--param {spec:?}: expected KEY=LOW..HIGH (gains.a=1..20)");
    };
    let path = parse_key_path(key.trim()).map_err(|e| anyhow!("--param {spec:?}: {e}"))?;
    let shown = display_key_path(&path);
    check_key_path(&path).map_err(|e| anyhow!("--param {shown}: {e}"))?;
    if shown == "seed" {
        bail!("--param seed: the seed is not a parameter to tune; pass the seeds with --seeds");
    }
    let Some((a, b)) = range.split_once("..") else {
        bail!("--param {shown}: found the range {range:?}, expected LOW..HIGH (two numbers)");
    };
    let number = |s: &str, what: &str| -> Result<f64> {
        match s.trim().parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => bail!("--param {shown}: found {what} {s:?} in {range:?}, expected a finite number (LOW..HIGH)"),
        }
    };
    let (low, high) = (number(a, "LOW")?, number(b, "HIGH")?);
    if low >= high {
        bail!("--param {shown}: found LOW = {low} ≥ HIGH = {high}, expected LOW < HIGH");
    }
    let log = log.iter().any(|k| parse_key_path(k).is_ok_and(|p| p == path));
    if log && low <= 0.0 {
        bail!("--param {shown}: found LOW = {low} on a log scale (--log), expected LOW > 0");
    }
    Ok(Param { key: shown, path, low, high, log })
}

/// The value at `path` in `root`, if any.
fn get_path<'a>(root: &'a toml::Table, path: &[PathSegment]) -> Option<&'a toml::Value> {
    let (first, rest) = path.split_first()?;
    let PathSegment::Key(k) = first else { return None };
    let mut v = root.get(k)?;
    for seg in rest {
        v = match (seg, v) {
            (PathSegment::Key(k), toml::Value::Table(t)) => t.get(k)?,
            (PathSegment::Index(i), toml::Value::Array(a)) => a.get(*i)?,
            _ => return None,
        };
    }
    Some(v)
}

/// The scenario and the keys to tune: sets points, runs them.
pub struct Problem {
    base: toml::Table,
    stop: Stop,
    /// Where the scenario came from (a path or a preset).
    pub origin: String,
    /// The tuned keys.
    pub params: Vec<Param>,
    /// The objective's weights and constraints (`[tune]` of the scenario).
    pub tune: TuneSection,
    /// The scenario's own values of the keys (NaN where it has none).
    pub baseline: Vec<f64>,
}

/// What one seed's run gave.
#[derive(Debug, Clone)]
enum SeedRun {
    Ran(SeedTerms),
    /// The point or its run could not start: the reason.
    Failed(String),
    Interrupted,
}

/// One point evaluated over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct Assessment {
    /// The keys' values.
    pub values: Vec<f64>,
    /// The objective.
    pub objective: f64,
    /// Every seed met every constraint.
    pub feasible: bool,
    /// The aggregated cost (whether feasible or not).
    pub cost: f64,
    /// Σ violations over the seeds.
    pub violation: f64,
    /// Seeds that missed a constraint.
    pub infeasible_seeds: usize,
    /// Seeds.
    pub seeds: usize,
    /// Mean velocity settling time over the seeds that settled (NaN: none did).
    pub velocity_settling_mean: f64,
    /// Worst velocity settling time (NaN: some seed did not settle).
    pub velocity_settling_worst: f64,
    /// Mean AA settling time over the seeds that settled (NaN: none did).
    pub aa_settling_mean: f64,
    /// Worst AA settling time (NaN: some seed did not settle).
    pub aa_settling_worst: f64,
    /// Mean control effort.
    pub control_effort_mean: f64,
    /// Smallest pair distance over every seed.
    pub min_pair_distance: f64,
    /// Largest `|u_i|` over every seed.
    pub max_u: f64,
    /// The seed with the largest violation, else the largest cost.
    pub worst_seed: u64,
    /// Seeds whose velocity error did not settle by `t_end`.
    pub velocity_unsettled: usize,
    /// Seeds whose AA position error did not settle by `t_end`.
    pub aa_unsettled: usize,
    /// The first reason a seed's run could not start or failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// The mean of the values that are not NaN (NaN: none).
fn mean(x: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = x.filter(|v| !v.is_nan()).fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// The largest, NaN if any is NaN.
fn worst(x: impl Iterator<Item = f64>) -> f64 {
    x.fold(f64::NEG_INFINITY, |m, v| if m.is_nan() || v.is_nan() { f64::NAN } else { m.max(v) })
}

impl Problem {
    /// Parses the scenario text and the options' keys; checks that the
    /// scenario and the corners of the box validate.
    /// `stop` is asked between runs and steps (a run it stops is left out).
    pub fn new(text: &str, origin: &str, params: &[String], log: &[String], stop: Stop) -> Result<Self> {
        if params.is_empty() {
            bail!("expected at least one --param KEY=LOW..HIGH");
        }
        let params: Vec<Param> = params.iter().map(|p| parse_param(p, log)).collect::<Result<_>>()?;
        for (k, p) in params.iter().enumerate() {
            if params[..k].iter().any(|q| q.key == p.key) {
                bail!("--param {}: given twice, expected each key once", p.key);
            }
        }
        for l in log {
            let path = parse_key_path(l).map_err(|e| anyhow!("--log {l:?}: {e}"))?;
            if !params.iter().any(|p| p.path == path) {
                bail!("--log {l}: not a key of any --param, expected one of the tuned keys");
            }
        }
        let base: toml::Table = toml::from_str(text).map_err(|e| anyhow!("{origin}: {e}"))?;
        let v = validate(text, origin, &ValidateOptions { strict: false, allow_large: true, seed: None });
        let errors: Vec<String> =
            v.diagnostics.iter().filter(|d| d.severity == Severity::Error).map(|d| d.to_string()).collect();
        let Some(scenario) = v.scenario.filter(|_| errors.is_empty()) else {
            bail!("{origin}: the scenario does not validate:\n{}", errors.join("\n"));
        };
        let filled = toml::Table::try_from(&scenario).context("writing the scenario as a table")?;
        let baseline = params
            .iter()
            .map(|p| get_path(&filled, &p.path).and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64))))
            .map(|x| x.unwrap_or(f64::NAN))
            .collect();
        let problem =
            Self { base, stop, origin: origin.to_string(), params, tune: scenario.tune.unwrap_or_default(), baseline };
        // Each corner of the box on its own: a bound the validator refuses is bad input.
        for (k, p) in problem.params.iter().enumerate() {
            for end in [p.low, p.high] {
                let mut values = problem.baseline.clone();
                for (j, q) in problem.params.iter().enumerate() {
                    if !values[j].is_finite() || j == k {
                        values[j] = if j == k { end } else { q.value(0.5) };
                    }
                }
                let edited = problem.edited(&values).map_err(|e| anyhow!("--param {}: {e}", p.key))?;
                let v = validate(&edited, origin, &ValidateOptions { strict: false, allow_large: true, seed: None });
                if let Some(d) = v.diagnostics.iter().find(|d| d.severity == Severity::Error) {
                    bail!("--param {} = {end}: {}", p.key, d.message);
                }
            }
        }
        Ok(problem)
    }

    /// The scenario text with `values` set at the keys.
    pub fn edited(&self, values: &[f64]) -> Result<String, String> {
        let mut table = self.base.clone();
        for (p, &x) in self.params.iter().zip(values) {
            set_path(&mut table, &p.path, toml::Value::Float(x))?;
        }
        toml::to_string(&table).map_err(|e| format!("writing the edited scenario: {e}"))
    }

    /// The keys' values at the CMA-ES candidate `y`.
    pub fn values(&self, y: &[f64]) -> Vec<f64> {
        self.params.iter().zip(y).map(|(p, &y)| p.value(reflect(y))).collect()
    }

    /// The candidate `y` (in the box) of the scenario's own values; the
    /// middle of a range where the scenario has none.
    pub fn start(&self) -> Vec<f64> {
        self.params.iter().zip(&self.baseline).map(|(p, &x)| if x.is_finite() { p.unit(x) } else { 0.5 }).collect()
    }

    fn run_seed(&self, edited: &Result<String, String>, values: &[f64], seed: u64) -> SeedRun {
        let edited = match edited {
            Ok(t) => t,
            Err(e) => return SeedRun::Failed(e.clone()),
        };
        let label = format!("{} at {values:?}, seed {seed}", self.origin);
        let v = validate(edited, &label, &ValidateOptions { strict: false, allow_large: true, seed: Some(seed) });
        if let Some(d) = v.diagnostics.iter().find(|d| d.severity == Severity::Error) {
            return SeedRun::Failed(format!("{}: {}", d.key, d.message));
        }
        let (Some(scenario), Some(built)) = (v.scenario, v.built) else {
            return SeedRun::Failed("the scenario did not build".into());
        };
        match run_summary(&scenario, built, &self.stop, "a stop request") {
            Ok(Some(s)) if s.status == "interrupted" => SeedRun::Interrupted,
            Ok(Some(s)) => SeedRun::Ran(SeedTerms::of(&scenario, &s)),
            Ok(None) => SeedRun::Failed("the run wrote no sample".into()),
            Err(e) => SeedRun::Failed(e.to_string()),
        }
    }

    /// Evaluates `values` over `seeds` (in parallel); None when interrupted.
    pub fn assess(&self, values: &[f64], seeds: &[u64]) -> Option<Assessment> {
        let edited = self.edited(values);
        let runs: Vec<SeedRun> = seeds.par_iter().map(|&s| self.run_seed(&edited, values, s)).collect();
        if runs.iter().any(|r| matches!(r, SeedRun::Interrupted)) {
            return None;
        }
        let reason = runs.iter().find_map(|r| match r {
            SeedRun::Failed(e) => Some(e.clone()),
            _ => None,
        });
        let failed = SeedTerms {
            cost: f64::NAN,
            velocity_settling_time: f64::NAN,
            aa_settling_time: f64::NAN,
            control_effort: f64::NAN,
            min_pair_distance: f64::NAN,
            max_u: f64::NAN,
            violation: skein_scenario::tune::FAILED_RUN,
        };
        let terms: Vec<SeedTerms> = runs
            .iter()
            .map(|r| match r {
                SeedRun::Ran(t) => *t,
                _ => failed,
            })
            .collect();
        let objective = objective(&self.tune, &terms);
        let costs: Vec<f64> = terms.iter().map(|t| t.cost).collect();
        let worst_k = (0..terms.len())
            .max_by(|&i, &j| {
                let key = |t: &SeedTerms| (t.violation, if t.cost.is_nan() { f64::INFINITY } else { t.cost });
                let (a, b) = (key(&terms[i]), key(&terms[j]));
                a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)).then(j.cmp(&i))
            })
            .unwrap_or(0);
        Some(Assessment {
            values: values.to_vec(),
            objective,
            feasible: objective < INFEASIBLE,
            cost: skein_scenario::tune::aggregate(&self.tune, &costs),
            violation: terms.iter().map(|t| t.violation).sum(),
            infeasible_seeds: terms.iter().filter(|t| t.violation > 0.0).count(),
            seeds: seeds.len(),
            velocity_settling_mean: mean(terms.iter().map(|t| t.velocity_settling_time)),
            velocity_settling_worst: worst(terms.iter().map(|t| t.velocity_settling_time)),
            aa_settling_mean: mean(terms.iter().map(|t| t.aa_settling_time)),
            aa_settling_worst: worst(terms.iter().map(|t| t.aa_settling_time)),
            control_effort_mean: mean(terms.iter().map(|t| t.control_effort)),
            min_pair_distance: terms.iter().map(|t| t.min_pair_distance).fold(f64::INFINITY, f64::min),
            max_u: worst(terms.iter().map(|t| t.max_u)),
            worst_seed: seeds.get(worst_k).copied().unwrap_or(0),
            velocity_unsettled: terms.iter().filter(|t| t.velocity_settling_time.is_nan()).count(),
            aa_unsettled: terms.iter().filter(|t| t.aa_settling_time.is_nan()).count(),
            reason,
        })
    }
}

/// One evaluation of the tune: a row of `tune.csv`.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// Generation (0-based).
    pub generation: usize,
    /// Rank in its generation (0: the best).
    pub index: usize,
    /// The CMA-ES candidate (before reflection into the box).
    pub y: Vec<f64>,
    /// What the point gave.
    #[serde(flatten)]
    pub a: Assessment,
}

/// The columns of `tune.csv` after the keys' values and before the candidate's `y_k`.
pub const CSV_TERMS: &[&str] = &[
    "objective",
    "feasible",
    "cost",
    "violation",
    "infeasible_seeds",
    "velocity_settling_mean",
    "velocity_settling_worst",
    "aa_settling_mean",
    "aa_settling_worst",
    "control_effort_mean",
    "min_pair_distance_worst",
    "max_u_worst",
    "worst_seed",
    "velocity_unsettled",
    "aa_unsettled",
];

/// The header of `tune.csv`.
pub fn csv_header(params: &[Param]) -> String {
    let mut h = vec!["generation".to_string(), "index".to_string()];
    h.extend(params.iter().map(|p| csv_field(&p.key)));
    h.extend(CSV_TERMS.iter().map(|s| s.to_string()));
    h.extend((0..params.len()).map(|k| format!("y{k}")));
    h.push("reason".into());
    h.join(",")
}

impl Evaluation {
    /// The CSV line, without its newline (numbers to the bit: Rust's shortest round-trip form).
    pub fn csv(&self) -> String {
        let a = &self.a;
        let mut f: Vec<String> = vec![self.generation.to_string(), self.index.to_string()];
        f.extend(a.values.iter().map(f64::to_string));
        f.extend([
            a.objective.to_string(),
            a.feasible.to_string(),
            a.cost.to_string(),
            a.violation.to_string(),
            a.infeasible_seeds.to_string(),
            a.velocity_settling_mean.to_string(),
            a.velocity_settling_worst.to_string(),
            a.aa_settling_mean.to_string(),
            a.aa_settling_worst.to_string(),
            a.control_effort_mean.to_string(),
            a.min_pair_distance.to_string(),
            a.max_u.to_string(),
            a.worst_seed.to_string(),
            a.velocity_unsettled.to_string(),
            a.aa_unsettled.to_string(),
        ]);
        f.extend(self.y.iter().map(f64::to_string));
        f.push(csv_field(a.reason.as_deref().unwrap_or("")));
        f.join(",")
    }
}

/// Splits one CSV line into fields, quotes honoured.
fn csv_fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut chars) = (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            (true, '"') => quoted = false,
            (false, '"') => quoted = true,
            (false, ',') => out.push(std::mem::take(&mut cur)),
            (_, c) => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Reads the evaluations of a `tune.csv` written for `params`, `seeds` seeds.
pub fn read_csv(path: &Path, params: &[Param], seeds: usize) -> Result<Vec<Evaluation>> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    if header != csv_header(params) {
        bail!(
            "{}: its header is {header:?}, expected {:?}: it was written for other --param keys",
            path.display(),
            csv_header(params)
        );
    }
    let n = params.len();
    let mut out = Vec::new();
    for (k, line) in lines.enumerate() {
        let at = || format!("{} line {}", path.display(), k + 2);
        let f = csv_fields(line);
        if f.len() != 2 + n + CSV_TERMS.len() + n + 1 {
            bail!("{}: found {} fields, expected {}", at(), f.len(), 2 + 2 * n + CSV_TERMS.len() + 1);
        }
        let num = |i: usize| -> Result<f64> {
            f[i].parse::<f64>().map_err(|_| anyhow!("{}: field {} is {:?}, expected a number", at(), i + 1, f[i]))
        };
        let whole = |i: usize| -> Result<u64> {
            f[i].parse::<u64>().map_err(|_| anyhow!("{}: field {} is {:?}, expected a whole number", at(), i + 1, f[i]))
        };
        let t = 2 + n;
        let a = Assessment {
            values: (2..t).map(num).collect::<Result<_>>()?,
            objective: num(t)?,
            feasible: f[t + 1] == "true",
            cost: num(t + 2)?,
            violation: num(t + 3)?,
            infeasible_seeds: whole(t + 4)? as usize,
            seeds,
            velocity_settling_mean: num(t + 5)?,
            velocity_settling_worst: num(t + 6)?,
            aa_settling_mean: num(t + 7)?,
            aa_settling_worst: num(t + 8)?,
            control_effort_mean: num(t + 9)?,
            min_pair_distance: num(t + 10)?,
            max_u: num(t + 11)?,
            worst_seed: whole(t + 12)?,
            velocity_unsettled: whole(t + 13)? as usize,
            aa_unsettled: whole(t + 14)? as usize,
            reason: Some(f[t + CSV_TERMS.len() + n].clone()).filter(|r| !r.is_empty()),
        };
        let y: Vec<f64> = (t + CSV_TERMS.len()..t + CSV_TERMS.len() + n).map(num).collect::<Result<_>>()?;
        out.push(Evaluation { generation: whole(0)? as usize, index: whole(1)? as usize, y, a });
    }
    Ok(out)
}

fn bits(y: &[f64]) -> Vec<u64> {
    y.iter().map(|x| x.to_bits()).collect()
}

/// The best of `rows`: the smallest objective, the earliest on a tie.
pub fn best(rows: &[Evaluation]) -> Option<&Evaluation> {
    rows.iter().min_by(|a, b| a.a.objective.total_cmp(&b.a.objective))
}

/// How a search ended.
pub struct Searched {
    /// Every evaluation, by generation then rank.
    pub rows: Vec<Evaluation>,
    /// Stopped by SIGINT or SIGTERM.
    pub interrupted: bool,
    /// Why it stopped: the budget or CMA-ES's stopping rule.
    pub stopped_by: String,
    /// Evaluations taken from the resumed table instead of run.
    pub replayed: usize,
}

/// Runs CMA-ES on `eval` (the objective of a candidate `y`; None:
/// interrupted) from `start`, with `population` points per generation,
/// until `budget` evaluations, CMA-ES's stopping rule or an interruption;
/// `known` are evaluations of an earlier run of the same search (taken
/// instead of evaluating again); `row` is called with each generation's
/// rows as they are complete; `stop` is asked after each generation.
#[allow(clippy::too_many_arguments)]
pub fn search(
    start: &[f64],
    population: usize,
    tune_seed: u64,
    budget: usize,
    known: &[Evaluation],
    eval: impl Fn(&[f64]) -> Option<Assessment> + Sync,
    mut row: impl FnMut(&Evaluation),
    stop: Stop,
) -> Result<Searched> {
    let cache: HashMap<Vec<u64>, &Evaluation> = known.iter().map(|e| (bits(&e.y), e)).collect();
    let generation: Mutex<Vec<(Vec<f64>, Assessment, bool)>> = Mutex::new(Vec::new());
    let cut = AtomicBool::new(false);
    let objective = |y: &DVector<f64>| -> f64 {
        let y: Vec<f64> = y.iter().copied().collect();
        let (a, replayed) = match cache.get(&bits(&y)) {
            Some(e) => (Some(e.a.clone()), true),
            None => (if cut.load(Ordering::Relaxed) { None } else { eval(&y) }, false),
        };
        match a {
            Some(a) => {
                let f = a.objective;
                generation.lock().unwrap_or_else(|e| e.into_inner()).push((y, a, replayed));
                f
            }
            None => {
                cut.store(true, Ordering::Relaxed);
                2.0 * INFEASIBLE
            }
        }
    };
    let mut cma = CMAESOptions::new(start.to_vec(), SIGMA0)
        .population_size(population)
        .seed(tune_seed)
        .build(objective)
        .map_err(|e| anyhow!("starting CMA-ES: {e:?}"))?;
    let (mut rows, mut replayed) = (Vec::new(), 0);
    let mut g = 0;
    let stopped_by = loop {
        if rows.len() >= budget {
            break format!("the budget of {budget} evaluations");
        }
        let end = cma.next_parallel();
        let mut points = std::mem::take(&mut *generation.lock().unwrap_or_else(|e| e.into_inner()));
        points.sort_by(|a, b| {
            a.1.objective.total_cmp(&b.1.objective).then_with(|| {
                a.0.iter()
                    .zip(&b.0)
                    .map(|(x, y)| x.total_cmp(y))
                    .find(|o| o.is_ne())
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
        });
        for (index, (y, a, was_known)) in points.into_iter().enumerate() {
            replayed += usize::from(was_known);
            let e = Evaluation { generation: g, index, y, a };
            row(&e);
            rows.push(e);
        }
        if cut.load(Ordering::Relaxed) || stop() {
            return Ok(Searched { rows, interrupted: true, stopped_by: "SIGINT or SIGTERM".into(), replayed });
        }
        g += 1;
        if let Some(end) = end {
            break format!("CMA-ES's stopping rule ({:?})", end.reasons);
        }
    };
    Ok(Searched { rows, interrupted: false, stopped_by, replayed })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assessment(objective: f64) -> Assessment {
        Assessment {
            values: vec![],
            objective,
            feasible: objective < INFEASIBLE,
            cost: objective,
            violation: 0.0,
            infeasible_seeds: 0,
            seeds: 1,
            velocity_settling_mean: 0.0,
            velocity_settling_worst: 0.0,
            aa_settling_mean: 0.0,
            aa_settling_worst: 0.0,
            control_effort_mean: 0.0,
            min_pair_distance: 0.0,
            max_u: 0.0,
            worst_seed: 0,
            velocity_unsettled: 0,
            aa_unsettled: 0,
            reason: None,
        }
    }

    /// A shifted, scaled sphere with its minimum 0 at `y = (0.3, 0.7, 0.55)`.
    fn sphere(y: &[f64]) -> f64 {
        let c = [0.3, 0.7, 0.55];
        y.iter().zip(c).enumerate().map(|(k, (y, c))| (k as f64 + 1.0) * (reflect(*y) - c).powi(2)).sum()
    }

    fn run_sphere(budget: usize, known: &[Evaluation]) -> Searched {
        search(&[0.5; 3], 8, 7, budget, known, |y| Some(assessment(sphere(y))), |_| {}, || false).unwrap()
    }

    #[test]
    fn cma_es_finds_the_minimum_of_a_sphere_in_the_box() {
        let s = run_sphere(1600, &[]);
        let b = best(&s.rows).unwrap();
        let u: Vec<f64> = b.y.iter().map(|&y| reflect(y)).collect();
        for (u, c) in u.iter().zip([0.3, 0.7, 0.55]) {
            assert!((u - c).abs() < 1e-4, "{u:?}");
        }
        assert!(b.a.objective < 1e-8, "{}", b.a.objective);
    }

    #[test]
    fn a_minimum_on_the_face_of_the_box_is_found_there() {
        // f = (u0 + 1)² + (u1 − 2)²: in [0,1]² the minimum is at the corner (0, 1).
        let f = |y: &[f64]| (reflect(y[0]) + 1.0).powi(2) + (reflect(y[1]) - 2.0).powi(2);
        let s = search(&[0.5, 0.5], 6, 1, 600, &[], |y| Some(assessment(f(y))), |_| {}, || false).unwrap();
        let b = best(&s.rows).unwrap();
        assert!((reflect(b.y[0])).abs() < 1e-3 && (reflect(b.y[1]) - 1.0).abs() < 1e-3, "{:?}", b.y);
    }

    #[test]
    fn the_same_seed_gives_the_same_search_and_a_replay_gives_the_same_rows() {
        let a = run_sphere(160, &[]);
        let b = run_sphere(160, &[]);
        let line = |s: &Searched| s.rows.iter().map(Evaluation::csv).collect::<Vec<_>>();
        assert_eq!(line(&a), line(&b));
        // Resumed from the first 37 rows of a stopped run: the same rows.
        let c = run_sphere(160, &a.rows[..37]);
        assert_eq!(line(&a), line(&c));
        assert_eq!(c.replayed, 37);
        let other = search(&[0.5; 3], 8, 8, 160, &[], |y| Some(assessment(sphere(y))), |_| {}, || false).unwrap();
        assert_ne!(line(&a), line(&other));
    }

    #[test]
    fn a_feasible_point_beats_every_infeasible_one() {
        // Feasible only in a thin slab u0 ∈ [0.9, 0.95]; the cost there rises with u1.
        let f = |y: &[f64]| {
            let (u0, u1) = (reflect(y[0]), reflect(y[1]));
            let v = if (0.9..=0.95).contains(&u0) { 0.0 } else { (u0 - 0.925).abs() };
            skein_scenario::tune::objective(
                &TuneSection::default(),
                &[SeedTerms {
                    cost: 10.0 + u1,
                    velocity_settling_time: 0.0,
                    aa_settling_time: 0.0,
                    control_effort: 0.0,
                    min_pair_distance: 0.0,
                    max_u: 0.0,
                    violation: v,
                }],
            )
        };
        let s = search(&[0.2, 0.2], 6, 3, 300, &[], |y| Some(assessment(f(y))), |_| {}, || false).unwrap();
        let b = best(&s.rows).unwrap();
        assert!(s.rows.iter().any(|r| r.a.feasible));
        assert!(b.a.feasible, "best {:?}", b.a.objective);
        assert!(s.rows.iter().filter(|r| !r.a.feasible).all(|r| r.a.objective > b.a.objective));
    }

    #[test]
    fn the_default_population_is_cma_es_rule() {
        // 4 + ⌊3 ln n⌋: n = 1 → 4, n = 4 → 4 + ⌊4.16⌋ = 8, n = 20 → 4 + ⌊8.99⌋ = 12.
        assert_eq!([1, 4, 20].map(|n| population(None, n).unwrap()), [4, 8, 12]);
        assert_eq!(population(Some(6), 4), Ok(6));
        assert!(population(Some(1), 4).unwrap_err().contains("at least 2"));
    }

    #[test]
    fn ranges_and_keys_are_checked() {
        for (spec, says) in [
            ("gains.a=5..1", "LOW = 5 ≥ HIGH = 1"),
            ("gains.a=1..1", "expected LOW < HIGH"),
            ("gains.a=NaN..2", "expected a finite number"),
            ("gains.a=1-2", "expected LOW..HIGH"),
            ("gains.a", "expected KEY=LOW..HIGH"),
            ("gains.zz=1..2", "gains.zz"),
            ("seed=1..2", "not a parameter"),
        ] {
            let e = parse_param(spec, &[]).unwrap_err().to_string();
            assert!(e.contains(says), "{spec}: {e}");
        }
        let e = parse_param("gains.a=0..2", &["gains.a".into()]).unwrap_err().to_string();
        assert!(e.contains("log scale"), "{e}");
        let p = parse_param("gains.a=1..100", &["gains.a".into()]).unwrap();
        assert!((p.value(0.5) - 10.0).abs() < 1e-12 && (p.unit(10.0) - 0.5).abs() < 1e-12);
        assert_eq!(reflect(1.25), 0.75);
        assert_eq!(reflect(-0.25), 0.25);
        assert_eq!(reflect(2.5), 0.5);
    }
}
