//! The scene as figures and recordings see it: each obstacle with its real shape and
//! pose, its outline seen from above (the top views) and its convex hull as triangles
//! (the 3D recording), and the table.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::sim::{isometry, pose_rad};
use crate::spec::{Scenario, ShapeSpec};

/// Points on a full circle in the outlines of round shapes.
const CIRCLE_POINTS: usize = 48;

/// One obstacle: its name, shape (in its local frame, axes of cylinders and capsules
/// along local z as in scenario files) and pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleView {
    /// The scenario's name of it.
    pub name: String,
    /// Its shape, as in the scenario file.
    pub shape: ShapeSpec,
    /// Its pose `[x, y, z, roll, pitch, yaw]`, angles in radians
    /// (R = Rz(yaw) Ry(pitch) Rx(roll)).
    pub pose: [f64; 6],
}

/// The still part of a scene: the obstacles, the table and the cable's radius.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SceneView {
    /// Every obstacle of the scenario, in file order.
    pub obstacles: Vec<ObstacleView>,
    /// The table's top surface height, if the scene has a table.
    pub table_height: Option<f64>,
    /// The cable's radius.
    pub cable_radius: f64,
    /// The grippers' names, in the scenario's order.
    pub grippers: Vec<String>,
}

impl SceneView {
    /// The view of a scenario's scene.
    pub fn of(s: &Scenario) -> Self {
        Self {
            obstacles: s
                .obstacles
                .iter()
                .map(|o| ObstacleView {
                    name: o.name.clone(),
                    shape: o.shape.clone(),
                    pose: pose_rad(&o.pose),
                })
                .collect(),
            table_height: s.table.map(|t| t.height),
            cable_radius: s.cable.radius,
            grippers: s.grippers.iter().map(|g| g.name.clone()).collect(),
        }
    }
}

impl ObstacleView {
    /// Points of the shape's surface in its local frame whose convex hull is the
    /// shape (exactly for cuboids and meshes, to `CIRCLE_POINTS` per circle for
    /// round shapes).
    pub fn local_points(&self) -> Vec<[f64; 3]> {
        match &self.shape {
            ShapeSpec::Cylinder { radius, height } => [-0.5, 0.5]
                .iter()
                .flat_map(|s| circle(*radius, s * height))
                .collect(),
            ShapeSpec::Capsule { radius, height } => [-0.5, 0.5]
                .iter()
                .flat_map(|s| sphere(*radius, s * height))
                .collect(),
            ShapeSpec::Ball { radius } => sphere(*radius, 0.0),
            ShapeSpec::Cuboid { half_extents: h } => (0..8)
                .map(|k| {
                    let sign = |bit: usize| if k >> bit & 1 == 1 { 1.0 } else { -1.0 };
                    [sign(0) * h[0], sign(1) * h[1], sign(2) * h[2]]
                })
                .collect(),
            ShapeSpec::ConvexMesh { points } => points.clone(),
        }
    }

    /// [`ObstacleView::local_points`] in world coordinates.
    pub fn world_points(&self) -> Vec<[f64; 3]> {
        let iso = isometry(&self.pose);
        self.local_points()
            .into_iter()
            .map(|p| {
                let w = iso * Point3::from(p);
                [w.x, w.y, w.z]
            })
            .collect()
    }

    /// The outline seen from above: the convex polygon `(x, y)`, counter-clockwise,
    /// that the shape covers in a top view.
    pub fn outline(&self) -> Vec<(f64, f64)> {
        let pts: Vec<(f64, f64)> = self.world_points().iter().map(|p| (p[0], p[1])).collect();
        convex_hull_2d(pts)
    }

    /// The convex hull of [`ObstacleView::world_points`] as triangles (indices into
    /// those points, counter-clockwise seen from outside). Empty if the points are
    /// flat.
    pub fn hull_triangles(&self) -> Vec<[u32; 3]> {
        hull_triangles(&self.world_points())
    }
}

fn circle(r: f64, z: f64) -> Vec<[f64; 3]> {
    (0..CIRCLE_POINTS)
        .map(|k| {
            let a = k as f64 / CIRCLE_POINTS as f64 * std::f64::consts::TAU;
            [r * a.cos(), r * a.sin(), z]
        })
        .collect()
}

/// Rings of a sphere of radius `r` centred at `(0, 0, z)`, poles included.
fn sphere(r: f64, z: f64) -> Vec<[f64; 3]> {
    let rings = 8;
    let mut out = vec![[0.0, 0.0, z - r], [0.0, 0.0, z + r]];
    for i in 1..rings {
        let polar = i as f64 / rings as f64 * std::f64::consts::PI;
        let (s, c) = polar.sin_cos();
        out.extend(
            circle(r * s, 0.0)
                .into_iter()
                .step_by(2)
                .map(|p| [p[0], p[1], z - r * c]),
        );
    }
    out
}

