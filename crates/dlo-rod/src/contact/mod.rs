//! Frictionless contact between the cable and rigid obstacles, as a smooth energy term for
//! the rod's Newton solver.
//!
//! # Model
//! The cable is a chain of capsules of radius `r` around the segments between consecutive
//! nodes. Each obstacle ([`Obstacle`]: half-space, cylinder, cuboid, capsule, ball or
//! convex mesh, built on parry3d-f64 shapes) contributes the IPC log barrier
//! (Li et al. 2020, [`BarrierParams`])
//!
//! `E = Σ_pairs b(g)`, `b(g) = -κ (g - ĝ)² ln(g / ĝ)` for `0 < g < ĝ`,
//!
//! where `g` is the gap between the cable surface and the obstacle:
//! - half-spaces (the board): one pair per **node**, `g = n·x_k - d - r`. A segment's
//!   closest point to a plane is an endpoint, so this is exact for the capsule chain, and
//!   smooth;
//! - every other shape: one pair per **segment**, `g = φ(p(s*)) - r`, where `φ` is the
//!   distance to the obstacle, `p(s) = (1 - s) x_k + s x_{k+1}` the segment's axis and `s*`
//!   its exact minimiser on `[0, 1]` (safeguarded Newton on the convex `φ(p(s))`), using the
//!   exact closest feature of the obstacle: face (plane), edge or cylinder side (line,
//!   inflated by the obstacle's radius for the side), vertex / ball centre / capsule end
//!   (point, inflated), or cylinder rim (circle).
//!
//! Derivatives of a segment gap, with `e = x_{k+1} - x_k`, `n = ∇φ(p*)` (unit, from the
//! obstacle to the cable) and `Hp = ∇²φ(p*)` of the closest feature
//! (`0` for a plane, `(I - t tᵀ - n nᵀ)/ρ` for a line of direction `t` at axial distance
//! `ρ`, `(I - n nᵀ)/ρ` for a point at distance `ρ`, `((I - n nᵀ) - (R/ρ) b bᵀ)/D` for a rim
//! of radius `R`, radial distance `ρ`, tangent `b` and distance `D`):
//! - gradient (envelope theorem): `∂g/∂x_k = (1 - s*) n`, `∂g/∂x_{k+1} = s* n`;
//! - Hessian: `Wᵀ Hp W` with `W = [(1 - s*) I, s* I]` when `s*` is at an end; when `s*` is
//!   interior and `k = eᵀ Hp e > 0`, minus `c cᵀ / k` with
//!   `c = [(1 - s*) Hp e - n ; s* Hp e + n]` (the motion of `s*`, implicit function
//!   theorem). The variation of the normal is in `Hp`.
//!
//! Where the distance is not twice differentiable we do the following (all are measure-zero
//! sets of configurations, and the energy stays C¹ except in the first case):
//! - a segment exactly parallel to a face (`k = 0` at an interior `s*`): the minimiser is not
//!   unique and `g` is only Lipschitz (a min of two smooth functions); we keep the found `s*`
//!   frozen (Hessian `Wᵀ Hp W`); the gradient is a valid subgradient. Half-spaces avoid this
//!   by being node based; it matters only for a cable lying flat on a cuboid/mesh face or a
//!   cylinder cap;
//! - a closest feature switch (face to edge, side to rim, interior `s*` to an end): `g` is C¹
//!   and its Hessian jumps; we use the feature found at `p*`.
//!
//! Each pair couples at most two adjacent nodes, so the Hessian stays block-tridiagonal
//! ([`HessianSink`]).
//!
//! parry provides the shapes, the convex hull of meshes and the bounding boxes used for the
//! cheap far-field rejection; the distance itself is evaluated from the closest feature in
//! closed form (parry's GJK-based projections are accurate to a tolerance only, too coarse
//! for exact second derivatives). Tests cross-check the distances against parry's queries.
//!
//! # Non-penetration
//! [`PositionTerm::max_step`] bounds the line search so that every gap keeps at least
//! `1 - STEP_FRACTION` (10 %) of its current value over the whole step:
//! - half-space nodes: exactly (the gap is linear in the step);
//! - segments: conservative advancement with a rigorous rate bound. Split the step of a
//!   segment into its mean translation `v = (dx_k + dx_{k+1}) / 2` and a deformation moving
//!   no point more than `|dx_{k+1} - dx_k| / 2`. The translated segment's gap is convex in
//!   the step (signed distance to a convex obstacle), so it is above its tangent
//!   `g + t n·v`; distance is 1-Lipschitz for the rest. Hence the gap decreases at most at
//!   the rate `|dx_{k+1} - dx_k| / 2 - n·v`: sliding along an obstacle or moving away costs
//!   nothing, only approach and deformation do. Advance, re-evaluate, repeat
//!   (at most 64 times per segment).
//!
//! With the barrier infinite at `g = 0`, a solver that starts admissible stays admissible.
//!
//! The rod's solver steps within [`PositionTerm::max_jump`] instead, which is the weaker
//! guarantee that matters (no crossing) at a fraction of the cost: no node moves by more
//! than [`JUMP_FRACTION`] of the narrowest obstacle's width plus the cable diameter, and the
//! end point of every step must be admissible. A cable cannot get to the other side of a
//! convex obstacle that way; what it may do is cut the thin sliver along the surface that
//! the chord of a contact sliding around a peg cuts, which [`PositionTerm::max_step`]
//! forbids and which made the conservative advancement crawl (steps of 1-3 % for a cable
//! pulled taut around a peg). The random-walk test checks that no move crosses a peg.
//!
//! A linear prediction of a cable wrapped on a peg moves it along the tangent and opens its
//! gaps by `δ² / 2R`, which the stiff barrier answers with a large residual;
//! [`PositionTerm::correct_prediction`] keeps every gap in contact within a factor
//! [`PREDICTION_GAP_FACTOR`] of its last value.
//!
//! # Parameters and failure modes
//! - [`BarrierParams::for_cable`] picks `ĝ = 0.05 r` and `κ` so that a node's weight rests
//!   at the gap `0.005 r`; for the shipped cable (r = 2.5, w = 23.36, edge 2) that is
//!   `ĝ = 0.125`, `κ ≈ 30.5`, rest gap `0.0125`.
//! - The energy is `+∞` (and [`PositionTerm::accumulate`] writes nothing) when a gap is
//!   `<= 0` or a position is not finite; the solver must start from an admissible state
//!   (e.g. the cable released at z = 19 above the board).
//! - [`ContactSet::report`] gives gaps, touches (gap below the touch tolerance, by default
//!   `ĝ`) and the barrier forces; [`ContactSet::check_point`] refuses gripper positions.
//!
//! # Extending
//! - Friction: add another [`PositionTerm`] (lagged IPC friction: the normal forces of the
//!   last [`ContactReport`] and the contact bases `normal` fixed over a Newton solve, and a
//!   smoothed tangential dissipation potential of the tangential displacement of the
//!   contact point `(1 - s) x_k + s x_{k+1}`), built from this module's pair query.
//! - Self-contact: another pair query, segment vs non-adjacent segment (edge-edge distance,
//!   same barrier). Its Hessian couples non-adjacent nodes, so the rod's Hessian sink would
//!   need general (sparse) blocks instead of `|i - j| <= 1`.

