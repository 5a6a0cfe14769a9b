//! The obstacles' shapes and construction: segment distances against parry's queries,
//! validation, the peg's pose, one-node and empty cables, the specs' serde round trip, each
//! shape's width.

use super::*;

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
