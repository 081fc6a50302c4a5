//! `skein tune`: the same command gives the same table for any number of
//! threads; a tune resumed from a cut table is the uninterrupted one; the
//! best point is the smallest objective of the table and best.toml runs
//! with it; SIGINT keeps the table, and resuming it gives the uninterrupted
//! tune; bad ranges, keys and budgets stop it before any run and write
//! nothing.

use std::fs;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::command::{interrupt, skein, text};

/// paper-fig4 shortened to 12 s (a fast run), settling to 0.1, with a `[tune]` section.
fn scenario(dir: &Path) -> String {
    let s = skein_cli::presets::find("paper-fig4").unwrap().toml.to_string();
    let s = s.replacen("t_end = 50.0", "t_end = 12.0", 1).replacen("output_dt = 0.01", "output_dt = 0.05", 1);
    let s = s + "\n[analysis]\nsettle_tolerance = 0.1\n\n[tune]\naa_weight = 0.0\ndistance_margin = 0.1\n";
    fs::write(dir.join("fig4.toml"), s).unwrap();
    "fig4.toml".into()
}

const KEYS: [&str; 6] = ["--param", "gains.a=2..40", "--log", "gains.a", "--param", "gains.b=2..40"];

fn tune(dir: &Path, extra: &[&str]) -> std::process::Output {
    let file = scenario(dir);
    let mut args = vec!["tune", file.as_str()];
    args.extend(KEYS);
    args.extend(["--seeds", "0..2", "--test-seeds", "5..7", "--population", "4"]);
    args.extend(extra);
    skein(&args, dir)
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_same_tune_for_any_thread_count_and_resumed_from_a_cut_table() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let one = tune(d, &["--budget", "12", "--out", "one", "--threads", "1"]);
    assert!(one.status.success(), "{}", text(&one));
    let two = tune(d, &["--budget", "12", "--out", "two", "--threads", "2"]);
    assert!(two.status.success(), "{}", text(&two));
    let csv = fs::read_to_string(d.join("one/tune.csv")).unwrap();
    assert_eq!(csv, fs::read_to_string(d.join("two/tune.csv")).unwrap());
    assert_eq!(csv.lines().count(), 1 + 12);
    // Cut the table inside its second generation, as a Ctrl-C there leaves it, and resume.
    fs::create_dir(d.join("cut")).unwrap();
    for f in ["tune.json", ".skein-output.json", "scenario.toml"] {
        fs::copy(d.join("one").join(f), d.join("cut").join(f)).unwrap();
    }
    let cut: Vec<&str> = csv.lines().take(1 + 6).collect();
    fs::write(d.join("cut/tune.csv"), cut.join("\n") + "\n").unwrap();
    let resumed = tune(d, &["--budget", "12", "--resume", "cut"]);
    assert!(resumed.status.success(), "{}", text(&resumed));
    assert_eq!(fs::read_to_string(d.join("cut/tune.csv")).unwrap(), csv);
    let j = json(&d.join("cut/tune.json"));
    assert_eq!(j["replayed"], 6);
    assert_eq!(j["best"]["values"], json(&d.join("one/tune.json"))["best"]["values"]);

    // The best is the table's smallest objective; best.toml has its values and runs feasibly.
    let j = json(&d.join("one/tune.json"));
    let objectives: Vec<f64> =
        csv.lines().skip(1).map(|l| l.split(',').nth(4).unwrap().parse::<f64>().unwrap()).collect();
    let smallest = objectives.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(j["best"]["train"]["objective"].as_f64().unwrap(), smallest);
    assert_eq!(j["status"], "ok");
    assert_eq!(j["test_seeds"], serde_json::json!([5, 6]));
    assert_eq!(j["best"]["test"]["seeds"], 2);
    let a = j["best"]["values"][0][1].as_f64().unwrap();
    let best = fs::read_to_string(d.join("one/best.toml")).unwrap();
    assert!(best.contains(&format!("a = {a:?}")), "{best}");
    let summary = json(&d.join("one/best/summary.json"));
    assert_eq!(summary["collision_count"], 0);
    assert!(d.join("one/plots/objective.png").is_file());
    assert!(d.join("one/best/plots/errors.png").is_file());
    // A finished tune's folder is not replaced without --force, and is with it.
    let again = tune(d, &["--budget", "4", "--out", "one"]);
    assert_eq!(again.status.code(), Some(2), "{}", text(&again));
    let forced = tune(d, &["--budget", "4", "--out", "one", "--force"]);
    assert!(forced.status.success(), "{}", text(&forced));
}

