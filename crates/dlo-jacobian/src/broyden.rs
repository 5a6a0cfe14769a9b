//! [`Broyden`]: rank-one (Broyden) updates of the forward Jacobian, as in
//! Navarro-Alarcon et al.'s model-free deformation control.
//!
//! Per sample, in scaled coordinates `x = dr ./ s`, `y = dc`:
//!
//! `A_s += γ (y - A_s x) xᵀ / (xᵀ x)`
//!
//! with the step gain `γ ∈ (0, 1]` (`γ = 1` makes the model reproduce the last
//! sample exactly; smaller values average over noise). Samples with
//! `||x|| <= dead_zone` change nothing: tiny motions carry more measurement noise
//! than signal and would make `1 / (xᵀx)` blow up.
//!
//! **Initialisation.** The model is zero (and [`forward`](crate::Estimator::forward)
//! and [`inverse`](crate::Estimator::inverse) are `None`) until the first
//! [`refit`](crate::Estimator::refit), which initialises `A` from a batch forward
//! least-squares fit on the window (as [`ForwardLeastSquares`](crate::ForwardLeastSquares)
//! would, but from the raw samples). Samples observed before that only go to the
//! window. After it, every observed sample makes a Broyden update, and later
//! refits only recompute `G` and report (unless `reinit_on_refit` is set, which
//! makes every refit a batch re-initialisation).
//!
//! `G` is the damped pseudo-inverse of `A`, recomputed after each update when
//! `inverse_on_observe` is set (the default), else at refits only.
//!
//! In the [`FitReport`](crate::FitReport) of a refit, `rank` and
//! `condition_number` are those of the scaled model `A_s`, `residual_rms` is the
//! RMS over the window of `||dc - A dr||` (mm), and `recomputed_statistics` says
//! whether the refit (re-)initialised the model from the window.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{JacobianError, check_samples, check_window};
use crate::estimator::{DofScales, Estimator, FitReport};
use crate::forward_ls::batch_forward;
use crate::forward_model::{damped_inverse, forward_residual_rms};
use crate::linalg::{SymEig, axpy, dot};
use crate::params::{check_dims, check_f64, check_rcond, resolve_scales};
use crate::window::{Sample, SampleWindow};

/// Configuration of [`Broyden`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BroydenConfig {
    /// Step gain `γ`. Default `0.1`; must be in `(0, 1]`.
    pub gain: f64,
    /// Samples with `||dr ./ s|| <=` this are not used. Default `1e-4` (scaled
    /// units: mm and rad with unit scales); must be finite and `>= 0`.
    pub dead_zone: f64,
    /// Recompute `G` after every update. Default `true`.
    pub inverse_on_observe: bool,
    /// Re-initialise from a batch fit on the window at every refit. Default `false`.
    pub reinit_on_refit: bool,
    /// Damping of the pseudo-inverse, relative to `σ_max(A_s)`. Default `1e-3`.
    pub damping: f64,
    /// Rank cut of the pseudo-inverse and of the batch initialisation. Default `1e-7`.
    pub rcond: f64,
    /// Fewest samples the initialising refit accepts; `None` means `m`.
    pub min_samples: Option<usize>,
    /// Per-DOF scales of `dr`; `None` means unit scales.
    pub scales: Option<DofScales>,
}

impl Default for BroydenConfig {
    fn default() -> Self {
        Self {
            gain: 0.1,
            dead_zone: 1e-4,
            inverse_on_observe: true,
            reinit_on_refit: false,
            damping: 1e-3,
            rcond: 1e-7,
            min_samples: None,
            scales: None,
        }
    }
}

impl BroydenConfig {
    /// Checks every field against its rule for `m` DOF.
    ///
    /// # Errors
    /// [`JacobianError::InvalidParameter`] or, for the scales,
    /// [`JacobianError::DimensionMismatch`].
    pub fn validate(&self, m: usize) -> Result<(), JacobianError> {
        check_f64(
            "gain",
            self.gain,
            |v| v > 0.0 && v <= 1.0,
            "must be in (0, 1]",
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
        if let Some(n) = self.min_samples {
            crate::params::check_at_least("min_samples", n as u64, 1, "must be at least 1")?;
        }
        resolve_scales(&self.scales, m)?;
        Ok(())
    }
}

/// Broyden rank-one updates of the forward Jacobian, initialised by a batch fit.
#[derive(Debug)]
pub struct Broyden {
    m: usize,
    d: usize,
    config: BroydenConfig,
    scales: Vec<f64>,
    min_samples: usize,
    /// Unscaled forward model, `d x m`; meaningful once `initialised`.
    a: DMatrix<f64>,
    a_prev: DMatrix<f64>,
    initialised: bool,
    updates: u64,
    g: Option<DMatrix<f64>>,
    g_next: DMatrix<f64>,
    eig: SymEig,
    x: Vec<f64>,
    e: Vec<f64>,
}

impl Broyden {
    /// A new estimator for `m` gripper DOF and `d` cable coordinates.
    ///
    /// # Errors
    /// A zero dimension or a config field that breaks its rule.
    pub fn new(m: usize, d: usize, config: BroydenConfig) -> Result<Self, JacobianError> {
        check_dims(m, d)?;
        config.validate(m)?;
        let scales = resolve_scales(&config.scales, m)?;
        Ok(Self {
            m,
            d,
            min_samples: config.min_samples.unwrap_or(m),
            config,
            scales,
            a: DMatrix::zeros(d, m),
            a_prev: DMatrix::zeros(d, m),
            initialised: false,
            updates: 0,
            g: None,
            g_next: DMatrix::zeros(m, d),
            eig: SymEig::new(m),
            x: vec![0.0; m],
            e: vec![0.0; d],
        })
    }

