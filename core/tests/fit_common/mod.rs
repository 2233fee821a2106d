//! Synthetic depth captures for the fitting tests: ray-cast solids seen by a D435 at 424 x 240,
//! Gaussian depth noise, 1 mm quantisation of the depth, the paper's crop box, a 2 mm voxel grid
//! (centroids) and PCA normals oriented to the camera. This is test scaffolding, not the
//! pipeline: the real voxel grid and normals belong to the segmentation stage.

#![allow(dead_code)]

use std::collections::BTreeMap;

use dorsal_core::Intrinsics;
use dorsal_core::geometry::{UnitVec3, covariance_of, symmetric_eigen3};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::Cuboid;
use glam::{Quat, Vec3};

/// A solid the camera can see.
#[derive(Clone, Copy, Debug)]
pub enum Solid {
    /// A ball.
    Ball { center: Vec3, radius: f32 },
    /// A closed cylinder (lateral surface and both discs).
    Can { center: Vec3, axis: Vec3, radius: f32, length: f32 },
    /// A box.
    Block(Cuboid),
}

impl Solid {
    /// Smallest positive ray parameter where `origin + t dir` (unit `dir`) meets the surface.
    pub fn hit(&self, origin: Vec3, dir: Vec3) -> Option<f32> {
        match *self {
            Solid::Ball { center, radius } => {
                let oc = origin - center;
                let b = oc.dot(dir);
                let c = oc.length_squared() - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                [-b - s, -b + s].into_iter().find(|t| *t > 1e-6)
            }
            Solid::Can { center, axis, radius, length } => {
                let a = axis.normalize();
                let oc = origin - center;
                let mut best: Option<f32> = None;
                let mut consider = |t: f32| {
                    if t > 1e-6 && best.is_none_or(|b| t < b) {
                        best = Some(t);
                    }
                };
                // Lateral surface.
                let d_perp = dir - a * dir.dot(a);
                let o_perp = oc - a * oc.dot(a);
                let qa = d_perp.length_squared();
                if qa > 1e-12 {
                    let qb = 2.0 * o_perp.dot(d_perp);
                    let qc = o_perp.length_squared() - radius * radius;
                    let disc = qb * qb - 4.0 * qa * qc;
                    if disc >= 0.0 {
                        let s = disc.sqrt();
                        for t in [(-qb - s) / (2.0 * qa), (-qb + s) / (2.0 * qa)] {
                            let h = (oc + dir * t).dot(a);
                            if h.abs() <= 0.5 * length {
                                consider(t);
                            }
                        }
                    }
                }
                // Discs.
                let denom = dir.dot(a);
                if denom.abs() > 1e-9 {
                    for side in [-0.5f32, 0.5] {
                        let t = (side * length - oc.dot(a)) / denom;
                        let p = oc + dir * t;
                        if (p - a * p.dot(a)).length() <= radius {
                            consider(t);
                        }
                    }
                }
                best
            }
            Solid::Block(b) => {
                let o = b.local(origin);
                let d = Vec3::new(dir.dot(b.axes[0].get()), dir.dot(b.axes[1].get()), dir.dot(b.axes[2].get()));
                let h = Vec3::from_array(b.dims_m) * 0.5;
                let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
                for k in 0..3 {
                    if d[k].abs() < 1e-12 {
                        if o[k].abs() > h[k] {
                            return None;
                        }
                        continue;
                    }
                    let (a, c) = ((-h[k] - o[k]) / d[k], (h[k] - o[k]) / d[k]);
                    t0 = t0.max(a.min(c));
                    t1 = t1.min(a.max(c));
                }
                if t0 > t1 {
                    return None;
                }
                [t0, t1].into_iter().find(|t| *t > 1e-6)
            }
        }
    }

    /// A bounding sphere (centre, radius).
    pub fn bounds(&self) -> (Vec3, f32) {
        match *self {
            Solid::Ball { center, radius } => (center, radius),
            Solid::Can { center, radius, length, .. } => (center, (radius * radius + 0.25 * length * length).sqrt()),
            Solid::Block(b) => (b.center_m, 0.5 * Vec3::from_array(b.dims_m).length()),
        }
    }
}

/// How the simulated sensor sees.
#[derive(Clone, Debug)]
pub struct Sensor {
    /// Pinhole model.
    pub intrinsics: Intrinsics,
    /// Depth noise standard deviation, metres.
    pub noise_m: f32,
    /// Depth quantum, metres (1 mm = one Z16 count).
    pub quantum_m: f32,
    /// Voxel size, metres.
    pub voxel_m: f32,
    /// Radius of the neighbourhood for normals, metres.
    pub normal_radius_m: f32,
    /// Crop box (min, max) in the camera frame, metres (paper 2.3: 150 x 150 x 250 mm from
    /// 115 mm).
    pub crop: (Vec3, Vec3),
}

