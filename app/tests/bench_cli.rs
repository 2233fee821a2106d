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
fn the_reference_runs_once_after_every_frame_and_only_when_asked() {
    let out = dorsal(&["bench", "--frames", "1", "--reference", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let r = &v["reference"];
    assert_eq!(r["runs"].as_u64(), v["frames"].as_u64(), "{r}");
    let (median, p99, max) = (r["median_ms"].as_f64(), r["p99_ms"].as_f64(), r["max_ms"].as_f64());
    assert!(median.zip(p99).zip(max).is_some_and(|((m, p), x)| 0.0 < m && m <= p && p <= x), "{r}");
    // The bench's own frames are still one per target.
    assert_eq!(v["frames"].as_u64(), Some(26));

    let plain = dorsal(&["bench", "--frames", "1", "--json"]);
    let v: Value = serde_json::from_slice(&plain.stdout).expect("one JSON object");
    assert!(v.get("reference").is_none(), "{v}");

    let text = dorsal(&["bench", "--frames", "1", "--reference"]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.lines().any(|l| l.starts_with("reference ")), "{text}");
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
