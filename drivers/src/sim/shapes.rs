//! The primitives scene parts are made of, and their ray casts.
//!
//! Balls and boxes use parry3d's own analytic ray casts (`Ball`, `Cuboid`). parry3d 0.31 casts
//! rays on a `Cylinder` or a `RoundShape` with its generic GJK support-map routine, which
//! measured 2.6 us (cylinder) and 1.0 us (rounded box) per ray on this machine (release build):
//! far too slow for a 424 x 240 frame in 11 ms. So cylinders are [`AnalyticCylinder`] (the
//! quadratic of the lateral surface intersected with the slab between the caps) and the
//! wallet's rounded slab is [`RoundedSlab`] (the exact Minkowski sum of a rectangle and a ball,
//! as the union of a box and four parry3d capsules, which parry3d casts analytically). Both
//! implement parry3d's `RayCast` and are checked against parry3d's `Cylinder` and
//! `RoundShape<Cuboid>` in the tests.
//!
//! Every shape here is convex and described in its own local frame (metres).

use glam::Vec3;
use parry3d::query::{Ray, RayCast, RayIntersection};
use parry3d::shape::{Ball, Capsule, Cuboid, FeatureId, SharedShape};

use dorsal_core::geometry::UnitVec3;

/// Below this magnitude a ray direction component counts as zero (ray parallel to a face or
/// the cylinder axis); far below any direction the camera produces (components are >= 1e-3).
const PARALLEL_EPS: f32 = 1e-9;

/// A box-face normal with |x| above this is one of the core's flat faces (normals of box faces
/// are axis vectors, so any threshold in (0, 1) separates them).
const FLAT_FACE_NORMAL_MIN: f32 = 0.5;

/// Half thickness of the inner box of the parry3d stand-in for a [`RoundedSlab`], metres.
const SLAB_CORE_HALF_THICKNESS_M: f32 = 1e-4;

/// A finite solid cylinder along the local **y** axis (parry3d's convention), centred on the
/// origin: `x^2 + z^2 <= r^2`, `|y| <= h`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalyticCylinder {
    /// Half the length along y, metres.
    pub half_height_m: f32,
    /// Radius, metres.
    pub radius_m: f32,
}

impl AnalyticCylinder {
    /// The parameter interval `[t_in, t_out]` where the line `o + t d` is inside the cylinder.
    fn interval(&self, ray: &Ray) -> Option<(f32, f32, bool)> {
        let (o, d) = (ray.origin, ray.dir);
        // Lateral surface: (ox + t dx)^2 + (oz + t dz)^2 = r^2.
        let a = d.x * d.x + d.z * d.z;
        let c = o.x * o.x + o.z * o.z - self.radius_m * self.radius_m;
        let (lat_lo, lat_hi) = if a <= PARALLEL_EPS {
            if c > 0.0 {
                return None;
            }
            (f32::NEG_INFINITY, f32::INFINITY)
        } else {
            let b = o.x * d.x + o.z * d.z;
            let disc = b * b - a * c;
            if disc < 0.0 {
                return None;
            }
            let s = disc.sqrt();
            ((-b - s) / a, (-b + s) / a)
        };
        // Slab between the caps.
        let h = self.half_height_m;
        let (cap_lo, cap_hi) = if d.y.abs() <= PARALLEL_EPS {
            if o.y.abs() > h {
                return None;
            }
            (f32::NEG_INFINITY, f32::INFINITY)
        } else {
            let t1 = (-h - o.y) / d.y;
            let t2 = (h - o.y) / d.y;
            (t1.min(t2), t1.max(t2))
        };
        let lo = lat_lo.max(cap_lo);
        let hi = lat_hi.min(cap_hi);
        (lo <= hi).then_some((lo, hi, lat_lo >= cap_lo))
    }
}

