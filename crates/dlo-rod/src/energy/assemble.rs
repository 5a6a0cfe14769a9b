//! Assembly of the whole rod's gradient and Hessian at the base point: stretching per edge,
//! the bend-twist stencils two at a time scattered into the band, gravity; and the stretch
//! projection that the factorisation uses as a remedy.

use super::{F2, Frame, Lane, Lower8, M3, Model, Parts, State, Stencil, V3};
use crate::band::BandMatrix;

/// Adds the local `[a, b, θa, θb]` gradient of the stencil at node `i` to the global
/// interleaved gradient (`Bᵀ g` with the ±1 map `B`: the stencil DOFs are
/// `[x_{i-1}, θ_{i-1}, x_i, θ_i, x_{i+1}]`, `a = x_i - x_{i-1}`, `b = x_{i+1} - x_i`).
/// `g8` is lane `lane` of a [`Lane`] array (lane 0 of `f64`s).
#[inline]
pub(crate) fn scatter_gradient<T: Lane>(i: usize, g8: &[T; 8], lane: usize, grad: &mut [f64]) {
    let off = 4 * (i - 1);
    let g8: [f64; 8] = std::array::from_fn(|r| g8[r].lane(lane));
    for k in 0..3 {
        grad[off + k] -= g8[k];
        grad[off + 4 + k] += g8[k] - g8[3 + k];
        grad[off + 8 + k] += g8[3 + k];
    }
    grad[off + 3] += g8[6];
    grad[off + 7] += g8[7];
}

/// Adds the local Hessian of the stencil at node `i` to the band Hessian (`Bᵀ H B`, see
/// [`scatter_gradient`]), read from lane `lane` of `h8` in place.
#[inline]
pub(crate) fn scatter_hessian<T: Lane>(i: usize, h8: &Lower8<T>, lane: usize, hm: &mut BandMatrix) {
    let off = 4 * (i - 1);
    let h = |r: usize, c: usize| h8.0[r][c].lane(lane);
    let lower = |o: usize| M3::from_fn(|r, c| h8.get(o + r, o + c).lane(lane));
    let haa = lower(0);
    let hba = M3::from_fn(|r, c| h(3 + r, c));
    let hbb = lower(3);
    // Position blocks (stencil DOFs x0 = 0..3, θ0 = 3, x1 = 4..7, θ1 = 7, x2 = 8..11),
    // added straight into the band's lower triangle.
    let x1x0 = hba - haa;
    let x1x1 = haa - hba - hba.transpose() + hbb;
    let x2x1 = hba - hbb;
    // The stencil's 11x11 lower triangle, then added to the band row by row: the entries of
    // a stencil row from its first DOF to the diagonal are contiguous in the band.
    let mut h11 = [[0.0; 11]; 11];
    let mut put = |r: usize, c: usize, v: f64| h11[r][c] += v;
    for r in 0..3 {
        for c in 0..3 {
            if c <= r {
                put(r, c, haa[(r, c)]);
                put(4 + r, 4 + c, x1x1[(r, c)]);
                put(8 + r, 8 + c, hbb[(r, c)]);
            }
            put(4 + r, c, x1x0[(r, c)]);
            put(8 + r, c, -hba[(r, c)]);
            put(8 + r, 4 + c, x2x1[(r, c)]);
        }
    }
    // Twist rows: the (θ, a) and (θ, b) couplings; lower triangle: the twist DOF's row
    // for earlier DOFs, its column for later ones.
    for k in 0..3 {
        let (ha, hb) = (h(6, k), h(6, 3 + k));
        put(3, k, -ha);
        put(4 + k, 3, ha - hb);
        put(8 + k, 3, hb);
        let (ha, hb) = (h(7, k), h(7, 3 + k));
        put(7, k, -ha);
        put(7, 4 + k, ha - hb);
        put(8 + k, 7, hb);
    }
    put(3, 3, h(6, 6));
    put(7, 3, h(7, 6));
    put(7, 7, h(7, 7));
    for (r, row) in h11.iter().enumerate() {
        hm.add_row_tail(off + r, &row[..=r]);
    }
}

/// Stretching energy of edge `j` with gradient and Hessian w.r.t. the edge vector.
#[inline]
fn stretch_local(model: &Model, j: usize, fr: &Frame) -> (f64, V3, M3) {
    let l0 = model.rest_len[j];
    let s = fr.len / l0 - 1.0;
    let e = 0.5 * model.ea * l0 * s * s;
    let g = fr.t * (model.ea * s);
    let tt = fr.t * fr.t.transpose();
    let h = tt * (model.ea / l0) + (M3::identity() - tt) * (model.ea * s / fr.len);
    (e, g, h)
}

