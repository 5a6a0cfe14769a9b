//! Obstacles: shape parameters, validation, parry shapes and exact closest features.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::{Ball, Capsule, ConvexPolyhedron, Cuboid, Cylinder, HalfSpace, Shape};
use serde::{Deserialize, Serialize};

use super::convert::{
    point_from_parry, point_to_parry, pose_to_parry, vec_from_parry, vec_to_parry,
};
use super::error::{ContactError, finite, positive};
use super::feature::Feature;

/// Largest friction coefficient [`Obstacle::with_friction`] accepts.
pub const MAX_FRICTION: f64 = 10.0;

/// Shape of an obstacle in its local frame (the pose places it in the world).
///
/// Cylinders and capsules follow parry's convention: **their axis is the local y axis**
/// and they are centred at the local origin. [`Obstacle::peg`] builds a vertical
/// (world z) cylinder standing on a base point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ObstacleShape {
    /// The solid half-space `{p : n̂·p <= offset}` (local frame), `n̂ = normal / |normal|`
    /// pointing out of the solid (e.g. up for a table).
    HalfSpace {
        /// Outward normal (any non-zero length; normalised on construction).
        normal: Vector3<f64>,
        /// Offset of the boundary plane along the unit normal.
        offset: f64,
    },
    /// A solid cylinder with axis local y, centred at the origin.
    Cylinder {
        /// Radius (> 0).
        radius: f64,
        /// Full height along local y (> 0).
        height: f64,
    },
    /// A solid box centred at the origin.
    Cuboid {
        /// Half extents along local x, y, z (each > 0).
        half_extents: Vector3<f64>,
    },
    /// A capsule: the points within `radius` of the segment from `(0, -length/2, 0)` to
    /// `(0, length/2, 0)`.
    Capsule {
        /// Radius (> 0).
        radius: f64,
        /// Length of the core segment (> 0).
        length: f64,
    },
    /// A solid ball centred at the origin.
    Ball {
        /// Radius (> 0).
        radius: f64,
    },
    /// The convex hull of the given local points (at least 4, not coplanar).
    ConvexMesh {
        /// Points whose convex hull is the obstacle.
        points: Vec<Point3<f64>>,
    },
}

/// A serialisable description of an obstacle (for scene files); build the obstacle with
/// [`Obstacle::from_spec`] (or `Obstacle::try_from`), get it back with [`Obstacle::spec`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleSpec {
    /// Unique name.
    pub name: String,
    /// Pose of the local frame in the world.
    pub pose: Isometry3<f64>,
    /// Shape in the local frame.
    pub shape: ObstacleShape,
    /// Whether touching it is a task failure.
    #[serde(default)]
    pub forbidden: bool,
}

impl TryFrom<ObstacleSpec> for Obstacle {
    type Error = ContactError;

    fn try_from(spec: ObstacleSpec) -> Result<Self, ContactError> {
        Obstacle::from_spec(spec)
    }
}

/// One planar face of a convex mesh with its in-plane edge half-planes.
#[derive(Debug, Clone)]
struct MeshFace {
    normal: Vector3<f64>,
    offset: f64,
    /// Inward edge normals `m` and offsets `c`: the face is `{q : m·q >= c}` on its plane.
    edge_planes: Vec<(Vector3<f64>, f64)>,
}

/// An edge of a convex mesh: start point, unit direction, length.
#[derive(Debug, Clone)]
struct MeshEdge {
    start: Point3<f64>,
    dir: Vector3<f64>,
    length: f64,
}

/// Exact-projection data of a convex mesh (local frame).
#[derive(Debug, Clone)]
struct MeshData {
    faces: Vec<MeshFace>,
    edges: Vec<MeshEdge>,
    vertices: Vec<Point3<f64>>,
}

/// The parry shape of an obstacle plus the data for exact projections.
#[derive(Debug, Clone)]
enum Geometry {
    HalfSpace {
        shape: HalfSpace,
        normal: Vector3<f64>,
        offset: f64,
    },
    Cylinder(Cylinder),
    Cuboid(Cuboid),
    Capsule(Capsule),
    Ball(Ball),
    ConvexMesh {
        shape: Box<ConvexPolyhedron>,
        data: MeshData,
    },
}

