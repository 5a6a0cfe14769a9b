//! The Python package `dlo`: the planner, the estimators and the scenario runs of the
//! dlo workspace for Python robot code, with numpy arrays in and out.
//!
//! This crate does one job: bind the libraries to Python with PyO3. It adds no
//! algorithm of its own; every number comes from `dlo-planner`, `dlo-jacobian` or
//! `dlo-scenario` or `dlo-track`. maturin builds it (see `pyproject.toml`) into the extension module
//! `dlo._native`, which `python/dlo/__init__.py` re-exports as `dlo`; the type stubs
//! are `python/dlo/__init__.pyi`.
//!
//! - `config`: `dlo.PlannerConfig`, goals and paths from arrays or nested lists;
//!   `options`: its rules given as a name or a dict (`decision`, `window`, `prior`,
//!   `shape_filter`), with the scenario layer's defaults;
//! - `planner`: `dlo.Planner` (`step`, `run`, the trace, the phase) and
//!   `dlo.Command`; `observe`: an observation (points, configuration, contacts,
//!   visibility, obstacle constraints) from Python values, checked;
//! - `fit`: `dlo.fit`, one estimator fitted on a batch of samples;
//! - `scenario`: `dlo.run`, `dlo.check`, `dlo.tasks`;
//! - `tracker`: `dlo.Tracker`, dlo-track's point-cloud tracker for a user's camera;
//! - `errors`: the exceptions (`ValueError` for bad input, `dlo.PlannerError`,
//!   `dlo.FitError`) and the mapping of every library error to one of them;
//! - `arrays`, `convert`: numpy arrays and JSON-like values in and out.
//!
//! No Rust panic reaches Python: the libraries return errors for bad input and this
//! crate turns each into an exception. Long calls (a planner step with its refit, a
//! fit, a scenario run) release the GIL.

use pyo3::prelude::*;

mod arrays;
mod config;
mod convert;
mod errors;
mod fit;
mod observe;
mod options;
mod planner;
mod scenario;
mod tracker;

/// The extension module `dlo._native`; `dlo` re-exports everything in it.
#[pymodule]
#[pyo3(name = "_native")]
fn dlo_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("PlannerError", py.get_type::<errors::PlannerError>())?;
    m.add("FitError", py.get_type::<errors::FitError>())?;
    m.add_class::<config::PyPlannerConfig>()?;
    m.add_class::<planner::PyPlanner>()?;
    m.add_class::<planner::PyCommand>()?;
    m.add_class::<fit::PyFit>()?;
    m.add_class::<tracker::PyTracker>()?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(fit::mse, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::run, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::check, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::tasks, m)?)?;
    m.add("ESTIMATORS", fit::estimator_names())?;
    m.add(
        "EVERY_SAMPLE_GOAL_CONFIDENCE",
        dlo_scenario::EVERY_SAMPLE_GOAL_CONFIDENCE,
    )?;
    Ok(())
}
