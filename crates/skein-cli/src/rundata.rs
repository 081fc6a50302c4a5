//! # Reading an output folder back
//!
//! `skein plot` and `skein view` work on what `skein run` wrote, not on a
//! fresh run: `scenario.toml` (the scenario as it ran, seed included),
//! `trajectory.csv`, `metrics.csv` and `summary.json` — or
//! `trajectory.parquet`, `metrics.parquet` where the CSV file is absent
//! (`[output] format = "parquet"`), read in record batches of 8192 rows.
//! [`RunData::read`] loads them, keeping every `stride`-th output sample (and always the
//! last) so that long or large runs fit in memory:
//!
//! `stride = ceil(samples / (max_frames − 1))`, with `samples` the run's
//! number of output samples ([`RunSettings::samples`]).
//!
//! Positions and velocities are kept as `f32` (7 significant digits, far
//! below a pixel), frame-major: `pos[(f · (T+1) + b) · D + k]` for frame `f`,
//! body `b` (0 the virtual leader, `1..=T` the agents of the trajectory) and
//! component `k`.
//!
//! What a folder may hold, and what is read of it:
//!
//! - the trajectory of every agent, of the leader and agents
//!   `1..=trajectory_agents` only (`[output] trajectory_agents`, the swarm
//!   presets), or none at all (`[output] trajectory = false`): then
//!   [`RunData::traced`] is 0 and only the metrics are there;
//! - the rows of a run that failed or was interrupted: the samples it
//!   reached. An incomplete last block of trajectory rows is left out;
//! - numbers that are not finite (a run that blew up), or beyond the range
//!   of `f32` (±3.4·10³⁸, read as infinite): kept, counted in
//!   [`NonFinite`] and left out of pictures by their readers.
//!
//! Every time must be a finite number and each block of trajectory rows
//! must share one; anything that is not a number, an id out of order or a
//! missing column is refused with the file, line and what was expected.
//! [`RunData::notes`] says in words what is partial about the folder.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int32Type, Int64Type};
use arrow_array::{RecordBatch, RecordBatchReader, StringArray};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};
use skein_core::simulate::RunSettings;
use skein_core::topology::{Proximity, Topology, TopologyMode};

use crate::scenario::Scenario;

/// Non-finite numbers among the kept samples (values beyond `f32`'s range
/// count as infinite).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NonFinite {
    /// Position coordinates.
    pub positions: usize,
    /// Velocity coordinates.
    pub velocities: usize,
    /// Earliest kept time with a non-finite position or velocity.
    pub first_t: Option<f64>,
}

/// An output folder, read back (possibly decimated in time).
#[derive(Debug, Clone)]
pub struct RunData {
    /// The folder.
    pub dir: PathBuf,
    /// The scenario it ran (`scenario.toml`).
    pub scenario: Scenario,
    /// Dimension (2 or 3).
    pub dim: usize,
    /// Number of agents `N` of the run (the leader not counted).
    pub n: usize,
    /// Agents in the trajectory: the leader and agents `1..=traced`
    /// (`N`, fewer with `[output] trajectory_agents`, 0 without a trajectory).
    pub traced: usize,
    /// Whether the folder holds a trajectory.
    pub has_trajectory: bool,
    /// Role of each traced agent `1..=traced` (index 0 = agent 1) at the
    /// start: `aa` or `follower`.
    pub roles: Vec<String>,
    /// Alliance index of each traced agent (index 0 = agent 1).
    pub alliance: Vec<u32>,
    /// The proximity rule of the run's topology, if it has one.
    pub proximity: Option<Proximity>,
    /// Every how many output samples one was kept.
    pub stride: usize,
    /// Times of the kept trajectory samples (of the metrics without a trajectory).
    pub t: Vec<f64>,
    /// Positions, frame-major (see the module docs).
    pub pos: Vec<f32>,
    /// Velocities, same layout.
    pub vel: Vec<f32>,
    /// Metrics column names (the header of `metrics.csv`).
    pub metric_names: Vec<String>,
    /// Times of the kept metrics rows (column `t`).
    pub metric_t: Vec<f64>,
    /// Metrics columns at the kept rows.
    pub metrics: Vec<Vec<f64>>,
    /// `summary.json` (`null` where it is missing or unreadable; see the notes).
    pub summary: serde_json::Value,
    /// Non-finite numbers of the trajectory.
    pub nonfinite: NonFinite,
    /// What is partial or odd about the folder, one sentence each.
    pub notes: Vec<String>,
}

