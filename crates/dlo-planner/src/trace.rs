//! The record of a run: one entry per sample plus the events between them.

use dlo_jacobian::FitReport;
use serde::{Deserialize, Serialize};

use crate::config::Excitation;
use crate::constraint::ConstraintKind;
use crate::failure::Failure;
use crate::recovery::{RecoveryAction, RecoveryReason};

/// The part of the run a sample belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Stage {
    /// Driving initial path `path` towards its waypoint `waypoint`.
    InitialMotion {
        /// Path index in `initial_paths`.
        path: usize,
        /// Waypoint index within the path.
        waypoint: usize,
    },
    /// Tracking goal `goal`.
    Tracking {
        /// Goal index.
        goal: usize,
    },
}

/// One executed sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    /// 0-based index of the sample in the run.
    pub index: usize,
    /// Where in the run it was taken.
    pub stage: Stage,
    /// The goal its MSE refers to (goal 0 during the initial motions).
    pub goal: usize,
    /// `mse(c, c_D,goal)` after the sample (eq. 2.13), `c` the planner's shape
    /// estimate (the observation itself without a shape filter).
    pub mse: f64,
    /// The same MSE of the raw observation, over its visible points.
    #[serde(default)]
    pub observed_mse: f64,
    /// Tracking points the observation did not have.
    #[serde(default)]
    pub hidden: usize,
    /// Visible points the shape estimate rejected as outliers.
    #[serde(default)]
    pub rejected: usize,
    /// The increment the planner commanded (after limit clamping).
    pub commanded: Vec<f64>,
    /// The increment actually observed, `r_new - r_old`: this is what was recorded.
    pub dr: Vec<f64>,
    /// The observed gripper configuration after the sample.
    pub r: Vec<f64>,
    /// DOF whose commanded increment was clamped at a limit (on a dithered initial
    /// segment, also those whose reference point was projected onto the limits).
    pub clamped: Vec<usize>,
    /// Samples in the window after the push (never above `n_max`).
    pub window_len: usize,
    /// Whether this push evicted the oldest sample (an eviction event).
    pub evicted: bool,
}

