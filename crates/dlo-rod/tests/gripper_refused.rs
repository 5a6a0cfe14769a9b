//! A gripper pose inside an obstacle is refused with an error, and the rod is unchanged.
//!
//! Today the rod refuses such a pose generically: the clamped nodes cannot be placed inside an
//! obstacle (the contact term is infinite there), so Newton's method fails in the increment
//! that would put them there, and the solve rolls back. These tests assert that contract (an
//! error, the state and the clamps bit for bit unchanged, the next good move works) and hold
//! whether the refusal comes from that or from an up-front check of the clamp targets.

mod scene;

use dlo_rod::{End, FailureReason, Rod, SolveError};
use nalgebra::Point3;
use scene::*;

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

/// The reason a refused move reports today: the increment that puts the clamped edge into the
/// obstacle starts from an infinite energy.
fn assert_refused_by_the_obstacle(e: &SolveError) {
    match e {
        SolveError::NotConverged { reason, .. } => {
            assert_eq!(*reason, FailureReason::NonFinite, "{e}")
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
    assert_refused_by_the_obstacle(&e);
    // The gripper point itself outside the post, but the cable it holds (radius 2.5) in it.
    let y1 = post.1 + PEG_RADIUS + 0.5 * RADIUS;
    assert!(set.check_point(&Point3::new(x, y1, z), 0.0).is_ok());
    assert!(set.check_point(&Point3::new(x, y1, z), RADIUS).is_err());
    let e = assert_refused(&mut rod, x, y1, z, 0.0);
    eprintln!("held cable in the post: {e}");
    assert_refused_by_the_obstacle(&e);
    // The rod still works: a good move (towards the post, short of touching it) solves.
    rod.solve_to(&[(End::Start, pose(x, y - 1.0, z, 0.0))])
        .unwrap();
    assert!(set.report(rod.nodes()).unwrap().min_gap.unwrap() > 0.0);
}

#[test]
fn gripper_pose_inside_a_task_c_peg_or_below_the_board_is_refused_and_the_rod_is_unchanged() {
    let (mut rod, set) = task_c(85, &PEGS);
    // Gripper at the axis of peg 0 (today the long move may already fail to converge on the
    // way, pushing the cable into the peg; either way it is an error and nothing changes).
    let inside = Point3::new(PEGS[0].0, PEGS[0].1, 30.0);
    assert!(set.check_point(&inside, 0.0).is_err());
    let e = assert_refused(&mut rod, inside.x, inside.y, inside.z, 0.0);
    eprintln!("inside peg 0: {e}");
    // Below the board.
    let [x, y, _] = LEFT_START;
    assert!(set.check_point(&Point3::new(x, y, -1.0), 0.0).is_err());
    let e = assert_refused(&mut rod, x, y, -1.0, 0.0);
    eprintln!("below the board: {e}");
    // The rod still works: a good (1 mm) move solves.
    rod.solve_to(&[(End::Start, pose(x + 1.0, y, LEFT_START[2], 0.0))])
        .unwrap();
    assert!(set.report(rod.nodes()).unwrap().min_gap.unwrap() > 0.0);
}
