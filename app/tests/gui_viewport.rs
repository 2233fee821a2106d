//! The viewport on wgpu (Mesa lavapipe here, no window): pixels of known scenes, the skip of
//! unchanged frames, a snapshot of the demo window, and a frame-time measurement.

use std::time::Instant;

use dorsal_app::gui::viewport::{
    OrbitCamera, PickGrid, ViewMode, PickParams, ScenePoint, SceneShape, ShapeKind, Viewport, ViewportScene, ViewportState,
};
use dorsal_app::gui::{DemoBackend, DemoParams, DorsalApp};
use egui_kittest::Harness;
use glam::{Vec2, Vec3};

/// Just the viewport filling the window.
struct ViewportOnly {
    viewport: Viewport,
    scene: ViewportScene,
}

impl eframe::App for ViewportOnly {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        egui::CentralPanel::no_frame().show(ui, |ui| {
            self.viewport.ui(ui, &self.scene);
        });
    }
}

const SIZE: egui::Vec2 = egui::vec2(320.0, 240.0);

/// Looking from +x at the origin from 1 m.
fn camera() -> ViewportState {
    let camera = OrbitCamera { target_m: Vec3::ZERO, yaw_rad: 0.0, pitch_rad: 0.0, distance_m: 1.0 };
    ViewportState { camera, show_axes: false, show_labels: false, ..Default::default() }
}

fn viewport_harness(scene: ViewportScene) -> Harness<'static, ViewportOnly> {
    Harness::builder().with_size(SIZE).wgpu().build_eframe(move |cc| ViewportOnly {
        viewport: Viewport::new(cc.wgpu_render_state.as_ref(), camera()),
        scene,
    })
}

/// A 2 cm square of red points at the origin, facing the camera (the y-z plane).
fn red_patch() -> Vec<ScenePoint> {
    let mut pts = Vec::new();
    for i in -10..=10 {
        for j in -10..=10 {
            pts.push(ScenePoint { position_m: [0.0, i as f32 * 0.001, j as f32 * 0.001], color: [255, 0, 0, 255] });
        }
    }
    pts
}

fn centre_pixel(img: &image::RgbaImage) -> [u8; 4] {
    img.get_pixel(img.width() / 2, img.height() / 2).0
}

#[test]
fn points_are_drawn_where_the_camera_looks() {
    let scene = ViewportScene { generation: 1, points: red_patch(), ..Default::default() };
    let mut harness = viewport_harness(scene);
    harness.run();
    assert!(harness.state().viewport.has_renderer());
    let img = harness.render().unwrap();
    let [r, g, b, _] = centre_pixel(&img);
    assert!(r > 200 && g < 40 && b < 40, "centre {r} {g} {b}");
    // A corner is background.
    let [r, g, b, _] = img.get_pixel(5, 5).0;
    assert!(r < 60 && g < 60 && b < 60, "corner {r} {g} {b}");
}

#[test]
fn an_opaque_box_hides_points_behind_it_and_a_translucent_one_tints_them() {
    let box_in_front = |alpha: u8| SceneShape {
        kind: ShapeKind::Box { center_m: Vec3::new(0.3, 0.0, 0.0), axes: [Vec3::X, Vec3::Y, Vec3::Z], dims_m: Vec3::splat(0.05) },
        color: [0, 0, 255, alpha],
        wireframe: false,
    };
    let opaque = ViewportScene {
        generation: 1,
        points: red_patch(),
        overlay_generation: 1,
        shapes: vec![box_in_front(255)],
        ..Default::default()
    };
    let mut harness = viewport_harness(opaque);
    harness.run();
    let [r, _, b, _] = centre_pixel(&harness.render().unwrap());
    assert!(b > 100 && r < 20, "opaque box: {r} {b}");

    let translucent = ViewportScene {
        generation: 1,
        points: red_patch(),
        overlay_generation: 1,
        shapes: vec![box_in_front(128)],
        ..Default::default()
    };
    let mut harness = viewport_harness(translucent);
    harness.run();
    let [r, _, b, _] = centre_pixel(&harness.render().unwrap());
    assert!(r > 40 && b > 40, "translucent box shows both: {r} {b}");
}

#[test]
fn unchanged_frames_skip_the_3d_pass() {
    let scene = ViewportScene { generation: 1, points: red_patch(), ..Default::default() };
    let mut harness = viewport_harness(scene);
    harness.run();
    harness.render().unwrap();
    let after_first = harness.state().viewport.passes_rendered().unwrap();
    assert!(after_first >= 1);
    harness.step();
    harness.render().unwrap();
    assert_eq!(harness.state().viewport.passes_rendered().unwrap(), after_first, "nothing changed");
    harness.state_mut().viewport.state.camera.yaw_rad += 0.1;
    harness.step();
    harness.render().unwrap();
    assert_eq!(harness.state().viewport.passes_rendered().unwrap(), after_first + 1, "camera moved");
    harness.state_mut().scene.generation += 1;
    harness.step();
    harness.render().unwrap();
    assert_eq!(harness.state().viewport.passes_rendered().unwrap(), after_first + 2, "new points");
}

