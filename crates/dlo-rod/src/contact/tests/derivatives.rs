//! Derivatives of the contact energy against finite differences: the barrier, the closest
//! features' distances, the energy near contact; exactly zero far away; the projected Hessian
//! positive semidefinite.

use super::*;

#[test]
fn barrier_derivatives_match_finite_differences() {
    let b = params();
    let h = 1e-7;
    for i in 1..40 {
        let g = GH * i as f64 / 40.0;
        let fd1 = (b.energy(g + h) - b.energy(g - h)) / (2.0 * h);
        let fd2 = (b.derivative(g + h) - b.derivative(g - h)) / (2.0 * h);
        assert!(
            (fd1 - b.derivative(g)).abs() <= 1e-6 * (1.0 + fd1.abs()),
            "b' at {g}"
        );
        assert!(
            (fd2 - b.second_derivative(g)).abs() <= 1e-6 * (1.0 + fd2.abs()),
            "b'' at {g}"
        );
        assert!(b.derivative(g) < 0.0 && b.second_derivative(g) > 0.0);
    }
    assert_eq!(b.energy(GH), 0.0);
    assert_eq!(b.derivative(GH * 1.5), 0.0);
    assert_eq!(b.energy(0.0), f64::INFINITY);
    // C² at the activation distance.
    assert!(b.derivative(GH * (1.0 - 1e-6)).abs() < 1e-9);
    assert!(b.second_derivative(GH * (1.0 - 1e-6)) < 1e-4);
}

#[test]
fn feature_distances_match_finite_differences() {
    let mut rng = rng(1);
    let h = 1e-6;
    for _ in 0..50 {
        let features = [
            Feature::Plane {
                normal: unit(&mut rng),
                offset: 0.3,
            },
            Feature::Line {
                point: Point3::from(unit(&mut rng)),
                dir: unit(&mut rng),
                radius: 0.2,
            },
            Feature::Point {
                center: Point3::from(unit(&mut rng)),
                radius: 0.1,
            },
            Feature::Circle {
                center: Point3::from(unit(&mut rng)),
                axis: unit(&mut rng),
                radius: 0.7,
            },
        ];
        let p = Point3::from(unit(&mut rng) * 3.0);
        for f in &features {
            let d = f.eval(&p, true);
            for i in 0..3 {
                let mut pp = p;
                let mut pm = p;
                pp[i] += h;
                pm[i] -= h;
                let (dp, dm) = (f.eval(&pp, true), f.eval(&pm, true));
                let g = (dp.phi - dm.phi) / (2.0 * h);
                assert!((g - d.normal[i]).abs() < 1e-7, "{f:?} gradient");
                let hc = (dp.normal - dm.normal) / (2.0 * h);
                assert!((hc - d.hessian.column(i)).norm() < 1e-6, "{f:?} hessian");
            }
        }
    }
}

