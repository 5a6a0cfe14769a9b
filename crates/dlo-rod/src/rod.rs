//! The rod, its grippers and the quasi-static Newton solver.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use tracing::{debug, trace};

use crate::band::BandMatrix;
use crate::energy::{
    self, Frame, Model, Parts, State, V3, assemble, base_frames, base_frames_hinted,
    default_director, energy_trial, gravity_energy_abs, raw_twist, transport, wrap_pi,
};
use crate::error::{FailureReason, RodError, SolveError};
use crate::params::{RodParams, SolverSettings};
use crate::term::{Compliance, HessianSink, NodeVector, PositionTerm, Stiffening};

/// Multiple of the estimated rounding floor of a gradient component added to its tolerance.
const NOISE_FACTOR: f64 = 2.0;
/// Slowly contracting shifted steps in a row after which Newton switches to the modified
/// Cholesky factorisation.
const SLOW_STEPS: usize = 3;
/// Relative pivot floor of the modified Cholesky: a failing pivot is replaced by at least
/// this fraction of its row's diagonal (smaller floors let nearly singular modified factors
/// through, whose steps are then cut to nothing by the step caps).
const PIVOT_FLOOR: f64 = 0.1;
/// A chord step is taken only if it contracts the normalised residual below this ratio.
const CHORD_ACCEPT_RATIO: f64 = 0.5;
/// Chord steps go on while each contracts the residual by at least this ratio; after a slower
/// one the increment continues with Newton steps.
const CHORD_KEEP_RATIO: f64 = 0.01;

/// Outcome of [`Rod::chord_step`].
enum Chord {
    /// The trial is converged (residual and trial energy given); accept it and stop.
    Converged((f64, f64), f64),
    /// The trial passed the line-search test and contracted the residual by `ratio` to
    /// `residual` (its gradient is in `ws.grad2`).
    Accepted {
        energy: f64,
        ratio: f64,
        residual: (f64, f64),
    },
    /// Not a usable step: Newton goes on from the current state.
    Rejected,
}

/// Half-bandwidth of the interleaved DOF layout `[x0, θ0, x1, θ1, ..., x_{N-1}]`: a bending /
/// twisting stencil spans 11 consecutive DOFs.
pub(crate) const HALF_BANDWIDTH: usize = 10;

/// One end of the rod.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum End {
    /// Node 0 (arc length 0).
    Start,
    /// Node `N - 1` (arc length `L`).
    End,
}

impl End {
    fn index(self) -> usize {
        match self {
            End::Start => 0,
            End::End => 1,
        }
    }
}

/// Force and torque that a gripper applies to the cable (torque about the gripper position).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Force (scene units).
    pub force: Vector3<f64>,
    /// Torque about the clamped end node.
    pub torque: Vector3<f64>,
}

/// Energy of the current configuration, by term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyBreakdown {
    /// Stretching energy.
    pub stretch: f64,
    /// Bending energy.
    pub bend: f64,
    /// Twisting energy.
    pub twist: f64,
    /// Gravitational energy `-Σ m g · x`.
    pub gravity: f64,
    /// Sum of the extra [`PositionTerm`]s.
    pub terms: f64,
}

impl EnergyBreakdown {
    /// Sum of all terms.
    pub fn total(&self) -> f64 {
        self.stretch + self.bend + self.twist + self.gravity + self.terms
    }
}

/// What a successful solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// Number of increments the gripper move was split into.
    pub increments: usize,
    /// Total Newton iterations over all increments.
    pub iterations: usize,
    /// Most Newton iterations in one increment.
    pub max_increment_iterations: usize,
    /// Infinity norm of the free positional gradient (force) at the solution.
    pub force_residual: f64,
    /// Infinity norm of the free twist gradient (moment) at the solution.
    pub moment_residual: f64,
    /// Largest force tolerance used by the convergence test of the last increment (the
    /// nominal [`Rod::force_tolerance`] raised by the rounding floor at stiff contacts; see the
    /// crate documentation).
    pub force_tolerance: f64,
    /// Largest moment tolerance used by the convergence test of the last increment.
    pub moment_tolerance: f64,
    /// Total energy at the solution.
    pub energy: f64,
    /// Newton steps that reused the rod's elastic Hessian instead of assembling it (see
    /// [`SolverSettings::hessian_reuse_drift`]), over all increments of the last attempt;
    /// one whose step failed and was taken again with the whole Hessian counts too.
    pub hessians_reused: usize,
}

#[derive(Clone, Debug)]
struct Workspace {
    /// Newton iterations left in the current solve ([`SolverSettings::max_total_iterations`]).
    budget: usize,
    frames: Vec<Frame>,
    trial_frames: Vec<Frame>,
    trial_twist: Vec<f64>,
    trial: State,
    /// The lowest-energy predictor so far while they are compared (positions, angles and
    /// the twists of its trial in `twist`) and its trial frames.
    best_trial: State,
    best_frames: Vec<Frame>,
    backup: State,
    grad: Vec<f64>,
    grad2: Vec<f64>,
    node_grad: Vec<V3>,
    dx: Vec<V3>,
    dir: Vec<f64>,
    shift: Vec<f64>,
    /// Per-DOF stagnation tolerance: the force (moment) tolerance plus the rounding floor of
    /// that gradient component (see `Rod::update_tolerances`).
    tol: Vec<f64>,
    /// Largest per-DOF stagnation tolerance of the free force and moment DOFs.
    floor_tol: (f64, f64),
    /// Tolerances of the last convergence test (reported): the nominal ones, or `floor_tol`
    /// when Newton stopped at the rounding floor.
    eff_tol: (f64, f64),
    /// The last assembled Hessian, unpinned (the factorisations pin the fixed DOFs in their
    /// copy); exact, also after a factorisation that needed the stretch projection.
    hess: BandMatrix,
    factor: BandMatrix,
    fixed: Vec<bool>,
    /// `hess` holds the Hessian at (or one Newton step before) the current state (for the
    /// tangent predictor).
    tangent_valid: bool,
    /// The exact Hessian while `hess` holds its stretch projection (a factorisation's
    /// remedy).
    hess_saved: BandMatrix,
    /// The built-in (elastic) part of the last Hessian assembled in full, for reuse (see
    /// [`SolverSettings::hessian_reuse_drift`]).
    hess_elastic: BandMatrix,
    /// The edge vectors and first material directors where `hess_elastic` was assembled
    /// (empty when there is none).
    elastic_at: Vec<(V3, V3)>,
    /// Whether the last [`Rod::assemble_all`] with a Hessian reused `hess_elastic`.
    hess_reused: bool,
    /// How many assemblies reused it in this solve.
    reused_count: usize,
    /// Scratch state and frames (trial residuals).
    scratch: State,
    scratch_frames: Vec<Frame>,
    /// DOF increment of the tangent predictor.
    tangent_dq: Vec<f64>,
    /// `factor` holds an unregularised factorisation of the pinned Hessian at (or one Newton
    /// step before) the current state, for the current fixed DOFs.
    factor_ok: bool,
    /// Last observed quadratic-convergence constant `r_k / r_(k-1)²` of the normalised
    /// residual after a full Newton step (infinite until one is seen); predicts whether the
    /// second iterate of an increment may already be converged.
    quad_c: f64,
    /// Total energy of the converged state when Newton knew it (from the accepted trial).
    solved_energy: Option<f64>,
}

impl Workspace {
    /// Keeps the trial (positions, angles, twists, frames) as the best predictor so far.
    fn keep_best_trial(&mut self) {
        self.best_trial.x.copy_from_slice(&self.trial.x);
        self.best_trial.theta.copy_from_slice(&self.trial.theta);
        self.best_trial.twist.copy_from_slice(&self.trial_twist);
        self.best_frames.clone_from_slice(&self.trial_frames);
    }

