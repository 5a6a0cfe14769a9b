//! Discrete elastic rod energies with exact gradients and Hessians.
//!
//! Everything here is evaluated as a function `E(q; q0)` of the DOFs `q` with the reference
//! frames time-parallel transported from a base state `q0` (the current accepted iterate).
//! Gradients and Hessians are exact derivatives of that function at `q = q0`, including the
//! second-order terms of the parallel transport and of the reference twist (the holonomy terms
//! that the textbook DER Hessian omits; see the crate docs).

use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use nalgebra::{Matrix3, Point3, Vector3};

use crate::band::BandMatrix;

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

// ---------------------------------------------------------------------------------------------
// Lanes: one stencil in `f64`, or two at once in `F2`.
// ---------------------------------------------------------------------------------------------

/// The number type of the stencil Hessian: `f64` for one stencil, [`F2`] for two at once.
///
/// The kernel is written once, generic over the lane type; every operation of `F2` is the
/// same IEEE operation of `f64` on each lane, so each lane of a two-stencil evaluation is
/// bit-identical to the one-stencil evaluation (Rust never contracts `a * b + c` into a fused
/// multiply-add, and nalgebra's `dot` and `cross` are the same generic code for both).
pub(crate) trait Lane:
    nalgebra::Scalar
    + Copy
    + Default
    + num_traits::Zero
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// The constant `v` in every lane.
    fn splat(v: f64) -> Self;

    /// Lane `k`.
    fn lane(self, k: usize) -> f64;
}

impl Lane for f64 {
    #[inline(always)]
    fn splat(v: f64) -> f64 {
        v
    }

    #[inline(always)]
    fn lane(self, k: usize) -> f64 {
        debug_assert_eq!(k, 0);
        self
    }
}

/// Two `f64` lanes, operated on elementwise (one lane per stencil): `wide`'s `f64x2`, which
/// is an SSE2 register on x86_64 (`addpd`, `mulpd`, ...), a NEON one on aarch64, and a plain
/// array elsewhere. LLVM does not pack a plain `[f64; 2]` well enough in a kernel this long.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct F2(wide::f64x2);

impl F2 {
    /// The lanes `[a, b]`.
    #[inline(always)]
    fn new(a: f64, b: f64) -> F2 {
        F2(wide::f64x2::new([a, b]))
    }
}

impl PartialEq for F2 {
    fn eq(&self, o: &F2) -> bool {
        self.0.as_array() == o.0.as_array()
    }
}

impl Lane for F2 {
    #[inline(always)]
    fn splat(v: f64) -> F2 {
        F2(wide::f64x2::splat(v))
    }

    #[inline(always)]
    fn lane(self, k: usize) -> f64 {
        self.0.as_array()[k]
    }
}

/// The elementwise binary operator `$op` (and its assigning form) on the lanes of `F2`.
macro_rules! f2_binary_op {
    ($Op:ident, $op:ident, $OpAssign:ident, $op_assign:ident, $sym:tt) => {
        impl $Op for F2 {
            type Output = F2;
            #[inline(always)]
            fn $op(self, o: F2) -> F2 {
                F2(self.0 $sym o.0)
            }
        }
        impl $OpAssign for F2 {
            #[inline(always)]
            fn $op_assign(&mut self, o: F2) {
                *self = *self $sym o;
            }
        }
    };
}

f2_binary_op!(Add, add, AddAssign, add_assign, +);
f2_binary_op!(Sub, sub, SubAssign, sub_assign, -);
f2_binary_op!(Mul, mul, MulAssign, mul_assign, *);
f2_binary_op!(Div, div, DivAssign, div_assign, /);

impl Neg for F2 {
    type Output = F2;
    /// The sign flipped (as `f64`'s `-`, not `0 - x`).
    #[inline(always)]
    fn neg(self) -> F2 {
        F2(-self.0)
    }
}

impl num_traits::Zero for F2 {
    #[inline(always)]
    fn zero() -> F2 {
        F2::splat(0.0)
    }
    fn is_zero(&self) -> bool {
        *self.0.as_array() == [0.0; 2]
    }
}

// ---------------------------------------------------------------------------------------------
// Local derivatives of a bend-twist stencil at the base point.
// ---------------------------------------------------------------------------------------------

/// The lower triangle (`r >= c`) of a symmetric 8x8 matrix in a stencil's local variables
/// `[a (3), b (3), θa, θb]`, row-major; the entries above the diagonal are unused zeros.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Lower8<T = f64>(pub [[T; 8]; 8]);