impl RayCast for AnalyticCylinder {
    fn cast_local_ray_and_get_normal(&self, ray: &Ray, max_time_of_impact: f32, solid: bool) -> Option<RayIntersection> {
        let (lo, hi, lateral_entry) = self.interval(ray)?;
        if hi < 0.0 {
            return None;
        }
        let (t, lateral) = if lo >= 0.0 {
            (lo, lateral_entry)
        } else if solid {
            return (0.0 <= max_time_of_impact).then(|| RayIntersection::new(0.0, Vec3::ZERO, FeatureId::Unknown));
        } else {
            // Inside: the exit. The exit is lateral when the lateral interval ends first.
            let p = ray.point_at(hi);
            (hi, (p.y.abs() - self.half_height_m).abs() > (p.x.hypot(p.z) - self.radius_m).abs())
        };
        if t > max_time_of_impact {
            return None;
        }
        let p = ray.point_at(t);
        let normal = if lateral {
            Vec3::new(p.x, 0.0, p.z).normalize_or_zero()
        } else {
            Vec3::new(0.0, p.y.signum(), 0.0)
        };
        Some(RayIntersection::new(t, normal, FeatureId::Unknown))
    }
}

/// A slab with fully rounded edges: every point within `radius_m` of the rectangle
/// `x = 0, |y| <= half_y_m, |z| <= half_z_m` (the Minkowski sum of that rectangle and a ball).
/// Its thickness along x is `2 radius_m`, its extents along y and z are
/// `2 (half_y_m + radius_m)` and `2 (half_z_m + radius_m)`. Equal to parry3d's
/// `RoundShape { inner_shape: Cuboid::new((0, half_y, half_z)), border_radius: radius }`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoundedSlab {
    /// Half of the inner rectangle along y, metres.
    pub half_y_m: f32,
    /// Half of the inner rectangle along z, metres.
    pub half_z_m: f32,
    /// Rounding radius = half the thickness, metres.
    pub radius_m: f32,
}

impl RoundedSlab {
    /// The box core and the four edge capsules whose union is the slab.
    fn pieces(&self) -> (Cuboid, [Capsule; 4]) {
        let (y, z, r) = (self.half_y_m, self.half_z_m, self.radius_m);
        let core = Cuboid::new(Vec3::new(r, y, z));
        let caps = [
            Capsule::new(Vec3::new(0.0, y, -z), Vec3::new(0.0, y, z), r),
            Capsule::new(Vec3::new(0.0, -y, -z), Vec3::new(0.0, -y, z), r),
            Capsule::new(Vec3::new(0.0, -y, z), Vec3::new(0.0, y, z), r),
            Capsule::new(Vec3::new(0.0, -y, -z), Vec3::new(0.0, y, -z), r),
        ];
        (core, caps)
    }

    /// True when `p` is inside (or on) the slab.
    fn contains(&self, p: Vec3) -> bool {
        let q = Vec3::new(p.x.abs(), (p.y.abs() - self.half_y_m).max(0.0), (p.z.abs() - self.half_z_m).max(0.0));
        q.length_squared() <= self.radius_m * self.radius_m
    }
}

impl RayCast for RoundedSlab {
    fn cast_local_ray_and_get_normal(&self, ray: &Ray, max_time_of_impact: f32, solid: bool) -> Option<RayIntersection> {
        if self.contains(ray.origin) {
            if solid {
                return Some(RayIntersection::new(0.0, Vec3::ZERO, FeatureId::Unknown));
            }
            // The exit of a convex body: cast back from a point beyond it.
            let t_far = exit_search_distance(self.half_y_m.max(self.half_z_m) + self.radius_m, ray.dir);
            let back = Ray::new(ray.point_at(t_far), -ray.dir);
            let hit = self.cast_local_ray_and_get_normal(&back, t_far, true)?;
            let t = t_far - hit.time_of_impact;
            return (t <= max_time_of_impact).then(|| RayIntersection::new(t, -hit.normal, FeatureId::Unknown));
        }
        // The bounding box first: most rays of the slab's pixel rectangle miss it.
        let bounds = Cuboid::new(Vec3::new(self.radius_m, self.half_y_m + self.radius_m, self.half_z_m + self.radius_m));
        bounds.cast_local_ray(ray, max_time_of_impact, true)?;
        let (core, caps) = self.pieces();
        // A hit on one of the core's two flat faces (x = +-r) is the entry: the slab lies
        // within |x| <= r, so the ray was outside it until then. Any other entry is on an edge
        // capsule (the core's other faces are inside the capsules).
        if let Some(hit) = core.cast_local_ray_and_get_normal(ray, max_time_of_impact, true)
            && hit.normal.x.abs() > FLAT_FACE_NORMAL_MIN
        {
            return Some(hit);
        }
        let mut best: Option<RayIntersection> = None;
        for cap in &caps {
            let limit = best.map_or(max_time_of_impact, |b| b.time_of_impact);
            if let Some(hit) = cap.cast_local_ray_and_get_normal(ray, limit, true) {
                best = Some(hit);
            }
        }
        best
    }
}

