//! # `skein sweep`
//!
//! Runs one scenario over a list of values of one of its keys (and, with
//! `--seeds`, over several seeds), the runs in parallel, and writes one
//! summary row per run:
//!
//! ```text
//! for value in VALUES, for seed in SEEDS:   scenario[KEY] = value, seed = seed  →  run  →  row
//! ```
//!
//! - `KEY` is a dotted path into the scenario TOML (`gains.a`,
//!   `potential.d_a`, `seed`, `alliances.0.offset`; an array index as a
//!   number). It is checked against the validator's schema
//!   ([`crate::keypath::check_key_path`]): an unknown key is an error, a
//!   known optional key the file leaves out is created.
//! - `VALUES` is a comma-separated list of TOML values (`0,0.05,0.1`,
//!   `"sigma","quadratic"`, `[1.0, 2.0],[2.0, 1.0]`; a bare word is a
//!   string) or a range `start:stop:step`, inclusive of `stop` to within
//!   1e-9 steps, each value `start + k·step` rounded to the decimals of
//!   `start` and `step` (so `0:0.3:0.1` gives 0.3, not 0.30000000000000004);
//!   all integers give integers.
//! - Each value is set into the parsed scenario, which is then validated by
//!   [`crate::validate::validate`] exactly as a file is: a wrong type or a
//!   bad value is the validator's error, naming the key and the value. Every
//!   point is validated before any run starts; one bad point runs none. Each
//!   run starts from the model its validation built.
//!
//! Each run is [`crate::run::run_summary`], the computation of `skein run`
//! with nothing written but its summary. Runs are spread over `--threads`
//! workers (default: all cores), each run inside a one-thread rayon pool,
//! so its summary is the one `skein run --threads 1` gives, to the bit
//! (but for the wall time). Rows come out in the order of the values, then
//! the seeds, whatever the order the runs finish in.
//!
//! Output folder: `--out DIR`, or by default a fresh `out/<name>-sweep/<stamp>`
//! with `out/<name>-sweep/latest` pointing at it; staged and published as
//! `skein run` does, by the rules of [`crate::outdir`] (nothing replaced but,
//! with `force`, a folder skein wrote):
//!
//! - `sweep.csv`: [`CSV_HEADER`] with the key's name first, one row per run,
//!   streamed in order as the runs finish;
//! - `sweep.json`: the same rows ([`Row`]), the key, the values, the seeds,
//!   the SHA-256 of the scenario's text and the sweep's status;
//! - `scenario.toml`: the scenario text the sweep started from;
//! - `.skein-output.json`: the folder's marker ([`crate::outdir::Marker`]).
//!
//! A run that fails (non-finite state, step size below its floor) is a row
//! with status `failed` and its reason, not the end of the sweep. SIGINT or
//! SIGTERM stop the runs in progress and start no more; the finished rows are
//! published and `sweep.json` says `"status": "interrupted"`.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{BufWriter, IsTerminal, Write};
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde::Serialize;

use std::sync::Mutex;

use crate::keypath::{PathSegment, check_key_path, display_key_path, parse_key_path, set_path};
use crate::outdir::{Marker, Staging, Target, io_failure};
use crate::run::{Summary, run_summary_built, stop_on_signals, stop_requested};
use crate::scenario::{BuiltModel, Scenario, sha256_hex};
use crate::validate::{Diagnostic, Severity, ValidateOptions, validate};

/// The most runs one sweep may have (values × seeds).
pub const MAX_RUNS: usize = 1_000_000;

/// The columns of `sweep.csv` after the swept key's.
pub const CSV_HEADER: &str = "seed,status,t_reached,final_max_velocity_error,final_aa_position_error,final_formation_error_max,min_pair_distance,collision_count,min_obstacle_clearance,lambda_min_La_min,wall_time_ms,reason";

