//! A robot integrator's own control loop around the sans-IO planner, with an estimator
//! written for the occasion.
//!
//! Run it with `cargo run -p dlo-planner --example robot_loop`.
//!
//! The planner never talks to hardware: you give it an [`Observation`] (the tracking
//! points and the gripper configuration), it answers a [`Command`], and you execute
//! the command yourself. This example writes that loop out in full, as a robot's
//! driver would, instead of using [`Planner::run`]:
//!
//! - the plant is [`ToyCable`], a small nonlinear "cable" in plain Rust: a quadratic
//!   curve from a fixed anchor to a gripper with DOF `(x, y, yaw)`, sagging when slack;
//! - the model is [`TinyLs`], a forward least-squares estimator of a few dozen lines
//!   implementing [`dlo_jacobian::Estimator`] (any estimator works; dlo-jacobian
//!   ships faster ones);
//! - the task is two goal shapes, reached one after the other (Algorithm 2).
//!
//! It prints each goal as it is reached and the planner's goal table, and returns an
//! error if the planner did not reach every goal.

use dlo_jacobian::{DofScales, Estimator, FitReport, JacobianError, Sample, SampleWindow};
use dlo_planner::{Command, Goal, Observation, Planner, PlannerConfig, StepSizes, mse};
use nalgebra::{DMatrix, Vector3};

/// Tracking points on the toy cable.
const N_T: usize = 6;
/// Length of the toy cable (mm).
const LENGTH: f64 = 100.0;

/// The plant: a cable from a fixed anchor at the origin to a gripper at `(x, y, 0)`
/// whose yaw sets the direction the cable leaves it in. The cable is the quadratic
/// Bézier curve through the anchor, a control point half a length behind the gripper
/// along its yaw (lowered by the cable's slack), and the gripper: nonlinear in all
/// three DOF, as a real cable is.
struct ToyCable {
    /// The gripper configuration `(x mm, y mm, yaw rad)`.
    r: [f64; 3],
}

impl ToyCable {
    /// The tracking points `[x0, y0, z0, x1, ...]` of the cable for configuration `r`.
    fn points(r: [f64; 3]) -> Vec<f64> {
        let anchor = Vector3::zeros();
        let gripper = Vector3::new(r[0], r[1], 0.0);
        let slack = (LENGTH - gripper.norm()).max(0.0);
        let control = gripper
            - 0.5 * LENGTH * Vector3::new(r[2].cos(), r[2].sin(), 0.0)
            - Vector3::new(0.0, 0.0, 0.3 * slack);
        (0..N_T)
            .flat_map(|i| {
                let s = i as f64 / (N_T - 1) as f64;
                let p =
                    (1.0 - s).powi(2) * anchor + 2.0 * s * (1.0 - s) * control + s * s * gripper;
                [p.x, p.y, p.z]
            })
            .collect()
    }

    /// What the robot's tracker and joint encoders report.
    fn observe(&self) -> Observation {
        Observation::from_slices(&Self::points(self.r), &self.r)
    }

