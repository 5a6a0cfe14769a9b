//! The camera's loop inside the simulator: each frame, the depth camera's cloud of
//! the cable goes to the point-cloud tracker (dlo-track), and the tracked chain, not
//! the simulator's truth, is what the planner observes. It also keeps the tracking
//! statistics of `summary.json` (the tracked chain against the true one).

use nalgebra::Point3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use dlo_track::{TrackEvent, Tracker, TrackerConfig};

use super::camera::{CameraScene, Cloud, DepthCamera};
use crate::error::ScenarioError;
use crate::spec::CameraSpec;

/// Most points of a frame's cloud kept for the outputs (`cloud.csv`, the
/// recording), evenly strided: the tracker sees them all.
pub const CLOUD_KEPT: usize = 500;

/// The tracker's kernel width per metre of cable: its default (0.2 m) was chosen
/// on a 0.5 m cable (`docs/tracking.md`'s grid), and a kernel as wide as the whole
/// cable holds its bends stiff (Task B's 0.1 m cable tracked at 1.24 mm RMS with
/// 0.2 m, 0.66 mm with 0.4 of its length).
const BETA_PER_LENGTH: f64 = 0.4;

/// A tracking point a gripper holds, as the robot knows it from the gripper's pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Held {
    /// The tracking point's index.
    pub index: usize,
    /// Its position, scene units.
    pub position: [f64; 3],
    /// The unit direction along the cable from it into the cable (the gripper's
    /// axis, signed).
    pub inward: [f64; 3],
}

/// How well the tracker followed the cable over a run (`summary.json`'s
/// `tracking`): per frame, the RMS over the tracking points of the tracked minus the
/// true position.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingSummary {
    /// Camera frames the tracker was given.
    pub frames: usize,
    /// The mean over frames of the RMS error, scene units.
    pub rms_error_mean: f64,
    /// The largest RMS error of a frame, scene units.
    pub rms_error_max: f64,
    /// Frames after which the tracker reported the cable lost.
    pub lost_events: usize,
    /// Frames whose update the tracker refused (its error logged); the last chain
    /// was kept.
    pub failed_updates: usize,
    /// Mean points per cloud.
    pub mean_points: f64,
    /// Mean share of the cable's pixels hidden by an occluder.
    pub mean_occluded: f64,
}

/// The camera, the tracker and what they saw.
#[derive(Debug, Clone)]
pub(crate) struct Vision {
    camera: DepthCamera,
    tracker: Tracker,
    rng: ChaCha8Rng,
    every: usize,
    /// Scene units per metre (the tracker works in metres).
    scale: f64,
    observations: usize,
    /// The tracked tracking points, scene units.
    last: Vec<[f64; 3]>,
    /// The last frame's cloud, strided to at most [`CLOUD_KEPT`] points.
    last_cloud: Vec<[f64; 3]>,
    summary: TrackingSummary,
    /// Sum of the frames' RMS errors, their cloud sizes and occluded shares.
    sums: [f64; 3],
}

