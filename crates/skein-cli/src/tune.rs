//! # `skein tune`
//!
//! Finds the values of some scenario keys that minimise the tuning
//! objective of [`skein_scenario::tune`] (settling times and control effort
//! under constraints that must hold on every seed) with CMA-ES (Hansen's
//! covariance matrix adaptation evolution strategy, the `cmaes` crate):
//!
//! ```text
//! --param KEY=LOW..HIGH …  →  u ∈ [0,1]ⁿ  →  x_k = LOW + u_k·(HIGH − LOW)   (--log KEY: LOW·(HIGH/LOW)^u_k)
//! objective(u) = the tuning objective of the runs at x over --seeds
//! ```
//!
//! - The search itself is [`skein_tune`] (shared with the Python package):
//!   keys are key paths as `skein sweep --param` takes them
//!   ([`crate::keypath`]); each point is set into the parsed scenario and
//!   validated as a file is, then run once per seed.
//! - CMA-ES searches the unbounded space; a candidate `y` is mapped into the
//!   box by reflection at its faces (`u = mirror(y)`, [`skein_tune::reflect`]), so every
//!   evaluated point lies in the box and no penalty for leaving it is
//!   needed. The search starts at the scenario's own values (the middle of
//!   a range that does not hold them) with step size [`skein_tune::SIGMA0`] in `u`.
//! - Deterministic: CMA-ES draws from `--tune-seed`; a generation's points are
//!   evaluated in parallel (rayon, `--threads`), each over its seeds in
//!   parallel, and collected in the order they were drawn, so the result does
//!   not depend on the number of threads. Rows of a generation are written
//!   in a fixed order: by objective, then by the candidate's coordinates.
//! - Budget: `--budget N` evaluations (points), rounded up to whole
//!   generations of `--population` points (default `4 + ⌊3 ln n⌋`); CMA-ES's
//!   own stopping rules may end it earlier.
//! - Resume: `tune.csv` holds every evaluated candidate's coordinates `y`
//!   to the bit. `--resume DIR` runs the same CMA-ES again from the same
//!   seed and takes the objective of each candidate found in the table
//!   instead of running it, so it replays the interrupted tune exactly and
//!   goes on from where it stopped: the result is the uninterrupted one.
//!
//! Output folder (`--out DIR`, or a fresh `out/<name>-tune/<stamp>`; by the
//! rules of [`crate::outdir`]; `--resume DIR` writes DIR again):
//! `tune.csv` (every evaluation), `tune.json` (the best point, the baseline
//! and both on the fresh `--test-seeds`), `best.toml` (the scenario with the
//! best values), `best/` (a `skein run` of it), `scenario.toml` and
//! `plots/objective.{png,svg}`. SIGINT or SIGTERM stop the runs in progress
//! (a point with a stopped run is left out of the table) and start no more;
//! the table so far is published and `tune.json` says `"status":
//! "interrupted"`.

use std::fs::{self, File};
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use serde::Serialize;
use serde_json::Value;
use skein_scenario::tune::TuneSection;
pub use skein_tune::{
    Assessment, CSV_TERMS, DEFAULT_TEST_SEEDS, Evaluation, MAX_BUDGET, Param, Problem, SIGMA0, Searched, best,
    csv_header, parse_param, read_csv, reflect, search,
};

use crate::outdir::{Marker, Staging, Target, io_failure};
use crate::run::{run_to, stop_on_signals, stop_requested};
use crate::scenario::sha256_hex;
use crate::sweep::parse_seeds;
use crate::validate::{ValidateOptions, validate};

/// What to tune and where to write it: the options of `skein tune`.
#[derive(Debug, Clone, clap::Args)]
pub struct TuneOptions {
    /// A key to tune and its range, KEY=LOW..HIGH (gains.a=1..40); repeat for more keys.
    #[arg(long = "param", required = true, allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// Search this tuned key on a log scale (LOW > 0); repeat for more keys.
    #[arg(long)]
    pub log: Vec<String>,
    /// Training seeds: A..B (B left out), A..=B or a list; default: the scenario's seed.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Fresh seeds for the generalisation check (default: the 100 after the largest training seed).
    #[arg(long)]
    pub test_seeds: Option<String>,
    /// Evaluations (points, each over every seed), rounded up to whole generations.
    #[arg(long, default_value_t = 200)]
    pub budget: usize,
    /// Points per generation (default: 4 + ⌊3 ln n⌋ for n keys).
    #[arg(long)]
    pub population: Option<usize>,
    /// Seed of CMA-ES's draws.
    #[arg(long, default_value_t = 0)]
    pub tune_seed: u64,
    /// Output folder (default: a fresh `out/<name>-tune/<stamp>`, with `latest` linking to it).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing `--out` folder, only if skein wrote it.
    #[arg(long, requires = "out")]
    pub force: bool,
    /// Continue the tune in this folder from its tune.csv (written again there unless --out).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Print tune.json instead of the report.
    #[arg(long)]
    pub json: bool,
}

