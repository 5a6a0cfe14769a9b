//! The planner with a tracker's errors: Gaussian noise larger than one increment's
//! motion, outliers and hidden points, on a smooth nonlinear plant. Without the shape
//! estimate the goal is out of reach (the observed MSE has a floor of `3 sigma^2`,
//! above the threshold); with it the goal is reached on the *true* shape.

use crate::common;

use common::{MapPlant, staircase};
use dlo_jacobian::EstimatorKind;
use dlo_planner::{Failure, Goal, Observation, Planner, PlannerConfig, ShapeFilterConfig, mse};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N_T: usize = 20;
const SIGMA: f64 = 0.5;

/// A cable of 20 points held at `s = 1` by a 2-DOF gripper, bending with it
/// nonlinearly: point `s` moves by `s r` plus a quadratic coupling.
fn cable(r: &[f64]) -> Vec<f64> {
    let (x, y) = (r[0], r[1]);
    (0..N_T)
        .flat_map(|i| {
            let s = (i + 1) as f64 / N_T as f64;
            [
                10.0 * s + s * x + 0.01 * s * s * x * y,
                s * y + 0.02 * s * (1.0 - s) * x * x,
                0.5 * s * (1.0 - s) * y,
            ]
        })
        .collect()
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.random::<f64>().max(1e-300);
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// The plant seen through a tracker: noise on every coordinate, `outliers` of them
/// 10 away, and a hidden run of `hidden` points that moves now and then.
fn tracked(seed: u64, outliers: f64, hidden: usize) -> MapPlant {
    let mut plant = MapPlant::new(vec![0.0, 0.0], cable);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut start = 3;
    plant.tamper = Some(Box::new(move |_, r| {
        let mut points = cable(r);
        for p in points.chunks_mut(3) {
            if rng.random_bool(outliers) {
                p[0] += 10.0;
            } else {
                p.iter_mut().for_each(|v| *v += SIGMA * gaussian(&mut rng));
            }
        }
        let mut visible = vec![true; N_T];
        if hidden > 0 {
            if rng.random_ratio(1, 100) {
                start = rng.random_range(0..=N_T - hidden);
            }
            for i in start..start + hidden {
                visible[i] = false;
                points[3 * i..3 * i + 3].fill(f64::NAN);
            }
        }
        let obs = Observation::from_slices(&points, r);
        Some(if hidden > 0 {
            obs.with_visible(visible)
        } else {
            obs
        })
    }));
    plant
}

const TARGET: [f64; 2] = [6.0, -4.0];
const EPS: f64 = 0.3;

fn config(filter: ShapeFilterConfig) -> PlannerConfig {
    let goal = Goal::new(cable(&TARGET), EPS);
    let mut c = PlannerConfig::new(
        vec![goal],
        vec![staircase(&[0.0, 0.0], 2.0)],
        common::THESIS_STEPS,
    );
    c.sample_increment = 0.05;
    c.step_bound = 2.0;
    c.n_max = 2000;
    c.t_max = 500;
    c.max_samples_per_goal = 20_000;
    c.shape_filter = filter;
    c
}

fn run(filter: ShapeFilterConfig, plant: &mut MapPlant) -> dlo_planner::Outcome {
    let estimator = EstimatorKind::ForwardLs
        .default_config()
        .build(2, 3 * N_T)
        .unwrap();
    Planner::new(config(filter), estimator).unwrap().run(plant)
}

#[test]
fn the_shape_estimate_reaches_what_the_raw_observations_cannot() {
    let mut raw_plant = tracked(1, 0.0, 0);
    let raw = run(ShapeFilterConfig::default(), &mut raw_plant);
    // The observed MSE cannot fall below about 3 sigma^2 = 0.75 > eps: the run stalls,
    // or, once its recoveries are spent, the model's step at the noise floor is zero.
    assert!(!raw.is_done(), "{:?}", raw.result);
    assert!(
        matches!(
            raw.result,
            Err(Failure::Stalled { .. }
                | Failure::GoalBudgetExhausted { .. }
                | Failure::ZeroStep { .. })
        ),
        "{:?}",
        raw.result
    );

    for seed in 1..=3 {
        let mut plant = tracked(seed, 0.0, 0);
        let outcome = run(ShapeFilterConfig::for_tracker(SIGMA), &mut plant);
        assert!(outcome.is_done(), "seed {seed}: {:?}", outcome.result);
        let truth = mse(&plant.cable(), &cable(&TARGET)).unwrap();
        assert!(truth <= EPS, "seed {seed}: true MSE {truth}");
        // The trace has both: the raw observation is the noisier one.
        let last = outcome.trace.samples.last().unwrap();
        assert!(last.observed_mse > last.mse, "{last:?}");
    }
}

#[test]
fn outliers_and_hidden_points_are_survived() {
    for seed in 1..=3 {
        let mut plant = tracked(seed, 0.02, 3);
        let outcome = run(ShapeFilterConfig::for_tracker(SIGMA), &mut plant);
        assert!(outcome.is_done(), "seed {seed}: {:?}", outcome.result);
        let truth = mse(&plant.cable(), &cable(&TARGET)).unwrap();
        assert!(truth <= EPS, "seed {seed}: true MSE {truth}");
        let samples = &outcome.trace.samples;
        assert!(samples.iter().all(|s| s.hidden == 3));
        let rejected: usize = samples.iter().map(|s| s.rejected).sum();
        // 2 % of 20 points per observation are outliers.
        let expected = 0.02 * (N_T * samples.len()) as f64;
        assert!(
            (0.5 * expected..1.5 * expected).contains(&(rejected as f64)),
            "{rejected} rejected, about {expected} outliers"
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_trace() {
    let once = || {
        run(
            ShapeFilterConfig::for_tracker(SIGMA),
            &mut tracked(7, 0.02, 3),
        )
        .trace
    };
    assert_eq!(once(), once());
}

#[test]
fn hidden_points_may_be_nan_but_visible_ones_may_not() {
    let estimator = || {
        EstimatorKind::ForwardLs
            .default_config()
            .build(2, 3 * N_T)
            .unwrap()
    };
    let mut planner =
        Planner::new(config(ShapeFilterConfig::for_tracker(SIGMA)), estimator()).unwrap();
    let mut points = cable(&[0.0, 0.0]);
    points[0] = f64::NAN;
    let mut visible = vec![true; N_T];
    visible[0] = false;
    let obs = Observation::from_slices(&points, &[0.0, 0.0]).with_visible(visible.clone());
    assert!(matches!(
        planner.step(&obs),
        dlo_planner::Command::Move { .. }
    ));
    assert!(
        planner
            .shape_estimate()
            .unwrap()
            .iter()
            .all(|v| v.is_finite())
    );

    let mut planner =
        Planner::new(config(ShapeFilterConfig::for_tracker(SIGMA)), estimator()).unwrap();
    visible[0] = true;
    let obs = Observation::from_slices(&points, &[0.0, 0.0]).with_visible(visible);
    let dlo_planner::Command::Failed(f) = planner.step(&obs) else {
        panic!("a NaN in a visible point must fail");
    };
    assert!(
        matches!(f, Failure::NonFiniteObservation { index: 0, .. }),
        "{f}"
    );

    let mut planner =
        Planner::new(config(ShapeFilterConfig::for_tracker(SIGMA)), estimator()).unwrap();
    let obs = Observation::from_slices(&points, &[0.0, 0.0]).with_visible(vec![false; N_T]);
    let dlo_planner::Command::Failed(f) = planner.step(&obs) else {
        panic!("nothing visible must fail");
    };
    assert_eq!(
        f,
        Failure::NothingVisible {
            points: N_T,
            samples: 0
        }
    );

    let mut planner =
        Planner::new(config(ShapeFilterConfig::for_tracker(SIGMA)), estimator()).unwrap();
    let obs = Observation::from_slices(&points, &[0.0, 0.0]).with_visible(vec![true; 3]);
    let dlo_planner::Command::Failed(f) = planner.step(&obs) else {
        panic!("a mask of the wrong length must fail");
    };
    assert!(
        matches!(
            f,
            Failure::ObservationShape {
                expected: N_T,
                got: 3,
                ..
            }
        ),
        "{f}"
    );
}