/// A rigid obstacle: a named convex shape at a pose.
#[derive(Debug, Clone)]
pub struct Obstacle {
    name: String,
    forbidden: bool,
    /// Coulomb friction coefficient μ against the cable (`0`: frictionless).
    friction: f64,
    pose: Isometry3<f64>,
    shape: ObstacleShape,
    geometry: Geometry,
    /// World AABB (`None` for the unbounded half-space).
    aabb: Option<(Point3<f64>, Point3<f64>)>,
    /// World boundary plane of a half-space (its only feature), cached.
    world_plane: Option<Feature>,
}

impl Obstacle {
    /// Validates the parameters and builds the parry shape.
    ///
    /// `forbidden` marks obstacles that the cable must not touch (touching one is a task
    /// failure for the planner).
    ///
    /// # Errors
    /// - [`ContactError::NonFinitePose`] if the pose is not finite;
    /// - [`ContactError::InvalidParameter`] for a non-positive or non-finite radius, height,
    ///   length or half extent, a zero or non-finite half-space normal or a non-finite offset;
    /// - [`ContactError::DegenerateMesh`] for a convex mesh with fewer than 4 points,
    ///   non-finite points, or a flat hull.
    pub fn new(
        name: impl Into<String>,
        pose: Isometry3<f64>,
        shape: ObstacleShape,
        forbidden: bool,
    ) -> Result<Self, ContactError> {
        let name = name.into();
        let t = pose.translation.vector;
        let q = pose.rotation.quaternion();
        if !(t.iter().all(|v| v.is_finite()) && q.coords.iter().all(|v| v.is_finite())) {
            return Err(ContactError::NonFinitePose {
                obstacle: name,
                translation: [t.x, t.y, t.z],
                rotation: [q.i, q.j, q.k, q.w],
            });
        }
        let field = |what: &str| format!("obstacle `{name}` {what}");
        let geometry = match &shape {
            ObstacleShape::HalfSpace { normal, offset } => {
                let len = normal.norm();
                if !(len.is_finite() && len > 0.0) {
                    return Err(ContactError::InvalidParameter {
                        field: field("half-space normal length"),
                        value: len,
                        rule: "finite and > 0",
                    });
                }
                let offset = finite(field("half-space offset"), *offset)?;
                let normal = normal / len;
                Geometry::HalfSpace {
                    shape: HalfSpace::new(vec_to_parry(&normal)),
                    normal,
                    offset,
                }
            }
            ObstacleShape::Cylinder { radius, height } => Geometry::Cylinder(Cylinder::new(
                0.5 * positive(field("cylinder height"), *height)?,
                positive(field("cylinder radius"), *radius)?,
            )),
            ObstacleShape::Cuboid { half_extents } => {
                for (i, axis) in ["x", "y", "z"].iter().enumerate() {
                    positive(
                        field(&format!("cuboid half_extents.{axis}")),
                        half_extents[i],
                    )?;
                }
                Geometry::Cuboid(Cuboid::new(vec_to_parry(half_extents)))
            }
            ObstacleShape::Capsule { radius, length } => Geometry::Capsule(Capsule::new_y(
                0.5 * positive(field("capsule length"), *length)?,
                positive(field("capsule radius"), *radius)?,
            )),
            ObstacleShape::Ball { radius } => {
                Geometry::Ball(Ball::new(positive(field("ball radius"), *radius)?))
            }
            ObstacleShape::ConvexMesh { points } => build_mesh(&name, points)?,
        };
        let aabb = match &geometry {
            Geometry::HalfSpace { .. } => None,
            g => {
                let bb = shape_ref(g).compute_aabb(&pose_to_parry(&pose));
                Some((point_from_parry(bb.mins), point_from_parry(bb.maxs)))
            }
        };
        let mut obstacle = Self {
            name,
            forbidden,
            friction: 0.0,
            pose,
            shape,
            geometry,
            aabb,
            world_plane: None,
        };
        if let Geometry::HalfSpace { normal, offset, .. } = &obstacle.geometry {
            obstacle.world_plane = Some(obstacle.to_world(Feature::Plane {
                normal: *normal,
                offset: *offset,
            }));
        }
        Ok(obstacle)
    }

    /// Builds an obstacle from its description, with the validation of [`Obstacle::new`].
    ///
    /// # Errors
    /// As [`Obstacle::new`].
    pub fn from_spec(spec: ObstacleSpec) -> Result<Self, ContactError> {
        Self::new(spec.name, spec.pose, spec.shape, spec.forbidden)
    }

    /// The description this obstacle was built from.
    pub fn spec(&self) -> ObstacleSpec {
        ObstacleSpec {
            name: self.name.clone(),
            pose: self.pose,
            shape: self.shape.clone(),
            forbidden: self.forbidden,
        }
    }

