//! How long the sample window is: the thesis's fixed `n_max`, or an adaptive window
//! that is cut when the local model stops predicting the plant and grows back, up to
//! `n_max`, while it predicts.
//!
//! A fixed window is a compromise that must be tuned per task (the thesis's Table 3.7):
//! long enough for a well-determined fit, short enough that its samples still describe
//! the cable as it is now. When the cable takes or leaves a contact (wraps a peg,
//! lifts off the table), the samples from before describe another plant, and a long
//! window keeps them for `n_max` samples. The adaptive window
//! ([`WindowRule::Adaptive`]) watches the model's prediction of what the grippers'
//! motion did: each time the grippers have moved a full step bound since the last fit
//! or check, it compares the accumulated cable displacement `dc` with the model's
//! prediction `A dr` (with an inverse-only model, the accumulated `dr` with `G dc`, in
//! scaled units). If the prediction error exceeds `max_error` times the predicted
//! displacement, the oldest samples are dropped (the newest `keep` fraction stays,
//! never fewer than `min`) and the model is fitted afresh on the rest. While the model
//! predicts, the window fills up to `n_max` as a fixed one does.

use dlo_jacobian::Estimator;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// The window and the refit period measured in gripper travel
/// ([`PlannerConfig::travel`](crate::PlannerConfig::travel)), in step bounds `u`.
///
/// `n_max` and `t_max` count samples, and a sample is one increment of at most
/// `sample_increment`: the same `n_max` spans ten times the gripper motion at ten
/// times the sample increment, and a window that spans far-apart poses averages
/// local models that no longer describe the cable where it is. Travel does not
/// depend on the sample increment. With a travel window the planner keeps only the
/// newest samples whose commanded increments (scaled norms) add up to at most
/// `window * u`, and refits once the grippers have been commanded `refit * u` since
/// the last fit; `n_max` and `t_max` are then only caps (whichever comes first).
///
/// The defaults are the thesis's Task C window, in travel: 5 000 samples of 0.05 mm
/// are 250 mm, 50 step bounds of 5 mm, and a refit every 1 000 samples is one every
/// 10 step bounds. With them a plant sampled in 0.5 mm increments gets the same
/// window as one sampled in 0.05 mm increments.
///
/// ```
/// use dlo_planner::TravelWindow;
///
/// let travel = TravelWindow::default();
/// assert_eq!((travel.window, travel.refit), (50.0, 10.0));
/// // With u = 5 mm: a window of 250 mm of gripper travel, a refit every 50 mm.
/// assert_eq!(travel.window * 5.0, 250.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TravelWindow {
    /// The window's length in gripper travel, in step bounds (finite, > 0). Default 50.
    pub window: f64,
    /// The refit period in gripper travel, in step bounds (finite, > 0). Default 10.
    pub refit: f64,
}

impl Default for TravelWindow {
    fn default() -> Self {
        Self {
            window: 50.0,
            refit: 10.0,
        }
    }
}

impl TravelWindow {
    /// The relative slack within which a sum of increments counts as equal to a
    /// travel limit: `n` increments of exactly `sample_increment` add up to
    /// `n * sample_increment` only up to rounding, and such a window must keep its
    /// `n` samples.
    pub(crate) const ROUNDING: f64 = 1e-9;

    /// The first rule this breaks, as `(field, value, rule)`.
    pub(crate) fn check(&self) -> Option<(&'static str, String, &'static str)> {
        for (field, value) in [("travel.window", self.window), ("travel.refit", self.refit)] {
            if !(value.is_finite() && value > 0.0) {
                return Some((
                    field,
                    value.to_string(),
                    "must be finite and > 0 (step bounds)",
                ));
            }
        }
        None
    }
}

/// How the sample window's length is chosen ([`PlannerConfig::window`](crate::PlannerConfig::window)).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum WindowRule {
    /// The thesis's: the newest `n_max` samples (the default).
    #[default]
    Fixed,
    /// Cut when the model stops predicting, grown back up to `n_max` while it does.
    Adaptive(AdaptiveWindow),
}

