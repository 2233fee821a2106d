//! Voxel normals: the smallest principal axis of the voxels around each voxel, oriented towards
//! the camera.
//!
//! VCCS (Papon et al. CVPR 2013, section 3) computes each voxel's normal from its neighbourhood
//! in the voxel adjacency graph. Two neighbourhoods are offered ([`NormalNeighbourhood`]):
//!
//! - **`TwoRing`** (default) is PCL's `SupervoxelClustering`: the voxel, its 26-neighbours and
//!   their 26-neighbours, concatenated *with repetition* (PCL does not remove duplicates, so a
//!   voxel counts once per path of length 0, 1 or 2 through neighbours that reaches it, which
//!   weights the centre). With `m(u) = (1, x, y, z, xx, xy, xz, yy, yz, zz)` a voxel centroid's
//!   moments and `S1(u) = m(u) + sum_{w in N(u)} m(w)`, the multiset's moments are
//!   `M(v) = m(v) + sum_{u in N(v)} S1(u)`: two passes over the adjacency lists.
//! - **`Cube { radius_voxels: r }`**: every occupied voxel whose key is within Chebyshev distance
//!   `r` of `v`'s, counted once. The moments are prefix-summed in the grid's sorted order, and
//!   the cube is one contiguous run per neighbouring grid row (see [`super::voxel`]), so each
//!   voxel costs `(2r+1)^2` range differences. On the synthetic scenes of the segmentation tests
//!   `r = 2` segments a little better than the 2-ring (5 against 12 of 224 cases of the
//!   `sweep_scenes` test miss its 80 % coverage / 90 % purity bar, most of them the top ring of
//!   can 03 seen steeply from above), at about twice the cost.
//!
//! From the moments, `C = M2 / n - m m^T` (the covariance), and the normal is the unit
//! eigenvector of the smallest eigenvalue of `C`, flipped so that `n . (viewpoint - x_v) >= 0`
//! (PCL's `flipNormalTowardsViewpoint`). The eigenvector comes from Newton's method on the
//! characteristic polynomial and a cross product of two rows of `C - lambda_min I`
//! ([`smallest_eigenvector`]); [`plane_fit`] gives all three eigenvalues in closed form
//! (Smith 1961, "Eigenvalues of a symmetric 3x3 matrix", Commun. ACM 4:168) with the Jacobi
//! solver [`crate::geometry::symmetric_eigen3`] as fallback.

use glam::{DMat3, DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::collect_reserved;
use super::voxel::{GridRows, Stencil, VoxelAdjacency, VoxelGrid, for_each_window};
use crate::geometry::symmetric_eigen3;

/// Which voxels a voxel's normal is computed from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NormalNeighbourhood {
    /// PCL's VCCS 2-ring with repetition (see the module docs).
    TwoRing,
    /// The cube of Chebyshev radius `radius_voxels`, each voxel once.
    Cube {
        /// Chebyshev radius, voxels.
        radius_voxels: u32,
    },
}

/// Parameters of the normal estimation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NormalParams {
    /// The neighbourhood.
    pub neighbourhood: NormalNeighbourhood,
    /// Fewest voxels in the neighbourhood (counted with repetition for the 2-ring) for a normal;
    /// fewer gives NaN.
    pub min_voxels: u32,
    /// The point normals face, metres (camera frame).
    pub viewpoint_m: Vec3,
}

impl Default for NormalParams {
    /// - `neighbourhood = TwoRing`: what PCL's VCCS, and so robin, computes; it reaches 2 voxels
    ///   (10 mm across at 2 mm voxels), enough to average out the D435's 1 mm depth steps below
    ///   300 mm (facts.md "Depth camera"), which the 26-neighbourhood alone (6 mm) does not.
    /// - `min_voxels = 6`: a flat patch gives the 2-ring about 100 entries (25 for a radius-2
    ///   cube); fewer than 6 is an isolated speck or a strand end (flying pixels at depth edges)
    ///   whose smallest principal axis is noise.
    /// - `viewpoint_m = 0`: the camera origin (the clouds are in the camera frame).
    fn default() -> Self {
        Self { neighbourhood: NormalNeighbourhood::TwoRing, min_voxels: 6, viewpoint_m: Vec3::ZERO }
    }
}

/// Relative size of the largest cross product of two rows of `C - lambda_min I` (after scaling
/// `C` to unit max entry) below which the fast eigenvector is not trusted (two nearly equal
/// smallest eigenvalues) and the Jacobi solver decides.
const FAST_EIGEN_MIN_CROSS: f64 = 1e-10;

/// Eigen-decomposition summary of a 3x3 covariance for plane fitting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneFit {
    /// Unit eigenvector of the smallest eigenvalue (sign arbitrary).
    pub normal: DVec3,
    /// Eigenvalues, ascending (in the input's units).
    pub values: [f64; 3],
}