impl<T: Lane> Lower8<T> {
    /// Entry `(r, c)` of the symmetric matrix, from either triangle.
    #[inline]
    pub(crate) fn get(&self, r: usize, c: usize) -> T {
        if r >= c { self.0[r][c] } else { self.0[c][r] }
    }

    /// `self += s u uᵀ + t v vᵀ`.
    #[inline]
    fn add_outer2(&mut self, u: &[T; 8], s: T, v: &[T; 8], t: T) {
        for (r, row) in self.0.iter_mut().enumerate() {
            let (ur, vr) = (u[r] * s, v[r] * t);
            for ((h, &uc), &vc) in row[..=r].iter_mut().zip(u.iter()).zip(v.iter()) {
                *h += ur * uc + vr * vc;
            }
        }
    }

    /// `self += s u uᵀ`.
    #[inline]
    fn add_outer(&mut self, u: &[T; 8], s: T) {
        for (r, row) in self.0.iter_mut().enumerate() {
            let ur = u[r] * s;
            for (h, &uc) in row[..=r].iter_mut().zip(u.iter()) {
                *h += ur * uc;
            }
        }
    }

    /// `self += v` at `(r, c)` of the symmetric matrix: the lower entry, or twice the
    /// diagonal one (`v` is then both `(r, c)` and its mirror).
    #[inline]
    fn add_sym(&mut self, r: usize, c: usize, v: T) {
        if r > c {
            self.0[r][c] += v;
        } else if r < c {
            self.0[c][r] += v;
        } else {
            self.0[r][r] += T::splat(2.0) * v;
        }
    }
}

/// A local 8-vector `[a (3), b (3), θa, θb]` from its parts.
#[inline]
fn local8<T: Lane>(a: &Vector3<T>, b: &Vector3<T>, theta_a: T, theta_b: T) -> [T; 8] {
    [a.x, a.y, a.z, b.x, b.y, b.z, theta_a, theta_b]
}

/// `[x, y, z]` of a vector.
#[inline]
fn arr<T: Lane>(v: &Vector3<T>) -> [T; 3] {
    [v.x, v.y, v.z]
}

/// The Jacobian `J` (3x6, rows by component) of `κb(a, b) = 2 a×b / (|a||b| + a·b)` with
/// respect to the edge vectors, and the gradient (6) of `f = |a||b| + a·b`.
struct BinormalJacobian<T> {
    jac: [[T; 6]; 3],
}

impl<T: Lane> BinormalJacobian<T> {
    /// `Jᵀ v` (6).
    #[inline]
    fn t_mul(&self, v: &Vector3<T>) -> [T; 6] {
        let mut out = [T::zero(); 6];
        for (c, o) in out.iter_mut().enumerate() {
            *o = self.jac[0][c] * v.x + self.jac[1][c] * v.y + self.jac[2][c] * v.z;
        }
        out
    }
}

/// The parts of an edge's [`Frame`] that the stencil Hessian reads, in lanes.
#[derive(Clone, Copy)]
struct EdgeLanes<T: Lane> {
    t: Vector3<T>,
    len: T,
    m1: Vector3<T>,
    m2: Vector3<T>,
}

/// The inputs of the stencil Hessian, in lanes: the two edges, the twist angles `[θa, θb]`,
/// the reference twist `μ`, and the stencil's material constants.
#[derive(Clone, Copy)]
struct StencilLanes<T: Lane> {
    fa: EdgeLanes<T>,
    fb: EdgeLanes<T>,
    theta: [T; 2],
    mu: T,
    lbar: T,
    kappa_bar: [T; 2],
    twist_bar: T,
    ei: [T; 2],
    gj: T,
}

impl EdgeLanes<f64> {
    /// The edge of one frame.
    #[inline]
    fn of(fr: &Frame) -> Self {
        EdgeLanes {
            t: fr.t,
            len: fr.len,
            m1: fr.m1,
            m2: fr.m2,
        }
    }
}

impl EdgeLanes<F2> {
    /// Two edges side by side.
    #[inline]
    fn pair(a: &EdgeLanes<f64>, b: &EdgeLanes<f64>) -> Self {
        let v =
            |p: &V3, q: &V3| Vector3::new(F2::new(p.x, q.x), F2::new(p.y, q.y), F2::new(p.z, q.z));
        EdgeLanes {
            t: v(&a.t, &b.t),
            len: F2::new(a.len, b.len),
            m1: v(&a.m1, &b.m1),
            m2: v(&a.m2, &b.m2),
        }
    }
}

