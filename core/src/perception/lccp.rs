//! Locally Convex Connected Patches (LCCP; Stein, Schoeler, Papon, Woergoetter, "Object
//! partitioning using local convexity", CVPR 2014), the paper's segmentation (section 2.3).
//!
//! LCCP labels every edge of the supervoxel adjacency graph convex or concave and grows regions
//! over the convex edges. For an edge between supervoxels `i` and `j` with centroids `x_i`,
//! `x_j` and unit normals `n_i`, `n_j` (pointing out of the surface, towards the camera):
//!
//! - `d = (x_i - x_j) / |x_i - x_j|`, and `beta = angle(n_i, n_j)`.
//! - **Basic convexity** (Stein eq. 1-3): the surface bends away from the normals (convex) when
//!   `(n_i - n_j) . d > 0`, i.e. `angle(n_i, d) < angle(n_j, d)`. A concave connection is still
//!   accepted when the normals nearly agree, `beta < beta_thresh` (the concavity tolerance), so
//!   noisy planes stay whole: `CC_b = (n_i - n_j) . d > 0  or  beta < beta_thresh`.
//! - **Sanity criterion** (Stein section 3.2): when `d` runs along the intersection line of the
//!   two tangent planes, `s = n_i x n_j`, the convexity test is meaningless (the patches touch
//!   side by side along a crease rather than across it). With
//!   `theta = min(angle(d, s), 180 deg - angle(d, s))`, the connection is treated as concave
//!   when `theta < theta_thresh(beta) = theta_max / (1 + exp(-a (beta - beta_off)))`,
//!   `theta_max = 60 deg`, `beta_off = 25 deg`, `a = 0.25 / deg` (the paper's values, also
//!   PCL's). Nearly parallel normals (`|s| ~ 0`) pass.
//! - **Smoothness check** (PCL's `LCCPSegmentation`, not in the paper): a step between two
//!   nearly parallel patches (a box lid over a table) is not a connection. With the unnormalised
//!   `x_i - x_j`, the gap `g = min(|(x_i - x_j) . n_i|, |(x_i - x_j) . n_j|)` must not exceed
//!   what the bend explains, `|n_i x n_j| * R_seed`, plus a slack `smoothness_threshold *
//!   R_voxel`.
//! - **k-convexity / extended convexity** (Stein section 3.3, PCL's `applyKconvexity`): with
//!   `k > 0` a convex edge stays convex only when at least `k` common neighbours `c` of `i`
//!   and `j` have convex edges to both (`k` convex triangles); this stops a chain of slightly
//!   convex edges from leaking through a single bad connection. The test uses the flags before
//!   this step, so the order of edges does not matter. `k = 0` is plain LCCP (the default, see
//!   [`LccpParams::default`]); PCL's and robin's `k_factor = 1` is the paper's extended
//!   convexity criterion `CC_e`.
//!
//! Regions are the connected components of the graph of convex edges (region growing from the
//! lowest-index unvisited supervoxel). The paper keeps the regions "that fulfil a minimum size
//! threshold"; regions with fewer than `min_segment_voxels` voxels are dropped.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::supervoxel::Supervoxels;

/// Parameters of LCCP.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LccpParams {
    /// Concavity tolerance `beta_thresh`, radians.
    pub concavity_tolerance_rad: f32,
    /// Reject steps between patches (PCL's smoothness check).
    pub smoothness_check: bool,
    /// Slack of the smoothness check, in voxel edges.
    pub smoothness_threshold: f32,
    /// Convex triangles an edge needs to stay convex (0 = plain LCCP).
    pub k_factor: u32,
    /// Apply the sanity criterion.
    pub use_sanity_criterion: bool,
    /// `theta_max` of the sanity threshold, radians.
    pub sanity_max_angle_rad: f32,
    /// `beta_off` of the sanity threshold, radians.
    pub sanity_offset_rad: f32,
    /// Slope `a` of the sanity threshold, per radian.
    pub sanity_slope_per_rad: f32,
    /// Regions with fewer voxels are dropped.
    pub min_segment_voxels: u32,
}

