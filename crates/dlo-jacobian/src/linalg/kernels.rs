//! The SIMD kernels and their dispatch: `axpy`, `dot`, the symmetric product,
//! the Cholesky solve and the packed rank-one batch, chosen at run time
//! through `pulp` (the safe dispatcher faer itself uses), so the default
//! `x86-64` build still gets wide fused multiply-adds.
//!
//! Two dispatch policies:
//! - the packed rank-one batch ([`packed_batch`]) takes the widest unit
//!   (AVX-512 where the CPU has it, else AVX2/FMA, else scalar); its per-entry
//!   operation order does not depend on the width, so all three give the same
//!   bits;
//! - the vector kernels (`axpy`, `axpy2`, `dot`, the symmetric product) use
//!   AVX2/FMA or scalar code: their reduction order depends on the width, and
//!   keeping them at 4 lanes keeps every other estimator's results what they
//!   were before the AVX-512 path existed.

use super::packed::{BATCH, BLOCK};
use faer::Mat;
use pulp::{Simd, WithSimd};

/// Runs `op` with AVX2/FMA where available, else scalar (never AVX-512).
#[inline(always)]
fn dispatch_narrow<Op: WithSimd>(op: Op) -> Op::Output {
    #[cfg(target_arch = "x86_64")]
    {
        match pulp::x86::V3::try_new() {
            Some(simd) => Simd::vectorize(simd, op),
            None => Simd::vectorize(pulp::Scalar::new(), op),
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        pulp::Arch::new().dispatch(op)
    }
}

/// Runs `op` with the widest SIMD unit available.
#[inline(always)]
fn dispatch_wide<Op: WithSimd>(op: Op) -> Op::Output {
    pulp::Arch::new().dispatch(op)
}

/// `f64` lanes of `S`.
#[inline(always)]
fn lanes<S: Simd>() -> usize {
    core::mem::size_of::<S::f64s>() / core::mem::size_of::<f64>()
}

/// `y += a x` on equal-length slices.
#[inline(always)]
fn axpy_simd<S: Simd>(simd: S, y: &mut [f64], a: f64, x: &[f64]) {
    let (yh, yt) = S::as_mut_simd_f64s(y);
    let (xh, xt) = S::as_simd_f64s(x);
    let va = simd.splat_f64s(a);
    for (yy, xx) in yh.iter_mut().zip(xh) {
        *yy = simd.mul_add_f64s(va, *xx, *yy);
    }
    for (yy, xx) in yt.iter_mut().zip(xt) {
        *yy = a.mul_add(*xx, *yy);
    }
}

/// `y += a x + b z` on equal-length slices.
#[inline(always)]
fn axpy2_simd<S: Simd>(simd: S, y: &mut [f64], a: f64, x: &[f64], b: f64, z: &[f64]) {
    let (yh, yt) = S::as_mut_simd_f64s(y);
    let (xh, xt) = S::as_simd_f64s(x);
    let (zh, zt) = S::as_simd_f64s(z);
    let (va, vb) = (simd.splat_f64s(a), simd.splat_f64s(b));
    for ((yy, xx), zz) in yh.iter_mut().zip(xh).zip(zh) {
        *yy = simd.mul_add_f64s(vb, *zz, simd.mul_add_f64s(va, *xx, *yy));
    }
    for ((yy, xx), zz) in yt.iter_mut().zip(xt).zip(zt) {
        *yy = b.mul_add(*zz, a.mul_add(*xx, *yy));
    }
}

/// `aᵀ b` on equal-length slices.
#[inline(always)]
fn dot_simd<S: Simd>(simd: S, a: &[f64], b: &[f64]) -> f64 {
    let (ah, at) = S::as_simd_f64s(a);
    let (bh, bt) = S::as_simd_f64s(b);
    let mut acc0 = simd.splat_f64s(0.0);
    let mut acc1 = simd.splat_f64s(0.0);
    let mut pairs_a = ah.chunks_exact(2);
    let mut pairs_b = bh.chunks_exact(2);
    for (pa, pb) in (&mut pairs_a).zip(&mut pairs_b) {
        acc0 = simd.mul_add_f64s(pa[0], pb[0], acc0);
        acc1 = simd.mul_add_f64s(pa[1], pb[1], acc1);
    }
    for (xa, xb) in pairs_a.remainder().iter().zip(pairs_b.remainder()) {
        acc0 = simd.mul_add_f64s(*xa, *xb, acc0);
    }
    let mut s = simd.reduce_sum_f64s(simd.add_f64s(acc0, acc1));
    for (x, y) in at.iter().zip(bt) {
        s = x.mul_add(*y, s);
    }
    s
}

struct Axpy<'a> {
    y: &'a mut [f64],
    a: f64,
    x: &'a [f64],
}

