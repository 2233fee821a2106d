//! The segmentation half of the paper's perception pipeline (section 2.3, Figure 3A): crop box,
//! voxel grid, voxel normals, VCCS supervoxels and LCCP, from one depth frame's cloud to the
//! labelled segments that target selection ([`super::target`]) chooses from.
//!
//! ## Two resolutions
//! VCCS separates the voxel resolution `R_voxel`, the scale of the adjacency graph and the voxel
//! normals, from the seed resolution `R_seed`, the size of the supervoxels (Papon et al. CVPR
//! 2013, section 3), and LCCP only ever looks at supervoxels (Stein et al. CVPR 2014): neither
//! needs the 2 mm voxels the fits see. With `vccs_voxel_m > voxel.leaf_m` (the default, 4 mm)
//! the voxels are grouped again into cells of `vccs_voxel_m` ([`super::voxel::coarse_grid`]: each
//! 2 mm voxel in the 4 mm cell that contains it, counting once); adjacency, normals, supervoxels
//! and LCCP run on the cells, and every voxel takes its cell's supervoxel, segment and normal. Each supervoxel's plane normal, which
//! LCCP compares, is fitted to its 2 mm voxels
//! ([`super::supervoxel::plane_normals_of_points`]): a supervoxel of 8-9 mm spans too few cells
//! for a plane. The minimum segment size counts 2 mm voxels, as before. `vccs_voxel_m <=
//! voxel.leaf_m` runs the stages on the voxel grid itself (the result is then identical to the
//! single-resolution pipeline). See [`DEFAULT_VCCS_VOXEL_M`] for the measured choice.
//!
//! Each stage is a pure function of its input and its `...Params`; see the stage modules for the
//! maths and the sources of the defaults: [`super::crop`], [`super::voxel`], [`super::normals`],
//! [`super::supervoxel`], [`super::lccp`]. Degenerate input (an empty cloud, no finite point,
//! nothing in the crop box, fewer voxels than the smallest segment) gives an empty
//! [`Segmentation`].

use std::time::Instant;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::collect_reserved;
use super::crop::{CropBoxParams, FrameInput};
use super::lccp::{LccpParams, lccp};
use super::normals::{NormalParams, estimate_normals};
use super::supervoxel::{SupervoxelParams, Supervoxels, plane_normals_and_residual_of_points, supervoxels, supervoxels_with_mean_normals};
use super::normals::plane_fit;
use crate::geometry::outer_product_sums;
use super::voxel::{PointRunBuilder, VoxelAdjacency, VoxelGrid, VoxelGridParams, VoxelKey, coarse_grid, voxel_adjacency};
#[cfg(test)]
use crate::{camera::Intrinsics, point_cloud::PointCloud, rng::SeededRng};

#[cfg(test)]
#[path = "synthetic_scene.rs"]
pub(crate) mod synthetic_scene;

/// Parameters of every segmentation stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SegmentationParams {
    /// Crop box (the paper's scene).
    pub crop: CropBoxParams,
    /// Voxel grid (the points the fits see).
    pub voxel: VoxelGridParams,
    /// VCCS voxel resolution `R_voxel`, metres: the edge of the cells that adjacency, normals,
    /// supervoxels and LCCP work on (see the module docs). At most `voxel.leaf_m` (or not
    /// finite) runs them on the voxel grid itself.
    pub vccs_voxel_m: f32,
    /// Voxel normals.
    pub normals: NormalParams,
    /// Supervoxels (VCCS).
    pub supervoxel: SupervoxelParams,
    /// LCCP.
    pub lccp: LccpParams,
    /// When to redo a coarse-grid segmentation on the voxel grid.
    pub fallback: FallbackParams,
}

/// The check that guards a coarse VCCS grid, applied by [`super::pipeline::perceive`] to the
/// chosen target when `vccs_voxel_m > voxel.leaf_m`: when the target looks like a support
/// surface merged with an object standing on it ([`is_merged_support`]), the segmentation is
/// redone on cells of `retry_vccs_voxel_m` and, when that target still looks merged, on the
/// voxel grid itself (`vccs_voxel_m = voxel.leaf_m`), the target chosen again each time
/// ([`Segmentation::refined_vccs_voxel_m`]). A coarse cell can bridge the concave crease where a
/// thin object meets the table (the 25 mm pill box seen from 20 deg elevation), and LCCP then
/// merges both; finer cells resolve the crease. Measured effect: see [`DEFAULT_VCCS_VOXEL_M`].
///
/// Why 3 mm before 2 mm: a face seen at a grazing angle is sampled in depth steps of several
/// millimetres (one pixel is 1 mm across at 0.23 m, and a face at 10-15 deg to the rays moves
/// 4-6 mm in depth per pixel), which 2 mm voxels no longer join to the face beside it. Seen from
/// 0.28 m at wrist -45 deg the pill box's top face came out of the 2 mm segmentation as a strip
/// of 69 voxels apart from the end face, and the strip (a 7 mm "face") was the target; 3 mm
/// cells keep the box whole (a 64 x 25 mm face). Over `dorsal render` + `dorsal fit` views of
/// the 26 Table 1 targets at 0.16-0.36 m and wrist -90..90 deg (1430 views) the retry fires on 2
/// and mends both, and changes no `dorsal eval` frame.
///
/// `split_support` applies [`super::support_split`] after the retries (on any grid) when the
/// target reaches `min_crop_faces` crop faces (it may be a support): to the target and to every
/// segment within the target rule's aim margin of the aim point. On those 1430 views it splits
/// 3 and mends 3 (the matches box from 0.34 m, the mini milk carton from 0.32 m at full
/// pronation, the pill box from 0.20 m, where the target had been the table, a 150 mm cuboid)
/// and breaks none (with the retry, over the render seeds 7, 8 and 9: 1412 -> 1416, 1418 ->
/// 1418, 1415 -> 1418); on `dorsal eval` it splits 2 of 520 frames and mends one (a frame of the
/// mini milk carton whose target had been the table). On random objects on a table the retry and
/// the split raise pure targets from 97.2 % to 99.6 %, 99.8 % with the split's support share of a
/// quarter (`random_object_sweep` in `pipeline.rs`): there a far piece of the table, cut off
/// behind a thin tube merged into the near table, has the centroid nearest the axis, which is
/// why segments under the aim are tried too.
/// The off-aim retry (`off_aim_retry_distance_m`, after the split and only when it split
/// nothing) catches a merge that is no support: a target whose centroid lies far from the aim
/// while the aim passes over it, as a spray cap merged with its can across the step at the can's
/// shoulder. On the 1430 views it fires on 9-14 per seed and lifts them from 1416, 1418 and 1418
/// to 1423, 1427 and 1425 (5 of the cap's 7 merges of seed 7 mended, nothing broken); on
/// `dorsal eval` it fires on 1 of 520 frames and raises target hits from 99.6 to 99.8 %; in the
/// clutter sweep of `pipeline.rs` pure targets from 98.7 to 99.0 % (99.6 % right kinds); random
/// objects and the real captures are unchanged. Run before the split instead (and never on a
/// target that may be a support) it caught fewer caps (1421, 1424, 1424: the far ones reach two
/// crop faces); run on supports too it took a fragment of the matchbox instead of splitting it.
/// Measured and not kept: trying the segments under the aim whatever the target (1416, 1419
/// and 1419 of the 1430 views, but splits on 2 % of them and on 3 % of the `dorsal eval` frames,
/// each 0.1-0.5 ms, and the single-run `dorsal bench` p99 then passed 6 ms in 11 of 28 runs
/// against 2 of 28), and splitting only the target (1416, 1418, 1418; the tubes stay merged).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FallbackParams {
    /// Check at all (the retries only on a coarse grid, the split on any).
    pub enabled: bool,
    /// Fewest crop-box faces a merged support reaches.
    pub min_crop_faces: u32,
    /// A voxel within this distance of a crop-box face reaches it, metres.
    pub crop_face_tolerance_m: f32,
    /// A voxel this near the support plane (metres) is on the support.
    pub max_planar_thickness_m: f32,
    /// A voxel farther than this from the support plane (metres) is on an object.
    pub min_clearance_m: f32,
    /// Least share of the segment's voxels on the support plane (the retry's test; the split has
    /// its own, `split_min_support_fraction`).
    pub min_support_fraction: f32,
    /// Fewest voxels off the support plane.
    pub min_object_voxels: u32,
    /// Most crop-box faces the voxels off the support plane may reach: an object standing on a
    /// support lies inside the box, while a long object lying across it (a tube, a wallet) reaches
    /// the faces with its sides too, and is no merged support.
    pub max_object_crop_faces: u32,
    /// Trimmed refits of the support plane (see the module docs).
    pub trim_iterations: u32,
    /// VCCS cell edge of the first retry, metres: a merged target is segmented again on these
    /// cells, and only when that target still looks merged on the voxel grid itself. Skipped
    /// unless between the voxel leaf and `vccs_voxel_m`.
    pub retry_vccs_voxel_m: f32,
    /// When the target reaches the crop box's faces, split it, or a segment under the aim, where
    /// one is a support with objects on it ([`super::support_split`]); on any grid.
    pub split_support: bool,
    /// Least share of a split segment's voxels on its support plane (the split's own
    /// `min_support_fraction`; see the default).
    pub split_min_support_fraction: f32,
    /// A target on coarse cells whose centroid lies farther than this from the aim point (on the
    /// camera X'Y' plane, metres) while the aim passes over it (within the target rule's aim
    /// margin of its footprint), and which the support split left whole, is segmented again on
    /// `retry_vccs_voxel_m` cells: it may be two parts merged across a step, as a cap on its can
    /// is. A very large value (`1e9`) turns the check off.
    pub off_aim_retry_distance_m: f32,
    /// The finer segmentation of an off-aim target is kept only when its target lies at least
    /// this much nearer the aim point, metres (a part was split off); else the coarse one stays.
    pub off_aim_min_gain_m: f32,
    /// A first segmentation whose [`Segmentation::plane_residual_m`] exceeds this, metres, has its
    /// supervoxels and LCCP redone with seeds of `noisy_seed_resolution_m` before anything else
    /// (the depth is noisier than the D435's, and the configured seeds break objects into
    /// fragments); the cells, adjacency and normals are shared ([`segment_checking_noise`]). A
    /// very large value (`1e9`) turns it off.
    pub noisy_plane_residual_m: f32,
    /// The seed resolution for noisy depth, metres (used only when above the configured one).
    pub noisy_seed_resolution_m: f32,
}

