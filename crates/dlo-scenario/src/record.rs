//! The record of a run: the planner's trace, what the simulator saw at each sample,
//! the shapes, the snapshots of the scene (`snapshot`) and the summary; and how they
//! are written (`trace.csv`, `summary.json`, `cable.csv`, `grippers.csv`, `mse.svg`,
//! `shapes.svg`, `animation.gif`) and printed (the thesis's table form).

use std::path::Path;

use dlo_planner::{Event, Stage, Trace};
use serde::{Deserialize, Serialize};

use crate::error::ScenarioError;
use crate::output::{CsvTable, num, write_atomic, write_atomic_with};
use crate::plot::{self, AnimationInput, Marker, MseSeries, ShapePanel};
use crate::view::SceneView;

#[cfg(feature = "rerun")]
mod recording;
mod snapshot;

#[cfg(feature = "rerun")]
pub use recording::{RERUN_APPLICATION_ID, RERUN_TIMELINE};
pub(crate) use snapshot::SnapshotTaker;
pub use snapshot::{INITIAL_SNAPSHOT_EVERY, MAX_PERIODIC_SNAPSHOTS, Moment, Snapshot};

/// A control decision counts as an *inaccurate gripper action* when the MSE to its
/// goal at the next decision (or at the goal's end) exceeds the MSE when it was made
/// by more than this fraction: the local model pointed the gripper the wrong way.
/// This is how we read the thesis's mark "*Inaccurate gripper action observed"
/// (Table 3.7).
pub const INACCURATE_ACTION_RISE: f64 = 0.25;

/// `trace.csv` is written in chunks of this many bytes of text (1 MiB), not built
/// whole in memory.
pub(crate) const TRACE_CHUNK: usize = 1 << 20;

/// What the simulator saw after one sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimSample {
    /// Smallest gap between the cable surface and any obstacle (or the table);
    /// `+inf` without obstacles. Negative means penetration.
    pub min_gap: f64,
    /// Names of the obstacles the cable touches.
    pub contacts: Vec<String>,
    /// The simulator's noise-free MSE to the sample's goal (eq. 2.13).
    pub true_mse: f64,
}

