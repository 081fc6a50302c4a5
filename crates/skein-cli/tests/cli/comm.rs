//! `[comm]` and `[limits]` in scenario files, end to end: the radio preset's
//! counts and information ages against their closed-form values, the output
//! of a run without `[comm]` unchanged, every bad `[comm]` value refused with
//! its key, tier keys over `[comm]` defaults, `inf` through `scenario.toml`,
//! and vehicle limits never exceeded in a run's output.

use std::fs;

use serde_json::Value;
use skein_cli::run::COMM_COLUMNS;
use skein_cli::scenario::Scenario;

use crate::command::{skein, text};
use crate::preset;

fn summary(dir: &std::path::Path) -> Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn the_radio_preset_counts_its_messages_and_ages() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--preset", "paper-fig4-radio", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("out/paper-fig4-radio/latest");
    let s = summary(&out);
    assert_eq!(s["status"], "ok");
    let c = &s["comm"];
    let n = |v: &Value| v.as_u64().unwrap();
    // 10 Hz for 50 s: 500 beacons from each sender; the leader to AA 1 and
    // the five edges in both directions: 11 links.
    assert_eq!(n(&c["messages_sent"]), 500 * 11);
    assert_eq!(n(&c["tiers"]["leader"]["sent"]), 500);
    assert_eq!(n(&c["tiers"]["inter"]["sent"]), 0);
    for tier in ["leader", "intra", "inter"] {
        let t = &c["tiers"][tier];
        assert_eq!(n(&t["sent"]), n(&t["delivered"]) + n(&t["lost"]) + n(&t["in_flight"]), "{tier}");
        // Jitter (10 ms) below the period (100 ms): nothing arrives out of order.
        assert_eq!(n(&t["out_of_order"]), 0, "{tier}");
    }
    let sent = n(&c["messages_sent"]) as f64;
    let p = n(&c["messages_lost"]) as f64 / sent;
    assert!((p - 0.05).abs() < 4.0 * (0.05f64 * 0.95 / sent).sqrt(), "loss rate {p}");
    // Age of a zero-order-held message, averaged over time: latency + mean
    // jitter + half a period = 0.05 + 0.005 + 0.05 = 0.105 s without loss;
    // a loss adds a period to the next gap (5 %: about +0.005 s).
    let mean = c["information_age_mean"].as_f64().unwrap();
    assert!((mean - 0.11).abs() < 0.01, "mean age {mean}");
    let max = c["information_age_max"].as_f64().unwrap();
    assert!((0.15..0.6).contains(&max), "max age {max}");
    // Followers hear the leader through the AA: two hops.
    let news = c["max_no_news"].as_f64().unwrap();
    assert!((0.1..1.0).contains(&news), "no news {news}");
    assert!(s["converged"].as_bool().unwrap());

    let metrics = fs::read_to_string(out.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    assert!(metrics.lines().next().unwrap().ends_with(COMM_COLUMNS));
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let last: Vec<&str> = metrics.lines().last().unwrap().split(',').collect();
    assert_eq!(last[col("messages_sent")].parse::<u64>().unwrap(), n(&c["messages_sent"]));
    let ages: Vec<f64> = metrics
        .lines()
        .skip(2)
        .map(|l| l.split(',').nth(col("information_age_max")).unwrap().parse().unwrap())
        .collect();
    assert_eq!(ages.iter().copied().fold(0.0, f64::max), max);
}

#[test]
fn a_run_without_comm_writes_what_it_wrote_before() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("out/paper-fig4/latest");
    let s = summary(&out);
    assert!(s.get("comm").is_none());
    assert!(s["max_speed"].as_f64().unwrap() > 0.0);
    let metrics = fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(
        metrics.lines().next().unwrap().ends_with(",max_u,formation_error_1"),
        "{}",
        metrics.lines().next().unwrap()
    );
}

const SCENARIO: &str = r#"name = "c"
dim = 2
seed = 3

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
position = [0.0, 1.0]

[[agents]]
id = 2
position = [1.0, 1.0]

[comm]
rate = 10.0
latency = 0.05
"#;

