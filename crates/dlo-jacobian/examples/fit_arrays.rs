//! Fit the two least-squares estimators on arrays of samples and compare them with the
//! truth.
//!
//! Run it with `cargo run -p dlo-jacobian --example fit_arrays`.
//!
//! A made-up cable of four tracking points (`d = 12` coordinates) moves linearly with a
//! 3-DOF gripper, `dc = A dr`, for a known Jacobian `A`. The example draws 200 random
//! gripper increments `dR` (one sample per row), computes the cable increments `dC`
//! with a little seeded Gaussian noise, pushes the rows into a [`SampleWindow`] and fits:
//!
//! - [`ForwardLeastSquares`]: `A` by least squares, then `G` = its damped pseudo-inverse;
//! - [`InverseLeastSquares`]: the thesis's `G` directly (`dr = G dc`), once with the
//!   default rank cut and once with a cut above the noise.
//!
//! It prints each model's relative error against the truth (`A`, and `A⁺` for `G`) and
//! how far `G A` is from the identity, and returns an error if a model is not as close
//! as it should be.
//!
//! What to take from it: the forward fit recovers `A` to the noise level. The inverse
//! fit with the default cut also keeps the 9 directions of `dc` that hold only noise
//! and fits `G` there to noise, so its `G` is some 20 % off `A⁺` although `G A` is
//! close to the identity (it still inverts the cable's real motions); a rank cut above
//! the noise (or a ridge, [`InverseLsConfig::ridge`]) removes them.

use dlo_jacobian::{
    Estimator, ForwardLeastSquares, ForwardLsConfig, InverseLeastSquares, InverseLsConfig,
    SampleWindow, record,
};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Gripper DOF.
const M: usize = 3;
/// Cable coordinates: 4 tracking points of 3 coordinates each.
const D: usize = 12;
/// Number of samples.
const N: usize = 200;
/// Largest component of a gripper increment (mm): small moves, as a planner makes.
const STEP: f64 = 0.05;
/// Standard deviation of the noise on each cable coordinate (mm).
const NOISE: f64 = 1e-4;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Every random number comes from one seeded generator: the run is reproducible.
    let mut rng = ChaCha8Rng::seed_from_u64(7);

    // The truth: a d x m Jacobian with entries in [-1, 1].
    let a_true = DMatrix::from_fn(D, M, |_, _| rng.random_range(-1.0..1.0));
    let g_true = a_true
        .clone()
        .pseudo_inverse(1e-12)
        .map_err(|e| format!("pseudo-inverse of the true A: {e}"))?;

    // The arrays: one sample per row, dR (n x m) and dC (n x d), as a robot log would
    // hold them.
    let dr = DMatrix::from_fn(N, M, |_, _| rng.random_range(-STEP..STEP));
    let noise = DMatrix::from_fn(N, D, |_, _| NOISE * rng.sample::<f64, _>(StandardNormal));
    let dc = &dr * a_true.transpose() + noise;

    // Each estimator with its own window; `record` pushes a sample to the window and
    // shows it to the estimator, keeping the two in step.
    let forward = fit(
        Box::new(ForwardLeastSquares::new(M, D, ForwardLsConfig::default())?),
        &dr,
        &dc,
    )?;
    let inverse = fit(
        Box::new(InverseLeastSquares::new(M, D, InverseLsConfig::default())?),
        &dr,
        &dc,
    )?;
    // A rank cut of 1 % of the largest singular value of dC: the noise directions
    // (about NOISE * sqrt(N), a few thousandths of it here) are dropped.
    let cut = InverseLsConfig {
        rcond: 1e-2,
        ..InverseLsConfig::default()
    };
    let inverse_cut = fit(Box::new(InverseLeastSquares::new(M, D, cut)?), &dr, &dc)?;

    println!("{N} samples, m = {M}, d = {D}, noise {NOISE:e} mm per coordinate\n");
    println!(
        "{:<28} {:>6} {:>12} {:>12} {:>12} {:>12}",
        "estimator", "rank", "residual", "|A-A*|/|A*|", "|G-G*|/|G*|", "|GA* - I|"
    );
    let identity = DMatrix::<f64>::identity(M, M);
    let mut rows = Vec::new();
    for (label, fitted) in [
        ("forward-ls", &forward),
        ("inverse-ls (default rcond)", &inverse),
        ("inverse-ls (rcond 1e-2)", &inverse_cut),
    ] {
        let a_err = fitted
            .a
            .as_ref()
            .map(|a| (a - &a_true).norm() / a_true.norm());
        let g_err = (&fitted.g - &g_true).norm() / g_true.norm();
        let ga = (&fitted.g * &a_true - &identity).norm();
        println!(
            "{label:<28} {:>6} {:>12.3e} {:>12} {:>12.3e} {:>12.3e}",
            fitted.rank,
            fitted.residual,
            a_err.map_or("-".to_string(), |e| format!("{e:.3e}")),
            g_err,
            ga
        );
        rows.push((label, a_err, g_err, ga));
    }
    println!(
        "\n(A* and G* = pinv(A*) are the truth; the residual is the fit's RMS over the window)"
    );

    // What the example promises, checked: the forward model and the cut inverse model
    // are within 1 % of the truth, and every G inverts the true A to 1 %.
    let (_, forward_a, forward_g, _) = rows[0];
    let (_, _, cut_g, _) = rows[2];
    if forward_a.is_none_or(|e| e > 0.01) || forward_g > 0.01 {
        return Err(format!(
            "forward-ls is not within 1 % of the truth: {forward_a:?}, {forward_g}"
        )
        .into());
    }
    if cut_g > 0.01 {
        return Err(format!("inverse-ls with rcond 1e-2 is {cut_g} from the truth").into());
    }
    if let Some((label, _, _, ga)) = rows.iter().find(|r| r.3 > 0.01) {
        return Err(format!("{label}: |G A - I| = {ga}").into());
    }
    Ok(())
}

/// One fitted model.
struct Fitted {
    g: DMatrix<f64>,
    a: Option<DMatrix<f64>>,
    rank: usize,
    residual: f64,
}

/// Pushes every row of `dr`, `dc` through a window into `estimator` and fits it once.
fn fit(
    mut estimator: Box<dyn Estimator>,
    dr: &DMatrix<f64>,
    dc: &DMatrix<f64>,
) -> Result<Fitted, Box<dyn std::error::Error>> {
    let mut window = SampleWindow::new(M, D, dr.nrows())?;
    for i in 0..dr.nrows() {
        // nalgebra is column-major: copy each row into a contiguous slice.
        let r: Vec<f64> = dr.row(i).iter().copied().collect();
        let c: Vec<f64> = dc.row(i).iter().copied().collect();
        record(&mut window, estimator.as_mut(), &r, &c)?;
    }
    let report = estimator.refit(&window)?;
    let g = estimator
        .inverse()
        .cloned()
        .ok_or("the estimator has no model after a successful fit")?;
    Ok(Fitted {
        g,
        a: estimator.forward().cloned(),
        rank: report.rank,
        residual: report.residual_rms,
    })
}
