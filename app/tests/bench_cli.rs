//! `dorsal bench` as a command: the JSON report's shape, `--repeat`, and errors that name the
//! bad option. It measures and prints; nothing here asserts a time.

use std::process::Command;

use serde_json::Value;

fn dorsal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dorsal")).args(args).output().expect("dorsal runs")
}

#[test]
fn the_json_report_names_every_stage_and_the_runs_per_frame() {
    let out = dorsal(&["bench", "--frames", "1", "--repeat", "2", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    // One frame of each of the 26 Table 1 targets.
    assert_eq!(v["frames"].as_u64(), Some(26));
    assert_eq!(v["repeat"].as_u64(), Some(2));
    assert_eq!(v["threads"].as_u64(), Some(1));
    for stage in ["crop", "voxel", "segment", "target", "fit", "total", "total_cpu"] {
        let s = &v["stages"][stage];
        let (median, p99, max) = (s["median_ms"].as_f64(), s["p99_ms"].as_f64(), s["max_ms"].as_f64());
        assert!(
            median.zip(p99).zip(max).is_some_and(|((m, p), x)| 0.0 <= m && m <= p && p <= x),
            "{stage}: {s}"
        );
    }
}

#[test]
fn zero_runs_or_frames_are_refused_by_name() {
    for (option, args) in [("--repeat", ["bench", "--repeat", "0"]), ("--frames", ["bench", "--frames", "0"])] {
        let out = dorsal(&args);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(option), "{err}");
    }
}
