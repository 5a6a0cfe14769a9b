//! Fixtures shared by the integration tests: a unit rod, gripper poses and the distance
//! between two shapes of the cable.

use dlo_rod::{HeldEnds, RodParams};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// A slender rod with `EI = 1`, `EA = 4 / r² = 4e4` (nearly inextensible), `GJ = 2 / (2(1+nu))`...,
/// held at both ends: `length` is the free length between its clamp points.
pub(crate) fn unit_rod(length: f64, n: usize) -> RodParams {
    let r: f64 = 0.01;
    let e = 4.0 / (std::f64::consts::PI * r.powi(4));
    RodParams::new(length, n, r, e)
        .with_shear_modulus(e / 3.0)
        .with_held_ends(HeldEnds::BOTH)
}

/// A gripper pose: position and yaw about world z.
pub(crate) fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// A gripper pose: position and roll, pitch, yaw (nalgebra's Euler angles).
pub(crate) fn pose_rpy(x: f64, y: f64, z: f64, roll: f64, pitch: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// Largest distance between corresponding nodes.
pub(crate) fn max_node_distance(a: &[Point3<f64>], b: &[Point3<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max)
}
