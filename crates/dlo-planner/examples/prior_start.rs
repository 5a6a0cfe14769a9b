//! Start a task from the diminishing-rigidity prior, with no initial motions.
//!
//! Run it with `cargo run -p dlo-planner --example prior_start`.
//!
//! Without a model the planner must first move the grippers to learn one (the
//! *initial motions* of Algorithm 2). A [`Prior`] gives it a model from the cable's
//! geometry alone instead ([`DiminishingRigidity`]: a point moves with the gripper
//! that holds it, less the farther it is along the cable), so the first decision can
//! head for the goal at once. With [`PriorUse::Regularised`] every later fit of the
//! estimator (here dlo-jacobian's [`ForwardLeastSquares`]) is pulled towards the
//! prior with a weight that fades as samples come in.
//!
//! The plant is a toy planar cable in plain Rust: clamped to a wall at the origin
//! along +x, held at its other end by a gripper with DOF `(x, y, yaw)`, its shape the
//! cubic Hermite curve between the two clamps. The prior is told only where the
//! tracking points and the grasp are along the cable and what each DOF does
//! ([`CableGeometry`], [`DofMotion`]).
//!
//! It prints when the first decision was made and what model made it, the fits, and
//! the goal table, and returns an error unless the goal was reached without an
//! initial motion.

use dlo_jacobian::{DofScales, ForwardLeastSquares, ForwardLsConfig};
use dlo_planner::{
    CableGeometry, Command, DiminishingRigidity, DofMotion, Event, Goal, Observation, Planner,
    PlannerConfig, Prior, PriorUse, Regularisation, StepSizes,
};
use nalgebra::Vector2;

/// Tracking points.
const N_T: usize = 8;
/// Cable length (mm).
const LENGTH: f64 = 100.0;

/// The toy cable's tracking points for the gripper configuration `(x, y, yaw)`: the
/// cubic Hermite curve from the wall clamp (origin, tangent +x) to the gripper
/// (position `(x, y)`, tangent at angle `yaw`), both tangents one cable length long.
fn cable(r: &[f64]) -> Vec<f64> {
    let (p0, t0) = (Vector2::zeros(), Vector2::new(LENGTH, 0.0));
    let (p1, t1) = (
        Vector2::new(r[0], r[1]),
        LENGTH * Vector2::new(r[2].cos(), r[2].sin()),
    );
    (0..N_T)
        .flat_map(|i| {
            let s = i as f64 / (N_T - 1) as f64;
            let (s2, s3) = (s * s, s * s * s);
            let p = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
                + (s3 - 2.0 * s2 + s) * t0
                + (-2.0 * s3 + 3.0 * s2) * p1
                + (s3 - s2) * t1;
            [p.x, p.y, 0.0]
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // What the prior needs to know: the tracking points' nominal arc lengths, where
    // the gripper holds the cable (its end), and what each DOF of r does to it.
    let geometry = CableGeometry {
        point_arc_lengths: (0..N_T)
            .map(|i| LENGTH * i as f64 / (N_T - 1) as f64)
            .collect(),
        grasps: vec![LENGTH],
        dofs: vec![
            DofMotion::Translation {
                gripper: 0,
                axis: [1.0, 0.0, 0.0],
            },
            DofMotion::Translation {
                gripper: 0,
                axis: [0.0, 1.0, 0.0],
            },
            DofMotion::Rotation {
                gripper: 0,
                axis: [0.0, 0.0, 1.0],
            },
        ],
    };
    // k L = 2: a unit gripper motion moves the wall end of the cable by e^-2 of it.
    let prior = Prior {
        model: DiminishingRigidity {
            translation: 0.02,
            rotation: 0.02,
        },
        geometry,
        usage: PriorUse::Regularised(Regularisation::default()),
    };

    // One goal: the cable as it is with the gripper at (75, 30) and yawed by 0.6 rad.
    let goal = Goal::new(cable(&[75.0, 30.0, 0.6]), 0.01);
    // No initial motions: an empty list of paths, allowed because there is a prior.
    // Decisions of at most 5 mm in samples of at most 0.05 mm, as in the thesis.
    let steps = StepSizes {
        step_bound: 5.0,
        sample_increment: 0.05,
    };
    let mut config = PlannerConfig::new(vec![goal], Vec::new(), steps);
    config.prior = Some(prior);
    // The same DOF scales for the planner's norms and the estimator: 0.02 rad of yaw
    // (1 mm at a 50 mm lever) counts as much as 1 mm.
    let scales = DofScales::new(vec![1.0, 1.0, 0.02])?;
    config.dof_scales = Some(scales.clone());
    config.sample_increment = 0.5;
    config.n_max = 60;
    config.t_max = 15;
    config.max_samples_total = 2_000;

    let (m, d) = (3, 3 * N_T);
    let estimator = ForwardLeastSquares::new(
        m,
        d,
        ForwardLsConfig {
            scales: Some(scales),
            ..ForwardLsConfig::default()
        },
    )?;
    let mut planner = Planner::with_estimator(config, estimator)?;

    // The robot's loop: observe, step, execute.
    let mut r = vec![LENGTH - 10.0, 0.0, 0.0];
    let result = loop {
        let observation = Observation::from_slices(&cable(&r), &r);
        match planner.step(&observation) {
            Command::Move { dr } => r.iter_mut().zip(dr.iter()).for_each(|(r, d)| *r += d),
            Command::GoalReached { goal, mse } => {
                println!("goal {goal} reached: MSE {mse:.2e} mm^2")
            }
            Command::Done => break Ok(()),
            Command::Failed(failure) => break Err(failure),
        }
    };

    let trace = planner.trace();
    let first = trace.events.iter().find_map(|e| match e {
        Event::Decision { sample, .. } => Some(*sample),
        _ => None,
    });
    println!(
        "first decision after {} samples (the prior's model: no initial motion)",
        first.map_or("no".into(), |s| s.to_string())
    );
    let fits: Vec<_> = trace
        .refits()
        .filter(|(_, _, report)| report.samples > 0)
        .collect();
    println!(
        "{} fits of {} on the samples, pulled towards the prior; the last on {} samples",
        fits.len(),
        trace.estimator,
        fits.last().map_or(0, |(_, _, report)| report.samples)
    );
    println!("\n{}", trace.goal_table_markdown());
    println!(
        "gripper at ({:.2}, {:.2}, {:.3}) after {} samples",
        r[0],
        r[1],
        r[2],
        planner.samples()
    );

    result.map_err(|failure| format!("the planner failed: {failure}"))?;
    if first != Some(0) {
        return Err(format!("the first decision came after {first:?} samples, not at once").into());
    }
    Ok(())
}
