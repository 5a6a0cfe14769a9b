//! Project automation for the dlo workspace, run as `cargo xtask <command>`.
//!
//! Commands:
//! - `check-deps`: checks the layering invariants of ARCHITECTURE.md against the
//!   resolved dependency graph from `cargo metadata` (CI runs it).
//! - `ablation`: the n_max x t_max grid (see `docs/ablation.md`), and
//!   `ablation merge DIR...` to combine shards.

mod ablation;

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use serde_json::Value;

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
    /// Seeds per cell (a grid axis) [default: 1].
    #[arg(long, default_value_t = 1)]
    seeds: usize,
    /// Outliers of the noisy cells: `FRACTION,MAGNITUDE`, e.g. `0.02,10`.
    #[arg(long, value_delimiter = ',', num_args = 2)]
    outliers: Vec<f64>,
    /// Fraction of the points hidden in each observation of the noisy cells.
    #[arg(long, default_value_t = 0.0)]
    missing: f64,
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

/// One layering rule: the normal-dependency closure of `krate` holds none of `banned`.
struct Rule {
    krate: &'static str,
    banned: &'static [&'static str],
    why: &'static str,
}

/// Crates that only binaries may use.
const BINARY_ONLY: &[&str] = &["anyhow", "clap", "indicatif", "tracing-subscriber"];

/// Crates that only the Python package may use, and the package itself: every other
/// crate builds, tests and links without a Python interpreter.
const PYTHON_ONLY: &[&str] = &["dlo-python", "pyo3", "numpy"];

/// The Python package's crate (`crates/dlo-python`).
const PYTHON_PACKAGE: &str = "dlo-python";

const RULES: &[Rule] = &[
    Rule {
        krate: "dlo-planner",
        banned: &["dlo-rod", "dlo-scenario", "parry3d", "parry3d-f64"],
        why: "the planner is sans-IO and must link into robot code without a simulator",
    },
    Rule {
        krate: "dlo-jacobian",
        banned: &[
            "dlo-rod",
            "dlo-planner",
            "dlo-scenario",
            "parry3d",
            "parry3d-f64",
        ],
        why: "the estimators see numbers only",
    },
    Rule {
        krate: "dlo-rod",
        banned: &["dlo-jacobian", "dlo-planner", "dlo-scenario", "faer"],
        why: "the simulator knows nothing of the controller",
    },
];

fn main() -> Result<()> {
    match Cli::parse().command {
        Cmd::CheckDeps => check_deps(),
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
    if args.seeds == 0 || args.seeds > 1000 {
        bail!("--seeds {}: must be in 1..=1000", args.seeds);
    }
    let extras = ablation::NoiseExtras {
        outliers: match args.outliers[..] {
            [] => (0.0, 0.0),
            [f, a] => (f, a),
            _ => bail!("--outliers: expected FRACTION,MAGNITUDE"),
        },
        missing: args.missing,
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

fn check_deps() -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--locked"])
        .output()
        .context("running cargo metadata")?;
    if !out.status.success() {
        bail!(
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let meta: Value = serde_json::from_slice(&out.stdout).context("parsing cargo metadata")?;
    let graph = Graph::from_metadata(&meta)?;

    let mut failures = Vec::new();
    for rule in RULES {
        let Some(closure) = graph.closure_of(rule.krate) else {
            // A crate that does not exist yet cannot break a rule.
            continue;
        };
        for banned in rule.banned {
            if closure.contains(*banned) {
                failures.push(format!(
                    "{} depends (transitively) on {}: {}",
                    rule.krate, banned, rule.why
                ));
            }
        }
    }
    for lib in graph.workspace_libraries() {
        let closure = graph.closure_of(&lib).unwrap_or_default();
        for banned in BINARY_ONLY {
            if closure.contains(*banned) {
                failures.push(format!(
                    "library {lib} depends on {banned}, which only binaries may use"
                ));
            }
        }
    }
    for member in graph.workspace_names() {
        if member == PYTHON_PACKAGE {
            continue;
        }
        let closure = graph.closure_of(&member).unwrap_or_default();
        for banned in PYTHON_ONLY {
            if closure.contains(*banned) {
                failures.push(format!(
                    "{member} depends on {banned}, which only {PYTHON_PACKAGE} may use"
                ));
            }
        }
    }
    if failures.is_empty() {
        println!(
            "check-deps: {} rules, the binary-only and the Python-only lists hold",
            RULES.len()
        );
        Ok(())
    } else {
        for f in &failures {
            eprintln!("check-deps: {f}");
        }
        bail!("{} layering invariant(s) broken", failures.len())
    }
}

/// The resolved graph of normal (non-dev, non-build) dependencies, by package name.
struct Graph {
    names: BTreeMap<String, String>,
    deps: BTreeMap<String, Vec<String>>,
    workspace: Vec<String>,
    libraries: BTreeSet<String>,
}

impl Graph {
    fn from_metadata(meta: &Value) -> Result<Self> {
        let mut names = BTreeMap::new();
        let mut libraries = BTreeSet::new();
        for pkg in meta["packages"].as_array().context("packages")? {
            let id = pkg["id"].as_str().context("package id")?.to_string();
            let name = pkg["name"].as_str().context("package name")?.to_string();
            let is_lib = pkg["targets"].as_array().is_some_and(|ts| {
                ts.iter().any(|t| {
                    t["kind"]
                        .as_array()
                        // The Python extension (a cdylib) is a library too.
                        .is_some_and(|k| k.iter().any(|k| k == "lib" || k == "cdylib"))
                })
            });
            if is_lib {
                libraries.insert(id.clone());
            }
            names.insert(id, name);
        }
        let mut deps = BTreeMap::new();
        for node in meta["resolve"]["nodes"].as_array().context("resolve")? {
            let id = node["id"].as_str().context("node id")?.to_string();
            let normal: Vec<String> = node["deps"]
                .as_array()
                .context("node deps")?
                .iter()
                .filter(|d| {
                    d["dep_kinds"]
                        .as_array()
                        .is_some_and(|ks| ks.iter().any(|k| k["kind"].is_null()))
                })
                .filter_map(|d| d["pkg"].as_str().map(str::to_string))
                .collect();
            deps.insert(id, normal);
        }
        let workspace = meta["workspace_members"]
            .as_array()
            .context("workspace_members")?
            .iter()
            .filter_map(|v| v.as_str().map(str::to_string))
            .collect();
        Ok(Self {
            names,
            deps,
            workspace,
            libraries,
        })
    }

    fn id_of(&self, name: &str) -> Option<&String> {
        self.workspace.iter().find(|id| self.names[*id] == name)
    }

    /// Package names reachable from `name` through normal dependencies.
    fn closure_of(&self, name: &str) -> Option<BTreeSet<String>> {
        let start = self.id_of(name)?;
        let mut seen = BTreeSet::new();
        let mut stack = vec![start.clone()];
        let mut names = BTreeSet::new();
        while let Some(id) = stack.pop() {
            for dep in self.deps.get(&id).into_iter().flatten() {
                if seen.insert(dep.clone()) {
                    names.insert(self.names[dep].clone());
                    stack.push(dep.clone());
                }
            }
        }
        Some(names)
    }

    fn workspace_names(&self) -> Vec<String> {
        self.workspace
            .iter()
            .map(|id| self.names[id].clone())
            .collect()
    }

    fn workspace_libraries(&self) -> Vec<String> {
        self.workspace
            .iter()
            .filter(|id| self.libraries.contains(*id))
            .map(|id| self.names[id].clone())
            .collect()
    }
}
