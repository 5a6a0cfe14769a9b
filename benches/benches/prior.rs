//! Cost of the diminishing-rigidity prior at the tasks' resolutions (N_t = 48 and 85,
//! m = 4: x, y, z and yaw of one gripper at the cable's start): its Jacobian
//! (`DiminishingRigidity::jacobian`), and the Jacobian with its inverse model
//! (`least_squares_inverse`), which is what the planner computes before a decision
//! made from the prior.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use dlo_planner::{CableGeometry, DiminishingRigidity, DofMotion, least_squares_inverse};

const LENGTH: f64 = 97.6;

/// A cable of `nt` points sagging in a planar arc, held at its start.
fn scene(nt: usize) -> (CableGeometry, Vec<f64>) {
    let arc: Vec<f64> = (0..nt)
        .map(|i| LENGTH * i as f64 / (nt - 1) as f64)
        .collect();
    let points = arc
        .iter()
        .flat_map(|s| {
            let t = s / LENGTH * std::f64::consts::PI;
            [*s, 20.0 * t.sin(), 19.0 - 5.0 * t.sin()]
        })
        .collect();
    let dof = |k: usize| {
        let mut axis = [0.0; 3];
        axis[k % 3] = 1.0;
        if k < 3 {
            DofMotion::Translation { gripper: 0, axis }
        } else {
            DofMotion::Rotation { gripper: 0, axis }
        }
    };
    let geometry = CableGeometry {
        point_arc_lengths: arc,
        grasps: vec![0.0],
        dofs: vec![dof(0), dof(1), dof(2), dof(5)],
    };
    (geometry, points)
}

fn bench(c: &mut Criterion) {
    let model = DiminishingRigidity {
        translation: 2.0 / LENGTH,
        rotation: 2.0 / LENGTH,
    };
    let scales = [1.0; 4];
    let mut group = c.benchmark_group("prior");
    for nt in [48, 85] {
        let (geometry, points) = scene(nt);
        group.bench_with_input(BenchmarkId::new("jacobian", nt), &nt, |b, _| {
            b.iter(|| black_box(model.jacobian(black_box(&geometry), black_box(&points))));
        });
        group.bench_with_input(BenchmarkId::new("jacobian_and_inverse", nt), &nt, |b, _| {
            b.iter(|| {
                let a = model.jacobian(black_box(&geometry), black_box(&points));
                black_box(least_squares_inverse(&a, &scales))
            });
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
