//! Point-cloud tracking of a cable (a deformable linear object) as an ordered
//! chain of nodes, without a model of the cable.
//!
//! This crate does one job: turn each unordered cloud of a depth camera (points on
//! the cable's visible surface, stray points, parts hidden by grippers and pegs)
//! into `N` ordered centreline nodes, with per-node visibility and variance for a
//! shape filter, and say when the cable is lost rather than return garbage.
//!
//! The method (see `docs/tracking.md` for the equations and the measured choices):
//! CPD's Gaussian mixture with a uniform outlier component and motion coherence
//! (Myronenko & Song 2010), with the kernel over the chain's arclength and hidden
//! nodes carried by coherence (TrackDLO, Xiang et al. 2023), edge lengths projected
//! to their rest lengths (CDCPD, Chi et al. 2019) and held nodes fixed exactly
//! (CDCPD2, Wang et al. 2021). The E-step is truncated to the nodes within a few σ
//! of each point through a spatial hash, its exponentials are a fast polynomial,
//! every buffer is reused and each update starts from the previous chain, so an
//! update of 85 nodes and 2 000 points takes a fraction of a millisecond. The
//! mixture's centroids sit on the visible surface (the node plus `π r / 4` toward
//! the camera), so the nodes are the centreline, not the surface.
//!
//! - [`Tracker`]: [`Tracker::new`] from a chain, [`Tracker::from_cloud`] from a
//!   first cloud, [`Tracker::update`] once a frame.
//! - [`TrackState`]: nodes, [`visibility`](TrackState::visibility),
//!   [`variance`](TrackState::variance), σ², iterations and [`TrackEvent`]s.
//! - [`TrackerConfig`]: every setting, serde with defaults, [`TrackerConfig::validate`].
//! - [`TrackError`], [`ConfigError`]: what went wrong, naming the input, value and rule.
//!
//! **Limits.** A cloud above [`TrackerConfig::max_points`] (20 000 by default) is
//! subsampled by a fixed stride; one above [`TrackerConfig::max_input_points`]
//! (1 000 000) is refused before anything sized by it is allocated. Non-finite
//! points are dropped (a [`TrackEvent::DroppedNonFinite`]). At most [`MAX_NODES`]
//! nodes. Results are deterministic: the same inputs give the same bits.
//!
//! ```
//! use dlo_track::{Tracker, TrackerConfig};
//! use nalgebra::Point3;
//!
//! // A straight 0.3 m cable of 31 nodes, lying along x, seen from above.
//! let nodes: Vec<Point3<f64>> = (0..31).map(|i| Point3::new(0.01 * i as f64, 0.0, 0.0)).collect();
//! let mut tracker = Tracker::new(&nodes, TrackerConfig::default())?;
//!
//! // A cloud on its upper surface, moved by 2 mm along y; the first node held.
//! let r = 0.0025;
//! let mut cloud = Vec::new();
//! for k in 0..600 {
//!     let (s, u) = (0.3 * k as f64 / 599.0, r * ((k * 7 % 11) as f64 / 5.0 - 1.0));
//!     cloud.push([s, 0.002 + u, (r * r - u * u).sqrt()]);
//! }
//! let held = [(0, Point3::new(0.0, 0.002, 0.0))];
//! let state = tracker.update(&cloud, &held)?;
//! assert_eq!(state.nodes()[0], held[0].1);
//! assert!((state.nodes()[15].y - 0.002).abs() < 5e-4);
//! assert!(!state.is_lost());
//! # Ok::<(), dlo_track::TrackError>(())
//! ```

mod candidates;
mod coherence;
mod config;
mod edges;
mod ends;
mod error;
mod estep;
mod event;
mod fastexp;
mod fit;
mod input;
mod linalg;
mod quality;
mod skeleton;
mod state;
mod surface;
mod tracker;

pub use config::{MAX_INPUT_POINTS_CEILING, MAX_POINTS_CEILING, TrackerConfig};
pub use error::{ConfigError, TrackError};
pub use event::{LostReason, TrackEvent};
pub use quality::HELD_VARIANCE;
pub use state::TrackState;
pub use tracker::{MAX_NODES, Tracker};
