//! # `skein view`: an animated viewer in one HTML file
//!
//! Writes `OUTDIR/view.html`: a self-contained page (no network; the data
//! and the code inline) that plays the run on a `<canvas>`: play/pause, a
//! time scrubber, speed, trails, communication edges, AAs and the virtual
//! leader highlighted, obstacles with their critical (solid) and detection
//! (dashed) rings, events on a timeline under the scrubber, and the
//! current metrics beside the scene with a plot of the errors. A 3-D run
//! is shown in 3-D (WebGL through three.js, embedded in the page: orbit,
//! zoom and pan with the mouse) or, at a toggle, as its three projections
//! x–y, x–z, y–z; without WebGL the page falls back to the projections.
//!
//! Data travels as base64 little-endian typed arrays (`Float32Array` for
//! positions and metrics, `Uint32Array` for edges). To keep the file small
//! and playback smooth for 10,000 agents the run is decimated in time to at
//! most [`VIEW_FLOATS`] position numbers (`frames · (N+1) · D`) and at most
//! [`VIEW_FRAMES`] frames; the page interpolates linearly between frames.
//!
//! Edges: the fixed list, or for a proximity run the graph re-sampled on
//! the frame's positions (`|x_i − x_j| < r_nb`, inside the alliance when
//! `within_alliance`) at up to [`EDGE_KEYFRAMES`] keyframes, bounded by
//! [`EDGE_PAIR_CHECKS`] pair checks (the O(N²) sampling) in all.
//!
//! Headings: a run flown by quadrotors (docs/vehicles.md) carries each
//! vehicle's yaw from `vehicles.csv` ([`headings`]), drawn as a tick along
//! its body x axis in the x–y view.
//!
//! Events: `collision` entries of `summary.json` are marked on the
//! timeline; the `events` list of the embedded data (`{t, kind, label}`) is
//! the hook for failures and take-overs. A run that failed or was
//! interrupted gets a `failure` event at its last sample.
//!
//! What the data leave out is said in `notes` (sentences, from
//! [`RunData::notes`]): a trajectory of some agents only (`n` is then the
//! number of agents in the trajectory, `agents` that of the run), an
//! incomplete last block, positions that are not finite. Those are embedded
//! as NaN, which the page skips when it fits and draws the scene. A folder
//! without a trajectory, or a sweep folder, is refused with what to do.
//!
//! The URL fragment sets the initial state: `view.html#t=12.5&speed=5&play`
//! (also `trails=0`, `edges=0`, `follow=1`, `view=proj` for the projections
//! of a 3-D run). The page mirrors its state on `<body data-t=… data-frame=…
//! data-playing=… data-mode=… data-camera=… data-layout=…>` and any script
//! error on `data-error`, which is what the browser tests read; the test
//! hooks `drag=DX,DY`, `pan=DX,DY` and `wheel=DY` move the 3-D camera with
//! the mouse events a person would make.
//!
//! three.js ([`THREE_CORE`], [`THREE_MODULE`], [`ORBIT_CONTROLS`]) travels
//! as the text of `<script type="text/plain">` elements; the page loads it as
//! modules from blob URLs (`vendor/README.md` says which version, from where).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::json;

use crate::plot::check_stop;
use crate::rundata::RunData;
use crate::scenario::TopologyModeKey;

/// Most position numbers embedded (`frames · (N+1) · D`): 32 MB of `f32`.
pub const VIEW_FLOATS: usize = 8_000_000;

/// Most frames embedded.
pub const VIEW_FRAMES: usize = 2000;

/// Most edge keyframes of a proximity run.
pub const EDGE_KEYFRAMES: usize = 500;

/// Most pair checks spent on re-sampling proximity edges.
pub const EDGE_PAIR_CHECKS: usize = 200_000_000;

const TEMPLATE: &str = include_str!("view.html");

/// three.js's core, `build/three.core.min.js` of the npm package `three` 0.185.1.
pub const THREE_CORE: &str = include_str!("vendor/three.core.min.js");

/// three.js's WebGL renderer and the rest of the module, `build/three.module.min.js`;
/// imports [`THREE_CORE`] as `"./three.core.min.js"`.
pub const THREE_MODULE: &str = include_str!("vendor/three.module.min.js");

/// three.js's `examples/jsm/controls/OrbitControls.js`; imports `'three'`.
pub const ORBIT_CONTROLS: &str = include_str!("vendor/OrbitControls.js");

