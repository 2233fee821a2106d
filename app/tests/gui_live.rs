//! The live workbench on the real loop (threads in real time), headless on lavapipe: widgets are
//! found by label, a changed parameter reaches the perception thread, STOP and resume, the EMG
//! takeover by holding E, a scene switch, connect and disconnect over UDP against an in-process
//! hand-sim server, a snapshot of a live scene built in lockstep, and (with
//! `DORSAL_SCREENSHOTS=dir`) the README's screenshots.
//!
//! Waits are generous and poll for a state (a loaded 2-core machine runs the debug pipeline at a
//! few frames per second); nothing asserts a time.

use std::net::{Ipv4Addr, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

use dorsal_app::gui::live::scene::{OverlayInputs, SceneBuilder, framing_camera};
use dorsal_app::gui::live::{LinkKind, LiveBackend, LiveSettings, PointColoring};
use dorsal_app::gui::viewport::{OrbitCamera, ViewportScene, ViewportState};
use dorsal_app::gui::{Backend, DorsalApp, PanelId, PanelSide};
use dorsal_app::runtime::perception_thread::PerceptionStage;
use dorsal_app::runtime::trial::TrialParams;
use dorsal_app::runtime::world::World;
use dorsal_app::runtime::{CapturedFrame, UserSource};
use dorsal_core::control::Mode;
use dorsal_core::time::{ManualClock, Timestamp};
use dorsal_drivers::hand::{HandSimServer, HandSimServerConfig};
use dorsal_drivers::sim::{SceneId, build_scene};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use glam::Vec3;

mod viewport_only;

/// Longest wait for a state of the loop: the debug pipeline on a loaded 2-core machine takes
/// well under a second per frame; 90 s leaves room for a machine shared with several builds.
const WAIT: Duration = Duration::from_secs(90);
/// Pause between GUI frames while waiting.
const STEP_PAUSE: Duration = Duration::from_millis(30);

fn harness(size: egui::Vec2, settings: LiveSettings) -> Harness<'static, DorsalApp> {
    Harness::builder().with_size(size).wgpu().build_eframe(move |cc| {
        let backend = LiveBackend::new(Some(cc.egui_ctx.clone()), settings);
        DorsalApp::new(cc, Box::new(backend))
    })
}

fn live<'a>(h: &'a mut Harness<'static, DorsalApp>) -> &'a mut LiveBackend {
    h.state_mut()
        .backend_mut()
        .as_any_mut()
        .and_then(|a| a.downcast_mut::<LiveBackend>())
        .expect("the live backend")
}

/// Steps the GUI until `pred` holds or [`WAIT`] passes; panics with `what` on timeout.
fn wait_for(h: &mut Harness<'static, DorsalApp>, what: &str, mut pred: impl FnMut(&mut LiveBackend) -> bool) {
    let deadline = Instant::now() + WAIT;
    loop {
        h.run_steps(1);
        if pred(live(h)) {
            return;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}; status: {}", live(h).status());
        std::thread::sleep(STEP_PAUSE);
    }
}

fn mode(b: &LiveBackend) -> Option<Mode> {
    b.snapshot().control.map(|c| c.mode)
}

const WINDOW: egui::Vec2 = egui::vec2(1280.0, 800.0);

