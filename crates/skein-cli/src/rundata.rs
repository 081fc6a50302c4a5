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
//! below a pixel), frame-major: `pos[(f · (N+1) + b) · D + k]` for frame `f`,
//! body `b` (0 the virtual leader, `1..=N` the agents) and component `k`.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int32Type, Int64Type};
use arrow_array::{ArrayAccessor, RecordBatch, RecordBatchReader, StringArray, TypedDictionaryArray};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};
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
    /// Metrics column names (the header of `metrics.csv`).
    pub metric_names: Vec<String>,
    /// Metrics columns at the kept samples.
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

    /// The metrics column called `name`, if present.
    pub fn metric(&self, name: &str) -> Option<&[f64]> {
        self.metric_names.iter().position(|c| c == name).map(|k| self.metrics[k].as_slice())
    }

    /// Whether agent `i` (1-based) is an AA.
    pub fn is_aa(&self, i: usize) -> bool {
        self.roles[i - 1] == "aa"
    }

    /// `dir/STEM.csv`, or `dir/STEM.parquet` when there is no CSV file.
    fn table(&self, stem: &str) -> (PathBuf, bool) {
        let csv = self.dir.join(format!("{stem}.csv"));
        let parquet = self.dir.join(format!("{stem}.parquet"));
        if !csv.exists() && parquet.exists() { (parquet, true) } else { (csv, false) }
    }

    fn read_trajectory(&mut self) -> Result<()> {
        let (path, parquet) = self.table("trajectory");
        let mut frames = Frames::new(self.n, self.dim, self.stride);
        if parquet {
            read_trajectory_parquet(&path, &mut frames)?;
        } else {
            read_trajectory_csv(&path, &mut frames)?;
        }
        let rows = frames.rows;
        let bodies = self.n + 1;
        if rows == 0 || !rows.is_multiple_of(bodies) {
            bail!(
                "{}: expected whole blocks of {bodies} rows (leader + {} agents), found {rows} rows",
                path.display(),
                self.n
            );
        }
        frames.finish();
        self.roles = frames.roles;
        self.t = frames.t;
        self.pos = frames.pos;
        self.vel = frames.vel;
        Ok(())
    }

    fn read_metrics(&mut self) -> Result<()> {
        let (path, parquet) = self.table("metrics");
        let mut kept = Metrics { stride: self.stride, rows: 0, columns: Vec::new() };
        self.metric_names =
            if parquet { read_metrics_parquet(&path, &mut kept)? } else { read_metrics_csv(&path, &mut kept)? };
        self.metrics = kept.columns;
        let kept_rows = self.metrics.first().map_or(0, Vec::len);
        if kept_rows != self.t.len() {
            bail!(
                "{}: expected one row per output time ({} kept of the trajectory), found {kept_rows}",
                path.display(),
                self.t.len(),
            );
        }
        Ok(())
    }
}

/// The trajectory, decimated while it is read: one block of `N + 1` rows
/// per output time, every `stride`-th block kept and always the last, so
/// the block being read is held until the next starts.
struct Frames {
    d: usize,
    bodies: usize,
    stride: usize,
    block_t: f64,
    block_pos: Vec<f32>,
    block_vel: Vec<f32>,
    roles: Vec<String>,
    /// Rows read.
    rows: usize,
    last_kept: usize,
    t: Vec<f64>,
    pos: Vec<f32>,
    vel: Vec<f32>,
}

impl Frames {
    fn new(n: usize, d: usize, stride: usize) -> Self {
        let bodies = n + 1;
        Self {
            d,
            bodies,
            stride,
            block_t: 0.0,
            block_pos: vec![0.0; bodies * d],
            block_vel: vec![0.0; bodies * d],
            roles: vec![String::new(); n],
            rows: 0,
            last_kept: usize::MAX,
            t: Vec::new(),
            pos: Vec::new(),
            vel: Vec::new(),
        }
    }

    /// Row `rows` (0-based): its time, id and role; `coordinate(c)` gives
    /// column `c` of `x…, v…`. Fails on an id out of order.
    fn row(&mut self, t: f64, id: i64, role: &str, mut coordinate: impl FnMut(usize) -> Result<f64>) -> Result<()> {
        let (d, k) = (self.d, self.rows);
        let (block, b) = (k / self.bodies, k % self.bodies);
        if b == 0 && k > 0 && (block - 1).is_multiple_of(self.stride) {
            self.push_frame();
            self.last_kept = block - 1;
        }
        if id != b as i64 {
            bail!("id: expected {b} (rows per time: leader 0, then 1..={}), found {id}", self.bodies - 1);
        }
        if block == 0 && b > 0 {
            self.roles[b - 1] = role.to_string();
        }
        // Every block is read: any may turn out to be the last one.
        self.block_t = t;
        for c in 0..2 * d {
            let v = coordinate(c)?;
            let dst = if c < d { &mut self.block_pos } else { &mut self.block_vel };
            dst[b * d + c % d] = v as f32;
        }
        self.rows += 1;
        Ok(())
    }

    fn push_frame(&mut self) {
        self.t.push(self.block_t);
        self.pos.extend_from_slice(&self.block_pos);
        self.vel.extend_from_slice(&self.block_vel);
    }

    /// Keeps the last block, if not kept already.
    fn finish(&mut self) {
        let last = self.rows / self.bodies - 1;
        if last != self.last_kept {
            self.push_frame();
        }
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
    let role = next("role")?.to_string();
    frames.row(t, id, &role, |c| {
        next("coordinate")?.parse().with_context(|| format!("column {}: expected a number", c + 4))
    })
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
        let roles = Strings::of(&batch, "role").with_context(|| at(first))?;
        let coordinates: Vec<Vec<f64>> =
            names.iter().map(|n| numbers(&batch, n)).collect::<Result<_>>().with_context(|| at(first))?;
        for r in 0..batch.num_rows() {
            let k = frames.rows;
            frames.row(t[r], ids.value(r), roles.value(r), |c| Ok(coordinates[c][r])).with_context(|| at(k))?;
        }
    }
    Ok(())
}

/// A string column: plain or dictionary-encoded (as `skein run` writes it).
enum Strings<'a> {
    Plain(&'a StringArray),
    Dictionary(TypedDictionaryArray<'a, Int32Type, StringArray>),
}

impl<'a> Strings<'a> {
    fn of(batch: &'a RecordBatch, name: &str) -> Result<Self> {
        let col = batch.column_by_name(name).with_context(|| format!("expected a column {name:?}"))?;
        if let Some(s) = col.as_string_opt::<i32>() {
            return Ok(Strings::Plain(s));
        }
        if let Some(d) = col.as_dictionary_opt::<Int32Type>()
            && let Some(typed) = d.downcast_dict::<StringArray>()
        {
            return Ok(Strings::Dictionary(typed));
        }
        bail!("{name}: expected strings, found {}", col.data_type())
    }

    fn value(&self, r: usize) -> &'a str {
        match self {
            Strings::Plain(s) => s.value(r),
            Strings::Dictionary(d) => d.value(r),
        }
    }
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