impl StencilLanes<F2> {
    /// Two stencils side by side.
    #[inline]
    fn pair(a: &StencilLanes<f64>, b: &StencilLanes<f64>) -> Self {
        let v2 = |p: [f64; 2], q: [f64; 2]| [F2::new(p[0], q[0]), F2::new(p[1], q[1])];
        StencilLanes {
            fa: EdgeLanes::pair(&a.fa, &b.fa),
            fb: EdgeLanes::pair(&a.fb, &b.fb),
            theta: v2(a.theta, b.theta),
            mu: F2::new(a.mu, b.mu),
            lbar: F2::new(a.lbar, b.lbar),
            kappa_bar: v2(a.kappa_bar, b.kappa_bar),
            twist_bar: F2::new(a.twist_bar, b.twist_bar),
            ei: v2(a.ei, b.ei),
            gj: F2::new(a.gj, b.gj),
        }
    }
}

/// Adds the second-order terms of a material director `m(e, θ)` of one edge, weighted by
/// `w` (the Hessian of `w · m` with the transported frame, `director_weighted_hess` in
/// `energy_reference`), and its cross terms with the binormal (`Jᵀ ∂m` and its mirror) to
/// `h`. The edge's position variables start at `p0`, its twist is variable `q`.
///
/// Both `m` and `w = κb` are orthogonal to the edge's tangent `t`, which drops three terms
/// of the general path: `(m × w) × t`, the `(e, θ)` block `((t × m) × w) × t`, and the
/// `(m · t) I` part of `∂m/∂e = ((m · t) I - t mᵀ) / |e|` all vanish.
#[inline(always)]
fn add_director_terms<T: Lane>(
    h: &mut Lower8<T>,
    fr: &EdgeLanes<T>,
    m: &Vector3<T>,
    w: &Vector3<T>,
    jac: &BinormalJacobian<T>,
    p0: usize,
    q: usize,
) {
    let [zero, half, one] = [0.0, 0.5, 1.0].map(T::splat);
    let t = &fr.t;
    let l = fr.len;
    let il2 = one / (l * l);
    let mt = arr(&m.cross(t));
    let wt = arr(&w.cross(t));
    let mw = m.dot(w);
    let ta = arr(t);
    for r in 0..3 {
        for c in 0..=r {
            let delta = if r == c { one } else { zero };
            h.0[p0 + r][p0 + c] += (mt[r] * wt[c] + wt[r] * mt[c]) * (half * il2)
                - (delta - ta[r] * ta[c]) * (mw * il2);
        }
    }
    h.0[q][q] -= mw;
    // Cross terms Jᵀ [∂m/∂e | ∂m/∂θ] with ∂m/∂e = -t mᵀ / |e| and ∂m/∂θ = t × m.
    let p = jac.t_mul(t);
    let ma = arr(&(m / l));
    for (r, &pr) in p.iter().enumerate() {
        for c in 0..3 {
            h.add_sym(r, p0 + c, -pr * ma[c]);
        }
    }
    let jt = jac.t_mul(&t.cross(m));
    for (r, &v) in jt.iter().enumerate() {
        h.0[q][r] += v;
    }
}

