//! The closed loop of a simulated run: observe the simulation, step the planner,
//! apply its move; and what the loop sees that the planner does not (the true MSE,
//! gaps and contacts, the shapes reached, the snapshots).

use dlo_planner::{Command, Phase, Planner, Plant, PlantOperation, Stage, Trace, mse};

use super::{PROGRESS_EVERY, Progress};
use crate::record::{SimSample, Snapshot, SnapshotTaker};
use crate::sim::Simulation;

/// The loop's state and what it has seen so far.
pub(super) struct ClosedLoop {
    /// The goals flattened like the planner's points, for the true MSE.
    flat_goals: Vec<Vec<f64>>,
    goals: usize,
    /// One entry per executed move.
    pub(super) sims: Vec<SimSample>,
    /// The tracking points when each goal was reached (or where the run stopped).
    pub(super) achieved: Vec<Option<Vec<[f64; 3]>>>,
    /// The true MSE when each goal was reached.
    pub(super) achieved_true_mse: Vec<Option<f64>>,
    pub(super) observations: usize,
    pub(super) hidden_points: usize,
    pub(super) max_penetration: f64,
    pub(super) min_gap: f64,
    pub(super) snapshots: Vec<Snapshot>,
}

impl ClosedLoop {
    /// A loop over `goals` (taught shapes); `n_goals` for the progress reports.
    pub(super) fn new(goals: &[Vec<[f64; 3]>], n_goals: usize) -> Self {
        Self {
            flat_goals: goals
                .iter()
                .map(|g| g.iter().flatten().copied().collect())
                .collect(),
            goals: n_goals,
            sims: Vec::new(),
            achieved: vec![None; goals.len()],
            achieved_true_mse: vec![None; goals.len()],
            observations: 0,
            hidden_points: 0,
            max_penetration: 0.0,
            min_gap: f64::INFINITY,
            snapshots: Vec::new(),
        }
    }

    /// The MSE of the simulation's true tracking points to `goal`.
    fn true_mse(&self, sim: &Simulation, goal: usize) -> f64 {
        let truth: Vec<f64> = sim.tracking().into_iter().flatten().collect();
        // The goals were checked to have the scene's tracking points at load; a
        // shape that cannot be compared is as far from its goal as can be.
        mse(&truth, &self.flat_goals[goal]).unwrap_or(f64::INFINITY)
    }

    /// Runs `planner` on `sim` until it is done or has failed (a move the simulation
    /// refuses is reported to the planner and fails the run).
    pub(super) fn drive(
        mut self,
        planner: &mut Planner,
        sim: &mut Simulation,
        progress: &mut dyn FnMut(Progress),
    ) -> Self {
        self.min_gap = sim.min_gap();
        let budget = planner.config().max_samples_total;
        let mut last_progress = 0;
        let mut snapshots = SnapshotTaker::start(sim, |g| self.true_mse(sim, g));
        loop {
            let obs = sim.observe_with(planner.wants_constraints());
            self.observations += 1;
            self.hidden_points += obs.hidden();
            let command = planner.step(&obs);
            snapshots.after_step(planner, sim, |g| self.true_mse(sim, g));
            match command {
                Command::Move { dr } => {
                    if let Err(e) = sim.apply(dr.as_slice()) {
                        planner.report_plant_error(PlantOperation::Apply, &e);
                        break;
                    }
                    self.moved(planner, sim);
                }
                Command::GoalReached { goal, .. } => self.reached(goal, sim),
                Command::Done | Command::Failed(_) => break,
            }
            let n = planner.samples();
            if n >= last_progress + PROGRESS_EVERY {
                last_progress = n;
                progress(self.progress(planner, budget));
            }
        }
        // A move the simulator refused failed the run after its step.
        snapshots.after_step(planner, sim, |g| self.true_mse(sim, g));
        self.snapshots = snapshots.snapshots;
        self
    }

    /// Records the executed move's gaps, contacts and true MSE.
    fn moved(&mut self, planner: &Planner, sim: &Simulation) {
        let gap = sim.min_gap();
        self.min_gap = self.min_gap.min(gap);
        self.max_penetration = self.max_penetration.max(-gap);
        // The sample of this move is recorded at the next step, against the goal
        // tracked now (goal 0 during the initial motions).
        let goal = planner.current_goal().unwrap_or(0);
        self.sims.push(SimSample {
            min_gap: gap,
            contacts: sim.touching(),
            true_mse: self.true_mse(sim, goal),
        });
    }

    /// Records the shape and the true MSE at which `goal` was reached.
    fn reached(&mut self, goal: usize, sim: &Simulation) {
        let true_mse = self.true_mse(sim, goal);
        if let Some(slot) = self.achieved.get_mut(goal) {
            *slot = Some(sim.tracking());
        }
        if let Some(slot) = self.achieved_true_mse.get_mut(goal) {
            *slot = Some(true_mse);
        }
    }

    fn progress(&self, planner: &Planner, budget: usize) -> Progress {
        Progress {
            phase: match planner.phase() {
                Phase::InitialMotion { .. } => "initial motions",
                Phase::Tracking { .. } => "tracking",
                Phase::Done => "done",
                Phase::Failed(_) => "failed",
            },
            goal: planner.current_goal().map_or(0, |g| g + 1),
            goals: self.goals,
            mse: planner.current_mse().unwrap_or(f64::NAN),
            samples: planner.samples(),
            budget,
        }
    }

    /// After the run: the goal it stopped on shows where the cable ended up, and one
    /// simulation sample per recorded sample.
    pub(super) fn finish(&mut self, trace: &Trace, sim: &Simulation) {
        if let Some(Stage::Tracking { goal }) = trace.samples.last().map(|x| x.stage)
            && let Some(slot @ None) = self.achieved.get_mut(goal)
        {
            *slot = Some(sim.tracking());
        }
        self.sims.truncate(trace.samples.len());
    }
}
