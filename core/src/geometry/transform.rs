//! Rigid transforms, named `a_from_b`.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// A rigid transform (rotation then translation), `f32`, metres.
///
/// Name values `a_from_b`: `a_from_b.transform_point(p_b)` is `p` expressed in frame `a`, and
/// `a_from_b * b_from_c` is `a_from_c`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Isometry3 {
    /// Rotation (unit quaternion).
    pub rotation: Quat,
    /// Translation in metres: the origin of frame `b` expressed in frame `a`.
    pub translation_m: Vec3,
}

impl Default for Isometry3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Isometry3 {
    /// The identity.
    pub const IDENTITY: Self = Self { rotation: Quat::IDENTITY, translation_m: Vec3::ZERO };

    /// From a rotation and a translation (the rotation is renormalised).
    pub fn new(rotation: Quat, translation_m: Vec3) -> Self {
        Self { rotation: rotation.normalize(), translation_m }
    }

    /// A pure translation.
    pub fn from_translation(translation_m: Vec3) -> Self {
        Self { rotation: Quat::IDENTITY, translation_m }
    }

    /// A pure rotation.
    pub fn from_rotation(rotation: Quat) -> Self {
        Self { rotation: rotation.normalize(), translation_m: Vec3::ZERO }
    }

    /// Maps a point of frame `b` into frame `a`.
    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation_m
    }

    /// Maps a direction of frame `b` into frame `a` (rotation only).
    pub fn transform_vector(&self, v: Vec3) -> Vec3 {
        self.rotation * v
    }

    /// `b_from_a` from `a_from_b`.
    pub fn inverse(&self) -> Self {
        let inv = self.rotation.inverse();
        Self { rotation: inv, translation_m: -(inv * self.translation_m) }
    }

    /// The 4x4 matrix (for rendering).
    pub fn to_mat4(&self) -> glam::Mat4 {
        glam::Mat4::from_rotation_translation(self.rotation, self.translation_m)
    }
}

impl std::ops::Mul for Isometry3 {
    type Output = Self;
    /// `a_from_b * b_from_c = a_from_c`.
    fn mul(self, rhs: Self) -> Self {
        Self {
            rotation: (self.rotation * rhs.rotation).normalize(),
            translation_m: self.rotation * rhs.translation_m + self.translation_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn composition_and_inverse() {
        let a_from_b = Isometry3::new(Quat::from_rotation_z(0.3), Vec3::new(1.0, 2.0, 3.0));
        let b_from_c = Isometry3::new(Quat::from_rotation_x(-1.1), Vec3::new(-0.5, 0.0, 0.25));
        let p_c = Vec3::new(0.1, -0.2, 0.3);
        let direct = (a_from_b * b_from_c).transform_point(p_c);
        let stepwise = a_from_b.transform_point(b_from_c.transform_point(p_c));
        assert!((direct - stepwise).length() < 1e-5);
        let back = a_from_b.inverse().transform_point(a_from_b.transform_point(p_c));
        assert!((back - p_c).length() < 1e-5);
    }
}