/// The smallest principal axis and the eigenvalues of the symmetric matrix with entries
/// `[xx, xy, xz, yy, yz, zz]`; `None` for a non-finite, zero or isotropic matrix.
pub fn plane_fit(c: [f64; 6]) -> Option<PlaneFit> {
    let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let [a, b, cc, d, e, f] = c.map(|v| v / scale);
    let q = (a + d + f) / 3.0;
    let (a1, d1, f1) = (a - q, d - q, f - q);
    let p1 = b * b + cc * cc + e * e;
    let p2 = a1 * a1 + d1 * d1 + f1 * f1 + 2.0 * p1;
    if p2 <= f64::EPSILON {
        return None; // A multiple of the identity: every direction is an eigenvector.
    }
    let p = (p2 / 6.0).sqrt();
    let det = a1 * (d1 * f1 - e * e) - b * (b * f1 - e * cc) + cc * (b * e - d1 * cc);
    let r = (det / (2.0 * p * p * p)).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let lambda_max = q + 2.0 * p * phi.cos();
    let lambda_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let lambda_mid = 3.0 * q - lambda_min - lambda_max;
    let values = [lambda_min * scale, lambda_mid * scale, lambda_max * scale];
    let r0 = DVec3::new(a - lambda_min, b, cc);
    let r1 = DVec3::new(b, d - lambda_min, e);
    let r2 = DVec3::new(cc, e, f - lambda_min);
    let candidates = [r0.cross(r1), r0.cross(r2), r1.cross(r2)];
    let best = candidates.iter().copied().max_by(|x, y| x.length_squared().total_cmp(&y.length_squared()));
    match best {
        Some(v) if v.length_squared() > FAST_EIGEN_MIN_CROSS => Some(PlaneFit { normal: v.normalize(), values }),
        _ => {
            let m = DMat3::from_cols(DVec3::new(a, b, cc), DVec3::new(b, d, e), DVec3::new(cc, e, f));
            let eig = symmetric_eigen3(m);
            eig.values[0].is_finite().then(|| PlaneFit { normal: eig.vectors[0], values: eig.values.map(|v| v * scale) })
        }
    }
}

/// Smallest gap between the two smallest eigenvalues, relative to the trace, for a normal;
/// closer eigenvalues (a line-like or isotropic neighbourhood) have no unique normal.
const FAST_EIGEN_MIN_GAP: f64 = 1e-6;

/// Most Newton steps on the characteristic polynomial for the smallest eigenvalue (see
/// [`smallest_eigenvector`]); from 0 the iteration increases monotonically to the root and
/// converges quadratically for a simple root, so plane-like spectra need 2 to 4.
const NEWTON_MAX_STEPS: usize = 8;

/// Newton stops when a step is this small, and its result is trusted when the polynomial
/// (trace scaled to 1, so at most 1/27) is this close to 0 there.
const NEWTON_TOLERANCE: f64 = 1e-13;

/// The unit eigenvector of the smallest eigenvalue of the symmetric positive semi-definite
/// matrix with entries `[xx, xy, xz, yy, yz, zz]` (a covariance); `None` for a non-finite or
/// zero matrix and when the two smallest eigenvalues are within `1e-6` of the trace of each other
/// (a line-like or isotropic neighbourhood has no unique normal).
///
/// With the trace scaled to 1, the characteristic polynomial
/// `p(l) = det(C - l I) = -l^3 + l^2 - c1 l + c0` is convex and decreasing on `[0, l_min]`, so
/// Newton's method from `l = 0` climbs to `l_min` without overshoot; the other two eigenvalues
/// then solve `m + M = 1 - l`, `m M = c1 - l (1 - l)`; the eigenvector is the largest cross
/// product of two rows of `C - l_min I`. When Newton has not converged (a near multiple root)
/// [`plane_fit`] decides.
pub fn smallest_eigenvector(c: [f64; 6]) -> Option<DVec3> {
    let [v] = smallest_eigenvectors(&[c]);
    v
}

/// [`smallest_eigenvector`] of `N` matrices at once, each result exactly the single one's.
///
/// Newton's steps are a chain of divisions, each waiting for the last, and the step count varies
/// (2 to 4), so its loop exit is mispredicted about once per matrix, and one matrix's chain
/// cannot overlap the next one's. Here the `N` chains advance in lockstep: a lane that has
/// stopped keeps its root while the others step on, so its arithmetic is the single run's.
pub fn smallest_eigenvectors<const N: usize>(cs: &[[f64; 6]; N]) -> [Option<DVec3>; N] {
    let roots = NewtonRoots::of(cs);
    let ends = roots.at_roots();
    std::array::from_fn(|i| match (roots.usable[i], ends[i]) {
        (true, AtRoot::Found { normal, .. }) => Some(normal),
        (true, AtRoot::NoUniqueNormal) => None,
        (true, AtRoot::Unresolved) | (false, _) => plane_fit(cs[i]).map(|f| f.normal),
    })
}

/// [`plane_fit`] of `N` matrices at once, from the smallest eigenvalue by the lockstep Newton
/// iteration of [`smallest_eigenvectors`] instead of the trigonometric solution of the cubic
/// (an `acos` and two `cos` per matrix): the eigenvalues are `l` and the two roots of
/// `m + M = 1 - l`, `m M = c1 - l (1 - l)`, times the trace, and the normal is the largest cross
/// product of two rows of `C - l I`. Where that fails (Newton not converged, two nearly equal
/// smallest eigenvalues, a small cross product, a zero trace) the matrix goes to [`plane_fit`],
/// so the results are [`plane_fit`]'s up to rounding. The supervoxel plane refits use it: in
/// `perf record` of `dorsal bench --frames 10 --repeat 8` (2-core machine), the normals, the
/// plane fits and their `acos` / `cos` took 9.9 % of the samples before and 9.1 % after, with
/// `dorsal eval`, both replays and the pose sweeps identical.
pub fn plane_fits<const N: usize>(cs: &[[f64; 6]; N]) -> [Option<PlaneFit>; N] {
    let roots = NewtonRoots::of(cs);
    let ends = roots.at_roots();
    std::array::from_fn(|i| match (roots.usable[i], ends[i]) {
        (true, AtRoot::Found { second, largest, normal }) => {
            let t = roots.trace[i];
            Some(PlaneFit { normal, values: [roots.l[i] * t, second * t, largest * t] })
        }
        _ => plane_fit(cs[i]),
    })
}

/// The smallest eigenvalues of `N` trace-scaled matrices by Newton's method in lockstep (see
/// [`smallest_eigenvectors`]).
struct NewtonRoots<const N: usize> {
    trace: [f64; N],
    /// Trace finite and positive (the other lanes hold garbage, never used).
    usable: [bool; N],
    scaled: [[f64; 6]; N],
    c1: [f64; N],
    /// The root reached.
    l: [f64; N],
    /// The characteristic polynomial at `l`.
    residual: [f64; N],
}

