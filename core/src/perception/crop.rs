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
//!
//! ## Straight from the depth image
//! A camera frame need not become a cloud first: [`crop_depth_points`] deprojects only what can
//! be inside the box and keeps the same points, bit for bit and in the same order, as cropping
//! [`DepthFrame::to_point_cloud`]'s cloud. A depth count maps to `z = count * depth_unit_m`, which
//! rises with the count, so the counts whose depth lies in `[min_z, max_z]` form one interval;
//! blocks of pixels with no count in it (the background beyond the box, holes) are passed over,
//! and so are the rows and blocks of columns whose rays pass beside the box at every depth of
//! that interval; the others are deprojected with the cloud's arithmetic and tested as cloud
//! points are.
//! It reads the 2-byte counts (0.2 MB at 424x240) instead of writing and reading back 12-byte
//! points (1.2 MB each way).

use glam::{Vec3, Vec3A};
use serde::{Deserialize, Serialize};

use super::voxel::PointRunBuilder;
use crate::depth::DepthFrame;
use crate::point_cloud::PointCloud;
use crate::time::Timestamp;

/// The axis-aligned crop box in the camera frame (x right, y down, z forward), metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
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
    ///
    /// A face is reached when the points' least (greatest) coordinate on its axis is within the
    /// tolerance of it: a running minimum and maximum of the points, compared with the faces once
    /// at the end, instead of six comparisons per point (the target's background test asks this
    /// of every segment; callgrind on `dorsal bench --frames 2`, 52 frames: `perceive` 889.7 ->
    /// 886.3 M instructions). A NaN coordinate reaches no face: it never replaces the minimum or
    /// the maximum.
    pub fn faces_reached(&self, points_m: impl IntoIterator<Item = Vec3>, tolerance_m: f32) -> u32 {
        let (mut least, mut greatest) = (Vec3A::INFINITY, Vec3A::NEG_INFINITY);
        for p in points_m {
            let q = Vec3A::from(p);
            least = Vec3A::select(q.cmplt(least), q, least);
            greatest = Vec3A::select(q.cmpgt(greatest), q, greatest);
        }
        let near_min = least.cmple(Vec3A::from(self.min_m) + tolerance_m).bitmask();
        let near_max = greatest.cmpge(Vec3A::from(self.max_m) - tolerance_m).bitmask();
        near_min.count_ones() + near_max.count_ones()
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
const _: () = assert!(CROP_BUFFER.is_power_of_two());

/// What the pipeline reads a frame from: a cloud (files, other sensors) or a depth image as the
/// camera delivers it (cropped without making the cloud, see the module docs).
#[derive(Clone, Copy, Debug)]
pub enum FrameInput<'a> {
    /// Points in the camera frame, metres.
    Cloud(&'a PointCloud),
    /// A Z16 depth image and its intrinsics.
    Depth(&'a DepthFrame),
}

impl<'a> From<&'a PointCloud> for FrameInput<'a> {
    fn from(cloud: &'a PointCloud) -> Self {
        Self::Cloud(cloud)
    }
}

impl<'a> From<&'a DepthFrame> for FrameInput<'a> {
    fn from(frame: &'a DepthFrame) -> Self {
        Self::Depth(frame)
    }
}

impl FrameInput<'_> {
    /// When the frame was captured.
    pub fn timestamp(&self) -> Timestamp {
        match self {
            Self::Cloud(cloud) => cloud.timestamp,
            Self::Depth(frame) => frame.timestamp,
        }
    }

    /// Points (pixels of a depth image) in the frame, kept or not.
    pub fn len(&self) -> usize {
        match self {
            Self::Cloud(cloud) => cloud.len(),
            Self::Depth(frame) => frame.z16.len(),
        }
    }

    /// True when the frame has no points at all.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The frame's points inside the box, in input (pixel) order; the same points either way.
    pub fn crop_points(&self, params: &CropBoxParams) -> Vec<Vec3> {
        match self {
            Self::Cloud(cloud) => crop_points(cloud, params),
            Self::Depth(frame) => crop_depth_points(frame, params),
        }
    }

    /// [`Self::crop_points`] handed to `kept` a buffer's worth at a time, in order, instead of
    /// collected; returns how many were kept. Not inlined, so that profiles show the crop as a
    /// stage of its own.
    #[inline(never)]
    pub(crate) fn crop_into(&self, params: &CropBoxParams, kept: &mut impl KeptPoints) -> usize {
        match self {
            Self::Cloud(cloud) => crop_cloud_into::<false>(cloud, params, kept).0,
            Self::Depth(frame) => crop_depth_into(frame, params, kept),
        }
    }
}

