//! The small convex programme behind the constrained decision, solved with clarabel:
//! the point of a ball and some half-spaces nearest to a target,
//!
//! `minimise |x - x*|^2  subject to  |x| <= u,  A x <= b`,
//!
//! in scaled gripper units, or with a general convex quadratic objective
//! `x^T P x / 2 + q^T x` instead. Only this module speaks clarabel's types.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// A row is reported active when its slack is at most this, relative to the
/// problem's scale (`1 + |b| + u |a|_1`).
const ACTIVE_RELATIVE: f64 = 1e-6;

/// A row takes part in an infeasibility certificate when its multiplier is at least
/// this fraction of the largest one.
const CERTIFICATE_RELATIVE: f64 = 1e-6;

/// A clarabel solver kept from one programme to the next of the same shape (`m`
/// variables, `k` rows, the same kind of objective): its data are overwritten and its
/// symbolic factorisation reused, which saves the setup (about a third of a small
/// solve). Owned by one planner, so a run's decisions depend on its own history only.
#[derive(Default)]
pub(crate) struct QpCache {
    kept: Option<((usize, usize, bool), DefaultSolver<f64>)>,
}

impl std::fmt::Debug for QpCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpCache")
            .field("shape", &self.kept.as_ref().map(|(shape, _)| *shape))
            .finish()
    }
}

/// The programme's data in clarabel's form, `A` with every entry stored (so its
/// pattern depends on the shape alone).
struct Conic {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

/// The programme: `k` rows of `m` entries, row-major.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Qp<'a> {
    /// `x*` (length `m`).
    pub(crate) target: &'a [f64],
    /// `(P, q)`: minimise `x^T P x / 2 + q^T x` instead of `|x - x*|^2` (`P`
    /// symmetric positive semidefinite, `m x m`, row-major); `x*` then only gives `m`.
    pub(crate) quadratic: Option<(&'a [f64], &'a [f64])>,
    /// `A`, `k x m`, row-major.
    pub(crate) a: &'a [f64],
    /// `b` (length `k`).
    pub(crate) b: &'a [f64],
    /// The ball's radius `u > 0`.
    pub(crate) radius: f64,
    /// Interior-point iteration cap.
    pub(crate) max_iterations: u32,
}

/// What the programme gave.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum QpOutcome {
    /// The minimiser.
    Solved {
        /// `x` (length `m`).
        x: Vec<f64>,
        /// Indices of the rows active at `x`.
        active: Vec<usize>,
        /// Whether the ball is active.
        ball_active: bool,
        /// Interior-point iterations (0 when the target's projection onto the ball
        /// already keeps every row, which is then the answer without a solve).
        iterations: u32,
    },
    /// No `x` keeps every row and the ball: `rows` are those of the certificate.
    Infeasible {
        /// Row indices with a nonzero multiplier in the certificate.
        rows: Vec<usize>,
        /// Whether the ball takes part in it.
        ball: bool,
    },
    /// The solver stopped without an answer.
    Failed {
        /// Its status, e.g. `MaxIterations`.
        status: String,
        /// Iterations done.
        iterations: u32,
    },
}

