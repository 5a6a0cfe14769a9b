//! Project automation for the dlo workspace, run as `cargo xtask <command>`.
//!
//! Commands:
//! - `check-deps`: checks the layering invariants of ARCHITECTURE.md against the
//!   resolved dependency graph from `cargo metadata` (CI runs it).

use std::collections::{BTreeMap, BTreeSet};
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
}

/// One layering rule: the normal-dependency closure of `krate` holds none of `banned`.
struct Rule {
    krate: &'static str,
    banned: &'static [&'static str],
    why: &'static str,
}

/// Crates that only binaries may use.
const BINARY_ONLY: &[&str] = &["anyhow", "clap", "indicatif", "tracing-subscriber"];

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
    }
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
    if failures.is_empty() {
        println!(
            "check-deps: {} rules and the binary-only list hold",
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
                        .is_some_and(|k| k.iter().any(|k| k == "lib"))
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
                    d["dep_kinds"].as_array().is_some_and(|ks| {
                        ks.iter().any(|k| k["kind"].is_null())
                    })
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

    fn workspace_libraries(&self) -> Vec<String> {
        self.workspace
            .iter()
            .filter(|id| self.libraries.contains(*id))
            .map(|id| self.names[id].clone())
            .collect()
    }
}
