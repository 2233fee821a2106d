//! The shell, headless (no renderer): widgets are found by label, STOP reaches the backend,
//! view switching and the measure toggle change state, keys reach the backend.

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

use dorsal_app::gui::viewport::{ScenePoint, ViewMode, ViewportScene};
use dorsal_app::gui::{AppState, Backend, DemoBackend, DemoParams, DorsalApp, PanelId, Repaint};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

#[derive(Default)]
struct Calls {
    stops: AtomicU32,
    updates: AtomicU32,
    keys: Mutex<Vec<(egui::Key, bool)>>,
    /// Set: the next update asks the shell to swap to a backend with a timeline.
    replace: std::sync::atomic::AtomicBool,
}

struct TestBackend {
    calls: Arc<Calls>,
    scene: ViewportScene,
}

impl Backend for TestBackend {
    fn update(&mut self, _ctx: &egui::Context) -> Repaint {
        self.calls.updates.fetch_add(1, Ordering::SeqCst);
        Repaint::OnInput
    }
    fn scene(&self) -> &ViewportScene {
        &self.scene
    }
    fn panels(&self) -> Vec<PanelId> {
        vec![PanelId::Perception, PanelId::Emg]
    }
    fn panel_ui(&mut self, ui: &mut egui::Ui, panel: PanelId) {
        ui.label(format!("contents of {}", panel.title()));
    }
    fn stop(&mut self) {
        self.calls.stops.fetch_add(1, Ordering::SeqCst);
    }
    fn on_key(&mut self, key: egui::Key, pressed: bool, _modifiers: egui::Modifiers) {
        if let Ok(mut keys) = self.calls.keys.lock() {
            keys.push((key, pressed));
        }
    }
    fn status(&self) -> String {
        "test backend".to_owned()
    }
    fn take_replacement(&mut self) -> Option<Box<dyn Backend>> {
        if self.calls.replace.swap(false, Ordering::SeqCst) {
            Some(Box::new(TimelineBackend { scene: self.scene.clone() }))
        } else {
            None
        }
    }
}

/// A backend that draws a timeline strip.
struct TimelineBackend {
    scene: ViewportScene,
}

impl Backend for TimelineBackend {
    fn update(&mut self, _ctx: &egui::Context) -> Repaint {
        Repaint::OnInput
    }
    fn scene(&self) -> &ViewportScene {
        &self.scene
    }
    fn panels(&self) -> Vec<PanelId> {
        vec![PanelId::Source]
    }
    fn panel_ui(&mut self, ui: &mut egui::Ui, _panel: PanelId) {
        ui.label("playback source");
    }
    fn stop(&mut self) {}
    fn has_timeline(&self) -> bool {
        true
    }
    fn timeline_ui(&mut self, ui: &mut egui::Ui) {
        ui.label("timeline strip");
    }
}

fn test_harness() -> (Harness<'static, DorsalApp>, Arc<Calls>) {
    let calls = Arc::new(Calls::default());
    let scene = ViewportScene {
        generation: 1,
        points: vec![ScenePoint { position_m: [0.0, 0.0, 0.8], color: [255, 0, 0, 255] }],
        ..Default::default()
    };
    let backend = TestBackend { calls: calls.clone(), scene };
    let harness = Harness::builder()
        .with_size(egui::vec2(1100.0, 700.0))
        .build_eframe(move |cc| DorsalApp::new(cc, Box::new(backend)));
    (harness, calls)
}

#[test]
fn a_backend_can_hand_over_to_another_with_a_timeline() {
    let (mut harness, calls) = test_harness();
    harness.run();
    assert!(harness.query_by_label("timeline strip").is_none());
    assert!(harness.query_by_label("contents of Perception").is_some());
    calls.replace.store(true, Ordering::SeqCst);
    harness.run();
    harness.get_by_label("timeline strip");
    harness.get_by_label("playback source");
    assert!(harness.query_by_label("contents of Perception").is_none());
}

