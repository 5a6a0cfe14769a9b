//! Running a scenario: teach the goals in the simulator, reset it, and drive the
//! planner over the simulated plant, recording everything.

use std::path::Path;
use std::time::Instant;

use dlo_jacobian::DofScales;
use dlo_planner::{
    DofLimit, Excitation, Goal, GoalTest, ObstacleId, Planner, PlannerConfig, ShapeFilterConfig,
    StallConfig, StepSizes,
};

use crate::error::ScenarioError;
use crate::load::LoadedScenario;
use crate::output::{read_points_csv, write_points_csv};
use crate::record::{RunRecord, Summary};
use crate::route::{self, RunGoals};
use crate::sim::Simulation;
use crate::spec::{
    EndSpec, EstimatorSpec, GoalsSpec, IntermediateGoals, NoiseSpec, PriorSpec, Scenario,
};
use crate::view::SceneView;

mod closed_loop;

use closed_loop::ClosedLoop;

/// Overrides of a scenario's settings for one run (the ablation grid uses them).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunOptions {
    /// Window capacity n_max.
    pub n_max: Option<usize>,
    /// Re-fit interval t_max.
    pub t_max: Option<usize>,
    /// The estimator.
    pub estimator: Option<EstimatorSpec>,
    /// Seed of the run's random sources.
    pub seed: Option<u64>,
    /// Total sample budget.
    pub max_samples_total: Option<usize>,
    /// Whether a zero step fits the model again before the run fails.
    pub refit_on_zero_step: Option<bool>,
    /// The tracker's errors, in place of the scenario's `noise`.
    pub noise: Option<NoiseSpec>,
    /// How decisions are bounded (`PlannerSpec::decision`).
    pub decision: Option<dlo_planner::DecisionRule>,
    /// How long the sample window is (`PlannerSpec::window`).
    pub window: Option<dlo_planner::WindowRule>,
    /// A prior model, in place of the scenario's (`PlannerSpec::prior`).
    pub prior: Option<PriorSpec>,
    /// Skip the scenario's initial motions (needs a prior).
    pub skip_initial_motions: bool,
    /// When the goal is tested (`PlannerSpec::goal_test`).
    pub goal_test: Option<dlo_planner::GoalTest>,
    /// The travel window (`PlannerSpec::travel`).
    pub travel: Option<crate::spec::TravelSpec>,
    /// The recovery from false fixed points (`PlannerSpec::recovery`).
    pub recovery: Option<crate::spec::RecoverySpec>,
    /// The depth camera, in place of the scenario's `camera`.
    pub camera: Option<CameraChoice>,
    /// The table's Coulomb friction coefficient, in place of `table.friction`.
    pub friction: Option<f64>,
}

/// A run's depth camera, in place of the scenario's ([`RunOptions::camera`]).
#[derive(Debug, Clone, PartialEq)]
pub enum CameraChoice {
    /// [`CameraSpec::top_of`](crate::spec::CameraSpec::top_of) the scenario.
    Top,
    /// No camera: the scenario's `noise` model, or the truth.
    Off,
    /// This camera.
    Spec(crate::spec::CameraSpec),
}

impl RunOptions {
    /// The sample counts' rules, as a scenario file's (`docs/scenario-format.md`,
    /// "Limits"): each at least 1 and at most [`MAX_SAMPLES`](crate::limits::MAX_SAMPLES).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        for (field, value) in [
            ("n_max", self.n_max),
            ("t_max", self.t_max),
            ("max_samples_total", self.max_samples_total),
        ] {
            if let Some(v) = value
                && !(1..=crate::limits::MAX_SAMPLES).contains(&v)
            {
                return Err(ScenarioError::Invalid {
                    field: field.into(),
                    value: v.to_string(),
                    rule: format!("must be in 1..={}", crate::limits::MAX_SAMPLES),
                });
            }
        }
        Ok(())
    }
}

