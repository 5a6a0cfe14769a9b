//! The [`Estimator`] trait that every local deformation model implements.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::JacobianError;
use crate::window::{PushOutcome, Sample, SampleWindow};

/// How a fit went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Samples the fit used.
    pub samples: usize,
    /// Numerical rank of the data the model was solved from (after the rcond cut).
    pub rank: usize,
    /// Condition number of that data: largest over smallest *kept* singular value.
    /// Some routes estimate it instead of computing it (the inverse model's
    /// certified route: a Lanczos estimate, see
    /// [`InverseLsRoute`](crate::InverseLsRoute)).
    pub condition_number: f64,
    /// Root mean square residual of the fitted relation over the window, in the
    /// fitted quantity's units (dr for inverse models, dc for forward models).
    pub residual_rms: f64,
    /// Whether the sufficient statistics were rebuilt from the raw window during
    /// this fit (see each estimator's drift schedule).
    pub recomputed_statistics: bool,
}

/// Per-DOF scales of the gripper increment `dr`.
///
/// `dr` mixes millimetres and radians. Estimators work on `dr_i / scale_i`, so a
/// scale is "how much of this DOF counts as one unit". The default is 1 for every
/// DOF, which is what the thesis does (millimetres and radians mixed unscaled).
/// A sensible choice for a gripper is 1 mm for translations and a characteristic
/// length's worth of rotation, e.g. `1.0 / 20.0` rad for a 20 mm lever arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DofScales(Vec<f64>);

impl DofScales {
    /// Unit scales for `m` DOF.
    pub fn unit(m: usize) -> Self {
        Self(vec![1.0; m])
    }

    /// Explicit scales.
    ///
    /// # Errors
    /// [`JacobianError::InvalidParameter`] unless every scale is finite and > 0.
    pub fn new(scales: Vec<f64>) -> Result<Self, JacobianError> {
        if scales.is_empty() {
            return Err(JacobianError::InvalidParameter {
                field: "scales",
                value: "[]".into(),
                rule: "must have one entry per DOF",
            });
        }
        if let Some(&bad) = scales.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(JacobianError::InvalidParameter {
                field: "scales",
                value: bad.to_string(),
                rule: "every scale must be finite and > 0",
            });
        }
        Ok(Self(scales))
    }

    /// The scales as a slice.
    pub fn as_slice(&self) -> &[f64] {
        &self.0
    }

    /// Number of DOF.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Always false for a valid value; here for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// A local linear model of the cable, learned from samples.
///
/// Two matrices describe it (with `m` gripper DOF and `d = 3 N_t` cable coordinates):
/// - the *inverse* model `G` (`m x d`), with `dr = G dc` (eq. 2.10 of the thesis);
/// - the *forward* model, the Jacobian `A` (`d x m`), with `dc = A dr` (eq. 2.7),
///   where the estimator has one.
///
/// The life cycle is:
/// 1. [`observe`](Self::observe) every sample as it is pushed to the window (use
///    [`record`] to do both at once). Batch estimators update their sufficient
///    statistics here; recursive ones update the model.
/// 2. [`refit`](Self::refit) on the window when the planner asks (every `t_max`
///    samples in Algorithm 2).
///
/// **Failure policy.** A failed `refit` returns an error and leaves the previous
/// model (if any) in place: [`inverse`](Self::inverse) keeps returning the last good
/// `G`. A model never holds a non-finite entry.
pub trait Estimator: Send + std::fmt::Debug {
    /// A short stable name, e.g. `"forward-ls"`, used in traces and tables.
    fn name(&self) -> &'static str;

    /// `(m, d)`: the gripper DOF and cable coordinates this estimator was built for.
    fn dims(&self) -> (usize, usize);

    /// Takes in a sample that is being pushed to the window, and the sample it
    /// evicts, if any. Called *before* the window overwrites the evicted slot.
    ///
    /// # Errors
    /// A wrong length or non-finite value; the estimator is then unchanged.
    fn observe(
        &mut self,
        pushed: Sample<'_>,
        evicted: Option<Sample<'_>>,
    ) -> Result<(), JacobianError>;

    /// Fits the model on the samples now in `window`.
    ///
    /// # Errors
    /// Too few samples, rank-deficient data or a numerical failure. The last good
    /// model stays in place.
    fn refit(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError>;

    /// Fits the model on the samples now in `window` alone, forgetting any state a
    /// recursive estimator carries from samples no longer there (e.g. after
    /// [`SampleWindow::drop_oldest`]). For the batch estimators this is
    /// [`refit`](Self::refit), which always fits the window's samples.
    ///
    /// # Errors
    /// As [`refit`](Self::refit); the last good model and its state stay in place.
    fn refit_afresh(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        self.refit(window)
    }

    /// The inverse model `G` (`m x d`), once one has been fitted.
    fn inverse(&self) -> Option<&DMatrix<f64>>;

    /// The forward Jacobian `A` (`d x m`), for estimators that have one.
    fn forward(&self) -> Option<&DMatrix<f64>> {
        None
    }

    /// Forgets the model and every statistic, as if newly built.
    fn reset(&mut self);

    /// `G dc`: the gripper increment the model proposes for the cable increment
    /// `dc`. `None` until a model exists.
    ///
    /// # Errors
    /// A wrong length or non-finite `dc`.
    fn propose(&self, dc: &[f64]) -> Result<Option<DVector<f64>>, JacobianError> {
        let (_, d) = self.dims();
        crate::error::check_vector("dc", dc, d)?;
        Ok(self.inverse().map(|g| g * DVector::from_column_slice(dc)))
    }
}

/// Pushes a sample to `window` and shows it to `estimator`, keeping the two in step.
///
/// The estimator sees the sample and, when the window is full, the oldest sample
/// that the push is about to evict. On error neither is changed.
///
/// # Errors
/// A wrong length or non-finite entry, or a dimension mismatch between the window
/// and the estimator.
pub fn record(
    window: &mut SampleWindow,
    estimator: &mut dyn Estimator,
    dr: &[f64],
    dc: &[f64],
) -> Result<PushOutcome, JacobianError> {
    let (m, d) = estimator.dims();
    if m != window.m() {
        return Err(JacobianError::DimensionMismatch {
            field: "estimator.m",
            expected: window.m(),
            got: m,
        });
    }
    if d != window.d() {
        return Err(JacobianError::DimensionMismatch {
            field: "estimator.d",
            expected: window.d(),
            got: d,
        });
    }
    window.validate(dr, dc)?;
    window.reserve_next()?;
    let evicted = if window.is_full() {
        window.oldest()
    } else {
        None
    };
    estimator.observe(Sample { dr, dc }, evicted)?;
    Ok(window.push_validated(dr, dc))
}