#[test]
fn starts_on_phase1_object_01_perceives_and_a_pipeline_slider_reaches_the_runtime() {
    let mut h = harness(WINDOW, LiveSettings::default());
    h.run_steps(2);
    assert_eq!(live(&mut h).running().map(|r| r.scene), Some(SceneId::Phase1(1)));
    for panel in PanelId::ALL {
        assert!(h.query_all_by_label(panel.title()).next().is_some(), "the {} panel is shown", panel.title());
    }
    wait_for(&mut h, "a fitted primitive of object 01", |b| {
        b.snapshot().perception.as_ref().is_some_and(|p| p.primitive.is_some())
    });
    assert!(live(&mut h).scene().points.len() > 10_000, "the whole frame is drawn");
    assert!(live(&mut h).status().contains("phase1/01"));
    let before = live(&mut h).settings.params.perception.pipeline.segmentation.voxel.leaf_m;
    h.query_all_by_label("voxel leaf mm").next().expect("the voxel slider").set_value_accesskit(3.0);
    h.run_steps(2);
    let sent = live(&mut h).running().map(|r| r.perception_sent.pipeline.segmentation.voxel.leaf_m);
    assert!((before - 0.002).abs() < 1e-6);
    assert!(sent.is_some_and(|v| (v - 0.003).abs() < 1e-6), "the new voxel size was queued: {sent:?}");
    wait_for(&mut h, "the perception thread applying the update", |b| {
        b.snapshot().perception.as_ref().is_some_and(|p| p.params_generation >= 1)
    });
    // The supervoxel cell (4 mm by default) is tuned the same way.
    h.query_all_by_label("supervoxel cell mm").next().expect("the cell slider").set_value_accesskit(2.0);
    h.run_steps(2);
    let sent = live(&mut h).running().map(|r| r.perception_sent.pipeline.segmentation.vccs_voxel_m);
    assert!(sent.is_some_and(|v| (v - 0.002).abs() < 1e-6), "the new cell size was queued: {sent:?}");
}

#[test]
fn stop_always_works_resume_releases_and_holding_e_takes_over() {
    let mut h = harness(WINDOW, LiveSettings::default());
    wait_for(&mut h, "the first control tick", |b| mode(b).is_some());
    h.get_by_label("STOP").click();
    h.run_steps(1);
    assert!(live(&mut h).is_stopped());
    wait_for(&mut h, "mode stopped", |b| mode(b) == Some(Mode::Stopped));
    h.get_by_label("Resume").click();
    h.run_steps(1);
    assert!(!live(&mut h).is_stopped());
    wait_for(&mut h, "leaving the stopped mode", |b| mode(b).is_some_and(|m| m != Mode::Stopped));
    h.key_down(egui::Key::E);
    wait_for(&mut h, "the EMG takeover", |b| mode(b).is_some_and(Mode::is_volitional));
    h.key_up(egui::Key::E);
    h.run_steps(1);
    assert!(live(&mut h).activation().extensor.abs() < 1e-6, "releasing E relaxes the extensor");
}

#[test]
fn the_scene_picker_restarts_the_loop_on_a_phase2_scene() {
    let mut h = harness(WINDOW, LiveSettings::default());
    wait_for(&mut h, "the first frame", |b| b.snapshot().world.is_some_and(|w| w.frames > 0));
    h.get_by_label("Scene").click();
    h.run_steps(2);
    h.get_by_label_contains("phase2/A").click_accesskit();
    h.run_steps(2);
    assert_eq!(live(&mut h).running().map(|r| r.scene), Some(SceneId::Phase2('A')));
    wait_for(&mut h, "frames of the new scene", |b| b.snapshot().world.is_some_and(|w| w.frames > 0));
    h.get_by_label("Target");
}

fn free_port() -> u16 {
    UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).and_then(|s| s.local_addr()).map(|a| a.port()).expect("a free port")
}

#[test]
fn connect_and_disconnect_the_udp_bridge() {
    let (state_port, command_port, sim_port) = (free_port(), free_port(), free_port());
    let server = HandSimServer::start(HandSimServerConfig {
        state_port,
        command_port,
        sim_port: Some(sim_port),
        ..HandSimServerConfig::default()
    })
    .expect("hand-sim server");
    let mut settings = LiveSettings::default();
    settings.udp.state_port = state_port;
    settings.udp.command_port = server.command_port();
    settings.udp.sim_port = sim_port;
    let mut h = harness(WINDOW, settings);
    wait_for(&mut h, "the simulated link", |b| b.snapshot().control.is_some_and(|c| c.link.link_up));
    h.get_by_label("UDP bridge").click();
    h.run_steps(1);
    h.get_by_label("Connect").click();
    h.run_steps(1);
    assert_eq!(live(&mut h).running().map(|r| r.link), Some(LinkKind::UdpBridge), "{:?}", live(&mut h).error());
    wait_for(&mut h, "states over UDP", |b| {
        b.snapshot().control.is_some_and(|c| c.link.link_up && c.link.packets_received > 10)
    });
    h.get_by_label("Disconnect").click();
    h.run_steps(1);
    assert_eq!(live(&mut h).running().map(|r| r.link), Some(LinkKind::Simulated));
    assert_eq!(live(&mut h).settings.link, LinkKind::Simulated);
    wait_for(&mut h, "the simulated link again", |b| b.snapshot().control.is_some_and(|c| c.link.link_up));
    drop(server);
}

