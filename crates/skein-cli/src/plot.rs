//! # `skein plot`: the figures of a run
//!
//! Reads an output folder ([`RunData`]) and writes, in `OUTDIR/plots/`, each
//! figure as PNG and SVG:
//!
//! - `trajectories`: x–y paths of every agent and of the virtual leader,
//!   start (hollow) and end (filled) markers, the final formation's
//!   communication edges, AAs in red, obstacles with their body, critical
//!   ring (solid) and detection ring (dashed), as the paper's Fig. 4 and
//!   Fig. 7. A 3-D run gets the x–y and x–z projections side by side.
//! - `positions` (Fig. 5) and `velocities` (Fig. 6): each coordinate of each
//!   agent and of the leader against time.
//! - `energy`: `J = V_a + V_l + H` and its parts against time (docs/model.md §8),
//!   on a log scale (non-positive values leave a gap).
//! - `errors`: `max_i |v_i − v_l|` and `max_a |x_AA − (x_l + c_a)|` against
//!   time (log scale) with the settling tolerance
//!   [`crate::run::CONVERGED_VELOCITY_ERROR`].
//! - `distances`: `min_{i<j} |x_i − x_j|` and `min_{i,o} |x_i − c_o| − r_crit,o`
//!   against time, with `d_safe` and the critical ring (clearance 0).
//! - `vehicles` (a run flown by quadrotors, docs/vehicles.md): the largest
//!   tilt against time, and the largest gap between the formation's
//!   commanded and the vehicles' achieved acceleration with the number of
//!   vehicles whose rotors saturated.
//!
//! Above [`LARGE_SWARM`] agents one line per agent is unreadable: the
//! trajectory plot draws [`SAMPLED_PATHS`] sampled paths (every AA, then
//! evenly spaced ids) and the end point of every agent, and the time plots
//! draw the min–max envelope over the agents as a band with its mean. A
//! trajectory of some agents only (`[output] trajectory_agents`) is drawn
//! as it is; a folder without one (`[output] trajectory = false`) gets
//! the three metrics figures only.
//!
//! What cannot be drawn is left out and said: values that are not finite
//! or beyond ±[`DRAWABLE`] (plotters computes spans and ticks in `f64`,
//! which overflow past it), and on log axes values below [`LOG_MIN`]. Each
//! figure lists, under its title, what it leaves out and what is partial
//! about the run (failed, interrupted, a subset of agents).
//!
//! Drawing stops at the first SIGINT/SIGTERM once the run's handlers are
//! installed ([`crate::run::stop_on_signals`]), so `skein run --plot` can be
//! interrupted while it plots.
//!
//! Text is drawn with DejaVu Sans embedded in the binary (through
//! `ab_glyph`), so plots render on a machine with no system fonts.

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::rundata::RunData;
use crate::scenario::ObstacleSection;

/// Above this many agents, plots sample paths and draw envelope bands.
pub const LARGE_SWARM: usize = 200;

/// Paths drawn in the trajectory plot of a large swarm.
pub const SAMPLED_PATHS: usize = 100;

/// Output samples kept for plotting (the rest is decimated in time).
pub const PLOT_FRAMES: usize = 2000;

/// The figures, in the order they are written.
pub const FIGURES: [&str; 6] = ["trajectories", "positions", "velocities", "energy", "errors", "distances"];

/// The figures drawn from the metrics alone (a folder without a trajectory).
pub const METRIC_FIGURES: [&str; 3] = ["energy", "errors", "distances"];

/// Largest magnitude drawn.
pub const DRAWABLE: f64 = 1e300;

/// Smallest positive value drawn on a log axis.
pub const LOG_MIN: f64 = 1e-300;

/// Whether `v` can be placed on a linear axis.
pub(crate) fn drawable(v: f64) -> bool {
    v.is_finite() && v.abs() <= DRAWABLE
}

/// Whether `v` can be placed on a log axis.
pub(crate) fn log_drawable(v: f64) -> bool {
    (LOG_MIN..=DRAWABLE).contains(&v)
}

/// The smallest and largest drawable values, if any.
pub(crate) fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().filter(|&v| drawable(v)).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((f64::min(lo, v), f64::max(hi, v))),
    })
}

/// `[lo, hi]` (drawable values) padded by 5 % of the span (1 when the span
/// is 0), and by at least a millionth of the magnitude so that the axis
/// has a span `f64` resolves.
pub(crate) fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 1.0 };
    let pad = pad.max(1e-6 * lo.abs().max(hi.abs()));
    (lo - pad, hi + pad)
}

/// The time axis over the drawable times of `t` (`[0, 1]` with none; a
/// single time gets a span around it).
fn time_axis(t: &[f64]) -> (f64, f64) {
    match extent(t.iter().copied()) {
        Some((t0, t1)) if t1 - t0 > 1e-9 * t0.abs().max(t1.abs()) => (t0, t1),
        Some((t0, t1)) => padded(t0, t1),
        None => (0.0, 1.0),
    }
}

/// The runs of consecutive drawable points of a path (gaps where a point
/// is not drawable).
fn drawable_runs(points: impl Iterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for q in points {
        if drawable(q.0) && drawable(q.1) {
            cur.push(q);
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Fails once a SIGINT/SIGTERM arrives that came after `before` was read.
pub(crate) fn check_stop(before: bool) -> Result<()> {
    if !before && crate::run::stop_requested() {
        anyhow::bail!("interrupted by SIGINT or SIGTERM while drawing");
    }
    Ok(())
}

/// Font family name under which DejaVu Sans is registered.
pub(crate) const FONT: &str = "sans-serif";

const LEADER: RGBColor = RGBColor(0, 0, 0);
/// The AAs' red (shared with the video export).
pub(crate) const AA: RGBColor = RGBColor(214, 39, 40);
const EDGE: RGBColor = RGBColor(110, 110, 110);
const RING: RGBColor = RGBColor(230, 120, 0);
/// Colours of followers (by alliance) and of agents in the time plots
/// (shared with the video export, as in the viewer).
pub(crate) const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

type Draw = std::result::Result<(), Box<dyn std::error::Error>>;

/// The legend of every figure: a white, framed box in the given corner.
fn draw_legend<'a, DB, CT>(chart: &mut ChartContext<'a, DB, CT>, position: SeriesLabelPosition, size: u32) -> Draw
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, size))
        .draw()?;
    Ok(())
}

