//! The scenario file format: what a RON scenario file holds, field by field.
//!
//! Every struct denies unknown fields, so a typo is an error, not a silent default.
//! Angles are written in **degrees**, as in the thesis's tables; lengths, masses and
//! times are in the scene's units (the shipped scenes use mm, kg and s, z up).
//! `docs/scenario-format.md` documents the format for users.

use serde::{Deserialize, Serialize};

/// A whole scenario: the cable, the scene, the motions, the goals and the planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used for the default output folder (`results/<name>/`).
    pub name: String,
    /// One-line description.
    #[serde(default)]
    pub description: String,
    /// Seed of every random source of the run (sensor noise).
    #[serde(default)]
    pub seed: u64,
    /// The cable between the two gripper clamps.
    pub cable: CableSpec,
    /// Gravity vector (scene units per second squared).
    pub gravity: [f64; 3],
    /// Number of tracking points N_t, uniformly spaced by arc length.
    pub tracking_points: usize,
    /// The grippers: which end each holds, where, and which DOF are actuated.
    pub grippers: Vec<GripperSpec>,
    /// The table (board) the cable rests on, if any.
    #[serde(default)]
    pub table: Option<TableSpec>,
    /// Rigid obstacles (pegs and others).
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// The initial motions r_initial: one or more waypoint paths of the actuated DOF.
    pub initial_motions: Vec<PathSpec>,
    /// The goal configurations, in order.
    pub goals: GoalsSpec,
    /// The planner's settings.
    pub planner: PlannerSpec,
    /// Optional sensor noise on the observed tracking points.
    #[serde(default)]
    pub noise: Option<NoiseSpec>,
    /// Optional depth camera: the planner then sees the cable only through the
    /// camera's clouds and the point-cloud tracker (in place of `noise`).
    #[serde(default)]
    pub camera: Option<CameraSpec>,
    /// Solver settings of the simulator (advanced; defaults are sane).
    #[serde(default)]
    pub simulator: SimulatorSpec,
}

/// The cable's physical parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CableSpec {
    /// Length between the two clamped ends.
    pub length: f64,
    /// Number of nodes of the discrete rod (at least 3).
    pub nodes: usize,
    /// Cross-section radius (also the contact radius).
    pub radius: f64,
    /// Young's modulus E.
    pub youngs_modulus: f64,
    /// Shear modulus, given directly or through Poisson's ratio.
    pub shear: ShearSpec,
    /// Mass, as a total or per unit length.
    pub mass: MassSpec,
    /// Natural (rest) curvature `(k1, k2)` in 1/length, in the material frame (`k1`
    /// bends towards the director `m1`, which is the gripper's local +y axis at a clamped
    /// end). Default zero: a straight rest shape. A real cable is never perfectly
    /// straight; a tiny curvature decides which way a slack cable buckles sideways on a
    /// frictionless table, where a perfectly straight one would stay in its vertical plane
    /// by symmetry, in an equilibrium that is unstable sideways.
    #[serde(default)]
    pub natural_curvature: [f64; 2],
}

/// How the shear modulus is given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ShearSpec {
    /// Poisson's ratio nu: G = E / (2 (1 + nu)).
    PoissonRatio(f64),
    /// The shear modulus G itself.
    Modulus(f64),
}

/// How the mass is given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum MassSpec {
    /// Total mass of the modelled cable.
    Total(f64),
    /// Mass per unit length.
    LinearDensity(f64),
}

/// Which end of the cable a gripper clamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EndSpec {
    /// The start of the cable (arc length 0).
    Start,
    /// The end of the cable (arc length L).
    End,
}

/// A degree of freedom of a gripper, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Dof {
    /// Translation along x.
    X,
    /// Translation along y.
    Y,
    /// Translation along z (up).
    Z,
    /// Rotation about the world x axis (degrees in files).
    Roll,
    /// Rotation about the world y axis (degrees in files).
    Pitch,
    /// Rotation about the world z axis (degrees in files).
    Yaw,
}