impl Default for FallbackParams {
    /// The same geometry as target selection's background surfaces
    /// ([`super::target::TargetParams`], whose defaults give the sources): 2 crop faces (a
    /// surface cut on two sides extends across the scene), 4 mm tolerance (two voxels), 3 mm
    /// on-plane distance (three times the depth noise plus voxel rounding of a flat surface),
    /// 5 mm clearance (`min_clearance_m` there). Own choices: a support holds at least half of
    /// a merged segment (the table holds 78 % of the merged 20 deg pill-box segment); 100 off-plane
    /// voxels = twice LCCP's minimum segment (50 voxels, robin), so noise on a table never
    /// counts as an object; 3 trimmed refits (they catch the 20 deg merge of the tests);
    /// `max_object_crop_faces = 1`, one fewer than a support reaches (without it the check fired
    /// on every frame of paper tube 05 and wallet 14: see [`DEFAULT_VCCS_VOXEL_M`]).
    /// `split_min_support_fraction = 0.25`: the split has its own test that a convex object
    /// passes (nothing of it lies in front of its plane, [`super::support_split`]), so the support
    /// may hold less than half of the segment, as when objects in clutter are merged with the
    /// table between them (27 % of one such target of the clutter sweep). Against a half: random
    /// objects 99.6 -> 99.8 % pure targets over 1200 views, in clutter 98.5 -> 98.7 % over 1146;
    /// `dorsal eval` and the 1430-view pose sweeps (seeds 7-9) identical.
    /// `off_aim_retry_distance_m = 0.02`, `off_aim_min_gain_m = 0.01`: a 34 mm spray cap merged
    /// with its 53 mm can has its target's centroid 34 mm from the aim at the cap, the cap alone
    /// 1-2 mm; every `dorsal eval` target lies within 7 mm of the aim, so the check costs nothing
    /// there. A large object aimed off its centre fires it to no gain: the 3 mm segmentation
    /// (about 1.3 ms on the 2-core machine for box 01; the crop and the 2 mm grid are not redone,
    /// `resegment`) is spent and dropped.
    /// `noisy_plane_residual_m = 0.8 mm`, `noisy_seed_resolution_m = 12 mm`, measured in session 13
    /// (the sweeps of `pipeline.rs` with `SWEEP_SIGMA_M`): the median plane residual of a frame is
    /// at most 0.52 mm on the 520 `dorsal eval` frames, 0.16-0.72 mm on Table 1 scenes from
    /// 0.16-0.36 m (the D435's 0.2-1.0 mm of noise), 0.18-0.39 mm on the real captures, and
    /// 0.41-0.82 / 0.62-1.02 / 0.78-1.17 mm on random objects with 1.0 / 1.5 / 2.0 mm of noise.
    /// With the check, at 2 mm of noise 98.0 % of those targets are pure and 98.8 % of the kinds
    /// right (clutter: 97.3 % and 98.5 %), against 89.6 % and 95.8 % (87.3 %, 95.5 %) with robin's
    /// 8 mm seeds alone; at the D435's noise nothing fires, where 8 mm stays better on the
    /// smallest boxes (the 25 mm pill box's face splits into strips with 12 mm, see the README).
    fn default() -> Self {
        Self {
            enabled: true,
            min_crop_faces: 2,
            crop_face_tolerance_m: 0.004,
            max_planar_thickness_m: 0.003,
            min_clearance_m: 0.005,
            min_support_fraction: 0.5,
            min_object_voxels: 100,
            max_object_crop_faces: 1,
            trim_iterations: 3,
            retry_vccs_voxel_m: 0.003,
            split_support: true,
            split_min_support_fraction: 0.25,
            off_aim_retry_distance_m: 0.02,
            off_aim_min_gain_m: 0.01,
            noisy_plane_residual_m: 0.0008,
            noisy_seed_resolution_m: 0.012,
        }
    }
}

impl FallbackParams {
    /// True when `points_m` reach at least `min_crop_faces` faces of `crop` (within
    /// `crop_face_tolerance_m`): they extend across the scene, as a support does.
    pub fn spans_crop(&self, crop: &CropBoxParams, points_m: impl IntoIterator<Item = Vec3>) -> bool {
        crop.faces_reached(points_m, self.crop_face_tolerance_m) >= self.min_crop_faces
    }
}

impl SegmentationParams {
    /// True when adjacency, normals, supervoxels and LCCP run on cells coarser than the voxel
    /// grid (`vccs_voxel_m` finite and above `voxel.leaf_m`), false when on the voxels themselves.
    pub fn segments_on_cells(&self) -> bool {
        self.vccs_voxel_m.is_finite() && self.vccs_voxel_m > self.voxel.leaf_m
    }
}

impl Default for SegmentationParams {
    /// The stages' defaults; `vccs_voxel_m`: see [`DEFAULT_VCCS_VOXEL_M`].
    fn default() -> Self {
        Self {
            crop: CropBoxParams::default(),
            voxel: VoxelGridParams::default(),
            vccs_voxel_m: DEFAULT_VCCS_VOXEL_M,
            normals: NormalParams::default(),
            supervoxel: SupervoxelParams::default(),
            lccp: LccpParams::default(),
            fallback: FallbackParams::default(),
        }
    }
}

/// Wall-clock time of the stages of one [`segment`] call, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SegmentationTimings {
    /// Crop box, with the kept points summed into the voxel grid's runs (see
    /// [`super::pipeline::StageTimings::crop_ms`]).
    pub crop_ms: f64,
    /// Voxel grid: the sort of the runs into voxels.
    pub voxel_ms: f64,
    /// Adjacency, normals, supervoxels and LCCP.
    pub segment_ms: f64,
}

