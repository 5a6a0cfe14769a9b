//! Dense linear algebra shared by the estimators: a packed symmetric matrix with
//! fast rank-one updates, a reusable symmetric eigensolver (faer, single-threaded),
//! the sufficient statistics of a window, and the damped pseudo-inverse that turns
//! a forward Jacobian into an inverse model.
//!
//! Everything here runs with `faer::Par::Seq`: results do not depend on the
//! number of threads, and the estimators never touch faer's global parallelism
//! setting.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor as llt_factor;
use faer::linalg::cholesky::llt::solve as llt_solve;
use faer::linalg::evd::{self, ComputeEigenvectors};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use nalgebra::DMatrix;

use crate::error::JacobianError;
use crate::window::{Sample, SampleWindow};

/// Relative threshold on `sigma_i / sigma_max` below which the Gram route cannot
/// resolve a singular value: an eigenvalue of `XᵀX` is only known to about
/// `eps * lambda_max`, i.e. a singular value of `X` to about `sqrt(eps) * sigma_max`.
pub(crate) const GRAM_RCOND_FLOOR: f64 = 1.5e-8;

/// Rank-one terms queued before they are applied in one blocked pass.
const BATCH: usize = 16;

/// Columns per block of [`PackedSym`]'s layout, and the unit its rows are
/// padded to: a multiple of every SIMD width the kernels use (4 lanes of AVX2,
/// 8 of AVX-512), so no column has a ragged SIMD tail.
const BLOCK: usize = 8;

/// A symmetric `n x n` matrix, stored for fast batched rank-one updates.
///
/// The columns are grouped in blocks of [`BLOCK`]: block `b` holds columns
/// `8b .. min(8b + 8, n)`, each from row `8b` down to row `np - 1`, where
/// `np = ⌈n / 8⌉ · 8` (column-major, leading dimension `np - 8b`). That is the
/// lower triangle, plus the upper entries of the `8 x 8` diagonal blocks (kept
/// bit-equal to their mirror images below the diagonal) and zero padding rows
/// `n .. np`: about `n²/2 + 4.5 n` values. Every column of a block starts at the
/// same aligned row, so a batch of updates is a small dense product per block.
///
/// Rank-one updates `± x xᵀ` are queued (copied, `O(n)`) and applied
/// [`BATCH`] at a time in one register-blocked pass, so the storage is
/// streamed once per batch instead of once per term; [`Self::flush`] applies
/// what is queued, and every read of the values requires a flushed matrix.
///
/// **Rounding.** Every stored entry `(i, j)` is updated by one fused
/// multiply-add per term, in queue order: `s_ij ← fma(σ_k x_k[j], x_k[i], s_ij)`
/// (`σ_k = ±1`). The result therefore does not depend on the SIMD width
/// (scalar, AVX2 and AVX-512 give the same bits), on the tiling, or on where the
/// batches were cut (a refit's early flush changes nothing); and since the exact
/// product `σ x_j x_i` is symmetric in `(i, j)`, the mirrored upper entries stay
/// equal to the lower ones.
#[derive(Debug, Clone)]
pub(crate) struct PackedSym {
    n: usize,
    /// `n` rounded up to a multiple of [`BLOCK`].
    np: usize,
    data: Vec<f64>,
    /// `BATCH` rows of `np`: the queued vectors `x_k`, zero beyond `n`.
    pending: Vec<f64>,
    /// The kernel's coefficients `σ_k x_k[j]`, by block: block `b` holds
    /// `BATCH` rows (one per term) of its `BLOCK` columns, zero beyond `n`,
    /// so a register tile finds each term's coefficients in one cache line.
    coef: Vec<f64>,
    queued: usize,
}

impl PackedSym {
    pub(crate) fn zeros(n: usize) -> Self {
        let np = n.div_ceil(BLOCK) * BLOCK;
        Self {
            n,
            np,
            data: vec![0.0; Self::block_offset(n, np, n.div_ceil(BLOCK))],
            pending: vec![0.0; BATCH * np],
            coef: vec![0.0; BATCH * np],
            queued: 0,
        }
    }

    /// Offset of block `b` in the storage (for `b` up to the block count).
    fn block_offset(n: usize, np: usize, b: usize) -> usize {
        // Blocks before `b` are full (BLOCK columns) except possibly the last
        // one of the matrix, which is only ever the end offset.
        let full = b.min(n / BLOCK);
        let mut off = BLOCK * full * np - BLOCK * BLOCK * full * full.saturating_sub(1) / 2;
        if b > full {
            // The last, partial block.
            off += (n - BLOCK * full) * (np - BLOCK * full);
        }
        off
    }

    /// Storage index of entry `(i, j)`, `i >= 8 ⌊j / 8⌋`.
    #[inline]
    fn index(&self, i: usize, j: usize) -> usize {
        let b = j / BLOCK;
        let r0 = b * BLOCK;
        Self::block_offset(self.n, self.np, b) + (j - r0) * (self.np - r0) + (i - r0)
    }

    /// The stored values (lower triangle, mirrored diagonal-block entries and
    /// zero padding; see the type's docs): the largest magnitude and finiteness
    /// are those of the matrix. The queue must have been flushed.
    pub(crate) fn as_slice(&self) -> &[f64] {
        debug_assert_eq!(self.queued, 0, "read of an unflushed PackedSym");
        &self.data
    }

    pub(crate) fn fill_zero(&mut self) {
        self.data.iter_mut().for_each(|v| *v = 0.0);
        self.queued = 0;
    }

    fn queue(&mut self, x: &[f64], sign: f64) {
        self.stage(x, sign);
        if self.queued == BATCH {
            self.flush();
        }
    }

    /// Queues a term without flushing (the queue must not be full).
    fn stage(&mut self, x: &[f64], sign: f64) {
        debug_assert!(self.queued < BATCH);
        let (n, np) = (self.n, self.np);
        let row = self.queued * np;
        self.pending[row..row + n].copy_from_slice(x);
        let k = self.queued;
        for (b, chunk) in x.chunks(BLOCK).enumerate() {
            let at = (b * BATCH + k) * BLOCK;
            for (dst, v) in self.coef[at..at + chunk.len()].iter_mut().zip(chunk) {
                // Exact: the sign is ±1.
                *dst = sign * v;
            }
        }
        self.queued += 1;
    }

    /// Applies every queued term.
    pub(crate) fn flush(&mut self) {
        self.flush_with(kernels::packed_batch);
    }

    /// [`Self::flush`] with a given kernel (tests force each SIMD unit).
    fn flush_with(&mut self, kernel: kernels::PackedBatchFn) {
        if self.queued == 0 {
            return;
        }
        let (n, np, count) = (self.n, self.np, self.queued);
        kernel(
            &mut self.data,
            n,
            np,
            &self.pending[..count * np],
            &self.coef,
            count,
        );
        self.queued = 0;
    }

    /// `S += x xᵀ`, queued.
    #[inline]
    pub(crate) fn add_outer(&mut self, x: &[f64]) {
        debug_assert_eq!(x.len(), self.n);
        self.queue(x, 1.0);
    }

    /// `S += x xᵀ - z zᵀ`, queued.
    #[inline]
    pub(crate) fn add_sub_outer(&mut self, x: &[f64], z: &[f64]) {
        debug_assert_eq!(x.len(), self.n);
        debug_assert_eq!(z.len(), self.n);
        self.queue(x, 1.0);
        self.queue(z, -1.0);
    }

    /// Writes the lower triangle into `dst` (`n x n`); the upper part is untouched.
    /// The queue must have been flushed.
    pub(crate) fn unpack_lower(&self, dst: &mut Mat<f64>) {
        debug_assert_eq!(self.queued, 0, "read of an unflushed PackedSym");
        let n = self.n;
        for j in 0..n {
            let at = self.index(j, j);
            dst.col_as_slice_mut(j)[j..].copy_from_slice(&self.data[at..at + n - j]);
        }
    }