pub(crate) fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TrueType file; failing here is a build defect.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

/// Everything the figures need, read once.
struct Ctx {
    d: RunData,
    /// Communication edges of the final formation (1-based ids).
    edges: Vec<[usize; 2]>,
    obstacles: Vec<ObstacleSection>,
    d_safe: f64,
    /// Agents drawn one line each (1-based ids).
    shown: Vec<usize>,
    /// The SIGINT/SIGTERM flag when drawing began.
    stop_before: bool,
}

impl Ctx {
    fn new(d: RunData) -> Self {
        let s = &d.scenario;
        let edges = if !d.has_trajectory {
            Vec::new()
        } else if d.proximity.is_some() {
            d.proximity_edges(d.frames() - 1)
        } else {
            d.fixed_edges()
        };
        let shown = if d.traced <= LARGE_SWARM {
            (1..=d.traced).collect()
        } else {
            let mut v: Vec<usize> = (1..=d.traced).filter(|&i| d.is_aa(i)).take(SAMPLED_PATHS / 2).collect();
            let rest = SAMPLED_PATHS - v.len();
            v.extend((0..rest).map(|k| 1 + k * d.traced / rest).filter(|i| !d.is_aa(*i)));
            v.sort_unstable();
            v.dedup();
            v
        };
        Self {
            obstacles: s.obstacles.clone(),
            d_safe: s.potential.d_safe,
            edges,
            shown,
            stop_before: crate::run::stop_requested(),
            d,
        }
    }

    fn large(&self) -> bool {
        self.d.traced > LARGE_SWARM
    }

    fn color(&self, i: usize) -> RGBColor {
        if self.d.is_aa(i) { AA } else { PALETTE[self.d.alliance[i - 1] as usize % PALETTE.len()] }
    }

    fn last(&self) -> usize {
        self.d.frames() - 1
    }
}

/// Whether both coordinates of a point can be drawn.
fn drawable_point(q: &(f64, f64)) -> bool {
    drawable(q.0) && drawable(q.1)
}

/// Writes every figure of the run in `dir` into `dir/plots/`; returns the
/// files written (PNG then SVG of each figure). A folder without a
/// trajectory gets [`METRIC_FIGURES`] only.
pub fn plot(dir: &Path) -> Result<Vec<PathBuf>> {
    if dir.join("sweep.json").is_file() {
        return crate::sweepplot::plot_sweep(dir);
    }
    if dir.join("tune.json").is_file() {
        return crate::tuneplot::plot_tune(dir);
    }
    register_fonts();
    let ctx = Ctx::new(RunData::read(dir, PLOT_FRAMES)?);
    let out = dir.join("plots");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    let mut figures: Vec<&str> = if ctx.d.has_trajectory { FIGURES.to_vec() } else { METRIC_FIGURES.to_vec() };
    if ctx.d.metric("max_tilt_deg").is_some() {
        figures.push("vehicles");
    }
    for name in figures {
        let size = figure_size(name, ctx.d.dim);
        let notes = figure_notes(name, &ctx);
        let png = out.join(format!("{name}.png"));
        check_stop(ctx.stop_before)?;
        {
            let root = BitMapBackend::new(&png, size).into_drawing_area();
            draw(name, &ctx, &notes, &root).map_err(|e| anyhow!("drawing {}: {e}", png.display()))?;
            root.present().map_err(|e| anyhow!("writing {}: {e}", png.display()))?;
        }
        files.push(png);
        let svg = out.join(format!("{name}.svg"));
        check_stop(ctx.stop_before)?;
        {
            let root = SVGBackend::new(&svg, size).into_drawing_area();
            draw(name, &ctx, &notes, &root).map_err(|e| anyhow!("drawing {}: {e}", svg.display()))?;
            root.present().map_err(|e| anyhow!("writing {}: {e}", svg.display()))?;
        }
        files.push(svg);
    }
    Ok(files)
}

/// The metrics columns each time figure draws, and whether on a log axis.
fn figure_columns(name: &str) -> (&'static [&'static str], bool) {
    match name {
        "energy" => (&["J", "V_a", "V_l", "H"], false),
        "errors" => (&["max_velocity_error", "aa_position_error"], true),
        "distances" => (&["min_pair_distance"], false),
        "vehicles" => (&["max_tilt_deg", "max_tracking_error", "saturated_vehicles"], false),
        _ => (&[], false),
    }
}

/// The notes written under a figure's title: what is partial about the
/// run, and what the figure leaves out.
fn figure_notes(name: &str, ctx: &Ctx) -> Vec<String> {
    let d = &ctx.d;
    let mut notes: Vec<String> = d.notes.clone();
    let (columns, log) = figure_columns(name);
    for &c in columns {
        let Some(v) = d.metric(c) else { continue };
        let bad = v.iter().filter(|&&x| !drawable(x)).count();
        let small = v.iter().filter(|&&x| drawable(x) && !log_drawable(x)).count();
        if bad > 0 {
            notes.push(format!("{c}: {bad} of {} values not finite or beyond ±{DRAWABLE:e}: not drawn", v.len()));
        }
        if log && small > 0 && small < v.len() {
            notes.push(format!("{c}: {small} values below {LOG_MIN:e} leave gaps on the log axis"));
        }
    }
    if !d.has_trajectory {
        notes.push("trajectories, positions and velocities need a trajectory: not drawn".to_string());
    }
    notes
}

