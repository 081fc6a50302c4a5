//! Walls, leader missions and the presets that use them, end to end through
//! the `skein` binary: the presets `paper-fig7` and `hierarchy-3d` keep every
//! agent out of every critical ring and settle; walls deflect a formation;
//! an agent driven into a critical ring is an obstacle collision in
//! `summary.json`; mission and obstacle keys are validated with the key
//! path, its line and what is expected.

use std::fs;
use std::path::Path;

use crate::command::{skein, text};

fn summary(dir: &Path, out: &str) -> serde_json::Value {
    let s = fs::read_to_string(dir.join(out).join("summary.json")).unwrap();
    serde_json::from_str(&s).unwrap()
}

fn num(s: &serde_json::Value, key: &str) -> f64 {
    s[key].as_f64().unwrap_or_else(|| panic!("summary.json: {key} is {}", s[key]))
}

fn run_preset(dir: &Path, name: &str) -> serde_json::Value {
    let o = skein(&["run", "--preset", name, "--out", name, "-q"], dir);
    assert!(o.status.success(), "{name}: {}", text(&o));
    let s = summary(dir, name);
    assert_eq!(s["status"], "ok", "{name}");
    assert_eq!(s["collision_count"], 0, "{name}");
    assert_eq!(s["obstacle_collision_count"], 0, "{name}: {}", s["obstacle_collisions"]);
    s
}

/// docs/model.md §16, Fig. 7. Measured (this commit): min clearance 0.752 m,
/// final velocity error 2.31e-3, AA error 0.167 (the σ-norm leader
/// potential converges algebraically, docs/model.md §6), formation error 0.151,
/// velocity settled (1e-2) at 27.4 s.
#[test]
fn paper_fig7_keeps_out_of_the_critical_rings_and_regroups() {
    let tmp = tempfile::tempdir().unwrap();
    let s = run_preset(tmp.path(), "paper-fig7");
    assert!(num(&s, "min_obstacle_clearance") > 0.5, "{}", s["min_obstacle_clearance"]);
    assert!(num(&s, "final_max_velocity_error") < 5e-3, "{}", s["final_max_velocity_error"]);
    assert!(num(&s, "final_aa_position_error") < 0.25, "{}", s["final_aa_position_error"]);
    // Regrouped: the graph neighbours are about d_a apart (within 0.3 m RMS),
    // where with range 10 agent 4 would fly on 13 m away.
    let formation = s["final_formation_error"][0].as_f64().unwrap();
    assert!(formation < 0.3, "{formation}");
    assert!(num(&s, "velocity_settling_time") < 35.0, "{}", s["velocity_settling_time"]);
    assert_eq!(s["converged"], true);
}

/// Measured (this commit): min clearance 0.547 m, final velocity error
/// 5.7e-9, AA error 1.2e-10, formation errors ≤ 4.2e-11 (each alliance a
/// regular tetrahedron of side d_a), velocity settled at 20.9 s and stays
/// settled through the turn (23.7–28.4 s) thanks to the feed-forward.
#[test]
fn hierarchy_3d_keeps_out_of_the_sphere_and_settles_through_the_turn() {
    let tmp = tempfile::tempdir().unwrap();
    let s = run_preset(tmp.path(), "hierarchy-3d");
    assert_eq!(s["dim"], 3);
    assert!(num(&s, "min_obstacle_clearance") > 0.3, "{}", s["min_obstacle_clearance"]);
    assert!(num(&s, "final_max_velocity_error") < 1e-6, "{}", s["final_max_velocity_error"]);
    assert!(num(&s, "final_aa_position_error") < 1e-6, "{}", s["final_aa_position_error"]);
    for e in s["final_formation_error"].as_array().unwrap() {
        assert!(e.as_f64().unwrap() < 1e-6, "{}", s["final_formation_error"]);
    }
    // Settled before the turn begins at 23.7 s, and never unsettled after.
    assert!(num(&s, "velocity_settling_time") < 23.0, "{}", s["velocity_settling_time"]);
    // The leader flew the waypoints: along x, then up y after the turn.
    let traj = fs::read_to_string(tmp.path().join("hierarchy-3d/trajectory.csv")).unwrap();
    let leader_at = |t: &str| -> Vec<f64> {
        let row = traj.lines().find(|l| l.starts_with(&format!("{t},0,leader,"))).unwrap();
        row.split(',').skip(3).map(|x| x.parse().unwrap()).collect()
    };
    // At 10 s: 15 m along x at 1.5 m/s. At 60 s: 90 m of path, the arc of
    // 4.5 π/2 replacing 9 m of legs: 40 − 4.5 + 4.5 + (90 − 35.5 − 4.5 π/2), so y ≈ 51.93.
    let a = leader_at("10");
    assert!((a[0] - 15.0).abs() < 1e-9 && a[1].abs() < 1e-12 && (a[2] - 10.0).abs() < 1e-12, "{a:?}");
    let b = leader_at("60");
    let y = 4.5 + (90.0 - 35.5 - 4.5 * std::f64::consts::FRAC_PI_2);
    assert!((b[0] - 40.0).abs() < 1e-9 && (b[1] - y).abs() < 1e-9, "{b:?} vs y = {y}");
    assert!((b[4] - 1.5).abs() < 1e-12, "{b:?}");
}

