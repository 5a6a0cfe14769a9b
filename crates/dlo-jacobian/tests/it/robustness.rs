//! Outliers, degenerate data, failure policy and configuration handling.

use dlo_jacobian::*;
use nalgebra::DMatrix;
use rand_chacha::ChaCha8Rng;

use crate::common::*;

/// A window of `n` samples of `a` (noise 0.01) from the generator seeded `seed`, an
/// estimator of `kind` fitted on it, and the generator to go on with.
fn fitted(
    kind: EstimatorKind,
    a: &DMatrix<f64>,
    seed: u64,
    n: usize,
) -> (ChaCha8Rng, SampleWindow, Box<dyn Estimator>) {
    fitted_with(&kind.default_config(), a, seed, n)
}

/// As [`fitted`], for the estimator `config`.
fn fitted_with(
    config: &EstimatorConfig,
    a: &DMatrix<f64>,
    seed: u64,
    n: usize,
) -> (ChaCha8Rng, SampleWindow, Box<dyn Estimator>) {
    let mut r = rng(seed);
    let mut w = SampleWindow::new(M, D, n).unwrap();
    let mut e = config.build(M, D).unwrap();
    feed(&mut r, &mut w, e.as_mut(), a, n, 0.01);
    e.refit(&w).unwrap();
    (r, w, e)
}

/// A window of 500 samples from `a` with small noise, where 10% of the samples
/// (every tenth) are gross outliers: tracking glitches whose `dc` follows an
/// unrelated map `b` at five times the size.
fn window_with_outliers(a: &DMatrix<f64>, seed: u64) -> SampleWindow {
    let mut r = rng(seed);
    let b = 5.0 * jacobian(&mut r, D, M);
    let mut w = SampleWindow::new(M, D, 500).unwrap();
    for i in 0..500 {
        let map = if i % 10 == 3 { &b } else { a };
        let (dr, dc) = sample(&mut r, map, 1.0, 0.01);
        w.push(&dr, &dc).unwrap();
    }
    w
}

#[test]
fn robust_ls_resists_ten_percent_gross_outliers() {
    let a = jacobian(&mut rng(31), D, M);
    let w = window_with_outliers(&a, 32);
    let mut plain = ForwardLeastSquares::new(M, D, ForwardLsConfig::default()).unwrap();
    plain.refit(&w).unwrap();
    let plain_err = rel_err(plain.forward().unwrap(), &a);
    for loss in [RobustLoss::huber(), RobustLoss::cauchy()] {
        let cfg = RobustLsConfig {
            loss,
            ..Default::default()
        };
        let mut robust = RobustLeastSquares::new(M, D, cfg).unwrap();
        robust.refit(&w).unwrap();
        let robust_err = rel_err(robust.forward().unwrap(), &a);
        let info = robust.last_fit().unwrap();
        println!(
            "10% outliers: plain forward LS A error {plain_err:.3e}, robust ({loss:?}) {robust_err:.3e}, {info:?}"
        );
        assert!(
            plain_err > 0.1,
            "the outliers should ruin plain LS: {plain_err}"
        );
        assert!(robust_err < 2e-2, "{loss:?}: {robust_err}");
        assert!(robust_err < plain_err / 20.0);
        assert!(info.converged);
        // About the outlier fraction is down-weighted.
        assert!(
            (0.08..0.2).contains(&info.downweighted_fraction),
            "{info:?}"
        );
        assert!(inverse_error(robust.inverse().unwrap(), &a) < 2e-2);
    }
    // Cauchy (redescending) is closer than Huber on gross outliers.
}

#[test]
fn robust_ls_on_clean_data_equals_plain_ls() {
    let a = jacobian(&mut rng(33), D, M);
    let mut r = rng(34);
    let mut w = SampleWindow::new(M, D, 300).unwrap();
    for _ in 0..300 {
        let (dr, dc) = sample(&mut r, &a, 1.0, 0.0);
        w.push(&dr, &dc).unwrap();
    }
    let mut robust = RobustLeastSquares::new(M, D, RobustLsConfig::default()).unwrap();
    robust.refit(&w).unwrap();
    assert!(rel_err(robust.forward().unwrap(), &a) < 1e-10);
}