#[test]
fn bad_input_is_a_clear_error_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let file = scenario(d);
    for (args, says) in [
        (vec!["--param", "gains.a=5..1"], "LOW = 5 ≥ HIGH = 1"),
        (vec!["--param", "gains.a=1..1"], "expected LOW < HIGH"),
        (vec!["--param", "gains.a=NaN..3"], "expected a finite number"),
        (vec!["--param", "gains.a=1:3"], "expected LOW..HIGH"),
        (vec!["--param", "gains.aa=1..3"], "gains.aa"),
        (vec!["--param", "gains.a=-5..3"], "gains.a"),
        (vec!["--param", "gains.a=1..3", "--budget", "0"], "--budget: found 0"),
        (vec!["--param", "gains.a=1..3", "--log", "gains.b"], "--log gains.b"),
        (vec!["--param", "gains.a=1..3", "--seeds", "0..3", "--test-seeds", "2..5"], "seed 2 is also a training"),
    ] {
        let mut all = vec!["tune", file.as_str()];
        all.extend(&args);
        all.extend(["--out", "o"]);
        let o = skein(&all, d);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(text(&o).contains(says), "{args:?}: {}", text(&o));
        assert!(!d.join("o").exists(), "{args:?} wrote output");
    }
}

#[test]
fn sigint_keeps_the_table_and_resume_gives_the_uninterrupted_tune() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let whole = tune(d, &["--budget", "12", "--out", "whole", "--threads", "1"]);
    assert!(whole.status.success(), "{}", text(&whole));
    // A budget that would run for minutes, stopped by SIGINT once a generation is in the table.
    let file = scenario(d);
    let mut args = vec!["--threads", "1", "tune", file.as_str()];
    args.extend(KEYS);
    args.extend(["--seeds", "0..2", "--test-seeds", "5..7", "--population", "4", "--budget", "4000", "--out", "o"]);
    let child = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(&args)
        .current_dir(d)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let partial = d.join(format!(".o.skein-staging-{}", child.id())).join("tune.csv");
    let start = Instant::now();
    while fs::read_to_string(&partial).map_or(true, |t| t.lines().count() < 1 + 4) {
        assert!(start.elapsed() < Duration::from_secs(60), "the first generation never finished");
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = interrupt(child);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("INTERRUPTED"), "{}", text(&o));
    let j = json(&d.join("o/tune.json"));
    assert_eq!(j["status"], "interrupted");
    let kept = fs::read_to_string(d.join("o/tune.csv")).unwrap();
    let rows = kept.lines().count() - 1;
    assert!((4..4000).contains(&rows), "{rows} rows kept");
    assert_eq!(j["evaluations"], rows);
    assert!(!partial.parent().unwrap().exists(), "the temporary folder was left behind");
    // Resumed with the budget of the uninterrupted tune: the same table, row for row.
    let resumed = tune(d, &["--budget", "12", "--resume", "o", "--threads", "1"]);
    assert!(resumed.status.success(), "{}", text(&resumed));
    assert_eq!(
        fs::read_to_string(d.join("o/tune.csv")).unwrap(),
        fs::read_to_string(d.join("whole/tune.csv")).unwrap()
    );
    assert_eq!(json(&d.join("o/tune.json"))["best"]["values"], json(&d.join("whole/tune.json"))["best"]["values"]);
}