impl<const N: usize> NewtonRoots<N> {
    fn of(cs: &[[f64; 6]; N]) -> Self {
        let trace: [f64; N] = std::array::from_fn(|i| cs[i][0] + cs[i][3] + cs[i][5]);
        let usable: [bool; N] = trace.map(|t| t.is_finite() && t > 0.0);
        let scaled: [[f64; 6]; N] = std::array::from_fn(|i| cs[i].map(|v| v / trace[i]));
        let c1: [f64; N] = std::array::from_fn(|i| {
            let [a, b, cc, d, e, f] = scaled[i];
            a * d - b * b + a * f - cc * cc + d * f - e * e
        });
        let c0: [f64; N] = std::array::from_fn(|i| {
            let [a, b, cc, d, e, f] = scaled[i];
            a * (d * f - e * e) - b * (b * f - e * cc) + cc * (b * e - d * cc)
        });
        let poly = |i: usize, l: f64| ((1.0 - l) * l - c1[i]) * l + c0[i];
        let mut l = [0.0f64; N];
        let mut stepping = usable;
        for _ in 0..NEWTON_MAX_STEPS {
            if !stepping.iter().any(|&s| s) {
                break;
            }
            for i in 0..N {
                // One Newton step unless the slope is not negative; a NaN slope steps on (to NaN).
                let dp = (2.0 - 3.0 * l[i]) * l[i] - c1[i];
                let step = poly(i, l[i]) / dp;
                let moves = stepping[i] && (dp < 0.0 || dp.is_nan());
                if moves {
                    l[i] -= step;
                }
                stepping[i] = moves && (step.abs() > NEWTON_TOLERANCE || step.is_nan());
            }
        }
        let residual = std::array::from_fn(|i| poly(i, l[i]));
        Self { trace, usable, scaled, c1, l, residual }
    }
    /// What each lane's root gives, in lockstep: each lane's arithmetic is the one-matrix
    /// form's (the tests' `at_root`, which they hold every lane to bit for bit), all of it done
    /// for every lane and the tests applied at the end, so that the four lanes' square roots and
    /// divisions overlap instead of each waiting behind a mispredicted exit. (The compiler keeps
    /// the square roots scalar, and pairs the divisions within a lane.) `dorsal bench --frames 4
    /// --repeat 10`, 3 alternated pairs on the 2-core machine: segment stage median 1.000-1.011
    /// -> 0.995-0.998 ms, the same normals. The lanes of an unusable trace hold garbage, as in
    /// [`Self::of`].
    fn at_roots(&self) -> [AtRoot; N] {
        // Per lane: the other two eigenvalues `m <= M` (`m + M = 1 - l`, `m M = c1 - l (1 - l)`),
        // and the largest cross product of two rows of `scaled - l I` with its squared length
        // (glam's `cross` and `length_squared`, written out per component so that each is an
        // array the compiler can pack).
        let mut second = [0.0f64; N];
        let mut largest = [0.0f64; N];
        let (mut vx, mut vy, mut vz, mut lv) = ([0.0f64; N], [0.0f64; N], [0.0f64; N], [0.0f64; N]);
        // One loop per step, on whole arrays: the compiler packs such loops across lanes, not
        // loops that also gather the matrices' entries.
        let mut disc = [0.0f64; N];
        for (i, d) in disc.iter_mut().enumerate() {
            let (c1, l) = (self.c1[i], self.l[i]);
            let sum = 1.0 - l;
            *d = (sum * sum - 4.0 * (c1 - l * sum)).max(0.0);
        }
        for d in &mut disc {
            *d = d.sqrt();
        }
        for i in 0..N {
            let sum = 1.0 - self.l[i];
            second[i] = 0.5 * (sum - disc[i]);
            largest[i] = 0.5 * (sum + disc[i]);
        }
        for i in 0..N {
            let l = self.l[i];
            let [a, b, cc, d, e, f] = self.scaled[i];
            let (r0, r1, r2) = ([a - l, b, cc], [b, d - l, e], [cc, e, f - l]);
            let cross = |p: [f64; 3], q: [f64; 3]| {
                [p[1] * q[2] - q[1] * p[2], p[2] * q[0] - q[2] * p[0], p[0] * q[1] - q[0] * p[1]]
            };
            let (x, y, z) = (cross(r0, r1), cross(r0, r2), cross(r1, r2));
            let len2 = |v: [f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            let (lx, ly, lz) = (len2(x), len2(y), len2(z));
            let take_x = lx >= ly && lx >= lz;
            let take_y = ly >= lz;
            let pick = |k: usize| if take_x { x[k] } else if take_y { y[k] } else { z[k] };
            (vx[i], vy[i], vz[i]) = (pick(0), pick(1), pick(2));
            lv[i] = if take_x { lx } else if take_y { ly } else { lz };
        }
        let mut root = lv;
        for r in &mut root {
            *r = r.sqrt();
        }
        let unit = |v: [f64; N]| -> [f64; N] {
            let mut u = v;
            for (u, r) in u.iter_mut().zip(&root) {
                *u /= r;
            }
            u
        };
        let (ux, uy, uz) = (unit(vx), unit(vy), unit(vz));
        std::array::from_fn(|i| {
            let residual = self.residual[i].abs();
            let gap = second[i] - self.l[i];
            if residual.is_nan() || residual > NEWTON_TOLERANCE {
                AtRoot::Unresolved
            } else if gap.is_nan() || gap <= FAST_EIGEN_MIN_GAP {
                AtRoot::NoUniqueNormal
            } else if lv[i] > FAST_EIGEN_MIN_CROSS && lv[i].is_finite() {
                AtRoot::Found { second: second[i], largest: largest[i], normal: DVec3::new(ux[i], uy[i], uz[i]) }
            } else {
                AtRoot::Unresolved
            }
        })
    }
}

/// What Newton's root `l` of a trace-scaled matrix gives ([`NewtonRoots::at_roots`]).
#[derive(Clone, Copy, Debug, PartialEq)]
enum AtRoot {
    /// The other two eigenvalues (scaled) and the unit eigenvector of `l`.
    Found { second: f64, largest: f64, normal: DVec3 },
    /// Two (nearly) equal smallest eigenvalues: a line or a blob, no unique normal.
    NoUniqueNormal,
    /// Newton did not converge (a near multiple root) or the cross product is too small to
    /// trust: [`plane_fit`] decides.
    Unresolved,
}

/// The one-matrix form of [`NewtonRoots::at_roots`], as it was before the lockstep; the tests
/// hold every lane to it bit for bit.
#[cfg(test)]
fn at_root(scaled: [f64; 6], c1: f64, l: f64, residual: f64) -> AtRoot {
    // The other two eigenvalues `m <= M`: `m + M = 1 - l`, `m M = c1 - l (1 - l)`.
    let other_eigenvalues = |c1: f64, l: f64| {
        let sum = 1.0 - l;
        let disc = (sum * sum - 4.0 * (c1 - l * sum)).max(0.0).sqrt();
        (0.5 * (sum - disc), 0.5 * (sum + disc))
    };
    // The unit vector along the largest cross product of two rows of `scaled - l I`, when it is
    // large enough to trust.
    let null_vector = |scaled: [f64; 6], l: f64| {
        let [a, b, cc, d, e, f] = scaled;
        let r0 = DVec3::new(a - l, b, cc);
        let r1 = DVec3::new(b, d - l, e);
        let r2 = DVec3::new(cc, e, f - l);
        let x = r0.cross(r1);
        let y = r0.cross(r2);
        let z = r1.cross(r2);
        let (lx, ly, lz) = (x.length_squared(), y.length_squared(), z.length_squared());
        let (v, lv) = if lx >= ly && lx >= lz {
            (x, lx)
        } else if ly >= lz {
            (y, ly)
        } else {
            (z, lz)
        };
        (lv > FAST_EIGEN_MIN_CROSS && lv.is_finite()).then(|| v / lv.sqrt())
    };
    let residual = residual.abs();
    if residual.is_nan() || residual > NEWTON_TOLERANCE {
        return AtRoot::Unresolved;
    }
    let (second, largest) = other_eigenvalues(c1, l);
    let gap = second - l;
    if gap.is_nan() || gap <= FAST_EIGEN_MIN_GAP {
        return AtRoot::NoUniqueNormal;
    }
    match null_vector(scaled, l) {
        Some(normal) => AtRoot::Found { second, largest, normal },
        None => AtRoot::Unresolved,
    }
}

/// `solve` on the matrices of `items` (each with the index it belongs to) in lockstep groups of
/// [`EIGEN_LANES`] (`solve_group`), the remainder one at a time (`solve_one`; both the same
/// function at two widths, whose lanes equal single runs), and `set(index, result)` for each.
pub(crate) fn in_lockstep<R>(
    items: &[(usize, [f64; 6])],
    solve_group: impl Fn(&[[f64; 6]; EIGEN_LANES]) -> [R; EIGEN_LANES],
    solve_one: impl Fn(&[[f64; 6]; 1]) -> [R; 1],
    mut set: impl FnMut(usize, R),
) {
    let mut groups = items.chunks_exact(EIGEN_LANES);
    for group in groups.by_ref() {
        let cs: [[f64; 6]; EIGEN_LANES] = std::array::from_fn(|k| group[k].1);
        for (&(index, _), result) in group.iter().zip(solve_group(&cs)) {
            set(index, result);
        }
    }
    for &(index, c) in groups.remainder() {
        let [result] = solve_one(&[c]);
        set(index, result);
    }
}

/// The normal of every voxel of `grid` (unit, facing `viewpoint_m`), NaN where the
/// neighbourhood holds fewer than `min_voxels` voxels or has no unique normal. `adjacency` is
/// the grid's 26-adjacency ([`super::voxel::voxel_adjacency`]); the 2-ring needs it.
pub fn estimate_normals(grid: &VoxelGrid, adjacency: &VoxelAdjacency, params: &NormalParams) -> Vec<Vec3> {
    match params.neighbourhood {
        NormalNeighbourhood::TwoRing => two_ring_normals(grid, adjacency, params),
        NormalNeighbourhood::Cube { radius_voxels } => cube_normals(grid, radius_voxels, params),
    }
}

/// The moments of a point relative to `origin`.
fn moments_of(p: Vec3, origin: DVec3) -> [f64; MOMENTS] {
    let p = p.as_dvec3() - origin;
    [1.0, p.x, p.y, p.z, p.x * p.x, p.x * p.y, p.x * p.z, p.y * p.y, p.y * p.z, p.z * p.z]
}

/// Normals over cubes of Chebyshev radius `r` (prefix sums over grid rows).
fn cube_normals(grid: &VoxelGrid, r: u32, params: &NormalParams) -> Vec<Vec3> {
    let n = grid.len();
    let mut normals = vec![Vec3::NAN; n];
    if n == 0 {
        return normals;
    }
    let origin = grid.centroids_m[0].as_dvec3();
    // Flat prefix sums, MOMENTS values per entry: entry i sums voxels 0 .. i.
    let mut prefix: Vec<f64> = Vec::with_capacity((n + 1) * MOMENTS);
    let mut acc = [0.0f64; MOMENTS];
    prefix.extend_from_slice(&acc);
    for c in &grid.centroids_m {
        let m = moments_of(*c, origin);
        for k in 0..MOMENTS {
            acc[k] += m[k];
        }
        prefix.extend_from_slice(&acc);
    }
    let moments_at = |i: u32| -> Option<&[f64; MOMENTS]> {
        let i = i as usize * MOMENTS;
        prefix.get(i..i + MOMENTS).and_then(|s| s.try_into().ok())
    };
    let rows = GridRows::of(grid);
    for_each_window(&rows, &Stencil::cube(r), |v, windows| {
        let mut s = [0.0f64; MOMENTS];
        for w in windows {
            if let (Some(pa), Some(pb)) = (moments_at(w.lo), moments_at(w.hi)) {
                for k in 0..MOMENTS {
                    s[k] += pb[k] - pa[k];
                }
            }
        }
        normals[v] = normal_from_moments(&s, grid.centroids_m[v], params);
    });
    normals
}

/// The normal from summed moments `(n, x, y, z, xx, xy, xz, yy, yz, zz)`: NaN when `n` is below
/// `min_voxels` or the covariance has no unique smallest axis.
fn normal_from_moments(s: &[f64; MOMENTS], at_m: Vec3, params: &NormalParams) -> Vec3 {
    covariance_of_moments(s, params).map_or(Vec3::NAN, |cov| facing(smallest_eigenvector(cov), at_m, params))
}

/// The covariance `[xx, xy, xz, yy, yz, zz]` of summed moments (see [`normal_from_moments`]);
/// `None` when `n` is below `min_voxels`.
fn covariance_of_moments(s: &[f64; MOMENTS], params: &NormalParams) -> Option<[f64; 6]> {
    let count = s[0];
    if count < f64::from(params.min_voxels.max(3)) {
        return None;
    }
    let inv = 1.0 / count;
    let (mx, my, mz) = (s[1] * inv, s[2] * inv, s[3] * inv);
    Some([
        s[4] * inv - mx * mx,
        s[5] * inv - mx * my,
        s[6] * inv - mx * mz,
        s[7] * inv - my * my,
        s[8] * inv - my * mz,
        s[9] * inv - mz * mz,
    ])
}

/// The unit normal `nrm` of the voxel at `at_m` turned to face the viewpoint; NaN for `None`.
fn facing(nrm: Option<DVec3>, at_m: Vec3, params: &NormalParams) -> Vec3 {
    match nrm {
        Some(nrm) => {
            let nrm = nrm.as_vec3();
            if nrm.dot(params.viewpoint_m - at_m) < 0.0 { -nrm } else { nrm }
        }
        None => Vec3::NAN,
    }
}

/// A voxel centroid's moments `(1, x, y, z | xx, xy, xz, yy | yz, zz, 0, 0)` in single precision,
/// relative to the grid's mean centroid, packed in three SIMD lanes of four (for the 2-ring
/// sums, which add such moments about 30 times per voxel).
#[derive(Clone, Copy, Debug, Default)]
struct Moments4([glam::Vec4; 3]);

impl Moments4 {
    fn of(p: Vec3, origin: Vec3) -> Self {
        let d = p - origin;
        Self([
            glam::Vec4::new(1.0, d.x, d.y, d.z),
            glam::Vec4::new(d.x * d.x, d.x * d.y, d.x * d.z, d.y * d.y),
            glam::Vec4::new(d.y * d.z, d.z * d.z, 0.0, 0.0),
        ])
    }

