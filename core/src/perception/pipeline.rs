//! The whole perception pipeline for one frame (paper 2.3, Figure 3A-B): crop box, voxel grid,
//! normals, supervoxels and LCCP segmentation, target selection, RANSAC primitives in parallel,
//! the best model, and the aimed cuboid face (2.4).
//!
//! `perceive` is a pure function of the cloud, the camera pose in the socket frame and the
//! parameters (including the RANSAC seed): the same inputs give the same result, serial or
//! parallel. Stage timings are measured and reported but never influence the result.

use std::time::Instant;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::geometry::Isometry3;
use crate::perception::aimed_face::{AimedFace, AimedFaceParams, aimed_face_of_fit};
use crate::perception::crop::FrameInput;
use crate::perception::fit::{FitParams, fit_primitives};
use crate::perception::model_select::ModelFit;
use crate::perception::segmentation::{Segmentation, SegmentationParams, is_merged_support, resegment, segment_checking_noise};
use crate::perception::normals::estimate_normals;
use crate::perception::voxel::{voxel_adjacency, voxel_grid_indexed};
use crate::perception::support_split::{SUPPORT_SPLIT_STREAM, find_support_split};
use crate::perception::target::{Target, TargetParams, aim_is_near, select_target};
use crate::rng::SeededRng;
use crate::shapes::Primitive;
use crate::time::Timestamp;

/// Every stage's parameters. Defaults are the paper's and robin's (see each stage).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PipelineParams {
    /// Crop, voxel grid, normals, supervoxels, LCCP.
    pub segmentation: SegmentationParams,
    /// Which segment is the target.
    pub target: TargetParams,
    /// RANSAC primitives and the model choice.
    pub fit: FitParams,
    /// Ray casting of the aimed cuboid face.
    pub face: AimedFaceParams,
    /// Seed of the RANSAC samplers (each model forks its own stream from it).
    pub seed: u64,
    /// Fit the three models on parallel threads (the paper did); results are identical either way.
    pub parallel_fit: bool,
    /// When the segmentation ran on a coarser VCCS grid than the voxel grid
    /// ([`SegmentationParams::vccs_voxel_m`]), re-estimate the target's voxel normals on the
    /// voxel grid (from the target's own voxels, with the segmentation's normal parameters)
    /// instead of giving each voxel its coarse cell's normal. Default off: measured with
    /// `dorsal eval` (520 frames) with `vccs_voxel_m = 4 mm`, the fine normals changed nothing in model
    /// kind (100 %) or target hit (99.4 %) and moved the dimension error from median 0.12 / p90
    /// 0.31 mm to 0.12 / 0.32 mm, at extra cost; the fits' normal tests (tolerances of 30-60 deg)
    /// do not need the finer normals.
    pub fine_target_normals: bool,
}

/// One segment, summarised.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentSummary {
    /// LCCP label.
    pub label: u32,
    /// Voxels in the segment.
    pub points: usize,
    /// Centroid, metres, camera frame.
    pub centroid_m: Vec3,
}

/// The chosen target segment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetSummary {
    /// Index into [`PerceptionResult::segments`].
    pub segment: usize,
    /// LCCP label.
    pub label: u32,
    /// Voxels in the segment.
    pub points: usize,
    /// Centroid, metres, camera frame.
    pub centroid_m: Vec3,
    /// Distance of the centroid from the aim point on the camera X'Y' plane, metres.
    pub aim_distance_m: f32,
}

/// Wall time per stage, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Crop box, with the kept points summed into the voxel grid's runs of consecutive points
    /// as they are kept (they are never collected; [`crate::perception::voxel`]).
    pub crop_ms: f32,
    /// Voxel grid: the sort of those runs into voxels.
    pub voxel_ms: f32,
    /// Normals, supervoxels, LCCP.
    pub segment_ms: f32,
    /// Target selection.
    pub target_ms: f32,
    /// RANSAC fits, model choice and aimed face.
    pub fit_ms: f32,
    /// Everything, crop to chosen model.
    pub total_ms: f32,
}

/// What the pipeline made of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PerceptionResult {
    /// The frame's timestamp.
    pub timestamp: Timestamp,
    /// The segmentation (voxels, normals, labels), for display and inspection.
    pub segmentation: Segmentation,
    /// Segments above the minimum size.
    pub segments: Vec<SegmentSummary>,
    /// The target, or `None` ("no target").
    pub target: Option<TargetSummary>,
    /// One fit per model kind that could be fitted on the target.
    pub fits: Vec<ModelFit>,
    /// Index into `fits` of the chosen model.
    pub best: Option<usize>,
    /// The aimed face when the chosen model is a cuboid.
    pub face: Option<AimedFace>,
    /// Stage timings.
    pub timings: StageTimings,
}

