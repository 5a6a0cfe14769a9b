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
//! - A point never seen yet (hidden since the first observation) follows the cable:
//!   it is interpolated along the cable from its nearest visible neighbours (or
//!   moves with the nearest one at an end), with a large variance. The model cannot
//!   learn such a point's motion, since no sample shows it.
//!
//! With `measurement_std = 0` (a perfect tracker, the default) every visible point is
//! taken as observed, bit for bit: the planner then behaves as the thesis's does.

use nalgebra::{DMatrix, DVector, Vector3};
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
    /// length unit). `None` (default): `measurement_std / 20`.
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
    /// 0 tests the estimate itself. Without filtering `e = 0`. A goal tested after
    /// every sample (`GoalTest::EverySample`) gets hundreds of tests, so it wants a
    /// wider bound: the scenario layer uses 2 there (at 1 the lowest of the tests
    /// let Task B through at true MSEs above its threshold on 2 of 10 seeds at
    /// 0.5 mm).
    pub goal_confidence: f64,
    /// What a sample's `dc` is formed from ([`SampleSource`]). Default
    /// [`SampleSource::Estimate`].
    pub samples: SampleSource,
}

/// What the planner forms a sample's cable increment `dc` from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum SampleSource {
    /// Consecutive shape estimates (hidden points included).
    #[default]
    Estimate,
    /// Consecutive raw observations where a point was seen in both (the estimate
    /// elsewhere): the tracker's noise stays in `dc`, unbiased, and no model
    /// prediction enters it.
    Observations,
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
            samples: SampleSource::Estimate,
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
        self.process_std.unwrap_or(0.05 * self.measurement_std)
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
pub struct UpdateStats {
    /// Points the observation did not have.
    pub missing: usize,
    /// Visible points rejected as outliers.
    pub rejected: usize,
}

/// The running estimate of the tracking points (the planner keeps one; it is public
/// so that a robot's own code can filter a tracker the same way).
///
/// ```
/// use dlo_planner::{ShapeEstimate, ShapeFilterConfig};
/// use nalgebra::{DMatrix, DVector};
///
/// // Two points; the gripper (1 DOF) moves both along x, the second twice as far.
/// let first = DVector::from_vec(vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
/// let mut est = ShapeEstimate::new(ShapeFilterConfig::for_tracker(0.1), &first, &[true; 2])?;
/// est.set_forward(DMatrix::from_column_slice(6, 1, &[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]))?;
/// // The gripper moved by 0.5; the tracker lost the second point.
/// let seen = DVector::from_vec(vec![0.52, 0.01, -0.02, f64::NAN, f64::NAN, f64::NAN]);
/// let stats = est.step(&DVector::from_vec(vec![0.5]), &seen, &[true, false])?;
/// assert_eq!(stats.missing, 1);
/// // The hidden point is where the model says: 1 + 2 * 0.5.
/// assert!((est.points()[3] - 2.0).abs() < 1e-12);
/// # Ok::<(), dlo_planner::ConfigError>(())
/// ```
#[derive(Debug, Clone)]
pub struct ShapeEstimate {
    config: ShapeFilterConfig,
    /// The estimate, flattened like an observation.
    c: DVector<f64>,
    /// Variance per point (per coordinate); `INFINITY` before a point was ever seen.
    var: Vec<f64>,
    rejections: Vec<u32>,
    /// Whether each point was ever visible.
    seen: Vec<bool>,
    /// The forward model used to predict (`d x m`), once the estimator has one.
    forward: Option<DMatrix<f64>>,
}

/// Lengths agree (`3 N_t` coordinates, `N_t` flags) and visible points are finite.
fn check_observation(points: &DVector<f64>, visible: &[bool]) -> Result<(), ConfigError> {
    if points.len() != 3 * visible.len() {
        return Err(ConfigError::DimensionMismatch {
            field: "visible".into(),
            expected: points.len() / 3,
            got: visible.len(),
        });
    }
    let bad = (0..points.len()).find(|&k| visible[k / 3] && !points[k].is_finite());
    match bad {
        Some(k) => Err(ConfigError::InvalidParameter {
            field: format!("points[{k}]"),
            value: points[k].to_string(),
            rule: "a visible point must be finite",
        }),
        None => Ok(()),
    }
}

/// The median of a chi-square variable with 3 degrees of freedom.
const CHI2_3_MEDIAN: f64 = 2.365_973_884_375_338;