impl Dof {
    /// Whether the DOF is a rotation (degrees in files, radians inside).
    pub fn is_rotation(self) -> bool {
        matches!(self, Dof::Roll | Dof::Pitch | Dof::Yaw)
    }

    /// Index in a `[x, y, z, roll, pitch, yaw]` pose vector.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The DOF's name on gripper `gripper`, as `trace.csv`'s columns: `left.yaw`.
    pub fn name_on(self, gripper: &str) -> String {
        format!("{gripper}.{}", format!("{self:?}").to_lowercase())
    }
}

/// A pose: position and roll-pitch-yaw angles in degrees (applied as
/// R = Rz(yaw) Ry(pitch) Rx(roll)). Yaw 0 means the cable leaves the gripper along +x.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// x position.
    pub x: f64,
    /// y position.
    pub y: f64,
    /// z position.
    pub z: f64,
    /// Roll angle, degrees.
    #[serde(default)]
    pub roll: f64,
    /// Pitch angle, degrees.
    #[serde(default)]
    pub pitch: f64,
    /// Yaw angle, degrees.
    #[serde(default)]
    pub yaw: f64,
}

impl PoseSpec {
    /// `[x, y, z, roll, pitch, yaw]` with angles in degrees.
    pub fn as_array(&self) -> [f64; 6] {
        [self.x, self.y, self.z, self.roll, self.pitch, self.yaw]
    }
}

/// A gripper clamping one end of the cable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperSpec {
    /// Name used in messages and traces.
    pub name: String,
    /// Which end it holds.
    pub end: EndSpec,
    /// Its pose at the start.
    pub pose: PoseSpec,
    /// The actuated DOF, in the order they appear in r (empty: the gripper never moves).
    #[serde(default)]
    pub actuated: Vec<Dof>,
    /// Limits on actuated DOF of the absolute pose (degrees for rotations).
    #[serde(default)]
    pub limits: Vec<DofLimit>,
}

/// A closed interval on one DOF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DofLimit {
    /// Which DOF.
    pub dof: Dof,
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
}

/// The table: a horizontal half-space whose top surface is at `height`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSpec {
    /// Height of the top surface.
    pub height: f64,
    /// Whether touching the table fails the task (normally false).
    #[serde(default)]
    pub forbidden: bool,
    /// Coulomb friction coefficient between the cable and the table, in `[0, 10]`
    /// (0: frictionless). With friction the cable's equilibrium depends on its path.
    #[serde(default)]
    pub friction: f64,
}

/// A rigid obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Name used in messages, traces and plots.
    pub name: String,
    /// Its shape.
    pub shape: ShapeSpec,
    /// Its pose (the shape's centre and orientation; angles in degrees).
    pub pose: PoseSpec,
    /// Whether the cable touching it fails the task.
    #[serde(default)]
    pub forbidden: bool,
    /// Coulomb friction coefficient between the cable and the obstacle, in
    /// `[0, 10]` (0: frictionless).
    #[serde(default)]
    pub friction: f64,
}

/// Obstacle shapes, in their local frame (centred at the pose).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ShapeSpec {
    /// A cylinder with its axis along local z (a peg).
    Cylinder {
        /// Radius.
        radius: f64,
        /// Full height.
        height: f64,
    },
    /// A box.
    Cuboid {
        /// Half extents along local x, y, z.
        half_extents: [f64; 3],
    },
    /// A capsule with its axis along local z.
    Capsule {
        /// Radius.
        radius: f64,
        /// Length of the axis segment (not counting the caps).
        height: f64,
    },
    /// A ball.
    Ball {
        /// Radius.
        radius: f64,
    },
    /// The convex hull of points (local coordinates).
    ConvexMesh {
        /// At least 4 non-coplanar points.
        points: Vec<[f64; 3]>,
    },
}

