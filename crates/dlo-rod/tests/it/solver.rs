//! Solver behaviour: path independence, failure semantics, input validation, invariance.

use std::f64::consts::PI;

use dlo_rod::{
    CrossSection, End, FailureReason, ParamError, Rod, RodError, RodParams, SolveError,
    SolverSettings,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};

use crate::common::{max_node_distance, pose, pose_rpy, unit_rod};
use crate::scene::{GRAVITY, LENGTH, cable_of};

/// The Task C cable (weighing 23.36 per mm) hanging between two clamps 150 mm apart.
fn hanging(n: usize) -> Rod {
    let cable = cable_of(LENGTH, n, 23.36 / GRAVITY);
    let mut rod = Rod::straight(cable, Point3::new(0.0, 70.0, 30.0), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 70.0, 30.0, 0.0)).unwrap();
    rod.solve_to(&[(End::End, pose(150.0, 70.0, 30.0, 0.0))])
        .unwrap();
    rod
}

#[test]
fn same_final_pose_in_one_or_one_hundred_steps_gives_the_same_equilibrium() {
    let start = hanging(41);
    let target = pose_rpy(20.0, 90.0, 40.0, 0.1, -0.15, 0.5);
    let mut one = start.clone();
    let rep = one.solve_to(&[(End::Start, target)]).unwrap();
    assert!(rep.increments > 1, "a 30 mm move is split: {rep:?}");
    let mut many = start.clone();
    let from = start.clamp_pose(End::Start).unwrap();
    for k in 1..=100 {
        let s = k as f64 / 100.0;
        let t = from.translation.vector.lerp(&target.translation.vector, s);
        let r = from.rotation.slerp(&target.rotation, s);
        many.solve_to(&[(End::Start, Isometry3::from_parts(Translation3::from(t), r))])
            .unwrap();
    }
    let d = max_node_distance(one.nodes(), many.nodes());
    assert!(d < 1e-6, "equilibria differ by {d} mm");
    let tw: f64 = one
        .material_twists()
        .iter()
        .zip(many.material_twists())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(tw < 1e-8, "twists differ by {tw}");
}

#[test]
fn two_moving_grippers_and_six_dof_motion() {
    let mut rod = hanging(31);
    let a = pose_rpy(10.0, 60.0, 35.0, 0.3, 0.2, -0.4);
    let b = pose_rpy(140.0, 80.0, 25.0, -0.2, 0.1, 0.3);
    let rep = rod.solve_to(&[(End::Start, a), (End::End, b)]).unwrap();
    assert!(rep.force_residual <= rep.force_tolerance);
    for (end, p) in [(End::Start, a), (End::End, b)] {
        let e = rod.end_pose(end);
        assert!((e.translation.vector - p.translation.vector).norm() < 1e-9);
        assert!(e.rotation.angle_to(&p.rotation) < 1e-9, "{end:?}");
    }
}

#[test]
fn gripper_rotations_accumulate_twist_along_the_path() {
    // Rotating the end gripper by 2π about the tangent in steps leaves the pose unchanged but
    // the cable twisted by one full turn: path dependence is kept.
    let mut rod = Rod::straight(unit_rod(1.0, 21), Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    for k in 1..=8 {
        let r = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 2.0 * PI * k as f64 / 8.0);
        rod.solve_to(&[(
            End::End,
            Isometry3::from_parts(Translation3::new(1.0, 0.0, 0.0), r),
        )])
        .unwrap();
    }
    let total: f64 = rod.material_twists().iter().sum();
    assert!((total - 2.0 * PI).abs() < 1e-9, "total twist {total}");
}

