//! Cost of one constrained decision (`dlo_planner::ConstrainedDecision::decide`) on
//! the shipped scenes' real constraints: Task C (m = 4, N_t = 85, the board and two
//! pegs) and Task D (m = 8, two grippers, N_t = 85), with the gripper(s) moved next
//! to the pegs and the model's step pointing into them, so that the programme is
//! solved (`towards`); and the same scene with the step pointing away (`away`: on
//! Task C the step scaled to the bound keeps every row and no solve runs; on Task D
//! the model's predicted cable motion still meets a peg and the programme is
//! solved). The model is an inverse least-squares fit on a random linear plant
//! (rows of the tracking points through `G`'s pseudo-inverse). Single-threaded.
//! What binds and how many iterations it took is printed to stderr at the start.
//! Each case is measured cold (`decide`: a new solver) and `kept` (`decide_with`: the
//! solver kept from the previous decision of the same shape, as the planner does).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use dlo_jacobian::{Estimator, EstimatorConfig, SampleWindow, record};
use dlo_planner::{
    ConstrainedDecision, Constraints, DecisionCache, DecisionProblem, DofLimit, Observation, Plant,
};
use dlo_scenario::Simulation;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A scene at a pose near the pegs, its constraints and a fitted model.
struct Case {
    r: DVector<f64>,
    constraints: Constraints,
    estimator: Box<dyn Estimator>,
    limits: Vec<Option<DofLimit>>,
    scales: Vec<f64>,
}

/// Drives `task`'s simulator to `pose` in small steps and fits an inverse model on
/// 400 random samples of a random linear plant of the task's dimensions.
fn case(task: &str, pose: &[f64]) -> Case {
    let loaded = dlo_scenario::load(task).expect("built-in task");
    let mut sim = Simulation::new(&loaded.scenario, 42).expect("scene");
    let from = sim.r();
    let steps = 400;
    for k in 1..=steps {
        let t = k as f64 / steps as f64;
        let r: Vec<f64> = from
            .iter()
            .zip(pose)
            .map(|(a, b)| a + (b - a) * t)
            .collect();
        sim.move_to(&r).expect("the path to the pose is admissible");
    }
    let obs: Observation = sim.observe().expect("observation");
    let (m, d) = (sim.m(), 3 * sim.n_t());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let a = DMatrix::from_fn(d, m, |_, _| rng.random::<f64>() * 2.0 - 1.0);
    let mut window = SampleWindow::new(m, d, 400).expect("window");
    let mut estimator = EstimatorConfig::default().build(m, d).expect("estimator");
    for _ in 0..400 {
        let dr = DVector::from_fn(m, |_, _| 0.05 * (rng.random::<f64>() * 2.0 - 1.0));
        let dc = &a * &dr;
        record(
            &mut window,
            estimator.as_mut(),
            dr.as_slice(),
            dc.as_slice(),
        )
        .expect("sample");
    }
    estimator.refit(&window).expect("fit");
    let mut limits = vec![None; m];
    for z in (2..m).step_by(4) {
        limits[z] = Some(DofLimit::new(15.0, 45.0));
    }
    Case {
        r: obs.gripper.clone(),
        constraints: obs.constraints.expect("the simulator supplies constraints"),
        estimator,
        limits,
        scales: vec![1.0; m],
    }
}

/// A step of length `length` per gripper towards (`sign` = 1) or away from the
/// nearest of `pegs` in the horizontal plane.
fn towards(r: &DVector<f64>, pegs: &[(f64, f64)], sign: f64, length: f64) -> DVector<f64> {
    let mut dr = DVector::zeros(r.len());
    for g in 0..r.len() / 4 {
        let (x, y) = (r[4 * g], r[4 * g + 1]);
        let (px, py) = pegs
            .iter()
            .copied()
            .min_by(|a, b| {
                let da = (a.0 - x).hypot(a.1 - y);
                let db = (b.0 - x).hypot(b.1 - y);
                da.total_cmp(&db)
            })
            .expect("pegs");
        let n = (px - x).hypot(py - y);
        dr[4 * g] = sign * length * (px - x) / n;
        dr[4 * g + 1] = sign * length * (py - y) / n;
    }
    dr
}

fn bench_case(c: &mut Criterion, name: &str, case: &Case, pegs: &[(f64, f64)]) {
    let settings = ConstrainedDecision::default();
    for (label, sign) in [("towards", 1.0), ("away", -1.0)] {
        let proposal = towards(&case.r, pegs, sign, 20.0);
        let error = DVector::zeros(case.estimator.dims().1);
        let problem = DecisionProblem {
            proposal: &proposal,
            error: &error,
            r: &case.r,
            scales: &case.scales,
            step_bound: 5.0,
            min_step: None,
            limits: &case.limits,
            constraints: Some(&case.constraints),
            estimator: case.estimator.as_ref(),
        };
        let d = settings.decide(&problem).expect("a decision");
        eprintln!(
            "{name}/{label}: {} rows + {} point clearances -> {} programme rows, {} iterations, active {:?}",
            case.constraints.rows.len(),
            case.constraints.points.len(),
            d.rows,
            d.iterations,
            d.active
        );
        c.bench_function(&format!("decision/{name}/{label}"), |b| {
            b.iter(|| black_box(settings.decide(black_box(&problem))))
        });
        // What the planner does: the solver kept from the previous decision of the
        // same shape.
        let mut cache = DecisionCache::default();
        c.bench_function(&format!("decision/{name}/{label}/kept"), |b| {
            b.iter(|| black_box(settings.decide_with(black_box(&problem), &mut cache)))
        });
    }
}

fn decision(c: &mut Criterion) {
    let task_c = case("task-c", &[80.0, 60.0, 30.0, 0.0]);
    bench_case(c, "task-c-m4", &task_c, &[(90.0, 50.0), (80.0, 80.0)]);
    let task_d = case(
        "task-d",
        &[
            62.0,
            52.0,
            30.0,
            30f64.to_radians(),
            118.0,
            52.0,
            30.0,
            (-30f64).to_radians(),
        ],
    );
    bench_case(c, "task-d-m8", &task_d, &[(70.0, 45.0), (110.0, 45.0)]);
}

criterion_group!(benches, decision);
criterion_main!(benches);