impl PerceptionResult {
    /// The chosen model's fit.
    pub fn model(&self) -> Option<&ModelFit> {
        self.best.and_then(|i| self.fits.get(i))
    }

    /// The chosen primitive.
    pub fn primitive(&self) -> Option<&Primitive> {
        self.model().map(|m| &m.primitive)
    }

    /// The target segment's points (voxel centroids), metres, camera frame.
    pub fn target_points_m(&self) -> Vec<Vec3> {
        self.target
            .and_then(|t| self.segmentation.segments.get(t.segment))
            .map(|s| s.indices.iter().filter_map(|&i| self.segmentation.voxels_m.get(i as usize).copied()).collect())
            .unwrap_or_default()
    }
}

fn ms_since(t: Instant) -> f32 {
    t.elapsed().as_secs_f32() * 1e3
}

/// Normals of voxel centroids `points_m` estimated on the voxel grid of these points alone (each
/// centroid falls in its own voxel, so this is the voxel grid restricted to them).
fn fine_normals(points_m: &[Vec3], params: &SegmentationParams) -> Vec<Vec3> {
    let (grid, map) = voxel_grid_indexed(points_m, &params.voxel);
    let normals = estimate_normals(&grid, &voxel_adjacency(&grid), &params.normals);
    map.iter().map(|&v| normals.get(v as usize).copied().unwrap_or(Vec3::NAN)).collect()
}

/// True when the target reaches at least `min_crop_faces` faces of the crop box: it may be a
/// support (a table) with objects on it ([`super::support_split`]).
fn may_be_support(seg: &Segmentation, t: &Target, params: &SegmentationParams) -> bool {
    let voxels = seg.segments.get(t.segment).into_iter().flat_map(|s| s.indices.iter());
    let points = voxels.filter_map(|&v| seg.voxels_m.get(v as usize).copied());
    params.fallback.spans_crop(&params.crop, points)
}

