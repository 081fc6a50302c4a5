//! `skein analyze` and the new run metrics, end to end: the paper's example
//! (its printed L has a sign typo, docs/model.md §3), and the counter-examples
//! that the analyser flags and the run confirms.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

fn skein(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skein")).args(args).current_dir(dir).output().expect("skein runs")
}

fn stdout(o: &Output) -> String {
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The rows of the matrix printed under the line starting with `title`.
fn printed_matrix(text: &str, title: &str, n: usize) -> Vec<Vec<f64>> {
    let mut lines = text.lines().skip_while(|l| !l.starts_with(title)).skip(2);
    (0..n).map(|_| lines.next().unwrap().split_whitespace().skip(1).map(|x| x.parse().unwrap()).collect()).collect()
}

#[test]
fn paper_fig4_prints_the_corrected_laplacian() {
    let tmp = tempfile::tempdir().unwrap();
    let text = stdout(&skein(&["analyze", "--preset", "paper-fig4"], tmp.path()));
    // Edges 1-2, 1-3, 1-4, 2-4, 3-4 with a* = 10: row 2 is (−10, 20, 0, −10),
    // the entry for agent 2's neighbour 4 negative (the paper prints it positive).
    let want = [
        [30.0, -10.0, -10.0, -10.0],
        [-10.0, 20.0, 0.0, -10.0],
        [-10.0, 0.0, 20.0, -10.0],
        [-10.0, -10.0, -10.0, 30.0],
    ];
    assert_eq!(printed_matrix(&text, "L (", 4), want.map(|r| r.to_vec()).to_vec(), "{text}");
    let la = printed_matrix(&text, "La = L + B", 4);
    assert_eq!(la[0][0], 40.0);
    assert!(text.contains("connectivity assumption holds"), "{text}");
    // JSON: La/10 restricted to (p, q, q, r) has the characteristic
    // polynomial (λ − 4)(λ² − 5λ + 1): λ_min(La) = 10 (5 − √21)/2; the graph
    // is K4 less an edge, Laplacian spectrum {0, 2, 4, 4}: λ_2 = 2·10.
    let json: Value =
        serde_json::from_str(&stdout(&skein(&["analyze", "--preset", "paper-fig4", "--json"], tmp.path())))
            .expect("valid JSON");
    let lmin = json["lambda_min_La"]["value"].as_f64().unwrap();
    assert!((lmin - 5.0 * (5.0 - 21f64.sqrt())).abs() < 1e-12, "{lmin}");
    assert!((json["lambda_2"]["value"].as_f64().unwrap() - 20.0).abs() < 1e-12);
    assert_eq!(json["matrices"]["L"][1], serde_json::json!([-10.0, 20.0, 0.0, -10.0]));
    assert_eq!(json["connectivity_assumption"], true);
    assert_eq!(json["cut_off_agents"], serde_json::json!([]));
    assert!(json["dwell"].is_null());
    // σ-norm of d_a = 1 with σ = 1 is √2 − 1.
    assert!((json["spacing"]["d_a"]["sigma"].as_f64().unwrap() - (2f64.sqrt() - 1.0)).abs() < 1e-15);
    assert_eq!(json["spacing"]["range"]["euclidean"], 10.0);
    // J(t0) = V_a + V_l + H, and the closest pair's margin over d_safe = 0 is its distance.
    let e = &json["energy"];
    let sum = e["V_a"].as_f64().unwrap() + e["V_l"].as_f64().unwrap() + e["H"].as_f64().unwrap();
    assert!((e["J"].as_f64().unwrap() - sum).abs() < 1e-9);
    let c = &json["closest_pair"];
    assert_eq!(c["margin"], c["distance"]);
}

/// Four agents in a line, agent 4 far beyond the range and in no edge.
const CUT_OFF: &str = r#"
name = "cut-off"
dim = 2
[sim]
t_end = 20.0
output_dt = 0.1
[gains]
leader_potential = "quadratic"
[leader]
position = [0.0, 0.0]
velocity = [1.0, 1.0]
[topology]
mode = "fixed"
edges = [[1, 2], [2, 3]]
[[alliances]]
aa = 1
members = [1, 2, 3, 4]
[[agents]]
id = 1
position = [0.0, 0.5]
[[agents]]
id = 2
position = [1.0, 0.0]
[[agents]]
id = 3
position = [0.0, -1.0]
velocity = [0.3, 0.0]
[[agents]]
id = 4
position = [100.0, 100.0]
velocity = [0.2, -0.1]
"#;

#[test]
fn an_agent_without_a_path_to_an_aa_is_flagged_and_does_not_reach_the_leader_velocity() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("cut.toml"), CUT_OFF).unwrap();
    let text = stdout(&skein(&["analyze", "cut.toml"], tmp.path()));
    assert!(text.contains("cut off from every AA: agents 4 (alliances 1)"), "{text}");
    assert!(text.contains("connectivity assumption FAILS"), "{text}");
    let json: Value = serde_json::from_str(&stdout(&skein(&["analyze", "cut.toml", "--json"], tmp.path()))).unwrap();
    assert_eq!(json["lambda_min_La"]["value"], 0.0);
    assert_eq!(json["lambda_min_La"]["method"], "graph");
    assert_eq!(json["cut_off_agents"], serde_json::json!([4]));
    assert_eq!(json["lambda_2"]["value"], 0.0);

    // The run: agent 4 senses nobody and hears nobody, so it keeps its
    // velocity (0.2, −0.1); its error |v_4 − v_l| = |(−0.8, −1.1)| stays.
    let o = skein(&["run", "cut.toml", "--out", "run"], tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: Value =
        serde_json::from_str(&fs::read_to_string(tmp.path().join("run/summary.json")).unwrap()).unwrap();
    let stuck = (0.8f64 * 0.8 + 1.1 * 1.1).sqrt();
    assert!((summary["final_max_velocity_error"].as_f64().unwrap() - stuck).abs() < 1e-12, "{summary}");
    assert_eq!(summary["converged"], false);
    assert_eq!(summary["lambda_min_La"], 0.0);
    assert!(summary["velocity_settling_time"].is_null());
    // The agents connected to the AA do reach it.
    let traj = fs::read_to_string(tmp.path().join("run/trajectory.csv")).unwrap();
    for id in 1..=3 {
        let row: Vec<f64> = traj
            .lines()
            .find(|l| l.starts_with(&format!("20,{id},")))
            .unwrap()
            .split(',')
            .skip(3)
            .map(|x| x.parse().unwrap())
            .collect();
        let err = ((row[2] - 1.0).powi(2) + (row[3] - 1.0).powi(2)).sqrt();
        assert!(err < 1e-4, "agent {id}: velocity error {err}");
    }
}

