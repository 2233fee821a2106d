//! The workbench shell: top bar with menus and the STOP button, collapsible side panels filled
//! by the backend, the 3D viewport in the middle, a status bar at the bottom.
//!
//! The shell knows nothing about cameras, perception or the hand: everything comes from a
//! [`Backend`] (the rest of the app implements it; [`super::demo::DemoBackend`] shows a
//! synthetic scene). The shell's own state is plain data ([`AppState`]) saved with eframe's
//! persistence.
//!
//! Keys: the shell binds no keys of its own. Every key event the UI does not need for text
//! entry goes to [`Backend::on_key`] (so E/F and the like stay free for EMG emulation).

use std::time::Duration;

use egui::{Color32, RichText};
use serde::{Deserialize, Serialize};

use super::viewport::{Viewport, ViewportScene, ViewportState, depth_inset_ui};

/// Key under which the shell's state is stored.
pub const STATE_KEY: &str = "dorsal_app_state";

/// The side panels' sections. A backend shows the ones it returns from [`Backend::panels`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum PanelId {
    /// Where data comes from: camera, simulator, recording (left).
    Source,
    /// Crop, voxels, segmentation, fitting (left).
    Perception,
    /// Target, grasp type, size and wrist references (left).
    Decision,
    /// Hand state and commands (right).
    Hand,
    /// Controller gains, takeover (right).
    Control,
    /// EMG channels and thresholds (right).
    Emg,
    /// Trials and timing (right).
    Experiment,
}

/// Which side panel a section lives in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PanelSide {
    /// The left panel.
    Left,
    /// The right panel.
    Right,
}

impl PanelId {
    /// All sections in display order.
    pub const ALL: [Self; 7] =
        [Self::Source, Self::Perception, Self::Decision, Self::Hand, Self::Control, Self::Emg, Self::Experiment];

    /// Section title.
    pub fn title(self) -> &'static str {
        match self {
            Self::Source => "Source",
            Self::Perception => "Perception",
            Self::Decision => "Decision",
            Self::Hand => "Hand",
            Self::Control => "Control",
            Self::Emg => "EMG",
            Self::Experiment => "Experiment",
        }
    }

    /// The side it is shown on.
    pub fn side(self) -> PanelSide {
        match self {
            Self::Source | Self::Perception | Self::Decision => PanelSide::Left,
            Self::Hand | Self::Control | Self::Emg | Self::Experiment => PanelSide::Right,
        }
    }
}

/// When the backend wants the next frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Repaint {
    /// Only on user input (nothing is changing by itself).
    #[default]
    OnInput,
    /// Data changed: draw again now.
    Now,
    /// Streaming or animating: draw again after this long.
    After(Duration),
}

/// A depth image the backend offers for the inset: row-major Z16 counts in millimetres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthImageRef<'a> {
    /// Width in pixels.
    pub width_px: usize,
    /// Height in pixels.
    pub height_px: usize,
    /// The counts (0 = no depth).
    pub z16: &'a [u16],
    /// The depth mapped to the far end of the colormap, millimetres.
    pub max_depth_mm: f32,
}

/// What the shell needs from the rest of the app.
pub trait Backend {
    /// Called first in every frame: poll devices and workers, advance simulations. Returns
    /// when the next frame is wanted. Backends fed by other threads should keep a clone of
    /// `ctx` and call `request_repaint` when new data arrives.
    fn update(&mut self, ctx: &egui::Context) -> Repaint;

    /// The 3D scene to draw.
    fn scene(&self) -> &ViewportScene;

    /// The depth image for the inset, if any.
    fn depth_image(&self) -> Option<DepthImageRef<'_>> {
        None
    }

    /// The panel sections this backend fills, in order.
    fn panels(&self) -> Vec<PanelId>;

    /// Draws one panel section's contents.
    fn panel_ui(&mut self, ui: &mut egui::Ui, panel: PanelId);

    /// The STOP button was pressed: stop the hand and any automatic control now.
    fn stop(&mut self);

    /// A drag of the hand in the viewport (ctrl + drag). The default ignores it.
    fn move_hand(&mut self, hand_move: super::viewport::HandMove) {
        let _ = hand_move;
    }

    /// A key was pressed or released while no text field had the keyboard.
    fn on_key(&mut self, key: egui::Key, pressed: bool, modifiers: egui::Modifiers) {
        let _ = (key, pressed, modifiers);
    }

    /// One line for the status bar.
    fn status(&self) -> String {
        String::new()
    }

    /// True when the backend draws a timeline strip under the viewport ([`Backend::timeline_ui`]).
    fn has_timeline(&self) -> bool {
        false
    }

    /// Draws the timeline strip under the viewport (recording playback: play, scrub, flags).
    fn timeline_ui(&mut self, ui: &mut egui::Ui) {
        let _ = ui;
    }

    /// A backend that should take this one's place (for example a recording opened from the
    /// Source panel, or the simulator again when playback is closed). The shell asks after
    /// every [`Backend::update`] and drops the old backend, which stops its threads.
    fn take_replacement(&mut self) -> Option<Box<dyn Backend>> {
        None
    }

    /// Adds the backend's entries at the top of the File menu (e.g. parameters save and load).
    fn file_menu_ui(&mut self, ui: &mut egui::Ui) {
        let _ = ui;
    }

    /// Adds the backend's lines to the Help window (e.g. its keys).
    fn help_ui(&mut self, ui: &mut egui::Ui) {
        let _ = ui;
    }

    /// Saves the backend's own settings with the shell's state (eframe persistence).
    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        let _ = storage;
    }

    /// A camera the viewport should move to now (e.g. framing a newly loaded scene); asked
    /// after every [`Backend::update`].
    fn take_view_request(&mut self) -> Option<super::viewport::OrbitCamera> {
        None
    }

    /// The backend as [`std::any::Any`], so that tests and tools can reach its concrete type.
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        None
    }
}

