//! Lagged IPC friction (Li et al. 2020): the smoothed dissipation potential of one increment
//! over the contact pairs of the lagged state, and how the contact set builds it
//! ([`SolverHooks::lagged_term`]).

use std::sync::Arc;

use nalgebra::{Matrix3, Point3, Vector3};

use super::ContactSet;
use super::pairs::Active;
use crate::term::{HessianSink, Lagged, LaggedValue, PositionTerm, SolverHooks};

/// One contact pair's lagged friction data.
#[derive(Debug, Clone)]
struct FrictionPair {
    /// The first node and, for a segment, the lagged parameter `s` of its contact point
    /// `(1 - s) x_k + s x_{k+1}` (`None` for a node).
    node: usize,
    s: Option<f64>,
    /// The contact point at the increment's start.
    start: Point3<f64>,
    /// The lagged contact normal (the tangent plane is its orthogonal complement).
    normal: Vector3<f64>,
    /// `μ λ`: the friction coefficient times the lagged normal force.
    weight: f64,
}

impl FrictionPair {
    /// The node weights of the contact point: `[(k, 1)]` or `[(k, 1 - s), (k + 1, s)]`.
    fn nodes(&self) -> ([(usize, f64); 2], usize) {
        match self.s {
            None => ([(self.node, 1.0), (self.node, 0.0)], 1),
            Some(s) => ([(self.node, 1.0 - s), (self.node + 1, s)], 2),
        }
    }

    /// The tangential displacement `u = P (p(x) - p_start)` of the contact point
    /// (`P = I - n nᵀ`).
    fn tangential(&self, x: &[Point3<f64>]) -> Vector3<f64> {
        let (nodes, m) = self.nodes();
        let p = nodes[..m]
            .iter()
            .fold(Vector3::zeros(), |a, (k, w)| a + x[*k].coords * *w);
        let d = p - self.start.coords;
        d - self.normal * self.normal.dot(&d)
    }
}

/// The mollifier `f0` of IPC with displacement scale `eps` at `y >= 0`, `f0'(y) / y` and
/// the coefficient `c` of the Hessian `(f0'/y) P + c u uᵀ` of `f0(|u|)`:
/// `f0 = -y³/(3ε²) + y²/ε + ε/3` below `ε`, `y` above (C¹, convex, `f0'(0) = 0`).
fn mollifier(y: f64, eps: f64) -> (f64, f64, f64) {
    if y < eps {
        let e2 = eps * eps;
        let c = if y > 0.0 { -1.0 / (e2 * y) } else { 0.0 };
        (
            -y * y * y / (3.0 * e2) + y * y / eps + eps / 3.0,
            2.0 / eps - y / e2,
            c,
        )
    } else {
        (y, 1.0 / y, -1.0 / (y * y * y))
    }
}

/// The friction term of one increment: `D(x) = Σ μ λ f0(|P (p(x) - p_start)|)` over the
/// lagged pairs. Convex in `x` (its exact Hessian is positive semi-definite, see the module
/// documentation), so nothing needs projecting.
#[derive(Debug, Clone)]
pub(super) struct Friction {
    eps: f64,
    pairs: Vec<FrictionPair>,
}

impl Friction {
    /// `μ λ f0(|u|)`, and with `out` its gradient and Hessian, of pair `pair`.
    fn pair(
        &self,
        pair: &FrictionPair,
        x: &[Point3<f64>],
        out: Option<(&mut [Vector3<f64>], &mut dyn HessianSink)>,
    ) -> f64 {
        let u = pair.tangential(x);
        let (f0, f1y, c) = mollifier(u.norm(), self.eps);
        if let Some((grad, hess)) = out {
            let g = u * (pair.weight * f1y);
            let p = Matrix3::identity() - pair.normal * pair.normal.transpose();
            let h = (p * f1y + u * u.transpose() * c) * pair.weight;
            let (nodes, m) = pair.nodes();
            for (a, wa) in &nodes[..m] {
                grad[*a] += g * *wa;
                for (b, wb) in &nodes[..m] {
                    hess.add_block(*a, *b, &(h * (*wa * *wb)));
                }
            }
        }
        pair.weight * f0
    }

    fn evaluate(
        &self,
        x: &[Point3<f64>],
        mut out: Option<(&mut [Vector3<f64>], &mut dyn HessianSink)>,
    ) -> f64 {
        let n = x.len();
        let fits = |p: &FrictionPair| p.node + usize::from(p.s.is_some()) < n;
        if !self.pairs.iter().all(fits) || out.as_ref().is_some_and(|(g, _)| g.len() != n) {
            tracing::error!(
                nodes = n,
                "friction: node count differs from the lagged one"
            );
            return f64::INFINITY;
        }
        let mut energy = 0.0;
        for pair in &self.pairs {
            let o = out
                .as_mut()
                .map(|(g, h)| (&mut **g, &mut **h as &mut dyn HessianSink));
            energy += self.pair(pair, x, o);
        }
        if energy.is_finite() {
            energy
        } else {
            f64::INFINITY
        }
    }
}

impl PositionTerm for Friction {
    fn energy(&self, x: &[Point3<f64>]) -> f64 {
        self.evaluate(x, None)
    }

    fn accumulate(
        &self,
        x: &[Point3<f64>],
        grad: &mut [Vector3<f64>],
        hess: &mut dyn HessianSink,
    ) -> f64 {
        self.evaluate(x, Some((grad, hess)))
    }
}

impl SolverHooks for Friction {}

impl ContactSet {
    /// The friction term of the increment that starts at `start`, with the normal forces,
    /// normals and contact points of the pairs in the activation band at `at` (obstacles
    /// with friction only); `None` without friction, or for mismatched or inadmissible
    /// input (then the increment has no friction, and the solve's own checks fail).
    pub(super) fn lagged_friction(
        &self,
        start: &[Point3<f64>],
        at: &[Point3<f64>],
    ) -> Option<Lagged> {
        if !self.has_friction() || start.len() != at.len() || super::check_finite(at).is_err() {
            return None;
        }
        let mu = |oi: usize| self.obstacles[oi].friction();
        let Ok(active) = self.active_pairs(at, false, &|oi| mu(oi) > 0.0) else {
            return None;
        };
        let mut pairs = Vec::with_capacity(active.len());
        let mut values = Vec::with_capacity(active.len());
        for a in &active {
            let (obstacle, element, _, gap) = a.element();
            let force = -self.params.derivative(gap);
            let (s, normal) = match a {
                Active::Node { normal, .. } => (None, *normal),
                Active::Segment { dist, .. } => (Some(dist.s), dist.at.normal),
            };
            let start_point = match s {
                None => start[element],
                Some(s) => start[element] + (start[element + 1] - start[element]) * s,
            };
            values.push(LaggedValue {
                source: obstacle,
                element,
                value: force,
            });
            pairs.push(FrictionPair {
                node: element,
                s,
                start: start_point,
                normal,
                weight: mu(obstacle) * force,
            });
        }
        let term = Friction {
            eps: self.friction_scale,
            pairs,
        };
        Some(Lagged {
            term: Arc::new(term),
            values,
            sources: self.obstacles.iter().map(|o| o.name().to_owned()).collect(),
            tolerance: self.lag_tolerance,
            max_iterations: self.max_lag_iterations,
        })
    }

    /// Whether an obstacle has friction.
    pub(super) fn has_friction(&self) -> bool {
        self.obstacles.iter().any(|o| o.friction() > 0.0)
    }
}
