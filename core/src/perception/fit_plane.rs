//! Plane estimator for RANSAC: a plane through 3 sampled points, refined by PCA of its inliers
//! (the normal is the eigenvector of the smallest eigenvalue of their covariance; Pearson 1901,
//! as used by the paper's cuboid, section 2.3). Optionally constrained to be perpendicular to
//! up to two given normals, for the cuboid's second and third faces.

use glam::Vec3;

use super::ransac::{Candidates, Estimator, PointSet, RansacOutcome, RansacParams, run_with_params};
use crate::geometry::{UnitVec3, covariance_of, symmetric_eigen3};
use crate::rng::SeededRng;
use crate::shapes::Plane;

/// Smallest `|(b - a) x (c - a)| / (|b - a| |c - a|)` (the sine of the sample's smallest angle at
/// `a`) for which three points define a plane: below 0.01 (0.6 deg) the normal's direction is
/// dominated by the 0.5 mm noise of points a few millimetres apart.
const MIN_SAMPLE_SINE: f32 = 0.01;

/// A plane estimator, optionally perpendicular to given directions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneEstimator {
    /// Normals the plane must be perpendicular to (the plane's normal is then within
    /// `perpendicular_tolerance_rad` of 90 deg from each).
    pub perpendicular_to: [Option<UnitVec3>; 2],
    /// Allowed deviation from perpendicular, radians.
    pub perpendicular_tolerance_rad: f32,
}

impl PlaneEstimator {
    /// An unconstrained plane.
    pub fn free() -> Self {
        Self { perpendicular_to: [None, None], perpendicular_tolerance_rad: 0.0 }
    }

    /// A plane perpendicular to `normals` within `tolerance_rad`.
    pub fn perpendicular(normals: [Option<UnitVec3>; 2], tolerance_rad: f32) -> Self {
        Self { perpendicular_to: normals, perpendicular_tolerance_rad: tolerance_rad }
    }

    /// True when `normal` meets the perpendicularity constraints.
    pub fn admits(&self, normal: Vec3) -> bool {
        let max_cos = self.perpendicular_tolerance_rad.sin().abs();
        self.perpendicular_to.iter().flatten().all(|m| normal.dot(m.get()).abs() <= max_cos)
    }
}

impl Estimator for PlaneEstimator {
    type Model = Plane;

    fn sample_size(&self) -> usize {
        3
    }

    fn estimate(&self, data: &PointSet<'_>, sample: &[usize]) -> Candidates<Plane> {
        let [Some(&i), Some(&j), Some(&k)] = [sample.first(), sample.get(1), sample.get(2)] else {
            return Candidates::none();
        };
        let a = data.point(i);
        let ab = data.point(j) - a;
        let ac = data.point(k) - a;
        let n = ab.cross(ac);
        let scale = ab.length() * ac.length();
        if !(n.length() > MIN_SAMPLE_SINE * scale) {
            return Candidates::none();
        }
        match UnitVec3::new(n) {
            Some(normal) if self.admits(normal.get()) => Candidates::one(Plane::through(a, normal)),
            _ => Candidates::none(),
        }
    }

    #[inline]
    fn residual_m(&self, model: &Plane, p: Vec3) -> f32 {
        model.signed_distance_m(p).abs()
    }

    fn refine(&self, data: &PointSet<'_>, inliers: &[usize], model: &Plane) -> Option<Plane> {
        let refined = pca_plane(inliers.iter().map(|&i| data.point(i)))?;
        // Keep the previous orientation so refinements do not flip signs.
        let refined =
            if refined.normal.get().dot(model.normal.get()) < 0.0 { flip(refined) } else { refined };
        self.admits(refined.normal.get()).then_some(refined)
    }
}

fn flip(p: Plane) -> Plane {
    Plane { normal: p.normal.flipped(), offset_m: -p.offset_m }
}

/// The least-squares plane of `points` (PCA): through their mean, normal along the eigenvector
/// of the smallest covariance eigenvalue. `None` for fewer than 3 finite points or a set that
/// is not spread in two directions (collinear or a single point).
pub fn pca_plane(points: impl IntoIterator<Item = Vec3>) -> Option<Plane> {
    let mut finite = 0usize;
    let (mean, cov) = covariance_of(points.into_iter().inspect(|p| finite += usize::from(p.is_finite())))?;
    if finite < 3 {
        return None;
    }
    let eig = symmetric_eigen3(cov);
    // A plane needs spread along two directions: the middle eigenvalue must be clearly
    // positive relative to the largest.
    if !(eig.values[1] > 1e-9 * eig.values[2]) || !(eig.values[2] > 0.0) {
        return None;
    }
    let normal = UnitVec3::from_dvec(eig.vectors[0])?;
    Some(Plane::through(mean.as_vec3(), normal))
}