/// Where a run is, reported to the caller's progress callback.
#[derive(Debug, Clone)]
pub struct Progress {
    /// `teaching`, `planning` (the search for intermediate goals), `initial motions`,
    /// `tracking`, `done` or `failed`.
    pub phase: &'static str,
    /// 1-based goal index (0 before tracking starts).
    pub goal: usize,
    /// Number of goals.
    pub goals: usize,
    /// MSE to the current goal.
    pub mse: f64,
    /// Samples so far (while `planning`: the segments the search simulated).
    pub samples: usize,
    /// The total sample budget (while `planning`: the search's segment budget).
    pub budget: usize,
}

/// The shape estimate's `goal_confidence` when the goal is tested after every sample
/// and the scenario gives no `shape_filter`: two standard errors, not the planner's
/// one, since a goal then gets hundreds of tests and at one the lowest of them let
/// Task B through at true MSEs above its threshold (seeds 7 and 9 of 10 at 0.5 mm).
pub const EVERY_SAMPLE_GOAL_CONFIDENCE: f64 = 2.0;

/// How often (in samples) the progress callback is called.
const PROGRESS_EVERY: usize = 200;

/// The static equilibrium of a scenario's initial grippers.
#[derive(Debug, Clone)]
pub struct Equilibrium {
    /// Node positions.
    pub nodes: Vec<[f64; 3]>,
    /// Tracking points.
    pub tracking: Vec<[f64; 3]>,
    /// Newton iterations the solve took.
    pub iterations: usize,
    /// Smallest gap to any obstacle (`+inf` without obstacles).
    pub min_gap: f64,
}

impl Equilibrium {
    /// Writes `nodes.csv` and `tracking.csv` (columns x, y, z) into `dir`.
    ///
    /// # Errors
    /// [`ScenarioError::Output`].
    pub fn write(&self, dir: &Path) -> Result<(), ScenarioError> {
        write_points_csv(&dir.join("nodes.csv"), &self.nodes)?;
        write_points_csv(&dir.join("tracking.csv"), &self.tracking)
    }
}

/// Solves the static equilibrium of the scenario's initial grippers.
///
/// # Errors
/// [`ScenarioError::Scene`] if the simulator refuses the scene.
pub fn equilibrium(loaded: &LoadedScenario) -> Result<Equilibrium, ScenarioError> {
    let sim = Simulation::new(&loaded.scenario, loaded.scenario.seed)?;
    Ok(Equilibrium {
        nodes: sim.rod().nodes().iter().map(|p| [p.x, p.y, p.z]).collect(),
        tracking: sim.tracking(),
        iterations: sim.last_iterations(),
        min_gap: sim.min_gap(),
    })
}

/// Validates a scenario beyond its file: builds the simulator (the initial
/// equilibrium) and the planner configuration, without teaching or running. Returns a
/// short description.
///
/// # Errors
/// Whatever stops the run from starting.
pub fn check(loaded: &LoadedScenario) -> Result<String, ScenarioError> {
    let s = &loaded.scenario;
    let sim = Simulation::new(s, s.seed)?;
    let plural = |n: usize| if n == 1 { "" } else { "s" };
    let mut goals = match &s.goals {
        GoalsSpec::Taught { waypoints, .. } => {
            format!("{} taught goal{}", waypoints.len(), plural(waypoints.len()))
        }
        GoalsSpec::Csv { files, .. } => {
            for f in files {
                read_points_csv(&resolve(loaded, f), s.tracking_points)?;
            }
            format!("{} goal{} from CSV", files.len(), plural(files.len()))
        }
    };
    if let IntermediateGoals::Auto(a) = &s.planner.intermediate_goals {
        goals.push_str(&format!(
            " and the goals on the way found by a search (beam {}, at most {} moves)",
            a.beam_width, a.max_expansions
        ));
    }
    // The planner validates its configuration on creation.
    let dummy_goals = RunGoals::given(
        vec![vec![[0.0; 3]; s.tracking_points]; goal_count(s)],
        s.goals.thresholds(),
    );
    planner_for(s, &sim, &dummy_goals, &RunOptions::default())?;
    Ok(format!(
        "{}: {}\ncable {} mm, {} nodes, N_t = {}, {} actuated DOF ({}), {} obstacles, {}, \
         {} estimator, n_max {}, t_max {}; initial equilibrium in {} Newton iterations",
        s.name,
        s.description,
        s.cable.length,
        s.cable.nodes,
        s.tracking_points,
        sim.m(),
        sim.dof_names().join(", "),
        s.obstacles.len(),
        goals,
        s.planner.estimator.name(),
        s.planner.n_max_or_default(),
        s.planner.t_max_or_default(),
        sim.last_iterations()
    ))
}

