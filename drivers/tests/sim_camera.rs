//! The simulated D435's artefacts against their models (paper 2.1, facts.md camera section).

use dorsal_core::camera::Intrinsics;
use dorsal_core::depth::DepthFrame;
use dorsal_core::geometry::Isometry3;
use dorsal_core::time::Timestamp;
use dorsal_drivers::sim::raycast::PixelLabel;
use dorsal_drivers::sim::{
    D435Sim, D435SimParams, MinDepthBehaviour, PartShape, Scene, SceneId, ScenePart, build_scene,
};
use glam::{Quat, Vec3};

/// A box part of `dims_m` centred at `center_m` (camera frame = world frame in these tests).
fn slab(name: &str, center_m: Vec3, dims_m: Vec3, transparent: bool) -> ScenePart {
    ScenePart {
        name: name.to_string(),
        object_id: 0,
        shape: PartShape::cuboid(dims_m),
        world_from_part: Isometry3::from_translation(center_m),
        transparent,
        clip: None,
        ground_truth: None,
    }
}

/// A 4 m x 4 m wall facing the camera, its front face at depth `z_m`.
fn wall(z_m: f32) -> ScenePart {
    slab("wall", Vec3::new(0.0, 0.0, z_m + 0.005), Vec3::new(4.0, 4.0, 0.01), false)
}

fn render(params: D435SimParams, scene: &Scene) -> DepthFrame {
    D435Sim::new(params, 11).expect("valid parameters").render(scene, &Isometry3::IDENTITY, Timestamp::ZERO, 0)
}

/// Number of pixels with depth.
fn valid(frame: &DepthFrame) -> usize {
    frame.z16.iter().filter(|&&c| c != 0).count()
}

/// Pixels in a 424 x 240 frame.
const ALL: usize = 424 * 240;

fn noise_only() -> D435SimParams {
    D435SimParams { noise_enabled: true, depth_unit_m: 0.0001, ..D435SimParams::ideal() }
}

fn rms_error_m(frame: &DepthFrame, truth_m: f32) -> f32 {
    let errs: Vec<f64> = frame
        .z16
        .iter()
        .filter(|&&c| c != 0)
        .map(|&c| f64::from(f32::from(c) * frame.depth_unit_m - truth_m))
        .collect();
    assert!(errs.len() > 90_000, "only {} valid pixels", errs.len());
    ((errs.iter().map(|e| e * e).sum::<f64>()) / errs.len() as f64).sqrt() as f32
}

#[test]
fn noise_rms_matches_intel_model_and_grows_with_z_squared() {
    let p = noise_only();
    // Intel's model at 200 mm: Z^2 s / (f B) = 0.30 mm.
    let model_200 = p.depth_rms_m(0.2);
    assert!((model_200 - 0.000_30).abs() < 0.000_005, "model {model_200}");
    let rms_200 = rms_error_m(&render(p, &Scene::custom(vec![wall(0.2)], None)), 0.2);
    assert!((rms_200 / model_200 - 1.0).abs() < 0.2, "rms {rms_200} vs model {model_200}");
    let rms_150 = rms_error_m(&render(p, &Scene::custom(vec![wall(0.15)], None)), 0.15);
    let rms_300 = rms_error_m(&render(p, &Scene::custom(vec![wall(0.3)], None)), 0.3);
    assert!((rms_150 / p.depth_rms_m(0.15) - 1.0).abs() < 0.2, "rms at 150 mm {rms_150}");
    assert!((rms_300 / p.depth_rms_m(0.3) - 1.0).abs() < 0.2, "rms at 300 mm {rms_300}");
    // (300/150)^2 = 4.
    let ratio = rms_300 / rms_150;
    assert!((ratio - 4.0).abs() < 0.6, "rms ratio 300/150 mm = {ratio}");
    // Noise off: exact up to the 0.1 mm quantisation.
    let exact = render(D435SimParams { depth_unit_m: 0.0001, ..D435SimParams::ideal() }, &Scene::custom(vec![wall(0.2)], None));
    assert!(exact.z16.iter().all(|&c| c == 2000));
}

#[test]
fn left_band_is_f_b_over_z_wide() {
    let p = D435SimParams { left_band_enabled: true, ..D435SimParams::ideal() };
    let frame = render(p, &Scene::custom(vec![wall(0.2)], None));
    let expected = p.intrinsics.fx_px * p.baseline_m / 0.2;
    assert!((expected - 52.9).abs() < 0.1);
    for v in [0, 120, 239] {
        let first_valid = (0..424).find(|&u| frame.depth_m(u, v).is_some()).unwrap();
        assert_eq!(first_valid, 53, "row {v}");
        assert!((first_valid..424).all(|u| frame.depth_m(u, v).is_some()));
    }
    // Nearer wall, wider band: 211.4 * 0.05003 / 0.15 = 70.5 px.
    let near = render(p, &Scene::custom(vec![wall(0.15)], None));
    assert_eq!((0..424).find(|&u| near.depth_m(u, 100).is_some()), Some(71));
}