/// A path of waypoints of the actuated DOF (angles in degrees), driven in straight
/// lines in configuration space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    /// Waypoints, each with one value per actuated DOF.
    pub waypoints: Vec<Vec<f64>>,
}

/// Where the goal configurations come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum GoalsSpec {
    /// Goals taught in the simulator: it drives the grippers from the initial cable
    /// along the waypoints and records the cable at each one (the planner never sees
    /// the waypoints).
    Taught {
        /// One waypoint per goal (one value per actuated DOF, degrees for angles).
        waypoints: Vec<Vec<f64>>,
        /// One MSE threshold per goal.
        thresholds: Vec<f64>,
        /// Largest translation per teaching increment.
        #[serde(default = "default_teach_step")]
        step: f64,
        /// Largest rotation per teaching increment, degrees.
        #[serde(default = "default_teach_step_deg")]
        step_deg: f64,
    },
    /// Goals given as explicit configurations in CSV files (one per goal), each with
    /// N_t rows `x,y,z` (a header row is allowed). Relative paths are resolved against
    /// the scenario file's folder.
    Csv {
        /// One file per goal.
        files: Vec<String>,
        /// One MSE threshold per goal.
        thresholds: Vec<f64>,
    },
}

impl GoalsSpec {
    /// One MSE threshold per goal, whichever way the goals are given.
    pub fn thresholds(&self) -> &[f64] {
        match self {
            GoalsSpec::Taught { thresholds, .. } | GoalsSpec::Csv { thresholds, .. } => thresholds,
        }
    }
}

fn default_teach_step() -> f64 {
    0.5
}

fn default_teach_step_deg() -> f64 {
    1.0
}

/// The estimator of the local model, as written in scenario files: the estimator's
/// name wrapping its `dlo-jacobian` configuration, every field optional, e.g.
/// `ForwardLeastSquares(damping: 1e-3)` or `InverseLeastSquares()`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EstimatorSpec {
    /// The thesis's formulation: G by minimum-norm least squares (eq. 2.10).
    InverseLeastSquares(dlo_jacobian::InverseLsConfig),
    /// Forward Jacobian by least squares, then its damped pseudo-inverse.
    ForwardLeastSquares(dlo_jacobian::ForwardLsConfig),
    /// Recursive least squares on the forward model.
    RecursiveLeastSquares(dlo_jacobian::RlsConfig),
    /// Broyden rank-one updates of the forward model.
    Broyden(dlo_jacobian::BroydenConfig),
    /// Iteratively reweighted least squares on the forward model.
    RobustLeastSquares(dlo_jacobian::RobustLsConfig),
}

impl EstimatorSpec {
    /// The `dlo-jacobian` configuration.
    pub fn to_config(&self) -> dlo_jacobian::EstimatorConfig {
        use dlo_jacobian::EstimatorConfig as C;
        match self {
            Self::InverseLeastSquares(c) => C::InverseLs(c.clone()),
            Self::ForwardLeastSquares(c) => C::ForwardLs(c.clone()),
            Self::RecursiveLeastSquares(c) => C::Rls(c.clone()),
            Self::Broyden(c) => C::Broyden(c.clone()),
            Self::RobustLeastSquares(c) => C::RobustLs(c.clone()),
        }
    }

    /// The estimator's default configuration by its short name (`inverse-ls`,
    /// `forward-ls`, `rls`, `broyden`, `robust-ls`).
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "inverse-ls" => Self::InverseLeastSquares(Default::default()),
            "forward-ls" => Self::ForwardLeastSquares(Default::default()),
            "rls" => Self::RecursiveLeastSquares(Default::default()),
            "broyden" => Self::Broyden(Default::default()),
            "robust-ls" => Self::RobustLeastSquares(Default::default()),
            _ => return None,
        })
    }

    /// The short name.
    pub fn name(&self) -> &'static str {
        self.to_config().kind().name()
    }
}