mod barrier;
mod convert;
mod error;
mod feature;
mod obstacle;
mod report;
mod segment;
#[cfg(test)]
mod tests;

pub use barrier::{BarrierParams, DEFAULT_ACTIVATION_FRACTION, DEFAULT_REST_GAP_FRACTION};
pub use error::ContactError;
pub use obstacle::{Obstacle, ObstacleShape, ObstacleSpec};
pub use report::{Contact, ContactElement, ContactReport, ObstacleReport};

use std::sync::{Arc, Mutex};

use nalgebra::{Matrix3, Matrix6, Point3, SymmetricEigen, Vector3, Vector6};

use crate::term::{Compliance, HessianSink, NodeVector, PositionTerm, Stiffening};

/// The axis-aligned box `(mins, maxs)` of points (`None` for none): with
/// [`Obstacle::box_distance`], the broad phase of the contact checks. Every check
/// first drops the obstacles whose box is farther from the cable's box than the check
/// can see, so its cost grows with the obstacles near the cable, not all of them.
pub fn bounding_box<'a>(
    points: impl IntoIterator<Item = &'a Point3<f64>>,
) -> Option<(Point3<f64>, Point3<f64>)> {
    let mut it = points.into_iter();
    let first = *it.next()?;
    Some(it.fold((first, first), |(lo, hi), p| {
        (
            Point3::new(lo.x.min(p.x), lo.y.min(p.y), lo.z.min(p.z)),
            Point3::new(hi.x.max(p.x), hi.y.max(p.y), hi.z.max(p.z)),
        )
    }))
}
use error::positive;
use segment::{SegmentDistance, segment_distance};