/// What to sweep and where to write it.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The key path (`--param`).
    pub param: String,
    /// The values (`--values`): a list or `start:stop:step`.
    pub values: String,
    /// The seeds (`--seeds`): `A..B`, `A..=B` or a list; none: the scenario's seed.
    pub seeds: Option<String>,
    /// Output folder (default: a fresh `out/<name>-sweep/<stamp>`).
    pub out: Option<PathBuf>,
    /// Replace an existing output folder that skein wrote.
    pub force: bool,
    /// Print `sweep.json` to stdout instead of the table.
    pub json: bool,
}

/// One run of a sweep: a row of `sweep.csv` and `sweep.json`. The figures
/// are the fields of the same name of the run's `summary.json`
/// ([`Summary`]); NaN (null in JSON) where a run could not start.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The swept key's value.
    pub value: toml::Value,
    /// The seed the run used.
    pub seed: u64,
    /// `ok` or `failed` (`interrupted` runs are not rows).
    pub status: &'static str,
    /// Why the run failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Time reached.
    pub t_reached: f64,
    /// `max_i |v_i − v_l|` at the last sample.
    pub final_max_velocity_error: f64,
    /// `max_a |x_AA − (x_l + c_a)|` at the last sample (the largest over alliances).
    pub final_aa_position_error: f64,
    /// The largest over alliances of `final_formation_error` (null: none defined).
    pub final_formation_error_max: Option<f64>,
    /// Smallest pair distance over all samples.
    pub min_pair_distance: f64,
    /// Number of collisions.
    pub collision_count: usize,
    /// Smallest obstacle clearance over all samples (null without obstacles).
    pub min_obstacle_clearance: Option<f64>,
    /// `λ_m = min_t λ_min(La(t))` (null above 2000 agents).
    #[serde(rename = "lambda_min_La_min")]
    pub lambda_min_la_min: Option<f64>,
    /// Wall time of the simulation (ms), as `summary.json`'s `wall_time_s`.
    pub wall_time_ms: f64,
}

impl Row {
    fn new(value: toml::Value, seed: u64, s: &Summary) -> Self {
        Self {
            value,
            seed,
            status: s.status,
            reason: s.reason.clone(),
            t_reached: s.t_reached,
            final_max_velocity_error: s.final_max_velocity_error,
            final_aa_position_error: s.final_aa_position_error,
            final_formation_error_max: s.final_formation_error.iter().flatten().copied().reduce(f64::max),
            min_pair_distance: s.min_pair_distance,
            collision_count: s.collision_count,
            min_obstacle_clearance: s.min_obstacle_clearance,
            lambda_min_la_min: s.lambda_min_la_min,
            wall_time_ms: s.wall_time_s * 1e3,
        }
    }

    /// A run that ended in an error before its simulation.
    fn error(value: toml::Value, seed: u64, reason: String) -> Self {
        Self {
            value,
            seed,
            status: "failed",
            reason: Some(reason),
            t_reached: f64::NAN,
            final_max_velocity_error: f64::NAN,
            final_aa_position_error: f64::NAN,
            final_formation_error_max: None,
            min_pair_distance: f64::NAN,
            collision_count: 0,
            min_obstacle_clearance: None,
            lambda_min_la_min: None,
            wall_time_ms: f64::NAN,
        }
    }

    /// The CSV line, without its newline.
    pub fn csv(&self) -> String {
        let opt = |x: Option<f64>| x.map_or_else(String::new, |x| x.to_string());
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            csv_field(&value_text(&self.value)),
            self.seed,
            self.status,
            self.t_reached,
            self.final_max_velocity_error,
            self.final_aa_position_error,
            opt(self.final_formation_error_max),
            self.min_pair_distance,
            self.collision_count,
            opt(self.min_obstacle_clearance),
            opt(self.lambda_min_la_min),
            self.wall_time_ms,
            csv_field(self.reason.as_deref().unwrap_or("")),
        )
    }
}