#[test]
fn bad_comm_values_are_refused_with_their_key() {
    let tmp = tempfile::tempdir().unwrap();
    // ([comm] keys, sub-tables, key the message names, what it says is expected).
    let cases = [
        ("loss = 1.5\n", "", "comm.loss", "expected a number in [0, 1]"),
        ("rat = 5.0\n", "", "comm.rat", "did you mean `rate`"),
        ("hold = \"linear\"\n", "", "comm.hold", "expected one of \"zoh\", \"extrapolate\""),
        ("", "[comm.leader]\nrate = 0.0\n", "comm.leader.rate", "expected a number > 0 (or inf)"),
        ("", "[comm.leader]\nrate = nan\n", "comm.leader.rate", "expected a finite number > 0 (or inf)"),
        ("", "[comm.intra]\nlatency = -0.1\n", "comm.intra.latency", "expected a number ≥ 0"),
        ("", "[comm.inter]\noutages = [[3.0, 2.0]]\n", "comm.inter.outages[0]", "expected finite times 0 ≤ t0 < t1"),
        ("", "[comm.inter]\noutages = [1.0, 3.0]\n", "comm.inter.outages[0]", "expected a window [t0, t1]"),
        (
            "",
            "[comm.inter]\noutages = [[1.0, 3.0], [2.0, 4.0]]\n",
            "comm.inter.outages[1]",
            "not before the previous window's end",
        ),
        // The leader tier's own rate is inf; the latency it inherits needs a finite one.
        (
            "",
            "[comm.leader]\nrate = inf\n",
            "comm.latency",
            "link (rate = inf): give a finite rate (the leader tier inherits it)",
        ),
        ("", "[comm.leader]\nrate = inf\nlatency = 0.2\n", "comm.leader.latency", "its default on a continuous link"),
        // Inherited by every tier: named at [comm].
        (
            "loss_start = 4.0\nloss_range = 3.0\n",
            "",
            "comm.loss_range",
            "more than loss_start (inf: no distance loss) (the leader, intra, inter tiers inherit it)",
        ),
        ("sensing_rate = 5.0\n", "", "comm.sensing_rate", "no sensing_rate unless sensing = \"sampled\""),
        ("sensing = \"sampled\"\n", "[comm.intra]\nrate = inf\n", "comm.sensing_rate", "a finite rate"),
    ];
    for (keys, tables, key, expected) in cases {
        let body = format!("{}{tables}", SCENARIO.replace("[comm]\n", &format!("[comm]\n{keys}")));
        fs::write(tmp.path().join("bad.toml"), &body).unwrap();
        for args in [&["validate", "bad.toml"][..], &["run", "bad.toml", "--out", "o"][..]] {
            let o = skein(args, tmp.path());
            let msg = text(&o);
            assert_eq!(o.status.code(), Some(2), "{keys:?} {tables:?} ({args:?}): {msg}");
            let line = msg
                .lines()
                .find(|l| l.contains(expected))
                .unwrap_or_else(|| panic!("{keys:?} {tables:?}: no line says {expected:?}:\n{msg}"));
            assert!(
                line.starts_with("error: bad.toml:") && line.contains(&format!(": {key}: ")),
                "{keys:?} {tables:?}: {line:?} does not name {key}"
            );
            assert!(!tmp.path().join("o").exists());
        }
    }
    // A staleness that every message reaches before the next can arrive is a warning.
    fs::write(tmp.path().join("w.toml"), SCENARIO.replace("[comm]\n", "[comm]\nstaleness = 0.1\n")).unwrap();
    let o = skein(&["validate", "w.toml"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("warning: w.toml:") && text(&o).contains("comm.staleness: found 0.1 s"), "{}", text(&o));
    assert_eq!(skein(&["validate", "--strict", "w.toml"], tmp.path()).status.code(), Some(2));
}

#[test]
fn tier_keys_override_the_comm_defaults_and_inf_round_trips() {
    let body = format!(
        "{SCENARIO}outages = [[0.5, 1.0]]\n[comm.leader]\nrate = inf\nlatency = 0.0\nstaleness = inf\n[comm.inter]\nloss = 0.5\n"
    );
    let s = Scenario::parse(&body, "c.toml").unwrap();
    let c = s.comm.as_ref().unwrap().config(s.seed).unwrap();
    assert!(c.leader.is_continuous() && c.leader.staleness == f64::INFINITY && c.leader.latency == 0.0);
    assert_eq!(c.leader.outages, vec![[0.5, 1.0]]);
    assert_eq!((c.intra.rate, c.intra.latency, c.intra.loss), (10.0, 0.05, 0.0));
    assert_eq!((c.inter.rate, c.inter.latency, c.inter.loss), (10.0, 0.05, 0.5));
    assert_eq!(c.seed, 3);
    let again = Scenario::parse(&s.to_toml(), "again").unwrap();
    assert_eq!(again.comm.as_ref().unwrap().config(again.seed).unwrap(), c);
    // And it runs: the leader link is continuous, so only the 2 × 20 intra
    // beacons of 2 s count.
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("c.toml"), &body).unwrap();
    let o = skein(&["run", "c.toml", "--out", "o", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let c = &summary(&tmp.path().join("o"))["comm"];
    assert_eq!(c["tiers"]["leader"]["sent"], 0);
    assert_eq!(c["tiers"]["intra"]["sent"], 40);
}

#[test]
fn vehicle_limits_are_never_exceeded_in_a_run() {
    // hierarchy-12 with [limits] for all and a lower max_speed for agent 6,
    // at a tight tolerance (|v| ≤ v_max holds to integration tolerance).
    let mut s = preset("hierarchy-12");
    s.sim.rtol = 1e-10;
    s.sim.atol = 1e-12;
    s.sim.t_end = 10.0;
    let mut body = s.to_toml();
    body.push_str("\n[limits]\nmax_speed = 1.5\nmax_acceleration = 3.0\n");
    let body = body.replacen("[[agents]]\nid = 6\n", "[[agents]]\nid = 6\nmax_speed = 1.1\n", 1);
    assert!(body.contains("max_speed = 1.1"));
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("l.toml"), &body).unwrap();
    let o = skein(&["run", "l.toml", "--out", "o", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("o");
    let sm = summary(&out);
    let max_u = sm["max_u"].as_f64().unwrap();
    let max_speed = sm["max_speed"].as_f64().unwrap();
    assert!(max_u <= 3.0 && max_u > 2.999, "max_u {max_u}");
    assert!(max_speed <= 1.5 * (1.0 + 1e-8) && max_speed > 1.45, "max_speed {max_speed}");
    // Agent 6 alone: from the trajectory.
    let traj = fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let speed6 = traj
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|r| r[1] == "6")
        .map(|r| (r[5].parse::<f64>().unwrap().powi(2) + r[6].parse::<f64>().unwrap().powi(2)).sqrt())
        .fold(0.0, f64::max);
    assert!(speed6 <= 1.1 * (1.0 + 1e-8) && speed6 > 1.05, "agent 6: {speed6}");
}
