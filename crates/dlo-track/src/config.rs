//! The tracker's settings, [`TrackerConfig`], their defaults and their rules.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// Every setting of a [`Tracker`](crate::Tracker). Lengths are metres, variances m².
///
/// Every field has a default ([`TrackerConfig::default`]), so a serialised config
/// may name only what it changes (`#[serde(default)]`); unknown fields are refused.
/// [`TrackerConfig::validate`] checks every rule; the tracker's constructors call it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// CPD's uniform outlier weight `w`, in `[0, 1)`. Default 0.1.
    pub outlier_weight: f64,
    /// Width `β` of the motion-coherence kernel along the chain's arclength, metres,
    /// positive. Default 0.2 (measured: `docs/tracking.md`).
    pub beta: f64,
    /// Coherence weight `λ` of CPD's M-step, > 0, in CPD's own form
    /// `(G + λσ² diag(P1)⁻¹) W = …` with σ² in m². Default 1e4 (measured: `docs/tracking.md`).
    pub lambda: f64,
    /// EM iterations per update at the most, 1..=1000. Default 8.
    pub max_iterations: usize,
    /// An update stops when no node moved more than this in an iteration, metres,
    /// positive. Default 5e-5.
    pub tolerance: f64,
    /// The variance every update starts from at the least, m², > 0: it must cover
    /// the cable's motion between two frames. Default (2.5 mm)².
    pub sigma2_init: f64,
    /// Floor of the estimated variance, m², > 0 and <= `sigma2_init`.
    /// Default (0.3 mm)².
    pub sigma2_min: f64,
    /// Truncation of the E-step in standard deviations, in `[1, 1000]`: a point
    /// takes a posterior only from nodes within `truncation · σ`; a point with no
    /// such node is an outlier. Default 3.
    pub truncation: f64,
    /// Offset of the visible surface from the centreline toward the camera, metres,
    /// at least 0: the mean of a tube's visible half seen from afar, `π r / 4` for a
    /// tube of radius `r` sampled evenly across the image. 0 tracks the points as
    /// they are. Default `π/4 · 2.5 mm`.
    pub surface_offset: f64,
    /// Unit-free direction from the scene toward the camera (an orthographic
    /// camera), finite and non-zero; used when `camera_position` is `None`.
    /// Default `[0, 0, 1]` (a camera looking down).
    pub view_direction: [f64; 3],
    /// Position of a perspective camera, metres; `None` for `view_direction`.
    pub camera_position: Option<[f64; 3]>,
    /// Share of the edge-length correction applied per projection step, in `(0, 1]`.
    /// Default 1.
    pub edge_stiffness: f64,
    /// Fast-projection steps of the edge lengths per EM iteration, 0..=1000.
    /// Default 4.
    pub edge_iterations: usize,
    /// Soft limit on the points used, in `1..=1 000 000`: a larger cloud is
    /// subsampled by a fixed stride, with a
    /// [`TrackEvent::Subsampled`](crate::TrackEvent::Subsampled). Default 20 000.
    pub max_points: usize,
    /// Hard limit on the cloud's length, >= `max_points` and <= 100 000 000: a
    /// longer cloud is refused before anything sized by it is allocated.
    /// Default 1 000 000.
    pub max_input_points: usize,
    /// Lost when the outlier share of the cloud exceeds this, in `(0, 1]`.
    /// Default 0.5.
    pub lost_outlier_fraction: f64,
    /// Lost when fewer than this share of the nodes is visible (>= 0.5), in
    /// `[0, 1]`. Default 0.2.
    pub lost_min_visible: f64,
    /// Lost when an edge is off its rest length by more than this share, > 0.
    /// Default 0.2.
    pub lost_max_strain: f64,
    /// Growth of a hidden node's variance with its distance to the nearest visible
    /// or held node: `hidden_growth · d²` is added, >= 0. Default 0.01.
    pub hidden_growth: f64,
    /// After a loss, rebuild the chain from the cloud's skeleton and keep it if it
    /// fits. Default false (keep the last chain).
    pub reinit_on_lost: bool,
    /// Voxel edge of [`Tracker::from_cloud`](crate::Tracker::from_cloud)'s
    /// skeleton, metres, > 0; about twice the tube's diameter. Default 0.01.
    pub init_voxel: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            outlier_weight: 0.1,
            beta: 0.2,
            lambda: 1e4,
            max_iterations: 8,
            tolerance: 5e-5,
            sigma2_init: 6.25e-6,
            sigma2_min: 9e-8,
            truncation: 3.0,
            surface_offset: std::f64::consts::FRAC_PI_4 * 2.5e-3,
            view_direction: [0.0, 0.0, 1.0],
            camera_position: None,
            edge_stiffness: 1.0,
            edge_iterations: 4,
            max_points: 20_000,
            max_input_points: 1_000_000,
            lost_outlier_fraction: 0.5,
            lost_min_visible: 0.2,
            lost_max_strain: 0.2,
            hidden_growth: 0.01,
            reinit_on_lost: false,
            init_voxel: 0.01,
        }
    }
}