#[test]
fn too_few_samples_and_empty_windows_are_typed_errors() {
    let w = SampleWindow::new(M, D, 10).unwrap();
    for kind in EstimatorKind::ALL {
        let mut e = kind.default_config().build(M, D).unwrap();
        let err = e.refit(&w).unwrap_err();
        assert!(
            matches!(err, JacobianError::TooFewSamples { have: 0, .. }),
            "{kind}: {err:?}"
        );
        assert!(e.inverse().is_none(), "{kind}");
        assert!(e.propose(&[0.0; D]).unwrap().is_none());
    }
}

#[test]
fn rank_deficient_data_keep_the_last_good_model() {
    let a = jacobian(&mut rng(35), D, M);
    for kind in EstimatorKind::ALL {
        let (mut r, mut w, mut e) = fitted(kind, &a, 36, 100);
        let good = e.inverse().unwrap().clone();
        // Now the gripper only moves along its first DOF, and the cable not at
        // all for the inverse model: neither model is determined.
        for _ in 0..100 {
            let dr = [normal(&mut r), 0.0, 0.0, 0.0];
            let dc = if kind == EstimatorKind::InverseLs {
                vec![0.0; D]
            } else {
                (&a * nalgebra::DVector::from_column_slice(&dr))
                    .as_slice()
                    .to_vec()
            };
            record(&mut w, e.as_mut(), &dr, &dc).unwrap();
        }
        let g_after_observe = e.inverse().unwrap().clone();
        let a_before = e.forward().cloned();
        match kind {
            EstimatorKind::ForwardLs => {
                // The first DOF's column from the new data, the others kept.
                let rep = e.refit(&w).unwrap();
                assert_eq!(rep.rank, 1);
                let (new, old) = (e.forward().unwrap(), a_before.unwrap());
                assert!(rel_err(&new.columns(0, 1).into(), &a.columns(0, 1).into()) < 1e-10);
                assert!(
                    rel_err(&new.columns(1, M - 1).into(), &old.columns(1, M - 1).into()) < 1e-12
                );
                // Refused as the other batch models are, with the option off.
                let off = EstimatorConfig::ForwardLs(ForwardLsConfig {
                    keep_unexcited: false,
                    ..ForwardLsConfig::default()
                });
                let (mut r_off, mut w_off, mut e_off) = fitted_with(&off, &a, 36, 100);
                let good_off = e_off.inverse().unwrap().clone();
                for _ in 0..100 {
                    let dr = [normal(&mut r_off), 0.0, 0.0, 0.0];
                    let dc = (&a * nalgebra::DVector::from_column_slice(&dr))
                        .as_slice()
                        .to_vec();
                    record(&mut w_off, e_off.as_mut(), &dr, &dc).unwrap();
                }
                let err = e_off.refit(&w_off).unwrap_err();
                assert!(
                    matches!(err, JacobianError::RankDeficient { .. }),
                    "{err:?}"
                );
                assert_eq!(e_off.inverse().unwrap(), &good_off);
            }
            EstimatorKind::Rls | EstimatorKind::Broyden => {
                // Recursive models keep a valid (if stale) model; refit reports it.
                let rep = e.refit(&w).unwrap();
                assert!(rep.rank >= 1);
            }
            _ => {
                let err = e.refit(&w).unwrap_err();
                assert!(
                    matches!(err, JacobianError::RankDeficient { .. }),
                    "{kind}: {err:?}"
                );
                assert_eq!(e.inverse().unwrap(), &good, "{kind}: last good G must stay");
                assert_eq!(g_after_observe, good);
            }
        }
        assert!(e.inverse().unwrap().iter().all(|v| v.is_finite()), "{kind}");
    }
}

