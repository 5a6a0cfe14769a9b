//! The simulated plant of a scenario: a [`Rod`] clamped by the scenario's grippers,
//! with the table and the obstacles as a contact term, seen through the planner's
//! [`Plant`] interface (tracking points, gripper configuration, contacts).

use std::sync::Arc;

use crate::error::ScenarioError;
use crate::noise::Tracker;
use crate::spec::{Dof, EndSpec, MassSpec, PoseSpec, Scenario, ShapeSpec, ShearSpec};
use dlo_planner::{Observation, ObstacleId, Plant};
use dlo_rod::contact::{BarrierParams, ContactReport, ContactSet, Obstacle, ObstacleShape};
use dlo_rod::{End, HeldEnds, Rod, RodParams};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

mod camera;
mod constraints;
mod vision;

pub use vision::{CLOUD_KEPT, TrackingSummary};

/// Default clearance between a gripper's clamp points and an obstacle surface below
/// which a gripper pose is refused, as a fraction of the cable radius.
pub const DEFAULT_CLEARANCE_FRACTION: f64 = 0.0;

/// Default smallest distance between two grippers, in cable radii
/// (`SimulatorSpec::gripper_separation`).
pub const DEFAULT_SEPARATION_RADII: f64 = 4.0;

/// Default distance, in cable radii, below which a tracking point's gap to an
/// obstacle is reported to the planner (`SimulatorSpec::constraint_distance`).
pub const DEFAULT_CONSTRAINT_RADII: f64 = 2.0;

/// One gripper of the simulation: the end it holds and its pose as
/// `[x, y, z, roll, pitch, yaw]` (angles in radians).
#[derive(Debug, Clone)]
struct Gripper {
    name: String,
    end: End,
    pose: [f64; 6],
    actuated: Vec<Dof>,
}

/// Why the simulator refused a gripper move.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SimError {
    /// A gripper pose is inside an obstacle or below the table.
    #[error("gripper `{gripper}` at ({x:.3}, {y:.3}, {z:.3}) is refused: {reason}")]
    GripperRefused {
        /// Gripper name.
        gripper: String,
        /// Position.
        x: f64,
        /// Position.
        y: f64,
        /// Position.
        z: f64,
        /// The obstacle check's message.
        reason: String,
    },
    /// The increment has the wrong length or a non-finite entry.
    #[error("gripper increment: {0}")]
    BadIncrement(String),
    /// The quasi-static solve failed (the state is unchanged).
    #[error("quasi-static solve failed: {0}")]
    Solve(String),
}

/// A scenario's simulated cable and grippers.
#[derive(Debug, Clone)]
pub struct Simulation {
    rod: Rod,
    contacts: Option<Arc<ContactSet>>,
    grippers: Vec<Gripper>,
    n_t: usize,
    radius: f64,
    clearance: f64,
    /// The simulated tracker, if the scenario has sensor noise.
    tracker: Option<Tracker>,
    /// The depth camera and the point-cloud tracker, if the scenario has a camera:
    /// then the planner observes the tracked chain.
    vision: Option<Box<vision::Vision>>,
    /// Newton iterations of the last solve.
    last_iterations: usize,
    /// The contact report of the current state (kept in step with the rod).
    report: Option<ContactReport>,
    /// Whether a refused gripper move slides along the obstacle instead.
    slide: bool,
    /// Smallest distance between two grippers.
    separation: f64,
    /// Tracking points closer than this to an obstacle are reported as constraints.
    influence: f64,
    /// Executed moves the simulator altered (slid) or refused.
    corrections: usize,
    /// Obstacles farther than this from a gripper get no gripper row (see
    /// `constraints.rs`): at least twice the farthest one decision moves a gripper.
    row_cutoff: f64,
}

/// The camera's last frame ([`Simulation::camera_frame`]).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    /// Its cloud, strided to at most [`CLOUD_KEPT`] points.
    pub cloud: Vec<[f64; 3]>,
    /// The tracking points as the tracker gave them to the planner.
    pub tracked: Vec<[f64; 3]>,
}

