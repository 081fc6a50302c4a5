//! What the tests of launched runs share: a cut scenario, a key folder,
//! and `skein run`'s folder to compare with.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use skein_cli::outdir::Target;

/// The `skein-node` binary under test.
pub const EXE: &str = env!("CARGO_BIN_EXE_skein-node");

/// The swarm name of a launched paper-fig4-rk4 run.
pub const FIG4_SWARM: &str = "paper-fig4-rk4";

/// paper-fig4-rk4 (4 agents) cut to `t_end` seconds, written into `dir`.
pub fn fig4_rk4(dir: &Path, t_end: f64) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/paper-fig4-rk4.toml");
    let text = std::fs::read_to_string(src).unwrap();
    let cut: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with("t_end =") { format!("t_end = {t_end:?}") } else { l.to_string() })
        .collect();
    let path = dir.join("fig4.toml");
    std::fs::write(&path, cut.join("\n")).unwrap();
    path
}

/// `skein-node keys gen` of the 4-agent paper-fig4-rk4 swarm into `keys`,
/// with `extra` arguments.
pub fn keys_gen(keys: &Path, extra: &[&str]) -> Output {
    Command::new(EXE)
        .args(["keys", "gen", "--swarm", FIG4_SWARM, "--agents", "4", "--out"])
        .arg(keys)
        .args(extra)
        .output()
        .unwrap()
}

/// `skein run` of the scenario at `path` into `dir/sim`.
pub fn skein_run(path: &Path, dir: &Path) -> PathBuf {
    let (s, built) = skein_node::launch::load_scenario(path).unwrap();
    let sim = dir.join("sim");
    skein_cli::run::run_to(&s, built, &Target::Exact { path: sim.clone(), force: false }, true).unwrap();
    sim
}

/// `skein-node launch --lockstep --quiet` of `path` into `out`, with
/// `extra` arguments before the scenario.
pub fn launch<S: AsRef<std::ffi::OsStr>>(path: &Path, out: &Path, extra: impl IntoIterator<Item = S>) -> Output {
    Command::new(EXE)
        .args(["launch", "--lockstep", "--quiet"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .arg(path)
        .output()
        .unwrap()
}

/// One agent's row of a 2-D `trajectory.csv`: `(id, x, y, vx, vy)`.
pub type Row = (usize, f64, f64, f64, f64);

/// The last sample of a folder's `trajectory.csv` (2-D): its time and each
/// agent's row (the leader's, id 0, left out).
pub fn last_sample(out: &Path) -> (f64, Vec<Row>) {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let last_t = text.lines().last().unwrap().split(',').next().unwrap().to_string();
    let rows = text
        .lines()
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0] == last_t && f[1] != "0")
        .map(|f| {
            let n = |k: usize| f[k].parse::<f64>().unwrap();
            (f[1].parse().unwrap(), n(3), n(4), n(5), n(6))
        })
        .collect();
    (last_t.parse().unwrap(), rows)
}

/// Checks that agent `aa` of a hierarchy-12 run ends within 0.3 m of
/// alliance 1's anchor `x_l + c_1 = (t, 0) + (-3, 0)` and that agents 2..=4
/// end at the leader's velocity (1, 0), from `trajectory.csv`.
pub fn alliance_1_recovered(out: &Path, aa: usize) {
    let (t, rows) = last_sample(out);
    for (id, x, y, vx, vy) in rows {
        if id == aa {
            let err = ((x - (t - 3.0)).powi(2) + y * y).sqrt();
            assert!(err < 0.3, "the new AA {aa} is {err} m from its anchor at t = {t}");
        }
        if (2..=4).contains(&id) {
            assert!(((vx - 1.0).powi(2) + vy * vy).sqrt() < 1e-2, "agent {id}: velocity ({vx}, {vy}) at t = {t}");
        }
    }
}

