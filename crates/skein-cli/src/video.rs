//! # `skein view --gif`: the animation as a video file
//!
//! Renders a run's output folder to an animated GIF, with no browser: the
//! frames are drawn with `plotters`' bitmap backend (the figures' drawing
//! stack, text in the embedded DejaVu font) and encoded with the `gif` crate
//! (an exact palette when a frame has at most 256 colours, NeuQuant
//! otherwise). The picture is the viewer's: obstacles with their critical
//! (solid) and detection (dashed) rings, trails, communication edges,
//! followers coloured by alliance, AAs larger and red, the virtual leader a
//! black triangle, the time and a scale bar.
//!
//! Video frame `k` of `F` shows the run at `t_k = t_0 + (t_1 − t_0) · k / (F − 1)`,
//! positions interpolated linearly between output samples; `F = round(fps · duration)`.
//! A 3-D run is drawn in a fixed orthographic view from the azimuth −120°
//! and elevation 28° (the 3-D viewer's first camera), nearer agents on top.
//! As in the viewer, a swarm that travels far compared with its size is
//! followed (the view centred on it each frame).
//!
//! Work is bounded: at most [`MAX_FRAMES`] frames, [`MAX_SIDE`] pixels a
//! side and [`MAX_PIXELS`] pixels in all. The file is written beside its
//! final name and renamed into place when complete; an existing file is
//! replaced only with `--force`.

use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use plotters::prelude::*;

use crate::plot::{AA, FONT, PALETTE, register_fonts};
use crate::rundata::RunData;
use crate::view::{edge_keyframes, frame_budget};

/// Most frames of one video.
pub const MAX_FRAMES: usize = 1000;

/// Largest frame width or height in pixels.
pub const MAX_SIDE: u32 = 2000;

/// Most pixels drawn in all (`frames · width · height`): 500 million,
/// about a minute of drawing and encoding.
pub const MAX_PIXELS: u64 = 500_000_000;

/// Default video length cap in seconds: a run of up to 10 s plays in real
/// time, a longer one is sped up to 10 s.
pub const DEFAULT_MAX_SECONDS: f64 = 10.0;

const AA_EDGE: RGBColor = RGBColor(0x7a, 0x0d, 0x0e);
const ORANGE: RGBColor = RGBColor(0xe6, 0x78, 0x00);
const GREY: RGBColor = RGBColor(90, 90, 90);

/// Options of the video export, as flags of `skein view`.
#[derive(Debug, Clone, Args)]
pub struct VideoArgs {
    /// Render the animation to FILE, an animated GIF, instead of writing view.html.
    #[arg(long, value_name = "FILE")]
    pub gif: Option<PathBuf>,
    /// Video frames per second, 1 to 50 (a GIF holds each frame round(100 / fps) hundredths of a second).
    #[arg(long, default_value_t = 20, requires = "gif")]
    pub fps: u32,
    /// Video length in seconds (default: the run's length, at most 10 s).
    #[arg(long, requires = "gif")]
    pub duration: Option<f64>,
    /// Frame size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "800x600", requires = "gif")]
    pub size: String,
    /// Replace FILE if it exists.
    #[arg(long, requires = "gif")]
    pub force: bool,
}

/// What [`export`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Video {
    /// The file.
    pub path: PathBuf,
    /// Number of frames.
    pub frames: usize,
    /// Frame width and height in pixels.
    pub size: (u32, u32),
    /// How long each frame shows, in hundredths of a second.
    pub delay_cs: u16,
    /// The run's time span shown, `(t_0, t_1)` in seconds.
    pub span: (f64, f64),
}

impl std::fmt::Display for Video {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "video: {} ({} frames, {}x{}, {:.2} s a frame, t = {}…{} s)",
            self.path.display(),
            self.frames,
            self.size.0,
            self.size.1,
            f64::from(self.delay_cs) / 100.0,
            self.span.0,
            self.span.1
        )
    }
}

