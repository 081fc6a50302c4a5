//! `skein plot` and `skein view` on every folder `skein run` can leave:
//! they failed on a trajectory of some agents only (the swarm presets'
//! `trajectory_agents`: "id: expected 1001 … found 0"), on a folder without
//! a trajectory (a raw "No such file" error), on a sweep folder (a raw
//! error about `summary.json`); `skein plot` panicked (plotters' NaN-range
//! assertion, exit 101) on a run that failed at t = 0 with 1e307 positions
//! and on trajectories holding `inf` or ±1e308, and hung drawing the
//! velocities of a run with an agent at 1e200 m/s. Now each draws what is
//! finite and says what it left out, or refuses with an `error:` line and
//! exit 2, in bounded time; a property test does the same on randomly
//! damaged folders.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use skein_cli::plot::{FIGURES, METRIC_FIGURES};

/// Longest a `plot` or `view` of these small folders may take; they take a
/// second or two, so only a hang reaches it, even on a loaded machine.
const BOUND: Duration = Duration::from_secs(90);

/// Runs `skein ARGS` in `dir`, killed after `bound`; the output and how
/// long it took. A child that outlives the bound fails the test.
fn skein_bounded(args: &[&str], dir: &Path, bound: Duration) -> (Output, Duration) {
    let start = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("skein starts");
    // Output is small; reading it after the exit cannot block the child.
    loop {
        if child.try_wait().expect("waiting for skein").is_some() {
            break;
        }
        if start.elapsed() > bound {
            let _ = child.kill();
            let _ = child.wait();
            panic!("skein {args:?} still running after {bound:?}: killed");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().expect("skein output");
    (out, start.elapsed())
}

fn skein(args: &[&str], dir: &Path) -> Output {
    skein_bounded(args, dir, BOUND).0
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Exit 0, or a refusal: exit 2 with an `error:` line. Never a panic (101).
fn clean(o: &Output) -> Result<(), String> {
    match o.status.code() {
        Some(0) => Ok(()),
        Some(2) if String::from_utf8_lossy(&o.stderr).contains("error: ") => Ok(()),
        code => Err(format!("exit {code:?}: {}", text(o))),
    }
}

/// The swarm-10k preset scaled down to `n` agents at the same density, `t_end = 1`.
fn small_swarm(n: usize, output: &str) -> String {
    let side = (n as f64).sqrt();
    let toml = skein_cli::presets::find("swarm-10k").unwrap().toml;
    let toml = toml.split("[output]").next().unwrap();
    toml.replace("count = 10000", &format!("count = {n}"))
        .replace("[[0.0, 0.0], [100.0, 100.0]]", &format!("[[0.0, 0.0], [{side}, {side}]]"))
        .replace("position = [50.0, 50.0]", &format!("position = [{}, {}]", side / 2.0, side / 2.0))
        .replace("t_end = 10.0", "t_end = 1.0")
        .replace("output_dt = 1.0", "output_dt = 0.1")
        + output
}

/// paper-fig4 for `t_end` seconds with its agents listed: agent 2 starts at
/// `velocity`, the others as they are; positions from `position_box`.
fn fig4_agents(t_end: f64, velocity: &str) -> String {
    let toml = skein_cli::presets::find("paper-fig4").unwrap().toml;
    let head = toml.split("[swarm]").next().unwrap().replace("t_end = 50.0", &format!("t_end = {t_end}"));
    let positions = ["[1.0, 2.0]", "[4.0, 1.0]", "[2.0, 5.0]", "[6.0, 4.0]"];
    let mut out = head;
    for (k, p) in positions.iter().enumerate() {
        let v = if k == 1 { velocity } else { "[0.1, -0.2]" };
        out += &format!("\n[[agents]]\nid = {}\nposition = {p}\nvelocity = {v}\n", k + 1);
    }
    out
}

/// paper-fig4 for `t_end` seconds with `position_box` instead of the preset's.
fn fig4_box(t_end: f64, position_box: &str) -> String {
    let toml = skein_cli::presets::find("paper-fig4").unwrap().toml;
    let swarm = toml.split("[swarm]").nth(1).unwrap();
    let head = toml.split("[swarm]").next().unwrap().replace("t_end = 50.0", &format!("t_end = {t_end}"));
    let swarm = swarm.replace("position_box = [[0.0, 0.0], [20.0, 20.0]]", &format!("position_box = {position_box}"));
    format!("{head}[swarm]{swarm}")
}

/// Runs `toml` (as `name.toml`) into `dir/name`; the output.
fn run(dir: &Path, name: &str, toml: &str, extra: &[&str]) -> Output {
    fs::write(dir.join(format!("{name}.toml")), toml).unwrap();
    let toml_name = format!("{name}.toml");
    let mut args = vec!["run", toml_name.as_str(), "--out", name, "--quiet"];
    args.extend_from_slice(extra);
    skein(&args, dir)
}

fn svg(dir: &Path, figure: &str) -> String {
    fs::read_to_string(dir.join("plots").join(format!("{figure}.svg"))).unwrap()
}

#[test]
fn a_trajectory_of_some_agents_is_plotted_and_viewed() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = small_swarm(400, "[output]\ntrajectory_agents = 250\n");
    let o = run(tmp.path(), "subset", &toml, &["--plot", "--view"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("subset");
    for fig in FIGURES {
        assert!(out.join("plots").join(format!("{fig}.png")).is_file(), "{fig}.png");
    }
    let note = "the trajectory holds the leader and agents 1..=250 of 400";
    assert!(svg(&out, "trajectories").contains(note), "no note on the subset");
    assert!(svg(&out, "trajectories").contains("of 250 paths shown"));
    assert!(svg(&out, "positions").contains("min–max over 250 agents"));
    let html = fs::read_to_string(out.join("view.html")).unwrap();
    assert!(html.contains(r#""n":250"#) && html.contains(r#""agents":400"#), "viewer counts");
    assert!(html.contains(note), "viewer note");
    // The same folder read again by `skein plot`, `skein view` alone.
    for cmd in ["plot", "view"] {
        let o = skein(&[cmd, "subset"], tmp.path());
        assert!(o.status.success(), "{cmd}: {}", text(&o));
    }
}

#[test]
fn a_folder_without_a_trajectory_gets_its_metrics_plotted() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = small_swarm(300, "[output]\ntrajectory = false\n");
    let o = run(tmp.path(), "metrics-only", &toml, &["--plot"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("metrics-only");
    assert!(!out.join("trajectory.csv").exists());
    let mut written: Vec<String> =
        fs::read_dir(out.join("plots")).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    written.sort();
    let mut expected: Vec<String> =
        METRIC_FIGURES.iter().flat_map(|f| [format!("{f}.png"), format!("{f}.svg")]).collect();
    expected.sort();
    assert_eq!(written, expected);
    assert!(svg(&out, "energy").contains("no trajectory ([output] trajectory = false): metrics only"));
    // The viewer plays positions: a clear refusal that points to `skein plot`.
    let o = skein(&["view", "metrics-only"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("error: metrics-only: no trajectory") && err.contains("`skein plot metrics-only`"), "{err}");
}

#[test]
fn view_on_a_sweep_folder_says_what_it_is() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("s.toml"), fig4_box(2.0, "[[0.0, 0.0], [20.0, 20.0]]")).unwrap();
    let o = skein(&["sweep", "s.toml", "--param", "gains.a", "--values", "5,10", "--out", "sw"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let o = skein(&["view", "sw"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("error: sw: a sweep folder (sweep.json)") && err.contains("`skein plot sw` draws the sweep"));
    let o = skein(&["plot", "sw"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let svg = fs::read_to_string(tmp.path().join("sw/plots/sweep.svg")).unwrap();
    for label in ["a run", "median of the runs per value", "settling tolerance 1e-2 (error panels)"] {
        assert!(svg.contains(label), "no legend entry {label:?}");
    }
}

#[test]
fn a_run_failed_at_t0_with_1e307_positions_is_plotted() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = fig4_box(5.0, "[[1e307, 1e307], [1.5e307, 1.5e307]]");
    let o = run(tmp.path(), "far", &toml, &["--plot", "--view"]);
    // The run itself fails (exit 1); the plots and the viewer are written.
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let summary = fs::read_to_string(tmp.path().join("far/summary.json")).unwrap();
    assert!(summary.contains("\"status\": \"failed\""), "{summary}");
    let out = tmp.path().join("far");
    for fig in FIGURES {
        assert!(out.join("plots").join(format!("{fig}.svg")).is_file(), "{fig}.svg");
    }
    let traj = svg(&out, "trajectories");
    assert!(traj.contains("note: the run failed"), "no failure note");
    assert!(traj.contains("not finite (or beyond ±3.4e38)"), "no note on the positions");
    let o = skein(&["plot", "far"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let html = fs::read_to_string(out.join("view.html")).unwrap();
    assert!(html.contains(r#""kind":"failure""#), "no failure event in the viewer");
}

/// Replaces field `col` of trajectory rows whose id is `id` by the values
/// of `values`, in turn, from row `from` on.
fn poison_trajectory(path: &Path, id: &str, col: usize, from: usize, values: &[&str]) {
    let text = fs::read_to_string(path).unwrap();
    let mut k = 0;
    let lines: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(r, l)| {
            let mut f: Vec<&str> = l.split(',').collect();
            if r > from && f.get(1) == Some(&id) {
                f[col] = values[k % values.len()];
                k += 1;
            }
            f.join(",")
        })
        .collect();
    fs::write(path, lines.join("\n") + "\n").unwrap();
}

#[test]
fn trajectories_with_inf_and_1e308_are_plotted_and_viewed() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run(tmp.path(), "inf", &fig4_box(3.0, "[[0.0, 0.0], [20.0, 20.0]]"), &[]);
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("inf");
    let traj = out.join("trajectory.csv");
    poison_trajectory(&traj, "2", 3, 500, &["inf", "-1e308", "1e308", "-inf"]);
    poison_trajectory(&traj, "3", 6, 200, &["1e308", "NaN"]);
    let metrics = out.join("metrics.csv");
    let text_m = fs::read_to_string(&metrics).unwrap();
    let lines: Vec<String> = text_m
        .lines()
        .enumerate()
        .map(|(r, l)| {
            let mut f: Vec<String> = l.split(',').map(String::from).collect();
            if r > 101 {
                f[1] = if r % 2 == 0 { "1e308".into() } else { "inf".into() };
                f[5] = "-1e308".into();
            }
            f.join(",")
        })
        .collect();
    fs::write(&metrics, lines.join("\n") + "\n").unwrap();
    let o = skein(&["plot", "inf"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(svg(&out, "positions").contains("not finite (or beyond ±3.4e38)"));
    assert!(svg(&out, "energy").contains("J: 200 of 301 values not finite or beyond ±1e300: not drawn"));
    assert!(svg(&out, "errors").contains("max_velocity_error: 200 of 301 values"));
    let o = skein(&["view", "inf"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let html = fs::read_to_string(out.join("view.html")).unwrap();
    assert!(html.contains("velocity numbers are not finite"), "no note in the viewer");
}

#[test]
fn an_agent_at_1e200_m_per_s_is_plotted_in_bounded_time() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run(tmp.path(), "fast", &fig4_agents(5.0, "[1e200, 0.0]"), &[]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", text(&o));
    let (o, took) = skein_bounded(&["plot", "fast"], tmp.path(), Duration::from_secs(20));
    assert!(o.status.success(), "{}", text(&o));
    assert!(took < Duration::from_secs(20));
    assert!(svg(&tmp.path().join("fast"), "velocities").contains("not finite (or beyond ±3.4e38)"));
    let (o, _) = skein_bounded(&["view", "fast"], tmp.path(), Duration::from_secs(20));
    assert!(o.status.success(), "{}", text(&o));
}

/// Base folders for the property test, run once: a short run, one that
/// failed at t = 0, one with an agent at 1e200 m/s, a subset trajectory,
/// metrics only, and Parquet output.
fn bases() -> &'static (tempfile::TempDir, Vec<PathBuf>) {
    static BASES: OnceLock<(tempfile::TempDir, Vec<PathBuf>)> = OnceLock::new();
    BASES.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let runs = [
            ("short", fig4_box(2.0, "[[0.0, 0.0], [20.0, 20.0]]")),
            ("far", fig4_box(2.0, "[[1e307, 1e307], [1.5e307, 1.5e307]]")),
            ("fast", fig4_agents(2.0, "[1e200, 0.0]")),
            ("subset", small_swarm(60, "[output]\ntrajectory_agents = 7\n")),
            ("metrics-only", small_swarm(60, "[output]\ntrajectory = false\n")),
            ("parquet", fig4_box(2.0, "[[0.0, 0.0], [20.0, 20.0]]") + "\n[output]\nformat = \"parquet\"\n"),
        ];
        let mut dirs = Vec::new();
        for (name, toml) in runs {
            let o = run(tmp.path(), name, &toml, &[]);
            assert!(matches!(o.status.code(), Some(0 | 1)), "{name}: {}", text(&o));
            dirs.push(tmp.path().join(name));
        }
        (tmp, dirs)
    })
}

/// A change to a copied folder.
#[derive(Debug, Clone)]
enum Damage {
    /// Cut file `f` at a fraction of its length.
    Truncate(usize, f64),
    /// Set field `k` of line `l` of file `f` to `VALUES[v]`.
    Field(usize, usize, usize, usize),
    /// Remove file `f`.
    Remove(usize),
    /// Overwrite byte `b` of file `f`.
    Byte(usize, usize, u8),
    /// Mark the run interrupted at its last sample.
    Interrupted,
}

const FILES: [&str; 6] =
    ["trajectory.csv", "metrics.csv", "summary.json", "scenario.toml", "trajectory.parquet", "metrics.parquet"];

const VALUES: [&str; 10] = ["inf", "-inf", "NaN", "1e308", "-1e308", "1e-320", "0", "x", "", "3,4"];

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        (0..FILES.len(), 0.0..1.0f64).prop_map(|(f, x)| Damage::Truncate(f, x)),
        (0..2usize, any::<usize>(), 0..9usize, 0..VALUES.len()).prop_map(|(f, l, k, v)| Damage::Field(f, l, k, v)),
        (0..FILES.len()).prop_map(Damage::Remove),
        (0..FILES.len(), any::<usize>(), any::<u8>()).prop_map(|(f, b, x)| Damage::Byte(f, b, x)),
        Just(Damage::Interrupted),
    ]
}

fn apply(dir: &Path, d: &Damage) {
    let file = |f: usize| dir.join(FILES[f]);
    match *d {
        Damage::Truncate(f, x) => {
            if let Ok(bytes) = fs::read(file(f)) {
                fs::write(file(f), &bytes[..(bytes.len() as f64 * x) as usize]).unwrap();
            }
        }
        Damage::Field(f, l, k, v) => {
            if let Ok(text) = fs::read_to_string(file(f)) {
                let mut lines: Vec<String> = text.lines().map(String::from).collect();
                if !lines.is_empty() {
                    let l = l % lines.len();
                    let mut fields: Vec<&str> = lines[l].split(',').collect();
                    let k = k % fields.len();
                    fields[k] = VALUES[v];
                    lines[l] = fields.join(",");
                    fs::write(file(f), lines.join("\n") + "\n").unwrap();
                }
            }
        }
        Damage::Remove(f) => {
            let _ = fs::remove_file(file(f));
        }
        Damage::Byte(f, b, x) => {
            if let Ok(mut bytes) = fs::read(file(f))
                && !bytes.is_empty()
            {
                let b = b % bytes.len();
                bytes[b] = x;
                fs::write(file(f), bytes).unwrap();
            }
        }
        Damage::Interrupted => {
            if let Ok(text) = fs::read_to_string(file(2))
                && let Ok(mut v) = serde_json::from_str::<serde_json::Value>(&text)
            {
                v["status"] = "interrupted".into();
                v["reason"] = "interrupted by SIGINT or SIGTERM at t = 1".into();
                fs::write(file(2), v.to_string()).unwrap();
            }
        }
    }
}

#[test]
fn plot_and_view_of_damaged_folders_end_cleanly_in_bounded_time() {
    let (_keep, dirs) = bases();
    let mut runner = TestRunner::new(Config { cases: 24, failure_persistence: None, ..Config::default() });
    let case = (0..dirs.len(), proptest::collection::vec(damage(), 0..4), any::<bool>());
    runner
        .run(&case, |(base, damages, view)| {
            let tmp = tempfile::tempdir().unwrap();
            let dir = tmp.path().join("d");
            fs::create_dir(&dir).unwrap();
            for entry in fs::read_dir(&dirs[base]).unwrap() {
                let entry = entry.unwrap();
                if entry.file_type().unwrap().is_file() {
                    fs::copy(entry.path(), dir.join(entry.file_name())).unwrap();
                }
            }
            for d in &damages {
                apply(&dir, d);
            }
            let cmd = if view { "view" } else { "plot" };
            let (o, _) = skein_bounded(&[cmd, "d"], tmp.path(), BOUND);
            clean(&o).map_err(|e| TestCaseError::fail(format!("{cmd} {base} {damages:?}: {e}")))
        })
        .unwrap();
}