/// One goal's line of the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalSummary {
    /// 1-based goal index ("Cfg i" in the thesis).
    pub index: usize,
    /// The MSE threshold eps_i.
    pub threshold: f64,
    /// MSE when tracking the goal began ("after initial path i").
    pub initial_mse: Option<f64>,
    /// MSE at one third and two thirds of the goal's samples ("intermediate stage").
    pub intermediate_mse: Vec<f64>,
    /// MSE when reached, or the last one seen: what the planner saw (its shape
    /// estimate).
    pub final_mse: Option<f64>,
    /// The simulator's noise-free MSE when the planner declared the goal reached
    /// (`None` if it never did).
    pub final_true_mse: Option<f64>,
    /// Whether the goal was reached: the planner declared it and its true MSE is at
    /// most the threshold.
    pub reached: bool,
    /// Whether the planner declared it reached (on what it saw).
    pub declared: bool,
    /// Samples spent on the goal.
    pub samples: usize,
    /// Periodic re-fits while tracking the goal.
    pub refits: usize,
    /// Control decisions made for the goal.
    pub decisions: usize,
    /// Decisions that raised the MSE by more than [`INACCURATE_ACTION_RISE`].
    pub inaccurate_actions: usize,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Whether every goal was reached.
    pub success: bool,
    /// One entry per goal.
    pub goals: Vec<GoalSummary>,
    /// Samples in the run, initial motions included.
    pub total_samples: usize,
    /// Samples of the initial motions.
    pub initial_samples: usize,
    /// Observations the planner was given (at most samples + decisions + goals).
    pub observations: usize,
    /// Tracking points hidden, summed over the observations.
    pub hidden_points: usize,
    /// Visible points the planner's shape estimate rejected as outliers, summed over
    /// the samples.
    pub rejected_points: usize,
    /// The tracker's errors of the run (`null` for a perfect tracker).
    pub noise: Option<crate::spec::NoiseSpec>,
    /// MSE to goal 1 after the initial motions.
    pub mse_after_initial_motions: Option<f64>,
    /// Successful fits in the run, the initial one included.
    pub refits: usize,
    /// Why the run failed, or `null`.
    pub failure: Option<String>,
    /// Wall time of the planner run (teaching excluded), seconds.
    pub wall_seconds: f64,
    /// Wall time of teaching the goals, seconds.
    pub teach_seconds: f64,
    /// Largest penetration of the cable into any obstacle over the run (>= 0).
    pub max_penetration: f64,
    /// Smallest gap seen over the run.
    pub min_gap: f64,
    /// Estimator name.
    pub estimator: String,
    /// Window capacity.
    pub n_max: usize,
    /// Re-fit interval.
    pub t_max: usize,
    /// Seed.
    pub seed: u64,
    /// Whether a zero step fitted the model again before failing
    /// (`PlannerConfig::refit_on_zero_step`).
    #[serde(default)]
    pub refit_on_zero_step: bool,
    /// Executed moves the simulator altered (slid along an obstacle) or refused
    /// (`SimulatorSpec::slide_along_obstacles`); 0 when the controller kept clear.
    #[serde(default)]
    pub gripper_corrections: usize,
    /// The decision rule: `constrained` or `unconstrained` (`PlannerSpec::decision`).
    #[serde(default)]
    pub decision: String,
    /// The window rule: `fixed` or `adaptive` (`PlannerSpec::window`).
    #[serde(default)]
    pub window: String,
    /// Cuts of the adaptive window (0 with a fixed one).
    #[serde(default)]
    pub window_cuts: usize,
    /// Probes of the recovery from false fixed points (`PlannerSpec::recovery`), each
    /// followed by a local fit.
    #[serde(default)]
    pub recoveries: usize,
    /// With a camera (`camera`, `dlo run --camera`): how well the point-cloud
    /// tracker followed the cable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracking: Option<crate::sim::TrackingSummary>,
    /// How the diminishing-rigidity prior was used (`PlannerSpec::prior`): `none`,
    /// `start`, `regularised` or `alone`.
    #[serde(default)]
    pub prior: String,
    /// What the search for intermediate goals did (`PlannerSpec::intermediate_goals:
    /// Auto(..)`): the goals it generated with their waypoints and thresholds, and the
    /// way to each scenario goal; `null` without it.
    #[serde(default)]
    pub planning: Option<crate::route::Planning>,
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The summary (`summary.json`).
    pub summary: Summary,
    /// The planner's trace.
    pub trace: Trace,
    /// One entry per sample, in step with `trace.samples`.
    pub sim: Vec<SimSample>,
    /// Names of the actuated DOF (for CSV headers), e.g. `left.x`.
    pub dof_names: Vec<String>,
    /// The initial cable (tracking points).
    pub initial: Vec<[f64; 3]>,
    /// The goals (tracking points).
    pub goals: Vec<Vec<[f64; 3]>>,
    /// The cable when each goal was reached (for the goal the run failed on: where the
    /// cable was when it stopped).
    pub achieved: Vec<Option<Vec<[f64; 3]>>>,
    /// The still scene (obstacles, table), for figures and recordings.
    pub scene: SceneView,
    /// The simulated scene at the run's moments (start, initial motions, decisions,
    /// goals reached, end), in order.
    pub snapshots: Vec<Snapshot>,
}

/// Which of the optional outputs [`RunRecord::write_with`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteOptions {
    /// Write `animation.gif`.
    pub animation: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self { animation: true }
    }
}

