//! The [`Tracker`]: its construction from a chain or a first cloud, and the update
//! that fits the chain to each new cloud, judges the fit and reports it.

use nalgebra::{Point3, Vector3};

use crate::coherence::Coherence;
use crate::config::TrackerConfig;
use crate::edges;
use crate::error::TrackError;
use crate::event::{LostReason, TrackEvent};
use crate::fit::{Chain, FitBuffers, FitOutcome};
use crate::input::{check_held, check_size, gather};
use crate::quality::{self, Measures};
use crate::skeleton::chain_from_cloud;
use crate::state::TrackState;
use crate::surface::View;

/// The most nodes a chain may have (the coherence solve is dense, `O(N³)`).
pub const MAX_NODES: usize = 1000;

/// Fits a new chain from a skeleton (construction and re-initialisation) this many
/// times in a row on the same cloud: the skeleton is coarse.
const REFINE_ROUNDS: usize = 3;

/// The kernel width of those fits, in mean edge lengths. A skeleton's chain
/// wiggles at the voxels' scale, and CPD's coherence keeps whatever the template
/// holds at scales below β (a Gaussian kernel's field cannot express them), so the
/// first fits use a local kernel, then the configured one takes over.
const REFINE_BETA_EDGES: f64 = 1.5;

/// Tracks a cable as an ordered chain of nodes through a sequence of point clouds.
///
/// Build it from a known chain ([`Tracker::new`]) or from a first cloud
/// ([`Tracker::from_cloud`]); then call [`Tracker::update`] once a frame.
#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackerConfig,
    view: View,
    rest: Vec<f64>,
    coherence: Coherence,
    state: TrackState,
    work: Work,
}

/// The buffers of an update, kept across updates.
#[derive(Debug, Clone)]
struct Work {
    points: Vec<Vector3<f64>>,
    held: Vec<(usize, Vector3<f64>)>,
    held_mask: Vec<bool>,
    y0: Vec<Vector3<f64>>,
    fit: FitBuffers,
    scratch: Vec<f64>,
    /// The state being built; swapped with the tracker's on success.
    next: TrackState,
}

fn check_n_nodes(n: usize, field: &'static str) -> Result<(), TrackError> {
    if (2..=MAX_NODES).contains(&n) {
        Ok(())
    } else {
        Err(TrackError::Length {
            field,
            got: n,
            rule: "must be in 2..=1000 (MAX_NODES)",
        })
    }
}

impl Tracker {
    /// A tracker starting from the chain `initial` (centreline nodes, in order,
    /// metres); its edge lengths are the rest lengths the tracker keeps.
    ///
    /// # Errors
    /// [`TrackError::Config`] for a config that fails
    /// [`TrackerConfig::validate`]; [`TrackError::Length`] for fewer than 2 or more
    /// than [`MAX_NODES`] nodes; [`TrackError::NonFinite`] for a non-finite
    /// coordinate; [`TrackError::Invalid`] for an edge shorter than 1 µm.
    pub fn new(initial: &[Point3<f64>], config: TrackerConfig) -> Result<Self, TrackError> {
        config.validate()?;
        check_n_nodes(initial.len(), "initial")?;
        for (index, p) in initial.iter().enumerate() {
            if let Some(&value) = p.coords.iter().find(|c| !c.is_finite()) {
                return Err(TrackError::NonFinite {
                    field: "initial",
                    index,
                    value,
                });
            }
        }
        let rest: Vec<f64> = initial.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        if let Some(&short) = rest.iter().find(|&&r| !(r >= 1e-6)) {
            return Err(TrackError::Invalid {
                field: "initial",
                value: format!("an edge of {short:e} m"),
                rule: "every edge must be at least 1e-6 m long",
            });
        }
        Ok(Self::build(
            initial.iter().map(|p| p.coords).collect(),
            rest,
            config,
        ))
    }

