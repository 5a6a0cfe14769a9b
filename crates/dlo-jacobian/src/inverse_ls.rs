//! [`InverseLeastSquares`]: the thesis's estimator (eq. 2.10), in closed form.
//!
//! `G = argmin ||G dCᵀ - dRᵀ||²`, i.e. with the samples as rows (`X = dC`, `n x d`;
//! `Y = dR`, `n x m`) `Gᵀ = X⁺ Y`, the minimum-norm least-squares solution. With
//! one 4-DOF gripper the cable motions `dC` have a numerical rank of about 4 while
//! `d = 3 N_t` is in the hundreds, so the problem is heavily rank-deficient and the
//! minimum-norm choice matters: every row of `G` lies in the row space of `dC`
//! (unlike the reference's L-BFGS-B from a random start, which leaves the rest of
//! `G` at its random initial value).
//!
//! # How it is computed
//! The estimator keeps the sufficient statistics `XᵀX` (`d x d`, symmetric, lower
//! triangle in blocks of 8 columns), `XᵀY` (`d x m`) and `YᵀY` (`m x m`),
//! updated on every [`observe`](crate::Estimator::observe): the pushed sample
//! in, the evicted one out. The rank-one terms of `XᵀX` are queued (an `O(d)`
//! copy) and applied 16 at a time in one register-blocked pass (AVX-512, else
//! AVX2/FMA, else scalar, chosen at run time), so the `d²/2` storage is
//! streamed once per 16 terms; a refit flushes the queue first. Each entry gets
//! one fused multiply-add per term in sample order, so the statistics are the
//! same bits whatever the SIMD width and wherever the batches were cut. The
//! `O(d²)` work per sample is the same, only its memory traffic is amortised:
//! one push in 8 (with eviction) pays for the pass.
//!
//! A refit is then independent of the window size. The minimum-norm solution
//! keeps the eigenvalues of `XᵀX` above the cut `τ = max(rcond² λ_max, floor)`
//! (singular values of `X` above `rcond σ_max`; the floor is explained under
//! Drift). Two routes give it:
//!
//! - **Certified full rank** (the usual case: measurement noise makes `X` full
//!   rank; [`InverseLsRoute::Certified`]). Without the spectrum: with the
//!   upper bound `U = min(trace, ‖XᵀX‖_F) ≥ λ_max`, the cut is at most
//!   `τ_U = max(rcond² U, floor)`. A Cholesky factorisation of
//!   `XᵀX - (τ_U + δ) I`, `δ = 2 (d + 1) eps trace(XᵀX)`, that runs to
//!   completion proves every eigenvalue above `τ_U` (Rump, *Verification of
//!   positive definiteness*, BIT 2006: `δ` is four times the backward error
//!   bound of the floating-point factorisation). Then nothing is cut, the
//!   minimum-norm solution is the unique one and is solved by Cholesky,
//!   `G_sᵀ = (XᵀX + ρ I)⁻¹ XᵀY_s`: the same operations, so (without ridge) the
//!   same bits, as the eigenvalue route below would give. The report's condition number is
//!   then an estimate: Lanczos (full reorthogonalisation, fixed start vector)
//!   on `XᵀX` for `λ_max` and on `(XᵀX - (τ_U + δ) I)⁻¹` through the
//!   certificate's factor for `λ_min`. Ritz values approach the extreme
//!   eigenvalues from inside, so the estimate is a lower bound of the true
//!   condition number; in the tests it is within `1e-4` of it (asserted
//!   `1e-3`). The cost is two Cholesky factorisations and about 30 Lanczos
//!   steps (symmetric products and pairs of triangular solves): at `d = 255`,
//!   a fifth of the eigenvalue route's.
//! - **Eigenvalues**, when the certificate fails or is inconclusive (a
//!   direction is cut, or the smallest eigenvalue lies within `δ` of the cut, or
//!   [`InverseLsConfig::certify`] is off). The eigenvalues of `XᵀX` (faer,
//!   single-threaded) give the rank and the exact condition number; if every
//!   direction is kept, the Cholesky solve above
//!   ([`InverseLsRoute::Eigenvalues`]), otherwise the eigendecomposition
//!   `XᵀX = U Λ Uᵀ` ([`InverseLsRoute::Eigendecomposition`]),
//!
//!   `G_sᵀ = U_r diag(1 / (λ_i + ρ)) U_rᵀ XᵀY_s`,
//!
//!   over the `r` eigenvalues with `λ_i > τ`.
//!
//! Here `ρ = ridge λ_max` is the optional ridge damping (`λ_max` from Lanczos
//! on the certified route, to about `1e-12`) and `Y_s = Y diag(1/s)` the scaled
//! gripper increments ([`DofScales`]). The exposed `G = diag(s) G_s` is in
//! unscaled units. [`InverseLeastSquares::last_route`] says which route the
//! last refit took.
//!
//! # rcond and the Gram route
//! Forming `XᵀX` squares the condition number: an eigenvalue of `XᵀX` is only
//! known to about `eps λ_max`, so a singular value of `X` below about
//! `sqrt(eps) σ_max ≈ 1.5e-8 σ_max` cannot be told from rounding noise. The
//! default `rcond` is therefore `1e-7` (relative to `σ_max` of `X`), and values
//! below `1.5e-8` are rejected. This differs from `numpy.linalg.lstsq`, whose
//! default cut is `eps · max(n, d) ≈ 1.1e-12` at `n = 5000` and works on `X`
//! directly (SVD), so it can keep directions with `1e-12 < σ/σ_max < 1e-7` that
//! this estimator drops. For cable data (rank ~4 plus measurement noise far
//! above `1e-7 σ_max`) the two agree to rounding.
//!
//! # Drift
//! The running statistics accumulate rounding error. They are rebuilt from the
//! raw window (blocked products, `O(n d²)`) at a refit when at least
//! `recompute_every` observes have happened since the last rebuild, and whenever
//! they are found out of step with the window (a different sample count or push
//! count, e.g. samples pushed without [`record`](crate::record)), non-finite, or
//! when the window's content has shrunk below `1e-4` of its peak since the last
//! rebuild (downdates then leave rounding residue of the old magnitude that
//! would dominate the new data). Between rebuilds the eigenvalue cut is also
//! raised to the statistics' rounding floor, `eps sqrt(1 + K) · peak Σ||dc||²`
//! after `K` updates, so that residue is never counted as rank.
//!
//! # Report
//! In the [`FitReport`](crate::FitReport), `rank` and `condition_number` are
//! those of `X` (kept singular values; the condition number estimated on the
//! certified route, see above), and `residual_rms` is the RMS over the window
//! of `||dr - G dc||` (unscaled, mixed mm and rad), computed from the
//! statistics (absolute accuracy about `eps · Σ||dr||²`).

