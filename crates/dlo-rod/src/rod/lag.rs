//! The lagged iterations of an increment: the terms' lagged terms (friction) built from the
//! increment's start, and the Newton solves repeated until their lagged values settle.

use super::Rod;
use crate::error::SolveError;
use crate::term::{Lagged, LaggedValue};

/// The value of `new` (or of `old` for one that went) that changed the most from `old`
/// beyond `tolerance` times the largest value of either, with that change.
fn worst_change(old: &Lagged, new: &Lagged) -> Option<(LaggedValue, f64, f64)> {
    let scale = old
        .values
        .iter()
        .chain(&new.values)
        .map(|v| v.value.abs())
        .fold(0.0, f64::max);
    let limit = new.tolerance * scale;
    let key = |v: &LaggedValue| (v.source, v.element);
    let (mut i, mut j) = (0, 0);
    let mut worst: Option<(LaggedValue, f64)> = None;
    let mut note = |v: LaggedValue, change: f64| {
        if change > limit && worst.is_none_or(|w| change > w.1) {
            worst = Some((v, change));
        }
    };
    // Both are ordered by key: a merge.
    while i < old.values.len() || j < new.values.len() {
        match (old.values.get(i), new.values.get(j)) {
            (Some(a), Some(b)) if key(a) == key(b) => {
                note(*b, (b.value - a.value).abs());
                (i, j) = (i + 1, j + 1);
            }
            (Some(a), Some(b)) if key(a) < key(b) => {
                note(*a, a.value.abs());
                i += 1;
            }
            (Some(a), None) => {
                note(*a, a.value.abs());
                i += 1;
            }
            (_, Some(b)) => {
                note(*b, b.value.abs());
                j += 1;
            }
            (None, None) => break,
        }
    }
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
            self.lagged = fresh;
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
