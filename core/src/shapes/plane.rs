//! Plane.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::geometry::UnitVec3;

/// The plane `normal . p + offset_m = 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// Unit normal (sign arbitrary unless stated by the producer).
    pub normal: UnitVec3,
    /// Offset, metres.
    pub offset_m: f32,
}

impl Plane {
    /// The plane through `point_m` with `normal`.
    pub fn through(point_m: Vec3, normal: UnitVec3) -> Self {
        Self { normal, offset_m: -normal.get().dot(point_m) }
    }

    /// Signed distance, metres (positive on the normal's side).
    pub fn signed_distance_m(&self, p: Vec3) -> f32 {
        self.normal.get().dot(p) + self.offset_m
    }

    /// Where the ray `origin + t * dir` meets the plane, as `t`; `None` when parallel.
    pub fn ray_parameter(&self, origin_m: Vec3, dir: Vec3) -> Option<f32> {
        let denom = self.normal.get().dot(dir);
        if denom.abs() < 1e-9 {
            return None;
        }
        Some(-self.signed_distance_m(origin_m) / denom)
    }
}
