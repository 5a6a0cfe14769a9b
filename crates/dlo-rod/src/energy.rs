//! Discrete elastic rod energies with exact gradients and Hessians.
//!
//! Everything here is evaluated as a function `E(q; q0)` of the DOFs `q` with the reference
//! frames time-parallel transported from a base state `q0` (the current accepted iterate).
//! Gradients and Hessians are exact derivatives of that function at `q = q0`, including the
//! second-order terms of the parallel transport and of the reference twist (the holonomy terms
//! that the textbook DER Hessian omits; see the crate docs).

use nalgebra::{Matrix3, Point3, SMatrix, SVector, Vector3};

use crate::band::BandMatrix;

pub(crate) type V3 = Vector3<f64>;
pub(crate) type M3 = Matrix3<f64>;
type V6 = SVector<f64, 6>;
type M6 = SMatrix<f64, 6, 6>;
type M4 = SMatrix<f64, 4, 4>;
type M34 = SMatrix<f64, 3, 4>;
type M36 = SMatrix<f64, 3, 6>;
pub(crate) type V8 = SVector<f64, 8>;
pub(crate) type M8 = SMatrix<f64, 8, 8>;
#[cfg(test)]
pub(crate) type V11 = SVector<f64, 11>;
#[cfg(test)]
pub(crate) type M11 = SMatrix<f64, 11, 11>;

/// Sign of the holonomy (solid angle) in the reference twist; fixed by the FD tests.
const HOLONOMY_SIGN: f64 = 1.0;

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
    pub(crate) fn new(e: &V3, d1: &V3, theta: f64) -> Frame {
        let len = e.norm();
        let t = e / len;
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

/// Wraps an angle to `(-π, π]`.
#[inline]
pub(crate) fn wrap_pi(a: f64) -> f64 {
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
        out_frames[j] = Frame::new(&e, &d1, theta[j]);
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
// Local derivatives at the base point.
// ---------------------------------------------------------------------------------------------

/// Jacobian of a material director `m` of an edge w.r.t. `(δe, δθ)` at the base point.
#[inline]
fn director_jac(fr: &Frame, m: &V3) -> M34 {
    let je = -skew(m) * skew(&fr.t) / fr.len;
    let jt = fr.t.cross(m);
    let mut j = M34::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&je);
    j.fixed_view_mut::<3, 1>(0, 3).copy_from(&jt);
    j
}

/// Hessian of `w · m(δe, δθ)` at the base point (exact, including the second-order parallel
/// transport of the reference frame).
#[inline]
fn director_weighted_hess(fr: &Frame, m: &V3, w: &V3) -> M4 {
    let t = &fr.t;
    let l = fr.len;
    let l2 = l * l;
    let pp = M3::identity() - t * t.transpose();
    let ga = m.cross(w).cross(t);
    let mt = m.cross(t);
    let wt = w.cross(t);
    let mw = m.dot(w);
    let hee = -(t * ga.transpose() + ga * t.transpose()) / l2
        + (mt * wt.transpose() + wt * mt.transpose()) * (0.5 / l2)
        - pp * (mw / l2);
    let het = t.cross(m).cross(w).cross(t) / l;
    let mut h = M4::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&hee);
    h.fixed_view_mut::<3, 1>(0, 3).copy_from(&het);
    h.fixed_view_mut::<1, 3>(3, 0).copy_from(&het.transpose());
    h[(3, 3)] = -mw;
    h
}

/// Quantities of `κb(a, b) = 2 a×b / (|a||b| + a·b)` at the base point.
struct CurvatureBinormal {
    kb: V3,
    f: f64,
    grad_f: V6,
    jac: M36,
    a: V3,
    b: V3,
    ta: V3,
    tb: V3,
    la: f64,
    lb: f64,
}