const WALLS: &str = r#"
name = "wall-pass"
dim = 2

[sim]
t_end = 40.0
output_dt = 0.05
rtol = 1e-7
atol = 1e-9

[potential]
d_safe = 0.1
range = 5.0

[gains]
leader_potential = "quadratic"

[leader]
position = [0.0, 0.0]
velocity = [1.0, 0.0]

[topology]
mode = "fixed"
edges = [[1, 2], [1, 3], [1, 4], [2, 4], [3, 4]]

[[alliances]]
aa = 1
members = [1, 2, 3, 4]

[[agents]]
id = 1
position = [-1.0, 0.0]

[[agents]]
id = 2
position = [-2.0, 0.5]

[[agents]]
id = 3
position = [-2.0, -0.5]

[[agents]]
id = 4
position = [-3.0, 0.0]

# A slanted wall across the leader's path: the formation slides along it,
# round its upper end.
[[obstacles]]
kind = "wall"
from = [10.0, -4.0]
to = [13.0, 1.0]
detect = 2.0
critical = 0.5

# Then a corridor 6 m wide (kind inferred from the keys).
[[obstacles]]
from = [18.0, -3.0]
to = [35.0, -3.0]
detect = 1.5
critical = 0.4

[[obstacles]]
from = [18.0, 3.0]
to = [35.0, 3.0]
detect = 1.5
critical = 0.4
"#;

