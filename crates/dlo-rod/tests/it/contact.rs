//! The rod with frictionless contact (board and pegs) as an energy term: resting on the board,
//! draping over a bar, wrapping around a peg and back, a long random walk of the gripper among
//! the Task C pegs, and solves that start inadmissible.

use std::f64::consts::PI;
use std::sync::Arc;
use std::time::Instant;

use dlo_rod::contact::{ContactSet, Obstacle, ObstacleShape};
use dlo_rod::{
    End, FailureReason, HeldEnds, Rod, RodParams, SolveError, SolverHooks, SolverSettings,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::common::{max_node_distance, pose};
use crate::scene::*;

/// The weight of the rod's material: its free length and the half edges inside its grippers.
fn total_weight(params: &RodParams) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -weight_per_length() * params.material_length())
}

#[test]
fn free_cable_rests_on_the_board_at_its_radius_and_the_board_carries_its_weight() {
    let t0 = Instant::now();
    let params = cable(85);
    let set = contacts(&params, &[]);
    // Released straight just above the board (gap 0.1 mm), no gripper.
    let mut rod =
        Rod::straight(params, Point3::new(0.0, 50.0, RADIUS + 0.1), Vector3::x()).unwrap();
    rod.add_shared_term(set.clone());
    let rep = rod.equilibrate().unwrap();
    assert!(rep.force_residual <= rep.force_tolerance);
    for (k, p) in rod.nodes().iter().enumerate() {
        assert!(
            (p.z - RADIUS).abs() <= 0.01 * RADIUS,
            "node {k} rests at z = {} (radius {RADIUS})",
            p.z
        );
        assert!(p.z > RADIUS, "node {k} is in the board: z = {}", p.z);
    }
    let report = set.report(rod.nodes()).unwrap();
    assert!(report.obstacles[0].touching);
    assert_eq!(report.contacts.iter().filter(|c| c.touching).count(), 85);
    let f = report.force_per_obstacle[0];
    let w = total_weight(rod.params());
    assert!(
        (f + w).norm() <= 1e-8 * w.norm(),
        "board force {f:?} vs weight {w:?}"
    );
    // Every node is pressed onto the board (an elastic rod on the barrier's stiff foundation
    // shares its weight unevenly near the ends, but every node carries some).
    assert!(
        report
            .node_forces
            .iter()
            .all(|f| f.z > 0.0 && f.x == 0.0 && f.y == 0.0)
    );
    eprintln!("free cable on the board: {rep:?}, {:?}", t0.elapsed());
}

#[test]
fn task_c_cable_on_the_board_balances_its_weight_with_board_and_grippers() {
    let t0 = Instant::now();
    let (rod, set) = task_c(85, &PEGS);
    let report = set.report(rod.nodes()).unwrap();
    // A long stretch of the cable rests on the board (each of its nodes carries at least half
    // a node's weight), and there the cable axis is at the height of its radius.
    let node_weight = weight_per_length() * rod.params().edge_length();
    let resting: Vec<usize> = (0..rod.num_nodes())
        .filter(|&k| report.node_forces[k].z >= 0.5 * node_weight)
        .collect();
    assert!(resting.len() >= 20, "resting nodes {resting:?}");
    assert_eq!(
        resting.len(),
        resting[resting.len() - 1] - resting[0] + 1,
        "{resting:?}"
    );
    for &k in &resting {
        let z = rod.nodes()[k].z;
        assert!((z - RADIUS).abs() <= 0.01 * RADIUS, "node {k} at z = {z}");
    }
    // No node is below its radius anywhere; the pegs are not touched.
    assert!(rod.nodes().iter().all(|p| p.z > RADIUS));
    assert!(!report.obstacles[1].touching && !report.obstacles[2].touching);
    // Board + both grippers carry the weight, and the horizontal gripper forces cancel.
    let fa = rod.reaction(End::Start).unwrap().force;
    let fb = rod.reaction(End::End).unwrap().force;
    let board = report.force_per_obstacle[0];
    let w = total_weight(rod.params());
    let imbalance = board + fa + fb + w;
    assert!(
        imbalance.norm() <= 1e-8 * w.norm(),
        "board {board:?} + grippers {fa:?}, {fb:?} + weight {w:?} = {imbalance:?}"
    );
    assert!(
        board.z > 0.25 * w.norm(),
        "the board carries a good part: {board:?}"
    );
    assert!(
        fa.z > 0.0 && fb.z > 0.0,
        "both grippers hold the cable up: {fa:?} {fb:?}"
    );
    assert!((fa.x + fb.x).abs() <= 1e-8 * w.norm() && (fa.y + fb.y).abs() <= 1e-8 * w.norm());
    eprintln!(
        "Task C on the board: {} nodes rest on it, board {:.3}, grippers {:.3} {:.3}, imbalance {:.2e}, {:?}",
        resting.len(),
        board.z,
        fa.z,
        fb.z,
        imbalance.norm(),
        t0.elapsed()
    );
}

