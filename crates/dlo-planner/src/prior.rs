//! The diminishing-rigidity prior (Berenson 2013): a Jacobian of the tracking points
//! with respect to the grippers from the cable's geometry alone, needing no samples.
//!
//! A point of the cable moves with the gripper that holds it, less the farther it is
//! along the cable: for gripper `g` grasping the cable at arc length `s_g` and at the
//! point `p_g`, a tracking point at arc length `s_i` and position `p_i` moves by
//!
//! - `exp(-k_t |s_i - s_g|) a` for a unit translation of the gripper along `a`,
//! - `exp(-k_r |s_i - s_g|) a × (p_i - p_g)` for a unit rotation about the axis `a`
//!   through the grasp point,
//!
//! so the forward Jacobian `A` (`d x m`, `dc = A dr`) has one such column per gripper
//! DOF. `k_t` and `k_r` are per unit of arc length: `k L` is how many e-foldings the
//! effect loses over a cable of length `L`. The grasp points are read off the tracking
//! points themselves (interpolated along them at `s_g`), so the planner needs nothing
//! the observation does not carry; only the arc lengths and what each DOF does are
//! configuration ([`CableGeometry`]).
//!
//! How the planner uses the prior ([`PriorUse`]): as the model until the first fit
//! ([`PriorUse::Start`], so a task can start without initial motions), as the target
//! of every fit, which is pulled towards it with a weight that decays as samples
//! come in ([`PriorUse::Regularised`]), or alone, never fitted ([`PriorUse::Alone`]).

use nalgebra::{DMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// The two constants of the diminishing-rigidity model, per unit of arc length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiminishingRigidity {
    /// `k_t`: how fast the translation's effect decays along the cable (finite, >= 0).
    pub translation: f64,
    /// `k_r`: how fast the rotation's effect decays along the cable (finite, >= 0).
    pub rotation: f64,
}

/// What one DOF of the gripper configuration `r` does to the gripper that owns it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum DofMotion {
    /// A translation of gripper `gripper` along `axis` (normalised when used).
    Translation {
        /// Index of the gripper in [`CableGeometry::grasps`].
        gripper: usize,
        /// The direction, in the tracking points' frame.
        axis: [f64; 3],
    },
    /// A rotation of gripper `gripper` about `axis` through its grasp point, in radians
    /// (right-handed; the axis is normalised when used).
    Rotation {
        /// Index of the gripper in [`CableGeometry::grasps`].
        gripper: usize,
        /// The rotation axis, in the tracking points' frame.
        axis: [f64; 3],
    },
}

impl DofMotion {
    fn gripper(&self) -> usize {
        match self {
            Self::Translation { gripper, .. } | Self::Rotation { gripper, .. } => *gripper,
        }
    }

    fn axis(&self) -> [f64; 3] {
        match self {
            Self::Translation { axis, .. } | Self::Rotation { axis, .. } => *axis,
        }
    }
}

/// Where along the cable the tracking points and the grasps are, and what each DOF
/// of `r` does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CableGeometry {
    /// The arc length of each tracking point from the cable's start (`N_t` entries,
    /// finite, strictly increasing).
    pub point_arc_lengths: Vec<f64>,
    /// The arc length at which each gripper holds the cable (finite; at least one).
    pub grasps: Vec<f64>,
    /// What each of the `m` DOF of `r` does, in order.
    pub dofs: Vec<DofMotion>,
}

/// How the planner uses the prior.
///
/// The default is [`PriorUse::Regularised`] with its default weight: on the shipped
/// Tasks A, B and C without initial motions it reaches every goal, while
/// [`PriorUse::Start`] fails Task B's second goal (the simulator finds no admissible
/// state for an increment the first fit's model commands) and
/// [`PriorUse::Alone`] cannot carry Task C's cable around its pegs (docs/results.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PriorUse {
    /// The prior is the model until the estimator's first successful fit (and
    /// whenever it has none); from then on the estimator's model alone.
    Start,
    /// Every fit is pulled towards the prior ([`Regularisation`]); before the first
    /// one, the prior is the model. The default.
    Regularised(Regularisation),
    /// The prior alone, at the current geometry; the samples are never fitted.
    Alone,
}

impl Default for PriorUse {
    fn default() -> Self {
        Self::Regularised(Regularisation::default())
    }
}