/// Something that happened between samples. `sample` fields count the samples
/// executed before the event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Event {
    /// An initial waypoint was reached (or its increments were used up).
    WaypointReached {
        /// Samples so far.
        sample: usize,
        /// Path index.
        path: usize,
        /// Waypoint index.
        waypoint: usize,
        /// Norm (scaled) of `waypoint - r` left over; 0 for a faithful plant.
        error: f64,
    },
    /// A dithered initial segment begins
    /// ([`PlannerConfig::excitation`](crate::PlannerConfig::excitation)).
    ExcitedSegment {
        /// Samples so far.
        sample: usize,
        /// Path index.
        path: usize,
        /// Waypoint index (the segment's end).
        waypoint: usize,
        /// Increments (samples) the segment is driven in.
        increments: usize,
        /// Half cycles per DOF actually used (after the cap of one per ten increments).
        half_cycles: Vec<u32>,
        /// Norm (scaled) of the straight segment, from the observed start to the waypoint.
        straight_length: f64,
    },
    /// The initial motions are over.
    InitialMotionDone {
        /// Samples so far.
        sample: usize,
        /// MSE to goal 0 after the initial motions.
        mse: f64,
    },
    /// The model was fitted.
    Refit {
        /// Samples so far.
        sample: usize,
        /// `None` for the initial fit, else the goal being tracked.
        goal: Option<usize>,
        /// MSE to the current goal at the refit.
        mse: f64,
        /// The estimator's report.
        report: FitReport,
        /// Samples in the window.
        window_len: usize,
    },
    /// The adaptive window ([`WindowRule::Adaptive`](crate::WindowRule::Adaptive))
    /// dropped its oldest samples because the model stopped predicting; a fit on the
    /// rest follows (a [`Refit`](Self::Refit) or [`RefitFailed`](Self::RefitFailed)).
    WindowCut {
        /// Samples so far.
        sample: usize,
        /// The goal being tracked.
        goal: usize,
        /// The model's prediction error, relative to the predicted displacement.
        prediction_error: f64,
        /// Samples in the window before the cut.
        from: usize,
        /// Samples in the window after it.
        to: usize,
    },
    /// The planner found its steps collapsed or its MSE no longer falling before the
    /// goal, and did something about it ([`Recovery`](crate::Recovery)).
    Recovery {
        /// Samples so far.
        sample: usize,
        /// The goal being tracked.
        goal: usize,
        /// MSE to the goal then.
        mse: f64,
        /// Why.
        reason: RecoveryReason,
        /// What it did.
        action: RecoveryAction,
    },
    /// A fit failed; the previous model (if any) stays in use.
    RefitFailed {
        /// Samples so far.
        sample: usize,
        /// `None` for the initial fit, else the goal being tracked.
        goal: Option<usize>,
        /// The estimator's error message.
        error: String,
        /// Whether an earlier model was kept.
        kept_previous: bool,
    },
    /// Tracking of a goal began.
    GoalStarted {
        /// Samples so far.
        sample: usize,
        /// Goal index.
        goal: usize,
        /// MSE to the goal at its start.
        mse: f64,
    },
    /// A control decision was made (eq. 2.11 and 2.12).
    Decision {
        /// Samples so far.
        sample: usize,
        /// Goal index.
        goal: usize,
        /// MSE to the goal when deciding.
        mse: f64,
        /// Norm (scaled) of `G (c_D - c_C)` before bounding.
        proposed_norm: f64,
        /// Norm (scaled) after the step bound / minimum step.
        norm: f64,
        /// Number of increments (samples) it is executed as.
        increments: usize,
    },
    /// The constrained decision that bounds the [`Event::Decision`] right after it.
    ConstrainedDecision {
        /// Samples so far.
        sample: usize,
        /// Goal index.
        goal: usize,
        /// Rows of the programme (limits and obstacle rows; the step bound aside).
        rows: usize,
        /// The constraints active at the decision (the step bound included).
        active: Vec<ConstraintKind>,
        /// Solver iterations (0: the model's step, scaled to the bound, kept every row).
        iterations: u32,
        /// Whether the thesis's step was blocked and the admissible step minimising
        /// the model's predicted shape error was taken instead.
        #[serde(default)]
        shape_objective: bool,
    },
    /// A goal was reached.
    GoalReached {
        /// Samples so far.
        sample: usize,
        /// Goal index.
        goal: usize,
        /// MSE at that moment (`<= eps`).
        mse: f64,
        /// Samples spent on the goal.
        samples_in_goal: usize,
        /// Decisions made for the goal.
        decisions: usize,
    },
    /// Every goal was reached.
    Done {
        /// Samples in the run.
        sample: usize,
    },
    /// The run failed.
    Failed {
        /// Samples in the run.
        sample: usize,
        /// Why.
        failure: Failure,
    },
}

/// One line of a thesis-style result table (one goal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalRow {
    /// Goal index.
    pub goal: usize,
    /// Its threshold.
    pub eps: f64,
    /// MSE when the goal started (for goal 0: after the initial motions).
    pub start_mse: Option<f64>,
    /// MSE after a third of the goal's samples.
    pub third_mse: Option<f64>,
    /// MSE after two thirds of the goal's samples.
    pub two_thirds_mse: Option<f64>,
    /// MSE at the end: when reached, else the last one seen on the goal.
    pub final_mse: Option<f64>,
    /// `(samples so far, MSE)` at each periodic refit while tracking the goal.
    pub refit_mse: Vec<(usize, f64)>,
    /// Samples spent on the goal.
    pub samples: usize,
    /// Control decisions made for the goal.
    pub decisions: usize,
    /// Whether it was reached.
    pub reached: bool,
}

