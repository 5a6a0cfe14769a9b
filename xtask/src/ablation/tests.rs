//! The grid's tests: cell ids and seeds, the axes, failing cells, resumption and shards.

use super::*;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dlo-xtask-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn small_grid() -> Vec<Cell> {
    Axes {
        estimators: vec!["forward-ls".into(), "inverse-ls".into()],
        n_max: vec![300, 2000],
        ..Axes::one("task-a", "forward-ls", 300, 200)
    }
    .cells()
}

fn opts(out: PathBuf, threads: usize) -> GridOptions {
    GridOptions {
        out,
        threads,
        resume: false,
        shard: None,
        progress: false,
    }
}

/// cells.csv without its wall_seconds column, the one field that is timing.
fn csv_without_wall(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("cells.csv")).unwrap();
    text.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn thread_count_does_not_change_results() {
    let cells = small_grid();
    let (a, b) = (tmp("t1"), tmp("t2"));
    let runner = |c: &Cell| run_cell(c, Some(900), None, SharedSettings::default());
    run_grid(&cells, &opts(a.clone(), 1), &runner).unwrap();
    run_grid(&cells, &opts(b.clone(), 2), &runner).unwrap();
    let (ca, cb) = (csv_without_wall(&a), csv_without_wall(&b));
    assert_eq!(ca.lines().count(), cells.len() + 1);
    assert_eq!(ca, cb);
    // The per-cell records (trends included) are identical too, but for wall time.
    let ra = read_results(std::slice::from_ref(&a)).unwrap();
    let rb = read_results(std::slice::from_ref(&b)).unwrap();
    for (x, y) in ra.iter().zip(&rb) {
        assert_eq!(
            CellResult {
                wall_seconds: 0.0,
                ..x.clone()
            },
            CellResult {
                wall_seconds: 0.0,
                ..y.clone()
            }
        );
    }
    std::fs::remove_dir_all(&a).ok();
    std::fs::remove_dir_all(&b).ok();
}

