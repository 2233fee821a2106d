//! `dorsal eval` as a command: the aiming jitter can be moved to poses the defaults never show,
//! the report names the range it used, and bad ranges are refused by name.

use std::process::Command;

use serde_json::Value;

fn dorsal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dorsal")).args(args).output().expect("dorsal runs")
}

fn eval_json(args: &[&str]) -> Value {
    let out = dorsal(&[&["eval", "--frames", "1", "--json"], args].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn the_distance_and_lateral_ranges_are_used_and_reported() {
    let default = eval_json(&[]);
    assert_eq!(default["distance_mm"], serde_json::json!([-30.0, 50.0]));
    assert_eq!(default["lateral_mm"].as_f64(), Some(8.0));
    let far = eval_json(&["--distance-mm", "80,120", "--lateral-mm", "0"]);
    assert_eq!(far["distance_mm"], serde_json::json!([80.0, 120.0]));
    assert_eq!(far["targets"].as_array().map(Vec::len), Some(26));
    // Other poses, other frames: the measured dimensions are not those of the default poses.
    let dims = |v: &Value| -> Vec<Value> {
        v["targets"].as_array().expect("targets").iter().map(|t| t["size_error_mm"]["median"].clone()).collect()
    };
    assert_ne!(dims(&default), dims(&far));
}

#[test]
fn bad_ranges_are_refused_by_name() {
    for (option, args) in [
        ("--distance-mm", ["eval", "--distance-mm", "50,10"]),
        ("--distance-mm", ["eval", "--distance-mm", "50"]),
        ("--lateral-mm", ["eval", "--lateral-mm", "-1"]),
    ] {
        let out = dorsal(&args);
        assert!(!out.status.success(), "{args:?} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(option), "{err}");
    }
}
