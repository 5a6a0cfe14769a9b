//! The state machine of Algorithm 2.

use std::collections::VecDeque;

use dlo_jacobian::{Estimator, JacobianError, SampleWindow};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use tracing::{debug, warn};

use crate::config::{ConfigError, GoalTest, PlannerConfig};
use crate::decision::{DecisionCache, DecisionRule};
use crate::excitation::Dither;
use crate::failure::{EstimatorStage, Failure, PlantOperation};
use crate::model::Model;
use crate::observation::{Observation, point_mse};
use crate::plant::{Outcome, Plant};
use crate::shape::{SampleSource, ShapeEstimate, UpdateStats};
use crate::trace::{Event, Stage, Trace};
use crate::window::{PredictionWatch, WindowRule};

mod decide;
mod goal;
mod initial;
mod learn;
mod recover;

use goal::GoalProgress;
use recover::Probe;

/// Where the planner is in Algorithm 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Phase {
    /// Driving the initial motions: moving towards waypoint `waypoint` of path `path`.
    InitialMotion {
        /// Path index in `initial_paths`.
        path: usize,
        /// Waypoint index within the path.
        waypoint: usize,
    },
    /// Tracking goal `goal` (the while loop of Algorithm 2, lines 5-17).
    Tracking {
        /// Goal index.
        goal: usize,
    },
    /// Every goal was reached.
    Done,
    /// The run failed, for this reason.
    Failed(Failure),
}

/// The planner's answer to one observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Move the grippers by the increment `dr` (length `m`), then observe again.
    Move {
        /// The gripper increment.
        dr: DVector<f64>,
    },
    /// Goal `goal` was reached with MSE `mse`. Nothing to execute: observe again (the
    /// same observation may be passed) to continue with the next goal.
    GoalReached {
        /// Goal index.
        goal: usize,
        /// MSE at that moment.
        mse: f64,
    },
    /// Every goal was reached; further steps keep answering `Done`.
    Done,
    /// The run failed; further steps keep answering the same failure.
    Failed(Failure),
}

/// A commanded increment waiting for the observation that shows its effect.
#[derive(Debug, Clone)]
struct Issued {
    commanded: Vec<f64>,
    clamped: Vec<usize>,
}

/// The segment to an initial waypoint: a straight line, or the dithered reference
/// of [`PlannerConfig::excitation`].
#[derive(Debug, Clone)]
struct Segment {
    target: DVector<f64>,
    remaining: usize,
    dither: Option<Dither>,
}

/// The increments left of a control decision.
#[derive(Debug, Clone)]
struct Decision {
    increment: DVector<f64>,
    remaining: usize,
}

/// `mse` of the observation's visible points to `goal` (the mean over those points).
fn observed_mse(obs: &Observation, goal: &[f64]) -> f64 {
    if obs.hidden() == 0 {
        // The same operations as the estimate's MSE, so the same bits noise-free.
        return point_mse(obs.points.as_slice(), goal);
    }
    let (sum, count) = (0..obs.points.len() / 3)
        .filter(|&i| obs.is_visible(i))
        .fold((0.0, 0usize), |(sum, count), i| {
            let d: f64 = (0..3)
                .map(|k| (obs.points[3 * i + k] - goal[3 * i + k]).powi(2))
                .sum();
            (sum + d, count + 1)
        });
    sum / count.max(1) as f64
}

