//! Dense linear algebra shared by the estimators. This file holds the vector
//! helpers they call (thin wrappers over the SIMD kernels) and re-exports the
//! rest, one job per file:
//!
//! - `packed.rs`: [`PackedSym`], a packed symmetric matrix with fast batched
//!   rank-one updates (the inverse model's running `XᵀX`);
//! - `kernels.rs`: the SIMD kernels (AVX-512, AVX2/FMA, scalar) and their
//!   run-time dispatch;
//! - `eigen.rs`: the reusable symmetric eigensolver [`SymEig`] (Jacobi for
//!   small matrices, faer above), its Cholesky solve, and the rank and
//!   condition of a Gram matrix;
//! - `lanczos.rs`: [`Lanczos`] largest-eigenvalue estimates and the bisection
//!   they use;
//! - `tests.rs`: their unit tests.
//!
//! Everything here runs with `faer::Par::Seq`: results do not depend on the
//! number of threads, and the estimators never touch faer's global parallelism
//! setting.

use faer::Mat;

mod eigen;
mod kernels;
mod lanczos;
mod packed;
#[cfg(test)]
mod tests;

pub(crate) use eigen::{GRAM_RCOND_FLOOR, SymEig, gram_condition, gram_rank, gram_rank_floor};
pub(crate) use lanczos::Lanczos;
pub(crate) use packed::PackedSym;

/// `y += a x` (over the common length).
#[inline]
pub(crate) fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    kernels::axpy(y, a, x);
}

/// `y += a x + b z` (over the common length).
#[inline]
pub(crate) fn axpy2(y: &mut [f64], a: f64, x: &[f64], b: f64, z: &[f64]) {
    kernels::axpy2(y, a, x, b, z);
}

/// `aᵀ b` (over the common length).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    kernels::dot(a, b)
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
