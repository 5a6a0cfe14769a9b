//! Every failure reason, each caused by a plant built for it.

use crate::common;

use common::{Linear, MapPlant, PlantError, TestLs, staircase};
use dlo_planner::{
    Command, EstimatorStage, Failure, Goal, Observation, ObstacleId, Phase, Planner, PlannerConfig,
    PlantOperation, StallConfig,
};
use nalgebra::DVector;

const M: usize = 2;
const NT: usize = 3;

fn setup(seed: u64, target: [f64; 2], eps: f64) -> (Linear, PlannerConfig) {
    let lin = Linear::random(M, NT, seed);
    let config = {
        let mut c = PlannerConfig::new(
            vec![Goal::new(lin.eval(&target), eps)],
            vec![staircase(&[0.0, 0.0], 2.0)],
            common::THESIS_STEPS,
        );
        c.sample_increment = 0.5;
        c
    };
    (lin, config)
}

fn run(config: PlannerConfig, plant: &mut MapPlant) -> (Failure, dlo_planner::Trace) {
    let planner = Planner::new(config, TestLs::boxed(M, 3 * NT)).unwrap();
    let outcome = planner.run(plant);
    let failure = outcome.result.clone().expect_err("the run must fail");
    assert_eq!(outcome.trace.failure(), Some(&failure));
    assert!(!outcome.trace.is_done());
    (failure, outcome.trace)
}

#[test]
fn goal_budget() {
    let (lin, mut config) = setup(21, [30.0, 0.0], 1e-6);
    config.max_samples_per_goal = 20;
    let (f, trace) = run(config, &mut lin.plant(vec![0.0, 0.0]));
    match f {
        Failure::GoalBudgetExhausted {
            goal,
            samples,
            budget,
            mse,
            eps,
        } => {
            assert_eq!((goal, samples, budget), (0, 20, 20));
            assert!(mse > eps);
        }
        other => panic!("{other}"),
    }
    assert_eq!(trace.goal_samples(0).count(), 20);
}

#[test]
fn total_budget() {
    let (lin, mut config) = setup(22, [30.0, 0.0], 1e-6);
    config.max_samples_total = 5;
    let (f, trace) = run(config, &mut lin.plant(vec![0.0, 0.0]));
    assert!(
        matches!(
            f,
            Failure::TotalBudgetExhausted {
                samples: 5,
                budget: 5,
                goal: 0,
                ..
            }
        ),
        "{f}"
    );
    assert_eq!(trace.samples.len(), 5);
}

#[test]
fn stall_from_a_forced_minimum_step() {
    // The reference's minimum step of 2 overshoots a goal it cannot settle on; the MSE
    // oscillates and the stall test ends the run.
    let (lin, mut config) = setup(23, [9.0, -6.0], 1e-6);
    config.min_step = Some(2.0);
    config.stall = Some(StallConfig {
        window: 100,
        min_relative_improvement: 0.01,
    });
    let (f, trace) = run(config.clone(), &mut lin.plant(vec![0.0, 0.0]));
    match f {
        Failure::Stalled {
            goal,
            window,
            best_mse,
            eps,
            samples_in_goal,
            ..
        } => {
            assert_eq!((goal, window), (0, 100));
            assert!(best_mse > eps);
            assert!(samples_in_goal >= 100);
        }
        other => panic!("{other}"),
    }
    // The MSE went up and down (oscillation), it did not creep.
    let mses: Vec<f64> = trace.goal_samples(0).map(|s| s.mse).collect();
    let ups = mses.windows(2).filter(|w| w[1] > w[0]).count();
    assert!(ups > 10, "ups {ups}");
    // Without the minimum step the same goal is reached.
    config.min_step = None;
    let planner = Planner::new(config, TestLs::boxed(M, 3 * NT)).unwrap();
    assert!(planner.run(&mut lin.plant(vec![0.0, 0.0])).is_done());
}

#[test]
fn non_finite_observation() {
    let (lin, config) = setup(24, [5.0, 5.0], 1e-6);
    let mut plant = lin.plant(vec![0.0, 0.0]);
    let f = lin.j.clone();
    let c0 = lin.c0.clone();
    plant.tamper = Some(Box::new(move |k, r| {
        (k == 6).then(|| {
            let c = &c0 + &f * DVector::from_column_slice(r);
            Observation::from_slices(c.as_slice(), &[r[0], f64::INFINITY])
        })
    }));
    let (f, trace) = run(config, &mut plant);
    match &f {
        Failure::NonFiniteObservation {
            field,
            index,
            value,
        } => {
            assert_eq!((field.as_str(), *index), ("gripper", 1));
            assert!(value.is_infinite());
        }
        other => panic!("{other}"),
    }
    // Observation 0 is the anchor, 1..=5 gave samples; nothing came from the bad one.
    assert_eq!(trace.samples.len(), 5);
    assert!(f.to_string().contains("`gripper`[1] = inf"), "{f}");
}