/// Pixel size of a figure: trajectories 1000×1000 (3-D: 1800×900, two
/// projections), energy 1200×1000 (linear and log panels), errors and
/// distances 1200×800, positions and velocities 1200 × (100 + 300 per
/// coordinate).
pub fn figure_size(name: &str, dim: usize) -> (u32, u32) {
    match name {
        "trajectories" if dim == 3 => (1800, 900),
        "trajectories" => (1000, 1000),
        "positions" | "velocities" => (1200, 100 + 300 * dim as u32),
        "energy" => (1200, 1000),
        _ => (1200, 800),
    }
}

/// Height of a note line under the title, in pixels.
const NOTE_LINE: i32 = 20;

/// Lines of notes shown under a title (more are counted in the last one).
const MAX_NOTES: usize = 6;

/// `text` in lines of at most `width` characters, broken at spaces (a
/// longer word gets a line of its own).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split(' ') {
        let cur = lines.last_mut().expect("one line at least");
        if !cur.is_empty() && cur.chars().count() + 1 + word.chars().count() > width {
            lines.push(word.to_string());
        } else {
            if !cur.is_empty() {
                cur.push(' ');
            }
            cur.push_str(word);
        }
    }
    lines
}

fn draw<DB: DrawingBackend>(name: &str, ctx: &Ctx, notes: &[String], root: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let title = format!("{} — {}", figure_title(name), ctx.d.scenario.name);
    let area = titled(root, &title, notes)?;
    match name {
        "trajectories" => {
            if ctx.d.dim == 3 {
                let (l, r) = area.split_horizontally(area.dim_in_pixel().0 / 2);
                trajectory_panel(ctx, &l, 0, 1, true)?;
                trajectory_panel(ctx, &r, 0, 2, false)?;
            } else {
                trajectory_panel(ctx, &area, 0, 1, true)?;
            }
        }
        "positions" => state_plot(ctx, &area, false)?,
        "velocities" => state_plot(ctx, &area, true)?,
        "energy" => energy_plot(ctx, &area)?,
        "errors" => errors_plot(ctx, &area)?,
        "vehicles" => vehicles_plot(ctx, &area)?,
        _ => distances_plot(ctx, &area)?,
    }
    Ok(())
}

/// Draws `title` centred, clear of the top edge, and the notes under it
/// (in red, one line each); returns the area below them.
pub(crate) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    notes: &[String],
) -> std::result::Result<DrawingArea<DB, Shift>, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let (w, h) = root.dim_in_pixel();
    let style =
        TextStyle::from((FONT, 30).into_font().style(FontStyle::Bold)).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Top,
        ));
    root.draw_text(title, &style, (w as i32 / 2, 12))?;
    // About 8 px a character at 15 px: long notes wrap at the words.
    let width = (w as usize).saturating_sub(40) / 8;
    let mut lines: Vec<String> = notes.iter().flat_map(|n| wrap(&format!("note: {n}"), width.max(20))).collect();
    if lines.len() > MAX_NOTES {
        let more = lines.len() - MAX_NOTES + 1;
        lines.truncate(MAX_NOTES - 1);
        lines.push(format!("… ({more} more lines)"));
    }
    let note_style = TextStyle::from((FONT, 15).into_font()).color(&AA);
    for (k, line) in lines.iter().enumerate() {
        root.draw_text(line, &note_style, (20, 52 + k as i32 * NOTE_LINE))?;
    }
    let top = (52 + lines.len() as i32 * NOTE_LINE) as u32;
    Ok(root.clone().shrink((0, top), (w, h.saturating_sub(top))))
}

fn figure_title(name: &str) -> &'static str {
    match name {
        "trajectories" => "Trajectories",
        "positions" => "Positions",
        "velocities" => "Velocities",
        "energy" => "Energy J = V_a + V_l + H",
        "errors" => "Consensus errors",
        "vehicles" => "Vehicles",
        _ => "Distances",
    }
}

const AXIS: [&str; 3] = ["x", "y", "z"];

