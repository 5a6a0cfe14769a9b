//! The shipped tasks run end to end, reproducibly, and write their outputs.

use crate::common;

use common::first_goals;
use std::path::PathBuf;

use dlo_scenario::{LoadedScenario, RunOptions, Simulation, load, parse, run, teach};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dlo-scenario-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn quiet_run(loaded: &LoadedScenario) -> dlo_scenario::RunRecord {
    run(loaded, &RunOptions::default(), &mut |_| {}).expect("the scenario runs")
}

#[test]
fn task_a_reaches_its_goal_and_writes_every_output() {
    let loaded = load("task-a").unwrap();
    let record = quiet_run(&loaded);
    let s = &record.summary;
    assert!(s.success, "{}", record.report());
    assert!(s.failure.is_none());
    assert_eq!(s.goals.len(), 1);
    let g = &s.goals[0];
    assert!(g.reached && g.final_mse.unwrap() <= g.threshold);
    assert!(
        g.initial_mse.unwrap() > 10.0 * g.threshold,
        "the task is not trivial"
    );
    assert!(s.max_penetration <= 0.01 * loaded.scenario.cable.radius);
    assert_eq!(record.sim.len(), s.total_samples);

    let dir = tmp("task-a");
    record.write(&dir).unwrap();
    for f in ["trace.csv", "summary.json", "mse.svg", "shapes.svg"] {
        let meta = std::fs::metadata(dir.join(f)).unwrap_or_else(|_| panic!("{f} missing"));
        assert!(meta.len() > 100, "{f} is empty");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "success",
        "goals",
        "total_samples",
        "failure",
        "wall_seconds",
        "max_penetration",
    ] {
        assert!(json.get(key).is_some(), "summary.json lacks `{key}`");
    }
    for key in [
        "index",
        "threshold",
        "initial_mse",
        "final_mse",
        "reached",
        "samples",
        "refits",
    ] {
        assert!(json["goals"][0].get(key).is_some(), "goal lacks `{key}`");
    }
    let csv = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(csv.lines().count(), s.total_samples + 1);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn same_seed_gives_identical_traces_with_sensor_noise() {
    let text = dlo_scenario::BUILTIN[0]
        .2
        .replace("seed: 42,", "seed: 7, noise: NoiseSpec(std_dev: 0.05),");
    let scenario = parse(&text, "noisy").unwrap();
    let loaded = LoadedScenario {
        scenario,
        base_dir: None,
        origin: "noisy".into(),
    };
    let opts = RunOptions {
        max_samples_total: Some(1500),
        ..RunOptions::default()
    };
    let a = run(&loaded, &opts, &mut |_| {}).unwrap();
    let b = run(&loaded, &opts, &mut |_| {}).unwrap();
    assert!(a.summary.total_samples > 1000);
    assert_eq!(a.trace_csv(), b.trace_csv());
    // A different seed gives a different trace: the noise is really there.
    let c = run(
        &loaded,
        &RunOptions {
            seed: Some(8),
            ..opts.clone()
        },
        &mut |_| {},
    )
    .unwrap();
    assert_ne!(a.trace_csv(), c.trace_csv());
}

#[test]
fn goals_from_csv_files_equal_the_taught_ones() {
    let loaded = load("task-a").unwrap();
    let sim = Simulation::new(&loaded.scenario, 0).unwrap();
    let taught = teach(&loaded, &sim).unwrap();
    let dir = tmp("csv-goals");
    std::fs::create_dir_all(&dir).unwrap();
    dlo_scenario::output::write_points_csv(&dir.join("goal1.csv"), &taught[0]).unwrap();
    let text = dlo_scenario::BUILTIN[0].2.replace(
        "goals: Taught(\n        waypoints: [[55.0, 10.0, 30.0, 135.0]],",
        "goals: Csv(\n        files: [\"goal1.csv\"],",
    );
    let path = dir.join("task.ron");
    std::fs::write(&path, text).unwrap();
    let from_csv = dlo_scenario::load_file(&path).unwrap();
    let read = teach(&from_csv, &sim).unwrap();
    assert_eq!(read, taught);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn task_b_reaches_all_three_goals_around_the_peg() {
    let loaded = load("task-b").unwrap();
    let record = quiet_run(&loaded);
    assert!(record.summary.success, "{}", record.report());
    assert_eq!(record.summary.goals.len(), 3);
    assert!(record.summary.max_penetration <= 0.01 * loaded.scenario.cable.radius);
}

/// The first three goals of Task C (the whole task runs in `dlo run task-c`; it is
/// cut here to keep the debug-build test short).
#[test]
fn task_c_first_three_goals_between_the_pegs() {
    let loaded = first_goals("task-c", 3);
    let record = quiet_run(&loaded);
    assert!(record.summary.success, "{}", record.report());
    assert_eq!(record.summary.decision, "constrained");
    assert_eq!(record.summary.gripper_corrections, 0);
    assert!(record.summary.goals.iter().all(|g| g.reached));
    assert!(record.summary.max_penetration <= 0.01 * loaded.scenario.cable.radius);
}

#[test]
fn the_zero_step_refit_is_on_by_default_and_can_be_turned_off() {
    // Short runs (a few hundred samples): the setting reaches the planner and the summary.
    let loaded = load("task-a").unwrap();
    let short = RunOptions {
        max_samples_total: Some(300),
        ..RunOptions::default()
    };
    let on = run(&loaded, &short, &mut |_| {}).unwrap();
    assert!(on.summary.refit_on_zero_step);
    let off = run(
        &loaded,
        &RunOptions {
            refit_on_zero_step: Some(false),
            ..short.clone()
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(!off.summary.refit_on_zero_step);
    // From the scenario file as well.
    let mut strict = loaded.clone();
    strict.scenario.planner.refit_on_zero_step = Some(false);
    let from_file = run(&strict, &short, &mut |_| {}).unwrap();
    assert!(!from_file.summary.refit_on_zero_step);
}

#[test]
fn taught_goals_written_as_csv_give_the_same_run() {
    // `dlo teach`'s files and `goals:` entry, read back by Task B in place of its
    // teaching waypoints: the same goals bit for bit, so the same run.
    let loaded = load("task-b").unwrap();
    let taught = dlo_scenario::teach_goals(&loaded).unwrap();
    assert_eq!(taught.goals.len(), 3);
    assert_eq!(taught.thresholds, [3.0, 3.0, 3.0]);
    let dir = tmp("teach");
    std::fs::create_dir_all(&dir).unwrap();
    let files = taught.write(&dir).unwrap();
    assert_eq!(files, ["goal_1.csv", "goal_2.csv", "goal_3.csv"]);
    let text = dlo_scenario::BUILTIN[1].2;
    let start = text.find("    goals: Taught(").unwrap();
    let end = start + text[start..].find("\n    ),\n").unwrap() + "\n    ),\n".len();
    let text = format!(
        "{}    {}\n{}",
        &text[..start],
        taught.csv_spec(&dir),
        &text[end..]
    );
    let path = dir.join("task_b_csv.ron");
    std::fs::write(&path, text).unwrap();
    let from_csv = dlo_scenario::load_file(&path).unwrap();
    assert!(matches!(
        from_csv.scenario.goals,
        dlo_scenario::spec::GoalsSpec::Csv { .. }
    ));
    let (a, b) = (quiet_run(&loaded), quiet_run(&from_csv));
    assert!(b.summary.success, "{}", b.report());
    assert_eq!(a.trace_csv(), b.trace_csv());
    std::fs::remove_dir_all(&dir).ok();
}
