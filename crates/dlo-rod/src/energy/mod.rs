//! Discrete elastic rod energies with exact gradients and Hessians.
//!
//! Everything here is evaluated as a function `E(q; q0)` of the DOFs `q` with the reference
//! frames time-parallel transported from a base state `q0` (the current accepted iterate).
//! Gradients and Hessians are exact derivatives of that function at `q = q0`, including the
//! second-order terms of the parallel transport and of the reference twist (the holonomy terms
//! that the textbook DER Hessian omits; see the crate docs).
//!
//! This module has the rod's state, model and frames, the parallel transport and the energy
//! at a trial; `lane.rs` the number type of one stencil or two at once (SIMD), `stencil.rs`
//! the bend-twist stencil's derivatives, `assemble.rs` the gradient and Hessian of the whole
//! rod (stretching, the stencils scattered into the band, gravity). `reference.rs` keeps
//! the general path of the stencil derivatives as the tests' oracle, `tests.rs` checks every
//! term against finite differences.

use nalgebra::{Matrix3, Point3, Vector3};

mod assemble;
mod lane;
#[cfg(test)]
mod reference;
mod stencil;
#[cfg(test)]
mod tests;

pub(crate) use assemble::{add_stretch_projection, assemble};
#[cfg(test)]
pub(crate) use assemble::{scatter_gradient, scatter_hessian};
pub(crate) use lane::{F2, Lane};
pub(crate) use stencil::{Lower8, Stencil};

pub(crate) type V3 = Vector3<f64>;
pub(crate) type M3 = Matrix3<f64>;

/// Sign of the holonomy (solid angle) in the reference twist; fixed by the FD tests.
pub(crate) const HOLONOMY_SIGN: f64 = 1.0;

/// The configuration of a rod: nodes, twist angles and the reference frames they are measured in.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct State {
    /// Node positions (N).
    pub x: Vec<Point3<f64>>,
    /// Material twist angle of each edge relative to its reference frame (N - 1).
    pub theta: Vec<f64>,
    /// Reference director `d1` of each edge (unit, orthogonal to the edge) (N - 1).
    pub d1: Vec<V3>,
    /// Reference twist at each node (N; entries 0 and N - 1 unused and zero).
    pub twist: Vec<f64>,
}

impl State {
    /// Copies `other` into `self` without allocating (same sizes).
    pub(crate) fn copy_from(&mut self, other: &State) {
        self.x.copy_from_slice(&other.x);
        self.theta.copy_from_slice(&other.theta);
        self.d1.copy_from_slice(&other.d1);
        self.twist.copy_from_slice(&other.twist);
    }
}

/// Discretised material constants.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Model {
    /// Rest length of each edge.
    pub rest_len: Vec<f64>,
    /// Voronoi rest length of each node (interior nodes; ends unused).
    pub vor_len: Vec<f64>,
    /// Lumped mass of each node.
    pub mass: Vec<f64>,
    /// Natural integrated material curvature `(κ̄1, κ̄2)` at each node.
    pub kappa_bar: Vec<[f64; 2]>,
    /// Natural twist at each node.
    pub twist_bar: Vec<f64>,
    /// `EA`.
    pub ea: f64,
    /// `[EI1, EI2]`.
    pub ei: [f64; 2],
    /// `GJ`.
    pub gj: f64,
    /// Gravity vector.
    pub gravity: V3,
}

/// Which built-in energy terms to include.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Parts {
    pub stretch: bool,
    pub bend: bool,
    pub twist: bool,
    pub gravity: bool,
}

impl Parts {
    pub(crate) const ALL: Parts = Parts {
        stretch: true,
        bend: true,
        twist: true,
        gravity: true,
    };
}

/// Frame of one edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Frame {
    pub t: V3,
    pub len: f64,
    pub d1: V3,
    pub d2: V3,
    pub m1: V3,
    pub m2: V3,
    /// The twist angle `θ` of the material directors and its `(sin θ, cos θ)`.
    pub theta: f64,
    pub sin_cos: (f64, f64),
}

