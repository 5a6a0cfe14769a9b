//! Planner parameters, goals and their validation.

use dlo_jacobian::DofScales;
use serde::{Deserialize, Serialize};

use crate::decision::DecisionRule;
use crate::prior::Prior;
use crate::recovery::Recovery;
use crate::shape::ShapeFilterConfig;
use crate::trace::TraceRetention;
use crate::window::{TravelWindow, WindowRule};

/// Identifier of an obstacle, as the caller numbers them.
///
/// The planner attaches no meaning to it: it only compares the ids an
/// [`Observation`](crate::Observation) reports as touched against the forbidden
/// lists of [`PlannerConfig::forbidden`] and [`Goal::forbidden`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ObstacleId(pub usize);

impl std::fmt::Display for ObstacleId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// One desired cable configuration `c_D,i` of Algorithm 2 with its threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// The desired tracking points, flattened `[x0, y0, z0, x1, ...]` (length `d = 3 N_t`).
    pub points: Vec<f64>,
    /// `eps_i`: the goal counts as reached once `mse(c_C, c_D,i) <= eps` (eq. 2.13,
    /// squared length units, e.g. mm^2) at the end of a control decision.
    pub eps: f64,
    /// Obstacles the cable must not touch while this goal is tracked, in addition to
    /// the global [`PlannerConfig::forbidden`] list.
    #[serde(default)]
    pub forbidden: Vec<ObstacleId>,
}

impl Goal {
    /// A goal with threshold `eps` and no goal-specific forbidden obstacles.
    pub fn new(points: impl Into<Vec<f64>>, eps: f64) -> Self {
        Self {
            points: points.into(),
            eps,
            forbidden: Vec::new(),
        }
    }

    /// The same goal with `forbidden` as its forbidden obstacles.
    #[must_use]
    pub fn with_forbidden(mut self, forbidden: impl Into<Vec<ObstacleId>>) -> Self {
        self.forbidden = forbidden.into();
        self
    }
}

/// Inclusive bounds on one DOF of the *absolute* gripper configuration `r`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DofLimit {
    /// Lowest allowed value.
    pub min: f64,
    /// Highest allowed value.
    pub max: f64,
}

impl DofLimit {
    /// The interval `[min, max]`.
    pub fn new(min: f64, max: f64) -> Self {
        Self { min, max }
    }
}

/// The stall (or oscillation) test: no MSE progress over a window of samples.
///
/// While a goal is tracked, the planner keeps a *reference MSE*, initially the MSE
/// when the goal starts. A sample whose MSE is below
/// `reference * (1 - min_relative_improvement)` counts as progress and becomes the
/// new reference. When `window` samples of the goal have passed without progress,
/// the planner fails with [`Failure::Stalled`](crate::Failure::Stalled) (tested at
/// decision boundaries, after the goal-reached test). This catches both a plateau
/// and an oscillation around a point above the threshold (e.g. the chatter that a
/// forced minimum step causes near the goal).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StallConfig {
    /// Samples without progress that make a stall. Default 2000 (twenty full
    /// decisions of `u = 5` at the default `sample_increment = 0.05`).
    pub window: usize,
    /// Relative MSE decrease that counts as progress, in `[0, 1)`. Default 0.01.
    pub min_relative_improvement: f64,
}

impl Default for StallConfig {
    fn default() -> Self {
        Self {
            window: 2000,
            min_relative_improvement: 0.01,
        }
    }
}

/// Default half-cycle counts of [`Excitation`], assigned to the DOF in order (and
/// cycled beyond the 14th DOF): distinct odd primes, so that the offsets of
/// different DOF are orthogonal sinusoids.
pub const DEFAULT_HALF_CYCLES: [u32; 14] = [3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47];

