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
//! - `energy`: `J = V_a + V_l + H` and its parts against time (MODEL.md §7),
//!   on a log scale (non-positive values leave a gap).
//! - `errors`: `max_i |v_i − v_l|` and `max_a |x_AA − (x_l + c_a)|` against
//!   time (log scale) with the settling tolerance
//!   [`crate::run::CONVERGED_VELOCITY_ERROR`].
//! - `distances`: `min_{i<j} |x_i − x_j|` and `min_{i,o} |x_i − c_o| − r_crit,o`
//!   against time, with `d_safe` and the critical ring (clearance 0).
//!
//! Above [`LARGE_SWARM`] agents one line per agent is unreadable: the
//! trajectory plot draws [`SAMPLED_PATHS`] sampled paths (every AA, then
//! evenly spaced ids) and the end point of every agent, and the time plots
//! draw the min–max envelope over the agents as a band with its mean.
//!
//! Text is drawn with DejaVu Sans embedded in the binary (through
//! `ab_glyph`), so plots render on a machine with no system fonts.

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::rundata::RunData;
use crate::scenario::{ObstacleSection, TopologyModeKey};

/// Above this many agents, plots sample paths and draw envelope bands.
pub const LARGE_SWARM: usize = 200;

/// Paths drawn in the trajectory plot of a large swarm.
pub const SAMPLED_PATHS: usize = 100;

/// Output samples kept for plotting (the rest is decimated in time).
pub const PLOT_FRAMES: usize = 2000;

/// The figures, in the order they are written.
pub const FIGURES: [&str; 6] = ["trajectories", "positions", "velocities", "energy", "errors", "distances"];

/// Font family name under which DejaVu Sans is registered.
pub(crate) const FONT: &str = "sans-serif";

const LEADER: RGBColor = RGBColor(0, 0, 0);
const AA: RGBColor = RGBColor(214, 39, 40);
const EDGE: RGBColor = RGBColor(110, 110, 110);
const RING: RGBColor = RGBColor(230, 120, 0);
/// Colours of followers (by alliance) and of agents in the time plots.
const PALETTE: [RGBColor; 9] = [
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
    /// Alliance index of agent `i` (1-based id → `alliance[i - 1]`).
    alliance: Vec<usize>,
    /// Communication edges of the final formation (1-based ids).
    edges: Vec<[usize; 2]>,
    obstacles: Vec<ObstacleSection>,
    d_safe: f64,
    /// Agents drawn one line each (1-based ids).
    shown: Vec<usize>,
}

impl Ctx {
    fn new(d: RunData) -> Result<Self> {
        let s = &d.scenario;
        let mut alliance = vec![0; d.n];
        for (a, al) in s.alliances.iter().enumerate() {
            for &m in &al.members {
                if (1..=d.n).contains(&m) {
                    alliance[m - 1] = a;
                }
            }
        }
        let edges = final_edges(&d)?;
        let shown = if d.n <= LARGE_SWARM {
            (1..=d.n).collect()
        } else {
            let mut v: Vec<usize> = (1..=d.n).filter(|&i| d.is_aa(i)).take(SAMPLED_PATHS / 2).collect();
            let rest = SAMPLED_PATHS - v.len();
            v.extend((0..rest).map(|k| 1 + k * d.n / rest).filter(|i| !d.is_aa(*i)));
            v.sort_unstable();
            v.dedup();
            v
        };
        Ok(Self { obstacles: s.obstacles.clone(), d_safe: s.potential.d_safe, alliance, edges, shown, d })
    }

    fn large(&self) -> bool {
        self.d.n > LARGE_SWARM
    }

    fn color(&self, i: usize) -> RGBColor {
        if self.d.is_aa(i) { AA } else { PALETTE[self.alliance[i - 1] % PALETTE.len()] }
    }

    fn last(&self) -> usize {
        self.d.frames() - 1
    }
}

/// The final formation's edges: the fixed list, or the proximity graph
/// re-sampled on the last positions.
fn final_edges(d: &RunData) -> Result<Vec<[usize; 2]>> {
    let s = &d.scenario;
    match s.topology.mode {
        TopologyModeKey::Fixed => {
            Ok(s.topology.edges.clone().unwrap_or_default().iter().map(|&[i, j]| [i, j]).collect())
        }
        TopologyModeKey::Proximity => match d.dim {
            2 => proximity_edges::<2>(d),
            _ => proximity_edges::<3>(d),
        },
    }
}

