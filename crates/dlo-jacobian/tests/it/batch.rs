//! The batch estimators against independent routes, window edge cases and the
//! drift of the incremental statistics.

use dlo_jacobian::*;
use nalgebra::{DMatrix, DVector};

use crate::common::*;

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
    assert_eq!(est.last_route(), Some(InverseLsRoute::Eigendecomposition));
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
    assert_eq!(plain.last_route(), Some(InverseLsRoute::Certified));
    let (x, y) = window_matrices(&w);
    let want = min_norm_inverse(&x, &y, 1e-7);
    let err = rel_err(plain.inverse().unwrap(), &want);
    assert!(err < 1e-10, "{err:e}");
    let svd = x.clone().svd(false, false);
    let cond = svd.singular_values.max() / svd.singular_values.min();
    // The certified route estimates the condition number (Lanczos); the
    // eigenvalue route computes it.
    assert!((report.condition_number - cond).abs() < 1e-3 * cond);
    let mut exact = InverseLeastSquares::new(m, d, with_certify(false)).unwrap();
    let exact_report = exact.refit(&w).unwrap();
    assert_eq!(exact.last_route(), Some(InverseLsRoute::Eigenvalues));
    assert!((exact_report.condition_number - cond).abs() < 1e-8 * cond);
    // (Its statistics are rebuilt from the window, not the running ones.)
    assert!(rel_err(exact.inverse().unwrap(), plain.inverse().unwrap()) < 1e-12);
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

/// A window whose `X` (`n x d`) has exactly the singular values `sigma`
/// (`X = U diag(σ) Vᵀ` with random orthonormal `U`, `V`), and random `Y`.
fn window_with_singular_values(seed: u64, n: usize, sigma: &[f64]) -> SampleWindow {
    let (m, d) = (4, sigma.len());
    let mut r = rng(seed);
    let u = DMatrix::from_fn(n, d, |_, _| normal(&mut r)).qr().q();
    let v = DMatrix::from_fn(d, d, |_, _| normal(&mut r)).qr().q();
    let x = u * DMatrix::from_diagonal(&DVector::from_column_slice(sigma)) * v.transpose();
    let mut w = SampleWindow::new(m, d, n).unwrap();
    for i in 0..n {
        let dr: Vec<f64> = (0..m).map(|_| normal(&mut r)).collect();
        let dc: Vec<f64> = x.row(i).iter().copied().collect();
        w.push(&dr, &dc).unwrap();
    }
    w
}

fn with_certify(certify: bool) -> InverseLsConfig {
    InverseLsConfig {
        certify,
        ..Default::default()
    }
}

#[test]
fn certified_route_equals_the_eigen_route_on_well_conditioned_data() {
    // Cable-like noisy data: full numerical rank, the usual case.
    for (d, n, noise, ridge) in [
        (60, 2000, 1e-3, 0.0),
        (150, 1000, 1e-2, 0.0),
        (60, 500, 1e-3, 1e-6),
    ] {
        let mut r = rng(40 + d as u64);
        let a = cable_jacobian(&mut r, d);
        let mut w = SampleWindow::new(4, d, n).unwrap();
        let config = |certify| InverseLsConfig {
            certify,
            ridge,
            ..Default::default()
        };
        let mut fast = InverseLeastSquares::new(4, d, config(true)).unwrap();
        let mut slow = InverseLeastSquares::new(4, d, config(false)).unwrap();
        for _ in 0..n {
            let (dr, dc) = cable_sample(&mut r, &a, noise);
            let s = Sample { dr: &dr, dc: &dc };
            fast.observe(s, None).unwrap();
            slow.observe(s, None).unwrap();
            w.push(&dr, &dc).unwrap();
        }
        let rf = fast.refit(&w).unwrap();
        let rs = slow.refit(&w).unwrap();
        assert_eq!(fast.last_route(), Some(InverseLsRoute::Certified));
        assert_eq!(slow.last_route(), Some(InverseLsRoute::Eigenvalues));
        assert_eq!((rf.rank, rs.rank), (d, d));
        let (gf, gs) = (fast.inverse().unwrap(), slow.inverse().unwrap());
        if ridge == 0.0 {
            // The same Cholesky solve of the same matrix: the same bits.
            assert_eq!(gf, gs, "d = {d}");
            assert_eq!(rf.residual_rms, rs.residual_rms);
        } else {
            // ρ = ridge λ_max, with λ_max from Lanczos instead of the eigensolver.
            let err = rel_err(gf, gs);
            assert!(err < 1e-12, "d = {d}: {err:e}");
        }
        let cond_err = rf.condition_number / rs.condition_number - 1.0;
        println!(
            "d = {d}: condition {} (estimate) vs {}: {cond_err:e}",
            rf.condition_number, rs.condition_number
        );
        assert!(cond_err.abs() < 1e-3, "d = {d}: {cond_err:e}");
        // And both are the minimum-norm solution (checked against nalgebra's SVD).
        if ridge == 0.0 {
            let (x, y) = window_matrices(&w);
            let want = min_norm_inverse(&x, &y, 1e-7);
            let err = rel_err(gf, &want);
            assert!(err < 1e-8, "d = {d}: {err:e}");
        }
    }
}