impl WithSimd for Axpy<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        axpy_simd(simd, self.y, self.a, self.x);
    }
}

struct Axpy2<'a> {
    y: &'a mut [f64],
    a: f64,
    x: &'a [f64],
    b: f64,
    z: &'a [f64],
}

impl WithSimd for Axpy2<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        axpy2_simd(simd, self.y, self.a, self.x, self.b, self.z);
    }
}

struct Dot<'a>(&'a [f64], &'a [f64]);

impl WithSimd for Dot<'_> {
    type Output = f64;
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> f64 {
        dot_simd(simd, self.0, self.1)
    }
}

/// `y = A x` for a symmetric `A` given by the lower triangle of `a`: one
/// pass over the triangle, two multiply-adds per entry.
struct SymLowerMatvec<'a> {
    a: &'a Mat<f64>,
    x: &'a [f64],
    y: &'a mut [f64],
}

impl WithSimd for SymLowerMatvec<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let (a, x, y) = (self.a, self.x, self.y);
        let n = x.len();
        let full = n / 4 * 4;
        y.iter_mut().for_each(|v| *v = 0.0);
        // Blocks of four columns: the 4 x 4 diagonal block by hand, then one
        // pass below it for the four dot products and one for the update.
        for jb in (0..full).step_by(4) {
            let at = |i: usize, j: usize| a.col_as_slice(j)[i];
            for c in 0..4 {
                let mut s = y[jb + c];
                for k in 0..4 {
                    let v = if k >= c {
                        at(jb + k, jb + c)
                    } else {
                        at(jb + c, jb + k)
                    };
                    s = v.mul_add(x[jb + k], s);
                }
                y[jb + c] = s;
            }
            let cols = [0, 1, 2, 3].map(|c| &a.col_as_slice(jb + c)[jb + 4..n]);
            let s = dot4_simd(simd, cols, &x[jb + 4..]);
            for c in 0..4 {
                y[jb + c] += s[c];
            }
            let xb = [0, 1, 2, 3].map(|c| -x[jb + c]);
            sub_axpy4_simd(simd, &mut y[jb + 4..], xb, cols);
        }
        for j in full..n {
            let col = &a.col_as_slice(j)[j..n];
            let xj = x[j];
            let below = dot_simd(simd, &col[1..], &x[j + 1..]);
            axpy_simd(simd, &mut y[j + 1..], xj, &col[1..]);
            y[j] += col[0].mul_add(xj, below);
        }
    }
}

/// `y -= Σ_c a_c x_c` over four equal-length columns, one pass over `y`.
#[inline(always)]
fn sub_axpy4_simd<S: Simd>(simd: S, y: &mut [f64], a: [f64; 4], x: [&[f64]; 4]) {
    let (yh, yt) = S::as_mut_simd_f64s(y);
    let len = yh.len();
    let h = x.map(|xi| &S::as_simd_f64s(xi).0[..len]);
    let v = a.map(|c| simd.splat_f64s(-c));
    for t in 0..len {
        let mut acc = simd.mul_add_f64s(v[0], h[0][t], yh[t]);
        acc = simd.mul_add_f64s(v[1], h[1][t], acc);
        acc = simd.mul_add_f64s(v[2], h[2][t], acc);
        yh[t] = simd.mul_add_f64s(v[3], h[3][t], acc);
    }
    let done = len * lanes::<S>();
    for (i, yy) in yt.iter_mut().enumerate() {
        let mut acc = *yy;
        for c in 0..4 {
            acc = (-a[c]).mul_add(x[c][done + i], acc);
        }
        *yy = acc;
    }
}