/// Adds to `hess` the PSD projection correction of the stretching Hessian: for every compressed
/// edge (`|e| < l0`) the transverse part `EA s / |e| (I - t tᵀ)` is negative; adding
/// `-EA s / |e| (I - t tᵀ)` removes it. Returns whether any edge was compressed.
pub(crate) fn add_stretch_projection(
    model: &Model,
    frames: &[Frame],
    fixed: &[bool],
    hess: &mut BandMatrix,
) -> bool {
    let mut any = false;
    for (j, fr) in frames.iter().enumerate() {
        let l0 = model.rest_len[j];
        let s = fr.len / l0 - 1.0;
        if s >= 0.0 {
            continue;
        }
        any = true;
        let h = (M3::identity() - fr.t * fr.t.transpose()) * (-model.ea * s / fr.len);
        let (p, q) = (4 * j, 4 * j + 4);
        for r in 0..3 {
            for c in 0..3 {
                let v = h[(r, c)];
                let (fp_r, fp_c, fq_r, fq_c) =
                    (fixed[p + r], fixed[p + c], fixed[q + r], fixed[q + c]);
                if c <= r {
                    if !(fp_r || fp_c) {
                        hess.add_lower(p + r, p + c, v);
                    }
                    if !(fq_r || fq_c) {
                        hess.add_lower(q + r, q + c, v);
                    }
                }
                if !(fq_r || fp_c) {
                    hess.add_lower(q + r, p + c, -v);
                }
            }
        }
    }
    any
}

/// Adds the gradient (and Hessian) of the chosen built-in terms at the base point `state`
/// (frames `frames` from [`base_frames`](super::base_frames)) into `grad` (length `4N - 1`, interleaved DOFs) and
/// `hess`; returns the energy (gravity relative to `state`, i.e. zero).
pub(crate) fn assemble(
    model: &Model,
    parts: Parts,
    state: &State,
    frames: &[Frame],
    grad: &mut [f64],
    mut hess: Option<&mut BandMatrix>,
) -> f64 {
    let ne = state.theta.len();
    let mut e_total = 0.0;
    if parts.stretch {
        for j in 0..ne {
            let (e, g, h) = stretch_local(model, j, &frames[j]);
            e_total += e;
            let (p, q) = (4 * j, 4 * j + 4);
            for k in 0..3 {
                grad[p + k] -= g[k];
                grad[q + k] += g[k];
            }
            if let Some(hm) = hess.as_deref_mut() {
                for r in 0..3 {
                    for c in 0..3 {
                        let v = h[(r, c)];
                        if c <= r {
                            hm.add_lower(p + r, p + c, v);
                            hm.add_lower(q + r, q + c, v);
                        }
                        hm.add_lower(q + r, p + c, -v);
                    }
                }
            }
        }
    }
    if parts.bend || parts.twist {
        let stencil = |i: usize| Stencil {
            model,
            i,
            fa: &frames[i - 1],
            fb: &frames[i],
            theta: [state.theta[i - 1], state.theta[i]],
            mu: state.twist[i],
            bend: parts.bend,
            twist: parts.twist,
        };
        if let Some(hm) = hess {
            // Two stencils at a time (one per SIMD lane), scattered in order; an odd last
            // one alone.
            let (mut g8, mut h8) = ([F2::default(); 8], Lower8::default());
            for i in (1..ne).step_by(2) {
                if i + 1 < ne {
                    let e = stencil(i).hessian_pair(&stencil(i + 1), &mut g8, &mut h8);
                    e_total += e.lane(0);
                    scatter_gradient(i, &g8, 0, grad);
                    scatter_hessian(i, &h8, 0, hm);
                    e_total += e.lane(1);
                    scatter_gradient(i + 1, &g8, 1, grad);
                    scatter_hessian(i + 1, &h8, 1, hm);
                } else {
                    let (e, g8, h8) = stencil(i).hessian();
                    e_total += e;
                    scatter_gradient(i, &g8, 0, grad);
                    scatter_hessian(i, &h8, 0, hm);
                }
            }
        } else {
            let mut g8 = [F2::default(); 8];
            for i in (1..ne).step_by(2) {
                if i + 1 < ne {
                    let e = stencil(i).gradient_pair(&stencil(i + 1), &mut g8);
                    e_total += e.lane(0);
                    scatter_gradient(i, &g8, 0, grad);
                    e_total += e.lane(1);
                    scatter_gradient(i + 1, &g8, 1, grad);
                } else {
                    let (e, g8) = stencil(i).gradient();
                    e_total += e;
                    scatter_gradient(i, &g8, 0, grad);
                }
            }
        }
    }
    if parts.gravity {
        for (i, m) in model.mass.iter().enumerate() {
            let f = model.gravity * *m;
            for k in 0..3 {
                grad[4 * i + k] -= f[k];
            }
        }
    }
    e_total
}