/// The body of [`Stencil::hessian`], for one stencil (`T = f64`) or two at once (`T = F2`):
/// returns the energy, writes the gradient and the Hessian's lower triangle into `g` and `h`
/// (in place: returning the Hessian would copy it). `twist` is false when `GJ = 0`.
#[inline(always)]
fn stencil_hessian<T: Lane>(
    s: &StencilLanes<T>,
    bend: bool,
    twist: bool,
    g: &mut [T; 8],
    h: &mut Lower8<T>,
) -> T {
    let [zero, half, one, two] = [0.0, 0.5, 1.0, 2.0].map(T::splat);
    let (fa, fb, lbar) = (&s.fa, &s.fb, s.lbar);
    let ([theta_a, theta_b], mu) = (s.theta, s.mu);
    let (ta, tb) = (&fa.t, &fb.t);
    let (la, lb) = (fa.len, fb.len);
    let (ia, ib) = (one / la, one / lb);
    let c = ta.dot(tb);
    let chi = one + c;
    let k = ta.cross(tb);
    let kb = k * (two / chi);
    let mut e = zero;
    *g = [zero; 8];
    *h = Lower8::default();
    if bend {
        let ts = ta + tb;
        let tt = ts / chi;
        let m1s = fa.m1 + fb.m1;
        let m2s = fa.m2 + fb.m2;
        let k1 = half * kb.dot(&m2s);
        let k2 = -half * kb.dot(&m1s);
        let kk = [s.ei[0] / lbar, s.ei[1] / lbar];
        let d1 = k1 - s.kappa_bar[0];
        let d2 = k2 - s.kappa_bar[1];
        let (c1, c2) = (kk[0] * d1, kk[1] * d2);
        e += half * (c1 * d1 + c2 * d2);
        let (m1t, m2t) = (m1s / chi, m2s / chi);
        let g1a = (tb.cross(&m2t) - tt * k1) * ia;
        let g1b = (-ta.cross(&m2t) - tt * k1) * ib;
        let g2a = (-tb.cross(&m1t) - tt * k2) * ia;
        let g2b = (ta.cross(&m1t) - tt * k2) * ib;
        let g1 = local8(&g1a, &g1b, -half * kb.dot(&fa.m1), -half * kb.dot(&fb.m1));
        let g2 = local8(&g2a, &g2b, -half * kb.dot(&fa.m2), -half * kb.dot(&fb.m2));
        for r in 0..8 {
            g[r] = c1 * g1[r] + c2 * g2[r];
        }
        h.add_outer2(&g1, kk[0], &g2, kk[1]);
        let ma = (fa.m2 * c1 - fa.m1 * c2) * half;
        let mb = (fb.m2 * c1 - fb.m1 * c2) * half;
        let w = ma + mb;
        // ∇²(κb · w) with κb = 2 n / f, n = a × b, f = |a||b| + a·b:
        // (2/f) ∇²(w·n) - (u ∇fᵀ + ∇f uᵀ) - (2 w·n / f²) ∇²f, u = (2/f²) ∇(w·n) - (2 w·n / f³) ∇f.
        let (a, b) = (ta * la, tb * lb);
        let f = la * lb * chi;
        let n = a.cross(&b);
        let sn = w.dot(&n);
        let gf = [
            lb * ts.x,
            lb * ts.y,
            lb * ts.z,
            la * ts.x,
            la * ts.y,
            la * ts.z,
        ];
        let (bw, wa) = (b.cross(&w), w.cross(&a));
        let gs = [bw.x, bw.y, bw.z, wa.x, wa.y, wa.z];
        let (f2, f3) = (two / (f * f), two * sn / (f * f * f));
        let u: [T; 6] = std::array::from_fn(|r| gs[r] * f2 - gf[r] * f3);
        let sf = sn * f2;
        let (taa, tba) = (arr(ta), arr(tb));
        let (rab, rba) = (lb * ia, la * ib);
        // ∇²f by blocks: (I - ta taᵀ) |b|/|a|, (I - tb tbᵀ) |a|/|b|, tb taᵀ + I below.
        for r in 0..3 {
            for cc in 0..=r {
                let delta = if r == cc { one } else { zero };
                let hf = (delta - taa[r] * taa[cc]) * rab;
                h.0[r][cc] -= u[r] * gf[cc] + gf[r] * u[cc] + sf * hf;
                let (i, j) = (3 + r, 3 + cc);
                let hf = (delta - tba[r] * tba[cc]) * rba;
                h.0[i][j] -= u[i] * gf[j] + gf[i] * u[j] + sf * hf;
            }
            for cc in 0..3 {
                let delta = if r == cc { one } else { zero };
                let i = 3 + r;
                let hf = tba[r] * taa[cc] + delta;
                h.0[i][cc] -= u[i] * gf[cc] + gf[i] * u[cc] + sf * hf;
            }
        }
        let sw = skew(&w) * (two / f);
        for r in 0..3 {
            for cc in 0..3 {
                h.0[3 + r][cc] += sw[(r, cc)];
            }
        }
        // J = (2/f) [-[b]× | [a]×] - (2/f²) n ∇fᵀ.
        let (sb, sa) = (skew(&b), skew(&a));
        let nn = arr(&n);
        let jac = BinormalJacobian {
            jac: std::array::from_fn(|r| {
                std::array::from_fn(|cc| {
                    let lin = if cc < 3 {
                        -sb[(r, cc)]
                    } else {
                        sa[(r, cc - 3)]
                    };
                    lin * (two / f) - nn[r] * gf[cc] * f2
                })
            }),
        };
        add_director_terms(h, fa, &ma, &kb, &jac, 0, 6);
        add_director_terms(h, fb, &mb, &kb, &jac, 3, 7);
    }
    if twist {
        let m = theta_b - theta_a + mu - s.twist_bar;
        let kt = s.gj / lbar;
        e += half * kt * m * m;
        // ∇μ = (κb / 2) (1/|a|, 1/|b|), and its Hessian with the holonomy terms.
        let gv = k / chi;
        let sg = T::splat(HOLONOMY_SIGN);
        let gm = local8(&(gv * (sg * ia)), &(gv * (sg * ib)), -one, one);
        for r in 0..8 {
            g[r] += kt * m * gm[r];
        }
        h.add_outer(&gm, kt);
        let cw = kt * m * sg;
        let d = two * chi;
        let q = two / (d * d);
        let (sa, sb) = (arr(&(tb - ta * c)), arr(&(ta - tb * c)));
        let (kv, gva, taa, tba) = (arr(&k), arr(&gv), arr(ta), arr(tb));
        let (ca, cb, cab) = (-cw * ia * ia, -cw * ib * ib, cw * ia * ib);
        let st = skew(ta);
        for r in 0..3 {
            for cc in 0..=r {
                h.0[r][cc] += ca
                    * ((kv[r] * sa[cc] + sa[r] * kv[cc]) * q + taa[r] * gva[cc] + gva[r] * taa[cc]);
                h.0[3 + r][3 + cc] += cb
                    * ((kv[r] * sb[cc] + sb[r] * kv[cc]) * q + tba[r] * gva[cc] + gva[r] * tba[cc]);
            }
            // (b, a) block: the transpose of ((ta]× - k tbᵀ) (2/d) - 2q k sbᵀ) / (|a||b|).
            for cc in 0..3 {
                h.0[3 + r][cc] += cab
                    * ((st[(cc, r)] - kv[cc] * tba[r]) * (two / d) - kv[cc] * sb[r] * (two * q));
            }
        }
    }
    e
}

