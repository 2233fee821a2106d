//! A synthetic scene for the shell and the viewport, with no devices: a table top with a box, a
//! can and a ball sampled as noisy points and coloured by segment, a fitted wireframe cylinder,
//! the paper's crop box in front of the camera, the camera and socket frames, the schematic hand,
//! and the depth image the camera would see (ray cast against the same analytic objects).
//!
//! Sizes: the table top is 75 cm high (a standard table); the can is 66 x 122 mm (a 330 ml
//! can), the ball 67 mm across (a tennis ball), the box 60 x 90 x 120 mm; the crop box is
//! 150 x 150 x 250 mm starting 115 mm in front of the camera (paper 2.3, facts.md).

use std::collections::BTreeMap;
use std::time::Duration;

use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::hand::GraspType;
use dorsal_core::rng::SeededRng;
use dorsal_core::{Intrinsics, Isometry3};
use glam::{Mat3, Quat, Vec3};

use super::app::{Backend, DepthImageRef, PanelId, Repaint};
use super::viewport::colors::{color_by_depth, color_by_segment, color_plain};
use super::viewport::meshes::{HandModelParams, hand_model};
use super::viewport::{
    SceneCamera, SceneFrame, SceneLine, SceneMarker, ScenePoint, SceneShape, ShapeKind, ViewportScene,
};

/// How the demo colours its points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorMode {
    /// By segment label.
    Segment,
    /// By depth along the camera's optical axis.
    Depth,
    /// One colour.
    Plain,
}

/// The demo's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemoParams {
    /// Points in the cloud (all four objects together). Default 30 000: a cluttered crop of the
    /// paper's scene after 2 mm voxels is a few thousand points, a raw 424 x 240 frame about
    /// 100 k; 30 k sits between and keeps the demo smooth on a software rasteriser.
    pub point_count: usize,
    /// Gaussian noise along the surface normal, metres. Default 1 mm: the D435's depth
    /// quantisation, which dominates its noise below 300 mm (facts.md).
    pub noise_m: f32,
    /// Seed of the sampling.
    pub seed: u64,
    /// Table top height, metres. Default 0.75.
    pub table_height_m: f32,
    /// Colour mode at start.
    pub color_mode: ColorMode,
    /// Wrist angle at start, radians (pronation positive). Default 30 deg.
    pub wrist_rad: f32,
    /// Aperture at start, millimetres. Default 80 mm (a palmar grasp of the 66 mm can with
    /// room to spare; robin adds 30 mm to the object size and stops within 10 mm).
    pub aperture_mm: f32,
    /// Grasp at start.
    pub grasp: GraspType,
    /// Aperture change per E/F key press, millimetres. Default 5 mm.
    pub key_step_mm: f32,
    /// Wrist animation speed, radians per second. Default 0.65 rad/s: about 12.5 rpm x 0.5,
    /// half the paper's limited wrist speed, so the motion is easy to follow.
    pub animate_rad_per_s: f32,
    /// Frame interval while animating. Default 33 ms (30 Hz).
    pub animate_interval: Duration,
    /// Far end of the depth colours, metres. Default 0.6 m: past the crop box's far side
    /// (0.365 m) and the table seen from the hand.
    pub max_depth_m: f32,
}

impl Default for DemoParams {
    fn default() -> Self {
        Self {
            point_count: 30_000,
            noise_m: 0.001,
            seed: 7,
            table_height_m: 0.75,
            color_mode: ColorMode::Segment,
            wrist_rad: 30f32.to_radians(),
            aperture_mm: 80.0,
            grasp: GraspType::Palmar,
            key_step_mm: 5.0,
            animate_rad_per_s: 0.65,
            animate_interval: Duration::from_millis(33),
            max_depth_m: 0.6,
        }
    }
}

/// Segment labels of the demo (5 for the table: its palette colour is a calm orange).
const TABLE: u32 = 5;
const BOX: u32 = 1;
const CAN: u32 = 2;
const BALL: u32 = 3;