/// The density of that variable at its median.
const CHI2_3_DENSITY_AT_MEDIAN: f64 = 0.2;

/// Variance of a point interpolated from its neighbours, in units of the
/// measurement variance.
const INTERPOLATED_VARIANCE: f64 = 100.0;

impl ShapeEstimate {
    /// The estimate after the first observation `points` (flattened, `3 N_t`), with
    /// `visible` one flag per point (hidden points may hold NaN).
    ///
    /// # Errors
    /// [`ConfigError`] for a bad setting, mismatched lengths, no visible point or a
    /// non-finite visible coordinate.
    pub fn new(
        config: ShapeFilterConfig,
        points: &DVector<f64>,
        visible: &[bool],
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        check_observation(points, visible)?;
        if !visible.contains(&true) {
            return Err(ConfigError::InvalidParameter {
                field: "visible".into(),
                value: "all false".into(),
                rule: "the first observation must show at least one point",
            });
        }
        Ok(Self::new_unchecked(config, points, visible))
    }

    /// [`new`](Self::new) for inputs the planner has validated.
    pub(crate) fn new_unchecked(
        config: ShapeFilterConfig,
        points: &DVector<f64>,
        visible: &[bool],
    ) -> Self {
        let n = visible.len();
        let r = config.measurement_std.powi(2);
        let mut est = Self {
            config,
            c: points.clone(),
            var: vec![r; n],
            rejections: vec![0; n],
            seen: visible.to_vec(),
            forward: None,
        };
        est.fill_unseen(visible);
        est
    }

    /// The estimate, flattened `[x0, y0, z0, x1, ...]`.
    pub fn points(&self) -> &DVector<f64> {
        &self.c
    }

    /// The RMS point error the estimate believes it has, `sqrt(3 mean P_i)` (0
    /// without filtering).
    pub fn rms_error(&self) -> f64 {
        if !self.config.is_active() {
            return 0.0;
        }
        // Summed in order, as a collected list would be, without allocating: the goal
        // test after every sample calls this once per sample.
        let (sum, count) = self
            .var
            .iter()
            .filter(|v| v.is_finite())
            .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
        let mean = sum / count.max(1) as f64;
        (3.0 * mean).sqrt()
    }

    /// The upper bound of the true MSE that the goal test compares with `eps`
    /// ([`ShapeFilterConfig::goal_confidence`]), for the estimate's MSE `mse`.
    pub fn goal_test_mse(&self, mse: f64) -> f64 {
        let e = self.config.goal_confidence * self.rms_error();
        if e == 0.0 {
            return mse;
        }
        (mse.sqrt() + e).powi(2)
    }

    /// Sets the forward model `A` (`d x m`, `dc = A dr`) used to predict.
    ///
    /// # Errors
    /// [`ConfigError`] if `A` has not `3 N_t` rows or holds a non-finite entry.
    pub fn set_forward(&mut self, a: DMatrix<f64>) -> Result<(), ConfigError> {
        if a.nrows() != self.c.len() {
            return Err(ConfigError::DimensionMismatch {
                field: "forward.rows".into(),
                expected: self.c.len(),
                got: a.nrows(),
            });
        }
        if a.iter().any(|v| !v.is_finite()) {
            return Err(non_finite("forward"));
        }
        self.forward = Some(a);
        Ok(())
    }

    /// Predicts the effect of the gripper increment `dr` and takes in the observation.
    ///
    /// # Errors
    /// [`ConfigError`] for mismatched lengths (`dr` against the forward model's
    /// columns) or a non-finite visible coordinate; the estimate is then unchanged.
    pub fn step(
        &mut self,
        dr: &DVector<f64>,
        points: &DVector<f64>,
        visible: &[bool],
    ) -> Result<UpdateStats, ConfigError> {
        check_observation(points, visible)?;
        if points.len() != self.c.len() {
            return Err(ConfigError::DimensionMismatch {
                field: "points".into(),
                expected: self.c.len(),
                got: points.len(),
            });
        }
        if let Some(a) = &self.forward
            && a.ncols() != dr.len()
        {
            return Err(ConfigError::DimensionMismatch {
                field: "dr".into(),
                expected: a.ncols(),
                got: dr.len(),
            });
        }
        if dr.iter().any(|v| !v.is_finite()) {
            return Err(non_finite("dr"));
        }
        Ok(self.step_unchecked(dr, points, visible))
    }

