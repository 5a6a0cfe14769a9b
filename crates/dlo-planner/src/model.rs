//! The model the planner decides with: the user's estimator, alone or joined with the
//! diminishing-rigidity prior ([`Prior`]) as the planner's configuration asks.
//!
//! [`Model`] is itself an [`Estimator`], so everything that reads a model (the
//! decision, the shape estimate, the adaptive window) reads this one. Without a prior
//! it forwards every call to the estimator unchanged (bit for bit the estimator's
//! model). With one, the planner calls [`Model::update_geometry`] with the current
//! shape before each decision and fit; the model in use is then the prior at that
//! shape ([`PriorUse::Start`] before the first fit, [`PriorUse::Alone`]), the
//! estimator's own ([`PriorUse::Start`] after it), or the fit pulled towards the
//! prior ([`PriorUse::Regularised`]).

use dlo_jacobian::{Estimator, FitReport, JacobianError, Sample, SampleWindow};
use nalgebra::DMatrix;

#[cfg(test)]
use crate::prior::Regularisation;
use crate::prior::{Prior, PriorUse, least_squares_inverse};

/// The estimator and, optionally, the prior (see the module documentation).
#[derive(Debug)]
pub(crate) struct Model {
    inner: Box<dyn Estimator>,
    prior: Option<PriorState>,
}

#[derive(Debug)]
struct PriorState {
    prior: Prior,
    scales: Vec<f64>,
    sample_increment: f64,
    /// Samples observed so far (the regularisation's decay counts them).
    observed: usize,
    /// The prior's `A` at the last geometry.
    a0: Option<DMatrix<f64>>,
    /// After a successful fit with [`PriorUse::Regularised`]: the window's scaled
    /// `DᵀD` and the estimator's forward model then.
    fit: Option<(DMatrix<f64>, DMatrix<f64>)>,
    /// Whether the estimator has fitted at least once ([`PriorUse::Start`]).
    fitted: bool,
    /// The model in use when it is not the estimator's own: `A` and `G`.
    model: Option<(DMatrix<f64>, DMatrix<f64>)>,
}

impl Model {
    /// The estimator alone (no prior): every call forwarded.
    pub(crate) fn plain(inner: Box<dyn Estimator>) -> Self {
        Self { inner, prior: None }
    }

    /// The estimator with `prior`; `scales` and `sample_increment` as the planner's.
    pub(crate) fn with_prior(
        inner: Box<dyn Estimator>,
        prior: Prior,
        scales: Vec<f64>,
        sample_increment: f64,
    ) -> Self {
        let state = PriorState {
            prior,
            scales,
            sample_increment,
            observed: 0,
            a0: None,
            fit: None,
            fitted: false,
            model: None,
        };
        Self {
            inner,
            prior: Some(state),
        }
    }

    /// Evaluates the prior at the tracking points `points` and updates the model in
    /// use. Without a prior, nothing.
    pub(crate) fn update_geometry(&mut self, points: &[f64]) {
        if let Some(state) = self.prior.as_mut() {
            let a0 = state.prior.model.jacobian(&state.prior.geometry, points);
            if a0.iter().all(|v| v.is_finite()) {
                state.a0 = Some(a0);
                state.update_model();
            }
        }
    }

    /// Whether the estimator's own model is the one in use.
    fn delegates(&self) -> bool {
        match &self.prior {
            None => true,
            Some(s) => matches!(s.prior.usage, PriorUse::Start) && s.fitted,
        }
    }

    fn after_fit(
        &mut self,
        fit: Result<FitReport, JacobianError>,
        window: &SampleWindow,
    ) -> Result<FitReport, JacobianError> {
        let Some(state) = self.prior.as_mut() else {
            return fit;
        };
        let report = fit?;
        state.fitted = true;
        if matches!(state.prior.usage, PriorUse::Regularised(_))
            && let Some(a_fit) = forward_of(self.inner.as_ref())
        {
            state.fit = Some((scaled_gram(window, &state.scales), a_fit));
            state.update_model();
        }
        Ok(report)
    }

    /// Whether a fit on `window` is the prior's alone: with [`PriorUse::Alone`], or an
    /// empty window (a task started without initial motions) before any fit.
    fn prior_only(&self, window: &SampleWindow) -> bool {
        self.prior.as_ref().is_some_and(|s| {
            matches!(s.prior.usage, PriorUse::Alone) || (window.is_empty() && !s.fitted)
        })
    }