impl CurvatureBinormal {
    fn new(fa: &Frame, fb: &Frame) -> Self {
        let a = fa.t * fa.len;
        let b = fb.t * fb.len;
        let (la, lb) = (fa.len, fb.len);
        let f = la * lb + a.dot(&b);
        let n = a.cross(&b);
        let kb = n * (2.0 / f);
        let mut grad_f = V6::zeros();
        grad_f.fixed_rows_mut::<3>(0).copy_from(&(fa.t * lb + b));
        grad_f.fixed_rows_mut::<3>(3).copy_from(&(fb.t * la + a));
        let mut jn = M36::zeros();
        jn.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(&b)));
        jn.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&a));
        let jac = jn * (2.0 / f) - n * grad_f.transpose() * (2.0 / (f * f));
        Self {
            kb,
            f,
            grad_f,
            jac,
            a,
            b,
            ta: fa.t,
            tb: fb.t,
            la,
            lb,
        }
    }

    /// Hessian of `f = |a||b| + a·b`.
    fn hess_f(&self) -> M6 {
        let i3 = M3::identity();
        let mut hess_f = M6::zeros();
        hess_f
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&((i3 - self.ta * self.ta.transpose()) * (self.lb / self.la)));
        hess_f
            .fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&((i3 - self.tb * self.tb.transpose()) * (self.la / self.lb)));
        let ab = self.ta * self.tb.transpose() + i3;
        hess_f.fixed_view_mut::<3, 3>(0, 3).copy_from(&ab);
        hess_f
            .fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&ab.transpose());
        hess_f
    }

    /// Hessian of `w · κb` w.r.t. `(a, b)`.
    fn weighted_hess(&self, w: &V3) -> M6 {
        let f = self.f;
        let s = w.dot(&self.a.cross(&self.b));
        let mut gs = V6::zeros();
        gs.fixed_rows_mut::<3>(0).copy_from(&self.b.cross(w));
        gs.fixed_rows_mut::<3>(3).copy_from(&w.cross(&self.a));
        let mut hs = M6::zeros();
        let sw = skew(w);
        hs.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-sw));
        hs.fixed_view_mut::<3, 3>(3, 0).copy_from(&sw);
        let gf = &self.grad_f;
        hs * (2.0 / f)
            - (gs * gf.transpose() + gf * gs.transpose()) * (2.0 / (f * f))
            - self.hess_f() * (2.0 * s / (f * f))
            + gf * gf.transpose() * (4.0 * s / (f * f * f))
    }
}

/// Gradient and Hessian of the reference twist w.r.t. `(a, b)` at the base point, exact for
/// time-parallel transported frames (holonomy = solid angle of the tangent quadrilateral).
fn reference_twist_derivs(fa: &Frame, fb: &Frame, want_hess: bool) -> (V6, M6) {
    let ta = &fa.t;
    let tb = &fb.t;
    let k = ta.cross(tb);
    let c = ta.dot(tb);
    let d = 2.0 * (1.0 + c);
    if !want_hess {
        let g = k * (2.0 / d);
        let mut grad = V6::zeros();
        grad.fixed_rows_mut::<3>(0).copy_from(&(g / fa.len));
        grad.fixed_rows_mut::<3>(3).copy_from(&(g / fb.len));
        return (grad * HOLONOMY_SIGN, M6::zeros());
    }
    // Solid-angle derivatives in (ta, tb), projected onto the tangent planes:
    // P_a s = tb - c ta, P_b s = ta - c tb with s = ta + tb; P_a [ta]x P_b = [ta]x - k tbᵀ.
    let g = k * (2.0 / d);
    let sa = tb - ta * c;
    let sb = ta - tb * c;
    let (la, lb) = (fa.len, fb.len);
    let q = 2.0 / (d * d);
    let haa =
        ((k * sa.transpose() + sa * k.transpose()) * q + ta * g.transpose() + g * ta.transpose())
            * (-1.0 / (la * la));
    let hbb =
        ((k * sb.transpose() + sb * k.transpose()) * q + tb * g.transpose() + g * tb.transpose())
            * (-1.0 / (lb * lb));
    let hab = ((skew(ta) - k * tb.transpose()) * (2.0 / d) - k * sb.transpose() * (2.0 * q))
        * (1.0 / (la * lb));
    let mut grad = V6::zeros();
    grad.fixed_rows_mut::<3>(0).copy_from(&(g / la));
    grad.fixed_rows_mut::<3>(3).copy_from(&(g / lb));
    let mut h = M6::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&haa);
    h.fixed_view_mut::<3, 3>(3, 3).copy_from(&hbb);
    h.fixed_view_mut::<3, 3>(0, 3).copy_from(&hab);
    h.fixed_view_mut::<3, 3>(3, 0).copy_from(&hab.transpose());
    (grad * HOLONOMY_SIGN, h * HOLONOMY_SIGN)
}

