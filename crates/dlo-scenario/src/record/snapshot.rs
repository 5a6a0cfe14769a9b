//! The cable's shapes on record: snapshots of the simulated scene at the run's
//! moments (the start, the initial motions, every control decision, each goal's end,
//! the end of the run) and their long-form tables `cable.csv` and `grippers.csv`.

use dlo_planner::Event;
use serde::{Deserialize, Serialize};

use crate::output::{CsvTable, num};

/// During the initial motions (no decisions), a snapshot every this many samples.
pub const INITIAL_SNAPSHOT_EVERY: usize = 50;

/// Most *periodic* snapshots a run keeps (the initial motions' every
/// [`INITIAL_SNAPSHOT_EVERY`] samples, the waypoints and the control decisions). When
/// a run would keep more, every other one is dropped and from then on only every
/// other one is taken (the stride doubles), so a run keeps between half of this and
/// this many, evenly spread over the run, however long it is. The landmarks (the
/// start, each goal reached, the end) are always kept: at most two plus one per goal.
pub const MAX_PERIODIC_SNAPSHOTS: usize = 2_000;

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

    /// Whether snapshots of this moment are periodic (thinned on long runs, see
    /// [`MAX_PERIODIC_SNAPSHOTS`]) rather than landmarks (always kept).
    pub fn is_periodic(self) -> bool {
        matches!(self, Self::Initial | Self::Waypoint | Self::Decision)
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
    /// With a camera: the tracking points as the point-cloud tracker saw them at
    /// its last frame (what the planner was given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracked: Option<Vec<[f64; 3]>>,
    /// With a camera: its last frame's cloud, strided to at most
    /// [`CLOUD_KEPT`](crate::CLOUD_KEPT) points.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cloud: Option<Vec<[f64; 3]>>,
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
    points_csv(snapshots, |s| Some(&s.tracking))
}

/// `tracked.csv` (the tracker's tracking points) or `cloud.csv` (the camera's
/// strided cloud, `point` its index) in `cable.csv`'s form; `None` without a
/// camera.
pub(crate) fn camera_csv(snapshots: &[Snapshot], cloud: bool) -> Option<String> {
    fn tracked(s: &Snapshot) -> Option<&Vec<[f64; 3]>> {
        s.tracked.as_ref()
    }
    fn cloud_of(s: &Snapshot) -> Option<&Vec<[f64; 3]>> {
        s.cloud.as_ref()
    }
    let pick = if cloud { cloud_of } else { tracked };
    snapshots
        .iter()
        .any(|s| pick(s).is_some())
        .then(|| points_csv(snapshots, pick))
}

