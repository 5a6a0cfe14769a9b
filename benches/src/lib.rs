//! Benchmarks live in `benches/`; this library holds the scenes and data they share: the
//! Task C cable and its contact scene, the shuttled gripper of the re-solve benches, and the
//! cable-like samples of the estimator benches.

use std::sync::Arc;

use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle};
use dlo_rod::{End, HeldEnds, Rod, RodParams, SolveReport, SolverSettings, Term};
use nalgebra::{DMatrix, DVector, Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The left gripper's working pose of the contact scenes (x, y, z; yaw 0).
pub const WORK: [f64; 3] = [60.0, 65.0, 30.0];

/// The pegs of Task C, (x, y) of their axes.
pub const TASK_C_PEGS: [(f64, f64); 2] = [(90.0, 50.0), (80.0, 80.0)];

/// Mass per length of the Task C cable (5 / 210; its weight per length is 23.36 under the
/// scenes' gravity of 981).
pub const TASK_C_LINEAR_DENSITY: f64 = 0.023_809_523_8;

/// The Task C cable (180 mm between the clamp points of its two held ends, E = 1.5e4,
/// r = 2.5, Poisson 0.5, gravity (0, 0, -981)) with `n` nodes and mass per length
/// `linear_density`.
pub fn task_c_cable(n: usize, linear_density: f64) -> RodParams {
    RodParams::new(180.0, n, 2.5, 1.5e4)
        .with_held_ends(HeldEnds::BOTH)
        .with_poisson_ratio(0.5)
        .with_linear_density(linear_density)
        .with_gravity(Vector3::new(0.0, 0.0, -981.0))
}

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
    contact_scene_with_friction(pegs, term, 0.0)
}

/// [`contact_scene`] with the friction coefficient `board_friction` on the board (the pegs
/// frictionless).
pub fn contact_scene_with_friction(
    pegs: &[(f64, f64)],
    term: Option<&dyn Fn(ContactSet) -> Arc<dyn Term>>,
    board_friction: f64,
) -> Rod {
    let params = task_c_cable(85, TASK_C_LINEAR_DENSITY);
    let mut rod = Rod::straight(params, Point3::new(4.0, 70.0, 19.0), Vector3::x()).unwrap();
    if let Some(term) = term {
        let barrier =
            BarrierParams::for_cable(2.5, TASK_C_LINEAR_DENSITY * 981.0, params.edge_length())
                .unwrap();
        let board = Obstacle::table("board", 0.0).unwrap();
        let mut obstacles = vec![board.with_friction(board_friction).unwrap()];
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

/// The start gripper shuttled along x, by +1 mm, then -1 mm, and so on, from a pose with yaw
/// 0: every step is a real 1 mm re-solve from a converged state.
#[derive(Debug, Clone, Copy)]
pub struct Shuttle {
    at: [f64; 3],
    sign: f64,
}

impl Shuttle {
    /// From the start gripper's position `at` (x, y, z).
    pub fn new(at: [f64; 3]) -> Self {
        Self { at, sign: 1.0 }
    }

    /// Moves the start gripper by the next 1 mm and re-solves `rod`'s equilibrium.
    pub fn step(&mut self, rod: &mut Rod) -> SolveReport {
        self.at[0] += self.sign;
        self.sign = -self.sign;
        let [x, y, z] = self.at;
        rod.solve_to(&[(End::Start, pose(x, y, z))]).unwrap()
    }
}

/// Uniform in [-1, 1).
fn unit(rng: &mut ChaCha8Rng) -> f64 {
    rng.random::<f64>() * 2.0 - 1.0
}

/// `n` cable-like samples of a seeded random forward Jacobian `A` (`3 nt x 4`: tracking point
/// `p` of `nt`, at arc fraction `t`, follows the gripper's translation with weight
/// `(1 - t)²` and swings with its yaw over a lever of up to 200 mm, plus a small random
/// part): `dr` of ~0.05 mm / 5e-4 rad per tick, `dc = A dr` plus uniform noise of amplitude
/// `noise`. The data of the estimator benches (rank 4 plus the noise).
pub fn cable_samples(seed: u64, nt: usize, n: usize, noise: f64) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut a = DMatrix::zeros(3 * nt, 4);
    for p in 0..nt {
        let t = p as f64 / (nt - 1) as f64;
        let w = (1.0 - t).powi(2);
        for i in 0..3 {
            a[(3 * p + i, i)] = w;
            for k in 0..4 {
                a[(3 * p + i, k)] += 0.1 * unit(&mut rng);
            }
        }
        a[(3 * p, 3)] += -200.0 * t * w;
        a[(3 * p + 1, 3)] += 100.0 * t * w;
    }
    (0..n)
        .map(|_| {
            let dr = [
                0.05 * unit(&mut rng),
                0.05 * unit(&mut rng),
                0.05 * unit(&mut rng),
                5e-4 * unit(&mut rng),
            ];
            let mut dc = &a * DVector::from_column_slice(&dr);
            dc.iter_mut().for_each(|v| *v += noise * unit(&mut rng));
            (dr.to_vec(), dc.as_slice().to_vec())
        })
        .collect()
}
