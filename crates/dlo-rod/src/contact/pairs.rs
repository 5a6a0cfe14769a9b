//! The pairs in the activation band: which elements of the cable are near enough an
//! obstacle for the barrier to act (node or segment, with the data of its Hessian), the cache
//! of the last configuration's pairs, and the barrier's energy, gradient and Hessian over
//! them.

use std::sync::{Arc, Mutex};

use nalgebra::{Matrix3, Matrix6, Point3, SymmetricEigen, Vector3, Vector6};

use super::segment::{SegmentDistance, segment_distance};
use super::{ContactSet, bounding_box};
use crate::term::{HessianSink, NodeVector};

/// A pair inside the activation band, recorded before anything is written.
#[derive(Debug)]
pub(super) enum Active {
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
    pub(super) fn gap_gradient(&self) -> NodeVector {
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
    pub(super) fn gap_change(&self, dx: &[Vector3<f64>]) -> f64 {
        match self {
            Active::Node { node, normal, .. } => normal.dot(&dx[*node]),
            Active::Segment { index, dist, .. } => {
                let d = dx[*index] * (1.0 - dist.s) + dx[*index + 1] * dist.s;
                dist.at.normal.dot(&d)
            }
        }
    }

    /// (obstacle, element index, node-based, gap).
    pub(super) fn element(&self) -> (usize, usize, bool, f64) {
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
pub(super) struct PairCache(Mutex<Option<CachedPairs>>);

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

impl ContactSet {
    /// The pairs in the band over all obstacles, with Hessian data, from the cache when `x`
    /// is the configuration last evaluated (see [`PairCache`]); `Err` if a gap is not
    /// positive. Expects finite positions.
    pub(super) fn all_pairs(&self, x: &[Point3<f64>]) -> Result<Arc<Vec<Active>>, ()> {
        if let Some(pairs) = self.last.get(x) {
            return Ok(pairs);
        }
        let pairs = Arc::new(self.active_pairs(x, true, &|_| true)?);
        self.last.put(x, &pairs);
        Ok(pairs)
    }

    /// Pairs inside the activation band; `Err(())` if some gap is `<= 0` (infinite energy).
    pub(super) fn active_pairs(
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
    pub(super) fn evaluate(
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