#[test]
fn the_scripted_approach_runs_and_hands_back_to_the_keyboard() {
    let mut h = harness(WINDOW, LiveSettings::default());
    h.run_steps(1);
    h.get_by_label("Run scripted approach").click_accesskit();
    h.run_steps(1);
    assert_eq!(live(&mut h).running().map(|r| r.user), Some(UserSource::Scripted));
    wait_for(&mut h, "the scripted user moving", |b| b.snapshot().world.is_some_and(|w| w.user_phase.is_some()));
    h.get_by_label("Back to the keyboard").click_accesskit();
    h.run_steps(1);
    assert_eq!(live(&mut h).running().map(|r| r.user), Some(UserSource::External));
}

#[test]
fn keys_move_the_virtual_hand() {
    let mut h = harness(WINDOW, LiveSettings::default());
    h.run_steps(1);
    let start = live(&mut h).pose();
    h.key_down(egui::Key::W);
    for _ in 0..5 {
        std::thread::sleep(STEP_PAUSE);
        h.run_steps(1);
    }
    h.key_up(egui::Key::W);
    h.run_steps(1);
    let moved = live(&mut h).pose();
    let forward = start.rotation * Vec3::Z;
    let d = (moved.translation_m - start.translation_m).dot(forward);
    assert!(d > 0.0, "moved {d} m along the forearm");
    h.key_press(egui::Key::H);
    h.run_steps(1);
    assert_eq!(live(&mut h).pose(), start, "H goes back to the approach pose");
    // The view frames the hand and its target on start, and "Reset view" comes back to it.
    let home = live(&mut h).scene().home_camera.expect("a home view");
    assert_eq!(h.state().viewport.state.camera, home);
    h.state_mut().viewport.state.camera.yaw_rad += 1.0;
    h.get_by_label("Reset view").click();
    h.run_steps(2);
    assert_eq!(h.state().viewport.state.camera, home);
}

/// A drag with a button held and ctrl down, from `from` by `by` points, in small steps.
fn ctrl_drag(h: &mut Harness<'static, DorsalApp>, button: egui::PointerButton, from: egui::Pos2, by: egui::Vec2) {
    let press = |pos, pressed| egui::Event::PointerButton { pos, button, pressed, modifiers: egui::Modifiers::COMMAND };
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::COMMAND));
    h.hover_at(from);
    h.run_steps(1);
    h.event(press(from, true));
    h.run_steps(1);
    for k in 1..=8 {
        h.hover_at(from + by * (k as f32 / 8.0));
        h.run_steps(1);
    }
    h.event(press(from + by, false));
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    h.run_steps(1);
}

