//! What an update hands back: [`TrackState`], the chain and what is known of it.

use nalgebra::Point3;

use crate::event::TrackEvent;

/// The tracker's estimate after its last update (or its construction).
///
/// All numbers are finite; `visibility` and `variance` have one entry per node.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackState {
    pub(crate) nodes: Vec<Point3<f64>>,
    pub(crate) visibility: Vec<f64>,
    pub(crate) variance: Vec<f64>,
    pub(crate) sigma2: f64,
    pub(crate) iterations: usize,
    pub(crate) outlier_fraction: f64,
    pub(crate) points_used: usize,
    pub(crate) lost: bool,
    pub(crate) events: Vec<TrackEvent>,
}

impl TrackState {
    /// The chain's nodes, in order, metres (centreline positions).
    pub fn nodes(&self) -> &[Point3<f64>] {
        &self.nodes
    }

    /// Per node, in `[0, 1]`: how much of a typical visible node's share of the
    /// cloud this node explained (0: no point near it, hidden or lost; see
    /// `docs/tracking.md`).
    pub fn visibility(&self) -> &[f64] {
        &self.visibility
    }

    /// Per node, m², finite and > 0: the positional uncertainty of the node,
    /// `σ²/(P1+1)` plus a growth with its arclength to the nearest visible or held
    /// node; a held node's is [`HELD_VARIANCE`](crate::HELD_VARIANCE).
    pub fn variance(&self) -> &[f64] {
        &self.variance
    }

    /// The mixture's variance σ² at the end of the update, m².
    pub fn sigma2(&self) -> f64 {
        self.sigma2
    }

    /// EM iterations the update ran (0 before the first update).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// Share of the used points the outlier component explained, in `[0, 1]`.
    pub fn outlier_fraction(&self) -> f64 {
        self.outlier_fraction
    }

    /// Points of the cloud the update used (after drops and subsampling).
    pub fn points_used(&self) -> usize {
        self.points_used
    }

    /// Whether the last update judged the cable lost (and did not re-initialise).
    pub fn is_lost(&self) -> bool {
        self.lost
    }

    /// What the last update did or found, in order.
    pub fn events(&self) -> &[TrackEvent] {
        &self.events
    }
}
