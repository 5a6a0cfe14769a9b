//! The predictors of an increment: the clamped DOFs moved to the grippers' next poses and
//! the free DOFs predicted by the tangent (first-order sensitivity) predictor, corrected and
//! scaled back to the terms' jumps, or by the grippers' blended rigid motions, or left where
//! they are.

use nalgebra::{Isometry3, Point3, Vector3};
use tracing::trace;

use super::{End, HALF_BANDWIDTH, Rod};
use crate::energy::{Frame, V3, base_frames_hinted, transport, wrap_pi};
use crate::error::FailureReason;
#[cfg(doc)]
use crate::term::SolverHooks;

impl Rod {
    /// Moves the clamped DOFs to the poses `next`, predicts the free DOFs and re-bases the frames.
    ///
    /// Prediction of the free DOFs: the tangent (first-order sensitivity) predictor
    /// `δq_f = -H_ff⁻¹ H_fc δq_c` from the Hessian of the last converged state when available.
    /// Without extra terms it is used as is; with terms it is corrected by them
    /// ([`SolverHooks::correct_prediction`]),
    /// scaled back to their [`SolverHooks::max_jump`], and
    /// the admissible one with the lowest energy of it, a blend of the grippers' rigid motions
    /// along the rod and the free DOFs left where they are is taken. Returns the energy of the
    /// new state on the trials' scale when it is exactly that of the chosen prediction (the
    /// tangent one), else `None`.
    pub(super) fn apply_increment(
        &mut self,
        prev: &[Option<Isometry3<f64>>; 2],
        next: &[Option<Isometry3<f64>>; 2],
    ) -> Result<Option<f64>, FailureReason> {
        let motion: [Option<Isometry3<f64>>; 2] = [0, 1].map(|c| match (&prev[c], &next[c]) {
            (Some(a), Some(b)) => Some(b * a.inverse()),
            _ => None,
        });
        let clamp_pts: [Option<(Point3<f64>, Point3<f64>)>; 2] = [End::Start, End::End]
            .map(|end| next[end.index()].map(|pose| self.clamped_nodes(end, &pose)));
        base_frames_hinted(&self.state, &mut self.ws.frames, &self.ws.trial_frames);
        let (kind, e_kind) = self.best_prediction(&motion, &clamp_pts, next)?;
        let e_kind = e_kind + self.gravity_rebase();
        self.accept_trial();
        let exact = self.turn_twists(kind, &motion, next);
        if self.state.theta.iter().all(|v| v.is_finite()) {
            Ok(exact.then_some(e_kind))
        } else {
            Err(FailureReason::NonFinite)
        }
    }