#[test]
fn cable_draped_over_a_horizontal_bar_is_symmetric_and_touches_it_on_top() {
    let t0 = Instant::now();
    let params = cable(85);
    // A horizontal bar along world y (parry's cylinder axis is local y), axis at x = 90, z = 40.
    let (bx, bz, br) = (90.0, 40.0, 5.0);
    let bar = Obstacle::new(
        "bar",
        Isometry3::translation(bx, 0.0, bz),
        ObstacleShape::Cylinder {
            radius: br,
            height: 200.0,
        },
        false,
    )
    .unwrap();
    let set = Arc::new(ContactSet::new(RADIUS, barrier(&params), vec![bar]).unwrap());
    let mut rod = Rod::straight(params, Point3::new(0.0, 0.0, 50.0), Vector3::x()).unwrap();
    rod.add_shared_term(set.clone());
    rod.clamp_here(End::Start).unwrap();
    rod.clamp_here(End::End).unwrap();
    // Both grippers go down and inwards symmetrically: the cable drapes over the bar.
    rod.solve_to(&[
        (End::Start, pose(10.0, 0.0, 20.0, 0.0)),
        (End::End, pose(170.0, 0.0, 20.0, 0.0)),
    ])
    .unwrap();
    let x = rod.nodes();
    let n = x.len();
    let mut asym: f64 = 0.0;
    for i in 0..n {
        let j = n - 1 - i;
        asym = asym
            .max((x[i].x + x[j].x - 2.0 * bx).abs())
            .max((x[i].z - x[j].z).abs())
            .max(x[i].y.abs());
    }
    assert!(asym <= 1e-6, "mirror asymmetry {asym}");
    // It hangs: the middle is the highest node, at the top of the bar, the ends far below.
    let mid = x[n / 2];
    assert!((mid.x - bx).abs() <= 1e-6);
    assert!(x.iter().all(|p| p.z <= mid.z + 1e-9));
    assert!(
        (mid.z - (bz + br + RADIUS)).abs() <= 0.01 * RADIUS,
        "top node at {mid:?}"
    );
    let report = set.report(x).unwrap();
    let touching: Vec<_> = report.contacts.iter().filter(|c| c.touching).collect();
    assert!(!touching.is_empty());
    for c in &touching {
        // On top: within 10 degrees of the top generatrix, within the cable's surface.
        assert!(c.normal.z >= (10.0_f64).to_radians().cos(), "contact {c:?}");
        assert!(c.gap > 0.0 && c.gap < 0.01 * RADIUS);
    }
    // The bar pushes straight up and carries what the grippers do not.
    let f = report.force_per_obstacle[0];
    assert!(f.z > 0.0 && f.x.abs() <= 1e-6 * f.z, "bar force {f:?}");
    let fa = rod.reaction(End::Start).unwrap().force;
    let fb = rod.reaction(End::End).unwrap().force;
    let w = total_weight(rod.params());
    assert!((f + fa + fb + w).norm() <= 1e-8 * w.norm());
    assert!((fa.z - fb.z).abs() <= 1e-6 * w.norm() && (fa.x + fb.x).abs() <= 1e-6 * w.norm());
    eprintln!(
        "drape: asymmetry {asym:.2e}, {} touching, bar force {:.2}, {:?}",
        touching.len(),
        f.z,
        t0.elapsed()
    );
}

