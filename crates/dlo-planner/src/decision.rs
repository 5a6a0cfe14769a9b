//! How a control decision is bounded: the thesis's law (scale `G (c_D - c_C)` down to
//! the step bound, clamp at the limits) or the constrained decision, the nearest
//! increment to it that keeps the step bound, the limits and every obstacle row.
//!
//! The constrained decision solves, in scaled units `x = dr / s`,
//!
//! `minimise |x - x*|^2  subject to  |x| <= u,  lo <= s x <= hi,  a_i · (s x) <= b_i`,
//!
//! with `x* = G (c_D - c_C) / s` the model's unbounded proposal, the limits' rows
//! around the observed configuration, the plant's [`LinearConstraint`]s and one row per
//! [`PointClearance`] through the model's forward Jacobian `A` (or `G`'s
//! pseudo-inverse): `-(n^T A_j) dr <= max(gap, 0)`, the predicted point staying
//! outside. With nothing in the way the answer is the thesis's `x*` scaled to `u`,
//! bit for bit, found without a solve; otherwise clarabel solves the programme
//! (a second-order cone and a nonnegative orthant, see [`crate::qp`]).
//!
//! When the constraints cut that step to a sliver (the model's step points straight
//! into them), the decision is instead the admissible step that minimises the
//! model's predicted shape error `|c_D - c_C - A dr|^2`, which may use other DOF
//! than the blocked direction (smmap's least-squares controller's objective).

use dlo_jacobian::Estimator;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::config::DofLimit;
use crate::constraint::{ConstraintKind, Constraints};
use crate::qp::{Qp, QpCache, QpOutcome};

/// A constrained decision whose (scaled) norm is at most this fraction of the
/// thesis's step (the proposal's norm, at most the step bound) is blocked
/// ([`Failure::Blocked`](crate::Failure::Blocked)).
pub const BLOCKED_RELATIVE: f64 = 1e-6;

/// Which rule bounds a control decision ([`PlannerConfig::decision`](crate::PlannerConfig::decision)).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub enum DecisionRule {
    /// The thesis's law (eq. 2.11, 2.12): `G (c_D - c_C)` scaled down to norm `u`,
    /// then clamped at the limits. Obstacle constraints in observations are ignored.
    #[default]
    Unconstrained,
    /// The nearest increment to `G (c_D - c_C)` that keeps the step bound, the limits
    /// and the observation's obstacle constraints (a small convex programme).
    Constrained(ConstrainedDecision),
}

/// Settings of [`DecisionRule::Constrained`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConstrainedDecision {
    /// Whether the tracking points' clearances
    /// ([`PointClearance`](crate::PointClearance)) become rows
    /// through the model. Default `true`.
    pub tracking_points: bool,
    /// Interior-point iteration cap of the solver (1 to 1000). Default 50.
    pub max_iterations: u32,
}

impl Default for ConstrainedDecision {
    fn default() -> Self {
        Self {
            tracking_points: true,
            max_iterations: 50,
        }
    }
}

/// A constrained decision ([`ConstrainedDecision::decide`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BoundedDecision {
    /// The increment of the whole decision (unscaled).
    pub dr: DVector<f64>,
    /// Constraints active at it.
    pub active: Vec<ConstraintKind>,
    /// Rows in the programme (limits and obstacles, not the step bound).
    pub rows: usize,
    /// Solver iterations (0 without a solve).
    pub iterations: u32,
    /// Whether the shape-error objective was used (the thesis's step was blocked).
    pub shape_objective: bool,
}

/// Why a constrained decision has no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecisionError {
    /// No increment keeps every constraint: an irreducible set of them.
    #[error("no increment keeps every constraint; binding: {0:?}")]
    Infeasible(Vec<ConstraintKind>),
    /// The solver stopped without an answer.
    #[error("the solver stopped with {status} after {iterations} iterations")]
    Solver {
        /// Its status.
        status: String,
        /// Iterations done.
        iterations: u32,
    },
}

