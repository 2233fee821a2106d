//! `dorsal trial` as a command: the JSON report's shape, determinism for a seed, the text
//! summary, and errors that name the bad input.

use std::process::Command;

use serde_json::Value;

fn dorsal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dorsal")).args(args).output().expect("dorsal runs")
}

fn json(args: &[&str]) -> Value {
    let out = dorsal(args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

/// The report without what depends on the machine (wall times).
fn machine_free(mut v: Value) -> Value {
    v.as_object_mut().expect("object").remove("wall_secs");
    let p = v["perception"].as_object_mut().expect("perception");
    p.remove("mean_ms");
    p.remove("max_ms");
    v
}

#[test]
fn the_json_report_has_the_agreed_shape_and_is_deterministic() {
    let args = ["trial", "--scene", "phase1/03", "--seed", "4", "--json"];
    let a = json(&args);
    assert_eq!(a["scene"], "phase1/03");
    assert_eq!(a["target"], "can_wd_spray");
    assert_eq!(a["success"], true);
    let tat = a["tat_s"].as_f64().expect("a TAT");
    assert!(tat > 3.0 && tat < 30.0);
    let events = a["events"].as_array().expect("events");
    assert!(events.iter().all(|e| e["t_s"].is_f64() && e["kind"].is_string()));
    let kinds: Vec<&str> = events.iter().filter_map(|e| e["kind"].as_str()).collect();
    for k in ["start", "mode_volitional", "mode_holding", "mode_released", "object_held", "done"] {
        assert!(kinds.contains(&k), "{k} missing from {kinds:?}");
    }
    let t = &a["at_takeover"];
    assert_eq!(t["grasp_type"], "palmar");
    assert!(t["size_mm"].as_f64().is_some_and(|s| (60.0..=110.0).contains(&s)));
    assert!(t["wrist_deg"].is_f64());
    assert_eq!(a["expected"]["grasp_type"], "palmar");
    assert_eq!(a["expected"]["grasp_dim_mm"].as_f64(), Some(53.0));
    let b = json(&args);
    assert_eq!(machine_free(a), machine_free(b), "same seed, same trial");
}

#[test]
fn the_text_summary_names_the_takeover_and_table1() {
    let out = dorsal(&["trial", "--scene", "phase1/04", "--perception", "truth"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("at takeover: lateral grasp"), "{text}");
    assert!(text.contains("Table 1:     lateral grasp, grasping dimension 33 mm"), "{text}");
    assert!(text.contains("TAT "), "{text}");
    assert!(text.contains("ground truth"), "{text}");
}

#[test]
fn bad_input_is_named() {
    let out = dorsal(&["trial", "--scene", "phase3/A"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("phase3/A"));
    let out = dorsal(&["trial", "--scene", "phase2/A", "--target", "5"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("place 5"));
    let out = dorsal(&["trial", "--scene", "phase1/01", "--link", "udp", "--state-port", "9"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("go together"));
}
