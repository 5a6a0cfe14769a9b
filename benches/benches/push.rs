//! Per-sample cost of `dlo_jacobian::record` (window push + estimator observe)
//! into a full window (n_max = 5000, N_t = 85, m = 4), for every estimator.
//! Includes the eviction of the oldest sample. Single-threaded.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dlo_jacobian::{EstimatorKind, SampleWindow, record};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const M: usize = 4;

fn unit(rng: &mut ChaCha8Rng) -> f64 {
    rng.random::<f64>() * 2.0 - 1.0
}

/// The same cable-like data as the refit bench (rank 4 plus 1e-3 noise).
fn samples(seed: u64, nt: usize, n: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = 3 * nt;
    let mut a = DMatrix::zeros(d, M);
    for p in 0..nt {
        let t = p as f64 / (nt - 1) as f64;
        let w = (1.0 - t).powi(2);
        for i in 0..3 {
            a[(3 * p + i, i)] = w;
            for k in 0..M {
                a[(3 * p + i, k)] += 0.1 * unit(&mut rng);
            }
        }
        a[(3 * p, 3)] += -200.0 * t * w;
        a[(3 * p + 1, 3)] += 100.0 * t * w;
    }
    (0..n)
        .map(|_| {
            let dr = [
                0.05 * unit(&mut rng),
                0.05 * unit(&mut rng),
                0.05 * unit(&mut rng),
                5e-4 * unit(&mut rng),
            ];
            let mut dc = &a * nalgebra::DVector::from_column_slice(&dr);
            dc.iter_mut().for_each(|v| *v += 1e-3 * unit(&mut rng));
            (dr.to_vec(), dc.as_slice().to_vec())
        })
        .collect()
}

fn bench_push(c: &mut Criterion) {
    let (nt, n) = (85usize, 5000usize);
    let d = 3 * nt;
    let data = samples(11, nt, n + 1024);
    let mut group = c.benchmark_group("push");
    for kind in EstimatorKind::ALL {
        let mut w = SampleWindow::new(M, d, n).unwrap();
        let mut est = kind.default_config().build(M, d).unwrap();
        for (dr, dc) in &data[..n] {
            record(&mut w, est.as_mut(), dr, dc).unwrap();
        }
        est.refit(&w).unwrap();
        let extra = &data[n..];
        let mut i = 0;
        group.bench_with_input(
            BenchmarkId::new(kind.name(), format!("n{n}_nt{nt}")),
            &(),
            |b, _| {
                b.iter(|| {
                    let (dr, dc) = &extra[i % extra.len()];
                    i += 1;
                    black_box(record(&mut w, est.as_mut(), black_box(dr), black_box(dc)).unwrap())
                })
            },
        );
    }
    // The window alone, for reference.
    let mut w = SampleWindow::new(M, d, n).unwrap();
    for (dr, dc) in &data[..n] {
        w.push(dr, dc).unwrap();
    }
    let mut i = 0;
    group.bench_with_input(
        BenchmarkId::new("window-only", format!("n{n}_nt{nt}")),
        &(),
        |b, _| {
            b.iter(|| {
                let (dr, dc) = &data[n + i % 1024];
                i += 1;
                black_box(w.push(black_box(dr), black_box(dc)).unwrap())
            })
        },
    );
    group.finish();
}

criterion_group!(benches, bench_push);
criterion_main!(benches);
