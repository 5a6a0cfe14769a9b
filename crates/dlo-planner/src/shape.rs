//! The shape estimate: the cable's tracking points as the planner believes them to be,
//! from noisy, partial observations (a Kalman filter per point whose process model is
//! the local model itself).
//!
//! A tracker reports each point with an error of about `sigma` per coordinate, now
//! and then a gross outlier, and no point at all where a gripper or a peg hides the
//! cable. The planner decides, tests its goals and forms its samples on this estimate
//! instead of the raw observation.
//!
//! **The filter.** Each tracking point `i` has an estimate `c_i` and one isotropic
//! variance `P_i` (the three coordinates share it: a tracker's error has no preferred
//! direction, and a scalar keeps an update at a few hundred flops for 85 points).
//! - *Predict* with the gripper increment observed since the last estimate:
//!   `c_i += A_i dr`, `A` the local model's forward Jacobian (the estimator's own, or
//!   the pseudo-inverse of its `G`), and
//!   `P_i += (model_error |A_i dr|)^2 + process_std^2`. Before any model exists the
//!   prediction is "no motion" and the measurement is taken as it is (gain 1).
//! - *Update* every visible point with its observation `z_i`: the innovation
//!   `nu = z_i - c_i` has variance `S = P_i + sigma^2` per coordinate; if
//!   `|nu|^2 / S` exceeds [`ShapeFilterConfig::gate`] the point is an outlier and is
//!   not used (after [`ShapeFilterConfig::max_rejections`] rejections in a row it is
//!   taken as it is: the model, not the tracker, was wrong); otherwise
//!   `c_i += K nu`, `P_i = (1 - K) P_i` with `K = P_i / S`.
//! - A hidden point keeps its prediction, and its variance grows.
//! - A point never seen yet (hidden in the first observation) is interpolated along
//!   the cable from its nearest visible neighbours, with a large variance.
//!
//! With `measurement_std = 0` (a perfect tracker, the default) every visible point is
//! taken as observed, bit for bit: the planner then behaves as the thesis's does.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Settings of the shape estimate ([`PlannerConfig::shape_filter`](crate::PlannerConfig::shape_filter)).
///
/// The defaults are a perfect tracker: observations are used as they are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShapeFilterConfig {
    /// The tracker's error, standard deviation per coordinate, in the scene's length
    /// unit. `0` (default): no filtering, visible points are used as observed.
    pub measurement_std: f64,
    /// The local model's prediction error per point, relative to the predicted
    /// displacement `|A_i dr|`. Default 0.3: the model explains most of the motion
    /// of one increment.
    pub model_error: f64,
    /// Unexplained motion per increment, standard deviation per coordinate (scene
    /// length unit). `None` (default): a tenth of `measurement_std`.
    pub process_std: Option<f64>,
    /// Outlier gate on `|nu|^2 / S` (a chi-square variable with 3 degrees of freedom
    /// for an inlier). Default 16: an inlier is rejected about once in 1 000.
    pub gate: f64,
    /// Rejections in a row after which a point's observation is taken as it is.
    /// Default 8.
    pub max_rejections: u32,
    /// How many of the estimate's standard errors the goal test allows for: a goal
    /// counts as reached when `(sqrt(mse(c_est)) + k e)^2 <= eps`, with `e` the
    /// estimate's RMS point error (`sqrt(3 mean P_i)`), an upper bound of the true
    /// MSE by the triangle inequality when the error is at most `k e`. Default 1;
    /// 0 tests the estimate itself. Without filtering `e = 0`.
    pub goal_confidence: f64,
}

impl Default for ShapeFilterConfig {
    fn default() -> Self {
        Self {
            measurement_std: 0.0,
            model_error: 0.3,
            process_std: None,
            gate: 16.0,
            max_rejections: 8,
            goal_confidence: 1.0,
        }
    }
}

impl ShapeFilterConfig {
    /// A filter for a tracker with error `measurement_std` per coordinate and every
    /// other setting at its default.
    pub fn for_tracker(measurement_std: f64) -> Self {
        Self {
            measurement_std,
            ..Self::default()
        }
    }

    /// Whether observations are filtered at all (`measurement_std > 0`).
    pub fn is_active(&self) -> bool {
        self.measurement_std > 0.0
    }