/// Parses `WIDTHxHEIGHT`, each side from 64 to [`MAX_SIDE`].
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let side = |v: &str| v.trim().parse::<u32>().ok().filter(|n| (64..=MAX_SIDE).contains(n));
    match s.split_once(['x', 'X']).map(|(w, h)| (side(w), side(h))) {
        Some((Some(w), Some(h))) => Ok((w, h)),
        _ => bail!("--size {s:?}: expected WIDTHxHEIGHT in pixels, each from 64 to {MAX_SIDE} (e.g. 800x600)"),
    }
}

/// The number of frames and the frame delay for `args` and a run lasting
/// `span` seconds, after checking every limit.
fn frame_plan(args: &VideoArgs, span: f64, size: (u32, u32)) -> Result<(usize, u16)> {
    if !(1..=50).contains(&args.fps) {
        bail!("--fps {}: expected a frame rate from 1 to 50 per second", args.fps);
    }
    let duration = args.duration.unwrap_or(span.clamp(0.0, DEFAULT_MAX_SECONDS));
    if !duration.is_finite() || duration <= 0.0 {
        bail!("--duration {duration}: expected a video length in seconds > 0");
    }
    let frames = (f64::from(args.fps) * duration).round().max(1.0);
    if frames > MAX_FRAMES as f64 {
        bail!(
            "--fps {} × --duration {duration} s = {frames} frames: at most {MAX_FRAMES} (lower the rate or the length)",
            args.fps
        );
    }
    let frames = frames as usize;
    let pixels = frames as u64 * u64::from(size.0) * u64::from(size.1);
    if pixels > MAX_PIXELS {
        bail!(
            "{frames} frames of {}x{} = {pixels} pixels: at most {MAX_PIXELS} (lower --size, --fps or --duration)",
            size.0,
            size.1
        );
    }
    Ok((frames, (100.0 / f64::from(args.fps)).round() as u16))
}

/// Renders the run in `dir` to the GIF `args.gif`.
pub fn export(dir: &Path, args: &VideoArgs) -> Result<Video> {
    let Some(path) = args.gif.clone() else { bail!("no --gif FILE given") };
    let size = parse_size(&args.size)?;
    if path.exists() && !args.force {
        bail!("{}: exists; pass --force to replace it", path.display());
    }
    let probe = RunData::read_scenario(dir)?;
    let d = RunData::read(dir, frame_budget(probe.agent_count(), probe.dim))?;
    let (t0, t1) = (d.t[0], d.t[d.frames() - 1]);
    let (frames, delay_cs) = frame_plan(args, t1 - t0, size)?;
    let scene = Scene::new(&d)?;

    register_fonts();
    let partial = path.with_file_name(format!(
        ".{}.partial-{}",
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        std::process::id()
    ));
    let written = (|| -> Result<()> {
        let file = File::create(&partial).with_context(|| format!("creating {}", partial.display()))?;
        let (w, h) = (size.0 as u16, size.1 as u16);
        let mut encoder = gif::Encoder::new(BufWriter::new(file), w, h, &[])?;
        encoder.set_repeat(gif::Repeat::Infinite)?;
        let mut rgb = vec![255u8; size.0 as usize * size.1 as usize * 3];
        for k in 0..frames {
            let t = if frames == 1 { t0 } else { t0 + (t1 - t0) * k as f64 / (frames - 1) as f64 };
            scene.draw(&mut rgb, size, t)?;
            let mut frame = gif::Frame::from_rgb_speed(w, h, &rgb, 10);
            frame.delay = delay_cs;
            encoder.write_frame(&frame)?;
        }
        encoder.into_inner()?.flush()?;
        Ok(())
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&partial);
        return Err(e.context(format!("writing {}", path.display())));
    }
    std::fs::rename(&partial, &path)
        .with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
    Ok(Video { path, frames, size, delay_cs, span: (t0, t1) })
}