/// What the constrained decision needs to know (the planner fills it from its
/// configuration, the observation and its model).
#[derive(Debug, Clone, Copy)]
pub struct DecisionProblem<'a> {
    /// The model's unbounded proposal `G (c_D - c_C)` (unscaled).
    pub proposal: &'a DVector<f64>,
    /// The shape error `c_D - c_C`.
    pub error: &'a DVector<f64>,
    /// The observed configuration `r`.
    pub r: &'a DVector<f64>,
    /// Per-DOF scales.
    pub scales: &'a [f64],
    /// Step bound `u` (scaled).
    pub step_bound: f64,
    /// Optional minimum step (scaled): a shorter answer is lengthened towards it as
    /// far as every row allows.
    pub min_step: Option<f64>,
    /// Per-DOF limits (empty or length `m`).
    pub limits: &'a [Option<DofLimit>],
    /// The observation's constraints.
    pub constraints: Option<&'a Constraints>,
    /// The model.
    pub estimator: &'a dyn Estimator,
}

impl ConstrainedDecision {
    /// The constrained decision for `p` (see [`DecisionRule::Constrained`] and the
    /// crate's doc): what [`Planner`](crate::Planner) does at each decision, callable
    /// on its own. Deterministic; never panics.
    ///
    /// # Errors
    /// [`DecisionError::Infeasible`] naming an irreducible set of contradictory
    /// constraints, or [`DecisionError::Solver`].
    pub fn decide(&self, p: &DecisionProblem<'_>) -> Result<BoundedDecision, DecisionError> {
        constrained(self, p, &mut DecisionCache::default())
    }

    /// [`decide`](Self::decide) with a solver kept in `cache` from the previous
    /// decision of the same shape (same DOF, row count and objective), which saves
    /// the solver's setup; what a [`Planner`](crate::Planner) does. The answer depends
    /// on the decisions `cache` saw before only in the last bits of the solver's
    /// arithmetic, and is the same for the same sequence of decisions.
    ///
    /// # Errors
    /// As [`decide`](Self::decide).
    pub fn decide_with(
        &self,
        p: &DecisionProblem<'_>,
        cache: &mut DecisionCache,
    ) -> Result<BoundedDecision, DecisionError> {
        constrained(self, p, cache)
    }
}

/// The solver state [`ConstrainedDecision::decide_with`] keeps between decisions.
#[derive(Debug, Default)]
pub struct DecisionCache {
    qp: QpCache,
}

/// The programme's inequality rows `a x <= b` in scaled `x`, with what each one is.
#[derive(Default)]
struct Rows {
    a: Vec<f64>,
    b: Vec<f64>,
    kinds: Vec<ConstraintKind>,
}

impl Rows {
    /// The rows of `p`: the DOF limits, then the plant's rows, then the tracking
    /// points' clearances through the model (if `settings` says so).
    fn of(settings: &ConstrainedDecision, p: &DecisionProblem<'_>) -> Self {
        let mut rows = Self::default();
        rows.limits(p);
        if let Some(c) = p.constraints {
            for row in &c.rows {
                rows.push(
                    row.kind,
                    row.a.iter().zip(p.scales).map(|(a, s)| a * s),
                    row.b,
                );
            }
            if settings.tracking_points && !c.points.is_empty() {
                rows.tracking_points(p, c);
            }
        }
        rows
    }

    fn push(&mut self, kind: ConstraintKind, row: impl Iterator<Item = f64>, bound: f64) {
        self.a.extend(row);
        self.b.push(bound);
        self.kinds.push(kind);
    }

    /// Two rows per limited DOF: `r + dr` within the limit (a DOF already outside
    /// may stay where it is).
    fn limits(&mut self, p: &DecisionProblem<'_>) {
        let m = p.r.len();
        for (dof, limit) in p.limits.iter().enumerate() {
            if let Some(l) = limit {
                let s = p.scales[dof];
                let hi = (l.max - p.r[dof]).max(0.0);
                let lo = (l.min - p.r[dof]).min(0.0);
                let unit = |sign: f64| (0..m).map(move |j| if j == dof { sign * s } else { 0.0 });
                self.push(ConstraintKind::DofLimit { dof, upper: true }, unit(1.0), hi);
                self.push(
                    ConstraintKind::DofLimit { dof, upper: false },
                    unit(-1.0),
                    -lo,
                );
            }
        }
    }