/// A deterministic dither added to the initial motions ([`PlannerConfig::excitation`]),
/// for *persistent excitation*: every DOF moves independently while the initial
/// samples are recorded, so that the initial fit sees a full-rank `dR` even when the
/// initial motion is one straight line.
///
/// On each dithered segment of an initial path, from the observed start `A` to the
/// waypoint `B`, the planner tracks the reference
///
/// `p(s) = A + s (B - A) + o(s)`,  `o_j(s) = a_j sin(pi n_j s)`,  `s in [0, 1]`,
///
/// with `a_j` = [`amplitude`](Self::amplitude)`[j]` and `n_j` the number of half
/// cycles of DOF `j`. The offset vanishes at both ends, so the waypoint is still
/// reached (exactly, for a plant that executes the commands faithfully). See
/// [`PlannerConfig::excitation`] for how the increments are chosen.
///
/// # Example: one straight initial segment, a forward least-squares model
///
/// ```
/// use dlo_jacobian::{ForwardLeastSquares, ForwardLsConfig};
/// use dlo_planner::{Excitation, Goal, Observation, Planner, PlannerConfig, Plant, StepSizes};
///
/// /// Two tracking points that move linearly with a 2-DOF gripper.
/// struct Toy([f64; 2]);
/// fn points(r: [f64; 2]) -> [f64; 6] {
///     [r[0], r[1], 0.0, 0.5 * r[0], 0.5 * r[1] + 0.1 * r[0], 0.0]
/// }
/// impl Plant for Toy {
///     type Error = std::convert::Infallible;
///     fn observe(&mut self) -> Result<Observation, Self::Error> {
///         Ok(Observation::from_slices(&points(self.0), &self.0))
///     }
///     fn apply(&mut self, dr: &[f64]) -> Result<(), Self::Error> {
///         self.0[0] += dr[0];
///         self.0[1] += dr[1];
///         Ok(())
///     }
/// }
///
/// let run = |excitation| {
///     let goal = Goal::new(points([20.0, 10.0]), 0.01);
///     // One straight segment along x only: y is never excited by it.
///     let steps = StepSizes { step_bound: 5.0, sample_increment: 0.1 };
///     let mut config = PlannerConfig::new(vec![goal], vec![vec![vec![5.0, 0.0]]], steps);
///     config.excitation = excitation;
///     let estimator = ForwardLeastSquares::new(2, 6, ForwardLsConfig::default()).unwrap();
///     Planner::with_estimator(config, estimator).unwrap().run(&mut Toy([0.0, 0.0]))
/// };
/// // Without excitation the initial fit is refused: rank 1 < 2.
/// assert!(run(None).result.is_err());
/// // A dither of 0.5 in each DOF makes it full rank, and the goal is reached.
/// let outcome = run(Some(Excitation::new([0.5, 0.5])));
/// assert!(outcome.is_done());
/// let (_, _, initial_fit) = outcome.trace.refits().next().unwrap();
/// assert_eq!(initial_fit.rank, 2);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Excitation {
    /// Per-DOF amplitude `a_j`, in the absolute units of `r` (e.g. mm, rad); length
    /// `m`. Each finite and `>= 0`, at least one `> 0`; a DOF with amplitude 0 is
    /// not dithered.
    pub amplitude: Vec<f64>,
    /// Per-DOF number of half cycles `n_j` over a segment (each `>= 1`, length `m`);
    /// `None` takes [`DEFAULT_HALF_CYCLES`] in DOF order. Either way a count is
    /// lowered, per segment, to at most `max(1, N / 10)` for a segment of `N`
    /// increments (no more than one half cycle per ten samples); the counts used are
    /// in the trace ([`Event::ExcitedSegment`](crate::Event::ExcitedSegment)).
    #[serde(default)]
    pub half_cycles: Option<Vec<u32>>,
}

impl Excitation {
    /// An excitation with per-DOF `amplitude` and the default half-cycle counts.
    pub fn new(amplitude: impl Into<Vec<f64>>) -> Self {
        Self {
            amplitude: amplitude.into(),
            half_cycles: None,
        }
    }

    /// The same excitation with explicit per-DOF half-cycle counts.
    #[must_use]
    pub fn with_half_cycles(mut self, half_cycles: impl Into<Vec<u32>>) -> Self {
        self.half_cycles = Some(half_cycles.into());
        self
    }

    /// The half-cycle counts asked for, before the per-segment cap: the given ones,
    /// or [`DEFAULT_HALF_CYCLES`] cycled over the DOF.
    pub fn requested_half_cycles(&self) -> Vec<u32> {
        match &self.half_cycles {
            Some(n) => n.clone(),
            None => (0..self.amplitude.len())
                .map(|j| DEFAULT_HALF_CYCLES[j % DEFAULT_HALF_CYCLES.len()])
                .collect(),
        }
    }

