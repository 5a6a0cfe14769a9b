//! Multi-goal runs: per-goal thresholds, the t_max refit cadence and the n_max window.

use crate::common;

use common::{Linear, TestLs, staircase};
use dlo_planner::{Event, Goal, Planner, PlannerConfig, Stage, mse};

#[test]
fn multi_goal_refit_every_t_max_and_window_capped_at_n_max() {
    let m = 3;
    let lin = Linear::random(m, 5, 11);
    let r0 = vec![0.0; m];
    let targets = [[4.0, 2.0, -1.0], [-2.0, 6.0, 3.0], [1.0, 1.0, 8.0]];
    let eps = [1.0, 0.1, 1e-6];
    let goals = targets
        .iter()
        .zip(eps)
        .map(|(t, e)| Goal::new(lin.eval(t), e))
        .collect();
    let (t_max, n_max) = (7, 20);
    let mut config = PlannerConfig::new(goals, vec![staircase(&r0, 1.2)], common::THESIS_STEPS);
    config.sample_increment = 0.2;
    config.t_max = t_max;
    config.n_max = n_max;
    let planner = Planner::new(config, TestLs::boxed(m, 15)).unwrap();
    // The plant executes half of each command, so every goal is approached
    // geometrically and its own threshold decides where tracking stops.
    let mut plant = lin.plant(r0);
    plant.gain = 0.5;
    let outcome = planner.run(&mut plant);
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let trace = &outcome.trace;

    // Window: grows to n_max, then every push evicts.
    for s in &trace.samples {
        assert_eq!(s.window_len, (s.index + 1).min(n_max));
        assert_eq!(s.evicted, s.index >= n_max);
    }
    assert!(trace.samples.len() > 3 * n_max);

    // Refits: the initial fit after the initial motions, then one every t_max samples,
    // counted across goal changes (t is not reset between goals in Algorithm 2).
    let initial = trace
        .samples
        .iter()
        .filter(|s| matches!(s.stage, Stage::InitialMotion { .. }))
        .count();
    let done_at = trace.events.iter().find_map(|e| match e {
        Event::InitialMotionDone { sample, .. } => Some(*sample),
        _ => None,
    });
    assert_eq!(done_at, Some(initial));
    assert!(initial >= 18);
    // Every fit attempt, successful or not (a window from one straight decision is
    // rank-deficient, so some periodic fits fail and keep the previous model).
    let attempts: Vec<(usize, Option<usize>)> = trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Refit { sample, goal, .. } | Event::RefitFailed { sample, goal, .. } => {
                Some((*sample, *goal))
            }
            _ => None,
        })
        .collect();
    assert_eq!(attempts[0], (initial, None));
    assert_eq!(trace.refits().next().unwrap().0, initial);
    let periodic: Vec<usize> = attempts[1..].iter().map(|r| r.0).collect();
    let expected: Vec<usize> = (1..)
        .map(|k| initial + k * t_max)
        .take_while(|&s| s <= trace.samples.len())
        .collect();
    assert_eq!(periodic, expected);
    assert!(periodic.len() >= 5);
    assert!(trace.refits().count() >= 2);
    // A periodic fit belongs to the goal being tracked at that sample.
    for &(sample, goal) in &attempts[1..] {
        let g = goal.expect("periodic fits happen while tracking");
        assert_eq!(trace.samples[sample - 1].stage, Stage::Tracking { goal: g });
    }
    // Each refit reports at most n_max samples.
    for (_, _, report) in trace.refits() {
        assert!(report.samples <= n_max);
    }

    // Goals reached in order, each within its own threshold.
    let reached: Vec<(usize, f64)> = trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::GoalReached { goal, mse, .. } => Some((*goal, *mse)),
            _ => None,
        })
        .collect();
    assert_eq!(
        reached.iter().map(|r| r.0).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );
    for (g, v) in reached {
        assert!(v <= eps[g]);
    }
    // The first goal is reached loosely: its final MSE is well above the last's.
    let rows = trace.goal_rows();
    assert_eq!(rows.len(), 3);
    assert!(rows[0].final_mse.unwrap() > 1e-3, "{rows:?}");
    assert!(rows[2].final_mse.unwrap() <= 1e-6);
    // Thesis-style table: start MSE of goal i+1 is the MSE to goal i+1 where goal i ended.
    for row in &rows {
        assert!(row.start_mse.unwrap() >= row.final_mse.unwrap());
        assert!(row.samples > 0 && row.decisions > 0);
        let refits_in_goal = row.refit_mse.len();
        assert!(refits_in_goal <= row.samples / t_max + 1);
    }
    assert!(mse(&plant.cable(), &lin.eval(&targets[2])).unwrap() <= 1e-6);
    let table = trace.goal_table_markdown();
    assert!(table.contains("| 2 | 0.000001 |"), "{table}");
}

#[test]
fn without_refits_the_initial_model_is_kept() {
    let m = 2;
    let lin = Linear::random(m, 3, 12);
    let r0 = vec![0.0; m];
    let mut config = PlannerConfig::new(
        vec![Goal::new(lin.eval(&[5.0, 5.0]), 1e-6)],
        vec![staircase(&r0, 1.0)],
        common::THESIS_STEPS,
    );
    config.sample_increment = 0.5;
    config.t_max = 1_000_000;
    let planner = Planner::new(config, TestLs::boxed(m, 9)).unwrap();
    let outcome = planner.run(&mut lin.plant(r0));
    assert!(outcome.is_done());
    assert_eq!(outcome.trace.refits().count(), 1);
}

#[test]
fn a_failed_periodic_refit_keeps_the_previous_model() {
    // A window of 5 samples from one straight decision has rank 1 < m = 2: the
    // periodic fits fail, the initial model stays in use and still reaches the goal.
    let m = 2;
    let lin = Linear::random(m, 3, 13);
    let r0 = vec![0.0; m];
    let mut config = PlannerConfig::new(
        vec![Goal::new(lin.eval(&[6.0, 4.0]), 1e-8)],
        vec![staircase(&r0, 1.0)],
        common::THESIS_STEPS,
    );
    config.sample_increment = 0.2;
    config.t_max = 5;
    config.n_max = 6;
    let planner = Planner::new(config, TestLs::boxed(m, 9)).unwrap();
    let outcome = planner.run(&mut lin.plant(r0));
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let failed: Vec<_> = outcome
        .trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::RefitFailed {
                error,
                kept_previous,
                ..
            } => Some((error.clone(), *kept_previous)),
            _ => None,
        })
        .collect();
    assert!(!failed.is_empty());
    assert!(failed.iter().all(|(e, kept)| *kept && e.contains("rank")));
}