/// Screen coordinates of world points: orthographic, `x` right and `y` up.
struct Projection {
    dim: usize,
    right: [f64; 3],
    up: [f64; 3],
    /// Toward the viewer; larger is nearer.
    toward: [f64; 3],
}

impl Projection {
    /// The x–y plane in 2-D; in 3-D the view from azimuth `az`, elevation `el` (radians).
    fn new(dim: usize) -> Self {
        if dim == 2 {
            return Projection { dim, right: [1.0, 0.0, 0.0], up: [0.0, 1.0, 0.0], toward: [0.0, 0.0, 1.0] };
        }
        let (az, el) = (-2.1f64, 0.49f64);
        let c = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
        // right = normalise(−c × ẑ), up = right × (−c).
        let n = c[0].hypot(c[1]);
        let right = [-c[1] / n, c[0] / n, 0.0];
        let up = [-(right[1] * c[2]), right[0] * c[2], right[1] * c[0] - right[0] * c[1]];
        Projection { dim, right, up, toward: c }
    }

    fn dot(&self, a: &[f64; 3], p: &[f64]) -> f64 {
        (0..self.dim).map(|k| a[k] * p[k]).sum()
    }

    fn screen(&self, p: &[f64]) -> (f64, f64) {
        (self.dot(&self.right, p), self.dot(&self.up, p))
    }

    fn depth(&self, p: &[f64]) -> f64 {
        self.dot(&self.toward, p)
    }
}

/// What is drawn of an obstacle, in world coordinates.
enum Shape {
    /// A circle or sphere (radius 0: a point) with its rings.
    Round { center: Vec<f64>, radius: f64, critical: f64, detect: f64 },
    /// A 2-D wall segment with its stadium rings.
    Segment { from: Vec<f64>, to: Vec<f64>, critical: f64, detect: f64 },
    /// A plane: a point, the unit normal and the offsets of its rings.
    Plane { point: Vec<f64>, normal: Vec<f64>, critical: f64, detect: f64 },
}

/// A run prepared for drawing frames.
struct Scene<'a> {
    d: &'a RunData,
    proj: Projection,
    edges: Vec<(usize, Vec<u32>)>,
    shapes: Vec<Shape>,
    /// Screen bounds of the whole run `[x0, x1, y0, y1]`.
    whole: [f64; 4],
    follow: bool,
    trail_frames: usize,
}

impl<'a> Scene<'a> {
    fn new(d: &'a RunData) -> Result<Self> {
        let proj = Projection::new(d.dim);
        let shapes = d
            .scenario
            .obstacles
            .iter()
            .filter_map(|o| {
                let (critical, detect) = (o.critical, o.detect);
                if let (Some(from), Some(to)) = (&o.from, &o.to) {
                    Some(Shape::Segment { from: from.clone(), to: to.clone(), critical, detect })
                } else if let (Some(point), Some(normal)) = (&o.point, &o.normal) {
                    let len = normal.iter().map(|v| v * v).sum::<f64>().sqrt();
                    let normal = normal.iter().map(|v| v / len).collect();
                    Some(Shape::Plane { point: point.clone(), normal, critical, detect })
                } else {
                    let center = o.center.clone()?;
                    Some(Shape::Round { center, radius: o.radius.unwrap_or(0.0), critical, detect })
                }
            })
            .collect();
        let mut scene = Scene {
            d,
            proj,
            edges: edge_keyframes(d)?,
            shapes,
            whole: [0.0; 4],
            follow: false,
            // The viewer's trails: on up to 2000 agents, 10 frames long above 1000.
            trail_frames: if d.n > 2000 {
                0
            } else if d.n > 1000 {
                10
            } else {
                60.max(d.frames() / 8)
            },
        };
        scene.whole = scene.whole_bounds();
        let last = scene.positions(d.t[d.frames() - 1]);
        let now = scene.bounds_of(&last);
        let (w, h) = (scene.whole[1] - scene.whole[0], scene.whole[3] - scene.whole[2]);
        scene.follow = (now[1] - now[0]).max(now[3] - now[2]).max(4.0) < 0.2 * w.max(h);
        Ok(scene)
    }

