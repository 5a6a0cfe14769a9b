//! Coulomb friction against physics, with the Task C cable's material (E = 1.5e4, r = 2.5,
//! Poisson 0.5, weight 23.36 per mm): a cable on a tilted board that stays or slides, a cable
//! dragged along its axis over the table, and the capstan. Each prediction uses the true
//! lengths and the cable's parameters; each fails without friction (stated at the test).

use std::f64::consts::PI;
use std::sync::Arc;

use dlo_rod::contact::{BarrierParams, ContactSet, Obstacle, ObstacleShape};
use dlo_rod::{End, HeldEnds, PointLoad, Rod, RodParams, SolveError};
use nalgebra::{Isometry3, Point3, Vector3};

use crate::common::pose;
use crate::scene::{LINEAR_DENSITY, RADIUS, barrier, cable_of, weight_per_length};

/// The friction coefficient of the tests.
const MU: f64 = 0.3;

/// A half-space obstacle whose boundary is `{p : n·p = offset}` (`n` unit, out of the solid).
fn half_space(name: &str, n: Vector3<f64>, offset: f64, mu: f64) -> Obstacle {
    Obstacle::new(
        name,
        Isometry3::identity(),
        ObstacleShape::HalfSpace { normal: n, offset },
        false,
    )
    .unwrap()
    .with_friction(mu)
    .unwrap()
}

/// The rest gap of the default barrier for one interior node's weight.
fn rest_gap(params: &RodParams) -> f64 {
    0.1 * barrier(params).activation_distance
}

/// Where a free cable (100 mm, across the slope) released on a board tilted by `atan(tan)`
/// ends after one solve, a wall 1 mm downhill: its mean displacement down the slope and
/// the wall's total force.
fn tilted_board(tan: f64, mu: f64) -> (f64, f64, f64) {
    let theta = tan.atan();
    let params = cable_of(100.0, 51, LINEAR_DENSITY);
    let n = Vector3::new(-theta.sin(), 0.0, theta.cos());
    // Down the slope (gravity is -z).
    let down = -Vector3::new(theta.cos(), 0.0, theta.sin());
    let lift = n * (RADIUS + rest_gap(&params));
    let nodes: Vec<_> = (0..51)
        .map(|i| Point3::from(lift + Vector3::y() * (2.0 * i as f64)))
        .collect();
    let mut rod = Rod::from_nodes(params, &nodes).unwrap();
    let (board, wall_gap) = (half_space("board", n, 0.0, mu), 1.0);
    let wall = half_space("wall", -down, -(wall_gap + RADIUS), 0.0);
    let set = ContactSet::new(RADIUS, barrier(&params), vec![board, wall])
        .unwrap()
        .with_lag_iterations(20, 1e-8)
        .unwrap();
    let eps = set.friction_scale();
    let set = Arc::new(set);
    rod.add_shared_term(set.clone());
    rod.equilibrate().unwrap();
    let slide = rod
        .nodes()
        .iter()
        .zip(&nodes)
        .map(|(p, q)| (p - q).dot(&down))
        .sum::<f64>()
        / 51.0;
    let wall_force = set.report(rod.nodes()).unwrap().obstacles[1].force.norm();
    (slide, wall_force, eps)
}

/// tan θ = 0.2 < μ = 0.3: the cable stays. With the regularised friction it creeps by the
/// `y` at which `μ λ f1(y) = λ tan θ`, `y = ε_d (1 - sqrt(1 - tan θ / μ))` = 0.42 ε_d (5 %:
/// the lagged normal forces and the end nodes' half weights); without friction it slides
/// the whole 1 mm (80 ε_d) to the wall.
#[test]
fn cable_on_a_board_tilted_below_the_friction_angle_stays() {
    let (slide, wall, eps) = tilted_board(0.2, MU);
    let predicted = eps * (1.0 - (1.0 - 0.2 / MU).sqrt());
    eprintln!(
        "tilted board tan 0.2: creep {slide:.3e} (predicted {predicted:.3e}), wall force {wall:.3e}"
    );
    assert!(
        (slide - predicted).abs() <= 0.05 * predicted,
        "creep {slide}"
    );
    assert_eq!(wall, 0.0, "the cable reached the wall");
}