    /// The report of a "fit" that is the prior's alone: the prior on the window.
    fn alone_report(&self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        let Some((a, _)) = self.prior.as_ref().and_then(|s| s.model.as_ref()) else {
            return Err(JacobianError::InvalidParameter {
                field: "prior",
                value: "no geometry yet".into(),
                rule: "the prior needs an observed shape before its first use",
            });
        };
        let (mut sum, mut count) = (0.0, 0usize);
        for k in 0..window.len() {
            if let Some(sample) = window.get(k) {
                let dr = nalgebra::DVector::from_column_slice(sample.dr);
                let dc = nalgebra::DVector::from_column_slice(sample.dc);
                sum += (dc - a * dr).norm_squared();
                count += sample.dc.len();
            }
        }
        let sv = a.clone().singular_values();
        let (max, min) = sv.iter().fold((0.0f64, f64::INFINITY), |(hi, lo), &s| {
            (hi.max(s), lo.min(s))
        });
        Ok(FitReport {
            samples: 0,
            rank: sv.iter().filter(|&&s| s > 1e-12 * max).count(),
            condition_number: if min > 0.0 { max / min } else { f64::INFINITY },
            residual_rms: if count > 0 {
                (sum / count as f64).sqrt()
            } else {
                0.0
            },
            recomputed_statistics: false,
        })
    }
}

impl PriorState {
    /// Recomputes the model in use from the prior and, when regularised, the last fit.
    fn update_model(&mut self) {
        let Some(a0) = &self.a0 else {
            return;
        };
        let a = match (&self.prior.usage, &self.fit) {
            (PriorUse::Regularised(r), Some((gram, a_fit))) => {
                let m = self.scales.len();
                let lambda = r.weight(self.observed, m, self.sample_increment);
                regularised(gram, a_fit, a0, lambda, &self.scales).unwrap_or_else(|| a_fit.clone())
            }
            _ => a0.clone(),
        };
        if let Some(g) = least_squares_inverse(&a, &self.scales) {
            self.model = Some((a, g));
        }
    }
}

/// `Aᵀ = (DᵀD + λI)⁻¹ (DᵀD A_fᵀ + λ A_0ᵀ)` in scaled units, returned unscaled; `None`
/// if the system is not positive definite or the result not finite.
fn regularised(
    gram: &DMatrix<f64>,
    a_fit: &DMatrix<f64>,
    a0: &DMatrix<f64>,
    lambda: f64,
    scales: &[f64],
) -> Option<DMatrix<f64>> {
    let s = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(scales));
    let (fit_s, prior_s) = (a_fit * &s, a0 * &s);
    let m = scales.len();
    let lhs = gram + DMatrix::identity(m, m) * lambda;
    let rhs = gram * fit_s.transpose() + prior_s.transpose() * lambda;
    let a_s = lhs.cholesky()?.solve(&rhs).transpose();
    let inv_s = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        m,
        scales.iter().map(|v| 1.0 / v),
    ));
    let a = a_s * inv_s;
    a.iter().all(|v| v.is_finite()).then_some(a)
}

/// The estimator's forward model: its own `A`, or the pseudo-inverse of its `G`.
fn forward_of(e: &dyn Estimator) -> Option<DMatrix<f64>> {
    match (e.forward(), e.inverse()) {
        (Some(a), _) => Some(a.clone()),
        (None, Some(g)) => g.clone().pseudo_inverse(1e-12).ok(),
        (None, None) => None,
    }
}

/// `DᵀD` of the window's increments scaled per DOF (`m x m`).
fn scaled_gram(window: &SampleWindow, scales: &[f64]) -> DMatrix<f64> {
    let m = scales.len();
    let mut gram = DMatrix::zeros(m, m);
    let mut dr = nalgebra::DVector::zeros(m);
    for k in 0..window.len() {
        if let Some(sample) = window.get(k) {
            for (i, v) in dr.iter_mut().enumerate() {
                *v = sample.dr[i] / scales[i];
            }
            gram.ger(1.0, &dr, &dr, 1.0);
        }
    }
    gram
}

