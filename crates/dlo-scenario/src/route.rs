//! Automatic intermediate goals (`PlannerSpec::intermediate_goals: Auto(..)`): before
//! the closed loop starts, a search in the scenario's own simulator (the digital
//! twin) finds gripper waypoints that carry the cable from its shape after the
//! initial motions to each of the scenario's goals in turn, and the cable shapes
//! along the way become goals in between. The unchanged closed-loop planner then
//! follows them on the plant, which may differ from the twin (noise, another cable).
//!
//! The search is a beam search ([`search`]): each configuration kept is expanded by
//! moving one actuated DOF by `±step`, simulated quasi-statically in small
//! increments; the children are ranked by their MSE to the goal plus the winding
//! error about each obstacle ([`winding`]), and the `beam_width` cheapest whose
//! configuration was not kept before are kept. It stops when a child is within the hand-off MSE of the goal; the
//! closed loop does the rest. Children are simulated in parallel (rayon) and ranked
//! in a fixed order, so the result is the same with any thread count.

mod search;
mod winding;

use std::time::Instant;

use dlo_planner::mse;
use serde::{Deserialize, Serialize};

use crate::error::ScenarioError;
use crate::sim::Simulation;
use crate::spec::{AutoGoals, Scenario};
use search::{SearchSpace, Target, Way};

/// A gripper configuration (the simulator's units) and the twin's tracking points
/// there.
type Sample = (Vec<f64>, Vec<[f64; 3]>);

/// A goal the search generated, as `summary.json` lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneratedGoal {
    /// 1-based index among the run's goals.
    pub goal: usize,
    /// 1-based index of the scenario's goal it leads to.
    pub leads_to: usize,
    /// The twin's gripper configuration where its shape was taken (one value per
    /// actuated DOF, degrees for angles).
    pub waypoint: Vec<f64>,
    /// Its MSE threshold.
    pub threshold: f64,
    /// The twin's MSE from this shape to the scenario's goal it leads to.
    pub mse_to_goal: f64,
}

/// The way the search found to one of the scenario's goals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedWay {
    /// 1-based index of the scenario's goal.
    pub goal: usize,
    /// Segments on the way (each a move of one DOF by one step).
    pub segments: usize,
    /// The twin's MSE to the goal at the way's end.
    pub final_mse: f64,
}

/// What the search did (`summary.json`'s `planning`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Planning {
    /// The goals it generated, in the run's order.
    pub generated: Vec<GeneratedGoal>,
    /// One way per scenario goal.
    pub ways: Vec<PlannedWay>,
    /// Segments simulated in all.
    pub expansions: usize,
    /// Wall time of the search, seconds.
    pub seconds: f64,
}

/// The goals a run tracks, the generated ones among the scenario's.
#[derive(Debug, Clone)]
pub(crate) struct RunGoals {
    /// Each goal's tracking points, in the order the planner tracks them.
    pub shapes: Vec<Vec<[f64; 3]>>,
    /// Each goal's MSE threshold.
    pub thresholds: Vec<f64>,
    /// What the search did (`None` without `Auto`).
    pub planning: Option<Planning>,
}

impl RunGoals {
    /// The scenario's goals alone.
    pub(crate) fn given(shapes: Vec<Vec<[f64; 3]>>, thresholds: &[f64]) -> Self {
        Self {
            shapes,
            thresholds: thresholds.to_vec(),
            planning: None,
        }
    }
}

