//! What the caller tells the planner at every step.

use nalgebra::{DVector, Matrix3xX, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::ObstacleId;
use crate::constraint::Constraints;

/// One observation of the plant: the cable, the grippers and, optionally, contacts.
///
/// The planner forms a sample from two consecutive observations around a commanded
/// move (`dr = r_new - r_old` from the *observed* configurations, `dc = c_new - c_old`),
/// so a plant that executes something other than the command is still recorded
/// truthfully.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// The tracking points `c_C`, flattened `[x0, y0, z0, x1, ...]` (length `d = 3 N_t`).
    pub points: DVector<f64>,
    /// The gripper configuration `r` (length `m`).
    pub gripper: DVector<f64>,
    /// The obstacles the cable touches now, if the plant senses contacts; `None`
    /// means "not sensed" and disables the forbidden-contact test for this step.
    pub contacts: Option<Vec<ObstacleId>>,
    /// Which tracking points the tracker saw (one flag per point, `N_t = d / 3`);
    /// `None` means all of them. The coordinates of a hidden point are ignored (they
    /// may be NaN); the planner's shape estimate predicts it from the local model.
    #[serde(default)]
    pub visible: Option<Vec<bool>>,
    /// The obstacles as constraints on the next decision, linearised at this
    /// observation ([`Constraints`]); `None` when the plant supplies none. Only the
    /// constrained decision ([`DecisionRule::Constrained`](crate::DecisionRule)) uses them.
    #[serde(default)]
    pub constraints: Option<Constraints>,
}

impl Observation {
    /// An observation from flat slices, without contact information.
    pub fn from_slices(points: &[f64], gripper: &[f64]) -> Self {
        Self {
            points: DVector::from_column_slice(points),
            gripper: DVector::from_column_slice(gripper),
            contacts: None,
            visible: None,
            constraints: None,
        }
    }

    /// An observation from one 3-vector per tracking point, without contact information.
    pub fn from_points(points: &[Vector3<f64>], gripper: &[f64]) -> Self {
        Self {
            points: DVector::from_iterator(
                points.len() * 3,
                points.iter().flat_map(|p| p.iter().copied()),
            ),
            gripper: DVector::from_column_slice(gripper),
            contacts: None,
            visible: None,
            constraints: None,
        }
    }

    /// An observation from a `3 x N_t` matrix (one column per tracking point, the
    /// nalgebra layout, which flattens to `[x0, y0, z0, x1, ...]`), without contacts.
    pub fn from_matrix(points: &Matrix3xX<f64>, gripper: &DVector<f64>) -> Self {
        Self {
            points: DVector::from_column_slice(points.as_slice()),
            gripper: gripper.clone(),
            contacts: None,
            visible: None,
            constraints: None,
        }
    }

    /// The same observation with `visible` as the flags of the points the tracker saw
    /// (one per tracking point; `false` for a hidden one).
    #[must_use]
    pub fn with_visible(mut self, visible: impl Into<Vec<bool>>) -> Self {
        self.visible = Some(visible.into());
        self
    }

    /// Number of hidden points (0 without a mask).
    pub fn hidden(&self) -> usize {
        self.visible
            .as_ref()
            .map_or(0, |v| v.iter().filter(|seen| !**seen).count())
    }

    /// Whether tracking point `i` was seen (true without a mask).
    pub fn is_visible(&self, i: usize) -> bool {
        self.visible
            .as_ref()
            .is_none_or(|v| v.get(i).copied().unwrap_or(false))
    }

    /// The same observation with `constraints` for the next decision.
    #[must_use]
    pub fn with_constraints(mut self, constraints: Constraints) -> Self {
        self.constraints = Some(constraints);
        self
    }

    /// The same observation with `contacts` as the touched obstacles.
    #[must_use]
    pub fn with_contacts(mut self, contacts: impl Into<Vec<ObstacleId>>) -> Self {
        self.contacts = Some(contacts.into());
        self
    }
}

/// `mse(c_C, c_D)` of eq. 2.13: the mean over tracking points of the squared
/// distance, `(1 / N_t) sum_i ||c_C,i - c_D,i||^2`, with `N_t = len / 3`.
///
/// Note: the reference Python code uses scikit-learn's `mean_squared_error` on the
/// `N_t x 3` arrays, which averages over all `3 N_t` entries and so is a third of
/// this value; thresholds taken from it must be multiplied by 3 to mean the same.
///
/// ```
/// use dlo_planner::{MseError, mse};
///
/// // Two points at distances 1 and 2 from their goals: (1 + 4) / 2.
/// let goal = [1.0, 0.0, 0.0, 1.0, 1.0, 3.0];
/// assert_eq!(mse(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0], &goal), Ok(2.5));
/// assert_eq!(mse(&[0.0; 3], &goal), Err(MseError::LengthMismatch { current: 3, desired: 6 }));
/// ```
///
/// # Errors
/// [`MseError`] if the lengths differ or are not a positive multiple of 3.
pub fn mse(current: &[f64], desired: &[f64]) -> Result<f64, MseError> {
    if current.len() != desired.len() {
        return Err(MseError::LengthMismatch {
            current: current.len(),
            desired: desired.len(),
        });
    }
    if current.is_empty() || !current.len().is_multiple_of(3) {
        return Err(MseError::NotPoints { len: current.len() });
    }
    Ok(point_mse(current, desired))
}

/// Why [`mse`] has no answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MseError {
    /// The two shapes have different lengths.
    #[error("the shapes have {current} and {desired} coordinates: they must be equal")]
    LengthMismatch {
        /// `current.len()`.
        current: usize,
        /// `desired.len()`.
        desired: usize,
    },
    /// The length is not that of at least one point.
    #[error(
        "a shape of {len} coordinates: it must be a positive multiple of 3 (x, y, z per point)"
    )]
    NotPoints {
        /// The length of both shapes.
        len: usize,
    },
}

/// [`mse`] of two shapes of the same length, a positive multiple of 3 (checked by the
/// caller).
pub(crate) fn point_mse(current: &[f64], desired: &[f64]) -> f64 {
    let sum: f64 = current
        .iter()
        .zip(desired)
        .map(|(a, b)| (a - b) * (a - b))
        .sum();
    sum / (current.len() / 3) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mse_is_mean_squared_point_distance() {
        // Two points: distances 1 and 2 -> (1 + 4) / 2.
        let c = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        let d = [1.0, 0.0, 0.0, 1.0, 1.0, 3.0];
        assert_eq!(mse(&c, &d), Ok(2.5));
        assert_eq!(
            mse(&c, &d[..3]),
            Err(MseError::LengthMismatch {
                current: 6,
                desired: 3
            })
        );
        assert_eq!(mse(&[], &[]), Err(MseError::NotPoints { len: 0 }));
        assert_eq!(mse(&c[..4], &d[..4]), Err(MseError::NotPoints { len: 4 }));
    }

    #[test]
    fn constructors_flatten_point_by_point() {
        let o = Observation::from_points(
            &[Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.0)],
            &[7.0],
        )
        .with_contacts(vec![ObstacleId(2)]);
        assert_eq!(o.points.as_slice(), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(o.contacts, Some(vec![ObstacleId(2)]));
        assert_eq!(
            Observation::from_slices(&[1.0, 2.0, 3.0], &[0.5]).gripper[0],
            0.5
        );
        let m =
            Matrix3xX::from_columns(&[Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.0)]);
        let o2 = Observation::from_matrix(&m, &DVector::from_element(1, 7.0));
        assert_eq!(o2.points, o.points);
        assert_eq!(o2.gripper, o.gripper);
    }
}