/// Fraction of the current gap a line-search step may consume ([`PositionTerm::max_step`]).
pub const STEP_FRACTION: f64 = 0.9;

/// A predicted gap of an element in contact is kept within this factor of its last one
/// ([`PositionTerm::correct_prediction`]).
pub const PREDICTION_GAP_FACTOR: f64 = 2.0;

/// Passes of [`PositionTerm::correct_prediction`] over the elements in contact.
const PREDICTION_PASSES: usize = 4;

/// A Newton step that would change a contact's gap by more than this fraction of it gets
/// the secant stiffness of [`PositionTerm::stiffen_step`] for that contact.
pub const SECANT_TRIGGER: f64 = 0.2;

/// Most pairs [`ContactSet`]'s `stiffen_step` treats together: their compliances form a
/// dense matrix factorised in O(pairs³) per Newton step, so beyond this (a long cable
/// lying on the board) the step is left unstiffened, as it may be (the stiffening only
/// helps Newton get there). Task C's steps stiffen at most a few tens of pairs.
pub const MAX_SECANT_PAIRS: usize = 128;

/// Largest node move of a predictor jump, as a fraction of the narrowest obstacle's width
/// plus the cable diameter ([`PositionTerm::max_jump`]).
pub const JUMP_FRACTION: f64 = 0.25;

/// Maximum conservative-advancement iterations per segment in [`PositionTerm::max_step`].
const MAX_ADVANCE_ITER: usize = 64;

/// A cable of radius `radius` among rigid obstacles: the contact energy term.
#[derive(Debug, Clone)]
pub struct ContactSet {
    obstacles: Vec<Obstacle>,
    radius: f64,
    params: BarrierParams,
    touch_tolerance: f64,
    /// Largest node move of one step ([`PositionTerm::max_jump`]); infinite with
    /// half-spaces only. Fixed at construction (the obstacles never change).
    jump_limit: f64,
    /// The pairs of the last evaluation over all obstacles.
    last: PairCache,
}

/// A pair inside the activation band, recorded before anything is written.
#[derive(Debug)]
enum Active {
    Node {
        obstacle: usize,
        node: usize,
        gap: f64,
        normal: Vector3<f64>,
        hessian: Matrix3<f64>,
    },
    Segment {
        obstacle: usize,
        index: usize,
        gap: f64,
        dist: SegmentDistance,
    },
}

impl Active {
    /// The gradient of the gap with respect to the node positions.
    fn gap_gradient(&self) -> NodeVector {
        match self {
            Active::Node { node, normal, .. } => vec![(*node, *normal)],
            Active::Segment { index, dist, .. } => {
                let g = dist.gradient();
                vec![
                    (*index, g.fixed_rows::<3>(0).into_owned()),
                    (*index + 1, g.fixed_rows::<3>(3).into_owned()),
                ]
            }
        }
    }

    /// The linear change `∇g · dx` of the gap for the node moves `dx` (for a segment, the
    /// normal times the move of its closest point, as [`Self::gap_gradient`] weights it).
    fn gap_change(&self, dx: &[Vector3<f64>]) -> f64 {
        match self {
            Active::Node { node, normal, .. } => normal.dot(&dx[*node]),
            Active::Segment { index, dist, .. } => {
                let d = dx[*index] * (1.0 - dist.s) + dx[*index + 1] * dist.s;
                dist.at.normal.dot(&d)
            }
        }
    }

