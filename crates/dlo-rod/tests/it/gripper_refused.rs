//! A gripper pose inside an obstacle is refused with an error, and the rod is unchanged.
//!
//! The rod asks every term to check the clamped edge at the target
//! (`SolverHooks::check_clamp`); the contact set refuses an edge inside an obstacle, so
//! `solve_to` returns `RodError::ClampRefused` naming the obstacle before anything moves. These
//! tests assert that contract: the error and its reason, the state and the clamps bit for bit
//! unchanged, and the next good move works.

use dlo_rod::{End, Rod, RodError, SolveError};
use nalgebra::Point3;

use crate::common::pose;
use crate::scene::*;

/// Asserts that `target` for the start gripper is refused and changes nothing.
fn assert_refused(rod: &mut Rod, x: f64, y: f64, z: f64, yaw: f64) -> SolveError {
    let before = rod.clone();
    let clamps = [rod.clamp_pose(End::Start), rod.clamp_pose(End::End)];
    let err = rod
        .solve_to(&[(End::Start, pose(x, y, z, yaw))])
        .expect_err("a gripper pose inside an obstacle must be refused");
    assert_eq!(
        rod.nodes(),
        before.nodes(),
        "nodes changed by a refused move"
    );
    assert_eq!(
        rod.twist_angles(),
        before.twist_angles(),
        "twist changed by a refused move"
    );
    assert_eq!(
        [rod.clamp_pose(End::Start), rod.clamp_pose(End::End)],
        clamps,
        "clamps changed by a refused move"
    );
    assert!(!err.to_string().contains("NaN"), "{err}");
    err
}

/// The refusal names the obstacle and comes before any solving.
fn assert_refused_by_the_obstacle(e: &SolveError, obstacle: &str) {
    match e {
        SolveError::Pose(RodError::ClampRefused { end, reason }) => {
            assert_eq!(*end, End::Start);
            assert!(reason.contains(&format!("`{obstacle}`")), "{e}");
        }
        other => panic!("unexpected error {other:?}"),
    }
}

#[test]
fn gripper_pose_inside_a_post_is_refused_by_the_obstacle_and_the_rod_is_unchanged() {
    // Task C plus a post beside the left gripper, 10 mm away in -y; moving sideways towards
    // it, the gripper's own edge leads, so the moves below converge until it meets the post.
    let post = (LEFT_START[0], LEFT_START[1] - 10.0);
    let (mut rod, set) = task_c(85, &[PEGS[0], PEGS[1], post]);
    let [x, y, z] = LEFT_START;
    // Inside the post.
    assert!(
        set.check_point(&Point3::new(post.0, post.1, z), 0.0)
            .is_err()
    );
    let e = assert_refused(&mut rod, post.0, post.1, z, 0.0);
    eprintln!("inside the post: {e}");
    assert_refused_by_the_obstacle(&e, "peg2");
    // The gripper point itself outside the post, but the cable it holds (radius 2.5) in it.
    let y1 = post.1 + PEG_RADIUS + 0.5 * RADIUS;
    assert!(set.check_point(&Point3::new(x, y1, z), 0.0).is_ok());
    assert!(set.check_point(&Point3::new(x, y1, z), RADIUS).is_err());
    let e = assert_refused(&mut rod, x, y1, z, 0.0);
    eprintln!("held cable in the post: {e}");
    assert_refused_by_the_obstacle(&e, "peg2");
    // The rod still works: a good move (towards the post, short of touching it) solves.
    rod.solve_to(&[(End::Start, pose(x, y - 1.0, z, 0.0))])
        .unwrap();
    assert!(set.report(rod.nodes()).unwrap().min_gap.unwrap() > 0.0);
}

#[test]
fn gripper_pose_inside_a_task_c_peg_or_below_the_board_is_refused_and_the_rod_is_unchanged() {
    let (mut rod, set) = task_c(85, &PEGS);
    // Gripper at the axis of peg 0.
    let inside = Point3::new(PEGS[0].0, PEGS[0].1, 30.0);
    assert!(set.check_point(&inside, 0.0).is_err());
    let e = assert_refused(&mut rod, inside.x, inside.y, inside.z, 0.0);
    eprintln!("inside peg 0: {e}");
    assert_refused_by_the_obstacle(&e, "peg0");
    // Below the board.
    let [x, y, _] = LEFT_START;
    assert!(set.check_point(&Point3::new(x, y, -1.0), 0.0).is_err());
    let e = assert_refused(&mut rod, x, y, -1.0, 0.0);
    eprintln!("below the board: {e}");
    assert_refused_by_the_obstacle(&e, "board");
    // The rod still works: a good (1 mm) move solves.
    rod.solve_to(&[(End::Start, pose(x + 1.0, y, LEFT_START[2], 0.0))])
        .unwrap();
    assert!(set.report(rod.nodes()).unwrap().min_gap.unwrap() > 0.0);
}