/// A ray parameter certainly beyond a convex body of bounding radius `radius_m` around the
/// local origin, for a ray whose origin is inside it.
fn exit_search_distance(radius_m: f32, dir: Vec3) -> f32 {
    // Twice the diameter, in units of the (unnormalised) direction.
    4.0 * radius_m / dir.length().max(PARALLEL_EPS)
}

/// The geometry of one scene part, in the part's local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PartShape {
    /// A ball centred on the origin.
    Ball(Ball),
    /// A box centred on the origin, edges along the local axes.
    Cuboid(Cuboid),
    /// A cylinder along local y.
    Cylinder(AnalyticCylinder),
    /// A slab with fully rounded edges, thickness along local x.
    RoundedSlab(RoundedSlab),
}

impl PartShape {
    /// A ball of `radius_m`.
    pub fn ball(radius_m: f32) -> Self {
        Self::Ball(Ball::new(radius_m))
    }

    /// A box with the given full edge lengths, metres.
    pub fn cuboid(dims_m: Vec3) -> Self {
        Self::Cuboid(Cuboid::new(dims_m * 0.5))
    }

    /// A cylinder of `radius_m` and full `length_m` along local y.
    pub fn cylinder(radius_m: f32, length_m: f32) -> Self {
        Self::Cylinder(AnalyticCylinder { half_height_m: 0.5 * length_m, radius_m })
    }

    /// The first time of impact of `ray` (local frame) with the surface, entering from outside
    /// (or leaving, when the origin is inside), if not later than `max_t`.
    pub fn cast_local(&self, ray: &Ray, max_t: f32) -> Option<f32> {
        match self {
            Self::Ball(s) => s.cast_local_ray(ray, max_t, false),
            Self::Cuboid(s) => s.cast_local_ray(ray, max_t, false),
            Self::Cylinder(s) => s.cast_local_ray(ray, max_t, false),
            Self::RoundedSlab(s) => s.cast_local_ray(ray, max_t, false),
        }
    }

    /// The time at which `ray` leaves the body after entering it at `t_in` (convex bodies).
    pub fn exit_after(&self, ray: &Ray, t_in: f32) -> Option<f32> {
        let t_far = t_in + exit_search_distance(self.bounding_radius_m(), ray.dir);
        let back = Ray::new(ray.point_at(t_far), -ray.dir);
        let t_back = self.cast_local(&back, t_far - t_in)?;
        Some(t_far - t_back)
    }

    /// Half extents of the local axis-aligned bounding box, metres.
    pub fn half_extents_m(&self) -> Vec3 {
        match self {
            Self::Ball(s) => Vec3::splat(s.radius),
            Self::Cuboid(s) => s.half_extents,
            Self::Cylinder(s) => Vec3::new(s.radius_m, s.half_height_m, s.radius_m),
            Self::RoundedSlab(s) => Vec3::new(s.radius_m, s.half_y_m + s.radius_m, s.half_z_m + s.radius_m),
        }
    }

    /// Radius of a ball around the local origin that holds the shape, metres.
    pub fn bounding_radius_m(&self) -> f32 {
        match self {
            Self::Ball(s) => s.radius,
            _ => self.half_extents_m().length(),
        }
    }

