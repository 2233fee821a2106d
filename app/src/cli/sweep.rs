//! The simulated test set shared by `dorsal eval` and `dorsal bench`: every Table 1 object part
//! from its approach side (the Phase I placements and the Phase II scenes), several frames each
//! with fresh sensor noise and a little aiming jitter, run through the real pipeline.
//!
//! Jitter per frame (uniform, from a seeded RNG): the camera's distance to the part centre in
//! [-30, +50] mm around the approach path's grasping distance (a user pre-shapes from a bit
//! further out than the grasp), the camera displaced up to 8 mm sideways from the aim line (a
//! user's aim is never exact; the paper notes aiming "in the vicinity" works), and the wrist at
//! any angle of its range (the pipeline must not depend on the camera's roll).
//!
//! ## The grasping dimension's ground truth, per frame
//! For a sphere or cylinder it is Table 1's diameter. For a box it is the width of the face of
//! the TRUE box that the paper's ray casting (section 2.4, [`aimed_face`]) picks from this frame's
//! socket pose: the measurement the pipeline is asked for. Table 1's width is the face of the
//! intended approach; the socket Z axis sits 35 mm from the optical axis (the camera mount) and
//! turns with the wrist, so on a thin box (the 25 mm pill box 13) it passes over the end face onto
//! the top face in some frames, and Table 1's 25 mm is then not what a perfect perception would
//! report (65 mm). `dorsal eval` reports the error against both.

use anyhow::Result;
use dorsal_app::runtime::world::transform_primitive;
use dorsal_core::geometry::Isometry3;
use dorsal_core::perception::aimed_face::{AimedFaceParams, aimed_face};
use dorsal_core::perception::pipeline::{PerceptionResult, PipelineParams, perceive};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{ModelKind, Primitive};
use dorsal_core::time::Timestamp;
use dorsal_core::DepthFrame;
use dorsal_drivers::sim::{D435Sim, D435SimParams, GroundTruth, PixelLabel, RayCastImage, ScenePart, scene_ids};
use glam::Vec3;

use super::sim_view::SimView;

/// Jitter of the simulated aim (see the module docs).
#[derive(Clone, Copy, Debug)]
pub struct JitterParams {
    /// Nearest camera distance relative to the grasping distance, metres.
    pub distance_min_m: f32,
    /// Farthest camera distance relative to the grasping distance, metres.
    pub distance_max_m: f32,
    /// Largest sideways displacement of the camera from the aim line, metres.
    pub lateral_max_m: f32,
}

impl Default for JitterParams {
    fn default() -> Self {
        Self { distance_min_m: -0.030, distance_max_m: 0.050, lateral_max_m: 0.008 }
    }
}

/// One evaluated frame.
#[derive(Debug)]
pub struct FrameOutcome {
    /// What the target is.
    pub truth: GroundTruth,
    /// The pipeline's result.
    pub result: PerceptionResult,
    /// True when most of the chosen target segment's points lie on the target part.
    pub target_hit: bool,
    /// The measured grasping dimension (diameter, or aimed face width), millimetres.
    pub grasp_dim_mm: Option<f32>,
    /// This frame's true grasping dimension, millimetres (module docs).
    pub true_grasp_dim_mm: f32,
    /// CPU time of this thread in the pipeline call (crop to chosen model), milliseconds: the
    /// wall-clock total without the time the thread was not running.
    pub cpu_ms: f64,
}

/// Every (scene, place) of the test set, in a fixed order.
pub fn targets() -> Result<Vec<(String, u8)>> {
    let mut out = Vec::new();
    for id in scene_ids() {
        let view = SimView::new(&id.to_string(), None)?;
        for t in &view.scene.targets {
            out.push((id.to_string(), t.place));
        }
    }
    Ok(out)
}

/// The grasping dimension of a model, millimetres: the diameter of a sphere or cylinder, the
/// aimed face's width of a cuboid (its second-largest edge when no face was found).
pub fn grasp_dim_mm(result: &PerceptionResult) -> Option<f32> {
    match result.primitive()? {
        Primitive::Sphere(s) => Some(s.diameter_m() * 1e3),
        Primitive::Cylinder(c) => Some(c.diameter_m() * 1e3),
        Primitive::Cuboid(b) => Some(match result.face {
            Some(f) => f.width_m * 1e3,
            None => {
                let mut d = b.dims_m;
                d.sort_by(f32::total_cmp);
                d[1] * 1e3
            }
        }),
    }
}