#[test]
fn a_dwell_far_above_the_bound_is_reported_as_violating_it() {
    let tmp = tempfile::tempdir().unwrap();
    let base = skein_cli::presets::find("proximity-2x6").unwrap().toml.to_string();
    assert!(base.contains("dwell = 0.1"));
    fs::write(tmp.path().join("slow.toml"), base.replace("dwell = 0.1", "dwell = 5.0")).unwrap();
    let json: Value = serde_json::from_str(&stdout(&skein(&["analyze", "slow.toml", "--json"], tmp.path()))).unwrap();
    let d = &json["dwell"];
    let bound = d["bound"].as_f64().unwrap();
    assert!(bound > 0.0 && bound < 0.5, "{d}");
    assert_eq!(d["satisfied"], false);
    assert_eq!(json["theorem2_hypotheses"], false);
    // The bound from its formula: min(r_s − r_nb, r_nb − r_a) √σ / (2 √(2 J⁺)).
    let j_plus = json["energy"]["J_plus"].as_f64().unwrap();
    let want = 2f64.min(4.0) / (2.0 * (2.0 * j_plus).sqrt());
    assert!((bound - want).abs() < 1e-12 * want, "{bound} vs {want}");
    let text = stdout(&skein(&["analyze", "slow.toml"], tmp.path()));
    assert!(text.contains("VIOLATES the bound"), "{text}");
    // A dwell below the bound satisfies it.
    fs::write(tmp.path().join("fast.toml"), base.replace("dwell = 0.1", &format!("dwell = {}", 0.5 * bound))).unwrap();
    let json: Value = serde_json::from_str(&stdout(&skein(&["analyze", "fast.toml", "--json"], tmp.path()))).unwrap();
    assert_eq!(json["dwell"]["satisfied"], true);
}