impl RunRecord {
    /// Builds the summary fields that come from the trace.
    /// `true_mse[g]` is the simulator's MSE when goal `g` was declared reached;
    /// `thresholds[g]` the goal's threshold as the user gave it (the planner may
    /// test a tighter one on a tracked shape, `tracked_threshold`).
    pub(crate) fn goal_summaries(
        trace: &Trace,
        true_mse: &[Option<f64>],
        thresholds: &[f64],
    ) -> Vec<GoalSummary> {
        let rows = trace.goal_rows();
        let mut out = Vec::new();
        for (goal, &eps) in thresholds.iter().enumerate() {
            let row = rows.iter().find(|r| r.goal == goal);
            let decisions: Vec<(usize, f64)> = trace
                .events
                .iter()
                .filter_map(|e| match e {
                    Event::Decision {
                        goal: g,
                        mse,
                        sample,
                        ..
                    } if *g == goal => Some((*sample, *mse)),
                    _ => None,
                })
                .collect();
            let end_mse = row.and_then(|r| r.final_mse);
            let mut inaccurate = 0;
            for (k, &(_, mse)) in decisions.iter().enumerate() {
                let next = decisions.get(k + 1).map(|d| d.1).or(end_mse);
                if let Some(next) = next
                    && next > mse * (1.0 + INACCURATE_ACTION_RISE)
                {
                    inaccurate += 1;
                }
            }
            out.push(GoalSummary {
                index: goal + 1,
                threshold: eps,
                initial_mse: row.and_then(|r| r.start_mse),
                intermediate_mse: row
                    .map(|r| {
                        [r.third_mse, r.two_thirds_mse]
                            .into_iter()
                            .flatten()
                            .collect()
                    })
                    .unwrap_or_default(),
                final_mse: end_mse,
                final_true_mse: true_mse.get(goal).copied().flatten(),
                reached: row.is_some_and(|r| r.reached)
                    && true_mse
                        .get(goal)
                        .copied()
                        .flatten()
                        .is_some_and(|t| t <= eps),
                declared: row.is_some_and(|r| r.reached),
                samples: row.map_or(0, |r| r.samples),
                refits: row.map_or(0, |r| r.refit_mse.len()),
                decisions: decisions.len(),
                inaccurate_actions: inaccurate,
            });
        }
        out
    }

    /// `trace.csv`: one row per sample.
    pub fn trace_csv(&self) -> String {
        let mut t = CsvTable::new(self.trace_header());
        let Ok(()) = self.trace_rows(&mut t, |_| Ok::<(), std::convert::Infallible>(()));
        t.into_csv()
    }

    /// Writes `trace.csv` to `path`, streamed: at most [`TRACE_CHUNK`] bytes of its
    /// text are held at once.
    fn write_trace_csv(&self, path: &Path) -> Result<(), ScenarioError> {
        write_atomic_with(path, |f| {
            let mut t = CsvTable::new(self.trace_header());
            self.trace_rows(&mut t, |t| {
                if t.buffered() >= TRACE_CHUNK {
                    t.drain_to(f)?;
                }
                Ok::<(), std::io::Error>(())
            })?;
            t.drain_to(f)
        })
    }

