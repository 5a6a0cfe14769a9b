//! The planner's recovery from false fixed points ([`crate::Recovery`]): the
//! no-progress count, the probe of every DOF, and the local fit after it.

use dlo_jacobian::Estimator;
use nalgebra::DVector;
use tracing::info;

use super::decide::NEAR_GOAL;
use super::{Command, Planner};
use crate::observation::Observation;
use crate::recovery::{RecoveryAction, RecoveryReason};
use crate::trace::Event;

/// A probe under way: out along one DOF and back, DOF after DOF.
#[derive(Debug, Clone)]
pub(super) struct Probe {
    /// The absolute targets of the legs, in order.
    legs: Vec<DVector<f64>>,
    /// The leg being driven.
    leg: usize,
    /// Increments left of it.
    remaining: usize,
    /// Increments per leg.
    per_leg: usize,
    /// `samples_total` when the probe began.
    start_sample: usize,
    /// Why it was started.
    reason: RecoveryReason,
}

impl Planner {
    /// Counts a decision made at MSE `current` for the no-progress trigger, and
    /// starts a probe if [`crate::Recovery::patience`] decisions in a row brought no
    /// progress. Returns whether a probe was started.
    pub(super) fn check_progress(&mut self, goal: usize, obs: &Observation, current: f64) -> bool {
        let Some(rule) = self.config.recovery else {
            return false;
        };
        if current <= NEAR_GOAL * self.config.goals[goal].eps {
            // Near the threshold, held back by the goal test's margin for the
            // estimate's uncertainty or a tracker's noise floor: no fixed point.
            return false;
        }
        let best = self.progress.recovery_best;
        let previous = self.progress.last_decision_mse;
        self.progress.recovery_best = best.min(current);
        self.progress.last_decision_mse = current;
        // Diverging: far above the lowest MSE at two decisions in a row and still
        // rising (a cable that snaps around a peg jumps once, then comes down).
        if let Some(factor) = rule.diverge
            && current > factor * best
            && previous > factor * best
            && current >= previous
        {
            let reason = RecoveryReason::Diverged { best_mse: best };
            return self.start_probe(goal, obs, current, reason);
        }
        let Some(patience) = rule.patience else {
            return false;
        };
        let p = &mut self.progress;
        if current < p.recovery_reference * (1.0 - rule.min_relative_improvement) {
            p.recovery_reference = current;
            p.without_progress = 0;
            return false;
        }
        if p.last_norm >= rule.short * self.config.step_bound {
            // A full step without progress: an oscillation or noise, not a collapse.
            p.without_progress = 0;
            return false;
        }
        p.without_progress += 1;
        if p.without_progress < patience {
            return false;
        }
        let reason = RecoveryReason::NoProgress {
            decisions: p.without_progress,
            reference_mse: p.recovery_reference,
        };
        self.start_probe(goal, obs, current, reason)
    }

    /// Fits the window again because of a zero step (free in samples), if samples
    /// came in since the last fit and the goal's recoveries are not spent. Returns
    /// whether it did.
    pub(super) fn zero_step_refit(&mut self, goal: usize, current: f64, norm: f64) -> bool {
        let budget = self.config.recovery.map_or(usize::MAX, |r| r.max_per_goal);
        if !self.config.refit_on_zero_step
            || self.since_refit == 0
            || self.progress.zero_step_refits >= budget
        {
            return false;
        }
        self.progress.zero_step_refits += 1;
        info!(
            goal,
            sample = self.samples_total,
            mse = current,
            "zero step: fitting the model again"
        );
        self.push_recovery(
            goal,
            current,
            RecoveryReason::ZeroStep { norm },
            RecoveryAction::Refit,
        );
        self.reset_refit_clock();
        self.refit(Some(goal), current).ok();
        true
    }

    /// Plans a probe from the observed configuration, for `reason`. Returns whether
    /// one was started: not without a recovery rule, once the goal's probes are
    /// spent, or when no DOF can be probed within the limits and constraints.
    pub(super) fn start_probe(
        &mut self,
        goal: usize,
        obs: &Observation,
        current: f64,
        reason: RecoveryReason,
    ) -> bool {
        let Some(rule) = self.config.recovery else {
            return false;
        };
        // Within the threshold only the goal test's margin holds the goal back.
        if self.progress.probes >= rule.max_per_goal || current <= self.config.goals[goal].eps {
            return false;
        }
        let amplitude = rule.probe * self.config.step_bound;
        let r = &obs.gripper;
        let mut legs = Vec::new();
        for j in 0..self.m {
            if let Some(out) = self.probe_offset(j, amplitude * self.scales[j], obs) {
                let mut target = r.clone();
                target[j] += out;
                legs.push(target);
                legs.push(r.clone());
            }
        }
        if legs.is_empty() {
            return false;
        }
        let per_leg = ((amplitude / self.config.sample_increment).ceil() as usize).max(1);
        self.progress.probes += 1;
        let action = RecoveryAction::Probe {
            dofs: legs.len() / 2,
            samples: legs.len() * per_leg,
            count: self.progress.probes,
        };
        info!(
            goal,
            sample = self.samples_total,
            mse = current,
            ?reason,
            ?action,
            "recovery: probe"
        );
        self.push_recovery(goal, current, reason, action);
        self.decision = None;
        self.probe = Some(Probe {
            legs,
            leg: 0,
            remaining: per_leg,
            per_leg,
            start_sample: self.samples_total,
            reason,
        });
        true
    }

