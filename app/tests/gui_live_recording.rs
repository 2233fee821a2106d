//! Recording from the live workbench, headless on lavapipe with the real loop: the Source panel
//! lists the recordings folder and opens a recording, which replaces the live backend by the
//! playback backend (timeline shown) until "Close recording" comes back to the simulator; key B
//! saves the ring buffer's last seconds to a new file that reads back with depth frames and hand
//! states; "Record session" writes a whole session file.
//!
//! Waits poll for a state with generous limits (a loaded 2-core machine); nothing asserts a time.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use dorsal_app::gui::DorsalApp;
use dorsal_app::experiment::session::SessionState;
use dorsal_app::gui::live::{LiveBackend, LiveSettings};
use dorsal_drivers::recording::{Channel, SessionReader};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

/// Longest wait for a state of the loop or the writer.
const WAIT: Duration = Duration::from_secs(90);
/// Pause between GUI frames while waiting.
const STEP_PAUSE: Duration = Duration::from_millis(30);

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dorsal-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn harness(dir: &Path) -> Harness<'static, DorsalApp> {
    let mut settings = LiveSettings::default();
    settings.recording.dir = dir.to_path_buf();
    Harness::builder().with_size(egui::vec2(1280.0, 1000.0)).wgpu().build_eframe(move |cc| {
        DorsalApp::new(cc, Box::new(LiveBackend::new(Some(cc.egui_ctx.clone()), settings)))
    })
}

fn live<'a>(h: &'a mut Harness<'static, DorsalApp>) -> Option<&'a mut LiveBackend> {
    h.state_mut().backend_mut().as_any_mut().and_then(|a| a.downcast_mut::<LiveBackend>())
}

fn wait_for(h: &mut Harness<'static, DorsalApp>, what: &str, mut pred: impl FnMut(&mut Harness<'static, DorsalApp>) -> bool) {
    let deadline = Instant::now() + WAIT;
    loop {
        h.run_steps(1);
        if pred(h) {
            return;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}; status: {}", h.state().backend().status());
        std::thread::sleep(STEP_PAUSE);
    }
}

fn mcaps(dir: &Path, prefix: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("dir")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(prefix)))
        .collect();
    v.sort();
    v
}