/// The largest `max_input_points` a config may set.
pub const MAX_INPUT_POINTS_CEILING: usize = 100_000_000;

/// The largest `max_points` a config may set: the candidate lists hold at most
/// `max_points · N` node indices (`u32`, so `1e6 · MAX_NODES` fits), typically a
/// few per point.
pub const MAX_POINTS_CEILING: usize = 1_000_000;

fn bad(field: &'static str, value: impl std::fmt::Display, rule: &'static str) -> ConfigError {
    ConfigError {
        field,
        value: value.to_string(),
        rule,
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(bad(field, v, "must be finite and > 0"))
    }
}

fn in_range(
    field: &'static str,
    v: f64,
    lo: f64,
    hi: f64,
    rule: &'static str,
) -> Result<(), ConfigError> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(bad(field, v, rule))
    }
}

fn count(
    field: &'static str,
    v: usize,
    lo: usize,
    hi: usize,
    rule: &'static str,
) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(bad(field, v, rule))
    }
}

fn direction(field: &'static str, v: [f64; 3], need_nonzero: bool) -> Result<(), ConfigError> {
    let norm2 = v.iter().map(|c| c * c).sum::<f64>();
    if !v.iter().all(|c| c.is_finite()) || (need_nonzero && !(norm2 > 1e-24)) {
        Err(bad(
            field,
            format!("{v:?}"),
            "must be finite (and non-zero for a direction)",
        ))
    } else {
        Ok(())
    }
}

impl TrackerConfig {
    /// Checks every field's rule (see each field's doc).
    ///
    /// # Errors
    /// The first [`ConfigError`] found, naming the field, its value and the rule.
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "outlier_weight",
            self.outlier_weight,
            0.0,
            0.999_999,
            "must be in [0, 1)",
        )?;
        positive("beta", self.beta)?;
        positive("lambda", self.lambda)?;
        count(
            "max_iterations",
            self.max_iterations,
            1,
            1000,
            "must be in 1..=1000",
        )?;
        positive("tolerance", self.tolerance)?;
        positive("sigma2_init", self.sigma2_init)?;
        positive("sigma2_min", self.sigma2_min)?;
        if self.sigma2_min > self.sigma2_init {
            return Err(bad("sigma2_min", self.sigma2_min, "must be <= sigma2_init"));
        }
        in_range(
            "truncation",
            self.truncation,
            1.0,
            1000.0,
            "must be in [1, 1000]",
        )?;
        in_range(
            "surface_offset",
            self.surface_offset,
            0.0,
            1.0,
            "must be in [0, 1] metres",
        )?;
        direction("view_direction", self.view_direction, true)?;
        if let Some(c) = self.camera_position {
            direction("camera_position", c, false)?;
        }
        in_range(
            "edge_stiffness",
            self.edge_stiffness,
            1e-6,
            1.0,
            "must be in (0, 1]",
        )?;
        count(
            "edge_iterations",
            self.edge_iterations,
            0,
            1000,
            "must be in 0..=1000",
        )?;
        count(
            "max_points",
            self.max_points,
            1,
            MAX_POINTS_CEILING,
            "must be in 1..=1000000",
        )?;
        count(
            "max_input_points",
            self.max_input_points,
            self.max_points,
            MAX_INPUT_POINTS_CEILING,
            "must be in max_points..=100000000",
        )?;
        in_range(
            "lost_outlier_fraction",
            self.lost_outlier_fraction,
            1e-9,
            1.0,
            "must be in (0, 1]",
        )?;
        in_range(
            "lost_min_visible",
            self.lost_min_visible,
            0.0,
            1.0,
            "must be in [0, 1]",
        )?;
        positive("lost_max_strain", self.lost_max_strain)?;
        in_range(
            "hidden_growth",
            self.hidden_growth,
            0.0,
            1e6,
            "must be in [0, 1e6]",
        )?;
        positive("init_voxel", self.init_voxel)
    }
}
