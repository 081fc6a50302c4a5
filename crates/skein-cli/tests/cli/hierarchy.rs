//! The hierarchy presets end to end: `hierarchy-12` (the paper's Fig. 2
//! structure), `failover` (an AA fails and a follower takes over) and a
//! shaped alliance that changes shape by an event.

use std::fs;

use serde_json::Value;
use skein_core::simulate::Outcome;

use crate::command::{skein, text};
use crate::{Ran, preset, run_2d};

fn summary(dir: &std::path::Path) -> Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn hierarchy_12_each_aa_reaches_its_own_anchor() {
    let s = preset("hierarchy-12");
    let Ran { report, metrics: m, model, last, .. } = run_2d(&s);
    assert_eq!(report.outcome, Outcome::Completed);
    assert!(report.collisions.is_empty());
    assert_eq!(model.structure.alliances().len(), 3);
    let mut aa = [0.0; 3];
    model.aa_errors(40.0, &last, &mut aa);
    for (a, e) in aa.iter().enumerate() {
        assert!(*e < 1e-6, "alliance {}: AA {} from its anchor", a + 1, e);
    }
    let lastm = m.last.unwrap();
    assert!(lastm.max_velocity_error < 1e-6, "{}", lastm.max_velocity_error);
    assert!(m.energy_max_increase / (1.0 + m.energy_initial.abs()) < 1e-9, "J rose by {}", m.energy_max_increase);
    // Each alliance ends as the paper's 4-agent square (side 0.897, docs/model.md §16),
    // and the alliances keep their anchors' distances (6.4 m), far beyond d_a.
    for al in model.structure.alliances() {
        let mut d: Vec<f64> = Vec::new();
        for (k, &i) in al.members.iter().enumerate() {
            for &j in &al.members[k + 1..] {
                d.push((model.position(&last, i) - model.position(&last, j)).norm());
            }
        }
        d.sort_by(f64::total_cmp);
        assert!((d[0] - 0.897).abs() < 2e-3 && (d[3] - 0.897).abs() < 2e-3, "sides {d:?}");
        assert!((d[4] - 1.269).abs() < 2e-3 && (d[5] - 1.269).abs() < 2e-3, "diagonals {d:?}");
    }
    assert!(m.min_pair_distance > 0.5);
}

#[test]
fn failover_a_follower_takes_over_and_the_formation_recovers() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--preset", "failover", "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&tmp.path().join("o"));
    assert_eq!(s["status"], "ok");
    assert_eq!(s["agents_alive"], 11);
    let failures = s["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0]["t"], 15.0);
    assert_eq!(failures[0]["agent"], 1);
    assert_eq!(failures[0]["aa_of"], 1);
    let takeovers = s["takeovers"].as_array().unwrap();
    assert_eq!(takeovers.len(), 1);
    let t = &takeovers[0];
    assert_eq!(t["alliance"], 1);
    assert_eq!(t["old_aa"], 1);
    // The default rule: the survivor nearest the anchor at 15 s. In the
    // settled square with AA 1 on the anchor, agent 4 sits on the diagonal
    // (1.269 away) and agents 2 and 3 on the sides (0.897): the lower id wins.
    let new = t["new_aa"].as_u64().unwrap();
    let traj = fs::read_to_string(tmp.path().join("o/trajectory.csv")).unwrap();
    let at = |time: &str, id: u64| -> Vec<f64> {
        let row = traj.lines().find(|l| l.starts_with(&format!("{time},{id},"))).unwrap();
        row.split(',').skip(3).take(2).map(|x| x.parse().unwrap()).collect()
    };
    let leader = at("15", 0);
    let anchor = [leader[0] - 3.0, leader[1]];
    let dist = |id: u64| {
        let p = at("15", id);
        ((p[0] - anchor[0]).powi(2) + (p[1] - anchor[1]).powi(2)).sqrt()
    };
    let nearest = (2..=4).min_by(|&a, &b| dist(a).total_cmp(&dist(b))).unwrap();
    assert_eq!(new, nearest, "distances to the anchor: {:?}", (2..=4).map(dist).collect::<Vec<_>>());
    // Take-over at the failure time, recovery within a few seconds.
    assert_eq!(t["t"], 15.0);
    let recovery = t["recovery_time"].as_f64().expect("the formation recovers");
    assert!(recovery > 0.0 && recovery < 10.0, "recovery {recovery}");
    let aa = s["final_aa_position_errors"].as_array().unwrap();
    assert!(aa.iter().all(|e| e.as_f64().unwrap() < 1e-6), "{aa:?}");
    // Agent 1 is written as failed from then on, and the new AA as aa.
    assert!(traj.lines().any(|l| l.starts_with("40,1,failed,")));
    assert!(traj.lines().any(|l| l.starts_with(&format!("40,{new},aa,"))));
    assert!(traj.lines().any(|l| l.starts_with("14.5,1,aa,")));
}