/// Energy, gradient and Hessian against central differences near contact, for every kind.
#[test]
fn contact_derivatives_match_finite_differences_near_contact() {
    let mut rng = rng(2);
    let obs = obstacles(&mut rng);
    let h = 1e-6;
    for (label, o) in &obs {
        let set = set_of(o);
        let mut tested = 0;
        let mut kinds = std::collections::BTreeSet::new();
        let mut attempts = 0;
        while tested < 40 {
            attempts += 1;
            assert!(attempts < 4000, "{label}: could not sample configurations");
            let x = {
                let t = rng.random_range(0.1..0.9) * GH;
                cable_near(o, &mut rng, t)
            };
            let rep = set.report(&x).unwrap();
            let g0 = rep.min_gap.unwrap();
            if !(g0 > 0.05 * GH && g0 < 0.95 * GH) {
                continue;
            }
            let sig = signature(o, &x);
            if sig.iter().any(|s| !s.2) {
                continue;
            }
            let stable = (0..3 * x.len()).all(|i| {
                signature(o, &perturbed(&x, i, h)) == sig
                    && signature(o, &perturbed(&x, i, -h)) == sig
            });
            if !stable {
                continue;
            }
            for s in &sig {
                kinds.insert(kind(&s.0));
            }
            let (e, g, hess) = energy_gradient_hessian(&set, &x);
            assert!(e > 0.0 && e.is_finite(), "{label}: energy {e}");
            assert!((set.energy(&x) - e).abs() <= 1e-14 * e.abs().max(1.0));
            let scale = g.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let hscale = hess.abs().max();
            for i in 0..3 * x.len() {
                let (xp, xm) = (perturbed(&x, i, h), perturbed(&x, i, -h));
                let fd = (set.energy(&xp) - set.energy(&xm)) / (2.0 * h);
                assert!(
                    (fd - g[i / 3][i % 3]).abs() <= 1e-5 * scale + 1e-9,
                    "{label}: gradient {i}: fd {fd} vs {}",
                    g[i / 3][i % 3]
                );
                let (_, gp, _) = energy_gradient_hessian(&set, &xp);
                let (_, gm, _) = energy_gradient_hessian(&set, &xm);
                for j in 0..3 * x.len() {
                    let fdh = (gp[j / 3][j % 3] - gm[j / 3][j % 3]) / (2.0 * h);
                    assert!(
                        (fdh - hess[(j, i)]).abs() <= 1e-4 * hscale + 1e-7,
                        "{label}: hessian ({j}, {i}): fd {fdh} vs {}",
                        hess[(j, i)]
                    );
                }
            }
            assert!((&hess - hess.transpose()).abs().max() <= 1e-10 * hscale);
            tested += 1;
        }
        let expected: &[&str] = match *label {
            "half-space" => &[],
            "cylinder" => &["line", "plane", "circle"],
            "cuboid" => &["plane", "edge", "vertex"],
            "capsule" => &["line", "point"],
            "ball" => &["point"],
            _ => &["plane", "edge", "vertex"],
        };
        for k in expected {
            assert!(
                kinds.contains(k),
                "{label}: feature {k} never sampled ({kinds:?})"
            );
        }
    }
}

#[test]
fn contact_is_exactly_zero_far_from_obstacles() {
    let mut rng = rng(3);
    let obs = obstacles(&mut rng);
    let h = 1e-6;
    for (label, o) in &obs {
        let set = set_of(o);
        let mut tested = 0;
        while tested < 30 {
            let x = {
                let t = rng.random_range(1.1..5.0) * GH;
                cable_near(o, &mut rng, t)
            };
            let min_gap = set.report(&x).unwrap().min_gap.unwrap();
            if min_gap <= 1.05 * GH {
                continue;
            }
            let (e, g, hess) = energy_gradient_hessian(&set, &x);
            assert_eq!(e, 0.0, "{label}");
            assert!(g.iter().all(|v| *v == Vector3::zeros()), "{label}");
            assert!(hess.iter().all(|v| *v == 0.0), "{label}");
            for i in 0..3 * x.len() {
                assert_eq!(set.energy(&perturbed(&x, i, h)), 0.0, "{label}");
            }
            tested += 1;
        }
    }
}

#[test]
fn projected_hessian_is_positive_semidefinite() {
    let mut rng = rng(4);
    let obs = obstacles(&mut rng);
    for (label, o) in &obs {
        let mut p = params();
        p.project_hessian = true;
        let set = ContactSet::new(R, p, vec![o.clone()]).unwrap();
        let exact = set_of(o);
        for _ in 0..20 {
            let x = {
                let t = rng.random_range(0.1..0.9) * GH;
                cable_near(o, &mut rng, t)
            };
            let (e, g, hess) = energy_gradient_hessian(&set, &x);
            let (e2, g2, _) = energy_gradient_hessian(&exact, &x);
            assert_eq!(e, e2);
            assert_eq!(g, g2);
            let min_eig = hess.clone().symmetric_eigen().eigenvalues.min();
            assert!(
                min_eig >= -1e-9 * hess.abs().max().max(1.0),
                "{label}: {min_eig}"
            );
        }
    }
}
