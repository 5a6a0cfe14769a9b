//! The cable's shapes on record: snapshots of the simulated scene at the run's
//! moments (the start, the initial motions, every control decision, each goal's end,
//! the end of the run) and their long-form tables `cable.csv` and `grippers.csv`.

use dlo_planner::Event;
use serde::{Deserialize, Serialize};

use crate::output::{CsvTable, num};

/// During the initial motions (no decisions), a snapshot every this many samples.
pub const INITIAL_SNAPSHOT_EVERY: usize = 50;

/// The moment of the run a snapshot was taken at (`event` in `cable.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Moment {
    /// Before the first sample.
    Start,
    /// During the initial motions, every [`INITIAL_SNAPSHOT_EVERY`] samples.
    Initial,
    /// An initial waypoint was reached.
    Waypoint,
    /// A control decision, on the cable it was made on.
    Decision,
    /// A goal was reached.
    GoalReached,
    /// The run ended: every goal reached, or the failure.
    End,
}

impl Moment {
    /// The name in `cable.csv`'s `event` column.
    pub fn name(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::Initial => "initial",
            Self::Waypoint => "waypoint",
            Self::Decision => "decision",
            Self::GoalReached => "goal_reached",
            Self::End => "end",
        }
    }

    /// The moment an event of the planner's trace marks, if any.
    pub(crate) fn of_event(e: &Event) -> Option<Self> {
        match e {
            Event::WaypointReached { .. } => Some(Self::Waypoint),
            Event::Decision { .. } => Some(Self::Decision),
            Event::GoalReached { .. } => Some(Self::GoalReached),
            Event::Done { .. } | Event::Failed { .. } => Some(Self::End),
            _ => None,
        }
    }
}

/// The simulated scene at one moment: the true (noise-free) cable and the grippers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Samples executed before it.
    pub sample: usize,
    /// The moment.
    pub moment: Moment,
    /// The goal being tracked (0-based; `None` during the initial motions).
    pub goal: Option<usize>,
    /// The planner's MSE to the goal its samples refer to (goal 0 during the initial
    /// motions), on its shape estimate; `None` before the first observation.
    pub mse: Option<f64>,
    /// The simulator's noise-free MSE to that goal.
    pub true_mse: f64,
    /// The tracking points, without sensor noise.
    pub tracking: Vec<[f64; 3]>,
    /// Every node of the simulated rod.
    pub nodes: Vec<[f64; 3]>,
    /// Each gripper's pose `[x, y, z, roll, pitch, yaw]` (radians).
    pub grippers: Vec<[f64; 6]>,
}

impl Snapshot {
    /// The goal its MSE refers to (0-based; goal 0 during the initial motions).
    pub fn mse_goal(&self) -> usize {
        self.goal.unwrap_or(0)
    }
}

/// `cable.csv`: one row per tracking point per snapshot, in long form
/// (`sample,event,goal,point,x,y,z`; `goal` 1-based and empty during the initial
/// motions, `point` 0-based).
pub(crate) fn cable_csv(snapshots: &[Snapshot]) -> String {
    let mut t = CsvTable::new(["sample", "event", "goal", "point", "x", "y", "z"]);
    for s in snapshots {
        let goal = s.goal.map_or_else(String::new, |g| (g + 1).to_string());
        for (k, p) in s.tracking.iter().enumerate() {
            t.push([
                s.sample.to_string(),
                s.moment.name().to_string(),
                goal.clone(),
                k.to_string(),
                num(p[0]),
                num(p[1]),
                num(p[2]),
            ]);
        }
    }
    t.to_csv()
}

/// `grippers.csv`: one row per gripper per snapshot, in long form
/// (`sample,event,goal,gripper,x,y,z,roll,pitch,yaw`, angles in degrees as in scenario
/// files).
pub(crate) fn grippers_csv(snapshots: &[Snapshot], names: &[String]) -> String {
    let mut t = CsvTable::new([
        "sample", "event", "goal", "gripper", "x", "y", "z", "roll", "pitch", "yaw",
    ]);
    for s in snapshots {
        let goal = s.goal.map_or_else(String::new, |g| (g + 1).to_string());
        for (k, pose) in s.grippers.iter().enumerate() {
            let name = names.get(k).cloned().unwrap_or_else(|| k.to_string());
            let mut row = vec![
                s.sample.to_string(),
                s.moment.name().to_string(),
                goal.clone(),
                name,
            ];
            row.extend(pose[..3].iter().map(|v| num(*v)));
            row.extend(pose[3..].iter().map(|v| num(v.to_degrees())));
            t.push(row);
        }
    }
    t.to_csv()
}

/// Takes the snapshots of a run as it goes: after each planner step, one per event of
/// a moment (and one every [`INITIAL_SNAPSHOT_EVERY`] samples of the initial motions).
/// It only reads the simulator and the planner, so the run is the same with or without
/// it.
pub(crate) struct SnapshotTaker {
    events_seen: usize,
    last_initial: usize,
    /// The snapshots so far.
    pub(crate) snapshots: Vec<Snapshot>,
}

impl SnapshotTaker {
    /// A taker with the start's snapshot.
    pub(crate) fn start(sim: &crate::Simulation, true_mse: impl Fn(usize) -> f64) -> Self {
        let mut taker = Self {
            events_seen: 0,
            last_initial: 0,
            snapshots: Vec::new(),
        };
        taker.push(sim, Moment::Start, 0, None, None, true_mse(0));
        taker
    }

    fn push(
        &mut self,
        sim: &crate::Simulation,
        moment: Moment,
        sample: usize,
        goal: Option<usize>,
        mse: Option<f64>,
        true_mse: f64,
    ) {
        self.snapshots.push(Snapshot {
            sample,
            moment,
            goal,
            mse,
            true_mse,
            tracking: sim.tracking(),
            nodes: sim.nodes(),
            grippers: sim.gripper_poses(),
        });
    }

    /// Snapshots of the events the planner recorded since the last call, on the
    /// simulator as it is now (before the commanded move is executed).
    pub(crate) fn after_step(
        &mut self,
        planner: &dlo_planner::Planner,
        sim: &crate::Simulation,
        true_mse: impl Fn(usize) -> f64,
    ) {
        let trace = planner.trace();
        let last_stage = trace.samples.last().map(|s| (s.stage, s.mse));
        for e in &trace.events[self.events_seen..] {
            let Some(moment) = Moment::of_event(e) else {
                continue;
            };
            let (sample, goal, mse) = match e {
                Event::Decision {
                    sample, goal, mse, ..
                }
                | Event::GoalReached {
                    sample, goal, mse, ..
                } => (*sample, Some(*goal), Some(*mse)),
                Event::WaypointReached { sample, .. } => {
                    (*sample, None, last_stage.map(|(_, m)| m))
                }
                Event::Done { sample } | Event::Failed { sample, .. } => match last_stage {
                    Some((dlo_planner::Stage::Tracking { goal }, m)) => {
                        (*sample, Some(goal), Some(m))
                    }
                    other => (*sample, None, other.map(|(_, m)| m)),
                },
                _ => continue,
            };
            self.push(sim, moment, sample, goal, mse, true_mse(goal.unwrap_or(0)));
        }
        self.events_seen = trace.events.len();
        let n = planner.samples();
        if matches!(planner.phase(), dlo_planner::Phase::InitialMotion { .. })
            && n >= self.last_initial + INITIAL_SNAPSHOT_EVERY
        {
            self.last_initial = n;
            self.push(
                sim,
                Moment::Initial,
                n,
                None,
                planner.current_mse(),
                true_mse(0),
            );
        }
    }
}
