//! The virtual experiment: determinism serial and parallel, the hand carried between trials,
//! the command's files.

use std::path::PathBuf;
use std::process::Command;

use dorsal_app::experiment::protocol::Protocol;
use dorsal_app::experiment::{ExperimentParams, RunOptions, SystemFacts, run_experiment};
use dorsal_app::runtime::trial::{TrialParams, TrialSpec, run_lockstep_trial};

mod recordings_check;
use recordings_check::{check_recordings, protocol_dir};

fn small_protocol() -> Protocol {
    Protocol::from_json(
        r#"{"name": "small", "blocks": 1, "items": [{"object": "03"}, {"object": "02"}, {"scene": "B", "place": 2}]}"#,
        "small.json",
    )
    .expect("a valid protocol")
}

#[test]
fn an_experiment_is_the_same_serial_and_parallel() {
    let protocols = [small_protocol()];
    let params = ExperimentParams::default();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| run_experiment(&protocols, 2, 11, &params, &RunOptions::default(), &|_| {}).unwrap())
    };
    let (serial, parallel) = (run(1), run(2));
    let records = |r: &dorsal_app::experiment::ExperimentResult| -> Vec<_> { r.trials.iter().map(|t| t.record.clone()).collect() };
    assert_eq!(records(&serial), records(&parallel));
    assert_eq!(serial.subjects, parallel.subjects);
    assert_eq!(serial.trials.len(), 6);
    // Ordered by subject, then protocol order.
    let order: Vec<(String, u32)> = serial.trials.iter().map(|t| (t.record.subject.clone(), t.record.trial)).collect();
    assert_eq!(order[0], ("S01".to_string(), 1));
    assert_eq!(order[5], ("S02".to_string(), 3));
    // Every trial grasped with its Table 1 type; the facts count them.
    let facts = SystemFacts::of(&serial.trials);
    assert_eq!(facts.trials, 6);
    assert!(facts.held_with_expected_grasp >= 5, "{}", facts.markdown());
    assert_eq!(facts.objects.len(), 3);
    // The subjects' session clocks run on: each trial starts after the previous one ended.
    let s1: Vec<_> = serial.trials.iter().filter(|t| t.record.subject == "S01").collect();
    assert!(s1.windows(2).all(|w| w[1].record.t_start_s > w[0].record.t_end_s));
}

#[test]
fn the_hand_keeps_its_configuration_into_the_next_trial() {
    let first = run_lockstep_trial(&TrialSpec {
        scene: "phase1/02".parse().unwrap(),
        place: 1,
        seed: 3,
        params: TrialParams::default(),
    })
    .unwrap();
    assert!(first.success, "{:?}", first.failure);
    let end = first.final_hand.expect("a final hand state");
    // Object 02 is grasped laterally: the hand ends in the lateral grip, not the default palmar.
    assert_eq!(end.grasp_type, dorsal_core::hand::GraspType::Lateral);
    let mut params = TrialParams::default();
    params.hand = end.carried_into(&params.hand);
    assert!((params.hand.initial_wrist_rad - end.wrist_rad).abs() < 1e-6);
    let carried = run_lockstep_trial(&TrialSpec { scene: "phase1/03".parse().unwrap(), place: 1, seed: 3, params }).unwrap();
    let fresh = run_lockstep_trial(&TrialSpec {
        scene: "phase1/03".parse().unwrap(),
        place: 1,
        seed: 3,
        params: TrialParams::default(),
    })
    .unwrap();
    assert!(carried.success && fresh.success, "{:?} {:?}", carried.failure, fresh.failure);
    // From the lateral grip the hand must first cross the thumb transition to the palmar grasp
    // of object 03: the takeover comes later than from the default palmar start.
    assert!(carried.takeover_s.unwrap() > fresh.takeover_s.unwrap(), "{:?} vs {:?}", carried.takeover_s, fresh.takeover_s);
}