    /// The configuration.
    pub fn config(&self) -> &BroydenConfig {
        &self.config
    }

    /// Whether a refit has initialised the model.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Broyden updates made since the model was initialised.
    pub fn updates(&self) -> u64 {
        self.updates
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

    /// Fits on `window`: a batch forward fit first if `reinit_first` (or if never
    /// initialised), then the inverse; on failure the previous model is restored.
    fn fit(
        &mut self,
        window: &SampleWindow,
        reinit_first: bool,
    ) -> Result<FitReport, JacobianError> {
        check_window(window, self.m, self.d)?;
        let mut reinit = false;
        if !self.initialised || reinit_first {
            if window.len() < self.min_samples {
                return Err(JacobianError::TooFewSamples {
                    have: window.len(),
                    need: self.min_samples,
                });
            }
            let (a, _, _, _) =
                batch_forward(window, &self.scales, self.config.rcond, &mut self.eig)?;
            self.a_prev
                .as_mut_slice()
                .copy_from_slice(self.a.as_slice());
            self.a.as_mut_slice().copy_from_slice(a.as_slice());
            reinit = true;
        } else if window.is_empty() {
            return Err(JacobianError::TooFewSamples { have: 0, need: 1 });
        }
        let n = window.len();
        let result = forward_residual_rms(&self.a, window, "broyden refit")
            .and_then(|rms| Ok((self.update_inverse()?, rms)));
        let ((rank, condition), residual_rms) = match result {
            Ok(r) => r,
            Err(e) => {
                if reinit {
                    self.a
                        .as_mut_slice()
                        .copy_from_slice(self.a_prev.as_slice());
                }
                return Err(e);
            }
        };
        if reinit {
            self.initialised = true;
            self.updates = 0;
        }
        Ok(FitReport {
            samples: n,
            rank,
            condition_number: condition,
            residual_rms,
            recomputed_statistics: reinit,
        })
    }
}

impl Estimator for Broyden {
    fn name(&self) -> &'static str {
        "broyden"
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
        if !self.initialised {
            return Ok(());
        }
        let (m, d) = (self.m, self.d);
        for k in 0..m {
            self.x[k] = pushed.dr[k] / self.scales[k];
        }
        let xx = dot(&self.x, &self.x);
        if !xx.is_finite() {
            return Err(JacobianError::Numerical {
                stage: "broyden update",
                detail: "|dr|² overflows".into(),
            });
        }
        if xx.sqrt() <= self.config.dead_zone {
            return Ok(());
        }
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
                stage: "broyden update",
                detail: "non-finite prediction error (inputs overflow)".into(),
            });
        }
        self.a_prev
            .as_mut_slice()
            .copy_from_slice(self.a.as_slice());
        // A[:, k] = A_s[:, k] / s_k  +=  γ e x_k / (xᵀx s_k).
        let a = self.a.as_mut_slice();
        for k in 0..m {
            let c = self.config.gain * self.x[k] / (xx * self.scales[k]);
            axpy(&mut a[k * d..(k + 1) * d], c, &self.e);
        }
        if self.a.as_slice().iter().any(|v| !v.is_finite()) {
            self.a
                .as_mut_slice()
                .copy_from_slice(self.a_prev.as_slice());
            return Err(JacobianError::Numerical {
                stage: "broyden update",
                detail: "non-finite model after update (inputs overflow)".into(),
            });
        }
        self.updates += 1;
        if self.config.inverse_on_observe {
            // A zero or degenerate model keeps the previous G.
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
        self.initialised.then_some(&self.a)
    }

    fn reset(&mut self) {
        self.a.fill(0.0);
        self.initialised = false;
        self.updates = 0;
        self.g = None;
    }
}