/// The bend-twist stencil at interior node `i`: the frames and twist angles of its two edges
/// `a = x_i - x_{i-1}` and `b = x_{i+1} - x_i`, the reference twist `mu`, and which of the two
/// energies to include. Its derivatives are in the local variables `[a (3), b (3), θa, θb]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Stencil<'a> {
    pub model: &'a Model,
    pub i: usize,
    pub fa: &'a Frame,
    pub fb: &'a Frame,
    pub theta: [f64; 2],
    pub mu: f64,
    pub bend: bool,
    pub twist: bool,
}

impl Stencil<'_> {
    /// The inputs of the Hessian kernel.
    #[inline]
    fn lanes(&self) -> StencilLanes<f64> {
        let (model, i) = (self.model, self.i);
        StencilLanes {
            fa: EdgeLanes::of(self.fa),
            fb: EdgeLanes::of(self.fb),
            theta: self.theta,
            mu: self.mu,
            lbar: model.vor_len[i],
            kappa_bar: model.kappa_bar[i],
            twist_bar: model.twist_bar[i],
            ei: model.ei,
            gj: model.gj,
        }
    }

    /// Whether the twisting energy is included (and not zero by `GJ = 0`).
    #[inline]
    fn twisting(&self) -> bool {
        self.twist && self.model.gj != 0.0
    }

    /// Bending and/or twisting energy with its exact gradient and Hessian (the lower
    /// triangle).
    ///
    /// With `c_k = EI_k / l̄ (κ_k - κ̄_k)`, the bending Hessian is
    /// `Σ_k EI_k / l̄ ∇κ_k ∇κ_kᵀ + Σ_k c_k ∇²κ_k`; the gradients `∇κ_k` are the closed forms of
    /// [`Self::gradient`], and the second derivatives are linear in the weights, so both
    /// curvatures share one evaluation of each part with combined weights:
    /// - `∇²(κb · W)` with the directors held, `W = Σ_k c_k ∂κ_k/∂κb`;
    /// - the directors' own second derivatives, weighted by `κb` (edge `a` with
    ///   `M_a = (c1 m2,a - c2 m1,a) / 2`, edge `b` likewise);
    /// - the cross terms `Jᵀ ∂M` of the binormal's Jacobian `J` with the directors'.
    ///
    /// The reference twist's derivatives include the holonomy (solid angle) terms. Written with
    /// plain arrays and only the lower triangle; equal to the general path of
    /// `energy_reference` up to rounding (tested). [`Self::hessian_pair`] evaluates two
    /// stencils at once with the same operations.
    pub(crate) fn hessian(&self) -> (f64, [f64; 8], Lower8) {
        let (mut g, mut h) = ([0.0; 8], Lower8::default());
        let e = stencil_hessian(&self.lanes(), self.bend, self.twisting(), &mut g, &mut h);
        (e, g, h)
    }

    /// [`Self::hessian`] of `self` and `next` at once, one stencil per SIMD lane (lane 0 is
    /// `self`): returns the energies and writes the gradients and Hessians into `g` and `h`.
    /// Each lane is bit-identical to its stencil's [`Self::hessian`] (tested). Both stencils
    /// must include the same energies.
    pub(crate) fn hessian_pair(
        &self,
        next: &Stencil<'_>,
        g: &mut [F2; 8],
        h: &mut Lower8<F2>,
    ) -> F2 {
        debug_assert!(self.bend == next.bend && self.twisting() == next.twisting());
        let s = StencilLanes::pair(&self.lanes(), &next.lanes());
        stencil_hessian(&s, self.bend, self.twisting(), g, h)
    }

    /// The energy and gradient of [`Self::hessian`] alone, from the closed-form curvature
    /// gradients (Bergou et al. 2010, "Discrete viscous threads", with `χ = 1 + ta·tb`,
    /// `t̃ = (ta + tb) / χ`, `m̃_k = (m_k,a + m_k,b) / χ`):
    /// `∂κ1/∂a = (-κ1 t̃ + tb × m̃2) / |a|`, `∂κ1/∂b = (-κ1 t̃ - ta × m̃2) / |b|`,
    /// `∂κ2/∂a = (-κ2 t̃ - tb × m̃1) / |a|`, `∂κ2/∂b = (-κ2 t̃ + ta × m̃1) / |b|`,
    /// `∂κ1/∂θ = -κb·m1 / 2`, `∂κ2/∂θ = -κb·m2 / 2` (per edge), and the reference twist's
    /// `∂μ/∂a = κb / (2|a|)`, `∂μ/∂b = κb / (2|b|)`. Both curvatures share one evaluation with
    /// the combined weights; equal to the general path up to rounding (tested).
    #[inline]
    pub(crate) fn gradient(&self) -> (f64, [f64; 8]) {
        let mut g = [0.0; 8];
        let e = stencil_gradient(&self.lanes(), self.bend, self.twisting(), &mut g);
        (e, g)
    }

    /// [`Self::gradient`] of `self` and `next` at once, one stencil per SIMD lane (lane 0 is
    /// `self`), as [`Self::hessian_pair`]: bit-identical to each stencil's own (tested).
    pub(crate) fn gradient_pair(&self, next: &Stencil<'_>, g: &mut [F2; 8]) -> F2 {
        debug_assert!(self.bend == next.bend && self.twisting() == next.twisting());
        let s = StencilLanes::pair(&self.lanes(), &next.lanes());
        stencil_gradient(&s, self.bend, self.twisting(), g)
    }
}

