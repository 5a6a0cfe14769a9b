//! A scenario's goals taught in the simulator and written as the CSV files that
//! `goals: Csv(...)` reads (`dlo teach`), so that taught shapes can be reused by
//! another scenario or given to a robot.

use std::path::Path;

use crate::error::ScenarioError;
use crate::load::LoadedScenario;
use crate::output::write_points_csv;
use crate::sim::Simulation;

/// A scenario's goals, each the tracking points of one goal shape, with the MSE
/// threshold the scenario gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct TaughtGoals {
    /// One `N_t`-point shape per goal, in the scenario's order.
    pub goals: Vec<Vec<[f64; 3]>>,
    /// One MSE threshold per goal.
    pub thresholds: Vec<f64>,
}

impl TaughtGoals {
    /// The file name of goal `k` (from 0): `goal_1.csv` for the first.
    pub fn file_name(k: usize) -> String {
        format!("goal_{}.csv", k + 1)
    }

    /// Writes each goal as `goal_K.csv` (K from 1, columns x, y, z) into `dir` and
    /// returns the file names.
    ///
    /// # Errors
    /// [`ScenarioError::Output`].
    pub fn write(&self, dir: &Path) -> Result<Vec<String>, ScenarioError> {
        let mut names = Vec::with_capacity(self.goals.len());
        for (k, goal) in self.goals.iter().enumerate() {
            let name = Self::file_name(k);
            write_points_csv(&dir.join(&name), goal)?;
            names.push(name);
        }
        Ok(names)
    }

    /// The `goals:` entry of a scenario that reads the files [`write`](Self::write)
    /// wrote into `dir` (paths as given; relative ones resolve against the scenario
    /// file's folder), with the thresholds.
    pub fn csv_spec(&self, dir: &Path) -> String {
        let files: Vec<String> = (0..self.goals.len())
            .map(|k| format!("{:?}", dir.join(Self::file_name(k)).display().to_string()))
            .collect();
        let thresholds: Vec<String> = self.thresholds.iter().map(|t| format!("{t:?}")).collect();
        format!(
            "goals: Csv(\n    files: [{}],\n    thresholds: [{}],\n),",
            files.join(", "),
            thresholds.join(", ")
        )
    }
}

/// Teaches the scenario's goals as a run does: the simulator's initial equilibrium,
/// then the teaching waypoints in small increments (or, for CSV goals, the files
/// read back).
///
/// # Errors
/// [`ScenarioError::Scene`] if the simulator refuses the scene,
/// [`ScenarioError::Teach`] naming the goal whose waypoint it refused, or the goal
/// files' errors.
pub fn teach_goals(loaded: &LoadedScenario) -> Result<TaughtGoals, ScenarioError> {
    let s = &loaded.scenario;
    let sim = Simulation::new(s, s.seed)?;
    Ok(TaughtGoals {
        goals: crate::run::teach(loaded, &sim)?,
        thresholds: s.goals.thresholds().to_vec(),
    })
}
