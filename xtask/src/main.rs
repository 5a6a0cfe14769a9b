//! Project automation for the dlo workspace, run as `cargo xtask <command>`.
//!
//! Commands:
//! - `check-deps`: checks the layering invariants of ARCHITECTURE.md against the
//!   resolved dependency graph from `cargo metadata` (`check_deps.rs`; its tests run
//!   it under `cargo test`).
//! - `ablation`: the n_max x t_max grid (see `docs/ablation.md`), and
//!   `ablation merge DIR...` to combine shards.

mod ablation;
mod check_deps;

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "Project automation for dlo")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Check the crate layering invariants (ARCHITECTURE.md) on `cargo metadata`.
    CheckDeps,
    /// Run the n_max x t_max grid over tasks and estimators (Table 3.7, Figure 3.19).
    Ablation(Box<AblationArgs>),
}

#[derive(clap::Args)]
struct AblationArgs {
    #[command(subcommand)]
    merge: Option<AblationCmd>,
    /// Tasks, comma-separated [default: task-a,task-b,task-c,task-d].
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    /// n_max values [default: 1000,2000,3000,4000,5000,6000].
    #[arg(long = "n-max", value_delimiter = ',')]
    n_max: Vec<usize>,
    /// t_max values [default: 800,1000,2000].
    #[arg(long = "t-max", value_delimiter = ',')]
    t_max: Vec<usize>,
    /// Estimators [default: inverse-ls,forward-ls].
    #[arg(long, value_delimiter = ',')]
    estimators: Vec<String>,
    /// Decision rules: `constrained` (obstacle-aware), `unconstrained` (the thesis's
    /// law) or both, comma-separated [default: constrained].
    #[arg(long, value_delimiter = ',')]
    decision: Vec<String>,
    /// Window rules: `adaptive` (cut when the model stops predicting, at most n_max
    /// samples), `fixed` (the newest n_max samples, the thesis's) or both,
    /// comma-separated [default: adaptive].
    #[arg(long, value_delimiter = ',')]
    window: Vec<String>,
    /// Priors: `none` (the scenario's initial motions, then the estimator) or
    /// `diminishing-rigidity` (no initial motion: the prior is the model until the
    /// first fit), comma-separated [default: none]. The prior alone is the estimator
    /// `diminishing-rigidity`.
    #[arg(long, value_delimiter = ',')]
    prior: Vec<String>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "results/ablation")]
    out: PathBuf,
    /// Skip cells already finished in the output folder.
    #[arg(long)]
    resume: bool,
    /// Run only shard K of N (1-based), e.g. `--shard 3/8` for a job array.
    #[arg(long)]
    shard: Option<String>,
    /// Cap every cell at this many samples (for quick looks).
    #[arg(long = "max-samples")]
    max_samples: Option<usize>,
    /// Fail at the first zero step instead of fitting the model again there
    /// (`PlannerConfig::refit_on_zero_step = false`).
    #[arg(long = "no-zero-step-refit")]
    no_zero_step_refit: bool,
    /// Tracker noise levels (standard deviation per coordinate) as a grid axis
    /// [default: 0, the noise-free grid].
    #[arg(long, value_delimiter = ',')]
    noise: Vec<f64>,
    /// The table's Coulomb friction coefficients as a grid axis (`dlo run
    /// --friction`), e.g. `0,0.3,0.6` [default: 0, the frictionless board].
    #[arg(long, value_delimiter = ',')]
    friction: Vec<f64>,
    /// Seeds per cell (a grid axis) [default: 1].
    #[arg(long, default_value_t = 1)]
    seeds: usize,
    /// Outliers of the noisy cells: `FRACTION,MAGNITUDE`, e.g. `0.02,10`.
    #[arg(long, value_delimiter = ',', num_args = 2)]
    outliers: Vec<f64>,
    /// When the goal is tested: `decisions` (before each control decision, the
    /// thesis's) or `every-sample` [default: each scenario's].
    #[arg(long)]
    goal_test: Option<String>,
    /// Fraction of the points hidden in each observation of the noisy cells.
    #[arg(long, default_value_t = 0.0)]
    missing: f64,
    /// The recovery from false fixed points: `on` (the default) or `off` (the
    /// thesis's algorithm: a zero step ends the run, a plateau the stall test).
    #[arg(long, default_value = "on")]
    recovery: String,
}

