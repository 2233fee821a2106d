//! Oriented box.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::geometry::UnitVec3;

/// An oriented box: centre, three orthonormal axes (right-handed) and the edge lengths along
/// them, metres. In the paper's construction (section 2.3) `axes[0]` and `axes[1]` come from
/// PCA of the first plane's inliers and `axes[2]` is their cross product (the depth direction).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cuboid {
    /// Centre, metres.
    pub center_m: Vec3,
    /// Edge directions.
    pub axes: [UnitVec3; 3],
    /// Edge lengths along `axes`, metres (> 0).
    pub dims_m: [f32; 3],
}

impl Cuboid {
    /// `p` in box coordinates (along `axes`, from the centre), metres.
    pub fn local(&self, p: Vec3) -> Vec3 {
        let d = p - self.center_m;
        Vec3::new(d.dot(self.axes[0].get()), d.dot(self.axes[1].get()), d.dot(self.axes[2].get()))
    }

    /// Unsigned distance from `p` to the box surface, metres.
    pub fn surface_distance_m(&self, p: Vec3) -> f32 {
        let q = self.local(p).abs() - Vec3::from_array(self.dims_m) * 0.5;
        let outside = q.max(Vec3::ZERO).length();
        let inside = q.max_element().min(0.0);
        (outside + inside).abs()
    }

    /// The eight corners (for drawing), metres.
    pub fn corners_m(&self) -> [Vec3; 8] {
        let h = Vec3::from_array(self.dims_m) * 0.5;
        let mut out = [Vec3::ZERO; 8];
        for (i, c) in out.iter_mut().enumerate() {
            let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
            let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
            let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
            *c = self.center_m
                + self.axes[0].get() * (sx * h.x)
                + self.axes[1].get() * (sy * h.y)
                + self.axes[2].get() * (sz * h.z);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_to_faces_inside_and_out() {
        let b = Cuboid {
            center_m: Vec3::ZERO,
            axes: [UnitVec3::X, UnitVec3::Y, UnitVec3::Z],
            dims_m: [0.2, 0.1, 0.05],
        };
        assert!((b.surface_distance_m(Vec3::new(0.1, 0.0, 0.0))).abs() < 1e-6);
        assert!((b.surface_distance_m(Vec3::new(0.15, 0.0, 0.0)) - 0.05).abs() < 1e-6);
        assert!((b.surface_distance_m(Vec3::ZERO) - 0.025).abs() < 1e-6);
        assert_eq!(b.corners_m().len(), 8);
    }
}