    /// A tracker whose first chain is found in `cloud`: voxel centroids (edge
    /// `init_voxel`), a minimum spanning tree, its longest path, `n_nodes` nodes
    /// resampled along it by arclength (spanning `expected_length` when given, with
    /// equal rest lengths), then fitted to the same cloud. The direction of the
    /// chain along the cable is not defined.
    ///
    /// # Errors
    /// As [`Tracker::new`] and [`Tracker::update`], and
    /// [`TrackError::NoSkeleton`] when the cloud holds no chain (e.g. empty);
    /// [`TrackError::Invalid`] for an `expected_length` that is not > 0.
    pub fn from_cloud(
        cloud: &[[f64; 3]],
        n_nodes: usize,
        expected_length: Option<f64>,
        config: TrackerConfig,
    ) -> Result<Self, TrackError> {
        config.validate()?;
        check_n_nodes(n_nodes, "n_nodes")?;
        check_size(cloud, &config)?;
        if let Some(l) = expected_length.filter(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(TrackError::Invalid {
                field: "expected_length",
                value: l.to_string(),
                rule: "must be finite and > 0",
            });
        }
        let (mut points, mut events) = (Vec::new(), Vec::new());
        gather(cloud, config.max_points, &mut points, &mut events);
        let chain = chain_from_cloud(&points, n_nodes, expected_length, config.init_voxel)?;
        let total: f64 = chain.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        if !(total >= 1e-6 * (n_nodes - 1) as f64) {
            return Err(TrackError::NoSkeleton {
                reason: "the skeleton is shorter than 1e-6 m per edge",
            });
        }
        let rest = vec![expected_length.unwrap_or(total) / (n_nodes - 1) as f64; n_nodes - 1];
        let mut tracker = Self::build(chain, rest, config);
        let local = tracker.local_kernel();
        let global = std::mem::replace(&mut tracker.coherence, local);
        for _ in 0..REFINE_ROUNDS {
            tracker.update(cloud, &[])?;
        }
        tracker.coherence = global;
        Ok(tracker)
    }