/// Andrew's monotone chain: the convex hull of `pts`, counter-clockwise, without
/// repeated or collinear points.
pub fn convex_hull_2d(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.retain(|p| p.0.is_finite() && p.1.is_finite());
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The faces of the 3D convex hull of `pts` by brute force (every triple whose plane
/// has all points on one side; fine for the few points of an obstacle), as
/// outward-facing triangles. Coplanar faces come out as several triangles.
fn hull_triangles(pts: &[[f64; 3]]) -> Vec<[u32; 3]> {
    let v: Vec<Vector3<f64>> = pts.iter().map(|p| Vector3::from(*p)).collect();
    let n = v.len();
    let centroid = v.iter().sum::<Vector3<f64>>() / n.max(1) as f64;
    let scale = v
        .iter()
        .map(|p| (p - centroid).norm())
        .fold(0.0, f64::max)
        .max(1e-300);
    let tol = 1e-9 * scale;
    let mut planes: Vec<(Vector3<f64>, f64)> = Vec::new();
    let mut out: Vec<[u32; 3]> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let normal = (v[j] - v[i]).cross(&(v[k] - v[i]));
                if normal.norm() <= 1e-12 * scale * scale {
                    continue;
                }
                let unit = normal.normalize();
                let outward = if unit.dot(&(centroid - v[i])) > 0.0 {
                    -unit
                } else {
                    unit
                };
                let offset = outward.dot(&v[i]);
                if v.iter().any(|p| outward.dot(p) - offset > tol)
                    || planes
                        .iter()
                        .any(|(u, o)| u.dot(&outward) > 1.0 - 1e-9 && (o - offset).abs() <= tol)
                {
                    continue;
                }
                planes.push((outward, offset));
                let face: Vec<usize> = (0..n)
                    .filter(|&q| (outward.dot(&v[q]) - offset).abs() <= tol)
                    .collect();
                out.extend(fan(&v, &face, &outward));
            }
        }
    }
    out
}

/// A coplanar face's points in order around their centre, as a triangle fan facing
/// `outward`.
fn fan(v: &[Vector3<f64>], face: &[usize], outward: &Vector3<f64>) -> Vec<[u32; 3]> {
    let centre = face.iter().map(|&q| v[q]).sum::<Vector3<f64>>() / face.len() as f64;
    let u = (v[face[0]] - centre).normalize();
    let w = outward.cross(&u);
    let mut ring: Vec<(f64, usize)> = face
        .iter()
        .map(|&q| {
            let d = v[q] - centre;
            (d.dot(&w).atan2(d.dot(&u)), q)
        })
        .collect();
    ring.sort_by(|a, b| a.0.total_cmp(&b.0));
    ring.dedup_by(|a, b| a.0 == b.0);
    (1..ring.len().saturating_sub(1))
        .map(|t| [ring[0].1 as u32, ring[t].1 as u32, ring[t + 1].1 as u32])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(shape: ShapeSpec, pose: [f64; 6]) -> ObstacleView {
        ObstacleView {
            name: "o".into(),
            shape,
            pose,
        }
    }

    fn area(poly: &[(f64, f64)]) -> f64 {
        let n = poly.len();
        (0..n)
            .map(|i| {
                let (a, b) = (poly[i], poly[(i + 1) % n]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum::<f64>()
            / 2.0
    }

    #[test]
    fn a_cuboid_turned_45_degrees_is_a_diamond_from_above() {
        let yaw = std::f64::consts::FRAC_PI_4;
        let cube = view(
            ShapeSpec::Cuboid {
                half_extents: [1.0, 1.0, 3.0],
            },
            [10.0, 0.0, 0.0, 0.0, 0.0, yaw],
        );
        let outline = cube.outline();
        assert_eq!(outline.len(), 4);
        assert!((area(&outline) - 4.0).abs() < 1e-9, "ccw with area 4");
        let max_x = outline.iter().map(|p| p.0).fold(f64::MIN, f64::max);
        assert!((max_x - (10.0 + 2f64.sqrt())).abs() < 1e-9, "{max_x}");
    }

    #[test]
    fn a_lying_cylinder_is_a_rectangle_from_above() {
        // Pitch 90 degrees lays the axis along x: 2r wide (y), h long (x).
        let cyl = view(
            ShapeSpec::Cylinder {
                radius: 1.0,
                height: 6.0,
            },
            [0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0],
        );
        let outline = cyl.outline();
        let xs = outline.iter().map(|p| p.0);
        let span = xs.clone().fold(f64::MIN, f64::max) - xs.fold(f64::MAX, f64::min);
        assert!((span - 6.0).abs() < 1e-9, "{span}");
        assert!((area(&outline) - 12.0).abs() < 1e-6);
        // Standing up, it is a disc.
        let standing = view(
            ShapeSpec::Cylinder {
                radius: 1.0,
                height: 6.0,
            },
            [0.0; 6],
        );
        assert!((area(&standing.outline()) - std::f64::consts::PI).abs() < 0.01);
    }

    #[test]
    fn hull_of_a_cube_has_twelve_outward_triangles() {
        let cube = view(
            ShapeSpec::Cuboid {
                half_extents: [1.0, 2.0, 3.0],
            },
            [0.0; 6],
        );
        let pts = cube.world_points();
        let tris = cube.hull_triangles();
        assert_eq!(tris.len(), 12);
        for t in &tris {
            let [a, b, c] = t.map(|i| Vector3::from(pts[i as usize]));
            let normal = (b - a).cross(&(c - a));
            assert!(normal.dot(&a) > 0.0, "outward");
        }
        let tetra = view(
            ShapeSpec::ConvexMesh {
                points: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            },
            [0.0; 6],
        );
        assert_eq!(tetra.hull_triangles().len(), 4);
    }
}