/// Points of a circle of radius `r` around `(cx, cy)` (closed, 96 segments).
fn circle(cx: f64, cy: f64, r: f64) -> Vec<(f64, f64)> {
    (0..=96)
        .map(|k| {
            let a = k as f64 / 96.0 * std::f64::consts::TAU;
            (cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

/// Points of the outline of all points within `r` of the segment `p`–`q`
/// (a stadium: two half circles joined by parallel lines; closed).
fn stadium(p: (f64, f64), q: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let len = dx.hypot(dy);
    if len == 0.0 {
        return circle(p.0, p.1, r);
    }
    // The normal's angle; from it, half a turn round q (through the segment's
    // direction), then half a turn round p.
    let a0 = (dx / len).atan2(-dy / len);
    let arc = |(cx, cy): (f64, f64), from: f64| {
        (0..=48).map(move |k| {
            let a = from - k as f64 / 48.0 * std::f64::consts::PI;
            (cx + r * a.cos(), cy + r * a.sin())
        })
    };
    let mut pts: Vec<(f64, f64)> = arc(q, a0).chain(arc(p, a0 - std::f64::consts::PI)).collect();
    pts.push(pts[0]);
    pts
}

/// The part of the line through `p` with direction `d` inside the box
/// `[x0, x1] × [y0, y1]` (Liang–Barsky), if any.
fn clipped_line(p: (f64, f64), d: (f64, f64), [x0, x1, y0, y1]: [f64; 4]) -> Option<Vec<(f64, f64)>> {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for (pk, dk, a, b) in [(p.0, d.0, x0, x1), (p.1, d.1, y0, y1)] {
        if dk == 0.0 {
            if pk < a || pk > b {
                return None;
            }
        } else {
            let (s, t) = ((a - pk) / dk, (b - pk) / dk);
            lo = lo.max(s.min(t));
            hi = hi.min(s.max(t));
        }
    }
    (lo < hi).then(|| vec![(p.0 + lo * d.0, p.1 + lo * d.1), (p.0 + hi * d.0, p.1 + hi * d.1)])
}

/// What marks an obstacle's body in a view.
enum Body {
    /// A point obstacle.
    Point((f64, f64)),
    /// A round body's outline.
    Disc(Vec<(f64, f64)>),
    /// A wall: a segment, or a plane seen edge-on.
    Wall(Vec<(f64, f64)>),
}

/// An obstacle as drawn in the view of axes `a`, `b`: its body and its
/// critical and detection rings (one closed outline, or two lines beside a
/// plane seen edge-on).
struct Drawn {
    body: Body,
    critical: Vec<Vec<(f64, f64)>>,
    detect: Vec<Vec<(f64, f64)>>,
}

/// `o` in the view of axes `a`, `b` of a `dim`-D run, the view box
/// `[x0, x1, y0, y1]`; `None` for a plane wall that is not edge-on in this
/// view (it would cover all of it).
fn drawn_obstacle(o: &ObstacleSection, dim: usize, a: usize, b: usize, view: [f64; 4]) -> Option<Drawn> {
    let at = |v: &Option<Vec<f64>>| v.as_ref().filter(|v| v.len() == dim).map(|v| (v[a], v[b]));
    if !o.is_wall(dim) {
        let c = at(&o.center)?;
        let r = o.radius.unwrap_or(0.0);
        let body = if r > 0.0 { Body::Disc(circle(c.0, c.1, r)) } else { Body::Point(c) };
        return Some(Drawn {
            body,
            critical: vec![circle(c.0, c.1, o.critical)],
            detect: vec![circle(c.0, c.1, o.detect)],
        });
    }
    if let (Some(p), Some(q)) = (at(&o.from), at(&o.to)) {
        return Some(Drawn {
            body: Body::Wall(vec![p, q]),
            critical: vec![stadium(p, q, o.critical)],
            detect: vec![stadium(p, q, o.detect)],
        });
    }
    // A plane n·x = n·p, edge-on when its normal has no component along the hidden axis.
    let (point, normal) = (o.point.as_ref()?, o.normal.as_ref()?);
    let len = normal.iter().map(|x| x * x).sum::<f64>().sqrt();
    let hidden = (0..dim).find(|&k| k != a && k != b)?;
    if len.is_nan() || len == 0.0 || normal[hidden].abs() > 1e-9 * len {
        return None;
    }
    let n = (normal[a] / len, normal[b] / len);
    let p = (point[a], point[b]);
    let d = (-n.1, n.0);
    let line = |off: f64| clipped_line((p.0 + off * n.0, p.1 + off * n.1), d, view);
    let pair = |r: f64| [line(r), line(-r)].into_iter().flatten().collect::<Vec<_>>();
    Some(Drawn { body: Body::Wall(line(0.0)?), critical: pair(o.critical), detect: pair(o.detect) })
}

/// The points that must be in view to show `o` (none for a plane).
fn obstacle_extent(o: &ObstacleSection, dim: usize, a: usize, b: usize) -> Vec<(f64, f64)> {
    let mut pts = Vec::new();
    for v in [&o.center, &o.from, &o.to].into_iter().flatten().filter(|v| v.len() == dim) {
        pts.push((v[a] - o.detect, v[b] - o.detect));
        pts.push((v[a] + o.detect, v[b] + o.detect));
    }
    pts
}

/// The points of a path at least 2 px apart (and its last point): wide
/// lines through many sub-pixel segments render ragged.
fn thin(points: impl Iterator<Item = (f64, f64)>, to_px: impl Fn(&(f64, f64)) -> (i32, i32)) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut last_px: Option<(i32, i32)> = None;
    let mut pending = None;
    for q in points {
        let px = to_px(&q);
        match last_px {
            Some((x, y)) if (px.0 - x).pow(2) + (px.1 - y).pow(2) < 4 => pending = Some(q),
            _ => {
                out.push(q);
                last_px = Some(px);
                pending = None;
            }
        }
    }
    out.extend(pending);
    out
}

fn trajectory_panel<DB: DrawingBackend>(
    ctx: &Ctx,
    area: &DrawingArea<DB, Shift>,
    a: usize,
    b: usize,
    legend: bool,
) -> Draw
where
    DB::ErrorType: 'static,
{
    let d = &ctx.d;
    let p = |f: usize, body: usize| (d.position(f, body)[a] as f64, d.position(f, body)[b] as f64);
    let last = ctx.last();
    // Bounding box of everything drawn, then widened to equal axis scales.
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for f in 0..d.frames() {
        pts.push(p(f, 0));
        pts.extend(ctx.shown.iter().map(|&i| p(f, i)));
    }
    pts.extend((1..=d.traced).map(|i| p(last, i)));
    for o in &ctx.obstacles {
        pts.extend(obstacle_extent(o, d.dim, a, b));
    }
    pts.retain(drawable_point);
    let xs = extent(pts.iter().map(|q| q.0)).unwrap_or((-1.0, 1.0));
    let ys = extent(pts.iter().map(|q| q.1)).unwrap_or((-1.0, 1.0));
    let (mut x0, mut x1) = padded(xs.0, xs.1);
    let (mut y0, mut y1) = padded(ys.0, ys.1);
    let (label_x, label_y, margin) = (60u32, 80u32, 20u32);
    let (w, h) = area.dim_in_pixel();
    let (pw, ph) = (
        w.saturating_sub(label_y + 2 * margin).max(1) as f64,
        h.saturating_sub(label_x + 2 * margin + 40).max(1) as f64,
    );
    let (sx, sy) = ((x1 - x0) / pw, (y1 - y0) / ph);
    if sx > sy {
        let extra = (sx * ph - (y1 - y0)) / 2.0;
        (y0, y1) = (y0 - extra, y1 + extra);
    } else {
        let extra = (sy * pw - (x1 - x0)) / 2.0;
        (x0, x1) = (x0 - extra, x1 + extra);
    }

    let caption = format!("{}–{} plane", AXIS[a], AXIS[b]);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 22))
        .margin(margin)
        .x_label_area_size(label_x)
        .y_label_area_size(label_y)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(format!("{} (m)", AXIS[a]))
        .y_desc(format!("{} (m)", AXIS[b]))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;

    let (mut body_legend, mut ring_legend) = (true, true);
    for o in &ctx.obstacles {
        let Some(drawn) = drawn_obstacle(o, d.dim, a, b, [x0, x1, y0, y1]) else { continue };
        let grey = RGBColor(90, 90, 90);
        match drawn.body {
            Body::Disc(outline) => {
                let s = chart.draw_series(std::iter::once(Polygon::new(outline, grey.mix(0.6).filled())))?;
                if std::mem::take(&mut body_legend) {
                    s.label("obstacle")
                        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], grey.mix(0.6).filled()));
                }
            }
            Body::Wall(line) => {
                let s = chart.draw_series(LineSeries::new(line, grey.stroke_width(4)))?;
                if std::mem::take(&mut body_legend) {
                    s.label("obstacle")
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(4)));
                }
            }
            Body::Point(c) => {
                chart.draw_series(std::iter::once(Cross::new(c, 6, RGBColor(60, 60, 60).stroke_width(2))))?;
            }
        }
        let first = std::mem::take(&mut ring_legend);
        for (k, ring) in drawn.critical.into_iter().enumerate() {
            let s = chart.draw_series(LineSeries::new(ring, RING.stroke_width(2)))?;
            if first && k == 0 {
                s.label("critical ring")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RING.stroke_width(2)));
            }
        }
        for (k, ring) in drawn.detect.into_iter().enumerate() {
            let s = chart.draw_series(DashedLineSeries::new(ring, 8, 6, RING.stroke_width(1)))?;
            if first && k == 0 {
                s.label("detection ring")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 8, y)], RING.stroke_width(1)));
            }
        }
    }

    let edge_style = EDGE.mix(if ctx.large() { 0.3 } else { 0.9 }).stroke_width(if ctx.large() { 1 } else { 2 });
    let edges: Vec<Vec<(f64, f64)>> =
        ctx.edges.iter().map(|&[i, j]| vec![p(last, i), p(last, j)]).filter(|e| e.iter().all(drawable_point)).collect();
    if !edges.is_empty() {
        chart
            .draw_series(edges.into_iter().map(|e| PathElement::new(e, edge_style)))?
            .label("final communication edges")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], edge_style));
    }

    let width = if ctx.large() { 1 } else { 2 };
    let (mut aa_labelled, mut follower_labelled) = (false, false);
    // Followers first, so that AA paths are drawn on top.
    let mut order = ctx.shown.clone();
    order.sort_by_key(|&i| d.is_aa(i));
    for &i in &order {
        let c = ctx.color(i);
        let style = if d.is_aa(i) {
            c.stroke_width(width + 1)
        } else {
            c.mix(if ctx.large() { 0.6 } else { 1.0 }).stroke_width(width)
        };
        for run in drawable_runs((0..d.frames()).map(|f| p(f, i))) {
            let path = thin(run.into_iter(), |q| chart.backend_coord(q));
            let s = chart.draw_series(LineSeries::new(path, style))?;
            if d.is_aa(i) && !aa_labelled {
                aa_labelled = true;
                s.label("active agent (AA)").legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            } else if !d.is_aa(i) && !follower_labelled {
                follower_labelled = true;
                let label = if ctx.large() {
                    format!("follower ({} of {} paths shown)", ctx.shown.len(), d.traced)
                } else {
                    "follower".to_string()
                };
                s.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
        }
    }
    let leader_style = LEADER.stroke_width(2);
    let mut leader_labelled = false;
    for run in drawable_runs((0..d.frames()).map(|f| p(f, 0))) {
        let s = chart.draw_series(DashedLineSeries::new(run, 10, 6, leader_style))?;
        if !std::mem::replace(&mut leader_labelled, true) {
            s.label("virtual leader").legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 10, y)], leader_style));
        }
    }

    let r = if ctx.large() { 2 } else { 5 };
    let starts: Vec<(usize, (f64, f64))> =
        ctx.shown.iter().map(|&i| (i, p(0, i))).filter(|(_, q)| drawable_point(q)).collect();
    chart
        .draw_series(starts.iter().map(|&(i, q)| Circle::new(q, r, ctx.color(i).stroke_width(2))))?
        .label("start")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
    let ends: Vec<(usize, (f64, f64))> =
        (1..=d.traced).map(|i| (i, p(last, i))).filter(|(_, q)| drawable_point(q)).collect();
    chart
        .draw_series(ends.iter().map(|&(i, q)| Circle::new(q, r, ctx.color(i).filled())))?
        .label("end")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    for (q, style) in [(p(0, 0), LEADER.stroke_width(2)), (p(last, 0), LEADER.filled())] {
        if drawable_point(&q) {
            chart.draw_series(std::iter::once(TriangleMarker::new(q, 8, style)))?;
        }
    }

    // The final formation is often a few pixels across: an inset shows it,
    // in the place (a corner if as good) that covers least of the paths and
    // none of their starts, the leader's ends and the obstacles if it can.
    let formation: Vec<(f64, f64)> = (0..=d.traced).map(|i| p(last, i)).filter(drawable_point).collect();
    let fx = extent(formation.iter().map(|q| q.0));
    let fy = extent(formation.iter().map(|q| q.1));
    if let (Some((f0, f1)), Some((g0, g1))) = (fx, fy)
        && !ctx.large()
        && (f1 - f0).max(g1 - g0) < 0.15 * (x1 - x0)
    {
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let base = area.get_base_pixel();
        let side = ((xr.end - xr.start).min(yr.end - yr.start) as f64 * 0.32) as i32;
        // Candidate places: a 5 × 5 grid over the plot, corners first.
        let step = |span: i32| (span - side - 20).max(0) / 4;
        let (sx, sy) = (step(xr.end - xr.start), step(yr.end - yr.start));
        let mut places: Vec<(i32, i32)> = [(0, 0), (4, 0), (0, 4), (4, 4)].to_vec();
        places.extend((0..5).flat_map(|i| (0..5).map(move |j| (i, j))).filter(|&(i, j)| i % 4 != 0 || j % 4 != 0));
        let places = places.into_iter().map(|(i, j)| (xr.start + 10 + i * sx, yr.start + 10 + j * sy));
        // The legend sits in the upper-left corner of the first panel.
        let (legend_w, legend_h) = (270, 230);
        let clear_of_legend =
            |&(cx, cy): &(i32, i32)| !legend || cx >= xr.start + legend_w || cy >= yr.start + legend_h;
        // Marks the inset must not hide, weighted far above path points.
        let mut marks: Vec<(f64, f64)> = starts.iter().map(|&(_, q)| q).collect();
        marks.extend([p(0, 0), p(last, 0)].into_iter().filter(drawable_point));
        for o in &ctx.obstacles {
            marks.extend(obstacle_extent(o, d.dim, a, b).into_iter().filter(drawable_point));
        }
        let px = |pts: &mut dyn Iterator<Item = (f64, f64)>| pts.map(|q| chart.backend_coord(&q)).collect::<Vec<_>>();
        let path_px = px(&mut (0..d.frames())
            .flat_map(|f| std::iter::once(0).chain(ctx.shown.iter().copied()).map(move |body| (f, body)))
            .map(|(f, body)| p(f, body))
            .filter(drawable_point));
        let mark_px = px(&mut marks.into_iter());
        let crowd = |&(cx, cy): &(i32, i32)| {
            let inside = |&&(x, y): &&(i32, i32)| x >= cx && x <= cx + side && y >= cy && y <= cy + side;
            path_px.iter().filter(inside).count() + 10_000 * mark_px.iter().filter(inside).count()
        };
        if let Some((cx, cy)) = places.filter(clear_of_legend).min_by_key(crowd) {
            let inset = area.clone().shrink(((cx - base.0) as u32, (cy - base.1) as u32), (side as u32, side as u32));
            formation_inset(ctx, &inset, a, b, (f0, f1, g0, g1))?;
        }
    }

    if legend {
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 16)?;
    }
    Ok(())
}

