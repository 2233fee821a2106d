//! The viewport's cameras: an orbit camera around a target (z up), the same camera locked onto
//! the hand, and the depth camera's own view built from its pinhole intrinsics.
//!
//! Matrices follow the wgpu convention: right-handed view space with y up and the camera looking
//! down -z, clip depth in [0, 1] (`glam::camera::rh::proj::directx`). The depth camera's frame
//! (x right, y down, z forward; `dorsal_core` convention) is turned into view space by flipping
//! y and z.
//!
//! Screen coordinates are relative to the viewport's top-left corner, x right, y down, in the
//! same unit as the viewport size given (egui points in the GUI).

use dorsal_core::{Intrinsics, Isometry3};
use glam::{Mat4, Vec2, Vec3, Vec4};
use serde::{Deserialize, Serialize};

/// How the viewport looks at the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ViewMode {
    /// Orbit, pan and zoom freely.
    #[default]
    Free,
    /// Orbit and zoom about the hand: the orbit target follows the hand's origin (translation
    /// only, so turning the wrist does not spin the view); panning is off.
    FollowHand,
    /// Look through the depth camera, with its field of view and principal point.
    CameraView,
}

impl ViewMode {
    /// All modes, in menu order.
    pub const ALL: [Self; 3] = [Self::Free, Self::FollowHand, Self::CameraView];

    /// Name shown in the view selector.
    pub fn label(self) -> &'static str {
        match self {
            Self::Free => "Free",
            Self::FollowHand => "Follow hand",
            Self::CameraView => "Camera view",
        }
    }
}

/// Camera constants.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CameraParams {
    /// Vertical field of view of the orbit camera. Default 50 deg: a normal lens, wide enough to
    /// see a table top from half a metre (own choice).
    pub fov_y_rad: f32,
    /// Near clipping distance. Default 5 mm: the hand model and the camera's 84 mm minimum
    /// depth (facts.md) must stay visible when zoomed in close.
    pub near_m: f32,
    /// Far clipping distance. Default 20 m: a room, with margin.
    pub far_m: f32,
    /// Orbit speed. Default 0.008 rad per point dragged: a drag across a 400-point-wide view
    /// turns about half a turn (own choice, like common 3D viewers).
    pub orbit_rad_per_px: f32,
    /// Zoom speed: the distance is multiplied by `exp(-scroll * zoom_per_px)`. Default 0.0025
    /// per point of scroll: one mouse-wheel notch (about 50 points in egui) zooms by about 12 %.
    pub zoom_per_px: f32,
    /// Closest orbit distance. Default 2 cm.
    pub min_distance_m: f32,
    /// Farthest orbit distance. Default 10 m.
    pub max_distance_m: f32,
    /// Largest pitch magnitude. Default 89 deg: at 90 deg the z-up look-at is undefined.
    pub pitch_limit_rad: f32,
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            fov_y_rad: 50f32.to_radians(),
            near_m: 0.005,
            far_m: 20.0,
            orbit_rad_per_px: 0.008,
            zoom_per_px: 0.0025,
            min_distance_m: 0.02,
            max_distance_m: 10.0,
            pitch_limit_rad: 89f32.to_radians(),
        }
    }
}

/// An orbit camera: it looks at `target_m` from `distance_m` away, at azimuth `yaw_rad` about
/// the world z axis (0 = looking from +x) and elevation `pitch_rad` (positive = from above).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrbitCamera {
    /// The point looked at, world metres.
    pub target_m: Vec3,
    /// Azimuth about world z, radians.
    pub yaw_rad: f32,
    /// Elevation, radians.
    pub pitch_rad: f32,
    /// Distance from the target, metres.
    pub distance_m: f32,
}

impl Default for OrbitCamera {
    /// Looks at a point 0.8 m above the floor (just above a 0.75 m table top) from 0.7 m,
    /// 35 deg above, from the front-left: a view of the objects on a table.
    fn default() -> Self {
        Self {
            target_m: Vec3::new(0.0, 0.05, 0.8),
            yaw_rad: -2.2,
            pitch_rad: 35f32.to_radians(),
            distance_m: 0.7,
        }
    }
}