#[test]
fn a_gripper_configuration_that_jumps() {
    // At the seventh observation the plant reports the grippers 50 away from where
    // the command took them: more than 10 sample increments (of 0.5) off.
    let (lin, config) = setup(24, [5.0, 5.0], 1e-6);
    let mut plant = lin.plant(vec![0.0, 0.0]);
    let f = lin.j.clone();
    let c0 = lin.c0.clone();
    plant.tamper = Some(Box::new(move |k, r| {
        (k == 6).then(|| {
            let jumped = [r[0] + 50.0, r[1]];
            let c = &c0 + &f * DVector::from_column_slice(&jumped);
            Observation::from_slices(c.as_slice(), &jumped)
        })
    }));
    let (failure, trace) = run(config, &mut plant);
    match &failure {
        Failure::GripperJump {
            observed,
            commanded,
            limit,
            samples,
        } => {
            assert!((*observed - 50.0).abs() < 1.0, "{observed}");
            assert!(*commanded <= 0.5 + 1e-12);
            assert!((*limit - (10.0 * 0.5 + commanded)).abs() < 1e-12);
            assert_eq!(*samples, 5);
        }
        other => panic!("{other}"),
    }
    // The jumped observation became no sample.
    assert_eq!(trace.samples.len(), 5);
    assert!(failure.to_string().contains("jumped"), "{failure}");
}

#[test]
fn wrong_shape() {
    let (lin, config) = setup(25, [5.0, 5.0], 1e-6);
    let mut plant = lin.plant(vec![0.0, 0.0]);
    plant.tamper = Some(Box::new(|k, r| {
        (k == 3).then(|| Observation::from_slices(&[0.0; 6], r))
    }));
    let (f, _) = run(config, &mut plant);
    assert_eq!(
        f,
        Failure::ObservationShape {
            field: "points".into(),
            expected: 9,
            got: 6
        }
    );
}

#[test]
fn plant_error_carries_the_message() {
    let (lin, config) = setup(26, [5.0, 5.0], 1e-6);
    let mut plant = lin.plant(vec![0.0, 0.0]);
    plant.refuse = Some(Box::new(|n, r| {
        (n == 7).then(|| format!("gripper move refused at x = {:.1}: joint limit", r[0]))
    }));
    let (f, _) = run(config, &mut plant);
    match f {
        Failure::Plant {
            operation,
            message,
            samples,
        } => {
            assert_eq!(operation, PlantOperation::Apply);
            assert_eq!(message, "gripper move refused at x = 2.0: joint limit");
            assert_eq!(samples, 7);
        }
        other => panic!("{other}"),
    }
}

