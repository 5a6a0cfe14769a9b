//! Every estimator recovers a known Jacobian from seeded synthetic data, with and
//! without noise; the recursive ones converge as samples arrive.

use dlo_jacobian::*;
use nalgebra::DMatrix;

use crate::common::*;

fn all_estimators() -> Vec<Box<dyn Estimator>> {
    EstimatorKind::ALL
        .iter()
        .map(|k| k.default_config().build(M, D).unwrap())
        .collect()
}

/// Fills a window of 400 samples from `a` and refits `est` once.
fn fit(est: &mut dyn Estimator, a: &DMatrix<f64>, noise: f64, seed: u64) -> FitReport {
    let mut r = rng(seed);
    let mut w = SampleWindow::new(M, D, 400).unwrap();
    feed(&mut r, &mut w, est, a, 400, noise);
    let first = est.refit(&w).unwrap();
    // Recursive estimators initialise at the first refit: show them more data.
    feed(&mut r, &mut w, est, a, 400, noise);
    let report = est.refit(&w).unwrap();
    assert!(first.rank >= 1);
    report
}

#[test]
fn noise_free_data_recover_the_map() {
    let a = jacobian(&mut rng(1), D, M);
    let g_true = a.clone().pseudo_inverse(1e-12).unwrap();
    for mut est in all_estimators() {
        let report = fit(est.as_mut(), &a, 0.0, 2);
        let g = est.inverse().unwrap();
        let ge = rel_err(g, &g_true);
        // Forward estimators damp with μ = 1e-3 σ_max: relative bias ~ (μ/σ)².
        let tol = match est.name() {
            "inverse-ls" => 1e-10,
            "broyden" => 1e-5,
            _ => 1e-5,
        };
        assert!(ge < tol, "{}: G error {ge:e} >= {tol:e}", est.name());
        if let Some(fwd) = est.forward() {
            let ae = rel_err(fwd, &a);
            // RLS keeps a trace of its prior P₀ = 1e4 I: bias ~ λⁿ / (p₀ Σ x xᵀ).
            let tol = if est.name() == "rls" { 1e-6 } else { 1e-9 };
            assert!(ae < tol, "{}: A error {ae:e}", est.name());
        }
        assert!(report.residual_rms < 1e-6, "{}: {report:?}", est.name());
    }
}

#[test]
fn noisy_data_recover_the_map() {
    // Noise of 1% of a typical |dc| entry (|A dr| ~ 2 per entry).
    let a = jacobian(&mut rng(3), D, M);
    for mut est in all_estimators() {
        let report = fit(est.as_mut(), &a, 0.02, 4);
        let g = est.inverse().unwrap();
        let ie = inverse_error(g, &a);
        assert!(ie < 2e-2, "{}: ||G A - I|| = {ie:e}", est.name());
        if let Some(fwd) = est.forward() {
            let ae = rel_err(fwd, &a);
            // Broyden with gain 0.1 averages over ~10 samples only.
            let tol = if est.name() == "broyden" { 2e-2 } else { 5e-3 };
            assert!(ae < tol, "{}: A error {ae:e}", est.name());
        }
        // The noise floor: sqrt(D) * 0.02 ≈ 0.11 per sample for forward models.
        assert!(
            report.residual_rms.is_finite() && report.residual_rms < 0.5,
            "{report:?}"
        );
    }
}

#[test]
fn rls_error_decreases_as_samples_arrive() {
    let a = jacobian(&mut rng(5), D, M);
    let mut r = rng(6);
    let mut w = SampleWindow::new(M, D, 1000).unwrap();
    let mut est = RecursiveLeastSquares::new(M, D, RlsConfig::default()).unwrap();
    let mut errors = Vec::new();
    for _ in 0..6 {
        feed(&mut r, &mut w, &mut est, &a, 5, 0.01);
        errors.push(rel_err(est.forward().unwrap(), &a));
    }
    for _ in 0..3 {
        feed(&mut r, &mut w, &mut est, &a, 300, 0.01);
        errors.push(rel_err(est.forward().unwrap(), &a));
    }
    println!("rls errors: {errors:?}");
    // Four samples determine A in the noise-free case; with noise the error keeps
    // falling (or stays at the noise floor).
    assert!(errors[0] > errors[1], "{errors:?}");
    assert!(errors[errors.len() - 1] < 1e-3, "{errors:?}");
    assert!(errors[errors.len() - 1] < errors[1] / 2.0, "{errors:?}");
}

