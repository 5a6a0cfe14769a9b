//! Closest features of obstacles and the exact distance, gradient and Hessian to each.
//!
//! Within the region of space where one feature is the closest, the distance from a point
//! `p` to the obstacle equals the distance to that feature, which is smooth there:
//!
//! | feature | distance `φ(p)` | Hessian `∇²φ` |
//! |---|---|---|
//! | plane `(n, d)` | `n·p - d` | `0` |
//! | line `(c, t)` inflated by `R` | `ρ - R`, `ρ = |P(p - c)|`, `P = I - t tᵀ` | `(P - n nᵀ) / ρ` |
//! | point `c` inflated by `R` | `ρ - R`, `ρ = |p - c|` | `(I - n nᵀ) / ρ` |
//! | circle (cylinder rim) `(c, t, R)` | `D = |p - q|`, `q = c + R u` | `((I - n nᵀ) - (R/ρ) b bᵀ) / D` |
//!
//! where `n = ∇φ` is the unit outward normal, `u` the radial unit vector of `p` about the
//! circle's axis, `ρ` its radial distance and `b = t × u` the circle's tangent.

use nalgebra::{Matrix3, Point3, Vector3};

/// A closest feature in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Feature {
    /// A plane `{p : n·p = offset}` with unit outward normal `n`.
    Plane {
        /// Unit outward normal.
        normal: Vector3<f64>,
        /// Plane offset.
        offset: f64,
    },
    /// An infinite line through `point` with unit direction `dir`, inflated by `radius`.
    Line {
        /// A point on the line.
        point: Point3<f64>,
        /// Unit direction.
        dir: Vector3<f64>,
        /// Inflation radius (0 for a polyhedron edge).
        radius: f64,
    },
    /// A point inflated by `radius` (ball, capsule end, polyhedron vertex).
    Point {
        /// The centre.
        center: Point3<f64>,
        /// Inflation radius.
        radius: f64,
    },
    /// A circle (the rim of a cylinder cap) with centre, unit axis and radius.
    Circle {
        /// Centre of the circle.
        center: Point3<f64>,
        /// Unit normal of the circle's plane.
        axis: Vector3<f64>,
        /// Radius of the circle.
        radius: f64,
    },
}

/// Distance, unit gradient and Hessian of the distance to a feature at a point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PointDistance {
    /// Signed distance (negative inside the obstacle).
    pub(crate) phi: f64,
    /// Unit gradient of the distance (outward normal).
    pub(crate) normal: Vector3<f64>,
    /// Hessian of the distance.
    pub(crate) hessian: Matrix3<f64>,
}

/// Unit vector orthogonal to `t` (used where a direction is undefined, e.g. on an axis).
fn any_orthogonal(t: &Vector3<f64>) -> Vector3<f64> {
    let a = if t.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    (a - t * t.dot(&a)).normalize()
}

impl Feature {
    /// Distance to the feature, its gradient, and (if `with_hessian`) its Hessian.
    ///
    /// Degenerate positions (a point exactly on a line or at a point feature, which can
    /// only happen deep inside an obstacle) get an arbitrary unit normal and a zero Hessian
    /// instead of NaN.
    pub(crate) fn eval(&self, p: &Point3<f64>, with_hessian: bool) -> PointDistance {
        match *self {
            Feature::Plane { normal, offset } => PointDistance {
                phi: normal.dot(&p.coords) - offset,
                normal,
                hessian: Matrix3::zeros(),
            },
            Feature::Line { point, dir, radius } => {
                let v = p - point;
                let u = v - dir * dir.dot(&v);
                let rho = u.norm();
                if rho <= f64::MIN_POSITIVE.sqrt() {
                    return PointDistance {
                        phi: -radius,
                        normal: any_orthogonal(&dir),
                        hessian: Matrix3::zeros(),
                    };
                }
                let n = u / rho;
                let hessian = if with_hessian {
                    (Matrix3::identity() - dir * dir.transpose() - n * n.transpose()) / rho
                } else {
                    Matrix3::zeros()
                };
                PointDistance {
                    phi: rho - radius,
                    normal: n,
                    hessian,
                }
            }
            Feature::Point { center, radius } => {
                let v = p - center;
                let rho = v.norm();
                if rho <= f64::MIN_POSITIVE.sqrt() {
                    return PointDistance {
                        phi: -radius,
                        normal: Vector3::z(),
                        hessian: Matrix3::zeros(),
                    };
                }
                let n = v / rho;
                let hessian = if with_hessian {
                    (Matrix3::identity() - n * n.transpose()) / rho
                } else {
                    Matrix3::zeros()
                };
                PointDistance {
                    phi: rho - radius,
                    normal: n,
                    hessian,
                }
            }
            Feature::Circle {
                center,
                axis,
                radius,
            } => {
                let v = p - center;
                let w = v - axis * axis.dot(&v);
                let rho = w.norm();
                let u = if rho > f64::MIN_POSITIVE.sqrt() {
                    w / rho
                } else {
                    any_orthogonal(&axis)
                };
                let d = v - u * radius;
                let dist = d.norm();
                if dist <= f64::MIN_POSITIVE.sqrt() || rho <= f64::MIN_POSITIVE.sqrt() {
                    return PointDistance {
                        phi: dist,
                        normal: u,
                        hessian: Matrix3::zeros(),
                    };
                }
                let n = d / dist;
                let hessian = if with_hessian {
                    let b = axis.cross(&u);
                    (Matrix3::identity() - n * n.transpose() - b * b.transpose() * (radius / rho))
                        / dist
                } else {
                    Matrix3::zeros()
                };
                PointDistance {
                    phi: dist,
                    normal: n,
                    hessian,
                }
            }
        }
    }
}