impl std::ops::AddAssign for SegmentationTimings {
    /// Stage by stage: the time of a segmentation redone on finer cells adds to the first's.
    fn add_assign(&mut self, other: Self) {
        self.crop_ms += other.crop_ms;
        self.voxel_ms += other.voxel_ms;
        self.segment_ms += other.segment_ms;
    }
}

/// One kept LCCP segment.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// LCCP region label (regions are numbered before the size filter, so labels of kept
    /// segments are increasing but not necessarily consecutive).
    pub label: u32,
    /// Its voxels, indices into [`Segmentation::voxels_m`], increasing.
    pub indices: Vec<u32>,
    /// Mean of its voxel centroids, metres (camera frame).
    pub centroid_m: Vec3,
}

impl Segment {
    /// The segment `label` of the voxels `indices` (into `voxels_m`), with their mean as centroid.
    pub fn new(label: u32, indices: Vec<u32>, voxels_m: &[Vec3]) -> Self {
        Self { label, centroid_m: Self::centroid_of(&indices, voxels_m), indices }
    }

    /// Mean of the voxels `indices` of `voxels_m` (zero for none), metres.
    pub fn centroid_of(indices: &[u32], voxels_m: &[Vec3]) -> Vec3 {
        let sum: Vec3 = indices.iter().filter_map(|&i| voxels_m.get(i as usize)).copied().sum();
        sum / indices.len().max(1) as f32
    }
}

/// The result of [`segment`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Segmentation {
    /// Points inside the crop box.
    pub points_in_crop: usize,
    /// Voxel centroids, metres (camera frame), sorted by voxel key.
    pub voxels_m: Vec<Vec3>,
    /// The rest of the voxel grid beside `voxels_m`: each voxel's key and point count, kept so
    /// that [`resegment`] runs VCCS and LCCP again on other cells without cropping and
    /// voxelising the frame again. Not serialised (a recording carries the centroids only); a
    /// deserialised segmentation cannot be segmented again.
    #[serde(skip)]
    pub(crate) voxel_keys: Vec<VoxelKey>,
    /// See `voxel_keys`.
    #[serde(skip)]
    pub(crate) voxel_point_counts: Vec<u32>,
    /// Voxel normals, unit and facing the camera, or NaN.
    pub normals: Vec<Vec3>,
    /// Segment label of each voxel (`u32::MAX` = in no kept segment).
    pub voxel_labels: Vec<u32>,
    /// The kept segments, by increasing label.
    pub segments: Vec<Segment>,
    /// Number of supervoxels.
    pub supervoxel_count: usize,
    /// The median over the supervoxels of the RMS distance of their 2 mm voxels to their plane,
    /// metres: a measure of the depth noise
    /// ([`super::supervoxel::plane_normals_and_residual_of_points`]). Only on coarse VCCS cells
    /// (the default), else `None`. [`super::pipeline::perceive`] reports the first
    /// segmentation's, the one with the configured seeds.
    #[serde(default)]
    pub plane_residual_m: Option<f32>,
    /// The seed resolution (metres) the segmentation was redone with because the depth looked
    /// noisy ([`FallbackParams::noisy_plane_residual_m`], set by [`super::pipeline::perceive`]);
    /// `None` when the configured seeds were kept.
    #[serde(default)]
    pub noisy_seed_resolution_m: Option<f32>,
    /// The VCCS cell edge (metres) of the finer grid a coarse-grid segmentation was last redone
    /// on, and kept, because its target looked like a support merged with an object or like parts
    /// merged off the aim ([`FallbackParams`], set by [`super::pipeline::perceive`]); `None` when
    /// the first segmentation was kept.
    pub refined_vccs_voxel_m: Option<f32>,
    /// True when the target segment was a support with objects on it, split into the support
    /// and the clusters in front of it ([`super::support_split`], set by
    /// [`super::pipeline::perceive`]).
    pub support_split: bool,
    /// Stage times.
    pub timings: SegmentationTimings,
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Default VCCS voxel resolution, metres (see [`SegmentationParams::vccs_voxel_m`]): 4 mm cells
/// of the 2 mm voxel grid for adjacency, normals, supervoxels and LCCP (seed resolution 8 mm as
/// robin's), labels carried back to the 2 mm voxels, so the fits still see robin's 2 mm points;
/// with the merged-support check ([`FallbackParams`]) on.
///
/// Measured 2026-12-12 (2-core machine; instructions per frame inside `perceive` by callgrind over
/// `dorsal bench --frames 2`, 52 frames; `sweep_scenes` = views of the synthetic scenes segmented
/// right; `dorsal eval` = model kind / target hit / grasping-dimension error median, p90 against
/// each frame's true dimension over 520 frames, and object 13's p90 against the true dimension and
/// against Table 1; real captures of `data/pcl` with the README's crop boxes and aim points):
///
/// | `vccs_voxel_m` | instructions | `sweep_scenes` | `dorsal eval` | object 13 p90 (true / Table 1) | milk carton | mug |
/// |---|---|---|---|---|---|---|
/// | 2 mm | 21.9 M | 211/224 | 100 % / 99.8 % / 0.11, 0.28 mm | 6.0 / 5.9 mm | cuboid 47 x 34 x 60 mm (a part) | cylinder 84.3 mm |
/// | 4 mm, no check | 16.8 M | 210/224 | 100 % / 99.4 % / 0.12, 0.30 mm | 2.3 / 39.5 mm | cuboid 198 x 102 x 100 mm | cylinder 81.2 mm |
/// | 4 mm + check (default) | 17.3 M | 210/224 | 100 % / 99.4 % / 0.12, 0.30 mm | 2.3 / 39.5 mm | cuboid 198 x 102 x 100 mm | cylinder 81.2 mm |
///
/// (Session 3 also measured 3 mm: sweep 222/224, but it splits the mug and the carton into
/// fragments; 2.5 mm likewise; 5 mm loses target hits, 98.3 %.)
///
/// Why 4 mm: it keeps the whole carton (also `milk.pcd`: 195 x 102 x 99 mm, where 2 mm gives an
/// 88 x 87 x 73 mm part) and costs a fifth fewer instructions. Its one loss under Table 1 scoring,
/// object 13 (the 25 mm pill box), is Table 1's and not the pipeline's: the 4 mm target is the
/// whole box, and in 4 of its 20 frames the socket z axis, 35 mm from the optical axis (the
/// camera mount) on the side the wrist turns it to, passes above the 25 mm end face onto the
/// 101 x 65 mm top face of the true box, where the paper's ray casting rightly reports 65 mm. Scored
/// against each frame's true box face (`dorsal eval`'s ground truth) 4 mm is the more accurate
/// (p90 2.3 mm against 6.0 mm: 2 mm often takes only an end-face fragment). A coarse grid can merge a
/// thin box with the table (the pill box from 20 deg elevation in the tests); the check catches
/// that and segments again on finer cells (3 mm, then the 2 mm voxels, [`FallbackParams`]), and
/// since it requires the object part to stand inside the crop box it no longer fires on long
/// targets lying across it (it did on every frame of the paper tube and the wallet): 0 of the
/// 520 `dorsal eval` frames are redone. The check costs
/// 0.4 M instructions per frame (a median by selection, no sorts). Wall-clock figures: the README.
pub const DEFAULT_VCCS_VOXEL_M: f32 = 0.004;

/// Segments one frame (a cloud in the camera frame, or a depth image) into locally convex
/// segments.
pub fn segment<'a>(frame: impl Into<FrameInput<'a>>, params: &SegmentationParams) -> Segmentation {
    let (grid, points_in_crop, timings) = crop_and_voxelise(frame.into(), params);
    segment_grid(grid, points_in_crop, timings, params)
}

/// The voxel grid of the frame's points in the crop box, their number, and the two stages' times.
fn crop_and_voxelise(frame: FrameInput<'_>, params: &SegmentationParams) -> (VoxelGrid, usize, SegmentationTimings) {
    // The kept points go straight into the voxel grid's runs (`PointRunBuilder`), so the crop's
    // time includes summing them into runs, and the voxel grid's is the sort of the runs.
    let t0 = Instant::now();
    let mut runs = PointRunBuilder::<false>::new(&params.voxel, frame.len());
    let points_in_crop = frame.crop_into(&params.crop, &mut runs);
    let crop_ms = ms_since(t0);
    let t1 = Instant::now();
    let grid = runs.finish();
    let voxel_ms = ms_since(t1);
    (grid, points_in_crop, SegmentationTimings { crop_ms, voxel_ms, segment_ms: 0.0 })
}

