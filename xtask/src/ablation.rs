//! `cargo xtask ablation`: the n_max x t_max grid of the thesis (Table 3.7, Figure
//! 3.19) and its extension over all tasks and two estimators, run in parallel.
//!
//! Every cell is one full run of a built-in task with its n_max, t_max and estimator
//! overridden. A cell's seed is derived from the scenario's seed and the cell's id,
//! and every run is single-threaded inside, so the results do not depend on the
//! number of threads or on the order cells finish in. Each finished cell is written
//! at once (atomically) to `cells/<id>.json`; the tables and figures are rebuilt from
//! those files, which is what makes `--resume` and `merge` work.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use dlo_planner::{AdaptiveWindow, ConstrainedDecision, DecisionRule, PriorUse, WindowRule};
use dlo_scenario::output::write_atomic;
use dlo_scenario::spec::{
    EstimatorSpec, NoiseSpec, PriorSpec, RecoverySpec, RigiditySpec, TravelSpec,
};
use dlo_scenario::{RunOptions, Summary};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The thesis's n_max values (Table 3.7).
pub(crate) const DEFAULT_N_MAX: &[usize] = &[1000, 2000, 3000, 4000, 5000, 6000];
/// The thesis's t_max values (Figure 3.19).
pub(crate) const DEFAULT_T_MAX: &[usize] = &[800, 1000, 2000];
/// The built-in tasks.
pub(crate) const DEFAULT_TASKS: &[&str] = &["task-a", "task-b", "task-c", "task-d"];
/// The thesis's inverse formulation and the forward one.
pub(crate) const DEFAULT_ESTIMATORS: &[&str] = &["inverse-ls", "forward-ls"];
/// The obstacle-aware decision (the default of the shipped tasks).
pub(crate) const DEFAULT_DECISIONS: &[&str] = &[CONSTRAINED];
/// `PlannerSpec::decision`'s names in the grid.
pub(crate) const CONSTRAINED: &str = "constrained";
/// The thesis's law.
pub(crate) const UNCONSTRAINED: &str = "unconstrained";
/// `PlannerSpec::window`'s names in the grid: the thesis's fixed n_max (the default).
pub(crate) const FIXED: &str = "fixed";
/// The adaptive window, at most n_max samples.
pub(crate) const ADAPTIVE: &str = "adaptive";
/// `PlannerSpec::prior`'s names in the grid: no prior, the scenario's initial
/// motions (the default).
pub(crate) const NO_PRIOR: &str = "none";
/// The diminishing-rigidity prior with its default use (the model before the first
/// fit and the target of every fit), and no initial motion.
pub(crate) const RIGIDITY: &str = "diminishing-rigidity";
/// Most points of a cell's stored MSE trend.
const TREND_POINTS: usize = 400;

/// One cell of the grid.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub(crate) struct Cell {
    /// Built-in task name.
    pub(crate) task: String,
    /// Estimator short name.
    pub(crate) estimator: String,
    /// Window capacity.
    pub(crate) n_max: usize,
    /// Re-fit interval.
    pub(crate) t_max: usize,
    /// The tracker's noise, standard deviation per coordinate (0: none).
    #[serde(default)]
    pub(crate) noise: Noise,
    /// Which of the repeated runs (seeds) of this cell this is, from 0.
    #[serde(default)]
    pub(crate) repeat: usize,
    /// The decision rule: `constrained` or `unconstrained`.
    #[serde(default = "constrained")]
    pub(crate) decision: String,
    /// The window rule: `fixed` or `adaptive`.
    #[serde(default = "fixed")]
    pub(crate) window: String,
    /// The prior: `none` or `diminishing-rigidity` (then without initial motions).
    #[serde(default = "no_prior")]
    pub(crate) prior: String,
    /// The table's Coulomb friction coefficient (`dlo run --friction`; 0: the
    /// scenario's frictionless board).
    #[serde(default)]
    pub(crate) friction: Level,
}

fn no_prior() -> String {
    NO_PRIOR.into()
}

fn constrained() -> String {
    CONSTRAINED.into()
}

fn fixed() -> String {
    FIXED.into()
}

/// A real grid coordinate (a noise level, a friction coefficient), ordered by value.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub(crate) struct Level(pub(crate) f64);

/// A noise level (a grid axis).
pub(crate) type Noise = Level;

