//! The forward Jacobian `A` (`dc = A dr`) as the estimators share it: its
//! least-squares fit from the window's [`Moments`](crate::moments::Moments),
//! the damped pseudo-inverse that turns it into an inverse model `G`, and its
//! residual over a window.

use faer::Mat;
use nalgebra::DMatrix;

use crate::error::JacobianError;
use crate::linalg::{SymEig, axpy, dot, gram_condition, gram_rank, gram_rank_floor};
use crate::window::SampleWindow;

/// Solves the forward least-squares problem from `YᵀY` and `XᵀY` (unscaled, as in
/// [`Moments`](crate::moments::Moments)) in scaled coordinates `y_s = y ./ s`, and
/// writes the unscaled forward Jacobian `A = A_s diag(1/s)` (`d x m`) into `a_out`.
///
/// `A_sᵀ = (Y_sᵀY_s)⁻¹ Y_sᵀX`. The data must determine every column: the rank of
/// `Y_s` (singular values above `rcond σ_max`) must be `m`, unless a `previous`
/// model is given, which then keeps the directions the data leave undetermined:
/// `A_s = (XᵀY_s) V_k Λ_k⁻¹ V_kᵀ + A_prev,s V_u V_uᵀ` (`V_k` the eigenvectors of
/// `Y_sᵀY_s` kept, `V_u` the others). Returns `(rank, condition of Y_s, residual sum
/// of squares ||X - Y Aᵀ||²)`; `xx` is `Σ||x||²`.
pub(crate) fn forward_from_moments(
    yty: &[f64],
    xty: &[f64],
    xx: f64,
    scales: &[f64],
    rcond: f64,
    floor_yy: f64,
    previous: Option<&DMatrix<f64>>,
    eig: &mut SymEig,
    a_out: &mut DMatrix<f64>,
) -> Result<(usize, f64, f64), JacobianError> {
    let m = scales.len();
    let mut g = Mat::<f64>::zeros(m, m);
    for k in 0..m {
        for l in 0..m {
            g[(k, l)] = yty[k * m + l] / (scales[k] * scales[l]);
        }
    }
    eig.compute(g.as_ref(), "forward least squares: eigen of YᵀY")?;
    // The floor is in unscaled units; the smallest scale bounds it in scaled ones.
    let smin = scales.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let (first, rank, cond) = gram_rank_floor(eig, rcond, floor_yy / (smin * smin));
    let a = match previous {
        _ if rank == m => jacobian_from_inverse(&gram_inverse(eig, 0), xty, scales),
        Some(prev) if rank > 0 && prev.shape() == (xty.len() / m, m) => {
            let mut a = jacobian_from_inverse(&gram_inverse(eig, first), xty, scales);
            add_unexcited(&mut a, prev, eig, first, scales);
            a
        }
        _ => {
            return Err(JacobianError::RankDeficient {
                rank,
                required: m,
                condition: gram_condition(eig),
            });
        }
    };
    let rss = rss_from_moments(a.as_slice(), yty, xty, xx, m);
    if a.as_slice().iter().any(|v| !v.is_finite()) {
        return Err(JacobianError::Numerical {
            stage: "forward least squares",
            detail: "non-finite Jacobian".into(),
        });
    }
    a_out.as_mut_slice().copy_from_slice(a.as_slice());
    Ok((rank, cond, rss.max(0.0)))
}

/// `V_k diag(1/λ_k) V_kᵀ` over the eigenvalues from index `first` on (ascending; all
/// of them for `first = 0`: `(Y_sᵀY_s)⁻¹`) of the decomposition in `eig`, row-major
/// `m x m`.
fn gram_inverse(eig: &SymEig, first: usize) -> Vec<f64> {
    let m = eig.n();
    let v = &eig.vectors;
    let mut inv = vec![0.0; m * m];
    for k in 0..m {
        for l in 0..m {
            let mut s = 0.0;
            for i in first..m {
                s += v[(k, i)] * v[(l, i)] / eig.value(i);
            }
            inv[k * m + l] = s;
        }
    }
    inv
}