/// The analytic objects (world metres, z up).
#[derive(Clone, Copy, Debug)]
struct Objects {
    table_z: f32,
    table_min: Vec3,
    table_max: Vec3,
    box_centre: Vec3,
    box_rot: Quat,
    box_dims: Vec3,
    can_base: Vec3,
    can_radius: f32,
    can_height: f32,
    ball_centre: Vec3,
    ball_radius: f32,
}

impl Objects {
    fn new(table_z: f32) -> Self {
        let box_dims = Vec3::new(0.060, 0.090, 0.120);
        Self {
            table_z,
            table_min: Vec3::new(-0.24, -0.08, table_z),
            table_max: Vec3::new(0.24, 0.28, table_z),
            box_centre: Vec3::new(-0.13, 0.13, table_z + box_dims.z * 0.5),
            box_rot: Quat::from_rotation_z(20f32.to_radians()),
            box_dims,
            can_base: Vec3::new(0.0, 0.10, table_z),
            can_radius: 0.033,
            can_height: 0.122,
            ball_centre: Vec3::new(0.12, 0.08, table_z + 0.0335),
            ball_radius: 0.0335,
        }
    }

    /// Nearest hit of a ray (unit direction) with the objects: distance along the ray.
    fn ray_cast(&self, o: Vec3, d: Vec3) -> Option<f32> {
        let mut best: Option<f32> = None;
        let mut take = |t: Option<f32>| {
            if let Some(t) = t
                && t > 0.0
                && best.is_none_or(|b| t < b)
            {
                best = Some(t);
            }
        };
        // Table top.
        if d.z.abs() > 1e-9 {
            let t = (self.table_z - o.z) / d.z;
            let p = o + d * t;
            let inside = p.x >= self.table_min.x && p.x <= self.table_max.x && p.y >= self.table_min.y && p.y <= self.table_max.y;
            take(inside.then_some(t));
        }
        // Ball.
        let oc = o - self.ball_centre;
        let b = oc.dot(d);
        let disc = b * b - (oc.length_squared() - self.ball_radius * self.ball_radius);
        if disc >= 0.0 {
            take(Some(-b - disc.sqrt()));
        }
        // Can: side (quadratic in xy) and top cap.
        let (oxy, dxy) = (o.truncate() - self.can_base.truncate(), d.truncate());
        let a = dxy.length_squared();
        if a > 1e-12 {
            let b = oxy.dot(dxy);
            let disc = b * b - a * (oxy.length_squared() - self.can_radius * self.can_radius);
            if disc >= 0.0 {
                let t = (-b - disc.sqrt()) / a;
                let z = o.z + d.z * t - self.can_base.z;
                take((0.0..=self.can_height).contains(&z).then_some(t));
            }
        }
        if d.z.abs() > 1e-9 {
            let t = (self.can_base.z + self.can_height - o.z) / d.z;
            let p = o + d * t;
            take(((p.truncate() - self.can_base.truncate()).length() <= self.can_radius).then_some(t));
        }
        // Box: slab test in its frame.
        let inv = self.box_rot.inverse();
        let (lo, ld) = (inv * (o - self.box_centre), inv * d);
        let half = self.box_dims * 0.5;
        let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
        for k in 0..3 {
            if ld[k].abs() < 1e-12 {
                if lo[k].abs() > half[k] {
                    t0 = f32::INFINITY;
                }
                continue;
            }
            let (ta, tb) = ((-half[k] - lo[k]) / ld[k], (half[k] - lo[k]) / ld[k]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        take((t0 <= t1).then_some(t0));
        best
    }
}

/// Samples `n` points on a surface given by `sample(rng) -> (point, normal)` with normal noise.
fn sample_surface(
    out: &mut Vec<(ScenePoint, u32)>,
    n: usize,
    label: u32,
    noise_m: f32,
    rng: &mut SeededRng,
    mut sample: impl FnMut(&mut SeededRng) -> (Vec3, Vec3),
) {
    for _ in 0..n {
        let (p, normal) = sample(rng);
        let p = p + normal * (rng.gaussian() as f32 * noise_m);
        out.push((ScenePoint { position_m: p.to_array(), color: [255; 4] }, label));
    }
}

fn uniform(rng: &mut SeededRng, lo: f32, hi: f32) -> f32 {
    rng.uniform_range(f64::from(lo), f64::from(hi)) as f32
}

fn sample_cloud(obj: &Objects, params: &DemoParams) -> Vec<(ScenePoint, u32)> {
    let n = params.point_count;
    // Share by visible area, roughly: table half, the three objects the rest.
    let (n_box, n_can, n_ball) = (n * 3 / 20, n * 3 / 20, n / 10);
    let n_table = n - n_box - n_can - n_ball;
    let mut rng = SeededRng::new(params.seed);
    let mut out = Vec::with_capacity(n);
    let noise = params.noise_m;
    sample_surface(&mut out, n_table, TABLE, noise, &mut rng, |r| {
        let p = Vec3::new(
            uniform(r, obj.table_min.x, obj.table_max.x),
            uniform(r, obj.table_min.y, obj.table_max.y),
            obj.table_z,
        );
        (p, Vec3::Z)
    });
    let d = obj.box_dims;
    // Five faces (not the bottom), picked by area.
    let faces = [(0usize, 1.0f32), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0)];
    let area = |k: usize| (d[(k + 1) % 3] * d[(k + 2) % 3]).abs();
    let total: f32 = faces.iter().map(|&(k, _)| area(k)).sum();
    sample_surface(&mut out, n_box, BOX, noise, &mut rng, |r| {
        let mut pick = uniform(r, 0.0, total);
        let mut face = faces[faces.len() - 1];
        for &f in &faces {
            if pick < area(f.0) {
                face = f;
                break;
            }
            pick -= area(f.0);
        }
        let (k, s) = face;
        let mut local = Vec3::ZERO;
        local[k] = s * d[k] * 0.5;
        local[(k + 1) % 3] = uniform(r, -0.5, 0.5) * d[(k + 1) % 3];
        local[(k + 2) % 3] = uniform(r, -0.5, 0.5) * d[(k + 2) % 3];
        let mut normal = Vec3::ZERO;
        normal[k] = s;
        (obj.box_centre + obj.box_rot * local, obj.box_rot * normal)
    });
    let side_area = std::f32::consts::TAU * obj.can_radius * obj.can_height;
    let cap_area = std::f32::consts::PI * obj.can_radius * obj.can_radius;
    sample_surface(&mut out, n_can, CAN, noise, &mut rng, |r| {
        let a = uniform(r, 0.0, std::f32::consts::TAU);
        let dir = Vec3::new(a.cos(), a.sin(), 0.0);
        if uniform(r, 0.0, side_area + cap_area) < side_area {
            (obj.can_base + dir * obj.can_radius + Vec3::Z * uniform(r, 0.0, obj.can_height), dir)
        } else {
            let rad = obj.can_radius * uniform(r, 0.0, 1.0).sqrt();
            (obj.can_base + dir * rad + Vec3::Z * obj.can_height, Vec3::Z)
        }
    });
    sample_surface(&mut out, n_ball, BALL, noise, &mut rng, |r| {
        // Uniform on the upper 90 % of the ball (the part touching the table is hidden).
        let z = uniform(r, -0.8, 1.0);
        let a = uniform(r, 0.0, std::f32::consts::TAU);
        let s = (1.0 - z * z).max(0.0).sqrt();
        let n = Vec3::new(s * a.cos(), s * a.sin(), z);
        (obj.ball_centre + n * obj.ball_radius, n)
    });
    out
}

/// A frame looking from `eye` towards `target` with the camera convention (x right, y down,
/// z forward) and world z up.
fn looking_at(eye: Vec3, target: Vec3) -> Isometry3 {
    let z = (target - eye).try_normalize().unwrap_or(Vec3::Y);
    let down = (-Vec3::Z - z * (-Vec3::Z).dot(z)).try_normalize().unwrap_or_else(|| z.any_orthonormal_vector());
    let x = down.cross(z);
    Isometry3::new(Quat::from_mat3(&Mat3::from_cols(x, down, z)), eye)
}

/// The demo backend.
#[derive(Debug)]
pub struct DemoBackend {
    params: DemoParams,
    objects: Objects,
    world_from_socket: Isometry3,
    hand_params: HandModelParams,
    mount: CameraMount,
    intrinsics: Intrinsics,
    labels: Vec<u32>,
    scene: ViewportScene,
    depth_mm: Vec<u16>,
    /// Current wrist angle, radians.
    pub wrist_rad: f32,
    /// Current aperture, millimetres.
    pub aperture_mm: f32,
    /// Current grasp.
    pub grasp: GraspType,
    /// Current colour mode.
    pub color_mode: ColorMode,
    /// Whether the wrist turns by itself.
    pub animate: bool,
    animate_phase_rad: f32,
    last_time_s: Option<f64>,
    /// How many times STOP was pressed.
    pub stop_count: u32,
    last_key: Option<egui::Key>,
    dirty_hand: bool,
    dirty_colors: bool,
}

impl DemoBackend {
    /// The demo scene for `params`.
    pub fn new(params: DemoParams) -> Self {
        let objects = Objects::new(params.table_height_m);
        // The forearm comes from the front-left, 18 cm above the table, aiming at the can.
        let world_from_socket = looking_at(
            Vec3::new(-0.05, -0.26, params.table_height_m + 0.18),
            objects.can_base + Vec3::Z * (objects.can_height * 0.5),
        );
        let cloud = sample_cloud(&objects, &params);
        let labels = cloud.iter().map(|&(_, l)| l).collect();
        let points = cloud.into_iter().map(|(p, _)| p).collect();
        let label_names =
            BTreeMap::from([(TABLE, "table".to_owned()), (BOX, "box".to_owned()), (CAN, "can".to_owned()), (BALL, "ball".to_owned())]);
        let scene = ViewportScene { generation: 1, points, label_names, overlay_generation: 1, ..Default::default() };
        let mut demo = Self {
            params,
            objects,
            world_from_socket,
            hand_params: HandModelParams::default(),
            mount: CameraMount::default(),
            intrinsics: Intrinsics::D435_424X240,
            labels,
            scene,
            depth_mm: Vec::new(),
            wrist_rad: params.wrist_rad,
            aperture_mm: params.aperture_mm,
            grasp: params.grasp,
            color_mode: params.color_mode,
            animate: false,
            animate_phase_rad: 0.0,
            last_time_s: None,
            stop_count: 0,
            last_key: None,
            dirty_hand: true,
            dirty_colors: true,
        };
        demo.scene.point_labels = demo.labels.clone();
        demo.refresh();
        demo
    }