/// The weight of the prior in a regularised fit.
///
/// The model in use is the ridge-regularised forward model
/// `A = argmin Σ_k |dc_k - A dr_k|² + λ |A - A_0|²` (in scaled `dr`), written with the
/// estimator's own fit `A_f` as `Aᵀ = (DᵀD + λ I)⁻¹ (DᵀD A_fᵀ + λ A_0ᵀ)`, `D` the
/// window's scaled increments: for forward least squares this is exactly the ridge fit
/// towards the prior; for the other estimators, the information-weighted mean of
/// their model and the prior. The weight is that of `samples` samples of one
/// `sample_increment` each, spread over the DOF, halving every `half_life` samples
/// observed: `λ = samples · δ² / m · 2^(-n / half_life)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Regularisation {
    /// How many samples' worth of information the prior holds at the start (finite,
    /// > 0). Default 200.
    pub samples: f64,
    /// After how many observed samples its weight has halved (> 0; infinite means
    /// never). Default 2000.
    pub half_life: f64,
}

impl Default for Regularisation {
    fn default() -> Self {
        Self {
            samples: 200.0,
            half_life: 2000.0,
        }
    }
}

impl Regularisation {
    /// `λ` after `observed` samples, for `m` DOF and a sample increment `delta`.
    pub(crate) fn weight(&self, observed: usize, m: usize, delta: f64) -> f64 {
        let decay = (-(observed as f64) / self.half_life).exp2();
        self.samples * delta * delta / m as f64 * decay
    }
}

/// The prior of a planner ([`PlannerConfig::prior`](crate::PlannerConfig::prior)): the
/// model, the geometry it is evaluated on and how it is used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prior {
    /// The model's constants.
    pub model: DiminishingRigidity,
    /// The arc lengths and the DOF.
    pub geometry: CableGeometry,
    /// How the planner uses it.
    #[serde(default)]
    pub usage: PriorUse,
}

impl DiminishingRigidity {
    /// The forward Jacobian `A` (`d x m`, unscaled `dr`) at the tracking points
    /// `points` (`[x0, y0, z0, x1, ...]`, `d = 3 N_t`) for `geometry`.
    ///
    /// Validate `geometry` first (the planner checks it with its config, in
    /// [`Planner::new`](crate::Planner::new)); on a geometry that does not match
    /// `points` the result is the zero matrix rather than a panic.
    ///
    /// ```
    /// use dlo_planner::{CableGeometry, DiminishingRigidity, DofMotion};
    /// // Three points on a straight cable of length 2, held at its start.
    /// let geometry = CableGeometry {
    ///     point_arc_lengths: vec![0.0, 1.0, 2.0],
    ///     grasps: vec![0.0],
    ///     dofs: vec![DofMotion::Translation { gripper: 0, axis: [1.0, 0.0, 0.0] }],
    /// };
    /// let points = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0];
    /// let model = DiminishingRigidity { translation: 0.5, rotation: 0.5 };
    /// let a = model.jacobian(&geometry, &points);
    /// assert_eq!(a[(0, 0)], 1.0);
    /// assert!((a[(6, 0)] - (-1.0f64).exp()).abs() < 1e-15);
    /// ```
    pub fn jacobian(&self, geometry: &CableGeometry, points: &[f64]) -> DMatrix<f64> {
        let n = geometry.point_arc_lengths.len();
        let m = geometry.dofs.len();
        let mut a = DMatrix::zeros(points.len(), m);
        if points.len() != 3 * n || n == 0 {
            return a;
        }
        let point = |i: usize| Vector3::new(points[3 * i], points[3 * i + 1], points[3 * i + 2]);
        for (j, dof) in geometry.dofs.iter().enumerate() {
            let Some(&s_g) = geometry.grasps.get(dof.gripper()) else {
                continue;
            };
            let axis = Vector3::from(dof.axis());
            let Some(axis) = axis.try_normalize(0.0) else {
                continue;
            };
            let p_g = grasp_point(&geometry.point_arc_lengths, points, s_g);
            for (i, &s_i) in geometry.point_arc_lengths.iter().enumerate() {
                let s = (s_i - s_g).abs();
                let column = match dof {
                    DofMotion::Translation { .. } => axis * (-self.translation * s).exp(),
                    DofMotion::Rotation { .. } => {
                        axis.cross(&(point(i) - p_g)) * (-self.rotation * s).exp()
                    }
                };
                a.fixed_view_mut::<3, 1>(3 * i, j).copy_from(&column);
            }
        }
        a
    }
}

