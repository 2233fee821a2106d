//! Sphere estimator for RANSAC (paper 2.3: sphere model).
//!
//! - Minimal sample, when most points have normals: 2 points with normals (as Schnabel, Wahl &
//!   Klein 2007). On a sphere the normal lines `p1 + t n1`, `p2 + s n2` meet at the centre; the
//!   closest points of the two lines (the formula of the cylinder sample, `fit_cylinder`) give
//!   the centre as their middle and the radius `(|t| + |s|) / 2`. A sample gives no model when
//!   the normals are nearly parallel, when the two lines miss each other by more than
//!   `sample_radius_tolerance` of the radius, or when `|t|` and `|s|` differ by more. A sample of
//!   2 instead of 4 needs far fewer draws (Hartley & Zisserman eq. 4.18: at 50 % inliers 17
//!   instead of 72), and the two tests reject samples from cylinders and boxes before scoring.
//! - Otherwise (normals mostly unknown): 4 points. The centre solves
//!   `2 (p_i - p_0) . (c - p_0) = |p_i - p_0|^2`, i = 1..3 (the bisector planes of the chords),
//!   the radius is `|p_0 - c|`; a sampled point's known normal more than
//!   `sample_normal_tolerance_rad` from the radial direction rejects the sample.
//! - Either way a radius outside `[min_radius_m, max_radius_m]` gives no model.
//! - Refinement on inliers: the algebraic fit of Kasa (1976), least squares of
//!   `|p|^2 + D . p + E = 0` (linear in D, E; centre `-D/2`, radius `sqrt(|D|^2/4 - E)`), then
//!   Levenberg-Marquardt on the geometric distance `|p - c| - r` (4 parameters), which removes the
//!   algebraic fit's known bias towards small radii on partial views.
//!
//! Bias: voxel centroids of a curved surface lie inside it by about `s^2 / (8 r)` for voxel size
//! `s` (a chord's sagitta); measured on the simulated captures it is below 0.02 mm for 33-85 mm
//! balls at 2 mm voxels, so no correction is applied. The fitted diameters of the Table 1 balls
//! come out 0.07-0.11 mm small on average (`tests/fit_table1.rs`), against the paper's ~1 cm
//! over-estimate of small objects.
//!
//! Radius limits: robin uses 5-50 mm. Table 1's largest ball is 85 mm (42.5 mm radius), the
//! largest cylinder 75 mm and a mug about 80-90 mm (45 mm radius); 60 mm keeps a margin above
//! all of them for hypotheses from noisy samples, while staying small enough that a large sphere
//! cannot pass for a flat face: a face 36 mm across deviates from a 60 mm sphere by 2.7 mm at
//! its edge, far beyond the 1 mm inlier threshold.

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::least_squares::{EQUATION_BLOCK, NormalEquations, for_each_block, levenberg_marquardt};
use super::ransac::{Block, Candidates, Estimator, LANES, PointSet, RansacOutcome, RansacParams, run_with_params};
use crate::rng::SeededRng;
use crate::shapes::Sphere;

/// Smallest `|d1 . (d2 x d3)| / (|d1| |d2| |d3|)` of a 4-point sample (the sine-like measure of
/// how far the four points are from a plane): below 1e-3 the centre is dominated by noise.
const MIN_SAMPLE_VOLUME_RATIO: f64 = 1e-3;

