//! The single boundary between nalgebra (our public API) and parry's glam-based types.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::glamx::{DQuat, DVec3};
use parry3d_f64::math::Pose;

/// nalgebra vector -> parry vector.
pub(crate) fn vec_to_parry(v: &Vector3<f64>) -> DVec3 {
    DVec3::new(v.x, v.y, v.z)
}

/// nalgebra point -> parry vector (parry 0.31 represents points as vectors).
pub(crate) fn point_to_parry(p: &Point3<f64>) -> DVec3 {
    DVec3::new(p.x, p.y, p.z)
}

/// parry vector -> nalgebra vector.
pub(crate) fn vec_from_parry(v: DVec3) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// parry vector -> nalgebra point.
pub(crate) fn point_from_parry(v: DVec3) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// nalgebra isometry -> parry pose.
pub(crate) fn pose_to_parry(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    let t = &iso.translation.vector;
    Pose::from_parts(
        DVec3::new(t.x, t.y, t.z),
        DQuat::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// parry pose -> nalgebra isometry.
#[cfg(test)]
pub(crate) fn pose_from_parry(pose: &Pose) -> Isometry3<f64> {
    use nalgebra::{Quaternion, Translation3, UnitQuaternion};
    let q = pose.rotation;
    let t = pose.translation;
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_normalize(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}
