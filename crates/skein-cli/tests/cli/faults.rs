//! Faults during a run: a blown-up run ends `failed` and keeps its rows;
//! SIGINT/SIGTERM leave a readable, marked partial result; an existing
//! result is never touched without `--force`; memory stays flat over a long
//! run; `summary.json` records version, scenario hash and seed.

use std::fs;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::command::{skein, text};

/// The paper-fig4 preset with `from` replaced by `to` in order.
pub(crate) fn fig4(edits: &[(&str, &str)]) -> String {
    let mut s = skein_cli::presets::find("paper-fig4").unwrap().toml.to_string();
    for (from, to) in edits {
        assert!(s.contains(from), "{from:?} not in paper-fig4");
        s = s.replacen(from, to, 1);
    }
    s
}

/// RK4 with a consensus gain `a = 1000` at dt = 0.01: `a·dt·λ(L) ≈ 40`,
/// far outside RK4's stability region, so the velocities grow by orders of
/// magnitude per step until they overflow.
pub(crate) fn blow_up() -> String {
    fig4(&[
        ("integrator = \"dopri5\"", "integrator = \"rk4\""),
        ("a = 10.0", "a = 1000.0"),
        ("output_dt = 0.01", "output_dt = 0.05"),
    ])
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Data rows of a trajectory, each checked to be complete: 7 fields, all
/// but the role numbers, finite.
fn rows(dir: &Path) -> Vec<Vec<String>> {
    let traj = fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert!(traj.ends_with('\n'), "the last row is cut");
    let mut lines = traj.lines();
    assert_eq!(lines.next(), Some("t,id,role,x,y,vx,vy"));
    lines
        .map(|l| {
            let f: Vec<String> = l.split(',').map(String::from).collect();
            assert_eq!(f.len(), 7, "{l}");
            for (k, x) in f.iter().enumerate().filter(|(k, _)| *k != 2) {
                let v: f64 = x.parse().unwrap_or_else(|_| panic!("field {k} of {l}"));
                assert!(v.is_finite(), "{l}");
            }
            f
        })
        .collect()
}

#[test]
fn a_blown_up_run_is_failed_and_keeps_the_rows_before_the_fault() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("blow.toml"), blow_up()).unwrap();
    let o = skein(&["run", "blow.toml", "--out", "o"], tmp.path());
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let out = tmp.path().join("o");
    let s = summary(&out);
    assert_eq!(s["status"], "failed");
    let reason = s["reason"].as_str().unwrap();
    let t = s["t_reached"].as_f64().unwrap();
    assert!(t > 0.05 && t < 50.0, "{t}");
    // Times in messages are printed to 9 decimals (0.31, not 0.31000000000000005).
    let shown = skein_cli::run::format_time(t);
    assert!(reason.starts_with(&format!("at t = {shown}: the velocity of agent ")), "{reason}");
    assert!(reason.contains("became non-finite"), "{reason}");
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("FAILED: {reason}")), "{}", text(&o));
    // Every output time up to the fault is there, for the leader and 4 agents.
    let rows = rows(&out);
    let samples = (t / 0.05 + 1e-9).floor() as usize + 1;
    assert!(samples >= 3, "{samples}");
    assert_eq!(rows.len(), 5 * samples);
    let last_t: f64 = rows.last().unwrap()[0].parse().unwrap();
    assert!((last_t - (samples - 1) as f64 * 0.05).abs() < 1e-9 && last_t <= t, "{last_t} vs {t}");
    let metrics = fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 1 + samples);
}