impl Default for LccpParams {
    /// - robin's LCCP settings (facts.md "Perception pipeline"): concavity tolerance 10 deg,
    ///   smoothness check on with threshold 0.1, sanity criterion on.
    /// - `k_factor = 0` (plain LCCP), not robin's 1: in PCL, which robin calls, `k_factor = 1`
    ///   is the extended criterion (a convex edge needs a convex triangle). With 8 mm seeds the
    ///   supervoxels along a box's crease are small and the sanity criterion rejects many crease
    ///   edges, so requiring triangles as well splits convex objects into faces: on the
    ///   segmentation sweep (16 views each of seven synthetic scenes, Gaussian and 1 mm-stepped
    ///   depth; `sweep_scenes` in `segmentation.rs`) the 55 x 55 x 95 mm box came out as one
    ///   segment in 13 of 32 views with `k = 1` against 31 of 32 with `k = 0`, and the two
    ///   touching boxes as two in 1 of 32 against 31 of 32. The paper's
    ///   Figure 5C-D, which shows the faces of box 01 as separate segments, is consistent with
    ///   robin's behaviour; the plain criterion keeps a convex object whole.
    /// - Sanity threshold `theta_max = 60 deg`, `beta_off = 25 deg`, `a = 0.25 / deg`: Stein et
    ///   al. 2014, section 3.2 (and PCL).
    /// - `min_segment_voxels = 50`: the paper keeps segments above a minimum size without giving
    ///   it. The smallest Table 1 part, the 34 x 27 mm spray cap (02), shows the camera about
    ///   34 x 27 mm of side wall plus part of its top, well over 900 mm^2 = 230 voxels of 2 mm;
    ///   the 33 mm ball (04) shows a hemisphere of about 1700 mm^2 = 430 voxels. 50 voxels
    ///   (200 mm^2, a quarter of the cap's frontal view) keeps a partly occluded or cropped
    ///   small object and drops the few-supervoxel fragments that noise, flying pixels and
    ///   crease edges make (a supervoxel holds about 16 voxels at the default 8 mm seeds).
    fn default() -> Self {
        Self {
            concavity_tolerance_rad: 10f32.to_radians(),
            smoothness_check: true,
            smoothness_threshold: 0.1,
            k_factor: 0,
            use_sanity_criterion: true,
            sanity_max_angle_rad: 60f32.to_radians(),
            sanity_offset_rad: 25f32.to_radians(),
            sanity_slope_per_rad: 0.25 * (180.0 / std::f32::consts::PI),
            min_segment_voxels: 50,
        }
    }
}

/// LCCP's result on a set of supervoxels.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LccpSegments {
    /// Region of each supervoxel (regions numbered in order of their lowest supervoxel), or
    /// `u32::MAX` when its region was dropped for size.
    pub supervoxel_labels: Vec<u32>,
    /// The kept region labels, increasing.
    pub labels: Vec<u32>,
    /// For each directed adjacency entry of the supervoxels (same layout as
    /// `Supervoxels::adjacent`), whether the connection is convex after k-convexity.
    pub convex: Vec<bool>,
}

/// The convexity of one connection (before k-convexity).
pub fn is_convex_connection(
    x_i: Vec3,
    n_i: Vec3,
    x_j: Vec3,
    n_j: Vec3,
    voxel_resolution_m: f32,
    seed_resolution_m: f32,
    params: &LccpParams,
) -> bool {
    ConvexityTest::new(voxel_resolution_m, seed_resolution_m, params).is_convex(x_i, n_i, x_j, n_j)
}

/// [`is_convex_connection`] with the cosines of its fixed angles taken once, for all the
/// connections of one set of supervoxels.
///
/// The sanity criterion's `theta < theta_max` is tested as `cos theta > cos theta_max` (`acos`
/// falls), so a connection whose `theta` is at or above `theta_max`, which passes whatever the
/// threshold, costs neither an `acos` nor an `exp`, and `cos beta_thresh` is not taken again per
/// connection: [`lccp`]'s instructions 43.0 -> 39.6 M (callgrind, `dorsal bench --frames 2`, 52
/// frames), the same segments on `dorsal eval`, both replays and the pose sweeps.
#[derive(Clone, Copy, Debug)]
struct ConvexityTest<'a> {
    params: &'a LccpParams,
    voxel_resolution_m: f32,
    seed_resolution_m: f32,
    /// `cos beta_thresh`.
    cos_concavity_tolerance: f32,
    /// `cos theta_max`.
    cos_sanity_max_angle: f32,
    /// The sanity test's sure passes (see [`SanityBound`]); all [`SanityBound::NEVER`] when the
    /// threshold is not increasing in `beta` (a negative slope or a non-finite parameter).
    sure_passes: [SanityBound; SANITY_BOUNDS],
}