/// Where the crop puts the points it keeps: a buffer's worth at a time, in input order.
pub(crate) trait KeptPoints {
    /// Takes the next kept points.
    fn keep(&mut self, points_m: &[Vec3]);
}

impl KeptPoints for Vec<Vec3> {
    fn keep(&mut self, points_m: &[Vec3]) {
        self.extend_from_slice(points_m);
    }
}

/// The segmentation's crop goes straight into the voxel grid's runs
/// ([`super::segmentation`]): the 12-byte points of a frame's crop (0.2 MB for the paper's box)
/// are then neither written out nor read back.
impl KeptPoints for PointRunBuilder<false> {
    fn keep(&mut self, points_m: &[Vec3]) {
        self.feed(points_m);
    }
}

/// The points of [`crop_box`] without their source indices (what the segmentation needs).
/// Not inlined, so that profiles show the crop as a stage of its own.
#[inline(never)]
pub(crate) fn crop_points(cloud: &PointCloud, params: &CropBoxParams) -> Vec<Vec3> {
    crop_inner::<false>(cloud, params).0
}

/// The kept points and, with `INDICES`, their source indices (else an empty vector).
fn crop_inner<const INDICES: bool>(cloud: &PointCloud, params: &CropBoxParams) -> (Vec<Vec3>, Vec<u32>) {
    // Room for every point: no regrowth in the loop (untouched capacity costs no page faults).
    let mut points = Vec::with_capacity(if params.is_valid() { cloud.len() } else { 0 });
    let (_, indices) = crop_cloud_into::<INDICES>(cloud, params, &mut points);
    (points, indices)
}

/// The points of `cloud` in the box handed to `kept` (see [`KeptPoints`]), their number and,
/// with `INDICES`, their source indices (else an empty vector).
fn crop_cloud_into<const INDICES: bool>(
    cloud: &PointCloud,
    params: &CropBoxParams,
    kept: &mut impl KeptPoints,
) -> (usize, Vec<u32>) {
    if !params.is_valid() || u32::try_from(cloud.len()).is_err() {
        return (0, Vec::new());
    }
    let mut indices = Vec::with_capacity(if INDICES { cloud.len() } else { 0 });
    let mut count = 0usize;
    let (lo, hi) = (Vec3A::from(params.min_m), Vec3A::from(params.max_m));
    // Whether a pixel is kept changes along a row wherever depth noise moves it across a face of
    // the box, so a branch on it is often mispredicted. The loop has none: each point is written
    // to the next slot of a small buffer, which advances only when the point is inside (one SIMD
    // test of the three axes; the bounds are finite, so NaN and infinite coordinates fail), and
    // full buffers are flushed. This replaces a loop that tested depth first and branched on
    // each axis: fewer instructions (callgrind), but more time. Criterion `1_crop` medians on the
    // 2-core machine, branching -> branch-free: ball_on_table 162 -> 129 us, cap_on_can 114 -> 128
    // us, clutter_4_objects 147 -> 129 us, table_oblique 152 -> 136 us; `dorsal bench --repeat 3`
    // crop median 0.142-0.154 -> 0.119-0.123 ms. Blocks of 16 points passed over when none is
    // inside, as the depth crop does, were slower on clouds (`1_crop` 137-176 us against 126-138),
    // and so was a buffer per array instead of one shared slot (193-204 us against 130-157).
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
            kept.keep(&slot_points);
            if INDICES {
                indices.extend_from_slice(&slot_indices);
            }
            count += slot;
            slot = 0;
        }
    }
    kept.keep(&slot_points[..slot]);
    if INDICES {
        indices.extend_from_slice(&slot_indices[..slot]);
    }
    (count + slot, indices)
}

/// Pixels per block whose depth counts are tested together before any is deprojected.
const DEPTH_BLOCK_PX: usize = 16;

