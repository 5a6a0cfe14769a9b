//! Bad input and lost cables: empty, far and non-finite clouds, clouds above the
//! soft and hard limits, bad held pairs, impossible edge lengths, bad configs, and
//! recovery by re-initialisation. Never a panic, never a NaN, and a failed update
//! leaves the tracker as it was.

use dlo_track::{LostReason, TrackError, TrackEvent, TrackState, Tracker, TrackerConfig};
use nalgebra::Point3;

use crate::common::{Camera, N, cloud, ends, rms, truth};

/// A tracker that has followed the cable to frame 5.
fn warmed(config: TrackerConfig) -> Tracker {
    let mut tracker = Tracker::new(&truth(0), config).unwrap();
    for frame in 1..=5 {
        let t = truth(frame);
        tracker
            .update(&cloud(&t, &Camera::default(), frame as u64), &ends(&t))
            .unwrap();
    }
    tracker
}

fn all_finite(s: &TrackState) -> bool {
    s.nodes()
        .iter()
        .all(|p| p.coords.iter().all(|c| c.is_finite()))
        && s.visibility().iter().all(|v| (0.0..=1.0).contains(v))
        && s.variance().iter().all(|v| v.is_finite() && *v > 0.0)
        && s.sigma2().is_finite()
}

fn lost_reason(s: &TrackState) -> Option<LostReason> {
    s.events().iter().find_map(|e| match e {
        TrackEvent::Lost { reason } => Some(*reason),
        _ => None,
    })
}

#[test]
fn an_empty_cloud_is_lost_keeps_the_chain_and_a_good_cloud_recovers() {
    let mut tracker = warmed(TrackerConfig::default());
    let before = tracker.nodes().to_vec();
    let s = tracker.update(&[], &[]).unwrap();
    assert_eq!(lost_reason(s), Some(LostReason::EmptyCloud));
    assert!(s.is_lost() && all_finite(s));
    assert_eq!(s.nodes(), &before[..]);
    assert!(s.visibility().iter().all(|&v| v == 0.0));
    let t = truth(6);
    let s = tracker
        .update(&cloud(&t, &Camera::default(), 6), &ends(&t))
        .unwrap();
    assert!(!s.is_lost() && s.events().contains(&TrackEvent::Recovered));
    assert!(rms(s.nodes(), &t, 0..N) < 1e-3);
}

#[test]
fn a_cloud_a_metre_away_is_lost_and_the_last_chain_kept() {
    let mut tracker = warmed(TrackerConfig::default());
    let before = tracker.nodes().to_vec();
    let far: Vec<[f64; 3]> = cloud(&truth(6), &Camera::default(), 6)
        .iter()
        .map(|p| [p[0] + 1.0, p[1], p[2]])
        .collect();
    let s = tracker.update(&far, &[]).unwrap();
    assert!(
        matches!(lost_reason(s), Some(LostReason::Outliers { fraction }) if fraction > 0.99),
        "{:?}",
        s.events()
    );
    assert!(s.is_lost() && all_finite(s));
    assert_eq!(s.nodes(), &before[..]);
}

#[test]
fn with_reinit_on_lost_a_moved_cable_is_found_again() {
    let config = TrackerConfig {
        reinit_on_lost: true,
        ..TrackerConfig::default()
    };
    let mut tracker = warmed(config);
    let moved: Vec<Point3<f64>> = truth(6)
        .iter()
        .map(|p| p + nalgebra::Vector3::new(0.0, 1.0, 0.0))
        .collect();
    let s = tracker
        .update(&cloud(&moved, &Camera::default(), 6), &[])
        .unwrap();
    assert!(
        matches!(lost_reason(s), Some(LostReason::Outliers { .. })),
        "{:?}",
        s.events()
    );
    assert!(
        s.events()
            .iter()
            .any(|e| matches!(e, TrackEvent::Reinitialised { .. })),
        "{:?}",
        s.events()
    );
    assert!(!s.is_lost());
    // The re-initialised chain keeps the previous orientation.
    assert!(
        rms(s.nodes(), &moved, 0..N) < 2e-3,
        "{}",
        rms(s.nodes(), &moved, 0..N)
    );
    for seed in 7..10 {
        tracker
            .update(&cloud(&moved, &Camera::default(), seed), &[])
            .unwrap();
    }
    assert!(
        rms(tracker.nodes(), &moved, 0..N) < 1e-3,
        "{}",
        rms(tracker.nodes(), &moved, 0..N)
    );
}

