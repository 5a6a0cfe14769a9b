//! Reading scenario files: RON parsing with positions, and validation that names the
//! field, the value and the rule.

mod auto_goals;
mod camera;

pub(crate) use camera::validate_camera;

use std::path::{Path, PathBuf};

use crate::error::ScenarioError;
use crate::limits::{self, at_most};
use crate::spec::{
    Dof, EstimatorSpec, GoalsSpec, GripperSpec, MassSpec, NoiseSpec, ObstacleSpec, PlannerSpec,
    PoseSpec, PriorSpec, RigiditySpec, Scenario, ShapeSpec, ShearSpec,
};

/// The scenarios shipped with dlo, embedded in the binary: `(name, file name, text)`:
/// the thesis's Tasks A, B and C, and our two-gripper Task D.
pub const BUILTIN: &[(&str, &str, &str)] = &[
    (
        "task-a",
        "task_a.ron",
        include_str!("../../../scenarios/task_a.ron"),
    ),
    (
        "task-b",
        "task_b.ron",
        include_str!("../../../scenarios/task_b.ron"),
    ),
    (
        "task-c",
        "task_c.ron",
        include_str!("../../../scenarios/task_c.ron"),
    ),
    (
        "task-d",
        "task_d.ron",
        include_str!("../../../scenarios/task_d.ron"),
    ),
];

/// A parsed, validated scenario and where it came from.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The scenario.
    pub scenario: Scenario,
    /// Folder that relative paths in the file are resolved against (`None` for
    /// built-in scenarios: the current folder).
    pub base_dir: Option<PathBuf>,
    /// Where it came from: a path, or `builtin:<name>`.
    pub origin: String,
}

/// Loads the scenario file at `spec` if there is such a file, else a built-in task
/// by name (`task-a` to `task-d`, also `task_c`, `c`), else reports the path.
///
/// # Errors
/// A missing or unreadable file, a RON syntax error (with line and column), an
/// unknown field, or a value out of range.
pub fn load(spec: &str) -> Result<LoadedScenario, ScenarioError> {
    // A file of that name wins over a built-in name (the origin says which was used).
    if Path::new(spec).is_file() {
        return load_file(Path::new(spec));
    }
    if let Some((name, _, text)) = find_builtin(spec) {
        let origin = format!("builtin:{name}");
        let scenario = parse(text, &origin)?;
        return Ok(LoadedScenario {
            scenario,
            base_dir: None,
            origin,
        });
    }
    let path = Path::new(spec);
    if !path.exists() && !spec.contains(['/', '.']) {
        return Err(ScenarioError::UnknownTask {
            name: spec.to_string(),
            known: BUILTIN
                .iter()
                .map(|(n, _, _)| *n)
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    load_file(path)
}

/// Loads a scenario file.
///
/// # Errors
/// As [`load`].
pub fn load_file(path: &Path) -> Result<LoadedScenario, ScenarioError> {
    let text = crate::limits::read_text(path).map_err(|source| ScenarioError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let origin = path.display().to_string();
    let scenario = parse(&text, &origin)?;
    Ok(LoadedScenario {
        scenario,
        base_dir: path.parent().map(Path::to_path_buf),
        origin,
    })
}

fn find_builtin(spec: &str) -> Option<&'static (&'static str, &'static str, &'static str)> {
    let key = spec.trim().to_ascii_lowercase().replace('_', "-");
    let key = key.strip_suffix(".ron").unwrap_or(&key);
    BUILTIN.iter().find(|(name, _, _)| {
        *name == key || name.strip_prefix("task-") == Some(key) || format!("task-{key}") == *name
    })
}

/// Parses and validates scenario text; `origin` names it in messages.
///
/// # Errors
/// A syntax error (with line and column), an unknown field, or a value out of range.
pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let scenario: Scenario = ron::Options::default()
        .with_default_extension(
            ron::extensions::Extensions::UNWRAP_VARIANT_NEWTYPES
                | ron::extensions::Extensions::IMPLICIT_SOME,
        )
        .from_str(text)
        .map_err(|e| ScenarioError::Syntax {
            origin: origin.to_string(),
            line: e.span.start.line,
            column: e.span.start.col,
            message: syntax_message(text, e.span.start.line, e.span.start.col, &e.code),
        })?;
    validate(&scenario)?;
    Ok(scenario)
}

/// The parser's message, made plain where it misleads: a fraction where a whole
/// number is expected (`nodes: 48.0`) stops the integer at the point, and RON then
/// says "Expected comma".
fn syntax_message(text: &str, line: usize, column: usize, code: &ron::error::Error) -> String {
    let at = text
        .lines()
        .nth(line.saturating_sub(1))
        .map(|l| l.chars().skip(column.saturating_sub(1)).collect::<String>())
        .unwrap_or_default();
    let fraction = at.starts_with('.') && at[1..].starts_with(|c: char| c.is_ascii_digit());
    let exponent = at.starts_with(['e', 'E']);
    if matches!(code, ron::error::Error::ExpectedComma) && (fraction || exponent) {
        return "expected a whole number (this field counts something), found a number \
                with a fraction or an exponent"
            .into();
    }
    if matches!(code, ron::error::Error::IntegerOutOfBounds) {
        // RON names no field: the one this line sets, if it sets one.
        let field = text
            .lines()
            .nth(line.saturating_sub(1))
            .and_then(|l| l.split_once(':'))
            .map(|(name, _)| name.trim())
            .filter(|name| {
                !name.is_empty() && name.chars().all(|c| c.is_alphanumeric() || c == '_')
            });
        return match field {
            Some(name) => format!(
                "`{name}`: the number is out of the range of its type (a count: a whole \
                 number from 0 to {})",
                usize::MAX
            ),
            None => format!("{code}"),
        };
    }
    code.to_string()
}

fn invalid(
    field: impl Into<String>,
    value: impl ToString,
    rule: impl Into<String>,
) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        value: value.to_string(),
        rule: rule.into(),
    }
}