/// The body of [`Stencil::gradient`], for one stencil (`T = f64`) or two at once
/// (`T = F2`): returns the energy and writes the gradient into `g`. `twist` is false when
/// `GJ = 0`.
#[inline(always)]
fn stencil_gradient<T: Lane>(s: &StencilLanes<T>, bend: bool, twist: bool, g: &mut [T; 8]) -> T {
    let [zero, half, one, two] = [0.0, 0.5, 1.0, 2.0].map(T::splat);
    let (fa, fb, lbar) = (&s.fa, &s.fb, s.lbar);
    let ([theta_a, theta_b], mu) = (s.theta, s.mu);
    let (ta, tb) = (&fa.t, &fb.t);
    let chi = one + ta.dot(tb);
    let kb = ta.cross(tb) * (two / chi);
    let (ia, ib) = (one / fa.len, one / fb.len);
    let mut e = zero;
    *g = [zero; 8];
    if bend {
        let tt = (ta + tb) / chi;
        let m1s = fa.m1 + fb.m1;
        let m2s = fa.m2 + fb.m2;
        let k1 = half * kb.dot(&m2s);
        let k2 = -half * kb.dot(&m1s);
        let c1 = s.ei[0] / lbar * (k1 - s.kappa_bar[0]);
        let c2 = s.ei[1] / lbar * (k2 - s.kappa_bar[1]);
        e += half * (c1 * (k1 - s.kappa_bar[0]) + c2 * (k2 - s.kappa_bar[1]));
        // Σ_k c_k ∇κ_k, combined: -(c1 κ1 + c2 κ2) t̃ plus the cross terms with
        // w = (c1 m2s - c2 m1s) / χ.
        let ck = c1 * k1 + c2 * k2;
        let w = (m2s * c1 - m1s * c2) / chi;
        let ga = (tb.cross(&w) - tt * ck) * ia;
        let gb = (-ta.cross(&w) - tt * ck) * ib;
        for r in 0..3 {
            g[r] = ga[r];
            g[3 + r] = gb[r];
        }
        g[6] = -half * (c1 * kb.dot(&fa.m1) + c2 * kb.dot(&fa.m2));
        g[7] = -half * (c1 * kb.dot(&fb.m1) + c2 * kb.dot(&fb.m2));
    }
    if twist {
        let m = theta_b - theta_a + mu - s.twist_bar;
        let kt = s.gj / lbar;
        e += half * kt * m * m;
        let c = kt * m * T::splat(HOLONOMY_SIGN) * half;
        for r in 0..3 {
            g[r] += c * kb[r] * ia;
            g[3 + r] += c * kb[r] * ib;
        }
        g[6] -= kt * m;
        g[7] += kt * m;
    }
    e
}

