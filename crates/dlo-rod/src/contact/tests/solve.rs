//! Newton on the contact energy: a node settled on the board and a segment pressed against a
//! peg, the barrier's force inverted, the balanced gaps, and one stiffened step landing nodes
//! at their equilibrium.

use super::*;
use crate::term::Compliance;

/// An external energy with gradient and dense Hessian.
type External<'a> = dyn Fn(&[Point3<f64>]) -> (f64, Vec<Vector3<f64>>, DMatrix<f64>) + 'a;

/// Levenberg-damped Newton with the contact term, an external linear/quadratic energy and the step
/// bound; returns the final positions.
fn newton(set: &ContactSet, mut x: Vec<Point3<f64>>, ext: &External<'_>) -> Vec<Point3<f64>> {
    let n = x.len();
    let total = |x: &[Point3<f64>]| ext(x).0 + set.energy(x);
    for _ in 0..200 {
        let (_, mut g, mut h) = energy_gradient_hessian(set, &x);
        let (_, ge, he) = ext(&x);
        for k in 0..n {
            g[k] += ge[k];
        }
        // Levenberg damping: the external energies are linear in some directions.
        h += he + DMatrix::identity(3 * n, 3 * n);
        let rhs = DMatrix::from_iterator(3 * n, 1, g.iter().flat_map(|v| v.iter().copied()));
        if rhs.norm() < 1e-9 {
            break;
        }
        let step = h.lu().solve(&(-rhs)).unwrap();
        let dx: Vec<Vector3<f64>> = (0..n)
            .map(|k| Vector3::new(step[3 * k], step[3 * k + 1], step[3 * k + 2]))
            .collect();
        let mut alpha = set.max_step(&x, &dx);
        let e0 = total(&x);
        loop {
            let y: Vec<_> = x.iter().zip(&dx).map(|(p, d)| p + d * alpha).collect();
            assert!(set.admissible(&y));
            if total(&y) <= e0 || alpha < 1e-12 {
                x = y;
                break;
            }
            alpha *= 0.5;
        }
    }
    x
}

#[test]
fn newton_settles_a_node_on_the_board_at_the_rest_gap() {
    let (r, w, l) = (2.5, 23.36, 2.0);
    let set = ContactSet::new(
        r,
        cable_barrier(),
        vec![Obstacle::table("board", 0.0).unwrap()],
    )
    .unwrap();
    // Weight w l pulling down, released at z = 19 like the shipped scenes.
    let ext = |x: &[Point3<f64>]| {
        let mut h = DMatrix::zeros(3, 3);
        h[(0, 0)] = 1.0;
        h[(1, 1)] = 1.0;
        (
            w * l * x[0].z + 0.5 * (x[0].x.powi(2) + x[0].y.powi(2)),
            vec![Vector3::new(x[0].x, x[0].y, w * l)],
            h,
        )
    };
    let x = newton(&set, vec![Point3::new(0.0, 0.0, 19.0)], &ext);
    let gap = x[0].z - r;
    assert!(
        (gap - 0.1 * set.params().activation_distance).abs() < 1e-9,
        "gap {gap}"
    );
}

#[test]
fn newton_presses_a_segment_against_a_peg() {
    let r = 2.5;
    let set = ContactSet::new(
        r,
        cable_barrier(),
        vec![Obstacle::peg("peg", Point3::new(80.0, 80.0, 0.0), 5.0, 10.0, false).unwrap()],
    )
    .unwrap();
    let f = 100.0;
    let x0 = [Point3::new(78.0, 70.0, 2.5), Point3::new(82.0, 70.0, 2.5)];
    // Pushed in +y with force f per node; springs hold x and z.
    let ext = move |x: &[Point3<f64>]| {
        let mut e = 0.0;
        let mut g = vec![Vector3::zeros(); 2];
        let mut h = DMatrix::zeros(6, 6);
        for k in 0..2 {
            let d = x[k] - x0[k];
            e += -f * x[k].y + 0.5 * 100.0 * (d.x * d.x + d.z * d.z);
            g[k] = Vector3::new(100.0 * d.x, -f, 100.0 * d.z);
            h[(3 * k, 3 * k)] = 100.0;
            h[(3 * k + 2, 3 * k + 2)] = 100.0;
        }
        (e, g, h)
    };
    let x = newton(&set, x0.to_vec(), &ext);
    let rep = set.report(&x).unwrap();
    let gap = rep.min_gap.unwrap();
    assert!(gap > 0.0 && gap < set.params().activation_distance);
    assert!(
        (-set.params().derivative(gap) - 2.0 * f).abs() < 1e-6 * f,
        "gap {gap}"
    );
    assert!((rep.force_per_obstacle[0] - Vector3::new(0.0, -2.0 * f, 0.0)).norm() < 1e-6 * f);
    assert!(rep.obstacles[0].touching);
}

