//! Discrete elastic rod energies with exact gradients and Hessians.
//!
//! Everything here is evaluated as a function `E(q; q0)` of the DOFs `q` with the reference
//! frames time-parallel transported from a base state `q0` (the current accepted iterate).
//! Gradients and Hessians are exact derivatives of that function at `q = q0`, including the
//! second-order terms of the parallel transport and of the reference twist (the holonomy terms
//! that the textbook DER Hessian omits; see the crate docs).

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
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Frame {
    pub t: V3,
    pub len: f64,
    pub d1: V3,
    pub d2: V3,
    pub m1: V3,
    pub m2: V3,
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
        let d2 = t.cross(d1);
        let (s, c) = theta.sin_cos();
        Frame {
            t,
            len,
            d1: *d1,
            d2,
            m1: d1 * c + d2 * s,
            m2: d2 * c - d1 * s,
        }
    }
}

/// Skew-symmetric cross-product matrix `[v]×`.
#[inline]
pub(crate) fn skew(v: &V3) -> M3 {
    M3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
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
    for j in 0..state.theta.len() {
        let e = state.x[j + 1] - state.x[j];
        out[j] = Frame::new(&e, &state.d1[j], state.theta[j]);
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
// Local derivatives of a bend-twist stencil at the base point.
// ---------------------------------------------------------------------------------------------

/// The lower triangle (`r >= c`) of a symmetric 8x8 matrix in a stencil's local variables
/// `[a (3), b (3), θa, θb]`, row-major; the entries above the diagonal are unused zeros.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Lower8(pub [[f64; 8]; 8]);

impl Lower8 {
    /// Entry `(r, c)` of the symmetric matrix, from either triangle.
    #[inline]
    pub(crate) fn get(&self, r: usize, c: usize) -> f64 {
        if r >= c { self.0[r][c] } else { self.0[c][r] }
    }

    /// `self += s u uᵀ + t v vᵀ`.
    #[inline]
    fn add_outer2(&mut self, u: &[f64; 8], s: f64, v: &[f64; 8], t: f64) {
        for (r, row) in self.0.iter_mut().enumerate() {
            let (ur, vr) = (u[r] * s, v[r] * t);
            for ((h, uc), vc) in row[..=r].iter_mut().zip(u.iter()).zip(v.iter()) {
                *h += ur * uc + vr * vc;
            }
        }
    }

    /// `self += s u uᵀ`.
    #[inline]
    fn add_outer(&mut self, u: &[f64; 8], s: f64) {
        for (r, row) in self.0.iter_mut().enumerate() {
            let ur = u[r] * s;
            for (h, uc) in row[..=r].iter_mut().zip(u.iter()) {
                *h += ur * uc;
            }
        }
    }

    /// `self += v` at `(r, c)` of the symmetric matrix: the lower entry, or twice the
    /// diagonal one (`v` is then both `(r, c)` and its mirror).
    #[inline]
    fn add_sym(&mut self, r: usize, c: usize, v: f64) {
        if r > c {
            self.0[r][c] += v;
        } else if r < c {
            self.0[c][r] += v;
        } else {
            self.0[r][r] += 2.0 * v;
        }
    }
}

/// A local 8-vector `[a (3), b (3), θa, θb]` from its parts.
#[inline]
fn local8(a: &V3, b: &V3, theta_a: f64, theta_b: f64) -> [f64; 8] {
    [a.x, a.y, a.z, b.x, b.y, b.z, theta_a, theta_b]
}

/// `[x, y, z]` of a vector.
#[inline]
fn arr(v: &V3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The Jacobian `J` (3x6, rows by component) of `κb(a, b) = 2 a×b / (|a||b| + a·b)` with
/// respect to the edge vectors, and the gradient (6) of `f = |a||b| + a·b`.
struct BinormalJacobian {
    jac: [[f64; 6]; 3],
}

impl BinormalJacobian {
    /// `Jᵀ v` (6).
    #[inline]
    fn t_mul(&self, v: &V3) -> [f64; 6] {
        let mut out = [0.0; 6];
        for (c, o) in out.iter_mut().enumerate() {
            *o = self.jac[0][c] * v.x + self.jac[1][c] * v.y + self.jac[2][c] * v.z;
        }
        out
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
#[inline]
fn add_director_terms(
    h: &mut Lower8,
    fr: &Frame,
    m: &V3,
    w: &V3,
    jac: &BinormalJacobian,
    p0: usize,
    q: usize,
) {
    let t = &fr.t;
    let l = fr.len;
    let il2 = 1.0 / (l * l);
    let mt = arr(&m.cross(t));
    let wt = arr(&w.cross(t));
    let mw = m.dot(w);
    let ta = arr(t);
    for r in 0..3 {
        for c in 0..=r {
            let delta = if r == c { 1.0 } else { 0.0 };
            h.0[p0 + r][p0 + c] += (mt[r] * wt[c] + wt[r] * mt[c]) * (0.5 * il2)
                - (delta - ta[r] * ta[c]) * (mw * il2);
        }
    }
    h.0[q][q] -= mw;
    // Cross terms Jᵀ [∂m/∂e | ∂m/∂θ] with ∂m/∂e = -t mᵀ / |e| and ∂m/∂θ = t × m.
    let p = jac.t_mul(t);
    let ma = arr(&(m / l));
    for (r, pr) in p.iter().enumerate() {
        for c in 0..3 {
            h.add_sym(r, p0 + c, -pr * ma[c]);
        }
    }
    let jt = jac.t_mul(&t.cross(m));
    for (r, v) in jt.iter().enumerate() {
        h.0[q][r] += v;
    }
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
    /// `energy_reference` up to rounding (tested).
    pub(crate) fn hessian(&self) -> (f64, [f64; 8], Lower8) {
        let (model, i, fa, fb) = (self.model, self.i, self.fa, self.fb);
        let ([theta_a, theta_b], mu, bend, twist) = (self.theta, self.mu, self.bend, self.twist);
        let lbar = model.vor_len[i];
        let (ta, tb) = (&fa.t, &fb.t);
        let (la, lb) = (fa.len, fb.len);
        let (ia, ib) = (1.0 / la, 1.0 / lb);
        let c = ta.dot(tb);
        let chi = 1.0 + c;
        let k = ta.cross(tb);
        let kb = k * (2.0 / chi);
        let mut e = 0.0;
        let mut g = [0.0; 8];
        let mut h = Lower8::default();
        if bend {
            let ts = ta + tb;
            let tt = ts / chi;
            let m1s = fa.m1 + fb.m1;
            let m2s = fa.m2 + fb.m2;
            let k1 = 0.5 * kb.dot(&m2s);
            let k2 = -0.5 * kb.dot(&m1s);
            let kk = [model.ei[0] / lbar, model.ei[1] / lbar];
            let d1 = k1 - model.kappa_bar[i][0];
            let d2 = k2 - model.kappa_bar[i][1];
            let (c1, c2) = (kk[0] * d1, kk[1] * d2);
            e += 0.5 * (c1 * d1 + c2 * d2);
            let (m1t, m2t) = (m1s / chi, m2s / chi);
            let g1a = (tb.cross(&m2t) - tt * k1) * ia;
            let g1b = (-ta.cross(&m2t) - tt * k1) * ib;
            let g2a = (-tb.cross(&m1t) - tt * k2) * ia;
            let g2b = (ta.cross(&m1t) - tt * k2) * ib;
            let g1 = local8(&g1a, &g1b, -0.5 * kb.dot(&fa.m1), -0.5 * kb.dot(&fb.m1));
            let g2 = local8(&g2a, &g2b, -0.5 * kb.dot(&fa.m2), -0.5 * kb.dot(&fb.m2));
            for r in 0..8 {
                g[r] = c1 * g1[r] + c2 * g2[r];
            }
            h.add_outer2(&g1, kk[0], &g2, kk[1]);
            let ma = (fa.m2 * c1 - fa.m1 * c2) * 0.5;
            let mb = (fb.m2 * c1 - fb.m1 * c2) * 0.5;
            let w = ma + mb;
            // ∇²(κb · w) with κb = 2 n / f, n = a × b, f = |a||b| + a·b:
            // (2/f) ∇²(w·n) - (u ∇fᵀ + ∇f uᵀ) - (2 w·n / f²) ∇²f, u = (2/f²) ∇(w·n) - (2 w·n / f³) ∇f.
            let (a, b) = (ta * la, tb * lb);
            let f = la * lb * chi;
            let n = a.cross(&b);
            let s = w.dot(&n);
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
            let (f2, f3) = (2.0 / (f * f), 2.0 * s / (f * f * f));
            let u: [f64; 6] = std::array::from_fn(|r| gs[r] * f2 - gf[r] * f3);
            let sf = s * f2;
            let (taa, tba) = (arr(ta), arr(tb));
            let (rab, rba) = (lb * ia, la * ib);
            // ∇²f by blocks: (I - ta taᵀ) |b|/|a|, (I - tb tbᵀ) |a|/|b|, tb taᵀ + I below.
            for r in 0..3 {
                for cc in 0..=r {
                    let delta = if r == cc { 1.0 } else { 0.0 };
                    let hf = (delta - taa[r] * taa[cc]) * rab;
                    h.0[r][cc] -= u[r] * gf[cc] + gf[r] * u[cc] + sf * hf;
                    let (i, j) = (3 + r, 3 + cc);
                    let hf = (delta - tba[r] * tba[cc]) * rba;
                    h.0[i][j] -= u[i] * gf[j] + gf[i] * u[j] + sf * hf;
                }
                for cc in 0..3 {
                    let delta = if r == cc { 1.0 } else { 0.0 };
                    let i = 3 + r;
                    let hf = tba[r] * taa[cc] + delta;
                    h.0[i][cc] -= u[i] * gf[cc] + gf[i] * u[cc] + sf * hf;
                }
            }
            let sw = skew(&w) * (2.0 / f);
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
                        lin * (2.0 / f) - nn[r] * gf[cc] * f2
                    })
                }),
            };
            add_director_terms(&mut h, fa, &ma, &kb, &jac, 0, 6);
            add_director_terms(&mut h, fb, &mb, &kb, &jac, 3, 7);
        }
        if twist && model.gj != 0.0 {
            let m = theta_b - theta_a + mu - model.twist_bar[i];
            let kt = model.gj / lbar;
            e += 0.5 * kt * m * m;
            // ∇μ = (κb / 2) (1/|a|, 1/|b|), and its Hessian with the holonomy terms.
            let gv = k / chi;
            let sg = HOLONOMY_SIGN;
            let gm = local8(&(gv * (sg * ia)), &(gv * (sg * ib)), -1.0, 1.0);
            for r in 0..8 {
                g[r] += kt * m * gm[r];
            }
            h.add_outer(&gm, kt);
            let cw = kt * m * sg;
            let d = 2.0 * chi;
            let q = 2.0 / (d * d);
            let (sa, sb) = (arr(&(tb - ta * c)), arr(&(ta - tb * c)));
            let (kv, gva, taa, tba) = (arr(&k), arr(&gv), arr(ta), arr(tb));
            let (ca, cb, cab) = (-cw * ia * ia, -cw * ib * ib, cw * ia * ib);
            let st = skew(ta);
            for r in 0..3 {
                for cc in 0..=r {
                    h.0[r][cc] += ca
                        * ((kv[r] * sa[cc] + sa[r] * kv[cc]) * q
                            + taa[r] * gva[cc]
                            + gva[r] * taa[cc]);
                    h.0[3 + r][3 + cc] += cb
                        * ((kv[r] * sb[cc] + sb[r] * kv[cc]) * q
                            + tba[r] * gva[cc]
                            + gva[r] * tba[cc]);
                }
                // (b, a) block: the transpose of ((ta]× - k tbᵀ) (2/d) - 2q k sbᵀ) / (|a||b|).
                for cc in 0..3 {
                    h.0[3 + r][cc] += cab
                        * ((st[(cc, r)] - kv[cc] * tba[r]) * (2.0 / d)
                            - kv[cc] * sb[r] * (2.0 * q));
                }
            }
        }
        (e, g, h)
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
        let (model, i, fa, fb) = (self.model, self.i, self.fa, self.fb);
        let ([theta_a, theta_b], mu, bend, twist) = (self.theta, self.mu, self.bend, self.twist);
        let lbar = model.vor_len[i];
        let (ta, tb) = (&fa.t, &fb.t);
        let chi = 1.0 + ta.dot(tb);
        let kb = ta.cross(tb) * (2.0 / chi);
        let (ia, ib) = (1.0 / fa.len, 1.0 / fb.len);
        let mut e = 0.0;
        let mut g = [0.0; 8];
        if bend {
            let tt = (ta + tb) / chi;
            let m1s = fa.m1 + fb.m1;
            let m2s = fa.m2 + fb.m2;
            let k1 = 0.5 * kb.dot(&m2s);
            let k2 = -0.5 * kb.dot(&m1s);
            let c1 = model.ei[0] / lbar * (k1 - model.kappa_bar[i][0]);
            let c2 = model.ei[1] / lbar * (k2 - model.kappa_bar[i][1]);
            e += 0.5 * (c1 * (k1 - model.kappa_bar[i][0]) + c2 * (k2 - model.kappa_bar[i][1]));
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
            g[6] = -0.5 * (c1 * kb.dot(&fa.m1) + c2 * kb.dot(&fa.m2));
            g[7] = -0.5 * (c1 * kb.dot(&fb.m1) + c2 * kb.dot(&fb.m2));
        }
        if twist && model.gj != 0.0 {
            let m = theta_b - theta_a + mu - model.twist_bar[i];
            let kt = model.gj / lbar;
            e += 0.5 * kt * m * m;
            let c = kt * m * HOLONOMY_SIGN * 0.5;
            for r in 0..3 {
                g[r] += c * kb[r] * ia;
                g[3 + r] += c * kb[r] * ib;
            }
            g[6] -= kt * m;
            g[7] += kt * m;
        }
        (e, g)
    }
}