/// A pose spec (degrees) as `[x, y, z, roll, pitch, yaw]` in radians.
pub(crate) fn pose_rad(p: &PoseSpec) -> [f64; 6] {
    [
        p.x,
        p.y,
        p.z,
        p.roll.to_radians(),
        p.pitch.to_radians(),
        p.yaw.to_radians(),
    ]
}

/// `[x, y, z, roll, pitch, yaw]` (radians) as an isometry, R = Rz(yaw) Ry(pitch) Rx(roll).
pub fn isometry(p: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_euler_angles(p[3], p[4], p[5]),
    )
}

fn obstacle_from_spec(
    index: usize,
    name: &str,
    shape: &ShapeSpec,
    pose: &PoseSpec,
    forbidden: bool,
) -> Result<Obstacle, ScenarioError> {
    let world = isometry(&pose_rad(pose));
    // Our files put cylinder and capsule axes along local z; parry's are along local y.
    let y_to_z = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let (shape, pose) = match shape {
        ShapeSpec::Cylinder { radius, height } => (
            ObstacleShape::Cylinder {
                radius: *radius,
                height: *height,
            },
            world * y_to_z,
        ),
        ShapeSpec::Capsule { radius, height } => (
            ObstacleShape::Capsule {
                radius: *radius,
                length: *height,
            },
            world * y_to_z,
        ),
        ShapeSpec::Cuboid { half_extents } => (
            ObstacleShape::Cuboid {
                half_extents: Vector3::from(*half_extents),
            },
            world,
        ),
        ShapeSpec::Ball { radius } => (ObstacleShape::Ball { radius: *radius }, world),
        ShapeSpec::ConvexMesh { points } => (
            ObstacleShape::ConvexMesh {
                points: points.iter().map(|p| Point3::from(*p)).collect(),
            },
            world,
        ),
    };
    Obstacle::new(name, pose, shape, forbidden).map_err(|e| obstacle_error(index, name, e))
}

/// The scenario's error for obstacle `obstacles[index]` (named `name`) that the
/// contact model refused: a degenerate mesh names its field, and a message that
/// already names the obstacle is not prefixed with its name again.
fn obstacle_error(index: usize, name: &str, e: dlo_rod::contact::ContactError) -> ScenarioError {
    match e {
        dlo_rod::contact::ContactError::DegenerateMesh { reason, .. } => ScenarioError::Invalid {
            field: format!("obstacles[{index}].shape.points"),
            value: format!("the mesh of `{name}`"),
            rule: format!("its convex hull must have a volume ({reason})"),
        },
        e @ dlo_rod::contact::ContactError::NonFinitePose { .. } => {
            ScenarioError::Scene(e.to_string())
        }
        e => ScenarioError::Scene(format!("obstacle `{name}`: {e}")),
    }
}

