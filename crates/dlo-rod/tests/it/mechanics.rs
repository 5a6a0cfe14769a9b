//! Mechanics of the rod against closed-form beam and cable solutions.

use dlo_rod::{End, PointLoad, Rod};
use nalgebra::{Point3, Vector3};

use crate::common::{pose, unit_rod};

/// Tip deflection of a cantilever clamped at the start, loaded at the tip by `p` (downwards).
fn cantilever_tip_load(n: usize, p: f64) -> (f64, f64) {
    let params = unit_rod(1.0, n);
    let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    rod.add_term(Box::new(PointLoad {
        node: n - 1,
        force: Vector3::new(0.0, 0.0, -p),
    }));
    let rep = rod.equilibrate().unwrap();
    assert!(rep.force_residual <= rep.force_tolerance);
    let tip = rod.nodes()[n - 1];
    // The clamp holds the first edge: the beam acts as if built in at the middle of that edge.
    let l_eff = 1.0 - params.edge_length() / 2.0;
    let exact = p * l_eff.powi(3) / 3.0; // EI = 1
    (-tip.z, exact)
}

/// Asserts that `deflection(n)`, a `(computed, exact)` pair, is within 1 % of beam theory for
/// N = 50 and 100 and that its error falls from N = 20 to 50 to 100.
fn assert_converges_to_beam_theory(name: &str, deflection: impl Fn(usize) -> (f64, f64)) {
    let mut errs = Vec::new();
    for n in [20, 50, 100] {
        let (d, exact) = deflection(n);
        let err = (d - exact).abs() / exact;
        errs.push(err);
        if n >= 50 {
            assert!(
                err < 0.01,
                "N = {n}: deflection {d} vs {exact} (error {err})"
            );
        }
    }
    eprintln!("cantilever {name} relative errors (N = 20, 50, 100): {errs:?}");
    assert!(
        errs[1] < errs[0] && errs[2] < errs[1],
        "errors do not fall: {errs:?}"
    );
}

#[test]
fn cantilever_tip_load_matches_beam_theory_and_converges() {
    assert_converges_to_beam_theory("tip-load", |n| cantilever_tip_load(n, 1e-3));
}

fn cantilever_self_weight(n: usize, rho: f64) -> (f64, f64) {
    let params = unit_rod(1.0, n)
        .with_linear_density(rho)
        .with_gravity(Vector3::new(0.0, 0.0, -1.0));
    let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    rod.equilibrate().unwrap();
    let tip = rod.nodes()[n - 1];
    let l_eff = 1.0 - params.edge_length() / 2.0;
    (-tip.z, rho * l_eff.powi(4) / 8.0)
}

#[test]
fn cantilever_self_weight_matches_beam_theory_and_converges() {
    assert_converges_to_beam_theory("self-weight", |n| cantilever_self_weight(n, 1e-3));
}

#[test]
fn clamped_clamped_beam_self_weight_matches_beam_theory() {
    let mut errs = Vec::new();
    for n in [21, 51, 101] {
        let rho = 1e-3;
        let params = unit_rod(1.0, n)
            .with_linear_density(rho)
            .with_gravity(Vector3::new(0.0, 0.0, -1.0));
        let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
        rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
        rod.clamp(End::End, pose(1.0, 0.0, 0.0, 0.0)).unwrap();
        rod.equilibrate().unwrap();
        let mid = rod.nodes()[(n - 1) / 2];
        // Built in at the middles of the two clamped edges.
        let l_eff = 1.0 - params.edge_length();
        let exact = rho * l_eff.powi(4) / 384.0;
        let err = (-mid.z - exact).abs() / exact;
        errs.push(err);
        if n >= 51 {
            assert!(
                err < 0.01,
                "N = {n}: sag {} vs {exact} (error {err})",
                -mid.z
            );
        }
    }
    eprintln!("clamped-clamped relative errors (N = 21, 51, 101): {errs:?}");
    assert!(errs[2] < errs[0], "errors do not fall: {errs:?}");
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

#[test]
fn soft_heavy_cable_approaches_the_catenary() {
    let n = 101;
    let length = 1.0;
    // Very thin: EA / EI = 4 / r² = 4e10, EI = 1e-6, weight w = 1: w L³ / EI = 1e6.
    let r: f64 = 1e-5;
    let e = 1e-6 * 4.0 / (std::f64::consts::PI * r.powi(4));
    let params = dlo_rod::RodParams::new(length, n, r, e)
        .with_linear_density(1.0)
        .with_gravity(Vector3::new(0.0, 0.0, -1.0));
    let l = params.edge_length();
    let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
    rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
    let span = 0.6; // between the inner clamped nodes
    let rep = rod
        .solve_to(&[(End::End, pose(span + 2.0 * l, 0.0, 0.0, 0.0))])
        .unwrap();
    eprintln!("catenary solve: {rep:?}");
    let s = length - 2.0 * l;
    let a = catenary_parameter(span, s);
    let sag = a * ((span / (2.0 * a)).cosh() - 1.0);
    let mid = rod.nodes()[(n - 1) / 2];
    let err = (-mid.z - sag).abs() / sag;
    eprintln!("catenary sag {} vs {sag} (error {err})", -mid.z);
    assert!(err < 0.01, "sag {} vs catenary {sag}", -mid.z);
    // The shape, not only the sag: every node within 1% of the sag of the catenary.
    let x1 = rod.nodes()[1].x;
    for p in &rod.nodes()[1..n - 1] {
        let u = p.x - x1 - span / 2.0;
        let z = a * ((u / a).cosh() - (span / (2.0 * a)).cosh());
        assert!(
            (p.z - z).abs() < 0.01 * sag,
            "node at x = {}: z = {} vs {z}",
            p.x,
            p.z
        );
    }
}

#[test]
fn pure_twist_is_uniform_with_torque_gj_phi_over_l() {
    let n = 21;
    let params = unit_rod(1.0, n);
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
    // Twisted length: between the middles of the clamped edges (where θ lives).
    let l_eff = 1.0 - params.edge_length();
    let torque = gj * phi / l_eff;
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
    let l_eff = 1.0 - params.edge_length() / 2.0;
    let p_cr = std::f64::consts::PI.powi(2) / (4.0 * l_eff * l_eff);
    let q = 1e-5;
    let solve = |p: f64, q: f64| {
        let mut rod = Rod::straight(params, Point3::origin(), Vector3::x()).unwrap();
        rod.clamp(End::Start, pose(0.0, 0.0, 0.0, 0.0)).unwrap();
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
    let exact = q * ((k * l_eff).tan() - k * l_eff) / (p * k);
    let d = -rod.nodes()[n - 1].z;
    assert!(
        (d - exact).abs() < 0.01 * exact,
        "beam-column deflection {d} vs {exact}"
    );
    // Amplified relative to the lateral load alone.
    assert!(d > 1.5 * q * l_eff.powi(3) / 3.0);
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
