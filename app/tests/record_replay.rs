//! Recording and replay (issue 6): the sample sessions in `recordings/` replay with zero
//! differences and show their flags; edited parameters change exactly the frames with decisions;
//! bookmarks are saved into a session without losing anything; exports; the runtime records a
//! live session (with parameter updates) that replays exactly; the ring buffer keeps the last
//! seconds; `dorsal fit` reads recordings by frame.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use dorsal_app::runtime::hand_backend::HandBackend;
use dorsal_app::runtime::perception_thread::ParamUpdate;
use dorsal_app::runtime::recording::{PARAM_PERCEPTION, PARAM_RESET_FILTERS, RecordingSink};
use dorsal_app::runtime::trial::TrialParams;
use dorsal_app::runtime::{Runtime, RuntimeConfig, UserSource};
use dorsal_app::session::bookmarks::add_bookmarks;
use dorsal_app::session::export::{DECISIONS_HEADER, EMG_HEADER, HAND_HEADER, export_csv, export_frame};
use dorsal_app::session::flags::{FlagKind, FlagParams, find_flags};
use dorsal_app::session::replay::{ReplayParams, replay};
use dorsal_app::session::DepthSource;
use dorsal_core::time::{Clock, MonotonicClock, Timestamp};
use dorsal_drivers::recording::{Bookmark, Channel, LogOutcome, ParamChange, SessionReader};
use dorsal_drivers::sim::{SceneId, build_scene};