/// [`segment`] with the noise check of [`super::pipeline::perceive`]: when the segmentation's
/// plane residual says the depth is noisier than the D435's ([`noisy_params`]), its supervoxels
/// and LCCP again with the seeds for noisy depth, on the same cells, adjacency and normals
/// ([`segment_grid_reseeded`]). Returns the parameters everything after must use when the check
/// fired (`None`: `params`). The segmentation keeps the first supervoxels' plane residual.
pub(crate) fn segment_checking_noise<'a>(
    frame: impl Into<FrameInput<'a>>,
    params: &SegmentationParams,
) -> (Segmentation, Option<SegmentationParams>) {
    let (grid, points_in_crop, timings) = crop_and_voxelise(frame.into(), params);
    segment_grid_reseeded(grid, points_in_crop, timings, params, |residual_m| noisy_params(residual_m, params))
}

/// The segmentation parameters with `noisy_seed_resolution_m` seeds when a segmentation made with
/// `params` looks noisy: its plane residual exceeds `noisy_plane_residual_m`, the fallbacks are on
/// and the noisy seeds are larger than the configured ones. `None` otherwise.
pub(crate) fn noisy_params(plane_residual_m: Option<f32>, params: &SegmentationParams) -> Option<SegmentationParams> {
    let f = &params.fallback;
    let noisy = f.enabled
        && f.noisy_seed_resolution_m > params.supervoxel.seed_resolution_m
        && plane_residual_m.is_some_and(|r| r > f.noisy_plane_residual_m);
    noisy.then_some(SegmentationParams {
        supervoxel: SupervoxelParams { seed_resolution_m: f.noisy_seed_resolution_m, ..params.supervoxel },
        ..*params
    })
}

/// The segmentation of the voxel grid `seg` was made on, again with `params` (the same crop and
/// voxel parameters, other VCCS cells): the same result as [`segment`] of the frame with
/// `params`, without the crop and the voxel grid, whose times are then zero. The fallbacks of
/// [`super::pipeline::perceive`] redo their segmentations so: the crop and the 2 mm grid took
/// about 0.5 ms of each. A segmentation without a grid (deserialised, or of too few voxels)
/// gives an empty one.
pub(crate) fn resegment(seg: &Segmentation, params: &SegmentationParams) -> Segmentation {
    let grid = VoxelGrid {
        leaf_m: params.voxel.leaf_m,
        keys: seg.voxel_keys.clone(),
        centroids_m: seg.voxels_m.clone(),
        point_counts: seg.voxel_point_counts.clone(),
    };
    let complete = grid.keys.len() == grid.centroids_m.len() && grid.keys.len() == grid.point_counts.len();
    let grid = if complete { grid } else { VoxelGrid { leaf_m: params.voxel.leaf_m, ..VoxelGrid::default() } };
    segment_grid(grid, seg.points_in_crop, SegmentationTimings::default(), params)
}

/// VCCS and LCCP on `grid` (see [`segment`]); `timings` carries the crop and voxel times.
fn segment_grid(
    grid: VoxelGrid,
    points_in_crop: usize,
    timings: SegmentationTimings,
    params: &SegmentationParams,
) -> Segmentation {
    segment_grid_reseeded(grid, points_in_crop, timings, params, |_| None).0
}

/// [`segment_grid`], and when `reseed` gives other parameters for its plane residual (perceive's
/// noise check, [`noisy_params`]), the supervoxels and LCCP again with those on the same VCCS
/// cells, adjacency and normals. They differ from `params` only in the supervoxel seeds, so the
/// result is the one [`resegment`] with them would give, without making the cells, the adjacency
/// and the normals again (about 40 % of a segmentation's time), and the first supervoxels get no
/// LCCP. The segmentation keeps the first supervoxels' plane residual; the parameters used are
/// returned when `reseed` fired. The segmentation time counts both.
fn segment_grid_reseeded(
    grid: VoxelGrid,
    points_in_crop: usize,
    timings: SegmentationTimings,
    params: &SegmentationParams,
    reseed: impl FnOnce(Option<f32>) -> Option<SegmentationParams>,
) -> (Segmentation, Option<SegmentationParams>) {
    let mut out = Segmentation { points_in_crop, timings, ..Segmentation::default() };
    let min_voxels = params.lccp.min_segment_voxels;
    if grid.is_empty() || grid.len() < min_voxels.max(1) as usize {
        return (out, None);
    }
    let t2 = Instant::now();
    let vccs = VccsGrid::new(&grid, params);
    let (sv, residual_m) = supervoxels_on(&grid, &vccs, params);
    let reseeded = reseed(residual_m);
    let labelled = match &reseeded {
        // The first supervoxels go no further than their residual: no LCCP on them.
        Some(again) => label_supervoxels(&grid, &vccs, &supervoxels_on(&grid, &vccs, again).0, residual_m, again),
        None => label_supervoxels(&grid, &vccs, &sv, residual_m, params),
    };
    out.supervoxel_count = labelled.supervoxel_count;
    out.plane_residual_m = labelled.plane_residual_m;
    out.voxel_labels = labelled.voxel_labels;
    out.segments = labelled.segments;
    out.normals = labelled.normals;
    out.voxels_m = grid.centroids_m;
    out.voxel_keys = grid.keys;
    out.voxel_point_counts = grid.point_counts;
    out.timings.segment_ms = ms_since(t2);
    (out, reseeded)
}

/// Labels, segments, normals and supervoxel count of one VCCS + LCCP run.
struct Labelled {
    voxel_labels: Vec<u32>,
    segments: Vec<Segment>,
    normals: Vec<Vec3>,
    supervoxel_count: usize,
    plane_residual_m: Option<f32>,
}

/// Whether segment `indices` (into `points_m`) looks like a support surface merged with what
/// stands on it: it reaches at least `min_crop_faces` faces of the crop box (within
/// `crop_face_tolerance_m`: it extends across the scene, as a table does), and its dominant
/// plane holds at least `min_support_fraction` of its voxels (within `max_planar_thickness_m`)
/// while at least `min_object_voxels` lie farther than `min_clearance_m` from it, and those reach
/// at most `max_object_crop_faces` crop faces (the object stands inside the box). The dominant
/// plane starts as the PCA plane of all voxels and is refitted `trim_iterations` times to the
/// voxels nearer it than the median distance (a trimmed least-squares fit, which converges to
/// the support's plane when the support holds most voxels).
pub fn is_merged_support(points_m: &[Vec3], indices: &[u32], crop: &CropBoxParams, params: &FallbackParams) -> bool {
    let points = || indices.iter().filter_map(|&v| points_m.get(v as usize).copied());
    let n = points().count();
    if n < 3 || !params.spans_crop(crop, points()) {
        return false;
    }
    let pts: Vec<glam::DVec3> = collect_reserved(points().map(|p| p.as_dvec3()));
    // A plane of the segment, fitted to the points nearer it than the median, `trim_iterations`
    // times from the PCA plane of all: it converges to the support's plane when the support
    // holds most of the points. (The median by selection, not a sort; the last plane needs no
    // trim after it.)
    let Some(mut plane) = pca_plane(&pts) else { return false };
    let mut keep: Vec<glam::DVec3> = Vec::with_capacity(n);
    let mut d: Vec<f64> = Vec::with_capacity(n);
    let mut selected: Vec<f64> = Vec::with_capacity(n);
    for _ in 0..params.trim_iterations {
        let (mean, normal) = plane;
        d.clear();
        d.extend(pts.iter().map(|p| (*p - mean).dot(normal).abs()));
        selected.clone_from(&d);
        let median = *selected.select_nth_unstable_by(pts.len() / 2, f64::total_cmp).1;
        keep.clear();
        keep.extend(pts.iter().zip(&d).filter(|(_, d)| **d <= median).map(|(p, _)| *p));
        let Some(refit) = pca_plane(&keep) else { return false };
        plane = refit;
    }
    let (mean, normal) = plane;
    let on = pts.iter().filter(|p| (**p - mean).dot(normal).abs() <= f64::from(params.max_planar_thickness_m)).count();
    let is_off = |p: &glam::DVec3| (*p - mean).dot(normal).abs() > f64::from(params.min_clearance_m);
    let off = pts.iter().filter(|p| is_off(p)).count();
    on as f32 >= params.min_support_fraction * n as f32
        && off as u32 >= params.min_object_voxels
        && crop.faces_reached(pts.iter().filter(|p| is_off(p)).map(|p| p.as_vec3()), params.crop_face_tolerance_m)
            <= params.max_object_crop_faces
}

