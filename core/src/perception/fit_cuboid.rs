//! Cuboid from up to three perpendicular RANSAC planes (paper 2.3).
//!
//! The paper: planes are fitted one after the other to the remaining points "until more than
//! 70 % of the points in the point cloud are inliers"; PCA of the first plane's inliers gives
//! the first two axes and, by projection, the width and height; a second perpendicular plane
//! gives the depth by projecting its inliers on the third axis (the cross product); with a
//! single plane the depth is 5 mm ("thin" object).
//!
//! Here:
//! 1. Plane 1: free RANSAC plane over all points ([`PlaneEstimator`]). Plane 2 (and 3): RANSAC over the
//!    points not yet explained, restricted to planes within `perpendicular_tolerance_rad` of
//!    perpendicular to the earlier face(s). A later plane is kept only when it has at least
//!    `min_face_fraction` of the points (and `min_face_points`), and when it is *adjacent* as two
//!    visible faces of a convex box are: each face's inliers lie behind the other's plane, seen
//!    from the camera, except for a `max_front_fraction` within `adjacency_tolerance_m`. This
//!    rejects a strip of table in front of the box, which is perpendicular but in front; such a
//!    plane's points are set aside and the search goes on (`max_rejected_planes`). Fitting
//!    stops once the faces explain more than `coverage_stop_fraction` of the points (the paper's
//!    70 %; the default is higher, see the field), or after `max_planes`. A later plane that the
//!    point-normal samples do not find (fewer than the minimum inliers) is searched for again
//!    with three-point samples: the normals of a face seen at a grazing angle can all lean the
//!    same way.
//! 2. Axes. One face: the face normal and two in-plane axes. The paper takes the first two
//!    principal components; they are ill-defined for a square face (any in-plane direction is a
//!    principal direction) and then the extents come out up to 41 % too large, so the in-plane
//!    axes are those of the minimum-area rectangle around the projected inliers (Freeman &
//!    Shapira 1975: one side lies along a convex-hull edge), which coincides with PCA on a full
//!    rectangle. Two faces: the intersection line `n1 x n2` is one axis; the two normals are made
//!    exactly perpendicular about their bisector. Three faces: the nearest rotation to the three
//!    normals (polar decomposition, Higham 1986).
//! 3. Dimensions: along each axis, the extent (min to max, plus `edge_padding_m`) of the inliers
//!    of the faces parallel to it (those whose normals, when known, agree with their face's
//!    within `extent_normal_tolerance_rad`; their densest run without gaps over
//!    `max_extent_gap_m` or thin stretches, [`dense_run`], as the cylinder's length); where a fitted face is normal to the axis, that side is the
//!    face's plane instead (the other faces' extreme points scatter across it with the noise and
//!    would push the face out by 1-2 mm, enough to lose its inliers at a 1 mm threshold). With
//!    one face the depth is `thin_depth_m` and the box lies behind the face, seen from the
//!    camera. The centre is the middle of the intervals.
//!
//! The cuboid's axes follow [`Cuboid`]'s convention: `axes[2]` is the first face's normal (the
//! depth direction), `axes[0]` the longer of the other two edges, right-handed.

