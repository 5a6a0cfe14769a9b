//! The recovery from false fixed points and the travel window: the complex-square
//! plant, whose Jacobian turns by more than 90 degrees on the way, stops Algorithm 2
//! as written at a spurious fixed point of the initial model; the default rules find
//! a way down with a bounded number of probes and fits, and the travel window spans
//! the same gripper motion whatever the sample increment.

use crate::common;

use dlo_jacobian::EstimatorKind;

use common::{Linear, MapPlant, TestLs, complex_square_cable as cable, polar, staircase};
use dlo_planner::{
    Event, Failure, Goal, Planner, PlannerConfig, Recovery, RecoveryAction, RecoveryReason,
    StepSizes, TravelWindow, mse,
};

/// The complex-square run with `recovery` and no refit but the recovery's: neither
/// `t_max` nor a travel refit period ever comes, and a zero step is not refitted.
fn without_periodic_refit(recovery: Option<Recovery>) -> (dlo_planner::Outcome, Vec<f64>) {
    let mut config = common::complex_square_config(usize::MAX / 2, false);
    config.recovery = recovery;
    config.zero_step = PlannerConfig::DEFAULT_ZERO_STEP;
    let planner = Planner::new(config, TestLs::boxed(2, 6)).unwrap();
    let mut plant = MapPlant::new(polar(10.0, 0.0), cable);
    let outcome = planner.run(&mut plant);
    (outcome, plant.r.clone())
}

/// The default recovery with the no-progress trigger on.
fn with_patience() -> Recovery {
    Recovery {
        patience: Some(4),
        ..Recovery::default()
    }
}

fn recoveries(trace: &dlo_planner::Trace) -> Vec<(RecoveryReason, RecoveryAction)> {
    trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Recovery { reason, action, .. } => Some((*reason, *action)),
            _ => None,
        })
        .collect()
}

#[test]
fn the_recovery_finds_a_way_down_from_a_false_fixed_point() {
    let target = cable(&polar(10.0, 150.0));
    // Without the recovery the initial model's stationary point ends the run far from
    // the goal, once its (relative) zero step is met.
    let (stuck, r_stuck) = without_periodic_refit(None);
    assert!(
        matches!(stuck.result, Err(Failure::ZeroStep { mse, .. }) if mse > 100.0),
        "{:?}",
        stuck.result
    );
    assert!(mse(&cable(&r_stuck), &target).unwrap() > 100.0);

    // With it, counting decisions without progress too (`patience`): probes and local
    // fits, each an event with its reason, and the goal.
    let (outcome, r) = without_periodic_refit(Some(with_patience()));
    assert!(outcome.is_done(), "{:?}", outcome.result);
    assert!(mse(&cable(&r), &target).unwrap() <= 1e-4);
    let events = recoveries(&outcome.trace);
    let probes = events
        .iter()
        .filter(|(_, a)| matches!(a, RecoveryAction::Probe { .. }))
        .count();
    let local_fits = events
        .iter()
        .filter(|(_, a)| matches!(a, RecoveryAction::LocalFit { .. }))
        .count();
    assert!(probes >= 1, "{events:?}");
    assert!(probes <= Recovery::default().max_per_goal);
    assert_eq!(
        local_fits, probes,
        "every probe ends in a local fit: {events:?}"
    );
    // A probe moves both DOF, out and back, in samples of at most 0.25: 0.2 u = 0.4.
    for (_, action) in &events {
        if let RecoveryAction::Probe { dofs, samples, .. } = action {
            assert_eq!((*dofs, *samples), (2, 4 * 2));
        }
    }
    // Fits stay bounded: the initial one and one local fit per probe.
    let fits = outcome.trace.refits().count();
    assert_eq!(fits, 1 + probes);
}