/// Sphere fitting settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SphereParams {
    /// Smallest radius, metres. Default 5 mm (robin's `setRadiusLimits(0.005, ...)`).
    pub min_radius_m: f32,
    /// Largest radius, metres. Default 60 mm (module docs: covers Table 1's 42.5 mm ball and an
    /// 80-90 mm mug with margin; robin's 50 mm would clip noisy hypotheses of the 85 mm ball).
    pub max_radius_m: f32,
    /// Largest angle between a sampled point's normal (when known) and the radial direction for
    /// a sample to give a model, radians. Default 30 deg: PCA normals of 2 mm voxels (5 mm
    /// neighbourhood) in the simulated captures err by 2 deg median and 4-6 deg at the 90th
    /// percentile for 0.3-0.7 mm noise (measured on a ball and a box face); 30 deg leaves a factor
    /// of five for noisier real normals.
    pub sample_normal_tolerance_rad: f32,
    /// Smallest angle between the two sampled normals of a 2-point sample, radians. Default
    /// 10 deg, as the cylinder's (below it the centre runs off along the nearly parallel lines).
    pub min_sample_normal_angle_rad: f32,
    /// Largest disagreement within a 2-point sample, relative to its radius: of `|t|` and `|s|`,
    /// and the gap between the two normal lines. Default 0.25, as the cylinder's (a 5 deg normal
    /// error moves the closest points by up to 25 % of the radius for normals 20 deg apart).
    pub sample_radius_tolerance: f32,
    /// Levenberg-Marquardt iterations of each geometric refinement. Default 5: it converges in
    /// 2-4 from the algebraic start in the tests, and the local optimisation repeats it.
    pub refine_iterations: usize,
}

impl Default for SphereParams {
    fn default() -> Self {
        Self {
            min_radius_m: 0.005,
            max_radius_m: 0.060,
            sample_normal_tolerance_rad: 30f32.to_radians(),
            min_sample_normal_angle_rad: 10f32.to_radians(),
            sample_radius_tolerance: 0.25,
            refine_iterations: 5,
        }
    }
}

/// How the sphere estimator samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SphereSample {
    /// 2 points with normals.
    TwoWithNormals,
    /// 4 points.
    FourPoints,
}

/// The sphere estimator.
#[derive(Clone, Debug, PartialEq)]
pub struct SphereEstimator {
    params: SphereParams,
    sample: SphereSample,
    /// `sin(params.min_sample_normal_angle_rad)` and `cos(params.sample_normal_tolerance_rad)`,
    /// taken once here rather than for every minimal sample (on a box, most of the 1000 draws of
    /// 2-point samples are rejected by the normal-angle test, and a sine each was 0.1 % of a run
    /// of `dorsal bench`, `perf record`).
    min_sample_sine: f32,
    min_sample_normal_cos: f32,
}

impl SphereEstimator {
    /// The estimator with `params`, drawing `sample`s.
    pub fn new(params: SphereParams, sample: SphereSample) -> Self {
        let min_sample_sine = params.min_sample_normal_angle_rad.sin();
        let min_sample_normal_cos = params.sample_normal_tolerance_rad.cos();
        Self { params, sample, min_sample_sine, min_sample_normal_cos }
    }

    fn radius_ok(&self, r: f64) -> bool {
        r.is_finite() && r >= f64::from(self.params.min_radius_m) && r <= f64::from(self.params.max_radius_m)
    }

    fn make(&self, center: DVec3, radius: f64) -> Option<Sphere> {
        if !self.radius_ok(radius) {
            return None;
        }
        Sphere::new(center.as_vec3(), radius as f32)
    }
}

/// The sphere through four points; `None` when they are (nearly) coplanar.
///
/// With chords `d_i = p_i - p_0`, the centre offset `x = c - p_0` solves `2 d_i . x = |d_i|^2`;
/// by Cramer's rule `x = (|d_1|^2 (d_2 x d_3) + |d_2|^2 (d_3 x d_1) + |d_3|^2 (d_1 x d_2)) /
/// (2 d_1 . (d_2 x d_3))`.
pub fn sphere_through(p: [Vec3; 4]) -> Option<(Vec3, f32)> {
    let p0 = p[0].as_dvec3();
    let d1 = p[1].as_dvec3() - p0;
    let d2 = p[2].as_dvec3() - p0;
    let d3 = p[3].as_dvec3() - p0;
    let c23 = d2.cross(d3);
    let volume = d1.dot(c23);
    // Coplanar points make the system singular: compare the triple product with the product of
    // the chord lengths (its value for three orthogonal chords).
    let scale = d1.length() * d2.length() * d3.length();
    if volume.is_nan() || volume.abs() <= MIN_SAMPLE_VOLUME_RATIO * scale {
        return None;
    }
    let offset = (c23 * d1.length_squared() + d3.cross(d1) * d2.length_squared() + d1.cross(d2) * d3.length_squared())
        / (2.0 * volume);
    let center = p0 + offset;
    Some((center.as_vec3(), offset.length() as f32))
}

