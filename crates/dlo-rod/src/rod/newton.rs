//! Newton's method for one increment.

use tracing::trace;

use super::Rod;
use super::chord::{CHORD_KEEP_RATIO, Chord};
use crate::energy::{self, gravity_energy_abs};
use crate::error::{FailureReason, SolveError};

/// Slowly contracting shifted steps in a row after which Newton switches to the modified
/// Cholesky factorisation.
const SLOW_STEPS: usize = 3;
/// Relative pivot floor of the modified Cholesky: a failing pivot is replaced by at least
/// this fraction of its row's diagonal (smaller floors let nearly singular modified factors
/// through, whose steps are then cut to nothing by the step caps).
const PIVOT_FLOOR: f64 = 0.1;

impl Rod {
    /// Newton's method for the current increment. Returns (iterations, residual).
    /// `e_pred`: the energy of the current state on the trials' scale if the predictor knows
    /// it exactly (see [`Self::base_energy`]).
    pub(super) fn newton(
        &mut self,
        inc: usize,
        n_inc: usize,
        e_pred: Option<f64>,
    ) -> Result<(usize, (f64, f64)), SolveError> {
        let tol_f = self.force_tolerance();
        let tol_m = self.moment_tolerance();
        self.ws.eff_tol = (tol_f, tol_m);
        self.ws.solved_energy = None;
        let norm = |r: (f64, f64)| (r.0 / tol_f).max(r.1 / tol_m);
        let max_it = self.settings.max_iterations.min(self.ws.budget);
        let mut lambda_prev: f64 = 0.0;
        // Normalised residuals of the last two iterates and whether the last step was a full one.
        let mut hist: (f64, f64) = (f64::INFINITY, f64::INFINITY);
        let mut full_step = false;
        let mut saved_here = false;
        let mut e_next: Option<f64> = e_pred;
        // Whether the last step used a shifted (λ > 0) Hessian, how many slow steps in a row
        // it made, and whether the modified Cholesky is on.
        let (mut shifted, mut slow, mut use_gmw) = (false, 0usize, false);
        // Chord steps are tried while they pay: after a rejected one, not again in this
        // increment. With extra terms only once Newton is about to converge (the speculative
        // check below) and then while they contract 100-fold: earlier, a contact's barrier
        // stiffens too fast for an old Hessian (measured: more iterations and more failed
        // solves with chord steps throughout).
        let (mut chord_on, mut chord_failed) = (self.terms.is_empty(), false);
        // Residual of the last accepted trial when `ws.grad2` holds its gradient.
        let mut trial_grad: Option<(f64, f64)> = None;
        for iter in 0..=max_it {
            // Speculative convergence check without the Hessian when quadratic convergence
            // predicts that this iterate is (nearly) converged.
            // Without two residuals of this increment yet, the constant of the last one.
            let est = if hist.0.is_finite() {
                hist.1.powi(3) / (hist.0 * hist.0)
            } else {
                self.ws.quad_c * hist.1 * hist.1
            };
            let mut spec = None;
            if full_step && est <= 100.0 && saved_here {
                let res = self.assemble_all(false);
                if res.0 <= tol_f && res.1 <= tol_m {
                    // hess / factor are from the previous iterate: fine for a predictor.
                    self.ws.tangent_valid = true;
                    return Ok((iter, res));
                }
                spec = Some(res);
            }
            // Here, where Newton is about to converge, a chord step is tried even when they
            // are off (with terms always; without, after a shifted step or a chord step that
            // contracted less than 100-fold): the last steps then cost a triangular solve
            // each instead of a Hessian and its factorisation.
            let chord_here = chord_on || (spec.is_some() && !chord_failed);
            // Chord (simplified Newton) step: the factor of an earlier Hessian (the last
            // converged state's, used by the tangent predictor, or an earlier iterate's) with
            // the gradient here, which costs a gradient instead of a Hessian and a
            // factorisation. Taken only as a full step that passes the line-search test and
            // contracts the residual; otherwise Newton goes on from this iterate as usual.
            if chord_here && self.ws.factor_ok && iter < max_it {
                let res = match (spec, trial_grad.take()) {
                    (Some(r), _) => r,
                    (None, Some(r)) => self.take_trial_gradient(r),
                    (None, None) => self.assemble_all(false),
                };
                if !(res.0.is_finite() && res.1.is_finite()) {
                    return Err(self.not_converged(
                        inc,
                        n_inc,
                        iter,
                        FailureReason::NonFinite,
                        res,
                    ));
                }
                if res.0 <= tol_f && res.1 <= tol_m {
                    self.ws.tangent_valid = true;
                    return Ok((iter, res));
                }
                match self.chord_step(res, e_next, &norm) {
                    Chord::Converged(r, e) => {
                        self.ws.solved_energy =
                            Some(e + gravity_energy_abs(&self.model, &self.state.x));
                        self.accept_trial();
                        self.ws.tangent_valid = true;
                        return Ok((iter + 1, r));
                    }
                    Chord::Accepted {
                        energy,
                        ratio,
                        residual,
                    } => {
                        e_next = Some(energy + self.gravity_rebase());
                        self.accept_trial();
                        trial_grad = Some(residual);
                        // Newton's quadratic prediction does not apply to chord steps.
                        hist = (f64::INFINITY, f64::INFINITY);
                        full_step = false;
                        // Another chord step if they contract fast, or if one more at this
                        // rate would converge (within half the tolerance).
                        chord_on = ratio <= CHORD_KEEP_RATIO || ratio * norm(residual) <= 0.5;
                        continue;
                    }
                    // Newton from this iterate.
                    Chord::Rejected => chord_failed = true,
                }
            }
            trial_grad = None;
            let res = self.assemble_all(true);
            if !(res.0.is_finite() && res.1.is_finite()) {
                return Err(self.not_converged(inc, n_inc, iter, FailureReason::NonFinite, res));
            }
            trace!(iter, force = res.0, moment = res.1, "newton");
            saved_here = true;
            if res.0 <= tol_f && res.1 <= tol_m {
                // The converged Hessian is kept for the next tangent predictor.
                self.ws.tangent_valid = true;
                self.ws.factor_ok = false;
                return Ok((iter, res));
            }
            // What a step from a reused elastic Hessian that fails changes back before
            // Newton assembles the whole Hessian at this iterate.
            let (hist_here, slow_here) = (hist, slow);
            hist = (hist.1, norm(res));
            if full_step && hist.0.is_finite() && hist.0 > 0.0 {
                self.ws.quad_c = hist.1 / (hist.0 * hist.0);
            }
            // A shifted Hessian that makes the residual contract slowly (less than halving it)
            // for several iterations in a row: switch to the modified Cholesky for the rest of
            // the increment.
            if shifted && hist.1 > 0.5 * hist.0 {
                slow += 1;
                use_gmw |= slow >= SLOW_STEPS;
            } else {
                slow = 0;
            }
            // Whether this iterate is within the rounding floor of the gradient: then Newton
            // may stop here when it cannot make progress any more (stagnation), see
            // `update_tolerances`. Only needed when Newton stagnates, so computed on demand.
            let mut floor_known: Option<bool> = None;
            macro_rules! at_floor {
                () => {
                    *floor_known.get_or_insert_with(|| self.at_rounding_floor(tol_f, tol_m))
                };
            }
            if iter == max_it {
                if at_floor!() {
                    return Ok(self.stop_at_floor(iter, res));
                }
                return Err(self.not_converged(
                    inc,
                    n_inc,
                    iter,
                    FailureReason::IterationLimit,
                    res,
                ));
            }
            // Regularised factorisation.
            let nd = self.ws.grad.len();
            let mut lambda = 0.0;
            let mut tries = 0;
            let mut projected = false;
            let mut modified = false;
            let mut gmw_tried = false;
            loop {
                for d in 0..nd {
                    self.ws.shift[d] = if self.ws.fixed[d] {
                        0.0
                    } else {
                        lambda * (self.ws.hess.diag(d).abs() + 1e-12)
                    };
                }
                if self
                    .ws
                    .factor
                    .cholesky_from(&self.ws.hess, &self.ws.shift, &self.ws.fixed)
                {
                    break;
                }
                if self.ws.hess_reused {
                    // Not positive definite with the reused elastic Hessian: the whole
                    // Hessian of this iterate, before any remedy.
                    trace!("Cholesky failed with the reused elastic Hessian: assembling it");
                    self.ws.elastic_at.clear();
                    self.assemble_all(true);
                    continue;
                }
                trace!(projected, lambda, "Cholesky failed: regularising");
                if !projected {
                    // First remedy: drop the negative (compressive) transverse stretching
                    // stiffness, the usual source of indefiniteness in a slack cable.
                    projected = true;
                    self.ws.hess_saved.clone_from(&self.ws.hess);
                    if energy::add_stretch_projection(
                        &self.model,
                        &self.ws.frames,
                        &self.ws.fixed,
                        &mut self.ws.hess,
                    ) {
                        modified = true;
                        continue;
                    }
                }
                if !gmw_tried && use_gmw {
                    // Second remedy: a modified Cholesky factorisation of the exact Hessian,
                    // which changes only the pivots of the rows where it is indefinite. A
                    // saddle whose unstable modes are orthogonal to the gradient (a planar
                    // cable pressed onto the board, unstable to sideways buckling but held in
                    // its plane by symmetry) then still gets the exact Newton step in the
                    // other modes and converges quadratically, where the uniform shift below
                    // would slow every mode down (linear convergence at a rate near 1).
                    gmw_tried = true;
                    if let Some(pivots) = self.ws.factor.modified_cholesky_from(
                        &self.ws.hess_saved,
                        PIVOT_FLOOR,
                        &self.ws.fixed,
                    ) {
                        trace!(pivots, "modified Cholesky");
                        modified = true;
                        break;
                    }
                }
                lambda = if lambda == 0.0 {
                    (lambda_prev * 0.1).max(1e-8)
                } else {
                    lambda * 10.0
                };
                tries += 1;
                if tries > 30 {
                    return Err(self.not_converged(
                        inc,
                        n_inc,
                        iter,
                        FailureReason::Regularisation,
                        res,
                    ));
                }
            }
            if projected {
                // The exact Hessian again (the tangent predictor and the rounding floor read
                // it).
                self.ws.hess.clone_from(&self.ws.hess_saved);
            }
            lambda_prev = lambda;
            shifted = lambda > 0.0;
            self.ws.factor_ok = lambda == 0.0 && !modified;
            let mut slope = self.factor_direction();
            if slope.is_finite()
                && slope < 0.0
                && let Some(s) = self.stiffen_for_terms()
            {
                slope = s;
            }
            // A step of a reused elastic Hessian that fails is tried again from the whole
            // Hessian of this iterate (`retry_whole!`), before Newton gives up or stops.
            macro_rules! retry_whole {
                () => {
                    if self.ws.hess_reused {
                        trace!("step of the reused elastic Hessian failed: assembling it");
                        self.ws.elastic_at.clear();
                        self.ws.factor_ok = false;
                        (hist, slow) = (hist_here, slow_here);
                        continue;
                    }
                };
            }
            if !(slope.is_finite() && slope < 0.0) {
                retry_whole!();
                return Err(self.not_converged(inc, n_inc, iter, FailureReason::LineSearch, res));
            }
            let mut alpha = self.step_cap();
            // Energy at the base point: carried over from the accepted trial of the previous
            // iteration (re-based), or evaluated exactly as the trials are.
            let Some(e0) = self.base_energy(e_next) else {
                return Err(self.not_converged(inc, n_inc, iter, FailureReason::NonFinite, res));
            };
            let c1 = self.settings.armijo;
            let mut accepted = false;
            let mut e_acc = f64::NAN;
            let alpha0 = alpha;
            let e_scale = self.params.force_scale() * self.params.length;
            let e_noise = 1e-12 * (e0.abs() + e_scale);
            if -slope * alpha0 <= e_noise {
                // The predicted decrease is below the rounding noise of the energy: judge steps
                // by the residual instead (this is where Newton converges quadratically).
                for _ in 0..8 {
                    self.set_trial(alpha);
                    if let Some(e) = self.trial_energy() {
                        let r = self.trial_residual();
                        if norm(r) < norm(res) {
                            if norm(r) > 1.0 && norm(r) > 0.5 * norm(res) && at_floor!() {
                                // No quadratic progress within the rounding floor: stop.
                                return Ok(self.stop_at_floor(iter, res));
                            }
                            accepted = true;
                            e_acc = e;
                            trial_grad = Some(r);
                            if r.0 <= tol_f && r.1 <= tol_m {
                                // Converged at the trial: its gradient is known, no need to
                                // assemble again (hess is from this iterate).
                                self.ws.solved_energy =
                                    Some(e + gravity_energy_abs(&self.model, &self.state.x));
                                self.accept_trial();
                                self.ws.tangent_valid = true;
                                return Ok((iter + 1, r));
                            }
                            break;
                        }
                    }
                    alpha *= 0.5;
                }
            } else {
                for _ in 0..self.settings.max_line_search_steps {
                    if alpha <= 0.0 {
                        break;
                    }
                    self.set_trial(alpha);
                    if let Some(e) = self.trial_energy()
                        && e <= e0 + c1 * alpha * slope
                    {
                        accepted = true;
                        e_acc = e;
                        break;
                    }
                    alpha *= 0.5;
                }
            }
            if !accepted {
                retry_whole!();
                if at_floor!() {
                    return Ok(self.stop_at_floor(iter, res));
                }
                return Err(self.not_converged(
                    inc,
                    n_inc,
                    iter + 1,
                    FailureReason::LineSearch,
                    res,
                ));
            }
            trace!(alpha, alpha0, e0, slope, "line search accepted");
            full_step = alpha == 1.0;
            e_next = Some(e_acc + self.gravity_rebase());
            self.accept_trial();
            // A fresh unregularised factor is good for a chord step from the next iterate.
            chord_on = self.ws.factor_ok && !chord_failed && self.terms.is_empty();
        }
        Err(self.not_converged(
            inc,
            n_inc,
            max_it,
            FailureReason::IterationLimit,
            (f64::NAN, f64::NAN),
        ))
    }