fn goal_count(s: &Scenario) -> usize {
    match &s.goals {
        GoalsSpec::Taught { waypoints, .. } => waypoints.len(),
        GoalsSpec::Csv { files, .. } => files.len(),
    }
}

/// The files a run writes into its output folder, besides `goals/goal_K.csv`.
pub const OUTPUT_FILES: [&str; 9] = [
    "trace.csv",
    "summary.json",
    "cable.csv",
    "grippers.csv",
    "tracked.csv",
    "cloud.csv",
    "mse.svg",
    "shapes.svg",
    "animation.gif",
];

/// Makes `dir` ready for the results of `loaded`'s run, before the run: creates it
/// and checks it is writable ([`prepare_dir`](crate::output::prepare_dir)), and
/// checks that no file the run writes there, nor any of `also` (a recording's
/// path, say), is a file the scenario reads (the scenario file, its goal CSVs). An
/// input file is never overwritten.
///
/// # Errors
/// [`ScenarioError::Output`] naming the folder or the input file.
pub fn prepare_out_dir(
    loaded: &LoadedScenario,
    dir: &Path,
    also: &[&Path],
) -> Result<(), ScenarioError> {
    crate::output::prepare_dir(dir)?;
    let canonical = |p: &Path| std::fs::canonicalize(p).ok();
    let inputs: Vec<(std::path::PathBuf, std::path::PathBuf)> = input_files(loaded)
        .into_iter()
        .filter_map(|p| canonical(&p).map(|c| (p, c)))
        .collect();
    let goals_dir = canonical(&dir.join("goals"));
    let dir = canonical(dir);
    for (given, input) in &inputs {
        let written = OUTPUT_FILES
            .iter()
            .any(|f| dir.as_ref().is_some_and(|d| *input == d.join(f)))
            || also.iter().any(|p| canonical(p).as_ref() == Some(input))
            || (input.parent() == goals_dir.as_deref() && is_goal_file_name(input));
        if written {
            return Err(ScenarioError::Output {
                path: given.display().to_string(),
                detail: "the scenario reads this file and the run would write over it: \
                         choose another output folder (--out)"
                    .into(),
            });
        }
    }
    Ok(())
}

/// Whether `path` is named `goal_K.csv` (a file the run writes or removes in
/// `goals/`).
fn is_goal_file_name(path: &Path) -> bool {
    path.file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_prefix("goal_"))
        .and_then(|rest| rest.strip_suffix(".csv"))
        .is_some_and(|k| k.parse::<usize>().is_ok())
}

/// The files `loaded` reads: the scenario file (unless built in) and its goal CSVs.
fn input_files(loaded: &LoadedScenario) -> Vec<std::path::PathBuf> {
    let mut files = Vec::new();
    if !loaded.origin.starts_with("builtin:") {
        files.push(std::path::PathBuf::from(&loaded.origin));
    }
    if let GoalsSpec::Csv { files: goals, .. } = &loaded.scenario.goals {
        files.extend(goals.iter().map(|f| resolve(loaded, f)));
    }
    files
}

fn resolve(loaded: &LoadedScenario, file: &str) -> std::path::PathBuf {
    match &loaded.base_dir {
        Some(dir) => dir.join(file),
        None => std::path::PathBuf::from(file),
    }
}

/// Converts a file waypoint (degrees for rotations) to a configuration (radians).
pub(crate) fn to_internal(values: &[f64], rotations: &[bool]) -> Vec<f64> {
    values
        .iter()
        .zip(rotations)
        .map(|(v, rot)| if *rot { v.to_radians() } else { *v })
        .collect()
}

