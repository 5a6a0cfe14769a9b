//! The secant stiffness of the Newton step: the terms may stiffen the Newton matrix by
//! rank-one terms for the step ([`SolverHooks::stiffen_step`]), and the stiffened step is
//! taken by Woodbury with the factor there is.

use nalgebra::Vector3;
use tracing::trace;

use super::Rod;
use crate::band::BandMatrix;
#[cfg(doc)]
use crate::term::SolverHooks;
use crate::term::{Compliance, NodeVector, Stiffening};

/// `M⁻¹ a` with the factor of the current Newton matrix, for [`SolverHooks::stiffen_step`];
/// keeps every answer (`a` and `M⁻¹ a` over all DOFs) for the Woodbury update.
struct FactorCompliance<'a> {
    factor: &'a BandMatrix,
    fixed: &'a [bool],
    answers: &'a mut Vec<(NodeVector, Vec<f64>)>,
}

/// The entries of the node vector `a` on the free position DOFs, as `(DOF, value)` (every
/// node of `a` must be in range).
fn free_entries<'a>(
    a: &'a [(usize, Vector3<f64>)],
    fixed: &'a [bool],
) -> impl Iterator<Item = (usize, f64)> + 'a {
    a.iter()
        .flat_map(|(node, v)| (0..3).map(move |k| (4 * node + k, v[k])))
        .filter(|(d, _)| !fixed[*d])
}

impl FactorCompliance<'_> {
    /// `M⁻¹ a` over all DOFs (`None` for entries out of range or not finite).
    fn solve(&self, a: &[(usize, Vector3<f64>)]) -> Option<Vec<f64>> {
        let nd = self.fixed.len();
        if !a
            .iter()
            .all(|(node, v)| 4 * node + 2 < nd && v.iter().all(|c| c.is_finite()))
        {
            return None;
        }
        let mut rhs = vec![0.0; nd];
        for (d, v) in free_entries(a, self.fixed) {
            rhs[d] += v;
        }
        self.factor.solve_in_place(&mut rhs);
        Some(rhs)
    }

    /// `M⁻¹ a`, from the answers so far if `a` was asked before.
    fn answer(&mut self, a: &[(usize, Vector3<f64>)]) -> Option<usize> {
        if let Some(i) = self.answers.iter().position(|(q, _)| q.as_slice() == a) {
            return Some(i);
        }
        let u = self.solve(a)?;
        self.answers.push((a.to_vec(), u));
        Some(self.answers.len() - 1)
    }
}

impl Compliance for FactorCompliance<'_> {
    fn displacement(&mut self, a: &[(usize, Vector3<f64>)], out: &mut [Vector3<f64>]) -> bool {
        if 4 * out.len() != self.fixed.len() + 1 {
            return false;
        }
        let Some(i) = self.answer(a) else {
            return false;
        };
        let u = &self.answers[i].1;
        for (k, o) in out.iter_mut().enumerate() {
            *o = Vector3::new(u[4 * k], u[4 * k + 1], u[4 * k + 2]);
        }
        true
    }
}

impl Rod {
    /// Lets the terms stiffen the Newton matrix for the direction in `ws.dir` / `ws.dx`
    /// ([`SolverHooks::stiffen_step`]) and replaces the direction by that of the stiffened
    /// matrix `M + A K Aᵀ`: `dir - U (K⁻¹ + Aᵀ U)⁻¹ Aᵀ dir` with `U = M⁻¹ A` (Woodbury; the
    /// factor of `M` stays). Returns the new slope `g · dir`, or `None` if nothing changed
    /// (no stiffening, or the stiffened step would not be a descent direction).
    pub(super) fn stiffen_for_terms(&mut self) -> Option<f64> {
        if self.terms.is_empty() {
            return None;
        }
        let ws = &mut self.ws;
        let mut answers = Vec::new();
        let mut comp = FactorCompliance {
            factor: &ws.factor,
            fixed: &ws.fixed,
            answers: &mut answers,
        };
        let mut rank_one: Vec<(usize, f64)> = Vec::new();
        for term in &self.terms {
            for Stiffening {
                direction,
                stiffness,
            } in term.stiffen_step(&self.state.x, &ws.dx, &mut comp)
            {
                if !(stiffness.is_finite() && stiffness != 0.0) {
                    continue;
                }
                if let Some(i) = comp.answer(&direction) {
                    rank_one.push((i, stiffness));
                }
            }
        }
        let r = rank_one.len();
        if r == 0 {
            return None;
        }
        // a_i · v over the free position DOFs.
        let dot = |a: &[(usize, Vector3<f64>)], v: &[f64]| -> f64 {
            free_entries(a, &ws.fixed).map(|(d, f)| f * v[d]).sum()
        };
        let mut small = nalgebra::DMatrix::<f64>::zeros(r, r);
        let mut y = nalgebra::DVector::<f64>::zeros(r);
        for (p, (ip, kp)) in rank_one.iter().enumerate() {
            let ap = &answers[*ip].0;
            y[p] = dot(ap, &ws.dir);
            for (q, (iq, _)) in rank_one.iter().enumerate() {
                small[(p, q)] = dot(ap, &answers[*iq].1);
            }
            small[(p, p)] += 1.0 / kp;
        }
        let small = (&small + small.transpose()) * 0.5;
        let z = small.lu().solve(&y)?;
        if !z.iter().all(|v| v.is_finite()) {
            return None;
        }
        let unstiffened = ws.dir.clone();
        for (p, (ip, _)) in rank_one.iter().enumerate() {
            let u = &answers[*ip].1;
            for (d, ud) in ws.dir.iter_mut().zip(u.iter()) {
                *d -= z[p] * ud;
            }
        }
        let slope = ws.take_direction();
        if !(slope.is_finite() && slope < 0.0) {
            trace!(
                rank = r,
                slope, "stiffened step is no descent direction: not taken"
            );
            ws.dir = unstiffened;
            ws.take_direction();
            return None;
        }
        trace!(rank = r, "Newton step stiffened");
        Some(slope)
    }
}
