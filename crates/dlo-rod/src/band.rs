//! Symmetric banded matrices in compact lower-band storage and their Cholesky factorisation.

/// A symmetric `n x n` matrix with half-bandwidth `kd`, stored as its lower band by rows with
/// increasing column: entry `(i, j)` with `0 <= i - j <= kd` lives at
/// `data[i * (kd + 1) + kd - (i - j)]` (the diagonal is the last entry of each row; slots of
/// columns `< 0` in the first rows are unused zeros).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BandMatrix {
    n: usize,
    kd: usize,
    data: Vec<f64>,
}

impl BandMatrix {
    /// A zero matrix.
    pub(crate) fn new(n: usize, kd: usize) -> Self {
        Self {
            n,
            kd,
            data: vec![0.0; n * (kd + 1)],
        }
    }

    /// Sets every entry to zero.
    pub(crate) fn fill_zero(&mut self) {
        self.data.iter_mut().for_each(|v| *v = 0.0);
    }

    #[inline]
    fn idx(&self, i: usize, j: usize) -> usize {
        debug_assert!(i >= j && i - j <= self.kd && i < self.n);
        i * (self.kd + 1) + self.kd - (i - j)
    }

    /// Entry `(i, j)` (either triangle); zero outside the band.
    pub(crate) fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        if i - j > self.kd {
            0.0
        } else {
            self.data[self.idx(i, j)]
        }
    }

    /// Adds `v` to the lower-triangle entry `(i, j)`, `i >= j`, inside the band.
    #[inline]
    pub(crate) fn add_lower(&mut self, i: usize, j: usize, v: f64) {
        let k = self.idx(i, j);
        self.data[k] += v;
    }

    /// Adds `vals` to the lower-band entries `(i, i + 1 - vals.len() ..= i)` (the row's
    /// last `vals.len() <= kd + 1` entries, up to the diagonal), which are contiguous.
    #[inline]
    pub(crate) fn add_row_tail(&mut self, i: usize, vals: &[f64]) {
        debug_assert!(vals.len() <= self.kd + 1 && vals.len() <= i + 1);
        let end = (i + 1) * (self.kd + 1);
        for (d, v) in self.data[end - vals.len()..end].iter_mut().zip(vals) {
            *d += v;
        }
    }

    /// Makes row and column `i` those of the identity (a fixed DOF).
    pub(crate) fn pin(&mut self, i: usize) {
        let lo = i.saturating_sub(self.kd);
        for j in lo..i {
            let k = self.idx(i, j);
            self.data[k] = 0.0;
        }
        let hi = (i + self.kd).min(self.n - 1);
        for r in (i + 1)..=hi {
            let k = self.idx(r, i);
            self.data[k] = 0.0;
        }
        let k = self.idx(i, i);
        self.data[k] = 1.0;
    }

    /// Diagonal entry.
    #[inline]
    pub(crate) fn diag(&self, i: usize) -> f64 {
        self.data[i * (self.kd + 1) + self.kd]
    }

    /// Factorises `src + diag(shift)` into `self` as `L D Lᵀ` with a unit lower triangular `L`
    /// (the square-root-free band Cholesky, `O(n kd²)`), with the rows and columns of the
    /// DOFs marked in `fixed` (if any) taken as the identity's ([`Self::pin`]), so `src`
    /// itself stays unpinned. The factor's diagonal slots hold the reciprocals `1 / D_jj`
    /// (the solves multiply by them instead of dividing); the strictly lower band holds `L`.
    /// With a unit diagonal, each row of a triangular solve waits for one multiply-add of the
    /// row before it, not for that and a scaling.
    /// Returns `false` if a pivot is not positive (relative to the diagonal) or not finite.
    pub(crate) fn cholesky_from(
        &mut self,
        src: &BandMatrix,
        shift: &[f64],
        fixed: &[bool],
    ) -> bool {
        let diag0 = self.load(src, shift, fixed);
        self.eliminate(&diag0, &mut Modify::default())
    }

    /// Copies `src` into `self`, pins the `fixed` DOFs and adds `shift` to the diagonal;
    /// returns that diagonal (the reference of the pivot tests).
    fn load(&mut self, src: &BandMatrix, shift: &[f64], fixed: &[bool]) -> Vec<f64> {
        debug_assert_eq!(self.n, src.n);
        debug_assert_eq!(self.kd, src.kd);
        debug_assert!(self.kd < 64);
        let (n, kd) = (self.n, self.kd);
        let w = kd + 1;
        self.data.copy_from_slice(&src.data);
        for (i, _) in fixed.iter().enumerate().take(n).filter(|(_, f)| **f) {
            self.pin(i);
        }
        for (j, s) in shift.iter().enumerate().take(n) {
            self.data[j * w + kd] += s;
        }
        (0..n).map(|j| self.data[j * w + kd]).collect()
    }

    /// The elimination of [`Self::cholesky_from`] on the loaded matrix.
    fn eliminate(&mut self, diag0: &[f64], m: &mut Modify) -> bool {
        if self.kd == 10 {
            chol_kernel_10(&mut self.data, diag0, self.n, m)
        } else {
            chol_dyn(&mut self.data, diag0, self.n, self.kd, m)
        }
    }

    /// Modified Cholesky (Gill, Murray and Wright 1981): factorises `src + E` into `self`
    /// (with the `fixed` DOFs pinned as in [`Self::cholesky_from`]), where `E >= 0` is a
    /// diagonal matrix chosen during the elimination: a pivot `s` of row
    /// `j` below `floor_rel · |src_jj|` is replaced by
    /// `max(|s|, floor_rel · |src_jj|, θ_j² / β²)` (`θ_j` the largest entry of its column of
    /// the Schur complement, `β² = max(γ, ξ / n, ε)` with `γ`, `ξ` the largest diagonal and
    /// off-diagonal magnitudes of `src`; the last bound keeps the factor bounded). Pivots that
    /// are fine are left alone, so `E` is non-zero only at the rows where the matrix is
    /// indefinite (or nearly singular) after the elimination of the previous rows; a block
    /// decoupled from those rows is factorised exactly.
    ///
    /// Returns the number of modified pivots, or `None` if the factorisation broke down
    /// (non-finite entries, or a zero row).
    pub(crate) fn modified_cholesky_from(
        &mut self,
        src: &BandMatrix,
        floor_rel: f64,
        fixed: &[bool],
    ) -> Option<usize> {
        let diag0 = self.load(src, &[], fixed);
        let (n, kd) = (self.n, self.kd);
        let w = kd + 1;
        let (mut gamma, mut xi): (f64, f64) = (0.0, 0.0);
        for i in 0..n {
            gamma = gamma.max(self.data[i * w + kd].abs());
            for v in &self.data[i * w..i * w + kd] {
                xi = xi.max(v.abs());
            }
        }
        let beta2 = gamma.max(xi / (n as f64)).max(f64::EPSILON);
        let mut m = Modify {
            on: true,
            floor_rel,
            beta2,
            count: 0,
        };
        self.eliminate(&diag0, &mut m).then_some(m.count)
    }

    /// Solves `L D Lᵀ x = b` in place, `self` holding the factor from [`Self::cholesky_from`].
    pub(crate) fn solve_in_place(&self, b: &mut [f64]) {
        if self.kd == 10 {
            solve_kernel_10(&self.data, b, self.n);
        } else {
            solve_dyn(&self.data, b, self.n, self.kd);
        }
    }

    /// `y = A x` for the symmetric matrix (not a factor).
    #[cfg(test)]
    pub(crate) fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        for i in 0..self.n {
            let mut s = 0.0;
            let lo = i.saturating_sub(self.kd);
            let hi = (i + self.kd).min(self.n - 1);
            for j in lo..=hi {
                s += self.get(i, j) * x[j];
            }
            y[i] = s;
        }
    }
}