/// The proximity graph `r_nb` sampled on frame `f`'s positions (1-based ids).
pub(crate) fn proximity_edges_at<const D: usize>(
    model: &mut skein_core::Model<D>,
    d: &RunData,
    f: usize,
) -> Vec<[usize; 2]> {
    let mut y = vec![0.0; 2 * d.n * D];
    for i in 0..d.n {
        for (k, &v) in d.position(f, i + 1).iter().enumerate() {
            y[i * D + k] = v as f64;
        }
    }
    model.resample_topology(&y);
    model.topology.active_edges().map(|[i, j]| [i as usize + 1, j as usize + 1]).collect()
}

fn proximity_edges<const D: usize>(d: &RunData) -> Result<Vec<[usize; 2]>> {
    let mut model = d.scenario.build::<D>()?.model;
    Ok(proximity_edges_at(&mut model, d, d.frames() - 1))
}

/// Writes every figure of the run in `dir` into `dir/plots/`; returns the
/// files written (PNG then SVG of each figure).
pub fn plot(dir: &Path) -> Result<Vec<PathBuf>> {
    if dir.join("sweep.json").is_file() {
        return crate::sweepplot::plot_sweep(dir);
    }
    register_fonts();
    let ctx = Ctx::new(RunData::read(dir, PLOT_FRAMES)?)?;
    let out = dir.join("plots");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    for name in FIGURES {
        let size = figure_size(name, ctx.d.dim);
        let png = out.join(format!("{name}.png"));
        {
            let root = BitMapBackend::new(&png, size).into_drawing_area();
            draw(name, &ctx, &root).map_err(|e| anyhow!("drawing {}: {e}", png.display()))?;
            root.present().map_err(|e| anyhow!("writing {}: {e}", png.display()))?;
        }
        files.push(png);
        let svg = out.join(format!("{name}.svg"));
        {
            let root = SVGBackend::new(&svg, size).into_drawing_area();
            draw(name, &ctx, &root).map_err(|e| anyhow!("drawing {}: {e}", svg.display()))?;
            root.present().map_err(|e| anyhow!("writing {}: {e}", svg.display()))?;
        }
        files.push(svg);
    }
    Ok(files)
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

fn draw<DB: DrawingBackend>(name: &str, ctx: &Ctx, root: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let title = format!("{} — {}", figure_title(name), ctx.d.scenario.name);
    let area = root.titled(&title, (FONT, 30).into_font().style(FontStyle::Bold))?;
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
        _ => distances_plot(ctx, &area)?,
    }
    Ok(())
}

