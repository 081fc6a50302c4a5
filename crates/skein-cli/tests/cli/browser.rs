//! The viewer in a real browser: headless Chromium (Debian's `chromium`,
//! which `.ci/run` installs) loads `view.html` from disk, and the tests
//! check that the page reports no script error and no console message;
//! that play (`#play` in the URL fragment, which the page honours like a
//! press of its Play button) advances the time and two screenshots at
//! different times differ inside the scene canvas; that a 3-D run is drawn
//! in 3-D (WebGL through SwiftShader, Chromium's software GPU), its camera
//! orbits, zooms and pans under the mouse events the page's test hooks
//! dispatch, and its picture changes with time; and that at 1280×800 the
//! page does not scroll sideways and its legend is in view.
//!
//! `SKEIN_KEEP_SCREENSHOTS=DIR` keeps the 3-D screenshot as `DIR/view3d.png`.
//!
//! Without Chromium a test cannot pass: under `CI` (set by CI) it fails; on
//! a developer's machine it returns early and says so with a `SKIPPED` line
//! written straight to the process's stderr, past the test harness's output
//! capture, so that the line shows in `cargo test`'s output beside the
//! `ok` it cannot avoid (stable Rust has no runtime skip: libtest counts a
//! returning test as passed, `#[ignore]` is decided at compile time).

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::pictures::skein;

/// Chromium, or `None` after saying that `test` is skipped; panics under `CI`.
fn chromium_or_skip(test: &str) -> Option<PathBuf> {
    for p in ["/usr/bin/chromium", "/usr/bin/chromium-browser"] {
        if Path::new(p).exists() {
            return Some(PathBuf::from(p));
        }
    }
    if std::env::var_os("CI").is_some() {
        panic!("{test}: chromium is missing: .ci/run installs it (apt-get install -y chromium)");
    }
    // `eprintln!` would be captured and shown only on failure: write to the file itself.
    let _ = writeln!(
        std::io::stderr().lock(),
        "\nSKIPPED {test}: no /usr/bin/chromium (apt-get install -y chromium); this test checked nothing\n"
    );
    None
}

/// Runs headless Chromium on `url` in a `window` (width, height) viewport;
/// `extra` adds `--dump-dom` or `--screenshot=…`. Returns stdout and stderr.
fn browse(chrome: &Path, url: &str, extra: &str, budget_ms: u32, window: (u32, u32)) -> (String, String) {
    let profile = tempfile::tempdir().unwrap();
    let o = Command::new(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            // WebGL on the CPU: SwiftShader through ANGLE, in the GPU process
            // (with --disable-gpu the compositor reads the canvas back and
            // logs a "GPU stall due to ReadPixels" console message).
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--enable-logging=stderr",
            "--v=0",
            &format!("--window-size={},{}", window.0, window.1),
            &format!("--user-data-dir={}", profile.path().display()),
            &format!("--virtual-time-budget={budget_ms}"),
            extra,
            url,
        ])
        .output()
        .expect("chromium starts");
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

const WINDOW: (u32, u32) = (1400, 900);

/// The value of `data-NAME` on `<body>` in a dumped DOM.
fn body_attr(dom: &str, name: &str) -> Option<String> {
    let body = &dom[dom.find("<body")?..];
    let body = &body[..body.find('>')?];
    let key = format!("data-{name}=\"");
    let at = body.find(&key)? + key.len();
    Some(body[at..at + body[at..].find('"')?].to_string())
}

/// `data-NAME` as a list of numbers.
fn body_numbers(dom: &str, name: &str) -> Vec<f64> {
    let v = body_attr(dom, name).unwrap_or_else(|| panic!("no data-{name}"));
    v.split(',').map(|x| x.parse().unwrap_or_else(|_| panic!("data-{name}={v}"))).collect()
}

/// Console messages and script errors in Chromium's log.
fn console_lines(log: &str) -> Vec<&str> {
    log.lines().filter(|l| l.contains(":CONSOLE") || l.contains("Uncaught")).collect()
}

fn load(path: &Path) -> (u32, u32, Vec<u8>) {
    let mut reader = png::Decoder::new(fs::File::open(path).unwrap()).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let rgb = buf[..info.buffer_size()].chunks(channels).flat_map(|p| p[..3].to_vec()).collect();
    (info.width, info.height, rgb)
}

