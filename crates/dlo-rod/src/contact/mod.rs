//! Contact between the cable and rigid obstacles, as a smooth energy term for the rod's
//! Newton solver, with optional Coulomb friction per obstacle (lagged, see
//! [Friction](#friction)).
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
//! [`SolverHooks::max_step`] bounds the line search so that every gap keeps at least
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
//! The rod's solver steps within [`SolverHooks::max_jump`] instead, which is the weaker
//! guarantee that matters (no crossing) at a fraction of the cost: no node moves by more
//! than [`JUMP_FRACTION`] of the narrowest obstacle's width plus the cable diameter, and the
//! end point of every step must be admissible. A cable cannot get to the other side of a
//! convex obstacle that way; what it may do is cut the thin sliver along the surface that
//! the chord of a contact sliding around a peg cuts, which [`SolverHooks::max_step`]
//! forbids and which made the conservative advancement crawl (steps of 1-3 % for a cable
//! pulled taut around a peg). The random-walk test checks that no move crosses a peg.
//!
//! A linear prediction of a cable wrapped on a peg moves it along the tangent and opens its
//! gaps by `δ² / 2R`, which the stiff barrier answers with a large residual;
//! [`SolverHooks::correct_prediction`] keeps every gap in contact within a factor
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
//! # Friction
//! Each obstacle has a Coulomb coefficient μ ([`Obstacle::with_friction`], default 0, at
//! most [`MAX_FRICTION`]). With any μ > 0 the set gives every increment of a solve a
//! friction term ([`SolverHooks::lagged_term`]), lagged IPC friction (Li et al. 2020):
//!
//! `D(x) = Σ_pairs μ λ_k f0(|P_k (p_k(x) - p_k(x_start))|)`,
//!
//! over the pairs in the activation band of the lagged state, where `λ_k = -b'(g_k)` is the
//! pair's normal force there, `P_k = I - n_k n_kᵀ` projects on the tangent plane of its
//! normal there, `p_k` is the contact point (the node for a half-space, `(1 - s) x_k +
//! s x_{k+1}` with the lagged `s` for a segment) and `x_start` is the state the increment
//! starts from (the last converged one). `f0` is IPC's mollifier with the displacement
//! scale `ε_d` ([`ContactSet::with_friction_scale`], in the scene's length unit, mm for the
//! shipped scenes; default [`DEFAULT_FRICTION_SCALE_FRACTION`] `ĝ`, 0.0125 mm for the
//! shipped cable): `f0(y) = -y³/(3ε_d²) + y²/ε_d + ε_d/3` for `y < ε_d`, `y` beyond, so
//! the friction force `μ λ f1(y)`, `f1 = f0'`, `f1(y) = 2y/ε_d - y²/ε_d²`, grows from 0 to
//! `μ λ` over the first `ε_d` of tangential motion in an increment and is `μ λ`
//! against the motion beyond (sliding). A contact under a tangential load `F < μ λ`
//! therefore creeps by `ε_d (1 - sqrt(1 - F / (μ λ)))` in each increment that loads it
//! (static friction, regularised); `ε_d` must stay well below the increments' motion for
//! sliding to be Coulomb's. `f0(|u|)` is convex and C² in the tangential displacement `u`,
//! which is linear in the nodes, so the term's exact Hessian (block-tridiagonal, like the
//! barrier's) is positive semi-definite: nothing is projected.
//!
//! The lagged iterations ([`ContactSet::with_lag_iterations`], default
//! [`DEFAULT_LAG_ITERATIONS`] with the tolerance [`DEFAULT_LAG_TOLERANCE`]): the first Newton
//! solve of an increment takes `λ`, `n` and `s` at its start; after it converges they are
//! taken at its solution and the increment is solved again (from the start's `x_start`),
//! until no `λ` changes by more than the tolerance times the largest one. When the change
//! flips sign between iterations (measured on Task B: a cable pressed onto the board between
//! nodes 25 and 26 with about 2000 force units, 45 node weights, put the load on node 25
//! (1509, 756) and on node 26 (194, 1790) in alternate iterations, for ever) the next
//! solve takes `λ` relaxed, `(1 - ω) λ_old + ω λ(x)`, with Aitken's `ω` (at least 0.1; 1,
//! the plain iteration, when the change does not flip): the term is linear in `λ`, so this
//! is the blend of the two terms, and the fixed point it finds is the plain iteration's.
//! One that still
//! changes after the most iterations fails the solve with
//! [`SolveError::LagNotConverged`](crate::SolveError::LagNotConverged) naming the obstacle
//! and element, after the rod tried finer increments; the rod is then as it was. With
//! `max_iterations = 0` the forces of the increment's start are kept (IPC's single lag).
//!
//! **With friction the equilibrium depends on the path**, and the path is the solver's
//! increments: each increment measures the motion from its own start, so the same gripper
//! move reaches different states in one increment or in ten, and a cable loaded
//! tangentially below `μ λ` creeps by up to `ε_d` per increment. The rod's increments are
//! those of [`Rod::equilibrate`](crate::Rod::equilibrate) (set by
//! [`SolverSettings`](crate::SolverSettings)), so a caller who wants a path solves along
//! it in steps. After a solve, the friction term of its last increment stays part of the
//! rod's energy, residual and reactions until the next solve.
//!
//! With friction the secant stiffening of [`SolverHooks::stiffen_step`] is off (measured:
//! no Newton iteration saved, tens of pairs per step). Without friction
//! ([`ContactSet::lagged_term`](SolverHooks::lagged_term) gives `None`) the solve is
//! exactly the frictionless one, bit for bit.
//!
//! # Extending
//! - Self-contact: another pair query, segment vs non-adjacent segment (edge-edge distance,
//!   same barrier). Its Hessian couples non-adjacent nodes, so the rod's Hessian sink would
//!   need general (sparse) blocks instead of `|i - j| <= 1`.
//!
//! # Files
//! This module has the [`ContactSet`] (construction, element gaps, gripper checks) and the
//! broad phase's [`bounding_box`]; `pairs.rs` finds the pairs in the activation band (and
//! caches them) and evaluates the barrier over them; `term.rs` makes the set a [`Term`]:
//! its energy ([`PositionTerm`]) and its [`SolverHooks`] (step bounds, the predictor
//! correction, the secant stiffness, the clamp check);
//! `report.rs` is the contact report; `friction.rs` the lagged friction term. Below them:
//! `obstacle.rs` the obstacles,
//! `feature.rs` and `segment.rs` the closest features and segment distances, `barrier.rs`
//! the barrier, `convert.rs` the one place parry's types meet nalgebra's, `error.rs`.

