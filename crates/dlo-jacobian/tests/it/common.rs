//! Seeded synthetic data from a known Jacobian, shared by the integration tests.

use dlo_jacobian::{Estimator, SampleWindow, record};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Gripper DOF of the recovery and robustness tests' data.
pub(crate) const M: usize = 4;
/// Tracked coordinates of the recovery and robustness tests' data (10 points).
pub(crate) const D: usize = 30;

/// The tests' random generator, seeded.
pub(crate) fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A standard normal draw.
pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// A random `d x m` Jacobian with entries N(0, 1).
pub(crate) fn jacobian(rng: &mut ChaCha8Rng, d: usize, m: usize) -> DMatrix<f64> {
    DMatrix::from_fn(d, m, |_, _| normal(rng))
}

/// One sample: `dr ~ N(0, step² I)`, `dc = A dr + N(0, noise² I)`.
pub(crate) fn sample(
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
pub(crate) fn feed(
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
pub(crate) fn rel_err(got: &DMatrix<f64>, want: &DMatrix<f64>) -> f64 {
    (got - want).norm() / want.norm()
}

/// `||G A - I||_F`: how well an inverse model undoes the true Jacobian.
pub(crate) fn inverse_error(g: &DMatrix<f64>, a: &DMatrix<f64>) -> f64 {
    let m = a.ncols();
    (g * a - DMatrix::identity(m, m)).norm()
}

/// The window as nalgebra matrices `(X = dC, n x d; Y = dR, n x m)`.
pub(crate) fn window_matrices(w: &SampleWindow) -> (DMatrix<f64>, DMatrix<f64>) {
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
pub(crate) fn min_norm_inverse(x: &DMatrix<f64>, y: &DMatrix<f64>, rcond: f64) -> DMatrix<f64> {
    let svd = x.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let pinv = svd.pseudo_inverse(rcond * smax).unwrap(); // d x n
    (pinv * y).transpose()
}

/// A cable-like forward Jacobian (`d x 4`, `d` a multiple of 3), the structure
/// of the refit benchmark: point `p` of `N_t = d / 3`, at arc fraction `t`,
/// follows the gripper's translation with weight `(1 - t)²` and its yaw with a
/// lever arm growing along the cable, plus a small random part.
pub(crate) fn cable_jacobian(rng: &mut ChaCha8Rng, d: usize) -> DMatrix<f64> {
    let nt = d / 3;
    let mut a = DMatrix::zeros(d, 4);
    for p in 0..nt {
        let t = p as f64 / (nt.max(2) - 1) as f64;
        let w = (1.0 - t).powi(2);
        for i in 0..3 {
            a[(3 * p + i, i)] = w;
            for k in 0..4 {
                a[(3 * p + i, k)] += 0.1 * (2.0 * rng.random::<f64>() - 1.0);
            }
        }
        a[(3 * p, 3)] += -200.0 * t * w;
        a[(3 * p + 1, 3)] += 100.0 * t * w;
    }
    a
}

/// A cable-like sample: `dr` of ~0.05 mm / 5e-4 rad, `dc = A dr` plus uniform
/// noise of amplitude `noise`.
pub(crate) fn cable_sample(
    rng: &mut ChaCha8Rng,
    a: &DMatrix<f64>,
    noise: f64,
) -> (Vec<f64>, Vec<f64>) {
    let mut u = || 2.0 * rng.random::<f64>() - 1.0;
    let dr = [0.05 * u(), 0.05 * u(), 0.05 * u(), 5e-4 * u()];
    let mut dc = a * DVector::from_column_slice(&dr);
    for v in dc.iter_mut() {
        *v += noise * u();
    }
    (dr.to_vec(), dc.as_slice().to_vec())
}
