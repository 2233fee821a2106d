//! `dorsal trial --link udp` and `dorsal experiment --link udp`: trials in real time against a
//! `dorsal hand-sim` process that the command starts and stops, with the world's physics on the
//! hand-sim's sim port and the EMG coming back in its state datagrams. The trials run one at a time (real time on a
//! shared 2-core machine).
//!
//! The link timeout is 400 ms here, not the product's 100 ms: this 2-core VM stalls processes
//! for up to 80 ms when idle (a 5 ms sleep loop measured gaps of 76-82 ms) and the control loop
//! saw 124-138 ms between hand states while a release build ran beside the trial. The 100 ms
//! rule itself is tested in `trial_link_loss.rs` (a killed hand-sim) and in the runtime's
//! lockstep tests (a cut link), where the machine's scheduling cannot trip it.

use std::process::Command;
use std::sync::Mutex;
use std::time::Instant;

use serde_json::Value;

mod recordings_check;
use recordings_check::{check_recordings, protocol_dir};

static REAL_TIME: Mutex<()> = Mutex::new(());

/// See the module docs.
const LINK_TIMEOUT_MS: u32 = 400;

fn udp_trial(scene: &str, place: &str) -> (Value, f64) {
    let _one_at_a_time = REAL_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let start = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["trial", "--scene", scene, "--target", place, "--link", "udp", "--seed", "2", "--json"])
        .args(["--link-timeout-ms", &LINK_TIMEOUT_MS.to_string()])
        .output()
        .expect("dorsal runs");
    let wall = start.elapsed().as_secs_f64();
    assert!(out.status.success(), "{scene} {place}: {}", String::from_utf8_lossy(&out.stderr));
    (serde_json::from_slice(&out.stdout).expect("one JSON object"), wall)
}

fn check(v: &Value, wall: f64) {
    assert_eq!(v["success"], true, "{v:#}");
    assert_eq!(v["link"], "udp");
    assert_eq!(v["at_takeover"]["grasp_type"], v["expected"]["grasp_type"]);
    assert_eq!(v["held_grasp_type"], v["expected"]["grasp_type"]);
    assert_eq!(v["link_stats"]["lost"], false);
    assert_eq!(v["link_stats"]["malformed"], 0);
    assert!(v["link_stats"]["states"].as_u64().is_some_and(|n| n > 300), "100 states a second");
    let gap_s = v["link_stats"]["max_state_gap_s"].as_f64().expect("a gap after 300 states");
    // States come every 10 ms; the longest silence (printed for the record) includes this
    // machine's stalls, so only its presence is checked here, not its size.
    println!("longest silence between hand states: {gap_s:.3} s");
    assert!(gap_s > 0.005, "longest silence {gap_s} s");
    assert!(wall < 12.0, "real-time trial took {wall:.1} s");
}

#[test]
fn the_spray_cap_is_grasped_laterally_over_udp() {
    let (v, wall) = udp_trial("phase1/02", "1");
    check(&v, wall);
    assert_eq!(v["expected"]["grasp_type"], "lateral");
    // The wrist turned to hold the cap's axis across the fingers.
    assert!(v["at_takeover"]["wrist_deg"].as_f64().is_some_and(|w| w > 70.0), "{v:#}");
}

#[test]
fn the_blue_ball_in_clutter_is_grasped_palmar_over_udp() {
    let (v, wall) = udp_trial("phase2/A", "4");
    check(&v, wall);
    assert_eq!(v["expected"]["grasp_type"], "palmar");
}

/// `--link udp`: the trials run in real time against one hand-sim over UDP, which carries the
/// hand from trial to trial. The link timeout is 400 ms for this shared 2-core VM (see the module
/// docs).
#[test]
fn an_experiment_runs_over_udp_in_real_time_and_records_every_trial() {
    let _one_at_a_time = REAL_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let (dir, protocol) = protocol_dir("udp", r#"{"blocks": 1, "items": [{"object": "02"}, {"object": "03"}]}"#);
    let out = dir.join("out");
    let started = Instant::now();
    let run = Command::new(env!("CARGO_BIN_EXE_dorsal")).args([
        "experiment", "--protocol", protocol.to_str().unwrap(), "--subjects", "1", "--seed", "3", "--quiet",
        "--out", out.to_str().unwrap(), "--link", "udp", "--link-timeout-ms", &LINK_TIMEOUT_MS.to_string(), "--record",
    ]).output().expect("dorsal runs");
    let wall_s = started.elapsed().as_secs_f64();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let trials = dorsal_drivers::trials::read_trials(out.join("trials.csv")).unwrap();
    assert_eq!(trials.len(), 2);
    assert!(trials.iter().all(|t| t.success), "{trials:?}");
    assert!(trials.iter().all(|t| t.grasp_at_takeover == Some(t.expected_grasp)), "{trials:?}");
    // Real time: each trial takes its TAT and more on the wall clock.
    let tats: f64 = trials.iter().map(|t| t.tat_s).sum();
    assert!(wall_s > tats, "wall {wall_s:.1} s, TATs {tats:.1} s");
    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("experiment.json")).unwrap()).unwrap();
    assert_eq!(meta["link"], "udp");
    assert_eq!(meta["failures"].as_array().map(Vec::len), Some(0));
    check_recordings(&out, &trials);
    let _ = std::fs::remove_dir_all(&dir);
}