impl OrbitCamera {
    /// Unit vector from the target to the eye.
    pub fn back(&self) -> Vec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        Vec3::new(cp * cy, cp * sy, sp)
    }

    /// The eye position, world metres.
    pub fn eye(&self) -> Vec3 {
        self.target_m + self.back() * self.distance_m
    }

    /// Turns about the target by a drag of `delta_px` (screen x right, y down): dragging right
    /// turns the scene to the right (the eye moves left about the target), dragging down
    /// raises the eye (more of the top is seen).
    pub fn orbit(&mut self, delta_px: Vec2, params: &CameraParams) {
        if !delta_px.is_finite() {
            return;
        }
        self.yaw_rad = (self.yaw_rad - delta_px.x * params.orbit_rad_per_px).rem_euclid(std::f32::consts::TAU);
        self.pitch_rad = (self.pitch_rad + delta_px.y * params.orbit_rad_per_px)
            .clamp(-params.pitch_limit_rad, params.pitch_limit_rad);
    }

    /// Moves the target so the scene under the cursor follows a drag of `delta_px`, for a
    /// viewport `viewport_height_px` tall (same unit as the drag).
    pub fn pan(&mut self, delta_px: Vec2, viewport_height_px: f32, params: &CameraParams) {
        if !(delta_px.is_finite() && viewport_height_px > 0.0) {
            return;
        }
        let metres_per_px = 2.0 * self.distance_m * (params.fov_y_rad * 0.5).tan() / viewport_height_px;
        let forward = -self.back();
        let right = forward.cross(Vec3::Z).normalize_or_zero();
        let up = right.cross(forward);
        self.target_m += (-right * delta_px.x + up * delta_px.y) * metres_per_px;
    }

    /// Zooms by a scroll of `scroll_px` (positive = towards the target).
    pub fn zoom(&mut self, scroll_px: f32, params: &CameraParams) {
        if !scroll_px.is_finite() {
            return;
        }
        self.distance_m =
            (self.distance_m * (-scroll_px * params.zoom_per_px).exp()).clamp(params.min_distance_m, params.max_distance_m);
    }

    /// Looks at `point_m`, keeping the direction and distance. Non-finite points are ignored.
    pub fn focus(&mut self, point_m: Vec3) {
        if point_m.is_finite() {
            self.target_m = point_m;
        }
    }

    /// Looks at the centre of the box `[lo_m, hi_m]` from far enough to see all of it.
    pub fn frame_bounds(&mut self, lo_m: Vec3, hi_m: Vec3, params: &CameraParams) {
        if !(lo_m.is_finite() && hi_m.is_finite()) {
            return;
        }
        self.target_m = (lo_m + hi_m) * 0.5;
        let radius_m = ((hi_m - lo_m) * 0.5).length();
        let fit_m = radius_m / (params.fov_y_rad * 0.5).sin();
        self.distance_m = fit_m.clamp(params.min_distance_m, params.max_distance_m);
    }

    /// The view for a viewport of aspect ratio `aspect` (width / height).
    pub fn render_view(&self, aspect: f32, params: &CameraParams) -> RenderView {
        let eye_m = self.eye();
        let view = glam::camera::rh::view::look_at_mat4(eye_m, self.target_m, Vec3::Z);
        let proj = perspective(params.fov_y_rad, aspect, params.near_m, params.far_m);
        RenderView { view, proj, eye_m, image_rect: None }
    }
}

/// A perspective matrix with its inputs made safe (glam asserts on degenerate values).
fn perspective(fov_y_rad: f32, aspect: f32, near_m: f32, far_m: f32) -> Mat4 {
    let fov = if fov_y_rad.is_finite() { fov_y_rad.clamp(1e-3, std::f32::consts::PI - 1e-3) } else { 1.0 };
    let aspect = if aspect.is_finite() && aspect > 0.0 { aspect } else { 1.0 };
    let near = if near_m.is_finite() && near_m > 0.0 { near_m } else { 1e-3 };
    let far = if far_m.is_finite() && far_m > near { far_m } else { near * 1e4 };
    glam::camera::rh::proj::directx::perspective(fov, aspect, near, far)
}

/// A rectangle in normalised viewport coordinates (0..1, top-left origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormRect {
    /// Top-left corner.
    pub min: Vec2,
    /// Bottom-right corner.
    pub max: Vec2,
}

/// Where a world point lands on the screen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScreenPoint {
    /// Position, viewport units from the top-left corner.
    pub pos: Vec2,
    /// Clip-space depth in [0, 1] (0 = near plane); smaller is nearer.
    pub depth: f32,
}