#[test]
fn minimum_depth_gives_no_depth_or_ghosts() {
    let scene = Scene::custom(vec![wall(0.07)], None);
    let p = D435SimParams { min_depth: MinDepthBehaviour::NoDepth, ..D435SimParams::ideal() };
    assert!((p.min_depth_m() - 0.0839).abs() < 0.0005);
    assert_eq!(valid(&render(p, &scene)), 0);
    // Just beyond the minimum the wall is seen.
    assert_eq!(valid(&render(p, &Scene::custom(vec![wall(0.09)], None))), ALL);
    let ghost = render(D435SimParams { min_depth: MinDepthBehaviour::Ghost, ..p }, &scene);
    assert_eq!(valid(&ghost), ALL);
    // Disparity 151.1 px wraps to 25.1 px: about 0.42 m, far from the true 70 mm.
    let z = ghost.depth_m(200, 120).unwrap();
    assert!((z - 0.421).abs() < 0.005, "ghost depth {z}");
    let off = render(D435SimParams { min_depth: MinDepthBehaviour::Off, ..p }, &scene);
    assert_eq!(off.depth_m(200, 120), Some(0.07));
}

#[test]
fn dropout_fraction_matches_its_probability() {
    for prob in [0.05f32, 0.2] {
        let p = D435SimParams { dropout_probability: prob, ..D435SimParams::ideal() };
        let frame = render(p, &Scene::custom(vec![wall(0.3)], None));
        let holes = 1.0 - frame.valid_fraction();
        // 101 760 pixels: the standard error is below 0.0013.
        assert!((holes - prob).abs() < 0.006, "dropouts {holes} for p = {prob}");
    }
}

#[test]
fn transparent_parts_read_through_or_give_no_depth() {
    let glass = slab("glass", Vec3::new(0.0, 0.0, 0.2), Vec3::new(0.1, 0.1, 0.02), true);
    let scene = Scene::custom(vec![wall(0.3), glass], None);
    let sim = D435Sim::new(D435SimParams::ideal(), 1).unwrap();
    let (frame, ideal) = sim.render_with_labels(&scene, &Isometry3::IDENTITY, Timestamp::ZERO, 0);
    // Through the glass the wall is seen, and labelled as the wall.
    assert_eq!(frame.depth_m(212, 118), Some(0.3));
    assert_eq!(ideal.label(212, 118), PixelLabel::Part(0));
    let i = 118 * 424 + 212;
    assert!((ideal.clear_z_m[i] - 0.19).abs() < 1e-4);
    assert!(ideal.clear_z_m[10].is_infinite(), "no glass at the image corner");
    assert_eq!(valid(&frame), ALL);
    // With certainty of no depth, exactly the glass's pixels go dark.
    let dark = D435Sim::new(D435SimParams { transparent_no_depth_probability: 1.0, ..D435SimParams::ideal() }, 1)
        .unwrap()
        .render(&scene, &Isometry3::IDENTITY, Timestamp::ZERO, 0);
    let glass_pixels = ideal.clear_z_m.iter().filter(|z| z.is_finite()).count();
    // The glass's front face, 0.1 m at 0.19 m: about 111 px square.
    assert!((11_000..14_000).contains(&glass_pixels), "{glass_pixels}");
    assert_eq!(dark.z16.iter().filter(|&&c| c == 0).count(), glass_pixels);
    assert_eq!(dark.depth_m(212, 118), None);
    assert_eq!(dark.depth_m(10, 10), Some(0.3));
}

/// A 10 cm box at 0.2 m in front of a wall at 0.4 m.
fn step_scene() -> Scene {
    Scene::custom(vec![wall(0.4), slab("box", Vec3::new(0.0, 0.0, 0.25), Vec3::new(0.1, 0.1, 0.1), false)], None)
}

#[test]
fn flying_pixels_and_halos_sit_on_depth_edges() {
    let scene = step_scene();
    let between = |f: &DepthFrame| {
        f.z16.iter().filter(|&&c| c != 0).filter(|&&c| (205..395).contains(&c)).count()
    };
    let clean = render(D435SimParams::ideal(), &scene);
    assert_eq!(between(&clean), 0);
    assert_eq!(valid(&clean), ALL);
    let flying = render(D435SimParams { flying_pixel_probability: 1.0, ..D435SimParams::ideal() }, &scene);
    // The box outline is 4 x 106 px long with edge pixels on both sides (about 850); most of
    // them land well between the two depths.
    let n = between(&flying);
    assert!((200..1000).contains(&n), "{n} flying pixels");
    // Every changed pixel is next to the edge.
    for v in 0..240u32 {
        for u in 0..424u32 {
            if flying.depth_m(u, v) != clean.depth_m(u, v) {
                let near_edge = (-1i32..=1).any(|dv| {
                    (-1i32..=1).any(|du| {
                        let (uu, vv) = ((u as i32 + du).clamp(0, 423) as u32, (v as i32 + dv).clamp(0, 239) as u32);
                        clean.depth_m(uu, vv) != clean.depth_m(u, v)
                    })
                });
                assert!(near_edge, "pixel ({u}, {v}) changed away from an edge");
            }
        }
    }
    let halo = render(D435SimParams { zero_halo_probability: 1.0, ..D435SimParams::ideal() }, &scene);
    let holes = halo.z16.iter().filter(|&&c| c == 0).count();
    assert!((800..1200).contains(&holes), "{holes} halo pixels");
    assert_eq!(between(&halo), 0);
}

