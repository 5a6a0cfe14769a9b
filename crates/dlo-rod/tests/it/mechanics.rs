//! Mechanics of the rod against the continuum with the true lengths: closed-form beam,
//! cable and twist solutions and the heavy elastica by shooting, with the order of
//! convergence measured.

use dlo_rod::{End, HeldEnds, PointLoad, Rod, RodParams};
use nalgebra::{Point3, Vector3};

use crate::common::{pose, unit_rod};

/// Node counts of the convergence studies: the edge length about halves from each to the next.
const NODES: [usize; 3] = [26, 51, 101];

/// The errors `|computed / exact - 1|` of `case(n)` (a `(computed, exact)` pair) for
/// [`NODES`], as [`assert_second_order_at`].
fn assert_second_order(
    name: &str,
    tolerance: [f64; 2],
    case: impl Fn(usize) -> (f64, f64),
) -> [f64; 3] {
    assert_second_order_at(&NODES, name, tolerance, case)
}

/// The errors `|computed / exact - 1|` of `case(n)` (a `(computed, exact)` pair) for
/// the three node counts `nodes`, asserting the error at N = 51 and N = 101 below `tolerance` and that it
/// falls at second order: at least 3.5 times from each N to the next. Returns them.
fn assert_second_order_at(
    nodes: &[usize; 3],
    name: &str,
    tolerance: [f64; 2],
    case: impl Fn(usize) -> (f64, f64),
) -> [f64; 3] {
    let errs = nodes.map(|n| {
        let (d, exact) = case(n);
        (d / exact - 1.0).abs()
    });
    eprintln!(
        "{name}: relative errors at N = {nodes:?}: {:.3e} {:.3e} {:.3e}, ratios {:.2} {:.2}",
        errs[0],
        errs[1],
        errs[2],
        errs[0] / errs[1],
        errs[1] / errs[2]
    );
    assert!(
        errs[1] < tolerance[0] && errs[2] < tolerance[1],
        "{name}: errors {errs:?} over {tolerance:?}"
    );
    for k in 0..2 {
        assert!(
            errs[k] >= 3.5 * errs[k + 1],
            "{name}: not second order from N = {} to {}: errors {errs:?}",
            NODES[k],
            NODES[k + 1]
        );
    }
    errs
}

/// A unit cantilever (`EI = 1`, nearly inextensible) held at the start, at rest along +x.
fn cantilever(params: RodParams) -> Rod {
    let params = params.with_held_ends(HeldEnds::START);
    let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    rod
}

/// Tip deflection of a unit cantilever loaded at the tip by `p` (downwards), and `PL³/3EI`.
fn cantilever_tip_load(n: usize, p: f64) -> (f64, f64) {
    let mut rod = cantilever(thin_unit_rod(n));
    rod.add_term(Box::new(PointLoad {
        node: n - 1,
        force: Vector3::new(0.0, 0.0, -p),
    }));
    let rep = rod.equilibrate().unwrap();
    assert!(rep.force_residual <= rep.force_tolerance);
    (-rod.nodes()[n - 1].z, p / 3.0)
}

#[test]
fn cantilever_tip_load_converges_at_second_order_to_beam_theory() {
    assert_second_order("tip load", [2e-3, 5e-4], |n| cantilever_tip_load(n, 1e-4));
}

/// A slender unit rod (`EI = 1`, `EA = 4e6`): axial strain stays below 1e-5 of the
/// bending effects in these tests, so that the inextensible references hold.
fn thin_unit_rod(n: usize) -> RodParams {
    let r: f64 = 1e-3;
    let e = 4.0 / (std::f64::consts::PI * r.powi(4));
    RodParams::new(1.0, n, r, e).with_shear_modulus(e / 3.0)
}

/// Tip deflection of a unit cantilever under its weight `rho` per length, and `wL⁴/8EI`.
fn cantilever_self_weight(n: usize, rho: f64) -> (f64, f64) {
    let params = thin_unit_rod(n)
        .with_linear_density(rho)
        .with_gravity(Vector3::new(0.0, 0.0, -1.0));
    let mut rod = cantilever(params);
    rod.equilibrate().unwrap();
    (-rod.nodes()[n - 1].z, rho / 8.0)
}

