//! Refit cost of every `dlo-jacobian` estimator on a full window of synthetic
//! cable-like data (rank 4 plus small noise), for the window sizes and cable
//! resolutions of the thesis's tasks (n_max 1000 to 6000, N_t 48 and 85, m = 4).
//! Single-threaded (the estimators use faer with `Par::Seq`).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dlo_jacobian::{
    Estimator, EstimatorKind, InverseLeastSquares, InverseLsConfig, SampleWindow, record,
};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const M: usize = 4;

/// Uniform in [-1, 1) (rand only; no rand_distr in the bench crate).
fn unit(rng: &mut ChaCha8Rng) -> f64 {
    rng.random::<f64>() * 2.0 - 1.0
}

/// A cable-like forward Jacobian (d x 4): point p of N_t, at arc fraction t,
/// follows the gripper's translation with weight (1 - t) and swings with its
/// yaw with a lever arm growing along the cable, plus a small random part.
fn cable_jacobian(rng: &mut ChaCha8Rng, nt: usize) -> DMatrix<f64> {
    let d = 3 * nt;
    let mut a = DMatrix::zeros(d, M);
    for p in 0..nt {
        let t = p as f64 / (nt - 1) as f64;
        let w = (1.0 - t).powi(2);
        for i in 0..3 {
            a[(3 * p + i, i)] = w;
            for k in 0..M {
                a[(3 * p + i, k)] += 0.1 * unit(rng);
            }
        }
        // Yaw (rad) swings the x, y coordinates over a lever of up to 200 mm.
        a[(3 * p, 3)] += -200.0 * t * w;
        a[(3 * p + 1, 3)] += 200.0 * t * w * 0.5;
    }
    a
}

/// `n` samples: dr of ~0.05 mm / 0.0005 rad per tick, dc = A dr + 1e-3 mm noise.
fn samples(seed: u64, nt: usize, n: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let a = cable_jacobian(&mut rng, nt);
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

fn filled(kind: EstimatorKind, nt: usize, n: usize) -> (SampleWindow, Box<dyn Estimator>) {
    let d = 3 * nt;
    let mut w = SampleWindow::new(M, d, n).unwrap();
    let mut est = kind.default_config().build(M, d).unwrap();
    for (dr, dc) in samples(7, nt, n) {
        record(&mut w, est.as_mut(), &dr, &dc).unwrap();
    }
    // Recursive estimators initialise at their first refit.
    est.refit(&w).unwrap();
    (w, est)
}

fn bench_refit(c: &mut Criterion) {
    let mut group = c.benchmark_group("refit");
    for kind in EstimatorKind::ALL {
        for nt in [48usize, 85] {
            for n in [1000usize, 2000, 5000, 6000] {
                let (w, mut est) = filled(kind, nt, n);
                group.bench_with_input(
                    BenchmarkId::new(kind.name(), format!("n{n}_nt{nt}")),
                    &(),
                    |b, _| b.iter(|| black_box(est.refit(black_box(&w)).unwrap())),
                );
            }
        }
    }
    // The scheduled rebuild of the inverse model's statistics from the raw
    // window (every `recompute_every` observes): the occasional extra cost.
    for nt in [48usize, 85] {
        for n in [1000usize, 5000] {
            let d = 3 * nt;
            let mut w = SampleWindow::new(M, d, n).unwrap();
            let mut est = InverseLeastSquares::new(M, d, InverseLsConfig::default()).unwrap();
            for (dr, dc) in samples(7, nt, n) {
                record(&mut w, &mut est, &dr, &dc).unwrap();
            }
            group.bench_with_input(
                BenchmarkId::new("inverse-ls-rebuild", format!("n{n}_nt{nt}")),
                &(),
                |b, _| b.iter(|| est.rebuild_statistics(black_box(&w)).unwrap()),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench_refit);
criterion_main!(benches);
