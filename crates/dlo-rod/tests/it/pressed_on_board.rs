//! Regression for the Task C teaching failure: the left gripper, held horizontally, moves from
//! (4, 70, 19) to (80, 70, 30) in 200 equal steps. Around step 88 the clamped end at z ~ 24
//! presses the compressed cable onto the board (board force ~5x the cable's weight, gaps ~4e-5).
//! That planar state is a saddle: the exact Hessian has negative eigenvalues in the lateral
//! (y) modes (sideways buckling on the frictionless board), orthogonal to the gradient by
//! symmetry. Newton used to stagnate there (a uniform `λ diag|H|` shift gave linear
//! convergence with a rate near 1, 200 iterations at 2e-4 > 4e-6); the modified Cholesky
//! factorisation now keeps the exact step in the in-plane modes.

use dlo_rod::HeldEnds;

use crate::scene::{
    LINEAR_DENSITY, PEGS, cable_of, contacts, teaching_rod, teaching_step, weight_per_length,
};

#[test]
fn horizontally_clamped_end_pressing_the_cable_onto_the_board_solves_every_step() {
    // The Task C cable, 4 mm shorter (176.1 mm between the clamp points), on the Task C
    // board and pegs.
    let length = 176.1;
    let params = cable_of(length, 85, LINEAR_DENSITY).with_held_ends(HeldEnds::BOTH);
    let set = contacts(&params, &PEGS);
    let mut rod = teaching_rod(params, set.clone());
    let weight = weight_per_length() * length;
    let (mut total, mut worst, mut max_board) = (0, 0, 0.0f64);
    for j in 1..=200 {
        let rep = teaching_step(&mut rod, j);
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