    fn trace_header(&self) -> Vec<String> {
        let mut header: Vec<String> = [
            "sample",
            "stage",
            "path",
            "waypoint",
            "goal",
            "mse",
            "observed_mse",
            "true_mse",
            "hidden",
            "rejected",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        header.extend(self.dof_names.iter().map(|n| format!("dr.{n}")));
        header.extend(self.dof_names.iter().map(|n| format!("r.{n}")));
        header.extend(
            [
                "window_len",
                "evicted",
                "refit_after",
                "min_gap",
                "contacts",
            ]
            .iter()
            .map(|s| s.to_string()),
        );
        header
    }

    /// Pushes `trace.csv`'s rows into `t`, calling `after_row` after each.
    fn trace_rows<E>(
        &self,
        t: &mut CsvTable,
        mut after_row: impl FnMut(&mut CsvTable) -> Result<(), E>,
    ) -> Result<(), E> {
        let m = self.trace.m;
        let mut refit_at: Vec<usize> = self.trace.refits().map(|(s, _, _)| s).collect();
        refit_at.sort_unstable();
        for (k, s) in self.trace.samples.iter().enumerate() {
            let (stage, path, waypoint) = match s.stage {
                Stage::InitialMotion { path, waypoint } => {
                    ("initial", path.to_string(), waypoint.to_string())
                }
                Stage::Tracking { .. } => ("tracking", String::new(), String::new()),
            };
            let mut row = vec![
                s.index.to_string(),
                stage.to_string(),
                path,
                waypoint,
                (s.goal + 1).to_string(),
                num(s.mse),
                num(s.observed_mse),
                self.sim
                    .get(k)
                    .map_or_else(String::new, |x| num(x.true_mse)),
                s.hidden.to_string(),
                s.rejected.to_string(),
            ];
            row.extend((0..m).map(|i| num(s.dr.get(i).copied().unwrap_or(0.0))));
            row.extend((0..m).map(|i| num(s.r.get(i).copied().unwrap_or(0.0))));
            row.push(s.window_len.to_string());
            row.push(s.evicted.to_string());
            row.push(refit_at.binary_search(&(s.index + 1)).is_ok().to_string());
            let sim = self.sim.get(k);
            row.push(sim.map_or_else(String::new, |x| {
                if x.min_gap.is_finite() {
                    num(x.min_gap)
                } else {
                    String::new()
                }
            }));
            row.push(sim.map_or_else(String::new, |x| x.contacts.join(";")));
            t.push(row);
            after_row(t)?;
        }
        Ok(())
    }

    /// `cable.csv`: the tracking points of every snapshot in long form, one row per
    /// point (`sample,event,goal,point,x,y,z`; `goal` 1-based, empty during the
    /// initial motions).
    pub fn cable_csv(&self) -> String {
        snapshot::cable_csv(&self.snapshots)
    }

    /// `grippers.csv`: the grippers' poses of every snapshot in long form, one row
    /// per gripper (`sample,event,goal,gripper,x,y,z,roll,pitch,yaw`, degrees).
    pub fn grippers_csv(&self) -> String {
        snapshot::grippers_csv(&self.snapshots, &self.scene.grippers)
    }

    /// The per-goal table in the thesis's form (Tables 3.2, 3.4, 3.6), as Markdown.
    pub fn report(&self) -> String {
        let s = &self.summary;
        let fmt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.2}"));
        let mut out = format!(
            "{}: {} ({} estimator, n_max {}, t_max {})\n\n",
            s.scenario,
            if s.success { "success" } else { "FAILED" },
            s.estimator,
            s.n_max,
            s.t_max
        );
        out.push_str(
            "MSE is eq. 2.13 (mean over tracking points of the squared distance); the thesis's \
             tables use scikit-learn's mean over coordinates, a third of it (last column).\n\n",
        );
        out.push_str("| Configuration | Stage | MSE | MSE / 3 |\n|---|---|---|---|\n");
        for g in &s.goals {
            let name = if g.index == s.goals.len() {
                "Final Cfg".to_string()
            } else {
                format!("Intermediate Cfg {}", g.index)
            };
            let third = |v: Option<f64>| fmt(v.map(|v| v / 3.0));
            out.push_str(&format!(
                "| {name} | After initial path {} | {} | {} |\n",
                g.index,
                fmt(g.initial_mse),
                third(g.initial_mse)
            ));
            for (k, v) in g.intermediate_mse.iter().enumerate() {
                out.push_str(&format!(
                    "| | At intermediate stage {}.{} | {v:.2} | {:.2} |\n",
                    g.index,
                    k + 1,
                    v / 3.0
                ));
            }
            out.push_str(&format!(
                "| | {} (eps {}) | {} | {} |\n",
                if g.reached {
                    "Final"
                } else {
                    "Last (not reached)"
                },
                g.threshold,
                fmt(g.final_mse),
                third(g.final_mse)
            ));
        }
        out.push_str("\n| goal | eps | true final MSE | samples | decisions | refits | inaccurate actions | reached |\n|---|---|---|---|---|---|---|---|\n");
        for g in &s.goals {
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
                g.index,
                g.threshold,
                fmt(g.final_true_mse),
                g.samples,
                g.decisions,
                g.refits,
                g.inaccurate_actions,
                match (g.reached, g.declared) {
                    (true, _) => "yes",
                    (false, true) => "no (declared on the estimate)",
                    (false, false) => "no",
                }
            ));
        }
        if let Some(n) = &s.noise {
            out.push_str(&format!(
                "\ntracker noise: std {} , outliers {} of {}, hidden {}; observations {}, hidden points {}, rejected points {}\n",
                n.std_dev,
                n.outlier_fraction,
                n.outlier_magnitude,
                n.missing_fraction,
                s.observations,
                s.hidden_points,
                s.rejected_points
            ));
        }
        out.push_str(&format!(
            "\ntotal samples {} (initial motions {}), fits {}, {} decisions, gripper corrections {}, max penetration {:.2e}, min gap {}, wall {:.2} s (teaching {:.2} s)\n",
            s.total_samples,
            s.initial_samples,
            s.refits,
            s.decision,
            s.gripper_corrections,
            s.max_penetration,
            if s.min_gap.is_finite() {
                format!("{:.4}", s.min_gap)
            } else {
                "-".into()
            },
            s.wall_seconds,
            s.teach_seconds
        ));
        if let Some(f) = &s.failure {
            out.push_str(&format!("failure: {f}\n"));
        }
        out
    }

    /// The MSE trend, one series per goal, for plots.
    pub fn mse_series(&self) -> (Vec<MseSeries>, Vec<Marker>) {
        let mut series: Vec<MseSeries> = Vec::new();
        let mut markers = Vec::new();
        let initial: Vec<(f64, f64)> = self
            .trace
            .samples
            .iter()
            .filter(|s| matches!(s.stage, Stage::InitialMotion { .. }))
            .map(|s| (s.index as f64, s.mse))
            .collect();
        if !initial.is_empty() {
            series.push(MseSeries {
                label: "initial motions (to Cfg 1)".into(),
                points: initial,
            });
        }
        for g in 0..self.trace.eps.len() {
            let pts: Vec<(f64, f64)> = self
                .trace
                .goal_samples(g)
                .map(|s| (s.index as f64, s.mse))
                .collect();
            if let Some(&(x, _)) = pts.first() {
                markers.push(Marker {
                    at: x,
                    label: format!("Cfg {}", g + 1),
                });
                series.push(MseSeries {
                    label: format!("Cfg {}", g + 1),
                    points: pts,
                });
            }
        }
        (series, markers)
    }

    /// Writes every output into `dir`: `trace.csv`, `summary.json`, `cable.csv`,
    /// `grippers.csv`, the goals the run tracked as `goals/goal_K.csv` (the generated
    /// ones among them), `mse.svg`, `shapes.svg` and `animation.gif`.
    ///
    /// # Errors
    /// [`ScenarioError::Output`] naming the file.
    pub fn write(&self, dir: &Path) -> Result<(), ScenarioError> {
        self.write_with(dir, &WriteOptions::default())
    }

    /// Writes every goal the run tracked, in order, as `goal_K.csv` into `dir` (the
    /// format `goals: Csv(...)` reads; `summary.json`'s `planning` says which were
    /// generated).
    fn write_goals(&self, dir: &Path) -> Result<(), ScenarioError> {
        crate::output::prepare_dir(dir)?;
        // A longer earlier run into the same folder left goal files beyond this run's:
        // they would mix two runs.
        let stale = |name: &str| {
            name.strip_prefix("goal_")
                .and_then(|rest| rest.strip_suffix(".csv"))
                .and_then(|k| k.parse::<usize>().ok())
                .is_some_and(|k| k > self.goals.len())
        };
        if let Ok(entries) = std::fs::read_dir(dir) {
            for entry in entries.flatten() {
                if entry.file_name().to_str().is_some_and(stale) {
                    std::fs::remove_file(entry.path()).map_err(|e| ScenarioError::Output {
                        path: entry.path().display().to_string(),
                        detail: format!("a stale goal file of an earlier run: {e}"),
                    })?;
                }
            }
        }
        crate::taught::TaughtGoals {
            goals: self.goals.clone(),
            thresholds: self.thresholds(),
        }
        .write(dir)
        .map(drop)
    }

    /// As [`RunRecord::write`], the optional outputs as `opts` says.
    ///
    /// # Errors
    /// [`ScenarioError::Output`] naming the file.
    pub fn write_with(&self, dir: &Path, opts: &WriteOptions) -> Result<(), ScenarioError> {
        self.write_trace_csv(&dir.join("trace.csv"))?;
        let json =
            serde_json::to_string_pretty(&self.summary).map_err(|e| ScenarioError::Output {
                path: dir.join("summary.json").display().to_string(),
                detail: e.to_string(),
            })?;
        write_atomic(&dir.join("summary.json"), json.as_bytes())?;
        write_atomic(&dir.join("cable.csv"), self.cable_csv().as_bytes())?;
        write_atomic(&dir.join("grippers.csv"), self.grippers_csv().as_bytes())?;
        self.write_camera_csvs(dir)?;
        self.write_goals(&dir.join("goals"))?;
        let (series, markers) = self.mse_series();
        plot::run_mse_plot(
            &dir.join("mse.svg"),
            &format!("{}: MSE trend", self.summary.scenario),
            &series,
            &markers,
            &self.thresholds(),
        )?;
        let outlines: Vec<Vec<(f64, f64)>> =
            self.scene.obstacles.iter().map(|o| o.outline()).collect();
        plot::shapes_plot(
            &dir.join("shapes.svg"),
            &format!(
                "{}: start green, goal c_D blue, achieved c_A red",
                self.summary.scenario
            ),
            &self.shape_panels(),
            &outlines,
        )?;
        let animation = dir.join("animation.gif");
        if opts.animation {
            self.write_animation(&animation)?;
        } else if animation.is_file() {
            // An earlier run's: it would show another run than the folder's.
            std::fs::remove_file(&animation).map_err(|e| ScenarioError::Output {
                path: animation.display().to_string(),
                detail: format!("the animation of an earlier run: {e}"),
            })?;
        }
        Ok(())
    }

    /// Each goal's MSE threshold as the scenario gives it (with a camera the planner
    /// tests a tighter one on the tracked shape, `tracked_threshold`; the outputs
    /// show the user's).
    pub fn thresholds(&self) -> Vec<f64> {
        self.summary.goals.iter().map(|g| g.threshold).collect()
    }

    /// With a camera, `tracked.csv` and `cloud.csv`; without, an earlier run's are
    /// removed (they would show another run than the folder's).
    fn write_camera_csvs(&self, dir: &Path) -> Result<(), ScenarioError> {
        for (name, cloud) in [("tracked.csv", false), ("cloud.csv", true)] {
            let path = dir.join(name);
            match snapshot::camera_csv(&self.snapshots, cloud) {
                Some(csv) => write_atomic(&path, csv.as_bytes())?,
                None if path.is_file() => {
                    std::fs::remove_file(&path).map_err(|e| ScenarioError::Output {
                        path: path.display().to_string(),
                        detail: format!("a camera file of an earlier run: {e}"),
                    })?;
                }
                None => {}
            }
        }
        Ok(())
    }

    /// Writes the animated top view to `path` (see [`plot::animation`]); returns the
    /// number of frames.
    ///
    /// # Errors
    /// [`ScenarioError::Output`] naming the file.
    pub fn write_animation(&self, path: &Path) -> Result<usize, ScenarioError> {
        plot::animation(
            path,
            &AnimationInput {
                title: &self.summary.scenario,
                scene: &self.scene,
                goals: &self.goals,
                thresholds: &self.thresholds(),
                snapshots: &self.snapshots,
            },
        )
        .map_err(|e| match e {
            ScenarioError::Output { detail, .. } => ScenarioError::Output {
                path: path.display().to_string(),
                detail,
            },
            other => other,
        })
    }

    /// One top-view panel per goal: it starts from the previous achieved shape.
    pub fn shape_panels(&self) -> Vec<ShapePanel> {
        let xy = |c: &[[f64; 3]]| c.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
        let mut start = xy(&self.initial);
        let mut panels = Vec::new();
        for (i, goal) in self.goals.iter().enumerate() {
            let achieved = self
                .achieved
                .get(i)
                .and_then(|a| a.as_deref())
                .map(xy)
                .unwrap_or_default();
            let reached = self.summary.goals.get(i).is_some_and(|g| g.reached);
            panels.push(ShapePanel {
                title: if reached || achieved.is_empty() {
                    format!("Cfg {}", i + 1)
                } else {
                    format!("Cfg {} (not reached)", i + 1)
                },
                start: start.clone(),
                goal: xy(goal),
                achieved: achieved.clone(),
            });
            if !reached {
                break;
            }
            start = achieved;
        }
        panels
    }
}
