//! The batch estimators against independent routes, window edge cases and the
//! drift of the incremental statistics.

mod common;

use common::*;
use dlo_jacobian::*;
use nalgebra::{DMatrix, DVector};

/// `X` of rank 4 with `d = 30` (n = 200), `Y` not in the span of `X`: the
/// minimum-norm solution is unique and the rank cut matters.
fn rank_deficient_window(seed: u64) -> SampleWindow {
    let (m, d, n) = (4, 30, 200);
    let mut r = rng(seed);
    let basis = DMatrix::from_fn(4, d, |_, _| normal(&mut r)); // 4 directions in R^d
    let mut w = SampleWindow::new(m, d, n).unwrap();
    for _ in 0..n {
        let coef = DVector::from_fn(4, |_, _| normal(&mut r));
        let dc = basis.transpose() * &coef;
        let dr: Vec<f64> = (0..m).map(|_| normal(&mut r)).collect();
        w.push(&dr, dc.as_slice()).unwrap();
    }
    w
}

#[test]
fn inverse_ls_is_the_minimum_norm_solution_on_rank_deficient_data() {
    let w = rank_deficient_window(21);
    let mut est = InverseLeastSquares::new(4, 30, InverseLsConfig::default()).unwrap();
    // The samples were pushed without the estimator: the refit must notice and
    // rebuild its statistics from the window.
    let report = est.refit(&w).unwrap();
    assert!(report.recomputed_statistics);
    assert_eq!(report.rank, 4);
    let (x, y) = window_matrices(&w);
    let want = min_norm_inverse(&x, &y, 1e-7);
    let got = est.inverse().unwrap();
    let err = rel_err(got, &want);
    assert!(err < 1e-10, "relative error vs nalgebra SVD: {err:e}");
    // Minimum norm: every row of G lies in the row space of X (span of 4 rows).
    let svd = x.clone().svd(false, true);
    let v_t = svd.v_t.unwrap();
    let kept = v_t.rows(0, 4).into_owned(); // 4 x d
    let projected = got * kept.transpose() * &kept;
    assert!((got - projected).norm() < 1e-10 * got.norm());
    // The residual matches a direct computation.
    let resid = &y - &x * got.transpose();
    let rms = (resid.norm_squared() / w.len() as f64).sqrt();
    assert!(
        (report.residual_rms - rms).abs() < 1e-9 * rms,
        "{} vs {rms}",
        report.residual_rms
    );
    // The condition number is the ratio of the kept singular values.
    let s = &svd.singular_values;
    let cond = s[0] / s[3];
    assert!((report.condition_number - cond).abs() < 1e-6 * cond);
}

#[test]
fn inverse_ls_with_ridge_matches_the_damped_normal_equations() {
    let w = rank_deficient_window(22);
    let ridge = 1e-3;
    let mut est = InverseLeastSquares::new(
        4,
        30,
        InverseLsConfig {
            ridge,
            ..Default::default()
        },
    )
    .unwrap();
    est.refit(&w).unwrap();
    let (x, y) = window_matrices(&w);
    let s = x.clone().svd(false, false).singular_values;
    let rho = ridge * s[0] * s[0];
    // On the row space: Gᵀ = V diag(σ / (σ² + ρ)) Uᵀ Y, computed from the SVD.
    let svd = x.clone().svd(true, true);
    let u = svd.u.unwrap();
    let v_t = svd.v_t.unwrap();
    let mut gt = DMatrix::zeros(30, 4);
    for i in 0..4 {
        let sig = svd.singular_values[i];
        let coef = sig / (sig * sig + rho);
        gt += coef * v_t.row(i).transpose() * (u.column(i).transpose() * &y);
    }
    assert!(rel_err(est.inverse().unwrap(), &gt.transpose()) < 1e-9);
}

#[test]
fn capacity_one_window() {
    let (m, d) = (4, 9);
    let mut r = rng(23);
    let a = jacobian(&mut r, d, m);
    let mut w = SampleWindow::new(m, d, 1).unwrap();
    let mut wf = SampleWindow::new(m, d, 1).unwrap();
    let mut inv = InverseLeastSquares::new(m, d, InverseLsConfig::default()).unwrap();
    let mut fwd = ForwardLeastSquares::new(m, d, ForwardLsConfig::default()).unwrap();
    for _ in 0..5 {
        let (dr, dc) = sample(&mut r, &a, 1.0, 0.0);
        record(&mut w, &mut inv, &dr, &dc).unwrap();
        record(&mut wf, &mut fwd, &dr, &dc).unwrap();
        let report = inv.refit(&w).unwrap();
        assert_eq!(report.samples, 1);
        assert_eq!(report.rank, 1);
        // One sample: G = dr dcᵀ / |dc|².
        let s = w.newest().unwrap();
        let dcv = DVector::from_column_slice(s.dc);
        let want = DVector::from_column_slice(s.dr) * dcv.transpose() / dcv.norm_squared();
        assert!(rel_err(inv.inverse().unwrap(), &want) < 1e-12);
        assert!(report.residual_rms < 1e-6);
        // The forward model needs m = 4 samples.
        assert_eq!(
            fwd.refit(&wf).unwrap_err(),
            JacobianError::TooFewSamples { have: 1, need: 4 }
        );
        assert!(fwd.inverse().is_none());
    }
}