    /// [`step`](Self::step) for inputs the planner has validated.
    pub(crate) fn step_unchecked(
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
        let before = self.c.clone();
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
        self.follow_unseen(visible, &before);
        for (ever, &now) in self.seen.iter_mut().zip(visible) {
            *ever |= now;
        }
        stats
    }

    /// Points never seen have no motion of their own in the samples, so the model
    /// cannot learn to predict them: they follow the cable instead, on the straight
    /// line between their nearest visible neighbours, or, at an end of the cable,
    /// moving as the nearest visible point moved in this update.
    fn follow_unseen(&mut self, visible: &[bool], before: &DVector<f64>) {
        if self.seen.iter().all(|s| *s) {
            return;
        }
        let known: Vec<usize> = (0..visible.len()).filter(|&i| visible[i]).collect();
        for i in (0..visible.len()).filter(|&i| !self.seen[i] && !visible[i]) {
            let value = match neighbours(&known, i) {
                (Some(a), Some(b)) => self.between(a, b, i),
                (Some(j), None) | (None, Some(j)) => {
                    self.c.fixed_rows::<3>(3 * i)
                        + (self.c.fixed_rows::<3>(3 * j) - before.fixed_rows::<3>(3 * j))
                }
                (None, None) => continue,
            };
            self.c.fixed_rows_mut::<3>(3 * i).copy_from(&value);
        }
    }

    /// Inflates the predicted variances when the prediction, not the tracker, is
    /// wrong: an outlier is one point's error, a wrong model moves every point's
    /// innovation. If the median normalised innovation `|nu|^2 / S` of the visible
    /// points exceeds the median of a chi-square variable with 3 degrees of freedom
    /// by more than the sample median's own scatter (three standard errors),
    /// every visible point's `S` is scaled by their ratio (a fading-memory filter),
    /// so the gate and the gains judge the points against the error the prediction
    /// really has. Hidden points are left alone: no innovation would shrink their
    /// variance again.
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
        // The sample median of `n` inliers scatters by about `1 / (2 f sqrt(n))`,
        // `f = 0.2` the density at the median: fade only beyond three of those.
        let significant = 1.0
            + 3.0 / (2.0 * CHI2_3_DENSITY_AT_MEDIAN * (nis.len() as f64).sqrt()) / CHI2_3_MEDIAN;
        if ratio > significant {
            for (v, _) in self
                .var
                .iter_mut()
                .zip(visible)
                .filter(|(v, seen)| **seen && v.is_finite())
            {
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
            let value = match neighbours(&known, i) {
                (Some(a), Some(b)) => self.between(a, b, i),
                (Some(j), None) | (None, Some(j)) => self.c.fixed_rows::<3>(3 * j).into_owned(),
                (None, None) => continue,
            };
            self.c.fixed_rows_mut::<3>(3 * i).copy_from(&value);
            self.var[i] = big;
        }
    }

    /// Point `i`'s place on the straight line (by index, i.e. arc length) between the
    /// estimates of points `a < i < b`.
    fn between(&self, a: usize, b: usize, i: usize) -> Vector3<f64> {
        let t = (i - a) as f64 / (b - a) as f64;
        self.c.fixed_rows::<3>(3 * a) * (1.0 - t) + self.c.fixed_rows::<3>(3 * b) * t
    }
}

/// The nearest entries of the sorted `known` below and above `i`.
fn neighbours(known: &[usize], i: usize) -> (Option<usize>, Option<usize>) {
    let after = known.partition_point(|&k| k < i);
    (
        after.checked_sub(1).map(|j| known[j]),
        known.get(after).copied(),
    )
}