    /// The prediction of the increment and its energy, left in the trial.
    ///
    /// With extra terms (contacts) the uncorrected tangent prediction comes first: it is
    /// taken if it is admissible and within every term's `max_jump`. Otherwise every term
    /// corrects it for what is not linear in it (`SolverHooks::correct_prediction`: a
    /// contact sliding around a curved obstacle keeps its gap, a node on the board stays on
    /// it) and it is scaled back to the `max_jump`s; only if that is not admissible either,
    /// the blend and clamp-only candidates compete on energy. (Until the secant stiffness of
    /// the Newton step (`SolverHooks::stiffen_step`), the corrected, the uncorrected and the
    /// rigid candidates all competed on energy: around a peg the correction can pull a node
    /// off its neighbours, and the barrier's tangent could not take up the loads of an
    /// uncorrected start. Now Newton does from the uncorrected tangent what it did from the
    /// best of them, in as many iterations, and a re-solve saves a correction and up to three
    /// trial energies: the two-peg bench, the random walks, Tasks A-C and the ablation
    /// converge as before.)
    fn best_prediction(
        &mut self,
        motion: &[Option<Isometry3<f64>>; 2],
        clamp_pts: &[Option<(Point3<f64>, Point3<f64>)>; 2],
        next: &[Option<Isometry3<f64>>; 2],
    ) -> Result<(Predictor, f64), FailureReason> {
        let with_terms = !self.terms.is_empty();
        let tangent = self.ws.tangent_valid && self.tangent_step(clamp_pts, next);
        self.ws.tangent_valid = false;
        let mut best: Option<(Predictor, f64)> = None;
        let mut last = None;
        if with_terms && tangent {
            self.fill_prediction(Predictor::TangentRaw, motion, clamp_pts);
            last = Some(Predictor::TangentRaw);
            if self.trial_jump_fraction() >= 1.0
                && let Some(e) = self.trial_energy()
            {
                best = Some((Predictor::TangentRaw, e));
                self.ws.keep_best_trial();
            }
        }
        // With terms, `fit_tangent_to_terms` leaves the (corrected, fitted) tangent
        // prediction in the trial.
        let mut fitted = false;
        let tangent_ok = tangent
            && best.is_none()
            && (!with_terms || {
                fitted = self.fit_tangent_to_terms(motion, clamp_pts);
                fitted
            });
        for kind in [Predictor::Tangent, Predictor::Blend, Predictor::ClampOnly] {
            if kind == Predictor::Tangent && !tangent_ok {
                continue;
            }
            if kind != Predictor::Tangent
                && best
                    .is_some_and(|(k, _)| matches!(k, Predictor::Tangent | Predictor::TangentRaw))
            {
                // An admissible tangent prediction is kept.
                break;
            }
            if !(kind == Predictor::Tangent && fitted) {
                self.fill_prediction(kind, motion, clamp_pts);
            }
            last = Some(kind);
            if let Some(e) = self.trial_energy()
                && best.is_none_or(|(_, eb)| e < eb)
            {
                best = Some((kind, e));
                // Kept, so that the best need not be filled and evaluated again.
                self.ws.keep_best_trial();
            }
        }
        let Some((kind, e_kind)) = best else {
            // With terms an infinite energy is an inadmissible start (a barrier).
            return Err(if with_terms {
                FailureReason::NoAdmissibleStart
            } else {
                FailureReason::NonFinite
            });
        };
        trace!(?kind, "predictor");
        if last != Some(kind) {
            self.ws.restore_best_trial();
        }
        Ok((kind, e_kind))
    }

    /// Turns the clamped edges to their clamp angles for the poses `next`, and for the blend
    /// the free edges by the blended turns. Returns whether the prediction `kind` had already
    /// turned the clamped edges (the tangent prediction, up to rounding): its energy is then
    /// that of the state, and Newton need not evaluate it.
    fn turn_twists(
        &mut self,
        kind: Predictor,
        motion: &[Option<Isometry3<f64>>; 2],
        next: &[Option<Isometry3<f64>>; 2],
    ) -> bool {
        let n = self.state.x.len();
        let ne = n - 1;
        let mut dtheta = [0.0; 2];
        for (c, j) in [(0usize, 0usize), (1, ne - 1)] {
            if let Some(pose) = &next[c] {
                let old = self.state.theta[j];
                let new = old + wrap_pi(self.clamp_angle(j, pose) - old);
                dtheta[c] = new - old;
                self.state.theta[j] = new;
            }
        }
        let exact = matches!(kind, Predictor::Tangent | Predictor::TangentRaw)
            && [(0usize, 0usize), (1, ne - 1)]
                .iter()
                .all(|&(c, j)| dtheta[c].abs() <= 1e-12 * (1.0 + self.state.theta[j].abs()));
        if kind == Predictor::Blend {
            for j in 0..ne {
                if (j == 0 && next[0].is_some()) || (j == ne - 1 && next[1].is_some()) {
                    continue;
                }
                let (w0, w1) = blend_weights(motion, (j as f64 + 0.5) / (n - 1) as f64);
                self.state.theta[j] += w0 * dtheta[0] + w1 * dtheta[1];
            }
        }
        exact
    }