impl Vision {
    /// A camera of `spec` and a tracker starting from the true tracking points
    /// `initial` (the start shape, as a user would give the taught start), with the
    /// cable's `radius`; seeded by `seed`.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming `camera` if the tracker refuses the chain.
    pub(crate) fn new(
        spec: &CameraSpec,
        initial: &[[f64; 3]],
        radius: f64,
        seed: u64,
    ) -> Result<Self, ScenarioError> {
        let scale = spec.units_per_metre;
        let config = TrackerConfig {
            camera_position: Some(spec.eye.map(|v| v / scale)),
            surface_offset: std::f64::consts::FRAC_PI_4 * radius / scale,
            reinit_on_lost: true,
            tolerance: 5e-6,
            max_iterations: 30,
            beta: BETA_PER_LENGTH * chain_length(initial) / scale,
            ..TrackerConfig::default()
        };
        let chain: Vec<Point3<f64>> = initial.iter().map(|p| to_metres(p, scale)).collect();
        let tracker = Tracker::new(&chain, config).map_err(|e| ScenarioError::Invalid {
            field: "camera".into(),
            value: format!("{} tracking points", initial.len()),
            rule: format!("the tracker refused the start shape: {e}"),
        })?;
        Ok(Self {
            camera: DepthCamera::new(spec),
            tracker,
            // The camera's own stream, apart from the tracker model's.
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x00ca_3e2a),
            every: spec.every.max(1),
            scale,
            observations: 0,
            last: initial.to_vec(),
            last_cloud: Vec::new(),
            summary: TrackingSummary::default(),
            sums: [0.0; 3],
        })
    }

    /// Whether the next observation takes a new frame (one every `every`).
    pub(crate) fn frame_due(&self) -> bool {
        self.observations.is_multiple_of(self.every)
    }

    /// An observation between frames: the last tracked chain again.
    pub(crate) fn repeat(&mut self) -> Vec<[f64; 3]> {
        self.observations += 1;
        self.last.clone()
    }

    /// The tracked tracking points of this observation: a new frame every `every`
    /// observations (the previous chain in between). `truth` is the simulator's
    /// tracking points, for the statistics only; `held` the tracking points the
    /// grippers hold (index, position), which a robot knows from its own poses.
    pub(crate) fn observe(
        &mut self,
        scene: &CameraScene<'_>,
        truth: &[[f64; 3]],
        held: &[Held],
    ) -> Vec<[f64; 3]> {
        if self.frame_due() {
            let cloud = self.camera.capture(scene, &mut self.rng);
            self.track(&cloud, held);
            self.count(&cloud, truth);
        }
        self.repeat()
    }

    /// One tracker update on `cloud`.
    fn track(&mut self, cloud: &Cloud, held: &[Held]) {
        let scale = self.scale;
        let points: Vec<[f64; 3]> = cloud.points.iter().map(|p| p.map(|v| v / scale)).collect();
        let held = self.held_nodes(held);
        match self.tracker.update(&points, &held) {
            Ok(state) => {
                if state
                    .events()
                    .iter()
                    .any(|e| matches!(e, TrackEvent::Lost { .. }))
                {
                    self.summary.lost_events += 1;
                }
                self.last = state
                    .nodes()
                    .iter()
                    .map(|p| [p.x * scale, p.y * scale, p.z * scale])
                    .collect();
            }
            Err(e) => {
                tracing::warn!(error = %e, "the tracker refused a frame; the last chain is kept");
                self.summary.failed_updates += 1;
            }
        }
        let stride = cloud.points.len().div_ceil(CLOUD_KEPT).max(1);
        self.last_cloud = cloud.points.iter().step_by(stride).copied().collect();
    }

    /// The tracker's held nodes, metres: each clamped tracking point, and the one
    /// next to it one rest length along the gripper's axis (the clamp fixes the
    /// cable's direction; the gripper hides both from the camera).
    fn held_nodes(&self, held: &[Held]) -> Vec<(usize, Point3<f64>)> {
        let scale = self.scale;
        let rest = self.tracker.rest_lengths();
        let mut nodes: Vec<(usize, Point3<f64>)> = held
            .iter()
            .map(|h| (h.index, to_metres(&h.position, scale)))
            .collect();
        for h in held {
            let next = if h.index == 0 {
                rest.first().map(|&l| (1, l))
            } else {
                h.index
                    .checked_sub(1)
                    .and_then(|j| rest.get(j).map(|&l| (j, l)))
            };
            let Some((j, length)) = next.filter(|(j, _)| !nodes.iter().any(|(k, _)| k == j)) else {
                continue;
            };
            let p = to_metres(&h.position, scale);
            let d = nalgebra::Vector3::from(h.inward);
            nodes.push((j, p + d * length));
        }
        nodes
    }

    /// The frame's statistics.
    fn count(&mut self, cloud: &Cloud, truth: &[[f64; 3]]) {
        let rms = rms_error(&self.last, truth);
        tracing::trace!(
            frame = self.summary.frames,
            rms,
            points = cloud.points.len(),
            "tracked"
        );
        let s = &mut self.summary;
        s.frames += 1;
        s.rms_error_max = s.rms_error_max.max(rms);
        self.sums[0] += rms;
        self.sums[1] += cloud.points.len() as f64;
        self.sums[2] += cloud.occluded_pixels as f64 / cloud.cable_pixels.max(1) as f64;
    }

    /// The statistics so far.
    pub(crate) fn summary(&self) -> TrackingSummary {
        let frames = self.summary.frames.max(1) as f64;
        TrackingSummary {
            rms_error_mean: self.sums[0] / frames,
            mean_points: self.sums[1] / frames,
            mean_occluded: self.sums[2] / frames,
            ..self.summary.clone()
        }
    }

    /// The last frame's cloud (strided) and the tracked tracking points.
    pub(crate) fn last_frame(&self) -> (&[[f64; 3]], &[[f64; 3]]) {
        (&self.last_cloud, &self.last)
    }
}

/// The length of the polyline `points`.
fn chain_length(points: &[[f64; 3]]) -> f64 {
    points.windows(2).map(|w| distance(&w[0], &w[1])).sum()
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

fn to_metres(p: &[f64; 3], scale: f64) -> Point3<f64> {
    Point3::new(p[0] / scale, p[1] / scale, p[2] / scale)
}

/// The RMS over points of the distance between `a` and `b` (0 for none).
fn rms_error(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let squared: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| (0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>())
        .sum();
    (squared / a.len().max(1) as f64).sqrt()
}