/// The planner's settings (Algorithm 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSpec {
    /// Window capacity: the most samples kept. Absent: the planner's default
    /// (`PlannerConfig::DEFAULT_N_MAX`, only a cap beside the travel window).
    #[serde(default)]
    pub n_max: Option<usize>,
    /// Re-fit interval, in samples. Absent: the planner's default
    /// (`PlannerConfig::DEFAULT_T_MAX`, only a cap beside the travel refit period).
    #[serde(default)]
    pub t_max: Option<usize>,
    /// The window and the refit period in gripper travel (`PlannerConfig::travel`):
    /// `On(window: .., refit: ..)` in step bounds (`dlo_planner::TravelWindow`'s
    /// fields, both optional) with `n_max` and `t_max` as caps, or `Off` (the
    /// thesis's windows in samples alone). Absent: `On()`.
    #[serde(default)]
    pub travel: Option<TravelSpec>,
    /// The recovery from false fixed points (`PlannerConfig::recovery`): `On(..)`
    /// with `dlo_planner::Recovery`'s fields (all optional) or `Off`. Absent: `On()`.
    #[serde(default)]
    pub recovery: Option<RecoverySpec>,
    /// The zero step, as a fraction of the step bound (`PlannerConfig::zero_step`).
    /// Absent: the planner's default, 0.01.
    #[serde(default)]
    pub zero_step: Option<f64>,
    /// Step bound u on the norm of one control decision (eq. 2.12).
    pub step_bound: f64,
    /// Optional minimum norm of a control decision (off by default).
    #[serde(default)]
    pub min_step: Option<f64>,
    /// Largest norm of one executed increment (one sample).
    pub sample_increment: f64,
    /// Per-DOF scales of dr (degrees for rotations: "this many degrees count as one
    /// unit"); default 1 unit per DOF.
    #[serde(default)]
    pub dof_scales: Option<Vec<f64>>,
    /// The estimator.
    pub estimator: EstimatorSpec,
    /// Persistent excitation of the initial motions: the amplitude of a deterministic
    /// sine dither per actuated DOF (degrees for rotations), which vanishes at every
    /// waypoint. Off when absent. A single straight initial path excites only one
    /// direction of r, too little for a least-squares fit of all DOF.
    #[serde(default)]
    pub excitation: Option<Vec<f64>>,
    /// Most samples per goal before the run fails.
    #[serde(default)]
    pub max_samples_per_goal: Option<usize>,
    /// Most samples in all before the run fails.
    #[serde(default)]
    pub max_samples_total: Option<usize>,
    /// Samples without MSE progress before the run fails as stalled.
    #[serde(default)]
    pub stall_window: Option<usize>,
    /// The planner's shape estimate from noisy observations (`dlo-planner`'s
    /// `ShapeFilterConfig`, every field optional). When absent, a scenario with
    /// `noise` tells the planner the tracker's `std_dev` (and a noise-free one uses
    /// the observations as they are).
    #[serde(default)]
    pub shape_filter: Option<dlo_planner::ShapeFilterConfig>,
    /// Whether a zero step fits the model again before the run fails
    /// (`PlannerConfig::refit_on_zero_step`); the planner's default (`true`) when absent.
    #[serde(default)]
    pub refit_on_zero_step: Option<bool>,
    /// How a decision is bounded (`PlannerConfig::decision`): `Unconstrained` (the
    /// thesis's law) or `Constrained(..)` (the obstacle-aware programme, with
    /// `dlo_planner::ConstrainedDecision`'s fields, all optional). Absent:
    /// `Constrained()`, unlike the planner library's default.
    #[serde(default)]
    pub decision: Option<dlo_planner::DecisionRule>,
    /// How long the sample window is (`PlannerConfig::window`): `Fixed` (the newest
    /// `n_max` samples, the thesis's) or `Adaptive(..)` (cut when the model stops
    /// predicting, grown back up to `n_max`; `dlo_planner::AdaptiveWindow`'s fields,
    /// all optional). Absent: `Fixed`.
    #[serde(default)]
    pub window: Option<dlo_planner::WindowRule>,
    /// A model from the cable's geometry that needs no samples
    /// (`PlannerConfig::prior`): `DiminishingRigidity(..)` ([`PriorSpec`]). With a
    /// prior, `initial_motions` may be empty. Absent: none.
    #[serde(default)]
    pub prior: Option<PriorSpec>,
    /// Where the goals between the scenario's come from: `Given` (the default: only
    /// the scenario's goals, as the thesis's hand-taught ones) or `Auto(..)` (found
    /// before the run by a search in the digital twin; [`AutoGoals`]' fields, all
    /// optional).
    #[serde(default)]
    pub intermediate_goals: IntermediateGoals,
    /// When the goal is tested (`PlannerConfig::goal_test`): `EverySample` (after
    /// every sample too, so a decision stops where the cable enters the goal) or
    /// `Decisions` (before each decision only, Algorithm 2's). Absent: `EverySample`,
    /// unlike the planner library's default.
    #[serde(default)]
    pub goal_test: Option<dlo_planner::GoalTest>,
}