/// How much of a run the planner's [`Trace`] keeps
/// ([`PlannerConfig::trace`](crate::PlannerConfig::trace)).
///
/// A sample record holds about `3 m + 10` numbers (about 200 bytes at `m = 4`); a
/// robot sampling at 100 Hz adds some 70 MB an hour to a full trace. The planner's
/// decisions never read the trace, so what it keeps changes no command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum TraceRetention {
    /// Every sample and every event (default): the trace of a whole run, bounded by
    /// [`max_samples_total`](crate::PlannerConfig::max_samples_total).
    #[default]
    Full,
    /// The most recent records: at least the newest `samples` sample records and
    /// `events` events (both at least 1), and at most twice as many; older ones are
    /// dropped in batches and counted ([`Trace::dropped_samples`]). Memory stays
    /// bounded however long the run. [`Trace::goal_rows`] is whole all the same;
    /// the other summaries ([`Trace::refits`], [`Trace::failure`]...) see only what
    /// is kept.
    Recent {
        /// Sample records kept at least.
        samples: usize,
        /// Events kept at least.
        events: usize,
    },
    /// No sample record and no event: only the counters. For a robot that logs
    /// elsewhere (e.g. through `tracing`); [`Planner::failure`](crate::Planner::failure)
    /// and [`Planner::phase`](crate::Planner::phase) still say how the run ended.
    Off,
}

impl TraceRetention {
    /// The first rule this breaks, as `(field, value, rule)`.
    pub(crate) fn check(&self) -> Option<(&'static str, usize, &'static str)> {
        match *self {
            Self::Recent { samples: 0, .. } => Some((
                "trace.samples",
                0,
                "must be at least 1 (TraceRetention::Off keeps none)",
            )),
            Self::Recent { events: 0, .. } => Some((
                "trace.events",
                0,
                "must be at least 1 (TraceRetention::Off keeps none)",
            )),
            _ => None,
        }
    }

    /// How many records of a kind to keep at least, `None` for all; `Some(0)` for
    /// none.
    fn keep(&self, kind: RecordKind) -> Option<usize> {
        match (*self, kind) {
            (Self::Full, _) => None,
            (Self::Recent { samples, .. }, RecordKind::Sample) => Some(samples),
            (Self::Recent { events, .. }, RecordKind::Event) => Some(events),
            (Self::Off, _) => Some(0),
        }
    }
}

/// The two kinds of record a [`Trace`] holds.
#[derive(Debug, Clone, Copy)]
enum RecordKind {
    Sample,
    Event,
}

/// Appends `record` to `records` keeping at least the newest `keep` (all for
/// `None`): when `records` reaches `2 keep`, its oldest `keep` are dropped, so a push
/// costs O(1) amortised. Returns how many were dropped.
fn push_bounded<T>(records: &mut Vec<T>, keep: Option<usize>, record: impl FnOnce() -> T) -> usize {
    match keep {
        None => {
            records.push(record());
            0
        }
        Some(0) => 1,
        Some(keep) => {
            let mut dropped = 0;
            if records.len() >= 2 * keep {
                dropped = records.len() - keep + 1;
                records.drain(..dropped);
            }
            records.push(record());
            dropped
        }
    }
}

/// The numbers [`Trace::goal_rows`] needs, per goal, tallied from every sample and
/// event the trace is given (whatever its retention keeps).
///
/// Memory: a few numbers per goal and one per fit while it was tracked, and, for
/// the goal being tracked, the MSEs of its newest two thirds of samples (8 bytes
/// each): the MSE after a third of a goal's samples is only known once the goal
/// ends, and every sample from a third of the way on may still become it. A
/// reached goal keeps its three MSEs and drops the rest, so only the goal being
/// tracked holds samples, at most
/// [`max_samples_per_goal`](crate::PlannerConfig::max_samples_per_goal).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub(crate) struct GoalTally {
    /// Per goal index; a goal without any event or sample yet is `None`.
    goals: Vec<Option<GoalCounts>>,
}

