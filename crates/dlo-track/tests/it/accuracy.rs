//! Tracking accuracy on the synthetic cable (85 nodes, 0.5 m, 50 frames, ends
//! held): node error against the true centreline, edge lengths, held nodes,
//! visibility and variance under occlusion, determinism, and the measured choices
//! (surface offset, kernel width and coherence weight).

use dlo_track::{HELD_VARIANCE, TrackState, Tracker, TrackerConfig};

use crate::common::{Camera, N, cloud, ends, hidden, rms, truth};

/// What a run of 50 frames measured, per frame.
struct Frame {
    rms: f64,
    rms_hidden: f64,
    strain: f64,
    state: TrackState,
}

/// Tracks frames 1..=50 from the true chain of frame 0, the ends held if `hold`.
fn track(camera: &Camera, config: TrackerConfig, hold: bool) -> Vec<Frame> {
    let mut tracker = Tracker::new(&truth(0), config).unwrap();
    let rest = tracker.rest_lengths().to_vec();
    (1..=50)
        .map(|frame| {
            let t = truth(frame);
            let held = if hold { ends(&t).to_vec() } else { Vec::new() };
            let s = tracker
                .update(&cloud(&t, camera, frame as u64), &held)
                .unwrap();
            let strain = s
                .nodes()
                .windows(2)
                .zip(&rest)
                .map(|(w, r)| ((w[1] - w[0]).norm() - r).abs() / r)
                .fold(0.0, f64::max);
            Frame {
                rms: rms(s.nodes(), &t, 0..N),
                rms_hidden: rms(s.nodes(), &t, hidden(0)),
                strain,
                state: s.clone(),
            }
        })
        .collect()
}

fn worst(frames: &[Frame], f: impl Fn(&Frame) -> f64) -> f64 {
    frames.iter().map(f).fold(0.0, f64::max)
}

#[test]
fn a_moving_cable_is_tracked_within_a_millimetre_with_the_ends_held() {
    let frames = track(&Camera::default(), TrackerConfig::default(), true);
    assert!(
        worst(&frames, |f| f.rms) <= 1e-3,
        "worst RMS {}",
        worst(&frames, |f| f.rms)
    );
    assert!(
        worst(&frames, |f| f.strain) <= 0.01,
        "strain {}",
        worst(&frames, |f| f.strain)
    );
    for (k, f) in frames.iter().enumerate() {
        let t = truth(k + 1);
        assert_eq!(f.state.nodes()[0], t[0]);
        assert_eq!(f.state.nodes()[N - 1], t[N - 1]);
        assert_eq!(f.state.variance()[0], HELD_VARIANCE);
        assert!(
            !f.state.is_lost(),
            "frame {}: {:?}",
            k + 1,
            f.state.events()
        );
        let seen = f.state.visibility().iter().filter(|&&v| v >= 0.8).count();
        assert!(seen >= N - 4, "frame {}: {seen} nodes visible", k + 1);
        assert!(f.state.iterations() <= 8);
    }
}

#[test]
fn a_hidden_middle_fifth_follows_coherence_and_shows_in_visibility_and_variance() {
    let camera = Camera {
        occlude_middle: true,
        ..Camera::default()
    };
    let frames = track(&camera, TrackerConfig::default(), true);
    assert!(
        worst(&frames, |f| f.rms) <= 1e-3,
        "worst RMS {}",
        worst(&frames, |f| f.rms)
    );
    let hidden_rms = worst(&frames, |f| f.rms_hidden);
    assert!(
        hidden_rms <= 1e-3,
        "worst RMS of the hidden nodes {hidden_rms}"
    );
    assert!(worst(&frames, |f| f.strain) <= 0.01);
    let inner = hidden(2);
    // Seen nodes: away from the ends and 3 nodes clear of the hidden run.
    let outer = |i: usize| {
        (5..N - 5).contains(&i) && !(hidden(0).start - 3..hidden(0).end + 3).contains(&i)
    };
    for f in &frames {
        let (vis, var) = (f.state.visibility(), f.state.variance());
        assert!(
            inner.clone().all(|i| vis[i] < 0.2),
            "hidden visibility {:?}",
            &vis[inner.clone()]
        );
        assert!(
            (0..N).filter(|&i| outer(i)).all(|i| vis[i] > 0.8),
            "{vis:?}"
        );
        let mid = (inner.start + inner.end) / 2;
        assert!(
            var[mid] > 4.0 * var[10],
            "variance hidden {} vs seen {}",
            var[mid],
            var[10]
        );
        assert!(var.iter().all(|v| v.is_finite() && *v > 0.0));
    }
}

#[test]
fn the_free_ends_are_found_by_the_cloud_alone() {
    let frames = track(&Camera::default(), TrackerConfig::default(), false);
    let w = worst(&frames, |f| f.rms);
    assert!(w <= 1e-3, "worst RMS without held ends {w}");
}

#[test]
fn the_surface_offset_puts_the_nodes_on_the_centreline() {
    // Without the offset the nodes sit on the visible surface, ~2 mm above.
    let config = TrackerConfig {
        surface_offset: 0.0,
        ..TrackerConfig::default()
    };
    let without = track(&Camera::default(), config, true);
    assert!(
        worst(&without, |f| f.rms) > 1.5e-3,
        "{}",
        worst(&without, |f| f.rms)
    );
}

#[test]
fn the_same_inputs_give_the_same_bits() {
    let a = track(&Camera::default(), TrackerConfig::default(), true);
    let b = track(&Camera::default(), TrackerConfig::default(), true);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.state, y.state);
    }
}

#[test]
fn the_default_kernel_width_and_coherence_beat_their_neighbours_under_occlusion() {
    // The measurement behind the defaults (docs/tracking.md has the full grid):
    // a kernel narrower than the hidden gap cannot carry it.
    let camera = Camera {
        occlude_middle: true,
        ..Camera::default()
    };
    let run = |beta: f64, lambda: f64| {
        let config = TrackerConfig {
            beta,
            lambda,
            ..TrackerConfig::default()
        };
        worst(&track(&camera, config, true), |f| f.rms_hidden)
    };
    let default = run(0.2, 1e4);
    for (beta, lambda) in [(0.05, 1e4), (0.1, 1e4), (0.2, 1e3), (0.2, 1e5)] {
        let other = run(beta, lambda);
        assert!(
            default < other,
            "default {default} vs beta {beta} lambda {lambda}: {other}"
        );
    }
}

#[test]
fn a_perspective_camera_above_the_cable_tracks_as_well() {
    // The synthetic camera looks straight down; a perspective camera 1 m above the
    // cable's middle sees it from up to 14° off that, and the surface offset
    // follows its rays.
    let config = TrackerConfig {
        camera_position: Some([0.0, 0.0, 1.1]),
        ..TrackerConfig::default()
    };
    let frames = track(&Camera::default(), config, true);
    let w = worst(&frames, |f| f.rms);
    assert!(w <= 1e-3, "worst RMS with a perspective camera {w}");
}
