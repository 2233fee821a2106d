//! Cylinder estimator for RANSAC (paper 2.3: cylinder model).
//!
//! - Minimal sample: 2 points with normals (the construction PCL's `SampleConsensusModelCylinder`
//!   uses; here re-derived). On a cylinder every normal is perpendicular to the axis, so the axis
//!   direction is `a = n1 x n2 / |n1 x n2|`. The normal lines `p1 + t n1` and `p2 + s n2` both
//!   cross the axis; the closest points of the two lines solve
//!   `t - c s = -d.n1`, `c t - s = -d.n2` (`d = p1 - p2`, `c = n1.n2`), giving
//!   `t = (c d.n2 - d.n1) / (1 - c^2)`, `s = (d.n2 - c d.n1) / (1 - c^2)`. The axis passes
//!   through the middle of the two closest points and the radius is `(|t| + |s|) / 2`. Samples
//!   whose normals are nearly parallel (`< min_sample_normal_angle_rad`), whose two radii
//!   disagree by more than `sample_radius_tolerance`, or whose radius leaves the limits give no
//!   model. The normal sign does not matter (it flips `t` or `s`, not the lines).
//! - Distance: `| |(p - q) - ((p - q).a) a| - r |` (`q` on the axis), distance only.
//! - Refinement: Levenberg-Marquardt on that geometric distance over the inliers, 5 parameters
//!   (2 for the axis direction, 2 for the axis position across it, 1 for the radius), with the
//!   axis point kept at the inliers' mean along the axis so position and tilt stay decoupled.
//! - The reported [`Cylinder`]: length from the inliers' projections on the axis (min to max)
//!   and centre at the middle of that covered segment; an end with a flat disc of points (the
//!   top of a cap) is snapped to it ([`finite_cylinder`]). The model choice scores the closed
//!   cylinder (lateral surface and discs), as the cuboid is scored as a closed box.
//!
//! Radius limits 5-60 mm: see the sphere module for the reasoning (robin: 5-50 mm). A flat
//! face also fits a large-radius cylinder when it is narrow (a 17 mm strip sags only 0.6 mm on a
//! 60 mm radius); the model choice rejects such fits by their small angular span
//! (`model_select`).

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::collect_reserved;
use super::extent::dense_run;
use super::least_squares::{EQUATION_BLOCK, NormalEquations, for_each_block, levenberg_marquardt};
use super::ransac::{
    Block, Candidates, Estimator, LANES, PointSet, RansacOutcome, RansacParams, normal_consistent_points, run_with_params,
};
use crate::geometry::UnitVec3;
use crate::rng::SeededRng;
use crate::shapes::Cylinder;