/// The sphere from two points with normals (module docs): centre, radius, `|t|`, `|s|` and the
/// gap between the normal lines; `None` when the normals are nearly parallel (`|n1 x n2|` below
/// `min_sine`).
pub fn sphere_through_normals(p1: Vec3, n1: Vec3, p2: Vec3, n2: Vec3, min_sine: f32) -> Option<(Vec3, f32, f32, f32, f32)> {
    let (p1, n1, p2, n2) = (p1.as_dvec3(), n1.as_dvec3(), p2.as_dvec3(), n2.as_dvec3());
    let sine = n1.cross(n2).length();
    if sine.is_nan() || sine <= f64::from(min_sine) {
        return None;
    }
    let d = p1 - p2;
    let c = n1.dot(n2);
    let det = 1.0 - c * c;
    let t = (c * d.dot(n2) - d.dot(n1)) / det;
    let s = (d.dot(n2) - c * d.dot(n1)) / det;
    let (q1, q2) = (p1 + n1 * t, p2 + n2 * s);
    let center = 0.5 * (q1 + q2);
    let r = 0.5 * (t.abs() + s.abs());
    Some((center.as_vec3(), r as f32, t.abs() as f32, s.abs() as f32, (q1 - q2).length() as f32))
}

/// Kasa's algebraic sphere fit of `points` (centred at their mean for conditioning).
pub fn algebraic_sphere(points: impl Iterator<Item = Vec3> + Clone) -> Option<(Vec3, f32)> {
    let mut n = 0usize;
    let mut sum = DVec3::ZERO;
    for p in points.clone() {
        n += 1;
        sum += p.as_dvec3();
    }
    if n < 4 {
        return None;
    }
    let mean = sum / n as f64;
    let mut ne = NormalEquations::<4>::new();
    for p in points {
        let q = p.as_dvec3() - mean;
        // Residual of |q|^2 + D.q + E with unknowns (D, E) starting at zero.
        ne.add([q.x, q.y, q.z, 1.0], q.length_squared());
    }
    let x = ne.step(0.0)?;
    let d = DVec3::new(x[0], x[1], x[2]);
    let r2 = d.length_squared() / 4.0 - x[3];
    if r2.is_nan() || r2 <= 0.0 {
        return None;
    }
    Some(((mean - d / 2.0).as_vec3(), r2.sqrt() as f32))
}

/// Geometric refinement: minimises `sum (|p - c| - r)^2` from `(center, radius)`.
/// For each of `points`: its distance from the centre `c` and the unit direction from `c` to it,
/// in the order of operations of glam's `DVec3` arithmetic (`w / |w|`: three divisions). Lane by
/// lane, so that a block of points is done in SIMD registers (the square roots and divisions two
/// at a time, [`for_each_block`]), as the cylinder's `radial_terms`. Fit stage median
/// 0.629-0.635 -> 0.623-0.627 ms (`dorsal bench --frames 4 --repeat 10`, 3 alternated pairs on
/// the 2-core machine).
#[inline(always)]
fn radial_units(points: &[Vec3; EQUATION_BLOCK], c: DVec3) -> ([f64; EQUATION_BLOCK], [[f64; 3]; EQUATION_BLOCK]) {
    let mut dist = [0.0f64; EQUATION_BLOCK];
    let mut u = [[0.0f64; 3]; EQUATION_BLOCK];
    for (k, p) in points.iter().enumerate() {
        let (wx, wy, wz) = (f64::from(p.x) - c.x, f64::from(p.y) - c.y, f64::from(p.z) - c.z);
        let d = (wx * wx + wy * wy + wz * wz).sqrt();
        dist[k] = d;
        u[k] = [wx / d, wy / d, wz / d];
    }
    (dist, u)
}

/// The Gauss-Newton normal equations of the residuals `|p - c| - r` of `points` in the
/// parameters (centre, radius); `None` when a point lies at the centre.
fn sphere_equations(points: &[Vec3], c: DVec3, r: f64) -> Option<NormalEquations<4>> {
    let mut ne = NormalEquations::<4>::new();
    let all = for_each_block(points, |block, len| {
        let (dist, u) = radial_units(block, c);
        for (&d, u) in dist.iter().zip(&u).take(len) {
            if d <= 0.0 {
                return false;
            }
            ne.add([-u[0], -u[1], -u[2], -1.0], d - r);
        }
        true
    });
    all.then_some(ne)
}

