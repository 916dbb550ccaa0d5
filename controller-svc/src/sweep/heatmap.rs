//! The maps of a sweep over ρ × f: per value of the other axes (joint, onset, rate, guard), one
//! PNG with a panel per law coloured by the worst joint's post-fault peak on a shared log scale
//! (× lost, ○ within tolerance), and one PNG with the laws' tolerance boundaries: for each ρ the
//! smallest and the largest f that keep every joint within tolerance.

use super::figures::Thresholds;
use super::output::guard_name;
use super::spec::Point;
use super::{Outcome, Sweep};
use crate::run::plot::{register_font, PlotError};
use ftc_shared::config::control::ControlChoice;
use plotters::prelude::*;
use std::path::Path;

/// The ρ × f grid of one value of the other axes.
struct Grid {
    label: String,
    file: String,
    rho: Vec<f64>,
    f: Vec<f64>,
    /// (ρ index, f index, point index).
    cells: Vec<(usize, usize, usize)>,
}

fn sorted_unique(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// The grids of the sweep's constant-fault points with at least two ρ and two f values.
fn grids(points: &[Point]) -> Vec<Grid> {
    let axes = |p: &Point| (p.joint, p.onset_s.to_bits(), p.rate_hz.to_bits(), p.guard);
    let mut keys = Vec::new();
    for p in points.iter().filter(|p| p.name.is_empty()) {
        if !keys.contains(&axes(p)) {
            keys.push(axes(p));
        }
    }
    let mut out = Vec::new();
    for key in keys {
        let (joint, onset, rate, guard) =
            (key.0, f64::from_bits(key.1), f64::from_bits(key.2), guard_name(key.3));
        let mine: Vec<(usize, f64, f64)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.name.is_empty() && axes(p) == key)
            .filter_map(|(i, p)| Some((i, p.rho.constant()?, p.f_nm.constant()?)))
            .collect();
        let rho = sorted_unique(mine.iter().map(|m| m.1).collect());
        let f = sorted_unique(mine.iter().map(|m| m.2).collect());
        if rho.len() < 2 || f.len() < 2 {
            continue;
        }
        let at = |v: &[f64], x: f64| v.iter().position(|y| *y == x).unwrap_or(0);
        let cells = mine.iter().map(|&(i, r, x)| (at(&rho, r), at(&f, x), i)).collect();
        out.push(Grid {
            label: format!("joint {joint}, onset {onset} s, {rate} Hz, {guard} guard"),
            file: format!("j{joint}_onset{onset}_{rate}hz_{guard}.png"),
            rho,
            f,
            cells,
        });
    }
    out
}

/// The worst-joint post-fault peak of (point, law), and whether it is lost.
fn peak(
    o: &Outcome,
    laws: &[ControlChoice],
    point: usize,
    law: ControlChoice,
    th: Thresholds,
) -> Option<(f64, bool)> {
    let li = laws.iter().position(|l| *l == law)?;
    let r = o.results.get(point * laws.len() + li)?.as_ref()?;
    let lost = r.lost(th);
    Some((r.figures.as_ref().map_or(f64::INFINITY, |f| f.worst_peak_rad()), lost))
}

/// Blue (small) to red (large).
fn colour(t: f64) -> HSLColor {
    HSLColor(0.66 * (1.0 - t.clamp(0.0, 1.0)), 0.85, 0.5)
}

/// Draws the maps into `dir`; returns the files written.
pub fn draw_all(dir: &Path, sweep: &Sweep, o: &Outcome) -> Result<Vec<String>, PlotError> {
    register_font();
    let mut files = Vec::new();
    for g in grids(&sweep.points) {
        let heat = format!("heatmap_{}", g.file);
        draw_heatmap(&dir.join(&heat), &g, sweep, o)?;
        files.push(heat);
        let boundary = format!("boundary_{}", g.file);
        draw_boundaries(&dir.join(&boundary), &g, sweep, o)?;
        files.push(boundary);
    }
    Ok(files)
}

