//! `skein validate` and the validation before `skein run`: one case per bad
//! input of the issue, each refused with exit status 2, a message naming the
//! key path and what is expected, and nothing written.

use std::fs;
use std::path::Path;

use crate::command::{skein, text};

const HEAD: &str = r#"name = "base"
dim = 2
seed = 1

[sim]
t_end = 5.0
output_dt = 0.5
integrator = "dopri5"
rtol = 1e-6
atol = 1e-9
dt = 0.01

[potential]
k = 10.0
sigma = 1.0
h = 0.2
d_safe = 0.1
d_a = 1.0
range = 10.0

[gains]
a = 10.0
b = 10.0
k_l = 10.0

[leader]
position = [0.0, 0.0]
velocity = [1.0, 0.0]

[topology]
mode = "fixed"
edges = [[1, 2], [2, 3], [3, 4]]

"#;

const ALLIANCES: &str = "[[alliances]]\naa = 1\nmembers = [1, 2, 3, 4]\n\n";

const AGENTS: &str = "[[agents]]\nid = 1\nposition = [0.0, 1.0]\n\n[[agents]]\nid = 2\nposition = [1.0, 1.0]\n\n\
                      [[agents]]\nid = 3\nposition = [2.0, 1.0]\n\n[[agents]]\nid = 4\nposition = [3.0, 1.0]\n\n";

const OBSTACLES: &str = "[[obstacles]]\ncenter = [10.0, 10.0]\ndetect = 3.0\ncritical = 1.0\n";

const SWARM: &str = "[swarm]\ncount = 4\nposition_box = [[0.0, 0.0], [5.0, 5.0]]\n\n";

const PROXIMITY: &str = "mode = \"proximity\"\nr_s = 8.0\nr_nb = 6.0\nr_a = 2.0\ndwell = 0.1";

const EDGES: &str = "\nedges = [[1, 2], [2, 3], [3, 4]]";

/// The base scenario in proximity mode (no edge list) with `from` replaced by `to`.
fn proximity(from: &str, to: &str) -> String {
    edit("mode = \"fixed\"", &PROXIMITY.replacen(from, to, 1)).replacen(EDGES, "", 1)
}

fn base() -> String {
    format!("{HEAD}{ALLIANCES}{AGENTS}{OBSTACLES}")
}

/// `base()` with `from` replaced by `to` (which must be there).
fn edit(from: &str, to: &str) -> String {
    let b = base();
    assert!(b.contains(from), "{from:?} is not in the base scenario");
    b.replacen(from, to, 1)
}

fn write(dir: &Path, name: &str, body: &str) {
    fs::write(dir.join(name), body).unwrap();
}

