//! Shared by the viewport tests: an app that is just the viewport filling the window, and its
//! wgpu harness.

use dorsal_app::gui::viewport::{Viewport, ViewportScene, ViewportState};
use egui_kittest::Harness;

/// Just the viewport filling the window.
pub struct ViewportOnly {
    pub viewport: Viewport,
    pub scene: ViewportScene,
}

impl eframe::App for ViewportOnly {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        egui::CentralPanel::no_frame().show(ui, |ui| {
            self.viewport.ui(ui, &self.scene);
        });
    }
}

/// A wgpu harness of `size` showing `scene` in a viewport that starts from `state`.
pub fn viewport_harness(size: egui::Vec2, state: ViewportState, scene: ViewportScene) -> Harness<'static, ViewportOnly> {
    Harness::builder().with_size(size).wgpu().build_eframe(move |cc| ViewportOnly {
        viewport: Viewport::new(cc.wgpu_render_state.as_ref(), state),
        scene,
    })
}