#[test]
fn smallest_singular_value_at_the_rcond_edge_takes_the_right_route() {
    // d = 20: 19 singular values from 1 down to 1e-2, and the smallest at a
    // chosen multiple of rcond σ_max = 1e-7.
    let (n, d) = (80, 20);
    let rcond = 1e-7;
    for (factor, route, rank) in [
        (0.5, InverseLsRoute::Eigendecomposition, d - 1),
        (0.9, InverseLsRoute::Eigendecomposition, d - 1),
        // Kept, but too close to the cut for the certificate (it needs a
        // margin of about 2 (d + 1) eps tr(XᵀX) above the cut).
        (1.2, InverseLsRoute::Eigenvalues, d),
        // Kept and certified.
        (30.0, InverseLsRoute::Certified, d),
    ] {
        let mut sigma: Vec<f64> = (0..d - 1)
            .map(|i| 10f64.powf(-2.0 * i as f64 / (d - 2) as f64))
            .collect();
        sigma.push(factor * rcond);
        let w = window_with_singular_values(50, n, &sigma);
        let mut fast = InverseLeastSquares::new(4, d, with_certify(true)).unwrap();
        let mut slow = InverseLeastSquares::new(4, d, with_certify(false)).unwrap();
        let rf = fast.refit(&w).unwrap();
        let rs = slow.refit(&w).unwrap();
        assert_eq!(fast.last_route(), Some(route), "σ_min = {factor} rcond");
        assert_eq!((rf.rank, rs.rank), (rank, rank), "σ_min = {factor} rcond");
        let (gf, gs) = (fast.inverse().unwrap(), slow.inverse().unwrap());
        if route == InverseLsRoute::Certified {
            assert_eq!(gf, gs);
        } else {
            // Not certified: the certified estimator ran the eigen route itself.
            assert_eq!(gf, gs, "σ_min = {factor} rcond");
            assert_eq!(rf, rs);
        }
        let (x, y) = window_matrices(&w);
        let want = min_norm_inverse(&x, &y, rcond);
        let err = rel_err(gf, &want);
        // The Gram route loses accuracy like κ² eps in the direction of the
        // smallest kept singular value.
        let kappa = sigma[0] / sigma[rank - 1];
        let tol = (1e3 * kappa * kappa * f64::EPSILON).max(1e-10);
        println!(
            "σ_min = {factor} rcond: route {route:?}, error vs SVD {err:e} (tolerance {tol:e})"
        );
        if tol < 0.1 {
            assert!(err < tol, "σ_min = {factor} rcond: {err:e}");
        }
    }
}

#[test]
fn condition_estimate_is_within_a_tenth_of_a_percent() {
    // The certified route's Lanczos estimate against the exact one, on data of
    // several kinds: cable-like at three noise levels, Gaussian, and a spread
    // spectrum.
    let mut cases: Vec<(String, SampleWindow)> = Vec::new();
    for (d, n, noise) in [(150, 3000, 1e-1), (150, 3000, 1e-3), (90, 1000, 1e-5)] {
        let mut r = rng(60 + d as u64);
        let a = cable_jacobian(&mut r, d);
        let mut w = SampleWindow::new(4, d, n).unwrap();
        for _ in 0..n {
            let (dr, dc) = cable_sample(&mut r, &a, noise);
            w.push(&dr, &dc).unwrap();
        }
        cases.push((format!("cable d={d} noise={noise:e}"), w));
    }
    let mut r = rng(61);
    let mut w = SampleWindow::new(4, 100, 400).unwrap();
    for _ in 0..400 {
        let dr: Vec<f64> = (0..4).map(|_| normal(&mut r)).collect();
        let dc: Vec<f64> = (0..100).map(|_| normal(&mut r)).collect();
        w.push(&dr, &dc).unwrap();
    }
    cases.push(("gaussian d=100".into(), w));
    let sigma: Vec<f64> = (0..64)
        .map(|i| 10f64.powf(-4.0 * i as f64 / 63.0))
        .collect();
    cases.push((
        "spread d=64".into(),
        window_with_singular_values(62, 200, &sigma),
    ));
    for (name, w) in &cases {
        let d = w.d();
        let mut fast = InverseLeastSquares::new(4, d, with_certify(true)).unwrap();
        let mut slow = InverseLeastSquares::new(4, d, with_certify(false)).unwrap();
        let rf = fast.refit(w).unwrap();
        let rs = slow.refit(w).unwrap();
        assert_eq!(fast.last_route(), Some(InverseLsRoute::Certified), "{name}");
        let err = rf.condition_number / rs.condition_number - 1.0;
        println!(
            "{name}: condition {:.6e} vs {:.6e}: {err:e}",
            rf.condition_number, rs.condition_number
        );
        assert!(err.abs() < 1e-3, "{name}: {err:e}");
        // A Ritz value never overshoots: the estimate is at most the exact
        // value (up to rounding).
        assert!(err < 1e-9, "{name}: {err:e}");
    }
}

