//! Choosing the best primitive (paper 2.3: "choose the best fitting model"; robin compares the
//! models' inlier percentages).
//!
//! Criterion, per fitted model, over all the target's points:
//! 1. **Score = inlier fraction** with a distance-only test: a point is an inlier when its
//!    distance to the primitive's closed surface is below the RANSAC threshold (sphere; cylinder
//!    side and end discs; the six box faces). Normal angles never enter the score: PCL's
//!    cylinder model mixes them into the distance and scores cylinders near zero on real, noisy
//!    normals. The cylinder counts its flat ends like the cuboid counts all its faces; otherwise
//!    a cap seen from slightly above (its top disc is a third of its points) loses to a cuboid
//!    of three planes.
//! 2. **Plausibility gates** that set the score to 0 for degenerate or over-flexible fits:
//!    - sphere: its inliers must cover a cap of equivalent half-angle at least
//!      `sphere_min_cap_half_angle_rad`. The equivalent half-angle of a set of unit radial
//!      directions `u_i` with mean resultant length `R = |mean(u_i)|` is `acos(2R - 1)`, exact for
//!      uniform sampling of a cap (the mean of `cos` over a cap of half-angle `a` is
//!      `(1 + cos a) / 2`). A camera sees up to a hemisphere (90 deg); a large sphere through a
//!      small flat face covers a few degrees.
//!    - cylinder: its side inliers must cover an arc of equivalent span at least
//!      `cylinder_min_span_rad` around the axis; for 2-D unit radial directions the mean resultant
//!      length of a uniform arc of span `phi` is `sin(phi/2) / (phi/2)`, inverted by bisection. A
//!      camera sees up to half the circumference (180 deg); a narrow flat strip fitted by a
//!      large-radius cylinder spans about 20 deg. A narrower arc still passes when it is deep:
//!      when its sagitta `r (1 - cos(phi / 2))` (how far the arc's middle lies below its chord,
//!      for radius `r`) is at least `cylinder_min_arc_depth_m`, far more than a flat strip can
//!      bend within the inlier band. A neighbour that hides part of a wide can leaves such an arc.
//!    - all kinds: among inliers with a known normal, at least `min_normal_agreement` must have a
//!      normal within `normal_tolerance_rad` of the primitive's surface normal there (sign
//!      ignored). This is a loose sanity check (a sphere's inlier normals point at its centre),
//!      not a score term; it is skipped when fewer than `min_normals_checked` inliers have
//!      normals.
//!    - all kinds: an inlier fraction below `min_inlier_fraction` scores 0 (no model explains the
//!      target).
//! 3. **Ties**: among the models whose score is within `tie_margin` of the best, the first in
//!    `preference` wins. The default order is cuboid, cylinder, sphere: planes are the most rigid
//!    surfaces (a flat patch fits any large sphere or cylinder equally well, never the reverse),
//!    and the paper's one systematic confusion was a small cylinder (the spray cap, object 02)
//!    taken for a sphere 20 % of the time.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::fit_cylinder::closed_cylinder_distance_m;
use super::ransac::PointSet;
use crate::shapes::{Cuboid, Cylinder, ModelKind, Primitive, Sphere};

/// Iterations of the bisection that inverts `sin(x)/x` (each halves a bracket of width pi;
/// 40 give far below f32 precision).
const SINC_BISECTION_STEPS: usize = 40;