    fn process_std(&self) -> f64 {
        self.process_std.unwrap_or(0.1 * self.measurement_std)
    }

    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &str, value: f64, rule: &'static str| ConfigError::InvalidParameter {
            field: format!("shape_filter.{field}"),
            value: value.to_string(),
            rule,
        };
        for (field, value) in [
            ("measurement_std", self.measurement_std),
            ("model_error", self.model_error),
            ("process_std", self.process_std.unwrap_or(0.0)),
            ("goal_confidence", self.goal_confidence),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(bad(field, value, "must be finite and >= 0"));
            }
        }
        if !(self.gate.is_finite() && self.gate > 0.0) {
            return Err(bad("gate", self.gate, "must be finite and > 0"));
        }
        Ok(())
    }
}

/// What one update did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct UpdateStats {
    /// Points the observation did not have.
    pub missing: usize,
    /// Visible points rejected as outliers.
    pub rejected: usize,
}

/// The running estimate of the tracking points.
#[derive(Debug, Clone)]
pub(crate) struct ShapeEstimate {
    config: ShapeFilterConfig,
    /// The estimate, flattened like an observation.
    c: DVector<f64>,
    /// Variance per point (per coordinate); `INFINITY` before a point was ever seen.
    var: Vec<f64>,
    rejections: Vec<u32>,
    /// The forward model used to predict (`d x m`), once the estimator has one.
    forward: Option<DMatrix<f64>>,
}

/// The median of a chi-square variable with 3 degrees of freedom.
const CHI2_3_MEDIAN: f64 = 2.365_973_884_375_338;

/// Variance of a point interpolated from its neighbours, in units of the
/// measurement variance.
const INTERPOLATED_VARIANCE: f64 = 100.0;

impl ShapeEstimate {
    /// The estimate after the first observation (`visible` has one flag per point).
    pub(crate) fn new(config: ShapeFilterConfig, points: &DVector<f64>, visible: &[bool]) -> Self {
        let n = visible.len();
        let r = config.measurement_std.powi(2);
        let mut est = Self {
            config,
            c: points.clone(),
            var: vec![r; n],
            rejections: vec![0; n],
            forward: None,
        };
        est.fill_unseen(visible);
        est
    }

    /// The estimate, flattened `[x0, y0, z0, x1, ...]`.
    pub(crate) fn points(&self) -> &DVector<f64> {
        &self.c
    }

    /// The RMS point error the estimate believes it has, `sqrt(3 mean P_i)` (0
    /// without filtering).
    pub(crate) fn rms_error(&self) -> f64 {
        if !self.config.is_active() {
            return 0.0;
        }
        let finite: Vec<f64> = self.var.iter().copied().filter(|v| v.is_finite()).collect();
        let mean = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
        (3.0 * mean).sqrt()
    }

    /// The upper bound of the true MSE that the goal test compares with `eps`
    /// ([`ShapeFilterConfig::goal_confidence`]), for the estimate's MSE `mse`.
    pub(crate) fn goal_test_mse(&self, mse: f64) -> f64 {
        let e = self.config.goal_confidence * self.rms_error();
        if e == 0.0 {
            return mse;
        }
        (mse.sqrt() + e).powi(2)
    }

    /// Sets the forward model used to predict (`d x m`).
    pub(crate) fn set_forward(&mut self, a: DMatrix<f64>) {
        self.forward = Some(a);
    }

    /// Predicts the effect of the gripper increment `dr` and takes in the observation.
    pub(crate) fn step(
        &mut self,
        dr: &DVector<f64>,
        points: &DVector<f64>,
        visible: &[bool],
    ) -> UpdateStats {
        self.predict(dr);
        self.update(points, visible)
    }

    fn predict(&mut self, dr: &DVector<f64>) {
        let q0 = self.config.process_std().powi(2);
        let moved = dr.iter().any(|v| *v != 0.0);
        match (&self.forward, moved) {
            (Some(a), true) => {
                let dc = a * dr;
                let k = self.config.model_error;
                for (i, v) in self.var.iter_mut().enumerate() {
                    let step = dc.fixed_rows::<3>(3 * i);
                    *v += (k * k) * step.norm_squared() + q0;
                }
                self.c += dc;
            }
            (None, true) => {
                // No model: the motion is unknown, the next observation is taken as is.
                self.var.iter_mut().for_each(|v| *v = f64::INFINITY);
            }
            (_, false) => self.var.iter_mut().for_each(|v| *v += q0),
        }
    }

