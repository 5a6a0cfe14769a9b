//! The local derivatives of a bend-twist stencil at the base point: the energy, gradient
//! and Hessian (lower triangle) of bending and twisting at an interior node in its local
//! variables `[a (3), b (3), θa, θb]`, written once over a [`Lane`] type.

use nalgebra::Vector3;

use super::{F2, Frame, HOLONOMY_SIGN, Lane, Model, V3, skew};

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
/// `reference.rs`), and its cross terms with the binormal (`Jᵀ ∂m` and its mirror) to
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
    /// `reference.rs` up to rounding (tested). [`Self::hessian_pair`] evaluates two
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