/// Loads the page at `fragment` in `window` and returns the dumped DOM,
/// after checking it is ready with no error and no console message.
fn dom_in(chrome: &Path, html: &Path, fragment: &str, budget_ms: u32, window: (u32, u32)) -> String {
    let url = format!("file://{}#{fragment}", html.display());
    let (dom, log) = browse(chrome, &url, "--dump-dom", budget_ms, window);
    assert_eq!(body_attr(&dom, "ready").as_deref(), Some("1"), "page not ready at #{fragment}; log:\n{log}");
    assert_eq!(body_attr(&dom, "error"), None, "script error at #{fragment}");
    assert!(console_lines(&log).is_empty(), "console output at #{fragment}:\n{}", console_lines(&log).join("\n"));
    dom
}

fn dom_of(chrome: &Path, html: &Path, fragment: &str, budget_ms: u32) -> String {
    dom_in(chrome, html, fragment, budget_ms, WINDOW)
}

/// Pixels inside `rect` (x, y, w, h) that differ between two screenshots,
/// and those of the second that are not white.
fn diff_in(a: &(u32, u32, Vec<u8>), b: &(u32, u32, Vec<u8>), rect: (u32, u32, u32, u32)) -> (usize, usize) {
    assert_eq!((a.0, a.1), (b.0, b.1));
    let (w, h) = (a.0, a.1);
    let (mut differ, mut inked) = (0, 0);
    for y in rect.1..(rect.1 + rect.3).min(h) {
        for x in rect.0..(rect.0 + rect.2).min(w) {
            let k = 3 * (y * w + x) as usize;
            differ += usize::from(a.2[k..k + 3] != b.2[k..k + 3]);
            inked += usize::from(b.2[k..k + 3] != [255, 255, 255]);
        }
    }
    (differ, inked)
}

#[test]
fn viewer_loads_plays_and_moves_in_chromium() {
    let Some(chrome) = chromium_or_skip("viewer_loads_plays_and_moves_in_chromium") else { return };
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--out", "fig4", "--quiet", "--view"], tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = tmp.path().join("fig4/view.html");

    // Paused at t = 0.
    let dom = dom_of(&chrome, &html, "t=0", 2000);
    assert_eq!(body_attr(&dom, "playing").as_deref(), Some("0"));
    assert_eq!(body_attr(&dom, "t").as_deref(), Some("0.0000"));
    // Play: time advances. On a loaded machine Chromium may run few frames
    // within a virtual-time budget, so the budget grows until it does.
    let mut t = 0.0;
    let mut dom = String::new();
    for budget in [4000, 10_000, 25_000] {
        dom = dom_of(&chrome, &html, "play&speed=20", budget);
        // A page not ready within the budget has no state yet: try a larger one.
        let playing = body_attr(&dom, "playing");
        t = body_attr(&dom, "t").and_then(|v| v.parse().ok()).unwrap_or(0.0);
        // Playing, or stopped at the end of the 50 s run after playing it through.
        let ended = playing.as_deref() == Some("0") && t >= 49.99;
        assert!(playing.is_none() || playing.as_deref() == Some("1") || ended, "stopped at t = {t}: {playing:?}");
        if t > 0.1 {
            break;
        }
    }
    assert!(t > 0.1, "play did not advance the time: t = {t}");

    // Two screenshots, before and while playing: the scene differs.
    let rect: Vec<u32> = body_attr(&dom, "scene").unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    let (a, b) = (tmp.path().join("a.png"), tmp.path().join("b.png"));
    let url = |f: &str| format!("file://{}#{f}", html.display());
    browse(&chrome, &url("t=0"), &format!("--screenshot={}", a.display()), 2000, WINDOW);
    // The second screenshot while playing, with a larger budget if nothing moved yet.
    let shot = |fragment: &str, budget: u32| {
        browse(&chrome, &url(fragment), &format!("--screenshot={}", b.display()), budget, WINDOW);
        load(&b)
    };
    let mut later = shot("play&speed=20", 4000);
    if load(&a).2 == later.2 {
        later = shot("play&speed=20", 25_000);
    }
    let first = load(&a);
    assert_eq!((first.0, first.1), WINDOW);
    // Inside the scene canvas, above its bottom line (the printed time).
    let (differ, inked) = diff_in(&first, &later, (rect[0], rect[1], rect[2], rect[3].saturating_sub(30)));
    assert!(inked > 200, "the scene is blank: {inked} inked pixels");
    assert!(differ > 200, "the scene did not move: {differ} pixels differ");
}

