//! Re-solving the rod's quasi-static equilibrium with contact after a 1 mm gripper move.
//!
//! Task C scene: board at z = 0, pegs at (90, 50) and (80, 80) (radius 5, height 40), cable
//! 180 mm, N = 85, E = 1.5e4, r = 2.5, Poisson 0.5, weight per length 23.36 with gravity
//! (0, 0, -981); the right gripper at (178.5, 70, 19), the left one first driven from
//! (4, 70, 19) to the working pose (60, 65, 30, yaw 0), where about 25 nodes rest on the board
//! and the cable touches the peg at (90, 50). Each iteration moves the left gripper by +1 mm or
//! -1 mm in x (alternating), so every measured solve is a real 1 mm re-solve from a converged
//! state. `task_c_pegs_friction` is the same with friction μ = 0.3 on the board, `board_only`
//! the same without the pegs, `no_contact` the same cable hanging
//! without any contact term (for comparison with `quasi_static_increment`).

use std::hint::black_box;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use dlo_benches::{Shuttle, TASK_C_PEGS, WORK, contact_scene_with_friction};
use dlo_rod::contact::ContactSet;
use dlo_rod::{Compliance, HessianSink, Lagged, PositionTerm, Rod, SolverHooks, Stiffening, Term};
use nalgebra::{Point3, Vector3};

/// Wraps the contact set and counts calls and time per method (the breakdown printed before
/// each measurement; the measured rods use the bare set).
#[derive(Debug)]
struct Timed {
    inner: ContactSet,
    /// (calls, nanoseconds) for energy, accumulate, max_step / max_jump, admissible,
    /// correct_prediction, stiffen_step.
    stats: [(AtomicU64, AtomicU64); 6],
    /// Calls of max_step / max_jump that limited the step (returned < 1).
    limited: AtomicU64,
}

impl Timed {
    fn time<T>(&self, k: usize, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let r = f();
        self.stats[k].0.fetch_add(1, Ordering::Relaxed);
        self.stats[k]
            .1
            .fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
        r
    }
}

impl PositionTerm for Timed {
    fn energy(&self, x: &[Point3<f64>]) -> f64 {
        self.time(0, || self.inner.energy(x))
    }
    fn accumulate(
        &self,
        x: &[Point3<f64>],
        grad: &mut [Vector3<f64>],
        hess: &mut dyn HessianSink,
    ) -> f64 {
        self.time(1, || self.inner.accumulate(x, grad, hess))
    }
}

/// Every hook forwarded to the set, and timed but the clamp check (a wrapper that left one to
/// its default would change the solver's steps, see [`SolverHooks::stiffen_step`]).
impl SolverHooks for Timed {
    fn max_step(&self, x: &[Point3<f64>], dx: &[Vector3<f64>]) -> f64 {
        let a = self.time(2, || self.inner.max_step(x, dx));
        if a < 1.0 {
            self.limited.fetch_add(1, Ordering::Relaxed);
        }
        a
    }
    fn admissible(&self, x: &[Point3<f64>]) -> bool {
        self.time(3, || self.inner.admissible(x))
    }
    fn admissible_energy(&self, x: &[Point3<f64>]) -> Option<f64> {
        self.time(0, || self.inner.admissible_energy(x))
    }
    fn max_jump(&self, x: &[Point3<f64>], dx: &[Vector3<f64>]) -> f64 {
        let a = self.time(2, || self.inner.max_jump(x, dx));
        if a < 1.0 {
            self.limited.fetch_add(1, Ordering::Relaxed);
        }
        a
    }
    fn correct_prediction(&self, x_old: &[Point3<f64>], x_new: &mut [Point3<f64>]) {
        self.time(4, || self.inner.correct_prediction(x_old, x_new))
    }
    fn stiffen_step(
        &self,
        x: &[Point3<f64>],
        dx: &[Vector3<f64>],
        compliance: &mut dyn Compliance,
    ) -> Vec<Stiffening> {
        self.time(5, || self.inner.stiffen_step(x, dx, compliance))
    }
    fn check_clamp(&self, end: dlo_rod::End, nodes: [Point3<f64>; 2]) -> Result<(), String> {
        self.inner.check_clamp(end, nodes)
    }
    fn lagged_term(&self, start: &[Point3<f64>], at: &[Point3<f64>]) -> Option<Lagged> {
        self.inner.lagged_term(start, at)
    }
}

