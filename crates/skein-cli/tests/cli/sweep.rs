//! `skein sweep`: each row is the summary of a separate `skein run` with
//! that value (or seed), field by field; the same CSV for any number of
//! threads; bad keys, values, ranges and seeds stop the sweep before any
//! run and write nothing; a failed run is a row; SIGINT keeps the finished
//! rows.

use std::fs;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::command::{interrupt, skein, text};

/// The paper-fig4 preset with `from` replaced by `to` in order.
fn fig4(edits: &[(&str, &str)]) -> String {
    let mut s = skein_cli::presets::find("paper-fig4").unwrap().toml.to_string();
    for (from, to) in edits {
        assert!(s.contains(from), "{from:?} not in paper-fig4");
        s = s.replacen(from, to, 1);
    }
    s
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// A finished `skein run`: its summary.json, parsed and as text.
struct Separate {
    summary: Value,
    text: String,
}

impl Separate {
    /// The number of a top-level key of summary.json, read from its text by
    /// Rust's (correctly rounded) parser: serde_json's default float parser
    /// may be one unit in the last place off, which would hide a difference
    /// of one unit.
    fn number(&self, key: &str) -> Option<f64> {
        let at = self.text.find(&format!("\"{key}\": ")).unwrap_or_else(|| panic!("no {key}")) + key.len() + 4;
        let raw = self.text[at..].split([',', '\n']).next().unwrap().trim();
        (raw != "null").then(|| raw.parse().unwrap_or_else(|_| panic!("{key}: {raw}")))
    }

    /// The largest of `final_formation_error`, read as [`Separate::number`] does.
    fn formation_error_max(&self) -> Option<f64> {
        let at = self.text.find("\"final_formation_error\": [").unwrap();
        let list = &self.text[at..][..self.text[at..].find(']').unwrap()];
        let list = &list[list.find('[').unwrap() + 1..];
        list.split(',')
            .map(str::trim)
            .filter(|x| !x.is_empty() && *x != "null")
            .map(|x| x.parse::<f64>().unwrap())
            .reduce(f64::max)
    }
}

/// `skein --threads 1 run ARGS --out OUT -q` in `dir`.
fn separate_run(dir: &Path, scenario: &[&str], out: &str) -> Separate {
    let mut args = vec!["--threads", "1", "run"];
    args.extend_from_slice(scenario);
    args.extend_from_slice(&["--out", out, "-q"]);
    let o = skein(&args, dir);
    assert!(o.status.success(), "{}", text(&o));
    let path = dir.join(out).join("summary.json");
    Separate { summary: json(&path), text: fs::read_to_string(&path).unwrap() }
}

/// The summary fields a sweep row holds under the same name.
const SAME_NAME: [&str; 9] = [
    "seed",
    "status",
    "t_reached",
    "final_max_velocity_error",
    "final_aa_position_error",
    "min_pair_distance",
    "collision_count",
    "min_obstacle_clearance",
    "lambda_min_La_min",
];

/// Asserts that a sweep row holds the figures of a run's summary.json, exactly.
fn assert_row_is_summary(row: &Value, s: &Separate) {
    for k in SAME_NAME {
        assert_eq!(row[k], s.summary[k], "{k}: row {row}\nsummary {}", s.text);
    }
    let max = s.summary["final_formation_error"].as_array().unwrap().iter().filter_map(Value::as_f64).reduce(f64::max);
    assert_eq!(row["final_formation_error_max"].as_f64(), max);
    assert!(row["wall_time_ms"].as_f64().unwrap() > 0.0, "{row}");
}

/// Asserts that a sweep.csv row holds the numbers of a run's summary.json, to the bit.
fn assert_csv_row_is_summary(header: &[String], row: &[String], s: &Separate) {
    for (col, field) in header.iter().zip(row) {
        let want = match col.as_str() {
            "status" => {
                assert_eq!(field, s.summary["status"].as_str().unwrap());
                continue;
            }
            "final_formation_error_max" => s.formation_error_max(),
            c if SAME_NAME.contains(&c) => s.number(c),
            _ => continue,
        };
        let got = (!field.is_empty()).then(|| field.parse::<f64>().unwrap());
        assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "{col}: {got:?} vs {want:?}");
    }
}

/// sweep.csv as a header and rows of fields, quotes honoured.
fn csv(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = fs::read_to_string(dir.join("sweep.csv")).unwrap();
    assert!(text.ends_with('\n'), "the last row is cut");
    let split = |line: &str| {
        let (mut fields, mut cur, mut quoted) = (Vec::new(), String::new(), false);
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '"' if quoted && chars.peek() == Some(&'"') => {
                    cur.push('"');
                    chars.next();
                }
                '"' => quoted = !quoted,
                ',' if !quoted => fields.push(std::mem::take(&mut cur)),
                c => cur.push(c),
            }
        }
        fields.push(cur);
        fields
    };
    let mut lines = text.lines();
    let header = split(lines.next().unwrap());
    let rows: Vec<Vec<String>> = lines.map(split).collect();
    for r in &rows {
        assert_eq!(r.len(), header.len(), "{r:?}");
    }
    (header, rows)
}

