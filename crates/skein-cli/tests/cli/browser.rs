//! The viewer in a real browser: headless Chromium (Debian's `chromium`,
//! which `.ci/run` installs) loads `view.html` from disk, and the test
//! checks that the page reports no script error and no console message,
//! that play (`#play` in the URL fragment, which the page honours like a
//! press of its Play button) advances the time, and that two screenshots at
//! different times differ inside the scene canvas.
//!
//! Without Chromium the test prints a notice and passes, except under
//! `CI` (set by CI), where it fails.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::pictures::{THREE_D, skein};

fn chromium() -> Option<PathBuf> {
    for p in ["/usr/bin/chromium", "/usr/bin/chromium-browser"] {
        if Path::new(p).exists() {
            return Some(PathBuf::from(p));
        }
    }
    None
}

/// Runs headless Chromium on `url`; `extra` adds `--dump-dom` or
/// `--screenshot=…`. Returns stdout and stderr.
fn browse(chrome: &Path, url: &str, extra: &str, budget_ms: u32) -> (String, String) {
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
            "--hide-scrollbars",
            "--enable-logging=stderr",
            "--v=0",
            "--window-size=1400,900",
            &format!("--user-data-dir={}", profile.path().display()),
            &format!("--virtual-time-budget={budget_ms}"),
            extra,
            url,
        ])
        .output()
        .expect("chromium starts");
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// The value of `data-NAME` on `<body>` in a dumped DOM.
fn body_attr(dom: &str, name: &str) -> Option<String> {
    let body = &dom[dom.find("<body")?..];
    let body = &body[..body.find('>')?];
    let key = format!("data-{name}=\"");
    let at = body.find(&key)? + key.len();
    Some(body[at..at + body[at..].find('"')?].to_string())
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

/// Loads the page at `fragment` and returns the dumped DOM, after checking
/// it is ready with no error and no console message.
fn dom_of(chrome: &Path, html: &Path, fragment: &str, budget_ms: u32) -> String {
    let url = format!("file://{}#{fragment}", html.display());
    let (dom, log) = browse(chrome, &url, "--dump-dom", budget_ms);
    assert_eq!(body_attr(&dom, "ready").as_deref(), Some("1"), "page not ready at #{fragment}; log:\n{log}");
    assert_eq!(body_attr(&dom, "error"), None, "script error at #{fragment}");
    assert!(console_lines(&log).is_empty(), "console output at #{fragment}:\n{}", console_lines(&log).join("\n"));
    dom
}

#[test]
fn viewer_loads_plays_and_moves_in_chromium() {
    let Some(chrome) = chromium() else {
        if std::env::var_os("CI").is_some() {
            panic!("chromium is missing: .ci/run installs it (apt-get install -y chromium)");
        }
        eprintln!("SKIPPED viewer_loads_plays_and_moves_in_chromium: no /usr/bin/chromium (apt-get install chromium)");
        return;
    };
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
        assert_eq!(body_attr(&dom, "playing").as_deref(), Some("1"), "still playing");
        t = body_attr(&dom, "t").unwrap().parse().unwrap();
        if t > 0.1 {
            break;
        }
    }
    assert!(t > 0.1, "play did not advance the time: t = {t}");

    // Two screenshots, before and while playing: the scene differs.
    let rect: Vec<u32> = body_attr(&dom, "scene").unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    let (a, b) = (tmp.path().join("a.png"), tmp.path().join("b.png"));
    let url = |f: &str| format!("file://{}#{f}", html.display());
    browse(&chrome, &url("t=0"), &format!("--screenshot={}", a.display()), 2000);
    // The second screenshot while playing, with a larger budget if nothing moved yet.
    let shot = |fragment: &str, budget: u32| {
        browse(&chrome, &url(fragment), &format!("--screenshot={}", b.display()), budget);
        load(&b)
    };
    let mut later = shot("play&speed=20", 4000);
    if load(&a).2 == later.2 {
        later = shot("play&speed=20", 25_000);
    }
    let ((wa, ha, pa), (wb, hb, pb)) = (load(&a), later);
    assert_eq!((wa, ha), (wb, hb));
    assert_eq!((wa, ha), (1400, 900));
    // Inside the scene canvas, above its bottom line (the printed time).
    let (x0, y0, w, h) = (rect[0], rect[1], rect[2], rect[3].saturating_sub(30));
    let mut differ = 0;
    let mut inked = 0;
    for y in y0..(y0 + h).min(ha) {
        for x in x0..(x0 + w).min(wa) {
            let k = 3 * (y * wa + x) as usize;
            if pa[k..k + 3] != pb[k..k + 3] {
                differ += 1;
            }
            if pb[k..k + 3] != [255, 255, 255] {
                inked += 1;
            }
        }
    }
    assert!(inked > 200, "the scene is blank: {inked} inked pixels");
    assert!(differ > 200, "the scene did not move: {differ} pixels differ");
}

#[test]
fn three_d_viewer_loads_without_errors() {
    let Some(chrome) = chromium() else {
        if std::env::var_os("CI").is_some() {
            panic!("chromium is missing: .ci/run installs it (apt-get install -y chromium)");
        }
        eprintln!("SKIPPED three_d_viewer_loads_without_errors: no /usr/bin/chromium");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("c.toml"), THREE_D).unwrap();
    let o = skein(&["run", "c.toml", "--out", "c", "--quiet", "--view"], tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dom = dom_of(&chrome, &tmp.path().join("c/view.html"), "t=3", 2000);
    assert_eq!(body_attr(&dom, "t").as_deref(), Some("3.0000"));
}