    /// One row per tracking point's clearance: its predicted motion into the obstacle
    /// at most its gap.
    fn tracking_points(&mut self, p: &DecisionProblem<'_>, c: &crate::Constraints) {
        let Some(model) = PointModel::new(p.estimator) else {
            return;
        };
        for pc in &c.points {
            let row = model.inward(pc.point, &pc.normal);
            // A row the model says no DOF moves is kept by any increment.
            if row.iter().all(|v| *v == 0.0) {
                continue;
            }
            let kind = ConstraintKind::TrackingPoint {
                point: pc.point,
                obstacle: pc.obstacle,
            };
            let scaled = row.iter().zip(p.scales).map(|(a, s)| a * s);
            self.push(kind, scaled, pc.gap.max(0.0));
        }
    }
}

fn constrained(
    settings: &ConstrainedDecision,
    p: &DecisionProblem<'_>,
    cache: &mut DecisionCache,
) -> Result<BoundedDecision, DecisionError> {
    let rows = Rows::of(settings, p);
    let target: Vec<f64> = p
        .proposal
        .iter()
        .zip(p.scales)
        .map(|(v, s)| v / s)
        .collect();
    let qp = Qp {
        target: &target,
        quadratic: None,
        a: &rows.a,
        b: &rows.b,
        radius: p.step_bound,
        max_iterations: settings.max_iterations,
    };
    let mut shape_objective = false;
    let mut outcome = qp.solve(&mut cache.qp);
    if let QpOutcome::Solved { x, .. } = &outcome
        && blocked(x, &target, p.step_bound)
        && let Some((pm, q)) = shape_error(p)
    {
        // The thesis's step points into the constraints: take the step that, by the
        // model, reduces the shape error most among the admissible ones instead.
        shape_objective = true;
        outcome = Qp {
            quadratic: Some((&pm, &q)),
            ..qp
        }
        .solve(&mut cache.qp);
    }
    decision_of(outcome, &rows, p, shape_objective)
}

/// The decision (unscaled) or the error of the programme's `outcome`.
fn decision_of(
    outcome: QpOutcome,
    rows: &Rows,
    p: &DecisionProblem<'_>,
    shape_objective: bool,
) -> Result<BoundedDecision, DecisionError> {
    let kinds = &rows.kinds;
    match outcome {
        QpOutcome::Solved {
            x,
            active,
            ball_active,
            iterations,
        } => {
            let x = lengthen(x, p.min_step, &rows.a, &rows.b);
            let mut active: Vec<ConstraintKind> = active.into_iter().map(|i| kinds[i]).collect();
            if ball_active {
                active.push(ConstraintKind::StepBound);
            }
            let m = p.r.len();
            Ok(BoundedDecision {
                dr: DVector::from_iterator(m, x.iter().zip(p.scales).map(|(x, s)| x * s)),
                active,
                rows: kinds.len(),
                iterations,
                shape_objective,
            })
        }
        QpOutcome::Infeasible { rows, ball } => {
            let mut binding: Vec<ConstraintKind> = rows.into_iter().map(|i| kinds[i]).collect();
            if ball {
                binding.push(ConstraintKind::StepBound);
            }
            Err(DecisionError::Infeasible(binding))
        }
        QpOutcome::Failed { status, iterations } => {
            Err(DecisionError::Solver { status, iterations })
        }
    }
}

/// Whether the constrained step `x` is a sliver (a thousandth) of the thesis's step
/// towards `target` (scaled to the bound).
fn blocked(x: &[f64], target: &[f64], u: f64) -> bool {
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    norm(x) <= SHAPE_FALLBACK_RELATIVE * norm(target).min(u)
}

/// The constrained step is replaced by the shape-error step when it is at most this
/// fraction of the thesis's step.
const SHAPE_FALLBACK_RELATIVE: f64 = 1e-3;

