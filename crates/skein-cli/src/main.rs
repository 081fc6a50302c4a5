//! The `skein` command line.

/// jemalloc instead of the system's allocator, with the `jemalloc` feature:
/// the Verlet lists of a large swarm grow block by block as it gathers, and
/// glibc's malloc keeps what they free in fragments (swarm-1m for 10 s:
/// 1.42 GB of peak memory with glibc's, 1.20–1.24 GB with jemalloc, the same
/// speed; docs/performance.md).
#[cfg(all(unix, feature = "jemalloc"))]
#[global_allocator]
static ALLOCATOR: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use skein_cli::analyze::{analyze_built, report, to_json};
use skein_cli::outdir::{self, EXIT_FAILED, Target};
use skein_cli::presets::{self, PRESETS};
use skein_cli::run::{describe, run_to, stop_on_signals};
use skein_cli::validate::{REPORT_MAX, ValidateOptions, Validated, validate};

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

/// Most worker threads `--threads` accepts. More threads than cores only
/// adds switching; the bound keeps a typo (`--threads 1000000`) from
/// exhausting the machine before anything runs, and is the same on every
/// machine so a script that works on one works on all.
const MAX_THREADS: usize = 1024;

/// The exit statuses, as `--help` shows them.
const EXIT_STATUS_HELP: &str = "\
Exit status:
  0  completed; the result is where the output line says
  1  the run (or a run of the sweep) failed or was interrupted; its output is written, summary.json says why
  2  bad input: scenario, arguments, or an output folder that may not be replaced; nothing was written
  3  output error: the file system refused a write (disk full, read-only, permission), or the output
     folder was taken during the run (the result is then kept beside it, under the name printed)";

/// UAV swarm formation control: virtual leader, active agents, alliances.
#[derive(Parser)]
#[command(name = "skein", version, about, arg_required_else_help = true, after_help = EXIT_STATUS_HELP)]
struct Cli {
    /// `skein --threads N run …`: the same as `skein run --threads N …`.
    #[arg(long, hide = true, value_parser = parse_threads)]
    threads: Option<usize>,
    /// SIMD width of the pair kernel: sse2, avx2 or avx512 (default: the
    /// widest this processor has). Results are bit-identical for every width.
    #[arg(long, global = true, value_parser = parse_simd)]
    simd: Option<skein_core::simd::Level>,
    #[command(subcommand)]
    command: Command,
}

/// `--simd LEVEL`: a level this processor runs.
fn parse_simd(s: &str) -> Result<skein_core::simd::Level, String> {
    use skein_core::simd::{Level, available};
    let names = || available().iter().map(|l| l.as_str()).collect::<Vec<_>>().join(", ");
    let level =
        Level::parse(s).ok_or_else(|| format!("expected sse2, avx2 or avx512 (this processor runs {})", names()))?;
    if !available().contains(&level) {
        return Err(format!("this processor has no {level} (it runs {})", names()));
    }
    Ok(level)
}

/// `--threads`, on the commands that run simulations.
#[derive(clap::Args, Clone, Copy)]
struct Threads {
    /// Worker threads, 1 to 1024 (default: all cores). Results are
    /// bit-identical for any number.
    #[arg(long, value_parser = parse_threads)]
    threads: Option<usize>,
}

/// `--threads N`: a whole number from 1 to [`MAX_THREADS`].
fn parse_threads(s: &str) -> Result<usize, String> {
    let n: usize = s.parse().map_err(|_| format!("expected a whole number of threads from 1 to {MAX_THREADS}"))?;
    if (1..=MAX_THREADS).contains(&n) {
        Ok(n)
    } else {
        Err(format!("expected 1 to {MAX_THREADS} worker threads, found {n}"))
    }
}