/// tan θ = 0.4 > μ = 0.3: the cable slides the 1 mm to the wall, which then carries the
/// weight's slope component less the sliding friction, `W (sin θ - μ cos θ)` with
/// `W = w L` (L = 100 mm); 1 %, the wall's share of the board's normal force through the
/// cable's lagged contacts. Without friction the wall carries `W sin θ`, 4 times as much.
#[test]
fn cable_on_a_board_tilted_beyond_the_friction_angle_slides() {
    let (slide, wall, _) = tilted_board(0.4, MU);
    let theta = 0.4f64.atan();
    let w = weight_per_length() * 100.0;
    let predicted = w * (theta.sin() - MU * theta.cos());
    eprintln!(
        "tilted board tan 0.4: slide {slide:.4}, wall force {wall:.3} (predicted {predicted:.3})"
    );
    // At the wall, the cable rests within the barrier's activation distance of it.
    let reach = 1.0 - barrier(&cable_of(100.0, 51, LINEAR_DENSITY)).activation_distance;
    assert!(slide > reach, "slide {slide}");
    assert!(
        (wall - predicted).abs() <= 0.01 * predicted,
        "wall force {wall}"
    );
}

/// A 200 mm cable lying on the table, its start clamped and pulled back along its axis by
/// `δ`: the part within `L_m` of the clamp slides, the rest stays. With sliding friction
/// `μ w` per length and the axial stiffness `EA`, the tension falls linearly to 0 at `L_m`
/// and the displacement is `u(s) = δ (1 - s / L_m)²` with `δ = μ w L_m² / (2 EA)`:
/// `L_m = sqrt(2 EA δ / (μ w))`, the clamp's pull `μ w (L_m + ℓ/2)` (the half edge inside
/// the jaws slides too). `ε_d = 1e-4` mm makes the regularised zone (where `u < ε_d`,
/// `sqrt(2 EA ε_d / (μ w))` = 2.9 mm) small against `L_m` = 120 mm; tolerances 3 % of the
/// pull and 3 % of `δ` on the profile. Without friction the cable slides rigidly and the
/// pull is 0.
#[test]
fn cable_dragged_along_its_axis_moves_over_the_length_friction_allows() {
    let length = 200.0;
    let params = cable_of(length, 101, LINEAR_DENSITY).with_held_ends(HeldEnds {
        start: true,
        end: false,
    });
    let z = RADIUS + rest_gap(&params);
    let mut rod = Rod::straight(params, Point3::new(0.0, 0.0, z), Vector3::x()).unwrap();
    let board = Obstacle::table("board", 0.0)
        .unwrap()
        .with_friction(MU)
        .unwrap();
    let set = ContactSet::new(RADIUS, barrier(&params), vec![board])
        .unwrap()
        .with_friction_scale(1e-4)
        .unwrap()
        .with_lag_iterations(20, 1e-6)
        .unwrap();
    rod.add_shared_term(Arc::new(set));
    rod.clamp(End::Start, pose(0.0, 0.0, z, 0.0)).unwrap();
    rod.equilibrate().unwrap();
    let before = rod.nodes().to_vec();
    let (w, ea) = (weight_per_length(), 1.5e4 * PI * RADIUS * RADIUS);
    let l_m = 120.0;
    let delta = MU * w * l_m * l_m / (2.0 * ea);
    rod.solve_to(&[(End::Start, pose(-delta, 0.0, z, 0.0))])
        .unwrap();
    let pull = -rod.reaction(End::Start).unwrap().force.x;
    let edge = params.edge_length();
    let predicted = MU * w * (l_m + 0.5 * edge);
    eprintln!("axial drag: pull {pull:.2} (predicted {predicted:.2}), delta {delta:.4}");
    assert!((pull - predicted).abs() <= 0.03 * predicted, "pull {pull}");
    let mut worst: f64 = 0.0;
    for (k, (p, q)) in rod.nodes().iter().zip(&before).enumerate().skip(1) {
        // Arc length from the clamp point (half an edge beyond node 0).
        let s = (k as f64 - 0.5) * edge;
        let u = ((1.0 - s / l_m).max(0.0)).powi(2) * delta;
        worst = worst.max(((q.x - p.x) - u).abs());
    }
    eprintln!("axial drag: worst displacement error {worst:.2e} (delta {delta:.3e})");
    assert!(worst <= 0.03 * delta, "displacement profile off by {worst}");
}

