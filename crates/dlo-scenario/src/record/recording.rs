//! The run as a recording for the rerun viewer (the `rerun` feature): on a `sample`
//! timeline, the cable as a 3D line strip (`world/cable`), its tracking points
//! (`world/cable/tracking`), with a camera the tracked chain and the cloud
//! (`world/cable/tracked`, `world/camera/cloud`), the current goal (`world/goal`), the grippers as
//! transforms with a box each (`world/grippers/<name>`), the obstacles and the table
//! as primitives or meshes (`world/obstacles/<name>`, `world/table`), the MSE, the true
//! MSE and the threshold as scalars (`mse/*`), and the events (fits, goal changes,
//! failures) as text logs (`events`). Logged from the record after the run.

use std::path::Path;

use dlo_planner::Event;
use nalgebra::UnitQuaternion;

use super::{Moment, RunRecord};
use crate::error::ScenarioError;
use crate::sim::isometry;
use crate::spec::ShapeSpec;
use crate::view::ObstacleView;

/// The timeline every time-varying entity is logged on: samples executed.
pub const RERUN_TIMELINE: &str = "sample";

/// The application id of the recordings.
pub const RERUN_APPLICATION_ID: &str = "dlo";

const CABLE: [u8; 3] = [214, 39, 40];
const GOAL: [u8; 3] = [31, 119, 180];
const OBSTACLE: [u8; 3] = [150, 150, 150];
const TABLE: [u8; 3] = [222, 205, 170];

fn rec_err(path: &str) -> impl Fn(&dyn std::fmt::Display) -> ScenarioError + '_ {
    move |e| ScenarioError::Output {
        path: path.to_string(),
        detail: format!("rerun: {e}"),
    }
}