#[test]
fn non_finite_points_are_dropped_with_an_event_and_change_nothing_else() {
    let t = truth(6);
    let clean = cloud(&t, &Camera::default(), 6);
    let mut dirty = clean.clone();
    dirty.insert(3, [f64::NAN, 0.0, 0.0]);
    dirty.push([0.0, f64::INFINITY, 0.0]);
    let (mut a, mut b) = (
        warmed(TrackerConfig::default()),
        warmed(TrackerConfig::default()),
    );
    let sa = a.update(&clean, &ends(&t)).unwrap().clone();
    let sb = b.update(&dirty, &ends(&t)).unwrap();
    assert_eq!(
        sb.events()[0],
        TrackEvent::DroppedNonFinite {
            count: 2,
            first_index: 3
        }
    );
    assert_eq!(sa.nodes(), sb.nodes());
    assert_eq!(sa.visibility(), sb.visibility());
}

#[test]
fn a_cloud_above_the_soft_limit_is_strided_and_still_tracked() {
    let config = TrackerConfig {
        max_points: 1500,
        ..TrackerConfig::default()
    };
    let mut tracker = warmed(config);
    let t = truth(6);
    let camera = Camera {
        points: 6000,
        ..Camera::default()
    };
    let s = tracker.update(&cloud(&t, &camera, 6), &ends(&t)).unwrap();
    assert!(
        s.events().contains(&TrackEvent::Subsampled {
            from: 6300,
            to: 1260
        }),
        "{:?}",
        s.events()
    );
    assert_eq!(s.points_used(), 1260);
    assert!(rms(s.nodes(), &t, 0..N) < 1e-3);
}

#[test]
fn ten_million_points_are_refused_before_anything_is_allocated_and_nothing_changes() {
    let mut tracker = warmed(TrackerConfig::default());
    let before = tracker.state().clone();
    // Zeroed pages the tracker never touches: only the length is read.
    let huge = vec![[0.0_f64; 3]; 10_000_000];
    let err = tracker.update(&huge, &[]).unwrap_err();
    assert_eq!(
        err,
        TrackError::CloudTooLarge {
            len: 10_000_000,
            limit: 1_000_000
        }
    );
    assert_eq!(tracker.state(), &before);
}

#[test]
fn bad_held_pairs_are_refused_naming_the_entry_and_nothing_changes() {
    let mut tracker = warmed(TrackerConfig::default());
    let before = tracker.state().clone();
    let t = truth(6);
    let c = cloud(&t, &Camera::default(), 6);
    let p = Point3::new(0.0, 0.0, 0.0);
    type Held = Vec<(usize, Point3<f64>)>;
    let cases: [(Held, TrackError); 3] = [
        (
            vec![(0, p), (N, p)],
            TrackError::HeldOutOfRange {
                index: 1,
                node: N,
                n_nodes: N,
            },
        ),
        (
            vec![(3, Point3::new(0.0, f64::NAN, 0.0))],
            TrackError::NonFinite {
                field: "held",
                index: 0,
                value: f64::NAN,
            },
        ),
        (
            vec![(4, p), (4, p)],
            TrackError::HeldTwice { index: 1, node: 4 },
        ),
    ];
    for (held, want) in cases {
        let err = tracker.update(&c, &held).unwrap_err();
        // NaN != NaN: compare the messages, which name the index and the value.
        assert_eq!(err.to_string(), want.to_string());
        assert_eq!(tracker.state(), &before);
    }
}

#[test]
fn held_ends_farther_apart_than_the_cable_is_long_are_lost_by_edge_strain() {
    let mut tracker = warmed(TrackerConfig::default());
    let t = truth(6);
    let held = [
        (0, Point3::new(-0.5, 0.0, 0.1)),
        (N - 1, Point3::new(0.5, 0.0, 0.1)),
    ];
    let s = tracker
        .update(&cloud(&t, &Camera::default(), 6), &held)
        .unwrap();
    assert!(
        matches!(lost_reason(s), Some(LostReason::EdgeStrain { max_strain }) if max_strain > 0.2),
        "{:?}",
        s.events()
    );
    assert!(all_finite(s));
    assert_eq!((s.nodes()[0], s.nodes()[N - 1]), (held[0].1, held[1].1));
}

