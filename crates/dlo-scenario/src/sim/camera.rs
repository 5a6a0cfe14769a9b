//! The simulated depth camera: a pinhole camera that sees the cable's tube, hidden
//! where a peg, a gripper or the table is nearer, and returns the segmented cloud of
//! the cable's visible surface (plus stray points, depth noise and dropout), as an
//! RGB-D camera and a segmentation would.
//!
//! The cable is rasterised segment by segment: each segment's capsule (radius `r`
//! about the nodes' chord) is projected, and only the pixels of its image box are
//! cast against it (an exact ray–capsule intersection), keeping the nearest per
//! pixel. Each cable pixel's ray is then tested against the occluders: half-spaces
//! exactly, every other obstacle by sphere tracing its exact distance within its
//! bounding box, and each gripper as a ball. A frame costs in proportion to the
//! cable's pixels, not to the image.

use nalgebra::{Point3, Rotation3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use dlo_rod::contact::{Obstacle, ObstacleShape};

use crate::spec::CameraSpec;

/// Sphere tracing stops this close to a surface (scene units)...
const TRACE_HIT: f64 = 1e-6;
/// ...or after this many steps (a ray grazing a surface).
const TRACE_STEPS: usize = 64;

/// A gripper, as the camera sees it: a ball of this many cable radii about its clamp
/// point (a robot's fingers about the cable).
pub(crate) const GRIPPER_RADII: f64 = 4.0;

/// What the camera sees besides the cable.
pub(crate) struct CameraScene<'a> {
    /// The rod's nodes.
    pub nodes: &'a [[f64; 3]],
    /// The cable's radius.
    pub radius: f64,
    /// The obstacles, the table among them.
    pub obstacles: &'a [Obstacle],
    /// Each gripper's clamp position, seen as a ball of `gripper_radius`.
    pub grippers: &'a [[f64; 3]],
    /// The grippers' radius.
    pub gripper_radius: f64,
}

/// One frame: the segmented cloud and what went into it.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Cloud {
    /// The points, cable surface and stray, in no particular order.
    pub points: Vec<[f64; 3]>,
    /// Pixels that saw the cable (before dropout).
    pub cable_pixels: usize,
    /// Cable pixels hidden by an occluder.
    pub occluded_pixels: usize,
    /// Stray points among `points`.
    pub stray: usize,
}

/// A pinhole depth camera: pose, intrinsics and sensor errors ([`CameraSpec`]).
/// Its depth buffer is made at the first frame and not cloned (a simulator's copy
/// for a search costs no image).
#[derive(Debug)]
pub(crate) struct DepthCamera {
    eye: Point3<f64>,
    /// World from camera (camera axes: x right, y down, z forward).
    rotation: Rotation3<f64>,
    spec: CameraSpec,
    /// Nearest depth per pixel of the frame being drawn, `INFINITY` where none.
    depth: Vec<f64>,
    /// Pixels of `depth` written this frame (cleared after it).
    touched: Vec<usize>,
}

impl Clone for DepthCamera {
    fn clone(&self) -> Self {
        Self {
            eye: self.eye,
            rotation: self.rotation,
            spec: self.spec.clone(),
            depth: Vec::new(),
            touched: Vec::new(),
        }
    }
}

