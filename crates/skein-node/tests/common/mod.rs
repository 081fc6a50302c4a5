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
