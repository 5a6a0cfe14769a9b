//! SVG figures in the thesis's forms: MSE trends (Figures 3.3, 3.10, 3.18, 3.19),
//! top views of cable shapes (Figures 3.4, 3.11, 3.17) and success heat maps.
//!
//! Figures are drawn with plotters' SVG backend (no system fonts needed) and
//! written atomically. This module holds the figures' shared types and colours; each
//! submodule draws one kind of figure (`mse`: curves against samples, `shapes`: top
//! views, `heat`: heat maps).

use plotters::prelude::*;

use crate::error::ScenarioError;

mod animation;
mod heat;
mod mse;
mod shapes;

pub use animation::{AnimationInput, MAX_FRAMES, animation, frame_indices};
pub use heat::heat_map;
pub use mse::{mse_plot, rate_plot, run_mse_plot};
pub use shapes::shapes_plot;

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

pub(crate) fn plot_err(e: impl std::fmt::Display) -> ScenarioError {
    ScenarioError::Output {
        path: "<svg>".into(),
        detail: e.to_string(),
    }
}

pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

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
            run_mse_plot(&dir.join("run_mse.svg"), "t", &series, &[], &thresholds).unwrap();
        }
        let panel = ShapePanel {
            title: "goal 1".into(),
            start: vec![(1e12, 1e12), (1e12, 1e12)],
            goal: vec![(1e12, 1e12)],
            achieved: vec![],
        };
        for r in [1.0, 1e300] {
            let far = vec![(1e300, -1e300), (1e300 + r, -1e300), (1e300, -1e300 + r)];
            shapes_plot(
                &dir.join("shapes.svg"),
                "t",
                std::slice::from_ref(&panel),
                &[far],
            )
            .unwrap();
        }
        shapes_plot(&dir.join("shapes.svg"), "t", &[panel], &[]).unwrap();
        assert_eq!(mse::log_range(1e-300, f64::INFINITY), (1e-60, 1e60));
        std::fs::remove_dir_all(&dir).ok();
    }
}
