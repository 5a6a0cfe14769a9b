//! Why a run ended without reaching every goal.
//!
//! A failure's fields hold goal *indices* (from 0, as in
//! [`PlannerConfig::goals`](crate::PlannerConfig::goals)); its message names the goal
//! both ways, "goal 5 (index 4)", so that it reads beside summaries and tables that
//! count goals from 1 (the thesis's "Cfg 5").

use serde::{Deserialize, Serialize};

use crate::config::ObstacleId;
use crate::constraint::ConstraintKind;

/// `a, b, c` for a failure message.
fn list(kinds: &[ConstraintKind]) -> String {
    let names: Vec<String> = kinds.iter().map(ToString::to_string).collect();
    names.join(", ")
}

/// Where an estimator call failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EstimatorStage {
    /// Taking in a sample (`Estimator::observe` via `record`).
    Observe,
    /// The fit after the initial motions (Algorithm 2, line 3).
    InitialFit,
    /// Computing a control decision `G (c_D - c_C)`.
    Propose,
}

impl std::fmt::Display for EstimatorStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Observe => "observe",
            Self::InitialFit => "initial fit",
            Self::Propose => "propose",
        })
    }
}

/// Which plant call failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlantOperation {
    /// Reading an observation.
    Observe,
    /// Executing a commanded increment.
    Apply,
}

impl std::fmt::Display for PlantOperation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Observe => "observe",
            Self::Apply => "apply",
        })
    }
}

