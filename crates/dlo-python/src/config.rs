//! `dlo.PlannerConfig`: the planner's parameters, goals and initial paths from numpy
//! arrays or nested lists, validated when it is made.

use dlo_jacobian::{DofScales, EstimatorConfig};
use dlo_planner::{
    DecisionRule, DofLimit, Excitation, Goal, GoalTest, ObstacleId, Planner, PlannerConfig,
    StallConfig, StepSizes, TraceRetention, WindowRule,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{self, shape_str};
use crate::convert;
use crate::errors::{self, value_error};
use crate::fit::estimator_config;
use crate::options;

/// The planner's configuration; every rule is checked when it is made (`ValueError`
/// naming the field, the value and the rule). Left out, a setting takes the default
/// `dlo run` gives a scenario that leaves it out (the goal tested after every
/// sample, the constrained decision), else the planner library's.
///
/// goals: one `(N_t, 3)` array (or flat `(3 N_t,)`) per desired cable configuration,
///     in order, or one `(goals, N_t, 3)` array.
/// thresholds: eps_i per goal, in eq. 2.13 units (mean squared point distance).
/// initial_paths: paths of absolute gripper waypoints, each a `(waypoints, m)` array
///     or a list of waypoints, driven in order along straight lines; may be empty
///     with a prior.
/// n_max: samples kept in the window at most; t_max: refit every t_max samples at
///     most. None (the default): the planner library's defaults.
/// sample_increment: the largest norm of one executed increment (one sample);
///     required (ValueError if None).
/// step_bound: u of eq. 2.12, the largest norm of one control decision (keyword,
///     required: a length has no unit-free default; the thesis uses 5 mm with
///     sample_increment 0.05 mm). estimator, estimator_options: the
///     estimator's name and its configuration's fields (e.g. `{"rcond": 1e-6}`).
/// dof: gripper DOF m, inferred from the first waypoint (or dof_scales, limits,
///     excitation, the prior's dofs) when not given. dof_scales: per-DOF scales of
///     every norm (also the estimator's unless its options set `scales`). min_step:
///     an optional minimum decision norm. limits: per DOF, `(min, max)` or None.
/// forbidden, goal_forbidden: obstacle ids never to touch, globally and per goal.
/// max_samples_per_goal, max_samples_total: budgets (default 50 000, 500 000).
/// stall, stall_window, stall_min_improvement: the stall test (on, 2000, 0.01).
/// excitation, half_cycles: per-DOF dither amplitudes (and half-cycle counts) of the
///     initial motions. refit_on_zero_step: fit again before failing on a zero step.
/// tracker_std: the tracker's error per coordinate, shorthand for
///     `shape_filter={"measurement_std": ...}`; above 0 the planner works on its shape
///     estimate (a Kalman filter per point, outliers gated, hidden points predicted)
///     instead of the raw points (default 0: points used as observed).
/// shape_filter: a dict of the shape estimate's settings, each optional:
///     measurement_std (0), model_error (0.3), process_std (None: measurement_std /
///     20), gate (16), max_rejections (8), goal_confidence (the standard errors the
///     goal test allows for: EVERY_SAMPLE_GOAL_CONFIDENCE, 2, with goal_test
///     "every-sample", else 1), samples ("estimate" or "observations").
/// trace: what `Planner.trace()` keeps: "full" (default), "off", or
///     `(samples, events)`, at least that many of the newest records and at most twice
///     as many, for bounded memory on a long run; `goal_rows()` stays whole.
/// goal_test: when the goal is tested: "every-sample" (the default: after every
///     sample too, so a decision stops where the cable enters the goal) or
///     "decisions" (before each control decision only, Algorithm 2's).
/// decision: how a decision is bounded: "constrained" (the default: the nearest
///     increment to the model's that keeps the step bound, the limits and the
///     obstacle constraints passed to `step`; with none passed, the thesis's step
///     itself), "unconstrained" (the thesis's law, eq. 2.12, then a clamp at the
///     limits), or `{"kind": "constrained", "tracking_points": True,
///     "max_iterations": 50}` (whether the points' gaps become rows; the solver's
///     iteration cap, 1 to 1000).
/// window: the sample window: "fixed" (the default, the newest n_max samples),
///     "adaptive" (cut when the model stops predicting, grown back up to n_max), or
///     `{"kind": "adaptive", "min": 200, "max_error": 0.5, "keep": 0.75}` (fewest
///     samples a cut leaves, default 200, at most half of n_max in effect; the relative
///     prediction error that cuts; the fraction a cut keeps).
/// prior: the diminishing-rigidity prior, a model from the cable's geometry that
///     needs no samples (with it `initial_paths` may be empty): a dict with
///     grasps (the arc length at which each gripper holds the cable), dofs (what each
///     DOF of r does: "x", "y", "z" translate gripper 0 along a world axis, "roll",
///     "pitch", "yaw" rotate it about one; `(gripper, name)` for another gripper;
///     or `{"kind": "translation" | "rotation", "axis": [ax, ay, az], "gripper": g}`),
///     point_arc_lengths (the tracking points' arc lengths, `(N_t,)`; default evenly
///     over `length`), length (the cable's; default the span of point_arc_lengths),
///     translation and rotation (e-foldings of the effect over the cable's length,
///     default 2 each, at most 50), usage ("regularised", the default: every fit is
///     pulled towards it; "start": the model until the first fit; "alone": never
///     fitted; or `{"kind": "regularised", "samples": 200, "half_life": 2000}`), and
///     an optional `"kind": "diminishing-rigidity"`.
/// travel: the window and the refit period in gripper travel, with n_max and t_max
///     as caps: "on" or True (the default: `{"window": 50, "refit": 10}`, in step
///     bounds), "off" or False (the thesis's windows in samples alone), or a dict of
///     its fields.
/// recovery: the recovery from false fixed points (a probe of every DOF and a local
///     fit when the steps collapse or the MSE stops falling): "on" or True (the
///     default), "off" or False, or a dict of its fields (`patience`,
///     `min_relative_improvement`, `probe`, `local_travel`, `max_per_goal`).
/// zero_step: a proposal at most this fraction of the step bound is a zero step (in
///     [0, 1); default the library's, 0.01).
#[pyclass(name = "PlannerConfig", module = "dlo", frozen)]
#[derive(Debug, Clone)]
pub(crate) struct PyPlannerConfig {
    /// The library's configuration.
    pub(crate) config: PlannerConfig,
    /// The estimator to build for the planner.
    pub(crate) estimator: EstimatorConfig,
    /// Gripper DOF.
    pub(crate) m: usize,
    /// Tracking points.
    pub(crate) n_t: usize,
}

/// `goal_test="decisions"` or `"every-sample"`.
fn read_goal_test(name: &str) -> PyResult<GoalTest> {
    match name {
        "decisions" => Ok(GoalTest::Decisions),
        "every-sample" => Ok(GoalTest::EverySample),
        other => Err(value_error(format!(
            "invalid parameter `goal_test` = {other:?}: must be \"decisions\" or \"every-sample\""
        ))),
    }
}

/// The goals: a sequence of `(N_t, 3)` arrays (or a `(goals, N_t, 3)` array), every
/// one with the same `N_t`. Returns the flat goals and `N_t`.
fn read_goals(goals: &Bound<'_, PyAny>) -> PyResult<(Vec<Vec<f64>>, usize)> {
    let mut out = Vec::new();
    let mut n_t = None;
    for (i, goal) in goals.try_iter()?.enumerate() {
        let flat = arrays::points(&goal?, n_t, &format!("goals[{i}]"))?;
        n_t.get_or_insert(flat.len() / 3);
        out.push(flat);
    }
    match n_t {
        Some(n_t) => Ok((out, n_t)),
        None => Err(value_error(
            "invalid parameter `goals` = []: at least one goal is required",
        )),
    }
}

/// The initial paths: a sequence of paths, each a `(waypoints, m)` array or a list
/// of waypoints.
fn read_paths(paths: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<Vec<f64>>>> {
    let mut out = Vec::new();
    for (p, path) in paths.try_iter()?.enumerate() {
        let field = format!("initial_paths[{p}]");
        let flat = arrays::read(&path?, &field)?;
        let waypoints = match flat.shape.as_slice() {
            [0] => Vec::new(),
            [_, cols] if *cols > 0 => flat.data.chunks(*cols).map(<[f64]>::to_vec).collect(),
            shape => {
                return Err(value_error(format!(
                    "`{field}` has shape {}: expected (waypoints, m), one row per waypoint",
                    shape_str(shape)
                )));
            }
        };
        out.push(waypoints);
    }
    Ok(out)
}

/// The number of gripper DOF: `dof` if given, else the length of the first thing
/// that has one.
fn infer_dof(dof: Option<usize>, hints: &[Option<usize>]) -> PyResult<usize> {
    dof.or_else(|| hints.iter().flatten().next().copied())
        .ok_or_else(|| {
            value_error(
                "invalid parameter `dof` = None: the number of gripper DOF cannot be inferred \
                 without an initial waypoint, dof_scales, limits, excitation or a prior's \
                 dofs; give dof=",
            )
        })
}

/// The goals: points, thresholds and the obstacles each forbids (one list per goal,
/// if given).
fn make_goals(
    points: Vec<Vec<f64>>,
    eps: Vec<f64>,
    forbidden: Option<Vec<Vec<usize>>>,
) -> PyResult<Vec<Goal>> {
    if let Some(per_goal) = &forbidden
        && per_goal.len() != points.len()
    {
        return Err(value_error(format!(
            "dimension mismatch for `goal_forbidden`: expected {}, got {}",
            points.len(),
            per_goal.len()
        )));
    }
    let mut per_goal = forbidden.unwrap_or_default().into_iter();
    Ok(points
        .into_iter()
        .zip(eps)
        .map(|(points, eps)| {
            let forbidden = per_goal.next().unwrap_or_default();
            Goal::new(points, eps)
                .with_forbidden(forbidden.into_iter().map(ObstacleId).collect::<Vec<_>>())
        })
        .collect())
}

/// `trace=`: `"full"`, `"off"`, or `(samples, events)` for the most recent records.
fn read_trace(trace: &Bound<'_, PyAny>) -> PyResult<TraceRetention> {
    if let Ok(name) = trace.extract::<String>() {
        return match name.as_str() {
            "full" => Ok(TraceRetention::Full),
            "off" => Ok(TraceRetention::Off),
            other => Err(value_error(format!(
                "invalid parameter `trace` = {other:?}: must be \"full\", \"off\" or \
                 (samples, events)"
            ))),
        };
    }
    let (samples, events) = trace.extract::<(usize, usize)>().map_err(|_| {
        value_error(
            "invalid parameter `trace`: must be \"full\", \"off\" or (samples, events), \
             two counts of records to keep",
        )
    })?;
    Ok(TraceRetention::Recent { samples, events })
}

#[pymethods]
impl PyPlannerConfig {
    #[new]
    #[pyo3(signature = (
        goals, thresholds, initial_paths, n_max=None, t_max=None, sample_increment=None, *,
        step_bound, estimator="inverse-ls", estimator_options=None, dof=None,
        dof_scales=None, min_step=None, limits=None, forbidden=None, goal_forbidden=None,
        max_samples_per_goal=None, max_samples_total=None, stall=true, stall_window=None,
        stall_min_improvement=None, excitation=None, half_cycles=None,
        refit_on_zero_step=None, tracker_std=None, shape_filter=None, trace=None,
        goal_test=None, decision=None, window=None, prior=None, travel=None, recovery=None,
        zero_step=None
    ))]
    fn new(
        goals: &Bound<'_, PyAny>,
        thresholds: &Bound<'_, PyAny>,
        initial_paths: &Bound<'_, PyAny>,
        n_max: Option<usize>,
        t_max: Option<usize>,
        sample_increment: Option<f64>,
        step_bound: f64,
        estimator: &str,
        estimator_options: Option<&Bound<'_, PyDict>>,
        dof: Option<usize>,
        dof_scales: Option<&Bound<'_, PyAny>>,
        min_step: Option<f64>,
        limits: Option<Vec<Option<(f64, f64)>>>,
        forbidden: Option<Vec<usize>>,
        goal_forbidden: Option<Vec<Vec<usize>>>,
        max_samples_per_goal: Option<usize>,
        max_samples_total: Option<usize>,
        stall: bool,
        stall_window: Option<usize>,
        stall_min_improvement: Option<f64>,
        excitation: Option<&Bound<'_, PyAny>>,
        half_cycles: Option<Vec<u32>>,
        refit_on_zero_step: Option<bool>,
        tracker_std: Option<f64>,
        shape_filter: Option<&Bound<'_, PyAny>>,
        trace: Option<&Bound<'_, PyAny>>,
        goal_test: Option<&str>,
        decision: Option<&Bound<'_, PyAny>>,
        window: Option<&Bound<'_, PyAny>>,
        prior: Option<&Bound<'_, PyAny>>,
        travel: Option<&Bound<'_, PyAny>>,
        recovery: Option<&Bound<'_, PyAny>>,
        zero_step: Option<f64>,
    ) -> PyResult<Self> {
        let sample_increment = sample_increment.ok_or_else(|| {
            value_error(
                "invalid parameter `sample_increment` = None: required, the largest norm of \
                 one executed increment in the gripper configuration's units (no unit-free \
                 default)",
            )
        })?;
        let (goal_points, n_t) = read_goals(goals)?;
        let eps = arrays::vector(thresholds, Some(goal_points.len()), "thresholds")?;
        let paths = read_paths(initial_paths)?;
        let dof_scales = dof_scales
            .map(|s| arrays::vector(s, None, "dof_scales"))
            .transpose()?;
        let excitation = excitation
            .map(|a| arrays::vector(a, None, "excitation"))
            .transpose()?;
        let prior = options::prior(prior, n_t)?;
        let first_waypoint = paths.iter().flatten().next().map(Vec::len);
        let m = infer_dof(
            dof,
            &[
                first_waypoint,
                dof_scales.as_ref().map(Vec::len),
                limits.as_ref().map(Vec::len),
                excitation.as_ref().map(Vec::len),
                prior.as_ref().map(|p| p.geometry.dofs.len()),
            ],
        )?;
        let goals = make_goals(goal_points, eps, goal_forbidden)?;

        let steps = StepSizes {
            step_bound,
            sample_increment,
        };
        let mut config = PlannerConfig::new(goals, paths, steps);
        // Left out: the library's defaults, whatever they are.
        if let Some(n) = n_max {
            config.n_max = n;
        }
        if let Some(t) = t_max {
            config.t_max = t;
        }
        config.min_step = min_step;
        let scales = dof_scales
            .map(|s| DofScales::new(s).map_err(|e| errors::jacobian(&e)))
            .transpose()?;
        config.dof_scales.clone_from(&scales);
        config.limits = limits
            .unwrap_or_default()
            .into_iter()
            .map(|l| l.map(|(min, max)| DofLimit::new(min, max)))
            .collect();
        config.forbidden = forbidden
            .unwrap_or_default()
            .into_iter()
            .map(ObstacleId)
            .collect();
        if let Some(n) = max_samples_per_goal {
            config.max_samples_per_goal = n;
        }
        if let Some(n) = max_samples_total {
            config.max_samples_total = n;
        }
        config.stall = stall.then(|| {
            let default = StallConfig::default();
            StallConfig {
                window: stall_window.unwrap_or(default.window),
                min_relative_improvement: stall_min_improvement
                    .unwrap_or(default.min_relative_improvement),
            }
        });
        config.excitation = match (excitation, half_cycles) {
            (Some(a), Some(n)) => Some(Excitation::new(a).with_half_cycles(n)),
            (Some(a), None) => Some(Excitation::new(a)),
            (None, Some(_)) => {
                return Err(value_error(
                    "invalid parameter `half_cycles`: given without `excitation` amplitudes",
                ));
            }
            (None, None) => None,
        };
        if let Some(b) = refit_on_zero_step {
            config.refit_on_zero_step = b;
        }
        if let Some(trace) = trace {
            config.trace = read_trace(trace)?;
        }
        // The scenario layer's defaults (`dlo run`'s), not the library's: the goal
        // tested after every sample, the constrained decision, two standard errors
        // in the goal test.
        config.goal_test = match goal_test {
            Some(test) => read_goal_test(test)?,
            None => GoalTest::EverySample,
        };
        config.shape_filter = options::shape_filter(shape_filter, tracker_std, config.goal_test)?;
        config.decision = options::decision(decision)?;
        config.window = options::window(window)?;
        config.prior = prior;
        // Left out: the library's (on, with its defaults).
        if let Some(t) = travel {
            config.travel = options::switched(t, "travel")?;
        }
        if let Some(r) = recovery {
            config.recovery = options::switched(r, "recovery")?;
        }
        if let Some(z) = zero_step {
            config.zero_step = z;
        }

        let mut estimator = estimator_config(estimator, estimator_options)?;
        // The planner's norms and the estimator's should agree: the scales apply to
        // both unless the estimator's options set their own.
        if let Some(scales) = scales {
            estimator.scales_mut().get_or_insert(scales);
        }
        let made = Self {
            config,
            estimator,
            m,
            n_t,
        };
        // Every rule is checked now, not at the first step.
        made.build()?;
        Ok(made)
    }

    /// Gripper DOF `m`.
    #[getter]
    fn dof(&self) -> usize {
        self.m
    }

    /// Tracking points `N_t` (the cable has `d = 3 N_t` coordinates).
    #[getter]
    fn n_tracking(&self) -> usize {
        self.n_t
    }

    /// The number of goals.
    #[getter]
    fn n_goals(&self) -> usize {
        self.config.goals.len()
    }

    /// The estimator's name, e.g. `"inverse-ls"`.
    #[getter]
    fn estimator(&self) -> &'static str {
        self.estimator.kind().name()
    }

    /// The whole configuration as a dict (the library's serde form): `planner` and
    /// `estimator`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        dict.set_item("planner", convert::to_py(py, &self.config)?)?;
        dict.set_item("estimator", convert::to_py(py, &self.estimator)?)?;
        Ok(dict)
    }

    fn __repr__(&self) -> String {
        let c = &self.config;
        format!(
            "PlannerConfig(goals={}, n_tracking={}, dof={}, initial_paths={}, n_max={}, \
             t_max={}, sample_increment={}, step_bound={}, estimator={:?}, \
             goal_test={:?}, decision={:?}, window={:?}, prior={}, tracker_std={})",
            c.goals.len(),
            self.n_t,
            self.m,
            c.initial_paths.len(),
            c.n_max,
            c.t_max,
            c.sample_increment,
            c.step_bound,
            self.estimator.kind().name(),
            match c.goal_test {
                GoalTest::Decisions => "decisions",
                GoalTest::EverySample => "every-sample",
            },
            match c.decision {
                DecisionRule::Unconstrained => "unconstrained",
                DecisionRule::Constrained(_) => "constrained",
            },
            match c.window {
                WindowRule::Fixed => "fixed",
                WindowRule::Adaptive(_) => "adaptive",
            },
            if c.prior.is_some() {
                "\"diminishing-rigidity\""
            } else {
                "None"
            },
            c.shape_filter.measurement_std
        )
    }
}

impl PyPlannerConfig {
    /// A planner for this configuration, with a new estimator.
    pub(crate) fn build(&self) -> PyResult<Planner> {
        let estimator = self
            .estimator
            .build(self.m, 3 * self.n_t)
            .map_err(|e| errors::jacobian(&e))?;
        Planner::new(self.config.clone(), estimator).map_err(|e| errors::config(&e))
    }
}
