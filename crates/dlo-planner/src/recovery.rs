//! The recovery from false fixed points: what triggers it, what it does, and its
//! settings ([`PlannerConfig::recovery`](crate::PlannerConfig::recovery)).
//!
//! A local model fitted on samples from far-apart poses can give `G e ≈ 0` while the
//! goal is far: it still predicts local motion, but the error `e` lies where its
//! average over the window's poses says the grippers have no effect. The thesis's
//! law then commands ever smaller decisions, each a full plant move and settle, and
//! refitting the same window changes nothing. The planner detects this in two ways:
//!
//! - **a zero step**: the proposal's (scaled) norm is at most
//!   [`PlannerConfig::zero_step`](crate::PlannerConfig::zero_step) times the step
//!   bound `u` ([`RecoveryReason::ZeroStep`]);
//! - **no progress** (off by default): [`Recovery::patience`] short decisions (below
//!   [`Recovery::short`] of the step bound) in a row have not lowered the goal's MSE
//!   by [`Recovery::min_relative_improvement`] ([`RecoveryReason::NoProgress`]).
//!
//! - **divergence**: two decisions in a row are made at more than
//!   [`Recovery::diverge`] times the lowest MSE since the goal started or the last
//!   probe, and the MSE is still rising ([`RecoveryReason::Diverged`]): the model
//!   drives the cable away.
//!
//! Near a goal (an MSE within twice its threshold) only a vanishing proposal is a zero
//! step, and neither of the other two fires: what is left there is mostly the goal
//! test's margin for the estimate's uncertainty or a tracker's noise floor, not a
//! fixed point. Within the threshold itself nothing starts a probe.
//!
//! It then finds a way down instead of refitting the same window:
//!
//! 1. **A probe** ([`RecoveryAction::Probe`]): a small motion of each DOF in turn,
//!    out by [`Recovery::probe`] step bounds and back, so that the samples excite
//!    every direction at the grippers' current pose. A DOF whose probe would leave
//!    its limits goes the other way; one whose probe breaks one of the observation's
//!    linear constraints in both directions is not probed.
//! 2. **A local fit** ([`RecoveryAction::LocalFit`]): the window is cut to the probe's
//!    samples and those of the last [`Recovery::local_travel`] step bounds of travel
//!    before it, and the model is fitted afresh on them
//!    ([`Estimator::refit_afresh`](dlo_jacobian::Estimator::refit_afresh)). With an
//!    inverse model this is the plant's own Gauss–Newton step at this pose: the
//!    probe's `dC = A dR` with `dR` of full rank gives `G = A⁺`. The window then
//!    grows again from there.
//!
//! A zero step first refits the window once if samples came in since the last fit
//! ([`RecoveryAction::Refit`], free in samples: the thesis's stale model between two
//! periodic refits). Every recovery is an [`Event::Recovery`](crate::Event::Recovery)
//! with its reason. At most [`Recovery::max_per_goal`] probes are made per goal;
//! after that a zero step ends the run with
//! [`Failure::ZeroStep`](crate::Failure::ZeroStep) and a plateau with the stall test,
//! so refits per goal stay bounded.

use serde::{Deserialize, Serialize};

/// Settings of the recovery from false fixed points (see the module documentation).
///
/// ```
/// use dlo_planner::Recovery;
///
/// let recovery = Recovery::default();
/// assert_eq!(recovery.patience, None); // the zero step alone starts a probe
/// assert_eq!(recovery.probe, 0.2); // step bounds: 1 mm with u = 5 mm
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Recovery {
    /// Short decisions in a row without progress that trigger a probe (at least 1),
    /// or `None` for no such trigger. Default `None`: on the shipped tasks a
    /// tracker's noise makes plateaus of short decisions near the goals, where the
    /// probe's local fit, on a few noisy samples, did worse than the window (Task C
    /// at 1 mm of noise: 2 of 10 seeds with 4, 10 of 10 without); the zero step alone
    /// catches the false fixed points of the foreign plants.
    pub patience: Option<usize>,
    /// The relative MSE decrease that counts as progress, in `[0, 1)`. Default 0.01.
    pub min_relative_improvement: f64,
    /// A decision counts towards the patience only if it was shorter than this
    /// fraction of the step bound (finite, in `(0, 1]`): full steps without progress
    /// are an oscillation (the stall test's), not a collapse, and a tracker's noise
    /// makes plateaus of them. Default 0.5.
    pub short: f64,
    /// The probe's amplitude per DOF, in step bounds (scaled norm; finite, in
    /// `(0, 1]`). Default 0.2.
    pub probe: f64,
    /// Travel before the probe whose samples the local fit keeps, in step bounds
    /// (finite, `>= 0`). Default 2.
    pub local_travel: f64,
    /// Most probes per goal (at least 1). Default 8.
    pub max_per_goal: usize,
    /// Two decisions in a row made at more than this many times the lowest MSE since
    /// the goal started (or since the last probe), the second no lower than the first,
    /// trigger a probe: the model drives the cable away from the goal (finite, > 1),
    /// or `None` for no such trigger. A single jump (a cable that snaps around a peg
    /// and then comes down) does not. Default `Some(4.0)`.
    pub diverge: Option<f64>,
}

