//! The IPC log barrier (Li et al. 2020) and the choice of its parameters.

use serde::{Deserialize, Serialize};

use super::error::{ContactError, positive};

/// Default activation distance as a fraction of the cable radius (`ĝ = 0.05 r`).
pub const DEFAULT_ACTIVATION_FRACTION: f64 = 0.05;
/// Default resting gap as a fraction of the activation distance (`g_rest = 0.1 ĝ = 0.005 r`).
pub const DEFAULT_REST_GAP_FRACTION: f64 = 0.1;

/// Parameters of the barrier `b(g) = -κ (g - ĝ)² ln(g / ĝ)` for `0 < g < ĝ`, `0` for `g >= ĝ`
/// and `+∞` for `g <= 0`, where `g` is the gap between the cable surface and an obstacle.
///
/// `b` is C² at `g = ĝ` (value, slope and curvature vanish there) and the repulsive force
/// `-b'(g)` grows like `κ ĝ² / g` as `g -> 0`, so no finite load can push the cable through.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BarrierParams {
    /// Activation distance `ĝ` (length units, > 0): gaps at or above it give no force.
    pub activation_distance: f64,
    /// Stiffness `κ` (> 0), in energy per length² (the force at a gap `g` is about `κ ĝ² / g`).
    pub stiffness: f64,
    /// Replace each contact pair's Hessian (6x6 for a segment, 3x3 for a node) by its
    /// projection onto the positive semi-definite cone (IPC practice). `false` (default)
    /// gives the exact Hessian.
    pub project_hessian: bool,
}

impl BarrierParams {
    /// Validated parameters with the exact Hessian.
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if `activation_distance` or `stiffness` is not
    /// finite and positive.
    pub fn new(activation_distance: f64, stiffness: f64) -> Result<Self, ContactError> {
        Ok(Self {
            activation_distance: positive("activation_distance", activation_distance)?,
            stiffness: positive("stiffness", stiffness)?,
            project_hessian: false,
        })
    }

    /// Parameters for a cable of radius `radius` with weight per length `weight_per_length`
    /// (`m g / L`) discretised with edges of length `edge_length`:
    /// `ĝ = 0.05 radius` and `κ` such that one node's weight `w ℓ` resting on a surface is
    /// balanced at the gap `g_rest = 0.1 ĝ = 0.005 radius` (half a percent of the radius).
    ///
    /// For the shipped cable (r = 2.5, w = 23.36, ℓ = 2) this gives ĝ = 0.125, g_rest = 0.0125
    /// and κ ≈ 30.5; the contact stiffness at rest, `b''(g_rest) ≈ w ℓ / g_rest ≈ 4e3`, is
    /// well below the bending stiffness scale `EI / ℓ³ ≈ 6e4`.
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if an argument is not finite and positive.
    ///
    /// ```
    /// # use dlo_rod::contact::BarrierParams;
    /// let p = BarrierParams::for_cable(2.5, 23.36, 2.0).unwrap();
    /// assert!((p.activation_distance - 0.125).abs() < 1e-12);
    /// // The node's weight is balanced at the rest gap.
    /// assert!((-p.derivative(0.0125) - 23.36 * 2.0).abs() < 1e-9);
    /// ```
    pub fn for_cable(
        radius: f64,
        weight_per_length: f64,
        edge_length: f64,
    ) -> Result<Self, ContactError> {
        let radius = positive("radius", radius)?;
        let load = positive("weight_per_length", weight_per_length)?
            * positive("edge_length", edge_length)?;
        let activation = DEFAULT_ACTIVATION_FRACTION * radius;
        let stiffness =
            Self::stiffness_for_load(activation, load, DEFAULT_REST_GAP_FRACTION * activation)?;
        Self::new(activation, stiffness)
    }

    /// The stiffness `κ` for which the barrier with activation distance `activation_distance`
    /// exerts the force `load` at the gap `rest_gap` (`0 < rest_gap < activation_distance`).
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if an argument is not finite and positive or
    /// `rest_gap >= activation_distance`.
    pub fn stiffness_for_load(
        activation_distance: f64,
        load: f64,
        rest_gap: f64,
    ) -> Result<f64, ContactError> {
        let gh = positive("activation_distance", activation_distance)?;
        let load = positive("load", load)?;
        let g = positive("rest_gap", rest_gap)?;
        if g >= gh {
            return Err(ContactError::InvalidParameter {
                field: "rest_gap".into(),
                value: g,
                rule: "< activation_distance",
            });
        }
        let unit = Self {
            activation_distance: gh,
            stiffness: 1.0,
            project_hessian: false,
        };
        Ok(load / -unit.derivative(g))
    }

    /// Barrier value `b(g)` (`+∞` for `g <= 0`, `0` for `g >= ĝ`).
    pub fn energy(&self, g: f64) -> f64 {
        let gh = self.activation_distance;
        if g >= gh {
            0.0
        } else if g > 0.0 {
            let d = g - gh;
            -self.stiffness * d * d * (g / gh).ln()
        } else {
            f64::INFINITY
        }
    }

    /// Barrier slope `b'(g)` (`<= 0`; `-∞` for `g <= 0`, `0` for `g >= ĝ`).
    pub fn derivative(&self, g: f64) -> f64 {
        let gh = self.activation_distance;
        if g >= gh {
            0.0
        } else if g > 0.0 {
            let d = g - gh;
            -self.stiffness * (2.0 * d * (g / gh).ln() + d * d / g)
        } else {
            f64::NEG_INFINITY
        }
    }

    /// Barrier curvature `b''(g)` (`>= 0`; `+∞` for `g <= 0`, `0` for `g >= ĝ`).
    pub fn second_derivative(&self, g: f64) -> f64 {
        let gh = self.activation_distance;
        if g >= gh {
            0.0
        } else if g > 0.0 {
            let d = g - gh;
            -self.stiffness * (2.0 * (g / gh).ln() + 4.0 * d / g - d * d / (g * g))
        } else {
            f64::INFINITY
        }
    }
}