    /// The table (board): the solid half-space below the horizontal plane `z = z_top`
    /// (world z up). Not forbidden: the cable is meant to lie on it.
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] if `z_top` is not finite.
    pub fn table(name: impl Into<String>, z_top: f64) -> Result<Self, ContactError> {
        Self::new(
            name,
            Isometry3::identity(),
            ObstacleShape::HalfSpace {
                normal: Vector3::z(),
                offset: z_top,
            },
            false,
        )
    }

    /// A vertical (world z) cylindrical peg of the given radius and height whose bottom
    /// face is centred at `base` (e.g. `(x, y, 0)` on the board).
    ///
    /// # Errors
    /// As [`Obstacle::new`].
    pub fn peg(
        name: impl Into<String>,
        base: Point3<f64>,
        radius: f64,
        height: f64,
        forbidden: bool,
    ) -> Result<Self, ContactError> {
        // parry's cylinder axis is local y; rotating by +90° about x maps y to world z.
        let rotation =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let pose = Isometry3::from_parts(
            Translation3::new(base.x, base.y, base.z + 0.5 * height),
            rotation,
        );
        Self::new(
            name,
            pose,
            ObstacleShape::Cylinder { radius, height },
            forbidden,
        )
    }

    /// Sets the Coulomb friction coefficient `mu` between the cable and this obstacle
    /// (default `0`, frictionless; see the [module documentation](super) for the model).
    /// The [`ObstacleSpec`] does not carry it: set it again after [`Obstacle::from_spec`].
    ///
    /// # Errors
    /// [`ContactError::InvalidParameter`] naming `obstacle `name` friction` if `mu` is
    /// negative, NaN or above [`MAX_FRICTION`].
    ///
    /// ```
    /// # use dlo_rod::contact::Obstacle;
    /// let board = Obstacle::table("board", 0.0).unwrap().with_friction(0.3).unwrap();
    /// assert_eq!(board.friction(), 0.3);
    /// assert!(Obstacle::table("board", 0.0).unwrap().with_friction(-0.1).is_err());
    /// ```
    pub fn with_friction(mut self, mu: f64) -> Result<Self, ContactError> {
        if !(0.0..=MAX_FRICTION).contains(&mu) {
            return Err(ContactError::InvalidParameter {
                field: format!("obstacle `{}` friction", self.name),
                value: mu,
                rule: "finite, >= 0 and <= 10",
            });
        }
        self.friction = mu;
        Ok(self)
    }

    /// The Coulomb friction coefficient against the cable (`0`: frictionless).
    pub fn friction(&self) -> f64 {
        self.friction
    }

    /// Name of the obstacle.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether touching this obstacle counts as a task failure.
    pub fn forbidden(&self) -> bool {
        self.forbidden
    }

    /// Pose of the obstacle's local frame in the world.
    pub fn pose(&self) -> &Isometry3<f64> {
        &self.pose
    }

    /// Shape parameters as given.
    pub fn shape(&self) -> &ObstacleShape {
        &self.shape
    }

    /// The underlying parry shape (in the local frame; place it with
    /// [`Obstacle::parry_pose`]), for the tests that check our distances against parry's.
    #[cfg(test)]
    pub(crate) fn parry_shape(&self) -> &dyn Shape {
        shape_ref(&self.geometry)
    }

    /// The pose as a parry pose (for the tests, as [`Obstacle::parry_shape`]).
    #[cfg(test)]
    pub(crate) fn parry_pose(&self) -> parry3d_f64::math::Pose {
        pose_to_parry(&self.pose)
    }

    /// World axis-aligned bounding box `(mins, maxs)`; `None` for a half-space.
    pub fn aabb(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        self.aabb
    }

    /// Whether the obstacle is a half-space (handled node by node, which is exact for a
    /// chain of capsules).
    pub fn is_half_space(&self) -> bool {
        matches!(self.geometry, Geometry::HalfSpace { .. })
    }

    /// A lower bound on the obstacle's width (the smallest distance between two parallel
    /// planes that enclose it): exact for a cylinder (`min(2 radius, height)`), cuboid, capsule
    /// and ball; twice the smallest distance from the vertex centroid to a face plane for a
    /// convex mesh; infinite for a half-space.
    pub fn min_width(&self) -> f64 {
        match &self.shape {
            ObstacleShape::HalfSpace { .. } => f64::INFINITY,
            ObstacleShape::Cylinder { radius, height } => (2.0 * radius).min(*height),
            ObstacleShape::Cuboid { half_extents } => 2.0 * half_extents.min(),
            ObstacleShape::Capsule { radius, .. } | ObstacleShape::Ball { radius } => 2.0 * radius,
            ObstacleShape::ConvexMesh { .. } => match &self.geometry {
                Geometry::ConvexMesh { data, .. } => {
                    let n = data.vertices.len().max(1) as f64;
                    let c = data
                        .vertices
                        .iter()
                        .fold(Vector3::zeros(), |a, v| a + v.coords)
                        / n;
                    2.0 * data
                        .faces
                        .iter()
                        .map(|f| (f.offset - f.normal.dot(&c)).abs())
                        .fold(f64::INFINITY, f64::min)
                }
                _ => 0.0,
            },
        }
    }

    /// Signed distance from a world point to the obstacle (negative inside).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.closest_feature(p).eval(p, false).phi
    }

    /// Signed distance from a world point to the obstacle and its gradient there,
    /// the outward unit normal of the nearest surface point (for a point inside, of
    /// the surface feature that realises the distance).
    ///
    /// ```
    /// # use dlo_rod::contact::Obstacle;
    /// # use nalgebra::{Point3, Vector3};
    /// let table = Obstacle::table("board", 0.0).unwrap();
    /// let (d, n) = table.distance_and_normal(&Point3::new(1.0, 2.0, 3.0));
    /// assert_eq!((d, n), (3.0, Vector3::z()));
    /// ```
    pub fn distance_and_normal(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        let d = self.closest_feature(p).eval(p, false);
        (d.phi, d.normal)
    }

    /// The world boundary plane `(n, d)` of a half-space (signed distance `n·p - d`).
    pub(crate) fn plane(&self) -> Option<(Vector3<f64>, f64)> {
        match self.world_plane {
            Some(Feature::Plane { normal, offset }) => Some((normal, offset)),
            _ => None,
        }
    }

    /// Distance between the box `[lo, hi]` and the obstacle's bounding box: a lower
    /// bound of the distance from any point of the box to the obstacle (`0` if the
    /// boxes overlap, and always for a half-space, which has no bounding box). The
    /// broad phase of the contact checks.
    pub fn box_distance(&self, lo: &Point3<f64>, hi: &Point3<f64>) -> f64 {
        let Some((a, b)) = &self.aabb else {
            return 0.0;
        };
        let mut sq = 0.0;
        for i in 0..3 {
            let gap = (a[i] - hi[i]).max(lo[i] - b[i]).max(0.0);
            sq += gap * gap;
        }
        sq.sqrt()
    }

    /// [`far_from`](Self::far_from) for the points of the box `[lo, hi]` (the box of
    /// a whole cable): if it holds, it holds for every subset of those points, with
    /// the same `margin`.
    pub(crate) fn far_from_box(&self, lo: &Point3<f64>, hi: &Point3<f64>, margin: f64) -> bool {
        let Some((a, b)) = &self.aabb else {
            return false;
        };
        (0..3).any(|i| lo[i] - margin > b[i] || hi[i] + margin < a[i])
    }

    /// Whether the AABB of the points, inflated by `margin`, misses the obstacle's AABB.
    /// Always `false` for a half-space.
    pub(crate) fn far_from(&self, pts: &[&Point3<f64>], margin: f64) -> bool {
        let Some((lo, hi)) = &self.aabb else {
            return false;
        };
        for i in 0..3 {
            let mut pmin = f64::INFINITY;
            let mut pmax = f64::NEG_INFINITY;
            for p in pts {
                pmin = pmin.min(p[i]);
                pmax = pmax.max(p[i]);
            }
            if pmin - margin > hi[i] || pmax + margin < lo[i] {
                return true;
            }
        }
        false
    }

    /// The feature of the obstacle closest to the world point `p` (for a point inside, the
    /// boundary feature realising the signed distance), in world coordinates.
    pub(crate) fn closest_feature(&self, p: &Point3<f64>) -> Feature {
        if let Some(plane) = self.world_plane {
            return plane;
        }
        let pl = self.pose.inverse_transform_point(p);
        let local = local_feature(&self.geometry, &pl);
        self.to_world(local)
    }

    fn to_world(&self, f: Feature) -> Feature {
        let iso = &self.pose;
        match f {
            Feature::Plane { normal, offset } => {
                let n = iso.rotation * normal;
                Feature::Plane {
                    normal: n,
                    offset: offset + n.dot(&iso.translation.vector),
                }
            }
            Feature::Line { point, dir, radius } => Feature::Line {
                point: iso * point,
                dir: iso.rotation * dir,
                radius,
            },
            Feature::Point { center, radius } => Feature::Point {
                center: iso * center,
                radius,
            },
            Feature::Circle {
                center,
                axis,
                radius,
            } => Feature::Circle {
                center: iso * center,
                axis: iso.rotation * axis,
                radius,
            },
        }
    }
}

