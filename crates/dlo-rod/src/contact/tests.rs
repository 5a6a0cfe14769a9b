//! Tests of the contact model: derivatives against finite differences, step bound,
//! report, gripper checks, validation, and agreement with parry's queries.

use nalgebra::{DMatrix, Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::convert::{point_to_parry, pose_from_parry};
use super::feature::Feature;
use super::segment::segment_distance;
use super::*;

/// Dense Hessian for tests; checks the banded contract.
struct DenseSink {
    h: DMatrix<f64>,
}

impl DenseSink {
    fn new(n: usize) -> Self {
        Self {
            h: DMatrix::zeros(3 * n, 3 * n),
        }
    }
}

impl HessianSink for DenseSink {
    fn add_block(&mut self, i: usize, j: usize, block: &Matrix3<f64>) {
        assert!(i.abs_diff(j) <= 1, "block ({i}, {j}) is not banded");
        let mut v = self.h.view_mut((3 * i, 3 * j), (3, 3));
        v += block;
    }
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn random_pose(rng: &mut ChaCha8Rng) -> Isometry3<f64> {
    let axis = nalgebra::Unit::new_normalize(unit(rng));
    Isometry3::from_parts(
        Translation3::from(unit(rng) * rng.random_range(0.0..2.0)),
        UnitQuaternion::from_axis_angle(&axis, rng.random_range(-3.0..3.0)),
    )
}

const R: f64 = 0.3;
const GH: f64 = 0.2;

fn params() -> BarrierParams {
    BarrierParams::new(GH, 2.0).unwrap()
}

/// One obstacle of every kind (sizes about 1), at random poses.
fn obstacles(rng: &mut ChaCha8Rng) -> Vec<(&'static str, Obstacle)> {
    let mesh_points: Vec<Point3<f64>> = (0..12).map(|_| Point3::from(unit(rng) * 1.0)).collect();
    vec![
        (
            "half-space",
            Obstacle::new(
                "hs",
                random_pose(rng),
                ObstacleShape::HalfSpace {
                    normal: unit(rng) * 2.0,
                    offset: 0.3,
                },
                false,
            )
            .unwrap(),
        ),
        (
            "cylinder",
            Obstacle::new(
                "cyl",
                random_pose(rng),
                ObstacleShape::Cylinder {
                    radius: 0.6,
                    height: 1.5,
                },
                true,
            )
            .unwrap(),
        ),
        (
            "cuboid",
            Obstacle::new(
                "box",
                random_pose(rng),
                ObstacleShape::Cuboid {
                    half_extents: Vector3::new(0.5, 0.7, 0.9),
                },
                false,
            )
            .unwrap(),
        ),
        (
            "capsule",
            Obstacle::new(
                "cap",
                random_pose(rng),
                ObstacleShape::Capsule {
                    radius: 0.4,
                    length: 1.2,
                },
                false,
            )
            .unwrap(),
        ),
        (
            "ball",
            Obstacle::new(
                "ball",
                random_pose(rng),
                ObstacleShape::Ball { radius: 0.8 },
                false,
            )
            .unwrap(),
        ),
        (
            "convex mesh",
            Obstacle::new(
                "mesh",
                random_pose(rng),
                ObstacleShape::ConvexMesh {
                    points: mesh_points,
                },
                false,
            )
            .unwrap(),
        ),
    ]
}

/// The barrier of the Task C cable: radius 2.5, weight 23.36 per mm, edges of 2.
fn cable_barrier() -> BarrierParams {
    BarrierParams::for_cable(2.5, 23.36, 2.0).unwrap()
}

fn set_of(o: &Obstacle) -> ContactSet {
    ContactSet::new(R, params(), vec![o.clone()]).unwrap()
}

/// Kind of a feature, for coverage counting.
fn kind(f: &Feature) -> &'static str {
    match f {
        Feature::Plane { .. } => "plane",
        Feature::Line { radius, .. } if *radius == 0.0 => "edge",
        Feature::Line { .. } => "line",
        Feature::Point { radius, .. } if *radius == 0.0 => "vertex",
        Feature::Point { .. } => "point",
        Feature::Circle { .. } => "circle",
    }
}

/// Closest features (and interior flags) of every element: equal for all FD perturbations
/// means the distance is smooth around the sample.
fn signature(o: &Obstacle, x: &[Point3<f64>]) -> Vec<(Feature, bool, bool)> {
    if o.is_half_space() {
        return Vec::new();
    }
    x.windows(2)
        .map(|w| {
            let d = segment_distance(o, &w[0], &w[1], true);
            let p = w[0] + (w[1] - w[0]) * d.s;
            let e = w[1] - w[0];
            let k = e.dot(&(d.at.hessian * e));
            let smooth = !d.interior || k > 1e-6 * e.norm_squared();
            (o.closest_feature(&p), d.interior, smooth)
        })
        .collect()
}

/// Random 3-node cable whose first segment has a gap near `target`.
fn cable_near(o: &Obstacle, rng: &mut ChaCha8Rng, target: f64) -> Vec<Point3<f64>> {
    let center = o.pose().translation.vector;
    let p_far = Point3::from(center + unit(rng) * rng.random_range(0.5..3.0));
    let f = o.closest_feature(&p_far).eval(&p_far, false);
    let q = p_far - f.normal * f.phi;
    let n = f.normal;
    let mut t = unit(rng);
    t -= n * n.dot(&t);
    let t = (t.normalize()
        + n * rng.random_range(0.1..1.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 })
    .normalize();
    let len = rng.random_range(0.2..1.0);
    let m = q + n * (R + target);
    let mut a = m - t * (0.5 * len);
    let mut b = m + t * (0.5 * len);
    for _ in 0..8 {
        let d = if o.is_half_space() {
            let fa = o.closest_feature(&a).eval(&a, false);
            let fb = o.closest_feature(&b).eval(&b, false);
            if fa.phi < fb.phi { fa } else { fb }
        } else {
            segment_distance(o, &a, &b, false).at
        };
        let shift = d.normal * (R + target - d.phi);
        a += shift;
        b += shift;
    }
    let c = b + (unit(rng) + n).normalize() * len;
    vec![a, b, c]
}

fn energy_gradient_hessian(
    set: &ContactSet,
    x: &[Point3<f64>],
) -> (f64, Vec<Vector3<f64>>, DMatrix<f64>) {
    let mut g = vec![Vector3::zeros(); x.len()];
    let mut sink = DenseSink::new(x.len());
    let e = set.accumulate(x, &mut g, &mut sink);
    (e, g, sink.h)
}

fn perturbed(x: &[Point3<f64>], i: usize, h: f64) -> Vec<Point3<f64>> {
    let mut y = x.to_vec();
    y[i / 3][i % 3] += h;
    y
}

#[test]
fn barrier_derivatives_match_finite_differences() {
    let b = params();
    let h = 1e-7;
    for i in 1..40 {
        let g = GH * i as f64 / 40.0;
        let fd1 = (b.energy(g + h) - b.energy(g - h)) / (2.0 * h);
        let fd2 = (b.derivative(g + h) - b.derivative(g - h)) / (2.0 * h);
        assert!(
            (fd1 - b.derivative(g)).abs() <= 1e-6 * (1.0 + fd1.abs()),
            "b' at {g}"
        );
        assert!(
            (fd2 - b.second_derivative(g)).abs() <= 1e-6 * (1.0 + fd2.abs()),
            "b'' at {g}"
        );
        assert!(b.derivative(g) < 0.0 && b.second_derivative(g) > 0.0);
    }
    assert_eq!(b.energy(GH), 0.0);
    assert_eq!(b.derivative(GH * 1.5), 0.0);
    assert_eq!(b.energy(0.0), f64::INFINITY);
    // C² at the activation distance.
    assert!(b.derivative(GH * (1.0 - 1e-6)).abs() < 1e-9);
    assert!(b.second_derivative(GH * (1.0 - 1e-6)) < 1e-4);
}

#[test]
fn feature_distances_match_finite_differences() {
    let mut rng = rng(1);
    let h = 1e-6;
    for _ in 0..50 {
        let features = [
            Feature::Plane {
                normal: unit(&mut rng),
                offset: 0.3,
            },
            Feature::Line {
                point: Point3::from(unit(&mut rng)),
                dir: unit(&mut rng),
                radius: 0.2,
            },
            Feature::Point {
                center: Point3::from(unit(&mut rng)),
                radius: 0.1,
            },
            Feature::Circle {
                center: Point3::from(unit(&mut rng)),
                axis: unit(&mut rng),
                radius: 0.7,
            },
        ];
        let p = Point3::from(unit(&mut rng) * 3.0);
        for f in &features {
            let d = f.eval(&p, true);
            for i in 0..3 {
                let mut pp = p;
                let mut pm = p;
                pp[i] += h;
                pm[i] -= h;
                let (dp, dm) = (f.eval(&pp, true), f.eval(&pm, true));
                let g = (dp.phi - dm.phi) / (2.0 * h);
                assert!((g - d.normal[i]).abs() < 1e-7, "{f:?} gradient");
                let hc = (dp.normal - dm.normal) / (2.0 * h);
                assert!((hc - d.hessian.column(i)).norm() < 1e-6, "{f:?} hessian");
            }
        }
    }
}

/// Energy, gradient and Hessian against central differences near contact, for every kind.
#[test]
fn contact_derivatives_match_finite_differences_near_contact() {
    let mut rng = rng(2);
    let obs = obstacles(&mut rng);
    let h = 1e-6;
    for (label, o) in &obs {
        let set = set_of(o);
        let mut tested = 0;
        let mut kinds = std::collections::BTreeSet::new();
        let mut attempts = 0;
        while tested < 40 {
            attempts += 1;
            assert!(attempts < 4000, "{label}: could not sample configurations");
            let x = {
                let t = rng.random_range(0.1..0.9) * GH;
                cable_near(o, &mut rng, t)
            };
            let rep = set.report(&x).unwrap();
            let g0 = rep.min_gap.unwrap();
            if !(g0 > 0.05 * GH && g0 < 0.95 * GH) {
                continue;
            }
            let sig = signature(o, &x);
            if sig.iter().any(|s| !s.2) {
                continue;
            }
            let stable = (0..3 * x.len()).all(|i| {
                signature(o, &perturbed(&x, i, h)) == sig
                    && signature(o, &perturbed(&x, i, -h)) == sig
            });
            if !stable {
                continue;
            }
            for s in &sig {
                kinds.insert(kind(&s.0));
            }
            let (e, g, hess) = energy_gradient_hessian(&set, &x);
            assert!(e > 0.0 && e.is_finite(), "{label}: energy {e}");
            assert!((set.energy(&x) - e).abs() <= 1e-14 * e.abs().max(1.0));
            let scale = g.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let hscale = hess.abs().max();
            for i in 0..3 * x.len() {
                let (xp, xm) = (perturbed(&x, i, h), perturbed(&x, i, -h));
                let fd = (set.energy(&xp) - set.energy(&xm)) / (2.0 * h);
                assert!(
                    (fd - g[i / 3][i % 3]).abs() <= 1e-5 * scale + 1e-9,
                    "{label}: gradient {i}: fd {fd} vs {}",
                    g[i / 3][i % 3]
                );
                let (_, gp, _) = energy_gradient_hessian(&set, &xp);
                let (_, gm, _) = energy_gradient_hessian(&set, &xm);
                for j in 0..3 * x.len() {
                    let fdh = (gp[j / 3][j % 3] - gm[j / 3][j % 3]) / (2.0 * h);
                    assert!(
                        (fdh - hess[(j, i)]).abs() <= 1e-4 * hscale + 1e-7,
                        "{label}: hessian ({j}, {i}): fd {fdh} vs {}",
                        hess[(j, i)]
                    );
                }
            }
            assert!((&hess - hess.transpose()).abs().max() <= 1e-10 * hscale);
            tested += 1;
        }
        let expected: &[&str] = match *label {
            "half-space" => &[],
            "cylinder" => &["line", "plane", "circle"],
            "cuboid" => &["plane", "edge", "vertex"],
            "capsule" => &["line", "point"],
            "ball" => &["point"],
            _ => &["plane", "edge", "vertex"],
        };
        for k in expected {
            assert!(
                kinds.contains(k),
                "{label}: feature {k} never sampled ({kinds:?})"
            );
        }
    }
}

#[test]
fn contact_is_exactly_zero_far_from_obstacles() {
    let mut rng = rng(3);
    let obs = obstacles(&mut rng);
    let h = 1e-6;
    for (label, o) in &obs {
        let set = set_of(o);
        let mut tested = 0;
        while tested < 30 {
            let x = {
                let t = rng.random_range(1.1..5.0) * GH;
                cable_near(o, &mut rng, t)
            };
            let min_gap = set.report(&x).unwrap().min_gap.unwrap();
            if min_gap <= 1.05 * GH {
                continue;
            }
            let (e, g, hess) = energy_gradient_hessian(&set, &x);
            assert_eq!(e, 0.0, "{label}");
            assert!(g.iter().all(|v| *v == Vector3::zeros()), "{label}");
            assert!(hess.iter().all(|v| *v == 0.0), "{label}");
            for i in 0..3 * x.len() {
                assert_eq!(set.energy(&perturbed(&x, i, h)), 0.0, "{label}");
            }
            tested += 1;
        }
    }
}

#[test]
fn projected_hessian_is_positive_semidefinite() {
    let mut rng = rng(4);
    let obs = obstacles(&mut rng);
    for (label, o) in &obs {
        let mut p = params();
        p.project_hessian = true;
        let set = ContactSet::new(R, p, vec![o.clone()]).unwrap();
        let exact = set_of(o);
        for _ in 0..20 {
            let x = {
                let t = rng.random_range(0.1..0.9) * GH;
                cable_near(o, &mut rng, t)
            };
            let (e, g, hess) = energy_gradient_hessian(&set, &x);
            let (e2, g2, _) = energy_gradient_hessian(&exact, &x);
            assert_eq!(e, e2);
            assert_eq!(g, g2);
            let min_eig = hess.clone().symmetric_eigen().eigenvalues.min();
            assert!(
                min_eig >= -1e-9 * hess.abs().max().max(1.0),
                "{label}: {min_eig}"
            );
        }
    }
}

#[test]
fn segment_distance_agrees_with_parry() {
    use parry3d_f64::query;
    use parry3d_f64::shape::Segment;
    let mut rng = rng(5);
    let obs = obstacles(&mut rng);
    for (label, o) in obs.iter().skip(1) {
        for _ in 0..200 {
            let a = Point3::from(
                o.pose().translation.vector + unit(&mut rng) * rng.random_range(1.0..3.0),
            );
            let b = a + unit(&mut rng) * rng.random_range(0.0..2.0);
            let ours = segment_distance(o, &a, &b, false).at.phi;
            let seg = Segment::new(point_to_parry(&a), point_to_parry(&b));
            let theirs = query::distance(
                &parry3d_f64::math::Pose::IDENTITY,
                &seg,
                &o.parry_pose(),
                o.parry_shape(),
            )
            .unwrap()
            .distance;
            // parry's GJK stops at a tolerance (~1e-5 on curved shapes); ours is exact.
            if theirs > 0.0 {
                assert!(
                    (ours - theirs).abs() < 1e-5 * (1.0 + theirs),
                    "{label}: {ours} vs {theirs}"
                );
            } else {
                assert!(ours <= 1e-9, "{label}: {ours} but parry says intersecting");
            }
            // Exact: parry's (exact) point distance at our s* is ours, and no sample is closer.
            if ours > 0.0 {
                let d = segment_distance(o, &a, &b, false);
                let pd = |s: f64| {
                    o.parry_shape().distance_to_point(
                        &o.parry_pose(),
                        point_to_parry(&(a + (b - a) * s)),
                        true,
                    )
                };
                assert!((pd(d.s) - ours).abs() < 1e-9 * (1.0 + ours), "{label}");
                for i in 0..=200 {
                    assert!(
                        pd(i as f64 / 200.0) >= ours - 1e-12,
                        "{label}: sample closer"
                    );
                }
            }
            // Point queries agree too (signed: parry reports 0 inside with solid = true).
            let pd = o
                .parry_shape()
                .distance_to_point(&o.parry_pose(), point_to_parry(&a), true);
            let sd = o.signed_distance(&a);
            assert!(
                (sd.max(0.0) - pd).abs() < 1e-6,
                "{label}: point {sd} vs {pd}"
            );
        }
    }
    let iso = random_pose(&mut rng);
    let back = pose_from_parry(&convert::pose_to_parry(&iso));
    assert!((back.to_homogeneous() - iso.to_homogeneous()).abs().max() < 1e-14);
}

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
fn admissible_agrees_with_report() {
    let mut rng = rng(7);
    let obs = obstacles(&mut rng);
    for (label, o) in &obs {
        let set = set_of(o);
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..200 {
            let x = {
                let t = rng.random_range(-1.5..1.5) * GH;
                cable_near(o, &mut rng, t)
            };
            let rep = set.report(&x).unwrap();
            let adm = set.admissible(&x);
            assert_eq!(adm, rep.min_gap.unwrap() > 0.0, "{label}");
            assert_eq!(adm, set.energy(&x).is_finite(), "{label}");
            if adm {
                outside += 1;
            } else {
                inside += 1;
                assert!((rep.max_penetration + rep.min_gap.unwrap()).abs() < 1e-15);
            }
        }
        assert!(inside > 10 && outside > 10, "{label}: {inside} / {outside}");
    }
}

#[test]
fn report_forces_are_minus_the_energy_gradient() {
    let mut rng = rng(8);
    let obs = obstacles(&mut rng);
    let all: Vec<Obstacle> = obs.iter().map(|(_, o)| o.clone()).collect();
    let set = ContactSet::new(R, params(), all.clone()).unwrap();
    let mut checked = 0;
    for _ in 0..400 {
        let (_, o) = &obs[rng.random_range(0..obs.len())];
        let x = {
            let t = rng.random_range(0.1..0.9) * GH;
            cable_near(o, &mut rng, t)
        };
        if !set.admissible(&x) {
            continue;
        }
        let rep = set.report(&x).unwrap();
        let (_, g, _) = energy_gradient_hessian(&set, &x);
        for (k, f) in rep.node_forces.iter().enumerate() {
            assert!((f + g[k]).norm() <= 1e-9 * (1.0 + f.norm()));
        }
        for (oi, ob) in all.iter().enumerate() {
            let single = set_of(ob);
            let (e1, g1, _) = energy_gradient_hessian(&single, &x);
            let total: Vector3<f64> = -g1.iter().sum::<Vector3<f64>>();
            assert!((rep.force_per_obstacle[oi] - total).norm() <= 1e-9 * (1.0 + total.norm()));
            assert_eq!(rep.obstacles[oi].force, rep.force_per_obstacle[oi]);
            assert!((set.obstacle_energy(&x, oi) - e1).abs() <= 1e-12 * (1.0 + e1));
        }
        checked += 1;
    }
    assert!(checked > 30);
}

#[test]
fn report_detects_touch_and_forbidden() {
    let params = cable_barrier();
    let set = ContactSet::new(
        2.5,
        params,
        vec![
            Obstacle::table("board", 0.0).unwrap(),
            Obstacle::peg("peg", Point3::new(50.0, 10.0, 0.0), 4.0, 10.0, true).unwrap(),
        ],
    )
    .unwrap();
    let tol = set.touch_tolerance();
    // On the board, far from the peg.
    let x: Vec<_> = (0..20)
        .map(|i| Point3::new(2.0 * i as f64, 0.0, 2.5 + 0.5 * tol))
        .collect();
    let rep = set.report(&x).unwrap();
    assert!(rep.obstacles[0].touching && !rep.obstacles[1].touching && !rep.touches_forbidden);
    assert_eq!(rep.contacts.len(), 20);
    assert!(
        rep.contacts
            .iter()
            .all(|c| c.obstacle == 0 && c.touching && c.force.z > 0.0)
    );
    assert!((rep.min_gap.unwrap() - 0.5 * tol).abs() < 1e-12);
    assert_eq!(rep.max_penetration, 0.0);
    // The peg is far (the broad phase): no contact, and its gap, larger than the
    // board's, is not computed.
    assert_eq!(
        (rep.obstacles[1].min_gap, rep.obstacles[1].closest),
        (None, None)
    );
    // Alone, the far peg's gap is the smallest one: computed exactly.
    let peg = Obstacle::peg("peg", Point3::new(50.0, 10.0, 0.0), 4.0, 10.0, true).unwrap();
    let alone = ContactSet::new(2.5, params, vec![peg.clone()]).unwrap();
    let rep_alone = alone.report(&x).unwrap();
    assert_eq!(
        rep_alone.obstacles[0].closest,
        Some(ContactElement::Segment { index: 18, s: 1.0 })
    );
    let exact = (0..19)
        .map(|k| segment_distance(&peg, &x[k], &x[k + 1], false).at.phi - 2.5)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(rep_alone.min_gap, Some(exact));
    // Lifted above the activation band: nothing touches.
    let lifted: Vec<_> = x
        .iter()
        .map(|p| p + Vector3::new(0.0, 0.0, 2.0 * tol))
        .collect();
    let rep = set.report(&lifted).unwrap();
    assert!(rep.contacts.is_empty() && !rep.obstacles[0].touching);
    assert_eq!(rep.force_per_obstacle, vec![Vector3::zeros(); 2]);
    // Pressed against the forbidden peg's side, at y = 10 - 4 - 2.5 - tol/2.
    let y = 10.0 - 4.0 - 2.5 - 0.5 * tol;
    let x: Vec<_> = (0..20)
        .map(|i| Point3::new(40.0 + i as f64, y, 5.0))
        .collect();
    let rep = set.report(&x).unwrap();
    assert!(rep.obstacles[1].touching && rep.touches_forbidden);
    assert!((rep.obstacles[1].min_gap.unwrap() - 0.5 * tol).abs() < 1e-9);
    let f = rep.force_per_obstacle[1];
    assert!(f.y < 0.0 && f.x.abs() < 1e-9 * f.norm() && f.z.abs() < 1e-9 * f.norm());
    // Penetration is reported, with zero force and an infinite energy.
    let x = vec![Point3::new(0.0, 0.0, 2.0), Point3::new(2.0, 0.0, 3.0)];
    let rep = set.report(&x).unwrap();
    assert!((rep.max_penetration - 0.5).abs() < 1e-12);
    assert!(!set.admissible(&x) && set.energy(&x) == f64::INFINITY);
    assert_eq!(rep.contacts[0].force, Vector3::zeros());
    let mut g = vec![Vector3::zeros(); 2];
    let mut sink = DenseSink::new(2);
    assert_eq!(set.accumulate(&x, &mut g, &mut sink), f64::INFINITY);
    assert!(
        g.iter().all(|v| *v == Vector3::zeros()),
        "failed evaluation wrote a gradient"
    );
    assert!(set.report(&[Point3::new(f64::NAN, 0.0, 0.0)]).is_err());
}

#[test]
fn resting_cable_on_the_board_sits_within_one_percent_of_the_radius() {
    let (r, w, l) = (2.5, 23.36, 2.0);
    let p = cable_barrier();
    // Equilibrium gap of one node carrying w l, found by bisection on the force balance.
    let (mut lo, mut hi) = (1e-12, p.activation_distance);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if -p.derivative(mid) > w * l {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    assert!(lo < 0.01 * r && lo > 0.001 * r, "rest gap {lo}");
    // Ten times the load still leaves a positive gap.
    assert!(-p.derivative(lo / 20.0) > 10.0 * w * l);
}

#[test]
fn gripper_checks_for_every_shape() {
    let mut rng = rng(9);
    let obs = obstacles(&mut rng);
    for (label, o) in &obs {
        let set = ContactSet::new(R, params(), vec![o.clone()]).unwrap();
        for _ in 0..50 {
            let p_far = Point3::from(o.pose().translation.vector + unit(&mut rng) * 3.0);
            let f = o.closest_feature(&p_far).eval(&p_far, false);
            let q = p_far - f.normal * f.phi;
            // Towards an interior point (a convex body contains the segment to it).
            let inside = match o.shape() {
                ObstacleShape::HalfSpace { .. } => q - f.normal * 0.05,
                ObstacleShape::ConvexMesh { points } => {
                    let mean =
                        points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64;
                    q + (o.pose() * Point3::from(mean) - q) * 0.05
                }
                _ => q + (Point3::from(o.pose().translation.vector) - q) * 0.05,
            };
            let clear = q + f.normal * 0.55;
            match set.check_point(&inside, 0.0) {
                Err(ContactError::GripperCollision { obstacle, gap, .. }) => {
                    assert_eq!(obstacle, o.name());
                    assert!(gap < 0.0, "{label}: {gap}");
                }
                other => panic!("{label}: inside point accepted: {other:?}"),
            }
            assert!(set.check_point(&clear, 0.5).is_ok(), "{label}");
            assert!(set.check_point(&clear, 0.6).is_err(), "{label}");
        }
    }
    let set = ContactSet::new(R, params(), vec![Obstacle::table("board", 0.0).unwrap()]).unwrap();
    let err = set
        .check_point(&Point3::new(1.0, 2.0, -0.5), 0.0)
        .unwrap_err();
    assert!(
        err.to_string().contains("board") && err.to_string().contains("-0.5"),
        "{err}"
    );
    assert!(set.check_point(&Point3::new(0.0, 0.0, 1.0), -1.0).is_err());
    assert!(
        set.check_point(&Point3::new(f64::NAN, 0.0, 1.0), 0.0)
            .is_err()
    );
}

#[test]
fn construction_is_validated() {
    let id = Isometry3::identity();
    let bad = |s: ObstacleShape| Obstacle::new("o", id, s, false).unwrap_err();
    assert!(matches!(
        bad(ObstacleShape::Cylinder { radius: -1.0, height: 1.0 }),
        ContactError::InvalidParameter { value, .. } if value == -1.0
    ));
    assert!(
        bad(ObstacleShape::Cylinder {
            radius: 1.0,
            height: 0.0
        })
        .to_string()
        .contains("height")
    );
    assert!(
        bad(ObstacleShape::Ball { radius: f64::NAN })
            .to_string()
            .contains("radius")
    );
    assert!(
        bad(ObstacleShape::Capsule {
            radius: 1.0,
            length: -2.0
        })
        .to_string()
        .contains("length")
    );
    assert!(
        bad(ObstacleShape::Cuboid {
            half_extents: Vector3::new(1.0, 0.0, 1.0)
        })
        .to_string()
        .contains("half_extents.y")
    );
    assert!(
        bad(ObstacleShape::HalfSpace {
            normal: Vector3::zeros(),
            offset: 0.0
        })
        .to_string()
        .contains("normal")
    );
    let flat: Vec<_> = (0..6)
        .map(|i| Point3::new(i as f64, (i * i) as f64, 0.0))
        .collect();
    assert!(matches!(
        bad(ObstacleShape::ConvexMesh { points: flat }),
        ContactError::DegenerateMesh { .. }
    ));
    let few = vec![Point3::origin(); 3];
    assert!(matches!(
        bad(ObstacleShape::ConvexMesh { points: few }),
        ContactError::DegenerateMesh { .. }
    ));
    let mut pose = id;
    pose.translation.vector.x = f64::INFINITY;
    assert!(matches!(
        Obstacle::new("p", pose, ObstacleShape::Ball { radius: 1.0 }, false),
        Err(ContactError::NonFinitePose { .. })
    ));
    assert!(BarrierParams::new(0.0, 1.0).is_err());
    assert!(BarrierParams::new(1.0, -1.0).is_err());
    assert!(BarrierParams::stiffness_for_load(0.1, 1.0, 0.2).is_err());
    let table = Obstacle::table("t", 0.0).unwrap();
    assert!(ContactSet::new(0.0, params(), vec![]).is_err());
    assert!(matches!(
        ContactSet::new(1.0, params(), vec![table.clone(), table.clone()]),
        Err(ContactError::DuplicateName { .. })
    ));
    let p = BarrierParams {
        activation_distance: -1.0,
        ..params()
    };
    assert!(ContactSet::new(1.0, p, vec![table.clone()]).is_err());
    assert!(
        ContactSet::new(1.0, params(), vec![table])
            .unwrap()
            .with_touch_tolerance(0.0)
            .is_err()
    );
}

#[test]
fn peg_is_vertical_and_stands_on_its_base() {
    let peg = Obstacle::peg("peg", Point3::new(90.0, 50.0, 0.0), 5.0, 10.0, false).unwrap();
    let (lo, hi) = peg.aabb().unwrap();
    assert!((lo - Point3::new(85.0, 45.0, 0.0)).norm() < 1e-9, "{lo}");
    assert!((hi - Point3::new(95.0, 55.0, 10.0)).norm() < 1e-9, "{hi}");
    assert!((peg.signed_distance(&Point3::new(90.0, 50.0, 12.0)) - 2.0).abs() < 1e-12);
    assert!((peg.signed_distance(&Point3::new(98.0, 50.0, 5.0)) - 3.0).abs() < 1e-12);
}

#[test]
fn one_node_cable_and_empty_cable() {
    let mut rng = rng(10);
    let obs = obstacles(&mut rng);
    let set = ContactSet::new(R, params(), obs.iter().map(|(_, o)| o.clone()).collect()).unwrap();
    let empty: Vec<Point3<f64>> = Vec::new();
    assert_eq!(set.energy(&empty), 0.0);
    assert!(set.admissible(&empty));
    assert_eq!(set.report(&empty).unwrap().min_gap, None);
    let x = vec![Point3::new(0.3, -0.2, 9.0)];
    let rep = set.report(&x).unwrap();
    assert_eq!(rep.obstacles.len(), 6);
    assert_eq!(set.admissible(&x), rep.min_gap.unwrap() > 0.0);
}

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
fn specs_round_trip_and_types_are_serde() {
    fn serde_types<T: serde::Serialize + serde::de::DeserializeOwned>() {}
    serde_types::<ContactReport>();
    serde_types::<ObstacleSpec>();
    serde_types::<BarrierParams>();
    let mut rng = rng(11);
    for (_, o) in obstacles(&mut rng) {
        let back = Obstacle::try_from(o.spec()).unwrap();
        assert_eq!(back.spec(), o.spec());
        let p = Point3::new(0.3, 1.7, -0.4);
        assert_eq!(back.signed_distance(&p), o.signed_distance(&p));
    }
    let mut spec = Obstacle::table("t", 0.0).unwrap().spec();
    spec.shape = ObstacleShape::Ball { radius: 0.0 };
    assert!(Obstacle::from_spec(spec).is_err());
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

#[test]
fn min_width_of_each_obstacle_shape() {
    let at = Isometry3::identity();
    let mk = |shape| Obstacle::new("o", at, shape, false).unwrap();
    assert_eq!(
        Obstacle::table("t", 0.0).unwrap().min_width(),
        f64::INFINITY
    );
    assert_eq!(
        mk(ObstacleShape::Cylinder {
            radius: 5.0,
            height: 40.0
        })
        .min_width(),
        10.0
    );
    assert_eq!(
        mk(ObstacleShape::Cylinder {
            radius: 5.0,
            height: 3.0
        })
        .min_width(),
        3.0
    );
    assert_eq!(
        mk(ObstacleShape::Cuboid {
            half_extents: Vector3::new(1.0, 0.5, 2.0)
        })
        .min_width(),
        1.0
    );
    assert_eq!(mk(ObstacleShape::Ball { radius: 2.0 }).min_width(), 4.0);
    assert_eq!(
        mk(ObstacleShape::Capsule {
            radius: 1.5,
            length: 9.0
        })
        .min_width(),
        3.0
    );
    // A unit cube as a mesh: twice the centroid's distance to a face.
    let cube: Vec<_> = (0..8)
        .map(|i| Point3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
        .collect();
    let w = mk(ObstacleShape::ConvexMesh { points: cube }).min_width();
    assert!((w - 1.0).abs() < 1e-12, "{w}");
}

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
