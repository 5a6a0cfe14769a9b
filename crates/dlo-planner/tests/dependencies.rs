//! The invariant: the planner never depends on the simulator or a geometry crate.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

use serde_json::Value;

#[test]
fn no_simulator_or_parry_in_the_dependency_closure() {
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    let names: BTreeMap<&str, &str> = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p["name"].as_str().unwrap()))
        .collect();
    let nodes: BTreeMap<&str, &Value> = meta["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| (n["id"].as_str().unwrap(), n))
        .collect();
    let root = *names
        .iter()
        .find(|(_, name)| **name == "dlo-planner")
        .expect("dlo-planner is in the workspace")
        .0;

    // Normal (not dev, not build) dependencies of a node.
    let normal_deps = |id: &str| -> Vec<&str> {
        nodes[id]["deps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k["kind"].is_null())
            })
            .map(|d| d["pkg"].as_str().unwrap())
            .collect()
    };

    let direct: BTreeSet<&str> = normal_deps(root).iter().map(|id| names[id]).collect();
    assert_eq!(
        direct,
        BTreeSet::from([
            "clarabel",
            "dlo-jacobian",
            "nalgebra",
            "serde",
            "thiserror",
            "tracing"
        ])
    );

    let mut closure = BTreeSet::new();
    let mut stack = vec![root];
    while let Some(id) = stack.pop() {
        for dep in normal_deps(id) {
            if closure.insert(dep) {
                stack.push(dep);
            }
        }
    }
    let closure_names: BTreeSet<&str> = closure.iter().map(|id| names[id]).collect();
    assert!(closure_names.contains("nalgebra"));
    for name in &closure_names {
        assert_ne!(
            *name, "dlo-rod",
            "dlo-planner must not depend on the simulator"
        );
        assert!(
            !name.contains("parry"),
            "dlo-planner must not depend on parry (found {name})"
        );
    }
}