fn shape_ref(g: &Geometry) -> &dyn Shape {
    match g {
        Geometry::HalfSpace { shape, .. } => shape,
        Geometry::Cylinder(s) => s,
        Geometry::Cuboid(s) => s,
        Geometry::Capsule(s) => s,
        Geometry::Ball(s) => s,
        Geometry::ConvexMesh { shape, .. } => shape.as_ref(),
    }
}

fn degenerate(name: &str, reason: impl Into<String>) -> ContactError {
    ContactError::DegenerateMesh {
        obstacle: name.to_owned(),
        reason: reason.into(),
    }
}

fn build_mesh(name: &str, points: &[Point3<f64>]) -> Result<Geometry, ContactError> {
    if points.len() < 4 {
        return Err(degenerate(
            name,
            format!("{} points given, at least 4 needed", points.len()),
        ));
    }
    if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(degenerate(
            name,
            format!("point {i} = {} is not finite", points[i]),
        ));
    }
    let pts: Vec<_> = points.iter().map(point_to_parry).collect();
    let hull = ConvexPolyhedron::from_convex_hull(&pts).ok_or_else(|| {
        degenerate(
            name,
            "parry could not build the convex hull (coplanar, collinear or coincident points)",
        )
    })?;
    let vertices: Vec<Point3<f64>> = hull.points().iter().map(|v| point_from_parry(*v)).collect();
    let centroid = Point3::from(
        vertices.iter().map(|v| v.coords).sum::<Vector3<f64>>() / vertices.len() as f64,
    );
    let diameter = vertices
        .iter()
        .map(|v| (v - centroid).norm())
        .fold(0.0, f64::max);
    let edges_all = hull.edges();
    let mut faces = Vec::with_capacity(hull.faces().len());
    for face in hull.faces() {
        let n = vec_from_parry(face.normal);
        let first = face.first_vertex_or_edge as usize;
        let count = face.num_vertices_or_edges as usize;
        let vids = &hull.vertices_adj_to_face()[first..first + count];
        let eids = &hull.edges_adj_to_face()[first..first + count];
        let offset = n.dot(&vertices[vids[0] as usize].coords);
        if offset - n.dot(&centroid.coords) <= 1e-9 * diameter {
            return Err(degenerate(
                name,
                "the hull is flat (its centroid lies on a face)",
            ));
        }
        let face_centroid = Point3::from(
            vids.iter()
                .map(|&i| vertices[i as usize].coords)
                .sum::<Vector3<f64>>()
                / count as f64,
        );
        let edge_planes = eids
            .iter()
            .map(|&eid| {
                let [u, v] = edges_all[eid as usize].vertices;
                let (u, v) = (vertices[u as usize], vertices[v as usize]);
                let mut m = n.cross(&(v - u)).normalize();
                if m.dot(&(face_centroid - u)) < 0.0 {
                    m = -m;
                }
                (m, m.dot(&u.coords))
            })
            .collect();
        faces.push(MeshFace {
            normal: n,
            offset,
            edge_planes,
        });
    }
    let edges = edges_all
        .iter()
        .map(|e| {
            let (u, v) = (
                vertices[e.vertices[0] as usize],
                vertices[e.vertices[1] as usize],
            );
            let d = v - u;
            let length = d.norm();
            MeshEdge {
                start: u,
                dir: d / length,
                length,
            }
        })
        .collect();
    Ok(Geometry::ConvexMesh {
        shape: Box::new(hull),
        data: MeshData {
            faces,
            edges,
            vertices,
        },
    })
}