/// One goal's tally ([`GoalTally`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
struct GoalCounts {
    /// The MSE of its first [`Event::GoalStarted`].
    start_mse: Option<f64>,
    /// The MSE of its first [`Event::GoalReached`].
    reached_mse: Option<f64>,
    /// [`Event::Decision`]s for it.
    decisions: usize,
    /// `(samples so far, MSE)` of each fit while it was tracked ([`Event::Refit`]).
    refit_mse: Vec<(usize, f64)>,
    /// Its samples so far.
    samples: usize,
    /// Index (among the goal's samples) of `tail[0]`.
    tail_start: usize,
    /// The MSEs of its samples from `tail_start` on, the ones the 1/3, 2/3 and final
    /// MSEs may still need; empty once the goal is reached (`frozen`).
    tail: std::collections::VecDeque<f64>,
    /// The MSEs after 1/3, 2/3 and all of its samples, fixed when it was reached.
    frozen: Option<[Option<f64>; 3]>,
}

impl GoalCounts {
    /// The MSE after the first `k` of the goal's samples (`k = 0`: at its start).
    fn after(&self, k: usize) -> Option<f64> {
        match k.checked_sub(1) {
            None => self.start_mse,
            Some(i) => i
                .checked_sub(self.tail_start)
                .and_then(|j| self.tail.get(j).copied()),
        }
    }

    /// The MSEs after 1/3, 2/3 and all of the goal's samples.
    fn thirds(&self) -> [Option<f64>; 3] {
        self.frozen.unwrap_or_else(|| {
            let n = self.samples;
            [self.after(n / 3), self.after(2 * n / 3), self.after(n)]
        })
    }

    fn sample(&mut self, mse: f64) {
        if self.frozen.is_some() {
            // The planner records no sample of a goal after reaching it.
            return;
        }
        self.tail.push_back(mse);
        self.samples += 1;
        // The earliest sample any later count may still ask for: the one after
        // which a third of the goal's samples have passed.
        let needed = (self.samples / 3).saturating_sub(1);
        while self.tail_start < needed && self.tail.pop_front().is_some() {
            self.tail_start += 1;
        }
    }
}

impl GoalTally {
    /// Whether nothing was tallied (a new trace, or one read from an older file).
    pub(crate) fn is_empty(&self) -> bool {
        self.goals.is_empty()
    }

    /// Goal `goal`'s counts, made on first use.
    fn counts(&mut self, goal: usize) -> &mut GoalCounts {
        if self.goals.len() <= goal {
            self.goals.resize(goal + 1, None);
        }
        self.goals[goal].get_or_insert_with(GoalCounts::default)
    }

    /// A sample taken while tracking `goal`, with its MSE.
    fn sample(&mut self, goal: usize, mse: f64) {
        self.counts(goal).sample(mse);
    }

    /// Counts what `event` says about a goal; other events are ignored.
    fn event(&mut self, event: &Event) {
        match *event {
            Event::GoalStarted { goal, mse, .. } => {
                self.counts(goal).start_mse.get_or_insert(mse);
            }
            Event::Decision { goal, .. } => self.counts(goal).decisions += 1,
            Event::Refit {
                sample,
                goal: Some(goal),
                mse,
                ..
            } => self.counts(goal).refit_mse.push((sample, mse)),
            Event::GoalReached { goal, mse, .. } => {
                let counts = self.counts(goal);
                if counts.reached_mse.is_none() {
                    counts.reached_mse = Some(mse);
                    counts.frozen = Some(counts.thirds());
                    counts.tail = std::collections::VecDeque::new();
                }
            }
            _ => {}
        }
    }

