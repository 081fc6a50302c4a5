//! `skein plot`, `skein run --plot`, `skein view` and `scenario.toml`: every
//! figure is written for paper-fig4, an obstacle run, a 3-D run and a large
//! swarm, with its pixel size, non-blank content and, in the SVG, its title
//! and axis labels. (paper-fig7 is pending: it is another issue's preset;
//! the obstacle scenario below stands in for it.)

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

use skein_cli::plot::{FIGURES, figure_size};
use skein_cli::rundata::RunData;
use skein_cli::scenario::Scenario;

pub fn skein(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skein")).args(args).current_dir(dir).output().expect("skein runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// A 2-D run past one obstacle with a body: leader along the x axis.
pub const OBSTACLE: &str = r#"
name = "obstacle-pass"
dim = 2
seed = 1
[sim]
t_end = 12.0
output_dt = 0.05
[potential]
d_safe = 0.1
[leader]
position = [0.0, 0.0]
velocity = [1.0, 0.0]
[topology]
mode = "fixed"
edges = [[1, 2], [2, 3], [3, 4], [4, 1]]
[[alliances]]
aa = 1
members = [1, 2, 3, 4]
[swarm]
count = 4
position_box = [[-3.0, -2.0], [0.0, 2.0]]
[[obstacles]]
center = [6.0, 0.3]
radius = 0.4
critical = 1.0
detect = 3.0
"#;

/// A 3-D run: 4 agents climbing with the leader.
pub const THREE_D: &str = r#"
name = "climb-3d"
dim = 3
seed = 2
[sim]
t_end = 6.0
output_dt = 0.05
[leader]
position = [0.0, 0.0, 0.0]
velocity = [1.0, 0.5, 0.3]
[topology]
mode = "fixed"
edges = [[1, 2], [2, 3], [3, 4], [1, 4]]
[[alliances]]
aa = 1
members = [1, 2, 3, 4]
[swarm]
count = 4
position_box = [[-4.0, -4.0, -2.0], [4.0, 4.0, 2.0]]
"#;

/// A proximity swarm of `n` agents in one alliance.
fn large(n: usize) -> String {
    let members: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
    format!(
        r#"
name = "swarm-{n}"
dim = 2
seed = 5
[sim]
t_end = 0.5
output_dt = 0.05
[potential]
range = 6.0
[leader]
position = [0.0, 0.0]
velocity = [1.0, 0.0]
[topology]
mode = "proximity"
r_s = 8.0
r_nb = 6.0
r_a = 2.0
dwell = 0.1
[[alliances]]
aa = 1
members = [{}]
[swarm]
count = {n}
position_box = [[-20.0, -20.0], [20.0, 20.0]]
"#,
        members.join(", ")
    )
}

/// Runs `toml` (written to `name.toml`) with `--plot --view` into `out/name`.
fn run_plotted(dir: &Path, name: &str, toml: &str) -> std::path::PathBuf {
    fs::write(dir.join(format!("{name}.toml")), toml).unwrap();
    let out = format!("out/{name}");
    let o = skein(&["run", &format!("{name}.toml"), "--out", &out, "--plot", "--view"], dir);
    assert!(o.status.success(), "{}", text(&o));
    dir.join(out)
}

/// Width, height and the share of non-white pixels of a PNG, and how many
/// distinct colours it has (up to 64).
fn png_stats(path: &Path) -> (u32, u32, f64, usize) {
    let decoder = png::Decoder::new(fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let px = &buf[..info.buffer_size()];
    let mut inked = 0usize;
    let mut colours = std::collections::HashSet::new();
    for p in px.chunks(channels) {
        if p[..3] != [255, 255, 255] {
            inked += 1;
        }
        if colours.len() < 64 {
            colours.insert(p[..3].to_vec());
        }
    }
    (info.width, info.height, inked as f64 / (px.len() / channels) as f64, colours.len())
}

/// Every figure exists as PNG (right size, not blank) and SVG (with the
/// given texts).
fn check_figures(out: &Path, name: &str, dim: usize, texts: &[(&str, &[&str])]) {
    for fig in FIGURES {
        let png = out.join("plots").join(format!("{fig}.png"));
        let (w, h, ink, colours) = png_stats(&png);
        assert_eq!((w, h), figure_size(fig, dim), "{}", png.display());
        assert!(ink > 0.02 && ink < 0.9, "{}: {:.1} % of pixels inked", png.display(), 100.0 * ink);
        assert!(colours >= 8, "{}: only {colours} colours", png.display());
        let svg = fs::read_to_string(out.join("plots").join(format!("{fig}.svg"))).unwrap();
        assert!(svg.starts_with("<svg"), "{fig}.svg");
        assert!(svg.contains(&format!("width=\"{w}\"")) && svg.contains(&format!("height=\"{h}\"")), "{fig}.svg size");
        assert!(svg.contains(&format!(" — {name}")), "{fig}.svg: no title with {name}");
    }
    for (fig, want) in texts {
        let svg = fs::read_to_string(out.join("plots").join(format!("{fig}.svg"))).unwrap();
        for w in *want {
            assert!(svg.contains(w), "{fig}.svg: expected the text {w:?}");
        }
    }
}

const TIME_TEXTS: [(&str, &[&str]); 5] = [
    ("positions", &["Positions", "t (s)", "x (m)", "y (m)", "virtual leader"]),
    ("velocities", &["Velocities", "t (s)", "v_x (m/s)", "v_y (m/s)"]),
    ("energy", &["Energy J = V_a + V_l + H", "t (s)", "energy (model units)", "J (total)", "V_a (pair potentials)"]),
    ("errors", &["Consensus errors", "t (s)", "max velocity error", "settling tolerance 1e-2 m/s"]),
    ("distances", &["Distances", "t (s)", "distance (m)", "min pair distance", "d_safe"]),
];

#[test]
fn paper_fig4_gets_every_plot_and_the_viewer() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--preset", "paper-fig4", "--out", "fig4", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("fig4");
    assert!(!out.join("plots").exists(), "plots only with --plot or `skein plot`");
    let o = skein(&["plot", "fig4"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("12 files"), "{}", text(&o));
    let mut texts = TIME_TEXTS.to_vec();
    texts.push((
        "trajectories",
        &["Trajectories", "x (m)", "y (m)", "active agent (AA)", "final communication edges", "final formation"],
    ));
    check_figures(&out, "paper-fig4", 2, &texts);
    let o = skein(&["view", "fig4"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let html = fs::read_to_string(out.join("view.html")).unwrap();
    assert!(html.contains("<canvas id=\"scene\""));
    // Self-contained: nothing is loaded from elsewhere.
    for external in ["src=\"http", "href=\"http", "src=\"//", "@import", "fetch("] {
        assert!(!html.contains(external), "view.html loads {external}");
    }
}

#[test]
fn obstacle_run_draws_rings_and_clearance() {
    let tmp = tempfile::tempdir().unwrap();
    let out = run_plotted(tmp.path(), "obstacle-pass", OBSTACLE);
    let mut texts = TIME_TEXTS.to_vec();
    texts.push(("trajectories", &["obstacle", "critical ring", "detection ring"]));
    texts.push(("distances", &["min obstacle clearance", "critical ring (clearance 0)", "d_safe = 0.1 m"]));
    check_figures(&out, "obstacle-pass", 2, &texts);
    let html = fs::read_to_string(out.join("view.html")).unwrap();
    assert!(html.contains("\"critical\":1.0") && html.contains("\"detect\":3.0"), "obstacles embedded");
}

#[test]
fn three_d_run_gets_two_projections() {
    let tmp = tempfile::tempdir().unwrap();
    let out = run_plotted(tmp.path(), "climb-3d", THREE_D);
    let mut texts = TIME_TEXTS.to_vec();
    texts.push(("trajectories", &["x–y plane", "x–z plane", "z (m)"]));
    texts.push(("positions", &["z (m)"]));
    texts.push(("velocities", &["v_z (m/s)"]));
    check_figures(&out, "climb-3d", 3, &texts);
}

#[test]
fn large_swarm_plots_sampled_paths_and_bands() {
    let tmp = tempfile::tempdir().unwrap();
    let out = run_plotted(tmp.path(), "swarm-250", &large(250));
    let mut texts = TIME_TEXTS.to_vec();
    texts.retain(|(f, _)| *f != "positions");
    texts.push(("trajectories", &["of 250 paths shown"]));
    texts.push(("positions", &["min–max over 250 agents", "mean over agents"]));
    check_figures(&out, "swarm-250", 2, &texts);
    // One legend entry per agent would be unreadable: none.
    let svg = fs::read_to_string(out.join("plots/positions.svg")).unwrap();
    assert!(!svg.contains("agent 17"));
}

#[test]
fn scenario_toml_is_the_scenario_that_ran() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--preset", "paper-fig4", "--seed", "11", "--out", "s", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let written = fs::read_to_string(tmp.path().join("s/scenario.toml")).unwrap();
    let s = Scenario::parse(&written, "scenario.toml").unwrap();
    assert_eq!(s.seed, 11, "the --seed override is recorded");
    let mut preset = crate::preset("paper-fig4");
    preset.seed = 11;
    assert_eq!(written, preset.to_toml());
    // Rerunning the written scenario reproduces the trajectory byte for byte.
    let o = skein(&["run", "s/scenario.toml", "--out", "again", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        fs::read(tmp.path().join("s/trajectory.csv")).unwrap(),
        fs::read(tmp.path().join("again/trajectory.csv")).unwrap()
    );
}

#[test]
fn run_data_keeps_every_stride_th_sample_and_the_last() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--out", "r", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let dir = tmp.path().join("r");
    // 5001 samples into at most 11 frames: stride ceil(5001 / 10) = 501,
    // samples 0, 501, …, 4509 and the last, 5000.
    let d = RunData::read(&dir, 11).unwrap();
    assert_eq!(d.stride, 501);
    assert_eq!(d.frames(), 11);
    let expect: Vec<f64> = (0..10).map(|k| (k * 501) as f64 * 0.01).chain([50.0]).collect();
    for (t, e) in d.t.iter().zip(&expect) {
        assert!((t - e).abs() < 1e-9, "{t} vs {e}");
    }
    assert_eq!(d.roles, ["aa", "follower", "follower", "follower"]);
    // Positions against the CSV row itself: agent 3 at sample 1002 (frame 2).
    let traj = fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let row: Vec<f64> = traj.lines().nth(1 + 1002 * 5 + 3).unwrap().split(',').filter_map(|v| v.parse().ok()).collect();
    assert_eq!(row[1], 3.0);
    assert_eq!(d.position(2, 3), &[row[2] as f32, row[3] as f32]);
    assert_eq!(d.velocity(2, 3), &[row[4] as f32, row[5] as f32]);
    let metrics = fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let last: f64 = metrics.lines().last().unwrap().split(',').nth(5).unwrap().parse().unwrap();
    assert_eq!(d.metric("max_velocity_error").unwrap()[10], last);
}

#[test]
fn plot_of_a_folder_without_a_run_names_what_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    fs::create_dir(tmp.path().join("empty")).unwrap();
    let o = skein(&["plot", "empty"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("scenario.toml"), "{}", text(&o));
    let o = skein(&["view", "nowhere"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("nowhere: expected an output folder"), "{}", text(&o));
}

#[test]
fn an_edited_scenario_toml_is_checked_before_plotting() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--out", "e", "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let path = tmp.path().join("e/scenario.toml");
    let edited = fs::read_to_string(&path).unwrap().replace("[1, 2]", "[1, 9]");
    assert!(edited.contains("[1, 9]"), "the edit applies");
    fs::write(&path, edited).unwrap();
    let o = skein(&["plot", "e"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("topology.edges[0]: agent 9 does not exist"), "{}", text(&o));
}

#[test]
fn no_progress_bar_when_stderr_is_not_a_terminal() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--out", "p"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(o.stderr.is_empty(), "stderr: {}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_sweep_folder_plots_its_curves() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(
        &[
            "sweep",
            "--preset",
            "paper-fig4",
            "--param",
            "gains.a",
            "--values",
            "2,5,10",
            "--seeds",
            "7..9",
            "--out",
            "sw",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = skein(&["plot", "sw"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let png = tmp.path().join("sw/plots/sweep.png");
    let (w, h, inked, colours) = png_stats(&png);
    assert_eq!((w, h), skein_cli::sweepplot::SWEEP_FIGURE);
    assert!(inked > 0.02 && colours > 3, "a blank figure: {inked} inked, {colours} colours");
    let svg = fs::read_to_string(tmp.path().join("sw/plots/sweep.svg")).unwrap();
    for label in ["sweep over gains.a", "final AA position error", "min pair distance over the run"] {
        assert!(svg.contains(label), "no {label:?} in the SVG");
    }
    // Six runs, three values: six dots per panel.
    assert!(svg.matches("<circle").count() >= 24, "{} dots", svg.matches("<circle").count());
}