/// Adds the local `[a, b, θa, θb]` gradient of the stencil at node `i` to the global
/// interleaved gradient (`Bᵀ g` with the ±1 map `B`: the stencil DOFs are
/// `[x_{i-1}, θ_{i-1}, x_i, θ_i, x_{i+1}]`, `a = x_i - x_{i-1}`, `b = x_{i+1} - x_i`).
/// `g8` is lane `lane` of a [`Lane`] array (lane 0 of `f64`s).
#[inline]
pub(crate) fn scatter_gradient<T: Lane>(i: usize, g8: &[T; 8], lane: usize, grad: &mut [f64]) {
    let off = 4 * (i - 1);
    let g8: [f64; 8] = std::array::from_fn(|r| g8[r].lane(lane));
    for k in 0..3 {
        grad[off + k] -= g8[k];
        grad[off + 4 + k] += g8[k] - g8[3 + k];
        grad[off + 8 + k] += g8[3 + k];
    }
    grad[off + 3] += g8[6];
    grad[off + 7] += g8[7];
}

/// Adds the local Hessian of the stencil at node `i` to the band Hessian (`Bᵀ H B`, see
/// [`scatter_gradient`]), read from lane `lane` of `h8` in place.
#[inline]
pub(crate) fn scatter_hessian<T: Lane>(i: usize, h8: &Lower8<T>, lane: usize, hm: &mut BandMatrix) {
    let off = 4 * (i - 1);
    let h = |r: usize, c: usize| h8.0[r][c].lane(lane);
    let lower = |o: usize| M3::from_fn(|r, c| h8.get(o + r, o + c).lane(lane));
    let haa = lower(0);
    let hba = M3::from_fn(|r, c| h(3 + r, c));
    let hbb = lower(3);
    // Position blocks (stencil DOFs x0 = 0..3, θ0 = 3, x1 = 4..7, θ1 = 7, x2 = 8..11),
    // added straight into the band's lower triangle.
    let x1x0 = hba - haa;
    let x1x1 = haa - hba - hba.transpose() + hbb;
    let x2x1 = hba - hbb;
    // The stencil's 11x11 lower triangle, then added to the band row by row: the entries of
    // a stencil row from its first DOF to the diagonal are contiguous in the band.
    let mut h11 = [[0.0; 11]; 11];
    let mut put = |r: usize, c: usize, v: f64| h11[r][c] += v;
    for r in 0..3 {
        for c in 0..3 {
            if c <= r {
                put(r, c, haa[(r, c)]);
                put(4 + r, 4 + c, x1x1[(r, c)]);
                put(8 + r, 8 + c, hbb[(r, c)]);
            }
            put(4 + r, c, x1x0[(r, c)]);
            put(8 + r, c, -hba[(r, c)]);
            put(8 + r, 4 + c, x2x1[(r, c)]);
        }
    }
    // Twist rows: the (θ, a) and (θ, b) couplings; lower triangle: the twist DOF's row
    // for earlier DOFs, its column for later ones.
    for k in 0..3 {
        let (ha, hb) = (h(6, k), h(6, 3 + k));
        put(3, k, -ha);
        put(4 + k, 3, ha - hb);
        put(8 + k, 3, hb);
        let (ha, hb) = (h(7, k), h(7, 3 + k));
        put(7, k, -ha);
        put(7, 4 + k, ha - hb);
        put(8 + k, 7, hb);
    }
    put(3, 3, h(6, 6));
    put(7, 3, h(7, 6));
    put(7, 7, h(7, 7));
    for (r, row) in h11.iter().enumerate() {
        hm.add_row_tail(off + r, &row[..=r]);
    }
}

/// Stretching energy of edge `j` with gradient and Hessian w.r.t. the edge vector.
#[inline]
pub(crate) fn stretch_local(model: &Model, j: usize, fr: &Frame) -> (f64, V3, M3) {
    let l0 = model.rest_len[j];
    let s = fr.len / l0 - 1.0;
    let e = 0.5 * model.ea * l0 * s * s;
    let g = fr.t * (model.ea * s);
    let tt = fr.t * fr.t.transpose();
    let h = tt * (model.ea / l0) + (M3::identity() - tt) * (model.ea * s / fr.len);
    (e, g, h)
}

