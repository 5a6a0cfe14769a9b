//! The Rust side of what `benches/python/binding_overhead.py` times through the
//! Python package: a whole planner run on a linear plant (the step calls only) and a
//! batch fit (`record` of n samples, then one refit), at N_t = 85, m = 4. The data
//! are closed-form (sines, no random generator) so that the Python script builds the
//! same ones; it reads this bench's criterion estimates and prints the differences.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use dlo_jacobian::{EstimatorConfig, SampleWindow, record};
use dlo_planner::{Command, Goal, Observation, Planner, PlannerConfig, StepSizes};
use nalgebra::{DMatrix, DVector};

const M: usize = 4;
const NT: usize = 85;

/// A cable-like forward Jacobian (d x 4), closed-form (the Python script's
/// `jacobian()`): translation weight (1 - t)^2 along the cable, a yaw lever arm
/// growing with t, and a small sine-pattern coupling.
fn jacobian() -> DMatrix<f64> {
    let d = 3 * NT;
    DMatrix::from_fn(d, M, |row, k| {
        let (p, i) = (row / 3, row % 3);
        let t = p as f64 / (NT - 1) as f64;
        let w = (1.0 - t).powi(2);
        let mut a = 0.1 * (1.0 + row as f64 + 7.0 * k as f64).sin();
        if k == i {
            a += w;
        }
        if k == 3 && i == 0 {
            a -= 200.0 * t * w;
        }
        if k == 3 && i == 1 {
            a += 100.0 * t * w;
        }
        a
    })
}

/// The planner of the run: two goals of the linear plant `c = A r`, four initial
/// waypoints, the library's defaults otherwise (inverse least squares).
fn planner(a: &DMatrix<f64>) -> Planner {
    let goal = |r: [f64; 4], eps| Goal::new((a * DVector::from_column_slice(&r)).as_slice(), eps);
    let goals = vec![
        goal([10.0, -5.0, 3.0, 0.05], 1e-3),
        goal([-4.0, 6.0, 8.0, -0.03], 1e-3),
    ];
    let paths = vec![vec![
        vec![1.0, 0.0, 0.0, 0.0],
        vec![1.0, 1.0, 0.0, 0.0],
        vec![1.0, 1.0, 1.0, 0.0],
        vec![1.0, 1.0, 1.0, 0.01],
    ]];
    let steps = StepSizes {
        step_bound: 5.0,
        sample_increment: 0.05,
    };
    let mut config = PlannerConfig::new(goals, paths, steps);
    config.n_max = 2000;
    config.t_max = 1000;
    let estimator = EstimatorConfig::default().build(M, 3 * NT).unwrap();
    Planner::new(config, estimator).unwrap()
}

/// One run to the end; returns the time spent in `step` and the number of steps.
fn run(a: &DMatrix<f64>) -> (Duration, usize) {
    let mut planner = planner(a);
    let mut r = DVector::<f64>::zeros(M);
    let (mut spent, mut steps) = (Duration::ZERO, 0);
    loop {
        let points = a * &r;
        let obs = Observation::from_slices(points.as_slice(), r.as_slice());
        let start = Instant::now();
        let command = planner.step(&obs);
        spent += start.elapsed();
        steps += 1;
        match command {
            Command::Move { dr } => r += dr,
            Command::GoalReached { .. } => {}
            Command::Done => return (spent, steps),
            Command::Failed(f) => panic!("the bench run failed: {f}"),
        }
    }
}

/// `n` samples: closed-form increments of ~0.05 mm / 5e-4 rad, `dc = A dr` plus
/// noise in `[-5e-4, 5e-4)` from a golden-ratio (Weyl) sequence over the entries,
/// which keeps `dC` of full rank (the Python script's `samples()`). Row-major
/// `(n, m)`, `(n, d)`.
fn samples(a: &DMatrix<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let d = 3 * NT;
    let (mut dr_all, mut dc_all) = (Vec::with_capacity(n * M), Vec::with_capacity(n * d));
    for k in 0..n {
        let kf = k as f64;
        let dr = [
            0.05 * (0.7 * kf + 0.3).sin(),
            0.05 * (1.3 * kf + 1.1).sin(),
            0.05 * (2.9 * kf + 0.2).sin(),
            5e-4 * (0.37 * kf + 2.0).sin(),
        ];
        let dc = a * DVector::from_column_slice(&dr);
        dr_all.extend_from_slice(&dr);
        dc_all.extend(
            dc.iter()
                .enumerate()
                .map(|(j, v)| v + 1e-3 * (weyl((k * d + j) as f64) - 0.5)),
        );
    }
    (dr_all, dc_all)
}

/// The fractional part of `i` times the golden ratio's conjugate.
fn weyl(i: f64) -> f64 {
    let x = i * 0.618_033_988_749_894_9;
    x - x.floor()
}

/// What `dlo.fit` does after reading its arrays: a window of `n`, every sample
/// recorded, one refit.
fn fit(dr: &[f64], dc: &[f64], n: usize) -> DMatrix<f64> {
    let d = 3 * NT;
    let mut estimator = EstimatorConfig::default().build(M, d).unwrap();
    let mut window = SampleWindow::new(M, d, n).unwrap();
    for (r, c) in dr.chunks_exact(M).zip(dc.chunks_exact(d)) {
        record(&mut window, estimator.as_mut(), r, c).unwrap();
    }
    estimator.refit(&window).unwrap();
    estimator.inverse().unwrap().clone()
}

fn bench(c: &mut Criterion) {
    let a = jacobian();
    let (_, steps) = run(&a);
    eprintln!("python_binding: the planner run takes {steps} steps");
    let mut group = c.benchmark_group("python_binding");
    group.sample_size(20);
    // One iteration is one whole run; only the step calls are timed.
    group.bench_function("planner_run_nt85", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| run(black_box(&a)).0).sum())
    });
    let n = 5000;
    let (dr, dc) = samples(&a, n);
    group.bench_function("fit_n5000_nt85", |b| {
        b.iter(|| black_box(fit(black_box(&dr), black_box(&dc), n)))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