    /// (obstacle, element index, node-based, gap).
    fn element(&self) -> (usize, usize, bool, f64) {
        match *self {
            Active::Node {
                obstacle,
                node,
                gap,
                ..
            } => (obstacle, node, true, gap),
            Active::Segment {
                obstacle,
                index,
                gap,
                ..
            } => (obstacle, index, false, gap),
        }
    }
}

/// The pairs in the activation band (with their Hessian data) of the last admissible
/// configuration evaluated over all obstacles, and that configuration. The solver evaluates
/// a trial's energy and then, once it is accepted, its gradient and Hessian at the same
/// positions, and the predictor correction starts from the configuration Newton converged
/// at; each finds the pairs here instead of computing them again. Compared bit for bit, so
/// what comes out is exactly what a fresh computation gives. A clone starts empty.
#[derive(Debug, Default)]
struct PairCache(Mutex<Option<CachedPairs>>);

/// Positions and the pairs in the band there.
type CachedPairs = (Vec<Point3<f64>>, Arc<Vec<Active>>);

impl Clone for PairCache {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl PairCache {
    fn get(&self, x: &[Point3<f64>]) -> Option<Arc<Vec<Active>>> {
        let guard = self.0.lock().ok()?;
        let (cx, pairs) = guard.as_ref()?;
        (cx.as_slice() == x).then(|| Arc::clone(pairs))
    }

    fn put(&self, x: &[Point3<f64>], pairs: &Arc<Vec<Active>>) {
        if let Ok(mut guard) = self.0.lock() {
            match guard.as_mut() {
                Some((cx, cp)) if cx.len() == x.len() => {
                    cx.copy_from_slice(x);
                    *cp = Arc::clone(pairs);
                }
                _ => *guard = Some((x.to_vec(), Arc::clone(pairs))),
            }
        }
    }
}

/// Gap and geometry of one cable element against one obstacle.
struct ElementGap {
    element: ContactElement,
    gap: f64,
    point: Point3<f64>,
    normal: Vector3<f64>,
}

impl ContactSet {
    /// A validated contact set. The touch tolerance defaults to the activation distance
    /// (an element touches an obstacle exactly when the barrier pushes it).
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if `radius`, `params.activation_distance` or
    /// `params.stiffness` is not finite and positive; [`ContactError::DuplicateName`] if two
    /// obstacles share a name.
    ///
    /// ```
    /// # use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle};
    /// # use nalgebra::Point3;
    /// let params = BarrierParams::for_cable(2.5, 23.36, 2.0).unwrap();
    /// let set = ContactSet::new(
    ///     2.5,
    ///     params,
    ///     vec![
    ///         Obstacle::table("board", 0.0).unwrap(),
    ///         Obstacle::peg("peg", Point3::new(35.0, 65.0, 0.0), 5.0, 10.0, false).unwrap(),
    ///     ],
    /// )
    /// .unwrap();
    /// let cable: Vec<_> = (0..10).map(|i| Point3::new(2.0 * i as f64, 50.0, 2.51)).collect();
    /// let report = set.report(&cable).unwrap();
    /// assert!(report.obstacles[0].touching && !report.obstacles[1].touching);
    /// ```
    pub fn new(
        radius: f64,
        params: BarrierParams,
        obstacles: Vec<Obstacle>,
    ) -> Result<Self, ContactError> {
        let radius = positive("radius", radius)?;
        let params = BarrierParams {
            project_hessian: params.project_hessian,
            ..BarrierParams::new(params.activation_distance, params.stiffness)?
        };
        for (i, o) in obstacles.iter().enumerate() {
            if obstacles[..i].iter().any(|p| p.name() == o.name()) {
                return Err(ContactError::DuplicateName {
                    name: o.name().to_owned(),
                });
            }
        }
        let width = obstacles
            .iter()
            .map(Obstacle::min_width)
            .fold(f64::INFINITY, f64::min);
        Ok(Self {
            obstacles,
            radius,
            touch_tolerance: params.activation_distance,
            params,
            jump_limit: JUMP_FRACTION * (width + 2.0 * radius),
            last: PairCache::default(),
        })
    }