#[test]
fn the_base_scenario_is_valid() {
    let tmp = tempfile::tempdir().unwrap();
    write(tmp.path(), "ok.toml", &base());
    let o = skein(&["validate", "ok.toml"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("ok.toml: valid (4 agents, dim 2)"), "{}", text(&o));
    assert!(o.stderr.is_empty(), "{}", text(&o));
}

/// (what, scenario, key path the message must name, what it must say is expected).
fn cases() -> Vec<(&'static str, String, &'static str, &'static str)> {
    let prox = proximity;
    let swarm = |from: &str, to: &str| format!("{HEAD}{ALLIANCES}{}", SWARM.replacen(from, to, 1));
    vec![
        ("syntax", edit("t_end = 5.0", "t_end = = 5.0"), "bad.toml:6:", "TOML syntax"),
        ("unknown key", edit("dt = 0.01", "dt = 0.01\nrtoll = 1.0"), "sim.rtoll", "did you mean `rtol`"),
        ("unknown table", edit("[gains]", "[gain]"), "gain", "did you mean `gains`"),
        ("wrong type", edit("t_end = 5.0", "t_end = \"long\""), "sim.t_end", "expected a number > 0"),
        (
            "wrong type in a vector",
            edit("velocity = [1.0, 0.0]", "velocity = [1.0, \"x\"]"),
            "leader.velocity[1]",
            "expected a number",
        ),
        (
            "vector length",
            edit("position = [0.0, 0.0]", "position = [0.0, 0.0, 0.0]"),
            "leader.position",
            "expected 2 (dim = 2)",
        ),
        (
            "agent vector length",
            edit("position = [2.0, 1.0]", "position = [2.0]"),
            "agents[2].position",
            "expected 2 (dim = 2)",
        ),
        ("dim", edit("dim = 2", "dim = 4"), "dim", "expected 2 or 3"),
        ("NaN", edit("k = 10.0", "k = nan"), "potential.k", "expected a finite number > 0"),
        (
            "infinite",
            edit("velocity = [1.0, 0.0]", "velocity = [inf, 0.0]"),
            "leader.velocity[0]",
            "expected a finite number",
        ),
        ("sigma zero", edit("sigma = 1.0", "sigma = 0.0"), "potential.sigma", "expected a number > 0"),
        ("k negative", edit("k = 10.0", "k = -1.0"), "potential.k", "expected a number > 0"),
        ("k_l zero", edit("k_l = 10.0", "k_l = 0"), "gains.k_l", "expected a number > 0"),
        ("a zero", edit("a = 10.0", "a = 0.0"), "gains.a", "expected a number > 0"),
        ("b negative", edit("b = 10.0", "b = -2.0"), "gains.b", "expected a number > 0"),
        ("range negative", edit("range = 10.0", "range = -1.0"), "potential.range", "expected a number > 0"),
        ("t_end zero", edit("t_end = 5.0", "t_end = 0.0"), "sim.t_end", "expected a number > 0"),
        ("output_dt zero", edit("output_dt = 0.5", "output_dt = 0.0"), "sim.output_dt", "expected a number > 0"),
        ("rtol zero", edit("rtol = 1e-6", "rtol = 0.0"), "sim.rtol", "expected a number > 0"),
        ("atol negative", edit("atol = 1e-9", "atol = -1e-9"), "sim.atol", "expected a number > 0"),
        ("dt zero", edit("dt = 0.01", "dt = 0.0"), "sim.dt", "expected a number > 0"),
        ("skin zero", edit("dt = 0.01", "dt = 0.01\nverlet_skin = 0.0"), "sim.verlet_skin", "expected a number > 0"),
        (
            "search mode",
            edit("dt = 0.01", "dt = 0.01\nneighbor_search = \"verlett\""),
            "sim.neighbor_search",
            "did you mean \"verlet\"?",
        ),
        ("h one", edit("h = 0.2", "h = 1.0"), "potential.h", "expected a number in (0, 1)"),
        ("h zero", edit("h = 0.2", "h = 0.0"), "potential.h", "expected a number in (0, 1)"),
        // ‖10‖_σ = 9.05, cap = ‖0.9‖_σ + 0.01 (‖1‖_σ − ‖0.9‖_σ) = 0.3461: h must exceed 0.0382.
        (
            "h below the collision cap",
            edit("h = 0.2", "h = 0.01")
                .replacen("d_safe = 0.1", "d_safe = 0.9", 1)
                .replacen("[1.0, 1.0]", "[1.0, 3.0]", 1)
                .replacen("[2.0, 1.0]", "[2.0, 5.0]", 1)
                .replacen("[3.0, 1.0]", "[3.0, 7.0]", 1),
            "potential.h",
            "expected more than 0.0382",
        ),
        (
            "d_safe = d_a",
            edit("d_safe = 0.1", "d_safe = 1.0"),
            "potential.d_safe",
            "expected less than potential.d_a = 1",
        ),
        ("d_a = range", edit("d_a = 1.0", "d_a = 10.0"), "potential.d_a", "expected less than potential.range = 10"),
        (
            "output_dt > t_end",
            edit("output_dt = 0.5", "output_dt = 6.0"),
            "sim.output_dt",
            "expected at most sim.t_end = 5",
        ),
        (
            "output format",
            format!("{}\n[output]\nformat = \"parket\"\n", base()),
            "output.format",
            "found \"parket\", expected one of \"csv\", \"parquet\", \"both\"; did you mean \"parquet\"?",
        ),
        (
            "output format type",
            format!("{}\n[output]\nformat = 1\n", base()),
            "output.format",
            "expected one of \"csv\", \"parquet\", \"both\"",
        ),
        (
            "row groups of no row",
            format!("{}\n[output]\nformat = \"parquet\"\nrow_group_rows = 0\n", base()),
            "output.row_group_rows",
            "found 0, expected a whole number ≥ 1",
        ),
        ("r_s <= r_nb", prox("r_s = 8.0", "r_s = 6.0"), "topology.r_s", "expected more than topology.r_nb = 6"),
        ("r_nb <= r_a", prox("r_a = 2.0", "r_a = 7.0"), "topology.r_nb", "expected more than topology.r_a = 7"),
        ("r_a zero", prox("r_a = 2.0", "r_a = 0.0"), "topology.r_a", "expected a number > 0"),
        ("dwell zero", prox("dwell = 0.1", "dwell = 0.0"), "topology.dwell", "expected a number > 0"),
        ("dwell negative", prox("dwell = 0.1", "dwell = -0.1"), "topology.dwell", "expected a number > 0"),
        ("dwell missing", prox("dwell = 0.1", ""), "topology.dwell", "proximity mode needs topology.dwell > 0"),
        ("ids not 1..N", edit("id = 3", "id = 7"), "agents[2].id", "expected 3 (ids are 1..N"),
        ("duplicate id", edit("id = 3", "id = 2"), "agents[2].id", "already the id of agents[1]; expected 3"),
        ("agents and swarm", format!("{}{SWARM}", base()), "swarm", "expected exactly one of them"),
        (
            "neither agents nor swarm",
            format!("{HEAD}{ALLIANCES}"),
            "agents",
            "expected one [[agents]] table per agent or a [swarm] table",
        ),
        (
            "box min > max",
            swarm("[[0.0, 0.0], [5.0, 5.0]]", "[[6.0, 0.0], [5.0, 5.0]]"),
            "swarm.position_box",
            "component 0: found min 6 > max 5, expected min ≤ max",
        ),
        ("edge to an unknown agent", edit("[3, 4]]", "[3, 9]]"), "topology.edges[2][1]", "expected an id in 1..=4"),
        (
            "self-loop",
            edit("[2, 3]", "[2, 2]"),
            "topology.edges[1]",
            "self-loop on agent 2, expected two different agents",
        ),
        (
            "duplicate edge",
            edit("[2, 3]", "[2, 1]"),
            "topology.edges[1]",
            "duplicate edge 2-1 (also topology.edges[0]), expected each edge once",
        ),
        (
            "AA not a member",
            edit(ALLIANCES, "[[alliances]]\naa = 2\nmembers = [1]\n\n[[alliances]]\naa = 3\nmembers = [2, 3, 4]\n\n"),
            "alliances[0].aa",
            "not a member: expected one of alliances[0].members",
        ),
        (
            "agent in two alliances",
            edit(
                ALLIANCES,
                "[[alliances]]\naa = 1\nmembers = [1, 2]\n\n[[alliances]]\naa = 3\nmembers = [2, 3, 4]\n\n",
            ),
            "alliances[1].members[0]",
            "already a member of alliances[0]: expected each agent in exactly one alliance",
        ),
        (
            "agent in no alliance",
            edit("members = [1, 2, 3, 4]", "members = [1, 2, 3]"),
            "alliances",
            "agent 4 is in no alliance, expected every agent in exactly one",
        ),
        (
            "no alliance",
            edit("seed = 1\n", "seed = 1\nalliances = []\n").replacen(ALLIANCES, "", 1),
            "alliances",
            "expected at least one [[alliances]] table with an AA",
        ),
        (
            "no alliances key",
            edit(ALLIANCES, ""),
            "alliances",
            "found no alliance, expected at least one [[alliances]] table with an AA (or swarm.alliance_size)",
        ),
        (
            "two agents within d_safe",
            edit("position = [1.0, 1.0]", "position = [0.05, 1.0]"),
            "agents[1].position",
            "agents 1 and 2 start 0.05 apart, expected more than potential.d_safe = 0.1",
        ),
        (
            "coincident random agents",
            format!("{HEAD}{ALLIANCES}{}", SWARM.replacen("[5.0, 5.0]]", "[0.0, 0.0]]", 1)),
            "swarm.position_box",
            "expected more than potential.d_safe = 0.1",
        ),
        (
            "agent inside an obstacle",
            edit("center = [10.0, 10.0]", "center = [3.0, 1.5]"),
            "agents[3].position",
            "agent 4 starts 0.5 from the centre of obstacles[0], expected more than its critical radius 1",
        ),
        (
            "critical > detect",
            edit("critical = 1.0", "critical = 4.0"),
            "obstacles[0].critical",
            "expected less than obstacles[0].detect = 3",
        ),
        (
            "radius > critical",
            edit("critical = 1.0", "critical = 1.0\nradius = 2.0"),
            "obstacles[0].critical",
            "expected at least obstacles[0].radius = 2",
        ),
        (
            "absurd size",
            format!(
                "{}{}",
                HEAD.replacen("output_dt = 0.5", "output_dt = 0.001", 1),
                "[[alliances]]\naa = 1\nmembers = [1]\n\n[swarm]\ncount = 1000000\nposition_box = [[0.0, 0.0], [1e4, 1e4]]\n"
            ),
            "sim.output_dt",
            "pass --allow-large to run it anyway",
        ),
        (
            "unknown shape",
            edit("members = [1, 2, 3, 4]", "members = [1, 2, 3, 4]\nshape = \"triangle\""),
            "alliances[0].shape",
            "expected one of",
        ),
        (
            "slots without a custom shape",
            edit("members = [1, 2, 3, 4]", "members = [1, 2, 3, 4]\nshape = \"line\"\nslots = [[0, 0]]"),
            "alliances[0].slots",
            "only a custom shape takes slots",
        ),
        (
            "custom shape with too few slots",
            edit("members = [1, 2, 3, 4]", "members = [1, 2, 3, 4]\nshape = \"custom\"\nslots = [[0, 0], [-2, 0]]"),
            "alliances[0].slots",
            "one slot per member",
        ),
        (
            "slots closer than d_a",
            edit("members = [1, 2, 3, 4]", "members = [1, 2, 3, 4]\nshape = \"column\"\nspacing = 0.5"),
            "alliances[0].spacing",
            "expected at least d_a = 1",
        ),
        (
            "event after the end",
            format!("{}[[events]]\nt = 9.0\nfail = [1]\n", base()),
            "events[0].t",
            "expected a time in [0, sim.t_end = 5)",
        ),
        (
            "event on an unknown alliance",
            format!("{}[[events]]\nt = 1.0\nalliance = 3\nshape = \"line\"\n", base()),
            "events[0].alliance",
            "alliance 3 does not exist",
        ),
        (
            "event that does nothing",
            format!("{}[[events]]\nt = 1.0\n", base()),
            "events[0]",
            "expected at least one of",
        ),
        (
            "event failing an unknown agent",
            format!("{}[[events]]\nt = 1.0\nfail = [9]\n", base()),
            "events[0].fail[0]",
            "agent 9 does not exist",
        ),
        (
            "initial speed above the limit",
            format!(
                "{}[limits]\nmax_speed = 0.5\n",
                edit("position = [0.0, 1.0]", "position = [0.0, 1.0]\nvelocity = [1.0, 0.0]")
            ),
            "agents[0].velocity",
            "expected at most its max_speed 0.5",
        ),
        (
            "edges in proximity mode",
            edit("mode = \"fixed\"", PROXIMITY),
            "topology.edges",
            "found an edge list in proximity mode, expected none",
        ),
        (
            "a proximity key in fixed mode",
            edit("mode = \"fixed\"", "mode = \"fixed\"\nr_s = 3.0"),
            "topology.r_s",
            "found 3 in fixed mode, expected no topology.r_s",
        ),
        (
            "a spacing on a lattice",
            edit("members = [1, 2, 3, 4]", "members = [1, 2, 3, 4]\nspacing = 2.0"),
            "alliances[0].spacing",
            "found a spacing with shape = \"lattice\", expected none",
        ),
        (
            "a count beyond 64-bit integers",
            swarm("count = 4", "count = 18446744073709551615"),
            "swarm.count",
            "found 18446744073709551615, beyond TOML's 64-bit integers, expected a whole number ≤ 9223372036854775807",
        ),
        (
            "a number beyond 64-bit integers",
            edit("t_end = 5.0", "t_end = 100000000000000000000"),
            "sim.t_end",
            "expected a number > 0: write it as a float",
        ),
        (
            "a million agents that cannot keep their spacing",
            format!(
                "{HEAD}{}",
                SWARM.replacen("count = 4", "count = 1000000\nalliance_size = 1000\nmin_spacing = 1.0", 1)
            ),
            "swarm.min_spacing",
            "at which at most 39 agents fit in swarm.position_box",
        ),
        (
            "more events than allowed",
            format!("{}{}", base(), "[[events]]\nt = 1.0\nd_a = 1.0\n".repeat(10_001)),
            "events[10000]",
            "found 10001 [[events]], expected at most 10000",
        ),
        (
            "negative take-over delay",
            format!("{}[formation]\ntakeover_delay = -1.0\n", base()),
            "formation.takeover_delay",
            "expected a number ≥ 0",
        ),
    ]
}

#[test]
fn every_bad_input_is_refused_with_its_key_and_what_is_expected() {
    let tmp = tempfile::tempdir().unwrap();
    for (what, body, key, expected) in cases() {
        write(tmp.path(), "bad.toml", &body);
        for args in [&["validate", "bad.toml"][..], &["run", "bad.toml", "--out", "o"][..]] {
            let o = skein(args, tmp.path());
            let msg = text(&o);
            assert_eq!(o.status.code(), Some(2), "{what} ({args:?}): {msg}");
            let line = msg.lines().find(|l| l.contains(expected)).unwrap_or_else(|| {
                panic!("{what} ({args:?}): no line says {expected:?}:\n{msg}");
            });
            // `error: FILE:LINE:COL: KEY: found …, expected …` (a syntax error has no key).
            let named = if key.starts_with("bad.toml:") {
                line.starts_with(&format!("error: {key}"))
            } else {
                line.starts_with("error: bad.toml:") && line.contains(&format!(": {key}: "))
            };
            assert!(named, "{what}: {line:?} does not name {key}");
            assert!(!tmp.path().join("o").exists(), "{what}: output was written");
        }
    }
}

#[test]
fn messages_point_at_the_line_and_column_of_the_value() {
    let tmp = tempfile::tempdir().unwrap();
    let body = edit("d_a = 1.0", "d_a = 10.0");
    let line = body.lines().position(|l| l == "d_a = 10.0").unwrap() + 1;
    write(tmp.path(), "bad.toml", &body);
    let o = skein(&["validate", "bad.toml"], tmp.path());
    let want = format!("error: bad.toml:{line}:7: potential.d_a: found 10, expected less than potential.range = 10");
    assert_eq!(text(&o).lines().next(), Some(want.as_str()), "{}", text(&o));
}

#[test]
fn several_errors_in_one_file_are_all_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let body = edit("k = 10.0", "k = nan")
        .replacen("d_a = 1.0", "d_a = 20.0", 1)
        .replacen("dt = 0.01", "dt = 0.01\nsubsteps = 2", 1)
        .replacen("[2, 3]", "[2, 2]", 1)
        .replacen("members = [1, 2, 3, 4]", "members = [1, 2, 3]", 1)
        .replacen("integrator = \"dopri5\"", "integrator = \"rk5\"", 1);
    write(tmp.path(), "bad.toml", &body);
    let o = skein(&["validate", "bad.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    let msg = text(&o);
    let errors: Vec<&str> = msg.lines().filter(|l| l.starts_with("error: ")).collect();
    let keys = ["sim.integrator", "sim.substeps", "potential.k", "potential.d_a", "topology.edges[1]", "alliances"];
    assert_eq!(errors.len(), keys.len(), "{msg}");
    // In file order.
    for (line, key) in errors.iter().zip(keys) {
        assert!(line.contains(&format!(": {key}: ")), "{line} should name {key}");
    }
    assert!(msg.ends_with("bad.toml: 6 errors, 0 warnings\n"), "{msg}");
}

#[test]
fn only_the_first_problems_are_listed_and_the_rest_counted() {
    let tmp = tempfile::tempdir().unwrap();
    // 70 edges naming agent 9, one per line after the first: 70 errors.
    let edges: String = (1..=70).map(|i| format!("\n  [{}, 9],", i % 4 + 1)).collect();
    let body = edit(EDGES, &format!("\nedges = [{edges}\n]"));
    write(tmp.path(), "bad.toml", &body);
    let o = skein(&["validate", "bad.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    let msg = text(&o);
    let errors: Vec<&str> = msg.lines().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(errors.len(), 50, "{msg}");
    // The first 50 in file order: edges[0] to edges[49], one line each.
    let first = body.lines().position(|l| l == "  [2, 9],").unwrap() + 1;
    for (k, line) in errors.iter().enumerate() {
        let at = format!("error: bad.toml:{}:7: topology.edges[{k}][1]: found agent 9", first + k);
        assert!(line.starts_with(&at), "{line:?} should start with {at:?}");
    }
    assert!(msg.contains("bad.toml: and 20 more problems (the first 50 in file order are listed)"), "{msg}");
    assert!(msg.ends_with("bad.toml: 70 errors, 0 warnings\n"), "{msg}");
}

#[test]
fn a_file_that_is_not_utf8_is_refused_with_its_byte_offset_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let mut latin1 = base().replacen("name = \"base\"", "name = \"caf", 1).into_bytes();
    let at = latin1.iter().position(|&b| b == b'\n').unwrap();
    latin1.splice(at..at, [0xE9, b'"']);
    fs::write(tmp.path().join("latin1.toml"), &latin1).unwrap();
    let utf16: Vec<u8> = [0xFF, 0xFE].into_iter().chain(base().encode_utf16().flat_map(u16::to_le_bytes)).collect();
    fs::write(tmp.path().join("utf16.toml"), utf16).unwrap();
    for (file, want) in [
        (
            "latin1.toml",
            "error: latin1.toml:1:12: found the byte 0xE9 at byte offset 11 (line 1), which is not UTF-8, expected a UTF-8 text file",
        ),
        (
            "utf16.toml",
            "error: utf16.toml:1:1: found a file in UTF-16 little-endian (it starts with the bytes FF FE), expected UTF-8",
        ),
    ] {
        for cmd in ["validate", "run"] {
            let o = skein(&[cmd, file, "--out", "o"][..if cmd == "run" { 4 } else { 2 }], tmp.path());
            assert_eq!(o.status.code(), Some(2), "{cmd} {file}: {}", text(&o));
            assert!(text(&o).starts_with(want), "{cmd} {file}: {}", text(&o));
            assert!(!tmp.path().join("o").exists());
        }
    }
}

#[test]
fn a_cut_off_agent_is_a_warning_and_an_error_with_strict() {
    let tmp = tempfile::tempdir().unwrap();
    let body = edit("[[1, 2], [2, 3], [3, 4]]", "[[1, 2], [3, 4]]");
    let line = body.lines().position(|l| l == "[topology]").unwrap() + 1;
    write(tmp.path(), "cut.toml", &body);
    let o = skein(&["validate", "cut.toml"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let stderr = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).into_owned();
    let want = format!(
        "warning: cut.toml:{line}:1: topology: the connectivity assumption fails at t0: agents 3, 4 have no path to an AA"
    );
    let want = want.as_str();
    assert!(stderr(&o).starts_with(want), "{}", text(&o));
    let o = skein(&["validate", "cut.toml", "--strict"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(stderr(&o).starts_with(&want.replacen("warning", "error", 1)), "{}", text(&o));
    let o = skein(&["run", "cut.toml", "--strict", "--out", "o"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(!tmp.path().join("o").exists());
    // Without --strict the run goes ahead, the warning printed first.
    let o = skein(&["run", "cut.toml", "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).starts_with("warning: cut.toml"), "{}", text(&o));
}

/// In proximity mode the t0 graph is the one sampled within `r_nb`.
#[test]
fn proximity_connectivity_uses_the_graph_sampled_at_t0() {
    let tmp = tempfile::tempdir().unwrap();
    // Agents 1-3 are 1 apart, agent 4 is 5 from agent 3: cut off for r_nb = 4, not for r_nb = 6.
    let far = proximity("", "").replacen("position = [3.0, 1.0]", "position = [7.0, 1.0]", 1);
    write(tmp.path(), "p6.toml", &far);
    let o = skein(&["validate", "p6.toml", "--strict"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    write(tmp.path(), "p4.toml", &far.replacen("r_nb = 6.0", "r_nb = 4.0", 1));
    let o = skein(&["validate", "p4.toml", "--strict"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("agent 4 has no path to an AA"), "{}", text(&o));
}

#[test]
fn the_size_guard_states_the_estimate_and_the_flag_lifts_it() {
    let tmp = tempfile::tempdir().unwrap();
    // 100 agents every 1e-5 s for 5 s: 500,002 samples × (101 rows × 104 bytes
    // + a metrics row of 180) = 5.34e9 bytes by the estimate of the module docs.
    let body = format!(
        "{}[[alliances]]\naa = 1\nmembers = [{}]\n\n[swarm]\ncount = 100\nposition_box = [[0.0, 0.0], [100.0, 100.0]]\n",
        HEAD.replacen("output_dt = 0.5", "output_dt = 1e-5", 1).replacen(
            "edges = [[1, 2], [2, 3], [3, 4]]",
            "edges = []",
            1
        ),
        (1..=100).map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
    );
    write(tmp.path(), "big.toml", &body);
    let o = skein(&["validate", "big.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("sim.output_dt: found an estimated output of 5.3 GB (5.000e5 samples × 101 rows of trajectory.csv), expected at most 4.0 GB: pass --allow-large"), "{}", text(&o));
    let o = skein(&["validate", "big.toml", "--allow-large"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
}
