//! The 3D viewport: a wgpu-rendered view of a [`ViewportScene`] inside egui, with orbit, pan and
//! zoom, three view modes, point hover, a two-point measure tool and a depth-image inset.
//!
//! Mouse: left drag orbits, right or middle drag (or shift + left drag) pans, the wheel zooms,
//! a double click looks at the point under the cursor (or where the cursor's ray meets the
//! horizontal plane through the current target). With the measure tool on, clicks pick the two
//! ends. Ctrl + left drag moves the scene's hand ([`ViewportScene::world_from_hand`]) in the
//! plane facing the eye, so it follows the cursor; ctrl + right drag turns it about its origin
//! (left-right about the world's vertical, up-down about the view's horizontal axis). The
//! viewport only reports these ([`ViewportResponse::hand_move`]); the app moves its hand. The
//! viewport takes no keyboard input, so keys stay with the app.
//!
//! The app owns the data; the viewport keeps GPU copies and re-uploads only when
//! [`ViewportScene::generation`] (points) or [`ViewportScene::overlay_generation`] (everything
//! else) change; the 3D pass itself runs only when the picture would differ (see
//! [`renderer`]). It never asks egui for repaints on its own: egui repaints on user input, and
//! the shell repaints when the app says its data changed.

pub mod camera;
pub mod colors;
pub mod depth_inset;
pub mod meshes;
pub mod picking;
pub mod renderer;
pub mod scene;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use egui::{Align2, Color32, FontId, Pos2, Rect, Sense, Stroke, Vec2 as EVec2};
use glam::{Mat4, Vec2, Vec3};
use serde::{Deserialize, Serialize};

pub use camera::{CameraParams, OrbitCamera, RenderView, ViewMode};
pub use depth_inset::depth_inset_ui;
pub use picking::{Measurement, MeasureTool, Pick, PickGrid, PickParams};
pub use scene::{
    SceneCamera, SceneFrame, SceneLine, SceneMarker, ScenePoint, SceneShape, ShapeKind, ViewportScene,
};

use meshes::{MeshParams, TriangleMesh};
use renderer::{FrameRequest, OverlayUpload, PointsUpload, Uniforms, ViewportCallback, ViewportResources};

/// What the user can change and the app persists.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ViewportState {
    /// The free (and follow-hand) orbit camera.
    pub camera: OrbitCamera,
    /// Which view.
    pub view_mode: ViewMode,
    /// Point size in logical pixels (egui points).
    pub point_size_px: f32,
    /// Round instead of square points.
    pub round_points: bool,
    /// Draw frame labels.
    pub show_labels: bool,
    /// Draw the small axis triad in the corner.
    pub show_axes: bool,
}

impl Default for ViewportState {
    fn default() -> Self {
        Self {
            camera: OrbitCamera::default(),
            view_mode: ViewMode::Free,
            // 3 px: at 2 mm voxel spacing (facts.md) seen from half a metre, neighbouring
            // points are about 2 px apart, so 3 px closes the gaps without blobbing.
            point_size_px: 3.0,
            round_points: true,
            show_labels: true,
            show_axes: true,
        }
    }
}

/// Viewport constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewportParams {
    /// Camera speeds and clipping.
    pub camera: CameraParams,
    /// Pick radius and grid.
    pub pick: PickParams,
    /// Tessellation.
    pub mesh: MeshParams,
    /// Smallest and largest point size offered, logical pixels. Default 1..12.
    pub point_size_range_px: (f32, f32),
    /// Background, sRGB. Default a dark blue-grey, close to egui's dark panels so the viewport
    /// reads as part of the window.
    pub background: [u8; 3],
    /// Label text size, points. Default 12 (egui's body size).
    pub label_font_px: f32,
    /// Length of the corner axis triad, points. Default 28.
    pub axes_len_px: f32,
    /// Turn of the hand per point of a ctrl + right drag, radians. Default 0.008, the orbit
    /// speed: the hand turns under the cursor as the scene does when orbiting.
    pub hand_turn_rad_per_px: f32,
}

