//! The relaxation of the lagged iterations: the next solve's lagged term as the blend
//! `(1 - ω) old + ω fresh` of the last one and the one rebuilt at its solution, with
//! Aitken's dynamic `ω` (Irons and Tuck 1969; Küttler and Wall 2008 for partitioned
//! fixed points), and the key-ordered merge of lagged values it and the tolerance check use.
//!
//! A lagged term is linear in its lagged values (friction: `Σ μ λ_k f0(..)`), so the blend
//! is the term of the blended values, and a fixed point of the relaxed iteration
//! (`fresh = old` within the tolerance) is one of the plain iteration.

use std::sync::Arc;

use nalgebra::{Matrix3, Point3, Vector3};

use crate::term::{HessianSink, Lagged, LaggedValue, PositionTerm, SolverHooks, Term};

/// The smallest relaxation factor: an oscillation with the contraction `a <= -9` is still
/// damped (`ω = 1 / (1 - a)`), and no blend forgets its fresh part.
pub(super) const MIN_RELAXATION: f64 = 0.1;

/// The values of `old` and `new` merged by `(source, element)` (both are ordered by it),
/// `f(value, old or 0, new or 0)` for each key of either.
pub(super) fn merge(
    old: &[LaggedValue],
    new: &[LaggedValue],
    mut f: impl FnMut(LaggedValue, f64, f64),
) {
    let key = |v: &LaggedValue| (v.source, v.element);
    let (mut i, mut j) = (0, 0);
    loop {
        match (old.get(i), new.get(j)) {
            (Some(a), Some(b)) if key(a) == key(b) => {
                f(*b, a.value, b.value);
                (i, j) = (i + 1, j + 1);
            }
            (Some(a), Some(b)) if key(a) < key(b) => {
                f(*a, a.value, 0.0);
                i += 1;
            }
            (Some(a), None) => {
                f(*a, a.value, 0.0);
                i += 1;
            }
            (_, Some(b)) => {
                f(*b, 0.0, b.value);
                j += 1;
            }
            (None, None) => break,
        }
    }
}

/// The residual `new - old` of a lagged iteration, by key.
pub(super) fn residual(old: &Lagged, new: &Lagged) -> Vec<LaggedValue> {
    let mut r = Vec::with_capacity(new.values.len());
    merge(&old.values, &new.values, |v, a, b| {
        r.push(LaggedValue { value: b - a, ..v });
    });
    r
}

/// Aitken's factor after the relaxed step `omega` took the residual `last` to `now`:
/// `-ω (r_last · (r_now - r_last)) / |r_now - r_last|²`, the `1 / (1 - a)` that cancels a
/// residual multiplied by `a` per iteration. Only an oscillation (`a < 0`) is damped, to
/// at least [`MIN_RELAXATION`]: for `0 < a < 1` the plain iteration converges and a factor
/// above 1 would weigh the old term negatively (the friction term would no longer be
/// convex); for `a > 1` (the factor negative) no blend of the two converges. Otherwise 1.
pub(super) fn aitken(omega: f64, last: &[LaggedValue], now: &[LaggedValue]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    merge(last, now, |_, a, b| {
        num += a * (b - a);
        den += (b - a) * (b - a);
    });
    let w = -omega * num / den;
    if w.is_finite() && w > 0.0 {
        w.clamp(MIN_RELAXATION, 1.0)
    } else {
        1.0
    }
}

/// The relaxation of one lagged term over an increment's lagged iterations.
#[derive(Debug)]
pub(super) struct Relaxation {
    /// The weighted terms of the last blend (empty before the first).
    parts: Vec<(f64, Arc<dyn Term>)>,
    /// The factor of the last step and the residual it was computed from.
    last: Option<(f64, Vec<LaggedValue>)>,
}

impl Relaxation {
    pub(super) fn new() -> Self {
        Self {
            parts: Vec::new(),
            last: None,
        }
    }

    /// The lagged term of the next solve, from `old` (that of the last solve) and `fresh`
    /// (rebuilt at its solution) with the residual `r = fresh - old`: `fresh` itself in
    /// the first step and whenever Aitken's factor is 1, else
    /// `(1 - ω) old + ω fresh`.
    pub(super) fn next(&mut self, old: &Lagged, fresh: Lagged, r: Vec<LaggedValue>) -> Lagged {
        let omega = match &self.last {
            Some((omega, last)) => aitken(*omega, last, &r),
            None => 1.0,
        };
        self.last = Some((omega, r));
        if omega >= 1.0 {
            self.parts = vec![(1.0, fresh.term.clone())];
            return fresh;
        }
        if self.parts.is_empty() {
            self.parts.push((1.0, old.term.clone()));
        }
        let mut values = Vec::with_capacity(fresh.values.len());
        merge(&old.values, &fresh.values, |v, a, b| {
            values.push(LaggedValue {
                value: (1.0 - omega) * a + omega * b,
                ..v
            });
        });
        for p in &mut self.parts {
            p.0 *= 1.0 - omega;
        }
        self.parts.push((omega, fresh.term));
        Lagged {
            term: Arc::new(Blend {
                parts: self.parts.clone(),
            }),
            values,
            ..fresh
        }
    }
}