/// Crossing count of the cable through the vertical axis at `c` between two solves: the
/// change of the swept angle minus what the moving ends explain, in turns (an integer).
fn crossings(before: &[Point3<f64>], after: &[Point3<f64>], c: (f64, f64)) -> f64 {
    let n = before.len();
    let d_sweep = swept_angle(after, c) - swept_angle(before, c);
    let d_start = wrap(angle_about(&after[0], c) - angle_about(&before[0], c));
    let d_end = wrap(angle_about(&after[n - 1], c) - angle_about(&before[n - 1], c));
    (d_sweep - (d_end - d_start)) / (2.0 * PI)
}

#[test]
fn cable_pulled_around_a_peg_wraps_it_and_unwraps_the_same_way() {
    let t0 = Instant::now();
    let (mut rod, set) = task_c(85, &PEGS);
    let initial = rod.nodes().to_vec();
    let c = PEGS[0];
    let radius = 55.0;
    // Out: from the start pose to the west of peg 0 at z = 30, then counter-clockwise around
    // it (west, south, south-east) at 55 mm from its axis; the cable, which passes north of the
    // peg, is pulled around it. Back: the same path reversed.
    let mut out = Vec::new();
    let [sx, sy, sz] = LEFT_START;
    let west = [c.0 - radius, c.1, 30.0];
    for k in 1..=20 {
        let s = k as f64 / 20.0;
        out.push([
            sx + (west[0] - sx) * s,
            sy + (west[1] - sy) * s,
            sz + (west[2] - sz) * s,
        ]);
    }
    let arc_start = out.len();
    for k in 1..=60 {
        let a = PI + 0.75 * PI * k as f64 / 60.0;
        out.push([c.0 + radius * a.cos(), c.1 + radius * a.sin(), 30.0]);
    }
    let yaw_of = |p: &[f64; 3]| (c.1 - p[1]).atan2(c.0 - p[0]);
    let mut path: Vec<[f64; 3]> = out.clone();
    path.extend(out.iter().rev().skip(1));
    path.push([sx, sy, sz]);
    let mut shapes = Vec::new();
    let mut wrap_angle = Vec::new();
    let mut peg_force = Vec::new();
    let mut touching_count = Vec::new();
    let mut prev = rod.nodes().to_vec();
    let mut worst_gap = f64::INFINITY;
    for (k, p) in path.iter().enumerate() {
        let yaw = if k + 1 == path.len() { 0.0 } else { yaw_of(p) };
        rod.solve_to(&[(End::Start, pose(p[0], p[1], p[2], yaw))])
            .unwrap_or_else(|e| panic!("waypoint {k} {p:?}: {e}"));
        let x = rod.nodes().to_vec();
        for q in PEGS {
            let turns = crossings(&prev, &x, q);
            assert!(
                turns.abs() < 1e-6,
                "waypoint {k}: the cable jumped {turns} turns through peg {q:?}"
            );
        }
        let report = set.report(&x).unwrap();
        worst_gap = worst_gap.min(report.min_gap.unwrap());
        assert!(
            report.min_gap.unwrap() > 0.0,
            "waypoint {k}: penetration {}",
            report.max_penetration
        );
        wrap_angle.push(-swept_angle(&x, c));
        peg_force.push(report.force_per_obstacle[1]);
        touching_count.push(
            report
                .contacts
                .iter()
                .filter(|q| q.obstacle == 1 && q.touching)
                .count(),
        );
        // The peg's side is vertical: it pushes horizontally, outwards from its axis.
        for q in report
            .contacts
            .iter()
            .filter(|q| q.obstacle == 1 && q.touching)
        {
            assert!(q.normal.z.abs() < 1e-9 && q.force.z.abs() <= 1e-9 * q.force.norm().max(1.0));
            let radial = Vector3::new(q.point.x - c.0, q.point.y - c.1, 0.0).normalize();
            assert!(q.normal.dot(&radial) > 1.0 - 1e-9);
        }
        shapes.push(x.clone());
        prev = x;
    }
    let m = out.len(); // shapes[m - 1] is the far end of the arc
    // The wrap angle (the angle the cable sweeps around the peg's axis) grows monotonically
    // along the arc out, and shrinks monotonically back.
    for k in arc_start..m - 1 {
        assert!(
            wrap_angle[k + 1] > wrap_angle[k],
            "out, waypoint {k}: {:?}",
            &wrap_angle[k..k + 2]
        );
    }
    for k in m - 1..m - 1 + (m - arc_start) - 1 {
        assert!(
            wrap_angle[k + 1] < wrap_angle[k],
            "back, waypoint {k}: {:?}",
            &wrap_angle[k..k + 2]
        );
    }
    assert!(wrap_angle[m - 1] - wrap_angle[arc_start] > 0.6 * PI);
    // At the far end the cable is pulled hard against the peg, in contact along the wrap.
    assert!(
        touching_count[m - 1] >= 2,
        "touching {:?}",
        touching_count[m - 1]
    );
    assert!(
        peg_force[m - 1].norm() > 100.0,
        "peg force {:?}",
        peg_force[m - 1]
    );
    // Once the cable touches the peg on the arc out, it keeps touching it up to the far end,
    // and the contact force grows with the wrap.
    let first = (arc_start..m).find(|&k| touching_count[k] > 0).unwrap();
    assert!(first < m - 5, "contact only from waypoint {first}");
    for k in first..m - 1 {
        assert!(touching_count[k + 1] > 0 && peg_force[k + 1].norm() > peg_force[k].norm());
    }
    // Unwrapping retraces the wrapping: at every waypoint of the arc back the cable has the
    // shape it had there on the way out (frictionless, quasi-static: no hysteresis), the same
    // contact, and at the end it is back in its initial shape. (On the straight approach the
    // slack cable, swung over the frictionless board by the gripper's yaw, has two equilibria
    // and may come back on the other branch, so only the arc is compared waypoint by waypoint.)
    let mut worst: f64 = 0.0;
    for k in arc_start - 1..m - 1 {
        let back = 2 * (m - 1) - k;
        let d = max_node_distance(&shapes[k], &shapes[back]);
        worst = worst.max(d);
        assert_eq!(
            touching_count[k], touching_count[back],
            "waypoint {k} vs {back}"
        );
    }
    assert!(worst <= 1e-6, "out and back differ by {worst} mm");
    let last = shapes.last().unwrap();
    let home = max_node_distance(&initial, last);
    assert!(
        home <= 1e-3,
        "final shape differs from the initial by {home} mm"
    );
    eprintln!(
        "wrap: {} solves, contact from waypoint {first}, wrap angle {:.1} -> {:.1} deg, peak peg force {:.1} ({} touching), \
         out/back difference {worst:.2e} mm, home {home:.2e} mm, min gap {worst_gap:.2e}, {:?}",
        path.len(),
        wrap_angle[arc_start].to_degrees(),
        wrap_angle[m - 1].to_degrees(),
        peg_force[m - 1].norm(),
        touching_count[m - 1],
        t0.elapsed()
    );
}

