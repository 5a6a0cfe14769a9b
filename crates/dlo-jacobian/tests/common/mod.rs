//! Seeded synthetic data from a known Jacobian, shared by the integration tests.
#![allow(dead_code, unreachable_pub)]

use dlo_jacobian::{Estimator, SampleWindow, record};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// A random `d x m` Jacobian with entries N(0, 1).
pub fn jacobian(rng: &mut ChaCha8Rng, d: usize, m: usize) -> DMatrix<f64> {
    DMatrix::from_fn(d, m, |_, _| normal(rng))
}

/// One sample: `dr ~ N(0, step² I)`, `dc = A dr + N(0, noise² I)`.
pub fn sample(
    rng: &mut ChaCha8Rng,
    a: &DMatrix<f64>,
    step: f64,
    noise: f64,
) -> (Vec<f64>, Vec<f64>) {
    let m = a.ncols();
    let dr = DVector::from_fn(m, |_, _| step * normal(rng));
    let mut dc = a * &dr;
    for v in dc.iter_mut() {
        *v += noise * normal(rng);
    }
    (dr.as_slice().to_vec(), dc.as_slice().to_vec())
}

/// Pushes `count` samples to the window and the estimator.
pub fn feed(
    rng: &mut ChaCha8Rng,
    window: &mut SampleWindow,
    est: &mut dyn Estimator,
    a: &DMatrix<f64>,
    count: usize,
    noise: f64,
) {
    for _ in 0..count {
        let (dr, dc) = sample(rng, a, 1.0, noise);
        record(window, est, &dr, &dc).unwrap();
    }
}

/// Relative Frobenius error.
pub fn rel_err(got: &DMatrix<f64>, want: &DMatrix<f64>) -> f64 {
    (got - want).norm() / want.norm()
}

/// `||G A - I||_F`: how well an inverse model undoes the true Jacobian.
pub fn inverse_error(g: &DMatrix<f64>, a: &DMatrix<f64>) -> f64 {
    let m = a.ncols();
    (g * a - DMatrix::identity(m, m)).norm()
}

/// The window as nalgebra matrices `(X = dC, n x d; Y = dR, n x m)`.
pub fn window_matrices(w: &SampleWindow) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = w.len();
    let mut x = DMatrix::zeros(n, w.d());
    let mut y = DMatrix::zeros(n, w.m());
    for (i, s) in w.iter().enumerate() {
        for j in 0..w.d() {
            x[(i, j)] = s.dc[j];
        }
        for k in 0..w.m() {
            y[(i, k)] = s.dr[k];
        }
    }
    (x, y)
}

/// The minimum-norm least-squares `G` (`m x d`) by an SVD of the raw `X`
/// (nalgebra: a different code path from the estimator's faer Gram route),
/// singular values at or below `rcond σ_max` dropped.
pub fn min_norm_inverse(x: &DMatrix<f64>, y: &DMatrix<f64>, rcond: f64) -> DMatrix<f64> {
    let svd = x.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let pinv = svd.pseudo_inverse(rcond * smax).unwrap(); // d x n
    (pinv * y).transpose()
}