impl Eq for Level {}

impl PartialOrd for Level {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Level {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// What every cell of a grid shares besides its axes: the tracker's errors of the
/// noisy cells besides their level (`--outliers`, `--missing`), the goal test
/// (`--goal-test`) and the recovery (`--recovery`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SharedSettings {
    /// Outlier fraction and magnitude.
    pub(crate) outliers: (f64, f64),
    /// Fraction of hidden points.
    pub(crate) missing: f64,
    /// When the goal is tested (`None`: the scenario's).
    pub(crate) goal_test: Option<dlo_planner::GoalTest>,
    /// Whether the planner recovers from false fixed points (`--recovery`; the
    /// default, as in the scenarios).
    pub(crate) recovery: bool,
}

impl Default for SharedSettings {
    /// No outliers, nothing hidden, each scenario's goal test, the recovery on.
    fn default() -> Self {
        Self {
            outliers: (0.0, 0.0),
            missing: 0.0,
            goal_test: None,
            recovery: true,
        }
    }
}

impl Cell {
    /// A stable id, used for file names: the decision is named when it is not the
    /// default (constrained) one.
    pub(crate) fn id(&self) -> String {
        let mut id = self.base_id();
        if self.decision != CONSTRAINED {
            id = format!("{id}__{}", self.decision);
        }
        if self.window != FIXED {
            id = format!("{id}__{}", self.window);
        }
        if self.prior != NO_PRIOR {
            id = format!("{id}__prior-{}", self.prior);
        }
        if self.friction.0 != 0.0 {
            id = format!("{id}__mu{}", self.friction.0);
        }
        id
    }

    /// The id without the decision (both rules see the same noise): noise-free cells
    /// of the first repeat keep the ids of the plain n_max x t_max grid.
    fn base_id(&self) -> String {
        let base = format!(
            "{}__{}__n{}__t{}",
            self.task, self.estimator, self.n_max, self.t_max
        );
        if self.noise.0 == 0.0 && self.repeat == 0 {
            base
        } else {
            format!("{base}__s{}__r{}", self.noise.0, self.repeat)
        }
    }

    /// The estimator, and the decision rule if it is not the constrained one: the
    /// label of the cell's table and heat map.
    pub(crate) fn variant(&self) -> String {
        let mut label = self.estimator.clone();
        for (name, default) in [(&self.decision, CONSTRAINED), (&self.window, FIXED)] {
            if name != default {
                label = format!("{label}, {name}");
            }
        }
        if self.prior != NO_PRIOR {
            label = format!("{label}, prior {}", self.prior);
        }
        if self.friction.0 != 0.0 {
            label = format!("{label}, mu {}", self.friction.0);
        }
        label
    }

    /// The cell's seed: FNV-1a of its id without the decision, window, prior and
    /// friction (all see the same noise) mixed with the scenario's seed.
    pub(crate) fn seed(&self, scenario_seed: u64) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in self.base_id().bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h ^ scenario_seed.rotate_left(17)
    }
}

/// What one cell produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct CellResult {
    /// The cell.
    pub(crate) cell: Cell,
    /// Whether every goal was reached.
    pub(crate) success: bool,
    /// Why it failed (the planner's reason, a refused scenario, or a panic).
    pub(crate) failure: Option<String>,
    /// Final MSE of each goal (eq. 2.13), `None` for goals never started.
    pub(crate) final_mse: Vec<Option<f64>>,
    /// Whether each goal was reached.
    pub(crate) reached: Vec<bool>,
    /// Whether each goal saw an inaccurate gripper action (see
    /// `dlo_scenario::INACCURATE_ACTION_RISE`).
    pub(crate) inaccurate: Vec<bool>,
    /// Samples in the run.
    pub(crate) samples: usize,
    /// Successful fits.
    pub(crate) refits: usize,
    /// Largest penetration into an obstacle.
    pub(crate) max_penetration: f64,
    /// Executed moves the simulator altered or refused.
    #[serde(default)]
    pub(crate) gripper_corrections: usize,
    /// Wall time of the cell (the only field that differs between identical runs).
    pub(crate) wall_seconds: f64,
    /// The MSE trend, downsampled: `(sample, mse)`.
    pub(crate) trend: Vec<(usize, f64)>,
    /// Samples at which each goal started.
    pub(crate) goal_starts: Vec<usize>,
}

