//! Scenarios for dlo: the RON scenario format, goals taught in the simulator, runs
//! of the planner over the simulated cable, and the records they leave.
//!
//! This crate does one job: turn a scenario description into a run and its
//! results. It joins the three library crates (the simulator `dlo-rod`, the
//! estimators `dlo-jacobian` and the planner `dlo-planner`) and adds nothing to
//! their algorithms.
//!
//! - [`spec`]: the file format (`docs/scenario-format.md` documents it for users);
//!   [`load`] and [`parse`] read and validate a file; [`BUILTIN`] holds the thesis's
//!   three tasks and our two-gripper Task D, embedded.
//! - [`Simulation`]: the simulated plant, implementing [`dlo_planner::Plant`].
//! - [`teach`]: goals taught as in the thesis (drive the gripper along waypoints,
//!   record the cable, reset).
//! - [`run`]: a whole run; [`RunRecord`] writes `trace.csv`, `summary.json`,
//!   `cable.csv` and `grippers.csv` (the [`Snapshot`]s of the scene at the run's
//!   moments), `mse.svg`, `shapes.svg` and `animation.gif` ([`plot`]), and prints the
//!   thesis-style table. [`view`] is the scene as figures see it (every obstacle's
//!   real shape and pose). With the `rerun` feature, `RunRecord::write_rerun` writes
//!   the run as a recording for the rerun viewer.
//!
//! ```no_run
//! let loaded = dlo_scenario::load("task-a")?;
//! let record = dlo_scenario::run(&loaded, &Default::default(), &mut |_| {})?;
//! println!("{}", record.report());
//! record.write(std::path::Path::new("results/task-a"))?;
//! # Ok::<(), dlo_scenario::ScenarioError>(())
//! ```

mod error;
pub mod limits;
mod load;
pub mod noise;
pub mod output;
pub mod plot;
mod record;
mod route;
mod run;
mod sim;
pub mod spec;
mod taught;
pub mod view;

pub use error::ScenarioError;
pub use load::{BUILTIN, LoadedScenario, load, load_file, parse, validate};
pub use record::{
    GoalSummary, INACCURATE_ACTION_RISE, INITIAL_SNAPSHOT_EVERY, MAX_PERIODIC_SNAPSHOTS, Moment,
    RunRecord, SimSample, Snapshot, Summary, WriteOptions,
};
#[cfg(feature = "rerun")]
pub use record::{RERUN_APPLICATION_ID, RERUN_TIMELINE};
pub use route::{GeneratedGoal, PlannedWay, Planning};
pub use run::{
    CAMERA_MARGIN_RADII, CameraChoice, EVERY_SAMPLE_GOAL_CONFIDENCE, Equilibrium, OUTPUT_FILES,
    Progress, RunOptions, check, equilibrium, prepare_out_dir, run, teach, tracked_threshold,
};
pub use sim::{
    CLOUD_KEPT, CameraFrame, DEFAULT_CLEARANCE_FRACTION, DEFAULT_CONSTRAINT_RADII,
    DEFAULT_SEPARATION_RADII, MAX_BISECTIONS, SimError, Simulation, TrackingSummary, isometry,
    rod_params,
};
pub use taught::{TaughtGoals, teach_goals};
