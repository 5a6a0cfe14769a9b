//! The Task C scene (cable, board, two pegs) shared by the contact integration tests, and the
//! Task C cable's material for the solver's.

use std::f64::consts::PI;
use std::sync::Arc;

use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle};
use dlo_rod::{End, HeldEnds, Rod, RodParams, SolveReport};
use nalgebra::{Point3, Vector3};

use crate::common::pose;

/// Cable radius (mm).
pub(crate) const RADIUS: f64 = 2.5;
/// Cable length (mm).
pub(crate) const LENGTH: f64 = 180.0;
/// Linear density (mass per mm): 5 / 210.
pub(crate) const LINEAR_DENSITY: f64 = 0.023_809_523_8;
/// Gravity (mm / s^2), z up.
pub(crate) const GRAVITY: f64 = 981.0;
/// Peg radius and height (mm).
pub(crate) const PEG_RADIUS: f64 = 5.0;
/// Peg height (mm).
pub(crate) const PEG_HEIGHT: f64 = 40.0;
/// Peg axes (x, y) of Task C.
pub(crate) const PEGS: [(f64, f64); 2] = [(90.0, 50.0), (80.0, 80.0)];
/// Left gripper start and right clamp of Task C.
pub(crate) const LEFT_START: [f64; 3] = [4.0, 70.0, 19.0];
/// Right clamp position (never moves).
pub(crate) const RIGHT_CLAMP: [f64; 3] = [178.5, 70.0, 19.0];

/// The Task C cable parameters with `n` nodes.
pub(crate) fn cable(n: usize) -> RodParams {
    cable_of(LENGTH, n, LINEAR_DENSITY)
}

/// The Task C cable's material (radius, `E = 1.5e4`, Poisson ratio 0.5, gravity) over
/// `length` with `n` nodes and mass per length `linear_density`.
pub(crate) fn cable_of(length: f64, n: usize, linear_density: f64) -> RodParams {
    RodParams::new(length, n, RADIUS, 1.5e4)
        .with_poisson_ratio(0.5)
        .with_linear_density(linear_density)
        .with_gravity(Vector3::new(0.0, 0.0, -GRAVITY))
}

/// Weight per length `rho g`.
pub(crate) fn weight_per_length() -> f64 {
    LINEAR_DENSITY * GRAVITY
}

/// The default barrier of the cable discretised with `params`.
pub(crate) fn barrier(params: &RodParams) -> BarrierParams {
    BarrierParams::for_cable(RADIUS, weight_per_length(), params.edge_length()).unwrap()
}

/// The board (z = 0) and the pegs at `pegs` (radius 5, height 40, standing on the board).
pub(crate) fn contacts(params: &RodParams, pegs: &[(f64, f64)]) -> Arc<ContactSet> {
    let mut obstacles = vec![Obstacle::table("board", 0.0).unwrap()];
    for (i, (x, y)) in pegs.iter().enumerate() {
        obstacles.push(
            Obstacle::peg(
                format!("peg{i}"),
                Point3::new(*x, *y, 0.0),
                PEG_RADIUS,
                PEG_HEIGHT,
                false,
            )
            .unwrap(),
        );
    }
    Arc::new(ContactSet::new(RADIUS, barrier(params), obstacles).unwrap())
}

/// The Task C cable (held at both ends, 180 mm between the clamp points) released straight at z = 19 from the left gripper (4, 70, 19), clamped
/// there (yaw 0), its other end driven to the right clamp (178.5, 70, 19) and settled under
/// gravity onto the board, with the contact set as a term. Returns the rod and the set.
pub(crate) fn task_c(n: usize, pegs: &[(f64, f64)]) -> (Rod, Arc<ContactSet>) {
    task_c_of(cable(n).with_held_ends(HeldEnds::BOTH), pegs)
}

/// As [`task_c`], with the cable `params`.
pub(crate) fn task_c_of(params: RodParams, pegs: &[(f64, f64)]) -> (Rod, Arc<ContactSet>) {
    let set = contacts(&params, pegs);
    let [x, y, z] = LEFT_START;
    let mut rod = Rod::straight(params, Point3::new(x, y, z), Vector3::x()).unwrap();
    rod.add_shared_term(set.clone());
    rod.clamp(End::Start, pose(x, y, z, 0.0)).unwrap();
    let [rx, ry, rz] = RIGHT_CLAMP;
    rod.solve_to(&[(End::End, pose(rx, ry, rz, 0.0))]).unwrap();
    (rod, set)
}

/// Angle of `p` about the vertical axis through `c` (xy plane).
pub(crate) fn angle_about(p: &Point3<f64>, c: (f64, f64)) -> f64 {
    (p.y - c.1).atan2(p.x - c.0)
}

/// Wraps an angle into `(-pi, pi]`.
pub(crate) fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// Angle swept by the cable polyline (xy projection) about the vertical axis through `c`,
/// from node 0 to the last node: the sum of each segment's (wrapped) angular increment.
/// Continuous in the nodes as long as no segment's projection passes through `c`.
pub(crate) fn swept_angle(x: &[Point3<f64>], c: (f64, f64)) -> f64 {
    x.windows(2)
        .map(|w| wrap(angle_about(&w[1], c) - angle_about(&w[0], c)))
        .sum()
}

/// Smallest xy distance from the vertical axis through `c` to any segment of the polyline.
pub(crate) fn axis_clearance(x: &[Point3<f64>], c: (f64, f64)) -> f64 {
    x.windows(2)
        .map(|w| {
            let (a, b) = (w[0].xy(), w[1].xy());
            let p = nalgebra::Point2::new(c.0, c.1);
            let e = b - a;
            let s = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
            (a + e * s - p).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The rod of the Task C teaching path (`pressed_on_board`): `params` held at both ends
/// with the contact set `set`, released straight at the left gripper (4, 70, 19) and its
/// other end driven to the right clamp (178.5, 70, 19).
pub(crate) fn teaching_rod(params: RodParams, set: Arc<ContactSet>) -> Rod {
    let mut rod = Rod::straight(params, Point3::new(4.0, 70.0, 19.0), Vector3::x()).unwrap();
    rod.add_shared_term(set);
    rod.clamp(End::Start, pose(4.0, 70.0, 19.0, 0.0)).unwrap();
    rod.clamp_here(End::End).unwrap();
    rod.solve_to(&[(End::End, pose(178.5, 70.0, 19.0, 0.0))])
        .unwrap();
    rod
}

/// Step `j` of the 200 equal steps of the teaching path: the left gripper, held
/// horizontally, from (4, 70, 19) towards (80, 70, 30); the solve must succeed and meet
/// its tolerances.
pub(crate) fn teaching_step(rod: &mut Rod, j: u32) -> SolveReport {
    let (from, to) = ([4.0, 70.0, 19.0], [80.0, 70.0, 30.0]);
    let t = f64::from(j) / 200.0;
    let p: Vec<f64> = (0..3).map(|k| from[k] + (to[k] - from[k]) * t).collect();
    let rep = rod
        .solve_to(&[(End::Start, pose(p[0], p[1], p[2], 0.0))])
        .unwrap_or_else(|e| panic!("step {j} at {p:?}: {e}"));
    assert!(
        rep.force_residual <= rep.force_tolerance,
        "step {j}: {rep:?}"
    );
    assert!(
        rep.moment_residual <= rep.moment_tolerance,
        "step {j}: {rep:?}"
    );
    rep
}
