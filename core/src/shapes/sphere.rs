//! Sphere.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// A sphere: centre and radius in metres (`radius_m > 0`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sphere {
    /// Centre, metres.
    pub center_m: Vec3,
    /// Radius, metres.
    pub radius_m: f32,
}

impl Sphere {
    /// A sphere; `None` unless the centre is finite and the radius positive and finite.
    pub fn new(center_m: Vec3, radius_m: f32) -> Option<Self> {
        (center_m.is_finite() && radius_m.is_finite() && radius_m > 0.0).then_some(Self { center_m, radius_m })
    }

    /// Diameter, metres.
    pub fn diameter_m(&self) -> f32 {
        2.0 * self.radius_m
    }

    /// `| |p - c| - r |`, metres.
    pub fn surface_distance_m(&self, p: Vec3) -> f32 {
        ((p - self.center_m).length() - self.radius_m).abs()
    }
}