impl Default for Sensor {
    fn default() -> Self {
        Self {
            intrinsics: Intrinsics::D435_424X240,
            noise_m: 0.0005,
            quantum_m: 0.001,
            voxel_m: 0.002,
            normal_radius_m: 0.005,
            crop: (Vec3::new(-0.075, -0.075, 0.115), Vec3::new(0.075, 0.075, 0.365)),
        }
    }
}

/// D435 depth noise at `z_m` (Intel tuning guide, facts.md: RMS = z^2 s / (f B), s = 0.08,
/// f = 211.4 px, B = 50.03 mm), clamped to the 0.3-0.7 mm the tests are specified for.
pub fn d435_noise_m(z_m: f32) -> f32 {
    let z_mm = z_m * 1000.0;
    (z_mm * z_mm * 0.08 / (211.403 * 50.03) / 1000.0).clamp(0.0003, 0.0007)
}

/// The raw points of solid `target` (pixels whose nearest surface is that solid), with noise
/// and quantisation, cropped.
pub fn render(solids: &[Solid], target: usize, sensor: &Sensor, rng: &mut SeededRng) -> Vec<Vec3> {
    let k = sensor.intrinsics;
    let (c, r) = solids[target].bounds();
    // Pixel window around the projected bounding sphere.
    let zc = c.z.max(0.02);
    let margin = r / zc * k.fx_px + 2.0;
    let (u0, v0) = (c.x / zc * k.fx_px + k.ppx_px, c.y / zc * k.fy_px + k.ppy_px);
    let umin = ((u0 - margin).floor().max(0.0)) as u32;
    let umax = ((u0 + margin).ceil().min(k.width_px as f32 - 1.0)).max(0.0) as u32;
    let vmin = ((v0 - margin).floor().max(0.0)) as u32;
    let vmax = ((v0 + margin).ceil().min(k.height_px as f32 - 1.0)).max(0.0) as u32;
    let mut out = Vec::new();
    for v in vmin..=vmax {
        for u in umin..=umax {
            let ray = k.deproject(u as f32, v as f32, 1.0);
            let dir = ray.normalize();
            let mut nearest: Option<(f32, usize)> = None;
            for (i, s) in solids.iter().enumerate() {
                if let Some(t) = s.hit(Vec3::ZERO, dir)
                    && nearest.is_none_or(|(b, _)| t < b)
                {
                    nearest = Some((t, i));
                }
            }
            let Some((t, i)) = nearest else { continue };
            if i != target {
                continue;
            }
            let z = t * dir.z + rng.gaussian() as f32 * sensor.noise_m;
            let zq = (z / sensor.quantum_m).round() * sensor.quantum_m;
            if zq <= 0.0 {
                continue;
            }
            let p = ray * zq;
            if p.cmpge(sensor.crop.0).all() && p.cmple(sensor.crop.1).all() {
                out.push(p);
            }
        }
    }
    out
}

/// Centroids of the occupied voxels, in voxel-key order (deterministic).
pub fn voxelize(points: &[Vec3], voxel_m: f32) -> Vec<Vec3> {
    let mut cells: BTreeMap<(i32, i32, i32), (Vec3, u32)> = BTreeMap::new();
    for p in points {
        let key = ((p.x / voxel_m).floor() as i32, (p.y / voxel_m).floor() as i32, (p.z / voxel_m).floor() as i32);
        let e = cells.entry(key).or_insert((Vec3::ZERO, 0));
        e.0 += *p;
        e.1 += 1;
    }
    cells.values().map(|(s, n)| *s / *n as f32).collect()
}

/// PCA normals over a radius neighbourhood, oriented towards the camera (origin); NaN with fewer
/// than 4 neighbours.
pub fn normals(points: &[Vec3], radius_m: f32) -> Vec<Vec3> {
    let cell = radius_m;
    let key = |p: Vec3| ((p.x / cell).floor() as i32, (p.y / cell).floor() as i32, (p.z / cell).floor() as i32);
    let mut grid: BTreeMap<(i32, i32, i32), Vec<usize>> = BTreeMap::new();
    for (i, p) in points.iter().enumerate() {
        grid.entry(key(*p)).or_default().push(i);
    }
    let r2 = radius_m * radius_m;
    points
        .iter()
        .map(|p| {
            let (kx, ky, kz) = key(*p);
            let mut nb = Vec::new();
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(list) = grid.get(&(kx + dx, ky + dy, kz + dz)) {
                            nb.extend(list.iter().map(|&j| points[j]).filter(|q| (*q - *p).length_squared() <= r2));
                        }
                    }
                }
            }
            if nb.len() < 4 {
                return Vec3::NAN;
            }
            let Some((_, cov)) = covariance_of(nb) else { return Vec3::NAN };
            let n = symmetric_eigen3(cov).vectors[0].as_vec3();
            if n.dot(*p) > 0.0 { -n } else { n }
        })
        .collect()
}

