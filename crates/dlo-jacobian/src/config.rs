//! Choosing an estimator by name: [`EstimatorKind`] and [`EstimatorConfig`].

use serde::{Deserialize, Serialize};

use crate::broyden::{Broyden, BroydenConfig};
use crate::error::JacobianError;
use crate::estimator::Estimator;
use crate::forward_ls::{ForwardLeastSquares, ForwardLsConfig};
use crate::inverse_ls::{InverseLeastSquares, InverseLsConfig};
use crate::rls::{RecursiveLeastSquares, RlsConfig};
use crate::robust::{RobustLeastSquares, RobustLsConfig};

/// The estimators of this crate, by the name [`Estimator::name`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorKind {
    /// [`InverseLeastSquares`], `"inverse-ls"`.
    InverseLs,
    /// [`ForwardLeastSquares`], `"forward-ls"`.
    ForwardLs,
    /// [`RecursiveLeastSquares`], `"rls"`.
    Rls,
    /// [`Broyden`], `"broyden"`.
    Broyden,
    /// [`RobustLeastSquares`], `"robust-ls"`.
    RobustLs,
}

impl EstimatorKind {
    /// Every kind, in a fixed order.
    pub const ALL: [EstimatorKind; 5] = [
        Self::InverseLs,
        Self::ForwardLs,
        Self::Rls,
        Self::Broyden,
        Self::RobustLs,
    ];

    /// The stable name, equal to [`Estimator::name`] of the built estimator.
    pub fn name(self) -> &'static str {
        match self {
            Self::InverseLs => "inverse-ls",
            Self::ForwardLs => "forward-ls",
            Self::Rls => "rls",
            Self::Broyden => "broyden",
            Self::RobustLs => "robust-ls",
        }
    }

    /// The kind with this name.
    ///
    /// # Errors
    /// [`JacobianError::InvalidParameter`] for an unknown name.
    pub fn from_name(name: &str) -> Result<Self, JacobianError> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| JacobianError::InvalidParameter {
                field: "estimator",
                value: name.to_string(),
                rule: "must be one of inverse-ls, forward-ls, rls, broyden, robust-ls",
            })
    }

    /// This kind with its default configuration.
    pub fn default_config(self) -> EstimatorConfig {
        match self {
            Self::InverseLs => EstimatorConfig::InverseLs(InverseLsConfig::default()),
            Self::ForwardLs => EstimatorConfig::ForwardLs(ForwardLsConfig::default()),
            Self::Rls => EstimatorConfig::Rls(RlsConfig::default()),
            Self::Broyden => EstimatorConfig::Broyden(BroydenConfig::default()),
            Self::RobustLs => EstimatorConfig::RobustLs(RobustLsConfig::default()),
        }
    }
}

impl std::fmt::Display for EstimatorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EstimatorKind {
    type Err = JacobianError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_name(s)
    }
}

/// An estimator and its configuration, as a scenario file holds it.
///
/// Serialised with the kind as a `kind` field beside the config's own fields,
/// every one optional (missing fields take their defaults). In JSON:
///
/// ```
/// use dlo_jacobian::{EstimatorConfig, EstimatorKind};
/// let cfg: EstimatorConfig =
///     serde_json::from_str(r#"{ "kind": "inverse-ls", "rcond": 1e-6 }"#).unwrap();
/// assert_eq!(cfg.kind(), EstimatorKind::InverseLs);
/// let est = cfg.build(4, 255)?;
/// assert_eq!(est.name(), "inverse-ls");
/// # Ok::<(), dlo_jacobian::JacobianError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum EstimatorConfig {
    /// [`InverseLeastSquares`].
    InverseLs(InverseLsConfig),
    /// [`ForwardLeastSquares`].
    ForwardLs(ForwardLsConfig),
    /// [`RecursiveLeastSquares`].
    Rls(RlsConfig),
    /// [`Broyden`].
    Broyden(BroydenConfig),
    /// [`RobustLeastSquares`].
    RobustLs(RobustLsConfig),
}

impl Default for EstimatorConfig {
    /// The thesis's estimator, [`InverseLeastSquares`], with its defaults.
    fn default() -> Self {
        Self::InverseLs(InverseLsConfig::default())
    }
}

impl EstimatorConfig {
    /// Which estimator this configures.
    pub fn kind(&self) -> EstimatorKind {
        match self {
            Self::InverseLs(_) => EstimatorKind::InverseLs,
            Self::ForwardLs(_) => EstimatorKind::ForwardLs,
            Self::Rls(_) => EstimatorKind::Rls,
            Self::Broyden(_) => EstimatorKind::Broyden,
            Self::RobustLs(_) => EstimatorKind::RobustLs,
        }
    }

    /// The per-DOF scales of `dr` in this configuration (`None`: unit scales), for
    /// callers that set them once for whichever estimator was chosen.
    pub fn scales_mut(&mut self) -> &mut Option<crate::DofScales> {
        match self {
            Self::InverseLs(c) => &mut c.scales,
            Self::ForwardLs(c) => &mut c.scales,
            Self::Rls(c) => &mut c.scales,
            Self::Broyden(c) => &mut c.scales,
            Self::RobustLs(c) => &mut c.scales,
        }
    }

    /// Checks the configuration for `m` DOF without building anything.
    ///
    /// # Errors
    /// The first field that breaks its rule.
    pub fn validate(&self, m: usize) -> Result<(), JacobianError> {
        match self {
            Self::InverseLs(c) => c.validate(m),
            Self::ForwardLs(c) => c.validate(m),
            Self::Rls(c) => c.validate(m),
            Self::Broyden(c) => c.validate(m),
            Self::RobustLs(c) => c.validate(m),
        }
    }

    /// Builds the estimator for `m` gripper DOF and `d` cable coordinates.
    ///
    /// # Errors
    /// A zero dimension or a config field that breaks its rule.
    pub fn build(&self, m: usize, d: usize) -> Result<Box<dyn Estimator>, JacobianError> {
        Ok(match self {
            Self::InverseLs(c) => Box::new(InverseLeastSquares::new(m, d, c.clone())?),
            Self::ForwardLs(c) => Box::new(ForwardLeastSquares::new(m, d, c.clone())?),
            Self::Rls(c) => Box::new(RecursiveLeastSquares::new(m, d, c.clone())?),
            Self::Broyden(c) => Box::new(Broyden::new(m, d, c.clone())?),
            Self::RobustLs(c) => Box::new(RobustLeastSquares::new(m, d, c.clone())?),
        })
    }
}