fn positive(field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 {
        limits::magnitude(field, v)
    } else {
        Err(invalid(field, v, "must be finite and > 0"))
    }
}

fn finite(field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        limits::magnitude(field, v)
    } else {
        Err(invalid(field, v, "must be finite"))
    }
}

/// Checks every value of a parsed scenario.
///
/// # Errors
/// The first value out of range, naming its field path (e.g. `cable.radius`).
pub fn validate(s: &Scenario) -> Result<(), ScenarioError> {
    validate_name(&s.name)?;
    validate_cable(s)?;
    for (i, g) in s.gravity.iter().enumerate() {
        finite(&format!("gravity[{i}]"), *g)?;
    }
    if s.tracking_points < 2 {
        return Err(invalid(
            "tracking_points",
            s.tracking_points,
            "must be at least 2",
        ));
    }
    at_most(
        "tracking_points",
        s.tracking_points,
        limits::MAX_TRACKING_POINTS,
        "each sample keeps 3 values per point",
    )?;
    let m = validate_grippers(&s.grippers)?;
    validate_reach(s)?;
    if let Some(t) = &s.table {
        finite("table.height", t.height)?;
        validate_friction("table.friction", t.friction)?;
    }
    at_most(
        "obstacles",
        s.obstacles.len(),
        limits::MAX_OBSTACLES,
        "obstacles",
    )?;
    for (i, o) in s.obstacles.iter().enumerate() {
        validate_obstacle(i, o)?;
    }
    validate_motions(s, m)?;
    validate_goals(&s.goals, m)?;
    validate_teaching(s)?;
    validate_planner(&s.planner, m)?;
    auto_goals::validate_intermediate_goals(s)?;
    validate_sizes(s, m)?;
    if let Some(n) = &s.noise {
        validate_noise(n)?;
    }
    validate_camera(s)?;
    validate_simulator(s)?;
    Ok(())
}