/// The capstan: the cable wrapped half around a peg of radius 47.5 (the cable's axis at
/// about 50 mm), gravity off, a dead load `F = 6000` on its free start and its end clamped.
/// Released, the load pulls the cable round towards the start: the clamp holds
/// `F e^(-μπ)`; the clamp then pulled 30 mm away drags it round the other way: `F e^(μπ)`.
/// The tension `T` sets the bending length `sqrt(EI / T)` (9 mm and less), whose effects
/// on the wrap (a shorter contact arc, the point forces where the cable leaves the peg)
/// cancel to first order in it over the radius; 3 % (the square of that ratio, 3 %, and the
/// polygon's 0.04 rad turns). Without friction the ratio is 1.
/// The capstan's cable (see [`capstan_tension_ratio_is_exp_mu_theta`]) with its peg's lagged
/// iterations `lag` (most, tolerance), the load on and the end clamped where it is.
fn capstan(force: f64, lag: (usize, f64)) -> (Rod, Isometry3<f64>) {
    let (peg_radius, leg) = (47.5, 60.0);
    let params_of = |n| {
        cable_of(1.0, n, 0.0)
            .with_gravity(Vector3::zeros())
            .with_held_ends(HeldEnds {
                start: false,
                end: true,
            })
    };
    // Edges of about 2 mm over the legs and the half turn.
    let rho = peg_radius + RADIUS + 0.05;
    let length = 2.0 * leg + PI * rho;
    let n = (length / 2.0).round() as usize + 1;
    let mut params = params_of(n);
    params.length = length;
    let edge = params.edge_length();
    let at = |s: f64| -> Point3<f64> {
        if s < leg {
            Point3::new(s - leg, rho, 0.0)
        } else if s < leg + PI * rho {
            let phi = (s - leg) / rho;
            Point3::new(rho * phi.sin(), rho * phi.cos(), 0.0)
        } else {
            Point3::new(-(s - leg - PI * rho), -rho, 0.0)
        }
    };
    let nodes: Vec<_> = (0..n).map(|k| at(k as f64 * edge)).collect();
    let mut rod = Rod::from_nodes(params, &nodes).unwrap();
    let peg = Obstacle::peg("peg", Point3::new(0.0, 0.0, -20.0), peg_radius, 40.0, false)
        .unwrap()
        .with_friction(MU)
        .unwrap();
    // The barrier sized for the contact's load per length, `F / ρ` (the tension's), as the
    // default one is for the weight per length.
    let barrier = BarrierParams::for_cable(RADIUS, force / rho, edge).unwrap();
    let set = ContactSet::new(RADIUS, barrier, vec![peg])
        .unwrap()
        .with_lag_iterations(lag.0, lag.1)
        .unwrap();
    rod.add_shared_term(Arc::new(set));
    rod.add_term(Box::new(PointLoad {
        node: 0,
        force: Vector3::new(-force, 0.0, 0.0),
    }));
    let clamp = rod.clamp_here(End::End).unwrap();
    (rod, clamp)
}

/// The capstan: the cable wrapped half around a peg of radius 47.5 (the cable's axis at
/// about 50 mm), gravity off, a dead load `F = 6000` on its free start and its end clamped.
/// Released, the load pulls the cable round towards the start: the clamp holds
/// `F e^(-μπ)`; the clamp then pulled 30 mm away drags it round the other way: `F e^(μπ)`.
/// The tension `T` sets the bending length `sqrt(EI / T)` (9 mm and less), whose effects
/// on the wrap (a shorter contact arc, the point forces where the cable leaves the peg)
/// cancel to first order in it over the radius; 3 % (the square of that ratio, 3 %, and the
/// polygon's 0.04 rad turns). Without friction the ratio is 1.
#[test]
fn capstan_tension_ratio_is_exp_mu_theta() {
    let force = 6000.0;
    let (mut rod, clamp) = capstan(force, (40, 1e-6));
    rod.equilibrate().unwrap();
    let released = rod.reaction(End::End).unwrap().force.norm() / force;
    let mut pulled = clamp;
    pulled.translation.vector.x -= 30.0;
    rod.solve_to(&[(End::End, pulled)]).unwrap();
    let dragged = rod.reaction(End::End).unwrap().force.norm() / force;
    let e = (MU * PI).exp();
    eprintln!(
        "capstan: released {released:.4} (predicted {:.4}), dragged {dragged:.4} (predicted {e:.4})",
        1.0 / e
    );
    assert!(
        (released * e - 1.0).abs() <= 0.03,
        "released ratio {released}"
    );
    assert!((dragged / e - 1.0).abs() <= 0.03, "dragged ratio {dragged}");
}

