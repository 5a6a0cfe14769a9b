//! SVG figures in the thesis's forms: MSE trends (Figures 3.3, 3.10, 3.18, 3.19),
//! top views of cable shapes (Figures 3.4, 3.11, 3.17) and success heat maps.
//!
//! Figures are drawn with plotters' SVG backend (no system fonts needed) and
//! written atomically.

use std::path::Path;

use plotters::prelude::*;

use crate::error::ScenarioError;
use crate::output::write_atomic;

/// One MSE curve: `(sample index, mse)` points.
#[derive(Debug, Clone)]
pub struct MseSeries {
    /// Legend label.
    pub label: String,
    /// The points, in sample order.
    pub points: Vec<(f64, f64)>,
}

/// A vertical marker on an MSE plot (a goal change).
#[derive(Debug, Clone)]
pub struct Marker {
    /// Sample index.
    pub at: f64,
    /// Label drawn beside it.
    pub label: String,
}

/// A circle in a top view (a peg seen from above).
#[derive(Debug, Clone, Copy)]
pub struct Disc {
    /// Centre x.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Radius.
    pub r: f64,
}

/// One panel of a shapes figure: the start, goal and achieved configurations of one
/// goal, as `(x, y)` polylines (top view).
#[derive(Debug, Clone)]
pub struct ShapePanel {
    /// Panel title.
    pub title: String,
    /// The configuration the goal started from (c_initial or c_A,i-1), green.
    pub start: Vec<(f64, f64)>,
    /// The goal c_D,i, blue.
    pub goal: Vec<(f64, f64)>,
    /// The achieved c_A,i, red (empty if the goal was not reached).
    pub achieved: Vec<(f64, f64)>,
}

fn plot_err(e: impl std::fmt::Display) -> ScenarioError {
    ScenarioError::Output {
        path: "<svg>".into(),
        detail: e.to_string(),
    }
}

/// Largest coordinate or value an axis spans; beyond it (or non-finite) the axis
/// falls back to a default range, since plotters' tick search does not end on
/// infinite or absurd ranges.
const AXIS_LIMIT: f64 = 1e15;

/// A log axis range that plotters can tick: finite, positive, non-empty.
fn log_range(lo: f64, hi: f64) -> (f64, f64) {
    const LO: f64 = 1e-60;
    const HI: f64 = 1e60;
    let ok = lo.is_finite() && hi.is_finite() && lo >= LO && hi <= HI && hi > lo;
    if ok {
        (lo, hi)
    } else {
        tracing::warn!("MSE plot: range [{lo:e}, {hi:e}] clipped to [{LO:e}, {HI:e}]");
        let lo = if lo.is_finite() {
            lo.clamp(LO, HI / 10.0)
        } else {
            LO
        };
        let hi = if hi.is_finite() {
            hi.clamp(lo * 10.0, HI)
        } else {
            HI
        };
        (lo, hi)
    }
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Writes an MSE trend with a logarithmic y axis, goal changes marked, and optional
/// horizontal threshold lines.
///
/// # Errors
/// [`ScenarioError::Output`] if drawing or writing fails.
pub fn mse_plot(
    path: &Path,
    title: &str,
    series: &[MseSeries],
    markers: &[Marker],
    thresholds: &[f64],
) -> Result<(), ScenarioError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let all = series.iter().flat_map(|s| s.points.iter());
        let (mut x_max, mut y_min, mut y_max) = (1.0f64, f64::INFINITY, 0.0f64);
        for &(x, y) in all {
            x_max = x_max.max(x);
            if y > 0.0 && y.is_finite() {
                y_min = y_min.min(y);
                y_max = y_max.max(y);
            }
        }
        for &t in thresholds.iter().filter(|t| t.is_finite() && **t > 0.0) {
            y_min = y_min.min(t);
            y_max = y_max.max(t);
        }
        if !y_min.is_finite() {
            (y_min, y_max) = (0.1, 10.0);
        }
        let (lo, hi) = log_range(y_min * 0.5, y_max * 2.0);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..x_max * 1.02, (lo..hi).log_scale())
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("sample")
            .y_desc("MSE (length units squared)")
            .draw()
            .map_err(plot_err)?;
        for m in markers {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(m.at, lo), (m.at, hi)],
                    BLACK.mix(0.25),
                )))
                .map_err(plot_err)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    m.label.clone(),
                    (m.at, hi / 1.3),
                    ("sans-serif", 11),
                )))
                .map_err(plot_err)?;
        }
        for &t in thresholds.iter().filter(|t| (lo..=hi).contains(*t)) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, t), (x_max, t)],
                    RED.mix(0.4),
                )))
                .map_err(plot_err)?;
        }
        for (k, s) in series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(_, y)| *y > 0.0 && y.is_finite())
                .map(|(x, y)| (x, y.clamp(lo, hi)))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(plot_err)?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
        }
        if series.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    write_atomic(path, svg.as_bytes())
}