#[test]
fn hovering_a_point_reports_it() {
    let scene = ViewportScene {
        generation: 1,
        points: vec![ScenePoint { position_m: [0.0, 0.0, 0.0], color: [255; 4] }],
        point_labels: vec![7],
        ..Default::default()
    };
    let mut harness = viewport_harness(scene);
    harness.run();
    harness.hover_at(egui::pos2(SIZE.x / 2.0 + 2.0, SIZE.y / 2.0 + 1.0));
    harness.run();
    let hover = harness.state().viewport.hovered().cloned().expect("a point under the cursor");
    assert_eq!(hover.pick.index, 0);
    assert_eq!(hover.label.as_deref(), Some("segment 7"));
}

#[test]
fn demo_window_snapshot() {
    let mut harness = Harness::builder().with_size(egui::vec2(1200.0, 720.0)).wgpu().build_eframe(|cc| {
        DorsalApp::new(cc, Box::new(DemoBackend::new(DemoParams::default())))
    });
    harness.run();
    harness.snapshot("demo_window");
}

#[test]
fn viewport_only_snapshot_of_the_demo_scene() {
    let scene = DemoBackend::new(DemoParams::default());
    let scene = dorsal_app::gui::Backend::scene(&scene).clone();
    let mut harness = Harness::builder().with_size(egui::vec2(640.0, 420.0)).wgpu().build_eframe(move |cc| {
        let state = ViewportState::default();
        ViewportOnly { viewport: Viewport::new(cc.wgpu_render_state.as_ref(), state), scene }
    });
    harness.run();
    harness.snapshot("viewport_demo_scene");
}

#[test]
fn camera_view_snapshot_of_the_demo_scene() {
    let demo = DemoBackend::new(DemoParams::default());
    let scene = dorsal_app::gui::Backend::scene(&demo).clone();
    let mut harness = Harness::builder().with_size(egui::vec2(640.0, 420.0)).wgpu().build_eframe(move |cc| {
        let state = ViewportState { view_mode: ViewMode::CameraView, ..Default::default() };
        ViewportOnly { viewport: Viewport::new(cc.wgpu_render_state.as_ref(), state), scene }
    });
    harness.run();
    harness.snapshot("viewport_camera_view");
}

/// Frame time with 100 k points (prints; asserts nothing about time). Run with
/// `cargo test -p dorsal --test gui_viewport -- --nocapture frame_time`.
#[test]
fn frame_time_100k_points() {
    let params = DemoParams { point_count: 100_000, ..Default::default() };
    let demo = DemoBackend::new(params);
    let scene = dorsal_app::gui::Backend::scene(&demo).clone();
    let size = egui::vec2(1000.0, 700.0);

    // Picking: projecting and binning all points once.
    let cam = OrbitCamera::default();
    let view = cam.render_view(size.x / size.y, &Default::default());
    let t = Instant::now();
    let grid = PickGrid::build(&scene.points, &view.view_proj(), Vec2::new(size.x, size.y), &PickParams::default());
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let mut hits = 0;
    for k in 0..1000 {
        let c = Vec2::new((k * 37 % 1000) as f32, (k * 53 % 700) as f32);
        hits += usize::from(grid.pick(&scene.points, c, 1.5, &PickParams::default()).is_some());
    }
    let pick_us = t.elapsed().as_secs_f64() * 1e6 / 1000.0;
    println!("pick grid build, 100k points: {build_ms:.2} ms ({} in view); one pick: {pick_us:.1} us ({hits} hits in 1000)", grid.len());

    let mut harness = Harness::builder().with_size(size).wgpu().build_eframe(move |cc| ViewportOnly {
        viewport: Viewport::new(cc.wgpu_render_state.as_ref(), ViewportState::default()),
        scene,
    });
    harness.run();
    harness.render().unwrap();
    let frames: u32 = 10;
    let t = Instant::now();
    for _ in 0..frames {
        harness.state_mut().viewport.state.camera.yaw_rad += 0.05;
        harness.step();
        harness.render().unwrap();
    }
    let per_frame_ms = t.elapsed().as_secs_f64() * 1e3 / f64::from(frames);
    let t = Instant::now();
    for _ in 0..frames {
        harness.step();
        harness.render().unwrap();
    }
    let idle_ms = t.elapsed().as_secs_f64() * 1e3 / f64::from(frames);
    println!(
        "100k points, {}x{} px: {per_frame_ms:.1} ms per frame with the camera moving, {idle_ms:.1} ms unchanged \
         (includes the harness's GPU readback)",
        size.x, size.y
    );
    assert!(harness.state().viewport.passes_rendered().unwrap() >= u64::from(frames));
}
