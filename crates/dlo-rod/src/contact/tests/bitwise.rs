//! Exactness of the shortcuts: the cached pairs and the broad phase change no number, bit for
//! bit.

use super::*;

#[test]
fn cached_pairs_give_the_bits_of_a_fresh_evaluation() {
    // Every shape, a cable near each: energy, then gradient and Hessian at the same positions
    // (from the cache), at perturbed positions (a miss), and after an obstacle-restricted
    // evaluation; each equal bit for bit to a fresh set's (an empty cache).
    let mut rng = rng(91);
    let all: Vec<Obstacle> = obstacles(&mut rng).into_iter().map(|(_, o)| o).collect();
    for o in &all {
        let floor = Obstacle::table("floor far below", -100.0).unwrap();
        let set = ContactSet::new(R, params(), vec![o.clone(), floor]).unwrap();
        for _ in 0..20 {
            let target = rng.random_range(0.001..0.03);
            let x = cable_near(o, &mut rng, target);
            let fresh = |y: &[Point3<f64>]| energy_gradient_hessian(&set.clone(), y);
            let e = set.energy(&x);
            let (e1, g1, h1) = energy_gradient_hessian(&set, &x);
            let (e0, g0, h0) = fresh(&x);
            assert_eq!(e.to_bits(), e0.to_bits());
            assert_eq!(e1.to_bits(), e0.to_bits());
            assert_eq!(g1, g0);
            assert_eq!(h1, h0);
            let y = perturbed(&x, 4, 1e-3);
            let _ = set.obstacle_energy(&y, 1);
            let (e2, g2, h2) = energy_gradient_hessian(&set, &y);
            let (e3, g3, h3) = fresh(&y);
            assert_eq!(e2.to_bits(), e3.to_bits());
            assert_eq!((g2, h2), (g3, h3));
        }
    }
}

/// The broad phase changes no number: a set with 300 far pegs added gives the same
/// energy, gradient, Hessian, step bounds, admissibility and report (gaps, contacts,
/// forces) bit for bit, on random cables around a peg and the board.
#[test]
fn far_obstacles_change_no_number() {
    let near = || {
        vec![
            Obstacle::table("board", 0.0).unwrap(),
            Obstacle::peg("peg", Point3::new(20.0, 3.0, 0.0), 4.0, 10.0, false).unwrap(),
        ]
    };
    let mut with_far = near();
    for k in 0..300 {
        let (i, j) = (k / 20, k % 20);
        let at = Point3::new(500.0 + 20.0 * i as f64, -200.0 + 20.0 * j as f64, 0.0);
        with_far.push(Obstacle::peg(format!("far{k}"), at, 4.0, 10.0, false).unwrap());
    }
    let a = ContactSet::new(2.5, cable_barrier(), near()).unwrap();
    let b = ContactSet::new(2.5, cable_barrier(), with_far).unwrap();
    let mut r = rng(77);
    for _ in 0..200 {
        let x: Vec<_> = (0..20)
            .map(|i| {
                let jitter = unit(&mut r) * r.random_range(0.0..1.5);
                Point3::new(2.0 * i as f64, 3.0 + 7.0 * r.random::<f64>(), 2.6) + jitter
            })
            .collect();
        let dx: Vec<_> = (0..20).map(|_| unit(&mut r) * 0.5).collect();
        let (ea, ga, ha) = energy_gradient_hessian(&a, &x);
        let (eb, gb, hb) = energy_gradient_hessian(&b, &x);
        assert_eq!(ea.to_bits(), eb.to_bits());
        assert_eq!((ga, ha), (gb, hb));
        assert_eq!(a.max_step(&x, &dx).to_bits(), b.max_step(&x, &dx).to_bits());
        assert_eq!(a.admissible(&x), b.admissible(&x));
        let (ra, rb) = (a.report(&x).unwrap(), b.report(&x).unwrap());
        assert_eq!(ra.min_gap, rb.min_gap);
        assert_eq!(ra.contacts, rb.contacts);
        assert_eq!(ra.node_forces, rb.node_forces);
        assert_eq!(ra.obstacles[..2], rb.obstacles[..2]);
        assert!(rb.obstacles[2..].iter().all(|o| o.min_gap.is_none()));
        let clamp = [x[0], x[1]];
        assert_eq!(
            a.check_clamp(crate::End::Start, clamp),
            b.check_clamp(crate::End::Start, clamp)
        );
    }
}