/// The travel window ([`PlannerSpec::travel`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TravelSpec {
    /// The thesis's windows in samples alone.
    Off,
    /// The window and the refit period in gripper travel, in step bounds.
    On(dlo_planner::TravelWindow),
}

impl TravelSpec {
    /// The planner's setting.
    pub fn rule(self) -> Option<dlo_planner::TravelWindow> {
        match self {
            Self::Off => None,
            Self::On(t) => Some(t),
        }
    }
}

/// The recovery from false fixed points ([`PlannerSpec::recovery`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RecoverySpec {
    /// None: a zero step ends the run, a plateau the stall test.
    Off,
    /// A probe and a local fit when the steps collapse or the MSE stops falling.
    On(dlo_planner::Recovery),
}

impl RecoverySpec {
    /// The planner's setting.
    pub fn rule(self) -> Option<dlo_planner::Recovery> {
        match self {
            Self::Off => None,
            Self::On(r) => Some(r),
        }
    }
}

/// Where the goals between a scenario's goals come from
/// ([`PlannerSpec::intermediate_goals`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub enum IntermediateGoals {
    /// None: the planner tracks the scenario's goals only.
    #[default]
    Given,
    /// Before the closed loop starts, a beam search over gripper waypoints in the
    /// scenario's own simulator (the digital twin) finds a way from the cable after the
    /// initial motions to each of the scenario's goals in turn, and the cable shapes
    /// along it become goals in between (`crate::route`).
    Auto(AutoGoals),
}

/// The search for intermediate goals ([`IntermediateGoals::Auto`]), every field
/// optional. Lengths in scene units, angles in degrees, MSEs as the planner's
/// (eq. 2.13, squared length units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AutoGoals {
    /// Gripper configurations kept at each depth of the search. Default 12.
    pub beam_width: usize,
    /// Most segments (moves of one DOF by one step) on the way to one goal.
    /// Default 60.
    pub max_segments: usize,
    /// Most segments simulated in all (the search's budget). Default 20 000.
    pub max_expansions: usize,
    /// Length of a translation segment. Default 10.
    pub step: f64,
    /// Angle of a rotation segment, degrees. Default 15.
    pub step_deg: f64,
    /// Largest translation the simulator takes at once along a segment. Default 1.
    pub increment: f64,
    /// Largest rotation the simulator takes at once along a segment, degrees.
    /// Default 2.
    pub increment_deg: f64,
    /// The search stops when the twin's MSE to the goal is at most this (or the
    /// goal's own threshold, if larger): the closed loop does the rest. Default 15.
    pub handoff: f64,
    /// Smallest MSE between two consecutive generated goals (and between the last
    /// one and the scenario's goal). Default 60.
    pub spacing: f64,
    /// MSE threshold of each generated goal. Default 15.
    pub threshold: f64,
    /// Weight of the winding error in the search's cost: the cost is the MSE to the
    /// goal plus this times the sum over obstacles of the squared difference (radians)
    /// between the cable's and the goal's winding angle about the obstacle's vertical
    /// axis, seen from above. Default 100.
    pub winding_weight: f64,
    /// The largest jump of the cable in one increment of a segment, relative to the
    /// farthest a rigid cable's point would move (the increment's translation plus its
    /// rotation times the cable length): a segment in which the tracking points move
    /// more than this (their RMS displacement) is refused, as a snap-through or a
    /// slide off an obstacle the closed loop's local model cannot follow. Default 3.
    pub max_jump: f64,
    /// Actuated DOF the search does not move, by name (`left.z`, as `trace.csv`'s
    /// columns). Default none.
    pub fixed: Vec<String>,
}