use glam::{DMat3, DVec3, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::collect_reserved;
use super::extent::dense_run;
use super::fit_plane::{PlaneEstimator, PlaneSample, spread_in_two_directions};
use super::ransac::{PointSet, RansacParams, run_with_params};
use crate::geometry::{UnitVec3, covariance_of, symmetric_eigen3};
use crate::rng::SeededRng;
use crate::shapes::{Cuboid, Plane};

/// Smallest edge length a fitted cuboid reports, metres (keeps `dims_m > 0` for degenerate
/// faces of collinear-looking inliers).
const MIN_EDGE_M: f32 = 0.0005;

/// Cuboid fitting settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CuboidParams {
    /// Most planes fitted. Default 3: the paper fits up to two; a box seen obliquely from above
    /// shows three faces, and when two of them explain less than `coverage_stop_fraction` the
    /// third makes the extents rest on more points. It only changes the result in that case.
    pub max_planes: usize,
    /// Fitting stops when the faces explain more than this fraction of the points. The paper
    /// uses 0.7 (2.3). Default 0.95: the property test (`tests/fit_cuboid.rs`) found boxes whose
    /// large oblique face explains 77 % and whose narrow frontal face (23 %) was then never
    /// fitted; without that face's plane to bound it, the large face's width came out 2.2 mm too
    /// wide (its edge points scatter across the missing face). The other guards (perpendicular,
    /// at least `min_face_fraction`, adjacent) keep spurious planes out.
    pub coverage_stop_fraction: f32,
    /// Largest deviation from perpendicular between faces, radians. Default 15 deg: PCA normals
    /// of real faces are within 1 deg of the truth at 0.5 mm noise, and bulging cartons bend a
    /// face by about 5 deg; two tangent planes of a cylinder 90 deg apart in angle still pass,
    /// but their strips explain few points, so the cylinder wins there (`model_select`).
    pub perpendicular_tolerance_rad: f32,
    /// Largest angle between a sampled point's known normal and a candidate plane's normal for
    /// the sample to give a plane, radians. Default 30 deg, as for the sphere's samples (five
    /// times the 90th-percentile normal error of the simulated captures, see `SphereParams`).
    pub sample_normal_tolerance_rad: f32,
    /// Depth of a one-face ("thin") cuboid, metres. Default 5 mm (paper 2.3).
    pub thin_depth_m: f32,
    /// Smallest fraction of the points a second or third face must explain. Default 0.05: such a
    /// face changes the inlier fraction (the model score) little, while a stray plane through a
    /// few noise points would wreck the depth extent.
    pub min_face_fraction: f32,
    /// Smallest number of inliers of any face. Default 12: three voxels by four at 2 mm, the
    /// smallest patch whose PCA normal is stable at 0.5 mm noise.
    pub min_face_points: usize,
    /// Planes failing the adjacency test that are set aside (their points removed) before the
    /// search for faces stops. Default 2: a leaked strip of table is perpendicular to the box's
    /// front face and can hold more points than the top face; stopping at it lost the top face
    /// and the box's orientation with it (4 mm of width, `tests/fit_robustness.rs`).
    pub max_rejected_planes: usize,
    /// Tolerance of the adjacency test, metres. Default 3 mm: the inlier threshold (1 mm) plus a
    /// 2 mm voxel, the farthest a point of one face's edge may stick out of the other's plane.
    pub adjacency_tolerance_m: f32,
    /// Largest fraction of a face's inliers allowed in front of another face's plane (beyond the
    /// tolerance). Default 0.1, for noise and flying pixels at the shared edge.
    pub max_front_fraction: f32,
    /// Face inliers whose known normal is further than this from the face's normal do not count
    /// for the extents, radians. Default 60 deg, as the cylinder's `length_normal_tolerance_rad`:
    /// normals blended across the box's own edges stay within 45 deg, a table strip lying in a
    /// face's plane along its edge (which would stretch the face along the edge) is 90 deg off.
    pub extent_normal_tolerance_rad: f32,
    /// Largest gap along an axis within a face's extent, metres. Default 8 mm (four 2 mm voxels),
    /// as the cylinder's `max_axis_gap_m`: a face is continuous, while a few stray points in its
    /// plane far away (scattered outliers) otherwise stretched an extent by 50 mm
    /// (`tests/fit_robustness.rs`).
    pub max_extent_gap_m: f32,
    /// Stretches of an extent with fewer points than this fraction of the typical density do not
    /// count ([`dense_run`]). Default 0 (off): a face cut diagonally by the crop box tapers
    /// towards one end of its width, and trimming at 25 % of the typical density cut the 91 mm
    /// face of Table 1 object 01 to 76-84 mm in 6 % of the frames (`tests/fit_table1.rs`). A
    /// strip of table in the face's plane is left out by its normals
    /// (`extent_normal_tolerance_rad`) and far strays by `max_extent_gap_m` instead. (The
    /// cylinder uses 0.4 against the contact band of a lying can, whose normals are radial.)
    pub min_extent_density_fraction: f32,
    /// Added to each end of every extent measured from points, metres. Default 0: the extreme
    /// voxel centroids lie about half a voxel inside a face's edge, but the noise scatters them
    /// outwards about as much; on the simulated Table 1 boxes (`tests/fit_table1.rs`) the face
    /// widths come out +0.04 to +0.25 mm on average with no padding.
    pub edge_padding_m: f32,
}