    #[inline]
    fn add(&mut self, o: &Self) {
        self.0[0] += o.0[0];
        self.0[1] += o.0[1];
        self.0[2] += o.0[2];
    }

    /// The moments in the order of [`normal_from_moments`], relative to the same origin.
    fn to_f64(self) -> [f64; MOMENTS] {
        let [a, b, c] = self.0;
        [a.x, a.y, a.z, a.w, b.x, b.y, b.z, b.w, c.x, c.y].map(f64::from)
    }
}

/// PCL VCCS's 2-ring normals (see the module docs).
///
/// The ring sums run in single precision about the grid's mean centroid: coordinates are then
/// within the crop box's half-diagonal (about 0.17 m for the paper's box), so an entry of the
/// second moments carries an absolute rounding error of about `eps_f32 * 0.03 m^2 = 2e-9 m^2`
/// (times the square root of the ~30 terms summed), against a gap of about `1e-5 m^2` between
/// the two smallest eigenvalues of a 10 mm surface patch: the normal moves by about
/// `2e-9 / 1e-5 = 2e-4 rad` (0.01 deg), far below the 4-6 deg noise of the normals themselves.
/// The covariance and its eigenvector are then computed in double precision.
fn two_ring_normals(grid: &VoxelGrid, adjacency: &VoxelAdjacency, params: &NormalParams) -> Vec<Vec3> {
    let n = grid.len();
    if n == 0 || adjacency.offsets.len() != n + 1 {
        return vec![Vec3::NAN; n];
    }
    let origin = grid.centroids_m.iter().map(|c| c.as_dvec3()).sum::<DVec3>() / n as f64;
    let origin = origin.as_vec3();
    let moments: Vec<Moments4> = grid.centroids_m.iter().map(|c| Moments4::of(*c, origin)).collect();
    // The neighbour lists in order, one after the other (`offsets` has n + 1 entries).
    let lists = adjacency
        .offsets
        .windows(2)
        .map(|w| adjacency.neighbours.get(w[0] as usize..w[1] as usize).unwrap_or(&[]));
    let ring_sum = |src: &[Moments4], list: &[u32], own: &Moments4| {
        let mut s = *own;
        for &w in list {
            if let Some(m) = src.get(w as usize) {
                s.add(m);
            }
        }
        s
    };
    let s1: Vec<Moments4> =
        moments.iter().zip(lists.clone()).map(|(m, list)| ring_sum(&moments, list, m)).collect();
    // The 2-ring sums of all voxels first, then the eigenvectors in a loop of their own (now in
    // lockstep groups, see below): its iterations are short chains of divisions (the same
    // arithmetic; criterion `4_normals` on 4 mm cells, best of three alternated runs on the 2-core
    // machine: ball_on_table 230 -> 209 us, cap_on_can 95 -> 88 us, clutter_4_objects 282 ->
    // 265 us, table_oblique 306 -> 280 us).
    let s2: Vec<Moments4> = moments.iter().zip(lists).map(|(m, list)| ring_sum(&s1, list, m)).collect();
    // The covariances of the voxels with enough neighbours, then their eigenvectors in lockstep
    // groups ([`smallest_eigenvectors`]).
    let covariances: Vec<(usize, [f64; 6])> = collect_reserved(
        s2.iter().enumerate().filter_map(|(v, s)| covariance_of_moments(&s.to_f64(), params).map(|c| (v, c))),
    );
    let mut normals = vec![Vec3::NAN; n];
    in_lockstep(&covariances, smallest_eigenvectors, smallest_eigenvectors, |v, nrm| {
        if let (Some(out), Some(&at)) = (normals.get_mut(v), grid.centroids_m.get(v)) {
            *out = facing(nrm, at, params);
        }
    });
    normals
}

/// Covariances whose eigenvectors [`two_ring_normals`] computes in lockstep. Criterion
/// `4_normals` on 4 mm cells (2-core machine, alternated runs), one at a time -> 2 -> 4:
/// ball_on_table 213-216 -> 177-183 -> 157-208 us, clutter_4_objects 306-332 -> 223-309 ->
/// 196-203 us, table_oblique 296-322 -> 224-241 -> 206-236 us.
const EIGEN_LANES: usize = 4;

/// Moments per voxel in the prefix sums: count, x, y, z, xx, xy, xz, yy, yz, zz.
const MOMENTS: usize = 10;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::voxel::{VoxelGridParams, voxel_adjacency, voxel_grid};
    use crate::rng::SeededRng;