#[test]
fn rows_equal_separate_runs_of_each_value() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["--threads", "2", "sweep", "--param", "gains.a", "--values", "5,10,20", "--out", "s"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let sweep = json(&tmp.path().join("s/sweep.json"));
    assert_eq!(sweep["status"], "ok");
    assert_eq!(sweep["param"], "gains.a");
    assert_eq!(sweep["values"], serde_json::json!([5, 10, 20]));
    assert_eq!(
        (sweep["runs"].as_u64(), sweep["finished"].as_u64(), sweep["failed"].as_u64()),
        (Some(3), Some(3), Some(0))
    );
    let preset = skein_cli::presets::find("paper-fig4").unwrap().toml;
    assert_eq!(sweep["scenario_sha256"], skein_cli::scenario::sha256_hex(preset));
    assert_eq!(fs::read_to_string(tmp.path().join("s/scenario.toml")).unwrap(), preset);
    let rows = sweep["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let (header, csv_rows) = csv(&tmp.path().join("s"));
    assert_eq!(header[0], "gains.a");
    for (k, a) in ["5", "10", "20"].iter().enumerate() {
        fs::write(tmp.path().join(format!("a{a}.toml")), fig4(&[("a = 10.0", &format!("a = {a}"))])).unwrap();
        let s = separate_run(tmp.path(), &[&format!("a{a}.toml")], &format!("r{a}"));
        assert_eq!(rows[k]["value"].to_string(), *a);
        assert_row_is_summary(&rows[k], &s);
        assert_csv_row_is_summary(&header, &csv_rows[k], &s);
        assert_eq!(csv_rows[k][0], *a);
    }
    // λ_min(La) on the paper's graph with a = b = 10 is 5(5 − √21) (README).
    let closed = 5.0 * (5.0 - 21f64.sqrt());
    assert!((rows[1]["lambda_min_La_min"].as_f64().unwrap() - closed).abs() < 1e-12, "{}", rows[1]);
    assert_ne!(rows[0]["lambda_min_La_min"], rows[1]["lambda_min_La_min"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("3 runs on 2 threads") && stdout.contains("3 ok, 0 failed"), "{stdout}");
}

#[test]
fn seeds_equal_separate_runs_with_that_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(
        &["sweep", "--param", "gains.b", "--values", "10", "--seeds", "0..3", "--out", "s", "--json"],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    let sweep = json(&tmp.path().join("s/sweep.json"));
    // --json prints sweep.json itself.
    assert_eq!(serde_json::from_slice::<Value>(&o.stdout).unwrap(), sweep);
    assert_eq!(sweep["seeds"], serde_json::json!([0, 1, 2]));
    let rows = sweep["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let (header, csv_rows) = csv(&tmp.path().join("s"));
    for (k, row) in rows.iter().enumerate() {
        let seed = k.to_string();
        let s = separate_run(tmp.path(), &["--preset", "paper-fig4", "--seed", &seed], &format!("r{k}"));
        assert_eq!(row["seed"], k as u64);
        assert_row_is_summary(row, &s);
        assert_csv_row_is_summary(&header, &csv_rows[k], &s);
    }
    // Different seeds, different starts.
    assert_ne!(rows[0]["min_pair_distance"], rows[1]["min_pair_distance"]);
}

#[test]
fn a_known_key_missing_from_the_file_is_created() {
    let tmp = tempfile::tempdir().unwrap();
    // No [gains] table: a, b and k_l take their defaults (10).
    let gains = "[gains]\na = 10.0\nb = 10.0\nk_l = 10.0\nleader_potential = \"sigma\"\n";
    fs::write(tmp.path().join("bare.toml"), fig4(&[(gains, "")])).unwrap();
    fs::write(tmp.path().join("a5.toml"), fig4(&[("a = 10.0", "a = 5.0")])).unwrap();
    let o = skein(&["sweep", "bare.toml", "--param", "gains.a", "--values", "5", "--out", "s"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let row = &json(&tmp.path().join("s/sweep.json"))["rows"][0];
    assert_row_is_summary(row, &separate_run(tmp.path(), &["a5.toml"], "r"));
    let default = separate_run(tmp.path(), &["bare.toml"], "r10");
    assert_ne!(row["lambda_min_La_min"], default.summary["lambda_min_La_min"]);
}

/// sweep.csv without its wall-time column.
fn csv_without_wall_time(dir: &Path) -> Vec<Vec<String>> {
    let (header, rows) = csv(dir);
    let wall = header.iter().position(|h| h == "wall_time_ms").unwrap();
    std::iter::once(header)
        .chain(rows)
        .map(|mut r| {
            r.remove(wall);
            r
        })
        .collect()
}

#[test]
fn the_csv_is_the_same_for_one_and_two_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let mut wall = Vec::new();
    for threads in ["1", "2"] {
        let out = format!("t{threads}");
        let args = [
            "--threads",
            threads,
            "sweep",
            "--param",
            "gains.a",
            "--values",
            "5:20:5",
            "--seeds",
            "0..3",
            "--out",
            &out,
        ];
        let start = Instant::now();
        let o = skein(&args, tmp.path());
        wall.push(start.elapsed().as_secs_f64());
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(json(&tmp.path().join(&out).join("sweep.json"))["threads"], threads.parse::<u64>().unwrap());
    }
    let (one, two) = (csv_without_wall_time(&tmp.path().join("t1")), csv_without_wall_time(&tmp.path().join("t2")));
    assert_eq!(one.len(), 1 + 4 * 3);
    assert_eq!(one, two);
    // By value, then seed.
    let order: Vec<(&str, &str)> = one[1..].iter().map(|r| (r[0].as_str(), r[1].as_str())).collect();
    assert_eq!(&order[..4], &[("5", "0"), ("5", "1"), ("5", "2"), ("10", "0")]);
    // Reported, not asserted: the machine is shared.
    eprintln!(
        "sweep of 12 paper-fig4 runs: {:.3} s on 1 thread, {:.3} s on 2 ({:.2}x)",
        wall[0],
        wall[1],
        wall[0] / wall[1]
    );
}

#[test]
fn bad_input_names_the_problem_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: &[(&[&str], &[&str])] = &[
        (&["--param", "gains.aa", "--values", "1"], &["--param gains.aa", "unknown key `aa`", "did you mean `a`?"]),
        (&["--param", "nosuch.key", "--values", "1"], &["unknown key `nosuch`", "at the top level"]),
        (&["--param", "gains.a.b", "--values", "1"], &["found the key `b` after `gains.a`"]),
        (
            &["--param", "gains.a", "--values", "5,x"],
            &["with gains.a = \"x\"", "gains.a: found the string \"x\", expected a number > 0", "no run was started"],
        ),
        (&["--param", "gains.a", "--values", "5,-1,10"], &["with gains.a = -1", "found -1, expected a number > 0"]),
        (
            &["--param", "potential.d_a", "--values", "20"],
            &["potential.d_a: found 20, expected less than potential.range"],
        ),
        (&["--param", "alliances.0.offset", "--values", "[1.0]"], &["alliances[0].offset: found 1 number, expected 2"]),
        (&["--param", "alliances.4.aa", "--values", "1"], &["found the index 4, expected one below 1"]),
        (&["--param", "gains.a", "--values", "0:1:0"], &["--values", "expected a step > 0"]),
        (&["--param", "gains.a", "--values", "1:0:0.1"], &["below start"]),
        (&["--param", "gains.a", "--values", "1:x:0.1"], &["found stop \"x\"", "expected a finite number"]),
        (&["--param", "gains.a", "--values", ""], &["--values: found an empty list"]),
        (&["--param", "gains.a", "--values", "1,,2"], &["value 2 of \"1,,2\" is empty"]),
        (&["--param", "gains.a", "--values", "1", "--seeds", "3..3"], &["--seeds: 3..3 is empty"]),
        (&["--param", "gains.a", "--values", "1", "--seeds", "a..b"], &["--seeds: found \"a\""]),
        (&["--param", "seed", "--values", "1,2", "--seeds", "0..2"], &["both set the seed"]),
    ];
    for (args, says) in cases {
        let mut all = vec!["sweep"];
        all.extend_from_slice(args);
        all.extend_from_slice(&["--out", "o"]);
        let o = skein(&all, tmp.path());
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {t}");
        for s in *says {
            assert!(t.contains(s), "{args:?}: expected {s:?} in\n{t}");
        }
        assert!(!t.contains("panicked"), "{t}");
        let left: Vec<_> = fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert!(left.is_empty(), "{args:?} wrote {left:?}");
    }
}

#[test]
fn an_existing_folder_needs_force() {
    let tmp = tempfile::tempdir().unwrap();
    // Default sweeps each get a fresh folder; `latest` links to the newest.
    for value in ["10", "20"] {
        let o = skein(&["sweep", "--param", "gains.a", "--values", value], tmp.path());
        assert!(o.status.success(), "{}", text(&o));
    }
    let root = tmp.path().join("out/paper-fig4-sweep");
    let mut firsts: Vec<String> = fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap() != "latest")
        .map(|p| csv(&p).1[0][0].clone())
        .collect();
    firsts.sort();
    assert_eq!(firsts, ["10", "20"]);
    assert_eq!(csv(&root.join("latest")).1[0][0], "20");
    // An explicit --out is replaced only with --force.
    let args = ["sweep", "--param", "gains.a", "--values", "10", "--out", "s"];
    assert!(skein(&args, tmp.path()).status.success());
    let out = tmp.path().join("s");
    let before = fs::read(out.join("sweep.csv")).unwrap();
    let o = skein(&["sweep", "--param", "gains.a", "--values", "5", "--out", "s"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("pass --force"), "{}", text(&o));
    assert_eq!(fs::read(out.join("sweep.csv")).unwrap(), before);
    let o = skein(&["sweep", "--param", "gains.a", "--values", "5", "--out", "s", "--force"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(csv(&out).1[0][0], "5");
    let mut names: Vec<_> = fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    names.sort();
    assert_eq!(names, ["out", "s"]);
}

#[test]
fn a_failed_run_is_a_row_not_an_abort() {
    let tmp = tempfile::tempdir().unwrap();
    // RK4 at dt = 0.01 is stable with a = 10 and blows up with a = 1000
    // (a·dt·λ(L) ≈ 40, tests/cli/faults.rs).
    let rk4 = fig4(&[("integrator = \"dopri5\"", "integrator = \"rk4\""), ("output_dt = 0.01", "output_dt = 0.05")]);
    fs::write(tmp.path().join("rk4.toml"), rk4).unwrap();
    let o = skein(&["sweep", "rk4.toml", "--param", "gains.a", "--values", "1000,10", "--out", "s"], tmp.path());
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let rows = json(&tmp.path().join("s/sweep.json"))["rows"].as_array().unwrap().clone();
    assert_eq!(rows.len(), 2);
    assert_eq!((rows[0]["status"].as_str(), rows[1]["status"].as_str()), (Some("failed"), Some("ok")));
    let reason = rows[0]["reason"].as_str().unwrap();
    assert!(reason.contains("became non-finite"), "{reason}");
    let t = rows[0]["t_reached"].as_f64().unwrap();
    assert!(t > 0.0 && t < 50.0, "{t}");
    assert_eq!(rows[1]["t_reached"], 50.0);
    // The reason (it has commas) survives the CSV.
    let (header, csv_rows) = csv(&tmp.path().join("s"));
    assert_eq!(header.last().unwrap(), "reason");
    assert_eq!(csv_rows[0].last().unwrap(), reason);
    assert_eq!(csv_rows[1].last().unwrap(), "");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("1 ok, 1 failed") && stdout.contains(reason), "{stdout}");
}

#[test]
fn sigint_keeps_the_finished_rows() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("f.toml"), fig4(&[("output_dt = 0.01", "output_dt = 1.0")])).unwrap();
    // One thread: the 1 s run ends, then the 10⁶ s run would take minutes.
    let child = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["--threads", "1", "sweep", "f.toml", "--param", "sim.t_end", "--values", "1,1e6", "--out", "o"])
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let partial = tmp.path().join(format!(".o.skein-staging-{}", child.id())).join("sweep.csv");
    let start = Instant::now();
    while fs::read_to_string(&partial).map_or(true, |t| t.lines().count() < 2) {
        assert!(start.elapsed() < Duration::from_secs(30), "the first run never finished");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    let o = interrupt(child);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let sweep = json(&tmp.path().join("o/sweep.json"));
    assert_eq!(sweep["status"], "interrupted");
    assert_eq!((sweep["runs"].as_u64(), sweep["finished"].as_u64()), (Some(2), Some(1)));
    assert!(sweep["reason"].as_str().unwrap().contains("1 of 2 runs finished"), "{sweep}");
    assert_eq!(sweep["rows"][0]["t_reached"], 1.0);
    assert_eq!(csv(&tmp.path().join("o")).1.len(), 1);
    assert!(!partial.parent().unwrap().exists(), "the temporary folder was left behind");
    assert!(String::from_utf8_lossy(&o.stdout).contains("INTERRUPTED"), "{}", text(&o));
}

#[test]
fn a_syntax_error_in_the_file_gives_its_line() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("broken.toml"), fig4(&[("k_l = 10.0", "k_l = = 10.0")])).unwrap();
    let o = skein(&["sweep", "broken.toml", "--param", "gains.a", "--values", "5", "--out", "o"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let line = fig4(&[]).lines().position(|l| l.starts_with("k_l = ")).unwrap() + 1;
    assert!(text(&o).contains(&format!("broken.toml: TOML parse error at line {line}")), "{}", text(&o));
    assert!(!tmp.path().join("o").exists());
}