#[test]
fn a_shaped_alliance_flies_its_shape_and_changes_it_at_an_event() {
    // hierarchy-12's first alliance alone, as a diamond; at 20 s it becomes a column.
    let text = preset("hierarchy-12").to_toml();
    let mut s: toml::Table = toml::from_str(&text).unwrap();
    s.insert("name".into(), "shaped".into());
    let agents: Vec<toml::Value> = s["agents"].as_array().unwrap()[..4].to_vec();
    s.insert("agents".into(), toml::Value::Array(agents));
    let mut al = s["alliances"].as_array().unwrap()[0].as_table().unwrap().clone();
    al.insert("shape".into(), "diamond".into());
    al.insert("spacing".into(), 1.5.into());
    s.insert("alliances".into(), toml::Value::Array(vec![toml::Value::Table(al)]));
    s["topology"].as_table_mut().unwrap().insert(
        "edges".into(),
        toml::from_str::<toml::Table>("e = [[1, 2], [1, 3], [2, 4], [3, 4], [1, 4], [2, 3]]").unwrap()["e"].clone(),
    );
    let event: toml::Table = toml::from_str("t = 20.0\nshape = \"column\"\nspacing = 1.5").unwrap();
    s.insert("events".into(), toml::Value::Array(vec![toml::Value::Table(event)]));
    let scenario = skein_cli::scenario::Scenario::parse(&toml::to_string(&s).unwrap(), "shaped").unwrap();
    let b = scenario.build::<2>().unwrap();
    let (model, y0, integ, settings) = (b.model, b.y0, b.integrator, b.settings);
    struct At20(Vec<f64>, Vec<f64>);
    impl skein_core::simulate::Observer<2> for At20 {
        fn sample(&mut self, s: &skein_core::simulate::Sample<'_, 2>) -> std::ops::ControlFlow<()> {
            if s.t <= 20.0 {
                self.0 = s.y.to_vec();
            }
            self.1 = s.y.to_vec();
            std::ops::ControlFlow::Continue(())
        }
    }
    let mut seen = At20(Vec::new(), Vec::new());
    let (r, _) = skein_core::simulate::simulate(&model, integ, &y0, settings, &mut seen).unwrap();
    assert_eq!(r.outcome, Outcome::Completed);
    // Before the event: a diamond of side 1.5 (diagonals 1.5·√2 and 3).
    let sorted_distances = |y: &[f64]| {
        let mut d = Vec::new();
        for i in 0..4 {
            for j in i + 1..4 {
                d.push((model.position(y, i) - model.position(y, j)).norm());
            }
        }
        d.sort_by(f64::total_cmp);
        d
    };
    let d = sorted_distances(&seen.0);
    for (k, want) in [1.5, 1.5, 1.5, 1.5, 1.5 * 2f64.sqrt(), 1.5 * 2f64.sqrt()].iter().enumerate() {
        assert!((d[k] - want).abs() < 1e-2, "diamond at 20 s: {d:?}");
    }
    // After it: a column 1.5 apart along the leader's +x, the AA in front.
    let d = sorted_distances(&seen.1);
    for (k, want) in [1.5, 1.5, 1.5, 3.0, 3.0, 4.5].iter().enumerate() {
        assert!((d[k] - want).abs() < 1e-2, "column at 40 s: {d:?}");
    }
    let x = |i: usize| model.position(&seen.1, i);
    for i in 1..4 {
        assert!((x(i)[1] - x(0)[1]).abs() < 1e-2 && x(i)[0] < x(0)[0] - 1.0, "agent {} not behind the AA", i + 1);
    }
}

#[test]
fn corridor_narrows_to_a_column_between_the_walls_and_widens_again() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--preset", "corridor", "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&tmp.path().join("o"));
    assert_eq!(s["status"], "ok");
    assert_eq!(s["obstacle_collision_count"], 0);
    assert_eq!(s["collision_count"], 0);
    // The lane is |y| < 0.4 (walls at ±1.4, detection rings 1.0 from them):
    // no agent even enters a detection ring, so the clearance to the
    // critical rings stays 1.1 m.
    let clearance = s["min_obstacle_clearance"].as_f64().unwrap();
    assert!(clearance > 1.0, "min clearance {clearance}");
    let metrics = fs::read_to_string(tmp.path().join("o/metrics.csv")).unwrap();
    let mut rows = metrics.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let (t_col, f_col) = (col("t"), col("formation_error_1"));
    let formation_at = |t: f64| -> f64 {
        let row = metrics
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .min_by(|a, b| {
                let d = |r: &Vec<&str>| (r[t_col].parse::<f64>().unwrap() - t).abs();
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        row[f_col].parse().unwrap()
    };
    // The diamond before the first change, the column before the walls
    // begin (x = 20, t ≈ 22 for the AA), the diamond again at the end.
    for t in [9.95, 21.0, 49.95, 70.0] {
        assert!(formation_at(t) < 1e-2, "formation error {} at {t} s", formation_at(t));
    }
    assert!(s["final_max_velocity_error"].as_f64().unwrap() < 1e-2);
    // In the corridor every agent flies the middle of the lane.
    let traj = fs::read_to_string(tmp.path().join("o/trajectory.csv")).unwrap();
    let widest = traj
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|r| r[1] != "0")
        .map(|r| (r[3].parse::<f64>().unwrap(), r[4].parse::<f64>().unwrap()))
        .filter(|(x, _)| (19.0..41.0).contains(x))
        .map(|(_, y)| y.abs())
        .fold(0.0, f64::max);
    assert!(widest < 0.4, "an agent flew {widest} m off the corridor's axis");
}
