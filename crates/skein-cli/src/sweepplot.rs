//! # Sweep plots
//!
//! `skein plot DIR` on a sweep folder (`skein sweep`'s `sweep.json`) draws
//! the final figures of every run against the swept value: the final
//! velocity error `max_i |v_i − v_l|` and the final AA position error (log
//! axes, the settling tolerance 1e-2 dashed), the largest final formation
//! error over the alliances (log axis) and the smallest pair
//! distance over the run. With several seeds every run is a dot and the
//! line joins the medians; a legend names the dots, the median line and
//! the tolerance line. Runs that failed or are missing a figure are left
//! out and counted in the title; values that cannot be drawn (see
//! [`crate::plot::DRAWABLE`]) are left out and said under it. Written as
//! `plots/sweep.png` and `plots/sweep.svg`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use crate::plot::{FONT, drawable, extent, log_drawable, padded, register_fonts, titled};

/// Pixel size of the sweep figure.
pub const SWEEP_FIGURE: (u32, u32) = (1400, 1000);

/// One panel: the `sweep.json` row field, its axis label, log scale or not.
const PANELS: [(&str, &str, bool); 4] = [
    ("final_max_velocity_error", "final max |v_i − v_l|", true),
    ("final_aa_position_error", "final AA position error", true),
    ("final_formation_error_max", "final formation error (max over alliances)", true),
    ("min_pair_distance", "min pair distance over the run", false),
];

/// The settling tolerance drawn on the error panels.
const TOLERANCE: f64 = 1e-2;

struct Sweep {
    param: String,
    name: String,
    /// Per run: value, and per panel its figure (None: failed or null).
    rows: Vec<(f64, [Option<f64>; 4])>,
    left_out: usize,
    /// What cannot be drawn, one sentence each.
    notes: Vec<String>,
}

fn read(dir: &Path) -> Result<Sweep> {
    let path = dir.join("sweep.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let v: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let param = v["param"].as_str().with_context(|| format!("{}: expected a string `param`", path.display()))?;
    // The scenario's origin: `preset NAME` or a path, of which the file name is enough.
    let origin = v["scenario"].as_str().unwrap_or("sweep");
    let name = origin.rsplit('/').next().unwrap_or(origin).to_string();
    let Some(rows) = v["rows"].as_array() else { bail!("{}: expected an array `rows`", path.display()) };
    let values: Vec<&Value> = rows.iter().map(|r| &r["value"]).collect();
    // Numbers are plotted at their value, anything else at its position in the list.
    let numeric = values.iter().all(|x| x.is_number());
    let mut labels: Vec<String> = Vec::new();
    let mut out = Vec::new();
    let mut left_out = 0;
    for (r, value) in rows.iter().zip(values) {
        let x = if numeric {
            value.as_f64().unwrap_or(f64::NAN)
        } else {
            let s = value.to_string();
            match labels.iter().position(|l| *l == s) {
                Some(k) => k as f64,
                None => {
                    labels.push(s);
                    (labels.len() - 1) as f64
                }
            }
        };
        let ok = r["status"].as_str() == Some("ok");
        let figures = PANELS.map(|(key, _, _)| r[key].as_f64().filter(|_| ok));
        if !ok {
            left_out += 1;
        }
        out.push((x, figures));
    }
    if out.is_empty() {
        bail!("{}: the sweep has no rows", path.display());
    }
    let mut notes = Vec::new();
    let far = out.iter().filter(|r| !drawable(r.0)).count();
    if far > 0 {
        notes.push(format!("{far} runs at values beyond ±{:e}: not drawn", crate::plot::DRAWABLE));
    }
    for (k, (key, _, log)) in PANELS.iter().enumerate() {
        let fits = |y: f64| if *log { log_drawable(y) } else { drawable(y) };
        let bad = out.iter().filter(|r| r.1[k].is_some_and(|y| !fits(y))).count();
        if bad > 0 {
            let what = if *log { "not positive or out of range on a log axis" } else { "out of range" };
            notes.push(format!("{key}: {bad} values {what}: not drawn"));
        }
    }
    Ok(Sweep { param: param.to_string(), name, rows: out, left_out, notes })
}

/// Draws `DIR/plots/sweep.{png,svg}` from `DIR/sweep.json`.
pub fn plot_sweep(dir: &Path) -> Result<Vec<PathBuf>> {
    register_fonts();
    let sweep = read(dir)?;
    let out = dir.join("plots");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let png = out.join("sweep.png");
    {
        let root = BitMapBackend::new(&png, SWEEP_FIGURE).into_drawing_area();
        draw(&sweep, &root).map_err(|e| anyhow!("drawing {}: {e}", png.display()))?;
        root.present().map_err(|e| anyhow!("writing {}: {e}", png.display()))?;
    }
    let svg = out.join("sweep.svg");
    {
        let root = SVGBackend::new(&svg, SWEEP_FIGURE).into_drawing_area();
        draw(&sweep, &root).map_err(|e| anyhow!("drawing {}: {e}", svg.display()))?;
        root.present().map_err(|e| anyhow!("writing {}: {e}", svg.display()))?;
    }
    Ok(vec![png, svg])
}

type Draw = std::result::Result<(), Box<dyn std::error::Error>>;

fn draw<DB: DrawingBackend>(s: &Sweep, root: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let mut title = format!("{}: sweep over {}", s.name, s.param);
    if s.left_out > 0 {
        title.push_str(&format!(" ({} failed runs left out)", s.left_out));
    }
    let root = titled(root, &title, &s.notes)?;
    let (w, h) = root.dim_in_pixel();
    legend(&root)?;
    let root = root.shrink((0, LEGEND_STRIP), (w, h.saturating_sub(LEGEND_STRIP)));
    for (k, area) in root.split_evenly((2, 2)).iter().enumerate() {
        panel(s, k, area)?;
    }
    Ok(())
}

/// Height of the legend strip above the panels.
const LEGEND_STRIP: u32 = 30;

/// One legend for all panels, in a strip above them (per-panel legends
/// would hide dots): a run's dot, the median line, the tolerance line.
fn legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    let font = TextStyle::from((FONT, 16).into_font());
    let (w, _) = area.dim_in_pixel();
    let x = w as i32 / 2 - 420;
    let y = 12;
    area.draw(&Circle::new((x, y), 4, PALETTE_DOT.mix(0.6).filled()))?;
    area.draw_text("a run", &font, (x + 12, y - 8))?;
    let x = x + 110;
    area.draw(&PathElement::new(vec![(x, y), (x + 30, y)], PALETTE_LINE.stroke_width(2)))?;
    area.draw_text("median of the runs per value", &font, (x + 38, y - 8))?;
    let x = x + 310;
    for k in 0..3 {
        let x0 = x + k * 12;
        area.draw(&PathElement::new(vec![(x0, y), (x0 + 7, y)], TOLERANCE_COLOR.stroke_width(2)))?;
    }
    area.draw_text(&format!("settling tolerance {TOLERANCE:e} (error panels)"), &font, (x + 44, y - 8))?;
    Ok(())
}

