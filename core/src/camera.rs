//! Pinhole camera intrinsics (no distortion: the D435 depth stream is rectified).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels. Camera convention: x right, y down, z forward, metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width_px: u32,
    /// Image height in pixels.
    pub height_px: u32,
    /// Focal length along x in pixels.
    pub fx_px: f32,
    /// Focal length along y in pixels.
    pub fy_px: f32,
    /// Principal point x in pixels.
    pub ppx_px: f32,
    /// Principal point y in pixels.
    pub ppy_px: f32,
}

impl Intrinsics {
    /// One D435i's depth stream at 424 x 240 (librealsense issue #3474, see
    /// `shared/reference/facts.md`): fx = fy = 211.403, ppx = 212.560, ppy = 117.725.
    pub const D435_424X240: Self =
        Self { width_px: 424, height_px: 240, fx_px: 211.403, fy_px: 211.403, ppx_px: 212.560, ppy_px: 117.725 };

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width_px as usize * self.height_px as usize
    }

    /// The 3-D point at pixel centre `(u, v)` (pixels, `0.5` is the first pixel's centre
    /// convention is *not* used: `(0, 0)` is the first pixel's centre, as librealsense does) and
    /// depth `z_m`.
    pub fn deproject(&self, u_px: f32, v_px: f32, z_m: f32) -> Vec3 {
        Vec3::new(self.ray_x(u_px) * z_m, self.ray_y(v_px) * z_m, z_m)
    }

    /// `x / z` of the points seen at column `u_px`: `(u - ppx) / fx`. Deprojection multiplies it
    /// by the depth; every deprojection here takes it from this one function, so that points
    /// deprojected in different places (a whole cloud, the crop) are equal bit for bit.
    #[inline]
    pub fn ray_x(&self, u_px: f32) -> f32 {
        (u_px - self.ppx_px) / self.fx_px
    }

    /// `y / z` of the points seen at row `v_px`: `(v - ppy) / fy` (see [`Self::ray_x`]).
    #[inline]
    pub fn ray_y(&self, v_px: f32) -> f32 {
        (v_px - self.ppy_px) / self.fy_px
    }

    /// The pixel coordinates of a camera-frame point; `None` behind or on the image plane.
    pub fn project(&self, p_m: Vec3) -> Option<(f32, f32)> {
        if !p_m.is_finite() || p_m.z <= 0.0 {
            return None;
        }
        Some((p_m.x / p_m.z * self.fx_px + self.ppx_px, p_m.y / p_m.z * self.fy_px + self.ppy_px))
    }

    /// Checks that the values are usable; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.width_px == 0 || self.height_px == 0 {
            return Err(format!("intrinsics: image size {}x{} px is empty", self.width_px, self.height_px));
        }
        for (name, v) in [("fx_px", self.fx_px), ("fy_px", self.fy_px)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("intrinsics: {name} = {v} must be a positive number"));
            }
        }
        for (name, v) in [("ppx_px", self.ppx_px), ("ppy_px", self.ppy_px)] {
            if !v.is_finite() {
                return Err(format!("intrinsics: {name} = {v} must be finite"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_inverts_deproject() {
        let k = Intrinsics::D435_424X240;
        let p = k.deproject(100.0, 50.0, 0.3);
        let (u, v) = k.project(p).expect("in front");
        assert!((u - 100.0).abs() < 1e-3 && (v - 50.0).abs() < 1e-3);
        assert!(k.project(Vec3::new(0.0, 0.0, -1.0)).is_none());
        assert!(k.validate().is_ok());
        assert!(Intrinsics { fx_px: 0.0, ..k }.validate().unwrap_err().contains("fx_px"));
    }
}