    fn validate(&self, m: usize) -> Result<(), ConfigError> {
        if self.amplitude.len() != m {
            return Err(ConfigError::DimensionMismatch {
                field: "excitation.amplitude".into(),
                expected: m,
                got: self.amplitude.len(),
            });
        }
        for (j, &a) in self.amplitude.iter().enumerate() {
            if !(a.is_finite() && a >= 0.0) {
                return Err(invalid(
                    &format!("excitation.amplitude[{j}]"),
                    a,
                    "must be finite and >= 0",
                ));
            }
        }
        if self.amplitude.iter().all(|&a| a == 0.0) {
            return Err(invalid(
                "excitation.amplitude",
                format!("{:?}", self.amplitude),
                "at least one amplitude must be > 0",
            ));
        }
        if let Some(n) = &self.half_cycles {
            if n.len() != m {
                return Err(ConfigError::DimensionMismatch {
                    field: "excitation.half_cycles".into(),
                    expected: m,
                    got: n.len(),
                });
            }
            if let Some((j, v)) = n.iter().enumerate().find(|(_, v)| **v == 0) {
                return Err(invalid(
                    &format!("excitation.half_cycles[{j}]"),
                    v,
                    "must be at least 1",
                ));
            }
        }
        Ok(())
    }
}

/// Everything the planner needs besides the estimator and the observations.
///
/// Build one with [`PlannerConfig::new`] and adjust the public fields; the planner
/// validates the whole configuration when it is created
/// ([`Planner::new`](crate::Planner::new)). All lengths of the gripper
/// configuration are `m` and of the cable `d = 3 N_t`, taken from the estimator's
/// [`dims`](dlo_jacobian::Estimator::dims).
///
/// **Norms.** The step bound, the minimum step and the sample increment are norms of
/// a gripper increment `dr`. Without [`dof_scales`](Self::dof_scales) they are the
/// plain Euclidean norm of `dr` (millimetres and radians mixed, as in the thesis);
/// with scales `s` they are the Euclidean norm of `dr_i / s_i`, so use the same
/// scales as the estimator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerConfig {
    /// The desired configurations `C_D` in order (eq. 2.14); at least one.
    pub goals: Vec<Goal>,
    /// The initial motions `r_initial`: paths of waypoints (each length `m`, absolute
    /// gripper configurations), driven in order along straight lines from wherever
    /// the grippers are. May be empty only if the estimator already holds a model
    /// or a [`prior`](Self::prior) is given.
    pub initial_paths: Vec<Vec<Vec<f64>>>,
    /// `n_max`: samples kept in the window at most; older ones are dropped first.
    /// Default 10 000: with the default [`travel`](Self::travel) window only a cap
    /// on memory, since 50 step bounds of travel are 5 000 samples of `u / 100`. The
    /// thesis's windows are 2000 (its Task A), 3000 (B) and 5000 (C) with
    /// `travel: None`.
    pub n_max: usize,
    /// `t_max`: the model is refitted every `t_max` samples while tracking goals,
    /// counted from the initial fit and across goal changes (Algorithm 2 resets its
    /// counter only at a fit), or earlier by the [`travel`](Self::travel) rule.
    /// Default 10 000: with the default travel rule only a cap. The thesis's is 1000.
    pub t_max: usize,
    /// The window and the refit period in gripper travel ([`TravelWindow`]), with
    /// `n_max` and `t_max` as caps: the same window on any plant, whatever its sample
    /// increment. Default `Some(TravelWindow::default())`: 50 step bounds of travel,
    /// a refit every 10. `None`: the thesis's windows in samples alone.
    #[serde(default = "travel_default")]
    pub travel: Option<TravelWindow>,
    /// A proposal whose (scaled) norm is at most this fraction of the step bound is a
    /// zero step: it starts a [`recovery`](Self::recovery), or, without one or once
    /// its budget is spent, ends the run with
    /// [`Failure::ZeroStep`](crate::Failure::ZeroStep). Near a goal the fraction is
    /// of the model's longest step for the remaining error instead, when that is
    /// shorter than the step bound (`‖S⁻¹ G‖_F ‖c_D - c_C‖`, `S` the DOF scales): a
    /// short step is then the right one, and only a proposal that sees almost none of
    /// the error is a zero step. While the MSE is within twice the goal's threshold
    /// (the goal test held back by the shape estimate's uncertainty, the rest of the
    /// error at a tracker's noise floor) only a vanishing proposal is one
    /// ([`Self::THESIS_ZERO_STEP`]); within the threshold itself no recovery starts.
    /// In `[0, 1)`; default 0.005: with 0.01, proposals of 0.045 mm on the way to Task
    /// C's third goal under a tracker's noise and outliers started probes that cost 2
    /// of 10 seeds. The thesis's algorithm
    /// stops only at an exact stationary point ([`Self::THESIS_ZERO_STEP`]).
    #[serde(default = "zero_step_default")]
    pub zero_step: f64,
    /// The recovery from false fixed points ([`Recovery`]): a probe of every DOF and
    /// a local fit when the steps collapse or the MSE stops falling before the goal.
    /// Default `Some(Recovery::default())`; `None` is the thesis's algorithm.
    #[serde(default = "recovery_default")]
    pub recovery: Option<Recovery>,
    /// The largest observed gripper increment accepted after a move, in sample
    /// increments (scaled norms): an observation farther than `jump_limit *
    /// sample_increment` plus the commanded increment from the last one ends the run
    /// with [`Failure::GripperJump`](crate::Failure::GripperJump) instead of becoming a
    /// sample (a plant that did not execute the command, or reports a wrong pose).
    /// Finite and > 0; default 10.
    #[serde(default = "jump_limit_default")]
    pub jump_limit: f64,
    /// `u` of eq. 2.12: a control decision `dr = G (c_D - c_C)` with a norm above `u`
    /// is scaled down to norm `u`. In the gripper configuration's units, so there is
    /// no default: [`new`](Self::new) takes it ([`StepSizes`]).
    pub step_bound: f64,
    /// Optional minimum decision norm: a smaller nonzero decision is scaled *up* to
    /// it. Off (`None`) by default. The reference forces 2, which makes the grippers
    /// chatter around a goal they cannot settle on.
    pub min_step: Option<f64>,
    /// Largest norm of one executed increment, i.e. of one *sample*. A decision of
    /// norm `n` is executed as `ceil(n / sample_increment)` equal increments. In the
    /// gripper configuration's units, so there is no default: [`new`](Self::new)
    /// takes it ([`StepSizes`]).
    pub sample_increment: f64,
    /// Per-DOF scales for every norm above (see the type's doc); `None` is unit scales.
    pub dof_scales: Option<DofScales>,
    /// Per-DOF bounds on the absolute gripper configuration; empty for none, else
    /// one entry per DOF (`None` leaves that DOF free). The reference keeps z within
    /// `[15, 45]`. A commanded increment is clamped so that `r + dr` stays inside
    /// (a DOF already outside is never moved further out); the trace records which
    /// DOF were clamped. Initial waypoints must lie inside the bounds.
    pub limits: Vec<Option<DofLimit>>,
    /// Obstacles the cable must never touch (all phases).
    pub forbidden: Vec<ObstacleId>,
    /// At most this many samples are commanded while tracking one goal. Default 50 000.
    pub max_samples_per_goal: usize,
    /// At most this many samples are commanded in total, initial motions included.
    /// Default 500 000.
    pub max_samples_total: usize,
    /// The stall test; `None` turns it off (the budgets still end every run).
    pub stall: Option<StallConfig>,
    /// Optional dither of the initial motions for persistent excitation ([`Excitation`]);
    /// `None` (the default) drives them along straight lines.
    ///
    /// A straight initial path makes every initial increment parallel, so the
    /// initial window has rank 1 and a forward least-squares fit is refused (an
    /// inverse one only commands motion along that line). With an excitation, each
    /// segment of an initial path whose straight length is at least one
    /// `sample_increment` (scaled) follows the dithered reference `p(s)` of
    /// [`Excitation`]; shorter segments (a repeated waypoint, a small correction) are
    /// driven straight as without it.
    ///
    /// *Increments.* A dithered segment is driven in `N` increments at
    /// `s_k = k / N`. `N` starts at the straight count `ceil(|B - A| /
    /// sample_increment)` and grows (by the ratio of the largest increment to
    /// `sample_increment`) until every increment `p(s_{k+1}) - p(s_k)` of the split,
    /// all checked, has a (scaled) norm of at most `sample_increment`; it never
    /// exceeds the analytic bound `ceil((|B - A| + pi |a * n|) / sample_increment)`
    /// (norms scaled, `a * n` per DOF), which guarantees that, nor
    /// `max_samples_total + 1`. The half-cycle counts are then capped at
    /// `max(1, N / 10)` and `N` recomputed until both agree (with small amplitudes,
    /// below about `10 / pi`, i.e. three, `sample_increment`s, the cap binds and
    /// several DOF may share a count; a `warn` event says so). The dither lengthens
    /// the path, so a segment
    /// takes more samples than the straight line: close to the bound, as the
    /// sinusoids all start at full speed.
    ///
    /// *Closed loop.* Each increment aims at the next reference point,
    /// `dr = p(s_{k+1}) - r` from the observed `r`, and is scaled down to
    /// `sample_increment` if longer, so the norm bound holds for any plant, and a
    /// plant that executes only part of each command still follows the path (with
    /// a lag) and ends near the waypoint. The last reference point is the waypoint
    /// itself.
    ///
    /// *Limits.* Each reference point is projected onto [`limits`](Self::limits)
    /// before the increment is formed, so a dither that would leave the box slides
    /// along the bound instead; the samples record the DOF projected as clamped (and
    /// the usual clamp of the increment still applies).
    ///
    /// The planner records the excitation in [`Trace::excitation`](crate::Trace::excitation)
    /// and one [`Event::ExcitedSegment`](crate::Event::ExcitedSegment) per dithered
    /// segment. Everything is deterministic (no random numbers).
    #[serde(default)]
    pub excitation: Option<Excitation>,
    /// When the model proposes a zero step (the remaining error lies where, according to
    /// the model, the grippers have no effect) and samples have come in since it was
    /// fitted, fit it again at once and decide with the new model; only if that one
    /// proposes nothing either does the run fail with
    /// [`Failure::ZeroStep`](crate::Failure::ZeroStep). Algorithm 2 has no such exit: it
    /// would command zero motions until its next periodic refit, which this does without
    /// the wait. `false` fails at the first zero step. Default `true`.
    #[serde(default = "refit_on_zero_step_default")]
    pub refit_on_zero_step: bool,
    /// The shape estimate from noisy, partial observations ([`ShapeFilterConfig`]).
    /// The default is a perfect tracker: visible points are used as observed, so a
    /// noise-free run is the thesis's algorithm bit for bit. Set
    /// [`ShapeFilterConfig::measurement_std`] to the tracker's error to filter.
    #[serde(default)]
    pub shape_filter: ShapeFilterConfig,
    /// How a control decision is bounded: the thesis's law
    /// ([`DecisionRule::Unconstrained`], the default) or the constrained decision that
    /// also keeps the obstacle constraints an [`Observation`](crate::Observation)
    /// carries ([`DecisionRule::Constrained`]).
    #[serde(default)]
    pub decision: DecisionRule,
    /// How long the sample window is: the newest [`n_max`](Self::n_max) samples
    /// ([`WindowRule::Fixed`], the default, the thesis's), or cut when the model stops
    /// predicting and grown back up to `n_max` ([`WindowRule::Adaptive`]).
    #[serde(default)]
    pub window: WindowRule,
    /// A model from the cable's geometry that needs no samples ([`Prior`]): the
    /// model before the first fit, the target the fits are pulled towards, or the
    /// only model. `None` (the default): the estimator's fits alone. With a prior,
    /// [`initial_paths`](Self::initial_paths) may be empty.
    #[serde(default)]
    pub prior: Option<Prior>,
    /// What the planner's [`Trace`](crate::Trace) keeps: every record (default), the
    /// most recent ones, or none ([`TraceRetention`]). Bound it on a long run.
    #[serde(default)]
    pub trace: TraceRetention,
    /// When the goal is tested: before each control decision ([`GoalTest::Decisions`],
    /// the default, Algorithm 2's) or after every sample as well
    /// ([`GoalTest::EverySample`]).
    #[serde(default)]
    pub goal_test: GoalTest,
}

