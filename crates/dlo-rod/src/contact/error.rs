//! Errors of the contact model.

use nalgebra::Point3;

/// Everything that can go wrong when building a contact set or querying it.
///
/// Every message names the offending field or obstacle, the value and the rule it broke.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContactError {
    /// A scalar parameter broke its rule (e.g. a non-positive radius).
    #[error("invalid {field} = {value}: must be {rule}")]
    InvalidParameter {
        /// Which parameter (e.g. `"cylinder radius"`, `"activation_distance"`).
        field: String,
        /// The value that was given.
        value: f64,
        /// The rule it broke (e.g. `"finite and > 0"`).
        rule: &'static str,
    },
    /// An obstacle's pose has a non-finite translation or rotation.
    #[error(
        "obstacle `{obstacle}`: pose must be finite (got translation {translation:?}, rotation quaternion {rotation:?})"
    )]
    NonFinitePose {
        /// Name of the obstacle.
        obstacle: String,
        /// The translation that was given.
        translation: [f64; 3],
        /// The rotation quaternion `[i, j, k, w]` that was given.
        rotation: [f64; 4],
    },
    /// A convex mesh whose hull has no volume (fewer than 4 points, coplanar, collinear,
    /// or non-finite points).
    #[error("obstacle `{obstacle}`: degenerate convex mesh ({reason})")]
    DegenerateMesh {
        /// Name of the obstacle.
        obstacle: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Two obstacles with the same name.
    #[error("duplicate obstacle name `{name}`: obstacle names must be unique")]
    DuplicateName {
        /// The repeated name.
        name: String,
    },
    /// A node position is NaN or infinite.
    #[error("node {node} position {position:?} is not finite")]
    NonFinitePosition {
        /// Node index.
        node: usize,
        /// The position that was given.
        position: [f64; 3],
    },
    /// A queried gripper position is inside an obstacle, below the table, or closer to an
    /// obstacle than the requested clearance.
    #[error(
        "gripper position {position} is {gap} from obstacle `{obstacle}` (negative means inside), required clearance {clearance}"
    )]
    GripperCollision {
        /// Name of the obstacle.
        obstacle: String,
        /// Index of the obstacle in its [`ContactSet`](super::ContactSet).
        obstacle_index: usize,
        /// The refused position.
        position: Point3<f64>,
        /// Signed distance from the position to the obstacle (negative inside).
        gap: f64,
        /// The clearance that was required.
        clearance: f64,
    },
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(field: impl Into<String>, value: f64) -> Result<f64, ContactError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ContactError::InvalidParameter {
            field: field.into(),
            value,
            rule: "finite and > 0",
        })
    }
}

/// Checks that `value` is finite.
pub(crate) fn finite(field: impl Into<String>, value: f64) -> Result<f64, ContactError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ContactError::InvalidParameter {
            field: field.into(),
            value,
            rule: "finite",
        })
    }
}
