//! Model-free cable shaping: a sans-IO planner for Algorithms 1 and 2 of the thesis.
//!
//! This crate does one job: given observations of a cable (tracking points) and of
//! the grippers holding it, it decides how to move the grippers so that the cable
//! passes through a sequence of desired configurations. It learns the local
//! deformation model online with any [`dlo_jacobian::Estimator`] and knows nothing
//! of where observations come from: it drives a simulator and a real robot alike.
//!
//! # The algorithm (Algorithm 2; Algorithm 1 is the case of one goal)
//!
//! 1. Execute the initial motions `r_initial` ([`PlannerConfig::initial_paths`]:
//!    paths of absolute gripper waypoints, driven along straight lines) while
//!    recording samples.
//! 2. Fit the model `G` (eq. 2.10) on the window.
//! 3. For each goal `c_D,i` in order, while `mse(c_C, c_D,i) > eps_i` (eq. 2.13,
//!    [`mse`]): command `dr = G (c_D,i - c_C)` (eq. 2.11), scaled down to norm `u`
//!    if longer ([`PlannerConfig::step_bound`], eq. 2.12) and optionally up to a
//!    minimum ([`PlannerConfig::min_step`], off by default); execute it and record
//!    the samples; re-fit every `t_max` samples ([`PlannerConfig::t_max`]); keep at
//!    most `n_max` samples ([`PlannerConfig::n_max`], oldest dropped first).
//!
//! Thresholds are in eq. 2.13 units (mean squared point distance, e.g. mm^2); the
//! reference Python code's scikit-learn MSE is a third of that (see [`mse`]).
//!
//! Norms of `dr` are Euclidean, in scaled DOF units `dr_i / s_i` if
//! [`PlannerConfig::dof_scales`] is set (use the estimator's scales). The goal test
//! is made at the end of each control decision, as in the algorithm and the
//! reference code. Per-DOF limits on the absolute configuration
//! ([`PlannerConfig::limits`]) clamp every increment so `r + dr` stays inside; the
//! trace lists the clamped DOF of each sample.
//!
//! # Persistent excitation of the initial motions
//!
//! A single straight initial path makes every initial increment parallel: the
//! initial window's `dR` has rank 1, a forward least-squares fit is refused
//! (`RankDeficient`) and an inverse one commands motion along that line only. The
//! optional [`PlannerConfig::excitation`] ([`Excitation`], off by default) adds a
//! deterministic dither `o_j(s) = a_j sin(pi n_j s)` per DOF to each initial segment
//! (`s` the fraction of the segment, `a_j` absolute amplitudes, `n_j` distinct half
//! cycle counts by default, see [`DEFAULT_HALF_CYCLES`]). The dither vanishes at both
//! ends, so every waypoint is still reached; the increments stay within
//! `sample_increment`, are aimed closed-loop at the next reference point, and
//! respect the limits. The trace records the excitation
//! ([`Trace::excitation`]) and each dithered segment ([`Event::ExcitedSegment`]).
//!
//! # What a sample is
//!
//! **A sample is one executed gripper increment and the cable motion it caused.** A
//! control decision (norm up to `u`) is executed as `ceil(norm / sample_increment)`
//! equal increments ([`PlannerConfig::sample_increment`], default 0.05), each one a
//! sample, as the reference code records a sample at every simulator tick. Initial
//! motions are executed the same way, in increments of at most `sample_increment`
//! along the straight line from the observed configuration to each waypoint (or
//! along the dithered path, with an excitation).
//! **`t_max`, `n_max`, the budgets and the stall window all count samples**, not
//! decisions. Since a sample's length is the plant's choice, the default window and
//! refit period are measured in gripper travel instead ([`PlannerConfig::travel`],
//! [`TravelWindow`]: 50 and 10 step bounds of commanded motion), with `n_max` and
//! `t_max` as caps; [`PlannerConfig::thesis_rules`] counts samples alone. A sample is formed from two consecutive observations around a move,
//! using the *observed* gripper configurations: `dr = r_new - r_old`,
//! `dc = c_new - c_old`. A plant that executes something else than the command is
//! therefore recorded truthfully.
//!
//! # The state machine
//!
//! [`Planner::step`] takes the current [`Observation`] and returns a [`Command`]:
//! - [`Command::Move`]: move the grippers by the increment `dr`, then observe and
//!   step again;
//! - [`Command::GoalReached`]: goal `i` is reached; nothing to execute, step again
//!   (with the same or a fresh observation) to go on with goal `i + 1`;
//! - [`Command::Done`]: every goal is reached;
//! - [`Command::Failed`]: the run failed, with a typed [`Failure`].
//!
//! The planner's [`Phase`] is `InitialMotion { path, waypoint }`, then
//! `Tracking { goal }` for each goal, then `Done` or `Failed`;
//! [`Planner::current_goal`] and [`Planner::current_mse`] expose the progress. For
//! callers that want the loop done for them, [`Planner::run`] drives a [`Plant`]
//! (observe, apply) and returns an [`Outcome`] with the [`Trace`].
//!
//! # Failures
//!
//! No run loops forever: every failure is a [`Failure`] carrying the numbers behind
//! it.
//! - [`Failure::GoalBudgetExhausted`], [`Failure::TotalBudgetExhausted`]: sample
//!   budgets per goal and for the run ([`PlannerConfig::max_samples_per_goal`],
//!   [`PlannerConfig::max_samples_total`]); no move beyond a budget is commanded.
//! - [`Failure::Stalled`]: no relative MSE decrease of
//!   [`StallConfig::min_relative_improvement`] within [`StallConfig::window`]
//!   samples of a goal (plateau or oscillation).
//! - [`Failure::NonFiniteObservation`], [`Failure::ObservationShape`]: a bad
//!   observation.
//! - [`Failure::Plant`]: the plant's error message (from [`Planner::run`] or
//!   [`Planner::report_plant_error`]).
//! - [`Failure::ForbiddenContact`]: the observation reports contact with an obstacle
//!   forbidden globally ([`PlannerConfig::forbidden`]) or by the current goal
//!   ([`Goal::forbidden`]).
//! - [`Failure::Estimator`]: the estimator failed with no earlier good model (a
//!   failed periodic refit just keeps the previous model and is logged in the trace).
//! - [`Failure::ZeroStep`]: the model proposes no motion (at most
//!   [`PlannerConfig::zero_step`] of the step bound), also after it was fitted again
//!   on the samples since its last fit ([`PlannerConfig::refit_on_zero_step`]) and
//!   after the goal's recoveries ([`PlannerConfig::recovery`]) are spent.
//!
//! # False fixed points
//!
//! A model fitted on samples from far-apart poses can propose `G e ≈ 0` while the goal
//! is far. With [`PlannerConfig::recovery`] (on by default, [`Recovery`]) a zero step
//! or a run of decisions without progress starts a probe of every DOF, out and back,
//! and a fit afresh on the probe's samples and the last few step bounds of travel: a
//! local model at the grippers' pose. Each is an [`Event::Recovery`] with its
//! [`RecoveryReason`]; probes per goal are bounded.
//! - [`Failure::Infeasible`], [`Failure::Blocked`], [`Failure::DecisionSolver`]: the
//!   constrained decision has no admissible increment, none towards the goal, or its
//!   solver stopped; [`Failure::InvalidConstraints`]: malformed constraints.
//!
//! # Obstacle constraints and the constrained decision
//!
//! The planner knows no geometry, but an [`Observation`] may carry
//! [`Constraints`]: linear rows `a · dr <= b` on the gripper increment
//! ([`LinearConstraint`], e.g. a gripper's linearised clearance from an obstacle)
//! and tracking points' gaps to obstacles with their normals ([`PointClearance`]),
//! which the planner turns into rows through its local model so that the
//! *predicted* points stay outside. With [`PlannerConfig::decision`] set to
//! [`DecisionRule::Constrained`] a decision is the increment nearest (in scaled
//! units) to `G (c_D - c_C)` that keeps the step bound (a second-order cone), the
//! limits and every row: a small convex programme solved with clarabel,
//! deterministically. With nothing in the way that is the thesis's step, bit for
//! bit, and no solver runs. [`DecisionRule::Unconstrained`] (the default) is the
//! thesis's law and ignores the constraints. The constrained decision can end the
//! run with [`Failure::Infeasible`] (naming an irreducible set of contradictory
//! constraints), [`Failure::Blocked`] (the constraints leave no motion towards the
//! goal, naming the active ones) or [`Failure::DecisionSolver`]; the trace records
//! the active constraints of every decision ([`Event::ConstrainedDecision`]).
//!
//! # Trace
//!
//! The [`Trace`] records every sample ([`SampleRecord`]: index, stage, MSE to the
//! current goal, commanded and observed `dr`, configuration, clamped DOF, window
//! length, eviction) and the events between them ([`Event`]: fits with their
//! [`FitReport`](dlo_jacobian::FitReport), failed fits, decisions, goal starts and
//! ends). [`Trace::goal_rows`] and [`Trace::goal_table_markdown`] give thesis-style
//! tables: MSE at the start of each goal (for goal 0, after the initial motions), at
//! 1/3 and 2/3 of the goal's samples, at each refit, and at the end. `tracing`
//! events: `info` at goal changes and fits, `debug` per decision, `trace` per
//! sample, `warn` on failures.
//!
//! The planner uses no randomness: the same inputs give a bit-identical trace.
//!
//! # Invariant
//!
//! This crate depends on `dlo-jacobian`, `nalgebra`, `clarabel` (the constrained
//! decision's solver), `serde`, `thiserror` and `tracing` only; never on the
//! simulator (`dlo-rod`) or on a geometry crate (`parry`). `cargo xtask check-deps`
//! checks the resolved dependency graph (and `cargo test` runs that check).
//!
//! # Example: a user's own plant
//!
//! ```
//! use dlo_jacobian::EstimatorConfig;
//! use dlo_planner::{Goal, Observation, Planner, PlannerConfig, Plant, StepSizes};
//!
//! /// A toy "cable" of two tracking points that moves linearly with a 2-DOF gripper.
//! struct ToyCable {
//!     r: [f64; 2],
//! }
//!
//! impl ToyCable {
//!     fn points(r: [f64; 2]) -> [f64; 6] {
//!         [r[0], r[1], 0.0, 0.5 * r[0], 0.5 * r[1] + 0.1 * r[0], 0.0]
//!     }
//! }
//!
//! impl Plant for ToyCable {
//!     type Error = std::convert::Infallible;
//!     fn observe(&mut self) -> Result<Observation, Self::Error> {
//!         Ok(Observation::from_slices(&Self::points(self.r), &self.r))
//!     }
//!     fn apply(&mut self, dr: &[f64]) -> Result<(), Self::Error> {
//!         self.r[0] += dr[0];
//!         self.r[1] += dr[1];
//!         Ok(())
//!     }
//! }
//!
//! // The desired configuration: the cable as it is with the gripper at (20, 10).
//! let goal = Goal::new(ToyCable::points([20.0, 10.0]), 0.01);
//! // Initial motion: one path of two waypoints, to excite both DOF.
//! let initial = vec![vec![vec![1.0, 0.0], vec![1.0, 1.0]]];
//! // Decisions of at most 5 units, executed in samples (increments) of at most 0.5.
//! let steps = StepSizes { step_bound: 5.0, sample_increment: 0.5 };
//! let config = PlannerConfig::new(vec![goal], initial, steps);
//! // Any dlo_jacobian::Estimator works; this is the thesis's inverse least squares.
//! let estimator = EstimatorConfig::default().build(2, 6)?;
//! let planner = Planner::new(config, estimator)?;
//!
//! let outcome = planner.run(&mut ToyCable { r: [0.0, 0.0] });
//! assert!(outcome.is_done());
//! let rows = outcome.trace.goal_rows();
//! assert!(rows[0].reached && rows[0].final_mse.unwrap() <= 0.01);
//! // From (1, 1) to (20, 10) is about 21: five decisions of at most u = 5.
//! assert_eq!(rows[0].decisions, 5);
//! println!("{}", outcome.trace.goal_table_markdown());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod constraint;
mod decision;
mod excitation;
mod failure;
mod model;
mod observation;
mod planner;
mod plant;
mod prior;
mod qp;
mod recovery;
mod shape;
mod trace;
mod window;

pub use config::{
    ConfigError, DEFAULT_HALF_CYCLES, DofLimit, Excitation, Goal, GoalTest, ObstacleId,
    PlannerConfig, StallConfig, StepSizes,
};
pub use constraint::{ConstraintKind, Constraints, LinearConstraint, PointClearance};
pub use decision::{
    BLOCKED_RELATIVE, BoundedDecision, ConstrainedDecision, DecisionCache, DecisionError,
    DecisionProblem, DecisionRule,
};
pub use failure::{EstimatorStage, Failure, PlantOperation};
pub use observation::{MseError, Observation, mse};
pub use planner::{Command, Phase, Planner};
pub use plant::{Outcome, Plant};
pub use prior::{
    CableGeometry, DiminishingRigidity, DofMotion, Prior, PriorUse, Regularisation,
    least_squares_inverse,
};
pub use recovery::{Recovery, RecoveryAction, RecoveryReason};
pub use shape::{SampleSource, ShapeEstimate, ShapeFilterConfig, UpdateStats};
pub use trace::{Event, EventCounts, GoalRow, SampleRecord, Stage, Trace, TraceRetention};
pub use window::{AdaptiveWindow, TravelWindow, WindowRule};