    fn body(&self, f: usize, b: usize) -> [f64; 3] {
        let p = self.d.position(f, b);
        let mut out = [0.0; 3];
        for k in 0..self.d.dim {
            out[k] = f64::from(p[k]);
        }
        out
    }

    /// Screen bounds of the run: sampled bodies and frames as in the viewer, round obstacles.
    fn whole_bounds(&self) -> [f64; 4] {
        let (frames, bodies) = (self.d.frames(), self.d.n + 1);
        let mut bd = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        let mut grow = |(x, y): (f64, f64), r: f64| {
            bd = [bd[0].min(x - r), bd[1].max(x + r), bd[2].min(y - r), bd[3].max(y + r)];
        };
        for f in (0..frames).step_by((frames / 200).max(1)) {
            for b in (0..bodies).step_by((bodies / 2000).max(1)) {
                grow(self.proj.screen(&self.body(f, b)), 0.0);
            }
        }
        for s in &self.shapes {
            match s {
                Shape::Round { center, detect, .. } => grow(self.proj.screen(center), *detect),
                Shape::Segment { from, to, detect, .. } => {
                    grow(self.proj.screen(from), *detect);
                    grow(self.proj.screen(to), *detect);
                }
                Shape::Plane { .. } => {}
            }
        }
        bd
    }

    /// Positions of every body at time `t` (linear between samples), `(N+1) · 3`.
    fn positions(&self, t: f64) -> Vec<[f64; 3]> {
        let (f, a) = self.locate(t);
        let g = (f + 1).min(self.d.frames() - 1);
        (0..=self.d.n)
            .map(|b| {
                let (p, q) = (self.body(f, b), self.body(g, b));
                [p[0] + a * (q[0] - p[0]), p[1] + a * (q[1] - p[1]), p[2] + a * (q[2] - p[2])]
            })
            .collect()
    }

    /// The last frame with `t_f ≤ t` and the fraction of the way to the next.
    fn locate(&self, t: f64) -> (usize, f64) {
        let ts = &self.d.t;
        let f = ts.partition_point(|&s| s <= t).saturating_sub(1).min(ts.len() - 1);
        if f + 1 >= ts.len() || t <= ts[0] {
            return (f, 0.0);
        }
        (f, ((t - ts[f]) / (ts[f + 1] - ts[f])).clamp(0.0, 1.0))
    }

    /// Square screen bounds round the bodies at `cur`, at least 4 m across.
    fn bounds_of(&self, cur: &[[f64; 3]]) -> [f64; 4] {
        let mut bd = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        for p in cur {
            let (x, y) = self.proj.screen(p);
            bd = [bd[0].min(x), bd[1].max(x), bd[2].min(y), bd[3].max(y)];
        }
        let (cx, cy, h) =
            ((bd[0] + bd[1]) / 2.0, (bd[2] + bd[3]) / 2.0, (bd[1] - bd[0]).max(bd[3] - bd[2]).max(4.0) / 2.0);
        [cx - h, cx + h, cy - h, cy + h]
    }