fn refit_on_zero_step_default() -> bool {
    true
}

fn travel_default() -> Option<TravelWindow> {
    Some(TravelWindow::default())
}

fn zero_step_default() -> f64 {
    PlannerConfig::DEFAULT_ZERO_STEP
}

fn recovery_default() -> Option<Recovery> {
    Some(Recovery::default())
}

fn jump_limit_default() -> f64 {
    10.0
}

/// When the planner tests whether the tracked goal is reached
/// ([`PlannerConfig::goal_test`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum GoalTest {
    /// Before each control decision, as Algorithm 2: a decision is executed to its
    /// end even if the cable passes through the goal on the way.
    #[default]
    Decisions,
    /// Before each decision and after every sample of one: the goal is reached at the
    /// first sample whose MSE is within the threshold, and the rest of the decision is
    /// dropped (a robot stops where the shape is right instead of overshooting it).
    EverySample,
}

/// The most interior-point iterations a constrained decision may be given
/// ([`ConstrainedDecision::max_iterations`](crate::ConstrainedDecision::max_iterations)):
/// a solve stays within a few milliseconds.
const MAX_DECISION_ITERATIONS: u32 = 1000;

/// The two lengths every configuration needs, in the gripper configuration's units
/// (see [`PlannerConfig`]'s norms): the library has no default for them, since a
/// default would fix the unit.
///
/// The thesis's tasks, in millimetres, use a step bound of 5 and a sample increment
/// of 0.05 (its simulator records a sample per 0.01 s tick and drives a 5 mm decision
/// in about 112 ticks); the scenario layer supplies those values.
///
/// ```
/// use dlo_planner::{Goal, PlannerConfig, StepSizes};
///
/// // A cable tracked in metres: 5 mm decisions in 0.05 mm samples.
/// let steps = StepSizes { step_bound: 0.005, sample_increment: 0.000_05 };
/// let config = PlannerConfig::new(vec![Goal::new(vec![0.0; 3], 1e-6)], Vec::new(), steps);
/// assert_eq!(config.step_bound, 0.005);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepSizes {
    /// `u` of eq. 2.12, [`PlannerConfig::step_bound`] (> 0).
    pub step_bound: f64,
    /// The largest sample, [`PlannerConfig::sample_increment`] (> 0).
    pub sample_increment: f64,
}