/// The rod parameters of a scenario: `cable.length` is the free length, the ends the
/// grippers hold each with half an edge inside their jaws.
pub fn rod_params(s: &Scenario) -> RodParams {
    let c = &s.cable;
    let held = HeldEnds {
        start: s.grippers.iter().any(|g| g.end == EndSpec::Start),
        end: s.grippers.iter().any(|g| g.end == EndSpec::End),
    };
    let mut p = RodParams::new(c.length, c.nodes, c.radius, c.youngs_modulus)
        .with_held_ends(held)
        .with_gravity(Vector3::from(s.gravity))
        .with_natural_curvature(nalgebra::Vector2::from(c.natural_curvature));
    p = match c.shear {
        ShearSpec::PoissonRatio(nu) => p.with_poisson_ratio(nu),
        ShearSpec::Modulus(g) => p.with_shear_modulus(g),
    };
    match c.mass {
        MassSpec::Total(m) => p.with_total_mass(m),
        MassSpec::LinearDensity(rho) => p.with_linear_density(rho),
    }
}
/// The contact set of the scene's table and obstacles, `None` without any; its barrier
/// sized by the cable's weight per length.
fn contact_set(s: &Scenario) -> Result<Option<Arc<ContactSet>>, ScenarioError> {
    let scene = |e: &dyn std::fmt::Display| ScenarioError::Scene(e.to_string());
    let mut obstacles = Vec::new();
    if let Some(t) = &s.table {
        let table = Obstacle::table("table", t.height).map_err(|e| scene(&e))?;
        let table = if t.forbidden {
            Obstacle::from_spec(dlo_rod::contact::ObstacleSpec {
                forbidden: true,
                ..table.spec()
            })
            .map_err(|e| scene(&e))?
        } else {
            table
        };
        obstacles.push(table.with_friction(t.friction).map_err(|e| scene(&e))?);
    }
    for (i, o) in s.obstacles.iter().enumerate() {
        let obstacle = obstacle_from_spec(i, &o.name, &o.shape, &o.pose, o.forbidden)?;
        obstacles.push(obstacle.with_friction(o.friction).map_err(|e| scene(&e))?);
    }
    if obstacles.is_empty() {
        return Ok(None);
    }
    let params = rod_params(s);
    let weight = params.linear_density() * Vector3::from(s.gravity).norm();
    let edge = params.edge_length();
    // Name the fields the user wrote, not the barrier's parameters.
    let barrier =
        BarrierParams::for_cable(s.cable.radius, weight.max(1e-12), edge).map_err(|e| {
            ScenarioError::Invalid {
                field: "cable.mass".into(),
                value: format!("{:?}", s.cable.mass),
                rule: format!(
                    "with gravity {:?} and cable.radius {} the contact barrier, sized to \
                 carry the cable's weight, has no finite stiffness ({e})",
                    s.gravity, s.cable.radius
                ),
            }
        })?;
    let set = ContactSet::new(s.cable.radius, barrier, obstacles).map_err(|e| scene(&e))?;
    Ok(Some(Arc::new(set)))
}

impl Simulation {
    /// Builds the scene and solves the initial equilibrium: the cable is laid straight
    /// from the first gripper along its x axis, clamped, the other gripper is moved to
    /// its pose, and the cable settles under gravity (as the reference's rope is
    /// released straight and settles before anything moves).
    ///
    /// # Errors
    /// [`ScenarioError::Scene`] if the simulator refuses the parameters or the poses.
    pub fn new(s: &Scenario, seed: u64) -> Result<Self, ScenarioError> {
        let scene = |e: &dyn std::fmt::Display| ScenarioError::Scene(e.to_string());
        if s.tracking_points > Rod::MAX_TRACKING_POINTS {
            return Err(ScenarioError::Invalid {
                field: "tracking_points".into(),
                value: s.tracking_points.to_string(),
                rule: format!("must be at most {}", Rod::MAX_TRACKING_POINTS),
            });
        }
        let params = rod_params(s);
        let grippers: Vec<Gripper> = s
            .grippers
            .iter()
            .map(|g| Gripper {
                name: g.name.clone(),
                end: match g.end {
                    EndSpec::Start => End::Start,
                    EndSpec::End => End::End,
                },
                pose: pose_rad(&g.pose),
                actuated: g.actuated.clone(),
            })
            .collect();

        // Lay the cable straight out of the first gripper (backwards from an end clamp).
        let first_end = grippers[0].end;
        let iso = isometry(&grippers[0].pose);
        let tangent = iso.rotation * Vector3::x();
        let at = Point3::from(iso.translation.vector);
        let start = match first_end {
            End::Start => at,
            End::End => at - tangent * s.cable.length,
        };
        let mut rod = Rod::straight(params, start, tangent).map_err(|e| scene(&e))?;

        let contacts = contact_set(s)?;
        if let Some(set) = &contacts {
            rod.add_shared_term(set.clone());
        }
        let clearance = s
            .simulator
            .gripper_clearance
            .unwrap_or(DEFAULT_CLEARANCE_FRACTION * s.cable.radius);
        let tracker = s
            .noise
            .filter(|n| !Tracker::is_perfect(n))
            .map(|n| Tracker::new(n, seed));
        let mut sim = Self {
            rod,
            contacts,
            grippers,
            n_t: s.tracking_points,
            radius: s.cable.radius,
            clearance,
            tracker,
            vision: None,
            last_iterations: 0,
            report: None,
            slide: s.simulator.slide_along_obstacles,
            separation: s
                .simulator
                .gripper_separation
                .unwrap_or(DEFAULT_SEPARATION_RADII * s.cable.radius),
            influence: s
                .simulator
                .constraint_distance
                .unwrap_or(DEFAULT_CONSTRAINT_RADII * s.cable.radius),
            corrections: 0,
            row_cutoff: constraints::row_cutoff(s),
        };
        for g in &sim.grippers {
            sim.check_gripper(g).map_err(|e| scene(&e))?;
        }
        sim.check_separation(&sim.grippers).map_err(|e| scene(&e))?;
        sim.initial_equilibrium(s, first_end, iso)?;
        if let Some(camera) = &s.camera {
            let start = sim.tracking();
            sim.vision = Some(Box::new(vision::Vision::new(
                camera, &start, sim.radius, seed,
            )?));
        }
        Ok(sim)
    }