impl Default for CuboidParams {
    fn default() -> Self {
        Self {
            max_planes: 3,
            coverage_stop_fraction: 0.95,
            perpendicular_tolerance_rad: 15f32.to_radians(),
            sample_normal_tolerance_rad: 30f32.to_radians(),
            thin_depth_m: 0.005,
            min_face_fraction: 0.05,
            min_face_points: 12,
            max_rejected_planes: 2,
            adjacency_tolerance_m: 0.003,
            max_front_fraction: 0.1,
            extent_normal_tolerance_rad: 60f32.to_radians(),
            max_extent_gap_m: 0.008,
            min_extent_density_fraction: 0.0,
            edge_padding_m: 0.0,
        }
    }
}

/// A fitted cuboid and the faces it was built from.
#[derive(Clone, Debug, PartialEq)]
pub struct CuboidFit {
    /// The box.
    pub cuboid: Cuboid,
    /// The fitted face planes, normals towards the camera, in fitting order.
    pub faces: Vec<Plane>,
    /// Inliers per face.
    pub face_inliers: Vec<usize>,
}

/// Fraction of `points` lying in front of `plane` (on its normal's side, the camera side)
/// by more than `tolerance_m`.
fn front_fraction(plane: &Plane, data: &PointSet<'_>, points: &[usize], tolerance_m: f32) -> f32 {
    if points.is_empty() {
        return 0.0;
    }
    let front = points.iter().filter(|&&i| plane.signed_distance_m(data.point(i)) > tolerance_m).count();
    front as f32 / points.len() as f32
}

/// The plane with its normal turned towards the camera (origin) as seen from `centroid`.
fn facing_camera(plane: Plane, centroid: Vec3) -> Plane {
    if plane.normal.get().dot(centroid) > 0.0 {
        Plane { normal: plane.normal.flipped(), offset_m: -plane.offset_m }
    } else {
        plane
    }
}

/// A fitted face: its plane (normal towards the camera), inliers and their centroid.
#[derive(Clone, Debug)]
struct Face {
    plane: Plane,
    inliers: Vec<usize>,
    centroid: Vec3,
}

/// Fits the cuboid (module docs). `None` when no plane with `min_face_points` inliers exists.
pub fn fit_cuboid(
    data: &PointSet<'_>,
    params: &CuboidParams,
    ransac: &RansacParams,
    rng: &mut SeededRng,
) -> Option<CuboidFit> {
    let n = data.len();
    let mut remaining: Vec<usize> = (0..n).collect();
    let mut with_normals: Vec<usize> = Vec::with_capacity(n);
    let mut taken = vec![false; n];
    let mut faces: Vec<Face> = Vec::new();
    let mut covered = 0usize;
    let min_later = params.min_face_points.max((params.min_face_fraction * n as f32).ceil() as usize);
    let mut rejected = 0usize;
    while faces.len() < params.max_planes.max(1) {
        if remaining.len() < 3 {
            break;
        }
        with_normals.clear();
        with_normals.extend(remaining.iter().copied().filter(|&i| data.normal(i).is_some()));
        // Point-normal samples when at least half the points have normals (`fit_plane` docs).
        let (sample, pool) = if !with_normals.is_empty() && 2 * with_normals.len() >= remaining.len() {
            (PlaneSample::PointNormal, &with_normals)
        } else {
            (PlaneSample::ThreePoints, &remaining)
        };
        let estimator = PlaneEstimator::new(
            sample,
            [faces.first().map(|f| f.plane.normal), faces.get(1).map(|f| f.plane.normal)],
            params.perpendicular_tolerance_rad,
            Some(params.sample_normal_tolerance_rad),
        );
        let needed = if faces.is_empty() { params.min_face_points.max(3) } else { min_later };
        let mut outcome = run_with_params(&estimator, data, pool, &remaining, ransac, rng);
        // A later face seen at a grazing angle: the depth steps can tilt its point normals all
        // the same way, so that no point-normal plane gathers the face, and the best "plane" is
        // one through the camera along an image row (a 136 x 59 mm face seen 80 deg from its
        // normal, `tests/fit_cuboid.rs`). Three-point samples do not rest on the normals.
        if !faces.is_empty()
            && sample == PlaneSample::PointNormal
            && outcome.as_ref().is_none_or(|o| o.inlier_indices.len() < needed)
        {
            let three_points = estimator.with_sample(PlaneSample::ThreePoints);
            outcome = run_with_params(&three_points, data, &remaining, &remaining, ransac, rng);
        }
        let Some(outcome) = outcome else { break };
        let inliers = outcome.inlier_indices;
        if inliers.len() < needed {
            break;
        }
        let Some((mean, cov)) = covariance_of(inliers.iter().map(|&i| data.point(i))) else { break };
        let eig = symmetric_eigen3(cov);
        // A face needs points spread in two directions (collinear points give no plane).
        if !spread_in_two_directions(&eig.values) {
            break;
        }
        let centroid = mean.as_vec3();
        let plane = facing_camera(outcome.model, centroid);
        let adjacent = faces.iter().all(|other| {
            front_fraction(&other.plane, data, &inliers, params.adjacency_tolerance_m) <= params.max_front_fraction
                && front_fraction(&plane, data, &other.inliers, params.adjacency_tolerance_m)
                    <= params.max_front_fraction
        });
        for &i in &inliers {
            taken[i] = true;
        }
        remaining.retain(|&i| !taken[i]);
        if !adjacent {
            // Not a face of this box (a table in front of it): set aside, look further.
            rejected += 1;
            if rejected > params.max_rejected_planes {
                break;
            }
            continue;
        }
        covered += inliers.len();
        faces.push(Face { plane, inliers, centroid });
        if covered as f32 > params.coverage_stop_fraction * n as f32 {
            break;
        }
    }
    let first = faces.first()?;
    let first_normal = first.plane.normal;
    let axes = match faces.len() {
        1 => one_face_axes(data, first, params)?,
        2 => two_face_axes(first_normal, faces[1].plane.normal)?,
        _ => three_face_axes(first_normal, faces[1].plane.normal, faces[2].plane.normal)?,
    };
    let cuboid = assemble(data, &faces, axes, params)?;
    Some(CuboidFit {
        cuboid,
        faces: faces.iter().map(|f| f.plane).collect(),
        face_inliers: faces.iter().map(|f| f.inliers.len()).collect(),
    })
}

