//! Chord (simplified Newton) steps: the factor of an earlier Hessian (the last converged
//! state's, used by the tangent predictor, or an earlier iterate's) with the gradient here,
//! which costs a gradient instead of a Hessian and a factorisation. Taken only as a full
//! step that passes the line-search test and contracts the residual; otherwise Newton goes
//! on from the iterate as usual.

use tracing::trace;

use super::Rod;
use super::newton::{Iteration, NewtonRun};
use crate::energy::{base_frames_hinted, gravity_energy_abs};
use crate::error::{FailureReason, SolveError};

/// A chord step is taken only if it contracts the normalised residual below this ratio.
const CHORD_ACCEPT_RATIO: f64 = 0.5;
/// Chord steps go on while each contracts the residual by at least this ratio; after a slower
/// one the increment continues with Newton steps.
const CHORD_KEEP_RATIO: f64 = 0.01;

/// Outcome of [`Rod::chord_step`].
enum Chord {
    /// The trial is converged (residual and trial energy given); accept it and stop.
    Converged((f64, f64), f64),
    /// The trial passed the line-search test and contracted the residual by `ratio` to
    /// `residual` (its gradient is in `ws.grad2`).
    Accepted {
        energy: f64,
        ratio: f64,
        residual: (f64, f64),
    },
    /// Not a usable step: Newton goes on from the current state.
    Rejected,
}

impl Rod {
    /// The chord step of Newton's iteration `iter`, if chord steps are on, or if Newton is
    /// about to converge (`spec`: the residual of the speculative convergence check) and
    /// none was rejected in this increment: there the last steps then cost a triangular
    /// solve each instead of a Hessian and its factorisation (with terms always; without,
    /// after a shifted step or a chord step that contracted less than 100-fold). `None` when
    /// Newton takes a Newton step from this iterate.
    pub(super) fn chord_iteration(
        &mut self,
        run: &mut NewtonRun,
        iter: usize,
        spec: Option<(f64, f64)>,
    ) -> Result<Option<Iteration>, SolveError> {
        let chord_here = run.chord_on || (spec.is_some() && !run.chord_failed);
        if !(chord_here && self.ws.factor_ok && iter < run.max_it) {
            return Ok(None);
        }
        let res = match (spec, run.trial_grad.take()) {
            (Some(r), _) => r,
            (None, Some(r)) => self.take_trial_gradient(r),
            (None, None) => self.assemble_all(false),
        };
        if !(res.0.is_finite() && res.1.is_finite()) {
            return Err(self.failure(run, iter, FailureReason::NonFinite, res));
        }
        if run.converged(res) {
            self.ws.tangent_valid = true;
            return Ok(Some(Iteration::Converged(iter, res)));
        }
        match self.chord_step(res, run) {
            Chord::Converged(r, e) => {
                self.ws.solved_energy = Some(e + gravity_energy_abs(&self.model, &self.state.x));
                self.accept_trial();
                self.ws.tangent_valid = true;
                Ok(Some(Iteration::Converged(iter + 1, r)))
            }
            Chord::Accepted {
                energy,
                ratio,
                residual,
            } => {
                run.e_next = Some(energy + self.gravity_rebase());
                self.accept_trial();
                run.trial_grad = Some(residual);
                // Newton's quadratic prediction does not apply to chord steps.
                run.hist = (f64::INFINITY, f64::INFINITY);
                run.full_step = false;
                // Another chord step if they contract fast, or if one more at this
                // rate would converge (within half the tolerance).
                run.chord_on = ratio <= CHORD_KEEP_RATIO || ratio * run.norm(residual) <= 0.5;
                Ok(Some(Iteration::Next))
            }
            // Newton from this iterate.
            Chord::Rejected => {
                run.chord_failed = true;
                Ok(None)
            }
        }
    }

    /// Makes the gradient that [`Self::trial_residual`] left in `ws.grad2` for the trial just
    /// accepted the current gradient (fixed DOFs zeroed) and re-bases the frames, instead of
    /// assembling it again. Returns its residual `res`.
    fn take_trial_gradient(&mut self, res: (f64, f64)) -> (f64, f64) {
        let ws = &mut self.ws;
        base_frames_hinted(&self.state, &mut ws.frames, &ws.trial_frames);
        for ((g, g2), f) in ws.grad.iter_mut().zip(ws.grad2.iter()).zip(ws.fixed.iter()) {
            *g = if *f { 0.0 } else { *g2 };
        }
        res
    }

    /// One chord step from the current state with the factor in `ws.factor` and the gradient
    /// in `ws.grad` (residual `res`), leaving the trial in the workspace; the energy here is
    /// the run's `e_next` if known. See [`Chord`].
    fn chord_step(&mut self, res: (f64, f64), run: &NewtonRun) -> Chord {
        let slope = self.factor_direction();
        if !(slope.is_finite() && slope < 0.0) || self.step_cap() < 1.0 {
            return Chord::Rejected;
        }
        let Some(e0) = self.base_energy(run.e_next) else {
            return Chord::Rejected;
        };
        self.set_trial(1.0);
        let Some(e) = self.trial_energy() else {
            return Chord::Rejected;
        };
        let e_noise = 1e-12 * (e0.abs() + self.params.force_scale() * self.params.length);
        let descent = e <= e0 + self.settings.armijo * slope || -slope <= e_noise;
        if !descent {
            return Chord::Rejected;
        }
        let r = self.trial_residual();
        let ratio = run.norm(r) / run.norm(res);
        if !(ratio < CHORD_ACCEPT_RATIO) {
            return Chord::Rejected;
        }
        trace!(ratio, force = r.0, moment = r.1, "chord step accepted");
        if r.0 <= self.ws.eff_tol.0 && r.1 <= self.ws.eff_tol.1 {
            Chord::Converged(r, e)
        } else {
            Chord::Accepted {
                energy: e,
                ratio,
                residual: r,
            }
        }
    }
}