#[test]
fn window_not_yet_full() {
    let (m, d) = (4, 12);
    let mut r = rng(24);
    let a = jacobian(&mut r, d, m);
    let mut w = SampleWindow::new(m, d, 1000).unwrap();
    let mut inv = InverseLeastSquares::new(m, d, InverseLsConfig::default()).unwrap();
    feed(&mut r, &mut w, &mut inv, &a, 10, 0.05);
    assert!(!w.is_full());
    let report = inv.refit(&w).unwrap();
    assert!(!report.recomputed_statistics);
    assert_eq!(report.samples, 10);
    let (x, y) = window_matrices(&w);
    let want = min_norm_inverse(&x, &y, 1e-7);
    assert_eq!(report.rank, 10); // 10 noisy samples in R^12
    assert!(rel_err(inv.inverse().unwrap(), &want) < 1e-8);
    // The forward model, checked against the normal equations.
    let mut fwd = ForwardLeastSquares::new(m, d, ForwardLsConfig::default()).unwrap();
    fwd.refit(&w).unwrap();
    let at = (y.transpose() * &y).try_inverse().unwrap() * y.transpose() * &x;
    assert!(rel_err(fwd.forward().unwrap(), &at.transpose()) < 1e-12);
}

#[test]
fn incremental_statistics_stay_close_to_a_recompute_after_100k_pushes() {
    let (m, d, cap) = (4, 30, 300);
    let mut r = rng(25);
    let a = jacobian(&mut r, d, m);
    let mut w = SampleWindow::new(m, d, cap).unwrap();
    let never = InverseLsConfig {
        recompute_every: u64::MAX,
        ..Default::default()
    };
    let mut inv = InverseLeastSquares::new(m, d, never).unwrap();
    let mut fwd = ForwardLeastSquares::new(
        m,
        d,
        ForwardLsConfig {
            recompute_every: u64::MAX,
            ..Default::default()
        },
    )
    .unwrap();
    for i in 0..100_000 {
        // Varying magnitudes make the cancellation in the downdates realistic.
        let step = if (i / 1000) % 2 == 0 { 1.0 } else { 10.0 };
        let (dr, dc) = sample(&mut r, &a, step, 0.01 * step);
        let evicted = if w.is_full() { w.oldest() } else { None };
        let s = Sample { dr: &dr, dc: &dc };
        inv.observe(s, evicted).unwrap();
        fwd.observe(s, evicted).unwrap();
        w.push(&dr, &dc).unwrap();
    }
    assert_eq!(w.evictions(), 100_000 - cap as u64);
    let drift_inv = inv.statistics_drift(&w).unwrap();
    let drift_fwd = fwd.statistics_drift(&w).unwrap();
    println!("drift after 100k pushes: inverse {drift_inv:e}, forward {drift_fwd:e}");
    assert!(drift_inv < 1e-12, "{drift_inv:e}");
    assert!(drift_fwd < 1e-12, "{drift_fwd:e}");
    // The model from the drifted statistics equals the one from fresh statistics.
    let report = inv.refit(&w).unwrap();
    assert!(!report.recomputed_statistics);
    let g_running = inv.inverse().unwrap().clone();
    inv.rebuild_statistics(&w).unwrap();
    assert_eq!(inv.statistics_drift(&w).unwrap(), 0.0);
    inv.refit(&w).unwrap();
    // Perturbation theory: a relative change δ of XᵀX moves G by about δ κ(X)².
    let kappa = report.condition_number;
    let g_err = rel_err(&g_running, inv.inverse().unwrap());
    println!("G from running vs fresh statistics: {g_err:e} (κ = {kappa:.1})");
    assert!(
        g_err < 10.0 * drift_inv.max(f64::EPSILON) * kappa * kappa,
        "{g_err:e}"
    );
}