/// A point's figures on the training and the fresh seeds.
#[derive(Debug, Serialize)]
pub struct Figures {
    /// The keys' values.
    pub values: BTreeValues,
    /// Over `--seeds`.
    pub train: Assessment,
    /// Over `--test-seeds` (null: interrupted).
    pub test: Option<Assessment>,
}

/// Key → value, in the keys' order.
pub type BTreeValues = Vec<(String, f64)>;

/// `tune.json`.
#[derive(Debug, Serialize)]
pub struct TuneFile<'a> {
    /// `ok` or `interrupted`.
    pub status: &'static str,
    /// skein's version.
    pub skein_version: &'static str,
    /// Scenario name.
    pub name: &'a str,
    /// Where the scenario came from.
    pub scenario: &'a str,
    /// SHA-256 of the scenario's text.
    pub scenario_sha256: String,
    /// The tuned keys.
    pub params: &'a [Param],
    /// The objective's settings.
    pub objective: &'a TuneSection,
    /// Training seeds.
    pub seeds: &'a [u64],
    /// Fresh seeds of the generalisation check.
    pub test_seeds: &'a [u64],
    /// CMA-ES's seed.
    pub tune_seed: u64,
    /// Points per generation.
    pub population: usize,
    /// Evaluations asked for.
    pub budget: usize,
    /// Evaluations done.
    pub evaluations: usize,
    /// Of them, taken from the resumed table.
    pub replayed: usize,
    /// Generations.
    pub generations: usize,
    /// Why the search stopped.
    pub stopped_by: &'a str,
    /// The best point (null: no evaluation).
    pub best: Option<Figures>,
    /// The scenario's own values.
    pub baseline: Option<Figures>,
    /// Worker threads.
    pub threads: usize,
    /// Wall time (s).
    pub wall_time_s: f64,
}

/// What `tune.json` of an earlier tune must agree on to be resumed.
fn check_resumable(
    dir: &Path,
    sha: &str,
    params: &[Param],
    seeds: &[u64],
    tune_seed: u64,
    population: usize,
) -> Result<()> {
    let path = dir.join("tune.json");
    let text = fs::read_to_string(&path).with_context(|| format!("--resume: reading {}", path.display()))?;
    let v: Value = serde_json::from_str(&text).with_context(|| format!("--resume: {} is not JSON", path.display()))?;
    let same = |what: &str, found: &Value, want: Value| -> Result<()> {
        if *found != want {
            bail!(
                "--resume {}: its tune has {what} {found}, this command {want}: resume with the same command",
                dir.display()
            );
        }
        Ok(())
    };
    same("the scenario SHA-256", &v["scenario_sha256"], Value::from(sha))?;
    same("the keys", &v["params"], serde_json::to_value(params)?)?;
    same("the seeds", &v["seeds"], serde_json::to_value(seeds)?)?;
    same("the tune seed", &v["tune_seed"], Value::from(tune_seed))?;
    same("the population", &v["population"], Value::from(population))?;
    Ok(())
}

