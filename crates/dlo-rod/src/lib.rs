//! The cable simulator of dlo: a discrete elastic rod (Bergou et al. 2008) held by grippers at
//! its ends, with a quasi-static Newton solver.
//!
//! # Model
//! The cable is a polyline of `N` nodes `x_0 .. x_{N-1}` and `N - 1` edges `e_j = x_{j+1} - x_j`.
//! Each edge carries an orthonormal *reference frame* `(t_j, d1_j, d2_j)` and a twist angle
//! `θ_j`; its *material frame* is the reference frame rotated about `t_j` by `θ_j`:
//! `m1 = cos θ d1 + sin θ d2`, `m2 = -sin θ d1 + cos θ d2`. Reference frames are updated by
//! **time-parallel transport** (Bergou et al. 2010): when an edge turns from `t0` to `t`, its
//! `d1` is rotated by the minimal rotation taking `t0` to `t`. The *reference twist* `μ_i` at an
//! interior node is the angle from the space-parallel transport of `d1_{i-1}` to `d1_i`, kept
//! continuous (unwrapped) from step to step.
//!
//! The energy is a sum of terms:
//! - stretching `½ EA l̄_j (|e_j| / l̄_j - 1)²` per edge;
//! - bending `Σ_k EI_k / (2 l̄_i) (κ_k - κ̄_k)²` per interior node, with the curvature binormal
//!   `κb = 2 e_{i-1} × e_i / (|e_{i-1}||e_i| + e_{i-1}·e_i)`, material curvatures
//!   `κ1 = ½ κb·(m2_{i-1} + m2_i)`, `κ2 = -½ κb·(m1_{i-1} + m1_i)`, isotropic or anisotropic
//!   stiffness ([`CrossSection`]) and an optional natural curvature
//!   ([`RodParams::natural_curvature`]);
//! - twisting `GJ / (2 l̄_i) (θ_i - θ_{i-1} + μ_i)²` per interior node;
//! - gravity `-Σ m_i g·x_i` with lumped node masses;
//! - any number of extra [`Term`]s (contacts, loads: [`Rod::add_term`]): an energy of the node
//!   positions ([`PositionTerm`]) with the hooks by which it steers the solver
//!   ([`SolverHooks`]: step bounds, admissibility, the predictor correction, the secant
//!   stiffness, the clamp check), see [`term`].
//!
//! `l̄` are rest lengths (edges) and Voronoi rest lengths (nodes). Units are the scene's
//! (shipped scenes: mm, kg, s, gravity `(0, 0, -981)`).
//!
//! ## Exact derivatives
//! Newton works on `E(q; q0)`, the energy with frames transported from the current iterate
//! `q0`, and re-bases the frames at every accepted step. The gradient **and Hessian** are the
//! exact derivatives of `E(·; q0)` at `q0`, including the second-order terms of the time-parallel
//! transport of the material frames and of the reference twist (whose exact variation is the
//! solid angle swept by the two tangents; the textbook DER Hessian omits these terms, cf.
//! Panetta et al. 2019). Unit tests check every term (stretch, bend, twist, gravity) against
//! central and 4-point finite differences of `E(q; q0)` itself on random curved, twisted,
//! anisotropic configurations with natural curvature. The solver's stencil Hessian is a lean
//! version (plain arrays, the lower triangle only, terms that vanish because the directors
//! and the binormal are orthogonal to their edge dropped); a test holds it equal to the
//! general path, kept as an oracle in the tests, to 1e-11 of its largest entry.
//!
//! # DOF layout
//! `q = [x_0, θ_0, x_1, θ_1, ..., θ_{N-2}, x_{N-1}]` (`4N - 1` DOFs). A bending/twisting stencil
//! spans 11 consecutive DOFs, so the Hessian is banded with half-bandwidth 10; it is stored in
//! compact band form and factorised as `L D Lᵀ` (the square-root-free band Cholesky) in
//! `O(N)`; the triangular solves run in blocks of 10 rows that keep the last 10 values in
//! registers.
//!
//! # Grippers (conventions)
//! Either end can be clamped by a gripper with a full 6-DOF pose ([`Rod::clamp`],
//! [`Rod::solve_to`]) or left free ([`Rod::release`]). The gripper pose's **position is the
//! clamp point, the middle of the end edge**; its local **+x axis is the cable tangent in the
//! direction of increasing arc length** (for both ends); its local **+y axis is the material
//! director `m1`** of the end edge. A clamp fixes the end edge (its two nodes, half its rest
//! length either side of the clamp point along +x) and its twist, so the rod is built in at
//! the clamp point: the staggered discretisation (directions and twists on edges, curvatures
//! on nodes) then has its boundary value exactly where the continuum has it.
//!
//! [`RodParams::length`] is the **free length**: between the clamp points, or from a clamp
//! point to a free end node. Each end declared held ([`RodParams::held_ends`]) has half an
//! edge of cable inside the gripper, beyond its clamp point, and the edges are
//! `length / (N - 1 - held / 2)` long. Clamped at its held ends, every equilibrium
//! converges to the continuum of length `length` at second order in the edge length (tip
//! drop of a heavy cantilever at `w L³ / EI` from 0.1 to 10: within 0.1 % at N = 51; the
//! mechanics tests measure the order). [`Rod::tracking_points`] span the free length.

