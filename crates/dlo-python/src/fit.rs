//! `dlo.fit`: one estimator fitted on a batch of samples `(dR, dC)`, and `dlo.mse`.

use dlo_jacobian::{EstimatorConfig, EstimatorKind, FitReport, SampleWindow, record};
use nalgebra::DMatrix;
use numpy::{PyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::{Map, Value};

use crate::arrays;
use crate::convert;
use crate::errors::{self, value_error};

/// The estimators' names, in the library's order.
pub(crate) fn estimator_names() -> Vec<&'static str> {
    EstimatorKind::ALL.iter().map(|k| k.name()).collect()
}

/// The estimator `name` with `options` (its configuration's fields, every one
/// optional) read by the library's serde form, unknown fields refused.
pub(crate) fn estimator_config(
    name: &str,
    options: Option<&Bound<'_, PyDict>>,
) -> PyResult<EstimatorConfig> {
    let kind = EstimatorKind::from_name(name).map_err(|e| errors::jacobian(&e))?;
    let mut map = Map::new();
    if let Some(options) = options {
        for (k, v) in options.iter() {
            let key: String = k.extract()?;
            if key == "kind" {
                return Err(value_error(
                    "invalid option `kind`: name the estimator with `estimator=`",
                ));
            }
            let value = convert::py_to_json(&v, &key)?;
            map.insert(key, value);
        }
    }
    map.insert("kind".into(), Value::String(kind.name().into()));
    serde_json::from_value(Value::Object(map))
        .map_err(|e| value_error(format!("invalid options for estimator `{name}`: {e}")))
}

/// A fitted model: `G` (`m x d`, `dr = G dc`), the forward Jacobian `A` (`d x m`,
/// `dc = A dr`) where the estimator has one, and the fit report.
#[pyclass(name = "Fit", module = "dlo", frozen)]
pub(crate) struct PyFit {
    /// The inverse model `G`, shape `(m, d)`.
    #[pyo3(get, name = "G")]
    g: Py<PyArray2<f64>>,
    /// The forward Jacobian `A`, shape `(d, m)`, or `None` (the inverse least squares
    /// has none).
    #[pyo3(get, name = "A")]
    a: Option<Py<PyArray2<f64>>>,
    /// The fit report: `samples`, `rank`, `condition_number`, `residual_rms`,
    /// `recomputed_statistics`.
    #[pyo3(get)]
    report: Py<PyDict>,
    /// The estimator's name.
    #[pyo3(get)]
    estimator: &'static str,
}

#[pymethods]
impl PyFit {
    fn __repr__(&self, py: Python<'_>) -> String {
        let shape = self.g.bind(py).shape().to_vec();
        format!(
            "Fit(estimator={:?}, G shape {}, A {}, report={})",
            self.estimator,
            arrays::shape_str(&shape),
            if self.a.is_some() { "given" } else { "None" },
            self.report.bind(py)
        )
    }
}

/// What the fit produced, before it becomes Python objects.
struct Fitted {
    g: DMatrix<f64>,
    a: Option<DMatrix<f64>>,
    report: FitReport,
    name: &'static str,
}

/// Pushes every sample (row) into a window of their number and fits once.
fn fit_rows(
    config: &EstimatorConfig,
    (n, m, d): (usize, usize, usize),
    dr: &[f64],
    dc: &[f64],
) -> Result<Fitted, dlo_jacobian::JacobianError> {
    let mut estimator = config.build(m, d)?;
    let mut window = SampleWindow::new(m, d, n)?;
    for (r, c) in dr.chunks_exact(m).zip(dc.chunks_exact(d)) {
        record(&mut window, estimator.as_mut(), r, c)?;
    }
    let report = estimator.refit(&window)?;
    let g = estimator
        .inverse()
        .cloned()
        .ok_or_else(|| dlo_jacobian::JacobianError::Numerical {
            stage: "fit",
            detail: "the estimator returned no model after a successful refit".into(),
        })?;
    Ok(Fitted {
        g,
        a: estimator.forward().cloned(),
        report,
        name: estimator.name(),
    })
}