/// The scenario's name: it names a folder.
fn validate_name(name: &str) -> Result<(), ScenarioError> {
    if name.trim().is_empty() {
        return Err(invalid("name", "\"\"", "must not be empty"));
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    {
        return Err(invalid(
            "name",
            name,
            "may hold only ASCII letters, digits, '-', '_' and '.' (it names a folder)",
        ));
    }
    if name == "." || name == ".." {
        return Err(invalid(
            "name",
            name,
            "must not be `.` or `..` (it names the folder results/<name>/)",
        ));
    }
    if name.len() > limits::MAX_NAME_LEN {
        return Err(invalid(
            "name",
            format!("{} characters", name.len()),
            format!(
                "must be at most {} characters (it names a folder)",
                limits::MAX_NAME_LEN
            ),
        ));
    }
    Ok(())
}

/// Two grippers the cable can reach between.
fn validate_reach(s: &Scenario) -> Result<(), ScenarioError> {
    if let [a, b] = &s.grippers[..] {
        let (a, b) = (a.pose.as_array(), b.pose.as_array());
        let dist = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        if dist > s.cable.length {
            return Err(invalid(
                "grippers[1].pose",
                format!("({}, {}, {})", b[0], b[1], b[2]),
                format!(
                    "the grippers start {dist} apart, farther than cable.length ({}): the \
                     cable cannot reach",
                    s.cable.length
                ),
            ));
        }
    }
    Ok(())
}

/// The initial motions: within their size, and each waypoint of `m` DOF. That the
/// planner needs some, or a prior, is its rule (`run::planner_for`, which `check` and
/// `run` build): `dlo equilibrium` needs none, and `dlo run --prior` supplies the prior.
fn validate_motions(s: &Scenario, m: usize) -> Result<(), ScenarioError> {
    let waypoints: usize = s.initial_motions.iter().map(|p| p.waypoints.len()).sum();
    at_most(
        "initial_motions",
        waypoints,
        limits::MAX_WAYPOINTS,
        "waypoints over all paths",
    )?;
    for (p, path) in s.initial_motions.iter().enumerate() {
        if path.waypoints.is_empty() {
            return Err(invalid(
                format!("initial_motions[{p}].waypoints"),
                "[]",
                "a path needs at least one waypoint",
            ));
        }
        for (w, wp) in path.waypoints.iter().enumerate() {
            validate_waypoint(&format!("initial_motions[{p}].waypoints[{w}]"), wp, m)?;
        }
    }
    Ok(())
}

/// The simulator's distances.
fn validate_simulator(s: &Scenario) -> Result<(), ScenarioError> {
    for (field, value) in [
        ("simulator.gripper_clearance", s.simulator.gripper_clearance),
        (
            "simulator.gripper_separation",
            s.simulator.gripper_separation,
        ),
        (
            "simulator.constraint_distance",
            s.simulator.constraint_distance,
        ),
    ] {
        if let Some(c) = value {
            if !(c.is_finite() && c >= 0.0) {
                return Err(invalid(field, c, "must be finite and >= 0"));
            }
            limits::magnitude(field, c)?;
        }
    }
    Ok(())
}

/// Checks a tracker noise (also one given in place of the scenario's).
pub(crate) fn validate_noise(n: &NoiseSpec) -> Result<(), ScenarioError> {
    for (field, value) in [
        ("noise.std_dev", n.std_dev),
        ("noise.outlier_magnitude", n.outlier_magnitude),
        ("noise.gripper_std_dev", n.gripper_std_dev),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(invalid(field, value, "must be finite and >= 0"));
        }
        limits::magnitude(field, value)?;
    }
    if !(0.0..=1.0).contains(&n.outlier_fraction) {
        return Err(invalid(
            "noise.outlier_fraction",
            n.outlier_fraction,
            "must lie in [0, 1]",
        ));
    }
    if !(0.0..1.0).contains(&n.missing_fraction) {
        return Err(invalid(
            "noise.missing_fraction",
            n.missing_fraction,
            "must lie in [0, 1) (some point must stay visible)",
        ));
    }
    Ok(())
}