/// A camera ready to draw with: view and projection matrices and the eye.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderView {
    /// View space (y up, looking down -z) from world.
    pub view: Mat4,
    /// Clip from view space, depth in [0, 1].
    pub proj: Mat4,
    /// The eye, world metres.
    pub eye_m: Vec3,
    /// For the camera view: the part of the viewport the depth image covers (the rest is the
    /// letterbox added to keep the image undistorted).
    pub image_rect: Option<NormRect>,
}

impl RenderView {
    /// Clip from world.
    pub fn view_proj(&self) -> Mat4 {
        self.proj * self.view
    }

    /// Projects a world point into a viewport of `size`; `None` behind the eye, outside the
    /// near/far range or not finite. Points outside the viewport's sides are returned.
    pub fn project(&self, p_m: Vec3, size: Vec2) -> Option<ScreenPoint> {
        project_with(&self.view_proj(), p_m, size)
    }

    /// The ray through screen position `pos` of a viewport of `size`: origin on the near plane
    /// and unit direction, world metres. `None` if the matrices are singular.
    pub fn ray(&self, pos: Vec2, size: Vec2) -> Option<(Vec3, Vec3)> {
        if !(size.x > 0.0 && size.y > 0.0) {
            return None;
        }
        let inv = self.view_proj().inverse();
        let ndc = Vec2::new(pos.x / size.x * 2.0 - 1.0, 1.0 - pos.y / size.y * 2.0);
        let near = inv * Vec4::new(ndc.x, ndc.y, 0.0, 1.0);
        let far = inv * Vec4::new(ndc.x, ndc.y, 1.0, 1.0);
        if near.w.abs() < f32::EPSILON || far.w.abs() < f32::EPSILON {
            return None;
        }
        let (a, b) = (near.truncate() / near.w, far.truncate() / far.w);
        let dir = (b - a).normalize_or_zero();
        (a.is_finite() && dir != Vec3::ZERO).then_some((a, dir))
    }

    /// The world translation that keeps `anchor_m` under the cursor as it moves from `from_px`
    /// to `to_px` in a viewport of `size`: both cursor rays meet the plane through the anchor
    /// facing the eye, and the translation is the difference of the two hits. `None` when a ray
    /// misses the plane (parallel, or the anchor is behind the eye).
    pub fn drag_in_plane(&self, from_px: Vec2, to_px: Vec2, size: Vec2, anchor_m: Vec3) -> Option<Vec3> {
        let normal = (anchor_m - self.eye_m).normalize_or_zero();
        if normal == Vec3::ZERO || !anchor_m.is_finite() {
            return None;
        }
        let hit = |pos: Vec2| {
            let (o, d) = self.ray(pos, size)?;
            let along = d.dot(normal);
            if along <= f32::EPSILON {
                return None;
            }
            let t = (anchor_m - o).dot(normal) / along;
            (t > 0.0).then_some(o + d * t)
        };
        let moved = hit(to_px)? - hit(from_px)?;
        moved.is_finite().then_some(moved)
    }
}

/// [`RenderView::project`] with a precomputed clip-from-world matrix (the picking loop).
pub fn project_with(clip_from_world: &Mat4, p_m: Vec3, size: Vec2) -> Option<ScreenPoint> {
    let clip = *clip_from_world * p_m.extend(1.0);
    if clip.w.is_nan() || clip.w <= 0.0 {
        return None;
    }
    let ndc = clip.truncate() / clip.w;
    if !(ndc.is_finite() && (0.0..=1.0).contains(&ndc.z)) {
        return None;
    }
    let pos = Vec2::new((ndc.x + 1.0) * 0.5 * size.x, (1.0 - ndc.y) * 0.5 * size.y);
    Some(ScreenPoint { pos, depth: ndc.z })
}

