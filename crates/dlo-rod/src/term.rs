//! Extra energy terms that depend only on node positions (contacts, external loads).
//!
//! The rod's total energy is the sum of its built-in terms (stretching, bending, twisting,
//! gravity) and every [`Term`] added with [`Rod::add_term`](crate::Rod::add_term). A term is
//! two traits:
//! - [`PositionTerm`]: the energy, its gradient and its Hessian. The Newton solver adds them
//!   to the system like the built-in terms.
//! - [`SolverHooks`]: how the term steers the solver: the step bounds of the line search
//!   ([`SolverHooks::max_jump`], [`SolverHooks::max_step`]), admissibility
//!   ([`SolverHooks::admissible`]), the predictor correction, the secant stiffness of the
//!   Newton step and the check of a gripper target. Every hook has a default that does
//!   nothing, so a term without constraints (a load, [`PointLoad`]) writes
//!   `impl SolverHooks for MyLoad {}`; the contact set ([`ContactSet`](crate::contact::ContactSet))
//!   answers them all.
//!
//! [`Term`] is implemented for every type that implements both; the rod keeps its terms as
//! `dyn Term`.
//!
//! ```
//! use dlo_rod::{HessianSink, PositionTerm, SolverHooks};
//! use nalgebra::{Point3, Vector3};
//!
//! /// A uniform wind: the force `f` on every node, energy `-Σ f · x_i`.
//! #[derive(Debug)]
//! struct Wind {
//!     f: Vector3<f64>,
//! }
//!
//! impl PositionTerm for Wind {
//!     fn energy(&self, x: &[Point3<f64>]) -> f64 {
//!         -x.iter().map(|p| self.f.dot(&p.coords)).sum::<f64>()
//!     }
//!     fn accumulate(
//!         &self,
//!         x: &[Point3<f64>],
//!         grad: &mut [Vector3<f64>],
//!         _hess: &mut dyn HessianSink,
//!     ) -> f64 {
//!         grad.iter_mut().for_each(|g| *g -= self.f);
//!         self.energy(x)
//!     }
//! }
//!
//! // No step bounds, no admissibility: the defaults.
//! impl SolverHooks for Wind {}
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let params = dlo_rod::RodParams::new(100.0, 21, 1.0, 1e4);
//! let mut rod = dlo_rod::Rod::straight(params, Point3::origin(), Vector3::x())?;
//! rod.clamp_here(dlo_rod::End::Start)?;
//! rod.add_term(Box::new(Wind { f: Vector3::new(0.0, 1e-3, 0.0) }));
//! rod.equilibrate()?;
//! assert!(rod.nodes()[20].y > 0.0);
//! # Ok(())
//! # }
//! ```

use std::sync::Arc;

use nalgebra::{Matrix3, Point3, Vector3};

/// A sink for 3x3 Hessian blocks between node positions (node indices, not DOF indices).
pub trait HessianSink {
    /// Adds `block` to the Hessian entry coupling node `i` and node `j` (d²E/dx_i dx_j).
    /// Implementations accept |i - j| <= 1. A term adds both (i,j) and (j,i) blocks for i != j.
    fn add_block(&mut self, i: usize, j: usize, block: &nalgebra::Matrix3<f64>);
}

/// What the Newton matrix `M` of the current step answers to a force, for
/// [`SolverHooks::stiffen_step`].
pub trait Compliance {
    /// The node displacements `M⁻¹ a` for the node forces `a`, given as `(node, force)`
    /// entries (entries for one node add), into `out` (one vector per node; clamped nodes
    /// take no force and do not move). `false` (and `out` unspecified) if an entry is out of
    /// range or not finite, or `out` has the wrong length.
    fn displacement(&mut self, a: &[(usize, Vector3<f64>)], out: &mut [Vector3<f64>]) -> bool;
}

/// A sparse vector over the nodes: `(node, vector)` entries (entries for one node add).
pub type NodeVector = Vec<(usize, Vector3<f64>)>;

/// A rank-one stiffening `stiffness · a aᵀ` of the Newton matrix
/// ([`SolverHooks::stiffen_step`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Stiffening {
    /// The node-force vector `a`.
    pub direction: NodeVector,
    /// The stiffness `k` (finite and non-zero; others are ignored). It may be negative to
    /// soften a stiffness of the term's own, as long as the stiffened matrix stays positive
    /// definite; the solver keeps the unstiffened step if the stiffened one is not a
    /// descent direction.
    pub stiffness: f64,
}

