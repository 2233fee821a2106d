//! Point clouds: organized (an image grid) or not; NaN coordinates mean "no point".

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::time::Timestamp;

/// How the points are arranged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CloudLayout {
    /// A row-major image grid, `width * height` points (NaN where the sensor saw nothing).
    Organized {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// A plain list.
    Unorganized,
}

/// Points in metres in one frame (usually the camera frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointCloud {
    /// The points; NaN (any coordinate) = no point.
    pub points_m: Vec<Vec3>,
    /// Grid or list.
    pub layout: CloudLayout,
    /// When the points were captured.
    pub timestamp: Timestamp,
}

impl PointCloud {
    /// An unorganized cloud.
    pub fn unorganized(points_m: Vec<Vec3>) -> Self {
        Self { points_m, layout: CloudLayout::Unorganized, timestamp: Timestamp::ZERO }
    }

    /// An organized cloud; `None` when `points_m.len() != width * height`.
    pub fn organized(points_m: Vec<Vec3>, width: u32, height: u32) -> Option<Self> {
        (points_m.len() == width as usize * height as usize).then_some(Self {
            points_m,
            layout: CloudLayout::Organized { width, height },
            timestamp: Timestamp::ZERO,
        })
    }

    /// Number of slots (including NaN ones).
    pub fn len(&self) -> usize {
        self.points_m.len()
    }

    /// True when there are no slots at all.
    pub fn is_empty(&self) -> bool {
        self.points_m.is_empty()
    }

    /// True for an image grid.
    pub fn is_organized(&self) -> bool {
        matches!(self.layout, CloudLayout::Organized { .. })
    }

    /// The finite points.
    pub fn finite_points(&self) -> impl Iterator<Item = Vec3> + '_ {
        self.points_m.iter().copied().filter(|p| p.is_finite())
    }

    /// Number of finite points.
    pub fn finite_count(&self) -> usize {
        self.points_m.iter().filter(|p| p.is_finite()).count()
    }
}