/// The model's predicted shape error after the step, `|e - A S x|^2 / 2` in scaled
/// units, as `(P, q)` (row-major `P`, with a tiny ridge): `P = S A^T A S`,
/// `q = -S A^T e`. Through `G` (no forward model): `A^T A = (G G^T)^-1` and
/// `A^T e = (G G^T)^-1 G e`.
fn shape_error(p: &DecisionProblem<'_>) -> Option<(Vec<f64>, Vec<f64>)> {
    let m = p.r.len();
    let s = DVector::from_column_slice(p.scales);
    let (ata, ate) = match p.estimator.forward() {
        Some(a) => (a.transpose() * a, a.transpose() * p.error),
        None => {
            let g = p.estimator.inverse()?;
            let gram = g * g.transpose();
            let ridge = 1e-12 * gram.trace().max(f64::MIN_POSITIVE);
            let inv = (gram + DMatrix::identity(m, m) * ridge)
                .cholesky()?
                .inverse();
            let ate = &inv * p.proposal;
            (inv, ate)
        }
    };
    let mut pm = DMatrix::from_fn(m, m, |i, j| s[i] * ata[(i, j)] * s[j]);
    let ridge = 1e-9 * pm.trace().max(f64::MIN_POSITIVE) / m as f64;
    for i in 0..m {
        pm[(i, i)] += ridge;
    }
    let q: Vec<f64> = (0..m).map(|i| -s[i] * ate[i]).collect();
    if pm.iter().chain(&q).any(|v| !v.is_finite()) {
        return None;
    }
    // Row-major (P is symmetric, so the transpose's column-major slice).
    Some((pm.transpose().as_slice().to_vec(), q))
}

/// `x` lengthened towards norm `min_step` along itself, as far as every row
/// `a_i · x <= b_i` allows (never shortened).
fn lengthen(mut x: Vec<f64>, min_step: Option<f64>, a: &[f64], b: &[f64]) -> Vec<f64> {
    let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let Some(min) = min_step else { return x };
    if !(norm > 0.0 && norm < min) {
        return x;
    }
    let m = x.len();
    let mut t = min / norm;
    for (row, &bound) in a.chunks_exact(m).zip(b) {
        let ax: f64 = row.iter().zip(&x).map(|(a, x)| a * x).sum();
        if ax > 0.0 {
            t = t.min(bound / ax);
        }
    }
    if t > 1.0 {
        x.iter_mut().for_each(|v| *v *= t);
    }
    x
}

/// The model's prediction of the tracking points' motion, `dc = A dr`: the forward
/// Jacobian where the estimator has one, else `G`'s pseudo-inverse
/// `G^T (G G^T)^-1` (applied row by row, without forming it).
enum PointModel<'a> {
    Forward(&'a DMatrix<f64>),
    Inverse {
        g: &'a DMatrix<f64>,
        /// `(G G^T)^-1` (`m x m`).
        gram_inv: DMatrix<f64>,
    },
}

impl<'a> PointModel<'a> {
    fn new(estimator: &'a dyn Estimator) -> Option<Self> {
        if let Some(a) = estimator.forward() {
            return Some(Self::Forward(a));
        }
        let g = estimator.inverse()?;
        let gram = g * g.transpose();
        // A tiny ridge keeps a rank-deficient G from failing; it only matters where
        // G's rows are (nearly) dependent.
        let ridge = 1e-12 * gram.trace().max(f64::MIN_POSITIVE);
        let gram = gram + DMatrix::identity(g.nrows(), g.nrows()) * ridge;
        let gram_inv = gram.cholesky()?.inverse();
        Some(Self::Inverse { g, gram_inv })
    }

    /// `-(n^T A_j)`: the row whose product with `dr` is the predicted motion of
    /// point `j` into the obstacle (along `-n`).
    fn inward(&self, j: usize, n: &[f64; 3]) -> Vec<f64> {
        match self {
            Self::Forward(a) => (0..a.ncols())
                .map(|k| -(0..3).map(|i| n[i] * a[(3 * j + i, k)]).sum::<f64>())
                .collect(),
            Self::Inverse { g, gram_inv } => {
                // n^T A_j = (G_j n)^T (G G^T)^-1, with G_j the point's three columns.
                let m = g.nrows();
                let gn = DVector::from_iterator(
                    m,
                    (0..m).map(|k| (0..3).map(|i| g[(k, 3 * j + i)] * n[i]).sum::<f64>()),
                );
                (gram_inv * gn).iter().map(|v| -v).collect()
            }
        }
    }
}
