//! The rod's energy, gradient and Hessian with its extra terms: assembled at the state (the
//! elastic Hessian reused while the rod has hardly moved), evaluated at the trial, and the
//! trial made the new state.

use tracing::trace;

use super::{Rod, with_lagged};
use crate::band::BandMatrix;
use crate::energy::{Frame, Parts, V3, assemble, base_frames_hinted, energy_trial};
#[cfg(doc)]
use crate::params::SolverSettings;
use crate::term::HessianSink;
#[cfg(doc)]
use crate::term::{PositionTerm, SolverHooks};

/// Writes node-position Hessian blocks of a [`PositionTerm`] into the interleaved band matrix.
struct BandSink<'a> {
    band: &'a mut BandMatrix,
}

impl HessianSink for BandSink<'_> {
    fn add_block(&mut self, i: usize, j: usize, block: &nalgebra::Matrix3<f64>) {
        if i.abs_diff(j) > 1 {
            debug_assert!(false, "HessianSink::add_block: |i - j| > 1");
            return;
        }
        if i >= j {
            let (p, q) = (4 * i, 4 * j);
            for r in 0..3 {
                for c in 0..3 {
                    if i != j || c <= r {
                        self.band.add_lower(p + r, q + c, block[(r, c)]);
                    }
                }
            }
        }
        // (i, j) with i < j is the transpose of the (j, i) block, which the term also adds.
    }
}

/// How far the rod has moved from where its elastic Hessian was kept (`at`: edge vectors and
/// first material directors there) to the edges and material frames `frames`: the largest
/// change of an edge vector over its rest length, or of a material director. Infinite if
/// nothing is kept.
fn elastic_drift(at: &[(V3, V3)], frames: &[Frame], rest_len: &[f64]) -> f64 {
    if at.len() != frames.len() {
        return f64::INFINITY;
    }
    let mut drift: f64 = 0.0;
    for (((e0, m0), f), l0) in at.iter().zip(frames).zip(rest_len) {
        let de = (f.t * f.len - e0).norm() / l0;
        let dm = (f.m1 - m0).norm();
        drift = drift.max(de).max(dm);
    }
    if drift.is_nan() { f64::INFINITY } else { drift }
}

impl Rod {
    /// Makes the trial (positions, angles, transported frames, twists) the new state.
    pub(super) fn accept_trial(&mut self) {
        let ws = &mut self.ws;
        self.state.x.copy_from_slice(&ws.trial.x);
        self.state.theta.copy_from_slice(&ws.trial.theta);
        for (d, f) in self.state.d1.iter_mut().zip(ws.trial_frames.iter()) {
            let v = f.d1 - f.t * f.d1.dot(&f.t);
            *d = v.normalize();
        }
        self.state.twist.copy_from_slice(&ws.trial_twist);
    }

    /// Gradient (and Hessian) of the total energy at the current state into the workspace.
    /// Returns the residual (force, moment) over the free DOFs, whose gradient entries it
    /// zeroes; the Hessian is unpinned. The built-in part of the Hessian is the one kept in
    /// `ws.hess_elastic` if the state has moved less than
    /// [`SolverSettings::hessian_reuse_drift`] since it was assembled (`ws.hess_reused`).
    pub(super) fn assemble_all(&mut self, want_hess: bool) -> (f64, f64) {
        let ws = &mut self.ws;
        base_frames_hinted(&self.state, &mut ws.frames, &ws.trial_frames);
        ws.grad.iter_mut().for_each(|g| *g = 0.0);
        // Without terms the chord steps reuse the whole factor instead.
        let reuse_limit = if self.terms.is_empty() {
            0.0
        } else {
            self.settings.hessian_reuse_drift
        };
        let drift = if want_hess && reuse_limit > 0.0 {
            elastic_drift(&ws.elastic_at, &ws.frames, &self.model.rest_len)
        } else {
            f64::INFINITY
        };
        // (Nothing kept is an infinite drift, never reused, whatever the limit.)
        let reuse = drift.is_finite() && drift <= reuse_limit;
        if want_hess {
            trace!(drift, reuse, "elastic Hessian");
            ws.hess_reused = reuse;
            if reuse {
                ws.reused_count += 1;
                ws.hess.clone_from(&ws.hess_elastic);
            } else {
                ws.hess.fill_zero();
            }
        }
        assemble(
            &self.model,
            Parts::ALL,
            &self.state,
            &ws.frames,
            &mut ws.grad,
            if want_hess && !reuse {
                Some(&mut ws.hess)
            } else {
                None
            },
        );
        if want_hess && !reuse && reuse_limit > 0.0 {
            ws.hess_elastic.clone_from(&ws.hess);
            ws.elastic_at.clear();
            ws.elastic_at
                .extend(ws.frames.iter().map(|f| (f.t * f.len, f.m1)));
        }
        if !self.terms.is_empty() {
            ws.node_grad.iter_mut().for_each(|g| *g = V3::zeros());
            let mut null = crate::term::NullSink;
            for term in with_lagged(&self.terms, &self.lagged) {
                if want_hess {
                    let mut sink = BandSink { band: &mut ws.hess };
                    term.accumulate(&self.state.x, &mut ws.node_grad, &mut sink);
                } else {
                    term.accumulate(&self.state.x, &mut ws.node_grad, &mut null);
                }
            }
            for (i, g) in ws.node_grad.iter().enumerate() {
                for k in 0..3 {
                    ws.grad[4 * i + k] += g[k];
                }
            }
        }
        let mut rf: f64 = 0.0;
        let mut rm: f64 = 0.0;
        for d in 0..ws.grad.len() {
            if ws.fixed[d] {
                ws.grad[d] = 0.0;
            } else {
                let g = ws.grad[d].abs();
                if d % 4 == 3 {
                    rm = if g.is_nan() { f64::NAN } else { rm.max(g) };
                } else {
                    rf = if g.is_nan() { f64::NAN } else { rf.max(g) };
                }
            }
        }
        (rf, rm)
    }

