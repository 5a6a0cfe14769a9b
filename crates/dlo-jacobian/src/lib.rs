//! Local deformation models of a cable, learned online from samples.
//!
//! This crate does one job: given a sliding window of samples `(dr, dc)` (gripper
//! increment, tracking-point increment), estimate the local linear map between
//! them, the inverse model `G` (`dr = G dc`, eq. 2.10 of the thesis) and, where it
//! exists, the forward Jacobian `A` (`dc = A dr`, eq. 2.7).
//!
//! - [`SampleWindow`]: the FIFO window of the last `n_max` samples.
//! - [`Estimator`]: the trait every model implements; [`record`] pushes a sample to
//!   a window and an estimator together.
//! - The estimators, each with a serde `Config` of documented defaults:
//!   - [`InverseLeastSquares`]: the thesis's formulation, `Gᵀ = X⁺ Y`
//!     (minimum-norm, rcond cut, optional ridge) from incremental statistics
//!     `XᵀX`, `XᵀY`; refit cost independent of the window size.
//!   - [`ForwardLeastSquares`]: `A` by least squares from `YᵀY`, `YᵀX`, then
//!     `G` = damped pseudo-inverse of `A`; the cheapest refit.
//!   - [`RecursiveLeastSquares`]: per-sample RLS on `A` with forgetting and a
//!     bounded-trace guard against covariance wind-up.
//!   - [`Broyden`]: per-sample rank-one secant updates of `A` with a gain and a
//!     dead zone, initialised by a batch fit.
//!   - [`RobustLeastSquares`]: IRLS on `A` with Huber or Cauchy weights, for
//!     windows with gross measurement errors.
//! - [`EstimatorConfig`] / [`EstimatorKind`]: choose and build any of them by name
//!   (e.g. from a scenario file).
//!
//! **Conventions.** Samples are rows: `X = dC` (`n x d`, `d = 3 N_t`) and
//! `Y = dR` (`n x m`). Estimators work on `dr ./ s` with per-DOF scales
//! [`DofScales`] (default 1: the thesis's unscaled millimetres and radians); the
//! `G` and `A` they expose are in unscaled units.
//!
//! **Determinism.** All dense linear algebra runs on faer with `Par::Seq`
//! (single-threaded) and the crate's own kernels are sequential, so results are
//! bit-identical run to run and independent of the thread count; the crate never
//! changes faer's global settings. The SIMD kernels are chosen at run time: the
//! rank-one update of the inverse model's `XᵀX` uses AVX-512, AVX2/FMA or
//! scalar code with the same operation order, so the same bits, on every CPU;
//! the other kernels use AVX2/FMA or scalar code, and faer picks its own
//! (AVX-512 included), so CPUs with different SIMD units may differ in the
//! last bits.
//!
//! **Failures.** A failed refit returns a typed [`JacobianError`] and keeps the
//! last good model; no model ever holds a non-finite entry.
//!
//! It knows nothing of simulators or robots: it sees numbers only.

mod broyden;
mod config;
mod error;
mod estimator;
mod forward_ls;
mod forward_model;
mod inverse_ls;
mod linalg;
mod moments;
mod params;
mod rls;
mod robust;
mod window;

pub use broyden::{Broyden, BroydenConfig};
pub use config::{EstimatorConfig, EstimatorKind};
pub use error::JacobianError;
pub use estimator::{DofScales, Estimator, FitReport, record};
pub use forward_ls::{ForwardLeastSquares, ForwardLsConfig};
pub use inverse_ls::{InverseLeastSquares, InverseLsConfig, InverseLsRoute};
pub use params::MAX_MODEL_ENTRIES;
pub use rls::{RecursiveLeastSquares, RlsConfig};
pub use robust::{RobustFitInfo, RobustLeastSquares, RobustLoss, RobustLsConfig};
pub use window::{PushOutcome, Sample, SampleWindow};