/// `h += s · a aᵀ` in place, lower triangle only (`r >= c`; the stencil scatter reads only
/// that triangle of the local Hessian, and the upper one is left untouched).
#[inline]
fn add_sym_outer(h: &mut M8, a: &V8, s: f64) {
    let a = a.as_slice();
    // Column-major storage: column c is h[8c .. 8c + 8].
    for (c, col) in h.as_mut_slice().chunks_exact_mut(8).enumerate() {
        let ac = a[c] * s;
        for (hv, av) in col[c..].iter_mut().zip(a[c..].iter()) {
            *hv += av * ac;
        }
    }
}

const IDX_A: [usize; 4] = [0, 1, 2, 6];
const IDX_B: [usize; 4] = [3, 4, 5, 7];

/// Bending and/or twisting energy of the stencil at interior node `i` with its exact gradient
/// and Hessian in local variables `[a (3), b (3), θa, θb]` (`a`, `b` the two edge vectors).
/// Only the lower triangle (`r >= c`) of the returned Hessian is complete: that is all the
/// scatter into the symmetric band reads.
pub(crate) fn bend_twist_local(
    model: &Model,
    i: usize,
    fa: &Frame,
    fb: &Frame,
    theta_a: f64,
    theta_b: f64,
    mu: f64,
    bend: bool,
    twist: bool,
    want_hess: bool,
) -> (f64, V8, M8) {
    let lbar = model.vor_len[i];
    let mut e = 0.0;
    let mut g = V8::zeros();
    let mut h = M8::zeros();
    if bend {
        let cb = CurvatureBinormal::new(fa, fb);
        // Second derivatives are linear in the weights, so both curvature components share one
        // evaluation with combined weights c_k = EI_k / l̄ * sign_k * (κ_k - κ̄_k).
        let mut w_tot = V3::zeros();
        let mut ma_tot = V3::zeros();
        let mut mb_tot = V3::zeros();
        let jkt = cb.jac.transpose();
        for k in 0..2 {
            let ei = model.ei[k];
            if ei == 0.0 {
                continue;
            }
            let (ma, mb, sgn) = if k == 0 {
                (&fa.m2, &fb.m2, 0.5)
            } else {
                (&fa.m1, &fb.m1, -0.5)
            };
            let w = ma + mb;
            let kappa = sgn * cb.kb.dot(&w);
            let ja = director_jac(fa, ma);
            let jb = director_jac(fb, mb);
            let mut gk = V8::zeros();
            let gab = jkt * w;
            for r in 0..6 {
                gk[r] = gab[r];
            }
            let ga = ja.transpose() * cb.kb;
            let gb = jb.transpose() * cb.kb;
            for r in 0..4 {
                gk[IDX_A[r]] += ga[r];
                gk[IDX_B[r]] += gb[r];
            }
            gk *= sgn;
            let dk = kappa - model.kappa_bar[i][k];
            e += 0.5 * ei / lbar * dk * dk;
            g += gk * (ei / lbar * dk);
            if want_hess {
                add_sym_outer(&mut h, &gk, ei / lbar);
                let c = ei / lbar * sgn * dk;
                w_tot += w * c;
                ma_tot += ma * c;
                mb_tot += mb * c;
            }
        }
        if want_hess {
            let hw = cb.weighted_hess(&w_tot);
            for (hc, wc) in h
                .as_mut_slice()
                .chunks_exact_mut(8)
                .zip(hw.as_slice().chunks_exact(6))
            {
                for (a, b) in hc[..6].iter_mut().zip(wc.iter()) {
                    *a += b;
                }
            }
            let ha = director_weighted_hess(fa, &ma_tot, &cb.kb);
            let hb = director_weighted_hess(fb, &mb_tot, &cb.kb);
            for r in 0..4 {
                for c in 0..4 {
                    h[(IDX_A[r], IDX_A[c])] += ha[(r, c)];
                    h[(IDX_B[r], IDX_B[c])] += hb[(r, c)];
                }
            }
            let ca = jkt * director_jac(fa, &ma_tot);
            let cbm = jkt * director_jac(fb, &mb_tot);
            for r in 0..6 {
                for c in 0..4 {
                    h[(r, IDX_A[c])] += ca[(r, c)];
                    h[(IDX_A[c], r)] += ca[(r, c)];
                    h[(r, IDX_B[c])] += cbm[(r, c)];
                    h[(IDX_B[c], r)] += cbm[(r, c)];
                }
            }
        }
    }
    if twist && model.gj != 0.0 {
        let m = theta_b - theta_a + mu - model.twist_bar[i];
        let (gmu, hmu) = reference_twist_derivs(fa, fb, want_hess);
        let mut gm = V8::zeros();
        for r in 0..6 {
            gm[r] = gmu[r];
        }
        gm[6] = -1.0;
        gm[7] = 1.0;
        let kt = model.gj / lbar;
        e += 0.5 * kt * m * m;
        g += gm * (kt * m);
        if want_hess {
            add_sym_outer(&mut h, &gm, kt);
            let c = kt * m;
            for (hc, wc) in h
                .as_mut_slice()
                .chunks_exact_mut(8)
                .zip(hmu.as_slice().chunks_exact(6))
            {
                for (a, b) in hc[..6].iter_mut().zip(wc.iter()) {
                    *a += c * b;
                }
            }
        }
    }
    (e, g, h)
}