    /// The equivalent parry3d shape (for distance and overlap queries; rendering does not use
    /// it).
    pub fn to_shared_shape(&self) -> SharedShape {
        match self {
            Self::Ball(s) => SharedShape::ball(s.radius),
            Self::Cuboid(s) => SharedShape::cuboid(s.half_extents.x, s.half_extents.y, s.half_extents.z),
            Self::Cylinder(s) => SharedShape::cylinder(s.half_height_m, s.radius_m),
            // parry3d's GJK misbehaves on a zero-thickness inner box; a 0.1 mm one is within
            // 0.1 mm of the slab everywhere.
            Self::RoundedSlab(s) => SharedShape::round_cuboid(
                SLAB_CORE_HALF_THICKNESS_M,
                s.half_y_m,
                s.half_z_m,
                (s.radius_m - SLAB_CORE_HALF_THICKNESS_M).max(0.0),
            ),
        }
    }

    /// A short name for listings.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Ball(_) => "ball",
            Self::Cuboid(_) => "box",
            Self::Cylinder(_) => "cylinder",
            Self::RoundedSlab(_) => "rounded slab",
        }
    }
}

/// Keeps the part of a shape where `normal . p <= offset_m` (local frame): a part cut by a
/// plane, e.g. one half of a ball. A cast that enters the shape on the cut-away side is
/// continued to the far wall, so a transparent half over an opaque half shows the opaque
/// half's inner surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipPlane {
    /// Outward normal of the kept region's cutting plane (local frame).
    pub normal: UnitVec3,
    /// Plane offset along the normal, metres.
    pub offset_m: f32,
}