/// The scenario's goals `targets` (with their `thresholds`) with the goals the search
/// finds before each. `initial` is the twin at the initial equilibrium; the search
/// starts after the scenario's initial motions. `progress` is called with the
/// scenario goal (1-based), the segments simulated and the best MSE so far.
///
/// # Errors
/// [`ScenarioError::NoWay`] naming the goal no way was found to, with the best MSE
/// reached; [`ScenarioError::Scene`] if the twin refuses an initial motion.
pub(crate) fn plan(
    s: &Scenario,
    opts: &AutoGoals,
    initial: &Simulation,
    targets: Vec<Vec<[f64; 3]>>,
    thresholds: &[f64],
    progress: &mut dyn FnMut(usize, usize, f64),
) -> Result<RunGoals, ScenarioError> {
    let start = Instant::now();
    let mut twin = after_initial_motions(s, opts, initial)?;
    let space = SearchSpace::new(
        &twin,
        opts,
        crate::run::dof_limits(s),
        obstacle_axes(s),
        s.cable.length,
    );
    let mut goals = RunGoals::given(Vec::new(), &[]);
    let mut planning = Planning {
        generated: Vec::new(),
        ways: Vec::new(),
        expansions: 0,
        seconds: 0.0,
    };
    for (k, (target, &eps)) in targets.into_iter().zip(thresholds).enumerate() {
        let aim = Target {
            shape: &target,
            reach: opts.handoff.max(eps),
        };
        let mut report = |spent: usize, best: f64| progress(k + 1, spent, best);
        let way = search::search(
            &space,
            opts,
            &twin,
            &aim,
            &mut planning.expansions,
            &mut report,
        )
        .map_err(|e| ScenarioError::NoWay {
            goal: k + 1,
            best_mse: e.best_mse,
            expansions: e.expansions,
            reason: if e.budget_spent {
                format!("the budget of {} segments is spent", opts.max_expansions)
            } else {
                format!("no configuration within {} segments", opts.max_segments)
            },
        })?;
        tracing::info!(
            goal = k + 1,
            segments = way.waypoints.len(),
            mse = way.mse,
            expansions = planning.expansions,
            "way found"
        );
        let from = twin.tracking();
        // Room for this way's goals, the goals still to come kept.
        let room =
            crate::limits::MAX_GOALS.saturating_sub(goals.shapes.len() + thresholds.len() - k);
        let picked = replay_picking(
            &mut twin,
            &way,
            &space,
            &from,
            (&target, opts.spacing, room),
        )?;
        for (r, shape) in picked {
            planning.generated.push(GeneratedGoal {
                goal: goals.shapes.len() + 1,
                leads_to: k + 1,
                waypoint: to_file_units(&r, &twin.rotation_dofs()),
                threshold: opts.threshold,
                mse_to_goal: shape_mse(&shape, &target),
            });
            goals.shapes.push(shape);
            goals.thresholds.push(opts.threshold);
        }
        planning.ways.push(PlannedWay {
            goal: k + 1,
            segments: way.waypoints.len(),
            final_mse: way.mse,
        });
        goals.shapes.push(target);
        goals.thresholds.push(eps);
    }
    planning.seconds = start.elapsed().as_secs_f64();
    goals.planning = Some(planning);
    Ok(goals)
}

/// The twin after the scenario's initial motions, walked without the planner's
/// dither (which vanishes at every waypoint), in the search's increments.
///
/// # Errors
/// [`ScenarioError::Invalid`] naming `planner.intermediate_goals.increment` (or
/// `increment_deg`) when a waypoint is more increments away than a walk may take;
/// [`ScenarioError::Scene`] if the twin refuses a waypoint.
fn after_initial_motions(
    s: &Scenario,
    opts: &AutoGoals,
    initial: &Simulation,
) -> Result<Simulation, ScenarioError> {
    let mut twin = initial.clone();
    let rotations = twin.rotation_dofs();
    let steps: Vec<f64> = rotations
        .iter()
        .map(|&rot| {
            if rot {
                opts.increment_deg.to_radians()
            } else {
                opts.increment
            }
        })
        .collect();
    for (p, path) in s.initial_motions.iter().enumerate() {
        for (w, wp) in path.waypoints.iter().enumerate() {
            let r = crate::run::to_internal(wp, &rotations);
            within_walk_limit(opts, &twin.r(), &r, &steps, &rotations, (p, w))?;
            twin.walk_to(&r, &steps).map_err(|e| {
                ScenarioError::Scene(format!(
                    "the twin refused initial-motion waypoint {wp:?}: {e}"
                ))
            })?;
        }
    }
    Ok(twin)
}