    /// The row of `goal` (threshold `eps`), if it was started.
    fn row(&self, goal: usize, eps: f64) -> Option<GoalRow> {
        let counts = self.goals.get(goal)?.as_ref()?;
        let start_mse = counts.start_mse?;
        let [third_mse, two_thirds_mse, last_mse] = counts.thirds();
        Some(GoalRow {
            goal,
            eps,
            start_mse: Some(start_mse),
            third_mse,
            two_thirds_mse,
            final_mse: counts.reached_mse.or(last_mse),
            refit_mse: counts.refit_mse.clone(),
            samples: counts.samples,
            decisions: counts.decisions,
            reached: counts.reached_mse.is_some(),
        })
    }
}

/// Everything that happened in a run, serialisable with serde.
///
/// Memory: about `3 m + 10` numbers per sample kept; what is kept is the config's
/// [`TraceRetention`]. The numbers of [`goal_rows`](Self::goal_rows) are kept
/// whatever it keeps: a few per goal, and one per sample of the goal being tracked.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Trace {
    /// The estimator's name.
    pub estimator: String,
    /// Gripper DOF.
    pub m: usize,
    /// Cable coordinates.
    pub d: usize,
    /// `n_max` of the run.
    pub n_max: usize,
    /// `t_max` of the run.
    pub t_max: usize,
    /// Threshold of each goal.
    pub eps: Vec<f64>,
    /// The excitation of the initial motions, if any
    /// ([`PlannerConfig::excitation`](crate::PlannerConfig::excitation)); absent in
    /// older traces.
    #[serde(default)]
    pub excitation: Option<Excitation>,
    /// One record per executed sample, in order (the newest ones only, with a
    /// bounded [`retention`](Self::retention)).
    pub samples: Vec<SampleRecord>,
    /// The events, in order (likewise).
    pub events: Vec<Event>,
    /// What the trace keeps.
    #[serde(default)]
    pub retention: TraceRetention,
    /// Sample records dropped (or never kept) under the retention: `samples[0]` is
    /// sample `dropped_samples` of the run.
    #[serde(default)]
    pub dropped_samples: usize,
    /// Events dropped (or never kept) under the retention.
    #[serde(default)]
    pub dropped_events: usize,
    /// What [`goal_rows`](Self::goal_rows) is computed from, kept whatever the
    /// retention (absent in older traces, whose rows come from their records).
    #[serde(default, skip_serializing_if = "GoalTally::is_empty")]
    pub(crate) goal_tally: GoalTally,
    /// The run's events counted by kind, whatever the retention (zero in traces
    /// written before the counts existed).
    #[serde(default)]
    pub counts: EventCounts,
}

/// The run's events counted by kind ([`Trace::counts`]): counted as they are
/// recorded, before the [`TraceRetention`] drops any, so they are whole on a run of
/// any length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct EventCounts {
    /// Successful fits ([`Event::Refit`]), the initial one included.
    pub refits: usize,
    /// Control decisions ([`Event::Decision`]).
    pub decisions: usize,
    /// Cuts of the adaptive window ([`Event::WindowCut`]).
    pub window_cuts: usize,
    /// Recoveries that probed the plant ([`Event::Recovery`] with
    /// [`RecoveryAction::Probe`](crate::RecoveryAction::Probe)).
    pub probes: usize,
}

impl EventCounts {
    fn count(&mut self, event: &Event) {
        match event {
            Event::Refit { .. } => self.refits += 1,
            Event::Decision { .. } => self.decisions += 1,
            Event::WindowCut { .. } => self.window_cuts += 1,
            Event::Recovery {
                action: crate::RecoveryAction::Probe { .. },
                ..
            } => self.probes += 1,
            _ => {}
        }
    }
}

impl Trace {
    /// An empty trace keeping what `retention` says.
    pub(crate) fn with_retention(retention: TraceRetention) -> Self {
        Self {
            retention,
            ..Self::default()
        }
    }

