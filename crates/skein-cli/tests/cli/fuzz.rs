//! Property test: mutated scenario files (byte flips, deleted and
//! duplicated lines, swapped values, NaN, infinite, huge and wrongly typed
//! values, truncation) go through parse + validate + build without a panic,
//! and whatever the validator accepts, `Scenario::build` accepts too.

use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::prelude::*;
use proptest::test_runner::{TestCaseError, TestRunner};
use skein_cli::presets::PRESETS;
use skein_cli::scenario::Scenario;
use skein_cli::validate::{Severity, ValidateOptions, validate};

/// Inputs per run of the test.
const CASES: u32 = 20_000;

const VALUES: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-inf",
    "0",
    "-1",
    "0.0",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-320",
    "9223372036854775807",
    "-9223372036854775808",
    "99999999",
    "\"x\"",
    "true",
    "[]",
    "[1.0]",
    "[1.0, 2.0, 3.0]",
    "[[1, 2]]",
    "[[0.0, 0.0], [-1.0, -1.0]]",
    "{}",
    "1979-05-27",
];

#[derive(Debug, Clone)]
enum Mutation {
    FlipByte(usize, u8),
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapValues(usize, usize),
    SetValue(usize, usize),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::FlipByte(i, b)),
        any::<usize>().prop_map(Mutation::DeleteLine),
        any::<usize>().prop_map(Mutation::DuplicateLine),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapValues(a, b)),
        (any::<usize>(), 0..VALUES.len()).prop_map(|(a, v)| Mutation::SetValue(a, v)),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

/// Indices of the `key = value` lines.
fn assignments(lines: &[String]) -> Vec<usize> {
    lines.iter().enumerate().filter(|(_, l)| !l.starts_with('#') && l.contains(" = ")).map(|(i, _)| i).collect()
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let n = lines.len().max(1);
    match *m {
        Mutation::FlipByte(i, b) => {
            let mut bytes = text.as_bytes().to_vec();
            if !bytes.is_empty() {
                let i = i % bytes.len();
                bytes[i] = b;
            }
            return String::from_utf8_lossy(&bytes).into_owned();
        }
        Mutation::DeleteLine(i) if !lines.is_empty() => {
            lines.remove(i % n);
        }
        Mutation::DuplicateLine(i) if !lines.is_empty() => {
            let l = lines[i % n].clone();
            lines.insert(i % n, l);
        }
        Mutation::SwapValues(a, b) => {
            let idx = assignments(&lines);
            if idx.len() >= 2 {
                let (a, b) = (idx[a % idx.len()], idx[b % idx.len()]);
                let (ka, va) = lines[a].split_once(" = ").map(|(k, v)| (k.to_string(), v.to_string())).unwrap();
                let (kb, vb) = lines[b].split_once(" = ").map(|(k, v)| (k.to_string(), v.to_string())).unwrap();
                lines[a] = format!("{ka} = {vb}");
                lines[b] = format!("{kb} = {va}");
            }
        }
        Mutation::SetValue(a, v) => {
            let idx = assignments(&lines);
            if !idx.is_empty() {
                let a = idx[a % idx.len()];
                let k = lines[a].split_once(" = ").unwrap().0.to_string();
                lines[a] = format!("{k} = {}", VALUES[v]);
            }
        }
        Mutation::Truncate(i) => {
            let cut = i % text.len().max(1);
            let cut = (0..=cut).rev().find(|&c| text.is_char_boundary(c)).unwrap_or(0);
            return text[..cut].to_string();
        }
        _ => {}
    }
    lines.join("\n") + "\n"
}

fn sources() -> Vec<&'static str> {
    // The large-swarm presets take seconds to build each; their keys are the
    // same as swarm-10k's, scaled down here so that thousands of builds stay fast.
    let mut s: Vec<&'static str> = PRESETS.iter().filter(|p| !p.name.starts_with("swarm-")).map(|p| p.toml).collect();
    s.push(SMALL_SWARM);
    s.push(THREE_D);
    s
}

/// The swarm presets' keys (min spacing, tiled alliances, output options) on 200 agents.
const SMALL_SWARM: &str = r#"name = "fuzz-swarm"
dim = 2
seed = 1

[sim]
t_end = 0.1
output_dt = 0.05
integrator = "semi-implicit-euler"
dt = 0.01
neighbor_search = "grid"

[potential]
k = 1.0
d_safe = 0.2
range = 2.5

[leader]
position = [7.0, 7.0]
velocity = [1.0, 0.5]

[topology]
mode = "proximity"
r_s = 2.2
r_nb = 1.8
r_a = 0.5
dwell = 0.5
within_alliance = true

[swarm]
count = 200
position_box = [[0.0, 0.0], [14.0, 14.0]]
velocity_box = [[-0.5, -0.5], [0.5, 0.5]]
min_spacing = 0.5
alliance_size = 50

[output]
trajectory_agents = 20
"#;

/// A 3-D scenario with explicit agents and an obstacle, so that mutations
/// reach those sections too.
const THREE_D: &str = r#"name = "fuzz-3d"
dim = 3
seed = 2

[sim]
t_end = 5.0
output_dt = 0.5
integrator = "semi-implicit-euler"
dt = 0.01

[potential]
d_safe = 0.1
obstacle_model = "literal"

[leader]
position = [0.0, 0.0, 5.0]
velocity = [1.0, 0.0, 0.0]

[topology]
mode = "fixed"
edges = [[1, 2], [2, 3]]

[[alliances]]
aa = 1
members = [1, 2]
offset = [0.0, 1.0, 0.0]

[[alliances]]
aa = 3
members = [3]

[[agents]]
id = 1
position = [0.0, 1.0, 5.0]
velocity = [0.0, 0.0, 0.1]

[[agents]]
id = 2
position = [1.0, 1.0, 5.0]

[[agents]]
id = 3
position = [2.0, 1.0, 5.0]

[[obstacles]]
center = [10.0, 10.0, 5.0]
radius = 0.5
detect = 3.0
critical = 1.0
"#;

/// One mutated file through parse, validate and (if accepted) build.
fn check(text: &str, strict: bool) -> Result<(), TestCaseError> {
    let _ = Scenario::parse(text, "fuzz");
    let v = validate(text, "fuzz", &ValidateOptions { strict, ..Default::default() });
    match &v.scenario {
        Some(s) => {
            let built = match s.dim {
                2 => s.build::<2>().map(drop),
                _ => s.build::<3>().map(drop),
            };
            prop_assert!(built.is_ok(), "validated but does not build: {:?}\n{text}", built.err());
        }
        None => prop_assert!(v.errors() > 0, "refused without an error:\n{text}"),
    }
    for d in &v.diagnostics {
        let sev = if d.severity == Severity::Error { "error" } else { "warning" };
        prop_assert!(d.to_string().starts_with(&format!("{sev}: fuzz")), "{d}");
    }
    Ok(())
}

#[test]
fn mutated_scenarios_never_panic() {
    let sources = sources();
    let config = ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() };
    let mut runner = TestRunner::new(config);
    let ran = AtomicUsize::new(0);
    let strategy = (0..sources.len(), prop::collection::vec(mutation(), 1..4), any::<bool>());
    let result = runner.run(&strategy, |(source, mutations, strict)| {
        let mut text = sources[source].to_string();
        for m in &mutations {
            text = apply(&text, m);
        }
        ran.fetch_add(1, Ordering::Relaxed);
        check(&text, strict)
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let ran = ran.into_inner();
    eprintln!("fuzz: {ran} mutated scenario files parsed, validated and built without a panic");
    assert_eq!(ran, CASES as usize);
}
