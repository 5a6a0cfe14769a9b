//! Friction in scenarios: `table.friction` and `obstacles[i].friction` checked by
//! field, `RunOptions::friction` (`dlo run --friction`) on the table, and a run
//! that touches the board changed by it.

use crate::common::first_goals;
use dlo_scenario::{RunOptions, ScenarioError, load, run, validate};

#[test]
fn friction_coefficients_out_of_range_are_refused_naming_the_field() {
    for mu in [-0.1, f64::NAN, 10.5] {
        let mut s = load("task-b").unwrap().scenario;
        s.table.as_mut().unwrap().friction = mu;
        match validate(&s) {
            Err(ScenarioError::Invalid { field, .. }) => assert_eq!(field, "table.friction"),
            other => panic!("{mu}: expected Invalid, got {other:?}"),
        }
        let mut s = load("task-b").unwrap().scenario;
        s.obstacles[0].friction = mu;
        match validate(&s) {
            Err(ScenarioError::Invalid { field, .. }) => {
                assert_eq!(field, "obstacles[0].friction");
            }
            other => panic!("{mu}: expected Invalid, got {other:?}"),
        }
    }
    let mut s = load("task-b").unwrap().scenario;
    s.table.as_mut().unwrap().friction = 10.0;
    s.obstacles[0].friction = 0.3;
    validate(&s).unwrap();
}

#[test]
fn run_options_friction_is_checked_and_needs_a_table() {
    let opts = RunOptions {
        friction: Some(-1.0),
        ..RunOptions::default()
    };
    match run(&load("task-a").unwrap(), &opts, &mut |_| {}) {
        Err(ScenarioError::Invalid { field, .. }) => assert_eq!(field, "friction"),
        other => panic!("expected Invalid, got {:?}", other.map(|r| r.summary)),
    }
    let mut loaded = load("task-a").unwrap();
    loaded.scenario.table = None;
    let opts = RunOptions {
        friction: Some(0.3),
        ..RunOptions::default()
    };
    match run(&loaded, &opts, &mut |_| {}) {
        Err(ScenarioError::Invalid { field, rule, .. }) => {
            assert_eq!(field, "friction");
            assert!(rule.contains("no table"), "{rule}");
        }
        other => panic!("expected Invalid, got {:?}", other.map(|r| r.summary)),
    }
}

#[test]
fn friction_on_the_board_changes_a_run_that_drags_the_cable_over_it() {
    // Task C's first goal: the cable lies on the board (its smallest gap is the
    // barrier's rest gap), so the board's friction changes its equilibria.
    let loaded = first_goals("task-c", 1);
    let free = run(&loaded, &RunOptions::default(), &mut |_| {}).unwrap();
    let opts = RunOptions {
        friction: Some(0.3),
        ..RunOptions::default()
    };
    let rough = run(&loaded, &opts, &mut |_| {}).unwrap();
    assert!(free.summary.min_gap < 0.01, "{}", free.summary.min_gap);
    assert!(rough.summary.success, "{:?}", rough.summary.failure);
    assert_ne!(free.trace_csv(), rough.trace_csv());
    // μ = 0 is the frictionless run, bit for bit.
    let zero = RunOptions {
        friction: Some(0.0),
        ..RunOptions::default()
    };
    let zero = run(&loaded, &zero, &mut |_| {}).unwrap();
    assert_eq!(zero.trace_csv(), free.trace_csv());
}

/// `task` with μ = `mu` on the board, run noise-free.
fn rough_run(task: &str, mu: f64) -> dlo_scenario::Summary {
    let opts = RunOptions {
        friction: Some(mu),
        ..RunOptions::default()
    };
    run(&load(task).unwrap(), &opts, &mut |_| {})
        .unwrap()
        .summary
}

#[test]
fn task_a_with_friction_on_the_board_reaches_its_goal() {
    // With mu = 0.6 the teaching presses a node onto the board whose lagged normal force
    // settles only after tens of lagged iterations (8 failed the teaching).
    for mu in [0.3, 0.6] {
        let s = rough_run("task-a", mu);
        assert!(s.success, "mu {mu}: {:?}", s.failure);
        assert!(s.goals.iter().all(|g| g.reached));
    }
}

#[test]
fn task_b_with_friction_on_the_board_runs_without_a_plant_error() {
    // Before the lagged iterations were relaxed, the cable pressed onto the board
    // between nodes 25 and 26 flipped its load between them and failed the solve after
    // 2225 samples (`LagNotConverged`). Task B does not yet reach its first goal with
    // mu = 0.3 (a zero step at MSE 10.4, eps 3): what fails is the planner, not the
    // plant.
    let s = rough_run("task-b", 0.3);
    let failure = s.failure.unwrap_or_default();
    assert!(!failure.contains("plant error"), "{failure}");
    assert!(s.total_samples > 2225, "{}", s.total_samples);
}
