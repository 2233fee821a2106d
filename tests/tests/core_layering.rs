//! `dorsal-core` holds data types, geometry, perception, decision and control. It must never
//! depend (directly or transitively, normal dependencies only) on a GUI, windowing, GPU, socket,
//! serial, database or file-format crate. This reads `cargo metadata` and fails if it does.

use std::collections::{BTreeSet, HashMap};
use std::process::Command;

/// Crates (or crate-name prefixes ending in `*`) that `dorsal-core` must not pull in.
const FORBIDDEN: &[&str] = &[
    "egui*", "eframe", "epaint", "emath", "wgpu*", "winit", "glutin*", "rfd", "glow", "naga",
    "tokio*", "mio", "socket2", "async-std", "serialport", "btleplug", "rusqlite", "libsqlite3-sys",
    "sqlx*", "mcap", "rosbag", "serde_json", "serde_yaml", "toml", "csv", "ply-rs", "las", "png",
    "image", "zstd*", "lz4*", "flate2", "realsense*", "parry3d",
];

fn forbidden(name: &str) -> bool {
    FORBIDDEN.iter().any(|pattern| match pattern.strip_suffix('*') {
        Some(prefix) => name.starts_with(prefix),
        None => name == *pattern,
    })
}

#[test]
fn core_has_no_gui_io_or_format_dependencies() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--manifest-path"])
        .arg(dorsal_tests::repo_root().join("Cargo.toml"))
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata is JSON");

    let packages = meta["packages"].as_array().expect("packages");
    let name_of: HashMap<&str, &str> = packages
        .iter()
        .map(|p| (p["id"].as_str().expect("id"), p["name"].as_str().expect("name")))
        .collect();
    let nodes = meta["resolve"]["nodes"].as_array().expect("resolve graph");
    let node_by_id: HashMap<&str, &serde_json::Value> =
        nodes.iter().map(|n| (n["id"].as_str().expect("id"), n)).collect();
    let core_id = name_of.iter().find(|(_, name)| **name == "dorsal-core").map(|(id, _)| *id).expect("core");

    // Walk normal (non-dev, non-build) dependencies from dorsal-core.
    let mut seen = BTreeSet::new();
    let mut stack = vec![core_id];
    while let Some(id) = stack.pop() {
        if !seen.insert(id) {
            continue;
        }
        let Some(node) = node_by_id.get(id) else { continue };
        for dep in node["deps"].as_array().into_iter().flatten() {
            let normal = dep["dep_kinds"]
                .as_array()
                .into_iter()
                .flatten()
                .any(|k| k["kind"].is_null());
            if normal {
                stack.push(dep["pkg"].as_str().expect("pkg id"));
            }
        }
    }
    let names: BTreeSet<&str> = seen.iter().filter_map(|id| name_of.get(id).copied()).collect();
    let bad: Vec<&&str> = names.iter().filter(|n| forbidden(n)).collect();
    assert!(bad.is_empty(), "dorsal-core depends on forbidden crates: {bad:?} (all: {names:?})");
    // The walk really covered the graph: glam is a known dependency.
    assert!(names.contains("glam"), "dependency walk found {names:?}");
}

#[test]
fn the_forbidden_list_matches_what_it_should() {
    assert!(forbidden("egui_plot") && forbidden("wgpu-core") && forbidden("serde_json"));
    assert!(!forbidden("glam") && !forbidden("rayon") && !forbidden("serde"));
}