fn bits(rod: &Rod) -> Vec<u64> {
    let mut v = Vec::new();
    for p in rod.nodes() {
        v.extend(p.coords.iter().map(|x| x.to_bits()));
    }
    v.extend(rod.twist_angles().iter().map(|x| x.to_bits()));
    for d in rod.reference_directors() {
        v.extend(d.iter().map(|x| x.to_bits()));
    }
    v.extend(rod.reference_twists().iter().map(|x| x.to_bits()));
    for end in [End::Start, End::End] {
        if let Some(p) = rod.clamp_pose(end) {
            v.extend(p.translation.vector.iter().map(|x| x.to_bits()));
            v.extend(p.rotation.coords.iter().map(|x| x.to_bits()));
        } else {
            v.push(u64::MAX);
        }
    }
    v
}

#[test]
fn failed_solve_leaves_the_rod_bit_identical() {
    let mut rod = hanging(31);
    let before = bits(&rod);
    let energy = rod.energy();
    rod.set_settings(SolverSettings {
        max_iterations: 1,
        ..SolverSettings::default()
    });
    let err = rod
        .solve_to(&[(End::Start, pose(30.0, 90.0, 40.0, 0.6))])
        .unwrap_err();
    match &err {
        SolveError::NotConverged {
            reason,
            increments,
            increment,
            iterations,
            force_residual,
            force_tolerance,
            ..
        } => {
            assert_eq!(*reason, FailureReason::IterationLimit);
            assert!(*increments > 1 && *increment >= 1 && *iterations == 1);
            assert!(force_residual > force_tolerance);
        }
        e => panic!("unexpected error {e:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("increment") && msg.contains("tolerance") && msg.contains("iterations"),
        "{msg}"
    );
    assert_eq!(bits(&rod), before, "state changed by a failed solve");
    assert_eq!(rod.energy().to_bits(), energy.to_bits());
    // And the rod still works afterwards.
    rod.set_settings(SolverSettings::default());
    rod.solve_to(&[(End::Start, pose(3.0, 72.0, 31.0, 0.05))])
        .unwrap();
}

#[test]
fn a_failed_attempt_is_solved_again_with_finer_increments() {
    // A 40 mm move in one increment, with too few Newton iterations for it (it takes 5) but
    // enough for a quarter or a sixteenth of it.
    let start = hanging(31);
    let target = pose(40.0, 70.0, 30.0, 0.0);
    let coarse = SolverSettings {
        max_iterations: 4,
        max_increment_translation_rel: 1.0,
        max_increment_rotation: 10.0,
        max_refinements: 0,
        ..SolverSettings::default()
    };
    let mut once = start.clone();
    once.set_settings(coarse);
    let err = once.solve_to(&[(End::Start, target)]).unwrap_err();
    assert!(
        matches!(err, SolveError::NotConverged { increments: 1, .. }),
        "{err:?}"
    );
    assert_eq!(
        once.nodes(),
        start.nodes(),
        "state changed by a failed solve"
    );
    let mut refined = start.clone();
    refined.set_settings(SolverSettings {
        max_refinements: 2,
        ..coarse
    });
    let rep = refined.solve_to(&[(End::Start, target)]).unwrap();
    assert!(
        rep.increments == 4 || rep.increments == 16,
        "solved in {} increments",
        rep.increments
    );
    // The same equilibrium as the default settings reach.
    let mut reference = start.clone();
    reference.solve_to(&[(End::Start, target)]).unwrap();
    let d = max_node_distance(refined.nodes(), reference.nodes());
    assert!(d < 1e-6, "equilibria differ by {d} mm");
}

#[test]
fn bad_parameters_are_rejected_with_field_value_and_rule() {
    let good = unit_rod(1.0, 10);
    assert!(good.validate().is_ok());
    let cases: Vec<(RodParams, &str)> = vec![
        (
            RodParams {
                length: 0.0,
                ..good
            },
            "length",
        ),
        (
            RodParams {
                length: -1.0,
                ..good
            },
            "length",
        ),
        (
            RodParams {
                length: f64::NAN,
                ..good
            },
            "length",
        ),
        (
            RodParams {
                youngs_modulus: -5.0,
                ..good
            },
            "youngs_modulus",
        ),
        (
            good.with_section(CrossSection::Circular { radius: 0.0 }),
            "radius",
        ),
        (
            good.with_section(CrossSection::Elliptical { a: 1.0, b: -1.0 }),
            "section.b",
        ),
        (good.with_shear_modulus(0.0), "shear_modulus"),
        (good.with_poisson_ratio(0.7), "poisson_ratio"),
        (good.with_linear_density(-1.0), "linear_density"),
        (good.with_total_mass(f64::INFINITY), "total_mass"),
        (
            good.with_gravity(Vector3::new(0.0, f64::NAN, 0.0)),
            "gravity.y",
        ),
        (
            good.with_natural_curvature(Vector2::new(100.0, 0.0)),
            "natural_curvature",
        ),
    ];
    for (p, field) in cases {
        let err = p.validate().unwrap_err();
        match &err {
            ParamError::Invalid { field: f, .. } => assert_eq!(*f, field),
            e => panic!("{field}: unexpected {e:?}"),
        }
        let msg = err.to_string();
        assert!(msg.contains(field) && msg.contains("must be"), "{msg}");
        assert!(matches!(
            Rod::straight(p, Point3::origin(), Vector3::x()),
            Err(RodError::Param(_))
        ));
    }
    let few = RodParams {
        num_nodes: 2,
        ..good
    };
    let err = few.validate().unwrap_err();
    assert_eq!(err, ParamError::TooFewNodes { value: 2, min: 3 });
    // A billion nodes is refused before anything is allocated (no abort).
    let huge = RodParams::new(100.0, 1_000_000_000, 1.0, 1e4);
    assert_eq!(
        huge.validate().unwrap_err(),
        ParamError::TooManyNodes {
            value: 1_000_000_000,
            max: RodParams::MAX_NODES
        }
    );
    assert!(Rod::straight(huge, Point3::origin(), Vector3::x()).is_err());
    assert!(err.to_string().contains("`num_nodes` = 2"), "{err}");
    // Geometry.
    assert!(matches!(
        Rod::straight(good, Point3::origin(), Vector3::zeros()),
        Err(RodError::InvalidGeometry {
            field: "direction",
            ..
        })
    ));
    assert!(matches!(
        Rod::from_nodes(good, &[Point3::origin(); 3]),
        Err(RodError::InvalidGeometry { field: "nodes", .. })
    ));
}

#[test]
fn bad_gripper_poses_are_rejected_and_change_nothing() {
    let mut rod = Rod::straight(unit_rod(1.0, 11), Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    let before = bits(&rod);
    let nan = pose(f64::NAN, 0.0, 0.0, 0.0);
    let err = rod.clamp(End::End, nan).unwrap_err();
    assert!(
        matches!(err, RodError::NonFinitePose { end: End::End, .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("finite"));
    let err = rod.solve_to(&[(End::End, nan)]).unwrap_err();
    assert!(matches!(
        err,
        SolveError::Pose(RodError::NonFinitePose { .. })
    ));
    // Clamps farther apart than the cable allows.
    let err = rod
        .solve_to(&[(End::End, pose(1.5, 0.0, 0.0, 0.0))])
        .unwrap_err();
    match err {
        SolveError::Pose(RodError::Unreachable { distance, max }) => {
            // Between the clamped edges' inner nodes: the free length less an edge.
            let expected = 1.0 - rod.params().edge_length();
            assert!(
                distance > max && (max - expected).abs() < 1e-12,
                "{distance} {max}"
            );
        }
        e => panic!("unexpected {e:?}"),
    }
    assert!(rod.clamp(End::End, pose(0.0, 1.2, 0.0, 0.0)).is_err());
    assert_eq!(bits(&rod), before);
    // Exactly taut is reachable.
    rod.solve_to(&[(End::End, pose(1.0, 0.0, 0.0, 0.0))])
        .unwrap();
}

#[test]
fn equilibrium_is_covariant_under_rigid_motions() {
    let params = unit_rod(1.0, 25)
        .with_linear_density(0.5)
        .with_gravity(Vector3::new(0.0, 0.0, -1.0))
        .with_section(CrossSection::Elliptical { a: 0.012, b: 0.008 })
        .with_natural_curvature(Vector2::new(0.8, -0.3));
    let a = pose_rpy(0.0, 0.0, 0.0, 0.2, 0.1, 0.0);
    let b = pose_rpy(0.7, 0.3, -0.1, 0.0, 0.4, 0.9);
    let solve = |motion: &Isometry3<f64>| {
        let p = params.with_gravity(motion.rotation * params.gravity);
        // The same initial rod, moved (including its material frame).
        let mut rod = Rod::straight_from_pose(p, motion).unwrap();
        rod.clamp(End::Start, motion * a).unwrap();
        rod.solve_to(&[(End::End, motion * b)]).unwrap();
        rod
    };
    let id = solve(&Isometry3::identity());
    let m = pose_rpy(3.0, -2.0, 5.0, 0.7, -0.4, 2.0);
    let moved = solve(&m);
    let e0 = id.energy_breakdown();
    let e1 = moved.energy_breakdown();
    let elastic = |e: &dlo_rod::EnergyBreakdown| e.stretch + e.bend + e.twist;
    assert!(
        (elastic(&e0) - elastic(&e1)).abs() < 1e-8 * elastic(&e0),
        "{e0:?} vs {e1:?}"
    );
    for (p, q) in id.nodes().iter().zip(moved.nodes()) {
        assert!((m * p - q).norm() < 1e-7, "{p} -> {q}");
    }
}

#[test]
fn tracking_points_are_uniform_in_arc_length() {
    let rod = hanging(31);
    let pts = rod.tracking_points(85).unwrap();
    assert_eq!(pts.len(), 85);
    assert_eq!(pts[0], rod.nodes()[0]);
    assert_eq!(pts[84], rod.nodes()[30]);
    // Arc length of each point along the polyline.
    let x = rod.nodes();
    let total: f64 = x.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    let arc = |p: &Point3<f64>| {
        let mut s = 0.0;
        for w in x.windows(2) {
            let e = w[1] - w[0];
            let u = (p - w[0]).dot(&e) / e.norm_squared();
            let d = (w[0] + e * u.clamp(0.0, 1.0) - p).norm();
            if d < 1e-9 && (-1e-12..=1.0 + 1e-12).contains(&u) {
                return s + u.clamp(0.0, 1.0) * e.norm();
            }
            s += e.norm();
        }
        f64::NAN
    };
    for (k, p) in pts.iter().enumerate() {
        let expect = total * k as f64 / 84.0;
        assert!(
            (arc(p) - expect).abs() < 1e-9,
            "point {k}: {} vs {expect}",
            arc(p)
        );
    }
    assert!(rod.tracking_points(0).unwrap().is_empty());
    assert!(matches!(
        rod.tracking_points(usize::MAX),
        Err(dlo_rod::RodError::TooManyTrackingPoints { .. })
    ));
    assert_eq!(rod.tracking_points(1).unwrap(), vec![x[0]]);
}

#[test]
fn rod_is_clone_and_send_and_clones_are_independent() {
    fn assert_send_sync<T: Send + Sync + Clone>() {}
    assert_send_sync::<Rod>();
    let mut a = hanging(21);
    let b = a.clone();
    a.solve_to(&[(End::Start, pose(5.0, 70.0, 30.0, 0.0))])
        .unwrap();
    assert!(max_node_distance(a.nodes(), b.nodes()) > 1.0);
    let handle = std::thread::spawn(move || b.energy());
    assert!(handle.join().unwrap().is_finite());
}

/// The re-solves that the benchmark times (1 mm moves of a gripper, which take the tangent
/// predictor and chord steps) end converged, and their report's energy is the rod's energy.
#[test]
fn one_millimetre_re_solves_converge_and_report_the_rods_energy() {
    let mut rod = hanging(85);
    let tol = rod.force_tolerance();
    for k in 0..20 {
        let x = if k % 2 == 0 { 1.0 } else { 0.0 };
        let rep = rod
            .solve_to(&[(End::Start, pose(x, 70.0, 30.0, 0.0))])
            .unwrap();
        let (force, _) = rod.residual();
        assert!(force <= tol, "move {k}: residual {force:e} > {tol:e}");
        assert!(rep.force_residual <= rep.force_tolerance);
        let e = rod.energy();
        assert!(
            (rep.energy - e).abs() <= 1e-10 * e.abs(),
            "move {k}: reported energy {} vs {e}",
            rep.energy
        );
        // A quasi-static 1 mm move needs only a few iterations.
        assert!(
            rep.iterations <= 4,
            "move {k}: {} iterations",
            rep.iterations
        );
    }
}

/// `max_total_iterations` bounds a whole solve, refinements included; a budget the
/// solve does not reach changes nothing.
#[test]
fn the_total_iteration_budget_bounds_a_solve() {
    let start = hanging(31);
    let target = pose(40.0, 70.0, 30.0, 0.0);
    let mut reference = start.clone();
    let rep = reference.solve_to(&[(End::Start, target)]).unwrap();
    // Enough (never below the per-increment limit): the same equilibrium bit for bit.
    let mut enough = start.clone();
    enough.set_settings(SolverSettings {
        max_total_iterations: rep.iterations + SolverSettings::default().max_iterations,
        ..SolverSettings::default()
    });
    enough.solve_to(&[(End::Start, target)]).unwrap();
    assert_eq!(enough.nodes(), reference.nodes());
    // Too few: not converged, and no refinement gets more.
    let mut starved = start.clone();
    starved.set_settings(SolverSettings {
        max_total_iterations: rep.iterations / 2,
        ..SolverSettings::default()
    });
    let err = starved.solve_to(&[(End::Start, target)]).unwrap_err();
    assert!(matches!(err, SolveError::NotConverged { .. }), "{err:?}");
    assert_eq!(
        starved.nodes(),
        start.nodes(),
        "state changed by a failed solve"
    );
}

#[test]
fn held_ends_put_the_clamp_points_and_the_tracking_points_on_the_free_length() {
    use dlo_rod::HeldEnds;
    let straight = |held: HeldEnds| {
        let params = unit_rod(1.0, 11).with_held_ends(held);
        Rod::straight(params, Point3::origin(), Vector3::x()).unwrap()
    };
    // Held at both ends: 10 edges of 1 / 9, node 0 half an edge behind the start clamp point.
    let both = straight(HeldEnds::BOTH);
    let h = both.params().edge_length();
    assert!(
        (h - 1.0 / 9.0).abs() < 1e-15
            && (both.params().material_length() - 10.0 / 9.0).abs() < 1e-14
    );
    assert!((both.nodes()[0].x + h / 2.0).abs() < 1e-15);
    assert!(both.end_pose(End::Start).translation.vector.norm() < 1e-15);
    assert!((both.end_pose(End::End).translation.vector - Vector3::x()).norm() < 1e-14);
    let points = both.tracking_points(5).unwrap();
    for (k, p) in points.iter().enumerate() {
        assert!(
            (p - Point3::new(k as f64 / 4.0, 0.0, 0.0)).norm() < 1e-14,
            "{k}: {p}"
        );
    }
    // Held at neither: the free length is the whole rod, from node 0 to node N - 1.
    let none = straight(HeldEnds::NONE);
    assert!((none.params().edge_length() - 0.1).abs() < 1e-15);
    let points = none.tracking_points(3).unwrap();
    assert_eq!(points[0], none.nodes()[0]);
    assert_eq!(points[2], none.nodes()[10]);
    // Clamping a held end where it is moves nothing.
    let mut rod = both.clone();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    rod.clamp(End::End, pose(1.0, 0.0, 0.0, 0.0)).unwrap();
    rod.equilibrate().unwrap();
    assert!(max_node_distance(rod.nodes(), both.nodes()) < 1e-12);
}