/// Centroid and unit normal (smallest principal axis) of `pts`; `None` for fewer than 3 points
/// or a degenerate spread.
fn pca_plane(pts: &[glam::DVec3]) -> Option<(glam::DVec3, glam::DVec3)> {
    if pts.len() < 3 {
        return None;
    }
    let mean = pts.iter().copied().sum::<glam::DVec3>() / pts.len() as f64;
    let c = outer_product_sums(pts.iter().map(|p| *p - mean));
    plane_fit(c.map(|x| x / pts.len() as f64)).map(|f| (mean, f.normal))
}

/// The grid VCCS runs on, with its adjacency graph and normals: the voxel grid itself, or the
/// coarser cells of `vccs_voxel_m` with each voxel's cell. A function of the voxel grid,
/// `vccs_voxel_m` and the normal parameters only, so labellings with other supervoxel or LCCP
/// parameters can share it.
struct VccsGrid {
    /// The cells (`None`: the voxel grid itself).
    cells: Option<VoxelGrid>,
    /// The cell of each voxel (empty without cells).
    cell_of: Vec<u32>,
    /// Adjacency of the cells (or voxels).
    adjacency: VoxelAdjacency,
    /// Normal of each cell (or voxel), unit or NaN.
    normals: Vec<Vec3>,
}

impl VccsGrid {
    fn new(grid: &VoxelGrid, params: &SegmentationParams) -> Self {
        let (cells, cell_of) = if params.segments_on_cells() {
            let (cells, map) = coarse_grid(grid, &VoxelGridParams { leaf_m: params.vccs_voxel_m });
            (Some(cells), map)
        } else {
            (None, Vec::new())
        };
        let on = cells.as_ref().unwrap_or(grid);
        let adjacency = voxel_adjacency(on);
        let normals = estimate_normals(on, &adjacency, &params.normals);
        Self { cells, cell_of, adjacency, normals }
    }
}

/// The supervoxels of `vccs` (made from `grid` with `params`' cells and normals) and, on cells,
/// their planes fitted to the voxels and the residual ([`plane_normals_and_residual_of_points`]).
fn supervoxels_on(grid: &VoxelGrid, vccs: &VccsGrid, params: &SegmentationParams) -> (Supervoxels, Option<f32>) {
    let VccsGrid { cells, cell_of, adjacency, normals: cell_normals } = vccs;
    let vccs_grid = cells.as_ref().unwrap_or(grid);
    if cells.is_some() {
        // A supervoxel spans only a few cells, too few for its plane: fit it to its voxels.
        let mut sv = supervoxels_with_mean_normals(vccs_grid, adjacency, cell_normals, &params.supervoxel);
        let voxel_sv: Vec<u32> =
            cell_of.iter().map(|&c| sv.voxel_labels.get(c as usize).copied().unwrap_or(u32::MAX)).collect();
        let (normals, residual_m) = plane_normals_and_residual_of_points(&sv, &grid.centroids_m, &voxel_sv, grid.leaf_m);
        sv.normals = normals;
        (sv, residual_m)
    } else {
        (supervoxels(vccs_grid, adjacency, cell_normals, &params.supervoxel), None)
    }
}