impl Default for ViewportParams {
    fn default() -> Self {
        Self {
            camera: CameraParams::default(),
            pick: PickParams::default(),
            mesh: MeshParams::default(),
            point_size_range_px: (1.0, 12.0),
            background: [28, 30, 36],
            label_font_px: 12.0,
            axes_len_px: 28.0,
            hand_turn_rad_per_px: 0.008,
        }
    }
}

/// The point under the cursor.
#[derive(Clone, Debug, PartialEq)]
pub struct Hover {
    /// The pick.
    pub pick: Pick,
    /// Its label text, if the scene labels points.
    pub label: Option<String>,
}

/// What happened in the viewport this frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ViewportResponse {
    /// The point under the cursor, if any.
    pub hover: Option<Hover>,
    /// A measurement completed this frame.
    pub measured: Option<Measurement>,
    /// The user moved the camera this frame.
    pub camera_moved: bool,
    /// The user dragged the hand this frame (ctrl + drag; see the module docs).
    pub hand_move: Option<HandMove>,
}

/// A move of the hand asked by a drag in the viewport, in world axes about the hand's origin:
/// the new pose is `translation_m + position`, `rotation * orientation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandMove {
    /// Translation, world metres.
    pub translation_m: Vec3,
    /// Rotation about the hand's origin, world axes.
    pub rotation: glam::Quat,
}

impl HandMove {
    /// `world_from_hand` moved.
    pub fn apply(&self, world_from_hand: &dorsal_core::geometry::Isometry3) -> dorsal_core::geometry::Isometry3 {
        dorsal_core::geometry::Isometry3::new(
            (self.rotation * world_from_hand.rotation).normalize(),
            world_from_hand.translation_m + self.translation_m,
        )
    }
}

/// Ids of viewports, to tell their GPU targets apart.
static NEXT_TARGET_ID: AtomicU64 = AtomicU64::new(1);

/// The viewport widget. Create it once (with the app's wgpu render state) and call
/// [`Viewport::ui`] each frame with the scene.
pub struct Viewport {
    /// Persisted user settings.
    pub state: ViewportState,
    /// Constants.
    pub params: ViewportParams,
    /// The measure tool.
    pub measure: MeasureTool,
    render_state: Option<egui_wgpu::RenderState>,
    target_id: u64,
    points: Arc<PointsUpload>,
    /// Point indices of `points.points` back into the scene's points (non-finite ones dropped).
    point_index: Vec<u32>,
    overlay: Arc<OverlayUpload>,
    overlay_source: Option<u64>,
    overlay_counter: u64,
    translucent_order: Arc<Vec<u32>>,
    grid: Option<(GridKey, PickGrid)>,
    last_hover: Option<Hover>,
}

impl std::fmt::Debug for Viewport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewport")
            .field("state", &self.state)
            .field("target_id", &self.target_id)
            .field("points", &self.points.points.len())
            .field("wgpu", &self.render_state.is_some())
            .finish_non_exhaustive()
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct GridKey {
    generation: u64,
    clip_from_world: Mat4,
    size: Vec2,
}

impl Drop for Viewport {
    fn drop(&mut self) {
        if let Some(rs) = &self.render_state
            && let Some(res) = rs.renderer.write().callback_resources.get_mut::<ViewportResources>()
        {
            res.remove_target(self.target_id);
        }
    }
}

fn to_vec2(p: EVec2) -> Vec2 {
    Vec2::new(p.x, p.y)
}

impl Viewport {
    /// A viewport drawing through `render_state` (eframe's `CreationContext::wgpu_render_state`);
    /// without one it still handles the camera and picking but draws a notice instead of 3D.
    pub fn new(render_state: Option<&egui_wgpu::RenderState>, state: ViewportState) -> Self {
        if let Some(rs) = render_state {
            ViewportResources::install(rs);
        }
        Self {
            state,
            params: ViewportParams::default(),
            measure: MeasureTool::default(),
            render_state: render_state.cloned(),
            target_id: NEXT_TARGET_ID.fetch_add(1, Ordering::Relaxed),
            points: Arc::new(PointsUpload { generation: u64::MAX, points: Vec::new() }),
            point_index: Vec::new(),
            overlay: Arc::new(OverlayUpload::default()),
            overlay_source: None,
            overlay_counter: 0,
            translucent_order: Arc::new(Vec::new()),
            grid: None,
            last_hover: None,
        }
    }

