//! [`RecursiveLeastSquares`]: exponentially weighted recursive least squares on
//! the forward model.
//!
//! Per sample, in scaled coordinates `x = dr ./ s`, `y = dc`:
//!
//! ```text
//! k = P x / (λ + xᵀ P x)          (gain, m)
//! e = y - A_s x                    (prediction error, d)
//! A_s += e kᵀ
//! P = (P - k xᵀ P) / λ
//! ```
//!
//! with the forgetting factor `λ ∈ (0, 1]` (memory of about `1 / (1 - λ)`
//! samples) and `P` (`m x m`) the scaled covariance, started at
//! `initial_covariance · I`. The forward model starts at zero.
//!
//! **Wind-up guard: bounded covariance trace.** Under poor excitation (the
//! gripper still, or moving along one direction only) exponential forgetting
//! divides the unexcited part of `P` by `λ` at every sample and `P` grows
//! without bound; the next informative sample then makes a huge jump. After
//! every update, if `trace(P) > max_covariance_trace`, `P` is scaled down to that
//! trace. Samples with `||x|| <= dead_zone` are skipped altogether (no update, no
//! forgetting). If rounding ever makes `P` lose positive definiteness (a
//! non-positive `λ + xᵀPx` or a non-finite entry), `P` is re-initialised.
//!
//! The inverse model `G` is the damped pseudo-inverse of `A` (as in
//! [`ForwardLeastSquares`](crate::ForwardLeastSquares)), recomputed after every
//! accepted sample when `inverse_on_observe` is set (the default; `O(m² d)`),
//! otherwise only at [`refit`](crate::Estimator::refit).
//!
//! `refit` does not refit by default: it recomputes `G` and reports the current
//! model's residual over the window (`O(n m d)`). With `reinit_on_refit`, or when
//! the estimator has not accepted any sample yet, it re-initialises `A` from a
//! batch forward least-squares fit on the window and `P` from
//! `(Y_sᵀ Y_s)⁻¹` (trace-bounded).
//!
//! In the [`FitReport`](crate::FitReport) of a refit, `rank` and
//! `condition_number` are those of the scaled model `A_s` (what the
//! pseudo-inverse inverts), `residual_rms` is the RMS over the window of
//! `||dc - A dr||` (mm), and `recomputed_statistics` says whether the model was
//! re-initialised from the window.

use faer::Mat;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{JacobianError, check_samples, check_window};
use crate::estimator::{DofScales, Estimator, FitReport};
use crate::forward_ls::batch_forward;
use crate::forward_model::{damped_inverse, forward_residual_rms};
use crate::linalg::{SymEig, axpy, dot};
use crate::params::{check_dims, check_f64, check_rcond, resolve_scales};
use crate::window::{Sample, SampleWindow};

/// Configuration of [`RecursiveLeastSquares`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RlsConfig {
    /// Forgetting factor `λ`. Default `0.999` (memory ~1000 samples, the `t_max`
    /// of the tasks); must be in `(0, 1]`.
    pub forgetting: f64,
    /// Initial covariance `P₀ = p₀ I` (scaled units `1/dr²`). Default `1e4`, a weak
    /// prior for increments of order 0.01 to 1; must be finite and `> 0`.
    pub initial_covariance: f64,
    /// Upper bound on `trace(P)` (the wind-up guard). Default `1e6`; must be
    /// finite and `>= initial_covariance · m`.
    pub max_covariance_trace: f64,
    /// Samples with `||dr ./ s|| <=` this are skipped. Default `0` (only exact
    /// zeros are skipped); must be finite and `>= 0`.
    pub dead_zone: f64,
    /// Recompute `G` after every accepted sample. Default `true`.
    pub inverse_on_observe: bool,
    /// Re-initialise from a batch fit on the window at every refit. Default `false`.
    pub reinit_on_refit: bool,
    /// Damping of the pseudo-inverse, relative to `σ_max(A_s)`. Default `1e-3`.
    pub damping: f64,
    /// Rank cut of the pseudo-inverse and of the batch initialisation. Default `1e-7`.
    pub rcond: f64,
    /// Per-DOF scales of `dr`; `None` means unit scales.
    pub scales: Option<DofScales>,
}

impl Default for RlsConfig {
    fn default() -> Self {
        Self {
            forgetting: 0.999,
            initial_covariance: 1e4,
            max_covariance_trace: 1e6,
            dead_zone: 0.0,
            inverse_on_observe: true,
            reinit_on_refit: false,
            damping: 1e-3,
            rcond: 1e-7,
            scales: None,
        }
    }
}