#[test]
fn gap_for_force_inverts_the_barrier_force() {
    let b = cable_barrier();
    let gh = b.activation_distance;
    for f in [1e-6, 1e-3, 0.1, 1.0, 46.72, 1e3, 1e5, 1e8] {
        let g = b.gap_for_force(f, 0.0).unwrap();
        assert!(g > 0.0 && g < gh, "force {f}: gap {g}");
        assert!(
            (-b.derivative(g) - f).abs() <= 1e-9 * f,
            "force {f}: gap {g} gives {}",
            -b.derivative(g)
        );
        // A hint above or below the answer gives the same gap.
        for hint in [0.1 * g, 0.9 * g, 1.1 * g, 0.99 * gh] {
            let h = b.gap_for_force(f, hint).unwrap();
            assert!(
                (h - g).abs() <= 1e-10 * g,
                "force {f}, hint {hint}: {h} vs {g}"
            );
        }
    }
    for f in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert_eq!(b.gap_for_force(f, 0.0), None, "force {f}");
    }
}

/// `g - (g0 + push) - C (F(g) - F(g0))`, the equations [`BarrierParams::balanced_gaps`]
/// solves.
fn balance_residual(
    b: &BarrierParams,
    g0: &[f64],
    push: &[f64],
    c: &DMatrix<f64>,
    g: &[f64],
) -> Vec<f64> {
    let m = g0.len();
    (0..m)
        .map(|i| {
            let load: f64 = (0..m)
                .map(|j| c[(i, j)] * (b.derivative(g0[j]) - b.derivative(g[j])))
                .sum();
            g[i] - g0[i] - push[i] - load
        })
        .collect()
}