/// Cylinder fitting settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CylinderParams {
    /// Smallest radius, metres. Default 5 mm (robin's radius limits).
    pub min_radius_m: f32,
    /// Largest radius, metres. Default 60 mm (covers Table 1's 75 mm can and an 80-90 mm mug
    /// with margin; see the module docs).
    pub max_radius_m: f32,
    /// Smallest angle between the two sampled normals, radians. Default 10 deg, twice the
    /// 90th-percentile normal error of the simulated captures (4-6 deg, see `SphereParams`):
    /// below it the errors dominate the direction of `n1 x n2`.
    pub min_sample_normal_angle_rad: f32,
    /// Largest relative disagreement of the two sampled points' distances to the axis,
    /// `| |t| - |s| | / ((|t| + |s|) / 2)`. Default 0.25: a normal error `e` moves a sample's
    /// closest point along its normal line by about `r e / sin(phi)` (`phi` the angle between the
    /// normals), 25 % of the radius for a 5 deg error and normals 20 deg apart.
    pub sample_radius_tolerance: f32,
    /// Levenberg-Marquardt iterations of each refinement. Default 5: 3-6 are used from a good
    /// start in the tests, and the local optimisation repeats the refinement from a poor one.
    pub refine_iterations: usize,
    /// Inliers whose known normal is further than this from radial are left out of the
    /// refinement, radians ([`normal_consistent_points`]). Default 30 deg, as the samples'
    /// pre-tests. Without it the flat end's outer ring (within the inlier distance of the side)
    /// pulled the radius of a can seen end-on at 53 deg 0.5 mm small, and a poor start 2 mm small
    /// (found by `tests/fit_cylinder.rs`).
    pub refine_normal_tolerance_rad: f32,
    /// How far from an end of the covered segment the flat end (a disc: the top of a cap or a
    /// can) is looked for, metres. Default 3 mm: the inlier threshold plus a 2 mm voxel, as the
    /// cuboid's adjacency tolerance.
    pub end_disc_search_m: f32,
    /// Fewest points inside the radius near an end for it to count as a flat end. Default 12, as
    /// the cuboid's smallest face.
    pub min_end_disc_points: usize,
    /// Lateral inliers whose known normal is further than this from the radial direction do not
    /// count for the covered length, radians. Default 60 deg: normals blended across an edge
    /// (side to disc) stay within 45 deg of each surface (the bisector at the edge itself), while
    /// a table cutting the can's side puts points within the threshold of the side, continuous
    /// with it, with the table's normal, far off radial (found by `tests/fit_robustness.rs`: a
    /// 48 mm can came out 61 mm long and lost its top disc to the cuboid).
    pub length_normal_tolerance_rad: f32,
    /// Largest gap along the axis within the covered segment, metres. Default 8 mm (four 2 mm
    /// voxels): the visible side of a can is continuous along its axis, and a 20 % strip of
    /// table points touching it otherwise stretched the length threefold and misplaced the
    /// end discs (robustness test in `tests/fit_robustness.rs`).
    pub max_axis_gap_m: f32,
    /// Along the axis, stretches where the side has fewer points than this fraction of its
    /// typical density do not count for the length ([`dense_run`]). Default 0.4: the visible
    /// side of a can gives about the same number of points per millimetre of axis all along,
    /// while a table under a lying can leaves a band of `+-sqrt(2 r t)` (7 mm at r = 26 mm)
    /// within the threshold along the contact line, past the can's ends, at up to 30 % of that
    /// density (found by `tests/fit_robustness.rs`). An end bin cut by the true end at more than
    /// 40 % is kept, so trimming costs at most 1.6 mm (0.3 mm on average) per end.
    pub min_axis_density_fraction: f32,
}

impl Default for CylinderParams {
    fn default() -> Self {
        Self {
            min_radius_m: 0.005,
            max_radius_m: 0.060,
            min_sample_normal_angle_rad: 10f32.to_radians(),
            sample_radius_tolerance: 0.25,
            refine_iterations: 5,
            refine_normal_tolerance_rad: 30f32.to_radians(),
            end_disc_search_m: 0.003,
            min_end_disc_points: 12,
            length_normal_tolerance_rad: 60f32.to_radians(),
            max_axis_gap_m: 0.008,
            min_axis_density_fraction: 0.4,
        }
    }
}

/// An infinite cylinder: a point on the axis, the axis direction, the radius (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylinderModel {
    /// A point on the axis, metres.
    pub axis_point_m: Vec3,
    /// Axis direction.
    pub axis: UnitVec3,
    /// Radius, metres.
    pub radius_m: f32,
}

impl CylinderModel {
    /// Distance from `p` to the axis line, metres.
    #[inline]
    pub fn axis_distance_m(&self, p: Vec3) -> f32 {
        let w = p - self.axis_point_m;
        let a = self.axis.get();
        (w - a * w.dot(a)).length()
    }

    /// The finite [`Cylinder`] covering the projections of `points` on the axis; `None` when
    /// there are none.
    pub fn covering(&self, points: impl IntoIterator<Item = Vec3>) -> Option<Cylinder> {
        let a = self.axis.get();
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        for p in points {
            let t = (p - self.axis_point_m).dot(a);
            lo = lo.min(t);
            hi = hi.max(t);
        }
        if !(lo.is_finite() && hi.is_finite()) {
            return None;
        }
        Some(Cylinder {
            center_m: self.axis_point_m + a * (0.5 * (lo + hi)),
            axis: self.axis,
            radius_m: self.radius_m,
            length_m: hi - lo,
        })
    }
}

