//! The rules of `planner.intermediate_goals: Auto(..)`: every setting of the search
//! for intermediate goals, and the work it may ask for.

use super::{invalid, positive};
use crate::error::ScenarioError;
use crate::limits::{self, MAX_BEAM_WIDTH, MAX_SEARCH_SOLVES};
use crate::spec::{AutoGoals, IntermediateGoals, Scenario};

/// Checks `s.planner.intermediate_goals` against the scenario's actuated DOF.
///
/// # Errors
/// [`ScenarioError::Invalid`] naming the first broken rule.
pub(super) fn validate_intermediate_goals(s: &Scenario) -> Result<(), ScenarioError> {
    let IntermediateGoals::Auto(a) = &s.planner.intermediate_goals else {
        return Ok(());
    };
    validate_sizes(a)?;
    validate_lengths(a)?;
    validate_fixed(s, a)
}

fn field(name: &str) -> String {
    format!("planner.intermediate_goals.{name}")
}

/// The beam, the depth and the budget, in solves.
fn validate_sizes(a: &AutoGoals) -> Result<(), ScenarioError> {
    for (name, v) in [
        ("beam_width", a.beam_width),
        ("max_segments", a.max_segments),
        ("max_expansions", a.max_expansions),
    ] {
        if v == 0 {
            return Err(invalid(field(name), v, "must be at least 1"));
        }
    }
    limits::at_most(
        &field("beam_width"),
        a.beam_width,
        MAX_BEAM_WIDTH,
        "each configuration kept is a copy of the simulator",
    )?;
    // Checked before the ratios below, so that they are finite.
    for (name, v) in [
        ("increment", a.increment),
        ("increment_deg", a.increment_deg),
        ("step", a.step),
        ("step_deg", a.step_deg),
    ] {
        positive(&field(name), v)?;
    }
    let per_segment = (a.step / a.increment)
        .max(a.step_deg / a.increment_deg)
        .ceil();
    let solves = a.max_expansions as f64 * per_segment;
    if solves > MAX_SEARCH_SOLVES {
        return Err(invalid(
            field("max_expansions"),
            a.max_expansions,
            format!(
                "the search could take {solves:e} solves ({per_segment} per segment); \
                 the limit is {MAX_SEARCH_SOLVES:e}"
            ),
        ));
    }
    Ok(())
}

/// The increments within their steps, the MSEs and the weights.
fn validate_lengths(a: &AutoGoals) -> Result<(), ScenarioError> {
    for (name, inc, step) in [
        ("increment", a.increment, a.step),
        ("increment_deg", a.increment_deg, a.step_deg),
    ] {
        if inc > step {
            return Err(invalid(
                field(name),
                inc,
                format!("must be at most the segment's step ({step})"),
            ));
        }
    }
    for (name, v) in [
        ("handoff", a.handoff),
        ("spacing", a.spacing),
        ("threshold", a.threshold),
        ("max_jump", a.max_jump),
    ] {
        positive(&field(name), v)?;
    }
    if !(a.winding_weight.is_finite() && a.winding_weight >= 0.0) {
        return Err(invalid(
            field("winding_weight"),
            a.winding_weight,
            "must be finite and >= 0",
        ));
    }
    limits::magnitude(&field("winding_weight"), a.winding_weight)
}

/// `fixed` names actuated DOF, each once, and leaves at least one free.
fn validate_fixed(s: &Scenario, a: &AutoGoals) -> Result<(), ScenarioError> {
    let names: Vec<String> = s
        .grippers
        .iter()
        .flat_map(|g| g.actuated.iter().map(|d| d.name_on(&g.name)))
        .collect();
    for (k, name) in a.fixed.iter().enumerate() {
        if !names.contains(name) {
            return Err(invalid(
                field(&format!("fixed[{k}]")),
                name,
                format!("must name an actuated DOF: one of {}", names.join(", ")),
            ));
        }
        if a.fixed[..k].contains(name) {
            return Err(invalid(
                field(&format!("fixed[{k}]")),
                name,
                "each DOF may be listed once",
            ));
        }
    }
    if a.fixed.len() >= names.len() {
        return Err(invalid(
            field("fixed"),
            format!("{:?}", a.fixed),
            "the search must be left at least one actuated DOF to move",
        ));
    }
    Ok(())
}
