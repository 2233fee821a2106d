//! Plane estimator for RANSAC, refined by PCA of its inliers (the normal is the eigenvector of
//! the smallest eigenvalue of their covariance; Pearson 1901, as the paper's cuboid, section
//! 2.3). Optionally constrained to be perpendicular to up to two given normals, for the
//! cuboid's second and third faces.
//!
//! Minimal samples:
//! - when at least half the candidate points have normals: one point and its normal (the
//!   tangent plane). 2 mm voxel normals of a flat face are within about 2 deg, so the tangent
//!   plane's inliers are a wide band of the face, and the first PCA refinement (LO-RANSAC) gives
//!   the whole face. A sample of 1 instead of 3 needs far fewer draws on curved targets, where
//!   planes explain few points and the adaptive count of 3-point samples runs to the maximum
//!   (at 15 % inliers: 29 draws instead of 1362);
//! - otherwise three points (their known normals, if any, must be within
//!   `sample_normal_tolerance_rad` of the plane's normal).

use glam::Vec3;

use super::ransac::{Block, Candidates, Estimator, LANES, PointSet, RansacOutcome, RansacParams, run_with_params};
use crate::geometry::{UnitVec3, covariance_of, symmetric_eigen3};
use crate::rng::SeededRng;
use crate::shapes::Plane;

/// Smallest `|(b - a) x (c - a)| / (|b - a| |c - a|)` (the sine of the sample's smallest angle at
/// `a`) for which three points define a plane: below 0.01 (0.6 deg) the normal's direction is
/// dominated by the 0.5 mm noise of points a few millimetres apart.
const MIN_SAMPLE_SINE: f32 = 0.01;

/// How the plane estimator samples (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlaneSample {
    /// One point with its normal.
    PointNormal,
    /// Three points.
    ThreePoints,
}

/// A plane estimator, optionally perpendicular to given directions. The angle tests compare
/// cosines taken once at construction ([`Self::new`]), not for every minimal sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneEstimator {
    /// Minimal sample kind.
    sample: PlaneSample,
    /// Normals the plane must be perpendicular to (the plane's normal is then within the
    /// perpendicular tolerance of 90 deg from each).
    perpendicular_to: [Option<UnitVec3>; 2],
    /// `|sin|` of the allowed deviation from perpendicular: the largest `|n . m|` admitted.
    max_perpendicular_cos: f32,
    /// When set, the cosine of the sample normal tolerance (see [`Self::new`]).
    sample_normal_min_cos: Option<f32>,
}

impl PlaneEstimator {
    /// An estimator drawing `sample`s whose planes are perpendicular to each of
    /// `perpendicular_to` within `perpendicular_tolerance_rad`. With
    /// `sample_normal_tolerance_rad`, a sample gives no plane if a sampled point's known normal
    /// is further than that from the plane's normal (radians, sign ignored): a cheap pre-test
    /// that spares the scoring of planes across edges or through curved surfaces.
    pub fn new(
        sample: PlaneSample,
        perpendicular_to: [Option<UnitVec3>; 2],
        perpendicular_tolerance_rad: f32,
        sample_normal_tolerance_rad: Option<f32>,
    ) -> Self {
        Self {
            sample,
            perpendicular_to,
            max_perpendicular_cos: perpendicular_tolerance_rad.sin().abs(),
            sample_normal_min_cos: sample_normal_tolerance_rad.map(f32::cos),
        }
    }

    /// An unconstrained 3-point plane without the normal pre-test.
    pub fn free() -> Self {
        Self::new(PlaneSample::ThreePoints, [None, None], 0.0, None)
    }

    /// A 3-point plane perpendicular to `normals` within `tolerance_rad`.
    pub fn perpendicular(normals: [Option<UnitVec3>; 2], tolerance_rad: f32) -> Self {
        Self::new(PlaneSample::ThreePoints, normals, tolerance_rad, None)
    }

    /// The same estimator drawing `sample`s.
    pub fn with_sample(self, sample: PlaneSample) -> Self {
        Self { sample, ..self }
    }

    /// True when `normal` meets the perpendicularity constraints.
    pub fn admits(&self, normal: Vec3) -> bool {
        self.perpendicular_to.iter().flatten().all(|m| normal.dot(m.get()).abs() <= self.max_perpendicular_cos)
    }
}

impl Estimator for PlaneEstimator {
    type Model = Plane;

    fn sample_size(&self) -> usize {
        match self.sample {
            PlaneSample::PointNormal => 1,
            PlaneSample::ThreePoints => 3,
        }
    }