/// Distance from `p` to the surface of the closed cylinder `c` (lateral surface and the two end
/// discs), metres, and which part is nearest (`true` for a disc).
pub fn closed_cylinder_distance_m(c: &Cylinder, p: Vec3) -> (f32, bool) {
    let w = p - c.center_m;
    let a = c.axis.get();
    let h = w.dot(a).abs() - 0.5 * c.length_m;
    let radial = (w - a * w.dot(a)).length() - c.radius_m;
    if h <= 0.0 {
        // Between the end planes: the lateral surface, or a disc when inside and nearer.
        if radial >= 0.0 || -radial <= -h { (radial.abs(), false) } else { (-h, true) }
    } else if radial <= 0.0 {
        (h, true)
    } else {
        ((h * h + radial * radial).sqrt(), false)
    }
}

/// The finite cylinder of `model` on `data` (paper's "cylinder" with its length):
/// - the covered segment is the extent along the axis of the lateral inliers `lateral_inliers`
///   (indices into `data`, distance to the side below `threshold_m`) whose known normals are
///   radial within `length_normal_tolerance_rad`: of their densest run without gaps over
///   `max_axis_gap_m` where the surface is present at `min_axis_density_fraction` of its typical
///   density ([`dense_run`]), so that stray points on the surface's extension (a table cutting
///   the can) do not stretch it; the centre is its middle;
/// - an end is moved onto a flat end (disc) when at least `min_end_disc_points` points inside
///   the radius (by more than the threshold) lie within `end_disc_search_m` of it along the axis:
///   the disc's position is their median along the axis. The top of a cap seen from slightly
///   above is such a disc; with it the closed cylinder explains those points
///   ([`closed_cylinder_distance_m`]).
///
/// `None` when the model has no lateral inliers.
pub fn finite_cylinder(
    model: &CylinderModel,
    lateral_inliers: &[usize],
    data: &PointSet<'_>,
    threshold_m: f32,
    params: &CylinderParams,
) -> Option<Cylinder> {
    let a = model.axis.get();
    let along = |p: Vec3| (p - model.axis_point_m).dot(a);
    let min_cos = params.length_normal_tolerance_rad.cos();
    let hs: Vec<f32> = collect_reserved(
        lateral_inliers
            .iter()
            .filter(|&&i| {
                // A known normal must be radial: table points along the side are not the can.
                let p = data.point(i);
                let w = p - model.axis_point_m;
                let radial = (w - a * w.dot(a)).normalize_or_zero();
                data.normal(i).is_none_or(|n| n.dot(radial).abs() >= min_cos)
            })
            .map(|&i| along(data.point(i))),
    );
    let (lo, hi) = dense_run(&hs, params.max_axis_gap_m, params.min_axis_density_fraction)?;
    let mut ends = [lo, hi];
    // Axis positions of the points inside the radius near each end.
    let mut near: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
    for p in data.points_m() {
        let h = along(*p);
        for (k, end) in ends.iter().enumerate() {
            if (h - end).abs() <= params.end_disc_search_m && model.axis_distance_m(*p) < model.radius_m - threshold_m {
                near[k].push(h);
            }
        }
    }
    for (end, hs) in ends.iter_mut().zip(near.iter_mut()) {
        if hs.len() >= params.min_end_disc_points.max(1) {
            let k = hs.len() / 2;
            let (_, median, _) = hs.select_nth_unstable_by(k, f32::total_cmp);
            *end = *median;
        }
    }
    let (lo, hi) = (ends[0].min(ends[1]), ends[0].max(ends[1]));
    Some(Cylinder {
        center_m: model.axis_point_m + a * (0.5 * (lo + hi)),
        axis: model.axis,
        radius_m: model.radius_m,
        length_m: hi - lo,
    })
}

/// The cylinder estimator.
#[derive(Clone, Debug, PartialEq)]
pub struct CylinderEstimator {
    params: CylinderParams,
    /// `sin(params.min_sample_normal_angle_rad)`, taken once here rather than for every minimal
    /// sample (see `SphereEstimator`: on a box most draws fail this test).
    min_sample_sine: f32,
}