/// `sweep.json`.
#[derive(Debug, Serialize)]
pub struct SweepFile<'a> {
    /// `ok` (every run ended) or `interrupted`.
    pub status: &'static str,
    /// Why the sweep stopped early.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// skein's version.
    pub skein_version: &'static str,
    /// Scenario name.
    pub name: &'a str,
    /// Where the scenario came from (a path or `preset NAME`).
    pub scenario: &'a str,
    /// SHA-256 of the scenario's text before any value was set (lowercase hex).
    pub scenario_sha256: String,
    /// The swept key, as the validator writes it.
    pub param: String,
    /// Its values, in order.
    pub values: &'a [toml::Value],
    /// The seeds (null: each run used the scenario's seed).
    pub seeds: Option<&'a [u64]>,
    /// Runs planned (values × seeds).
    pub runs: usize,
    /// Runs that ended (rows).
    pub finished: usize,
    /// Finished runs whose status is `failed`.
    pub failed: usize,
    /// Worker threads.
    pub threads: usize,
    /// Wall time of the whole sweep (s).
    pub wall_time_s: f64,
    /// One per finished run, by value then seed.
    pub rows: &'a [Row],
}

/// A swept key's value as text: a string as itself, anything else as TOML.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

pub use skein_tune::csv_field;

/// Splits at the commas outside brackets, braces and quotes.
fn split_top_level(list: &str) -> Vec<&str> {
    let (mut depth, mut quote, mut start) = (0i32, None::<char>, 0);
    let mut parts = Vec::new();
    for (i, c) in list.char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                parts.push(&list[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&list[start..]);
    parts
}

/// One item of a value list: a TOML value, else a number as Rust reads it
/// (`.5`), else the item as a string.
fn parse_item(item: &str) -> toml::Value {
    if let Ok(mut t) = toml::from_str::<toml::Table>(&format!("v = {item}"))
        && let Some(v) = t.remove("v")
    {
        return v;
    }
    match item.parse::<f64>() {
        Ok(x) => toml::Value::Float(x),
        Err(_) => toml::Value::String(item.to_string()),
    }
}

/// Decimal places of a number as written (`0.05` → 2, `2.5e-4` → 5, `3` → 0).
fn decimals(s: &str) -> i32 {
    let (mantissa, exp) = match s.find(['e', 'E']) {
        Some(i) => (&s[..i], s[i + 1..].parse::<i32>().unwrap_or(0)),
        None => (s, 0),
    };
    let frac = mantissa.split_once('.').map_or(0, |(_, f)| f.len() as i32);
    (frac - exp).max(0)
}

/// `start:stop:step`, inclusive of `stop` within 1e-9 steps.
fn parse_range(list: &str, parts: &[&str]) -> Result<Vec<toml::Value>> {
    let [a, b, c] = parts else {
        bail!("--values: found {list:?}, expected a range start:stop:step of three numbers");
    };
    if let (Ok(start), Ok(stop), Ok(step)) = (a.parse::<i64>(), b.parse::<i64>(), c.parse::<i64>()) {
        if step <= 0 {
            bail!("--values: found the step {step} in {list:?}, expected a step > 0");
        }
        if stop < start {
            bail!("--values: found stop {stop} below start {start} in {list:?}, expected start ≤ stop");
        }
        let n = ((stop - start) / step) as usize + 1;
        if n > MAX_RUNS {
            bail!("--values: found {n} values in {list:?}, expected at most {MAX_RUNS}");
        }
        return Ok((0..n as i64).map(|k| toml::Value::Integer(start + k * step)).collect());
    }
    let number = |s: &str, what: &str| -> Result<f64> {
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => bail!("--values: found {what} {s:?} in {list:?}, expected a finite number (start:stop:step)"),
        }
    };
    let (start, stop, step) = (number(a, "start")?, number(b, "stop")?, number(c, "step")?);
    if step <= 0.0 {
        bail!("--values: found the step {step} in {list:?}, expected a step > 0");
    }
    if stop < start {
        bail!("--values: found stop {stop} below start {start} in {list:?}, expected start ≤ stop");
    }
    let span = ((stop - start) / step + 1e-9).floor();
    if span + 1.0 > MAX_RUNS as f64 {
        bail!("--values: found {} values in {list:?}, expected at most {MAX_RUNS}", span + 1.0);
    }
    let places = decimals(a).max(decimals(c));
    let round = |x: f64| if places <= 15 { format!("{x:.*}", places as usize).parse().unwrap_or(x) } else { x };
    Ok((0..=span as usize).map(|k| toml::Value::Float(round(start + k as f64 * step))).collect())
}

