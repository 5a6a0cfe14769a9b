//! The rod and its public face: the [`Rod`] type, its ends and what a solve reports, the
//! accessors, the extra terms, and the queries of the current state (energy, residual,
//! reactions, tracking points).
//!
//! The solver behind [`Rod::solve_to`] and [`Rod::equilibrate`] lives in the submodules:
//! `increment.rs` (the increment loop), `predict.rs` (each increment's prediction),
//! `newton.rs` (Newton's method) with `factor.rs` (the regularised factorisation),
//! `chord.rs` (chord steps), `stiffen.rs` (the terms' secant stiffness) and `tolerance.rs`
//! (the convergence test and its rounding floor), over `assembly.rs` (energy, gradient and
//! Hessian with the terms) and `workspace.rs` (the buffers a solve reuses). `build.rs` has
//! the constructors, `clamp.rs` the grippers.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::energy::{Frame, Model, Parts, State, assemble, base_frames, gravity_energy_abs};
use crate::error::RodError;
use crate::params::{RodParams, SolverSettings};
#[cfg(doc)]
use crate::term::SolverHooks;
use crate::term::{Lagged, Term};
use workspace::Workspace;

mod assembly;
mod build;
mod chord;
mod clamp;
mod factor;
mod increment;
mod lag;
mod newton;
mod predict;
mod relax;
mod stiffen;
#[cfg(test)]
mod tests;
mod tolerance;
mod workspace;

/// Half-bandwidth of the interleaved DOF layout `[x0, θ0, x1, θ1, ..., x_{N-1}]`: a bending /
/// twisting stencil spans 11 consecutive DOFs.
pub(crate) const HALF_BANDWIDTH: usize = 10;

/// The terms `terms` and the terms of `lagged` (for the assemblies, which borrow the
/// workspace besides).
fn with_lagged<'a>(
    terms: &'a [Arc<dyn Term>],
    lagged: &'a [Lagged],
) -> impl Iterator<Item = &'a Arc<dyn Term>> {
    terms.iter().chain(lagged.iter().map(|l| &l.term))
}

/// One end of the rod.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum End {
    /// Node 0 (arc length 0).
    Start,
    /// Node `N - 1` (arc length `L`).
    End,
}

impl End {
    fn index(self) -> usize {
        match self {
            End::Start => 0,
            End::End => 1,
        }
    }
}

/// Force and torque that a gripper applies to the cable (torque about the gripper position).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Force (scene units).
    pub force: Vector3<f64>,
    /// Torque about the clamp point (the middle of the clamped edge).
    pub torque: Vector3<f64>,
}

/// Energy of the current configuration, by term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyBreakdown {
    /// Stretching energy.
    pub stretch: f64,
    /// Bending energy.
    pub bend: f64,
    /// Twisting energy.
    pub twist: f64,
    /// Gravitational energy `-Σ m g · x`.
    pub gravity: f64,
    /// Sum of the extra [`Term`]s, with the lagged terms (friction) of the last increment
    /// ([`SolverHooks::lagged_term`]).
    pub terms: f64,
}

impl EnergyBreakdown {
    /// Sum of all terms.
    pub fn total(&self) -> f64 {
        self.stretch + self.bend + self.twist + self.gravity + self.terms
    }
}

/// What a successful solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// Number of increments the gripper move was split into.
    pub increments: usize,
    /// Total Newton iterations over all increments.
    pub iterations: usize,
    /// Most Newton iterations in one increment.
    pub max_increment_iterations: usize,
    /// Infinity norm of the free positional gradient (force) at the solution.
    pub force_residual: f64,
    /// Infinity norm of the free twist gradient (moment) at the solution.
    pub moment_residual: f64,
    /// Largest force tolerance used by the convergence test of the last increment (the
    /// nominal [`Rod::force_tolerance`] raised by the rounding floor at stiff contacts; see the
    /// crate documentation).
    pub force_tolerance: f64,
    /// Largest moment tolerance used by the convergence test of the last increment.
    pub moment_tolerance: f64,
    /// Total energy at the solution (with friction, its last increment's friction potential
    /// included).
    pub energy: f64,
    /// Newton steps that reused the rod's elastic Hessian instead of assembling it (see
    /// [`SolverSettings::hessian_reuse_drift`]), over all increments of the last attempt;
    /// one whose step failed and was taken again with the whole Hessian counts too.
    pub hessians_reused: usize,
}

