//! `dlo.Planner` and `dlo.Command`: the sans-IO planner, one observation in and one
//! command out, for a loop the caller owns (`step`) or one it hands over (`run`).

use std::sync::{Mutex, MutexGuard};

use dlo_planner::{Command, Observation, ObstacleId, Phase, Planner, PlantOperation};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::arrays;
use crate::config::PyPlannerConfig;
use crate::convert;
use crate::errors::{self, PlannerError, value_error};

/// A plant error reported from Python, as the library's `Failure::Plant` wants it.
#[derive(Debug)]
struct PlantMessage(String);

impl std::fmt::Display for PlantMessage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PlantMessage {}

/// What the planner answers to one observation.
///
/// `kind` is `"move"` (execute `dr`, then observe and step again), `"goal_reached"`
/// (goal `goal` reached with MSE `mse`; step again to go on), `"done"` (every goal
/// reached) or `"failed"` (`message` says why, `failure` has the numbers).
#[pyclass(name = "Command", module = "dlo", frozen)]
pub(crate) struct PyCommand {
    /// `"move"`, `"goal_reached"`, `"done"` or `"failed"`.
    #[pyo3(get)]
    kind: &'static str,
    /// The gripper increment to execute, shape `(m,)`, for `"move"`; else `None`.
    #[pyo3(get)]
    dr: Option<Py<PyArray1<f64>>>,
    /// The goal being tracked (`"move"`) or reached (`"goal_reached"`); `None` during
    /// the initial motions and for `"done"` and `"failed"`.
    #[pyo3(get)]
    goal: Option<usize>,
    /// The MSE of this observation to the current goal (goal 0 during the initial
    /// motions); for `"goal_reached"`, the MSE it was reached with.
    #[pyo3(get)]
    mse: Option<f64>,
    /// The failure's message, for `"failed"`.
    #[pyo3(get)]
    message: Option<String>,
    /// The failure as a dict (`kind`, `message` and its numbers), for `"failed"`.
    #[pyo3(get)]
    failure: Option<Py<PyDict>>,
}

#[pymethods]
impl PyCommand {
    /// Raises `dlo.PlannerError` if this command is `"failed"`; else does nothing.
    fn raise_for_failure(&self, py: Python<'_>) -> PyResult<()> {
        match (&self.message, &self.failure) {
            (Some(message), Some(failure)) => {
                let err = PlannerError::new_err(message.clone());
                err.value(py).setattr("failure", failure.clone_ref(py))?;
                Err(err)
            }
            _ => Ok(()),
        }
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        match self.kind {
            "move" => format!(
                "Command(kind='move', dr={}, goal={}, mse={})",
                self.dr
                    .as_ref()
                    .map_or_else(|| "None".to_owned(), |d| d.bind(py).to_string()),
                py_opt(self.goal),
                py_opt(self.mse)
            ),
            "goal_reached" => format!(
                "Command(kind='goal_reached', goal={}, mse={})",
                py_opt(self.goal),
                py_opt(self.mse)
            ),
            "failed" => format!(
                "Command(kind='failed', message={:?})",
                self.message.as_deref().unwrap_or_default()
            ),
            kind => format!("Command(kind='{kind}')"),
        }
    }
}

/// `value` as Python prints an optional number.
fn py_opt(value: Option<impl std::fmt::Display>) -> String {
    value.map_or_else(|| "None".to_owned(), |v| v.to_string())
}

/// The planner (Algorithms 1 and 2 of the thesis) as a state machine.
#[pyclass(name = "Planner", module = "dlo")]
pub(crate) struct PyPlanner {
    /// The planner; the lock lets a step run without the GIL.
    inner: Mutex<Planner>,
    /// The configuration it was made with.
    config: Py<PyPlannerConfig>,
    /// Gripper DOF.
    m: usize,
    /// Tracking points.
    n_t: usize,
}

impl PyPlanner {
    fn lock(&self) -> MutexGuard<'_, Planner> {
        // A poisoned lock would mean a panic in the library, which never happens on
        // any input; the state is still the planner's own.
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The observation from Python's arrays; shapes are checked here (`ValueError`),
    /// values by the planner (a non-finite entry fails the run).
    fn observation(
        &self,
        points: &Bound<'_, PyAny>,
        r: &Bound<'_, PyAny>,
        contacts: Option<Vec<usize>>,
        visible: Option<Vec<bool>>,
    ) -> PyResult<Observation> {
        let points = arrays::points(points, Some(self.n_t), "points")?;
        let r = arrays::vector(r, Some(self.m), "r")?;
        let obs = Observation::from_slices(&points, &r);
        let obs = match contacts {
            Some(ids) => obs.with_contacts(ids.into_iter().map(ObstacleId).collect::<Vec<_>>()),
            None => obs,
        };
        match visible {
            Some(v) if v.len() != self.n_t => {
                Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "`visible` has {} flags, expected one per tracking point ({})",
                    v.len(),
                    self.n_t
                )))
            }
            Some(v) => Ok(obs.with_visible(v)),
            None => Ok(obs),
        }
    }

    /// One step without the GIL, and its command for Python.
    fn step_obs(&self, py: Python<'_>, obs: &Observation) -> PyResult<PyCommand> {
        let (command, goal, mse) = py.detach(|| {
            let mut planner = self.lock();
            let command = planner.step(obs);
            (command, planner.current_goal(), planner.current_mse())
        });
        command_out(py, command, goal, mse)
    }
}