use faer::Mat;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{JacobianError, check_samples, check_window};
use crate::estimator::{DofScales, Estimator, FitReport};
use crate::linalg::{
    Lanczos, SymEig, dot, gram_condition, gram_rank_floor, llt_solve_in_place, sym_lower_matvec,
};
use crate::moments::Moments;
use crate::params::{check_at_least, check_dims, check_f64, check_rcond, resolve_scales};
use crate::window::{Sample, SampleWindow};

/// Relative step change at which the Lanczos estimate of `λ_max(XᵀX)` stops
/// (it also sets the ridge `ρ = ridge λ_max` on the certified route).
const LANCZOS_TOL_MAX: f64 = 1e-12;
/// The same for `λ_min(XᵀX)` (the certified route's condition number).
const LANCZOS_TOL_MIN: f64 = 1e-4;

/// Configuration of [`InverseLeastSquares`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InverseLsConfig {
    /// Singular values of `X = dC` at or below `rcond · σ_max` are treated as zero
    /// (the minimum-norm cut). Default `1e-7`; must be in `[1.5e-8, 1)` (see the
    /// module docs for why the floor is `sqrt(eps)`).
    pub rcond: f64,
    /// Ridge damping, relative: `ρ = ridge · σ_max²` is added to every kept
    /// eigenvalue of `XᵀX`. Default `0` (pure minimum-norm least squares);
    /// must be finite and `>= 0`.
    pub ridge: f64,
    /// Fewest samples a refit accepts. Default `1` (the minimum-norm solution
    /// exists for any non-zero data); must be at least 1.
    pub min_samples: usize,
    /// Rebuild the statistics from the raw window at a refit once this many
    /// observes have happened since the last rebuild. Default `10_000`; must be
    /// at least 1.
    pub recompute_every: u64,
    /// Per-DOF scales of `dr`; `None` means unit scales (the thesis).
    pub scales: Option<DofScales>,
    /// Try the certified full-rank route first (see the module docs): a
    /// Cholesky factorisation proves that no direction is cut, without the
    /// spectrum, and the condition number is then a Lanczos estimate. Default
    /// `true`; `false` always computes the eigenvalues of `XᵀX` (slower, with
    /// the exact condition number). The model is the same either way.
    pub certify: bool,
}

