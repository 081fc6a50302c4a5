//! # Viewer benchmark: 10,000 agents
//!
//! Writes a synthetic output folder (10,000 agents in 100 alliances, each
//! agent on its own circle, `t = 0…20 s` every 0.1 s, proximity topology),
//! then prints the time `skein view` takes and the size of `view.html`,
//! the time `skein plot` takes, and, when `/usr/bin/chromium` exists, the
//! page's mean wall time per rendered frame in headless Chromium (software
//! rendering; the page's `#bench=50` renders 50 frames spread over the run
//! on load and reports `data-bench-ms`).
//!
//! ```sh
//! cargo bench -p skein-cli --bench viewer
//! ```

use std::fmt::Write as _;
use std::fs;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

const N: usize = 10_000;
const ALLIANCES: usize = 100;
const SAMPLES: usize = 201;
const DT: f64 = 0.1;

fn scenario() -> String {
    let mut s = String::from(
        "name = \"synthetic-10k\"\ndim = 2\nseed = 0\n[sim]\nt_end = 20.0\noutput_dt = 0.1\n\
         [leader]\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.0]\n\
         [topology]\nmode = \"proximity\"\nr_s = 2.0\nr_nb = 1.5\nr_a = 0.5\ndwell = 0.1\n\
         [swarm]\ncount = 10000\nposition_box = [[-100.0, -100.0], [100.0, 100.0]]\n",
    );
    let per = N / ALLIANCES;
    for a in 0..ALLIANCES {
        let members: Vec<String> = (a * per + 1..=(a + 1) * per).map(|i| i.to_string()).collect();
        let _ = write!(s, "[[alliances]]\naa = {}\nmembers = [{}]\n", a * per + 1, members.join(", "));
    }
    s
}

/// Agent `i`'s position at `t`: a circle of radius 2 around a grid point.
fn agent(i: usize, t: f64) -> (f64, f64, f64, f64) {
    let (cx, cy) = ((i % 100) as f64 * 2.0 - 100.0 + t, (i / 100) as f64 * 2.0 - 100.0);
    let (w, phase) = (0.5 + (i % 7) as f64 * 0.1, i as f64 * 0.37);
    let a = w * t + phase;
    (cx + 2.0 * a.cos(), cy + 2.0 * a.sin(), 1.0 - 2.0 * w * a.sin(), 2.0 * w * a.cos())
}

fn write_folder(dir: &Path) {
    fs::create_dir_all(dir).unwrap();
    fs::write(dir.join("scenario.toml"), scenario()).unwrap();
    let mut traj = String::from("t,id,role,x,y,vx,vy\n");
    let mut metrics = String::from("t,J,V_a,V_l,H,max_velocity_error,aa_position_error,min_pair_distance\n");
    for k in 0..SAMPLES {
        let t = k as f64 * DT;
        let _ = writeln!(traj, "{t},0,leader,{t},0,1,0");
        for i in 0..N {
            let (x, y, vx, vy) = agent(i, t);
            let role = if i % (N / ALLIANCES) == 0 { "aa" } else { "follower" };
            let _ = writeln!(traj, "{t},{},{role},{x},{y},{vx},{vy}", i + 1);
        }
        let e = (-t / 5.0).exp();
        let _ = writeln!(metrics, "{t},{},{},{},{},{},{},0.5", 100.0 * e, -10.0, 50.0 * e, 60.0 * e, e, 2.0 * e);
    }
    fs::write(dir.join("trajectory.csv"), traj).unwrap();
    fs::write(dir.join("metrics.csv"), metrics).unwrap();
    fs::write(dir.join("summary.json"), "{\"collisions\": []}\n").unwrap();
}

fn main() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("synthetic-10k");
    write_folder(&dir);
    let start = Instant::now();
    let html = skein_cli::view::view(&dir).unwrap();
    let view_s = start.elapsed().as_secs_f64();
    let size = fs::metadata(&html).unwrap().len();
    println!("skein view, {N} agents × {SAMPLES} samples: {view_s:.2} s, view.html {:.1} MB", size as f64 / 1e6);
    let start = Instant::now();
    skein_cli::plot::plot(&dir).unwrap();
    println!("skein plot, same run: {:.2} s (12 files)", start.elapsed().as_secs_f64());

    let chrome = Path::new("/usr/bin/chromium");
    if !chrome.exists() {
        println!("no /usr/bin/chromium: render time not measured");
        return;
    }
    let profile = tempfile::tempdir().unwrap();
    let o = Command::new(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1400,900",
            &format!("--user-data-dir={}", profile.path().display()),
            "--dump-dom",
            &format!("file://{}#bench=50", html.display()),
        ])
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&o.stdout);
    let attr = |name: &str| {
        let key = format!("data-{name}=\"");
        dom.find(&key).map(|at| {
            let rest = &dom[at + key.len()..];
            rest[..rest.find('"').unwrap_or(0)].to_string()
        })
    };
    println!(
        "headless chromium (software rendering, 1400×900): {} ms per frame (mean of 50 frames over the run), script error {:?}",
        attr("bench-ms").unwrap_or_else(|| "?".into()),
        attr("error")
    );
}