//! # Quasi-static solve
//! [`Rod::solve_to`] / [`Rod::equilibrate`] find the equilibrium reached from the current state
//! (warm start: the result depends on the path, e.g. around a peg). A gripper move is split into
//! increments of at most [`SolverSettings::max_increment_translation_rel`]` · L` (default 5 % of
//! the length) and [`SolverSettings::max_increment_rotation`] (default 0.25 rad), rotation along
//! the shortest arc. Each increment starts from a prediction: the tangent predictor
//! `δq_f = -H_ff⁻¹ H_fc δq_c` from the last converged Hessian. With extra terms it is taken
//! if it is admissible and within every term's [`SolverHooks::max_jump`]; otherwise each
//! term corrects it for what is not linear in it ([`SolverHooks::correct_prediction`]: a
//! contact sliding around a peg keeps its gap) and it is scaled back to the terms'
//! `max_jump`, and only if that is not admissible either, the better of a blend of the
//! grippers' rigid motions and the unchanged free DOFs is taken. Without extra terms, chord
//! steps come first: the factor of the last converged Hessian (or of the last Newton
//! iterate) with the new gradient, taken only as a full step that passes the line-search test
//! and halves the residual, which saves a Hessian and a factorisation where they contract
//! well (a 1 mm move: a chord step, a Newton step, a chord step); with extra terms they are
//! tried once quadratic convergence predicts the next residual within 100 tolerances, and a
//! Newton step reuses the rod's own (elastic) Hessian, with the terms' Hessians fresh, while
//! no edge vector has changed by more than [`SolverSettings::hessian_reuse_drift`] of its
//! length (0.3 %) and no material director by more than that angle since it was assembled:
//! near a contact it is the barrier, not the rod, whose Hessian changes from step to step. Before its line search, every Newton step is offered to the terms
//! ([`SolverHooks::stiffen_step`]), which may change the Newton matrix by rank-one terms
//! (the solver takes the new step by Woodbury, without a new factorisation): a contact whose
//! gap the step would change by more than a fifth gets the secant stiffness at which the
//! barrier balances the linear structure, so a contact that takes up load is not pushed
//! through the obstacle by the barrier's too soft tangent. Newton's method
//! uses a backtracking (Armijo) line search on the total energy
//! that never exceeds any term's [`SolverHooks::max_jump`] (nor
//! [`SolverSettings::max_step_rotation`]) and rejects inadmissible points; when the predicted
//! decrease is below the rounding noise of the energy, steps are judged by the residual instead.
//! An indefinite Hessian is first corrected by dropping the compressive transverse stretching
//! stiffness of compressed edges; if that is not enough, the exact Hessian is factorised by a
//! modified Cholesky (Gill, Murray and Wright), which raises only the pivots of the rows where
//! it is indefinite (to at least 10 % of the row's diagonal), so modes decoupled from them keep
//! the exact Newton step; only if that breaks down is `λ diag|H|` added with growing `λ` until
//! the band Cholesky succeeds (these modified Hessians only change the step, not the converged
//! solution). The modified Cholesky matters at saddles held by symmetry: a planar cable pressed
//! onto the frictionless board by a horizontally clamped end is unstable to sideways buckling
//! (negative lateral eigenvalues of the Hessian, orthogonal to the gradient), and a uniform
//! shift there slows the in-plane convergence to a linear rate close to 1.
//!
//! **Tolerance**: converged when the infinity norm of the free positional gradient (forces) is
//! `<= rel · F + abs` and that of the free twist gradient (moments) is `<= (rel · F + abs) · L`,
//! with the force scale `F = max(w L, EI / L²)` ([`RodParams::force_scale`]),
//! `rel = 1e-9`, `abs = 1e-12` by default. For the Task C cable (`w L = 4205`) that is
//! 4.2e-6 force units; node positions are then accurate to far below 1e-6 mm.
//! **Rounding floor**: a gradient component cannot be resolved more finely than about
//! `2 ε Σ_j |H_dj| |q_j|` (`ε` the machine epsilon, `H` the Hessian, `q` the DOF values: the
//! stiffness times the spacing of the floating-point numbers at the coordinates). That is
//! negligible except at stiff contacts: a barrier at a gap of 1e-5 has a stiffness of ~2e9,
//! which at coordinates of ~100 mm gives ~3e-5 force units, above the tolerance (node contact
//! forces are then ~2e4, 5x the cable's weight). Newton always aims at the tolerance; when it
//! stagnates (the line search fails, the residual no longer halves per step once the energy
//! decrease is below its rounding noise, or the iteration limit is reached) at an iterate whose
//! every gradient component is within tolerance plus its floor, that iterate is accepted. The
//! [`SolveReport`] then gives the largest such tolerance as `force_tolerance` /
//! `moment_tolerance`.
//!
//! **Failure semantics**: if an increment does not converge, the call returns
//! [`SolveError::NotConverged`] with the increment, iterations, residuals, tolerances and the
//! reason, and the rod (state and clamps) is left **exactly** (bit for bit) as before the call.
//! No NaN is ever returned: non-finite values are reported as errors.
//!
//! # Example
//! ```
//! use dlo_rod::{End, HeldEnds, Rod, RodParams};
//! use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
//!
//! // The Task C cable: 180 mm between the grippers, r = 2.5 mm, E = 1.5e4, Poisson 0.5,
//! // w = 23.36 per mm.
//! let params = RodParams::new(180.0, 61, 2.5, 1.5e4)
//!     .with_held_ends(HeldEnds::BOTH)
//!     .with_poisson_ratio(0.5)
//!     .with_linear_density(23.36 / 981.0)
//!     .with_gravity(Vector3::new(0.0, 0.0, -981.0));
//! let mut rod = Rod::straight(params, Point3::new(0.0, 70.0, 30.0), Vector3::x())?;
//! // Clamp the start where it is, then bring the end gripper to 150 mm with a yaw of 0.3 rad.
//! rod.clamp(End::Start, Isometry3::translation(0.0, 70.0, 30.0))?;
//! let end = Isometry3::from_parts(
//!     Translation3::new(150.0, 70.0, 30.0),
//!     UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
//! );
//! let report = rod.solve_to(&[(End::End, end)])?;
//! assert!(report.force_residual <= report.force_tolerance);
//! // The cable sags under its weight; the clamped end is held at the gripper.
//! let lowest = rod.nodes().iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
//! assert!(lowest < 10.0);
//! let held = rod.end_pose(End::End).translation.vector;
//! assert!((held - Vector3::new(150.0, 70.0, 30.0)).norm() < 1e-9);
//! // 85 tracking points uniformly spaced by arc length (the thesis's c(t)).
//! assert_eq!(rod.tracking_points(85)?.len(), 85);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod band;
pub mod contact;
mod energy;
mod error;
mod params;
mod rod;
pub mod term;

pub use error::{FailureReason, ParamError, RodError, SolveError};
pub use params::{CrossSection, HeldEnds, Mass, RodParams, Shear, SolverSettings, Stiffness};
pub use rod::{End, EnergyBreakdown, Rod, SolveReport, Wrench};
pub use term::{
    Compliance, HessianSink, Lagged, LaggedValue, NodeVector, NullSink, PointLoad, PositionTerm,
    SolverHooks, Stiffening, Term,
};
