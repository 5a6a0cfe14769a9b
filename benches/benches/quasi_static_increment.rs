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
//! `N=85 board(mu 0.3)+2 pegs`: the same with friction μ = 0.3 on the board.

use std::hint::black_box;

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use dlo_benches::{
    Shuttle, TASK_C_PEGS, WORK, contact_scene, contact_scene_with_friction, pose, task_c_cable,
};
use dlo_rod::contact::ContactSet;
use dlo_rod::{End, Rod, Term};
use nalgebra::{Point3, Vector3};

/// The Task C cable (weighing 23.36 per mm) with `n` nodes, clamped at (0, 70, 30) and
/// (150, 70, 30).
fn task_c_rod(n: usize) -> Rod {
    let params = task_c_cable(n, 23.36 / 981.0);
    let mut rod = Rod::straight(params, Point3::new(0.0, 70.0, 30.0), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 70.0, 30.0)).unwrap();
    rod.solve_to(&[(End::End, pose(150.0, 70.0, 30.0))])
        .unwrap();
    rod
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("quasi_static_increment");
    for n in [48usize, 85, 200] {
        let mut rod = task_c_rod(n);
        let mut shuttle = Shuttle::new([0.0, 70.0, 30.0]);
        group.bench_function(format!("N={n}"), |b| {
            b.iter(|| black_box(shuttle.step(&mut rod)))
        });
    }
    let bare = |set: ContactSet| -> Arc<dyn Term> { Arc::new(set) };
    let mut rod = contact_scene(&TASK_C_PEGS, Some(&bare));
    let mut shuttle = Shuttle::new(WORK);
    group.bench_function("N=85 board+2 pegs", |b| {
        b.iter(|| black_box(shuttle.step(&mut rod)))
    });
    let mut rod = contact_scene_with_friction(&TASK_C_PEGS, Some(&bare), 0.3);
    let mut shuttle = Shuttle::new(WORK);
    group.bench_function("N=85 board(mu 0.3)+2 pegs", |b| {
        b.iter(|| black_box(shuttle.step(&mut rod)))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
