//! The convergence test: the nominal force and moment tolerances, and the rounding floor of
//! the gradient at stiff contacts, within which Newton stops when it stagnates.

use tracing::debug;

use super::newton::Iteration;
use super::{HALF_BANDWIDTH, Rod};
#[cfg(doc)]
use crate::params::SolverSettings;

/// Multiple of the estimated rounding floor of a gradient component added to its tolerance.
const NOISE_FACTOR: f64 = 2.0;

impl Rod {
    /// Force tolerance of the convergence test (see [`SolverSettings::force_tolerance_rel`]).
    pub fn force_tolerance(&self) -> f64 {
        self.settings.force_tolerance_rel * self.params.force_scale()
            + self.settings.force_tolerance_abs
    }

    /// Moment tolerance of the convergence test: the force tolerance times the rod length.
    pub fn moment_tolerance(&self) -> f64 {
        self.force_tolerance() * self.params.length
    }

    /// Whether the current iterate's gradient (`ws.grad`) is within its rounding floor
    /// (after [`Self::update_tolerances`]).
    pub(super) fn at_rounding_floor(&mut self, tol_f: f64, tol_m: f64) -> bool {
        self.update_tolerances(tol_f, tol_m);
        scaled_residual(&self.ws.grad, &self.ws.tol, &self.ws.fixed) <= 1.0
    }

    /// Per-DOF stagnation tolerances from the Hessian of the current iterate (`ws.hess`,
    /// unpinned): `tol_d = base_d + NOISE_FACTOR · ε Σ_j |H_dj| |q_j|`, where `base_d` is the
    /// force (moment) tolerance. The second term is the rounding floor of the gradient
    /// component `d`: every DOF value `q_j` is only known to about `ε |q_j|`, and the gradient
    /// responds with the stiffness `H_dj`. Stiff contacts make it large (a barrier at a gap of
    /// 1e-5 has a stiffness of ~2e9 at coordinates of ~100 mm: ~3e-5 force units, above the
    /// default tolerance of 4e-6); elsewhere it is far below `base_d`. Newton still aims at
    /// `base_d` and stops at `tol_d` only when it stagnates there.
    fn update_tolerances(&mut self, tol_f: f64, tol_m: f64) {
        let ws = &mut self.ws;
        let nd = ws.tol.len();
        let kd = HALF_BANDWIDTH;
        let n = self.state.x.len();
        let q = |j: usize| -> f64 {
            let i = j / 4;
            if j % 4 == 3 {
                self.state.theta[i]
            } else {
                self.state.x[i][j % 4]
            }
        };
        debug_assert_eq!(nd, 4 * n - 1);
        let (mut ef, mut em): (f64, f64) = (tol_f, tol_m);
        for d in 0..nd {
            let lo = d.saturating_sub(kd);
            let hi = (d + kd).min(nd - 1);
            let mut sigma = 0.0;
            for j in lo..=hi {
                sigma += ws.hess.get(d, j).abs() * q(j).abs();
            }
            let noise = NOISE_FACTOR * f64::EPSILON * sigma;
            let t = if d % 4 == 3 { tol_m } else { tol_f }
                + if noise.is_finite() { noise } else { 0.0 };
            ws.tol[d] = t;
            if !ws.fixed[d] {
                if d % 4 == 3 {
                    em = em.max(t);
                } else {
                    ef = ef.max(t);
                }
            }
        }
        ws.floor_tol = (ef, em);
    }

    /// Ends Newton at the current iterate, converged to within the rounding floor of the
    /// gradient (its Hessian is in `hess`, kept for the tangent predictor).
    pub(super) fn stop_at_floor(&mut self, iter: usize, res: (f64, f64)) -> Iteration {
        debug!(
            iter,
            force = res.0,
            moment = res.1,
            tolerance = ?self.ws.floor_tol,
            "newton stopped at the rounding floor"
        );
        self.ws.eff_tol = self.ws.floor_tol;
        self.ws.tangent_valid = true;
        Iteration::Converged(iter, res)
    }
}

/// `max_d |g_d| / tol_d` over the free DOFs (NaN propagates).
fn scaled_residual(g: &[f64], tol: &[f64], fixed: &[bool]) -> f64 {
    let mut m: f64 = 0.0;
    for d in 0..g.len() {
        if fixed[d] {
            continue;
        }
        let v = g[d].abs() / tol[d];
        if v.is_nan() {
            return f64::NAN;
        }
        m = m.max(v);
    }
    m
}
