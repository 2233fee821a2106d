//! The ideal depth image of a scene: for every pixel, the depth of the first opaque surface
//! along its ray, which part it belongs to, and the depth of any clear part in front of it.
//!
//! Speed plan (a 424 x 240 frame must take well under 11 ms on one core): the table top and
//! the floor are intersected analytically for every pixel; each part is cast only inside the
//! pixel rectangle its bounding box projects to, with the running depth as the cast's limit.
//! The ray of pixel `(u, v)` has direction `((u - ppx) / fx, (v - ppy) / fy, 1)` in the camera
//! frame, so its time of impact *is* the camera-frame depth Z (no division per pixel).
//! Rows are independent, so the parallel cast gives the same image as the serial one.

use glam::{Mat3, Vec3};
use parry3d::query::Ray;
use rayon::prelude::*;

use dorsal_core::camera::Intrinsics;
use dorsal_core::geometry::Isometry3;

use super::scene::{Scene, ScenePart, Table};
use super::shapes::{ClipPlane, PartShape};

/// Label of a pixel that sees nothing (the ray leaves the room).
pub const LABEL_NONE: u16 = u16::MAX;
/// Label of a pixel that sees the floor.
pub const LABEL_FLOOR: u16 = u16::MAX - 1;
/// Label of a pixel that sees the table top.
pub const LABEL_TABLE: u16 = u16::MAX - 2;
/// Scenes may hold at most this many parts (labels above are reserved).
pub const MAX_PARTS: usize = LABEL_TABLE as usize;

/// Corners of a part's bounding box nearer than this to the camera plane make its pixel
/// rectangle the whole image (its projection is unbounded), metres.
const NEAR_PLANE_M: f32 = 1e-3;

/// What a pixel sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelLabel {
    /// Scene part with this index.
    Part(usize),
    /// The table top.
    Table,
    /// The floor.
    Floor,
    /// Nothing within range.
    Nothing,
}

impl PixelLabel {
    /// Decodes a label value.
    pub fn from_raw(raw: u16) -> Self {
        match raw {
            LABEL_NONE => Self::Nothing,
            LABEL_FLOOR => Self::Floor,
            LABEL_TABLE => Self::Table,
            i => Self::Part(usize::from(i)),
        }
    }
}

/// The ideal (artefact-free) image of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct RayCastImage {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Camera-frame depth Z of the first opaque surface, metres, row-major;
    /// `f32::INFINITY` where the ray hits nothing.
    pub z_m: Vec<f32>,
    /// What each pixel sees (see [`PixelLabel::from_raw`]), row-major.
    pub labels: Vec<u16>,
    /// Depth of the nearest clear (transparent) surface in front of `z_m`, metres;
    /// `f32::INFINITY` where there is none.
    pub clear_z_m: Vec<f32>,
}

impl RayCastImage {
    /// What pixel `(u, v)` sees; `Nothing` outside the image.
    pub fn label(&self, u: u32, v: u32) -> PixelLabel {
        if u >= self.width_px || v >= self.height_px {
            return PixelLabel::Nothing;
        }
        PixelLabel::from_raw(self.labels[(v * self.width_px + u) as usize])
    }

    /// Number of pixels that see part `part`.
    pub fn count_part(&self, part: usize) -> usize {
        self.labels.iter().filter(|&&l| PixelLabel::from_raw(l) == PixelLabel::Part(part)).count()
    }
}

/// One part, prepared for one frame.
#[derive(Clone, Copy, Debug)]
struct PartPlan {
    label: u16,
    shape: PartShape,
    clip: Option<ClipPlane>,
    transparent: bool,
    /// `part_from_camera` rotation as a matrix.
    rot: Mat3,
    /// The camera origin in the part frame.
    origin: Vec3,
    /// Inclusive pixel rectangle `[u0, u1, v0, v1]`.
    rect: [u32; 4],
}

/// The table for one frame.
#[derive(Clone, Copy, Debug)]
struct TablePlan {
    table: Table,
    world_from_camera_rot: Mat3,
    camera_origin_world: Vec3,
}

