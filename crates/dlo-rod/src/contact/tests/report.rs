//! The contact report and the gripper checks: admissibility, forces, touches and forbidden
//! obstacles, a cable resting on the board, gripper positions near every shape.

use super::*;

#[test]
fn admissible_agrees_with_report() {
    let mut rng = rng(7);
    let obs = obstacles(&mut rng);
    for (label, o) in &obs {
        let set = set_of(o);
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..200 {
            let x = {
                let t = rng.random_range(-1.5..1.5) * GH;
                cable_near(o, &mut rng, t)
            };
            let rep = set.report(&x).unwrap();
            let adm = set.admissible(&x);
            assert_eq!(adm, rep.min_gap.unwrap() > 0.0, "{label}");
            assert_eq!(adm, set.energy(&x).is_finite(), "{label}");
            if adm {
                outside += 1;
            } else {
                inside += 1;
                assert!((rep.max_penetration + rep.min_gap.unwrap()).abs() < 1e-15);
            }
        }
        assert!(inside > 10 && outside > 10, "{label}: {inside} / {outside}");
    }
}

#[test]
fn report_forces_are_minus_the_energy_gradient() {
    let mut rng = rng(8);
    let obs = obstacles(&mut rng);
    let all: Vec<Obstacle> = obs.iter().map(|(_, o)| o.clone()).collect();
    let set = ContactSet::new(R, params(), all.clone()).unwrap();
    let mut checked = 0;
    for _ in 0..400 {
        let (_, o) = &obs[rng.random_range(0..obs.len())];
        let x = {
            let t = rng.random_range(0.1..0.9) * GH;
            cable_near(o, &mut rng, t)
        };
        if !set.admissible(&x) {
            continue;
        }
        let rep = set.report(&x).unwrap();
        let (_, g, _) = energy_gradient_hessian(&set, &x);
        for (k, f) in rep.node_forces.iter().enumerate() {
            assert!((f + g[k]).norm() <= 1e-9 * (1.0 + f.norm()));
        }
        for (oi, ob) in all.iter().enumerate() {
            let single = set_of(ob);
            let (e1, g1, _) = energy_gradient_hessian(&single, &x);
            let total: Vector3<f64> = -g1.iter().sum::<Vector3<f64>>();
            assert!((rep.force_per_obstacle[oi] - total).norm() <= 1e-9 * (1.0 + total.norm()));
            assert_eq!(rep.obstacles[oi].force, rep.force_per_obstacle[oi]);
            assert!((set.obstacle_energy(&x, oi) - e1).abs() <= 1e-12 * (1.0 + e1));
        }
        checked += 1;
    }
    assert!(checked > 30);
}

#[test]
fn report_detects_touch_and_forbidden() {
    let params = cable_barrier();
    let set = ContactSet::new(
        2.5,
        params,
        vec![
            Obstacle::table("board", 0.0).unwrap(),
            Obstacle::peg("peg", Point3::new(50.0, 10.0, 0.0), 4.0, 10.0, true).unwrap(),
        ],
    )
    .unwrap();
    let tol = set.touch_tolerance();
    // On the board, far from the peg.
    let x: Vec<_> = (0..20)
        .map(|i| Point3::new(2.0 * i as f64, 0.0, 2.5 + 0.5 * tol))
        .collect();
    let rep = set.report(&x).unwrap();
    assert!(rep.obstacles[0].touching && !rep.obstacles[1].touching && !rep.touches_forbidden);
    assert_eq!(rep.contacts.len(), 20);
    assert!(
        rep.contacts
            .iter()
            .all(|c| c.obstacle == 0 && c.touching && c.force.z > 0.0)
    );
    assert!((rep.min_gap.unwrap() - 0.5 * tol).abs() < 1e-12);
    assert_eq!(rep.max_penetration, 0.0);
    // The peg is far (the broad phase): no contact, and its gap, larger than the
    // board's, is not computed.
    assert_eq!(
        (rep.obstacles[1].min_gap, rep.obstacles[1].closest),
        (None, None)
    );
    // Alone, the far peg's gap is the smallest one: computed exactly.
    let peg = Obstacle::peg("peg", Point3::new(50.0, 10.0, 0.0), 4.0, 10.0, true).unwrap();
    let alone = ContactSet::new(2.5, params, vec![peg.clone()]).unwrap();
    let rep_alone = alone.report(&x).unwrap();
    assert_eq!(
        rep_alone.obstacles[0].closest,
        Some(ContactElement::Segment { index: 18, s: 1.0 })
    );
    let exact = (0..19)
        .map(|k| segment_distance(&peg, &x[k], &x[k + 1], false).at.phi - 2.5)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(rep_alone.min_gap, Some(exact));
    // Lifted above the activation band: nothing touches.
    let lifted: Vec<_> = x
        .iter()
        .map(|p| p + Vector3::new(0.0, 0.0, 2.0 * tol))
        .collect();
    let rep = set.report(&lifted).unwrap();
    assert!(rep.contacts.is_empty() && !rep.obstacles[0].touching);
    assert_eq!(rep.force_per_obstacle, vec![Vector3::zeros(); 2]);
    // Pressed against the forbidden peg's side, at y = 10 - 4 - 2.5 - tol/2.
    let y = 10.0 - 4.0 - 2.5 - 0.5 * tol;
    let x: Vec<_> = (0..20)
        .map(|i| Point3::new(40.0 + i as f64, y, 5.0))
        .collect();
    let rep = set.report(&x).unwrap();
    assert!(rep.obstacles[1].touching && rep.touches_forbidden);
    assert!((rep.obstacles[1].min_gap.unwrap() - 0.5 * tol).abs() < 1e-9);
    let f = rep.force_per_obstacle[1];
    assert!(f.y < 0.0 && f.x.abs() < 1e-9 * f.norm() && f.z.abs() < 1e-9 * f.norm());
    // Penetration is reported, with zero force and an infinite energy.
    let x = vec![Point3::new(0.0, 0.0, 2.0), Point3::new(2.0, 0.0, 3.0)];
    let rep = set.report(&x).unwrap();
    assert!((rep.max_penetration - 0.5).abs() < 1e-12);
    assert!(!set.admissible(&x) && set.energy(&x) == f64::INFINITY);
    assert_eq!(rep.contacts[0].force, Vector3::zeros());
    let mut g = vec![Vector3::zeros(); 2];
    let mut sink = DenseSink::new(2);
    assert_eq!(set.accumulate(&x, &mut g, &mut sink), f64::INFINITY);
    assert!(
        g.iter().all(|v| *v == Vector3::zeros()),
        "failed evaluation wrote a gradient"
    );
    assert!(set.report(&[Point3::new(f64::NAN, 0.0, 0.0)]).is_err());
}

