//! `dlo`: run, check and inspect cable-shaping scenarios.
//!
//! Exit codes: 0 on success, 1 when the task failed (a goal was not reached), 2 on
//! bad input (unreadable or invalid scenario, a goal that cannot be taught, an
//! output folder that cannot be written).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use dlo_scenario::spec::{EstimatorSpec, NoiseSpec, RecoverySpec, TravelSpec};
use dlo_scenario::{LoadedScenario, Progress, RunOptions, ScenarioError, WriteOptions};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

#[derive(Parser)]
#[command(
    name = "dlo",
    version,
    about = "Shape cables with a model-free local linear controller, in the dlo simulator",
    long_about = "Shape cables with a model-free local linear controller (the thesis's \
                  Algorithms 1 and 2) in the dlo cable simulator.\n\n\
                  Built-in tasks: task-a, task-b, task-c (the thesis's Tasks A, B, C) and task-d (two grippers). \
                  Any other argument is a path to a scenario file (RON; see \
                  docs/scenario-format.md).\n\n\
                  Exit codes: 0 success, 1 the task failed, 2 bad input."
)]
struct Cli {
    /// Log filter, e.g. `info` or `dlo_planner=debug` (also read from RUST_LOG).
    #[arg(long, global = true, default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a task end to end: teach the goals, run the planner, write results.
    Run(Box<RunArgs>),
    /// Validate a scenario without running it.
    Check {
        /// A built-in task or a scenario file.
        scenario: String,
    },
    /// Solve only the static equilibrium of the scenario's initial grippers and write
    /// the node positions (`nodes.csv`) and tracking points (`tracking.csv`).
    Equilibrium {
        /// A built-in task or a scenario file.
        scenario: String,
        /// Output folder [default: results/NAME/, NAME the scenario's name].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Teach the scenario's goals in the simulator and write each as `goal_K.csv` (K
    /// from 1), the files a scenario's `goals: Csv(...)` reads; prints that entry.
    Teach {
        /// A built-in task or a scenario file.
        scenario: String,
        /// Output folder [default: results/NAME/goals/, NAME the scenario's name].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// List the built-in tasks.
    List,
}

/// `dlo run`'s arguments.
#[derive(clap::Args)]
struct RunArgs {
    /// A built-in task (task-a to task-d) or a scenario file.
    scenario: String,
    /// Output folder [default: results/NAME/, NAME the scenario's name].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Do not show the progress bar.
    #[arg(long)]
    quiet: bool,
    /// The estimator by name (inverse-ls, forward-ls, rls, broyden, robust-ls), with
    /// its default settings, in place of the scenario's.
    #[arg(long, value_name = "NAME")]
    estimator: Option<String>,
    /// Seed of the run's random sources, in place of the scenario's.
    #[arg(long)]
    seed: Option<u64>,
    /// Tracker noise: standard deviation per coordinate (scene units), in place
    /// of the scenario's `noise` (with the flags below).
    #[arg(long, value_name = "STD")]
    noise: Option<f64>,
    /// Outliers: `FRACTION,MAGNITUDE` (e.g. `0.02,10`), with --noise.
    #[arg(long, value_name = "FRACTION,MAGNITUDE", requires = "noise")]
    outliers: Option<String>,
    /// Hidden points: the fraction of the cable occluded in each observation, with
    /// --noise.
    #[arg(long, value_name = "FRACTION", requires = "noise")]
    missing: Option<f64>,
    /// Override the scenario's decision rule: `constrained` (obstacle-aware) or
    /// `unconstrained` (the thesis's law).
    #[arg(long)]
    decision: Option<DecisionArg>,
    /// Override the scenario's window rule: `fixed` (the newest n_max samples) or
    /// `adaptive` (cut when the model stops predicting, at most n_max samples).
    #[arg(long)]
    window: Option<WindowArg>,
    /// Give the planner the diminishing-rigidity prior, with its default constants:
    /// `start` (the model until the first fit), `regularised` (every fit pulled
    /// towards it) or `alone` (never fitted), in place of the scenario's.
    #[arg(long)]
    prior: Option<PriorArg>,
    /// Skip the scenario's initial motions (needs a prior: the scenario's or --prior).
    #[arg(long)]
    no_initial_motions: bool,
    /// When the goal is tested, in place of the scenario's: `decisions` (before each
    /// control decision, the thesis's Algorithm 2) or `every-sample` (also after
    /// every sample, stopping a decision where the goal is reached).
    #[arg(long)]
    goal_test: Option<GoalTestArg>,
    /// The window and refit period in gripper travel, in place of the scenario's:
    /// `on` (50 and 10 step bounds, n_max and t_max only caps) or `off` (the
    /// thesis's windows in samples alone).
    #[arg(long)]
    travel: Option<Switch>,
    /// The recovery from false fixed points, in place of the scenario's: `on` (a
    /// probe and a local fit when the steps collapse or the MSE stops falling) or
    /// `off` (a zero step ends the run, a plateau the stall test).
    #[arg(long)]
    recovery: Option<Switch>,
    /// Observe the cable through a simulated depth camera and the point-cloud
    /// tracker, in place of the scenario's `camera`: `top` (straight down onto the
    /// working area) or `off` (no camera).
    #[arg(long)]
    camera: Option<CameraArg>,
    /// The Coulomb friction coefficient between the cable and the table, in place
    /// of the scenario's `table.friction` (0 to 10; 0 is frictionless).
    #[arg(long, value_name = "MU")]
    friction: Option<f64>,
    /// Let the simulated gripper slide along an obstacle it is driven into,
    /// instead of refusing the move (`simulator.slide_along_obstacles`).
    #[arg(long)]
    slide: bool,
    /// Do not write `animation.gif`.
    #[arg(long)]
    no_animation: bool,
    /// Also write the run as a recording for the rerun viewer (`rerun FILE`).
    #[cfg(feature = "rerun")]
    #[arg(long, value_name = "FILE")]
    rerun: Option<PathBuf>,
}

/// Writes a line to stdout: a closed pipe (`dlo list | head -c 1`) or a full device
/// (`> /dev/full`) is an error of the command's, not a panic.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*).map_err(CliError::Stdout)?;
    }};
}