    /// The robot executes an increment of the gripper configuration.
    fn execute(&mut self, dr: &[f64]) {
        for (r, d) in self.r.iter_mut().zip(dr) {
            *r += d;
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Two goal shapes: the cable as it would be with the gripper at these
    // configurations. (On a real robot: shapes taught by hand, or from a CAD model.)
    // Thresholds are the mean squared point distance (mm^2) at which a goal counts as
    // reached.
    let goals = vec![
        Goal::new(ToyCable::points([70.0, 25.0, 0.5]), 0.01),
        Goal::new(ToyCable::points([60.0, -20.0, -0.4]), 0.01),
    ];
    // The initial motions: a small staircase that moves every DOF once, so the first
    // fit sees all three directions. Waypoints are absolute configurations.
    let initial = vec![vec![
        vec![81.0, 0.0, 0.0],
        vec![81.0, 1.0, 0.0],
        vec![81.0, 1.0, 0.05],
    ]];
    // Each decision: at most 5 units, executed in increments (samples) of at most 0.5.
    let steps = StepSizes {
        step_bound: 5.0,
        sample_increment: 0.5,
    };
    let mut config = PlannerConfig::new(goals, initial, steps);
    // Norms mix mm and rad: count 0.02 rad (1 mm at the 50 mm lever of the cable) as
    // one unit of the yaw.
    config.dof_scales = Some(DofScales::new(vec![1.0, 1.0, 0.02])?);
    config.n_max = 50; // fit on the newest 50 samples...
    config.t_max = 10; // ...every 10 samples: the toy cable is quite nonlinear
    config.max_samples_total = 2_000; // never loop forever

    let (m, d) = (3, 3 * N_T);
    let mut planner = Planner::new(config, Box::new(TinyLs::new(m, d)))?;
    let mut robot = ToyCable {
        r: [80.0, 0.0, 0.0],
    };

    // The loop: observe, step, execute, until the planner says Done or Failed.
    let mut observation = robot.observe();
    let mut moves = 0;
    loop {
        match planner.step(&observation) {
            Command::Move { dr } => {
                robot.execute(dr.as_slice());
                moves += 1;
                // Every move is followed by a fresh observation: the planner records
                // the pair as a sample of the cable's response.
                observation = robot.observe();
            }
            Command::GoalReached { goal, mse } => {
                // Nothing to execute; step again (with the same observation) to go on.
                println!(
                    "goal {goal} reached after {moves} moves: MSE {mse:.2e} mm^2, \
                     gripper at ({:.2}, {:.2}, {:.3})",
                    robot.r[0], robot.r[1], robot.r[2]
                );
            }
            Command::Done => break,
            Command::Failed(failure) => {
                return Err(format!("the planner failed: {failure}").into());
            }
        }
    }

    println!("\n{}", planner.trace().goal_table_markdown());
    let last = &planner.config().goals[1].points;
    println!(
        "final MSE to goal 1 on the plant: {:.2e} mm^2 after {} samples",
        mse(&ToyCable::points(robot.r), last).unwrap(),
        planner.samples()
    );
    if !planner.trace().goal_rows().iter().all(|row| row.reached) {
        return Err("not every goal was reached".into());
    }
    Ok(())
}

/// A tiny forward least-squares estimator: `A = argmin |dR Aᵀ - dC|` over the window
/// (by SVD), then `G = pinv(A)`. It keeps no statistics, so `observe` only checks the
/// sample, and each refit reads the whole window (fine for a window of 50).
#[derive(Debug)]
struct TinyLs {
    m: usize,
    d: usize,
    a: Option<DMatrix<f64>>,
    g: Option<DMatrix<f64>>,
}

impl TinyLs {
    fn new(m: usize, d: usize) -> Self {
        Self {
            m,
            d,
            a: None,
            g: None,
        }
    }
}

impl Estimator for TinyLs {
    fn name(&self) -> &'static str {
        "tiny-ls"
    }

    fn dims(&self) -> (usize, usize) {
        (self.m, self.d)
    }

    fn observe(
        &mut self,
        pushed: Sample<'_>,
        _evicted: Option<Sample<'_>>,
    ) -> Result<(), JacobianError> {
        for (field, got, expected) in [
            ("dr", pushed.dr.len(), self.m),
            ("dc", pushed.dc.len(), self.d),
        ] {
            if got != expected {
                return Err(JacobianError::DimensionMismatch {
                    field,
                    expected,
                    got,
                });
            }
        }
        Ok(())
    }

    fn refit(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        let n = window.len();
        if n < self.m {
            return Err(JacobianError::TooFewSamples {
                have: n,
                need: self.m,
            });
        }
        // The window's samples as rows: dR (n x m), dC (n x d).
        let mut dr = DMatrix::zeros(n, self.m);
        let mut dc = DMatrix::zeros(n, self.d);
        for (i, s) in window.iter().enumerate() {
            dr.row_mut(i).copy_from_slice(s.dr);
            dc.row_mut(i).copy_from_slice(s.dc);
        }
        let svd = dr.clone().svd(true, true);
        let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
        if !(smin > 1e-9 * smax) {
            // The increments do not excite every DOF: refuse, and keep the last model.
            let rank = svd
                .singular_values
                .iter()
                .filter(|&&s| s > 1e-9 * smax)
                .count();
            return Err(JacobianError::RankDeficient {
                rank,
                required: self.m,
                condition: smax / smin,
            });
        }
        let numerical = |stage, detail: &str| JacobianError::Numerical {
            stage,
            detail: detail.into(),
        };
        let at = svd.solve(&dc, 0.0).map_err(|e| numerical("solve", e))?;
        let a = at.transpose();
        let g = a
            .clone()
            .pseudo_inverse(1e-12)
            .map_err(|e| numerical("pinv", e))?;
        if g.iter().chain(a.iter()).any(|v| !v.is_finite()) {
            return Err(numerical("pinv", "non-finite model"));
        }
        let residual = (&dr * &at - &dc).norm() / ((n * self.d) as f64).sqrt();
        self.a = Some(a);
        self.g = Some(g);
        Ok(FitReport {
            samples: n,
            rank: self.m,
            condition_number: smax / smin,
            residual_rms: residual,
            recomputed_statistics: true,
        })
    }

    fn inverse(&self) -> Option<&DMatrix<f64>> {
        self.g.as_ref()
    }

    fn forward(&self) -> Option<&DMatrix<f64>> {
        self.a.as_ref()
    }

    fn reset(&mut self) {
        self.a = None;
        self.g = None;
    }
}
