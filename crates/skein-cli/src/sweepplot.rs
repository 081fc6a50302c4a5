//! # Sweep plots
//!
//! `skein plot DIR` on a sweep folder (`skein sweep`'s `sweep.json`) draws
//! the final figures of every run against the swept value: the final
//! velocity error `max_i |v_i − v_l|` and the final AA position error (log
//! axes, the settling tolerance 1e-2 dashed), the largest final formation
//! error over the alliances (log axis) and the smallest pair
//! distance over the run. With several seeds every run is a dot and the
//! line joins the medians. Runs that failed or are missing a figure are
//! left out and counted in the title. Written as `plots/sweep.png` and
//! `plots/sweep.svg`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use crate::plot::{FONT, register_fonts};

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
            value.as_f64().expect("a number")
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
    Ok(Sweep { param: param.to_string(), name, rows: out, left_out })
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
    let root = root.titled(&title, (FONT, 26))?;
    for (k, area) in root.split_evenly((2, 2)).iter().enumerate() {
        panel(s, k, area)?;
    }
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
    let points: Vec<(f64, f64)> =
        s.rows.iter().filter_map(|r| r.1[k].map(|y| (r.0, y))).filter(|p| !log || p.1 > 0.0).collect();
    let (x0, x1) = s.rows.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| (a.min(r.0), b.max(r.0)));
    let pad = if x1 > x0 { 0.03 * (x1 - x0) } else { 0.5 };
    let (x0, x1) = (x0 - pad, x1 + pad);
    let (mut lo, mut hi) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let tolerance = k < 2;
    if tolerance {
        lo = lo.min(TOLERANCE);
        hi = hi.max(TOLERANCE);
    }
    if !lo.is_finite() {
        (lo, hi) = (1e-3, 1.0);
    }
    let medians = medians(s, k);
    let builder = |area| {
        let mut b = ChartBuilder::on(area);
        b.margin(20).x_label_area_size(50).y_label_area_size(85);
        b
    };
    let dot = PALETTE_DOT.mix(0.5).filled();
    let line = PALETTE_LINE.stroke_width(2);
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
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, dot)))?;
        chart.draw_series(LineSeries::new(medians.into_iter().filter(|p| p.1 > 0.0), line))?;
        if tolerance {
            chart.draw_series(DashedLineSeries::new(
                vec![(x0, TOLERANCE), (x1, TOLERANCE)],
                8,
                6,
                RGBColor(214, 39, 40).stroke_width(1),
            ))?;
        }
    } else {
        let span = (hi - lo).max(1e-9);
        let mut chart = builder(area).build_cartesian_2d(x0..x1, (lo - 0.1 * span).max(0.0)..hi + 0.1 * span)?;
        chart
            .configure_mesh()
            .x_desc(s.param.as_str())
            .y_desc(label)
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, dot)))?;
        chart.draw_series(LineSeries::new(medians, line))?;
    }
    Ok(())
}

const PALETTE_DOT: RGBColor = RGBColor(31, 119, 180);
const PALETTE_LINE: RGBColor = RGBColor(44, 62, 80);
