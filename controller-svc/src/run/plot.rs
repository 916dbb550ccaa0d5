//! PNG plots of a run (the paper's Figures 4–6 and torque) and of a comparison of laws, drawn
//! with plotters and an embedded DejaVu font, so they need nothing installed on the machine.

use crate::recording::trace::TraceRow;
use ftc_shared::config::control::ControlChoice;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// A plot could not be drawn or written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("plot {file}: {reason}")]
pub struct PlotError {
    pub file: String,
    pub reason: String,
}

/// One line.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// One panel of stacked plots sharing the time axis.
#[derive(Debug, Clone)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

const MAX_POINTS: usize = 4000;

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TTF shipped inside the dejavu crate.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// A series from trace rows, thinned to at most MAX_POINTS points.
pub fn series<const N: usize>(label: &str, rows: &[TraceRow<N>], y: impl Fn(&TraceRow<N>) -> f64) -> Series {
    let step = rows.len().div_ceil(MAX_POINTS).max(1);
    Series { label: label.to_owned(), points: rows.iter().step_by(step).map(|r| (r.t_s, y(r))).collect() }
}

fn bounds(panel: &Panel) -> (f64, f64, f64, f64) {
    let pts =
        panel.series.iter().flat_map(|s| s.points.iter()).filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if !(x0 < x1) {
        (x0, x1) = (0.0, 1.0);
    }
    if !(y0 < y1) {
        let c = if y0.is_finite() { y0 } else { 0.0 };
        (y0, y1) = (c - 1.0, c + 1.0);
    }
    let pad = 0.05 * (y1 - y0);
    (x0, x1, y0 - pad, y1 + pad)
}

/// Stacked panels into one PNG.
pub fn draw(path: &Path, title: &str, panels: &[Panel]) -> Result<(), PlotError> {
    register_font();
    let err = |e: String| PlotError { file: path.display().to_string(), reason: e };
    let height = 60 + 300 * panels.len() as u32;
    let root = BitMapBackend::new(path, (1200, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let (x0, x1, y0, y1) = bounds(panel);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for (i, s) in panel.series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), color.stroke_width(1)))
                .map_err(|e| err(e.to_string()))?
                .label(s.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))
}

/// The four plots of one run, into `dir`.
pub fn run_plots<const N: usize>(
    dir: &Path,
    law: ControlChoice,
    rows: &[TraceRow<N>],
) -> Result<(), PlotError> {
    let mut tracking = Vec::new();
    let mut estimate = Vec::new();
    let mut torque = Vec::new();
    for i in 0..N {
        tracking.push(Panel {
            title: format!("joint {} tracking error e = q_d − q", i + 1),
            y_label: "rad".into(),
            series: vec![series(&format!("e{}", i + 1), rows, |r| r.e[i])],
        });
        estimate.push(Panel {
            title: format!("joint {} lumped disturbance", i + 1),
            y_label: "rad/s²".into(),
            series: vec![series("true φ", rows, |r| r.phi_true[i]), series("ESO φ̂", rows, |r| r.phi_hat[i])],
        });
        torque.push(Panel {
            title: format!("joint {} torque", i + 1),
            y_label: "N·m".into(),
            series: vec![
                series("commanded", rows, |r| r.tau_nm[i]),
                series("applied", rows, |r| r.tau_applied_nm[i]),
            ],
        });
    }
    let sync = vec![Panel {
        title: "synchronisation error ε = T e".into(),
        y_label: "rad".into(),
        series: (0..N).map(|i| series(&format!("ε{}", i + 1), rows, |r| r.sync[i])).collect(),
    }];
    draw(&dir.join("tracking_error.png"), &format!("{law}: tracking error"), &tracking)?;
    draw(&dir.join("fault_estimate.png"), &format!("{law}: ESO estimate vs truth"), &estimate)?;
    draw(&dir.join("sync_error.png"), &format!("{law}: synchronisation error"), &sync)?;
    draw(&dir.join("torque.png"), &format!("{law}: joint torque"), &torque)
}

/// Overlaid tracking error and synchronisation spread of several laws, into `dir`.
pub fn comparison_plots<const N: usize>(
    dir: &Path,
    runs: &[(ControlChoice, &[TraceRow<N>])],
) -> Result<(), PlotError> {
    let tracking: Vec<Panel> = (0..N)
        .map(|i| Panel {
            title: format!("joint {} tracking error", i + 1),
            y_label: "rad".into(),
            series: runs.iter().map(|(law, rows)| series(law.as_str(), rows, |r| r.e[i])).collect(),
        })
        .collect();
    let spread = vec![Panel {
        title: "synchronisation spread max_i e_i − min_i e_i".into(),
        y_label: "rad".into(),
        series: runs
            .iter()
            .map(|(law, rows)| series(law.as_str(), rows, |r| r.e.max() - r.e.min()))
            .collect(),
    }];
    draw(&dir.join("comparison_tracking_error.png"), "tracking error by law", &tracking)?;
    draw(&dir.join("comparison_sync_spread.png"), "synchronisation spread by law", &spread)
}

/// The encoder → torque latency distribution (log-spaced buckets, counts on a log axis).
pub fn latency_histogram(
    path: &Path,
    d: &ftc_shared::monitor::stats::DeadlineReport,
) -> Result<(), PlotError> {
    register_font();
    let err = |e: String| PlotError { file: path.display().to_string(), reason: e };
    let buckets: Vec<(f64, u64)> = d.latency_histogram_us.iter().copied().filter(|b| b.1 > 0).collect();
    // (The axis ranges come from the non-empty buckets.)
    let x_max = buckets.iter().map(|b| b.0).fold(d.deadline_us, f64::max) * 1.1;
    let y_max = buckets.iter().map(|b| b.1).max().unwrap_or(1).max(1) as f64 * 2.0;
    let root = BitMapBackend::new(path, (1200, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("encoder → torque latency, {} cycles (deadline {:.0} µs)", d.cycles, d.deadline_us),
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((1.0..x_max).log_scale(), (0.5..y_max).log_scale())
        .map_err(|e| err(e.to_string()))?;
    chart.configure_mesh().x_desc("latency (µs)").y_desc("cycles").draw().map_err(|e| err(e.to_string()))?;
    // Each bucket spans from the previous bucket's upper edge; empty ones are not drawn.
    let mut lower: f64 = 1.0;
    let mut bars: Vec<Rectangle<(f64, f64)>> = Vec::new();
    for &(upper, count) in &d.latency_histogram_us {
        if count > 0 {
            bars.push(Rectangle::new(
                [(lower.max(1.0), 0.5), (upper.max(lower * 1.01), count as f64)],
                BLUE.mix(0.6).filled(),
            ));
        }
        lower = upper;
    }
    chart.draw_series(bars).map_err(|e| err(e.to_string()))?;
    let deadline = d.deadline_us;
    chart
        .draw_series(LineSeries::new([(deadline, 0.5), (deadline, y_max)], RED.stroke_width(2)))
        .map_err(|e| err(e.to_string()))?
        .label("deadline")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.85))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))
}
