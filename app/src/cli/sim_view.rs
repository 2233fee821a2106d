//! Setting up a simulated view: a scene, a target, the approach path, and the camera at a
//! distance and wrist angle (shared by `render`, `eval`, `bench`).

use anyhow::{Context, Result, anyhow};
use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::geometry::Isometry3;
use dorsal_drivers::sim::{ApproachParams, ApproachPath, HandPose, Scene, SceneId, TargetSpec, build_scene};

/// A scene with one of its targets and the approach path to it.
#[derive(Debug)]
pub struct SimView {
    /// The scene.
    pub scene: Scene,
    /// The target (index into `scene.targets`).
    pub target_index: usize,
    /// The approach path to the target.
    pub path: ApproachPath,
    /// Wrist range.
    pub range: WristRange,
    /// Camera mount.
    pub mount: CameraMount,
}

impl SimView {
    /// `scene` like "phase1/03" or "phase2/A"; `place` the target place (default: the scene's first).
    pub fn new(scene: &str, place: Option<u8>) -> Result<Self> {
        let id: SceneId = scene.parse().map_err(|e| anyhow!("--scene: {e}"))?;
        let scene = build_scene(id).with_context(|| format!("building scene {id}"))?;
        let target_index = match place {
            Some(p) => scene
                .targets
                .iter()
                .position(|t| t.place == p)
                .ok_or_else(|| anyhow!("--target {p}: scene {id} has places {:?}", places(&scene)))?,
            None => 0,
        };
        let target = scene.targets.get(target_index).ok_or_else(|| anyhow!("scene {id} has no target"))?;
        let range = WristRange::default();
        let mount = CameraMount::default();
        let path = ApproachPath::new(target, &ApproachParams::default(), range, mount)?;
        Ok(Self { scene, target_index, path, range, mount })
    }

    /// The target.
    pub fn target(&self) -> &TargetSpec {
        &self.scene.targets[self.target_index]
    }

    /// The hand pose with the camera `distance_m` from the target, wrist at `wrist_rad`.
    pub fn pose(&self, distance_m: f32, wrist_rad: f32) -> HandPose {
        self.path.pose_at_distance(distance_m, wrist_rad)
    }

    /// `world_from_camera` and `socket_from_camera` for a pose.
    pub fn camera(&self, pose: &HandPose) -> (Isometry3, Isometry3) {
        (pose.world_from_camera(&self.range, &self.mount), socket_from_camera(pose.wrist_rad, &self.range, &self.mount))
    }
}

fn places(scene: &Scene) -> Vec<u8> {
    scene.targets.iter().map(|t| t.place).collect()
}