/// A formation deflected by a slanted wall and flying a corridor between
/// two more. Measured: min clearance 0.681 m, final velocity error 6.8e-10,
/// AA error 1.5e-11. (A wall square across the path, open at one end, traps
/// the formation instead: the wall's force is normal to it, a local
/// minimum of every potential-field method.)
#[test]
fn walls_deflect_a_formation_without_entering_a_critical_ring() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("walls.toml"), WALLS).unwrap();
    let o = skein(&["run", "walls.toml", "--out", "w", "-q"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(tmp.path(), "w");
    assert_eq!(s["obstacle_collision_count"], 0);
    assert!(num(&s, "min_obstacle_clearance") > 0.5, "{}", s["min_obstacle_clearance"]);
    assert!(num(&s, "final_max_velocity_error") < 1e-6);
    assert!(num(&s, "final_aa_position_error") < 1e-6);
    // The AA went round the upper end of the slanted wall: above y = 1.5
    // (the end at y = 1 plus its critical ring) near x = 13.
    let traj = fs::read_to_string(tmp.path().join("w/trajectory.csv")).unwrap();
    let highest = traj
        .lines()
        .filter(|l| l.split(',').nth(1) == Some("1"))
        .map(|l| l.split(',').nth(4).unwrap().parse::<f64>().unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(highest > 1.5, "{highest}");
    // metrics.csv carries the clearance column with the summary's minimum.
    let metrics = fs::read_to_string(tmp.path().join("w/metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "min_obstacle_clearance").unwrap();
    let min = metrics
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(col).unwrap().parse::<f64>().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(min, num(&s, "min_obstacle_clearance"));
}

/// A 3-D floor (a plane wall, z = 0) under a formation flying at 1.2 m,
/// inside the floor's detection ring: the floor lifts the lowest agents and
/// none comes within its critical distance 0.5 m.
#[test]
fn a_floor_plane_lifts_a_low_formation() {
    let body = r#"
name = "floor"
dim = 3

[sim]
t_end = 20.0
output_dt = 0.1

[potential]
d_safe = 0.1
range = 5.0

[gains]
leader_potential = "quadratic"

[leader]
position = [0.0, 0.0, 1.2]
velocity = [1.0, 0.0, 0.0]

[topology]
mode = "fixed"
edges = [[1, 2], [1, 3], [2, 3]]

[[alliances]]
aa = 1
members = [1, 2, 3]

[[agents]]
id = 1
position = [-1.0, 0.0, 1.2]

[[agents]]
id = 2
position = [-2.0, 0.5, 0.8]

[[agents]]
id = 3
position = [-2.0, -0.5, 0.7]

[[obstacles]]
kind = "wall"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 2.0]
detect = 1.5
critical = 0.5
"#;
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("floor.toml"), body).unwrap();
    let o = skein(&["run", "floor.toml", "--out", "f", "-q"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(tmp.path(), "f");
    assert_eq!(s["obstacle_collision_count"], 0);
    let c = num(&s, "min_obstacle_clearance");
    // Agent 3 starts 0.2 m above the critical distance; it only rises.
    assert!(c > 0.0 && c <= 0.2, "{c}");
    let traj = fs::read_to_string(tmp.path().join("f/trajectory.csv")).unwrap();
    let z_end: Vec<f64> = traj
        .lines()
        .filter(|l| l.starts_with("20,") && !l.contains("leader"))
        .map(|l| l.split(',').nth(5).unwrap().parse().unwrap())
        .collect();
    assert_eq!(z_end.len(), 3);
    assert!(z_end.iter().all(|&z| z > 0.7), "{z_end:?}");
}

/// An agent flung at a wall whose barrier is far too weak to stop it
/// (`k_obstacle = 1e-3`) crosses the critical ring: recorded in
/// `summary.json` with its time, agent and obstacle, the clearance finite,
/// and the run not converged.
#[test]
fn an_agent_reaching_a_critical_ring_is_an_obstacle_collision() {
    let body = r#"
name = "crash"
dim = 2

[sim]
t_end = 2.0
output_dt = 0.01

[potential]
k_obstacle = 1e-3

[gains]
leader_potential = "quadratic"

[leader]
position = [0.0, 0.0]
velocity = [20.0, 0.0]

[topology]
mode = "fixed"
edges = []

[[alliances]]
aa = 1
members = [1]

[[agents]]
id = 1
position = [0.0, 0.0]
velocity = [20.0, 0.0]

[[obstacles]]
center = [-10.0, -10.0]
detect = 2.0
critical = 1.0

[[obstacles]]
kind = "wall"
from = [3.0, -5.0]
to = [3.0, 5.0]
detect = 1.0
critical = 0.5
"#;
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("crash.toml"), body).unwrap();
    let o = skein(&["run", "crash.toml", "--out", "c", "-q"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("obstacle collisions 1"), "{}", text(&o));
    let s = summary(tmp.path(), "c");
    assert_eq!(s["obstacle_collision_count"], 1, "{}", s["obstacle_collisions"]);
    let c = &s["obstacle_collisions"][0];
    assert_eq!((c["agent"].as_u64(), c["obstacle"].as_u64()), (Some(1), Some(1)));
    // At 20 m/s it reaches x = 2.5 at t ≈ 0.125 s; seen at the end of that step.
    let t = c["t"].as_f64().unwrap();
    assert!((0.12..0.2).contains(&t), "{t}");
    let clearance = c["clearance"].as_f64().unwrap();
    assert!(clearance <= 0.0 && clearance > -1.0, "{clearance}");
    assert!(num(&s, "min_obstacle_clearance") < 0.0);
    assert_eq!(s["converged"], false);
}

const VALID: &str = r#"name = "keys"
dim = 2

[sim]
t_end = 2.0
output_dt = 0.5

[leader]
position = [0.0, 0.0]
velocity = [1.0, 0.0]

[topology]
mode = "fixed"
edges = [[1, 2]]

[[alliances]]
aa = 1
members = [1, 2]

[[agents]]
id = 1
position = [-1.0, 0.0]

[[agents]]
id = 2
position = [-2.0, 0.0]

[[obstacles]]
kind = "wall"
from = [5.0, -1.0]
to = [5.0, 1.0]
detect = 2.0
critical = 0.5
"#;

fn edit(from: &str, to: &str) -> String {
    assert!(VALID.contains(from), "{from:?} is not in the scenario");
    VALID.replacen(from, to, 1)
}

const LEADER: &str = "position = [0.0, 0.0]\nvelocity = [1.0, 0.0]\n";

/// Every mission and obstacle kind of the scenario format runs.
#[test]
fn each_mission_and_obstacle_kind_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let variants = [
        edit(
            LEADER,
            "mission = \"waypoints\"\nwaypoints = [[0, 0], [10, 0], [10, 10]]\nspeed = 1.0\nmax_acceleration = 0.5\n",
        ),
        edit(
            LEADER,
            "mission = \"circle\"\ncenter = [0, 0]\nradius = 5.0\nspeed = 1.0\ndirection = \"clockwise\"\nstart_angle = 90\n",
        ),
        edit(LEADER, "mission = \"lemniscate\"\ncenter = [0, 0]\nsize = 4.0\nperiod = 20.0\n"),
        edit(
            LEADER,
            "mission = \"constant\"\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.0]\nacceleration = [0.1, 0.0]\n",
        ),
        edit(
            "kind = \"wall\"\nfrom = [5.0, -1.0]\nto = [5.0, 1.0]",
            "kind = \"circle\"\ncenter = [5.0, 3.0]\nradius = 0.2",
        ),
        edit("kind = \"wall\"\nfrom = [5.0, -1.0]\nto = [5.0, 1.0]", "kind = \"point\"\ncenter = [5.0, 3.0]"),
    ];
    for (k, body) in variants.iter().enumerate() {
        fs::write(tmp.path().join("ok.toml"), body).unwrap();
        let out = format!("o{k}");
        let o = skein(&["run", "ok.toml", "--out", &out, "-q"], tmp.path());
        assert!(o.status.success(), "variant {k}: {}", text(&o));
        assert_eq!(summary(tmp.path(), &out)["status"], "ok");
    }
    // The circle starts at centre + radius (cos 90°, sin 90°) = (0, 5), heading +x (clockwise, seen from above).
    let traj = fs::read_to_string(tmp.path().join("o1/trajectory.csv")).unwrap();
    let row: Vec<f64> = traj.lines().nth(1).unwrap().split(',').skip(3).map(|x| x.parse().unwrap()).collect();
    assert!(row[0].abs() < 1e-12 && (row[1] - 5.0).abs() < 1e-12 && (row[2] - 1.0).abs() < 1e-12, "{row:?}");
}

/// (what, scenario, key path the message must name, what it must say).
fn bad_cases() -> Vec<(&'static str, String, &'static str, &'static str)> {
    let wall = "kind = \"wall\"\nfrom = [5.0, -1.0]\nto = [5.0, 1.0]";
    let three_d = |s: String| {
        s.replace("dim = 2", "dim = 3")
            .replace("[0.0, 0.0]", "[0.0, 0.0, 0.0]")
            .replace("[1.0, 0.0]", "[1.0, 0.0, 0.0]")
            .replace("[-1.0, 0.0]", "[-1.0, 0.0, 0.0]")
            .replace("[-2.0, 0.0]", "[-2.0, 0.0, 0.0]")
    };
    vec![
        ("zero-length wall", edit("to = [5.0, 1.0]", "to = [5.0, -1.0]"), "obstacles[0].to", "length > 0"),
        (
            "plane keys in 2-D",
            edit(wall, "kind = \"wall\"\npoint = [5.0, 0.0]\nnormal = [1.0, 0.0]"),
            "obstacles[0].point",
            "a plane wall is 3-D",
        ),
        (
            "segment keys in 3-D",
            three_d(edit(wall, "kind = \"wall\"\nfrom = [5.0, -1.0, 0.0]\nto = [5.0, 1.0, 0.0]")),
            "obstacles[0].from",
            "a segment wall is 2-D",
        ),
        (
            "zero normal",
            three_d(edit(wall, "kind = \"wall\"\npoint = [5.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 0.0]")),
            "obstacles[0].normal",
            "expected a normal of length > 0",
        ),
        (
            "circle in 3-D",
            three_d(edit(wall, "kind = \"circle\"\ncenter = [5.0, 0.0, 0.0]\nradius = 0.2")),
            "obstacles[0].kind",
            "expected \"sphere\"",
        ),
        (
            "sphere in 2-D",
            edit(wall, "kind = \"sphere\"\ncenter = [5.0, 0.0]\nradius = 0.2"),
            "obstacles[0].kind",
            "expected \"circle\"",
        ),
        (
            "radius on a wall",
            edit("critical = 0.5", "critical = 0.5\nradius = 0.2"),
            "obstacles[0].radius",
            "a wall has no radius",
        ),
        ("wall without its end", edit("to = [5.0, 1.0]\n", ""), "obstacles[0].to", "missing"),
        (
            "unknown kind",
            edit("kind = \"wall\"", "kind = \"cylinder\""),
            "obstacles[0].kind",
            "expected one of \"point\"",
        ),
        (
            "wall rings",
            edit("critical = 0.5", "critical = 2.5"),
            "obstacles[0].critical",
            "expected less than obstacles[0].detect",
        ),
        (
            "agent inside a wall's ring",
            edit("position = [-1.0, 0.0]", "position = [4.8, 0.0]"),
            "agents[0].position",
            "from the wall obstacles[0]",
        ),
        ("unknown mission", edit(LEADER, "mission = \"spiral\"\n"), "leader.mission", "expected one of \"constant\""),
        (
            "key the mission does not use",
            edit(LEADER, "mission = \"circle\"\ncenter = [0, 0]\nradius = 5.0\nspeed = 1.0\nvelocity = [1.0, 0.0]\n"),
            "leader.velocity",
            "mission = \"circle\" does not use",
        ),
        (
            "missing speed",
            edit(LEADER, "mission = \"waypoints\"\nwaypoints = [[0, 0], [10, 0]]\nmax_acceleration = 0.5\n"),
            "leader.speed",
            "mission = \"waypoints\" needs leader.speed",
        ),
        (
            "one waypoint",
            edit(LEADER, "mission = \"waypoints\"\nwaypoints = [[0, 0]]\nspeed = 1.0\nmax_acceleration = 0.5\n"),
            "leader.waypoints",
            "expected at least 2",
        ),
        (
            "waypoints too close for the turn",
            edit(
                LEADER,
                "mission = \"waypoints\"\nwaypoints = [[0, 0], [10, 0], [10, 3]]\nspeed = 2.0\nmax_acceleration = 1.0\n",
            ),
            "leader.waypoints[2]",
            "expected waypoints farther apart, a lower speed or a higher max_acceleration",
        ),
        (
            "a waypoint of the wrong length",
            edit(
                LEADER,
                "mission = \"waypoints\"\nwaypoints = [[0, 0], [10, 0, 1]]\nspeed = 1.0\nmax_acceleration = 0.5\n",
            ),
            "leader.waypoints[1]",
            "expected 2 (dim = 2)",
        ),
        (
            "negative speed",
            edit(LEADER, "mission = \"circle\"\ncenter = [0, 0]\nradius = 5.0\nspeed = -1.0\n"),
            "leader.speed",
            "expected a number > 0",
        ),
        ("constant without velocity", edit("velocity = [1.0, 0.0]\n", ""), "leader.velocity", "needs leader.velocity"),
    ]
}

#[test]
fn bad_obstacle_and_mission_keys_are_refused_with_the_key_and_what_is_expected() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("ok.toml"), VALID).unwrap();
    let o = skein(&["validate", "ok.toml"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    for (what, body, key, expected) in bad_cases() {
        fs::write(tmp.path().join("bad.toml"), &body).unwrap();
        for args in [&["validate", "bad.toml"][..], &["run", "bad.toml", "--out", "o"][..]] {
            let o = skein(args, tmp.path());
            let msg = text(&o);
            assert_eq!(o.status.code(), Some(2), "{what} ({args:?}): {msg}");
            let line = msg
                .lines()
                .find(|l| l.contains(expected))
                .unwrap_or_else(|| panic!("{what} ({args:?}): no line says {expected:?}:\n{msg}"));
            assert!(line.starts_with("error: bad.toml:") && line.contains(&format!(": {key}: ")), "{what}: {line:?}");
            assert!(!tmp.path().join("o").exists(), "{what}: output was written");
        }
    }
}

#[test]
fn a_waypoint_at_fault_is_reported_at_its_line_and_column() {
    let tmp = tempfile::tempdir().unwrap();
    let body = edit(
        LEADER,
        "mission = \"waypoints\"\nspeed = 2.0\nmax_acceleration = 1.0\nwaypoints = [\n  [0, 0],\n  [10, 0],\n  [10, 3],\n]\n",
    );
    let line = body.lines().position(|l| l == "  [10, 3],").unwrap() + 1;
    fs::write(tmp.path().join("bad.toml"), &body).unwrap();
    let o = skein(&["validate", "bad.toml"], tmp.path());
    let want = format!("error: bad.toml:{line}:3: leader.waypoints[2]: the leg to waypoint 2 is 3.000000 long");
    assert!(text(&o).lines().next().unwrap_or("").starts_with(&want), "{}", text(&o));
}
