//! Test and benchmark scenes (not public API): a table plane and solids ray-cast analytically
//! into an organized depth-camera cloud, with Gaussian depth noise and optional depth
//! quantisation like the D435's 1 mm Z16 unit.
//!
//! Compiled into the library's tests (declared `#[cfg(test)]` in `segmentation.rs`) and into
//! `benches/segmentation.rs` via `#[path]`; the including module must bring `Intrinsics`,
//! `PointCloud` and `SeededRng` into scope.
//!
//! World frame: z up, the table top is the plane z = `table_z_m`. Camera frame: x right, y down,
//! z forward.

use glam::{Mat3, Vec3};

use super::{Intrinsics, PointCloud, SeededRng};

/// A solid in the world frame.
#[derive(Clone, Copy, Debug)]
pub enum Solid {
    /// A ball.
    Sphere {
        /// Centre, metres.
        centre_m: Vec3,
        /// Radius, metres.
        radius_m: f32,
    },
    /// A box rotated by `yaw_rad` about the world z axis.
    Cuboid {
        /// Centre, metres.
        centre_m: Vec3,
        /// Half edges along its local x, y, z, metres.
        half_m: Vec3,
        /// Rotation about world z, radians.
        yaw_rad: f32,
    },
    /// A closed cylinder from `base_m` along the unit `axis` for `height_m`.
    Cylinder {
        /// Centre of the base disc, metres.
        base_m: Vec3,
        /// Unit axis.
        axis: Vec3,
        /// Radius, metres.
        radius_m: f32,
        /// Length, metres.
        height_m: f32,
    },
}

impl Solid {
    /// A ball of `diameter_m` resting on the table top at `(x, y)`.
    pub fn ball_on_table(x_m: f32, y_m: f32, table_z_m: f32, diameter_m: f32) -> Self {
        Solid::Sphere { centre_m: Vec3::new(x_m, y_m, table_z_m + diameter_m / 2.0), radius_m: diameter_m / 2.0 }
    }

    /// A box with edges `size_m` standing on the table top at `(x, y)`.
    pub fn box_on_table(x_m: f32, y_m: f32, table_z_m: f32, size_m: Vec3, yaw_rad: f32) -> Self {
        Solid::Cuboid { centre_m: Vec3::new(x_m, y_m, table_z_m + size_m.z / 2.0), half_m: size_m / 2.0, yaw_rad }
    }

    /// An upright cylinder standing on `base_z_m` at `(x, y)`.
    pub fn upright_cylinder(x_m: f32, y_m: f32, base_z_m: f32, diameter_m: f32, height_m: f32) -> Self {
        Solid::Cylinder { base_m: Vec3::new(x_m, y_m, base_z_m), axis: Vec3::Z, radius_m: diameter_m / 2.0, height_m }
    }

    /// Nearest positive ray parameter where `o + t d` enters the solid's surface.
    fn intersect(&self, o: Vec3, d: Vec3) -> Option<f32> {
        match *self {
            Solid::Sphere { centre_m, radius_m } => {
                let oc = o - centre_m;
                let b = oc.dot(d);
                let c = oc.length_squared() - radius_m * radius_m;
                let a = d.length_squared();
                let disc = b * b - a * c;
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                [(-b - s) / a, (-b + s) / a].into_iter().find(|t| *t > 0.0)
            }
            Solid::Cuboid { centre_m, half_m, yaw_rad } => {
                let r = Mat3::from_rotation_z(yaw_rad);
                let lo = r.transpose() * (o - centre_m);
                let ld = r.transpose() * d;
                let mut t_near = f32::NEG_INFINITY;
                let mut t_far = f32::INFINITY;
                for a in 0..3 {
                    if ld[a].abs() < 1e-12 {
                        if lo[a].abs() > half_m[a] {
                            return None;
                        }
                        continue;
                    }
                    let t1 = (-half_m[a] - lo[a]) / ld[a];
                    let t2 = (half_m[a] - lo[a]) / ld[a];
                    t_near = t_near.max(t1.min(t2));
                    t_far = t_far.min(t1.max(t2));
                }
                (t_near <= t_far && t_near > 0.0).then_some(t_near)
            }
            Solid::Cylinder { base_m, axis, radius_m, height_m } => {
                let oc = o - base_m;
                let (oa, da) = (oc.dot(axis), d.dot(axis));
                let op = oc - axis * oa;
                let dp = d - axis * da;
                let mut best: Option<f32> = None;
                let mut take = |t: f32| {
                    if t > 0.0 && best.is_none_or(|b| t < b) {
                        best = Some(t);
                    }
                };
                let a = dp.length_squared();
                if a > 1e-12 {
                    let b = op.dot(dp);
                    let c = op.length_squared() - radius_m * radius_m;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        for t in [(-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a] {
                            let h = oa + t * da;
                            if (0.0..=height_m).contains(&h) {
                                take(t);
                            }
                        }
                    }
                }
                if da.abs() > 1e-12 {
                    for cap in [0.0, height_m] {
                        let t = (cap - oa) / da;
                        if (op + dp * t).length_squared() <= radius_m * radius_m {
                            take(t);
                        }
                    }
                }
                best
            }
        }
    }