/// Adds to `hess` the PSD projection correction of the stretching Hessian: for every compressed
/// edge (`|e| < l0`) the transverse part `EA s / |e| (I - t tᵀ)` is negative; adding
/// `-EA s / |e| (I - t tᵀ)` removes it. Returns whether any edge was compressed.
pub(crate) fn add_stretch_projection(
    model: &Model,
    frames: &[Frame],
    fixed: &[bool],
    hess: &mut BandMatrix,
) -> bool {
    let mut any = false;
    for (j, fr) in frames.iter().enumerate() {
        let l0 = model.rest_len[j];
        let s = fr.len / l0 - 1.0;
        if s >= 0.0 {
            continue;
        }
        any = true;
        let h = (M3::identity() - fr.t * fr.t.transpose()) * (-model.ea * s / fr.len);
        let (p, q) = (4 * j, 4 * j + 4);
        for r in 0..3 {
            for c in 0..3 {
                let v = h[(r, c)];
                let (fp_r, fp_c, fq_r, fq_c) =
                    (fixed[p + r], fixed[p + c], fixed[q + r], fixed[q + c]);
                if c <= r {
                    if !(fp_r || fp_c) {
                        hess.add_lower(p + r, p + c, v);
                    }
                    if !(fq_r || fq_c) {
                        hess.add_lower(q + r, q + c, v);
                    }
                }
                if !(fq_r || fp_c) {
                    hess.add_lower(q + r, p + c, -v);
                }
            }
        }
    }
    any
}

/// Adds the gradient (and Hessian) of the chosen built-in terms at the base point `state`
/// (frames `frames` from [`base_frames`]) into `grad` (length `4N - 1`, interleaved DOFs) and
/// `hess`; returns the energy (gravity relative to `state`, i.e. zero).
pub(crate) fn assemble(
    model: &Model,
    parts: Parts,
    state: &State,
    frames: &[Frame],
    grad: &mut [f64],
    mut hess: Option<&mut BandMatrix>,
) -> f64 {
    let ne = state.theta.len();
    let mut e_total = 0.0;
    if parts.stretch {
        for j in 0..ne {
            let (e, g, h) = stretch_local(model, j, &frames[j]);
            e_total += e;
            let (p, q) = (4 * j, 4 * j + 4);
            for k in 0..3 {
                grad[p + k] -= g[k];
                grad[q + k] += g[k];
            }
            if let Some(hm) = hess.as_deref_mut() {
                for r in 0..3 {
                    for c in 0..3 {
                        let v = h[(r, c)];
                        if c <= r {
                            hm.add_lower(p + r, p + c, v);
                            hm.add_lower(q + r, q + c, v);
                        }
                        hm.add_lower(q + r, p + c, -v);
                    }
                }
            }
        }
    }
    if parts.bend || parts.twist {
        let stencil = |i: usize| Stencil {
            model,
            i,
            fa: &frames[i - 1],
            fb: &frames[i],
            theta: [state.theta[i - 1], state.theta[i]],
            mu: state.twist[i],
            bend: parts.bend,
            twist: parts.twist,
        };
        if let Some(hm) = hess {
            // Two stencils at a time (one per SIMD lane), scattered in order; an odd last
            // one alone.
            let (mut g8, mut h8) = ([F2::default(); 8], Lower8::default());
            for i in (1..ne).step_by(2) {
                if i + 1 < ne {
                    let e = stencil(i).hessian_pair(&stencil(i + 1), &mut g8, &mut h8);
                    e_total += e.lane(0);
                    scatter_gradient(i, &g8, 0, grad);
                    scatter_hessian(i, &h8, 0, hm);
                    e_total += e.lane(1);
                    scatter_gradient(i + 1, &g8, 1, grad);
                    scatter_hessian(i + 1, &h8, 1, hm);
                } else {
                    let (e, g8, h8) = stencil(i).hessian();
                    e_total += e;
                    scatter_gradient(i, &g8, 0, grad);
                    scatter_hessian(i, &h8, 0, hm);
                }
            }
        } else {
            let mut g8 = [F2::default(); 8];
            for i in (1..ne).step_by(2) {
                if i + 1 < ne {
                    let e = stencil(i).gradient_pair(&stencil(i + 1), &mut g8);
                    e_total += e.lane(0);
                    scatter_gradient(i, &g8, 0, grad);
                    e_total += e.lane(1);
                    scatter_gradient(i + 1, &g8, 1, grad);
                } else {
                    let (e, g8) = stencil(i).gradient();
                    e_total += e;
                    scatter_gradient(i, &g8, 0, grad);
                }
            }
        }
    }
    if parts.gravity {
        for (i, m) in model.mass.iter().enumerate() {
            let f = model.gravity * *m;
            for k in 0..3 {
                grad[4 * i + k] -= f[k];
            }
        }
    }
    e_total
}
