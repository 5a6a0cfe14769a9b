//! The contact checks' broad phase: Task C's scene with 1 000 pegs away from the cable
//! against the same scene without them.
//!
//! The scene is `contact_increment`'s (Task C's cable, board and two pegs, the left
//! gripper at the working pose); `far_1000` adds 1 000 pegs of the same size on a
//! 40 x 25 grid 25 mm apart, from x = 400 to 1375 and y = -300 to 300, hundreds of
//! millimetres from the cable. Two measurements each: a 1 mm re-solve of the
//! equilibrium (every contact check the solver makes: energies, gradients, step bounds,
//! admissibility, the clamps' check) and one contact report (what the simulator
//! records after each move). With the broad phase, a far peg costs one box test per
//! check, so `far_1000` should stay within 2x of `task_c_pegs`.

use std::cell::RefCell;
use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use dlo_benches::{Shuttle, TASK_C_PEGS, WORK, contact_scene};
use dlo_rod::Term;
use dlo_rod::contact::ContactSet;

/// Task C's pegs, then 1 000 far ones.
fn far_pegs() -> Vec<(f64, f64)> {
    let mut pegs = TASK_C_PEGS.to_vec();
    for i in 0..40 {
        for j in 0..25 {
            pegs.push((400.0 + 25.0 * i as f64, -300.0 + 25.0 * j as f64));
        }
    }
    pegs
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("broad_phase");
    let far = far_pegs();
    for (name, pegs) in [("task_c_pegs", TASK_C_PEGS.to_vec()), ("far_1000", far)] {
        let set: RefCell<Option<Arc<ContactSet>>> = RefCell::new(None);
        let keep = |s: ContactSet| -> Arc<dyn Term> {
            let s = Arc::new(s);
            *set.borrow_mut() = Some(s.clone());
            s
        };
        let mut rod = contact_scene(&pegs, Some(&keep));
        let set = set.take().expect("the scene has a contact set");
        let mut shuttle = Shuttle::new(WORK);
        group.bench_function(format!("{name}/resolve_1mm"), |b| {
            b.iter(|| black_box(shuttle.step(&mut rod)))
        });
        let nodes = rod.nodes().to_vec();
        group.bench_function(format!("{name}/report"), |b| {
            b.iter(|| black_box(set.report(&nodes).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
