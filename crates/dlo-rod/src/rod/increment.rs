//! The increment loop: a solve drives the grippers to their poses in increments, each
//! predicted (`predict.rs`) and solved by Newton's method (`newton.rs`), and is repeated with
//! finer increments when one fails, the rod left as it was if none succeeds.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use tracing::debug;

use super::{End, Rod, SolveReport};
use crate::energy::{base_frames, gravity_energy_abs};
use crate::error::{FailureReason, SolveError};
#[cfg(doc)]
use crate::params::SolverSettings;
#[cfg(doc)]
use crate::term::SolverHooks;

/// Interpolates between two poses: linear in translation, along the shortest arc in rotation.
fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let t = a.translation.vector * (1.0 - s) + b.translation.vector * s;
    let rel = a.rotation.inverse() * b.rotation;
    let r = match rel.axis_angle() {
        Some((axis, angle)) => a.rotation * UnitQuaternion::from_axis_angle(&axis, angle * s),
        None => a.rotation,
    };
    Isometry3::from_parts(Translation3::from(t), r)
}

impl Rod {
    /// Moves the grippers to `targets` (clamping any listed end that was free) and solves for the
    /// quasi-static equilibrium reached from the current state. Ends not listed keep their clamp
    /// (or stay free). Equivalent to [`Rod::clamp`] for each target and then [`Rod::equilibrate`],
    /// but atomic: on error the rod (state and clamps) is exactly as before the call.
    ///
    /// # Errors
    /// [`SolveError::Pose`] for rejected poses, [`SolveError::NotConverged`] if Newton's method
    /// fails in some increment.
    pub fn solve_to(
        &mut self,
        targets: &[(End, Isometry3<f64>)],
    ) -> Result<SolveReport, SolveError> {
        let mut clamps = self.clamps;
        for (end, pose) in targets {
            clamps[end.index()] = Some(*pose);
        }
        self.check_clamps(&clamps)?;
        let saved = self.clamps;
        self.clamps = clamps;
        let r = self.equilibrate();
        if r.is_err() {
            self.clamps = saved;
        }
        r
    }

    /// Solves for the quasi-static equilibrium with the current clamps, driving each clamped end
    /// from its current end frame to its clamp pose in increments of at most
    /// `max_increment_translation_rel * L` and `max_increment_rotation` (rotation along the
    /// shortest arc). Each increment is solved by Newton's method from the previous one.
    ///
    /// An attempt that does not converge is repeated from the start with 4 times as many
    /// increments, up to [`SolverSettings::max_refinements`] times; the report's
    /// `increments` tells how many the successful attempt used.
    ///
    /// With lagged terms ([`SolverHooks::lagged_term`]: friction) each increment is solved
    /// again with the terms rebuilt at its solution until their lagged values settle; an
    /// increment whose values do not is refined as one that does not converge.
    ///
    /// # Errors
    /// [`SolveError::NotConverged`] or [`SolveError::LagNotConverged`] (that of the last
    /// attempt); the rod is then exactly as before the call.
    pub fn equilibrate(&mut self) -> Result<SolveReport, SolveError> {
        self.ws.budget = self.settings.max_total_iterations;
        self.ws.backup.copy_from(&self.state);
        // The lagged terms (friction) of the last increment are part of the state's energy.
        let lagged = self.lagged.clone();
        let quad_c = self.ws.quad_c;
        let (mut min_increments, mut refinements, mut failed_with) = (1, 0, 0);
        loop {
            let r = self.equilibrate_inner(min_increments);
            let Err(e) = r else {
                return r;
            };
            self.ws.quad_c = quad_c;
            self.state.copy_from(&self.ws.backup);
            self.ws.tangent_valid = false;
            self.ws.factor_ok = false;
            match e {
                // (No gripper moves, or no finer increments: trying again would repeat it.)
                SolveError::NotConverged { increments, .. }
                | SolveError::LagNotConverged { increments, .. }
                    if refinements < self.settings.max_refinements
                        && increments > failed_with
                        && self.ws.budget > 0 =>
                {
                    failed_with = increments;
                    refinements += 1;
                    min_increments = increments.saturating_mul(4);
                    debug!(%e, increments = min_increments, "solve failed: again with finer increments");
                }
                e => {
                    self.lagged = lagged;
                    return Err(e);
                }
            }
        }
    }

