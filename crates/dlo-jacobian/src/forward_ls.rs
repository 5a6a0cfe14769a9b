//! [`ForwardLeastSquares`]: the forward Jacobian by least squares, then its damped
//! pseudo-inverse.
//!
//! `A = argmin ||Y Aᵀ - X||²` (eq. 2.7 fitted on the window, samples as rows,
//! `X = dC`, `Y = dR`), solved in scaled coordinates `Y_s = Y diag(1/s)` from the
//! small statistics `YᵀY` (`m x m`) and `YᵀX` (`m x d`), kept incrementally:
//!
//! `A_sᵀ = (Y_sᵀY_s)⁻¹ Y_sᵀX`, then `G_s = (A_sᵀA_s + μ² I)⁻¹ A_sᵀ`,
//!
//! with `μ = damping · σ_max(A_s)` and the directions of `A_s` with
//! `σ_i ≤ rcond σ_max` dropped. The exposed matrices are unscaled:
//! `A = A_s diag(1/s)`, `G = diag(s) G_s`. A refit costs `O(m² d)`, independent of
//! the window size.
//!
//! The forward problem is well posed when the gripper increments excite every
//! DOF: `Y_s` must have full column rank `m` (singular values above
//! `rcond σ_max`). When it has not, and a model was fitted before, the refit keeps
//! that model in the directions the window leaves undetermined and fits the others
//! ([`ForwardLsConfig::keep_unexcited`], the default); without a previous model, or
//! with the option off, it fails with [`JacobianError::RankDeficient`] and the last
//! good model stays.
//!
//! Drift of the running statistics is handled as in
//! [`InverseLeastSquares`](crate::InverseLeastSquares): a rebuild from the raw
//! window every `recompute_every` observes (at a refit), or when out of step.
//!
//! In the [`FitReport`](crate::FitReport), `rank` and `condition_number` are
//! those of the scaled gripper data `Y_s` and `residual_rms` is the RMS over the
//! window of `||dc - A dr||` (mm), computed from the statistics.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{JacobianError, check_samples, check_window};
use crate::estimator::{DofScales, Estimator, FitReport};
use crate::forward_model::{damped_inverse, forward_from_moments};
use crate::linalg::SymEig;
use crate::moments::Moments;
use crate::params::{check_at_least, check_dims, check_f64, check_rcond, resolve_scales};
use crate::window::{Sample, SampleWindow};

/// Configuration of [`ForwardLeastSquares`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForwardLsConfig {
    /// Rank cut, relative to the largest singular value, used both for `Y_s`
    /// (which must keep all `m` directions) and for `A_s` in the pseudo-inverse.
    /// Default `1e-7`; must be in `[1.5e-8, 1)`.
    pub rcond: f64,
    /// Damping of the pseudo-inverse, relative: `μ = damping · σ_max(A_s)`.
    /// Default `1e-3` (a direction with `σ = σ_max` is inverted to a relative
    /// `1e-6`, one with `σ = 1e-3 σ_max` is halved); must be finite and `>= 0`.
    pub damping: f64,
    /// Fewest samples a refit accepts; `None` means `m`. Must be at least 1.
    pub min_samples: Option<usize>,
    /// Rebuild the statistics from the raw window at a refit once this many
    /// observes have happened since the last rebuild. Default `10_000`.
    pub recompute_every: u64,
    /// Per-DOF scales of `dr`; `None` means unit scales (the thesis).
    pub scales: Option<DofScales>,
    /// When the window does not excite every DOF and a model was fitted before: keep
    /// that model in the directions the window leaves undetermined and fit the
    /// others (`true`, the default), or refuse the refit (`false`). A window whose
    /// decisions moved few of the DOF then still updates the model where it has data,
    /// instead of leaving all of it stale.
    pub keep_unexcited: bool,
}

impl Default for ForwardLsConfig {
    fn default() -> Self {
        Self {
            rcond: 1e-7,
            damping: 1e-3,
            min_samples: None,
            recompute_every: 10_000,
            scales: None,
            keep_unexcited: true,
        }
    }
}

impl ForwardLsConfig {
    /// Checks every field against its rule for `m` DOF.
    ///
    /// # Errors
    /// [`JacobianError::InvalidParameter`] or, for the scales,
    /// [`JacobianError::DimensionMismatch`].
    pub fn validate(&self, m: usize) -> Result<(), JacobianError> {
        check_rcond("rcond", self.rcond)?;
        check_f64(
            "damping",
            self.damping,
            |v| v >= 0.0,
            "must be finite and >= 0",
        )?;
        if let Some(n) = self.min_samples {
            check_at_least("min_samples", n as u64, 1, "must be at least 1")?;
        }
        check_at_least(
            "recompute_every",
            self.recompute_every,
            1,
            "must be at least 1",
        )?;
        resolve_scales(&self.scales, m)?;
        Ok(())
    }
}

/// Forward Jacobian by least squares from incremental statistics, inverted by a
/// damped pseudo-inverse.
#[derive(Debug)]
pub struct ForwardLeastSquares {
    m: usize,
    d: usize,
    config: ForwardLsConfig,
    scales: Vec<f64>,
    min_samples: usize,
    moments: Moments,
    eig: SymEig,
    a: Option<DMatrix<f64>>,
    g: Option<DMatrix<f64>>,
    a_next: DMatrix<f64>,
    g_next: DMatrix<f64>,
}

