//! `dlo run`'s outputs from the command line: the animation by default,
//! `--no-animation`, and `--rerun FILE` with the `rerun` feature (rejected without);
//! `dlo teach`'s goal files.

use std::path::{Path, PathBuf};
use std::process::Command;

fn dlo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dlo"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dlo-cli-outputs-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    dir
}

fn run_task_a(out: &Path, extra: &[&str]) -> std::process::Output {
    dlo()
        .args(["run", "task-a", "--quiet", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("dlo runs")
}

#[test]
fn run_writes_the_animation_unless_told_not_to() {
    let with = scratch("with");
    let out = run_task_a(&with, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let gif = std::fs::read(with.join("animation.gif")).expect("animation.gif");
    assert_eq!(&gif[..6], b"GIF89a");
    for f in [
        "cable.csv",
        "grippers.csv",
        "trace.csv",
        "mse.svg",
        "shapes.svg",
    ] {
        assert!(with.join(f).exists(), "{f} missing");
    }
    let without = scratch("without");
    let out = run_task_a(&without, &["--no-animation"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!without.join("animation.gif").exists());
    // The same run either way.
    let trace = |d: &Path| std::fs::read_to_string(d.join("trace.csv")).unwrap();
    assert_eq!(trace(&with), trace(&without));
    std::fs::remove_dir_all(&with).ok();
    std::fs::remove_dir_all(&without).ok();
}

#[cfg(feature = "rerun")]
#[test]
fn rerun_flag_writes_a_recording() {
    let dir = scratch("rerun");
    let file = dir.join("task-a.rrd");
    let out = run_task_a(&dir, &["--no-animation", "--rerun", file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&file).expect("the recording");
    assert_eq!(&bytes[..4], b"RRF2", "an .rrd file");
    assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(feature = "rerun")]
#[test]
fn rerun_file_in_a_missing_folder_is_refused_before_the_run() {
    let dir = scratch("rerun-missing");
    let file = dir.join("no-such-folder").join("x.rrd");
    let out = run_task_a(&dir, &["--no-animation", "--rerun", file.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("does not exist"), "{stderr}");
    // Refused before the run: no summary was written.
    assert!(!dir.join("summary.json").exists());
}

#[cfg(not(feature = "rerun"))]
#[test]
fn rerun_flag_needs_the_feature() {
    let dir = scratch("no-rerun");
    let out = run_task_a(&dir, &["--rerun", "x.rrd"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rerun"));
}

/// `dlo teach SCENARIO --out OUT`.
fn teach(scenario: &str, out: &Path) -> std::process::Output {
    dlo()
        .args(["teach", scenario, "--out"])
        .arg(out)
        .output()
        .expect("dlo runs")
}

#[test]
fn teach_writes_each_goal_as_a_csv_file_and_prints_the_goals_entry() {
    let dir = scratch("teach");
    let out = teach("task-b", &dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for k in 1..=3 {
        let text = std::fs::read_to_string(dir.join(format!("goal_{k}.csv"))).unwrap();
        // A header and Task B's 48 tracking points.
        assert_eq!(text.lines().count(), 49, "goal_{k}.csv");
        assert!(text.starts_with("x,y,z\n"));
    }
    assert!(!dir.join("goal_4.csv").exists());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("goals: Csv(") && stdout.contains("thresholds: [3.0, 3.0, 3.0]"));
    // A scenario that does not load is an input error (exit 2), and writes nothing.
    let missing = scratch("teach-missing");
    let out = teach("no-such-task.ron", &missing);
    assert_eq!(out.status.code(), Some(2));
    assert!(!missing.exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_second_run_into_the_same_folder_leaves_nothing_of_the_first() {
    // Task D (5 goals, the animation) and then Task A (1 goal, no animation) into one
    // folder: only Task A's goal file is left, and no animation.
    let dir = scratch("second-run");
    let first = dlo()
        .args(["run", "task-d", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .expect("dlo runs");
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert!(dir.join("goals").join("goal_5.csv").is_file());
    assert!(dir.join("animation.gif").is_file());
    let second = run_task_a(&dir, &["--no-animation"]);
    assert!(
        second.status.success(),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    let mut goals: Vec<String> = std::fs::read_dir(dir.join("goals"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    goals.sort();
    assert_eq!(goals, ["goal_1.csv"]);
    assert!(!dir.join("animation.gif").exists());
    std::fs::remove_dir_all(&dir).ok();
}