/// The structure of a built scenario that the readers need.
struct Structure {
    alliance: Vec<u32>,
    aa: Vec<bool>,
    proximity: Option<Proximity>,
}

fn structure_of<const D: usize>(scenario: &Scenario) -> Result<Structure> {
    let model = scenario.build::<D>()?.model;
    let s = &model.structure;
    let n = model.n();
    Ok(Structure {
        alliance: (0..n).map(|i| s.alliance_of(i) as u32).collect(),
        aa: (0..n).map(|i| s.is_aa(i)).collect(),
        proximity: match model.topology.mode {
            TopologyMode::Proximity(p) => Some(p),
            TopologyMode::Fixed => None,
        },
    })
}

impl RunData {
    /// Reads only `dir/scenario.toml`, checking that it builds.
    pub fn read_scenario(dir: &Path) -> Result<Scenario> {
        Ok(Self::scenario_and_structure(dir)?.0)
    }

    fn scenario_and_structure(dir: &Path) -> Result<(Scenario, Structure)> {
        if !dir.is_dir() {
            bail!("{}: expected an output folder of `skein run`, found none", dir.display());
        }
        if dir.join("sweep.json").is_file() {
            bail!(
                "{}: a sweep folder (sweep.json), not the output of one run: `skein plot {}` draws the sweep; \
                 to view one of its runs, `skein run` its scenario with that value",
                dir.display(),
                dir.display()
            );
        }
        let scenario_path = dir.join("scenario.toml");
        let bytes = std::fs::read(&scenario_path).with_context(|| {
            format!("reading {} (written by `skein run`; rerun the scenario)", scenario_path.display())
        })?;
        let text = skein_scenario::syntax::decode(bytes, &scenario_path.display().to_string())?;
        let scenario = Scenario::parse(&text, &scenario_path.display().to_string())?;
        // An edited file must still describe a valid run (ids, edges, obstacles).
        let structure = match scenario.dim {
            2 => structure_of::<2>(&scenario)?,
            _ => structure_of::<3>(&scenario)?,
        };
        Ok((scenario, structure))
    }

    /// Agents in the trajectory of `scenario`'s output (0 without one).
    pub fn traced_agents(scenario: &Scenario) -> usize {
        let n = scenario.agent_count();
        if scenario.output.trajectory { scenario.output.trajectory_agents.unwrap_or(n).min(n) } else { 0 }
    }

    /// Reads `dir`, keeping at most `max_frames` samples (≥ 2).
    pub fn read(dir: &Path, max_frames: usize) -> Result<Self> {
        let (scenario, structure) = Self::scenario_and_structure(dir)?;
        let settings = RunSettings { t_end: scenario.sim.t_end, output_dt: scenario.sim.output_dt };
        let samples = settings.samples() as usize;
        let stride = samples.div_ceil(max_frames.max(2) - 1).max(1);
        let mut notes = Vec::new();
        let summary_path = dir.join("summary.json");
        let summary = match std::fs::read_to_string(&summary_path) {
            Ok(text) => serde_json::from_str(&text).unwrap_or_else(|e| {
                notes.push(format!("{}: not JSON ({e}); the run's status is unknown", summary_path.display()));
                serde_json::Value::Null
            }),
            Err(e) => {
                notes.push(format!("{}: {e}; the run's status is unknown", summary_path.display()));
                serde_json::Value::Null
            }
        };
        if let Some(status) = summary.get("status").and_then(|s| s.as_str())
            && status != "ok"
        {
            let reason = summary.get("reason").and_then(|r| r.as_str()).unwrap_or("no reason given");
            notes.push(format!("the run {status}: {reason}"));
        }
        let n = scenario.agent_count();
        let traced = Self::traced_agents(&scenario);
        let roles = (0..traced).map(|i| if structure.aa[i] { "aa" } else { "follower" }.to_string()).collect();
        let mut data = RunData {
            dir: dir.to_path_buf(),
            dim: scenario.dim,
            n,
            traced,
            has_trajectory: scenario.output.trajectory,
            scenario,
            roles,
            alliance: structure.alliance[..traced].to_vec(),
            proximity: structure.proximity,
            stride,
            t: Vec::new(),
            pos: Vec::new(),
            vel: Vec::new(),
            metric_names: Vec::new(),
            metric_t: Vec::new(),
            metrics: Vec::new(),
            summary,
            nonfinite: NonFinite::default(),
            notes,
        };
        if data.has_trajectory {
            data.read_trajectory()?;
            if traced < n {
                data.notes.push(format!(
                    "the trajectory holds the leader and agents 1..={traced} of {n} ([output] trajectory_agents)"
                ));
            }
        } else {
            data.notes.push("no trajectory ([output] trajectory = false): metrics only".to_string());
        }
        data.read_metrics()?;
        if !data.has_trajectory {
            data.t = data.metric_t.clone();
        }
        if data.t.is_empty() {
            bail!("{}: no output sample to read (the run wrote none)", dir.display());
        }
        let nf = &data.nonfinite;
        if nf.positions + nf.velocities > 0 {
            data.notes.push(format!(
                "{} position and {} velocity numbers are not finite (or beyond ±3.4e38) from t = {}: not drawn",
                nf.positions,
                nf.velocities,
                nf.first_t.unwrap_or(f64::NAN)
            ));
        }
        Ok(data)
    }

