//! `skein view DIR --gif FILE`: the animation as an animated GIF, decoded
//! back with the `gif` crate: the frame count is `round(fps · duration)`,
//! each frame the requested size and delay, the picture moves; bad options
//! and an existing file are refused with exit 2 and the file left alone.

use std::fs;
use std::path::Path;

use crate::pictures::{OBSTACLE, THREE_D, skein};

/// Frames of the GIF at `path`: (width, height, [(delay, RGBA pixels)]).
fn decode(path: &Path) -> (u16, u16, Vec<(u16, Vec<u8>)>) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(fs::File::open(path).unwrap()).unwrap();
    let (w, h) = (decoder.width(), decoder.height());
    let mut frames = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert_eq!((frame.left, frame.top, frame.width, frame.height), (0, 0, w, h), "a full frame");
        frames.push((frame.delay, frame.buffer.to_vec()));
    }
    (w, h, frames)
}

fn run(dir: &Path, name: &str, toml: &str) {
    fs::write(dir.join(format!("{name}.toml")), toml).unwrap();
    let o = skein(&["run", &format!("{name}.toml"), "--out", name, "--quiet"], dir);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn gif_export_writes_the_expected_frames_in_2d_and_3d() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, toml) in [("obstacle-pass", OBSTACLE), ("climb-3d", THREE_D)] {
        run(tmp.path(), name, toml);
        let file = format!("{name}.gif");
        let o =
            skein(&["view", name, "--gif", &file, "--fps", "10", "--duration", "1.5", "--size", "320x240"], tmp.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("15 frames, 320x240"),
            "{}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(!tmp.path().join(name).join("view.html").exists(), "--gif writes the video only");
        let (w, h, frames) = decode(&tmp.path().join(&file));
        assert_eq!((w, h), (320, 240), "{name}");
        // 10 fps × 1.5 s, each frame 1/10 s.
        assert_eq!(frames.len(), 15, "{name}");
        assert!(frames.iter().all(|(delay, _)| *delay == 10), "{name}");
        let (first, last) = (&frames[0].1, &frames[14].1);
        let inked = |px: &[u8]| px.chunks(4).filter(|p| p[..3] != [255, 255, 255]).count();
        assert!(inked(first) > 500 && inked(last) > 500, "{name}: blank frames");
        let differ = first.chunks(4).zip(last.chunks(4)).filter(|(a, b)| a != b).count();
        assert!(differ > 200, "{name}: the video does not move ({differ} pixels differ)");
        // The AAs' red (#d62728) is in the picture, up to the palette's rounding.
        assert!(last.chunks(4).any(|p| p[0] > 180 && p[1] < 80 && p[2] < 80), "{name}: no AA red");
    }
    // Defaults: 20 fps over the run's 6 s (under 10 s), 800×600.
    let o = skein(&["view", "climb-3d", "--gif", "d.gif"], tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, h, frames) = decode(&tmp.path().join("d.gif"));
    assert_eq!((w, h, frames.len(), frames[0].0), (800, 600, 120, 5));
}

#[test]
fn gif_export_refuses_bad_options_and_keeps_an_existing_file() {
    let tmp = tempfile::tempdir().unwrap();
    run(tmp.path(), "climb-3d", THREE_D);
    fs::write(tmp.path().join("mine.gif"), "not skein's").unwrap();
    for (args, expected) in [
        (&["--gif", "mine.gif"][..], "mine.gif: exists; pass --force to replace it"),
        (&["--gif", "v.gif", "--fps", "0"][..], "--fps 0: expected a frame rate from 1 to 50"),
        (&["--gif", "v.gif", "--size", "20x20"][..], "--size \"20x20\": expected WIDTHxHEIGHT"),
        (&["--gif", "v.gif", "--fps", "50", "--duration", "60"][..], "3000 frames: at most 1000"),
        (&["--gif", "v.gif", "--duration=-1"][..], "--duration -1: expected a video length in seconds > 0"),
    ] {
        let o = skein(&[&["view", "climb-3d"][..], args].concat(), tmp.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(expected), "{args:?}: {err}");
    }
    assert_eq!(fs::read_to_string(tmp.path().join("mine.gif")).unwrap(), "not skein's");
    assert!(!tmp.path().join("v.gif").exists());
    // No partial file is left beside it.
    let left: Vec<_> = fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.iter().all(|n| !n.to_string_lossy().contains("partial")), "{left:?}");
    // With --force it is replaced by a GIF.
    let o = skein(&["view", "climb-3d", "--gif", "mine.gif", "--force", "--fps", "5", "--duration", "1"], tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(decode(&tmp.path().join("mine.gif")).2.len(), 5);
}