#[test]
fn the_demo_window_builds_and_shows_its_widgets() {
    let mut harness = Harness::builder().with_size(egui::vec2(1100.0, 700.0)).build_eframe(|cc| {
        DorsalApp::new(cc, Box::new(DemoBackend::new(DemoParams { point_count: 2000, ..Default::default() })))
    });
    harness.run();
    harness.get_by_label("STOP");
    harness.get_by_label("Measure");
    harness.get_by_label("View mode");
    harness.get_by_label("Source");
    harness.get_by_label("Hand");
    harness.get_by_label("3D viewport");
    // No wgpu here: the viewport paints a notice instead of the 3D picture.
    assert!(!harness.state().viewport.has_renderer());
}

#[test]
fn stop_calls_the_backend() {
    let (mut harness, calls) = test_harness();
    harness.run();
    assert!(calls.updates.load(Ordering::SeqCst) > 0);
    assert_eq!(calls.stops.load(Ordering::SeqCst), 0);
    harness.get_by_label("STOP").click();
    harness.run();
    assert_eq!(calls.stops.load(Ordering::SeqCst), 1);
}

#[test]
fn the_backend_fills_its_panels_on_both_sides() {
    let (mut harness, _) = test_harness();
    harness.run();
    harness.get_by_label("Perception");
    harness.get_by_label("contents of Perception");
    harness.get_by_label("contents of EMG");
    harness.get_by_label("test backend");
    assert!(harness.query_by_label("contents of Hand").is_none());
    // Collapsing a section hides its contents.
    harness.get_by_label("Perception").click();
    harness.run();
    assert!(harness.query_by_label("contents of Perception").is_none());
}

#[test]
fn switching_views_changes_state() {
    let (mut harness, _) = test_harness();
    harness.run();
    assert_eq!(harness.state().viewport.state.view_mode, ViewMode::Free);
    harness.get_by_label("View mode").click();
    harness.run();
    harness.get_by_label("Camera view").click();
    harness.run();
    assert_eq!(harness.state().viewport.state.view_mode, ViewMode::CameraView);
    // The persisted state follows.
    assert_eq!(harness.state().state.viewport.view_mode, ViewMode::CameraView);
    harness.get_by_label("View mode").click();
    harness.run();
    harness.get_by_label("Follow hand").click();
    harness.run();
    assert_eq!(harness.state().viewport.state.view_mode, ViewMode::FollowHand);
}

#[test]
fn the_measure_toggle_turns_the_tool_on_and_off() {
    let (mut harness, _) = test_harness();
    harness.run();
    assert!(!harness.state().viewport.measure.enabled);
    harness.get_by_label("Measure").click();
    harness.run();
    assert!(harness.state().viewport.measure.enabled);
    harness.get_by_label("Measure").click();
    harness.run();
    assert!(!harness.state().viewport.measure.enabled);
}

#[test]
fn keys_go_to_the_backend_even_after_clicking_buttons() {
    let (mut harness, calls) = test_harness();
    harness.run();
    // Clicking a button gives it focus; letter keys must still reach the backend.
    harness.get_by_label("Measure").click();
    harness.run();
    harness.key_press(egui::Key::E);
    harness.run();
    harness.key_press(egui::Key::F);
    harness.run();
    let keys = calls.keys.lock().unwrap().clone();
    assert!(keys.contains(&(egui::Key::E, true)) && keys.contains(&(egui::Key::E, false)), "{keys:?}");
    assert!(keys.contains(&(egui::Key::F, true)), "{keys:?}");
}

#[test]
fn app_state_round_trips_and_fills_missing_fields() {
    let mut state = AppState { show_left: false, ..Default::default() };
    state.viewport.view_mode = ViewMode::CameraView;
    state.viewport.point_size_px = 5.0;
    let json = serde_json::to_string(&state).unwrap();
    let back: AppState = serde_json::from_str(&json).unwrap();
    assert_eq!(back, state);
    let partial: AppState = serde_json::from_str(r#"{"show_right": false}"#).unwrap();
    assert!(!partial.show_right && partial.show_left);
    assert_eq!(partial.viewport, AppState::default().viewport);
}