/// The library's command as a `dlo.Command`.
fn command_out(
    py: Python<'_>,
    command: Command,
    goal: Option<usize>,
    mse: Option<f64>,
) -> PyResult<PyCommand> {
    let mut out = PyCommand {
        kind: "done",
        dr: None,
        goal: None,
        mse,
        message: None,
        failure: None,
    };
    match command {
        Command::Move { dr } => {
            out.kind = "move";
            out.dr = Some(arrays::vector_out(py, dr.as_slice()).unbind());
            out.goal = goal;
        }
        Command::GoalReached { goal, mse } => {
            out.kind = "goal_reached";
            out.goal = Some(goal);
            out.mse = Some(mse);
        }
        Command::Done => {}
        Command::Failed(failure) => {
            out.kind = "failed";
            out.message = Some(failure.to_string());
            out.failure = Some(convert::failure(py, &failure)?.unbind());
        }
    }
    Ok(out)
}

/// `observe()`'s answer: `(points, r)` or `(points, r, contacts)`.
type Observed<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>, Option<Vec<usize>>);

fn unpack_observed<'py>(value: &Bound<'py, PyAny>) -> PyResult<Observed<'py>> {
    let tuple = value.cast::<PyTuple>().map_err(|_| {
        value_error("`observe()` must return a tuple (points, r) or (points, r, contacts)")
    })?;
    match tuple.len() {
        2 => Ok((tuple.get_item(0)?, tuple.get_item(1)?, None)),
        3 => Ok((
            tuple.get_item(0)?,
            tuple.get_item(1)?,
            tuple.get_item(2)?.extract()?,
        )),
        n => Err(value_error(format!(
            "`observe()` returned a tuple of {n} items: expected (points, r) or (points, r, contacts)"
        ))),
    }
}

#[pymethods]
impl PyPlanner {
    /// A planner for `config`, with a new estimator of the configuration's kind.
    #[new]
    fn new(config: Bound<'_, PyPlannerConfig>) -> PyResult<Self> {
        let cfg = config.get();
        Ok(Self {
            inner: Mutex::new(cfg.build()?),
            m: cfg.m,
            n_t: cfg.n_t,
            config: config.unbind(),
        })
    }

    /// Takes in an observation and answers what to do next (a `Command`).
    ///
    /// points: the tracking points, `(N_t, 3)` (or flat `(3 N_t,)`); r: the gripper
    /// configuration, `(m,)`; contacts: the obstacle ids touched now, or None if not
    /// sensed. After a "move", execute `dr` and step with the new observation; the
    /// difference is recorded as a sample. A wrong shape raises ValueError and leaves
    /// the planner as it was; a non-finite value fails the run (kind "failed").
    /// visible: one flag per tracking point, False where the tracker lost it (its
    /// coordinates, NaN allowed, are then ignored); None: every point was seen.
    #[pyo3(signature = (points, r, contacts=None, visible=None))]
    fn step(
        &self,
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        r: &Bound<'_, PyAny>,
        contacts: Option<Vec<usize>>,
        visible: Option<Vec<bool>>,
    ) -> PyResult<PyCommand> {
        let obs = self.observation(points, r, contacts, visible)?;
        self.step_obs(py, &obs)
    }