/// Options of a grid run.
#[derive(Debug, Clone)]
pub(crate) struct GridOptions {
    /// Output folder.
    pub(crate) out: PathBuf,
    /// Threads of the pool.
    pub(crate) threads: usize,
    /// Skip cells whose result file exists.
    pub(crate) resume: bool,
    /// `(k, n)`: run only cells with index `i % n == k - 1`.
    pub(crate) shard: Option<(usize, usize)>,
    /// Draw the progress bar.
    pub(crate) progress: bool,
}

/// The cells of the product of the given lists, in canonical (sorted) order.
/// The grid's axes: every combination is a cell.
#[derive(Debug, Clone)]
pub(crate) struct Axes {
    /// Built-in tasks.
    pub(crate) tasks: Vec<String>,
    /// Estimator short names.
    pub(crate) estimators: Vec<String>,
    /// Window capacities.
    pub(crate) n_max: Vec<usize>,
    /// Re-fit intervals.
    pub(crate) t_max: Vec<usize>,
    /// Decision rules.
    pub(crate) decisions: Vec<String>,
    /// Window rules.
    pub(crate) windows: Vec<String>,
    /// Priors.
    pub(crate) priors: Vec<String>,
    /// Noise levels.
    pub(crate) noise: Vec<f64>,
    /// The table's friction coefficients.
    pub(crate) friction: Vec<f64>,
    /// Seeds per cell.
    pub(crate) repeats: usize,
}

impl Axes {
    /// One task, estimator, n_max and t_max; the default decision and window, no
    /// noise, one seed (a starting point for tests and small grids).
    #[cfg(test)]
    pub(crate) fn one(task: &str, estimator: &str, n_max: usize, t_max: usize) -> Self {
        Self {
            tasks: vec![task.into()],
            estimators: vec![estimator.into()],
            n_max: vec![n_max],
            t_max: vec![t_max],
            decisions: vec![CONSTRAINED.into()],
            windows: vec![FIXED.into()],
            priors: vec![NO_PRIOR.into()],
            noise: vec![0.0],
            friction: vec![0.0],
            repeats: 1,
        }
    }

    /// Every combination of decision, window and prior.
    fn rules(&self) -> impl Iterator<Item = (&String, &String, &String)> + '_ {
        self.decisions.iter().flat_map(move |d| {
            self.windows
                .iter()
                .flat_map(move |w| self.priors.iter().map(move |p| (d, w, p)))
        })
    }

    /// The cells, sorted, without duplicates.
    pub(crate) fn cells(&self) -> Vec<Cell> {
        let mut cells = Vec::new();
        for task in &self.tasks {
            for estimator in &self.estimators {
                for (&n, &t) in self
                    .n_max
                    .iter()
                    .flat_map(|n| self.t_max.iter().map(move |t| (n, t)))
                {
                    for (decision, window, prior) in self.rules() {
                        for (&sigma, &mu) in self
                            .noise
                            .iter()
                            .flat_map(|s| self.friction.iter().map(move |m| (s, m)))
                        {
                            for repeat in 0..self.repeats.max(1) {
                                cells.push(Cell {
                                    task: task.clone(),
                                    estimator: estimator.clone(),
                                    n_max: n,
                                    t_max: t,
                                    decision: decision.clone(),
                                    window: window.clone(),
                                    prior: prior.clone(),
                                    noise: Level(sigma),
                                    repeat,
                                    friction: Level(mu),
                                });
                            }
                        }
                    }
                }
            }
        }
        cells.sort();
        cells.dedup();
        cells
    }
}

/// The diminishing-rigidity prior with its default constants, used as `usage` says.
fn rigidity(usage: PriorUse) -> PriorSpec {
    PriorSpec::DiminishingRigidity(RigiditySpec {
        usage,
        ..RigiditySpec::default()
    })
}

/// Runs one cell of a built-in task. Errors become failures.
/// `refit_on_zero_step` overrides the planner's (`None`: the scenario's).
pub(crate) fn run_cell(
    cell: &Cell,
    max_samples_total: Option<usize>,
    refit_on_zero_step: Option<bool>,
    extras: SharedSettings,
) -> CellResult {
    let start = Instant::now();
    let mut result = match run_cell_inner(cell, max_samples_total, refit_on_zero_step, extras) {
        Ok(r) => r,
        Err(e) => failed(cell, format!("{e:#}")),
    };
    result.wall_seconds = start.elapsed().as_secs_f64();
    result
}