/// Teaches the goals: drives the simulator from its current (initial) state through
/// the waypoints in small increments and records the tracking points at each.
///
/// # Errors
/// [`ScenarioError::Teach`] naming the goal whose waypoint the simulator refused.
pub fn teach(
    loaded: &LoadedScenario,
    initial: &Simulation,
) -> Result<Vec<Vec<[f64; 3]>>, ScenarioError> {
    let s = &loaded.scenario;
    match &s.goals {
        GoalsSpec::Csv { files, .. } => files
            .iter()
            .map(|f| read_points_csv(&resolve(loaded, f), s.tracking_points))
            .collect(),
        GoalsSpec::Taught {
            waypoints,
            step,
            step_deg,
            ..
        } => {
            let mut sim = initial.clone();
            let rotations = sim.rotation_dofs();
            let step_rad = step_deg.to_radians();
            let mut goals = Vec::with_capacity(waypoints.len());
            for (i, wp) in waypoints.iter().enumerate() {
                let target = to_internal(wp, &rotations);
                let from = sim.r();
                let steps: Vec<f64> = rotations
                    .iter()
                    .map(|rot| if *rot { step_rad } else { *step })
                    .collect();
                let count = crate::limits::increments(&from, &target, &steps);
                if count > crate::limits::MAX_TEACH_INCREMENTS {
                    return Err(ScenarioError::Teach {
                        goal: i + 1,
                        waypoint: wp.clone(),
                        reason: format!(
                            "{count:e} increments of goals.step; the limit is {}",
                            crate::limits::MAX_TEACH_INCREMENTS
                        ),
                    });
                }
                sim.walk_to(&target, &steps)
                    .map_err(|e| ScenarioError::Teach {
                        goal: i + 1,
                        waypoint: wp.clone(),
                        reason: e.to_string(),
                    })?;
                goals.push(sim.tracking());
            }
            Ok(goals)
        }
    }
}

/// The planner for a scenario, with its goals.
/// With a camera, the tracking error the planner's goal test allows for, in cable
/// radii: the point-cloud tracker's node RMS on the shipped tasks is 0.1 to 0.3
/// radii (docs/results.md, "Point clouds").
pub const CAMERA_MARGIN_RADII: f64 = 0.2;

/// The threshold the planner tests on a tracked shape so that the true shape meets
/// `eps` when the tracking error is at most `e` (an RMS over the points): by the
/// triangle inequality `√MSE_true <= √MSE_tracked + e`, so `(√eps - e)²`; at least
/// a quarter of `eps`, for thresholds of the tracking error's size.
pub fn tracked_threshold(eps: f64, e: f64) -> f64 {
    (eps.sqrt() - e).max(0.5 * eps.sqrt()).powi(2)
}