#[test]
fn random_walk_of_the_gripper_among_the_task_c_pegs_never_penetrates_or_crosses_a_peg() {
    let t0 = Instant::now();
    let (mut rod, set) = task_c(85, &PEGS);
    let edge = rod.params().edge_length();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut p = Vector3::new(LEFT_START[0], LEFT_START[1], LEFT_START[2]);
    let mut yaw: f64 = 0.0;
    // A persistent random walk (the heading diffuses), reflected at the box; the gripper stays
    // below z = 35 < 40 (the pegs' top) so the cable can never pass over a peg.
    let mut dir: Vector3<f64> = Vector3::x();
    let (lo, hi) = (
        Vector3::new(0.0, 10.0, 15.0),
        Vector3::new(140.0, 130.0, 35.0),
    );
    let (mut solved, mut refused, mut unreachable, mut failed, mut iterations) = (0, 0, 0, 0, 0);
    let (mut touch_peg, mut worst_gap, mut max_iter) = (0, f64::INFINITY, 0);
    let mut prev = rod.nodes().to_vec();
    let moves = 2000;
    for step in 0..moves {
        let jitter = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            0.3 * rng.random_range(-1.0..1.0),
        );
        dir = (dir + jitter * 0.3).normalize();
        let len: f64 = rng.random_range(0.5..1.0);
        for i in 0..3 {
            let q = p[i] + dir[i] * len;
            if q < lo[i] || q > hi[i] {
                dir[i] = -dir[i];
            }
        }
        let q = p + dir * len;
        let new_yaw = (yaw + rng.random_range(-0.02..0.02)).clamp(-PI / 2.0, PI / 2.0);
        let target = pose(q.x, q.y, q.z, new_yaw);
        // The gripper holds nodes 0 and 1: refuse poses that put either into (or within
        // 0.5 mm of touching) an obstacle.
        let inner = target * Point3::new(edge, 0.0, 0.0);
        if set.check_point(&Point3::from(q), RADIUS + 0.5).is_err()
            || set.check_point(&inner, RADIUS + 0.5).is_err()
        {
            refused += 1;
            dir = -dir;
            continue;
        }
        let before = rod.nodes().to_vec();
        match rod.solve_to(&[(End::Start, target)]) {
            Ok(rep) => {
                solved += 1;
                iterations += rep.iterations;
                max_iter = max_iter.max(rep.max_increment_iterations);
                p = q;
                yaw = new_yaw;
            }
            Err(e) => {
                // A failed solve leaves the rod exactly as it was.
                assert_eq!(
                    rod.nodes(),
                    &before[..],
                    "step {step}: state changed by a failed solve"
                );
                match e {
                    SolveError::Pose(_) => unreachable += 1,
                    SolveError::NotConverged { .. } | SolveError::LagNotConverged { .. } => {
                        failed += 1;
                        let r = set.report(rod.nodes()).unwrap();
                        let f = r.node_forces.iter().map(|f| f.norm()).fold(0.0, f64::max);
                        eprintln!(
                            "random walk step {step} (from min gap {:.1e}, largest contact force \
                             on a node {f:.1e}): {e}",
                            r.min_gap.unwrap()
                        );
                    }
                }
                dir = -dir;
                continue;
            }
        }
        let x = rod.nodes().to_vec();
        let report = set.report(&x).unwrap();
        let gap = report.min_gap.unwrap();
        worst_gap = worst_gap.min(gap);
        assert!(
            report.max_penetration <= 0.01 * RADIUS && gap > 0.0,
            "step {step}: min gap {gap} (penetration {})",
            report.max_penetration
        );
        let top = x.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        assert!(
            top < PEG_HEIGHT - RADIUS,
            "step {step}: the cable rises to z = {top}"
        );
        for c in PEGS {
            let turns = crossings(&prev, &x, c);
            assert!(
                turns.abs() < 1e-6,
                "step {step}: the cable jumped {turns} turns through the peg at {c:?}"
            );
            assert!(axis_clearance(&x, c) > PEG_RADIUS + RADIUS - 0.01 * RADIUS);
        }
        if report.obstacles[1..].iter().any(|o| o.touching) {
            touch_peg += 1;
        }
        prev = x;
    }
    let elapsed = t0.elapsed();
    eprintln!(
        "random walk: {moves} moves, {solved} solved, {refused} refused (gripper in an obstacle), \
         {unreachable} unreachable, {failed} not converged; {touch_peg} solves touch a peg; \
         {iterations} Newton iterations (max {max_iter} per solve); min gap {worst_gap:.2e}; {elapsed:?}"
    );
    // The walk really exercises the pegs, and nearly every move solves. (A failed solve is an
    // error with the rod unchanged, checked above. Newton used to stall a hair above the
    // absolute force tolerance when the cable was pulled taut around a peg (node contact
    // forces ~2e4, gaps ~1e-5: below the rounding floor of the gradient, now accepted there),
    // to crawl with a shifted Hessian (now the modified Cholesky), and to crawl with steps of
    // 1-3 % under the conservative advancement near a peg (now `max_jump`), and to give up
    // after 200 iterations on a cable snapping off a peg, or in a rare increment that finer
    // increments pass (now 1000 iterations and `SolverSettings::max_refinements`); no move
    // fails today.)
    const MAX_NOT_CONVERGED: usize = 2;
    assert!(touch_peg >= 200, "only {touch_peg} solves touch a peg");
    assert!(
        solved >= moves * 95 / 100,
        "only {solved} of {moves} moves solved"
    );
    assert!(
        failed <= MAX_NOT_CONVERGED,
        "{failed} solves did not converge"
    );
    // Contacts that take up load get the secant stiffness in the Newton step
    // (`SolverHooks::stiffen_step`): 14 618 iterations for this walk (14 166 without the
    // reuse of the elastic Hessian, `SolverSettings::hessian_reuse_drift`), 24 971 without it.
    const MAX_ITERATIONS: usize = 17_000;
    assert!(
        iterations <= MAX_ITERATIONS,
        "{iterations} Newton iterations for {moves} moves"
    );
}

