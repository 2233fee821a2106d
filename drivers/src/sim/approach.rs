//! Approach paths: how the virtual hand comes to a target from its Table 1 approach side
//! (paper 2.6: the user moves the prosthesis from rest towards the object at area A and aims).
//!
//! The hand travels along the target's approach direction (front: across the table, forearm
//! slightly declined; side: from the user's right; top: forearm pointing down) on the line
//! through the target's aim point, from [`ApproachParams::start_distance_m`] to
//! [`ApproachParams::grasp_distance_m`] (camera to aim point). The socket's z axis is the
//! travel direction and its roll is fixed along the path: for front and side approaches the
//! socket y axis points as far down as it can (a right forearm reaching forward with the hand
//! palm down at full pronation), for top approaches it points back towards the user (the same
//! forearm pitched down over the object). The wrist angle is free: whatever it is, the socket
//! is placed so that the camera, offset from the wrist axis by the mount, keeps its optical
//! axis through the aim point, so the wrist controller has a target to turn to.

use glam::{Mat3, Quat, Vec3};

use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::geometry::{Isometry3, UnitVec3};

use super::hand_pose::HandPose;
use super::scene::{Approach, TargetSpec};

/// Parameters of an approach.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ApproachParams {
    /// Camera to aim point at the start, metres. Default 0.6: the hand comes from rest beside
    /// the body to an object about 0.4 m across the table (paper 2.6; own estimate of reach).
    pub start_distance_m: f32,
    /// Camera to aim point at the end ("grasping distance"), metres. Default 0.20: the whole
    /// of every Table 1 target lies inside the paper's crop box (z from 115 to 365 mm, paper
    /// 2.3): the nearest surface of the largest target (ball 10, 85 mm) is at 157 mm, and a
    /// 200 mm object centre leaves the 150 x 150 mm cross-section room around it.
    pub grasp_distance_m: f32,
    /// Extra roll of the socket about its z axis, radians, added to the natural roll above.
    /// Default 0.
    pub socket_roll_rad: f32,
}

impl Default for ApproachParams {
    fn default() -> Self {
        Self { start_distance_m: 0.6, grasp_distance_m: 0.20, socket_roll_rad: 0.0 }
    }
}

/// Invalid approach parameters or target; the message names the field.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ApproachError(pub String);

/// The path of the hand to one target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApproachPath {
    aim_point_m: Vec3,
    dir: UnitVec3,
    world_from_socket_rot: Quat,
    start_distance_m: f32,
    end_distance_m: f32,
    range: WristRange,
    mount: CameraMount,
}

/// The socket orientation for a travel direction: z along it, y as described in the module
/// docs, then `roll_rad` about z.
pub fn socket_rotation(approach: Approach, dir: UnitVec3, roll_rad: f32) -> Quat {
    let z = dir.get();
    let (first, second) = match approach {
        Approach::Front | Approach::Side => (Vec3::NEG_Z, Vec3::NEG_Y),
        Approach::Top => (Vec3::NEG_Y, Vec3::NEG_Z),
    };
    let reject = |r: Vec3| (r - z * r.dot(z)).try_normalize();
    let y = reject(first).or_else(|| reject(second)).unwrap_or(Vec3::NEG_X);
    let x = y.cross(z);
    Quat::from_mat3(&Mat3::from_cols(x, y, z)) * Quat::from_rotation_z(roll_rad)
}

impl ApproachPath {
    /// The path to `target`.
    pub fn new(
        target: &TargetSpec,
        params: &ApproachParams,
        range: WristRange,
        mount: CameraMount,
    ) -> Result<Self, ApproachError> {
        let (start, end) = (params.start_distance_m, params.grasp_distance_m);
        if !(end.is_finite() && end > 0.0) {
            return Err(ApproachError(format!("ApproachParams.grasp_distance_m = {end} must be positive")));
        }
        if !(start.is_finite() && start >= end) {
            return Err(ApproachError(format!(
                "ApproachParams.start_distance_m = {start} must be at least grasp_distance_m = {end}"
            )));
        }
        if !params.socket_roll_rad.is_finite() {
            return Err(ApproachError("ApproachParams.socket_roll_rad must be finite".to_string()));
        }
        if !target.aim_point_m.is_finite() {
            return Err(ApproachError(format!("target place {}: aim point is not finite", target.place)));
        }
        Ok(Self {
            aim_point_m: target.aim_point_m,
            dir: target.approach_dir,
            world_from_socket_rot: socket_rotation(target.approach, target.approach_dir, params.socket_roll_rad),
            start_distance_m: start,
            end_distance_m: end,
            range,
            mount,
        })
    }

    /// The hand with the camera `distance_m` from the aim point along the approach line, the
    /// optical axis through the aim point, for wrist angle `wrist_rad` (clamped to the range;
    /// non-finite means full pronation).
    pub fn pose_at_distance(&self, distance_m: f32, wrist_rad: f32) -> HandPose {
        let wrist = if wrist_rad.is_finite() { self.range.clamp(wrist_rad) } else { self.range.pronation_max_rad };
        let distance = if distance_m.is_finite() { distance_m } else { self.end_distance_m };
        let camera_m = self.aim_point_m - self.dir.get() * distance;
        let socket_from_cam = socket_from_camera(wrist, &self.range, &self.mount);
        let translation = camera_m - self.world_from_socket_rot * socket_from_cam.translation_m;
        HandPose { world_from_socket: Isometry3::new(self.world_from_socket_rot, translation), wrist_rad: wrist }
    }

    /// The hand at `progress` along the path: 0 = start, 1 = grasping distance (clamped;
    /// non-finite means 0), distance interpolated linearly.
    pub fn pose_at(&self, progress: f32, wrist_rad: f32) -> HandPose {
        let p = if progress.is_finite() { progress.clamp(0.0, 1.0) } else { 0.0 };
        let d = self.start_distance_m + (self.end_distance_m - self.start_distance_m) * p;
        self.pose_at_distance(d, wrist_rad)
    }

    /// The aim point, world frame, metres.
    pub fn aim_point_m(&self) -> Vec3 {
        self.aim_point_m
    }

    /// The travel direction (the optical axis), world frame.
    pub fn approach_dir(&self) -> UnitVec3 {
        self.dir
    }

    /// Camera to aim point at the start, metres.
    pub fn start_distance_m(&self) -> f32 {
        self.start_distance_m
    }

    /// Camera to aim point at the end, metres.
    pub fn end_distance_m(&self) -> f32 {
        self.end_distance_m
    }

    /// The wrist range the poses use.
    pub fn range(&self) -> &WristRange {
        &self.range
    }

    /// The camera mount the poses use.
    pub fn mount(&self) -> &CameraMount {
        &self.mount
    }
}
