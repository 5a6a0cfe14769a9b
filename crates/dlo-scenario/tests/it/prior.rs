//! The diminishing-rigidity prior in scenarios: the shipped tasks start without an
//! initial motion, the scenario syntax is checked before anything runs, and a task
//! without initial motions needs a prior.

use crate::common;

use common::first_goals;
use dlo_scenario::spec::{PriorSpec, RigiditySpec};
use dlo_scenario::{RunOptions, ScenarioError, load, parse, run};

fn rigidity(usage: dlo_planner::PriorUse) -> PriorSpec {
    PriorSpec::DiminishingRigidity(RigiditySpec {
        usage,
        ..RigiditySpec::default()
    })
}

fn without_initial_motions(prior: PriorSpec) -> RunOptions {
    RunOptions {
        prior: Some(prior),
        skip_initial_motions: true,
        ..RunOptions::default()
    }
}

#[test]
fn task_a_and_task_bs_first_goals_are_reached_from_the_prior_without_initial_motions() {
    for (task, goals) in [("task-a", 1), ("task-b", 2)] {
        let loaded = first_goals(task, goals);
        let opts = without_initial_motions(rigidity(dlo_planner::PriorUse::default()));
        let record = run(&loaded, &opts, &mut |_| {}).unwrap();
        let s = &record.summary;
        assert!(s.success, "{task}: {}", record.report());
        assert_eq!(s.initial_samples, 0, "{task}");
        assert_eq!(s.prior, "regularised");
        assert_eq!(s.gripper_corrections, 0);
        for g in &s.goals {
            assert!(g.final_true_mse.unwrap() <= g.threshold, "{task}");
        }
    }
}

#[test]
fn the_prior_alone_is_named_and_never_fits() {
    let loaded = first_goals("task-a", 1);
    let opts = without_initial_motions(rigidity(dlo_planner::PriorUse::Alone));
    let record = run(&loaded, &opts, &mut |_| {}).unwrap();
    assert!(record.summary.success, "{}", record.report());
    assert_eq!(record.summary.prior, "alone");
    assert_eq!(record.trace.estimator, "diminishing-rigidity");
    assert!(record.trace.refits().all(|(_, _, r)| r.samples == 0));
}

fn with_planner_field(field: &str) -> String {
    let text = include_str!("../../../../scenarios/task_a.ron");
    let at = text
        .find("planner: PlannerSpec(")
        .expect("task A has a planner");
    let at = at + "planner: PlannerSpec(".len();
    format!("{}\n        {field},{}", &text[..at], &text[at..])
}

fn invalid_field(text: &str) -> String {
    match parse(text, "test") {
        Err(ScenarioError::Invalid { field, .. }) => field,
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

#[test]
fn the_scenario_syntax_has_defaults_and_names_the_field_it_refuses() {
    let scenario = parse(&with_planner_field("prior: DiminishingRigidity()"), "test").unwrap();
    assert_eq!(
        scenario.planner.prior,
        Some(PriorSpec::DiminishingRigidity(RigiditySpec::default()))
    );
    let scenario = parse(
        &with_planner_field(
            "prior: DiminishingRigidity(translation: 3.0, usage: Regularised(samples: 50.0, half_life: inf))",
        ),
        "test",
    )
    .unwrap();
    let Some(PriorSpec::DiminishingRigidity(r)) = scenario.planner.prior else {
        panic!("no prior");
    };
    assert_eq!(r.translation, 3.0);
    assert_eq!(r.rotation, 2.0);
    for (field, expected) in [
        (
            "prior: DiminishingRigidity(translation: -1.0)",
            "planner.prior.translation",
        ),
        (
            "prior: DiminishingRigidity(rotation: 51.0)",
            "planner.prior.rotation",
        ),
        (
            "prior: DiminishingRigidity(rotation: NaN)",
            "planner.prior.rotation",
        ),
        (
            "prior: DiminishingRigidity(usage: Regularised(samples: 0.0))",
            "planner.prior.usage.samples",
        ),
        (
            "prior: DiminishingRigidity(usage: Regularised(half_life: -3.0))",
            "planner.prior.usage.half_life",
        ),
    ] {
        assert_eq!(
            invalid_field(&with_planner_field(field)),
            expected,
            "{field}"
        );
    }
    // A misspelt field is an error, not ignored.
    assert!(
        parse(
            &with_planner_field("prior: DiminishingRigidity(tranlsation: 1.0)"),
            "test"
        )
        .is_err()
    );
}

#[test]
fn no_initial_motion_needs_a_prior() {
    let text = include_str!("../../../../scenarios/task_a.ron");
    let start = text.find("initial_motions: [").unwrap();
    let end = start + text[start..].find("],").unwrap() + 2;
    let empty = format!("{}initial_motions: [],{}", &text[..start], &text[end..]);
    // The file is valid (its equilibrium needs no planner); checking it for a run is
    // not, and a prior given to the run makes it so.
    let scenario = parse(&empty, "test").unwrap();
    let no_motions = dlo_scenario::LoadedScenario {
        scenario,
        base_dir: None,
        origin: "test".into(),
    };
    assert!(dlo_scenario::equilibrium(&no_motions).is_ok());
    match dlo_scenario::check(&no_motions) {
        Err(ScenarioError::Invalid { field, rule, .. }) => {
            assert_eq!(field, "initial_motions");
            assert!(rule.contains("prior"), "{rule}");
        }
        other => panic!("expected an invalid initial_motions, got {other:?}"),
    }
    let with_prior = RunOptions {
        prior: Some(PriorSpec::DiminishingRigidity(RigiditySpec::default())),
        max_samples_total: Some(1),
        ..RunOptions::default()
    };
    assert!(!matches!(
        run(&no_motions, &with_prior, &mut |_| {}),
        Err(ScenarioError::Invalid { .. })
    ));
    let loaded = load("task-a").unwrap();
    let opts = RunOptions {
        skip_initial_motions: true,
        ..RunOptions::default()
    };
    match run(&loaded, &opts, &mut |_| {}) {
        Err(ScenarioError::Invalid { field, .. }) => assert_eq!(field, "initial_motions"),
        other => panic!(
            "expected an invalid initial_motions, got {:?}",
            other.map(|r| r.summary)
        ),
    }
}