fn validate_cable(s: &Scenario) -> Result<(), ScenarioError> {
    let c = &s.cable;
    positive("cable.length", c.length)?;
    if c.nodes < 3 {
        return Err(invalid("cable.nodes", c.nodes, "must be at least 3"));
    }
    positive("cable.radius", c.radius)?;
    positive("cable.youngs_modulus", c.youngs_modulus)?;
    match c.shear {
        ShearSpec::PoissonRatio(nu) => {
            if !(nu.is_finite() && nu > -1.0 && nu <= 0.5) {
                return Err(invalid(
                    "cable.shear.PoissonRatio",
                    nu,
                    "must be in (-1, 0.5]",
                ));
            }
        }
        ShearSpec::Modulus(g) => positive("cable.shear.Modulus", g)?,
    }
    match c.mass {
        MassSpec::Total(m) => positive("cable.mass.Total", m)?,
        MassSpec::LinearDensity(rho) => positive("cable.mass.LinearDensity", rho)?,
    }
    at_most(
        "cable.nodes",
        c.nodes,
        limits::MAX_NODES,
        "each solve of the simulator costs time in proportion",
    )?;
    let edge = crate::sim::rod_params(s).edge_length();
    let k = c.natural_curvature;
    for (i, v) in k.iter().enumerate() {
        finite(&format!("cable.natural_curvature[{i}]"), *v)?;
    }
    if k[0].hypot(k[1]) * edge >= 1.0 {
        return Err(invalid(
            "cable.natural_curvature",
            format!("{k:?}"),
            format!("|k| times the edge length ({edge}) must be < 1"),
        ));
    }
    Ok(())
}

fn validate_pose(field: &str, p: &PoseSpec) -> Result<(), ScenarioError> {
    for (name, v) in ["x", "y", "z", "roll", "pitch", "yaw"]
        .iter()
        .zip(p.as_array())
    {
        finite(&format!("{field}.{name}"), v)?;
    }
    Ok(())
}

/// Returns m, the number of actuated DOF over all grippers.
fn validate_grippers(grippers: &[GripperSpec]) -> Result<usize, ScenarioError> {
    if grippers.is_empty() || grippers.len() > 2 {
        return Err(invalid(
            "grippers",
            format!("{} grippers", grippers.len()),
            "need one or two grippers (one per cable end)",
        ));
    }
    if grippers.len() == 2 && grippers[0].end == grippers[1].end {
        return Err(invalid(
            "grippers[1].end",
            format!("{:?}", grippers[1].end),
            "two grippers must hold different ends",
        ));
    }
    let mut m = 0;
    for (i, g) in grippers.iter().enumerate() {
        validate_entity_name(&format!("grippers[{i}].name"), &g.name)?;
        if grippers[..i].iter().any(|other| other.name == g.name) {
            return Err(invalid(
                format!("grippers[{i}].name"),
                format!("{:?}", g.name),
                "two grippers must have different names (they name trace.csv's columns)",
            ));
        }
        validate_pose(&format!("grippers[{i}].pose"), &g.pose)?;
        let mut seen: Vec<Dof> = Vec::new();
        for d in &g.actuated {
            if seen.contains(d) {
                return Err(invalid(
                    format!("grippers[{i}].actuated"),
                    format!("{d:?}"),
                    "each DOF may be listed once",
                ));
            }
            seen.push(*d);
        }
        for (k, l) in g.limits.iter().enumerate() {
            let f = format!("grippers[{i}].limits[{k}]");
            finite(&format!("{f}.min"), l.min)?;
            finite(&format!("{f}.max"), l.max)?;
            if l.min > l.max {
                return Err(invalid(
                    format!("{f}.min"),
                    l.min,
                    format!("must be <= max ({})", l.max),
                ));
            }
            if !g.actuated.contains(&l.dof) {
                return Err(invalid(
                    format!("{f}.dof"),
                    format!("{:?}", l.dof),
                    "limits apply to actuated DOF only",
                ));
            }
            let v = g.pose.as_array()[l.dof.index()];
            if v < l.min || v > l.max {
                return Err(invalid(
                    format!("grippers[{i}].pose"),
                    format!("{:?} = {v}", l.dof),
                    format!(
                        "the initial pose must lie within the limit [{}, {}]",
                        l.min, l.max
                    ),
                ));
            }
        }
        m += g.actuated.len();
    }
    if m == 0 {
        return Err(invalid(
            "grippers[*].actuated",
            "[]",
            "at least one gripper DOF must be actuated",
        ));
    }
    Ok(m)
}

