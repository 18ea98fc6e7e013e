//! The crate graph keeps the architecture's promises (ARCHITECTURE.md): the launcher links
//! neither libtorch nor llama.cpp (invariant 6), `ipc-types` neither (invariant 2), and the
//! thermal plant, the record schema and the lab none of the flight learner's heavy parts.
//! Read from `cargo metadata`, so a new dependency that breaks a promise fails here.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

use serde_json::Value;

/// Package name → names of its normal (non-dev, non-build) dependencies, for the whole graph.
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../Cargo.toml");
    // Only this machine's platform: the others' dependencies are never downloaded here.
    let rustc = Command::new("rustc")
        .arg("-vV")
        .output()
        .expect("rustc -vV runs");
    let host = String::from_utf8_lossy(&rustc.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_owned))
        .expect("rustc -vV names the host");
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--offline"])
        .args(["--filter-platform", &host, "--manifest-path", manifest])
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata --filter-platform {host} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let mut name_of = BTreeMap::new();
    for p in meta["packages"].as_array().expect("packages") {
        name_of.insert(
            p["id"].as_str().expect("id").to_owned(),
            p["name"].as_str().expect("name").to_owned(),
        );
    }
    let mut deps = BTreeMap::new();
    for node in meta["resolve"]["nodes"].as_array().expect("resolve graph") {
        let id = node["id"].as_str().expect("id");
        let normal: BTreeSet<String> = node["deps"]
            .as_array()
            .expect("deps")
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .expect("dep_kinds")
                    .iter()
                    .any(|k| k["kind"].is_null())
            })
            .map(|d| d["pkg"].as_str().expect("pkg").to_owned())
            .collect();
        deps.insert(id.to_owned(), normal);
    }
    let by_name = |ids: &BTreeSet<String>| -> BTreeSet<String> {
        ids.iter().map(|i| name_of[i].clone()).collect()
    };
    deps.iter()
        .map(|(id, d)| (name_of[id].clone(), by_name(d)))
        .collect()
}

/// Every package `root` links, directly or not.
fn closure(graph: &BTreeMap<String, BTreeSet<String>>, root: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![root.to_owned()];
    while let Some(p) = todo.pop() {
        for d in graph.get(&p).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

fn assert_links_none(graph: &BTreeMap<String, BTreeSet<String>>, root: &str, banned: &[&str]) {
    assert!(
        graph.contains_key(root),
        "no package {root} in the workspace"
    );
    let linked = closure(graph, root);
    let found: Vec<&&str> = banned.iter().filter(|b| linked.contains(**b)).collect();
    assert!(found.is_empty(), "{root} links {found:?}");
}

#[test]
fn the_launcher_links_neither_libtorch_nor_llama_cpp() {
    let g = graph();
    assert_links_none(
        &g,
        "launcher",
        &["tch", "torch-sys", "llama-cpp-2", "llama-cpp-sys-2"],
    );
    // The check itself can fail: the controller does link libtorch.
    assert!(closure(&g, "rl-controller").contains("torch-sys"));
}

#[test]
fn the_contract_and_the_plant_stay_free_of_the_learner_and_the_model() {
    let g = graph();
    let heavy = ["tch", "torch-sys", "llama-cpp-2", "llama-cpp-sys-2"];
    assert_links_none(&g, "ipc-types", &heavy);
    for pure in ["thermal-plant", "run-record", "child-args"] {
        assert_links_none(&g, pure, &[&heavy[..], &["iceoryx2"]].concat());
    }
    // The record schema is read by the lab and written by the controller without either
    // pulling in the plant.
    assert_links_none(&g, "run-record", &["thermal-plant"]);
    assert_links_none(&g, "lab", &heavy);
}
