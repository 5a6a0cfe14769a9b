//! [`RobustLeastSquares`]: iteratively reweighted least squares (IRLS) on the
//! forward model, for windows with gross measurement errors (the "robust
//! weighted least squares" of Jin et al.).
//!
//! Each iteration solves the weighted forward problem
//! `A_sᵀ = (Y_sᵀ W Y_s)⁻¹ Y_sᵀ W X` (scaled coordinates, `W = diag(w_i)`), starting
//! from `w_i = 1` (plain forward least squares). From the per-sample residual
//! norms `r_i = ||dc_i - A dr_i||` it takes the robust scale
//!
//! `σ = 1.4826 · median_i r_i`
//!
//! (the median absolute deviation of the residuals about their centre, zero;
//! for `d = 1` it is the usual normal-consistent MAD), floored at
//! `1e-12 · rms(||dc||)`, and the weights
//!
//! - Huber: `w = 1` if `r <= kσ`, else `kσ / r` (default `k = 1.345`);
//! - Cauchy: `w = 1 / (1 + (r / (cσ))²)` (default `c = 2.385`).
//!
//! It stops when the relative change of `A` (Frobenius) is at most `tolerance`
//! or after `max_iterations` (then it keeps the last iterate and logs a warning;
//! [`RobustLeastSquares::last_fit`] tells which). `G` is the damped
//! pseudo-inverse of the final `A`. A refit reads the raw window:
//! `O(iterations · n m d)`; `observe` only validates.
//!
//! The reported `residual_rms` is the plain (unweighted) RMS of `r_i` over the
//! window, so it includes the outliers; `last_fit().scale` is the robust one.
//!
//! In the [`FitReport`](crate::FitReport), `rank` and `condition_number` are
//! those of the weighted scaled data `W^{1/2} Y_s` of the last solve.

use faer::Mat;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{JacobianError, check_samples, check_window};
use crate::estimator::{DofScales, Estimator, FitReport};
use crate::forward_model::damped_inverse;
use crate::linalg::{SymEig, axpy, dot, gram_condition, gram_rank};
use crate::params::{check_at_least, check_dims, check_f64, check_rcond, resolve_scales};
use crate::window::{Sample, SampleWindow};

/// The weight function of [`RobustLeastSquares`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum RobustLoss {
    /// Huber: full weight up to `k σ`, then `k σ / r`. Convex; `k = 1.345` gives
    /// 95% efficiency on Gaussian data.
    Huber {
        /// Threshold in robust scales; must be finite and `> 0`.
        k: f64,
    },
    /// Cauchy (Lorentzian): `1 / (1 + (r / (c σ))²)`. Redescending, so it rejects
    /// gross outliers more firmly than Huber; `c = 2.385` gives 95% efficiency.
    Cauchy {
        /// Width in robust scales; must be finite and `> 0`.
        c: f64,
    },
}

impl RobustLoss {
    /// Huber with the default `k = 1.345`.
    pub fn huber() -> Self {
        Self::Huber { k: 1.345 }
    }

    /// Cauchy with the default `c = 2.385`.
    pub fn cauchy() -> Self {
        Self::Cauchy { c: 2.385 }
    }

    fn weight(self, r: f64, sigma: f64) -> f64 {
        match self {
            Self::Huber { k } => {
                let t = k * sigma;
                if r <= t { 1.0 } else { t / r }
            }
            Self::Cauchy { c } => {
                let u = r / (c * sigma);
                1.0 / (1.0 + u * u)
            }
        }
    }
}

/// Configuration of [`RobustLeastSquares`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustLsConfig {
    /// Weight function. Default Huber with `k = 1.345`.
    pub loss: RobustLoss,
    /// Iteration cap. Default `50`; must be at least 1.
    pub max_iterations: usize,
    /// Stop when `||A_new - A||_F <= tolerance · ||A_new||_F`. Default `1e-8`;
    /// must be finite and `> 0`.
    pub tolerance: f64,
    /// Damping of the pseudo-inverse, relative to `σ_max(A_s)`. Default `1e-3`.
    pub damping: f64,
    /// Rank cut for `Y_s` (must keep `m` directions) and the pseudo-inverse.
    /// Default `1e-7`.
    pub rcond: f64,
    /// Fewest samples a refit accepts; `None` means `2 m` (the MAD scale needs
    /// more samples than unknowns per row).
    pub min_samples: Option<usize>,
    /// Per-DOF scales of `dr`; `None` means unit scales.
    pub scales: Option<DofScales>,
}

impl Default for RobustLsConfig {
    fn default() -> Self {
        Self {
            loss: RobustLoss::huber(),
            max_iterations: 50,
            tolerance: 1e-8,
            damping: 1e-3,
            rcond: 1e-7,
            min_samples: None,
            scales: None,
        }
    }
}