    fn update(&mut self, points: &DVector<f64>, visible: &[bool]) -> UpdateStats {
        let r = self.config.measurement_std.powi(2);
        let held = INTERPOLATED_VARIANCE * r.max(f64::MIN_POSITIVE);
        let mut stats = UpdateStats::default();
        if r > 0.0 {
            self.fade(points, visible);
        }
        for (i, &seen) in visible.iter().enumerate() {
            if !seen {
                stats.missing += 1;
                // A hidden point whose motion is unknown keeps its last estimate.
                if !self.var[i].is_finite() {
                    self.var[i] = held;
                }
                continue;
            }
            let z = points.fixed_rows::<3>(3 * i);
            let prior = self.var[i];
            if r == 0.0 || !prior.is_finite() {
                self.c.fixed_rows_mut::<3>(3 * i).copy_from(&z);
                self.var[i] = r;
                self.rejections[i] = 0;
                continue;
            }
            let nu = z - self.c.fixed_rows::<3>(3 * i);
            let s = prior + r;
            if nu.norm_squared() / s > self.config.gate
                && self.rejections[i] < self.config.max_rejections
            {
                self.rejections[i] += 1;
                stats.rejected += 1;
                continue;
            }
            let (gain, var) = if self.rejections[i] >= self.config.max_rejections {
                (1.0, r)
            } else {
                (prior / s, prior * r / s)
            };
            self.c.fixed_rows_mut::<3>(3 * i).axpy(gain, &nu, 1.0);
            self.var[i] = var;
            self.rejections[i] = 0;
        }
        stats
    }

    /// Inflates the predicted variances when the prediction, not the tracker, is
    /// wrong: an outlier is one point's error, a wrong model moves every point's
    /// innovation. If the median normalised innovation `|nu|^2 / S` of the visible
    /// points exceeds the median of a chi-square variable with 3 degrees of freedom,
    /// every `S` is scaled by their ratio (a fading-memory filter), so the gate and
    /// the gains judge the points against the error the prediction really has.
    fn fade(&mut self, points: &DVector<f64>, visible: &[bool]) {
        let r = self.config.measurement_std.powi(2);
        let mut nis: Vec<f64> = visible
            .iter()
            .enumerate()
            .filter(|(i, seen)| **seen && self.var[*i].is_finite())
            .map(|(i, _)| {
                let nu = points.fixed_rows::<3>(3 * i) - self.c.fixed_rows::<3>(3 * i);
                nu.norm_squared() / (self.var[i] + r)
            })
            .collect();
        if nis.is_empty() {
            return;
        }
        let mid = nis.len() / 2;
        let (_, median, _) = nis.select_nth_unstable_by(mid, f64::total_cmp);
        let ratio = *median / CHI2_3_MEDIAN;
        if ratio > 1.0 {
            for v in self.var.iter_mut().filter(|v| v.is_finite()) {
                *v = (*v + r) * ratio - r;
            }
        }
    }

    /// Points hidden in the first observation are interpolated along the cable from
    /// the nearest visible points (or copied from the one neighbour at an end), with a
    /// large variance, so that the first observation that shows them is taken as is.
    fn fill_unseen(&mut self, visible: &[bool]) {
        let known: Vec<usize> = (0..visible.len()).filter(|&i| visible[i]).collect();
        if known.is_empty() || known.len() == visible.len() {
            return;
        }
        let big =
            INTERPOLATED_VARIANCE * self.config.measurement_std.powi(2).max(f64::MIN_POSITIVE);
        for i in 0..visible.len() {
            if visible[i] {
                continue;
            }
            let after = known.partition_point(|&k| k < i);
            let value = match (after.checked_sub(1).map(|j| known[j]), known.get(after)) {
                (Some(a), Some(&b)) => {
                    let t = (i - a) as f64 / (b - a) as f64;
                    self.c.fixed_rows::<3>(3 * a) * (1.0 - t) + self.c.fixed_rows::<3>(3 * b) * t
                }
                (Some(a), None) => self.c.fixed_rows::<3>(3 * a).into_owned(),
                (None, Some(&b)) => self.c.fixed_rows::<3>(3 * b).into_owned(),
                (None, None) => continue,
            };
            self.c.fixed_rows_mut::<3>(3 * i).copy_from(&value);
            self.var[i] = big;
        }
    }
}
