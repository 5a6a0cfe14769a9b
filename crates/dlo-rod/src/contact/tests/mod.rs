//! Tests of the contact model, by concern (one file each): derivatives against finite
//! differences, shapes and construction, step bounds and the predictor correction, report
//! and gripper checks, the exactness of the cache and the broad phase, and Newton on the
//! contact energy. This file has the helpers they share.

use nalgebra::{DMatrix, Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::convert::{point_to_parry, pose_from_parry};
use super::feature::Feature;
use super::segment::segment_distance;
use super::*;
use crate::term::{HessianSink, PositionTerm, SolverHooks, Term};

mod bitwise;
mod derivatives;
mod friction;
mod report;
mod shapes;
mod solve;
mod steps;

/// Dense Hessian for tests; checks the banded contract.
struct DenseSink {
    h: DMatrix<f64>,
}

impl DenseSink {
    fn new(n: usize) -> Self {
        Self {
            h: DMatrix::zeros(3 * n, 3 * n),
        }
    }
}

impl HessianSink for DenseSink {
    fn add_block(&mut self, i: usize, j: usize, block: &Matrix3<f64>) {
        assert!(i.abs_diff(j) <= 1, "block ({i}, {j}) is not banded");
        let mut v = self.h.view_mut((3 * i, 3 * j), (3, 3));
        v += block;
    }
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn random_pose(rng: &mut ChaCha8Rng) -> Isometry3<f64> {
    let axis = nalgebra::Unit::new_normalize(unit(rng));
    Isometry3::from_parts(
        Translation3::from(unit(rng) * rng.random_range(0.0..2.0)),
        UnitQuaternion::from_axis_angle(&axis, rng.random_range(-3.0..3.0)),
    )
}

const R: f64 = 0.3;
const GH: f64 = 0.2;

fn params() -> BarrierParams {
    BarrierParams::new(GH, 2.0).unwrap()
}

/// One obstacle of every kind (sizes about 1), at random poses.
fn obstacles(rng: &mut ChaCha8Rng) -> Vec<(&'static str, Obstacle)> {
    let mesh_points: Vec<Point3<f64>> = (0..12).map(|_| Point3::from(unit(rng) * 1.0)).collect();
    vec![
        (
            "half-space",
            Obstacle::new(
                "hs",
                random_pose(rng),
                ObstacleShape::HalfSpace {
                    normal: unit(rng) * 2.0,
                    offset: 0.3,
                },
                false,
            )
            .unwrap(),
        ),
        (
            "cylinder",
            Obstacle::new(
                "cyl",
                random_pose(rng),
                ObstacleShape::Cylinder {
                    radius: 0.6,
                    height: 1.5,
                },
                true,
            )
            .unwrap(),
        ),
        (
            "cuboid",
            Obstacle::new(
                "box",
                random_pose(rng),
                ObstacleShape::Cuboid {
                    half_extents: Vector3::new(0.5, 0.7, 0.9),
                },
                false,
            )
            .unwrap(),
        ),
        (
            "capsule",
            Obstacle::new(
                "cap",
                random_pose(rng),
                ObstacleShape::Capsule {
                    radius: 0.4,
                    length: 1.2,
                },
                false,
            )
            .unwrap(),
        ),
        (
            "ball",
            Obstacle::new(
                "ball",
                random_pose(rng),
                ObstacleShape::Ball { radius: 0.8 },
                false,
            )
            .unwrap(),
        ),
        (
            "convex mesh",
            Obstacle::new(
                "mesh",
                random_pose(rng),
                ObstacleShape::ConvexMesh {
                    points: mesh_points,
                },
                false,
            )
            .unwrap(),
        ),
    ]
}

/// The barrier of the Task C cable: radius 2.5, weight 23.36 per mm, edges of 2.
fn cable_barrier() -> BarrierParams {
    BarrierParams::for_cable(2.5, 23.36, 2.0).unwrap()
}

fn set_of(o: &Obstacle) -> ContactSet {
    ContactSet::new(R, params(), vec![o.clone()]).unwrap()
}

/// Kind of a feature, for coverage counting.
fn kind(f: &Feature) -> &'static str {
    match f {
        Feature::Plane { .. } => "plane",
        Feature::Line { radius, .. } if *radius == 0.0 => "edge",
        Feature::Line { .. } => "line",
        Feature::Point { radius, .. } if *radius == 0.0 => "vertex",
        Feature::Point { .. } => "point",
        Feature::Circle { .. } => "circle",
    }
}

/// Closest features (and interior flags) of every element: equal for all FD perturbations
/// means the distance is smooth around the sample.
fn signature(o: &Obstacle, x: &[Point3<f64>]) -> Vec<(Feature, bool, bool)> {
    if o.is_half_space() {
        return Vec::new();
    }
    x.windows(2)
        .map(|w| {
            let d = segment_distance(o, &w[0], &w[1], true);
            let p = w[0] + (w[1] - w[0]) * d.s;
            let e = w[1] - w[0];
            let k = e.dot(&(d.at.hessian * e));
            let smooth = !d.interior || k > 1e-6 * e.norm_squared();
            (o.closest_feature(&p), d.interior, smooth)
        })
        .collect()
}

/// Random 3-node cable whose first segment has a gap near `target`.
fn cable_near(o: &Obstacle, rng: &mut ChaCha8Rng, target: f64) -> Vec<Point3<f64>> {
    let center = o.pose().translation.vector;
    let p_far = Point3::from(center + unit(rng) * rng.random_range(0.5..3.0));
    let f = o.closest_feature(&p_far).eval(&p_far, false);
    let q = p_far - f.normal * f.phi;
    let n = f.normal;
    let mut t = unit(rng);
    t -= n * n.dot(&t);
    let t = (t.normalize()
        + n * rng.random_range(0.1..1.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 })
    .normalize();
    let len = rng.random_range(0.2..1.0);
    let m = q + n * (R + target);
    let mut a = m - t * (0.5 * len);
    let mut b = m + t * (0.5 * len);
    for _ in 0..8 {
        let d = if o.is_half_space() {
            let fa = o.closest_feature(&a).eval(&a, false);
            let fb = o.closest_feature(&b).eval(&b, false);
            if fa.phi < fb.phi { fa } else { fb }
        } else {
            segment_distance(o, &a, &b, false).at
        };
        let shift = d.normal * (R + target - d.phi);
        a += shift;
        b += shift;
    }
    let c = b + (unit(rng) + n).normalize() * len;
    vec![a, b, c]
}

fn energy_gradient_hessian(
    set: &ContactSet,
    x: &[Point3<f64>],
) -> (f64, Vec<Vector3<f64>>, DMatrix<f64>) {
    let mut g = vec![Vector3::zeros(); x.len()];
    let mut sink = DenseSink::new(x.len());
    let e = set.accumulate(x, &mut g, &mut sink);
    (e, g, sink.h)
}

fn perturbed(x: &[Point3<f64>], i: usize, h: f64) -> Vec<Point3<f64>> {
    let mut y = x.to_vec();
    y[i / 3][i % 3] += h;
    y
}