    /// Whether the viewport renders with wgpu.
    pub fn has_renderer(&self) -> bool {
        self.render_state.is_some()
    }

    /// The point hovered in the last frame.
    pub fn hovered(&self) -> Option<&Hover> {
        self.last_hover.as_ref()
    }

    /// How many times the 3D pass has run (the rest of the frames only copied the last
    /// picture); `None` without a renderer.
    pub fn passes_rendered(&self) -> Option<u64> {
        let rs = self.render_state.as_ref()?;
        let renderer = rs.renderer.read();
        renderer.callback_resources.get::<ViewportResources>().map(|r| r.passes_rendered)
    }

    /// The camera used for a viewport of `size` (any unit) in the current mode. Falls back to
    /// the free camera when the scene lacks the hand or camera pose the mode needs.
    pub fn render_view(&self, scene: &ViewportScene, size: Vec2) -> RenderView {
        let aspect = if size.y > 0.0 { size.x / size.y } else { 1.0 };
        match self.state.view_mode {
            ViewMode::CameraView => {
                if let Some(cam) = &scene.depth_camera
                    && let Some(view) =
                        camera::camera_view(&cam.world_from_camera, &cam.intrinsics, aspect, &self.params.camera)
                {
                    return view;
                }
                self.state.camera.render_view(aspect, &self.params.camera)
            }
            ViewMode::FollowHand => {
                let mut cam = self.state.camera;
                if let Some(hand) = &scene.world_from_hand {
                    cam.focus(hand.translation_m);
                }
                cam.render_view(aspect, &self.params.camera)
            }
            ViewMode::Free => self.state.camera.render_view(aspect, &self.params.camera),
        }
    }

    /// Frames the whole scene with the free camera.
    pub fn reset_camera(&mut self, scene: &ViewportScene) {
        if let Some(home) = scene.home_camera {
            self.state.camera = home;
            return;
        }
        self.state.camera = OrbitCamera::default();
        if let Some((lo, hi)) = scene.bounds() {
            let yaw = self.state.camera.yaw_rad;
            let pitch = self.state.camera.pitch_rad;
            self.state.camera.frame_bounds(lo, hi, &self.params.camera);
            self.state.camera.yaw_rad = yaw;
            self.state.camera.pitch_rad = pitch;
        }
    }

    /// A row of controls: view selector, measure toggle, point size, reset.
    pub fn toolbar_ui(&mut self, ui: &mut egui::Ui, scene: &ViewportScene) {
        ui.horizontal(|ui| {
            egui::ComboBox::new("viewport_view_mode", "View mode")
                .selected_text(self.state.view_mode.label())
                .show_ui(ui, |ui| {
                    for mode in ViewMode::ALL {
                        ui.selectable_value(&mut self.state.view_mode, mode, mode.label());
                    }
                });
            let measuring = self.measure.enabled;
            if ui.selectable_label(measuring, "Measure").on_hover_text("Click two points to measure").clicked() {
                self.measure.enabled = !measuring;
                self.measure.clear();
            }
            if let Some(m) = self.measure.result {
                ui.label(format!("{:.1} mm", m.distance_mm()));
            }
            let (lo, hi) = self.params.point_size_range_px;
            ui.add(egui::Slider::new(&mut self.state.point_size_px, lo..=hi).text("point px").max_decimals(1));
            if ui.button("Reset view").clicked() {
                self.reset_camera(scene);
            }
        });
    }

    fn sync_points(&mut self, scene: &ViewportScene) {
        if self.points.generation == scene.generation {
            return;
        }
        let mut points = Vec::with_capacity(scene.points.len());
        self.point_index.clear();
        for (i, p) in scene.points.iter().enumerate() {
            if p.position().is_finite() {
                points.push(*p);
                self.point_index.push(i as u32);
            }
        }
        self.points = Arc::new(PointsUpload { generation: scene.generation, points });
        self.grid = None;
    }