    /// The signed offset that probes DOF `j` by `amplitude` (absolute units) from
    /// the observed configuration: outwards unless that leaves the DOF's limits, and
    /// `None` if both ways leave them, break one of the observation's rows, or close
    /// more than half of a tracking point's gap to an obstacle as the model predicts.
    fn probe_offset(&self, j: usize, amplitude: f64, obs: &Observation) -> Option<f64> {
        let r = obs.gripper[j];
        let within = |v: f64| {
            self.config
                .limits
                .get(j)
                .copied()
                .flatten()
                .is_none_or(|l| (l.min..=l.max).contains(&v))
        };
        let keeps_rows = |dr: f64| {
            obs.constraints
                .as_ref()
                .is_none_or(|c| c.rows.iter().all(|row| row.a[j] * dr <= row.b.max(0.0)))
        };
        let forward = self.forward_model();
        let keeps_gaps = |dr: f64| {
            let (Some(c), Some(a)) = (obs.constraints.as_ref(), forward.as_ref()) else {
                return true;
            };
            c.points.iter().all(|p| {
                let closing: f64 = (0..3)
                    .map(|k| p.normal[k] * a[(3 * p.point + k, j)] * dr)
                    .sum();
                p.gap + closing >= 0.5 * p.gap
            })
        };
        [amplitude, -amplitude]
            .into_iter()
            .find(|&out| within(r + out) && keeps_rows(out) && keeps_gaps(out))
    }

    /// The next increment of the probe under way from the observed `r`, or (`None`)
    /// the probe finished: its local fit done, a decision to be made.
    pub(super) fn continue_probe(
        &mut self,
        goal: usize,
        r: &DVector<f64>,
        current: f64,
    ) -> Option<Command> {
        let mut probe = self.probe.take()?;
        if probe.remaining == 0 && probe.leg + 1 < probe.legs.len() {
            probe.leg += 1;
            probe.remaining = probe.per_leg;
        }
        if probe.remaining > 0 {
            let mut inc = (&probe.legs[probe.leg] - r) / probe.remaining as f64;
            probe.remaining -= 1;
            let norm = self.scaled_norm(&inc);
            if norm > self.config.sample_increment {
                inc *= self.config.sample_increment / norm;
            }
            self.probe = Some(probe);
            return Some(self.emit(inc, r, current, Vec::new()));
        }
        self.local_fit(
            goal,
            current,
            probe.reason,
            self.samples_total - probe.start_sample,
        );
        None
    }

    /// After a probe of `probe_samples` samples: cuts the window to them and the
    /// samples of the last `local_travel` step bounds before them, and fits afresh.
    fn local_fit(
        &mut self,
        goal: usize,
        current: f64,
        reason: RecoveryReason,
        probe_samples: usize,
    ) {
        let local = self.config.recovery.map_or(0.0, |r| r.local_travel);
        let kept = self.newest_within(probe_samples, local);
        let from = self.window.len();
        let to = (probe_samples + kept).min(from);
        self.window.drop_oldest(from - to);
        self.sync_travel();
        info!(
            goal,
            sample = self.samples_total,
            mse = current,
            from,
            to,
            "recovery: local fit"
        );
        self.push_recovery(goal, current, reason, RecoveryAction::LocalFit { from, to });
        let fit = self.estimator.refit_afresh(&self.window);
        self.fitted(fit, Some(goal), current).ok();
        self.reset_refit_clock();
        // The local model is judged afresh: the next decision sets the references.
        self.progress.recovery_reference = f64::INFINITY;
        self.progress.recovery_best = f64::INFINITY;
        self.progress.last_decision_mse = f64::INFINITY;
        self.progress.without_progress = 0;
    }

    fn push_recovery(
        &mut self,
        goal: usize,
        mse: f64,
        reason: RecoveryReason,
        action: RecoveryAction,
    ) {
        self.trace.push_event(Event::Recovery {
            sample: self.samples_total,
            goal,
            mse,
            reason,
            action,
        });
    }
}
