//! Playback in the GUI (issue 6), headless with kittest: a sample session opens in the shell
//! with its timeline; stepping, scrubbing (dragging the time slider), jumping to a flag, adding
//! and saving a bookmark, playing in a loop, and a what-if re-run work through the widgets.

use std::path::PathBuf;

use dorsal_app::gui::DorsalApp;
use dorsal_app::gui::PanelId;
use dorsal_app::gui::app::Backend;
use dorsal_app::gui::playback::{PlaybackBackend, PlaybackParams, open_recording, timeline};
use dorsal_app::session::flags::FlagKind;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

fn sample(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../recordings").join(name)
}

/// The backend's timeline and its side panels, drawn into one UI (the state is the backend).
fn harness(path: &std::path::Path) -> Harness<'static, PlaybackBackend> {
    let ctx = egui::Context::default();
    let backend = PlaybackBackend::open(path, &ctx, PlaybackParams::default()).expect("opens");
    Harness::builder().with_size(egui::vec2(1200.0, 900.0)).build_ui_state(
        |ui, b: &mut PlaybackBackend| {
            b.update(ui.ctx());
            let w = ui.available_width();
            ui.allocate_ui(egui::vec2(w, 260.0), |ui| timeline::timeline_ui(b, ui));
            egui::ScrollArea::vertical().show(ui, |ui| {
                for p in [PanelId::Source, PanelId::Perception, PanelId::Decision, PanelId::Experiment] {
                    b.panel_ui(ui, p);
                }
            });
        },
        backend,
    )
}

#[test]
fn the_shell_opens_a_recording_with_its_timeline() {
    let path = sample("phase1_03.mcap");
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .build_eframe(move |cc| DorsalApp::new(cc, open_recording(&path, &cc.egui_ctx).expect("opens")));
    harness.run();
    harness.get_by_label("Play");
    harness.get_by_label("Step >");
    harness.get_by_label("Add bookmark");
    harness.get_by_label("Re-run");
    assert!(harness.state().backend().has_timeline());
    assert!(!harness.state().backend().scene().points.is_empty(), "the first frame's cloud is shown");
    assert!(harness.state().backend().status().contains("phase1_03.mcap"));
}

#[test]
fn step_scrub_and_flags_move_the_cursor_to_frames() {
    let mut h = harness(&sample("phase1_03.mcap"));
    h.run();
    assert_eq!(h.state().frame_position(), Some(0));
    h.get_by_label("Step >").click();
    h.run();
    assert_eq!(h.state().frame_position(), Some(1));
    let t1 = h.state().cursor_secs();
    let f1 = &h.state().data().frames[1];
    assert!((t1 - h.state().data().secs(f1.timestamp)).abs() < 1e-9, "the cursor sits on the frame");
    h.get_by_label("< Step").click();
    h.run();
    assert_eq!(h.state().frame_position(), Some(0));
    // Scrub by dragging the time slider from its start to its middle.
    let rect = h.get_by_role(egui::accesskit::Role::Slider).rect();
    let (from, to) = (egui::pos2(rect.left() + 2.0, rect.center().y), rect.center());
    let button = |pos, pressed| egui::Event::PointerButton {
        pos,
        button: egui::PointerButton::Primary,
        pressed,
        modifiers: egui::Modifiers::NONE,
    };
    h.event(egui::Event::PointerMoved(from));
    h.event(button(from, true));
    h.step();
    for k in 1..=5 {
        h.event(egui::Event::PointerMoved(from + (to - from) * (k as f32 / 5.0)));
        h.step();
    }
    h.event(button(to, false));
    h.run();
    let dur = h.state().data().duration_secs();
    let mid = h.state().cursor_secs();
    assert!((0.3 * dur..=0.7 * dur).contains(&mid), "dragged to {mid} of {dur} s");
    let pos = h.state().frame_position().expect("a frame");
    assert!(pos > 1 && pos + 1 < h.state().data().frames.len(), "{pos}");
    assert!(h.state().data().secs(h.state().data().frames[pos].timestamp) <= mid);
    // A flag: the list shows it and clicking it jumps to its frame.
    let flag = h.state().flags().iter().find(|f| f.kind == FlagKind::ModelKindFlip).cloned().expect("a model flip");
    h.state_mut().seek(0.0);
    h.run();
    // The first model flip in the list is the first in time (the list is in time order).
    h.query_all_by_label_contains("model flip: ").next().expect("a model flip listed").click();
    h.run();
    let at = h.state().data().secs(flag.timestamp);
    assert!((h.state().cursor_secs() - at).abs() < 1e-6, "{} vs {at}", h.state().cursor_secs());
    let shown = &h.state().data().frames[h.state().frame_position().expect("frame")];
    assert_eq!(Some(shown.frame_index), flag.frame_index, "the flagged frame is shown");
    // Next-flag from the start reaches the first flag.
    h.state_mut().seek(0.0);
    h.run();
    h.get_by_label("Flag >|").click();
    h.run();
    let first = h.state().data().secs(h.state().flags()[0].timestamp);
    assert!((h.state().cursor_secs() - first).abs() < 1e-6);
}

