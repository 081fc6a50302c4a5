//! # Tune plots
//!
//! `skein plot DIR` on a tune folder (`skein tune`'s `tune.json`) draws the
//! objective of every feasible evaluation against the evaluation's number
//! (a dot each, log axis), the best so far as a line and the baseline's
//! training objective dashed; infeasible evaluations are counted in the
//! title. Written as `plots/objective.png` and `plots/objective.svg`; the
//! best run's figures (its errors among them) are `skein plot` of `best/`,
//! drawn with them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use crate::plot::{FONT, log_drawable, register_fonts, titled};

/// Pixel size of the objective figure.
pub const OBJECTIVE_FIGURE: (u32, u32) = (1200, 800);

struct Objective {
    name: String,
    /// (evaluation number, objective) of the feasible evaluations.
    feasible: Vec<(f64, f64)>,
    infeasible: usize,
    evaluations: usize,
    baseline: Option<f64>,
}

fn read(dir: &Path) -> Result<Objective> {
    let json = dir.join("tune.json");
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(&json).with_context(|| format!("reading {}", json.display()))?)
            .with_context(|| format!("{}: not JSON", json.display()))?;
    let csv = dir.join("tune.csv");
    let text = std::fs::read_to_string(&csv).with_context(|| format!("reading {}", csv.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let column = |name: &str| {
        header.iter().position(|h| *h == name).ok_or_else(|| anyhow!("{}: no column {name}", csv.display()))
    };
    let (obj, feas) = (column("objective")?, column("feasible")?);
    let (mut feasible, mut infeasible, mut evaluations) = (Vec::new(), 0, 0);
    for line in lines {
        // The columns up to `feasible` hold numbers only, never quoted commas.
        let f: Vec<&str> = line.split(',').collect();
        evaluations += 1;
        match (f.get(feas), f.get(obj).and_then(|x| x.parse::<f64>().ok())) {
            (Some(&"true"), Some(y)) => feasible.push((evaluations as f64, y)),
            _ => infeasible += 1,
        }
    }
    let baseline = v["baseline"]["train"]["objective"].as_f64().filter(|_| v["baseline"]["train"]["feasible"] == true);
    Ok(Objective {
        name: v["name"].as_str().unwrap_or("tune").to_string(),
        feasible,
        infeasible,
        evaluations,
        baseline,
    })
}

/// Draws `DIR/plots/objective.{png,svg}` from `DIR/tune.json` and `DIR/tune.csv`.
pub fn plot_objective(dir: &Path) -> Result<Vec<PathBuf>> {
    register_fonts();
    let o = read(dir)?;
    let out = dir.join("plots");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let png = out.join("objective.png");
    {
        let root = BitMapBackend::new(&png, OBJECTIVE_FIGURE).into_drawing_area();
        draw(&o, &root).map_err(|e| anyhow!("drawing {}: {e}", png.display()))?;
        root.present().map_err(|e| anyhow!("writing {}: {e}", png.display()))?;
    }
    let svg = out.join("objective.svg");
    {
        let root = SVGBackend::new(&svg, OBJECTIVE_FIGURE).into_drawing_area();
        draw(&o, &root).map_err(|e| anyhow!("drawing {}: {e}", svg.display()))?;
        root.present().map_err(|e| anyhow!("writing {}: {e}", svg.display()))?;
    }
    Ok(vec![png, svg])
}

/// `skein plot` of a tune folder: the objective figure, then the best run's figures.
pub fn plot_tune(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = plot_objective(dir)?;
    let best = dir.join("best");
    if best.join("summary.json").is_file() {
        files.extend(crate::plot::plot(&best)?);
    }
    Ok(files)
}

type Draw = std::result::Result<(), Box<dyn std::error::Error>>;

fn draw<DB: DrawingBackend>(o: &Objective, root: &DrawingArea<DB, Shift>) -> Draw
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let title = format!(
        "{}: tuning objective over {} evaluations ({} infeasible, not drawn)",
        o.name, o.evaluations, o.infeasible
    );
    let area = titled(root, &title, &[])?;
    let points: Vec<(f64, f64)> = o.feasible.iter().copied().filter(|p| log_drawable(p.1)).collect();
    let mut best = Vec::new();
    for &(x, y) in &points {
        let b = best.last().map_or(y, |&(_, b): &(f64, f64)| b.min(y));
        best.push((x, b));
    }
    let ys = points.iter().map(|p| p.1).chain(o.baseline.filter(|b| log_drawable(*b)));
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
    let (lo, hi) = if lo <= hi { (lo / 1.5, hi * 1.5) } else { (0.1, 10.0) };
    let x1 = (o.evaluations.max(1) as f64) + 1.0;
    let mut chart = ChartBuilder::on(&area)
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(85)
        .build_cartesian_2d(0.0..x1, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("evaluation")
        .y_desc("objective (feasible points)")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    let dot = RGBColor(31, 119, 180).mix(0.5).filled();
    chart
        .draw_series(points.iter().map(|&p| Circle::new(p, 3, dot)))?
        .label("feasible evaluation")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, dot));
    let line = RGBColor(214, 39, 40).stroke_width(2);
    chart
        .draw_series(LineSeries::new(best, line))?
        .label("best so far")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], line));
    if let Some(b) = o.baseline.filter(|b| log_drawable(*b)) {
        let dash = RGBColor(90, 90, 90).stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(vec![(0.0, b), (x1, b)], 8, 6, dash))?
            .label("baseline (the scenario's values)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], dash));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 15))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
