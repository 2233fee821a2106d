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
}

impl<'a> ConvexityTest<'a> {
    fn new(voxel_resolution_m: f32, seed_resolution_m: f32, params: &'a LccpParams) -> Self {
        Self {
            params,
            voxel_resolution_m,
            seed_resolution_m,
            cos_concavity_tolerance: params.concavity_tolerance_rad.cos(),
            cos_sanity_max_angle: params.sanity_max_angle_rad.cos(),
        }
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
            if cos_theta > self.cos_sanity_max_angle {
                let theta = cos_theta.acos();
                let beta = cos_beta.acos();
                let thresh = params.sanity_max_angle_rad
                    / (1.0 + (-params.sanity_slope_per_rad * (beta - params.sanity_offset_rad)).exp());
                if theta < thresh {
                    return false;
                }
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
    // copied to the entry (j, i): the criteria are symmetric.
    let mut convex0 = vec![false; sv.adjacent.len()];
    let test = ConvexityTest::new(sv.voxel_resolution_m, sv.seed_resolution_m, params);
    for i in 0..m {
        let (a, b) = (sv.adjacent_offsets[i] as usize, sv.adjacent_offsets[i + 1] as usize);
        for e in a..b {
            let j = sv.adjacent[e] as usize;
            if j < i {
                continue;
            }
            let c = test.is_convex(sv.centroids_m[i], sv.normals[i], sv.centroids_m[j], sv.normals[j]);
            convex0[e] = c;
            if let Ok(k) = sv.neighbours_of(j).binary_search(&(i as u32)) {
                convex0[sv.adjacent_offsets[j] as usize + k] = c;
            }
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