/// Runs `runner` on `cell`, turning a panic into a failed cell.
fn run_isolated(runner: &(dyn Fn(&Cell) -> CellResult + Sync), cell: &Cell) -> CellResult {
    let start = Instant::now();
    match catch_unwind(AssertUnwindSafe(|| runner(cell))) {
        Ok(r) => r,
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            let mut f = failed(cell, format!("panic: {msg}"));
            f.wall_seconds = start.elapsed().as_secs_f64();
            f
        }
    }
}

fn failed(cell: &Cell, failure: String) -> CellResult {
    CellResult {
        cell: cell.clone(),
        success: false,
        failure: Some(failure),
        final_mse: Vec::new(),
        reached: Vec::new(),
        inaccurate: Vec::new(),
        samples: 0,
        refits: 0,
        max_penetration: 0.0,
        gripper_corrections: 0,
        wall_seconds: 0.0,
        trend: Vec::new(),
        goal_starts: Vec::new(),
    }
}

fn run_cell_inner(
    cell: &Cell,
    max_samples_total: Option<usize>,
    refit_on_zero_step: Option<bool>,
    extras: SharedSettings,
) -> Result<CellResult> {
    let loaded = dlo_scenario::load(&cell.task)?;
    // The prior alone is an estimator of its own in the grid: the estimator it
    // replaces is never asked for a model.
    let alone = cell.estimator == RIGIDITY;
    let estimator = if alone {
        EstimatorSpec::from_name("forward-ls")
    } else {
        EstimatorSpec::from_name(&cell.estimator)
    }
    .with_context(|| format!("unknown estimator `{}`", cell.estimator))?;
    let prior = match (cell.prior.as_str(), alone) {
        (_, true) => Some(rigidity(PriorUse::Alone)),
        (NO_PRIOR, false) => None,
        (RIGIDITY, false) => Some(rigidity(PriorUse::default())),
        (other, _) => bail!("unknown prior `{other}` (none or diminishing-rigidity)"),
    };
    let decision = match cell.decision.as_str() {
        CONSTRAINED => DecisionRule::Constrained(ConstrainedDecision::default()),
        UNCONSTRAINED => DecisionRule::Unconstrained,
        other => bail!("unknown decision rule `{other}` (constrained or unconstrained)"),
    };
    let window = match cell.window.as_str() {
        FIXED => WindowRule::Fixed,
        ADAPTIVE => WindowRule::Adaptive(AdaptiveWindow::default()),
        other => bail!("unknown window rule `{other}` (fixed or adaptive)"),
    };
    let opts = RunOptions {
        n_max: Some(cell.n_max),
        t_max: Some(cell.t_max),
        estimator: Some(estimator),
        seed: Some(cell.seed(loaded.scenario.seed)),
        max_samples_total,
        refit_on_zero_step,
        noise: (cell.noise.0 > 0.0).then_some(NoiseSpec {
            std_dev: cell.noise.0,
            outlier_fraction: extras.outliers.0,
            outlier_magnitude: extras.outliers.1,
            missing_fraction: extras.missing,
            gripper_std_dev: 0.0,
        }),
        decision: Some(decision),
        window: Some(window),
        skip_initial_motions: prior.is_some(),
        prior,
        goal_test: extras.goal_test,
        // The grid is the thesis's study of n_max and t_max, which count samples: the
        // travel window would cap both.
        travel: Some(TravelSpec::Off),
        recovery: (!extras.recovery).then_some(RecoverySpec::Off),
        friction: (cell.friction.0 != 0.0).then_some(cell.friction.0),
        camera: None,
    };
    let record = dlo_scenario::run(&loaded, &opts, &mut |_| {})?;
    let s: &Summary = &record.summary;
    let samples = &record.trace.samples;
    let stride = samples.len().div_ceil(TREND_POINTS).max(1);
    let trend = samples
        .iter()
        .enumerate()
        .filter(|(i, _)| i % stride == 0 || *i + 1 == samples.len())
        .map(|(_, x)| (x.index, x.mse))
        .collect();
    let goal_starts = (0..record.trace.eps.len())
        .filter_map(|g| record.trace.goal_samples(g).next().map(|x| x.index))
        .collect();
    Ok(CellResult {
        cell: cell.clone(),
        success: s.success,
        failure: s.failure.clone(),
        final_mse: s.goals.iter().map(|g| g.final_mse).collect(),
        reached: s.goals.iter().map(|g| g.reached).collect(),
        inaccurate: s.goals.iter().map(|g| g.inaccurate_actions > 0).collect(),
        samples: s.total_samples,
        refits: s.refits,
        max_penetration: s.max_penetration,
        gripper_corrections: s.gripper_corrections,
        wall_seconds: 0.0,
        trend,
        goal_starts,
    })
}