impl Qp<'_> {
    fn m(&self) -> usize {
        self.target.len()
    }

    fn k(&self) -> usize {
        self.b.len()
    }

    fn row(&self, i: usize) -> &[f64] {
        &self.a[i * self.m()..(i + 1) * self.m()]
    }

    fn slack(&self, i: usize, x: &[f64]) -> f64 {
        self.b[i] - self.row(i).iter().zip(x).map(|(a, x)| a * x).sum::<f64>()
    }

    fn scale(&self, i: usize) -> f64 {
        1.0 + self.b[i].abs() + self.radius * self.row(i).iter().map(|v| v.abs()).sum::<f64>()
    }

    fn active_rows(&self, x: &[f64]) -> Vec<usize> {
        (0..self.k())
            .filter(|&i| self.slack(i, x) <= ACTIVE_RELATIVE * self.scale(i))
            .collect()
    }

    /// Solves the programme (with `cache`'s solver if it has one of this shape).
    /// Never panics; a non-finite answer is a failure.
    pub(crate) fn solve(&self, cache: &mut QpCache) -> QpOutcome {
        // The target's projection onto the ball is the answer if it keeps every row
        // (it is the nearest point of a superset of the feasible set).
        let norm = self.target.iter().map(|v| v * v).sum::<f64>().sqrt();
        let shrink = if norm > self.radius {
            self.radius / norm
        } else {
            1.0
        };
        let projected: Vec<f64> = self.target.iter().map(|v| v * shrink).collect();
        if self.quadratic.is_none() && (0..self.k()).all(|i| self.slack(i, &projected) >= 0.0) {
            return QpOutcome::Solved {
                active: self.active_rows(&projected),
                x: projected,
                ball_active: shrink < 1.0,
                iterations: 0,
            };
        }
        self.solve_needed(cache)
    }

    /// The interior-point solve without the rows that no point of the ball can
    /// violate (`b_i >= u |a_i|`, the far obstacles' rows): they cannot bind nor take
    /// part in a contradiction, and each costs the solver a row. Active rows are
    /// found on the whole programme.
    fn solve_needed(&self, cache: &mut QpCache) -> QpOutcome {
        let norm = |row: &[f64]| row.iter().map(|v| v * v).sum::<f64>().sqrt();
        let needed: Vec<usize> = (0..self.k())
            .filter(|&i| self.b[i] < self.radius * norm(self.row(i)))
            .collect();
        if needed.len() == self.k() {
            return self.solve_conic(true, Some(cache));
        }
        let part = self.subset(&needed, self.radius);
        let reduced = Qp {
            a: &part.a,
            b: &part.b,
            ..*self
        };
        match reduced.solve_conic(true, Some(cache)) {
            QpOutcome::Solved {
                x,
                ball_active,
                iterations,
                ..
            } => QpOutcome::Solved {
                active: self.active_rows(&x),
                x,
                ball_active,
                iterations,
            },
            QpOutcome::Infeasible { rows, ball } => QpOutcome::Infeasible {
                rows: rows.into_iter().map(|i| needed[i]).collect(),
                ball,
            },
            failed => failed,
        }
    }

    /// The programme with only `rows` (and the ball of `radius`, none if infinite).
    fn subset(&self, rows: &[usize], radius: f64) -> Subset<'_> {
        let m = self.m();
        let mut a = Vec::with_capacity(rows.len() * m);
        for &i in rows {
            a.extend_from_slice(self.row(i));
        }
        Subset {
            a,
            b: rows.iter().map(|&i| self.b[i]).collect(),
            radius,
            qp: *self,
        }
    }

    /// A deletion filter: drops, one by one in order, every row of an infeasible set
    /// whose removal leaves it infeasible, so that what is left is an irreducible
    /// infeasible set (each of its rows is needed for the contradiction).
    fn irreducible(&self, mut rows: Vec<usize>) -> Vec<usize> {
        let mut i = 0;
        while i < rows.len() && rows.len() > 1 {
            let mut without = rows.clone();
            without.remove(i);
            if self.subset(&without, self.radius).feasible() {
                i += 1;
            } else {
                rows = without;
            }
        }
        rows
    }

    /// The programme in clarabel's form: `P = I` (upper triangle) and `q = -x*`, or
    /// the given quadratic; the constraint rows are the `k` half-spaces, then the
    /// cone `(u, x)`: `s = b - A x` with `s_k = u` and `s_{k+1+j} = x_j`, i.e. `A`'s
    /// cone rows are `[0; -I]`.
    fn conic(&self) -> Conic {
        let (m, k) = (self.m(), self.k());
        let (p, q) = match self.quadratic {
            None => (
                CscMatrix::new(m, m, (0..=m).collect(), (0..m).collect(), vec![1.0; m]),
                self.target.iter().map(|v| -v).collect::<Vec<f64>>(),
            ),
            Some((pm, q)) => {
                let mut colptr = vec![0];
                let mut rowval = Vec::new();
                let mut nzval = Vec::new();
                for j in 0..m {
                    for i in 0..=j {
                        rowval.push(i);
                        nzval.push(pm[i * m + j]);
                    }
                    colptr.push(rowval.len());
                }
                (CscMatrix::new(m, m, colptr, rowval, nzval), q.to_vec())
            }
        };
        let mut colptr = Vec::with_capacity(m + 1);
        let mut rowval = Vec::with_capacity((k + 1) * m);
        let mut nzval = Vec::with_capacity((k + 1) * m);
        colptr.push(0);
        for j in 0..m {
            for i in 0..k {
                rowval.push(i);
                nzval.push(self.a[i * m + j]);
            }
            rowval.push(k + 1 + j);
            nzval.push(-1.0);
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(k + 1 + m, m, colptr, rowval, nzval);
        let mut b = self.b.to_vec();
        b.push(self.radius);
        b.extend(std::iter::repeat_n(0.0, m));
        let mut cones = Vec::with_capacity(2);
        if k > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(k));
        }
        cones.push(SupportedConeT::SecondOrderConeT(m + 1));
        Conic { p, q, a, b, cones }
    }

    /// A solver loaded with `data`: `cache`'s, its data overwritten, if it has one of
    /// this shape, else a new one (then kept in `cache`).
    fn loaded<'c>(
        &self,
        data: Conic,
        cache: Option<&'c mut QpCache>,
    ) -> Result<SolverSlot<'c>, String> {
        let shape = (self.m(), self.k(), self.quadratic.is_some());
        let Some(cache) = cache else {
            return Ok(SolverSlot::Own(Box::new(self.new_solver(&data)?)));
        };
        let reusable = cache.kept.as_mut().is_some_and(|(kept, solver)| {
            *kept == shape
                && solver.update_P(&data.p.nzval).is_ok()
                && solver.update_q(&data.q).is_ok()
                && solver.update_A(&data.a.nzval).is_ok()
                && solver.update_b(&data.b).is_ok()
        });
        if !reusable {
            cache.kept = Some((shape, self.new_solver(&data)?));
        }
        match cache.kept.as_mut() {
            Some((_, solver)) => Ok(SolverSlot::Kept(solver)),
            None => Err("no solver".into()),
        }
    }

    fn new_solver(&self, data: &Conic) -> Result<DefaultSolver<f64>, String> {
        // A handful of variables and rows: no presolve; the rows are scaled alike
        // (unit normals), so equilibration buys nothing but its setup time. Iterative
        // refinement of the KKT solves stays on: without it the decision costs about
        // 0.75x on `benches/decision.rs`'s Task D cases, but Task C's third goal
        // fails with `InsufficientProgress`. Zeros stay stored, so that a kept solver
        // takes the next programme of the same shape.
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(self.max_iterations)
            .presolve_enable(false)
            .equilibrate_enable(false)
            .input_sparse_dropzeros(false)
            .build()
            .map_err(|e| format!("settings: {e}"))?;
        DefaultSolver::new(&data.p, &data.q, &data.a, &data.b, &data.cones, settings)
            .map_err(|e| format!("setup: {e}"))
    }

    /// The interior-point solve; with `explain`, an infeasible programme's rows are
    /// cut down to an irreducible infeasible set. With `cache`, its solver is used and
    /// kept.
    fn solve_conic(&self, explain: bool, cache: Option<&mut QpCache>) -> QpOutcome {
        let k = self.k();
        let mut slot = match self.loaded(self.conic(), cache) {
            Ok(slot) => slot,
            Err(status) => {
                return QpOutcome::Failed {
                    status,
                    iterations: 0,
                };
            }
        };
        let solver = slot.get();
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved
                if sol.x.iter().all(|v| v.is_finite()) =>
            {
                let x = sol.x.clone();
                let xn = x.iter().map(|v| v * v).sum::<f64>().sqrt();
                QpOutcome::Solved {
                    active: self.active_rows(&x),
                    ball_active: self.radius - xn <= ACTIVE_RELATIVE * (1.0 + self.radius),
                    x,
                    iterations: sol.iterations,
                }
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                let z = &sol.z;
                let largest = z.iter().fold(0.0_f64, |acc, v| acc.max(v.abs()));
                let cut = CERTIFICATE_RELATIVE * largest;
                let certificate: Vec<usize> = (0..k).filter(|&i| z[i].abs() > cut).collect();
                if !explain {
                    return QpOutcome::Infeasible {
                        rows: certificate,
                        ball: z[k].abs() > cut,
                    };
                }
                let rows = self.irreducible(certificate);
                // The ball is part of the contradiction if the rows alone are not.
                let ball = self.subset(&rows, f64::INFINITY).feasible();
                QpOutcome::Infeasible { rows, ball }
            }
            status => QpOutcome::Failed {
                status: format!("{status:?}"),
                iterations: sol.iterations,
            },
        }
    }
}