    /// Draws the run at time `t` into `rgb` (`size.0 × size.1` RGB pixels).
    fn draw(&self, rgb: &mut [u8], size: (u32, u32), t: f64) -> Result<()> {
        let root = BitMapBackend::with_buffer(rgb, size).into_drawing_area();
        root.fill(&WHITE)?;
        let d = self.d;
        let cur = self.positions(t);
        let (f, _) = self.locate(t);
        let bd = if self.follow { self.bounds_of(&cur) } else { self.whole };
        // World → pixel with equal scales, the scene below a 30 px title line.
        let (w, h, pad, top) = (f64::from(size.0), f64::from(size.1), 24.0, 30.0);
        let s = ((w - 2.0 * pad) / (bd[1] - bd[0]).max(1e-9)).min((h - top - 2.0 * pad) / (bd[3] - bd[2]).max(1e-9));
        let (cx, cy) = (w / 2.0 - s * (bd[0] + bd[1]) / 2.0, top + (h - top) / 2.0 + s * (bd[2] + bd[3]) / 2.0);
        let px = |p: &[f64]| {
            let (x, y) = self.proj.screen(p);
            ((cx + s * x).round() as i32, (cy - s * y).round() as i32)
        };
        let radius = |r: f64| (r * s).round() as i32;

        for shape in &self.shapes {
            match shape {
                Shape::Round { center, radius: r, critical, detect } => {
                    let c = px(center);
                    if *r > 0.0 {
                        root.draw(&Circle::new(c, radius(*r), GREY.mix(0.6).filled()))?;
                    } else {
                        root.draw(&Rectangle::new(
                            [(c.0 - 3, c.1 - 3), (c.0 + 3, c.1 + 3)],
                            RGBColor(68, 68, 68).filled(),
                        ))?;
                    }
                    root.draw(&Circle::new(c, radius(*critical), ORANGE.stroke_width(2)))?;
                    dashed(&root, &ring(c, *detect * s), ORANGE.stroke_width(1))?;
                }
                Shape::Segment { from, to, critical, detect } => {
                    let (p, q) = (px(from), px(to));
                    root.draw(&PathElement::new(vec![p, q], GREY.mix(0.9).stroke_width(4)))?;
                    root.draw(&PathElement::new(stadium(p, q, *critical * s), ORANGE.stroke_width(2)))?;
                    dashed(&root, &stadium(p, q, *detect * s), ORANGE.stroke_width(1))?;
                }
                Shape::Plane { point, normal, critical, detect } => {
                    self.draw_plane(&root, &px, point, normal, *critical, *detect, &bd)?;
                }
            }
        }

        if self.trail_frames > 0 {
            let from = f.saturating_sub(self.trail_frames);
            for b in 1..=d.n {
                let colour = if d.is_aa(b) { AA.mix(0.6) } else { PALETTE[0].mix(0.35) };
                let mut path: Vec<(i32, i32)> = (from..=f).map(|g| px(&self.body(g, b))).collect();
                path.push(px(&cur[b]));
                root.draw(&PathElement::new(path, colour.stroke_width(1)))?;
            }
            let mut path: Vec<(i32, i32)> = (from..=f).map(|g| px(&self.body(g, 0))).collect();
            path.push(px(&cur[0]));
            dashed(&root, &path, BLACK.mix(0.5).stroke_width(1))?;
        }

        let pairs = self.edges.iter().rev().find(|(k, _)| *k <= f).or(self.edges.first()).map(|(_, e)| e.as_slice());
        let big = d.n > 2000;
        let edge_style = if big { RGBColor(110, 110, 110).mix(0.25) } else { RGBColor(110, 110, 110).mix(0.8) };
        for e in pairs.unwrap_or_default().chunks_exact(2) {
            let (i, j) = (e[0] as usize + 1, e[1] as usize + 1);
            if i <= d.n && j <= d.n {
                root.draw(&PathElement::new(vec![px(&cur[i]), px(&cur[j])], edge_style.stroke_width(1)))?;
            }
        }

        // Agents far to near (in 2-D: followers, then AAs), then the leader.
        let r = if big {
            2
        } else if d.n > 200 {
            3
        } else {
            5
        };
        let mut order: Vec<usize> = (1..=d.n).collect();
        order.sort_by(|&a, &b| {
            let key = |i: usize| (d.is_aa(i) && d.dim == 2, self.proj.depth(&cur[i]));
            key(a).partial_cmp(&key(b)).unwrap_or(std::cmp::Ordering::Equal)
        });
        let alliance = alliance_of(d);
        for i in order {
            let c = px(&cur[i]);
            if d.is_aa(i) {
                root.draw(&Circle::new(c, r + 2, AA.filled()))?;
                root.draw(&Circle::new(c, r + 2, AA_EDGE.stroke_width(1)))?;
            } else {
                root.draw(&Circle::new(c, r, PALETTE[alliance[i - 1] % PALETTE.len()].filled()))?;
            }
        }
        let (lx, ly) = px(&cur[0]);
        root.draw(&Polygon::new(vec![(lx, ly - 9), (lx + 8, ly + 6), (lx - 8, ly + 6)], BLACK.filled()))?;

        let title = if d.dim == 3 { "oblique view, x–y–z (m)" } else { "x–y (m)" };
        root.draw(&Text::new(format!("{} · {title}", d.scenario.name), (10, 8), (FONT, 16).into_font().color(&BLACK)))?;
        root.draw(&Text::new(format!("t = {t:.2} s"), (10, size.1 as i32 - 24), (FONT, 16).into_font().color(&BLACK)))?;
        scale_bar(&root, s, size)?;
        if d.dim == 3 {
            self.draw_axes(&root, size)?;
        }
        root.present()?;
        Ok(())
    }