    /// Stores the lower triangle of `src` (and its mirror images in the
    /// diagonal blocks), dropping anything queued.
    pub(crate) fn pack_lower(&mut self, src: &Mat<f64>) {
        self.queued = 0;
        let n = self.n;
        for j in 0..n {
            let r0 = (j / BLOCK) * BLOCK;
            let at = self.index(r0, j);
            let col = &mut self.data[at..at + self.np - r0];
            for (i, dst) in col.iter_mut().enumerate().take(j - r0) {
                *dst = src[(j, r0 + i)];
            }
            col[j - r0..n - r0].copy_from_slice(&src.col_as_slice(j)[j..]);
        }
    }

    /// Entry `(i, j)` of the full symmetric matrix.
    #[cfg(test)]
    pub(crate) fn get(&self, i: usize, j: usize) -> f64 {
        debug_assert_eq!(self.queued, 0);
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        self.data[self.index(i, j)]
    }

    /// The stored upper entry `(i, j)`, `8 ⌊j / 8⌋ <= i < j`, of a diagonal
    /// block (the mirror image of `(j, i)`).
    #[cfg(test)]
    fn get_mirror(&self, i: usize, j: usize) -> f64 {
        debug_assert!(i < j && i >= (j / BLOCK) * BLOCK);
        self.data[self.index(i, j)]
    }
}

/// The SIMD kernels, dispatched at run time through `pulp` (the safe dispatcher
/// faer itself uses), so the default `x86-64` build still gets wide fused
/// multiply-adds.
///
/// Two dispatch policies:
/// - the packed rank-one batch ([`packed_batch`]) takes the widest unit
///   (AVX-512 where the CPU has it, else AVX2/FMA, else scalar); its per-entry
///   operation order does not depend on the width, so all three give the same
///   bits;
/// - the vector kernels (`axpy`, `axpy2`, `dot`, the symmetric product) use
///   AVX2/FMA or scalar code: their reduction order depends on the width, and
///   keeping them at 4 lanes keeps every other estimator's results what they
///   were before the AVX-512 path existed.
mod kernels {
    use super::{BATCH, BLOCK};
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
            let (l, r, x) = (self.l, self.inv_diag, self.x);
            let n = x.len();
            let full = n / 4 * 4;
            let at = |i: usize, j: usize| l.col_as_slice(j)[i];
            // Forward: L y = x.
            for jb in (0..full).step_by(4) {
                let x0 = x[jb] * r[jb];
                let x1 = (x[jb + 1] - at(jb + 1, jb) * x0) * r[jb + 1];
                let x2 = (x[jb + 2] - at(jb + 2, jb) * x0 - at(jb + 2, jb + 1) * x1) * r[jb + 2];
                let x3 = (x[jb + 3]
                    - at(jb + 3, jb) * x0
                    - at(jb + 3, jb + 1) * x1
                    - at(jb + 3, jb + 2) * x2)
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
            // Backward: Lᵀ z = y.
            for j in (full..n).rev() {
                let s = dot_simd(simd, &l.col_as_slice(j)[j + 1..n], &x[j + 1..]);
                x[j] = (x[j] - s) * r[j];
            }
            for jb in (0..full).step_by(4).rev() {
                let cols = [0, 1, 2, 3].map(|c| &l.col_as_slice(jb + c)[jb + 4..n]);
                let s = dot4_simd(simd, cols, &x[jb + 4..]);
                let x3 = (x[jb + 3] - s[3]) * r[jb + 3];
                let x2 = (x[jb + 2] - s[2] - at(jb + 3, jb + 2) * x3) * r[jb + 2];
                let x1 = (x[jb + 1] - s[1] - at(jb + 2, jb + 1) * x2 - at(jb + 3, jb + 1) * x3)
                    * r[jb + 1];
                let x0 = (x[jb]
                    - s[0]
                    - at(jb + 1, jb) * x1
                    - at(jb + 2, jb) * x2
                    - at(jb + 3, jb) * x3)
                    * r[jb];
                x[jb..jb + 4].copy_from_slice(&[x0, x1, x2, x3]);
            }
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
    struct PackedBatch<'a> {
        data: &'a mut [f64],
        n: usize,
        np: usize,
        /// The queued `x_k`, `count` rows of `np`.
        xs: &'a [f64],
        /// Their coefficients by block (see [`super::PackedSym`]).
        coef: &'a [f64],
        count: usize,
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

    /// The signature of the packed batch kernels: storage, `n`, `np`, the
    /// queued vectors, their coefficients by block, the number of terms.
    pub(crate) type PackedBatchFn = fn(&mut [f64], usize, usize, &[f64], &[f64], usize);

    pub(crate) fn packed_batch(
        data: &mut [f64],
        n: usize,
        np: usize,
        xs: &[f64],
        coef: &[f64],
        count: usize,
    ) {
        dispatch_wide(PackedBatch {
            data,
            n,
            np,
            xs,
            coef,
            count,
        });
    }

    /// Forces the scalar unit (tests: the SIMD paths must give the same bits).
    #[cfg(test)]
    pub(crate) fn packed_batch_scalar(
        data: &mut [f64],
        n: usize,
        np: usize,
        xs: &[f64],
        coef: &[f64],
        count: usize,
    ) {
        Simd::vectorize(
            pulp::Scalar::new(),
            PackedBatch {
                data,
                n,
                np,
                xs,
                coef,
                count,
            },
        );
    }

    /// Forces AVX2/FMA when the CPU has it (tests), else scalar.
    #[cfg(test)]
    pub(crate) fn packed_batch_narrow(
        data: &mut [f64],
        n: usize,
        np: usize,
        xs: &[f64],
        coef: &[f64],
        count: usize,
    ) {
        dispatch_narrow(PackedBatch {
            data,
            n,
            np,
            xs,
            coef,
            count,
        });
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
}

/// `y += a x` (over the common length).
#[inline]
pub(crate) fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    kernels::axpy(y, a, x);
}

/// `y += a x + b z` (over the common length).
#[inline]
fn axpy2(y: &mut [f64], a: f64, x: &[f64], b: f64, z: &[f64]) {
    kernels::axpy2(y, a, x, b, z);
}

/// `x ← (L Lᵀ)⁻¹ x` for the Cholesky factor `L` in the lower triangle of `l`
/// (from [`SymEig::cholesky_factor`]; `n x n`, `n = x.len()`), given
/// `inv_diag[j] = 1 / L_jj`.
#[inline]
pub(crate) fn llt_solve_in_place(l: &Mat<f64>, inv_diag: &[f64], x: &mut [f64]) {
    kernels::llt_solve(l, inv_diag, x);
}

/// `y = A x` (`y` overwritten) for the symmetric `A` whose lower triangle is in
/// `a` (`n x n`, `n = x.len()`).
#[inline]
pub(crate) fn sym_lower_matvec(a: &Mat<f64>, x: &[f64], y: &mut [f64]) {
    kernels::sym_lower_matvec(a, x, y);
}

/// Matrices up to this size use the Jacobi solver, larger ones faer's.
const JACOBI_MAX: usize = 16;

/// A reusable workspace for the eigendecomposition of a symmetric `n x n` matrix.
pub(crate) struct SymEig {
    n: usize,
    /// Eigenvectors, one per column, in the order of [`Self::values`].
    pub(crate) vectors: Mat<f64>,
    values: Diag<f64>,
    buffer: MemBuffer,
    /// Scratch for the eigenvalues-only solve and the Cholesky factorisation.
    values_buffer: MemBuffer,
    /// Sweeps the last Jacobi solve took (diagnostics and tests).
    sweeps: usize,
}

impl std::fmt::Debug for SymEig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SymEig")
            .field("n", &self.n)
            .finish_non_exhaustive()
    }
}