/// RANSAC plane through the points `pool` of `data` (samples and scoring both on `pool`).
pub fn fit_plane(
    data: &PointSet<'_>,
    pool: &[usize],
    estimator: &PlaneEstimator,
    ransac: &RansacParams,
    rng: &mut SeededRng,
) -> Option<RansacOutcome<Plane>> {
    run_with_params(estimator, data, pool, pool, ransac, rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_on_plane(normal: Vec3, origin: Vec3, n: usize, noise_m: f32, rng: &mut SeededRng) -> Vec<Vec3> {
        let nrm = normal.normalize();
        let u = nrm.any_orthonormal_vector();
        let v = nrm.cross(u);
        let mut out = Vec::new();
        for a in 0..n {
            for b in 0..n {
                let e = rng.gaussian() as f32 * noise_m;
                out.push(origin + u * (a as f32 * 0.002) + v * (b as f32 * 0.002) + nrm * e);
            }
        }
        out
    }

    #[test]
    fn recovers_a_noisy_plane_among_outliers() {
        let mut rng = SeededRng::new(3);
        let normal = Vec3::new(0.2, -0.3, 1.0).normalize();
        let origin = Vec3::new(0.01, 0.02, 0.25);
        let mut pts = grid_on_plane(normal, origin, 30, 0.0004, &mut rng);
        for _ in 0..300 {
            pts.push(Vec3::new(
                rng.uniform_range(-0.05, 0.05) as f32,
                rng.uniform_range(-0.05, 0.05) as f32,
                rng.uniform_range(0.2, 0.3) as f32,
            ));
        }
        let normals = vec![Vec3::NAN; pts.len()];
        let data = PointSet::new(&pts, &normals).unwrap();
        let pool: Vec<usize> = (0..pts.len()).collect();
        let out = fit_plane(&data, &pool, &PlaneEstimator::free(), &RansacParams::default(), &mut rng).unwrap();
        let angle = out.model.normal.get().dot(normal).abs().min(1.0).acos();
        assert!(angle < 0.2f32.to_radians(), "normal off by {} deg", angle.to_degrees());
        assert!(out.model.signed_distance_m(origin).abs() < 2e-4);
        assert!(out.inliers >= 900 * 9 / 10, "inliers {}", out.inliers);
    }

    #[test]
    fn constraint_rejects_non_perpendicular_planes() {
        let e = PlaneEstimator::perpendicular([Some(UnitVec3::Z), None], 10f32.to_radians());
        assert!(e.admits(Vec3::X));
        assert!(e.admits(Vec3::new(1.0, 0.0, 0.1).normalize()));
        assert!(!e.admits(Vec3::new(1.0, 0.0, 0.5).normalize()));
        // Points on z = const have normal Z: no admissible plane.
        let mut rng = SeededRng::new(4);
        let pts = grid_on_plane(Vec3::Z, Vec3::new(0.0, 0.0, 0.2), 10, 0.0, &mut rng);
        let normals = vec![Vec3::NAN; pts.len()];
        let data = PointSet::new(&pts, &normals).unwrap();
        let pool: Vec<usize> = (0..pts.len()).collect();
        assert!(fit_plane(&data, &pool, &e, &RansacParams::default(), &mut rng).is_none());
    }

    #[test]
    fn collinear_points_give_no_plane() {
        let pts: Vec<Vec3> = (0..50).map(|i| Vec3::new(i as f32 * 0.002, 0.0, 0.3)).collect();
        let normals = vec![Vec3::NAN; pts.len()];
        let data = PointSet::new(&pts, &normals).unwrap();
        let pool: Vec<usize> = (0..pts.len()).collect();
        let mut rng = SeededRng::new(1);
        assert!(fit_plane(&data, &pool, &PlaneEstimator::free(), &RansacParams::default(), &mut rng).is_none());
        assert!(pca_plane(pts.iter().copied()).is_none());
        assert!(pca_plane([Vec3::ZERO, Vec3::X]).is_none());
    }
}
