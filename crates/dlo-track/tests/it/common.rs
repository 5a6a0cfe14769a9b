//! The seeded synthetic cable the tests share: a 0.5 m chain of 85 nodes that bends
//! and moves over the frames, and the cloud a top-down depth camera sees of its
//! 2.5 mm tube (the upper half only, depth noise, stray points, optional
//! occlusion of the middle fifth).

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Nodes of the true chain.
pub(crate) const N: usize = 85;
/// Length of the cable, metres.
pub(crate) const LENGTH: f64 = 0.5;
/// Tube radius, metres.
pub(crate) const RADIUS: f64 = 0.0025;

/// How the camera sees the cable.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Camera {
    /// Points on the cable per frame (before stray points).
    pub(crate) points: usize,
    /// Depth noise (standard deviation along the view), metres.
    pub(crate) depth_noise: f64,
    /// Stray points, as a share of the cable's points.
    pub(crate) stray: f64,
    /// Hide the middle fifth of the cable.
    pub(crate) occlude_middle: bool,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            points: 2000,
            depth_noise: 0.00075,
            stray: 0.05,
            occlude_middle: false,
        }
    }
}

/// The true chain at `frame` (0 to about 50): a sagging, bending arc moving
/// a few millimetres a frame. Edges are exactly `LENGTH / (N - 1)`.
pub(crate) fn truth(frame: usize) -> Vec<Point3<f64>> {
    let f = frame as f64;
    let edge = LENGTH / (N - 1) as f64;
    let bend = 0.6 * (0.06 * f).sin();
    let sag = 0.35 + 0.15 * (0.045 * f).cos();
    let origin = Vector3::new(-0.25 + 0.002 * f, 0.001 * f, 0.1 + 0.0005 * f);
    let mut p = origin;
    let mut out = vec![Point3::from(p)];
    for k in 0..N - 1 {
        let s = (k as f64 + 0.5) / (N - 1) as f64;
        let theta = bend * (std::f64::consts::PI * s).sin() - 0.5 * bend;
        let phi = -sag * (std::f64::consts::PI * s).cos();
        p += Vector3::new(theta.cos() * phi.cos(), theta.sin() * phi.cos(), phi.sin()) * edge;
        out.push(Point3::from(p));
    }
    out
}

/// The cloud of `nodes`' tube seen from above (+z), seeded by `seed`.
pub(crate) fn cloud(nodes: &[Point3<f64>], camera: &Camera, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, camera.depth_noise).unwrap();
    let view = Vector3::z();
    let mut out = Vec::with_capacity(camera.points * 2);
    while out.len() < camera.points {
        let e = rng.random_range(0..nodes.len() - 1);
        let s = (e as f64 + rng.random::<f64>()) / (nodes.len() - 1) as f64;
        if camera.occlude_middle && (0.4..0.6).contains(&s) {
            continue;
        }
        let t = (s * (nodes.len() - 1) as f64) - e as f64;
        let (a, b) = (nodes[e].coords, nodes[e + 1].coords);
        let tangent = (b - a).normalize();
        let normal = (view - tangent * tangent.dot(&view)).normalize();
        let lateral = tangent.cross(&normal);
        let u = RADIUS * (2.0 * rng.random::<f64>() - 1.0);
        let p = a
            + (b - a) * t
            + lateral * u
            + normal * (RADIUS * RADIUS - u * u).sqrt()
            + view * noise.sample(&mut rng);
        out.push([p.x, p.y, p.z]);
    }
    let (lo, hi) = bounds(nodes, 0.05);
    let stray = (camera.stray * camera.points as f64).round() as usize;
    for _ in 0..stray {
        let p: [f64; 3] = std::array::from_fn(|k| lo[k] + (hi[k] - lo[k]) * rng.random::<f64>());
        out.push(p);
    }
    // A camera's points come in image order, not along the cable.
    for i in (1..out.len()).rev() {
        out.swap(i, rng.random_range(0..=i));
    }
    out
}

/// The box around `nodes`, grown by `margin`.
fn bounds(nodes: &[Point3<f64>], margin: f64) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in nodes {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k] - margin);
            hi[k] = hi[k].max(p[k] + margin);
        }
    }
    (lo, hi)
}

/// Root mean square distance of `a`'s nodes `range` to `b`'s.
pub(crate) fn rms(a: &[Point3<f64>], b: &[Point3<f64>], range: std::ops::Range<usize>) -> f64 {
    let n = range.len() as f64;
    (range.map(|i| (a[i] - b[i]).norm_squared()).sum::<f64>() / n).sqrt()
}

/// The ends of `nodes` as held pairs.
pub(crate) fn ends(nodes: &[Point3<f64>]) -> [(usize, Point3<f64>); 2] {
    [(0, nodes[0]), (N - 1, nodes[N - 1])]
}

/// The nodes of the hidden middle fifth, with a margin of `m` nodes inside it.
pub(crate) fn hidden(m: usize) -> std::ops::Range<usize> {
    (2 * (N - 1) / 5 + m + 1)..(3 * (N - 1) / 5 - m)
}