    pub(super) fn set_trial(&mut self, alpha: f64) {
        let ws = &mut self.ws;
        let n = self.state.x.len();
        for i in 0..n {
            ws.trial.x[i] = self.state.x[i] + ws.dx[i] * alpha;
            if i + 1 < n {
                ws.trial.theta[i] = self.state.theta[i] + alpha * ws.dir[4 * i + 3];
            }
        }
    }

    /// The step `ws.dir = -F⁻¹ g` with the factor in `ws.factor` and the gradient in
    /// `ws.grad`, its node part in `ws.dx`; returns the slope `g · dir`.
    pub(super) fn factor_direction(&mut self) -> f64 {
        let ws = &mut self.ws;
        for (d, g) in ws.dir.iter_mut().zip(ws.grad.iter()) {
            *d = -g;
        }
        ws.factor.solve_in_place(&mut ws.dir);
        ws.take_direction()
    }

    /// Largest step fraction (at most 1) along `ws.dx` / `ws.dir` that keeps the rotation of
    /// every edge, its stretch and the change of every twist angle within the settings, and
    /// every term within its [`PositionTerm::max_jump`] (0 if a term refuses the step).
    pub(super) fn step_cap(&self) -> f64 {
        let n = self.state.x.len();
        let mut alpha: f64 = 1.0;
        let max_rot = self.settings.max_step_rotation;
        for j in 0..n - 1 {
            let f = &self.ws.frames[j];
            let de = self.ws.dx[j + 1] - self.ws.dx[j];
            let along = de.dot(&f.t);
            let perp = (de - f.t * along).norm() / f.len;
            if perp * alpha > max_rot {
                alpha = max_rot / perp;
            }
            if along.abs() * alpha > 0.9 * f.len {
                alpha = 0.9 * f.len / along.abs();
            }
            let dth = self.ws.dir[4 * j + 3].abs();
            if dth * alpha > 2.0 * max_rot {
                alpha = 2.0 * max_rot / dth;
            }
        }
        alpha.min(self.jump_fraction())
    }
}