impl ClipPlane {
    /// True when the local point is on the kept side.
    pub fn keeps(&self, p: Vec3) -> bool {
        self.normal.get().dot(p) <= self.offset_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dorsal_core::rng::SeededRng;
    use parry3d::shape::{Cylinder, RoundShape};

    /// The smallest signed distance to a surface along a ray (sampled every 0.01 mm of t).
    fn closest_approach(ray: &Ray, sd: impl Fn(Vec3) -> f32) -> f32 {
        (0..100_000).map(|i| sd(ray.point_at(i as f32 * 1e-5))).fold(f32::MAX, f32::min)
    }

    fn cylinder_sd(p: Vec3) -> f32 {
        (p.x.hypot(p.z) - 0.0265).max(p.y.abs() - 0.066)
    }

    fn slab_sd(p: Vec3) -> f32 {
        Vec3::new(p.x, (p.y.abs() - 0.037).max(0.0), (p.z.abs() - 0.087).max(0.0)).length() - 0.013
    }

    /// parry3d's GJK ray cast is approximate: on this data about 10 % of its hits lie more
    /// than 0.5 mm (some over 5 mm) off the true surface and a few rays that miss by 12 mm are
    /// reported as hits, so it is only a sanity check here; exactness is checked against the
    /// closed-form signed distance.
    fn assert_parry_mostly_agrees(hits: usize, min_hits: usize, grazing: usize, offsets: &mut [f32]) {
        assert!(hits > min_hits && grazing * 20 < hits, "{hits} hits, {grazing} hit/miss disagreements");
        offsets.sort_by(f32::total_cmp);
        let median = offsets[offsets.len() / 2];
        let p80 = offsets[offsets.len() * 8 / 10];
        assert!(median < 1e-4 && p80 < 5e-4, "parry3d's hits off our surface: median {median}, 80 % {p80}");
    }

    fn random_ray(rng: &mut SeededRng, spread: f32) -> Ray {
        let mut r = |a: f64| rng.uniform_range(-a, a) as f32;
        let origin = Vec3::new(r(0.3), r(0.3), r(0.3)).normalize() * 0.4;
        let target = Vec3::new(r(spread as f64), r(spread as f64), r(spread as f64));
        Ray::new(origin, (target - origin) * 2.0)
    }

    #[test]
    fn analytic_cylinder_agrees_with_parry_gjk() {
        let ours = AnalyticCylinder { half_height_m: 0.066, radius_m: 0.0265 };
        let theirs = Cylinder::new(0.066, 0.0265);
        let mut rng = SeededRng::new(3);
        let (mut hits, mut grazing, mut offsets) = (0, 0, Vec::new());
        for _ in 0..4000 {
            let ray = random_ray(&mut rng, 0.08);
            let a = ours.cast_local_ray(&ray, f32::MAX, false);
            let b = theirs.cast_local_ray(&ray, f32::MAX, false);
            match (a, b) {
                (Some(a), Some(b)) => {
                    hits += 1;
                    // Ours lies on the surface; parry3d's GJK cast stops within its tolerance
                    // (measured up to ~2 mm off the surface on grazing rays).
                    assert!(cylinder_sd(ray.point_at(a)).abs() < 2e-6, "ours off the surface");
                    offsets.push(cylinder_sd(ray.point_at(b)).abs());
                }
                (None, None) => {}
                // Where the two disagree, ours is right: it hits exactly when the ray enters the
                // body (closest approach by sampling).
                (a, _) => {
                    let closest = closest_approach(&ray, cylinder_sd);
                    assert_eq!(a.is_some(), closest <= 0.0);
                    grazing += 1;
                }
            }
        }
        assert_parry_mostly_agrees(hits, 500, grazing, &mut offsets);
        // From inside, solid = false gives the exit.
        let inside = Ray::new(Vec3::ZERO, Vec3::X);
        assert!((ours.cast_local_ray(&inside, 1.0, false).unwrap() - 0.0265).abs() < 1e-6);
        assert_eq!(ours.cast_local_ray(&inside, 1.0, true), Some(0.0));
        // Along the axis, parallel to the lateral surface.
        let along = Ray::new(Vec3::new(0.01, 1.0, 0.0), -Vec3::Y);
        assert!((ours.cast_local_ray(&along, 2.0, false).unwrap() - 0.934).abs() < 1e-5);
    }

    #[test]
    fn rounded_slab_agrees_with_parry_round_cuboid() {
        let ours = RoundedSlab { half_y_m: 0.037, half_z_m: 0.087, radius_m: 0.013 };
        let theirs = RoundShape {
            inner_shape: Cuboid::new(Vec3::new(SLAB_CORE_HALF_THICKNESS_M, 0.037, 0.087)),
            border_radius: 0.013 - SLAB_CORE_HALF_THICKNESS_M,
        };
        let mut rng = SeededRng::new(4);
        let (mut hits, mut grazing, mut offsets) = (0, 0, Vec::new());
        for _ in 0..2000 {
            let ray = random_ray(&mut rng, 0.1);
            let a = ours.cast_local_ray(&ray, f32::MAX, false);
            let b = theirs.cast_local_ray(&ray, f32::MAX, false);
            match (a, b) {
                (Some(a), Some(b)) => {
                    hits += 1;
                    assert!(slab_sd(ray.point_at(a)).abs() < 2e-6, "ours off the surface");
                    offsets.push(slab_sd(ray.point_at(b)).abs());
                }
                (None, None) => {}
                (a, _) => {
                    let closest = closest_approach(&ray, slab_sd);
                    assert_eq!(a.is_some(), closest <= 0.0);
                    grazing += 1;
                }
            }
        }
        assert_parry_mostly_agrees(hits, 300, grazing, &mut offsets);
        let inside = Ray::new(Vec3::ZERO, Vec3::X);
        assert!((ours.cast_local_ray(&inside, 1.0, false).unwrap() - 0.013).abs() < 1e-5);
    }

    #[test]
    fn exit_and_clip() {
        let ball = PartShape::ball(0.02);
        let ray = Ray::new(Vec3::new(0.0, 0.0, -1.0), Vec3::Z);
        let t_in = ball.cast_local(&ray, f32::MAX).unwrap();
        assert!((t_in - 0.98).abs() < 1e-5);
        assert!((ball.exit_after(&ray, t_in).unwrap() - 1.02).abs() < 1e-5);
        let clip = ClipPlane { normal: UnitVec3::Z.flipped(), offset_m: 0.0 };
        assert!(clip.keeps(Vec3::new(0.0, 0.0, 0.01)) && !clip.keeps(Vec3::new(0.0, 0.0, -0.01)));
        for shape in [PartShape::cuboid(Vec3::new(0.1, 0.2, 0.3)), PartShape::cylinder(0.02, 0.1)] {
            let h = shape.half_extents_m();
            assert!(shape.bounding_radius_m() >= h.max_element());
            let _ = shape.to_shared_shape();
        }
    }
}