#[test]
fn playing_advances_and_loops_within_the_range() {
    let mut h = harness(&sample("phase2_A.mcap"));
    h.run();
    h.state_mut().set_loop(true, 0.2, 0.4);
    h.state_mut().seek(0.35);
    h.state_mut().set_speed(4.0);
    h.run();
    h.get_by_label("Play").click();
    for _ in 0..30 {
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(h.state().is_playing());
    let s = h.state().cursor_secs();
    assert!((0.2..=0.4).contains(&s), "looped inside the range: {s}");
    h.get_by_label("Pause").click();
    h.run();
    assert!(!h.state().is_playing());
}

#[test]
fn a_bookmark_with_a_note_is_added_and_saved_into_the_file() {
    let dir = std::env::temp_dir().join(format!("dorsal-gui-playback-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("s.mcap");
    std::fs::copy(sample("phase2_A.mcap"), &path).expect("copy");
    let mut h = harness(&path);
    h.run();
    h.state_mut().seek(0.5);
    h.run();
    h.get_by_role(egui::accesskit::Role::TextInput).click();
    h.run();
    h.get_by_role(egui::accesskit::Role::TextInput).type_text("aim drifts");
    h.run();
    h.get_by_label("Add bookmark").click();
    h.run();
    assert_eq!(h.state().pending_bookmarks().len(), 1);
    assert_eq!(h.state().pending_bookmarks()[0].note, "aim drifts");
    h.get_by_label_contains("Save 1 bookmarks").click();
    h.run();
    assert!(h.state().pending_bookmarks().is_empty());
    assert_eq!(h.state().data().bookmarks.len(), 1, "reloaded from the file");
    let r = dorsal_drivers::recording::SessionReader::open(&path).expect("opens");
    let marks = r.bookmarks().expect("bookmarks");
    assert_eq!(marks.len(), 1);
    assert_eq!(marks[0].note, "aim drifts");
    assert!((h.state().data().secs(marks[0].timestamp) - 0.5).abs() < 1e-6);
}

#[test]
fn what_if_with_recorded_parameters_matches_and_an_edit_marks_frames() {
    let mut h = harness(&sample("phase2_A.mcap"));
    h.run();
    h.get_by_label("Re-run").click();
    h.run();
    let r = h.state_mut().wait_rerun().expect("a report").clone();
    assert_eq!(r.differences, 0, "recorded parameters reproduce the recording");
    assert!(r.frames > 50);
    h.state_mut().edited_params_mut().decision.size_offset_mm = 0.0;
    h.state_mut().rerun();
    let r = h.state_mut().wait_rerun().expect("a report").clone();
    assert!(r.differences > 0);
    let decided = r.comparisons.iter().filter(|c| c.recorded.raw.is_some()).count();
    assert_eq!(r.differences, decided);
    h.run();
    h.get_by_label_contains("Re-run differs on");
    // The side-by-side shows the re-run next to the recording for a differing frame.
    let c = r.comparisons.iter().find(|c| c.differs()).expect("a differing frame");
    let at = h.state().data().secs(c.timestamp);
    h.state_mut().seek(at);
    h.run();
    h.get_by_label_contains("differs:");
}

/// Writes `playback.png` (the window on a sample session at a flagged frame, after a what-if
/// re-run) into `$DORSAL_SCREENSHOTS` when it is set; rendered on wgpu (lavapipe here).
#[test]
fn screenshot() {
    let Some(dir) = std::env::var_os("DORSAL_SCREENSHOTS") else { return };
    let dir = PathBuf::from(dir);
    std::fs::create_dir_all(&dir).expect("screenshot folder");
    let path = sample("phase1_03.mcap");
    let mut h = Harness::builder().with_size(egui::vec2(1280.0, 800.0)).wgpu().build_eframe(move |cc| {
        let ctx = cc.egui_ctx.clone();
        let mut b = PlaybackBackend::open(&path, &ctx, PlaybackParams::default()).expect("opens");
        b.edited_params_mut().decision.size_offset_mm = 15.0;
        b.rerun();
        b.wait_rerun();
        if let Some(i) = b.flags().iter().position(|f| f.kind == FlagKind::GraspVoteFlip) {
            b.jump_to_flag(i);
        }
        DorsalApp::new(cc, Box::new(b))
    });
    h.run_steps(4);
    let img = h.render().expect("render");
    let first = img.get_pixel(0, 0);
    assert!(img.pixels().any(|p| p != first), "the window is drawn");
    let out = dir.join("playback.png");
    img.save(&out).unwrap_or_else(|e| panic!("cannot write {}: {e}", out.display()));
}
