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

/// A symmetric `n x n` matrix stored as its lower triangle, column by column
/// (equivalently the upper triangle row by row): column `j` holds rows `j..n`
/// contiguously. `n (n + 1) / 2` values.
///
/// Rank-one updates `± x xᵀ` are queued (copied, `O(n)`) and applied
/// [`BATCH`] at a time in one register-blocked pass, so the `n²/2` storage is
/// streamed once per batch instead of once per term; [`Self::flush`] applies
/// what is queued, and every read of the values requires a flushed matrix.
#[derive(Debug, Clone)]
pub(crate) struct PackedSym {
    n: usize,
    data: Vec<f64>,
    /// `BATCH` rows of `n`: the queued vectors.
    pending: Vec<f64>,
    /// Sign (+1 or -1) of each queued term.
    signs: [f64; BATCH],
    queued: usize,
}

impl PackedSym {
    pub(crate) fn zeros(n: usize) -> Self {
        Self {
            n,
            data: vec![0.0; n * (n + 1) / 2],
            pending: vec![0.0; BATCH * n],
            signs: [0.0; BATCH],
            queued: 0,
        }
    }

    /// The packed values; the queue must have been flushed.
    pub(crate) fn as_slice(&self) -> &[f64] {
        debug_assert_eq!(self.queued, 0, "read of an unflushed PackedSym");
        &self.data
    }

    pub(crate) fn fill_zero(&mut self) {
        self.data.iter_mut().for_each(|v| *v = 0.0);
        self.queued = 0;
    }

    fn queue(&mut self, x: &[f64], sign: f64) {
        let n = self.n;
        self.pending[self.queued * n..(self.queued + 1) * n].copy_from_slice(x);
        self.signs[self.queued] = sign;
        self.queued += 1;
        if self.queued == BATCH {
            self.flush();
        }
    }

    /// Applies every queued term.
    pub(crate) fn flush(&mut self) {
        if self.queued > 0 {
            kernels::packed_batch(
                &mut self.data,
                self.n,
                &self.pending[..self.queued * self.n],
                &self.signs[..self.queued],
            );
            self.queued = 0;
        }
    }

    /// `S += x xᵀ` (lower triangle), queued.
    #[inline]
    pub(crate) fn add_outer(&mut self, x: &[f64]) {
        debug_assert_eq!(x.len(), self.n);
        self.queue(x, 1.0);
    }

    /// `S += x xᵀ - z zᵀ` (lower triangle), queued.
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
        let mut off = 0;
        for j in 0..n {
            let len = n - j;
            dst.col_as_slice_mut(j)[j..].copy_from_slice(&self.data[off..off + len]);
            off += len;
        }
    }

    /// Packs the lower triangle of `src`, dropping anything queued.
    pub(crate) fn pack_lower(&mut self, src: &Mat<f64>) {
        self.queued = 0;
        let n = self.n;
        let mut off = 0;
        for j in 0..n {
            let len = n - j;
            self.data[off..off + len].copy_from_slice(&src.col_as_slice(j)[j..]);
            off += len;
        }
    }

    /// Entry `(i, j)` of the full symmetric matrix.
    #[cfg(test)]
    pub(crate) fn get(&self, i: usize, j: usize) -> f64 {
        debug_assert_eq!(self.queued, 0);
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        // Column j starts at j n - j (j - 1) / 2.
        let off = j * self.n - (j * j.saturating_sub(1)) / 2;
        self.data[off + (i - j)]
    }
}

/// The SIMD kernels: dispatched at run time (AVX2 + FMA where the CPU has it,
/// scalar otherwise) through `pulp`, the safe dispatcher faer itself uses, so the
/// default `x86-64` build still gets 4-wide fused multiply-adds.
mod kernels {
    use faer::traits::pulp::{Arch, Simd, WithSimd};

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

