//! Regression for the Task C teaching failure: the left gripper, held horizontally, moves from
//! (4, 70, 19) to (80, 70, 30) in 200 equal steps. Around step 88 the clamped end at z ~ 24
//! presses the compressed cable onto the board (board force ~5x the cable's weight, gaps ~4e-5).
//! That planar state is a saddle: the exact Hessian has negative eigenvalues in the lateral
//! (y) modes (sideways buckling on the frictionless board), orthogonal to the gradient by
//! symmetry. Newton used to stagnate there (a uniform `λ diag|H|` shift gave linear
//! convergence with a rate near 1, 200 iterations at 2e-4 > 4e-6); the modified Cholesky
//! factorisation now keeps the exact step in the in-plane modes.

use std::sync::Arc;

use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle, ObstacleShape};
use dlo_rod::{End, Rod, RodParams};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn pose(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

#[test]
fn horizontally_clamped_end_pressing_the_cable_onto_the_board_solves_every_step() {
    let (length, rho, r) = (176.1, 0.023_809_523_8, 2.5);
    let params = RodParams::new(length, 85, r, 1.5e4)
        .with_poisson_ratio(0.5)
        .with_linear_density(rho)
        .with_gravity(Vector3::new(0.0, 0.0, -981.0));
    let mut rod = Rod::straight(params, Point3::new(4.0, 70.0, 19.0), Vector3::x()).unwrap();
    let y_to_z = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let peg = |name: &str, x: f64, y: f64| {
        Obstacle::new(
            name,
            Isometry3::from_parts(Translation3::new(x, y, 20.0), y_to_z),
            ObstacleShape::Cylinder {
                radius: 5.0,
                height: 40.0,
            },
            false,
        )
        .unwrap()
    };
    let obstacles = vec![
        Obstacle::table("table", 0.0).unwrap(),
        peg("peg-1", 90.0, 50.0),
        peg("peg-2", 80.0, 80.0),
    ];
    let barrier = BarrierParams::for_cable(r, rho * 981.0, length / 84.0).unwrap();
    let set = Arc::new(ContactSet::new(r, barrier, obstacles).unwrap());
    rod.add_shared_term(set.clone());
    rod.clamp(End::Start, pose(4.0, 70.0, 19.0)).unwrap();
    rod.clamp_here(End::End).unwrap();
    rod.solve_to(&[(End::End, pose(178.5, 70.0, 19.0))])
        .unwrap();
    let weight = rho * 981.0 * length;
    let (from, to) = ([4.0, 70.0, 19.0], [80.0, 70.0, 30.0]);
    let (mut total, mut worst, mut max_board) = (0, 0, 0.0f64);
    for j in 1..=200 {
        let t = j as f64 / 200.0;
        let p: Vec<f64> = (0..3).map(|k| from[k] + (to[k] - from[k]) * t).collect();
        let rep = rod
            .solve_to(&[(End::Start, pose(p[0], p[1], p[2]))])
            .unwrap_or_else(|e| panic!("step {j} at {p:?}: {e}"));
        assert!(
            rep.force_residual <= rep.force_tolerance,
            "step {j}: {rep:?}"
        );
        assert!(
            rep.moment_residual <= rep.moment_tolerance,
            "step {j}: {rep:?}"
        );
        total += rep.iterations;
        worst = worst.max(rep.max_increment_iterations);
        let report = set.report(rod.nodes()).unwrap();
        assert!(report.min_gap.unwrap() > 0.0, "step {j}: penetration");
        max_board = max_board.max(report.obstacles[0].force.norm());
        // The symmetric problem stays in its plane.
        for x in rod.nodes() {
            assert!(
                (x.y - 70.0).abs() < 1e-6,
                "step {j}: node left the plane: {x}"
            );
        }
    }
    eprintln!(
        "pressed on board: {total} Newton iterations, max {worst} per increment, \
         largest board force {max_board:.0} (weight {weight:.0})"
    );
    // The hard part of the path was really reached: the board carries several weights.
    assert!(max_board > 4.0 * weight, "board force {max_board}");
    assert!(worst <= 100, "an increment needed {worst} iterations");
}
