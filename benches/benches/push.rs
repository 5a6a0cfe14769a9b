//! Per-sample cost of `dlo_jacobian::record` (window push + estimator observe)
//! into a full window (n_max = 5000, N_t = 85, m = 4), for every estimator.
//! Includes the eviction of the oldest sample. Single-threaded.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dlo_benches::cable_samples;
use dlo_jacobian::{EstimatorKind, SampleWindow, record};

const M: usize = 4;

fn bench_push(c: &mut Criterion) {
    let (nt, n) = (85usize, 5000usize);
    let d = 3 * nt;
    // The refit bench's data (rank 4 plus 1e-3 noise).
    let data = cable_samples(11, nt, n + 1024, 1e-3);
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
