//! Dense kernels for the chain's small systems: a dot product with independent
//! accumulators and a Cholesky factorisation and solve on row-major storage.
//!
//! `N` is small (85 nodes typical), so a hand-written factorisation on one buffer
//! beats a general library's dispatch; four accumulators let the compiler keep
//! several multiply-adds in flight without reassociating a single sum.

/// `Σ a_k b_k` over the common length, with four interleaved partial sums.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0_f64; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// Factorises the symmetric positive-definite `n × n` matrix `a` (row-major, the
/// lower triangle read) in place into `L` (lower triangle, `A = L Lᵀ`).
///
/// Returns `false`, with `a` partly overwritten, when a pivot is not positive.
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let rj = j * n;
        let d = a[rj + j] - dot(&a[rj..rj + j], &a[rj..rj + j]);
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[rj + j] = d;
        for i in j + 1..n {
            let (upper, lower) = a.split_at_mut(i * n);
            let s = lower[j] - dot(&lower[..j], &upper[rj..rj + j]);
            lower[j] = s / d;
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place (`b` becomes `x`) for the factor of
/// [`cholesky_in_place`].
pub(crate) fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let row = &l[i * n..i * n + i];
        b[i] = (b[i] - dot(row, &b[..i])) / l[i * n + i];
    }
    // Lᵀ x = y by columns of Lᵀ (rows of L): contiguous, no reduction.
    for i in (0..n).rev() {
        let row = &l[i * n..i * n + i];
        let x = b[i] / l[i * n + i];
        b[i] = x;
        for (bk, lik) in b[..i].iter_mut().zip(row) {
            *bk -= lik * x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        // A = M Mᵀ + I for a fixed M; x known, b = A x.
        let n = 7;
        let m: Vec<f64> = (0..n * n)
            .map(|k| ((k * 37 % 11) as f64 - 5.0) / 7.0)
            .collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] =
                    dot(&m[i * n..i * n + n], &m[j * n..j * n + n]) + f64::from(u8::from(i == j));
            }
        }
        let x: Vec<f64> = (0..n).map(|i| i as f64 - 2.5).collect();
        let mut b: Vec<f64> = (0..n).map(|i| dot(&a[i * n..i * n + n], &x)).collect();
        assert!(cholesky_in_place(&mut a, n));
        cholesky_solve(&a, n, &mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-10, "{i}: {} vs {}", b[i], x[i]);
        }
    }

    #[test]
    fn a_matrix_that_is_not_positive_definite_is_refused() {
        let mut a = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_in_place(&mut a, 2));
    }
}
