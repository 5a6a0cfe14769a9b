//! Curves against samples or a swept parameter: MSE trends and rates.

use std::path::Path;

use plotters::prelude::*;

use super::{Marker, MseSeries, PALETTE, plot_err};
use crate::error::ScenarioError;
use crate::output::write_atomic;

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
        let (x_max, lo, hi) = mse_range(series, thresholds);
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
        for t in visible(thresholds, lo, hi) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, t), (x_max, t)],
                    RED.mix(0.4),
                )))
                .map_err(plot_err)?;
        }
        for (k, s) in series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts = drawable(s, lo, hi);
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

/// The x extent and the log y range of MSE curves and thresholds.
fn mse_range(series: &[MseSeries], thresholds: &[f64]) -> (f64, f64, f64) {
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
    (x_max, lo, hi)
}

/// A log axis range that plotters can tick: finite, positive, non-empty (its tick
/// search does not end on infinite or absurd ranges).
pub(super) fn log_range(lo: f64, hi: f64) -> (f64, f64) {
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

/// The thresholds inside the axis range `lo..=hi` (the others are not drawn).
fn visible(thresholds: &[f64], lo: f64, hi: f64) -> impl Iterator<Item = f64> + '_ {
    thresholds
        .iter()
        .copied()
        .filter(move |t| (lo..=hi).contains(t))
}

/// A curve's points with a positive finite MSE, clamped into the axis range.
fn drawable(s: &MseSeries, lo: f64, hi: f64) -> Vec<(f64, f64)> {
    s.points
        .iter()
        .copied()
        .filter(|(_, y)| *y > 0.0 && y.is_finite())
        .map(|(x, y)| (x, y.clamp(lo, hi)))
        .collect()
}

/// The run's curves: matplotlib's ten "tab10" colours (the initial motions and nine
/// goals all differ).
const TAB10: [RGBColor; 10] = [
    PALETTE[0],
    PALETTE[1],
    PALETTE[2],
    PALETTE[3],
    PALETTE[4],
    PALETTE[5],
    PALETTE[6],
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    PALETTE[7],
];

/// Width of the legend column beside a run's MSE trend.
const LEGEND_WIDTH: u32 = 190;

/// Writes a run's MSE trend: as [`mse_plot`], with the legend in a column right of
/// the data (never over a curve) and the goal labels in a band above the data,
/// staggered onto as many rows as keep them apart.
///
/// # Errors
/// [`ScenarioError::Output`] if drawing or writing fails.
pub fn run_mse_plot(
    path: &Path,
    title: &str,
    series: &[MseSeries],
    markers: &[Marker],
    thresholds: &[f64],
) -> Result<(), ScenarioError> {
    let (x_max, lo, hi) = mse_range(series, thresholds);
    let rows = label_rows(markers, x_max * 1.02, 900 - 72);
    let band = 14 * rows.iter().copied().max().map_or(0, |r| r + 1) as u32 + 4;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (900 + LEGEND_WIDTH, 520 + band)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let root = root.titled(title, ("sans-serif", 20)).map_err(plot_err)?;
        let (plot_area, legend_area) = root.split_horizontally(900);
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(12)
            .margin_top(12 + band)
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
        for (m, row) in markers.iter().zip(&rows) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(m.at, lo), (m.at, hi)],
                    BLACK.mix(0.25),
                )))
                .map_err(plot_err)?;
            let (x, top) = chart.backend_coord(&(m.at, hi));
            plot_area
                .draw(&Text::new(
                    m.label.clone(),
                    (x + 2, top - band as i32 + 14 * *row as i32),
                    ("sans-serif", 12),
                ))
                .map_err(plot_err)?;
        }
        for t in visible(thresholds, lo, hi) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, t), (x_max, t)],
                    RED.mix(0.4),
                )))
                .map_err(plot_err)?;
        }
        for (k, s) in series.iter().enumerate() {
            let color = TAB10[k % TAB10.len()];
            let pts = drawable(s, lo, hi);
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(plot_err)?;
            let y = 40 + band as i32 + 18 * k as i32;
            legend_area
                .draw(&PathElement::new(
                    vec![(6, y), (26, y)],
                    color.stroke_width(2),
                ))
                .map_err(plot_err)?;
            legend_area
                .draw(&Text::new(s.label.clone(), (32, y - 6), ("sans-serif", 12)))
                .map_err(plot_err)?;
        }
        if !thresholds.is_empty() {
            let y = 40 + band as i32 + 18 * series.len() as i32;
            legend_area
                .draw(&PathElement::new(vec![(6, y), (26, y)], RED.mix(0.4)))
                .map_err(plot_err)?;
            legend_area
                .draw(&Text::new("thresholds", (32, y - 6), ("sans-serif", 12)))
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    write_atomic(path, svg.as_bytes())
}

/// The row of each marker's label: the first row whose last label ends left of this
/// one (widths estimated at 7 pixels a character, `0..x_max` drawn on `width`
/// pixels).
fn label_rows(markers: &[Marker], x_max: f64, width: u32) -> Vec<usize> {
    let x_max = x_max.max(1e-300);
    let mut row_end: Vec<f64> = Vec::new();
    markers
        .iter()
        .map(|m| {
            let x = m.at / x_max * width as f64;
            let end = x + 7.0 * m.label.chars().count() as f64 + 6.0;
            match row_end.iter().position(|&e| e <= x) {
                Some(r) => {
                    row_end[r] = end;
                    r
                }
                None => {
                    row_end.push(end);
                    row_end.len() - 1
                }
            }
        })
        .collect()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn close_labels_go_to_separate_rows() {
        let m = |at: f64| Marker {
            at,
            label: "Cfg 1".into(),
        };
        // Three labels within a few pixels share no row; a far one reuses row 0.
        let rows = label_rows(&[m(0.0), m(1.0), m(2.0), m(1000.0)], 1000.0, 800);
        assert_eq!(rows, vec![0, 1, 2, 0]);
    }
}