/// A gripper's or an obstacle's name: it names columns of `trace.csv` and entities of
/// the rerun recording, so it is not empty and holds no whitespace, `/` or `\`.
fn validate_entity_name(field: &str, name: &str) -> Result<(), ScenarioError> {
    if name.trim().is_empty() {
        return Err(invalid(field, "\"\"", "must not be empty"));
    }
    if name
        .chars()
        .any(|c| c.is_whitespace() || matches!(c, '/' | '\\' | ',' | '"'))
    {
        return Err(invalid(
            field,
            format!("{name:?}"),
            "must hold no whitespace, '/', '\\', ',' or '\"' (it names CSV columns and \
             recording entities)",
        ));
    }
    Ok(())
}

/// A Coulomb friction coefficient: finite, in `[0, MAX_FRICTION]`.
pub(crate) fn validate_friction(field: &str, mu: f64) -> Result<(), ScenarioError> {
    let max = dlo_rod::contact::MAX_FRICTION;
    if !(0.0..=max).contains(&mu) {
        return Err(invalid(
            field,
            mu,
            format!("must be a friction coefficient in [0, {max}]"),
        ));
    }
    Ok(())
}

fn validate_obstacle(i: usize, o: &ObstacleSpec) -> Result<(), ScenarioError> {
    let f = format!("obstacles[{i}]");
    validate_friction(&format!("{f}.friction"), o.friction)?;
    validate_entity_name(&format!("{f}.name"), &o.name)?;
    validate_pose(&format!("{f}.pose"), &o.pose)?;
    match &o.shape {
        ShapeSpec::Cylinder { radius, height } | ShapeSpec::Capsule { radius, height } => {
            positive(&format!("{f}.shape.radius"), *radius)?;
            positive(&format!("{f}.shape.height"), *height)?;
        }
        ShapeSpec::Cuboid { half_extents } => {
            for (k, h) in half_extents.iter().enumerate() {
                positive(&format!("{f}.shape.half_extents[{k}]"), *h)?;
            }
        }
        ShapeSpec::Ball { radius } => positive(&format!("{f}.shape.radius"), *radius)?,
        ShapeSpec::ConvexMesh { points } => {
            at_most(
                &format!("{f}.shape.points"),
                points.len(),
                limits::MAX_MESH_POINTS,
                "points of one convex mesh",
            )?;
            if points.len() < 4 {
                return Err(invalid(
                    format!("{f}.shape.points"),
                    format!("{} points", points.len()),
                    "a convex mesh needs at least 4 non-coplanar points",
                ));
            }
            for (k, p) in points.iter().enumerate() {
                for (j, v) in p.iter().enumerate() {
                    finite(&format!("{f}.shape.points[{k}][{j}]"), *v)?;
                }
            }
        }
    }
    Ok(())
}

fn validate_waypoint(field: &str, wp: &[f64], m: usize) -> Result<(), ScenarioError> {
    if wp.len() != m {
        return Err(invalid(
            field,
            format!("{} values", wp.len()),
            format!("needs one value per actuated DOF ({m})"),
        ));
    }
    for (k, v) in wp.iter().enumerate() {
        finite(&format!("{field}[{k}]"), *v)?;
    }
    Ok(())
}

fn validate_thresholds(field: &str, thresholds: &[f64], goals: usize) -> Result<(), ScenarioError> {
    if thresholds.len() != goals {
        return Err(invalid(
            field,
            format!("{} thresholds", thresholds.len()),
            format!("needs one threshold per goal ({goals})"),
        ));
    }
    for (k, t) in thresholds.iter().enumerate() {
        positive(&format!("{field}[{k}]"), *t)?;
    }
    Ok(())
}

fn validate_goals(goals: &GoalsSpec, m: usize) -> Result<(), ScenarioError> {
    match goals {
        GoalsSpec::Taught {
            waypoints,
            thresholds,
            step,
            step_deg,
        } => {
            if waypoints.is_empty() {
                return Err(invalid("goals.waypoints", "[]", "need at least one goal"));
            }
            at_most(
                "goals.waypoints",
                waypoints.len(),
                limits::MAX_GOALS,
                "goals",
            )?;
            for (k, wp) in waypoints.iter().enumerate() {
                validate_waypoint(&format!("goals.waypoints[{k}]"), wp, m)?;
            }
            validate_thresholds("goals.thresholds", thresholds, waypoints.len())?;
            positive("goals.step", *step)?;
            positive("goals.step_deg", *step_deg)?;
        }
        GoalsSpec::Csv { files, thresholds } => {
            if files.is_empty() {
                return Err(invalid("goals.files", "[]", "need at least one goal"));
            }
            at_most("goals.files", files.len(), limits::MAX_GOALS, "goals")?;
            validate_thresholds("goals.thresholds", thresholds, files.len())?;
        }
    }
    Ok(())
}