/// `[x_cᵀ y]` for four equal-length columns, one pass over `y`.
#[inline(always)]
fn dot4_simd<S: Simd>(simd: S, x: [&[f64]; 4], y: &[f64]) -> [f64; 4] {
    let (yh, yt) = S::as_simd_f64s(y);
    let len = yh.len();
    let h = x.map(|xi| &S::as_simd_f64s(xi).0[..len]);
    let mut acc = [simd.splat_f64s(0.0); 4];
    for t in 0..len {
        for c in 0..4 {
            acc[c] = simd.mul_add_f64s(h[c][t], yh[t], acc[c]);
        }
    }
    let done = len * lanes::<S>();
    let mut out = acc.map(|a| simd.reduce_sum_f64s(a));
    for (i, yy) in yt.iter().enumerate() {
        for c in 0..4 {
            out[c] = x[c][done + i].mul_add(*yy, out[c]);
        }
    }
    out
}

/// `x ← (L Lᵀ)⁻¹ x` for the lower-triangular `L` in `l` (`inv_diag` holds
/// `1 / L_jj`): forward and backward substitution in blocks of four
/// columns (a 4 x 4 triangular solve, then one pass of a four-column update
/// or of four dot products), so the dependency chain is a quarter as long.
struct LltSolve<'a> {
    l: &'a Mat<f64>,
    inv_diag: &'a [f64],
    x: &'a mut [f64],
}

impl WithSimd for LltSolve<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        llt_forward(simd, self.l, self.inv_diag, self.x);
        llt_backward(simd, self.l, self.inv_diag, self.x);
    }
}

/// The forward half of [`LltSolve`]: `x ← L⁻¹ x` (`r[j] = 1 / L_jj`).
#[inline(always)]
fn llt_forward<S: Simd>(simd: S, l: &Mat<f64>, r: &[f64], x: &mut [f64]) {
    let n = x.len();
    let full = n / 4 * 4;
    let at = |i: usize, j: usize| l.col_as_slice(j)[i];
    for jb in (0..full).step_by(4) {
        let x0 = x[jb] * r[jb];
        let x1 = (x[jb + 1] - at(jb + 1, jb) * x0) * r[jb + 1];
        let x2 = (x[jb + 2] - at(jb + 2, jb) * x0 - at(jb + 2, jb + 1) * x1) * r[jb + 2];
        let x3 =
            (x[jb + 3] - at(jb + 3, jb) * x0 - at(jb + 3, jb + 1) * x1 - at(jb + 3, jb + 2) * x2)
                * r[jb + 3];
        x[jb..jb + 4].copy_from_slice(&[x0, x1, x2, x3]);
        let cols = [0, 1, 2, 3].map(|c| &l.col_as_slice(jb + c)[jb + 4..n]);
        sub_axpy4_simd(simd, &mut x[jb + 4..], [x0, x1, x2, x3], cols);
    }
    for j in full..n {
        let xj = x[j] * r[j];
        x[j] = xj;
        axpy_simd(simd, &mut x[j + 1..], -xj, &l.col_as_slice(j)[j + 1..n]);
    }
}

