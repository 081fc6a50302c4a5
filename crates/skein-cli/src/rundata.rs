//! # Reading an output folder back
//!
//! `skein plot` and `skein view` work on what `skein run` wrote, not on a
//! fresh run: `scenario.toml` (the scenario as it ran, seed included),
//! `trajectory.csv`, `metrics.csv` and `summary.json`. [`RunData::read`]
//! loads them, keeping every `stride`-th output sample (and always the
//! last) so that long or large runs fit in memory:
//!
//! `stride = ceil(samples / (max_frames − 1))`, with `samples` the run's
//! number of output samples ([`RunSettings::samples`]).
//!
//! Positions and velocities are kept as `f32` (7 significant digits, far
//! below a pixel), frame-major: `pos[(f · (N+1) + b) · D + k]` for frame `f`,
//! body `b` (0 the virtual leader, `1..=N` the agents) and component `k`.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use skein_core::simulate::RunSettings;

use crate::scenario::Scenario;

/// An output folder, read back (possibly decimated in time).
#[derive(Debug, Clone)]
pub struct RunData {
    /// The folder.
    pub dir: PathBuf,
    /// The scenario it ran (`scenario.toml`).
    pub scenario: Scenario,
    /// Dimension (2 or 3).
    pub dim: usize,
    /// Number of agents `N` (the leader not counted).
    pub n: usize,
    /// Role of each agent `1..=N` (index 0 = agent 1): `aa` or `follower`.
    pub roles: Vec<String>,
    /// Every how many output samples one was kept.
    pub stride: usize,
    /// Times of the kept samples.
    pub t: Vec<f64>,
    /// Positions, frame-major (see the module docs).
    pub pos: Vec<f32>,
    /// Velocities, same layout.
    pub vel: Vec<f32>,
    /// `metrics.csv` column names.
    pub metric_names: Vec<String>,
    /// `metrics.csv` columns at the kept samples.
    pub metrics: Vec<Vec<f64>>,
    /// `summary.json`.
    pub summary: serde_json::Value,
}

impl RunData {
    /// Reads only `dir/scenario.toml`.
    pub fn read_scenario(dir: &Path) -> Result<Scenario> {
        if !dir.is_dir() {
            bail!("{}: expected an output folder of `skein run`, found none", dir.display());
        }
        let scenario_path = dir.join("scenario.toml");
        let text = std::fs::read_to_string(&scenario_path).with_context(|| {
            format!("reading {} (written by `skein run`; rerun the scenario)", scenario_path.display())
        })?;
        let scenario = Scenario::parse(&text, &scenario_path.display().to_string())?;
        // An edited file must still describe a valid run (ids, edges, obstacles).
        match scenario.dim {
            2 => drop(scenario.build::<2>()?),
            _ => drop(scenario.build::<3>()?),
        }
        Ok(scenario)
    }

    /// Reads `dir`, keeping at most `max_frames` samples (≥ 2).
    pub fn read(dir: &Path, max_frames: usize) -> Result<Self> {
        let scenario = Self::read_scenario(dir)?;
        let settings = RunSettings { t_end: scenario.sim.t_end, output_dt: scenario.sim.output_dt };
        let samples = settings.samples() as usize;
        let stride = samples.div_ceil(max_frames.max(2) - 1).max(1);
        let summary_path = dir.join("summary.json");
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(&summary_path).with_context(|| format!("reading {}", summary_path.display()))?,
        )
        .with_context(|| format!("{}: expected JSON", summary_path.display()))?;

