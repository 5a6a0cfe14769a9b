//! The module's exceptions, and which Python exception each library error becomes.
//!
//! - Bad input (a wrong shape, a parameter that breaks its rule, an unknown name, an
//!   invalid scenario): `ValueError` (or `TypeError` where PyO3 cannot convert an
//!   argument at all), with the library's message, which names the field, the value
//!   and the rule.
//! - Data that do not determine a model (too few samples, rank-deficient, a numerical
//!   failure): `dlo.FitError`, a `ValueError`.
//! - A failed planner run: `dlo.PlannerError`, a `RuntimeError`, carrying the
//!   failure as a dict in its `failure` attribute.
//! - Files: `FileNotFoundError` / `OSError`.

use dlo_jacobian::JacobianError;
use dlo_planner::{ConfigError, Failure};
use dlo_scenario::ScenarioError;
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::convert;

create_exception!(
    dlo,
    PlannerError,
    PyRuntimeError,
    "The planner failed: a sample budget ran out, the MSE stalled, a forbidden contact, \
     an estimator failure, a plant error... `str(e)` is the library's message and \
     `e.failure` the failure as a dict (`kind` and the numbers behind it)."
);

create_exception!(
    dlo,
    FitError,
    PyValueError,
    "The samples do not determine a model: too few of them, rank-deficient data, or a \
     numerical failure of the fit. A `ValueError`; the message has the numbers."
);

/// A `ValueError` with `message`.
pub(crate) fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// An estimator error: the data's fault (`FitError`) or the input's (`ValueError`).
pub(crate) fn jacobian(e: &JacobianError) -> PyErr {
    match e {
        JacobianError::TooFewSamples { .. }
        | JacobianError::RankDeficient { .. }
        | JacobianError::Numerical { .. } => FitError::new_err(e.to_string()),
        JacobianError::InvalidParameter { .. }
        | JacobianError::DimensionMismatch { .. }
        | JacobianError::NonFinite { .. }
        | JacobianError::TooLarge { .. } => value_error(e.to_string()),
    }
}

/// A planner configuration the planner refused, its field named as the Python
/// arguments name it (`prior.grasps` for the library's `prior.geometry.grasps`).
pub(crate) fn config(e: &ConfigError) -> PyErr {
    let mut e = e.clone();
    if let ConfigError::InvalidParameter { field, .. }
    | ConfigError::DimensionMismatch { field, .. }
    | ConfigError::TooLarge { field, .. } = &mut e
        && let Some(rest) = field.strip_prefix("prior.geometry.")
    {
        *field = format!("prior.{rest}");
    }
    value_error(e.to_string())
}

/// A scenario error: files are `OSError`s, the rest is bad input.
pub(crate) fn scenario(e: &ScenarioError) -> PyErr {
    match e {
        ScenarioError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        ScenarioError::Io { .. } | ScenarioError::Output { .. } => {
            PyOSError::new_err(e.to_string())
        }
        _ => value_error(e.to_string()),
    }
}

/// `dlo.PlannerError` for `failure`, with the failure as a dict in `.failure`.
pub(crate) fn planner_failure(py: Python<'_>, failure: &Failure) -> PyErr {
    let err = PlannerError::new_err(failure.to_string());
    match convert::failure(py, failure) {
        Ok(dict) => match err.value(py).setattr("failure", dict) {
            Ok(()) => err,
            Err(e) => e,
        },
        Err(e) => e,
    }
}