    fn neighbourhoods() -> [NormalParams; 3] {
        let d = NormalParams::default();
        [
            d,
            NormalParams { neighbourhood: NormalNeighbourhood::Cube { radius_voxels: 2 }, ..d },
            NormalParams { neighbourhood: NormalNeighbourhood::Cube { radius_voxels: 3 }, ..d },
        ]
    }

    fn random_rotation(rng: &mut SeededRng) -> DMat3 {
        let mut angle = || rng.uniform_range(-3.0, 3.0);
        DMat3::from_quat(glam::DQuat::from_euler(glam::EulerRot::XYZ, angle(), angle(), angle()))
    }

    /// The `[xx, xy, xz, yy, yz, zz]` entries of a symmetric matrix.
    fn entries(m: DMat3) -> [f64; 6] {
        [m.x_axis.x, m.y_axis.x, m.z_axis.x, m.y_axis.y, m.z_axis.y, m.z_axis.z]
    }

    #[test]
    fn fast_eigenvector_matches_jacobi() {
        let mut rng = SeededRng::new(5);
        for _ in 0..2000 {
            let r = random_rotation(&mut rng);
            // Plane-like spectra as in normal estimation: one small eigenvalue.
            let small = rng.uniform_range(1e-9, 1e-3);
            let d = DMat3::from_diagonal(DVec3::new(small, rng.uniform_range(0.01, 1.0), rng.uniform_range(0.01, 1.0)));
            let m = r * d * r.transpose();
            let c = entries(m);
            let fast = smallest_eigenvector(c).expect("well conditioned");
            let reference = symmetric_eigen3(m);
            assert!(fast.dot(reference.vectors[0]).abs() > 1.0 - 1e-9, "fast {fast} reference {reference:?}");
            let values = plane_fit(c).expect("well conditioned").values;
            for (v, r) in values.iter().zip(reference.values) {
                assert!((v - r).abs() < 1e-9, "eigenvalues {values:?} reference {reference:?}");
            }
        }
        assert!(smallest_eigenvector([1.0, 0.0, 0.0, 1.0, 0.0, 1.0]).is_none());
        assert!(smallest_eigenvector([f64::NAN, 0.0, 0.0, 1.0, 0.0, 1.0]).is_none());
        assert!(smallest_eigenvector([0.0; 6]).is_none());
        // Two equal small eigenvalues (a line along x): no unique normal.
        assert!(smallest_eigenvector([1.0, 0.0, 0.0, 1e-6, 0.0, 1e-6]).is_none());
        // plane_fit still reports its spectrum.
        let line = plane_fit([1.0, 0.0, 0.0, 1e-6, 0.0, 1e-6]).expect("line");
        assert!((line.values[2] - 1.0).abs() < 1e-9 && line.normal.x.abs() < 1e-9);
    }

