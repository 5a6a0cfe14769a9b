//! Obstacles as a robot sees them: a move into a peg is refused (or slid along, if
//! asked), the constraints the simulator hands the planner keep the gripper clear,
//! the two-gripper Task D runs end to end with the constrained decision, and a
//! degenerate mesh is refused by its field.

use dlo_planner::{ConstraintKind, Event, ObstacleId, Plant};
use dlo_scenario::{RunOptions, SimError, Simulation, load, run};

/// Task C's simulator with the left gripper driven in small steps to (80, 60, 30),
/// 9.1 mm from peg 1's surface (peg 1: axis (90, 50), radius 5; obstacle 1, the
/// table being obstacle 0).
fn near_peg_1(slide: bool) -> Simulation {
    let mut loaded = load("task-c").unwrap();
    loaded.scenario.simulator.slide_along_obstacles = slide;
    let mut sim = Simulation::new(&loaded.scenario, 1).unwrap();
    let from = sim.r();
    let to = [80.0, 60.0, 30.0, 0.0];
    for k in 1..=200 {
        let t = k as f64 / 200.0;
        let r: Vec<f64> = from.iter().zip(&to).map(|(a, b)| a + (b - a) * t).collect();
        sim.move_to(&r).unwrap();
    }
    sim
}

/// Towards peg 1's axis, horizontally.
fn into_peg(length: f64) -> [f64; 4] {
    let h = std::f64::consts::FRAC_1_SQRT_2 * length;
    [h, -h, 0.0, 0.0]
}

#[test]
fn a_move_into_a_peg_is_refused_by_default_and_slid_along_only_when_asked() {
    let mut sim = near_peg_1(false);
    let before = sim.r();
    let err = sim.apply(&into_peg(10.0)).unwrap_err();
    assert!(matches!(err, SimError::GripperRefused { .. }), "{err}");
    assert!(err.to_string().contains("peg-1"), "{err}");
    assert_eq!(sim.r(), before, "a refused move changes nothing");
    assert_eq!(sim.gripper_corrections(), 1);

    let mut sim = near_peg_1(true);
    sim.apply(&into_peg(10.0)).unwrap();
    assert_eq!(
        sim.gripper_corrections(),
        1,
        "a slid move is a correction too"
    );
    let r = sim.r();
    let gap = (r[0] - 90.0).hypot(r[1] - 50.0) - 5.0;
    assert!(gap >= 2.5, "the slid gripper stays clear: gap {gap}");
    assert!(r != before);
}

#[test]
fn the_gripper_rows_keep_the_clamp_clear_all_the_way_to_their_bound() {
    let mut sim = near_peg_1(false);
    let c = sim.constraints();
    let row = c
        .rows
        .iter()
        .find(|r| {
            r.kind
                == ConstraintKind::GripperObstacle {
                    gripper: 0,
                    point: 0,
                    obstacle: ObstacleId(1),
                }
        })
        .expect("a row for peg 1");
    // The furthest move into the peg the row allows.
    let dir = into_peg(1.0);
    let along: f64 = row.a.iter().zip(&dir).map(|(a, d)| a * d).sum();
    assert!(along > 0.0 && row.b > 0.0);
    let t = row.b / along;
    let dr: Vec<f64> = dir.iter().map(|d| d * t).collect();
    sim.apply(&dr).unwrap();
    assert_eq!(sim.gripper_corrections(), 0);
    // And a little further would have been refused.
    assert!(sim.apply(&into_peg(3.0)).is_err());
    // Tracking points near the pegs come with their gaps.
    assert!(
        c.points.iter().all(|p| p.obstacle != ObstacleId(0)),
        "no point rows for the table"
    );
}

#[test]
fn task_d_two_grippers_reach_every_goal_clear_of_the_pegs_and_each_other() {
    let loaded = load("task-d").unwrap();
    let record = run(&loaded, &RunOptions::default(), &mut |_| {}).unwrap();
    let s = &record.summary;
    assert!(s.success, "{}", record.report());
    assert_eq!(s.decision, "constrained");
    assert_eq!(s.gripper_corrections, 0);
    assert_eq!(s.max_penetration, 0.0);
    assert_eq!(record.trace.m, 8);
    assert!(s.goals.len() >= 4 && s.goals.iter().all(|g| g.reached));
    // The grippers kept the separation (4 cable radii) and stayed clear of the pegs.
    let radius = loaded.scenario.cable.radius;
    for x in &record.trace.samples {
        let r = &x.r;
        let apart = ((r[0] - r[4]).powi(2) + (r[1] - r[5]).powi(2) + (r[2] - r[6]).powi(2)).sqrt();
        assert!(apart >= 4.0 * radius, "sample {}: {apart}", x.index);
        for (px, py) in [(70.0, 45.0), (110.0, 45.0)] {
            for g in [0, 4] {
                let gap = (r[g] - px).hypot(r[g + 1] - py) - 5.0;
                assert!(gap >= radius, "sample {}: gap {gap}", x.index);
            }
        }
    }
    // Every decision was a constrained one, with the simulator's rows: 4 z limits,
    // 2 x 3 gripper-obstacle rows (board and pegs), separation and cable length at
    // least (the run asks for constraints only before a decision,
    // `Planner::wants_constraints`, and never missed one).
    let constrained = record
        .trace
        .events
        .iter()
        .filter(|e| matches!(e, Event::ConstrainedDecision { rows, .. } if *rows >= 12))
        .count();
    let decisions = record
        .trace
        .events
        .iter()
        .filter(|e| matches!(e, Event::Decision { .. }))
        .count();
    assert_eq!(constrained, decisions);
}

#[test]
fn a_flat_mesh_is_refused_naming_its_field_and_its_name_once() {
    let mut loaded = dlo_scenario::load("task-b").unwrap();
    loaded.scenario.obstacles[0].shape = dlo_scenario::spec::ShapeSpec::ConvexMesh {
        points: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
        ],
    };
    let message = match Simulation::new(&loaded.scenario, 1) {
        Err(e @ dlo_scenario::ScenarioError::Invalid { .. }) => e.to_string(),
        other => panic!("expected Invalid, got {:?}", other.map(|_| ())),
    };
    assert!(message.contains("`obstacles[0].shape.points`"), "{message}");
    assert_eq!(message.matches("`peg`").count(), 1, "{message}");
}
