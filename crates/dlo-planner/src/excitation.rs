//! The dither of the initial motions (persistent excitation): the reference path of
//! one segment and the choice of its increment count.

use std::f64::consts::PI;

use nalgebra::DVector;
use tracing::warn;

use crate::config::{DofLimit, Excitation};

/// At most this many rounds of "count increments, cap the half cycles" per segment.
/// The counts only decrease, so the rounds end by themselves long before.
const MAX_ROUNDS: usize = 64;

/// The dithered reference of one initial segment from `start` to `target`.
#[derive(Debug, Clone)]
pub(crate) struct Dither {
    start: DVector<f64>,
    delta: DVector<f64>,
    target: DVector<f64>,
    amplitude: Vec<f64>,
    /// Half cycles actually used (after the cap), per DOF.
    pub(crate) half_cycles: Vec<u32>,
    /// Number of increments `N` of the segment.
    pub(crate) increments: usize,
    /// Scaled straight length `|target - start|`.
    pub(crate) straight_length: f64,
}

impl Dither {
    /// Plans the dither of the segment `start -> target`, or `None` if the segment is
    /// shorter than one `sample_increment` (scaled), which is driven straight.
    ///
    /// `max_increments` caps the count (a segment longer than the run's budget fails
    /// on the budget anyway); it must be at least 1.
    pub(crate) fn plan(
        start: &DVector<f64>,
        target: &DVector<f64>,
        excitation: &Excitation,
        scales: &[f64],
        sample_increment: f64,
        max_increments: usize,
    ) -> Option<Self> {
        let delta = target - start;
        let straight_length = scaled_norm(delta.as_slice(), scales);
        if straight_length < sample_increment {
            return None;
        }
        let mut dither = Self {
            start: start.clone(),
            delta,
            target: target.clone(),
            amplitude: excitation.amplitude.clone(),
            half_cycles: excitation.requested_half_cycles(),
            increments: 0,
            straight_length,
        };
        for _ in 0..MAX_ROUNDS {
            dither.increments = dither.count_increments(scales, sample_increment, max_increments);
            let cap = u32::try_from((dither.increments / 10).max(1)).unwrap_or(u32::MAX);
            if dither.half_cycles.iter().all(|&n| n <= cap) {
                break;
            }
            for n in &mut dither.half_cycles {
                *n = (*n).min(cap);
            }
        }
        let mut excited: Vec<u32> = dither
            .half_cycles
            .iter()
            .zip(&dither.amplitude)
            .filter(|(_, a)| **a > 0.0)
            .map(|(n, _)| *n)
            .collect();
        excited.sort_unstable();
        if excited.windows(2).any(|w| w[0] == w[1]) {
            warn!(
                half_cycles = ?dither.half_cycles,
                increments = dither.increments,
                "excitation: several DOF share a half-cycle count on this segment (amplitudes \
                 small against sample_increment, or explicit counts): the dither excites fewer \
                 independent directions"
            );
        }
        Some(dither)
    }

    /// Reference point `k` of `N`: `p(k / N)`; the target itself for `k >= N`.
    pub(crate) fn reference(&self, k: usize) -> DVector<f64> {
        let mut p = self.target.clone();
        if k < self.increments {
            self.reference_into(k, self.increments, &mut p);
        }
        p
    }

    /// `p(k / n)` written into `out` (for `k < n`; `out` holds the target otherwise).
    fn reference_into(&self, k: usize, n: usize, out: &mut DVector<f64>) {
        if k >= n {
            out.copy_from(&self.target);
            return;
        }
        let s = k as f64 / n as f64;
        for j in 0..out.len() {
            let offset = if self.amplitude[j] > 0.0 {
                self.amplitude[j] * (PI * f64::from(self.half_cycles[j]) * s).sin()
            } else {
                0.0
            };
            out[j] = self.start[j] + s * self.delta[j] + offset;
        }
    }

    /// The largest scaled increment `|p(s_{k+1}) - p(s_k)|` over a split into `n`.
    fn max_increment(&self, n: usize, scales: &[f64]) -> f64 {
        let mut prev = self.start.clone();
        let mut next = self.start.clone();
        let mut largest: f64 = 0.0;
        let mut diff = vec![0.0; self.start.len()];
        for k in 1..=n {
            self.reference_into(k, n, &mut next);
            for (d, (a, b)) in diff.iter_mut().zip(next.iter().zip(prev.iter())) {
                *d = a - b;
            }
            largest = largest.max(scaled_norm(&diff, scales));
            std::mem::swap(&mut prev, &mut next);
        }
        largest
    }

