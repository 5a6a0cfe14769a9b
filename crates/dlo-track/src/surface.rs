//! The camera model: where the visible surface of the tube lies relative to the
//! centreline node, so that the mixture's centroids sit on the surface the camera
//! sees while the nodes stay on the centreline.
//!
//! A depth camera sees only the half of the tube facing it. Sampled evenly across
//! the image, that half's mean lies `π r / 4` from the centreline, along the part of
//! the viewing direction normal to the cable's tangent. Each centroid is its node
//! plus that offset; the nodes are fitted, the offset follows them.

use nalgebra::Vector3;

use crate::config::TrackerConfig;

/// The viewing geometry of [`TrackerConfig`], normalised once.
#[derive(Debug, Clone)]
pub(crate) struct View {
    /// Unit direction toward an orthographic camera.
    dir: Vector3<f64>,
    /// A perspective camera's position, when given.
    camera: Option<Vector3<f64>>,
    /// Distance of the visible surface's mean from the centreline, metres.
    offset: f64,
}

impl View {
    pub(crate) fn new(config: &TrackerConfig) -> Self {
        let d = Vector3::from(config.view_direction);
        Self {
            dir: d / d.norm(),
            camera: config.camera_position.map(Vector3::from),
            offset: config.surface_offset,
        }
    }

    /// Unit direction from `p` toward the camera.
    fn toward_camera(&self, p: &Vector3<f64>) -> Vector3<f64> {
        match self.camera {
            Some(c) => (c - p).try_normalize(1e-12).unwrap_or(self.dir),
            None => self.dir,
        }
    }

    /// The offset of every node's centroid from the node, from the chain's tangents.
    pub(crate) fn offsets(&self, nodes: &[Vector3<f64>], out: &mut [Vector3<f64>]) {
        let n = nodes.len();
        for i in 0..n {
            if self.offset == 0.0 {
                out[i] = Vector3::zeros();
                continue;
            }
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let v = self.toward_camera(&nodes[i]);
            let normal = match (nodes[b] - nodes[a]).try_normalize(1e-12) {
                Some(t) => (v - t * t.dot(&v)).try_normalize(1e-3).unwrap_or(v),
                None => v,
            };
            out[i] = normal * self.offset;
        }
    }
}
