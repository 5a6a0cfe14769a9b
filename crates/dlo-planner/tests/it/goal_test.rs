//! When the goal is tested: before each decision (Algorithm 2) or after every sample.

use crate::common;

use common::{TestLs, two_goal_linear_run};
use dlo_planner::{Event, GoalTest, Planner, PlannerConfig, Stage};

/// The MSE at which goal 0 was declared reached and the samples spent on it, on
/// the linear plant from `r0`.
fn first_goal(config: PlannerConfig, lin: &common::Linear, r0: Vec<f64>) -> (f64, usize) {
    let planner = Planner::new(config, TestLs::boxed(4, 15)).unwrap();
    let outcome = planner.run(&mut lin.plant(r0));
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let reached = outcome.trace.events.iter().find_map(|e| match e {
        Event::GoalReached {
            goal: 0,
            mse,
            samples_in_goal,
            ..
        } => Some((*mse, *samples_in_goal)),
        _ => None,
    });
    let (mse, samples) = reached.expect("goal 0 reached");
    let tracked = outcome
        .trace
        .samples
        .iter()
        .filter(|s| s.stage == Stage::Tracking { goal: 0 })
        .count();
    assert_eq!(tracked, samples);
    (mse, samples)
}

#[test]
fn every_sample_stops_a_decision_where_it_enters_the_goal() {
    // The linear plant's model is exact after the initial path, so each decision
    // ends on the goal itself; goal 0's threshold (0.5) is a ball the cable enters
    // before the decision ends.
    let (lin, r0, config) = two_goal_linear_run();
    assert_eq!(config.goal_test, GoalTest::Decisions);
    let (at_decisions, samples_decisions) = first_goal(config.clone(), &lin, r0.clone());
    let mut every = config;
    every.goal_test = GoalTest::EverySample;
    let (at_sample, samples_every) = first_goal(every, &lin, r0);
    assert!(
        at_decisions < 1e-6,
        "Algorithm 2 lands on the goal: {at_decisions}"
    );
    assert!(
        at_sample <= 0.5 && at_sample > 0.1,
        "reached on entering the ball: {at_sample}"
    );
    assert!(
        samples_every < samples_decisions,
        "{samples_every} samples, not fewer than {samples_decisions}"
    );
}