/// Why the planner stopped before reaching every goal. Every variant carries the
/// numbers behind the decision. Sample counts are executed samples (increments).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
pub enum Failure {
    /// The goal used its whole sample budget (`max_samples_per_goal`).
    #[error(
        "goal {} (index {goal}): sample budget exhausted ({samples} samples, budget {budget}); MSE {mse:.6} still above eps {eps}",
        .goal + 1
    )]
    GoalBudgetExhausted {
        /// Goal index.
        goal: usize,
        /// Samples spent on the goal.
        samples: usize,
        /// The budget.
        budget: usize,
        /// MSE to the goal now.
        mse: f64,
        /// The goal's threshold.
        eps: f64,
    },
    /// The run used its whole sample budget (`max_samples_total`).
    #[error(
        "total sample budget exhausted ({samples} samples, budget {budget}) while working on goal {} (index {goal}) (MSE {mse:.6})",
        .goal + 1
    )]
    TotalBudgetExhausted {
        /// Samples in the run.
        samples: usize,
        /// The budget.
        budget: usize,
        /// The goal being worked on (0 during the initial motions).
        goal: usize,
        /// MSE to that goal now.
        mse: f64,
    },
    /// No MSE progress over the stall window (a plateau or an oscillation).
    #[error(
        "goal {} (index {goal}): stalled: no MSE decrease of {min_relative_improvement} (relative) below {reference_mse:.6} in the last {window} samples (best {best_mse:.6}, now {mse:.6}, eps {eps})",
        .goal + 1
    )]
    Stalled {
        /// Goal index.
        goal: usize,
        /// The stall window in samples.
        window: usize,
        /// Relative decrease that would have counted as progress.
        min_relative_improvement: f64,
        /// MSE at the last progress.
        reference_mse: f64,
        /// Best MSE seen on this goal.
        best_mse: f64,
        /// MSE now.
        mse: f64,
        /// The goal's threshold.
        eps: f64,
        /// Samples spent on the goal.
        samples_in_goal: usize,
    },
    /// The observation showed no tracking point at all (every point hidden).
    #[error("observation after {samples} samples shows none of the {points} tracking points")]
    NothingVisible {
        /// Tracking points expected.
        points: usize,
        /// Samples so far.
        samples: usize,
    },
    /// An observation held NaN or an infinity.
    #[error("non-finite observation: `{field}`[{index}] = {value}")]
    NonFiniteObservation {
        /// `points` or `gripper`.
        field: String,
        /// Index of the first bad entry.
        index: usize,
        /// The entry.
        value: f64,
    },
    /// The grippers moved much farther between two observations than the planner
    /// commanded: the plant did not execute the command, or it reports the wrong
    /// configuration ([`PlannerConfig::jump_limit`](crate::PlannerConfig::jump_limit)).
    #[error(
        "the gripper configuration jumped: observed increment of norm {observed:.4} after a \
         command of norm {commanded:.4} (at most {limit:.4} accepted), sample {samples}"
    )]
    GripperJump {
        /// The observed increment's (scaled) norm.
        observed: f64,
        /// The commanded increment's (scaled) norm.
        commanded: f64,
        /// The largest accepted.
        limit: f64,
        /// Samples before it.
        samples: usize,
    },
    /// An observation had the wrong length.
    #[error("observation `{field}` has length {got}, expected {expected}")]
    ObservationShape {
        /// `points` or `gripper`.
        field: String,
        /// Length the planner was built for.
        expected: usize,
        /// Length received.
        got: usize,
    },
    /// The plant reported an error (only [`Planner::run`](crate::Planner::run) or
    /// [`Planner::report_plant_error`](crate::Planner::report_plant_error) set this).
    #[error("plant error during {operation} after {samples} samples: {message}")]
    Plant {
        /// Which call failed.
        operation: PlantOperation,
        /// The plant error's message (with its sources, separated by ": ").
        message: String,
        /// Samples executed before the error.
        samples: usize,
    },
    /// The cable touched an obstacle that is forbidden now.
    #[error(
        "forbidden contact with obstacle {obstacle} ({}, after {samples} samples, MSE {mse:.6})",
        .goal.map_or_else(|| "during the initial motions".to_owned(), |g| format!("goal {} (index {g})", g + 1))
    )]
    ForbiddenContact {
        /// The obstacle touched.
        obstacle: ObstacleId,
        /// The goal being tracked, `None` during the initial motions.
        goal: Option<usize>,
        /// Samples executed so far.
        samples: usize,
        /// MSE to the current goal.
        mse: f64,
    },
    /// The estimator failed and there is no earlier good model to fall back on.
    #[error(
        "estimator `{estimator}` failed in {stage} with {window_len} samples in the window: {detail}"
    )]
    Estimator {
        /// The estimator's name.
        estimator: String,
        /// Where it failed.
        stage: EstimatorStage,
        /// Samples in the window at the time.
        window_len: usize,
        /// The estimator's error message.
        detail: String,
    },
    /// The model proposes no motion: the remaining error lies where, according to the
    /// model, the grippers have no effect (with
    /// [`PlannerConfig::refit_on_zero_step`](crate::PlannerConfig::refit_on_zero_step),
    /// also according to the model fitted again at that point).
    #[error(
        "goal {} (index {goal}): the model proposes a zero step (norm {norm:.3e}) at MSE {mse:.6} above eps {eps}",
        .goal + 1
    )]
    ZeroStep {
        /// Goal index.
        goal: usize,
        /// Norm of the proposal (scaled units).
        norm: f64,
        /// MSE now.
        mse: f64,
        /// The goal's threshold.
        eps: f64,
    },
    /// No increment keeps every constraint of the constrained decision.
    #[error(
        "goal {} (index {goal}): no increment keeps every constraint (MSE {mse:.6}); binding: {}",
        .goal + 1,
        list(.binding)
    )]
    Infeasible {
        /// Goal index.
        goal: usize,
        /// The constraints of the solver's certificate of infeasibility.
        binding: Vec<ConstraintKind>,
        /// MSE now.
        mse: f64,
    },
    /// The constraints leave no motion towards the goal: the constrained decision is
    /// (nearly) zero although the model's proposal is not.
    #[error(
        "goal {} (index {goal}): the constraints block every move towards the goal (proposal norm {proposed_norm:.3e}, allowed {norm:.3e}, MSE {mse:.6}); active: {}",
        .goal + 1,
        list(.active)
    )]
    Blocked {
        /// Goal index.
        goal: usize,
        /// Norm (scaled) of the model's proposal.
        proposed_norm: f64,
        /// Norm (scaled) of the constrained decision.
        norm: f64,
        /// The constraints active at it.
        active: Vec<ConstraintKind>,
        /// MSE now.
        mse: f64,
    },
    /// The solver of the constrained decision stopped without an answer.
    #[error(
        "goal {} (index {goal}): the constrained decision's solver stopped with {status} after {iterations} iterations (MSE {mse:.6})",
        .goal + 1
    )]
    DecisionSolver {
        /// Goal index.
        goal: usize,
        /// The solver's status.
        status: String,
        /// Iterations done.
        iterations: u32,
        /// MSE now.
        mse: f64,
    },
    /// An observation's obstacle constraints were malformed.
    #[error("observation `{field}` = {value}: {rule}")]
    InvalidConstraints {
        /// The field, e.g. `constraints.rows[3].a`.
        field: String,
        /// The value, formatted.
        value: String,
        /// The rule it broke.
        rule: String,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_goal_from_1_and_its_index() {
        let stalled = Failure::ZeroStep {
            goal: 4,
            norm: 0.0,
            mse: 2.0,
            eps: 1.0,
        };
        assert!(
            stalled.to_string().starts_with("goal 5 (index 4): "),
            "{stalled}"
        );
        let touched = |goal| Failure::ForbiddenContact {
            obstacle: ObstacleId(2),
            goal,
            samples: 7,
            mse: 1.0,
        };
        assert!(
            touched(Some(0))
                .to_string()
                .contains("(goal 1 (index 0), after 7 samples")
        );
        assert!(
            touched(None)
                .to_string()
                .contains("(during the initial motions, after")
        );
    }
}
