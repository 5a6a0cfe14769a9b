//! Refit cost of every `dlo-jacobian` estimator on a full window of synthetic
//! cable-like data (rank 4 plus small noise, `dlo_benches::cable_samples`), for the window sizes and cable
//! resolutions of the thesis's tasks (n_max 1000 to 6000, N_t 48 and 85, m = 4).
//! Single-threaded (the estimators use faer with `Par::Seq`).
//!
//! The inverse model has several routes (see `dlo_jacobian::InverseLsRoute`);
//! the default cases take the certified one. The `inverse-ls-*` cases at
//! n = 5000 put the others on record: the eigenvalue route on the same data
//! (`eigenvalues`, `certify: false`), data too close to the rcond cut for the
//! certificate (`near-cut`, noise 7e-8, smallest singular value a few rcond
//! σ_max: a failed certificate, then eigenvalues and Cholesky), and noise-free
//! data of rank 4 (`rank4`: a failed certificate, then the
//! eigendecomposition). The route each case took is printed to stderr when
//! the bench starts.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dlo_benches::cable_samples;
use dlo_jacobian::{
    Estimator, EstimatorKind, InverseLeastSquares, InverseLsConfig, SampleWindow, record,
};

const M: usize = 4;

fn filled(kind: EstimatorKind, nt: usize, n: usize) -> (SampleWindow, Box<dyn Estimator>) {
    let d = 3 * nt;
    let mut w = SampleWindow::new(M, d, n).unwrap();
    let mut est = kind.default_config().build(M, d).unwrap();
    for (dr, dc) in cable_samples(7, nt, n, 1e-3) {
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
                if kind == EstimatorKind::InverseLs {
                    // The same data through the concrete type, for the route.
                    let mut inv =
                        InverseLeastSquares::new(M, 3 * nt, InverseLsConfig::default()).unwrap();
                    let report = inv.refit(&w).unwrap();
                    eprintln!(
                        "inverse-ls/n{n}_nt{nt}: route {:?}, rank {}, condition {:.3e}",
                        inv.last_route().unwrap(),
                        report.rank,
                        report.condition_number
                    );
                }
                group.bench_with_input(
                    BenchmarkId::new(kind.name(), format!("n{n}_nt{nt}")),
                    &(),
                    |b, _| b.iter(|| black_box(est.refit(black_box(&w)).unwrap())),
                );
            }
        }
    }
    // The inverse model's other routes, honestly on record (see the module docs).
    for nt in [48usize, 85] {
        let n = 5000;
        let d = 3 * nt;
        for (name, noise, certify) in [
            ("inverse-ls-eigenvalues", 1e-3, false),
            ("inverse-ls-near-cut", 7e-8, true),
            ("inverse-ls-rank4", 0.0, true),
        ] {
            let mut w = SampleWindow::new(M, d, n).unwrap();
            let config = InverseLsConfig {
                certify,
                ..Default::default()
            };
            let mut est = InverseLeastSquares::new(M, d, config).unwrap();
            for (dr, dc) in cable_samples(7, nt, n, noise) {
                record(&mut w, &mut est, &dr, &dc).unwrap();
            }
            let report = est.refit(&w).unwrap();
            eprintln!(
                "{name}/n{n}_nt{nt}: route {:?}, rank {}, condition {:.3e}",
                est.last_route().unwrap(),
                report.rank,
                report.condition_number
            );
            group.bench_with_input(
                BenchmarkId::new(name, format!("n{n}_nt{nt}")),
                &(),
                |b, _| b.iter(|| black_box(est.refit(black_box(&w)).unwrap())),
            );
        }
    }
    // The scheduled rebuild of the inverse model's statistics from the raw
    // window (every `recompute_every` observes): the occasional extra cost.
    for nt in [48usize, 85] {
        for n in [1000usize, 5000] {
            let d = 3 * nt;
            let mut w = SampleWindow::new(M, d, n).unwrap();
            let mut est = InverseLeastSquares::new(M, d, InverseLsConfig::default()).unwrap();
            for (dr, dc) in cable_samples(7, nt, n, 1e-3) {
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
