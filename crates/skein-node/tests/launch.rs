//! `skein-node launch --lockstep`: one OS process per agent over Zenoh on
//! loopback, and the folder it records equals `skein run`'s: the same
//! `trajectory.csv` and `metrics.csv` bytes, and a summary that `skein`
//! reads back.

use std::path::{Path, PathBuf};
use std::process::Command;

use skein_cli::outdir::Target;
use skein_node::launch::load_scenario;

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios").join(format!("{name}.toml"))
}

fn launched_equals_skein_run(name: &str) {
    let path = scenario(name);
    let dir = tempfile::tempdir().unwrap();
    let (sim, net) = (dir.path().join("sim"), dir.path().join("net"));
    let (s, built) = load_scenario(&path).unwrap();
    skein_cli::run::run_to(&s, built, &Target::Exact { path: sim.clone(), force: false }, true).unwrap();

    let out = Command::new(env!("CARGO_BIN_EXE_skein-node"))
        .args(["launch", "--lockstep", "--quiet", "--out"])
        .arg(&net)
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{name}: launch failed: {stderr}");
    for f in ["trajectory.csv", "metrics.csv"] {
        let (a, b) = (std::fs::read(sim.join(f)).unwrap(), std::fs::read(net.join(f)).unwrap());
        assert!(a.len() > 10_000, "{f}: {} bytes", a.len());
        assert!(a == b, "{name}: {f} differs between skein run and launch");
    }
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(net.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "ok");
    assert_eq!(summary["integrator"], "rk4");
}

#[test]
fn paper_fig4_over_processes_ideal() {
    launched_equals_skein_run("paper-fig4-rk4");
}

#[test]
fn paper_fig4_over_processes_radio() {
    launched_equals_skein_run("paper-fig4-rk4-radio");
}

#[test]
fn hierarchy_12_over_processes_radio() {
    launched_equals_skein_run("hierarchy-12-rk4-radio");
}

/// A scenario lockstep cannot run is refused before any process starts.
#[test]
fn an_adaptive_integrator_is_refused() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../skein-scenario/presets/paper-fig4.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_skein-node")).arg("launch").arg(&path).output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("sim.integrator") && stderr.contains("rk4"), "{stderr}");
}
