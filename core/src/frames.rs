//! The paper's two frames (section 2.3, Figure 3): the camera (moving) frame X'Y'Z' on the back
//! of the hand and the socket (static) frame XYZ on the forearm.
//!
//! Conventions (both frames): x right, y down, z forward along the forearm / optical axis,
//! metres. The wrist turns the hand about the socket z axis. The wrist angle is measured with
//! pronation positive: `+90 deg` is full pronation (palm down), `0` is neutral (thumb up),
//! `-70 deg` is full supination (paper: the range of motion is limited to 70 deg supination and
//! 90 deg pronation). At full pronation the camera frame's axes align with the socket frame's
//! (paper 2.3); the camera origin then sits at the mount offset.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::geometry::Isometry3;

/// The wrist's range of motion, radians.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WristRange {
    /// Largest supination, as a positive angle (paper 2.3: 70 deg).
    pub supination_max_rad: f32,
    /// Largest pronation (paper 2.3: 90 deg); the camera frame aligns with the socket frame here.
    pub pronation_max_rad: f32,
}

impl Default for WristRange {
    fn default() -> Self {
        Self { supination_max_rad: 70f32.to_radians(), pronation_max_rad: 90f32.to_radians() }
    }
}

impl WristRange {
    /// Clamps a wrist angle (pronation positive) into the range.
    pub fn clamp(&self, wrist_rad: f32) -> f32 {
        wrist_rad.clamp(-self.supination_max_rad, self.pronation_max_rad)
    }

    /// Total span in radians (160 deg by default).
    pub fn span_rad(&self) -> f32 {
        self.supination_max_rad + self.pronation_max_rad
    }

    /// Maps a wrist angle to the paper's normalised state x1 in [0, 1]: 0 = full supination,
    /// 1 = full pronation.
    pub fn normalise(&self, wrist_rad: f32) -> f32 {
        ((self.clamp(wrist_rad) + self.supination_max_rad) / self.span_rad()).clamp(0.0, 1.0)
    }

    /// Inverse of [`WristRange::normalise`].
    pub fn denormalise(&self, x1: f32) -> f32 {
        x1.clamp(0.0, 1.0) * self.span_rad() - self.supination_max_rad
    }
}

/// Where the camera sits on the hand.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraMount {
    /// The camera origin in the socket frame at full pronation, metres. The default puts the
    /// D435 on the dorsum of the Michelangelo hand: 35 mm above the wrist axis (half the hand's
    /// thickness plus half the camera's 25 mm depth) and 60 mm forward of the wrist joint. The
    /// paper gives no figure; it notes the offset exists (section 4), so it is a parameter.
    pub offset_m: Vec3,
}

impl Default for CameraMount {
    fn default() -> Self {
        Self { offset_m: Vec3::new(0.0, -0.035, 0.060) }
    }
}

/// `socket_from_camera` for a wrist angle (pronation positive, radians).
///
/// The hand (and the camera fixed to it) turns about the socket z axis by
/// `wrist_rad - pronation_max_rad`, so at full pronation the rotation is the identity and the
/// camera origin is at `mount.offset_m`.
pub fn socket_from_camera(wrist_rad: f32, range: &WristRange, mount: &CameraMount) -> Isometry3 {
    let turn = Quat::from_rotation_z(wrist_rad - range.pronation_max_rad);
    Isometry3::new(turn, turn * mount.offset_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_align_at_full_pronation() {
        let range = WristRange::default();
        let mount = CameraMount::default();
        let t = socket_from_camera(range.pronation_max_rad, &range, &mount);
        assert!((t.transform_vector(Vec3::X) - Vec3::X).length() < 1e-6);
        assert!((t.transform_vector(Vec3::Z) - Vec3::Z).length() < 1e-6);
        assert!((t.translation_m - mount.offset_m).length() < 1e-6);
    }

    #[test]
    fn neutral_turns_the_camera_a_quarter_and_keeps_the_optical_axis() {
        let range = WristRange::default();
        let t = socket_from_camera(0.0, &range, &CameraMount::default());
        // The optical axis stays along the forearm whatever the wrist does.
        assert!((t.transform_vector(Vec3::Z) - Vec3::Z).length() < 1e-6);
        // A quarter turn: camera x now points up (socket -y).
        assert!((t.transform_vector(Vec3::X) - Vec3::new(0.0, -1.0, 0.0)).length() < 1e-6);
    }

    #[test]
    fn normalisation_round_trips_and_clamps() {
        let range = WristRange::default();
        assert!((range.normalise(range.pronation_max_rad) - 1.0).abs() < 1e-6);
        assert!(range.normalise(-range.supination_max_rad).abs() < 1e-6);
        assert!((range.denormalise(range.normalise(0.3)) - 0.3).abs() < 1e-6);
        assert!((range.clamp(10.0) - range.pronation_max_rad).abs() < 1e-6);
    }
}