    /// Twist angle of edge `j` (relative to its current reference frame) that makes its `m1`
    /// the gripper's +y axis.
    fn clamp_angle(&self, j: usize, pose: &Isometry3<f64>) -> f64 {
        let y = pose.rotation * Vector3::y();
        let e = self.state.x[j + 1] - self.state.x[j];
        let f = Frame::new(&e, &self.state.d1[j], 0.0);
        y.dot(&f.d2).atan2(y.dot(&f.d1))
    }

    /// Writes a predicted configuration into the trial (positions and angles).
    fn fill_prediction(
        &mut self,
        kind: Predictor,
        motion: &[Option<Isometry3<f64>>; 2],
        clamp_pts: &[Option<(Point3<f64>, Point3<f64>)>; 2],
    ) {
        let n = self.state.x.len();
        let ws = &mut self.ws;
        ws.trial.x.copy_from_slice(&self.state.x);
        ws.trial.theta.copy_from_slice(&self.state.theta);
        match kind {
            Predictor::Tangent | Predictor::TangentRaw => {
                let dq = &ws.tangent_dq;
                for i in 0..n {
                    ws.trial.x[i] += Vector3::new(dq[4 * i], dq[4 * i + 1], dq[4 * i + 2]);
                    if i + 1 < n {
                        ws.trial.theta[i] += dq[4 * i + 3];
                    }
                }
            }
            Predictor::Blend => {
                for i in 0..n {
                    let (w0, w1) = blend_weights(motion, i as f64 / (n - 1) as f64);
                    let p = self.state.x[i];
                    let mut u = V3::zeros();
                    if let Some(m) = &motion[0] {
                        u += (m * p - p) * w0;
                    }
                    if let Some(m) = &motion[1] {
                        u += (m * p - p) * w1;
                    }
                    ws.trial.x[i] = p + u;
                }
            }
            Predictor::ClampOnly => {}
        }
        if matches!(kind, Predictor::Tangent | Predictor::Blend) {
            for term in &self.terms {
                term.correct_prediction(&self.state.x, &mut ws.trial.x);
            }
        }
        if let Some((p, q)) = clamp_pts[0] {
            ws.trial.x[0] = p;
            ws.trial.x[1] = q;
        }
        if let Some((p, q)) = clamp_pts[1] {
            ws.trial.x[n - 1] = p;
            ws.trial.x[n - 2] = q;
        }
    }

    /// Computes the tangent predictor's DOF increment into `ws.tangent_dq`. Requires `ws.hess`
    /// to hold the unpinned Hessian of the current state and `ws.frames` its frames. Returns
    /// `false` if unavailable.
    fn tangent_step(
        &mut self,
        clamp_pts: &[Option<(Point3<f64>, Point3<f64>)>; 2],
        next: &[Option<Isometry3<f64>>; 2],
    ) -> bool {
        let n = self.state.x.len();
        let ne = n - 1;
        let nd = 4 * n - 1;
        let kd = HALF_BANDWIDTH;
        let ws = &mut self.ws;
        let dq = &mut ws.grad2;
        dq.iter_mut().for_each(|v| *v = 0.0);
        // Clamp DOF increments.
        for (c, end) in [End::Start, End::End].into_iter().enumerate() {
            let (Some((p, q)), Some(pose)) = (clamp_pts[c], next[c]) else {
                continue;
            };
            let (i0, i1, j) = match end {
                End::Start => (0, 1, 0),
                End::End => (n - 1, n - 2, ne - 1),
            };
            let d0 = p - self.state.x[i0];
            let d1 = q - self.state.x[i1];
            for k in 0..3 {
                dq[4 * i0 + k] = d0[k];
                dq[4 * i1 + k] = d1[k];
            }
            let (a, b) = if j == 0 { (p, q) } else { (q, p) };
            let t_new = (b - a).normalize();
            let f = &ws.frames[j];
            if !(t_new.dot(&f.t) > -0.5) {
                return false;
            }
            let d1n = transport(&f.t, &t_new, &self.state.d1[j]);
            let d2n = t_new.cross(&d1n);
            let y = pose.rotation * Vector3::y();
            let target = y.dot(&d2n).atan2(y.dot(&d1n));
            dq[4 * j + 3] = wrap_pi(target - self.state.theta[j]);
        }
        // rhs_f = -(H_fc δq_c); the fixed rows get their prescribed increments after the solve.
        let rhs = &mut ws.tangent_dq;
        rhs.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..nd {
            if !ws.fixed[c] || dq[c] == 0.0 {
                continue;
            }
            let lo = c.saturating_sub(kd);
            let hi = (c + kd).min(nd - 1);
            for f in lo..=hi {
                if !ws.fixed[f] {
                    rhs[f] -= ws.hess.get(f, c) * dq[c];
                }
            }
        }
        if !ws.factor_ok {
            ws.shift.iter_mut().for_each(|v| *v = 0.0);
            if !ws.factor.cholesky_from(&ws.hess, &ws.shift, &ws.fixed) {
                return false;
            }
            ws.factor_ok = true;
        }
        ws.factor.solve_in_place(rhs);
        for d in 0..nd {
            if ws.fixed[d] {
                rhs[d] = dq[d];
            }
        }
        rhs.iter().all(|v| v.is_finite())
    }