fn sample(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../recordings").join(name)
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dorsal-record-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

#[test]
fn the_sample_sessions_replay_with_zero_differences() {
    for name in ["phase1_03.mcap", "phase2_A.mcap"] {
        let path = sample(name);
        assert!(std::fs::metadata(&path).expect("sample exists").len() < 5_000_000, "{name} is under 5 MB");
        let r = SessionReader::open(&path).expect("opens");
        assert!(r.is_intact());
        let report = replay(&r, &ReplayParams::Recorded).expect("replays");
        assert_eq!(report.frames as u64, r.count(Channel::Perception), "{name}: every processed frame");
        assert!(report.frames > 50, "{name}: {} frames", report.frames);
        assert_eq!(report.differences, 0, "{name}: differing frames {:?}", report.differing_frames);
        assert!(report.missing_frames.is_empty());
        let decided = report.comparisons.iter().filter(|c| c.recorded.raw.is_some()).count();
        assert!(decided > 20, "{name}: {decided} frames with a decision");
        assert!(report.comparisons.iter().all(|c| c.recorded == c.replayed || c.recorded.raw.is_none()));
    }
}

#[test]
fn edited_parameters_change_exactly_the_frames_with_decisions() {
    let r = SessionReader::open(sample("phase1_03.mcap")).expect("opens");
    let edit = ReplayParams::Override(serde_json::json!({ "decision": { "size_offset_mm": 5.0 } }));
    let report = replay(&r, &edit).expect("replays");
    assert!((report.params.decision.size_offset_mm - 5.0).abs() < 1e-6);
    // Every decided frame changes whose size is not held at the grasp type's largest aperture
    // (its grasping dimension plus the 5 mm offset at or over it: the end of the sample, where
    // the closed hand sees a 140 mm plane).
    let offset_mm = report.params.decision.size_offset_mm;
    let below_limit =
        |d: &dorsal_core::decision::GraspDecision| d.grasp_dim_m * 1e3 + offset_mm < d.grasp_type.max_aperture_mm();
    let with_decision: Vec<u64> = report
        .comparisons
        .iter()
        .filter(|c| c.recorded.raw.as_ref().is_some_and(below_limit))
        .map(|c| c.frame_index)
        .collect();
    assert!(with_decision.len() > 20, "{} decided frames below the limit", with_decision.len());
    let changed: Vec<u64> =
        with_decision.iter().copied().filter(|f| report.differing_frames.contains(f)).collect();
    assert_eq!(changed, with_decision, "a size change shows on every decided frame below the limit");
    // and nothing changes where there is no decision.
    let mut undecided = report.comparisons.iter().filter(|c| c.recorded.raw.is_none()).map(|c| c.frame_index);
    assert!(undecided.all(|f| !report.differing_frames.contains(&f)));
    let c = report.comparisons.iter().find(|c| c.recorded.raw.is_some()).expect("a decision");
    let (a, b) = (c.recorded.raw.as_ref().expect("raw"), c.replayed.raw.as_ref().expect("raw"));
    assert_eq!(a.grasp_type, b.grasp_type, "the tree does not depend on the offset");
    assert!(a.size_mm > b.size_mm, "{} vs {}", a.size_mm, b.size_mm);
    // The recorded seed is kept when the override does not give one: the models are the same.
    assert!(report.comparisons.iter().all(|c| !c.differences.contains(&"model")));
}

#[test]
fn the_phase1_sample_has_its_flags() {
    let r = SessionReader::open(sample("phase1_03.mcap")).expect("opens");
    let flags = find_flags(&r, &FlagParams::default()).expect("flags");
    let kinds: Vec<FlagKind> = flags.iter().map(|f| f.kind).collect();
    assert!(kinds.contains(&FlagKind::ModelKindFlip), "{flags:?}");
    assert!(kinds.contains(&FlagKind::GraspVoteFlip), "{flags:?}");
    let perception = r.perception().expect("perception");
    for f in &flags {
        if let Some(i) = f.frame_index {
            assert!(perception.iter().any(|p| p.frame_index == i && p.timestamp == f.timestamp));
        }
    }
    // A stricter score threshold flags more frames, each with a chosen model under it.
    let strict = FlagParams { low_score: 1.01, ..FlagParams::default() };
    let low = find_flags(&r, &strict).expect("flags").into_iter().filter(|f| f.kind == FlagKind::LowFitScore).count();
    assert_eq!(low, perception.iter().filter(|p| p.chosen_fit().is_some()).count());
}

#[test]
fn bookmarks_are_saved_into_the_session_and_nothing_is_lost() {
    let path = tmp("bookmarked.mcap");
    std::fs::copy(sample("phase2_A.mcap"), &path).expect("copy");
    let before = SessionReader::open(&path).expect("opens").message_counts().clone();
    let (t0, _) = SessionReader::open(&path).expect("opens").time_range().expect("range");
    let marks = [
        Bookmark { timestamp: Timestamp::from_ns(t0.as_ns() + 500_000_000), note: "aim drifts".into() },
        Bookmark { timestamp: Timestamp::from_ns(t0.as_ns() + 900_000_000), note: "model flip".into() },
    ];
    assert_eq!(add_bookmarks(&path, &marks).expect("saved"), 2);
    let r = SessionReader::open(&path).expect("reopens");
    assert!(r.is_intact());
    assert_eq!(r.bookmarks().expect("bookmarks"), marks.to_vec());
    for (topic, n) in &before {
        let want = if topic == Channel::Bookmark.topic() { n + 2 } else { *n };
        assert_eq!(r.message_counts().get(topic).copied().unwrap_or(0), want, "{topic}");
    }
    assert_eq!(replay(&r, &ReplayParams::Recorded).expect("replays").differences, 0);
    assert!(!dorsal_app::session::bookmarks::temp_path(&path).exists());
    // A file that is not a recording is refused and left as it was.
    let junk = tmp("junk.mcap");
    std::fs::write(&junk, b"not mcap").expect("write");
    assert!(add_bookmarks(&junk, &marks).is_err());
    assert_eq!(std::fs::read(&junk).expect("read"), b"not mcap");
}

#[test]
fn exports_write_clouds_and_csv_with_units() {
    let r = SessionReader::open(sample("phase1_03.mcap")).expect("opens");
    let (a, b) = r.time_range().expect("range");
    let frame = r.iter_depth_frames().nth(40).expect("frame").expect("decodes");
    let finite = frame.to_point_cloud().points_m.iter().filter(|p| p.is_finite()).count();
    for ext in ["pcd", "ply"] {
        let p = tmp(&format!("frame.{ext}"));
        export_frame(&frame, &p).expect("exported");
        let back = dorsal_drivers::formats::read_cloud(&p).expect("reads back");
        assert_eq!(back.cloud.points_m.iter().filter(|p| p.is_finite()).count(), finite, "{ext}");
    }
    let mid = Timestamp::from_ns(a.as_ns() + (b.as_ns() - a.as_ns()) / 2);
    let dir = tmp("csv");
    std::fs::create_dir_all(&dir).expect("dir");
    let counts = export_csv(&r, a, mid, &dir, "s").expect("csv");
    let hand = r.hand_states().expect("hand").into_iter().filter(|h| h.timestamp <= mid).count();
    assert_eq!(counts.hand, hand);
    assert!(counts.emg > 0 && counts.decisions > 0);
    let text = std::fs::read_to_string(dir.join("s_hand.csv")).expect("read");
    assert_eq!(text.lines().next(), Some(HAND_HEADER));
    assert_eq!(text.lines().count(), hand + 1);
    assert!(HAND_HEADER.contains("wrist_rad") && HAND_HEADER.contains("grip_force_n"));
    let d = std::fs::read_to_string(dir.join("s_decisions.csv")).expect("read");
    assert_eq!(d.lines().next(), Some(DECISIONS_HEADER));
    let e = std::fs::read_to_string(dir.join("s_emg.csv")).expect("read");
    assert_eq!(e.lines().next(), Some(EMG_HEADER));
    assert!(export_csv(&r, mid, a, &dir, "bad").is_err());
}

#[test]
fn fit_frames_come_from_any_recording_and_out_of_range_names_file_and_frame() {
    let s = DepthSource::open(&sample("phase2_A.mcap")).expect("opens");
    let n = s.frame_count();
    assert!(n > 50);
    assert!(s.frame(n - 1).is_ok());
    let e = s.frame(n).expect_err("out of range").to_string();
    assert!(e.contains("phase2_A.mcap") && e.contains(&format!("frame {n}")), "{e}");
    let bag = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../drivers/tests/fixtures/realsense/d435_sdk255_lz4.bag");
    let b = DepthSource::open(&bag).expect("bag opens");
    assert!(b.frame_count() > 0);
    assert!(b.frame(0).expect("frame 0").valid_fraction() > 0.0);
}

/// Real time on a loaded 2-core machine: the assertions count what happened, never how fast.
#[test]
fn a_live_session_with_parameter_updates_is_recorded_and_replays_exactly() {
    let path = tmp("live.mcap");
    let params = TrialParams::default();
    let scene = build_scene(SceneId::Phase1(3)).expect("scene");
    let backend = HandBackend::in_process(params.hand, params.emg, 5).expect("hand");
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let handle = Runtime::start(RuntimeConfig {
        scene,
        place: 1,
        seed: 5,
        params: params.clone(),
        backend,
        clock,
        user: UserSource::Scripted,
        recording: Some(RecordingSink::file(&path)),
    })
    .expect("starts");
    let wait_for = |what: &dyn Fn() -> bool, secs: u64| {
        let deadline = Instant::now() + Duration::from_secs(secs);
        while !what() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    // Let perception decide a few frames, then change a parameter and empty the filters.
    wait_for(&|| handle.latest().perception.is_some_and(|p| p.decision.is_some()), 30);
    let mut p = params.perception.clone();
    p.pipeline.seed = 77;
    p.decision.size_offset_mm = 12.0;
    assert!(handle.update_params(ParamUpdate::Perception(Box::new(p))));
    assert!(handle.update_params(ParamUpdate::ResetFilters));
    assert_eq!(handle.recording().expect("recording").bookmark("after the update"), LogOutcome::Queued);
    wait_for(&|| handle.latest().perception.is_some_and(|p| p.params_generation == 2), 30);
    std::thread::sleep(Duration::from_millis(500));
    let outcome = handle.stop();
    let rec = outcome.recording.expect("recorded");
    assert_eq!(rec.error, None);
    assert_eq!(rec.stats.dropped_full, 0, "the queue never filled");
    let r = SessionReader::open(&path).expect("opens");
    for c in [Channel::DepthZ16, Channel::HandState, Channel::Emg, Channel::Command, Channel::Perception] {
        assert!(r.count(c) > 0, "{c:?}");
    }
    assert!(r.count(Channel::CameraInfo) >= 1);
    let changes: Vec<ParamChange> = r.json(Channel::ParamChange).expect("params");
    let names: Vec<&str> = changes.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, [PARAM_PERCEPTION, "trial", PARAM_PERCEPTION, PARAM_RESET_FILTERS]);
    assert_eq!(r.bookmarks().expect("bookmarks").len(), 1);
    let info = r.session_info().expect("info");
    assert_eq!(info.extra.get("scene").map(String::as_str), Some("phase1/03"));
    assert_eq!(info.extra.get("expected_grasp").map(String::as_str), Some("palmar"));
    let perception = r.perception().expect("perception");
    assert!(perception.iter().any(|p| p.params_generation == 2), "frames after the update were recorded");
    let report = replay(&r, &ReplayParams::Recorded).expect("replays");
    assert_eq!(report.frames, perception.len());
    assert_eq!(report.missing_updates, 0);
    assert_eq!(report.differences, 0, "differing frames {:?}", report.differing_frames);
}

#[test]
fn the_ring_keeps_the_last_seconds_and_saves_them() {
    let params = TrialParams::default();
    let scene = build_scene(SceneId::Phase1(3)).expect("scene");
    let backend = HandBackend::in_process(params.hand, params.emg, 1).expect("hand");
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let handle = Runtime::start(RuntimeConfig {
        scene,
        place: 1,
        seed: 1,
        params,
        backend,
        clock: Arc::clone(&clock),
        user: UserSource::Scripted,
        recording: Some(RecordingSink::ring(0.5)),
    })
    .expect("starts");
    std::thread::sleep(Duration::from_millis(1500));
    let path = tmp("ring.mcap");
    let job = handle.recording().expect("ring").save_ring(&path).expect("save starts");
    let saved = job.wait().expect("saved");
    let now = clock.now();
    drop(handle.stop());
    let (a, b) = saved.time_range.expect("something saved");
    assert!(b.secs_since(a) <= 0.5 + 1e-9, "span {}", b.secs_since(a));
    assert!(now.secs_since(a) < 1.4, "only the last seconds: from {} s before the save", now.secs_since(a));
    let r = SessionReader::open(&path).expect("opens");
    assert!(r.count(Channel::HandState) > 0);
    let report = replay(&r, &ReplayParams::Recorded).expect("a saved ring replays");
    assert_eq!(report.frames as u64, r.count(Channel::Perception));
}

fn dorsal(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_dorsal")).args(args).output().expect("dorsal runs")
}

#[test]
fn the_commands_record_replay_as_json_and_fit_a_recorded_frame() {
    let out = tmp("cli.mcap");
    let o = dorsal(&["record", "--source", "sim", "--scene", "phase1/03", "--seconds", "2", "--out", out.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(summary["dropped_full"], 0);
    assert!(summary["messages"]["/dorsal/depth/z16"].as_u64().is_some_and(|n| n > 0), "{summary}");
    assert!(summary["mb_per_minute"].as_f64().is_some_and(|m| m > 0.0));
    let o = dorsal(&["replay", out.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(r["differences"], 0, "{}", r["differing_frames"]);
    assert_eq!(r["differing_frames"], serde_json::json!([]));
    let frames = r["frames"].as_u64().expect("frames");
    let reader = SessionReader::open(&out).expect("opens");
    assert_eq!(frames, reader.count(Channel::Perception));
    // What-if from the command line: a partial parameter file.
    let p = tmp("offset.json");
    std::fs::write(&p, r#"{"decision": {"size_offset_mm": 1.0}}"#).expect("write");
    let o = dorsal(&["replay", out.to_str().expect("utf-8"), "--params", p.to_str().expect("utf-8"), "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    let decided = reader.count(Channel::DecisionRaw);
    assert_eq!(r["differences"].as_u64(), Some(decided));
    // `dorsal fit` on a recorded frame, and an out-of-range frame named in the error.
    let sample = sample("phase1_03.mcap");
    let o = dorsal(&["fit", sample.to_str().expect("utf-8"), "--frame", "60", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = dorsal(&["fit", sample.to_str().expect("utf-8"), "--frame", "100000"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("phase1_03.mcap") && err.contains("frame 100000"), "{err}");
}