#[test]
fn ctrl_dragging_in_the_viewport_moves_and_turns_the_hand() {
    let mut h = harness(WINDOW, LiveSettings::default());
    h.run_steps(2);
    let start = live(&mut h).pose();
    let camera = h.state().viewport.state.camera;
    let centre = egui::pos2(WINDOW.x / 2.0, WINDOW.y / 2.0);
    ctrl_drag(&mut h, egui::PointerButton::Primary, centre, egui::vec2(60.0, 0.0));
    let moved = live(&mut h).pose();
    assert_eq!(h.state().viewport.state.camera, camera, "ctrl + drag moves the hand, not the view");
    assert_eq!(moved.rotation, start.rotation);
    let shift = moved.translation_m - start.translation_m;
    assert!(shift.length() > 0.005, "moved {shift} m");
    // In the plane through the hand facing the eye: across the view, not towards it. Each
    // frame's step faces the eye from where the hand then was, so the sum bends a little; taken
    // against the direction to the path's middle the bend cancels to first order. (Against the
    // start the test failed under load: steps of uneven size, 7.7 % along the view.)
    let hand = live(&mut h).scene().world_from_hand.expect("the hand in the scene").translation_m;
    let towards = (hand - 0.5 * shift - camera.eye()).normalize();
    assert!(shift.dot(towards).abs() < 0.05 * shift.length(), "{shift} against {towards}");
    ctrl_drag(&mut h, egui::PointerButton::Secondary, centre, egui::vec2(0.0, 40.0));
    let turned = live(&mut h).pose();
    assert_eq!(turned.translation_m, moved.translation_m, "turning keeps the hand's origin");
    let angle = turned.rotation.angle_between(moved.rotation);
    assert!(angle > 0.05, "turned {angle} rad");
    assert_eq!(h.state().viewport.state.camera, camera);
    // Ctrl + wheel still zooms the view (only a ctrl drag belongs to the hand).
    h.hover_at(centre);
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::COMMAND));
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: egui::vec2(0.0, 50.0),
        modifiers: egui::Modifiers::COMMAND,
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Unknown,
    });
    h.run_steps(30);
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    h.run_steps(1);
    let zoomed = h.state().viewport.state.camera;
    assert!((zoomed.distance_m - camera.distance_m).abs() > 1e-4, "{} vs {}", zoomed.distance_m, camera.distance_m);
    assert_eq!(live(&mut h).pose(), turned, "the wheel does not move the hand");
}

/// A live scene of Phase I object 03 made in lockstep (one rendered frame, one perception
/// result): deterministic, so it can be a snapshot.
fn lockstep_scene(id: SceneId) -> (ViewportScene, OrbitCamera) {
    let params = TrialParams::default();
    let scene = build_scene(id).expect("scene");
    let mut world = World::new(scene.clone(), 1, params.world, 5, 0.0).expect("world");
    let pose = world.path().pose_at(1.0, 0.0);
    world.set_hand(pose.world_from_socket, pose.wrist_rad);
    let frame = world.render(0, Timestamp::from_ns(0), pose.wrist_rad);
    let mut stage = PerceptionStage::new(params.perception.clone());
    let clock = ManualClock::new(Timestamp::from_ns(0));
    let out = stage.process(&frame, &clock);
    assert!(out.primitive.is_some(), "lockstep perception fits object 03");
    let captured = Arc::new(CapturedFrame { world_from_camera: world.world_from_camera(), frame });
    let mut builder = SceneBuilder::default();
    let overlay = OverlayInputs {
        world_from_socket: pose.world_from_socket,
        hand: None,
        crop: params.perception.pipeline.segmentation.crop,
        table: scene.table,
    };
    let out = Arc::new(out);
    assert!(builder.update(Some(Arc::clone(&captured)), Some(Arc::clone(&out)), PointColoring::Segment, overlay));
    let (g, o) = (builder.scene().generation, builder.scene().overlay_generation);
    // The same outputs again: nothing is rebuilt, the viewport re-uploads nothing.
    assert!(!builder.update(Some(Arc::clone(&captured)), Some(Arc::clone(&out)), PointColoring::Segment, overlay));
    assert_eq!((builder.scene().generation, builder.scene().overlay_generation), (g, o));
    (builder.scene().clone(), framing_camera(&pose.world_from_socket, world.aim_point_m()))
}

#[test]
fn live_scene_snapshot() {
    let (scene, camera) = lockstep_scene(SceneId::Phase1(3));
    assert!(scene.points.len() > 10_000);
    assert!(!scene.shapes.is_empty() && !scene.markers.is_empty());
    let state = ViewportState { camera, show_labels: false, ..Default::default() };
    let mut harness = viewport_only::viewport_harness(egui::vec2(640.0, 420.0), state, scene);
    harness.run();
    harness.snapshot("viewport_live_phase1_03");
}

fn save_png(img: &image::RgbaImage, dir: &std::path::Path, name: &str) {
    let path = dir.join(format!("{name}.png"));
    img.save(&path).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
    eprintln!("wrote {}", path.display());
}

