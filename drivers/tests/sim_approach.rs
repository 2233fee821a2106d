//! Approach paths and the virtual hand pose: every target seen in the paper's crop box
//! (paper 2.3: 150 x 150 x 250 mm starting 115 mm in front of the camera) at the end of its
//! approach, whatever the wrist angle.

use dorsal_core::frames::{CameraMount, WristRange};
use dorsal_core::time::Timestamp;
use dorsal_drivers::sim::raycast::PixelLabel;
use dorsal_drivers::sim::{
    Approach, ApproachParams, ApproachPath, D435Sim, D435SimParams, Scene, TargetSpec, build_scene, scene_ids,
};
use glam::Vec3;

const WRISTS_DEG: [f32; 5] = [-70.0, -30.0, 0.0, 45.0, 90.0];

fn targets() -> Vec<(Scene, TargetSpec)> {
    scene_ids()
        .into_iter()
        .flat_map(|id| {
            let scene = build_scene(id).expect("library scene");
            scene.targets.clone().into_iter().map(move |t| (scene.clone(), t))
        })
        .collect()
}

fn path(t: &TargetSpec) -> ApproachPath {
    ApproachPath::new(t, &ApproachParams::default(), WristRange::default(), CameraMount::default()).expect("approach")
}

#[test]
fn the_optical_axis_ends_on_the_aim_point_at_grasping_distance() {
    let (range, mount) = (WristRange::default(), CameraMount::default());
    for (scene, t) in targets() {
        let p = path(&t);
        for wrist_deg in WRISTS_DEG {
            let wrist = wrist_deg.to_radians();
            for (progress, distance) in [(0.0, 0.6), (0.5, 0.4), (1.0, 0.2)] {
                let pose = p.pose_at(progress, wrist);
                let direct = p.pose_at_distance(distance, wrist);
                assert!((pose.world_from_socket.translation_m - direct.world_from_socket.translation_m).length() < 1e-6);
                let cam = pose.world_from_camera(&range, &mount);
                let axis = cam.transform_vector(Vec3::Z);
                let to_aim = t.aim_point_m - cam.translation_m;
                let along = to_aim.dot(axis);
                let off_axis = (to_aim - axis * along).length();
                assert!((along - distance).abs() < 1e-4, "{}: {along} m along the axis", scene.name());
                assert!(off_axis < 1e-4, "{} place {}: axis misses by {off_axis} m", scene.name(), t.place);
                assert!((axis - t.approach_dir.get()).length() < 1e-5);
            }
            // The socket's roll stays put along the path and with the wrist.
            let a = p.pose_at(0.0, wrist).world_from_socket.rotation;
            let b = p.pose_at(1.0, 0.3).world_from_socket.rotation;
            assert!(a.angle_between(b) < 1e-5);
        }
    }
}

#[test]
fn socket_orientation_is_natural_for_each_approach_side() {
    for (_, t) in targets() {
        let pose = path(&t).pose_at(1.0, 0.0);
        let r = pose.world_from_socket;
        let (x, y, z) = (r.transform_vector(Vec3::X), r.transform_vector(Vec3::Y), r.transform_vector(Vec3::Z));
        assert!((x.cross(y) - z).length() < 1e-5, "right-handed");
        match t.approach {
            Approach::Front => {
                // Forearm across the table, slightly declined (10 deg; 30 deg for the wallet).
                assert!(z.y > 0.85 && z.z < 0.0, "{z}");
                assert!(y.z < -0.85, "socket y points down: {y}");
                assert!(x.x > 0.99, "socket x to the user's right: {x}");
            }
            Approach::Side => {
                assert!(z.x < -0.98 && z.z < 0.0, "{z}");
                assert!(y.z < -0.98, "{y}");
            }
            Approach::Top => {
                assert!(z.z < -0.999, "{z}");
                assert!(y.y < -0.999, "socket y back towards the user: {y}");
            }
        }
    }
}

