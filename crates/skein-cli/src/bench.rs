//! # `skein bench`: scale benchmark
//!
//! Runs the large-swarm set-up of the `swarm-*` presets (density 1 agent per
//! m², range 2.5, proximity topology inside alliances of about 100,
//! semi-implicit Euler at dt = 0.01) at N = 10² … 10⁵ on 1 and 2 threads and
//! prints, per row: steps, wall time, agent-steps per second, pair
//! interactions per second (ordered pairs within the interaction range
//! summed over the right-hand-side evaluations, over the wall time; the
//! pairs are counted at every step in a second, untimed run of the same
//! trajectory, since the swarm contracts and the count grows along the run),
//! the same figure from the pairs at `t = 0` only (the table's first
//! definition), the right-hand side's own rate (the pairs at the final
//! state over the median time of one evaluation there), bytes per agent (state plus integrator workspace; the
//! model's graph, Verlet lists and grid separately), the number of Verlet
//! list builds, and the speed-up of the default search over the all-pairs
//! loop on one right-hand side. The terminal table keeps the main
//! columns within [`TABLE_WIDTH`] characters; every column is written as
//! JSON (`--json`).
//!
//! `--max-n` takes [`MIN_N`] ≤ N ≤ [`MAX_N`]: rows are the powers of ten
//! from 10² up to it. A last line gives the time of `λ_min(La)` on a
//! swarm-like graph of `min(max-n, 10⁵)` agents ([`spectrum_line`]).

use std::ops::ControlFlow;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use skein_core::integrate::{OdeSystem, SemiImplicitEuler};
use skein_core::model::SearchMode;
use skein_core::simulate::{Observer, RunSettings, Sample, StepInfo, simulate};

use crate::presets;
use crate::scenario::Scenario;

/// The smallest `--max-n`: the first row is N = 10².
pub const MIN_N: usize = 100;

/// The largest `--max-n`: 10⁶ agents, the size of the swarm-1m preset (a
/// row of 10⁷ would hold gigabytes and run for hours).
pub const MAX_N: usize = 1_000_000;

/// Most characters in a line of the terminal table.
pub const TABLE_WIDTH: usize = 100;

/// The rows' sizes: the powers of ten from [`MIN_N`] up to `max_n`, which
/// must lie in `MIN_N..=MAX_N`.
pub fn sizes(max_n: usize) -> Result<Vec<usize>> {
    if max_n < MIN_N {
        anyhow::bail!("--max-n: expected at least {MIN_N} (the smallest row is N = 10²), found {max_n}");
    }
    if max_n > MAX_N {
        anyhow::bail!("--max-n: expected at most {MAX_N} (10⁶ agents, as the swarm-1m preset), found {max_n}");
    }
    Ok(std::iter::successors(Some(MIN_N), |n| Some(n * 10)).take_while(|&n| n <= max_n).collect())
}

/// `λ_min(La)` (`a = b = 10`, one AA per 1000 agents) of the random
/// geometric graph of `n` agents at the swarms' spacing (density `1/1.44`,
/// linked below 2.8, mean degree about 17: the graph of `cargo bench -p
/// skein-core --bench spectrum` at 10⁵), the way `skein analyze` computes
/// it above 2,000 agents, and the wall time of the eigenvalue alone.
pub fn spectrum_line(n: usize) -> Result<String> {
    let graph = skein_core::topology::random_geometric(n, 1.0 / 1.44, 2.8, 5)?;
    let aa = |i: usize| i.is_multiple_of(1000);
    let start = Instant::now();
    let e = skein_core::analysis::lambda_min_la(&graph, 10.0, 10.0, aa, skein_core::analysis::DENSE_MAX);
    let seconds = start.elapsed().as_secs_f64();
    Ok(format!(
        "lambda_min(La), plane graph of N = {n}: {:.9e} by {}{} in {seconds:.2} s\n",
        e.value,
        e.method.as_str(),
        if e.converged { "" } else { " (NOT converged)" },
    ))
}

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// Number of agents.
    pub n: usize,
    /// Worker threads.
    pub threads: usize,
    /// Integrator.
    pub integrator: &'static str,
    /// Steps taken.
    pub steps: u64,
    /// Wall time of the steps (s).
    pub wall_s: f64,
    /// Agent-steps per second.
    pub agent_steps_per_s: f64,
    /// Pair interactions per second in the right-hand side: the ordered
    /// pairs within range at each evaluation, summed, over the wall time.
    pub pair_interactions_per_s: f64,
    /// The same with the pairs at `t = 0` for every evaluation.
    pub pair_interactions_per_s_t0: f64,
    /// Pair interactions per second of the right-hand side alone: the
    /// ordered pairs within range at the run's final state over the median
    /// wall time of one right-hand side there (lists up to date, as between
    /// two builds in the run).
    pub rhs_pair_interactions_per_s: f64,
    /// Ordered pairs within range per agent at `t = 0` (the density check).
    pub pairs_per_agent: f64,
    /// Ordered pairs within range per agent, mean over the evaluations.
    pub pairs_per_agent_mean: f64,
    /// Verlet list builds during the run.
    pub list_builds: u64,
    /// State plus integrator workspace, bytes per agent.
    pub bytes_per_agent: f64,
    /// Graph (edges, flags, rows) plus Verlet lists, their slot-order graph
    /// and neighbour grid, bytes per agent.
    pub model_bytes_per_agent: f64,
    /// Wall time of one all-pairs right-hand side over one by the default
    /// search (Verlet lists, already built; None where not measured).
    pub speedup_over_all_pairs: Option<f64>,
}

