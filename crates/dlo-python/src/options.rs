//! The planner's optional rules from Python values: `decision=`, `window=`,
//! `prior=` and `shape_filter=`, each a name (`"adaptive"`) or a dict of the rule's
//! fields (`{"kind": "adaptive", "min": 100}`), with the scenario layer's defaults
//! (`dlo run`'s) where a field is left out.
//!
//! Every error is a `ValueError` of the library's form, naming the user's field path
//! (`window.min`), the value and the rule.

use std::collections::BTreeSet;

use dlo_planner::{
    AdaptiveWindow, CableGeometry, ConstrainedDecision, DecisionRule, DiminishingRigidity,
    DofMotion, GoalTest, Prior, PriorUse, Regularisation, SampleSource, ShapeFilterConfig,
    WindowRule,
};
use dlo_scenario::spec::RigiditySpec;
use pyo3::conversion::FromPyObjectOwned;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::arrays;
use crate::errors::value_error;

/// A `ValueError` in the library's words: ``invalid parameter `field` = value: rule``.
pub(crate) fn invalid(field: &str, value: impl std::fmt::Display, rule: &str) -> PyErr {
    value_error(format!("invalid parameter `{field}` = {value}: {rule}"))
}

/// A Python value as its `repr`, for messages.
fn repr(obj: &Bound<'_, PyAny>) -> String {
    obj.repr()
        .map_or_else(|_| "?".to_owned(), |r| r.to_string_lossy().into_owned())
}

/// The fields of a dict option, taken one by one; [`Fields::finish`] refuses the
/// ones nobody took.
struct Fields<'py> {
    /// The option's name, e.g. `window`.
    name: String,
    dict: Bound<'py, PyDict>,
    taken: BTreeSet<String>,
}

impl<'py> Fields<'py> {
    fn new(name: &str, dict: Bound<'py, PyDict>) -> PyResult<Self> {
        for key in dict.keys() {
            if !key.is_instance_of::<PyString>() {
                return Err(invalid(name, repr(&key), "keys must be str"));
            }
        }
        Ok(Self {
            name: name.to_owned(),
            dict,
            taken: BTreeSet::new(),
        })
    }

    /// The user's path of field `key`, e.g. `window.min`.
    fn path(&self, key: &str) -> String {
        format!("{}.{key}", self.name)
    }

    /// Field `key` as it is, if given (`None` counts as not given).
    fn raw(&mut self, key: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.taken.insert(key.to_owned());
        Ok(self.dict.get_item(key)?.filter(|v| !v.is_none()))
    }

    /// Field `key` as a `T`, if given; `expected` says what it must be.
    fn take<T: FromPyObjectOwned<'py>>(
        &mut self,
        key: &str,
        expected: &str,
    ) -> PyResult<Option<T>> {
        match self.raw(key)? {
            None => Ok(None),
            Some(v) => v
                .extract::<T>()
                .map(Some)
                .map_err(|_| invalid(&self.path(key), repr(&v), expected)),
        }
    }

    /// Refuses any field not taken.
    fn finish(self) -> PyResult<()> {
        for key in self.dict.keys() {
            let key = key.to_string();
            if !self.taken.contains(&key) {
                let known: Vec<&str> = self.taken.iter().map(String::as_str).collect();
                return Err(value_error(format!(
                    "invalid parameter `{}`: unknown field `{key}`, expected one of {}",
                    self.name,
                    known.join(", ")
                )));
            }
        }
        Ok(())
    }
}

/// An option given as a name or a dict with an optional `kind`: its kind (one of
/// `kinds`; a dict without `kind` is `default_kind`) and, for a dict, its other
/// fields.
fn kind_and_fields<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    kinds: &[&str],
    default_kind: &str,
) -> PyResult<(String, Option<Fields<'py>>)> {
    let rule = || {
        let names: Vec<String> = kinds.iter().map(|k| format!("{k:?}")).collect();
        format!(
            "must be {} or a dict of the rule's fields",
            names.join(" or ")
        )
    };
    let check = |kind: String| {
        if kinds.contains(&kind.as_str()) {
            Ok(kind)
        } else {
            Err(invalid(name, format!("{kind:?}"), &rule()))
        }
    };
    if let Ok(kind) = obj.extract::<String>() {
        return Ok((check(kind)?, None));
    }
    let Ok(dict) = obj.cast::<PyDict>() else {
        return Err(invalid(name, repr(obj), &rule()));
    };
    let mut fields = Fields::new(name, dict.clone())?;
    let kind = fields
        .take::<String>("kind", &rule())?
        .unwrap_or_else(|| default_kind.to_owned());
    Ok((check(kind)?, Some(fields)))
}