    /// Number of kept frames.
    pub fn frames(&self) -> usize {
        self.t.len()
    }

    /// Position of body `b` (0 = leader, `i ≤ traced` = agent `i`) at frame `f`.
    pub fn position(&self, f: usize, b: usize) -> &[f32] {
        let at = (f * (self.traced + 1) + b) * self.dim;
        &self.pos[at..at + self.dim]
    }

    /// Velocity of body `b` at frame `f`.
    pub fn velocity(&self, f: usize, b: usize) -> &[f32] {
        let at = (f * (self.traced + 1) + b) * self.dim;
        &self.vel[at..at + self.dim]
    }

    /// The metrics column called `name`, if present.
    pub fn metric(&self, name: &str) -> Option<&[f64]> {
        self.metric_names.iter().position(|c| c == name).map(|k| self.metrics[k].as_slice())
    }

    /// Whether traced agent `i` (1-based) is an AA.
    pub fn is_aa(&self, i: usize) -> bool {
        self.roles[i - 1] == "aa"
    }

    /// The proximity graph (`|x_i − x_j| < r_nb`, inside the alliance when
    /// `within_alliance`) of the traced agents at frame `f`, 1-based ids;
    /// agents whose position is not finite have no edge. Empty for a fixed
    /// topology.
    pub fn proximity_edges(&self, f: usize) -> Vec<[usize; 2]> {
        let Some(p) = self.proximity else { return Vec::new() };
        let mut x = Vec::with_capacity(self.traced * self.dim);
        for i in 1..=self.traced {
            x.extend(self.position(f, i).iter().map(|&v| v as f64));
        }
        let mut topology = Topology::proximity(self.traced, p);
        let same = |i: usize, j: usize| self.alliance[i] == self.alliance[j];
        match self.dim {
            2 => topology.resample::<2>(&x, same),
            _ => topology.resample::<3>(&x, same),
        }
        let finite = |i: usize| x[i * self.dim..(i + 1) * self.dim].iter().all(|v| v.is_finite());
        topology
            .active_edges()
            .map(|[i, j]| [i as usize, j as usize])
            .filter(|&[i, j]| finite(i) && finite(j))
            .map(|[i, j]| [i + 1, j + 1])
            .collect()
    }

    /// The fixed topology's edges among the traced agents (1-based ids);
    /// empty for a proximity topology.
    pub fn fixed_edges(&self) -> Vec<[usize; 2]> {
        if self.proximity.is_some() {
            return Vec::new();
        }
        let edges = self.scenario.topology.edges.clone().unwrap_or_default();
        edges.into_iter().filter(|&[i, j]| i.max(j) <= self.traced).collect()
    }

    /// `dir/STEM.csv`, or `dir/STEM.parquet` when there is no CSV file.
    fn table(&self, stem: &str) -> (PathBuf, bool) {
        let csv = self.dir.join(format!("{stem}.csv"));
        let parquet = self.dir.join(format!("{stem}.parquet"));
        if !csv.exists() && parquet.exists() { (parquet, true) } else { (csv, false) }
    }