/// What a command can fail with: bad input (the scenario layer's errors) or stdout.
#[derive(Debug)]
enum CliError {
    Scenario(ScenarioError),
    Stdout(std::io::Error),
}

impl From<ScenarioError> for CliError {
    fn from(e: ScenarioError) -> Self {
        Self::Scenario(e)
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Scenario(e) => e.fmt(f),
            Self::Stdout(e) => write!(f, "cannot write to stdout: {e}"),
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing(&cli.log);
    match dispatch(cli.command) {
        Ok(code) => code,
        // The reader went away: nothing is left to tell anyone.
        Err(CliError::Stdout(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn init_tracing(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
}

/// Errors here are bad input (exit code 2); a failed task is `Ok(ExitCode(1))`.
fn dispatch(command: Command) -> Result<ExitCode, CliError> {
    match command {
        Command::List => {
            for (name, file, text) in dlo_scenario::BUILTIN {
                let s = dlo_scenario::parse(text, name)?;
                say!("{name:8} (scenarios/{file}): {}", s.description);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Check { scenario } => {
            let loaded = dlo_scenario::load(&scenario)?;
            let summary = dlo_scenario::check(&loaded)?;
            say!("{}: ok", loaded.origin);
            say!("{summary}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Equilibrium { scenario, out } => {
            let loaded = dlo_scenario::load(&scenario)?;
            let dir = out_dir(&loaded, out);
            dlo_scenario::output::prepare_dir(&dir)?;
            let eq = dlo_scenario::equilibrium(&loaded)?;
            eq.write(&dir)?;
            say!(
                "equilibrium of {}: {} nodes, {} tracking points, {} Newton iterations, \
                 min gap {:.4}; wrote {}/nodes.csv and tracking.csv",
                loaded.origin,
                eq.nodes.len(),
                eq.tracking.len(),
                eq.iterations,
                eq.min_gap,
                dir.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Teach { scenario, out } => {
            let loaded = dlo_scenario::load(&scenario)?;
            let dir = out.unwrap_or_else(|| out_dir(&loaded, None).join("goals"));
            dlo_scenario::output::prepare_dir(&dir)?;
            let taught = dlo_scenario::teach_goals(&loaded)?;
            let files = taught.write(&dir)?;
            say!(
                "taught the {} goals of {}: wrote {} in {}; a scenario reads them with\n{}",
                files.len(),
                loaded.origin,
                files.join(", "),
                dir.display(),
                taught.csv_spec(&dir)
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Run(args) => run(*args),
    }
}

/// `dlo run`: the scenario run end to end, its outputs written; exit code 1 if a
/// goal was not reached.
fn run(args: RunArgs) -> Result<ExitCode, CliError> {
    let RunArgs {
        scenario,
        out,
        quiet,
        estimator,
        seed,
        noise,
        outliers,
        missing,
        decision,
        window,
        prior,
        no_initial_motions,
        goal_test,
        travel,
        recovery,
        camera,
        friction,
        slide,
        no_animation,
        #[cfg(feature = "rerun")]
        rerun,
    } = args;
    let estimator = estimator
        .map(|name| {
            EstimatorSpec::from_name(&name).ok_or_else(|| ScenarioError::Invalid {
                field: "--estimator".into(),
                value: name,
                rule: "must be inverse-ls, forward-ls, rls, broyden or robust-ls".into(),
            })
        })
        .transpose()?;
    let opts = RunOptions {
        estimator,
        seed,
        noise: noise
            .map(|std_dev| noise_spec(std_dev, outliers.as_deref(), missing))
            .transpose()?,
        decision: decision.map(DecisionArg::rule),
        window: window.map(WindowArg::rule),
        prior: prior.map(PriorArg::spec),
        skip_initial_motions: no_initial_motions,
        goal_test: goal_test.map(GoalTestArg::rule),
        travel: travel.map(|on| match on {
            Switch::On => TravelSpec::On(dlo_planner::TravelWindow::default()),
            Switch::Off => TravelSpec::Off,
        }),
        recovery: recovery.map(|on| match on {
            Switch::On => RecoverySpec::On(dlo_planner::Recovery::default()),
            Switch::Off => RecoverySpec::Off,
        }),
        camera: camera.map(|c| match c {
            CameraArg::Top => dlo_scenario::CameraChoice::Top,
            CameraArg::Off => dlo_scenario::CameraChoice::Off,
        }),
        friction,
        ..RunOptions::default()
    };
    let mut loaded = dlo_scenario::load(&scenario)?;
    loaded.scenario.simulator.slide_along_obstacles |= slide;
    let dir = out_dir(&loaded, out);
    // Before the run, not after it: the folder must be writable, and so must the
    // recording's, and neither may write over a file the scenario reads.
    #[cfg(feature = "rerun")]
    let also: Vec<&std::path::Path> = rerun.iter().map(|f| f.as_path()).collect();
    #[cfg(not(feature = "rerun"))]
    let also: Vec<&std::path::Path> = Vec::new();
    dlo_scenario::prepare_out_dir(&loaded, &dir, &also)?;
    #[cfg(feature = "rerun")]
    if let Some(file) = &rerun {
        dlo_scenario::output::check_file_writable(file)?;
    }
    let show = !quiet && std::io::stderr().is_terminal();
    let bar = progress_bar(show);
    let mut on_progress = |p: Progress| {
        bar.set_length(p.budget as u64);
        bar.set_position(p.samples as u64);
        // While planning, `samples` counts the search's simulated segments.
        bar.set_prefix(if p.phase == "planning" {
            "segments"
        } else {
            "samples"
        });
        bar.set_message(format!(
            "{} | goal {}/{} | mse {:.3}",
            p.phase, p.goal, p.goals, p.mse
        ));
    };
    let record = dlo_scenario::run(&loaded, &opts, &mut on_progress)?;
    bar.finish_and_clear();
    record.write_with(
        &dir,
        &WriteOptions {
            animation: !no_animation,
        },
    )?;
    #[cfg(feature = "rerun")]
    if let Some(file) = &rerun {
        record.write_rerun(file)?;
        say!(
            "recording written to {0} (open it with `rerun {0}`)",
            file.display()
        );
    }
    say!("{}", record.report());
    say!("results of {} written to {}", loaded.origin, dir.display());
    Ok(if record.summary.success {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The tracker noise of `dlo run --noise STD [--outliers F,A] [--missing Q]`.
fn noise_spec(
    std_dev: f64,
    outliers: Option<&str>,
    missing: Option<f64>,
) -> Result<NoiseSpec, ScenarioError> {
    let (outlier_fraction, outlier_magnitude) = match outliers {
        None => (0.0, 0.0),
        Some(text) => {
            let parsed: Option<(f64, f64)> = text
                .split_once(',')
                .and_then(|(f, a)| Some((f.trim().parse().ok()?, a.trim().parse().ok()?)));
            parsed.ok_or_else(|| ScenarioError::Invalid {
                field: "--outliers".into(),
                value: text.into(),
                rule: "must be FRACTION,MAGNITUDE, e.g. 0.02,10".into(),
            })?
        }
    };
    Ok(NoiseSpec {
        std_dev,
        outlier_fraction,
        outlier_magnitude,
        missing_fraction: missing.unwrap_or(0.0),
        gripper_std_dev: 0.0,
    })
}

/// `--decision`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum DecisionArg {
    Constrained,
    Unconstrained,
}

impl DecisionArg {
    fn rule(self) -> dlo_planner::DecisionRule {
        match self {
            Self::Constrained => {
                dlo_planner::DecisionRule::Constrained(dlo_planner::ConstrainedDecision::default())
            }
            Self::Unconstrained => dlo_planner::DecisionRule::Unconstrained,
        }
    }
}

/// `--window`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum WindowArg {
    Fixed,
    Adaptive,
}

impl WindowArg {
    fn rule(self) -> dlo_planner::WindowRule {
        match self {
            Self::Fixed => dlo_planner::WindowRule::Fixed,
            Self::Adaptive => {
                dlo_planner::WindowRule::Adaptive(dlo_planner::AdaptiveWindow::default())
            }
        }
    }
}

/// `--travel`, `--recovery`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Switch {
    On,
    Off,
}

/// `--camera`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum CameraArg {
    Top,
    Off,
}

/// `--goal-test`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum GoalTestArg {
    Decisions,
    EverySample,
}

impl GoalTestArg {
    fn rule(self) -> dlo_planner::GoalTest {
        match self {
            Self::Decisions => dlo_planner::GoalTest::Decisions,
            Self::EverySample => dlo_planner::GoalTest::EverySample,
        }
    }
}

/// `--prior`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum PriorArg {
    Start,
    Regularised,
    Alone,
}

impl PriorArg {
    fn spec(self) -> dlo_scenario::spec::PriorSpec {
        let usage = match self {
            Self::Start => dlo_planner::PriorUse::Start,
            Self::Regularised => {
                dlo_planner::PriorUse::Regularised(dlo_planner::Regularisation::default())
            }
            Self::Alone => dlo_planner::PriorUse::Alone,
        };
        dlo_scenario::spec::PriorSpec::DiminishingRigidity(dlo_scenario::spec::RigiditySpec {
            usage,
            ..Default::default()
        })
    }
}

fn out_dir(loaded: &LoadedScenario, out: Option<PathBuf>) -> PathBuf {
    out.unwrap_or_else(|| PathBuf::from("results").join(&loaded.scenario.name))
}

fn progress_bar(show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
    }
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_msg} {pos}/{len} {prefix}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.enable_steady_tick(Duration::from_millis(120));
    bar
}