fn draw_heatmap(path: &Path, g: &Grid, sweep: &Sweep, o: &Outcome) -> Result<(), PlotError> {
    let err = |e: String| PlotError { file: path.display().to_string(), reason: e };
    let th = sweep.thresholds;
    let logs: Vec<f64> = g
        .cells
        .iter()
        .flat_map(|&(_, _, p)| sweep.laws.iter().filter_map(move |&l| peak(o, &sweep.laws, p, l, th)))
        .filter(|(v, lost)| !lost && *v > 0.0 && v.is_finite())
        .map(|(v, _)| v.log10())
        .collect();
    let (lo, hi) = logs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let (lo, hi) = if lo < hi { (lo, hi) } else { (lo - 1.0, lo + 1.0) };
    let panels = sweep.laws.len().max(1);
    let root = BitMapBackend::new(path, (420 * panels as u32 + 40, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let title = format!(
        "{}: worst-joint post-fault peak, colour log10 from {:.1e} (blue) to {:.1e} rad (red); × lost, ○ ≤ {} rad",
        g.label,
        10f64.powf(lo),
        10f64.powf(hi),
        th.tolerance_rad
    );
    let root = root.titled(&title, ("sans-serif", 15)).map_err(|e| err(e.to_string()))?;
    let (nf, nr) = (g.f.len() as f64, g.rho.len() as f64);
    for (area, &law) in root.split_evenly((1, panels)).iter().zip(&sweep.laws) {
        let mut chart = ChartBuilder::on(area)
            .caption(law.as_str(), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5..nf - 0.5, -0.5..nr - 0.5)
            .map_err(|e| err(e.to_string()))?;
        let fx =
            |x: &f64| g.f.get(x.round().max(0.0) as usize).map_or(String::new(), |v| super::spec::short(*v));
        let ry =
            |y: &f64| g.rho.get(y.round().max(0.0) as usize).map_or(String::new(), |v| format!("{v:.2}"));
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(g.f.len().min(9))
            .y_labels(g.rho.len().min(10))
            .x_label_formatter(&fx)
            .y_label_formatter(&ry)
            .x_desc("f (N·m)")
            .y_desc("ρ")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for &(ri, fi, p) in &g.cells {
            let Some((v, lost)) = peak(o, &sweep.laws, p, law, th) else { continue };
            let (x, y) = (fi as f64, ri as f64);
            let fill = if lost || !v.is_finite() {
                RGBColor(200, 200, 200).filled()
            } else {
                colour((v.max(1e-300).log10() - lo) / (hi - lo)).filled()
            };
            chart
                .draw_series(std::iter::once(Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], fill)))
                .map_err(|e| err(e.to_string()))?;
            if lost {
                chart
                    .draw_series(std::iter::once(Cross::new((x, y), 6, BLACK.stroke_width(2))))
                    .map_err(|e| err(e.to_string()))?;
            } else if v <= th.tolerance_rad {
                chart
                    .draw_series(std::iter::once(Circle::new((x, y), 5, WHITE.stroke_width(2))))
                    .map_err(|e| err(e.to_string()))?;
            }
        }
    }
    root.present().map_err(|e| err(e.to_string()))
}

fn draw_boundaries(path: &Path, g: &Grid, sweep: &Sweep, o: &Outcome) -> Result<(), PlotError> {
    let err = |e: String| PlotError { file: path.display().to_string(), reason: e };
    let th = sweep.thresholds;
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (f0, f1) = (g.f[0], g.f[g.f.len() - 1]);
    let (r0, r1) = (g.rho[0], g.rho[g.rho.len() - 1]);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{}: within {} rad, for each ρ the f range of each law", g.label, th.tolerance_rad),
            ("sans-serif", 16),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(f0..f1, r0..r1)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("f (N·m)")
        .y_desc("ρ")
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    for (k, &law) in sweep.laws.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let mut left = Vec::new();
        let mut right = Vec::new();
        for (ri, &rho) in g.rho.iter().enumerate() {
            let within: Vec<f64> = g
                .cells
                .iter()
                .filter(|c| c.0 == ri)
                .filter(|c| {
                    peak(o, &sweep.laws, c.2, law, th).is_some_and(|(v, lost)| !lost && v <= th.tolerance_rad)
                })
                .map(|c| g.f[c.1])
                .collect();
            if let (Some(a), Some(b)) =
                (within.iter().copied().reduce(f64::min), within.iter().copied().reduce(f64::max))
            {
                left.push((a, rho));
                right.push((b, rho));
            }
        }
        // The band between the edges, lightly filled, so overlapping laws stay readable.
        let band: Vec<(f64, f64)> = left.iter().chain(right.iter().rev()).copied().collect();
        if band.len() >= 3 {
            chart
                .draw_series(std::iter::once(Polygon::new(band, colour.mix(0.15).filled())))
                .map_err(|e| err(e.to_string()))?;
        }
        chart
            .draw_series(LineSeries::new(left, colour.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?
            .label(law.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        chart.draw_series(LineSeries::new(right, colour.stroke_width(2))).map_err(|e| err(e.to_string()))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))
}