    /// Covariances that take the eigen solvers' fallbacks: isotropic, zero, non-finite,
    /// line-like, with a (near-)zero eigenvalue, and negative.
    fn awkward_covariances() -> Vec<[f64; 6]> {
        vec![
            [1.0, 0.0, 0.0, 1.0, 0.0, 1.0],
            [0.0; 6],
            [f64::NAN, 0.0, 0.0, 1.0, 0.0, 1.0],
            [f64::INFINITY, 0.0, 0.0, 1.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 1e-6, 0.0, 1e-6],
            [1.0, 0.0, 0.0, 1.0, 0.0, 1e-12],
            [-1.0, 0.0, 0.0, 0.5, 0.0, 0.2],
        ]
    }

    #[test]
    fn lockstep_eigenvectors_equal_the_single_ones() {
        // Plane-like, line-like, isotropic, near-multiple, zero and non-finite matrices, paired
        // every way, so that lanes stop after different step counts or take the fallbacks.
        let mut rng = SeededRng::new(11);
        let mut cases = awkward_covariances();
        for _ in 0..300 {
            let r = random_rotation(&mut rng);
            let small = 10f64.powf(rng.uniform_range(-12.0, 0.0));
            let mid = if rng.uniform_range(0.0, 1.0) < 0.2 { small * 1.000_001 } else { rng.uniform_range(0.01, 1.0) };
            let m = r * DMat3::from_diagonal(DVec3::new(small, mid, rng.uniform_range(0.01, 1.0))) * r.transpose();
            cases.push(entries(m));
        }
        let bits = |v: Option<DVec3>| v.map(|v| v.to_array().map(f64::to_bits));
        for (i, &a) in cases.iter().enumerate() {
            for &b in cases.iter().skip(i).take(12) {
                let [pa, pb] = smallest_eigenvectors(&[a, b]);
                assert_eq!(bits(pa), bits(smallest_eigenvector(a)), "{a:?} beside {b:?}");
                assert_eq!(bits(pb), bits(smallest_eigenvector(b)), "{b:?} beside {a:?}");
            }
        }
        // The width two_ring_normals uses, every run of consecutive cases.
        for group in cases.windows(EIGEN_LANES) {
            let cs: [[f64; 6]; EIGEN_LANES] = std::array::from_fn(|k| group[k]);
            for (c, got) in cs.iter().zip(smallest_eigenvectors(&cs)) {
                assert_eq!(bits(got), bits(smallest_eigenvector(*c)), "{c:?} in {cs:?}");
            }
        }
    }