/// The sans-IO planner: Algorithm 2 of the thesis as a state machine.
///
/// Call [`step`](Self::step) with every new [`Observation`] and execute the
/// [`Command`] it returns; or let [`run`](Self::run) do that loop over a [`Plant`].
/// See the crate documentation for the algorithm and the protocol.
#[derive(Debug)]
pub struct Planner {
    config: PlannerConfig,
    /// The estimator, joined with the prior if the config has one.
    estimator: Model,
    window: SampleWindow,
    m: usize,
    d: usize,
    scales: Vec<f64>,
    phase: Phase,
    /// The tracked goal's progress; reset when a goal starts.
    progress: GoalProgress,
    segment: Option<Segment>,
    decision: Option<Decision>,
    issued: Option<Issued>,
    /// The last observed configuration and the shape estimate at that time.
    last: Option<(DVector<f64>, DVector<f64>)>,
    /// The last observation's points and visibility (for samples from observations).
    last_observed: Option<(DVector<f64>, Vec<bool>)>,
    shape: Option<ShapeEstimate>,
    /// MSE of the last raw observation (visible points) to the current goal.
    observed_mse: Option<f64>,
    current_mse: Option<f64>,
    samples_total: usize,
    since_refit: usize,
    /// Commanded (scaled) travel since the last fit, while tracking.
    travel_since_refit: f64,
    /// The commanded (scaled) norm of each sample in the window, oldest first.
    travel: VecDeque<f64>,
    /// The recovery's probe under way.
    probe: Option<Probe>,
    /// The adaptive window's watch ([`WindowRule::Adaptive`]); `None` with a fixed one.
    watch: Option<PredictionWatch>,
    /// The constrained decision's solver, kept for the next decision of its shape.
    decision_cache: DecisionCache,
    trace: Trace,
}

impl Planner {
    /// A planner for `config` that learns its model with `estimator`.
    ///
    /// The dimensions `(m, d)` come from [`Estimator::dims`]. The estimator is used as
    /// given: if it already holds a model, that model is the fallback should the
    /// initial fit fail.
    ///
    /// # Errors
    /// [`ConfigError`] if a parameter breaks its rule (see [`PlannerConfig`]).
    pub fn new(config: PlannerConfig, estimator: Box<dyn Estimator>) -> Result<Self, ConfigError> {
        let (m, d) = estimator.dims();
        config.validate(m, d)?;
        let window = SampleWindow::new(m, d, config.n_max).map_err(|e| match e {
            JacobianError::InvalidParameter { rule, .. } => ConfigError::InvalidParameter {
                field: "n_max".into(),
                value: config.n_max.to_string(),
                rule,
            },
            source => ConfigError::TooLarge {
                field: "n_max".into(),
                source,
            },
        })?;
        let scales = config
            .dof_scales
            .as_ref()
            .map_or_else(|| vec![1.0; m], |s| s.as_slice().to_vec());
        let phase = if config.initial_paths.is_empty() {
            Phase::Tracking { goal: 0 }
        } else {
            Phase::InitialMotion {
                path: 0,
                waypoint: 0,
            }
        };
        let mut trace = Trace {
            m,
            d,
            n_max: config.n_max,
            t_max: config.t_max,
            eps: config.goals.iter().map(|g| g.eps).collect(),
            excitation: config.excitation.clone(),
            ..Trace::with_retention(config.trace)
        };
        let watch =
            matches!(config.window, WindowRule::Adaptive(_)).then(|| PredictionWatch::new(m, d));
        let estimator = match &config.prior {
            Some(prior) => Model::with_prior(
                estimator,
                prior.clone(),
                scales.clone(),
                config.sample_increment,
            ),
            None => Model::plain(estimator),
        };
        trace.estimator = estimator.name().to_owned();
        Ok(Self {
            config,
            estimator,
            window,
            m,
            d,
            scales,
            phase,
            progress: GoalProgress::default(),
            segment: None,
            decision: None,
            issued: None,
            last: None,
            last_observed: None,
            shape: None,
            observed_mse: None,
            current_mse: None,
            samples_total: 0,
            since_refit: 0,
            travel_since_refit: 0.0,
            travel: VecDeque::new(),
            probe: None,
            watch,
            decision_cache: DecisionCache::default(),
            trace,
        })
    }

