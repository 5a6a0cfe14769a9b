//! The contact report: who touches what, gaps, penetration and contact forces.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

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
    /// Index of the obstacle in the [`ContactSet`](super::ContactSet).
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
