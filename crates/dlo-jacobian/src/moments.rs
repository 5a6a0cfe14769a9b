//! The sufficient statistics of a sample window, [`Moments`]: `XᵀX`, `XᵀY`,
//! `YᵀY` and `Σ ||x||²`, kept up to date sample by sample and rebuilt from the
//! raw window when their rounding error could matter. The least-squares
//! estimators fit from them.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

use crate::error::JacobianError;
use crate::linalg::{PackedSym, axpy, axpy2, dot};
use crate::window::{Sample, SampleWindow};

/// Sufficient statistics of a set of samples `(y = dr, x = dc)`, unscaled:
/// `XᵀX` (packed, optional), `XᵀY` (`d x m`, column-major), `YᵀY` (`m x m`),
/// `Σ ||x||²` and the count.
#[derive(Debug, Clone)]
pub(crate) struct Moments {
    m: usize,
    d: usize,
    pub(crate) xtx: Option<PackedSym>,
    /// Column `k` (length `d`) is `Σ_i y_ik x_i`.
    pub(crate) xty: Vec<f64>,
    /// Row-major `m x m`.
    pub(crate) yty: Vec<f64>,
    pub(crate) xx: f64,
    pub(crate) n: usize,
    /// Observes since creation or reset (compared with the window's push count).
    pub(crate) observed: u64,
    /// Observes since the last rebuild from the raw window.
    pub(crate) since_rebuild: u64,
    /// Largest `Σ||x||²` and `trace(YᵀY)` held since the last rebuild: the
    /// magnitude that sets the rounding error of the running sums.
    peak_xx: f64,
    peak_yy: f64,
}

/// A rebuild is forced when the content has shrunk below this fraction of its
/// peak since the last rebuild: the downdates' rounding error (relative to the
/// peak) would then be amplified by the inverse of this factor.
const SHRINK_REBUILD: f64 = 1e-4;

impl Moments {
    pub(crate) fn new(m: usize, d: usize, with_xtx: bool) -> Self {
        Self {
            m,
            d,
            xtx: with_xtx.then(|| PackedSym::zeros(d)),
            xty: vec![0.0; d * m],
            yty: vec![0.0; m * m],
            xx: 0.0,
            n: 0,
            observed: 0,
            since_rebuild: 0,
            peak_xx: 0.0,
            peak_yy: 0.0,
        }
    }

    fn yy(&self) -> f64 {
        (0..self.m).map(|k| self.yty[k * self.m + k]).sum()
    }

    /// Whether the statistics must be rebuilt from `window` before a refit: out
    /// of step with it, due by the schedule, non-finite, or shrunk so much that
    /// the downdates' cancellation error dominates.
    pub(crate) fn needs_rebuild(&self, window: &SampleWindow, recompute_every: u64) -> bool {
        !self.in_step_with(window)
            || self.since_rebuild >= recompute_every
            || !self.all_finite()
            || self.xx < SHRINK_REBUILD * self.peak_xx
            || self.yy() < SHRINK_REBUILD * self.peak_yy
    }

    /// Rounding floor of an eigenvalue of the running `XᵀX`: about
    /// `eps sqrt(1 + K) peak` after `K` updates since the last rebuild (a random
    /// walk of per-update roundings at the largest magnitude held).
    pub(crate) fn floor_xx(&self) -> f64 {
        f64::EPSILON * (1.0 + self.since_rebuild as f64).sqrt() * self.peak_xx
    }

    /// The same for `YᵀY`.
    pub(crate) fn floor_yy(&self) -> f64 {
        f64::EPSILON * (1.0 + self.since_rebuild as f64).sqrt() * self.peak_yy
    }

    pub(crate) fn reset(&mut self) {
        if let Some(p) = &mut self.xtx {
            p.fill_zero();
        }
        self.xty.iter_mut().for_each(|v| *v = 0.0);
        self.yty.iter_mut().for_each(|v| *v = 0.0);
        self.xx = 0.0;
        self.n = 0;
        self.observed = 0;
        self.since_rebuild = 0;
        self.peak_xx = 0.0;
        self.peak_yy = 0.0;
    }

    /// Adds `pushed` and removes `evicted`. Inputs must already be validated.
    #[inline]
    pub(crate) fn update(&mut self, pushed: Sample<'_>, evicted: Option<Sample<'_>>) {
        let (m, d) = (self.m, self.d);
        let (y, x) = (pushed.dr, pushed.dc);
        match evicted {
            None => {
                if let Some(p) = &mut self.xtx {
                    p.add_outer(x);
                }
                for k in 0..m {
                    axpy(&mut self.xty[k * d..(k + 1) * d], y[k], x);
                    for l in 0..m {
                        self.yty[k * m + l] += y[k] * y[l];
                    }
                }
                self.xx += dot(x, x);
                self.n += 1;
            }
            Some(old) => {
                let (yo, xo) = (old.dr, old.dc);
                if let Some(p) = &mut self.xtx {
                    p.add_sub_outer(x, xo);
                }
                for k in 0..m {
                    axpy2(&mut self.xty[k * d..(k + 1) * d], y[k], x, -yo[k], xo);
                    for l in 0..m {
                        self.yty[k * m + l] += y[k] * y[l] - yo[k] * yo[l];
                    }
                }
                self.xx += dot(x, x) - dot(xo, xo);
            }
        }
        self.observed += 1;
        self.since_rebuild += 1;
        self.peak_xx = self.peak_xx.max(self.xx);
        let yy = self.yy();
        self.peak_yy = self.peak_yy.max(yy);
    }