/// Adds to the unscaled `a` the previous model's part in the directions the data
/// leave undetermined (eigenvectors `0..first` of `eig`, in scaled coordinates):
/// `A_s += A_prev,s V_u V_uᵀ`, with `A_s = A diag(s)`.
fn add_unexcited(
    a: &mut DMatrix<f64>,
    prev: &DMatrix<f64>,
    eig: &SymEig,
    first: usize,
    scales: &[f64],
) {
    let (d, m) = a.shape();
    let v = &eig.vectors;
    for k in 0..m {
        for l in 0..m {
            let p: f64 = (0..first).map(|i| v[(l, i)] * v[(k, i)]).sum();
            if p == 0.0 {
                continue;
            }
            let c = p * scales[l] / scales[k];
            let col = &prev.as_slice()[l * d..(l + 1) * d];
            axpy(&mut a.as_mut_slice()[k * d..(k + 1) * d], c, col);
        }
    }
}

/// The unscaled `A` (`d x m`) from `inv = (Y_sᵀY_s)⁻¹` and `XᵀY`:
/// `A_s[:, k] = Σ_l inv[k, l] (XᵀY_s)[:, l]`, then `A[:, k] = A_s[:, k] / s_k`.
fn jacobian_from_inverse(inv: &[f64], xty: &[f64], scales: &[f64]) -> DMatrix<f64> {
    let m = scales.len();
    let d = xty.len() / m;
    let mut a = DMatrix::<f64>::zeros(d, m);
    for k in 0..m {
        let col = &mut a.as_mut_slice()[k * d..(k + 1) * d];
        for l in 0..m {
            let c = inv[k * m + l] / (scales[l] * scales[k]);
            axpy(col, c, &xty[l * d..(l + 1) * d]);
        }
    }
    a
}

/// `||X - Y Aᵀ||²` from the moments, for `a` the column-major `d x m` Jacobian.
fn rss_from_moments(a: &[f64], yty: &[f64], xty: &[f64], xx: f64, m: usize) -> f64 {
    let d = xty.len() / m;
    // RSS = Σx² - 2 <A, XᵀY> + <AᵀA ... > = xx - 2 tr(Aᵀ XᵀY) + tr(Aᵀ... YᵀY) in unscaled terms:
    // ||X - Y Aᵀ||² = xx - 2 Σ_k <A[:,k], xty[:,k]> + Σ_{k,l} yty[k,l] <A[:,k], A[:,l]>.
    let mut rss = xx;
    for k in 0..m {
        let ak = &a[k * d..(k + 1) * d];
        rss -= 2.0 * dot(ak, &xty[k * d..(k + 1) * d]);
        for l in 0..m {
            rss += yty[k * m + l] * dot(ak, &a[l * d..(l + 1) * d]);
        }
    }
    rss
}