/// Parses `--values`: a comma-separated list of TOML values or `start:stop:step`.
pub fn parse_values(list: &str) -> Result<Vec<toml::Value>> {
    let list = list.trim();
    if list.is_empty() {
        bail!("--values: found an empty list, expected values separated by commas or start:stop:step");
    }
    let items = split_top_level(list);
    if items.len() == 1 && !list.contains(['"', '\'', '[', '{']) && list.contains(':') {
        return parse_range(list, &list.split(':').map(str::trim).collect::<Vec<_>>());
    }
    if items.len() > MAX_RUNS {
        bail!("--values: found {} values, expected at most {MAX_RUNS}", items.len());
    }
    items
        .iter()
        .enumerate()
        .map(|(k, item)| {
            let item = item.trim();
            if item.is_empty() {
                bail!("--values: value {} of {list:?} is empty, expected a value between the commas", k + 1);
            }
            Ok(parse_item(item))
        })
        .collect()
}

/// Parses `--seeds`: `A..B` (B excluded), `A..=B` or a comma-separated list.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let t = text.trim();
    let whole = |s: &str| -> Result<u64> {
        s.trim().parse::<u64>().map_err(|_| {
            anyhow::anyhow!("--seeds: found {s:?} in {text:?}, expected whole numbers ≥ 0 (A..B, A..=B or A,B,C)")
        })
    };
    let seeds: Vec<u64> = if let Some((a, b)) = t.split_once("..=") {
        let (a, b) = (whole(a)?, whole(b)?);
        if b < a {
            bail!("--seeds: {t} is empty, expected A..=B with A ≤ B");
        }
        if b - a >= MAX_RUNS as u64 {
            bail!("--seeds: found {} seeds in {t}, expected at most {MAX_RUNS}", (b - a).saturating_add(1));
        }
        (a..=b).collect()
    } else if let Some((a, b)) = t.split_once("..") {
        let (a, b) = (whole(a)?, whole(b)?);
        if b <= a {
            bail!("--seeds: {t} is empty, expected A..B with A < B (B is left out)");
        }
        if b - a > MAX_RUNS as u64 {
            bail!("--seeds: found {} seeds in {t}, expected at most {MAX_RUNS}", b - a);
        }
        (a..b).collect()
    } else {
        if t.is_empty() {
            bail!("--seeds: found an empty list, expected A..B, A..=B or A,B,C");
        }
        t.split(',').map(whole).collect::<Result<_>>()?
    };
    Ok(seeds)
}

/// One run to do.
struct Point {
    value: toml::Value,
    scenario: Scenario,
    /// The model the validation built, taken by the run.
    built: Mutex<Option<BuiltModel>>,
}