/// Three orthonormal directions: `[in-plane 1, in-plane 2, first face normal]` (order of the
/// in-plane ones settled later by extent).
type Axes = [Vec3; 3];

fn one_face_axes(data: &PointSet<'_>, face: &Face, params: &CuboidParams) -> Option<Axes> {
    let nrm = face.plane.normal.get();
    // The face's own points: inliers whose known normal agrees with the face's (as for the
    // extents), so that a strip of table in the plane does not turn the axes (a 1 deg turn
    // widens a 141 mm tall face by 2.5 mm).
    let min_cos = params.extent_normal_tolerance_rad.cos();
    let own: Vec<Vec3> = collect_reserved(
        face.inliers
            .iter()
            .filter(|&&i| data.normal(i).is_none_or(|n| n.dot(nrm).abs() >= min_cos))
            .map(|&i| data.point(i)),
    );
    let (_, cov) = covariance_of(own.iter().copied())?;
    let eig = symmetric_eigen3(cov);
    // In-plane basis from PCA (the largest principal component), made exactly perpendicular to
    // the fitted normal.
    let major = eig.vectors[2].as_vec3();
    let u = (major - nrm * major.dot(nrm)).try_normalize().unwrap_or_else(|| nrm.any_orthonormal_vector());
    let v = nrm.cross(u);
    let projected: Vec<Vec2> = own.iter().map(|p| Vec2::new(p.dot(u), p.dot(v))).collect();
    let angle = min_area_rectangle_angle(&projected);
    let (s, c) = angle.sin_cos();
    Some([u * c + v * s, v * c - u * s, nrm])
}

fn two_face_axes(n1: UnitVec3, n2: UnitVec3) -> Option<Axes> {
    let (a, b) = (n1.get(), n2.get());
    let line = a.cross(b).try_normalize()?;
    let bisector = (a + b).try_normalize()?;
    let half_diff = (a - b).try_normalize()?;
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let n1p = (bisector + half_diff) * s;
    let n2p = (bisector - half_diff) * s;
    Some([line, n2p, n1p])
}

