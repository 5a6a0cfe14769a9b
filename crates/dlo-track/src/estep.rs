//! CPD's E-step over the truncated candidate lists: each point's posterior over
//! the nodes near it and the uniform outlier component, summed into the per-node
//! statistics the M-step needs (`P1`, `P X`) and the variance estimate.

use nalgebra::Vector3;

use crate::candidates::Candidates;
use crate::fastexp::exp_neg;

/// The sums of one E-step.
#[derive(Debug, Clone, Default)]
pub(crate) struct Posteriors {
    /// `P1_n = Σ_m P(n | x_m)`.
    pub(crate) p1: Vec<f64>,
    /// `(P X)_n = Σ_m P(n | x_m) x_m`.
    pub(crate) px: Vec<Vector3<f64>>,
    /// `N_P = Σ P1`: the points explained by the chain.
    pub(crate) inliers: f64,
    /// `Σ_{m,n} P(n | x_m) |x_m − c_n|²`, for `σ² = sum_d2 / (3 N_P)`.
    pub(crate) sum_d2: f64,
    /// One point's Gaussian weights, per candidate.
    weights: Vec<f64>,
}

/// The E-step's inputs besides the points and candidates.
pub(crate) struct Mixture<'a> {
    /// The centroids (nodes plus the surface offset).
    pub(crate) centroids: &'a [Vector3<f64>],
    /// Current variance, m².
    pub(crate) sigma2: f64,
    /// Cut-off distance, metres: farther candidates get no weight.
    pub(crate) cutoff: f64,
    /// CPD's outlier weight `w`.
    pub(crate) outlier_weight: f64,
}

impl Mixture<'_> {
    /// CPD's outlier term `(2πσ²)^{3/2} · w/(1−w) · N/M` in the units of the
    /// unnormalised Gaussian weights.
    fn outlier_term(&self, points: usize) -> f64 {
        let w = self.outlier_weight;
        (2.0 * std::f64::consts::PI * self.sigma2).powf(1.5) * w / (1.0 - w)
            * self.centroids.len() as f64
            / points.max(1) as f64
    }
}

impl Posteriors {
    /// Runs the E-step of `mix` over `points` with their candidate lists `cand`.
    pub(crate) fn compute(
        &mut self,
        mix: &Mixture<'_>,
        points: &[Vector3<f64>],
        cand: &Candidates,
    ) {
        let n = mix.centroids.len();
        self.p1.clear();
        self.p1.resize(n, 0.0);
        self.px.clear();
        self.px.resize(n, Vector3::zeros());
        self.weights.resize(cand.nodes.len(), 0.0);
        self.inliers = 0.0;
        self.sum_d2 = 0.0;
        let c_out = mix.outlier_term(points.len());
        let cut2 = mix.cutoff * mix.cutoff;
        let inv2s2 = 0.5 / mix.sigma2;
        for (m, x) in points.iter().enumerate() {
            let range = cand.offsets[m] as usize..cand.offsets[m + 1] as usize;
            let nodes = &cand.nodes[range.clone()];
            let weights = &mut self.weights[range];
            let (mut sum, mut sum_wd2) = (0.0, 0.0);
            for (w, &i) in weights.iter_mut().zip(nodes) {
                let d2 = (x - mix.centroids[i as usize]).norm_squared();
                *w = if d2 <= cut2 {
                    exp_neg(d2 * inv2s2)
                } else {
                    0.0
                };
                sum += *w;
                sum_wd2 += *w * d2;
            }
            if !(sum > 0.0) {
                continue;
            }
            let inv = 1.0 / (sum + c_out);
            for (&w, &i) in weights.iter().zip(nodes) {
                let p = w * inv;
                self.p1[i as usize] += p;
                self.px[i as usize] += x * p;
            }
            self.inliers += sum * inv;
            self.sum_d2 += sum_wd2 * inv;
        }
    }
}