    /// Sets the touch tolerance: an element touches an obstacle when its gap is below it.
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if `tolerance` is not finite and positive.
    pub fn with_touch_tolerance(mut self, tolerance: f64) -> Result<Self, ContactError> {
        self.touch_tolerance = positive("touch_tolerance", tolerance)?;
        Ok(self)
    }

    /// The obstacles, in order (indices in reports refer to this order).
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// The cable radius.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The barrier parameters.
    pub fn params(&self) -> &BarrierParams {
        &self.params
    }

    /// The touch tolerance.
    pub fn touch_tolerance(&self) -> f64 {
        self.touch_tolerance
    }

    /// Whether obstacle `o` is handled node by node (half-space, or a one-node cable).
    fn node_based(&self, o: &Obstacle, n: usize) -> bool {
        o.is_half_space() || n == 1
    }

    /// Exact gap of every element of the cable against obstacle `oi`.
    fn element_gaps(&self, oi: usize, x: &[Point3<f64>]) -> Vec<ElementGap> {
        let o = &self.obstacles[oi];
        if self.node_based(o, x.len()) {
            x.iter()
                .enumerate()
                .map(|(k, p)| {
                    let d = o.closest_feature(p).eval(p, false);
                    ElementGap {
                        element: ContactElement::Node(k),
                        gap: d.phi - self.radius,
                        point: *p,
                        normal: d.normal,
                    }
                })
                .collect()
        } else {
            x.windows(2)
                .enumerate()
                .map(|(k, w)| {
                    let d = segment_distance(o, &w[0], &w[1], false);
                    ElementGap {
                        element: ContactElement::Segment { index: k, s: d.s },
                        gap: d.at.phi - self.radius,
                        point: w[0] + (w[1] - w[0]) * d.s,
                        normal: d.at.normal,
                    }
                })
                .collect()
        }
    }

    /// The pairs in the band over all obstacles, with Hessian data, from the cache when `x`
    /// is the configuration last evaluated (see [`PairCache`]); `Err` if a gap is not
    /// positive. Expects finite positions.
    fn all_pairs(&self, x: &[Point3<f64>]) -> Result<Arc<Vec<Active>>, ()> {
        if let Some(pairs) = self.last.get(x) {
            return Ok(pairs);
        }
        let pairs = Arc::new(self.active_pairs(x, true, &|_| true)?);
        self.last.put(x, &pairs);
        Ok(pairs)
    }

    /// Pairs inside the activation band; `Err(())` if some gap is `<= 0` (infinite energy).
    fn active_pairs(
        &self,
        x: &[Point3<f64>],
        with_hessian: bool,
        keep: &dyn Fn(usize) -> bool,
    ) -> Result<Vec<Active>, ()> {
        let gh = self.params.activation_distance;
        let margin = self.radius + gh;
        let mut active = Vec::with_capacity(x.len());
        // Records node `k` at distance `phi` from obstacle `oi` if it is in the band.
        let node_pair = |active: &mut Vec<Active>,
                         obstacle: usize,
                         node: usize,
                         phi: f64,
                         normal: Vector3<f64>,
                         hessian: Matrix3<f64>| {
            let gap = phi - self.radius;
            if gap <= 0.0 {
                return Err(());
            }
            if gap < gh {
                active.push(Active::Node {
                    obstacle,
                    node,
                    gap,
                    normal,
                    hessian,
                });
            }
            Ok(())
        };
        let Some((lo, hi)) = bounding_box(x) else {
            return Ok(active);
        };
        for (oi, o) in self.obstacles.iter().enumerate() {
            // Broad phase: far from the whole cable is far from each of its elements.
            if !keep(oi) || o.far_from_box(&lo, &hi, margin) {
                continue;
            }
            if let Some((normal, offset)) = o.plane() {
                // A half-space's distance is linear in the node: computed directly, without
                // the general feature path.
                for (k, p) in x.iter().enumerate() {
                    let phi = normal.dot(&p.coords) - offset;
                    node_pair(&mut active, oi, k, phi, normal, Matrix3::zeros())?;
                }
            } else if self.node_based(o, x.len()) {
                for (k, p) in x.iter().enumerate() {
                    if o.far_from(&[p], margin) {
                        continue;
                    }
                    let d = o.closest_feature(p).eval(p, with_hessian);
                    node_pair(&mut active, oi, k, d.phi, d.normal, d.hessian)?;
                }
            } else {
                for (k, w) in x.windows(2).enumerate() {
                    if o.far_from(&[&w[0], &w[1]], margin) {
                        continue;
                    }
                    let dist = segment_distance(o, &w[0], &w[1], with_hessian);
                    let gap = dist.at.phi - self.radius;
                    if gap >= gh {
                        continue;
                    }
                    if gap <= 0.0 {
                        return Err(());
                    }
                    active.push(Active::Segment {
                        obstacle: oi,
                        index: k,
                        gap,
                        dist,
                    });
                }
            }
        }
        Ok(active)
    }