impl RobustLsConfig {
    /// Checks every field against its rule for `m` DOF.
    ///
    /// # Errors
    /// [`JacobianError::InvalidParameter`] or, for the scales,
    /// [`JacobianError::DimensionMismatch`].
    pub fn validate(&self, m: usize) -> Result<(), JacobianError> {
        match self.loss {
            RobustLoss::Huber { k } => {
                check_f64("loss.k", k, |v| v > 0.0, "must be finite and > 0")?
            }
            RobustLoss::Cauchy { c } => {
                check_f64("loss.c", c, |v| v > 0.0, "must be finite and > 0")?
            }
        }
        check_at_least(
            "max_iterations",
            self.max_iterations as u64,
            1,
            "must be at least 1",
        )?;
        check_f64(
            "tolerance",
            self.tolerance,
            |v| v > 0.0,
            "must be finite and > 0",
        )?;
        check_f64(
            "damping",
            self.damping,
            |v| v >= 0.0,
            "must be finite and >= 0",
        )?;
        check_rcond("rcond", self.rcond)?;
        if let Some(n) = self.min_samples {
            check_at_least("min_samples", n as u64, 1, "must be at least 1")?;
        }
        resolve_scales(&self.scales, m)?;
        Ok(())
    }
}

/// How the last successful IRLS fit went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustFitInfo {
    /// Weighted solves made (the first is the plain least-squares start).
    pub iterations: usize,
    /// Whether the tolerance was met before the cap.
    pub converged: bool,
    /// Final robust scale `σ` of the residual norms (dc units).
    pub scale: f64,
    /// Fraction of samples whose final weight is below 0.5.
    pub downweighted_fraction: f64,
}

/// IRLS forward model with Huber or Cauchy weights; needs the raw window.
#[derive(Debug)]
pub struct RobustLeastSquares {
    m: usize,
    d: usize,
    config: RobustLsConfig,
    scales: Vec<f64>,
    min_samples: usize,
    eig: SymEig,
    a: Option<DMatrix<f64>>,
    g: Option<DMatrix<f64>>,
    g_next: DMatrix<f64>,
    info: Option<RobustFitInfo>,
    weights: Vec<f64>,
    residuals: Vec<f64>,
    sorted: Vec<f64>,
}