#[test]
fn refit_timing_does_not_change_the_statistics() {
    // The rank-one updates are batched; a refit flushes a partial batch. The
    // statistics (and so the model) must not depend on where those cuts fall.
    let (m, d) = (4, 45);
    let mut r = rng(70);
    let a = jacobian(&mut r, d, m);
    let mut w = SampleWindow::new(m, d, 300).unwrap();
    let mut often = InverseLeastSquares::new(m, d, InverseLsConfig::default()).unwrap();
    let mut once = InverseLeastSquares::new(m, d, InverseLsConfig::default()).unwrap();
    for i in 0..1000 {
        let (dr, dc) = sample(&mut r, &a, 1.0, 0.01);
        let evicted = if w.is_full() { w.oldest() } else { None };
        let s = Sample { dr: &dr, dc: &dc };
        often.observe(s, evicted).unwrap();
        once.observe(s, evicted).unwrap();
        w.push(&dr, &dc).unwrap();
        if i % 7 == 3 && w.len() > 50 {
            often.refit(&w).unwrap();
        }
    }
    let ro = often.refit(&w).unwrap();
    let r1 = once.refit(&w).unwrap();
    assert!(!ro.recomputed_statistics && !r1.recomputed_statistics);
    assert_eq!(often.inverse().unwrap(), once.inverse().unwrap());
    assert_eq!(ro, r1);
}

#[test]
fn the_model_scales_with_the_data_down_to_tiny_and_up_to_huge_values() {
    // dc scaled by s scales G by 1 / s; the certified route must not care
    // (its bounds, norms and Lanczos recurrences are computed scaled).
    let (m, d, n) = (4, 30, 200);
    let mut r = rng(80);
    let a = jacobian(&mut r, d, m);
    let data: Vec<_> = (0..n).map(|_| sample(&mut r, &a, 1.0, 0.01)).collect();
    let fit = |scale: f64| {
        let mut w = SampleWindow::new(m, d, n).unwrap();
        let mut est = InverseLeastSquares::new(m, d, InverseLsConfig::default()).unwrap();
        for (dr, dc) in &data {
            let dc: Vec<f64> = dc.iter().map(|v| v * scale).collect();
            record(&mut w, &mut est, dr, &dc).unwrap();
        }
        let report = est.refit(&w).unwrap();
        (
            est.inverse().unwrap() * scale,
            report,
            est.last_route().unwrap(),
        )
    };
    let (g1, r1, route1) = fit(1.0);
    assert_eq!(route1, InverseLsRoute::Certified);
    for scale in [1e-140, 1e-100, 1e100] {
        let (g, report, route) = fit(scale);
        assert_eq!(report.rank, r1.rank, "scale {scale:e}");
        assert_eq!(route, InverseLsRoute::Certified, "scale {scale:e}");
        // Scaling rounds the data, which moves G by about κ² eps.
        let err = rel_err(&g, &g1);
        let tol = 100.0 * r1.condition_number.powi(2) * f64::EPSILON;
        assert!(err < tol, "scale {scale:e}: {err:e} > {tol:e} ({route:?})");
        assert!(g.iter().all(|v| v.is_finite()));
        let cond_err = (report.condition_number / r1.condition_number - 1.0).abs();
        assert!(cond_err < 1e-3, "scale {scale:e}: {cond_err:e}");
    }
}