impl Default for Frame {
    /// Zeros, with the `(sin, cos)` of the zero angle.
    fn default() -> Self {
        Frame {
            t: V3::zeros(),
            len: 0.0,
            d1: V3::zeros(),
            d2: V3::zeros(),
            m1: V3::zeros(),
            m2: V3::zeros(),
            theta: 0.0,
            sin_cos: (0.0, 1.0),
        }
    }
}

impl Frame {
    /// The frame of edge vector `e` with reference director `d1` and twist angle `theta`.
    pub(crate) fn new(e: &V3, d1: &V3, theta: f64) -> Frame {
        let len = e.norm();
        Frame::with_tangent(e / len, len, d1, theta)
    }

    /// [`Frame::new`] from the edge's unit tangent `t = e / |e|` and length `len = |e|`
    /// already at hand.
    #[inline]
    pub(crate) fn with_tangent(t: V3, len: f64, d1: &V3, theta: f64) -> Frame {
        Frame::with_sin_cos(t, len, d1, theta, theta.sin_cos())
    }

    /// [`Frame::with_tangent`] with `theta.sin_cos()` already at hand.
    #[inline]
    fn with_sin_cos(t: V3, len: f64, d1: &V3, theta: f64, sin_cos: (f64, f64)) -> Frame {
        let d2 = t.cross(d1);
        let (s, c) = sin_cos;
        Frame {
            t,
            len,
            d1: *d1,
            d2,
            m1: d1 * c + d2 * s,
            m2: d2 * c - d1 * s,
            theta,
            sin_cos,
        }
    }
}

/// Skew-symmetric cross-product matrix `[v]×` (in any [`Lane`] type).
#[inline]
pub(crate) fn skew<T: Lane>(v: &Vector3<T>) -> Matrix3<T> {
    let zero = T::zero();
    Matrix3::new(zero, -v.z, v.y, v.z, zero, -v.x, -v.y, v.x, zero)
}

/// Minimal rotation taking unit `a` to unit `b`, applied to `v` (requires `a · b > -1`).
#[inline]
pub(crate) fn transport(a: &V3, b: &V3, v: &V3) -> V3 {
    let k = a.cross(b);
    let c = a.dot(b);
    v * c + k.cross(v) + k * (k.dot(v) / (1.0 + c))
}

/// Wraps an angle to `[-π, π]` (`a - 2π round(a / 2π)`). Angles already inside, the usual
/// case, are returned as they are, without the call to `round`: the same result.
#[inline]
pub(crate) fn wrap_pi(a: f64) -> f64 {
    if a.abs() < std::f64::consts::PI {
        return a;
    }
    let two_pi = std::f64::consts::TAU;
    a - two_pi * (a / two_pi).round()
}

/// Signed angle from `u` to `v` about the unit axis `n` (both orthogonal to `n`).
#[inline]
pub(crate) fn signed_angle(u: &V3, v: &V3, n: &V3) -> f64 {
    u.cross(v).dot(n).atan2(u.dot(v))
}

/// A unit vector orthogonal to unit `t`: `ẑ × t` normalised (horizontal, to the left of `t`),
/// or `x̂`-based if `t` is nearly vertical.
pub(crate) fn default_director(t: &V3) -> V3 {
    let z = V3::z();
    let c = z.cross(t);
    if c.norm() > 1e-6 {
        c.normalize()
    } else {
        let y = t.cross(&V3::x());
        y.normalize()
    }
}

/// Frames of every edge of `state` (its own reference directors, no transport).
pub(crate) fn base_frames(state: &State, out: &mut [Frame]) {
    base_frames_hinted(state, out, &[]);
}

/// [`base_frames`], taking `(sin θ, cos θ)` from the frame `out` holds, or from `hint`
/// (e.g. the frames of the trial that became `state`), where it has the same angle
/// (bitwise): the same frames, without the `sin_cos`.
pub(crate) fn base_frames_hinted(state: &State, out: &mut [Frame], hint: &[Frame]) {
    for j in 0..state.theta.len() {
        let e = state.x[j + 1] - state.x[j];
        let theta = state.theta[j];
        let same = |f: &Frame| f.theta.to_bits() == theta.to_bits();
        let sin_cos = if same(&out[j]) {
            out[j].sin_cos
        } else {
            match hint.get(j) {
                Some(h) if same(h) => h.sin_cos,
                _ => theta.sin_cos(),
            }
        };
        let len = e.norm();
        out[j] = Frame::with_sin_cos(e / len, len, &state.d1[j], theta, sin_cos);
    }
}