/// Writes lines of a rate in `[0, 1]` against `x` (e.g. success rate against the
/// tracker's noise), one line per series, with points marked.
///
/// # Errors
/// [`ScenarioError::Output`] if drawing or writing fails.
pub fn rate_plot(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[MseSeries],
) -> Result<(), ScenarioError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let x_max = xs
            .filter(|x| x.is_finite())
            .fold(0.0f64, f64::max)
            .max(1e-9);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.02 * x_max..x_max * 1.05, -0.02f64..1.05)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .draw()
            .map_err(plot_err)?;
        for (k, s) in series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(plot_err)?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, color.filled())))
                .map_err(plot_err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    write_atomic(path, svg.as_bytes())
}

/// Writes a grid of top views, one panel per goal, with obstacles as grey discs:
/// start (green), goal (blue), achieved (red), as in the thesis's Figure 3.17.
///
/// # Errors
/// [`ScenarioError::Output`] if drawing or writing fails.
pub fn shapes_plot(
    path: &Path,
    title: &str,
    panels: &[ShapePanel],
    discs: &[Disc],
) -> Result<(), ScenarioError> {
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    let (w, h) = (320 * cols as u32, 300 * rows as u32 + 40);
    // One frame for every panel, so the panels compare at a glance.
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let pts = panels
        .iter()
        .flat_map(|p| p.start.iter().chain(&p.goal).chain(&p.achieved));
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    for d in discs {
        x0 = x0.min(d.x - d.r);
        x1 = x1.max(d.x + d.r);
        y0 = y0.min(d.y - d.r);
        y1 = y1.max(d.y + d.r);
    }
    if ![x0, x1, y0, y1].iter().all(|v| v.abs() <= AXIS_LIMIT) {
        tracing::warn!("shapes plot: coordinates beyond {AXIS_LIMIT:e}, drawn in a unit frame");
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    // Equal scales on both axes: pad the shorter side; never narrower than the
    // coordinates' precision (an empty range stalls the axis ticks).
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let span = ((x1 - x0).max(y1 - y0) * 1.1).max(1e-9 * cx.abs().max(cy.abs()).max(1.0));
    let xr = cx - span / 2.0..cx + span / 2.0;
    let yr = cy - span / 2.0..cy + span / 2.0;

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let root = root.titled(title, ("sans-serif", 20)).map_err(plot_err)?;
        let areas = root.split_evenly((rows, cols));
        // Nothing is drawn far outside the frame (the rasteriser walks every pixel).
        let (fx, fy) = (
            (xr.start - span, xr.end + span),
            (yr.start - span, yr.end + span),
        );
        let clip = |(x, y): (f64, f64)| (x.clamp(fx.0, fx.1), y.clamp(fy.0, fy.1));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 14))
                .margin(6)
                .x_label_area_size(24)
                .y_label_area_size(36)
                .build_cartesian_2d(xr.clone(), yr.clone())
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_labels(5)
                .y_labels(5)
                .draw()
                .map_err(plot_err)?;
            for d in discs {
                let poly: Vec<(f64, f64)> = (0..=32)
                    .map(|k| {
                        let a = k as f64 / 32.0 * std::f64::consts::TAU;
                        clip((d.x + d.r * a.cos(), d.y + d.r * a.sin()))
                    })
                    .collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(poly, RGBColor(160, 160, 160))))
                    .map_err(plot_err)?;
            }
            for (line, color) in [
                (&panel.start, RGBColor(44, 160, 44)),
                (&panel.goal, RGBColor(31, 119, 180)),
                (&panel.achieved, RGBColor(214, 39, 40)),
            ] {
                if !line.is_empty() {
                    chart
                        .draw_series(LineSeries::new(
                            line.iter().map(|p| clip(*p)),
                            color.stroke_width(2),
                        ))
                        .map_err(plot_err)?;
                }
            }
        }
        root.present().map_err(plot_err)?;
    }
    write_atomic(path, svg.as_bytes())
}