impl RlsConfig {
    /// Checks every field against its rule for `m` DOF.
    ///
    /// # Errors
    /// [`JacobianError::InvalidParameter`] or, for the scales,
    /// [`JacobianError::DimensionMismatch`].
    pub fn validate(&self, m: usize) -> Result<(), JacobianError> {
        check_f64(
            "forgetting",
            self.forgetting,
            |v| v > 0.0 && v <= 1.0,
            "must be in (0, 1]",
        )?;
        check_f64(
            "initial_covariance",
            self.initial_covariance,
            |v| v > 0.0,
            "must be finite and > 0",
        )?;
        let p0 = self.initial_covariance * m as f64;
        check_f64(
            "max_covariance_trace",
            self.max_covariance_trace,
            |v| v >= p0,
            "must be finite and >= initial_covariance * m",
        )?;
        check_f64(
            "dead_zone",
            self.dead_zone,
            |v| v >= 0.0,
            "must be finite and >= 0",
        )?;
        check_f64(
            "damping",
            self.damping,
            |v| v >= 0.0,
            "must be finite and >= 0",
        )?;
        check_rcond("rcond", self.rcond)?;
        resolve_scales(&self.scales, m)?;
        Ok(())
    }
}

/// Recursive least squares with forgetting on the forward Jacobian.
#[derive(Debug)]
pub struct RecursiveLeastSquares {
    m: usize,
    d: usize,
    config: RlsConfig,
    scales: Vec<f64>,
    /// Unscaled forward model `A = A_s diag(1/s)`, `d x m`.
    a: DMatrix<f64>,
    /// Scaled covariance, row-major `m x m`.
    p: Vec<f64>,
    g: Option<DMatrix<f64>>,
    g_next: DMatrix<f64>,
    eig: SymEig,
    accepted: u64,
    // Scratch.
    x: Vec<f64>,
    px: Vec<f64>,
    e: Vec<f64>,
    p_next: Vec<f64>,
    a_prev: DMatrix<f64>,
}

impl RecursiveLeastSquares {
    /// A new estimator for `m` gripper DOF and `d` cable coordinates.
    ///
    /// # Errors
    /// A zero dimension or a config field that breaks its rule.
    pub fn new(m: usize, d: usize, config: RlsConfig) -> Result<Self, JacobianError> {
        check_dims(m, d)?;
        config.validate(m)?;
        let scales = resolve_scales(&config.scales, m)?;
        let mut s = Self {
            m,
            d,
            scales,
            a: DMatrix::zeros(d, m),
            p: vec![0.0; m * m],
            g: None,
            g_next: DMatrix::zeros(m, d),
            eig: SymEig::new(m),
            accepted: 0,
            x: vec![0.0; m],
            px: vec![0.0; m],
            e: vec![0.0; d],
            p_next: vec![0.0; m * m],
            a_prev: DMatrix::zeros(d, m),
            config,
        };
        s.init_covariance();
        Ok(s)
    }

    /// The configuration.
    pub fn config(&self) -> &RlsConfig {
        &self.config
    }

    /// The scaled covariance `P` (`m x m`).
    pub fn covariance(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.m, self.m, &self.p)
    }

    /// Samples accepted (not skipped by the dead zone) since creation or reset.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    fn init_covariance(&mut self) {
        let m = self.m;
        self.p.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..m {
            self.p[k * m + k] = self.config.initial_covariance;
        }
    }

    fn bound_trace(&mut self) {
        let m = self.m;
        let tr: f64 = (0..m).map(|k| self.p[k * m + k]).sum();
        if tr > self.config.max_covariance_trace {
            let f = self.config.max_covariance_trace / tr;
            self.p.iter_mut().for_each(|v| *v *= f);
        }
    }

    fn update_inverse(&mut self) -> Result<(usize, f64), JacobianError> {
        let r = damped_inverse(
            &self.a,
            &self.scales,
            self.config.damping,
            self.config.rcond,
            &mut self.eig,
            &mut self.g_next,
        )?;
        match &mut self.g {
            Some(g) => g.as_mut_slice().copy_from_slice(self.g_next.as_slice()),
            None => self.g = Some(self.g_next.clone()),
        }
        Ok(r)
    }

    /// Re-initialises `A` and `P` from a batch fit on `window`.
    fn reinitialise(&mut self, window: &SampleWindow) -> Result<(), JacobianError> {
        let (a, _, _, _) = batch_forward(window, &self.scales, self.config.rcond, &mut self.eig)?;
        // P = (Y_sᵀY_s)⁻¹ from the window, trace-bounded.
        let m = self.m;
        let mut yty = Mat::<f64>::zeros(m, m);
        for smp in window.iter() {
            for k in 0..m {
                for l in 0..m {
                    yty[(k, l)] += smp.dr[k] * smp.dr[l] / (self.scales[k] * self.scales[l]);
                }
            }
        }
        self.eig.compute(yty.as_ref(), "rls: eigen of YᵀY")?;
        let mut p = vec![0.0; m * m];
        for k in 0..m {
            for l in 0..m {
                let mut s = 0.0;
                for i in 0..m {
                    s += self.eig.vectors[(k, i)] * self.eig.vectors[(l, i)] / self.eig.value(i);
                }
                p[k * m + l] = s;
            }
        }
        if p.iter().any(|v| !v.is_finite()) {
            return Err(JacobianError::Numerical {
                stage: "rls re-initialisation",
                detail: "non-finite covariance".into(),
            });
        }
        self.a.as_mut_slice().copy_from_slice(a.as_slice());
        self.p = p;
        self.bound_trace();
        self.accepted = self.accepted.max(1);
        Ok(())
    }

    /// Fits on `window`, re-initialising from it first if `reinit` (or if no sample
    /// was accepted yet); on failure the previous state is restored.
    fn fit(
        &mut self,
        window: &SampleWindow,
        reinit_first: bool,
    ) -> Result<FitReport, JacobianError> {
        check_window(window, self.m, self.d)?;
        if window.is_empty() {
            return Err(JacobianError::TooFewSamples { have: 0, need: 1 });
        }
        let mut reinit = false;
        let saved = (self.a.clone(), self.p.clone(), self.accepted);
        if reinit_first || self.accepted == 0 {
            self.reinitialise(window)?;
            reinit = true;
        }
        let n = window.len();
        let result = forward_residual_rms(&self.a, window, "rls refit")
            .and_then(|rms| Ok((self.update_inverse()?, rms)));
        let ((rank, condition), residual_rms) = match result {
            Ok(r) => r,
            Err(e) => {
                (self.a, self.p, self.accepted) = saved;
                return Err(e);
            }
        };
        Ok(FitReport {
            samples: n,
            rank,
            condition_number: condition,
            residual_rms,
            recomputed_statistics: reinit,
        })
    }
}

