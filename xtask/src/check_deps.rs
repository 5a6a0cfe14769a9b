//! `cargo xtask check-deps`: the layering invariants of ARCHITECTURE.md (the planner
//! free of the simulator, the estimators of both, binary-only and Python-only crates)
//! checked against the resolved dependency graph from `cargo metadata`. This is the
//! one place they are checked; `cargo test` runs it through this module's tests.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

use anyhow::{Context, Result, bail};
use serde_json::Value;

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
        krate: "dlo-track",
        banned: &[
            "dlo-rod",
            "dlo-planner",
            "dlo-scenario",
            "parry3d",
            "parry3d-f64",
        ],
        why: "the tracker sees clouds only",
    },
    Rule {
        krate: "dlo-rod",
        banned: &["dlo-jacobian", "dlo-planner", "dlo-scenario", "faer"],
        why: "the simulator knows nothing of the controller",
    },
];

/// `cargo xtask check-deps`: the workspace's resolved graph against every rule.
pub(crate) fn run() -> Result<()> {
    let failures = violations(&workspace_metadata()?)?;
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

/// `cargo metadata` of the workspace this runs in.
fn workspace_metadata() -> Result<Value> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--locked"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .context("running cargo metadata")?;
    if !out.status.success() {
        bail!(
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    serde_json::from_slice(&out.stdout).context("parsing cargo metadata")
}

/// Every broken rule of the graph `meta` (`cargo metadata`'s JSON), as a sentence.
fn violations(meta: &Value) -> Result<Vec<String>> {
    let graph = Graph::from_metadata(meta)?;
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
    Ok(failures)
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

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn the_workspace_keeps_its_layering() {
        let failures = violations(&workspace_metadata().unwrap()).unwrap();
        assert!(failures.is_empty(), "{failures:#?}");
    }

    /// A package of `cargo metadata`'s JSON: `id`, `name`, a library target.
    fn package(name: &str) -> Value {
        json!({ "id": name, "name": name, "targets": [{ "kind": ["lib"] }] })
    }

    /// A resolve node with normal dependencies on `deps`.
    fn node(name: &str, deps: &[&str]) -> Value {
        let deps: Vec<Value> = deps
            .iter()
            .map(|d| json!({ "pkg": d, "dep_kinds": [{ "kind": null }] }))
            .collect();
        json!({ "id": name, "deps": deps })
    }

    #[test]
    fn a_planner_that_links_the_simulator_through_another_crate_is_caught() {
        // dlo-planner -> helper -> dlo-rod -> parry3d; and a library using anyhow.
        let packages: Vec<Value> = ["dlo-planner", "helper", "dlo-rod", "parry3d", "anyhow"]
            .into_iter()
            .map(package)
            .collect();
        let meta = json!({
            "packages": packages,
            "resolve": { "nodes": [
                node("dlo-planner", &["helper"]),
                node("helper", &["dlo-rod", "anyhow"]),
                node("dlo-rod", &["parry3d"]),
                node("parry3d", &[]),
                node("anyhow", &[]),
            ]},
            "workspace_members": ["dlo-planner", "helper", "dlo-rod"],
        });
        let failures = violations(&meta).unwrap();
        for expected in [
            "dlo-planner depends (transitively) on dlo-rod",
            "dlo-planner depends (transitively) on parry3d",
            "library helper depends on anyhow",
        ] {
            assert!(
                failures.iter().any(|f| f.starts_with(expected)),
                "{expected}: {failures:#?}"
            );
        }
    }
}