    /// Unsigned distance from `p` to the solid's surface, metres.
    pub fn surface_distance_m(&self, p: Vec3) -> f32 {
        match *self {
            Solid::Sphere { centre_m, radius_m } => ((p - centre_m).length() - radius_m).abs(),
            Solid::Cuboid { centre_m, half_m, yaw_rad } => {
                let q = Mat3::from_rotation_z(yaw_rad).transpose() * (p - centre_m);
                let d = q.abs() - half_m;
                (d.max(Vec3::ZERO).length() + d.max_element().min(0.0)).abs()
            }
            Solid::Cylinder { base_m, axis, radius_m, height_m } => {
                let q = p - base_m;
                let h = q.dot(axis);
                let radial = (q - axis * h).length() - radius_m;
                let axial = (h - height_m / 2.0).abs() - height_m / 2.0;
                let d = glam::Vec2::new(radial, axial);
                (d.max(glam::Vec2::ZERO).length() + d.max_element().min(0.0)).abs()
            }
        }
    }
}

/// A table top (optional) and solids.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Height of the table plane z = `table_z_m`; `None` for no table.
    pub table_z_m: Option<f32>,
    /// The solids.
    pub solids: Vec<Solid>,
}

/// A camera looking from `eye_m` at `target_m` (world frame, z up; the image x axis stays
/// horizontal).
#[derive(Clone, Copy, Debug)]
pub struct CameraPose {
    /// World-from-camera rotation (columns: camera x, y, z in world).
    pub world_from_camera_rot: Mat3,
    /// Camera origin in the world, metres.
    pub eye_m: Vec3,
}

impl CameraPose {
    /// Looks from `eye_m` at `target_m`.
    pub fn looking_at(eye_m: Vec3, target_m: Vec3) -> Self {
        let f = (target_m - eye_m).normalize();
        let right = {
            let r = f.cross(Vec3::Z);
            if r.length_squared() < 1e-8 { Vec3::X } else { r.normalize() }
        };
        let down = f.cross(right);
        Self { world_from_camera_rot: Mat3::from_cols(right, down, f), eye_m }
    }

    /// A camera-frame point in the world.
    pub fn to_world(self, p_camera_m: Vec3) -> Vec3 {
        self.world_from_camera_rot * p_camera_m + self.eye_m
    }
}

/// Depth noise model.
#[derive(Clone, Copy, Debug)]
pub struct Noise {
    /// Standard deviation of the depth (z) noise, metres.
    pub sigma_m: f64,
    /// Depth quantum (1 mm for the D435's default Z16 unit); `None` for none.
    pub quantum_m: Option<f32>,
}

/// The organized cloud seen from `pose`, and per pixel which surface it hit
/// (`-1` nothing, `0` the table, `k + 1` solid `k`).
pub fn render(scene: &Scene, pose: &CameraPose, k: &Intrinsics, noise: Noise, rng: &mut SeededRng) -> (PointCloud, Vec<i32>) {
    let n = k.pixel_count();
    let mut points = vec![Vec3::NAN; n];
    let mut hits = vec![-1i32; n];
    for v in 0..k.height_px {
        for u in 0..k.width_px {
            let dir_c = Vec3::new((u as f32 - k.ppx_px) / k.fx_px, (v as f32 - k.ppy_px) / k.fy_px, 1.0);
            let dir_w = pose.world_from_camera_rot * dir_c;
            let mut best: Option<(f32, i32)> = None;
            if let Some(h) = scene.table_z_m
                && dir_w.z.abs() > 1e-9
            {
                let t = (h - pose.eye_m.z) / dir_w.z;
                if t > 0.0 {
                    best = Some((t, 0));
                }
            }
            for (s, solid) in scene.solids.iter().enumerate() {
                if let Some(t) = solid.intersect(pose.eye_m, dir_w)
                    && best.is_none_or(|(b, _)| t < b)
                {
                    best = Some((t, s as i32 + 1));
                }
            }
            if let Some((t, id)) = best {
                // dir_c has z = 1, so t is the depth.
                let mut z = t + (rng.gaussian() * noise.sigma_m) as f32;
                if let Some(q) = noise.quantum_m {
                    z = (z / q).round() * q;
                }
                let i = (v * k.width_px + u) as usize;
                points[i] = dir_c * z;
                hits[i] = id;
            }
        }
    }
    let cloud = PointCloud::organized(points, k.width_px, k.height_px).unwrap_or_else(|| PointCloud::unorganized(vec![]));
    (cloud, hits)
}

/// Which surface of `scene` is nearest the camera-frame point `p_camera_m`: `0` the table,
/// `k + 1` solid `k`, `-1` when there is nothing.
pub fn nearest_surface(scene: &Scene, pose: &CameraPose, p_camera_m: Vec3) -> i32 {
    let p = pose.to_world(p_camera_m);
    let mut best = (f32::INFINITY, -1);
    if let Some(h) = scene.table_z_m {
        best = ((p.z - h).abs(), 0);
    }
    for (s, solid) in scene.solids.iter().enumerate() {
        let d = solid.surface_distance_m(p);
        if d < best.0 {
            best = (d, s as i32 + 1);
        }
    }
    best.1
}

/// The D435-like default noise: 0.5 mm Gaussian, no quantisation.
pub const GAUSSIAN_HALF_MM: Noise = Noise { sigma_m: 0.0005, quantum_m: None };

/// A camera `distance_m` from `target_m`, looking down at `elevation_rad` below the horizon
/// from the direction `azimuth_rad` (0 = from -y).
pub fn orbit(target_m: Vec3, distance_m: f32, elevation_rad: f32, azimuth_rad: f32) -> CameraPose {
    let back = Vec3::new(azimuth_rad.sin(), -azimuth_rad.cos(), 0.0);
    let eye = target_m + (back * elevation_rad.cos() + Vec3::Z * elevation_rad.sin()) * distance_m;
    CameraPose::looking_at(eye, target_m)
}
