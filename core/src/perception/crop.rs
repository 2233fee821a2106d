//! Crop box: the paper's "scene" (section 2.3), the only part of the depth data the pipeline
//! looks at.
//!
//! The paper confines the acquisition volume to a box of 150 x 150 x 250 mm placed 115 mm in front
//! of the camera along its z axis (the D435 cannot resolve nearer depth, about 84 mm at 424x240,
//! and the prosthesis fingers enter the view there; facts.md "Depth camera" and "Perception
//! pipeline"). A point is kept when `min_m <= p <= max_m` holds on every axis (bounds inclusive)
//! and all its coordinates are finite; NaN ("no point") and infinite points are dropped.
//!
//! The crop keeps, for every kept point, its index in the input cloud (for an organized cloud this
//! is the pixel index `v * width + u`), so later stages can go back to the image grid.

use glam::{Vec3, Vec3A};
use serde::{Deserialize, Serialize};

use crate::point_cloud::PointCloud;

/// The axis-aligned crop box in the camera frame (x right, y down, z forward), metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CropBoxParams {
    /// Lower corner, metres.
    pub min_m: Vec3,
    /// Upper corner, metres.
    pub max_m: Vec3,
}

impl Default for CropBoxParams {
    /// The paper's scene (section 2.3): 150 x 150 mm across the optical axis (x, y in
    /// [-0.075, 0.075] m) and 250 mm deep starting 115 mm in front of the camera (z in
    /// [0.115, 0.365] m). robin uses a wider, shallower box (x, y in [-0.10, 0.10], z in
    /// [0.115, 0.315]); the paper describes what was evaluated, so it is the default.
    fn default() -> Self {
        Self { min_m: Vec3::new(-0.075, -0.075, 0.115), max_m: Vec3::new(0.075, 0.075, 0.365) }
    }
}

impl CropBoxParams {
    /// How many of the box's six faces the points reach, each within `tolerance_m` (a segment
    /// that reaches several extends across the scene, as a support surface does).
    pub fn faces_reached(&self, points_m: impl IntoIterator<Item = Vec3>, tolerance_m: f32) -> u32 {
        let mut faces = [false; 6];
        for p in points_m {
            for a in 0..3 {
                faces[2 * a] |= p[a] <= self.min_m[a] + tolerance_m;
                faces[2 * a + 1] |= p[a] >= self.max_m[a] - tolerance_m;
            }
        }
        faces.iter().filter(|&&f| f).count() as u32
    }
}

impl CropBoxParams {
    /// True when `p_m` is finite and inside the box (bounds inclusive).
    pub fn contains(&self, p_m: Vec3) -> bool {
        p_m.is_finite()
            && p_m.x >= self.min_m.x
            && p_m.x <= self.max_m.x
            && p_m.y >= self.min_m.y
            && p_m.y <= self.max_m.y
            && p_m.z >= self.min_m.z
            && p_m.z <= self.max_m.z
    }

    /// True when the box has a positive, finite extent on every axis.
    pub fn is_valid(&self) -> bool {
        self.min_m.is_finite() && self.max_m.is_finite() && self.min_m.cmplt(self.max_m).all()
    }
}

/// The points inside the crop box, in input order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CroppedCloud {
    /// The kept points, metres (all finite).
    pub points_m: Vec<Vec3>,
    /// `source_indices[i]` is the index of `points_m[i]` in the input cloud (the pixel index
    /// `v * width + u` for an organized cloud).
    pub source_indices: Vec<u32>,
}

impl CroppedCloud {
    /// Number of kept points.
    pub fn len(&self) -> usize {
        self.points_m.len()
    }

    /// True when nothing was kept.
    pub fn is_empty(&self) -> bool {
        self.points_m.is_empty()
    }
}

/// Keeps the finite points of `cloud` inside the box. An invalid box (non-finite or empty on
/// some axis) or a cloud with more than `u32::MAX` slots keeps nothing.
pub fn crop_box(cloud: &PointCloud, params: &CropBoxParams) -> CroppedCloud {
    let (points_m, source_indices) = crop_inner::<true>(cloud, params);
    CroppedCloud { points_m, source_indices }
}

/// Points in [`crop_inner`]'s buffer (3 KiB, on the stack).
const CROP_BUFFER: usize = 256;

/// The points of [`crop_box`] without their source indices (what the segmentation needs).
/// Not inlined, so that profiles show the crop as a stage of its own.
#[inline(never)]
pub(crate) fn crop_points(cloud: &PointCloud, params: &CropBoxParams) -> Vec<Vec3> {
    crop_inner::<false>(cloud, params).0
}