    /// `y += Σ_k a_k x_k` for eight terms, one load and store of `y` per lane group.
    #[inline(always)]
    fn axpy8_simd<S: Simd>(simd: S, y: &mut [f64], a: &[f64; 8], x: [&[f64]; 8]) {
        let (yh, yt) = S::as_mut_simd_f64s(y);
        let h = x.map(|xi| S::as_simd_f64s(xi).0);
        let v = a.map(|c| simd.splat_f64s(c));
        let len = yh.len();
        // Equal lengths let the compiler drop the bounds checks below.
        let h = h.map(|hi| &hi[..len]);
        for t in 0..len {
            let mut acc0 = simd.mul_add_f64s(v[0], h[0][t], yh[t]);
            let mut acc1 = simd.mul_f64s(v[1], h[1][t]);
            acc0 = simd.mul_add_f64s(v[2], h[2][t], acc0);
            acc1 = simd.mul_add_f64s(v[3], h[3][t], acc1);
            acc0 = simd.mul_add_f64s(v[4], h[4][t], acc0);
            acc1 = simd.mul_add_f64s(v[5], h[5][t], acc1);
            acc0 = simd.mul_add_f64s(v[6], h[6][t], acc0);
            acc1 = simd.mul_add_f64s(v[7], h[7][t], acc1);
            yh[t] = simd.add_f64s(acc0, acc1);
        }
        let done = y_len_done::<S>(len);
        for (i, yy) in yt.iter_mut().enumerate() {
            let mut acc = *yy;
            for k in 0..8 {
                acc = a[k].mul_add(x[k][done + i], acc);
            }
            *yy = acc;
        }
    }

    /// Scalars covered by `len` SIMD vectors.
    #[inline(always)]
    fn y_len_done<S: Simd>(len: usize) -> usize {
        len * (core::mem::size_of::<S::f64s>() / core::mem::size_of::<f64>())
    }

    /// Packed lower triangle (column by column) `S += Σ_b s_b x_b x_bᵀ`, in one
    /// pass over the storage, eight terms per load/store of a column.
    struct PackedBatch<'a> {
        data: &'a mut [f64],
        n: usize,
        xs: &'a [f64],
        signs: &'a [f64],
    }

    impl WithSimd for PackedBatch<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: Simd>(self, simd: S) {
            let (n, xs, signs) = (self.n, self.xs, self.signs);
            let count = signs.len();
            let mut rest = self.data;
            for j in 0..n {
                let (col, tail) = rest.split_at_mut(n - j);
                rest = tail;
                let mut b = 0;
                while b < count {
                    // Pad a short last group with zero coefficients.
                    let mut a = [0.0; 8];
                    let mut x: [&[f64]; 8] = [&xs[b * n + j..(b + 1) * n]; 8];
                    for k in 0..8 {
                        if b + k < count {
                            let bb = b + k;
                            a[k] = signs[bb] * xs[bb * n + j];
                            x[k] = &xs[bb * n + j..(bb + 1) * n];
                        }
                    }
                    axpy8_simd(simd, col, &a, x);
                    b += 8;
                }
            }
        }
    }

    struct Dot<'a>(&'a [f64], &'a [f64]);

    impl WithSimd for Dot<'_> {
        type Output = f64;
        #[inline(always)]
        fn with_simd<S: Simd>(self, simd: S) -> f64 {
            let (ah, at) = S::as_simd_f64s(self.0);
            let (bh, bt) = S::as_simd_f64s(self.1);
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
    }

    pub(crate) fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
        let n = y.len().min(x.len());
        Arch::new().dispatch(Axpy {
            y: &mut y[..n],
            a,
            x: &x[..n],
        });
    }

    pub(crate) fn axpy2(y: &mut [f64], a: f64, x: &[f64], b: f64, z: &[f64]) {
        let n = y.len().min(x.len()).min(z.len());
        Arch::new().dispatch(Axpy2 {
            y: &mut y[..n],
            a,
            x: &x[..n],
            b,
            z: &z[..n],
        });
    }

    pub(crate) fn packed_batch(data: &mut [f64], n: usize, xs: &[f64], signs: &[f64]) {
        Arch::new().dispatch(PackedBatch { data, n, xs, signs });
    }

    pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len().min(b.len());
        Arch::new().dispatch(Dot(&a[..n], &b[..n]))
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
        evd::self_adjoint_evd(
            a,
            self.values.as_mut(),
            Some(self.vectors.as_mut()),
            Par::Seq,
            MemStack::new(&mut self.buffer),
            Default::default(),
        )
        .map_err(|e| JacobianError::Numerical {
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
        evd::self_adjoint_evd(
            a,
            self.values.as_mut(),
            None,
            Par::Seq,
            MemStack::new(&mut self.values_buffer),
            Default::default(),
        )
        .map_err(|e| JacobianError::Numerical {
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
        // 37 signed terms: several automatic flushes and a padded last group.
        for n in [1usize, 3, 8, 29] {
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