/// A discrete elastic rod with optional grippers at its ends, solved quasi-statically.
///
/// See the [crate documentation](crate) for the model, the DOF layout and the conventions.
#[derive(Clone, Debug)]
pub struct Rod {
    params: RodParams,
    model: Model,
    settings: SolverSettings,
    state: State,
    clamps: [Option<Isometry3<f64>>; 2],
    terms: Vec<Arc<dyn Term>>,
    /// The terms' lagged terms of the last increment ([`SolverHooks::lagged_term`]), part
    /// of the energy until the next increment starts.
    lagged: Vec<Lagged>,
    /// Where the last increment with lagged terms started.
    lag_start: Vec<Point3<f64>>,
    ws: Workspace,
}

impl Rod {
    /// The physical parameters.
    pub fn params(&self) -> &RodParams {
        &self.params
    }

    /// The solver settings.
    pub fn settings(&self) -> &SolverSettings {
        &self.settings
    }

    /// Replaces the solver settings.
    pub fn set_settings(&mut self, settings: SolverSettings) {
        self.settings = settings;
    }

    /// Number of nodes `N`.
    pub fn num_nodes(&self) -> usize {
        self.state.x.len()
    }

    /// Node positions (`N`).
    pub fn nodes(&self) -> &[Point3<f64>] {
        &self.state.x
    }

    /// Twist angle of each edge's material frame relative to its reference frame (`N - 1`).
    pub fn twist_angles(&self) -> &[f64] {
        &self.state.theta
    }

    /// Reference director `d1` of each edge (`N - 1`).
    pub fn reference_directors(&self) -> &[Vector3<f64>] {
        &self.state.d1
    }

    /// Reference twist at each node (`N`; the two end entries are zero).
    pub fn reference_twists(&self) -> &[f64] {
        &self.state.twist
    }

