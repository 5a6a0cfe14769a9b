//! Bad input never panics: each malformed scenario gets exit code 2 and a message
//! that names what is wrong.

use std::path::PathBuf;
use std::process::Command;

const BASE: &str = include_str!("../../../../scenarios/task_a.ron");

fn dlo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dlo"))
}

fn scratch_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dlo-cli-malformed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A malformed variant of Task A: replace `from` (which must occur) by `to`.
struct Case {
    name: &'static str,
    from: &'static str,
    to: &'static str,
    /// A fragment the error message must contain.
    expect: &'static str,
}

const CASES: &[Case] = &[
    Case {
        name: "syntax: missing comma",
        from: "tracking_points: 48,",
        to: "tracking_points: 48",
        expect: "Expected comma",
    },
    Case {
        name: "syntax: unclosed paren",
        from: "gravity: (0.0, 0.0, -981.0),",
        to: "gravity: (0.0, 0.0, -981.0,",
        expect: "task.ron:",
    },
    Case {
        name: "unknown top-level field",
        from: "seed: 42,",
        to: "seed: 42, colour: 3,",
        expect: "colour",
    },
    Case {
        name: "unknown cable field",
        from: "radius: 2.5,",
        to: "radius: 2.5, diameter: 5.0,",
        expect: "diameter",
    },
    Case {
        name: "unknown estimator field",
        from: "RecursiveLeastSquares()",
        to: "RecursiveLeastSquares(forgeting: 0.9)",
        expect: "forgeting",
    },
    Case {
        name: "wrong type",
        from: "nodes: 48,",
        to: "nodes: \"many\",",
        expect: "task.ron:",
    },
    Case {
        name: "missing field",
        from: "tracking_points: 48,",
        to: "",
        expect: "tracking_points",
    },
    Case {
        name: "negative radius",
        from: "radius: 2.5,",
        to: "radius: -2.5,",
        expect: "cable.radius",
    },
    Case {
        name: "zero length",
        from: "length: 97.6,",
        to: "length: 0.0,",
        expect: "cable.length",
    },
    Case {
        name: "too few nodes",
        from: "nodes: 48,",
        to: "nodes: 2,",
        expect: "cable.nodes",
    },
    Case {
        name: "zero Young's modulus",
        from: "youngs_modulus: 1.5e4,",
        to: "youngs_modulus: 0.0,",
        expect: "cable.youngs_modulus",
    },
    Case {
        name: "Poisson ratio too large",
        from: "PoissonRatio(0.5)",
        to: "PoissonRatio(0.7)",
        expect: "cable.shear",
    },
    Case {
        name: "negative density",
        from: "LinearDensity(0.0238095238)",
        to: "LinearDensity(-1.0)",
        expect: "cable.mass",
    },
    Case {
        name: "one tracking point",
        from: "tracking_points: 48,",
        to: "tracking_points: 1,",
        expect: "tracking_points",
    },
    Case {
        name: "duplicate actuated DOF",
        from: "actuated: [X, Y, Z, Yaw],",
        to: "actuated: [X, Y, Z, Z],",
        expect: "grippers[0].actuated",
    },
    Case {
        name: "inverted limit",
        from: "min: 15.0, max: 45.0",
        to: "min: 45.0, max: 15.0",
        expect: "grippers[0].limits[0].min",
    },
    Case {
        name: "initial pose outside limit",
        from: "min: 15.0, max: 45.0",
        to: "min: 20.0, max: 45.0",
        expect: "within the limit",
    },
    Case {
        name: "waypoint of wrong length",
        from: "[[20.0, 20.0, 30.0, 45.0]]",
        to: "[[20.0, 20.0, 30.0]]",
        expect: "initial_motions[0].waypoints[0]",
    },
    Case {
        name: "empty path",
        from: "[[20.0, 20.0, 30.0, 45.0]]",
        to: "[]",
        expect: "initial_motions[0].waypoints",
    },
    Case {
        name: "threshold count",
        from: "thresholds: [3.0],",
        to: "thresholds: [3.0, 2.0],",
        expect: "goals.thresholds",
    },
    Case {
        name: "negative threshold",
        from: "thresholds: [3.0],",
        to: "thresholds: [-1.0],",
        expect: "goals.thresholds[0]",
    },
    Case {
        name: "zero n_max",
        from: "n_max: 2000,",
        to: "n_max: 0,",
        expect: "planner.n_max",
    },
    Case {
        name: "zero t_max",
        from: "t_max: 1000,",
        to: "t_max: 0,",
        expect: "planner.t_max",
    },
    Case {
        name: "zero step bound",
        from: "step_bound: 5.0,",
        to: "step_bound: 0.0,",
        expect: "planner.step_bound",
    },
    Case {
        name: "min step above bound",
        from: "step_bound: 5.0,",
        to: "step_bound: 5.0, min_step: 6.0,",
        expect: "planner.min_step",
    },
    Case {
        name: "dof scales of wrong length",
        from: "step_bound: 5.0,",
        to: "step_bound: 5.0, dof_scales: [1.0],",
        expect: "planner.dof_scales",
    },
    Case {
        name: "negative noise",
        from: "seed: 42,",
        to: "seed: 42, noise: NoiseSpec(std_dev: -1.0),",
        expect: "noise.std_dev",
    },
    Case {
        name: "outlier fraction above 1",
        from: "seed: 42,",
        to: "seed: 42, noise: NoiseSpec(std_dev: 0.5, outlier_fraction: 1.5, outlier_magnitude: 10.0),",
        expect: "noise.outlier_fraction",
    },
    Case {
        name: "infinite outlier magnitude",
        from: "seed: 42,",
        to: "seed: 42, noise: NoiseSpec(std_dev: 0.5, outlier_fraction: 0.1, outlier_magnitude: inf),",
        expect: "noise.outlier_magnitude",
    },
    Case {
        name: "every point missing",
        from: "seed: 42,",
        to: "seed: 42, noise: NoiseSpec(std_dev: 0.5, missing_fraction: 1.0),",
        expect: "noise.missing_fraction",
    },
    Case {
        name: "negative gripper noise",
        from: "seed: 42,",
        to: "seed: 42, noise: NoiseSpec(std_dev: 0.5, gripper_std_dev: -0.1),",
        expect: "noise.gripper_std_dev",
    },
    Case {
        name: "unknown noise field",
        from: "seed: 42,",
        to: "seed: 42, noise: NoiseSpec(std_dev: 0.5, outliers: 0.1),",
        expect: "outliers",
    },
    Case {
        name: "zero outlier gate",
        from: "step_bound: 5.0,",
        to: "step_bound: 5.0, shape_filter: ShapeFilterConfig(measurement_std: 0.5, gate: 0.0),",
        expect: "shape_filter.gate",
    },
    Case {
        name: "degenerate convex mesh",
        from: "obstacles: [],",
        to: "obstacles: [ObstacleSpec(name: \"m\", shape: ConvexMesh(points: [(0.0, 0.0, 0.0)]), pose: PoseSpec(x: 0.0, y: 0.0, z: 0.0))],",
        expect: "obstacles[0].shape.points",
    },
    Case {
        name: "negative peg radius",
        from: "obstacles: [],",
        to: "obstacles: [ObstacleSpec(name: \"p\", shape: Cylinder(radius: -1.0, height: 10.0), pose: PoseSpec(x: 0.0, y: 0.0, z: 5.0))],",
        expect: "obstacles[0].shape.radius",
    },
    Case {
        name: "two grippers on one end",
        from: "end: End,",
        to: "end: Start,",
        expect: "grippers[1].end",
    },
    Case {
        name: "clamps farther apart than the cable",
        from: "pose: PoseSpec(x: 100.0, y: 50.0, z: 19.0, yaw: 0.0),",
        to: "pose: PoseSpec(x: 300.0, y: 50.0, z: 19.0, yaw: 0.0),",
        expect: "`grippers[1].pose` = (300, 50, 19): the grippers start",
    },
    Case {
        name: "goal below the table",
        from: "waypoints: [[55.0, 10.0, 30.0, 135.0]],",
        to: "waypoints: [[55.0, 10.0, -5.0, 135.0]],",
        expect: "`goals.waypoints[0]` = [55.0, 10.0, -5.0, 135.0]: puts gripper `left` at z = -5",
    },
    Case {
        name: "goal out of the cable's reach",
        from: "waypoints: [[55.0, 10.0, 30.0, 135.0]],",
        to: "waypoints: [[-300.0, 10.0, 30.0, 135.0]],",
        expect: "farther than cable.length",
    },
    Case {
        name: "goal that cannot be taught (a ball at the waypoint)",
        from: "obstacles: [],",
        to: "obstacles: [ObstacleSpec(name: \"b\", shape: Ball(radius: 3.0), pose: PoseSpec(x: 55.0, y: 10.0, z: 30.0))],",
        expect: "cannot be taught",
    },
    Case {
        name: "missing goal file",
        from: "goals: Taught(\n        waypoints: [[55.0, 10.0, 30.0, 135.0]],",
        to: "goals: Csv(\n        files: [\"no-such-goal.csv\"],",
        expect: "no-such-goal.csv",
    },
    Case {
        name: "a fraction where a count is expected",
        from: "nodes: 48,",
        to: "nodes: 48.0,",
        expect: "expected a whole number",
    },
    Case {
        name: "a count beyond its type's range",
        from: "nodes: 48,",
        to: "nodes: 18446744073709551616,",
        expect: "`nodes`: the number is out of the range of its type",
    },
    Case {
        name: "tracking points beyond the limit",
        from: "tracking_points: 48,",
        to: "tracking_points: 100000,",
        expect: "`tracking_points` = 100000: must be at most 5000",
    },
    Case {
        name: "nodes beyond the limit",
        from: "nodes: 48,",
        to: "nodes: 3000000,",
        expect: "`cable.nodes` = 3000000: must be at most",
    },
    Case {
        name: "window beyond the memory limit",
        from: "n_max: 2000,",
        to: "n_max: 9223372036854775807,",
        expect: "`planner.n_max` = 9223372036854775807: must be at most 2000000",
    },
    Case {
        name: "budget beyond the limit",
        from: "max_samples_total: 120000,",
        to: "max_samples_total: 18446744073709551615,",
        expect: "planner.max_samples_total",
    },
    Case {
        name: "name that escapes results",
        from: "name: \"task-a\",",
        to: "name: \"..\",",
        expect: "`name` = ..",
    },
    Case {
        name: "over-long name",
        from: "name: \"task-a\",",
        to: "name: \"aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa\",",
        expect: "`name` = 265 characters",
    },
    Case {
        name: "step bound of 1e19",
        from: "step_bound: 5.0,",
        to: "step_bound: 1e19,",
        expect: "planner.step_bound",
    },
    Case {
        name: "huge yaw waypoint",
        from: "waypoints: [[55.0, 10.0, 30.0, 135.0]],",
        to: "waypoints: [[55.0, 10.0, 30.0, 1e11]],",
        expect: "goals.waypoints[0]",
    },
    Case {
        name: "tiny teaching step",
        from: "thresholds: [3.0],",
        to: "thresholds: [3.0], step: 1e-9,",
        expect: "goals.step = 0.000000001",
    },
    Case {
        name: "unknown field of taught goals",
        from: "thresholds: [3.0],",
        to: "thresholds: [3.0], stepp: 1.0,",
        expect: "stepp",
    },
    Case {
        name: "unknown field of a shape",
        from: "obstacles: [],",
        to: "obstacles: [ObstacleSpec(name: \"p\", shape: Cylinder(radius: 1.0, height: 10.0, hieght: 3.0), pose: PoseSpec(x: 0.0, y: 0.0, z: 5.0))],",
        expect: "hieght",
    },
    Case {
        name: "huge coordinate",
        from: "pose: PoseSpec(x: 100.0, y: 50.0, z: 19.0, yaw: 0.0),",
        to: "pose: PoseSpec(x: 1e300, y: 50.0, z: 19.0, yaw: 0.0),",
        expect: "grippers[1].pose.x",
    },
];

