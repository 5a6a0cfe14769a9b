//! An observation from Python values: the tracking points, the gripper
//! configuration, the contacts, the visibility flags and the obstacle constraints,
//! as `Planner.step` takes them as arguments and `Planner.run`'s `observe()` returns
//! them (a tuple or a dict of `step`'s argument names).
//!
//! Everything is checked here, before the planner sees it: a wrong shape, a
//! non-finite value or an index out of range is a `ValueError` naming the argument
//! (and the entry), and the planner is left as it was.

use dlo_planner::{
    ConstraintKind, Constraints, LinearConstraint, Observation, ObstacleId, PointClearance,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::arrays::{self, shape_str};
use crate::errors::value_error;

/// The names `observe()`'s dict may hold: `step`'s arguments.
const KEYS: [&str; 11] = [
    "points",
    "r",
    "contacts",
    "visible",
    "a",
    "b",
    "row_ids",
    "gaps",
    "normals",
    "gap_points",
    "gap_obstacles",
];

/// An observation's parts as Python gave them; `None` where not given.
#[derive(Default)]
pub(crate) struct ObservationArgs<'py> {
    /// The tracking points, `(N_t, 3)` or `(3 N_t,)`.
    pub(crate) points: Option<Bound<'py, PyAny>>,
    /// The gripper configuration, `(m,)`.
    pub(crate) r: Option<Bound<'py, PyAny>>,
    /// The obstacle ids touched now.
    pub(crate) contacts: Option<Bound<'py, PyAny>>,
    /// One flag per tracking point.
    pub(crate) visible: Option<Bound<'py, PyAny>>,
    /// The constraint rows `a`, `(rows, m)`.
    pub(crate) a: Option<Bound<'py, PyAny>>,
    /// Their bounds `b`, `(rows,)`.
    pub(crate) b: Option<Bound<'py, PyAny>>,
    /// Their ids (`ConstraintKind::Other`), `(rows,)`.
    pub(crate) row_ids: Option<Bound<'py, PyAny>>,
    /// Tracking points' gaps to obstacles, `(k,)`.
    pub(crate) gaps: Option<Bound<'py, PyAny>>,
    /// The obstacles' outward unit normals there, `(k, 3)`.
    pub(crate) normals: Option<Bound<'py, PyAny>>,
    /// Which tracking point each gap is of, `(k,)`.
    pub(crate) gap_points: Option<Bound<'py, PyAny>>,
    /// Which obstacle each gap is to, `(k,)`.
    pub(crate) gap_obstacles: Option<Bound<'py, PyAny>>,
}

/// `obj` as a list of non-negative ints (ids or indices), `len` of them if given.
fn ints(obj: &Bound<'_, PyAny>, len: Option<usize>, field: &str) -> PyResult<Vec<usize>> {
    let v: Vec<usize> = obj
        .extract()
        .map_err(|_| value_error(format!("`{field}` must be a sequence of ints >= 0")))?;
    match len {
        Some(len) if v.len() != len => Err(value_error(format!(
            "`{field}` has {} entries, expected {len}",
            v.len()
        ))),
        _ => Ok(v),
    }
}

/// `ValueError` naming the first non-finite entry of a vector.
fn check_finite_vector(values: &[f64], field: &str) -> PyResult<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(value_error(format!(
            "`{field}`[{i}] = {}: must be finite",
            values[i]
        ))),
    }
}

/// A `(rows, cols)` matrix (an empty 1-D array is zero rows), row-major.
fn rows(obj: &Bound<'_, PyAny>, cols: usize, field: &str, what: &str) -> PyResult<Vec<f64>> {
    let flat = arrays::read(obj, field)?;
    match flat.shape.as_slice() {
        [0] => Ok(Vec::new()),
        [_, c] if *c == cols => {
            arrays::check_finite(&flat.data, cols, field)?;
            Ok(flat.data)
        }
        shape => Err(value_error(format!(
            "`{field}` has shape {}: expected (rows, {cols}), {what}",
            shape_str(shape)
        ))),
    }
}

