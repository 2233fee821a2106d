//! The viewport on wgpu (Mesa lavapipe here, no window): pixels of known scenes, the skip of
//! unchanged frames, a snapshot of the demo window, and a frame-time measurement.

use std::time::Instant;

use dorsal_app::gui::viewport::{
    OrbitCamera, PickGrid, ViewMode, PickParams, ScenePoint, SceneShape, ShapeKind, Viewport, ViewportScene, ViewportState,
};
use dorsal_app::gui::{DemoBackend, DemoParams, DorsalApp};
use egui_kittest::Harness;
use glam::{Vec2, Vec3};

mod viewport_only;
use viewport_only::ViewportOnly;

const SIZE: egui::Vec2 = egui::vec2(320.0, 240.0);

/// Looking from +x at the origin from 1 m.
fn camera() -> ViewportState {
    let camera = OrbitCamera { target_m: Vec3::ZERO, yaw_rad: 0.0, pitch_rad: 0.0, distance_m: 1.0 };
    ViewportState { camera, show_axes: false, show_labels: false, ..Default::default() }
}

fn viewport_harness(scene: ViewportScene) -> Harness<'static, ViewportOnly> {
    viewport_only::viewport_harness(SIZE, camera(), scene)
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
    let mut harness = viewport_only::viewport_harness(egui::vec2(640.0, 420.0), ViewportState::default(), scene);
    harness.run();
    harness.snapshot("viewport_demo_scene");
}

#[test]
fn camera_view_snapshot_of_the_demo_scene() {
    let demo = DemoBackend::new(DemoParams::default());
    let scene = dorsal_app::gui::Backend::scene(&demo).clone();
    let state = ViewportState { view_mode: ViewMode::CameraView, ..Default::default() };
    let mut harness = viewport_only::viewport_harness(egui::vec2(640.0, 420.0), state, scene);
    harness.run();
    harness.snapshot("viewport_camera_view");
}

/// CPU seconds used by this process so far (user + system, all threads; lavapipe renders on
/// worker threads), from `/proc/self/stat`; `None` off Linux. Less sensitive than wall time to
/// other processes competing for the cores.
fn process_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may contain spaces).
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line, 12 and 13 here; in clock ticks,
    // which are 100 per second on Linux.
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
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

    let mut harness = viewport_only::viewport_harness(size, ViewportState::default(), scene);
    harness.run();
    harness.render().unwrap();
    let frames: u32 = 10;
    let time_frames = |harness: &mut Harness<'_, ViewportOnly>, moving: bool| {
        let (t, cpu) = (Instant::now(), process_cpu_secs());
        for _ in 0..frames {
            if moving {
                harness.state_mut().viewport.state.camera.yaw_rad += 0.05;
            }
            harness.step();
            harness.render().unwrap();
        }
        let wall_ms = t.elapsed().as_secs_f64() * 1e3 / f64::from(frames);
        let cpu_ms = cpu.zip(process_cpu_secs()).map(|(a, b)| (b - a) * 1e3 / f64::from(frames));
        (wall_ms, cpu_ms.unwrap_or(f64::NAN))
    };
    let (moving_ms, moving_cpu_ms) = time_frames(&mut harness, true);
    let (idle_ms, idle_cpu_ms) = time_frames(&mut harness, false);
    let rendered = harness.state().viewport.passes_rendered().unwrap();
    harness.state_mut().viewport.state.round_points = false;
    let (square_ms, square_cpu_ms) = time_frames(&mut harness, true);
    // The same scene without its points: what the meshes, the copy and the readback cost.
    harness.state_mut().viewport.state.round_points = true;
    harness.state_mut().scene.points.clear();
    harness.state_mut().scene.generation += 1;
    let (empty_ms, empty_cpu_ms) = time_frames(&mut harness, true);
    println!(
        "100k points, {}x{} px, per frame (wall / CPU, with the harness's GPU readback): camera moving \
         {moving_ms:.1} / {moving_cpu_ms:.1} ms; unchanged {idle_ms:.1} / {idle_cpu_ms:.1} ms; square points \
         {square_ms:.1} / {square_cpu_ms:.1} ms; no points {empty_ms:.1} / {empty_cpu_ms:.1} ms",
        size.x, size.y
    );
    assert!(rendered >= u64::from(frames), "the 3D pass ran for every moved frame");
}