/// The final formation, zoomed: agents, leader and communication edges.
fn formation_inset<DB: DrawingBackend>(
    ctx: &Ctx,
    area: &DrawingArea<DB, Shift>,
    a: usize,
    b: usize,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> Draw
where
    DB::ErrorType: 'static,
{
    let d = &ctx.d;
    let last = ctx.last();
    let p = |body: usize| (d.position(last, body)[a] as f64, d.position(last, body)[b] as f64);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let half = (0.6 * (x1 - x0).max(y1 - y0)).max(1e-3).max(1e-6 * cx.abs().max(cy.abs()));
    area.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(area)
        .caption(format!("final formation, t = {:.4} s", d.t[last]), (FONT, 15))
        .margin(6)
        .x_label_area_size(28)
        .y_label_area_size(44)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)?;
    chart.configure_mesh().disable_mesh().x_labels(4).y_labels(4).label_style((FONT, 12)).draw()?;
    let edges = ctx.edges.iter().map(|&[i, j]| vec![p(i), p(j)]).filter(|e| e.iter().all(drawable_point));
    chart.draw_series(edges.map(|e| PathElement::new(e, EDGE.stroke_width(2))))?;
    let agents = (1..=d.traced).filter(|&i| drawable_point(&p(i)));
    chart.draw_series(agents.map(|i| Circle::new(p(i), 5, ctx.color(i).filled())))?;
    if drawable_point(&p(0)) {
        chart.draw_series(std::iter::once(TriangleMarker::new(p(0), 7, LEADER.filled())))?;
    }
    chart
        .plotting_area()
        .draw(&Rectangle::new([(cx - half, cy - half), (cx + half, cy + half)], BLACK.stroke_width(1)))?;
    Ok(())
}