/// The shell's persisted state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AppState {
    /// Left panel shown.
    pub show_left: bool,
    /// Right panel shown.
    pub show_right: bool,
    /// Depth inset shown (when the backend has a depth image).
    pub show_depth_inset: bool,
    /// Viewport settings and camera.
    pub viewport: ViewportState,
}

impl Default for AppState {
    fn default() -> Self {
        Self { show_left: true, show_right: true, show_depth_inset: true, viewport: ViewportState::default() }
    }
}

/// Width constants of the shell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShellParams {
    /// Default side panel width, points. Default 260: room for a slider with its label.
    pub side_panel_px: f32,
    /// STOP button text size, points. Default 18 (larger than any other control).
    pub stop_text_px: f32,
    /// Depth inset width, points. Default 212: half the D435's 424-pixel depth width.
    pub depth_inset_px: f32,
    /// Default timeline strip height, points. Default 150: the transport row plus three
    /// stacked plots (hand, EMG, decision) sharing the time axis.
    pub timeline_px: f32,
}

impl Default for ShellParams {
    fn default() -> Self {
        Self { side_panel_px: 260.0, stop_text_px: 18.0, depth_inset_px: 212.0, timeline_px: 150.0 }
    }
}

/// The eframe app.
pub struct DorsalApp {
    /// Persisted state (the viewport's part is kept inside the viewport while running).
    pub state: AppState,
    /// Layout constants.
    pub params: ShellParams,
    /// The viewport.
    pub viewport: Viewport,
    backend: Box<dyn Backend>,
    show_about: bool,
}

impl std::fmt::Debug for DorsalApp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DorsalApp").field("state", &self.state).field("viewport", &self.viewport).finish_non_exhaustive()
    }
}

impl DorsalApp {
    /// Builds the app: restores the saved state and sets up the viewport on eframe's wgpu
    /// render state (if there is one).
    pub fn new(cc: &eframe::CreationContext<'_>, backend: Box<dyn Backend>) -> Self {
        let state: AppState = cc.storage.and_then(|s| eframe::get_value(s, STATE_KEY)).unwrap_or_default();
        let viewport = Viewport::new(cc.wgpu_render_state.as_ref(), state.viewport);
        Self { state, params: ShellParams::default(), viewport, backend, show_about: false }
    }

    /// The backend.
    pub fn backend(&self) -> &dyn Backend {
        self.backend.as_ref()
    }

    /// The backend, mutably.
    pub fn backend_mut(&mut self) -> &mut dyn Backend {
        self.backend.as_mut()
    }

    fn forward_keys(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let keys: Vec<(egui::Key, bool, egui::Modifiers)> = ctx.input(|i| {
            i.events
                .iter()
                .filter_map(|e| match e {
                    egui::Event::Key { key, pressed, repeat: false, modifiers, .. } => Some((*key, *pressed, *modifiers)),
                    _ => None,
                })
                .collect()
        });
        for (key, pressed, modifiers) in keys {
            self.backend.on_key(key, pressed, modifiers);
        }
    }

