//! The `skein` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use skein_cli::analyze::{analyze_scenario, report, to_json};
use skein_cli::presets::{self, PRESETS};
use skein_cli::run::{RunOptions, describe, run};
use skein_cli::scenario::Scenario;

/// UAV swarm formation control: virtual leader, active agents, alliances.
#[derive(Parser)]
#[command(name = "skein", version, about)]
struct Cli {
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
}

fn load(scenario: Option<PathBuf>, preset: Option<String>) -> Result<Scenario> {
    match (scenario, preset) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            Scenario::parse(&text, &path.display().to_string())
        }
        (None, name) => {
            let name = name.unwrap_or_else(|| PRESETS[0].name.to_string());
            let Some(p) = presets::find(&name) else {
                bail!("no preset named {name:?}; `skein presets` lists them");
            };
            Scenario::parse(p.toml, &format!("preset {name}"))
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result =
        match cli.command.unwrap_or(Command::Run { scenario: None, preset: None, out: None, force: false, seed: None })
        {
            Command::Run { scenario, preset, out, force, seed } => (|| {
                let mut s = load(scenario, preset)?;
                if let Some(seed) = seed {
                    s.seed = seed;
                }
                let out = out.unwrap_or_else(|| PathBuf::from("out").join(&s.name));
                let summary = run(&s, &RunOptions { out: out.clone(), force })?;
                println!("{}", describe(&summary, &out));
                Ok(if summary.status == "ok" { ExitCode::SUCCESS } else { ExitCode::from(1) })
            })(),
            Command::Analyze { scenario, preset, json, seed } => (|| {
                let mut s = load(scenario, preset)?;
                if let Some(seed) = seed {
                    s.seed = seed;
                }
                let a = analyze_scenario(&s)?;
                if json {
                    println!("{}", serde_json::to_string_pretty(&to_json(&a))?);
                } else {
                    print!("{}", report(&a));
                }
                Ok(ExitCode::SUCCESS)
            })(),
            Command::Presets => {
                for p in PRESETS {
                    println!("{:<16} {}", p.name, p.description);
                }
                Ok(ExitCode::SUCCESS)
            }
            Command::Preset { name } => match presets::find(&name) {
                Some(p) => {
                    print!("{}", p.toml);
                    Ok(ExitCode::SUCCESS)
                }
                None => Err(anyhow::anyhow!("no preset named {name:?}; `skein presets` lists them")),
            },
        };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
