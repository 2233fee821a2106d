//! The fits on simulated captures of the Table 1 objects (paper; `shared/reference/table1.json`)
//! in their Phase I/II placements: right model kind and grasping dimension (diameter, or the
//! width of the aimed cuboid face).
//!
//! Each frame: a random wrist angle in the paper's range, the object on the socket Z axis
//! (the aiming ray) 170-280 mm from the camera with a few millimetres of aiming error, a
//! forearm tilt and an object yaw; D435 noise for the distance (0.3-0.7 mm), 1 mm quantisation,
//! the paper's crop box, 2 mm voxels, PCA normals. Cuboid poses are kept when the ray enters
//! the Table 1 approach face of the true box. The segment is the object alone (segmentation is
//! another stage). Object 14 (the wallet, "cylinder" in Table 1, 26 x 100 x 200 mm) is left
//! out: it is neither a box nor a cylinder, so no model kind is "right" for it.
//!
//! `FIT_FRAMES` (default 40) sets the frames per object; run with `--nocapture` for the table
//! (`FIT_DEBUG=1` also prints wrong-model frames and grasp-size errors over 5 mm).
//!
//! Note: the camera sits 35 mm off the aiming axis (`CameraMount`), so the paper's 150 mm crop
//! box sometimes cuts the 91 mm face of object 01; those frames measure the visible width
//! (76-86 mm), which counts as error here.

mod fit_common;

use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::geometry::Isometry3;
use dorsal_core::perception::aimed_face::{AimedFaceParams, aimed_face};
use dorsal_core::perception::fit::{FitParams, fit_primitives};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{Cuboid, ModelKind, Primitive};
use fit_common::{Sensor, Solid, block, capture, d435_noise_m, median_p90};
use glam::{Quat, Vec3};

#[derive(Clone, Copy, Debug)]
enum Placement {
    /// Long axis vertical (world up = socket -y), approached from the front or side.
    Vertical,
    /// Long axis horizontal across the view, approached from above.
    HorizontalTop,
}

#[derive(Clone, Copy, Debug)]
enum Shape {
    Ball { diameter_mm: f32 },
    Can { diameter_mm: f32, length_mm: f32 },
    /// Edges along the object's local x, y (the long axis when vertical), z (towards the camera).
    Box { dims_mm: [f32; 3] },
}

#[derive(Clone, Copy, Debug)]
struct Object {
    id: u32,
    tag: &'static str,
    shape: Shape,
    placement: Placement,
    grasp_mm: f32,
}

const OBJECTS: [Object; 15] = [
    Object { id: 1, tag: "box_rs_front", shape: Shape::Box { dims_mm: [91.0, 143.0, 52.0] }, placement: Placement::Vertical, grasp_mm: 91.0 },
    Object { id: 2, tag: "cap_wd_spray", shape: Shape::Can { diameter_mm: 34.0, length_mm: 27.0 }, placement: Placement::Vertical, grasp_mm: 34.0 },
    Object { id: 3, tag: "can_wd_spray", shape: Shape::Can { diameter_mm: 53.0, length_mm: 132.0 }, placement: Placement::Vertical, grasp_mm: 53.0 },
    Object { id: 4, tag: "ball_deo_rolon", shape: Shape::Ball { diameter_mm: 33.0 }, placement: Placement::HorizontalTop, grasp_mm: 33.0 },
    Object { id: 5, tag: "tube_paper", shape: Shape::Can { diameter_mm: 31.0, length_mm: 300.0 }, placement: Placement::Vertical, grasp_mm: 31.0 },
    Object { id: 6, tag: "can_potato_chips", shape: Shape::Can { diameter_mm: 75.0, length_mm: 230.0 }, placement: Placement::HorizontalTop, grasp_mm: 75.0 },
    Object { id: 7, tag: "box_slim_white", shape: Shape::Box { dims_mm: [34.0, 175.0, 67.0] }, placement: Placement::Vertical, grasp_mm: 34.0 },
    Object { id: 8, tag: "box_rs_top", shape: Shape::Box { dims_mm: [52.0, 143.0, 91.0] }, placement: Placement::HorizontalTop, grasp_mm: 52.0 },
    Object { id: 9, tag: "bottle_pepsi_transp", shape: Shape::Can { diameter_mm: 63.0, length_mm: 55.0 }, placement: Placement::Vertical, grasp_mm: 63.0 },
    Object { id: 10, tag: "ball_yarn", shape: Shape::Ball { diameter_mm: 85.0 }, placement: Placement::HorizontalTop, grasp_mm: 85.0 },
    Object { id: 11, tag: "mini_milk_carton", shape: Shape::Box { dims_mm: [55.0, 95.0, 55.0] }, placement: Placement::Vertical, grasp_mm: 55.0 },
    Object { id: 12, tag: "ball_blue", shape: Shape::Ball { diameter_mm: 65.0 }, placement: Placement::HorizontalTop, grasp_mm: 65.0 },
    Object { id: 13, tag: "box_brufen_pills", shape: Shape::Box { dims_mm: [101.0, 25.0, 65.0] }, placement: Placement::Vertical, grasp_mm: 25.0 },
    Object { id: 15, tag: "box_matches", shape: Shape::Box { dims_mm: [17.0, 58.0, 36.0] }, placement: Placement::Vertical, grasp_mm: 17.0 },
    Object { id: 16, tag: "cap_deo_transp", shape: Shape::Ball { diameter_mm: 38.0 }, placement: Placement::HorizontalTop, grasp_mm: 38.0 },
];

