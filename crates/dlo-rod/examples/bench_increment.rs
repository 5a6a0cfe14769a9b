//! Timing loop of the `contact_increment/task_c_pegs` bench scene (benches/contact_increment.rs):
//! Task C cable (180 mm, N = 85) with board and both pegs, left gripper at (60, 65, 30), then
//! alternating +-1 mm re-solves in x. Prints the mean time per re-solve and the Newton
//! iterations. Run with `cargo run --release --example bench_increment`.
use std::sync::Arc;
use std::time::Instant;

use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle};
use dlo_rod::{End, Rod, RodParams, SolverSettings};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

const WORK: [f64; 3] = [60.0, 65.0, 30.0];

fn pose(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

fn scene(pegs: &[(f64, f64)]) -> Rod {
    let params = RodParams::new(180.0, 85, 2.5, 1.5e4)
        .with_poisson_ratio(0.5)
        .with_linear_density(0.023_809_523_8)
        .with_gravity(Vector3::new(0.0, 0.0, -981.0));
    let mut rod = Rod::straight(params, Point3::new(4.0, 70.0, 19.0), Vector3::x()).unwrap();
    let barrier =
        BarrierParams::for_cable(2.5, 0.023_809_523_8 * 981.0, params.edge_length()).unwrap();
    let mut obstacles = vec![Obstacle::table("board", 0.0).unwrap()];
    for (i, (x, y)) in pegs.iter().enumerate() {
        obstacles.push(
            Obstacle::peg(
                format!("peg{i}"),
                Point3::new(*x, *y, 0.0),
                5.0,
                40.0,
                false,
            )
            .unwrap(),
        );
    }
    rod.add_shared_term(Arc::new(ContactSet::new(2.5, barrier, obstacles).unwrap()));
    rod.clamp_here(End::Start).unwrap();
    rod.solve_to(&[(End::End, pose(178.5, 70.0, 19.0))])
        .unwrap();
    let defaults = *rod.settings();
    rod.set_settings(SolverSettings {
        max_increment_translation_rel: 0.01,
        ..defaults
    });
    rod.solve_to(&[(End::Start, pose(WORK[0], WORK[1], WORK[2]))])
        .unwrap();
    rod.set_settings(defaults);
    rod
}

fn main() {
    for (name, pegs) in [
        ("task_c_pegs", &[(90.0, 50.0), (80.0, 80.0)][..]),
        ("board_only", &[][..]),
    ] {
        let mut rod = scene(pegs);
        let solves = 400;
        let (mut x, mut sign, mut iterations) = (WORK[0], 1.0, 0);
        let mut times = Vec::with_capacity(solves);
        for _ in 0..solves {
            x += sign;
            sign = -sign;
            let t = Instant::now();
            iterations += rod
                .solve_to(&[(End::Start, pose(x, WORK[1], WORK[2]))])
                .unwrap()
                .iterations;
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
        times.sort_by(f64::total_cmp);
        println!(
            "{name}: median {:.1} us, mean {:.1} us per 1 mm re-solve, {:.2} Newton iterations",
            times[solves / 2],
            times.iter().sum::<f64>() / solves as f64,
            iterations as f64 / solves as f64
        );
    }
}
