//! The `skein` binary end to end: output files, refusal to overwrite,
//! presets, clear errors with exit status 2 (tests/cli/outdir.rs: the
//! rules of output folders).

use std::fs;
use std::path::Path;
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

pub fn skein(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skein")).args(args).current_dir(dir).output().expect("skein runs")
}

pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Sends SIGINT to a running `skein` and waits (at most 30 s) for it to end.
pub fn interrupt(mut child: Child) -> Output {
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("SIGINT did not stop the run");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn default_run_writes_the_three_files() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    // A fresh out/paper-fig4/<stamp>, which out/paper-fig4/latest links to.
    let out = tmp.path().join("out/paper-fig4/latest");
    let traj = fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = traj.lines();
    assert_eq!(lines.next(), Some("t,id,role,x,y,vx,vy"));
    // 5001 output times × (leader + 4 agents).
    assert_eq!(traj.lines().count(), 1 + 5001 * 5);
    let first: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&first[..3], &["0", "0", "leader"]);
    assert!(traj.lines().any(|l| l.starts_with("50,1,aa,")));
    assert!(traj.lines().any(|l| l.starts_with("50,4,follower,")));
    let metrics = fs::read_to_string(out.join("metrics.csv")).unwrap();
    // The original columns first, then the analysis columns (tests/cli/analyze.rs).
    assert!(metrics.starts_with("t,J,V_a,V_l,H,max_velocity_error,aa_position_error,min_pair_distance,lambda_min_La,"));
    assert_eq!(metrics.lines().count(), 1 + 5001);
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "t_end",
        "final_max_velocity_error",
        "final_aa_position_error",
        "min_pair_distance",
        "energy_initial",
        "energy_final",
        "energy_max_increase",
        "lambda_min_La",
        "collisions",
        "steps_accepted",
        "steps_rejected",
        "rhs_evaluations",
        "wall_time_s",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["status"], "ok");
    assert_eq!(summary["t_end"], 50.0);
    assert!(summary["lambda_min_La"].as_f64().unwrap() > 0.0);
    // The metrics file agrees with the summary.
    let last: Vec<f64> = metrics.lines().last().unwrap().split(',').map(|x| x.parse().unwrap()).collect();
    assert_eq!(last[5], summary["final_max_velocity_error"].as_f64().unwrap());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("converged") && stdout.contains("min pair distance"), "{stdout}");
}