/// Everything per frame that does not depend on the pixel.
#[derive(Clone, Debug)]
pub(crate) struct FramePlan {
    width: usize,
    xn: Vec<f32>,
    yn: Vec<f32>,
    parts: Vec<PartPlan>,
    table: Option<TablePlan>,
}

fn pixel_rect(k: &Intrinsics, camera_from_part: &Isometry3, part: &ScenePart) -> Option<[u32; 4]> {
    let h = part.shape.half_extents_m();
    let (w, ht) = (k.width_px - 1, k.height_px - 1);
    let mut lo = (f32::INFINITY, f32::INFINITY);
    let mut hi = (f32::NEG_INFINITY, f32::NEG_INFINITY);
    let mut any_in_front = false;
    let mut any_near = false;
    for i in 0..8 {
        let corner = Vec3::new(
            if i & 1 == 0 { -h.x } else { h.x },
            if i & 2 == 0 { -h.y } else { h.y },
            if i & 4 == 0 { -h.z } else { h.z },
        );
        let p = camera_from_part.transform_point(corner);
        if !p.is_finite() {
            return None;
        }
        if p.z <= NEAR_PLANE_M {
            any_near = true;
            continue;
        }
        any_in_front = true;
        let (u, v) = (p.x / p.z * k.fx_px + k.ppx_px, p.y / p.z * k.fy_px + k.ppy_px);
        lo = (lo.0.min(u), lo.1.min(v));
        hi = (hi.0.max(u), hi.1.max(v));
    }
    if !any_in_front {
        return None;
    }
    if any_near {
        return Some([0, w, 0, ht]);
    }
    if hi.0 < 0.0 || hi.1 < 0.0 || lo.0 > w as f32 || lo.1 > ht as f32 {
        return None;
    }
    let clamp = |x: f32, max: u32| (x.max(0.0) as u32).min(max);
    Some([clamp(lo.0.floor(), w), clamp(hi.0.ceil(), w), clamp(lo.1.floor(), ht), clamp(hi.1.ceil(), ht)])
}

impl FramePlan {
    /// Prepares `scene` seen from `world_from_camera`. A non-finite pose gives a plan that sees
    /// nothing.
    pub(crate) fn new(k: &Intrinsics, scene: &Scene, world_from_camera: &Isometry3) -> Self {
        let width = k.width_px as usize;
        let xn = (0..k.width_px).map(|u| k.ray_x(u as f32)).collect();
        let yn = (0..k.height_px).map(|v| k.ray_y(v as f32)).collect();
        let pose_ok = world_from_camera.translation_m.is_finite() && world_from_camera.rotation.is_finite();
        if !pose_ok {
            return Self { width, xn, yn, parts: Vec::new(), table: None };
        }
        let camera_from_world = world_from_camera.inverse();
        let parts = scene
            .parts
            .iter()
            .take(MAX_PARTS)
            .enumerate()
            .filter_map(|(i, part)| {
                let camera_from_part = camera_from_world * part.world_from_part;
                let rect = pixel_rect(k, &camera_from_part, part)?;
                let part_from_camera = camera_from_part.inverse();
                Some(PartPlan {
                    label: i as u16,
                    shape: part.shape,
                    clip: part.clip,
                    transparent: part.transparent,
                    rot: Mat3::from_quat(part_from_camera.rotation),
                    origin: part_from_camera.translation_m,
                    rect,
                })
            })
            .collect();
        let table = scene.table.map(|table| TablePlan {
            table,
            world_from_camera_rot: Mat3::from_quat(world_from_camera.rotation),
            camera_origin_world: world_from_camera.translation_m,
        });
        Self { width, xn, yn, parts, table }
    }
}