/// The vendored scripts with the element id the page reads each from.
const THREE_SCRIPTS: [(&str, &str); 3] =
    [("three-core", THREE_CORE), ("three-module", THREE_MODULE), ("three-orbit", ORBIT_CONTROLS)];

/// Standard base64 (RFC 4648, with `=` padding) of `bytes`.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        let digits = c.len() + 1;
        for k in 0..4 {
            s.push(if k < digits { A[(n >> (18 - 6 * k) & 63) as usize] as char } else { '=' });
        }
    }
    s
}

fn f32_b64(v: impl IntoIterator<Item = f32>) -> String {
    let bytes: Vec<u8> = v.into_iter().flat_map(f32::to_le_bytes).collect();
    base64(&bytes)
}

fn u32_b64(v: impl IntoIterator<Item = u32>) -> String {
    let bytes: Vec<u8> = v.into_iter().flat_map(u32::to_le_bytes).collect();
    base64(&bytes)
}

/// Frames to keep for `n` agents in dimension `dim`.
pub fn frame_budget(n: usize, dim: usize) -> usize {
    (VIEW_FLOATS / ((n + 1) * dim)).clamp(2, VIEW_FRAMES)
}

/// Writes `dir/view.html` for the run in `dir`; returns its path.
pub fn view(dir: &Path) -> Result<PathBuf> {
    let probe = RunData::read_scenario(dir)?;
    if !probe.output.trajectory {
        anyhow::bail!(
            "{}: no trajectory ([output] trajectory = false): the viewer plays positions; \
             `skein plot {}` draws the metrics",
            dir.display(),
            dir.display()
        );
    }
    let d = RunData::read(dir, frame_budget(RunData::traced_agents(&probe), probe.dim))?;
    let data = embedded_data(&d)?;
    // `</` inside the JSON would end the <script> element.
    let json = serde_json::to_string(&data)?.replace("</", "<\\/");
    let title = html_escape(&format!("skein — {}", d.scenario.name));
    let three = if d.dim == 3 { three_scripts() } else { String::new() };
    let html = fill(TEMPLATE, &[("TITLE", &title), ("DATA", &json), ("THREE", &three)]);
    let path = dir.join("view.html");
    std::fs::write(&path, html).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// `template` with each `{{KEY}}` replaced by its value in `values`, in one
/// pass over the template (a value is never searched for placeholders).
fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(template.len() + values.iter().map(|(_, v)| v.len()).sum::<usize>());
    let mut rest = template;
    while let Some(at) = rest.find("{{") {
        let key = rest[at + 2..].find("}}").map(|end| &rest[at + 2..at + 2 + end]);
        match key.and_then(|k| values.iter().find(|(name, _)| *name == k)) {
            Some((k, v)) => {
                out.push_str(&rest[..at]);
                out.push_str(v);
                rest = &rest[at + k.len() + 4..];
            }
            None => {
                out.push_str(&rest[..at + 2]);
                rest = &rest[at + 2..];
            }
        }
    }
    out.push_str(rest);
    out
}