impl Default for InverseLsConfig {
    fn default() -> Self {
        Self {
            rcond: 1e-7,
            ridge: 0.0,
            min_samples: 1,
            recompute_every: 10_000,
            scales: None,
            certify: true,
        }
    }
}

impl InverseLsConfig {
    /// Checks every field against its rule for `m` DOF.
    ///
    /// # Errors
    /// [`JacobianError::InvalidParameter`] or, for the scales,
    /// [`JacobianError::DimensionMismatch`].
    pub fn validate(&self, m: usize) -> Result<(), JacobianError> {
        check_rcond("rcond", self.rcond)?;
        check_f64("ridge", self.ridge, |v| v >= 0.0, "must be finite and >= 0")?;
        check_at_least(
            "min_samples",
            self.min_samples as u64,
            1,
            "must be at least 1",
        )?;
        check_at_least(
            "recompute_every",
            self.recompute_every,
            1,
            "must be at least 1",
        )?;
        resolve_scales(&self.scales, m)?;
        Ok(())
    }
}

/// How [`InverseLeastSquares`] computed its last successful refit (see the
/// module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum InverseLsRoute {
    /// Certified full rank: a Cholesky factorisation of `XᵀX` shifted by an
    /// upper bound of the cut proved that every eigenvalue is kept; Cholesky
    /// solve; the condition number is a Lanczos estimate.
    Certified,
    /// The eigenvalues of `XᵀX` showed that every direction is kept: Cholesky
    /// solve, exact condition number.
    Eigenvalues,
    /// Directions were cut (or the Cholesky solve failed): the
    /// eigendecomposition over the kept directions.
    Eigendecomposition,
}

/// The minimum-norm least-squares inverse model `Gᵀ = X⁺ Y` (eq. 2.10), refitted
/// in time independent of the window size from incremental statistics.
///
/// ```
/// use dlo_jacobian::{Estimator, InverseLeastSquares, InverseLsConfig, SampleWindow, record};
/// let (m, d) = (2, 6);
/// let mut window = SampleWindow::new(m, d, 100)?;
/// let mut est = InverseLeastSquares::new(m, d, InverseLsConfig::default())?;
/// // dc = A dr with A = [I; I; I] (d x m).
/// for k in 0..20 {
///     let dr = [(k as f64).sin(), (k as f64 * 0.7).cos()];
///     let dc = [dr[0], dr[1], dr[0], dr[1], dr[0], dr[1]];
///     record(&mut window, &mut est, &dr, &dc)?;
/// }
/// let report = est.refit(&window)?;
/// assert_eq!(report.rank, 2);
/// let g = est.inverse().unwrap();
/// // The minimum-norm inverse of [I; I; I] is [I, I, I] / 3.
/// assert!((g[(0, 0)] - 1.0 / 3.0).abs() < 1e-12 && g[(0, 1)].abs() < 1e-12);
/// # Ok::<(), dlo_jacobian::JacobianError>(())
/// ```
#[derive(Debug)]
pub struct InverseLeastSquares {
    m: usize,
    d: usize,
    config: InverseLsConfig,
    scales: Vec<f64>,
    moments: Moments,
    /// `d x d` scratch for the unpacked Gram matrix and rebuilds.
    gram: Mat<f64>,
    /// `d x d` scratch for the certificate's Cholesky factor.
    factor: Mat<f64>,
    /// `1 / L_jj` of that factor.
    inv_diag: Vec<f64>,
    eig: SymEig,
    lanczos: Lanczos,
    g: Option<DMatrix<f64>>,
    route: Option<InverseLsRoute>,
}

