//! `dlo.Planner` and `dlo.Command`: the sans-IO planner, one observation in and one
//! command out, for a loop the caller owns (`step`) or one it hands over (`run`).

use std::sync::{Mutex, MutexGuard};

use dlo_planner::{Command, Observation, Phase, Planner, PlantOperation};
use numpy::PyArray1;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays;
use crate::config::PyPlannerConfig;
use crate::convert;
use crate::errors::{self, PlannerError, value_error};
use crate::observe::ObservationArgs;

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
    /// The MSE to the current goal (goal 0 during the initial motions) of the shape
    /// the planner works on: with a tracker's noise set (`tracker_std`,
    /// `shape_filter`), its filtered estimate of the tracking points; noise-free, the
    /// observation itself. For `"goal_reached"`, the MSE it was reached with.
    #[pyo3(get)]
    mse: Option<f64>,
    /// The MSE of the raw observation (its visible points) to the same goal; equal to
    /// `mse` noise-free with every point visible.
    #[pyo3(get)]
    observed_mse: Option<f64>,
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
                "Command(kind='move', dr={}, goal={}, mse={}, observed_mse={})",
                self.dr
                    .as_ref()
                    .map_or_else(|| "None".to_owned(), |d| d.bind(py).to_string()),
                py_opt(self.goal),
                py_opt(self.mse),
                py_opt(self.observed_mse)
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

    /// One step without the GIL, and its command for Python.
    fn step_obs(&self, py: Python<'_>, obs: &Observation) -> PyResult<PyCommand> {
        let (command, goal, mse, observed) = py.detach(|| {
            let mut planner = self.lock();
            let command = planner.step(obs);
            (
                command,
                planner.current_goal(),
                planner.current_mse(),
                planner.observed_mse(),
            )
        });
        command_out(py, command, goal, mse, observed)
    }
}