/// An extra energy that depends only on node positions (contacts, external fields): its value,
/// gradient and Hessian. How the term steers the solver is [`SolverHooks`]; the rod takes a
/// type that implements both, a [`Term`].
pub trait PositionTerm: Send + Sync + std::fmt::Debug {
    /// Energy at node positions `x`.
    fn energy(&self, x: &[nalgebra::Point3<f64>]) -> f64;
    /// Adds the gradient into `grad` (one Vector3 per node) and the Hessian into `hess`; returns the energy.
    fn accumulate(
        &self,
        x: &[nalgebra::Point3<f64>],
        grad: &mut [nalgebra::Vector3<f64>],
        hess: &mut dyn HessianSink,
    ) -> f64;
}

/// How a [`PositionTerm`] steers the Newton solver: step bounds, admissibility, the predictor
/// correction, the secant stiffness of the Newton step and the check of a gripper target.
///
/// Every method has a default that leaves the solver as it would be without the hook, so a
/// term that constrains nothing implements it with an empty block:
/// `impl SolverHooks for MyLoad {}`.
pub trait SolverHooks: PositionTerm {
    /// Largest fraction alpha in (0, 1] of the step `dx` such that `x + alpha * dx` is guaranteed admissible
    /// (e.g. does not cross an obstacle). The line search never tries a step beyond it.
    fn max_step(&self, x: &[nalgebra::Point3<f64>], dx: &[nalgebra::Vector3<f64>]) -> f64 {
        let _ = (x, dx);
        1.0
    }
    /// Whether positions `x` are admissible at all (e.g. no penetration); the line search rejects inadmissible trial points.
    fn admissible(&self, x: &[nalgebra::Point3<f64>]) -> bool {
        let _ = x;
        true
    }

    /// Corrects a predicted configuration `x_new`, extrapolated linearly from the converged
    /// `x_old`, for what a linear prediction misses in this term. The solver calls it on its
    /// predictors before Newton's method starts; it changes where Newton starts, never the
    /// equilibrium. Default: nothing. [`ContactSet`](crate::contact::ContactSet) keeps the
    /// gap of every segment in contact with a curved obstacle: a tangent prediction moves a
    /// cable wrapped on a peg along the tangent and opens its gaps by `δ² / 2R`, which a stiff
    /// barrier answers with a large residual.
    fn correct_prediction(
        &self,
        x_old: &[nalgebra::Point3<f64>],
        x_new: &mut [nalgebra::Point3<f64>],
    ) {
        let _ = (x_old, x_new);
    }

    /// Largest fraction alpha in (0, 1] of the step `dx` such that, *if* `x + alpha' dx` is
    /// [`admissible`](Self::admissible) for some `alpha' <= alpha`, the cable cannot have got
    /// there by crossing what this term guards (it may graze it on the straight path: a
    /// contact sliding along a curved surface cuts a thin chord). The Newton line search and
    /// the predictors step within it and reject inadmissible trials. Default:
    /// [`max_step`](Self::max_step), which guarantees admissibility along the whole path.
    fn max_jump(&self, x: &[nalgebra::Point3<f64>], dx: &[nalgebra::Vector3<f64>]) -> f64 {
        self.max_step(x, dx)
    }

    /// The energy at `x` if `x` is [`admissible`](Self::admissible), else `None`: what the
    /// line search asks of every trial point. Default: both calls; a term whose energy is
    /// infinite exactly where it is inadmissible (a barrier) answers with one evaluation.
    fn admissible_energy(&self, x: &[nalgebra::Point3<f64>]) -> Option<f64> {
        self.admissible(x).then(|| self.energy(x))
    }

    /// Corrects the Newton matrix where this term's linearisation makes the Newton step `dx`
    /// from `x` overshoot. The solver asks before every line search of a Newton iteration;
    /// the term may answer with rank-one changes `k a aᵀ` (`a` a node-force vector, see
    /// [`Stiffening`]) to add to the Newton matrix `M`, and may ask `compliance` for `M⁻¹ a`
    /// first.
    /// The solver then takes the step of the stiffened matrix (the Sherman-Morrison-Woodbury
    /// update of `dx`, no new factorisation) if it is a descent direction, which it is
    /// whenever the stiffened matrix is positive definite. Only the matrix changes, never
    /// the gradient: the equilibrium stays exactly that of the energy. Default: none.
    ///
    /// A term that wraps another (to time or log it) must forward this method too: the
    /// default does nothing, and the wrapped term's Newton steps lose their stiffening.
    ///
    /// [`ContactSet`](crate::contact::ContactSet) gives a contact whose gap the step would
    /// change by more than a fifth the secant stiffness at which the linear model and the
    /// barrier agree: a barrier's force grows like `1 / gap`, and its tangent predicts far
    /// too soft a contact when the contact takes up load (and too stiff a one when it is
    /// unloaded).
    fn stiffen_step(
        &self,
        x: &[nalgebra::Point3<f64>],
        dx: &[nalgebra::Vector3<f64>],
        compliance: &mut dyn Compliance,
    ) -> Vec<Stiffening> {
        let _ = (x, dx, compliance);
        Vec::new()
    }