fn f32s(p: &[f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

fn quaternion(q: &UnitQuaternion<f64>) -> rerun::Quaternion {
    let c = q.coords;
    rerun::Quaternion::from_xyzw([c.x as f32, c.y as f32, c.z as f32, c.w as f32])
}

impl RunRecord {
    /// Writes the recording to `path` (an `.rrd` file; open it with `rerun FILE`).
    ///
    /// # Errors
    /// [`ScenarioError::Output`] naming the file if the recording cannot be written.
    pub fn write_rerun(&self, path: &Path) -> Result<(), ScenarioError> {
        let name = path.display().to_string();
        let err = rec_err(&name);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| err(&e))?;
        }
        let rec = rerun::RecordingStreamBuilder::new(RERUN_APPLICATION_ID)
            .save(path)
            .map_err(|e| err(&e))?;
        self.log_rerun(&rec).map_err(|e| err(&e))?;
        rec.flush_blocking().map_err(|e| err(&e))
    }

    /// Logs the run into `rec` (any sink: a file, a viewer, memory).
    ///
    /// # Errors
    /// rerun's error if an archetype cannot be logged.
    pub fn log_rerun(&self, rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        for o in &self.scene.obstacles {
            log_obstacle(rec, o)?;
        }
        if let Some(height) = self.scene.table_height {
            self.log_table(rec, height)?;
        }
        self.log_snapshots(rec)?;
        self.log_scalars(rec)?;
        self.log_events(rec)
    }

    fn log_table(
        &self,
        rec: &rerun::RecordingStream,
        height: f64,
    ) -> rerun::RecordingStreamResult<()> {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let points = self
            .snapshots
            .iter()
            .flat_map(|s| s.nodes.iter())
            .chain(self.goals.iter().flatten());
        for p in points {
            b = [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ];
        }
        if !b[0].is_finite() {
            return Ok(());
        }
        let margin = 0.1 * (b[2] - b[0]).max(b[3] - b[1]).max(1.0);
        let thickness = 0.02 * (b[2] - b[0]).max(b[3] - b[1]).max(1.0);
        let centre = [
            (b[0] + b[2]) / 2.0,
            (b[1] + b[3]) / 2.0,
            height - thickness / 2.0,
        ];
        let half = [
            (b[2] - b[0]) / 2.0 + margin,
            (b[3] - b[1]) / 2.0 + margin,
            thickness / 2.0,
        ];
        rec.log_static(
            "world/table",
            &rerun::Boxes3D::from_centers_and_half_sizes([f32s(&centre)], [f32s(&half)])
                .with_colors([rerun::Color::from_rgb(TABLE[0], TABLE[1], TABLE[2])])
                .with_fill_mode(rerun::FillMode::Solid),
        )
    }

    /// With a camera: the tracker's chain (`world/cable/tracked`) and the camera's
    /// strided cloud (`world/camera/cloud`) of the snapshot.
    fn log_camera(
        &self,
        rec: &rerun::RecordingStream,
        s: &crate::Snapshot,
        radius: f32,
    ) -> rerun::RecordingStreamResult<()> {
        if let Some(tracked) = &s.tracked {
            let points: Vec<[f32; 3]> = tracked.iter().map(f32s).collect();
            rec.log(
                "world/cable/tracked",
                &rerun::LineStrips3D::new([points])
                    .with_radii([0.3 * radius])
                    .with_colors([rerun::Color::from_rgb(230, 160, 30)]),
            )?;
        }
        if let Some(cloud) = &s.cloud {
            let points: Vec<[f32; 3]> = cloud.iter().map(f32s).collect();
            rec.log(
                "world/camera/cloud",
                &rerun::Points3D::new(points).with_radii([0.15 * radius]),
            )?;
        }
        Ok(())
    }

    fn log_snapshots(&self, rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
        let cable = rerun::Color::from_rgb(CABLE[0], CABLE[1], CABLE[2]);
        let goal_color = rerun::Color::from_rgb(GOAL[0], GOAL[1], GOAL[2]);
        let radius = self.scene.cable_radius as f32;
        let mut goal_shown = None;
        for s in &self.snapshots {
            rec.set_time_sequence(RERUN_TIMELINE, s.sample as i64);
            let nodes: Vec<[f32; 3]> = s.nodes.iter().map(f32s).collect();
            rec.log(
                "world/cable",
                &rerun::LineStrips3D::new([nodes])
                    .with_radii([radius])
                    .with_colors([cable]),
            )?;
            let tracking: Vec<[f32; 3]> = s.tracking.iter().map(f32s).collect();
            rec.log(
                "world/cable/tracking",
                &rerun::Points3D::new(tracking).with_radii([0.3 * radius]),
            )?;
            self.log_camera(rec, s, radius)?;
            let goal = s.mse_goal();
            if goal_shown != Some(goal)
                && let Some(g) = self.goals.get(goal)
            {
                goal_shown = Some(goal);
                let points: Vec<[f32; 3]> = g.iter().map(f32s).collect();
                rec.log(
                    "world/goal",
                    &rerun::LineStrips3D::new([points.clone()])
                        .with_radii([0.4 * radius])
                        .with_colors([goal_color])
                        .with_labels([format!("Cfg {}", goal + 1)]),
                )?;
            }
            for (name, pose) in self.scene.grippers.iter().zip(&s.grippers) {
                let iso = isometry(pose);
                let t = iso.translation.vector;
                rec.log(
                    format!("world/grippers/{name}"),
                    &rerun::Transform3D::from_translation_rotation(
                        [t.x as f32, t.y as f32, t.z as f32],
                        quaternion(&iso.rotation),
                    ),
                )?;
            }
            if s.moment == Moment::Start {
                for name in &self.scene.grippers {
                    rec.log_static(
                        format!("world/grippers/{name}/box"),
                        &rerun::Boxes3D::from_half_sizes([[
                            2.5 * radius,
                            1.5 * radius,
                            1.5 * radius,
                        ]])
                        .with_colors([rerun::Color::from_rgb(40, 40, 40)])
                        .with_labels([name.clone()]),
                    )?;
                }
            }
        }
        Ok(())
    }

    fn log_scalars(&self, rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
        let thresholds = self.thresholds();
        for (k, s) in self.trace.samples.iter().enumerate() {
            // A sample's values hold after it: at `index + 1` samples executed.
            rec.set_time_sequence(RERUN_TIMELINE, s.index as i64 + 1);
            rec.log("mse/planner", &rerun::Scalars::new([s.mse]))?;
            if let Some(sim) = self.sim.get(k) {
                rec.log("mse/true", &rerun::Scalars::new([sim.true_mse]))?;
            }
            if let Some(eps) = thresholds.get(s.goal) {
                rec.log("mse/threshold", &rerun::Scalars::new([*eps]))?;
            }
        }
        Ok(())
    }

    fn log_events(&self, rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
        for e in &self.trace.events {
            let (sample, level, text) = match e {
                Event::WaypointReached {
                    sample,
                    path,
                    waypoint,
                    ..
                } => (
                    *sample,
                    rerun::TextLogLevel::DEBUG,
                    format!(
                        "initial path {} waypoint {} reached",
                        path + 1,
                        waypoint + 1
                    ),
                ),
                Event::InitialMotionDone { sample, mse } => (
                    *sample,
                    rerun::TextLogLevel::INFO,
                    format!("initial motions done, MSE {mse:.3}"),
                ),
                Event::Refit {
                    sample,
                    goal,
                    mse,
                    window_len,
                    ..
                } => (
                    *sample,
                    rerun::TextLogLevel::INFO,
                    format!(
                        "fit on {window_len} samples{}, MSE {mse:.3}",
                        goal.map_or(" (initial)".to_string(), |g| format!(" (Cfg {})", g + 1))
                    ),
                ),
                Event::RefitFailed { sample, error, .. } => (
                    *sample,
                    rerun::TextLogLevel::WARN,
                    format!("fit failed: {error}"),
                ),
                Event::GoalStarted { sample, goal, mse } => (
                    *sample,
                    rerun::TextLogLevel::INFO,
                    format!("Cfg {} started, MSE {mse:.3}", goal + 1),
                ),
                Event::GoalReached {
                    sample, goal, mse, ..
                } => (
                    *sample,
                    rerun::TextLogLevel::INFO,
                    format!("Cfg {} reached, MSE {mse:.3}", goal + 1),
                ),
                Event::Done { sample } => (
                    *sample,
                    rerun::TextLogLevel::INFO,
                    "every goal reached".to_string(),
                ),
                Event::Failed { sample, failure } => (
                    *sample,
                    rerun::TextLogLevel::ERROR,
                    format!("failed: {failure}"),
                ),
                _ => continue,
            };
            rec.set_time_sequence(RERUN_TIMELINE, sample as i64);
            rec.log("events", &rerun::TextLog::new(text).with_level(level))?;
        }
        Ok(())
    }
}

