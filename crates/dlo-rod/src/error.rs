//! Error types of the rod crate.

use thiserror::Error;

use crate::End;

/// A rod parameter breaks its rule.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// A real-valued parameter is out of its allowed range.
    #[error("rod parameter `{field}` = {value} is invalid: it must be {rule}")]
    Invalid {
        /// Name of the parameter (as in [`RodParams`](crate::RodParams)).
        field: &'static str,
        /// The offending value.
        value: f64,
        /// The rule it breaks, e.g. "finite and > 0".
        rule: &'static str,
    },
    /// More nodes than [`RodParams::MAX_NODES`](crate::RodParams::MAX_NODES).
    #[error(
        "rod parameter `num_nodes` = {value} is invalid: it must be <= {max} (each node costs \
         about a kilobyte of solver storage and time in every solve)"
    )]
    TooManyNodes {
        /// The offending number of nodes.
        value: usize,
        /// The maximum.
        max: usize,
    },
    /// Too few nodes.
    #[error("rod parameter `num_nodes` = {value} is invalid: it must be >= {min}")]
    TooFewNodes {
        /// The offending number of nodes.
        value: usize,
        /// The minimum.
        min: usize,
    },
}

/// A rod could not be built or a gripper pose was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RodError {
    /// Bad physical parameters.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// A vector or point argument (start point, direction, node positions) is invalid.
    #[error("argument `{field}` is invalid: {rule}")]
    InvalidGeometry {
        /// Name of the argument.
        field: &'static str,
        /// What is wrong with it.
        rule: String,
    },
    /// A gripper pose has a non-finite component.
    #[error(
        "gripper pose for the {end:?} end is invalid: all components must be finite (translation {translation:?}, quaternion {quaternion:?})"
    )]
    NonFinitePose {
        /// The end.
        end: End,
        /// Translation of the pose.
        translation: [f64; 3],
        /// Rotation quaternion (i, j, k, w) of the pose.
        quaternion: [f64; 4],
    },
    /// The two clamps are farther apart than the cable allows.
    #[error(
        "gripper poses are unreachable: the inner clamped nodes are {distance} apart but the free cable between them is only {max} long (rule: distance <= free length)"
    )]
    Unreachable {
        /// Distance between the two inner clamped nodes (node 1 and node N-2).
        distance: f64,
        /// Rest length of the cable between them.
        max: f64,
    },
    /// A term (e.g. an obstacle) refuses the clamped edge at the target pose: the gripper
    /// would hold the cable inside an obstacle or below the table.
    #[error("gripper pose for the {end:?} end is refused: {reason}")]
    ClampRefused {
        /// The end.
        end: End,
        /// The term's reason (naming the obstacle and the gap).
        reason: String,
    },
    /// Both ends clamped on a rod too short to have a free node.
    #[error(
        "clamping both ends needs num_nodes >= 4 (each clamp fixes two nodes), got {num_nodes}"
    )]
    TooFewNodesForTwoClamps {
        /// Number of nodes of the rod.
        num_nodes: usize,
    },
    /// More tracking points asked for than [`Rod::MAX_TRACKING_POINTS`](crate::Rod::MAX_TRACKING_POINTS).
    #[error("n_t = {n_t} tracking points is too many (rule: at most {max})")]
    TooManyTrackingPoints {
        /// The number asked for.
        n_t: usize,
        /// The limit.
        max: usize,
    },
    /// `PointLoad` or similar refers to a node that does not exist.
    #[error("node index {index} is out of range (the rod has {num_nodes} nodes)")]
    NodeOutOfRange {
        /// The index.
        index: usize,
        /// Number of nodes.
        num_nodes: usize,
    },
}

/// Why Newton's method stopped without converging.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureReason {
    /// The iteration cap ([`SolverSettings::max_iterations`](crate::SolverSettings)) was reached.
    IterationLimit,
    /// The line search found no step that decreases the energy.
    LineSearch,
    /// The Hessian could not be made positive definite by regularisation.
    Regularisation,
    /// The energy or its derivatives became non-finite.
    NonFinite,
    /// Every prediction of the increment's start is inadmissible to a term: with contacts,
    /// each puts the cable into an obstacle (the grippers' straight path between the poses
    /// may cross one, or the cable is pressed against it too hard for the step).
    NoAdmissibleStart,
}

impl std::fmt::Display for FailureReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            FailureReason::IterationLimit => "iteration limit reached",
            FailureReason::LineSearch => "line search found no descent step",
            FailureReason::Regularisation => "Hessian regularisation failed",
            FailureReason::NonFinite => "non-finite energy or derivative",
            FailureReason::NoAdmissibleStart => {
                "no admissible start: every prediction of the increment puts the cable into an obstacle"
            }
        };
        f.write_str(s)
    }
}

/// A quasi-static solve failed. The rod is left exactly as it was before the call.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SolveError {
    /// The requested gripper poses were rejected before solving.
    #[error(transparent)]
    Pose(#[from] RodError),
    /// Newton's method did not converge in one of the load increments.
    #[error(
        "quasi-static solve did not converge in increment {increment} of {increments}: {reason} after {iterations} iterations; \
         force residual {force_residual:.3e} (tolerance {force_tolerance:.3e}), moment residual {moment_residual:.3e} (tolerance {moment_tolerance:.3e})"
    )]
    NotConverged {
        /// 1-based index of the failing increment.
        increment: usize,
        /// Number of increments the move was split into.
        increments: usize,
        /// Newton iterations done in the failing increment.
        iterations: usize,
        /// Why it stopped.
        reason: FailureReason,
        /// Infinity norm of the free positional gradient (force) at the last iterate.
        force_residual: f64,
        /// The force tolerance.
        force_tolerance: f64,
        /// Infinity norm of the free twist gradient (moment) at the last iterate.
        moment_residual: f64,
        /// The moment tolerance.
        moment_tolerance: f64,
    },
    /// The lagged iterations of an increment (friction: normal forces and contact normals
    /// taken from the last solution, solved again) did not settle.
    #[error(
        "quasi-static solve with friction did not converge in increment {increment} of {increments}: \
         after {iterations} lagged iterations the normal force at `{source_name}` (index {source_index}), \
         element {element} still changed by {change:.3e} (rule: at most {tolerance:.3e})"
    )]
    LagNotConverged {
        /// 1-based index of the failing increment.
        increment: usize,
        /// Number of increments the move was split into.
        increments: usize,
        /// Lagged iterations done.
        iterations: usize,
        /// Name of the contact's source (the obstacle).
        source_name: String,
        /// Index of the source (the obstacle's index in its contact set).
        source_index: usize,
        /// The cable element (node index against a half-space, else segment index).
        element: usize,
        /// The change of its lagged value (normal force) in the last iteration.
        change: f64,
        /// The tolerance it broke.
        tolerance: f64,
    },
}