/// The depth counts `lo ..= hi` (`lo >= 1`) whose depth `count * unit_m` lies in
/// `[min_z_m, max_z_m]`; `None` when no count does. Exact: the depth rises with the count (a
/// product rounded to nearest is monotonic in each factor), so both ends are binary searches.
fn depth_count_range(unit_m: f32, min_z_m: f32, max_z_m: f32) -> Option<(u16, u16)> {
    let z_of = |count: u32| count as f32 * unit_m;
    // First count in 1 ..= u16::MAX whose depth satisfies `pred` (`pred` false then true).
    let first = |pred: &dyn Fn(f32) -> bool| -> u32 {
        let (mut lo, mut hi) = (1u32, u32::from(u16::MAX) + 1);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if pred(z_of(mid)) { hi = mid } else { lo = mid + 1 }
        }
        lo
    };
    let lo = first(&|z| z >= min_z_m);
    let hi = first(&|z| z > max_z_m) - 1;
    (lo <= hi && hi <= u32::from(u16::MAX)).then_some((lo as u16, hi as u16))
}

/// The points of the depth image `frame` inside the box: bit for bit and in the same order the
/// points `crop_points(&frame.to_point_cloud(), params)` keeps (see the module docs). An invalid
/// box keeps nothing. Not inlined, so that profiles show the crop as a stage of its own.
#[inline(never)]
pub fn crop_depth_points(frame: &DepthFrame, params: &CropBoxParams) -> Vec<Vec3> {
    let mut points = Vec::with_capacity(if params.is_valid() { frame.z16.len() } else { 0 });
    crop_depth_into(frame, params, &mut points);
    points
}

/// The points of [`crop_depth_points`] handed to `kept` (see [`KeptPoints`]); their number.
fn crop_depth_into(frame: &DepthFrame, params: &CropBoxParams, kept: &mut impl KeptPoints) -> usize {
    let k = &frame.intrinsics;
    let width = k.width_px as usize;
    let unit_m = frame.depth_unit_m;
    if !params.is_valid() || width == 0 {
        return 0;
    }
    let Some((count_lo, count_hi)) = depth_count_range(unit_m, params.min_m.z, params.max_m.z) else {
        return 0;
    };
    let count_span = count_hi - count_lo;
    // In the interval when `count - lo` (wrapping) is at most its span; 0 is below `lo`.
    let in_depth_range = |count: u16| count.wrapping_sub(count_lo) <= count_span;
    let (lo, hi) = (Vec3A::from(params.min_m), Vec3A::from(params.max_m));
    let depths_m = (f32::from(count_lo) * unit_m, f32::from(count_hi) * unit_m);
    // The ray factors of `to_point_cloud` (`Intrinsics::ray_x`), padded to whole blocks.
    let blocks_per_row = width.div_ceil(DEPTH_BLOCK_PX);
    let mut columns = vec![0.0f32; blocks_per_row * DEPTH_BLOCK_PX];
    for (u, rx) in columns.iter_mut().take(width).enumerate() {
        *rx = k.ray_x(u as f32);
    }
    // Blocks of columns that can reach the box's x range (the padding's factor 0 may say yes).
    let live_blocks: Vec<bool> = columns
        .chunks_exact(DEPTH_BLOCK_PX)
        .map(|rays| rays.iter().any(|&r| ray_may_reach(r, depths_m, lo.x, hi.x)))
        .collect();
    // The same write-always buffer as `crop_inner` (see there).
    let mut buffer = CropBuffer { points: [Vec3::ZERO; CROP_BUFFER], slot: 0, flushed: 0 };
    for (v, row) in frame.z16.chunks(width).enumerate() {
        let ry = k.ray_y(v as f32);
        if !ray_may_reach(ry, depths_m, lo.y, hi.y) {
            continue; // The row passes above or below the box.
        }
        let mut rays = columns.chunks_exact(DEPTH_BLOCK_PX).zip(&live_blocks);
        for counts in row.chunks(DEPTH_BLOCK_PX) {
            let Some((rays, &live)) = rays.next() else { break };
            if !live {
                continue; // Beside the box at every depth in range.
            }
            // The row's last block, when part, is padded with zero counts (no point).
            let mut block = [0u16; DEPTH_BLOCK_PX];
            block[..counts.len()].copy_from_slice(counts);
            if !block.iter().fold(false, |any, &c| any | in_depth_range(c)) {
                continue;
            }
            let mut xyz = [[0.0f32; DEPTH_BLOCK_PX]; 3];
            let mut keep = [false; DEPTH_BLOCK_PX];
            for i in 0..DEPTH_BLOCK_PX {
                let z = f32::from(block[i]) * unit_m;
                let (x, y) = (rays[i] * z, ry * z);
                xyz[0][i] = x;
                xyz[1][i] = y;
                xyz[2][i] = z;
                // A zero count is no point (NaN in the cloud), even when the box reaches z = 0.
                keep[i] = (x >= lo.x) & (x <= hi.x) & (y >= lo.y) & (y <= hi.y) & (z >= lo.z) & (z <= hi.z)
                    & (block[i] != 0);
            }
            if !keep.iter().fold(false, |any, &k| any | k) {
                continue; // In the depth range, but beside or above the box.
            }
            buffer.make_room(DEPTH_BLOCK_PX, kept);
            for i in 0..DEPTH_BLOCK_PX {
                buffer.push(Vec3::new(xyz[0][i], xyz[1][i], xyz[2][i]), keep[i]);
            }
        }
    }
    kept.keep(&buffer.points[..buffer.slot]);
    buffer.flushed + buffer.slot
}