    /// A plane as a square outline round the view's centre, its rings as squares beside it.
    fn draw_plane<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
        px: &dyn Fn(&[f64]) -> (i32, i32),
        point: &[f64],
        normal: &[f64],
        critical: f64,
        detect: f64,
        bd: &[f64; 4],
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let dim = self.d.dim;
        // The view's centre in the world: at the plane's foot point of the screen centre.
        let (sx, sy) = ((bd[0] + bd[1]) / 2.0, (bd[2] + bd[3]) / 2.0);
        let m: Vec<f64> = (0..dim).map(|k| sx * self.proj.right[k] + sy * self.proj.up[k]).collect();
        let off: f64 = (0..dim).map(|k| (m[k] - point[k]) * normal[k]).sum();
        let c: Vec<f64> = (0..dim).map(|k| m[k] - off * normal[k]).collect();
        let half = 0.6 * (bd[1] - bd[0]).max(bd[3] - bd[2]);
        if dim == 2 {
            // A line across the view, rings as parallel lines.
            let along = [-normal[1], normal[0]];
            let line = |o: f64| {
                let p = |sgn: f64| {
                    px(&[c[0] + o * normal[0] + sgn * half * along[0], c[1] + o * normal[1] + sgn * half * along[1]])
                };
                vec![p(-1.0), p(1.0)]
            };
            root.draw(&PathElement::new(line(0.0), GREY.mix(0.9).stroke_width(4)))?;
            for sgn in [1.0, -1.0] {
                root.draw(&PathElement::new(line(sgn * critical), ORANGE.stroke_width(2)))?;
                dashed(root, &line(sgn * detect), ORANGE.stroke_width(1))?;
            }
            return Ok(());
        }
        let n = [normal[0], normal[1], normal[2]];
        let helper = if n[2].abs() < 0.9 { [0.0, 0.0, 1.0] } else { [1.0, 0.0, 0.0] };
        let u = unit(cross(n, helper));
        let v = cross(n, u);
        let square = |o: f64| -> Vec<(i32, i32)> {
            let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0)];
            corners
                .iter()
                .map(|&(a, b)| px(&(0..3).map(|k| c[k] + o * n[k] + half * (a * u[k] + b * v[k])).collect::<Vec<_>>()))
                .collect()
        };
        root.draw(&Polygon::new(square(0.0), RGBColor(158, 158, 158).mix(0.3)))?;
        root.draw(&PathElement::new(square(0.0), GREY.mix(0.9).stroke_width(2)))?;
        for sgn in [1.0, -1.0] {
            root.draw(&PathElement::new(square(sgn * critical), ORANGE.stroke_width(2)))?;
            dashed(root, &square(sgn * detect), ORANGE.stroke_width(1))?;
        }
        Ok(())
    }

    /// The x, y, z axes of the oblique view, bottom right, above the scale bar.
    fn draw_axes<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
        size: (u32, u32),
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let o = (size.0 as i32 - 60, size.1 as i32 - 80);
        let colours = [RGBColor(0xc6, 0x28, 0x28), RGBColor(0x2e, 0x7d, 0x32), RGBColor(0x15, 0x65, 0xc0)];
        for (k, (name, colour)) in ["x", "y", "z"].iter().zip(colours).enumerate() {
            let mut e = [0.0; 3];
            e[k] = 1.0;
            let (x, y) = self.proj.screen(&e);
            let tip = (o.0 + (28.0 * x).round() as i32, o.1 - (28.0 * y).round() as i32);
            root.draw(&PathElement::new(vec![o, tip], colour.stroke_width(2)))?;
            let at = (o.0 + (38.0 * x).round() as i32 - 4, o.1 - (38.0 * y).round() as i32 - 8);
            root.draw(&Text::new(name.to_string(), at, (FONT, 14).into_font().color(&colour)))?;
        }
        Ok(())
    }
}