    /// The tracking statistics of the camera's tracker, if the scenario has a camera.
    pub fn tracking_summary(&self) -> Option<TrackingSummary> {
        self.vision.as_ref().map(|v| v.summary())
    }

    /// The camera's last frame, if the scenario has a camera.
    pub fn camera_frame(&self) -> Option<CameraFrame> {
        self.vision.as_ref().map(|v| {
            let (cloud, tracked) = v.last_frame();
            CameraFrame {
                cloud: cloud.to_vec(),
                tracked: tracked.to_vec(),
            }
        })
    }

    /// The tracked tracking points of a new camera frame (or the last one between
    /// frames); `truth` is the simulator's, for the statistics.
    fn observe_camera(&mut self, truth: &[[f64; 3]]) -> Option<Vec<f64>> {
        // No camera, or no frame due: nothing of the scene is read.
        if !self.vision.as_ref()?.frame_due() {
            let again = self.vision.as_mut()?.repeat();
            return Some(again.into_iter().flatten().collect());
        }
        let nodes = self.nodes();
        let grippers: Vec<[f64; 3]> = self
            .grippers
            .iter()
            .map(|g| [g.pose[0], g.pose[1], g.pose[2]])
            .collect();
        let held = self.held_tracking_points(truth);
        let obstacles = self.contacts.as_ref().map_or(&[][..], |c| c.obstacles());
        let scene = camera::CameraScene {
            nodes: &nodes,
            radius: self.radius,
            obstacles,
            grippers: &grippers,
            gripper_radius: camera::GRIPPER_RADII * self.radius,
        };
        let tracked = self.vision.as_mut()?.observe(&scene, truth, &held);
        Some(tracked.into_iter().flatten().collect())
    }

    /// The tracking points the grippers hold (the clamp points at the held ends),
    /// with their positions and the unit direction along the cable into it (the
    /// gripper's axis): a robot knows both from its grippers' poses.
    fn held_tracking_points(&self, truth: &[[f64; 3]]) -> Vec<vision::Held> {
        let last = truth.len().saturating_sub(1);
        let mut held: Vec<vision::Held> = Vec::new();
        for g in &self.grippers {
            let axis = isometry(&g.pose).rotation * Vector3::x();
            let (i, inward) = match g.end {
                End::Start => (0, axis),
                End::End => (last, -axis),
            };
            if let Some(p) = truth.get(i).filter(|_| !held.iter().any(|h| h.index == i)) {
                held.push(vision::Held {
                    index: i,
                    position: *p,
                    inward: [inward.x, inward.y, inward.z],
                });
            }
        }
        held
    }