impl SymEig {
    pub(crate) fn new(n: usize) -> Self {
        let req = evd::self_adjoint_evd_scratch::<f64>(
            n,
            ComputeEigenvectors::Yes,
            Par::Seq,
            Default::default(),
        );
        Self {
            n,
            vectors: Mat::zeros(n, n),
            values: Diag::zeros(n),
            buffer: MemBuffer::new(req),
            values_buffer: MemBuffer::new(StackReq::any_of(&[
                evd::self_adjoint_evd_scratch::<f64>(
                    n,
                    ComputeEigenvectors::No,
                    Par::Seq,
                    Default::default(),
                ),
                llt_factor::cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default()),
                llt_solve::solve_in_place_scratch::<f64>(n, n, Par::Seq),
            ])),
            sweeps: 0,
        }
    }

    /// Decomposes the symmetric matrix whose lower triangle is in `a`.
    /// Eigenvalues come out in nondecreasing order.
    pub(crate) fn compute(
        &mut self,
        a: MatRef<'_, f64>,
        stage: &'static str,
    ) -> Result<(), JacobianError> {
        debug_assert_eq!(a.nrows(), self.n);
        if self.n <= JACOBI_MAX {
            return self.jacobi(a, stage);
        }
        let result = evd::self_adjoint_evd(
            a,
            self.values.as_mut(),
            Some(self.vectors.as_mut()),
            Par::Seq,
            MemStack::new(&mut self.buffer),
            Default::default(),
        );
        self.check_evd(result, stage)
    }

    /// The eigenvalues only (the vectors are left stale), for the large Gram
    /// matrices where the vectors cost most of the time. Reads the lower triangle.
    pub(crate) fn compute_values(
        &mut self,
        a: MatRef<'_, f64>,
        stage: &'static str,
    ) -> Result<(), JacobianError> {
        if self.n <= JACOBI_MAX {
            return self.compute(a, stage);
        }
        let result = evd::self_adjoint_evd(
            a,
            self.values.as_mut(),
            None,
            Par::Seq,
            MemStack::new(&mut self.values_buffer),
            Default::default(),
        );
        self.check_evd(result, stage)
    }

    /// The outcome of faer's eigensolver, and every eigenvalue finite.
    fn check_evd<E: std::fmt::Debug>(
        &self,
        result: Result<(), E>,
        stage: &'static str,
    ) -> Result<(), JacobianError> {
        result.map_err(|e| JacobianError::Numerical {
            stage,
            detail: format!("symmetric eigensolver failed: {e:?}"),
        })?;
        if (0..self.n).any(|i| !self.value(i).is_finite()) {
            return Err(JacobianError::Numerical {
                stage,
                detail: "non-finite eigenvalue".into(),
            });
        }
        Ok(())
    }

    /// Solves `S Z = B` in place of `b` (`n x k`) by Cholesky, factorising the
    /// lower triangle of `s` in place. `None` if `s` is not numerically positive
    /// definite (then `s` is clobbered and `b` unspecified).
    pub(crate) fn cholesky_solve(&mut self, s: &mut Mat<f64>, b: &mut Mat<f64>) -> Option<()> {
        llt_factor::cholesky_in_place(
            s.as_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut self.values_buffer),
            Default::default(),
        )
        .ok()?;
        llt_solve::solve_in_place(
            s.as_ref(),
            b.as_mut(),
            Par::Seq,
            MemStack::new(&mut self.values_buffer),
        );
        Some(())
    }

    /// Factorises the lower triangle of `s` in place (`s = L Lᵀ`, `L` in the
    /// lower triangle). `None` if `s` is not numerically positive definite
    /// (then `s` is clobbered).
    pub(crate) fn cholesky_factor(&mut self, s: &mut Mat<f64>) -> Option<()> {
        llt_factor::cholesky_in_place(
            s.as_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut self.values_buffer),
            Default::default(),
        )
        .ok()?;
        Some(())
    }

    /// Cyclic Jacobi for the small `m x m` Gram matrices of the forward models:
    /// far cheaper than a general solver's set-up at this size, deterministic and
    /// accurate to `eps ||A||`. Reads the lower triangle of `a`.
    fn jacobi(&mut self, a: MatRef<'_, f64>, stage: &'static str) -> Result<(), JacobianError> {
        let n = self.n;
        let mut w = [0.0f64; JACOBI_MAX * JACOBI_MAX];
        let mut v = [0.0f64; JACOBI_MAX * JACOBI_MAX];
        let mut frob = 0.0;
        for j in 0..n {
            for i in j..n {
                let x = a[(i, j)];
                if !x.is_finite() {
                    return Err(JacobianError::Numerical {
                        stage,
                        detail: format!("non-finite matrix entry {x}"),
                    });
                }
                w[i * n + j] = x;
                w[j * n + i] = x;
                frob += if i == j { x * x } else { 2.0 * x * x };
            }
            v[j * n + j] = 1.0;
        }
        // Rotate (p, q) unless |a_pq| is negligible against the diagonal
        // (relative accuracy, Demmel and Veselić) or against the whole matrix;
        // converged when a sweep rotates nothing.
        let negligible = f64::EPSILON * f64::EPSILON * frob.sqrt();
        let mut converged = false;
        for _sweep in 0..60 {
            let mut rotated = false;
            for p in 0..n {
                for q in (p + 1)..n {
                    let apq = w[p * n + q];
                    let (app, aqq) = (w[p * n + p], w[q * n + q]);
                    if apq.abs() <= negligible
                        || apq.abs() <= f64::EPSILON * (app.abs() * aqq.abs()).sqrt()
                    {
                        continue;
                    }
                    rotated = true;
                    let theta = (aqq - app) / (2.0 * apq);
                    let t = if theta.abs() > 1e150 {
                        0.5 / theta
                    } else {
                        theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                    };
                    let c = 1.0 / (t * t + 1.0).sqrt();
                    let s = t * c;
                    for k in 0..n {
                        let (wkp, wkq) = (w[k * n + p], w[k * n + q]);
                        w[k * n + p] = c * wkp - s * wkq;
                        w[k * n + q] = s * wkp + c * wkq;
                    }
                    for k in 0..n {
                        let (wpk, wqk) = (w[p * n + k], w[q * n + k]);
                        w[p * n + k] = c * wpk - s * wqk;
                        w[q * n + k] = s * wpk + c * wqk;
                    }
                    w[p * n + q] = 0.0;
                    w[q * n + p] = 0.0;
                    for k in 0..n {
                        let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                        v[k * n + p] = c * vkp - s * vkq;
                        v[k * n + q] = s * vkp + c * vkq;
                    }
                }
            }
            if !rotated {
                converged = true;
                self.sweeps = _sweep;
                break;
            }
        }
        if !converged {
            return Err(JacobianError::Numerical {
                stage,
                detail: "Jacobi eigensolver did not converge in 60 sweeps".into(),
            });
        }
        // Sort ascending (insertion sort on indices; n is small).
        let mut order = [0usize; JACOBI_MAX];
        for (i, o) in order.iter_mut().enumerate().take(n) {
            *o = i;
        }
        for i in 1..n {
            let mut j = i;
            while j > 0 && w[order[j - 1] * n + order[j - 1]] > w[order[j] * n + order[j]] {
                order.swap(j - 1, j);
                j -= 1;
            }
        }
        let mut values = self.values.column_vector_mut();
        for (dst, &src) in order.iter().take(n).enumerate() {
            values[dst] = w[src * n + src];
            for k in 0..n {
                self.vectors[(k, dst)] = v[k * n + src];
            }
        }
        Ok(())
    }

    /// Eigenvalue `i` (nondecreasing in `i`).
    pub(crate) fn value(&self, i: usize) -> f64 {
        self.values.column_vector()[i]
    }

    pub(crate) fn n(&self) -> usize {
        self.n
    }
}

/// Most steps a [`Lanczos`] run takes.
const LANCZOS_MAX_STEPS: usize = 64;