/// Settings of [`WindowRule::Adaptive`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptiveWindow {
    /// Fewest samples a cut leaves (at least 1). Default 200. A `min` above half of
    /// `n_max` acts as half of it, so that a short window (`n_max: 100`) can still be
    /// cut.
    pub min: usize,
    /// The prediction error, relative to the predicted displacement, above which the
    /// window is cut (finite, > 0). Default 0.5: the model's prediction is off by
    /// half the motion it predicts.
    pub max_error: f64,
    /// Fraction of the window a cut keeps, the newest samples (in (0, 1)). Default 0.75.
    pub keep: f64,
}

impl Default for AdaptiveWindow {
    fn default() -> Self {
        Self {
            min: 200,
            max_error: 0.5,
            keep: 0.75,
        }
    }
}

impl AdaptiveWindow {
    /// The first rule this breaks, as `(field, value, rule)`.
    pub(crate) fn check(&self) -> Option<(&'static str, String, &'static str)> {
        if self.min == 0 {
            return Some(("window.min", "0".into(), "must be at least 1"));
        }
        if !(self.max_error.is_finite() && self.max_error > 0.0) {
            return Some((
                "window.max_error",
                self.max_error.to_string(),
                "must be finite and > 0",
            ));
        }
        if !(self.keep > 0.0 && self.keep < 1.0) {
            return Some(("window.keep", self.keep.to_string(), "must lie in (0, 1)"));
        }
        None
    }

    /// How many samples a cut of a window of `len` (of at most `n_max`) keeps.
    pub(crate) fn kept(&self, len: usize, n_max: usize) -> usize {
        let min = self.min.min((n_max / 2).max(1));
        ((len as f64 * self.keep).ceil() as usize).max(min).min(len)
    }
}

/// The adaptive window's watch: the gripper and cable displacements accumulated since
/// the last fit or check.
#[derive(Debug, Clone)]
pub(crate) struct PredictionWatch {
    dr: DVector<f64>,
    dc: DVector<f64>,
}

impl PredictionWatch {
    pub(crate) fn new(m: usize, d: usize) -> Self {
        Self {
            dr: DVector::zeros(m),
            dc: DVector::zeros(d),
        }
    }

    /// Adds one sample's displacements.
    pub(crate) fn add(&mut self, dr: &DVector<f64>, dc: &DVector<f64>) {
        self.dr += dr;
        self.dc += dc;
    }

    /// Starts over (after a fit: a new model is judged on new samples only).
    pub(crate) fn clear(&mut self) {
        self.dr.fill(0.0);
        self.dc.fill(0.0);
    }

    /// Once the grippers have moved at least `step` (scaled norm) since the last
    /// clear: the model's relative prediction error over that motion, and a clear.
    /// `None` before that, or without a model.
    pub(crate) fn verdict(
        &mut self,
        estimator: &dyn Estimator,
        scales: &[f64],
        step: f64,
    ) -> Option<f64> {
        let scaled = |v: &DVector<f64>| {
            v.iter()
                .zip(scales)
                .map(|(x, s)| (x / s).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        if scaled(&self.dr) < step {
            return None;
        }
        let error = if let Some(a) = estimator.forward() {
            let predicted = a * &self.dr;
            (&self.dc - &predicted).norm() / predicted.norm()
        } else {
            let predicted = estimator.inverse()? * &self.dc;
            scaled(&(&self.dr - &predicted)) / scaled(&predicted)
        };
        self.clear();
        // A model that predicts no motion at all has an infinite relative error.
        Some(if error.is_nan() { f64::INFINITY } else { error })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_keeps_the_newest_fraction_but_never_fewer_than_min() {
        let w = AdaptiveWindow::default();
        assert_eq!(w.kept(5000, 5000), 3750);
        assert_eq!(w.kept(240, 5000), 200);
        assert_eq!(w.kept(150, 5000), 150);
        assert!(w.check().is_none());
        // A default min above a short window's half acts as that half: `n_max: 100`
        // is accepted and its window can still be cut.
        assert_eq!(w.kept(100, 100), 75);
        assert_eq!(w.kept(60, 100), 50);
        let zero = AdaptiveWindow { min: 0, ..w };
        assert_eq!(zero.check().map(|c| c.0), Some("window.min"));
        let bad = AdaptiveWindow { keep: 1.0, ..w };
        assert_eq!(bad.check().map(|c| c.0), Some("window.keep"));
        let bad = AdaptiveWindow {
            max_error: f64::NAN,
            ..w
        };
        assert_eq!(bad.check().map(|c| c.0), Some("window.max_error"));
    }
}