    /// The camera pose for the current wrist angle.
    pub fn world_from_camera(&self) -> Isometry3 {
        self.world_from_socket * socket_from_camera(self.wrist_rad, &self.hand_params.wrist_range, &self.mount)
    }

    /// The last key the demo received.
    pub fn last_key(&self) -> Option<egui::Key> {
        self.last_key
    }

    fn refresh(&mut self) {
        if self.dirty_hand {
            self.rebuild_overlay();
            self.render_depth();
            if self.color_mode == ColorMode::Depth {
                self.dirty_colors = true;
            }
            self.dirty_hand = false;
        }
        if self.dirty_colors {
            let cam = self.world_from_camera();
            let points = &mut self.scene.points;
            match self.color_mode {
                ColorMode::Segment => color_by_segment(points, &self.labels),
                ColorMode::Depth => color_by_depth(
                    points,
                    cam.translation_m,
                    cam.transform_vector(Vec3::Z),
                    0.0,
                    self.params.max_depth_m,
                ),
                ColorMode::Plain => color_plain(points, [200, 200, 200, 255]),
            }
            self.scene.generation += 1;
            self.dirty_colors = false;
        }
    }

    fn rebuild_overlay(&mut self) {
        let o = &self.objects;
        let world_from_camera = self.world_from_camera();
        let range = WristRange::default();
        let hand = hand_model(&self.world_from_socket, self.wrist_rad, self.aperture_mm, self.grasp, &self.hand_params);
        let world_from_hand = self.world_from_socket
            * Isometry3::from_rotation(Quat::from_rotation_z(range.clamp(self.wrist_rad) - range.pronation_max_rad));
        let mut shapes = hand;
        // The fitted model of the can: a little off, as RANSAC fits are (facts.md: small
        // cylinders come out about 1 cm large; here 2 mm radius, 4 mm length, 1.5 mm offset).
        shapes.push(SceneShape {
            kind: ShapeKind::Cylinder {
                center_m: o.can_base + Vec3::new(0.0015, -0.001, o.can_height * 0.5 + 0.002),
                axis: Vec3::new(0.02, 0.0, 1.0),
                radius_m: o.can_radius + 0.002,
                length_m: o.can_height + 0.004,
            },
            color: [255, 255, 255, 255],
            wireframe: true,
        });
        // The crop box in the camera frame (paper 2.3).
        let crop_centre = world_from_camera.transform_point(Vec3::new(0.0, 0.0, 0.115 + 0.125));
        shapes.push(SceneShape {
            kind: ShapeKind::Box {
                center_m: crop_centre,
                axes: [Vec3::X, Vec3::Y, Vec3::Z].map(|a| world_from_camera.transform_vector(a)),
                dims_m: Vec3::new(0.150, 0.150, 0.250),
            },
            color: [255, 200, 60, 255],
            wireframe: true,
        });
        // A translucent table slab under the points, so the table reads as a surface.
        shapes.push(SceneShape {
            kind: ShapeKind::Quad {
                corners_m: [
                    Vec3::new(o.table_min.x, o.table_min.y, o.table_z - 0.002),
                    Vec3::new(o.table_max.x, o.table_min.y, o.table_z - 0.002),
                    Vec3::new(o.table_max.x, o.table_max.y, o.table_z - 0.002),
                    Vec3::new(o.table_min.x, o.table_max.y, o.table_z - 0.002),
                ],
            },
            color: [120, 100, 80, 90],
            wireframe: false,
        });
        // Segment centroids.
        let mut sums: BTreeMap<u32, (Vec3, usize)> = BTreeMap::new();
        for (p, &l) in self.scene.points.iter().zip(&self.labels) {
            let e = sums.entry(l).or_insert((Vec3::ZERO, 0));
            e.0 += p.position();
            e.1 += 1;
        }
        let markers = sums
            .into_iter()
            .filter(|&(l, (_, n))| l != TABLE && n > 0)
            .map(|(_, (s, n))| SceneMarker { position_m: s / n as f32, radius_m: 0.004, color: [255, 255, 255, 255] })
            .collect();
        let lines = vec![SceneLine {
            a_m: world_from_camera.translation_m,
            b_m: world_from_camera.transform_point(Vec3::new(0.0, 0.0, 0.365)),
            color: [255, 200, 60, 255],
        }];
        self.scene.shapes = shapes;
        self.scene.markers = markers;
        self.scene.lines = lines;
        self.scene.frames = vec![
            SceneFrame { world_from_frame: world_from_camera, size_m: 0.05, label: "camera".to_owned() },
            SceneFrame { world_from_frame: self.world_from_socket, size_m: 0.05, label: "socket".to_owned() },
        ];
        self.scene.world_from_hand = Some(world_from_hand);
        self.scene.depth_camera = Some(SceneCamera { world_from_camera, intrinsics: self.intrinsics });
        self.scene.overlay_generation += 1;
    }