    /// Clamps the first gripper where the cable is and the others where the straight
    /// cable ends, then moves them to their poses (the solver splits the move), with a
    /// bounded amount of work so that `dlo check` answers on any scene.
    fn initial_equilibrium(
        &mut self,
        s: &Scenario,
        first_end: End,
        iso: Isometry3<f64>,
    ) -> Result<(), ScenarioError> {
        let scene = |e: &dyn std::fmt::Display| ScenarioError::Scene(e.to_string());
        let sim = self;
        sim.rod.clamp(first_end, iso).map_err(|e| scene(&e))?;
        let mut targets = Vec::new();
        for g in &sim.grippers[1..] {
            sim.rod.clamp_here(g.end).map_err(|e| scene(&e))?;
            targets.push((g.end, isometry(&g.pose)));
        }
        let settings = *sim.rod.settings();
        let budget = crate::limits::initial_iterations(s.cable.nodes);
        sim.rod.set_settings(dlo_rod::SolverSettings {
            max_total_iterations: budget,
            ..settings
        });
        let solved = if targets.is_empty() {
            sim.rod.equilibrate()
        } else {
            sim.rod.solve_to(&targets)
        };
        sim.rod.set_settings(settings);
        let report = solved.map_err(|e| {
            ScenarioError::Scene(format!(
                "initial equilibrium of the cable between the grippers' poses (cable, \
                 grippers): {e}; at most {budget} Newton iterations for {} nodes",
                s.cable.nodes
            ))
        })?;
        sim.last_iterations = report.iterations;
        sim.refresh_report();
        Ok(())
    }

    fn refresh_report(&mut self) {
        self.report = self
            .contacts
            .as_ref()
            .and_then(|c| c.report(self.rod.nodes()).ok());
    }

    fn check_gripper(&self, g: &Gripper) -> Result<(), SimError> {
        let Some(contacts) = &self.contacts else {
            return Ok(());
        };
        // The clamp holds the end edge: check both its nodes.
        let (outer, inner) = self.rod.clamped_nodes(g.end, &isometry(&g.pose));
        for p in [outer, inner] {
            contacts
                .check_point(&p, self.clearance + self.radius)
                .map_err(|e| SimError::GripperRefused {
                    gripper: g.name.clone(),
                    x: p.x,
                    y: p.y,
                    z: p.z,
                    reason: e.to_string(),
                })?;
        }
        Ok(())
    }

    /// Number of actuated DOF over all grippers (the planner's m).
    pub fn m(&self) -> usize {
        self.grippers.iter().map(|g| g.actuated.len()).sum()
    }

    /// Number of tracking points.
    pub fn n_t(&self) -> usize {
        self.n_t
    }

    /// Names of the actuated DOF, e.g. `left.x`, `left.yaw`.
    pub fn dof_names(&self) -> Vec<String> {
        self.grippers
            .iter()
            .flat_map(|g| g.actuated.iter().map(move |d| d.name_on(&g.name)))
            .collect()
    }

    /// Which actuated DOF are rotations.
    pub fn rotation_dofs(&self) -> Vec<bool> {
        self.grippers
            .iter()
            .flat_map(|g| g.actuated.iter().map(|d| d.is_rotation()))
            .collect()
    }

    /// The actuated configuration r (radians for angles).
    pub fn r(&self) -> Vec<f64> {
        self.grippers
            .iter()
            .flat_map(|g| g.actuated.iter().map(|d| g.pose[d.index()]))
            .collect()
    }

    /// The rod.
    pub fn rod(&self) -> &Rod {
        &self.rod
    }

    /// The contact report of the current state (`None` without obstacles).
    pub fn contact_report(&self) -> Option<&ContactReport> {
        self.report.as_ref()
    }

    /// Smallest gap to any obstacle (`+inf` without obstacles).
    pub fn min_gap(&self) -> f64 {
        self.report
            .as_ref()
            .and_then(|r| r.min_gap)
            .unwrap_or(f64::INFINITY)
    }