#[test]
fn every_config_rule_names_its_field_and_a_partial_config_takes_the_defaults() {
    let bad = [
        (
            "outlier_weight",
            TrackerConfig {
                outlier_weight: 1.0,
                ..TrackerConfig::default()
            },
        ),
        (
            "beta",
            TrackerConfig {
                beta: 0.0,
                ..TrackerConfig::default()
            },
        ),
        (
            "lambda",
            TrackerConfig {
                lambda: f64::NAN,
                ..TrackerConfig::default()
            },
        ),
        (
            "max_iterations",
            TrackerConfig {
                max_iterations: 0,
                ..TrackerConfig::default()
            },
        ),
        (
            "sigma2_min",
            TrackerConfig {
                sigma2_min: 1.0,
                ..TrackerConfig::default()
            },
        ),
        (
            "truncation",
            TrackerConfig {
                truncation: 0.5,
                ..TrackerConfig::default()
            },
        ),
        (
            "view_direction",
            TrackerConfig {
                view_direction: [0.0; 3],
                ..TrackerConfig::default()
            },
        ),
        (
            "max_input_points",
            TrackerConfig {
                max_input_points: 10,
                ..TrackerConfig::default()
            },
        ),
        (
            "max_points",
            TrackerConfig {
                max_points: 2_000_000,
                ..TrackerConfig::default()
            },
        ),
        (
            "lost_max_strain",
            TrackerConfig {
                lost_max_strain: -1.0,
                ..TrackerConfig::default()
            },
        ),
    ];
    for (field, config) in bad {
        let err = config.validate().unwrap_err();
        assert_eq!(err.field, field);
        assert!(err.to_string().contains(field), "{err}");
        assert!(
            matches!(Tracker::new(&truth(0), config), Err(TrackError::Config(e)) if e.field == field)
        );
    }
    let parsed: TrackerConfig = serde_json::from_str(r#"{ "beta": 0.15 }"#).unwrap();
    assert_eq!(
        parsed,
        TrackerConfig {
            beta: 0.15,
            ..TrackerConfig::default()
        }
    );
    assert!(serde_json::from_str::<TrackerConfig>(r#"{ "betta": 0.15 }"#).is_err());
    let text = serde_json::to_string(&TrackerConfig::default()).unwrap();
    assert_eq!(
        serde_json::from_str::<TrackerConfig>(&text).unwrap(),
        TrackerConfig::default()
    );
}

#[test]
fn bad_initial_chains_are_refused() {
    let c = TrackerConfig::default;
    let p = Point3::new(0.0, 0.0, 0.0);
    assert!(matches!(
        Tracker::new(&[p], c()),
        Err(TrackError::Length {
            field: "initial",
            got: 1,
            ..
        })
    ));
    let nan = [p, Point3::new(f64::NAN, 0.0, 0.0)];
    assert!(matches!(
        Tracker::new(&nan, c()),
        Err(TrackError::NonFinite {
            field: "initial",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        Tracker::new(&[p, p], c()),
        Err(TrackError::Invalid {
            field: "initial",
            ..
        })
    ));
}

#[test]
fn an_update_cut_short_by_max_iterations_says_so() {
    let config = TrackerConfig {
        max_iterations: 1,
        ..TrackerConfig::default()
    };
    let mut tracker = Tracker::new(&truth(0), config).unwrap();
    let t = truth(1);
    let s = tracker
        .update(&cloud(&t, &Camera::default(), 1), &ends(&t))
        .unwrap();
    assert_eq!(s.iterations(), 1);
    assert!(
        s.events()
            .iter()
            .any(|e| matches!(e, TrackEvent::NotConverged { last_step } if *last_step > 5e-5)),
        "{:?}",
        s.events()
    );
}

#[test]
fn a_jump_of_twenty_millimetres_is_followed_and_one_beyond_the_cut_off_is_lost() {
    // Frames 0 to 6 move the nodes by 20 mm RMS, 0 to 8 by 27 mm, far beyond the
    // 7.5 mm first cut-off (3 · 2.5 mm): without held nodes the cloud is then
    // outliers only.
    let start = truth(0);
    for (frame, followed) in [(6, true), (8, false)] {
        let mut tracker = Tracker::new(&start, TrackerConfig::default()).unwrap();
        let t = truth(frame);
        let s = tracker
            .update(&cloud(&t, &Camera::default(), 1), &[])
            .unwrap();
        assert_eq!(!s.is_lost(), followed, "frame {frame}: {:?}", s.events());
        if followed {
            assert!(rms(s.nodes(), &t, 0..N) < 1e-3);
        } else {
            assert_eq!(s.nodes(), &start[..]);
        }
    }
}