    /// Total energy of the trial in the workspace (positions/angles set) relative to the state
    /// as base; `None` if inadmissible.
    pub(super) fn trial_energy(&mut self) -> Option<f64> {
        let ws = &mut self.ws;
        let mut et = 0.0;
        for term in with_lagged(&self.terms, &self.lagged) {
            et += term.admissible_energy(&ws.trial.x)?;
        }
        let e = energy_trial(
            &self.model,
            Parts::ALL,
            &self.state,
            &ws.frames,
            &ws.trial.x,
            &ws.trial.theta,
            &mut ws.trial_frames,
            &mut ws.trial_twist,
        )?;
        let total = e + et;
        total.is_finite().then_some(total)
    }

    /// Residual (force, moment) at the trial (whose frames `trial_energy` computed), without
    /// allocating.
    pub(super) fn trial_residual(&mut self) -> (f64, f64) {
        let ws = &mut self.ws;
        let st = &mut ws.scratch;
        st.x.copy_from_slice(&ws.trial.x);
        st.theta.copy_from_slice(&ws.trial.theta);
        for (d, f) in st.d1.iter_mut().zip(ws.trial_frames.iter()) {
            *d = f.d1;
        }
        st.twist.copy_from_slice(&ws.trial_twist);
        // `trial_energy` built these frames from the same edges, directors and angles: they
        // are the scratch state's own frames.
        ws.scratch_frames.clone_from_slice(&ws.trial_frames);
        let g = &mut ws.grad2;
        g.iter_mut().for_each(|v| *v = 0.0);
        assemble(&self.model, Parts::ALL, st, &ws.scratch_frames, g, None);
        if !self.terms.is_empty() {
            let ng = &mut ws.node_grad;
            ng.iter_mut().for_each(|v| *v = V3::zeros());
            let mut null = crate::term::NullSink;
            for term in with_lagged(&self.terms, &self.lagged) {
                term.accumulate(&st.x, ng, &mut null);
            }
            for (i, v) in ng.iter().enumerate() {
                for k in 0..3 {
                    g[4 * i + k] += v[k];
                }
            }
        }
        let (mut rf, mut rm): (f64, f64) = (0.0, 0.0);
        for d in 0..g.len() {
            if ws.fixed[d] {
                continue;
            }
            let v = g[d].abs();
            if d % 4 != 3 {
                rf = if v.is_nan() { f64::NAN } else { rf.max(v) };
            } else {
                rm = if v.is_nan() { f64::NAN } else { rm.max(v) };
            }
        }
        (rf, rm)
    }

    /// Energy at the current state on the trial's scale: `carried` (the accepted trial's
    /// energy, re-based) if known, else evaluated exactly as the trials are. `None` if not
    /// finite or inadmissible.
    pub(super) fn base_energy(&mut self, carried: Option<f64>) -> Option<f64> {
        if carried.is_some() {
            return carried;
        }
        self.ws.trial.x.copy_from_slice(&self.state.x);
        self.ws.trial.theta.copy_from_slice(&self.state.theta);
        self.trial_energy()
    }

    /// What to add to a trial's energy to measure it from the trial as the new base: the
    /// gravity potential is measured from the current positions.
    pub(super) fn gravity_rebase(&self) -> f64 {
        self.ws
            .trial
            .x
            .iter()
            .zip(self.state.x.iter())
            .zip(self.model.mass.iter())
            .map(|((p, q), m)| m * self.model.gravity.dot(&(p - q)))
            .sum()
    }
}