/// The time `t = …` of a node's log line.
pub fn time_in(line: &str) -> f64 {
    let at = line.find("t = ").unwrap_or_else(|| panic!("no time in {line}")) + 4;
    line[at..].split(|c: char| !(c.is_ascii_digit() || c == '.')).next().unwrap().parse().unwrap()
}

/// Alliance 1's new AA from the nodes' log lines
/// (`agent-K: alliance 1: AA a -> b at t = T`): checks that agents 2, 3
/// and 4 each report a change and all end following one AA other than 1;
/// returns it and the time of the first change.
pub fn new_aa_of_alliance_1<S: AsRef<str>>(lines: &[S]) -> (usize, f64) {
    let mut follows = std::collections::BTreeMap::new();
    let mut first = f64::INFINITY;
    for l in lines.iter().map(|l| l.as_ref()).filter(|l| l.contains(": alliance 1: AA ")) {
        let who: usize = l.split("agent-").nth(1).unwrap().split(':').next().unwrap().parse().unwrap();
        let to: usize = l.rsplit("-> ").next().unwrap().split(' ').next().unwrap().parse().unwrap();
        first = first.min(time_in(l));
        follows.insert(who, to);
    }
    let log = || lines.iter().map(|l| l.as_ref()).collect::<Vec<_>>().join("\n");
    assert_eq!(follows.keys().copied().collect::<Vec<_>>(), vec![2, 3, 4], "{}", log());
    let aa = follows[&2];
    assert!(aa != 1 && follows.values().all(|&a| a == aa), "the survivors disagree: {follows:?}\n{}", log());
    (aa, first)
}

/// Checks that the recorder of a real-time run at `out` followed the
/// network's election: `summary.json` lists the takeovers of alliance 1
/// only, the first from agent 1 after `after` and within 2 s of the nodes'
/// first election at `elected` (the recorder detects the failure as the
/// nodes do), the last to `aa` (two claimants at once show as two, as the
/// recorder heard them), and agent 1 among the failures; `trajectory.csv`
/// ends with `aa` in the role `aa` and agent 1 `failed`; and alliance 1's
/// AA error in the summary is `aa`'s distance from the anchor
/// `x_l + c_1` (`c_1 = (-3, 0)`) at the last sample.
pub fn recorder_followed_the_election(out: &Path, aa: usize, after: f64, elected: f64) {
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let takeovers = s["takeovers"].as_array().unwrap();
    assert!((1..=3).contains(&takeovers.len()), "{s}");
    assert!(takeovers.iter().all(|tk| tk["alliance"] == 1), "{s}");
    assert_eq!(takeovers[0]["old_aa"], 1, "{s}");
    assert_eq!(takeovers.last().unwrap()["new_aa"].as_u64(), Some(aa as u64), "{s}");
    let t = takeovers[0]["t"].as_f64().unwrap();
    assert!(after < t && t <= elected + 2.0, "the recorder's takeover at t = {t}, the nodes' at {elected}");
    assert!(s["failures"].as_array().unwrap().iter().any(|f| f["agent"] == 1), "{s}");

    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let last_t = text.lines().last().unwrap().split(',').next().unwrap().to_string();
    let last: Vec<Vec<&str>> =
        text.lines().map(|l| l.split(',').collect::<Vec<_>>()).filter(|f| f[0] == last_t).collect();
    let row = |id: usize| last.iter().find(|f| f[1] == id.to_string()).unwrap();
    assert_eq!((row(aa)[2], row(1)[2]), ("aa", "failed"), "roles at t = {last_t}");
    let xy = |id: usize| (row(id)[3].parse::<f64>().unwrap(), row(id)[4].parse::<f64>().unwrap());
    let ((xa, ya), (xl, yl)) = (xy(aa), xy(0));
    let error = ((xa - (xl - 3.0)).powi(2) + (ya - yl).powi(2)).sqrt();
    let recorded = s["final_aa_position_errors"][0].as_f64().unwrap();
    assert!((recorded - error).abs() < 1e-9, "alliance 1's AA error: summary {recorded}, agent {aa}'s {error}");
}