impl PlannerConfig {
    /// [`max_samples_per_goal`](Self::max_samples_per_goal)'s default.
    pub const DEFAULT_MAX_SAMPLES_PER_GOAL: usize = 50_000;
    /// [`max_samples_total`](Self::max_samples_total)'s default.
    pub const DEFAULT_MAX_SAMPLES_TOTAL: usize = 500_000;
    /// [`n_max`](Self::n_max)'s default.
    pub const DEFAULT_N_MAX: usize = 10_000;
    /// [`t_max`](Self::t_max)'s default.
    pub const DEFAULT_T_MAX: usize = 10_000;
    /// [`zero_step`](Self::zero_step)'s default.
    pub const DEFAULT_ZERO_STEP: f64 = 0.005;
    /// [`zero_step`](Self::zero_step) in [`thesis_rules`](Self::thesis_rules): only a
    /// proposal that vanishes to rounding is a zero step.
    pub const THESIS_ZERO_STEP: f64 = 1e-12;

    /// The same configuration with the thesis's rules for the window and for a
    /// vanishing step, as Algorithm 2 is written: windows in samples alone
    /// ([`travel`](Self::travel) `None`), no [`recovery`](Self::recovery), and a zero
    /// step only where the proposal vanishes to rounding
    /// ([`THESIS_ZERO_STEP`](Self::THESIS_ZERO_STEP)). For reproducing the thesis's
    /// studies of `n_max` and `t_max`, which count samples.
    ///
    /// ```
    /// use dlo_planner::{Goal, PlannerConfig, StepSizes};
    ///
    /// let steps = StepSizes { step_bound: 5.0, sample_increment: 0.05 };
    /// let config = PlannerConfig::new(vec![Goal::new(vec![0.0; 3], 1.0)], Vec::new(), steps);
    /// assert!(config.travel.is_some() && config.recovery.is_some());
    /// let thesis = config.thesis_rules();
    /// assert!(thesis.travel.is_none() && thesis.recovery.is_none());
    /// ```
    #[must_use]
    pub fn thesis_rules(mut self) -> Self {
        self.travel = None;
        self.recovery = None;
        self.zero_step = Self::THESIS_ZERO_STEP;
        self
    }