mod barrier;
mod convert;
mod error;
mod feature;
mod friction;
mod obstacle;
mod pairs;
mod report;
mod segment;
mod term;
#[cfg(test)]
mod tests;

pub use barrier::{BarrierParams, DEFAULT_ACTIVATION_FRACTION, DEFAULT_REST_GAP_FRACTION};
pub use error::ContactError;
pub use obstacle::{MAX_FRICTION, Obstacle, ObstacleShape, ObstacleSpec};
pub use report::{Contact, ContactElement, ContactReport, ObstacleReport};

use nalgebra::{Point3, Vector3};

#[cfg(doc)]
use crate::term::{HessianSink, PositionTerm, SolverHooks, Term};
use pairs::PairCache;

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
use segment::segment_distance;

/// Fraction of the current gap a line-search step may consume ([`SolverHooks::max_step`]).
pub const STEP_FRACTION: f64 = 0.9;

/// A predicted gap of an element in contact is kept within this factor of its last one
/// ([`SolverHooks::correct_prediction`]).
pub const PREDICTION_GAP_FACTOR: f64 = 2.0;

/// Passes of [`SolverHooks::correct_prediction`] over the elements in contact.
const PREDICTION_PASSES: usize = 4;

/// A Newton step that would change a contact's gap by more than this fraction of it gets
/// the secant stiffness of [`SolverHooks::stiffen_step`] for that contact.
pub const SECANT_TRIGGER: f64 = 0.2;

/// Most pairs [`ContactSet`]'s `stiffen_step` treats together: their compliances form a
/// dense matrix factorised in O(pairs³) per Newton step, so beyond this (a long cable
/// lying on the board) the step is left unstiffened, as it may be (the stiffening only
/// helps Newton get there). Task C's steps stiffen at most a few tens of pairs.
pub const MAX_SECANT_PAIRS: usize = 128;