#[test]
fn reusing_the_elastic_hessian_keeps_every_solution_within_the_tolerances() {
    // The same gripper path among the pegs with the default reuse, with none, and with an
    // unbounded one (every Newton step reuses the last elastic Hessian, however far the rod
    // moved: the fallbacks to the whole Hessian must then carry the solve). The path presses the cable onto the peg at (80, 80) as the
    // contact bench does, then sweeps it across the board.
    // The shipped Task C's tiny natural curvature picks the side the compressed cable buckles
    // to on the frictionless board; without it the straight start is a saddle, and the three
    // rods' Newton paths may leave it to different sides.
    let params = cable(85)
        .with_held_ends(HeldEnds::BOTH)
        .with_natural_curvature(nalgebra::Vector2::new(1e-4, 0.0));
    let (start, _) = task_c_of(params, &PEGS);
    let with = |drift: f64| {
        let mut rod = start.clone();
        rod.set_settings(SolverSettings {
            hessian_reuse_drift: drift,
            ..*start.settings()
        });
        rod
    };
    let mut rods = [with(0.003), with(0.0), with(f64::INFINITY)];
    assert_eq!(
        rods[0].settings().hessian_reuse_drift,
        SolverSettings::default().hessian_reuse_drift
    );
    // Up and aside from the left gripper's start first (the straight cable compressed on
    // the frictionless board is a saddle sideways: a first move along it leaves each rod's
    // solution free to buckle either way), then to (60, 65, 30) in steps of about 6 mm.
    let [x0, y0, _] = LEFT_START;
    let mut path = vec![[x0, y0 - 2.0, 25.0]];
    path.extend((0..=10).map(|k| {
        let t = k as f64 / 10.0;
        [x0 + (60.0 - x0) * t, y0 + (65.0 - y0) * t, 30.0]
    }));
    for k in 0..20 {
        path.push([60.0 + (k % 2) as f64, 65.0, 30.0]);
    }
    for k in 0..30 {
        path.push([
            60.0 - k as f64,
            65.0 - 0.5 * k as f64,
            30.0 - 0.3 * k as f64,
        ]);
    }
    let (mut reused, mut iterations) = ([0; 3], [0; 3]);
    let mut worst: f64 = 0.0;
    for (step, [x, y, z]) in path.into_iter().enumerate() {
        let target = pose(x, y, z, 0.0);
        for (r, rod) in rods.iter_mut().enumerate() {
            let rep = rod
                .solve_to(&[(End::Start, target)])
                .unwrap_or_else(|e| panic!("step {step}, rod {r}: {e}"));
            reused[r] += rep.hessians_reused;
            iterations[r] += rep.iterations;
        }
        // Each solution meets the force tolerance (about 4e-6, 1e-9 of the weight); two of
        // them then differ by that force over the structure's stiffness, under 1e-6 mm here.
        for other in &rods[1..] {
            let d = max_node_distance(rods[0].nodes(), other.nodes());
            worst = worst.max(d);
            assert!(d < 1e-6, "step {step}: solutions {d:.2e} mm apart");
        }
    }
    eprintln!(
        "Hessian reuse: reused {reused:?}, Newton iterations {iterations:?}, largest \
         difference {worst:.2e} mm"
    );
    assert_eq!(reused[1], 0, "reuse off, yet a Hessian was reused");
    assert!(reused[0] >= 40, "only {} Hessians reused", reused[0]);
    assert!(reused[2] > reused[0]);
    // The reused Hessians cost few iterations: the rod's part changes little over such steps.
    assert!(
        4 * iterations[0] <= 5 * iterations[1],
        "{} iterations with reuse, {} without",
        iterations[0],
        iterations[1]
    );
}