    /// The tracker for a checked chain and rest lengths.
    fn build(nodes: Vec<Vector3<f64>>, rest: Vec<f64>, config: TrackerConfig) -> Self {
        let n = nodes.len();
        let state = TrackState {
            nodes: nodes.iter().map(|&c| Point3::from(c)).collect(),
            visibility: vec![0.0; n],
            variance: vec![config.sigma2_init; n],
            sigma2: config.sigma2_init,
            iterations: 0,
            outlier_fraction: 0.0,
            points_used: 0,
            lost: false,
            events: Vec::new(),
        };
        Self {
            view: View::new(&config),
            coherence: Coherence::new(&rest, config.beta),
            rest,
            work: Work {
                points: Vec::new(),
                held: Vec::new(),
                held_mask: vec![false; n],
                y0: nodes,
                fit: FitBuffers::default(),
                scratch: Vec::new(),
                next: state.clone(),
            },
            state,
            config,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// The estimate after the last update.
    pub fn state(&self) -> &TrackState {
        &self.state
    }

    /// The chain's nodes (as [`TrackState::nodes`]).
    pub fn nodes(&self) -> &[Point3<f64>] {
        &self.state.nodes
    }

    /// The rest lengths of the chain's edges, metres.
    pub fn rest_lengths(&self) -> &[f64] {
        &self.rest
    }

    /// Fits the chain to `cloud` (points on the cable's visible surface, metres, in
    /// any order, stray points allowed) with the nodes of `held` fixed exactly at
    /// the given positions (gripper-held), and returns the new state.
    ///
    /// Non-finite points are dropped and a cloud above `max_points` is subsampled
    /// (each with its event). When the fit breaks a lost rule (see
    /// [`LostReason`]) the state says so: a [`TrackEvent::Lost`], the previous
    /// chain moved only by the held nodes, visibility 0 (or, with
    /// `reinit_on_lost`, a chain rebuilt from this cloud if it fits).
    ///
    /// # Errors
    /// [`TrackError::CloudTooLarge`] above `max_input_points`;
    /// [`TrackError::HeldOutOfRange`], [`TrackError::HeldTwice`],
    /// [`TrackError::NonFinite`] and [`TrackError::Length`] for bad `held`;
    /// [`TrackError::Numerical`] if the fit produced a non-finite number. After an
    /// error the tracker is exactly as it was.
    pub fn update(
        &mut self,
        cloud: &[[f64; 3]],
        held: &[(usize, Point3<f64>)],
    ) -> Result<&TrackState, TrackError> {
        let n = self.rest.len() + 1;
        check_size(cloud, &self.config)?;
        check_held(held, n, &mut self.work.held)?;
        self.work.held_mask.fill(false);
        for &(i, _) in &self.work.held {
            self.work.held_mask[i] = true;
        }
        self.work.next.events.clear();
        gather(
            cloud,
            self.config.max_points,
            &mut self.work.points,
            &mut self.work.next.events,
        );
        self.load_previous_chain();
        let outcome = self.run_fit(true)?;
        let measures = self.judge();
        match quality::lost_reason(&measures, &self.config) {
            None => self.accept(&outcome, &measures),
            Some(reason) => self.lose(reason)?,
        }
        std::mem::swap(&mut self.state, &mut self.work.next);
        tracing::debug!(
            iterations = self.state.iterations,
            sigma2 = self.state.sigma2,
            outliers = self.state.outlier_fraction,
            lost = self.state.lost,
            "dlo-track update"
        );
        Ok(&self.state)
    }

    /// `y0` := the current chain.
    fn load_previous_chain(&mut self) {
        self.work.y0.clear();
        self.work
            .y0
            .extend(self.state.nodes.iter().map(|p| p.coords));
    }

    /// The fit from `y0` to the gathered points (or to none), from the current σ².
    fn run_fit(&mut self, with_points: bool) -> Result<FitOutcome, TrackError> {
        let Self {
            config,
            view,
            rest,
            coherence,
            work,
            state,
        } = self;
        let chain = Chain { rest, view, config };
        let points: &[Vector3<f64>] = if with_points { &work.points } else { &[] };
        let sigma2 = state.sigma2.max(config.sigma2_init);
        let outcome = work
            .fit
            .fit(&chain, coherence, &work.y0, points, &work.held, sigma2)
            .ok_or(TrackError::Numerical {
                stage: "coherence solve",
            })?;
        if work.fit.y.iter().all(|y| y.iter().all(|c| c.is_finite())) && outcome.sigma2.is_finite()
        {
            Ok(outcome)
        } else {
            Err(TrackError::Numerical { stage: "fit" })
        }
    }

    /// Visibility into `next`, and the measures of the lost rules.
    fn judge(&mut self) -> Measures {
        let w = &mut self.work;
        w.next.visibility.resize(w.y0.len(), 0.0);
        quality::visibility(&w.fit.post.p1, &mut w.scratch, &mut w.next.visibility);
        let points = w.points.len();
        Measures {
            points,
            outlier_fraction: if points == 0 {
                1.0
            } else {
                (1.0 - w.fit.post.inliers / points as f64).clamp(0.0, 1.0)
            },
            visible_fraction: w.next.visibility.iter().filter(|&&v| v >= 0.5).count() as f64
                / w.next.visibility.len() as f64,
            max_strain: edges::max_strain(&w.fit.y, &self.rest),
        }
    }

    /// Writes the fit into `next` (visibility already there).
    fn accept(&mut self, outcome: &FitOutcome, measures: &Measures) {
        let w = &mut self.work;
        let next = &mut w.next;
        next.nodes.clear();
        next.nodes.extend(w.fit.y.iter().map(|&c| Point3::from(c)));
        next.variance.resize(w.fit.y.len(), 0.0);
        quality::variance(
            &w.fit.post.p1,
            &next.visibility,
            &w.held_mask,
            &self.rest,
            outcome.sigma2,
            self.config.hidden_growth,
            &mut next.variance,
        );
        next.sigma2 = outcome.sigma2;
        next.iterations = outcome.iterations;
        next.outlier_fraction = measures.outlier_fraction;
        next.points_used = measures.points;
        if outcome.last_step >= self.config.tolerance {
            next.events.push(TrackEvent::NotConverged {
                last_step: outcome.last_step,
            });
        }
        if self.state.lost {
            next.events.push(TrackEvent::Recovered);
        }
        next.lost = false;
    }

    /// A lost fit: re-initialise if configured and possible, else predict the
    /// chain from the held nodes alone.
    fn lose(&mut self, reason: LostReason) -> Result<(), TrackError> {
        self.work.next.events.push(TrackEvent::Lost { reason });
        tracing::debug!(?reason, "dlo-track lost the cable");
        if self.config.reinit_on_lost && !self.work.points.is_empty() && self.reinitialise()? {
            return Ok(());
        }
        self.load_previous_chain();
        // Without held nodes the prediction is the last chain itself.
        let outcome = if self.work.held.is_empty() {
            self.work.fit.keep(&self.work.y0);
            FitOutcome {
                sigma2: self.state.sigma2,
                iterations: 0,
                last_step: 0.0,
            }
        } else {
            self.run_fit(false)?
        };
        self.work.next.visibility.fill(0.0);
        let measures = Measures {
            points: self.work.points.len(),
            outlier_fraction: 1.0,
            visible_fraction: 0.0,
            max_strain: 0.0,
        };
        let sigma2 = self.state.sigma2;
        self.accept(&FitOutcome { sigma2, ..outcome }, &measures);
        self.work.next.outlier_fraction = if self.work.points.is_empty() {
            0.0
        } else {
            1.0
        };
        self.work.next.lost = true;
        self.work
            .next
            .events
            .retain(|e| !matches!(e, TrackEvent::NotConverged { .. } | TrackEvent::Recovered));
        Ok(())
    }

    /// The coherence kernel of the fits of a new chain (see [`REFINE_BETA_EDGES`]).
    fn local_kernel(&self) -> Coherence {
        let mean_edge = self.rest.iter().sum::<f64>() / self.rest.len() as f64;
        Coherence::new(&self.rest, REFINE_BETA_EDGES * mean_edge)
    }

    /// [`REFINE_ROUNDS`] fits in a row from `y0` to the gathered points.
    fn refine(&mut self) -> Result<FitOutcome, TrackError> {
        let mut outcome = self.run_fit(true)?;
        for _ in 1..REFINE_ROUNDS {
            std::mem::swap(&mut self.work.y0, &mut self.work.fit.y);
            outcome = self.run_fit(true)?;
        }
        Ok(outcome)
    }

    /// The chain rebuilt from the gathered points' skeleton, oriented like the
    /// previous one, and fitted; `true` (and `next` written) if it is not lost.
    fn reinitialise(&mut self) -> Result<bool, TrackError> {
        let n = self.rest.len() + 1;
        let length: f64 = self.rest.iter().sum();
        let Ok(mut chain) =
            chain_from_cloud(&self.work.points, n, Some(length), self.config.init_voxel)
        else {
            return Ok(false);
        };
        // Oriented like the previous chain: end-to-end vectors in the same sense.
        let prev = &self.state.nodes;
        if (chain[n - 1] - chain[0]).dot(&(prev[n - 1] - prev[0])) < 0.0 {
            chain.reverse();
        }
        self.work.y0.clear();
        self.work.y0.extend_from_slice(&chain);
        let local = self.local_kernel();
        let global = std::mem::replace(&mut self.coherence, local);
        let refined = self.refine();
        self.coherence = global;
        let outcome = refined?;
        let measures = self.judge();
        if quality::lost_reason(&measures, &self.config).is_some() {
            return Ok(false);
        }
        self.accept(&outcome, &measures);
        let fraction = measures.outlier_fraction;
        self.work.next.events.push(TrackEvent::Reinitialised {
            outlier_fraction: fraction,
        });
        Ok(true)
    }
}
