//! `dlo.run`, `dlo.check` and `dlo.tasks`: scenario files and the built-in tasks, run
//! in the simulator as `dlo run` runs them.

use std::path::{Path, PathBuf};

use dlo_jacobian::EstimatorConfig;
use dlo_scenario::RunOptions;
use dlo_scenario::spec::EstimatorSpec;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors;
use crate::fit::estimator_config;

/// The scenario spec of an estimator configuration.
fn spec_of(config: EstimatorConfig) -> EstimatorSpec {
    match config {
        EstimatorConfig::InverseLs(c) => EstimatorSpec::InverseLeastSquares(c),
        EstimatorConfig::ForwardLs(c) => EstimatorSpec::ForwardLeastSquares(c),
        EstimatorConfig::Rls(c) => EstimatorSpec::RecursiveLeastSquares(c),
        EstimatorConfig::Broyden(c) => EstimatorSpec::Broyden(c),
        EstimatorConfig::RobustLs(c) => EstimatorSpec::RobustLeastSquares(c),
    }
}

/// A task name or a path, as `dlo_scenario::load` takes it.
fn spec_str(task: &Path) -> String {
    task.to_string_lossy().into_owned()
}

/// Runs a scenario end to end (teach the goals, run the planner) and returns its
/// summary as a dict, the content of `summary.json`; with `out`, writes the results
/// there (`trace.csv`, `summary.json`, `mse.svg`, `shapes.svg`) as `dlo run --out`
/// does.
///
/// task: a built-in task ("task-a", "task-b", "task-c") or a scenario file (RON).
/// The keywords override the scenario's settings: `camera` is "top" (a simulated
/// depth camera and the point-cloud tracker, as `dlo run --camera top`) or "off";
/// `friction` the table's Coulomb coefficient (`dlo run --friction`). A failed task is not an
/// exception: `success` is False and `failure` says why; a scenario that cannot be
/// read or is invalid raises OSError or ValueError.
#[pyfunction]
#[pyo3(signature = (
    task, out=None, *, n_max=None, t_max=None, estimator=None, estimator_options=None,
    seed=None, max_samples_total=None, camera=None, friction=None
))]
pub(crate) fn run<'py>(
    py: Python<'py>,
    task: PathBuf,
    out: Option<PathBuf>,
    n_max: Option<usize>,
    t_max: Option<usize>,
    estimator: Option<&str>,
    estimator_options: Option<&Bound<'_, PyDict>>,
    seed: Option<u64>,
    max_samples_total: Option<usize>,
    camera: Option<&str>,
    friction: Option<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let camera = match camera {
        None => None,
        Some("top") => Some(dlo_scenario::CameraChoice::Top),
        Some("off") => Some(dlo_scenario::CameraChoice::Off),
        Some(other) => {
            return Err(errors::value_error(format!(
                "invalid parameter `camera` = {other:?}: must be \"top\" or \"off\""
            )));
        }
    };
    let estimator = match (estimator, estimator_options) {
        (Some(name), options) => Some(spec_of(estimator_config(name, options)?)),
        (None, Some(_)) => {
            return Err(errors::value_error(
                "invalid parameter `estimator_options`: given without `estimator`",
            ));
        }
        (None, None) => None,
    };
    let options = RunOptions {
        n_max,
        t_max,
        estimator,
        seed,
        max_samples_total,
        camera,
        friction,
        ..RunOptions::default()
    };
    let spec = spec_str(&task);
    let summary = py
        .detach(|| {
            let loaded = dlo_scenario::load(&spec)?;
            if let Some(dir) = &out {
                dlo_scenario::prepare_out_dir(&loaded, dir, &[])?;
            }
            let record = dlo_scenario::run(&loaded, &options, &mut |_| {})?;
            if let Some(dir) = &out {
                record.write(dir)?;
            }
            Ok::<_, dlo_scenario::ScenarioError>(record.summary)
        })
        .map_err(|e| errors::scenario(&e))?;
    convert::to_py(py, &summary)
}

/// Validates a scenario without running it (builds the simulator's initial
/// equilibrium and the planner's configuration) and returns its description.
#[pyfunction]
pub(crate) fn check(py: Python<'_>, task: PathBuf) -> PyResult<String> {
    let spec = spec_str(&task);
    py.detach(|| {
        let loaded = dlo_scenario::load(&spec)?;
        dlo_scenario::check(&loaded)
    })
    .map_err(|e| errors::scenario(&e))
}

/// The built-in tasks' names (`task-a`, `task-b`, `task-c`).
#[pyfunction]
pub(crate) fn tasks() -> Vec<&'static str> {
    dlo_scenario::BUILTIN
        .iter()
        .map(|(name, _, _)| *name)
        .collect()
}