fn three_face_axes(n1: UnitVec3, n2: UnitVec3, n3: UnitVec3) -> Option<Axes> {
    let mut m = DMat3::from_cols(n1.as_dvec(), n2.as_dvec(), n3.as_dvec());
    let flipped = m.determinant() < 0.0;
    if flipped {
        m.z_axis = -m.z_axis;
    }
    // R = M (M^T M)^(-1/2).
    let eig = symmetric_eigen3(m.transpose() * m);
    if !eig.values.iter().all(|v| v.is_finite() && *v > 1e-9) {
        return None;
    }
    let v = DMat3::from_cols(eig.vectors[0], eig.vectors[1], eig.vectors[2]);
    let inv_sqrt = DMat3::from_diagonal(DVec3::from_array(eig.values.map(|x| 1.0 / x.sqrt())));
    let r = m * (v * inv_sqrt * v.transpose());
    let mut cols = [r.x_axis, r.y_axis, r.z_axis];
    if flipped {
        cols[2] = -cols[2];
    }
    let [c1, c2, c3] = cols.map(|c| c.as_vec3().normalize_or_zero());
    if c1 == Vec3::ZERO || c2 == Vec3::ZERO || c3 == Vec3::ZERO {
        return None;
    }
    Some([c2, c3, c1])
}

/// Angle (radians, in `[0, pi/2)`) of one side of the minimum-area rectangle around `points`.
fn min_area_rectangle_angle(points: &[Vec2]) -> f32 {
    let hull = convex_hull(points);
    if hull.len() < 3 {
        return 0.0;
    }
    let mut best = (f32::INFINITY, 0.0f32);
    for k in 0..hull.len() {
        let edge = hull[(k + 1) % hull.len()] - hull[k];
        let Some(e) = edge.try_normalize() else { continue };
        let perp = Vec2::new(-e.y, e.x);
        let (mut lo_e, mut hi_e, mut lo_p, mut hi_p) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
        for q in &hull {
            let (a, b) = (q.dot(e), q.dot(perp));
            lo_e = lo_e.min(a);
            hi_e = hi_e.max(a);
            lo_p = lo_p.min(b);
            hi_p = hi_p.max(b);
        }
        let area = (hi_e - lo_e) * (hi_p - lo_p);
        if area < best.0 {
            best = (area, e.y.atan2(e.x).rem_euclid(std::f32::consts::FRAC_PI_2));
        }
    }
    best.1
}

fn cross2(o: Vec2, a: Vec2, b: Vec2) -> f32 {
    (a - o).perp_dot(b - o)
}