impl Default for AutoGoals {
    fn default() -> Self {
        Self {
            beam_width: 12,
            max_segments: 60,
            max_expansions: 20_000,
            step: 10.0,
            step_deg: 15.0,
            increment: 1.0,
            increment_deg: 2.0,
            handoff: 15.0,
            spacing: 60.0,
            threshold: 15.0,
            winding_weight: 100.0,
            max_jump: 3.0,
            fixed: Vec::new(),
        }
    }
}

/// A prior model of the cable ([`PlannerSpec::prior`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum PriorSpec {
    /// Berenson's diminishing rigidity (`dlo_planner::DiminishingRigidity`), its two
    /// constants given per cable length.
    DiminishingRigidity(RigiditySpec),
}

/// The diminishing-rigidity prior's settings, every field optional.
///
/// The constants are per cable length: a tracking point at arc length `s` from the
/// gripper moves with weight `exp(-translation * s / L)` when the gripper translates
/// and `exp(-rotation * s / L)` (times the lever arm) when it rotates, `L` the cable's
/// `length`. Each must be finite, `>= 0` and at most [`RigiditySpec::MAX_DECAY`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigiditySpec {
    /// e-foldings of a translation's effect over the cable's length. Default 2.
    pub translation: f64,
    /// e-foldings of a rotation's effect over the cable's length. Default 2.
    pub rotation: f64,
    /// How the planner uses it (`dlo_planner::PriorUse`): `Regularised(samples: ..,
    /// half_life: ..)` (every fit pulled towards it, the default), `Start` (the model
    /// until the first fit) or `Alone` (never fitted).
    pub usage: dlo_planner::PriorUse,
}

impl RigiditySpec {
    /// The largest decay constant accepted: `exp(-50)` is below any cable's relevance.
    pub const MAX_DECAY: f64 = 50.0;
}

impl Default for RigiditySpec {
    fn default() -> Self {
        Self {
            translation: 2.0,
            rotation: 2.0,
            usage: dlo_planner::PriorUse::default(),
        }
    }
}

impl PlannerSpec {
    /// The window's capacity: the given `n_max`, else the planner's default.
    pub fn n_max_or_default(&self) -> usize {
        self.n_max
            .unwrap_or(dlo_planner::PlannerConfig::DEFAULT_N_MAX)
    }

    /// The refit interval in samples: the given `t_max`, else the planner's default.
    pub fn t_max_or_default(&self) -> usize {
        self.t_max
            .unwrap_or(dlo_planner::PlannerConfig::DEFAULT_T_MAX)
    }

    /// The goal test: the given one, else after every sample.
    pub fn goal_test_rule(&self) -> dlo_planner::GoalTest {
        self.goal_test.unwrap_or(dlo_planner::GoalTest::EverySample)
    }