impl CylinderEstimator {
    /// The estimator with `params`.
    pub fn new(params: CylinderParams) -> Self {
        let min_sample_sine = params.min_sample_normal_angle_rad.sin();
        Self { params, min_sample_sine }
    }

    fn radius_ok(&self, r: f64) -> bool {
        r.is_finite() && r >= f64::from(self.params.min_radius_m) && r <= f64::from(self.params.max_radius_m)
    }
}

/// The cylinder through two points with their normals (module docs); `None` when degenerate.
pub fn cylinder_through(p1: Vec3, n1: Vec3, p2: Vec3, n2: Vec3, min_sine: f32) -> Option<(CylinderModel, f32, f32)> {
    let (p1, n1, p2, n2) = (p1.as_dvec3(), n1.as_dvec3(), p2.as_dvec3(), n2.as_dvec3());
    let cross = n1.cross(n2);
    let sine = cross.length();
    if sine.is_nan() || sine <= f64::from(min_sine) {
        return None;
    }
    let axis = UnitVec3::from_dvec(cross)?;
    let d = p1 - p2;
    let c = n1.dot(n2);
    let det = 1.0 - c * c;
    let t = (c * d.dot(n2) - d.dot(n1)) / det;
    let s = (d.dot(n2) - c * d.dot(n1)) / det;
    let q = 0.5 * ((p1 + n1 * t) + (p2 + n2 * s));
    let r = 0.5 * (t.abs() + s.abs());
    let model = CylinderModel { axis_point_m: q.as_vec3(), axis, radius_m: r as f32 };
    Some((model, t.abs() as f32, s.abs() as f32))
}

/// [`radial_terms`] of a block of points.
struct RadialTerms {
    /// Distance along the axis from the axis point, metres.
    h: [f64; EQUATION_BLOCK],
    /// Distance from the axis, metres.
    rho: [f64; EQUATION_BLOCK],
    /// The unit radial direction's components along the basis vectors `u` and `v`.
    eu: [f64; EQUATION_BLOCK],
    ev: [f64; EQUATION_BLOCK],
}

/// For each of `points`, with `w = p - q`: `h = w . a`, the radial vector `perp = w - a h`, its
/// length `rho` and the unit radial direction's components along `u` and `v` (one division per
/// point instead of the three of normalising `perp`), in the order of operations of glam's
/// `DVec3` arithmetic. Lane by lane, so that a block of points is done in SIMD registers (the
/// square roots and divisions two at a time, [`for_each_block`]): the
/// Levenberg-Marquardt of [`refine_geometric`] spent most of its time on them one point at a
/// time. `dorsal bench --frames 4 --repeat 10`, 3 alternated pairs on the 2-core machine: fit
/// stage median 0.682-0.688 -> 0.629-0.638 ms (4.5 M more instructions over 52 frames,
/// callgrind), the same models; 8 points per block gave the same times.
#[inline(always)]
fn radial_terms(points: &[Vec3; EQUATION_BLOCK], q: DVec3, a: DVec3, u: DVec3, v: DVec3) -> RadialTerms {
    let mut t = RadialTerms {
        h: [0.0; EQUATION_BLOCK],
        rho: [0.0; EQUATION_BLOCK],
        eu: [0.0; EQUATION_BLOCK],
        ev: [0.0; EQUATION_BLOCK],
    };
    for (k, p) in points.iter().enumerate() {
        let (wx, wy, wz) = (f64::from(p.x) - q.x, f64::from(p.y) - q.y, f64::from(p.z) - q.z);
        let h = wx * a.x + wy * a.y + wz * a.z;
        let (px, py, pz) = (wx - a.x * h, wy - a.y * h, wz - a.z * h);
        let rho = (px * px + py * py + pz * pz).sqrt();
        let inv_rho = 1.0 / rho;
        t.h[k] = h;
        t.rho[k] = rho;
        t.eu[k] = (px * u.x + py * u.y + pz * u.z) * inv_rho;
        t.ev[k] = (px * v.x + py * v.y + pz * v.z) * inv_rho;
    }
    t
}