/// Runs the pipeline on one frame: a cloud (camera frame, metres) or a depth image, which gives
/// the same result as its [`crate::depth::DepthFrame::to_point_cloud`] without making the cloud
/// (see [`crate::perception::crop`]). `socket_from_camera` places the camera in the socket frame
/// (from the wrist angle, see [`crate::frames::socket_from_camera`]); it is used for the aimed
/// face's ray along the socket z axis.
pub fn perceive<'a>(
    frame: impl Into<FrameInput<'a>>,
    socket_from_camera: &Isometry3,
    params: &PipelineParams,
) -> PerceptionResult {
    let start = Instant::now();
    let frame = frame.into();
    // Depth noisier than the D435's: the supervoxels and LCCP again with larger seeds, and
    // everything after them with those (see `FallbackParams::noisy_plane_residual_m`).
    let (mut segmentation, noisy) = segment_checking_noise(frame, &params.segmentation);
    let first_residual_m = segmentation.plane_residual_m;
    let seg_params = noisy.as_ref().unwrap_or(&params.segmentation);
    let t_target = Instant::now();
    let mut target = select_target(&segmentation, &seg_params.crop, &params.target);
    let mut target_ms = ms_since(t_target);
    // A coarse VCCS grid whose target looks like a support merged with an object: redo the
    // segmentation on finer cells, then on the voxel grid, and choose again (see `FallbackParams`).
    if seg_params.fallback.enabled {
        let mut cells_m = seg_params.vccs_voxel_m;
        for retry_m in [seg_params.fallback.retry_vccs_voxel_m, seg_params.voxel.leaf_m] {
            // Only a rung finer than the (finite) cells just used and not finer than the voxels.
            if !(cells_m.is_finite() && seg_params.voxel.leaf_m <= retry_m && retry_m < cells_m) {
                continue;
            }
            // Checked only where it can act: the check costs about 0.4 M instructions per frame.
            let merged = target.and_then(|t| segmentation.segments.get(t.segment)).is_some_and(|s| {
                is_merged_support(&segmentation.voxels_m, &s.indices, &seg_params.crop, &seg_params.fallback)
            });
            if !merged {
                break;
            }
            let before = segmentation.timings;
            segmentation = resegment(&segmentation, &SegmentationParams { vccs_voxel_m: retry_m, ..*seg_params });
            segmentation.refined_vccs_voxel_m = Some(retry_m);
            segmentation.timings += before;
            let t_again = Instant::now();
            target = select_target(&segmentation, &seg_params.crop, &params.target);
            target_ms += ms_since(t_again);
            cells_m = retry_m;
        }
    }
    // A target that may be a support (it reaches the crop box's faces): split the objects off it,
    // or off a support under the aim, and choose again (`support_split`). A target inside the
    // crop box is an object already, and nothing is tried.
    let split_on = seg_params.fallback.enabled && seg_params.fallback.split_support;
    if let Some(t) = target.filter(|t| split_on && may_be_support(&segmentation, t, seg_params)) {
        let t_split = Instant::now();
        let mut rng = SeededRng::new(params.seed).fork(SUPPORT_SPLIT_STREAM);
        let mut any = false;
        for s in 0..segmentation.segments.len() {
            if s != t.segment && !aim_is_near(&segmentation, &segmentation.segments[s].indices, &params.target) {
                continue;
            }
            let split = find_support_split(
                &segmentation,
                s,
                &seg_params.crop,
                &seg_params.fallback,
                seg_params.vccs_voxel_m.max(seg_params.voxel.leaf_m),
                seg_params.lccp.min_segment_voxels,
                &mut rng,
            );
            if let Some(split) = split {
                segmentation = split.apply(segmentation);
                any = true;
            }
        }
        if any {
            segmentation.timings.segment_ms += f64::from(ms_since(t_split));
            let t_again = Instant::now();
            target = select_target(&segmentation, &seg_params.crop, &params.target);
            target_ms += ms_since(t_again);
        } else {
            target_ms += ms_since(t_split);
        }
    }
    // A target on coarse cells whose centroid lies far from the aim although the aim passes over
    // it: segment again on the retry's finer cells, and keep that when its target is nearer the aim.
    let fallback = &seg_params.fallback;
    let retry_m = fallback.retry_vccs_voxel_m;
    let finer_rung = seg_params.voxel.leaf_m <= retry_m && retry_m < seg_params.vccs_voxel_m;
    // Only on the first segmentation, after the split and when it split nothing (a support merged
    // with objects is the split's case).
    let first = segmentation.refined_vccs_voxel_m.is_none() && !segmentation.support_split;
    let off_aim = target.filter(|t| {
        fallback.enabled
            && finer_rung
            && first
            && t.aim_distance_m > fallback.off_aim_retry_distance_m
            && segmentation.segments.get(t.segment).is_some_and(|s| {
                aim_is_near(&segmentation, &s.indices, &params.target)
            })
    });
    if let Some(t) = off_aim {
        let mut finer = resegment(&segmentation, &SegmentationParams { vccs_voxel_m: retry_m, ..*seg_params });
        let t_again = Instant::now();
        let finer_target = select_target(&finer, &seg_params.crop, &params.target);
        target_ms += ms_since(t_again);
        if finer_target.is_some_and(|f| f.aim_distance_m + fallback.off_aim_min_gain_m <= t.aim_distance_m) {
            finer.refined_vccs_voxel_m = Some(retry_m);
            finer.timings += segmentation.timings;
            segmentation = finer;
            target = finer_target;
        } else {
            segmentation.timings += finer.timings;
        }
    }
    // The retries above replaced the segmentation; what the first one measured stays on record.
    segmentation.plane_residual_m = first_residual_m;
    segmentation.noisy_seed_resolution_m = noisy.map(|n| n.supervoxel.seed_resolution_m);
    let segments: Vec<SegmentSummary> = segmentation
        .segments
        .iter()
        .map(|s| SegmentSummary { label: s.label, points: s.indices.len(), centroid_m: s.centroid_m })
        .collect();
    let target_summary = target.and_then(|t| {
        segments.get(t.segment).map(|s| TargetSummary {
            segment: t.segment,
            label: s.label,
            points: s.points,
            centroid_m: s.centroid_m,
            aim_distance_m: t.aim_distance_m,
        })
    });

    let t_fit = Instant::now();
    let (fits, best, face) = match target_summary.and_then(|t| segmentation.segments.get(t.segment)) {
        Some(seg) => {
            let points: Vec<Vec3> =
                seg.indices.iter().filter_map(|&i| segmentation.voxels_m.get(i as usize).copied()).collect();
            let normals: Vec<Vec3> = if seg_params.segments_on_cells() && params.fine_target_normals {
                fine_normals(&points, &params.segmentation)
            } else {
                seg.indices
                    .iter()
                    .map(|&i| segmentation.normals.get(i as usize).copied().unwrap_or(Vec3::NAN))
                    .collect()
            };
            let report = fit_primitives(&points, &normals, &params.fit, params.seed, params.parallel_fit);
            let face = match report.best.and_then(|i| report.fits.get(i)) {
                Some(ModelFit { primitive: Primitive::Cuboid(cuboid), cuboid_faces, .. }) => {
                    aimed_face_of_fit(cuboid, *cuboid_faces, socket_from_camera, &params.face)
                }
                _ => None,
            };
            (report.fits, report.best, face)
        }
        None => (Vec::new(), None, None),
    };
    let fit_ms = ms_since(t_fit);
    let timings = StageTimings {
        crop_ms: segmentation.timings.crop_ms as f32,
        voxel_ms: segmentation.timings.voxel_ms as f32,
        segment_ms: segmentation.timings.segment_ms as f32,
        target_ms,
        fit_ms,
        total_ms: ms_since(start),
    };
    PerceptionResult {
        timestamp: frame.timestamp(),
        segmentation,
        segments,
        target: target_summary,
        fits,
        best,
        face,
        timings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::segmentation::synthetic_scene::{Noise, Scene, Solid, nearest_surface, orbit, render};
    use crate::camera::Intrinsics;
    use crate::rng::SeededRng;
    use crate::shapes::ModelKind;

    /// One random object on a table, as `dorsal eval` never shows: a ball, an upright or lying
    /// cylinder or a box of sizes drawn from the ranges of graspable household objects (20-110 mm
    /// across), its true kind and the dimensions a fit should find (diameter; box edges).
    fn random_object(k: u64, rng: &mut SeededRng) -> (Solid, ModelKind, Vec<f32>) {
        let yaw = rng.uniform_range(0.0, std::f64::consts::PI) as f32;
        let mm = |rng: &mut SeededRng, lo: f64, hi: f64| rng.uniform_range(lo, hi) as f32 * 1e-3;
        match k % 4 {
            0 => {
                let d = mm(rng, 30.0, 100.0);
                (Solid::ball_on_table(0.0, 0.0, 0.0, d), ModelKind::Sphere, vec![d])
            }
            1 => {
                let (d, h) = (mm(rng, 30.0, 90.0), mm(rng, 80.0, 200.0));
                (Solid::upright_cylinder(0.0, 0.0, 0.0, d, h), ModelKind::Cylinder, vec![d])
            }
            2 => {
                let (d, h) = (mm(rng, 25.0, 80.0), mm(rng, 100.0, 200.0));
                let axis = Vec3::new(yaw.cos(), yaw.sin(), 0.0);
                let base_m = Vec3::new(0.0, 0.0, d / 2.0) - axis * (h / 2.0);
                (Solid::Cylinder { base_m, axis, radius_m: d / 2.0, height_m: h }, ModelKind::Cylinder, vec![d])
            }
            _ => {
                let size = Vec3::new(mm(rng, 25.0, 110.0), mm(rng, 25.0, 110.0), mm(rng, 20.0, 110.0));
                (Solid::box_on_table(0.0, 0.0, 0.0, size, yaw), ModelKind::Cuboid, size.to_array().to_vec())
            }
        }
    }

    /// The size error of the model of `result` against the true dimensions `dims_m`, mm: a
    /// diameter against the truth; a box's fitted edges (not the 5 mm one-plane depth) each
    /// against the nearest true edge, the worst of them. `None` for a wrong kind or no model.
    fn size_error_mm(result: &PerceptionResult, right_kind: bool, dims_m: &[f32]) -> Option<f32> {
        match result.primitive().filter(|_| right_kind) {
            Some(Primitive::Sphere(s)) => Some((s.diameter_m() - dims_m[0]).abs() * 1e3),
            Some(Primitive::Cylinder(c)) => Some((c.diameter_m() - dims_m[0]).abs() * 1e3),
            Some(Primitive::Cuboid(b)) => {
                let one_plane = result.model().is_some_and(|m| m.cuboid_faces == 1);
                b.dims_m
                    .iter()
                    .enumerate()
                    .filter(|&(k, _)| !(one_plane && k == 2))
                    .map(|(_, &d)| dims_m.iter().map(|&t| (d - t).abs() * 1e3).fold(f32::INFINITY, f32::min))
                    .reduce(f32::max)
            }
            _ => None,
        }
    }

    struct View {
        what: String,
        pure_target: bool,
        right_kind: bool,
        size_error_mm: Option<f32>,
        /// The segmentation was redone with the seeds for noisy depth.
        noisy_seeds: bool,
    }

    fn random_view(i: u64) -> View {
        random_view_in(i, &SweepSetup::default())
    }

    /// How the sweeps render and perceive their views: the tests use [`Default`]; the ignored
    /// sweeps read [`SweepSetup::from_env`].
    struct SweepSetup {
        /// Views the ignored sweeps try.
        views: u64,
        /// Depth noise, metres (the D435's RMS at 0.25-0.30 m, facts.md).
        sigma_m: f64,
        /// Camera distances to the aim point, metres.
        distance_m: (f64, f64),
        params: PipelineParams,
    }

    impl Default for SweepSetup {
        fn default() -> Self {
            Self { views: 400, sigma_m: 0.0005, distance_m: (0.2, 0.3), params: PipelineParams::default() }
        }
    }

    impl SweepSetup {
        /// The defaults, changed by `SWEEP_N` (views), `SWEEP_SIGMA_M` (noise, metres),
        /// `SWEEP_DISTANCE_M=lo,hi` (metres) and `SWEEP_PARAMS` (a `PipelineParams` JSON file, as
        /// `dorsal fit --params`); a value that does not parse stops the sweep with its name.
        fn from_env() -> Self {
            let mut setup = Self::default();
            let var = |name: &str| std::env::var(name).ok();
            if let Some(v) = var("SWEEP_N") {
                setup.views = v.parse().unwrap_or_else(|e| panic!("SWEEP_N={v}: {e}"));
            }
            if let Some(v) = var("SWEEP_SIGMA_M") {
                setup.sigma_m = v.parse().unwrap_or_else(|e| panic!("SWEEP_SIGMA_M={v}: {e}"));
            }
            if let Some(v) = var("SWEEP_DISTANCE_M") {
                let ends: Vec<f64> = v.split(',').filter_map(|x| x.trim().parse().ok()).collect();
                match ends[..] {
                    [lo, hi] if lo > 0.0 && lo <= hi => setup.distance_m = (lo, hi),
                    _ => panic!("SWEEP_DISTANCE_M={v}: want lo,hi in metres, 0 < lo <= hi"),
                }
            }
            if let Some(path) = var("SWEEP_PARAMS") {
                let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("SWEEP_PARAMS={path}: {e}"));
                setup.params = serde_json::from_str(&text).unwrap_or_else(|e| panic!("SWEEP_PARAMS={path}: {e}"));
            }
            setup
        }

        fn noise(&self) -> Noise {
            Noise { sigma_m: self.sigma_m, quantum_m: Some(0.001) }
        }
    }

    /// View `i` of [`random_object`] alone on a table, rendered and perceived as `setup` says.
    fn random_view_in(i: u64, setup: &SweepSetup) -> View {
        let mut rng = SeededRng::new(5000 + i);
        let (solid, kind, dims_m) = random_object(i, &mut rng);
        let centre = aim_point(&solid);
        let elevation = rng.uniform_range(20.0, 70.0).to_radians() as f32;
        let azimuth = rng.uniform_range(-3.0, 3.0) as f32;
        let distance = rng.uniform_range(setup.distance_m.0, setup.distance_m.1) as f32;
        let scene = Scene { table_z_m: Some(0.0), solids: vec![solid] };
        let pose = orbit(centre, distance, elevation, azimuth);
        let (cloud, _) = render(&scene, &pose, &Intrinsics::D435_424X240, setup.noise(), &mut rng);
        let result = perceive(&cloud, &Isometry3::IDENTITY, &setup.params);
        let points = result.target_points_m();
        let on_object = points.iter().filter(|&&p| nearest_surface(&scene, &pose, p) == 1).count();
        let pure_target = !points.is_empty() && on_object as f32 >= 0.9 * points.len() as f32;
        let right_kind = result.primitive().map(|p| p.kind()) == Some(kind);
        let size_error_mm = size_error_mm(&result, right_kind, &dims_m);
        let what = format!(
            "view {i}: {kind:?} {:?} mm from {:.0} mm at {:.0} deg elevation: target {} voxels, {on_object} on \
             the object, model {:?}, error {size_error_mm:?} mm",
            dims_m.iter().map(|d| (d * 1e3).round()).collect::<Vec<_>>(),
            distance * 1e3,
            elevation.to_degrees(),
            points.len(),
            result.primitive().map(|p| p.kind())
        );
        let noisy_seeds = result.segmentation.noisy_seed_resolution_m.is_some();
        View { what, pure_target, right_kind, size_error_mm, noisy_seeds }
    }

    /// Shares of views with a pure target and the right kind, the sorted size errors, and the
    /// views that went wrong (impure target, wrong kind or a size error above 5 mm), over `n`.
    fn sweep(n: u64) -> (f32, f32, Vec<f32>, Vec<String>) {
        summarise(&(0..n).map(random_view).collect::<Vec<_>>())
    }

    /// [`sweep`]'s figures of `views`.
    fn summarise(views: &[View]) -> (f32, f32, Vec<f32>, Vec<String>) {
        let n = views.len().max(1);
        let share = |f: &dyn Fn(&View) -> bool| views.iter().filter(|v| f(v)).count() as f32 / n as f32;
        let wrong = views
            .iter()
            .filter(|v| !(v.pure_target && v.right_kind && v.size_error_mm.is_some_and(|e| e <= 5.0)))
            .map(|v| v.what.clone())
            .collect();
        let mut errors: Vec<f32> = views.iter().filter_map(|v| v.size_error_mm).collect();
        errors.sort_by(f32::total_cmp);
        (share(&|v| v.pure_target), share(&|v| v.right_kind), errors, wrong)
    }

    #[test]
    fn random_objects_on_a_table_are_segmented_and_fitted() {
        // 200 views: 99.0 % pure targets, 100 % right kind, size error median 0.14 mm, p90
        // 0.59 mm when written (97.2 % and 97.9 % over 1200 views before the support split).
        let (pure, kind, errors, wrong) = sweep(200);
        let median = errors.get(errors.len() / 2).copied().unwrap_or(f32::INFINITY);
        let p90 = errors.get(errors.len() * 9 / 10).copied().unwrap_or(f32::INFINITY);
        assert!(pure >= 0.98, "pure targets in {pure} of the views: {wrong:#?}");
        assert!(kind >= 0.98, "right kind in {kind} of the views: {wrong:#?}");
        assert!(median <= 1.0 && p90 <= 2.0, "size error median {median} mm, p90 {p90} mm");
    }

    #[test]
    fn noisy_depth_is_segmented_with_larger_seeds_and_clean_depth_is_not() {
        // Two views of the random-object sweep with 2 mm of depth noise, twice the D435's worst in
        // the crop box: with robin's 8 mm seeds the target of a 36 mm ball holds as much table as
        // ball (431 of 789 voxels on it), and that of a 58 mm can is a 186-voxel fragment, fitted
        // as a cuboid.
        let noisy = SweepSetup { sigma_m: 0.002, ..SweepSetup::default() };
        let mut off = SweepSetup { sigma_m: 0.002, ..SweepSetup::default() };
        off.params.segmentation.fallback.noisy_plane_residual_m = 1e9;
        for i in [32, 34] {
            let v = random_view_in(i, &noisy);
            assert!(v.noisy_seeds && v.pure_target && v.right_kind, "{}", v.what);
            assert!(v.size_error_mm.is_some_and(|e| e <= 5.0), "{}", v.what);
            let without = random_view_in(i, &off);
            let right = without.pure_target && without.right_kind;
            assert!(!without.noisy_seeds && !right, "without the check: {}", without.what);
            // The D435's noise: the configured seeds.
            let clean = random_view(i);
            assert!(!clean.noisy_seeds, "{}", clean.what);
        }
    }

    #[test]
    fn thin_tubes_lying_on_the_table_are_the_targets() {
        // 26-34 mm tubes lying on the table seen from 21-29 deg elevation (views of the sweep):
        // LCCP merges each with the table, and a far piece of the table, cut off behind the
        // tube, has the centroid nearest the axis; the split of segments under the aim takes
        // them off the table.
        for i in [82, 410, 470, 766] {
            let v = random_view(i);
            assert!(v.pure_target && v.right_kind, "{}", v.what);
            assert!(v.size_error_mm.is_some_and(|e| e <= 2.0), "{}", v.what);
        }
    }

    /// `solid` moved by `offset_m`.
    fn moved(solid: Solid, offset_m: Vec3) -> Solid {
        match solid {
            Solid::Sphere { centre_m, radius_m } => Solid::Sphere { centre_m: centre_m + offset_m, radius_m },
            Solid::Cuboid { centre_m, half_m, yaw_rad } => {
                Solid::Cuboid { centre_m: centre_m + offset_m, half_m, yaw_rad }
            }
            Solid::Cylinder { base_m, axis, radius_m, height_m } => {
                Solid::Cylinder { base_m: base_m + offset_m, axis, radius_m, height_m }
            }
        }
    }

    /// Radius of the circle about the origin that holds `solid`'s footprint (solids of
    /// [`random_object`], centred on the origin), metres.
    fn footprint_radius_m(solid: &Solid) -> f32 {
        match *solid {
            Solid::Sphere { radius_m, .. } => radius_m,
            Solid::Cuboid { half_m, .. } => half_m.truncate().length(),
            Solid::Cylinder { axis, radius_m, .. } if axis.z > 0.5 => radius_m,
            Solid::Cylinder { radius_m, height_m, .. } => (0.5 * height_m).hypot(radius_m),
        }
    }

    /// The point a view of `solid` (of [`random_object`]) aims at: its centre, but low on a tall
    /// upright cylinder (the user aims at what the hand will grasp, not at the top of a bottle).
    fn aim_point(solid: &Solid) -> Vec3 {
        match *solid {
            Solid::Sphere { centre_m, .. } | Solid::Cuboid { centre_m, .. } => centre_m,
            Solid::Cylinder { base_m, axis, height_m, .. } => {
                let c = base_m + axis * (height_m / 2.0);
                if axis.z > 0.5 { Vec3::new(c.x, c.y, c.z.min(base_m.z + 0.05)) } else { c }
            }
        }
    }

    /// One random object among one to three others, as `dorsal eval`'s fixed scenes never show:
    /// the others stand around it at 0-25 mm from its footprint (so some touch it), in random
    /// directions (two of them may overlap, which the renderer takes as their union); in a
    /// quarter of the views the aimed object stands on a box larger than its footprint (a cap on
    /// a can, a cup on a book). The camera looks at the aimed object from a random side; a view
    /// where the others hide more than 40 % of its pixels is skipped (`None`: the user would aim
    /// elsewhere). Judged as [`random_view`].
    fn clutter_view(i: u64) -> Option<View> {
        clutter_view_in(i, &SweepSetup::default())
    }

    /// [`clutter_view`] rendered and perceived as `setup` says.
    fn clutter_view_in(i: u64, setup: &SweepSetup) -> Option<View> {
        let mut rng = SeededRng::new(90_000 + i);
        let (target, kind, dims_m) = random_object(i, &mut rng);
        let target_r = footprint_radius_m(&target);
        let mut solids = Vec::new();
        let mut lift_m = 0.0;
        if rng.uniform_range(0.0, 1.0) < 0.25 {
            let side = |rng: &mut SeededRng| 2.0 * target_r + rng.uniform_range(0.01, 0.06) as f32;
            let size = Vec3::new(side(&mut rng), side(&mut rng), rng.uniform_range(0.03, 0.12) as f32);
            lift_m = size.z;
            solids.push(Solid::box_on_table(0.0, 0.0, 0.0, size, rng.uniform_range(0.0, 3.2) as f32));
        }
        let target = moved(target, Vec3::new(0.0, 0.0, lift_m));
        let others = 1 + (rng.uniform_range(0.0, 3.0) as usize).min(2);
        // The others stand around what the aimed object stands on, if anything.
        let base_r = solids.first().map_or(target_r, footprint_radius_m);
        for k in 0..others as u64 {
            let (other, _, _) = random_object(i + 1 + k, &mut rng);
            let at = base_r + footprint_radius_m(&other) + rng.uniform_range(0.0, 0.025) as f32;
            let phi = rng.uniform_range(0.0, std::f64::consts::TAU) as f32;
            solids.push(moved(other, Vec3::new(at * phi.cos(), at * phi.sin(), 0.0)));
        }
        // The aimed object is solid `target_id - 1`.
        solids.push(target);
        let target_id = solids.len() as i32;
        let elevation = rng.uniform_range(20.0, 70.0).to_radians() as f32;
        let azimuth = rng.uniform_range(-3.0, 3.0) as f32;
        let distance = rng.uniform_range(setup.distance_m.0, setup.distance_m.1) as f32;
        let scene = Scene { table_z_m: Some(0.0), solids };
        let pose = orbit(aim_point(&target), distance, elevation, azimuth);
        let noise = setup.noise();
        let alone = Scene { table_z_m: Some(0.0), solids: vec![target] };
        let (_, alone_hits) = render(&alone, &pose, &Intrinsics::D435_424X240, noise, &mut SeededRng::new(1));
        let unhidden = alone_hits.iter().filter(|&&h| h == 1).count();
        let (cloud, hits) = render(&scene, &pose, &Intrinsics::D435_424X240, noise, &mut rng);
        let seen = hits.iter().filter(|&&h| h == target_id).count();
        if (seen as f32) < 0.6 * unhidden as f32 {
            return None;
        }
        let result = perceive(&cloud, &Isometry3::IDENTITY, &setup.params);
        let points = result.target_points_m();
        let on_object = points.iter().filter(|&&p| nearest_surface(&scene, &pose, p) == target_id).count();
        let pure_target = !points.is_empty() && on_object as f32 >= 0.9 * points.len() as f32;
        let right_kind = result.primitive().map(|p| p.kind()) == Some(kind);
        let size_error_mm = size_error_mm(&result, right_kind, &dims_m);
        let what = format!(
            "clutter view {i}: {kind:?} {:?} mm{} among {others} from {:.0} mm at {:.0} deg elevation: target {} \
             voxels, {on_object} on the object, model {:?}, error {size_error_mm:?} mm",
            dims_m.iter().map(|d| (d * 1e3).round()).collect::<Vec<_>>(),
            if lift_m > 0.0 { format!(" on a {:.0} mm box", lift_m * 1e3) } else { String::new() },
            distance * 1e3,
            elevation.to_degrees(),
            points.len(),
            result.primitive().map(|p| p.kind())
        );
        let noisy_seeds = result.segmentation.noisy_seed_resolution_m.is_some();
        Some(View { what, pure_target, right_kind, size_error_mm, noisy_seeds })
    }

    #[test]
    fn random_objects_in_clutter_are_segmented_and_fitted() {
        // 150 views tried, 146 not hidden: 98.6 % pure targets, 99.3 % right kind, size error median
        // 0.13 mm, p90 0.58 mm when written (99.0 % pure and 99.6 % right kind over the 1146
        // views of 1200 that are not hidden; 98.7 % and 99.3 % before the off-aim retry and the
        // cylinder's arc-depth rule, 98.5 % pure with the split's support share at a half).
        let views: Vec<View> = (0..150).filter_map(clutter_view).collect();
        let (pure, kind, errors, wrong) = summarise(&views);
        let median = errors.get(errors.len() / 2).copied().unwrap_or(f32::INFINITY);
        let p90 = errors.get(errors.len() * 9 / 10).copied().unwrap_or(f32::INFINITY);
        assert!(views.len() >= 140, "{} of 150 views not hidden", views.len());
        assert!(pure >= 0.97, "pure targets in {pure} of the views: {wrong:#?}");
        assert!(kind >= 0.97, "right kind in {kind} of the views: {wrong:#?}");
        assert!(median <= 1.0 && p90 <= 2.0, "size error median {median} mm, p90 {p90} mm");
    }

    #[test]
    fn objects_merged_with_less_than_half_a_segment_of_table_are_split_off_it() {
        // A 78 mm can seen from 34 deg elevation, and a box among two others from 25 deg: the
        // table holds between a quarter and a half of the merged target (the split's share).
        let views = [random_view(46), clutter_view(135).expect("the aimed box is not hidden")];
        for v in views {
            assert!(v.pure_target && v.right_kind, "{}", v.what);
        }
    }

    #[test]
    fn a_wide_can_whose_arc_a_neighbour_narrows_is_still_a_cylinder() {
        // A 76 mm can among neighbours that hide part of its side: the cylinder's inliers span an
        // 81 deg arc, below the 90 deg span gate, but 9 mm deep below its chord (the arc-depth
        // rule of `model_select`), far from flat; the cylinder explains most of the target and
        // wins. With the span gate alone, a cuboid explaining two thirds of it did.
        let v = clutter_view(258).expect("the aimed can is not hidden");
        assert!(v.pure_target && v.right_kind, "{}", v.what);
    }

    /// `cargo test --release -p dorsal-core clutter_sweep -- --ignored --nocapture`, with
    /// [`SweepSetup::from_env`]'s views (the heavily occluded ones are skipped), noise,
    /// distances and parameters.
    #[test]
    #[ignore]
    fn clutter_sweep() {
        let setup = SweepSetup::from_env();
        let views: Vec<View> = (0..setup.views).filter_map(|i| clutter_view_in(i, &setup)).collect();
        report_sweep(&views);
    }

    /// `cargo test --release -p dorsal-core random_object_sweep -- --ignored --nocapture`, with
    /// [`SweepSetup::from_env`]'s views, noise, distances and parameters: the figures the
    /// README quotes.
    #[test]
    #[ignore]
    fn random_object_sweep() {
        let setup = SweepSetup::from_env();
        report_sweep(&(0..setup.views).map(|i| random_view_in(i, &setup)).collect::<Vec<_>>());
    }

    /// Prints the views that went wrong and [`summarise`]'s figures.
    fn report_sweep(views: &[View]) {
        let n = views.len();
        let (pure, kind, errors, wrong) = summarise(views);
        for w in &wrong {
            println!("  {w}");
        }
        let q = |f: f32| errors.get(((errors.len() as f32 * f) as usize).min(errors.len().saturating_sub(1))).copied();
        println!(
            "{n} views: pure target {:.1} %, right kind {:.1} %, size error median {:?} mm, p90 {:?} mm",
            pure * 100.0,
            kind * 100.0,
            q(0.5),
            q(0.9)
        );
    }
}
