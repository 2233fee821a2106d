//! Finite cylinder.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::geometry::UnitVec3;

/// A cylinder: an axis through `center_m` along `axis`, a radius, and the length of the part
/// of the axis the points cover. Metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cylinder {
    /// The middle of the covered axis segment, metres.
    pub center_m: Vec3,
    /// Axis direction (sign arbitrary).
    pub axis: UnitVec3,
    /// Radius, metres (> 0).
    pub radius_m: f32,
    /// Covered length along the axis, metres (>= 0).
    pub length_m: f32,
}

impl Cylinder {
    /// Diameter, metres.
    pub fn diameter_m(&self) -> f32 {
        2.0 * self.radius_m
    }

    /// Distance from `p` to the axis line, metres.
    pub fn axis_distance_m(&self, p: Vec3) -> f32 {
        let d = p - self.center_m;
        let a = self.axis.get();
        (d - a * d.dot(a)).length()
    }

    /// `| distance to axis - r |`: distance to the infinite lateral surface, metres.
    pub fn lateral_distance_m(&self, p: Vec3) -> f32 {
        (self.axis_distance_m(p) - self.radius_m).abs()
    }
}