/// [`bend_twist_local`] without the Hessian, from the closed-form curvature gradients
/// (Bergou et al. 2010, "Discrete viscous threads", with `χ = 1 + ta·tb`,
/// `t̃ = (ta + tb) / χ`, `m̃_k = (m_k,a + m_k,b) / χ`):
/// `∂κ1/∂a = (-κ1 t̃ + tb × m̃2) / |a|`, `∂κ1/∂b = (-κ1 t̃ - ta × m̃2) / |b|`,
/// `∂κ2/∂a = (-κ2 t̃ - tb × m̃1) / |a|`, `∂κ2/∂b = (-κ2 t̃ + ta × m̃1) / |b|`,
/// `∂κ1/∂θ = -κb·m1 / 2`, `∂κ2/∂θ = -κb·m2 / 2` (per edge), and the reference twist's
/// `∂μ/∂a = κb / (2|a|)`, `∂μ/∂b = κb / (2|b|)`. About a quarter of the flops of the
/// general path; equal to it up to rounding (tested).
#[inline]
pub(crate) fn bend_twist_grad_local(
    model: &Model,
    i: usize,
    fa: &Frame,
    fb: &Frame,
    theta_a: f64,
    theta_b: f64,
    mu: f64,
    bend: bool,
    twist: bool,
) -> (f64, V8) {
    let lbar = model.vor_len[i];
    let (ta, tb) = (&fa.t, &fb.t);
    let chi = 1.0 + ta.dot(tb);
    let kb = ta.cross(tb) * (2.0 / chi);
    let (ia, ib) = (1.0 / fa.len, 1.0 / fb.len);
    let mut e = 0.0;
    let mut g = V8::zeros();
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

/// Local variables that each stencil DOF `[x_{i-1}, θ_{i-1}, x_i, θ_i, x_{i+1}]` enters, with
/// signs: `a = x_i - x_{i-1}`, `b = x_{i+1} - x_i`. Entries `(local index, sign)`; unused = 255.
#[cfg(test)]
const STENCIL_MAP: [[(u8, f64); 2]; 11] = [
    [(0, -1.0), (255, 0.0)],
    [(1, -1.0), (255, 0.0)],
    [(2, -1.0), (255, 0.0)],
    [(6, 1.0), (255, 0.0)],
    [(0, 1.0), (3, -1.0)],
    [(1, 1.0), (4, -1.0)],
    [(2, 1.0), (5, -1.0)],
    [(7, 1.0), (255, 0.0)],
    [(3, 1.0), (255, 0.0)],
    [(4, 1.0), (255, 0.0)],
    [(5, 1.0), (255, 0.0)],
];

/// Adds the local `[a, b, θa, θb]` gradient and Hessian (its lower triangle) of the stencil at
/// node `i` to the global
/// interleaved gradient and band Hessian (`Bᵀ g`, `Bᵀ H B` with the ±1 map `B`: the stencil DOFs
/// are `[x_{i-1}, θ_{i-1}, x_i, θ_i, x_{i+1}]`, `a = x_i - x_{i-1}`, `b = x_{i+1} - x_i`).
#[inline]
pub(crate) fn scatter_stencil(
    i: usize,
    g8: &V8,
    h8: &M8,
    grad: &mut [f64],
    hess: Option<&mut BandMatrix>,
) {
    let off = 4 * (i - 1);
    for k in 0..3 {
        grad[off + k] -= g8[k];
        grad[off + 4 + k] += g8[k] - g8[3 + k];
        grad[off + 8 + k] += g8[3 + k];
    }
    grad[off + 3] += g8[6];
    grad[off + 7] += g8[7];
    if let Some(hm) = hess {
        // Only the lower triangle of `h8` is read (the diagonal blocks are mirrored).
        let lower = |o: usize| {
            M3::from_fn(|r, c| {
                let (r, c) = if r >= c { (r, c) } else { (c, r) };
                h8[(o + r, o + c)]
            })
        };
        let haa = lower(0);
        let hba = h8.fixed_view::<3, 3>(3, 0);
        let hbb = lower(3);
        // Position blocks (stencil DOFs x0 = 0..3, θ0 = 3, x1 = 4..7, θ1 = 7, x2 = 8..11),
        // added straight into the band's lower triangle.
        let x1x0 = hba - haa;
        let x1x1 = haa - hba - hba.transpose() + hbb;
        let x2x1 = hba - hbb;
        let mut put = |r: usize, c: usize, v: f64| hm.add_lower(off + r, off + c, v);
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
            let (ha, hb) = (h8[(6, k)], h8[(6, 3 + k)]);
            put(3, k, -ha);
            put(4 + k, 3, ha - hb);
            put(8 + k, 3, hb);
            let (ha, hb) = (h8[(7, k)], h8[(7, 3 + k)]);
            put(7, k, -ha);
            put(7, 4 + k, ha - hb);
            put(8 + k, 7, hb);
        }
        put(3, 3, h8[(6, 6)]);
        put(7, 3, h8[(7, 6)]);
        put(7, 7, h8[(7, 7)]);
    }
}

