//! Automatic intermediate goals: the shipped tasks from their last goal alone, the
//! search's determinism, its typed failure and its settings' rules.

use std::path::{Path, PathBuf};

use dlo_scenario::spec::{AutoGoals, IntermediateGoals};
use dlo_scenario::{LoadedScenario, RunOptions, RunRecord, ScenarioError, load, load_file, run};

fn shipped(file: &str) -> LoadedScenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(file);
    load_file(&path).unwrap()
}

fn quiet_run(loaded: &LoadedScenario) -> Result<RunRecord, ScenarioError> {
    run(loaded, &RunOptions::default(), &mut |_| {})
}

fn auto(loaded: &mut LoadedScenario) -> &mut AutoGoals {
    match &mut loaded.scenario.planner.intermediate_goals {
        IntermediateGoals::Auto(a) => a,
        IntermediateGoals::Given => panic!("the scenario has no Auto(..)"),
    }
}

/// The generated goals are listed in order, lead to the scenario's goal, carry the
/// search's threshold and a waypoint per DOF; the last goal is the scenario's own.
fn check_planning(record: &RunRecord, threshold: f64) {
    let s = &record.summary;
    let planning = s.planning.as_ref().expect("the summary lists the search");
    assert!(!planning.generated.is_empty());
    assert_eq!(s.goals.len(), planning.generated.len() + 1);
    for (k, g) in planning.generated.iter().enumerate() {
        assert_eq!(g.goal, k + 1);
        assert_eq!(g.leads_to, 1);
        assert_eq!(g.threshold, 15.0);
        assert_eq!(g.waypoint.len(), record.dof_names.len());
        assert!(
            g.mse_to_goal >= 60.0,
            "spaced from the goal: {}",
            g.mse_to_goal
        );
    }
    assert_eq!(planning.ways.len(), 1);
    assert!(planning.ways[0].final_mse <= 15.0);
    assert_eq!(s.goals.last().unwrap().threshold, threshold);
}

#[test]
fn task_b_from_its_last_goal_alone_reaches_it_through_generated_goals() {
    let loaded = shipped("task_b_auto.ron");
    let record = quiet_run(&loaded).unwrap();
    let s = &record.summary;
    assert!(s.success, "{}", record.report());
    check_planning(&record, 3.0);
    let last = s.goals.last().unwrap();
    assert!(last.reached && last.final_true_mse.unwrap() <= 3.0);
    assert_eq!((s.gripper_corrections, s.max_penetration), (0, 0.0));

    // Without the search, the same goal alone is not reached.
    let mut given = loaded.clone();
    given.scenario.planner.intermediate_goals = IntermediateGoals::Given;
    let record = quiet_run(&given).unwrap();
    assert!(!record.summary.success);
    assert!(record.summary.planning.is_none());
}

#[test]
fn task_c_from_its_last_goal_alone_reaches_it_between_the_pegs() {
    let record = quiet_run(&shipped("task_c_auto.ron")).unwrap();
    let s = &record.summary;
    assert!(s.success, "{}", record.report());
    check_planning(&record, 1.5);
    assert!(s.goals.last().unwrap().final_true_mse.unwrap() <= 1.5);
    assert_eq!((s.gripper_corrections, s.max_penetration), (0, 0.0));
    // The search kept the gripper's height, as the scenario asks.
    let z = record.dof_names.iter().position(|n| n == "left.z").unwrap();
    let planning = s.planning.as_ref().unwrap();
    assert!(planning.generated.iter().all(|g| g.waypoint[z] == 30.0));
}

#[test]
fn the_search_gives_the_same_goals_with_one_thread_or_two() {
    let loaded = shipped("task_b_auto.ron");
    let with = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| quiet_run(&loaded).unwrap())
    };
    let (one, two) = (with(1), with(2));
    let generated = |r: &RunRecord| r.summary.planning.clone().unwrap().generated;
    assert_eq!(generated(&one), generated(&two));
    assert_eq!(one.goals, two.goals);
    assert_eq!(one.trace_csv(), two.trace_csv());
}

#[test]
fn no_way_within_the_budget_is_a_typed_error_with_the_best_mse() {
    // 17 is no multiple of a depth's segments (6 moves times the beam): the budget is
    // spent exactly, not overshot by the last depth.
    for budget in [17, 20] {
        spends_exactly(budget);
    }
}

fn spends_exactly(budget: usize) {
    let mut loaded = shipped("task_c_auto.ron");
    auto(&mut loaded).max_expansions = budget;
    match quiet_run(&loaded) {
        Err(ScenarioError::NoWay {
            goal,
            best_mse,
            expansions,
            reason,
        }) => {
            assert_eq!(goal, 1);
            assert!(best_mse.is_finite() && best_mse > 15.0, "{best_mse}");
            assert_eq!(expansions, budget);
            assert!(reason.contains("budget"), "{reason}");
        }
        other => panic!(
            "expected NoWay, got {other:?}",
            other = other.map(|r| r.summary)
        ),
    }
}

#[test]
fn the_shipped_last_goals_are_the_taught_ones() {
    for (task, file, goal) in [
        ("task-b", "goals/task_b_goal_3.csv", 2),
        ("task-c", "goals/task_c_goal_9.csv", 8),
    ] {
        let taught = dlo_scenario::teach_goals(&load(task).unwrap()).unwrap();
        let path: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios")
            .join(file);
        let n = taught.goals[goal].len();
        let shipped = dlo_scenario::output::read_points_csv(&path, n).unwrap();
        for (a, b) in taught.goals[goal].iter().zip(&shipped) {
            for i in 0..3 {
                assert!((a[i] - b[i]).abs() < 1e-6, "{task}: {a:?} against {b:?}");
            }
        }
    }
}

#[test]
fn an_increment_too_small_for_the_initial_motions_is_blamed_on_the_increment() {
    let mut loaded = shipped("task_c_auto.ron");
    let a = auto(&mut loaded);
    a.increment = 1e-4;
    a.max_expansions = 20;
    dlo_scenario::validate(&loaded.scenario).unwrap();
    match quiet_run(&loaded) {
        Err(ScenarioError::Invalid { field, rule, .. }) => {
            assert_eq!(field, "planner.intermediate_goals.increment");
            assert!(rule.contains("initial_motions[0].waypoints[0]"), "{rule}");
        }
        other => panic!(
            "expected Invalid, got {other:?}",
            other = other.map(|r| r.summary)
        ),
    }
}

/// A change to the search's settings.
type Change = fn(&mut AutoGoals);

#[test]
fn bad_search_settings_are_refused_naming_the_field() {
    let cases: [(Change, &str); 7] = [
        (|a| a.beam_width = 0, "beam_width"),
        (|a| a.beam_width = 100_000, "beam_width"),
        (|a| a.increment = 20.0, "increment"),
        (|a| a.step = f64::NAN, "step"),
        (|a| a.max_expansions = 10_000_000, "max_expansions"),
        (|a| a.fixed = vec!["left.w".into()], "fixed[0]"),
        (
            |a| a.fixed = ["x", "y", "z", "yaw"].map(|d| format!("left.{d}")).to_vec(),
            "fixed",
        ),
    ];
    for (change, field) in cases {
        let mut loaded = shipped("task_c_auto.ron");
        change(auto(&mut loaded));
        match dlo_scenario::validate(&loaded.scenario) {
            Err(ScenarioError::Invalid { field: f, .. }) => {
                assert_eq!(f, format!("planner.intermediate_goals.{field}"));
            }
            other => panic!("{field}: expected Invalid, got {other:?}"),
        }
    }
}