/// Positions (Fig. 5) or velocities (Fig. 6): one panel per coordinate.
fn state_plot<DB: DrawingBackend>(ctx: &Ctx, area: &DrawingArea<DB, Shift>, velocity: bool) -> Draw
where
    DB::ErrorType: 'static,
{
    let d = &ctx.d;
    let value =
        |f: usize, body: usize, k: usize| (if velocity { d.velocity(f, body) } else { d.position(f, body) })[k] as f64;
    let (t0, t1) = time_axis(&d.t);
    let panels = area.split_evenly((d.dim, 1));
    for (k, panel) in panels.iter().enumerate() {
        check_stop(ctx.stop_before)?;
        let all = (0..d.frames()).flat_map(|f| (0..=d.traced).map(move |body| (f, body)));
        let (lo, hi) = extent(all.map(|(f, body)| value(f, body, k))).unwrap_or((-1.0, 1.0));
        let (lo, hi) = padded(lo, hi);
        let (sym, unit) = if velocity { (format!("v_{}", AXIS[k]), "m/s") } else { (AXIS[k].to_string(), "m") };
        let mut chart = ChartBuilder::on(panel)
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(format!("{sym} ({unit})"))
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        let times = || (0..d.frames()).map(|f| d.t[f]);
        if ctx.large() {
            // Over the drawable values of each frame; a frame with none leaves a gap.
            type Band = (f64, f64, f64);
            let band = |f: usize| -> Option<Band> {
                let (mut mn, mut mx, mut sum, mut count) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
                for v in (1..=d.traced).map(|i| value(f, i, k)).filter(|&v| drawable(v)) {
                    mn = mn.min(v);
                    mx = mx.max(v);
                    sum += v;
                    count += 1;
                }
                (count > 0).then(|| (mn, mx, sum / count as f64))
            };
            let bands: Vec<(f64, Option<Band>)> = times().zip((0..d.frames()).map(band)).collect();
            let fill = PALETTE[0].mix(0.3).filled();
            let mean = PALETTE[0].stroke_width(2);
            let mut labelled = false;
            for run in bands.split(|(_, b)| b.is_none()).filter(|r| !r.is_empty()) {
                let run: Vec<(f64, Band)> = run.iter().map(|&(t, b)| (t, b.unwrap_or_default())).collect();
                let mut poly: Vec<(f64, f64)> = run.iter().map(|&(t, b)| (t, b.1)).collect();
                poly.extend(run.iter().rev().map(|&(t, b)| (t, b.0)));
                let first = !std::mem::replace(&mut labelled, true);
                let s = chart.draw_series(std::iter::once(Polygon::new(poly, fill)))?;
                if first {
                    s.label(format!("min–max over {} agents", d.traced))
                        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], fill));
                }
                let m = chart.draw_series(LineSeries::new(run.iter().map(|&(t, b)| (t, b.2)), mean))?;
                if first {
                    m.label("mean over agents").legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], mean));
                }
            }
        } else {
            for i in 1..=d.traced {
                let c = if d.traced <= PALETTE.len() { PALETTE[(i - 1) % PALETTE.len()] } else { ctx.color(i) };
                let style = c.stroke_width(2);
                let mut labelled = d.traced > 10;
                for run in drawable_runs(times().zip(0..).map(|(t, f)| (t, value(f, i, k)))) {
                    let s = chart.draw_series(LineSeries::new(run, style))?;
                    if !std::mem::replace(&mut labelled, true) {
                        let label = if d.is_aa(i) { format!("agent {i} (AA)") } else { format!("agent {i}") };
                        s.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                    }
                }
            }
        }
        let leader = LEADER.stroke_width(2);
        let mut labelled = false;
        for run in drawable_runs(times().zip(0..).map(|(t, f)| (t, value(f, 0, k)))) {
            let s = chart.draw_series(DashedLineSeries::new(run, 10, 6, leader))?;
            if !std::mem::replace(&mut labelled, true) {
                s.label("virtual leader").legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 10, y)], leader));
            }
        }
        if k == 0 {
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 15)?;
        }
    }
    Ok(())
}