/// Largest-eigenvalue estimates of symmetric positive definite operators by the
/// Lanczos method with full reorthogonalisation, from a fixed pseudo-random
/// start vector (so the result is deterministic). A reusable workspace.
///
/// The estimate is the largest Ritz value, which in exact arithmetic never
/// exceeds the largest eigenvalue and converges to it from below; a run stops
/// when it changes by at most `tol` (relative) from one step to the next, when
/// the Krylov space is invariant, or after [`LANCZOS_MAX_STEPS`] steps.
#[derive(Debug)]
pub(crate) struct Lanczos {
    n: usize,
    /// The Lanczos vectors, one per column.
    q: Mat<f64>,
    w: Vec<f64>,
    alpha: Vec<f64>,
    beta: Vec<f64>,
    /// Steps the last run took (diagnostics and tests).
    pub(crate) steps: usize,
}

impl Lanczos {
    pub(crate) fn new(n: usize) -> Self {
        let k = LANCZOS_MAX_STEPS.min(n);
        Self {
            n,
            q: Mat::zeros(n, k + 1),
            w: vec![0.0; n],
            alpha: vec![0.0; k],
            beta: vec![0.0; k],
            steps: 0,
        }
    }

    /// The largest eigenvalue of the operator `apply` (`apply(x, y)` writes
    /// `y = A x`), estimated to a relative step change of `tol`. `None` if the
    /// operator gave a non-finite value or the estimate is not positive.
    pub(crate) fn largest(
        &mut self,
        tol: f64,
        mut apply: impl FnMut(&[f64], &mut [f64]),
    ) -> Option<f64> {
        let n = self.n;
        let kmax = LANCZOS_MAX_STEPS.min(n);
        // Start: splitmix64 values in [-1, 1), normalised.
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        {
            let q0 = self.q.col_as_slice_mut(0);
            for v in q0.iter_mut() {
                state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
                let mut z = state;
                z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
                z ^= z >> 31;
                *v = (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0;
            }
            let norm = norm2(q0);
            q0.iter_mut().for_each(|v| *v /= norm);
        }
        let mut theta = 0.0;
        let mut previous = 0.0;
        self.steps = 0;
        for k in 0..kmax {
            apply(self.q.col_as_slice(k), &mut self.w);
            if self.w.iter().any(|v| !v.is_finite()) {
                return None;
            }
            let w = &mut self.w;
            let a = dot(self.q.col_as_slice(k), w);
            self.alpha[k] = a;
            axpy(w, -a, self.q.col_as_slice(k));
            if k > 0 {
                axpy(w, -self.beta[k - 1], self.q.col_as_slice(k - 1));
            }
            // Full reorthogonalisation against every Lanczos vector so far.
            for i in 0..=k {
                let qi = self.q.col_as_slice(i);
                let c = dot(qi, w);
                axpy(w, -c, qi);
            }
            let b = norm2(w);
            self.beta[k] = b;
            theta = tridiagonal_largest(&self.alpha[..=k], &self.beta[..k]);
            self.steps = k + 1;
            if !theta.is_finite() {
                return None;
            }
            if k > 0 && (theta - previous).abs() <= tol * theta.abs() {
                break;
            }
            if b <= n as f64 * f64::EPSILON * theta.abs() || k + 1 == kmax {
                break;
            }
            let next = self.q.col_as_slice_mut(k + 1);
            for (dst, v) in next.iter_mut().zip(&self.w) {
                *dst = v / b;
            }
            previous = theta;
        }
        (theta > 0.0).then_some(theta)
    }
}

/// The Euclidean norm of `x`, scaled so that it neither overflows nor
/// underflows for any finite input (NaN if an entry is not finite).
pub(crate) fn norm2(x: &[f64]) -> f64 {
    let big = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if big == 0.0 || !big.is_finite() || x.iter().any(|v| v.is_nan()) {
        return if big == 0.0 { 0.0 } else { f64::NAN };
    }
    let inv = 1.0 / big;
    let sum = x.iter().fold(0.0, |s, v| {
        let t = v * inv;
        t.mul_add(t, s)
    });
    big * sum.sqrt()
}

/// Largest eigenvalue of the symmetric tridiagonal matrix with diagonal `a`
/// and off-diagonal `b` (`b.len() = a.len() - 1`), by bisection on Sturm
/// counts inside the Gershgorin interval, to about machine precision.
fn tridiagonal_largest(a: &[f64], b: &[f64]) -> f64 {
    let m = a.len();
    if m == 1 {
        return a[0];
    }
    // Work on T / scale, so that the squares below neither overflow nor
    // underflow whatever the operator's magnitude.
    let scale = a.iter().chain(b).fold(0.0f64, |s, v| s.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return if scale == 0.0 { 0.0 } else { f64::NAN };
    }
    let a: Vec<f64> = a.iter().map(|v| v / scale).collect();
    let b: Vec<f64> = b.iter().map(|v| v / scale).collect();
    scale * tridiagonal_largest_scaled(&a, &b)
}

/// [`tridiagonal_largest`] for entries of magnitude at most 1.
fn tridiagonal_largest_scaled(a: &[f64], b: &[f64]) -> f64 {
    let m = a.len();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut bmax2 = 0.0f64;
    for i in 0..m {
        let r = if i > 0 { b[i - 1].abs() } else { 0.0 } + if i + 1 < m { b[i].abs() } else { 0.0 };
        lo = lo.min(a[i] - r);
        hi = hi.max(a[i] + r);
        if i + 1 < m {
            bmax2 = bmax2.max(b[i] * b[i]);
        }
    }
    let pivmin = f64::MIN_POSITIVE * bmax2.max(1.0);
    // Number of eigenvalues below x (negative pivots of T - x I = L D Lᵀ).
    let below = |x: f64| -> usize {
        let mut count = 0;
        let mut d = 1.0;
        for i in 0..m {
            d = if i == 0 {
                a[0] - x
            } else {
                a[i] - x - b[i - 1] * b[i - 1] / d
            };
            if d.abs() < pivmin {
                d = -pivmin;
            }
            if d < 0.0 {
                count += 1;
            }
        }
        count
    };
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi || hi - lo <= 2.0 * f64::EPSILON * hi.abs().max(lo.abs()) {
            break;
        }
        if below(mid) == m {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Rank and condition of a Gram matrix from its eigenvalues: keeps the eigenvalues
/// above `rcond² λ_max` (i.e. singular values above `rcond σ_max`). Returns
/// `(first kept index, rank, condition number in singular values)`.
pub(crate) fn gram_rank(eig: &SymEig, rcond: f64) -> (usize, usize, f64) {
    gram_rank_floor(eig, rcond, 0.0)
}

/// As [`gram_rank`], with the cut raised to at least `floor` (the rounding
/// floor of the statistics the Gram matrix came from).
pub(crate) fn gram_rank_floor(eig: &SymEig, rcond: f64, floor: f64) -> (usize, usize, f64) {
    let n = eig.n();
    let lmax = eig.value(n - 1);
    if lmax.is_nan() || lmax <= floor || lmax <= 0.0 {
        return (n, 0, f64::INFINITY);
    }
    let cut = (rcond * rcond * lmax).max(floor);
    let first = (0..n).find(|&i| eig.value(i) > cut).unwrap_or(n);
    let rank = n - first;
    let lmin = eig.value(first);
    let cond = (lmax / lmin).sqrt();
    (first, rank, cond)
}

/// Condition number of the whole Gram spectrum in singular values (may be infinite).
pub(crate) fn gram_condition(eig: &SymEig) -> f64 {
    let n = eig.n();
    let lmax = eig.value(n - 1);
    let lmin = eig.value(0);
    if lmax > 0.0 && lmin > 0.0 {
        (lmax / lmin).sqrt()
    } else {
        f64::INFINITY
    }
}

/// Sufficient statistics of a set of samples `(y = dr, x = dc)`, unscaled:
/// `XᵀX` (packed, optional), `XᵀY` (`d x m`, column-major), `YᵀY` (`m x m`),
/// `Σ ||x||²` and the count.
#[derive(Debug, Clone)]
pub(crate) struct Moments {
    m: usize,
    d: usize,
    pub(crate) xtx: Option<PackedSym>,
    /// Column `k` (length `d`) is `Σ_i y_ik x_i`.
    pub(crate) xty: Vec<f64>,
    /// Row-major `m x m`.
    pub(crate) yty: Vec<f64>,
    pub(crate) xx: f64,
    pub(crate) n: usize,
    /// Observes since creation or reset (compared with the window's push count).
    pub(crate) observed: u64,
    /// Observes since the last rebuild from the raw window.
    pub(crate) since_rebuild: u64,
    /// Largest `Σ||x||²` and `trace(YᵀY)` held since the last rebuild: the
    /// magnitude that sets the rounding error of the running sums.
    peak_xx: f64,
    peak_yy: f64,
}

/// A rebuild is forced when the content has shrunk below this fraction of its
/// peak since the last rebuild: the downdates' rounding error (relative to the
/// peak) would then be amplified by the inverse of this factor.
const SHRINK_REBUILD: f64 = 1e-4;

impl Moments {
    pub(crate) fn new(m: usize, d: usize, with_xtx: bool) -> Self {
        Self {
            m,
            d,
            xtx: with_xtx.then(|| PackedSym::zeros(d)),
            xty: vec![0.0; d * m],
            yty: vec![0.0; m * m],
            xx: 0.0,
            n: 0,
            observed: 0,
            since_rebuild: 0,
            peak_xx: 0.0,
            peak_yy: 0.0,
        }
    }

    fn yy(&self) -> f64 {
        (0..self.m).map(|k| self.yty[k * self.m + k]).sum()
    }

    /// Whether the statistics must be rebuilt from `window` before a refit: out
    /// of step with it, due by the schedule, non-finite, or shrunk so much that
    /// the downdates' cancellation error dominates.
    pub(crate) fn needs_rebuild(&self, window: &SampleWindow, recompute_every: u64) -> bool {
        !self.in_step_with(window)
            || self.since_rebuild >= recompute_every
            || !self.all_finite()
            || self.xx < SHRINK_REBUILD * self.peak_xx
            || self.yy() < SHRINK_REBUILD * self.peak_yy
    }

    /// Rounding floor of an eigenvalue of the running `XᵀX`: about
    /// `eps sqrt(1 + K) peak` after `K` updates since the last rebuild (a random
    /// walk of per-update roundings at the largest magnitude held).
    pub(crate) fn floor_xx(&self) -> f64 {
        f64::EPSILON * (1.0 + self.since_rebuild as f64).sqrt() * self.peak_xx
    }

    /// The same for `YᵀY`.
    pub(crate) fn floor_yy(&self) -> f64 {
        f64::EPSILON * (1.0 + self.since_rebuild as f64).sqrt() * self.peak_yy
    }

    pub(crate) fn reset(&mut self) {
        if let Some(p) = &mut self.xtx {
            p.fill_zero();
        }
        self.xty.iter_mut().for_each(|v| *v = 0.0);
        self.yty.iter_mut().for_each(|v| *v = 0.0);
        self.xx = 0.0;
        self.n = 0;
        self.observed = 0;
        self.since_rebuild = 0;
        self.peak_xx = 0.0;
        self.peak_yy = 0.0;
    }

    /// Adds `pushed` and removes `evicted`. Inputs must already be validated.
    #[inline]
    pub(crate) fn update(&mut self, pushed: Sample<'_>, evicted: Option<Sample<'_>>) {
        let (m, d) = (self.m, self.d);
        let (y, x) = (pushed.dr, pushed.dc);
        match evicted {
            None => {
                if let Some(p) = &mut self.xtx {
                    p.add_outer(x);
                }
                for k in 0..m {
                    axpy(&mut self.xty[k * d..(k + 1) * d], y[k], x);
                    for l in 0..m {
                        self.yty[k * m + l] += y[k] * y[l];
                    }
                }
                self.xx += dot(x, x);
                self.n += 1;
            }
            Some(old) => {
                let (yo, xo) = (old.dr, old.dc);
                if let Some(p) = &mut self.xtx {
                    p.add_sub_outer(x, xo);
                }
                for k in 0..m {
                    axpy2(&mut self.xty[k * d..(k + 1) * d], y[k], x, -yo[k], xo);
                    for l in 0..m {
                        self.yty[k * m + l] += y[k] * y[l] - yo[k] * yo[l];
                    }
                }
                self.xx += dot(x, x) - dot(xo, xo);
            }
        }
        self.observed += 1;
        self.since_rebuild += 1;
        self.peak_xx = self.peak_xx.max(self.xx);
        let yy = self.yy();
        self.peak_yy = self.peak_yy.max(yy);
    }

    /// Recomputes every statistic from the raw window (blocked products, faer,
    /// single-threaded). `scratch` is a `d x d` matrix used for `XᵀX`.
    pub(crate) fn rebuild(&mut self, window: &SampleWindow, scratch: Option<&mut Mat<f64>>) {
        let (m, d) = (self.m, self.d);
        let mut xty = Mat::<f64>::zeros(d, m);
        let mut yty = Mat::<f64>::zeros(m, m);
        let mut xx = 0.0;
        let mut scratch = scratch;
        if let Some(s) = scratch.as_deref_mut() {
            s.fill(0.0);
        }
        for (dr, dc) in window.as_blocks() {
            let nb = dr.len() / m;
            if nb == 0 {
                continue;
            }
            let x = MatRef::from_row_major_slice(dc, nb, d);
            let y = MatRef::from_row_major_slice(dr, nb, m);
            matmul(xty.as_mut(), Accum::Add, x.transpose(), y, 1.0, Par::Seq);
            matmul(yty.as_mut(), Accum::Add, y.transpose(), y, 1.0, Par::Seq);
            if let (Some(_), Some(s)) = (&self.xtx, scratch.as_deref_mut()) {
                matmul(s.as_mut(), Accum::Add, x.transpose(), x, 1.0, Par::Seq);
            }
            xx += dot(dc, dc);
        }
        if let (Some(p), Some(s)) = (&mut self.xtx, scratch) {
            p.pack_lower(s);
        }
        for k in 0..m {
            self.xty[k * d..(k + 1) * d].copy_from_slice(xty.col_as_slice(k));
            for l in 0..m {
                // Symmetrise exactly.
                let v = 0.5 * (yty[(k, l)] + yty[(l, k)]);
                self.yty[k * m + l] = v;
            }
        }
        self.xx = xx;
        self.n = window.len();
        self.observed = window.pushes();
        self.since_rebuild = 0;
        self.peak_xx = xx;
        self.peak_yy = self.yy();
    }

    /// Makes the statistics ready for a refit of `stage`: rebuilt from `window` when
    /// [`Self::needs_rebuild`] says so (`scratch` as in [`Self::rebuild`]), then
    /// checked finite and from at least `min_samples` samples. `XᵀX` must have
    /// been flushed. Returns whether they were rebuilt.
    pub(crate) fn prepare(
        &mut self,
        window: &SampleWindow,
        recompute_every: u64,
        scratch: Option<&mut Mat<f64>>,
        stage: &'static str,
        min_samples: usize,
    ) -> Result<bool, JacobianError> {
        let rebuilt = self.needs_rebuild(window, recompute_every);
        if rebuilt {
            self.rebuild(window, scratch);
        }
        if !self.all_finite() {
            return Err(JacobianError::Numerical {
                stage,
                detail: "non-finite sufficient statistics (sample values overflow)".into(),
            });
        }
        if self.n < min_samples {
            return Err(JacobianError::TooFewSamples {
                have: self.n,
                need: min_samples,
            });
        }
        Ok(rebuilt)
    }

    /// Whether the statistics describe `window`'s samples (same count and same
    /// number of pushes seen).
    pub(crate) fn in_step_with(&self, window: &SampleWindow) -> bool {
        self.n == window.len() && self.observed == window.pushes()
    }

    /// Applies the queued rank-one terms of `XᵀX`.
    pub(crate) fn flush(&mut self) {
        if let Some(p) = &mut self.xtx {
            p.flush();
        }
    }

    /// Whether every statistic is finite; `XᵀX` must have been flushed.
    pub(crate) fn all_finite(&self) -> bool {
        self.xx.is_finite()
            && self.xty.iter().all(|v| v.is_finite())
            && self.yty.iter().all(|v| v.is_finite())
            && self
                .xtx
                .as_ref()
                .is_none_or(|p| p.as_slice().iter().all(|v| v.is_finite()))
    }

    /// Largest absolute difference between `self` and `other`, divided by the
    /// largest absolute entry of `other` (per statistic, the maximum over them).
    pub(crate) fn relative_difference(&self, other: &Moments) -> f64 {
        fn rel(a: &[f64], b: &[f64]) -> f64 {
            let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            let diff = a
                .iter()
                .zip(b)
                .fold(0.0f64, |s, (x, y)| s.max((x - y).abs()));
            if scale > 0.0 { diff / scale } else { diff }
        }
        let mut r = rel(&self.xty, &other.xty)
            .max(rel(&self.yty, &other.yty))
            .max(rel(&[self.xx], &[other.xx]));
        if let (Some(a), Some(b)) = (&self.xtx, &other.xtx) {
            r = r.max(rel(a.as_slice(), b.as_slice()));
        }
        r
    }
}

/// `aᵀ b` (over the common length).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    kernels::dot(a, b)
}

/// Checks that `window` was built for `(m, d)`.
pub(crate) fn check_window(window: &SampleWindow, m: usize, d: usize) -> Result<(), JacobianError> {
    if window.m() != m {
        return Err(JacobianError::DimensionMismatch {
            field: "window.m",
            expected: m,
            got: window.m(),
        });
    }
    if window.d() != d {
        return Err(JacobianError::DimensionMismatch {
            field: "window.d",
            expected: d,
            got: window.d(),
        });
    }
    Ok(())
}

/// Solves the forward least-squares problem from `YᵀY` and `XᵀY` (unscaled, as in
/// [`Moments`]) in scaled coordinates `y_s = y ./ s`, and writes the unscaled
/// forward Jacobian `A = A_s diag(1/s)` (`d x m`) into `a_out`.
///
/// `A_sᵀ = (Y_sᵀY_s)⁻¹ Y_sᵀX`. The data must determine every column: the rank of
/// `Y_s` (singular values above `rcond σ_max`) must be `m`. Returns
/// `(rank, condition of Y_s, residual sum of squares ||X - Y Aᵀ||²)`; `xx` is
/// `Σ||x||²`.
pub(crate) fn forward_from_moments(
    yty: &[f64],
    xty: &[f64],
    xx: f64,
    scales: &[f64],
    rcond: f64,
    floor_yy: f64,
    eig: &mut SymEig,
    a_out: &mut DMatrix<f64>,
) -> Result<(usize, f64, f64), JacobianError> {
    let m = scales.len();
    let d = xty.len() / m;
    let mut g = Mat::<f64>::zeros(m, m);
    for k in 0..m {
        for l in 0..m {
            g[(k, l)] = yty[k * m + l] / (scales[k] * scales[l]);
        }
    }
    eig.compute(g.as_ref(), "forward least squares: eigen of YᵀY")?;
    // The floor is in unscaled units; the smallest scale bounds it in scaled ones.
    let smin = scales.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let (first, rank, cond) = gram_rank_floor(eig, rcond, floor_yy / (smin * smin));
    if rank < m {
        return Err(JacobianError::RankDeficient {
            rank,
            required: m,
            condition: gram_condition(eig),
        });
    }
    debug_assert_eq!(first, 0);
    // (Y_sᵀY_s)⁻¹ = V diag(1/λ) Vᵀ, then A_s[:, k] = Σ_l inv[k, l] (XᵀY_s)[:, l].
    let v = &eig.vectors;
    let mut inv = vec![0.0; m * m];
    for k in 0..m {
        for l in 0..m {
            let mut s = 0.0;
            for i in 0..m {
                s += v[(k, i)] * v[(l, i)] / eig.value(i);
            }
            inv[k * m + l] = s;
        }
    }
    // Unscaled A[:, k] = A_s[:, k] / s_k, A_s[:, k] = Σ_l inv[k,l] xty[:, l] / s_l.
    let mut a = DMatrix::<f64>::zeros(d, m);
    for k in 0..m {
        let col = &mut a.as_mut_slice()[k * d..(k + 1) * d];
        for l in 0..m {
            let c = inv[k * m + l] / (scales[l] * scales[k]);
            axpy(col, c, &xty[l * d..(l + 1) * d]);
        }
    }
    // RSS = Σx² - 2 <A, XᵀY> + <AᵀA ... > = xx - 2 tr(Aᵀ XᵀY) + tr(Aᵀ... YᵀY) in unscaled terms:
    // ||X - Y Aᵀ||² = xx - 2 Σ_k <A[:,k], xty[:,k]> + Σ_{k,l} yty[k,l] <A[:,k], A[:,l]>.
    let mut rss = xx;
    let a_sl = a.as_slice();
    for k in 0..m {
        let ak = &a_sl[k * d..(k + 1) * d];
        rss -= 2.0 * dot(ak, &xty[k * d..(k + 1) * d]);
        for l in 0..m {
            rss += yty[k * m + l] * dot(ak, &a_sl[l * d..(l + 1) * d]);
        }
    }
    if a.as_slice().iter().any(|v| !v.is_finite()) {
        return Err(JacobianError::Numerical {
            stage: "forward least squares",
            detail: "non-finite Jacobian".into(),
        });
    }
    a_out.as_mut_slice().copy_from_slice(a.as_slice());
    Ok((rank, cond, rss.max(0.0)))
}

/// The damped pseudo-inverse of a forward Jacobian, in scaled coordinates:
/// `G_s = (A_sᵀA_s + μ² I)⁻¹ A_sᵀ` with `A_s = A diag(s)` and `μ = damping σ_max(A_s)`;
/// singular directions with `σ_i ≤ rcond σ_max` are dropped. Writes
/// `G = diag(s) G_s` (`m x d`) into `g_out` and returns `(rank, condition)` of
/// `A_s` (kept singular values).
///
/// # Errors
/// [`JacobianError::RankDeficient`] if `A` is zero (nothing to invert).
pub(crate) fn damped_inverse(
    a: &DMatrix<f64>,
    scales: &[f64],
    damping: f64,
    rcond: f64,
    eig: &mut SymEig,
    g_out: &mut DMatrix<f64>,
) -> Result<(usize, f64), JacobianError> {
    let (d, m) = a.shape();
    let sl = a.as_slice();
    let mut ata = Mat::<f64>::zeros(m, m);
    for k in 0..m {
        for l in 0..=k {
            let v = dot(&sl[k * d..(k + 1) * d], &sl[l * d..(l + 1) * d]) * scales[k] * scales[l];
            ata[(k, l)] = v;
            ata[(l, k)] = v;
        }
    }
    eig.compute(ata.as_ref(), "damped pseudo-inverse: eigen of AᵀA")?;
    let (first, rank, cond) = gram_rank(eig, rcond);
    if rank == 0 {
        return Err(JacobianError::RankDeficient {
            rank: 0,
            required: 1,
            condition: f64::INFINITY,
        });
    }
    let smax2 = eig.value(m - 1);
    let mu2 = damping * damping * smax2;
    // M = W diag(1/(σ²+μ²)) Wᵀ over kept directions (m x m), then
    // G_s = M A_sᵀ, i.e. G[k, :] = s_k Σ_l M[k,l] s_l A[:, l]ᵀ.
    let w = &eig.vectors;
    let mut row = vec![0.0; d];
    let (gd, gm) = g_out.shape();
    debug_assert_eq!((gd, gm), (m, d));
    let mut staged = vec![0.0; m * d];
    for k in 0..m {
        row.iter_mut().for_each(|v| *v = 0.0);
        for l in 0..m {
            let mut mkl = 0.0;
            for i in first..m {
                mkl += w[(k, i)] * w[(l, i)] / (eig.value(i) + mu2);
            }
            axpy(
                &mut row,
                mkl * scales[k] * scales[l],
                &sl[l * d..(l + 1) * d],
            );
        }
        if row.iter().any(|v| !v.is_finite()) {
            return Err(JacobianError::Numerical {
                stage: "damped pseudo-inverse",
                detail: "non-finite inverse model".into(),
            });
        }
        staged[k * d..(k + 1) * d].copy_from_slice(&row);
    }
    // Column-major m x d: entry (k, j) at j m + k.
    let g = g_out.as_mut_slice();
    for (j, col) in g.chunks_exact_mut(m).enumerate() {
        for (k, v) in col.iter_mut().enumerate() {
            *v = staged[k * d + j];
        }
    }
    Ok((rank, cond))
}

/// Sum over the window of `||dc - A dr||²` (unscaled), streaming the raw samples.
pub(crate) fn forward_rss(a: &DMatrix<f64>, window: &SampleWindow) -> f64 {
    let (d, m) = a.shape();
    let sl = a.as_slice();
    let mut e = vec![0.0; d];
    let mut rss = 0.0;
    for s in window.iter() {
        e.copy_from_slice(s.dc);
        for k in 0..m {
            axpy(&mut e, -s.dr[k], &sl[k * d..(k + 1) * d]);
        }
        rss += dot(&e, &e);
    }
    rss
}

/// The RMS of `||dc - A dr||` over a non-empty window, for a recursive estimator's
/// fit report.
///
/// # Errors
/// [`JacobianError::Numerical`] naming `stage` if it is not finite (sample values
/// overflow).
pub(crate) fn forward_residual_rms(
    a: &DMatrix<f64>,
    window: &SampleWindow,
    stage: &'static str,
) -> Result<f64, JacobianError> {
    let rms = (forward_rss(a, window) / window.len() as f64).sqrt();
    if rms.is_finite() {
        Ok(rms)
    } else {
        Err(JacobianError::Numerical {
            stage,
            detail: "non-finite residual over the window (sample values overflow)".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_updates_match_dense() {
        let n = 13;
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let z: Vec<f64> = (0..n).map(|i| (i as f64 * 1.3).cos()).collect();
        let mut p = PackedSym::zeros(n);
        p.add_outer(&x);
        p.add_outer(&z);
        p.add_sub_outer(&x, &z);
        p.flush();
        for i in 0..n {
            for j in 0..n {
                let want = 2.0 * x[i] * x[j];
                assert!((p.get(i, j) - want).abs() < 1e-14, "({i},{j})");
            }
        }
        let mut dense = Mat::<f64>::zeros(n, n);
        p.unpack_lower(&mut dense);
        let mut q = PackedSym::zeros(n);
        q.pack_lower(&dense);
        assert_eq!(p.as_slice(), q.as_slice());
    }

    #[test]
    fn batched_updates_match_dense_sums() {
        // 37 signed terms: several automatic flushes and a partial last batch;
        // sizes on both sides of the block edges.
        for n in [1usize, 3, 7, 8, 9, 16, 17, 29, 64] {
            let mut p = PackedSym::zeros(n);
            let mut dense = vec![0.0; n * n];
            for t in 0..37 {
                let x: Vec<f64> = (0..n)
                    .map(|i| ((i * 13 + t * 7) as f64 * 0.37).sin())
                    .collect();
                let sign = if t % 3 == 0 { -1.0 } else { 1.0 };
                if sign > 0.0 {
                    p.add_outer(&x);
                } else {
                    p.queue(&x, -1.0);
                }
                for i in 0..n {
                    for j in 0..n {
                        dense[i * n + j] += sign * x[i] * x[j];
                    }
                }
            }
            p.flush();
            for i in 0..n {
                for j in 0..n {
                    assert!(
                        (p.get(i, j) - dense[i * n + j]).abs() < 1e-12,
                        "n = {n} ({i},{j})"
                    );
                }
            }
        }
    }

    /// Seeded pseudo-random values in [-1, 1) for the kernel tests.
    fn values(seed: u64, len: usize) -> Vec<f64> {
        let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
            })
            .collect()
    }

    /// Queues `terms` in groups of `group` (at most BATCH) and flushes each
    /// group with `kernel`.
    fn apply(
        p: &mut PackedSym,
        terms: &[(Vec<f64>, f64)],
        group: usize,
        kernel: kernels::PackedBatchFn,
    ) {
        assert!((1..=BATCH).contains(&group));
        for chunk in terms.chunks(group) {
            for (x, sign) in chunk {
                p.stage(x, *sign);
            }
            p.flush_with(kernel);
        }
    }

    fn signed_terms(n: usize, count: usize, seed: u64) -> Vec<(Vec<f64>, f64)> {
        (0..count)
            .map(|t| {
                // Magnitudes over several decades make rounding visible.
                let scale = 10f64.powi((t % 7) as i32 - 3);
                let x = values(seed + t as u64, n)
                    .iter()
                    .map(|v| v * scale)
                    .collect();
                (x, if t % 3 == 1 { -1.0 } else { 1.0 })
            })
            .collect()
    }

    #[test]
    fn packed_batch_is_one_fma_per_term_in_queue_order() {
        // The documented rounding: every entry is fma(σ x_j, x_i, s) per term,
        // in order. Checked bit for bit against a scalar loop, for every SIMD
        // unit the CPU has (wide, AVX2, scalar) and several batch cuts.
        for n in [1usize, 2, 5, 8, 13, 24, 40, 255] {
            let terms = signed_terms(n, 37, 100 + n as u64);
            let start = values(7 + n as u64, n * n);
            let mut dense = Mat::<f64>::zeros(n, n);
            for j in 0..n {
                for i in j..n {
                    dense[(i, j)] = start[i * n + j];
                }
            }
            let mut want = dense.clone();
            for (x, sign) in &terms {
                for j in 0..n {
                    for i in j..n {
                        want[(i, j)] = (sign * x[j]).mul_add(x[i], want[(i, j)]);
                    }
                }
            }
            let kernels: [(&str, kernels::PackedBatchFn); 3] = [
                ("wide", kernels::packed_batch),
                ("narrow", kernels::packed_batch_narrow),
                ("scalar", kernels::packed_batch_scalar),
            ];
            for (name, kernel) in kernels {
                for group in [1, 5, BATCH] {
                    let mut p = PackedSym::zeros(n);
                    p.pack_lower(&dense);
                    apply(&mut p, &terms, group, kernel);
                    for j in 0..n {
                        for i in j..n {
                            assert_eq!(
                                p.get(i, j).to_bits(),
                                want[(i, j)].to_bits(),
                                "n = {n}, {name}, group {group}, ({i}, {j})"
                            );
                        }
                        // The mirrored upper entries of the diagonal block.
                        for i in (j / BLOCK) * BLOCK..j {
                            assert_eq!(p.get_mirror(i, j).to_bits(), p.get(j, i).to_bits());
                        }
                    }
                    // Padding rows stay zero.
                    let mut q = PackedSym::zeros(n);
                    let mut full = Mat::<f64>::zeros(n, n);
                    p.unpack_lower(&mut full);
                    q.pack_lower(&full);
                    assert_eq!(p.as_slice(), q.as_slice(), "n = {n}, {name}");
                }
            }
        }
    }

    #[test]
    fn symmetric_matvec_matches_a_dense_product() {
        for n in [1usize, 3, 4, 5, 8, 13, 64, 255] {
            let v = values(n as u64, n * n);
            let a = Mat::<f64>::from_fn(n, n, |i, j| v[i.max(j) * n + i.min(j)]);
            let x = values(3 + n as u64, n);
            let mut y = vec![f64::NAN; n];
            // Only the lower triangle may be read.
            let mut lower = a.clone();
            for j in 0..n {
                for i in 0..j {
                    lower[(i, j)] = f64::NAN;
                }
            }
            sym_lower_matvec(&lower, &x, &mut y);
            for i in 0..n {
                let want: f64 = (0..n).map(|j| a[(i, j)] * x[j]).sum();
                assert!(
                    (y[i] - want).abs() < 1e-13 * (1.0 + want.abs()),
                    "n = {n}, row {i}"
                );
            }
        }
    }

    #[test]
    fn llt_solve_inverts_the_factorised_matrix() {
        for n in [1usize, 2, 3, 4, 5, 7, 8, 30, 255] {
            let b = Mat::<f64>::from_fn(n + 3, n, |i, j| values((i * 1000 + j) as u64, 1)[0]);
            let mut g = Mat::<f64>::zeros(n, n);
            matmul(
                g.as_mut(),
                Accum::Replace,
                b.transpose(),
                b.as_ref(),
                1.0,
                Par::Seq,
            );
            let mut eig = SymEig::new(n);
            let mut l = g.clone();
            for j in 0..n {
                for i in 0..j {
                    l[(i, j)] = f64::NAN; // only the lower triangle may be read
                }
            }
            eig.cholesky_factor(&mut l).unwrap();
            let inv_diag: Vec<f64> = (0..n).map(|j| 1.0 / l[(j, j)]).collect();
            let x = values(99 + n as u64, n);
            let mut got = x.clone();
            llt_solve_in_place(&l, &inv_diag, &mut got);
            // (L Lᵀ) got = x, checked through the original matrix.
            let mut back = vec![0.0; n];
            sym_lower_matvec(&g, &got, &mut back);
            for i in 0..n {
                assert!(
                    (back[i] - x[i]).abs() < 1e-9,
                    "n = {n}, row {i}: {} vs {}",
                    back[i],
                    x[i]
                );
            }
        }
    }

    #[test]
    fn tridiagonal_largest_matches_the_eigensolver() {
        for m in [1usize, 2, 3, 6, 17, 40] {
            let a = values(m as u64, m);
            let b = values(50 + m as u64, m.saturating_sub(1));
            let t = Mat::<f64>::from_fn(m, m, |i, j| {
                if i == j {
                    a[i]
                } else if i == j + 1 {
                    b[j]
                } else if j == i + 1 {
                    b[i]
                } else {
                    0.0
                }
            });
            let mut e = SymEig::new(m);
            e.compute(t.as_ref(), "test").unwrap();
            let got = tridiagonal_largest(&a, &b);
            assert!(
                (got - e.value(m - 1)).abs() < 1e-14,
                "m = {m}: {got} vs {}",
                e.value(m - 1)
            );
        }
    }

    #[test]
    fn lanczos_finds_the_largest_eigenvalue() {
        // A known spectrum with a cluster at the top, in a random basis.
        for n in [1usize, 2, 10, 100] {
            let basis = Mat::<f64>::from_fn(n, n, |i, j| values((i * 7919 + j) as u64, 1)[0]);
            let q = basis.qr().compute_Q();
            let spectrum: Vec<f64> = (0..n).map(|i| 1.0 + 0.01 * i as f64).collect();
            let mut a = Mat::<f64>::zeros(n, n);
            for k in 0..n {
                for j in 0..n {
                    for i in 0..n {
                        a[(i, j)] += q[(i, k)] * spectrum[k] * q[(j, k)];
                    }
                }
            }
            let mut lz = Lanczos::new(n);
            let got = lz
                .largest(1e-12, |x, y| sym_lower_matvec(&a, x, y))
                .unwrap();
            let want = spectrum[n - 1];
            assert!(
                (got - want).abs() < 1e-9 * want,
                "n = {n}: {got} vs {want} after {} steps",
                lz.steps
            );
            assert!(
                got <= want * (1.0 + 1e-12),
                "a Ritz value never exceeds λ_max"
            );
        }
        // A multiple of the identity: the Krylov space is invariant after one
        // step, and the estimate is exact.
        let a = Mat::<f64>::from_fn(20, 20, |i, j| if i == j { 3.0 } else { 0.0 });
        let mut lz = Lanczos::new(20);
        let got = lz
            .largest(1e-12, |x, y| sym_lower_matvec(&a, x, y))
            .unwrap();
        assert!(
            (got - 3.0).abs() < 1e-14 && lz.steps == 1,
            "{got} in {} steps",
            lz.steps
        );
        // A non-finite operator output is refused.
        assert!(lz.largest(1e-12, |_, y| y.fill(f64::NAN)).is_none());
        // So is a non-positive operator.
        assert!(
            lz.largest(1e-12, |x, y| y.iter_mut().zip(x).for_each(|(y, x)| *y = -x))
                .is_none()
        );
    }

    #[test]
    fn jacobi_converges_in_few_sweeps_on_badly_scaled_input() {
        let n = 4;
        let scales = [1.0, 0.7, 1.3, 200.0];
        let mut a = Mat::<f64>::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                let c = if i == j {
                    1.0
                } else {
                    0.3 * ((i + 2 * j) as f64).sin() * 0.5
                };
                a[(i, j)] = c * scales[i] * scales[j];
            }
        }
        for i in 0..n {
            for j in 0..i {
                a[(j, i)] = a[(i, j)];
            }
        }
        let mut e = SymEig::new(n);
        e.compute(a.as_ref(), "test").unwrap();
        assert!(e.sweeps <= 8, "{} sweeps", e.sweeps);
    }

    #[test]
    fn eigensolver_reconstructs() {
        for n in [1, 2, 4, 6, 16, 17, 40] {
            eigensolver_case(n);
        }
    }

    #[test]
    fn jacobi_handles_rank_deficient_and_diagonal_input() {
        for (n, rank) in [(4, 1), (4, 0), (6, 3)] {
            let mut a = Mat::<f64>::zeros(n, n);
            for r in 0..rank {
                let x: Vec<f64> = (0..n).map(|i| ((i + 3 * r) as f64 * 0.9).sin()).collect();
                for i in 0..n {
                    for j in 0..n {
                        a[(i, j)] += x[i] * x[j];
                    }
                }
            }
            let mut e = SymEig::new(n);
            e.compute(a.as_ref(), "test").unwrap();
            for i in 0..n - rank {
                assert!(e.value(i).abs() < 1e-14, "{n} {rank}: {}", e.value(i));
            }
            // Orthonormal eigenvectors.
            for i in 0..n {
                for j in 0..n {
                    let d: f64 = (0..n).map(|k| e.vectors[(k, i)] * e.vectors[(k, j)]).sum();
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((d - want).abs() < 1e-13);
                }
            }
        }
    }

    fn eigensolver_case(n: usize) {
        let mut a = Mat::<f64>::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = 1.0 / (1.0 + i as f64 + j as f64) + if i == j { 0.1 } else { 0.0 };
            }
        }
        let mut e = SymEig::new(n);
        e.compute(a.as_ref(), "test").unwrap();
        for i in 0..n {
            for j in 0..n {
                let mut s = 0.0;
                for k in 0..n {
                    s += e.vectors[(i, k)] * e.value(k) * e.vectors[(j, k)];
                }
                assert!((s - a[(i, j)]).abs() < 1e-13, "n = {n}");
            }
        }
        for k in 1..n {
            assert!(e.value(k) >= e.value(k - 1));
        }
    }
}