#[test]
fn solve_from_a_cable_through_a_peg_is_an_error_not_nan() {
    let params = cable(85);
    let set = contacts(&params, &PEGS);
    // Straight along y = 50 at z = 10: it runs through peg 0 at (90, 50).
    let mut rod = Rod::straight(params, Point3::new(0.0, 50.0, 10.0), Vector3::x()).unwrap();
    rod.add_shared_term(set.clone());
    assert!(!set.admissible(rod.nodes()));
    let before = rod.clone();
    let check = |e: &SolveError| match e {
        SolveError::NotConverged {
            reason,
            force_residual,
            moment_residual,
            ..
        } => {
            assert_eq!(*reason, FailureReason::NoAdmissibleStart);
            assert!(!force_residual.is_nan() && !moment_residual.is_nan());
        }
        other => panic!("unexpected error {other:?}"),
    };
    let e = rod.equilibrate().unwrap_err();
    check(&e);
    assert!(!e.to_string().contains("NaN"), "{e}");
    assert!(e.to_string().contains("into an obstacle"), "{e}");
    assert_eq!(rod.nodes(), before.nodes());
    assert!(
        rod.nodes()
            .iter()
            .all(|p| p.coords.iter().all(|v| v.is_finite()))
    );
    // With a gripper move as well: error, and neither the state nor the clamps change.
    let e = rod
        .solve_to(&[(End::Start, pose(0.0, 50.0, 12.0, 0.0))])
        .unwrap_err();
    check(&e);
    assert_eq!(rod.nodes(), before.nodes());
    assert_eq!(rod.clamp_pose(End::Start), None);
    // The energy is +inf, not NaN; the contact report says where.
    assert_eq!(rod.energy(), f64::INFINITY);
    let report = set.report(rod.nodes()).unwrap();
    assert!(report.max_penetration > 0.0 && report.obstacles[1].min_gap.unwrap() < 0.0);
}