/// Model choice settings (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SelectParams {
    /// Smallest inlier fraction a chosen model needs. Default 0.2: on the real PCL captures
    /// (noise ~2 mm at 0.75 m against a 1 mm threshold) the right model explains 38-53 % of the
    /// target (`tests/fit_real.rs`); below a fifth no model describes the target.
    pub min_inlier_fraction: f32,
    /// Scores closer than this to the best count as a tie. Default 0.02 (2 % of the points, about
    /// the binomial spread of an inlier fraction over a few hundred points).
    pub tie_margin: f32,
    /// Tie-break order, first wins. Default cuboid, cylinder, sphere (module docs).
    pub preference: [ModelKind; 3],
    /// Tolerance of the normal sanity check, radians. Default 30 deg, as the samples' pre-tests
    /// (five times the 90th-percentile normal error of the simulated captures).
    pub normal_tolerance_rad: f32,
    /// Smallest fraction of inliers (with normals) that must pass the normal check. Default 0.5.
    pub min_normal_agreement: f32,
    /// Fewest inliers with normals for the normal check to apply. Default 10.
    pub min_normals_checked: usize,
    /// Smallest equivalent cap half-angle of a sphere's inliers, radians. Default 35 deg: the
    /// camera sees about 80 deg of a ball (less at grazing angles); a 60 mm sphere through a
    /// 36 x 58 mm face covers under 30 deg.
    pub sphere_min_cap_half_angle_rad: f32,
    /// Smallest equivalent arc span of a cylinder's inliers, radians. Default 90 deg: the camera
    /// sees up to 180 deg of a can (about 140-160 deg after grazing-angle losses); the widest
    /// flat strip a 60 mm radius cylinder fits within 1 mm spans 21 deg.
    pub cylinder_min_span_rad: f32,
    /// Sagitta of its inlier arc with which a cylinder narrower than `cylinder_min_span_rad`
    /// still passes, metres (module docs). Default 5 mm, five times the 1 mm inlier threshold: a
    /// flat strip's false cylinder bends at most twice the threshold within the inlier band. A
    /// cylinder needs a radius of at least 17 mm for it (at 90 deg); a 76 mm can seen over 70 deg
    /// of its side has 7 mm.
    pub cylinder_min_arc_depth_m: f32,
}

impl Default for SelectParams {
    fn default() -> Self {
        Self {
            min_inlier_fraction: 0.2,
            tie_margin: 0.02,
            preference: [ModelKind::Cuboid, ModelKind::Cylinder, ModelKind::Sphere],
            normal_tolerance_rad: 30f32.to_radians(),
            min_normal_agreement: 0.5,
            min_normals_checked: 10,
            sphere_min_cap_half_angle_rad: 35f32.to_radians(),
            cylinder_min_span_rad: 90f32.to_radians(),
            cylinder_min_arc_depth_m: 0.005,
        }
    }
}

/// One fitted model and how well it explains the target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelFit {
    /// The primitive (camera frame, metres).
    pub primitive: Primitive,
    /// Selection score in `[0, 1]`: the inlier fraction, or 0 when a plausibility gate failed.
    pub score: f32,
    /// Fraction of the target's points within the inlier distance of the surface.
    pub inlier_fraction: f32,
    /// Number of those points.
    pub inliers: usize,
    /// RMS distance of the inliers to the surface, metres.
    pub rms_m: f32,
    /// Planes a cuboid was fitted from (1 to 3; one plane is the paper's "thin" object, see
    /// [`super::aimed_face::aimed_face_of_fit`]); 0 for a sphere or cylinder, and in results
    /// recorded before this field.
    #[serde(default)]
    pub cuboid_faces: u32,
}

/// What the selection looks at for one model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitEvidence {
    /// Inliers (distance below the threshold).
    pub inliers: usize,
    /// All points.
    pub total: usize,
    /// RMS inlier distance, metres.
    pub rms_m: f32,
    /// Fraction of inliers with normals that agree with the surface normal; `None` when too few
    /// inliers have normals.
    pub normal_agreement: Option<f32>,
    /// Sphere: equivalent cap half-angle; cylinder: equivalent arc span (radians); cuboid: `None`.
    pub coverage_rad: Option<f32>,
    /// Cylinder: the sagitta `r (1 - cos(span / 2))` of the equivalent arc, metres; else `None`.
    pub arc_depth_m: Option<f32>,
}

impl FitEvidence {
    /// `inliers / total` (0 for no points).
    pub fn inlier_fraction(&self) -> f32 {
        if self.total == 0 { 0.0 } else { self.inliers as f32 / self.total as f32 }
    }
}

/// The surface normal at a point's nearest surface part (unit, sign arbitrary), and whether the
/// part is curved (sphere, cylinder side): the normal is then the radial direction used by the
/// coverage measures.
#[derive(Clone, Copy, Debug)]
struct SurfaceNormal {
    normal: Option<Vec3>,
    radial: bool,
}

/// The normal of a sphere at the point nearest `p`.
#[inline]
fn sphere_normal(s: &Sphere, p: Vec3) -> SurfaceNormal {
    SurfaceNormal { normal: (p - s.center_m).try_normalize(), radial: true }
}