    fn sync_overlay(&mut self, scene: &ViewportScene) {
        if self.overlay_source == Some(scene.overlay_generation) {
            return;
        }
        self.overlay_counter += 1;
        self.overlay = Arc::new(build_overlay(scene, &self.params.mesh, self.overlay_counter));
        self.overlay_source = Some(scene.overlay_generation);
    }

    /// A ctrl + drag of the hand (see the module docs), or `None`.
    fn hand_drag(&self, ui: &egui::Ui, response: &egui::Response, scene: &ViewportScene, size: Vec2) -> Option<HandMove> {
        if !ui.input(|i| i.modifiers.command) {
            return None;
        }
        let hand = scene.world_from_hand?;
        let delta = to_vec2(response.drag_delta());
        if delta == Vec2::ZERO || !delta.is_finite() {
            return None;
        }
        let view = self.render_view(scene, size);
        if response.dragged_by(egui::PointerButton::Primary) {
            let to = to_vec2(response.interact_pointer_pos()? - response.rect.min);
            let translation_m = view.drag_in_plane(to - delta, to, size, hand.translation_m)?;
            return Some(HandMove { translation_m, rotation: glam::Quat::IDENTITY });
        }
        if response.dragged_by(egui::PointerButton::Secondary) {
            // The view's horizontal axis in the world: its first row of the view matrix.
            let right = Vec3::new(view.view.x_axis.x, view.view.y_axis.x, view.view.z_axis.x).normalize_or_zero();
            let rate = self.params.hand_turn_rad_per_px;
            let rotation = glam::Quat::from_axis_angle(right, delta.y * rate)
                * glam::Quat::from_axis_angle(Vec3::Z, delta.x * rate);
            return rotation.is_finite().then_some(HandMove { translation_m: Vec3::ZERO, rotation });
        }
        None
    }

    /// Orbit, pan and zoom. `drag_moves_hand`: this frame's drag belongs to the hand (ctrl +
    /// drag), so it neither orbits nor pans; the wheel still zooms.
    fn handle_input(&mut self, ui: &egui::Ui, response: &egui::Response, size: Vec2, drag_moves_hand: bool) -> bool {
        let mode = self.state.view_mode;
        if mode == ViewMode::CameraView {
            return false;
        }
        let before = self.state.camera;
        let params = self.params.camera;
        let shift = ui.input(|i| i.modifiers.shift);
        let delta = to_vec2(response.drag_delta());
        let panning = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || (shift && response.dragged_by(egui::PointerButton::Primary));
        let orbiting = response.dragged_by(egui::PointerButton::Primary) && !panning;
        if panning && !drag_moves_hand && mode == ViewMode::Free {
            self.state.camera.pan(delta, size.y, &params);
        } else if orbiting && !drag_moves_hand {
            self.state.camera.orbit(delta, &params);
        }
        if response.hovered() {
            let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            if scroll != 0.0 {
                self.state.camera.zoom(scroll, &params);
            }
            // Pinch or ctrl + wheel: a factor, 1 = none.
            if zoom.is_finite() && zoom > 0.0 && (zoom - 1.0).abs() > f32::EPSILON {
                self.state.camera.zoom(zoom.ln() / params.zoom_per_px, &params);
            }
        }
        self.state.camera != before
    }

    fn pick_at(&mut self, view: &RenderView, size: Vec2, cursor: Vec2) -> Option<Pick> {
        let key = GridKey { generation: self.points.generation, clip_from_world: view.view_proj(), size };
        if self.grid.as_ref().is_none_or(|(k, _)| *k != key) {
            let grid = PickGrid::build(&self.points.points, &key.clip_from_world, size, &self.params.pick);
            self.grid = Some((key, grid));
        }
        let (_, grid) = self.grid.as_ref()?;
        let mut pick = grid.pick(&self.points.points, cursor, self.state.point_size_px * 0.5, &self.params.pick)?;
        // Back to the scene's own index (non-finite points were dropped for the GPU).
        pick.index = *self.point_index.get(pick.index)? as usize;
        Some(pick)
    }

