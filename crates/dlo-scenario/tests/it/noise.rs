//! The shipped tasks with a tracker's errors (Gaussian noise of 0.5 mm, and outliers
//! with hidden points), judged on the simulator's true shape; and the tracker's
//! determinism.

use crate::common;

use common::first_goals;
use dlo_scenario::spec::NoiseSpec;
use dlo_scenario::{LoadedScenario, RunOptions, load, run};

fn noise(std_dev: f64) -> NoiseSpec {
    NoiseSpec {
        std_dev,
        outlier_fraction: 0.0,
        outlier_magnitude: 0.0,
        missing_fraction: 0.0,
        gripper_std_dev: 0.0,
    }
}

fn noisy_run(loaded: &LoadedScenario, spec: NoiseSpec, seed: u64) -> dlo_scenario::RunRecord {
    let opts = RunOptions {
        noise: Some(spec),
        seed: Some(seed),
        ..RunOptions::default()
    };
    run(loaded, &opts, &mut |_| {}).expect("the scenario runs")
}

fn assert_reached_on_the_truth(record: &dlo_scenario::RunRecord) {
    let s = &record.summary;
    assert!(s.success, "{}", record.report());
    for g in &s.goals {
        let t = g.final_true_mse.expect("declared goals have a true MSE");
        assert!(
            g.declared && t <= g.threshold,
            "goal {}: true MSE {t}",
            g.index
        );
    }
    // One observation per sample, plus one per decision and per goal at most.
    let decisions: usize = s.goals.iter().map(|g| g.decisions).sum();
    assert!(s.observations <= s.total_samples + decisions + s.goals.len() + 1);
    assert_eq!(s.gripper_corrections, 0);
}

#[test]
fn task_a_and_b_reach_every_goal_at_half_a_millimetre() {
    for task in ["task-a", "task-b"] {
        let record = noisy_run(&load(task).unwrap(), noise(0.5), 1);
        assert_reached_on_the_truth(&record);
        // The planner saw the noise: its raw observations are off by about 3 sigma^2.
        let last = record.trace.samples.last().unwrap();
        assert!(last.observed_mse > last.mse, "{task}: {last:?}");
        assert!(record.sim.iter().all(|x| x.true_mse.is_finite()));
    }
}

#[test]
fn task_c_reaches_its_first_goals_with_outliers_and_hidden_points() {
    let spec = NoiseSpec {
        outlier_fraction: 0.02,
        outlier_magnitude: 10.0,
        missing_fraction: 0.05,
        ..noise(0.5)
    };
    let record = noisy_run(&first_goals("task-c", 3), spec, 2);
    assert_reached_on_the_truth(&record);
    let s = &record.summary;
    // 5 % of 85 points hidden in every observation; about 2 % rejected as outliers.
    assert_eq!(s.hidden_points, 4 * s.observations);
    let per_sample = s.rejected_points as f64 / s.total_samples as f64;
    assert!(
        (0.5..3.5).contains(&per_sample),
        "{per_sample} rejected per sample"
    );
}

#[test]
fn the_same_seed_gives_the_same_run_and_another_seed_another() {
    let loaded = first_goals("task-b", 1);
    let a = noisy_run(&loaded, noise(1.0), 5);
    let b = noisy_run(&loaded, noise(1.0), 5);
    let c = noisy_run(&loaded, noise(1.0), 6);
    assert_eq!(a.trace, b.trace);
    assert_eq!(a.trace_csv(), b.trace_csv());
    assert_ne!(a.trace, c.trace);
}

#[test]
fn without_noise_the_true_mse_is_what_the_planner_saw() {
    let loaded = load("task-a").unwrap();
    let record = run(&loaded, &RunOptions::default(), &mut |_| {}).unwrap();
    // Equal to rounding: the planner's and the run's MSE are two evaluations of the
    // same points (bit for bit in release builds).
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(1.0);
    let g = &record.summary.goals[0];
    assert!(close(g.final_true_mse.unwrap(), g.final_mse.unwrap()));
    assert_eq!(record.summary.hidden_points, 0);
    assert!(record.summary.noise.is_none());
    for (s, sim) in record.trace.samples.iter().zip(&record.sim) {
        assert!(close(s.mse, sim.true_mse), "{} vs {}", s.mse, sim.true_mse);
        assert_eq!(s.observed_mse, s.mse);
    }
}
