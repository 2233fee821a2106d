//! Voxel normals: the smallest principal axis of the voxels around each voxel, oriented towards
//! the camera.
//!
//! VCCS (Papon et al. CVPR 2013, section 3) computes each voxel's normal from its neighbours in
//! the voxel adjacency graph; PCL's `SupervoxelClustering` takes the voxel, its 26-neighbours and
//! their 26-neighbours (a 2-ring). Here the neighbourhood of voxel `v` is every occupied voxel
//! whose integer key is within Chebyshev distance `r` of `v`'s key (a `(2r+1)^3` cube; `r = 2`
//! contains PCL's 2-ring). With `n` voxels of centroids `x_k` in the cube,
//!
//! `C = (1/n) sum_k (x_k - m)(x_k - m)^T`, `m = (1/n) sum_k x_k`,
//!
//! and the normal is the unit eigenvector of the smallest eigenvalue of `C`, flipped so that
//! `n . (viewpoint - x_v) >= 0` (PCL's `flipNormalTowardsViewpoint`).
//!
//! ## Speed
//! The moments `(1, x, y, z, xx, xy, xz, yy, yz, zz)` are prefix-summed (f64, relative to the
//! first voxel) in the grid's sorted order; the cube is one contiguous run per neighbouring grid
//! row (see [`super::voxel`]), so each voxel costs `(2r+1)^2` range differences, whatever the
//! density. The eigenvector comes from the closed-form eigenvalues of a symmetric 3x3 matrix
//! (Smith 1961, "Eigenvalues of a symmetric 3x3 matrix", Commun. ACM 4:168) and a cross product
//! of two rows of `C - lambda_min I`; near-degenerate matrices fall back to the Jacobi solver
//! [`crate::geometry::symmetric_eigen3`].

use glam::{DMat3, DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::voxel::{GridRows, VoxelGrid, for_each_window};
use crate::geometry::symmetric_eigen3;

/// Parameters of the normal estimation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NormalParams {
    /// Chebyshev radius of the neighbourhood cube, voxels.
    pub radius_voxels: u32,
    /// Fewest voxels (including the voxel itself) for a normal; fewer gives NaN.
    pub min_voxels: u32,
    /// The point normals face, metres (camera frame).
    pub viewpoint_m: Vec3,
}

impl Default for NormalParams {
    /// - `radius_voxels = 2`: PCL's VCCS uses the voxel's 2-ring in the 26-adjacency graph, which
    ///   lies in the radius-2 cube (10 mm across at 2 mm voxels). A radius of 1 (6 mm) is too
    ///   short for the D435's 1 mm depth steps below 300 mm (facts.md "Depth camera").
    /// - `min_voxels = 6`: a flat patch fills about 25 cells of the radius-2 cube; fewer than 6
    ///   voxels is a speck or a one-voxel strand (flying pixels at depth edges) whose smallest
    ///   principal axis is noise.
    /// - `viewpoint_m = 0`: the camera origin (the clouds are in the camera frame).
    fn default() -> Self {
        Self { radius_voxels: 2, min_voxels: 6, viewpoint_m: Vec3::ZERO }
    }
}

/// Relative size of the largest cross product of two rows of `C - lambda_min I` (after scaling
/// `C` to unit max entry) below which the fast eigenvector is not trusted (two nearly equal
/// smallest eigenvalues) and the Jacobi solver decides.
const FAST_EIGEN_MIN_CROSS: f64 = 1e-10;

/// The unit eigenvector of the smallest eigenvalue of the symmetric matrix with entries
/// `[xx, xy, xz, yy, yz, zz]`; `None` for a non-finite, zero or isotropic matrix.
pub fn smallest_eigenvector(c: [f64; 6]) -> Option<DVec3> {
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
    let lambda_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let r0 = DVec3::new(a - lambda_min, b, cc);
    let r1 = DVec3::new(b, d - lambda_min, e);
    let r2 = DVec3::new(cc, e, f - lambda_min);
    let candidates = [r0.cross(r1), r0.cross(r2), r1.cross(r2)];
    let best = candidates.iter().copied().max_by(|x, y| x.length_squared().total_cmp(&y.length_squared()));
    match best {
        Some(v) if v.length_squared() > FAST_EIGEN_MIN_CROSS => Some(v.normalize()),
        _ => {
            let m = DMat3::from_cols(DVec3::new(a, b, cc), DVec3::new(b, d, e), DVec3::new(cc, e, f));
            let eig = symmetric_eigen3(m);
            eig.values[0].is_finite().then_some(eig.vectors[0])
        }
    }
}

