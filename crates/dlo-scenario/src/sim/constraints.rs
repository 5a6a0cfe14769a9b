//! The simulated scene as the planner's obstacle constraints: each actuated
//! gripper's clearance from every obstacle, two grippers' mutual clearance and
//! distance (no more than the cable's length), linearised at the current state, and
//! the tracking points near obstacles with their gaps and normals.
//!
//! Obstacles farther from a gripper than [`row_cutoff`] get no gripper row (it could
//! never bind), and obstacles farther from every tracking point than the constraint
//! distance are skipped by their bounding boxes, so a scene's far obstacles cost
//! (almost) nothing.
//!
//! The gripper rows are conservative for the convex obstacles of a scene: a clamp
//! holds the end node `p0` and the next one `p1`, one edge `e` away in a direction
//! that turns with the gripper, and the simulator refuses a pose that brings either
//! within `clearance + radius` of an obstacle. The rows keep `p0` at
//! `clearance + radius + e`, which keeps `p1` clear for any rotation (a distance
//! changes by at most the distance moved), and the linearised distance of a convex
//! obstacle underestimates the true one (its tangent plane), so a straight move that
//! keeps a row keeps the clearance all along.

use dlo_planner::{ConstraintKind, Constraints, LinearConstraint, ObstacleId, PointClearance};
use nalgebra::{Point3, Vector3};

use super::{Gripper, SimError, Simulation};
use crate::spec::Dof;

impl Simulation {
    /// The obstacle constraints of the current state (see the module's doc).
    pub fn constraints(&self) -> Constraints {
        let mut rows = Vec::new();
        let offsets = self.dof_offsets();
        let m = self.m();
        if let Some(contacts) = &self.contacts {
            let keep = self.clearance + self.radius + self.rod.params().edge_length();
            for (gi, g) in self.grippers.iter().enumerate() {
                let Some(jac) = translation_columns(g, offsets[gi]) else {
                    continue;
                };
                let p = position(g);
                for (oi, o) in contacts.obstacles().iter().enumerate() {
                    // Broad phase: a row no decision can reach is left out.
                    if o.box_distance(&p, &p) - keep > self.row_cutoff {
                        continue;
                    }
                    let (d, n) = o.distance_and_normal(&p);
                    rows.push(LinearConstraint::new(
                        ConstraintKind::GripperObstacle {
                            gripper: gi,
                            point: 0,
                            obstacle: ObstacleId(oi),
                        },
                        row(m, &jac, &(-n)),
                        (d - keep).max(0.0),
                    ));
                }
            }
        }
        self.pair_rows(&offsets, &mut rows);
        Constraints {
            rows,
            points: self.point_clearances(),
        }
    }

    /// Index in `r` of each gripper's first actuated DOF.
    fn dof_offsets(&self) -> Vec<usize> {
        let mut k = 0;
        self.grippers
            .iter()
            .map(|g| {
                let first = k;
                k += g.actuated.len();
                first
            })
            .collect()
    }

    /// Mutual clearance and cable length of every pair of grippers that moves.
    fn pair_rows(&self, offsets: &[usize], rows: &mut Vec<LinearConstraint>) {
        let m = self.m();
        // The clamp points can be `length` apart; two edges of slack for the
        // linearisation of a distance that must stay *below* a bound (concave side).
        let longest = self.rod.params().length - 2.0 * self.rod.params().edge_length();
        for a in 0..self.grippers.len() {
            for b in a + 1..self.grippers.len() {
                let ja = translation_columns(&self.grippers[a], offsets[a]);
                let jb = translation_columns(&self.grippers[b], offsets[b]);
                if ja.is_none() && jb.is_none() {
                    continue;
                }
                let q = position(&self.grippers[a]) - position(&self.grippers[b]);
                let dist = q.norm();
                let Some(e) = q.try_normalize(1e-12) else {
                    continue;
                };
                // d(dist) = e · (dp_a - dp_b).
                let mut grow = vec![0.0; m];
                if let Some(j) = &ja {
                    add(&mut grow, &row(m, j, &e));
                }
                if let Some(j) = &jb {
                    add(&mut grow, &row(m, j, &(-e)));
                }
                let shrink: Vec<f64> = grow.iter().map(|v| -v).collect();
                rows.push(LinearConstraint::new(
                    ConstraintKind::GripperSeparation { a, b },
                    shrink,
                    (dist - self.separation).max(0.0),
                ));
                rows.push(LinearConstraint::new(
                    ConstraintKind::CableLength { a, b },
                    grow,
                    (longest - dist).max(0.0),
                ));
            }
        }
    }