impl DepthCamera {
    /// A camera at `spec.eye` looking at `spec.target`, the image's y axis as close
    /// to world -y as the view allows (world +x to the image's right for a top view).
    pub(crate) fn new(spec: &CameraSpec) -> Self {
        let eye = Point3::from(spec.eye);
        let forward = (Point3::from(spec.target) - eye).normalize();
        let up_hint = if forward.cross(&Vector3::y()).norm() > 1e-6 {
            -Vector3::y()
        } else {
            Vector3::x()
        };
        let right = up_hint.cross(&forward).normalize();
        let down = forward.cross(&right);
        let rotation = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
            right, down, forward,
        ]));
        Self {
            eye,
            rotation,
            spec: spec.clone(),
            depth: Vec::new(),
            touched: Vec::new(),
        }
    }

    /// The world direction (unit) of pixel `(u, v)`'s ray through its centre.
    fn ray(&self, u: usize, v: usize) -> Vector3<f64> {
        let s = &self.spec;
        let d = Vector3::new(
            (u as f64 + 0.5 - s.width as f64 / 2.0) / s.fx,
            (v as f64 + 0.5 - s.height as f64 / 2.0) / s.fy,
            1.0,
        );
        (self.rotation * d).normalize()
    }

    /// The pixel `(u, v)` (continuous) and depth of a world point; `None` behind the
    /// camera.
    fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.rotation.inverse() * (p - self.eye);
        if c.z <= 0.0 {
            return None;
        }
        let s = &self.spec;
        Some((
            s.fx * c.x / c.z + s.width as f64 / 2.0,
            s.fy * c.y / c.z + s.height as f64 / 2.0,
            c.z,
        ))
    }

    /// One frame of `scene`: the cable's visible surface as a cloud, with the
    /// spec's noise, dropout and stray points drawn from `rng`.
    pub(crate) fn capture(&mut self, scene: &CameraScene<'_>, rng: &mut ChaCha8Rng) -> Cloud {
        let pixels = self.spec.width as usize * self.spec.height as usize;
        if self.depth.len() != pixels {
            self.depth = vec![f64::INFINITY; pixels];
        }
        for k in 0..scene.nodes.len().saturating_sub(1) {
            self.draw_segment(scene, k);
        }
        self.touched.sort_unstable();
        let mut cloud = Cloud::default();
        let touched = std::mem::take(&mut self.touched);
        for &i in &touched {
            let t = std::mem::replace(&mut self.depth[i], f64::INFINITY);
            let dir = self.ray(i % self.spec.width as usize, i / self.spec.width as usize);
            cloud.cable_pixels += 1;
            if occluded(scene, &self.eye, &dir, t) {
                cloud.occluded_pixels += 1;
                continue;
            }
            if rng.random::<f64>() < self.spec.dropout {
                continue;
            }
            cloud.points.push(self.noisy(t, &dir, rng));
        }
        self.touched = touched;
        self.touched.clear();
        self.add_stray(scene, &mut cloud, rng);
        cloud
    }

    /// The point at depth `t` along `dir`, moved along the ray by the depth noise.
    fn noisy(&self, t: f64, dir: &Vector3<f64>, rng: &mut ChaCha8Rng) -> [f64; 3] {
        let [base, quadratic] = self.spec.depth_noise;
        let sigma = base + quadratic * t * t;
        let z: f64 = StandardNormal.sample(rng);
        let p = self.eye + dir * (t + sigma * z);
        [p.x, p.y, p.z]
    }

    /// Rasterises segment `k`'s capsule into the depth buffer.
    fn draw_segment(&mut self, scene: &CameraScene<'_>, k: usize) {
        let a = Point3::from(scene.nodes[k]);
        let b = Point3::from(scene.nodes[k + 1]);
        let Some((u0, u1, v0, v1)) = self.image_box(&a, &b, scene.radius) else {
            return;
        };
        let width = self.spec.width as usize;
        for v in v0..=v1 {
            for u in u0..=u1 {
                let dir = self.ray(u, v);
                let Some(t) = ray_capsule(&self.eye, &dir, &a, &b, scene.radius) else {
                    continue;
                };
                let i = v * width + u;
                if t < self.depth[i] {
                    if self.depth[i].is_infinite() {
                        self.touched.push(i);
                    }
                    self.depth[i] = t;
                }
            }
        }
    }

    /// The pixel box (inclusive) that the capsule from `a` to `b` of radius `r` may
    /// cover, clipped to the image; `None` if it is off the image or behind.
    fn image_box(
        &self,
        a: &Point3<f64>,
        b: &Point3<f64>,
        r: f64,
    ) -> Option<(usize, usize, usize, usize)> {
        let (pa, pb) = (self.project(a)?, self.project(b)?);
        let near = (pa.2.min(pb.2) - r).max(1e-9);
        let pad = r * self.spec.fx.max(self.spec.fy) / near + 1.0;
        let lo_u = pa.0.min(pb.0) - pad;
        let hi_u = pa.0.max(pb.0) + pad;
        let lo_v = pa.1.min(pb.1) - pad;
        let hi_v = pa.1.max(pb.1) + pad;
        let (w, h) = (self.spec.width as f64, self.spec.height as f64);
        if hi_u < 0.0 || hi_v < 0.0 || lo_u >= w || lo_v >= h {
            return None;
        }
        let clip = |x: f64, n: f64| x.clamp(0.0, n - 1.0) as usize;
        Some((clip(lo_u, w), clip(hi_u, w), clip(lo_v, h), clip(hi_v, h)))
    }

    /// Adds `stray_fraction` of the cloud's size in stray points: random pixels
    /// around the cable's image, at the depth of whatever else is there (the table,
    /// a peg), as a segmentation that leaks would give.
    fn add_stray(&self, scene: &CameraScene<'_>, cloud: &mut Cloud, rng: &mut ChaCha8Rng) {
        let wanted = (self.spec.stray_fraction * cloud.points.len() as f64).round() as usize;
        if wanted == 0 {
            return;
        }
        let Some((u0, u1, v0, v1)) = self.cloud_box(cloud) else {
            return;
        };
        // At most a few tries per point: a ray that hits nothing gives none.
        for _ in 0..4 * wanted {
            if cloud.stray == wanted {
                break;
            }
            let (u, v) = (rng.random_range(u0..=u1), rng.random_range(v0..=v1));
            let dir = self.ray(u, v);
            if let Some(t) = first_hit(scene, &self.eye, &dir, f64::INFINITY) {
                cloud.points.push(self.noisy(t, &dir, rng));
                cloud.stray += 1;
            }
        }
    }

    /// The pixel box of the cloud's points, 20 pixels wider on every side.
    fn cloud_box(&self, cloud: &Cloud) -> Option<(usize, usize, usize, usize)> {
        let mut b = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in &cloud.points {
            let (u, v, _) = self.project(&Point3::from(*p))?;
            b = [b[0].min(u), b[1].max(u), b[2].min(v), b[3].max(v)];
        }
        if !b[0].is_finite() {
            return None;
        }
        let (w, h) = (self.spec.width as f64, self.spec.height as f64);
        let clip = |x: f64, n: f64| x.clamp(0.0, n - 1.0) as usize;
        Some((
            clip(b[0] - 20.0, w),
            clip(b[1] + 20.0, w),
            clip(b[2] - 20.0, h),
            clip(b[3] + 20.0, h),
        ))
    }
}

