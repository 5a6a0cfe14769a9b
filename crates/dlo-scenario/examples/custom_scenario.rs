//! Write a scenario of your own in RON, check it, run it, and see what a mistake in it
//! gives.
//!
//! Run it with `cargo run -p dlo-scenario --example custom_scenario`.
//!
//! The scenario below is a short cable hanging between two grippers in free space; the
//! left one moves in x and y. [`dlo_scenario::parse`] reads and validates the text,
//! [`dlo_scenario::check`] builds the simulator's initial equilibrium and the
//! planner's configuration without running anything, and [`dlo_scenario::run`] runs
//! it. `docs/scenario-format.md` documents every field; `dlo check FILE` and
//! `dlo run FILE` do the same from the command line.
//!
//! Then three mistakes, each a typed [`ScenarioError`] that names what is wrong:
//! a misspelt field (a syntax error with its line and column), a value out of range
//! in the text (`cable.radius`), and one in a scenario changed in code
//! (`planner.n_max`, found by [`dlo_scenario::validate`]). The example returns an
//! error if the scenario does not check and run, or if a mistake is not reported as
//! expected.

use dlo_scenario::{LoadedScenario, RunOptions, ScenarioError};

/// The scenario: units mm, kg, s, z up; angles in degrees.
const SCENARIO: &str = r#"
Scenario(
    name: "hanging-cable",
    description: "A 60 mm cable between two grippers; the left one moves in x and y",
    cable: CableSpec(
        length: 60.0,
        nodes: 16,
        radius: 2.5,
        youngs_modulus: 1.5e4,
        shear: PoissonRatio(0.5),
        mass: LinearDensity(0.0238),
    ),
    gravity: (0.0, 0.0, -981.0),
    tracking_points: 8,
    grippers: [
        GripperSpec(
            name: "left",
            end: Start,
            pose: PoseSpec(x: 0.0, y: 0.0, z: 30.0),
            actuated: [X, Y],
        ),
        // 55 mm from the left one: the cable hangs 5 mm slack.
        GripperSpec(name: "right", end: End, pose: PoseSpec(x: 55.0, y: 0.0, z: 30.0)),
    ],
    // Two short moves that excite both DOF before the first fit.
    initial_motions: [PathSpec(waypoints: [[2.0, 0.0], [2.0, 2.0]])],
    // The goal: the cable as the simulator shapes it with the left gripper at (8, 10).
    goals: Taught(waypoints: [[8.0, 10.0]], thresholds: [0.5]),
    planner: PlannerSpec(
        n_max: 200,
        t_max: 50,
        step_bound: 2.0,
        sample_increment: 0.2,
        estimator: ForwardLeastSquares(),
    ),
)
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Parse and validate the text; `origin` names it in messages.
    let scenario = dlo_scenario::parse(SCENARIO, "custom_scenario.rs")?;
    let loaded = LoadedScenario {
        scenario,
        base_dir: None,
        origin: "custom_scenario.rs".into(),
    };
    // Build the simulator and the planner's configuration: everything but the run.
    println!("check: {}\n", dlo_scenario::check(&loaded)?);

    let record = dlo_scenario::run(&loaded, &RunOptions::default(), &mut |_| {})?;
    println!("{}", record.report());
    if !record.summary.success {
        return Err(format!("the run failed: {:?}", record.summary.failure).into());
    }

    println!("Three mistakes and what they give:\n");
    // 1. A misspelt field: every struct denies unknown fields, so a typo is an error.
    let typo = SCENARIO.replace("youngs_modulus", "young_modulus");
    match dlo_scenario::parse(&typo, "typo.ron") {
        Err(e @ ScenarioError::Syntax { line, column, .. }) => {
            println!("a typo, at line {line}, column {column}:\n  {e}\n");
        }
        other => return Err(format!("a typo gave {other:?}, not a syntax error").into()),
    }
    // 2. A value out of range: the field's path, the value and the rule.
    let negative = SCENARIO.replace("radius: 2.5", "radius: -2.5");
    match dlo_scenario::parse(&negative, "negative.ron") {
        Err(ScenarioError::Invalid { field, value, rule }) if field == "cable.radius" => {
            println!("a negative radius: field `{field}`, value {value}, rule \"{rule}\"\n");
        }
        other => return Err(format!("a negative radius gave {other:?}").into()),
    }
    // 3. A scenario changed in code is checked by `validate`, with the same errors.
    let mut changed = loaded.scenario.clone();
    changed.planner.n_max = Some(0);
    match dlo_scenario::validate(&changed) {
        Err(e @ ScenarioError::Invalid { .. }) => println!("n_max = 0, set in code:\n  {e}"),
        other => return Err(format!("n_max = 0 gave {other:?}").into()),
    }
    Ok(())
}