/// Fits `estimator` on the samples `dR` (`(n, m)`, gripper increments) and `dC`
/// (`(n, d)`, tracking-point increments, `d = 3 N_t`), one row per sample, and
/// returns a `Fit`: `G` (`(m, d)`, `dr = G dc`), `A` (`(d, m)`, `dc = A dr`, or None
/// for the inverse least squares) and `report`.
///
/// `options` are the estimator configuration's fields (e.g. `rcond=1e-6`; unknown
/// ones raise ValueError). C-ordered float64 arrays are read in place while the GIL
/// is released: another thread must not write to them during the call. The inverse
/// least squares ("inverse-ls", the thesis's eq. 2.10) is the minimum-norm solution
/// of `dC G^T = dR`, as numpy.linalg.lstsq. Raises ValueError for bad input and
/// FitError when the samples do not determine a model.
#[pyfunction]
#[pyo3(signature = (dR, dC, estimator="inverse-ls", **options))]
#[allow(non_snake_case)]
pub(crate) fn fit(
    py: Python<'_>,
    dR: &Bound<'_, PyAny>,
    dC: &Bound<'_, PyAny>,
    estimator: &str,
    options: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyFit> {
    let config = estimator_config(estimator, options)?;
    // Borrowed, not copied, when C-ordered float64: a copy of `dC` (10 MB at n = 5000,
    // N_t = 85) cost more in page faults than in copying, as glibc handed the heap
    // grown for it and the window back to the system after every call.
    let dr_view = arrays::readonly(dR, "dR")?;
    let (n, m, dr) = arrays::matrix(&dr_view, "dR")?;
    let dc_view = arrays::readonly(dC, "dC")?;
    let (n_c, d, dc) = arrays::matrix(&dc_view, "dC")?;
    if n != n_c {
        return Err(value_error(format!(
            "`dR` has {n} rows and `dC` {n_c}: one row per sample in both"
        )));
    }
    for (field, value) in [("samples", n), ("m", m), ("d", d)] {
        if value == 0 {
            return Err(value_error(format!(
                "invalid parameter `{field}` = 0: must be at least 1 (dR is (n, m), dC is (n, d))"
            )));
        }
    }
    arrays::check_finite(&dr, m, "dR")?;
    // `dC` is not scanned ahead (a pass over 10 MB at n = 5000, N_t = 85, some 5 % of
    // the fit): `record` checks every sample before it uses it, so a non-finite
    // entry fails the fit, and only then is it looked for, so that the error names
    // its row and column and comes ahead of any other, as from a scan first.
    let fitted = py
        .detach(|| fit_rows(&config, (n, m, d), &dr, &dc))
        .map_err(|e| match arrays::check_finite(&dc, d, "dC") {
            Err(non_finite) => non_finite,
            Ok(()) => errors::jacobian(&e),
        })?;
    let report = convert::to_py(py, &fitted.report)?.cast_into::<PyDict>()?;
    Ok(PyFit {
        g: arrays::matrix_out(py, &fitted.g).unbind(),
        a: fitted.a.map(|a| arrays::matrix_out(py, &a).unbind()),
        report: report.unbind(),
        estimator: fitted.name,
    })
}

/// `mse(c_C, c_D)` of eq. 2.13: the mean over tracking points of the squared
/// distance (a third of scikit-learn's `mean_squared_error` on `(N_t, 3)` arrays).
#[pyfunction]
pub(crate) fn mse(current: &Bound<'_, PyAny>, desired: &Bound<'_, PyAny>) -> PyResult<f64> {
    let c = arrays::points(current, None, "current")?;
    let d = arrays::points(desired, Some(c.len() / 3), "desired")?;
    dlo_planner::mse(&c, &d).map_err(|e| value_error(e.to_string()))
}