/// Lagged normal forces that do not settle within the allowed iterations fail the solve
/// with an error naming the contact, and leave the rod as it was.
#[test]
fn unsettled_friction_fails_naming_the_contact_and_changes_nothing() {
    let (mut rod, _) = capstan(6000.0, (1, 1e-9));
    let before = rod.nodes().to_vec();
    let err = rod.equilibrate().unwrap_err();
    let SolveError::LagNotConverged {
        ref source_name,
        source_index,
        ..
    } = err
    else {
        panic!("{err}");
    };
    assert_eq!((source_name.as_str(), source_index), ("peg", 0), "{err}");
    assert!(err.to_string().contains("`peg`"), "{err}");
    assert_eq!(rod.nodes(), &before[..]);
}

/// μ = 0 set on every obstacle solves the Task C scene bit for bit as the frictionless
/// set does (no lagged term, no lagged iteration, the secant stiffening on).
#[test]
fn zero_friction_is_the_frictionless_solve_bit_for_bit() {
    let params = crate::scene::cable(85).with_held_ends(HeldEnds::BOTH);
    let solve = |mu: Option<f64>| {
        let set = crate::scene::contacts(&params, &crate::scene::PEGS);
        let obstacles = set
            .obstacles()
            .iter()
            .map(|o| match mu {
                Some(mu) => o.clone().with_friction(mu).unwrap(),
                None => o.clone(),
            })
            .collect();
        let set = ContactSet::new(RADIUS, *set.params(), obstacles).unwrap();
        let [x, y, z] = crate::scene::LEFT_START;
        let mut rod = Rod::straight(params, Point3::new(x, y, z), Vector3::x()).unwrap();
        rod.add_shared_term(Arc::new(set));
        rod.clamp(End::Start, pose(x, y, z, 0.0)).unwrap();
        let [rx, ry, rz] = crate::scene::RIGHT_CLAMP;
        rod.solve_to(&[(End::End, pose(rx, ry, rz, 0.0))]).unwrap();
        for k in 1..=5 {
            let t = f64::from(k) * 8.0;
            rod.solve_to(&[(End::Start, pose(x + t, y - 0.5 * t, z + 0.2 * t, 0.0))])
                .unwrap();
        }
        rod.nodes().to_vec()
    };
    assert_eq!(solve(Some(0.0)), solve(None));
}

/// The Task C teaching path of `pressed_on_board` (the left gripper from (4, 70, 19) to
/// (80, 70, 30) in 200 steps, the cable pressed onto the board on the way) with μ = 0.3 on
/// the board and the pegs: every step solves, to the tolerances, without penetration, and
/// no increment needs more than 100 Newton iterations with its lagged iterations (the
/// bound of `pressed_on_board`; 34 measured, 292 before slow stretch-projected steps went to
/// the modified Cholesky with friction).
#[test]
fn task_c_path_with_friction_solves_every_step() {
    let params = crate::scene::cable_of(176.1, 85, LINEAR_DENSITY).with_held_ends(HeldEnds::BOTH);
    let set = crate::scene::contacts(&params, &crate::scene::PEGS);
    let obstacles = set
        .obstacles()
        .iter()
        .map(|o| o.clone().with_friction(MU).unwrap())
        .collect();
    let set = Arc::new(ContactSet::new(RADIUS, *set.params(), obstacles).unwrap());
    let mut rod = crate::scene::teaching_rod(params, set.clone());
    let (mut total, mut worst) = (0, 0);
    for j in 1..=200 {
        let rep = crate::scene::teaching_step(&mut rod, j);
        assert!(
            set.report(rod.nodes()).unwrap().min_gap.unwrap() > 0.0,
            "step {j}"
        );
        total += rep.iterations;
        worst = worst.max(rep.max_increment_iterations);
    }
    eprintln!(
        "task C path with friction: {total} Newton iterations over 200 steps, max {worst} per \
         increment"
    );
    assert!(worst <= 100, "an increment needed {worst} iterations");
}
