//! Obstacle constraints in the planner's own terms: linear inequalities on the
//! gripper increment and per-point clearances, as a plant (or a robot's geometry
//! layer) supplies them with an [`Observation`](crate::Observation).
//!
//! The planner knows no geometry. A plant that knows its obstacles linearises them
//! around the observed state and hands over two kinds of data:
//! - [`LinearConstraint`] rows `a · dr <= b` on the (unscaled) gripper increment
//!   `dr`, e.g. a gripper point's clearance from an obstacle (`d + n · J dr >= c`
//!   becomes `-(n^T J) dr <= d - c`), two grippers' mutual clearance, or the
//!   distance between them staying below the cable's length;
//! - [`PointClearance`]s: the gap of a tracking point to an obstacle and the
//!   obstacle's outward normal there. The planner turns each into a row through its
//!   own local model (the forward Jacobian `A`, or `G`'s pseudo-inverse), so that the
//!   *predicted* point stays outside: `gap + n · A_j dr >= 0`.
//!
//! For a convex obstacle the linearised clearance is conservative: the distance to a
//! convex set is a convex function, so its tangent plane underestimates it, and a
//! straight move that keeps the row keeps the true clearance all along.

use serde::{Deserialize, Serialize};

use crate::config::ObstacleId;

/// What a constraint row stands for; failures and the trace name constraints by it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum ConstraintKind {
    /// Point `point` of gripper `gripper` (the plant's numbering, e.g. the clamp's
    /// two points) keeps its clearance from `obstacle`.
    GripperObstacle {
        /// Gripper index.
        gripper: usize,
        /// Point of the gripper (0 for its reference point).
        point: usize,
        /// The obstacle.
        obstacle: ObstacleId,
    },
    /// Grippers `a` and `b` keep their mutual clearance.
    GripperSeparation {
        /// First gripper.
        a: usize,
        /// Second gripper.
        b: usize,
    },
    /// Grippers `a` and `b` stay no farther apart than the cable they hold is long.
    CableLength {
        /// First gripper.
        a: usize,
        /// Second gripper.
        b: usize,
    },
    /// Tracking point `point`, as the local model predicts it, stays outside
    /// `obstacle` (formed by the planner from a [`PointClearance`]).
    TrackingPoint {
        /// Tracking point index.
        point: usize,
        /// The obstacle.
        obstacle: ObstacleId,
    },
    /// The per-DOF limit of [`PlannerConfig::limits`](crate::PlannerConfig::limits)
    /// (added by the planner).
    DofLimit {
        /// The DOF.
        dof: usize,
        /// `true` for the upper bound, `false` for the lower.
        upper: bool,
    },
    /// The step bound `u` (added by the planner).
    StepBound,
    /// A constraint of the caller's own, numbered by the caller.
    Other {
        /// The caller's id.
        id: usize,
    },
}

impl std::fmt::Display for ConstraintKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::GripperObstacle {
                gripper,
                point,
                obstacle,
            } => write!(
                f,
                "gripper {gripper} point {point} clear of obstacle {obstacle}"
            ),
            Self::GripperSeparation { a, b } => write!(f, "grippers {a} and {b} apart"),
            Self::CableLength { a, b } => write!(f, "grippers {a} and {b} within cable length"),
            Self::TrackingPoint { point, obstacle } => {
                write!(f, "tracking point {point} outside obstacle {obstacle}")
            }
            Self::DofLimit { dof, upper } => {
                write!(
                    f,
                    "DOF {dof} {} limit",
                    if *upper { "upper" } else { "lower" }
                )
            }
            Self::StepBound => f.write_str("step bound"),
            Self::Other { id } => write!(f, "constraint {id}"),
        }
    }
}

/// One linear inequality `a · dr <= b` on the unscaled gripper increment `dr`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearConstraint {
    /// What the row stands for.
    pub kind: ConstraintKind,
    /// The row `a` (length `m`).
    pub a: Vec<f64>,
    /// The bound `b`; `b >= 0` means that standing still satisfies the row.
    pub b: f64,
}

impl LinearConstraint {
    /// The row `a · dr <= b`.
    pub fn new(kind: ConstraintKind, a: impl Into<Vec<f64>>, b: f64) -> Self {
        Self {
            kind,
            a: a.into(),
            b,
        }
    }
}

/// A tracking point's gap to an obstacle, with the obstacle's outward unit normal at
/// the nearest surface point: the planner keeps `gap + normal · dc_point >= 0` for
/// the point's motion `dc_point = A_point dr` that its model predicts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointClearance {
    /// Tracking point index (`0..N_t`).
    pub point: usize,
    /// The obstacle.
    pub obstacle: ObstacleId,
    /// The gap between the cable's surface at the point and the obstacle (>= 0 when
    /// outside).
    pub gap: f64,
    /// The obstacle's outward unit normal (world frame of the tracking points).
    pub normal: [f64; 3],
}

/// Everything a plant says about the obstacles at one observation.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Constraints {
    /// Rows on the gripper increment.
    #[serde(default)]
    pub rows: Vec<LinearConstraint>,
    /// Tracking points near obstacles.
    #[serde(default)]
    pub points: Vec<PointClearance>,
}

impl Constraints {
    /// Whether there is nothing to keep.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty() && self.points.is_empty()
    }

    /// Checks lengths and finiteness for `m` DOF and `n_t` tracking points; the
    /// error names the field, the value and the rule.
    pub(crate) fn validate(
        &self,
        m: usize,
        n_t: usize,
    ) -> Result<(), (String, String, &'static str)> {
        for (i, row) in self.rows.iter().enumerate() {
            if row.a.len() != m {
                return Err((
                    format!("constraints.rows[{i}].a"),
                    format!("length {}", row.a.len()),
                    "must have one entry per gripper DOF",
                ));
            }
            if let Some((j, v)) = row.a.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err((
                    format!("constraints.rows[{i}].a[{j}]"),
                    v.to_string(),
                    "must be finite",
                ));
            }
            if !row.b.is_finite() {
                return Err((
                    format!("constraints.rows[{i}].b"),
                    row.b.to_string(),
                    "must be finite",
                ));
            }
        }
        for (i, p) in self.points.iter().enumerate() {
            if p.point >= n_t {
                return Err((
                    format!("constraints.points[{i}].point"),
                    p.point.to_string(),
                    "must be a tracking point index below N_t",
                ));
            }
            if !p.gap.is_finite() || p.normal.iter().any(|v| !v.is_finite()) {
                return Err((
                    format!("constraints.points[{i}]"),
                    format!("gap {}, normal {:?}", p.gap, p.normal),
                    "gap and normal must be finite",
                ));
            }
        }
        Ok(())
    }
}
