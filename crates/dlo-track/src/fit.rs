//! One update's EM fit of the chain to a cloud: the truncated E-step, the coherent
//! M-step with the held nodes, the edge projection and the variance estimate,
//! iterated from the previous chain until the nodes stop moving.

use nalgebra::Vector3;

use crate::candidates::Candidates;
use crate::coherence::Coherence;
use crate::config::TrackerConfig;
use crate::edges::EdgeProjector;
use crate::ends::{end_bias, end_slide, slide_along};
use crate::estep::{Mixture, Posteriors};
use crate::surface::View;

/// A held node's weight in the coherence solve, per point of the busiest node:
/// held nodes pull their neighbours through the kernel (CDCPD2's gripper
/// constraint) before they are set exactly.
const HELD_WEIGHT: f64 = 100.0;

/// The candidate lists' radius, in cut-off distances: the margin the chain may
/// move within before the lists are rebuilt.
const LIST_MARGIN: f64 = 1.5;

/// The lists are shrunk when the radius they need falls below this share of theirs.
const SHRINK_BELOW: f64 = 0.75;

/// What the fit needs of the chain besides its start: rest lengths and kernel.
pub(crate) struct Chain<'a> {
    pub(crate) rest: &'a [f64],
    pub(crate) view: &'a View,
    pub(crate) config: &'a TrackerConfig,
}

/// The buffers of a fit, kept across updates (no allocation in steady state).
#[derive(Debug, Clone, Default)]
pub(crate) struct FitBuffers {
    /// The chain being fitted, then the result.
    pub(crate) y: Vec<Vector3<f64>>,
    /// The E-step's sums of the last iteration (data only, no held weights).
    pub(crate) post: Posteriors,
    offsets: Vec<Vector3<f64>>,
    centroids: Vec<Vector3<f64>>,
    p1: Vec<f64>,
    b: Vec<Vector3<f64>>,
    v: Vec<Vector3<f64>>,
    movable: Vec<bool>,
    held_at: Vec<Option<Vector3<f64>>>,
    cand: Candidates,
    /// The coherence reference `Y₀`, slid along itself when the ends ask for it.
    base: Vec<Vector3<f64>>,
    slid: Vec<Vector3<f64>>,
    edges: EdgeProjector,
}

/// How a fit went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FitOutcome {
    /// The variance at the end, m².
    pub(crate) sigma2: f64,
    /// EM iterations run.
    pub(crate) iterations: usize,
    /// The last iteration's largest node step, metres.
    pub(crate) last_step: f64,
}

impl FitBuffers {
    /// Fits the chain starting at `y0` to `points` with `held` nodes, from variance
    /// `sigma2`. The result is in `self.y`; `None` on a numerical failure.
    pub(crate) fn fit(
        &mut self,
        chain: &Chain<'_>,
        coherence: &mut Coherence,
        y0: &[Vector3<f64>],
        points: &[Vector3<f64>],
        held: &[(usize, Vector3<f64>)],
        sigma2: f64,
    ) -> Option<FitOutcome> {
        let cfg = chain.config;
        self.start(y0, held);
        self.cand.built_at.clear();
        let mut out = FitOutcome {
            sigma2,
            iterations: 0,
            last_step: 0.0,
        };
        for it in 1..=cfg.max_iterations {
            self.e_step(chain, points, out.sigma2);
            self.m_step(chain, coherence, out.sigma2)?;
            out.iterations = it;
            out.last_step = self.advance(chain).max(self.slide());
            if self.post.inliers > 1e-9 {
                out.sigma2 = (self.post.sum_d2 / (3.0 * self.post.inliers)).max(cfg.sigma2_min);
            }
            if out.last_step < cfg.tolerance {
                break;
            }
        }
        Some(out)
    }

    /// Takes `y0` as the result unchanged, with no posterior mass.
    pub(crate) fn keep(&mut self, y0: &[Vector3<f64>]) {
        self.y.clear();
        self.y.extend_from_slice(y0);
        self.post.p1.clear();
        self.post.p1.resize(y0.len(), 0.0);
    }

    /// Sizes the buffers for `y0`'s chain and marks the held nodes.
    fn start(&mut self, y0: &[Vector3<f64>], held: &[(usize, Vector3<f64>)]) {
        let n = y0.len();
        self.y.clear();
        self.y.extend_from_slice(y0);
        self.base.clear();
        self.base.extend_from_slice(y0);
        self.held_at.clear();
        self.held_at.resize(n, None);
        for &(i, p) in held {
            self.held_at[i] = Some(p);
            self.y[i] = p;
        }
        self.movable.clear();
        self.movable
            .extend(self.held_at.iter().map(Option::is_none));
        self.p1.clear();
        self.p1.resize(n, 0.0);
        for buf in [
            &mut self.offsets,
            &mut self.centroids,
            &mut self.b,
            &mut self.v,
        ] {
            buf.clear();
            buf.resize(n, Vector3::zeros());
        }
    }