/// Every point of the sweep, validated, and every diagnostic (the points
/// are only good when none is an error).
fn plan(
    text: &str,
    origin: &str,
    path: &[PathSegment],
    values: &[toml::Value],
    seeds: Option<&[u64]>,
) -> Result<(Vec<Point>, Vec<Diagnostic>)> {
    let base: toml::Table = toml::from_str(text).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
    let key = display_key_path(path);
    let mut points = Vec::with_capacity(values.len() * seeds.map_or(1, <[u64]>::len));
    let mut diagnostics = Vec::new();
    for value in values {
        let mut table = base.clone();
        let label = format!("{origin} with {key} = {value}");
        if let Err(message) = set_path(&mut table, path, value.clone()) {
            diagnostics.push(Diagnostic::error(&label, &key, message));
            continue;
        }
        let edited = toml::to_string(&table).with_context(|| format!("{label}: writing the edited scenario"))?;
        let runs: Vec<Option<u64>> = seeds.map_or_else(|| vec![None], |s| s.iter().copied().map(Some).collect());
        for seed in runs {
            let label = seed.map_or_else(|| label.clone(), |s| format!("{label}, seed {s}"));
            // No trajectory is written, so the output-size guard does not apply.
            let v = validate(&edited, &label, &ValidateOptions { strict: false, allow_large: true, seed });
            let bad = v.errors() > 0;
            // Lines and columns would point into the edited text, which no one sees.
            diagnostics.extend(v.diagnostics.into_iter().map(|d| Diagnostic { position: None, ..d }));
            match (v.scenario, v.built) {
                (Some(mut s), Some(built)) if !bad => {
                    s.sha256 = sha256_hex(&edited);
                    points.push(Point { value: value.clone(), scenario: s, built: Mutex::new(Some(built)) });
                }
                // The remaining seeds would repeat the value's errors.
                _ => break,
            }
        }
    }
    Ok((points, diagnostics))
}

/// Runs the points on `threads` workers, each run in a one-thread rayon
/// pool; `done(index, row)` is called on the calling thread as each run ends
/// (`None`: interrupted).
fn run_points(points: &[Point], threads: usize, mut done: impl FnMut(usize, Option<Row>)) -> Result<()> {
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<(usize, Option<Row>)>();
    std::thread::scope(|scope| -> Result<()> {
        let mut workers = Vec::with_capacity(threads);
        for _ in 0..threads {
            let tx = tx.clone();
            let next = &next;
            // Not a par_iter over the points: a rayon worker that waits on
            // another pool's `install` runs more of its own pool's jobs
            // meanwhile, so two runs would share one worker's core.
            workers.push(scope.spawn(move || -> Result<()> {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .use_current_thread()
                    .build()
                    .context("starting a sweep worker")?;
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= points.len() || stop_requested() {
                        return Ok(());
                    }
                    let p = &points[k];
                    // A panic would be a bug of skein's; it still ends one run, not the sweep.
                    let built = p.built.lock().ok().and_then(|mut b| b.take());
                    let run = || match built {
                        Some(b) => run_summary_built(&p.scenario, b),
                        None => crate::run::run_summary(&p.scenario),
                    };
                    let ran = std::panic::catch_unwind(AssertUnwindSafe(|| pool.install(run)));
                    let row = match ran {
                        Ok(Ok(s)) if s.status == "interrupted" => None,
                        Ok(Ok(s)) => Some(Row::new(p.value.clone(), s.seed, &s)),
                        Ok(Err(e)) => Some(Row::error(p.value.clone(), p.scenario.seed, format!("{e:#}"))),
                        Err(_) => Some(Row::error(p.value.clone(), p.scenario.seed, "skein panicked (a bug)".into())),
                    };
                    if tx.send((k, row)).is_err() {
                        return Ok(());
                    }
                }
            }));
        }
        drop(tx);
        for (k, row) in rx {
            done(k, row);
        }
        for w in workers {
            w.join().map_err(|_| anyhow::anyhow!("a sweep worker panicked"))??;
        }
        Ok(())
    })
}

