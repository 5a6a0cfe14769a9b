//! The symmetric eigensolver [`SymEig`] (cyclic Jacobi up to
//! [`JACOBI_MAX`], faer's above it, single-threaded), its Cholesky
//! factorisation and solve, and the rank and condition of a Gram matrix read
//! from its eigenvalues.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor as llt_factor;
use faer::linalg::cholesky::llt::solve as llt_solve;
use faer::linalg::evd::{self, ComputeEigenvectors};
use faer::{Mat, MatRef, Par};

use crate::error::JacobianError;

/// Relative threshold on `sigma_i / sigma_max` below which the Gram route cannot
/// resolve a singular value: an eigenvalue of `XᵀX` is only known to about
/// `eps * lambda_max`, i.e. a singular value of `X` to about `sqrt(eps) * sigma_max`.
pub(crate) const GRAM_RCOND_FLOOR: f64 = 1.5e-8;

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
    pub(super) sweeps: usize,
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
        self.cholesky_factor(s)?;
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
        let frob = jacobi_load(a, n, &mut w, &mut v, stage)?;
        // Rotate (p, q) unless |a_pq| is negligible against the diagonal
        // (relative accuracy, Demmel and Veselić) or against the whole matrix;
        // converged when a sweep rotates nothing.
        let negligible = f64::EPSILON * f64::EPSILON * frob.sqrt();
        let mut converged = false;
        for sweep in 0..60 {
            if !jacobi_sweep(&mut w, &mut v, n, negligible) {
                converged = true;
                self.sweeps = sweep;
                break;
            }
        }
        if !converged {
            return Err(JacobianError::Numerical {
                stage,
                detail: "Jacobi eigensolver did not converge in 60 sweeps".into(),
            });
        }
        self.store_sorted(&w, &v);
        Ok(())
    }

    /// Stores the eigenvalues (the diagonal of `w`) in ascending order and the
    /// matching columns of `v` as the eigenvectors.
    fn store_sorted(&mut self, w: &[f64], v: &[f64]) {
        let n = self.n;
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
    }

    /// Eigenvalue `i` (nondecreasing in `i`).
    pub(crate) fn value(&self, i: usize) -> f64 {
        self.values.column_vector()[i]
    }

    pub(crate) fn n(&self) -> usize {
        self.n
    }
}

/// Copies the lower triangle of `a` into `w` as a full row-major `n x n`
/// matrix and sets `v` to the identity; returns `||a||_F²`.
///
/// # Errors
/// [`JacobianError::Numerical`] naming `stage` on a non-finite entry.
fn jacobi_load(
    a: MatRef<'_, f64>,
    n: usize,
    w: &mut [f64],
    v: &mut [f64],
    stage: &'static str,
) -> Result<f64, JacobianError> {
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
    Ok(frob)
}

/// One cyclic sweep over the pairs `(p, q)`, `p < q`, of the row-major `w`,
/// accumulating the rotations in `v`; returns whether it rotated anything.
fn jacobi_sweep(w: &mut [f64], v: &mut [f64], n: usize, negligible: f64) -> bool {
    let mut rotated = false;
    for p in 0..n {
        for q in (p + 1)..n {
            let apq = w[p * n + q];
            let (app, aqq) = (w[p * n + p], w[q * n + q]);
            if apq.abs() <= negligible || apq.abs() <= f64::EPSILON * (app.abs() * aqq.abs()).sqrt()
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
            jacobi_rotate(w, v, n, p, q, c, s);
        }
    }
    rotated
}

/// Applies the rotation `(c, s)` in the plane `(p, q)`: `w ← Jᵀ w J` (with
/// `w_pq = w_qp = 0` set exactly) and `v ← v J`.
fn jacobi_rotate(w: &mut [f64], v: &mut [f64], n: usize, p: usize, q: usize, c: f64, s: f64) {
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
