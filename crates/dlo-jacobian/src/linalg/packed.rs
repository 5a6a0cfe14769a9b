//! Packed symmetric storage: [`PackedSym`], a symmetric matrix laid out in
//! column blocks so that a batch of queued rank-one updates `± x xᵀ` is applied
//! in one register-blocked pass (the kernel is [`super::kernels`]'s).

use faer::Mat;

use super::kernels;

/// Rank-one terms queued before they are applied in one blocked pass.
pub(super) const BATCH: usize = 16;

/// Columns per block of [`PackedSym`]'s layout, and the unit its rows are
/// padded to: a multiple of every SIMD width the kernels use (4 lanes of AVX2,
/// 8 of AVX-512), so no column has a ragged SIMD tail.
pub(super) const BLOCK: usize = 8;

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

    pub(super) fn queue(&mut self, x: &[f64], sign: f64) {
        self.stage(x, sign);
        if self.queued == BATCH {
            self.flush();
        }
    }

    /// Queues a term without flushing (the queue must not be full).
    pub(super) fn stage(&mut self, x: &[f64], sign: f64) {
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
    pub(super) fn flush_with(&mut self, kernel: kernels::PackedBatchFn) {
        if self.queued == 0 {
            return;
        }
        let (n, np, count) = (self.n, self.np, self.queued);
        kernel(kernels::PackedBatch {
            data: &mut self.data,
            n,
            np,
            xs: &self.pending[..count * np],
            coef: &self.coef,
            count,
        });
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
    pub(super) fn get_mirror(&self, i: usize, j: usize) -> f64 {
        debug_assert!(i < j && i >= (j / BLOCK) * BLOCK);
        self.data[self.index(i, j)]
    }
}