#[test]
fn non_finite_and_misshaped_inputs_are_rejected_without_change() {
    let a = jacobian(&mut rng(37), D, M);
    for kind in EstimatorKind::ALL {
        let (mut r, mut w, mut e) = fitted(kind, &a, 38, 50);
        feed(&mut r, &mut w, e.as_mut(), &a, 5, 0.01);
        let before = e.inverse().unwrap().clone();
        let mut dc = vec![0.5; D];
        dc[7] = f64::NAN;
        let err = record(&mut w, e.as_mut(), &[1.0; M], &dc).unwrap_err();
        assert!(matches!(
            err,
            JacobianError::NonFinite {
                field: "dc",
                index: 7,
                ..
            }
        ));
        let err = e
            .observe(
                Sample {
                    dr: &[f64::INFINITY, 0.0, 0.0, 0.0],
                    dc: &[0.0; D],
                },
                None,
            )
            .unwrap_err();
        assert!(
            matches!(
                err,
                JacobianError::NonFinite {
                    field: "dr",
                    index: 0,
                    ..
                }
            ),
            "{err:?}"
        );
        let err = e
            .observe(
                Sample {
                    dr: &[1.0; 3],
                    dc: &[0.0; D],
                },
                None,
            )
            .unwrap_err();
        assert!(matches!(
            err,
            JacobianError::DimensionMismatch {
                field: "dr",
                expected: 4,
                got: 3
            }
        ));
        assert_eq!(e.inverse().unwrap(), &before, "{kind}");
        assert_eq!(w.len(), 50);
        // A window of other dimensions is refused.
        let other = SampleWindow::new(M, D + 3, 5).unwrap();
        assert!(matches!(
            e.refit(&other),
            Err(JacobianError::DimensionMismatch { .. })
        ));
        // And the estimator still works.
        e.refit(&w).unwrap();
        assert!(
            e.propose(&[0.1; D])
                .unwrap()
                .unwrap()
                .iter()
                .all(|v| v.is_finite())
        );
    }
}

#[test]
fn overflowing_samples_give_errors_not_nan() {
    let a = jacobian(&mut rng(39), D, M);
    for kind in EstimatorKind::ALL {
        let (_, mut w, mut e) = fitted(kind, &a, 40, 20);
        let good = e.inverse().unwrap().clone();
        // Finite but huge: the squares overflow.
        let big = vec![1e300; D];
        let res = record(&mut w, e.as_mut(), &[1e300, 0.0, 0.0, 0.0], &big);
        if res.is_ok() {
            let res = e.refit(&w);
            assert!(res.is_err(), "{kind}: {res:?}");
        }
        let g = e.inverse().unwrap();
        assert!(g.iter().all(|v| v.is_finite()), "{kind}");
        if !matches!(kind, EstimatorKind::Rls | EstimatorKind::Broyden) {
            assert_eq!(g, &good, "{kind}");
        }
    }
}

#[test]
fn reset_forgets_everything() {
    let a = jacobian(&mut rng(41), D, M);
    for kind in EstimatorKind::ALL {
        let (mut r, mut w, mut e) = fitted(kind, &a, 42, 50);
        e.reset();
        assert!(e.inverse().is_none() && e.forward().is_none(), "{kind}");
        w.clear();
        feed(&mut r, &mut w, e.as_mut(), &a, 50, 0.0);
        e.refit(&w).unwrap();
        feed(&mut r, &mut w, e.as_mut(), &a, 50, 0.0);
        e.refit(&w).unwrap();
        assert!(inverse_error(e.inverse().unwrap(), &a) < 1e-4, "{kind}");
    }
}