/// Maps local `[a, b, θa, θb]` derivatives to the 11 stencil DOFs (dense reference version).
#[cfg(test)]
pub(crate) fn local_to_stencil(g8: &V8, h8: &M8) -> (V11, M11) {
    let mut bm = SMatrix::<f64, 8, 11>::zeros();
    for (p, m) in STENCIL_MAP.iter().enumerate() {
        for &(r, s) in m {
            if r != 255 {
                bm[(r as usize, p)] = s;
            }
        }
    }
    (bm.transpose() * g8, bm.transpose() * h8 * bm)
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
        let want_hess = hess.is_some();
        for i in 1..ne {
            if !want_hess {
                let (e, g8) = bend_twist_grad_local(
                    model,
                    i,
                    &frames[i - 1],
                    &frames[i],
                    state.theta[i - 1],
                    state.theta[i],
                    state.twist[i],
                    parts.bend,
                    parts.twist,
                );
                e_total += e;
                scatter_stencil(i, &g8, &M8::zeros(), grad, None);
                continue;
            }
            let (e, g8, h8) = bend_twist_local(
                model,
                i,
                &frames[i - 1],
                &frames[i],
                state.theta[i - 1],
                state.theta[i],
                state.twist[i],
                parts.bend,
                parts.twist,
                want_hess,
            );
            e_total += e;
            scatter_stencil(i, &g8, &h8, grad, hess.as_deref_mut());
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