impl Estimator for RecursiveLeastSquares {
    fn name(&self) -> &'static str {
        "rls"
    }

    fn dims(&self) -> (usize, usize) {
        (self.m, self.d)
    }

    fn observe(
        &mut self,
        pushed: Sample<'_>,
        _evicted: Option<Sample<'_>>,
    ) -> Result<(), JacobianError> {
        check_samples(pushed, None, self.m, self.d)?;
        let (m, d) = (self.m, self.d);
        for k in 0..m {
            self.x[k] = pushed.dr[k] / self.scales[k];
        }
        if dot(&self.x, &self.x).sqrt() <= self.config.dead_zone {
            return Ok(());
        }
        let lambda = self.config.forgetting;
        // Px and the denominator.
        for k in 0..m {
            self.px[k] = (0..m).map(|l| self.p[k * m + l] * self.x[l]).sum();
        }
        let denom = lambda + dot(&self.x, &self.px);
        if !denom.is_finite() {
            return Err(JacobianError::Numerical {
                stage: "rls update",
                detail: format!("non-finite gain denominator {denom} (inputs overflow)"),
            });
        }
        if denom <= 0.0 {
            tracing::warn!(
                denom,
                "rls: covariance lost positive definiteness; re-initialised"
            );
            self.init_covariance();
            return Ok(());
        }
        // e = dc - A dr.
        self.e.copy_from_slice(pushed.dc);
        for k in 0..m {
            axpy(
                &mut self.e,
                -pushed.dr[k],
                &self.a.as_slice()[k * d..(k + 1) * d],
            );
        }
        if self.e.iter().any(|v| !v.is_finite()) {
            return Err(JacobianError::Numerical {
                stage: "rls update",
                detail: "non-finite prediction error (inputs overflow)".into(),
            });
        }
        // P_next = (P - Px Pxᵀ / denom) / λ, symmetric by construction.
        for k in 0..m {
            for l in 0..m {
                self.p_next[k * m + l] =
                    (self.p[k * m + l] - self.px[k] * self.px[l] / denom) / lambda;
            }
        }
        if self.p_next.iter().any(|v| !v.is_finite()) {
            return Err(JacobianError::Numerical {
                stage: "rls update",
                detail: "non-finite covariance (inputs overflow)".into(),
            });
        }
        // A[:, k] += e k_k / s_k with k = Px / denom; kept in a backup so that a
        // failing update leaves the model unchanged.
        self.a_prev
            .as_mut_slice()
            .copy_from_slice(self.a.as_slice());
        let a = self.a.as_mut_slice();
        for k in 0..m {
            let c = self.px[k] / (denom * self.scales[k]);
            axpy(&mut a[k * d..(k + 1) * d], c, &self.e);
        }
        if self.a.as_slice().iter().any(|v| !v.is_finite()) {
            self.a
                .as_mut_slice()
                .copy_from_slice(self.a_prev.as_slice());
            return Err(JacobianError::Numerical {
                stage: "rls update",
                detail: "non-finite model after update (inputs overflow)".into(),
            });
        }
        std::mem::swap(&mut self.p, &mut self.p_next);
        self.bound_trace();
        self.accepted += 1;
        if self.config.inverse_on_observe {
            // A rank-deficient early model keeps the previous G.
            let _ = self.update_inverse();
        }
        Ok(())
    }

    fn refit(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        self.fit(window, self.config.reinit_on_refit)
    }

    fn refit_afresh(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        self.fit(window, true)
    }
    fn inverse(&self) -> Option<&DMatrix<f64>> {
        self.g.as_ref()
    }

    fn forward(&self) -> Option<&DMatrix<f64>> {
        (self.accepted > 0).then_some(&self.a)
    }

    fn reset(&mut self) {
        self.a.fill(0.0);
        self.init_covariance();
        self.g = None;
        self.accepted = 0;
    }
}
