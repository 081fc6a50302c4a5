//! `[output] format = "parquet" | "both"`: the Parquet tables hold the CSV
//! tables' values bit for bit, in row groups of `row_group_rows`; `skein
//! plot` reads a Parquet-only folder; a failed or interrupted run leaves
//! valid Parquet files with the rows before the fault; memory stays flat
//! over a ten times longer run.

use std::fs::{self, File};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int32Type, Int64Type};
use arrow_array::{Array, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use skein_cli::rundata::RunData;

use crate::command::{THREE_D, interrupt, skein, text};
use crate::faults::{blow_up, fig4, peak_rss};

/// A Parquet file, read whole: its batches and row-group sizes.
struct Read {
    batches: Vec<RecordBatch>,
    row_groups: Vec<i64>,
}

fn read_parquet(path: &Path) -> Read {
    let file = File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap_or_else(|e| panic!("{}: not a valid Parquet file: {e}", path.display()));
    let row_groups = builder.metadata().row_groups().iter().map(|g| g.num_rows()).collect();
    let batches = builder.build().unwrap().collect::<Result<Vec<_>, _>>().unwrap();
    Read { batches, row_groups }
}

/// Every cell of a Parquet table, as the text a CSV cell would hold after
/// parsing: a number's bits, an integer, a string.
#[derive(Debug, PartialEq)]
enum Cell {
    /// `f64::to_bits`, all NaNs as one (CSV writes every NaN as `NaN`).
    Float(u64),
    Int(i64),
    Text(String),
}

fn float_cell(v: f64) -> Cell {
    Cell::Float(if v.is_nan() { f64::NAN.to_bits() } else { v.to_bits() })
}

/// Column names and rows of a Parquet file, with each column's type checked
/// against `kind(name)`.
fn parquet_rows(path: &Path, kind: impl Fn(&str) -> char) -> (Vec<String>, Vec<Vec<Cell>>) {
    let read = read_parquet(path);
    let schema = read.batches[0].schema();
    let names: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
    let mut rows = Vec::new();
    for b in &read.batches {
        let start = rows.len();
        rows.extend((0..b.num_rows()).map(|_| Vec::new()));
        for (c, name) in names.iter().enumerate() {
            let col = b.column(c);
            assert_eq!(col.null_count(), 0, "{name}");
            let want = kind(name);
            let cells: Vec<Cell> = match (want, col.data_type()) {
                ('f', DataType::Float64) => {
                    col.as_primitive::<Float64Type>().values().iter().map(|&v| float_cell(v)).collect()
                }
                ('i', DataType::Int64) => {
                    col.as_primitive::<Int64Type>().values().iter().map(|&v| Cell::Int(v)).collect()
                }
                ('s', DataType::Dictionary(k, v)) if **k == DataType::Int32 && **v == DataType::Utf8 => {
                    let d = col.as_dictionary::<Int32Type>();
                    let values = d.values().as_string::<i32>();
                    d.keys().values().iter().map(|&k| Cell::Text(values.value(k as usize).to_string())).collect()
                }
                (w, t) => panic!("{}: column {name}: expected kind {w}, found {t}", path.display()),
            };
            for (r, cell) in cells.into_iter().enumerate() {
                rows[start + r].push(cell);
            }
        }
    }
    (names, rows)
}

/// Header and rows of a CSV file, each cell parsed by `kind(name)`.
fn csv_rows(path: &Path, kind: impl Fn(&str) -> char) -> (Vec<String>, Vec<Vec<Cell>>) {
    let text = fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), names.len(), "{l}");
            cells
                .iter()
                .zip(&names)
                .map(|(v, name)| match kind(name) {
                    'f' => float_cell(v.parse().unwrap_or_else(|_| panic!("{name}: {v}"))),
                    'i' => Cell::Int(v.parse().unwrap_or_else(|_| panic!("{name}: {v}"))),
                    _ => Cell::Text(v.to_string()),
                })
                .collect()
        })
        .collect();
    (names, rows)
}

/// `f` for numbers, `i` for integers, `s` for strings, as `skein run` types them.
fn trajectory_kind(name: &str) -> char {
    match name {
        "id" => 'i',
        "role" => 's',
        _ => 'f',
    }
}

fn metrics_kind(name: &str) -> char {
    if name == "graph_switches" { 'i' } else { 'f' }
}

/// Runs `body` with `[output]` lines appended, into `dir/out`; returns the folder.
fn run_with_output(dir: &Path, out: &str, body: &str, output: &str) -> std::path::PathBuf {
    let file = format!("{out}.toml");
    fs::write(dir.join(&file), format!("{body}\n[output]\n{output}\n")).unwrap();
    let o = skein(&["run", &file, "--out", out], dir);
    assert!(o.status.success(), "{}", text(&o));
    dir.join(out)
}