#[test]
fn the_command_writes_the_table_the_analysis_and_the_facts() {
    let (dir, protocol) = protocol_dir("command", r#"{"blocks": 2, "items": [{"object": "05"}, {"object": "10"}]}"#);
    let out = dir.join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["experiment", "--protocol", protocol.to_str().unwrap(), "--subjects", "3", "--seed", "2"])
        .args(["--out", out.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let trials = dorsal_drivers::trials::read_trials(out.join("trials.csv")).unwrap();
    assert_eq!(trials.len(), 12);
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("## System-side facts per object") && md.contains("### Friedman across blocks"));
    for f in ["results.json", "system.json", "experiment.json", "phase1_blocks.svg", "phase1_blocks.png"] {
        assert!(out.join(f).exists(), "{f}");
    }
    // A bad protocol is an error naming the file and field.
    std::fs::write(&protocol, r#"{"blocks": 1, "items": [{"object": "13"}]}"#).unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["experiment", "--protocol", protocol.to_str().unwrap(), "--subjects", "1", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("p.json: items[0].object"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn run_dorsal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dorsal")).args(args).output().expect("dorsal runs")
}

#[test]
fn recorded_trials_replay_exactly_and_recording_changes_no_decision() {
    let (dir, protocol) =
        protocol_dir("record", r#"{"blocks": 1, "items": [{"object": "02"}, {"scene": "A", "place": 4}]}"#);
    let p = protocol.to_str().unwrap();
    let (plain, recorded) = (dir.join("plain"), dir.join("recorded"));
    let common = ["experiment", "--protocol", p, "--subjects", "2", "--seed", "5", "--quiet"];
    let run = run_dorsal(&[&common[..], &["--out", plain.to_str().unwrap()]].concat());
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let run = run_dorsal(&[&common[..], &["--out", recorded.to_str().unwrap(), "--record"]].concat());
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let a = dorsal_drivers::trials::read_trials(plain.join("trials.csv")).unwrap();
    let b = dorsal_drivers::trials::read_trials(recorded.join("trials.csv")).unwrap();
    assert_eq!(a.len(), 4);
    assert!(a.iter().all(|t| t.recording.is_none()));
    let without_file = |t: &dorsal_core::stats::TrialRecord| dorsal_core::stats::TrialRecord { recording: None, ..t.clone() };
    assert_eq!(a, b.iter().map(without_file).collect::<Vec<_>>(), "recording changes no decision");
    check_recordings(&recorded, &b);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(recorded.join("experiment.json")).unwrap()).unwrap();
    assert_eq!(meta["link"], "sim");
    assert_eq!(meta["recordings"], "recordings");

    // Nothing recorded is overwritten: a second run into the same folder is refused (its
    // table), and so is a recorded run into a folder with recordings.
    let before = std::fs::metadata(recorded.join(b[0].recording.as_deref().unwrap())).unwrap().len();
    let run = run_dorsal(&[&common[..], &["--out", recorded.to_str().unwrap(), "--record"]].concat());
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("trials.csv exists"), "{err}");
    std::fs::rename(recorded.join("trials.csv"), dir.join("kept.csv")).unwrap();
    let run = run_dorsal(&[&common[..], &["--out", recorded.to_str().unwrap(), "--record"]].concat());
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("already holds recordings"), "{err}");
    assert_eq!(std::fs::metadata(recorded.join(b[0].recording.as_deref().unwrap())).unwrap().len(), before);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_interrupted_experiment_keeps_the_trials_it_finished() {
    let dir: PathBuf = std::env::temp_dir().join(format!("dorsal-experiment-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["experiment", "--phase", "1", "--subjects", "1", "--seed", "4", "--quiet"])
        .args(["--out", out.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let table = out.join("trials.csv");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let lines = || std::fs::read_to_string(&table).map(|t| t.lines().count()).unwrap_or(0);
    while lines() < 4 && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    let _ = child.wait();
    let rows = dorsal_drivers::trials::read_trials(&table).expect("the rows written so far read back");
    assert!(rows.len() >= 3, "{} rows", rows.len());
    // In order for one subject, each a whole row.
    assert!(rows.windows(2).all(|w| w[0].trial < w[1].trial || w[0].block < w[1].block), "{rows:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