/// LCCP on the supervoxels `sv` of `vccs` ([`supervoxels_on`]), labels carried back to the
/// voxels, small segments dropped; `plane_residual_m` is passed through.
fn label_supervoxels(
    grid: &VoxelGrid,
    vccs: &VccsGrid,
    sv: &Supervoxels,
    plane_residual_m: Option<f32>,
    params: &SegmentationParams,
) -> Labelled {
    let min_voxels = params.lccp.min_segment_voxels;
    let VccsGrid { cells, cell_of, normals: cell_normals, .. } = vccs;
    let coarse = cells.is_some();
    // The minimum size counts voxels of the voxel grid, so it is applied below, after the
    // labels are carried back to them.
    let seg = lccp(sv, &LccpParams { min_segment_voxels: 0, ..params.lccp });
    // LCCP region of each voxel.
    let region_of_cell = |c: u32| -> u32 {
        match sv.voxel_labels.get(c as usize) {
            Some(&s) if s != u32::MAX => seg.supervoxel_labels.get(s as usize).copied().unwrap_or(u32::MAX),
            _ => u32::MAX,
        }
    };
    let mut voxel_labels: Vec<u32> = if coarse {
        cell_of.iter().map(|&c| region_of_cell(c)).collect()
    } else {
        (0..grid.len() as u32).map(region_of_cell).collect()
    };
    let normals: Vec<Vec3> = if coarse {
        cell_of.iter().map(|&c| cell_normals.get(c as usize).copied().unwrap_or(Vec3::NAN)).collect()
    } else {
        cell_normals.clone()
    };
    // Regions are numbered 0 .. labels.len() (LCCP keeps them all at size 0).
    let mut sizes = vec![0u32; seg.labels.len()];
    for &l in &voxel_labels {
        if let Some(n) = sizes.get_mut(l as usize) {
            *n += 1;
        }
    }
    let mut position = vec![u32::MAX; sizes.len()];
    let mut segments: Vec<Segment> = Vec::new();
    for (r, &n) in sizes.iter().enumerate() {
        if n > 0 && n >= min_voxels {
            position[r] = segments.len() as u32;
            segments.push(Segment { label: r as u32, indices: Vec::with_capacity(n as usize), centroid_m: Vec3::ZERO });
        }
    }
    for (v, l) in voxel_labels.iter_mut().enumerate() {
        match position.get(*l as usize) {
            Some(&k) if k != u32::MAX => segments[k as usize].indices.push(v as u32),
            _ => *l = u32::MAX,
        }
    }
    for s in &mut segments {
        s.centroid_m = Segment::centroid_of(&s.indices, &grid.centroids_m);
    }
    Labelled { voxel_labels, segments, normals, supervoxel_count: sv.len(), plane_residual_m }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::synthetic_scene::{CameraPose, GAUSSIAN_HALF_MM, Noise, Scene, Solid, nearest_surface, orbit, render};
    use super::*;

    /// For each labelled surface, the segment holding most of its voxels, with coverage (share of
    /// the surface's voxels in it) and purity (share of the segment's voxels from the surface).
    #[derive(Debug)]
    pub(crate) struct Match {
        pub(crate) segment: Option<usize>,
        pub(crate) coverage: f32,
        pub(crate) purity: f32,
    }

    pub(crate) fn matches(scene: &Scene, pose: &CameraPose, seg: &Segmentation) -> Vec<Match> {
        let surfaces = scene.solids.len() + 1;
        let truth: Vec<i32> = seg.voxels_m.iter().map(|&p| nearest_surface(scene, pose, p)).collect();
        (0..surfaces as i32)
            .map(|id| {
                let total = truth.iter().filter(|&&t| t == id).count();
                let mut best = Match { segment: None, coverage: 0.0, purity: 0.0 };
                let mut best_count = 0;
                for (k, s) in seg.segments.iter().enumerate() {
                    let count = s.indices.iter().filter(|&&v| truth[v as usize] == id).count();
                    if count > best_count {
                        best_count = count;
                        best = Match {
                            segment: Some(k),
                            coverage: count as f32 / total.max(1) as f32,
                            purity: count as f32 / s.indices.len() as f32,
                        };
                    }
                }
                best
            })
            .collect()
    }

    pub(crate) fn seeded_render(scene: &Scene, pose: &CameraPose, noise: Noise, seed: u64) -> PointCloud {
        let mut rng = SeededRng::new(seed);
        render(scene, pose, &Intrinsics::D435_424X240, noise, &mut rng).0
    }

    /// Asserts each listed surface (0 = table, k + 1 = solid k) is one segment of its own.
    fn assert_separate(scene: &Scene, pose: &CameraPose, seg: &Segmentation, ids: &[usize], what: &str) {
        let m = matches(scene, pose, seg);
        let mut used = Vec::new();
        for &id in ids {
            let mm = &m[id];
            assert!(
                mm.coverage >= 0.8 && mm.purity >= 0.9,
                "{what}: surface {id} coverage {} purity {} ({} segments, {} supervoxels; all: {m:?})",
                mm.coverage,
                mm.purity,
                seg.segments.len(),
                seg.supervoxel_count
            );
            assert!(!used.contains(&mm.segment), "{what}: surface {id} shares a segment");
            used.push(mm.segment);
        }
    }

    pub(crate) fn ball_scene() -> (Scene, CameraPose) {
        let scene = Scene { table_z_m: Some(0.0), solids: vec![Solid::ball_on_table(0.0, 0.0, 0.0, 0.033)] };
        (scene, orbit(Vec3::new(0.0, 0.0, 0.0165), 0.22, 60f32.to_radians(), 0.3))
    }

    #[test]
    fn ball_on_table_is_separate_from_the_table() {
        let (scene, pose) = ball_scene();
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 1), &SegmentationParams::default());
        assert_separate(&scene, &pose, &seg, &[0, 1], "ball");
    }

    #[test]
    fn box_with_three_visible_faces_is_one_segment_apart_from_the_table() {
        let scene = Scene {
            table_z_m: Some(0.0),
            solids: vec![Solid::box_on_table(0.0, 0.0, 0.0, Vec3::new(0.055, 0.055, 0.095), 0.5)],
        };
        let pose = orbit(Vec3::new(0.0, 0.0, 0.05), 0.25, 40f32.to_radians(), 0.2);
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 2), &SegmentationParams::default());
        assert_separate(&scene, &pose, &seg, &[0, 1], "box");
    }

    #[test]
    fn two_touching_boxes_are_two_segments() {
        let scene = Scene {
            table_z_m: Some(0.0),
            solids: vec![
                // Touching along x = 0; the second stands 12 mm further back and is lower, so no
                // face of one continues a face of the other (coplanar touching faces would be one
                // convex surface, which LCCP rightly keeps whole).
                Solid::box_on_table(-0.021, 0.0, 0.0, Vec3::new(0.042, 0.04, 0.08), 0.0),
                Solid::box_on_table(0.021, 0.012, 0.0, Vec3::new(0.042, 0.04, 0.05), 0.0),
            ],
        };
        let pose = orbit(Vec3::new(0.0, 0.0, 0.04), 0.24, 40f32.to_radians(), 0.25);
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 3), &SegmentationParams::default());
        assert_separate(&scene, &pose, &seg, &[0, 1, 2], "two boxes");
    }

    pub(crate) fn cap_on_can_scene() -> (Scene, CameraPose) {
        // Objects 03 (can, 53 x 132 mm) and 02 (cap, 34 x 27 mm) on top of it.
        let scene = Scene {
            table_z_m: Some(0.0),
            solids: vec![
                Solid::upright_cylinder(0.0, 0.0, 0.0, 0.053, 0.132),
                Solid::upright_cylinder(0.0, 0.0, 0.132, 0.034, 0.027),
            ],
        };
        (scene, orbit(Vec3::new(0.0, 0.0, 0.135), 0.2, 35f32.to_radians(), 0.0))
    }

    #[test]
    fn cap_on_can_is_separate_from_the_can() {
        let (scene, pose) = cap_on_can_scene();
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 4), &SegmentationParams::default());
        assert_separate(&scene, &pose, &seg, &[1, 2], "cap on can");
    }

    #[test]
    fn standing_cylinder_is_one_segment() {
        let scene = Scene { table_z_m: Some(0.0), solids: vec![Solid::upright_cylinder(0.0, 0.0, 0.0, 0.053, 0.08)] };
        let pose = orbit(Vec3::new(0.0, 0.0, 0.04), 0.22, 35f32.to_radians(), 0.0);
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 5), &SegmentationParams::default());
        assert_separate(&scene, &pose, &seg, &[0, 1], "cylinder");
    }

    #[test]
    fn vccs_resolution_at_or_below_the_leaf_is_the_single_resolution_path_and_coarser_still_separates() {
        let (scene, pose) = ball_scene();
        let cloud = seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 10);
        let d = SegmentationParams::default();
        let mut at_leaf = segment(&cloud, &SegmentationParams { vccs_voxel_m: d.voxel.leaf_m, ..d });
        let mut zero = segment(&cloud, &SegmentationParams { vccs_voxel_m: 0.0, ..d });
        at_leaf.timings = SegmentationTimings::default();
        zero.timings = SegmentationTimings::default();
        at_leaf.normals.clear();
        zero.normals.clear();
        assert!(at_leaf == zero);
        for vccs_voxel_m in [0.002, 0.003, 0.004] {
            let seg = segment(&cloud, &SegmentationParams { vccs_voxel_m, ..d });
            assert_separate(&scene, &pose, &seg, &[0, 1], &format!("ball, VCCS at {vccs_voxel_m} m"));
            // Fewer supervoxel cells than voxels on the coarse grids, but every voxel is labelled
            // through its cell.
            assert_eq!(seg.voxel_labels.len(), seg.voxels_m.len());
            let mut again = segment(&cloud, &SegmentationParams { vccs_voxel_m, ..d });
            let mut first = seg;
            first.timings = SegmentationTimings::default();
            again.timings = SegmentationTimings::default();
            let bits = |s: &Segmentation| s.normals.iter().map(|n| n.to_array().map(f32::to_bits)).collect::<Vec<_>>();
            assert_eq!(bits(&first), bits(&again));
            first.normals.clear();
            again.normals.clear();
            assert!(first == again, "VCCS at {vccs_voxel_m} m is not deterministic");
        }
    }

    /// Object 13 (the 25 x 65 x 101 mm pill box) lying flat, seen from its 65 x 25 mm end at
    /// the elevations of a front approach (Phase II scene B place 1).
    fn pill_box_scene(elevation_deg: f32, azimuth_rad: f32) -> (Scene, CameraPose) {
        let scene = Scene {
            table_z_m: Some(0.0),
            solids: vec![Solid::box_on_table(0.0, 0.0, 0.0, Vec3::new(0.065, 0.101, 0.025), 0.0)],
        };
        (scene, orbit(Vec3::new(0.0, -0.03, 0.0125), 0.2, elevation_deg.to_radians(), azimuth_rad))
    }

    #[test]
    fn pill_box_target_on_the_coarse_grid_is_the_box_not_box_and_table() {
        use super::super::pipeline::{PipelineParams, perceive};
        use crate::geometry::Isometry3;
        let d = SegmentationParams::default();
        let mut fell_back = 0;
        for vccs_voxel_m in [0.002, 0.004] {
            let params = PipelineParams { segmentation: SegmentationParams { vccs_voxel_m, ..d }, ..PipelineParams::default() };
            let views = [(10.0, 0.0), (15.0, 0.1), (20.0, 0.0), (25.0, -0.1), (30.0, 0.15), (40.0, -0.15)];
            for (k, (elevation_deg, azimuth_rad)) in views.into_iter().enumerate() {
                let (scene, pose) = pill_box_scene(elevation_deg, azimuth_rad);
                let cloud = seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 20 + k as u64);
                let result = perceive(&cloud, &Isometry3::IDENTITY, &params);
                let what = format!("pill box at {elevation_deg} deg, VCCS at {vccs_voxel_m} m");
                let points = result.target_points_m();
                assert!(!points.is_empty(), "{what}: no target");
                let on_box = points.iter().filter(|&&p| nearest_surface(&scene, &pose, p) == 1).count();
                let box_total =
                    result.segmentation.voxels_m.iter().filter(|&&p| nearest_surface(&scene, &pose, p) == 1).count();
                // Pure: not the box with the table. The 4 mm grid keeps the box whole; the 2 mm
                // grid may keep only the face seen most frontally (at 10 deg the top face is a
                // grazing strip that even 4 mm cells keep only in part).
                let purity = on_box as f32 / points.len() as f32;
                assert!(purity >= 0.9, "{what}: purity {purity}");
                if vccs_voxel_m > d.voxel.leaf_m {
                    let coverage = on_box as f32 / box_total as f32;
                    assert!(coverage >= 0.65, "{what}: coverage {coverage}");
                    fell_back += result.segmentation.refined_vccs_voxel_m.is_some() as u32;
                } else {
                    assert!(result.segmentation.refined_vccs_voxel_m.is_none(), "{what}: fallback on the voxel grid");
                }
            }
        }
        // The 20 deg view merges box and table on 4 mm cells; the check redoes it on 2 mm voxels.
        assert!(fell_back >= 1, "the merged target was not caught");
        // Without the check that view's target is box + table.
        let (scene, pose) = pill_box_scene(20.0, 0.0);
        let cloud = seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 22);
        let seg = SegmentationParams { vccs_voxel_m: 0.004, fallback: FallbackParams { enabled: false, ..d.fallback }, ..d };
        let result = perceive(&cloud, &Isometry3::IDENTITY, &PipelineParams { segmentation: seg, ..PipelineParams::default() });
        let points = result.target_points_m();
        let on_box = points.iter().filter(|&&p| nearest_surface(&scene, &pose, p) == 1).count();
        assert!((on_box as f32) < 0.5 * points.len() as f32, "the 20 deg view no longer merges: update the test");
    }

    #[test]
    fn degenerate_inputs_on_the_coarse_grid_give_no_target() {
        use super::super::target::{TargetParams, select_target};
        let params = SegmentationParams { vccs_voxel_m: 0.004, ..SegmentationParams::default() };
        let few: Vec<Vec3> = (0..40).map(|i| Vec3::new(i as f32 * 0.002, 0.0, 0.2)).collect();
        let flat_line: Vec<Vec3> = (0..400).map(|i| Vec3::new((i % 200) as f32 * 0.0005, 0.0, 0.2)).collect();
        for (what, points) in [
            ("empty", vec![]),
            ("all NaN", vec![Vec3::NAN; 500]),
            ("infinite", vec![Vec3::new(f32::INFINITY, 0.0, 0.2); 500]),
            ("outside the crop", vec![Vec3::new(0.0, 0.0, 1.0); 500]),
            ("few voxels", few),
            ("a line", flat_line),
        ] {
            let seg = segment(&PointCloud::unorganized(points), &params);
            assert!(seg.segments.is_empty(), "{what}: {} segments", seg.segments.len());
            assert!(select_target(&seg, &params.crop, &TargetParams::default()).is_none(), "{what}");
        }
        // A coarse cell larger than the crop box: one cell, no segment.
        let (scene, pose) = ball_scene();
        let cloud = seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 9);
        let huge = SegmentationParams { vccs_voxel_m: 1.0, ..params };
        let seg = segment(&cloud, &huge);
        assert!(select_target(&seg, &huge.crop, &TargetParams::default()).is_none() || seg.segments.len() == 1);
    }

    #[test]
    fn quantised_depth_still_separates_the_ball() {
        let (scene, pose) = ball_scene();
        let noise = Noise { sigma_m: 0.0005, quantum_m: Some(0.001) };
        let seg = segment(&seeded_render(&scene, &pose, noise, 6), &SegmentationParams::default());
        assert_separate(&scene, &pose, &seg, &[0, 1], "ball, 1 mm depth steps");
    }

    #[test]
    fn same_input_gives_identical_output() {
        let (scene, pose) = cap_on_can_scene();
        let cloud = seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 7);
        let params = SegmentationParams::default();
        let mut a = segment(&cloud, &params);
        let mut b = segment(&cloud, &params);
        a.timings = SegmentationTimings::default();
        b.timings = SegmentationTimings::default();
        assert!(!a.segments.is_empty());
        // NaN normals compare unequal, so compare their bits.
        let bits = |s: &Segmentation| s.normals.iter().map(|n| n.to_array().map(f32::to_bits)).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
        a.normals.clear();
        b.normals.clear();
        assert!(a == b, "segmentations differ");
    }


    #[test]
    fn segmenting_the_kept_grid_again_equals_segmenting_the_frame_again() {
        let (scene, pose) = cap_on_can_scene();
        let cloud = seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 7);
        let first = segment(&cloud, &SegmentationParams::default());
        let bits = |s: &Segmentation| s.normals.iter().map(|n| n.to_array().map(f32::to_bits)).collect::<Vec<_>>();
        // Each rung of the fallbacks (3 mm cells, the 2 mm voxels) and the first cells again.
        for cells_m in [0.003, 0.002, DEFAULT_VCCS_VOXEL_M] {
            let params = SegmentationParams { vccs_voxel_m: cells_m, ..SegmentationParams::default() };
            let mut again = resegment(&first, &params);
            let mut fresh = segment(&cloud, &params);
            assert!(!again.segments.is_empty(), "{cells_m} m cells: no segments");
            assert_eq!((again.timings.crop_ms, again.timings.voxel_ms), (0.0, 0.0), "{cells_m} m cells");
            assert_eq!(bits(&again), bits(&fresh), "{cells_m} m cells: normals differ");
            for s in [&mut again, &mut fresh] {
                s.timings = SegmentationTimings::default();
                s.normals.clear();
            }
            assert!(again == fresh, "{cells_m} m cells: segmentations differ");
        }
        // Without the grid (as deserialised): an empty segmentation, not a panic.
        let bare = Segmentation { voxel_keys: Vec::new(), ..first.clone() };
        let again = resegment(&bare, &SegmentationParams::default());
        assert!(again.segments.is_empty() && again.voxels_m.is_empty());
    }

    #[test]
    fn reseeding_on_the_shared_cells_equals_segmenting_again_with_the_noisy_seeds() {
        let (scene, pose) = cap_on_can_scene();
        let noisy_depth = Noise { sigma_m: 0.002, quantum_m: None };
        let params = SegmentationParams::default();
        let bits = |s: &Segmentation| s.normals.iter().map(|n| n.to_array().map(f32::to_bits)).collect::<Vec<_>>();
        let mut fired = 0;
        for (seed, noise) in [(7, GAUSSIAN_HALF_MM), (8, noisy_depth), (9, noisy_depth)] {
            let cloud = seeded_render(&scene, &pose, noise, seed);
            let first = segment(&cloud, &params);
            let (mut checked, used) = segment_checking_noise(&cloud, &params);
            assert_eq!(used, noisy_params(first.plane_residual_m, &params), "seed {seed}");
            // The first supervoxels' residual is kept either way.
            assert_eq!(checked.plane_residual_m, first.plane_residual_m, "seed {seed}");
            let mut expected = match &used {
                Some(noisy) => {
                    fired += 1;
                    assert!(noisy.supervoxel.seed_resolution_m > params.supervoxel.seed_resolution_m);
                    Segmentation { plane_residual_m: first.plane_residual_m, ..resegment(&first, noisy) }
                }
                None => first,
            };
            assert_eq!(bits(&checked), bits(&expected), "seed {seed}: normals differ");
            for s in [&mut checked, &mut expected] {
                s.timings = SegmentationTimings::default();
                s.normals.clear();
            }
            assert!(checked == expected, "seed {seed}: segmentations differ");
        }
        // 2 mm of noise fires the check and the D435's 0.5 mm does not.
        assert_eq!(fired, 2);
    }

    #[test]
    fn output_is_consistent() {
        let (scene, pose) = ball_scene();
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 8), &SegmentationParams::default());
        assert_eq!(seg.voxels_m.len(), seg.normals.len());
        assert_eq!(seg.voxels_m.len(), seg.voxel_labels.len());
        assert!(seg.points_in_crop > seg.voxels_m.len());
        assert!(seg.supervoxel_count > seg.segments.len());
        let mut labelled = 0;
        for s in &seg.segments {
            assert!(s.indices.len() >= SegmentationParams::default().lccp.min_segment_voxels as usize);
            assert!(s.indices.iter().all(|&v| seg.voxel_labels[v as usize] == s.label));
            let mean: Vec3 = s.indices.iter().map(|&v| seg.voxels_m[v as usize]).sum::<Vec3>() / s.indices.len() as f32;
            assert!((mean - s.centroid_m).length() < 1e-5);
            labelled += s.indices.len();
        }
        assert_eq!(labelled, seg.voxel_labels.iter().filter(|&&l| l != u32::MAX).count());
        assert!(seg.segments.windows(2).all(|w| w[0].label < w[1].label));
        assert!(seg.normals.iter().all(|n| n.is_nan() || (n.length() - 1.0).abs() < 1e-4));
        let crop = CropBoxParams::default();
        assert!(seg.voxels_m.iter().all(|&p| crop.contains(p)));
    }

    #[test]
    fn degenerate_inputs_give_empty_segmentations() {
        let params = SegmentationParams::default();
        let empty = segment(&PointCloud::unorganized(vec![]), &params);
        assert!(empty.segments.is_empty() && empty.voxels_m.is_empty());
        let nan = segment(&PointCloud::unorganized(vec![Vec3::NAN; 1000]), &params);
        assert!(nan.segments.is_empty() && nan.points_in_crop == 0);
        let outside = segment(&PointCloud::unorganized(vec![Vec3::new(0.0, 0.0, 1.0); 1000]), &params);
        assert!(outside.segments.is_empty());
        // A handful of voxels: fewer than the smallest segment.
        let few: Vec<Vec3> = (0..10).map(|i| Vec3::new(i as f32 * 0.002, 0.0, 0.2)).collect();
        let few = segment(&PointCloud::unorganized(few), &params);
        assert!(few.segments.is_empty() && few.points_in_crop == 10);
        // Broken parameters give nothing rather than panicking.
        let broken = SegmentationParams {
            voxel: VoxelGridParams { leaf_m: -1.0 },
            ..params
        };
        let (scene, pose) = ball_scene();
        let cloud = seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 9);
        assert!(segment(&cloud, &broken).segments.is_empty());
        let broken = SegmentationParams {
            supervoxel: SupervoxelParams { seed_resolution_m: f32::NAN, ..params.supervoxel },
            ..params
        };
        assert!(segment(&cloud, &broken).segments.is_empty());
        let tiny = NormalParams { neighbourhood: super::super::normals::NormalNeighbourhood::Cube { radius_voxels: 0 }, ..params.normals };
        // No voxel normals at all: supervoxels still form (their normals come from their own
        // voxels' plane), and nothing panics.
        let no_normals = segment(&cloud, &SegmentationParams { normals: tiny, ..params });
        assert!(no_normals.normals.iter().all(|n| n.is_nan()));
    }
}
/// Robustness report, not a pass/fail test (`cargo test -p dorsal-core --lib sweep -- --ignored
/// --nocapture`): each scene seen from 16 directions, with Gaussian and with 1 mm-stepped depth,
/// and how often every listed surface came out as one segment of its own (80 % coverage, 90 %
/// purity). `SWEEP_K`, `SWEEP_SANITY=0|1` override LCCP settings, `SWEEP_VCCS_M` the VCCS voxel resolution; `SWEEP_VERBOSE` prints misses.
#[cfg(test)]
mod sweep {
    use super::synthetic_scene::*;
    use super::tests::{matches, seeded_render};
    use super::*;