fn kind_of(shape: Shape) -> ModelKind {
    match shape {
        Shape::Ball { .. } => ModelKind::Sphere,
        Shape::Can { .. } => ModelKind::Cylinder,
        Shape::Box { .. } => ModelKind::Cuboid,
    }
}

/// One simulated frame: the solid in the camera frame, the socket transform, the truth box.
struct Frame {
    solid: Solid,
    socket_from_camera: Isometry3,
    camera_distance_m: f32,
}

fn make_frame(obj: &Object, rng: &mut SeededRng) -> Frame {
    let range = WristRange::default();
    let wrist = rng.uniform_range(-f64::from(range.supination_max_rad), f64::from(range.pronation_max_rad)) as f32;
    let socket_from_camera = socket_from_camera(wrist, &range, &CameraMount::default());
    let camera_from_socket = socket_from_camera.inverse();
    let mount = CameraMount::default();
    let camera_distance = rng.uniform_range(0.17, 0.28) as f32;
    // Centre on the socket z axis, with aiming error, in the socket frame.
    let aim_error = Vec3::new(rng.uniform_range(-0.006, 0.006) as f32, rng.uniform_range(-0.006, 0.006) as f32, 0.0);
    let center_socket = Vec3::new(0.0, 0.0, mount.offset_m.z + camera_distance) + aim_error;
    // Object orientation in the socket frame: local y is the long axis, local -z faces the hand.
    let base = match obj.placement {
        // Local y along socket y (world vertical); yaw about it, then a forearm pitch.
        Placement::Vertical => {
            let yaw = rng.uniform_range(-0.6, 0.6) as f32;
            let pitch = rng.uniform_range(-0.45, 0.15) as f32;
            Quat::from_rotation_x(pitch) * Quat::from_rotation_y(yaw)
        }
        // Lying across the view, seen from above: local y in the socket xy plane at any angle.
        Placement::HorizontalTop => {
            let spin = rng.uniform_range(0.0, std::f64::consts::PI) as f32;
            let tilt = rng.uniform_range(-0.3, 0.3) as f32;
            Quat::from_rotation_x(tilt) * Quat::from_rotation_z(spin)
        }
    };
    let to_camera = |p: Vec3| camera_from_socket.transform_point(p);
    let rot_camera = camera_from_socket.rotation * base;
    let center = to_camera(center_socket);
    let solid = match obj.shape {
        Shape::Ball { diameter_mm } => Solid::Ball { center, radius: diameter_mm / 2000.0 },
        Shape::Can { diameter_mm, length_mm } => {
            Solid::Can { center, axis: rot_camera * Vec3::Y, radius: diameter_mm / 2000.0, length: length_mm / 1000.0 }
        }
        Shape::Box { dims_mm } => Solid::Block(block(center, rot_camera, dims_mm.map(|d| d / 1000.0))),
    };
    Frame { solid, socket_from_camera, camera_distance_m: center.z }
}

fn truth_width_mm(b: &Cuboid, t: &Isometry3) -> Option<f32> {
    aimed_face(b, t, &AimedFaceParams::default()).map(|f| f.width_m * 1000.0)
}

/// The grasping dimension of the fitted model of the right kind, millimetres.
fn fitted_grasp_mm(p: &Primitive, t: &Isometry3) -> Option<f32> {
    match p {
        Primitive::Sphere(s) => Some(s.diameter_m() * 1000.0),
        Primitive::Cylinder(c) => Some(c.diameter_m() * 1000.0),
        Primitive::Cuboid(b) => truth_width_mm(b, t),
    }
}

#[derive(Default)]
struct Tally {
    frames: usize,
    right: usize,
    errors_mm: Vec<f32>,
    confusions: Vec<(ModelKind, usize)>,
    points: Vec<usize>,
    fit_ms: Vec<f32>,
    rms_mm: Vec<f32>,
}