/// The normal of the closed cylinder's nearest part to `p`: an end disc when `disc` (as
/// [`closed_cylinder_distance_m`] found), else the side.
#[inline]
fn cylinder_normal(c: &Cylinder, p: Vec3, disc: bool) -> SurfaceNormal {
    let a = c.axis.get();
    if disc {
        SurfaceNormal { normal: Some(a), radial: false }
    } else {
        let w = p - c.center_m;
        SurfaceNormal { normal: (w - a * w.dot(a)).try_normalize(), radial: true }
    }
}

/// The normal of the closed box's face nearest `p`.
#[inline]
fn cuboid_normal(b: &Cuboid, p: Vec3) -> SurfaceNormal {
    let q = b.local(p).abs() - Vec3::from_array(b.dims_m) * 0.5;
    let mut nearest = 0usize;
    for k in 1..3 {
        if q[k].abs() < q[nearest].abs() {
            nearest = k;
        }
    }
    SurfaceNormal { normal: Some(b.axes[nearest].get()), radial: false }
}

/// Inverse of `sin(x)/x` on `[0, pi]` for `r` in `[0, 1]`.
fn inverse_sinc(r: f32) -> f32 {
    let r = r.clamp(0.0, 1.0);
    let (mut lo, mut hi) = (0.0f32, std::f32::consts::PI);
    for _ in 0..SINC_BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        let s = if mid > 0.0 { mid.sin() / mid } else { 1.0 };
        if s > r {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Measures `primitive` against all points of `data` (module docs).
pub fn gather_evidence(
    primitive: &Primitive,
    data: &PointSet<'_>,
    threshold_m: f32,
    params: &SelectParams,
) -> FitEvidence {
    // One monomorphic loop per kind (the match stays out of the per-point loop).
    match primitive {
        Primitive::Sphere(s) => {
            evidence_with(|p| (s.surface_distance_m(p), ()), |p, ()| sphere_normal(s, p), data, threshold_m, params)
        }
        Primitive::Cylinder(c) => {
            evidence_with(|p| closed_cylinder_distance_m(c, p), |p, disc| cylinder_normal(c, p, disc), data, threshold_m, params)
        }
        Primitive::Cuboid(b) => {
            evidence_with(|p| (b.surface_distance_m(p), ()), |p, ()| cuboid_normal(b, p), data, threshold_m, params)
        }
    }
    .with_coverage(primitive)
}

/// The sums behind [`FitEvidence`], over the points of `data` against a surface given by its
/// distance (with what the distance found out about the nearest part, `T`) and, for inliers
/// only, its normal there.
fn evidence_with<T>(
    distance: impl Fn(Vec3) -> (f32, T),
    surface_normal: impl Fn(Vec3, T) -> SurfaceNormal,
    data: &PointSet<'_>,
    threshold_m: f32,
    params: &SelectParams,
) -> EvidenceSums {
    let min_cos = params.normal_tolerance_rad.cos();
    let mut sums = EvidenceSums { total: data.len(), ..EvidenceSums::default() };
    for (i, &p) in data.points_m().iter().enumerate() {
        let (r, part) = distance(p);
        if r.is_nan() || r >= threshold_m {
            continue;
        }
        let sp = surface_normal(p, part);
        sums.inliers += 1;
        sums.sum_sq += f64::from(r) * f64::from(r);
        if let (Some(n), Some(s)) = (data.normal(i), sp.normal) {
            sums.with_normal += 1;
            sums.agreeing += usize::from(n.dot(s).abs() >= min_cos);
        }
        if let (true, Some(s)) = (sp.radial, sp.normal) {
            sums.resultant += s.as_dvec3();
            sums.radial_count += 1;
        }
    }
    sums.min_normals = params.min_normals_checked.max(1);
    sums
}

/// Running sums of [`evidence_with`].
#[derive(Clone, Copy, Debug, Default)]
struct EvidenceSums {
    total: usize,
    inliers: usize,
    sum_sq: f64,
    with_normal: usize,
    agreeing: usize,
    resultant: glam::DVec3,
    radial_count: usize,
    min_normals: usize,
}

impl EvidenceSums {
    fn with_coverage(self, primitive: &Primitive) -> FitEvidence {
        let rms_m = if self.inliers == 0 { 0.0 } else { (self.sum_sq / self.inliers as f64).sqrt() as f32 };
        let normal_agreement =
            (self.with_normal >= self.min_normals).then(|| self.agreeing as f32 / self.with_normal as f32);
        let mean_resultant =
            if self.radial_count == 0 { 1.0 } else { (self.resultant.length() / self.radial_count as f64) as f32 };
        let (coverage_rad, arc_depth_m) = match primitive {
            Primitive::Sphere(_) => (Some((2.0 * mean_resultant - 1.0).clamp(-1.0, 1.0).acos()), None),
            Primitive::Cylinder(c) => {
                let span_rad = 2.0 * inverse_sinc(mean_resultant);
                (Some(span_rad), Some(c.radius_m * (1.0 - (0.5 * span_rad).cos())))
            }
            Primitive::Cuboid(_) => (None, None),
        };
        FitEvidence { inliers: self.inliers, total: self.total, rms_m, normal_agreement, coverage_rad, arc_depth_m }
    }
}

/// The selection score of a model of `kind` with `evidence` (module docs).
pub fn score(kind: ModelKind, evidence: &FitEvidence, params: &SelectParams) -> f32 {
    let fraction = evidence.inlier_fraction();
    if fraction.is_nan() || fraction < params.min_inlier_fraction {
        return 0.0;
    }
    if evidence.normal_agreement.is_some_and(|a| a < params.min_normal_agreement) {
        return 0.0;
    }
    let coverage_ok = match kind {
        ModelKind::Sphere => evidence.coverage_rad.is_some_and(|c| c >= params.sphere_min_cap_half_angle_rad),
        ModelKind::Cylinder => {
            evidence.coverage_rad.is_some_and(|c| c >= params.cylinder_min_span_rad)
                || evidence.arc_depth_m.is_some_and(|d| d >= params.cylinder_min_arc_depth_m)
        }
        ModelKind::Cuboid => true,
    };
    if coverage_ok { fraction } else { 0.0 }
}

/// Scores `primitive` on `data` and packs the result.
pub fn evaluate(primitive: Primitive, data: &PointSet<'_>, threshold_m: f32, params: &SelectParams) -> ModelFit {
    let evidence = gather_evidence(&primitive, data, threshold_m, params);
    ModelFit {
        primitive,
        score: score(primitive.kind(), &evidence, params),
        inlier_fraction: evidence.inlier_fraction(),
        inliers: evidence.inliers,
        rms_m: evidence.rms_m,
        cuboid_faces: 0,
    }
}

/// Index of the best fit (module docs); `None` when every score is 0.
pub fn choose_best(fits: &[ModelFit], params: &SelectParams) -> Option<usize> {
    let top = fits.iter().map(|f| f.score).filter(|s| s.is_finite()).fold(0.0f32, f32::max);
    if top <= 0.0 {
        return None;
    }
    let rank = |kind: ModelKind| params.preference.iter().position(|k| *k == kind).unwrap_or(usize::MAX);
    fits.iter()
        .enumerate()
        .filter(|(_, f)| f.score > 0.0 && f.score >= top - params.tie_margin)
        .min_by_key(|(i, f)| (rank(f.primitive.kind()), *i))
        .map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::UnitVec3;

    fn fit(kind: ModelKind, score: f32) -> ModelFit {
        let primitive = match kind {
            ModelKind::Sphere => Primitive::Sphere(Sphere { center_m: Vec3::ZERO, radius_m: 0.01 }),
            ModelKind::Cylinder => Primitive::Cylinder(Cylinder {
                center_m: Vec3::ZERO,
                axis: UnitVec3::Y,
                radius_m: 0.01,
                length_m: 0.05,
            }),
            ModelKind::Cuboid => Primitive::Cuboid(Cuboid {
                center_m: Vec3::ZERO,
                axes: [UnitVec3::X, UnitVec3::Y, UnitVec3::Z],
                dims_m: [0.01, 0.02, 0.03],
            }),
        };
        ModelFit { primitive, score, inlier_fraction: score, inliers: 0, rms_m: 0.0, cuboid_faces: 0 }
    }

    #[test]
    fn best_score_wins_and_ties_follow_the_preference() {
        let p = SelectParams::default();
        let fits = [fit(ModelKind::Sphere, 0.9), fit(ModelKind::Cylinder, 0.6), fit(ModelKind::Cuboid, 0.5)];
        assert_eq!(choose_best(&fits, &p), Some(0));
        let tied = [fit(ModelKind::Sphere, 0.9), fit(ModelKind::Cylinder, 0.895), fit(ModelKind::Cuboid, 0.5)];
        assert_eq!(choose_best(&tied, &p), Some(1));
        let zero = [fit(ModelKind::Sphere, 0.0), fit(ModelKind::Cuboid, 0.0)];
        assert_eq!(choose_best(&zero, &p), None);
        assert_eq!(choose_best(&[], &p), None);
    }

    #[test]
    fn inverse_sinc_inverts() {
        for phi in [0.3f32, 1.0, 2.0, 3.0] {
            let x = phi / 2.0;
            assert!((2.0 * inverse_sinc(x.sin() / x) - phi).abs() < 1e-4);
        }
    }

    #[test]
    fn coverage_of_a_hemisphere_and_of_a_half_cylinder() {
        // Unit sphere points with z >= 0 on a fine grid in (cos polar, azimuth): uniform in area.
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                let z = (i as f32 + 0.5) / 60.0;
                let phi = j as f32 / 60.0 * std::f32::consts::TAU;
                let s = (1.0 - z * z).sqrt();
                pts.push(Vec3::new(s * phi.cos(), s * phi.sin(), z));
            }
        }
        let nrm = pts.clone();
        let data = PointSet::new(&pts, &nrm).unwrap();
        let sphere = Primitive::Sphere(Sphere { center_m: Vec3::ZERO, radius_m: 1.0 });
        let e = gather_evidence(&sphere, &data, 1e-3, &SelectParams::default());
        assert_eq!(e.inliers, pts.len());
        assert!((e.coverage_rad.unwrap().to_degrees() - 90.0).abs() < 1.0, "{:?}", e.coverage_rad);
        assert!((e.normal_agreement.unwrap() - 1.0).abs() < 1e-6);

        let arc: Vec<Vec3> = (0..180).map(|k| {
            let a = (k as f32 + 0.5).to_radians();
            Vec3::new(a.cos(), (k % 7) as f32 * 0.1, a.sin())
        }).collect();
        let nan = vec![Vec3::NAN; arc.len()];
        let data = PointSet::new(&arc, &nan).unwrap();
        let cyl = Primitive::Cylinder(Cylinder { center_m: Vec3::ZERO, axis: UnitVec3::Y, radius_m: 1.0, length_m: 2.0 });
        let e = gather_evidence(&cyl, &data, 1e-3, &SelectParams::default());
        assert!((e.coverage_rad.unwrap().to_degrees() - 180.0).abs() < 1.0, "{:?}", e.coverage_rad);
        assert!(e.normal_agreement.is_none());
        assert!(score(ModelKind::Cylinder, &e, &SelectParams::default()) > 0.99);
        // The same points scored as a narrow, shallow arc (a 60 mm radius over 17 deg) fail the
        // span gate; as a narrow arc of a 1 m radius, 11 mm deep below its chord, they pass.
        let shallow = FitEvidence { coverage_rad: Some(0.3), arc_depth_m: Some(0.06 * (1.0 - 0.15f32.cos())), ..e };
        assert!(score(ModelKind::Cylinder, &shallow, &SelectParams::default()) < 1e-6);
        let deep = FitEvidence { coverage_rad: Some(0.3), arc_depth_m: Some(1.0 - 0.15f32.cos()), ..e };
        assert!(score(ModelKind::Cylinder, &deep, &SelectParams::default()) > 0.99);
        assert!((e.arc_depth_m.unwrap() - 1.0).abs() < 0.02, "a half cylinder is one radius deep: {:?}", e.arc_depth_m);
    }

    #[test]
    fn disagreeing_normals_and_low_fractions_score_zero() {
        let p = SelectParams::default();
        let base = FitEvidence {
            inliers: 80,
            total: 100,
            rms_m: 3e-4,
            normal_agreement: Some(0.9),
            coverage_rad: None,
            arc_depth_m: None,
        };
        assert!((score(ModelKind::Cuboid, &base, &p) - 0.8).abs() < 1e-6);
        let bad_normals = FitEvidence { normal_agreement: Some(0.3), ..base };
        assert!(score(ModelKind::Cuboid, &bad_normals, &p) < 1e-6);
        let few = FitEvidence { inliers: 10, ..base };
        assert!(score(ModelKind::Cuboid, &few, &p) < 1e-6);
    }
}