fn planner_for(
    s: &Scenario,
    sim: &Simulation,
    goals: &RunGoals,
    opts: &RunOptions,
) -> Result<Planner, ScenarioError> {
    let p = &s.planner;
    let rotations = sim.rotation_dofs();
    let margin = s
        .camera
        .as_ref()
        .map(|_| CAMERA_MARGIN_RADII * s.cable.radius);
    let goals: Vec<Goal> = goals
        .shapes
        .iter()
        .zip(&goals.thresholds)
        .map(|(g, eps)| {
            let eps = margin.map_or(*eps, |e| tracked_threshold(*eps, e));
            Goal::new(g.iter().flatten().copied().collect::<Vec<f64>>(), eps)
        })
        .collect();
    let motions = if opts.skip_initial_motions {
        &[][..]
    } else {
        &s.initial_motions[..]
    };
    let prior_spec = opts.prior.or(p.prior);
    if motions.is_empty() && prior_spec.is_none() {
        return Err(ScenarioError::Invalid {
            field: "initial_motions".into(),
            value: "[]".into(),
            rule: "the first fit needs samples: give an initial motion, or a model that \
                   needs none (planner.prior: DiminishingRigidity(), or dlo run --prior)"
                .into(),
        });
    }
    let paths: Vec<Vec<Vec<f64>>> = motions
        .iter()
        .map(|path| {
            path.waypoints
                .iter()
                .map(|w| to_internal(w, &rotations))
                .collect()
        })
        .collect();
    let steps = StepSizes {
        step_bound: p.step_bound,
        sample_increment: p.sample_increment,
    };
    let mut config = PlannerConfig::new(goals, paths, steps);
    config.n_max = opts.n_max.unwrap_or(p.n_max_or_default());
    config.t_max = opts.t_max.unwrap_or(p.t_max_or_default());
    if let Some(travel) = opts.travel.or(p.travel) {
        config.travel = travel.rule();
    }
    if let Some(recovery) = opts.recovery.or(p.recovery) {
        config.recovery = recovery.rule();
    }
    if let Some(zero) = p.zero_step {
        config.zero_step = zero;
    }
    if let Some(b) = opts.refit_on_zero_step.or(p.refit_on_zero_step) {
        config.refit_on_zero_step = b;
    }
    config.decision = opts.decision.clone().unwrap_or_else(|| p.decision_rule());
    config.window = opts.window.or(p.window).unwrap_or_default();
    config.prior = prior_spec.map(|spec| prior_for(s, &spec));
    config.min_step = p.min_step;
    config.goal_test = opts.goal_test.unwrap_or_else(|| p.goal_test_rule());
    let scales = match &p.dof_scales {
        Some(v) => Some(DofScales::new(to_internal(v, &rotations)).map_err(|e| {
            ScenarioError::Invalid {
                field: "planner.dof_scales".into(),
                value: format!("{v:?}"),
                rule: e.to_string(),
            }
        })?),
        None => None,
    };
    config.dof_scales = scales.clone();
    config.excitation = p
        .excitation
        .as_ref()
        .map(|a| Excitation::new(to_internal(a, &rotations)));
    let limits = dof_limits(s);
    if limits.iter().any(Option::is_some) {
        config.limits = limits;
    }
    config.forbidden = forbidden_obstacles(s);
    if let Some(b) = p.max_samples_per_goal {
        config.max_samples_per_goal = b;
    }
    if let Some(b) = opts.max_samples_total.or(p.max_samples_total) {
        config.max_samples_total = b;
    }
    config.shape_filter = p
        .shape_filter
        .unwrap_or_else(|| default_shape_filter(observation_std(s, opts), config.goal_test));
    if let Some(w) = p.stall_window {
        config.stall = Some(StallConfig {
            window: w,
            ..StallConfig::default()
        });
    }
    let spec = opts.estimator.as_ref().unwrap_or(&p.estimator);
    let estimator = estimator_for(spec, scales, sim)?;
    Planner::new(config, estimator).map_err(planner_error)
}

/// The planner's refusal of a configuration, with the field named as the scenario's
/// (`planner.window.keep`), not the scenario's name as the value.
fn planner_error(e: dlo_planner::ConfigError) -> ScenarioError {
    match e {
        dlo_planner::ConfigError::InvalidParameter { field, value, rule } => {
            ScenarioError::Invalid {
                field: format!("planner.{field}"),
                value,
                rule: rule.into(),
            }
        }
        other => ScenarioError::Invalid {
            field: "planner".into(),
            value: String::new(),
            rule: other.to_string(),
        },
    }
}

/// The per-coordinate error of the planner's observations: the tracker model's
/// `noise`, or none. With a camera it is none as well: the point-cloud tracker's
/// errors are smooth along the chain, not the independent errors the shape filter
/// models (measured: a filter tuned to them held Tasks B and C above their
/// thresholds, docs/tracking.md).
fn observation_std(s: &Scenario, opts: &RunOptions) -> f64 {
    opts.noise.or(s.noise).map_or(0.0, |n| n.std_dev)
}

/// The shape estimate of a scenario that gives none: the observations' error
/// ([`observation_std`]) as its measurement error, and two standard errors in the
/// goal test when it runs after every sample ([`EVERY_SAMPLE_GOAL_CONFIDENCE`]).
fn default_shape_filter(std: f64, goal_test: GoalTest) -> ShapeFilterConfig {
    let filter = ShapeFilterConfig::for_tracker(std);
    match goal_test {
        GoalTest::EverySample => ShapeFilterConfig {
            goal_confidence: EVERY_SAMPLE_GOAL_CONFIDENCE,
            ..filter
        },
        GoalTest::Decisions => filter,
    }
}

