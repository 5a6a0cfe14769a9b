//! What an update reports besides the chain: [`TrackEvent`] and [`LostReason`].

use serde::{Deserialize, Serialize};

/// Why an update judged the cable lost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum LostReason {
    /// The cloud had no finite point.
    EmptyCloud,
    /// More than `lost_outlier_fraction` of the points were explained by the
    /// outlier component (e.g. the cloud is far from the chain).
    Outliers {
        /// Outlier share of the cloud, in `[0, 1]`.
        fraction: f64,
    },
    /// Fewer than `lost_min_visible` of the nodes had visibility >= 0.5.
    TooFewVisible {
        /// Share of visible nodes, in `[0, 1]`.
        fraction: f64,
    },
    /// After the edge projection an edge was off its rest length by more than
    /// `lost_max_strain` (relative), e.g. the held nodes are farther apart than
    /// the cable is long.
    EdgeStrain {
        /// The largest `|len - rest| / rest` of any edge.
        max_strain: f64,
    },
}

/// Something an update did or found, besides moving the chain.
///
/// The list is cleared at the start of every update; it holds no heap data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TrackEvent {
    /// Non-finite points were dropped from the cloud (they are never fatal:
    /// depth cameras report invalid pixels as NaN).
    DroppedNonFinite {
        /// How many points were dropped.
        count: usize,
        /// Index in the input cloud of the first one.
        first_index: usize,
    },
    /// The cloud was above the soft limit `max_points` and was subsampled by a
    /// fixed stride (deterministic).
    Subsampled {
        /// Finite points in the input.
        from: usize,
        /// Points used.
        to: usize,
    },
    /// The fit was judged lost. Unless a [`TrackEvent::Reinitialised`] follows in
    /// the same update, the chain is the previous one moved only by the held nodes
    /// (coherence and edge lengths), and every visibility is 0.
    Lost {
        /// Why.
        reason: LostReason,
    },
    /// After a loss, the chain was rebuilt from this cloud's skeleton
    /// (`reinit_on_lost`) and fitted; the new fit passed the lost tests.
    Reinitialised {
        /// Outlier share of the cloud under the new fit.
        outlier_fraction: f64,
    },
    /// The first good update after one or more lost ones.
    Recovered,
    /// The fit stopped at `max_iterations` before the step fell below `tolerance`.
    NotConverged {
        /// The last iteration's largest node step, metres.
        last_step: f64,
    },
}