    /// Records a sample: its goal's tally first, then the record if the retention
    /// keeps it.
    pub(crate) fn push_sample(
        &mut self,
        stage: Stage,
        mse: f64,
        record: impl FnOnce() -> SampleRecord,
    ) {
        if let Stage::Tracking { goal } = stage {
            self.goal_tally.sample(goal, mse);
        }
        let keep = self.retention.keep(RecordKind::Sample);
        self.dropped_samples += push_bounded(&mut self.samples, keep, record);
    }

    /// Records an event: its goal's tally first, then the event if the retention
    /// keeps it.
    pub(crate) fn push_event(&mut self, event: Event) {
        self.goal_tally.event(&event);
        self.counts.count(&event);
        let keep = self.retention.keep(RecordKind::Event);
        self.dropped_events += push_bounded(&mut self.events, keep, || event);
    }

    /// The successful fits: `(samples so far, goal (None for the initial fit), report)`.
    pub fn refits(&self) -> impl Iterator<Item = (usize, Option<usize>, &FitReport)> + '_ {
        self.events.iter().filter_map(|e| match e {
            Event::Refit {
                sample,
                goal,
                report,
                ..
            } => Some((*sample, *goal, report)),
            _ => None,
        })
    }

    /// The failure, if the run failed.
    pub fn failure(&self) -> Option<&Failure> {
        self.events.iter().find_map(|e| match e {
            Event::Failed { failure, .. } => Some(failure),
            _ => None,
        })
    }

    /// Whether every goal was reached.
    pub fn is_done(&self) -> bool {
        self.events.iter().any(|e| matches!(e, Event::Done { .. }))
    }

    /// The MSE to goal 0 right after the initial motions.
    pub fn mse_after_initial_motion(&self) -> Option<f64> {
        self.events.iter().find_map(|e| match e {
            Event::InitialMotionDone { mse, .. } => Some(*mse),
            _ => None,
        })
    }

    /// The samples taken while tracking `goal`.
    pub fn goal_samples(&self, goal: usize) -> impl Iterator<Item = &SampleRecord> + '_ {
        self.samples
            .iter()
            .filter(move |s| s.stage == Stage::Tracking { goal })
    }

    /// One [`GoalRow`] per goal that was started, in order.
    ///
    /// The rows are whole whatever the [`retention`](Self::retention): the trace
    /// keeps a tally per goal from every sample and event it is given, before the
    /// retention drops any. A trace read from a file written before the tally
    /// existed computes them from its records instead.
    pub fn goal_rows(&self) -> Vec<GoalRow> {
        if self.goal_tally.is_empty() {
            return self.goal_rows_from_records();
        }
        self.eps
            .iter()
            .enumerate()
            .filter_map(|(goal, &eps)| self.goal_tally.row(goal, eps))
            .collect()
    }

    /// [`goal_rows`](Self::goal_rows) from the records kept (all of them only with
    /// [`TraceRetention::Full`]).
    fn goal_rows_from_records(&self) -> Vec<GoalRow> {
        let mut rows = Vec::new();
        for (goal, &eps) in self.eps.iter().enumerate() {
            let Some(start_mse) = self.events.iter().find_map(|e| match e {
                Event::GoalStarted { goal: g, mse, .. } if *g == goal => Some(*mse),
                _ => None,
            }) else {
                continue;
            };
            let samples: Vec<f64> = self.goal_samples(goal).map(|s| s.mse).collect();
            let after = |k: usize| {
                if k == 0 {
                    Some(start_mse)
                } else {
                    samples.get(k - 1).copied()
                }
            };
            let n = samples.len();
            let reached_mse = self.events.iter().find_map(|e| match e {
                Event::GoalReached { goal: g, mse, .. } if *g == goal => Some(*mse),
                _ => None,
            });
            let decisions = self
                .events
                .iter()
                .filter(|e| matches!(e, Event::Decision { goal: g, .. } if *g == goal))
                .count();
            let refit_mse = self
                .events
                .iter()
                .filter_map(|e| match e {
                    Event::Refit {
                        sample,
                        goal: Some(g),
                        mse,
                        ..
                    } if *g == goal => Some((*sample, *mse)),
                    _ => None,
                })
                .collect();
            rows.push(GoalRow {
                goal,
                eps,
                start_mse: Some(start_mse),
                third_mse: after(n / 3),
                two_thirds_mse: after(2 * n / 3),
                final_mse: reached_mse.or_else(|| after(n)),
                refit_mse,
                samples: n,
                decisions,
                reached: reached_mse.is_some(),
            });
        }
        rows
    }

    /// The goal rows as a Markdown table (MSE at start, 1/3, 2/3 and end of each goal).
    pub fn goal_table_markdown(&self) -> String {
        let fmt = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.4}"));
        let mut out = String::from(
            "| goal | eps | start MSE | MSE at 1/3 | MSE at 2/3 | final MSE | samples | decisions | refits | reached |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
        );
        for row in self.goal_rows() {
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                row.goal,
                row.eps,
                fmt(row.start_mse),
                fmt(row.third_mse),
                fmt(row.two_thirds_mse),
                fmt(row.final_mse),
                row.samples,
                row.decisions,
                row.refit_mse.len(),
                if row.reached { "yes" } else { "no" },
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use dlo_jacobian::{ForwardLeastSquares, ForwardLsConfig};

    use super::*;
    use crate::{Goal, Observation, Planner, PlannerConfig, Plant, StepSizes};

    /// Two tracking points that move linearly with a 2-DOF gripper.
    struct Toy([f64; 2]);

    fn points(r: [f64; 2]) -> [f64; 6] {
        [r[0], r[1], 0.0, 0.5 * r[0], 0.5 * r[1] + 0.1 * r[0], 0.0]
    }

    impl Plant for Toy {
        type Error = std::convert::Infallible;
        fn observe(&mut self) -> Result<Observation, Self::Error> {
            Ok(Observation::from_slices(&points(self.0), &self.0))
        }
        fn apply(&mut self, dr: &[f64]) -> Result<(), Self::Error> {
            self.0[0] += dr[0];
            self.0[1] += dr[1];
            Ok(())
        }
    }

    /// A two-goal run of the toy plant keeping what `retention` says.
    fn toy_run(retention: TraceRetention) -> Trace {
        let goals = vec![
            Goal::new(points([12.0, 6.0]), 1e-4),
            Goal::new(points([-4.0, 9.0]), 1e-4),
        ];
        let steps = StepSizes {
            step_bound: 2.0,
            sample_increment: 0.25,
        };
        let mut config =
            PlannerConfig::new(goals, vec![vec![vec![1.0, 0.0], vec![1.0, 1.0]]], steps);
        config.t_max = 7; // periodic refits within each goal
        config.trace = retention;
        let estimator = ForwardLeastSquares::new(2, 6, ForwardLsConfig::default()).unwrap();
        let outcome = Planner::with_estimator(config, estimator)
            .unwrap()
            .run(&mut Toy([0.0, 0.0]));
        assert!(outcome.is_done(), "{:?}", outcome.result);
        outcome.trace
    }

    #[test]
    fn goal_rows_are_whole_whatever_the_retention() {
        let full = toy_run(TraceRetention::Full);
        let rows = full.goal_rows();
        // The tally's rows are the records' rows, and they have something to compare.
        assert_eq!(rows, full.goal_rows_from_records());
        assert_eq!(rows.len(), 2);
        assert!(
            rows.iter()
                .all(|r| r.reached && r.samples >= 3 && r.decisions > 0)
        );
        assert!(rows.iter().any(|r| !r.refit_mse.is_empty()));
        for retention in [
            TraceRetention::Recent {
                samples: 1,
                events: 1,
            },
            TraceRetention::Off,
        ] {
            let bounded = toy_run(retention);
            assert!(bounded.samples.len() < 2 && bounded.events.len() < 2);
            // The records alone no longer give the rows; the tally does.
            assert_ne!(bounded.goal_rows_from_records(), rows);
            assert_eq!(bounded.goal_rows(), rows, "{retention:?}");
            assert_eq!(bounded.goal_table_markdown(), full.goal_table_markdown());
            assert_eq!(bounded.counts, full.counts, "{retention:?}");
        }
        // The counts are the events', and the toy run has fits and decisions.
        let kind = |f: fn(&Event) -> bool| full.events.iter().filter(|e| f(e)).count();
        assert_eq!(
            full.counts.refits,
            kind(|e| matches!(e, Event::Refit { .. }))
        );
        assert_eq!(
            full.counts.decisions,
            kind(|e| matches!(e, Event::Decision { .. }))
        );
        assert!(full.counts.refits > 0 && full.counts.decisions > 0);
    }

    fn sample(index: usize, goal: usize, mse: f64) -> SampleRecord {
        SampleRecord {
            index,
            stage: Stage::Tracking { goal },
            goal,
            mse,
            observed_mse: mse,
            hidden: 0,
            rejected: 0,
            commanded: vec![0.0],
            dr: vec![0.0],
            r: vec![0.0],
            clamped: Vec::new(),
            window_len: 1,
            evicted: false,
        }
    }

    /// Goal 0 started, `n` samples with distinct MSEs, reached or not.
    fn tallied(retention: TraceRetention, n: usize, reached: bool) -> Trace {
        let mut trace = Trace::with_retention(retention);
        trace.eps = vec![0.5, 0.5];
        trace.push_event(Event::GoalStarted {
            sample: 0,
            goal: 0,
            mse: 100.0,
        });
        for k in 0..n {
            let record = sample(k, 0, 99.0 - k as f64);
            trace.push_sample(record.stage, record.mse, || record);
        }
        if reached {
            trace.push_event(Event::GoalReached {
                sample: n,
                goal: 0,
                mse: 0.25,
                samples_in_goal: n,
                decisions: 0,
            });
        }
        trace
    }

    #[test]
    fn the_thirds_of_every_sample_count_are_those_of_the_records() {
        for n in 0..40 {
            for reached in [false, true] {
                let full = tallied(TraceRetention::Full, n, reached);
                let expected = full.goal_rows_from_records();
                assert_eq!(expected.len(), 1);
                assert_eq!(full.goal_rows(), expected, "n = {n}");
                let off = tallied(TraceRetention::Off, n, reached);
                assert_eq!(off.goal_rows(), expected, "n = {n}, off");
                // Only the goal's last two thirds (and one) are held while it runs,
                // and nothing once it is reached.
                let counts = off.goal_tally.goals[0].as_ref().unwrap();
                let held = if reached {
                    0
                } else {
                    n - (n / 3).saturating_sub(1)
                };
                assert_eq!(counts.tail.len(), held, "n = {n}");
            }
        }
    }

    #[test]
    fn a_trace_round_trips_with_its_tally_and_an_old_one_uses_its_records() {
        let off = tallied(TraceRetention::Off, 10, false);
        let json = serde_json::to_value(&off).unwrap();
        let back: Trace = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(back.goal_rows(), off.goal_rows());
        assert_eq!(back.goal_rows()[0].samples, 10);
        // A trace written before the tally: its rows come from its records.
        let full = tallied(TraceRetention::Full, 10, true);
        let mut old = serde_json::to_value(&full).unwrap();
        assert!(old.as_object_mut().unwrap().remove("goal_tally").is_some());
        assert!(json.get("goal_tally").is_some());
        let back: Trace = serde_json::from_value(old).unwrap();
        assert!(back.goal_tally.is_empty());
        assert_eq!(back.goal_rows(), full.goal_rows());
    }
}
