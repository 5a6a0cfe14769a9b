//! Newton's method for one increment. Each iteration first checks, without a Hessian, an
//! iterate that quadratic convergence predicts converged; then tries a chord step where they
//! pay (`chord.rs`); else takes a Newton step: the Hessian, its regularised factor
//! (`factor.rs`), the direction (stiffened by the terms, `stiffen.rs`) and its line search.
//! A failed step of a reused elastic Hessian is taken again from the whole Hessian; a
//! stagnating iterate within the rounding floor is accepted (`tolerance.rs`).

use tracing::trace;

use super::Rod;
use crate::energy::gravity_energy_abs;
use crate::error::{FailureReason, SolveError};
#[cfg(doc)]
use crate::term::SolverHooks;

/// Slowly contracting shifted steps in a row after which Newton switches to the modified
/// Cholesky factorisation.
const SLOW_STEPS: usize = 3;

/// What one iteration of Newton's method ends with.
pub(super) enum Iteration {
    /// Converged: the iterations and the residual (force, moment) Newton returns.
    Converged(usize, (f64, f64)),
    /// The next iteration goes on from the current iterate.
    Next,
}

/// What became of a Newton step and its line search.
enum Attempt {
    /// The line search found the trial at the step fraction `alpha` acceptable (`energy`:
    /// its energy on the trials' scale).
    Taken { alpha: f64, energy: f64 },
    /// Converged at the trial, which is accepted: the iterations and the residual.
    Converged(usize, (f64, f64)),
    /// No quadratic progress within the rounding floor: Newton stops at this iterate.
    Floor,
    /// The step is not a descent direction.
    NoDescent,
    /// The line search found no acceptable trial.
    NoDecrease,
}

/// What a failed step of a reused elastic Hessian changes back before Newton assembles the
/// whole Hessian at the same iterate (see [`Rod::retry_whole`]).
#[derive(Clone, Copy)]
struct Rewind {
    hist: (f64, f64),
    slow: usize,
}

/// Newton's state over the iterations of one increment.
pub(super) struct NewtonRun {
    /// The increment (1-based) and the number of increments, for the errors.
    inc: usize,
    n_inc: usize,
    /// The force and moment tolerances of the convergence test.
    pub(super) tol: (f64, f64),
    /// The last iteration: the iteration limit, or less when the solve's budget is short.
    pub(super) max_it: usize,
    /// The shift `λ` of the last factorisation.
    pub(super) lambda_prev: f64,
    /// Normalised residuals of the last two iterates.
    pub(super) hist: (f64, f64),
    /// Whether the last step was a full one.
    pub(super) full_step: bool,
    /// Whether a Hessian was assembled in this increment (the speculative convergence check
    /// needs one).
    pub(super) saved_here: bool,
    /// Energy of the current iterate on the trials' scale when known (from the accepted
    /// trial or the predictor, see [`Rod::base_energy`]).
    pub(super) e_next: Option<f64>,
    /// Whether the last step used a shifted (`λ > 0`) Hessian, how many slow steps in a row
    /// it made, and whether the modified Cholesky is on.
    pub(super) shifted: bool,
    pub(super) slow: usize,
    pub(super) use_gmw: bool,
    /// Whether chord steps are tried, and whether one was rejected in this increment (then
    /// not again).
    pub(super) chord_on: bool,
    pub(super) chord_failed: bool,
    /// Residual of the last accepted trial when `ws.grad2` holds its gradient.
    pub(super) trial_grad: Option<(f64, f64)>,
}

impl NewtonRun {
    /// The largest of the force and moment residuals over their tolerances.
    pub(super) fn norm(&self, r: (f64, f64)) -> f64 {
        (r.0 / self.tol.0).max(r.1 / self.tol.1)
    }

    /// Whether the residual `r` passes the convergence test.
    pub(super) fn converged(&self, r: (f64, f64)) -> bool {
        r.0 <= self.tol.0 && r.1 <= self.tol.1
    }

    /// Whether quadratic convergence predicts that the current iterate is (nearly)
    /// converged, after a full step; `quad_c` is the constant of the last increment, used
    /// while this one has no two residuals yet.
    fn may_be_converged(&self, quad_c: f64) -> bool {
        let hist = self.hist;
        let est = if hist.0.is_finite() {
            hist.1.powi(3) / (hist.0 * hist.0)
        } else {
            quad_c * hist.1 * hist.1
        };
        self.full_step && est <= 100.0 && self.saved_here
    }