/// Largest node move of a predictor jump, as a fraction of the narrowest obstacle's width
/// plus the cable diameter ([`SolverHooks::max_jump`]).
pub const JUMP_FRACTION: f64 = 0.25;

/// Default friction displacement scale `ε_d` as a fraction of the activation distance
/// (`ε_d = 0.1 ĝ`, the barrier's rest gap: 0.0125 mm for the shipped cable).
pub const DEFAULT_FRICTION_SCALE_FRACTION: f64 = 0.1;

/// Default relative tolerance of the lagged normal forces ([`ContactSet::with_lag_iterations`]).
pub const DEFAULT_LAG_TOLERANCE: f64 = 1e-2;

/// Default most lagged solves per increment after the first
/// ([`ContactSet::with_lag_iterations`]). Measured: a node pressed onto the board with
/// about 1600 force units (Task A's teaching with μ = 0.6) loses 20 to 65 of it per
/// lagged iteration for tens of iterations before it settles (8 failed that teaching,
/// 40 passes it); a solve that settles takes no more iterations than it needs.
pub const DEFAULT_LAG_ITERATIONS: usize = 40;

/// Maximum conservative-advancement iterations per segment in [`SolverHooks::max_step`].
const MAX_ADVANCE_ITER: usize = 64;

/// A cable of radius `radius` among rigid obstacles: the contact energy term.
#[derive(Debug, Clone)]
pub struct ContactSet {
    obstacles: Vec<Obstacle>,
    radius: f64,
    params: BarrierParams,
    touch_tolerance: f64,
    /// Largest node move of one step ([`SolverHooks::max_jump`]); infinite with
    /// half-spaces only. Fixed at construction (the obstacles never change).
    jump_limit: f64,
    /// The friction's displacement scale `ε_d` (length units).
    friction_scale: f64,
    /// The lagged iterations' relative tolerance on the normal forces, and their most
    /// solves per increment after the first.
    lag_tolerance: f64,
    max_lag_iterations: usize,
    /// The pairs of the last evaluation over all obstacles.
    last: PairCache,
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
            friction_scale: DEFAULT_FRICTION_SCALE_FRACTION * params.activation_distance,
            lag_tolerance: DEFAULT_LAG_TOLERANCE,
            max_lag_iterations: DEFAULT_LAG_ITERATIONS,
            last: PairCache::default(),
        })
    }

    /// Sets the friction's displacement scale `ε_d` (length units, the scene's: mm for the
    /// shipped scenes): below it a contact point's tangential motion in an increment meets
    /// a friction force growing from 0 to `μ λ` (static friction regularised); beyond it the
    /// full `μ λ` (sliding). Default [`DEFAULT_FRICTION_SCALE_FRACTION`] `ĝ`.
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if `eps_d` is not finite and positive.
    pub fn with_friction_scale(mut self, eps_d: f64) -> Result<Self, ContactError> {
        self.friction_scale = positive("friction_scale", eps_d)?;
        Ok(self)
    }

    /// Sets the lagged iterations of friction: after an increment's Newton solve the normal
    /// forces and normals are taken at its solution and the increment is solved again, at
    /// most `max_iterations` times, until no normal force changes by more than `tolerance`
    /// times the largest one. `max_iterations = 0` keeps the forces of the increment's start
    /// (IPC's single lag). Defaults [`DEFAULT_LAG_ITERATIONS`], [`DEFAULT_LAG_TOLERANCE`].
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if `tolerance` is not finite and positive.
    pub fn with_lag_iterations(
        mut self,
        max_iterations: usize,
        tolerance: f64,
    ) -> Result<Self, ContactError> {
        self.lag_tolerance = positive("lag_tolerance", tolerance)?;
        self.max_lag_iterations = max_iterations;
        Ok(self)
    }

    /// The friction's displacement scale `ε_d`.
    pub fn friction_scale(&self) -> f64 {
        self.friction_scale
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

    /// Energy of the pairs with obstacle `obstacle` only (`0` for an unknown index).
    pub fn obstacle_energy(&self, x: &[Point3<f64>], obstacle: usize) -> f64 {
        self.evaluate(x, None, Some(obstacle))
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