fn cell_path(out: &Path, cell: &Cell) -> PathBuf {
    out.join("cells").join(format!("{}.json", cell.id()))
}

/// Runs the grid (or this shard of it) with `runner`, writing each result as it
/// finishes, then rebuilds the outputs from every result file in `out/cells/`.
pub(crate) fn run_grid(
    cells: &[Cell],
    opts: &GridOptions,
    runner: &(dyn Fn(&Cell) -> CellResult + Sync),
) -> Result<Vec<CellResult>> {
    let mine: Vec<&Cell> = cells
        .iter()
        .enumerate()
        .filter(|(i, _)| opts.shard.is_none_or(|(k, n)| i % n == k - 1))
        .map(|(_, c)| c)
        .filter(|c| !(opts.resume && cell_path(&opts.out, c).exists()))
        .collect();
    std::fs::create_dir_all(opts.out.join("cells"))
        .with_context(|| format!("creating {}", opts.out.display()))?;
    let bar = if opts.progress {
        let b = ProgressBar::new(mine.len() as u64);
        b.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} cells {wide_msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .build()
        .context("building the thread pool")?;
    let errors: Vec<String> = pool.install(|| {
        mine.par_iter()
            .filter_map(|cell| {
                let result = run_isolated(runner, cell);
                bar.set_message(format!(
                    "{} {}",
                    cell.id(),
                    if result.success { "ok" } else { "failed" }
                ));
                bar.inc(1);
                let json = serde_json::to_vec_pretty(&result).ok()?;
                write_atomic(&cell_path(&opts.out, cell), &json)
                    .err()
                    .map(|e| e.to_string())
            })
            .collect()
    });
    bar.finish_and_clear();
    if let Some(e) = errors.first() {
        bail!("writing cell results: {e}");
    }
    let results = read_results(std::slice::from_ref(&opts.out))?;
    // The outputs describe the requested grid only.
    let wanted: std::collections::BTreeSet<&Cell> = cells.iter().collect();
    let results: Vec<CellResult> = results
        .into_iter()
        .filter(|r| wanted.contains(&r.cell))
        .collect();
    write_outputs(&opts.out, &results)?;
    Ok(results)
}

/// Reads every `cells/*.json` below each folder; a cell present twice keeps the
/// first one found. Sorted by cell.
pub(crate) fn read_results(dirs: &[PathBuf]) -> Result<Vec<CellResult>> {
    let mut by_cell: BTreeMap<Cell, CellResult> = BTreeMap::new();
    for dir in dirs {
        let cells = dir.join("cells");
        let Ok(entries) = std::fs::read_dir(&cells) else {
            continue;
        };
        let mut paths: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        paths.sort();
        for p in paths {
            let text = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
            let r: CellResult = serde_json::from_slice(&text)
                .with_context(|| format!("parsing {}", p.display()))?;
            by_cell.entry(r.cell.clone()).or_insert(r);
        }
    }
    Ok(by_cell.into_values().collect())
}

/// Parses `K/N` (1-based K).
pub(crate) fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (k, n) = s
        .split_once('/')
        .with_context(|| format!("--shard `{s}`: expected K/N, e.g. 2/8"))?;
    let k: usize = k
        .trim()
        .parse()
        .with_context(|| format!("--shard `{s}`: K"))?;
    let n: usize = n
        .trim()
        .parse()
        .with_context(|| format!("--shard `{s}`: N"))?;
    if n == 0 || k == 0 || k > n {
        bail!("--shard `{s}`: need 1 <= K <= N");
    }
    Ok((k, n))
}

mod outputs;

pub(crate) use outputs::write_outputs;
#[cfg(test)]
use outputs::{cells_csv, table_md};

#[cfg(test)]
mod tests;
