//! What a fit is worth: each node's visibility and variance, and the rules that
//! call the cable lost.
//!
//! **Visibility** of node `n` is `min(1, P1_n / (½ P1_ref))`, `P1_ref` the 75th
//! percentile of `P1` over the nodes: the share of the points a typical visible
//! node takes that this node took (an end node, with cable on one side only, is
//! still fully visible). The percentile keeps the reference when up to three
//! quarters of the cable is hidden.
//!
//! **Variance** of node `n`, m²: `σ² / (P1_n + 1) + g · d_n²`: the variance of a
//! mean of `P1_n` points of variance σ² (the `+1` a prior worth one point), plus
//! `g = hidden_growth` times the square of the arclength `d_n` to the nearest node
//! that is visible (>= 0.5) or held (the whole length when there is none). A held
//! node's variance is [`HELD_VARIANCE`].

use crate::config::TrackerConfig;
use crate::event::LostReason;

/// The variance of a held node, m² (a micrometre's standard deviation).
pub const HELD_VARIANCE: f64 = 1e-12;

/// The visibility every node gets from the E-step's `p1`, into `vis`; `scratch`
/// is a buffer for the percentile.
pub(crate) fn visibility(p1: &[f64], scratch: &mut Vec<f64>, vis: &mut [f64]) {
    scratch.clear();
    scratch.extend_from_slice(p1);
    let k = (3 * p1.len()) / 4;
    let reference = if p1.is_empty() {
        0.0
    } else {
        *scratch
            .select_nth_unstable_by(k.min(p1.len() - 1), f64::total_cmp)
            .1
    };
    for (v, &p) in vis.iter_mut().zip(p1) {
        *v = if reference > 1e-9 {
            (2.0 * p / reference).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
}

/// Every node's variance (see the module doc) into `var`.
pub(crate) fn variance(
    p1: &[f64],
    vis: &[f64],
    held: &[bool],
    rest: &[f64],
    sigma2: f64,
    growth: f64,
    var: &mut [f64],
) {
    let total: f64 = rest.iter().sum();
    let n = p1.len();
    let anchor = |i: usize| held[i] || vis[i] >= 0.5;
    // Arclength to the nearest anchor, forward then backward.
    let mut d = f64::INFINITY;
    for i in 0..n {
        d = if anchor(i) {
            0.0
        } else if i > 0 {
            d + rest[i - 1]
        } else {
            d
        };
        var[i] = d;
    }
    d = f64::INFINITY;
    for i in (0..n).rev() {
        d = if anchor(i) {
            0.0
        } else if i + 1 < n {
            d + rest[i]
        } else {
            d
        };
        var[i] = var[i].min(d).min(total);
    }
    for i in 0..n {
        var[i] = if held[i] {
            HELD_VARIANCE
        } else {
            sigma2 / (p1[i].max(0.0) + 1.0) + growth * var[i] * var[i]
        };
    }
}

/// The measures the lost rules read.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Measures {
    /// Points used.
    pub(crate) points: usize,
    /// Outlier share of the points.
    pub(crate) outlier_fraction: f64,
    /// Share of the nodes with visibility >= 0.5.
    pub(crate) visible_fraction: f64,
    /// Largest relative edge error.
    pub(crate) max_strain: f64,
}

/// The first lost rule `m` breaks, if any (in the order of [`LostReason`]).
pub(crate) fn lost_reason(m: &Measures, config: &TrackerConfig) -> Option<LostReason> {
    if m.points == 0 {
        Some(LostReason::EmptyCloud)
    } else if m.outlier_fraction > config.lost_outlier_fraction {
        Some(LostReason::Outliers {
            fraction: m.outlier_fraction,
        })
    } else if m.visible_fraction < config.lost_min_visible {
        Some(LostReason::TooFewVisible {
            fraction: m.visible_fraction,
        })
    } else if m.max_strain > config.lost_max_strain {
        Some(LostReason::EdgeStrain {
            max_strain: m.max_strain,
        })
    } else {
        None
    }
}
