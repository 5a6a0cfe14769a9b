//! The camera against geometry worked out by hand: a straight cable seen from above.

use super::*;
use rand::SeedableRng;

/// A straight cable along x from 0 to 100 at height 10 (radius 2.5), over a table at
/// z = 0, 101 nodes.
fn straight() -> Vec<[f64; 3]> {
    (0..=100).map(|k| [k as f64, 0.0, 10.0]).collect()
}

fn top_camera() -> CameraSpec {
    let mut spec = CameraSpec::looking([50.0, 0.0, 300.0], [50.0, 0.0, 0.0]);
    spec.depth_noise = [0.0, 0.0];
    spec
}

fn capture(spec: &CameraSpec, obstacles: &[Obstacle], seed: u64) -> Cloud {
    let nodes = straight();
    let scene = CameraScene {
        nodes: &nodes,
        radius: 2.5,
        obstacles,
        grippers: &[],
        gripper_radius: 5.0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    DepthCamera::new(spec).capture(&scene, &mut rng)
}

/// Distance of `p` from the cable's axis (x from 0 to 100 at y = 0, z = 10).
fn from_axis(p: &[f64; 3]) -> f64 {
    let dx = p[0] - p[0].clamp(0.0, 100.0);
    (dx.powi(2) + p[1].powi(2) + (p[2] - 10.0).powi(2)).sqrt()
}

#[test]
fn a_cable_seen_from_above_gives_its_upper_surface_and_its_area_in_pixels() {
    let table = Obstacle::table("table", 0.0).unwrap();
    let cloud = capture(&top_camera(), &[table], 1);
    assert!(
        cloud
            .points
            .iter()
            .all(|p| (from_axis(p) - 2.5).abs() < 1e-6)
    );
    assert!(
        cloud.points.iter().all(|p| p[2] > 10.0 - 1e-9),
        "upper half only"
    );
    // The tube's silhouette, 100 long and 5 wide (a little more for the caps), in
    // pixels of 290 / fx scene units at the cable's top.
    let pixel = 287.5 / top_camera().fx;
    let expected = (100.0 + 2.5) * 5.0 / (pixel * pixel);
    let n = cloud.points.len() as f64;
    assert!(
        (n / expected - 1.0).abs() < 0.05,
        "{n} points, {expected} expected"
    );
    assert_eq!(cloud.occluded_pixels, 0);
    assert_eq!(cloud.cable_pixels, cloud.points.len());
}

#[test]
fn a_peg_above_the_cable_hides_what_is_under_it() {
    let table = Obstacle::table("table", 0.0).unwrap();
    let peg = Obstacle::peg("peg", Point3::new(50.0, 0.0, 0.0), 5.0, 40.0, false).unwrap();
    let cloud = capture(&top_camera(), &[table, peg], 1);
    assert!(cloud.occluded_pixels > 100, "{}", cloud.occluded_pixels);
    // Nothing within the peg's shadow: the camera is at x = 50, so straight below.
    assert!(cloud.points.iter().all(|p| (p[0] - 50.0).hypot(p[1]) > 4.9));
    assert_eq!(
        cloud.points.len() + cloud.occluded_pixels,
        cloud.cable_pixels
    );
}

#[test]
fn depth_noise_moves_points_along_their_rays_by_its_sigma() {
    let mut spec = top_camera();
    spec.depth_noise = [0.2, 0.0];
    let cloud = capture(&spec, &[], 7);
    // The rays are near vertical and the tube's top near flat: the error off the
    // surface is about the depth error.
    let errors: Vec<f64> = cloud
        .points
        .iter()
        .filter(|p| p[1].abs() < 1.0)
        .map(|p| from_axis(p) - 2.5)
        .collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    assert!((rms / 0.2 - 1.0).abs() < 0.1, "rms {rms}");
}

#[test]
fn stray_points_lie_on_the_table_and_dropout_thins_the_cable() {
    let table = Obstacle::table("table", 0.0).unwrap();
    let clean = capture(&top_camera(), std::slice::from_ref(&table), 3);
    let mut spec = top_camera();
    spec.stray_fraction = 0.1;
    spec.dropout = 0.5;
    let cloud = capture(&spec, &[table], 3);
    let cable = cloud.points.len() - cloud.stray;
    let kept = cable as f64 / clean.points.len() as f64;
    assert!((kept - 0.5).abs() < 0.05, "{kept}");
    assert_eq!(cloud.stray, (0.1 * cable as f64).round() as usize);
    let on_table = cloud.points.iter().filter(|p| p[2].abs() < 1e-6).count();
    assert_eq!(on_table, cloud.stray);
}

#[test]
fn the_same_seed_gives_the_same_cloud() {
    let mut spec = top_camera();
    spec.depth_noise = [0.1, 1e-6];
    spec.dropout = 0.2;
    spec.stray_fraction = 0.05;
    let table = [Obstacle::table("table", 0.0).unwrap()];
    assert_eq!(capture(&spec, &table, 9), capture(&spec, &table, 9));
    assert_ne!(capture(&spec, &table, 9), capture(&spec, &table, 10));
}

#[test]
fn a_ray_meets_a_capsule_at_its_side_and_at_its_caps() {
    let eye = Point3::new(0.0, 0.0, 10.0);
    let down = -Vector3::z();
    let (a, b) = (Point3::new(-1.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0));
    assert!((ray_capsule(&eye, &down, &a, &b, 0.5).unwrap() - 9.5).abs() < 1e-12);
    let over_cap = Point3::new(1.3, 0.0, 10.0);
    let t = ray_capsule(&over_cap, &down, &a, &b, 0.5).unwrap();
    assert!((t - (10.0 - (0.25f64 - 0.09).sqrt())).abs() < 1e-12, "{t}");
    assert!(ray_capsule(&Point3::new(2.0, 0.0, 10.0), &down, &a, &b, 0.5).is_none());
    // Along the axis: the near cap.
    let along = Point3::new(-10.0, 0.0, 0.0);
    let t = ray_capsule(&along, &Vector3::x(), &a, &b, 0.5).unwrap();
    assert!((t - 8.5).abs() < 1e-12, "{t}");
}