    /// Scales the free DOFs of the tangent predictor back until its jump (with the terms'
    /// [`SolverHooks::correct_prediction`]) is within every term's [`SolverHooks::max_jump`]
    /// (the clamped DOFs keep their prescribed values), and leaves it in the trial. Returns
    /// `false` if nothing of it is left.
    fn fit_tangent_to_terms(
        &mut self,
        motion: &[Option<Isometry3<f64>>; 2],
        clamp_pts: &[Option<(Point3<f64>, Point3<f64>)>; 2],
    ) -> bool {
        for _ in 0..4 {
            self.fill_prediction(Predictor::Tangent, motion, clamp_pts);
            let a = self.trial_jump_fraction();
            if a >= 1.0 {
                return true;
            }
            if !(a > 1e-6) {
                return false;
            }
            let ws = &mut self.ws;
            for d in 0..ws.tangent_dq.len() {
                if !ws.fixed[d] {
                    ws.tangent_dq[d] *= 0.99 * a;
                }
            }
        }
        false
    }

    /// The largest fraction (at most 1) of the trial's node moves from the state, left in
    /// `ws.dx`, that is within every term's [`SolverHooks::max_jump`] (see
    /// [`Self::jump_fraction`]).
    fn trial_jump_fraction(&mut self) -> f64 {
        let ws = &mut self.ws;
        for (d, (a, b)) in ws.dx.iter_mut().zip(ws.trial.x.iter().zip(&self.state.x)) {
            *d = a - b;
        }
        self.jump_fraction()
    }

    /// The smallest of 1 and every term's [`SolverHooks::max_jump`] for the node moves in
    /// `ws.dx`; 0 if a term refuses them (an answer that is not finite and positive).
    pub(super) fn jump_fraction(&self) -> f64 {
        let mut alpha: f64 = 1.0;
        for term in &self.terms {
            let a = term.max_jump(&self.state.x, &self.ws.dx);
            alpha = if a.is_finite() && a > 0.0 {
                alpha.min(a)
            } else {
                0.0
            };
        }
        alpha
    }
}

/// Predictor for the free DOFs of an increment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Predictor {
    /// The tangent prediction, corrected by the terms (with terms).
    Tangent,
    /// The tangent prediction without the terms' corrections (with terms only).
    TangentRaw,
    Blend,
    ClampOnly,
}

/// Weights of the start and end grippers' rigid motions at normalised arc length `s`.
fn blend_weights(motion: &[Option<Isometry3<f64>>; 2], s: f64) -> (f64, f64) {
    match (&motion[0], &motion[1]) {
        (Some(_), Some(_)) => (1.0 - s, s),
        (Some(_), None) => (1.0, 0.0),
        (None, Some(_)) => (0.0, 1.0),
        (None, None) => (0.0, 0.0),
    }
}