#[test]
fn an_existing_result_is_kept_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("r");
    let args = ["run", "--preset", "proximity-2x6", "--out", "r"];
    assert!(skein(&args, tmp.path()).status.success());
    let before = fs::read(out.join("trajectory.csv")).unwrap();
    let o = skein(&["run", "--out", "r"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--force"), "{}", text(&o));
    assert_eq!(fs::read(out.join("trajectory.csv")).unwrap(), before);
    // With --force the paper-fig4 result replaces it, and nothing is left beside it.
    let o = skein(&["run", "--out", "r", "--force"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert_ne!(fs::read(out.join("trajectory.csv")).unwrap(), before);
    let names: Vec<_> = fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, vec![std::ffi::OsString::from("r")]);
}

#[test]
fn same_seed_gives_identical_trajectories() {
    let tmp = tempfile::tempdir().unwrap();
    for dir in ["a", "b"] {
        assert!(skein(&["run", "--preset", "proximity-2x6", "--out", dir], tmp.path()).status.success());
    }
    let a = fs::read(tmp.path().join("a/trajectory.csv")).unwrap();
    let b = fs::read(tmp.path().join("b/trajectory.csv")).unwrap();
    assert!(a == b, "trajectories differ");
    assert!(skein(&["run", "--preset", "proximity-2x6", "--seed", "5", "--out", "c"], tmp.path()).status.success());
    assert_ne!(fs::read(tmp.path().join("c/trajectory.csv")).unwrap(), a);
}

#[test]
fn every_simd_width_gives_the_same_bytes() {
    // proximity-2x6 with the pair kernel at each width this processor runs.
    let tmp = tempfile::tempdir().unwrap();
    let levels = skein_core::simd::available();
    let mut files = Vec::new();
    for level in &levels {
        let dir = level.as_str();
        let o = skein(&["--simd", dir, "run", "--preset", "proximity-2x6", "--out", dir], tmp.path());
        assert!(o.status.success(), "{}", text(&o));
        files.push(fs::read(tmp.path().join(dir).join("trajectory.csv")).unwrap());
    }
    assert!(files.iter().all(|f| *f == files[0]), "{levels:?} differ");
    // A width this processor lacks, or a name that is none, is refused before anything runs.
    let lacking = skein_core::simd::Level::ALL.into_iter().find(|l| !levels.contains(l));
    for bad in lacking.iter().map(|l| l.as_str()).chain(["avx3"]) {
        let o = skein(&["--simd", bad, "run", "--preset", "proximity-2x6", "--out", "bad"], tmp.path());
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", text(&o));
        assert!(text(&o).contains("--simd") && text(&o).contains("runs sse2"), "{}", text(&o));
        assert!(!tmp.path().join("bad").exists());
    }
}

#[test]
fn presets_are_listed_and_printed() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["presets"], tmp.path());
    assert!(o.status.success());
    let list = String::from_utf8_lossy(&o.stdout);
    assert!(list.contains("paper-fig4") && list.contains("proximity-2x6"), "{list}");
    let o = skein(&["preset", "paper-fig4"], tmp.path());
    assert!(o.status.success());
    fs::write(tmp.path().join("mine.toml"), &o.stdout).unwrap();
    let o = skein(&["run", "mine.toml", "--out", "mine"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let o = skein(&["preset", "nope"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("skein presets"));
}

pub(crate) const THREE_D: &str = r#"
name = "three-d"
dim = 3
seed = 2

[sim]
t_end = 5.0
output_dt = 0.5
integrator = "rk4"
dt = 0.01

[leader]
position = [0.0, 0.0, 5.0]
velocity = [1.0, 0.0, 0.0]

[topology]
mode = "fixed"
edges = [[1, 2], [2, 3]]

[[alliances]]
aa = 1
members = [1, 2, 3]

[swarm]
count = 3
position_box = [[-3.0, -3.0, 3.0], [3.0, 3.0, 7.0]]
"#;

#[test]
fn a_3d_run_writes_three_coordinates() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("s.toml"), THREE_D).unwrap();
    let o = skein(&["run", "s.toml", "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let traj = fs::read_to_string(tmp.path().join("o/trajectory.csv")).unwrap();
    assert_eq!(traj.lines().next(), Some("t,id,role,x,y,z,vx,vy,vz"));
    assert_eq!(traj.lines().count(), 1 + 11 * 4);
    assert!(traj.lines().nth(1).unwrap().split(',').count() == 9);
}

/// Each bad input is refused with exit status 2, a message naming the key,
/// and no output folder.
#[test]
fn bad_scenarios_are_refused_clearly() {
    let cases: &[(&str, &str, &str)] = &[
        ("dim = 3", "dim = 4", "dim"),
        ("t_end = 5.0", "t_end = -1.0", "sim.t_end"),
        ("dt = 0.01", "dt = 0.01\nsubsteps = 2", "substeps"),
        ("position = [0.0, 0.0, 5.0]", "position = [0.0, 5.0]", "leader.position"),
        ("edges = [[1, 2], [2, 3]]", "edges = [[1, 2], [2, 9]]", "topology.edges[1]"),
        ("edges = [[1, 2], [2, 3]]", "edges = [[1, 1]]", "self-loop"),
        ("members = [1, 2, 3]", "members = [1, 2]", "agent 3 is in no alliance"),
        ("t_end = 5.0", "t_end = \"long\"", "t_end"),
        ("aa = 1", "aa = 7", "alliances[0].aa"),
        ("[leader]", "[potential]\nh = 1.5\n\n[leader]", "potential.h"),
        ("[leader]", "[potential]\nd_a = 20.0\n\n[leader]", "d_a"),
        ("[leader]", "[potential]\nk = nan\n\n[leader]", "potential.k"),
    ];
    let tmp = tempfile::tempdir().unwrap();
    for (k, (from, to, needle)) in cases.iter().enumerate() {
        assert!(THREE_D.contains(from), "case {k}");
        let bad = THREE_D.replacen(from, to, 1);
        let file = format!("bad{k}.toml");
        fs::write(tmp.path().join(&file), bad).unwrap();
        let o = skein(&["run", &file, "--out", "o"], tmp.path());
        assert_eq!(o.status.code(), Some(2), "case {k}: {}", text(&o));
        let msg = text(&o);
        assert!(msg.contains(needle), "case {k}: {msg:?} lacks {needle:?}");
        assert!(!o.status.success() && !tmp.path().join("o").exists(), "case {k} wrote output");
    }
}

#[test]
fn bench_prints_and_writes_its_table() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["bench", "--max-n", "1000", "--agent-steps", "20000", "--json", "b/bench.json"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.starts_with("|       N | thr | steps |"), "{out}");
    // The terminal table stays within 100 columns; the rest is in the JSON.
    assert!(out.lines().all(|l| l.chars().count() <= 100), "{out}");
    assert_eq!(out.lines().filter(|l| l.starts_with("| ")).count(), 1 + 4, "{out}");
    // The spectrum line, at 1000 agents by the dense solver.
    assert!(
        out.lines().any(|l| l.starts_with("lambda_min(La), plane graph of N = 1000: ") && l.contains(" by dense in ")),
        "{out}"
    );
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&fs::read_to_string(tmp.path().join("b/bench.json")).unwrap()).unwrap();
    // N = 100 and 1000, each on 1 and 2 threads; steps = agent-steps / N, at least 20.
    let keys: Vec<(u64, u64, u64)> = rows
        .iter()
        .map(|r| (r["n"].as_u64().unwrap(), r["threads"].as_u64().unwrap(), r["steps"].as_u64().unwrap()))
        .collect();
    assert_eq!(keys, [(100, 1, 200), (100, 2, 200), (1000, 1, 20), (1000, 2, 20)]);
    for r in &rows {
        let n = r["n"].as_f64().unwrap();
        // Semi-implicit Euler: the state (4 numbers) and its three workspace vectors (y, y_prev,
        // and f, which becomes the new state in place).
        assert_eq!(r["bytes_per_agent"].as_f64(), Some(128.0));
        // Density 1 agent/m², range 2.5: about π·2.5² ≈ 19.6 others within range inside the box,
        // fewer at its borders.
        let density = r["pairs_per_agent"].as_f64().unwrap();
        assert!((10.0..19.6).contains(&density), "{density} pairs per agent at N = {n}");
        for key in ["wall_s", "agent_steps_per_s", "pair_interactions_per_s", "rhs_pair_interactions_per_s"] {
            assert!(r[key].as_f64().is_some_and(|v| v.is_finite() && v > 0.0), "{key}: {}", r[key]);
        }
        let rate = r["agent_steps_per_s"].as_f64().unwrap() * r["wall_s"].as_f64().unwrap();
        assert!((rate - n * r["steps"].as_f64().unwrap()).abs() < 1e-6 * rate);
        assert!(r["speedup_over_all_pairs"].as_f64().is_some_and(|s| s > 0.0));
    }
    // Two runs of the same trajectory count the same pairs.
    assert_eq!(rows[0]["pairs_per_agent_mean"], rows[1]["pairs_per_agent_mean"]);
}

#[test]
fn bench_refuses_a_max_n_out_of_its_limits() {
    let tmp = tempfile::tempdir().unwrap();
    for (max_n, needle) in
        [("50", "--max-n: expected at least 100"), ("1000000000000", "--max-n: expected at most 1000000")]
    {
        let o = skein(&["bench", "--max-n", max_n, "--json", "b.json"], tmp.path());
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains(needle), "{}", text(&o));
        assert!(!tmp.path().join("b.json").exists(), "--max-n {max_n} wrote a table");
    }
}