/// Writes a heat map: `values[row][col]` over labelled rows and columns, with the
/// value printed in each cell (`None` cells are drawn grey and marked "fail").
///
/// # Errors
/// [`ScenarioError::Output`] if drawing or writing fails.
pub fn heat_map(
    path: &Path,
    title: &str,
    row_label: &str,
    col_label: &str,
    rows: &[String],
    cols: &[String],
    values: &[Vec<Option<f64>>],
) -> Result<(), ScenarioError> {
    let (nr, nc) = (rows.len().max(1), cols.len().max(1));
    let (w, h) = (140 + 100 * nc as u32, 110 + 44 * nr as u32);
    let finite: Vec<f64> = values.iter().flatten().flatten().copied().collect();
    let (vmin, vmax) = finite
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let integral = finite.iter().all(|v| v.fract() == 0.0);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        // One extra column on the left and row on top hold the labels.
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .build_cartesian_2d(-1.3f64..nc as f64, nr as f64..-1.0f64)
            .map_err(plot_err)?;
        let label =
            |text: String, x: f64, y: f64| Text::new(text, (x, y), ("sans-serif", 13).into_font());
        chart
            .draw_series(std::iter::once(label(
                format!("{row_label} \\ {col_label}"),
                -1.25,
                -0.45,
            )))
            .map_err(plot_err)?;
        for (c, name) in cols.iter().enumerate() {
            chart
                .draw_series(std::iter::once(label(name.clone(), c as f64 + 0.3, -0.45)))
                .map_err(plot_err)?;
        }
        for (r, name) in rows.iter().enumerate() {
            chart
                .draw_series(std::iter::once(label(name.clone(), -1.0, r as f64 + 0.55)))
                .map_err(plot_err)?;
        }
        for (r, row) in values.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let (x, y) = (c as f64, r as f64);
                let (color, text) = match v {
                    Some(v) => {
                        let t = if vmax > vmin {
                            (v - vmin) / (vmax - vmin)
                        } else {
                            0.5
                        };
                        let shade = (235.0 - 150.0 * t) as u8;
                        let text = if integral {
                            format!("{v:.0}")
                        } else {
                            format!("{v:.3}")
                        };
                        (RGBColor(shade, shade, 255), text)
                    }
                    None => (RGBColor(200, 200, 200), "fail".to_string()),
                };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x + 0.02, y + 0.04), (x + 0.98, y + 0.96)],
                        color.filled(),
                    )))
                    .map_err(plot_err)?;
                chart
                    .draw_series(std::iter::once(label(text, x + 0.2, y + 0.55)))
                    .map_err(plot_err)?;
            }
        }
        root.present().map_err(plot_err)?;
    }
    write_atomic(path, svg.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Absurd and non-finite ranges are clipped, so drawing ends (plotters' ticks
    /// never end on them).
    #[test]
    fn absurd_ranges_do_not_hang_the_plots() {
        let dir = std::env::temp_dir().join(format!("dlo-plot-{}", std::process::id()));
        let series = [MseSeries {
            label: "goal 1".into(),
            points: vec![(0.0, 1e-300), (1.0, f64::MAX), (2.0, 3.0)],
        }];
        for thresholds in [vec![f64::MAX], vec![1e-320, 1e300], vec![f64::INFINITY]] {
            mse_plot(&dir.join("mse.svg"), "t", &series, &[], &thresholds).unwrap();
        }
        let panel = ShapePanel {
            title: "goal 1".into(),
            start: vec![(1e12, 1e12), (1e12, 1e12)],
            goal: vec![(1e12, 1e12)],
            achieved: vec![],
        };
        for r in [1.0, 1e300] {
            let far = Disc {
                x: 1e300,
                y: -1e300,
                r,
            };
            shapes_plot(
                &dir.join("shapes.svg"),
                "t",
                std::slice::from_ref(&panel),
                &[far],
            )
            .unwrap();
        }
        shapes_plot(&dir.join("shapes.svg"), "t", &[panel], &[]).unwrap();
        assert_eq!(log_range(1e-300, f64::INFINITY), (1e-60, 1e60));
        std::fs::remove_dir_all(&dir).ok();
    }
}