/// Exact closest feature in the local frame.
fn local_feature(g: &Geometry, p: &Point3<f64>) -> Feature {
    match g {
        Geometry::HalfSpace { normal, offset, .. } => Feature::Plane {
            normal: *normal,
            offset: *offset,
        },
        Geometry::Ball(b) => Feature::Point {
            center: Point3::origin(),
            radius: b.radius,
        },
        Geometry::Capsule(c) => {
            let hh = c.half_height();
            if p.y > hh {
                Feature::Point {
                    center: Point3::new(0.0, hh, 0.0),
                    radius: c.radius,
                }
            } else if p.y < -hh {
                Feature::Point {
                    center: Point3::new(0.0, -hh, 0.0),
                    radius: c.radius,
                }
            } else {
                Feature::Line {
                    point: Point3::origin(),
                    dir: Vector3::y(),
                    radius: c.radius,
                }
            }
        }
        Geometry::Cylinder(c) => {
            let (hh, r) = (c.half_height, c.radius);
            // (Not `hypot`: it is several times slower, and only compared here.)
            let rho = (p.x * p.x + p.z * p.z).sqrt();
            let side = Feature::Line {
                point: Point3::origin(),
                dir: Vector3::y(),
                radius: r,
            };
            let cap = Feature::Plane {
                normal: Vector3::y() * p.y.signum(),
                offset: hh,
            };
            if p.y.abs() <= hh {
                if rho >= r || r - rho < hh - p.y.abs() {
                    side
                } else {
                    cap
                }
            } else if rho <= r {
                cap
            } else {
                Feature::Circle {
                    center: Point3::new(0.0, hh * p.y.signum(), 0.0),
                    axis: Vector3::y(),
                    radius: r,
                }
            }
        }
        Geometry::Cuboid(c) => {
            let h = vec_from_parry(c.half_extents);
            let d = Vector3::new(p.x.abs() - h.x, p.y.abs() - h.y, p.z.abs() - h.z);
            let mut outside = [0usize; 3];
            let mut count = 0;
            for i in 0..3 {
                if d[i] > 0.0 {
                    outside[count] = i;
                    count += 1;
                }
            }
            let sign = |i: usize| if p[i] >= 0.0 { 1.0 } else { -1.0 };
            match count {
                0 => {
                    let i = d.imax();
                    let mut n = Vector3::zeros();
                    n[i] = sign(i);
                    Feature::Plane {
                        normal: n,
                        offset: h[i],
                    }
                }
                1 => {
                    let i = outside[0];
                    let mut n = Vector3::zeros();
                    n[i] = sign(i);
                    Feature::Plane {
                        normal: n,
                        offset: h[i],
                    }
                }
                2 => {
                    let free = 3 - outside[0] - outside[1];
                    let mut point = Point3::origin();
                    for &i in &outside[..2] {
                        point[i] = sign(i) * h[i];
                    }
                    let mut dir = Vector3::zeros();
                    dir[free] = 1.0;
                    Feature::Line {
                        point,
                        dir,
                        radius: 0.0,
                    }
                }
                _ => Feature::Point {
                    center: Point3::new(sign(0) * h.x, sign(1) * h.y, sign(2) * h.z),
                    radius: 0.0,
                },
            }
        }
        Geometry::ConvexMesh { data, .. } => mesh_feature(data, p),
    }
}