#[test]
fn rls_covariance_does_not_wind_up_without_excitation() {
    let a = jacobian(&mut rng(43), D, M);
    let cfg = RlsConfig {
        forgetting: 0.98,
        ..Default::default()
    };
    let max_trace = cfg.max_covariance_trace;
    let mut e = RecursiveLeastSquares::new(M, D, cfg).unwrap();
    let mut r = rng(44);
    let mut w = SampleWindow::new(M, D, 100).unwrap();
    feed(&mut r, &mut w, &mut e, &a, 100, 0.01);
    // Only the first DOF moves for a long time: without the guard the other
    // directions of P would grow as 0.98^-5000.
    for _ in 0..5000 {
        let dr = [normal(&mut r), 0.0, 0.0, 0.0];
        let dc = (&a * nalgebra::DVector::from_column_slice(&dr))
            .as_slice()
            .to_vec();
        record(&mut w, &mut e, &dr, &dc).unwrap();
        assert!(e.covariance().trace() <= max_trace * (1.0 + 1e-12));
    }
    assert!(e.covariance().iter().all(|v| v.is_finite()));
    // A full-excitation sample afterwards does not blow the model up.
    feed(&mut r, &mut w, &mut e, &a, 200, 0.01);
    assert!(rel_err(e.forward().unwrap(), &a) < 1e-2);
}

#[test]
fn broyden_dead_zone_ignores_tiny_motions() {
    let a = jacobian(&mut rng(45), D, M);
    let mut e = Broyden::new(M, D, BroydenConfig::default()).unwrap();
    let mut r = rng(46);
    let mut w = SampleWindow::new(M, D, 50).unwrap();
    feed(&mut r, &mut w, &mut e, &a, 50, 0.01);
    e.refit(&w).unwrap();
    let before = e.forward().unwrap().clone();
    // Below the dead zone (1e-4), with a wildly wrong dc.
    record(&mut w, &mut e, &[5e-5, 0.0, 0.0, 0.0], &[3.0; D]).unwrap();
    assert_eq!(e.forward().unwrap(), &before);
    assert_eq!(e.updates(), 0);
    record(&mut w, &mut e, &[5e-4, 0.0, 0.0, 0.0], &[3.0; D]).unwrap();
    assert_ne!(e.forward().unwrap(), &before);
    assert_eq!(e.updates(), 1);
}

#[test]
fn configs_validate_and_name_the_field() {
    let cases: Vec<(EstimatorConfig, &str)> = vec![
        (
            EstimatorConfig::InverseLs(InverseLsConfig {
                rcond: 1e-12,
                ..Default::default()
            }),
            "rcond",
        ),
        (
            EstimatorConfig::InverseLs(InverseLsConfig {
                ridge: -1.0,
                ..Default::default()
            }),
            "ridge",
        ),
        (
            EstimatorConfig::ForwardLs(ForwardLsConfig {
                damping: f64::NAN,
                ..Default::default()
            }),
            "damping",
        ),
        (
            EstimatorConfig::Rls(RlsConfig {
                forgetting: 1.5,
                ..Default::default()
            }),
            "forgetting",
        ),
        (
            EstimatorConfig::Rls(RlsConfig {
                max_covariance_trace: 1.0,
                ..Default::default()
            }),
            "max_covariance_trace",
        ),
        (
            EstimatorConfig::Broyden(BroydenConfig {
                gain: 0.0,
                ..Default::default()
            }),
            "gain",
        ),
        (
            EstimatorConfig::RobustLs(RobustLsConfig {
                loss: RobustLoss::Cauchy { c: -2.0 },
                ..Default::default()
            }),
            "loss.c",
        ),
        (
            EstimatorConfig::RobustLs(RobustLsConfig {
                max_iterations: 0,
                ..Default::default()
            }),
            "max_iterations",
        ),
    ];
    for (cfg, field) in cases {
        let err = cfg.build(M, D).unwrap_err();
        match &err {
            JacobianError::InvalidParameter { field: f, .. } => assert_eq!(*f, field),
            other => panic!("{field}: {other:?}"),
        }
        assert!(err.to_string().contains(field));
    }
    // Scales of the wrong length.
    let cfg = EstimatorConfig::ForwardLs(ForwardLsConfig {
        scales: Some(DofScales::new(vec![1.0; 3]).unwrap()),
        ..Default::default()
    });
    assert!(matches!(
        cfg.build(M, D),
        Err(JacobianError::DimensionMismatch {
            field: "scales",
            expected: 4,
            got: 3
        })
    ));
    assert!(matches!(
        EstimatorKind::default_config(EstimatorKind::Rls).build(0, D),
        Err(JacobianError::InvalidParameter { field: "m", .. })
    ));
}