    /// A configuration with `goals`, `initial_paths`, the step sizes `steps` and every
    /// other parameter at its default (documented on each field; none of them is a
    /// length).
    pub fn new(goals: Vec<Goal>, initial_paths: Vec<Vec<Vec<f64>>>, steps: StepSizes) -> Self {
        Self {
            goals,
            initial_paths,
            n_max: Self::DEFAULT_N_MAX,
            t_max: Self::DEFAULT_T_MAX,
            travel: travel_default(),
            zero_step: zero_step_default(),
            recovery: recovery_default(),
            jump_limit: jump_limit_default(),
            step_bound: steps.step_bound,
            min_step: None,
            sample_increment: steps.sample_increment,
            dof_scales: None,
            limits: Vec::new(),
            forbidden: Vec::new(),
            max_samples_per_goal: Self::DEFAULT_MAX_SAMPLES_PER_GOAL,
            max_samples_total: Self::DEFAULT_MAX_SAMPLES_TOTAL,
            stall: Some(StallConfig::default()),
            excitation: None,
            refit_on_zero_step: refit_on_zero_step_default(),
            shape_filter: ShapeFilterConfig::default(),
            decision: DecisionRule::Unconstrained,
            window: WindowRule::Fixed,
            prior: None,
            trace: TraceRetention::Full,
            goal_test: GoalTest::Decisions,
        }
    }

