//! The loop closed on a simulated depth camera: the planner sees the cable only
//! through the clouds and the point-cloud tracker, and the goals are judged on the
//! simulator's true shape; the camera's settings are checked by field.

use dlo_scenario::spec::CameraSpec;
use dlo_scenario::{CameraChoice, RunOptions, ScenarioError, load, run, validate};

fn through_the_camera(task: &str) -> dlo_scenario::RunRecord {
    let opts = RunOptions {
        camera: Some(CameraChoice::Top),
        ..RunOptions::default()
    };
    run(&load(task).unwrap(), &opts, &mut |_| {}).unwrap()
}

#[test]
fn task_a_through_the_top_camera_reaches_its_goal_tracked_within_a_millimetre() {
    let record = through_the_camera("task-a");
    let s = &record.summary;
    assert!(s.success, "{:?}", s.failure);
    let t = s
        .tracking
        .as_ref()
        .expect("a camera run reports its tracking");
    assert_eq!(t.frames, s.observations);
    assert!(t.rms_error_mean <= 1.0, "{t:?}");
    assert!(t.rms_error_max <= 1.5, "{t:?}");
    assert_eq!((t.lost_events, t.failed_updates), (0, 0));
    // The grippers hide part of the cable, and the cloud is a real one.
    assert!(t.mean_occluded > 0.05 && t.mean_points > 1000.0, "{t:?}");
    // The same inputs, the same run.
    assert_eq!(through_the_camera("task-a").trace_csv(), record.trace_csv());
}

#[test]
fn a_run_without_a_camera_reports_no_tracking() {
    let record = run(
        &load("task-a").unwrap(),
        &RunOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    assert!(record.summary.tracking.is_none());
}

/// A change to a camera.
type Change = fn(&mut CameraSpec);

#[test]
fn bad_cameras_are_refused_naming_the_field() {
    let cases: [(Change, &str); 8] = [
        (|c| c.eye[0] = f64::NAN, "camera.eye[0]"),
        (|c| c.target = c.eye, "camera.target"),
        (|c| c.width = 0, "camera.width"),
        (|c| c.height = 100_000, "camera.height"),
        (|c| c.fx = -1.0, "camera.fx"),
        (|c| c.every = 0, "camera.every"),
        (|c| c.dropout = 1.0, "camera.dropout"),
        (
            |c| c.depth_noise[1] = f64::INFINITY,
            "camera.depth_noise[1]",
        ),
    ];
    let base = load("task-a").unwrap().scenario;
    for (change, field) in cases {
        let mut s = base.clone();
        let mut camera = CameraSpec::top_of(&s);
        change(&mut camera);
        s.camera = Some(camera);
        match validate(&s) {
            Err(ScenarioError::Invalid { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected Invalid, got {other:?}"),
        }
    }
    // A camera and the tracker model are two ways to observe: one at a time.
    let mut s = base.clone();
    s.camera = Some(CameraSpec::top_of(&s));
    s.noise = load("task-a")
        .unwrap()
        .scenario
        .noise
        .or(Some(dlo_scenario::spec::NoiseSpec {
            std_dev: 0.1,
            outlier_fraction: 0.0,
            outlier_magnitude: 0.0,
            missing_fraction: 0.0,
            gripper_std_dev: 0.0,
        }));
    match validate(&s) {
        Err(ScenarioError::Invalid { field, .. }) => assert_eq!(field, "camera"),
        other => panic!("expected Invalid, got {other:?}"),
    }
}

#[test]
fn the_top_camera_sees_the_whole_working_area_from_above() {
    let s = load("task-c").unwrap().scenario;
    let c = CameraSpec::top_of(&s);
    // Straight down, above the grippers, looking at the table.
    assert_eq!((c.eye[0], c.eye[1]), (c.target[0], c.target[1]));
    assert!(c.eye[2] > 40.0 && c.target[2] == 0.0, "{c:?}");
    // Every peg's axis is inside the image, with its margin.
    for o in &s.obstacles {
        let depth = c.eye[2] - 40.0;
        let u = c.fx * (o.pose.x - c.eye[0]) / depth;
        let v = c.fy * (o.pose.y - c.eye[1]) / depth;
        assert!(u.abs() < 0.9 * c.width as f64 / 2.0, "{u}");
        assert!(v.abs() < 0.9 * c.height as f64 / 2.0, "{v}");
    }
}

#[test]
fn task_b_through_the_top_camera_reaches_every_goal_tracked_within_a_millimetre() {
    // The cable is routed around a peg, which hides part of it from the camera, and
    // the grippers' balls hide both ends (a third of the cable's pixels).
    let record = through_the_camera("task-b");
    let s = &record.summary;
    let t = s
        .tracking
        .as_ref()
        .expect("a camera run reports its tracking");
    assert!(t.rms_error_mean <= 1.0, "{t:?}");
    assert_eq!((t.lost_events, t.failed_updates), (0, 0), "{t:?}");
    assert!(t.mean_occluded > 0.2, "{t:?}");
    // Every goal reached judged on the truth: the planner tests the tracked shape
    // against the threshold less the tracking margin (`tracked_threshold`).
    assert!(s.success, "{:?}", s.failure);
    for g in &s.goals {
        let mse = g.final_true_mse.expect("judged on the truth");
        assert!(g.reached && mse <= g.threshold, "goal {}: {g:?}", g.index);
    }
}

#[test]
fn the_tracked_threshold_keeps_the_true_shape_within_the_users() {
    // √MSE_true <= √MSE_tracked + e: testing (√eps - e)² keeps the true MSE <= eps.
    let (eps, e) = (3.0, 0.5);
    let tight = dlo_scenario::tracked_threshold(eps, e);
    assert!((tight - (3f64.sqrt() - 0.5).powi(2)).abs() < 1e-12);
    assert!(((tight.sqrt() + e).powi(2) - eps).abs() < 1e-12);
    // A threshold of the margin's size is halved in RMS, not driven to zero.
    assert_eq!(dlo_scenario::tracked_threshold(0.25, 0.5), 0.25 / 4.0);
    // The planner tested the tighter threshold; the summary and the outputs keep
    // the user's.
    let record = through_the_camera("task-a");
    assert_eq!(record.summary.goals[0].threshold, 3.0);
    assert_eq!(record.thresholds(), vec![3.0]);
    let tight = dlo_scenario::tracked_threshold(3.0, dlo_scenario::CAMERA_MARGIN_RADII * 2.5);
    assert_eq!(record.trace.eps, vec![tight]);
}