/// A 3-D climb past a sphere, above a floor (a plane wall).
const SCENE_3D: &str = r#"
name = "climb-3d-obstacles"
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
[[obstacles]]
kind = "sphere"
center = [9.0, 1.0, 4.0]
radius = 1.0
critical = 1.5
detect = 2.5
[[obstacles]]
kind = "wall"
point = [0.0, 0.0, -8.0]
normal = [0.0, 0.0, 1.0]
critical = 1.0
detect = 2.0
"#;

/// Writes and runs [`SCENE_3D`] with `--view` in `dir`; returns `view.html`.
fn three_d_page(dir: &Path) -> PathBuf {
    fs::write(dir.join("c.toml"), SCENE_3D).unwrap();
    let o = skein(&["run", "c.toml", "--out", "c", "--quiet", "--view"], dir);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir.join("c/view.html")
}

/// Camera position and orbit target from `data-camera`.
fn camera(dom: &str) -> ([f64; 3], [f64; 3]) {
    let v = body_numbers(dom, "camera");
    ([v[0], v[1], v[2]], [v[3], v[4], v[5]])
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

#[test]
fn three_d_viewer_renders_in_webgl_and_its_camera_orbits_zooms_and_pans() {
    let Some(chrome) = chromium_or_skip("three_d_viewer_renders_in_webgl_and_its_camera_orbits_zooms_and_pans") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let html = three_d_page(tmp.path());

    let dom = dom_of(&chrome, &html, "t=3", 4000);
    assert_eq!(body_attr(&dom, "mode").as_deref(), Some("3d"), "drawn in 3-D, not the projections");
    assert_eq!(body_attr(&dom, "t").as_deref(), Some("3.0000"));
    // Self-contained: every resource the page loaded is one of its own blob or data URLs.
    assert_eq!(body_attr(&dom, "external").as_deref(), Some("0"));
    let (eye, target) = camera(&dom);
    let offset = sub(eye, target);
    let dist = norm(offset);
    assert!(dist > 1.0, "camera at {eye:?}, target {target:?}");

    // Orbit (left drag): the eye moves on the sphere round the unmoved target.
    let (eye2, target2) = camera(&dom_of(&chrome, &html, "t=3&drag=200,-60", 4000));
    assert!(norm(sub(target2, target)) < 1e-3 * dist, "orbit moved the target: {target:?} → {target2:?}");
    assert!((norm(sub(eye2, target2)) - dist).abs() < 1e-3 * dist, "orbit changed the distance");
    assert!(norm(sub(eye2, eye)) > 0.2 * dist, "the drag did not orbit: {eye:?} → {eye2:?}");

    // Zoom (wheel up): closer along the same line of sight; OrbitControls
    // scales the distance by 0.95^(|deltaY| / 100), 0.95³ = 0.857 here.
    let (eye3, target3) = camera(&dom_of(&chrome, &html, "t=3&wheel=-300", 4000));
    assert!(norm(sub(target3, target)) < 1e-3 * dist);
    let ratio = norm(sub(eye3, target3)) / dist;
    assert!((ratio - 0.95f64.powi(3)).abs() < 2e-3, "zoom ratio {ratio}");
    let dir3 = sub(eye3, target3).map(|v| v / (ratio * dist));
    assert!(norm(sub(dir3, offset.map(|v| v / dist))) < 1e-3, "zoom turned the camera");

    // Pan (right drag): eye and target move together.
    let (eye4, target4) = camera(&dom_of(&chrome, &html, "t=3&pan=120,40", 4000));
    assert!(norm(sub(target4, target)) > 0.05 * dist, "the pan did not move the target");
    assert!(
        norm(sub(sub(eye4, target4), offset)) < 1e-3 * dist,
        "pan turned or moved the camera relative to its target"
    );

    // The picture changes with time: screenshots at t = 0 and t = 5, inside the 3-D canvas.
    let rect = body_numbers(&dom, "scene");
    let rect = (rect[0] as u32, rect[1] as u32, rect[2] as u32, rect[3] as u32);
    let shot = |fragment: &str, name: &str| {
        let png = tmp.path().join(name);
        browse(
            &chrome,
            &format!("file://{}#{fragment}", html.display()),
            &format!("--screenshot={}", png.display()),
            4000,
            WINDOW,
        );
        load(&png)
    };
    let (a, b) = (shot("t=0", "a.png"), shot("t=5", "b.png"));
    assert_eq!((a.0, a.1), WINDOW);
    let (differ, inked) = diff_in(&a, &b, rect);
    assert!(inked > 2000, "the 3-D scene is blank: {inked} inked pixels");
    assert!(differ > 200, "the 3-D scene did not change from t = 0 to t = 5: {differ} pixels differ");
    if let Some(keep) = std::env::var_os("SKEIN_KEEP_SCREENSHOTS") {
        fs::copy(tmp.path().join("b.png"), Path::new(&keep).join("view3d.png")).unwrap();
    }
}

#[test]
fn viewer_fits_1280_by_800_without_sideways_scroll() {
    let Some(chrome) = chromium_or_skip("viewer_fits_1280_by_800_without_sideways_scroll") else { return };
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["run", "--out", "fig4", "--quiet", "--view"], tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pages = [(three_d_page(tmp.path()), "3d"), (tmp.path().join("fig4/view.html"), "2d")];
    for (html, mode) in &pages {
        let dom = dom_in(&chrome, html, "t=3", 4000, (1280, 800));
        assert_eq!(body_attr(&dom, "mode").as_deref(), Some(*mode));
        let v = body_numbers(&dom, "layout");
        let (scroll_width, inner_w, inner_h, legend) = (v[0], v[1], v[2], &v[3..7]);
        // Headless Chromium keeps part of the window's height for itself.
        assert!(inner_w == 1280.0 && inner_h > 600.0, "{mode}: viewport {inner_w}×{inner_h}");
        assert!(scroll_width <= inner_w, "{mode}: the page scrolls sideways: {scroll_width} > {inner_w}");
        assert!(
            legend[0] >= 0.0
                && legend[1] >= 0.0
                && legend[2] <= inner_w
                && legend[3] <= inner_h
                && legend[3] > legend[1],
            "{mode}: legend at {legend:?} is not inside the 1280×800 viewport"
        );
        // The leader is drawn as a triangle, and so is its legend mark.
        assert!(dom.contains(r#"<polygon points="6,0 12,11 0,11""#), "{mode}: legend's leader mark");
    }
}

#[test]
fn a_quadrotor_run_shows_each_vehicles_heading() {
    let Some(chrome) = chromium_or_skip("a_quadrotor_run_shows_each_vehicles_heading") else { return };
    let tmp = tempfile::tempdir().unwrap();
    // paper-fig4 flown by x500s with yaw along the velocity (docs/vehicles.md).
    let scenario = format!(
        "{}\n[vehicle]\nmodel = \"quadrotor\"\npreset = \"x500\"\nyaw = \"velocity\"\n",
        skein_cli::presets::find("paper-fig4").unwrap().toml.replace("t_end = 50.0", "t_end = 5.0")
    );
    fs::write(tmp.path().join("q.toml"), scenario).unwrap();
    let o = skein(&["run", "q.toml", "--out", "q", "--quiet", "--view"], tmp.path());
    assert!(o.status.code() == Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let html = tmp.path().join("q/view.html");
    let page = fs::read_to_string(&html).unwrap();
    assert!(page.contains("\"yaw\":\""), "the page carries the vehicles' yaw");
    let dom = dom_of(&chrome, &html, "t=3", 4000);
    assert_eq!(body_attr(&dom, "headings").as_deref(), Some("1"), "headings drawn");
    // A point-mass run carries none and draws none.
    let o = skein(&["run", "--out", "fig4", "--quiet", "--view"], tmp.path());
    assert!(o.status.success());
    let html = tmp.path().join("fig4/view.html");
    assert!(fs::read_to_string(&html).unwrap().contains("\"yaw\":null"));
    let dom = dom_of(&chrome, &html, "t=3", 4000);
    assert_eq!(body_attr(&dom, "headings"), None);
}