        let mut data = RunData {
            dir: dir.to_path_buf(),
            dim: scenario.dim,
            n: scenario.agent_count(),
            scenario,
            roles: Vec::new(),
            stride,
            t: Vec::new(),
            pos: Vec::new(),
            vel: Vec::new(),
            metric_names: Vec::new(),
            metrics: Vec::new(),
            summary,
        };
        data.read_trajectory()?;
        data.read_metrics()?;
        Ok(data)
    }

    /// Number of kept frames.
    pub fn frames(&self) -> usize {
        self.t.len()
    }

    /// Position of body `b` (0 = leader, `i` = agent `i`) at frame `f`.
    pub fn position(&self, f: usize, b: usize) -> &[f32] {
        let at = (f * (self.n + 1) + b) * self.dim;
        &self.pos[at..at + self.dim]
    }

    /// Velocity of body `b` at frame `f`.
    pub fn velocity(&self, f: usize, b: usize) -> &[f32] {
        let at = (f * (self.n + 1) + b) * self.dim;
        &self.vel[at..at + self.dim]
    }

    /// The `metrics.csv` column called `name`, if present.
    pub fn metric(&self, name: &str) -> Option<&[f64]> {
        self.metric_names.iter().position(|c| c == name).map(|k| self.metrics[k].as_slice())
    }

    /// Whether agent `i` (1-based) is an AA.
    pub fn is_aa(&self, i: usize) -> bool {
        self.roles[i - 1] == "aa"
    }

    fn read_trajectory(&mut self) -> Result<()> {
        let path = self.dir.join("trajectory.csv");
        let file = File::open(&path).with_context(|| format!("reading {}", path.display()))?;
        let (d, bodies) = (self.dim, self.n + 1);
        let fields = 3 + 2 * d;
        let mut lines = BufReader::new(file).lines();
        let header = lines.next().transpose()?.unwrap_or_default();
        if header.split(',').count() != fields {
            bail!("{}: line 1: expected a header of {fields} columns for dim = {d}, found {header:?}", path.display());
        }
        // One block of `bodies` rows per output time; the last block is
        // always kept, so the one being read is held until the next starts.
        let mut block_t = 0.0;
        let mut block_pos = vec![0f32; bodies * d];
        let mut block_vel = vec![0f32; bodies * d];
        let mut roles = vec![String::new(); self.n];
        let mut rows = 0usize;
        let mut last_kept = usize::MAX;
        for (k, line) in lines.enumerate() {
            let line = line.with_context(|| format!("reading {}", path.display()))?;
            let (block, b) = (k / bodies, k % bodies);
            if b == 0 && k > 0 && (block - 1).is_multiple_of(self.stride) {
                self.push_frame(block_t, &block_pos, &block_vel);
                last_kept = block - 1;
            }
            let at = || format!("{}: line {}", path.display(), k + 2);
            let mut it = line.split(',');
            let mut next = |what: &str| it.next().with_context(|| format!("{}: expected a {what} field", at()));
            let t: f64 = next("t")?.parse().with_context(|| format!("{}: t: expected a number", at()))?;
            let id: usize = next("id")?.parse().with_context(|| format!("{}: id: expected an integer", at()))?;
            if id != b {
                bail!("{}: id: expected {b} (rows per time: leader 0, then 1..={}), found {id}", at(), self.n);
            }
            let role = next("role")?;
            if block == 0 && b > 0 {
                roles[b - 1] = role.to_string();
            }
            rows = k + 1;
            // Every block is parsed: any may turn out to be the last one.
            block_t = t;
            for c in 0..2 * d {
                let v: f64 = next("coordinate")?
                    .parse()
                    .with_context(|| format!("{}: column {}: expected a number", at(), c + 4))?;
                let dst = if c < d { &mut block_pos } else { &mut block_vel };
                dst[b * d + c % d] = v as f32;
            }
        }
        if rows == 0 || !rows.is_multiple_of(bodies) {
            bail!(
                "{}: expected whole blocks of {bodies} rows (leader + {} agents), found {rows} rows",
                path.display(),
                self.n
            );
        }
        let last = rows / bodies - 1;
        if last != last_kept {
            self.push_frame(block_t, &block_pos, &block_vel);
        }
        self.roles = roles;
        Ok(())
    }

    fn push_frame(&mut self, t: f64, pos: &[f32], vel: &[f32]) {
        self.t.push(t);
        self.pos.extend_from_slice(pos);
        self.vel.extend_from_slice(vel);
    }

    fn read_metrics(&mut self) -> Result<()> {
        let path = self.dir.join("metrics.csv");
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let mut lines = text.lines();
        self.metric_names = lines.next().unwrap_or_default().split(',').map(str::to_string).collect();
        let width = self.metric_names.len();
        self.metrics = vec![Vec::with_capacity(self.t.len()); width];
        let rows: Vec<&str> = lines.collect();
        for (k, line) in rows.iter().enumerate() {
            if !k.is_multiple_of(self.stride) && k + 1 != rows.len() {
                continue;
            }
            let values: Vec<&str> = line.split(',').collect();
            if values.len() != width {
                bail!("{}: line {}: expected {width} fields, found {}", path.display(), k + 2, values.len());
            }
            for (c, v) in values.iter().enumerate() {
                // `inf` (no obstacle in range) parses as infinity.
                let v: f64 = v.parse().with_context(|| {
                    format!(
                        "{}: line {}: {}: expected a number, found {v:?}",
                        path.display(),
                        k + 2,
                        self.metric_names[c]
                    )
                })?;
                self.metrics[c].push(v);
            }
        }
        if self.metrics.first().map_or(0, Vec::len) != self.t.len() {
            bail!(
                "{}: expected one row per output time ({} kept of trajectory.csv), found {}",
                path.display(),
                self.t.len(),
                self.metrics.first().map_or(0, Vec::len)
            );
        }
        Ok(())
    }
}
