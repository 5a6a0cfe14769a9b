//! Building a rod: the constructors (straight, from nodes, from a gripper pose) with their
//! checks, the reference frames and twists of the initial shape, and the discretised model
//! of the parameters.

use nalgebra::{Isometry3, Point3, Vector3};

use super::clamp::pose_is_finite;
use super::workspace::Workspace;
use super::{End, Rod};
use crate::energy::{Frame, Model, State, base_frames, default_director, raw_twist, transport};
use crate::error::RodError;
use crate::params::{RodParams, SolverSettings};

fn geometry_error(field: &'static str, rule: impl Into<String>) -> RodError {
    RodError::InvalidGeometry {
        field,
        rule: rule.into(),
    }
}

impl Rod {
    /// A straight rod at rest whose free length starts at `start` and runs along `direction`
    /// (normalised), without grippers. `start` is node 0, or with a held start
    /// ([`RodParams::held_ends`]) the start's clamp point, half an edge beyond node 0.
    ///
    /// The reference and material director `m1` of the first edge is `ẑ × t` normalised (for a
    /// rod along +x, `m1 = +y`, matching a gripper pose with identity rotation); the other edges'
    /// frames follow by parallel transport, so the rod is untwisted.
    ///
    /// # Errors
    /// [`RodError::Param`] for bad parameters; [`RodError::InvalidGeometry`] for a non-finite
    /// start or a zero / non-finite direction.
    pub fn straight(
        params: RodParams,
        start: Point3<f64>,
        direction: Vector3<f64>,
    ) -> Result<Rod, RodError> {
        params.validate()?;
        if !start.coords.iter().all(|v| v.is_finite()) {
            return Err(geometry_error("start", "all components must be finite"));
        }
        let n = direction.norm();
        if !(n.is_finite() && n > 0.0) {
            return Err(geometry_error(
                "direction",
                format!("must be finite and non-zero, got {direction:?}"),
            ));
        }
        let nodes = straight_nodes(&params, start, direction / n);
        Rod::from_nodes(params, &nodes)
    }

    /// A rod whose nodes are at `nodes` (rest shape still given by `params`: equal edges of
    /// length [`RodParams::edge_length`], natural curvature as set). Frames as in
    /// [`Rod::straight`], with zero twist angles.
    ///
    /// # Errors
    /// [`RodError::Param`] for bad parameters; [`RodError::InvalidGeometry`] if the number of
    /// nodes differs from `params.num_nodes`, a node is not finite, an edge has zero length or two
    /// consecutive edges fold back onto each other.
    pub fn from_nodes(params: RodParams, nodes: &[Point3<f64>]) -> Result<Rod, RodError> {
        Rod::from_nodes_with_director(params, nodes, None)
    }

    /// A straight rod at rest whose free length starts at `pose`'s position (as in
    /// [`Rod::straight`]) along its +x axis, with the first
    /// edge's material director `m1` along its +y axis: a rod already matching a gripper at
    /// `pose` on its start (see [`Rod::clamp`] for the convention).
    ///
    /// # Errors
    /// As [`Rod::straight`], or [`RodError::NonFinitePose`].
    pub fn straight_from_pose(params: RodParams, pose: &Isometry3<f64>) -> Result<Rod, RodError> {
        params.validate()?;
        if !pose_is_finite(pose) {
            let t = pose.translation.vector;
            let q = pose.rotation.coords;
            return Err(RodError::NonFinitePose {
                end: End::Start,
                translation: [t.x, t.y, t.z],
                quaternion: [q.x, q.y, q.z, q.w],
            });
        }
        let start = Point3::from(pose.translation.vector);
        let nodes = straight_nodes(&params, start, pose.rotation * Vector3::x());
        Rod::from_nodes_with_director(params, &nodes, Some(pose.rotation * Vector3::y()))
    }

