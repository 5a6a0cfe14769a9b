//! Cost of one observation taken into the planner's shape estimate
//! (`dlo_planner::ShapeEstimate::step`: predict with the local model, fade, gate and
//! update every point) at the tasks' resolutions (N_t = 48 and 85, m = 4), with a
//! tracker of 1 mm noise, 2 % outliers of 10 mm and a hidden run of 5 % of the points.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dlo_planner::{ShapeEstimate, ShapeFilterConfig};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const M: usize = 4;

/// A cable of `nt` points along x; a forward model that moves point `i` with the
/// gripper's translation, weighted by its arc fraction.
fn scene(nt: usize) -> (DVector<f64>, DMatrix<f64>) {
    let c = DVector::from_fn(3 * nt, |k, _| {
        if k % 3 == 0 {
            2.0 * (k / 3) as f64
        } else {
            0.0
        }
    });
    let a = DMatrix::from_fn(3 * nt, M, |row, col| {
        let w = (row / 3) as f64 / nt as f64;
        if row % 3 == col { w } else { 0.01 * w }
    });
    (c, a)
}

/// 64 observations to cycle through: noise, outliers and one hidden run each.
fn observations(nt: usize, c: &DVector<f64>) -> Vec<(DVector<f64>, Vec<bool>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let hidden = (0.05 * nt as f64).round() as usize;
    (0..64)
        .map(|_| {
            let mut z = c.map(|v| v + (rng.random::<f64>() - 0.5) * 3.4);
            for i in 0..nt {
                if rng.random_bool(0.02) {
                    z[3 * i] += 10.0;
                }
            }
            let start = rng.random_range(0..=nt - hidden);
            let mut visible = vec![true; nt];
            for v in &mut visible[start..start + hidden] {
                *v = false;
            }
            (z, visible)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("shape_estimate");
    for nt in [48, 85] {
        let (cable, a) = scene(nt);
        let obs = observations(nt, &cable);
        let mut est =
            ShapeEstimate::new(ShapeFilterConfig::for_tracker(1.0), &cable, &vec![true; nt])
                .expect("a valid first observation");
        est.set_forward(a).expect("a finite model");
        let dr = DVector::from_element(M, 0.0);
        let mut k = 0;
        group.bench_function(BenchmarkId::new("step", nt), |b| {
            b.iter(|| {
                let (z, visible) = &obs[k % obs.len()];
                k += 1;
                black_box(
                    est.step(black_box(&dr), black_box(z), visible)
                        .expect("valid"),
                )
            });
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