impl Default for Recovery {
    fn default() -> Self {
        Self {
            patience: None,
            min_relative_improvement: 0.01,
            short: 0.5,
            probe: 0.2,
            local_travel: 2.0,
            max_per_goal: 8,
            diverge: Some(4.0),
        }
    }
}

impl Recovery {
    /// The first rule this breaks, as `(field, value, rule)`.
    pub(crate) fn check(&self) -> Option<(&'static str, String, &'static str)> {
        if self.patience == Some(0) {
            return Some(("recovery.patience", "0".into(), "must be at least 1"));
        }
        let r = self.min_relative_improvement;
        if !(r.is_finite() && (0.0..1.0).contains(&r)) {
            return Some((
                "recovery.min_relative_improvement",
                r.to_string(),
                "must lie in [0, 1)",
            ));
        }
        if !(self.short.is_finite() && self.short > 0.0 && self.short <= 1.0) {
            return Some((
                "recovery.short",
                self.short.to_string(),
                "must lie in (0, 1]",
            ));
        }
        if !(self.probe.is_finite() && self.probe > 0.0 && self.probe <= 1.0) {
            return Some((
                "recovery.probe",
                self.probe.to_string(),
                "must lie in (0, 1] (step bounds)",
            ));
        }
        if !(self.local_travel.is_finite() && self.local_travel >= 0.0) {
            return Some((
                "recovery.local_travel",
                self.local_travel.to_string(),
                "must be finite and >= 0 (step bounds)",
            ));
        }
        if let Some(f) = self.diverge
            && !(f.is_finite() && f > 1.0)
        {
            return Some(("recovery.diverge", f.to_string(), "must be finite and > 1"));
        }
        if self.max_per_goal == 0 {
            return Some(("recovery.max_per_goal", "0".into(), "must be at least 1"));
        }
        None
    }
}

/// Why the planner started a recovery ([`Event::Recovery`](crate::Event::Recovery)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RecoveryReason {
    /// The model's proposal was a zero step.
    ZeroStep {
        /// Its (scaled) norm.
        norm: f64,
    },
    /// The MSE rose far above its lowest since the goal started or the last probe.
    Diverged {
        /// That lowest MSE.
        best_mse: f64,
    },
    /// No progress over the last decisions.
    NoProgress {
        /// Decisions in a row without progress.
        decisions: usize,
        /// The MSE they failed to improve on.
        reference_mse: f64,
    },
}

/// What a recovery did ([`Event::Recovery`](crate::Event::Recovery)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RecoveryAction {
    /// The model was fitted again on the window (a
    /// [`Refit`](crate::Event::Refit) or [`RefitFailed`](crate::Event::RefitFailed)
    /// follows).
    Refit,
    /// A probe began.
    Probe {
        /// DOF probed (those whose probe breaks a constraint both ways are left out).
        dofs: usize,
        /// Samples it is driven in.
        samples: usize,
        /// Probes made for this goal, this one included.
        count: usize,
    },
    /// The probe ended: the window was cut to its local samples and the model fitted
    /// afresh on them (a [`Refit`](crate::Event::Refit) or
    /// [`RefitFailed`](crate::Event::RefitFailed) follows).
    LocalFit {
        /// Samples in the window before the cut.
        from: usize,
        /// Samples in it after.
        to: usize,
    },
}