    /// Ray-casts the analytic objects through every pixel of the camera (millimetre counts,
    /// 0 = nothing within the depth range).
    fn render_depth(&mut self) {
        let intr = self.intrinsics;
        let cam = self.world_from_camera();
        let max_mm = f32::from(u16::MAX);
        self.depth_mm.clear();
        for v in 0..intr.height_px {
            for u in 0..intr.width_px {
                let ray_cam = intr.deproject(u as f32, v as f32, 1.0);
                let d = cam.transform_vector(ray_cam.normalize());
                let z_mm = self
                    .objects
                    .ray_cast(cam.translation_m, d)
                    .map(|t| (d * t).dot(cam.transform_vector(Vec3::Z)) * 1e3)
                    .filter(|z| *z > 0.0 && *z < max_mm)
                    .map_or(0, |z| z.round() as u16);
                self.depth_mm.push(z_mm);
            }
        }
    }
}

impl Backend for DemoBackend {
    fn update(&mut self, ctx: &egui::Context) -> Repaint {
        let now = ctx.input(|i| i.time);
        let dt = self.last_time_s.map_or(0.0, |t| (now - t).max(0.0)) as f32;
        self.last_time_s = Some(now);
        let mut repaint = Repaint::OnInput;
        if self.animate {
            let r = self.hand_params.wrist_range;
            self.animate_phase_rad = (self.animate_phase_rad + dt * self.params.animate_rad_per_s)
                .rem_euclid(std::f32::consts::TAU);
            // Sweep the whole range: centre + half-span * sin(phase).
            let centre = (r.pronation_max_rad - r.supination_max_rad) * 0.5;
            self.wrist_rad = centre + r.span_rad() * 0.5 * self.animate_phase_rad.sin();
            self.dirty_hand = true;
            repaint = Repaint::After(self.params.animate_interval);
        }
        if self.dirty_hand || self.dirty_colors {
            self.refresh();
        }
        repaint
    }

