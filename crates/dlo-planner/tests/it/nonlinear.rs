//! A smooth nonlinear plant (no rod) whose Jacobian turns by more than 90 degrees
//! between the start and the goal: the initial model alone cannot get there, the
//! periodic refit of Algorithm 2 can, and so can a refit when the stale model's step
//! vanishes.

use crate::common;

use common::{MapPlant, TestLs, complex_square_cable as cable, polar};
use dlo_planner::{
    AdaptiveWindow, Event, Failure, Goal, Planner, PlannerConfig, StallConfig, WindowRule, mse,
};

fn config(t_max: usize, refit_on_zero_step: bool) -> PlannerConfig {
    let mut c = common::complex_square_config(t_max, refit_on_zero_step);
    c.stall = Some(StallConfig {
        window: 1000,
        min_relative_improvement: 0.01,
    });
    c
}

fn run(t_max: usize, refit_on_zero_step: bool) -> (dlo_planner::Outcome, Vec<f64>) {
    let planner = Planner::new(config(t_max, refit_on_zero_step), TestLs::boxed(2, 6)).unwrap();
    let mut plant = MapPlant::new(polar(10.0, 0.0), cable);
    let outcome = planner.run(&mut plant);
    (outcome, plant.r.clone())
}

#[test]
fn periodic_refit_is_needed() {
    let target = cable(&polar(10.0, 150.0));
    let (with, r_with) = run(20, false);
    let (without, r_without) = run(usize::MAX / 2, false);

    // With a refit every 20 samples the model follows the turning Jacobian.
    assert!(with.is_done(), "{:?}", with.result);
    assert!(mse(&cable(&r_with), &target).unwrap() <= 1e-4);
    assert!(with.trace.refits().count() > 5);

    // With the initial model only, the planner settles on a spurious fixed point where
    // G0 (c_D - c) vanishes, far from the goal: it fails (zero step, stall or budget).
    match &without.result {
        Err(
            Failure::ZeroStep { mse, .. }
            | Failure::Stalled { mse, .. }
            | Failure::GoalBudgetExhausted { mse, .. },
        ) => {
            assert!(*mse > 100.0, "mse {mse}");
        }
        other => panic!("expected a failure, got {other:?}"),
    }
    assert!(mse(&cable(&r_without), &target).unwrap() > 100.0);
    assert_eq!(without.trace.refits().count(), 1);
    // It got stuck: over the last half of its samples the MSE did not improve by 1 %.
    let mses: Vec<f64> = without.trace.goal_samples(0).map(|s| s.mse).collect();
    let half = &mses[mses.len() / 2..];
    assert!(half.last().unwrap() > &(0.99 * half[0]));
}

#[test]
fn a_refit_at_the_stale_models_stationary_point_gets_there_too() {
    // A periodic refit every 200 samples comes too late: the model of the initial motions
    // leads to its spurious fixed point first, where its step vanishes.
    let target = cable(&polar(10.0, 150.0));
    let (strict, _) = run(200, false);
    assert!(
        matches!(strict.result, Err(Failure::ZeroStep { .. })),
        "{:?}",
        strict.result
    );
    assert_eq!(strict.trace.refits().count(), 1);
    // Fitting the window again there (and at the next such point) gets to the goal.
    let (outcome, r) = run(200, true);
    assert!(outcome.is_done(), "{:?}", outcome.result);
    assert!(mse(&cable(&r), &target).unwrap() <= 1e-4);
    assert!(outcome.trace.refits().count() > 2);
}

#[test]
fn an_adaptive_window_drops_the_samples_a_turned_jacobian_made_stale() {
    // No periodic refit and no refit at a zero step: with a fixed window of 2000
    // samples the model of the initial motions is the only one, and it fails.
    let target = cable(&polar(10.0, 150.0));
    let long = |window| {
        let mut c = config(usize::MAX / 2, false);
        c.n_max = 2000;
        c.window = window;
        let planner = Planner::new(c, TestLs::boxed(2, 6)).unwrap();
        let mut plant = MapPlant::new(polar(10.0, 0.0), cable);
        let outcome = planner.run(&mut plant);
        (outcome, plant.r.clone())
    };
    let (fixed, _) = long(WindowRule::Fixed);
    assert!(!fixed.is_done(), "{:?}", fixed.result);
    assert_eq!(fixed.trace.refits().count(), 1);
    // The adaptive window notices the model mispredicting as the Jacobian turns, cuts
    // the window and fits afresh on the newest samples, and gets there.
    let (adaptive, r) = long(WindowRule::Adaptive(AdaptiveWindow {
        min: 8,
        max_error: 0.3,
        ..AdaptiveWindow::default()
    }));
    assert!(adaptive.is_done(), "{:?}", adaptive.result);
    assert!(mse(&cable(&r), &target).unwrap() <= 1e-4);
    let cuts: Vec<(usize, usize)> = adaptive
        .trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::WindowCut { from, to, .. } => Some((*from, *to)),
            _ => None,
        })
        .collect();
    assert!(!cuts.is_empty());
    for (from, to) in &cuts {
        assert!(to < from && *to >= 8, "{from} -> {to}");
    }
    // Every cut is followed by a fit.
    assert_eq!(adaptive.trace.refits().count(), cuts.len() + 1);
}

#[test]
fn an_adaptive_window_leaves_a_model_that_predicts_alone() {
    // A linear plant: the model of the initial motions predicts every step exactly,
    // so the adaptive window never cuts and the run is the fixed window's.
    let lin = common::Linear::random(2, 2, 5);
    let start = vec![0.0, 0.0];
    let goal = Goal::new(lin.eval(&[6.0, -4.0]), 1e-6);
    let run = |window| {
        let mut c = PlannerConfig::new(
            vec![goal.clone()],
            vec![common::staircase(&start, 1.0)],
            common::THESIS_STEPS,
        );
        c.window = window;
        let planner = Planner::new(c, TestLs::boxed(2, 6)).unwrap();
        planner.run(&mut lin.plant(start.clone()))
    };
    let fixed = run(WindowRule::Fixed);
    let adaptive = run(WindowRule::Adaptive(AdaptiveWindow::default()));
    assert!(adaptive.is_done(), "{:?}", adaptive.result);
    assert!(
        !adaptive
            .trace
            .events
            .iter()
            .any(|e| matches!(e, Event::WindowCut { .. }))
    );
    assert_eq!(fixed.trace.samples, adaptive.trace.samples);
}

#[test]
fn adaptive_window_settings_are_checked() {
    let mut c = config(100, true);
    c.window = WindowRule::Adaptive(AdaptiveWindow {
        min: 0,
        ..AdaptiveWindow::default()
    });
    let err = Planner::new(c.clone(), TestLs::boxed(2, 6)).unwrap_err();
    assert!(err.to_string().contains("window.min"), "{err}");
    // A min above the window's half (the default 200 with n_max = 60) is accepted: it
    // acts as that half.
    c.window = WindowRule::Adaptive(AdaptiveWindow::default());
    assert!(c.n_max < AdaptiveWindow::default().min);
    assert!(Planner::new(c, TestLs::boxed(2, 6)).is_ok());
}

#[test]
fn a_decisions_iteration_cap_is_bounded() {
    for bad in [0, 1001] {
        let mut c = config(100, true);
        c.decision = dlo_planner::DecisionRule::Constrained(dlo_planner::ConstrainedDecision {
            max_iterations: bad,
            ..Default::default()
        });
        let err = Planner::new(c, TestLs::boxed(2, 6)).unwrap_err();
        assert!(err.to_string().contains("decision.max_iterations"), "{err}");
    }
}