/// Cuts the rows at the bottom that are all the colour of the bottom-left pixel (empty panel),
/// keeping a small margin.
fn trim_bottom(img: image::RgbaImage) -> image::RgbaImage {
    let bg = img.get_pixel(1, img.height().saturating_sub(1)).0;
    // A row is empty when at most a few pixels (panel borders, indent lines) differ.
    let blank = |y: u32| {
        (0..img.width())
            .filter(|&x| {
                let p = img.get_pixel(x, y).0;
                (0..3).any(|k| p[k].abs_diff(bg[k]) >= 8)
            })
            .count()
            <= 4
    };
    let mut last = img.height();
    while last > 1 && blank(last - 1) {
        last -= 1;
    }
    let keep = (last + 8).min(img.height());
    image::imageops::crop_imm(&img, 0, 0, img.width(), keep).to_image()
}

/// Waits for a frame with a fitted primitive and a hand state, then a few more frames.
fn settle(h: &mut Harness<'static, DorsalApp>) {
    wait_for(h, "a fitted primitive and the hand", |b| {
        b.snapshot().perception.as_ref().is_some_and(|p| p.primitive.is_some() && p.filtered.is_some())
            && b.snapshot().control.is_some_and(|c| c.hand.is_some())
    });
    // Let the hand pre-shape a little towards the decision.
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        h.run_steps(1);
        std::thread::sleep(STEP_PAUSE);
    }
    wait_for(h, "a fitted primitive in the newest frame", |b| {
        b.snapshot().perception.as_ref().is_some_and(|p| p.primitive.is_some())
    });
}

/// Prints the whole window's redraw rate with the camera orbiting (every frame a new 3D pass)
/// while the loop runs: wall time per `step` + `render` (which includes the GPU readback of a
/// headless harness). Prints only; asserts nothing about time.
fn redraw_rate(h: &mut Harness<'static, DorsalApp>, name: &str) {
    let frames = 30u32;
    let points = live(h).scene().points.len();
    let t = Instant::now();
    for _ in 0..frames {
        h.state_mut().viewport.state.camera.yaw_rad += 0.02;
        h.step();
        h.render().expect("render");
    }
    let ms = t.elapsed().as_secs_f64() * 1e3 / f64::from(frames);
    eprintln!("{name}: {points} points, 1280x800 window, camera orbiting: {ms:.0} ms per frame ({:.1} fps)", 1e3 / ms);
}

/// Regenerates `screenshots/` (run by tools/screenshots.sh with `DORSAL_SCREENSHOTS=dir`).
#[test]
fn screenshots() {
    let Some(dir) = std::env::var_os("DORSAL_SCREENSHOTS") else { return };
    let dir = std::path::PathBuf::from(dir);
    std::fs::create_dir_all(&dir).expect("screenshot folder");
    for (name, scene, place) in [("window_phase1_01", "phase1/01", 1u8), ("window_phase2_b", "phase2/B", 2)] {
        let settings = LiveSettings { scene: scene.into(), place, ..Default::default() };
        let mut h = harness(WINDOW, settings);
        settle(&mut h);
        h.run_steps(2);
        save_png(&h.render().expect("render"), &dir, name);
        redraw_rate(&mut h, name);
    }
    // Each panel: a tall window so every section is open and visible, cropped to the section.
    let mut h = harness(egui::vec2(1280.0, 2600.0), LiveSettings::default());
    settle(&mut h);
    // Take over with a held E (the EMG plot and the mode show it), then close a little with F.
    for (key, secs) in [(egui::Key::E, 1.0), (egui::Key::F, 0.6)] {
        h.key_down(key);
        let until = Instant::now() + Duration::from_secs_f64(secs);
        while Instant::now() < until {
            h.run_steps(1);
            std::thread::sleep(STEP_PAUSE);
        }
        h.key_up(key);
    }
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        h.run_steps(1);
        std::thread::sleep(STEP_PAUSE);
    }
    let img = h.render().expect("render");
    let ppp = img.width() as f32 / 1280.0;
    let viewport = h.get_by_label("3D viewport").rect();
    let titles: Vec<(PanelId, egui::Rect)> =
        PanelId::ALL
        .iter()
        .filter_map(|&p| h.query_all_by_label(p.title()).next().map(|n| (p, n.rect())))
        .collect();
    for (i, &(panel, rect)) in titles.iter().enumerate() {
        let next_top = titles[i + 1..]
            .iter()
            .find(|(p, r)| p.side() == panel.side() && r.top() > rect.top())
            .map_or(2560.0, |(_, r)| r.top());
        let (x0, x1) = match panel.side() {
            PanelSide::Left => (0.0, viewport.left()),
            PanelSide::Right => (viewport.right(), 1280.0),
        };
        let (x, y) = ((x0 * ppp) as u32, ((rect.top() - 4.0).max(0.0) * ppp) as u32);
        let (w, hgt) = (((x1 - x0) * ppp) as u32, ((next_top - rect.top()) * ppp) as u32);
        let crop = image::imageops::crop_imm(&img, x, y, w, hgt.min(img.height() - y)).to_image();
        let crop = trim_bottom(crop);
        save_png(&crop, &dir, &format!("panel_{}", panel.title().to_lowercase().replace(' ', "_")));
    }
}

