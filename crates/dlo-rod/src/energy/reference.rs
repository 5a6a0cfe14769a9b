//! The general path of the bend-twist stencil derivatives, kept as a test oracle.
//!
//! [`bend_twist_local`] builds the Hessian from its parts as matrices (the binormal's
//! Jacobian and weighted Hessian, each director's Jacobian and weighted Hessian) in the most
//! direct way. The solver uses the lean [`Stencil::hessian`], written with plain arrays and
//! only the lower triangle; the test here holds the two equal to rounding, below what the
//! finite-difference checks of `tests.rs` can resolve.

use nalgebra::{SMatrix, SVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

type V6 = SVector<f64, 6>;
type M6 = SMatrix<f64, 6, 6>;
type M4 = SMatrix<f64, 4, 4>;
type M34 = SMatrix<f64, 3, 4>;
type M36 = SMatrix<f64, 3, 6>;
pub(crate) type V8 = SVector<f64, 8>;
pub(crate) type M8 = SMatrix<f64, 8, 8>;
pub(crate) type V11 = SVector<f64, 11>;
pub(crate) type M11 = SMatrix<f64, 11, 11>;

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

/// Bending and/or twisting energy of the stencil with its exact gradient and Hessian.
/// Only the lower triangle (`r >= c`) of the returned Hessian is complete: that is all the
/// scatter into the symmetric band reads.
pub(crate) fn bend_twist_local(stencil: &Stencil<'_>, want_hess: bool) -> (f64, V8, M8) {
    let (model, i, fa, fb) = (stencil.model, stencil.i, stencil.fa, stencil.fb);
    let ([theta_a, theta_b], mu, bend, twist) =
        (stencil.theta, stencil.mu, stencil.bend, stencil.twist);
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

/// Local variables that each stencil DOF `[x_{i-1}, θ_{i-1}, x_i, θ_i, x_{i+1}]` enters, with
/// signs: `a = x_i - x_{i-1}`, `b = x_{i+1} - x_i`. Entries `(local index, sign)`; unused = 255.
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

/// Maps local `[a, b, θa, θb]` derivatives to the 11 stencil DOFs (dense reference version).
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

#[test]
fn lean_stencil_derivatives_equal_the_general_path() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let unit = |rng: &mut ChaCha8Rng| {
        V3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize()
    };
    for case in 0..200 {
        let ta = unit(&mut rng);
        let tb = (ta + unit(&mut rng) * rng.random_range(0.05..1.2)).normalize();
        let ea = ta * rng.random_range(0.5..1.5);
        let eb = tb * rng.random_range(0.5..1.5);
        let orth = |t: &V3, rng: &mut ChaCha8Rng| {
            let r = unit(rng);
            (r - t * r.dot(t)).normalize()
        };
        let fa = Frame::new(&ea, &orth(&ta, &mut rng), rng.random_range(-3.0..3.0));
        let fb = Frame::new(&eb, &orth(&tb, &mut rng), rng.random_range(-3.0..3.0));
        let model = Model {
            rest_len: vec![1.0; 2],
            vor_len: vec![0.0, rng.random_range(0.5..1.5), 0.0],
            mass: vec![1.0; 3],
            kappa_bar: vec![
                [0.0; 2],
                [rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)],
                [0.0; 2],
            ],
            twist_bar: vec![0.0, rng.random_range(-0.5..0.5), 0.0],
            ea: 1.0,
            ei: [
                rng.random_range(0.5..2.0),
                if case % 4 == 0 {
                    0.0
                } else {
                    rng.random_range(0.5..2.0)
                },
            ],
            gj: rng.random_range(0.5..2.0),
            gravity: V3::zeros(),
        };
        let (th_a, th_b) = (rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        let mu = raw_twist(&fa, &fb);
        for (bend, twist) in [(true, false), (false, true), (true, true)] {
            let stencil = Stencil {
                model: &model,
                i: 1,
                fa: &fa,
                fb: &fb,
                theta: [th_a, th_b],
                mu,
                bend,
                twist,
            };
            let (e0, g0, h0) = bend_twist_local(&stencil, true);
            let (e1, g1, h1) = stencil.hessian();
            let (e2, g2) = stencil.gradient();
            let gmax = g0.amax();
            let hmax = (0..8)
                .flat_map(|r| (0..=r).map(move |c| (r, c)))
                .map(|(r, c)| h0[(r, c)].abs())
                .fold(0.0, f64::max);
            assert!(
                gmax > 1e-6 && hmax > 1e-6,
                "case {case}: trivial derivatives"
            );
            assert!(
                (e0 - e1).abs() <= 1e-13 * (1.0 + e0.abs()) && e1 == e2,
                "case {case}: energy"
            );
            for r in 0..8 {
                assert!(
                    (g0[r] - g1[r]).abs() <= 1e-12 * gmax,
                    "case {case}: gradient {r}"
                );
                assert!(
                    (g1[r] - g2[r]).abs() <= 1e-12 * gmax,
                    "case {case}: gradient-only path {r}"
                );
                for c in 0..=r {
                    let (a, b) = (h0[(r, c)], h1.0[r][c]);
                    assert!(
                        (a - b).abs() <= 1e-11 * hmax,
                        "case {case} ({bend}, {twist}): H[{r}][{c}] {a} vs {b}"
                    );
                }
                for c in r + 1..8 {
                    assert_eq!(h1.0[r][c], 0.0, "upper triangle unused");
                }
            }
        }
    }
}