/// Alliance index of each agent (index 0 = agent 1), 0 when in none.
fn alliance_of(d: &RunData) -> Vec<usize> {
    let mut out = vec![0; d.n];
    for (a, al) in d.scenario.alliances.iter().enumerate() {
        for &m in &al.members {
            if (1..=d.n).contains(&m) {
                out[m - 1] = a;
            }
        }
    }
    out
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

/// A closed circle of radius `r` pixels round `c`, as a polyline.
fn ring(c: (i32, i32), r: f64) -> Vec<(i32, i32)> {
    (0..=96)
        .map(|k| {
            let u = std::f64::consts::TAU * f64::from(k) / 96.0;
            (c.0 + (r * u.cos()).round() as i32, c.1 + (r * u.sin()).round() as i32)
        })
        .collect()
}

/// The closed outline at distance `r` pixels round the segment `p`–`q`.
fn stadium(p: (i32, i32), q: (i32, i32), r: f64) -> Vec<(i32, i32)> {
    let ang = f64::from(q.1 - p.1).atan2(f64::from(q.0 - p.0));
    let arc = |c: (i32, i32), from: f64| {
        (0..=24).map(move |k| {
            let u = from + std::f64::consts::PI * f64::from(k) / 24.0;
            (c.0 + (r * u.cos()).round() as i32, c.1 + (r * u.sin()).round() as i32)
        })
    };
    let half = std::f64::consts::FRAC_PI_2;
    let mut out: Vec<(i32, i32)> = arc(q, ang - half).chain(arc(p, ang + half)).collect();
    out.push(out[0]);
    out
}

/// Draws `path` dashed: 6 px on, 5 px off, along its length.
fn dashed<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    path: &[(i32, i32)],
    style: ShapeStyle,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (on, off) = (6.0f64, 5.0f64);
    let mut phase = 0.0; // distance into the current on+off period
    for w in path.windows(2) {
        let (a, b) = ((f64::from(w[0].0), f64::from(w[0].1)), (f64::from(w[1].0), f64::from(w[1].1)));
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let mut done = 0.0;
        while done < len {
            let (in_on, left) = if phase < on { (true, on - phase) } else { (false, on + off - phase) };
            let step = left.min(len - done);
            if in_on {
                let at = |x: f64| {
                    ((a.0 + (b.0 - a.0) * x / len).round() as i32, (a.1 + (b.1 - a.1) * x / len).round() as i32)
                };
                root.draw(&PathElement::new(vec![at(done), at(done + step)], style))?;
            }
            done += step;
            phase = (phase + step) % (on + off);
        }
    }
    Ok(())
}