    fn estimate(&self, data: &PointSet<'_>, sample: &[usize]) -> Candidates<Plane> {
        if self.sample == PlaneSample::PointNormal {
            let Some(&i) = sample.first() else { return Candidates::none() };
            return match data.normal(i).and_then(UnitVec3::new) {
                Some(n) if self.admits(n.get()) => Candidates::one(Plane::through(data.point(i), n)),
                _ => Candidates::none(),
            };
        }
        let [Some(&i), Some(&j), Some(&k)] = [sample.first(), sample.get(1), sample.get(2)] else {
            return Candidates::none();
        };
        let a = data.point(i);
        let ab = data.point(j) - a;
        let ac = data.point(k) - a;
        let n = ab.cross(ac);
        let scale = ab.length() * ac.length();
        let area = n.length();
        if area.is_nan() || area <= MIN_SAMPLE_SINE * scale {
            return Candidates::none();
        }
        let Some(normal) = UnitVec3::new(n).filter(|u| self.admits(u.get())) else { return Candidates::none() };
        if let Some(min_cos) = self.sample_normal_min_cos
            && [i, j, k].iter().any(|&s| data.normal(s).is_some_and(|m| m.dot(normal.get()).abs() < min_cos))
        {
            return Candidates::none();
        }
        Candidates::one(Plane::through(a, normal))
    }

    #[inline]
    fn residual_m(&self, model: &Plane, p: Vec3) -> f32 {
        model.signed_distance_m(p).abs()
    }

    /// `residual_m` lane by lane, in its order of operations (`|(n_x x + n_y y) + n_z z + d|`),
    /// which the compiler does in SIMD registers.
    #[inline]
    fn block_residuals_m(&self, model: &Plane, block: &Block) -> [f32; LANES] {
        let n = model.normal.get();
        let mut out = [0.0f32; LANES];
        for (k, r) in out.iter_mut().enumerate() {
            *r = ((n.x * block.x[k] + n.y * block.y[k] + n.z * block.z[k]) + model.offset_m).abs();
        }
        out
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

/// True when covariance eigenvalues (ascending) show spread along two directions: the largest
/// positive and the middle one above 1e-9 of it (false for NaN).
pub fn spread_in_two_directions(values: &[f64; 3]) -> bool {
    values[2] > 0.0 && values[1] > 1e-9 * values[2]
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
    if !spread_in_two_directions(&eig.values) {
        return None;
    }
    let normal = UnitVec3::from_dvec(eig.vectors[0])?;
    Some(Plane::through(mean.as_vec3(), normal))
}

/// RANSAC plane through the points `pool` of `data`, scored on `pool`. With
/// [`PlaneSample::PointNormal`] the samples come from the points of `pool` with normals.
pub fn fit_plane(
    data: &PointSet<'_>,
    pool: &[usize],
    estimator: &PlaneEstimator,
    ransac: &RansacParams,
    rng: &mut SeededRng,
) -> Option<RansacOutcome<Plane>> {
    match estimator.sample {
        PlaneSample::ThreePoints => run_with_params(estimator, data, pool, pool, ransac, rng),
        PlaneSample::PointNormal => {
            let mut with_normals: Vec<usize> = Vec::with_capacity(pool.len());
            with_normals.extend(pool.iter().copied().filter(|&i| data.normal(i).is_some()));
            run_with_params(estimator, data, &with_normals, pool, ransac, rng)
        }
    }
}

/// The sample kind for `pool`: [`PlaneSample::PointNormal`] when at least half its points have
/// normals (module docs).
pub fn plane_sample_for(data: &PointSet<'_>, pool: &[usize]) -> PlaneSample {
    let with_normals = pool.iter().filter(|&&i| data.normal(i).is_some()).count();
    if with_normals >= 1 && 2 * with_normals >= pool.len() { PlaneSample::PointNormal } else { PlaneSample::ThreePoints }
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
    fn point_normal_samples_recover_the_plane_after_refinement() {
        let mut rng = SeededRng::new(6);
        let normal = Vec3::new(-0.3, 0.1, -1.0).normalize();
        let pts = grid_on_plane(normal, Vec3::new(0.0, 0.0, 0.2), 40, 0.0005, &mut rng);
        // Normals off by about 3 deg.
        let nrm: Vec<Vec3> = pts
            .iter()
            .map(|_| (normal + Vec3::new(rng.gaussian() as f32, rng.gaussian() as f32, 0.0) * 0.04).normalize())
            .collect();
        let data = PointSet::new(&pts, &nrm).unwrap();
        let pool: Vec<usize> = (0..pts.len()).collect();
        assert_eq!(plane_sample_for(&data, &pool), PlaneSample::PointNormal);
        let e = PlaneEstimator::free().with_sample(PlaneSample::PointNormal);
        let out = fit_plane(&data, &pool, &e, &RansacParams::default(), &mut rng).unwrap();
        let angle = out.model.normal.get().dot(normal).abs().min(1.0).acos().to_degrees();
        assert!(angle < 0.2, "normal off by {angle} deg");
        assert!(out.inliers > pts.len() * 9 / 10);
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