    /// Surface offsets and centroids of the current chain, the candidate lists if
    /// the chain left them, and the posteriors.
    fn e_step(&mut self, chain: &Chain<'_>, points: &[Vector3<f64>], sigma2: f64) {
        let cfg = chain.config;
        chain.view.offsets(&self.y, &mut self.offsets);
        for i in 0..self.y.len() {
            self.centroids[i] = self.y[i] + self.offsets[i];
        }
        let cutoff = cfg.truncation * sigma2.sqrt();
        if !self.cand.still_cover(&self.centroids, cutoff) {
            self.cand
                .build(&self.centroids, points, LIST_MARGIN * cutoff);
        } else if LIST_MARGIN * cutoff < SHRINK_BELOW * self.cand.radius {
            // σ fell: shorter lists for the iterations left (kept if not provable).
            self.cand
                .shrink(&self.centroids, points, LIST_MARGIN * cutoff);
        }
        let mix = Mixture {
            centroids: &self.centroids,
            sigma2,
            cutoff,
            outlier_weight: cfg.outlier_weight,
        };
        self.post.compute(&mix, points, &self.cand);
    }

    /// Slides the chain and the reference `Y₀` along themselves by what the free
    /// ends of the last E-step ask for; returns the slide's length.
    fn slide(&mut self) -> f64 {
        let post = &self.post;
        let Some(delta) = end_slide(&self.centroids, &post.p1, &post.px, &self.movable) else {
            return 0.0;
        };
        for chain in [&mut self.y, &mut self.base] {
            slide_along(chain, delta, &mut self.slid);
            std::mem::swap(chain, &mut self.slid);
        }
        delta.abs()
    }

    /// Moves the free ends' targets outward by their one-sided bias
    /// ([`end_bias`]): `b_end += P1_end · bias · outward`.
    fn correct_end_bias(&mut self, rest: &[f64], sigma2: f64) {
        let n = self.y.len();
        for (end, inner, edge) in [(0, 1, rest[0]), (n - 1, n - 2, rest[n - 2])] {
            if !self.movable[end] || !(self.post.p1[end] > 0.0) {
                continue;
            }
            if let Some(out) = (self.centroids[end] - self.centroids[inner]).try_normalize(1e-12) {
                self.b[end] += out * (self.post.p1[end] * end_bias(sigma2, edge));
            }
        }
    }

    /// The coherent M-step: `V` from the posteriors and the held nodes.
    fn m_step(&mut self, chain: &Chain<'_>, coherence: &mut Coherence, sigma2: f64) -> Option<()> {
        let y0 = &self.base;
        let busiest = self.post.p1.iter().copied().fold(1.0, f64::max);
        for i in 0..y0.len() {
            let (p1, px) = (self.post.p1[i], self.post.px[i]);
            self.p1[i] = p1;
            self.b[i] = px - (y0[i] + self.offsets[i]) * p1;
            if let Some(h) = self.held_at[i] {
                let wh = HELD_WEIGHT * busiest;
                self.p1[i] += wh;
                self.b[i] += (h - y0[i]) * wh;
            }
        }
        self.correct_end_bias(chain.rest, sigma2);
        let mu = chain.config.lambda * sigma2;
        coherence
            .solve(&self.p1, &self.b, mu, &mut self.v)
            .then_some(())
    }

    /// `Y = Y₀ + V`, held nodes exact, edges projected; returns the largest step.
    fn advance(&mut self, chain: &Chain<'_>) -> f64 {
        let cfg = chain.config;
        let y0 = &self.base;
        // The new chain is written into `b`, free after the solve, then swapped in.
        for i in 0..y0.len() {
            self.b[i] = self.held_at[i].unwrap_or(y0[i] + self.v[i]);
        }
        self.edges.project(
            &mut self.b,
            chain.rest,
            &self.movable,
            cfg.edge_stiffness,
            cfg.edge_iterations,
        );
        let step2 = self
            .b
            .iter()
            .zip(&self.y)
            .map(|(a, b)| (a - b).norm_squared())
            .fold(0.0, f64::max);
        std::mem::swap(&mut self.y, &mut self.b);
        step2.sqrt()
    }
}