    fn score(scene: &Scene, pose: &CameraPose, params: &SegmentationParams, ids: &[usize], noise: Noise, seed: u64) -> bool {
        let seg = segment(&seeded_render(scene, pose, noise, seed), params);
        let m = matches(scene, pose, &seg);
        let mut used = Vec::new();
        let mut ok = true;
        for &id in ids {
            if !(m[id].coverage >= 0.8 && m[id].purity >= 0.9) || used.contains(&m[id].segment) {
                ok = false;
            }
            used.push(m[id].segment);
        }
        if !ok && std::env::var_os("SWEEP_VERBOSE").is_some() {
            let summary: Vec<String> = ids.iter().map(|&id| format!("{id}: seg {:?} cov {:.2} pur {:.2}", m[id].segment, m[id].coverage, m[id].purity)).collect();
            println!("    fail seed {seed}: {}", summary.join("; "));
        }
        ok
    }

    pub(crate) fn scenes() -> Vec<(&'static str, Scene, Vec3, f32, Vec<usize>)> {
        vec![
            ("ball", Scene { table_z_m: Some(0.0), solids: vec![Solid::ball_on_table(0.0, 0.0, 0.0, 0.033)] }, Vec3::new(0.0, 0.0, 0.0165), 0.22, vec![0, 1]),
            ("box", Scene { table_z_m: Some(0.0), solids: vec![Solid::box_on_table(0.0, 0.0, 0.0, Vec3::new(0.055, 0.055, 0.095), 0.5)] }, Vec3::new(0.0, 0.0, 0.05), 0.25, vec![0, 1]),
            ("slimbox", Scene { table_z_m: Some(0.0), solids: vec![Solid::box_on_table(0.0, 0.0, 0.0, Vec3::new(0.034, 0.067, 0.1), 0.2)] }, Vec3::new(0.0, 0.0, 0.05), 0.25, vec![0, 1]),
            ("twoboxes", Scene { table_z_m: Some(0.0), solids: vec![
                Solid::box_on_table(-0.021, 0.0, 0.0, Vec3::new(0.042, 0.04, 0.08), 0.0),
                Solid::box_on_table(0.021, 0.012, 0.0, Vec3::new(0.042, 0.04, 0.05), 0.0)] }, Vec3::new(0.0, 0.0, 0.04), 0.24, vec![0, 1, 2]),
            ("capcan", Scene { table_z_m: Some(0.0), solids: vec![
                Solid::upright_cylinder(0.0, 0.0, 0.0, 0.053, 0.132),
                Solid::upright_cylinder(0.0, 0.0, 0.132, 0.034, 0.027)] }, Vec3::new(0.0, 0.0, 0.135), 0.2, vec![1, 2]),
            ("cylinder", Scene { table_z_m: Some(0.0), solids: vec![Solid::upright_cylinder(0.0, 0.0, 0.0, 0.053, 0.08)] }, Vec3::new(0.0, 0.0, 0.04), 0.22, vec![0, 1]),
            ("tube", Scene { table_z_m: Some(0.0), solids: vec![Solid::upright_cylinder(0.0, 0.0, 0.0, 0.031, 0.3)] }, Vec3::new(0.0, 0.0, 0.12), 0.2, vec![1]),
        ]
    }