    /// A planner with a concrete estimator type (boxed for you).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_estimator<E: Estimator + 'static>(
        config: PlannerConfig,
        estimator: E,
    ) -> Result<Self, ConfigError> {
        Self::new(config, Box::new(estimator))
    }

    /// Where the planner is.
    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// The goal being tracked, if the planner is tracking one.
    pub fn current_goal(&self) -> Option<usize> {
        match self.phase {
            Phase::Tracking { goal } => Some(goal),
            _ => None,
        }
    }

    /// The MSE of the last observation to the current goal (goal 0 during the initial
    /// motions); `None` before the first observation.
    pub fn current_mse(&self) -> Option<f64> {
        self.current_mse
    }

    /// The MSE of the last raw observation (its visible points) to the current goal;
    /// equal to [`current_mse`](Self::current_mse) without a shape filter and hidden
    /// points.
    pub fn observed_mse(&self) -> Option<f64> {
        self.observed_mse
    }

    /// The planner's estimate of the tracking points (flattened like
    /// [`Observation::points`]), from the last observation; `None` before the first.
    pub fn shape_estimate(&self) -> Option<&DVector<f64>> {
        self.shape.as_ref().map(ShapeEstimate::points)
    }

    /// Samples executed so far.
    pub fn samples(&self) -> usize {
        self.samples_total
    }

    /// `(m, d)`: gripper DOF and cable coordinates.
    pub fn dims(&self) -> (usize, usize) {
        (self.m, self.d)
    }

    /// The configuration in use.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The estimator, e.g. to read the learned `G`.
    pub fn estimator(&self) -> &dyn Estimator {
        &self.estimator
    }

    /// The sample window.
    pub fn window(&self) -> &SampleWindow {
        &self.window
    }

    /// Whether the next [`step`](Self::step) may make a control decision that uses
    /// the observation's [`Constraints`](crate::Constraints) (the constrained rule,
    /// and no decision or initial segment with increments left). A plant whose
    /// constraints are costly may supply them only then; when in doubt this says yes.
    pub fn wants_constraints(&self) -> bool {
        if !matches!(self.config.decision, DecisionRule::Constrained(_)) {
            return false;
        }
        match self.phase {
            Phase::Tracking { .. } => self.decision.as_ref().is_none_or(|d| d.remaining == 0),
            Phase::InitialMotion { .. } => self.segment.as_ref().is_none_or(|s| s.remaining == 0),
            Phase::Done | Phase::Failed(_) => false,
        }
    }

    /// The failure, once the planner has failed.
    pub fn failure(&self) -> Option<&Failure> {
        match &self.phase {
            Phase::Failed(failure) => Some(failure),
            _ => None,
        }
    }

    /// The trace so far.
    pub fn trace(&self) -> &Trace {
        &self.trace
    }

    /// The trace, giving up the planner.
    pub fn into_trace(self) -> Trace {
        self.trace
    }

    /// Takes in the current observation and answers what to do next.
    ///
    /// If the previous answer was [`Command::Move`], the difference between this
    /// observation and the previous one is recorded as a sample first. After any
    /// other answer (and for the very first observation) nothing is recorded: the
    /// observation only becomes the anchor of the next sample, so a plant that moves
    /// between a [`Command::GoalReached`] and the next step does not pollute the model. Invalid
    /// observations, forbidden contacts, exhausted budgets, stalls and estimator
    /// failures end the run with [`Command::Failed`].
    pub fn step(&mut self, obs: &Observation) -> Command {
        match &self.phase {
            Phase::Done => return Command::Done,
            Phase::Failed(failure) => return Command::Failed(failure.clone()),
            _ => {}
        }
        if let Err(f) = self.validate(obs) {
            return self.fail(f);
        }
        let (estimate, stats) = self.update_shape(obs);
        let goal = self.mse_goal();
        // Validated: the estimate and every goal have `d` coordinates.
        let current = point_mse(estimate.as_slice(), &self.config.goals[goal].points);
        self.current_mse = Some(current);
        self.observed_mse = Some(observed_mse(obs, &self.config.goals[goal].points));
        if let Some(issued) = self.issued.take()
            && let Err(f) = self.record_sample(obs, &estimate, issued, goal, current, stats)
        {
            return self.fail(f);
        }
        match &mut self.last {
            Some((r, c)) => {
                r.copy_from(&obs.gripper);
                c.copy_from(&estimate);
            }
            None => self.last = Some((obs.gripper.clone(), estimate.clone())),
        }
        if self.config.shape_filter.samples == SampleSource::Observations {
            let seen = (0..self.d / 3).map(|i| obs.is_visible(i)).collect();
            self.last_observed = Some((obs.points.clone(), seen));
        }
        if let Some(f) = self.forbidden_contact(obs, current) {
            return self.fail(f);
        }
        self.advance(obs, &estimate, current)
    }

    /// Drives `plant` until every goal is reached or the run fails, and returns the
    /// outcome with the trace (and the estimator, which holds the last model).
    ///
    /// Each iteration observes the plant, calls [`step`](Self::step) and applies a
    /// [`Command::Move`]. A plant error ends the run with [`Failure::Plant`] carrying
    /// the error's message. The loop always ends: every goal and the whole run have a
    /// sample budget.
    pub fn run<P: Plant>(mut self, plant: &mut P) -> Outcome {
        let result = self.run_loop(plant);
        Outcome {
            result,
            trace: self.trace,
            estimator: Box::new(self.estimator),
        }
    }

    fn run_loop<P: Plant>(&mut self, plant: &mut P) -> Result<(), Failure> {
        loop {
            let obs = match plant.observe() {
                Ok(obs) => obs,
                Err(e) => return Err(self.report_plant_error(PlantOperation::Observe, &e)),
            };
            match self.step(&obs) {
                Command::Move { dr } => {
                    if let Err(e) = plant.apply(dr.as_slice()) {
                        return Err(self.report_plant_error(PlantOperation::Apply, &e));
                    }
                }
                Command::GoalReached { .. } => {}
                Command::Done => return Ok(()),
                Command::Failed(f) => return Err(f),
            }
        }
    }

    /// Ends the run with [`Failure::Plant`] because the plant failed (for callers that
    /// step the planner themselves). Returns the failure; if the planner had already
    /// failed, that earlier failure is kept and returned.
    pub fn report_plant_error(
        &mut self,
        operation: PlantOperation,
        error: &dyn std::error::Error,
    ) -> Failure {
        if let Some(f) = self.failure() {
            return f.clone();
        }
        let mut message = error.to_string();
        let mut source = error.source();
        while let Some(s) = source {
            message.push_str(": ");
            message.push_str(&s.to_string());
            source = s.source();
        }
        let failure = Failure::Plant {
            operation,
            message,
            samples: self.samples_total,
        };
        self.fail(failure.clone());
        failure
    }

    // ----- internals -------------------------------------------------------------

    /// The goal the MSE refers to now: the tracked goal, or goal 0 before tracking.
    fn mse_goal(&self) -> usize {
        match self.phase {
            Phase::Tracking { goal } => goal,
            _ => 0,
        }
    }

    fn stage(&self) -> Stage {
        match self.phase {
            Phase::InitialMotion { path, waypoint } => Stage::InitialMotion { path, waypoint },
            Phase::Tracking { goal } => Stage::Tracking { goal },
            // A sample is recorded before the phase can change to Done or Failed.
            Phase::Done | Phase::Failed(_) => Stage::Tracking {
                goal: self.mse_goal(),
            },
        }
    }

    fn validate(&self, obs: &Observation) -> Result<(), Failure> {
        let n_t = self.d / 3;
        for (field, expected, got) in [
            ("points", self.d, obs.points.len()),
            ("gripper", self.m, obs.gripper.len()),
            ("visible", n_t, obs.visible.as_ref().map_or(n_t, Vec::len)),
        ] {
            if got != expected {
                return Err(Failure::ObservationShape {
                    field: field.into(),
                    expected,
                    got,
                });
            }
        }
        let hidden_point = |index: usize| !obs.is_visible(index / 3);
        let bad_point = obs
            .points
            .iter()
            .enumerate()
            .find(|(i, v)| !v.is_finite() && !hidden_point(*i));
        let bad_gripper = obs.gripper.iter().enumerate().find(|(_, v)| !v.is_finite());
        for (field, bad) in [("points", bad_point), ("gripper", bad_gripper)] {
            if let Some((index, &value)) = bad {
                return Err(Failure::NonFiniteObservation {
                    field: field.into(),
                    index,
                    value,
                });
            }
        }
        if obs.hidden() == n_t {
            return Err(Failure::NothingVisible {
                points: n_t,
                samples: self.samples_total,
            });
        }
        if let Some(c) = &obs.constraints {
            c.validate(self.m, self.d / 3)
                .map_err(|(field, value, rule)| Failure::InvalidConstraints {
                    field,
                    value,
                    rule: rule.into(),
                })?;
        }
        Ok(())
    }

    /// Takes the (validated) observation into the shape estimate and returns the
    /// estimate with what the update saw.
    fn update_shape(&mut self, obs: &Observation) -> (DVector<f64>, UpdateStats) {
        let n_t = self.d / 3;
        let all = vec![true; n_t];
        let visible = obs.visible.as_deref().unwrap_or(&all);
        if let (Some(shape), Some((last_r, _))) = (&mut self.shape, &self.last) {
            let dr = &obs.gripper - last_r;
            let stats = shape.step_unchecked(&dr, &obs.points, visible);
            return (shape.points().clone(), stats);
        }
        let shape = ShapeEstimate::new_unchecked(self.config.shape_filter, &obs.points, visible);
        let estimate = shape.points().clone();
        self.shape = Some(shape);
        let stats = UpdateStats {
            missing: obs.hidden(),
            rejected: 0,
        };
        (estimate, stats)
    }

    fn forbidden_contact(&self, obs: &Observation, current: f64) -> Option<Failure> {
        let contacts = obs.contacts.as_ref()?;
        let goal = self.current_goal();
        let goal_list = goal.map_or(&[][..], |g| &self.config.goals[g].forbidden[..]);
        contacts
            .iter()
            .find(|id| self.config.forbidden.contains(id) || goal_list.contains(id))
            .map(|&obstacle| Failure::ForbiddenContact {
                obstacle,
                goal,
                samples: self.samples_total,
                mse: current,
            })
    }

    fn estimator_failure(&self, stage: EstimatorStage, e: &dyn std::fmt::Display) -> Failure {
        Failure::Estimator {
            estimator: self.estimator.name().to_owned(),
            stage,
            window_len: self.window.len(),
            detail: e.to_string(),
        }
    }

    fn fail(&mut self, failure: Failure) -> Command {
        warn!(sample = self.samples_total, %failure, "planner failed");
        self.trace.push_event(Event::Failed {
            sample: self.samples_total,
            failure: failure.clone(),
        });
        self.phase = Phase::Failed(failure.clone());
        self.segment = None;
        self.decision = None;
        self.probe = None;
        Command::Failed(failure)
    }

    fn scaled_norm(&self, v: &DVector<f64>) -> f64 {
        self.scaled_norm_of(v.as_slice())
    }

    /// [`Self::scaled_norm`] of a slice (a recorded command), without a vector.
    fn scaled_norm_of(&self, v: &[f64]) -> f64 {
        v.iter()
            .zip(&self.scales)
            .map(|(x, s)| (x / s) * (x / s))
            .sum::<f64>()
            .sqrt()
    }

    fn budget_failure(&self, current: f64) -> Option<Failure> {
        let goal = self.mse_goal();
        if self.samples_total >= self.config.max_samples_total {
            return Some(Failure::TotalBudgetExhausted {
                samples: self.samples_total,
                budget: self.config.max_samples_total,
                goal,
                mse: current,
            });
        }
        if let Phase::Tracking { goal } = self.phase
            && self.progress.samples >= self.config.max_samples_per_goal
        {
            return Some(Failure::GoalBudgetExhausted {
                goal,
                samples: self.progress.samples,
                budget: self.config.max_samples_per_goal,
                mse: current,
                eps: self.config.goals[goal].eps,
            });
        }
        None
    }

    /// Issues `increment` as a move, clamped to the limits around the observed `r`.
    /// `clamped` lists DOF already clamped upstream (a projected reference point).
    fn emit(
        &mut self,
        mut increment: DVector<f64>,
        r: &DVector<f64>,
        current: f64,
        mut clamped: Vec<usize>,
    ) -> Command {
        if let Some(f) = self.budget_failure(current) {
            return self.fail(f);
        }
        for (i, limit) in self.config.limits.iter().enumerate() {
            if let Some(l) = limit {
                let lo = (l.min - r[i]).min(0.0);
                let hi = (l.max - r[i]).max(0.0);
                let v = increment[i].clamp(lo, hi);
                if v != increment[i] {
                    clamped.push(i);
                    increment[i] = v;
                }
            }
        }
        clamped.sort_unstable();
        clamped.dedup();
        if !clamped.is_empty() {
            debug!(sample = self.samples_total, dofs = ?clamped, "increment clamped at limits");
        }
        self.issued = Some(Issued {
            commanded: increment.as_slice().to_vec(),
            clamped,
        });
        Command::Move { dr: increment }
    }

    fn advance(&mut self, obs: &Observation, estimate: &DVector<f64>, current: f64) -> Command {
        loop {
            let answer = match self.phase {
                Phase::InitialMotion { path, waypoint } => {
                    self.initial_motion(path, waypoint, &obs.gripper, current)
                }
                Phase::Tracking { goal } => self.track(goal, obs, estimate, current),
                Phase::Done => Some(Command::Done),
                Phase::Failed(ref failure) => Some(Command::Failed(failure.clone())),
            };
            if let Some(command) = answer {
                return command;
            }
        }
    }

    /// Whether `goal` is reached at the MSE `current`: the shape estimate's test MSE
    /// (the MSE itself with a perfect tracker) within the goal's threshold.
    fn passes(&self, goal: usize, current: f64) -> bool {
        let tested = self
            .shape
            .as_ref()
            .map_or(current, |s| s.goal_test_mse(current));
        tested <= self.config.goals[goal].eps
    }

    /// One step of tracking `goal`: the next increment of the queued decision, or the
    /// goal test, the checks and a new decision (`None`: queued, emit it next).
    fn track(
        &mut self,
        goal: usize,
        obs: &Observation,
        estimate: &DVector<f64>,
        current: f64,
    ) -> Option<Command> {
        let r = &obs.gripper;
        if !self.progress.started {
            self.estimator.update_geometry(estimate.as_slice());
            if let Some(f) = self.start_goal(goal, current) {
                return Some(self.fail(f));
            }
        }
        let busy = self.decision.as_ref().is_some_and(|d| d.remaining > 0) || self.probe.is_some();
        if busy && self.config.goal_test == GoalTest::EverySample && self.passes(goal, current) {
            self.decision = None;
            self.probe = None;
            return Some(self.goal_reached(goal, current));
        }
        if let Some(dec) = self.decision.as_mut()
            && dec.remaining > 0
        {
            dec.remaining -= 1;
            let inc = dec.increment.clone();
            return Some(self.emit(inc, r, current, Vec::new()));
        }
        if self.probe.is_some()
            && let Some(command) = self.continue_probe(goal, r, current)
        {
            return Some(command);
        }
        self.decision = None;
        if self.passes(goal, current) {
            return Some(self.goal_reached(goal, current));
        }
        if let Some(f) = self.stall_failure(goal, current) {
            return Some(self.fail(f));
        }
        if let Some(f) = self.budget_failure(current) {
            return Some(self.fail(f));
        }
        self.adapt_window(goal, current);
        if self.check_progress(goal, obs, current) {
            return None;
        }
        if let Err(f) = self.decide(goal, obs, estimate, current) {
            return Some(self.fail(f));
        }
        None
    }
}