#[test]
fn both_formats_hold_the_same_values_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    // Two alliances, proximity switching (graph_switches > 0) and an
    // obstacle on the leader's path (min_obstacle_clearance); and a 3-D run.
    let mut proximity = skein_cli::presets::find("proximity-2x6").unwrap().toml.to_string();
    proximity.push_str("\n[[obstacles]]\ncenter = [20.0, 12.0]\ndetect = 3.0\ncritical = 1.0\n");
    for (name, body, rows_per_time) in [("prox", proximity.as_str(), 13), ("three", THREE_D, 4)] {
        let out = run_with_output(tmp.path(), name, body, "format = \"both\"\nrow_group_rows = 1000");
        for (stem, kind) in [("trajectory", trajectory_kind as fn(&str) -> char), ("metrics", metrics_kind)] {
            let (csv_names, csv) = csv_rows(&out.join(format!("{stem}.csv")), kind);
            let (pq_names, pq) = parquet_rows(&out.join(format!("{stem}.parquet")), kind);
            assert_eq!(pq_names, csv_names, "{name} {stem}");
            assert_eq!(pq.len(), csv.len(), "{name} {stem}");
            for (r, (a, b)) in pq.iter().zip(&csv).enumerate() {
                assert_eq!(a, b, "{name} {stem}: row {r}");
            }
            // Whole row groups of 1000 rows, the last one partial.
            let groups = read_parquet(&out.join(format!("{stem}.parquet"))).row_groups;
            assert_eq!(groups.len(), csv.len().div_ceil(1000), "{name} {stem}: {groups:?}");
            assert!(groups[..groups.len() - 1].iter().all(|&g| g == 1000), "{name} {stem}: {groups:?}");
            assert_eq!(groups.iter().sum::<i64>() as usize, csv.len());
        }
        let traj = fs::read_to_string(out.join("trajectory.csv")).unwrap();
        assert_eq!((traj.lines().count() - 1) % rows_per_time, 0, "{name}");
    }
    // The columns that make this test more than a copy of numbers.
    let (names, rows) = csv_rows(&tmp.path().join("prox/metrics.csv"), metrics_kind);
    let col = |n: &str| names.iter().position(|c| c == n).unwrap();
    let (switches, clearance) = (col("graph_switches"), col("min_obstacle_clearance"));
    assert!(matches!(rows.last().unwrap()[switches], Cell::Int(s) if s > 0));
    let nearest = rows.iter().map(|r| match r[clearance] {
        Cell::Float(b) => f64::from_bits(b),
        _ => unreachable!(),
    });
    assert!(nearest.fold(f64::INFINITY, f64::min) < 3.0, "the swarm never came within the detection radius");
    assert!(names.contains(&"formation_error_2".to_string()));
}