/// The true grasping dimension of `part` seen from this frame (module docs), millimetres: Table
/// 1's when the expected model is not a cuboid, else the width of the true box's aimed face
/// (Table 1's when the box is degenerate).
pub fn true_grasp_dim_mm(
    part: &ScenePart,
    truth: &GroundTruth,
    world_from_camera: &Isometry3,
    socket_from_camera: &Isometry3,
    face: &AimedFaceParams,
) -> f32 {
    let table1_mm = truth.grasp_dim_mm;
    if truth.kind != ModelKind::Cuboid {
        return table1_mm;
    }
    let in_camera = part.true_primitive().and_then(|p| transform_primitive(&p, &world_from_camera.inverse()));
    let Some(Primitive::Cuboid(camera)) = in_camera else { return table1_mm };
    aimed_face(&camera, socket_from_camera, face).map_or(table1_mm, |f| f.width_m * 1e3)
}

fn target_hit(result: &PerceptionResult, ideal: &RayCastImage, view: &SimView, k: &dorsal_core::Intrinsics) -> bool {
    let part = view.target().part;
    let points = result.target_points_m();
    if points.is_empty() {
        return false;
    }
    let on_part = points
        .iter()
        .filter(|p| {
            k.project(**p).is_some_and(|(u, v)| {
                u >= 0.0 && v >= 0.0 && ideal.label(u.round() as u32, v.round() as u32) == PixelLabel::Part(part)
            })
        })
        .count();
    2 * on_part > points.len()
}

/// The simulated frames of one target, in order (module docs): the same seed gives the same frames.
struct TargetFrames {
    view: SimView,
    sim: D435Sim,
    rng: SeededRng,
    /// Two directions across the target's approach, for the sideways jitter.
    side: Vec3,
    up: Vec3,
}

/// One rendered frame of a target.
pub struct TargetFrame {
    /// The depth frame, as the camera delivers it.
    pub frame: DepthFrame,
    /// The noiseless labelled image (which part each pixel sees).
    pub ideal: RayCastImage,
    /// The camera pose in the world.
    pub world_from_camera: Isometry3,
    /// The camera pose on the socket (the wrist's rotation included).
    pub socket_from_camera: Isometry3,
}

impl TargetFrames {
    fn new(scene: &str, place: u8, seed: u64) -> Result<Self> {
        let view = SimView::new(scene, Some(place))?;
        let sim = D435Sim::new(D435SimParams::default(), seed)?;
        let rng = SeededRng::new(seed).fork(u64::from(place) + 16 * scene.bytes().map(u64::from).sum::<u64>());
        let dir = view.target().approach_dir.get();
        let side = dir.any_orthonormal_vector();
        let up = dir.cross(side);
        Ok(Self { view, sim, rng, side, up })
    }

    /// Frame `k` (frames are rendered in order: each draws its jitter from the RNG).
    fn render(&mut self, k: usize, jitter: &JitterParams) -> TargetFrame {
        let (view, rng, side, up) = (&self.view, &mut self.rng, self.side, self.up);
        let distance = view.path.end_distance_m()
            + rng.uniform_range(f64::from(jitter.distance_min_m), f64::from(jitter.distance_max_m)) as f32;
        let wrist = view.range.denormalise(rng.uniform() as f32);
        let mut pose = view.pose(distance, wrist);
        let angle = rng.uniform_range(0.0, std::f64::consts::TAU) as f32;
        let radius = jitter.lateral_max_m * (rng.uniform() as f32).sqrt();
        let offset: Vec3 = (side * angle.cos() + up * angle.sin()) * radius;
        pose.world_from_socket = Isometry3::from_translation(offset) * pose.world_from_socket;
        let (world_from_camera, socket_from_camera) = view.camera(&pose);
        let timestamp = Timestamp::from_ns(k as u64 * 11_111_111);
        let (frame, ideal) = self.sim.render_with_labels(&view.scene, &world_from_camera, timestamp, k as u64);
        TargetFrame { frame, ideal, world_from_camera, socket_from_camera }
    }
}

/// The first frame of `scene`/`place`, exactly as [`run_target`] renders it.
pub fn first_frame(scene: &str, place: u8, seed: u64, jitter: &JitterParams) -> Result<TargetFrame> {
    Ok(TargetFrames::new(scene, place, seed)?.render(0, jitter))
}