    fn top_bar_ui(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                self.backend.file_menu_ui(ui);
                if ui.button("Quit").clicked() {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut self.state.show_left, "Left panel");
                ui.checkbox(&mut self.state.show_right, "Right panel");
                ui.checkbox(&mut self.state.show_depth_inset, "Depth inset");
                ui.checkbox(&mut self.viewport.state.show_labels, "Frame labels");
                ui.checkbox(&mut self.viewport.state.show_axes, "Axis triad");
                ui.checkbox(&mut self.viewport.state.round_points, "Round points");
            });
            ui.menu_button("Help", |ui| {
                if ui.button("Mouse and keys").clicked() {
                    self.show_about = true;
                }
            });
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                let stop = egui::Button::new(
                    RichText::new("STOP").strong().size(self.params.stop_text_px).color(Color32::WHITE),
                )
                .fill(Color32::from_rgb(200, 30, 30));
                if ui.add(stop).on_hover_text("Stop the hand and automatic control").clicked() {
                    self.backend.stop();
                }
            });
        });
    }

    fn side_ui(&mut self, ui: &mut egui::Ui, side: PanelSide) {
        let panels: Vec<PanelId> = self.backend.panels().into_iter().filter(|p| p.side() == side).collect();
        egui::ScrollArea::vertical().show(ui, |ui| {
            if panels.is_empty() {
                ui.weak("Nothing here yet.");
            }
            for panel in panels {
                egui::CollapsingHeader::new(panel.title()).default_open(true).show(ui, |ui| {
                    self.backend.panel_ui(ui, panel);
                });
            }
        });
    }

    fn status_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let status = self.backend.status();
            ui.label(if status.is_empty() { "Ready".to_owned() } else { status });
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                let scene = self.backend.scene();
                ui.label(format!("{} points", scene.points.len()));
                ui.separator();
                ui.label(self.viewport.state.view_mode.label());
                if let Some(h) = self.viewport.hovered() {
                    ui.separator();
                    let mm = h.pick.position_m * 1e3;
                    ui.label(format!("{:.1}, {:.1}, {:.1} mm", mm.x, mm.y, mm.z));
                }
            });
        });
    }

    fn about_ui(&mut self, ctx: &egui::Context) {
        let backend = &mut self.backend;
        egui::Window::new("Mouse and keys").open(&mut self.show_about).resizable(false).show(ctx, |ui| {
            ui.strong("Viewport");
            ui.label("Left drag: orbit. Right or middle drag, or Shift + left drag: pan.");
            ui.label("Wheel: zoom. Double click: look at the point under the cursor.");
            ui.label("Measure: click two points; the distance is shown in millimetres.");
            ui.label("Other keys go to the app (for example E and F for EMG emulation).");
            backend.help_ui(ui);
        });
    }

    /// Draws one frame (the body of [`eframe::App::ui`], usable without an eframe frame).
    pub fn frame_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        match self.backend.update(&ctx) {
            Repaint::OnInput => {}
            Repaint::Now => ctx.request_repaint(),
            Repaint::After(d) => ctx.request_repaint_after(d),
        }
        if let Some(next) = self.backend.take_replacement() {
            self.backend = next;
            ctx.request_repaint();
        }
        if let Some(camera) = self.backend.take_view_request() {
            self.viewport.state.camera = camera;
        }
        self.forward_keys(&ctx);
        egui::Panel::top("dorsal_top_bar").show(ui, |ui| self.top_bar_ui(ui));
        egui::Panel::bottom("dorsal_status_bar").show(ui, |ui| self.status_ui(ui));
        if self.backend.has_timeline() {
            egui::Panel::bottom("dorsal_timeline")
                .resizable(true)
                .default_size(self.params.timeline_px)
                .show(ui, |ui| self.backend.timeline_ui(ui));
        }
        if self.state.show_left {
            egui::Panel::left("dorsal_left_panel")
                .resizable(true)
                .default_size(self.params.side_panel_px)
                .show(ui, |ui| self.side_ui(ui, PanelSide::Left));
        }
        if self.state.show_right {
            egui::Panel::right("dorsal_right_panel")
                .resizable(true)
                .default_size(self.params.side_panel_px)
                .show(ui, |ui| self.side_ui(ui, PanelSide::Right));
        }
        egui::CentralPanel::default().show(ui, |ui| {
            self.viewport.toolbar_ui(ui, self.backend.scene());
            let rect = ui.available_rect_before_wrap();
            let response = self.viewport.ui(ui, self.backend.scene());
            if let Some(m) = response.hand_move {
                self.backend.move_hand(m);
            }
            if self.state.show_depth_inset
                && let Some(d) = self.backend.depth_image()
            {
                let aspect = d.height_px as f32 / d.width_px.max(1) as f32;
                let w = self.params.depth_inset_px.min(rect.width() * 0.4);
                let inset = egui::Rect::from_min_size(
                    rect.right_top() + egui::vec2(-w - 8.0, 8.0),
                    egui::vec2(w, w * aspect),
                );
                ui.scope_builder(egui::UiBuilder::new().max_rect(inset), |ui| {
                    depth_inset_ui(ui, d.width_px, d.height_px, d.z16, d.max_depth_mm);
                });
            }
        });
        self.about_ui(&ctx);
        self.state.viewport = self.viewport.state;
    }
}

impl eframe::App for DorsalApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame_ui(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        self.state.viewport = self.viewport.state;
        eframe::set_value(storage, STATE_KEY, &self.state);
        self.backend.save(storage);
    }
}
