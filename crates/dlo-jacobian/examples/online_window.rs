//! Track a drifting Jacobian online: a sliding [`SampleWindow`] with periodic refits
//! (batch least squares) beside recursive least squares.
//!
//! Run it with `cargo run -p dlo-jacobian --example online_window`.
//!
//! A cable's local linear model changes as it deforms. Here the true Jacobian drifts
//! steadily, `A(t) = A0 + (t / T) D`, over `T = 1200` samples, and three models follow
//! it as a planner's would, sample by sample (each sample is pushed with
//! [`record`]):
//!
//! - `batch`: [`ForwardLeastSquares`] on a window of the last 100 samples, refitted
//!   every 25 samples (the planner's `n_max` and `t_max`);
//! - `rls`: [`RecursiveLeastSquares`] with forgetting 0.98 (a memory of about 50
//!   samples), updated at every sample, no refit needed;
//! - `stale`: the batch model fitted once on the first window and never again.
//!
//! Every 100 samples it prints each model's relative error `|A - A(t)| / |A(t)|`. It
//! returns an error unless both online models end within 5 % of the truth and well
//! below the stale model's error.

use dlo_jacobian::{
    Estimator, ForwardLeastSquares, ForwardLsConfig, RecursiveLeastSquares, RlsConfig,
    SampleWindow, record,
};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Gripper DOF.
const M: usize = 3;
/// Cable coordinates (5 tracking points).
const D: usize = 15;
/// Samples in the run.
const T: usize = 1200;
/// Window capacity (`n_max`).
const N_MAX: usize = 100;
/// Refit interval (`t_max`).
const T_MAX: usize = 25;
/// Noise on every cable coordinate (mm).
const NOISE: f64 = 1e-4;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let a0 = DMatrix::from_fn(D, M, |_, _| rng.random_range(-1.0..1.0));
    // Over the run the Jacobian moves by about half of its own size.
    let drift = DMatrix::from_fn(D, M, |_, _| rng.random_range(-0.5..0.5));
    let truth = |t: usize| &a0 + &drift * (t as f64 / T as f64);

    // The batch estimator keeps sufficient statistics of its window: it must see every
    // push and eviction of that window, which `record` guarantees.
    let mut batch_window = SampleWindow::new(M, D, N_MAX)?;
    let mut batch = ForwardLeastSquares::new(M, D, ForwardLsConfig::default())?;
    // RLS updates its model at each sample; its window only matters at a refit (none
    // here), but `record` still wants one of the same dimensions.
    let mut rls_window = SampleWindow::new(M, D, N_MAX)?;
    let rls_config = RlsConfig {
        forgetting: 0.98,
        ..RlsConfig::default()
    };
    let mut rls = RecursiveLeastSquares::new(M, D, rls_config)?;
    let mut stale: Option<DMatrix<f64>> = None;

    println!("relative model error |A - A(t)| / |A(t)|; window {N_MAX}, refit every {T_MAX}\n");
    println!(
        "{:>7} {:>10} {:>10} {:>10}",
        "sample", "batch", "rls", "stale"
    );
    let mut last = (f64::NAN, f64::NAN, f64::NAN);
    for t in 1..=T {
        // The gripper makes a small random increment; the cable answers with the
        // Jacobian of the moment, plus tracker noise.
        let dr = DVector::from_fn(M, |_, _| rng.random_range(-0.05..0.05));
        let noise = DVector::from_fn(D, |_, _| NOISE * rng.sample::<f64, _>(StandardNormal));
        let a_t = truth(t);
        let dc = &a_t * &dr + noise;
        record(&mut batch_window, &mut batch, dr.as_slice(), dc.as_slice())?;
        record(&mut rls_window, &mut rls, dr.as_slice(), dc.as_slice())?;

        // The periodic refit of the batch model, once the first window is full.
        if t >= N_MAX && t % T_MAX == 0 {
            batch.refit(&batch_window)?;
            if stale.is_none() {
                stale = batch.forward().cloned();
            }
        }

        if t % 100 == 0 {
            let err =
                |a: Option<&DMatrix<f64>>| a.map_or(f64::NAN, |a| (a - &a_t).norm() / a_t.norm());
            last = (
                err(batch.forward()),
                err(rls.forward()),
                err(stale.as_ref()),
            );
            println!("{t:>7} {:>10.4} {:>10.4} {:>10.4}", last.0, last.1, last.2);
        }
    }

    let (batch_err, rls_err, stale_err) = last;
    for (name, e) in [("batch", batch_err), ("rls", rls_err)] {
        if !(e < 0.05 && e < 0.5 * stale_err) {
            return Err(format!(
                "{name} does not follow the drift: error {e:.4} (stale model {stale_err:.4})"
            )
            .into());
        }
    }
    Ok(())
}