/// Pivot test shared by the kernels.
#[inline]
fn pivot_ok(s: f64, a0: f64) -> bool {
    s.is_finite() && s > 1e-13 * a0.abs() && s > 0.0
}

/// Pivot modification of [`BandMatrix::modified_cholesky_from`] (off for the plain Cholesky).
#[derive(Default)]
struct Modify {
    on: bool,
    floor_rel: f64,
    beta2: f64,
    count: usize,
}

impl Modify {
    /// The pivot to use for the Schur-complement diagonal `s` of a row with original
    /// diagonal `a0` and largest column entry `theta`.
    #[inline]
    fn pivot(&mut self, s: f64, a0: f64, theta: f64) -> f64 {
        if !self.on || !s.is_finite() {
            return s;
        }
        let floor = self.floor_rel * a0.abs();
        if s >= floor && s * self.beta2 >= theta * theta {
            return s;
        }
        self.count += 1;
        s.abs().max(floor).max(theta * theta / self.beta2)
    }
}

/// The body once for each listed row of a block, with `$t` a constant: the ring indices
/// `(t + k) % KD` of the solves are then constants and the ring stays in registers (a loop
/// over `t` is not reliably unrolled once the kernel is inlined).
macro_rules! rows_of_block {
    ($t:ident in [$($v:literal),*] $body:block) => {
        $({
            let $t: usize = $v;
            $body
        })*
    };
}

