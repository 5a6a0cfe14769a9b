//! numpy arrays in and out: any array-like of numbers in (read as float64 into the
//! library's flat row-major layout, borrowed without a copy where the array already
//! has it), C-ordered float64 arrays out.

use std::borrow::Cow;

use nalgebra::DMatrix;
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::value_error;

/// An array's shape and its entries in row-major (C) order.
pub(crate) struct Flat {
    /// The shape.
    pub(crate) shape: Vec<usize>,
    /// The entries, row-major.
    pub(crate) data: Vec<f64>,
}

/// `obj` as an aligned float64 array: itself if it is one, else
/// `numpy.require(obj, float64, "A")` (numpy copies only what it must); complex
/// values are refused. An unaligned
/// float64 array, e.g. one viewing a byte buffer at an odd offset, is copied too: Rust
/// may not read its memory as `f64`s.
fn as_f64_array<'py>(
    obj: &Bound<'py, PyAny>,
    field: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>()
        && a.getattr("flags")?.getattr("aligned")?.extract::<bool>()?
    {
        return Ok(a.clone());
    }
    let py = obj.py();
    let np = py.import("numpy")?;
    // numpy casts complex numbers to their real parts with only a warning.
    if np.call_method1("iscomplexobj", (obj,))?.is_truthy()? {
        return Err(value_error(format!(
            "`{field}` holds complex numbers: points and configurations must be real"
        )));
    }
    let converted = np
        .call_method1("require", (obj, np.getattr("float64")?, "A"))
        .map_err(|e| value_error(format!("`{field}` is not an array of numbers: {e}")))?;
    converted
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|e| value_error(format!("`{field}` is not an array of numbers: {e}")))
}

/// `obj` (any array-like of numbers) as a float64 array borrowed read-only: while
/// the borrow lives, no other safe Rust code can write to the array (rust-numpy's
/// borrow tracking), and the borrow outlives a release of the GIL. Python code that
/// writes to the array meanwhile is, as for any extension that releases the GIL,
/// the caller's race.
pub(crate) fn readonly<'py>(
    obj: &Bound<'py, PyAny>,
    field: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    as_f64_array(obj, field)?
        .try_readonly()
        .map_err(|e| value_error(format!("`{field}` cannot be read: {e}")))
}

/// The entries of `view` in row-major (C) order: the array's own memory when it is
/// C-contiguous and aligned, else a copy in ndarray's logical order.
pub(crate) fn row_major<'a>(view: &'a PyReadonlyArrayDyn<'_, f64>) -> Cow<'a, [f64]> {
    // `as_slice` also accepts Fortran order, whose memory order is not row-major:
    // anything but C order (a transpose, a slice) goes through the logical order.
    match view.as_slice() {
        Ok(s) if view.is_c_contiguous() => Cow::Borrowed(s),
        _ => Cow::Owned(view.as_array().iter().copied().collect()),
    }
}

/// Reads `obj` (any array-like of numbers) into its shape and row-major entries.
pub(crate) fn read(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<Flat> {
    let view = readonly(obj, field)?;
    Ok(Flat {
        shape: view.shape().to_vec(),
        data: row_major(&view).into_owned(),
    })
}

/// A shape as Python writes it, e.g. `(4, 3)` or `(6,)`.
pub(crate) fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Tracking points: an `(N_t, 3)` array or the flat `(3 N_t,)` layout
/// `[x0, y0, z0, x1, ...]`; `n_t` checks the count when known. Returns the flat
/// entries.
pub(crate) fn points(
    obj: &Bound<'_, PyAny>,
    n_t: Option<usize>,
    field: &str,
) -> PyResult<Vec<f64>> {
    let flat = read(obj, field)?;
    let ok = match flat.shape.as_slice() {
        [rows, 3] => n_t.is_none_or(|n| *rows == n) && *rows > 0,
        [len] => n_t.map_or(*len > 0 && len % 3 == 0, |n| *len == 3 * n),
        _ => false,
    };
    if ok {
        return Ok(flat.data);
    }
    let expected = match n_t {
        Some(n) => format!("({n}, 3) or ({},)", 3 * n),
        None => "(N_t, 3) with N_t >= 1".to_owned(),
    };
    Err(value_error(format!(
        "`{field}` has shape {}: expected {expected}",
        shape_str(&flat.shape)
    )))
}

/// A vector: a 1-D array, of length `len` when given.
pub(crate) fn vector(
    obj: &Bound<'_, PyAny>,
    len: Option<usize>,
    field: &str,
) -> PyResult<Vec<f64>> {
    let flat = read(obj, field)?;
    match (flat.shape.as_slice(), len) {
        ([n], Some(len)) if *n == len => Ok(flat.data),
        ([_], None) => Ok(flat.data),
        (shape, Some(len)) => Err(value_error(format!(
            "`{field}` has shape {}: expected ({len},)",
            shape_str(shape)
        ))),
        (shape, None) => Err(value_error(format!(
            "`{field}` has shape {}: expected a 1-D array",
            shape_str(shape)
        ))),
    }
}

/// A matrix: a 2-D array (borrowed with [`readonly`]), as `(rows, cols, row-major
/// entries)`; the entries are the array's own memory where [`row_major`] can give it.
pub(crate) fn matrix<'a>(
    view: &'a PyReadonlyArrayDyn<'_, f64>,
    field: &str,
) -> PyResult<(usize, usize, Cow<'a, [f64]>)> {
    match view.shape() {
        &[rows, cols] => Ok((rows, cols, row_major(view))),
        shape => Err(value_error(format!(
            "`{field}` has shape {}: expected a 2-D array (one row per sample)",
            shape_str(shape)
        ))),
    }
}

/// `ValueError` naming the first non-finite entry of a row-major `rows x cols` array.
pub(crate) fn check_finite(data: &[f64], cols: usize, field: &str) -> PyResult<()> {
    match data.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) => Err(value_error(format!(
            "`{field}`[{}, {}] = {}: must be finite",
            k / cols.max(1),
            k % cols.max(1),
            data[k]
        ))),
    }
}

/// A new 1-D float64 array holding `values`.
pub(crate) fn vector_out<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, values)
}

/// A new C-ordered 2-D float64 array equal to `m`.
pub(crate) fn matrix_out<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}
