//! The `skein` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use skein_cli::analyze::{analyze_built, report, to_json};
use skein_cli::presets::{self, PRESETS};
use skein_cli::run::{RunOptions, describe, run_built, stop_on_signals};
use skein_cli::validate::{ValidateOptions, Validated, validate};

/// `println!` to stdout that takes a closed pipe (`skein … | head`) as
/// the reader being done rather than panicking.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `print!` likewise.
macro_rules! out_raw {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

/// UAV swarm formation control: virtual leader, active agents, alliances.
#[derive(Parser)]
#[command(name = "skein", version, about)]
struct Cli {
    /// Worker threads for the right-hand side (default: all cores). Results
    /// are bit-identical for any number.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario (default: the paper-fig4 preset).
    Run {
        /// Scenario file (TOML, format v1).
        scenario: Option<PathBuf>,
        /// Run a built-in preset instead of a file.
        #[arg(long, conflicts_with = "scenario")]
        preset: Option<String>,
        /// Output folder (default: `out/<name>/`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing output folder.
        #[arg(long)]
        force: bool,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Treat validation warnings (connectivity at t0) as errors.
        #[arg(long)]
        strict: bool,
        /// Allow an estimated output above 4 GB.
        #[arg(long)]
        allow_large: bool,
        /// Print the peak resident memory (VmHWM) at the end, for tests.
        #[arg(long, hide = true)]
        report_peak_rss: bool,
        /// Also write the plots (as `skein plot`).
        #[arg(long)]
        plot: bool,
        /// Also write the viewer (as `skein view`).
        #[arg(long)]
        view: bool,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run a scenario over a list of values of one key (and seeds), in parallel; one summary row per run.
    Sweep {
        /// Scenario file (TOML, format v1).
        scenario: Option<PathBuf>,
        /// Sweep a built-in preset instead of a file (default: paper-fig4).
        #[arg(long, conflicts_with = "scenario")]
        preset: Option<String>,
        /// Scenario key, a dotted path: gains.a, potential.d_a, seed, alliances.0.offset.
        #[arg(long)]
        param: String,
        /// Values: a comma-separated list of TOML values (0,0.05,0.1) or start:stop:step.
        #[arg(long, allow_hyphen_values = true)]
        values: String,
        /// Seeds: A..B (B left out), A..=B or a list; default: the scenario's seed.
        #[arg(long)]
        seeds: Option<String>,
        /// Output folder (default: `out/<name>-sweep/`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing output folder.
        #[arg(long)]
        force: bool,
        /// Print sweep.json instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Plot a run's output folder into OUTDIR/plots/ (PNG and SVG); a sweep folder gives plots/sweep.*.
    Plot {
        /// Output folder of `skein run` or `skein sweep`.
        outdir: PathBuf,
    },
    /// Write OUTDIR/view.html, a self-contained animated viewer of a run.
    View {
        /// Output folder of `skein run`.
        outdir: PathBuf,
    },
    /// Check a scenario file and report every problem in it (exit 2 if any error).
    Validate {
        /// Scenario file (TOML, format v1).
        file: PathBuf,
        /// Treat warnings (connectivity at t0) as errors.
        #[arg(long)]
        strict: bool,
        /// Allow an estimated output above 4 GB.
        #[arg(long)]
        allow_large: bool,
    },
    /// Scale benchmark: N = 10² … max-n agents on 1 and 2 threads.
    Bench {
        /// Largest swarm (powers of ten from 100 up to it).
        #[arg(long, default_value_t = 100_000)]
        max_n: usize,
        /// Agent-steps per row (steps = this / N, between 20 and 2000).
        #[arg(long, default_value_t = 20_000_000)]
        agent_steps: u64,
        /// Largest N whose all-pairs right-hand side is timed for the speed-up.
        #[arg(long, default_value_t = 20_000)]
        all_pairs_max: usize,
        /// Where to write the table as JSON.
        #[arg(long, default_value = "out/bench.json")]
        json: PathBuf,
    },
    /// Analyse a scenario at t0: graph spectra, the theorems' conditions, energy.
    Analyze {
        /// Scenario file (TOML, format v1).
        scenario: Option<PathBuf>,
        /// Analyse a built-in preset instead of a file (default: paper-fig4).
        #[arg(long, conflicts_with = "scenario")]
        preset: Option<String>,
        /// Print the analysis as JSON.
        #[arg(long)]
        json: bool,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
    },
    /// List the built-in presets.
    Presets,
    /// Print a preset as TOML, ready to edit.
    Preset {
        /// Preset name.
        name: String,
    },
    /// Print the reference of every scenario key (Markdown; docs/keys.md).
    Keys,
}

/// The scenario text and where it came from (a path or `preset NAME`).
fn load(scenario: Option<PathBuf>, preset: Option<String>) -> Result<(String, String)> {
    match (scenario, preset) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            Ok((text, path.display().to_string()))
        }
        (None, name) => {
            let name = name.unwrap_or_else(|| PRESETS[0].name.to_string());
            let p = presets::lookup(&name)?;
            Ok((p.toml.to_string(), format!("preset {name}")))
        }
    }
}

/// Validates, prints every diagnostic to stderr; the scenario and its
/// model, or exit status 2.
fn checked(text: &str, origin: &str, opts: &ValidateOptions) -> Result<Validated, ExitCode> {
    let v = validate(text, origin, opts);
    for d in &v.diagnostics {
        eprintln!("{d}");
    }
    let (e, w) = (v.errors(), v.warnings());
    v.into_result().map_err(|_| {
        eprintln!("{origin}: {e} error{}, {w} warning{}", plural(e), plural(w));
        ExitCode::from(2)
    })
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// Peak resident set size of this process in kB (`VmHWM`), where Linux gives it.
fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn report_plots(files: &[PathBuf]) {
    if let Some(dir) = files.first().and_then(|f| f.parent()) {
        out!("  plots: {} files in {}", files.len(), dir.display());
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(threads) = cli.threads {
        if threads == 0 {
            eprintln!("error: --threads: expected at least 1, found 0");
            return ExitCode::from(2);
        }
        // Only fails if a pool exists already, which nothing here creates first.
        let _ = rayon::ThreadPoolBuilder::new().num_threads(threads).build_global();
    }
    let default = Command::Run {
        scenario: None,
        preset: None,
        out: None,
        force: false,
        seed: None,
        strict: false,
        allow_large: false,
        report_peak_rss: false,
        plot: false,
        view: false,
        quiet: false,
    };
    let result = match cli.command.unwrap_or(default) {
        Command::Run {
            scenario,
            preset,
            out,
            force,
            seed,
            strict,
            allow_large,
            report_peak_rss,
            plot,
            view,
            quiet,
        } => (|| {
            let (text, origin) = load(scenario, preset)?;
            let Validated { scenario: s, built, .. } =
                match checked(&text, &origin, &ValidateOptions { strict, allow_large, seed }) {
                    Ok(v) => v,
                    Err(code) => return Ok(code),
                };
            let out = out.unwrap_or_else(|| PathBuf::from("out").join(&s.name));
            stop_on_signals().context("installing the SIGINT/SIGTERM handlers")?;
            let summary = run_built(&s, built, &RunOptions { out: out.clone(), force, quiet })?;
            out!("{}", describe(&summary, &out));
            if plot {
                report_plots(&skein_cli::plot::plot(&out)?);
            }
            if view {
                out!("  viewer: {}", skein_cli::view::view(&out)?.display());
            }
            if report_peak_rss && let Some(kb) = peak_rss_kb() {
                eprintln!("peak RSS: {kb} kB");
            }
            Ok(if summary.status == "ok" { ExitCode::SUCCESS } else { ExitCode::from(1) })
        })(),
        Command::Sweep { scenario, preset, param, values, seeds, out, force, json } => (|| {
            let (text, origin) = load(scenario, preset)?;
            let opts = skein_cli::sweep::SweepOptions { param, values, seeds, out, force, json };
            skein_cli::sweep::sweep(&text, &origin, &opts)
        })(),
        Command::Bench { max_n, agent_steps, all_pairs_max, json } => (|| {
            let mut sizes = Vec::new();
            let mut n = 100;
            while n <= max_n {
                sizes.push(n);
                n *= 10;
            }
            let rows = skein_cli::bench::table(&sizes, agent_steps, all_pairs_max)?;
            out_raw!("{}", skein_cli::bench::format_table(&rows));
            if let Some(dir) = json.parent() {
                std::fs::create_dir_all(dir)?;
            }
            // Written beside, then renamed: an earlier table is never half-overwritten.
            let staging = json.with_extension("json.partial");
            std::fs::write(&staging, serde_json::to_string_pretty(&rows)? + "\n")
                .with_context(|| format!("writing {}", staging.display()))?;
            std::fs::rename(&staging, &json).with_context(|| format!("writing {}", json.display()))?;
            eprintln!("table written to {}", json.display());
            Ok(ExitCode::SUCCESS)
        })(),
        Command::Analyze { scenario, preset, json, seed } => (|| {
            let (text, origin) = load(scenario, preset)?;
            // Analysis reports the connectivity itself, so a cut-off agent is no error here.
            let v = match checked(&text, &origin, &ValidateOptions { strict: false, allow_large: true, seed }) {
                Ok(v) => v,
                Err(code) => return Ok(code),
            };
            let a = analyze_built(&v.scenario, v.built)?;
            if json {
                out!("{}", serde_json::to_string_pretty(&to_json(&a))?);
            } else {
                out_raw!("{}", report(&a));
            }
            Ok(ExitCode::SUCCESS)
        })(),
        Command::Validate { file, strict, allow_large } => (|| {
            let text = std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display()))?;
            let origin = file.display().to_string();
            Ok(match checked(&text, &origin, &ValidateOptions { strict, allow_large, seed: None }) {
                Ok(Validated { scenario: s, .. }) => {
                    let w = s.agent_count();
                    out!("{origin}: valid ({w} agent{}, dim {})", plural(w), s.dim);
                    ExitCode::SUCCESS
                }
                Err(code) => code,
            })
        })(),
        Command::Plot { outdir } => skein_cli::plot::plot(&outdir).map(|files| {
            report_plots(&files);
            ExitCode::SUCCESS
        }),
        Command::View { outdir } => skein_cli::view::view(&outdir).map(|path| {
            out!("viewer: {} (open it in a browser)", path.display());
            ExitCode::SUCCESS
        }),
        Command::Presets => {
            for p in PRESETS {
                out!("{:<16} {}", p.name, p.description);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Preset { name } => presets::lookup(&name).map_err(Into::into).map(|p| {
            out_raw!("{}", p.toml);
            ExitCode::SUCCESS
        }),
        Command::Keys => {
            out_raw!("{}", skein_scenario::schema::reference());
            Ok(ExitCode::SUCCESS)
        }
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
