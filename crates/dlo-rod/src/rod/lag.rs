//! The lagged iterations of an increment: the terms' lagged terms (friction) built from the
//! increment's start, and the Newton solves repeated until their lagged values settle.

use super::Rod;
use super::relax::{Relaxation, merge, residual};
use crate::error::SolveError;
use crate::term::{Lagged, LaggedValue};

/// The value of `new` (or of `old` for one that went) that changed the most from `old`
/// beyond `tolerance` times the largest value of either, with that change and the limit.
fn worst_change(old: &Lagged, new: &Lagged) -> Option<(LaggedValue, f64, f64)> {
    let scale = old
        .values
        .iter()
        .chain(&new.values)
        .map(|v| v.value.abs())
        .fold(0.0, f64::max);
    let limit = new.tolerance * scale;
    let mut worst: Option<(LaggedValue, f64)> = None;
    merge(&old.values, &new.values, |v, a, b| {
        let change = (b - a).abs();
        if change > limit && worst.is_none_or(|w| change > w.1) {
            worst = Some((v, change));
        }
    });
    worst.map(|(v, c)| (v, c, limit))
}

impl Rod {
    /// The terms' lagged terms at the start of an increment (the state), replacing those
    /// of the last increment; the start is kept for the lagged iterations.
    pub(super) fn begin_lag(&mut self) {
        self.lagged.clear();
        for term in &self.terms {
            if let Some(l) = term.lagged_term(&self.state.x, &self.state.x) {
                self.lagged.push(l);
            }
        }
        if !self.lagged.is_empty() {
            self.lag_start.clone_from(&self.state.x);
        }
    }

    /// The lagged terms of the increment's start with their lagged values at the state.
    fn relag(&self) -> Vec<Lagged> {
        self.terms
            .iter()
            .filter_map(|t| t.lagged_term(&self.lag_start, &self.state.x))
            .collect()
    }

    /// After the first Newton solve of increment `inc` (`it` iterations, residual `res`):
    /// the lagged terms rebuilt at the solution and Newton again, until no lagged value
    /// changes beyond its tolerance (the state then solves the lagged terms it ends with).
    /// Each solve after the second takes the blend of the last term and the rebuilt one
    /// that Aitken's factor picks ([`Relaxation`]): a contact that a node takes over from
    /// its neighbour and gives back in alternate iterations (a cable pressed onto the
    /// board between two nodes, Task B with μ = 0.3) settles instead of flipping.
    /// Returns the iterations of all solves and the last residual.
    ///
    /// # Errors
    /// Newton's, and [`SolveError::LagNotConverged`] naming the value that still changes
    /// after the most iterations a lagged term allows.
    pub(super) fn lag_iterations(
        &mut self,
        inc: usize,
        n_inc: usize,
        mut it: usize,
        mut res: (f64, f64),
    ) -> Result<(usize, (f64, f64)), SolveError> {
        let max = self.lagged.iter().map(|l| l.max_iterations).max();
        let Some(max) = max.filter(|m| *m > 0) else {
            return Ok((it, res));
        };
        let mut relax: Vec<Relaxation> = self.lagged.iter().map(|_| Relaxation::new()).collect();
        for done in 0..=max {
            let fresh = self.relag();
            let worst = self
                .lagged
                .iter()
                .zip(&fresh)
                .enumerate()
                .filter_map(|(t, (old, new))| worst_change(old, new).map(|w| (t, w)))
                .max_by(|a, b| a.1.1.total_cmp(&b.1.1));
            let Some((t, (v, change, tolerance))) = worst else {
                return Ok((it, res));
            };
            if done == max || self.ws.budget == 0 {
                let l = &fresh[t];
                return Err(SolveError::LagNotConverged {
                    increment: inc,
                    increments: n_inc,
                    iterations: done,
                    source_name: l.sources.get(v.source).cloned().unwrap_or_default(),
                    source_index: v.source,
                    element: v.element,
                    change,
                    tolerance,
                });
            }
            self.lagged = self
                .lagged
                .iter()
                .zip(fresh)
                .zip(&mut relax)
                .map(|((old, new), r)| {
                    let res = residual(old, &new);
                    r.next(old, new, res)
                })
                .collect();
            let (more, r) = self.newton(inc, n_inc, None).inspect_err(|e| {
                if let SolveError::NotConverged { iterations, .. } = e {
                    self.ws.budget = self.ws.budget.saturating_sub((*iterations).max(1));
                }
            })?;
            self.ws.budget = self.ws.budget.saturating_sub(more);
            it += more;
            res = r;
        }
        Ok((it, res))
    }
}
