//! The planner's learning: each executed move's sample into the window and the
//! model, the refit cadence of Algorithm 2, and what a fit changes (the shape
//! estimate's model, the trace).

use dlo_jacobian::{Estimator, JacobianError, record};
use nalgebra::DVector;
use tracing::{info, trace, warn};

use super::{Issued, Phase, Planner};
use crate::failure::{EstimatorStage, Failure};
use crate::observation::Observation;
use crate::shape::{SampleSource, UpdateStats};
use crate::trace::{Event, SampleRecord};
use crate::window::TravelWindow;

impl Planner {
    pub(super) fn record_sample(
        &mut self,
        obs: &Observation,
        estimate: &DVector<f64>,
        issued: Issued,
        goal: usize,
        current: f64,
        stats: UpdateStats,
    ) -> Result<(), Failure> {
        // A move is issued only after an observation, so `last` is set; the sample of
        // a move without one is skipped rather than invented.
        let Some((last_r, last_c)) = self.last.as_ref() else {
            return Ok(());
        };
        let dr = &obs.gripper - last_r;
        let commanded = self.scaled_norm_of(&issued.commanded);
        let observed = self.scaled_norm(&dr);
        let limit = self.config.jump_limit * self.config.sample_increment + commanded;
        if !(observed <= limit) {
            return Err(Failure::GripperJump {
                observed,
                commanded,
                limit,
                samples: self.samples_total,
            });
        }
        let dc = match (&self.last_observed, self.config.shape_filter.samples) {
            (Some((last_z, last_seen)), SampleSource::Observations) => {
                let mut dc = estimate - last_c;
                for i in 0..self.d / 3 {
                    if last_seen[i] && obs.is_visible(i) {
                        for k in 3 * i..3 * i + 3 {
                            dc[k] = obs.points[k] - last_z[k];
                        }
                    }
                }
                dc
            }
            _ => estimate - last_c,
        };
        let pushed = record(
            &mut self.window,
            &mut self.estimator,
            dr.as_slice(),
            dc.as_slice(),
        )
        .map_err(|e| self.estimator_failure(EstimatorStage::Observe, &e))?;
        self.travel.push_back(commanded);
        self.sync_travel();
        let tracking = matches!(self.phase, Phase::Tracking { .. });
        let index = self.samples_total;
        self.samples_total += 1;
        trace!(
            sample = index,
            goal,
            mse = current,
            window = pushed.len,
            evicted = pushed.evicted,
            "sample"
        );
        let (stage, observed_mse) = (self.stage(), self.observed_mse.unwrap_or(current));
        self.trace.push_sample(stage, current, || SampleRecord {
            index,
            stage,
            goal,
            mse: current,
            observed_mse,
            hidden: stats.missing,
            rejected: stats.rejected,
            commanded: issued.commanded,
            dr: dr.as_slice().to_vec(),
            r: obs.gripper.as_slice().to_vec(),
            clamped: issued.clamped,
            window_len: pushed.len,
            evicted: pushed.evicted,
        });
        if tracking {
            if let Some(watch) = self.watch.as_mut() {
                watch.add(&dr, &dc);
            }
            let rel = self
                .config
                .stall
                .map_or(0.0, |s| s.min_relative_improvement);
            self.progress.sample(current, rel);
            self.since_refit += 1;
            self.travel_since_refit += commanded;
            if self.refit_due() {
                self.reset_refit_clock();
                // A failed periodic fit keeps the previous model (recorded in the
                // trace); with no model at all, the next decision fails.
                self.refit(Some(goal), current).ok();
            }
        }
        Ok(())
    }

    /// Whether the periodic refit is due: `t_max` samples, or the travel rule's
    /// refit period, since the last fit.
    fn refit_due(&self) -> bool {
        let travelled = self.config.travel.is_some_and(|t| {
            let period = t.refit * self.config.step_bound;
            self.travel_since_refit >= period * (1.0 - TravelWindow::ROUNDING)
        });
        self.since_refit >= self.config.t_max || travelled
    }

    /// Starts the refit period over (after any fit).
    pub(super) fn reset_refit_clock(&mut self) {
        self.since_refit = 0;
        self.travel_since_refit = 0.0;
    }