    /// Checks every rule for an estimator of dimensions `(m, d)`, in the order of the
    /// fields' documentation: the first broken rule is the error.
    pub(crate) fn validate(&self, m: usize, d: usize) -> Result<(), ConfigError> {
        self.validate_goals(m, d)?;
        self.validate_sizes()?;
        self.validate_dofs(m)?;
        self.validate_rules(m, d)
    }

    /// The dimensions and the goals.
    fn validate_goals(&self, m: usize, d: usize) -> Result<(), ConfigError> {
        if m == 0 {
            return Err(invalid("m", m, "the estimator must have at least one DOF"));
        }
        if d == 0 || !d.is_multiple_of(3) {
            return Err(invalid(
                "d",
                d,
                "the estimator's cable dimension must be a positive multiple of 3",
            ));
        }
        if self.goals.is_empty() {
            return Err(invalid("goals", "[]", "at least one goal is required"));
        }
        for (i, goal) in self.goals.iter().enumerate() {
            check_vec(&format!("goals[{i}].points"), &goal.points, d)?;
            if !(goal.eps.is_finite() && goal.eps >= 0.0) {
                return Err(invalid(
                    &format!("goals[{i}].eps"),
                    goal.eps,
                    "must be finite and >= 0",
                ));
            }
        }
        Ok(())
    }

    /// The sample counts and the step sizes.
    fn validate_sizes(&self) -> Result<(), ConfigError> {
        for (field, value) in [
            ("n_max", self.n_max),
            ("t_max", self.t_max),
            ("max_samples_per_goal", self.max_samples_per_goal),
            ("max_samples_total", self.max_samples_total),
        ] {
            if value == 0 {
                return Err(invalid(field, value, "must be at least 1"));
            }
        }
        positive("step_bound", self.step_bound)?;
        positive("sample_increment", self.sample_increment)?;
        if let Some(min_step) = self.min_step {
            positive("min_step", min_step)?;
            if min_step > self.step_bound {
                return Err(invalid("min_step", min_step, "must not exceed step_bound"));
            }
        }
        Ok(())
    }

