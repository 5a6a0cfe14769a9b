//! Exact distance from a cable segment's axis to an obstacle, with gradient and Hessian.
//!
//! The axis point is `p(s) = (1 - s) a + s b`, `e = b - a`. The distance `f(s) = φ(p(s))`
//! to a convex obstacle is convex and C¹ in `s` outside the obstacle, so its minimiser
//! `s*` on `[0, 1]` is found exactly (to round-off) by safeguarded Newton on `f'(s) = n·e`,
//! bracketed by bisection, using the exact closest feature at each trial `s`.
//!
//! Gradient (envelope theorem): `∂g/∂a = (1 - s*) n`, `∂g/∂b = s* n`.
//!
//! Hessian, with `Hp = ∇²φ(p*)` of the closest feature (see [`super::feature`]):
//! - `s*` at an end (`f'(0) >= 0` or `f'(1) <= 0`): `g = φ(a)` or `φ(b)` locally, so the
//!   Hessian is `Wᵀ Hp W` with `W = [(1 - s) I, s I]`;
//! - `s*` interior with `k = eᵀ Hp e > 0`: `s*` moves with `(a, b)` (implicit function
//!   theorem) and the Hessian is `Wᵀ Hp W - c cᵀ / k` with
//!   `c = [(1 - s) Hp e - n ; s Hp e + n]`.
//!
//! Not smooth: where `k = 0` at an interior `s*` (the segment is parallel to a face, or
//! exactly parallel to an edge/axis line), the minimiser is not unique and the distance is
//! only Lipschitz; we then keep `s*` frozen (Hessian `Wᵀ Hp W`, a one-sided second
//! derivative) and the gradient is a valid subgradient. Likewise, on the measure-zero set
//! where the closest feature switches (face to edge, side to rim, ...), the distance is C¹
//! but its Hessian jumps; we use the feature found at `p*`.

use nalgebra::{Matrix3, Matrix6, Point3, Vector3, Vector6};

use super::feature::PointDistance;
use super::obstacle::Obstacle;

/// Closest point of a segment's axis to an obstacle.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SegmentDistance {
    /// Parameter of the closest axis point (`0` at `a`, `1` at `b`).
    pub(crate) s: f64,
    /// Whether `s` is a free interior minimiser (the implicit-function correction applies).
    pub(crate) interior: bool,
    /// Distance of the axis to the obstacle at `s`, its normal and feature Hessian.
    pub(crate) at: PointDistance,
}

/// Maximum safeguarded-Newton iterations (bisection alone needs ~53 for full precision).
const MAX_ITER: usize = 80;

/// Exact closest point of the axis `a`-`b` to `obs`.
pub(crate) fn segment_distance(
    obs: &Obstacle,
    a: &Point3<f64>,
    b: &Point3<f64>,
    with_hessian: bool,
) -> SegmentDistance {
    let e = b - a;
    let eval = |s: f64, h: bool| {
        let p = a + e * s;
        obs.closest_feature(&p).eval(&p, h)
    };
    let end = |s: f64, at: PointDistance| SegmentDistance {
        s,
        interior: false,
        at,
    };
    let d0 = eval(0.0, true);
    let fp0 = d0.normal.dot(&e);
    if fp0 >= 0.0 {
        return end(0.0, d0);
    }
    let d1 = eval(1.0, true);
    let fp1 = d1.normal.dot(&e);
    if fp1 <= 0.0 {
        return end(1.0, d1);
    }
    let tol = 1e-15 * e.norm();
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    let mut s = fp0 / (fp0 - fp1);
    let mut at = eval(s, true);
    for _ in 0..MAX_ITER {
        let fp = at.normal.dot(&e);
        if fp.abs() <= tol {
            break;
        }
        if fp > 0.0 {
            hi = s;
        } else {
            lo = s;
        }
        let fpp = e.dot(&(at.hessian * e));
        let newton = if fpp > 0.0 { s - fp / fpp } else { f64::NAN };
        let next = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if hi - lo <= 4.0 * f64::EPSILON || next == s {
            break;
        }
        s = next;
        at = eval(s, true);
    }
    if !with_hessian {
        at.hessian = Matrix3::zeros();
    }
    SegmentDistance {
        s,
        interior: true,
        at,
    }
}

impl SegmentDistance {
    /// Gradient of the distance with respect to `(a, b)`.
    pub(crate) fn gradient(&self) -> Vector6<f64> {
        let n = self.at.normal;
        let (wa, wb) = (1.0 - self.s, self.s);
        Vector6::new(wa * n.x, wa * n.y, wa * n.z, wb * n.x, wb * n.y, wb * n.z)
    }

    /// Hessian of the distance with respect to `(a, b)` (see the module doc).
    pub(crate) fn hessian(&self, e: &Vector3<f64>) -> Matrix6<f64> {
        let hp = &self.at.hessian;
        let (wa, wb) = (1.0 - self.s, self.s);
        let mut h = Matrix6::zeros();
        h.fixed_view_mut::<3, 3>(0, 0).copy_from(&(hp * (wa * wa)));
        h.fixed_view_mut::<3, 3>(0, 3).copy_from(&(hp * (wa * wb)));
        h.fixed_view_mut::<3, 3>(3, 0).copy_from(&(hp * (wa * wb)));
        h.fixed_view_mut::<3, 3>(3, 3).copy_from(&(hp * (wb * wb)));
        if self.interior {
            let hpe = hp * e;
            let k = e.dot(&hpe);
            if k > 1e-12 * e.norm_squared() * hp.trace().abs() && k > 0.0 {
                let n = &self.at.normal;
                let ca = hpe * wa - n;
                let cb = hpe * wb + n;
                let c = Vector6::new(ca.x, ca.y, ca.z, cb.x, cb.y, cb.z);
                h -= c * c.transpose() / k;
            }
        }
        h
    }
}