/// The damped pseudo-inverse of a forward Jacobian, in scaled coordinates:
/// `G_s = (A_sᵀA_s + μ² I)⁻¹ A_sᵀ` with `A_s = A diag(s)` and `μ = damping σ_max(A_s)`;
/// singular directions with `σ_i ≤ rcond σ_max` are dropped. Writes
/// `G = diag(s) G_s` (`m x d`) into `g_out` and returns `(rank, condition)` of
/// `A_s` (kept singular values).
///
/// # Errors
/// [`JacobianError::RankDeficient`] if `A` is zero (nothing to invert).
pub(crate) fn damped_inverse(
    a: &DMatrix<f64>,
    scales: &[f64],
    damping: f64,
    rcond: f64,
    eig: &mut SymEig,
    g_out: &mut DMatrix<f64>,
) -> Result<(usize, f64), JacobianError> {
    let (d, m) = a.shape();
    let sl = a.as_slice();
    let ata = scaled_gram(sl, d, scales);
    eig.compute(ata.as_ref(), "damped pseudo-inverse: eigen of AᵀA")?;
    let (first, rank, cond) = gram_rank(eig, rcond);
    if rank == 0 {
        return Err(JacobianError::RankDeficient {
            rank: 0,
            required: 1,
            condition: f64::INFINITY,
        });
    }
    let smax2 = eig.value(m - 1);
    let mu2 = damping * damping * smax2;
    // M = W diag(1/(σ²+μ²)) Wᵀ over kept directions (m x m), then
    // G_s = M A_sᵀ, i.e. G[k, :] = s_k Σ_l M[k,l] s_l A[:, l]ᵀ.
    let w = &eig.vectors;
    let mut row = vec![0.0; d];
    let (gd, gm) = g_out.shape();
    debug_assert_eq!((gd, gm), (m, d));
    let mut staged = vec![0.0; m * d];
    for k in 0..m {
        row.iter_mut().for_each(|v| *v = 0.0);
        for l in 0..m {
            let mut mkl = 0.0;
            for i in first..m {
                mkl += w[(k, i)] * w[(l, i)] / (eig.value(i) + mu2);
            }
            axpy(
                &mut row,
                mkl * scales[k] * scales[l],
                &sl[l * d..(l + 1) * d],
            );
        }
        if row.iter().any(|v| !v.is_finite()) {
            return Err(JacobianError::Numerical {
                stage: "damped pseudo-inverse",
                detail: "non-finite inverse model".into(),
            });
        }
        staged[k * d..(k + 1) * d].copy_from_slice(&row);
    }
    // Column-major m x d: entry (k, j) at j m + k.
    let g = g_out.as_mut_slice();
    for (j, col) in g.chunks_exact_mut(m).enumerate() {
        for (k, v) in col.iter_mut().enumerate() {
            *v = staged[k * d + j];
        }
    }
    Ok((rank, cond))
}

/// `A_sᵀA_s` (`m x m`, both triangles) for the column-major `d x m` Jacobian
/// `a` and `A_s = A diag(s)`.
fn scaled_gram(a: &[f64], d: usize, scales: &[f64]) -> Mat<f64> {
    let m = scales.len();
    let mut ata = Mat::<f64>::zeros(m, m);
    for k in 0..m {
        for l in 0..=k {
            let v = dot(&a[k * d..(k + 1) * d], &a[l * d..(l + 1) * d]) * scales[k] * scales[l];
            ata[(k, l)] = v;
            ata[(l, k)] = v;
        }
    }
    ata
}

/// Sum over the window of `||dc - A dr||²` (unscaled), streaming the raw samples.
pub(crate) fn forward_rss(a: &DMatrix<f64>, window: &SampleWindow) -> f64 {
    let (d, m) = a.shape();
    let sl = a.as_slice();
    let mut e = vec![0.0; d];
    let mut rss = 0.0;
    for s in window.iter() {
        e.copy_from_slice(s.dc);
        for k in 0..m {
            axpy(&mut e, -s.dr[k], &sl[k * d..(k + 1) * d]);
        }
        rss += dot(&e, &e);
    }
    rss
}

/// The RMS of `||dc - A dr||` over a non-empty window, for a recursive estimator's
/// fit report.
///
/// # Errors
/// [`JacobianError::Numerical`] naming `stage` if it is not finite (sample values
/// overflow).
pub(crate) fn forward_residual_rms(
    a: &DMatrix<f64>,
    window: &SampleWindow,
    stage: &'static str,
) -> Result<f64, JacobianError> {
    let rms = (forward_rss(a, window) / window.len() as f64).sqrt();
    if rms.is_finite() {
        Ok(rms)
    } else {
        Err(JacobianError::Numerical {
            stage,
            detail: "non-finite residual over the window (sample values overflow)".into(),
        })
    }
}