/// `decision=`: `"constrained"` (the default, as `dlo run`'s), `"unconstrained"`,
/// or `{"kind": "constrained", "tracking_points": bool, "max_iterations": int}`.
pub(crate) fn decision(obj: Option<&Bound<'_, PyAny>>) -> PyResult<DecisionRule> {
    let Some(obj) = obj else {
        // dlo-scenario's `PlannerSpec::decision_rule` when a scenario gives none.
        return Ok(DecisionRule::Constrained(ConstrainedDecision::default()));
    };
    let (kind, fields) = kind_and_fields(
        obj,
        "decision",
        &["constrained", "unconstrained"],
        "constrained",
    )?;
    if kind == "unconstrained" {
        if let Some(fields) = fields {
            fields.finish()?;
        }
        return Ok(DecisionRule::Unconstrained);
    }
    let mut rule = ConstrainedDecision::default();
    if let Some(mut fields) = fields {
        if let Some(b) = fields.take::<bool>("tracking_points", "must be a bool")? {
            rule.tracking_points = b;
        }
        if let Some(n) = fields.take::<u32>(
            "max_iterations",
            "must be an int in 1..=1000 (a decision's solve is bounded)",
        )? {
            rule.max_iterations = n;
        }
        fields.finish()?;
    }
    Ok(DecisionRule::Constrained(rule))
}

/// `window=`: `"fixed"` (the default), `"adaptive"`, or `{"kind": "adaptive",
/// "min": int, "max_error": float, "keep": float}`. A `min` above half of `n_max`
/// (the default 200 with a short window) acts as that half, as in the library.
pub(crate) fn window(obj: Option<&Bound<'_, PyAny>>) -> PyResult<WindowRule> {
    let Some(obj) = obj else {
        return Ok(WindowRule::Fixed);
    };
    let (kind, fields) = kind_and_fields(obj, "window", &["fixed", "adaptive"], "adaptive")?;
    if kind == "fixed" {
        if let Some(fields) = fields {
            fields.finish()?;
        }
        return Ok(WindowRule::Fixed);
    }
    let mut w = AdaptiveWindow::default();
    if let Some(mut fields) = fields {
        if let Some(min) = fields.take::<usize>("min", "must be an int, at least 1")? {
            w.min = min;
        }
        if let Some(e) = fields.take::<f64>("max_error", "must be a number, finite and > 0")? {
            w.max_error = e;
        }
        if let Some(k) = fields.take::<f64>("keep", "must be a number in (0, 1)")? {
            w.keep = k;
        }
        fields.finish()?;
    }
    Ok(WindowRule::Adaptive(w))
}

/// `shape_filter=` (a dict of `ShapeFilterConfig`'s fields) and its shorthand
/// `tracker_std=` (`measurement_std`). `goal_confidence` left out is
/// `dlo_scenario::EVERY_SAMPLE_GOAL_CONFIDENCE` when the goal is tested after every
/// sample, else the library's 1, as `dlo run` gives a scenario without a
/// `shape_filter`.
pub(crate) fn shape_filter(
    obj: Option<&Bound<'_, PyAny>>,
    tracker_std: Option<f64>,
    goal_test: GoalTest,
) -> PyResult<ShapeFilterConfig> {
    let mut filter = ShapeFilterConfig::default();
    let mut confidence = None;
    let mut measurement_std = None;
    if let Some(obj) = obj {
        let Ok(dict) = obj.cast::<PyDict>() else {
            return Err(invalid(
                "shape_filter",
                repr(obj),
                "must be a dict of the shape filter's fields (measurement_std, model_error, \
                 process_std, gate, max_rejections, goal_confidence, samples)",
            ));
        };
        let mut fields = Fields::new("shape_filter", dict.clone())?;
        let number = "must be a number, finite and >= 0";
        measurement_std = fields.take::<f64>("measurement_std", number)?;
        if let Some(v) = fields.take::<f64>("model_error", number)? {
            filter.model_error = v;
        }
        filter.process_std = fields.take::<f64>("process_std", number)?;
        if let Some(v) = fields.take::<f64>("gate", "must be a number, finite and > 0")? {
            filter.gate = v;
        }
        if let Some(v) = fields.take::<u32>("max_rejections", "must be an int >= 0")? {
            filter.max_rejections = v;
        }
        confidence = fields.take::<f64>("goal_confidence", number)?;
        let samples = "must be \"estimate\" or \"observations\"";
        if let Some(s) = fields.take::<String>("samples", samples)? {
            filter.samples = match s.as_str() {
                "estimate" => SampleSource::Estimate,
                "observations" => SampleSource::Observations,
                _ => return Err(invalid("shape_filter.samples", format!("{s:?}"), samples)),
            };
        }
        fields.finish()?;
    }
    filter.measurement_std = match (tracker_std, measurement_std) {
        (Some(_), Some(_)) => {
            return Err(value_error(
                "invalid parameter `tracker_std`: given with `shape_filter.measurement_std`; \
                 give one of them",
            ));
        }
        (Some(v), None) | (None, Some(v)) => v,
        (None, None) => 0.0,
    };
    filter.goal_confidence = confidence.unwrap_or(match goal_test {
        GoalTest::EverySample => dlo_scenario::EVERY_SAMPLE_GOAL_CONFIDENCE,
        GoalTest::Decisions => ShapeFilterConfig::default().goal_confidence,
    });
    Ok(filter)
}