/// The table printed after a sweep.
pub fn format_table(key: &str, rows: &[Row]) -> String {
    let head = [
        key, "seed", "status", "t", "vel err", "AA err", "form err", "min dist", "coll", "obst clr", "λm(La)",
        "wall ms",
    ];
    let opt = |x: Option<f64>, p: usize| x.map_or_else(|| "-".to_string(), |x| format!("{x:.p$}"));
    let cells: Vec<[String; 12]> = rows
        .iter()
        .map(|r| {
            [
                value_text(&r.value),
                r.seed.to_string(),
                r.status.to_string(),
                format!("{}", r.t_reached),
                format!("{:.3e}", r.final_max_velocity_error),
                format!("{:.3e}", r.final_aa_position_error),
                r.final_formation_error_max.map_or_else(|| "-".into(), |x| format!("{x:.3e}")),
                format!("{:.4}", r.min_pair_distance),
                r.collision_count.to_string(),
                opt(r.min_obstacle_clearance, 4),
                opt(r.lambda_min_la_min, 4),
                format!("{:.1}", r.wall_time_ms),
            ]
        })
        .collect();
    let mut width: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for c in &cells {
        for (w, s) in width.iter_mut().zip(c) {
            *w = (*w).max(s.chars().count());
        }
    }
    let line = |c: &[&str]| {
        let mut s = String::new();
        for (k, (cell, w)) in c.iter().zip(&width).enumerate() {
            let pad = w - cell.chars().count();
            // The key's values and the status left-aligned, numbers right.
            if k == 0 || k == 2 {
                s.push_str(cell);
                s.push_str(&" ".repeat(pad));
            } else {
                s.push_str(&" ".repeat(pad));
                s.push_str(cell);
            }
            s.push_str("  ");
        }
        s.trim_end().to_string() + "\n"
    };
    let mut out = line(&head);
    for c in &cells {
        out += &line(&c.iter().map(String::as_str).collect::<Vec<_>>());
    }
    for r in rows.iter().filter(|r| r.reason.is_some()) {
        out += &format!("{key} = {}, seed {}: {}\n", value_text(&r.value), r.seed, r.reason.as_deref().unwrap_or(""));
    }
    out
}