    /// Records the residual `res` of a new iterate, the quadratic-convergence constant into
    /// `quad_c` after a full step, and the slow steps of a shifted Hessian; returns what a
    /// retried step changes back.
    fn record(&mut self, res: (f64, f64), quad_c: &mut f64) -> Rewind {
        let rewind = Rewind {
            hist: self.hist,
            slow: self.slow,
        };
        self.hist = (self.hist.1, self.norm(res));
        if self.full_step && self.hist.0.is_finite() && self.hist.0 > 0.0 {
            *quad_c = self.hist.1 / (self.hist.0 * self.hist.0);
        }
        // A shifted Hessian that makes the residual contract slowly (less than halving it)
        // for several iterations in a row: switch to the modified Cholesky for the rest of
        // the increment.
        if self.shifted && self.hist.1 > 0.5 * self.hist.0 {
            self.slow += 1;
            self.use_gmw |= self.slow >= SLOW_STEPS;
        } else {
            self.slow = 0;
        }
        rewind
    }
}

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
        let tol = (self.force_tolerance(), self.moment_tolerance());
        self.ws.eff_tol = tol;
        self.ws.solved_energy = None;
        let max_it = self.settings.max_iterations.min(self.ws.budget);
        // Chord steps are tried while they pay: after a rejected one, not again in this
        // increment. With extra terms only once Newton is about to converge (the speculative
        // check) and then while they contract 100-fold: earlier, a contact's barrier
        // stiffens too fast for an old Hessian (measured: more iterations and more failed
        // solves with chord steps throughout).
        let mut run = NewtonRun {
            inc,
            n_inc,
            tol,
            max_it,
            lambda_prev: 0.0,
            hist: (f64::INFINITY, f64::INFINITY),
            full_step: false,
            saved_here: false,
            e_next: e_pred,
            shifted: false,
            slow: 0,
            use_gmw: false,
            chord_on: self.terms.is_empty(),
            chord_failed: false,
            trial_grad: None,
        };
        for iter in 0..=max_it {
            if let Iteration::Converged(it, res) = self.newton_iteration(&mut run, iter)? {
                return Ok((it, res));
            }
        }
        Err(self.failure(
            &run,
            max_it,
            FailureReason::IterationLimit,
            (f64::NAN, f64::NAN),
        ))
    }

    /// The error of Newton's run `run` stopping after `iterations` for `reason`.
    pub(super) fn failure(
        &self,
        run: &NewtonRun,
        iterations: usize,
        reason: FailureReason,
        res: (f64, f64),
    ) -> SolveError {
        self.not_converged(run.inc, run.n_inc, iterations, reason, res)
    }

    /// Iteration `iter` of Newton's method: the speculative convergence check, a chord
    /// step, or a Newton step.
    fn newton_iteration(
        &mut self,
        run: &mut NewtonRun,
        iter: usize,
    ) -> Result<Iteration, SolveError> {
        // Speculative convergence check without the Hessian when quadratic convergence
        // predicts that this iterate is (nearly) converged.
        let mut spec = None;
        if run.may_be_converged(self.ws.quad_c) {
            let res = self.assemble_all(false);
            if run.converged(res) {
                // hess / factor are from the previous iterate: fine for a predictor.
                self.ws.tangent_valid = true;
                return Ok(Iteration::Converged(iter, res));
            }
            spec = Some(res);
        }
        if let Some(done) = self.chord_iteration(run, iter, spec)? {
            return Ok(done);
        }
        self.newton_step(run, iter)
    }

    /// A Newton step from the current iterate: its gradient and Hessian, the regularised
    /// factor, the step and its line search. A failed step is taken again from the whole
    /// Hessian if it reused the elastic one; else Newton stops at the rounding floor, or
    /// fails.
    fn newton_step(&mut self, run: &mut NewtonRun, iter: usize) -> Result<Iteration, SolveError> {
        run.trial_grad = None;
        let res = self.assemble_all(true);
        if !(res.0.is_finite() && res.1.is_finite()) {
            return Err(self.failure(run, iter, FailureReason::NonFinite, res));
        }
        trace!(iter, force = res.0, moment = res.1, "newton");
        run.saved_here = true;
        if run.converged(res) {
            // The converged Hessian is kept for the next tangent predictor.
            self.ws.tangent_valid = true;
            self.ws.factor_ok = false;
            return Ok(Iteration::Converged(iter, res));
        }
        let rewind = run.record(res, &mut self.ws.quad_c);
        // Whether this iterate is within the rounding floor of the gradient (then Newton may
        // stop here when it cannot make progress any more, see `update_tolerances`) is only
        // asked when Newton stagnates: at the iteration limit, or when the line search fails.
        if iter == run.max_it {
            if self.at_rounding_floor(run.tol.0, run.tol.1) {
                return Ok(self.stop_at_floor(iter, res));
            }
            return Err(self.failure(run, iter, FailureReason::IterationLimit, res));
        }
        self.factor_regularised(run, iter, res)?;
        match self.descend(run, iter, res)? {
            Attempt::Taken { .. } => Ok(Iteration::Next),
            Attempt::Converged(it, r) => Ok(Iteration::Converged(it, r)),
            Attempt::Floor => Ok(self.stop_at_floor(iter, res)),
            Attempt::NoDescent | Attempt::NoDecrease if self.ws.hess_reused => {
                self.retry_whole(run, rewind);
                Ok(Iteration::Next)
            }
            Attempt::NoDescent => Err(self.failure(run, iter, FailureReason::LineSearch, res)),
            Attempt::NoDecrease if self.at_rounding_floor(run.tol.0, run.tol.1) => {
                Ok(self.stop_at_floor(iter, res))
            }
            Attempt::NoDecrease => Err(self.failure(run, iter + 1, FailureReason::LineSearch, res)),
        }
    }

    /// After a failed step of the reused elastic Hessian: the next iteration assembles the
    /// whole Hessian of this iterate and takes the step again (with the residual history it
    /// had before this one).
    fn retry_whole(&mut self, run: &mut NewtonRun, rewind: Rewind) {
        trace!("step of the reused elastic Hessian failed: assembling it");
        self.ws.elastic_at.clear();
        self.ws.factor_ok = false;
        (run.hist, run.slow) = (rewind.hist, rewind.slow);
    }

    /// The Newton step from the factor in `ws.factor` (stiffened by the terms) and its line
    /// search; a trial it finds acceptable becomes the new state.
    fn descend(
        &mut self,
        run: &mut NewtonRun,
        iter: usize,
        res: (f64, f64),
    ) -> Result<Attempt, SolveError> {
        let mut slope = self.factor_direction();
        if slope.is_finite()
            && slope < 0.0
            && let Some(s) = self.stiffen_for_terms()
        {
            slope = s;
        }
        if !(slope.is_finite() && slope < 0.0) {
            return Ok(Attempt::NoDescent);
        }
        let alpha0 = self.step_cap();
        // Energy at the base point: carried over from the accepted trial of the previous
        // iteration (re-based), or evaluated exactly as the trials are.
        let Some(e0) = self.base_energy(run.e_next) else {
            return Err(self.failure(run, iter, FailureReason::NonFinite, res));
        };
        let e_scale = self.params.force_scale() * self.params.length;
        let e_noise = 1e-12 * (e0.abs() + e_scale);
        let found = if -slope * alpha0 <= e_noise {
            // The predicted decrease is below the rounding noise of the energy: judge steps
            // by the residual instead (this is where Newton converges quadratically).
            self.residual_search(run, iter, res, alpha0)
        } else {
            self.armijo_search(e0, slope, alpha0)
        };
        let Attempt::Taken { alpha, energy } = found else {
            return Ok(found);
        };
        trace!(alpha, alpha0, e0, slope, "line search accepted");
        run.full_step = alpha == 1.0;
        run.e_next = Some(energy + self.gravity_rebase());
        self.accept_trial();
        // A fresh unregularised factor is good for a chord step from the next iterate.
        run.chord_on = self.ws.factor_ok && !run.chord_failed && self.terms.is_empty();
        Ok(found)
    }

    /// The line search by the residual: the first of 8 halvings of the step from `alpha`
    /// whose trial is admissible and has a smaller residual than `res`. Stops at the
    /// rounding floor when that trial is not quadratic progress; a converged trial is
    /// accepted at once (its gradient is known).
    fn residual_search(
        &mut self,
        run: &mut NewtonRun,
        iter: usize,
        res: (f64, f64),
        mut alpha: f64,
    ) -> Attempt {
        for _ in 0..8 {
            self.set_trial(alpha);
            if let Some(e) = self.trial_energy() {
                let r = self.trial_residual();
                if run.norm(r) < run.norm(res) {
                    if run.norm(r) > 1.0
                        && run.norm(r) > 0.5 * run.norm(res)
                        && self.at_rounding_floor(run.tol.0, run.tol.1)
                    {
                        // No quadratic progress within the rounding floor: stop.
                        return Attempt::Floor;
                    }
                    run.trial_grad = Some(r);
                    if run.converged(r) {
                        // Converged at the trial: its gradient is known, no need to
                        // assemble again (hess is from this iterate).
                        self.ws.solved_energy =
                            Some(e + gravity_energy_abs(&self.model, &self.state.x));
                        self.accept_trial();
                        self.ws.tangent_valid = true;
                        return Attempt::Converged(iter + 1, r);
                    }
                    return Attempt::Taken { alpha, energy: e };
                }
            }
            alpha *= 0.5;
        }
        Attempt::NoDecrease
    }

    /// The backtracking (Armijo) line search on the total energy: the first of
    /// [`SolverSettings::max_line_search_steps`](crate::SolverSettings::max_line_search_steps)
    /// halvings of the step from `alpha` whose trial is admissible with an energy of at most
    /// `e0 + c1 α slope`.
    fn armijo_search(&mut self, e0: f64, slope: f64, mut alpha: f64) -> Attempt {
        let c1 = self.settings.armijo;
        for _ in 0..self.settings.max_line_search_steps {
            if alpha <= 0.0 {
                break;
            }
            self.set_trial(alpha);
            if let Some(e) = self.trial_energy()
                && e <= e0 + c1 * alpha * slope
            {
                return Attempt::Taken { alpha, energy: e };
            }
            alpha *= 0.5;
        }
        Attempt::NoDecrease
    }

    /// The trial at the step fraction `alpha` along `ws.dx` / `ws.dir` from the state.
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
    /// every term within its [`SolverHooks::max_jump`] (0 if a term refuses the step).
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
