//! Grippers' and obstacles' names: they name `trace.csv`'s columns and the rerun
//! recording's entities, so an empty, repeated or path-like name is refused, naming
//! the field.

use dlo_scenario::{ScenarioError, parse};

fn refused_field(text: &str) -> (String, String) {
    match parse(text, "test") {
        Err(ScenarioError::Invalid { field, rule, .. }) => (field, rule),
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

#[test]
fn gripper_and_obstacle_names_are_checked() {
    let task_a = include_str!("../../../../scenarios/task_a.ron");
    let task_b = include_str!("../../../../scenarios/task_b.ron");
    assert!(parse(task_a, "a").is_ok() && parse(task_b, "b").is_ok());
    let cases = [
        (
            task_a.replacen("name: \"right\"", "name: \"left\"", 1),
            "grippers[1].name",
            "different",
        ),
        (
            task_a.replacen("name: \"left\"", "name: \"\"", 1),
            "grippers[0].name",
            "empty",
        ),
        (
            task_a.replacen("name: \"left\"", "name: \"le ft\"", 1),
            "grippers[0].name",
            "whitespace",
        ),
        (
            task_b.replacen("name: \"peg\"", "name: \"peg/2\"", 1),
            "obstacles[0].name",
            "'/'",
        ),
        (
            task_b.replacen("name: \"peg\"", "name: \"peg\\\\2\"", 1),
            "obstacles[0].name",
            "'/'",
        ),
    ];
    for (text, field, rule) in cases {
        let (got, why) = refused_field(&text);
        assert_eq!(got, field, "{why}");
        assert!(why.contains(rule), "{field}: {why}");
    }
}
