//! `Tracker::from_cloud`: the first chain found in a cloud, in order along the
//! cable (either direction), at the expected length, then tracked.

use dlo_track::{TrackError, Tracker, TrackerConfig};
use nalgebra::Point3;

use crate::common::{Camera, LENGTH, N, cloud, rms, truth};

/// The RMS against the truth in the direction the chain happens to have.
fn rms_either_way(nodes: &[Point3<f64>], t: &[Point3<f64>]) -> f64 {
    let reversed: Vec<Point3<f64>> = t.iter().rev().copied().collect();
    rms(nodes, t, 0..N).min(rms(nodes, &reversed, 0..N))
}

#[test]
fn a_first_cloud_gives_the_chain_in_order_and_tracking_goes_on() {
    let t = truth(0);
    let tracker = Tracker::from_cloud(
        &cloud(&t, &Camera::default(), 1),
        N,
        Some(LENGTH),
        TrackerConfig::default(),
    );
    let mut tracker = tracker.unwrap();
    let nodes = tracker.nodes().to_vec();
    // In order: the nearest true node of each node moves monotonically.
    let nearest: Vec<usize> = nodes
        .iter()
        .map(|p| {
            (0..N)
                .min_by(|&a, &b| (t[a] - p).norm().total_cmp(&(t[b] - p).norm()))
                .unwrap()
        })
        .collect();
    let up = nearest.windows(2).all(|w| w[1] >= w[0]);
    let down = nearest.windows(2).all(|w| w[1] <= w[0]);
    assert!(up || down, "{nearest:?}");
    let first = rms_either_way(&nodes, &t);
    assert!(first < 3e-3, "RMS after from_cloud {first}");
    for frame in 1..=5 {
        let t = truth(frame);
        tracker
            .update(&cloud(&t, &Camera::default(), 10 + frame as u64), &[])
            .unwrap();
    }
    let after = rms_either_way(tracker.nodes(), &truth(5));
    assert!(after < 1e-3, "RMS after 5 updates {after}");
    let total: f64 = tracker.rest_lengths().iter().sum();
    assert!((total - LENGTH).abs() < 1e-9);
}

#[test]
fn without_an_expected_length_the_skeleton_is_measured() {
    let t = truth(0);
    let tracker = Tracker::from_cloud(
        &cloud(&t, &Camera::default(), 2),
        N,
        None,
        TrackerConfig::default(),
    )
    .unwrap();
    let total: f64 = tracker.rest_lengths().iter().sum();
    assert!(
        (total - LENGTH).abs() < 0.05 * LENGTH,
        "skeleton length {total}"
    );
}

#[test]
fn a_cloud_without_a_cable_is_refused() {
    let c = TrackerConfig::default;
    assert!(matches!(
        Tracker::from_cloud(&[], N, None, c()),
        Err(TrackError::NoSkeleton { .. })
    ));
    let lonely = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]];
    assert!(matches!(
        Tracker::from_cloud(&lonely, N, None, c()),
        Err(TrackError::NoSkeleton { .. })
    ));
    assert!(matches!(
        Tracker::from_cloud(&lonely, 1, None, c()),
        Err(TrackError::Length {
            field: "n_nodes",
            ..
        })
    ));
    assert!(matches!(
        Tracker::from_cloud(&lonely, N, Some(-1.0), c()),
        Err(TrackError::Invalid {
            field: "expected_length",
            ..
        })
    ));
}