/// Adds the local `[a, b, θa, θb]` gradient of the stencil at node `i` to the global
/// interleaved gradient (`Bᵀ g` with the ±1 map `B`: the stencil DOFs are
/// `[x_{i-1}, θ_{i-1}, x_i, θ_i, x_{i+1}]`, `a = x_i - x_{i-1}`, `b = x_{i+1} - x_i`).
#[inline]
pub(crate) fn scatter_gradient(i: usize, g8: &[f64; 8], grad: &mut [f64]) {
    let off = 4 * (i - 1);
    for k in 0..3 {
        grad[off + k] -= g8[k];
        grad[off + 4 + k] += g8[k] - g8[3 + k];
        grad[off + 8 + k] += g8[3 + k];
    }
    grad[off + 3] += g8[6];
    grad[off + 7] += g8[7];
}

/// Adds the local Hessian of the stencil at node `i` to the band Hessian (`Bᵀ H B`, see
/// [`scatter_gradient`]).
#[inline]
pub(crate) fn scatter_hessian(i: usize, h8: &Lower8, hm: &mut BandMatrix) {
    let off = 4 * (i - 1);
    let lower = |o: usize| M3::from_fn(|r, c| h8.get(o + r, o + c));
    let haa = lower(0);
    let hba = M3::from_fn(|r, c| h8.0[3 + r][c]);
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
    let h = &h8.0;
    for k in 0..3 {
        let (ha, hb) = (h[6][k], h[6][3 + k]);
        put(3, k, -ha);
        put(4 + k, 3, ha - hb);
        put(8 + k, 3, hb);
        let (ha, hb) = (h[7][k], h[7][3 + k]);
        put(7, k, -ha);
        put(7, 4 + k, ha - hb);
        put(8 + k, 7, hb);
    }
    put(3, 3, h[6][6]);
    put(7, 3, h[7][6]);
    put(7, 7, h[7][7]);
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
        for i in 1..ne {
            let stencil = Stencil {
                model,
                i,
                fa: &frames[i - 1],
                fb: &frames[i],
                theta: [state.theta[i - 1], state.theta[i]],
                mu: state.twist[i],
                bend: parts.bend,
                twist: parts.twist,
            };
            if let Some(hm) = hess.as_deref_mut() {
                let (e, g8, h8) = stencil.hessian();
                e_total += e;
                scatter_gradient(i, &g8, grad);
                scatter_hessian(i, &h8, hm);
            } else {
                let (e, g8) = stencil.gradient();
                e_total += e;
                scatter_gradient(i, &g8, grad);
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
