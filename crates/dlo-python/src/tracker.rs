//! `dlo.Tracker`: dlo-track's point-cloud tracker for a user's own camera and
//! segmentation: a chain (or a first cloud) in, one cloud per frame, the tracked
//! chain with its visibility and variance out.

use dlo_track::{Tracker, TrackerConfig};
use nalgebra::Point3;
use numpy::{PyArray1, PyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::{Map, Value};

use crate::arrays;
use crate::convert;
use crate::errors::value_error;

/// Tracks a cable as an ordered chain of nodes through point clouds (metres).
#[pyclass(name = "Tracker", module = "dlo")]
pub(crate) struct PyTracker {
    inner: Tracker,
}

#[pymethods]
impl PyTracker {
    /// A tracker starting from `initial`, an `(N, 3)` array of the chain's nodes in
    /// order (metres); `options` are `TrackerConfig`'s fields.
    #[new]
    #[pyo3(signature = (initial, **options))]
    fn new(initial: &Bound<'_, PyAny>, options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let config = config(options)?;
        let chain: Vec<Point3<f64>> = arrays::points(initial, None, "initial")?
            .chunks_exact(3)
            .map(|c| Point3::new(c[0], c[1], c[2]))
            .collect();
        let inner = Tracker::new(&chain, config).map_err(|e| value_error(e.to_string()))?;
        Ok(Self { inner })
    }

    /// A tracker whose first chain of `n_nodes` is found in `cloud` (its skeleton),
    /// spanning `expected_length` when given.
    #[staticmethod]
    #[pyo3(signature = (cloud, n_nodes, expected_length=None, **options))]
    fn from_cloud(
        py: Python<'_>,
        cloud: &Bound<'_, PyAny>,
        n_nodes: usize,
        expected_length: Option<f64>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let config = config(options)?;
        let cloud = read_cloud(cloud, config.max_input_points)?;
        let inner = py
            .detach(|| Tracker::from_cloud(&cloud, n_nodes, expected_length, config))
            .map_err(|e| value_error(e.to_string()))?;
        Ok(Self { inner })
    }

    /// Fits the chain to `cloud`, a `(P, 3)` float64 array of points on the cable's
    /// visible surface (any order; stray points allowed; NaN rows dropped), with
    /// `held`, a dict `{node index: (x, y, z)}` of gripper-held nodes, fixed
    /// exactly. Returns the chain as an `(N, 3)` array.
    #[pyo3(signature = (cloud, held=None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        cloud: &Bound<'py, PyAny>,
        held: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let cloud = read_cloud(cloud, self.inner.config().max_input_points)?;
        let held = read_held(held)?;
        let inner = &mut self.inner;
        py.detach(|| inner.update(&cloud, &held).map(|_| ()))
            .map_err(|e| value_error(e.to_string()))?;
        Ok(self.nodes(py))
    }

    /// The chain now, `(N, 3)`, metres.
    #[getter]
    fn nodes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let flat: Vec<f64> = self
            .inner
            .state()
            .nodes()
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect();
        let m = nalgebra::DMatrix::from_row_slice(flat.len() / 3, 3, &flat);
        arrays::matrix_out(py, &m)
    }

    /// Per node, in [0, 1]: how much of the cloud it explained at the last update
    /// (0 when hidden or lost).
    #[getter]
    fn visibility<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vector_out(py, self.inner.state().visibility())
    }

    /// Per node: its positional uncertainty (m², finite and positive).
    #[getter]
    fn variance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arrays::vector_out(py, self.inner.state().variance())
    }

    /// The mixture's variance σ² at the last update (m²).
    #[getter]
    fn sigma2(&self) -> f64 {
        self.inner.state().sigma2()
    }

    /// EM iterations of the last update.
    #[getter]
    fn iterations(&self) -> usize {
        self.inner.state().iterations()
    }

    /// Whether the last update lost the cable (the chain then kept, or rebuilt with
    /// `reinit_on_lost`).
    #[getter]
    fn lost(&self) -> bool {
        self.inner.state().is_lost()
    }

    /// The last update's events (lost, re-initialised, subsampled, ...), as dicts.
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::to_py(py, &self.inner.state().events())
    }

    /// The tracker's settings, as a dict of `TrackerConfig`'s fields.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::to_py(py, self.inner.config())
    }

    fn __repr__(&self) -> String {
        let s = self.inner.state();
        format!(
            "Tracker(nodes={}, sigma2={:.3e}, lost={})",
            s.nodes().len(),
            s.sigma2(),
            s.is_lost()
        )
    }
}

/// `TrackerConfig` from keyword options (every field optional, unknown names
/// refused by the library's serde form), checked.
fn config(options: Option<&Bound<'_, PyDict>>) -> PyResult<TrackerConfig> {
    let mut map = Map::new();
    for (k, v) in options.into_iter().flat_map(|o| o.iter()) {
        let key: String = k.extract()?;
        let value = convert::py_to_json(&v, &key)?;
        map.insert(key, value);
    }
    let config: TrackerConfig = serde_json::from_value(Value::Object(map))
        .map_err(|e| value_error(format!("invalid tracker option: {e}")))?;
    config.validate().map_err(|e| value_error(e.to_string()))?;
    Ok(config)
}

/// A `(P, 3)` cloud (P may be 0), refused above `limit` points before its entries
/// are copied.
fn read_cloud(obj: &Bound<'_, PyAny>, limit: usize) -> PyResult<Vec<[f64; 3]>> {
    let view = arrays::readonly(obj, "cloud")?;
    match view.shape() {
        [p, 3] if *p <= limit => {}
        [p, 3] => {
            return Err(value_error(format!(
                "`cloud` has {p} points: at most {limit} (`max_input_points`); subsample it"
            )));
        }
        shape => {
            return Err(value_error(format!(
                "`cloud` has shape {}: expected (P, 3)",
                arrays::shape_str(shape)
            )));
        }
    }
    Ok(arrays::row_major(&view)
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect())
}

/// `{index: (x, y, z)}` as the tracker's held nodes.
fn read_held(held: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(usize, Point3<f64>)>> {
    let mut out = Vec::new();
    for (k, v) in held.into_iter().flat_map(|h| h.iter()) {
        let index: usize = k.extract().map_err(|_| {
            value_error(format!(
                "`held` key {k}: must be a node index (an int >= 0)"
            ))
        })?;
        let p = arrays::vector(&v, Some(3), &format!("held[{index}]"))?;
        out.push((index, Point3::new(p[0], p[1], p[2])));
    }
    out.sort_by_key(|(i, _)| *i);
    Ok(out)
}
