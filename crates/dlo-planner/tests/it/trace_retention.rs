//! What the trace keeps ([`TraceRetention`]): every record, the most recent ones, or
//! none, without changing a command.

use crate::common;

use common::TestLs;
use dlo_planner::{ConfigError, Goal, Outcome, Planner, PlannerConfig, TraceRetention};

/// A two-goal run on a linear plant with `retention`, and the plant's final gripper
/// configuration.
fn run(retention: TraceRetention) -> (Outcome, Vec<f64>) {
    let (lin, r0, mut config) = common::two_goal_linear_run();
    config.trace = retention;
    let planner = Planner::new(config, TestLs::boxed(4, 15)).unwrap();
    let mut plant = lin.plant(r0);
    let outcome = planner.run(&mut plant);
    (outcome, plant.r.clone())
}

#[test]
fn bounded_retention_keeps_the_newest_records_and_changes_no_command() {
    let (full, r_full) = run(TraceRetention::Full);
    assert!(full.is_done(), "{:?}", full.result);
    let total = full.trace.samples.len();
    let events = full.trace.events.len();
    assert!(
        total > 40 && events > 10,
        "{total} samples, {events} events"
    );
    assert_eq!(
        (full.trace.dropped_samples, full.trace.dropped_events),
        (0, 0)
    );

    let (recent, r_recent) = run(TraceRetention::Recent {
        samples: 20,
        events: 4,
    });
    assert_eq!(recent.result, full.result);
    assert_eq!(r_recent, r_full, "the retention changed a command");
    let kept = &recent.trace;
    assert!(
        (20..40).contains(&kept.samples.len()),
        "{}",
        kept.samples.len()
    );
    assert!((4..8).contains(&kept.events.len()), "{}", kept.events.len());
    assert_eq!(kept.dropped_samples + kept.samples.len(), total);
    assert_eq!(kept.dropped_events + kept.events.len(), events);
    // The records kept are the newest, unchanged; the first is sample `dropped`.
    assert_eq!(kept.samples[..], full.trace.samples[kept.dropped_samples..]);
    assert_eq!(kept.events[..], full.trace.events[kept.dropped_events..]);
    assert_eq!(kept.samples[0].index, kept.dropped_samples);
    assert!(kept.is_done());

    let (off, r_off) = run(TraceRetention::Off);
    assert_eq!(off.result, full.result);
    assert_eq!(r_off, r_full);
    assert!(off.trace.samples.is_empty() && off.trace.events.is_empty());
    assert_eq!(
        (off.trace.dropped_samples, off.trace.dropped_events),
        (total, events)
    );
}

#[test]
fn a_retention_of_nothing_recent_is_refused_naming_the_field() {
    for (retention, field) in [
        (
            TraceRetention::Recent {
                samples: 0,
                events: 5,
            },
            "trace.samples",
        ),
        (
            TraceRetention::Recent {
                samples: 5,
                events: 0,
            },
            "trace.events",
        ),
    ] {
        let mut config = PlannerConfig::new(
            vec![Goal::new(vec![0.0; 3], 1.0)],
            vec![vec![vec![1.0]]],
            common::THESIS_STEPS,
        );
        config.trace = retention;
        match Planner::new(config, TestLs::boxed(1, 3)) {
            Err(ConfigError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{retention:?}: {other:?}"),
        }
    }
}