/// Right-looking (outer-product) band Cholesky on the row storage, any `kd`: the trailing
/// updates are contiguous, independent multiply-adds, not reduction chains.
fn chol_dyn(d: &mut [f64], diag0: &[f64], n: usize, kd: usize, modify: &mut Modify) -> bool {
    let w = kd + 1;
    let mut col = [0.0; 64];
    for j in 0..n {
        let a0 = diag0[j];
        let m = (j + kd).min(n - 1) - j;
        let mut s = d[j * w + kd];
        if modify.on {
            let theta = (0..m)
                .map(|r| d[(j + 1 + r) * w + kd - (r + 1)].abs())
                .fold(0.0, f64::max);
            s = modify.pivot(s, a0, theta);
        }
        if !pivot_ok(s, a0) {
            return false;
        }
        let inv = 1.0 / s;
        d[j * w + kd] = inv;
        let mut lcol = [0.0; 64];
        for r in 0..m {
            let i = j + 1 + r;
            let k = i * w + kd - (i - j);
            let v = d[k];
            col[r] = v;
            lcol[r] = v * inv;
            d[k] = lcol[r];
        }
        // a[i][k] -= L[i][j] D[j] L[k][j] for j < k <= i; row i, columns j+1..=i are the
        // contiguous slots i*w + kd - (i - j - 1) ..= i*w + kd.
        for r in 0..m {
            let i = j + 1 + r;
            let vij = col[r];
            let start = i * w + kd - r;
            for (a, c) in d[start..=start + r].iter_mut().zip(lcol[..=r].iter()) {
                *a -= vij * c;
            }
        }
    }
    true
}

/// [`chol_dyn`] for the rod's bandwidth, 10: full-width columns get fixed-length loops.
#[inline(never)]
fn chol_kernel_10(d: &mut [f64], diag0: &[f64], n: usize, modify: &mut Modify) -> bool {
    const KD: usize = 10;
    let w = KD + 1;
    if n <= KD {
        return chol_dyn(d, diag0, n, KD, modify);
    }
    for j in 0..n {
        let a0 = diag0[j];
        let m = (j + KD).min(n - 1) - j;
        let mut s = d[j * w + KD];
        if modify.on {
            let theta = (0..m)
                .map(|r| d[(j + 1 + r) * w + KD - (r + 1)].abs())
                .fold(0.0, f64::max);
            s = modify.pivot(s, a0, theta);
        }
        if !pivot_ok(s, a0) {
            return false;
        }
        let inv = 1.0 / s;
        d[j * w + KD] = inv;
        // The column below the pivot, before (`col`) and after (`lcol`) scaling by 1 / D_jj.
        let mut col = [0.0; KD];
        let mut lcol = [0.0; KD];
        for r in 0..m {
            let i = j + 1 + r;
            let k = i * w + KD - (i - j);
            let v = d[k];
            col[r] = v;
            lcol[r] = v * inv;
            d[k] = lcol[r];
        }
        if m == KD {
            // The rows j+1 ..= j+KD are contiguous in storage: update them as one block.
            let block = &mut d[(j + 1) * w..(j + 1 + KD) * w];
            for r in 0..KD {
                let vij = col[r];
                let row = &mut block[r * w + KD - r..=r * w + KD];
                for (a, c) in row.iter_mut().zip(lcol.iter()) {
                    *a -= vij * c;
                }
            }
        } else {
            for r in 0..m {
                let i = j + 1 + r;
                let vij = col[r];
                let start = i * w + KD - r;
                for (a, c) in d[start..=start + r].iter_mut().zip(lcol[..=r].iter()) {
                    *a -= vij * c;
                }
            }
        }
    }
    true
}