    #[test]
    #[ignore]
    fn sweep_scenes() {
        let mut params = SegmentationParams::default();
        if let Ok(k) = std::env::var("SWEEP_K") {
            params.lccp.k_factor = k.parse().unwrap();
        }
        if let Ok(m) = std::env::var("SWEEP_VCCS_M") {
            params.vccs_voxel_m = m.parse().unwrap();
        }
        if let Ok(r) = std::env::var("SWEEP_SANITY") {
            params.lccp.use_sanity_criterion = r == "1";
        }
        let quant = Noise { sigma_m: 0.0005, quantum_m: Some(0.001) };
        for (name, scene, target, dist, ids) in scenes() {
            let mut ok = 0;
            let mut okq = 0;
            let mut total = 0;
            for (k, elev) in [25f32, 40.0, 55.0, 70.0].iter().enumerate() {
                for (j, az) in [-0.6f32, -0.2, 0.25, 0.7].into_iter().enumerate() {
                    let pose = orbit(target, dist, elev.to_radians(), az);
                    let seed = 100 + k as u64 * 10 + j as u64;
                    ok += score(&scene, &pose, &params, &ids, GAUSSIAN_HALF_MM, seed) as u32;
                    okq += score(&scene, &pose, &params, &ids, quant, seed) as u32;
                    total += 1;
                }
            }
            println!("{name:10} gaussian {ok}/{total} quantised {okq}/{total}");
        }
    }
}