    /// Names of the obstacles the cable touches now.
    pub fn touching(&self) -> Vec<String> {
        self.report
            .as_ref()
            .map(|r| {
                r.obstacles
                    .iter()
                    .filter(|o| o.touching)
                    .map(|o| o.name.clone())
                    .collect()
            })
            .unwrap_or_default()
    }

    /// The grippers' poses now, `[x, y, z, roll, pitch, yaw]` (radians), in the
    /// scenario's order.
    pub fn gripper_poses(&self) -> Vec<[f64; 6]> {
        self.grippers.iter().map(|g| g.pose).collect()
    }

    /// The cable's node positions now (the whole rod, not just the tracking points).
    pub fn nodes(&self) -> Vec<[f64; 3]> {
        self.rod.nodes().iter().map(|p| [p.x, p.y, p.z]).collect()
    }

    /// The tracking points now, without sensor noise.
    pub fn tracking(&self) -> Vec<[f64; 3]> {
        // `n_t` was checked against the rod's limit when the simulation was built.
        self.rod
            .tracking_points(self.n_t)
            .unwrap_or_default()
            .iter()
            .map(|p| [p.x, p.y, p.z])
            .collect()
    }

    /// Executed moves the simulator altered (slid along an obstacle) or refused so
    /// far (`summary.json`'s `gripper_corrections`).
    pub fn gripper_corrections(&self) -> usize {
        self.corrections
    }

    /// Newton iterations of the last solve.
    pub fn last_iterations(&self) -> usize {
        self.last_iterations
    }

    /// Sets the actuated configuration to `r` (radians for angles) and solves the new
    /// equilibrium from the current one. On error nothing changes.
    ///
    /// A move the solver cannot take at once is split in halves, recursively, up to
    /// [`MAX_BISECTIONS`] times (a quasi-static path through the same poses).
    ///
    /// # Errors
    /// [`SimError`] for a bad `r`, a refused gripper pose or a failed solve.
    pub fn move_to(&mut self, r: &[f64]) -> Result<(), SimError> {
        if r.len() != self.m() {
            return Err(SimError::BadIncrement(format!(
                "length {} but {} DOF are actuated",
                r.len(),
                self.m()
            )));
        }
        if let Some(bad) = r.iter().find(|v| !v.is_finite()) {
            return Err(SimError::BadIncrement(format!("non-finite value {bad}")));
        }
        let target = self.grippers_at(r);
        for g in &target {
            self.check_gripper(g)?;
        }
        self.check_separation(&target)?;
        let from = self.r();
        let mut iterations = 0;
        // The rod restores itself when a solve fails, so the state is saved only when a
        // move must be split (a half that succeeded is undone if a later one fails).
        let result = match self.solve_at(r, &mut iterations) {
            Ok(()) => Ok(()),
            Err(_) => {
                let saved_rod = self.rod.clone();
                let saved_grippers = self.grippers.clone();
                let mid: Vec<f64> = from.iter().zip(r).map(|(a, b)| 0.5 * (a + b)).collect();
                let halves = self
                    .move_bisecting(&from, &mid, 1, &mut iterations)
                    .and_then(|()| self.move_bisecting(&mid, r, 1, &mut iterations));
                if halves.is_err() {
                    self.rod = saved_rod;
                    self.grippers = saved_grippers;
                }
                halves
            }
        };
        result?;
        self.last_iterations = iterations;
        self.refresh_report();
        Ok(())
    }

    /// Moves the actuated configuration to `target` along the straight line from the
    /// current one, in equal increments no larger than `steps` per DOF (radians for
    /// angles), solving the equilibrium at each: a quasi-static path. On error the
    /// state is the last increment reached.
    ///
    /// # Errors
    /// [`SimError::BadIncrement`] for a bad `target` or `steps`, or more than
    /// [`MAX_TEACH_INCREMENTS`](crate::limits::MAX_TEACH_INCREMENTS) increments; else
    /// [`Simulation::move_to`]'s.
    pub fn walk_to(&mut self, target: &[f64], steps: &[f64]) -> Result<(), SimError> {
        self.walk_to_with(target, steps, &mut |_| {})
    }

