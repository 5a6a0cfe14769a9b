//! Top views of cable shapes, one panel per goal (the thesis's Figure 3.17).

use std::path::Path;

use plotters::prelude::*;

use super::{ShapePanel, plot_err};
use crate::error::ScenarioError;
use crate::output::write_atomic;

/// Largest coordinate a frame spans; beyond it (or non-finite) the plot falls back to
/// a unit frame, since plotters' tick search does not end on absurd ranges.
const AXIS_LIMIT: f64 = 1e15;

/// Writes a grid of top views, one panel per goal, with each obstacle as its grey
/// outline seen from above (`outlines`: closed polygons, e.g.
/// [`ObstacleView::outline`](crate::view::ObstacleView::outline)): start (green),
/// goal (blue), achieved (red), as in the thesis's Figure 3.17.
///
/// # Errors
/// [`ScenarioError::Output`] if drawing or writing fails.
pub fn shapes_plot(
    path: &Path,
    title: &str,
    panels: &[ShapePanel],
    outlines: &[Vec<(f64, f64)>],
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
    for &(x, y) in outlines.iter().flatten() {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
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
            for poly in outlines {
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        poly.iter().map(|p| clip(*p)).collect::<Vec<_>>(),
                        RGBColor(160, 160, 160),
                    )))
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