#[test]
fn run_metrics_columns_and_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--preset", "proximity-2x6", "--out", "p"], tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let metrics = fs::read_to_string(tmp.path().join("p/metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let old = "t,J,V_a,V_l,H,max_velocity_error,aa_position_error,min_pair_distance";
    assert!(metrics.starts_with(&format!("{old},lambda_min_La,graph_switches,control_effort,sum_u2,max_u,")));
    assert_eq!(&header[header.len() - 2..], &["formation_error_1", "formation_error_2"]);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<f64>> =
        metrics.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    let summary: Value = serde_json::from_str(&fs::read_to_string(tmp.path().join("p/summary.json")).unwrap()).unwrap();
    let get = |k: &str| summary[k].as_f64().unwrap_or_else(|| panic!("{k}: {}", summary[k]));
    // serde_json's default float parser may be one ulp off.
    let same = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs());
    // ∫ Σ|u|² dt: the trapezoid rule over the sum_u2 column.
    let (t, u2, ce) = (col("t"), col("sum_u2"), col("control_effort"));
    let integral: f64 = rows.windows(2).map(|w| 0.5 * (w[1][t] - w[0][t]) * (w[0][u2] + w[1][u2])).sum();
    assert!((integral - get("control_effort")).abs() <= 1e-9 * integral, "{integral} vs {}", get("control_effort"));
    assert!(same(rows.last().unwrap()[ce], get("control_effort")));
    let max_u = rows.iter().map(|r| r[col("max_u")]).fold(0.0, f64::max);
    assert!(same(max_u, get("max_u")), "{max_u} vs {}", get("max_u"));
    assert!(rows.iter().all(|r| r[col("max_u")].powi(2) <= r[u2] * (1.0 + 1e-12)));
    // The settling time: the first time after which the error column stays below 1e-2.
    let ve = col("max_velocity_error");
    let last_above = rows.iter().rposition(|r| r[ve] >= 1e-2).unwrap();
    assert!(same(get("velocity_settling_time"), rows[last_above + 1][t]));
    assert_eq!(get("settle_tolerance"), 1e-2);
    // λ_min(La(t)): the first row is the t0 value; λ_m is the smallest seen.
    let lam = col("lambda_min_La");
    assert!(same(rows[0][lam], get("lambda_min_La")));
    let lambda_m = rows.iter().map(|r| r[lam]).fold(f64::INFINITY, f64::min);
    assert!(get("lambda_min_La_min") <= lambda_m * (1.0 + 1e-15));
    // This preset's seed is chosen so that every agent has a path to its AA
    // at t0 (`skein validate` warns otherwise), and the graph stays so.
    assert!(get("lambda_min_La_min") > 0.0);
    assert!(get("lambda_min_La_min") <= rows[0][lam]);
    assert!(rows.last().unwrap()[lam] > 0.0);
    assert_eq!(rows.last().unwrap()[col("graph_switches")], get("graph_switches"));
    assert!(summary["lambda_min_La_evaluations"].as_u64().unwrap() >= 2);
    let fe = summary["final_formation_error"].as_array().unwrap();
    assert_eq!(fe.len(), 2);
    assert!(same(fe[0].as_f64().unwrap(), rows.last().unwrap()[col("formation_error_1")]));
}