#[test]
fn resting_cable_on_the_board_sits_within_one_percent_of_the_radius() {
    let (r, w, l) = (2.5, 23.36, 2.0);
    let p = cable_barrier();
    // Equilibrium gap of one node carrying w l, found by bisection on the force balance.
    let (mut lo, mut hi) = (1e-12, p.activation_distance);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if -p.derivative(mid) > w * l {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    assert!(lo < 0.01 * r && lo > 0.001 * r, "rest gap {lo}");
    // Ten times the load still leaves a positive gap.
    assert!(-p.derivative(lo / 20.0) > 10.0 * w * l);
}

#[test]
fn gripper_checks_for_every_shape() {
    let mut rng = rng(9);
    let obs = obstacles(&mut rng);
    for (label, o) in &obs {
        let set = ContactSet::new(R, params(), vec![o.clone()]).unwrap();
        for _ in 0..50 {
            let p_far = Point3::from(o.pose().translation.vector + unit(&mut rng) * 3.0);
            let f = o.closest_feature(&p_far).eval(&p_far, false);
            let q = p_far - f.normal * f.phi;
            // Towards an interior point (a convex body contains the segment to it).
            let inside = match o.shape() {
                ObstacleShape::HalfSpace { .. } => q - f.normal * 0.05,
                ObstacleShape::ConvexMesh { points } => {
                    let mean =
                        points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64;
                    q + (o.pose() * Point3::from(mean) - q) * 0.05
                }
                _ => q + (Point3::from(o.pose().translation.vector) - q) * 0.05,
            };
            let clear = q + f.normal * 0.55;
            match set.check_point(&inside, 0.0) {
                Err(ContactError::GripperCollision { obstacle, gap, .. }) => {
                    assert_eq!(obstacle, o.name());
                    assert!(gap < 0.0, "{label}: {gap}");
                }
                other => panic!("{label}: inside point accepted: {other:?}"),
            }
            assert!(set.check_point(&clear, 0.5).is_ok(), "{label}");
            assert!(set.check_point(&clear, 0.6).is_err(), "{label}");
        }
    }
    let set = ContactSet::new(R, params(), vec![Obstacle::table("board", 0.0).unwrap()]).unwrap();
    let err = set
        .check_point(&Point3::new(1.0, 2.0, -0.5), 0.0)
        .unwrap_err();
    assert!(
        err.to_string().contains("board") && err.to_string().contains("-0.5"),
        "{err}"
    );
    assert!(set.check_point(&Point3::new(0.0, 0.0, 1.0), -1.0).is_err());
    assert!(
        set.check_point(&Point3::new(f64::NAN, 0.0, 1.0), 0.0)
            .is_err()
    );
}