    /// As [`Rod::from_nodes`], with the first edge's reference and material director `m1` set to
    /// the component of `m1_first` orthogonal to the first edge (default as in
    /// [`Rod::straight`] when `None`).
    ///
    /// # Errors
    /// As [`Rod::from_nodes`]; also if `m1_first` is (nearly) parallel to the first edge.
    pub fn from_nodes_with_director(
        params: RodParams,
        nodes: &[Point3<f64>],
        m1_first: Option<Vector3<f64>>,
    ) -> Result<Rod, RodError> {
        params.validate()?;
        let n = params.num_nodes;
        if nodes.len() != n {
            return Err(geometry_error(
                "nodes",
                format!("expected {n} nodes (params.num_nodes), got {}", nodes.len()),
            ));
        }
        if !nodes.iter().all(|p| p.coords.iter().all(|v| v.is_finite())) {
            return Err(geometry_error("nodes", "all coordinates must be finite"));
        }
        let ne = n - 1;
        let mut tangents = Vec::with_capacity(ne);
        for j in 0..ne {
            let e = nodes[j + 1] - nodes[j];
            let len = e.norm();
            if !(len > 1e-9 * params.edge_length()) {
                return Err(geometry_error(
                    "nodes",
                    format!("edge {j} has (near) zero length {len}"),
                ));
            }
            tangents.push(e / len);
        }
        let mut d1 = Vec::with_capacity(ne);
        match m1_first {
            None => d1.push(default_director(&tangents[0])),
            Some(m) => {
                let v = m - tangents[0] * m.dot(&tangents[0]);
                let len = v.norm();
                if !(len.is_finite() && len > 1e-9 * m.norm()) {
                    return Err(geometry_error(
                        "m1_first",
                        format!("must be finite and not parallel to the first edge, got {m:?}"),
                    ));
                }
                d1.push(v / len);
            }
        }
        for j in 1..ne {
            if tangents[j - 1].dot(&tangents[j]) < -1.0 + 1e-6 {
                return Err(geometry_error(
                    "nodes",
                    format!("edges {} and {j} fold back onto each other", j - 1),
                ));
            }
            let v = transport(&tangents[j - 1], &tangents[j], &d1[j - 1]);
            d1.push((v - tangents[j] * v.dot(&tangents[j])).normalize());
        }
        let mut state = State {
            x: nodes.to_vec(),
            theta: vec![0.0; ne],
            d1,
            twist: vec![0.0; n],
        };
        let mut frames = vec![Frame::default(); ne];
        base_frames(&state, &mut frames);
        for i in 1..ne {
            state.twist[i] = raw_twist(&frames[i - 1], &frames[i]);
        }
        let model = build_model(&params);
        let ws = Workspace::new(&state);
        Ok(Rod {
            params,
            model,
            settings: SolverSettings::default(),
            state,
            clamps: [None, None],
            terms: Vec::new(),
            lagged: Vec::new(),
            lag_start: Vec::new(),
            ws,
        })
    }
}

/// The nodes of a straight rod whose free length starts at `start` (a held start's clamp
/// point: node 0 lies half an edge behind it) along the unit vector `t`.
fn straight_nodes(params: &RodParams, start: Point3<f64>, t: Vector3<f64>) -> Vec<Point3<f64>> {
    let l = params.edge_length();
    let behind = if params.held_ends.start { 0.5 } else { 0.0 };
    (0..params.num_nodes)
        .map(|i| start + t * (l * (i as f64 - behind)))
        .collect()
}

/// Discretises the parameters.
fn build_model(p: &RodParams) -> Model {
    let n = p.num_nodes;
    let ne = n - 1;
    let l = p.edge_length();
    let rest_len = vec![l; ne];
    let mut vor_len = vec![0.0; n];
    for i in 1..ne {
        vor_len[i] = 0.5 * (rest_len[i - 1] + rest_len[i]);
    }
    let rho = p.linear_density();
    let mut mass = vec![0.0; n];
    for j in 0..ne {
        mass[j] += 0.5 * rho * rest_len[j];
        mass[j + 1] += 0.5 * rho * rest_len[j];
    }
    let k = p.natural_curvature;
    let kn = k.norm();
    let mut kappa_bar = vec![[0.0; 2]; n];
    if kn > 0.0 {
        for i in 1..ne {
            // A circular arc of curvature |k| turns by |k| l̄ per node: |κb| = 2 tan(|k| l̄ / 2).
            let mag = 2.0 * (0.5 * kn * vor_len[i]).tan();
            kappa_bar[i] = [k[0] / kn * mag, k[1] / kn * mag];
        }
    }
    let s = p.stiffness();
    Model {
        rest_len,
        vor_len,
        mass,
        kappa_bar,
        twist_bar: vec![0.0; n],
        ea: s.stretch,
        ei: s.bend,
        gj: s.twist,
        gravity: p.gravity,
    }
}