    /// The increment count for the current half cycles: grown from the straight
    /// count until every increment is at most `sample_increment`, and at most the
    /// analytic bound `ceil((|delta| + pi |a * n|) / sample_increment)`, which
    /// guarantees it (the speed `|p'(s)|` never exceeds the numerator).
    fn count_increments(&self, scales: &[f64], sample_increment: f64, cap: usize) -> usize {
        let dither_speed = PI
            * self
                .amplitude
                .iter()
                .zip(&self.half_cycles)
                .zip(scales)
                .map(|((a, n), s)| {
                    let v = a * f64::from(*n) / s;
                    v * v
                })
                .sum::<f64>()
                .sqrt();
        let bound = to_count(
            (self.straight_length + dither_speed) / sample_increment,
            cap,
        );
        let mut n = to_count(self.straight_length / sample_increment, cap).min(bound);
        loop {
            let largest = self.max_increment(n, scales);
            if largest <= sample_increment || n >= bound {
                return n;
            }
            let grown = to_count(n as f64 * largest / sample_increment, cap);
            n = grown.max(n + 1).min(bound);
        }
    }
}

/// `ceil(x)` as a count in `[1, cap]` (non-finite or huge values give `cap`).
fn to_count(x: f64, cap: usize) -> usize {
    let cap = cap.max(1);
    if x.is_finite() && x < cap as f64 {
        (x.ceil() as usize).clamp(1, cap)
    } else {
        cap
    }
}

/// Euclidean norm of `v_i / s_i`.
pub(crate) fn scaled_norm(v: &[f64], scales: &[f64]) -> f64 {
    v.iter()
        .zip(scales)
        .map(|(x, s)| (x / s) * (x / s))
        .sum::<f64>()
        .sqrt()
}

/// Projects `p` onto the limits; returns the DOF that moved.
pub(crate) fn project(p: &mut DVector<f64>, limits: &[Option<DofLimit>]) -> Vec<usize> {
    let mut moved = Vec::new();
    for (i, limit) in limits.iter().enumerate() {
        if let Some(l) = limit {
            let v = p[i].clamp(l.min, l.max);
            if v != p[i] {
                p[i] = v;
                moved.push(i);
            }
        }
    }
    moved
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dither(amplitude: Vec<f64>, start: &[f64], target: &[f64], si: f64) -> Dither {
        let e = Excitation::new(amplitude);
        let scales = vec![1.0; start.len()];
        Dither::plan(
            &DVector::from_column_slice(start),
            &DVector::from_column_slice(target),
            &e,
            &scales,
            si,
            1_000_000,
        )
        .expect("long enough to dither")
    }

    #[test]
    fn every_increment_is_bounded_and_the_ends_are_exact() {
        let d = dither(
            vec![2.0, 1.0, 0.5, 0.1],
            &[1.0, 2.0, 3.0, 0.0],
            &[21.0, 2.0, 3.0, 0.7],
            0.05,
        );
        assert_eq!(d.half_cycles, vec![3, 5, 7, 11]);
        let scales = [1.0; 4];
        assert!(d.max_increment(d.increments, &scales) <= 0.05);
        // Not wastefully many: one fewer increment overshoots, or close to it.
        assert!(d.max_increment(d.increments - 1, &scales) > 0.05 * 0.99);
        assert_eq!(d.reference(0).as_slice(), &[1.0, 2.0, 3.0, 0.0]);
        assert_eq!(d.reference(d.increments).as_slice(), &[21.0, 2.0, 3.0, 0.7]);
        // The dither really deviates from the line by about the amplitude.
        let dev = (0..d.increments)
            .map(|k| (d.reference(k)[1] - 2.0).abs())
            .fold(0.0, f64::max);
        assert!((dev - 1.0).abs() < 1e-3, "{dev}");
    }

    #[test]
    fn half_cycles_are_capped_at_a_tenth_of_the_increments() {
        // Tiny amplitudes on a short segment: 20 straight increments, cap 2.
        let d = dither(vec![1e-3, 1e-3], &[0.0, 0.0], &[1.0, 0.0], 0.05);
        assert!(d.increments >= 20);
        assert!(
            d.half_cycles
                .iter()
                .all(|&n| n as usize <= d.increments / 10)
        );
        assert_eq!(d.half_cycles, vec![2, 2]);
    }

    #[test]
    fn short_segments_are_not_dithered() {
        let e = Excitation::new(vec![1.0, 1.0]);
        let a = DVector::from_column_slice(&[0.0, 0.0]);
        let b = DVector::from_column_slice(&[0.04, 0.0]);
        assert!(Dither::plan(&a, &b, &e, &[1.0, 1.0], 0.05, 100).is_none());
    }

    #[test]
    fn the_count_never_exceeds_the_cap() {
        let d = dither(vec![1e6, 0.0], &[0.0, 0.0], &[1.0, 0.0], 0.05);
        assert!(d.increments <= 1_000_000);
        let e = Excitation::new(vec![1e300, 1e300]);
        let d = Dither::plan(
            &DVector::from_column_slice(&[0.0, 0.0]),
            &DVector::from_column_slice(&[1.0, 0.0]),
            &e,
            &[1.0, 1.0],
            0.05,
            1000,
        )
        .unwrap();
        assert_eq!(d.increments, 1000);
    }
}
