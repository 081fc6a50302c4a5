//! `skein run` and `skein plot` of a formation flown by quadrotors
//! (docs/vehicles.md): `vehicles.csv` holds what the vehicles did and agrees
//! with the physics (hover thrust, unit quaternions, tilt from the
//! quaternion), metrics and summary carry the vehicle figures, the plot
//! draws them, and a point-mass run writes none of it. Bad `[vehicle]`
//! keys are refused before anything is written.

use std::fs;

use crate::command::{skein, text};

/// Two x500s (the 2-agent test of docs/vehicles.md): converges.
const TWO: &str = r#"
name = "two"
dim = 2
[sim]
t_end = 40.0
output_dt = 0.1
[potential]
k = 10.0
d_a = 2.0
range = 5.0
[gains]
a = 1.0
b = 1.0
k_l = 1.0
leader_potential = "quadratic"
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
position = [5.0, 3.0]
[[agents]]
id = 2
position = [6.0, 1.0]
velocity = [0.5, 0.5]
[vehicle]
model = "quadrotor"
preset = "x500"
"#;

fn column(header: &[&str], row: &[&str], name: &str) -> f64 {
    let k = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("column {name}"));
    row[k].parse().unwrap()
}

#[test]
fn a_quadrotor_run_writes_what_the_vehicles_did() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("two.toml"), TWO).unwrap();
    let o = skein(&["run", "two.toml", "--out", "run", "--plot", "-q"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let run = dir.path().join("run");

    let csv = fs::read_to_string(run.join("vehicles.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[..3], ["t", "id", "model"]);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2 * 401, "two agents, 401 samples");
    let weight = 1.5 * 9.80665;
    for r in &rows {
        assert_eq!(r[2], "quadrotor");
        let q = ["qw", "qx", "qy", "qz"].map(|c| column(&header, r, c));
        let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12, "unit quaternion: {norm}");
        // tilt = acos(R₃₃) = acos(1 − 2(qx² + qy²)).
        let tilt = (1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])).clamp(-1.0, 1.0).acos().to_degrees();
        assert!((column(&header, r, "tilt_deg") - tilt).abs() < 1e-9);
        let rotors: f64 = (1..=4).map(|k| column(&header, r, &format!("rotor_{k}")).powi(2)).sum();
        assert!((column(&header, r, "thrust") - 8.54858e-6 * rotors).abs() < 1e-9 * weight);
    }
    // At the end the formation flies level at the leader's velocity: hover thrust, the weight.
    let last = &rows[rows.len() - 1];
    assert!((column(&header, last, "thrust") - weight).abs() < 0.01 * weight, "{}", column(&header, last, "thrust"));
    assert!(column(&header, last, "tilt_deg") < 2.0);

    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["converged"], true, "{summary}");
    assert_eq!(summary["integrator"], "fleet-rk4");
    let v = &summary["vehicles"];
    assert_eq!(v["quadrotors"], 2);
    assert_eq!(v["formation_rate"], 50.0);
    let largest = rows.iter().map(|r| column(&header, r, "tilt_deg")).fold(0.0, f64::max);
    assert!(v["max_tilt_deg"].as_f64().unwrap() >= largest, "every step's tilt, at least every sample's");
    let metrics = fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(metrics.lines().next().unwrap().ends_with("max_tilt_deg,max_tracking_error,saturated_vehicles"));
    assert!(run.join("plots/vehicles.png").is_file() && run.join("plots/vehicles.svg").is_file());
    let svg = fs::read_to_string(run.join("plots/vehicles.svg")).unwrap();
    assert!(svg.contains("tilt (degrees)"));

    // The same scenario on point masses: no vehicle output at all.
    fs::write(dir.path().join("point.toml"), TWO.replace("model = \"quadrotor\"", "model = \"point\"")).unwrap();
    let o = skein(&["run", "point.toml", "--out", "point", "--plot", "-q"], dir.path());
    assert!(o.status.success(), "{}", text(&o));
    let point = dir.path().join("point");
    assert!(!point.join("vehicles.csv").exists() && !point.join("plots/vehicles.png").exists());
    let summary = fs::read_to_string(point.join("summary.json")).unwrap();
    assert!(!summary.contains("\"vehicles\""));
}

#[test]
fn bad_vehicle_keys_are_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    for (edit, expected) in [
        ("preset = \"x500\"\nattitude_rate = 120.0", "vehicle.attitude_rate"),
        ("preset = \"x501\"", "vehicle.preset"),
        ("preset = \"x500\"\nrotor_speed_max = 100.0", "vehicle.rotor_speed_max"),
        ("preset = \"x500\"\ninertia = [1.0, 2.0]", "vehicle.inertia"),
        ("preset = \"x500\"\nmax_tilt = 95.0", "vehicle.max_tilt"),
        ("preset = \"x500\"\nmass = nan", "vehicle.mass"),
    ] {
        let scenario = TWO.replace("preset = \"x500\"", edit);
        fs::write(dir.path().join("bad.toml"), scenario).unwrap();
        let o = skein(&["run", "bad.toml", "--out", "bad", "-q"], dir.path());
        assert_eq!(o.status.code(), Some(2), "{edit}: {}", text(&o));
        assert!(text(&o).contains(expected), "{edit}: expected {expected:?} in {}", text(&o));
        assert!(!dir.path().join("bad").exists(), "{edit}: nothing written");
    }
}