/// Raw reference twist at node `i` (between edges `i-1` and `i`) from two frames.
#[inline]
pub(crate) fn raw_twist(fa: &Frame, fb: &Frame) -> f64 {
    let u = transport(&fa.t, &fb.t, &fa.d1);
    signed_angle(&u, &fb.d1, &fb.t)
}

/// Integrated curvature binormal `κb = 2 ta × tb / (1 + ta · tb)`.
#[inline]
fn curvature_binormal(fa: &Frame, fb: &Frame) -> V3 {
    fa.t.cross(&fb.t) * (2.0 / (1.0 + fa.t.dot(&fb.t)))
}

/// Energy `E(x, θ; base)` with frames time-parallel transported from `base_frames`.
///
/// Writes the transported frames into `out_frames` and the continuous reference twist into
/// `out_twist`. Gravity is measured relative to the base positions (`-Σ m g·(x - x0)`) to avoid
/// cancellation. Returns `None` if the configuration is degenerate (a vanishing edge, a fold-back
/// between neighbouring edges, or an edge rotated by nearly π from its base direction).
pub(crate) fn energy_trial(
    model: &Model,
    parts: Parts,
    base: &State,
    base_frames: &[Frame],
    x: &[Point3<f64>],
    theta: &[f64],
    out_frames: &mut [Frame],
    out_twist: &mut [f64],
) -> Option<f64> {
    let ne = theta.len();
    let mut e_total = 0.0;
    for j in 0..ne {
        let e = x[j + 1] - x[j];
        let len = e.norm();
        if !(len > 1e-9 * model.rest_len[j]) || !len.is_finite() {
            return None;
        }
        let t = e / len;
        let t0 = &base_frames[j].t;
        if t.dot(t0) < -1.0 + 1e-8 {
            return None;
        }
        let d1 = transport(t0, &t, &base.d1[j]);
        out_frames[j] = Frame::with_tangent(t, len, &d1, theta[j]);
        if parts.stretch {
            let l0 = model.rest_len[j];
            let s = len / l0 - 1.0;
            e_total += 0.5 * model.ea * l0 * s * s;
        }
    }
    out_twist[0] = 0.0;
    out_twist[ne] = 0.0;
    for i in 1..ne {
        let fa = &out_frames[i - 1];
        let fb = &out_frames[i];
        let c = fa.t.dot(&fb.t);
        if c < -1.0 + 1e-8 {
            return None;
        }
        let lbar = model.vor_len[i];
        let mu0 = base.twist[i];
        let mu = mu0 + wrap_pi(raw_twist(fa, fb) - mu0);
        out_twist[i] = mu;
        if parts.bend {
            let kb = curvature_binormal(fa, fb);
            let k1 = 0.5 * kb.dot(&(fa.m2 + fb.m2));
            let k2 = -0.5 * kb.dot(&(fa.m1 + fb.m1));
            let [kb1, kb2] = model.kappa_bar[i];
            e_total +=
                0.5 / lbar * (model.ei[0] * (k1 - kb1).powi(2) + model.ei[1] * (k2 - kb2).powi(2));
        }
        if parts.twist {
            let m = theta[i] - theta[i - 1] + mu - model.twist_bar[i];
            e_total += 0.5 * model.gj / lbar * m * m;
        }
    }
    if parts.gravity {
        for (i, (p, p0)) in x.iter().zip(base.x.iter()).enumerate() {
            e_total -= model.mass[i] * model.gravity.dot(&(p - p0));
        }
    }
    if e_total.is_finite() {
        Some(e_total)
    } else {
        None
    }
}

/// Absolute gravitational energy `-Σ m g·x`.
pub(crate) fn gravity_energy_abs(model: &Model, x: &[Point3<f64>]) -> f64 {
    x.iter()
        .zip(model.mass.iter())
        .map(|(p, m)| -m * model.gravity.dot(&p.coords))
        .sum()
}
