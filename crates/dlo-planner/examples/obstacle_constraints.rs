//! Keep clear of an obstacle with the constrained decision.
//!
//! Run it with `cargo run -p dlo-planner --example obstacle_constraints`.
//!
//! The planner knows no geometry: the plant hands it its obstacles as numbers with
//! every observation ([`Observation::with_constraints`]): linear rows `a · dr <= b` on
//! the gripper increment ([`LinearConstraint`], here the gripper's linearised
//! clearance from a peg) and each tracking point's gap and normal to the peg
//! ([`PointClearance`]), which the planner turns into rows through its model. With
//! [`DecisionRule::Constrained`] each decision is the increment nearest to the
//! thesis's step that keeps every row (a small convex programme).
//!
//! The plant: a gripper moving in the plane `(x, y)` drags a short cable behind it,
//! which swings a little as the gripper moves sideways. A round peg stands on the
//! straight line to the goal, and the plant refuses any move that would put the
//! gripper or the cable into it, as a robot's safety layer would. This example uses
//! [`Planner::run`], which drives a [`Plant`] for you.
//!
//! It runs the task twice: with the thesis's law ([`DecisionRule::Unconstrained`]),
//! which heads straight into the peg and is refused, and with the constrained
//! decision, which goes around it. It prints both outcomes and the constraints that
//! were active, and returns an error unless the first was refused and the second
//! reached the goal.

use dlo_jacobian::{EstimatorConfig, ForwardLsConfig};
use dlo_planner::{
    ConstrainedDecision, ConstraintKind, Constraints, DecisionRule, Event, Goal, LinearConstraint,
    Observation, ObstacleId, Outcome, Planner, PlannerConfig, Plant, PointClearance, StepSizes,
};
use nalgebra::{Rotation2, Vector2};

/// Tracking points on the cable.
const N_T: usize = 5;
/// The peg's centre (mm).
const PEG_CENTRE: [f64; 2] = [30.0, 2.0];
/// The peg's radius (mm).
const PEG_RADIUS: f64 = 5.0;
/// Clearance the planner is asked to keep from the peg (mm), gripper and cable.
const CLEARANCE: f64 = 0.5;
/// Radius of the cable (mm): a tracking point's gap is its distance minus this.
const CABLE_RADIUS: f64 = 1.0;

/// The gripper at `r = (x, y)` and the cable it drags.
struct Dragged {
    r: Vector2<f64>,
    refused: usize,
}

/// The tracking points (in the plane z = 0) for the gripper at `r`: every 4 mm
/// behind the gripper, the cable turned by 0.02 rad per mm of `y`.
fn points(r: &Vector2<f64>) -> Vec<Vector2<f64>> {
    let turn = Rotation2::new(0.02 * r.y);
    (0..N_T)
        .map(|k| r + turn * Vector2::new(-4.0 * k as f64, 0.0))
        .collect()
}

/// Distance from `p` to the peg's surface and the outward unit normal there.
fn to_peg(p: &Vector2<f64>) -> (f64, Vector2<f64>) {
    let v = p - Vector2::from(PEG_CENTRE);
    (v.norm() - PEG_RADIUS, v.normalize())
}

fn flat(points: &[Vector2<f64>]) -> Vec<f64> {
    points.iter().flat_map(|p| [p.x, p.y, 0.0]).collect()
}

impl Dragged {
    /// What the plant knows about the peg, linearised at the current state.
    fn constraints(&self) -> Constraints {
        // The gripper stays `CLEARANCE` outside: d + n · dr >= CLEARANCE, i.e.
        // -n · dr <= d - CLEARANCE. For a convex obstacle this is conservative.
        let (d, n) = to_peg(&self.r);
        let gripper = LinearConstraint::new(
            ConstraintKind::GripperObstacle {
                gripper: 0,
                point: 0,
                obstacle: ObstacleId(0),
            },
            [-n.x, -n.y],
            d - CLEARANCE,
        );
        // The tracking points: their gaps and normals; the planner predicts their
        // motion with its model and keeps each gap positive. The gap handed over is
        // the cable's surface distance less the clearance, so the model's errors
        // eat into that margin, not into the peg.
        let clearances = points(&self.r)
            .iter()
            .enumerate()
            .map(|(point, p)| {
                let (d, n) = to_peg(p);
                PointClearance {
                    point,
                    obstacle: ObstacleId(0),
                    gap: d - CABLE_RADIUS - CLEARANCE,
                    normal: [n.x, n.y, 0.0],
                }
            })
            .collect();
        Constraints {
            rows: vec![gripper],
            points: clearances,
        }
    }
}

