//! A camera frame goes to the pipeline as a depth image, cropped straight from its Z16 counts
//! (`perception::crop::crop_depth_points`). The result must be the one its deprojected cloud
//! gives, in every field but the timings (compared as printed, so NaN matches NaN), on the simulated D435's frames of every library scene.

use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::perception::pipeline::{PerceptionResult, PipelineParams, StageTimings, perceive};
use dorsal_core::time::Timestamp;
use dorsal_drivers::sim::{ApproachParams, ApproachPath, D435Sim, D435SimParams, build_scene, scene_ids};

fn without_timings(mut r: PerceptionResult) -> PerceptionResult {
    r.timings = StageTimings::default();
    r.segmentation.timings = Default::default();
    r
}

#[test]
fn depth_frames_give_the_result_of_their_clouds() {
    let (range, mount) = (WristRange::default(), CameraMount::default());
    let sim = D435Sim::new(D435SimParams::default(), 33).expect("simulator");
    let params = PipelineParams::default();
    let mut targets_found = 0;
    let mut frames = 0;
    for id in scene_ids() {
        let scene = build_scene(id).expect("library scene");
        for (k, t) in scene.targets.iter().enumerate() {
            let path = ApproachPath::new(t, &ApproachParams::default(), range, mount).expect("approach");
            // Far (the table in the box), midway and at grasping distance; three wrist angles.
            for (progress, wrist_deg) in [(0.6f32, -30.0f32), (0.9, 45.0), (1.0, 90.0)] {
                let wrist_rad = wrist_deg.to_radians();
                let camera = path.pose_at(progress, wrist_rad).world_from_camera(&range, &mount);
                let index = (k * 10) as u64 + frames;
                let frame = sim.render(&scene, &camera, Timestamp::from_ns(index * 11_111_111), index);
                let socket = socket_from_camera(wrist_rad, &range, &mount);
                let from_depth = without_timings(perceive(&frame, &socket, &params));
                let from_cloud = without_timings(perceive(&frame.to_point_cloud(), &socket, &params));
                assert_eq!(from_depth.timestamp, frame.timestamp);
                // Compared as printed: normals and distances may be NaN, which `==` never equals.
                assert!(
                    format!("{from_depth:?}") == format!("{from_cloud:?}"),
                    "{} place {} at {progress}: {} vs {} points in the crop",
                    scene.name(),
                    t.place,
                    from_depth.segmentation.points_in_crop,
                    from_cloud.segmentation.points_in_crop
                );
                targets_found += usize::from(from_depth.target.is_some());
                frames += 1;
            }
        }
    }
    // The comparison is not between empty results.
    assert!(frames >= 60, "{frames} frames");
    assert!(targets_found * 10 >= frames as usize * 9, "{targets_found} of {frames} frames have a target");
}