    /// Energy, and optionally gradient and Hessian, restricted to obstacles accepted by
    /// `keep`. Writes nothing unless the energy is finite.
    fn evaluate(
        &self,
        x: &[Point3<f64>],
        out: Option<(&mut [Vector3<f64>], &mut dyn HessianSink)>,
        only: Option<usize>,
    ) -> f64 {
        if let Some(k) = x.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            tracing::warn!(node = k, position = ?x[k], "contact: non-finite node position, energy is +inf");
            return f64::INFINITY;
        }
        if let Some((grad, _)) = &out
            && grad.len() != x.len()
        {
            tracing::error!(
                grad = grad.len(),
                nodes = x.len(),
                "contact: gradient length differs from node count, nothing accumulated"
            );
            return f64::INFINITY;
        }
        let active = match only {
            None => self.all_pairs(x),
            Some(o) => self
                .active_pairs(x, out.is_some(), &|oi| oi == o)
                .map(Arc::new),
        };
        let Ok(active) = active else {
            return f64::INFINITY;
        };
        let b = &self.params;
        let mut energy = 0.0;
        let mut out = out;
        for pair in active.iter() {
            match pair {
                Active::Node {
                    node,
                    gap,
                    normal,
                    hessian,
                    ..
                } => {
                    energy += b.energy(*gap);
                    if let Some((grad, hess)) = out.as_mut() {
                        let (d1, d2) = (b.derivative(*gap), b.second_derivative(*gap));
                        grad[*node] += normal * d1;
                        let mut h = normal * normal.transpose() * d2 + hessian * d1;
                        if b.project_hessian {
                            h = project_psd3(&h);
                        }
                        hess.add_block(*node, *node, &h);
                    }
                }
                Active::Segment {
                    index, gap, dist, ..
                } => {
                    energy += b.energy(*gap);
                    if let Some((grad, hess)) = out.as_mut() {
                        let (k, l) = (*index, *index + 1);
                        let (d1, d2) = (b.derivative(*gap), b.second_derivative(*gap));
                        let dg: Vector6<f64> = dist.gradient();
                        let e = x[l] - x[k];
                        let mut h = dg * dg.transpose() * d2 + dist.hessian(&e) * d1;
                        if b.project_hessian {
                            h = project_psd6(&h);
                        }
                        grad[k] += dg.fixed_rows::<3>(0) * d1;
                        grad[l] += dg.fixed_rows::<3>(3) * d1;
                        hess.add_block(k, k, &h.fixed_view::<3, 3>(0, 0).into_owned());
                        hess.add_block(k, l, &h.fixed_view::<3, 3>(0, 3).into_owned());
                        hess.add_block(l, k, &h.fixed_view::<3, 3>(3, 0).into_owned());
                        hess.add_block(l, l, &h.fixed_view::<3, 3>(3, 3).into_owned());
                    }
                }
            }
        }
        energy
    }

