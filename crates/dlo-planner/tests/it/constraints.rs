//! The constrained decision on synthetic plants with half-space and sphere obstacles:
//! a gripper (3 translation DOF) carrying a rigid "cable" of tracking points, a plant
//! that refuses every move ending inside an obstacle, as a robot's controller would.

use crate::common;

use common::{PlantError, TestLs, staircase};
use dlo_jacobian::{Estimator, EstimatorConfig};
use dlo_planner::{
    ConstrainedDecision, ConstraintKind, Constraints, DecisionRule, Event, Failure, Goal,
    LinearConstraint, Observation, ObstacleId, Outcome, Planner, PlannerConfig, Plant,
    PointClearance,
};
use nalgebra::Vector3;

/// A convex obstacle.
#[derive(Debug, Clone, Copy)]
enum Shape {
    /// Inside where `n · p > offset` (`n` unit): outward normal `-n`.
    HalfSpace {
        n: Vector3<f64>,
        offset: f64,
    },
    Sphere {
        c: Vector3<f64>,
        radius: f64,
    },
}

impl Shape {
    /// Signed distance and outward unit normal at `p`.
    fn distance(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        match *self {
            Self::HalfSpace { n, offset } => (offset - n.dot(p), -n),
            Self::Sphere { c, radius } => {
                let v = p - c;
                (v.norm() - radius, v.normalize())
            }
        }
    }
}

/// The gripper is at `r`; tracking point `k` at `r + offsets[k]`.
struct ObstaclePlant {
    r: Vector3<f64>,
    offsets: Vec<Vector3<f64>>,
    obstacles: Vec<Shape>,
    /// Gripper clearance kept by its rows.
    clearance: f64,
    /// Extra rows, supplied as they are.
    extra: Vec<LinearConstraint>,
    /// Refused moves.
    refused: usize,
    /// Smallest distance of the gripper or a point to an obstacle over the run.
    min_distance: f64,
}

impl ObstaclePlant {
    fn new(r: [f64; 3], offsets: &[[f64; 3]], obstacles: Vec<Shape>) -> Self {
        Self {
            r: Vector3::from(r),
            offsets: offsets.iter().map(|o| Vector3::from(*o)).collect(),
            obstacles,
            clearance: 0.5,
            extra: Vec::new(),
            refused: 0,
            min_distance: f64::INFINITY,
        }
    }

    fn points_at(&self, r: &Vector3<f64>) -> Vec<f64> {
        self.offsets
            .iter()
            .flat_map(|o| (r + o).iter().copied().collect::<Vec<_>>())
            .collect()
    }

    fn constraints(&self) -> Constraints {
        let mut rows = self.extra.clone();
        let mut points = Vec::new();
        for (i, o) in self.obstacles.iter().enumerate() {
            let (d, n) = o.distance(&self.r);
            // d + n · dr >= clearance.
            rows.push(LinearConstraint::new(
                ConstraintKind::GripperObstacle {
                    gripper: 0,
                    point: 0,
                    obstacle: ObstacleId(i),
                },
                [-n.x, -n.y, -n.z],
                d - self.clearance,
            ));
            for (k, off) in self.offsets.iter().enumerate() {
                let (gap, n) = o.distance(&(self.r + off));
                points.push(PointClearance {
                    point: k,
                    obstacle: ObstacleId(i),
                    gap,
                    normal: [n.x, n.y, n.z],
                });
            }
        }
        Constraints { rows, points }
    }

    fn worst(&self, r: &Vector3<f64>) -> f64 {
        let mut worst = f64::INFINITY;
        for o in &self.obstacles {
            worst = worst.min(o.distance(r).0);
            for off in &self.offsets {
                worst = worst.min(o.distance(&(r + off)).0);
            }
        }
        worst
    }
}

impl Plant for ObstaclePlant {
    type Error = PlantError;

    fn observe(&mut self) -> Result<Observation, PlantError> {
        Ok(
            Observation::from_slices(&self.points_at(&self.r), self.r.as_slice())
                .with_constraints(self.constraints()),
        )
    }

    fn apply(&mut self, dr: &[f64]) -> Result<(), PlantError> {
        let next = self.r + Vector3::from_column_slice(dr);
        let worst = self.worst(&next);
        if worst < 0.0 {
            self.refused += 1;
            return Err(PlantError(format!(
                "move to {:?} refused: inside an obstacle by {}",
                next.as_slice(),
                -worst
            )));
        }
        self.min_distance = self.min_distance.min(worst);
        self.r = next;
        Ok(())
    }
}