#[test]
fn plant_error_reported_by_a_stepping_caller() {
    #[derive(Debug, thiserror::Error)]
    #[error("camera lost")]
    struct Outer(#[source] PlantError);

    let (lin, config) = setup(27, [5.0, 5.0], 1e-6);
    let mut planner = Planner::new(config, TestLs::boxed(M, 3 * NT)).unwrap();
    let r = [0.0, 0.0];
    assert!(matches!(
        planner.step(&Observation::from_slices(&lin.eval(&r), &r)),
        Command::Move { .. }
    ));
    let f = planner.report_plant_error(
        PlantOperation::Observe,
        &Outer(PlantError("usb timeout".into())),
    );
    assert!(
        matches!(&f, Failure::Plant { message, operation: PlantOperation::Observe, .. } if message == "camera lost: usb timeout")
    );
    assert!(matches!(planner.phase(), Phase::Failed(f) if Some(f) == planner.failure()));
    // Failure is sticky.
    assert_eq!(
        planner.step(&Observation::from_slices(&lin.eval(&r), &r)),
        Command::Failed(f)
    );
}

#[test]
fn forbidden_contact_of_a_goal() {
    let (lin, mut config) = setup(28, [8.0, 0.0], 1e-6);
    config.goals[0].forbidden = vec![ObstacleId(7)];
    let mut plant = lin.plant(vec![0.0, 0.0]);
    // Obstacle 1 is always touched (allowed); obstacle 7 once x > 4.
    plant.contacts = Some(Box::new(|_, r| {
        let mut c = vec![ObstacleId(1)];
        if r[0] > 4.0 {
            c.push(ObstacleId(7));
        }
        c
    }));
    let (f, trace) = run(config, &mut plant);
    match f {
        Failure::ForbiddenContact {
            obstacle,
            goal,
            samples,
            ..
        } => {
            assert_eq!((obstacle, goal), (ObstacleId(7), Some(0)));
            assert_eq!(samples, trace.samples.len());
            assert!(trace.samples.last().unwrap().r[0] > 4.0);
            assert!(trace.samples[trace.samples.len() - 2].r[0] <= 4.0);
        }
        other => panic!("{other}"),
    }
}

#[test]
fn forbidden_contact_global_during_initial_motion() {
    let (lin, mut config) = setup(29, [8.0, 0.0], 1e-6);
    config.forbidden = vec![ObstacleId(3)];
    let mut plant = lin.plant(vec![0.0, 0.0]);
    plant.contacts = Some(Box::new(
        |k, _| {
            if k >= 2 { vec![ObstacleId(3)] } else { vec![] }
        },
    ));
    let (f, _) = run(config, &mut plant);
    assert!(
        matches!(
            f,
            Failure::ForbiddenContact {
                obstacle: ObstacleId(3),
                goal: None,
                samples: 2,
                ..
            }
        ),
        "{f}"
    );
}

#[test]
fn estimator_failure_without_a_model() {
    // The initial motion moves one DOF only: rank 1 < 2, and there is no earlier model.
    let (lin, mut config) = setup(30, [5.0, 5.0], 1e-6);
    config.initial_paths = vec![vec![vec![3.0, 0.0]]];
    let (f, trace) = run(config.clone(), &mut lin.plant(vec![0.0, 0.0]));
    match &f {
        Failure::Estimator {
            estimator,
            stage,
            window_len,
            detail,
        } => {
            assert_eq!(estimator, "test-forward-ls");
            assert_eq!(*stage, EstimatorStage::InitialFit);
            assert_eq!(*window_len, 6);
            assert!(detail.contains("rank 1 < required 2"), "{detail}");
        }
        other => panic!("{other}"),
    }
    assert_eq!(trace.samples.len(), 6);
    // No initial motion at all: nothing to fit.
    config.initial_paths.clear();
    let (f, _) = run(config, &mut lin.plant(vec![0.0, 0.0]));
    assert!(
        matches!(&f, Failure::Estimator { stage: EstimatorStage::InitialFit, window_len: 0, detail, .. } if detail.contains("not enough samples")),
        "{f}"
    );
}

#[test]
fn zero_step_when_the_error_is_outside_the_model_range() {
    // Goal = the cable after the initial motion plus a displacement orthogonal to
    // every column of J: G (c_D - c) = 0.
    let (lin, mut config) = setup(31, [0.0, 0.0], 1e-6);
    let r_init = [2.0, 2.0];
    let svd = lin.j.clone().svd(true, false);
    let u = svd.u.unwrap();
    let full = nalgebra::DMatrix::<f64>::identity(9, 9) - &u * u.transpose();
    let v = full.column(0).normalize() * 3.0;
    let goal = DVector::from_vec(lin.eval(&r_init)) + v;
    config.goals[0].points = goal.as_slice().to_vec();
    let (f, _) = run(config, &mut lin.plant(vec![0.0, 0.0]));
    match f {
        Failure::ZeroStep {
            goal, norm, mse, ..
        } => {
            assert_eq!(goal, 0);
            assert!(norm < 1e-11);
            assert!((mse - 9.0 / 3.0).abs() < 1e-9);
        }
        other => panic!("{other}"),
    }
}

#[test]
fn invalid_configurations_name_the_field() {
    let (_, config) = setup(32, [0.0, 0.0], 1.0);
    type Mutation = Box<dyn Fn(&mut PlannerConfig)>;
    let cases: Vec<(Mutation, &str)> = vec![
        (Box::new(|c| c.goals.clear()), "goals"),
        (Box::new(|c| c.goals[0].eps = -1.0), "goals[0].eps"),
        (
            Box::new(|c| c.goals[0].points.pop().map(|_| ()).unwrap()),
            "goals[0].points",
        ),
        (Box::new(|c| c.n_max = 0), "n_max"),
        (Box::new(|c| c.t_max = 0), "t_max"),
        (Box::new(|c| c.step_bound = f64::NAN), "step_bound"),
        (Box::new(|c| c.sample_increment = 0.0), "sample_increment"),
        (Box::new(|c| c.min_step = Some(6.0)), "min_step"),
        (Box::new(|c| c.limits = vec![None]), "limits"),
        (Box::new(|c| c.initial_paths[0].clear()), "initial_paths[0]"),
        (
            Box::new(|c| c.initial_paths[0][1] = vec![1.0]),
            "initial_paths[0][1]",
        ),
        (
            Box::new(|c| {
                c.stall = Some(StallConfig {
                    window: 0,
                    min_relative_improvement: 0.1,
                })
            }),
            "stall.window",
        ),
    ];
    for (mutate, field) in cases {
        let mut c = config.clone();
        mutate(&mut c);
        let err = Planner::new(c, TestLs::boxed(M, 3 * NT)).unwrap_err();
        assert!(
            err.to_string().contains(&format!("`{field}`")),
            "{field}: {err}"
        );
    }
}