/// Sizes rayon's global pool to `threads` (default: all cores). Called only
/// by the commands that run simulations, first, before anything of theirs
/// can start the pool: building a swarm of [`PARALLEL_MIN_AGENTS`] or more
/// (validation included) runs on it, and a pool once started keeps its
/// size.
///
/// [`PARALLEL_MIN_AGENTS`]: skein_core::parallel::PARALLEL_MIN_AGENTS
fn start_pool(threads: Option<usize>) {
    if let Some(threads) = threads {
        // Only fails if a pool exists already, which nothing before this call creates.
        let _ = rayon::ThreadPoolBuilder::new().num_threads(threads).build_global();
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario (default: the paper-fig4 preset).
    #[command(after_help = EXIT_STATUS_HELP)]
    Run {
        /// Scenario file (TOML, format v1).
        scenario: Option<PathBuf>,
        /// Run a built-in preset instead of a file.
        #[arg(long, conflicts_with = "scenario")]
        preset: Option<String>,
        /// Output folder (default: a fresh `out/<name>/<stamp>`, with `out/<name>/latest` linking to it).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing `--out` folder, only if skein wrote it (it holds `.skein-output.json`).
        #[arg(long, requires = "out")]
        force: bool,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        #[command(flatten)]
        threads: Threads,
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
    #[command(after_help = EXIT_STATUS_HELP)]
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
        /// Output folder (default: a fresh `out/<name>-sweep/<stamp>`, with `latest` linking to it).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing `--out` folder, only if skein wrote it (it holds `.skein-output.json`).
        #[arg(long, requires = "out")]
        force: bool,
        /// Print sweep.json instead of the table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        threads: Threads,
    },
    /// Tune scenario keys with CMA-ES against the objective of the tune section over seeds; best.toml, tune.csv, tune.json.
    #[command(after_help = EXIT_STATUS_HELP)]
    Tune {
        /// Scenario file (TOML, format v1).
        scenario: Option<PathBuf>,
        /// Tune a built-in preset instead of a file (default: paper-fig4).
        #[arg(long, conflicts_with = "scenario")]
        preset: Option<String>,
        #[command(flatten)]
        opts: skein_cli::tune::TuneOptions,
        #[command(flatten)]
        threads: Threads,
    },
    /// Plot a run's output folder into OUTDIR/plots/ (PNG and SVG); a sweep folder gives plots/sweep.*.
    Plot {
        /// Output folder of `skein run` or `skein sweep` (`out/<name>` reads `out/<name>/latest`).
        outdir: PathBuf,
    },
    /// Write OUTDIR/view.html, a self-contained animated viewer of a run (2-D or 3-D), or with --gif a video.
    View {
        /// Output folder of `skein run` (`out/<name>` reads `out/<name>/latest`).
        outdir: PathBuf,
        #[command(flatten)]
        video: skein_cli::video::VideoArgs,
    },
    /// Check a scenario file and report every problem in it (exit 2 if any error).
    Validate {
        /// Scenario file (TOML, format v1).
        #[arg(required_unless_present = "preset")]
        file: Option<PathBuf>,
        /// Check a built-in preset instead of a file.
        #[arg(long, conflicts_with = "file")]
        preset: Option<String>,
        /// Override the scenario's seed (the connectivity at t0 depends on it).
        #[arg(long)]
        seed: Option<u64>,
        /// Treat warnings (connectivity at t0) as errors.
        #[arg(long)]
        strict: bool,
        /// Allow an estimated output above 4 GB.
        #[arg(long)]
        allow_large: bool,
    },
    /// Scale benchmark: N = 10² … max-n agents on 1 and 2 threads.
    Bench {
        /// Largest swarm, 100 to 1000000 (powers of ten from 100 up to it).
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
        /// Time only this many threads (default: 1 and 2), 1 to 1024.
        #[arg(long, value_parser = parse_threads)]
        threads: Option<usize>,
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
    /// Remove the staging folders that killed runs left (`.NAME.skein-staging-PID` whose process is gone).
    Clean {
        /// Folders to search, with two levels below each (default: the current folder).
        #[arg(default_value = ".")]
        dirs: Vec<PathBuf>,
    },
    /// Print the reference of every scenario key (Markdown; docs/keys.md).
    Keys,
}

/// The scenario text and where it came from (a path or `preset NAME`).
fn load(scenario: Option<PathBuf>, preset: Option<String>) -> Result<(String, String)> {
    match (scenario, preset) {
        (Some(path), _) => {
            let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
            let origin = path.display().to_string();
            let text = skein_scenario::syntax::decode(bytes, &origin)?;
            Ok((text, origin))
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
    if v.omitted() > 0 {
        let n = v.omitted();
        eprintln!("{origin}: and {n} more problem{} (the first {REPORT_MAX} in file order are listed)", plural(n));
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

/// `dir`, or `dir/latest` when `dir` is a default-layout folder (said on stderr).
fn result_folder(dir: &std::path::Path) -> PathBuf {
    let resolved = outdir::resolve_latest(dir);
    if resolved != dir {
        let target = std::fs::read_link(&resolved).map(|t| t.display().to_string()).unwrap_or_default();
        eprintln!("reading {} (-> {target}), the newest result in {}", resolved.display(), dir.display());
    }
    resolved
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = skein_core::simd::set_level(cli.simd) {
        eprintln!("error: --simd: {e}");
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Run {
            scenario,
            preset,
            out,
            force,
            seed,
            threads,
            strict,
            allow_large,
            report_peak_rss,
            plot,
            view,
            quiet,
        } => (|| {
            start_pool(threads.threads.or(cli.threads));
            let (text, origin) = load(scenario, preset)?;
            let Validated { scenario: s, built, .. } =
                match checked(&text, &origin, &ValidateOptions { strict, allow_large, seed }) {
                    Ok(v) => v,
                    Err(code) => return Ok(code),
                };
            let target = Target::new(out, force, PathBuf::from("out").join(&s.name));
            stop_on_signals().context("installing the SIGINT/SIGTERM handlers")?;
            let (summary, placed) = run_to(&s, built, &target, quiet)?;
            let out = placed.path();
            out!("{}", describe(&summary, out, Some(rayon::current_num_threads())));
            if let Some(code) = placed.report_kept("run") {
                return Ok(code);
            }
            if plot {
                report_plots(&skein_cli::plot::plot(out)?);
            }
            if view {
                out!("  viewer: {}", skein_cli::view::view(out)?.display());
            }
            if report_peak_rss && let Some(kb) = peak_rss_kb() {
                eprintln!("peak RSS: {kb} kB");
            }
            Ok(if summary.status == "ok" { ExitCode::SUCCESS } else { ExitCode::from(EXIT_FAILED) })
        })(),
        Command::Sweep { scenario, preset, param, values, seeds, out, force, json, threads } => (|| {
            start_pool(threads.threads.or(cli.threads));
            let (text, origin) = load(scenario, preset)?;
            let opts = skein_cli::sweep::SweepOptions { param, values, seeds, out, force, json };
            skein_cli::sweep::sweep(&text, &origin, &opts)
        })(),
        Command::Tune { scenario, preset, opts, threads } => (|| {
            start_pool(threads.threads.or(cli.threads));
            let (text, origin) = load(scenario, preset)?;
            skein_cli::tune::tune(&text, &origin, &opts)
        })(),
        Command::Bench { max_n, agent_steps, all_pairs_max, json, threads } => (|| {
            let sizes = skein_cli::bench::sizes(max_n)?;
            let counts = match threads.or(cli.threads) {
                Some(t) => vec![t],
                None => vec![1, 2],
            };
            let rows = skein_cli::bench::table_on(&sizes, &counts, agent_steps, all_pairs_max)?;
            out_raw!("{}", skein_cli::bench::format_table(&rows));
            out_raw!("{}", skein_cli::bench::spectrum_line(max_n.min(100_000))?);
            out_raw!("pair kernel: {} (--simd; this processor runs {})\n", skein_core::simd::level(), {
                let names: Vec<_> = skein_core::simd::available().iter().map(|l| l.as_str()).collect();
                names.join(", ")
            });
            if let Some(dir) = json.parent() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| outdir::io_failure(e, format!("creating {}", dir.display())))?;
            }
            // Written beside, then renamed: an earlier table is never half-overwritten.
            let staging = json.with_extension("json.partial");
            std::fs::write(&staging, serde_json::to_string_pretty(&rows)? + "\n")
                .map_err(|e| outdir::io_failure(e, format!("writing {}", staging.display())))?;
            std::fs::rename(&staging, &json)
                .map_err(|e| outdir::io_failure(e, format!("writing {}", json.display())))?;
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
            let a = analyze_built(&v.scenario, v.built);
            if json {
                out!("{}", serde_json::to_string_pretty(&to_json(&a))?);
            } else {
                out_raw!("{}", report(&a));
            }
            Ok(ExitCode::SUCCESS)
        })(),
        Command::Validate { file, preset, seed, strict, allow_large } => (|| {
            let (text, origin) = load(file, preset)?;
            Ok(match checked(&text, &origin, &ValidateOptions { strict, allow_large, seed }) {
                Ok(Validated { scenario: s, .. }) => {
                    let w = s.agent_count();
                    out!("{origin}: valid ({w} agent{}, dim {})", plural(w), s.dim);
                    ExitCode::SUCCESS
                }
                Err(code) => code,
            })
        })(),
        Command::Plot { outdir } => skein_cli::plot::plot(&result_folder(&outdir)).map(|files| {
            report_plots(&files);
            ExitCode::SUCCESS
        }),
        Command::View { outdir, video } if video.gif.is_some() => {
            skein_cli::video::export(&result_folder(&outdir), &video).map(|v| {
                out!("{v}");
                ExitCode::SUCCESS
            })
        }
        Command::View { outdir, .. } => skein_cli::view::view(&result_folder(&outdir)).map(|path| {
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
        Command::Clean { dirs } => (|| {
            let mut found = 0;
            for dir in &dirs {
                for line in outdir::clean_stale(dir)? {
                    eprintln!("{line}");
                    found += 1;
                }
            }
            if found == 0 {
                eprintln!("no staging folders left by killed runs");
            }
            Ok(ExitCode::SUCCESS)
        })(),
        Command::Keys => {
            out_raw!("{}", skein_scenario::schema::reference());
            Ok(ExitCode::SUCCESS)
        }
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(outdir::exit_status(&e))
        }
    }
}