#[test]
fn balanced_gaps_solve_a_linear_structure_against_the_barrier() {
    let b = cable_barrier();
    let gh = b.activation_distance;
    // One contact: the scalar equation, solved here by bisection.
    for (g0, push, c) in [(0.05, -0.2, 1e-3), (0.0125, -0.01, 1e-5), (0.1, -3.0, 1e-2)] {
        let g = b
            .balanced_gaps(&[g0], &[push], &DMatrix::from_element(1, 1, c))
            .unwrap()[0];
        let phi = |g: f64| g - g0 - push - c * (b.derivative(g0) - b.derivative(g));
        let (mut lo, mut hi) = (1e-300_f64, g0);
        for _ in 0..2000 {
            let mid = if hi / lo > 4.0 {
                (lo * hi).sqrt()
            } else {
                0.5 * (lo + hi)
            };
            if phi(mid) < 0.0 { lo = mid } else { hi = mid }
        }
        assert!(
            (g - lo).abs() <= 1e-6 * lo,
            "g0 {g0}: {g} vs bisection {lo}"
        );
        assert!(g > 0.0 && g < g0);
    }
    // Three contacts sharing nodes around a peg (from the two-peg bench): the compliance
    // is nearly singular (eigenvalues 2.7e-2, 1.2e-4, 4.3e-8).
    let g0 = [
        0.045254025013227846,
        0.01720093631519326,
        0.09159810400591262,
    ];
    let push = [
        -3.2567535138722037,
        -3.2370490055211483,
        -3.1509581778721563,
    ];
    let c = DMatrix::from_row_slice(
        3,
        3,
        &[
            0.009384010147749505,
            0.00926194615624697,
            0.008906834787977881,
            0.00926194615624697,
            0.009174671362580364,
            0.008878260191636454,
            0.008906834787977881,
            0.008878260191636454,
            0.008683833416788276,
        ],
    );
    let g = b.balanced_gaps(&g0, &push, &c).unwrap();
    for (i, r) in balance_residual(&b, &g0, &push, &c, &g).iter().enumerate() {
        assert!(g[i] > 0.0 && g[i] < gh);
        assert!(
            r.abs() <= 1e-6 * g[i],
            "contact {i}: gap {} residual {r}",
            g[i]
        );
    }
    // Random compliances and pushes (a third of them lifting), 1 to 5 contacts.
    let mut rng = rng(17);
    let mut opened = 0;
    for _ in 0..200 {
        let m = rng.random_range(1..=5);
        let a = DMatrix::from_fn(m, m, |_, _| rng.random_range(-1.0..1.0));
        let c = (&a * a.transpose() + DMatrix::identity(m, m) * 0.1)
            * 10f64.powf(rng.random_range(-5.0..-1.0));
        let g0: Vec<f64> = (0..m).map(|_| gh * rng.random_range(0.01..0.99)).collect();
        let push: Vec<f64> = g0
            .iter()
            .map(|g| {
                let sign = if rng.random_bool(1.0 / 3.0) {
                    1.0
                } else {
                    -1.0
                };
                sign * g * 10f64.powf(rng.random_range(-1.0..2.0))
            })
            .collect();
        let Some(g) = b.balanced_gaps(&g0, &push, &c) else {
            panic!("g0 {g0:?} push {push:?} c {c}")
        };
        // A contact the others lift off lets go (zero force, gap at or above ĝ).
        opened += g.iter().filter(|g| **g >= gh).count();
        for (i, r) in balance_residual(&b, &g0, &push, &c, &g).iter().enumerate() {
            assert!(g[i] > 0.0);
            assert!(
                r.abs() <= 1e-6 * g[i],
                "m {m}, contact {i}: gap {} residual {r}",
                g[i]
            );
        }
    }
    assert!(opened > 0, "no case where a contact lets go");
    // Inputs out of range.
    let one = DMatrix::from_element(1, 1, 1e-3);
    assert_eq!(b.balanced_gaps(&[], &[], &DMatrix::zeros(0, 0)), None);
    assert_eq!(b.balanced_gaps(&[0.0], &[-0.1], &one), None);
    assert_eq!(b.balanced_gaps(&[gh], &[-0.1], &one), None);
    assert_eq!(b.balanced_gaps(&[0.05], &[f64::NAN], &one), None);
    assert_eq!(b.balanced_gaps(&[0.05, 0.05], &[-0.1, -0.1], &one), None);
    assert_eq!(
        b.balanced_gaps(&[0.05], &[-0.1], &DMatrix::from_element(1, 1, -1e-3)),
        None
    );
}

/// `M⁻¹ a` with a dense inverse (the solver's factor, mocked).
struct DenseCompliance {
    m_inv: DMatrix<f64>,
}

impl Compliance for DenseCompliance {
    fn displacement(&mut self, a: &[(usize, Vector3<f64>)], out: &mut [Vector3<f64>]) -> bool {
        let mut f = DMatrix::zeros(3 * out.len(), 1);
        for (k, v) in a {
            for d in 0..3 {
                f[3 * k + d] += v[d];
            }
        }
        let u = &self.m_inv * f;
        for (k, o) in out.iter_mut().enumerate() {
            *o = Vector3::new(u[3 * k], u[3 * k + 1], u[3 * k + 2]);
        }
        true
    }
}