/// The limits of every actuated DOF, in `r`'s order (rotations in radians).
pub(crate) fn dof_limits(s: &Scenario) -> Vec<Option<DofLimit>> {
    s.grippers
        .iter()
        .flat_map(|g| {
            g.actuated.iter().map(|d| {
                g.limits.iter().find(|l| l.dof == *d).map(|l| {
                    if d.is_rotation() {
                        DofLimit::new(l.min.to_radians(), l.max.to_radians())
                    } else {
                        DofLimit::new(l.min, l.max)
                    }
                })
            })
        })
        .collect()
}

/// The name the scenario gives obstacle `id` of the simulator's contact set (the
/// table first): `the table`, or the obstacle's `name` in backquotes.
fn obstacle_name(s: &Scenario, id: ObstacleId) -> Option<String> {
    let offset = usize::from(s.table.is_some());
    match id.0.checked_sub(offset) {
        None => Some("the table".to_owned()),
        Some(k) => s.obstacles.get(k).map(|o| format!("`{}`", o.name)),
    }
}

/// A planner failure as `summary.json` says it: the planner's message, with an
/// obstacle named as the scenario names it instead of by the planner's number.
fn failure_message(s: &Scenario, failure: &dlo_planner::Failure) -> String {
    let message = failure.to_string();
    match failure {
        dlo_planner::Failure::ForbiddenContact { obstacle, .. } => {
            match obstacle_name(s, *obstacle) {
                // The planner writes `obstacle #k`; the user wrote a name.
                Some(name) => message.replacen(&format!("obstacle {obstacle}"), &name, 1),
                None => message,
            }
        }
        _ => message,
    }
}

/// The obstacles the cable must not touch, by their ids: indices in the simulator's
/// contact set, the table first.
fn forbidden_obstacles(s: &Scenario) -> Vec<ObstacleId> {
    let table = s.table.iter().map(|t| t.forbidden);
    table
        .chain(s.obstacles.iter().map(|o| o.forbidden))
        .enumerate()
        .filter(|&(_, forbidden)| forbidden)
        .map(|(id, _)| ObstacleId(id))
        .collect()
}

/// The estimator `spec` for the simulation's dimensions; it takes the planner's DOF
/// `scales` unless it has its own.
fn estimator_for(
    spec: &EstimatorSpec,
    scales: Option<DofScales>,
    sim: &Simulation,
) -> Result<Box<dyn dlo_jacobian::Estimator>, ScenarioError> {
    let mut config = spec.to_config();
    if let Some(scales) = scales {
        config.scales_mut().get_or_insert(scales);
    }
    config
        .build(sim.m(), 3 * sim.n_t())
        .map_err(|e| ScenarioError::Invalid {
            field: "planner.estimator".into(),
            value: spec.name().into(),
            rule: e.to_string(),
        })
}

/// The planner's prior for `spec` on the scenario's cable: the tracking points
/// uniformly spaced from arc length 0 to `L`, each gripper holding its end of the
/// cable, each actuated DOF a translation along or a rotation about its world axis.
fn prior_for(s: &Scenario, spec: &PriorSpec) -> dlo_planner::Prior {
    let PriorSpec::DiminishingRigidity(r) = *spec;
    let length = s.cable.length;
    let n_t = s.tracking_points;
    let point_arc_lengths = (0..n_t)
        .map(|i| {
            if n_t > 1 {
                length * i as f64 / (n_t - 1) as f64
            } else {
                0.0
            }
        })
        .collect();
    let mut grasps = Vec::new();
    let mut dofs = Vec::new();
    for (g, gripper) in s.grippers.iter().enumerate() {
        grasps.push(match gripper.end {
            EndSpec::Start => 0.0,
            EndSpec::End => length,
        });
        for d in &gripper.actuated {
            let mut axis = [0.0; 3];
            axis[d.index() % 3] = 1.0;
            dofs.push(if d.is_rotation() {
                dlo_planner::DofMotion::Rotation { gripper: g, axis }
            } else {
                dlo_planner::DofMotion::Translation { gripper: g, axis }
            });
        }
    }
    dlo_planner::Prior {
        model: dlo_planner::DiminishingRigidity {
            translation: r.translation / length,
            rotation: r.rotation / length,
        },
        geometry: dlo_planner::CableGeometry {
            point_arc_lengths,
            grasps,
            dofs,
        },
        usage: r.usage,
    }
}