#[test]
fn a_parquet_only_run_reads_back_as_its_csv_twin_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let body = fig4(&[("t_end = 50.0", "t_end = 10.0")]);
    let pq = run_with_output(tmp.path(), "pq", &body, "format = \"parquet\"");
    let csv = run_with_output(tmp.path(), "csv", &body, "format = \"csv\"");
    let mut names: Vec<String> =
        fs::read_dir(&pq).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    assert_eq!(names, [".skein-output.json", "metrics.parquet", "scenario.toml", "summary.json", "trajectory.parquet"]);
    // What plot and view read: every kept frame and metric, equal. 1001
    // samples; at most 100 frames: stride ⌈1001 / 99⌉ = 11, samples 0, 11,
    // …, 990 and the last, 92 frames.
    for (max_frames, frames) in [(100, 92), (5000, 1001)] {
        let (a, b) = (RunData::read(&pq, max_frames).unwrap(), RunData::read(&csv, max_frames).unwrap());
        assert_eq!(a.frames(), b.frames(), "{max_frames}");
        assert_eq!(a.frames(), frames);
        assert_eq!(a.t, b.t);
        assert_eq!(a.pos, b.pos);
        assert_eq!(a.vel, b.vel);
        assert_eq!(a.roles, b.roles);
        assert_eq!(a.metric_names, b.metric_names);
        for (x, y) in a.metrics.iter().zip(&b.metrics) {
            assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits() || (p.is_nan() && q.is_nan())));
        }
        assert_eq!(*a.t.last().unwrap(), 10.0);
    }
    let o = skein(&["plot", "pq"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(pq.join("plots/trajectories.png").exists(), "{}", text(&o));
    let o = skein(&["view", "pq"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
}

/// Trajectory rows of a Parquet file: `(t, id)`, with every number finite.
fn trajectory_rows(path: &Path) -> Vec<(f64, i64)> {
    let (names, rows) = parquet_rows(path, trajectory_kind);
    assert_eq!(names, ["t", "id", "role", "x", "y", "vx", "vy"]);
    rows.iter()
        .map(|r| {
            for c in r {
                if let Cell::Float(bits) = c {
                    assert!(f64::from_bits(*bits).is_finite(), "{r:?}");
                }
            }
            let (Cell::Float(t), Cell::Int(id)) = (&r[0], &r[1]) else { panic!("{r:?}") };
            (f64::from_bits(*t), *id)
        })
        .collect()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_blown_up_parquet_run_is_valid_and_keeps_the_rows_before_the_fault() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("blow.toml"), blow_up() + "\n[output]\nformat = \"parquet\"\nrow_group_rows = 7\n")
        .unwrap();
    let o = skein(&["run", "blow.toml", "--out", "o"], tmp.path());
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let out = tmp.path().join("o");
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    let t = s["t_reached"].as_f64().unwrap();
    // Every output time (every 0.05 s) up to the fault, leader and 4 agents.
    let samples = (t / 0.05 + 1e-9).floor() as usize + 1;
    assert!(samples >= 3, "{samples}");
    let rows = trajectory_rows(&out.join("trajectory.parquet"));
    assert_eq!(rows.len(), 5 * samples);
    for (k, &(rt, id)) in rows.iter().enumerate() {
        assert_eq!(id, (k % 5) as i64);
        assert!((rt - (k / 5) as f64 * 0.05).abs() < 1e-9 && rt <= t, "{rt} vs {t}");
    }
    // 7-row groups: the last, partial one was written when the run ended.
    let groups = read_parquet(&out.join("trajectory.parquet")).row_groups;
    assert_eq!(groups.len(), rows.len().div_ceil(7));
    let (_, metrics) = parquet_rows(&out.join("metrics.parquet"), metrics_kind);
    assert_eq!(metrics.len(), samples);
}

#[test]
fn an_interrupted_parquet_run_is_valid_and_keeps_its_rows() {
    let tmp = tempfile::tempdir().unwrap();
    let body = fig4(&[("t_end = 50.0", "t_end = 1e6"), ("output_dt = 0.01", "output_dt = 1.0")]);
    fs::write(tmp.path().join("long.toml"), body + "\n[output]\nformat = \"parquet\"\n").unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["run", "long.toml", "--out", "o"])
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let staging = tmp.path().join(format!(".o.skein-staging-{}", child.id()));
    let start = Instant::now();
    while !staging.join("trajectory.parquet").exists() {
        assert!(start.elapsed() < Duration::from_secs(20), "the run never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let o = interrupt(child);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let out = tmp.path().join("o");
    assert_eq!(summary(&out)["status"], "interrupted");
    let t = summary(&out)["t_reached"].as_f64().unwrap();
    // Fewer rows than one row group (65 536): all of them were still in
    // the builders when the signal came.
    let rows = trajectory_rows(&out.join("trajectory.parquet"));
    assert!(rows.len() >= 10 && rows.len().is_multiple_of(5), "{} rows", rows.len());
    let last_t = rows.last().unwrap().0;
    assert!(last_t <= t);
    assert_eq!(rows.len() / 5, last_t as usize + 1, "one sample per second up to {last_t}");
    assert_eq!(read_parquet(&out.join("metrics.parquet")).row_groups.iter().sum::<i64>() as usize, rows.len() / 5);
}

/// [`peak_rss`] of a Parquet-only run in row groups of 2048 rows, on one
/// thread (one malloc arena, so peak RSS varies less between runs).
fn parquet_peak_rss(dir: &Path, t_end: f64) -> (u64, u64) {
    let output = "\n[output]\nformat = \"parquet\"\nrow_group_rows = 2048\n";
    peak_rss(dir, t_end, output, &["--threads", "1"], "trajectory.parquet")
}

#[test]
fn parquet_memory_stays_flat_over_a_ten_times_longer_run() {
    if !Path::new("/proc/self/status").exists() {
        eprintln!("no /proc/self/status: peak RSS is not measurable here");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    // 25 s: 2501 samples, so both tables already fill a row group (2048
    // rows) and the short run reaches the writer's steady state.
    let (short, short_bytes) = parquet_peak_rss(tmp.path(), 25.0);
    let (long, long_bytes) = parquet_peak_rss(tmp.path(), 250.0);
    eprintln!(
        "peak RSS: {short} kB for t_end = 25 ({short_bytes} bytes of trajectory.parquet), {long} kB for t_end = 250 ({long_bytes} bytes)"
    );
    // Holding the rows would add at least the encoded file, 3.7 MB (their
    // Arrow arrays, 45 bytes a row, about 10 MB); what may grow is the
    // footer, under 1 kB per column chunk: 539 more chunks here (measured:
    // 3–7 % more, the same 10 % bound as the CSV test in faults.rs).
    assert!(long_bytes > 9 * short_bytes && long_bytes - short_bytes > 3_000_000, "{short_bytes} {long_bytes}");
    assert!(long as f64 <= 1.1 * short as f64, "peak RSS grew from {short} kB to {long} kB");
}