#[test]
fn crossing_count_detects_a_jump_through_a_peg_and_not_a_move_around_it() {
    // The invariant of the random walk and the wrap test can fail: a straight cable north of a
    // peg that reappears south of it crossed it once; sliding the cable's end around the peg
    // (wrapping) crosses nothing.
    let c = (0.0, 0.0);
    let line = |y: f64| -> Vec<Point3<f64>> {
        (0..=20)
            .map(|i| Point3::new(-50.0 + 5.0 * i as f64, y, 1.0))
            .collect()
    };
    let (north, south) = (line(10.0), line(-10.0));
    assert!((crossings(&north, &south, c).abs() - 1.0).abs() < 1e-9);
    assert!(crossings(&north, &north, c).abs() < 1e-12);
    // Move the start node from (-50, 10) around the peg's west side (on a circle about its
    // axis) to (-50, -10) in small steps: the cable's end goes round, nothing crosses the peg.
    let r = 10.0_f64.hypot(50.0);
    let (a0, a1) = (10.0_f64.atan2(-50.0), (-10.0_f64).atan2(-50.0) + 2.0 * PI);
    let mut prev = north.clone();
    for k in 1..=40 {
        let a = a0 + (a1 - a0) * k as f64 / 40.0;
        let mut x = north.clone();
        x[0] = Point3::new(r * a.cos(), r * a.sin(), 1.0);
        let turns = crossings(&prev, &x, c);
        assert!(turns.abs() < 1e-9, "step {k}: {turns}");
        prev = x;
    }
    // And it ended south of the peg's axis on the west: the swept angle changed by what the
    // moving end explains.
    assert!(prev[0].y < 0.0 && prev[0].x < 0.0);
}
