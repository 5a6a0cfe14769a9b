//! JSON-like values across the boundary: the libraries' serde types out as Python
//! dicts and lists, keyword options in as `serde_json` values.
//!
//! Out, a value goes through its serde (JSON) form, so a dict has the same keys and
//! numbers as the library's JSON files (`summary.json`); non-finite numbers are
//! `None` there, as serde_json writes them. In, keyword options (`estimator_options`,
//! `dlo.fit(**options)`) become a JSON object that the library's serde types read,
//! with their own defaults and unknown-field checks.

use dlo_planner::Failure;
use pyo3::IntoPyObjectExt;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde::Serialize;
use serde_json::{Map, Number, Value};

use crate::errors::value_error;

/// `value` as Python objects through its serde form.
pub(crate) fn to_py<'py>(py: Python<'py>, value: &impl Serialize) -> PyResult<Bound<'py, PyAny>> {
    let json = serde_json::to_value(value)
        .map_err(|e| value_error(format!("cannot convert a result to Python: {e}")))?;
    json_to_py(py, &json)
}

/// A JSON value as Python objects: dicts, lists, str, int, float, bool, None.
pub(crate) fn json_to_py<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_bound_py_any(py)?,
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_bound_py_any(py)?
            } else if let Some(u) = n.as_u64() {
                u.into_bound_py_any(py)?
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py)?
            }
        }
        Value::String(s) => s.into_bound_py_any(py)?,
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(json_to_py(py, item)?)?;
            }
            list.into_any()
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (k, v) in map {
                dict.set_item(k, json_to_py(py, v)?)?;
            }
            dict.into_any()
        }
    })
}

/// A planner failure as a dict: `kind` (the variant, e.g. `"Stalled"`), `message`
/// (the library's text) and the variant's fields.
pub(crate) fn failure<'py>(py: Python<'py>, failure: &Failure) -> PyResult<Bound<'py, PyDict>> {
    let json = serde_json::to_value(failure)
        .map_err(|e| value_error(format!("cannot convert a failure to Python: {e}")))?;
    let dict = PyDict::new(py);
    match json {
        // serde's external tagging: { "Variant": { fields } }.
        Value::Object(map) => {
            for (kind, fields) in map {
                dict.set_item("kind", kind)?;
                if let Value::Object(fields) = fields {
                    for (k, v) in fields {
                        dict.set_item(k, json_to_py(py, &v)?)?;
                    }
                }
            }
        }
        Value::String(kind) => dict.set_item("kind", kind)?,
        _ => {}
    }
    dict.set_item("message", failure.to_string())?;
    Ok(dict)
}

/// A Python value (None, bool, int, float, str, list, tuple, dict with str keys, or
/// anything with `tolist()`, such as a numpy array) as JSON; `field` names it in
/// errors.
pub(crate) fn py_to_json(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<Value> {
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if obj.is_instance_of::<PyInt>() {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(Value::Number(i.into()));
        }
        if let Ok(u) = obj.extract::<u64>() {
            return Ok(Value::Number(u.into()));
        }
        return Err(value_error(format!(
            "`{field}` = {obj}: integer out of range"
        )));
    }
    if obj.is_instance_of::<PyFloat>() {
        let v: f64 = obj.extract()?;
        return Number::from_f64(v)
            .map(Value::Number)
            .ok_or_else(|| value_error(format!("`{field}` = {v}: must be finite")));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.to_str()?.to_owned()));
    }
    if let Ok(dict) = obj.cast::<PyDict>() {
        let mut map = Map::new();
        for (k, v) in dict.iter() {
            let key: String = k
                .extract()
                .map_err(|_| value_error(format!("`{field}`: keys must be str, got {k}")))?;
            let value = py_to_json(&v, &format!("{field}.{key}"))?;
            map.insert(key, value);
        }
        return Ok(Value::Object(map));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, item) in obj.try_iter()?.enumerate() {
            items.push(py_to_json(&item?, &format!("{field}[{i}]"))?);
        }
        return Ok(Value::Array(items));
    }
    if obj.hasattr("tolist")? {
        return py_to_json(&obj.call_method0("tolist")?, field);
    }
    Err(PyTypeError::new_err(format!(
        "`{field}`: cannot use a value of type {} as an option",
        obj.get_type().name()?
    )))
}