/// One time series to plot: name, values, colour, dashed.
struct Curve<'a> {
    label: String,
    values: &'a [f64],
    color: RGBColor,
    dashed: bool,
}

/// Runs of consecutive values a log axis can show ([`log_drawable`]; gaps
/// elsewhere).
fn positive_runs<'a>(t: &'a [f64], v: &'a [f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (&t, &v) in t.iter().zip(v) {
        if log_drawable(v) && drawable(t) {
            cur.push((t, v));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Curves against time on a log scale, with horizontal reference lines.
fn log_plot<DB: DrawingBackend>(
    ctx: &Ctx,
    area: &DrawingArea<DB, Shift>,
    y_desc: &str,
    curves: &[Curve<'_>],
    refs: &[(String, f64)],
) -> Draw
where
    DB::ErrorType: 'static,
{
    let t = &ctx.d.metric_t;
    let (t0, t1) = time_axis(t);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in curves.iter().flat_map(|c| c.values.iter()).chain(refs.iter().map(|r| &r.1)) {
        if log_drawable(v) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo > hi {
        (lo, hi) = (1e-3, 1.0);
    }
    let (lo, hi) = (lo / 2.0, hi * 2.0);
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for c in curves {
        let style = c.color.stroke_width(2);
        let mut first = true;
        for run in positive_runs(t, c.values) {
            let s = if c.dashed {
                chart.draw_series(DashedLineSeries::new(run, 10, 5, style))?
            } else {
                chart.draw_series(LineSeries::new(run, style))?
            };
            if first {
                first = false;
                s.label(c.label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
        }
    }
    for (k, (label, v)) in refs.iter().enumerate() {
        let style = PALETTE[(k + 6) % PALETTE.len()].stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(vec![(t0, *v), (t1, *v)], 6, 6, style))?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 6, y), (x + 12, y), (x + 20, y)], style));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 16)?;
    Ok(())
}

fn column<'a>(ctx: &'a Ctx, name: &str) -> std::result::Result<&'a [f64], Box<dyn std::error::Error>> {
    ctx.d.metric(name).ok_or_else(|| format!("metrics.csv: expected a column {name:?}").into())
}

fn energy_plot<DB: DrawingBackend>(ctx: &Ctx, area: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    let curves = [
        Curve { label: "J (total)".into(), values: column(ctx, "J")?, color: LEADER, dashed: false },
        Curve { label: "V_a (pair potentials)".into(), values: column(ctx, "V_a")?, color: PALETTE[0], dashed: false },
        Curve { label: "V_l (leader potential)".into(), values: column(ctx, "V_l")?, color: PALETTE[1], dashed: false },
        Curve { label: "H (velocity disagreement)".into(), values: column(ctx, "H")?, color: AA, dashed: true },
    ];
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
    linear_plot(ctx, &top, "energy (model units)", &curves)?;
    log_plot(ctx, &bottom, "positive parts (log scale)", &curves, &[])
}