    fn scene(&self) -> &ViewportScene {
        &self.scene
    }

    fn depth_image(&self) -> Option<DepthImageRef<'_>> {
        Some(DepthImageRef {
            width_px: self.intrinsics.width_px as usize,
            height_px: self.intrinsics.height_px as usize,
            z16: &self.depth_mm,
            max_depth_mm: self.params.max_depth_m * 1e3,
        })
    }

    fn panels(&self) -> Vec<PanelId> {
        vec![PanelId::Source, PanelId::Hand]
    }

    fn panel_ui(&mut self, ui: &mut egui::Ui, panel: PanelId) {
        match panel {
            PanelId::Source => {
                ui.label("Synthetic demo scene");
                ui.label(format!("{} points, 4 segments", self.scene.points.len()));
                ui.label("Colour points by");
                let before = self.color_mode;
                ui.radio_value(&mut self.color_mode, ColorMode::Segment, "Segment");
                ui.radio_value(&mut self.color_mode, ColorMode::Depth, "Depth");
                ui.radio_value(&mut self.color_mode, ColorMode::Plain, "Plain");
                if self.color_mode != before {
                    self.dirty_colors = true;
                }
            }
            PanelId::Hand => {
                let r = self.hand_params.wrist_range;
                let mut wrist_deg = self.wrist_rad.to_degrees();
                let wrist = ui.add(
                    egui::Slider::new(&mut wrist_deg, -r.supination_max_rad.to_degrees()..=r.pronation_max_rad.to_degrees())
                        .text("wrist deg"),
                );
                if wrist.changed() {
                    self.wrist_rad = wrist_deg.to_radians();
                    self.dirty_hand = true;
                }
                let max = self.grasp.max_aperture_mm();
                if ui.add(egui::Slider::new(&mut self.aperture_mm, 0.0..=max).text("aperture mm")).changed() {
                    self.dirty_hand = true;
                }
                ui.horizontal(|ui| {
                    for g in GraspType::ALL {
                        if ui.radio_value(&mut self.grasp, g, g.name()).changed() {
                            self.aperture_mm = self.aperture_mm.min(self.grasp.max_aperture_mm());
                            self.dirty_hand = true;
                        }
                    }
                });
                ui.checkbox(&mut self.animate, "Turn the wrist");
                ui.weak("E / F: open / close");
            }
            _ => {}
        }
    }