/// Upper ends of the `beta` ranges of [`ConvexityTest`]'s sure passes, degrees: a connection's
/// range is the first that holds its `beta`. 55 % of the connections of `dorsal bench --frames 2`
/// (52 frames) reach the sanity test's `acos`, 60 % of those with `beta` under 5 deg and 91 %
/// under 15 deg, and 95 % of them pass whatever their exact threshold within a 2.5 deg range.
const SANITY_BOUND_BETAS_DEG: [f32; SANITY_BOUNDS] = [2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 20.0, 25.0];

/// Number of `beta` ranges with a sure pass.
const SANITY_BOUNDS: usize = 8;

/// One `beta` range of the sanity test's sure passes: when `cos beta >= cos_beta_at_least`
/// (`beta` at most the range's end) the threshold `theta_thresh(beta)` is at most its value at
/// the range's end, so `cos theta <= cos_theta_at_most` (a `theta` beyond that value) passes the
/// test without an `acos` or an `exp`. Both bounds are widened past the rounding of `acos`,
/// `exp` and `cos` (a few units in the last place of `f32`) by [`SANITY_BOUND_MARGIN`], so a sure
/// pass is one the exact test passes too; the other connections take the exact test.
#[derive(Clone, Copy, Debug)]
struct SanityBound {
    cos_beta_at_least: f32,
    cos_theta_at_most: f32,
}

/// Relative widening of the sure passes' bounds (see [`SanityBound`]), far beyond `f32`
/// rounding (`6e-8`) and far below the bounds' spacing.
const SANITY_BOUND_MARGIN: f64 = 1e-4;

impl SanityBound {
    /// A bound that never holds (`cos beta >= 2` is false).
    const NEVER: Self = Self { cos_beta_at_least: 2.0, cos_theta_at_most: -2.0 };

    /// The sure passes of `params`' sanity threshold, computed in `f64`.
    fn table(params: &LccpParams) -> [Self; SANITY_BOUNDS] {
        let (max, off, slope) = (
            f64::from(params.sanity_max_angle_rad),
            f64::from(params.sanity_offset_rad),
            f64::from(params.sanity_slope_per_rad),
        );
        if !(max.is_finite() && off.is_finite() && slope.is_finite() && max >= 0.0 && slope >= 0.0) {
            return [Self::NEVER; SANITY_BOUNDS];
        }
        SANITY_BOUND_BETAS_DEG.map(|beta_deg| {
            let beta = f64::from(beta_deg).to_radians();
            // Rounded towards the conservative side: a larger cos beta, a larger threshold.
            let beta_up = beta * (1.0 + SANITY_BOUND_MARGIN) + SANITY_BOUND_MARGIN;
            let thresh_up = max / (1.0 + (-slope * (beta_up - off)).exp()) * (1.0 + SANITY_BOUND_MARGIN);
            let theta_down = thresh_up * (1.0 + SANITY_BOUND_MARGIN) + SANITY_BOUND_MARGIN;
            if theta_down >= std::f64::consts::FRAC_PI_2 {
                return Self::NEVER;
            }
            Self { cos_beta_at_least: f32_at_least(beta.cos()), cos_theta_at_most: f32_at_most(theta_down.cos()) }
        })
    }
}

/// The smallest `f32` at least `x` (finite, in range).
fn f32_at_least(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) < x { f.next_up() } else { f }
}

/// The largest `f32` at most `x` (finite, in range).
fn f32_at_most(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) > x { f.next_down() } else { f }
}