    /// Material frame `(t, m1, m2)` of edge `j` (tangent, first and second material director).
    /// Returns `None` if `j >= N - 1`.
    pub fn material_frame(&self, j: usize) -> Option<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
        if j + 1 >= self.state.x.len() {
            return None;
        }
        let e = self.state.x[j + 1] - self.state.x[j];
        let f = Frame::new(&e, &self.state.d1[j], self.state.theta[j]);
        Some((f.t, f.m1, f.m2))
    }

    /// Total twist `θ_i - θ_{i-1} + reference twist` at each interior node (`N`; ends zero).
    pub fn material_twists(&self) -> Vec<f64> {
        let n = self.state.x.len();
        let mut out = vec![0.0; n];
        for i in 1..n - 1 {
            out[i] = self.state.theta[i] - self.state.theta[i - 1] + self.state.twist[i];
        }
        out
    }

    /// Adds an extra energy term (contact, load); it takes part in every later solve.
    pub fn add_term(&mut self, term: Box<dyn Term>) {
        self.ws.tangent_valid = false;
        self.ws.factor_ok = false;
        self.terms.push(Arc::from(term));
    }

    /// Adds a shared extra energy term.
    pub fn add_shared_term(&mut self, term: Arc<dyn Term>) {
        self.ws.tangent_valid = false;
        self.ws.factor_ok = false;
        self.terms.push(term);
    }

    /// The extra energy terms (shared between clones of the rod).
    pub fn terms(&self) -> &[Arc<dyn Term>] {
        &self.terms
    }

    /// Removes every extra energy term.
    pub fn clear_terms(&mut self) {
        self.ws.tangent_valid = false;
        self.ws.factor_ok = false;
        self.terms.clear();
        self.lagged.clear();
    }

    /// Removes and returns the extra term at `index`, if any.
    pub fn remove_term(&mut self, index: usize) -> Option<Arc<dyn Term>> {
        self.ws.tangent_valid = false;
        self.lagged.clear();
        (index < self.terms.len()).then(|| self.terms.remove(index))
    }

    /// The extra terms and the lagged terms of the last increment.
    fn all_terms(&self) -> impl Iterator<Item = &Arc<dyn Term>> {
        with_lagged(&self.terms, &self.lagged)
    }

    /// The pose the gripper at `end` is set to, if that end is clamped.
    pub fn clamp_pose(&self, end: End) -> Option<Isometry3<f64>> {
        self.clamps[end.index()]
    }

    /// The current pose of the rod's end frame: position = the middle of the end edge (where
    /// a clamp holds it, see [`Rod::clamp`]), +x = tangent of the end edge (direction of
    /// increasing arc length), +y = material director `m1` of the end edge. After a successful
    /// solve this equals the clamp pose of a clamped end (to rounding).
    pub fn end_pose(&self, end: End) -> Isometry3<f64> {
        let n = self.state.x.len();
        let j = match end {
            End::Start => 0,
            End::End => n - 2,
        };
        let p = nalgebra::center(&self.state.x[j], &self.state.x[j + 1]);
        let e = self.state.x[j + 1] - self.state.x[j];
        let f = Frame::new(&e, &self.state.d1[j], self.state.theta[j]);
        let rot = Rotation3::from_basis_unchecked(&[f.t, f.m1, f.t.cross(&f.m1)]);
        Isometry3::from_parts(
            Translation3::from(p.coords),
            UnitQuaternion::from_rotation_matrix(&rot),
        )
    }

    /// Total energy of the current configuration.
    pub fn energy(&self) -> f64 {
        self.energy_breakdown().total()
    }

    /// Energy of the current configuration by term.
    pub fn energy_breakdown(&self) -> EnergyBreakdown {
        let ne = self.state.theta.len();
        let mut frames = vec![Frame::default(); ne];
        base_frames(&self.state, &mut frames);
        let mut grad = vec![0.0; 4 * self.state.x.len() - 1];
        let part =
            |p: Parts, g: &mut Vec<f64>| assemble(&self.model, p, &self.state, &frames, g, None);
        let none = Parts {
            stretch: false,
            bend: false,
            twist: false,
            gravity: false,
        };
        EnergyBreakdown {
            stretch: part(
                Parts {
                    stretch: true,
                    ..none
                },
                &mut grad,
            ),
            bend: part(Parts { bend: true, ..none }, &mut grad),
            twist: part(
                Parts {
                    twist: true,
                    ..none
                },
                &mut grad,
            ),
            gravity: gravity_energy_abs(&self.model, &self.state.x),
            terms: self.all_terms().map(|t| t.energy(&self.state.x)).sum(),
        }
    }

    /// Residual of the current state: infinity norms of the free positional gradient (force)
    /// and of the free twist gradient (moment), for the current clamps.
    pub fn residual(&self) -> (f64, f64) {
        let mut r = self.clone();
        r.set_fixed();
        r.assemble_all(false)
    }

    /// The wrench the gripper at `end` applies to the cable in the current state (torque about the
    /// clamp point, the middle of the end edge), or `None` if the end is free. In equilibrium it
    /// balances all other loads.
    pub fn reaction(&self, end: End) -> Option<Wrench> {
        self.clamps[end.index()]?;
        let mut r = self.clone();
        r.ws.fixed.iter_mut().for_each(|f| *f = false);
        r.assemble_all(false);
        let n = self.state.x.len();
        let g = &r.ws.grad;
        let node = |i: usize| Vector3::new(g[4 * i], g[4 * i + 1], g[4 * i + 2]);
        let (p, q, j) = match end {
            End::Start => (0, 1, 0),
            End::End => (n - 1, n - 2, n - 2),
        };
        let (xp, xq) = (self.state.x[p], self.state.x[q]);
        let centre = nalgebra::center(&xp, &xq);
        let t = (self.state.x[j + 1] - self.state.x[j]).normalize();
        let force = node(p) + node(q);
        let torque =
            (xp - centre).cross(&node(p)) + (xq - centre).cross(&node(q)) + t * g[4 * j + 3];
        Some(Wrench { force, torque })
    }

    /// `n_t` points uniformly spaced by arc length along the current centreline (the polyline of
    /// the nodes) over the free length, ends included: from node 0, or from the middle of the
    /// first edge (the clamp point) if the start is held ([`RodParams::held_ends`]), to node
    /// `N - 1`, or to the middle of the last edge if the end is held. The thesis's
    /// `c(t) ∈ R^{N_t x 3}`. `n_t = 1` gives the first; `n_t = 0` gives no points.
    ///
    /// # Errors
    /// [`RodError::TooManyTrackingPoints`] if `n_t` exceeds
    /// [`Rod::MAX_TRACKING_POINTS`]; nothing is allocated then.
    pub fn tracking_points(&self, n_t: usize) -> Result<Vec<Point3<f64>>, RodError> {
        let mut out = Vec::new();
        self.tracking_points_into(n_t, &mut out)?;
        Ok(out)
    }

    /// The most tracking points [`Rod::tracking_points`] gives: as many as a rod may
    /// have nodes ([`RodParams::MAX_NODES`](crate::RodParams::MAX_NODES)).
    pub const MAX_TRACKING_POINTS: usize = crate::RodParams::MAX_NODES;

    /// As [`Rod::tracking_points`], writing into `out` (cleared first).
    ///
    /// # Errors
    /// As [`Rod::tracking_points`]; `out` is then left as it was.
    pub fn tracking_points_into(
        &self,
        n_t: usize,
        out: &mut Vec<Point3<f64>>,
    ) -> Result<(), RodError> {
        if n_t > Self::MAX_TRACKING_POINTS {
            return Err(RodError::TooManyTrackingPoints {
                n_t,
                max: Self::MAX_TRACKING_POINTS,
            });
        }
        out.clear();
        out.reserve(n_t);
        let x = &self.state.x;
        let n = x.len();
        let held = self.params.held_ends;
        let first = if held.start {
            nalgebra::center(&x[0], &x[1])
        } else {
            x[0]
        };
        let last = if held.end {
            nalgebra::center(&x[n - 2], &x[n - 1])
        } else {
            x[n - 1]
        };
        match n_t {
            0 => return Ok(()),
            1 => {
                out.push(first);
                return Ok(());
            }
            _ => {}
        }
        let total: f64 = x.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let from = if held.start {
            0.5 * (x[1] - x[0]).norm()
        } else {
            0.0
        };
        let to = if held.end {
            total - 0.5 * (x[n - 1] - x[n - 2]).norm()
        } else {
            total
        };
        let mut seg = 0;
        let mut seg_start = 0.0;
        let mut seg_len = (x[1] - x[0]).norm();
        for k in 0..n_t {
            if k == 0 || k == n_t - 1 {
                out.push(if k == 0 { first } else { last });
                continue;
            }
            let s = from + (to - from) * k as f64 / (n_t - 1) as f64;
            while seg + 2 < n && s > seg_start + seg_len {
                seg_start += seg_len;
                seg += 1;
                seg_len = (x[seg + 1] - x[seg]).norm();
            }
            let u = if seg_len > 0.0 {
                ((s - seg_start) / seg_len).clamp(0.0, 1.0)
            } else {
                0.0
            };
            out.push(x[seg] + (x[seg + 1] - x[seg]) * u);
        }
        Ok(())
    }
}