/// Whether a pixel row or column of ray factor `ray` (`y / z` or `x / z`) can give a coordinate
/// `ray * z` in `[lo, hi]` at a depth `z` of the box's depth counts, whose depths run from
/// `depths_m.0` to `depths_m.1`. Exact for the rounded products `to_point_cloud` computes: a
/// product rounded to nearest is monotonic in each factor, so over those depths `ray * z` lies
/// between its values at the two ends (for either sign of `ray`). A NaN factor reaches nothing,
/// as its NaN coordinates are never inside. Skipping those rows and blocks, criterion
/// `1_crop_depth` (2-core machine, alternated runs): ball_on_table 111-136 -> 89-99 us,
/// cap_on_can 63-70 -> 45-49 us, clutter_4_objects 106-140 -> 75-86 us, table_oblique 130-136
/// -> 91-93 us.
fn ray_may_reach(ray: f32, depths_m: (f32, f32), lo: f32, hi: f32) -> bool {
    let (a, b) = (ray * depths_m.0, ray * depths_m.1);
    a.min(b) <= hi && a.max(b) >= lo
}

/// [`crop_depth_points`]'s buffer: every point is written to the next slot, which is taken only
/// when the point is kept; [`Self::make_room`] flushes the kept points to the output before a
/// block that might not fit.
struct CropBuffer {
    points: [Vec3; CROP_BUFFER],
    slot: usize,
    /// Points flushed so far.
    flushed: usize,
}

impl CropBuffer {
    /// Flushes the kept points to `out` unless `count` more slots are free.
    #[inline(always)]
    fn make_room(&mut self, count: usize, out: &mut impl KeptPoints) {
        if self.slot + count > CROP_BUFFER {
            out.keep(&self.points[..self.slot]);
            self.flushed += self.slot;
            self.slot = 0;
        }
    }

    /// Writes `p` to the next slot and takes it when `keep` (after [`Self::make_room`]).
    #[inline(always)]
    fn push(&mut self, p: Vec3, keep: bool) {
        // `slot < CROP_BUFFER` (`make_room` came first): the mask, a no-op, spares the compiler's
        // bounds check of every write.
        self.points[self.slot & (CROP_BUFFER - 1)] = p;
        self.slot += usize::from(keep);
    }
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

    /// A D435-sized frame of random counts: holes, the background beyond the box, runs inside it.
    fn random_depth_frame(seed: u64, width_px: u32, unit_m: f32) -> DepthFrame {
        let mut rng = crate::rng::SeededRng::new(seed);
        let k = crate::camera::Intrinsics { width_px, ..crate::camera::Intrinsics::D435_424X240 };
        let mut count = 0u16;
        let z16 = (0..k.pixel_count())
            .map(|_| {
                // Change the depth every few pixels, so that blocks are mixed and runs cross them.
                if rng.below(5) == 0 {
                    count = match rng.below(4) {
                        0 => 0,
                        1 => rng.below(usize::from(u16::MAX) + 1) as u16,
                        _ => (rng.uniform_range(0.05, 0.45) / f64::from(unit_m)) as u16,
                    };
                }
                count
            })
            .collect();
        DepthFrame::new(k, z16, unit_m, Timestamp::from_ns(5), 0).expect("valid frame")
    }