impl<'a> ConvexityTest<'a> {
    fn new(voxel_resolution_m: f32, seed_resolution_m: f32, params: &'a LccpParams) -> Self {
        Self {
            params,
            voxel_resolution_m,
            seed_resolution_m,
            cos_concavity_tolerance: params.concavity_tolerance_rad.cos(),
            cos_sanity_max_angle: params.sanity_max_angle_rad.cos(),
            sure_passes: SanityBound::table(params),
        }
    }

    /// The sanity criterion of a connection whose `|cos theta|` exceeds `cos theta_max`: it
    /// passes unless `theta < theta_thresh(beta)`. A sure pass ([`SanityBound`]) skips the
    /// `acos`es and the `exp`; the result is [`Self::sanity_passes_exactly`]'s. `dorsal bench
    /// --frames 4 --repeat 10`, 3 alternated pairs on the 2-core machine: segment stage median
    /// 0.996-1.014 -> 0.972-0.973 ms, the same segments (`dorsal eval`, both replays).
    fn sanity_passes(&self, cos_theta: f32, cos_beta: f32) -> bool {
        self.is_sure_pass(cos_theta, cos_beta) || self.sanity_passes_exactly(cos_theta, cos_beta)
    }

    /// Whether the connection is a sure pass: the first `beta` range holding `cos_beta` puts
    /// `theta` beyond the range's largest threshold ([`SanityBound`]).
    fn is_sure_pass(&self, cos_theta: f32, cos_beta: f32) -> bool {
        let range = self.sure_passes.iter().find(|b| cos_beta >= b.cos_beta_at_least);
        range.is_some_and(|b| cos_theta <= b.cos_theta_at_most)
    }

    /// [`Self::sanity_passes`] by its definition.
    fn sanity_passes_exactly(&self, cos_theta: f32, cos_beta: f32) -> bool {
        let theta = cos_theta.acos();
        let thresh = self.sanity_threshold_rad(cos_beta.acos());
        theta >= thresh || thresh.is_nan() || theta.is_nan()
    }

    /// The sanity criterion's threshold `theta_thresh(beta)` (Stein section 3.2), radians.
    fn sanity_threshold_rad(&self, beta_rad: f32) -> f32 {
        let params = self.params;
        params.sanity_max_angle_rad / (1.0 + (-params.sanity_slope_per_rad * (beta_rad - params.sanity_offset_rad)).exp())
    }

    fn is_convex(&self, x_i: Vec3, n_i: Vec3, x_j: Vec3, n_j: Vec3) -> bool {
        let params = self.params;
        if !(n_i.is_finite() && n_j.is_finite() && x_i.is_finite() && x_j.is_finite()) {
            return false;
        }
        let delta = x_i - x_j;
        let len = delta.length();
        if len <= 0.0 {
            return false;
        }
        // The unit direction `d = delta / len` enters only through signs and one cosine, so
        // `delta` is used and the cosine divided by `len` once.
        let cos_beta = n_i.dot(n_j).clamp(-1.0, 1.0);
        let convex = (n_i - n_j).dot(delta) > 0.0 || cos_beta > self.cos_concavity_tolerance;
        if !convex {
            return false;
        }
        let cross = n_i.cross(n_j);
        let s_len = cross.length();
        if params.smoothness_check {
            let expected = s_len * self.seed_resolution_m;
            let gap = delta.dot(n_i).abs().min(delta.dot(n_j).abs());
            if gap > expected + params.smoothness_threshold * self.voxel_resolution_m {
                return false;
            }
        }
        if params.use_sanity_criterion && s_len > SANITY_MIN_CROSS {
            let cos_theta = (delta.dot(cross) / (len * s_len)).abs().min(1.0);
            // The threshold is at most `sanity_max_angle_rad` (it is divided by `1 + exp(..) >= 1`),
            // so an angle at or above that passes without it.
            if cos_theta > self.cos_sanity_max_angle && !self.sanity_passes(cos_theta, cos_beta) {
                return false;
            }
        }
        true
    }
}

/// `|n_i x n_j|` below which the normals count as parallel and the sanity criterion passes
/// (`theta` is undefined without an intersection line; PCL's angle of a zero vector is 90 deg).
const SANITY_MIN_CROSS: f32 = 1e-6;