/// The nearest accepted hit of `ray` on a part, not later than `limit`.
fn hit(part: &PartPlan, ray: &Ray, limit: f32) -> Option<f32> {
    let t_in = part.shape.cast_local(ray, limit)?;
    if t_in <= 0.0 {
        return None;
    }
    let Some(clip) = part.clip else { return Some(t_in) };
    if clip.keeps(ray.point_at(t_in)) {
        return Some(t_in);
    }
    let t_out = part.shape.exit_after(ray, t_in)?;
    (t_out <= limit && clip.keeps(ray.point_at(t_out))).then_some(t_out)
}

/// Casts row `v` into the three row buffers.
fn cast_row(plan: &FramePlan, v: usize, z_row: &mut [f32], label_row: &mut [u16], clear_row: &mut [f32]) {
    z_row.fill(f32::INFINITY);
    label_row.fill(LABEL_NONE);
    clear_row.fill(f32::INFINITY);
    let yn = plan.yn[v];
    if let Some(tp) = &plan.table {
        let o = tp.camera_origin_world;
        let base = tp.world_from_camera_rot.col(1) * yn + tp.world_from_camera_rot.col(2);
        let dx = tp.world_from_camera_rot.col(0);
        for (u, &xn) in plan.xn.iter().enumerate() {
            let w = base + dx * xn;
            if w.z >= 0.0 {
                continue;
            }
            if o.z > tp.table.z_m {
                let t = (tp.table.z_m - o.z) / w.z;
                let p = o + w * t;
                if tp.table.covers(p.x, p.y) {
                    z_row[u] = t;
                    label_row[u] = LABEL_TABLE;
                    continue;
                }
            }
            if o.z > tp.table.floor_z_m {
                z_row[u] = (tp.table.floor_z_m - o.z) / w.z;
                label_row[u] = LABEL_FLOOR;
            }
        }
    }
    let v32 = v as u32;
    for part in &plan.parts {
        let [u0, u1, v0, v1] = part.rect;
        if v32 < v0 || v32 > v1 {
            continue;
        }
        let base = part.rot.col(1) * yn + part.rot.col(2);
        let dx = part.rot.col(0);
        for u in u0 as usize..=u1 as usize {
            let ray = Ray::new(part.origin, base + dx * plan.xn[u]);
            if part.transparent {
                let limit = clear_row[u].min(z_row[u]);
                if let Some(t) = hit(part, &ray, limit) {
                    clear_row[u] = t;
                }
            } else if let Some(t) = hit(part, &ray, z_row[u])
                && t < z_row[u]
            {
                z_row[u] = t;
                label_row[u] = part.label;
            }
        }
    }
    for (c, z) in clear_row.iter_mut().zip(z_row.iter()) {
        if *c >= *z {
            *c = f32::INFINITY;
        }
    }
}

fn empty_image(k: &Intrinsics) -> RayCastImage {
    let n = k.pixel_count();
    RayCastImage {
        width_px: k.width_px,
        height_px: k.height_px,
        z_m: vec![f32::INFINITY; n],
        labels: vec![LABEL_NONE; n],
        clear_z_m: vec![f32::INFINITY; n],
    }
}

/// The ideal image, one row after the other on the calling thread.
pub(crate) fn cast_rows(k: &Intrinsics, plan: &FramePlan) -> RayCastImage {
    let mut img = empty_image(k);
    let w = plan.width;
    for (v, ((z, l), c)) in
        img.z_m.chunks_mut(w).zip(img.labels.chunks_mut(w)).zip(img.clear_z_m.chunks_mut(w)).enumerate()
    {
        cast_row(plan, v, z, l, c);
    }
    img
}

/// The ideal image, rows spread over rayon's thread pool; identical to [`cast_rows`].
pub(crate) fn cast_rows_parallel(k: &Intrinsics, plan: &FramePlan) -> RayCastImage {
    let mut img = empty_image(k);
    let w = plan.width;
    img.z_m
        .par_chunks_mut(w)
        .zip(img.labels.par_chunks_mut(w))
        .zip(img.clear_z_m.par_chunks_mut(w))
        .enumerate()
        .for_each(|(v, ((z, l), c))| cast_row(plan, v, z, l, c));
    img
}