    /// [`walk_to`](Self::walk_to), calling `on_increment` with the simulation after
    /// each increment.
    ///
    /// # Errors
    /// As [`walk_to`](Self::walk_to).
    pub fn walk_to_with(
        &mut self,
        target: &[f64],
        steps: &[f64],
        on_increment: &mut dyn FnMut(&Simulation),
    ) -> Result<(), SimError> {
        let from = self.r();
        if target.len() != from.len() || steps.len() != from.len() {
            return Err(SimError::BadIncrement(format!(
                "{} values and {} steps but {} DOF are actuated",
                target.len(),
                steps.len(),
                from.len()
            )));
        }
        if steps.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(SimError::BadIncrement(format!(
                "steps {steps:?} must be finite and > 0"
            )));
        }
        let count = crate::limits::increments(&from, target, steps);
        if !(count <= crate::limits::MAX_TEACH_INCREMENTS) {
            return Err(SimError::BadIncrement(format!(
                "{count:e} increments; the limit is {}",
                crate::limits::MAX_TEACH_INCREMENTS
            )));
        }
        let increments = count as usize;
        for j in 1..=increments {
            let t = j as f64 / increments as f64;
            let r: Vec<f64> = from
                .iter()
                .zip(target)
                .map(|(a, b)| a + (b - a) * t)
                .collect();
            self.move_to(&r)?;
            on_increment(self);
        }
        Ok(())
    }

    fn grippers_at(&self, r: &[f64]) -> Vec<Gripper> {
        let mut grippers = self.grippers.clone();
        let mut k = 0;
        for g in &mut grippers {
            for d in &g.actuated {
                g.pose[d.index()] = r[k];
                k += 1;
            }
        }
        grippers
    }

    /// One solve to the configuration `r`; on success the grippers are updated.
    fn solve_at(&mut self, r: &[f64], iterations: &mut usize) -> Result<(), SimError> {
        let grippers = self.grippers_at(r);
        let targets: Vec<(End, Isometry3<f64>)> = grippers
            .iter()
            .filter(|g| !g.actuated.is_empty())
            .map(|g| (g.end, isometry(&g.pose)))
            .collect();
        let report = self
            .rod
            .solve_to(&targets)
            .map_err(|e| SimError::Solve(e.to_string()))?;
        *iterations += report.iterations;
        self.grippers = grippers;
        Ok(())
    }

    fn move_bisecting(
        &mut self,
        from: &[f64],
        to: &[f64],
        depth: usize,
        iterations: &mut usize,
    ) -> Result<(), SimError> {
        match self.solve_at(to, iterations) {
            Ok(()) => Ok(()),
            Err(e) if depth >= MAX_BISECTIONS => Err(e),
            Err(_) => {
                let mid: Vec<f64> = from.iter().zip(to).map(|(a, b)| 0.5 * (a + b)).collect();
                self.move_bisecting(from, &mid, depth + 1, iterations)?;
                self.move_bisecting(&mid, to, depth + 1, iterations)
            }
        }
    }
}

/// How many times a move the solver refuses is halved before giving up.
pub const MAX_BISECTIONS: usize = 4;

impl Plant for Simulation {
    type Error = SimError;

    fn observe(&mut self) -> Result<Observation, SimError> {
        Ok(self.observe_with(true))
    }

    fn apply(&mut self, dr: &[f64]) -> Result<(), SimError> {
        self.apply_increment(dr)
    }
}