fn scene(pegs: &[(f64, f64)], contact: bool, mu: f64) -> Rod {
    let bare = |set: ContactSet| -> Arc<dyn Term> { Arc::new(set) };
    contact_scene_with_friction(
        pegs,
        contact.then_some(&bare as &dyn Fn(ContactSet) -> Arc<dyn Term>),
        mu,
    )
}

/// The contact scene with the set wrapped in a [`Timed`].
fn timed_scene(pegs: &[(f64, f64)], mu: f64) -> (Rod, Arc<Timed>) {
    let timer: std::cell::RefCell<Option<Arc<Timed>>> = std::cell::RefCell::new(None);
    let wrap = |set: ContactSet| -> Arc<dyn Term> {
        let t = Arc::new(Timed {
            inner: set,
            stats: Default::default(),
            limited: AtomicU64::new(0),
        });
        *timer.borrow_mut() = Some(t.clone());
        t
    };
    let rod = contact_scene_with_friction(pegs, Some(&wrap), mu);
    let t = timer.borrow_mut().take().unwrap();
    (rod, t)
}

/// Where the time of a 1 mm re-solve goes: Newton iterations, calls into the contact term and
/// their time, over 200 alternating re-solves after 200 to warm up.
fn breakdown(name: &str, pegs: &[(f64, f64)], mu: f64) {
    let (mut rod, timer) = timed_scene(pegs, mu);
    let solves = 200;
    let (mut shuttle, mut iterations) = (Shuttle::new(WORK), 0);
    // Warm up (caches, allocations) as criterion does before it measures.
    for _ in 0..solves {
        shuttle.step(&mut rod);
    }
    for s in &timer.stats {
        s.0.store(0, Ordering::Relaxed);
        s.1.store(0, Ordering::Relaxed);
    }
    timer.limited.store(0, Ordering::Relaxed);
    let t = Instant::now();
    for _ in 0..solves {
        iterations += shuttle.step(&mut rod).iterations;
    }
    let total = t.elapsed().as_secs_f64() * 1e6 / solves as f64;
    let names = [
        "energy",
        "accumulate",
        "max_step / max_jump",
        "admissible",
        "correct_prediction",
        "stiffen_step",
    ];
    let mut parts = String::new();
    let mut in_term = 0.0;
    for (k, s) in timer.stats.iter().enumerate() {
        let calls = s.0.load(Ordering::Relaxed) as f64 / solves as f64;
        let us = s.1.load(Ordering::Relaxed) as f64 * 1e-3 / solves as f64;
        in_term += us;
        parts += &format!(" {}: {calls:.1} calls {us:.1} us;", names[k]);
    }
    eprintln!(
        "contact_increment/{name} breakdown per re-solve: {total:.1} us, {:.2} Newton iterations, \
         {:.2} of them with the step cut by the contact's max_jump, \
         contact term {in_term:.1} us ({parts} ), rod itself {:.1} us",
        iterations as f64 / solves as f64,
        timer.limited.load(Ordering::Relaxed) as f64 / solves as f64,
        total - in_term
    );
}

/// A bench case: name, peg axes, whether the contact term is added, the board's friction.
type Case = (&'static str, &'static [(f64, f64)], bool, f64);

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("contact_increment");
    let cases: [Case; 4] = [
        ("task_c_pegs", &TASK_C_PEGS, true, 0.0),
        ("task_c_pegs_friction", &TASK_C_PEGS, true, 0.3),
        ("board_only", &[], true, 0.0),
        ("no_contact", &[], false, 0.0),
    ];
    for (name, pegs, contact, mu) in cases {
        if contact {
            breakdown(name, pegs, mu);
        }
        let mut rod = scene(pegs, contact, mu);
        // Newton iterations per 1 mm re-solve (the counter behind the timing).
        let mut shuttle = Shuttle::new(WORK);
        let its: Vec<usize> = (0..4).map(|_| shuttle.step(&mut rod).iterations).collect();
        eprintln!("contact_increment/{name}: Newton iterations per 1 mm re-solve {its:?}");
        group.bench_function(name, |b| b.iter(|| black_box(shuttle.step(&mut rod))));
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