/// The backward half of [`LltSolve`]: `x ← L⁻ᵀ x` (`r[j] = 1 / L_jj`).
#[inline(always)]
fn llt_backward<S: Simd>(simd: S, l: &Mat<f64>, r: &[f64], x: &mut [f64]) {
    let n = x.len();
    let full = n / 4 * 4;
    let at = |i: usize, j: usize| l.col_as_slice(j)[i];
    for j in (full..n).rev() {
        let s = dot_simd(simd, &l.col_as_slice(j)[j + 1..n], &x[j + 1..]);
        x[j] = (x[j] - s) * r[j];
    }
    for jb in (0..full).step_by(4).rev() {
        let cols = [0, 1, 2, 3].map(|c| &l.col_as_slice(jb + c)[jb + 4..n]);
        let s = dot4_simd(simd, cols, &x[jb + 4..]);
        let x3 = (x[jb + 3] - s[3]) * r[jb + 3];
        let x2 = (x[jb + 2] - s[2] - at(jb + 3, jb + 2) * x3) * r[jb + 2];
        let x1 = (x[jb + 1] - s[1] - at(jb + 2, jb + 1) * x2 - at(jb + 3, jb + 1) * x3) * r[jb + 1];
        let x0 = (x[jb] - s[0] - at(jb + 1, jb) * x1 - at(jb + 2, jb) * x2 - at(jb + 3, jb) * x3)
            * r[jb];
        x[jb..jb + 4].copy_from_slice(&[x0, x1, x2, x3]);
    }
}

/// One register tile of the packed batch: rows `r .. r + MR · lanes` of the
/// block's columns `c0 .. c0 + NR`, all queued terms, one fused
/// multiply-add per term and entry, in queue order.
#[inline(always)]
fn tile<S: Simd, const MR: usize, const NR: usize>(
    simd: S,
    block: &mut [f64],
    ld: usize,
    r: usize,
    t: &Terms<'_>,
    c0: usize,
) {
    let w = MR * lanes::<S>();
    let ix = t.row0 + r;
    let mut acc = [[simd.splat_f64s(0.0); MR]; NR];
    for (c, acc) in acc.iter_mut().enumerate() {
        let at = (c0 + c) * ld + r;
        let (h, _) = S::as_simd_f64s(&block[at..at + w]);
        acc.copy_from_slice(&h[..MR]);
    }
    let terms = t.xs.chunks_exact(t.np).zip(t.coef.chunks_exact(BLOCK));
    for (xrow, ck) in terms.take(t.count) {
        let (xh, _) = S::as_simd_f64s(&xrow[ix..ix + w]);
        let xv: [S::f64s; MR] = core::array::from_fn(|i| xh[i]);
        let ck = &ck[c0..c0 + NR];
        for (c, acc) in acc.iter_mut().enumerate() {
            let a = simd.splat_f64s(ck[c]);
            for (acc, xv) in acc.iter_mut().zip(&xv) {
                *acc = simd.mul_add_f64s(a, *xv, *acc);
            }
        }
    }
    for (c, acc) in acc.iter().enumerate() {
        let at = (c0 + c) * ld + r;
        let (h, _) = S::as_mut_simd_f64s(&mut block[at..at + w]);
        h[..MR].copy_from_slice(acc);
    }
}

/// The queued terms as the kernel sees them, for one block.
struct Terms<'a> {
    /// Queued vectors `x_k`, `count` rows of `np`.
    xs: &'a [f64],
    /// This block's coefficients: `BATCH` rows of `BLOCK`.
    coef: &'a [f64],
    count: usize,
    np: usize,
    /// The block's first row (and column).
    row0: usize,
}

/// Columns `c0 .. c0 + NR` of a block, every row, in tiles.
#[inline(always)]
fn block_columns<S: Simd, const NR: usize>(
    simd: S,
    block: &mut [f64],
    ld: usize,
    t: &Terms<'_>,
    c0: usize,
) {
    let lanes = lanes::<S>();
    let nv = ld / lanes;
    let mut v = 0;
    while v + 3 <= nv {
        tile::<S, 3, NR>(simd, block, ld, v * lanes, t, c0);
        v += 3;
    }
    while v < nv {
        tile::<S, 1, NR>(simd, block, ld, v * lanes, t, c0);
        v += 1;
    }
    // Rows left over when the SIMD width does not divide BLOCK (not on
    // x86): the same operations, one scalar at a time.
    for r in nv * lanes..ld {
        for c in c0..c0 + NR {
            let mut y = block[c * ld + r];
            let terms = t.xs.chunks_exact(t.np).zip(t.coef.chunks_exact(BLOCK));
            for (xrow, ck) in terms.take(t.count) {
                y = ck[c].mul_add(xrow[t.row0 + r], y);
            }
            block[c * ld + r] = y;
        }
    }
}

