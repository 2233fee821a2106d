//! Shared by the experiment tests: a fresh folder holding a protocol file, and the check that
//! every trial recording named in a trial table opens intact and replays with zero differences.

/// An empty folder `dorsal-experiment-<tag>-<pid>` in the temp dir holding `p.json` with
/// `protocol_json`; returns the folder and the protocol's path.
pub fn protocol_dir(tag: &str, protocol_json: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("dorsal-experiment-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("the temp folder");
    let protocol = dir.join("p.json");
    std::fs::write(&protocol, protocol_json).expect("the protocol file");
    (dir, protocol)
}

/// Each recording named in the table opens intact and replays with zero differences.
pub fn check_recordings(out: &std::path::Path, trials: &[dorsal_core::stats::TrialRecord]) {
    use dorsal_app::session::replay::{ReplayParams, replay};
    use dorsal_drivers::recording::{Channel, SessionReader};
    for t in trials {
        let name = t.recording.as_deref().expect("every trial names its recording");
        assert_eq!(name, format!("recordings/trial-{}-p{}-b{}-t{}.mcap", t.subject, t.phase, t.block, t.trial));
        let r = SessionReader::open(out.join(name)).expect("the recording opens");
        assert!(r.is_intact(), "{name}");
        assert!(r.count(Channel::HandState) > 300, "{name}: hand states at 100 Hz");
        let report = replay(&r, &ReplayParams::Recorded).expect("replays");
        assert!(report.frames > 10, "{name}: {} frames", report.frames);
        assert_eq!(report.differences, 0, "{name}: {:?}", report.differing_frames);
        assert!(report.missing_frames.is_empty(), "{name}: nothing lost");
    }
}
