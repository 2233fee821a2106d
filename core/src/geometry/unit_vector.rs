//! A 3-vector of unit length.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// A unit vector (length 1 within `f32` rounding). Construct with [`UnitVec3::new`], which
/// refuses zero-length and non-finite input, so code that holds one never divides by zero.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "[f32; 3]", into = "[f32; 3]")]
pub struct UnitVec3(Vec3);

impl UnitVec3 {
    /// Camera / socket x axis.
    pub const X: Self = Self(Vec3::X);
    /// Camera / socket y axis.
    pub const Y: Self = Self(Vec3::Y);
    /// Camera / socket z axis (the optical axis in the camera frame).
    pub const Z: Self = Self(Vec3::Z);

    /// Normalises `v`; `None` when it is zero-length or not finite.
    pub fn new(v: Vec3) -> Option<Self> {
        let len = v.length();
        if len.is_finite() && len > 1e-12 { Some(Self(v / len)) } else { None }
    }

    /// Normalises an `f64` vector; `None` when degenerate.
    pub fn from_dvec(v: glam::DVec3) -> Option<Self> {
        let len = v.length();
        if len.is_finite() && len > 1e-15 { Some(Self((v / len).as_vec3())) } else { None }
    }

    /// The vector.
    pub fn get(self) -> Vec3 {
        self.0
    }

    /// The vector in `f64`.
    pub fn as_dvec(self) -> glam::DVec3 {
        self.0.as_dvec3()
    }

    /// The opposite direction.
    pub fn flipped(self) -> Self {
        Self(-self.0)
    }
}

impl std::ops::Neg for UnitVec3 {
    type Output = Self;
    fn neg(self) -> Self {
        self.flipped()
    }
}

impl From<UnitVec3> for [f32; 3] {
    fn from(v: UnitVec3) -> Self {
        v.0.to_array()
    }
}

impl TryFrom<[f32; 3]> for UnitVec3 {
    type Error = &'static str;
    fn try_from(a: [f32; 3]) -> Result<Self, Self::Error> {
        Self::new(Vec3::from_array(a)).ok_or("a unit vector must be finite and non-zero")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalises_and_refuses_degenerate() {
        let u = UnitVec3::new(Vec3::new(3.0, 0.0, 4.0)).expect("non-zero");
        assert!((u.get().length() - 1.0).abs() < 1e-6);
        assert!(UnitVec3::new(Vec3::ZERO).is_none());
        assert!(UnitVec3::new(Vec3::new(f32::NAN, 0.0, 1.0)).is_none());
        assert!(UnitVec3::try_from([0.0, 0.0, 0.0]).is_err());
    }
}
