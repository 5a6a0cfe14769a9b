//! The contact set as a term of the rod: its energy and derivatives ([`PositionTerm`]), and
//! its [`SolverHooks`]: admissibility, the step bounds (`max_step` by conservative
//! advancement, `max_jump`), the predictor correction, the secant stiffness of the Newton
//! step and the check of a gripper target.

use nalgebra::{Point3, Vector3};

#[cfg(doc)]
use super::Obstacle;
use super::pairs::Active;
use super::segment::segment_distance;
use super::{
    ContactSet, MAX_ADVANCE_ITER, MAX_SECANT_PAIRS, PREDICTION_GAP_FACTOR, PREDICTION_PASSES,
    SECANT_TRIGGER, STEP_FRACTION, bounding_box, check_finite,
};
use crate::term::{
    Compliance, HessianSink, Lagged, NodeVector, PositionTerm, SolverHooks, Stiffening,
};

/// Conservative advancement of one pair along `x + t dx`: the largest `t <= cap` found such
/// that the gap provably stays above `(1 - STEP_FRACTION) g0` on `[0, t]`.
///
/// The element moves with mean velocity `mean` plus a deformation whose points move at most
/// `half_spread` (`|dx_{k+1} - dx_k| / 2` for a segment, 0 for a node). The gap of the
/// rigidly translated element is convex in `t` (signed distance to a convex set, minimised
/// over the segment), hence above its tangent `g + τ n·mean`, and the deformation changes it
/// at most by `τ half_spread` (distance is 1-Lipschitz). So from the current `t` the gap
/// decreases at most at the rate `half_spread - n·mean`; we advance by the time to reach the
/// floor at that rate, re-evaluate, and repeat.
fn advance(
    g0: f64,
    n0: Vector3<f64>,
    mean: &Vector3<f64>,
    half_spread: f64,
    cap: f64,
    gap_at: impl Fn(f64) -> (f64, Vector3<f64>),
) -> f64 {
    let floor = (1.0 - STEP_FRACTION) * g0;
    let (mut t, mut g, mut n) = (0.0, g0, n0);
    for _ in 0..MAX_ADVANCE_ITER {
        let rate = half_spread - n.dot(mean);
        if rate <= 0.0 {
            return cap;
        }
        let dt = (g - floor) / rate;
        if t + dt >= cap {
            return cap;
        }
        t += dt;
        (g, n) = gap_at(t);
        if g - floor <= 1e-9 * (g0 - floor) {
            break;
        }
    }
    t
}

impl PositionTerm for ContactSet {
    fn energy(&self, x: &[Point3<f64>]) -> f64 {
        self.evaluate(x, None, None)
    }

    fn accumulate(
        &self,
        x: &[Point3<f64>],
        grad: &mut [Vector3<f64>],
        hess: &mut dyn HessianSink,
    ) -> f64 {
        self.evaluate(x, Some((grad, hess)), None)
    }
}

impl SolverHooks for ContactSet {
    /// The lagged friction of the increment from `start` (see the module documentation):
    /// `None` when no obstacle has friction, so a frictionless set solves as without it.
    fn lagged_term(&self, start: &[Point3<f64>], at: &[Point3<f64>]) -> Option<Lagged> {
        self.lagged_friction(start, at)
    }