#[test]
fn malformed_scenarios_exit_2_with_a_clear_message() {
    assert!(CASES.len() >= 20);
    let dir = scratch_dir();
    let mut failures = Vec::new();
    for case in CASES {
        assert!(
            BASE.contains(case.from),
            "case `{}`: pattern not found in task_a.ron",
            case.name
        );
        let text = BASE.replacen(case.from, case.to, 1);
        let path = dir.join("task.ron");
        std::fs::write(&path, text).unwrap();
        // `run` for the cases that need the simulator, `check` for the others: both
        // must refuse with exit code 2.
        let sub = if case.name.contains("taught") {
            "run"
        } else {
            "check"
        };
        let mut cmd = dlo();
        cmd.args([sub, path.to_str().unwrap()]);
        if sub == "run" {
            cmd.arg("--out").arg(dir.join("out"));
        }
        let out = cmd.output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let code = out.status.code();
        if code != Some(2) || !stderr.contains(case.expect) || stderr.contains("panicked") {
            failures.push(format!(
                "case `{}`: exit {code:?}, stderr:\n{stderr}",
                case.name
            ));
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn missing_file_exits_2() {
    let out = dlo()
        .args(["check", "/no/such/scenario.ron"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cannot read scenario file"), "{stderr}");
}

#[test]
fn unknown_task_name_exits_2() {
    let out = dlo().args(["check", "task-z"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("task-a, task-b, task-c"), "{stderr}");
}

#[test]
fn builtin_tasks_check_ok() {
    for task in ["task-a", "task-b", "task-c"] {
        let out = dlo().args(["check", task]).output().unwrap();
        assert!(
            out.status.success(),
            "{task}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn help_on_every_command() {
    for args in [
        vec!["--help"],
        vec!["run", "--help"],
        vec!["check", "--help"],
        vec!["equilibrium", "--help"],
        vec!["list", "--help"],
    ] {
        let out = dlo().args(&args).output().unwrap();
        assert!(out.status.success(), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"));
    }
}

#[test]
fn bad_noise_flags_exit_2_naming_the_flag() {
    let dir = scratch_dir().join("flags");
    for (args, expect) in [
        (&["--noise=-1"][..], "noise.std_dev"),
        (&["--noise", "0.5", "--outliers", "0.1"][..], "--outliers"),
        (
            &["--noise", "0.5", "--missing", "1.0"][..],
            "noise.missing_fraction",
        ),
        (&["--estimator", "magic"][..], "--estimator"),
    ] {
        let out = dlo()
            .args(["run", "task-a", "--quiet", "--out"])
            .arg(&dir)
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A scenario file that is not a regular file, too big, or has a byte-order mark.
#[test]
fn odd_files_are_refused_or_read_without_blocking() {
    let dir = scratch_dir().join("files");
    std::fs::create_dir_all(&dir).unwrap();
    let check = |path: &std::path::Path| {
        let out = dlo().arg("check").arg(path).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    let (code, err, _) = check(&dir);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("folder"), "{err}");
    #[cfg(unix)]
    for dev in ["/dev/zero", "/dev/urandom"] {
        let (code, err, _) = check(std::path::Path::new(dev));
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains("not a regular file"), "{err}");
    }
    #[cfg(unix)]
    {
        let fifo = dir.join("fifo.ron");
        let made = Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            let (code, err, _) = check(&fifo);
            assert_eq!(code, Some(2), "{err}");
            assert!(err.contains("not a regular file"), "{err}");
        }
    }
    let big = dir.join("big.ron");
    std::fs::write(&big, " ".repeat(5 << 20)).unwrap();
    let (code, err, _) = check(&big);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("limit"), "{err}");
    let bom = dir.join("bom.ron");
    std::fs::write(&bom, format!("\u{feff}{BASE}")).unwrap();
    let (code, err, _) = check(&bom);
    assert_eq!(code, Some(0), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `dlo check c.ron` checks the file `c.ron` when there is one, and says so.
#[test]
fn a_file_wins_over_a_builtin_name() {
    let dir = scratch_dir().join("named");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("c.ron"), BASE).unwrap();
    let out = dlo()
        .current_dir(&dir)
        .args(["check", "c.ron"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.starts_with("c.ron: ok"), "{stdout}");
    assert!(stdout.contains("task-a"), "{stdout}");
    // Without the file, the name is the built-in task C.
    std::fs::remove_file(dir.join("c.ron")).unwrap();
    let out = dlo()
        .current_dir(&dir)
        .args(["check", "c.ron"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.starts_with("builtin:task-c: ok"), "{stdout}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `--out` at an existing file fails before the run, not after it.
#[test]
fn an_output_folder_that_is_a_file_fails_before_the_run() {
    let dir = scratch_dir().join("out-file");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("taken");
    std::fs::write(&file, "x").unwrap();
    let out = dlo()
        .args(["run", "task-c", "--quiet", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("not a folder"), "{stderr}");
    // Nothing ran: no report on stdout.
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Goal files: a FIFO, a folder, comment lines before the header, unknown columns.
#[test]
fn goal_files_are_read_safely() {
    let dir = scratch_dir().join("goals");
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = BASE.replacen(
        "goals: Taught(\n        waypoints: [[55.0, 10.0, 30.0, 135.0]],",
        "goals: Csv(\n        files: [\"goal.csv\"],",
        1,
    );
    std::fs::write(dir.join("task.ron"), scenario).unwrap();
    let check = || {
        let out = dlo()
            .arg("check")
            .arg(dir.join("task.ron"))
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let rows: String = (0..48).map(|k| format!("{k}.0,0.0,19.0\n")).collect();
    std::fs::write(
        dir.join("goal.csv"),
        format!("# taught by hand\nx,y,z\n{rows}"),
    )
    .unwrap();
    let (code, err) = check();
    assert_eq!(code, Some(0), "{err}");
    std::fs::write(dir.join("goal.csv"), format!("x,y,z,w\n{rows}")).unwrap();
    let (code, err) = check();
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("line 1") && err.contains("x,y,z,w"), "{err}");
    std::fs::remove_file(dir.join("goal.csv")).unwrap();
    std::fs::create_dir(dir.join("goal.csv")).unwrap();
    let (code, err) = check();
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("folder"), "{err}");
    #[cfg(unix)]
    {
        std::fs::remove_dir(dir.join("goal.csv")).unwrap();
        let made = Command::new("mkfifo").arg(dir.join("goal.csv")).status();
        if made.is_ok_and(|s| s.success()) {
            let (code, err) = check();
            assert_eq!(code, Some(2), "{err}");
            assert!(err.contains("not a regular file"), "{err}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The inverse model's d x d matrices: a bound with a message saying what it costs.
#[test]
fn the_inverse_model_refuses_thousands_of_tracking_points() {
    let dir = scratch_dir().join("inverse");
    std::fs::create_dir_all(&dir).unwrap();
    let text = BASE
        .replacen("tracking_points: 48,", "tracking_points: 1000,", 1)
        .replacen("RecursiveLeastSquares()", "InverseLeastSquares()", 1);
    assert!(text.contains("InverseLeastSquares()"));
    std::fs::write(dir.join("task.ron"), text).unwrap();
    let out = dlo()
        .arg("check")
        .arg(dir.join("task.ron"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("`tracking_points` = 1000") && stderr.contains("GB here"),
        "{stderr}"
    );
    // The same through --estimator: the library's bound, naming d and its cost.
    let text = BASE.replacen("tracking_points: 48,", "tracking_points: 1000,", 1);
    std::fs::write(dir.join("task.ron"), text).unwrap();
    let out = dlo()
        .arg("run")
        .arg(dir.join("task.ron"))
        .args(["--quiet", "--estimator", "inverse-ls", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("`d` = 3000 is too large"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_full_or_closed_stdout_is_an_error_or_a_quiet_end_never_a_panic() {
    // `dlo check task-a > /dev/full`: the write fails; exit 2 with the reason.
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full");
    if let Ok(full) = full {
        let out = dlo()
            .args(["check", "task-a"])
            .stdout(full)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains("cannot write to stdout"), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    // `dlo list | head -c 1`: the reader goes away; the command ends quietly.
    let mut child = dlo()
        .arg("list")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(0), "{stderr}");
}