#[test]
fn every_neighbour_search_and_skin_give_the_same_trajectory() {
    // 400 agents of the swarm set-up for 1 s: Verlet lists (two skins) and
    // the all-pairs loop sum each agent's pair terms in the same order, so
    // the files agree byte for byte; the grid sums in cell order, the same
    // to rounding (not compared here).
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["preset", "swarm-10k"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let base = String::from_utf8(o.stdout)
        .unwrap()
        .replace("t_end = 10.0", "t_end = 1.0")
        .replace("output_dt = 1.0", "output_dt = 0.1")
        .replace("count = 10000", "count = 400")
        .replace("[[0.0, 0.0], [100.0, 100.0]]", "[[0.0, 0.0], [20.0, 20.0]]")
        .replace("position = [50.0, 50.0]", "position = [10.0, 10.0]")
        .replace("alliance_size = 100", "alliance_size = 50")
        .replace("trajectory_agents = 1000", "trajectory_agents = 400");
    let mut files = Vec::new();
    for (name, search) in [
        ("verlet", "neighbor_search = \"verlet\""),
        ("wide-skin", "neighbor_search = \"verlet\"\nverlet_skin = 0.6"),
        ("all-pairs", "neighbor_search = \"all-pairs\""),
    ] {
        let body = base.replace("\ndt = 0.01\n", &format!("\ndt = 0.01\n{search}\n"));
        assert!(body.contains(search), "{body}");
        fs::write(tmp.path().join(format!("{name}.toml")), &body).unwrap();
        let o = skein(&["run", &format!("{name}.toml"), "--out", name, "--quiet"], tmp.path());
        assert!(o.status.success(), "{name}: {}", text(&o));
        files.push(fs::read(tmp.path().join(name).join("trajectory.csv")).unwrap());
    }
    // 11 samples of the leader and 400 agents.
    assert_eq!(files[0].iter().filter(|&&b| b == b'\n').count(), 1 + 11 * 401);
    assert!(files[0] == files[1], "the skin changed the trajectory");
    assert!(files[0] == files[2], "Verlet lists and all pairs differ");
}