fn mesh_feature(m: &MeshData, p: &Point3<f64>) -> Feature {
    let mut max_s = f64::NEG_INFINITY;
    let mut max_face = 0;
    let mut outside = false;
    for (i, f) in m.faces.iter().enumerate() {
        let s = f.normal.dot(&p.coords) - f.offset;
        if s > max_s {
            max_s = s;
            max_face = i;
        }
        if s > 0.0 {
            outside = true;
            if f.edge_planes.iter().all(|(mm, c)| mm.dot(&p.coords) >= *c) {
                return Feature::Plane {
                    normal: f.normal,
                    offset: f.offset,
                };
            }
        }
    }
    if !outside {
        let f = &m.faces[max_face];
        return Feature::Plane {
            normal: f.normal,
            offset: f.offset,
        };
    }
    let mut best = f64::INFINITY;
    let mut feature = Feature::Point {
        center: m.vertices[0],
        radius: 0.0,
    };
    for e in &m.edges {
        let v = p - e.start;
        let tau = v.dot(&e.dir);
        if tau > 0.0 && tau < e.length {
            let d2 = (v - e.dir * tau).norm_squared();
            if d2 < best {
                best = d2;
                feature = Feature::Line {
                    point: e.start,
                    dir: e.dir,
                    radius: 0.0,
                };
            }
        }
    }
    for v in &m.vertices {
        let d2 = (p - v).norm_squared();
        if d2 < best {
            best = d2;
            feature = Feature::Point {
                center: *v,
                radius: 0.0,
            };
        }
    }
    feature
}