#[test]
fn a_failed_run_never_replaces_an_existing_result_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--preset", "proximity-2x6", "--out", "r"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let before = fs::read(tmp.path().join("r/trajectory.csv")).unwrap();
    fs::write(tmp.path().join("blow.toml"), blow_up()).unwrap();
    let o = skein(&["run", "blow.toml", "--out", "r"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("pass --force to replace it"), "{}", text(&o));
    assert_eq!(fs::read(tmp.path().join("r/trajectory.csv")).unwrap(), before);
    assert_eq!(summary(&tmp.path().join("r"))["status"], "ok");
    let o = skein(&["run", "blow.toml", "--out", "r", "--force"], tmp.path());
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(summary(&tmp.path().join("r"))["status"], "failed");
    let names: Vec<_> = fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

/// Starts a run that would take hours, sends `signal` once it is writing,
/// and checks the published partial result.
fn interrupt_with(signal: &str) {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(
        tmp.path().join("long.toml"),
        fig4(&[("t_end = 50.0", "t_end = 1e6"), ("output_dt = 0.01", "output_dt = 1.0")]),
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(["run", "long.toml", "--out", "o"])
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let staging = tmp.path().join(format!(".o.skein-staging-{}", child.id()));
    let start = Instant::now();
    while !staging.join("trajectory.csv").exists() {
        assert!(start.elapsed() < Duration::from_secs(20), "the run never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let kill = Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("{signal} did not stop the run");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let o = child.wait_with_output().unwrap();
    assert_eq!(status.code(), Some(1), "{}", text(&o));
    let out = tmp.path().join("o");
    let s = summary(&out);
    assert_eq!(s["status"], "interrupted");
    let t = s["t_reached"].as_f64().unwrap();
    assert!(t > 0.0 && t < 1e6, "{t}");
    assert!(s["reason"].as_str().unwrap().contains("SIGINT or SIGTERM"), "{s}");
    let rows = rows(&out);
    assert!(rows.len() >= 10 && rows.len().is_multiple_of(5), "{} rows", rows.len());
    let last_t: f64 = rows.last().unwrap()[0].parse().unwrap();
    assert!(last_t <= t);
    assert_eq!(rows.len() / 5, last_t as usize + 1, "one sample per second up to {last_t}");
    assert!(!staging.exists(), "the temporary folder was left behind");
    assert!(String::from_utf8_lossy(&o.stdout).contains("INTERRUPTED"), "{}", text(&o));
}

#[test]
fn sigint_leaves_a_readable_marked_partial_result() {
    interrupt_with("-INT");
}

#[test]
fn sigterm_leaves_a_readable_marked_partial_result() {
    interrupt_with("-TERM");
}

/// Peak RSS (kB) of `skein [args] run` on paper-fig4 with RK4 over
/// `t_end`, output every 0.01 s, `extra` appended to the scenario, as the
/// child reports it from `/proc/self/status`; and the size of its output
/// file `file`.
pub fn peak_rss(dir: &Path, t_end: f64, extra: &str, args: &[&str], file: &str) -> (u64, u64) {
    let name = format!("m{t_end}");
    let body =
        fig4(&[("t_end = 50.0", &format!("t_end = {t_end:?}")), ("integrator = \"dopri5\"", "integrator = \"rk4\"")]);
    fs::write(dir.join(format!("{name}.toml")), body + extra).unwrap();
    let toml = format!("{name}.toml");
    let mut argv = args.to_vec();
    argv.extend(["run", &toml, "--out", &name, "--report-peak-rss"]);
    let o = skein(&argv, dir);
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    let kb = err.lines().find_map(|l| l.strip_prefix("peak RSS: ")?.strip_suffix(" kB")?.parse().ok());
    let bytes = fs::metadata(dir.join(&name).join(file)).unwrap().len();
    (kb.unwrap_or_else(|| panic!("no peak RSS in {err}")), bytes)
}

#[test]
fn memory_stays_flat_over_a_ten_times_longer_run() {
    if !Path::new("/proc/self/status").exists() {
        eprintln!("no /proc/self/status: peak RSS is not measurable here");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (short, short_bytes) = peak_rss(tmp.path(), 20.0, "", &[], "trajectory.csv");
    let (long, long_bytes) = peak_rss(tmp.path(), 200.0, "", &[], "trajectory.csv");
    eprintln!(
        "peak RSS: {short} kB for t_end = 20 ({short_bytes} bytes of trajectory), {long} kB for t_end = 200 ({long_bytes} bytes)"
    );
    // Holding the trajectory in memory would add at least its size.
    assert!(long_bytes > 9 * short_bytes && long_bytes - short_bytes > 7_000_000, "{short_bytes} {long_bytes}");
    assert!(long as f64 <= 1.1 * short as f64, "peak RSS grew from {short} kB to {long} kB");
}

#[test]
fn summary_records_version_scenario_hash_and_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let body = fig4(&[("t_end = 50.0", "t_end = 1.0")]);
    fs::write(tmp.path().join("s.toml"), &body).unwrap();
    let sha = Command::new("sha256sum").arg("s.toml").current_dir(tmp.path()).output().unwrap();
    let sha = String::from_utf8_lossy(&sha.stdout).split_whitespace().next().unwrap().to_string();
    assert_eq!(sha.len(), 64);
    for (args, seed) in
        [(&["run", "s.toml", "--out", "a"][..], 8), (&["run", "s.toml", "--out", "b", "--seed", "5"][..], 5)]
    {
        let o = skein(args, tmp.path());
        assert!(o.status.success(), "{}", text(&o));
        let s = summary(&tmp.path().join(args[3]));
        assert_eq!(s["status"], "ok");
        assert_eq!(s["skein_version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(s["scenario_sha256"], sha.as_str());
        assert_eq!(s["seed"], seed);
    }
}