#[test]
fn formation_error_of_paper_fig4_from_the_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--preset", "paper-fig4", "--out", "f"], tmp.path());
    assert!(o.status.success());
    let traj = fs::read_to_string(tmp.path().join("f/trajectory.csv")).unwrap();
    let x: Vec<[f64; 2]> = (1..=4)
        .map(|id| {
            let r: Vec<f64> = traj
                .lines()
                .find(|l| l.starts_with(&format!("50,{id},")))
                .unwrap()
                .split(',')
                .skip(3)
                .map(|v| v.parse().unwrap())
                .collect();
            [r[0], r[1]]
        })
        .collect();
    // RMS over the graph's edges of |x_i − x_j| − d_a.
    let edges = [[1, 2], [1, 3], [1, 4], [2, 4], [3, 4]];
    let ms: f64 = edges
        .iter()
        .map(|&[i, j]| {
            let (a, b) = (x[i - 1], x[j - 1]);
            (((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() - 1.0).powi(2)
        })
        .sum::<f64>()
        / 5.0;
    let summary: Value = serde_json::from_str(&fs::read_to_string(tmp.path().join("f/summary.json")).unwrap()).unwrap();
    let fe = summary["final_formation_error"][0].as_f64().unwrap();
    // trajectory.csv prints every digit: the two agree to rounding.
    assert!((fe - ms.sqrt()).abs() < 1e-12, "{fe} vs {}", ms.sqrt());
    // The settled square (side 0.897, diagonals 1.269) is not at d_a.
    assert!(fe > 0.05 && fe < 0.3, "{fe}");
    // σ-norm leader potential: the AA error is still ≈ 0.146 at 50 s, so it
    // has not settled below 1e-2; the velocity error has (1.55e-3 at 50 s).
    assert!(summary["aa_position_settling_time"].is_null());
    assert!(summary["velocity_settling_time"].as_f64().unwrap() < 50.0);
}

#[test]
fn large_swarms_print_sizes_instead_of_matrices() {
    let tmp = tempfile::tempdir().unwrap();
    let base = skein_cli::presets::find("proximity-2x6").unwrap().toml.to_string();
    let text = stdout(&skein(&["analyze", "--preset", "proximity-2x6"], tmp.path()));
    assert!(text.contains("La = L + B:"), "12 agents: matrices printed");
    // 30 agents in one alliance, a path graph: 29 edges, La has 30 + 2·29 non-zeros.
    let edges: Vec<String> = (1..30).map(|i| format!("[{i}, {}]", i + 1)).collect();
    let members: Vec<String> = (1..=30).map(|i| i.to_string()).collect();
    let head = base.split("[topology]").next().unwrap();
    let scenario = format!(
        "{head}[topology]\nmode = \"fixed\"\nedges = [{}]\n\n[[alliances]]\naa = 1\nmembers = [{}]\n\n[swarm]\ncount = 30\nposition_box = [[0.0, 0.0], [20.0, 20.0]]\n",
        edges.join(", "),
        members.join(", ")
    );
    fs::write(tmp.path().join("big.toml"), scenario).unwrap();
    let text = stdout(&skein(&["analyze", "big.toml"], tmp.path()));
    assert!(text.contains("A, L, B, La: 30×30; A has 58 non-zeros, L and La 88"), "{text}");
    assert!(!text.contains("La = L + B:"));
    // λ_2 of the path P_30 with a = 10: 10 (2 − 2 cos(π/30)).
    let json: Value = serde_json::from_str(&stdout(&skein(&["analyze", "big.toml", "--json"], tmp.path()))).unwrap();
    let want = 10.0 * (2.0 - 2.0 * (std::f64::consts::PI / 30.0).cos());
    assert!((json["lambda_2"]["value"].as_f64().unwrap() - want).abs() < 1e-12);
    assert!(json["matrices"].is_null());
}