/// The viewport without wgpu (picking and the camera work on the CPU).
fn cpu_viewport_harness(scene: ViewportScene) -> Harness<'static, ViewportOnly> {
    // Steps of 1/60 s (the default is 1/4 s), so two clicks can fall within egui's 0.3 s
    // double-click window.
    Harness::builder()
        .with_size(SIZE)
        .with_step_dt(1.0 / 60.0)
        .build_eframe(move |cc| ViewportOnly { viewport: Viewport::new(cc.wgpu_render_state.as_ref(), camera()), scene })
}

fn screen_of(harness: &Harness<'_, ViewportOnly>, p: Vec3) -> egui::Pos2 {
    let app = harness.state();
    let size = Vec2::new(SIZE.x, SIZE.y);
    let s = app.viewport.render_view(&app.scene, size).project(p, size).expect("the point is in view");
    egui::pos2(s.pos.x, s.pos.y)
}

fn click(harness: &mut Harness<'_, ViewportOnly>, pos: egui::Pos2) {
    harness.hover_at(pos);
    harness.run();
    for pressed in [true, false] {
        harness.event(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
    }
    harness.run();
}

#[test]
fn measuring_two_clicked_points() {
    let a = Vec3::new(0.0, -0.03, 0.0);
    let b = Vec3::new(0.0, 0.05, 0.06);
    let points = [a, b].map(|p| ScenePoint { position_m: p.to_array(), color: [255; 4] }).to_vec();
    let mut harness = cpu_viewport_harness(ViewportScene { generation: 1, points, ..Default::default() });
    harness.run();
    harness.state_mut().viewport.measure.enabled = true;
    let (pa, pb) = (screen_of(&harness, a), screen_of(&harness, b));
    click(&mut harness, pa + egui::vec2(1.0, 0.0));
    assert_eq!(harness.state().viewport.measure.first_m, Some(a));
    // Wait out egui's double-click window (0.3 s) so the second click is a click of its own.
    harness.run_steps(30);
    click(&mut harness, pb - egui::vec2(0.0, 1.0));
    let m = harness.state().viewport.measure.result.expect("a measurement");
    assert!((m.distance_mm() - 100.0).abs() < 1e-3, "{}", m.distance_mm());
}

#[test]
fn dragging_orbits_and_the_wheel_zooms() {
    let mut harness = cpu_viewport_harness(ViewportScene::default());
    harness.run();
    let before = harness.state().viewport.state.camera;
    let centre = egui::pos2(SIZE.x / 2.0, SIZE.y / 2.0);
    harness.drag_at(centre);
    harness.run();
    harness.hover_at(centre + egui::vec2(40.0, 0.0));
    harness.run();
    harness.drop_at(centre + egui::vec2(40.0, 0.0));
    harness.run();
    let after = harness.state().viewport.state.camera;
    // Dragging right by 40 points turns the eye left (yaw down) by up to 40 x the orbit rate
    // (egui may swallow the first pixels before it calls the gesture a drag).
    let turned = (before.yaw_rad - after.yaw_rad).rem_euclid(std::f32::consts::TAU);
    let full = 40.0 * harness.state().viewport.params.camera.orbit_rad_per_px;
    assert!(turned > 0.5 * full && turned <= full + 1e-4, "turned {turned} rad, expected up to {full}");
    assert_eq!(after.target_m, before.target_m, "orbiting keeps the target");
    // `drop_at` removes the cursor; the wheel acts only over the viewport.
    harness.hover_at(centre);
    harness.run();
    harness.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: egui::vec2(0.0, 50.0),
        modifiers: egui::Modifiers::NONE,
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Unknown,
    });
    // egui spreads a wheel step over a few frames.
    harness.run_steps(30);
    assert!(harness.state().viewport.state.camera.distance_m < after.distance_m);
}

#[test]
fn double_click_looks_at_the_point_under_the_cursor() {
    let p = Vec3::new(0.0, 0.04, -0.02);
    let points = vec![ScenePoint { position_m: p.to_array(), color: [255; 4] }];
    let mut harness = cpu_viewport_harness(ViewportScene { generation: 1, points, ..Default::default() });
    harness.run();
    let pos = screen_of(&harness, p);
    click(&mut harness, pos);
    click(&mut harness, pos);
    assert_eq!(harness.state().viewport.state.camera.target_m, p);
}