/// Runs `frames` frames of one target. Each frame runs through the pipeline `repeat` times (at
/// least once): the result is the same every time (the pipeline is deterministic), and the frame
/// keeps the stage timings of its fastest run and the smallest CPU time, which filters out the
/// stalls a shared machine adds to single runs. `between_frames` runs after each frame's
/// pipeline runs, outside their timings (`dorsal bench --reference` times its fixed frame there).
pub fn run_target(
    scene: &str,
    place: u8,
    frames: usize,
    seed: u64,
    params: &PipelineParams,
    jitter: &JitterParams,
    repeat: usize,
    between_frames: &mut dyn FnMut(),
) -> Result<Vec<FrameOutcome>> {
    let mut frames_of = TargetFrames::new(scene, place, seed)?;
    let mut out = Vec::with_capacity(frames);
    for k in 0..frames {
        let TargetFrame { frame, ideal, world_from_camera, socket_from_camera } = frames_of.render(k, jitter);
        let view = &frames_of.view;
        let frame_params = PipelineParams { seed: params.seed.wrapping_add(k as u64), ..params.clone() };
        let cpu = cpu_time::ThreadTime::now();
        let mut result = perceive(&frame, &socket_from_camera, &frame_params);
        let mut cpu_ms = cpu.elapsed().as_secs_f64() * 1e3;
        for _ in 1..repeat {
            let cpu = cpu_time::ThreadTime::now();
            let again = perceive(&frame, &socket_from_camera, &frame_params);
            cpu_ms = cpu_ms.min(cpu.elapsed().as_secs_f64() * 1e3);
            if again.timings.total_ms < result.timings.total_ms {
                result.timings = again.timings;
            }
        }
        between_frames();
        let hit = target_hit(&result, &ideal, view, &frame.intrinsics);
        let truth = &view.target().ground_truth;
        let part = &view.scene.parts[view.target().part];
        out.push(FrameOutcome {
            true_grasp_dim_mm: true_grasp_dim_mm(part, truth, &world_from_camera, &socket_from_camera, &params.face),
            truth: truth.clone(),
            grasp_dim_mm: grasp_dim_mm(&result),
            target_hit: hit,
            result,
            cpu_ms,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The true dimensions of `scene`/`place` over the wrist range at the grasping distance, with
    /// the camera moved `lateral_m` along the approach's `up` direction.
    fn true_dims(scene: &str, place: u8, lateral_m: f32) -> Vec<f32> {
        let view = SimView::new(scene, Some(place)).expect("scene");
        let dir = view.target().approach_dir.get();
        let up = dir.cross(dir.any_orthonormal_vector());
        let part = &view.scene.parts[view.target().part];
        (0..=8)
            .map(|i| {
                let mut pose = view.pose(view.path.end_distance_m(), view.range.denormalise(i as f32 / 8.0));
                pose.world_from_socket = Isometry3::from_translation(up * lateral_m) * pose.world_from_socket;
                let (world_from_camera, socket_from_camera) = view.camera(&pose);
                true_grasp_dim_mm(
                    part,
                    &view.target().ground_truth,
                    &world_from_camera,
                    &socket_from_camera,
                    &AimedFaceParams::default(),
                )
            })
            .collect()
    }

    #[test]
    fn a_box_is_measured_by_the_face_the_socket_ray_meets() {
        // Object 13, the 101 x 65 x 25 mm pill box lying flat, approached from its 65 x 25 mm end:
        // every face the ray can meet has width 25 mm (the end face, the long sides) or 65 mm (the
        // top); aimed at its centre the end face, Table 1's 25 mm, is met at some wrist angle.
        let mut seen = Vec::new();
        for lateral_m in [-0.02, -0.01, 0.0, 0.01, 0.02] {
            for d in true_dims("phase2/B", 1, lateral_m) {
                assert!((d - 25.0).abs() < 0.5 || (d - 65.0).abs() < 0.5, "pill box face width {d} mm");
                seen.push(d);
            }
        }
        assert!(seen.iter().any(|d| (d - 25.0).abs() < 0.5), "{seen:?}");
        // Raised 20 mm over the aim line the socket ray runs above the 25 mm end onto the top.
        assert!(true_dims("phase2/B", 1, 0.02).iter().chain(&true_dims("phase2/B", 1, -0.02)).any(|d| (d - 65.0).abs() < 0.5), "{seen:?}");
    }

    #[test]
    fn spheres_and_cylinders_keep_table_1s_diameter() {
        for (scene, place, table1_mm) in [("phase1/04", 1, 33.0), ("phase1/03", 1, 53.0)] {
            for d in true_dims(scene, place, 0.01) {
                assert!((d - table1_mm).abs() < 1e-3, "{scene}: {d} mm");
            }
        }
    }
}