/// The kept points and, with `INDICES`, their source indices (else an empty vector).
fn crop_inner<const INDICES: bool>(cloud: &PointCloud, params: &CropBoxParams) -> (Vec<Vec3>, Vec<u32>) {
    if !params.is_valid() || u32::try_from(cloud.len()).is_err() {
        return (Vec::new(), Vec::new());
    }
    // Room for every point: no regrowth in the loop (untouched capacity costs no page faults).
    let mut points = Vec::with_capacity(cloud.len());
    let mut indices = Vec::with_capacity(if INDICES { cloud.len() } else { 0 });
    let (lo, hi) = (Vec3A::from(params.min_m), Vec3A::from(params.max_m));
    // Whether a pixel is kept changes along a row wherever depth noise moves it across a face of
    // the box, so a branch on it is often mispredicted. The loop has none: each point is written
    // to the next slot of a small buffer, which advances only when the point is inside (one SIMD
    // test of the three axes; the bounds are finite, so NaN and infinite coordinates fail), and
    // full buffers are flushed. This replaces a loop that tested depth first and branched on
    // each axis: fewer instructions (callgrind), but more time. Criterion `1_crop` medians on the
    // 2-core machine, branching -> branch-free: ball_on_table 162 -> 129 us, cap_on_can 114 -> 128
    // us, clutter_4_objects 147 -> 129 us, table_oblique 152 -> 136 us; `dorsal bench --repeat 3`
    // crop median 0.142-0.154 -> 0.119-0.123 ms.
    let mut slot_points = [Vec3::ZERO; CROP_BUFFER];
    let mut slot_indices = [0u32; CROP_BUFFER];
    let mut slot = 0usize;
    for (i, &p) in cloud.points_m.iter().enumerate() {
        let q = Vec3A::from(p);
        let inside = (q.cmpge(lo) & q.cmple(hi)).all();
        slot_points[slot] = p;
        if INDICES {
            slot_indices[slot] = i as u32;
        }
        slot += usize::from(inside);
        if slot == CROP_BUFFER {
            points.extend_from_slice(&slot_points);
            if INDICES {
                indices.extend_from_slice(&slot_indices);
            }
            slot = 0;
        }
    }
    points.extend_from_slice(&slot_points[..slot]);
    if INDICES {
        indices.extend_from_slice(&slot_indices[..slot]);
    }
    (points, indices)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_points_inside_inclusive_bounds_and_their_source_indices() {
        let params = CropBoxParams::default();
        let points = vec![
            Vec3::new(0.0, 0.0, 0.2),      // inside
            Vec3::new(0.0, 0.0, 0.1),      // too near
            Vec3::new(0.076, 0.0, 0.2),    // too far right
            Vec3::new(-0.075, 0.075, 0.115), // on the lower/upper bounds: inside
            Vec3::new(0.0, 0.0, 0.366),    // too far
            Vec3::new(0.0, -0.08, 0.3),    // too high
            Vec3::new(0.01, 0.02, 0.365),  // on the far face: inside
        ];
        let out = crop_box(&PointCloud::unorganized(points.clone()), &params);
        assert_eq!(out.source_indices, vec![0, 3, 6]);
        assert_eq!(out.points_m, vec![points[0], points[3], points[6]]);
    }

    #[test]
    fn large_clouds_keep_exactly_the_points_inside_in_order() {
        // More points than the loop's buffer holds, kept and dropped in runs of every length.
        let mut rng = crate::rng::SeededRng::new(8);
        let params = CropBoxParams::default();
        let points: Vec<Vec3> = (0..20_000)
            .map(|i| match i % 13 {
                0 => Vec3::NAN,
                1 => Vec3::new(0.0, f32::INFINITY, 0.2),
                _ => Vec3::new(
                    rng.uniform_range(-0.1, 0.1) as f32,
                    rng.uniform_range(-0.1, 0.1) as f32,
                    rng.uniform_range(0.0, 0.5) as f32,
                ),
            })
            .collect();
        let cloud = PointCloud::unorganized(points.clone());
        let out = crop_box(&cloud, &params);
        let expected: Vec<(u32, Vec3)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| params.contains(**p))
            .map(|(i, p)| (i as u32, *p))
            .collect();
        assert!(expected.len() > 1_000);
        assert_eq!(
            out.points_m,
            expected.iter().map(|e| e.1).collect::<Vec<_>>()
        );
        assert_eq!(
            out.source_indices,
            expected.iter().map(|e| e.0).collect::<Vec<_>>()
        );
        assert_eq!(crop_points(&cloud, &params), out.points_m);
    }

    #[test]
    fn drops_nan_and_infinite_points_even_with_an_infinite_box() {
        let points = vec![
            Vec3::new(f32::NAN, 0.0, 0.2),
            Vec3::new(0.0, f32::INFINITY, 0.2),
            Vec3::new(0.0, 0.0, f32::NEG_INFINITY),
            Vec3::new(0.0, 0.0, 0.2),
        ];
        let cloud = PointCloud::unorganized(points);
        assert_eq!(crop_box(&cloud, &CropBoxParams::default()).source_indices, vec![3]);
        // A box with infinite bounds is invalid and keeps nothing rather than letting inf through.
        let open = CropBoxParams { min_m: Vec3::splat(f32::NEG_INFINITY), max_m: Vec3::splat(f32::INFINITY) };
        assert!(crop_box(&cloud, &open).is_empty());
    }

    #[test]
    fn organized_cloud_keeps_pixel_indices() {
        let width = 4u32;
        let height = 3u32;
        let mut points = vec![Vec3::NAN; 12];
        points[5] = Vec3::new(0.0, 0.0, 0.2); // pixel (u=1, v=1)
        points[11] = Vec3::new(0.01, 0.01, 0.3); // pixel (u=3, v=2)
        let cloud = PointCloud::organized(points, width, height).expect("sizes match");
        let out = crop_box(&cloud, &CropBoxParams::default());
        assert_eq!(out.source_indices, vec![5, 11]);
    }

    #[test]
    fn empty_and_inverted_boxes_keep_nothing() {
        let cloud = PointCloud::unorganized(vec![Vec3::new(0.0, 0.0, 0.2)]);
        let d = CropBoxParams::default();
        let inverted = CropBoxParams { min_m: d.max_m, max_m: d.min_m };
        assert!(crop_box(&cloud, &inverted).is_empty());
        assert!(crop_box(&PointCloud::unorganized(vec![]), &d).is_empty());
    }
}