/// The Gauss-Newton normal equations of the radial residuals `rho - r` of `points` about the
/// axis through `q` along `a` (unit; `u`, `v` an orthonormal basis across it), in the parameters
/// (axis tilt along `u` and `v`, axis shift along `u` and `v`, radius); `None` when a point lies
/// on the axis.
fn cylinder_equations(points: &[Vec3], q: DVec3, a: DVec3, r: f64, u: DVec3, v: DVec3) -> Option<NormalEquations<5>> {
    let mut ne = NormalEquations::<5>::new();
    let all = for_each_block(points, |block, len| {
        let t = radial_terms(block, q, a, u, v);
        for k in 0..len {
            if t.rho[k] <= 0.0 {
                return false;
            }
            ne.add([-t.h[k] * t.eu[k], -t.h[k] * t.ev[k], -t.eu[k], -t.ev[k], -1.0], t.rho[k] - r);
        }
        true
    });
    all.then_some(ne)
}

/// Geometric refinement of `model` on `points` (module docs).
fn refine_geometric(points: &[Vec3], model: &CylinderModel, iterations: usize) -> Option<CylinderModel> {
    if points.len() < 5 {
        return None;
    }
    let mean = points.iter().map(|p| p.as_dvec3()).sum::<DVec3>() / points.len() as f64;
    // (axis point, axis, radius) in f64.
    type Params = (DVec3, DVec3, f64);
    let recentre = |q: DVec3, a: DVec3| q + a * (mean - q).dot(a);
    let start_axis = model.axis.as_dvec();
    let start: Params = (recentre(model.axis_point_m.as_dvec3(), start_axis), start_axis, f64::from(model.radius_m));
    let basis = |a: DVec3| {
        let u = a.any_orthonormal_vector();
        (u, a.cross(u))
    };
    let equations = |(q, a, r): &Params| {
        let (u, v) = basis(*a);
        cylinder_equations(points, *q, *a, *r, u, v)
    };
    let apply = |(q, a, r): &Params, d: [f64; 5]| {
        let (u, v) = basis(*a);
        let a2 = (*a + u * d[0] + v * d[1]).try_normalize()?;
        let q2 = recentre(*q + u * d[2] + v * d[3], a2);
        Some((q2, a2, r + d[4]))
    };
    let (q, a, r) = levenberg_marquardt(start, iterations, equations, apply)?;
    Some(CylinderModel { axis_point_m: q.as_vec3(), axis: UnitVec3::from_dvec(a)?, radius_m: r as f32 })
}

impl Estimator for CylinderEstimator {
    type Model = CylinderModel;

    fn sample_size(&self) -> usize {
        2
    }

    fn estimate(&self, data: &PointSet<'_>, sample: &[usize]) -> Candidates<CylinderModel> {
        let [Some(&i), Some(&j)] = [sample.first(), sample.get(1)] else { return Candidates::none() };
        let (Some(n1), Some(n2)) = (data.normal(i), data.normal(j)) else { return Candidates::none() };
        let Some((model, t, s)) = cylinder_through(data.point(i), n1, data.point(j), n2, self.min_sample_sine) else {
            return Candidates::none();
        };
        let mean = 0.5 * (t + s);
        let mismatch = (t - s).abs();
        if mismatch.is_nan() || mismatch > self.params.sample_radius_tolerance * mean || !self.radius_ok(f64::from(mean)) {
            return Candidates::none();
        }
        Candidates::one(model)
    }

    #[inline]
    fn residual_m(&self, model: &CylinderModel, p: Vec3) -> f32 {
        (model.axis_distance_m(p) - model.radius_m).abs()
    }

    /// `residual_m` lane by lane, in its order of operations, which the compiler does in SIMD
    /// registers.
    #[inline]
    fn block_residuals_m(&self, model: &CylinderModel, block: &Block) -> [f32; LANES] {
        let (q, a) = (model.axis_point_m, model.axis.get());
        let mut out = [0.0f32; LANES];
        for (k, r) in out.iter_mut().enumerate() {
            let (wx, wy, wz) = (block.x[k] - q.x, block.y[k] - q.y, block.z[k] - q.z);
            let h = wx * a.x + wy * a.y + wz * a.z;
            let (px, py, pz) = (wx - a.x * h, wy - a.y * h, wz - a.z * h);
            *r = ((px * px + py * py + pz * pz).sqrt() - model.radius_m).abs();
        }
        out
    }