fn figure_title(name: &str) -> &'static str {
    match name {
        "trajectories" => "Trajectories",
        "positions" => "Positions",
        "velocities" => "Velocities",
        "energy" => "Energy J = V_a + V_l + H",
        "errors" => "Consensus errors",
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

/// `[lo, hi]` padded by 5 % (1 when the span is 0).
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 1.0 };
    (lo - pad, hi + pad)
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
    // Bounding box of everything drawn, then widened to equal axis scales.
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let mut grow = |(x, y): (f64, f64)| {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    };
    for f in 0..d.frames() {
        grow(p(f, 0));
        for &i in &ctx.shown {
            grow(p(f, i));
        }
    }
    for i in 1..=d.n {
        grow(p(ctx.last(), i));
    }
    for o in &ctx.obstacles {
        obstacle_extent(o, d.dim, a, b).into_iter().for_each(&mut grow);
    }
    let (mut x0, mut x1) = padded(x0, x1);
    let (mut y0, mut y1) = padded(y0, y1);
    let (label_x, label_y, margin) = (60u32, 80u32, 20u32);
    let (w, h) = area.dim_in_pixel();
    let (pw, ph) = ((w - label_y - 2 * margin) as f64, (h - label_x - 2 * margin - 40) as f64);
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
    if !ctx.edges.is_empty() {
        let last = ctx.last();
        chart
            .draw_series(ctx.edges.iter().map(|&[i, j]| PathElement::new(vec![p(last, i), p(last, j)], edge_style)))?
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
        let path = thin((0..d.frames()).map(|f| p(f, i)), |q| chart.backend_coord(q));
        let s = chart.draw_series(LineSeries::new(path, style))?;
        if d.is_aa(i) && !aa_labelled {
            aa_labelled = true;
            s.label("active agent (AA)").legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        } else if !d.is_aa(i) && !follower_labelled {
            follower_labelled = true;
            let label = if ctx.large() {
                format!("follower ({} of {} paths shown)", ctx.shown.len(), d.n)
            } else {
                "follower".to_string()
            };
            s.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    let leader_style = LEADER.stroke_width(2);
    chart
        .draw_series(DashedLineSeries::new((0..d.frames()).map(|f| p(f, 0)), 10, 6, leader_style))?
        .label("virtual leader")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 10, y)], leader_style));

    let r = if ctx.large() { 2 } else { 5 };
    chart
        .draw_series(ctx.shown.iter().map(|&i| Circle::new(p(0, i), r, ctx.color(i).stroke_width(2))))?
        .label("start")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
    chart
        .draw_series((1..=d.n).map(|i| Circle::new(p(ctx.last(), i), r, ctx.color(i).filled())))?
        .label("end")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    chart.draw_series(std::iter::once(TriangleMarker::new(p(0, 0), 8, LEADER.stroke_width(2))))?;
    chart.draw_series(std::iter::once(TriangleMarker::new(p(ctx.last(), 0), 8, LEADER.filled())))?;

    // The final formation is often a few pixels across: an inset shows it,
    // in the plot corner that the paths cross least.
    let last = ctx.last();
    let (mut f0, mut f1, mut g0, mut g1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..=d.n {
        let (x, y) = p(last, i);
        (f0, f1, g0, g1) = (f0.min(x), f1.max(x), g0.min(y), g1.max(y));
    }
    let extent = (f1 - f0).max(g1 - g0);
    if !ctx.large() && extent < 0.15 * (x1 - x0) {
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let base = area.get_base_pixel();
        let side = ((xr.end - xr.start).min(yr.end - yr.start) as f64 * 0.32) as i32;
        let corners = [
            (xr.start + 10, yr.start + 10),
            (xr.end - side - 10, yr.start + 10),
            (xr.start + 10, yr.end - side - 10),
            (xr.end - side - 10, yr.end - side - 10),
        ];
        let crowd = |&(cx, cy): &(i32, i32)| {
            let mut count = 0;
            for f in 0..d.frames() {
                for body in std::iter::once(0).chain(ctx.shown.iter().copied()) {
                    let (px, py) = chart.backend_coord(&p(f, body));
                    if px >= cx && px <= cx + side && py >= cy && py <= cy + side {
                        count += 1;
                    }
                }
            }
            count
        };
        // The legend sits in the upper-left corner of the first panel.
        let free = corners.iter().enumerate().filter(|(k, _)| !(legend && *k == 0)).min_by_key(|(_, c)| crowd(c));
        if let Some((_, &(cx, cy))) = free {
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
    let half = 0.6 * (x1 - x0).max(y1 - y0).max(1e-3);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    area.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(area)
        .caption(format!("final formation, t = {:.4} s", d.t[last]), (FONT, 15))
        .margin(6)
        .x_label_area_size(28)
        .y_label_area_size(44)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)?;
    chart.configure_mesh().disable_mesh().x_labels(4).y_labels(4).label_style((FONT, 12)).draw()?;
    chart.draw_series(ctx.edges.iter().map(|&[i, j]| PathElement::new(vec![p(i), p(j)], EDGE.stroke_width(2))))?;
    chart.draw_series((1..=d.n).map(|i| Circle::new(p(i), 5, ctx.color(i).filled())))?;
    chart.draw_series(std::iter::once(TriangleMarker::new(p(0), 7, LEADER.filled())))?;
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
    let (t0, t1) = (d.t[0], *d.t.last().unwrap_or(&1.0));
    let panels = area.split_evenly((d.dim, 1));
    for (k, panel) in panels.iter().enumerate() {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for f in 0..d.frames() {
            for body in 0..=d.n {
                lo = lo.min(value(f, body, k));
                hi = hi.max(value(f, body, k));
            }
        }
        let (lo, hi) = padded(lo, hi);
        let (sym, unit) = if velocity { (format!("v_{}", AXIS[k]), "m/s") } else { (AXIS[k].to_string(), "m") };
        let mut chart = ChartBuilder::on(panel)
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1.max(t0 + 1e-9), lo..hi)?;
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
            let band = |f: usize| {
                let vals = (1..=d.n).map(|i| value(f, i, k));
                let (mut mn, mut mx, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
                for v in vals {
                    mn = mn.min(v);
                    mx = mx.max(v);
                    sum += v;
                }
                (mn, mx, sum / d.n as f64)
            };
            let bands: Vec<(f64, f64, f64)> = (0..d.frames()).map(band).collect();
            let mut poly: Vec<(f64, f64)> = times().zip(&bands).map(|(t, b)| (t, b.1)).collect();
            poly.extend(times().zip(&bands).rev().map(|(t, b)| (t, b.0)));
            let fill = PALETTE[0].mix(0.3).filled();
            chart
                .draw_series(std::iter::once(Polygon::new(poly, fill)))?
                .label(format!("min–max over {} agents", d.n))
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], fill));
            let mean = PALETTE[0].stroke_width(2);
            chart
                .draw_series(LineSeries::new(times().zip(&bands).map(|(t, b)| (t, b.2)), mean))?
                .label("mean over agents")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], mean));
        } else {
            for i in 1..=d.n {
                let c = if d.n <= PALETTE.len() { PALETTE[(i - 1) % PALETTE.len()] } else { ctx.color(i) };
                let style = c.stroke_width(2);
                let s =
                    chart.draw_series(LineSeries::new(times().zip(0..).map(|(t, f)| (t, value(f, i, k))), style))?;
                if d.n <= 10 {
                    let label = if d.is_aa(i) { format!("agent {i} (AA)") } else { format!("agent {i}") };
                    s.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                }
            }
        }
        let leader = LEADER.stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(times().zip(0..).map(|(t, f)| (t, value(f, 0, k))), 10, 6, leader))?
            .label("virtual leader")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 10, y)], leader));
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

