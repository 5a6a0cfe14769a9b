//! The regularised factorisation of the Newton matrix: the band Cholesky of the Hessian,
//! and where it is not positive definite, in turn, the whole Hessian in place of a reused
//! elastic one, the stretch projection, the modified Cholesky (Gill, Murray and Wright) and a
//! growing diagonal shift `λ diag|H|`. With lagged terms (friction) a projected factor
//! counts as a shifted one for the slow-step switch, and a run switched to the modified
//! Cholesky tries it before the projection: friction holds a compressed cable in place
//! where it would buckle without, and the projection of its compressed edges then made
//! Newton converge linearly (rate about 0.8, 60 to 80 iterations a solve on the Task C
//! teaching path with μ = 0.3; 10 to 20 with the modified Cholesky). Without lagged terms
//! the order is as it was.

use tracing::trace;

use super::Rod;
use super::newton::NewtonRun;
use crate::energy;
use crate::error::{FailureReason, SolveError};

/// Relative pivot floor of the modified Cholesky: a failing pivot is replaced by at least
/// this fraction of its row's diagonal (smaller floors let nearly singular modified factors
/// through, whose steps are then cut to nothing by the step caps).
const PIVOT_FLOOR: f64 = 0.1;

/// Most growths of the shift `λ` before Newton gives up.
const MAX_SHIFTS: usize = 30;

impl Rod {
    /// Factorises the Newton matrix of the current iterate (`ws.hess`, residual `res`) into
    /// `ws.factor`, regularised where the band Cholesky fails, and leaves the exact Hessian
    /// in `ws.hess`. Sets the run's shift and `ws.factor_ok` (an unregularised factor).
    ///
    /// # Errors
    /// [`FailureReason::Regularisation`] if no shift makes the matrix positive definite.
    pub(super) fn factor_regularised(
        &mut self,
        run: &mut NewtonRun,
        iter: usize,
        res: (f64, f64),
    ) -> Result<(), SolveError> {
        let mut lambda = 0.0;
        let mut tries = 0;
        let mut projected = false;
        let mut modified = false;
        let mut gmw_tried = false;
        let lagged = !self.lagged.is_empty();
        loop {
            if self.shifted_cholesky(lambda) {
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
            // With lagged terms (friction) a slow run goes to the modified Cholesky of the
            // exact Hessian before the stretch projection (see `NewtonRun::record`).
            if lagged && !gmw_tried && run.use_gmw {
                gmw_tried = true;
                self.ws.hess_saved.clone_from(&self.ws.hess);
                if self.modified_cholesky() {
                    modified = true;
                    break;
                }
            }
            if !projected {
                projected = true;
                if self.project_stretch() {
                    modified = true;
                    continue;
                }
            }
            if !gmw_tried && run.use_gmw {
                gmw_tried = true;
                if self.modified_cholesky() {
                    modified = true;
                    break;
                }
            }
            lambda = if lambda == 0.0 {
                (run.lambda_prev * 0.1).max(1e-8)
            } else {
                lambda * 10.0
            };
            tries += 1;
            if tries > MAX_SHIFTS {
                return Err(self.failure(run, iter, FailureReason::Regularisation, res));
            }
        }
        if projected {
            // The exact Hessian again (the tangent predictor and the rounding floor read
            // it).
            self.ws.hess.clone_from(&self.ws.hess_saved);
        }
        run.lambda_prev = lambda;
        run.shifted = lambda > 0.0 || (lagged && projected);
        self.ws.factor_ok = lambda == 0.0 && !modified;
        Ok(())
    }

    /// The band Cholesky of `ws.hess` with the free diagonal shifted by
    /// `λ (|H_dd| + 1e-12)` into `ws.factor` (the fixed DOFs pinned); whether it succeeded.
    fn shifted_cholesky(&mut self, lambda: f64) -> bool {
        let ws = &mut self.ws;
        for d in 0..ws.grad.len() {
            ws.shift[d] = if ws.fixed[d] {
                0.0
            } else {
                lambda * (ws.hess.diag(d).abs() + 1e-12)
            };
        }
        ws.factor.cholesky_from(&ws.hess, &ws.shift, &ws.fixed)
    }

    /// First remedy: drop the negative (compressive) transverse stretching stiffness from
    /// `ws.hess`, the usual source of indefiniteness in a slack cable, keeping the exact
    /// Hessian in `ws.hess_saved`. Whether any edge was compressed (else `ws.hess` is as it
    /// was).
    fn project_stretch(&mut self) -> bool {
        let ws = &mut self.ws;
        ws.hess_saved.clone_from(&ws.hess);
        energy::add_stretch_projection(&self.model, &ws.frames, &ws.fixed, &mut ws.hess)
    }

    /// Second remedy: a modified Cholesky factorisation of the exact Hessian
    /// (`ws.hess_saved`) into `ws.factor`, which changes only the pivots of the rows where it
    /// is indefinite. A saddle whose unstable modes are orthogonal to the gradient (a planar
    /// cable pressed onto the board, unstable to sideways buckling but held in its plane by
    /// symmetry) then still gets the exact Newton step in the other modes and converges
    /// quadratically, where the uniform shift would slow every mode down (linear
    /// convergence at a rate near 1). Whether it succeeded.
    fn modified_cholesky(&mut self) -> bool {
        let ws = &mut self.ws;
        match ws
            .factor
            .modified_cholesky_from(&ws.hess_saved, PIVOT_FLOOR, &ws.fixed)
        {
            Some(pivots) => {
                trace!(pivots, "modified Cholesky");
                true
            }
            None => false,
        }
    }
}