    /// Energy of the pairs with obstacle `obstacle` only (`0` for an unknown index).
    pub fn obstacle_energy(&self, x: &[Point3<f64>], obstacle: usize) -> f64 {
        self.evaluate(x, None, Some(obstacle))
    }

    /// Contact state of the configuration `x`: contacts, gaps, penetration and forces.
    /// Gaps are exact for every element of an obstacle near the cable; an obstacle whose
    /// bounding box is farther from the cable's than twice the listing band plus the
    /// radius has no contact, and its `min_gap` is computed only if its box distance
    /// could make it the smallest gap (else `None`: it is larger than
    /// [`ContactReport::min_gap`]).
    ///
    /// # Errors
    /// [`ContactError::NonFinitePosition`] if a node position is not finite.
    pub fn report(&self, x: &[Point3<f64>]) -> Result<ContactReport, ContactError> {
        check_finite(x)?;
        let list_below = self.params.activation_distance.max(self.touch_tolerance);
        let mut contacts = Vec::new();
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        let mut node_forces = vec![Vector3::zeros(); x.len()];
        let (lo, hi) = bounding_box(x).unwrap_or_default();
        // Broad phase: an obstacle whose box is farther from the cable's than the listing
        // band (twice, against rounding) has no contact; its gap is computed only if it
        // could be the smallest one.
        let far_margin = 2.0 * (list_below + self.radius);
        let far: Vec<bool> = self
            .obstacles
            .iter()
            .map(|o| o.far_from_box(&lo, &hi, far_margin))
            .collect();
        let mut near_min = f64::INFINITY;
        for (oi, o) in self.obstacles.iter().enumerate() {
            let mut summary = ObstacleReport {
                name: o.name().to_owned(),
                forbidden: o.forbidden(),
                min_gap: None,
                closest: None,
                touching: false,
                force: Vector3::zeros(),
            };
            if far[oi] {
                obstacles.push(summary);
                continue;
            }
            for eg in self.element_gaps(oi, x) {
                if summary.min_gap.is_none_or(|m| eg.gap < m) {
                    summary.min_gap = Some(eg.gap);
                    summary.closest = Some(eg.element);
                }
                if eg.gap >= list_below {
                    continue;
                }
                let force = if eg.gap > 0.0 {
                    eg.normal * -self.params.derivative(eg.gap)
                } else {
                    Vector3::zeros()
                };
                match eg.element {
                    ContactElement::Node(k) => node_forces[k] += force,
                    ContactElement::Segment { index, s } => {
                        node_forces[index] += force * (1.0 - s);
                        node_forces[index + 1] += force * s;
                    }
                }
                let touching = eg.gap < self.touch_tolerance;
                summary.touching |= touching;
                summary.force += force;
                contacts.push(Contact {
                    obstacle: oi,
                    element: eg.element,
                    gap: eg.gap,
                    point: eg.point,
                    normal: eg.normal,
                    force,
                    touching,
                });
            }
            near_min = summary.min_gap.map_or(near_min, |g| near_min.min(g));
            obstacles.push(summary);
        }
        // A far obstacle's gap is at least its box distance less the radius (less a
        // relative 1e-9 against rounding): computed only if that is below the others'.
        for (oi, o) in self.obstacles.iter().enumerate() {
            let bound = (o.box_distance(&lo, &hi) - self.radius) * (1.0 - 1e-9);
            if far[oi] && bound < near_min {
                let summary = &mut obstacles[oi];
                for eg in self.element_gaps(oi, x) {
                    if summary.min_gap.is_none_or(|m| eg.gap < m) {
                        summary.min_gap = Some(eg.gap);
                        summary.closest = Some(eg.element);
                    }
                }
            }
        }
        let min_gap = obstacles
            .iter()
            .filter_map(|s| s.min_gap)
            .fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.min(g))));
        Ok(ContactReport {
            force_per_obstacle: obstacles.iter().map(|s| s.force).collect(),
            touches_forbidden: obstacles.iter().any(|s| s.forbidden && s.touching),
            max_penetration: min_gap.map_or(0.0, |g| (-g).max(0.0)),
            min_gap,
            obstacles,
            contacts,
            node_forces,
            touch_tolerance: self.touch_tolerance,
        })
    }

    /// Refuses a gripper position closer than `clearance` to any obstacle (inside an
    /// obstacle or below the table always fails, since `clearance >= 0`).
    ///
    /// # Errors
    /// [`ContactError::GripperCollision`] naming the obstacle with the smallest signed
    /// distance, the position and that distance; [`ContactError::InvalidParameter`] if
    /// `p` is not finite or `clearance` is negative or not finite.
    ///
    /// ```
    /// # use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle};
    /// # use nalgebra::Point3;
    /// let params = BarrierParams::new(0.1, 1.0).unwrap();
    /// let set = ContactSet::new(2.5, params, vec![Obstacle::table("board", 0.0).unwrap()]).unwrap();
    /// assert!(set.check_point(&Point3::new(0.0, 0.0, 30.0), 5.0).is_ok());
    /// assert!(set.check_point(&Point3::new(0.0, 0.0, -1.0), 0.0).is_err());
    /// ```
    pub fn check_point(&self, p: &Point3<f64>, clearance: f64) -> Result<(), ContactError> {
        for i in 0..3 {
            error::finite(format!("gripper position[{i}]"), p[i])?;
        }
        if !(clearance.is_finite() && clearance >= 0.0) {
            return Err(ContactError::InvalidParameter {
                field: "clearance".into(),
                value: clearance,
                rule: "finite and >= 0",
            });
        }
        // Broad phase: an obstacle whose box is farther than the clearance passes, and
        // is not the closest one if any other fails.
        let worst = self
            .obstacles
            .iter()
            .enumerate()
            .filter(|(_, o)| o.box_distance(p, p) * (1.0 - 1e-9) <= clearance)
            .map(|(i, o)| (i, o.signed_distance(p)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match worst {
            Some((i, gap)) if gap < clearance => Err(ContactError::GripperCollision {
                obstacle: self.obstacles[i].name().to_owned(),
                obstacle_index: i,
                position: *p,
                gap,
                clearance,
            }),
            _ => Ok(()),
        }
    }
}

fn check_finite(x: &[Point3<f64>]) -> Result<(), ContactError> {
    match x.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        Some(k) => Err(ContactError::NonFinitePosition {
            node: k,
            position: [x[k].x, x[k].y, x[k].z],
        }),
        None => Ok(()),
    }
}