/// A refused move.
#[derive(Debug)]
struct Refused(String);

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refused {}

impl Plant for Dragged {
    type Error = Refused;

    fn observe(&mut self) -> Result<Observation, Refused> {
        Ok(
            Observation::from_slices(&flat(&points(&self.r)), self.r.as_slice())
                .with_constraints(self.constraints()),
        )
    }

    fn apply(&mut self, dr: &[f64]) -> Result<(), Refused> {
        let next = self.r + Vector2::from_column_slice(dr);
        // The safety layer: nothing may end inside the peg.
        let gripper_ok = to_peg(&next).0 >= 0.0;
        let cable_ok = points(&next).iter().all(|p| to_peg(p).0 >= CABLE_RADIUS);
        if !(gripper_ok && cable_ok) {
            self.refused += 1;
            return Err(Refused(format!(
                "move to ({:.2}, {:.2}) refused: it hits the peg",
                next.x, next.y
            )));
        }
        self.r = next;
        Ok(())
    }
}

fn run(rule: DecisionRule) -> Result<(Outcome, Dragged), Box<dyn std::error::Error>> {
    // The goal: the cable as it is with the gripper at (60, 0), past the peg.
    let goal = Goal::new(flat(&points(&Vector2::new(60.0, 0.0))), 1e-3);
    // A small staircase to learn a first model, then the goal.
    let initial = vec![vec![vec![1.0, 0.0], vec![1.0, 1.0]]];
    let steps = StepSizes {
        step_bound: 3.0,
        sample_increment: 0.25,
    };
    let mut config = PlannerConfig::new(vec![goal], initial, steps);
    config.t_max = 20; // refit every 20 samples (the default 1000 is a whole task's)
    config.decision = rule;
    // The rows of the tracking points are only as good as the model's prediction of
    // their motion: a forward model (`dc = A dr`) predicts it directly. (The thesis's
    // inverse model works through `G`'s pseudo-inverse, which on this plant
    // misjudges the far end of the cable, and the plant then refuses a move.)
    let estimator = EstimatorConfig::ForwardLs(ForwardLsConfig::default()).build(2, 3 * N_T)?;
    let planner = Planner::new(config, estimator)?;
    let mut plant = Dragged {
        r: Vector2::zeros(),
        refused: 0,
    };
    let outcome = planner.run(&mut plant);
    Ok((outcome, plant))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (straight, _) = run(DecisionRule::Unconstrained)?;
    match &straight.result {
        Ok(()) => println!("unconstrained: reached the goal (the peg was not in the way?)"),
        Err(failure) => println!("unconstrained: {failure}"),
    }

    let (around, plant) = run(DecisionRule::Constrained(ConstrainedDecision::default()))?;
    match &around.result {
        Ok(()) => println!(
            "constrained: goal reached, gripper at ({:.2}, {:.2}), {} moves refused",
            plant.r.x, plant.r.y, plant.refused
        ),
        Err(failure) => println!("constrained: {failure}"),
    }
    // Which constraints bent the path: the active set of every constrained decision.
    let mut active: Vec<ConstraintKind> = Vec::new();
    for event in &around.trace.events {
        if let Event::ConstrainedDecision { active: a, .. } = event {
            for kind in a {
                if !active.contains(kind) {
                    active.push(*kind);
                }
            }
        }
    }
    println!("constraints active at some decision:");
    for kind in &active {
        println!("  {kind}");
    }
    println!("\n{}", around.trace.goal_table_markdown());

    if straight.is_done() {
        return Err("the unconstrained run was expected to be refused at the peg".into());
    }
    if !around.is_done() || plant.refused > 0 {
        return Err(format!("the constrained run did not go around: {:?}", around.result).into());
    }
    Ok(())
}