    /// Draws the viewport into all the space `ui` has left and handles its input.
    pub fn ui(&mut self, ui: &mut egui::Ui, scene: &ViewportScene) -> ViewportResponse {
        let rect = ui.available_rect_before_wrap();
        let response = ui.allocate_rect(rect, Sense::click_and_drag());
        response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "3D viewport"));
        let size = to_vec2(rect.size());
        self.sync_points(scene);
        self.sync_overlay(scene);
        let hand_move = self.hand_drag(ui, &response, scene, size);
        let drag_moves_hand =
            response.dragged() && ui.input(|i| i.modifiers.command) && scene.world_from_hand.is_some();
        let camera_moved = self.handle_input(ui, &response, size, drag_moves_hand);
        let view = self.render_view(scene, size);
        let mut out = ViewportResponse { camera_moved, hand_move, ..Default::default() };

        // Hover and clicks (not while dragging: the view is changing).
        let cursor = response.hover_pos().map(|p| to_vec2(p - rect.min));
        let dragging = response.dragged();
        let hover = match cursor {
            Some(c) if !dragging => self.pick_at(&view, size, c),
            _ => None,
        };
        if response.double_clicked() && self.state.view_mode != ViewMode::CameraView {
            let target = hover.map(|h| h.position_m).or_else(|| {
                let (o, d) = view.ray(cursor?, size)?;
                ray_plane_z(o, d, self.state.camera.target_m.z)
            });
            if let Some(t) = target {
                self.state.camera.focus(t);
                out.camera_moved = true;
            }
        } else if response.clicked()
            && self.measure.enabled
            && let Some(h) = &hover
        {
            self.measure.click(h.position_m);
            if self.measure.first_m.is_none() {
                out.measured = self.measure.result;
            }
        }
        out.hover = hover.map(|pick| Hover { label: scene.label_of(pick.index).map(|l| scene.label_text(l)), pick });
        // The view may have changed (double click): recompute before drawing.
        let view = if out.camera_moved { self.render_view(scene, size) } else { view };

        if ui.is_rect_visible(rect) {
            self.paint_3d(ui, rect, &view);
            self.paint_overlays(ui, rect, scene, &view, out.hover.as_ref(), cursor);
        }
        self.last_hover = out.hover.clone();
        out
    }

    fn paint_3d(&mut self, ui: &egui::Ui, rect: Rect, view: &RenderView) {
        let painter = ui.painter_at(rect);
        let Some(_) = &self.render_state else {
            painter.rect_filled(rect, 0.0, Color32::from_rgb(40, 40, 48));
            painter.text(
                rect.center(),
                Align2::CENTER_CENTER,
                "3D view needs the wgpu renderer",
                FontId::proportional(self.params.label_font_px),
                Color32::GRAY,
            );
            return;
        };
        let ppp = ui.ctx().pixels_per_point();
        let size_px = [(rect.width() * ppp).round().max(1.0) as u32, (rect.height() * ppp).round().max(1.0) as u32];
        // Back-to-front order of the translucent shapes.
        let mut order: Vec<(f32, u32)> = self
            .overlay
            .translucent_shapes
            .iter()
            .enumerate()
            .map(|(i, (_, c))| (c.distance_squared(view.eye_m), i as u32))
            .collect();
        order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let order: Vec<u32> = order.into_iter().map(|(_, i)| i).collect();
        if *self.translucent_order != order {
            self.translucent_order = Arc::new(order);
        }
        let [r, g, b] = self.params.background;
        let uniforms = Uniforms {
            clip_from_world: view.view_proj().to_cols_array_2d(),
            eye_m: view.eye_m.extend(1.0).to_array(),
            viewport_px: [size_px[0] as f32, size_px[1] as f32],
            point_size_px: self.state.point_size_px.max(0.5) * ppp,
            round_points: if self.state.round_points { 1.0 } else { 0.0 },
        };
        let request = FrameRequest {
            target_id: self.target_id,
            size_px,
            uniforms,
            clear_rgb: [r, g, b].map(|c| f32::from(c) / 255.0),
            points: self.points.clone(),
            overlay: self.overlay.clone(),
            translucent_order: self.translucent_order.clone(),
        };
        painter.add(egui_wgpu::Callback::new_paint_callback(rect, ViewportCallback { request }));
    }

    fn paint_overlays(
        &self,
        ui: &egui::Ui,
        rect: Rect,
        scene: &ViewportScene,
        view: &RenderView,
        hover: Option<&Hover>,
        cursor: Option<Vec2>,
    ) {
        let painter = ui.painter_at(rect);
        let size = to_vec2(rect.size());
        let font = FontId::proportional(self.params.label_font_px);
        let text_color = ui.visuals().strong_text_color();
        let to_screen = |p: Vec3| view.project(p, size).map(|s| rect.min + EVec2::new(s.pos.x, s.pos.y));
        if self.state.show_labels {
            for f in &scene.frames {
                if f.label.is_empty() {
                    continue;
                }
                if let Some(pos) = to_screen(f.world_from_frame.translation_m) {
                    painter.text(pos + EVec2::new(4.0, 2.0), Align2::LEFT_TOP, &f.label, font.clone(), text_color);
                }
            }
        }
        if let Some(img) = view.image_rect {
            let r = Rect::from_min_max(
                rect.min + EVec2::new(img.min.x * size.x, img.min.y * size.y),
                rect.min + EVec2::new(img.max.x * size.x, img.max.y * size.y),
            );
            painter.rect_stroke(r, 0.0, Stroke::new(1.0, Color32::from_gray(140)), egui::StrokeKind::Inside);
        }
        // Measure tool: the picked ends, the segment and its length.
        let measure_color = Color32::from_rgb(255, 220, 0);
        let ends = match (self.measure.first_m, self.measure.result) {
            (Some(a), _) => vec![a],
            (None, Some(m)) => vec![m.a_m, m.b_m],
            _ => Vec::new(),
        };
        let screen_ends: Vec<Pos2> = ends.iter().filter_map(|&p| to_screen(p)).collect();
        for &p in &screen_ends {
            painter.circle_stroke(p, 5.0, Stroke::new(2.0, measure_color));
        }
        if let (Some(m), [a, b]) = (self.measure.result, screen_ends.as_slice()) {
            painter.line_segment([*a, *b], Stroke::new(2.0, measure_color));
            let mid = a.lerp(*b, 0.5);
            label_box(&painter, mid + EVec2::new(6.0, -6.0), format!("{:.1} mm", m.distance_mm()), &font, measure_color);
        }
        if let (Some(a), Some(c)) = (screen_ends.first(), cursor)
            && self.measure.first_m.is_some()
        {
            let c = rect.min + EVec2::new(c.x, c.y);
            painter.line_segment([*a, c], Stroke::new(1.0, measure_color.gamma_multiply(0.6)));
        }
        // Hovered point.
        if let Some(h) = hover {
            let p = rect.min + EVec2::new(h.pick.screen.x, h.pick.screen.y);
            painter.circle_stroke(p, self.state.point_size_px * 0.5 + 3.0, Stroke::new(1.5, Color32::WHITE));
            let mm = h.pick.position_m * 1e3;
            let mut text = format!("{:.1}, {:.1}, {:.1} mm", mm.x, mm.y, mm.z);
            if let Some(label) = &h.label {
                text.push('\n');
                text.push_str(label);
            }
            label_box(&painter, p + EVec2::new(10.0, 10.0), text, &font, text_color);
        }
        if self.state.show_axes {
            self.paint_axes(&painter, rect, view);
        }
        if !self.has_renderer() {
            return;
        }
        if self.state.view_mode == ViewMode::CameraView && scene.depth_camera.is_none() {
            painter.text(
                rect.left_top() + EVec2::new(8.0, 8.0),
                Align2::LEFT_TOP,
                "no camera pose: showing the free view",
                font,
                text_color,
            );
        }
    }

    fn paint_axes(&self, painter: &egui::Painter, rect: Rect, view: &RenderView) {
        let origin = rect.left_bottom() + EVec2::new(self.params.axes_len_px + 8.0, -self.params.axes_len_px - 8.0);
        let font = FontId::proportional(self.params.label_font_px * 0.9);
        for (axis, color, name) in [
            (Vec3::X, Color32::from_rgb(230, 70, 70), "x"),
            (Vec3::Y, Color32::from_rgb(90, 210, 90), "y"),
            (Vec3::Z, Color32::from_rgb(90, 140, 255), "z"),
        ] {
            // View-space direction of the world axis (y up on screen is view +y).
            let d = view.view.transform_vector3(axis);
            let tip = origin + EVec2::new(d.x, -d.y) * self.params.axes_len_px;
            painter.line_segment([origin, tip], Stroke::new(2.0, color));
            painter.text(tip, Align2::CENTER_CENTER, name, font.clone(), color);
        }
    }
}

