//! Largest eigenvalues by iteration: [`Lanczos`] (with full
//! reorthogonalisation) for symmetric positive definite operators given as a
//! product, and the bisection on Sturm counts that finds the largest
//! eigenvalue of its tridiagonal matrix.

use faer::Mat;

use super::{axpy, dot};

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
        self.start();
        let mut theta = 0.0;
        let mut previous = 0.0;
        self.steps = 0;
        for k in 0..kmax {
            apply(self.q.col_as_slice(k), &mut self.w);
            if self.w.iter().any(|v| !v.is_finite()) {
                return None;
            }
            let b = self.orthogonalise(k);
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

    /// The start vector `q_0`: splitmix64 values in [-1, 1), normalised.
    fn start(&mut self) {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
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

    /// Step `k` of the recurrence on `w = A q_k`: stores `α_k = q_kᵀ w`,
    /// orthogonalises `w` against `q_k`, `q_{k-1}` and then every Lanczos
    /// vector so far, and stores and returns `β_k = ||w||`.
    fn orthogonalise(&mut self, k: usize) -> f64 {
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
        b
    }
}

/// The Euclidean norm of `x`, scaled so that it neither overflows nor
/// underflows for any finite input (NaN if an entry is not finite).
fn norm2(x: &[f64]) -> f64 {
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
pub(super) fn tridiagonal_largest(a: &[f64], b: &[f64]) -> f64 {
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