    /// The decision rule: the given one, else the constrained decision.
    pub fn decision_rule(&self) -> dlo_planner::DecisionRule {
        self.decision.clone().unwrap_or_else(|| {
            dlo_planner::DecisionRule::Constrained(dlo_planner::ConstrainedDecision::default())
        })
    }
}

/// The tracker's errors: what the simulated plant adds to its observations.
///
/// Each observation draws, in this order and from the scenario's seed: the occlusion
/// (a contiguous run of hidden points), then per point an outlier or Gaussian noise,
/// then the gripper noise. Every field but `std_dev` is optional (default 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation of the Gaussian error on each coordinate of a tracking
    /// point, scene length units.
    pub std_dev: f64,
    /// Probability that a point is a gross outlier instead: the true point displaced
    /// by `outlier_magnitude` in a uniformly random direction. In `[0, 1]`.
    #[serde(default)]
    pub outlier_fraction: f64,
    /// Distance of an outlier from the true point, scene length units.
    #[serde(default)]
    pub outlier_magnitude: f64,
    /// Fraction of the points hidden in each observation, as one contiguous run
    /// along the cable (an occlusion) of `round(missing_fraction N_t)` points. The
    /// run stays where it is for about [`OCCLUSION_FRAMES`] observations, then moves
    /// to a new random place. In `[0, 1)`.
    #[serde(default)]
    pub missing_fraction: f64,
    /// Standard deviation of the error on each observed gripper DOF (scene length
    /// units for translations, degrees for rotations).
    #[serde(default)]
    pub gripper_std_dev: f64,
}

/// A simulated depth camera ([`Scenario::camera`]): a pinhole camera whose rays are
/// cast against the cable's tube, the grippers, the obstacles and the table, and
/// whose segmented cloud of the cable's visible surface goes to the point-cloud
/// tracker. Lengths in scene units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// The camera's optical centre.
    pub eye: [f64; 3],
    /// The point it looks at (the image centre).
    pub target: [f64; 3],
    /// Image width, pixels.
    #[serde(default = "CameraSpec::default_width")]
    pub width: u32,
    /// Image height, pixels.
    #[serde(default = "CameraSpec::default_height")]
    pub height: u32,
    /// Horizontal focal length, pixels (default: a 60° horizontal field of view at
    /// the default width).
    #[serde(default = "CameraSpec::default_focal")]
    pub fx: f64,
    /// Vertical focal length, pixels.
    #[serde(default = "CameraSpec::default_focal")]
    pub fy: f64,
    /// A frame every this many samples; between frames the planner is given the
    /// last frame's tracked shape again, as a slower camera would.
    #[serde(default = "CameraSpec::default_every")]
    pub every: usize,
    /// Stray points (a segmentation that leaks: the table or a peg near the cable),
    /// as a fraction of the cable's points. In `[0, 1]`.
    #[serde(default)]
    pub stray_fraction: f64,
    /// Depth noise along each ray, `σ = depth_noise[0] + depth_noise[1] · depth²`.
    /// The default, `[0, 1.5e-6]`, is a structured-light sensor's 1.5 mm at 1 m in
    /// millimetres.
    #[serde(default = "CameraSpec::default_depth_noise")]
    pub depth_noise: [f64; 2],
    /// Probability that a cable pixel gives no point. In `[0, 1)`.
    #[serde(default)]
    pub dropout: f64,
    /// Scene units per metre (the tracker works in metres). Default 1000: the
    /// shipped scenes are in millimetres.
    #[serde(default = "CameraSpec::default_units_per_metre")]
    pub units_per_metre: f64,
}

impl CameraSpec {
    /// 640 pixels.
    pub const DEFAULT_WIDTH: u32 = 640;
    /// 480 pixels.
    pub const DEFAULT_HEIGHT: u32 = 480;
    /// Largest width or height, pixels.
    pub const MAX_PIXELS_SIDE: u32 = 4096;

