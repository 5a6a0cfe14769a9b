//! The step bounds and the predictor correction: `max_step` never lets a step penetrate and
//! lets a cable slide along a peg, `max_jump` bounds node moves, a sliding prediction keeps its
//! gaps.

use super::*;

#[test]
fn max_step_never_allows_penetration() {
    let mut rng = rng(6);
    let obs = obstacles(&mut rng);
    for (label, o) in &obs {
        let set = set_of(o);
        let mut restricted = 0;
        for _ in 0..200 {
            let x = {
                let t = rng.random_range(0.02..3.0) * GH;
                cable_near(o, &mut rng, t)
            };
            if !set.admissible(&x) {
                continue;
            }
            let toward: Vec<Vector3<f64>> = x
                .iter()
                .map(|p| {
                    let n = o.closest_feature(p).eval(p, false).normal;
                    -n * rng.random_range(0.0..3.0) + unit(&mut rng) * rng.random_range(0.0..1.5)
                })
                .collect();
            let alpha = set.max_step(&x, &toward);
            assert!(alpha > 0.0 && alpha <= 1.0, "{label}: {alpha}");
            if alpha < 1.0 {
                restricted += 1;
            }
            let before = set.element_gaps(0, &x);
            for i in 1..=40 {
                let frac = i as f64 / 40.0;
                let y: Vec<_> = x
                    .iter()
                    .zip(&toward)
                    .map(|(p, d)| p + d * (alpha * frac))
                    .collect();
                let rep = set.report(&y).unwrap();
                assert!(
                    set.admissible(&y),
                    "{label}: step {alpha} x {frac} penetrates"
                );
                assert!(rep.min_gap.unwrap() > 0.0, "{label}");
                assert!(set.energy(&y).is_finite(), "{label}");
                // The documented guarantee: each pair keeps 10 % of its gap (pairs whose swept
                // box misses the obstacle are only guaranteed to stay out of contact).
                for (k, (g_x, g_y)) in before.iter().zip(set.element_gaps(0, &y)).enumerate() {
                    let swept: Vec<Point3<f64>> = if o.is_half_space() {
                        vec![x[k], x[k] + toward[k]]
                    } else {
                        vec![x[k], x[k + 1], x[k] + toward[k], x[k + 1] + toward[k + 1]]
                    };
                    let refs: Vec<&Point3<f64>> = swept.iter().collect();
                    if g_x.gap > 0.0 && !o.far_from(&refs, R) {
                        assert!(
                            g_y.gap >= (1.0 - STEP_FRACTION) * g_x.gap * (1.0 - 1e-9),
                            "{label}: element {k} gap {} -> {}",
                            g_x.gap,
                            g_y.gap
                        );
                    }
                }
            }
        }
        assert!(
            restricted > 20,
            "{label}: steps were restricted only {restricted} times"
        );
    }
}

#[test]
fn max_step_is_exact_for_the_table() {
    let set = ContactSet::new(
        2.5,
        BarrierParams::new(0.125, 30.0).unwrap(),
        vec![Obstacle::table("board", 0.0).unwrap()],
    )
    .unwrap();
    let x = vec![Point3::new(0.0, 0.0, 2.6), Point3::new(2.0, 0.0, 2.7)];
    let dx = vec![Vector3::new(5.0, 0.0, -0.2), Vector3::new(5.0, 0.0, 0.0)];
    // Tangential motion does not restrict; the first node may use 90 % of its 0.1 gap.
    assert!((set.max_step(&x, &dx) - 0.45).abs() < 1e-12);
    let up = vec![Vector3::new(0.0, 0.0, 1.0); 2];
    assert_eq!(set.max_step(&x, &up), 1.0);
}

#[test]
fn max_step_lets_the_cable_slide_along_a_peg() {
    let r = 2.5;
    let set = ContactSet::new(
        r,
        cable_barrier(),
        vec![Obstacle::peg("peg", Point3::new(80.0, 80.0, 0.0), 5.0, 10.0, false).unwrap()],
    )
    .unwrap();
    let g0 = 0.0125;
    let y = 80.0 - 5.0 - r - g0;
    let x = vec![Point3::new(79.0, y, 2.5), Point3::new(81.0, y, 2.5)];
    // Sliding past the peg (tangentially) does not restrict the step...
    let slide = vec![Vector3::new(3.0, 0.0, 0.0); 2];
    assert_eq!(set.max_step(&x, &slide), 1.0);
    // ...moving straight at it keeps 10 % of the gap (exact for a pure approach)...
    let push = vec![Vector3::new(0.0, 1.0, 0.0); 2];
    let alpha = set.max_step(&x, &push);
    assert!((alpha - STEP_FRACTION * g0).abs() < 1e-9, "{alpha}");
    // ...and a mixed step is bounded by its approach, not by its length.
    let mixed = vec![Vector3::new(3.0, 0.1, 0.0); 2];
    let alpha = set.max_step(&x, &mixed);
    assert!(
        alpha > 0.5 * STEP_FRACTION * g0 / 0.1 && alpha <= 1.0,
        "{alpha}"
    );
}

