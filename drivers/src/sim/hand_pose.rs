//! The virtual prosthesis pose: where the socket (forearm) is in the world and the wrist
//! angle. The camera pose follows from the paper's frames (section 2.3, `dorsal_core::frames`):
//! `world_from_camera = world_from_socket * socket_from_camera(wrist)`.

use serde::{Deserialize, Serialize};

use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::geometry::Isometry3;

/// The simulated hand: socket pose and wrist angle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandPose {
    /// The socket frame (x right, y down at full pronation, z along the forearm) in the world.
    pub world_from_socket: Isometry3,
    /// Wrist angle, radians, pronation positive (see `dorsal_core::frames`).
    pub wrist_rad: f32,
}

impl HandPose {
    /// The camera pose: `world_from_socket * socket_from_camera(wrist_rad)`.
    pub fn world_from_camera(&self, range: &WristRange, mount: &CameraMount) -> Isometry3 {
        self.world_from_socket * socket_from_camera(self.wrist_rad, range, mount)
    }

    /// The same socket pose with another wrist angle.
    pub fn with_wrist(self, wrist_rad: f32) -> Self {
        Self { wrist_rad, ..self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Quat, Vec3};

    #[test]
    fn camera_pose_composes_socket_and_wrist() {
        let range = WristRange::default();
        let mount = CameraMount::default();
        let socket = Isometry3::new(Quat::from_rotation_x(0.4), Vec3::new(0.1, -0.2, 0.3));
        let pose = HandPose { world_from_socket: socket, wrist_rad: range.pronation_max_rad };
        // At full pronation the camera frame is the socket frame shifted by the mount offset.
        let cam = pose.world_from_camera(&range, &mount);
        assert!((cam.translation_m - socket.transform_point(mount.offset_m)).length() < 1e-6);
        assert!(cam.rotation.angle_between(socket.rotation) < 1e-5);
        // The optical axis stays along the socket z axis whatever the wrist.
        let neutral = pose.with_wrist(0.0).world_from_camera(&range, &mount);
        let axis = neutral.transform_vector(Vec3::Z);
        assert!((axis - socket.transform_vector(Vec3::Z)).length() < 1e-5);
        assert!(neutral.rotation.angle_between(cam.rotation) > 1.5);
    }
}