fn project_psd3(h: &Matrix3<f64>) -> Matrix3<f64> {
    let mut eig = SymmetricEigen::new(*h);
    eig.eigenvalues.apply(|v| *v = v.max(0.0));
    eig.recompose()
}

fn project_psd6(h: &Matrix6<f64>) -> Matrix6<f64> {
    let mut eig = SymmetricEigen::new(*h);
    eig.eigenvalues.apply(|v| *v = v.max(0.0));
    eig.recompose()
}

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

    fn energy(&self, x: &[Point3<f64>]) -> f64 {
        self.evaluate(x, None, None)
    }

    /// One evaluation: the barrier energy is finite exactly where every gap is positive and
    /// every position finite, which is [`Self::admissible`] (elements outside the activation
    /// margin have positive gaps; the others are evaluated exactly).
    fn admissible_energy(&self, x: &[Point3<f64>]) -> Option<f64> {
        let e = self.energy(x);
        e.is_finite().then_some(e)
    }

    /// No node moves by more than [`JUMP_FRACTION`] of the narrowest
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

    fn accumulate(
        &self,
        x: &[Point3<f64>],
        grad: &mut [Vector3<f64>],
        hess: &mut dyn HessianSink,
    ) -> f64 {
        self.evaluate(x, Some((grad, hess)), None)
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
    /// the pairs' stiffness is, which is checked (else nothing is stiffened).
    fn stiffen_step(
        &self,
        x: &[Point3<f64>],
        dx: &[Vector3<f64>],
        compliance: &mut dyn Compliance,
    ) -> Vec<Stiffening> {
        use nalgebra::{DMatrix, DVector};
        if x.len() != dx.len() || check_finite(x).is_err() {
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