/// Convex hull (Andrew's monotone chain) of the points, counter-clockwise, after discarding
/// the points strictly inside the octagon of the extreme points in 8 directions (Akl &
/// Toussaint 1978), which leaves a few percent of a dense face.
fn convex_hull(points: &[Vec2]) -> Vec<Vec2> {
    if points.len() < 3 {
        return points.to_vec();
    }
    let dirs = [
        Vec2::new(1.0, 0.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(0.0, 1.0),
        Vec2::new(-1.0, 1.0),
        Vec2::new(-1.0, 0.0),
        Vec2::new(-1.0, -1.0),
        Vec2::new(0.0, -1.0),
        Vec2::new(1.0, -1.0),
    ];
    let mut extreme = [points[0]; 8];
    for p in points {
        for (k, d) in dirs.iter().enumerate() {
            if p.dot(*d) > extreme[k].dot(*d) {
                extreme[k] = *p;
            }
        }
    }
    let strictly_inside = |p: Vec2| {
        (0..8).all(|k| {
            let (a, b) = (extreme[k], extreme[(k + 1) % 8]);
            a == b || cross2(a, b, p) > 0.0
        })
    };
    let mut pts: Vec<Vec2> = points.iter().copied().filter(|p| !strictly_inside(*p)).collect();
    pts.extend(extreme);
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let chain = |iter: &mut dyn Iterator<Item = Vec2>| {
        let mut out: Vec<Vec2> = Vec::new();
        for p in iter {
            while out.len() >= 2 && cross2(out[out.len() - 2], out[out.len() - 1], p) <= 0.0 {
                out.pop();
            }
            out.push(p);
        }
        out.pop();
        out
    };
    let mut hull = chain(&mut pts.iter().copied());
    hull.extend(chain(&mut pts.iter().rev().copied()));
    hull
}

/// Cosine above which a face's normal is taken to be along a box axis (the faces are within
/// `perpendicular_tolerance_rad` <= 25 deg of the orthonormalised axes).
const FACE_ON_AXIS_COS: f32 = 0.9;

/// The interval `(lo, hi)` the box occupies along `axis`, metres.
///
/// When a fitted face is normal to `axis`, its side of the interval is the face's plane (the
/// mean of its inliers along `axis`): the extreme points of the *other* faces there scatter
/// across it with the noise and would push it out by 1-2 mm, which at a 1 mm inlier threshold
/// loses most of the face's inliers. The far side is the extent of the other faces (those
/// parallel to `axis`), or `thin_depth_m` when there are none. Without such a face both sides
/// come from the extent of all faces.
fn axis_interval(data: &PointSet<'_>, faces: &[Face], axis: Vec3, params: &CuboidParams) -> (f32, f32) {
    let owner = faces.iter().position(|f| f.plane.normal.get().dot(axis).abs() > FACE_ON_AXIS_COS);
    let min_cos = params.extent_normal_tolerance_rad.cos();
    // Reserved for every inlier of the faces that are not the owner (the pushes never reallocate).
    let most = faces.iter().enumerate().filter(|&(k, _)| Some(k) != owner).map(|(_, f)| f.inliers.len()).sum();
    let mut ts: Vec<f32> = Vec::with_capacity(most);
    for (k, face) in faces.iter().enumerate() {
        if Some(k) == owner {
            continue;
        }
        let face_normal = face.plane.normal.get();
        for &i in &face.inliers {
            // A known normal far from the face's is not the face (a table strip along its edge).
            if data.normal(i).is_some_and(|n| n.dot(face_normal).abs() < min_cos) {
                continue;
            }
            ts.push(data.point(i).dot(axis));
        }
    }
    // The densest run without gaps over `max_extent_gap_m` or thin stretches: stray points that
    // happen to lie in a face's plane far from the face are not the box.
    let (lo, hi) = dense_run(&ts, params.max_extent_gap_m, params.min_extent_density_fraction)
        .unwrap_or((f32::INFINITY, f32::NEG_INFINITY));
    let (lo, hi) = (lo - params.edge_padding_m, hi + params.edge_padding_m);
    let Some(k) = owner else { return (lo, hi) };
    let face = &faces[k];
    let face_t = face.centroid.dot(axis);
    // The outward normal points at the camera; the box lies on the other side of the face.
    let outward = face.plane.normal.get().dot(axis);
    let far = if !(lo.is_finite() && hi.is_finite()) {
        face_t - outward.signum() * params.thin_depth_m
    } else if outward > 0.0 {
        lo.min(face_t - MIN_EDGE_M)
    } else {
        hi.max(face_t + MIN_EDGE_M)
    };
    (face_t.min(far), face_t.max(far))
}

/// Orders the axes, measures the extents and builds the box.
fn assemble(data: &PointSet<'_>, faces: &[Face], axes: Axes, params: &CuboidParams) -> Option<Cuboid> {
    let extent = |axis: Vec3| axis_interval(data, faces, axis, params);
    let mut e0 = extent(axes[0]);
    let mut e1 = extent(axes[1]);
    let (mut a0, mut a1) = (axes[0], axes[1]);
    if e1.1 - e1.0 > e0.1 - e0.0 {
        std::mem::swap(&mut a0, &mut a1);
        std::mem::swap(&mut e0, &mut e1);
    }
    let a2 = axes[2];
    if a0.cross(a1).dot(a2) < 0.0 {
        a1 = -a1;
        e1 = (-e1.1, -e1.0);
    }
    let e2 = extent(a2);
    let mid = |e: (f32, f32)| 0.5 * (e.0 + e.1);
    let len = |e: (f32, f32)| (e.1 - e.0).max(MIN_EDGE_M);
    let center_m = a0 * mid(e0) + a1 * mid(e1) + a2 * mid(e2);
    let cuboid = Cuboid {
        center_m,
        axes: [UnitVec3::new(a0)?, UnitVec3::new(a1)?, UnitVec3::new(a2)?],
        dims_m: [len(e0), len(e1), len(e2)],
    };
    (cuboid.center_m.is_finite() && cuboid.dims_m.iter().all(|d| d.is_finite())).then_some(cuboid)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Visible faces of an axis-aligned box sampled on a 2 mm grid (camera at the origin),
    /// with outward normals.
    fn visible_box(c: Vec3, dims: Vec3, rot: glam::Quat, step: f32) -> (Vec<Vec3>, Vec<Vec3>) {
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        let h = dims * 0.5;
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let mut n_local = Vec3::ZERO;
                n_local[axis] = sign;
                let n = rot * n_local;
                let face_c = c + n * h[axis];
                if n.dot(-face_c) <= 0.0 {
                    continue;
                }
                let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
                let (nj, nk) = ((dims[j] / step) as i32, (dims[k] / step) as i32);
                for a in 0..=nj {
                    for b in 0..=nk {
                        let mut l = n_local * h[axis];
                        l[j] = -h[j] + a as f32 * dims[j] / nj as f32;
                        l[k] = -h[k] + b as f32 * dims[k] / nk as f32;
                        pts.push(c + rot * l);
                        nrm.push(n);
                    }
                }
            }
        }
        (pts, nrm)
    }

    fn fit(pts: &[Vec3], nrm: &[Vec3]) -> CuboidFit {
        let data = PointSet::new(pts, nrm).unwrap();
        let params = CuboidParams { edge_padding_m: 0.0, ..CuboidParams::default() };
        fit_cuboid(&data, &params, &RansacParams::default(), &mut SeededRng::new(1)).unwrap()
    }

    fn sorted(d: [f32; 3]) -> [f32; 3] {
        let mut d = d;
        d.sort_by(f32::total_cmp);
        d
    }

    #[test]
    fn corner_view_recovers_all_three_edges() {
        let rot = glam::Quat::from_euler(glam::EulerRot::YXZ, 0.6, -0.5, 0.1);
        let (pts, nrm) = visible_box(Vec3::new(0.0, 0.0, 0.25), Vec3::new(0.052, 0.091, 0.143), rot, 0.002);
        let f = fit(&pts, &nrm);
        let d = sorted(f.cuboid.dims_m);
        for (got, want) in d.iter().zip([0.052, 0.091, 0.143]) {
            assert!((got - want).abs() < 0.0015, "dims {d:?}");
        }
        assert!(f.faces.len() >= 2);
        let a = f.cuboid.axes.map(|x| x.get());
        assert!(a[0].dot(a[1]).abs() < 1e-4 && a[0].cross(a[1]).dot(a[2]) > 0.999);
        assert!((f.cuboid.center_m - Vec3::new(0.0, 0.0, 0.25)).length() < 0.002);
    }

    #[test]
    fn a_square_face_seen_alone_is_not_inflated() {
        // A 55 x 55 face rotated 30 deg in its plane, seen frontally: PCA axes would be arbitrary.
        let rot = glam::Quat::from_rotation_z(30f32.to_radians());
        let (pts, nrm) = visible_box(Vec3::new(0.0, 0.0, 0.25), Vec3::new(0.055, 0.055, 0.095), rot, 0.002);
        let f = fit(&pts, &nrm);
        assert_eq!(f.faces.len(), 1);
        let d = f.cuboid.dims_m;
        assert!((d[0] - 0.055).abs() < 0.001 && (d[1] - 0.055).abs() < 0.001, "dims {d:?}");
        assert!((d[2] - 0.005).abs() < 1e-6);
        // The thin box lies behind the face.
        assert!(f.cuboid.center_m.z > 0.25 - 0.095 / 2.0);
    }

    #[test]
    fn a_table_strip_in_front_is_not_a_face() {
        let (mut pts, mut nrm) = visible_box(Vec3::new(0.0, 0.0, 0.25), Vec3::new(0.091, 0.143, 0.052), glam::Quat::IDENTITY, 0.002);
        // A floor strip (normal -y, camera above) in front of the front face, 30 mm deep.
        for a in 0..45 {
            for b in 0..15 {
                pts.push(Vec3::new(-0.045 + a as f32 * 0.002, 0.0715, 0.224 - 0.002 * b as f32));
                nrm.push(-Vec3::Y);
            }
        }
        let f = fit(&pts, &nrm);
        assert_eq!(f.faces.len(), 1, "faces {:?}", f.face_inliers);
        let d = sorted(f.cuboid.dims_m);
        assert!((d[1] - 0.091).abs() < 0.0015 && (d[2] - 0.143).abs() < 0.0015, "dims {d:?}");
    }

    #[test]
    fn hull_and_rectangle() {
        let pts: Vec<Vec2> = (0..200).map(|i| Vec2::new((i % 20) as f32, (i / 20) as f32)).collect();
        let hull = convex_hull(&pts);
        assert_eq!(hull.len(), 4, "{hull:?}");
        let r = glam::Mat2::from_angle(0.4);
        let rotated: Vec<Vec2> = pts.iter().map(|p| r * *p).collect();
        let a = min_area_rectangle_angle(&rotated);
        assert!((a - 0.4).abs() < 1e-4, "angle {a}");
        assert!(convex_hull(&[Vec2::ZERO, Vec2::X]).len() == 2);
    }
}