/// The medians of the figures of panel `k` per distinct value, in value order.
fn medians(s: &Sweep, k: usize) -> Vec<(f64, f64)> {
    let mut xs: Vec<f64> = s.rows.iter().map(|r| r.0).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    xs.into_iter()
        .filter_map(|x| {
            let mut v: Vec<f64> = s.rows.iter().filter(|r| r.0 == x).filter_map(|r| r.1[k]).collect();
            if v.is_empty() {
                return None;
            }
            v.sort_by(f64::total_cmp);
            let m = v.len() / 2;
            Some((x, if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) }))
        })
        .collect()
}

fn panel<DB: DrawingBackend>(s: &Sweep, k: usize, area: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    let (_, label, log) = PANELS[k];
    let fits = |y: f64| if log { log_drawable(y) } else { drawable(y) };
    let points: Vec<(f64, f64)> =
        s.rows.iter().filter_map(|r| r.1[k].map(|y| (r.0, y))).filter(|p| drawable(p.0) && fits(p.1)).collect();
    let (x0, x1) = padded_x(extent(s.rows.iter().map(|r| r.0)).unwrap_or((0.0, 1.0)));
    let tolerance = k < 2;
    let ys = points.iter().map(|p| p.1).chain(tolerance.then_some(TOLERANCE));
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
    let (lo, hi) = if lo <= hi {
        (lo, hi)
    } else if log {
        (1e-3, 1.0)
    } else {
        (0.0, 1.0)
    };
    let medians: Vec<(f64, f64)> = medians(s, k).into_iter().filter(|p| drawable(p.0) && fits(p.1)).collect();
    let builder = |area| {
        let mut b = ChartBuilder::on(area);
        b.margin(20).x_label_area_size(50).y_label_area_size(85);
        b
    };
    let dot = PALETTE_DOT.mix(0.5).filled();
    let line = PALETTE_LINE.stroke_width(2);
    let tol = TOLERANCE_COLOR.stroke_width(1);
    macro_rules! series {
        ($chart:ident) => {{
            $chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, dot)))?;
            $chart.draw_series(LineSeries::new(medians, line))?;
            if tolerance {
                $chart.draw_series(DashedLineSeries::new(vec![(x0, TOLERANCE), (x1, TOLERANCE)], 8, 6, tol))?;
            }
        }};
    }
    if log {
        let mut chart = builder(area).build_cartesian_2d(x0..x1, (lo / 2.0..hi * 2.0).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(s.param.as_str())
            .y_desc(label)
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        series!(chart);
    } else {
        let (y0, y1) = padded(lo, hi);
        let y0 = if lo >= 0.0 { y0.max(0.0) } else { y0 };
        let mut chart = builder(area).build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(s.param.as_str())
            .y_desc(label)
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        series!(chart);
    }
    Ok(())
}

/// The swept values' axis: padded by 3 % of the span (0.5 around a single value).
fn padded_x((x0, x1): (f64, f64)) -> (f64, f64) {
    let pad = if x1 > x0 { 0.03 * (x1 - x0) } else { 0.5 };
    let pad = pad.max(1e-6 * x0.abs().max(x1.abs()));
    (x0 - pad, x1 + pad)
}

const PALETTE_DOT: RGBColor = RGBColor(31, 119, 180);
const PALETTE_LINE: RGBColor = RGBColor(44, 62, 80);
const TOLERANCE_COLOR: RGBColor = RGBColor(214, 39, 40);
