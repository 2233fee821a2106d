//! Depth frames as the camera delivers them.

use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::point_cloud::{CloudLayout, PointCloud};
use crate::time::Timestamp;

/// One depth image: raw Z16 counts, row-major, `0` = no depth. With the D435's default depth
/// unit of 1 mm (`depth_unit_m = 0.001`) a count is a depth in millimetres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DepthFrame {
    /// Image geometry and focal lengths; `width_px * height_px == z16.len()`.
    pub intrinsics: Intrinsics,
    /// Depth counts (Z16), row-major; `0` = no depth.
    pub z16: Vec<u16>,
    /// Metres per count (0.001 by default on a D435).
    pub depth_unit_m: f32,
    /// When the frame was exposed.
    pub timestamp: Timestamp,
    /// Frame counter from the source (monotonic within a session).
    pub frame_index: u64,
}

/// A frame whose buffer does not match its declared size or whose depth unit is unusable.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DepthFrameError(pub String);

impl std::fmt::Display for DepthFrameError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DepthFrameError {}

impl DepthFrame {
    /// The D435's default depth unit, 1 mm per count.
    pub const D435_DEPTH_UNIT_M: f32 = 0.001;

    /// Builds a frame and checks that the buffer matches the intrinsics.
    pub fn new(
        intrinsics: Intrinsics,
        z16: Vec<u16>,
        depth_unit_m: f32,
        timestamp: Timestamp,
        frame_index: u64,
    ) -> Result<Self, DepthFrameError> {
        intrinsics.validate().map_err(DepthFrameError)?;
        if z16.len() != intrinsics.pixel_count() {
            return Err(DepthFrameError(format!(
                "depth frame: {} pixels in the buffer, {}x{} = {} expected",
                z16.len(),
                intrinsics.width_px,
                intrinsics.height_px,
                intrinsics.pixel_count()
            )));
        }
        if !(depth_unit_m.is_finite() && depth_unit_m > 0.0) {
            return Err(DepthFrameError(format!("depth frame: depth_unit_m = {depth_unit_m} must be positive")));
        }
        Ok(Self { intrinsics, z16, depth_unit_m, timestamp, frame_index })
    }

    /// Depth at pixel `(u, v)` in metres; `None` for no depth or outside the image.
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.intrinsics.width_px || v >= self.intrinsics.height_px {
            return None;
        }
        let raw = self.z16[(v * self.intrinsics.width_px + u) as usize];
        (raw != 0).then(|| f32::from(raw) * self.depth_unit_m)
    }

    /// Fraction of pixels with depth.
    pub fn valid_fraction(&self) -> f32 {
        if self.z16.is_empty() {
            return 0.0;
        }
        self.z16.iter().filter(|&&d| d != 0).count() as f32 / self.z16.len() as f32
    }

    /// Deprojects every pixel into an organized cloud in the camera frame (NaN = no depth).
    pub fn to_point_cloud(&self) -> PointCloud {
        let k = &self.intrinsics;
        let w = (k.width_px as usize).max(1);
        let mut points = Vec::with_capacity(self.z16.len());
        // `deproject` is `ray_x(u) * z`: the ray factor depends on the column only (and likewise
        // for rows), so it is computed once per column and row, which gives the same points as
        // calling `deproject` per pixel without a division per pixel.
        let columns: Vec<f32> = (0..w).map(|u| k.ray_x(u as f32)).collect();
        for (v, row) in self.z16.chunks(w).enumerate() {
            let ry = k.ray_y(v as f32);
            points.extend(row.iter().zip(&columns).map(|(&raw, &rx)| {
                if raw == 0 {
                    glam::Vec3::NAN
                } else {
                    let z = f32::from(raw) * self.depth_unit_m;
                    glam::Vec3::new(rx * z, ry * z, z)
                }
            }));
        }
        PointCloud {
            points_m: points,
            layout: CloudLayout::Organized { width: k.width_px, height: k.height_px },
            timestamp: self.timestamp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_mismatched_buffers_and_deprojects() {
        let k = Intrinsics { width_px: 4, height_px: 2, fx_px: 2.0, fy_px: 2.0, ppx_px: 2.0, ppy_px: 1.0 };
        assert!(DepthFrame::new(k, vec![0; 7], 0.001, Timestamp::ZERO, 0).is_err());
        assert!(DepthFrame::new(k, vec![0; 8], 0.0, Timestamp::ZERO, 0).is_err());
        let mut z = vec![0u16; 8];
        z[6] = 500;
        let f = DepthFrame::new(k, z, 0.001, Timestamp::from_ns(9), 3).expect("valid");
        assert_eq!(f.depth_m(2, 1), Some(0.5));
        assert_eq!(f.depth_m(0, 0), None);
        let cloud = f.to_point_cloud();
        assert_eq!(cloud.len(), 8);
        assert_eq!(cloud.finite_count(), 1);
        assert!((cloud.points_m[6] - glam::Vec3::new(0.0, 0.0, 0.5)).length() < 1e-6);
        assert!((f.valid_fraction() - 0.125).abs() < 1e-6);
    }

    #[test]
    fn cloud_is_bit_identical_to_deprojecting_each_pixel() {
        let k = Intrinsics::D435_424X240;
        let (w, h) = (k.width_px as usize, k.height_px as usize);
        // Every depth count from 0 up, wrapping, so all pixels and many depths are covered.
        let z: Vec<u16> = (0..w * h).map(|i| ((i * 7919) % 4000) as u16).collect();
        let f = DepthFrame::new(k, z.clone(), 0.001, Timestamp::ZERO, 0).expect("valid");
        let cloud = f.to_point_cloud();
        for (i, (&raw, p)) in z.iter().zip(&cloud.points_m).enumerate() {
            if raw == 0 {
                assert!(p.is_nan());
            } else {
                let q = k.deproject((i % w) as f32, (i / w) as f32, f32::from(raw) * 0.001);
                assert_eq!(p.to_array().map(f32::to_bits), q.to_array().map(f32::to_bits), "pixel {i}");
            }
        }
    }
}