    fn equilibrate_inner(&mut self, min_increments: usize) -> Result<SolveReport, SolveError> {
        let starts = [
            self.clamps[0].map(|_| self.end_pose(End::Start)),
            self.clamps[1].map(|_| self.end_pose(End::End)),
        ];
        let max_t = self.settings.max_increment_translation_rel * self.params.length;
        let max_r = self.settings.max_increment_rotation;
        let mut n_inc = 1usize;
        for k in 0..2 {
            if let (Some(a), Some(b)) = (&starts[k], &self.clamps[k]) {
                let d = (b.translation.vector - a.translation.vector).norm();
                let phi = a.rotation.angle_to(&b.rotation);
                let need = ((d / max_t).ceil().max((phi / max_r).ceil())) as usize;
                n_inc = n_inc.max(need);
                if need > 0 {
                    // Finer increments only where a gripper moves.
                    n_inc = n_inc.max(min_increments);
                }
            }
        }
        self.set_fixed();
        self.ws.reused_count = 0;
        let mut prev = starts;
        let mut total_iter = 0;
        let mut max_iter = 0;
        let mut last = (0.0, 0.0);
        let mut tol_used = (self.force_tolerance(), self.moment_tolerance());
        for k in 1..=n_inc {
            let s = k as f64 / n_inc as f64;
            let mut next = [None, None];
            for c in 0..2 {
                if let (Some(a), Some(b)) = (&starts[c], &self.clamps[c]) {
                    next[c] = Some(if k == n_inc { *b } else { interpolate(a, b, s) });
                }
            }
            self.begin_lag();
            let e_pred = self
                .apply_increment(&prev, &next)
                .map_err(|reason| self.not_converged(k, n_inc, 0, reason, (f64::NAN, f64::NAN)))?;
            let (it, res) = self.newton(k, n_inc, e_pred).inspect_err(|e| {
                if let SolveError::NotConverged { iterations, .. } = e {
                    self.ws.budget = self.ws.budget.saturating_sub((*iterations).max(1));
                }
            })?;
            self.ws.budget = self.ws.budget.saturating_sub(it);
            let (it, res) = self.lag_iterations(k, n_inc, it, res)?;
            total_iter += it;
            max_iter = max_iter.max(it);
            last = res;
            tol_used = self.ws.eff_tol;
            prev = next;
        }
        let energy = match self.ws.solved_energy.take() {
            Some(e) => e,
            None => self.solved_energy(),
        };
        debug!(
            increments = n_inc,
            iterations = total_iter,
            energy,
            "rod equilibrium"
        );
        Ok(SolveReport {
            increments: n_inc,
            iterations: total_iter,
            max_increment_iterations: max_iter,
            force_residual: last.0,
            moment_residual: last.1,
            force_tolerance: tol_used.0,
            moment_tolerance: tol_used.1,
            energy,
            hessians_reused: self.ws.reused_count,
        })
    }

    /// Total energy of the current state for the solve report: one energy-only pass (the
    /// trial evaluation at the state itself) instead of [`Rod::energy_breakdown`]'s passes per
    /// part; equal to [`Rod::energy`] up to rounding.
    fn solved_energy(&mut self) -> f64 {
        base_frames(&self.state, &mut self.ws.frames);
        match self.base_energy(None) {
            Some(e) => e + gravity_energy_abs(&self.model, &self.state.x),
            None => self.energy(),
        }
    }

    pub(super) fn not_converged(
        &self,
        increment: usize,
        increments: usize,
        iterations: usize,
        reason: FailureReason,
        res: (f64, f64),
    ) -> SolveError {
        let f = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
        SolveError::NotConverged {
            increment,
            increments,
            iterations,
            reason,
            force_residual: f(res.0),
            force_tolerance: self.ws.eff_tol.0,
            moment_residual: f(res.1),
            moment_tolerance: self.ws.eff_tol.1,
        }
    }
}