#[test]
fn table1_objects_get_the_right_model_and_size() {
    let frames: usize = std::env::var("FIT_FRAMES").ok().and_then(|s| s.parse().ok()).unwrap_or(40);
    let params = FitParams::default();
    let mut all_errors = Vec::new();
    let (mut total, mut right) = (0usize, 0usize);
    let mut report = String::new();
    for obj in &OBJECTS {
        let mut rng = SeededRng::new(1000 + u64::from(obj.id));
        let mut tally = Tally::default();
        let want = kind_of(obj.shape);
        while tally.frames < frames {
            let frame = make_frame(obj, &mut rng);
            if let Solid::Block(b) = frame.solid {
                // Keep poses where the ray enters the approach face of Table 1.
                if truth_width_mm(&b, &frame.socket_from_camera).is_none_or(|w| (w - obj.grasp_mm).abs() > 0.01) {
                    continue;
                }
            }
            let sensor = Sensor { noise_m: d435_noise_m(frame.camera_distance_m), ..Sensor::default() };
            let cap = capture(&[frame.solid], 0, &sensor, &mut rng);
            let report_fit = fit_primitives(&cap.points, &cap.normals, &params, rng.next_u64(), false);
            tally.frames += 1;
            tally.points.push(cap.points.len());
            tally.fit_ms.push(report_fit.fit_ms);
            let chosen = report_fit.best_fit().map(|f| f.primitive.kind());
            if chosen == Some(want) {
                tally.right += 1;
            } else if let Some(k) = chosen {
                if std::env::var("FIT_DEBUG").is_ok() {
                    let brief: Vec<String> = report_fit
                        .fits
                        .iter()
                        .map(|f| {
                            let size = match f.primitive {
                                Primitive::Sphere(s) => format!("d {:.1}", s.diameter_m() * 1e3),
                                Primitive::Cylinder(c) => format!("d {:.1} l {:.1}", c.diameter_m() * 1e3, c.length_m * 1e3),
                                Primitive::Cuboid(b) => format!("{:.1?}", b.dims_m.map(|d| d * 1e3)),
                            };
                            format!("{} {size} score {:.3} rms {:.2}", f.primitive.kind(), f.score, f.rms_m * 1e3)
                        })
                        .collect();
                    println!("{} wrong ({} points): {brief:?}", obj.tag, cap.points.len());
                }
                match tally.confusions.iter_mut().find(|(c, _)| *c == k) {
                    Some(e) => e.1 += 1,
                    None => tally.confusions.push((k, 1)),
                }
            }
            if let Some(f) = report_fit.fit_of(want) {
                tally.rms_mm.push(f.rms_m * 1000.0);
            }
            if let Some(g) = report_fit.fit_of(want).and_then(|f| fitted_grasp_mm(&f.primitive, &frame.socket_from_camera)) {
                if let (true, Solid::Block(b), Some(Primitive::Cuboid(fb))) = (
                    std::env::var("FIT_DEBUG").is_ok() && (g - obj.grasp_mm).abs() > 5.0,
                    frame.solid,
                    report_fit.fit_of(want).map(|f| f.primitive),
                ) {
                    let t = &frame.socket_from_camera;
                    let face = |c: &Cuboid| {
                        aimed_face(c, t, &AimedFaceParams::default())
                            .map(|f| (f.width_m * 1e3, f.length_m * 1e3, f.normal.get().dot(Vec3::Z)))
                    };
                    println!(
                        "{} big error {:.1} mm ({} points): truth face {:?} fitted dims {:?} face {:?}",
                        obj.tag,
                        g - obj.grasp_mm,
                        cap.points.len(),
                        face(&b),
                        fb.dims_m.map(|d| d * 1e3),
                        face(&fb)
                    );
                }
                tally.errors_mm.push(g - obj.grasp_mm);
            } else {
                tally.errors_mm.push(f32::INFINITY);
            }
        }
        let abs: Vec<f32> = tally.errors_mm.iter().map(|e| e.abs()).collect();
        let (med, p90) = median_p90(&abs);
        let finite: Vec<f32> = tally.errors_mm.iter().copied().filter(|e| e.is_finite()).collect();
        let bias = finite.iter().sum::<f32>() / finite.len().max(1) as f32;
        let worst = abs.iter().copied().fold(0.0f32, f32::max);
        let (pts_med, _) = median_p90(&tally.points.iter().map(|&n| n as f32).collect::<Vec<_>>());
        let (ms_med, _) = median_p90(&tally.fit_ms);
        let (rms_med, _) = median_p90(&tally.rms_mm);
        report.push_str(&format!(
            "{:02} {:<20} {:<8} right {:>3}/{:<3} {:?}  |err| median {:.2} p90 {:.2} max {:.1} bias {:+.2} mm  rms {:.2} mm  points {:.0}  fit {:.2} ms (debug)\n",
            obj.id, obj.tag, want.name(), tally.right, tally.frames, tally.confusions, med, p90, worst, bias, rms_med, pts_med, ms_med
        ));
        total += tally.frames;
        right += tally.right;
        all_errors.extend(abs);
    }
    let (med, p90) = median_p90(&all_errors);
    let accuracy = right as f32 / total as f32;
    report.push_str(&format!(
        "ALL right kind {right}/{total} = {:.2} %, grasp-dimension |error| median {med:.2} mm, p90 {p90:.2} mm\n",
        100.0 * accuracy
    ));
    println!("{report}");
    assert!(accuracy >= 0.99, "right model on {:.2} % of frames\n{report}", 100.0 * accuracy);
    assert!(med <= 2.0 && p90 <= 5.0, "grasp-dimension error median {med} p90 {p90}\n{report}");
}