impl ForwardLeastSquares {
    /// A new estimator for `m` gripper DOF and `d` cable coordinates.
    ///
    /// # Errors
    /// A zero dimension or a config field that breaks its rule.
    pub fn new(m: usize, d: usize, config: ForwardLsConfig) -> Result<Self, JacobianError> {
        check_dims(m, d)?;
        config.validate(m)?;
        let scales = resolve_scales(&config.scales, m)?;
        Ok(Self {
            m,
            d,
            min_samples: config.min_samples.unwrap_or(m),
            config,
            scales,
            moments: Moments::new(m, d, false),
            eig: SymEig::new(m),
            a: None,
            g: None,
            a_next: DMatrix::zeros(d, m),
            g_next: DMatrix::zeros(m, d),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ForwardLsConfig {
        &self.config
    }

    /// Rebuilds the sufficient statistics from the raw samples in `window`.
    ///
    /// # Errors
    /// A dimension mismatch between the window and the estimator.
    pub fn rebuild_statistics(&mut self, window: &SampleWindow) -> Result<(), JacobianError> {
        check_window(window, self.m, self.d)?;
        self.moments.rebuild(window, None);
        Ok(())
    }

    /// How far the running statistics have drifted from a from-scratch recompute
    /// (see [`InverseLeastSquares::statistics_drift`](crate::InverseLeastSquares::statistics_drift)).
    ///
    /// # Errors
    /// A dimension mismatch, or an out-of-step window.
    pub fn statistics_drift(&self, window: &SampleWindow) -> Result<f64, JacobianError> {
        check_window(window, self.m, self.d)?;
        if !self.moments.in_step_with(window) {
            return Err(JacobianError::InvalidParameter {
                field: "window",
                value: format!("{} samples, {} pushes", window.len(), window.pushes()),
                rule: "must be the window this estimator observed",
            });
        }
        let mut fresh = Moments::new(self.m, self.d, false);
        fresh.rebuild(window, None);
        Ok(self.moments.relative_difference(&fresh))
    }
}

/// Batch forward least squares on the raw window, shared by the recursive
/// estimators' initialisation. Returns the unscaled `A` and the report.
pub(crate) fn batch_forward(
    window: &SampleWindow,
    scales: &[f64],
    rcond: f64,
    eig: &mut SymEig,
) -> Result<(DMatrix<f64>, usize, f64, f64), JacobianError> {
    let (m, d) = (window.m(), window.d());
    let mut moments = Moments::new(m, d, false);
    moments.rebuild(window, None);
    if !moments.all_finite() {
        return Err(JacobianError::Numerical {
            stage: "batch forward least squares",
            detail: "non-finite statistics".into(),
        });
    }
    let mut a = DMatrix::zeros(d, m);
    let (rank, cond, rss) = forward_from_moments(
        &moments.yty,
        &moments.xty,
        moments.xx,
        scales,
        rcond,
        0.0,
        None,
        eig,
        &mut a,
    )?;
    Ok((a, rank, cond, rss))
}

impl Estimator for ForwardLeastSquares {
    fn name(&self) -> &'static str {
        "forward-ls"
    }

    fn dims(&self) -> (usize, usize) {
        (self.m, self.d)
    }

    fn observe(
        &mut self,
        pushed: Sample<'_>,
        evicted: Option<Sample<'_>>,
    ) -> Result<(), JacobianError> {
        check_samples(pushed, evicted, self.m, self.d)?;
        self.moments.update(pushed, evicted);
        Ok(())
    }

    fn refit(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        check_window(window, self.m, self.d)?;
        let recomputed = self.moments.prepare(
            window,
            self.config.recompute_every,
            None,
            "forward least squares: statistics",
            self.min_samples,
        )?;
        let n = self.moments.n;
        let previous = self.a.as_ref().filter(|_| self.config.keep_unexcited);
        let (rank, condition, rss) = forward_from_moments(
            &self.moments.yty,
            &self.moments.xty,
            self.moments.xx,
            &self.scales,
            self.config.rcond,
            self.moments.floor_yy(),
            previous,
            &mut self.eig,
            &mut self.a_next,
        )?;
        damped_inverse(
            &self.a_next,
            &self.scales,
            self.config.damping,
            self.config.rcond,
            &mut self.eig,
            &mut self.g_next,
        )?;
        let residual_rms = (rss / n as f64).sqrt();
        // Commit only after everything succeeded.
        match (&mut self.a, &mut self.g) {
            (Some(a), Some(g)) => {
                a.as_mut_slice().copy_from_slice(self.a_next.as_slice());
                g.as_mut_slice().copy_from_slice(self.g_next.as_slice());
            }
            _ => {
                self.a = Some(self.a_next.clone());
                self.g = Some(self.g_next.clone());
            }
        }
        tracing::debug!(
            n,
            rank,
            condition,
            residual_rms,
            recomputed,
            "forward-ls refit"
        );
        Ok(FitReport {
            samples: n,
            rank,
            condition_number: condition,
            residual_rms,
            recomputed_statistics: recomputed,
        })
    }

    fn inverse(&self) -> Option<&DMatrix<f64>> {
        self.g.as_ref()
    }

    fn forward(&self) -> Option<&DMatrix<f64>> {
        self.a.as_ref()
    }

    fn reset(&mut self) {
        self.moments.reset();
        self.a = None;
        self.g = None;
    }
}