impl Estimator for Model {
    fn name(&self) -> &'static str {
        match &self.prior {
            Some(s) if matches!(s.prior.usage, PriorUse::Alone) => "diminishing-rigidity",
            _ => self.inner.name(),
        }
    }

    fn dims(&self) -> (usize, usize) {
        self.inner.dims()
    }

    fn observe(
        &mut self,
        pushed: Sample<'_>,
        evicted: Option<Sample<'_>>,
    ) -> Result<(), JacobianError> {
        match self.prior.as_mut() {
            None => self.inner.observe(pushed, evicted),
            Some(state) => {
                // The prior alone fits nothing: its estimator is never shown a sample.
                if !matches!(state.prior.usage, PriorUse::Alone) {
                    self.inner.observe(pushed, evicted)?;
                }
                state.observed = state.observed.saturating_add(1);
                Ok(())
            }
        }
    }

    fn refit(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        if self.prior_only(window) {
            return self.alone_report(window);
        }
        let fit = self.inner.refit(window);
        self.after_fit(fit, window)
    }

    fn refit_afresh(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        if self.prior_only(window) {
            return self.alone_report(window);
        }
        let fit = self.inner.refit_afresh(window);
        self.after_fit(fit, window)
    }

    fn inverse(&self) -> Option<&DMatrix<f64>> {
        if self.delegates() {
            return self.inner.inverse();
        }
        self.prior.as_ref()?.model.as_ref().map(|(_, g)| g)
    }

    fn forward(&self) -> Option<&DMatrix<f64>> {
        if self.delegates() {
            return self.inner.forward();
        }
        self.prior.as_ref()?.model.as_ref().map(|(a, _)| a)
    }

    fn reset(&mut self) {
        self.inner.reset();
        if let Some(state) = self.prior.as_mut() {
            state.observed = 0;
            state.a0 = None;
            state.fit = None;
            state.fitted = false;
            state.model = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
        DMatrix::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
    }

    #[test]
    fn the_regularised_model_is_the_ridge_fit_towards_the_prior() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (n, m, d) = (40, 4, 9);
        let scales = [1.0, 2.0, 0.5, 1.0];
        let dr = random(n, m, &mut rng);
        let dc = random(n, d, &mut rng);
        let a0 = random(d, m, &mut rng);
        // Scaled increments and the forward least-squares fit on them.
        let s = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&scales));
        let s_inv = s.clone().try_inverse().unwrap();
        let x = &dr * &s_inv;
        let gram = x.transpose() * &x;
        let fit_s = gram
            .clone()
            .cholesky()
            .unwrap()
            .solve(&(x.transpose() * &dc))
            .transpose();
        let a_fit = &fit_s * &s_inv;
        for lambda in [1e-3, 0.7, 25.0] {
            let a = regularised(&gram, &a_fit, &a0, lambda, &scales).unwrap();
            // The same ridge problem, stacked: [X; sqrt(l) I] A_sᵀ = [dC; sqrt(l) A0_sᵀ].
            let mut lhs = DMatrix::zeros(n + m, m);
            lhs.view_mut((0, 0), (n, m)).copy_from(&x);
            lhs.view_mut((n, 0), (m, m))
                .copy_from(&(DMatrix::identity(m, m) * lambda.sqrt()));
            let mut rhs = DMatrix::zeros(n + m, d);
            rhs.view_mut((0, 0), (n, d)).copy_from(&dc);
            rhs.view_mut((n, 0), (m, d))
                .copy_from(&((&a0 * &s).transpose() * lambda.sqrt()));
            let stacked = lhs.svd(true, true).solve(&rhs, 1e-14).unwrap().transpose() * &s_inv;
            assert!((&a - &stacked).amax() < 1e-12, "lambda {lambda}");
        }
        // No weight: the fit; an overwhelming one: the prior.
        let none = regularised(&gram, &a_fit, &a0, 0.0, &scales).unwrap();
        assert!((&none - &a_fit).amax() < 1e-12);
        let all = regularised(&gram, &a_fit, &a0, 1e12, &scales).unwrap();
        assert!((&all - &a0).amax() < 1e-9);
    }

    #[test]
    fn the_regularisation_weight_halves_every_half_life() {
        let r = Regularisation {
            samples: 100.0,
            half_life: 50.0,
        };
        let w0 = r.weight(0, 4, 0.1);
        assert!((w0 - 100.0 * 0.01 / 4.0).abs() < 1e-15);
        assert!((r.weight(50, 4, 0.1) - w0 / 2.0).abs() < 1e-15);
        assert!((r.weight(150, 4, 0.1) - w0 / 8.0).abs() < 1e-15);
        let never = Regularisation {
            half_life: f64::INFINITY,
            ..r
        };
        assert_eq!(never.weight(1_000_000, 4, 0.1), w0);
    }

    #[test]
    fn the_inverse_is_the_least_squares_one_in_scaled_units() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let a = random(12, 3, &mut rng);
        let scales = [1.0, 10.0, 0.1];
        let g = least_squares_inverse(&a, &scales).unwrap();
        // Full column rank: G A = I whatever the scales.
        assert!((&g * &a - DMatrix::identity(3, 3)).amax() < 1e-12);
        assert!(least_squares_inverse(&DMatrix::zeros(12, 3), &scales).is_none());
    }
}