    /// A term that holds for one increment only, built from the increment's start `start`
    /// (the last converged state) and the lagged state `at`: lagged friction, whose
    /// dissipation potential measures the motion from `start` with normal forces and
    /// contact normals taken at `at`. The rod asks at the start of every increment (with
    /// `at = start`) and again after each converged Newton solve of it (with `at` the
    /// solution), solving again until the lagged values change by less than the term's
    /// tolerance ([`Lagged::tolerance`]). `None`: the term lags nothing (the default, and
    /// [`ContactSet`](crate::contact::ContactSet) without friction), so the solve is as
    /// without this hook.
    fn lagged_term(&self, start: &[Point3<f64>], at: &[Point3<f64>]) -> Option<Lagged> {
        let _ = (start, at);
        None
    }

    /// Checks a gripper target: `nodes` are the two cable nodes the clamp would hold at
    /// `end` (the end node and the next one). A term that cannot accept them (an obstacle
    /// around them) returns the reason; [`Rod::clamp`](crate::Rod::clamp) and
    /// [`Rod::solve_to`](crate::Rod::solve_to) then refuse the pose with
    /// [`RodError::ClampRefused`](crate::RodError::ClampRefused) and change nothing.
    fn check_clamp(
        &self,
        end: crate::End,
        nodes: [nalgebra::Point3<f64>; 2],
    ) -> Result<(), String> {
        let _ = (end, nodes);
        Ok(())
    }
}

/// One lagged value of a [`Lagged`] term (e.g. a contact's normal force), keyed by its
/// source (e.g. an obstacle's index) and element (e.g. a node or segment index).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaggedValue {
    /// Index of the source, into [`Lagged::sources`].
    pub source: usize,
    /// The element of the cable (a node or segment index).
    pub element: usize,
    /// The value (finite).
    pub value: f64,
}

/// What [`SolverHooks::lagged_term`] gives: the term of one increment and the lagged values
/// it was built from, which the rod compares between its lagged iterations.
#[derive(Debug, Clone)]
pub struct Lagged {
    /// The energy term (its own hooks are not asked: it constrains nothing).
    pub term: Arc<dyn Term>,
    /// The lagged values, ordered by `(source, element)`.
    pub values: Vec<LaggedValue>,
    /// Names of the sources (e.g. obstacle names), indexed by [`LaggedValue::source`].
    pub sources: Vec<String>,
    /// The lagged iterations stop when no value changes by more than this fraction of the
    /// largest value.
    pub tolerance: f64,
    /// Most Newton solves after the first one per increment; `0` never checks the values.
    pub max_iterations: usize,
}

/// A term of the rod's energy with its solver hooks: what [`Rod::add_term`](crate::Rod::add_term)
/// takes. Implemented for every type that implements [`PositionTerm`] and [`SolverHooks`];
/// implement those two.
pub trait Term: PositionTerm + SolverHooks {}

impl<T: PositionTerm + SolverHooks + ?Sized> Term for T {}

/// A constant (dead) force applied to one node: energy `-f · x_node`.
///
/// Useful for tip loads and as the simplest example of a [`Term`]: an energy and the default
/// [`SolverHooks`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLoad {
    /// Index of the loaded node.
    pub node: usize,
    /// The force (scene units: mass · length / time²).
    pub force: Vector3<f64>,
}

impl PositionTerm for PointLoad {
    fn energy(&self, x: &[Point3<f64>]) -> f64 {
        x.get(self.node).map_or(0.0, |p| -self.force.dot(&p.coords))
    }

    fn accumulate(
        &self,
        x: &[Point3<f64>],
        grad: &mut [Vector3<f64>],
        _hess: &mut dyn HessianSink,
    ) -> f64 {
        if let Some(g) = grad.get_mut(self.node) {
            *g -= self.force;
        }
        self.energy(x)
    }
}

impl SolverHooks for PointLoad {}

/// A Hessian sink that discards everything (for callers that only need gradients).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullSink;

impl HessianSink for NullSink {
    fn add_block(&mut self, _i: usize, _j: usize, _block: &Matrix3<f64>) {}
}