#[test]
fn a_zero_step_alone_starts_a_probe_that_gets_there() {
    // A periodic refit every 200 samples comes too late: the initial model leads to
    // its spurious fixed point first, where its step collapses. Without a refit at
    // the zero step the thesis's rules end there; the default recovery probes.
    let target = cable(&polar(10.0, 150.0));
    let run = |recovery: Option<Recovery>| {
        let mut config = common::complex_square_config(200, false);
        config.recovery = recovery;
        config.zero_step = PlannerConfig::DEFAULT_ZERO_STEP;
        let planner = Planner::new(config, TestLs::boxed(2, 6)).unwrap();
        let mut plant = MapPlant::new(polar(10.0, 0.0), cable);
        let outcome = planner.run(&mut plant);
        (outcome, plant.r.clone())
    };
    let (stuck, _) = run(None);
    assert!(
        matches!(stuck.result, Err(Failure::ZeroStep { .. })),
        "{:?}",
        stuck.result
    );
    let (outcome, r) = run(Some(Recovery::default()));
    assert!(outcome.is_done(), "{:?}", outcome.result);
    assert!(mse(&cable(&r), &target).unwrap() <= 1e-4);
    let events = recoveries(&outcome.trace);
    assert!(
        events.iter().any(
            |(reason, action)| matches!(reason, RecoveryReason::ZeroStep { .. })
                && matches!(action, RecoveryAction::Probe { .. })
        ),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .all(|(reason, _)| !matches!(reason, RecoveryReason::NoProgress { .. })),
        "the no-progress trigger is off by default: {events:?}"
    );
}

#[test]
fn a_local_fit_keeps_the_probe_and_the_recent_travel_only() {
    let (outcome, _) = without_periodic_refit(Some(with_patience()));
    let trace = &outcome.trace;
    let limit = Recovery::default().local_travel * 2.0 * (1.0 + 1e-9);
    let mut seen = 0;
    for event in &trace.events {
        let Event::Recovery {
            sample,
            action: RecoveryAction::LocalFit { from, to },
            ..
        } = event
        else {
            continue;
        };
        // The probe's 8 samples, and before them at most 2 u = 4 of commanded travel.
        assert!(*to <= *from && *to >= 8, "{from} -> {to}");
        let before = &trace.samples[sample - to..sample - 8];
        let travel: f64 = before
            .iter()
            .map(|s| s.commanded.iter().map(|x| x * x).sum::<f64>().sqrt())
            .sum();
        assert!(travel <= limit, "{travel}");
        // One sample more would have been more than that (unless the window ran out).
        if to < from {
            let next = &trace.samples[sample - to - 1].commanded;
            let extra = next.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(travel + extra > limit, "{travel} + {extra}");
        }
        seen += 1;
    }
    assert!(seen >= 1);
}

#[test]
fn recoveries_are_bounded_by_the_goal_budget_and_then_the_run_fails_typed() {
    // One probe only: not enough here, and the next zero step ends the run.
    let one = Recovery {
        max_per_goal: 1,
        ..with_patience()
    };
    let (outcome, _) = without_periodic_refit(Some(one));
    let probes = recoveries(&outcome.trace)
        .iter()
        .filter(|(_, a)| matches!(a, RecoveryAction::Probe { .. }))
        .count();
    assert!(probes <= 1);
    if let Err(failure) = &outcome.result {
        assert!(
            matches!(
                failure,
                Failure::ZeroStep { .. }
                    | Failure::Stalled { .. }
                    | Failure::GoalBudgetExhausted { .. }
            ),
            "{failure:?}"
        );
    }
}

#[test]
fn a_divergence_starts_a_probe_but_a_single_jump_does_not() {
    // The complex-square run refitted every 200 samples: between two refits the
    // stale model drives the cable away, and the divergence trigger fires only after
    // two decisions far above the lowest MSE.
    let mut config = common::complex_square_config(200, false);
    config.recovery = Some(Recovery::default());
    config.zero_step = PlannerConfig::DEFAULT_ZERO_STEP;
    let planner = Planner::new(config, TestLs::boxed(2, 6)).unwrap();
    let outcome = planner.run(&mut MapPlant::new(polar(10.0, 0.0), cable));
    assert!(outcome.is_done(), "{:?}", outcome.result);
    let trace = &outcome.trace;
    let factor = Recovery::default().diverge.unwrap();
    let mut seen = 0;
    for event in &trace.events {
        let Event::Recovery {
            sample,
            mse,
            reason: RecoveryReason::Diverged { best_mse },
            action: RecoveryAction::Probe { .. },
            ..
        } = event
        else {
            continue;
        };
        assert!(*mse > factor * best_mse, "{mse} vs {best_mse}");
        // The decision before it was already far above the lowest MSE.
        let previous = trace
            .events
            .iter()
            .rev()
            .find_map(|e| match e {
                Event::Decision { sample: s, mse, .. } if s < sample => Some(*mse),
                _ => None,
            })
            .unwrap();
        assert!(
            previous > factor * best_mse && *mse >= previous,
            "{previous} {mse}"
        );
        seen += 1;
    }
    assert!(seen >= 1);
    let mut config = common::complex_square_config(20, true);
    config.recovery = Some(Recovery {
        diverge: Some(1.0),
        ..Recovery::default()
    });
    let err = Planner::new(config, TestLs::boxed(2, 6)).unwrap_err();
    assert!(err.to_string().contains("recovery.diverge"), "{err}");
}