    #[test]
    fn depth_crop_keeps_exactly_the_points_of_the_cloud_crop() {
        let d = CropBoxParams::default();
        let boxes = [
            d,
            // Reaching z = 0 and behind the camera: a zero count is still no point.
            CropBoxParams { min_m: Vec3::new(-0.2, -0.2, -0.1), max_m: Vec3::new(0.2, 0.2, 0.3) },
            // Bounds on exact depth counts (1 mm units: 0.2 m is count 200).
            CropBoxParams { min_m: Vec3::new(-1.0, -1.0, 0.2), max_m: Vec3::new(1.0, 1.0, 0.25) },
            // Nearer than any count but zero reaches, and beyond every count.
            CropBoxParams { min_m: Vec3::new(-1.0, -1.0, 0.0), max_m: Vec3::new(1.0, 1.0, 0.0005) },
            CropBoxParams { min_m: Vec3::new(-1.0, -1.0, 70.0), max_m: Vec3::new(1.0, 1.0, 80.0) },
            // Narrow and off the optical axis, so that whole rows and blocks of columns miss it.
            CropBoxParams { min_m: Vec3::new(0.02, -0.06, 0.15), max_m: Vec3::new(0.05, -0.03, 0.3) },
            CropBoxParams { min_m: Vec3::new(-0.09, 0.01, 0.2), max_m: Vec3::new(-0.07, 0.011, 0.25) },
            CropBoxParams { min_m: Vec3::new(-0.001, -0.3, 0.1), max_m: Vec3::new(0.001, 0.3, 0.4) },
        ];
        // 424 px rows end in a part block; 416 do not.
        for (seed, width_px, unit_m) in [(1, 424, 0.001), (2, 416, 0.001), (3, 424, 0.000_125), (4, 424, 0.0011)] {
            let frame = random_depth_frame(seed, width_px, unit_m);
            let cloud = frame.to_point_cloud();
            for params in &boxes {
                let from_cloud = crop_points(&cloud, params);
                let from_depth = crop_depth_points(&frame, params);
                assert_eq!(from_depth.len(), from_cloud.len(), "{params:?}, unit {unit_m}");
                // Bit for bit, in the same order.
                assert!(from_depth.iter().zip(&from_cloud).all(|(a, b)| a.to_array().map(f32::to_bits)
                    == b.to_array().map(f32::to_bits)));
                assert_eq!(FrameInput::from(&frame).crop_points(params), from_cloud);
                // Cropped into the voxel grid's runs as the segmentation does: the grid of the
                // kept points, from either input.
                let grid = crate::perception::voxel::voxel_grid(&from_cloud, &Default::default());
                for input in [FrameInput::from(&frame), FrameInput::from(&cloud)] {
                    let mut runs = PointRunBuilder::<false>::new(&Default::default(), input.len());
                    assert_eq!(input.crop_into(params, &mut runs), from_cloud.len());
                    assert_eq!(runs.finish(), grid, "{params:?}, unit {unit_m}");
                }
            }
            assert!(crop_points(&cloud, &d).len() > 1_000, "the default box keeps points");
            assert_eq!(FrameInput::from(&frame).timestamp(), Timestamp::from_ns(5));
        }
    }

    #[test]
    fn rays_said_to_miss_the_box_miss_it_at_every_depth_count() {
        let mut rng = crate::rng::SeededRng::new(12);
        let (mut said_miss, mut said_reach) = (0, 0);
        for _ in 0..200 {
            let unit_m = [0.001f32, 0.000_125, 0.0011][rng.below(3)];
            let z0 = rng.uniform_range(0.05, 0.4) as f32;
            let Some((c0, c1)) = depth_count_range(unit_m, z0, z0 + rng.uniform_range(0.001, 0.3) as f32) else {
                continue;
            };
            let depths = (f32::from(c0) * unit_m, f32::from(c1) * unit_m);
            let lo = rng.uniform_range(-0.1, 0.1) as f32;
            let hi = lo + rng.uniform_range(0.0, 0.05) as f32;
            for _ in 0..20 {
                // Half the rays land next to a bound at some depth of the range (one ulp either side).
                let ray = if rng.below(2) == 0 {
                    rng.uniform_range(-1.2, 1.2) as f32
                } else {
                    let z = f32::from(c0 + rng.below(usize::from(c1 - c0) + 1) as u16) * unit_m;
                    let r = if rng.below(2) == 0 { lo / z } else { hi / z };
                    f32::from_bits((r.to_bits() as i64 + rng.below(3) as i64 - 1) as u32)
                };
                let reached = (c0..=c1).any(|c| (lo..=hi).contains(&(ray * (f32::from(c) * unit_m))));
                if ray_may_reach(ray, depths, lo, hi) {
                    said_reach += 1;
                } else {
                    assert!(!reached, "ray {ray} reaches [{lo}, {hi}] at counts {c0}..={c1}, unit {unit_m}");
                    said_miss += 1;
                }
            }
        }
        assert!(said_miss > 100 && said_reach > 100, "{said_miss} misses, {said_reach} reaches");
        assert!(!ray_may_reach(f32::NAN, (0.1, 0.2), -1.0, 1.0));
    }