/// Whether something other than the cable is on the ray from `eye` along `dir`
/// before depth `t`.
fn occluded(scene: &CameraScene<'_>, eye: &Point3<f64>, dir: &Vector3<f64>, t: f64) -> bool {
    first_hit(scene, eye, dir, t).is_some()
}

/// The nearest depth below `t_max` at which the ray meets an obstacle or a gripper.
fn first_hit(
    scene: &CameraScene<'_>,
    eye: &Point3<f64>,
    dir: &Vector3<f64>,
    t_max: f64,
) -> Option<f64> {
    let mut best = t_max;
    for o in scene.obstacles {
        if let Some(t) = ray_obstacle(o, eye, dir, best) {
            best = best.min(t);
        }
    }
    for g in scene.grippers {
        if let Some(t) = ray_ball(eye, dir, &Point3::from(*g), scene.gripper_radius) {
            best = best.min(t);
        }
    }
    (best < t_max).then_some(best)
}

/// The depth at which the ray meets obstacle `o` before `t_max`: exact for a
/// half-space, sphere tracing of its exact distance within its bounding box
/// otherwise.
fn ray_obstacle(o: &Obstacle, eye: &Point3<f64>, dir: &Vector3<f64>, t_max: f64) -> Option<f64> {
    if let ObstacleShape::HalfSpace { normal, offset } = o.shape() {
        let n = o.pose().rotation * normal.normalize();
        let origin = o.pose().translation.vector;
        // n·(p - origin) = offset on the plane.
        let height = n.dot(&(eye.coords - origin)) - offset;
        let rate = n.dot(dir);
        let t = -height / rate;
        return (height > 0.0 && rate < 0.0 && t < t_max).then_some(t);
    }
    let (lo, hi) = o.aabb()?;
    let (enter, exit) = ray_box(eye, dir, &lo, &hi)?;
    let mut t = enter.max(0.0);
    let end = exit.min(t_max);
    for _ in 0..TRACE_STEPS {
        if t > end {
            return None;
        }
        let d = o.signed_distance(&(eye + dir * t));
        if d < TRACE_HIT {
            return Some(t);
        }
        t += d;
    }
    None
}

/// The ray's entry and exit depths of the box `[lo, hi]` (slab test).
fn ray_box(
    eye: &Point3<f64>,
    dir: &Vector3<f64>,
    lo: &Point3<f64>,
    hi: &Point3<f64>,
) -> Option<(f64, f64)> {
    let (mut enter, mut exit) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..3 {
        if dir[i].abs() < 1e-15 {
            if eye[i] < lo[i] || eye[i] > hi[i] {
                return None;
            }
            continue;
        }
        let (a, b) = ((lo[i] - eye[i]) / dir[i], (hi[i] - eye[i]) / dir[i]);
        enter = enter.max(a.min(b));
        exit = exit.min(a.max(b));
    }
    (enter <= exit && exit >= 0.0).then_some((enter, exit))
}

/// The depth at which the unit ray meets the ball of centre `c` and radius `r`.
fn ray_ball(eye: &Point3<f64>, dir: &Vector3<f64>, c: &Point3<f64>, r: f64) -> Option<f64> {
    let oc = eye - c;
    let b = oc.dot(dir);
    let h = b * b - (oc.norm_squared() - r * r);
    if h < 0.0 {
        return None;
    }
    let t = -b - h.sqrt();
    (t >= 0.0).then_some(t)
}

/// The depth at which the unit ray meets the capsule of radius `r` about the
/// segment from `a` to `b` (its side or either cap), from outside.
fn ray_capsule(
    eye: &Point3<f64>,
    dir: &Vector3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    r: f64,
) -> Option<f64> {
    let ba = b - a;
    let oa = eye - a;
    let (baba, bard, baoa) = (ba.norm_squared(), ba.dot(dir), ba.dot(&oa));
    let k2 = baba - bard * bard;
    if k2 > 1e-12 * baba {
        let k1 = baba * dir.dot(&oa) - baoa * bard;
        let k0 = baba * oa.norm_squared() - baoa * baoa - r * r * baba;
        let h = k1 * k1 - k2 * k0;
        if h < 0.0 {
            return None;
        }
        let t = (-k1 - h.sqrt()) / k2;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba && t >= 0.0 {
            return Some(t);
        }
    }
    // The caps: the ball at whichever end is nearer along the ray.
    [a, b]
        .into_iter()
        .filter_map(|c| ray_ball(eye, dir, c, r))
        .min_by(f64::total_cmp)
}

#[cfg(test)]
mod tests;