/// A text with a dark backing box, top-left at `pos`.
fn label_box(painter: &egui::Painter, pos: Pos2, text: String, font: &FontId, color: Color32) {
    let galley = painter.layout_no_wrap(text, font.clone(), color);
    let r = Rect::from_min_size(pos, galley.size()).expand(3.0);
    painter.rect_filled(r, 3.0, Color32::from_black_alpha(190));
    painter.galley(pos, galley, color);
}

/// Where the ray `o + t d` (t > 0) meets the plane `z = z0`.
fn ray_plane_z(o: Vec3, d: Vec3, z0: f32) -> Option<Vec3> {
    if d.z.abs() < 1e-6 {
        return None;
    }
    let t = (z0 - o.z) / d.z;
    (t > 0.0).then(|| o + d * t)
}

/// Turns the scene's lines, shapes, frames and markers into GPU lists.
pub fn build_overlay(scene: &ViewportScene, mesh: &MeshParams, generation: u64) -> OverlayUpload {
    let mut out = OverlayUpload { generation, ..Default::default() };
    for l in &scene.lines {
        if l.a_m.is_finite() && l.b_m.is_finite() {
            out.lines.push(meshes::LineVertex { position_m: l.a_m.to_array(), color: l.color });
            out.lines.push(meshes::LineVertex { position_m: l.b_m.to_array(), color: l.color });
        }
    }
    let axis_colors = [[230, 60, 60, 255], [70, 200, 70, 255], [70, 120, 255, 255]];
    for f in &scene.frames {
        let o = f.world_from_frame.translation_m;
        for (axis, color) in [Vec3::X, Vec3::Y, Vec3::Z].into_iter().zip(axis_colors) {
            let tip = f.world_from_frame.transform_point(axis * f.size_m);
            if o.is_finite() && tip.is_finite() {
                out.lines.push(meshes::LineVertex { position_m: o.to_array(), color });
                out.lines.push(meshes::LineVertex { position_m: tip.to_array(), color });
            }
        }
    }
    for s in scene.shapes.iter().filter(|s| meshes::shape_is_finite(s)) {
        if s.wireframe {
            out.lines.extend(meshes::shape_lines(s, mesh));
        } else if s.color[3] == u8::MAX {
            out.opaque.append(&meshes::shape_triangles(s, mesh));
        } else {
            let m = meshes::shape_triangles(s, mesh);
            let centre = shape_centre(&m);
            let start = out.translucent.indices.len() as u32;
            out.translucent.append(&m);
            out.translucent_shapes.push((start..out.translucent.indices.len() as u32, centre));
        }
    }
    for m in &scene.markers {
        if m.position_m.is_finite() && m.radius_m.is_finite() {
            let color = [m.color[0], m.color[1], m.color[2], u8::MAX];
            out.opaque.append(&meshes::sphere_mesh(
                m.position_m,
                m.radius_m,
                mesh.marker_rings,
                mesh.marker_segments,
                color,
            ));
        }
    }
    out
}

fn shape_centre(m: &TriangleMesh) -> Vec3 {
    if m.vertices.is_empty() {
        return Vec3::ZERO;
    }
    m.vertices.iter().map(|v| Vec3::from_array(v.position_m)).sum::<Vec3>() / m.vertices.len() as f32
}