#[test]
fn cantilever_self_weight_converges_at_second_order_to_beam_theory() {
    assert_second_order("self weight", [2e-3, 5e-4], |n| {
        cantilever_self_weight(n, 1e-4)
    });
}

#[test]
fn clamped_clamped_beam_self_weight_converges_at_second_order_to_beam_theory() {
    // Odd node counts with an odd number of free edges, so that a node is at mid-span.
    assert_second_order_at(&[25, 49, 97], "clamped-clamped", [2e-3, 5e-4], |n| {
        let rho = 1e-3;
        let params = thin_unit_rod(n)
            .with_held_ends(HeldEnds::BOTH)
            .with_linear_density(rho)
            .with_gravity(Vector3::new(0.0, 0.0, -1.0));
        let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
        rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
        rod.clamp(End::End, pose(1.0, 0.0, 0.0, 0.0)).unwrap();
        rod.equilibrate().unwrap();
        // Node (N - 1) / 2 is at mid-span: the free length starts half an edge after node 0.
        let mid = rod.nodes()[(n - 1) / 2];
        assert!((mid.x - 0.5).abs() < 1e-9, "mid-span node at x = {}", mid.x);
        (-mid.z, rho / 384.0)
    });
}

/// The tip drop of a heavy cantilever (the large-deflection heavy elastica), by shooting:
/// `θ' = φ`, `EI φ' = w (L - s) (1 + ε) cos θ` with `θ` the tangent's angle above the
/// horizontal, `ε = -w (L - s) sin θ / EA` the axial strain of the rod's stretching term,
/// `θ(0) = 0` and `φ(L) = 0`, `s` the arc length at rest; returns `-∫ (1 + ε) sin θ ds`.
/// RK4 with 4 000 steps, the clamp's curvature `φ(0)` found by bisection.
fn heavy_elastica_tip_drop(length: f64, ei: f64, ea: f64, w: f64) -> f64 {
    let rhs = |s: f64, [_, theta, phi]: [f64; 3]| {
        let arm = w * (length - s);
        let strain = -arm * theta.sin() / ea;
        [
            -(1.0 + strain) * theta.sin(),
            phi,
            arm * (1.0 + strain) * theta.cos() / ei,
        ]
    };
    let shoot = |phi0: f64| {
        let steps = 4000;
        let h = length / steps as f64;
        let mut y = [0.0, 0.0, phi0];
        for k in 0..steps {
            let s = k as f64 * h;
            let add = |y: [f64; 3], d: [f64; 3], f: f64| [0, 1, 2].map(|i| y[i] + f * d[i]);
            let k1 = rhs(s, y);
            let k2 = rhs(s + h / 2.0, add(y, k1, h / 2.0));
            let k3 = rhs(s + h / 2.0, add(y, k2, h / 2.0));
            let k4 = rhs(s + h, add(y, k3, h));
            y = [0, 1, 2].map(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        }
        y
    };
    // φ(L) grows with φ(0); it is positive at 0 and negative below -2 w L² / EI.
    let (mut lo, mut hi) = (-2.0 * w * length * length / ei, 0.0);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if shoot(mid)[2] > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    shoot(0.5 * (lo + hi))[0]
}

#[test]
fn heavy_elastica_reference_matches_small_deflection_theory() {
    // The reference itself: at wL³/EI = 1e-3 the drop is wL⁴/8EI to 1e-6.
    let (ei, w) = (2.0, 1e-3 * 2.0 / 8.0);
    let drop = heavy_elastica_tip_drop(2.0, ei, 1e12, w);
    let linear = w * 16.0 / (8.0 * ei);
    assert!((drop / linear - 1.0).abs() < 1e-6, "{drop} vs {linear}");
}

#[test]
fn heavy_cantilever_tip_drop_converges_at_second_order_to_the_elastica() {
    // The cable of the scenarios (E = 1.5e4, r = 2.5, 100 mm long, held at the start, its
    // other end free), its weight per length set for wL³/EI from 0.1 to 10.
    let length = 100.0;
    for q in [0.1, 2.0, 5.0, 10.0] {
        let base = RodParams::new(length, 3, 2.5, 1.5e4);
        let (ei, ea) = (base.stiffness().bend[0], base.stiffness().stretch);
        let w = q * ei / length.powi(3);
        let exact = heavy_elastica_tip_drop(length, ei, ea, w);
        assert_second_order(
            &format!("heavy cantilever wL³/EI = {q}"),
            [4e-3, 1.5e-3],
            |n| {
                let params = RodParams {
                    num_nodes: n,
                    ..base
                }
                .with_held_ends(HeldEnds::START)
                .with_linear_density(w)
                .with_gravity(Vector3::new(0.0, 0.0, -1.0));
                let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
                rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
                let rep = rod.equilibrate().unwrap();
                assert!(rep.force_residual <= rep.force_tolerance);
                (-rod.nodes()[n - 1].z, exact)
            },
        );
    }
}

/// Solves `2 a sinh(D / 2a) = S` for the catenary parameter `a`.
fn catenary_parameter(d: f64, s: f64) -> f64 {
    let (mut lo, mut hi) = (1e-6_f64, 1e6_f64);
    for _ in 0..200 {
        let a = (lo * hi).sqrt();
        if 2.0 * a * (d / (2.0 * a)).sinh() > s {
            lo = a;
        } else {
            hi = a;
        }
    }
    (lo * hi).sqrt()
}

/// A limp heavy cable (`w L³ / EI = 1e6`) of length 1 hung between clamp points 0.6 apart:
/// the relative error of its sag and the largest distance of a free node from the catenary
/// through the clamp points, over the sag.
fn limp_cable_errors(n: usize) -> (f64, f64) {
    let length = 1.0;
    // Very thin: EA / EI = 4 / r² = 4e10, EI = 1e-6, weight w = 1.
    let r: f64 = 1e-5;
    let e = 1e-6 * 4.0 / (std::f64::consts::PI * r.powi(4));
    let params = RodParams::new(length, n, r, e)
        .with_held_ends(HeldEnds::BOTH)
        .with_linear_density(1.0)
        .with_gravity(Vector3::new(0.0, 0.0, -1.0));
    let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    let span = 0.6;
    rod.solve_to(&[(End::End, pose(span, 0.0, 0.0, 0.0))])
        .unwrap();
    let a = catenary_parameter(span, length);
    let sag = a * ((span / (2.0 * a)).cosh() - 1.0);
    let mid = rod.nodes()[(n - 1) / 2];
    let sag_err = (-mid.z / sag - 1.0).abs();
    let shape_err = rod.nodes()[2..n - 2]
        .iter()
        .map(|p| {
            let u = p.x - span / 2.0;
            (p.z - a * ((u / a).cosh() - (span / (2.0 * a)).cosh())).abs() / sag
        })
        .fold(0.0, f64::max);
    (sag_err, shape_err)
}

#[test]
fn soft_heavy_cable_approaches_the_catenary_at_first_order() {
    // The clamps hold nodes 1 and N - 2 level with the supports, half an edge from them,
    // where the limp cable would bend within a boundary layer of width sqrt(EI / T), far
    // below the edge length: the layer is not resolved, and the shape converges at first
    // order (the resolved equilibria of the other tests at second order).
    let (sag_101, shape_101) = limp_cable_errors(101);
    let (sag_201, shape_201) = limp_cable_errors(201);
    eprintln!(
        "catenary: sag errors {sag_101:.3e} {sag_201:.3e}, shape errors {shape_101:.3e} {shape_201:.3e}"
    );
    assert!(sag_101 < 0.01 && shape_101 < 0.05, "{sag_101} {shape_101}");
    assert!(shape_201 < 0.6 * shape_101 && sag_201 < 0.6 * sag_101);
}

#[test]
fn pure_twist_is_uniform_with_torque_gj_phi_over_l() {
    let n = 21;
    let params = unit_rod(1.0, n).with_held_ends(HeldEnds::BOTH);
    let gj = params.stiffness().twist;
    let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    let phi = 0.7;
    let end_pose = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(1.0, 0.0, 0.0),
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi),
    );
    rod.solve_to(&[(End::End, end_pose)]).unwrap();
    let tw = rod.material_twists();
    eprintln!("twists {tw:?} theta {:?}", rod.twist_angles());
    let per_node = phi / (n - 2) as f64;
    for (i, t) in tw.iter().enumerate().take(n - 1).skip(1) {
        assert!(
            (t - per_node).abs() < 1e-9,
            "node {i}: twist {t} vs {per_node}"
        );
    }
    // Straight.
    for p in rod.nodes() {
        assert!(p.y.abs() < 1e-9 && p.z.abs() < 1e-9);
    }
    // Twisted length: between the clamp points, the middles of the clamped edges (where θ
    // lives): the free length.
    let torque = gj * phi / params.length;
    let w_end = rod.reaction(End::End).unwrap();
    let w_start = rod.reaction(End::Start).unwrap();
    assert!(
        (w_end.torque.x - torque).abs() < 1e-8 * torque,
        "{:?} vs {torque}",
        w_end.torque
    );
    assert!(
        (w_start.torque.x + torque).abs() < 1e-8 * torque,
        "{:?} vs {torque}",
        w_start.torque
    );
    assert!(w_end.force.norm() < 1e-8);
    // The material frame of the last edge follows the gripper.
    let (_, m1, _) = rod.material_frame(n - 2).unwrap();
    let y = end_pose.rotation * Vector3::y();
    assert!((m1 - y).norm() < 1e-12);
}