/// The vendored three.js as `<script type="text/plain">` elements. Their text
/// ends the element only at `</script`, which none contains (a unit test).
fn three_scripts() -> String {
    THREE_SCRIPTS.iter().map(|(id, src)| format!("<script type=\"text/plain\" id=\"{id}\">{src}</script>\n")).collect()
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The edge keyframes `[(frame, edges)]` among the traced agents, ids
/// 0-based (0 = agent 1).
pub(crate) fn edge_keyframes(d: &RunData) -> Result<Vec<(usize, Vec<u32>)>> {
    let flat = |e: &[[usize; 2]]| e.iter().flat_map(|&[i, j]| [i as u32 - 1, j as u32 - 1]).collect::<Vec<u32>>();
    if d.proximity.is_none() {
        return Ok(vec![(0, flat(&d.fixed_edges()))]);
    }
    // All pairs is the bound: positions that are not finite defeat the cell grid.
    let pairs = (d.traced * d.traced.saturating_sub(1) / 2).max(1);
    let keyframes = (EDGE_PAIR_CHECKS / pairs).clamp(1, EDGE_KEYFRAMES.min(d.frames()));
    let step = d.frames().div_ceil(keyframes);
    let stop_before = crate::run::stop_requested();
    let mut out = Vec::new();
    for f in (0..d.frames()).step_by(step) {
        check_stop(stop_before)?;
        out.push((f, flat(&d.proximity_edges(f))));
    }
    Ok(out)
}

fn embedded_data(d: &RunData) -> Result<serde_json::Value> {
    let s = &d.scenario;
    let alliance = d.alliance.clone();
    let aa: Vec<u32> = (1..=d.traced).map(|i| d.is_aa(i) as u32).collect();
    let edges: Vec<serde_json::Value> =
        edge_keyframes(d)?.into_iter().map(|(f, e)| json!({ "frame": f, "pairs": u32_b64(e) })).collect();
    let obstacles: Vec<serde_json::Value> = s
        .obstacles
        .iter()
        .map(|o| {
            let mut v = json!({ "detect": o.detect, "critical": o.critical });
            if o.is_wall(s.dim) {
                for (key, value) in [("from", &o.from), ("to", &o.to), ("point", &o.point), ("normal", &o.normal)] {
                    if let Some(x) = value {
                        v[key] = json!(x);
                    }
                }
            } else {
                v["center"] = json!(o.center);
                v["radius"] = json!(o.radius.unwrap_or(0.0));
            }
            v
        })
        .collect();
    // One metrics value per frame: the row at the frame's time (the same
    // row where metrics and trajectory have as many samples).
    let rows: Vec<Option<usize>> = d.t.iter().map(|&t| d.metric_row_at(t)).collect();
    let mut metrics = serde_json::Map::new();
    for (name, col) in d.metric_names.iter().zip(&d.metrics).filter(|(name, _)| *name != "t") {
        let at = rows.iter().map(|r| r.map_or(f32::NAN, |k| col[k] as f32));
        metrics.insert(name.clone(), json!(f32_b64(at)));
    }
    let mut events = Vec::new();
    if let Some(list) = d.summary.get("collisions").and_then(|c| c.as_array()) {
        for c in list {
            let mut label = String::new();
            let _ = write!(label, "collision: agents {} and {} at distance {}", c["i"], c["j"], c["distance"]);
            events.push(json!({ "t": c["t"], "kind": "collision", "label": label }));
        }
    }
    if let Some(list) = d.summary.get("obstacle_collisions").and_then(|c| c.as_array()) {
        for c in list {
            let mut label = String::new();
            let _ = write!(label, "obstacle collision: agent {} at obstacles[{}]", c["agent"], c["obstacle"]);
            events.push(json!({ "t": c["t"], "kind": "collision", "label": label }));
        }
    }
    if let Some(status) = d.summary.get("status").and_then(|v| v.as_str())
        && status != "ok"
    {
        let reason = d.summary.get("reason").and_then(|v| v.as_str()).unwrap_or(status);
        events.push(json!({ "t": d.t.last(), "kind": "failure", "label": format!("{status}: {reason}") }));
    }
    // Infinite coordinates would stretch the page's bounds to infinity; NaN is skipped there.
    let pos = d.pos.iter().map(|&v| if v.is_finite() { v } else { f32::NAN });
    let yaw = headings(d)?.map(f32_b64);
    Ok(json!({
        "name": s.name,
        "dim": d.dim,
        "n": d.traced,
        "agents": d.n,
        "notes": d.notes,
        "frames": d.frames(),
        "stride": d.stride,
        "output_dt": s.sim.output_dt,
        "t": f32_b64(d.t.iter().map(|&t| t as f32)),
        "pos": f32_b64(pos),
        "aa": u32_b64(aa),
        "alliance": u32_b64(alliance),
        "edges": edges,
        "proximity": s.topology.mode == TopologyModeKey::Proximity,
        "obstacles": obstacles,
        "d_safe": s.potential.d_safe,
        "metrics": metrics,
        "events": events,
        "summary": d.summary,
        "yaw": yaw,
    }))
}

/// Each vehicle's yaw (rad) at each kept frame, `frames · n` numbers
/// frame-major (NaN where a row is missing), from `vehicles.csv` of a run
/// flown by quadrotors; `None` without it (point masses, or only
/// `vehicles.parquet`: the page then draws no headings).
pub fn headings(d: &RunData) -> Result<Option<Vec<f32>>> {
    let path = d.dir.join("vehicles.csv");
    let Ok(text) = std::fs::read_to_string(&path) else { return Ok(None) };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .with_context(|| format!("{}: expected a column {name:?}", path.display()))
    };
    let (kt, kid, kyaw) = (col("t")?, col("id")?, col("yaw_deg")?);
    // The kept frames by their time as written (the trajectory and vehicles.csv print the same f64).
    let frame_of: std::collections::HashMap<u64, usize> =
        d.t.iter().enumerate().map(|(f, t)| (t.to_bits(), f)).collect();
    let n = d.traced;
    let mut out = vec![f32::NAN; d.frames() * n];
    for (k, line) in lines.enumerate() {
        let v: Vec<&str> = line.split(',').collect();
        let field = |c: usize| v.get(c).copied().unwrap_or("");
        let bad = |c: usize| {
            format!("{}: line {}: {}: expected a number, found {:?}", path.display(), k + 2, header[c], field(c))
        };
        let t: f64 = field(kt).parse().with_context(|| bad(kt))?;
        let Some(&f) = frame_of.get(&t.to_bits()) else { continue };
        let id: usize = field(kid).parse().with_context(|| bad(kid))?;
        let yaw: f64 = field(kyaw).parse().with_context(|| bad(kyaw))?;
        if (1..=n).contains(&id) {
            out[f * n + id - 1] = yaw.to_radians() as f32;
        }
    }
    Ok(Some(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        // RFC 4648 §10.
        for (plain, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), enc);
        }
        // 1.0f32 is 0x3f800000, little-endian 00 00 80 3f.
        assert_eq!(f32_b64([1.0]), "AACAPw==");
    }

    #[test]
    fn collisions_of_the_summary_become_timeline_events() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("r");
        let mut s = crate::scenario::Scenario::parse(crate::presets::find("paper-fig4").unwrap().toml, "t").unwrap();
        s.sim.t_end = 1.0;
        crate::run::run(&s, &crate::run::RunOptions { out: out.clone(), force: false, quiet: true }).unwrap();
        // The capped barrier keeps paper-fig4 collision-free: add one by hand.
        let path = out.join("summary.json");
        let mut summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        summary["collisions"] = json!([{ "t": 0.5, "i": 2, "j": 4, "distance": 0.01 }]);
        std::fs::write(&path, summary.to_string()).unwrap();
        let html = std::fs::read_to_string(view(&out).unwrap()).unwrap();
        assert!(html.contains(
            r#""events":[{"kind":"collision","label":"collision: agents 2 and 4 at distance 0.01","t":0.5}]"#
        ));
    }

    #[test]
    fn vendored_three_js_embeds_as_text_and_keeps_the_specifiers_the_page_rewrites() {
        for (id, src) in THREE_SCRIPTS {
            let lower = src.to_ascii_lowercase();
            assert!(
                !lower.contains("</script") && !lower.contains("<!--"),
                "{id} would end its <script> element early"
            );
        }
        // The page rewrites exactly these to blob URLs (see view.html, loadThree).
        assert_eq!(THREE_MODULE.matches(r#""./three.core.min.js""#).count(), 2);
        assert!(ORBIT_CONTROLS.contains("from 'three';"));
        assert!(THREE_CORE.contains(r#"const t="185""#), "three.js r185, as vendor/README.md says");
    }

    #[test]
    fn fill_replaces_known_placeholders_once_and_keeps_others() {
        let out = fill("a{{X}}b{{Y}}c{{Z}}{{", &[("X", "{{Y}}"), ("Y", "2")]);
        assert_eq!(out, "a{{Y}}b2c{{Z}}{{");
    }

    #[test]
    fn only_a_three_d_run_carries_three_js() {
        let tmp = tempfile::tempdir().unwrap();
        for (preset, dim) in [("paper-fig4", 2), ("hierarchy-3d", 3)] {
            let out = tmp.path().join(preset);
            let mut s = crate::scenario::Scenario::parse(crate::presets::find(preset).unwrap().toml, "t").unwrap();
            s.sim.t_end = 0.5;
            crate::run::run(&s, &crate::run::RunOptions { out: out.clone(), force: false, quiet: true }).unwrap();
            let html = std::fs::read_to_string(view(&out).unwrap()).unwrap();
            assert_eq!(html.contains(r#"<script type="text/plain" id="three-core">"#), dim == 3, "{preset}");
            assert_eq!(html.contains(ORBIT_CONTROLS), dim == 3, "{preset}");
            for key in ["{{TITLE}}", "{{DATA}}", "{{THREE}}"] {
                assert!(!html.contains(key), "{preset}: {key} is left");
            }
        }
    }

    #[test]
    fn frame_budget_bounds_the_embedded_numbers() {
        assert_eq!(frame_budget(4, 2), VIEW_FRAMES);
        // 10,000 agents in 2-D: 8e6 / (10001 · 2) = 399 frames.
        assert_eq!(frame_budget(10_000, 2), 399);
        assert_eq!(frame_budget(10_000_000, 3), 2);
    }
}