/// `skein tune`: checks the input, searches, re-evaluates the best point
/// and the baseline on fresh seeds, writes the output folder. Exit status
/// 0 when done and the best point is feasible, 1 when interrupted or no
/// feasible point was found, 2 for bad input (nothing written), 3 for an
/// output folder taken meanwhile or a refused write.
pub fn tune(text: &str, origin: &str, opts: &TuneOptions) -> Result<ExitCode> {
    if opts.budget == 0 || opts.budget > MAX_BUDGET {
        bail!("--budget: found {}, expected a number of evaluations from 1 to {MAX_BUDGET}", opts.budget);
    }
    let problem = Problem::new(text, origin, &opts.params, &opts.log, stop_requested)?;
    let n = problem.params.len();
    let default_seed = toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| t.get("seed").and_then(toml::Value::as_integer))
        .map_or(0, |s| s.max(0) as u64);
    let seeds = match &opts.seeds {
        Some(s) => parse_seeds(s)?,
        None => vec![default_seed],
    };
    let test_seeds = match &opts.test_seeds {
        Some(s) => {
            parse_seeds(s).map_err(|e| anyhow!("--test-seeds: {}", e.to_string().trim_start_matches("--seeds: ")))?
        }
        None => {
            let from = seeds.iter().max().map_or(0, |m| m + 1);
            (from..from + DEFAULT_TEST_SEEDS as u64).collect()
        }
    };
    if let Some(s) = test_seeds.iter().find(|s| seeds.contains(s)) {
        bail!("--test-seeds: seed {s} is also a training seed, expected fresh seeds the tune never saw");
    }
    let population = skein_tune::population(opts.population, n).map_err(|e| anyhow!("--population: {e}"))?;
    let sha = sha256_hex(text);
    let known = match &opts.resume {
        Some(dir) => {
            check_resumable(dir, &sha, &problem.params, &seeds, opts.tune_seed, population)?;
            read_csv(&dir.join("tune.csv"), &problem.params, seeds.len())?
        }
        None => Vec::new(),
    };
    let name = toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| t.get("name").and_then(|v| v.as_str().map(String::from)))
        .unwrap_or_else(|| "scenario".into());
    let target = match (&opts.resume, &opts.out) {
        (Some(dir), None) => Target::Exact { path: dir.clone(), force: true },
        _ => Target::new(opts.out.clone(), opts.force, PathBuf::from("out").join(format!("{name}-tune"))),
    };
    stop_on_signals().context("installing the SIGINT/SIGTERM handlers")?;
    let staging = Staging::begin(&target, &Marker::now("tune", &name, &sha))?;
    let written = write_into(staging.dir(), text, &problem, &seeds, &test_seeds, population, opts, &known, &sha, &name);
    let (json, status_ok, interrupted) = match written {
        Ok(w) => w,
        Err(e) => {
            staging.discard();
            return Err(e);
        }
    };
    let placed = staging.publish()?;
    let out = placed.path();
    let mut stdout = std::io::stdout().lock();
    let _ = if opts.json {
        write!(stdout, "{json}")
    } else {
        writeln!(stdout, "{}  output: {}", report(&json), out.display())
    };
    if let Some(code) = placed.report_kept("tune") {
        return Ok(code);
    }
    Ok(if interrupted || !status_ok { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

/// The printed report of a `tune.json`.
fn report(json: &str) -> String {
    let v: Value = serde_json::from_str(json).unwrap_or(Value::Null);
    let fmt = |x: &Value| x.as_f64().map_or_else(|| "-".to_string(), |x| format!("{x:.4}"));
    let mut s = format!(
        "{}: tune of {} keys, {} evaluations ({} replayed) in {} generations; stopped by {}\n",
        v["name"].as_str().unwrap_or(""),
        v["params"].as_array().map_or(0, Vec::len),
        v["evaluations"],
        v["replayed"],
        v["generations"],
        v["stopped_by"].as_str().unwrap_or("")
    );
    for which in ["baseline", "best"] {
        let f = &v[which];
        if f.is_null() {
            continue;
        }
        let values: Vec<String> = f["values"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|kv| format!("{} = {}", kv[0].as_str().unwrap_or(""), kv[1]))
            .collect();
        s += &format!("  {which}: {}\n", values.join(", "));
        for set in ["train", "test"] {
            let a = &f[set];
            if a.is_null() {
                continue;
            }
            s += &format!(
                "    {set} ({} seeds): objective {}, feasible {}, {} infeasible seeds, velocity settling mean {} worst {} ({} unsettled), min pair distance {}\n",
                a["seeds"],
                fmt(&a["objective"]),
                a["feasible"],
                a["infeasible_seeds"],
                fmt(&a["velocity_settling_mean"]),
                fmt(&a["velocity_settling_worst"]),
                a["velocity_unsettled"],
                fmt(&a["min_pair_distance"]),
            );
        }
    }
    if v["status"] == "interrupted" {
        s += "INTERRUPTED by SIGINT or SIGTERM: the table so far is kept; --resume DIR goes on\n";
    }
    s
}

/// Searches and writes the folder's files into `dir`; returns `tune.json`'s
/// text, whether the best point is feasible and whether it was interrupted.
fn write_into(
    dir: &Path,
    text: &str,
    problem: &Problem,
    seeds: &[u64],
    test_seeds: &[u64],
    population: usize,
    opts: &TuneOptions,
    known: &[Evaluation],
    sha: &str,
    name: &str,
) -> Result<(String, bool, bool)> {
    let start = Instant::now();
    fs::write(dir.join("scenario.toml"), text).map_err(|e| io_failure(e, "writing scenario.toml"))?;
    let path = dir.join("tune.csv");
    let file = File::create(&path).map_err(|e| io_failure(e, format!("creating {}", path.display())))?;
    let mut csv = BufWriter::new(file);
    writeln!(csv, "{}", csv_header(&problem.params)).map_err(|e| io_failure(e, "writing tune.csv"))?;
    let progress = std::io::stderr().is_terminal();
    let mut io: std::io::Result<()> = Ok(());
    let searched = search(
        &problem.start(),
        population,
        opts.tune_seed,
        opts.budget,
        known,
        |y| problem.assess(&problem.values(y), seeds),
        |e| {
            if io.is_ok() {
                io = writeln!(csv, "{}", e.csv()).and_then(|()| csv.flush());
            }
            if progress {
                eprint!("\rgeneration {}, objective {:.4}", e.generation, e.a.objective);
            }
        },
        stop_requested,
    )?;
    if progress {
        eprint!("\r\x1b[2K");
    }
    io.and_then(|()| csv.flush()).map_err(|e| io_failure(e, "writing tune.csv"))?;
    let Searched { rows, mut interrupted, stopped_by, replayed } = searched;
    let named = |values: &[f64]| problem.params.iter().map(|p| p.key.clone()).zip(values.iter().copied()).collect();
    let best_row = best(&rows);
    // The generalisation check: the best point and the scenario's own values on fresh seeds.
    let mut figures = |values: &[f64], train: Option<Assessment>| -> Option<Figures> {
        let train = match train {
            Some(t) => t,
            None => problem.assess(values, seeds)?,
        };
        let test = if interrupted || stop_requested() { None } else { problem.assess(values, test_seeds) };
        interrupted |= test.is_none();
        Some(Figures { values: named(values), train, test })
    };
    let best_figures = best_row.and_then(|b| figures(&b.a.values, Some(b.a.clone())));
    let baseline_figures =
        if problem.baseline.iter().all(|x| x.is_finite()) { figures(&problem.baseline, None) } else { None };
    if let Some(b) = best_row {
        let edited = problem.edited(&b.a.values).map_err(|e| anyhow!("writing best.toml: {e}"))?;
        let head = format!(
            "# {name} tuned by skein tune: {}\n",
            named(&b.a.values).iter().map(|(k, v)| format!("{k} = {v}")).collect::<Vec<_>>().join(", ")
        );
        fs::write(dir.join("best.toml"), head + &edited).map_err(|e| io_failure(e, "writing best.toml"))?;
        if !interrupted {
            write_best_run(dir, &edited, name)?;
        }
    }
    let feasible = best_figures.as_ref().is_some_and(|f| f.train.feasible);
    let file = TuneFile {
        status: if interrupted { "interrupted" } else { "ok" },
        skein_version: env!("CARGO_PKG_VERSION"),
        name,
        scenario: &problem.origin,
        scenario_sha256: sha.to_string(),
        params: &problem.params,
        objective: &problem.tune,
        seeds,
        test_seeds,
        tune_seed: opts.tune_seed,
        population,
        budget: opts.budget,
        evaluations: rows.len(),
        replayed,
        generations: rows.last().map_or(0, |r| r.generation + 1),
        stopped_by: &stopped_by,
        best: best_figures,
        baseline: baseline_figures,
        threads: rayon::current_num_threads(),
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    let json = serde_json::to_string_pretty(&file)? + "\n";
    fs::write(dir.join("tune.json"), &json).map_err(|e| io_failure(e, "writing tune.json"))?;
    crate::tuneplot::plot_objective(dir).map_err(|e| io_failure(e, "drawing plots/objective"))?;
    Ok((json, feasible, interrupted))
}

/// `best/`: a `skein run` of the tuned scenario at its own seed, with its plots.
fn write_best_run(dir: &Path, edited: &str, name: &str) -> Result<()> {
    let v = validate(
        edited,
        &format!("{name} best.toml"),
        &ValidateOptions { strict: false, allow_large: true, seed: None },
    );
    let (Some(scenario), Some(built)) = (v.scenario, v.built) else {
        bail!("best.toml does not validate");
    };
    let target = Target::Exact { path: dir.join("best"), force: false };
    let (_, placed) = run_to(&scenario, built, &target, true)?;
    crate::plot::plot(placed.path())?;
    Ok(())
}