#[test]
fn configs_round_trip_through_json_and_ron() {
    for kind in EstimatorKind::ALL {
        let cfg = kind.default_config();
        let json = serde_json::to_string(&cfg).unwrap();
        assert!(
            json.contains(&format!("\"kind\":\"{}\"", kind.name())),
            "{json}"
        );
        let back: EstimatorConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, cfg);
        let ron_text = ron::to_string(&cfg).unwrap();
        let back: EstimatorConfig = ron::from_str(&ron_text).unwrap();
        assert_eq!(back, cfg, "{ron_text}");
        let built = cfg.build(M, D).unwrap();
        assert_eq!(built.name(), kind.name());
        assert_eq!(built.dims(), (M, D));
        assert_eq!(kind.name().parse::<EstimatorKind>().unwrap(), kind);
    }
    // Missing fields take defaults; unknown fields are refused.
    let cfg: EstimatorConfig =
        serde_json::from_str(r#"{"kind":"rls","forgetting":0.99,"scales":[1,1,1,0.05]}"#).unwrap();
    match &cfg {
        EstimatorConfig::Rls(c) => {
            assert_eq!(c.forgetting, 0.99);
            assert_eq!(
                c.initial_covariance,
                RlsConfig::default().initial_covariance
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(serde_json::from_str::<EstimatorConfig>(r#"{"kind":"rls","forgeting":0.99}"#).is_err());
    assert!(serde_json::from_str::<EstimatorConfig>(r#"{"kind":"nope"}"#).is_err());
    let robust: EstimatorConfig =
        ron::from_str(r#"(kind: "robust-ls", loss: cauchy(c: 3.0), max_iterations: 10)"#).unwrap();
    assert_eq!(
        robust,
        EstimatorConfig::RobustLs(RobustLsConfig {
            loss: RobustLoss::Cauchy { c: 3.0 },
            max_iterations: 10,
            ..Default::default()
        })
    );
    assert!(EstimatorKind::from_name("lbfgs").is_err());
}

/// Sizes from a user (thousands of tracking points, a huge window) are refused with
/// a typed error naming the size, its cost and the limit, before anything is
/// allocated: no abort, no panic, no wrapping `n_max * d`.
#[test]
fn oversized_dimensions_are_typed_errors() {
    // The inverse model's d x d matrices: 5 000 tracking points would take 1.8 GB.
    let err = InverseLeastSquares::new(4, 15_000, InverseLsConfig::default())
        .expect_err("d = 15000 must be refused");
    let text = err.to_string();
    assert!(
        matches!(err, JacobianError::TooLarge { field: "d", value: 15_000, limit, .. }
            if limit == InverseLeastSquares::MAX_D),
        "{text}"
    );
    assert!(text.contains("GB") && text.contains("limit"), "{text}");
    InverseLeastSquares::new(4, InverseLeastSquares::MAX_D, InverseLsConfig::default()).unwrap();
    // Every estimator: m * d above MAX_MODEL_ENTRIES, and sizes whose product wraps.
    for kind in EstimatorKind::ALL {
        for (m, d) in [(12, MAX_MODEL_ENTRIES), (usize::MAX, 3), (4, usize::MAX)] {
            match kind.default_config().build(m, d) {
                Err(JacobianError::TooLarge { .. }) => {}
                Err(other) => panic!("{kind} ({m}, {d}): {other}"),
                Ok(_) => panic!("{kind} ({m}, {d}) was built"),
            }
        }
    }
    // A window of a billion samples is fine: it grows as it fills.
    let mut w = SampleWindow::new(4, 255, 1_000_000_000).unwrap();
    w.push(&[1.0; 4], &[1.0; 255]).unwrap();
    assert_eq!(w.len(), 1);
}