/// Segments the supervoxels by local convexity.
pub fn lccp(sv: &Supervoxels, params: &LccpParams) -> LccpSegments {
    let m = sv.len();
    if m == 0 || sv.adjacent_offsets.len() != m + 1 {
        return LccpSegments { supervoxel_labels: vec![u32::MAX; m], ..LccpSegments::default() };
    }
    // Basic convexity (with sanity and smoothness) per edge, evaluated once for i < j and
    // copied to the entry (j, i): the criteria are symmetric. The `i` that reach a `j` come in
    // increasing order, as does `j`'s sorted list, so the entry `(j, i)` is found by a cursor that
    // only moves forward through `j`'s list (`next[j]`) instead of a binary search per edge.
    let mut convex0 = vec![false; sv.adjacent.len()];
    let test = ConvexityTest::new(sv.voxel_resolution_m, sv.seed_resolution_m, params);
    let mut next: Vec<usize> = sv.adjacent_offsets[..m].iter().map(|&o| o as usize).collect();
    for i in 0..m {
        let (a, b) = (sv.adjacent_offsets[i] as usize, sv.adjacent_offsets[i + 1] as usize);
        for e in a..b {
            let j = sv.adjacent[e] as usize;
            if j < i {
                continue;
            }
            let c = test.is_convex(sv.centroids_m[i], sv.normals[i], sv.centroids_m[j], sv.normals[j]);
            convex0[e] = c;
            let end = sv.adjacent_offsets[j + 1] as usize;
            let mut k = next[j];
            while k < end && (sv.adjacent[k] as usize) < i {
                k += 1;
            }
            if k < end && sv.adjacent[k] as usize == i {
                convex0[k] = c;
                k += 1;
            }
            next[j] = k;
        }
    }
    let convex = if params.k_factor == 0 { convex0 } else { k_convexity(sv, &convex0, params.k_factor) };
    // Region growing over convex edges.
    let mut region = vec![u32::MAX; m];
    let mut sizes: Vec<u32> = Vec::new();
    let mut stack: Vec<u32> = Vec::new();
    for start in 0..m {
        if region[start] != u32::MAX {
            continue;
        }
        let r = sizes.len() as u32;
        let mut size = 0u32;
        region[start] = r;
        stack.push(start as u32);
        while let Some(i) = stack.pop() {
            let i = i as usize;
            size += sv.members_of(i).len() as u32;
            let a = sv.adjacent_offsets[i] as usize;
            for (k, &j) in sv.neighbours_of(i).iter().enumerate() {
                if convex[a + k] && region[j as usize] == u32::MAX {
                    region[j as usize] = r;
                    stack.push(j);
                }
            }
        }
        sizes.push(size);
    }
    let kept: Vec<bool> = sizes.iter().map(|&s| s >= params.min_segment_voxels).collect();
    let supervoxel_labels = region.iter().map(|&r| if kept[r as usize] { r } else { u32::MAX }).collect();
    let labels = (0..sizes.len() as u32).filter(|&r| kept[r as usize]).collect();
    LccpSegments { supervoxel_labels, labels, convex }
}