/// The library's command as a `dlo.Command`.
fn command_out(
    py: Python<'_>,
    command: Command,
    goal: Option<usize>,
    mse: Option<f64>,
    observed_mse: Option<f64>,
) -> PyResult<PyCommand> {
    let mut out = PyCommand {
        kind: "done",
        dr: None,
        goal: None,
        mse,
        observed_mse,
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
    /// sensed; visible: one flag per tracking point, False where the tracker lost it
    /// (its coordinates, NaN allowed, are then ignored), None: every point was seen.
    /// After a "move", execute `dr` and step with the new observation; the difference
    /// is recorded as a sample.
    ///
    /// The obstacles, for the constrained decision (keywords; linearised at this
    /// observation): a, b: rows `a @ dr <= b` on the gripper increment, `a` of shape
    /// `(rows, m)`, `b` `(rows,)`, with optional row_ids (ints, default 0, 1, ...) that
    /// name them in failures and the trace; gaps, normals: tracking points' gaps to
    /// obstacles `(k,)` and the obstacles' outward unit normals there `(k, 3)`, which
    /// the planner keeps positive through its model, with gap_points (the tracking
    /// point of each; default 0..N_t when k == N_t) and gap_obstacles (obstacle ids,
    /// default 0). The unconstrained decision ignores them.
    ///
    /// A wrong shape, a non-finite visible point or configuration, or an index out of
    /// range raises ValueError naming the argument, and leaves the planner as it was.
    #[pyo3(signature = (
        points, r, contacts=None, visible=None, *, a=None, b=None, row_ids=None,
        gaps=None, normals=None, gap_points=None, gap_obstacles=None
    ))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        points: Bound<'py, PyAny>,
        r: Bound<'py, PyAny>,
        contacts: Option<Bound<'py, PyAny>>,
        visible: Option<Bound<'py, PyAny>>,
        a: Option<Bound<'py, PyAny>>,
        b: Option<Bound<'py, PyAny>>,
        row_ids: Option<Bound<'py, PyAny>>,
        gaps: Option<Bound<'py, PyAny>>,
        normals: Option<Bound<'py, PyAny>>,
        gap_points: Option<Bound<'py, PyAny>>,
        gap_obstacles: Option<Bound<'py, PyAny>>,
    ) -> PyResult<PyCommand> {
        let args = ObservationArgs {
            points: Some(points),
            r: Some(r),
            contacts,
            visible,
            a,
            b,
            row_ids,
            gaps,
            normals,
            gap_points,
            gap_obstacles,
        };
        let obs = args.observation(self.m, self.n_t)?;
        self.step_obs(py, &obs)
    }

    /// Drives a plant to the end: `run(plant)` with a plant object that has
    /// `observe()` and `apply(dr)` methods, or `run(observe, apply)` with the two
    /// callables. `observe()` returns `(points, r)`, `(points, r, contacts)` or a dict
    /// of `step`'s arguments (`points`, `r`, and any of `contacts`, `visible`, `a`,
    /// `b`, `row_ids`, `gaps`, `normals`, `gap_points`, `gap_obstacles`); `apply(dr)`
    /// executes an increment. Returns the trace (a dict) once every goal is reached;
    /// raises PlannerError (with `failure` and `trace`) if the run fails. An exception
    /// from `observe` or `apply`, or an observation `step` refuses (ValueError), fails
    /// the run with a plant failure and propagates; the planner keeps its trace
    /// (`trace()`, `goal_rows()`).
    #[pyo3(signature = (observe, apply=None))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        observe: &Bound<'py, PyAny>,
        apply: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (observe, apply) = match apply {
            Some(apply) => (observe.clone(), apply.clone()),
            None => match (observe.getattr("observe"), observe.getattr("apply")) {
                (Ok(o), Ok(a)) => (o, a),
                _ => {
                    return Err(PyTypeError::new_err(
                        "`run` takes a plant with observe() and apply(dr) methods, or the \
                         two callables: run(observe, apply)",
                    ));
                }
            },
        };
        loop {
            let observed = observe
                .call0()
                .and_then(|v| ObservationArgs::from_observed(&v)?.observation(self.m, self.n_t));
            let obs = match observed {
                Ok(obs) => obs,
                Err(e) => return Err(self.plant_failed(py, PlantOperation::Observe, e)),
            };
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
        let planner = self.lock();
        let (mse, observed) = (planner.current_mse(), planner.observed_mse());
        drop(planner);
        command_out(py, Command::Failed(failure), None, mse, observed)
    }

    /// The trace so far as a dict.
    fn trace<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let trace = self.lock().trace().clone();
        convert::to_py(py, &trace)
    }

    /// One dict per goal started: the thesis-style table's numbers (MSE at the start,
    /// after 1/3 and 2/3 of the goal's samples and at the end, the refits, samples and
    /// decisions), whole whatever the config's `trace` keeps.
    fn goal_rows<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rows = self.lock().trace().goal_rows();
        convert::to_py(py, &rows)
    }

    /// The goal table in Markdown (`goal_rows()` as a table).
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

    /// The MSE to the current goal (goal 0 during the initial motions) of the shape
    /// the planner works on, after the last step: with a tracker's noise set, its
    /// filtered estimate of the tracking points; noise-free, the last observation
    /// itself. `None` before the first step.
    #[getter]
    fn current_mse(&self) -> Option<f64> {
        self.lock().current_mse()
    }

    /// The MSE of the last raw observation (its visible points) to the current goal;
    /// equal to `current_mse` noise-free with every point visible. `None` before the
    /// first step.
    #[getter]
    fn observed_mse(&self) -> Option<f64> {
        self.lock().observed_mse()
    }

    /// Whether the next `step` may make a decision that uses the obstacle
    /// constraints (the constrained decision, with no decision under way): a plant
    /// whose constraints are costly may pass them only then.
    #[getter]
    fn wants_constraints(&self) -> bool {
        self.lock().wants_constraints()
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