    fn read_trajectory(&mut self) -> Result<()> {
        let (path, parquet) = self.table("trajectory");
        let mut frames = Frames::new(self.traced, self.dim, self.stride);
        if parquet {
            read_trajectory_parquet(&path, &mut frames)?;
        } else {
            read_trajectory_csv(&path, &mut frames)?;
        }
        let bodies = self.traced + 1;
        let incomplete = frames.finish();
        if frames.t.is_empty() {
            bail!(
                "{}: expected at least one block of {bodies} rows (leader + {} agents), found {} rows",
                path.display(),
                self.traced,
                frames.rows
            );
        }
        if incomplete > 0 {
            self.notes
                .push(format!("{}: the last block holds {incomplete} of {bodies} rows: left out", path.display()));
        }
        self.t = frames.t;
        self.pos = frames.pos;
        self.vel = frames.vel;
        self.nonfinite = frames.nonfinite;
        Ok(())
    }

    fn read_metrics(&mut self) -> Result<()> {
        let (path, parquet) = self.table("metrics");
        let mut kept = Metrics { stride: self.stride, rows: 0, columns: Vec::new() };
        let names = if parquet { read_metrics_parquet(&path, &mut kept)? } else { read_metrics_csv(&path, &mut kept)? };
        let Some(tk) = names.iter().position(|c| c == "t") else {
            bail!("{}: expected a column \"t\", found {names:?}", path.display());
        };
        if let Some(k) = kept.columns[tk].iter().position(|t| !t.is_finite()) {
            bail!("{}: t: expected finite times, found {} in kept row {}", path.display(), kept.columns[tk][k], k + 1);
        }
        self.metric_t = kept.columns[tk].clone();
        self.metric_names = names;
        self.metrics = kept.columns;
        if self.has_trajectory && self.metric_t.len() != self.t.len() {
            self.notes.push(format!(
                "{}: {} rows kept against {} trajectory samples: drawn against their own times",
                path.display(),
                self.metric_t.len(),
                self.t.len()
            ));
        }
        Ok(())
    }

    /// The kept metrics row nearest in time to `t` (the last not after it), if any.
    pub fn metric_row_at(&self, t: f64) -> Option<usize> {
        if self.metric_t.is_empty() {
            return None;
        }
        let k = self.metric_t.partition_point(|&m| m <= t);
        Some(k.saturating_sub(1))
    }
}

/// One block of trajectory rows: a time and every body's state.
struct Block {
    t: f64,
    pos: Vec<f32>,
    vel: Vec<f32>,
}

/// The trajectory, decimated while it is read: one block of `T + 1` rows
/// per output time, every `stride`-th complete block kept and always the
/// last complete one, held until the next completes.
struct Frames {
    d: usize,
    bodies: usize,
    stride: usize,
    /// The block being read.
    cur: Block,
    /// The last complete block, when it was not kept.
    held: Option<Block>,
    /// Rows read.
    rows: usize,
    t: Vec<f64>,
    pos: Vec<f32>,
    vel: Vec<f32>,
    nonfinite: NonFinite,
}

impl Frames {
    fn new(traced: usize, d: usize, stride: usize) -> Self {
        let bodies = traced + 1;
        let block = || Block { t: 0.0, pos: vec![0.0; bodies * d], vel: vec![0.0; bodies * d] };
        Self {
            d,
            bodies,
            stride,
            cur: block(),
            held: None,
            rows: 0,
            t: Vec::new(),
            pos: Vec::new(),
            vel: Vec::new(),
            nonfinite: NonFinite::default(),
        }
    }