fn refine_geometric(
    points: &[Vec3],
    center: DVec3,
    radius: f64,
    iterations: usize,
) -> Option<(DVec3, f64)> {
    let equations = |(c, r): &(DVec3, f64)| sphere_equations(points, *c, *r);
    let apply = |(c, r): &(DVec3, f64), d: [f64; 4]| Some((*c + DVec3::new(d[0], d[1], d[2]), r + d[3]));
    levenberg_marquardt((center, radius), iterations, equations, apply)
}

impl SphereEstimator {
    fn estimate_two(&self, data: &PointSet<'_>, sample: &[usize]) -> Candidates<Sphere> {
        let [Some(&i), Some(&j)] = [sample.first(), sample.get(1)] else { return Candidates::none() };
        let (Some(n1), Some(n2)) = (data.normal(i), data.normal(j)) else { return Candidates::none() };
        let Some((center, r, t, s, gap)) = sphere_through_normals(data.point(i), n1, data.point(j), n2, self.min_sample_sine)
        else {
            return Candidates::none();
        };
        let tol = self.params.sample_radius_tolerance * r;
        if !((t - s).abs() <= tol && gap <= tol) {
            return Candidates::none();
        }
        match self.make(center.as_dvec3(), f64::from(r)) {
            Some(sphere) => Candidates::one(sphere),
            None => Candidates::none(),
        }
    }
}

impl Estimator for SphereEstimator {
    type Model = Sphere;

    fn sample_size(&self) -> usize {
        match self.sample {
            SphereSample::TwoWithNormals => 2,
            SphereSample::FourPoints => 4,
        }
    }

    fn estimate(&self, data: &PointSet<'_>, sample: &[usize]) -> Candidates<Sphere> {
        if self.sample == SphereSample::TwoWithNormals {
            return self.estimate_two(data, sample);
        }
        if sample.len() < 4 {
            return Candidates::none();
        }
        let pts = [data.point(sample[0]), data.point(sample[1]), data.point(sample[2]), data.point(sample[3])];
        let Some((center, radius)) = sphere_through(pts) else { return Candidates::none() };
        let Some(sphere) = self.make(center.as_dvec3(), f64::from(radius)) else {
            return Candidates::none();
        };
        for (k, &i) in sample.iter().enumerate().take(4) {
            if let Some(n) = data.normal(i) {
                let radial = (pts[k] - center) / radius;
                if n.dot(radial).abs() < self.min_sample_normal_cos {
                    return Candidates::none();
                }
            }
        }
        Candidates::one(sphere)
    }

    #[inline]
    fn residual_m(&self, model: &Sphere, p: Vec3) -> f32 {
        ((p - model.center_m).length() - model.radius_m).abs()
    }

    /// `residual_m` lane by lane, in its order of operations, which the compiler does in SIMD
    /// registers.
    #[inline]
    fn block_residuals_m(&self, model: &Sphere, block: &Block) -> [f32; LANES] {
        let c = model.center_m;
        let mut out = [0.0f32; LANES];
        for (k, r) in out.iter_mut().enumerate() {
            let (dx, dy, dz) = (block.x[k] - c.x, block.y[k] - c.y, block.z[k] - c.z);
            *r = ((dx * dx + dy * dy + dz * dz).sqrt() - model.radius_m).abs();
        }
        out
    }

    fn refine(&self, data: &PointSet<'_>, inliers: &[usize], model: &Sphere) -> Option<Sphere> {
        if inliers.len() < 4 {
            return None;
        }
        let pts: Vec<Vec3> = inliers.iter().map(|&i| data.point(i)).collect();
        let (c0, r0) = algebraic_sphere(pts.iter().copied())
            .filter(|(_, r)| self.radius_ok(f64::from(*r)))
            .unwrap_or((model.center_m, model.radius_m));
        let (c, r) = refine_geometric(&pts, c0.as_dvec3(), f64::from(r0), self.params.refine_iterations)?;
        self.make(c, r)
    }
}