    /// Drives a plant to the end: `observe() -> (points, r)` or `(points, r,
    /// contacts)`, `apply(dr)` executes an increment. Returns the trace (a dict) once
    /// every goal is reached; raises PlannerError (with `failure` and `trace`) if the
    /// run fails. An exception from `observe` or `apply` fails the run with a plant
    /// failure and propagates.
    fn run<'py>(
        &self,
        py: Python<'py>,
        observe: &Bound<'py, PyAny>,
        apply: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        loop {
            let observed = match observe.call0().and_then(|v| unpack_observed(&v)) {
                Ok(o) => o,
                Err(e) => return Err(self.plant_failed(py, PlantOperation::Observe, e)),
            };
            let obs = self.observation(&observed.0, &observed.1, observed.2, None)?;
            let command = self.step_obs(py, &obs)?;
            match command.kind {
                "move" => {
                    if let Err(e) = apply.call1((command.dr,)) {
                        return Err(self.plant_failed(py, PlantOperation::Apply, e));
                    }
                }
                "goal_reached" => {}
                "done" => return self.trace(py),
                _ => {
                    let failure = self.lock().failure().cloned();
                    return Err(match failure {
                        Some(f) => {
                            let err = errors::planner_failure(py, &f);
                            err.value(py).setattr("trace", self.trace(py)?)?;
                            err
                        }
                        None => value_error("the planner failed without a failure"),
                    });
                }
            }
        }
    }

    /// Ends the run with a plant failure (for loops that step the planner
    /// themselves) and returns the failed command.
    #[pyo3(signature = (message, operation="apply"))]
    fn report_plant_error(
        &self,
        py: Python<'_>,
        message: &str,
        operation: &str,
    ) -> PyResult<PyCommand> {
        let operation = plant_operation(operation)?;
        let failure = self
            .lock()
            .report_plant_error(operation, &PlantMessage(message.to_owned()));
        command_out(
            py,
            Command::Failed(failure),
            None,
            self.lock().current_mse(),
        )
    }

    /// The trace so far as a dict.
    fn trace<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let trace = self.lock().trace().clone();
        convert::to_py(py, &trace)
    }

    /// One dict per goal started: the thesis-style table's numbers.
    fn goal_rows<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rows = self.lock().trace().goal_rows();
        convert::to_py(py, &rows)
    }

    /// The goal table in Markdown.
    fn goal_table(&self) -> String {
        self.lock().trace().goal_table_markdown()
    }

    /// `"initial_motion"`, `"tracking"`, `"done"` or `"failed"`.
    #[getter]
    fn phase(&self) -> &'static str {
        match self.lock().phase() {
            Phase::InitialMotion { .. } => "initial_motion",
            Phase::Tracking { .. } => "tracking",
            Phase::Done => "done",
            Phase::Failed(_) => "failed",
        }
    }

    /// During the initial motions, `(path, waypoint)`: the waypoint being driven to.
    #[getter]
    fn initial_waypoint(&self) -> Option<(usize, usize)> {
        match self.lock().phase() {
            Phase::InitialMotion { path, waypoint } => Some((*path, *waypoint)),
            _ => None,
        }
    }

    /// The goal being tracked, or `None`.
    #[getter]
    fn current_goal(&self) -> Option<usize> {
        self.lock().current_goal()
    }

    /// The MSE of the last observation to the current goal (goal 0 during the
    /// initial motions); `None` before the first step.
    #[getter]
    fn current_mse(&self) -> Option<f64> {
        self.lock().current_mse()
    }

    /// Samples (executed increments) so far.
    #[getter]
    fn samples(&self) -> usize {
        self.lock().samples()
    }

    /// `(m, d)`: gripper DOF and cable coordinates (`d = 3 N_t`).
    #[getter]
    fn dims(&self) -> (usize, usize) {
        self.lock().dims()
    }

    /// The learned model `G`, shape `(m, d)`, or `None` before the first fit.
    #[getter]
    fn model<'py>(&self, py: Python<'py>) -> Option<Bound<'py, numpy::PyArray2<f64>>> {
        self.lock()
            .estimator()
            .inverse()
            .map(|g| arrays::matrix_out(py, g))
    }

    /// The forward Jacobian `A`, shape `(d, m)`, for estimators that have one.
    #[getter]
    fn jacobian<'py>(&self, py: Python<'py>) -> Option<Bound<'py, numpy::PyArray2<f64>>> {
        self.lock()
            .estimator()
            .forward()
            .map(|a| arrays::matrix_out(py, a))
    }

    /// The failure as a dict, once the planner has failed.
    #[getter]
    fn failure<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let failure = self.lock().failure().cloned();
        failure.map(|f| convert::failure(py, &f)).transpose()
    }

    /// The configuration.
    #[getter]
    fn config(&self, py: Python<'_>) -> Py<PyPlannerConfig> {
        self.config.clone_ref(py)
    }

    fn __repr__(&self) -> String {
        let planner = self.lock();
        format!(
            "Planner(phase={:?}, samples={}, current_mse={})",
            planner.phase(),
            planner.samples(),
            py_opt(planner.current_mse())
        )
    }
}

impl PyPlanner {
    /// Records a plant exception as `Failure::Plant` and gives the exception back.
    fn plant_failed(&self, py: Python<'_>, operation: PlantOperation, e: PyErr) -> PyErr {
        let message = e.value(py).to_string();
        let name = e
            .get_type(py)
            .name()
            .map_or_else(|_| "Exception".to_owned(), |n| n.to_string());
        self.lock()
            .report_plant_error(operation, &PlantMessage(format!("{name}: {message}")));
        e
    }
}

fn plant_operation(name: &str) -> PyResult<PlantOperation> {
    match name {
        "observe" => Ok(PlantOperation::Observe),
        "apply" => Ok(PlantOperation::Apply),
        other => Err(value_error(format!(
            "invalid parameter `operation` = {other:?}: must be \"observe\" or \"apply\""
        ))),
    }
}