    /// Recomputes every statistic from the raw window (blocked products, faer,
    /// single-threaded). `scratch` is a `d x d` matrix used for `XᵀX`.
    pub(crate) fn rebuild(&mut self, window: &SampleWindow, scratch: Option<&mut Mat<f64>>) {
        let (m, d) = (self.m, self.d);
        let mut xty = Mat::<f64>::zeros(d, m);
        let mut yty = Mat::<f64>::zeros(m, m);
        let mut xx = 0.0;
        let mut scratch = scratch;
        if let Some(s) = scratch.as_deref_mut() {
            s.fill(0.0);
        }
        for (dr, dc) in window.as_blocks() {
            let nb = dr.len() / m;
            if nb == 0 {
                continue;
            }
            let x = MatRef::from_row_major_slice(dc, nb, d);
            let y = MatRef::from_row_major_slice(dr, nb, m);
            matmul(xty.as_mut(), Accum::Add, x.transpose(), y, 1.0, Par::Seq);
            matmul(yty.as_mut(), Accum::Add, y.transpose(), y, 1.0, Par::Seq);
            if let (Some(_), Some(s)) = (&self.xtx, scratch.as_deref_mut()) {
                matmul(s.as_mut(), Accum::Add, x.transpose(), x, 1.0, Par::Seq);
            }
            xx += dot(dc, dc);
        }
        if let (Some(p), Some(s)) = (&mut self.xtx, scratch) {
            p.pack_lower(s);
        }
        for k in 0..m {
            self.xty[k * d..(k + 1) * d].copy_from_slice(xty.col_as_slice(k));
            for l in 0..m {
                // Symmetrise exactly.
                let v = 0.5 * (yty[(k, l)] + yty[(l, k)]);
                self.yty[k * m + l] = v;
            }
        }
        self.xx = xx;
        self.n = window.len();
        self.observed = window.pushes();
        self.since_rebuild = 0;
        self.peak_xx = xx;
        self.peak_yy = self.yy();
    }

    /// Makes the statistics ready for a refit of `stage`: rebuilt from `window` when
    /// [`Self::needs_rebuild`] says so (`scratch` as in [`Self::rebuild`]), then
    /// checked finite and from at least `min_samples` samples. `XᵀX` must have
    /// been flushed. Returns whether they were rebuilt.
    pub(crate) fn prepare(
        &mut self,
        window: &SampleWindow,
        recompute_every: u64,
        scratch: Option<&mut Mat<f64>>,
        stage: &'static str,
        min_samples: usize,
    ) -> Result<bool, JacobianError> {
        let rebuilt = self.needs_rebuild(window, recompute_every);
        if rebuilt {
            self.rebuild(window, scratch);
        }
        if !self.all_finite() {
            return Err(JacobianError::Numerical {
                stage,
                detail: "non-finite sufficient statistics (sample values overflow)".into(),
            });
        }
        if self.n < min_samples {
            return Err(JacobianError::TooFewSamples {
                have: self.n,
                need: min_samples,
            });
        }
        Ok(rebuilt)
    }

    /// Whether the statistics describe `window`'s samples (same count and same
    /// number of pushes seen).
    pub(crate) fn in_step_with(&self, window: &SampleWindow) -> bool {
        self.n == window.len() && self.observed == window.pushes()
    }

    /// Applies the queued rank-one terms of `XᵀX`.
    pub(crate) fn flush(&mut self) {
        if let Some(p) = &mut self.xtx {
            p.flush();
        }
    }

    /// Whether every statistic is finite; `XᵀX` must have been flushed.
    pub(crate) fn all_finite(&self) -> bool {
        self.xx.is_finite()
            && self.xty.iter().all(|v| v.is_finite())
            && self.yty.iter().all(|v| v.is_finite())
            && self
                .xtx
                .as_ref()
                .is_none_or(|p| p.as_slice().iter().all(|v| v.is_finite()))
    }

    /// Largest absolute difference between `self` and `other`, divided by the
    /// largest absolute entry of `other` (per statistic, the maximum over them).
    pub(crate) fn relative_difference(&self, other: &Moments) -> f64 {
        fn rel(a: &[f64], b: &[f64]) -> f64 {
            let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            let diff = a
                .iter()
                .zip(b)
                .fold(0.0f64, |s, (x, y)| s.max((x - y).abs()));
            if scale > 0.0 { diff / scale } else { diff }
        }
        let mut r = rel(&self.xty, &other.xty)
            .max(rel(&self.yty, &other.yty))
            .max(rel(&[self.xx], &[other.xx]));
        if let (Some(a), Some(b)) = (&self.xtx, &other.xtx) {
            r = r.max(rel(a.as_slice(), b.as_slice()));
        }
        r
    }
}