    /// Tracking points within `constraint_distance` of an obstacle other than a
    /// half-space (the cable rests on the table under gravity: that contact is the
    /// normal state, not one to keep away from).
    fn point_clearances(&self) -> Vec<PointClearance> {
        let Some(contacts) = &self.contacts else {
            return Vec::new();
        };
        let points = self.rod.tracking_points(self.n_t).unwrap_or_default();
        let mut out = Vec::new();
        let Some((lo, hi)) = dlo_rod::contact::bounding_box(&points) else {
            return out;
        };
        // Broad phase: no point of the box is within reach of a farther obstacle.
        let reach = (self.influence + self.radius) * (1.0 + 1e-9);
        for (oi, o) in contacts.obstacles().iter().enumerate() {
            if o.is_half_space() || o.box_distance(&lo, &hi) > reach {
                continue;
            }
            for (j, p) in points.iter().enumerate() {
                let (d, n) = o.distance_and_normal(p);
                let gap = d - self.radius;
                if gap < self.influence {
                    out.push(PointClearance {
                        point: j,
                        obstacle: ObstacleId(oi),
                        gap,
                        normal: [n.x, n.y, n.z],
                    });
                }
            }
        }
        out
    }

    /// Refuses grippers closer to each other than the separation.
    pub(super) fn check_separation(&self, grippers: &[Gripper]) -> Result<(), SimError> {
        for a in 0..grippers.len() {
            for b in a + 1..grippers.len() {
                let dist = (position(&grippers[a]) - position(&grippers[b])).norm();
                if dist < self.separation {
                    let p = position(&grippers[a]);
                    return Err(SimError::GripperRefused {
                        gripper: grippers[a].name.clone(),
                        x: p.x,
                        y: p.y,
                        z: p.z,
                        reason: format!(
                            "{dist:.3} from gripper `{}`, closer than the separation {}",
                            grippers[b].name, self.separation
                        ),
                    });
                }
            }
        }
        Ok(())
    }
}

/// The gripper's clamp position.
fn position(g: &Gripper) -> Point3<f64> {
    Point3::new(g.pose[0], g.pose[1], g.pose[2])
}

/// For each world axis, the index in `r` of the gripper's DOF translating along it;
/// `None` if the gripper translates along none.
/// The distance from a gripper beyond which an obstacle gets no gripper row: twice
/// the farthest a decision can move a gripper (the step bound u times the norm of the
/// translations' DOF scales, since `|dr ./ s| <= u`), and at least the cable's length.
/// Such a row `a · dr <= b` has `b` above the reach of any decision, so it never binds
/// and leaving it out changes no admissible decision.
pub(super) fn row_cutoff(s: &crate::spec::Scenario) -> f64 {
    let mut sq = 0.0;
    let mut k = 0;
    for g in &s.grippers {
        for d in &g.actuated {
            let scale = s.planner.dof_scales.as_ref().map_or(1.0, |v| v[k]);
            if !d.is_rotation() {
                sq += scale * scale;
            }
            k += 1;
        }
    }
    (2.0 * s.planner.step_bound * sq.sqrt()).max(s.cable.length)
}

fn translation_columns(g: &Gripper, offset: usize) -> Option<[Option<usize>; 3]> {
    let cols = [Dof::X, Dof::Y, Dof::Z]
        .map(|d| g.actuated.iter().position(|a| *a == d).map(|i| offset + i));
    cols.iter().any(Option::is_some).then_some(cols)
}

/// The row `v^T dp/dr` (length `m`) of a gripper translating along `cols`.
fn row(m: usize, cols: &[Option<usize>; 3], v: &Vector3<f64>) -> Vec<f64> {
    let mut out = vec![0.0; m];
    for (axis, col) in cols.iter().enumerate() {
        if let Some(k) = col {
            out[*k] = v[axis];
        }
    }
    out
}

fn add(acc: &mut [f64], v: &[f64]) {
    for (a, b) in acc.iter_mut().zip(v) {
        *a += b;
    }
}