impl RobustLeastSquares {
    /// A new estimator for `m` gripper DOF and `d` cable coordinates.
    ///
    /// # Errors
    /// A zero dimension or a config field that breaks its rule.
    pub fn new(m: usize, d: usize, config: RobustLsConfig) -> Result<Self, JacobianError> {
        check_dims(m, d)?;
        config.validate(m)?;
        let scales = resolve_scales(&config.scales, m)?;
        Ok(Self {
            m,
            d,
            min_samples: config.min_samples.unwrap_or(2 * m),
            config,
            scales,
            eig: SymEig::new(m),
            a: None,
            g: None,
            g_next: DMatrix::zeros(m, d),
            info: None,
            weights: Vec::new(),
            residuals: Vec::new(),
            sorted: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &RobustLsConfig {
        &self.config
    }

    /// Details of the last successful refit.
    pub fn last_fit(&self) -> Option<RobustFitInfo> {
        self.info
    }

    /// The final IRLS weights of the last successful refit, oldest sample first.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// One weighted forward solve: returns the unscaled `A` (`d x m`) and the
    /// rank and condition of `W^{1/2} Y_s`.
    fn weighted_solve(
        &mut self,
        window: &SampleWindow,
        weights: &[f64],
    ) -> Result<(DMatrix<f64>, usize, f64), JacobianError> {
        let (m, d) = (self.m, self.d);
        let s = &self.scales;
        // M = Y_sᵀ W Y_s (m x m), N = columns k: Σ w y_k x (unscaled y).
        let mut mm = Mat::<f64>::zeros(m, m);
        let mut n = vec![0.0; m * d];
        for (smp, &w) in window.iter().zip(weights) {
            if w == 0.0 {
                continue;
            }
            for k in 0..m {
                let wy = w * smp.dr[k];
                axpy(&mut n[k * d..(k + 1) * d], wy, smp.dc);
                for l in 0..=k {
                    mm[(k, l)] += wy * smp.dr[l] / (s[k] * s[l]);
                }
            }
        }
        self.eig
            .compute(mm.as_ref(), "robust least squares: eigen of YᵀWY")?;
        let (_, rank, cond) = gram_rank(&self.eig, self.config.rcond);
        if rank < m {
            return Err(JacobianError::RankDeficient {
                rank,
                required: m,
                condition: gram_condition(&self.eig),
            });
        }
        let v = &self.eig.vectors;
        let mut a = DMatrix::<f64>::zeros(d, m);
        for k in 0..m {
            for l in 0..m {
                let mut inv = 0.0;
                for i in 0..m {
                    inv += v[(k, i)] * v[(l, i)] / self.eig.value(i);
                }
                // A[:, k] = A_s[:, k] / s_k, A_s[:, k] = Σ_l inv[k,l] N[:, l] / s_l.
                let c = inv / (s[k] * s[l]);
                axpy(
                    &mut a.as_mut_slice()[k * d..(k + 1) * d],
                    c,
                    &n[l * d..(l + 1) * d],
                );
            }
        }
        if a.as_slice().iter().any(|x| !x.is_finite()) {
            return Err(JacobianError::Numerical {
                stage: "robust least squares",
                detail: "non-finite Jacobian".into(),
            });
        }
        Ok((a, rank, cond))
    }

    /// Residual norms `||dc_i - A dr_i||` into `self.residuals`.
    fn residual_norms(&mut self, a: &DMatrix<f64>, window: &SampleWindow) {
        let (m, d) = (self.m, self.d);
        let sl = a.as_slice();
        let mut e = vec![0.0; d];
        self.residuals.clear();
        for smp in window.iter() {
            e.copy_from_slice(smp.dc);
            for k in 0..m {
                axpy(&mut e, -smp.dr[k], &sl[k * d..(k + 1) * d]);
            }
            self.residuals.push(dot(&e, &e).sqrt());
        }
    }

    fn median_of_residuals(&mut self) -> f64 {
        self.sorted.clear();
        self.sorted.extend_from_slice(&self.residuals);
        let n = self.sorted.len();
        let mid = n / 2;
        let (_, &mut hi, _) = self.sorted.select_nth_unstable_by(mid, f64::total_cmp);
        if n % 2 == 1 {
            hi
        } else {
            let lo = self.sorted[..mid]
                .iter()
                .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
            0.5 * (lo + hi)
        }
    }
}

impl Estimator for RobustLeastSquares {
    fn name(&self) -> &'static str {
        "robust-ls"
    }

    fn dims(&self) -> (usize, usize) {
        (self.m, self.d)
    }

    fn observe(
        &mut self,
        pushed: Sample<'_>,
        _evicted: Option<Sample<'_>>,
    ) -> Result<(), JacobianError> {
        check_samples(pushed, None, self.m, self.d)
    }

    fn refit(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        check_window(window, self.m, self.d)?;
        let n = window.len();
        if n < self.min_samples {
            return Err(JacobianError::TooFewSamples {
                have: n,
                need: self.min_samples,
            });
        }
        let xx: f64 = window.iter().map(|s| dot(s.dc, s.dc)).sum();
        if !xx.is_finite() {
            return Err(JacobianError::Numerical {
                stage: "robust least squares",
                detail: "non-finite sum of squares (sample values overflow)".into(),
            });
        }
        let floor = 1e-12 * (xx / n as f64).sqrt();
        let mut weights = vec![1.0; n];
        let (mut a, mut rank, mut condition) = self.weighted_solve(window, &weights)?;
        let mut iterations = 1;
        let mut converged = false;
        let mut sigma;
        loop {
            self.residual_norms(&a, window);
            sigma = (1.4826 * self.median_of_residuals()).max(floor);
            if converged || iterations >= self.config.max_iterations {
                break;
            }
            if sigma <= floor {
                // More than half the samples fit exactly: nothing left to reweight.
                converged = true;
                break;
            }
            let loss = self.config.loss;
            for (w, &r) in weights.iter_mut().zip(&self.residuals) {
                *w = loss.weight(r, sigma);
            }
            let (a_new, rk, cd) = self.weighted_solve(window, &weights)?;
            iterations += 1;
            let change = (&a_new - &a).norm();
            let size = a_new.norm();
            a = a_new;
            rank = rk;
            condition = cd;
            if change <= self.config.tolerance * size {
                converged = true;
                // One more pass to get the residuals and scale of the final model.
                continue;
            }
        }
        if !converged {
            tracing::warn!(
                iterations,
                "robust-ls: IRLS hit the iteration cap; keeping the last iterate"
            );
        }
        damped_inverse(
            &a,
            &self.scales,
            self.config.damping,
            self.config.rcond,
            &mut self.eig,
            &mut self.g_next,
        )?;
        let rss: f64 = self.residuals.iter().map(|r| r * r).sum();
        let residual_rms = (rss / n as f64).sqrt();
        let loss = self.config.loss;
        for (w, &r) in weights.iter_mut().zip(&self.residuals) {
            *w = loss.weight(r, sigma);
        }
        let down = weights.iter().filter(|&&w| w < 0.5).count() as f64 / n as f64;
        self.weights = weights;
        self.info = Some(RobustFitInfo {
            iterations,
            converged,
            scale: sigma,
            downweighted_fraction: down,
        });
        match &mut self.g {
            Some(g) => g.as_mut_slice().copy_from_slice(self.g_next.as_slice()),
            None => self.g = Some(self.g_next.clone()),
        }
        self.a = Some(a);
        tracing::debug!(
            n,
            iterations,
            converged,
            sigma,
            residual_rms,
            "robust-ls refit"
        );
        Ok(FitReport {
            samples: n,
            rank,
            condition_number: condition,
            residual_rms,
            recomputed_statistics: false,
        })
    }

    fn inverse(&self) -> Option<&DMatrix<f64>> {
        self.g.as_ref()
    }

    fn forward(&self) -> Option<&DMatrix<f64>> {
        self.a.as_ref()
    }

    fn reset(&mut self) {
        self.a = None;
        self.g = None;
        self.info = None;
        self.weights.clear();
    }
}