#[test]
fn merged_shards_equal_the_unsharded_run() {
    let cells = small_grid();
    let (whole, s1, s2, merged) = (tmp("whole"), tmp("s1"), tmp("s2"), tmp("merged"));
    let runner = |c: &Cell| run_cell(c, Some(900), None, SharedSettings::default());
    run_grid(&cells, &opts(whole.clone(), 2), &runner).unwrap();
    for (k, dir) in [(1, &s1), (2, &s2)] {
        let mut o = opts(dir.clone(), 1);
        o.shard = Some((k, 2));
        let got = run_grid(&cells, &o, &runner).unwrap();
        assert_eq!(got.len(), cells.len() / 2);
    }
    let results = read_results(&[s1.clone(), s2.clone()]).unwrap();
    write_outputs(&merged, &results).unwrap();
    assert_eq!(csv_without_wall(&whole), csv_without_wall(&merged));
    for d in [whole, s1, s2, merged] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn a_failing_or_panicking_cell_does_not_stop_the_grid() {
    let mut cells = small_grid();
    cells.push(Cell {
        task: "task-a".into(),
        estimator: "no-such-estimator".into(),
        n_max: 300,
        t_max: 200,
        noise: Level(0.0),
        friction: Level(0.0),
        repeat: 0,
        decision: CONSTRAINED.into(),
        window: FIXED.into(),
        prior: NO_PRIOR.into(),
    });
    cells.sort();
    let out = tmp("fail");
    let runner = |c: &Cell| {
        if c.n_max == 2000 && c.estimator == "inverse-ls" {
            panic!("injected failure");
        }
        run_cell(c, Some(900), None, SharedSettings::default())
    };
    let results = run_grid(&cells, &opts(out.clone(), 2), &runner).unwrap();
    assert_eq!(results.len(), cells.len());
    let bad = results
        .iter()
        .find(|r| r.cell.estimator == "no-such-estimator")
        .unwrap();
    assert!(!bad.success);
    assert!(
        bad.failure
            .as_deref()
            .unwrap()
            .contains("unknown estimator")
    );
    let panicked = results
        .iter()
        .find(|r| r.cell.n_max == 2000 && r.cell.estimator == "inverse-ls")
        .unwrap();
    assert!(
        panicked
            .failure
            .as_deref()
            .unwrap()
            .contains("injected failure")
    );
    // The others ran.
    assert!(results.iter().filter(|r| r.samples > 0).count() >= 3);
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn an_unknown_task_is_a_failed_cell() {
    // A task that cannot load gives a failure, never a panic out of run_cell.
    let r = run_cell(
        &Cell {
            task: "no-such-task".into(),
            estimator: "forward-ls".into(),
            n_max: 10,
            t_max: 10,
            noise: Level(0.0),
            friction: Level(0.0),
            repeat: 0,
            decision: CONSTRAINED.into(),
            window: FIXED.into(),
            prior: NO_PRIOR.into(),
        },
        Some(10),
        None,
        SharedSettings::default(),
    );
    assert!(!r.success);
    assert!(r.failure.unwrap().contains("no-such-task"));
}

#[test]
fn noise_seeds_and_windows_are_grid_axes_with_their_own_ids_and_seeds() {
    let base = Axes::one("task-a", "forward-ls", 2000, 1000);
    let one = |noise: &[f64], seeds| {
        Axes {
            noise: noise.to_vec(),
            repeats: seeds,
            ..base.clone()
        }
        .cells()
    };
    // The noise-free grid keeps its ids (and so its seeds and results).
    assert_eq!(one(&[0.0], 1), base.cells());
    assert_eq!(one(&[0.0], 1)[0].id(), "task-a__forward-ls__n2000__t1000");
    let cells = one(&[0.0, 0.5], 3);
    assert_eq!(cells.len(), 6);
    let ids: std::collections::BTreeSet<String> = cells.iter().map(Cell::id).collect();
    assert_eq!(ids.len(), 6);
    let seeds: std::collections::BTreeSet<u64> = cells.iter().map(|c| c.seed(42)).collect();
    assert_eq!(seeds.len(), 6);
    assert!(ids.contains("task-a__forward-ls__n2000__t1000__s0.5__r2"));
    // The adaptive window is named in the id and the label; it sees the same
    // noise (seed) as the fixed one.
    let both = Axes {
        windows: vec![FIXED.into(), ADAPTIVE.into()],
        ..base.clone()
    }
    .cells();
    assert_eq!(both.len(), 2);
    let adaptive = both.iter().find(|c| c.window == ADAPTIVE).unwrap();
    assert_eq!(adaptive.id(), "task-a__forward-ls__n2000__t1000__adaptive");
    assert_eq!(adaptive.variant(), "forward-ls, adaptive");
    assert_eq!(adaptive.seed(42), both[0].seed(42));
}

#[test]
fn the_table_gives_success_over_seeds_per_noise_level() {
    let cells = Axes {
        noise: vec![0.0, 1.0],
        repeats: 2,
        ..Axes::one("task-a", "forward-ls", 2000, 1000)
    }
    .cells();
    let results: Vec<CellResult> = cells
        .iter()
        .map(|c| CellResult {
            success: !(c.noise.0 > 0.0 && c.repeat == 1),
            ..failed(c, String::new())
        })
        .collect();
    let md = table_md(&results);
    assert!(
        md.contains("| task-a | forward-ls | 2000 | 1000 | 2/2 | 1/2 |"),
        "{md}"
    );
    let out = tmp("noise-plot");
    write_outputs(&out, &results).unwrap();
    let svg = std::fs::read_to_string(out.join("success_noise.svg")).unwrap();
    assert!(svg.contains("task-a, forward-ls"));
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn resume_skips_finished_cells() {
    let cells = small_grid();
    let out = tmp("resume");
    let runner = |c: &Cell| run_cell(c, Some(900), None, SharedSettings::default());
    run_grid(&cells, &opts(out.clone(), 2), &runner).unwrap();
    let mut o = opts(out.clone(), 2);
    o.resume = true;
    let never = |_: &Cell| -> CellResult { panic!("a finished cell was run again") };
    let results = run_grid(&cells, &o, &never).unwrap();
    assert_eq!(results.len(), cells.len());
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn shard_parsing_and_seeds() {
    assert_eq!(parse_shard("2/8").unwrap(), (2, 8));
    assert!(parse_shard("0/8").is_err() && parse_shard("9/8").is_err());
    assert!(parse_shard("x").is_err());
    let c = &small_grid()[0];
    assert_eq!(c.seed(42), c.clone().seed(42));
    assert_ne!(c.seed(42), small_grid()[1].seed(42));
}

#[test]
fn friction_is_a_grid_axis_with_its_own_ids_the_same_seeds_and_a_table() {
    let base = Axes::one("task-a", "forward-ls", 2000, 1000);
    let cells = Axes {
        friction: vec![0.0, 0.3, 0.6],
        ..base.clone()
    }
    .cells();
    assert_eq!(cells.len(), 3);
    // mu = 0 keeps the frictionless cell's id; the others name mu and see its noise.
    assert_eq!(cells[0], base.cells()[0]);
    assert_eq!(cells[1].id(), "task-a__forward-ls__n2000__t1000__mu0.3");
    assert_eq!(cells[2].variant(), "forward-ls, mu 0.6");
    assert!(cells.iter().all(|c| c.seed(42) == cells[0].seed(42)));
    let results: Vec<CellResult> = cells
        .iter()
        .map(|c| CellResult {
            success: c.friction.0 < 0.5,
            samples: (10.0 * c.friction.0) as usize + 1,
            refits: 2,
            ..failed(c, String::new())
        })
        .collect();
    let md = table_md(&results);
    assert!(
        md.contains(
            "| task-a | forward-ls | 2000 | 1000 | 0 | 0 | success, 1, 2 | success, 4, 2 | fail, 7, 2 |"
        ),
        "{md}"
    );
    let csv = cells_csv(&results);
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .contains(",prior,friction,success,"),
        "{csv}"
    );
    assert!(csv.contains(",0.3,true,"), "{csv}");
    // A frictionless grid has no friction section.
    assert!(!table_md(&results[..1]).contains("Friction"));
}

#[test]
fn a_cell_with_friction_runs_with_it_on_the_board() {
    // Task C touches the board from its first goal: friction changes the run.
    let cell = |mu| Cell {
        friction: Level(mu),
        ..Axes::one("task-c", "forward-ls", 2000, 1000).cells()[0].clone()
    };
    let run = |mu| run_cell(&cell(mu), Some(300), None, SharedSettings::default());
    let (free, rough) = (run(0.0), run(0.3));
    assert_eq!(free.samples, 300, "{:?}", free.failure);
    assert_ne!(free.trend, rough.trend);
    // An out-of-range coefficient is a failed cell naming the option.
    let bad = run(11.0);
    assert!(bad.failure.unwrap().contains("friction"));
}