struct Nothing;

impl<const D: usize> Observer<D> for Nothing {
    fn sample(&mut self, _: &Sample<'_, D>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// Sums the ordered pairs within range at the start of every step (where
/// semi-implicit Euler evaluates its one right-hand side).
struct PairCount {
    n: usize,
    steps: u64,
    total: u64,
}

impl<const D: usize> Observer<D> for PairCount {
    fn sample(&mut self, _: &Sample<'_, D>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }

    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        // The state at the end of this step starts the next one.
        if s.stats.steps_accepted < self.steps {
            self.total += s.model.pairs_in_range(&s.y[..self.n * D]);
        }
        ControlFlow::Continue(())
    }
}

/// The swarm preset scaled to `n` agents at the same density.
pub fn swarm_scenario(n: usize) -> Result<Scenario> {
    let p = presets::find("swarm-10k").context("the swarm-10k preset")?;
    let mut s = Scenario::parse(p.toml, "preset swarm-10k")?;
    let side = (n as f64).sqrt();
    let swarm = s.swarm.as_mut().context("swarm-10k has a [swarm] table")?;
    swarm.count = n;
    swarm.position_box = [vec![0.0, 0.0], vec![side, side]];
    s.leader.position = Some(vec![side / 2.0, side / 2.0]);
    s.name = format!("bench-{n}");
    Ok(s)
}

/// Right-hand sides timed at the final state, for their median.
const RHS_REPEATS: usize = 7;

fn median_of<F: FnMut()>(repeats: usize, mut f: F) -> f64 {
    let mut t: Vec<f64> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[repeats / 2]
}

fn best_of<F: FnMut()>(repeats: usize, mut f: F) -> f64 {
    (0..repeats)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Measures one row: `steps` steps of semi-implicit Euler on `threads`
/// threads. `pairs_total` is the sum of the ordered pairs within range over
/// the run's right-hand sides, from [`count_pairs`] (the same for any
/// number of threads: the trajectories are bit-identical).
pub fn measure(n: usize, threads: usize, steps: u64, all_pairs_max: usize, pairs_total: u64) -> Result<BenchRow> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let s = swarm_scenario(n)?;
    pool.install(|| {
        let b = s.build::<2>()?;
        let (mut model, y0) = (b.model, b.y0);
        let dt = s.sim.dt;
        let integ = SemiImplicitEuler::new(y0.len(), dt);
        model.resample_topology(&y0);
        let pairs = model.pairs_in_range(&y0[..n * 2]);
        // One right-hand side by the default search and by all pairs, best of a few.
        let mut dy = vec![0.0; y0.len()];
        let speedup = if n <= all_pairs_max {
            let fast = best_of(3, || model.rhs(0.0, &y0, &mut dy));
            model.neighbors.mode = SearchMode::AllPairs;
            let brute = best_of(1, || model.rhs(0.0, &y0, &mut dy));
            model.neighbors.mode = SearchMode::Auto;
            Some(brute / fast)
        } else {
            None
        };
        let t_end = steps as f64 * dt;
        let settings = RunSettings { t_end, output_dt: t_end };
        let start = Instant::now();
        let (report, sim) = simulate(&model, Box::new(integ), &y0, settings, &mut Nothing)?;
        let wall_s = start.elapsed().as_secs_f64();
        let evals = report.stats.rhs_evaluations as f64;
        let y_end = sim.y().to_vec();
        // The run's working model, its lists built along the run.
        let (model, integ) = (sim.model(), sim.integrator());
        let rhs_s = median_of(RHS_REPEATS, || model.rhs(t_end, &y_end, &mut dy));
        let pairs_end = model.pairs_in_range(&y_end[..n * 2]);
        let model_bytes = model.topology.bytes() + model.neighbors.bytes();
        Ok(BenchRow {
            n,
            threads,
            integrator: integ.name(),
            steps: report.stats.steps_accepted,
            wall_s,
            agent_steps_per_s: n as f64 * report.stats.steps_accepted as f64 / wall_s,
            pair_interactions_per_s: pairs_total as f64 / wall_s,
            pair_interactions_per_s_t0: pairs as f64 * evals / wall_s,
            rhs_pair_interactions_per_s: pairs_end as f64 / rhs_s,
            pairs_per_agent: pairs as f64 / n as f64,
            pairs_per_agent_mean: pairs_total as f64 / evals / n as f64,
            list_builds: model.neighbors.verlet_builds(),
            bytes_per_agent: (8 * y0.len() + integ.workspace_bytes()) as f64 / n as f64,
            model_bytes_per_agent: model_bytes as f64 / n as f64,
            speedup_over_all_pairs: speedup,
        })
    })
}

/// The ordered pairs within range summed over the right-hand sides of
/// `steps` steps of the row's run (untimed; one evaluation per step).
pub fn count_pairs(n: usize, steps: u64) -> Result<u64> {
    let s = swarm_scenario(n)?;
    let b = s.build::<2>()?;
    let (mut model, y0) = (b.model, b.y0);
    let integ = Box::new(SemiImplicitEuler::new(y0.len(), s.sim.dt));
    model.resample_topology(&y0);
    let mut count = PairCount { n, steps, total: model.pairs_in_range(&y0[..n * 2]) };
    let t_end = steps as f64 * s.sim.dt;
    let (report, _) = simulate(&model, integ, &y0, RunSettings { t_end, output_dt: t_end }, &mut count)?;
    anyhow::ensure!(
        report.stats.rhs_evaluations == steps,
        "expected one right-hand side per step, found {} for {steps}",
        report.stats.rhs_evaluations
    );
    Ok(count.total)
}

/// Runs the table for `sizes` on 1 and 2 threads.
pub fn table(sizes: &[usize], agent_steps: u64, all_pairs_max: usize) -> Result<Vec<BenchRow>> {
    table_on(sizes, &[1, 2], agent_steps, all_pairs_max)
}

/// Runs the table for `sizes` on each of `thread_counts`.
pub fn table_on(
    sizes: &[usize],
    thread_counts: &[usize],
    agent_steps: u64,
    all_pairs_max: usize,
) -> Result<Vec<BenchRow>> {
    let mut rows = Vec::new();
    for &n in sizes {
        let steps = (agent_steps / n as u64).clamp(20, 2000);
        let pairs_total = count_pairs(n, steps)?;
        for &threads in thread_counts {
            rows.push(measure(n, threads, steps, all_pairs_max, pairs_total)?);
        }
    }
    Ok(rows)
}

/// The main columns as a Markdown table within [`TABLE_WIDTH`]
/// characters a line, and a line naming where the rest is.
pub fn format_table(rows: &[BenchRow]) -> String {
    let mut out = String::from(
        "|       N | thr | steps |   wall s | agent-steps/s | pairs/s | RHS pairs/s | neighbours | speed-up |\n\
         |--------:|----:|------:|---------:|--------------:|--------:|------------:|-----------:|---------:|\n",
    );
    for r in rows {
        let speedup = r.speedup_over_all_pairs.map_or("—".to_string(), |s| format!("{s:.1}×"));
        out += &format!(
            "| {:>7} | {:>3} | {:>5} | {:>8.2} | {:>13.3e} | {:>7.2e} | {:>11.3e} | {:>10.1} | {:>8} |\n",
            r.n,
            r.threads,
            r.steps,
            r.wall_s,
            r.agent_steps_per_s,
            r.pair_interactions_per_s,
            r.rhs_pair_interactions_per_s,
            r.pairs_per_agent_mean,
            speedup,
        );
    }
    out += "semi-implicit Euler. pairs/s: pair interactions per second over the run; RHS: of the right-hand\n\
            side alone; neighbours: pairs per agent, mean; speed-up: over all pairs, one right-hand side.\n\
            Every column (pairs at t = 0, list builds, bytes per agent) is in the --json file.\n";
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_the_powers_of_ten_within_the_limits() {
        assert_eq!(sizes(100).unwrap(), [100]);
        assert_eq!(sizes(99_999).unwrap(), [100, 1000, 10_000]);
        assert_eq!(sizes(MAX_N).unwrap(), [100, 1000, 10_000, 100_000, 1_000_000]);
        let low = sizes(50).unwrap_err().to_string();
        assert!(low.contains("at least 100") && low.contains("found 50"), "{low}");
        let high = sizes(1_000_000_000_000).unwrap_err().to_string();
        assert!(high.contains("at most 1000000"), "{high}");
    }

    #[test]
    fn the_terminal_table_fits_in_100_columns_with_the_widest_figures() {
        let row = BenchRow {
            n: MAX_N,
            threads: 2,
            integrator: "semi-implicit-euler",
            steps: 2000,
            wall_s: 12345.678,
            agent_steps_per_s: 1.234e12,
            pair_interactions_per_s: 1.234e12,
            pair_interactions_per_s_t0: 1.234e12,
            rhs_pair_interactions_per_s: 1.234e12,
            pairs_per_agent: 123.4,
            pairs_per_agent_mean: 123.4,
            list_builds: 2000,
            bytes_per_agent: 1234.0,
            model_bytes_per_agent: 1234.0,
            speedup_over_all_pairs: Some(1234.5),
        };
        let table = format_table(&[row.clone(), BenchRow { speedup_over_all_pairs: None, ..row }]);
        for line in table.lines() {
            assert!(line.chars().count() <= TABLE_WIDTH, "{} characters: {line}", line.chars().count());
        }
        assert_eq!(table.lines().count(), 2 + 2 + 3);
        // Every row has the header's number of cells.
        let cells = |l: &str| l.matches('|').count();
        let lines: Vec<&str> = table.lines().collect();
        assert!(lines[..4].iter().all(|l| cells(l) == cells(lines[0])));
    }
}