#[test]
fn one_stiffened_step_lands_nodes_on_the_board_at_their_equilibrium() {
    // Two nodes resting on the board, each tied by a spring of stiffness ks to a point
    // `depth` below the board's surface and to each other (kc): a linear structure, so one
    // Newton step with the stiffened matrix must land both exactly at the equilibrium gaps
    // (the board's gap is linear in the positions). Pushed in, the tangent step goes
    // through the board; lifted (an anchor above the surface), it opens the gaps too far.
    let r = 2.5;
    let set = ContactSet::new(
        r,
        cable_barrier(),
        vec![Obstacle::table("board", 0.0).unwrap()],
    )
    .unwrap();
    let b = *set.params();
    let (ks, kc) = (2.0e3, 5.0e3);
    for (depth, g0, pushed) in [
        (0.5, [0.03, 0.05], true),
        (2.0, [0.0125, 0.1], true),
        (0.05, [0.02, 0.02], true),
        (-0.004, [0.002, 0.0025], false),
        (-0.02, [0.008, 0.012], false),
    ] {
        let x = vec![
            Point3::new(0.0, 0.0, r + g0[0]),
            Point3::new(2.0, 0.0, r + g0[1]),
        ];
        let anchor = [
            Point3::new(0.0, 0.0, r - depth),
            Point3::new(2.0, 0.0, r - depth),
        ];
        // Gradient and Hessian of the structure plus the barrier.
        let (_, gc, hc) = energy_gradient_hessian(&set, &x);
        let mut grad = DMatrix::<f64>::zeros(6, 1);
        let mut hess = hc.clone();
        for k in 0..2 {
            let o = 1 - k;
            for d in 0..3 {
                grad[3 * k + d] = gc[k][d] + ks * (x[k][d] - anchor[k][d]);
                hess[(3 * k + d, 3 * k + d)] += ks;
            }
            // The tie between the nodes acts on their heights.
            grad[3 * k + 2] += kc * (x[k].z - x[o].z);
            hess[(3 * k + 2, 3 * k + 2)] += kc;
            hess[(3 * k + 2, 3 * o + 2)] -= kc;
        }
        let m_inv = hess.clone().try_inverse().unwrap();
        let step = -(&m_inv * &grad);
        let dx: Vec<Vector3<f64>> = (0..2)
            .map(|k| Vector3::new(step[3 * k], step[3 * k + 1], step[3 * k + 2]))
            .collect();
        if pushed {
            assert!(
                dx.iter().zip(&g0).all(|(d, g)| g + d.z < 0.0),
                "depth {depth}: the tangent step stays out of the board"
            );
        } else {
            assert!(dx.iter().all(|d| d.z > 0.0), "depth {depth}: not lifted");
        }
        let mut comp = DenseCompliance { m_inv };
        let stiff = set.stiffen_step(&x, &dx, &mut comp);
        assert_eq!(stiff.len(), 2);
        let mut stiffened = hess.clone();
        for s in &stiff {
            // Stiffer for a contact that takes up load, softer for one that is unloaded.
            assert_eq!(s.stiffness > 0.0, pushed, "depth {depth}: {}", s.stiffness);
            let mut a = DMatrix::<f64>::zeros(6, 1);
            for (k, v) in &s.direction {
                for d in 0..3 {
                    a[3 * k + d] += v[d];
                }
            }
            stiffened += &a * a.transpose() * s.stiffness;
        }
        let step = -(stiffened.try_inverse().unwrap() * &grad);
        // The landed state is in equilibrium: ks, kc and the barrier balance at both nodes.
        let z: Vec<f64> = (0..2).map(|k| x[k].z + step[3 * k + 2]).collect();
        for k in 0..2 {
            let gap = z[k] - r;
            assert!(
                gap > 0.0 && gap < b.activation_distance,
                "depth {depth}: gap {gap}"
            );
            let spring = ks * (anchor[k].z - z[k]) + kc * (z[1 - k] - z[k]);
            let barrier = -b.derivative(gap);
            assert!(
                (spring + barrier).abs() <= 1e-6 * barrier,
                "depth {depth}, node {k}: spring {spring}, barrier {barrier}"
            );
        }
    }
    // A step that changes the gaps by at most a fifth is left alone.
    let x = vec![
        Point3::new(0.0, 0.0, r + 0.05),
        Point3::new(2.0, 0.0, r + 0.05),
    ];
    let mut comp = DenseCompliance {
        m_inv: DMatrix::identity(6, 6),
    };
    for dz in [0.0, 0.0099, -0.0099] {
        let dx = vec![Vector3::new(0.0, 0.0, dz); 2];
        assert!(set.stiffen_step(&x, &dx, &mut comp).is_empty(), "dz {dz}");
    }
}