/// One row per point of `points(snapshot)` per snapshot, long form.
fn points_csv(snapshots: &[Snapshot], points: fn(&Snapshot) -> Option<&Vec<[f64; 3]>>) -> String {
    let mut t = CsvTable::new(["sample", "event", "goal", "point", "x", "y", "z"]);
    for s in snapshots {
        let goal = s.goal.map_or_else(String::new, |g| (g + 1).to_string());
        for (k, p) in points(s).into_iter().flatten().enumerate() {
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
    t.into_csv()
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
    t.into_csv()
}

/// Takes the snapshots of a run as it goes: after each planner step, one per event of
/// a moment (and one every [`INITIAL_SNAPSHOT_EVERY`] samples of the initial motions),
/// the periodic ones thinned to at most [`MAX_PERIODIC_SNAPSHOTS`]. It only reads the
/// simulator and the planner, so the run is the same with or without it.
pub(crate) struct SnapshotTaker {
    events_seen: usize,
    last_initial: usize,
    /// The snapshots so far.
    pub(crate) snapshots: Vec<Snapshot>,
    thinning: Thinning,
}

/// The periodic snapshots' thinning: the `k`-th periodic candidate of the run is kept
/// while `k` is a multiple of `stride`; the stride doubles whenever more than `cap` are
/// kept, and the kept ones that are no longer multiples are dropped.
struct Thinning {
    cap: usize,
    stride: usize,
    candidates: usize,
    /// The candidate rank of each kept snapshot (`None` for a landmark), parallel to
    /// the taker's snapshots.
    ranks: Vec<Option<usize>>,
    kept: usize,
}

impl Thinning {
    fn new(cap: usize) -> Self {
        Self {
            cap: cap.max(1),
            stride: 1,
            candidates: 0,
            ranks: Vec::new(),
            kept: 0,
        }
    }

    /// Whether the next snapshot of `moment` is to be taken; records its rank if so.
    fn admit(&mut self, moment: Moment) -> bool {
        if !moment.is_periodic() {
            self.ranks.push(None);
            return true;
        }
        let rank = self.candidates;
        self.candidates += 1;
        if !rank.is_multiple_of(self.stride) {
            return false;
        }
        self.ranks.push(Some(rank));
        self.kept += 1;
        true
    }

    /// Doubles the stride while more than `cap` periodic snapshots are kept, dropping
    /// those of `snapshots` whose rank is no longer a multiple of it.
    fn thin(&mut self, snapshots: &mut Vec<Snapshot>) {
        while self.kept > self.cap {
            self.stride *= 2;
            let stride = self.stride;
            let mut ranks = self.ranks.iter();
            snapshots.retain(|_| {
                ranks
                    .next()
                    .is_some_and(|r| r.is_none_or(|r| r % stride == 0))
            });
            self.ranks.retain(|r| r.is_none_or(|r| r % stride == 0));
            self.kept = self.ranks.iter().filter(|r| r.is_some()).count();
        }
    }
}

impl SnapshotTaker {
    /// A taker with the start's snapshot.
    pub(crate) fn start(sim: &crate::Simulation, true_mse: impl Fn(usize) -> f64) -> Self {
        Self::with_cap(sim, true_mse, MAX_PERIODIC_SNAPSHOTS)
    }

    /// A taker keeping at most `cap` periodic snapshots.
    pub(crate) fn with_cap(
        sim: &crate::Simulation,
        true_mse: impl Fn(usize) -> f64,
        cap: usize,
    ) -> Self {
        let mut taker = Self {
            events_seen: 0,
            last_initial: 0,
            snapshots: Vec::new(),
            thinning: Thinning::new(cap),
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
        if !self.thinning.admit(moment) {
            return;
        }
        let (cloud, tracked) = sim.camera_frame().map(|f| (f.cloud, f.tracked)).unzip();
        self.snapshots.push(Snapshot {
            sample,
            moment,
            goal,
            mse,
            true_mse,
            tracking: sim.tracking(),
            nodes: sim.nodes(),
            grippers: sim.gripper_poses(),
            tracked,
            cloud,
        });
        self.thinning.thin(&mut self.snapshots);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn snapshot(sample: usize, moment: Moment) -> Snapshot {
        Snapshot {
            sample,
            moment,
            goal: None,
            mse: None,
            true_mse: 0.0,
            tracking: Vec::new(),
            nodes: Vec::new(),
            grippers: Vec::new(),
            tracked: None,
            cloud: None,
        }
    }

    /// Pushes `n` decisions (a goal reached every 1 000) through a thinning of `cap`.
    fn thinned(n: usize, cap: usize) -> Vec<Snapshot> {
        let mut thinning = Thinning::new(cap);
        let mut kept = Vec::new();
        for k in 0..n {
            let moment = if k % 1000 == 999 {
                Moment::GoalReached
            } else {
                Moment::Decision
            };
            if thinning.admit(moment) {
                kept.push(snapshot(k, moment));
                thinning.thin(&mut kept);
            }
        }
        kept
    }

    #[test]
    fn a_long_run_keeps_between_half_the_cap_and_the_cap_evenly_spread() {
        let kept = thinned(100_000, 64);
        let periodic: Vec<usize> = kept
            .iter()
            .filter(|s| s.moment.is_periodic())
            .map(|s| s.sample)
            .collect();
        assert!((32..=64).contains(&periodic.len()), "{}", periodic.len());
        // Evenly spread from the first: one stride apart (the goal-reached landmarks
        // take ranks too, so a step is one or two strides of samples).
        assert_eq!(periodic[0], 0);
        let gaps: Vec<usize> = periodic.windows(2).map(|w| w[1] - w[0]).collect();
        let (lo, hi) = (gaps.iter().min().unwrap(), gaps.iter().max().unwrap());
        assert!(*hi <= lo + 1, "gaps from {lo} to {hi}");
        assert!(
            *periodic.last().unwrap() > 100_000 - 2 * hi,
            "covers the run"
        );
        // Every landmark kept, and the order is the run's.
        assert_eq!(kept.iter().filter(|s| !s.moment.is_periodic()).count(), 100);
        assert!(kept.windows(2).all(|w| w[0].sample < w[1].sample));
    }

    #[test]
    fn a_short_run_keeps_every_snapshot() {
        assert_eq!(thinned(60, 64).len(), 60);
    }
}