fn validate_planner(p: &PlannerSpec, m: usize) -> Result<(), ScenarioError> {
    if p.n_max == Some(0) {
        return Err(invalid("planner.n_max", 0, "must be at least 1"));
    }
    if p.t_max == Some(0) {
        return Err(invalid("planner.t_max", 0, "must be at least 1"));
    }
    positive("planner.step_bound", p.step_bound)?;
    positive("planner.sample_increment", p.sample_increment)?;
    if let Some(min) = p.min_step {
        positive("planner.min_step", min)?;
        if min > p.step_bound {
            return Err(invalid(
                "planner.min_step",
                min,
                format!("must be <= step_bound ({})", p.step_bound),
            ));
        }
    }
    if let Some(scales) = &p.dof_scales {
        if scales.len() != m {
            return Err(invalid(
                "planner.dof_scales",
                format!("{} values", scales.len()),
                format!("needs one scale per actuated DOF ({m})"),
            ));
        }
        for (k, s) in scales.iter().enumerate() {
            positive(&format!("planner.dof_scales[{k}]"), *s)?;
        }
    }
    if let Some(a) = &p.excitation {
        if a.len() != m {
            return Err(invalid(
                "planner.excitation",
                format!("{} values", a.len()),
                format!("needs one amplitude per actuated DOF ({m})"),
            ));
        }
        for (k, v) in a.iter().enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(invalid(
                    format!("planner.excitation[{k}]"),
                    v,
                    "must be finite and >= 0",
                ));
            }
            limits::magnitude(&format!("planner.excitation[{k}]"), *v)?;
        }
    }
    if let Some(prior) = &p.prior {
        validate_prior(prior)?;
    }
    for (field, v) in [
        ("planner.max_samples_per_goal", p.max_samples_per_goal),
        ("planner.max_samples_total", p.max_samples_total),
        ("planner.stall_window", p.stall_window),
    ] {
        if v == Some(0) {
            return Err(invalid(field, 0, "must be at least 1"));
        }
        if let Some(v) = v {
            at_most(
                field,
                v,
                limits::MAX_SAMPLES,
                "the trace keeps about half a kilobyte per sample",
            )?;
        }
    }
    Ok(())
}

/// The prior's constants and, when regularised, its weight.
fn validate_prior(prior: &PriorSpec) -> Result<(), ScenarioError> {
    let PriorSpec::DiminishingRigidity(r) = prior;
    for (field, k) in [
        ("planner.prior.translation", r.translation),
        ("planner.prior.rotation", r.rotation),
    ] {
        if !(k.is_finite() && (0.0..=RigiditySpec::MAX_DECAY).contains(&k)) {
            return Err(invalid(
                field,
                k,
                format!(
                    "must be finite and in [0, {}] (e-foldings over the cable's length)",
                    RigiditySpec::MAX_DECAY
                ),
            ));
        }
    }
    if let dlo_planner::PriorUse::Regularised(w) = r.usage {
        if !(w.samples.is_finite() && w.samples > 0.0) {
            return Err(invalid(
                "planner.prior.usage.samples",
                w.samples,
                "must be finite and > 0",
            ));
        }
        limits::magnitude("planner.prior.usage.samples", w.samples)?;
        if w.half_life.is_nan() || w.half_life <= 0.0 {
            return Err(invalid(
                "planner.prior.usage.half_life",
                w.half_life,
                "must be > 0 (inf: the weight never decays)",
            ));
        }
    }
    Ok(())
}

