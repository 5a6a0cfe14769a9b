//! The inextensibility of the cable: edge lengths projected back to their rest
//! lengths with held nodes immovable, by fast projection (Goldenthal et al. 2007):
//! the smallest move that zeroes the linearised length errors, a tridiagonal
//! solve along the chain, so that a stretch at one end is spread over the whole
//! chain in one step (Gauss–Seidel sweeps would take `O(N²)` of them).

use nalgebra::Vector3;

/// The buffers of the projection, kept across calls.
#[derive(Debug, Clone, Default)]
pub(crate) struct EdgeProjector {
    unit: Vec<Vector3<f64>>,
    diag: Vec<f64>,
    upper: Vec<f64>,
    rhs: Vec<f64>,
    cp: Vec<f64>,
    trial: Vec<Vector3<f64>>,
    error: Vec<f64>,
    damped: Vec<f64>,
}

/// Levenberg–Marquardt damping added to `J W Jᵀ`, tried in turn until a step
/// lowers the squared length errors. The undamped system is near-singular for a
/// nearly straight run between two held nodes (its total length cannot change to
/// first order), where a plain step would overshoot.
const DAMPING: [f64; 5] = [1e-4, 1e-3, 1e-2, 1e-1, 1.0];

impl EdgeProjector {
    /// Projects `nodes` toward edge lengths `rest` by `steps` fast-projection
    /// steps, each applying `stiffness` of its correction; a node with
    /// `movable[i] == false` does not move.
    pub(crate) fn project(
        &mut self,
        nodes: &mut [Vector3<f64>],
        rest: &[f64],
        movable: &[bool],
        stiffness: f64,
        steps: usize,
    ) {
        for _ in 0..steps {
            let Some(before) = self.assemble(nodes, rest, movable) else {
                return;
            };
            if !DAMPING
                .iter()
                .any(|&d| self.try_step(nodes, rest, movable, stiffness, d, before))
            {
                return;
            }
        }
    }

    /// Solves the system damped by `damping` and takes the step if it lowers the
    /// squared length errors below `before` (then `true`).
    fn try_step(
        &mut self,
        nodes: &mut [Vector3<f64>],
        rest: &[f64],
        movable: &[bool],
        stiffness: f64,
        damping: f64,
        before: f64,
    ) -> bool {
        self.rhs.clear();
        self.rhs.extend_from_slice(&self.error);
        self.damped.clear();
        self.damped.extend(self.diag.iter().map(|d| d + damping));
        solve_tridiagonal(&self.damped, &self.upper, &mut self.rhs, &mut self.cp);
        let w = |i: usize| f64::from(u8::from(movable[i]));
        self.trial.clear();
        self.trial.extend_from_slice(nodes);
        for (e, &l) in self.rhs.iter().enumerate() {
            // δy = -W Jᵀ λ, J's row e is (-u_e at e, +u_e at e + 1).
            let push = self.unit[e] * (stiffness * l);
            self.trial[e] += push * w(e);
            self.trial[e + 1] -= push * w(e + 1);
        }
        if squared_error(&self.trial, rest) < before {
            nodes.copy_from_slice(&self.trial);
            true
        } else {
            false
        }
    }

    /// `J W Jᵀ` (tridiagonal) and the length errors; their sum of squares, or
    /// `None` if every edge is within 1e-12 m of its rest length already.
    fn assemble(&mut self, nodes: &[Vector3<f64>], rest: &[f64], movable: &[bool]) -> Option<f64> {
        let m = rest.len();
        let w = |i: usize| f64::from(u8::from(movable[i]));
        self.unit.clear();
        self.error.clear();
        self.diag.clear();
        self.upper.clear();
        let mut worst = 0.0_f64;
        for e in 0..m {
            let d = nodes[e + 1] - nodes[e];
            let len = d.norm();
            self.unit
                .push(if len > 1e-15 { d / len } else { Vector3::x() });
            // A fully held edge cannot move: its row is the identity and λ = 0.
            let movable_mass = w(e) + w(e + 1);
            let c = if movable_mass > 0.0 {
                len - rest[e]
            } else {
                0.0
            };
            worst = worst.max(c.abs());
            self.error.push(c);
            self.diag.push(if movable_mass > 0.0 {
                movable_mass
            } else {
                1.0
            });
        }
        for e in 0..m.saturating_sub(1) {
            self.upper
                .push(-w(e + 1) * self.unit[e].dot(&self.unit[e + 1]));
        }
        (worst > 1e-12).then(|| self.error.iter().map(|c| c * c).sum())
    }
}

/// Solves the symmetric tridiagonal system (`diag`, `upper`) in place on `rhs`
/// by Thomas' algorithm (`cp` is its buffer); the system is positive-definite.
fn solve_tridiagonal(diag: &[f64], upper: &[f64], rhs: &mut [f64], cp: &mut Vec<f64>) {
    let m = diag.len();
    cp.clear();
    cp.resize(m, 0.0);
    for e in 0..m {
        let (sub, prev_cp, prev_x) = if e > 0 {
            (upper[e - 1], cp[e - 1], rhs[e - 1])
        } else {
            (0.0, 0.0, 0.0)
        };
        let denom = diag[e] - sub * prev_cp;
        let denom = if denom.abs() > 1e-12 { denom } else { 1e-12 };
        cp[e] = if e + 1 < m { upper[e] / denom } else { 0.0 };
        rhs[e] = (rhs[e] - sub * prev_x) / denom;
    }
    for e in (0..m.saturating_sub(1)).rev() {
        rhs[e] -= cp[e] * rhs[e + 1];
    }
}

/// `Σ (len - rest)²` over the edges, m².
fn squared_error(nodes: &[Vector3<f64>], rest: &[f64]) -> f64 {
    rest.iter()
        .enumerate()
        .map(|(e, r)| ((nodes[e + 1] - nodes[e]).norm() - r).powi(2))
        .sum()
}

/// The largest relative edge error `|len - rest| / rest`.
pub(crate) fn max_strain(nodes: &[Vector3<f64>], rest: &[f64]) -> f64 {
    rest.iter()
        .enumerate()
        .map(|(e, r)| ((nodes[e + 1] - nodes[e]).norm() - r).abs() / r)
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stretched_chain_returns_to_its_rest_lengths_and_fixed_nodes_stay() {
        // 41 nodes, both ends held, the first edge stretched by 5 mm: the slack
        // must spread along the whole chain.
        let mut nodes: Vec<Vector3<f64>> = (0..41)
            .map(|i| Vector3::new(0.01 * f64::from(i), 0.0, 0.0))
            .collect();
        for (i, p) in nodes.iter_mut().enumerate().skip(1) {
            p.y = 0.02 * (std::f64::consts::PI * i as f64 / 40.0).sin();
        }
        nodes[0].x -= 0.005;
        let rest: Vec<f64> = vec![0.0103; 40];
        let mut movable = vec![true; 41];
        movable[0] = false;
        movable[40] = false;
        let (first, last) = (nodes[0], nodes[40]);
        assert!(max_strain(&nodes, &rest) > 0.3);
        EdgeProjector::default().project(&mut nodes, &rest, &movable, 1.0, 20);
        assert!(
            max_strain(&nodes, &rest) < 1e-6,
            "{}",
            max_strain(&nodes, &rest)
        );
        assert_eq!((nodes[0], nodes[40]), (first, last));
    }
}