/// Beam-column: cantilever under an axial dead load `P = 0.5 P_cr` and a small lateral tip load
/// `Q`: `δ = Q (tan kL - kL) / (P k)`, `k = sqrt(P / EI)`; and beyond `P_cr` it buckles.
#[test]
fn beam_column_amplification_and_euler_buckling() {
    let n = 81;
    let params = unit_rod(1.0, n);
    let p_cr = std::f64::consts::PI.powi(2) / 4.0;
    let q = 1e-5;
    let solve = |p: f64, q: f64| {
        let mut rod = cantilever(params);
        rod.add_term(Box::new(PointLoad {
            node: n - 1,
            force: Vector3::new(-p, 0.0, -q),
        }));
        rod.equilibrate().unwrap();
        rod
    };
    let p = 0.5 * p_cr;
    let rod = solve(p, q);
    let k = p.sqrt();
    let exact = q * (k.tan() - k) / (p * k);
    let d = -rod.nodes()[n - 1].z;
    assert!(
        (d - exact).abs() < 0.01 * exact,
        "beam-column deflection {d} vs {exact}"
    );
    // Amplified relative to the lateral load alone.
    assert!(d > 1.5 * q / 3.0);
    // Beyond the critical load a tiny imperfection gives a large deflection.
    let rod = solve(1.3 * p_cr, q);
    let d = -rod.nodes()[n - 1].z;
    assert!(d > 0.2, "no buckling above P_cr: tip deflection {d}");
}

#[test]
fn natural_curvature_relaxes_to_a_circular_arc_bending_towards_m1() {
    let n = 31;
    let k = 2.0; // 1/length
    let params = unit_rod(1.0, n).with_natural_curvature(nalgebra::Vector2::new(k, 0.0));
    let l = params.edge_length();
    let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    rod.equilibrate().unwrap();
    let x = rod.nodes();
    for i in 1..n - 1 {
        let a = x[i] - x[i - 1];
        let b = x[i + 1] - x[i];
        let turn = a.angle(&b);
        assert!(
            (turn - k * l).abs() < 1e-8,
            "node {i}: turning angle {turn} vs {}",
            k * l
        );
        // Bends towards m1 = +y of the identity gripper: the binormal is +z.
        let bn = a.cross(&b).normalize();
        assert!((bn - Vector3::z()).norm() < 1e-8, "node {i}: binormal {bn}");
    }
    let e = rod.energy_breakdown();
    assert!(e.bend < 1e-12 && e.twist < 1e-12, "{e:?}");
}