/// Keeps a convex entry `(i, j)` only when at least `k` common neighbours `c` have convex entries
/// `(i, c)` and `(j, c)` in `convex0`.
fn k_convexity(sv: &Supervoxels, convex0: &[bool], k: u32) -> Vec<bool> {
    let m = sv.len();
    let mut out = vec![false; convex0.len()];
    for i in 0..m {
        let ai = sv.adjacent_offsets[i] as usize;
        let ni = sv.neighbours_of(i);
        for (ei, &j) in ni.iter().enumerate() {
            if !convex0[ai + ei] {
                continue;
            }
            let aj = sv.adjacent_offsets[j as usize] as usize;
            let nj = sv.neighbours_of(j as usize);
            // Merge the two sorted neighbour lists.
            let (mut p, mut q, mut count) = (0usize, 0usize, 0u32);
            while p < ni.len() && q < nj.len() && count < k {
                match ni[p].cmp(&nj[q]) {
                    std::cmp::Ordering::Less => p += 1,
                    std::cmp::Ordering::Greater => q += 1,
                    std::cmp::Ordering::Equal => {
                        if convex0[ai + p] && convex0[aj + q] {
                            count += 1;
                        }
                        p += 1;
                        q += 1;
                    }
                }
            }
            out[ai + ei] = count >= k;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const VOXEL: f32 = 0.002;
    const SEED: f32 = 0.008;

    fn convex(xi: Vec3, ni: Vec3, xj: Vec3, nj: Vec3, p: &LccpParams) -> bool {
        let a = is_convex_connection(xi, ni.normalize(), xj, nj.normalize(), VOXEL, SEED, p);
        let b = is_convex_connection(xj, nj.normalize(), xi, ni.normalize(), VOXEL, SEED, p);
        assert_eq!(a, b, "symmetric");
        a
    }

    #[test]
    fn sure_sanity_passes_agree_with_the_exact_test() {
        // Connections on a fine grid of (theta, beta), and on both sides of the threshold curve
        // and of every range's end, for the default threshold and others (steeper, shallower,
        // shifted, flat, decreasing, NaN): the sure passes never pass a connection the exact
        // test fails, and most connections of small beta are sure passes.
        let d = LccpParams::default();
        let variants = [
            d,
            LccpParams { sanity_slope_per_rad: 2.0 * d.sanity_slope_per_rad, ..d },
            LccpParams { sanity_slope_per_rad: 0.3 * d.sanity_slope_per_rad, ..d },
            LccpParams { sanity_offset_rad: 5f32.to_radians(), ..d },
            LccpParams { sanity_max_angle_rad: 80f32.to_radians(), ..d },
            LccpParams { sanity_slope_per_rad: 0.0, ..d },
            LccpParams { sanity_slope_per_rad: -d.sanity_slope_per_rad, ..d },
            LccpParams { sanity_offset_rad: f32::NAN, ..d },
        ];
        let mut rng = crate::rng::SeededRng::new(3);
        for (v, params) in variants.iter().enumerate() {
            let test = ConvexityTest::new(VOXEL, SEED, params);
            let mut cases: Vec<(f32, f32)> = Vec::new();
            for i in 0..=400 {
                for j in 0..=200 {
                    let theta = i as f32 * 0.25f32.to_radians();
                    let beta = j as f32 * 0.25f32.to_radians();
                    cases.push((theta.cos(), beta.cos()));
                }
            }
            for _ in 0..20_000 {
                // On the threshold curve and at the ranges' ends, a few units in the last place off.
                let beta = if rng.below(2) == 0 {
                    SANITY_BOUND_BETAS_DEG[rng.below(SANITY_BOUNDS)].to_radians()
                } else {
                    rng.uniform_range(0.0, 0.6) as f32
                };
                let thresh = test.sanity_threshold_rad(beta);
                let nudge = |x: f32, rng: &mut crate::rng::SeededRng| {
                    let mut x = x;
                    for _ in 0..rng.below(6) {
                        x = if rng.below(2) == 0 { x.next_up() } else { x.next_down() };
                    }
                    x
                };
                let (ct, cb) = (nudge(thresh.cos(), &mut rng), nudge(beta.cos(), &mut rng));
                cases.push((ct.min(1.0), cb.clamp(-1.0, 1.0)));
            }
            let mut sure = 0usize;
            let mut small_beta = 0usize;
            for &(cos_theta, cos_beta) in &cases {
                let exact = test.sanity_passes_exactly(cos_theta, cos_beta);
                assert_eq!(test.sanity_passes(cos_theta, cos_beta), exact, "variant {v}: cos theta {cos_theta}, cos beta {cos_beta}");
                let is_sure = test.is_sure_pass(cos_theta, cos_beta);
                assert!(!is_sure || exact, "variant {v}: a sure pass the exact test fails");
                if cos_beta >= 5f32.to_radians().cos() && cos_theta <= 10f32.to_radians().cos() {
                    small_beta += 1;
                    sure += usize::from(is_sure);
                }
            }
            if v == 0 {
                // The default threshold is under 0.4 deg for beta up to 5 deg.
                assert!(sure * 10 >= small_beta * 9, "{sure} sure passes of {small_beta}");
            } else if v >= 6 {
                assert_eq!(sure, 0, "variant {v}: a threshold not increasing in beta has no sure passes");
            }
        }
    }

    #[test]
    fn convex_ridge_and_concave_valley() {
        let p = LccpParams::default();
        // Seen from the camera at the origin looking along +z: two patches 8 mm apart.
        let xi = Vec3::new(-0.004, 0.0, 0.2);
        let xj = Vec3::new(0.004, 0.0, 0.2);
        // Ridge (roof top towards the camera): normals lean away from each other.
        assert!(convex(xi, Vec3::new(-0.5, 0.0, -1.0), xj, Vec3::new(0.5, 0.0, -1.0), &LccpParams {
            smoothness_check: false,
            ..p
        }));
        // Valley: normals lean towards each other.
        assert!(!convex(xi, Vec3::new(0.5, 0.0, -1.0), xj, Vec3::new(-0.5, 0.0, -1.0), &p));
        // A slightly concave plane (noise) within the tolerance stays connected.
        let tilt = 4f32.to_radians().tan();
        assert!(convex(xi, Vec3::new(tilt, 0.0, -1.0), xj, Vec3::new(-tilt, 0.0, -1.0), &p));
        // Missing normals are not convex.
        assert!(!convex(xi, Vec3::NAN, xj, Vec3::Z, &p));
    }

    #[test]
    fn smoothness_check_rejects_a_step_between_parallel_patches() {
        let p = LccpParams::default();
        let n = Vec3::new(0.0, 0.0, -1.0);
        let xi = Vec3::new(-0.004, 0.0, 0.2);
        assert!(convex(xi, n, Vec3::new(0.004, 0.0, 0.2001), n, &p));
        // A 3 mm step between parallel patches: a lid over a table.
        assert!(!convex(xi, n, Vec3::new(0.004, 0.0, 0.203), n, &p));
        assert!(convex(xi, n, Vec3::new(0.004, 0.0, 0.203), n, &LccpParams { smoothness_check: false, ..p }));
    }

    #[test]
    fn sanity_criterion_rejects_patches_side_by_side_along_a_crease() {
        let p = LccpParams { smoothness_check: false, ..LccpParams::default() };
        // A ridge along y; the patches lie side by side along the ridge line (d parallel to
        // n_i x n_j), with a slight offset that makes the basic test call it convex.
        let ni = Vec3::new(-0.5, 0.0, -1.0);
        let nj = Vec3::new(0.5, 0.0, -1.0);
        let xi = Vec3::new(-0.0002, -0.004, 0.2);
        let xj = Vec3::new(0.0002, 0.004, 0.2);
        assert!(convex(xi, ni, xj, nj, &LccpParams { use_sanity_criterion: false, ..p }));
        assert!(!convex(xi, ni, xj, nj, &p));
    }

    /// Supervoxels from explicit centroids, normals, sizes and undirected edges.
    fn graph(points: &[(Vec3, Vec3, u32)], edges: &[(u32, u32)]) -> Supervoxels {
        let m = points.len();
        let mut lists = vec![Vec::new(); m];
        for &(a, b) in edges {
            lists[a as usize].push(b);
            lists[b as usize].push(a);
        }
        let mut sv = Supervoxels { voxel_resolution_m: VOXEL, seed_resolution_m: SEED, ..Supervoxels::default() };
        sv.adjacent_offsets.push(0);
        sv.member_offsets.push(0);
        let mut voxel = 0;
        for (s, (x, n, size)) in points.iter().enumerate() {
            sv.centroids_m.push(*x);
            sv.normals.push(n.normalize());
            lists[s].sort_unstable();
            sv.adjacent.extend(&lists[s]);
            sv.adjacent_offsets.push(sv.adjacent.len() as u32);
            for _ in 0..*size {
                sv.members.push(voxel);
                sv.voxel_labels.push(s as u32);
                voxel += 1;
            }
            sv.member_offsets.push(sv.members.len() as u32);
        }
        sv
    }

    #[test]
    fn regions_grow_over_convex_edges_and_small_ones_are_dropped() {
        let up = Vec3::new(0.0, 0.0, -1.0);
        // Two flat patches (0, 1) forming a valley with patch 2; patch 3 is small and alone.
        let sv = graph(
            &[
                (Vec3::new(-0.008, 0.0, 0.2), up, 40),
                (Vec3::new(0.0, 0.0, 0.2), up, 40),
                (Vec3::new(0.008, 0.0, 0.196), Vec3::new(-1.0, 0.0, -0.2), 60),
                (Vec3::new(0.05, 0.0, 0.2), up, 10),
            ],
            &[(0, 1), (1, 2)],
        );
        let plain = LccpParams { k_factor: 0, ..LccpParams::default() };
        let seg = lccp(&sv, &plain);
        assert_eq!(seg.supervoxel_labels, vec![0, 0, 1, u32::MAX]);
        assert_eq!(seg.labels, vec![0, 1]);
        // With k = 1 the lone convex edge 0-1 has no convex triangle, so it is cut.
        let seg = lccp(&sv, &LccpParams { k_factor: 1, ..LccpParams::default() });
        assert_eq!(seg.supervoxel_labels, vec![u32::MAX, u32::MAX, 2, u32::MAX]);
    }

    #[test]
    fn every_entry_of_an_edge_gets_its_convexity() {
        // Random patches with random edges: both entries of every edge hold the connection's
        // convexity (the entry (j, i) is found from the entry (i, j)).
        let mut rng = crate::rng::SeededRng::new(17);
        let unit = |rng: &mut crate::rng::SeededRng| {
            Vec3::new(rng.uniform_range(-1.0, 1.0) as f32, rng.uniform_range(-1.0, 1.0) as f32, -1.0)
        };
        let mut kinds = [0usize; 2];
        for _ in 0..20 {
            let m = 2 + rng.below(40);
            let points: Vec<(Vec3, Vec3, u32)> = (0..m)
                .map(|_| {
                    let x = Vec3::new(rng.uniform_range(-0.02, 0.02) as f32, rng.uniform_range(-0.02, 0.02) as f32, 0.2);
                    (x, unit(&mut rng), 10)
                })
                .collect();
            let mut edges = Vec::new();
            for a in 0..m as u32 {
                for b in a + 1..m as u32 {
                    if rng.below(3) == 0 {
                        edges.push((a, b));
                    }
                }
            }
            let sv = graph(&points, &edges);
            let p = LccpParams { smoothness_check: false, ..LccpParams::default() };
            let seg = lccp(&sv, &p);
            for i in 0..m {
                for (k, &j) in sv.neighbours_of(i).iter().enumerate() {
                    let j = j as usize;
                    let want = is_convex_connection(
                        sv.centroids_m[i.min(j)],
                        sv.normals[i.min(j)],
                        sv.centroids_m[i.max(j)],
                        sv.normals[i.max(j)],
                        VOXEL,
                        SEED,
                        &p,
                    );
                    assert_eq!(seg.convex[sv.adjacent_offsets[i] as usize + k], want, "edge {i}-{j} of {m}");
                    kinds[usize::from(want)] += 1;
                }
            }
        }
        assert!(kinds.iter().all(|&n| n > 100), "convex and concave entries {kinds:?}");
    }

    #[test]
    fn k_convexity_keeps_edges_in_convex_triangles() {
        let up = Vec3::new(0.0, 0.0, -1.0);
        let sv = graph(
            &[
                (Vec3::new(0.0, 0.0, 0.2), up, 30),
                (Vec3::new(0.008, 0.0, 0.2), up, 30),
                (Vec3::new(0.004, 0.007, 0.2), up, 30),
            ],
            &[(0, 1), (1, 2), (0, 2)],
        );
        let seg = lccp(&sv, &LccpParams { k_factor: 1, ..LccpParams::default() });
        assert_eq!(seg.supervoxel_labels, vec![0, 0, 0]);
        assert!(seg.convex.iter().all(|&c| c));
        // Needing two triangles cuts every edge of a lone triangle.
        let seg = lccp(&sv, &LccpParams { k_factor: 2, min_segment_voxels: 1, ..LccpParams::default() });
        assert_eq!(seg.supervoxel_labels, vec![0, 1, 2]);
        assert!(lccp(&Supervoxels::default(), &LccpParams::default()).labels.is_empty());
    }
}