/// Runs a scenario end to end: builds the simulator, teaches the goals, resets the
/// simulator to the initial cable and drives the planner over it.
///
/// A failed task is not an error: it is a record with `summary.success == false`
/// and the reason in `summary.failure`.
///
/// # Errors
/// Bad input: the scene, a goal that cannot be taught, an invalid planner setting.
pub fn run(
    loaded: &LoadedScenario,
    opts: &RunOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunRecord, ScenarioError> {
    opts.validate()?;
    let s = with_noise(&loaded.scenario, opts.noise)?;
    let s = with_camera(&s, opts.camera.as_ref())?;
    let s = with_table_friction(&s, opts.friction)?;
    let s = &*s;
    let seed = opts.seed.unwrap_or(s.seed);
    let initial = Simulation::new(s, seed)?;
    progress(Progress {
        phase: "teaching",
        goal: 0,
        goals: goal_count(s),
        mse: f64::NAN,
        samples: 0,
        budget: 1,
    });
    let teach_start = Instant::now();
    let taught = teach(loaded, &initial)?;
    let teach_seconds = teach_start.elapsed().as_secs_f64();
    let goals = run_goals(s, &initial, taught, progress)?;

    let mut sim = initial.clone();
    let mut planner = planner_for(s, &sim, &goals, opts)?;
    let settings = Settings::of(planner.config());
    let start = Instant::now();
    let n_goals = goals.shapes.len();
    let mut seen = ClosedLoop::new(&goals.shapes, n_goals).drive(&mut planner, &mut sim, progress);
    let wall_seconds = start.elapsed().as_secs_f64();
    let failure = planner.failure().map(|f| failure_message(s, f));
    let trace = planner.into_trace();
    seen.finish(&trace, &sim);
    let goal_summaries =
        RunRecord::goal_summaries(&trace, &seen.achieved_true_mse, &goals.thresholds);
    let summary = Summary {
        scenario: s.name.clone(),
        success: failure.is_none() && trace.is_done() && goal_summaries.iter().all(|g| g.reached),
        goals: goal_summaries,
        observations: seen.observations,
        hidden_points: seen.hidden_points,
        rejected_points: trace.samples.iter().map(|x| x.rejected).sum(),
        noise: s.noise,
        total_samples: trace.samples.len(),
        initial_samples: trace
            .samples
            .iter()
            .filter(|x| matches!(x.stage, dlo_planner::Stage::InitialMotion { .. }))
            .count(),
        mse_after_initial_motions: trace.mse_after_initial_motion(),
        refits: trace.counts.refits,
        failure,
        wall_seconds,
        teach_seconds,
        max_penetration: seen.max_penetration.max(0.0),
        min_gap: seen.min_gap,
        estimator: trace.estimator.clone(),
        n_max: trace.n_max,
        t_max: trace.t_max,
        seed,
        refit_on_zero_step: settings.refit_on_zero_step,
        gripper_corrections: sim.gripper_corrections(),
        decision: settings.decision.into(),
        window: settings.window.into(),
        prior: settings.prior.into(),
        planning: goals.planning,
        window_cuts: trace.counts.window_cuts,
        recoveries: trace.counts.probes,
        tracking: sim.tracking_summary(),
    };
    Ok(RunRecord {
        summary,
        dof_names: sim.dof_names(),
        initial: initial.tracking(),
        goals: goals.shapes,
        achieved: seen.achieved,
        scene: SceneView::of(s),
        snapshots: seen.snapshots,
        sim: seen.sims,
        trace,
    })
}

/// The goals the run tracks: the scenario's `taught` goals, with the intermediate
/// goals the search finds in the twin if the scenario asks for them.
fn run_goals(
    s: &Scenario,
    initial: &Simulation,
    taught: Vec<Vec<[f64; 3]>>,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunGoals, ScenarioError> {
    let thresholds = s.goals.thresholds();
    let IntermediateGoals::Auto(auto) = &s.planner.intermediate_goals else {
        return Ok(RunGoals::given(taught, thresholds));
    };
    let goals = taught.len();
    let mut report = |goal: usize, spent: usize, best: f64| {
        progress(Progress {
            phase: "planning",
            goal,
            goals,
            mse: best,
            samples: spent,
            budget: auto.max_expansions,
        });
    };
    route::plan(s, auto, initial, taught, thresholds, &mut report)
}

/// The scenario with the tracker's errors `noise` in place of its own, if given
/// (checked first).
fn with_noise(
    scenario: &Scenario,
    noise: Option<NoiseSpec>,
) -> Result<std::borrow::Cow<'_, Scenario>, ScenarioError> {
    let Some(noise) = noise else {
        return Ok(std::borrow::Cow::Borrowed(scenario));
    };
    crate::load::validate_noise(&noise)?;
    Ok(std::borrow::Cow::Owned(Scenario {
        noise: Some(noise),
        ..scenario.clone()
    }))
}

/// `scenario` with the table's friction `mu` in place of its own, checked.
fn with_table_friction(
    scenario: &Scenario,
    mu: Option<f64>,
) -> Result<std::borrow::Cow<'_, Scenario>, ScenarioError> {
    let Some(mu) = mu else {
        return Ok(std::borrow::Cow::Borrowed(scenario));
    };
    crate::load::validate_friction("friction", mu)?;
    let Some(table) = &scenario.table else {
        return Err(ScenarioError::Invalid {
            field: "friction".into(),
            value: mu.to_string(),
            rule: "the scenario has no table to give it to".into(),
        });
    };
    let table = crate::spec::TableSpec {
        friction: mu,
        ..*table
    };
    Ok(std::borrow::Cow::Owned(Scenario {
        table: Some(table),
        ..scenario.clone()
    }))
}