#[test]
fn broyden_tracks_a_changing_jacobian() {
    let a1 = jacobian(&mut rng(7), D, M);
    let a2 = &a1 + 0.3 * jacobian(&mut rng(8), D, M);
    let mut r = rng(9);
    let mut w = SampleWindow::new(M, D, 200).unwrap();
    let mut est = Broyden::new(M, D, BroydenConfig::default()).unwrap();
    feed(&mut r, &mut w, &mut est, &a1, 200, 0.0);
    assert!(est.forward().is_none() && est.inverse().is_none());
    est.refit(&w).unwrap();
    assert!(rel_err(est.forward().unwrap(), &a1) < 1e-10);
    // The cable changes: the model must follow the new data.
    let mut errors = vec![rel_err(est.forward().unwrap(), &a2)];
    for _ in 0..5 {
        feed(&mut r, &mut w, &mut est, &a2, 60, 0.0);
        errors.push(rel_err(est.forward().unwrap(), &a2));
    }
    println!("broyden errors: {errors:?}");
    for k in 1..errors.len() {
        assert!(errors[k] < errors[k - 1], "not decreasing: {errors:?}");
    }
    assert!(errors[5] < 1e-3 * errors[0], "{errors:?}");
    // G follows as well.
    assert!(inverse_error(est.inverse().unwrap(), &a2) < 1e-3);
}

#[test]
fn scales_do_not_change_the_unscaled_meaning() {
    let a = jacobian(&mut rng(10), D, M);
    let scales = DofScales::new(vec![1.0, 2.0, 0.5, 0.05]).unwrap();
    let inv_unit = {
        let mut e = InverseLeastSquares::new(M, D, InverseLsConfig::default()).unwrap();
        fit(&mut e, &a, 0.01, 11);
        e.inverse().unwrap().clone()
    };
    let inv_scaled = {
        let cfg = InverseLsConfig {
            scales: Some(scales.clone()),
            ..Default::default()
        };
        let mut e = InverseLeastSquares::new(M, D, cfg).unwrap();
        fit(&mut e, &a, 0.01, 11);
        e.inverse().unwrap().clone()
    };
    // Without ridge, min-norm G = Yᵀ (X⁺)ᵀ does not depend on the scales.
    assert!(rel_err(&inv_scaled, &inv_unit) < 1e-9);
    let mut fwd = ForwardLeastSquares::new(
        M,
        D,
        ForwardLsConfig {
            scales: Some(scales),
            ..Default::default()
        },
    )
    .unwrap();
    fit(&mut fwd, &a, 0.0, 12);
    assert!(rel_err(fwd.forward().unwrap(), &a) < 1e-10);
    // G = diag(s) (A_sᵀA_s + μ² I)⁻¹ A_sᵀ with A_s = A diag(s), μ = 1e-3 σ_max(A_s).
    let s = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 2.0, 0.5, 0.05]));
    let a_s = &a * &s;
    let smax = a_s.clone().svd(false, false).singular_values.max();
    let mu2 = (1e-3 * smax).powi(2);
    let want = &s
        * (a_s.transpose() * &a_s + mu2 * DMatrix::identity(M, M))
            .try_inverse()
            .unwrap()
        * a_s.transpose();
    assert!(rel_err(fwd.inverse().unwrap(), &want) < 1e-10);
    // The damping costs accuracy in the DOF that the scale makes small.
    let ie = inverse_error(fwd.inverse().unwrap(), &a);
    assert!(ie < 1e-2, "{ie:e}");
}

#[test]
fn results_are_deterministic() {
    let a = jacobian(&mut rng(13), D, M);
    for kind in EstimatorKind::ALL {
        let run = || {
            let mut e = kind.default_config().build(M, D).unwrap();
            fit(e.as_mut(), &a, 0.01, 14);
            e.inverse().unwrap().clone()
        };
        assert_eq!(run(), run(), "{kind}");
    }
}