/// Runs of consecutive positive, finite values (gaps where a log scale
/// cannot show them).
fn positive_runs<'a>(t: &'a [f64], v: &'a [f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (&t, &v) in t.iter().zip(v) {
        if v > 0.0 && v.is_finite() {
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
    let t = &ctx.d.t;
    let (t0, t1) = (t[0], *t.last().unwrap_or(&1.0));
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in curves.iter().flat_map(|c| c.values.iter()).chain(refs.iter().map(|r| &r.1)) {
        if *v > 0.0 && v.is_finite() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (1e-3, 1.0);
    }
    let (lo, hi) = (lo / 2.0, hi * 2.0);
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1.max(t0 + 1e-9), (lo..hi).log_scale())?;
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
    let t = &ctx.d.t;
    let (t0, t1) = (t[0], *t.last().unwrap_or(&1.0));
    let finite = curves.iter().flat_map(|c| c.values.iter()).filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let (lo, hi) = if lo.is_finite() { padded(lo, hi) } else { (0.0, 1.0) };
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1.max(t0 + 1e-9), lo..hi)?;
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
        let points: Vec<(f64, f64)> =
            t.iter().zip(c.values).filter(|(_, v)| v.is_finite()).map(|(&t, &v)| (t, v)).collect();
        let s = if c.dashed {
            chart.draw_series(DashedLineSeries::new(points, 10, 5, style))?
        } else {
            chart.draw_series(LineSeries::new(points, style))?
        };
        s.label(c.label.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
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

fn distances_plot<DB: DrawingBackend>(ctx: &Ctx, area: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    let t = &ctx.d.t;
    let (t0, t1) = (t[0], *t.last().unwrap_or(&1.0));
    let pair = column(ctx, "min_pair_distance")?;
    let clearance = ctx.d.metric("min_obstacle_clearance").filter(|_| !ctx.obstacles.is_empty());
    let finite = |v: &&f64| v.is_finite();
    let all = pair.iter().chain(clearance.unwrap_or(&[]).iter()).filter(finite);
    let (lo, hi) = all.fold((0.0f64.min(ctx.d_safe), ctx.d_safe), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let (lo, hi) = padded(lo, hi);
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1.max(t0 + 1e-9), lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("distance (m)")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    let style = PALETTE[0].stroke_width(2);
    let points =
        |v: &[f64]| t.iter().zip(v.to_vec()).filter(|(_, v)| v.is_finite()).map(|(&t, v)| (t, v)).collect::<Vec<_>>();
    chart
        .draw_series(LineSeries::new(points(pair), style))?
        .label("min pair distance min |x_i − x_j|")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    if let Some(c) = clearance {
        let style = RING.stroke_width(2);
        chart
            .draw_series(LineSeries::new(points(c), style))?
            .label("min obstacle clearance |x_i − q_o| − r_crit")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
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
    }

    #[test]
    fn thin_keeps_points_two_pixels_apart_and_the_last() {
        let pts = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (2.0, 0.0), (2.5, 0.0), (3.0, 0.0), (3.2, 0.0)];
        // 1 unit = 1 px: kept 0, 2 (2 px from 0), then 3.2 as the last point.
        let kept = thin(pts.into_iter(), |&(x, y)| (x as i32, y as i32));
        assert_eq!(kept, vec![(0.0, 0.0), (2.0, 0.0), (3.2, 0.0)]);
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