/// `S += Σ_k σ_k x_k x_kᵀ` on [`super::PackedSym`]'s storage, block by
/// block, in register tiles (`3 x 8` vectors with AVX-512, `3 x 4` with
/// AVX2).
pub(crate) struct PackedBatch<'a> {
    /// The storage.
    pub(crate) data: &'a mut [f64],
    /// The matrix's order and its padded row count (see [`super::PackedSym`]).
    pub(crate) n: usize,
    pub(crate) np: usize,
    /// The queued `x_k`, `count` rows of `np`.
    pub(crate) xs: &'a [f64],
    /// Their coefficients by block (see [`super::PackedSym`]).
    pub(crate) coef: &'a [f64],
    /// The number of queued terms.
    pub(crate) count: usize,
}

impl WithSimd for PackedBatch<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let (n, np) = (self.n, self.np);
        let wide = lanes::<S>() >= BLOCK;
        let mut rest = self.data;
        let blocks = (0..n)
            .step_by(BLOCK)
            .zip(self.coef.chunks_exact(BATCH * BLOCK));
        for (row0, coef) in blocks {
            let cols = BLOCK.min(n - row0);
            let ld = np - row0;
            let (block, tail) = core::mem::take(&mut rest).split_at_mut(cols * ld);
            rest = tail;
            let t = Terms {
                xs: self.xs,
                coef,
                count: self.count,
                np,
                row0,
            };
            let mut c = 0;
            if wide && cols == BLOCK {
                block_columns::<S, 8>(simd, block, ld, &t, 0);
                c = BLOCK;
            }
            while c + 4 <= cols {
                block_columns::<S, 4>(simd, block, ld, &t, c);
                c += 4;
            }
            while c < cols {
                block_columns::<S, 1>(simd, block, ld, &t, c);
                c += 1;
            }
        }
    }
}

pub(crate) fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    let n = y.len().min(x.len());
    dispatch_narrow(Axpy {
        y: &mut y[..n],
        a,
        x: &x[..n],
    });
}

pub(crate) fn axpy2(y: &mut [f64], a: f64, x: &[f64], b: f64, z: &[f64]) {
    let n = y.len().min(x.len()).min(z.len());
    dispatch_narrow(Axpy2 {
        y: &mut y[..n],
        a,
        x: &x[..n],
        b,
        z: &z[..n],
    });
}

/// The signature of the packed batch kernels (one per SIMD unit).
pub(crate) type PackedBatchFn = fn(PackedBatch<'_>);

pub(crate) fn packed_batch(batch: PackedBatch<'_>) {
    dispatch_wide(batch);
}

/// Forces the scalar unit (tests: the SIMD paths must give the same bits).
#[cfg(test)]
pub(crate) fn packed_batch_scalar(batch: PackedBatch<'_>) {
    Simd::vectorize(pulp::Scalar::new(), batch);
}

/// Forces AVX2/FMA when the CPU has it (tests), else scalar.
#[cfg(test)]
pub(crate) fn packed_batch_narrow(batch: PackedBatch<'_>) {
    dispatch_narrow(batch);
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    dispatch_narrow(Dot(&a[..n], &b[..n]))
}

/// `x ← (L Lᵀ)⁻¹ x`, `L` the lower triangle of `l` (`n x n`, `n = x.len()`).
pub(crate) fn llt_solve(l: &Mat<f64>, inv_diag: &[f64], x: &mut [f64]) {
    dispatch_narrow(LltSolve { l, inv_diag, x });
}

/// `y = A x` (`y` overwritten), `A` symmetric given by the lower triangle
/// of `a` (`n x n`, `n = x.len()`).
pub(crate) fn sym_lower_matvec(a: &Mat<f64>, x: &[f64], y: &mut [f64]) {
    let n = x.len();
    dispatch_narrow(SymLowerMatvec {
        a,
        x,
        y: &mut y[..n],
    });
}