/// Forward and backward substitution with the factor, any `kd`: `L z = b`, `z ← D⁻¹ z`,
/// `Lᵀ x = z`, all in place.
fn solve_dyn(d: &[f64], b: &mut [f64], n: usize, kd: usize) {
    let w = kd + 1;
    // Forward: L z = b, row-oriented (rows are contiguous and increasing in column).
    for i in 0..n {
        let lo = i.saturating_sub(kd);
        let m = i - lo;
        let row = &d[i * w + kd - m..i * w + kd];
        let dot: f64 = row.iter().zip(b[lo..i].iter()).map(|(l, y)| l * y).sum();
        b[i] -= dot;
    }
    for i in 0..n {
        b[i] *= d[i * w + kd];
    }
    // Backward: Lᵀ x = z, column-oriented with the rows of L.
    for i in (0..n).rev() {
        let xi = b[i];
        let lo = i.saturating_sub(kd);
        let m = i - lo;
        let row = &d[i * w + kd - m..i * w + kd];
        for (bk, l) in b[lo..i].iter_mut().zip(row.iter()) {
            *bk -= l * xi;
        }
    }
}

/// [`solve_dyn`] for the rod's bandwidth, 10. Both substitutions are row-oriented and
/// run in blocks of `KD` rows that keep the last `KD` solved values in a ring of locals,
/// indexed by the row modulo `KD` (fixed within a block, so the ring stays in registers):
/// a row reads none of the values it needs back from memory. Memory round trips are what
/// bounded the column-oriented backward pass: each row reloaded, as pairs, values that the
/// row before had just stored one by one, which a CPU cannot forward from the stores. The
/// sums over the older values do not depend on the newest one, so one multiply and one
/// subtraction per row are on the dependency chain. At `N = 85`, 1.9 times faster than
/// that version (2.0 against 3.9 µs); equal to it up to rounding (tested against products
/// with the matrix).
fn solve_kernel_10(d: &[f64], b: &mut [f64], n: usize) {
    const KD: usize = 10;
    let w = KD + 1;
    if n <= 2 * KD {
        return solve_dyn(d, b, n, KD);
    }
    // Forward, L z = b: the first KD rows plainly, then blocks; `ring[m]` holds z_{i - KD + m}
    // at the start of the block at row i.
    for i in 0..KD {
        let row = &d[i * w + KD - i..i * w + KD];
        let dot: f64 = row.iter().zip(b[..i].iter()).map(|(l, y)| l * y).sum();
        b[i] -= dot;
    }
    let mut ring = [0.0; KD];
    ring.copy_from_slice(&b[..KD]);
    let mut i = KD;
    while i + KD <= n {
        rows_of_block!(t in [0, 1, 2, 3, 4, 5, 6, 7, 8, 9] {
            let row: &[f64; KD] = d[(i + t) * w..(i + t) * w + KD]
                .try_into()
                .expect("band row");
            let (mut a0, mut a1) = (0.0, 0.0);
            for k in 0..KD - 1 {
                let v = row[k] * ring[(t + k) % KD];
                if k % 2 == 0 {
                    a0 += v;
                } else {
                    a1 += v;
                }
            }
            let z = (b[i + t] - (a0 + a1)) - row[KD - 1] * ring[(t + KD - 1) % KD];
            ring[t] = z;
            b[i + t] = z;
        });
        i += KD;
    }
    for i in i..n {
        let row: &[f64; KD] = d[i * w..i * w + KD].try_into().expect("band row");
        let y: &[f64; KD] = b[i - KD..i].try_into().expect("band window");
        let dot: f64 = row.iter().zip(y.iter()).map(|(l, y)| l * y).sum();
        b[i] -= dot;
    }
    for (i, bi) in b.iter_mut().enumerate().take(n) {
        *bi *= d[i * w + KD];
    }
    // Backward, Lᵀ x = z: x_i = z_i - Σ_r L[i + r][i] x_{i + r}, the column of L read down its
    // rows (offset `r w - r` from row i's start). The last rows (those whose column reaches
    // past the matrix) plainly, then blocks of KD rows down to row 0 from a multiple of KD;
    // `ring[j % KD]` holds x_j of the KD rows above the block.
    let top = n - n % KD;
    for i in (top..n).rev() {
        let mut s = 0.0;
        for r in 1..n - i {
            s += d[(i + r) * w + KD - r] * b[i + r];
        }
        b[i] -= s;
    }
    let mut ring = [0.0; KD];
    // The block just below `top` reaches past the matrix: plainly as well.
    for i in (top - KD..top).rev() {
        let mut s = 0.0;
        for r in 1..=KD.min(n - 1 - i) {
            s += d[(i + r) * w + KD - r] * b[i + r];
        }
        b[i] -= s;
        ring[i % KD] = b[i];
    }
    let mut base = top - KD;
    while base >= KD {
        base -= KD;
        rows_of_block!(t in [9, 8, 7, 6, 5, 4, 3, 2, 1, 0] {
            let i = base + t;
            let col = &d[i * w..i * w + KD * w + 1];
            let (mut a0, mut a1) = (0.0, 0.0);
            for r in 1..KD {
                let v = col[(1 + r) * w + KD - (1 + r)] * ring[(t + 1 + r) % KD];
                if r % 2 == 0 {
                    a0 += v;
                } else {
                    a1 += v;
                }
            }
            let x = (b[i] - (a0 + a1)) - col[w + KD - 1] * ring[(t + 1) % KD];
            ring[t] = x;
            b[i] = x;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn band_cholesky_solves_random_spd_system() {
        // Every shape of the kernels' blocks: the plain paths (n <= 2 kd, any kd) and the
        // ring blocks with every remainder of n modulo kd, up to the solver's 4 * 85 - 1.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let cases = (1..=45)
            .map(|n| (n, 10))
            .chain([(339, 10), (37, 3), (50, 1)]);
        for (n, kd) in cases {
            let mut a = BandMatrix::new(n, kd);
            // Diagonally dominant symmetric band matrix.
            for i in 0..n {
                for j in i.saturating_sub(kd)..i {
                    a.add_lower(i, j, rng.random_range(-1.0..1.0));
                }
            }
            for i in 0..n {
                let mut s = 0.0;
                for j in i.saturating_sub(kd)..=(i + kd).min(n - 1) {
                    if j != i {
                        s += a.get(i, j).abs();
                    }
                }
                a.add_lower(i, i, s + 0.5);
            }
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut b = vec![0.0; n];
            a.mul_vec(&x, &mut b);
            let mut f = BandMatrix::new(n, kd);
            assert!(f.cholesky_from(&a, &vec![0.0; n], &[]));
            f.solve_in_place(&mut b);
            for i in 0..n {
                assert!(
                    (b[i] - x[i]).abs() < 1e-12,
                    "n {n}, kd {kd}, {i}: {} vs {}",
                    b[i],
                    x[i]
                );
            }
        }
    }

    #[test]
    fn factorising_with_fixed_dofs_equals_factorising_the_pinned_matrix() {
        // The factorisations pin the fixed DOFs in their own copy: bit for bit the factor of
        // the matrix pinned beforehand, and `src` is left as it was.
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let (n, kd) = (45, 10);
        let mut a = BandMatrix::new(n, kd);
        for i in 0..n {
            for j in i.saturating_sub(kd)..i {
                a.add_lower(i, j, rng.random_range(-1.0..1.0));
            }
            a.add_lower(i, i, 25.0 + rng.random_range(0.0..1.0));
        }
        let fixed: Vec<bool> = (0..n).map(|i| i < 3 || i % 7 == 5 || i > n - 4).collect();
        let shift: Vec<f64> = (0..n).map(|i| if fixed[i] { 0.0 } else { 0.1 }).collect();
        let mut pinned = a.clone();
        for i in (0..n).filter(|&i| fixed[i]) {
            pinned.pin(i);
        }
        let before = a.clone();
        let (mut f, mut g) = (BandMatrix::new(n, kd), BandMatrix::new(n, kd));
        assert!(f.cholesky_from(&a, &shift, &fixed));
        assert!(g.cholesky_from(&pinned, &shift, &[]));
        assert_eq!(f, g);
        assert_eq!(f.modified_cholesky_from(&a, 0.1, &fixed), Some(0));
        assert_eq!(g.modified_cholesky_from(&pinned, 0.1, &[]), Some(0));
        assert_eq!(f, g);
        assert_eq!(a, before);
        assert_ne!(a, pinned);
    }

    #[test]
    fn modified_cholesky_is_exact_on_a_decoupled_definite_block() {
        // DOFs 0, 2, 4, ... form a definite chain, DOFs 1, 3, 5, ... an indefinite one; the
        // two chains do not couple (like the in-plane and lateral modes of a planar cable).
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (n, kd) = (40, 4);
        let mut a = BandMatrix::new(n, kd);
        for i in 0..n {
            let even = i % 2 == 0;
            a.add_lower(
                i,
                i,
                if even {
                    4.0
                } else {
                    -1.0 + rng.random_range(-0.5..0.5)
                },
            );
            if i >= 2 {
                a.add_lower(
                    i,
                    i - 2,
                    if even {
                        -1.0
                    } else {
                        rng.random_range(-1.0..1.0)
                    },
                );
            }
        }
        let mut f = BandMatrix::new(n, kd);
        assert!(!f.cholesky_from(&a, &vec![0.0; n], &[]));
        let modified = f
            .modified_cholesky_from(&a, 0.1, &[])
            .expect("factorisation");
        assert!(modified >= n / 2, "{modified} pivots modified");
        // A right-hand side on the definite chain gets the exact solution, zero elsewhere.
        let x: Vec<f64> = (0..n)
            .map(|i| {
                if i % 2 == 0 {
                    rng.random_range(-1.0..1.0)
                } else {
                    0.0
                }
            })
            .collect();
        let mut b = vec![0.0; n];
        a.mul_vec(&x, &mut b);
        f.solve_in_place(&mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-12, "{i}: {} vs {}", b[i], x[i]);
        }
        // A definite matrix is factorised without modification.
        let mut spd = BandMatrix::new(n, kd);
        for i in 0..n {
            spd.add_lower(i, i, 4.0);
            if i >= 1 {
                spd.add_lower(i, i - 1, -1.0);
            }
        }
        assert_eq!(f.modified_cholesky_from(&spd, 0.1, &[]), Some(0));
        // Every modified factor is definite: the step -(LDLᵀ)⁻¹ g is a descent direction.
        let g: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        f.modified_cholesky_from(&a, 0.1, &[]).unwrap();
        let mut d = g.clone();
        f.solve_in_place(&mut d);
        let slope: f64 = g.iter().zip(&d).map(|(a, b)| a * b).sum();
        assert!(slope > 0.0 && slope.is_finite());
    }

    #[test]
    fn band_cholesky_rejects_indefinite() {
        let mut a = BandMatrix::new(3, 1);
        a.add_lower(0, 0, 1.0);
        a.add_lower(1, 0, 2.0);
        a.add_lower(1, 1, 1.0);
        a.add_lower(2, 2, 1.0);
        let mut f = BandMatrix::new(3, 1);
        assert!(!f.cholesky_from(&a, &[0.0; 3], &[]));
        // A large enough shift makes it definite.
        assert!(f.cholesky_from(&a, &[2.0; 3], &[]));
    }
}
