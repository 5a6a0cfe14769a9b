//! Re-solving the rod's quasi-static equilibrium after a 1 mm move of one gripper.
//!
//! Task C cable (180 mm, E = 1.5e4, r = 2.5, Poisson 0.5, weight per length 23.36 with gravity
//! (0, 0, -981)) hanging between two clamps 150 mm apart, for N in {48, 85, 200}. Each iteration
//! moves the start gripper by +1 mm or -1 mm in x (alternating), so every measured solve is a
//! real 1 mm re-solve from a converged state.
//!
//! `N=85 board+2 pegs`: the same cable at N = 85 on the Task C board against its pegs
//! (`dlo_benches::contact_scene`), the left gripper moved by +1 / -1 mm in x from its
//! working pose; `contact_increment` has the same case with a breakdown and two more.

use std::hint::black_box;

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use dlo_benches::{TASK_C_PEGS, WORK, contact_scene};
use dlo_rod::contact::ContactSet;
use dlo_rod::{End, Rod, RodParams, Term};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn task_c_rod(n: usize) -> Rod {
    let params = RodParams::new(180.0, n, 2.5, 1.5e4)
        .with_poisson_ratio(0.5)
        .with_linear_density(23.36 / 981.0)
        .with_gravity(Vector3::new(0.0, 0.0, -981.0));
    let mut rod = Rod::straight(params, Point3::new(0.0, 70.0, 30.0), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0)).unwrap();
    rod.solve_to(&[(
        End::End,
        Isometry3::from_parts(
            Translation3::new(150.0, 70.0, 30.0),
            UnitQuaternion::identity(),
        ),
    )])
    .unwrap();
    rod
}

fn pose(x: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, 70.0, 30.0), UnitQuaternion::identity())
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("quasi_static_increment");
    for n in [48usize, 85, 200] {
        let mut rod = task_c_rod(n);
        let mut x = 0.0;
        let mut sign = 1.0;
        group.bench_function(format!("N={n}"), |b| {
            b.iter(|| {
                x += sign;
                sign = -sign;
                let rep = rod.solve_to(&[(End::Start, pose(x))]).unwrap();
                black_box(rep)
            })
        });
    }
    let bare = |set: ContactSet| -> Arc<dyn Term> { Arc::new(set) };
    let mut rod = contact_scene(&TASK_C_PEGS, Some(&bare));
    let (mut x, mut sign) = (WORK[0], 1.0);
    group.bench_function("N=85 board+2 pegs", |b| {
        b.iter(|| {
            x += sign;
            sign = -sign;
            let rep = rod
                .solve_to(&[(End::Start, dlo_benches::pose(x, WORK[1], WORK[2]))])
                .unwrap();
            black_box(rep)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