    fn default_width() -> u32 {
        Self::DEFAULT_WIDTH
    }
    fn default_height() -> u32 {
        Self::DEFAULT_HEIGHT
    }
    fn default_focal() -> f64 {
        Self::DEFAULT_WIDTH as f64 / 2.0 / 30f64.to_radians().tan()
    }
    fn default_every() -> usize {
        1
    }
    fn default_depth_noise() -> [f64; 2] {
        [0.0, 1.5e-6]
    }
    fn default_units_per_metre() -> f64 {
        1000.0
    }

    /// The camera `dlo run --camera top` puts over a scenario: straight down onto
    /// the middle of the working area, high enough that the area fits the image
    /// with a tenth to spare, every other setting its default. The working area is
    /// the box of the grippers' and the obstacles' positions, widened by half the
    /// cable's length on every side (where a held cable can reach).
    pub fn top_of(s: &Scenario) -> Self {
        let reach = 0.5 * s.cable.length;
        let xy = s
            .grippers
            .iter()
            .map(|g| (g.pose.x, g.pose.y))
            .chain(s.obstacles.iter().map(|o| (o.pose.x, o.pose.y)));
        let mut b = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for (x, y) in xy {
            b = [b[0].min(x), b[1].max(x), b[2].min(y), b[3].max(y)];
        }
        let (cx, cy) = ((b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0);
        let half_x = (b[1] - b[0]) / 2.0 + reach;
        let half_y = (b[3] - b[2]) / 2.0 + reach;
        let mut spec = Self::looking([cx, cy, 0.0], [cx, cy, 0.0]);
        // The distance at which each half-extent fills its half of the image.
        let fit_x = half_x * spec.fx / (spec.width as f64 / 2.0);
        let fit_y = half_y * spec.fy / (spec.height as f64 / 2.0);
        let floor = s.table.as_ref().map_or(0.0, |t| t.height);
        let top = s.grippers.iter().map(|g| g.pose.z).fold(floor, f64::max);
        spec.eye[2] = top + 1.1 * fit_x.max(fit_y);
        spec.target[2] = floor;
        spec
    }

    /// A camera at `eye` looking at `target` with every other setting its default.
    pub fn looking(eye: [f64; 3], target: [f64; 3]) -> Self {
        Self {
            eye,
            target,
            width: Self::DEFAULT_WIDTH,
            height: Self::DEFAULT_HEIGHT,
            fx: Self::default_focal(),
            fy: Self::default_focal(),
            every: 1,
            stray_fraction: 0.0,
            depth_noise: Self::default_depth_noise(),
            dropout: 0.0,
            units_per_metre: Self::default_units_per_metre(),
        }
    }
}

/// Mean number of observations an occlusion stays in place
/// ([`NoiseSpec::missing_fraction`]).
pub const OCCLUSION_FRAMES: u32 = 200;

/// Simulator settings.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulatorSpec {
    /// Gripper-to-obstacle clearance below which a gripper pose is refused.
    #[serde(default)]
    pub gripper_clearance: Option<f64>,
    /// What happens to a commanded move that would put a gripper (or the cable end it
    /// clamps) into an obstacle: `false` (the default) refuses it and the run fails
    /// with the collision, as a robot's controller would; `true` drops the part of the
    /// motion into the obstacle (the gripper slides along it) and executes the rest.
    /// Either way the move counts in `summary.json`'s `gripper_corrections`.
    #[serde(default)]
    pub slide_along_obstacles: bool,
    /// Smallest distance between two grippers' clamp points; a pose closer than this
    /// is refused, and the obstacle constraints keep it. Default: 4 cable radii.
    #[serde(default)]
    pub gripper_separation: Option<f64>,
    /// Tracking points whose gap to an obstacle (not the table or another half-space)
    /// is below this are reported to the planner with their gap and normal, for the
    /// constrained decision. Default: 2 cable radii.
    #[serde(default)]
    pub constraint_distance: Option<f64>,
}