    #[test]
    fn depth_count_range_brackets_the_counts_inside_the_depth_bounds() {
        assert_eq!(depth_count_range(0.001, 0.115, 0.365), Some((115, 365)));
        // Count 0 (no depth) is never in the range, even when the box reaches z = 0.
        assert_eq!(depth_count_range(0.001, -1.0, 0.0015), Some((1, 1)));
        assert_eq!(depth_count_range(0.001, -1.0, 0.0005), None);
        assert_eq!(depth_count_range(0.001, 70.0, 80.0), None);
        assert_eq!(depth_count_range(0.001, 0.0, 1e9), Some((1, u16::MAX)));
        for (unit, lo, hi) in [(0.001f32, 0.2f32, 0.3f32), (0.0011, 0.1, 0.2), (0.000_125, 0.3, 0.31)] {
            let (a, b) = depth_count_range(unit, lo, hi).expect("counts in range");
            let z = |c: u16| f32::from(c) * unit;
            assert!(z(a) >= lo && z(a - 1) < lo && z(b) <= hi && z(b + 1) > hi, "{unit} {lo} {hi}");
        }
    }

    #[test]
    fn faces_reached_counts_the_faces_some_point_comes_within_the_tolerance_of() {
        // The definition, one point and one face at a time.
        let by_point = |crop: &CropBoxParams, pts: &[Vec3], tol: f32| -> u32 {
            (0..3)
                .map(|a| {
                    u32::from(pts.iter().any(|p| p[a] <= crop.min_m[a] + tol))
                        + u32::from(pts.iter().any(|p| p[a] >= crop.max_m[a] - tol))
                })
                .sum()
        };
        let crop = CropBoxParams::default();
        let mut rng = crate::rng::SeededRng::new(11);
        let mut seen = [false; 7];
        for case in 0..400 {
            let n = rng.below(12);
            let pts: Vec<Vec3> = (0..n)
                .map(|_| {
                    let mut p = Vec3::from_array(std::array::from_fn(|a| {
                        let (lo, hi) = (crop.min_m[a], crop.max_m[a]);
                        // Mostly near the faces, so that the tolerance decides.
                        let t = rng.uniform_range(-0.05, 1.05) as f32;
                        lo + t * (hi - lo)
                    }));
                    match rng.below(12) {
                        0 => p[rng.below(3)] = f32::NAN,
                        1 => p[rng.below(3)] = f32::INFINITY,
                        2 => p[rng.below(3)] = f32::NEG_INFINITY,
                        3 => p = crop.min_m + 0.004, // Exactly at the tolerance of three faces.
                        _ => {}
                    }
                    p
                })
                .collect();
            let tol = [0.0, 0.004, 0.02][case % 3];
            let faces = crop.faces_reached(pts.iter().copied(), tol);
            assert_eq!(faces, by_point(&crop, &pts, tol), "case {case}: {pts:?}, tolerance {tol}");
            seen[faces as usize] = true;
        }
        assert!(seen[0] && seen[2] && seen[4], "the cases cover few and many faces: {seen:?}");
        assert_eq!(crop.faces_reached([Vec3::NAN; 3], 1.0), 0);
    }

    #[test]
    fn empty_and_inverted_boxes_keep_nothing() {
        let cloud = PointCloud::unorganized(vec![Vec3::new(0.0, 0.0, 0.2)]);
        let d = CropBoxParams::default();
        let inverted = CropBoxParams { min_m: d.max_m, max_m: d.min_m };
        assert!(crop_box(&cloud, &inverted).is_empty());
        assert!(crop_box(&PointCloud::unorganized(vec![]), &d).is_empty());
        let frame = random_depth_frame(6, 424, 0.001);
        assert!(crop_depth_points(&frame, &inverted).is_empty());
        let intrinsics = crate::camera::Intrinsics { width_px: 0, ..frame.intrinsics };
        let zero_width = DepthFrame { intrinsics, ..frame };
        assert!(crop_depth_points(&zero_width, &d).is_empty());
    }
}