impl<'py> ObservationArgs<'py> {
    /// `observe()`'s answer: `(points, r)`, `(points, r, contacts)`, or a dict with
    /// `step`'s argument names (`points` and `r` required).
    pub(crate) fn from_observed(value: &Bound<'py, PyAny>) -> PyResult<Self> {
        const EXPECTED: &str =
            "expected (points, r), (points, r, contacts) or a dict of step's arguments";
        if let Ok(dict) = value.cast::<PyDict>() {
            let mut args = Self::default();
            for (key, item) in dict.iter() {
                let key: String = key.extract().map_err(|_| {
                    value_error("`observe()` returned a dict whose keys are not all str")
                })?;
                let slot = match key.as_str() {
                    "points" => &mut args.points,
                    "r" => &mut args.r,
                    "contacts" => &mut args.contacts,
                    "visible" => &mut args.visible,
                    "a" => &mut args.a,
                    "b" => &mut args.b,
                    "row_ids" => &mut args.row_ids,
                    "gaps" => &mut args.gaps,
                    "normals" => &mut args.normals,
                    "gap_points" => &mut args.gap_points,
                    "gap_obstacles" => &mut args.gap_obstacles,
                    other => {
                        return Err(value_error(format!(
                            "`observe()` returned a dict with the unknown key {other:?}: \
                             expected some of {}",
                            KEYS.join(", ")
                        )));
                    }
                };
                *slot = (!item.is_none()).then_some(item);
            }
            if args.points.is_none() || args.r.is_none() {
                return Err(value_error(
                    "`observe()` returned a dict without `points` and `r`: both are required",
                ));
            }
            return Ok(args);
        }
        let tuple = value.cast::<PyTuple>().map_err(|_| {
            value_error(format!(
                "`observe()` must return a tuple or a dict: {EXPECTED}"
            ))
        })?;
        let item = |i: usize| -> PyResult<Option<Bound<'py, PyAny>>> {
            let v = tuple.get_item(i)?;
            Ok((!v.is_none()).then_some(v))
        };
        match tuple.len() {
            2 | 3 => Ok(Self {
                points: item(0)?,
                r: item(1)?,
                contacts: if tuple.len() == 3 { item(2)? } else { None },
                ..Self::default()
            }),
            n => Err(value_error(format!(
                "`observe()` returned a tuple of {n} items: {EXPECTED}"
            ))),
        }
    }

    /// The library's observation for a planner of `m` DOF and `n_t` tracking points.
    pub(crate) fn observation(&self, m: usize, n_t: usize) -> PyResult<Observation> {
        let (Some(points), Some(r)) = (&self.points, &self.r) else {
            return Err(value_error("`points` and `r` are required"));
        };
        let points = arrays::points(points, Some(n_t), "points")?;
        let r = arrays::vector(r, Some(m), "r")?;
        let visible = self
            .visible
            .as_ref()
            .map(|v| {
                let flags: Vec<bool> = v.extract().map_err(|_| {
                    value_error("`visible` must be a sequence of bools, one per tracking point")
                })?;
                if flags.len() == n_t {
                    Ok(flags)
                } else {
                    Err(value_error(format!(
                        "`visible` has {} flags, expected one per tracking point ({n_t})",
                        flags.len()
                    )))
                }
            })
            .transpose()?;
        let seen = |i: usize| visible.as_ref().is_none_or(|v| v[i]);
        if let Some(k) = (0..points.len()).find(|&k| seen(k / 3) && !points[k].is_finite()) {
            return Err(value_error(format!(
                "`points`[{}, {}] = {}: a visible tracking point must be finite (mark a \
                 point the tracker lost with visible=)",
                k / 3,
                k % 3,
                points[k]
            )));
        }
        check_finite_vector(&r, "r")?;
        let mut obs = Observation::from_slices(&points, &r);
        if let Some(flags) = visible {
            obs = obs.with_visible(flags);
        }
        if let Some(c) = &self.contacts {
            let ids = ints(c, None, "contacts")?;
            obs = obs.with_contacts(ids.into_iter().map(ObstacleId).collect::<Vec<_>>());
        }
        if let Some(c) = self.constraints(m, n_t)? {
            obs = obs.with_constraints(c);
        }
        Ok(obs)
    }

    /// The obstacle constraints, if any part of them was given.
    fn constraints(&self, m: usize, n_t: usize) -> PyResult<Option<Constraints>> {
        let mut c = Constraints::default();
        let mut given = false;
        match (&self.a, &self.b) {
            (None, None) => {
                if self.row_ids.is_some() {
                    return Err(value_error("`row_ids` given without the rows `a` and `b`"));
                }
            }
            (Some(_), None) | (None, Some(_)) => {
                return Err(value_error(
                    "`a` and `b` go together: the constraint rows a · dr <= b need both",
                ));
            }
            (Some(a), Some(b)) => {
                given = true;
                let a = rows(a, m, "a", "one row per constraint a · dr <= b")?;
                let k = a.len() / m.max(1);
                let b = arrays::vector(b, Some(k), "b")?;
                check_finite_vector(&b, "b")?;
                let ids = match &self.row_ids {
                    Some(ids) => ints(ids, Some(k), "row_ids")?,
                    None => (0..k).collect(),
                };
                for (i, (row, bound)) in a.chunks_exact(m).zip(b).enumerate() {
                    let kind = ConstraintKind::Other { id: ids[i] };
                    c.rows.push(LinearConstraint::new(kind, row, bound));
                }
            }
        }
        match (&self.gaps, &self.normals) {
            (None, None) => {
                if self.gap_points.is_some() || self.gap_obstacles.is_some() {
                    return Err(value_error(
                        "`gap_points` or `gap_obstacles` given without `gaps` and `normals`",
                    ));
                }
            }
            (Some(_), None) | (None, Some(_)) => {
                return Err(value_error(
                    "`gaps` and `normals` go together: a tracking point's clearance needs both",
                ));
            }
            (Some(gaps), Some(normals)) => {
                given = true;
                let gaps = arrays::vector(gaps, None, "gaps")?;
                check_finite_vector(&gaps, "gaps")?;
                let k = gaps.len();
                let normals = rows(normals, 3, "normals", "one outward normal per gap")?;
                if normals.len() != 3 * k {
                    return Err(value_error(format!(
                        "`normals` has {} rows, expected one per gap ({k})",
                        normals.len() / 3
                    )));
                }
                let points = match &self.gap_points {
                    Some(p) => ints(p, Some(k), "gap_points")?,
                    None if k == n_t => (0..n_t).collect(),
                    None => {
                        return Err(value_error(format!(
                            "`gap_points` = None: required unless `gaps` has one entry per \
                             tracking point ({n_t}); it has {k}"
                        )));
                    }
                };
                if let Some((i, p)) = points.iter().enumerate().find(|(_, p)| **p >= n_t) {
                    return Err(value_error(format!(
                        "`gap_points`[{i}] = {p}: must be a tracking point index below {n_t}"
                    )));
                }
                let obstacles = match &self.gap_obstacles {
                    Some(o) => ints(o, Some(k), "gap_obstacles")?,
                    None => vec![0; k],
                };
                for i in 0..k {
                    c.points.push(PointClearance {
                        point: points[i],
                        obstacle: ObstacleId(obstacles[i]),
                        gap: gaps[i],
                        normal: [normals[3 * i], normals[3 * i + 1], normals[3 * i + 2]],
                    });
                }
            }
        }
        Ok(given.then_some(c))
    }
}