/// `skein sweep`: checks the key and every point, runs them and writes the
/// output folder. Exit status 0 when every run is `ok`, 1 when some run
/// failed or the sweep was interrupted, 2 for bad input (nothing written),
/// 3 ([`EXIT_IO`](crate::outdir::EXIT_IO)) when the output folder was taken during the sweep (the
/// result is kept beside it) or the file system refused a write.
pub fn sweep(text: &str, origin: &str, opts: &SweepOptions) -> Result<ExitCode> {
    let path = parse_key_path(&opts.param).map_err(|e| anyhow::anyhow!("--param {:?}: {e}", opts.param))?;
    let key = display_key_path(&path);
    check_key_path(&path).map_err(|e| anyhow::anyhow!("--param {key}: {e}"))?;
    let values = parse_values(&opts.values)?;
    let seeds = opts.seeds.as_deref().map(parse_seeds).transpose()?;
    if seeds.is_some() && key == "seed" {
        bail!("--param seed and --seeds both set the seed: pass one of them");
    }
    let runs = values.len() * seeds.as_ref().map_or(1, Vec::len);
    if runs > MAX_RUNS {
        bail!("found {runs} runs (values × seeds), expected at most {MAX_RUNS}");
    }
    let (points, diagnostics) = plan(text, origin, &path, &values, seeds.as_deref())?;
    for d in &diagnostics {
        eprintln!("{d}");
    }
    let bad = diagnostics.iter().filter(|d| d.severity == Severity::Error).count();
    if bad > 0 {
        eprintln!("{origin}: {bad} error{} in the sweep over {key}; no run was started", plural(bad));
        return Ok(ExitCode::from(2));
    }
    let name = points[0].scenario.name.clone();
    let target = Target::new(opts.out.clone(), opts.force, PathBuf::from("out").join(format!("{name}-sweep")));
    stop_on_signals().context("installing the SIGINT/SIGTERM handlers")?;
    let threads = rayon::current_num_threads().min(points.len()).max(1);
    let staging = Staging::begin(&target, &Marker::now("sweep", &name, &sha256_hex(text)))?;
    let Written { rows, interrupted, wall_time_s } = match run_into(staging.dir(), text, &key, &points, threads) {
        Ok(w) => w,
        Err(e) => {
            staging.discard();
            return Err(e);
        }
    };
    let failed = rows.iter().filter(|r| r.status != "ok").count();
    let reason = interrupted.then(|| {
        format!(
            "interrupted by SIGINT or SIGTERM: {} of {} runs finished, the rest were stopped or not started",
            rows.len(),
            points.len()
        )
    });
    let file = SweepFile {
        status: if interrupted { "interrupted" } else { "ok" },
        reason: reason.clone(),
        skein_version: env!("CARGO_PKG_VERSION"),
        name: &name,
        scenario: origin,
        scenario_sha256: sha256_hex(text),
        param: key.clone(),
        values: &values,
        seeds: seeds.as_deref(),
        runs: points.len(),
        finished: rows.len(),
        failed,
        threads,
        wall_time_s,
        rows: &rows,
    };
    let json = serde_json::to_string_pretty(&file)? + "\n";
    if let Err(e) = fs::write(staging.dir().join("sweep.json"), &json) {
        staging.discard();
        return Err(io_failure(e, "writing sweep.json"));
    }
    let placed = staging.publish()?;
    let out = placed.path();

    let mut stdout = std::io::stdout().lock();
    // A closed pipe (`skein sweep … | head`) is the reader being done.
    let _ = if opts.json {
        write!(stdout, "{json}")
    } else {
        let busy: f64 = rows.iter().map(|r| r.wall_time_ms).filter(|x| x.is_finite()).sum::<f64>() / 1e3;
        write!(
            stdout,
            "{name}: sweep over {key}, {} runs on {threads} thread{}\n{}{}{} ok, {failed} failed; {wall_time_s:.3} s wall, {busy:.3} s in the runs\n  output: {}\n",
            points.len(),
            plural(threads),
            format_table(&key, &rows),
            reason.map(|r| format!("INTERRUPTED: {r}\n")).unwrap_or_default(),
            rows.len() - failed,
            out.display(),
        )
    };
    if let Some(code) = placed.report_kept("sweep") {
        return Ok(code);
    }
    Ok(if interrupted || failed > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// What [`run_into`] leaves.
struct Written {
    rows: Vec<Row>,
    interrupted: bool,
    wall_time_s: f64,
}

/// Runs the points, streaming `sweep.csv` into `dir` in order.
fn run_into(dir: &Path, text: &str, key: &str, points: &[Point], threads: usize) -> Result<Written> {
    fs::write(dir.join("scenario.toml"), text).map_err(|e| io_failure(e, "writing scenario.toml"))?;
    let path = dir.join("sweep.csv");
    let file = File::create(&path).map_err(|e| io_failure(e, format!("creating {}", path.display())))?;
    let mut csv = BufWriter::new(file);
    writeln!(csv, "{},{CSV_HEADER}", csv_field(key))
        .and_then(|()| csv.flush())
        .map_err(|e| io_failure(e, "writing sweep.csv"))?;
    let progress = std::io::stderr().is_terminal();
    let mut pending: BTreeMap<usize, Option<Row>> = BTreeMap::new();
    let mut rows = Vec::with_capacity(points.len());
    let (mut written, mut ended, mut interrupted) = (0, 0, false);
    let mut io: std::io::Result<()> = Ok(());
    let start = Instant::now();
    run_points(points, threads, |k, row| {
        ended += 1;
        interrupted |= row.is_none();
        pending.insert(k, row);
        // Rows in point order: write each as soon as every earlier one has ended.
        while let Some(row) = pending.remove(&written) {
            written += 1;
            if let Some(row) = row {
                if io.is_ok() {
                    io = writeln!(csv, "{}", row.csv()).and_then(|()| csv.flush());
                }
                rows.push(row);
            }
        }
        if progress {
            eprint!("\r{ended}/{} runs", points.len());
        }
    })?;
    let wall_time_s = start.elapsed().as_secs_f64();
    if progress {
        eprint!("\r\x1b[2K");
    }
    // Interrupted: the runs after a stopped one that did finish.
    for (_, row) in pending {
        if let Some(row) = row {
            if io.is_ok() {
                io = writeln!(csv, "{}", row.csv());
            }
            rows.push(row);
        }
    }
    io.and_then(|()| csv.flush()).map_err(|e| io_failure(e, "writing sweep.csv"))?;
    let interrupted = interrupted || ended < points.len();
    Ok(Written { rows, interrupted, wall_time_s })
}

#[cfg(test)]
mod tests {
    use super::*;
    use toml::Value::{Float, Integer};

    fn floats(v: &[toml::Value]) -> Vec<f64> {
        v.iter().map(|x| x.as_float().unwrap_or_else(|| panic!("{x} is not a float"))).collect()
    }

    #[test]
    fn lists_hold_toml_values_and_bare_words() {
        let v = parse_values(" 0, 0.05 ,1e-3,true, sigma,\"a,b\", [1.0, 2.0],.5").unwrap();
        let want = vec![
            Integer(0),
            Float(0.05),
            Float(0.001),
            toml::Value::Boolean(true),
            toml::Value::String("sigma".into()),
            toml::Value::String("a,b".into()),
            toml::Value::Array(vec![Float(1.0), Float(2.0)]),
            Float(0.5),
        ];
        assert_eq!(v, want);
        assert!(parse_values("").unwrap_err().to_string().contains("empty list"));
        assert!(parse_values("1,,2").unwrap_err().to_string().contains("value 2 of"));
    }

    #[test]
    fn ranges_include_stop_and_round_to_the_written_decimals() {
        // 0.1 + 0.2 is 0.30000000000000004; the range gives the literal 0.3.
        assert_eq!(floats(&parse_values("0:0.3:0.1").unwrap()), vec![0.0, 0.1, 0.2, 0.3]);
        assert_eq!(floats(&parse_values("0.5:1.5:0.25").unwrap()), vec![0.5, 0.75, 1.0, 1.25, 1.5]);
        assert_eq!(floats(&parse_values("1e-3:3e-3:1e-3").unwrap()), vec![0.001, 0.002, 0.003]);
        // stop not on the grid: the last value below it.
        assert_eq!(floats(&parse_values("0:1:0.4").unwrap()), vec![0.0, 0.4, 0.8]);
        assert_eq!(parse_values("0:10:5").unwrap(), vec![Integer(0), Integer(5), Integer(10)]);
        assert_eq!(parse_values("2:2:1").unwrap(), vec![Integer(2)]);
        for (bad, says) in [
            ("0:1:0", "expected a step > 0"),
            ("0:1:-0.5", "expected a step > 0"),
            ("1:0:0.1", "below start"),
            ("a:1:0.1", "expected a finite number"),
            ("0:1", "three numbers"),
            ("0:1e9:1e-3", "expected at most"),
        ] {
            let e = parse_values(bad).unwrap_err().to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn decimals_count_the_exponent() {
        assert_eq!(decimals("0.05"), 2);
        assert_eq!(decimals("2.5e-4"), 5);
        assert_eq!(decimals("3"), 0);
        assert_eq!(decimals("1.5e2"), 0);
    }

    #[test]
    fn seeds_are_ranges_or_lists() {
        assert_eq!(parse_seeds("0..3").unwrap(), vec![0, 1, 2]);
        assert_eq!(parse_seeds("2..=4").unwrap(), vec![2, 3, 4]);
        assert_eq!(parse_seeds("7, 1,9").unwrap(), vec![7, 1, 9]);
        assert!(parse_seeds("3..3").unwrap_err().to_string().contains("is empty"));
        assert!(parse_seeds("-1..3").unwrap_err().to_string().contains("whole numbers"));
        assert!(parse_seeds("").unwrap_err().to_string().contains("empty"));
    }

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("plain"), "plain");
        assert_eq!(csv_field("a, b"), "\"a, b\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(value_text(&toml::Value::String("sigma".into())), "sigma");
        assert_eq!(value_text(&toml::Value::Array(vec![Float(1.0), Integer(2)])), "[1.0, 2]");
    }
}