/// A target segment: voxel centroids and their normals.
#[derive(Clone, Debug)]
pub struct Capture {
    /// Points, metres, camera frame.
    pub points: Vec<Vec3>,
    /// Unit normals (NaN when unknown).
    pub normals: Vec<Vec3>,
}

/// Renders, voxelises and estimates normals for `solids[target]`.
pub fn capture(solids: &[Solid], target: usize, sensor: &Sensor, rng: &mut SeededRng) -> Capture {
    let raw = render(solids, target, sensor, rng);
    let points = voxelize(&raw, sensor.voxel_m);
    let normals = normals(&points, sensor.normal_radius_m);
    Capture { points, normals }
}

/// A uniformly random rotation (Shoemake 1992).
pub fn random_rotation(rng: &mut SeededRng) -> Quat {
    let (u1, u2, u3) = (rng.uniform() as f32, rng.uniform() as f32, rng.uniform() as f32);
    let tau = std::f32::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    Quat::from_xyzw(a * (tau * u2).sin(), a * (tau * u2).cos(), b * (tau * u3).sin(), b * (tau * u3).cos())
        .normalize()
}

/// A cuboid from a centre, a rotation and edges (metres).
pub fn block(center: Vec3, rot: Quat, dims: [f32; 3]) -> Cuboid {
    Cuboid {
        center_m: center,
        axes: [
            UnitVec3::new(rot * Vec3::X).expect("unit"),
            UnitVec3::new(rot * Vec3::Y).expect("unit"),
            UnitVec3::new(rot * Vec3::Z).expect("unit"),
        ],
        dims_m: dims,
    }
}

/// Median and 90th percentile (nearest rank) of `values`.
pub fn median_p90(values: &[f32]) -> (f32, f32) {
    let mut v = values.to_vec();
    v.sort_by(f32::total_cmp);
    if v.is_empty() {
        return (f32::NAN, f32::NAN);
    }
    let at = |q: f32| v[((q * v.len() as f32).ceil() as usize).clamp(1, v.len()) - 1];
    (at(0.5), at(0.9))
}

/// A sensor without the crop box (so that random scenes are seen whole) and with `noise_m`.
pub fn uncropped(noise_m: f32) -> Sensor {
    Sensor { noise_m, crop: (Vec3::splat(-10.0), Vec3::splat(10.0)), ..Sensor::default() }
}

/// A point `distance_m` from the camera in a random direction within `half_angle_rad` of the
/// optical axis.
pub fn random_center(rng: &mut SeededRng, distance_m: f32, half_angle_rad: f32) -> Vec3 {
    let cos_max = half_angle_rad.cos();
    let z = 1.0 - rng.uniform() as f32 * (1.0 - cos_max);
    let phi = rng.uniform_range(0.0, std::f64::consts::TAU) as f32;
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(s * phi.cos(), s * phi.sin(), z) * distance_m
}

/// A random unit vector at least `min_angle_rad` away from `+-dir` (for cylinder axes seen from
/// the side).
pub fn random_axis_away_from(rng: &mut SeededRng, dir: Vec3, min_angle_rad: f32) -> Vec3 {
    let d = dir.normalize();
    loop {
        let v = random_rotation(rng) * Vec3::X;
        if v.dot(d).abs() <= min_angle_rad.cos() {
            return v;
        }
    }
}

/// Proptest cases: `PROPTEST_CASES` when set (for long runs), else `default`.
pub fn proptest_cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// The points (metres, NaN = no point) of the PCD or PLY file `data/<rel>` of the repository,
/// read with the project's reader (`dorsal_drivers::formats::read_cloud`).
pub fn repo_cloud(rel: &str) -> Vec<Vec3> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("data").join(rel);
    match dorsal_drivers::formats::read_cloud(&path) {
        Ok(file) => file.cloud.points_m,
        Err(e) => panic!("{}: {e}", path.display()),
    }
}

/// Renders all `solids` and returns the points of `target` plus the points of the other solids
/// within `leak_m` of `target`'s surface (measured with `surface_distance_m`), as a
/// segmentation that grabbed the contact region would leave them; noise, quantisation and crop
/// as [`render`], then voxels and normals as [`capture`].
pub fn capture_with_leak(
    solids: &[Solid],
    target: usize,
    surface_distance_m: impl Fn(Vec3) -> f32,
    leak_m: f32,
    sensor: &Sensor,
    rng: &mut SeededRng,
) -> Capture {
    let mut raw = Vec::new();
    for k in 0..solids.len() {
        let pts = render(solids, k, sensor, rng);
        if k == target {
            raw.extend(pts);
        } else {
            raw.extend(pts.into_iter().filter(|p| surface_distance_m(*p) <= leak_m));
        }
    }
    let points = voxelize(&raw, sensor.voxel_m);
    let normals = normals(&points, sensor.normal_radius_m);
    Capture { points, normals }
}
