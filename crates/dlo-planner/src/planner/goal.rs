//! The planner's goals: starting one (the initial fit), reaching one, and the checks
//! made before each decision (the adaptive window's cut, the stall test).

use dlo_jacobian::Estimator;
use tracing::info;

use super::{Command, Phase, Planner};
use crate::failure::{EstimatorStage, Failure};
use crate::trace::Event;
use crate::window::WindowRule;

impl Planner {
    /// Begins tracking `goal`; for the first goal this does the initial fit.
    pub(super) fn start_goal(&mut self, goal: usize, current: f64) -> Option<Failure> {
        if goal == 0 {
            if self.config.initial_paths.is_empty() {
                self.trace.events.push(Event::InitialMotionDone {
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
            self.since_refit = 0;
        }
        info!(
            goal,
            sample = self.samples_total,
            mse = current,
            eps = self.config.goals[goal].eps,
            "goal started"
        );
        self.trace.events.push(Event::GoalStarted {
            sample: self.samples_total,
            goal,
            mse: current,
        });
        self.goal_started = true;
        self.samples_in_goal = 0;
        self.decisions_in_goal = 0;
        self.stall_reference = current;
        self.stall_reference_sample = 0;
        self.best_mse = current;
        None
    }

    pub(super) fn goal_reached(&mut self, goal: usize, current: f64) -> Command {
        info!(
            goal,
            sample = self.samples_total,
            mse = current,
            samples_in_goal = self.samples_in_goal,
            decisions = self.decisions_in_goal,
            "goal reached"
        );
        self.trace.events.push(Event::GoalReached {
            sample: self.samples_total,
            goal,
            mse: current,
            samples_in_goal: self.samples_in_goal,
            decisions: self.decisions_in_goal,
        });
        if goal + 1 < self.config.goals.len() {
            self.phase = Phase::Tracking { goal: goal + 1 };
            self.goal_started = false;
        } else {
            info!(samples = self.samples_total, "all goals reached");
            self.trace.events.push(Event::Done {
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
        let to = rule.kept(from);
        if error <= rule.max_error || to >= from {
            return;
        }
        self.window.drop_oldest(from - to);
        info!(
            sample = self.samples_total,
            goal,
            prediction_error = error,
            from,
            to,
            "window cut"
        );
        self.trace.events.push(Event::WindowCut {
            sample: self.samples_total,
            goal,
            prediction_error: error,
            from,
            to,
        });
        let fit = self.estimator.refit_afresh(&self.window);
        self.fitted(fit, Some(goal), current).ok();
        self.since_refit = 0;
    }

    pub(super) fn stall_failure(&self, goal: usize, current: f64) -> Option<Failure> {
        let stall = self.config.stall?;
        let since = self.samples_in_goal - self.stall_reference_sample;
        (since >= stall.window).then(|| Failure::Stalled {
            goal,
            window: stall.window,
            min_relative_improvement: stall.min_relative_improvement,
            reference_mse: self.stall_reference,
            best_mse: self.best_mse,
            mse: current,
            eps: self.config.goals[goal].eps,
            samples_in_goal: self.samples_in_goal,
        })
    }
}
