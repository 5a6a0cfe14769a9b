//! The planner's goals: starting one (the initial fit), reaching one, and the checks
//! made before each decision (the adaptive window's cut, the stall test).

use dlo_jacobian::Estimator;
use tracing::info;

use super::{Command, Phase, Planner};

/// Where the tracked goal stands: whether it was started, what it has cost and the
/// stall test's reference.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct GoalProgress {
    /// Whether [`Planner::start_goal`] ran for it.
    pub(super) started: bool,
    /// Samples executed while tracking it.
    pub(super) samples: usize,
    /// Control decisions made for it.
    pub(super) decisions: usize,
    /// The MSE the stall test measures improvement against.
    pub(super) stall_reference: f64,
    /// `samples` when that reference was set.
    pub(super) stall_reference_sample: usize,
    /// The lowest MSE seen on it.
    pub(super) best_mse: f64,
    /// The MSE the recovery's no-progress count measures decisions against.
    pub(super) recovery_reference: f64,
    /// Decisions in a row that did not improve on `recovery_reference`.
    pub(super) without_progress: usize,
    /// Probes made for it.
    pub(super) probes: usize,
    /// Refits made for it because of a zero step.
    pub(super) zero_step_refits: usize,
    /// The (scaled) norm of its last decision; infinite before the first.
    pub(super) last_norm: f64,
    /// The lowest MSE at a decision since it started or since the last probe.
    pub(super) recovery_best: f64,
    /// The MSE at its last decision since it started or the last probe (infinite
    /// before).
    pub(super) last_decision_mse: f64,
}

impl Default for GoalProgress {
    /// A goal not started yet.
    fn default() -> Self {
        Self {
            started: false,
            samples: 0,
            decisions: 0,
            stall_reference: f64::INFINITY,
            stall_reference_sample: 0,
            best_mse: f64::INFINITY,
            recovery_reference: f64::INFINITY,
            without_progress: 0,
            probes: 0,
            zero_step_refits: 0,
            last_norm: f64::INFINITY,
            recovery_best: f64::INFINITY,
            last_decision_mse: f64::INFINITY,
        }
    }
}

impl GoalProgress {
    /// A goal started at MSE `current`.
    fn started_at(current: f64) -> Self {
        Self {
            started: true,
            stall_reference: current,
            best_mse: current,
            ..Self::default()
        }
    }

    /// Counts a sample that left the MSE at `current`: an improvement by more than
    /// the relative `min_improvement` on the reference becomes the new reference.
    pub(super) fn sample(&mut self, current: f64, min_improvement: f64) {
        self.samples += 1;
        self.best_mse = self.best_mse.min(current);
        if current < self.stall_reference * (1.0 - min_improvement) {
            self.stall_reference = current;
            self.stall_reference_sample = self.samples;
        }
    }
}
use crate::failure::{EstimatorStage, Failure};
use crate::trace::Event;
use crate::window::WindowRule;

impl Planner {
    /// Begins tracking `goal`; for the first goal this does the initial fit.
    pub(super) fn start_goal(&mut self, goal: usize, current: f64) -> Option<Failure> {
        if goal == 0 {
            if self.config.initial_paths.is_empty() {
                self.trace.push_event(Event::InitialMotionDone {
                    sample: self.samples_total,
                    mse: current,
                });
            }
            if let Err(e) = self.refit(None, current) {
                return Some(self.estimator_failure(EstimatorStage::InitialFit, &e));
            }
            if self.config.prior.is_some() {
                // The prior may be the model now, without a fit having succeeded.
                self.update_prediction_model();
            }
            self.reset_refit_clock();
        }
        info!(
            goal,
            sample = self.samples_total,
            mse = current,
            eps = self.config.goals[goal].eps,
            "goal started"
        );
        self.trace.push_event(Event::GoalStarted {
            sample: self.samples_total,
            goal,
            mse: current,
        });
        self.progress = GoalProgress::started_at(current);
        None
    }

    pub(super) fn goal_reached(&mut self, goal: usize, current: f64) -> Command {
        info!(
            goal,
            sample = self.samples_total,
            mse = current,
            samples_in_goal = self.progress.samples,
            decisions = self.progress.decisions,
            "goal reached"
        );
        self.trace.push_event(Event::GoalReached {
            sample: self.samples_total,
            goal,
            mse: current,
            samples_in_goal: self.progress.samples,
            decisions: self.progress.decisions,
        });
        if goal + 1 < self.config.goals.len() {
            self.phase = Phase::Tracking { goal: goal + 1 };
            self.progress = GoalProgress::default();
        } else {
            info!(samples = self.samples_total, "all goals reached");
            self.trace.push_event(Event::Done {
                sample: self.samples_total,
            });
            self.phase = Phase::Done;
        }
        Command::GoalReached { goal, mse: current }
    }

    /// The adaptive window's check before a decision ([`WindowRule::Adaptive`]): if
    /// the model mispredicted the motion since its fit or the last check, drop the
    /// oldest samples and fit afresh on the rest (a failed fit keeps the model).
    pub(super) fn adapt_window(&mut self, goal: usize, current: f64) {
        let (WindowRule::Adaptive(rule), Some(watch)) = (self.config.window, self.watch.as_mut())
        else {
            return;
        };
        let Some(error) = watch.verdict(&self.estimator, &self.scales, self.config.step_bound)
        else {
            return;
        };
        let from = self.window.len();
        let to = rule.kept(from, self.config.n_max);
        if error <= rule.max_error || to >= from {
            return;
        }
        self.window.drop_oldest(from - to);
        self.sync_travel();
        info!(
            sample = self.samples_total,
            goal,
            prediction_error = error,
            from,
            to,
            "window cut"
        );
        self.trace.push_event(Event::WindowCut {
            sample: self.samples_total,
            goal,
            prediction_error: error,
            from,
            to,
        });
        let fit = self.estimator.refit_afresh(&self.window);
        self.fitted(fit, Some(goal), current).ok();
        self.reset_refit_clock();
    }

    pub(super) fn stall_failure(&self, goal: usize, current: f64) -> Option<Failure> {
        let stall = self.config.stall?;
        let p = &self.progress;
        let since = p.samples - p.stall_reference_sample;
        (since >= stall.window).then(|| Failure::Stalled {
            goal,
            window: stall.window,
            min_relative_improvement: stall.min_relative_improvement,
            reference_mse: p.stall_reference,
            best_mse: p.best_mse,
            mse: current,
            eps: self.config.goals[goal].eps,
            samples_in_goal: p.samples,
        })
    }
}