#[test]
fn the_three_calibration_recordings_give_a_calibration_the_loop_restarts_with() {
    let mut h = harness(WINDOW, LiveSettings::default());
    wait_for(&mut h, "hand states", |b| b.snapshot().control.is_some_and(|c| c.hand.is_some()));
    for label in ["Record rest (3 s)", "Record max flexion (3 s)", "Record max extension (3 s)"] {
        h.get_by_label(label).click_accesskit();
        h.run_steps(1);
        assert!(live(&mut h).calibration.recording.is_some(), "{label} started");
        wait_for(&mut h, label, |b| b.calibration.recording.is_none());
    }
    assert!(live(&mut h).calibration.recorded.iter().all(Option::is_some), "{:?}", live(&mut h).calibration.error);
    let before = live(&mut h).running().map(|r| r.started);
    h.get_by_label("Apply calibration (restarts the loop)").click_accesskit();
    h.run_steps(1);
    let b = live(&mut h);
    let cal = b.calibration.applied.unwrap_or_else(|| panic!("applied: {:?}", b.calibration.error));
    for c in 0..2 {
        assert!(cal.max_counts[c] > cal.baseline_counts[c] + 100.0, "{cal:?}");
    }
    assert_ne!(b.running().map(|r| r.started), before, "the loop restarted with it");
}

/// eframe storage in memory.
#[derive(Default)]
struct MemoryStorage(std::collections::HashMap<String, String>);

impl eframe::Storage for MemoryStorage {
    fn get_string(&self, key: &str) -> Option<String> {
        self.0.get(key).cloned()
    }
    fn set_string(&mut self, key: &str, value: String) {
        self.0.insert(key.to_owned(), value);
    }
    fn remove_string(&mut self, key: &str) {
        self.0.remove(key);
    }
    fn flush(&mut self) {}
}

#[test]
fn settings_come_back_from_storage_and_load_from_json() {
    let settings = LiveSettings { scene: "phase1/04".into(), coloring: PointColoring::Depth, ..Default::default() };
    let mut backend = LiveBackend::new(None, settings.clone());
    let mut storage = MemoryStorage::default();
    Backend::save(&mut backend, &mut storage);
    drop(backend);
    let restored = LiveBackend::from_storage(None, Some(&storage));
    assert_eq!(restored.settings, settings);
    assert_eq!(restored.running().map(|r| r.scene), Some(SceneId::Phase1(4)));
    let mut restored = restored;
    let json = LiveSettings { scene: "phase2/C".into(), place: 3, ..Default::default() }.to_json().expect("json");
    restored.load_settings_json(&json).expect("loads");
    assert_eq!(restored.running().map(|r| (r.scene, r.place)), Some((SceneId::Phase2('C'), 3)));
    assert!(restored.load_settings_json("{ not json").is_err());
}