    /// Row `rows` (0-based): its time and id; `coordinate(c)` gives
    /// column `c` of `x…, v…`. Fails on an id out of order or a time that
    /// is not finite or differs from its block's.
    fn row(&mut self, t: f64, id: i64, mut coordinate: impl FnMut(usize) -> Result<f64>) -> Result<()> {
        let (d, k) = (self.d, self.rows);
        let (block, b) = (k / self.bodies, k % self.bodies);
        if id != b as i64 {
            bail!("id: expected {b} (rows per time: leader 0, then 1..={}), found {id}", self.bodies - 1);
        }
        if !t.is_finite() {
            bail!("t: expected a finite time, found {t}");
        }
        if b == 0 {
            self.cur.t = t;
        } else if t != self.cur.t {
            bail!("t: expected {} (the time of this block's leader row), found {t}", self.cur.t);
        }
        for c in 0..2 * d {
            let v = coordinate(c)?;
            let dst = if c < d { &mut self.cur.pos } else { &mut self.cur.vel };
            dst[b * d + c % d] = v as f32;
        }
        self.rows += 1;
        if b + 1 == self.bodies {
            if block.is_multiple_of(self.stride) {
                self.held = None;
                let cur = std::mem::replace(&mut self.cur, Block { t: 0.0, pos: Vec::new(), vel: Vec::new() });
                self.push(&cur);
                self.cur = cur;
            } else {
                let mut held = self.held.take().unwrap_or_else(|| Block {
                    t: 0.0,
                    pos: vec![0.0; self.cur.pos.len()],
                    vel: vec![0.0; self.cur.vel.len()],
                });
                std::mem::swap(&mut held, &mut self.cur);
                self.held = Some(held);
            }
        }
        Ok(())
    }

    fn push(&mut self, block: &Block) {
        let bad = |v: &[f32]| v.iter().filter(|x| !x.is_finite()).count();
        let (p, v) = (bad(&block.pos), bad(&block.vel));
        if p + v > 0 && self.nonfinite.first_t.is_none() {
            self.nonfinite.first_t = Some(block.t);
        }
        self.nonfinite.positions += p;
        self.nonfinite.velocities += v;
        self.t.push(block.t);
        self.pos.extend_from_slice(&block.pos);
        self.vel.extend_from_slice(&block.vel);
    }

    /// Keeps the last complete block, if not kept already; returns the
    /// rows of an incomplete block after it (left out).
    fn finish(&mut self) -> usize {
        if let Some(held) = self.held.take() {
            self.push(&held);
        }
        self.rows % self.bodies
    }
}

/// The metrics columns at every `stride`-th row and the last.
struct Metrics {
    stride: usize,
    /// Rows in the file.
    rows: usize,
    columns: Vec<Vec<f64>>,
}

impl Metrics {
    fn keeps(&self, k: usize) -> bool {
        k.is_multiple_of(self.stride) || k + 1 == self.rows
    }
}

fn read_trajectory_csv(path: &Path, frames: &mut Frames) -> Result<()> {
    let file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let d = frames.d;
    let fields = 3 + 2 * d;
    let mut lines = BufReader::new(file).lines();
    let header = lines.next().transpose()?.unwrap_or_default();
    if header.split(',').count() != fields {
        bail!("{}: line 1: expected a header of {fields} columns for dim = {d}, found {header:?}", path.display());
    }
    for (k, line) in lines.enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        csv_trajectory_row(&line, frames).with_context(|| format!("{}: line {}", path.display(), k + 2))?;
    }
    Ok(())
}

/// One line of `trajectory.csv`: `t,id,role,x…,v…`.
fn csv_trajectory_row(line: &str, frames: &mut Frames) -> Result<()> {
    let mut it = line.split(',');
    let mut next = |what: &str| it.next().with_context(|| format!("expected a {what} field"));
    let t: f64 = next("t")?.parse().context("t: expected a number")?;
    let id: i64 = next("id")?.parse().context("id: expected an integer")?;
    next("role")?;
    frames.row(t, id, |c| next("coordinate")?.parse().with_context(|| format!("column {}: expected a number", c + 4)))
}

fn read_metrics_csv(path: &Path, kept: &mut Metrics) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap_or_default().split(',').map(str::to_string).collect();
    let width = names.len();
    kept.columns = vec![Vec::new(); width];
    let rows: Vec<&str> = lines.collect();
    kept.rows = rows.len();
    for (k, line) in rows.iter().enumerate() {
        if !kept.keeps(k) {
            continue;
        }
        let values: Vec<&str> = line.split(',').collect();
        if values.len() != width {
            bail!("{}: line {}: expected {width} fields, found {}", path.display(), k + 2, values.len());
        }
        for (c, v) in values.iter().enumerate() {
            // `inf` (no obstacle in range) parses as infinity.
            let v: f64 = v.parse().with_context(|| {
                format!("{}: line {}: {}: expected a number, found {v:?}", path.display(), k + 2, names[c])
            })?;
            kept.columns[c].push(v);
        }
    }
    Ok(names)
}