/// `prior["usage"]`: `"regularised"` (the default), `"start"`, `"alone"`, or
/// `{"kind": "regularised", "samples": float, "half_life": float}`.
fn prior_usage(obj: &Bound<'_, PyAny>) -> PyResult<PriorUse> {
    let (kind, fields) = kind_and_fields(
        obj,
        "prior.usage",
        &["regularised", "start", "alone"],
        "regularised",
    )?;
    let mut fields = fields;
    let usage = match kind.as_str() {
        "start" => PriorUse::Start,
        "alone" => PriorUse::Alone,
        _ => {
            let mut r = Regularisation::default();
            if let Some(f) = fields.as_mut() {
                if let Some(v) = f.take::<f64>("samples", "must be a number, finite and > 0")? {
                    r.samples = v;
                }
                if let Some(v) = f.take::<f64>("half_life", "must be a number > 0")? {
                    r.half_life = v;
                }
            }
            PriorUse::Regularised(r)
        }
    };
    if let Some(f) = fields {
        f.finish()?;
    }
    Ok(usage)
}

/// One entry of `prior["dofs"]`: a world axis name (`"x"`, `"y"`, `"z"` translate,
/// `"roll"`, `"pitch"`, `"yaw"` rotate about x, y, z) of gripper 0, a
/// `(gripper, name)` pair, or `{"kind": "translation" | "rotation", "axis": [ax, ay,
/// az], "gripper": int}`.
fn prior_dof(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<DofMotion> {
    const RULE: &str = "must be an axis name (\"x\", \"y\", \"z\", \"roll\", \"pitch\", \
                        \"yaw\"), a (gripper, name) pair, or a dict with kind, axis and gripper";
    let named = |gripper: usize, name: &str| {
        let (index, rotation) = match name {
            "x" => (0, false),
            "y" => (1, false),
            "z" => (2, false),
            "roll" => (0, true),
            "pitch" => (1, true),
            "yaw" => (2, true),
            _ => return Err(invalid(field, format!("{name:?}"), RULE)),
        };
        let mut axis = [0.0; 3];
        axis[index] = 1.0;
        Ok(if rotation {
            DofMotion::Rotation { gripper, axis }
        } else {
            DofMotion::Translation { gripper, axis }
        })
    };
    if let Ok(name) = obj.extract::<String>() {
        return named(0, &name);
    }
    if let Ok((gripper, name)) = obj.extract::<(usize, String)>() {
        return named(gripper, &name);
    }
    let Ok(dict) = obj.cast::<PyDict>() else {
        return Err(invalid(field, repr(obj), RULE));
    };
    let mut fields = Fields::new(field, dict.clone())?;
    let kind_rule = "must be \"translation\" or \"rotation\"";
    let kind = fields
        .take::<String>("kind", kind_rule)?
        .ok_or_else(|| invalid(&format!("{field}.kind"), "None", kind_rule))?;
    let axis = fields
        .take::<[f64; 3]>("axis", "must be three numbers")?
        .ok_or_else(|| invalid(&format!("{field}.axis"), "None", "must be three numbers"))?;
    let gripper = fields
        .take::<usize>("gripper", "must be an int >= 0")?
        .unwrap_or(0);
    fields.finish()?;
    match kind.as_str() {
        "translation" => Ok(DofMotion::Translation { gripper, axis }),
        "rotation" => Ok(DofMotion::Rotation { gripper, axis }),
        other => Err(invalid(
            &format!("{field}.kind"),
            format!("{other:?}"),
            kind_rule,
        )),
    }
}

/// `prior=`: the diminishing-rigidity prior, `{"kind": "diminishing-rigidity",
/// "grasps": [...], "dofs": [...], "point_arc_lengths": [...], "length": float,
/// "translation": float, "rotation": float, "usage": ...}` (see the
/// `PlannerConfig` docstring); `None`: no prior. `n_t` is the number of tracking
/// points.
pub(crate) fn prior(obj: Option<&Bound<'_, PyAny>>, n_t: usize) -> PyResult<Option<Prior>> {
    let Some(obj) = obj else {
        return Ok(None);
    };
    let (_, fields) = kind_and_fields(
        obj,
        "prior",
        &["diminishing-rigidity"],
        "diminishing-rigidity",
    )?;
    let Some(mut fields) = fields else {
        return Err(invalid(
            "prior",
            "\"diminishing-rigidity\"",
            "must be a dict with at least `grasps` and `dofs` (the cable's geometry)",
        ));
    };
    let defaults = RigiditySpec::default();
    let decay = format!(
        "must be finite and in [0, {}] (e-foldings over the cable's length)",
        RigiditySpec::MAX_DECAY
    );
    let constant = |fields: &mut Fields<'_>, key: &str, default: f64| -> PyResult<f64> {
        let k = fields.take::<f64>(key, &decay)?.unwrap_or(default);
        if k.is_finite() && (0.0..=RigiditySpec::MAX_DECAY).contains(&k) {
            Ok(k)
        } else {
            Err(invalid(&fields.path(key), k, &decay))
        }
    };
    let translation = constant(&mut fields, "translation", defaults.translation)?;
    let rotation = constant(&mut fields, "rotation", defaults.rotation)?;
    let length = fields.take::<f64>("length", "must be a number, finite and > 0")?;
    let arcs = fields
        .raw("point_arc_lengths")?
        .map(|a| arrays::vector(&a, Some(n_t), "prior.point_arc_lengths"))
        .transpose()?;
    let grasps = fields
        .raw("grasps")?
        .map(|g| arrays::vector(&g, None, "prior.grasps"))
        .transpose()?
        .ok_or_else(|| {
            invalid(
                "prior.grasps",
                "None",
                "required: the arc length at which each gripper holds the cable",
            )
        })?;
    let dofs = match fields.raw("dofs")? {
        None => {
            return Err(invalid(
                "prior.dofs",
                "None",
                "required: what each DOF of r does (e.g. [\"x\", \"y\", \"yaw\"])",
            ));
        }
        Some(list) => {
            let mut dofs = Vec::new();
            for (j, dof) in list.try_iter()?.enumerate() {
                dofs.push(prior_dof(&dof?, &format!("prior.dofs[{j}]"))?);
            }
            dofs
        }
    };
    let usage = match fields.raw("usage")? {
        None => defaults.usage,
        Some(u) => prior_usage(&u)?,
    };
    fields.finish()?;
    // The cable's length: given, or the tracking points' span.
    let length = match (length, &arcs) {
        (Some(l), _) => l,
        (None, Some(a)) => a.last().copied().unwrap_or(0.0) - a.first().copied().unwrap_or(0.0),
        (None, None) => {
            return Err(invalid(
                "prior.point_arc_lengths",
                "None",
                "give the tracking points' arc lengths or the cable's `length` (the points \
                 then spread evenly over it)",
            ));
        }
    };
    if !(length.is_finite() && length > 0.0) {
        return Err(invalid(
            "prior.length",
            length,
            "must be finite and > 0 (given, or the span of point_arc_lengths)",
        ));
    }
    // As dlo-scenario's `prior_for`: points evenly spaced from 0 to the length.
    let point_arc_lengths = arcs.unwrap_or_else(|| {
        (0..n_t)
            .map(|i| {
                if n_t > 1 {
                    length * i as f64 / (n_t - 1) as f64
                } else {
                    0.0
                }
            })
            .collect()
    });
    Ok(Some(Prior {
        model: DiminishingRigidity {
            translation: translation / length,
            rotation: rotation / length,
        },
        geometry: CableGeometry {
            point_arc_lengths,
            grasps,
            dofs,
        },
        usage,
    }))
}

/// `travel=` and `recovery=`: `"on"` or `True` (the rule with its defaults), `"off"`
/// or `False` (none), or a dict of the library type's fields, read by its serde form
/// (unknown fields refused). `Ok(None)` is off.
pub(crate) fn switched<T: serde::de::DeserializeOwned + Default>(
    obj: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<Option<T>> {
    let rule = "must be \"on\", \"off\", True, False or a dict of the rule's fields";
    if let Ok(on) = obj.cast::<pyo3::types::PyBool>() {
        return Ok(on.is_true().then(T::default));
    }
    if let Ok(s) = obj.extract::<String>() {
        return match s.as_str() {
            "on" => Ok(Some(T::default())),
            "off" => Ok(None),
            _ => Err(invalid(name, format!("{s:?}"), rule)),
        };
    }
    if obj.cast::<PyDict>().is_err() {
        return Err(invalid(name, repr(obj), rule));
    }
    let json = crate::convert::py_to_json(obj, name)?;
    serde_json::from_value(json)
        .map(Some)
        .map_err(|e| value_error(format!("invalid parameter `{name}`: {e}")))
}
