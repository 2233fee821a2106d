//! The cuboid face the user aims at (paper 2.4, ray casting in five steps).

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::geometry::UnitVec3;

/// The face of a cuboid the socket's z axis points at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AimedFace {
    /// Which cuboid axis is the face's normal (0, 1 or 2).
    pub normal_axis: usize,
    /// Face centre, metres (camera frame).
    pub center_m: Vec3,
    /// Outward unit normal (towards the camera side).
    pub normal: UnitVec3,
    /// Direction of the face's longer edge.
    pub length_axis: UnitVec3,
    /// Direction of the face's shorter edge.
    pub width_axis: UnitVec3,
    /// Longer edge, metres (the paper's l).
    pub length_m: f32,
    /// Shorter edge, metres (the paper's w).
    pub width_m: f32,
    /// Where the socket z axis meets the face plane, metres (camera frame).
    pub hit_m: Vec3,
}