/// The inverse model `G` (`m x d`) of a forward model `A` (`d x m`), e.g. the prior's:
/// the minimum-norm least-squares inverse in scaled `dr` (`dr_i / scales_i`), singular
/// values below `1e-9` of the largest cut. `None` for a zero or non-finite `A`, or
/// `scales` not of length `m`.
pub fn least_squares_inverse(a: &DMatrix<f64>, scales: &[f64]) -> Option<DMatrix<f64>> {
    if scales.len() != a.ncols() {
        return None;
    }
    let s = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(scales));
    let a_s = a * &s;
    let svd = a_s.svd(true, true);
    let max = svd.singular_values.max();
    if !(max.is_finite() && max > 0.0) {
        return None;
    }
    let g_s = svd.pseudo_inverse(1e-9 * max).ok()?;
    let g = s * g_s;
    g.iter().all(|v| v.is_finite()).then_some(g)
}

/// The point at arc length `s` along the polyline through the tracking points, linear
/// between them and extrapolated along the first or last segment beyond them.
fn grasp_point(arc: &[f64], points: &[f64], s: f64) -> Vector3<f64> {
    let point = |i: usize| Vector3::new(points[3 * i], points[3 * i + 1], points[3 * i + 2]);
    let n = arc.len();
    if n == 1 {
        return point(0);
    }
    // The segment [i, i + 1] that holds s, or the end segment nearest to it.
    let i = arc.partition_point(|&a| a <= s).clamp(1, n - 1) - 1;
    let t = (s - arc[i]) / (arc[i + 1] - arc[i]);
    point(i) + (point(i + 1) - point(i)) * t
}

impl Prior {
    /// Checks every rule for a planner of `m` DOF and `d = 3 N_t` coordinates.
    pub(crate) fn validate(&self, m: usize, d: usize) -> Result<(), ConfigError> {
        for (field, k) in [
            ("prior.model.translation", self.model.translation),
            ("prior.model.rotation", self.model.rotation),
        ] {
            if !(k.is_finite() && k >= 0.0) {
                return Err(invalid(field, k, "must be finite and >= 0"));
            }
        }
        self.geometry.validate(m, d)?;
        if let PriorUse::Regularised(r) = &self.usage {
            if !(r.samples.is_finite() && r.samples > 0.0) {
                return Err(invalid(
                    "prior.usage.samples",
                    r.samples,
                    "must be finite and > 0",
                ));
            }
            if r.half_life.is_nan() || r.half_life <= 0.0 {
                return Err(invalid(
                    "prior.usage.half_life",
                    r.half_life,
                    "must be > 0 (infinite: never decays)",
                ));
            }
        }
        Ok(())
    }
}

impl CableGeometry {
    fn validate(&self, m: usize, d: usize) -> Result<(), ConfigError> {
        let arc = &self.point_arc_lengths;
        if arc.len() * 3 != d {
            return Err(ConfigError::DimensionMismatch {
                field: "prior.geometry.point_arc_lengths".into(),
                expected: d / 3,
                got: arc.len(),
            });
        }
        if let Some((i, s)) = arc.iter().enumerate().find(|(_, s)| !s.is_finite()) {
            return Err(invalid(
                &format!("prior.geometry.point_arc_lengths[{i}]"),
                s,
                "must be finite",
            ));
        }
        if let Some(i) = (1..arc.len()).find(|&i| arc[i] <= arc[i - 1]) {
            return Err(invalid(
                &format!("prior.geometry.point_arc_lengths[{i}]"),
                arc[i],
                "must be greater than the one before (strictly increasing)",
            ));
        }
        if self.grasps.is_empty() {
            return Err(invalid(
                "prior.geometry.grasps",
                "[]",
                "at least one grasp is required",
            ));
        }
        if let Some((g, s)) = self.grasps.iter().enumerate().find(|(_, s)| !s.is_finite()) {
            return Err(invalid(
                &format!("prior.geometry.grasps[{g}]"),
                s,
                "must be finite",
            ));
        }
        if self.dofs.len() != m {
            return Err(ConfigError::DimensionMismatch {
                field: "prior.geometry.dofs".into(),
                expected: m,
                got: self.dofs.len(),
            });
        }
        for (j, dof) in self.dofs.iter().enumerate() {
            if dof.gripper() >= self.grasps.len() {
                return Err(invalid(
                    &format!("prior.geometry.dofs[{j}].gripper"),
                    dof.gripper(),
                    "must index a grasp",
                ));
            }
            let axis = dof.axis();
            let norm = Vector3::from(axis).norm();
            if !(norm.is_finite() && norm > 0.0) {
                return Err(invalid(
                    &format!("prior.geometry.dofs[{j}].axis"),
                    format!("{axis:?}"),
                    "must be finite and nonzero",
                ));
            }
        }
        Ok(())
    }
}

fn invalid(field: &str, value: impl std::fmt::Display, rule: &'static str) -> ConfigError {
    ConfigError::InvalidParameter {
        field: field.to_owned(),
        value: value.to_string(),
        rule,
    }
}
