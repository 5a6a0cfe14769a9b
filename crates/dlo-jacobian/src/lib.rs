//! Local deformation models of a cable, learned online from samples.
//!
//! - [`SampleWindow`]: the FIFO window of the last `n_max` samples.
//! - [`Estimator`]: the trait every model implements; [`record`] pushes a sample to
//!   a window and an estimator together.

mod error;
mod estimator;
mod window;

pub use error::JacobianError;
pub use estimator::{DofScales, Estimator, FitReport, record};
pub use window::{PushOutcome, Sample, SampleWindow};