    #[test]
    fn lockstep_root_ends_are_the_single_ones_bit_for_bit() {
        // Every lane of `at_roots` against the one-matrix `at_root`, over spectra that take each
        // of its exits: plane-like, near-double smallest eigenvalues, line-like, isotropic, zero,
        // negative and non-finite matrices, at every offset in a group.
        let mut rng = SeededRng::new(31);
        let mut cases = awkward_covariances();
        for _ in 0..3000 {
            let r = random_rotation(&mut rng);
            let scale = 10f64.powf(rng.uniform_range(-10.0, 0.0));
            let small = scale * 10f64.powf(rng.uniform_range(-12.0, 0.0));
            let mid = match rng.below(4) {
                0 => small * (1.0 + 10f64.powf(rng.uniform_range(-9.0, -3.0))),
                _ => scale * rng.uniform_range(0.01, 1.0),
            };
            let m = r * DMat3::from_diagonal(DVec3::new(small, mid, scale * rng.uniform_range(0.01, 1.0))) * r.transpose();
            cases.push(entries(m));
        }
        let bits = |a: AtRoot| match a {
            AtRoot::Found { second, largest, normal } => {
                Some([second, largest, normal.x, normal.y, normal.z].map(f64::to_bits))
            }
            AtRoot::NoUniqueNormal => Some([0; 5]),
            AtRoot::Unresolved => None,
        };
        let mut exits = [0usize; 3];
        for group in cases.windows(EIGEN_LANES) {
            let cs: [[f64; 6]; EIGEN_LANES] = std::array::from_fn(|k| group[k]);
            let roots = NewtonRoots::of(&cs);
            for (i, got) in roots.at_roots().into_iter().enumerate() {
                let want = at_root(roots.scaled[i], roots.c1[i], roots.l[i], roots.residual[i]);
                assert_eq!(bits(got), bits(want), "{:?} in {cs:?}", cs[i]);
                exits[match want {
                    AtRoot::Found { .. } => 0,
                    AtRoot::NoUniqueNormal => 1,
                    AtRoot::Unresolved => 2,
                }] += 1;
            }
        }
        // Each exit was taken.
        assert!(exits.iter().all(|&e| e > 0), "exits {exits:?}");
    }

    #[test]
    fn lockstep_plane_fits_agree_with_plane_fit() {
        // Plane-like spectra of every scale (the supervoxel patches), line-like and isotropic
        // ones (which go to plane_fit), zero and non-finite matrices; in lockstep groups of every
        // offset, each lane equal to its own single run.
        let mut rng = SeededRng::new(23);
        let mut cases: Vec<[f64; 6]> = vec![
            [1.0, 0.0, 0.0, 1.0, 0.0, 1.0],
            [0.0; 6],
            [f64::NAN, 0.0, 0.0, 1.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 1e-6, 0.0, 1e-6],
            [1.0, 0.0, 0.0, 1.0, 0.0, 1e-12],
        ];
        for _ in 0..2000 {
            let r = random_rotation(&mut rng);
            let scale = 10f64.powf(rng.uniform_range(-10.0, 0.0));
            let small = scale * 10f64.powf(rng.uniform_range(-9.0, -1.0));
            let mid = scale * rng.uniform_range(0.05, 1.0);
            let m = r * DMat3::from_diagonal(DVec3::new(small, mid, scale * rng.uniform_range(0.05, 1.0))) * r.transpose();
            cases.push(entries(m));
        }
        let bits = |f: Option<PlaneFit>| f.map(|f| (f.normal.to_array().map(f64::to_bits), f.values.map(f64::to_bits)));
        for group in cases.windows(EIGEN_LANES) {
            let cs: [[f64; 6]; EIGEN_LANES] = std::array::from_fn(|k| group[k]);
            for (c, got) in cs.iter().zip(plane_fits(&cs)) {
                assert_eq!(bits(got), bits(plane_fits(&[*c])[0]), "{c:?} in {cs:?}");
            }
        }
        // Against plane_fit (which gives up on the same matrices) and the Jacobi solver: the
        // eigenvalues to 1e-9 of the trace (plane_fit's trigonometry is itself only that close
        // for a double root), the smallest one, the patch's squared residual, to 1e-6 of itself,
        // and the normal where the smallest eigenvalue is well separated.
        for c in &cases {
            let [fast] = plane_fits(&[*c]);
            assert_eq!(fast.is_some(), plane_fit(*c).is_some(), "{c:?}");
            let Some(fast) = fast else { continue };
            let m = DMat3::from_cols(DVec3::new(c[0], c[1], c[2]), DVec3::new(c[1], c[3], c[4]), DVec3::new(c[2], c[4], c[5]));
            let reference = symmetric_eigen3(m);
            let trace = c[0] + c[3] + c[5];
            for (v, r) in fast.values.iter().zip(reference.values) {
                assert!((v - r).abs() <= 1e-9 * trace, "{fast:?} against {reference:?}");
            }
            let smallest = reference.values[0];
            assert!((fast.values[0] - smallest).abs() <= 1e-6 * smallest.abs() + 1e-14 * trace, "{fast:?} against {reference:?}");
            if reference.values[1] - smallest > 1e-3 * trace {
                assert!(fast.normal.dot(reference.vectors[0]).abs() > 1.0 - 1e-9, "{fast:?} against {reference:?}");
            }
        }
    }