    /// What has one entry per DOF: the scales, the limits and the initial waypoints.
    fn validate_dofs(&self, m: usize) -> Result<(), ConfigError> {
        if let Some(scales) = &self.dof_scales
            && scales.len() != m
        {
            return Err(ConfigError::DimensionMismatch {
                field: "dof_scales".into(),
                expected: m,
                got: scales.len(),
            });
        }
        if !self.limits.is_empty() && self.limits.len() != m {
            return Err(ConfigError::DimensionMismatch {
                field: "limits".into(),
                expected: m,
                got: self.limits.len(),
            });
        }
        for (i, limit) in self.limits.iter().enumerate() {
            if let Some(l) = limit
                && !(l.min.is_finite() && l.max.is_finite() && l.min <= l.max)
            {
                return Err(invalid(
                    &format!("limits[{i}]"),
                    format!("[{}, {}]", l.min, l.max),
                    "bounds must be finite with min <= max",
                ));
            }
        }
        for (p, path) in self.initial_paths.iter().enumerate() {
            if path.is_empty() {
                return Err(invalid(
                    &format!("initial_paths[{p}]"),
                    "[]",
                    "a path needs at least one waypoint",
                ));
            }
            for (w, waypoint) in path.iter().enumerate() {
                let field = format!("initial_paths[{p}][{w}]");
                check_vec(&field, waypoint, m)?;
                for (i, limit) in self.limits.iter().enumerate() {
                    if let Some(l) = limit
                        && !(l.min..=l.max).contains(&waypoint[i])
                    {
                        return Err(invalid(
                            &format!("{field}[{i}]"),
                            waypoint[i],
                            "waypoints must lie within limits",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The optional parts: excitation, shape filter, decision, window, prior, trace
    /// and stall test.
    fn validate_rules(&self, m: usize, d: usize) -> Result<(), ConfigError> {
        if let Some(excitation) = &self.excitation {
            excitation.validate(m)?;
        }
        self.shape_filter.validate()?;
        if let DecisionRule::Constrained(c) = &self.decision
            && !(1..=MAX_DECISION_ITERATIONS).contains(&c.max_iterations)
        {
            return Err(invalid(
                "decision.max_iterations",
                c.max_iterations,
                "must be in 1..=1000 (a decision's solve is bounded)",
            ));
        }
        if let WindowRule::Adaptive(w) = &self.window
            && let Some((field, value, rule)) = w.check()
        {
            return Err(invalid(field, value, rule));
        }
        if let Some((field, value, rule)) = self.travel.as_ref().and_then(TravelWindow::check) {
            return Err(invalid(field, value, rule));
        }
        positive("jump_limit", self.jump_limit)?;
        if !(self.zero_step.is_finite() && (0.0..1.0).contains(&self.zero_step)) {
            return Err(invalid(
                "zero_step",
                self.zero_step,
                "must lie in [0, 1) (of the step bound)",
            ));
        }
        if let Some((field, value, rule)) = self.recovery.as_ref().and_then(Recovery::check) {
            return Err(invalid(field, value, rule));
        }
        if let Some(prior) = &self.prior {
            prior.validate(m, d)?;
        }
        if let Some((field, value, rule)) = self.trace.check() {
            return Err(invalid(field, value, rule));
        }
        if let Some(stall) = &self.stall {
            if stall.window == 0 {
                return Err(invalid("stall.window", 0, "must be at least 1"));
            }
            let r = stall.min_relative_improvement;
            if !(r.is_finite() && (0.0..1.0).contains(&r)) {
                return Err(invalid(
                    "stall.min_relative_improvement",
                    r,
                    "must lie in [0, 1)",
                ));
            }
        }
        Ok(())
    }
}

/// A configuration that the planner refuses, found when it is created.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A parameter broke its rule.
    #[error("invalid parameter `{field}` = {value}: {rule}")]
    InvalidParameter {
        /// The parameter, e.g. `goals[2].eps`.
        field: String,
        /// The value given, formatted.
        value: String,
        /// The rule it broke.
        rule: &'static str,
    },
    /// A size the sample window refuses: its storage would not fit in memory.
    #[error("invalid parameter `{field}`: {source}")]
    TooLarge {
        /// The parameter, e.g. `n_max`.
        field: String,
        /// The window's reason, with the cost and the limit.
        #[source]
        source: dlo_jacobian::JacobianError,
    },
    /// A vector had the wrong length for the estimator's dimensions.
    #[error("dimension mismatch for `{field}`: expected {expected}, got {got}")]
    DimensionMismatch {
        /// The parameter.
        field: String,
        /// Length required by the estimator's `(m, d)`.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

fn invalid(field: &str, value: impl std::fmt::Display, rule: &'static str) -> ConfigError {
    ConfigError::InvalidParameter {
        field: field.to_owned(),
        value: value.to_string(),
        rule,
    }
}

fn positive(field: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, value, "must be finite and > 0"))
    }
}

fn check_vec(field: &str, values: &[f64], expected: usize) -> Result<(), ConfigError> {
    if values.len() != expected {
        return Err(ConfigError::DimensionMismatch {
            field: field.to_owned(),
            expected,
            got: values.len(),
        });
    }
    if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(invalid(&format!("{field}[{i}]"), v, "must be finite"));
    }
    Ok(())
}