const START: [f64; 3] = [0.0, 0.3, 0.0];

fn config(plant: &ObstaclePlant, goal_r: [f64; 3], rule: DecisionRule) -> PlannerConfig {
    let goal = Goal::new(plant.points_at(&Vector3::from(goal_r)), 1e-4);
    let mut config = PlannerConfig::new(
        vec![goal],
        vec![staircase(&START, 1.0)],
        common::THESIS_STEPS,
    );
    config.sample_increment = 0.25;
    config.decision = rule;
    config
}

fn constrained() -> DecisionRule {
    DecisionRule::Constrained(ConstrainedDecision::default())
}

fn run(plant: &mut ObstaclePlant, goal_r: [f64; 3], rule: DecisionRule) -> Outcome {
    let d = 3 * plant.offsets.len();
    run_with(plant, goal_r, rule, TestLs::boxed(3, d))
}

fn run_with(
    plant: &mut ObstaclePlant,
    goal_r: [f64; 3],
    rule: DecisionRule,
    estimator: Box<dyn Estimator>,
) -> Outcome {
    let planner = Planner::new(config(plant, goal_r, rule), estimator).unwrap();
    planner.run(plant)
}

fn active_sets(outcome: &Outcome) -> Vec<Vec<ConstraintKind>> {
    outcome
        .trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::ConstrainedDecision { active, .. } => Some(active.clone()),
            _ => None,
        })
        .collect()
}

/// A sphere right on the straight line from the start to the goal.
fn sphere_in_the_way() -> Shape {
    Shape::Sphere {
        c: Vector3::new(12.0, 1.0, 1.0),
        radius: 4.0,
    }
}

#[test]
fn the_unconstrained_step_hits_a_sphere_and_the_constrained_one_goes_around() {
    let offsets = [[0.0, 0.0, 0.0], [0.0, 0.0, 20.0]];
    let goal = [24.0, 1.3, 1.0];

    let mut plant = ObstaclePlant::new(START, &offsets, vec![sphere_in_the_way()]);
    let outcome = run(&mut plant, goal, DecisionRule::Unconstrained);
    assert!(
        matches!(&outcome.result, Err(Failure::Plant { message, .. }) if message.contains("refused")),
        "{:?}",
        outcome.result
    );
    assert_eq!(plant.refused, 1);

    let mut plant = ObstaclePlant::new(START, &offsets, vec![sphere_in_the_way()]);
    let outcome = run(&mut plant, goal, constrained());
    assert!(outcome.is_done(), "{:?}", outcome.result);
    assert_eq!(plant.refused, 0);
    assert!(plant.min_distance >= 0.0);
    // The gripper's clearance row was what bent the path.
    let sphere = ConstraintKind::GripperObstacle {
        gripper: 0,
        point: 0,
        obstacle: ObstacleId(0),
    };
    let sets = active_sets(&outcome);
    assert!(sets.iter().any(|a| a.contains(&sphere)), "{sets:?}");
    // Every decision kept the step bound.
    for e in &outcome.trace.events {
        if let Event::Decision { norm, .. } = e {
            assert!(*norm <= 5.0 + 1e-9, "{norm}");
        }
    }
}

#[test]
fn predicted_tracking_points_stay_outside_with_either_model() {
    // The gripper's path is free; the point 8 below it would cross the sphere.
    let offsets = [[0.0, 0.0, 0.0], [0.0, -8.0, 0.0]];
    let sphere = Shape::Sphere {
        c: Vector3::new(12.0, -7.0, 1.0),
        radius: 3.0,
    };
    let goal = [24.0, 1.3, 1.0];
    let no_points = DecisionRule::Constrained(ConstrainedDecision {
        tracking_points: false,
        ..ConstrainedDecision::default()
    });
    let mut plant = ObstaclePlant::new(START, &offsets, vec![sphere]);
    let outcome = run(&mut plant, goal, no_points);
    assert!(
        matches!(&outcome.result, Err(Failure::Plant { .. })),
        "{:?}",
        outcome.result
    );

    let inverse = || EstimatorConfig::default().build(3, 6).unwrap();
    for estimator in [TestLs::boxed(3, 6), inverse()] {
        let name = estimator.name();
        let mut plant = ObstaclePlant::new(START, &offsets, vec![sphere]);
        let outcome = run_with(&mut plant, goal, constrained(), estimator);
        assert!(outcome.is_done(), "{name}: {:?}", outcome.result);
        // One model with a forward Jacobian, one through G's pseudo-inverse.
        assert_eq!(
            outcome.estimator.forward().is_some(),
            name == "test-forward-ls"
        );
        assert_eq!(plant.refused, 0, "{name}");
        let point = ConstraintKind::TrackingPoint {
            point: 1,
            obstacle: ObstacleId(0),
        };
        assert!(
            active_sets(&outcome).iter().any(|a| a.contains(&point)),
            "{name}"
        );
    }
}