    /// Points on the plane through `p0` spanned by `u`, `w` with Gaussian noise along the normal.
    fn plane_points(p0: Vec3, u: Vec3, w: Vec3, half_m: f32, step_m: f32, noise_m: f64, rng: &mut SeededRng) -> Vec<Vec3> {
        let nrm = u.cross(w).normalize();
        let steps = (2.0 * half_m / step_m) as i32;
        let mut out = Vec::new();
        for i in 0..=steps {
            for j in 0..=steps {
                let a = -half_m + i as f32 * step_m;
                let b = -half_m + j as f32 * step_m;
                out.push(p0 + u * a + w * b + nrm * (rng.gaussian() * noise_m) as f32);
            }
        }
        out
    }

    #[test]
    fn tilted_plane_normals_point_to_the_camera() {
        let mut rng = SeededRng::new(1);
        let u = Vec3::new(1.0, 0.0, 0.3).normalize();
        let w = Vec3::new(0.0, 1.0, -0.5).normalize();
        let p0 = Vec3::new(0.01, -0.02, 0.25);
        let points = plane_points(p0, u, w, 0.04, 0.0007, 0.0003, &mut rng);
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        let mut truth = u.cross(w).normalize();
        if truth.dot(-p0) < 0.0 {
            truth = -truth;
        }
        for params in neighbourhoods() {
            let normals = estimate_normals(&grid, &voxel_adjacency(&grid), &params);
            let mut worst: f32 = 1.0;
            for (c, nrm) in grid.centroids_m.iter().zip(&normals) {
                // Away from the patch border the neighbourhood is full.
                if (*c - p0).dot(u).abs() < 0.035 && (*c - p0).dot(w).abs() < 0.035 {
                    assert!(nrm.is_finite());
                    assert!((nrm.length() - 1.0).abs() < 1e-4);
                    worst = worst.min(nrm.dot(truth));
                }
            }
            assert!(worst > 0.98, "{params:?}: worst cosine {worst}");
        }
    }

    #[test]
    fn sphere_normals_point_outwards_towards_the_camera() {
        let mut rng = SeededRng::new(2);
        let centre = Vec3::new(0.0, 0.01, 0.22);
        let radius = 0.0165;
        // The camera-facing hemisphere, densely sampled.
        let mut points = Vec::new();
        for _ in 0..40_000 {
            let d = Vec3::new(rng.gaussian() as f32, rng.gaussian() as f32, rng.gaussian() as f32).normalize();
            let p = centre + d * radius;
            if d.dot(-centre.normalize()) > 0.2 {
                points.push(p);
            }
        }
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        for params in neighbourhoods() {
            let normals = estimate_normals(&grid, &voxel_adjacency(&grid), &params);
            let mut checked = 0;
            for (c, nrm) in grid.centroids_m.iter().zip(&normals) {
                let radial = (*c - centre).normalize();
                if radial.dot(-centre.normalize()) > 0.5 {
                    assert!(nrm.dot(radial) > 0.95, "{params:?}: normal {nrm} radial {radial}");
                    assert!(nrm.dot(-*c) > 0.0);
                    checked += 1;
                }
            }
            assert!(checked > 100, "{checked}");
        }
    }

    #[test]
    fn isolated_voxels_get_nan_normals() {
        let points = vec![Vec3::new(0.0, 0.0, 0.2), Vec3::new(0.002, 0.0, 0.2), Vec3::new(0.05, 0.0, 0.2)];
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        for params in neighbourhoods() {
            let normals = estimate_normals(&grid, &voxel_adjacency(&grid), &params);
            assert_eq!(normals.len(), 3);
            assert!(normals.iter().all(|n| n.is_nan()));
            let empty = VoxelGrid::default();
            assert!(estimate_normals(&empty, &voxel_adjacency(&empty), &params).is_empty());
        }
        // A straight strand of voxels (flying pixels) has no normal either.
        let strand: Vec<Vec3> = (0..30).map(|i| Vec3::new(i as f32 * 0.002 + 0.001, 0.001, 0.201)).collect();
        let grid = voxel_grid(&strand, &VoxelGridParams::default());
        for params in neighbourhoods() {
            assert!(estimate_normals(&grid, &voxel_adjacency(&grid), &params).iter().all(|n| n.is_nan()));
        }
        // A mismatched adjacency gives NaN, not a panic.
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        assert!(estimate_normals(&grid, &VoxelAdjacency::default(), &NormalParams::default()).iter().all(|n| n.is_nan()));
    }
}