/// A cable lying in contact around a peg (axis z at `c`, radius 5, cable radius 2.5) on an
/// arc at the gap `g0`, and the same arc turned about the axis by `angle` but moved along the
/// chord (what a linear predictor does).
fn arc_on_peg(g0: f64, angle: f64) -> (ContactSet, Vec<Point3<f64>>, Vec<Point3<f64>>) {
    let r = 2.5;
    let c = Point3::new(80.0, 80.0, 0.0);
    let set = ContactSet::new(
        r,
        cable_barrier(),
        vec![Obstacle::peg("peg", c, 5.0, 40.0, false).unwrap()],
    )
    .unwrap();
    // Segments of an inscribed polygon touch the circle of radius R at their midpoints.
    let (n, dphi) = (7usize, 0.25f64);
    let big = (5.0 + r + g0) / (0.5 * dphi).cos();
    let at = |phi: f64| Point3::new(c.x + big * phi.cos(), c.y + big * phi.sin(), 10.0);
    let old: Vec<_> = (0..n).map(|k| at(k as f64 * dphi)).collect();
    // The tangent of the rotation at each node, times the angle: a straight move.
    let new: Vec<_> = old
        .iter()
        .map(|p| {
            let v = p - c;
            p + Vector3::new(-v.y, v.x, 0.0) * angle
        })
        .collect();
    (set, old, new)
}

#[test]
fn a_sliding_prediction_keeps_the_gaps_around_a_peg() {
    let g0 = 1e-3;
    let (set, old, new) = arc_on_peg(g0, 0.1);
    let gaps = |x: &[Point3<f64>]| -> Vec<f64> {
        x.windows(2)
            .map(|w| {
                segment_distance(&set.obstacles()[0], &w[0], &w[1], false)
                    .at
                    .phi
                    - 2.5
            })
            .collect()
    };
    for g in gaps(&old) {
        assert!((g - g0).abs() < 1e-9, "{g}");
    }
    // The straight move opens every gap by about R (1 - cos 0.1) ≈ 0.04 (40 g0).
    let opened = gaps(&new);
    assert!(opened.iter().all(|g| *g > 20.0 * g0), "{opened:?}");
    let mut corrected = new.clone();
    set.correct_prediction(&old, &mut corrected);
    let kept = gaps(&corrected);
    for g in &kept {
        assert!(
            *g >= g0 / PREDICTION_GAP_FACTOR - 1e-9 && *g <= g0 * PREDICTION_GAP_FACTOR + 1e-9,
            "{kept:?}"
        );
    }
    assert!(set.admissible(&corrected));
    // Elements out of the band are not moved: a cable far from the peg is left alone.
    let far: Vec<_> = old
        .iter()
        .map(|p| p + Vector3::new(0.0, 0.0, 100.0))
        .collect();
    let mut moved: Vec<_> = far
        .iter()
        .map(|p| p + Vector3::new(0.3, 0.0, 0.0))
        .collect();
    let before = moved.clone();
    set.correct_prediction(&far, &mut moved);
    assert_eq!(moved, before);
    // Mismatched input is left unchanged.
    let mut short = new[..3].to_vec();
    set.correct_prediction(&old, &mut short);
    assert_eq!(short, new[..3].to_vec());
}

#[test]
fn max_jump_bounds_node_moves_by_the_narrowest_obstacle() {
    let (set, old, _) = arc_on_peg(1e-3, 0.0);
    // Peg: width 10, cable diameter 5: moves up to JUMP_FRACTION * 15 are allowed.
    let limit = JUMP_FRACTION * 15.0;
    let small = vec![Vector3::new(0.0, 0.0, 0.9 * limit); old.len()];
    assert_eq!(set.max_jump(&old, &small), 1.0);
    let mut big = small.clone();
    big[3] = Vector3::new(0.0, 0.0, 4.0 * limit);
    assert!((set.max_jump(&old, &big) - 0.25).abs() < 1e-12);
    // Invalid input gives the smallest positive step.
    assert_eq!(set.max_jump(&old, &big[..2]), f64::MIN_POSITIVE);
    // A half-space alone bounds nothing (the straight path stays above the plane).
    let table = ContactSet::new(
        2.5,
        cable_barrier(),
        vec![Obstacle::table("t", 0.0).unwrap()],
    )
    .unwrap();
    assert_eq!(table.max_jump(&old, &big), 1.0);
}
