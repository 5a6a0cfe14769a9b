//! Helpers shared by the integration tests.
#![allow(dead_code, unreachable_pub)]

use dlo_rod::{RodParams, Shear};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// A slender rod with `EI = 1`, `EA = 4 / r² = 4e4` (nearly inextensible), `GJ = 2 / (2(1+nu))`...
pub fn unit_rod(length: f64, n: usize) -> RodParams {
    let r: f64 = 0.01;
    let e = 4.0 / (std::f64::consts::PI * r.powi(4));
    RodParams::new(length, n, r, e).with_shear_modulus(e / 3.0)
}

pub fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

pub fn pose_rpy(x: f64, y: f64, z: f64, roll: f64, pitch: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

pub fn shear_of(p: &RodParams) -> f64 {
    match p.shear {
        Shear::Modulus(g) => g,
        Shear::PoissonRatio(nu) => p.youngs_modulus / (2.0 * (1.0 + nu)),
    }
}