#[test]
fn statistics_are_rebuilt_on_schedule() {
    let (m, d) = (4, 12);
    let mut r = rng(26);
    let a = jacobian(&mut r, d, m);
    let mut w = SampleWindow::new(m, d, 50).unwrap();
    let cfg = InverseLsConfig {
        recompute_every: 100,
        ..Default::default()
    };
    let mut inv = InverseLeastSquares::new(m, d, cfg).unwrap();
    feed(&mut r, &mut w, &mut inv, &a, 60, 0.01);
    assert!(!inv.refit(&w).unwrap().recomputed_statistics);
    feed(&mut r, &mut w, &mut inv, &a, 40, 0.01);
    assert!(inv.refit(&w).unwrap().recomputed_statistics); // 100 since the start
    assert!(!inv.refit(&w).unwrap().recomputed_statistics);
    feed(&mut r, &mut w, &mut inv, &a, 99, 0.01);
    assert!(!inv.refit(&w).unwrap().recomputed_statistics);
    feed(&mut r, &mut w, &mut inv, &a, 1, 0.01);
    assert!(inv.refit(&w).unwrap().recomputed_statistics);
}

#[test]
fn shrinking_data_force_a_rebuild_instead_of_trusting_cancellation() {
    // Large motions, then a full window of motions a million times smaller: the
    // downdates leave rounding residue of the old magnitude, far above the new
    // content. The estimator must rebuild rather than fit that residue.
    let (m, d) = (4, 30);
    let mut r = rng(27);
    let a = jacobian(&mut r, d, m);
    let mut w = SampleWindow::new(m, d, 100).unwrap();
    let mut inv = InverseLeastSquares::new(m, d, InverseLsConfig::default()).unwrap();
    let mut fwd = ForwardLeastSquares::new(m, d, ForwardLsConfig::default()).unwrap();
    for scale in [1e3, 1e-3] {
        for _ in 0..100 {
            let (dr, dc) = sample(&mut r, &a, scale, 0.0);
            let evicted = if w.is_full() { w.oldest() } else { None };
            let s = Sample { dr: &dr, dc: &dc };
            inv.observe(s, evicted).unwrap();
            fwd.observe(s, evicted).unwrap();
            w.push(&dr, &dc).unwrap();
        }
    }
    let report = inv.refit(&w).unwrap();
    assert!(report.recomputed_statistics);
    assert_eq!(report.rank, 4);
    let g_true = a.clone().pseudo_inverse(1e-12).unwrap();
    assert!(rel_err(inv.inverse().unwrap(), &g_true) < 1e-9);
    let report = fwd.refit(&w).unwrap();
    assert!(report.recomputed_statistics);
    assert!(rel_err(fwd.forward().unwrap(), &a) < 1e-9);
}

#[test]
fn full_rank_route_matches_the_svd_solution() {
    // Noisy data: X (400 x 30) has full numerical rank, so the estimator takes
    // its Cholesky route; compare with nalgebra's SVD of the raw X, with and
    // without ridge.
    let (m, d) = (4, 30);
    let mut r = rng(28);
    let a = jacobian(&mut r, d, m);
    let mut w = SampleWindow::new(m, d, 400).unwrap();
    let mut plain = InverseLeastSquares::new(m, d, InverseLsConfig::default()).unwrap();
    let ridge = 1e-4;
    let mut ridged = InverseLeastSquares::new(
        m,
        d,
        InverseLsConfig {
            ridge,
            ..Default::default()
        },
    )
    .unwrap();
    for _ in 0..400 {
        let (dr, dc) = sample(&mut r, &a, 1.0, 0.05);
        let s = Sample { dr: &dr, dc: &dc };
        plain.observe(s, None).unwrap();
        ridged.observe(s, None).unwrap();
        w.push(&dr, &dc).unwrap();
    }
    let report = plain.refit(&w).unwrap();
    assert_eq!(report.rank, d);
    let (x, y) = window_matrices(&w);
    let want = min_norm_inverse(&x, &y, 1e-7);
    let err = rel_err(plain.inverse().unwrap(), &want);
    assert!(err < 1e-10, "{err:e}");
    let svd = x.clone().svd(false, false);
    let cond = svd.singular_values.max() / svd.singular_values.min();
    assert!((report.condition_number - cond).abs() < 1e-8 * cond);
    let resid = &y - &x * plain.inverse().unwrap().transpose();
    let rms = (resid.norm_squared() / w.len() as f64).sqrt();
    assert!((report.residual_rms - rms).abs() < 1e-9 * rms);
    // Ridge: Gᵀ = (XᵀX + ρ I)⁻¹ XᵀY with ρ = ridge σ_max².
    let rho = ridge * svd.singular_values.max().powi(2);
    let xtx = x.transpose() * &x + rho * DMatrix::identity(d, d);
    let want = (xtx.try_inverse().unwrap() * x.transpose() * &y).transpose();
    let report = ridged.refit(&w).unwrap();
    assert!(rel_err(ridged.inverse().unwrap(), &want) < 1e-10);
    let resid = &y - &x * ridged.inverse().unwrap().transpose();
    let rms = (resid.norm_squared() / w.len() as f64).sqrt();
    assert!((report.residual_rms - rms).abs() < 1e-9 * rms);
}