/// Checks that walking from `from` to `to` in `steps` takes at most
/// [`MAX_TEACH_INCREMENTS`](crate::limits::MAX_TEACH_INCREMENTS) increments; the
/// error names the search's increment that is too small for the waypoint `at`
/// (path, waypoint).
fn within_walk_limit(
    opts: &AutoGoals,
    from: &[f64],
    to: &[f64],
    steps: &[f64],
    rotations: &[bool],
    at: (usize, usize),
) -> Result<(), ScenarioError> {
    let limit = crate::limits::MAX_TEACH_INCREMENTS;
    let count = crate::limits::increments(from, to, steps);
    if count <= limit {
        return Ok(());
    }
    // The DOF that asks for the most increments names the field.
    let worst = (0..from.len())
        .max_by(|&a, &b| {
            let n = |k: usize| (to[k] - from[k]).abs() / steps[k];
            n(a).total_cmp(&n(b))
        })
        .unwrap_or(0);
    let (name, value) = if rotations.get(worst).copied().unwrap_or(false) {
        ("increment_deg", opts.increment_deg)
    } else {
        ("increment", opts.increment)
    };
    Err(ScenarioError::Invalid {
        field: format!("planner.intermediate_goals.{name}"),
        value: value.to_string(),
        rule: format!(
            "the search's twin walks the initial motions in these increments, and \
             initial_motions[{}].waypoints[{}] is {count:e} of them away; a walk may \
             take at most {limit:e}: make the increment larger",
            at.0, at.1
        ),
    })
}

/// Walks `twin` along `way` as the search did and returns the samples whose shapes
/// become goals: walking from `from`, each shape at least `spacing` (MSE) from the
/// last goal taken and from the `target`. Only those are kept, not every increment,
/// and at most `room` of them.
///
/// # Errors
/// [`ScenarioError::Invalid`] naming `planner.intermediate_goals.spacing` if the way
/// would give more than `room` goals; [`ScenarioError::Scene`] if the twin refuses a
/// waypoint the search reached (it cannot: the same solves run in the same order).
fn replay_picking(
    twin: &mut Simulation,
    way: &Way,
    space: &SearchSpace,
    from: &[[f64; 3]],
    (target, spacing, room): (&[[f64; 3]], f64, usize),
) -> Result<Vec<Sample>, ScenarioError> {
    let mut picked: Vec<Sample> = Vec::new();
    let mut overflow = false;
    for wp in &way.waypoints {
        twin.walk_to_with(wp, &space.increments, &mut |sim| {
            let shape = sim.tracking();
            let last = picked.last().map_or(from, |(_, s)| s.as_slice());
            if shape_mse(&shape, last) >= spacing && shape_mse(&shape, target) >= spacing {
                overflow |= picked.len() == room;
                if !overflow {
                    picked.push((sim.r(), shape));
                }
            }
        })
        .map_err(|e| ScenarioError::Scene(format!("the twin refused a way it found: {e}")))?;
    }
    if overflow {
        return Err(ScenarioError::Invalid {
            field: "planner.intermediate_goals.spacing".into(),
            value: spacing.to_string(),
            rule: format!(
                "the ways found would give more than {} goals in all (the limit); make \
                 the spacing larger",
                crate::limits::MAX_GOALS
            ),
        });
    }
    Ok(picked)
}

/// The MSE (eq. 2.13) between two shapes of the same tracking points.
fn shape_mse(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    let a: Vec<f64> = a.iter().flatten().copied().collect();
    let b: Vec<f64> = b.iter().flatten().copied().collect();
    mse(&a, &b).unwrap_or(f64::INFINITY)
}

/// A configuration in file units (degrees for angles).
fn to_file_units(r: &[f64], rotations: &[bool]) -> Vec<f64> {
    r.iter()
        .zip(rotations)
        .map(|(v, rot)| if *rot { v.to_degrees() } else { *v })
        .collect()
}

/// Each obstacle's vertical axis: the position of its pose, seen from above.
fn obstacle_axes(s: &Scenario) -> Vec<[f64; 2]> {
    s.obstacles.iter().map(|o| [o.pose.x, o.pose.y]).collect()
}