#[derive(Subcommand)]
enum AblationCmd {
    /// Combine the `cells/` of shard output folders into one set of outputs.
    Merge {
        /// Shard output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where to write the merged outputs.
        #[arg(long, default_value = "results/ablation")]
        out: PathBuf,
    },
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Cmd::CheckDeps => check_deps::run(),
        Cmd::Ablation(args) => run_ablation(*args),
    }
}

fn or_default<T: Clone>(given: Vec<T>, default: impl IntoIterator<Item = T>) -> Vec<T> {
    if given.is_empty() {
        default.into_iter().collect()
    } else {
        given
    }
}

fn run_ablation(args: AblationArgs) -> Result<()> {
    if let Some(AblationCmd::Merge { dirs, out }) = args.merge {
        let results = ablation::read_results(&dirs)?;
        if results.is_empty() {
            bail!("no cell results found under {dirs:?} (expected <dir>/cells/*.json)");
        }
        ablation::write_outputs(&out, &results)?;
        println!(
            "merged {} cells from {} folders into {}",
            results.len(),
            dirs.len(),
            out.display()
        );
        return Ok(());
    }
    let tasks = or_default(
        args.tasks,
        ablation::DEFAULT_TASKS.iter().map(|s| s.to_string()),
    );
    let estimators = or_default(
        args.estimators,
        ablation::DEFAULT_ESTIMATORS.iter().map(|s| s.to_string()),
    );
    let n_max = or_default(args.n_max, ablation::DEFAULT_N_MAX.iter().copied());
    let t_max = or_default(args.t_max, ablation::DEFAULT_T_MAX.iter().copied());
    let noise = or_default(args.noise, [0.0]);
    if let Some(bad) = noise.iter().find(|s| !(s.is_finite() && **s >= 0.0)) {
        bail!("--noise {bad}: every level must be finite and >= 0");
    }
    let friction = or_default(args.friction, [0.0]);
    // (The run checks the upper bound and names the field.)
    if let Some(bad) = friction.iter().find(|m| !(m.is_finite() && **m >= 0.0)) {
        bail!("--friction {bad}: every coefficient must be finite and >= 0");
    }
    if args.seeds == 0 || args.seeds > 1000 {
        bail!("--seeds {}: must be in 1..=1000", args.seeds);
    }
    let extras = ablation::SharedSettings {
        outliers: match args.outliers[..] {
            [] => (0.0, 0.0),
            [f, a] => (f, a),
            _ => bail!("--outliers: expected FRACTION,MAGNITUDE"),
        },
        missing: args.missing,
        goal_test: match args.goal_test.as_deref() {
            None => None,
            Some("decisions") => Some(dlo_planner::GoalTest::Decisions),
            Some("every-sample") => Some(dlo_planner::GoalTest::EverySample),
            Some(other) => bail!("--goal-test `{other}`: expected decisions or every-sample"),
        },
        recovery: match args.recovery.as_str() {
            "on" => true,
            "off" => false,
            other => bail!("--recovery `{other}`: expected on or off"),
        },
    };

    let decisions = or_default(
        args.decision,
        ablation::DEFAULT_DECISIONS.iter().map(|s| s.to_string()),
    );
    let windows = or_default(args.window, [ablation::ADAPTIVE.to_string()]);
    let priors = or_default(args.prior, [ablation::NO_PRIOR.to_string()]);
    let cells = ablation::Axes {
        tasks,
        estimators,
        n_max,
        t_max,
        decisions,
        windows,
        priors,
        noise,
        friction,
        repeats: args.seeds,
    }
    .cells();
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let opts = ablation::GridOptions {
        out: args.out.clone(),
        threads,
        resume: args.resume,
        shard: args
            .shard
            .as_deref()
            .map(ablation::parse_shard)
            .transpose()?,
        progress: true,
    };
    let start = std::time::Instant::now();
    let budget = args.max_samples;
    let refit = args.no_zero_step_refit.then_some(false);
    let results = ablation::run_grid(&cells, &opts, &|c: &ablation::Cell| {
        ablation::run_cell(c, budget, refit, extras)
    })?;
    let ok = results.iter().filter(|r| r.success).count();
    println!(
        "{} cells ({} succeeded) in {:.1} s on {threads} threads; outputs in {}",
        results.len(),
        ok,
        start.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}
