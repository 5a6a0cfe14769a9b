//! The lagged friction term: its derivatives against finite differences in both regimes of
//! the mollifier (sticking below `ε_d`, sliding beyond), its Hessian positive semi-definite,
//! the validation of μ, and no term without friction.

use super::*;

/// Energy, gradient and dense Hessian of a lagged term.
fn term_egh(term: &dyn Term, x: &[Point3<f64>]) -> (f64, Vec<Vector3<f64>>, DMatrix<f64>) {
    let mut g = vec![Vector3::zeros(); x.len()];
    let mut sink = DenseSink::new(x.len());
    let e = term.accumulate(x, &mut g, &mut sink);
    (e, g, sink.h)
}

#[test]
fn friction_derivatives_match_finite_differences() {
    let mut rng = rng(11);
    let eps = 0.01;
    let h = 1e-7;
    for (label, o) in obstacles(&mut rng) {
        let o = o.with_friction(0.4).unwrap();
        let set = ContactSet::new(R, params(), vec![o])
            .unwrap()
            .with_friction_scale(eps)
            .unwrap();
        let mut tested = 0;
        for _ in 0..400 {
            if tested == 12 {
                break;
            }
            let target = rng.random_range(0.2..0.8) * GH;
            let start = cable_near(&set.obstacles()[0], &mut rng, target);
            let lag = set.lagged_term(&start, &start).unwrap();
            if lag.values.is_empty() {
                continue;
            }
            // Half the samples stick (motion below ε_d), half slide.
            let scale = if tested % 2 == 0 {
                0.3 * eps
            } else {
                5.0 * eps
            };
            let x: Vec<_> = start.iter().map(|p| p + unit(&mut rng) * scale).collect();
            let term = lag.term.as_ref();
            let (e, g, hess) = term_egh(term, &x);
            assert!(e.is_finite() && e > 0.0, "{label}: energy {e}");
            let gs = g.iter().map(|v| v.norm()).fold(1e-12, f64::max);
            let hs = hess.abs().max().max(1e-12);
            for i in 0..3 * x.len() {
                let (xp, xm) = (perturbed(&x, i, h), perturbed(&x, i, -h));
                let fd = (term.energy(&xp) - term.energy(&xm)) / (2.0 * h);
                assert!(
                    (fd - g[i / 3][i % 3]).abs() <= 1e-6 * gs,
                    "{label}: gradient {i}: fd {fd} vs {}",
                    g[i / 3][i % 3]
                );
                let (_, gp, _) = term_egh(term, &xp);
                let (_, gm, _) = term_egh(term, &xm);
                for j in 0..3 * x.len() {
                    let fdh = (gp[j / 3][j % 3] - gm[j / 3][j % 3]) / (2.0 * h);
                    assert!(
                        (fdh - hess[(j, i)]).abs() <= 1e-5 * hs,
                        "{label}: hessian ({j}, {i}): fd {fdh} vs {}",
                        hess[(j, i)]
                    );
                }
            }
            let min = hess.clone().symmetric_eigen().eigenvalues.min();
            assert!(min >= -1e-10 * hs, "{label}: Hessian not PSD ({min})");
            tested += 1;
        }
        assert_eq!(tested, 12, "{label}: too few samples in contact");
    }
}

#[test]
fn friction_force_is_mu_lambda_when_sliding() {
    let board = Obstacle::table("board", 0.0)
        .unwrap()
        .with_friction(0.3)
        .unwrap();
    let set = ContactSet::new(R, params(), vec![board]).unwrap();
    let start = vec![Point3::new(0.0, 0.0, R + 0.5 * GH)];
    let lag = set.lagged_term(&start, &start).unwrap();
    let lambda = lag.values[0].value;
    assert!((lambda + params().derivative(0.5 * GH)).abs() <= 1e-12 * lambda);
    // Sliding 100 ε_d along x (and moving off the plane, which friction ignores).
    let x = vec![start[0] + Vector3::new(100.0 * set.friction_scale(), 0.0, 0.01)];
    let (_, g, _) = term_egh(lag.term.as_ref(), &x);
    assert!((g[0] - Vector3::new(0.3 * lambda, 0.0, 0.0)).norm() <= 1e-12 * lambda);
}

#[test]
fn friction_coefficient_is_validated() {
    let board = || Obstacle::table("board", 0.0).unwrap();
    for bad in [-0.1, f64::NAN, 10.5, f64::INFINITY] {
        let err = board().with_friction(bad).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("obstacle `board` friction") && msg.contains(">= 0 and <= 10"),
            "{msg}"
        );
    }
    assert_eq!(board().with_friction(10.0).unwrap().friction(), 10.0);
    assert_eq!(board().friction(), 0.0);
    let set = ContactSet::new(R, params(), vec![board()]).unwrap();
    assert!(set.with_friction_scale(0.0).is_err());
}

#[test]
fn frictionless_set_lags_nothing() {
    let set = ContactSet::new(R, params(), vec![Obstacle::table("board", 0.0).unwrap()]).unwrap();
    let x = vec![Point3::new(0.0, 0.0, R + 0.5 * GH)];
    assert!(set.lagged_term(&x, &x).is_none());
}