    fn refine(&self, data: &PointSet<'_>, inliers: &[usize], model: &CylinderModel) -> Option<CylinderModel> {
        let a = model.axis.get();
        let pts = normal_consistent_points(data, inliers, self.params.refine_normal_tolerance_rad, |p| {
            let w = p - model.axis_point_m;
            (w - a * w.dot(a)).try_normalize()
        });
        let refined = refine_geometric(&pts, model, self.params.refine_iterations)?;
        self.radius_ok(f64::from(refined.radius_m)).then_some(refined)
    }
}

/// RANSAC cylinder: samples from the points with known normals, scores all points of `data`.
/// Returns the infinite model (the finite [`Cylinder`] comes from [`CylinderModel::covering`]
/// on its inliers).
pub fn fit_cylinder(
    data: &PointSet<'_>,
    params: &CylinderParams,
    ransac: &RansacParams,
    rng: &mut SeededRng,
) -> Option<RansacOutcome<CylinderModel>> {
    let all: Vec<usize> = (0..data.len()).collect();
    let mut with_normals: Vec<usize> = Vec::with_capacity(all.len());
    with_normals.extend(all.iter().copied().filter(|&i| data.normal(i).is_some()));
    let estimator = CylinderEstimator::new(params.clone());
    run_with_params(&estimator, data, &with_normals, &all, ransac, rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_normal_equations_are_the_point_by_point_ones() {
        // The arithmetic before the blocks, one point at a time with glam's `DVec3`.
        let reference = |points: &[Vec3], q: DVec3, a: DVec3, r: f64, u: DVec3, v: DVec3| {
            let mut ne = NormalEquations::<5>::new();
            for p in points {
                let w = p.as_dvec3() - q;
                let h = w.dot(a);
                let perp = w - a * h;
                let rho = perp.length();
                if rho <= 0.0 {
                    return None;
                }
                let inv_rho = rho.recip();
                let (eu, ev) = (perp.dot(u) * inv_rho, perp.dot(v) * inv_rho);
                ne.add([-h * eu, -h * ev, -eu, -ev, -1.0], rho - r);
            }
            Some(ne)
        };
        let mut rng = SeededRng::new(41);
        for n in [0, 1, 3, 4, 5, 8, 13, 192] {
            let a = DVec3::new(0.2, -0.3, 0.9).normalize();
            let u = a.any_orthonormal_vector();
            let v = a.cross(u);
            // An axis point a point can sit on exactly.
            let q = Vec3::new(0.01, -0.02, 0.25).as_dvec3();
            let mut points: Vec<Vec3> = (0..n)
                .map(|_| {
                    let t = rng.uniform_range(-0.05, 0.05);
                    let phi = rng.uniform_range(0.0, std::f64::consts::TAU);
                    let rho = 0.03 + rng.uniform_range(-0.002, 0.002);
                    (q + a * t + (u * phi.cos() + v * phi.sin()) * rho).as_vec3()
                })
                .collect();
            let blocked = cylinder_equations(&points, q, a, 0.03, u, v);
            assert!(blocked.is_some() || n == 0);
            assert_eq!(blocked, reference(&points, q, a, 0.03, u, v), "{n} points");
            // A point on the axis gives no equations, in a block or in the remainder.
            if n > 0 {
                points[n - 1] = q.as_vec3();
                let on_axis = cylinder_equations(&points, q, a, 0.03, u, v);
                assert!(on_axis.is_none(), "{n} points, one on the axis");
                assert_eq!(on_axis, reference(&points, q, a, 0.03, u, v));
            }
        }
    }

    /// The camera-facing half of a cylinder (camera at the origin) with exact outward normals.
    fn visible_half(
        center: Vec3,
        axis: Vec3,
        radius: f32,
        length: f32,
        noise_m: f32,
        rng: &mut SeededRng,
    ) -> (Vec<Vec3>, Vec<Vec3>) {
        let a = axis.normalize();
        let u = a.any_orthonormal_vector();
        let v = a.cross(u);
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for i in 0..60 {
            for k in 0..40 {
                let phi = i as f32 / 60.0 * std::f32::consts::TAU;
                let e = u * phi.cos() + v * phi.sin();
                let p = center + a * (length * (k as f32 / 39.0 - 0.5)) + e * radius;
                if e.dot(-p) > 0.0 {
                    pts.push(p + e * (rng.gaussian() as f32 * noise_m));
                    nrm.push(e);
                }
            }
        }
        (pts, nrm)
    }

    #[test]
    fn two_points_with_normals_define_the_axis() {
        let (m, t, s) = cylinder_through(
            Vec3::new(0.02, 0.0, 0.3),
            Vec3::X,
            Vec3::new(0.0, 0.05, 0.28),
            -Vec3::Z,
            0.17,
        )
        .unwrap();
        // Axis along y through (0, *, 0.3), radius 0.02.
        assert!(m.axis.get().cross(Vec3::Y).length() < 1e-6);
        assert!(m.axis_distance_m(Vec3::new(0.0, 0.123, 0.3)) < 1e-6);
        assert!((t - 0.02).abs() < 1e-6 && (s - 0.02).abs() < 1e-6);
        assert!(cylinder_through(Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::X, 0.17).is_none());
    }

    #[test]
    fn ransac_and_refinement_recover_a_tilted_can() {
        let mut rng = SeededRng::new(8);
        let center = Vec3::new(0.01, -0.01, 0.25);
        let axis = Vec3::new(0.3, 1.0, 0.2).normalize();
        let (mut pts, mut nrm) = visible_half(center, axis, 0.0265, 0.1, 0.0005, &mut rng);
        // Noisy normals (about 8 deg) and 15 % outliers.
        for n in nrm.iter_mut() {
            *n = (*n + Vec3::new(rng.gaussian() as f32, rng.gaussian() as f32, rng.gaussian() as f32) * 0.08)
                .normalize();
        }
        let count = pts.len();
        for _ in 0..count * 15 / 100 {
            pts.push(center + Vec3::new(rng.uniform_range(-0.05, 0.05) as f32, 0.0, rng.uniform_range(-0.05, 0.0) as f32));
            nrm.push(Vec3::Y);
        }
        let data = PointSet::new(&pts, &nrm).unwrap();
        let out = fit_cylinder(&data, &CylinderParams::default(), &RansacParams::default(), &mut rng).unwrap();
        let m = out.model;
        assert!((m.radius_m - 0.0265).abs() < 3e-4, "radius {}", m.radius_m);
        let tilt = m.axis.get().dot(axis).abs().min(1.0).acos().to_degrees();
        assert!(tilt < 1.0, "axis off by {tilt} deg");
        assert!(m.axis_distance_m(center) < 5e-4);
        let inliers: Vec<Vec3> = pts[..count].iter().copied().filter(|p| (m.axis_distance_m(*p) - m.radius_m).abs() < 0.001).collect();
        let finite = m.covering(inliers).unwrap();
        assert!((finite.length_m - 0.1).abs() < 0.004, "length {}", finite.length_m);
        assert!((finite.center_m - center).length() < 0.003);
    }

    #[test]
    fn samples_outside_the_limits_or_parallel_give_no_model() {
        let e = CylinderEstimator::new(CylinderParams::default());
        // Radius 0.1 m: beyond the 60 mm limit.
        let pts = [Vec3::new(0.1, 0.0, 0.3), Vec3::new(0.0, 0.0, 0.2)];
        let nrm = [Vec3::X, -Vec3::Z];
        let data = PointSet::new(&pts, &nrm).unwrap();
        assert_eq!(e.estimate(&data, &[0, 1]).iter().count(), 0);
        let nan = [Vec3::NAN, -Vec3::Z];
        let data = PointSet::new(&pts, &nan).unwrap();
        assert_eq!(e.estimate(&data, &[0, 1]).iter().count(), 0);
    }
}