    /// Drops the travel of samples no longer in the window (evicted or cut): the
    /// window and `travel` hold the same newest samples.
    pub(super) fn sync_travel(&mut self) {
        while self.travel.len() > self.window.len() {
            self.travel.pop_front();
        }
    }

    /// How many of the window's samples, newest first after the newest `skip`, add
    /// up to at most `step_bounds` step bounds of commanded travel (up to rounding).
    pub(super) fn newest_within(&mut self, skip: usize, step_bounds: f64) -> usize {
        self.sync_travel();
        let limit = step_bounds * self.config.step_bound * (1.0 + TravelWindow::ROUNDING);
        let mut sum = 0.0;
        self.travel
            .iter()
            .rev()
            .skip(skip)
            .take_while(|&&norm| {
                sum += norm;
                sum <= limit
            })
            .count()
    }

    /// Cuts the window to the travel rule's length ([`TravelWindow::window`] step
    /// bounds of the newest samples), before a fit: the window is read only then.
    fn apply_travel_window(&mut self) {
        let Some(rule) = self.config.travel else {
            return;
        };
        let kept = self.newest_within(0, rule.window);
        let len = self.window.len();
        let kept = kept.max(1).min(len);
        if kept < len {
            self.window.drop_oldest(len - kept);
            self.sync_travel();
        }
    }

    /// Fits the model on the window (cut to the travel rule's length first). `Err`
    /// only if it failed *and* no earlier model is left to use.
    pub(super) fn refit(&mut self, goal: Option<usize>, current: f64) -> Result<(), JacobianError> {
        self.apply_travel_window();
        let fit = self.estimator.refit(&self.window);
        self.fitted(fit, goal, current)
    }

    /// Takes a fit's result: the new model in use and recorded, or the failure
    /// recorded. `Err` only if it failed *and* no earlier model is left to use.
    pub(super) fn fitted(
        &mut self,
        fit: Result<dlo_jacobian::FitReport, JacobianError>,
        goal: Option<usize>,
        current: f64,
    ) -> Result<(), JacobianError> {
        match fit {
            Ok(report) => {
                self.update_prediction_model();
                if let Some(watch) = self.watch.as_mut() {
                    watch.clear();
                }
                info!(
                    sample = self.samples_total,
                    goal = ?goal,
                    mse = current,
                    window = self.window.len(),
                    rank = report.rank,
                    condition = report.condition_number,
                    residual_rms = report.residual_rms,
                    "model fitted"
                );
                self.trace.push_event(Event::Refit {
                    sample: self.samples_total,
                    goal,
                    mse: current,
                    report,
                    window_len: self.window.len(),
                });
                Ok(())
            }
            Err(e) => {
                let kept_previous = self.estimator.inverse().is_some();
                warn!(
                    sample = self.samples_total,
                    goal = ?goal,
                    error = %e,
                    kept_previous,
                    "model fit failed"
                );
                self.trace.push_event(Event::RefitFailed {
                    sample: self.samples_total,
                    goal,
                    error: e.to_string(),
                    kept_previous,
                });
                if kept_previous { Ok(()) } else { Err(e) }
            }
        }
    }

    /// The model's forward Jacobian: the estimator's own, or the pseudo-inverse of
    /// its `G`; `None` before any model.
    pub(super) fn forward_model(&self) -> Option<nalgebra::DMatrix<f64>> {
        match (self.estimator.forward(), self.estimator.inverse()) {
            (Some(a), _) => Some(a.clone()),
            (None, Some(g)) => g.clone().pseudo_inverse(1e-12).ok(),
            (None, None) => None,
        }
    }

    /// Gives the shape estimate the new model's forward Jacobian to predict with:
    /// the estimator's own, or the pseudo-inverse of its `G`.
    pub(super) fn update_prediction_model(&mut self) {
        if self.shape.is_none() || !self.config.shape_filter.is_active() {
            return;
        }
        if let (Some(a), Some(shape)) = (self.forward_model(), self.shape.as_mut()) {
            // A model with a non-finite entry is refused; the last one stays.
            shape.set_forward(a).ok();
        }
    }
}