/// `scenario` with the camera `choice` in place of its own, checked.
fn with_camera<'a>(
    scenario: &'a Scenario,
    choice: Option<&CameraChoice>,
) -> Result<std::borrow::Cow<'a, Scenario>, ScenarioError> {
    let camera = match choice {
        None => return Ok(std::borrow::Cow::Borrowed(scenario)),
        Some(CameraChoice::Off) => None,
        Some(CameraChoice::Top) => Some(crate::spec::CameraSpec::top_of(scenario)),
        Some(CameraChoice::Spec(c)) => Some(c.clone()),
    };
    let s = Scenario {
        camera,
        ..scenario.clone()
    };
    crate::load::validate_camera(&s)?;
    Ok(std::borrow::Cow::Owned(s))
}

/// The planner settings `summary.json` names.
struct Settings {
    decision: &'static str,
    window: &'static str,
    prior: &'static str,
    refit_on_zero_step: bool,
}

impl Settings {
    fn of(config: &PlannerConfig) -> Self {
        Self {
            decision: match config.decision {
                dlo_planner::DecisionRule::Unconstrained => "unconstrained",
                dlo_planner::DecisionRule::Constrained(_) => "constrained",
            },
            window: match config.window {
                dlo_planner::WindowRule::Fixed => "fixed",
                dlo_planner::WindowRule::Adaptive(_) => "adaptive",
            },
            prior: match config.prior.as_ref().map(|p| p.usage) {
                None => "none",
                Some(dlo_planner::PriorUse::Start) => "start",
                Some(dlo_planner::PriorUse::Regularised(_)) => "regularised",
                Some(dlo_planner::PriorUse::Alone) => "alone",
            },
            refit_on_zero_step: config.refit_on_zero_step,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_forbidden_contact_names_the_obstacle_as_the_scenario_does() {
        let text = include_str!("../../../scenarios/task_b.ron");
        let s = crate::parse(text, "task-b").unwrap();
        assert!(s.table.is_some());
        let touched = |id| dlo_planner::Failure::ForbiddenContact {
            obstacle: ObstacleId(id),
            goal: Some(1),
            samples: 7,
            mse: 1.0,
        };
        let peg = failure_message(&s, &touched(1));
        assert!(
            peg.starts_with("forbidden contact with `peg` (goal 2"),
            "{peg}"
        );
        let table = failure_message(&s, &touched(0));
        assert!(
            table.starts_with("forbidden contact with the table ("),
            "{table}"
        );
        // An id the scenario does not know keeps the planner's number.
        assert!(failure_message(&s, &touched(9)).contains("obstacle #9"));
    }
}