    fn stop(&mut self) {
        self.animate = false;
        self.stop_count += 1;
    }

    fn on_key(&mut self, key: egui::Key, pressed: bool, _modifiers: egui::Modifiers) {
        if !pressed {
            return;
        }
        self.last_key = Some(key);
        let step = match key {
            egui::Key::E => self.params.key_step_mm,
            egui::Key::F => -self.params.key_step_mm,
            _ => return,
        };
        self.aperture_mm = (self.aperture_mm + step).clamp(0.0, self.grasp.max_aperture_mm());
        self.dirty_hand = true;
    }

    fn status(&self) -> String {
        let mut s = format!(
            "Demo | wrist {:.0} deg | aperture {:.0} mm | {}",
            self.wrist_rad.to_degrees(),
            self.aperture_mm,
            self.grasp
        );
        if self.stop_count > 0 {
            s.push_str(" | STOPPED");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_is_deterministic_and_labelled() {
        let a = DemoBackend::new(DemoParams { point_count: 2000, ..Default::default() });
        let b = DemoBackend::new(DemoParams { point_count: 2000, ..Default::default() });
        assert_eq!(a.scene.points, b.scene.points);
        assert_eq!(a.scene.points.len(), 2000);
        assert_eq!(a.scene.point_labels.len(), 2000);
        assert!(a.scene.point_labels.contains(&BALL));
        assert_eq!(a.scene.markers.len(), 3);
        assert!(a.scene.depth_camera.is_some() && a.scene.world_from_hand.is_some());
    }

    #[test]
    fn camera_sees_the_table_and_the_can() {
        let demo = DemoBackend::new(DemoParams { point_count: 1000, ..Default::default() });
        let intr = demo.intrinsics;
        assert_eq!(demo.depth_mm.len(), intr.pixel_count());
        let valid = demo.depth_mm.iter().filter(|&&z| z > 0).count();
        assert!(valid > intr.pixel_count() / 4, "{valid} pixels with depth");
        // The optical axis is aimed at the can's middle: the centre pixel sees it at about the
        // socket-to-can distance.
        let centre = demo.depth_mm[(intr.height_px / 2 * intr.width_px + intr.width_px / 2) as usize];
        assert!((150..400).contains(&centre), "{centre} mm");
    }

    #[test]
    fn ray_cast_hits_the_ball_from_above() {
        let o = Objects::new(0.75);
        let t = o.ray_cast(o.ball_centre + Vec3::Z, -Vec3::Z).unwrap();
        assert!((t - (1.0 - o.ball_radius)).abs() < 1e-5);
    }

    #[test]
    fn keys_open_and_close() {
        let mut demo = DemoBackend::new(DemoParams { point_count: 100, ..Default::default() });
        let a0 = demo.aperture_mm;
        demo.on_key(egui::Key::E, true, egui::Modifiers::NONE);
        assert!((demo.aperture_mm - (a0 + 5.0)).abs() < 1e-4);
        demo.on_key(egui::Key::F, true, egui::Modifiers::NONE);
        demo.on_key(egui::Key::F, false, egui::Modifiers::NONE);
        assert!((demo.aperture_mm - a0).abs() < 1e-4);
    }
}