/// The view through a pinhole camera at `world_from_camera` (x right, y down, z forward) for a
/// viewport of aspect `aspect` (width / height). The image frustum, from pixel edge `-0.5` to
/// `width - 0.5` (pixel centres at integers, as librealsense), is widened in one direction to
/// fill the viewport, so the picture is not stretched; [`RenderView::image_rect`] tells where
/// the image is.
pub fn camera_view(
    world_from_camera: &Isometry3,
    intrinsics: &Intrinsics,
    aspect: f32,
    params: &CameraParams,
) -> Option<RenderView> {
    intrinsics.validate().ok()?;
    let near = params.near_m.max(1e-4);
    let far = params.far_m.max(near * 2.0);
    // Frustum of the image at the near plane, in view space (y up).
    let (w, h) = (intrinsics.width_px as f32, intrinsics.height_px as f32);
    let left = (-0.5 - intrinsics.ppx_px) / intrinsics.fx_px * near;
    let right = (w - 0.5 - intrinsics.ppx_px) / intrinsics.fx_px * near;
    let top = (intrinsics.ppy_px + 0.5) / intrinsics.fy_px * near;
    let bottom = -(h - 0.5 - intrinsics.ppy_px) / intrinsics.fy_px * near;
    let aspect = if aspect.is_finite() && aspect > 0.0 { aspect } else { w / h };
    let (img_w, img_h) = (right - left, top - bottom);
    let (mut l, mut r, mut b, mut t) = (left, right, bottom, top);
    if img_w / img_h < aspect {
        let extra = (img_h * aspect - img_w) * 0.5;
        l -= extra;
        r += extra;
    } else {
        let extra = (img_w / aspect - img_h) * 0.5;
        b -= extra;
        t += extra;
    }
    let proj = glam::camera::rh::proj::directx::frustum(l, r, b, t, near, far);
    // View space from the camera's frame: flip y (down -> up) and z (forward -> -z).
    let view_from_camera = Mat4::from_scale(Vec3::new(1.0, -1.0, -1.0));
    let view = view_from_camera * world_from_camera.inverse().to_mat4();
    let image_rect = NormRect {
        min: Vec2::new((left - l) / (r - l), (t - top) / (t - b)),
        max: Vec2::new((right - l) / (r - l), (t - bottom) / (t - b)),
    };
    Some(RenderView { view, proj, eye_m: world_from_camera.translation_m, image_rect: Some(image_rect) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn a_point_dragged_in_the_plane_facing_the_eye_follows_the_cursor() {
        let params = CameraParams::default();
        let cam = OrbitCamera { target_m: Vec3::new(0.1, 0.2, 0.3), yaw_rad: 0.7, pitch_rad: 0.4, distance_m: 0.8 };
        let size = Vec2::new(640.0, 480.0);
        let view = cam.render_view(size.x / size.y, &params);
        let anchor = Vec3::new(0.15, 0.18, 0.32);
        let from = view.project(anchor, size).expect("in view").pos;
        let to = from + Vec2::new(37.0, -21.0);
        let moved = view.drag_in_plane(from, to, size, anchor).expect("a translation");
        let landed = view.project(anchor + moved, size).expect("still in view");
        assert!((landed.pos - to).length() < 0.05, "{landed:?} vs {to}");
        // The move stays in the plane facing the eye: no change of distance along the view.
        let normal = (anchor - view.eye_m).normalize();
        assert!(moved.dot(normal).abs() < 1e-5, "{moved}");
        // No drag, no move; an anchor behind the eye has no plane in front of it.
        assert!(view.drag_in_plane(from, from, size, anchor).is_some_and(|m| m.length() < 1e-6));
        let behind = view.eye_m + (view.eye_m - anchor);
        assert_eq!(view.drag_in_plane(from, to, size, behind), None);
    }

    #[test]
    fn orbit_camera_projects_known_points() {
        let params = CameraParams::default();
        let cam = OrbitCamera { target_m: Vec3::ZERO, yaw_rad: 0.0, pitch_rad: 0.0, distance_m: 1.0 };
        assert!((cam.eye() - Vec3::X).length() < 1e-6);
        let size = Vec2::new(400.0, 300.0);
        let view = cam.render_view(size.x / size.y, &params);
        let centre = view.project(Vec3::ZERO, size).unwrap();
        assert!(close(centre.pos.x, 200.0, 1e-3) && close(centre.pos.y, 150.0, 1e-3));
        // Looking from +x towards the origin with z up, +y is to the right and +z is up.
        let f = (size.y * 0.5) / (params.fov_y_rad * 0.5).tan();
        let right = view.project(Vec3::new(0.0, 0.1, 0.0), size).unwrap();
        assert!(close(right.pos.x, 200.0 + 0.1 * f, 1e-2), "{right:?}");
        let up = view.project(Vec3::new(0.0, 0.0, 0.1), size).unwrap();
        assert!(close(up.pos.y, 150.0 - 0.1 * f, 1e-2), "{up:?}");
        // Nearer points have smaller depth; points behind the eye are not projected.
        let nearer = view.project(Vec3::new(0.5, 0.0, 0.0), size).unwrap();
        assert!(nearer.depth < centre.depth);
        assert!(view.project(Vec3::new(2.0, 0.0, 0.0), size).is_none());
    }

    #[test]
    fn ray_goes_through_the_projected_point() {
        let params = CameraParams::default();
        let cam = OrbitCamera::default();
        let size = Vec2::new(640.0, 480.0);
        let view = cam.render_view(size.x / size.y, &params);
        let p = Vec3::new(0.1, -0.05, 0.75);
        let s = view.project(p, size).unwrap();
        let (o, d) = view.ray(s.pos, size).unwrap();
        let along = (p - o).dot(d);
        assert!((o + d * along - p).length() < 1e-4);
    }

    #[test]
    fn orbit_pan_zoom_behave() {
        let params = CameraParams::default();
        let mut cam = OrbitCamera { target_m: Vec3::ZERO, yaw_rad: 0.0, pitch_rad: 0.0, distance_m: 1.0 };
        cam.orbit(Vec2::new(0.0, 1e6), &params);
        assert!(close(cam.pitch_rad, params.pitch_limit_rad, 1e-6));
        cam.pitch_rad = 0.0;
        cam.zoom(1e6, &params);
        assert!(close(cam.distance_m, params.min_distance_m, 1e-6));
        cam.distance_m = 1.0;
        cam.zoom(100.0, &params);
        assert!(close(cam.distance_m, (-100.0 * params.zoom_per_px).exp(), 1e-5));
        // Panning right by the viewport height at distance 1 moves the target by the visible
        // height, towards the left of the screen (world -y from +x).
        let mut cam = OrbitCamera { target_m: Vec3::ZERO, yaw_rad: 0.0, pitch_rad: 0.0, distance_m: 1.0 };
        cam.pan(Vec2::new(300.0, 0.0), 300.0, &params);
        let visible = 2.0 * (params.fov_y_rad * 0.5).tan();
        assert!((cam.target_m - Vec3::new(0.0, -visible, 0.0)).length() < 1e-5, "{:?}", cam.target_m);
        cam.orbit(Vec2::new(f32::NAN, 0.0), &params);
        assert!(cam.yaw_rad.is_finite());
    }

    #[test]
    fn camera_view_matches_the_intrinsics() {
        let intr = Intrinsics::D435_424X240;
        let params = CameraParams::default();
        // A camera at (0, 0, 1) looking along world +x, image x along world -y, image y down.
        let rot = Quat::from_mat3(&glam::Mat3::from_cols(-Vec3::Y, -Vec3::Z, Vec3::X));
        let world_from_camera = Isometry3::new(rot, Vec3::new(0.0, 0.0, 1.0));
        let size = Vec2::new(intr.width_px as f32, intr.height_px as f32);
        let view = camera_view(&world_from_camera, &intr, size.x / size.y, &params).unwrap();
        for p_cam in [Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.05, -0.02, 0.25), Vec3::new(-0.1, 0.04, 0.5)] {
            let (u, v) = intr.project(p_cam).unwrap();
            let s = view.project(world_from_camera.transform_point(p_cam), size).unwrap();
            // Screen position `u + 0.5` is pixel u's centre (pixel edges at -0.5 in the
            // librealsense convention; at 0 on the screen).
            assert!(close(s.pos.x, u + 0.5, 1e-2) && close(s.pos.y, v + 0.5, 1e-2), "{p_cam} {s:?} {u} {v}");
        }
        let rect = view.image_rect.unwrap();
        assert!(rect.min.length() < 1e-5 && (rect.max - Vec2::ONE).length() < 1e-5);
        // A square viewport letterboxes the wide image top and bottom.
        let square = camera_view(&world_from_camera, &intr, 1.0, &params).unwrap().image_rect.unwrap();
        assert!(close(square.min.x, 0.0, 1e-5) && square.min.y > 0.1 && close(square.min.y + square.max.y, 1.0, 1e-4));
    }
}
