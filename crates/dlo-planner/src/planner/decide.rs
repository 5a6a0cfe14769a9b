//! The planner's control decision: the model's proposal (eq. 2.11) bounded by the
//! thesis's law (eq. 2.12) or by the constrained programme, queued as increments.

use dlo_jacobian::Estimator;
use nalgebra::DVector;
use tracing::debug;

use super::{Decision, Planner};
use crate::config::PlannerConfig;
use crate::decision::{
    BLOCKED_RELATIVE, ConstrainedDecision, DecisionError, DecisionProblem, DecisionRule,
};
use crate::failure::{EstimatorStage, Failure};
use crate::observation::Observation;
use crate::recovery::RecoveryReason;
use crate::trace::Event;

/// Within this many times its threshold a goal is near: only a vanishing proposal is
/// a zero step there (it still starts a probe above the threshold), and neither the
/// no-progress nor the divergence trigger fires. Measured: with 1 (the threshold
/// itself), Task C with 0.5 mm of noise, 2 % outliers and 5 % hidden points failed
/// 4 of 10 seeds, one at MSE 1.51 against 1.5, where the thesis's tiny steps get
/// there.
pub(super) const NEAR_GOAL: f64 = 2.0;

impl Planner {
    /// Computes the next control decision (eq. 2.11 and 2.12) and queues its increments.
    pub(super) fn decide(
        &mut self,
        goal: usize,
        obs: &Observation,
        estimate: &DVector<f64>,
        current: f64,
    ) -> Result<(), Failure> {
        let target = DVector::from_column_slice(&self.config.goals[goal].points);
        // The cable state the decision is planned from: the shape estimate.
        let state = estimate;
        self.estimator.update_geometry(state.as_slice());
        let dc = target - state;
        let mut proposal = self
            .estimator
            .propose(dc.as_slice())
            .map_err(|e| self.estimator_failure(EstimatorStage::Propose, &e))?;
        // Near the threshold (the goal test held back by the estimate's uncertainty,
        // the last of the error at a tracker's noise floor) a short step is no fixed
        // point: only a vanishing one is a zero step there.
        let zero = if current > NEAR_GOAL * self.config.goals[goal].eps {
            self.config.zero_step * self.zero_step_reference(&dc)
        } else {
            PlannerConfig::THESIS_ZERO_STEP * self.config.step_bound
        };
        if let Some(dr) = &proposal
            && self.scaled_norm(dr) <= zero
            && self.zero_step_refit(goal, current, self.scaled_norm(dr))
        {
            // A stale model's stationary point: decide with the window fitted again.
            proposal = self
                .estimator
                .propose(dc.as_slice())
                .map_err(|e| self.estimator_failure(EstimatorStage::Propose, &e))?;
        }
        let Some(dr) = proposal else {
            return Err(
                self.estimator_failure(EstimatorStage::Propose, &"no model has been fitted")
            );
        };
        if let Some((i, v)) = dr.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(self.estimator_failure(
                EstimatorStage::Propose,
                &format!("non-finite proposal: dr[{i}] = {v}"),
            ));
        }
        let proposed_norm = self.scaled_norm(&dr);
        // `dr` is finite, so the norm is not NaN.
        if proposed_norm <= zero {
            let reason = RecoveryReason::ZeroStep {
                norm: proposed_norm,
            };
            if self.start_probe(goal, obs, current, reason) {
                return Ok(());
            }
            return Err(Failure::ZeroStep {
                goal,
                norm: proposed_norm,
                mse: current,
                eps: self.config.goals[goal].eps,
            });
        }
        let (mut dr, norm) = match &self.config.decision {
            DecisionRule::Unconstrained => self.bound_unconstrained(dr, proposed_norm),
            DecisionRule::Constrained(settings) => {
                let settings = *settings;
                self.bound_constrained(&settings, goal, obs, &dc, &dr, proposed_norm, current)?
            }
        };
        self.progress.last_norm = norm;
        let increments = ((norm / self.config.sample_increment).ceil() as usize).max(1);
        dr /= increments as f64;
        self.progress.decisions += 1;
        debug!(
            goal,
            sample = self.samples_total,
            mse = current,
            proposed_norm,
            norm,
            increments,
            "decision"
        );
        self.trace.push_event(Event::Decision {
            sample: self.samples_total,
            goal,
            mse: current,
            proposed_norm,
            norm,
            increments,
        });
        self.decision = Some(Decision {
            increment: dr,
            remaining: increments,
        });
        Ok(())
    }

    /// What a zero step is measured against: the step bound, or the longest step the
    /// model could propose for the error `dc` if it were all in the model's range
    /// (`‖S⁻¹ G‖_F ‖dc‖`, scaled), when that is shorter: near a goal with a fine
    /// threshold a short step is the right one.
    fn zero_step_reference(&self, dc: &DVector<f64>) -> f64 {
        let u = self.config.step_bound;
        let Some(g) = self.estimator.inverse() else {
            return u;
        };
        let gain = g
            .row_iter()
            .zip(&self.scales)
            .map(|(row, s)| row.norm_squared() / (s * s))
            .sum::<f64>()
            .sqrt();
        let longest = gain * dc.norm();
        if longest.is_finite() {
            u.min(longest)
        } else {
            u
        }
    }

    /// The thesis's bound (eq. 2.12): scaled down to norm `u`, or up to the minimum
    /// step if one is set. Returns the decision and its (scaled) norm.
    fn bound_unconstrained(&self, mut dr: DVector<f64>, proposed_norm: f64) -> (DVector<f64>, f64) {
        let u = self.config.step_bound;
        let mut norm = proposed_norm;
        if norm > u {
            dr *= u / norm;
            norm = u;
        } else if let Some(min) = self.config.min_step
            && norm < min
        {
            dr *= min / norm;
            norm = min;
        }
        (dr, norm)
    }

    /// The constrained decision ([`DecisionRule::Constrained`]); records the active
    /// constraints in the trace.
    fn bound_constrained(
        &mut self,
        settings: &ConstrainedDecision,
        goal: usize,
        obs: &Observation,
        error: &DVector<f64>,
        proposal: &DVector<f64>,
        proposed_norm: f64,
        current: f64,
    ) -> Result<(DVector<f64>, f64), Failure> {
        let problem = DecisionProblem {
            proposal,
            error,
            r: &obs.gripper,
            scales: &self.scales,
            step_bound: self.config.step_bound,
            min_step: self.config.min_step,
            limits: &self.config.limits,
            constraints: obs.constraints.as_ref(),
            estimator: &self.estimator,
        };
        let bounded = settings
            .decide_with(&problem, &mut self.decision_cache)
            .map_err(|e| match e {
                DecisionError::Infeasible(binding) => Failure::Infeasible {
                    goal,
                    binding,
                    mse: current,
                },
                DecisionError::Solver { status, iterations } => Failure::DecisionSolver {
                    goal,
                    status,
                    iterations,
                    mse: current,
                },
            })?;
        let norm = self.scaled_norm(&bounded.dr);
        // Blocked: the constraints cut the step to a sliver of the thesis's step.
        if !(norm > BLOCKED_RELATIVE * proposed_norm.min(self.config.step_bound)) {
            return Err(Failure::Blocked {
                goal,
                proposed_norm,
                norm,
                active: bounded.active,
                mse: current,
            });
        }
        if !bounded.active.is_empty() {
            debug!(goal, sample = self.samples_total, active = ?bounded.active, "constrained decision");
        }
        self.trace.push_event(Event::ConstrainedDecision {
            sample: self.samples_total,
            goal,
            rows: bounded.rows,
            active: bounded.active,
            iterations: bounded.iterations,
            shape_objective: bounded.shape_objective,
        });
        Ok((bounded.dr, norm))
    }
}