/// Rows per record batch read from a Parquet file.
const READ_BATCH_ROWS: usize = 8192;

/// Opens a Parquet file for reading record batches; returns its rows too.
fn parquet_reader(path: &Path) -> Result<(ParquetRecordBatchReader, usize)> {
    let file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .with_context(|| format!("{}: expected a Parquet file written by `skein run`", path.display()))?;
    let rows = builder.metadata().file_metadata().num_rows();
    let reader = builder.with_batch_size(READ_BATCH_ROWS).build()?;
    Ok((reader, usize::try_from(rows).unwrap_or(0)))
}

/// Column `name` of `batch` as numbers: `f64`, or whole numbers widened.
fn numbers(batch: &RecordBatch, name: &str) -> Result<Vec<f64>> {
    let col = batch.column_by_name(name).with_context(|| format!("expected a column {name:?}"))?;
    match col.data_type() {
        DataType::Float64 => Ok(col.as_primitive::<Float64Type>().values().to_vec()),
        DataType::Int64 => Ok(col.as_primitive::<Int64Type>().values().iter().map(|&v| v as f64).collect()),
        other => bail!("{name}: expected numbers (Float64 or Int64), found {other}"),
    }
}

fn read_trajectory_parquet(path: &Path, frames: &mut Frames) -> Result<()> {
    let (reader, _) = parquet_reader(path)?;
    let axes = &["x", "y", "z"][..frames.d];
    let mut names: Vec<String> = axes.iter().map(|a| a.to_string()).collect();
    names.extend(axes.iter().map(|a| format!("v{a}")));
    for batch in reader {
        let batch = batch.with_context(|| format!("reading {}", path.display()))?;
        let at = |k: usize| format!("{}: row {}", path.display(), k + 1);
        let first = frames.rows;
        let t = numbers(&batch, "t").with_context(|| at(first))?;
        let ids = batch.column_by_name("id").with_context(|| format!("{}: expected a column \"id\"", at(first)))?;
        let Some(ids) = ids.as_primitive_opt::<Int64Type>() else {
            bail!("{}: id: expected Int64, found {}", at(first), ids.data_type());
        };
        // Checked to be strings; the roles are the scenario's.
        strings(&batch, "role").with_context(|| at(first))?;
        let coordinates: Vec<Vec<f64>> =
            names.iter().map(|n| numbers(&batch, n)).collect::<Result<_>>().with_context(|| at(first))?;
        for r in 0..batch.num_rows() {
            let k = frames.rows;
            frames.row(t[r], ids.value(r), |c| Ok(coordinates[c][r])).with_context(|| at(k))?;
        }
    }
    Ok(())
}

/// Checks that column `name` holds strings: plain or dictionary-encoded (as `skein run` writes it).
fn strings(batch: &RecordBatch, name: &str) -> Result<()> {
    let col = batch.column_by_name(name).with_context(|| format!("expected a column {name:?}"))?;
    let dictionary = col.as_dictionary_opt::<Int32Type>().is_some_and(|d| d.downcast_dict::<StringArray>().is_some());
    if col.as_string_opt::<i32>().is_some() || dictionary {
        return Ok(());
    }
    bail!("{name}: expected strings, found {}", col.data_type())
}

fn read_metrics_parquet(path: &Path, kept: &mut Metrics) -> Result<Vec<String>> {
    let (reader, rows) = parquet_reader(path)?;
    let names: Vec<String> = reader.schema().fields().iter().map(|f| f.name().clone()).collect();
    kept.rows = rows;
    kept.columns = vec![Vec::new(); names.len()];
    let mut k = 0;
    for batch in reader {
        let batch = batch.with_context(|| format!("reading {}", path.display()))?;
        let columns: Vec<Vec<f64>> = names
            .iter()
            .map(|n| numbers(&batch, n))
            .collect::<Result<_>>()
            .with_context(|| format!("{}: row {}", path.display(), k + 1))?;
        for r in 0..batch.num_rows() {
            if kept.keeps(k) {
                for (c, col) in columns.iter().enumerate() {
                    kept.columns[c].push(col[r]);
                }
            }
            k += 1;
        }
    }
    Ok(names)
}