/// An obstacle as its primitive (cylinder, capsule, box, ball) or, for a convex mesh,
/// its hull's triangles; static (it never moves).
fn log_obstacle(
    rec: &rerun::RecordingStream,
    o: &ObstacleView,
) -> rerun::RecordingStreamResult<()> {
    let path = format!("world/obstacles/{}", o.name);
    let color = [rerun::Color::from_rgb(
        OBSTACLE[0],
        OBSTACLE[1],
        OBSTACLE[2],
    )];
    let iso = isometry(&o.pose);
    let centre = f32s(&[o.pose[0], o.pose[1], o.pose[2]]);
    let q = [quaternion(&iso.rotation)];
    let label = [o.name.clone()];
    match &o.shape {
        ShapeSpec::Cylinder { radius, height } => rec.log_static(
            path,
            &rerun::Cylinders3D::from_lengths_and_radii([*height as f32], [*radius as f32])
                .with_centers([centre])
                .with_quaternions(q)
                .with_colors(color)
                .with_fill_mode(rerun::FillMode::Solid)
                .with_labels(label),
        ),
        ShapeSpec::Capsule { radius, height } => {
            // rerun's capsule runs from its origin along +z.
            let start = iso * nalgebra::Point3::new(0.0, 0.0, -height / 2.0);
            rec.log_static(
                path,
                &rerun::Capsules3D::from_lengths_and_radii([*height as f32], [*radius as f32])
                    .with_translations([[start.x as f32, start.y as f32, start.z as f32]])
                    .with_quaternions(q)
                    .with_colors(color)
                    .with_labels(label),
            )
        }
        ShapeSpec::Cuboid { half_extents } => rec.log_static(
            path,
            &rerun::Boxes3D::from_centers_and_half_sizes([centre], [f32s(half_extents)])
                .with_quaternions(q)
                .with_colors(color)
                .with_fill_mode(rerun::FillMode::Solid)
                .with_labels(label),
        ),
        ShapeSpec::Ball { radius } => rec.log_static(
            path,
            &rerun::Ellipsoids3D::from_centers_and_radii([centre], [*radius as f32])
                .with_colors(color)
                .with_fill_mode(rerun::FillMode::Solid)
                .with_labels(label),
        ),
        ShapeSpec::ConvexMesh { .. } => {
            let points: Vec<[f32; 3]> = o.world_points().iter().map(f32s).collect();
            let triangles = o.hull_triangles();
            rec.log_static(
                path,
                &rerun::Mesh3D::new(points)
                    .with_triangle_indices(triangles)
                    .with_albedo_factor(rerun::Rgba32::from_rgb(
                        OBSTACLE[0],
                        OBSTACLE[1],
                        OBSTACLE[2],
                    )),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The entity paths a recording logged to, read back from a memory sink.
    fn entity_paths(record: &RunRecord) -> std::collections::BTreeSet<String> {
        let (rec, storage) = rerun::RecordingStreamBuilder::new(RERUN_APPLICATION_ID)
            .memory()
            .expect("a memory sink");
        record.log_rerun(&rec).expect("logged");
        rec.flush_blocking().expect("flushed");
        storage
            .take()
            .iter()
            .filter_map(|msg| match msg {
                rerun::log::LogMsg::ArrowMsg(_, arrow) => Some(
                    rerun::log::Chunk::from_arrow_msg(arrow)
                        .expect("a chunk")
                        .entity_path()
                        .to_string(),
                ),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_recording_holds_the_cable_goal_grippers_obstacles_and_scalars() {
        // Task C's first goal: two pegs, the table, two grippers.
        let mut loaded = crate::load("task-c").expect("built in");
        if let crate::spec::GoalsSpec::Taught {
            waypoints,
            thresholds,
            ..
        } = &mut loaded.scenario.goals
        {
            waypoints.truncate(1);
            thresholds.truncate(1);
        }
        let record = crate::run(&loaded, &crate::RunOptions::default(), &mut |_| {}).expect("runs");
        let paths = entity_paths(&record);
        for p in [
            "/world/cable",
            "/world/cable/tracking",
            "/world/goal",
            "/world/table",
            "/mse/planner",
            "/mse/true",
            "/mse/threshold",
            "/events",
        ] {
            assert!(paths.contains(p), "{p} missing from {paths:?}");
        }
        for g in &record.scene.grippers {
            assert!(paths.contains(&format!("/world/grippers/{g}")), "{paths:?}");
        }
        assert_eq!(record.scene.obstacles.len(), 2);
        for o in &record.scene.obstacles {
            assert!(
                paths.contains(&format!("/world/obstacles/{}", o.name)),
                "{paths:?}"
            );
        }
        assert!(
            !paths.contains("/world/camera/cloud"),
            "no camera, no cloud"
        );
    }

    #[test]
    fn a_camera_run_records_the_tracked_chain_and_the_cloud() {
        // A short run: the first 50 samples of Task A's initial motions (the
        // recording profile is unoptimised).
        let opts = crate::RunOptions {
            camera: Some(crate::CameraChoice::Top),
            max_samples_total: Some(50),
            ..crate::RunOptions::default()
        };
        let record = crate::run(
            &crate::load("task-a").expect("built in"),
            &opts,
            &mut |_| {},
        )
        .expect("runs");
        let paths = entity_paths(&record);
        for p in ["/world/cable/tracked", "/world/camera/cloud"] {
            assert!(paths.contains(p), "{p} missing from {paths:?}");
        }
    }
}