#[test]
fn a_listed_recording_opens_as_the_source_and_closing_it_comes_back_to_the_simulator() {
    let dir = temp_dir("open-recording");
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("../recordings/phase1_03.mcap");
    std::fs::copy(&sample, dir.join("phase1_03.mcap")).expect("copy the sample session");
    let mut h = harness(&dir);
    h.run_steps(2);
    h.get_by_label("phase1_03.mcap");
    assert!(!h.state().backend().has_timeline(), "the simulator has no timeline");
    h.get_by_label("Open").click();
    wait_for(&mut h, "the playback backend", |h| h.state().backend().has_timeline());
    assert!(live(&mut h).is_none(), "the live backend was replaced");
    assert!(h.state().backend().status().contains("phase1_03.mcap"), "{}", h.state().backend().status());
    h.get_by_label("Close recording (back to the simulator)").click();
    wait_for(&mut h, "the simulator again", |h| live(h).is_some());
    assert!(!h.state().backend().has_timeline());
    let b = live(&mut h).expect("live");
    assert_eq!(b.running().map(|r| r.scene.to_string()), Some("phase1/01".to_owned()));
    drop(h);
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn key_b_saves_the_ring_and_record_session_writes_a_file() {
    let dir = temp_dir("ring-save");
    let mut h = harness(&dir);
    wait_for(&mut h, "a perception result", |h| {
        live(h).is_some_and(|b| b.snapshot().perception.is_some())
    });
    h.key_press(egui::Key::B);
    wait_for(&mut h, "the ring save", |h| live(h).and_then(|b| b.notice()).is_some_and(|n| n.starts_with("saved")));
    let rings = mcaps(&dir, "ring-");
    assert_eq!(rings.len(), 1, "one ring file in {}", dir.display());
    let r = SessionReader::open(&rings[0]).expect("the saved ring opens");
    assert!(r.is_intact());
    assert!(r.count(Channel::DepthZ16) > 0, "depth frames saved");
    assert!(r.count(Channel::HandState) > 0, "hand states saved");

    h.get_by_label("Record session").click();
    h.run_steps(1);
    let file = live(&mut h).and_then(|b| b.recording_file().map(Path::to_path_buf)).expect("recording to a file");
    wait_for(&mut h, "frames in the session file", |h| {
        live(h).and_then(|b| b.handle()).and_then(|x| x.recording()).is_some_and(|r| r.stats().written > 200)
    });
    h.get_by_label("Stop recording").click();
    h.run_steps(1);
    assert!(live(&mut h).is_some_and(|b| b.recording_file().is_none()));
    let r = SessionReader::open(&file).expect("the session file opens");
    assert!(r.is_intact(), "finished cleanly");
    assert!(r.count(Channel::DepthZ16) > 0);
    assert_eq!(mcaps(&dir, "session-"), vec![file]);
    drop(h);
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn the_trial_runner_records_each_trial_into_the_table_with_its_recording() {
    let dir = temp_dir("trial-runner");
    let mut settings = LiveSettings::default();
    settings.recording.dir = dir.clone();
    settings.trials.table = dir.join("trials.csv");
    settings.trials.subject = "S07".into();
    let mut h = Harness::builder().with_size(egui::vec2(1280.0, 2400.0)).wgpu().build_eframe(move |cc| {
        DorsalApp::new(cc, Box::new(LiveBackend::new(Some(cc.egui_ctx.clone()), settings)))
    });
    wait_for(&mut h, "a perception result", |h| live(h).is_some_and(|b| b.snapshot().perception.is_some()));
    h.get_by_label("Begin session").click();
    h.run_steps(2);
    assert!(live(&mut h).is_some_and(|b| b.trial_runner().is_some()), "{}", h.state().backend().status());
    h.get_by_label("Subject S07");
    h.get_by_label("Target 01");
    h.get_by_label("Start (Space)");
    h.key_press(egui::Key::Space);
    h.run_steps(2);
    let state = live(&mut h).and_then(|b| b.trial_runner()).map(|t| (t.session.state(), t.session.rows().len()));
    assert!(matches!(state, Some((SessionState::Running { .. }, 0))), "{state:?}");
    h.key_press(egui::Key::X);
    h.run_steps(2);
    let rows = live(&mut h).and_then(|b| b.trial_runner()).map(|t| (t.session.rows().len(), t.unwritten.len(), t.written));
    assert_eq!(rows.map(|r| r.0), Some(1), "{rows:?} {}", h.state().backend().status());
    wait_for(&mut h, "the row in the table", |h| {
        live(h).and_then(|b| b.trial_runner()).is_some_and(|t| t.written == 1)
    });
    let rows = dorsal_drivers::trials::read_trials(dir.join("trials.csv")).expect("the table reads back");
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert_eq!((r.subject.as_str(), r.phase, r.block, r.trial, r.object.number()), ("S07", 1, 1, 1, 1));
    assert!(!r.success);
    let file = PathBuf::from(r.recording.clone().expect("the trial's recording"));
    assert!(file.file_name().is_some_and(|n| n.to_string_lossy().starts_with("trial-S07-p1-b1-t1-")), "{}", file.display());
    wait_for(&mut h, "the trial's ring save", |h| live(h).and_then(|b| b.notice()).is_some_and(|n| n.starts_with("saved")));
    let rec = SessionReader::open(&file).expect("the trial's recording opens");
    let (t0, t1) = rec.time_range().expect("messages");
    assert!(t0.as_secs() <= r.t_end_s + 1e-3 && r.t_start_s <= t1.as_secs() + 1e-3, "the row's range lies in the file");
    // The next planned trial is object 02: the simulator follows it.
    h.get_by_label("Target 02");
    wait_for(&mut h, "the scene of object 02", |h| {
        live(h).and_then(|b| b.running().map(|r| r.scene.to_string())).as_deref() == Some("phase1/02")
    });
    drop(h);
    std::fs::remove_dir_all(&dir).expect("clean up");
}