#[test]
fn recovery_settings_are_checked_naming_the_field() {
    let base = common::complex_square_config(20, true);
    let bad = [
        (
            Recovery {
                patience: Some(0),
                ..Recovery::default()
            },
            "recovery.patience",
        ),
        (
            Recovery {
                probe: 0.0,
                ..Recovery::default()
            },
            "recovery.probe",
        ),
        (
            Recovery {
                probe: f64::NAN,
                ..Recovery::default()
            },
            "recovery.probe",
        ),
        (
            Recovery {
                local_travel: -1.0,
                ..Recovery::default()
            },
            "recovery.local_travel",
        ),
        (
            Recovery {
                min_relative_improvement: 1.0,
                ..Recovery::default()
            },
            "recovery.min_relative_improvement",
        ),
        (
            Recovery {
                max_per_goal: 0,
                ..Recovery::default()
            },
            "recovery.max_per_goal",
        ),
    ];
    for (recovery, field) in bad {
        let mut config = base.clone();
        config.recovery = Some(recovery);
        let err = Planner::new(config, TestLs::boxed(2, 6)).unwrap_err();
        assert!(err.to_string().contains(field), "{err}");
    }
    for (travel, field) in [
        (
            TravelWindow {
                window: 0.0,
                refit: 1.0,
            },
            "travel.window",
        ),
        (
            TravelWindow {
                window: 1.0,
                refit: f64::INFINITY,
            },
            "travel.refit",
        ),
    ] {
        let mut config = base.clone();
        config.travel = Some(travel);
        let err = Planner::new(config, TestLs::boxed(2, 6)).unwrap_err();
        assert!(err.to_string().contains(field), "{err}");
    }
    let mut config = base;
    config.zero_step = 1.0;
    let err = Planner::new(config, TestLs::boxed(2, 6)).unwrap_err();
    assert!(err.to_string().contains("zero_step"), "{err}");
}

/// A linear plant run from a staircase to one goal far away, in samples of
/// `increment`, with the default (travel) window.
fn linear_run(increment: f64) -> dlo_planner::Outcome {
    let m = 3;
    let lin = Linear::random(m, 5, 21);
    let r0 = vec![0.0; m];
    let goal = Goal::new(lin.eval(&[1200.0, -900.0, 600.0]), 1e-6);
    let steps = StepSizes {
        step_bound: 5.0,
        sample_increment: increment,
    };
    let mut config = PlannerConfig::new(vec![goal], vec![staircase(&r0, 2.0)], steps);
    config.stall = None;
    // Inverse least squares fits the straight approach's rank-1 windows too.
    let estimator = EstimatorKind::InverseLs
        .default_config()
        .build(m, 15)
        .unwrap();
    let planner = Planner::new(config, estimator).unwrap();
    planner.run(&mut lin.plant(r0))
}

#[test]
fn the_travel_window_spans_the_same_motion_at_any_sample_increment() {
    let travel = TravelWindow::default();
    for increment in [0.05, 0.5] {
        let outcome = linear_run(increment);
        assert!(outcome.is_done(), "{increment}: {:?}", outcome.result);
        // The periodic refits come every 10 u = 50 of commanded travel, however many
        // samples that is, and each fits a window of at most 50 u = 250 of travel.
        let refits: Vec<(usize, usize)> = outcome
            .trace
            .events
            .iter()
            .filter_map(|e| match e {
                Event::Refit {
                    sample,
                    goal: Some(_),
                    window_len,
                    ..
                } => Some((*sample, *window_len)),
                _ => None,
            })
            .collect();
        assert!(refits.len() >= 6, "{increment}: {refits:?}");
        let per_refit = (travel.refit * 5.0 / increment).round() as usize;
        let window = (travel.window * 5.0 / increment).round() as usize;
        for pair in refits.windows(2) {
            assert_eq!(pair[1].0 - pair[0].0, per_refit, "{increment}: {refits:?}");
        }
        let longest = refits.iter().map(|r| r.1).max().unwrap();
        assert_eq!(longest, window, "{increment}: {refits:?}");
    }
}
