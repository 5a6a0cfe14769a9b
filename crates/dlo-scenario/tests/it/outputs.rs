//! What a run leaves to look at: `cable.csv` and `grippers.csv` (one block per
//! snapshot, one per decision), `animation.gif` (decodes, one frame per snapshot up
//! to the cap, small), `shapes.svg` (every obstacle's outline in every panel), and
//! never over a file the scenario reads.

use crate::common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use common::first_goals;
use dlo_planner::Event;
use dlo_scenario::plot::{MAX_FRAMES, frame_indices};
use dlo_scenario::spec::{ObstacleSpec, PoseSpec, ShapeSpec};
use dlo_scenario::{Moment, RunOptions, RunRecord, WriteOptions, run};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dlo-outputs-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

/// Task C's first two goals: obstacles, initial motions, a few decisions.
fn task_c_two_goals() -> RunRecord {
    let loaded = first_goals("task-c", 2);
    let record = run(&loaded, &RunOptions::default(), &mut |_| {}).expect("runs");
    assert!(record.summary.success, "{}", record.report());
    record
}

/// The rows of a long-form CSV as maps from column to field.
fn rows(csv: &str) -> Vec<BTreeMap<String, String>> {
    let mut lines = csv.lines();
    let header: Vec<String> = lines
        .next()
        .expect("a header")
        .split(',')
        .map(String::from)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

#[test]
fn cable_csv_has_one_block_of_n_t_rows_per_decision() {
    let record = task_c_two_goals();
    let dir = tmp("cable");
    record
        .write_with(&dir, &WriteOptions { animation: false })
        .unwrap();
    assert!(!dir.join("animation.gif").exists(), "no animation asked");
    let n_t = record.initial.len();
    let cable = rows(&std::fs::read_to_string(dir.join("cable.csv")).unwrap());
    assert_eq!(cable.len(), n_t * record.snapshots.len());
    // Blocks of N_t rows, points 0..N_t in order, one (sample, event) per block.
    let mut blocks: Vec<(usize, String, String)> = Vec::new();
    for block in cable.chunks(n_t) {
        let key = |r: &BTreeMap<String, String>| (r["sample"].clone(), r["event"].clone());
        assert!(block.iter().all(|r| key(r) == key(&block[0])));
        for (k, r) in block.iter().enumerate() {
            assert_eq!(r["point"], k.to_string());
            for c in ["x", "y", "z"] {
                assert!(r[c].parse::<f64>().unwrap().is_finite());
            }
        }
        let b = &block[0];
        blocks.push((
            b["sample"].parse().unwrap(),
            b["event"].clone(),
            b["goal"].clone(),
        ));
    }
    // One decision block per decision of the trace, at its sample and goal.
    let decisions: Vec<(usize, String)> = record
        .trace
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Decision { sample, goal, .. } => Some((*sample, (goal + 1).to_string())),
            _ => None,
        })
        .collect();
    let decision_blocks: Vec<(usize, String)> = blocks
        .iter()
        .filter(|b| b.1 == "decision")
        .map(|b| (b.0, b.2.clone()))
        .collect();
    assert!(decisions.len() >= 2, "{} decisions", decisions.len());
    assert_eq!(decision_blocks, decisions);
    // Each goal's end: the cable when it was reached is the achieved shape.
    let reached: Vec<_> = record
        .snapshots
        .iter()
        .filter(|s| s.moment == Moment::GoalReached)
        .collect();
    assert_eq!(reached.len(), 2);
    for s in reached {
        let g = s.goal.unwrap();
        assert_eq!(Some(&s.tracking), record.achieved[g].as_ref());
    }
    assert_eq!(blocks.first().unwrap().1, "start");
    assert_eq!(blocks.last().unwrap().1, "end");
    assert!(
        blocks.windows(2).all(|w| w[0].0 <= w[1].0),
        "in sample order"
    );
    // grippers.csv: one row per gripper per snapshot; the fixed gripper never moves.
    let grippers = rows(&std::fs::read_to_string(dir.join("grippers.csv")).unwrap());
    assert_eq!(grippers.len(), 2 * record.snapshots.len());
    let right: Vec<_> = grippers
        .iter()
        .filter(|r| r["gripper"] == "right")
        .collect();
    assert_eq!(right.len(), record.snapshots.len());
    assert!(right.iter().all(|r| r["x"] == "178.5" && r["yaw"] == "0.0"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_animation_decodes_with_one_frame_per_snapshot_up_to_the_cap() {
    let mut record = task_c_two_goals();
    let dir = tmp("gif");
    let path = dir.join("animation.gif");
    let frames = record.write_animation(&path).unwrap();
    assert_eq!(frames, record.snapshots.len().min(MAX_FRAMES));
    assert_eq!(decoded_frames(&path), frames);
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(size < 5_000_000, "{size} bytes");
    // A longer run shows MAX_FRAMES evenly spaced snapshots.
    let many: Vec<_> = record
        .snapshots
        .iter()
        .cycle()
        .take(1000)
        .cloned()
        .collect();
    record.snapshots = many;
    assert_eq!(record.write_animation(&path).unwrap(), MAX_FRAMES);
    assert_eq!(decoded_frames(&path), MAX_FRAMES);
    assert_eq!(frame_indices(1000, MAX_FRAMES).len(), MAX_FRAMES);
    std::fs::remove_dir_all(&dir).ok();
}

/// Decodes every frame (each within the logical screen) and counts them.
fn decoded_frames(path: &std::path::Path) -> usize {
    let file = std::fs::File::open(path).unwrap();
    let mut decoder = gif::DecodeOptions::new().read_info(file).unwrap();
    let (w, h) = (decoder.width(), decoder.height());
    assert_eq!(w, 480);
    let mut n = 0;
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert!(frame.left + frame.width <= w && frame.top + frame.height <= h);
        n += 1;
    }
    n
}

#[test]
fn shapes_svg_draws_every_obstacle_kind_in_every_panel() {
    let mut loaded = first_goals("task-b", 1);
    let pose = |x: f64, y: f64, yaw: f64| PoseSpec {
        x,
        y,
        z: 60.0,
        roll: 0.0,
        pitch: 0.0,
        yaw,
    };
    // Far above the cable: drawn, never touched.
    let extra = [
        ShapeSpec::Cuboid {
            half_extents: [4.0, 2.0, 2.0],
        },
        ShapeSpec::Capsule {
            radius: 2.0,
            height: 8.0,
        },
        ShapeSpec::Ball { radius: 3.0 },
        ShapeSpec::ConvexMesh {
            points: vec![[0.0; 3], [6.0, 0.0, 0.0], [0.0, 6.0, 0.0], [0.0, 0.0, 6.0]],
        },
    ];
    for (k, shape) in extra.into_iter().enumerate() {
        loaded.scenario.obstacles.push(ObstacleSpec {
            name: format!("extra-{k}"),
            shape,
            pose: pose(20.0 * k as f64, 150.0, 30.0),
            forbidden: false,
            friction: 0.0,
        });
    }
    let record = run(&loaded, &RunOptions::default(), &mut |_| {}).expect("runs");
    let dir = tmp("shapes");
    record
        .write_with(&dir, &WriteOptions { animation: false })
        .unwrap();
    let svg = std::fs::read_to_string(dir.join("shapes.svg")).unwrap();
    let panels = record.shape_panels().len();
    let obstacles = loaded.scenario.obstacles.len();
    assert_eq!(svg.matches("<polygon").count(), panels * obstacles);
    // The turned cuboid is a 4-gon, the tetrahedron seen from above a triangle.
    let outlines: Vec<usize> = record
        .scene
        .obstacles
        .iter()
        .map(|o| o.outline().len())
        .collect();
    assert_eq!(outlines[obstacles - 4], 4);
    assert_eq!(outlines[obstacles - 1], 3);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_run_never_writes_over_a_goal_file_its_scenario_reads() {
    let out = tmp("inputs");
    let goal = out.join("goals").join("goal_1.csv");
    let other = tmp("inputs-other");
    let mut loaded = first_goals("task-a", 1);
    let taught = dlo_scenario::teach_goals(&loaded).unwrap();
    dlo_scenario::output::write_points_csv(&goal, &taught.goals[0]).unwrap();
    loaded.scenario.goals = dlo_scenario::spec::GoalsSpec::Csv {
        files: vec![goal.display().to_string()],
        thresholds: vec![3.0],
    };
    match dlo_scenario::prepare_out_dir(&loaded, &out, &[]) {
        Err(dlo_scenario::ScenarioError::Output { path, detail }) => {
            assert!(path.ends_with("goal_1.csv"), "{path}");
            assert!(detail.contains("reads this file"), "{detail}");
        }
        other => panic!("expected Output, got {other:?}"),
    }
    // Another folder is fine, unless a further output (a recording) is the input.
    dlo_scenario::prepare_out_dir(&loaded, &other, &[]).unwrap();
    assert!(dlo_scenario::prepare_out_dir(&loaded, &other, &[goal.as_path()]).is_err());
    // The input is untouched.
    let back = dlo_scenario::output::read_points_csv(&goal, taught.goals[0].len()).unwrap();
    assert_eq!(back, taught.goals[0]);
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&other).ok();
}
