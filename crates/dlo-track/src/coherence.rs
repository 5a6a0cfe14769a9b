//! CPD's M-step with motion coherence: the displacement field `V = G W` of the
//! chain that best moves the nodes onto their posterior means, regularised by the
//! Gaussian kernel `G` over the chain's arclength.
//!
//! CPD (Myronenko & Song 2010, eq. 18): `(G + λσ² diag(P1)⁻¹) W = diag(P1)⁻¹ P X − Y₀`.
//! With `S = diag(P1)^{1/2}` and `W = S Z` this is the symmetric, positive-definite
//! `(S G S + λσ² I) Z = S⁻¹ (P X − diag(P1) Y₀)`, which stays well-posed when a node
//! gets no points (`P1_n = 0`: hidden nodes have `W_n = 0` and move with the field
//! their visible neighbours impose, TrackDLO's use of coherence under occlusion).
//! The kernel is over geodesic (arclength) distance, as TrackDLO has it, so it is a
//! constant of the chain and is built once.

use nalgebra::Vector3;

use crate::linalg::{cholesky_in_place, cholesky_solve, dot};

/// The kernel and the buffers of the solve, sized once for `n` nodes.
#[derive(Debug, Clone)]
pub(crate) struct Coherence {
    n: usize,
    /// `G_ij = exp(-(s_i - s_j)² / 2β²)`, row-major.
    g: Vec<f64>,
    /// `S G S + μ I`, then its Cholesky factor.
    a: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
    w: Vec<f64>,
}

impl Coherence {
    /// The kernel of a chain with edge lengths `rest`, width `beta` (metres).
    pub(crate) fn new(rest: &[f64], beta: f64) -> Self {
        let n = rest.len() + 1;
        let mut arc = vec![0.0; n];
        for i in 1..n {
            arc[i] = arc[i - 1] + rest[i - 1];
        }
        let mut g = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let d = arc[i] - arc[j];
                g[i * n + j] = (-d * d / (2.0 * beta * beta)).exp();
            }
        }
        Self {
            n,
            g,
            a: vec![0.0; n * n],
            s: vec![0.0; n],
            z: vec![0.0; n],
            w: vec![0.0; n],
        }
    }

    /// The displacement `V` (into `v`) for weights `p1` and right-hand sides
    /// `b_n = (P X)_n − P1_n y₀_n`, with `mu = λσ²`. `false` if the factorisation
    /// failed (not expected: the matrix is positive-definite for `mu > 0`).
    pub(crate) fn solve(
        &mut self,
        p1: &[f64],
        b: &[Vector3<f64>],
        mu: f64,
        v: &mut [Vector3<f64>],
    ) -> bool {
        let n = self.n;
        for i in 0..n {
            self.s[i] = p1[i].max(0.0).sqrt();
        }
        for i in 0..n {
            for j in 0..=i {
                self.a[i * n + j] = self.s[i] * self.g[i * n + j] * self.s[j];
            }
            self.a[i * n + i] += mu;
        }
        if !cholesky_in_place(&mut self.a, n) {
            return false;
        }
        for c in 0..3 {
            for i in 0..n {
                self.z[i] = if self.s[i] > 1e-12 {
                    b[i][c] / self.s[i]
                } else {
                    0.0
                };
            }
            cholesky_solve(&self.a, n, &mut self.z);
            for i in 0..n {
                self.w[i] = self.s[i] * self.z[i];
            }
            for i in 0..n {
                v[i][c] = dot(&self.g[i * n..i * n + n], &self.w);
            }
        }
        v.iter().all(|x| x.iter().all(|c| c.is_finite()))
    }
}
