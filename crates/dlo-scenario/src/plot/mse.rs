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
        let all = series.iter().flat_map(|s| s.points.iter());
        let (mut x_max, mut y_min, mut y_max) = (1.0f64, f64::INFINITY, 0.0f64);
        for &(x, y) in all {
            x_max = x_max.max(x);
            if y > 0.0 && y.is_finite() {
                y_min = y_min.min(y);
                y_max = y_max.max(y);
            }
        }
        for &t in thresholds {
            y_min = y_min.min(t);
            y_max = y_max.max(t);
        }
        if !y_min.is_finite() {
            (y_min, y_max) = (0.1, 10.0);
        }
        let (lo, hi) = (y_min * 0.5, y_max * 2.0);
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
        for &t in thresholds {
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