/// Curves against time on a linear scale.
fn linear_plot<DB: DrawingBackend>(ctx: &Ctx, area: &DrawingArea<DB, Shift>, y_desc: &str, curves: &[Curve<'_>]) -> Draw
where
    DB::ErrorType: 'static,
{
    let t = &ctx.d.metric_t;
    let (t0, t1) = time_axis(t);
    let all = curves.iter().flat_map(|c| c.values.iter().copied());
    let (lo, hi) = extent(all).map_or((0.0, 1.0), |(lo, hi)| padded(lo, hi));
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for c in curves {
        let style = c.color.stroke_width(2);
        let mut labelled = false;
        for run in drawable_runs(t.iter().copied().zip(c.values.iter().copied())) {
            let s = if c.dashed {
                chart.draw_series(DashedLineSeries::new(run, 10, 5, style))?
            } else {
                chart.draw_series(LineSeries::new(run, style))?
            };
            if !std::mem::replace(&mut labelled, true) {
                s.label(c.label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
        }
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 16)?;
    Ok(())
}

fn errors_plot<DB: DrawingBackend>(ctx: &Ctx, area: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    let curves = [
        Curve {
            label: "max velocity error max_i |v_i − v_l|".into(),
            values: column(ctx, "max_velocity_error")?,
            color: PALETTE[0],
            dashed: false,
        },
        Curve {
            label: "AA position error max |x_AA − (x_l + c)|".into(),
            values: column(ctx, "aa_position_error")?,
            color: AA,
            dashed: false,
        },
    ];
    let tol = crate::run::CONVERGED_VELOCITY_ERROR;
    log_plot(ctx, area, "error (m/s, m; log scale)", &curves, &[(format!("settling tolerance {tol:e} m/s"), tol)])
}

fn vehicles_plot<DB: DrawingBackend>(ctx: &Ctx, area: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
    let tilt = [Curve {
        label: "largest tilt".into(),
        values: column(ctx, "max_tilt_deg")?,
        color: PALETTE[0],
        dashed: false,
    }];
    linear_plot(ctx, &top, "tilt (degrees)", &tilt)?;
    let saturated = column(ctx, "saturated_vehicles")?;
    let tracking = [
        Curve {
            label: "largest |u_i − dv_i/dt| (commanded − achieved)".into(),
            values: column(ctx, "max_tracking_error")?,
            color: AA,
            dashed: false,
        },
        Curve { label: "vehicles with saturated rotors".into(), values: saturated, color: PALETTE[1], dashed: true },
    ];
    linear_plot(ctx, &bottom, "m/s²; vehicles", &tracking)
}

fn distances_plot<DB: DrawingBackend>(ctx: &Ctx, area: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    let t = &ctx.d.metric_t;
    let (t0, t1) = time_axis(t);
    let pair = column(ctx, "min_pair_distance")?;
    let clearance = ctx.d.metric("min_obstacle_clearance").filter(|_| !ctx.obstacles.is_empty());
    let all = pair.iter().chain(clearance.unwrap_or(&[]).iter()).copied().chain([0.0, ctx.d_safe]);
    let (lo, hi) = extent(all).unwrap_or((0.0, 1.0));
    let (lo, hi) = padded(lo, hi);
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("distance (m)")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    let style = PALETTE[0].stroke_width(2);
    // The clearance is +inf while no obstacle is in range: gaps, not values.
    let mut labelled = false;
    for run in drawable_runs(t.iter().copied().zip(pair.iter().copied())) {
        let s = chart.draw_series(LineSeries::new(run, style))?;
        if !std::mem::replace(&mut labelled, true) {
            s.label("min pair distance min |x_i − x_j|")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    if let Some(c) = clearance {
        let style = RING.stroke_width(2);
        let mut labelled = false;
        for run in drawable_runs(t.iter().copied().zip(c.iter().copied())) {
            let s = chart.draw_series(LineSeries::new(run, style))?;
            if !std::mem::replace(&mut labelled, true) {
                s.label("min obstacle clearance |x_i − q_o| − r_crit")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            }
        }
        let style = AA.stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(vec![(t0, 0.0), (t1, 0.0)], 6, 6, style))?
            .label("critical ring (clearance 0)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 8, y)], style));
    }
    let style = LEADER.stroke_width(2);
    chart
        .draw_series(DashedLineSeries::new(vec![(t0, ctx.d_safe), (t1, ctx.d_safe)], 10, 6, style))?
        .label(format!("d_safe = {} m", ctx.d_safe))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 10, y)], style));
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 16)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_runs_split_at_non_positive_values() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let v = [1.0, 2.0, 0.0, -1.0, 3.0, f64::INFINITY];
        assert_eq!(positive_runs(&t, &v), vec![vec![(0.0, 1.0), (1.0, 2.0)], vec![(4.0, 3.0)]]);
        // A time that cannot be placed on the axis breaks the run too.
        let t = [0.0, 1.0, f64::NAN, 3.0, 1e305, 5.0];
        let v = [1.0; 6];
        assert_eq!(positive_runs(&t, &v), vec![vec![(0.0, 1.0), (1.0, 1.0)], vec![(3.0, 1.0)], vec![(5.0, 1.0)]]);
    }

    #[test]
    fn thin_keeps_points_two_pixels_apart_and_the_last() {
        let pts = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (2.0, 0.0), (2.5, 0.0), (3.0, 0.0), (3.2, 0.0)];
        // 1 unit = 1 px: kept 0, 2 (2 px from 0), then 3.2 as the last point.
        let kept = thin(pts.into_iter(), |&(x, y)| (x as i32, y as i32));
        assert_eq!(kept, vec![(0.0, 0.0), (2.0, 0.0), (3.2, 0.0)]);
    }

    #[test]
    fn wrap_breaks_at_spaces_within_the_width() {
        assert_eq!(wrap("aa bb cc dd", 5), ["aa bb", "cc dd"]);
        assert_eq!(wrap("a verylongword b", 4), ["a", "verylongword", "b"]);
        assert_eq!(wrap("", 4), [""]);
    }

    #[test]
    fn padded_axes_have_a_span_f64_resolves() {
        for (lo, hi) in [(0.0, 0.0), (1e300, 1e300), (-1e300, 1e300), (3e38, 3e38), (1e10, 1e10 + 1e-7)] {
            let (a, b) = padded(lo, hi);
            assert!(a.is_finite() && b.is_finite() && a < lo.min(hi) && b > hi.max(lo), "{lo} {hi}: {a} {b}");
            assert!((b - a) > 1e-7 * b.abs().max(a.abs()), "{lo} {hi}: {a} {b}");
        }
        assert_eq!(extent([f64::NAN, 2.0, f64::INFINITY, -1e301, 1e300, -3.0]), Some((-3.0, 1e300)));
        assert_eq!(extent([f64::NAN]), None);
        assert_eq!(time_axis(&[2.0, 2.0]), padded(2.0, 2.0));
        assert_eq!(time_axis(&[]), (0.0, 1.0));
    }

    #[test]
    fn circle_is_closed_and_on_the_radius() {
        let c = circle(1.0, -2.0, 3.0);
        assert_eq!(c.first().unwrap(), &(4.0, -2.0));
        let (x, y) = *c.last().unwrap();
        assert!((x - 4.0).abs() < 1e-12 && (y + 2.0).abs() < 1e-12);
        assert!(c.iter().all(|(x, y)| (((x - 1.0).powi(2) + (y + 2.0).powi(2)).sqrt() - 3.0).abs() < 1e-12));
    }
}
