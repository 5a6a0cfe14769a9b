//! The contact report: who touches what, gaps, penetration and contact forces, and how
//! [`ContactSet::report`] finds them.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::{ContactError, ContactSet, bounding_box, check_finite};

/// The part of the cable in a contact pair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ContactElement {
    /// Node `index` (used against half-spaces, where node contact is exact for a chain of
    /// capsules, and for a one-node cable).
    Node(usize),
    /// Segment between nodes `index` and `index + 1`, closest axis point at parameter `s`
    /// (`0` at node `index`, `1` at node `index + 1`).
    Segment {
        /// Index of the first node of the segment.
        index: usize,
        /// Parameter of the closest point along the segment.
        s: f64,
    },
}

/// One cable element near one obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// Index of the obstacle in the [`ContactSet`].
    pub obstacle: usize,
    /// The cable element.
    pub element: ContactElement,
    /// Gap between the cable surface and the obstacle (axis distance minus cable radius;
    /// negative means penetration).
    pub gap: f64,
    /// Closest point on the cable axis.
    pub point: Point3<f64>,
    /// Unit normal pointing from the obstacle towards the cable.
    pub normal: Vector3<f64>,
    /// Total barrier force of the obstacle on the element (`-b'(gap) normal`); a segment's
    /// force acts on its nodes with weights `1 - s` and `s`. Zero when `gap <= 0` (the state
    /// is then inadmissible and the barrier force unbounded).
    pub force: Vector3<f64>,
    /// Whether `gap` is below the set's touch tolerance.
    pub touching: bool,
}

/// Summary for one obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleReport {
    /// Name of the obstacle.
    pub name: String,
    /// Whether touching it is a task failure.
    pub forbidden: bool,
    /// Smallest gap over all cable elements (`None` for a cable without nodes).
    pub min_gap: Option<f64>,
    /// The element realising `min_gap`.
    pub closest: Option<ContactElement>,
    /// Whether any element's gap is below the touch tolerance.
    pub touching: bool,
    /// Sum of the barrier forces of this obstacle on the cable.
    pub force: Vector3<f64>,
}

/// Contact state of a cable configuration, see [`ContactSet::report`](super::ContactSet::report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactReport {
    /// Every element whose gap is below the larger of the activation distance and the touch
    /// tolerance, obstacle by obstacle, in element order.
    pub contacts: Vec<Contact>,
    /// One summary per obstacle, in the set's order.
    pub obstacles: Vec<ObstacleReport>,
    /// Sum of the barrier forces per obstacle (same as `obstacles[i].force`).
    pub force_per_obstacle: Vec<Vector3<f64>>,
    /// Total barrier force on each node.
    pub node_forces: Vec<Vector3<f64>>,
    /// Smallest gap over all obstacles (`None` without obstacles or nodes).
    pub min_gap: Option<f64>,
    /// Largest penetration depth, `max(0, -min_gap)`.
    pub max_penetration: f64,
    /// Whether the cable touches any obstacle marked forbidden.
    pub touches_forbidden: bool,
    /// The touch tolerance used.
    pub touch_tolerance: f64,
}

impl ContactSet {
    /// Contact state of the configuration `x`: contacts, gaps, penetration and forces.
    /// Gaps are exact for every element of an obstacle near the cable; an obstacle whose
    /// bounding box is farther from the cable's than twice the listing band plus the
    /// radius has no contact, and its `min_gap` is computed only if its box distance
    /// could make it the smallest gap (else `None`: it is larger than
    /// [`ContactReport::min_gap`]).
    ///
    /// # Errors
    /// [`ContactError::NonFinitePosition`] if a node position is not finite.
    pub fn report(&self, x: &[Point3<f64>]) -> Result<ContactReport, ContactError> {
        check_finite(x)?;
        let list_below = self.params.activation_distance.max(self.touch_tolerance);
        let mut contacts = Vec::new();
        let mut obstacles = Vec::with_capacity(self.obstacles.len());
        let mut node_forces = vec![Vector3::zeros(); x.len()];
        let (lo, hi) = bounding_box(x).unwrap_or_default();
        // Broad phase: an obstacle whose box is farther from the cable's than the listing
        // band (twice, against rounding) has no contact; its gap is computed only if it
        // could be the smallest one.
        let far_margin = 2.0 * (list_below + self.radius);
        let far: Vec<bool> = self
            .obstacles
            .iter()
            .map(|o| o.far_from_box(&lo, &hi, far_margin))
            .collect();
        let mut near_min = f64::INFINITY;
        for (oi, o) in self.obstacles.iter().enumerate() {
            let mut summary = ObstacleReport {
                name: o.name().to_owned(),
                forbidden: o.forbidden(),
                min_gap: None,
                closest: None,
                touching: false,
                force: Vector3::zeros(),
            };
            if far[oi] {
                obstacles.push(summary);
                continue;
            }
            for eg in self.element_gaps(oi, x) {
                if summary.min_gap.is_none_or(|m| eg.gap < m) {
                    summary.min_gap = Some(eg.gap);
                    summary.closest = Some(eg.element);
                }
                if eg.gap >= list_below {
                    continue;
                }
                let force = if eg.gap > 0.0 {
                    eg.normal * -self.params.derivative(eg.gap)
                } else {
                    Vector3::zeros()
                };
                match eg.element {
                    ContactElement::Node(k) => node_forces[k] += force,
                    ContactElement::Segment { index, s } => {
                        node_forces[index] += force * (1.0 - s);
                        node_forces[index + 1] += force * s;
                    }
                }
                let touching = eg.gap < self.touch_tolerance;
                summary.touching |= touching;
                summary.force += force;
                contacts.push(Contact {
                    obstacle: oi,
                    element: eg.element,
                    gap: eg.gap,
                    point: eg.point,
                    normal: eg.normal,
                    force,
                    touching,
                });
            }
            near_min = summary.min_gap.map_or(near_min, |g| near_min.min(g));
            obstacles.push(summary);
        }
        // A far obstacle's gap is at least its box distance less the radius (less a
        // relative 1e-9 against rounding): computed only if that is below the others'.
        for (oi, o) in self.obstacles.iter().enumerate() {
            let bound = (o.box_distance(&lo, &hi) - self.radius) * (1.0 - 1e-9);
            if far[oi] && bound < near_min {
                let summary = &mut obstacles[oi];
                for eg in self.element_gaps(oi, x) {
                    if summary.min_gap.is_none_or(|m| eg.gap < m) {
                        summary.min_gap = Some(eg.gap);
                        summary.closest = Some(eg.element);
                    }
                }
            }
        }
        let min_gap = obstacles
            .iter()
            .filter_map(|s| s.min_gap)
            .fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.min(g))));
        Ok(ContactReport {
            force_per_obstacle: obstacles.iter().map(|s| s.force).collect(),
            touches_forbidden: obstacles.iter().any(|s| s.forbidden && s.touching),
            max_penetration: min_gap.map_or(0.0, |g| (-g).max(0.0)),
            min_gap,
            obstacles,
            contacts,
            node_forces,
            touch_tolerance: self.touch_tolerance,
        })
    }
}