impl Simulation {
    /// The observation of the current state as the tracker reports it, with the
    /// obstacle constraints ([`Simulation::constraints`]) if `constraints` (what
    /// [`Plant::observe`] always adds; the run adds them only when the planner wants
    /// them, `Planner::wants_constraints`).
    pub fn observe_with(&mut self, constraints: bool) -> Observation {
        let truth = self.tracking();
        let r = self.r();
        let rotation = self.rotation_dofs();
        let camera = self.observe_camera(&truth);
        let (points, visible, gripper) = match (&mut self.tracker, camera) {
            (_, Some(points)) => (points, None, r),
            (Some(tracker), None) => {
                let t = tracker.observe(&truth, &r, &rotation);
                (t.points, Some(t.visible), t.gripper)
            }
            (None, None) => (truth.into_iter().flatten().collect(), None, r),
        };
        let touching: Vec<ObstacleId> = self
            .report
            .as_ref()
            .map(|r| {
                r.obstacles
                    .iter()
                    .enumerate()
                    .filter(|(_, o)| o.touching)
                    .map(|(i, _)| ObstacleId(i))
                    .collect()
            })
            .unwrap_or_default();
        let obs = Observation::from_slices(&points, &gripper).with_contacts(touching);
        let obs = match visible {
            Some(v) if v.contains(&false) => obs.with_visible(v),
            _ => obs,
        };
        if constraints {
            obs.with_constraints(self.constraints())
        } else {
            obs
        }
    }

    fn apply_increment(&mut self, dr: &[f64]) -> Result<(), SimError> {
        let mut r = self.r();
        if dr.len() != r.len() {
            return Err(SimError::BadIncrement(format!(
                "length {} but {} DOF are actuated",
                dr.len(),
                r.len()
            )));
        }
        for (x, d) in r.iter_mut().zip(dr) {
            *x += d;
        }
        match self.move_to(&r) {
            Err(refused @ SimError::GripperRefused { .. }) => {
                self.corrections += 1;
                if self.slide {
                    self.slide(dr).map_err(|_| refused)
                } else {
                    Err(refused)
                }
            }
            other => other,
        }
    }
}

impl Simulation {
    /// Executes what a gripper's motion controller would of a move that ends inside an
    /// obstacle: the part of the translation that points into the nearest obstacle is
    /// dropped (the gripper slides along its surface), and if that is still refused, the
    /// largest admissible fraction of it is taken. The planner records what was executed.
    fn slide(&mut self, dr: &[f64]) -> Result<(), SimError> {
        let mut tangential = dr.to_vec();
        if let Some(contacts) = self.contacts.clone() {
            let mut k = 0;
            for g in &self.grippers {
                let idx: Vec<Option<usize>> = [Dof::X, Dof::Y, Dof::Z]
                    .iter()
                    .map(|d| g.actuated.iter().position(|a| a == d).map(|i| k + i))
                    .collect();
                k += g.actuated.len();
                let p = Point3::new(g.pose[0], g.pose[1], g.pose[2]);
                // Outward normal of the nearest obstacle (central differences of its
                // signed distance).
                let nearest = contacts
                    .obstacles()
                    .iter()
                    .min_by(|a, b| a.signed_distance(&p).total_cmp(&b.signed_distance(&p)));
                let Some(o) = nearest else { continue };
                let h = 1e-5;
                let n = Vector3::from_fn(|i, _| {
                    let mut e = Vector3::zeros();
                    e[i] = h;
                    (o.signed_distance(&(p + e)) - o.signed_distance(&(p - e))) / (2.0 * h)
                });
                let Some(n) = n.try_normalize(1e-12) else {
                    continue;
                };
                let t = Vector3::from_fn(|i, _| idx[i].map_or(0.0, |j| dr[j]));
                let inward = t.dot(&n);
                if inward < 0.0 {
                    for i in 0..3 {
                        if let Some(j) = idx[i] {
                            tangential[j] -= inward * n[i];
                        }
                    }
                }
            }
        }
        let base = self.r();
        let mut scale = 1.0;
        for _ in 0..12 {
            let r: Vec<f64> = base
                .iter()
                .zip(&tangential)
                .map(|(x, d)| x + scale * d)
                .collect();
            match self.move_to(&r) {
                Ok(()) => return Ok(()),
                Err(SimError::GripperRefused { .. }) => scale *= 0.5,
                Err(e) => return Err(e),
            }
        }
        Err(SimError::BadIncrement(
            "no admissible part of the move".into(),
        ))
    }
}