/// A scale bar of 1, 2 or 5 × 10^k m, about 120 px, bottom right.
fn scale_bar<DB: DrawingBackend>(root: &DrawingArea<DB, plotters::coord::Shift>, s: f64, size: (u32, u32)) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let target = 120.0 / s;
    let base = 10f64.powf(target.log10().floor());
    let len = [5.0, 2.0, 1.0].iter().map(|k| k * base).find(|&l| l <= target).unwrap_or(base);
    let (x1, y) = (size.0 as i32 - 20, size.1 as i32 - 16);
    let x0 = x1 - (len * s).round() as i32;
    let ink = RGBColor(0x22, 0x22, 0x22);
    root.draw(&PathElement::new(vec![(x0, y - 5), (x0, y), (x1, y), (x1, y - 5)], ink.stroke_width(2)))?;
    root.draw(&Text::new(format!("{len} m"), (x0, y - 22), (FONT, 13).into_font().color(&ink)))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(fps: u32, duration: Option<f64>) -> VideoArgs {
        VideoArgs { gif: Some("v.gif".into()), fps, duration, size: "800x600".into(), force: false }
    }

    #[test]
    fn frame_plan_counts_frames_and_rounds_the_delay() {
        assert_eq!(frame_plan(&args(20, Some(1.5)), 60.0, (800, 600)).unwrap(), (30, 5));
        // Default length: the run's, at most 10 s.
        assert_eq!(frame_plan(&args(10, None), 4.0, (800, 600)).unwrap(), (40, 10));
        assert_eq!(frame_plan(&args(10, None), 60.0, (800, 600)).unwrap(), (100, 10));
        // 30 fps: each frame 3 hundredths (GIF's unit).
        assert_eq!(frame_plan(&args(30, Some(1.0)), 1.0, (800, 600)).unwrap(), (30, 3));
    }

    #[test]
    fn frame_plan_refuses_unbounded_work_and_bad_values() {
        for (a, size, expected) in [
            (args(0, None), (800, 600), "--fps 0"),
            (args(51, None), (800, 600), "--fps 51"),
            (args(20, Some(0.0)), (800, 600), "--duration 0"),
            (args(20, Some(f64::NAN)), (800, 600), "--duration NaN"),
            (args(50, Some(30.0)), (800, 600), "1500 frames: at most 1000"),
            (args(50, Some(20.0)), (2000, 2000), "at most 500000000"),
        ] {
            let e = frame_plan(&a, 10.0, size).unwrap_err().to_string();
            assert!(e.contains(expected), "{e}");
        }
    }

    #[test]
    fn size_parses_and_names_the_flag_when_wrong() {
        assert_eq!(parse_size("640x480").unwrap(), (640, 480));
        assert_eq!(parse_size("2000X64").unwrap(), (2000, 64));
        for bad in ["640", "0x480", "63x480", "640x2001", "axb", "640x480x3", ""] {
            assert!(parse_size(bad).unwrap_err().to_string().starts_with("--size"), "{bad}");
        }
    }

    #[test]
    fn oblique_projection_is_orthonormal_and_keeps_z_up() {
        let p = Projection::new(3);
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        for (a, b, want) in [
            (p.right, p.right, 1.0),
            (p.up, p.up, 1.0),
            (p.toward, p.toward, 1.0),
            (p.right, p.up, 0.0),
            (p.right, p.toward, 0.0),
            (p.up, p.toward, 0.0),
        ] {
            assert!((dot(a, b) - want).abs() < 1e-12);
        }
        // Right-handed (right × up = toward), the world's z up on screen, the horizon level.
        let c = cross(p.right, p.up);
        assert!((0..3).all(|k| (c[k] - p.toward[k]).abs() < 1e-12));
        assert!(p.up[2] > 0.0 && p.right[2] == 0.0);
    }
}