/// The solver of one solve: the cache's, or one of its own.
enum SolverSlot<'c> {
    Kept(&'c mut DefaultSolver<f64>),
    Own(Box<DefaultSolver<f64>>),
}

impl SolverSlot<'_> {
    fn get(&mut self) -> &mut DefaultSolver<f64> {
        match self {
            Self::Kept(s) => s,
            Self::Own(s) => s,
        }
    }
}

/// A part of a programme's rows, for the deletion filter.
struct Subset<'a> {
    a: Vec<f64>,
    b: Vec<f64>,
    radius: f64,
    qp: Qp<'a>,
}

impl Subset<'_> {
    /// Whether some `x` keeps these rows (and the ball); a solver failure counts as
    /// feasible, so that the filter never blames a row it could not test.
    fn feasible(&self) -> bool {
        let radius = if self.radius.is_finite() {
            self.radius
        } else {
            // Far outside every row's scale: the ball no longer binds.
            1e6 * (1.0 + self.qp.radius + self.b.iter().fold(0.0_f64, |m, v| m.max(v.abs())))
        };
        let qp = Qp {
            target: self.qp.target,
            quadratic: None,
            a: &self.a,
            b: &self.b,
            radius,
            max_iterations: self.qp.max_iterations,
        };
        !matches!(qp.solve_conic(false, None), QpOutcome::Infeasible { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solve(target: &[f64], a: &[f64], b: &[f64], radius: f64) -> QpOutcome {
        Qp {
            target,
            quadratic: None,
            a,
            b,
            radius,
            max_iterations: 100,
        }
        .solve(&mut QpCache::default())
    }

    #[test]
    fn a_free_target_is_projected_onto_the_ball_without_a_solve() {
        let out = solve(&[6.0, 8.0], &[1.0, 0.0], &[10.0], 5.0);
        assert_eq!(
            out,
            QpOutcome::Solved {
                x: vec![3.0, 4.0],
                active: vec![],
                ball_active: true,
                iterations: 0
            }
        );
    }

    #[test]
    fn a_half_space_in_the_way_is_slid_along() {
        // Target (2, 0), row x0 <= 1: the answer is (1, 0), the row active.
        let QpOutcome::Solved {
            x,
            active,
            ball_active,
            iterations,
        } = solve(&[2.0, 0.0], &[1.0, 0.0], &[1.0], 5.0)
        else {
            panic!("solved")
        };
        assert!((x[0] - 1.0).abs() < 1e-6 && x[1].abs() < 1e-6, "{x:?}");
        assert_eq!(active, vec![0]);
        assert!(!ball_active);
        assert!(iterations > 0);
        // Along a slanted row, with the ball binding too: x0 + x1 <= 0 from (5, 0), u = 1.
        let QpOutcome::Solved { x, .. } = solve(&[5.0, 0.0], &[1.0, 1.0], &[0.0], 1.0) else {
            panic!("solved")
        };
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((x[0] - h).abs() < 1e-6 && (x[1] + h).abs() < 1e-6, "{x:?}");
    }

    #[test]
    fn rows_the_ball_cannot_reach_change_nothing_and_keep_their_numbers() {
        // Row 0 (x1 <= 10, u = 5) is out of the ball's reach; row 1 binds.
        let with = solve(&[2.0, 0.0], &[0.0, 1.0, 1.0, 0.0], &[10.0, 1.0], 5.0);
        let without = solve(&[2.0, 0.0], &[1.0, 0.0], &[1.0], 5.0);
        let (QpOutcome::Solved { x, active, .. }, QpOutcome::Solved { x: x1, .. }) =
            (&with, &without)
        else {
            panic!("solved: {with:?} {without:?}")
        };
        assert!((x[0] - x1[0]).abs() < 1e-9 && (x[1] - x1[1]).abs() < 1e-9);
        assert_eq!(active, &vec![1]);
        // An infeasible set is named in the whole programme's numbering.
        let out = solve(
            &[1.0, 0.0],
            &[0.0, 1.0, 1.0, 0.0, -1.0, 0.0],
            &[10.0, -1.0, -1.0],
            5.0,
        );
        assert!(
            matches!(&out, QpOutcome::Infeasible { rows, .. } if rows == &[1, 2]),
            "{out:?}"
        );
    }

    #[test]
    fn a_kept_solver_gives_a_fresh_solvers_answer() {
        let qp = |target: &'static [f64], b: &'static [f64]| Qp {
            target,
            quadratic: None,
            a: &[1.0, 0.0, 1.0, 1.0],
            b,
            radius: 5.0,
            max_iterations: 100,
        };
        let mut cache = QpCache::default();
        let first = qp(&[2.0, 0.0], &[1.0, 0.5]);
        let second = qp(&[3.0, 1.0], &[0.5, 0.25]);
        let fresh = second.solve(&mut QpCache::default());
        assert_eq!(
            first.solve(&mut cache),
            first.solve(&mut QpCache::default())
        );
        assert_eq!(
            cache.kept.as_ref().map(|(shape, _)| *shape),
            Some((2, 2, false))
        );
        // The same shape: the kept solver takes the new data, with the same answer.
        assert_eq!(second.solve(&mut cache), fresh);
        // Another shape replaces it.
        let other = Qp {
            a: &[1.0, 0.0],
            b: &[1.0],
            ..first
        };
        assert_eq!(
            other.solve(&mut cache),
            other.solve(&mut QpCache::default())
        );
        assert_eq!(
            cache.kept.as_ref().map(|(shape, _)| *shape),
            Some((2, 1, false))
        );
    }

    #[test]
    fn contradictory_rows_give_their_certificate() {
        // x0 <= -1 and -x0 <= -1 (x0 >= 1); a third, slack row stays out of it.
        let out = solve(
            &[1.0, 0.0],
            &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0],
            &[-1.0, -1.0, 3.0],
            5.0,
        );
        let QpOutcome::Infeasible { rows, .. } = out else {
            panic!("infeasible: {out:?}")
        };
        assert_eq!(rows, vec![0, 1]);
        // Out of the ball: x0 >= 2 with u = 1.
        let out = solve(&[1.0, 0.0], &[-1.0, 0.0], &[-2.0], 1.0);
        assert!(
            matches!(&out, QpOutcome::Infeasible { rows, ball: true } if rows == &[0]),
            "{out:?}"
        );
    }
}
