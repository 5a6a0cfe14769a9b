//! The solver's workspace: the buffers, caches and flags that a solve reuses from one
//! iteration and one increment to the next (trial state, gradients, Hessians and factors,
//! tolerances), allocated once with the rod.

use super::HALF_BANDWIDTH;
#[cfg(doc)]
use super::Rod;
use crate::band::BandMatrix;
use crate::energy::{Frame, State, V3};
#[cfg(doc)]
use crate::params::SolverSettings;

/// The buffers and caches of the solver, sized for the rod once.
#[derive(Clone, Debug)]
pub(super) struct Workspace {
    /// Newton iterations left in the current solve ([`SolverSettings::max_total_iterations`]).
    pub(super) budget: usize,
    /// The frames of the current state's edges (re-based at every accepted step).
    pub(super) frames: Vec<Frame>,
    /// The trial's frames, transported from `frames`, and its reference twists.
    pub(super) trial_frames: Vec<Frame>,
    pub(super) trial_twist: Vec<f64>,
    /// The trial: positions and angles of a prediction or a line-search point (its `d1`
    /// and `twist` are unused; see `trial_frames` and `trial_twist`).
    pub(super) trial: State,
    /// The lowest-energy predictor so far while they are compared (positions, angles and
    /// the twists of its trial in `twist`) and its trial frames.
    pub(super) best_trial: State,
    pub(super) best_frames: Vec<Frame>,
    /// The state before the solve, restored when it fails.
    pub(super) backup: State,
    /// The gradient at the current state (fixed DOFs zeroed).
    pub(super) grad: Vec<f64>,
    /// The gradient at the last trial whose residual was asked (`Rod::trial_residual`),
    /// or the tangent predictor's clamp increments.
    pub(super) grad2: Vec<f64>,
    /// The terms' gradient by node (scratch of the assemblies).
    pub(super) node_grad: Vec<V3>,
    /// The node part of the step `dir` (or a predictor's node moves).
    pub(super) dx: Vec<V3>,
    /// The Newton (or chord) step over all DOFs.
    pub(super) dir: Vec<f64>,
    /// The diagonal shift of the last factorisation.
    pub(super) shift: Vec<f64>,
    /// Per-DOF stagnation tolerance: the force (moment) tolerance plus the rounding floor of
    /// that gradient component (see `Rod::update_tolerances`).
    pub(super) tol: Vec<f64>,
    /// Largest per-DOF stagnation tolerance of the free force and moment DOFs.
    pub(super) floor_tol: (f64, f64),
    /// Tolerances of the last convergence test (reported): the nominal ones, or `floor_tol`
    /// when Newton stopped at the rounding floor.
    pub(super) eff_tol: (f64, f64),
    /// The last assembled Hessian, unpinned (the factorisations pin the fixed DOFs in their
    /// copy); exact, also after a factorisation that needed the stretch projection.
    pub(super) hess: BandMatrix,
    /// The factor of the Newton matrix (see `factor_ok`).
    pub(super) factor: BandMatrix,
    /// The DOFs the clamps fix.
    pub(super) fixed: Vec<bool>,
    /// `hess` holds the Hessian at (or one Newton step before) the current state (for the
    /// tangent predictor).
    pub(super) tangent_valid: bool,
    /// The exact Hessian while `hess` holds its stretch projection (a factorisation's
    /// remedy).
    pub(super) hess_saved: BandMatrix,
    /// The built-in (elastic) part of the last Hessian assembled in full, for reuse (see
    /// [`SolverSettings::hessian_reuse_drift`]).
    pub(super) hess_elastic: BandMatrix,
    /// The edge vectors and first material directors where `hess_elastic` was assembled
    /// (empty when there is none).
    pub(super) elastic_at: Vec<(V3, V3)>,
    /// Whether the last [`Rod::assemble_all`] with a Hessian reused `hess_elastic`.
    pub(super) hess_reused: bool,
    /// How many assemblies reused it in this solve.
    pub(super) reused_count: usize,
    /// Scratch state and frames (trial residuals).
    pub(super) scratch: State,
    pub(super) scratch_frames: Vec<Frame>,
    /// DOF increment of the tangent predictor.
    pub(super) tangent_dq: Vec<f64>,
    /// `factor` holds an unregularised factorisation of the pinned Hessian at (or one Newton
    /// step before) the current state, for the current fixed DOFs.
    pub(super) factor_ok: bool,
    /// Last observed quadratic-convergence constant `r_k / r_(k-1)²` of the normalised
    /// residual after a full Newton step (infinite until one is seen); predicts whether the
    /// second iterate of an increment may already be converged.
    pub(super) quad_c: f64,
    /// Total energy of the converged state when Newton knew it (from the accepted trial).
    pub(super) solved_energy: Option<f64>,
}

impl Workspace {
    /// Keeps the trial (positions, angles, twists, frames) as the best predictor so far.
    pub(super) fn keep_best_trial(&mut self) {
        self.best_trial.x.copy_from_slice(&self.trial.x);
        self.best_trial.theta.copy_from_slice(&self.trial.theta);
        self.best_trial.twist.copy_from_slice(&self.trial_twist);
        self.best_frames.clone_from_slice(&self.trial_frames);
    }

    /// Fills the node part `dx` of the direction `dir` and returns its slope `grad · dir`.
    pub(super) fn take_direction(&mut self) -> f64 {
        for (i, d) in self.dx.iter_mut().enumerate() {
            *d = V3::new(self.dir[4 * i], self.dir[4 * i + 1], self.dir[4 * i + 2]);
        }
        self.grad
            .iter()
            .zip(self.dir.iter())
            .map(|(g, d)| g * d)
            .sum()
    }

    /// Makes the kept best predictor the trial again.
    pub(super) fn restore_best_trial(&mut self) {
        self.trial.x.copy_from_slice(&self.best_trial.x);
        self.trial.theta.copy_from_slice(&self.best_trial.theta);
        self.trial_twist.copy_from_slice(&self.best_trial.twist);
        self.trial_frames.clone_from_slice(&self.best_frames);
    }

    pub(super) fn new(state: &State) -> Self {
        let n = state.x.len();
        let nd = 4 * n - 1;
        Self {
            budget: usize::MAX,
            frames: vec![Frame::default(); n - 1],
            trial_frames: vec![Frame::default(); n - 1],
            trial_twist: vec![0.0; n],
            trial: state.clone(),
            best_trial: state.clone(),
            best_frames: vec![Frame::default(); n - 1],
            backup: state.clone(),
            grad: vec![0.0; nd],
            grad2: vec![0.0; nd],
            node_grad: vec![V3::zeros(); n],
            dx: vec![V3::zeros(); n],
            dir: vec![0.0; nd],
            shift: vec![0.0; nd],
            tol: vec![0.0; nd],
            floor_tol: (0.0, 0.0),
            eff_tol: (0.0, 0.0),
            hess: BandMatrix::new(nd, HALF_BANDWIDTH),
            factor: BandMatrix::new(nd, HALF_BANDWIDTH),
            fixed: vec![false; nd],
            tangent_valid: false,
            hess_saved: BandMatrix::new(nd, HALF_BANDWIDTH),
            hess_elastic: BandMatrix::new(nd, HALF_BANDWIDTH),
            elastic_at: Vec::new(),
            hess_reused: false,
            reused_count: 0,
            scratch: state.clone(),
            scratch_frames: vec![Frame::default(); n - 1],
            tangent_dq: vec![0.0; nd],
            factor_ok: false,
            quad_c: f64::INFINITY,
            solved_energy: None,
        }
    }
}