/// The teaching increments over all goals, before any is taken.
fn validate_teaching(s: &Scenario) -> Result<(), ScenarioError> {
    let GoalsSpec::Taught {
        waypoints,
        step,
        step_deg,
        ..
    } = &s.goals
    else {
        return Ok(());
    };
    let mut from = Vec::new();
    let mut steps = Vec::new();
    for g in &s.grippers {
        for d in &g.actuated {
            from.push(g.pose.as_array()[d.index()]);
            steps.push(if d.is_rotation() { *step_deg } else { *step });
        }
    }
    for (k, wp) in waypoints.iter().enumerate() {
        reachable(s, k, wp)?;
    }
    let (mut total, mut largest, mut worst) = (0.0, 0.0, 0);
    for (k, wp) in waypoints.iter().enumerate() {
        let n = limits::increments(&from, wp, &steps);
        if n > largest {
            (largest, worst) = (n, k);
        }
        total += n;
        from.clone_from(wp);
    }
    if total > limits::MAX_TEACH_INCREMENTS {
        return Err(invalid(
            format!("goals.waypoints[{worst}]"),
            format!("{:?}", waypoints[worst]),
            format!(
                "teaching the goals with goals.step = {step} and goals.step_deg = \
                 {step_deg} takes {total:e} increments ({largest:e} for this waypoint), one \
                 simulator solve each; the limit is {} (raise step or step_deg, or bring \
                 the waypoint closer)",
                limits::MAX_TEACH_INCREMENTS
            ),
        ));
    }
    Ok(())
}

/// What the simulator would refuse at a taught waypoint, checked before teaching: a
/// gripper's clamp point within a cable radius (plus `gripper_clearance`) of the
/// table, or two grippers farther apart than the cable's length.
fn reachable(s: &Scenario, k: usize, wp: &[f64]) -> Result<(), ScenarioError> {
    let mut values = wp.iter();
    let positions: Vec<[f64; 3]> = s
        .grippers
        .iter()
        .map(|g| {
            let mut pose = g.pose.as_array();
            for d in &g.actuated {
                pose[d.index()] = *values.next().unwrap_or(&pose[d.index()]);
            }
            [pose[0], pose[1], pose[2]]
        })
        .collect();
    let field = format!("goals.waypoints[{k}]");
    if let Some(t) = &s.table {
        let keep = s.cable.radius + s.simulator.gripper_clearance.unwrap_or(0.0);
        for (g, p) in s.grippers.iter().zip(&positions) {
            if p[2] - t.height < keep {
                return Err(invalid(
                    field,
                    format!("{wp:?}"),
                    format!(
                        "puts gripper `{}` at z = {}, closer than the cable radius (plus \
                         simulator.gripper_clearance) {keep} to the table at {}: the \
                         simulator would refuse it",
                        g.name, p[2], t.height
                    ),
                ));
            }
        }
    }
    if let [a, b] = positions[..] {
        let dist = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        if dist > s.cable.length {
            return Err(invalid(
                field,
                format!("{wp:?}"),
                format!(
                    "puts the grippers {dist} apart, farther than cable.length ({}): the \
                     cable cannot reach",
                    s.cable.length
                ),
            ));
        }
    }
    Ok(())
}

/// Sizes that cost memory together: the window and the inverse model.
fn validate_sizes(s: &Scenario, m: usize) -> Result<(), ScenarioError> {
    let p = &s.planner;
    at_most(
        "planner.n_max",
        p.n_max_or_default(),
        limits::MAX_SAMPLES,
        "the largest sample budget; a larger window never fills",
    )?;
    let budget = p
        .max_samples_total
        .unwrap_or(dlo_planner::PlannerConfig::DEFAULT_MAX_SAMPLES_TOTAL);
    limits::window_memory(p.n_max_or_default(), budget, m, s.tracking_points)?;
    let d = 3 * s.tracking_points;
    if matches!(p.estimator, EstimatorSpec::InverseLeastSquares(_))
        && d > dlo_jacobian::InverseLeastSquares::MAX_D
    {
        return Err(invalid(
            "tracking_points",
            s.tracking_points,
            format!(
                "the InverseLeastSquares estimator keeps three (3 N_t) x (3 N_t) matrices \
                 ({:.1} GB here) and refits in O(N_t^3); it takes at most {} tracking points \
                 (a forward estimator takes more)",
                (d * d * 24) as f64 / 1e9,
                dlo_jacobian::InverseLeastSquares::MAX_D / 3
            ),
        ));
    }
    Ok(())
}
