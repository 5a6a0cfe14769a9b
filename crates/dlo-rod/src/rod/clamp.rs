//! The grippers: clamping and releasing the ends, the checks of clamp poses (finite,
//! reachable, accepted by every term), and the DOFs a clamp fixes.

use nalgebra::{Isometry3, Point3, Vector3};

use super::{End, Rod};
use crate::error::RodError;
#[cfg(doc)]
use crate::term::SolverHooks;

pub(super) fn pose_is_finite(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

impl Rod {
    /// Sets the gripper at `end` to `pose` (clamping that end if it was free). The rod is not
    /// moved until the next [`Rod::equilibrate`] (or use [`Rod::solve_to`]), which drives the end
    /// from where it is to `pose` in increments.
    ///
    /// Convention: `pose`'s position is the clamp point, the middle of the end edge; its
    /// local +x axis is the cable tangent in the direction of increasing arc length (for both
    /// ends); its local +y axis is the material director `m1` of the end edge. The clamp fixes
    /// the end edge: its two nodes half its rest length either side of the clamp point along
    /// +x, and its twist. The cable is built in at the clamp point; declare the end held
    /// ([`RodParams::held_ends`](crate::RodParams::held_ends)) to make the free length
    /// [`RodParams::length`](crate::RodParams::length).
    ///
    /// # Errors
    /// [`RodError::NonFinitePose`], [`RodError::TooFewNodesForTwoClamps`],
    /// [`RodError::Unreachable`] or [`RodError::ClampRefused`] (a term such as an obstacle
    /// refuses the clamped edge, see [`SolverHooks::check_clamp`]); the rod is unchanged on
    /// error.
    pub fn clamp(&mut self, end: End, pose: Isometry3<f64>) -> Result<(), RodError> {
        let mut clamps = self.clamps;
        clamps[end.index()] = Some(pose);
        self.check_clamps(&clamps)?;
        self.clamps = clamps;
        Ok(())
    }

    /// Clamps `end` at its current end frame ([`Rod::end_pose`]) and returns that pose.
    ///
    /// # Errors
    /// As [`Rod::clamp`].
    pub fn clamp_here(&mut self, end: End) -> Result<Isometry3<f64>, RodError> {
        let pose = self.end_pose(end);
        self.clamp(end, pose)?;
        Ok(pose)
    }

    /// Releases the gripper at `end` (the end becomes free).
    pub fn release(&mut self, end: End) {
        self.clamps[end.index()] = None;
    }

    /// The end edge's nodes `(end node, inner node)` a clamp at `pose` holds: half the edge's
    /// rest length either side of the clamp point along the pose's +x axis (the convention
    /// of [`Rod::clamp`]).
    pub fn clamped_nodes(&self, end: End, pose: &Isometry3<f64>) -> (Point3<f64>, Point3<f64>) {
        let ex = pose.rotation * Vector3::x();
        let p = Point3::from(pose.translation.vector);
        let n = self.state.x.len();
        let half = match end {
            End::Start => 0.5 * self.model.rest_len[0] * ex,
            End::End => -0.5 * self.model.rest_len[n - 2] * ex,
        };
        (p - half, p + half)
    }

    pub(super) fn check_clamps(
        &self,
        clamps: &[Option<Isometry3<f64>>; 2],
    ) -> Result<(), RodError> {
        for (k, end) in [End::Start, End::End].into_iter().enumerate() {
            if let Some(p) = &clamps[k]
                && !pose_is_finite(p)
            {
                let t = p.translation.vector;
                let q = p.rotation.coords;
                return Err(RodError::NonFinitePose {
                    end,
                    translation: [t.x, t.y, t.z],
                    quaternion: [q.x, q.y, q.z, q.w],
                });
            }
        }
        if let (Some(a), Some(b)) = (&clamps[0], &clamps[1]) {
            let n = self.state.x.len();
            if n < 4 {
                return Err(RodError::TooFewNodesForTwoClamps { num_nodes: n });
            }
            let (_, pa) = self.clamped_nodes(End::Start, a);
            let (_, pb) = self.clamped_nodes(End::End, b);
            let distance = (pb - pa).norm();
            let max: f64 = self.model.rest_len[1..n - 2].iter().sum();
            if distance > max * (1.0 + 1e-12) {
                return Err(RodError::Unreachable { distance, max });
            }
        }
        // Every term (obstacles) must accept the clamped edge at its target.
        for (k, end) in [End::Start, End::End].into_iter().enumerate() {
            if let Some(pose) = &clamps[k] {
                let (outer, inner) = self.clamped_nodes(end, pose);
                let nodes = [outer, inner];
                for term in &self.terms {
                    term.check_clamp(end, nodes)
                        .map_err(|reason| RodError::ClampRefused { end, reason })?;
                }
            }
        }
        Ok(())
    }

    pub(super) fn set_fixed(&mut self) {
        let n = self.state.x.len();
        let nd = 4 * n - 1;
        let is_fixed = |d: usize| {
            // Start clamp: node 0, θ0, node 1 (DOFs 0..=6); end clamp: node N-2, θ_{N-2},
            // node N-1 (DOFs 4(N-2)..4N-1).
            (self.clamps[0].is_some() && d < 7) || (self.clamps[1].is_some() && d >= 4 * (n - 2))
        };
        let mut changed = false;
        for d in 0..nd {
            let f = is_fixed(d);
            if self.ws.fixed[d] != f {
                changed = true;
                self.ws.fixed[d] = f;
            }
        }
        if changed {
            self.ws.factor_ok = false;
        }
    }
}
