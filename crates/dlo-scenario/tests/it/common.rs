//! What the scenario tests share: the built-in tasks cut to their first goals.

use dlo_scenario::spec::GoalsSpec;
use dlo_scenario::{LoadedScenario, load};

/// A built-in task cut to its first `goals` goals.
pub(crate) fn first_goals(task: &str, goals: usize) -> LoadedScenario {
    let mut loaded = load(task).unwrap();
    if let GoalsSpec::Taught {
        waypoints,
        thresholds,
        ..
    } = &mut loaded.scenario.goals
    {
        waypoints.truncate(goals);
        thresholds.truncate(goals);
    }
    loaded
}
