//! Heat maps of a value over two labelled axes (the ablation's grids).

use std::path::Path;

use plotters::prelude::*;

use super::plot_err;
use crate::error::ScenarioError;
use crate::output::write_atomic;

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