#[test]
fn the_wrist_turns_the_camera_about_the_optical_axis() {
    let (range, mount) = (WristRange::default(), CameraMount::default());
    let (scene, t) = targets().into_iter().find(|(s, _)| s.name() == "phase1/03").unwrap();
    let _ = scene;
    let p = path(&t);
    let pronated = p.pose_at(1.0, range.pronation_max_rad).world_from_camera(&range, &mount);
    let neutral = p.pose_at(1.0, 0.0).world_from_camera(&range, &mount);
    // Full pronation: camera x to the right (world +x); neutral: camera x points up.
    assert!(pronated.transform_vector(Vec3::X).x > 0.99);
    assert!(neutral.transform_vector(Vec3::X).z > 0.98);
    // Out-of-range and non-finite wrist angles are clamped / replaced.
    assert!((p.pose_at(1.0, 3.0).wrist_rad - range.pronation_max_rad).abs() < 1e-6);
    assert!((p.pose_at(1.0, f32::NAN).wrist_rad - range.pronation_max_rad).abs() < 1e-6);
    assert_eq!(p.pose_at(f32::NAN, 0.0), p.pose_at(0.0, 0.0));
    assert_eq!(p.pose_at(7.0, 0.0), p.pose_at(1.0, 0.0));
}

#[test]
fn bad_approach_parameters_are_refused() {
    let (_, t) = targets().remove(0);
    let bad = ApproachParams { start_distance_m: 0.1, ..ApproachParams::default() };
    let err = ApproachPath::new(&t, &bad, WristRange::default(), CameraMount::default()).unwrap_err();
    assert!(err.to_string().contains("start_distance_m"), "{err}");
    let bad = ApproachParams { grasp_distance_m: -1.0, ..ApproachParams::default() };
    let err = ApproachPath::new(&t, &bad, WristRange::default(), CameraMount::default()).unwrap_err();
    assert!(err.to_string().contains("grasp_distance_m"), "{err}");
}

/// The paper's crop box in the camera frame, metres.
fn in_crop_box(p: Vec3) -> bool {
    p.x.abs() <= 0.075 && p.y.abs() <= 0.075 && (0.115..=0.365).contains(&p.z)
}

#[test]
fn every_target_is_seen_in_the_crop_box_at_the_end_of_its_approach() {
    let (range, mount) = (WristRange::default(), CameraMount::default());
    let sim = D435Sim::new(D435SimParams::default(), 21).unwrap();
    for (scene, t) in targets() {
        for wrist_deg in [-70.0f32, 0.0, 90.0] {
            let cam = path(&t).pose_at(1.0, wrist_deg.to_radians()).world_from_camera(&range, &mount);
            let (frame, ideal) = sim.render_with_labels(&scene, &cam, Timestamp::ZERO, 0);
            // The pixel on the optical axis sees the target part.
            assert_eq!(
                ideal.label(213, 118),
                PixelLabel::Part(t.part),
                "{} place {} wrist {wrist_deg}: centre pixel",
                scene.name(),
                t.place
            );
            let cloud = frame.to_point_cloud();
            let on_target_in_box = (0..cloud.points_m.len())
                .filter(|&i| usize::from(ideal.labels[i]) == t.part)
                .filter(|&i| cloud.points_m[i].is_finite() && in_crop_box(cloud.points_m[i]))
                .count();
            // The smallest targets (ball 04, match box 15, spray cap 02) cover about 1000 px.
            assert!(
                on_target_in_box >= 500,
                "{} place {} ({}) wrist {wrist_deg}: {on_target_in_box} target points in the crop box",
                scene.name(),
                t.place,
                t.ground_truth.tag
            );
        }
        // From the start of the path the target is in view too.
        let cam = path(&t).pose_at(0.0, 0.0).world_from_camera(&range, &mount);
        assert!(sim.ray_cast(&scene, &cam).count_part(t.part) > 50, "{} place {} from 0.6 m", scene.name(), t.place);
    }
}
