//! The chain's two ends, where a mixture of evenly spaced Gaussians is biased.
//!
//! **End bias.** An end node has cable on one side only, so its posterior mean
//! lies inside the cable even when the node is at the end; pulled there, the two
//! ends would compress the inextensible chain until it buckles. The bias is that of
//! points spread evenly from an end past nodes spaced `ℓ` apart under Gaussians of
//! variance σ², a one-dimensional integral ([`end_bias`]); the M-step moves the end
//! nodes' targets outward by it.
//!
//! **Slide.** The one motion the mixture barely sees is the chain sliding along itself. Points
//! spread evenly along the cable explain a slid chain as well as the true one,
//! except at the two ends, and the coherence prior resists the slide as it resists
//! any motion, so a cable moving along its length would be followed late.
//!
//! When both ends are free and seen, each end node's posterior mean lies inside
//! the cable by the same amount if the chain is in place; a slide by `δ` toward
//! one end moves the two means in opposite senses along the end tangents. Half
//! their difference is the slide, and the coherence reference `Y₀` is slid along
//! its own polyline by it (shape and edge lengths kept), so the prior does not
//! count the slide as motion.

use nalgebra::Vector3;

/// A node with less posterior mass than this is not seen.
const MIN_MASS: f64 = 1.0;

/// How far in from an end the first seen node may lie, as a share of the nodes:
/// farther, the end is taken as hidden rather than overhanging, and no slide.
const MAX_UNSEEN_SHARE: usize = 8;

/// The slide toward the last node (metres; negative toward the first) that the
/// ends ask for, or `None` if an end is held or not seen.
pub(crate) fn end_slide(
    centroids: &[Vector3<f64>],
    p1: &[f64],
    px: &[Vector3<f64>],
    movable: &[bool],
) -> Option<f64> {
    let n = centroids.len();
    if n < 3 || !movable[0] || !movable[n - 1] {
        return None;
    }
    let first = overhang(centroids, p1, px, (0..n).collect::<Vec<_>>().as_slice())?;
    let last = overhang(
        centroids,
        p1,
        px,
        (0..n).rev().collect::<Vec<_>>().as_slice(),
    )?;
    Some(0.5 * (first - last))
}

/// How far (metres, along the chain) the chain reaches beyond where its cloud
/// starts, walking the nodes in `order` from one end: the arclength to the first
/// seen node less that node's posterior mean's outward offset.
fn overhang(
    centroids: &[Vector3<f64>],
    p1: &[f64],
    px: &[Vector3<f64>],
    order: &[usize],
) -> Option<f64> {
    let mut arc = 0.0;
    for k in 0..(order.len() / MAX_UNSEEN_SHARE).max(1) {
        let (i, next) = (order[k], order[k + 1]);
        if p1[i] >= MIN_MASS {
            let out = (centroids[i] - centroids[next]).try_normalize(1e-12)?;
            return Some(arc - out.dot(&(px[i] / p1[i] - centroids[i])));
        }
        arc += (centroids[next] - centroids[i]).norm();
    }
    None
}

/// Moves every node of `nodes` by arclength `delta` along the chain's polyline
/// (extrapolated along the end edges), into `out`.
pub(crate) fn slide_along(nodes: &[Vector3<f64>], delta: f64, out: &mut Vec<Vector3<f64>>) {
    let n = nodes.len();
    out.clear();
    let mut seg = 0;
    let mut seg_start = 0.0;
    let mut s_i = 0.0;
    for i in 0..n {
        if i > 0 {
            s_i += (nodes[i] - nodes[i - 1]).norm();
        }
        let target = s_i + delta;
        // Advance the segment cursor (targets increase with i).
        while seg + 2 < n && seg_start + (nodes[seg + 1] - nodes[seg]).norm() < target {
            seg_start += (nodes[seg + 1] - nodes[seg]).norm();
            seg += 1;
        }
        let (a, b) = (nodes[seg], nodes[seg + 1]);
        let len = (b - a).norm();
        let t = if len > 1e-15 {
            (target - seg_start) / len
        } else {
            0.0
        };
        out.push(a + (b - a) * t);
    }
}

/// Samples of the end-bias integral.
const BIAS_SAMPLES: usize = 64;

/// How far inside the cable the end node's posterior mean lies when the node is
/// at the end (metres): `∫ u p₀(u) du / ∫ p₀(u) du` over points at arclength `u`
/// from the end, `p₀` node 0's share among nodes `0..4` spaced `edge` apart.
pub(crate) fn end_bias(sigma2: f64, edge: f64) -> f64 {
    let span = 2.0 * edge + 3.0 * sigma2.sqrt();
    let (mut mass, mut moment) = (0.0_f64, 0.0);
    for k in 0..BIAS_SAMPLES {
        let u = span * (k as f64 + 0.5) / BIAS_SAMPLES as f64;
        // p₀ = 1 / (1 + Σ_j exp((u² − (u − jℓ)²) / 2σ²)), without underflow.
        let others: f64 = (1..4)
            .map(|j| {
                let j = f64::from(j);
                ((2.0 * u * j * edge - j * j * edge * edge) / (2.0 * sigma2)).exp()
            })
            .sum();
        let p = 1.0 / (1.0 + others);
        mass += p;
        moment += p * u;
    }
    if mass > 0.0 { moment / mass } else { 0.0 }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_end_bias_is_a_quarter_edge_for_sharp_gaussians_and_grows_with_sigma() {
        let edge = 0.006;
        let sharp = super::end_bias(1e-10, edge);
        assert!((sharp - edge / 4.0).abs() < 0.05 * edge, "{sharp}");
        assert!(super::end_bias(4e-6, edge) > sharp);
    }

    use super::*;

    #[test]
    fn a_straight_chain_slides_by_the_asked_arclength() {
        let nodes: Vec<Vector3<f64>> = (0..11)
            .map(|i| Vector3::new(0.01 * f64::from(i), 0.0, 0.0))
            .collect();
        let mut out = Vec::new();
        for delta in [0.003, -0.004, 0.0] {
            slide_along(&nodes, delta, &mut out);
            for (a, b) in nodes.iter().zip(&out) {
                assert!((b.x - a.x - delta).abs() < 1e-12 && b.y == 0.0);
            }
        }
    }
}