/// A weighted sum of terms (weights in `(0, 1]`).
#[derive(Debug, Clone)]
pub(super) struct Blend {
    parts: Vec<(f64, Arc<dyn Term>)>,
}

/// A Hessian sink that scales the blocks it passes on.
struct Scaled<'a> {
    weight: f64,
    inner: &'a mut dyn HessianSink,
}

impl HessianSink for Scaled<'_> {
    fn add_block(&mut self, i: usize, j: usize, block: &Matrix3<f64>) {
        self.inner.add_block(i, j, &(block * self.weight));
    }
}

impl PositionTerm for Blend {
    fn energy(&self, x: &[Point3<f64>]) -> f64 {
        self.parts.iter().map(|(w, t)| w * t.energy(x)).sum()
    }

    fn accumulate(
        &self,
        x: &[Point3<f64>],
        grad: &mut [Vector3<f64>],
        hess: &mut dyn HessianSink,
    ) -> f64 {
        let mut g = vec![Vector3::zeros(); grad.len()];
        let mut energy = 0.0;
        for (w, t) in &self.parts {
            g.fill(Vector3::zeros());
            let mut sink = Scaled {
                weight: *w,
                inner: &mut *hess,
            };
            energy += w * t.accumulate(x, &mut g, &mut sink);
            for (a, b) in grad.iter_mut().zip(&g) {
                *a += b * *w;
            }
        }
        energy
    }
}

impl SolverHooks for Blend {}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(v: &[(usize, f64)]) -> Vec<LaggedValue> {
        v.iter()
            .map(|&(element, value)| LaggedValue {
                source: 0,
                element,
                value,
            })
            .collect()
    }

    #[test]
    fn aitken_damps_a_two_cycle_and_leaves_a_contraction_alone() {
        let last = values(&[(1, 10.0), (2, -4.0)]);
        // Residual flipped: a = -1, the factor 1 / 2.
        let flipped = values(&[(1, -10.0), (2, 4.0)]);
        assert!((aitken(1.0, &last, &flipped) - 0.5).abs() < 1e-12);
        // a = -3 from ω = 0.5: the factor 0.5 / 4.
        let grown = values(&[(1, -30.0), (2, 12.0)]);
        assert!((aitken(0.5, &last, &grown) - 0.125).abs() < 1e-12);
        // a = 1/2 and a = 2: the plain iteration.
        assert_eq!(aitken(1.0, &last, &values(&[(1, 5.0), (2, -2.0)])), 1.0);
        assert_eq!(aitken(1.0, &last, &values(&[(1, 20.0), (2, -8.0)])), 1.0);
        assert_eq!(aitken(1.0, &last, &last), 1.0);
        // An element that went counts with 0.
        let went = values(&[(1, -10.0)]);
        let w = aitken(1.0, &last, &went);
        assert!(w > MIN_RELAXATION && w < 1.0, "{w}");
    }

    #[test]
    fn merge_visits_every_key_of_either_in_order() {
        let mut seen = Vec::new();
        merge(
            &values(&[(1, 1.0), (3, 3.0)]),
            &values(&[(2, 20.0), (3, 30.0), (4, 40.0)]),
            |v, a, b| seen.push((v.element, a, b)),
        );
        assert_eq!(
            seen,
            [
                (1, 1.0, 0.0),
                (2, 0.0, 20.0),
                (3, 3.0, 30.0),
                (4, 0.0, 40.0)
            ]
        );
    }

    /// A lagged term of one dead load on node 0 with its value.
    fn lagged(fx: f64) -> Lagged {
        Lagged {
            term: Arc::new(crate::term::PointLoad {
                node: 0,
                force: Vector3::new(fx, 0.0, 0.0),
            }),
            values: values(&[(0, fx)]),
            sources: vec!["load".into()],
            tolerance: 1e-2,
            max_iterations: 8,
        }
    }

    struct Sum;

    impl HessianSink for Sum {
        fn add_block(&mut self, _: usize, _: usize, _: &Matrix3<f64>) {}
    }

    #[test]
    fn a_flip_is_answered_with_the_blend_of_the_terms_and_of_their_values() {
        let mut relax = Relaxation::new();
        let (a, b) = (lagged(10.0), lagged(-10.0));
        // The first step is the plain iteration.
        let first = relax.next(&a, b.clone(), residual(&a, &b));
        assert_eq!(first.values, b.values);
        // The residual flips: the blend of b and a, half each.
        let next = relax.next(&first, a.clone(), residual(&first, &a));
        assert_eq!(next.values, values(&[(0, 0.0)]));
        let x = [Point3::new(2.0, 0.0, 0.0)];
        assert!(next.term.energy(&x).abs() < 1e-12);
        let mut grad = [Vector3::zeros()];
        next.term.accumulate(&x, &mut grad, &mut Sum);
        assert!(grad[0].norm() < 1e-12, "{grad:?}");
        // A third step blends the blend: its energy is that of its blended value.
        let c = lagged(20.0);
        let third = relax.next(&next, c.clone(), residual(&next, &c));
        let e = third.term.energy(&x);
        assert!(
            (e - (-2.0 * third.values[0].value)).abs() < 1e-9,
            "{e} {:?}",
            third.values
        );
    }
}