impl InverseLeastSquares {
    /// The most cable coordinates `d` (512 tracking points): the estimator keeps
    /// `d x d` matrices (the Gram matrix `XᵀX`, its factor, the eigen-solver's work
    /// space), 3 d² `f64` in all (57 MB here), and a refit costs O(d³).
    pub const MAX_D: usize = 1536;

    /// A new estimator for `m` gripper DOF and `d` cable coordinates.
    ///
    /// # Errors
    /// A zero dimension, `d` above [`Self::MAX_D`] ([`JacobianError::TooLarge`]) or a
    /// config field that breaks its rule.
    pub fn new(m: usize, d: usize, config: InverseLsConfig) -> Result<Self, JacobianError> {
        check_dims(m, d)?;
        if d > Self::MAX_D {
            return Err(JacobianError::TooLarge {
                field: "d",
                value: d,
                limit: Self::MAX_D,
                cost: format!(
                    "the inverse model keeps three d x d matrices ({}) and a refit costs \
                     O(d^3); use a forward estimator for more tracking points",
                    crate::window::bytes_text(d.saturating_mul(d).saturating_mul(24))
                ),
            });
        }
        config.validate(m)?;
        let scales = resolve_scales(&config.scales, m)?;
        Ok(Self {
            m,
            d,
            config,
            scales,
            moments: Moments::new(m, d, true),
            gram: Mat::zeros(d, d),
            factor: Mat::zeros(d, d),
            inv_diag: vec![0.0; d],
            eig: SymEig::new(d),
            lanczos: Lanczos::new(d),
            g: None,
            route: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &InverseLsConfig {
        &self.config
    }

    /// How the last successful refit was computed; `None` before the first one
    /// (and after [`reset`](Estimator::reset)).
    pub fn last_route(&self) -> Option<InverseLsRoute> {
        self.route
    }

    /// Rebuilds the sufficient statistics from the raw samples in `window`.
    ///
    /// # Errors
    /// A dimension mismatch between the window and the estimator.
    pub fn rebuild_statistics(&mut self, window: &SampleWindow) -> Result<(), JacobianError> {
        check_window(window, self.m, self.d)?;
        self.moments.rebuild(window, Some(&mut self.gram));
        Ok(())
    }

    /// How far the running statistics have drifted from a from-scratch recompute
    /// on `window`: the largest absolute entry difference divided by the largest
    /// absolute entry, maximised over `XᵀX`, `XᵀY`, `YᵀY` and `Σ||dc||²`.
    /// Leaves the estimator unchanged.
    ///
    /// # Errors
    /// A dimension mismatch, or [`JacobianError::InvalidParameter`] if the
    /// statistics do not describe the window's samples at all (out of step).
    pub fn statistics_drift(&self, window: &SampleWindow) -> Result<f64, JacobianError> {
        check_window(window, self.m, self.d)?;
        if !self.moments.in_step_with(window) {
            return Err(JacobianError::InvalidParameter {
                field: "window",
                value: format!("{} samples, {} pushes", window.len(), window.pushes()),
                rule: "must be the window this estimator observed",
            });
        }
        let mut fresh = Moments::new(self.m, self.d, true);
        let mut scratch = Mat::zeros(self.d, self.d);
        fresh.rebuild(window, Some(&mut scratch));
        let mut running = self.moments.clone();
        running.flush();
        Ok(running.relative_difference(&fresh))
    }
}

impl InverseLeastSquares {
    /// `(first kept, rank, condition)` of the spectrum in `self.eig` after the
    /// rcond cut (and the statistics' floor); an error if nothing is kept.
    fn kept_directions(&self) -> Result<(usize, usize, f64), JacobianError> {
        let (first, rank, condition) =
            gram_rank_floor(&self.eig, self.config.rcond, self.moments.floor_xx());
        if rank == 0 {
            return Err(JacobianError::RankDeficient {
                rank: 0,
                required: 1,
                condition: gram_condition(&self.eig),
            });
        }
        Ok((first, rank, condition))
    }

    /// The full-rank route: `G_sᵀ = (XᵀX + ρ I)⁻¹ XᵀY_s` by Cholesky (of the
    /// lower triangle in `self.gram`, clobbered), `ρ = ridge · lmax`. `Ok(None)`
    /// if the factorisation finds the matrix not positive definite.
    fn refit_full_rank(
        &mut self,
        lmax: f64,
        condition: f64,
        recomputed: bool,
    ) -> Result<Option<FitReport>, JacobianError> {
        let (m, d) = (self.m, self.d);
        let s = &self.scales;
        let rho = self.config.ridge * lmax;
        for j in 0..d {
            self.gram[(j, j)] += rho;
        }
        let xty = &self.moments.xty;
        let mut z = Mat::<f64>::zeros(d, m);
        for k in 0..m {
            for (dst, src) in z
                .col_as_slice_mut(k)
                .iter_mut()
                .zip(&xty[k * d..(k + 1) * d])
            {
                *dst = src / s[k];
            }
        }
        if self.eig.cholesky_solve(&mut self.gram, &mut z).is_none() {
            return Ok(None);
        }
        // RSS = Σ_k (yty_kk - s_k² (<Z_k, b_k> + ρ ||Z_k||²)), b_k = XᵀY_s[:, k],
        // using XᵀX Z = B - ρ Z at the solution.
        let mut rss = 0.0;
        let mut rows = vec![0.0; m * d];
        for k in 0..m {
            let zk = z.col_as_slice(k);
            let bk = &xty[k * d..(k + 1) * d];
            let fit = dot(zk, bk) / s[k] + rho * dot(zk, zk);
            rss += self.moments.yty[k * m + k] - s[k] * s[k] * fit;
            for (dst, v) in rows[k * d..(k + 1) * d].iter_mut().zip(zk) {
                *dst = s[k] * v;
            }
        }
        let n = self.moments.n;
        let residual_rms = (rss.max(0.0) / n as f64).sqrt();
        if rows.iter().any(|v| !v.is_finite()) || !residual_rms.is_finite() {
            return Ok(None);
        }
        self.g = Some(DMatrix::from_row_slice(m, d, &rows));
        tracing::debug!(
            n,
            rank = d,
            condition,
            residual_rms,
            recomputed,
            "inverse-ls refit (full rank, Cholesky)"
        );
        Ok(Some(FitReport {
            samples: n,
            rank: d,
            condition_number: condition,
            residual_rms,
            recomputed_statistics: recomputed,
        }))
    }
}

impl InverseLeastSquares {
    /// The certified full-rank route (see the module docs). `Ok(None)` when the
    /// certificate fails or is inconclusive: the caller falls back to the
    /// eigenvalues. Reads the lower triangle of `self.gram`, which the final
    /// Cholesky solve clobbers (the caller re-unpacks it before falling back).
    fn refit_certified(&mut self, recomputed: bool) -> Result<Option<FitReport>, JacobianError> {
        let d = self.d;
        // A rigorous upper bound of λ_max: min(trace, Frobenius norm), inflated
        // by the rounding of the sums. The Frobenius sum is scaled by the
        // largest diagonal entry (which bounds every entry of a positive
        // semi-definite matrix, the only kind the certificate can pass), so it
        // cannot underflow or overflow.
        let mut trace = 0.0;
        let mut dmax = 0.0f64;
        for j in 0..d {
            let v = self.gram[(j, j)];
            trace += v;
            dmax = dmax.max(v);
        }
        if !(trace > 0.0 && trace.is_finite()) {
            return Ok(None);
        }
        let inv = 1.0 / dmax;
        let mut frob2 = 0.0;
        for j in 0..d {
            let col = &self.gram.col_as_slice(j)[j..];
            let mut off = 0.0;
            for v in &col[1..] {
                let t = v * inv;
                off = t.mul_add(t, off);
            }
            let t = col[0] * inv;
            frob2 += t.mul_add(t, 2.0 * off);
        }
        let slack = 1.0 + 4.0 * (d as f64 + 2.0) * f64::EPSILON;
        let upper = trace.min(dmax * frob2.sqrt()) * slack;
        if !upper.is_finite() {
            return Ok(None);
        }
        // The eigen route's cut is rcond² λ_max raised to the rounding floor;
        // with the bound in place of λ_max it can only be larger.
        let cut = (self.config.rcond * self.config.rcond * upper).max(self.moments.floor_xx());
        // A floating-point Cholesky of A - c I that runs to completion shows A
        // positive definite once c >= γ_{d+1} / (1 - γ_{d+1}) tr(A) (Rump 2006,
        // γ_k = k u / (1 - k u), u = eps / 2, plus an underflow term that is
        // negligible here); 2 (d + 1) eps tr(A) is four times that and also
        // covers the rounding of the shift itself. So success shows
        // λ_min(XᵀX) > cut: no direction is cut. (Success also shows XᵀX
        // positive definite, which the trace bound above assumed.)
        let margin = 2.0 * (d as f64 + 1.0) * f64::EPSILON * trace;
        if margin < 1e3 * f64::MIN_POSITIVE {
            // Subnormal territory, where the error bound has an absolute term:
            // leave it to the eigenvalues.
            return Ok(None);
        }
        let shift = cut + margin;
        for j in 0..d {
            let (src, dst) = (self.gram.col_as_slice(j), self.factor.col_as_slice_mut(j));
            dst[j..].copy_from_slice(&src[j..]);
            dst[j] -= shift;
        }
        if self.eig.cholesky_factor(&mut self.factor).is_none() {
            return Ok(None);
        }
        // The report's condition number: λ_max of XᵀX and λ_max of
        // (XᵀX - shift I)⁻¹ = 1 / (λ_min - shift), both by Lanczos.
        let gram = &self.gram;
        let Some(lmax) = self
            .lanczos
            .largest(LANCZOS_TOL_MAX, |x, y| sym_lower_matvec(gram, x, y))
        else {
            return Ok(None);
        };
        for (j, r) in self.inv_diag.iter_mut().enumerate() {
            *r = 1.0 / self.factor[(j, j)];
        }
        let (factor, inv_diag) = (&self.factor, &self.inv_diag);
        let Some(mu) = self.lanczos.largest(LANCZOS_TOL_MIN, |x, y| {
            y.copy_from_slice(x);
            llt_solve_in_place(factor, inv_diag, y);
        }) else {
            return Ok(None);
        };
        let lmin = shift + 1.0 / mu;
        let condition = (lmax / lmin).sqrt().max(1.0);
        if !condition.is_finite() {
            return Ok(None);
        }
        self.refit_full_rank(lmax, condition, recomputed)
    }
}

impl Estimator for InverseLeastSquares {
    fn name(&self) -> &'static str {
        "inverse-ls"
    }

    fn dims(&self) -> (usize, usize) {
        (self.m, self.d)
    }

    fn observe(
        &mut self,
        pushed: Sample<'_>,
        evicted: Option<Sample<'_>>,
    ) -> Result<(), JacobianError> {
        check_samples(pushed, evicted, self.m, self.d)?;
        self.moments.update(pushed, evicted);
        Ok(())
    }

    fn refit(&mut self, window: &SampleWindow) -> Result<FitReport, JacobianError> {
        check_window(window, self.m, self.d)?;
        let (m, d) = (self.m, self.d);
        self.moments.flush();
        let recomputed = self.moments.prepare(
            window,
            self.config.recompute_every,
            Some(&mut self.gram),
            "inverse least squares: statistics",
            self.config.min_samples,
        )?;
        let n = self.moments.n;
        let xtx = self.moments.xtx.as_ref().expect("built with XᵀX");
        xtx.unpack_lower(&mut self.gram);
        if self.config.certify {
            if let Some(report) = self.refit_certified(recomputed)? {
                self.route = Some(InverseLsRoute::Certified);
                return Ok(report);
            }
            // Not certified (a direction may be cut, or is too close to the
            // cut to tell without the spectrum): the eigen route below.
            let xtx = self.moments.xtx.as_ref().expect("built with XᵀX");
            xtx.unpack_lower(&mut self.gram);
        }
        // Eigenvalues: they give the rank, the condition number and the route.
        // With every direction kept the minimum-norm solution is the unique one
        // and a Cholesky solve of the (ridged) normal equations gives it at a
        // fraction of the cost of the eigenvectors; otherwise the truncated
        // eigen-solve below.
        self.eig.compute_values(
            self.gram.as_ref(),
            "inverse least squares: eigenvalues of XᵀX",
        )?;
        let (_, rank, condition) = self.kept_directions()?;
        if rank == d {
            let lmax = self.eig.value(d - 1);
            if let Some(report) = self.refit_full_rank(lmax, condition, recomputed)? {
                self.route = Some(InverseLsRoute::Eigenvalues);
                return Ok(report);
            }
            // Not positive definite after all (rounding at the rcond edge).
            let xtx = self.moments.xtx.as_ref().expect("built with XᵀX");
            xtx.unpack_lower(&mut self.gram);
        }
        self.eig
            .compute(self.gram.as_ref(), "inverse least squares: eigen of XᵀX")?;
        let (first, rank, condition) = self.kept_directions()?;
        let lmax = self.eig.value(d - 1);
        let rho = self.config.ridge * lmax;
        let s = &self.scales;
        // B = U_rᵀ XᵀY_s and C = diag(1/(λ + ρ)) B, both r x m (row-major).
        let mut b = vec![0.0; rank * m];
        let mut c = vec![0.0; rank * m];
        let xty = &self.moments.xty;
        for (ii, i) in (first..d).enumerate() {
            let u = self.eig.vectors.col_as_slice(i);
            let inv = 1.0 / (self.eig.value(i) + rho);
            for k in 0..m {
                let v = dot(u, &xty[k * d..(k + 1) * d]) / s[k];
                b[ii * m + k] = v;
                c[ii * m + k] = v * inv;
            }
        }
        // G[k, :] = s_k Σ_i C[i, k] u_iᵀ.
        let mut rows = vec![0.0; m * d];
        for (ii, i) in (first..d).enumerate() {
            let u = self.eig.vectors.col_as_slice(i);
            for k in 0..m {
                crate::linalg::axpy(&mut rows[k * d..(k + 1) * d], c[ii * m + k] * s[k], u);
            }
        }
        // Residual from the statistics:
        // ||E||² = Σ_k (yty_kk - s_k² (2 Σ_i C_ik B_ik - Σ_i λ_i C_ik²)).
        let mut rss = 0.0;
        for k in 0..m {
            let mut fit = 0.0;
            for (ii, i) in (first..d).enumerate() {
                let (bv, cv) = (b[ii * m + k], c[ii * m + k]);
                fit += 2.0 * cv * bv - self.eig.value(i) * cv * cv;
            }
            rss += self.moments.yty[k * m + k] - s[k] * s[k] * fit;
        }
        let residual_rms = (rss.max(0.0) / n as f64).sqrt();
        if rows.iter().any(|v| !v.is_finite()) || !residual_rms.is_finite() {
            return Err(JacobianError::Numerical {
                stage: "inverse least squares",
                detail: "non-finite inverse model".into(),
            });
        }
        let g = DMatrix::from_row_slice(m, d, &rows);
        self.g = Some(g);
        self.route = Some(InverseLsRoute::Eigendecomposition);
        tracing::debug!(
            n,
            rank,
            condition,
            residual_rms,
            recomputed,
            "inverse-ls refit"
        );
        Ok(FitReport {
            samples: n,
            rank,
            condition_number: condition,
            residual_rms,
            recomputed_statistics: recomputed,
        })
    }

    fn inverse(&self) -> Option<&DMatrix<f64>> {
        self.g.as_ref()
    }

    fn reset(&mut self) {
        self.moments.reset();
        self.g = None;
        self.route = None;
    }
}