    /// Fills the node part `dx` of the direction `dir` and returns its slope `grad · dir`.
    fn take_direction(&mut self) -> f64 {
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
    fn restore_best_trial(&mut self) {
        self.trial.x.copy_from_slice(&self.best_trial.x);
        self.trial.theta.copy_from_slice(&self.best_trial.theta);
        self.trial_twist.copy_from_slice(&self.best_trial.twist);
        self.trial_frames.clone_from_slice(&self.best_frames);
    }

    fn new(state: &State) -> Self {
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

/// `M⁻¹ a` with the factor of the current Newton matrix, for [`PositionTerm::stiffen_step`];
/// keeps every answer (`a` and `M⁻¹ a` over all DOFs) for the Woodbury update.
struct FactorCompliance<'a> {
    factor: &'a BandMatrix,
    fixed: &'a [bool],
    answers: &'a mut Vec<(NodeVector, Vec<f64>)>,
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

/// A discrete elastic rod with optional grippers at its ends, solved quasi-statically.
///
/// See the [crate documentation](crate) for the model, the DOF layout and the conventions.
#[derive(Clone, Debug)]
pub struct Rod {
    params: RodParams,
    model: Model,
    settings: SolverSettings,
    state: State,
    clamps: [Option<Isometry3<f64>>; 2],
    terms: Vec<Arc<dyn PositionTerm>>,
    ws: Workspace,
}

fn geometry_error(field: &'static str, rule: impl Into<String>) -> RodError {
    RodError::InvalidGeometry {
        field,
        rule: rule.into(),
    }
}

fn pose_is_finite(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

/// Interpolates between two poses: linear in translation, along the shortest arc in rotation.
fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let t = a.translation.vector * (1.0 - s) + b.translation.vector * s;
    let rel = a.rotation.inverse() * b.rotation;
    let r = match rel.axis_angle() {
        Some((axis, angle)) => a.rotation * UnitQuaternion::from_axis_angle(&axis, angle * s),
        None => a.rotation,
    };
    Isometry3::from_parts(Translation3::from(t), r)
}

impl Rod {
    /// A straight rod at rest from `start` along `direction` (normalised), without grippers.
    ///
    /// The reference and material director `m1` of the first edge is `ẑ × t` normalised (for a
    /// rod along +x, `m1 = +y`, matching a gripper pose with identity rotation); the other edges'
    /// frames follow by parallel transport, so the rod is untwisted.
    ///
    /// # Errors
    /// [`RodError::Param`] for bad parameters; [`RodError::InvalidGeometry`] for a non-finite
    /// start or a zero / non-finite direction.
    pub fn straight(
        params: RodParams,
        start: Point3<f64>,
        direction: Vector3<f64>,
    ) -> Result<Rod, RodError> {
        params.validate()?;
        if !start.coords.iter().all(|v| v.is_finite()) {
            return Err(geometry_error("start", "all components must be finite"));
        }
        let n = direction.norm();
        if !(n.is_finite() && n > 0.0) {
            return Err(geometry_error(
                "direction",
                format!("must be finite and non-zero, got {direction:?}"),
            ));
        }
        let t = direction / n;
        let l = params.edge_length();
        let nodes: Vec<Point3<f64>> = (0..params.num_nodes)
            .map(|i| start + t * (l * i as f64))
            .collect();
        Rod::from_nodes(params, &nodes)
    }

    /// A rod whose nodes are at `nodes` (rest shape still given by `params`: equal edges of
    /// length `L / (N - 1)`, natural curvature as set). Frames as in [`Rod::straight`], with
    /// zero twist angles.
    ///
    /// # Errors
    /// [`RodError::Param`] for bad parameters; [`RodError::InvalidGeometry`] if the number of
    /// nodes differs from `params.num_nodes`, a node is not finite, an edge has zero length or two
    /// consecutive edges fold back onto each other.
    pub fn from_nodes(params: RodParams, nodes: &[Point3<f64>]) -> Result<Rod, RodError> {
        Rod::from_nodes_with_director(params, nodes, None)
    }

    /// A straight rod at rest starting at `pose`'s position along its +x axis, with the first
    /// edge's material director `m1` along its +y axis: a rod already matching a gripper at
    /// `pose` on its start (see [`Rod::clamp`] for the convention).
    ///
    /// # Errors
    /// As [`Rod::straight`], or [`RodError::NonFinitePose`].
    pub fn straight_from_pose(params: RodParams, pose: &Isometry3<f64>) -> Result<Rod, RodError> {
        params.validate()?;
        if !pose_is_finite(pose) {
            let t = pose.translation.vector;
            let q = pose.rotation.coords;
            return Err(RodError::NonFinitePose {
                end: End::Start,
                translation: [t.x, t.y, t.z],
                quaternion: [q.x, q.y, q.z, q.w],
            });
        }
        let t = pose.rotation * Vector3::x();
        let l = params.edge_length();
        let start = Point3::from(pose.translation.vector);
        let nodes: Vec<Point3<f64>> = (0..params.num_nodes)
            .map(|i| start + t * (l * i as f64))
            .collect();
        Rod::from_nodes_with_director(params, &nodes, Some(pose.rotation * Vector3::y()))
    }

    /// As [`Rod::from_nodes`], with the first edge's reference and material director `m1` set to
    /// the component of `m1_first` orthogonal to the first edge (default as in
    /// [`Rod::straight`] when `None`).
    ///
    /// # Errors
    /// As [`Rod::from_nodes`]; also if `m1_first` is (nearly) parallel to the first edge.
    pub fn from_nodes_with_director(
        params: RodParams,
        nodes: &[Point3<f64>],
        m1_first: Option<Vector3<f64>>,
    ) -> Result<Rod, RodError> {
        params.validate()?;
        let n = params.num_nodes;
        if nodes.len() != n {
            return Err(geometry_error(
                "nodes",
                format!("expected {n} nodes (params.num_nodes), got {}", nodes.len()),
            ));
        }
        if !nodes.iter().all(|p| p.coords.iter().all(|v| v.is_finite())) {
            return Err(geometry_error("nodes", "all coordinates must be finite"));
        }
        let ne = n - 1;
        let mut tangents = Vec::with_capacity(ne);
        for j in 0..ne {
            let e = nodes[j + 1] - nodes[j];
            let len = e.norm();
            if !(len > 1e-9 * params.edge_length()) {
                return Err(geometry_error(
                    "nodes",
                    format!("edge {j} has (near) zero length {len}"),
                ));
            }
            tangents.push(e / len);
        }
        let mut d1 = Vec::with_capacity(ne);
        match m1_first {
            None => d1.push(default_director(&tangents[0])),
            Some(m) => {
                let v = m - tangents[0] * m.dot(&tangents[0]);
                let len = v.norm();
                if !(len.is_finite() && len > 1e-9 * m.norm()) {
                    return Err(geometry_error(
                        "m1_first",
                        format!("must be finite and not parallel to the first edge, got {m:?}"),
                    ));
                }
                d1.push(v / len);
            }
        }
        for j in 1..ne {
            if tangents[j - 1].dot(&tangents[j]) < -1.0 + 1e-6 {
                return Err(geometry_error(
                    "nodes",
                    format!("edges {} and {j} fold back onto each other", j - 1),
                ));
            }
            let v = transport(&tangents[j - 1], &tangents[j], &d1[j - 1]);
            d1.push((v - tangents[j] * v.dot(&tangents[j])).normalize());
        }
        let mut state = State {
            x: nodes.to_vec(),
            theta: vec![0.0; ne],
            d1,
            twist: vec![0.0; n],
        };
        let mut frames = vec![Frame::default(); ne];
        base_frames(&state, &mut frames);
        for i in 1..ne {
            state.twist[i] = raw_twist(&frames[i - 1], &frames[i]);
        }
        let model = build_model(&params);
        let ws = Workspace::new(&state);
        Ok(Rod {
            params,
            model,
            settings: SolverSettings::default(),
            state,
            clamps: [None, None],
            terms: Vec::new(),
            ws,
        })
    }

    /// The physical parameters.
    pub fn params(&self) -> &RodParams {
        &self.params
    }

    /// The solver settings.
    pub fn settings(&self) -> &SolverSettings {
        &self.settings
    }

    /// Replaces the solver settings.
    pub fn set_settings(&mut self, settings: SolverSettings) {
        self.settings = settings;
    }

    /// Number of nodes `N`.
    pub fn num_nodes(&self) -> usize {
        self.state.x.len()
    }

    /// Node positions (`N`).
    pub fn nodes(&self) -> &[Point3<f64>] {
        &self.state.x
    }

    /// Twist angle of each edge's material frame relative to its reference frame (`N - 1`).
    pub fn twist_angles(&self) -> &[f64] {
        &self.state.theta
    }

    /// Reference director `d1` of each edge (`N - 1`).
    pub fn reference_directors(&self) -> &[Vector3<f64>] {
        &self.state.d1
    }

    /// Reference twist at each node (`N`; the two end entries are zero).
    pub fn reference_twists(&self) -> &[f64] {
        &self.state.twist
    }

    /// Material frame `(t, m1, m2)` of edge `j` (tangent, first and second material director).
    /// Returns `None` if `j >= N - 1`.
    pub fn material_frame(&self, j: usize) -> Option<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
        if j + 1 >= self.state.x.len() {
            return None;
        }
        let e = self.state.x[j + 1] - self.state.x[j];
        let f = Frame::new(&e, &self.state.d1[j], self.state.theta[j]);
        Some((f.t, f.m1, f.m2))
    }

    /// Total twist `θ_i - θ_{i-1} + reference twist` at each interior node (`N`; ends zero).
    pub fn material_twists(&self) -> Vec<f64> {
        let n = self.state.x.len();
        let mut out = vec![0.0; n];
        for i in 1..n - 1 {
            out[i] = self.state.theta[i] - self.state.theta[i - 1] + self.state.twist[i];
        }
        out
    }

    /// Adds an extra energy term (contact, load); it takes part in every later solve.
    pub fn add_term(&mut self, term: Box<dyn PositionTerm>) {
        self.ws.tangent_valid = false;
        self.ws.factor_ok = false;
        self.terms.push(Arc::from(term));
    }

    /// Adds a shared extra energy term.
    pub fn add_shared_term(&mut self, term: Arc<dyn PositionTerm>) {
        self.ws.tangent_valid = false;
        self.ws.factor_ok = false;
        self.terms.push(term);
    }

    /// The extra energy terms (shared between clones of the rod).
    pub fn terms(&self) -> &[Arc<dyn PositionTerm>] {
        &self.terms
    }

    /// Removes every extra energy term.
    pub fn clear_terms(&mut self) {
        self.ws.tangent_valid = false;
        self.ws.factor_ok = false;
        self.terms.clear();
    }

    /// Removes and returns the extra term at `index`, if any.
    pub fn remove_term(&mut self, index: usize) -> Option<Arc<dyn PositionTerm>> {
        self.ws.tangent_valid = false;
        (index < self.terms.len()).then(|| self.terms.remove(index))
    }

    /// The pose the gripper at `end` is set to, if that end is clamped.
    pub fn clamp_pose(&self, end: End) -> Option<Isometry3<f64>> {
        self.clamps[end.index()]
    }

    /// The current pose of the rod's end frame: position = end node, +x = tangent of the end
    /// edge (direction of increasing arc length), +y = material director `m1` of the end edge.
    /// After a successful solve this equals the clamp pose of a clamped end (to rounding).
    pub fn end_pose(&self, end: End) -> Isometry3<f64> {
        let n = self.state.x.len();
        let (j, p) = match end {
            End::Start => (0, self.state.x[0]),
            End::End => (n - 2, self.state.x[n - 1]),
        };
        let e = self.state.x[j + 1] - self.state.x[j];
        let f = Frame::new(&e, &self.state.d1[j], self.state.theta[j]);
        let rot = Rotation3::from_basis_unchecked(&[f.t, f.m1, f.t.cross(&f.m1)]);
        Isometry3::from_parts(
            Translation3::from(p.coords),
            UnitQuaternion::from_rotation_matrix(&rot),
        )
    }

    /// Sets the gripper at `end` to `pose` (clamping that end if it was free). The rod is not
    /// moved until the next [`Rod::equilibrate`] (or use [`Rod::solve_to`]), which drives the end
    /// from where it is to `pose` in increments.
    ///
    /// Convention: `pose`'s position is the end node; its local +x axis is the cable tangent in
    /// the direction of increasing arc length (for both ends); its local +y axis is the material
    /// director `m1` of the end edge. The clamp fixes the end node, the next node (at the rest edge
    /// length along +x, inwards) and the end edge's twist.
    ///
    /// # Errors
    /// [`RodError::NonFinitePose`], [`RodError::TooFewNodesForTwoClamps`],
    /// [`RodError::Unreachable`] or [`RodError::ClampRefused`] (a term such as an obstacle
    /// refuses the clamped edge, see [`PositionTerm::check_clamp`]); the rod is unchanged on
    /// error.
    pub fn clamp(&mut self, end: End, pose: Isometry3<f64>) -> Result<(), RodError> {
        let mut clamps = self.clamps;
        clamps[end.index()] = Some(pose);
        self.check_clamps(&clamps)?;
        self.clamps = clamps;
        Ok(())
    }

    /// Clamps `end` at its current end frame ([`Rod::end_pose`]) and returns that pose.
    ///
    /// # Errors
    /// As [`Rod::clamp`].
    pub fn clamp_here(&mut self, end: End) -> Result<Isometry3<f64>, RodError> {
        let pose = self.end_pose(end);
        self.clamp(end, pose)?;
        Ok(pose)
    }

    /// Releases the gripper at `end` (the end becomes free).
    pub fn release(&mut self, end: End) {
        self.clamps[end.index()] = None;
    }

    fn clamped_inner_point(&self, end: End, pose: &Isometry3<f64>) -> Point3<f64> {
        let ex = pose.rotation * Vector3::x();
        let p = Point3::from(pose.translation.vector);
        let n = self.state.x.len();
        match end {
            End::Start => p + ex * self.model.rest_len[0],
            End::End => p - ex * self.model.rest_len[n - 2],
        }
    }

    fn check_clamps(&self, clamps: &[Option<Isometry3<f64>>; 2]) -> Result<(), RodError> {
        for (k, end) in [End::Start, End::End].into_iter().enumerate() {
            if let Some(p) = &clamps[k]
                && !pose_is_finite(p)
            {
                let t = p.translation.vector;
                let q = p.rotation.coords;
                return Err(RodError::NonFinitePose {
                    end,
                    translation: [t.x, t.y, t.z],
                    quaternion: [q.x, q.y, q.z, q.w],
                });
            }
        }
        if let (Some(a), Some(b)) = (&clamps[0], &clamps[1]) {
            let n = self.state.x.len();
            if n < 4 {
                return Err(RodError::TooFewNodesForTwoClamps { num_nodes: n });
            }
            let pa = self.clamped_inner_point(End::Start, a);
            let pb = self.clamped_inner_point(End::End, b);
            let distance = (pb - pa).norm();
            let max: f64 = self.model.rest_len[1..n - 2].iter().sum();
            if distance > max * (1.0 + 1e-12) {
                return Err(RodError::Unreachable { distance, max });
            }
        }
        // Every term (obstacles) must accept the clamped edge at its target.
        for (k, end) in [End::Start, End::End].into_iter().enumerate() {
            if let Some(pose) = &clamps[k] {
                let nodes = [
                    Point3::from(pose.translation.vector),
                    self.clamped_inner_point(end, pose),
                ];
                for term in &self.terms {
                    term.check_clamp(end, nodes)
                        .map_err(|reason| RodError::ClampRefused { end, reason })?;
                }
            }
        }
        Ok(())
    }

    /// Force tolerance of the convergence test (see [`SolverSettings::force_tolerance_rel`]).
    pub fn force_tolerance(&self) -> f64 {
        self.settings.force_tolerance_rel * self.params.force_scale()
            + self.settings.force_tolerance_abs
    }

    /// Moment tolerance of the convergence test: the force tolerance times the rod length.
    pub fn moment_tolerance(&self) -> f64 {
        self.force_tolerance() * self.params.length
    }

    /// Moves the grippers to `targets` (clamping any listed end that was free) and solves for the
    /// quasi-static equilibrium reached from the current state. Ends not listed keep their clamp
    /// (or stay free). Equivalent to [`Rod::clamp`] for each target and then [`Rod::equilibrate`],
    /// but atomic: on error the rod (state and clamps) is exactly as before the call.
    ///
    /// # Errors
    /// [`SolveError::Pose`] for rejected poses, [`SolveError::NotConverged`] if Newton's method
    /// fails in some increment.
    pub fn solve_to(
        &mut self,
        targets: &[(End, Isometry3<f64>)],
    ) -> Result<SolveReport, SolveError> {
        let mut clamps = self.clamps;
        for (end, pose) in targets {
            clamps[end.index()] = Some(*pose);
        }
        self.check_clamps(&clamps)?;
        let saved = self.clamps;
        self.clamps = clamps;
        let r = self.equilibrate();
        if r.is_err() {
            self.clamps = saved;
        }
        r
    }

    /// Solves for the quasi-static equilibrium with the current clamps, driving each clamped end
    /// from its current end frame to its clamp pose in increments of at most
    /// `max_increment_translation_rel * L` and `max_increment_rotation` (rotation along the
    /// shortest arc). Each increment is solved by Newton's method from the previous one.
    ///
    /// An attempt that does not converge is repeated from the start with 4 times as many
    /// increments, up to [`SolverSettings::max_refinements`] times; the report's
    /// `increments` tells how many the successful attempt used.
    ///
    /// # Errors
    /// [`SolveError::NotConverged`] (that of the last attempt); the rod is then exactly as
    /// before the call.
    pub fn equilibrate(&mut self) -> Result<SolveReport, SolveError> {
        self.ws.budget = self.settings.max_total_iterations;
        self.ws.backup.copy_from(&self.state);
        let quad_c = self.ws.quad_c;
        let (mut min_increments, mut refinements, mut failed_with) = (1, 0, 0);
        loop {
            let r = self.equilibrate_inner(min_increments);
            let Err(e) = r else {
                return r;
            };
            self.ws.quad_c = quad_c;
            self.state.copy_from(&self.ws.backup);
            self.ws.tangent_valid = false;
            self.ws.factor_ok = false;
            match e {
                // (No gripper moves, or no finer increments: trying again would repeat it.)
                SolveError::NotConverged { increments, .. }
                    if refinements < self.settings.max_refinements
                        && increments > failed_with
                        && self.ws.budget > 0 =>
                {
                    failed_with = increments;
                    refinements += 1;
                    min_increments = increments.saturating_mul(4);
                    debug!(%e, increments = min_increments, "solve failed: again with finer increments");
                }
                e => return Err(e),
            }
        }
    }

    fn equilibrate_inner(&mut self, min_increments: usize) -> Result<SolveReport, SolveError> {
        let starts = [
            self.clamps[0].map(|_| self.end_pose(End::Start)),
            self.clamps[1].map(|_| self.end_pose(End::End)),
        ];
        let max_t = self.settings.max_increment_translation_rel * self.params.length;
        let max_r = self.settings.max_increment_rotation;
        let mut n_inc = 1usize;
        for k in 0..2 {
            if let (Some(a), Some(b)) = (&starts[k], &self.clamps[k]) {
                let d = (b.translation.vector - a.translation.vector).norm();
                let phi = a.rotation.angle_to(&b.rotation);
                let need = ((d / max_t).ceil().max((phi / max_r).ceil())) as usize;
                n_inc = n_inc.max(need);
                if need > 0 {
                    // Finer increments only where a gripper moves.
                    n_inc = n_inc.max(min_increments);
                }
            }
        }
        self.set_fixed();
        self.ws.reused_count = 0;
        let mut prev = starts;
        let mut total_iter = 0;
        let mut max_iter = 0;
        let mut last = (0.0, 0.0);
        let mut tol_used = (self.force_tolerance(), self.moment_tolerance());
        for k in 1..=n_inc {
            let s = k as f64 / n_inc as f64;
            let mut next = [None, None];
            for c in 0..2 {
                if let (Some(a), Some(b)) = (&starts[c], &self.clamps[c]) {
                    next[c] = Some(if k == n_inc { *b } else { interpolate(a, b, s) });
                }
            }
            let e_pred = self
                .apply_increment(&prev, &next)
                .map_err(|reason| self.not_converged(k, n_inc, 0, reason, (f64::NAN, f64::NAN)))?;
            let (it, res) = self.newton(k, n_inc, e_pred).inspect_err(|e| {
                if let SolveError::NotConverged { iterations, .. } = e {
                    self.ws.budget = self.ws.budget.saturating_sub((*iterations).max(1));
                }
            })?;
            self.ws.budget = self.ws.budget.saturating_sub(it);
            total_iter += it;
            max_iter = max_iter.max(it);
            last = res;
            tol_used = self.ws.eff_tol;
            prev = next;
        }
        let energy = match self.ws.solved_energy.take() {
            Some(e) => e,
            None => self.solved_energy(),
        };
        debug!(
            increments = n_inc,
            iterations = total_iter,
            energy,
            "rod equilibrium"
        );
        Ok(SolveReport {
            increments: n_inc,
            iterations: total_iter,
            max_increment_iterations: max_iter,
            force_residual: last.0,
            moment_residual: last.1,
            force_tolerance: tol_used.0,
            moment_tolerance: tol_used.1,
            energy,
            hessians_reused: self.ws.reused_count,
        })
    }

    /// Total energy of the current state for the solve report: one energy-only pass (the
    /// trial evaluation at the state itself) instead of [`Rod::energy_breakdown`]'s passes per
    /// part; equal to [`Rod::energy`] up to rounding.
    fn solved_energy(&mut self) -> f64 {
        base_frames(&self.state, &mut self.ws.frames);
        match self.base_energy(None) {
            Some(e) => e + gravity_energy_abs(&self.model, &self.state.x),
            None => self.energy(),
        }
    }

    fn not_converged(
        &self,
        increment: usize,
        increments: usize,
        iterations: usize,
        reason: FailureReason,
        res: (f64, f64),
    ) -> SolveError {
        let f = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
        SolveError::NotConverged {
            increment,
            increments,
            iterations,
            reason,
            force_residual: f(res.0),
            force_tolerance: self.ws.eff_tol.0,
            moment_residual: f(res.1),
            moment_tolerance: self.ws.eff_tol.1,
        }
    }

    fn set_fixed(&mut self) {
        let n = self.state.x.len();
        let nd = 4 * n - 1;
        let is_fixed = |d: usize| {
            // Start clamp: node 0, θ0, node 1 (DOFs 0..=6); end clamp: node N-2, θ_{N-2},
            // node N-1 (DOFs 4(N-2)..4N-1).
            (self.clamps[0].is_some() && d < 7) || (self.clamps[1].is_some() && d >= 4 * (n - 2))
        };
        let mut changed = false;
        for d in 0..nd {
            let f = is_fixed(d);
            if self.ws.fixed[d] != f {
                changed = true;
                self.ws.fixed[d] = f;
            }
        }
        if changed {
            self.ws.factor_ok = false;
        }
    }

    /// Moves the clamped DOFs to the poses `next`, predicts the free DOFs and re-bases the frames.
    ///
    /// Prediction of the free DOFs: the tangent (first-order sensitivity) predictor
    /// `δq_f = -H_ff⁻¹ H_fc δq_c` from the Hessian of the last converged state when available.
    /// Without extra terms it is used as is; with terms it is corrected by them
    /// ([`PositionTerm::correct_prediction`]), scaled back to their
    /// [`PositionTerm::max_jump`], and the admissible one with the lowest energy of it, a
    /// blend of the grippers' rigid motions along the rod and the free DOFs left where they
    /// are is taken. Returns the energy of the new state on the trials' scale when it is
    /// exactly that of the chosen prediction (the tangent one), else `None`.
    fn apply_increment(
        &mut self,
        prev: &[Option<Isometry3<f64>>; 2],
        next: &[Option<Isometry3<f64>>; 2],
    ) -> Result<Option<f64>, FailureReason> {
        let n = self.state.x.len();
        let ne = n - 1;
        let motion: [Option<Isometry3<f64>>; 2] = [0, 1].map(|c| match (&prev[c], &next[c]) {
            (Some(a), Some(b)) => Some(b * a.inverse()),
            _ => None,
        });
        let clamp_pts: [Option<(Point3<f64>, Point3<f64>)>; 2] =
            [End::Start, End::End].map(|end| {
                next[end.index()].map(|pose| {
                    (
                        Point3::from(pose.translation.vector),
                        self.clamped_inner_point(end, &pose),
                    )
                })
            });
        base_frames_hinted(&self.state, &mut self.ws.frames, &self.ws.trial_frames);
        // With extra terms (contacts) the uncorrected tangent prediction comes first: it is
        // taken if it is admissible and within every term's `max_jump`. Otherwise every term
        // corrects it for what is not linear in it (`PositionTerm::correct_prediction`: a
        // contact sliding around a curved obstacle keeps its gap, a node on the board stays
        // on it) and it is scaled back to the `max_jump`s; only if that is not admissible
        // either, the blend and clamp-only candidates compete on energy. (Until the secant
        // stiffness of the Newton step (`PositionTerm::stiffen_step`), the corrected, the
        // uncorrected and the rigid candidates all competed on energy: around a peg the
        // correction can pull a node off its neighbours, and the barrier's tangent could
        // not take up the loads of an uncorrected start. Now Newton does from the
        // uncorrected tangent what it did from the best of them, in as many iterations, and
        // a re-solve saves a correction and up to three trial energies: the two-peg bench,
        // the random walks, Tasks A-C and the ablation converge as before.)
        let with_terms = !self.terms.is_empty();
        let tangent = self.ws.tangent_valid && self.tangent_step(&clamp_pts, next);
        self.ws.tangent_valid = false;
        let mut best: Option<(Predictor, f64)> = None;
        let mut last = None;
        if with_terms && tangent {
            self.fill_prediction(Predictor::TangentRaw, &motion, &clamp_pts);
            last = Some(Predictor::TangentRaw);
            if self.trial_jump_fraction() >= 1.0
                && let Some(e) = self.trial_energy()
            {
                best = Some((Predictor::TangentRaw, e));
                self.ws.keep_best_trial();
            }
        }
        // With terms, `fit_tangent_to_terms` leaves the (corrected, fitted) tangent
        // prediction in the trial.
        let mut fitted = false;
        let tangent_ok = tangent
            && best.is_none()
            && (!with_terms || {
                fitted = self.fit_tangent_to_terms(&motion, &clamp_pts);
                fitted
            });
        for kind in [Predictor::Tangent, Predictor::Blend, Predictor::ClampOnly] {
            if kind == Predictor::Tangent && !tangent_ok {
                continue;
            }
            if kind != Predictor::Tangent
                && best
                    .is_some_and(|(k, _)| matches!(k, Predictor::Tangent | Predictor::TangentRaw))
            {
                // An admissible tangent prediction is kept.
                break;
            }
            if !(kind == Predictor::Tangent && fitted) {
                self.fill_prediction(kind, &motion, &clamp_pts);
            }
            last = Some(kind);
            if let Some(e) = self.trial_energy()
                && best.is_none_or(|(_, eb)| e < eb)
            {
                best = Some((kind, e));
                // Kept, so that the best need not be filled and evaluated again.
                self.ws.keep_best_trial();
            }
        }
        let Some((kind, e_kind)) = best else {
            // With terms an infinite energy is an inadmissible start (a barrier).
            return Err(if with_terms {
                FailureReason::NoAdmissibleStart
            } else {
                FailureReason::NonFinite
            });
        };
        trace!(?kind, "predictor");
        if last != Some(kind) {
            self.ws.restore_best_trial();
        }
        let e_kind = e_kind + self.gravity_rebase();
        self.accept_trial();
        // Clamped twist angles, and for the blend the blended twist of the free edges.
        let mut dtheta = [0.0; 2];
        for (c, j) in [(0usize, 0usize), (1, ne - 1)] {
            if let Some(pose) = &next[c] {
                let old = self.state.theta[j];
                let new = old + wrap_pi(self.clamp_angle(j, pose) - old);
                dtheta[c] = new - old;
                self.state.theta[j] = new;
            }
        }
        // The tangent prediction already turned the clamped edges to their clamp angles (up
        // to rounding): its energy is then that of the state, and Newton need not evaluate it.
        let exact = matches!(kind, Predictor::Tangent | Predictor::TangentRaw)
            && [(0usize, 0usize), (1, ne - 1)]
                .iter()
                .all(|&(c, j)| dtheta[c].abs() <= 1e-12 * (1.0 + self.state.theta[j].abs()));
        if kind == Predictor::Blend {
            for j in 0..ne {
                if (j == 0 && next[0].is_some()) || (j == ne - 1 && next[1].is_some()) {
                    continue;
                }
                let (w0, w1) = blend_weights(&motion, (j as f64 + 0.5) / (n - 1) as f64);
                self.state.theta[j] += w0 * dtheta[0] + w1 * dtheta[1];
            }
        }
        if self.state.theta.iter().all(|v| v.is_finite()) {
            Ok(exact.then_some(e_kind))
        } else {
            Err(FailureReason::NonFinite)
        }
    }

    /// Twist angle of edge `j` (relative to its current reference frame) that makes its `m1`
    /// the gripper's +y axis.
    fn clamp_angle(&self, j: usize, pose: &Isometry3<f64>) -> f64 {
        let y = pose.rotation * Vector3::y();
        let e = self.state.x[j + 1] - self.state.x[j];
        let f = Frame::new(&e, &self.state.d1[j], 0.0);
        y.dot(&f.d2).atan2(y.dot(&f.d1))
    }

    /// Writes a predicted configuration into the trial (positions and angles).
    fn fill_prediction(
        &mut self,
        kind: Predictor,
        motion: &[Option<Isometry3<f64>>; 2],
        clamp_pts: &[Option<(Point3<f64>, Point3<f64>)>; 2],
    ) {
        let n = self.state.x.len();
        let ws = &mut self.ws;
        ws.trial.x.copy_from_slice(&self.state.x);
        ws.trial.theta.copy_from_slice(&self.state.theta);
        match kind {
            Predictor::Tangent | Predictor::TangentRaw => {
                let dq = &ws.tangent_dq;
                for i in 0..n {
                    ws.trial.x[i] += Vector3::new(dq[4 * i], dq[4 * i + 1], dq[4 * i + 2]);
                    if i + 1 < n {
                        ws.trial.theta[i] += dq[4 * i + 3];
                    }
                }
            }
            Predictor::Blend => {
                for i in 0..n {
                    let (w0, w1) = blend_weights(motion, i as f64 / (n - 1) as f64);
                    let p = self.state.x[i];
                    let mut u = V3::zeros();
                    if let Some(m) = &motion[0] {
                        u += (m * p - p) * w0;
                    }
                    if let Some(m) = &motion[1] {
                        u += (m * p - p) * w1;
                    }
                    ws.trial.x[i] = p + u;
                }
            }
            Predictor::ClampOnly => {}
        }
        if matches!(kind, Predictor::Tangent | Predictor::Blend) {
            for term in &self.terms {
                term.correct_prediction(&self.state.x, &mut ws.trial.x);
            }
        }
        if let Some((p, q)) = clamp_pts[0] {
            ws.trial.x[0] = p;
            ws.trial.x[1] = q;
        }
        if let Some((p, q)) = clamp_pts[1] {
            ws.trial.x[n - 1] = p;
            ws.trial.x[n - 2] = q;
        }
    }

    /// Computes the tangent predictor's DOF increment into `ws.tangent_dq`. Requires `ws.hess`
    /// to hold the unpinned Hessian of the current state and `ws.frames` its frames. Returns
    /// `false` if unavailable.
    fn tangent_step(
        &mut self,
        clamp_pts: &[Option<(Point3<f64>, Point3<f64>)>; 2],
        next: &[Option<Isometry3<f64>>; 2],
    ) -> bool {
        let n = self.state.x.len();
        let ne = n - 1;
        let nd = 4 * n - 1;
        let kd = HALF_BANDWIDTH;
        let ws = &mut self.ws;
        let dq = &mut ws.grad2;
        dq.iter_mut().for_each(|v| *v = 0.0);
        // Clamp DOF increments.
        for (c, end) in [End::Start, End::End].into_iter().enumerate() {
            let (Some((p, q)), Some(pose)) = (clamp_pts[c], next[c]) else {
                continue;
            };
            let (i0, i1, j) = match end {
                End::Start => (0, 1, 0),
                End::End => (n - 1, n - 2, ne - 1),
            };
            let d0 = p - self.state.x[i0];
            let d1 = q - self.state.x[i1];
            for k in 0..3 {
                dq[4 * i0 + k] = d0[k];
                dq[4 * i1 + k] = d1[k];
            }
            let (a, b) = if j == 0 { (p, q) } else { (q, p) };
            let t_new = (b - a).normalize();
            let f = &ws.frames[j];
            if !(t_new.dot(&f.t) > -0.5) {
                return false;
            }
            let d1n = transport(&f.t, &t_new, &self.state.d1[j]);
            let d2n = t_new.cross(&d1n);
            let y = pose.rotation * Vector3::y();
            let target = y.dot(&d2n).atan2(y.dot(&d1n));
            dq[4 * j + 3] = wrap_pi(target - self.state.theta[j]);
        }
        // rhs_f = -(H_fc δq_c); the fixed rows get their prescribed increments after the solve.
        let rhs = &mut ws.tangent_dq;
        rhs.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..nd {
            if !ws.fixed[c] || dq[c] == 0.0 {
                continue;
            }
            let lo = c.saturating_sub(kd);
            let hi = (c + kd).min(nd - 1);
            for f in lo..=hi {
                if !ws.fixed[f] {
                    rhs[f] -= ws.hess.get(f, c) * dq[c];
                }
            }
        }
        if !ws.factor_ok {
            ws.shift.iter_mut().for_each(|v| *v = 0.0);
            if !ws.factor.cholesky_from(&ws.hess, &ws.shift, &ws.fixed) {
                return false;
            }
            ws.factor_ok = true;
        }
        ws.factor.solve_in_place(rhs);
        for d in 0..nd {
            if ws.fixed[d] {
                rhs[d] = dq[d];
            }
        }
        rhs.iter().all(|v| v.is_finite())
    }

    /// Scales the free DOFs of the tangent predictor back until its jump (with the terms'
    /// [`PositionTerm::correct_prediction`]) is within every term's [`PositionTerm::max_jump`]
    /// (the clamped DOFs keep their prescribed values), and leaves it in the trial. Returns
    /// `false` if nothing of it is left.
    fn fit_tangent_to_terms(
        &mut self,
        motion: &[Option<Isometry3<f64>>; 2],
        clamp_pts: &[Option<(Point3<f64>, Point3<f64>)>; 2],
    ) -> bool {
        for _ in 0..4 {
            self.fill_prediction(Predictor::Tangent, motion, clamp_pts);
            let a = self.trial_jump_fraction();
            if a >= 1.0 {
                return true;
            }
            if !(a > 1e-6) {
                return false;
            }
            let ws = &mut self.ws;
            for d in 0..ws.tangent_dq.len() {
                if !ws.fixed[d] {
                    ws.tangent_dq[d] *= 0.99 * a;
                }
            }
        }
        false
    }

    /// The largest fraction (at most 1) of the trial's node moves from the state, left in
    /// `ws.dx`, that is within every term's [`PositionTerm::max_jump`] (see
    /// [`Self::jump_fraction`]).
    fn trial_jump_fraction(&mut self) -> f64 {
        let ws = &mut self.ws;
        for (d, (a, b)) in ws.dx.iter_mut().zip(ws.trial.x.iter().zip(&self.state.x)) {
            *d = a - b;
        }
        self.jump_fraction()
    }

    /// The smallest of 1 and every term's [`PositionTerm::max_jump`] for the node moves in
    /// `ws.dx`; 0 if a term refuses them (an answer that is not finite and positive).
    fn jump_fraction(&self) -> f64 {
        let mut alpha: f64 = 1.0;
        for term in &self.terms {
            let a = term.max_jump(&self.state.x, &self.ws.dx);
            alpha = if a.is_finite() && a > 0.0 {
                alpha.min(a)
            } else {
                0.0
            };
        }
        alpha
    }

    /// Makes the trial (positions, angles, transported frames, twists) the new state.
    fn accept_trial(&mut self) {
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
    fn assemble_all(&mut self, want_hess: bool) -> (f64, f64) {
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
            for term in &self.terms {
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
    fn trial_energy(&mut self) -> Option<f64> {
        let ws = &mut self.ws;
        let mut et = 0.0;
        for term in &self.terms {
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

    fn set_trial(&mut self, alpha: f64) {
        let ws = &mut self.ws;
        let n = self.state.x.len();
        for i in 0..n {
            ws.trial.x[i] = self.state.x[i] + ws.dx[i] * alpha;
            if i + 1 < n {
                ws.trial.theta[i] = self.state.theta[i] + alpha * ws.dir[4 * i + 3];
            }
        }
    }

    /// Newton's method for the current increment. Returns (iterations, residual).
    /// `e_pred`: the energy of the current state on the trials' scale if the predictor knows
    /// it exactly (see [`Self::base_energy`]).
    fn newton(
        &mut self,
        inc: usize,
        n_inc: usize,
        e_pred: Option<f64>,
    ) -> Result<(usize, (f64, f64)), SolveError> {
        let tol_f = self.force_tolerance();
        let tol_m = self.moment_tolerance();
        self.ws.eff_tol = (tol_f, tol_m);
        self.ws.solved_energy = None;
        let norm = |r: (f64, f64)| (r.0 / tol_f).max(r.1 / tol_m);
        let max_it = self.settings.max_iterations.min(self.ws.budget);
        let mut lambda_prev: f64 = 0.0;
        // Normalised residuals of the last two iterates and whether the last step was a full one.
        let mut hist: (f64, f64) = (f64::INFINITY, f64::INFINITY);
        let mut full_step = false;
        let mut saved_here = false;
        let mut e_next: Option<f64> = e_pred;
        // Whether the last step used a shifted (λ > 0) Hessian, how many slow steps in a row
        // it made, and whether the modified Cholesky is on.
        let (mut shifted, mut slow, mut use_gmw) = (false, 0usize, false);
        // Chord steps are tried while they pay: after a rejected one, not again in this
        // increment. With extra terms only once Newton is about to converge (the speculative
        // check below) and then while they contract 100-fold: earlier, a contact's barrier
        // stiffens too fast for an old Hessian (measured: more iterations and more failed
        // solves with chord steps throughout).
        let (mut chord_on, mut chord_failed) = (self.terms.is_empty(), false);
        // Residual of the last accepted trial when `ws.grad2` holds its gradient.
        let mut trial_grad: Option<(f64, f64)> = None;
        for iter in 0..=max_it {
            // Speculative convergence check without the Hessian when quadratic convergence
            // predicts that this iterate is (nearly) converged.
            // Without two residuals of this increment yet, the constant of the last one.
            let est = if hist.0.is_finite() {
                hist.1.powi(3) / (hist.0 * hist.0)
            } else {
                self.ws.quad_c * hist.1 * hist.1
            };
            let mut spec = None;
            if full_step && est <= 100.0 && saved_here {
                let res = self.assemble_all(false);
                if res.0 <= tol_f && res.1 <= tol_m {
                    // hess / factor are from the previous iterate: fine for a predictor.
                    self.ws.tangent_valid = true;
                    return Ok((iter, res));
                }
                spec = Some(res);
            }
            // Here, where Newton is about to converge, a chord step is tried even when they
            // are off (with terms always; without, after a shifted step or a chord step that
            // contracted less than 100-fold): the last steps then cost a triangular solve
            // each instead of a Hessian and its factorisation.
            let chord_here = chord_on || (spec.is_some() && !chord_failed);
            // Chord (simplified Newton) step: the factor of an earlier Hessian (the last
            // converged state's, used by the tangent predictor, or an earlier iterate's) with
            // the gradient here, which costs a gradient instead of a Hessian and a
            // factorisation. Taken only as a full step that passes the line-search test and
            // contracts the residual; otherwise Newton goes on from this iterate as usual.
            if chord_here && self.ws.factor_ok && iter < max_it {
                let res = match (spec, trial_grad.take()) {
                    (Some(r), _) => r,
                    (None, Some(r)) => self.take_trial_gradient(r),
                    (None, None) => self.assemble_all(false),
                };
                if !(res.0.is_finite() && res.1.is_finite()) {
                    return Err(self.not_converged(
                        inc,
                        n_inc,
                        iter,
                        FailureReason::NonFinite,
                        res,
                    ));
                }
                if res.0 <= tol_f && res.1 <= tol_m {
                    self.ws.tangent_valid = true;
                    return Ok((iter, res));
                }
                match self.chord_step(res, e_next, &norm) {
                    Chord::Converged(r, e) => {
                        self.ws.solved_energy =
                            Some(e + gravity_energy_abs(&self.model, &self.state.x));
                        self.accept_trial();
                        self.ws.tangent_valid = true;
                        return Ok((iter + 1, r));
                    }
                    Chord::Accepted {
                        energy,
                        ratio,
                        residual,
                    } => {
                        e_next = Some(energy + self.gravity_rebase());
                        self.accept_trial();
                        trial_grad = Some(residual);
                        // Newton's quadratic prediction does not apply to chord steps.
                        hist = (f64::INFINITY, f64::INFINITY);
                        full_step = false;
                        // Another chord step if they contract fast, or if one more at this
                        // rate would converge (within half the tolerance).
                        chord_on = ratio <= CHORD_KEEP_RATIO || ratio * norm(residual) <= 0.5;
                        continue;
                    }
                    // Newton from this iterate.
                    Chord::Rejected => chord_failed = true,
                }
            }
            trial_grad = None;
            let res = self.assemble_all(true);
            if !(res.0.is_finite() && res.1.is_finite()) {
                return Err(self.not_converged(inc, n_inc, iter, FailureReason::NonFinite, res));
            }
            trace!(iter, force = res.0, moment = res.1, "newton");
            saved_here = true;
            if res.0 <= tol_f && res.1 <= tol_m {
                // The converged Hessian is kept for the next tangent predictor.
                self.ws.tangent_valid = true;
                self.ws.factor_ok = false;
                return Ok((iter, res));
            }
            // What a step from a reused elastic Hessian that fails changes back before
            // Newton assembles the whole Hessian at this iterate.
            let (hist_here, slow_here) = (hist, slow);
            hist = (hist.1, norm(res));
            if full_step && hist.0.is_finite() && hist.0 > 0.0 {
                self.ws.quad_c = hist.1 / (hist.0 * hist.0);
            }
            // A shifted Hessian that makes the residual contract slowly (less than halving it)
            // for several iterations in a row: switch to the modified Cholesky for the rest of
            // the increment.
            if shifted && hist.1 > 0.5 * hist.0 {
                slow += 1;
                use_gmw |= slow >= SLOW_STEPS;
            } else {
                slow = 0;
            }
            // Whether this iterate is within the rounding floor of the gradient: then Newton
            // may stop here when it cannot make progress any more (stagnation), see
            // `update_tolerances`. Only needed when Newton stagnates, so computed on demand.
            let mut floor_known: Option<bool> = None;
            macro_rules! at_floor {
                () => {
                    *floor_known.get_or_insert_with(|| self.at_rounding_floor(tol_f, tol_m))
                };
            }
            if iter == max_it {
                if at_floor!() {
                    return Ok(self.stop_at_floor(iter, res));
                }
                return Err(self.not_converged(
                    inc,
                    n_inc,
                    iter,
                    FailureReason::IterationLimit,
                    res,
                ));
            }
            // Regularised factorisation.
            let nd = self.ws.grad.len();
            let mut lambda = 0.0;
            let mut tries = 0;
            let mut projected = false;
            let mut modified = false;
            let mut gmw_tried = false;
            loop {
                for d in 0..nd {
                    self.ws.shift[d] = if self.ws.fixed[d] {
                        0.0
                    } else {
                        lambda * (self.ws.hess.diag(d).abs() + 1e-12)
                    };
                }
                if self
                    .ws
                    .factor
                    .cholesky_from(&self.ws.hess, &self.ws.shift, &self.ws.fixed)
                {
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
                if !projected {
                    // First remedy: drop the negative (compressive) transverse stretching
                    // stiffness, the usual source of indefiniteness in a slack cable.
                    projected = true;
                    self.ws.hess_saved.clone_from(&self.ws.hess);
                    if energy::add_stretch_projection(
                        &self.model,
                        &self.ws.frames,
                        &self.ws.fixed,
                        &mut self.ws.hess,
                    ) {
                        modified = true;
                        continue;
                    }
                }
                if !gmw_tried && use_gmw {
                    // Second remedy: a modified Cholesky factorisation of the exact Hessian,
                    // which changes only the pivots of the rows where it is indefinite. A
                    // saddle whose unstable modes are orthogonal to the gradient (a planar
                    // cable pressed onto the board, unstable to sideways buckling but held in
                    // its plane by symmetry) then still gets the exact Newton step in the
                    // other modes and converges quadratically, where the uniform shift below
                    // would slow every mode down (linear convergence at a rate near 1).
                    gmw_tried = true;
                    if let Some(pivots) = self.ws.factor.modified_cholesky_from(
                        &self.ws.hess_saved,
                        PIVOT_FLOOR,
                        &self.ws.fixed,
                    ) {
                        trace!(pivots, "modified Cholesky");
                        modified = true;
                        break;
                    }
                }
                lambda = if lambda == 0.0 {
                    (lambda_prev * 0.1).max(1e-8)
                } else {
                    lambda * 10.0
                };
                tries += 1;
                if tries > 30 {
                    return Err(self.not_converged(
                        inc,
                        n_inc,
                        iter,
                        FailureReason::Regularisation,
                        res,
                    ));
                }
            }
            if projected {
                // The exact Hessian again (the tangent predictor and the rounding floor read
                // it).
                self.ws.hess.clone_from(&self.ws.hess_saved);
            }
            lambda_prev = lambda;
            shifted = lambda > 0.0;
            self.ws.factor_ok = lambda == 0.0 && !modified;
            let mut slope = self.factor_direction();
            if slope.is_finite()
                && slope < 0.0
                && let Some(s) = self.stiffen_for_terms()
            {
                slope = s;
            }
            // A step of a reused elastic Hessian that fails is tried again from the whole
            // Hessian of this iterate (`retry_whole!`), before Newton gives up or stops.
            macro_rules! retry_whole {
                () => {
                    if self.ws.hess_reused {
                        trace!("step of the reused elastic Hessian failed: assembling it");
                        self.ws.elastic_at.clear();
                        self.ws.factor_ok = false;
                        (hist, slow) = (hist_here, slow_here);
                        continue;
                    }
                };
            }
            if !(slope.is_finite() && slope < 0.0) {
                retry_whole!();
                return Err(self.not_converged(inc, n_inc, iter, FailureReason::LineSearch, res));
            }
            let mut alpha = self.step_cap();
            // Energy at the base point: carried over from the accepted trial of the previous
            // iteration (re-based), or evaluated exactly as the trials are.
            let Some(e0) = self.base_energy(e_next) else {
                return Err(self.not_converged(inc, n_inc, iter, FailureReason::NonFinite, res));
            };
            let c1 = self.settings.armijo;
            let mut accepted = false;
            let mut e_acc = f64::NAN;
            let alpha0 = alpha;
            let e_scale = self.params.force_scale() * self.params.length;
            let e_noise = 1e-12 * (e0.abs() + e_scale);
            if -slope * alpha0 <= e_noise {
                // The predicted decrease is below the rounding noise of the energy: judge steps
                // by the residual instead (this is where Newton converges quadratically).
                for _ in 0..8 {
                    self.set_trial(alpha);
                    if let Some(e) = self.trial_energy() {
                        let r = self.trial_residual();
                        if norm(r) < norm(res) {
                            if norm(r) > 1.0 && norm(r) > 0.5 * norm(res) && at_floor!() {
                                // No quadratic progress within the rounding floor: stop.
                                return Ok(self.stop_at_floor(iter, res));
                            }
                            accepted = true;
                            e_acc = e;
                            trial_grad = Some(r);
                            if r.0 <= tol_f && r.1 <= tol_m {
                                // Converged at the trial: its gradient is known, no need to
                                // assemble again (hess is from this iterate).
                                self.ws.solved_energy =
                                    Some(e + gravity_energy_abs(&self.model, &self.state.x));
                                self.accept_trial();
                                self.ws.tangent_valid = true;
                                return Ok((iter + 1, r));
                            }
                            break;
                        }
                    }
                    alpha *= 0.5;
                }
            } else {
                for _ in 0..self.settings.max_line_search_steps {
                    if alpha <= 0.0 {
                        break;
                    }
                    self.set_trial(alpha);
                    if let Some(e) = self.trial_energy()
                        && e <= e0 + c1 * alpha * slope
                    {
                        accepted = true;
                        e_acc = e;
                        break;
                    }
                    alpha *= 0.5;
                }
            }
            if !accepted {
                retry_whole!();
                if at_floor!() {
                    return Ok(self.stop_at_floor(iter, res));
                }
                return Err(self.not_converged(
                    inc,
                    n_inc,
                    iter + 1,
                    FailureReason::LineSearch,
                    res,
                ));
            }
            trace!(alpha, alpha0, e0, slope, "line search accepted");
            full_step = alpha == 1.0;
            e_next = Some(e_acc + self.gravity_rebase());
            self.accept_trial();
            // A fresh unregularised factor is good for a chord step from the next iterate.
            chord_on = self.ws.factor_ok && !chord_failed && self.terms.is_empty();
        }
        Err(self.not_converged(
            inc,
            n_inc,
            max_it,
            FailureReason::IterationLimit,
            (f64::NAN, f64::NAN),
        ))
    }

    /// Lets the terms stiffen the Newton matrix for the direction in `ws.dir` / `ws.dx`
    /// ([`PositionTerm::stiffen_step`]) and replaces the direction by that of the stiffened
    /// matrix `M + A K Aᵀ`: `dir - U (K⁻¹ + Aᵀ U)⁻¹ Aᵀ dir` with `U = M⁻¹ A` (Woodbury; the
    /// factor of `M` stays). Returns the new slope `g · dir`, or `None` if nothing changed
    /// (no stiffening, or the stiffened step would not be a descent direction).
    fn stiffen_for_terms(&mut self) -> Option<f64> {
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

    /// Makes the gradient that [`Self::trial_residual`] left in `ws.grad2` for the trial just
    /// accepted the current gradient (fixed DOFs zeroed) and re-bases the frames, instead of
    /// assembling it again. Returns its residual `res`.
    fn take_trial_gradient(&mut self, res: (f64, f64)) -> (f64, f64) {
        let ws = &mut self.ws;
        base_frames_hinted(&self.state, &mut ws.frames, &ws.trial_frames);
        for ((g, g2), f) in ws.grad.iter_mut().zip(ws.grad2.iter()).zip(ws.fixed.iter()) {
            *g = if *f { 0.0 } else { *g2 };
        }
        res
    }

    /// The step `ws.dir = -F⁻¹ g` with the factor in `ws.factor` and the gradient in
    /// `ws.grad`, its node part in `ws.dx`; returns the slope `g · dir`.
    fn factor_direction(&mut self) -> f64 {
        let ws = &mut self.ws;
        for (d, g) in ws.dir.iter_mut().zip(ws.grad.iter()) {
            *d = -g;
        }
        ws.factor.solve_in_place(&mut ws.dir);
        ws.take_direction()
    }

    /// One chord step from the current state with the factor in `ws.factor` and the gradient
    /// in `ws.grad` (residual `res`), leaving the trial in the workspace. See [`Chord`].
    fn chord_step(
        &mut self,
        res: (f64, f64),
        carried: Option<f64>,
        norm: &dyn Fn((f64, f64)) -> f64,
    ) -> Chord {
        let slope = self.factor_direction();
        if !(slope.is_finite() && slope < 0.0) || self.step_cap() < 1.0 {
            return Chord::Rejected;
        }
        let Some(e0) = self.base_energy(carried) else {
            return Chord::Rejected;
        };
        self.set_trial(1.0);
        let Some(e) = self.trial_energy() else {
            return Chord::Rejected;
        };
        let e_noise = 1e-12 * (e0.abs() + self.params.force_scale() * self.params.length);
        let descent = e <= e0 + self.settings.armijo * slope || -slope <= e_noise;
        if !descent {
            return Chord::Rejected;
        }
        let r = self.trial_residual();
        let ratio = norm(r) / norm(res);
        if !(ratio < CHORD_ACCEPT_RATIO) {
            return Chord::Rejected;
        }
        trace!(ratio, force = r.0, moment = r.1, "chord step accepted");
        if r.0 <= self.ws.eff_tol.0 && r.1 <= self.ws.eff_tol.1 {
            Chord::Converged(r, e)
        } else {
            Chord::Accepted {
                energy: e,
                ratio,
                residual: r,
            }
        }
    }

    /// Energy at the current state on the trial's scale: `carried` (the accepted trial's
    /// energy, re-based) if known, else evaluated exactly as the trials are. `None` if not
    /// finite or inadmissible.
    fn base_energy(&mut self, carried: Option<f64>) -> Option<f64> {
        if carried.is_some() {
            return carried;
        }
        self.ws.trial.x.copy_from_slice(&self.state.x);
        self.ws.trial.theta.copy_from_slice(&self.state.theta);
        self.trial_energy()
    }

    /// What to add to a trial's energy to measure it from the trial as the new base: the
    /// gravity potential is measured from the current positions.
    fn gravity_rebase(&self) -> f64 {
        self.ws
            .trial
            .x
            .iter()
            .zip(self.state.x.iter())
            .zip(self.model.mass.iter())
            .map(|((p, q), m)| m * self.model.gravity.dot(&(p - q)))
            .sum()
    }

    /// Largest step fraction (at most 1) along `ws.dx` / `ws.dir` that keeps the rotation of
    /// every edge, its stretch and the change of every twist angle within the settings, and
    /// every term within its [`PositionTerm::max_jump`] (0 if a term refuses the step).
    fn step_cap(&self) -> f64 {
        let n = self.state.x.len();
        let mut alpha: f64 = 1.0;
        let max_rot = self.settings.max_step_rotation;
        for j in 0..n - 1 {
            let f = &self.ws.frames[j];
            let de = self.ws.dx[j + 1] - self.ws.dx[j];
            let along = de.dot(&f.t);
            let perp = (de - f.t * along).norm() / f.len;
            if perp * alpha > max_rot {
                alpha = max_rot / perp;
            }
            if along.abs() * alpha > 0.9 * f.len {
                alpha = 0.9 * f.len / along.abs();
            }
            let dth = self.ws.dir[4 * j + 3].abs();
            if dth * alpha > 2.0 * max_rot {
                alpha = 2.0 * max_rot / dth;
            }
        }
        alpha.min(self.jump_fraction())
    }

    /// Whether the current iterate's gradient (`ws.grad`) is within its rounding floor
    /// (after [`Self::update_tolerances`]).
    fn at_rounding_floor(&mut self, tol_f: f64, tol_m: f64) -> bool {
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
    fn stop_at_floor(&mut self, iter: usize, res: (f64, f64)) -> (usize, (f64, f64)) {
        debug!(
            iter,
            force = res.0,
            moment = res.1,
            tolerance = ?self.ws.floor_tol,
            "newton stopped at the rounding floor"
        );
        self.ws.eff_tol = self.ws.floor_tol;
        self.ws.tangent_valid = true;
        (iter, res)
    }

    /// Residual (force, moment) at the trial (whose frames `trial_energy` computed), without
    /// allocating.
    fn trial_residual(&mut self) -> (f64, f64) {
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
            for term in &self.terms {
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

    /// Total energy of the current configuration.
    pub fn energy(&self) -> f64 {
        self.energy_breakdown().total()
    }

    /// Energy of the current configuration by term.
    pub fn energy_breakdown(&self) -> EnergyBreakdown {
        let ne = self.state.theta.len();
        let mut frames = vec![Frame::default(); ne];
        base_frames(&self.state, &mut frames);
        let mut grad = vec![0.0; 4 * self.state.x.len() - 1];
        let part =
            |p: Parts, g: &mut Vec<f64>| assemble(&self.model, p, &self.state, &frames, g, None);
        let none = Parts {
            stretch: false,
            bend: false,
            twist: false,
            gravity: false,
        };
        EnergyBreakdown {
            stretch: part(
                Parts {
                    stretch: true,
                    ..none
                },
                &mut grad,
            ),
            bend: part(Parts { bend: true, ..none }, &mut grad),
            twist: part(
                Parts {
                    twist: true,
                    ..none
                },
                &mut grad,
            ),
            gravity: gravity_energy_abs(&self.model, &self.state.x),
            terms: self.terms.iter().map(|t| t.energy(&self.state.x)).sum(),
        }
    }

    /// Residual of the current state: infinity norms of the free positional gradient (force)
    /// and of the free twist gradient (moment), for the current clamps.
    pub fn residual(&self) -> (f64, f64) {
        let mut r = self.clone();
        r.set_fixed();
        r.assemble_all(false)
    }

    /// The wrench the gripper at `end` applies to the cable in the current state (torque about the
    /// end node), or `None` if the end is free. In equilibrium it balances all other loads.
    pub fn reaction(&self, end: End) -> Option<Wrench> {
        self.clamps[end.index()]?;
        let mut r = self.clone();
        r.ws.fixed.iter_mut().for_each(|f| *f = false);
        r.assemble_all(false);
        let n = self.state.x.len();
        let g = &r.ws.grad;
        let node = |i: usize| Vector3::new(g[4 * i], g[4 * i + 1], g[4 * i + 2]);
        let (p, q, j) = match end {
            End::Start => (0, 1, 0),
            End::End => (n - 1, n - 2, n - 2),
        };
        let xp = self.state.x[p];
        let xq = self.state.x[q];
        let t = (self.state.x[j + 1] - self.state.x[j]).normalize();
        let force = node(p) + node(q);
        let torque = (xq - xp).cross(&node(q)) + t * g[4 * j + 3];
        Some(Wrench { force, torque })
    }

    /// `n_t` points uniformly spaced by arc length along the current centreline (the polyline of
    /// the nodes), from node 0 to node `N - 1` inclusive: the thesis's `c(t) ∈ R^{N_t x 3}`.
    /// `n_t = 1` gives node 0; `n_t = 0` gives no points.
    ///
    /// # Errors
    /// [`RodError::TooManyTrackingPoints`] if `n_t` exceeds
    /// [`Rod::MAX_TRACKING_POINTS`]; nothing is allocated then.
    pub fn tracking_points(&self, n_t: usize) -> Result<Vec<Point3<f64>>, RodError> {
        let mut out = Vec::new();
        self.tracking_points_into(n_t, &mut out)?;
        Ok(out)
    }

    /// The most tracking points [`Rod::tracking_points`] gives: as many as a rod may
    /// have nodes ([`RodParams::MAX_NODES`](crate::RodParams::MAX_NODES)).
    pub const MAX_TRACKING_POINTS: usize = crate::RodParams::MAX_NODES;

    /// As [`Rod::tracking_points`], writing into `out` (cleared first).
    ///
    /// # Errors
    /// As [`Rod::tracking_points`]; `out` is then left as it was.
    pub fn tracking_points_into(
        &self,
        n_t: usize,
        out: &mut Vec<Point3<f64>>,
    ) -> Result<(), RodError> {
        if n_t > Self::MAX_TRACKING_POINTS {
            return Err(RodError::TooManyTrackingPoints {
                n_t,
                max: Self::MAX_TRACKING_POINTS,
            });
        }
        out.clear();
        out.reserve(n_t);
        let x = &self.state.x;
        if n_t == 0 {
            return Ok(());
        }
        if n_t == 1 {
            out.push(x[0]);
            return Ok(());
        }
        let total: f64 = x.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let mut seg = 0;
        let mut seg_start = 0.0;
        let mut seg_len = (x[1] - x[0]).norm();
        for k in 0..n_t {
            let s = total * k as f64 / (n_t - 1) as f64;
            while seg + 2 < x.len() && s > seg_start + seg_len {
                seg_start += seg_len;
                seg += 1;
                seg_len = (x[seg + 1] - x[seg]).norm();
            }
            if k == n_t - 1 {
                out.push(x[x.len() - 1]);
                continue;
            }
            let u = if seg_len > 0.0 {
                ((s - seg_start) / seg_len).clamp(0.0, 1.0)
            } else {
                0.0
            };
            out.push(x[seg] + (x[seg + 1] - x[seg]) * u);
        }
        Ok(())
    }
}

/// Predictor for the free DOFs of an increment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Predictor {
    /// The tangent prediction, corrected by the terms (with terms).
    Tangent,
    /// The tangent prediction without the terms' corrections (with terms only).
    TangentRaw,
    Blend,
    ClampOnly,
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

/// Weights of the start and end grippers' rigid motions at normalised arc length `s`.
fn blend_weights(motion: &[Option<Isometry3<f64>>; 2], s: f64) -> (f64, f64) {
    match (&motion[0], &motion[1]) {
        (Some(_), Some(_)) => (1.0 - s, s),
        (Some(_), None) => (1.0, 0.0),
        (None, Some(_)) => (0.0, 1.0),
        (None, None) => (0.0, 0.0),
    }
}

/// Discretises the parameters.
fn build_model(p: &RodParams) -> Model {
    let n = p.num_nodes;
    let ne = n - 1;
    let l = p.edge_length();
    let rest_len = vec![l; ne];
    let mut vor_len = vec![0.0; n];
    for i in 1..ne {
        vor_len[i] = 0.5 * (rest_len[i - 1] + rest_len[i]);
    }
    let rho = p.linear_density();
    let mut mass = vec![0.0; n];
    for j in 0..ne {
        mass[j] += 0.5 * rho * rest_len[j];
        mass[j + 1] += 0.5 * rho * rest_len[j];
    }
    let k = p.natural_curvature;
    let kn = k.norm();
    let mut kappa_bar = vec![[0.0; 2]; n];
    if kn > 0.0 {
        for i in 1..ne {
            // A circular arc of curvature |k| turns by |k| l̄ per node: |κb| = 2 tan(|k| l̄ / 2).
            let mag = 2.0 * (0.5 * kn * vor_len[i]).tan();
            kappa_bar[i] = [k[0] / kn * mag, k[1] / kn * mag];
        }
    }
    let s = p.stiffness();
    Model {
        rest_len,
        vor_len,
        mass,
        kappa_bar,
        twist_bar: vec![0.0; n],
        ea: s.stretch,
        ei: s.bend,
        gj: s.twist,
        gravity: p.gravity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::RodParams;
    use nalgebra::Matrix3;

    /// A soft spring pulling node `node` to `anchor` plus a spring between `node` and `node + 1`
    /// (to exercise the off-diagonal Hessian blocks).
    #[derive(Debug)]
    struct Springs {
        node: usize,
        anchor: Point3<f64>,
        k: f64,
        k_pair: f64,
        rest: f64,
    }

    impl PositionTerm for Springs {
        fn energy(&self, x: &[Point3<f64>]) -> f64 {
            let d = x[self.node] - self.anchor;
            let e = x[self.node + 1] - x[self.node];
            0.5 * self.k * d.norm_squared() + 0.5 * self.k_pair * (e.norm() - self.rest).powi(2)
        }
        fn accumulate(
            &self,
            x: &[Point3<f64>],
            grad: &mut [Vector3<f64>],
            hess: &mut dyn HessianSink,
        ) -> f64 {
            let (i, j) = (self.node, self.node + 1);
            grad[i] += (x[i] - self.anchor) * self.k;
            hess.add_block(i, i, &(Matrix3::identity() * self.k));
            let e = x[j] - x[i];
            let l = e.norm();
            let t = e / l;
            let f = t * (self.k_pair * (l - self.rest));
            grad[j] += f;
            grad[i] -= f;
            let tt = t * t.transpose();
            let h =
                tt * self.k_pair + (Matrix3::identity() - tt) * (self.k_pair * (l - self.rest) / l);
            hess.add_block(i, i, &h);
            hess.add_block(j, j, &h);
            hess.add_block(i, j, &(-h));
            hess.add_block(j, i, &(-h));
            self.energy(x)
        }
    }

    #[test]
    fn position_term_enters_gradient_and_hessian_exactly() {
        let n = 6;
        let params = RodParams::new(5.0, n, 0.1, 1e3)
            .with_linear_density(0.3)
            .with_gravity(Vector3::new(0.1, 0.2, -1.0));
        let nodes: Vec<Point3<f64>> = (0..n)
            .map(|i| {
                let s = i as f64;
                Point3::new(s, 0.3 * (0.7 * s).sin(), 0.2 * s * s / 5.0)
            })
            .collect();
        let mut rod = Rod::from_nodes(params, &nodes).unwrap();
        rod.add_term(Box::new(Springs {
            node: 2,
            anchor: Point3::new(2.0, 0.5, -0.4),
            k: 7.0,
            k_pair: 3.0,
            rest: 0.6,
        }));
        rod.set_fixed();
        rod.assemble_all(true);
        let grad = rod.ws.grad.clone();
        let hess = rod.ws.hess.clone();
        let nd = grad.len();
        // Total energy E(q; q0) through the trial machinery.
        let base = rod.clone();
        let energy = |q: &[f64]| {
            let mut r = base.clone();
            base_frames(&r.state, &mut r.ws.frames);
            for i in 0..n {
                r.ws.trial.x[i] = Point3::new(q[4 * i], q[4 * i + 1], q[4 * i + 2]);
                if i + 1 < n {
                    r.ws.trial.theta[i] = q[4 * i + 3];
                }
            }
            r.trial_energy().unwrap()
        };
        let mut q0 = vec![0.0; nd];
        for i in 0..n {
            for k in 0..3 {
                q0[4 * i + k] = nodes[i][k];
            }
        }
        let h = 1e-6;
        let mut gerr: f64 = 0.0;
        let mut gmax: f64 = 0.0;
        for d in 0..nd {
            let mut qp = q0.clone();
            qp[d] += h;
            let mut qm = q0.clone();
            qm[d] -= h;
            let fd = (energy(&qp) - energy(&qm)) / (2.0 * h);
            gerr = gerr.max((fd - grad[d]).abs());
            gmax = gmax.max(grad[d].abs());
        }
        assert!(gerr < 1e-6 * gmax, "gradient error {gerr} (max {gmax})");
        let h = 1e-4;
        let mut herr: f64 = 0.0;
        let mut hmax: f64 = 0.0;
        for a in 0..nd {
            for b in 0..=a {
                let ev = |sa: f64, sb: f64| {
                    let mut q = q0.clone();
                    q[a] += sa * h;
                    q[b] += sb * h;
                    energy(&q)
                };
                let fd =
                    (ev(1.0, 1.0) - ev(1.0, -1.0) - ev(-1.0, 1.0) + ev(-1.0, -1.0)) / (4.0 * h * h);
                herr = herr.max((fd - hess.get(a, b)).abs());
                hmax = hmax.max(hess.get(a, b).abs());
            }
        }
        assert!(herr < 1e-5 * hmax, "Hessian error {herr} (max {hmax})");
        // Without the term the gradient differs (the hook is really used).
        let mut bare = base.clone();
        bare.clear_terms();
        bare.set_fixed();
        bare.assemble_all(false);
        assert!((bare.ws.grad[8] - grad[8]).abs() > 1.0);
    }

    #[test]
    fn position_term_spring_on_a_cantilever_tip_matches_beam_theory() {
        // Tip spring k_s towards an anchor at height d: δ = k_s d / (k_s + 3 EI / L³).
        let n = 60;
        let r: f64 = 0.01;
        let e = 4.0 / (std::f64::consts::PI * r.powi(4)); // EI = 1
        let params = RodParams::new(1.0, n, r, e);
        let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
        rod.clamp(End::Start, Isometry3::identity()).unwrap();
        let (ks, d) = (5.0, 1e-3);
        let l_eff = 1.0 - params.edge_length() / 2.0;
        #[derive(Debug)]
        struct Anchor(usize, Point3<f64>, f64);
        impl PositionTerm for Anchor {
            fn energy(&self, x: &[Point3<f64>]) -> f64 {
                0.5 * self.2 * (x[self.0] - self.1).norm_squared()
            }
            fn accumulate(
                &self,
                x: &[Point3<f64>],
                g: &mut [Vector3<f64>],
                h: &mut dyn HessianSink,
            ) -> f64 {
                g[self.0] += (x[self.0] - self.1) * self.2;
                h.add_block(self.0, self.0, &(Matrix3::identity() * self.2));
                self.energy(x)
            }
        }
        rod.add_term(Box::new(Anchor(n - 1, Point3::new(1.0, 0.0, d), ks)));
        let rep = rod.equilibrate().unwrap();
        assert!(rep.force_residual <= rep.force_tolerance);
        let k_beam = 3.0 / l_eff.powi(3);
        let exact = ks * d / (ks + k_beam);
        let tip = rod.nodes()[n - 1].z;
        assert!((tip - exact).abs() < 1e-3 * exact, "tip {tip} vs {exact}");
    }
}