#[test]
fn occlusion_shadow_lies_left_of_the_foreground() {
    let scene = step_scene();
    let p = D435SimParams { occlusion_shadow_enabled: true, ..D435SimParams::ideal() };
    let frame = render(p, &scene);
    // Row 118: the box front (0.2 m) spans u = 212.56 +- 52.9 px. The wall (0.4 m) is hidden
    // from the right imager for f B (1/0.2 - 1/0.4) = 26.4 px left of the box.
    let v = 118;
    let box_left = (0..424).find(|&u| frame.depth_m(u, v) == Some(0.2)).unwrap();
    assert!((159..=161).contains(&box_left), "box starts at {box_left}");
    let shadow = (0..box_left).rev().take_while(|&u| frame.depth_m(u, v).is_none()).count();
    assert!((25..=28).contains(&shadow), "shadow {shadow} px");
    // No shadow on the right side.
    let box_right = (0..424).rev().find(|&u| frame.depth_m(u, v) == Some(0.2)).unwrap();
    assert_eq!(frame.depth_m(box_right + 1, v), Some(0.4));
}

#[test]
fn frames_are_deterministic_for_a_seed_and_differ_between_seeds() {
    let scene = build_scene(SceneId::Phase1(3)).unwrap();
    let pose = Isometry3::new(
        Quat::from_rotation_arc(Vec3::Z, Vec3::new(0.0, 0.985, -0.174)),
        scene.targets[0].aim_point_m - Vec3::new(0.0, 0.985, -0.174) * 0.2,
    );
    let sim = D435Sim::new(D435SimParams::default(), 7).unwrap();
    let a = sim.render(&scene, &pose, Timestamp::from_ns(5), 3);
    let b = sim.render(&scene, &pose, Timestamp::from_ns(5), 3);
    assert_eq!(a, b);
    assert_eq!(a.frame_index, 3);
    assert_eq!(a.timestamp, Timestamp::from_ns(5));
    assert!(a.valid_fraction() > 0.5);
    assert_eq!(sim.render_parallel(&scene, &pose, Timestamp::from_ns(5), 3), a);
    let other_seed = D435Sim::new(D435SimParams::default(), 8).unwrap().render(&scene, &pose, Timestamp::from_ns(5), 3);
    assert_ne!(other_seed.z16, a.z16);
    let other_frame = sim.render(&scene, &pose, Timestamp::from_ns(5), 4);
    assert_ne!(other_frame.z16, a.z16);
    assert_eq!(sim.ray_cast(&scene, &pose), sim.ray_cast_parallel(&scene, &pose));
}

#[test]
fn bad_parameters_and_poses_are_refused_or_harmless() {
    let err = D435Sim::new(D435SimParams { dropout_probability: 1.5, ..D435SimParams::default() }, 0).unwrap_err();
    assert!(err.to_string().contains("dropout_probability"), "{err}");
    let err = D435Sim::new(D435SimParams { baseline_m: f32::NAN, ..D435SimParams::default() }, 0).unwrap_err();
    assert!(err.to_string().contains("baseline_m"), "{err}");
    let bad_k = Intrinsics { fx_px: -1.0, ..Intrinsics::D435_424X240 };
    assert!(D435Sim::new(D435SimParams { intrinsics: bad_k, ..D435SimParams::default() }, 0).is_err());
    let sim = D435Sim::new(D435SimParams::default(), 0).unwrap();
    let scene = build_scene(SceneId::Phase2('A')).unwrap();
    let nan_pose = Isometry3::from_translation(Vec3::NAN);
    let frame = sim.render(&scene, &nan_pose, Timestamp::ZERO, 0);
    assert_eq!(frame.z16.len(), 424 * 240);
    assert_eq!(valid(&frame), 0);
    // Camera above the table looking up (camera z = world z): nothing in range.
    let up = Isometry3::from_translation(Vec3::new(0.0, 0.4, 0.3));
    assert_eq!(valid(&sim.render(&scene, &up, Timestamp::ZERO, 0)), 0);
}