/// The normal of every voxel of `grid` (unit, facing `viewpoint_m`), NaN where fewer than
/// `min_voxels` voxels lie in its neighbourhood or the neighbourhood has no unique normal.
pub fn estimate_normals(grid: &VoxelGrid, params: &NormalParams) -> Vec<Vec3> {
    let n = grid.len();
    let mut normals = vec![Vec3::NAN; n];
    if n == 0 {
        return normals;
    }
    let origin = grid.centroids_m[0].as_dvec3();
    let mut prefix: Vec<[f64; 10]> = Vec::with_capacity(n + 1);
    let mut acc = [0.0f64; 10];
    prefix.push(acc);
    for c in &grid.centroids_m {
        let p = c.as_dvec3() - origin;
        let m = [1.0, p.x, p.y, p.z, p.x * p.x, p.x * p.y, p.x * p.z, p.y * p.y, p.y * p.z, p.z * p.z];
        for (s, v) in acc.iter_mut().zip(m) {
            *s += v;
        }
        prefix.push(acc);
    }
    let rows = GridRows::of(grid);
    let min_voxels = f64::from(params.min_voxels.max(3));
    let viewpoint = params.viewpoint_m;
    for_each_window(grid, &rows, params.radius_voxels, |v, windows| {
        let mut s = [0.0f64; 10];
        for &(a, b) in windows {
            let (pa, pb) = (&prefix[a as usize], &prefix[b as usize]);
            for k in 0..10 {
                s[k] += pb[k] - pa[k];
            }
        }
        let count = s[0];
        if count < min_voxels {
            return;
        }
        let inv = 1.0 / count;
        let (mx, my, mz) = (s[1] * inv, s[2] * inv, s[3] * inv);
        let cov = [
            s[4] * inv - mx * mx,
            s[5] * inv - mx * my,
            s[6] * inv - mx * mz,
            s[7] * inv - my * my,
            s[8] * inv - my * mz,
            s[9] * inv - mz * mz,
        ];
        if let Some(nrm) = smallest_eigenvector(cov) {
            let nrm = nrm.as_vec3();
            let to_view = viewpoint - grid.centroids_m[v];
            normals[v] = if nrm.dot(to_view) < 0.0 { -nrm } else { nrm };
        }
    });
    normals
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::voxel::{VoxelGridParams, voxel_grid};
    use crate::rng::SeededRng;

    #[test]
    fn fast_eigenvector_matches_jacobi() {
        let mut rng = SeededRng::new(5);
        for _ in 0..2000 {
            let r = DMat3::from_quat(glam::DQuat::from_euler(
                glam::EulerRot::XYZ,
                rng.uniform_range(-3.0, 3.0),
                rng.uniform_range(-3.0, 3.0),
                rng.uniform_range(-3.0, 3.0),
            ));
            // Plane-like spectra as in normal estimation: one small eigenvalue.
            let small = rng.uniform_range(1e-9, 1e-3);
            let d = DMat3::from_diagonal(DVec3::new(small, rng.uniform_range(0.01, 1.0), rng.uniform_range(0.01, 1.0)));
            let m = r * d * r.transpose();
            let c = [m.x_axis.x, m.y_axis.x, m.z_axis.x, m.y_axis.y, m.z_axis.y, m.z_axis.z];
            let fast = smallest_eigenvector(c).expect("well conditioned");
            let reference = symmetric_eigen3(m).vectors[0];
            assert!(fast.dot(reference).abs() > 1.0 - 1e-9, "fast {fast} reference {reference}");
        }
        assert!(smallest_eigenvector([1.0, 0.0, 0.0, 1.0, 0.0, 1.0]).is_none());
        assert!(smallest_eigenvector([f64::NAN, 0.0, 0.0, 1.0, 0.0, 1.0]).is_none());
        assert!(smallest_eigenvector([0.0; 6]).is_none());
        // Two equal small eigenvalues (a line along x): falls back to Jacobi, still unit and
        // perpendicular to the line.
        let line = smallest_eigenvector([1.0, 0.0, 0.0, 1e-6, 0.0, 1e-6]).expect("line");
        assert!(line.x.abs() < 1e-9 && (line.length() - 1.0).abs() < 1e-12);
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
        let normals = estimate_normals(&grid, &NormalParams::default());
        let mut truth = u.cross(w).normalize();
        if truth.dot(-p0) < 0.0 {
            truth = -truth;
        }
        let mut worst: f32 = 1.0;
        for (c, nrm) in grid.centroids_m.iter().zip(&normals) {
            // Away from the patch border the neighbourhood is full.
            if (*c - p0).dot(u).abs() < 0.035 && (*c - p0).dot(w).abs() < 0.035 {
                assert!(nrm.is_finite());
                assert!((nrm.length() - 1.0).abs() < 1e-4);
                worst = worst.min(nrm.dot(truth));
            }
        }
        assert!(worst > 0.98, "worst cosine {worst}");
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
        let normals = estimate_normals(&grid, &NormalParams::default());
        let mut checked = 0;
        for (c, nrm) in grid.centroids_m.iter().zip(&normals) {
            let radial = (*c - centre).normalize();
            if radial.dot(-centre.normalize()) > 0.5 {
                assert!(nrm.dot(radial) > 0.95, "normal {nrm} radial {radial}");
                assert!(nrm.dot(-*c) > 0.0);
                checked += 1;
            }
        }
        assert!(checked > 100, "{checked}");
    }

    #[test]
    fn isolated_voxels_get_nan_normals() {
        let points = vec![Vec3::new(0.0, 0.0, 0.2), Vec3::new(0.002, 0.0, 0.2), Vec3::new(0.05, 0.0, 0.2)];
        let grid = voxel_grid(&points, &VoxelGridParams::default());
        let normals = estimate_normals(&grid, &NormalParams::default());
        assert_eq!(normals.len(), 3);
        assert!(normals.iter().all(|n| n.is_nan()));
        assert!(estimate_normals(&VoxelGrid::default(), &NormalParams::default()).is_empty());
    }
}