    /// Refuses a clamped edge (the capsule between the two held nodes) that touches or
    /// enters an obstacle: its gap must be > 0 for every obstacle.
    fn check_clamp(&self, end: crate::End, nodes: [Point3<f64>; 2]) -> Result<(), String> {
        check_finite(&nodes).map_err(|e| e.to_string())?;
        let (lo, hi) = bounding_box(&nodes).unwrap_or_default();
        for (oi, o) in self.obstacles.iter().enumerate() {
            // Broad phase: beyond the radius along an axis, every gap is positive.
            if o.far_from_box(&lo, &hi, self.radius) {
                continue;
            }
            let min_gap = self
                .element_gaps(oi, &nodes)
                .iter()
                .map(|eg| eg.gap)
                .fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.min(g))));
            if let Some(gap) = min_gap
                && gap <= 0.0
            {
                return Err(format!(
                    "the cable it holds at the {end:?} end (nodes at {:?} and {:?}) would be \
                     {:.4} inside obstacle `{}` (gap {gap:.4}, rule: gap > 0)",
                    [nodes[0].x, nodes[0].y, nodes[0].z],
                    [nodes[1].x, nodes[1].y, nodes[1].z],
                    -gap,
                    o.name()
                ));
            }
        }
        Ok(())
    }

    /// One evaluation: the barrier energy is finite exactly where every gap is positive and
    /// every position finite, which is [`Self::admissible`] (elements outside the activation
    /// margin have positive gaps; the others are evaluated exactly).
    fn admissible_energy(&self, x: &[Point3<f64>]) -> Option<f64> {
        let e = self.energy(x);
        e.is_finite().then_some(e)
    }

    /// No node moves by more than [`JUMP_FRACTION`](super::JUMP_FRACTION) of the narrowest
    /// [`Obstacle::min_width`] plus the cable diameter. A cable that is admissible (every gap
    /// positive) before and after cannot have got to the other side of a convex obstacle by
    /// moves shorter than a fraction of its width; the straight path may cut the thin sliver
    /// along the surface that a sliding contact's chord cuts, which is no crossing.
    /// Half-spaces impose nothing: the straight path between two admissible points stays
    /// above the plane. Invalid input gives `f64::MIN_POSITIVE`, like [`Self::max_step`].
    fn max_jump(&self, x: &[Point3<f64>], dx: &[Vector3<f64>]) -> f64 {
        if x.len() != dx.len() || !dx.iter().all(|v| v.iter().all(|c| c.is_finite())) {
            return f64::MIN_POSITIVE;
        }
        let limit = self.jump_limit;
        if limit == f64::INFINITY {
            return 1.0;
        }
        let largest = dx.iter().map(|v| v.norm()).fold(0.0, f64::max);
        if largest <= limit {
            1.0
        } else {
            (limit / largest).max(f64::MIN_POSITIVE)
        }
    }

    /// Every element (a node for a half-space, a segment otherwise) inside the activation
    /// band in `x_old` keeps its gap within a factor [`PREDICTION_GAP_FACTOR`] of the old one
    /// in `x_new`: it is translated along its contact normal to the nearest gap in
    /// `[g_old / f, f g_old]`, in up to 4 passes (a node shared by two
    /// corrected segments gets the mean of their translations, which the next pass refines).
    /// A linear prediction both opens the gaps of a cable sliding around a peg (by `δ² / 2R`,
    /// where the stiff barrier then pulls hard) and can push a node resting on the board
    /// through it. If the corrected configuration is not admissible, `x_new` is left as it
    /// was; so it is for mismatched or non-finite input, and for an inadmissible `x_old`.
    /// Elements outside the band are never moved.
    fn correct_prediction(&self, x_old: &[Point3<f64>], x_new: &mut [Point3<f64>]) {
        let n = x_old.len();
        if n < 2 || x_new.len() != n || check_finite(x_old).is_err() || check_finite(x_new).is_err()
        {
            return;
        }
        let r = self.radius;
        // The elements in the band at x_old with their gaps there: (obstacle, element,
        // node-based, gap). (An inadmissible x_old has nothing worth keeping.)
        let Ok(pairs) = self.all_pairs(x_old) else {
            return;
        };
        if pairs.is_empty() {
            return;
        }
        let raw = x_new.to_vec();
        let f = PREDICTION_GAP_FACTOR;
        let mut shift = vec![(Vector3::zeros(), 0.0); n];
        let mut changed = false;
        for _ in 0..PREDICTION_PASSES {
            shift.iter_mut().for_each(|s| *s = (Vector3::zeros(), 0.0));
            let mut moved = false;
            for (oi, k, node, before) in pairs.iter().map(Active::element) {
                let o = &self.obstacles[oi];
                let (g, normal) = if node {
                    let d = o.closest_feature(&x_new[k]).eval(&x_new[k], false);
                    (d.phi - r, d.normal)
                } else {
                    let d = segment_distance(o, &x_new[k], &x_new[k + 1], false).at;
                    (d.phi - r, d.normal)
                };
                let goal = g.clamp(before / f, before * f);
                if goal == g {
                    continue;
                }
                let v = normal * (goal - g);
                if !v.iter().all(|c| c.is_finite()) {
                    continue;
                }
                moved = true;
                for m in if node { k..k + 1 } else { k..k + 2 } {
                    shift[m].0 += v;
                    shift[m].1 += 1.0;
                }
            }
            if !moved {
                break;
            }
            changed = true;
            for (p, (v, w)) in x_new.iter_mut().zip(&shift) {
                if *w > 0.0 {
                    *p += v / *w;
                }
            }
        }
        // Unchanged, `x_new` is as admissible as it was; the trial checks it anyway.
        if changed && !self.admissible(x_new) {
            x_new.copy_from_slice(&raw);
        }
    }

    /// The pairs in the activation band at `x` whose gap the linear step `dx` would change
    /// by more than [`SECANT_TRIGGER`] of its gap `g0` are treated together: with their gap
    /// gradients `A`, the compliances `C = Aᵀ M⁻¹ A` of the Newton matrix and (Woodbury,
    /// removing the pairs' own tangent stiffnesses `K0 = diag b''(g0)`) the structure's push
    /// and compliance without them give the gaps `g*` at which the barrier balances the
    /// linear structure (a small convex problem in the contact forces; a pair may let go).
    /// Each pair's stiffness along its gradient then becomes the secant
    /// `(F(g*) - F(g0)) / (g0 - g*)`,
    /// by adding its difference to `b''(g0)` times `a aᵀ`: the new step lands the pairs
    /// exactly at `g*`. The barrier's force is convex in the gap, so the secant is stiffer
    /// than the tangent for a pair that takes up load and softer (but positive) for one
    /// that is unloaded; the stiffened matrix is positive definite whenever the one without
    /// the pairs' stiffness is, which is checked (else nothing is stiffened). Nothing is
    /// stiffened when an obstacle has friction (see the body).
    fn stiffen_step(
        &self,
        x: &[Point3<f64>],
        dx: &[Vector3<f64>],
        compliance: &mut dyn Compliance,
    ) -> Vec<Stiffening> {
        use nalgebra::{DMatrix, DVector};
        // With friction the steps of a re-solve change the gaps of tens of pairs resting on
        // the board at once (the Task C re-solve with μ = 0.3: about 100 µs a call) and the
        // stiffening saves no Newton iteration there (measured: 13.7 per 1 mm re-solve with
        // it, 14.1 without), so it is left out; it never changes the equilibrium.
        if x.len() != dx.len() || check_finite(x).is_err() || self.has_friction() {
            return Vec::new();
        }
        let Ok(pairs) = self.all_pairs(x) else {
            return Vec::new();
        };
        let b = &self.params;
        // (g0, Δg, gradient entries) of the pairs whose gap the step changes too much.
        let mut hit: Vec<(f64, f64, NodeVector)> = Vec::new();
        for pair in pairs.iter() {
            let (g0, dg) = (pair.element().3, pair.gap_change(dx));
            if !(dg.abs() > SECANT_TRIGGER * g0) {
                continue;
            }
            hit.push((g0, dg, pair.gap_gradient()));
        }
        let m = hit.len();
        if m == 0 || m > MAX_SECANT_PAIRS {
            if m > 0 {
                tracing::debug!(
                    pairs = m,
                    "contact: too many pairs for the secant stiffness"
                );
            }
            return Vec::new();
        }
        let mut c = DMatrix::<f64>::zeros(m, m);
        let mut u = vec![Vector3::zeros(); x.len()];
        for (i, (_, _, ai)) in hit.iter().enumerate() {
            if !compliance.displacement(ai, &mut u) {
                return Vec::new();
            }
            for (j, (_, _, aj)) in hit.iter().enumerate() {
                c[(j, i)] = aj.iter().map(|(k, v)| v.dot(&u[*k])).sum();
            }
        }
        let c = (&c + c.transpose()) * 0.5;
        let g0: Vec<f64> = hit.iter().map(|h| h.0).collect();
        let dg = DVector::from_iterator(m, hit.iter().map(|h| h.1));
        let k0inv = DMatrix::from_diagonal(&DVector::from_iterator(
            m,
            g0.iter().map(|g| 1.0 / b.second_derivative(*g)),
        ));
        // (K0⁻¹ - C)⁻¹: positive definite exactly when the matrix without the pairs' tangent
        // stiffness is (along the pairs).
        let Some(w) = (&k0inv - &c).cholesky().map(|ch| ch.inverse()) else {
            tracing::trace!(?c, ?k0inv, "contact: no Woodbury");
            return Vec::new();
        };
        let c_rest = &c + &c * &w * &c;
        let push = &dg + &c * (&w * &dg);
        let Some(g) = b.balanced_gaps(&g0, push.as_slice(), &c_rest) else {
            tracing::trace!(?g0, ?push, ?c_rest, "contact: no balance");
            return Vec::new();
        };
        let mut out = Vec::with_capacity(2 * m);
        for ((g0, _, a), g) in hit.into_iter().zip(g) {
            let (f0, f) = (-b.derivative(g0), -b.derivative(g));
            let secant = (f - f0) / (g0 - g);
            let extra = secant - b.second_derivative(g0);
            if !(secant > 0.0 && extra.is_finite() && extra != 0.0) {
                continue;
            }
            tracing::trace!(g0, g, secant, "contact: secant stiffness");
            out.push(Stiffening {
                direction: a,
                stiffness: extra,
            });
        }
        out
    }

    /// Exact for half-space nodes, conservative advancement with a convexity-based rate
    /// bound for segments (see the module doc). Pairs that are already at `gap <= 0` impose no bound (the state is
    /// inadmissible anyway). Invalid input (length mismatch, non-finite values) gives the
    /// smallest positive step, `f64::MIN_POSITIVE`, and logs an error.
    fn max_step(&self, x: &[Point3<f64>], dx: &[Vector3<f64>]) -> f64 {
        if x.len() != dx.len()
            || check_finite(x).is_err()
            || !dx.iter().all(|v| v.iter().all(|c| c.is_finite()))
        {
            tracing::error!(
                nodes = x.len(),
                steps = dx.len(),
                "contact: max_step got a length mismatch or non-finite input"
            );
            return f64::MIN_POSITIVE;
        }
        let r = self.radius;
        let mut alpha: f64 = 1.0;
        // Broad phase: the box of the cable at both ends of the step.
        let Some((lo, hi)) = bounding_box(
            x.iter()
                .chain(&x.iter().zip(dx).map(|(p, d)| p + d).collect::<Vec<_>>()),
        ) else {
            return alpha;
        };
        for o in &self.obstacles {
            if o.far_from_box(&lo, &hi, r) {
                continue;
            }
            if let Some((normal, offset)) = o.plane() {
                for (p, d) in x.iter().zip(dx) {
                    let g0 = normal.dot(&p.coords) - offset - r;
                    let rate = normal.dot(d);
                    if g0 > 0.0 && rate < 0.0 {
                        alpha = alpha.min(STEP_FRACTION * g0 / -rate);
                    }
                }
            } else if x.len() == 1 {
                let (p, d) = (&x[0], &dx[0]);
                if *d == Vector3::zeros() || o.far_from(&[p, &(p + d)], r) {
                    continue;
                }
                let gap = |t: f64| {
                    let q = p + d * t;
                    let f = o.closest_feature(&q).eval(&q, false);
                    (f.phi - r, f.normal)
                };
                let (g0, n0) = gap(0.0);
                if g0 > 0.0 {
                    alpha = advance(g0, n0, d, 0.0, alpha, gap);
                }
            } else {
                for k in 0..x.len() - 1 {
                    let (a, b, da, db) = (&x[k], &x[k + 1], &dx[k], &dx[k + 1]);
                    if (*da == Vector3::zeros() && *db == Vector3::zeros())
                        || o.far_from(&[a, b, &(a + da), &(b + db)], r)
                    {
                        continue;
                    }
                    let gap = |t: f64| {
                        let d = segment_distance(o, &(a + da * t), &(b + db * t), false);
                        (d.at.phi - r, d.at.normal)
                    };
                    let (g0, n0) = gap(0.0);
                    if g0 > 0.0 {
                        let mean = (da + db) * 0.5;
                        let half_spread = 0.5 * (db - da).norm();
                        alpha = advance(g0, n0, &mean, half_spread, alpha, gap);
                    }
                }
            }
        }
        alpha.max(f64::MIN_POSITIVE)
    }

    /// Every gap is strictly positive (the barrier is infinite at contact) and all
    /// positions are finite.
    fn admissible(&self, x: &[Point3<f64>]) -> bool {
        if check_finite(x).is_err() {
            return false;
        }
        let r = self.radius;
        let Some((lo, hi)) = bounding_box(x) else {
            return true;
        };
        self.obstacles.iter().all(|o| {
            if o.far_from_box(&lo, &hi, r) {
                return true;
            }
            if let Some((normal, offset)) = o.plane() {
                x.iter().all(|p| normal.dot(&p.coords) - offset - r > 0.0)
            } else if self.node_based(o, x.len()) {
                x.iter()
                    .all(|p| o.far_from(&[p], r) || o.signed_distance(p) - r > 0.0)
            } else {
                x.windows(2).all(|w| {
                    o.far_from(&[&w[0], &w[1]], r)
                        || segment_distance(o, &w[0], &w[1], false).at.phi - r > 0.0
                })
            }
        })
    }
}