/// The error of a non-finite `field`.
fn non_finite(field: &str) -> ConfigError {
    ConfigError::InvalidParameter {
        field: field.into(),
        value: "a non-finite entry".into(),
        rule: "must be finite",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr_free::gaussian;

    /// Gaussian draws without another dependency (Box-Muller on the seeded RNG).
    mod rand_distr_free {
        use rand::Rng;
        pub(super) fn gaussian(rng: &mut impl Rng) -> f64 {
            let u: f64 = rng.random::<f64>().max(1e-300);
            let v: f64 = rng.random();
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    const N: usize = 40;

    /// A cable of `N` points along x, moved by a 2-DOF gripper: point `i` moves by
    /// `w_i (dr_x, dr_y, 0)`, `w_i = i / N` (the far end with the gripper).
    fn jacobian() -> DMatrix<f64> {
        DMatrix::from_fn(3 * N, 2, |row, col| {
            let w = (row / 3) as f64 / N as f64;
            if row % 3 == col { w } else { 0.0 }
        })
    }

    fn truth_at(r: &DVector<f64>) -> DVector<f64> {
        let mut c = DVector::from_fn(
            3 * N,
            |row, _| if row % 3 == 0 { (row / 3) as f64 } else { 0.0 },
        );
        c += jacobian() * r;
        c
    }

    fn observe(truth: &DVector<f64>, sigma: f64, rng: &mut ChaCha8Rng) -> DVector<f64> {
        truth.map(|v| v + sigma * gaussian(rng))
    }

    fn rms(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
        ((a - b).norm_squared() / N as f64).sqrt()
    }

    /// Drives the gripper around a circle of radius 5 in 400 increments and returns
    /// the RMS point error of the estimate over the last 200 observations.
    fn track(
        config: ShapeFilterConfig,
        model: Option<DMatrix<f64>>,
        corrupt: impl Fn(usize, &mut DVector<f64>, &mut Vec<bool>, &mut ChaCha8Rng),
    ) -> (f64, usize, usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut r = DVector::zeros(2);
        let all = vec![true; N];
        let mut est = ShapeEstimate::new_unchecked(
            config,
            &observe(&truth_at(&r), config.measurement_std, &mut rng),
            &all,
        );
        if let Some(a) = model {
            est.set_forward(a).unwrap();
        }
        let (mut sum, mut count, mut rejected, mut missing) = (0.0, 0, 0, 0);
        for k in 0..400 {
            let t = k as f64 / 400.0 * std::f64::consts::TAU;
            let dr =
                DVector::from_vec(vec![-t.sin(), t.cos()]) * (5.0 * std::f64::consts::TAU / 400.0);
            r += &dr;
            let truth = truth_at(&r);
            let mut z = observe(&truth, config.measurement_std, &mut rng);
            let mut visible = all.clone();
            corrupt(k, &mut z, &mut visible, &mut rng);
            let stats = est.step_unchecked(&dr, &z, &visible);
            rejected += stats.rejected;
            missing += stats.missing;
            if k >= 200 {
                sum += rms(est.points(), &truth).powi(2);
                count += 1;
            }
        }
        ((sum / count as f64).sqrt(), rejected, missing)
    }

    fn noisy(sigma: f64) -> ShapeFilterConfig {
        ShapeFilterConfig::for_tracker(sigma)
    }

    #[test]
    fn the_estimate_is_closer_to_the_truth_than_the_observations() {
        let sigma = 1.0;
        // Raw observations are off by sqrt(3) sigma per point.
        let (filtered, rejected, _) = track(noisy(sigma), Some(jacobian()), |_, _, _, _| {});
        assert!(filtered < 0.35 * 3f64.sqrt() * sigma, "rms {filtered}");
        // About one inlier in a thousand is gated out.
        assert!(rejected < 40, "{rejected} rejected");
    }

    #[test]
    fn a_wrong_model_is_caught_by_the_fading() {
        let sigma = 0.5;
        let wrong = jacobian() * 0.5;
        let (faded, _, _) = track(noisy(sigma), Some(wrong), |_, _, _, _| {});
        // Still better than the raw observations, not stuck on the model.
        assert!(faded < 0.8 * 3f64.sqrt() * sigma, "rms {faded}");
    }

    #[test]
    fn outliers_are_gated_out() {
        let sigma = 0.5;
        let corrupt = |_: usize, z: &mut DVector<f64>, _: &mut Vec<bool>, rng: &mut ChaCha8Rng| {
            use rand::Rng;
            for i in 0..N {
                if rng.random_bool(0.05) {
                    z[3 * i] += 10.0;
                }
            }
        };
        let (with, rejected, _) = track(noisy(sigma), Some(jacobian()), corrupt);
        let (clean, _, _) = track(noisy(sigma), Some(jacobian()), |_, _, _, _| {});
        assert!(with < 1.3 * clean, "with outliers {with}, without {clean}");
        // 5 % of 40 points over 400 observations: about 800 outliers.
        assert!((650..950).contains(&rejected), "{rejected} rejected");
    }

    #[test]
    fn hidden_runs_are_predicted_by_the_model() {
        let sigma = 0.5;
        for (lo, hi) in [(0, 6), (17, 23), (34, 40)] {
            let hide =
                move |_: usize, z: &mut DVector<f64>, v: &mut Vec<bool>, _: &mut ChaCha8Rng| {
                    for i in lo..hi {
                        v[i] = false;
                        z.fixed_rows_mut::<3>(3 * i).fill(f64::NAN);
                    }
                };
            let (err, _, missing) = track(noisy(sigma), Some(jacobian()), hide);
            assert_eq!(missing, 400 * (hi - lo));
            assert!(
                err.is_finite() && err < 0.6 * 3f64.sqrt() * sigma,
                "run {lo}..{hi}: rms {err}"
            );
        }
    }

    #[test]
    fn points_hidden_at_the_start_are_interpolated_then_taken_as_seen() {
        let truth = truth_at(&DVector::zeros(2));
        let mut z = truth.clone();
        let mut visible = vec![true; N];
        for i in [0, 1, 20, 21, N - 1] {
            visible[i] = false;
            z.fixed_rows_mut::<3>(3 * i).fill(f64::NAN);
        }
        let mut est = ShapeEstimate::new_unchecked(noisy(0.5), &z, &visible);
        let c = est.points().clone();
        assert!(c.iter().all(|v| v.is_finite()));
        // Between 19 and 22 linearly; at the ends the nearest visible point.
        assert!((c[3 * 20] - 20.0).abs() < 1e-12 && (c[3 * 21] - 21.0).abs() < 1e-12);
        assert_eq!(c[0], 2.0);
        assert_eq!(c[3 * (N - 1)], (N - 2) as f64);
        // The next observation that shows them is taken (almost) as it is.
        est.step_unchecked(&DVector::zeros(2), &truth, &[true; N]);
        assert!((est.points()[0] - 0.0).abs() < 0.02, "{}", est.points()[0]);
    }

    #[test]
    fn a_point_never_seen_follows_its_neighbours() {
        // No model at all: only the neighbours can tell where point 20 went.
        let mut visible = vec![true; N];
        visible[20] = false;
        let mut r = DVector::zeros(2);
        let mut est = ShapeEstimate::new_unchecked(noisy(0.01), &truth_at(&r), &visible);
        for _ in 0..50 {
            let dr = DVector::from_vec(vec![0.1, 0.05]);
            r += &dr;
            est.step_unchecked(&dr, &truth_at(&r), &visible);
        }
        let truth = truth_at(&r);
        let err = (est.points().fixed_rows::<3>(60) - truth.fixed_rows::<3>(60)).norm();
        // Linear along the cable here, so the interpolation is exact to rounding.
        assert!(err < 1e-9, "error {err}");
    }

    #[test]
    fn a_perfect_tracker_passes_the_observations_through() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let z0 = observe(&truth_at(&DVector::zeros(2)), 0.3, &mut rng);
        let mut est = ShapeEstimate::new_unchecked(ShapeFilterConfig::default(), &z0, &[true; N]);
        est.set_forward(jacobian()).unwrap();
        let z1 = observe(&truth_at(&DVector::from_vec(vec![1.0, 0.5])), 0.3, &mut rng);
        est.step_unchecked(&DVector::from_vec(vec![1.0, 0.5]), &z1, &[true; N]);
        assert_eq!(est.points(), &z1);
        assert_eq!(est.goal_test_mse(2.0), 2.0);
    }

    #[test]
    fn the_goal_test_bounds_the_true_mse_from_above() {
        let mut est =
            ShapeEstimate::new_unchecked(noisy(1.0), &truth_at(&DVector::zeros(2)), &[true; N]);
        let e = est.rms_error();
        assert!((e - 3f64.sqrt()).abs() < 1e-12, "{e}");
        assert_eq!(est.goal_test_mse(4.0), (2.0 + e).powi(2));
        est.config.goal_confidence = 2.0;
        assert_eq!(est.goal_test_mse(4.0), (2.0 + 2.0 * e).powi(2));
        est.config.goal_confidence = 0.0;
        assert_eq!(est.goal_test_mse(4.0), 4.0);
    }

    #[test]
    fn bad_settings_name_their_field() {
        let bad = ShapeFilterConfig {
            gate: 0.0,
            ..ShapeFilterConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("shape_filter.gate")
        );
        let bad = ShapeFilterConfig::for_tracker(f64::NAN);
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("measurement_std")
        );
    }
}