#[test]
fn a_goal_behind_a_wall_ends_blocked_naming_the_wall_without_entering_it() {
    // Inside where x > 10.
    let wall = Shape::HalfSpace {
        n: Vector3::x(),
        offset: 10.0,
    };
    let mut plant = ObstaclePlant::new(START, &[[0.0, 0.0, 0.0], [0.0, 0.0, 20.0]], vec![wall]);
    let outcome = run(&mut plant, [20.0, 1.3, 1.0], constrained());
    let Err(Failure::Blocked { active, .. }) = &outcome.result else {
        panic!("{:?}", outcome.result)
    };
    assert!(active.contains(&ConstraintKind::GripperObstacle {
        gripper: 0,
        point: 0,
        obstacle: ObstacleId(0)
    }));
    assert_eq!(plant.refused, 0);
    // It got to the wall's clearance.
    assert!((plant.r.x - 9.5).abs() < 1e-6, "{}", plant.r.x);
}

#[test]
fn contradictory_rows_give_the_typed_infeasible_failure_naming_them() {
    let mut plant = ObstaclePlant::new(START, &[[0.0, 0.0, 0.0]], vec![]);
    plant.extra = vec![
        LinearConstraint::new(ConstraintKind::Other { id: 7 }, [1.0, 0.0, 0.0], -1.0),
        LinearConstraint::new(ConstraintKind::Other { id: 8 }, [-1.0, 0.0, 0.0], -1.0),
        LinearConstraint::new(ConstraintKind::Other { id: 9 }, [0.0, 1.0, 0.0], 100.0),
    ];
    let outcome = run(&mut plant, [10.0, 1.3, 1.0], constrained());
    let Err(f @ Failure::Infeasible { binding, .. }) = &outcome.result else {
        panic!("{:?}", outcome.result)
    };
    assert_eq!(
        binding,
        &vec![
            ConstraintKind::Other { id: 7 },
            ConstraintKind::Other { id: 8 }
        ]
    );
    assert!(f.to_string().contains("constraint 7, constraint 8"), "{f}");
}

#[test]
fn malformed_constraints_are_a_typed_failure() {
    let mut plant = ObstaclePlant::new(START, &[[0.0, 0.0, 0.0]], vec![]);
    plant.extra = vec![LinearConstraint::new(
        ConstraintKind::Other { id: 0 },
        [1.0, 0.0],
        1.0,
    )];
    let outcome = run(&mut plant, [10.0, 1.3, 1.0], constrained());
    assert!(
        matches!(&outcome.result, Err(Failure::InvalidConstraints { field, .. }) if field == "constraints.rows[0].a"),
        "{:?}",
        outcome.result
    );
}

#[test]
fn with_nothing_in_the_way_the_constrained_law_is_the_thesis_law_bit_for_bit() {
    let far = Shape::Sphere {
        c: Vector3::new(0.0, 100.0, 0.0),
        radius: 1.0,
    };
    let offsets = [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]];
    let decisions = |rule| {
        let mut plant = ObstaclePlant::new(START, &offsets, vec![far]);
        let outcome = run(&mut plant, [24.0, -7.0, 5.0], rule);
        assert!(outcome.is_done(), "{:?}", outcome.result);
        let d: Vec<Event> = outcome
            .trace
            .events
            .iter()
            .filter(|e| matches!(e, Event::Decision { .. }))
            .cloned()
            .collect();
        (d, outcome.trace.samples)
    };
    let (free, free_samples) = decisions(DecisionRule::Unconstrained);
    let (bound, bound_samples) = decisions(constrained());
    assert_eq!(free, bound);
    assert_eq!(free_samples, bound_samples);
    assert!(free.len() >= 4);
}
