//! Chord (simplified Newton) steps: the factor of an earlier Hessian (the last converged
//! state's, used by the tangent predictor, or an earlier iterate's) with the gradient here,
//! which costs a gradient instead of a Hessian and a factorisation.

use tracing::trace;

use super::Rod;
use crate::energy::base_frames_hinted;

/// A chord step is taken only if it contracts the normalised residual below this ratio.
const CHORD_ACCEPT_RATIO: f64 = 0.5;
/// Chord steps go on while each contracts the residual by at least this ratio; after a slower
/// one the increment continues with Newton steps.
pub(super) const CHORD_KEEP_RATIO: f64 = 0.01;

/// Outcome of [`Rod::chord_step`].
pub(super) enum Chord {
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
    /// Makes the gradient that [`Self::trial_residual`] left in `ws.grad2` for the trial just
    /// accepted the current gradient (fixed DOFs zeroed) and re-bases the frames, instead of
    /// assembling it again. Returns its residual `res`.
    pub(super) fn take_trial_gradient(&mut self, res: (f64, f64)) -> (f64, f64) {
        let ws = &mut self.ws;
        base_frames_hinted(&self.state, &mut ws.frames, &ws.trial_frames);
        for ((g, g2), f) in ws.grad.iter_mut().zip(ws.grad2.iter()).zip(ws.fixed.iter()) {
            *g = if *f { 0.0 } else { *g2 };
        }
        res
    }

    /// One chord step from the current state with the factor in `ws.factor` and the gradient
    /// in `ws.grad` (residual `res`), leaving the trial in the workspace. See [`Chord`].
    pub(super) fn chord_step(
        &mut self,
        res: (f64, f64),
        carried: Option<f64>,
        norm: &dyn Fn((f64, f64)) -> f64,
    ) -> Chord {
        let slope = self.factor_direction();
        if !(slope.is_finite() && slope < 0.0) || self.step_cap() < 1.0 {
            return Chord::Rejected;
        }
        let Some(e0) = self.base_energy(carried) else {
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
        let ratio = norm(r) / norm(res);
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
