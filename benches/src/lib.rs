//! Benchmarks live in `benches/`; this library holds the scenes they share.

use std::sync::Arc;

use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle};
use dlo_rod::{End, Rod, RodParams, SolverSettings, Term};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// The left gripper's working pose of the contact scenes (x, y, z; yaw 0).
pub const WORK: [f64; 3] = [60.0, 65.0, 30.0];

/// The pegs of Task C, (x, y) of their axes.
pub const TASK_C_PEGS: [(f64, f64); 2] = [(90.0, 50.0), (80.0, 80.0)];

/// A gripper pose at `(x, y, z)` with yaw 0.
pub fn pose(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

/// The Task C cable (180 mm, N = 85, E = 1.5e4, r = 2.5, Poisson 0.5, weight per length
/// 23.36, gravity (0, 0, -981)) on a board at z = 0 with pegs of radius 5 and height 40 at
/// `pegs`, the right gripper at (178.5, 70, 19) and the left one driven in small increments
/// from (4, 70, 19) to [`WORK`], where about 25 nodes rest on the board and the cable
/// touches the peg at (90, 50). `term` turns the contact set into the term the rod gets
/// (a wrapper that counts calls, or the set itself); `None` gives the same cable without
/// any contact term. The rod keeps the default solver settings.
pub fn contact_scene(
    pegs: &[(f64, f64)],
    term: Option<&dyn Fn(ContactSet) -> Arc<dyn Term>>,
) -> Rod {
    let params = RodParams::new(180.0, 85, 2.5, 1.5e4)
        .with_poisson_ratio(0.5)
        .with_linear_density(0.023_809_523_8)
        .with_gravity(Vector3::new(0.0, 0.0, -981.0));
    let mut rod = Rod::straight(params, Point3::new(4.0, 70.0, 19.0), Vector3::x()).unwrap();
    if let Some(term) = term {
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
        rod.add_shared_term(term(ContactSet::new(2.5, barrier, obstacles).unwrap()));
    }
    rod.clamp_here(End::Start).unwrap();
    rod.solve_to(&[(End::End, pose(178.5, 70.0, 19.0))])
        .unwrap();
    // Reach the working pose in small increments, then measure with the default settings.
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