/// RANSAC sphere: samples of 2 points with normals when at least half the points have normals,
/// else of 4 points; scores all points of `data`.
pub fn fit_sphere(
    data: &PointSet<'_>,
    params: &SphereParams,
    ransac: &RansacParams,
    rng: &mut SeededRng,
) -> Option<RansacOutcome<Sphere>> {
    let all: Vec<usize> = (0..data.len()).collect();
    let mut with_normals: Vec<usize> = Vec::with_capacity(all.len());
    with_normals.extend(all.iter().copied().filter(|&i| data.normal(i).is_some()));
    // 2-point samples when at least half the points have normals (module docs).
    let (sample, pool) = if with_normals.len() >= 2 && 2 * with_normals.len() >= all.len() {
        (SphereSample::TwoWithNormals, &with_normals)
    } else {
        (SphereSample::FourPoints, &all)
    };
    let estimator = SphereEstimator::new(params.clone(), sample);
    run_with_params(&estimator, data, pool, &all, ransac, rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_normal_equations_are_the_point_by_point_ones() {
        // The arithmetic before the blocks, one point at a time with glam's `DVec3`.
        let reference = |points: &[Vec3], c: DVec3, r: f64| {
            let mut ne = NormalEquations::<4>::new();
            for p in points {
                let w = p.as_dvec3() - c;
                let dist = w.length();
                if dist <= 0.0 {
                    return None;
                }
                let u = w / dist;
                ne.add([-u.x, -u.y, -u.z, -1.0], dist - r);
            }
            Some(ne)
        };
        let mut rng = SeededRng::new(43);
        // A centre a point can sit on exactly.
        let c = Vec3::new(0.01, -0.02, 0.25).as_dvec3();
        for n in [0, 1, 3, 4, 5, 8, 13, 192] {
            let mut points: Vec<Vec3> = (0..n)
                .map(|_| {
                    let d = DVec3::new(rng.uniform_range(-1.0, 1.0), rng.uniform_range(-1.0, 1.0), -1.0);
                    (c + d.normalize() * (0.04 + rng.uniform_range(-0.002, 0.002))).as_vec3()
                })
                .collect();
            assert_eq!(sphere_equations(&points, c, 0.04), reference(&points, c, 0.04), "{n} points");
            if n > 0 {
                // A point at the centre gives no equations.
                points[0] = c.as_vec3();
                assert!(sphere_equations(&points, c, 0.04).is_none());
                assert_eq!(sphere_equations(&points, c, 0.04), reference(&points, c, 0.04));
            }
        }
    }

    /// Points on the camera-facing half of a sphere (camera at the origin), with normal noise.
    fn visible_cap(center: Vec3, radius: f32, n: usize, noise_m: f32, rng: &mut SeededRng) -> Vec<Vec3> {
        let to_camera = (-center).normalize();
        let mut out = Vec::new();
        while out.len() < n {
            let v = Vec3::new(rng.gaussian() as f32, rng.gaussian() as f32, rng.gaussian() as f32).normalize();
            if v.dot(to_camera) > 0.1 {
                out.push(center + v * (radius + rng.gaussian() as f32 * noise_m));
            }
        }
        out
    }

    #[test]
    fn four_points_define_a_sphere() {
        let c = Vec3::new(0.01, -0.02, 0.2);
        let r = 0.03;
        let pts = [
            c + Vec3::X * r,
            c + Vec3::Y * r,
            c - Vec3::Z * r,
            c + Vec3::new(-1.0, 1.0, -1.0).normalize() * r,
        ];
        let (cc, rr) = sphere_through(pts).unwrap();
        assert!((cc - c).length() < 1e-6 && (rr - r).abs() < 1e-6);
        let flat = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)];
        assert!(sphere_through(flat).is_none());
    }

    #[test]
    fn algebraic_then_geometric_fit_is_unbiased_on_a_noisy_half_view() {
        let mut rng = SeededRng::new(9);
        let c = Vec3::new(0.0, 0.01, 0.22);
        let r = 0.0165;
        let pts = visible_cap(c, r, 400, 0.0007, &mut rng);
        let (ca, ra) = algebraic_sphere(pts.iter().copied()).unwrap();
        let (cg, rg) = refine_geometric(&pts, ca.as_dvec3(), f64::from(ra), 8).unwrap();
        assert!((rg as f32 - r).abs() < 2e-4, "geometric radius {rg}");
        assert!((cg.as_vec3() - c).length() < 3e-4);
    }

    #[test]
    fn ransac_recovers_a_ball_among_outliers_and_respects_limits() {
        let mut rng = SeededRng::new(2);
        let c = Vec3::new(0.0, 0.0, 0.2);
        let mut pts = visible_cap(c, 0.0325, 800, 0.0005, &mut rng);
        for _ in 0..200 {
            pts.push(c + Vec3::new(rng.uniform_range(-0.04, 0.04) as f32, rng.uniform_range(-0.04, 0.04) as f32, 0.0));
        }
        let normals = vec![Vec3::NAN; pts.len()];
        let data = PointSet::new(&pts, &normals).unwrap();
        let out = fit_sphere(&data, &SphereParams::default(), &RansacParams::default(), &mut rng).unwrap();
        assert!((out.model.radius_m - 0.0325).abs() < 3e-4, "radius {}", out.model.radius_m);
        assert!((out.model.center_m - c).length() < 5e-4);
        // A ball larger than the limit is not reported.
        let big = visible_cap(c, 0.08, 500, 0.0003, &mut rng);
        let normals = vec![Vec3::NAN; big.len()];
        let data = PointSet::new(&big, &normals).unwrap();
        let out = fit_sphere(&data, &SphereParams::default(), &RansacParams::default(), &mut rng);
        assert!(out.is_none_or(|o| o.inliers < big.len() / 4));
    }

    #[test]
    fn normals_pre_test_rejects_inconsistent_samples() {
        let c = Vec3::new(0.0, 0.0, 0.2);
        let r = 0.02;
        let pts = vec![c + Vec3::X * r, c + Vec3::Y * r, c - Vec3::Z * r, c + Vec3::new(-1.0, 1.0, -1.0).normalize() * r];
        let radial: Vec<Vec3> = pts.iter().map(|p| (*p - c).normalize()).collect();
        let e = SphereEstimator::new(SphereParams::default(), SphereSample::FourPoints);
        let good = PointSet::new(&pts, &radial).unwrap();
        assert_eq!(e.estimate(&good, &[0, 1, 2, 3]).iter().count(), 1);
        let mut wrong = radial.clone();
        wrong[2] = Vec3::X;
        let bad = PointSet::new(&pts, &wrong).unwrap();
        assert_eq!(e.estimate(&bad, &[0, 1, 2, 3]).iter().count(), 0);
    }

    #[test]
    fn two_points_with_normals_define_a_sphere_and_reject_cylinders() {
        let c = Vec3::new(0.01, 0.0, 0.25);
        let r = 0.03;
        let u1 = Vec3::new(0.3, -0.2, -1.0).normalize();
        let u2 = Vec3::new(-0.5, 0.4, -1.0).normalize();
        let pts = [c + u1 * r, c + u2 * r];
        // Normals towards the camera (outwards) and one flipped: the lines are the same.
        let nrm = [u1, -u2];
        let e = SphereEstimator::new(SphereParams::default(), SphereSample::TwoWithNormals);
        let data = PointSet::new(&pts, &nrm).unwrap();
        let got: Vec<Sphere> = e.estimate(&data, &[0, 1]).iter().copied().collect();
        assert_eq!(got.len(), 1);
        assert!((got[0].center_m - c).length() < 1e-5 && (got[0].radius_m - r).abs() < 1e-5);
        // Two points of a vertical cylinder at different heights: skew normal lines.
        let pts = [Vec3::new(0.02, -0.02, 0.3), Vec3::new(0.0, 0.02, 0.28)];
        let nrm = [Vec3::X, -Vec3::Z];
        let data = PointSet::new(&pts, &nrm).unwrap();
        assert_eq!(e.estimate(&data, &[0, 1]).iter().count(), 0);
    }
}
