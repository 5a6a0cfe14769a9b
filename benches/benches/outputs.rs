//! Cost of a run's outputs against the run itself, on Task C: the whole run (teaching
//! and the planner over the simulator, `dlo_scenario::run`), writing every output but
//! the animation (`RunRecord::write_with`, `animation: false`), and the animation
//! alone (`RunRecord::write_animation`, `animation.gif`). The target: the
//! animation costs at most 20 % of the run. Files go to a temporary folder.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use dlo_scenario::{RunOptions, RunRecord, WriteOptions};

fn task_c() -> RunRecord {
    let loaded = dlo_scenario::load("task-c").expect("built-in task");
    dlo_scenario::run(&loaded, &RunOptions::default(), &mut |_| {}).expect("task c runs")
}

fn outputs(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("dlo-bench-outputs-{}", std::process::id()));
    let record = task_c();
    let mut group = c.benchmark_group("task_c_outputs");
    group.sample_size(10);
    group.bench_function("run", |b| b.iter(|| black_box(task_c())));
    group.bench_function("write_without_animation", |b| {
        b.iter(|| {
            record
                .write_with(&dir, &WriteOptions { animation: false })
                .expect("written")
        })
    });
    group.bench_function("animation", |b| {
        b.iter(|| {
            record
                .write_animation(&dir.join("animation.gif"))
                .expect("written")
        })
    });
    group.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, outputs);
criterion_main!(benches);
