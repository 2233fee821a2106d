//! Robustness: the target segment as an imperfect segmentation leaves it. The object rests on
//! a table seen by a camera looking down 20-60 deg; the segment takes the table points within
//! 0-10 mm of the object (the contact region; cases where that is over 30 % of the segment are
//! skipped as failed segmentations) and up to 8 % of scattered points (neighbours, flying
//! pixels). Over 60 deterministic scenes per kind (`FIT_ROBUST_SCENES` for more; run with
//! `--nocapture` for the table), the right model kind must win on at least 97 % and the grasp
//! size (the diameter, or the aimed face's width) must be within 3 mm on at least 95 %. A table
//! under a lying can is within the inlier distance of the can over a band of `+-sqrt(2 r t)`
//! along the contact line and pulls the diameter by up to 3 mm when the segment keeps it; a
//! small lying can with its end disc and table leak can lose to a cuboid of disc, table and
//! strips. This is a statistical test, not a property: these are the measured limits.

mod fit_common;

use dorsal_core::geometry::Isometry3;
use dorsal_core::perception::aimed_face::{AimedFaceParams, aimed_face};
use dorsal_core::perception::fit::{FitParams, fit_primitives};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{Cuboid, Cylinder, ModelKind, Primitive, Sphere};
use fit_common::{Solid, block, capture_with_leak, random_center, random_rotation, uncropped};
use glam::{Quat, Vec3};

/// Width error of the face the ray from the camera through `center` enters (0 where that face
/// is ambiguous: the hit within 6 mm of an edge, or the face seen at more than 70 deg).
fn aimed_width_error_mm(truth: &Cuboid, fitted: &Cuboid, center: Vec3) -> f32 {
    let camera_from_socket = Isometry3::from_rotation(Quat::from_rotation_arc(Vec3::Z, center.normalize()));
    let socket_from_camera = camera_from_socket.inverse();
    let params = AimedFaceParams::default();
    let (Some(want), Some(got)) =
        (aimed_face(truth, &socket_from_camera, &params), aimed_face(fitted, &socket_from_camera, &params))
    else {
        return f32::INFINITY;
    };
    let off = want.hit_m - want.center_m;
    let inside = (0..3)
        .filter(|&k| k != want.normal_axis)
        .all(|k| off.dot(truth.axes[k].get()).abs() <= 0.5 * truth.dims_m[k] - 0.006);
    let frontal = want.normal.get().dot(-center.normalize()) >= 70f32.to_radians().cos();
    if inside && frontal { (got.width_m - want.width_m) * 1000.0 } else { 0.0 }
}

/// Scenes per kind (`FIT_ROBUST_SCENES` overrides).
fn scenes_per_kind() -> usize {
    std::env::var("FIT_ROBUST_SCENES").ok().and_then(|s| s.parse().ok()).unwrap_or(60)
}

#[test]
fn objects_on_a_table_with_leaky_segments_keep_the_right_model() {
    let kinds = ["ball", "standing can", "lying can", "standing box"];
    let mut right = [0usize; 4];
    let mut total = [0usize; 4];
    let mut size_errors: [Vec<f32>; 4] = Default::default();
    let mut failures = String::new();
    let mut case = 0u64;
    while total.iter().sum::<usize>() < 4 * scenes_per_kind() {
        case += 1;
        let kind = (case % 4) as usize;
        if total[kind] >= scenes_per_kind() {
            continue;
        }
        let mut pick = SeededRng::new(0xF17_0000 + case);
        let seed = pick.next_u64();
        let look_down_deg = pick.uniform_range(20.0, 60.0) as f32;
        let leak_mm = pick.uniform_range(0.0, 10.0) as f32;
        let scatter_fraction = pick.uniform_range(0.0, 0.08) as f32;
        let mut rng = SeededRng::new(seed);
        // Table normal in the camera frame (camera pitched down by look_down_deg).
        let b = look_down_deg.to_radians();
        let up = Vec3::new(0.0, -b.cos(), -b.sin());
        let center = random_center(&mut rng, 0.25, 0.15);
        let yaw = Quat::from_axis_angle(up, rng.uniform_range(0.0, std::f64::consts::TAU) as f32);
        // The object, and how far its centre is above the table.
        let (solid, height) = match kind {
            0 => {
                let r = rng.uniform_range(0.012, 0.045) as f32;
                (Solid::Ball { center, radius: r }, r)
            }
            1 => {
                // Standing can.
                let (r, l) = (rng.uniform_range(0.012, 0.04) as f32, rng.uniform_range(0.04, 0.15) as f32);
                (Solid::Can { center, axis: up, radius: r, length: l }, 0.5 * l)
            }
            2 => {
                // Can lying on its side.
                let (r, l) = (rng.uniform_range(0.012, 0.04) as f32, rng.uniform_range(0.04, 0.15) as f32);
                (Solid::Can { center, axis: yaw * up.any_orthonormal_vector(), radius: r, length: l }, r)
            }
            _ => {
                // Box standing on a face.
                let dims = [
                    rng.uniform_range(0.02, 0.1) as f32,
                    rng.uniform_range(0.03, 0.12) as f32,
                    rng.uniform_range(0.04, 0.15) as f32,
                ];
                let rot = yaw * Quat::from_rotation_arc(Vec3::Z, up);
                (Solid::Block(block(center, rot, dims)), 0.5 * dims[2])
            }
        };
        // A can seen end-on shows a flat disc (a plane is then a fair answer): side views only,
        // as in `fit_cylinder.rs`.
        if let Solid::Can { axis, .. } = solid
            && axis.dot(center.normalize()).abs() > 50f32.to_radians().cos()
        {
            continue;
        }
        let table_top = center - up * height;
        let table = Solid::Block(block(table_top - up * 0.005, Quat::from_rotation_arc(Vec3::Z, up), [0.6, 0.6, 0.01]));
        let target_distance = |p: Vec3| match solid {
            Solid::Ball { center, radius } => Sphere { center_m: center, radius_m: radius }.surface_distance_m(p),
            Solid::Can { center, axis, radius, length } => {
                let c = Cylinder { center_m: center, axis: dorsal_core::UnitVec3::new(axis).expect("unit"), radius_m: radius, length_m: length };
                dorsal_core::perception::fit_cylinder::closed_cylinder_distance_m(&c, p).0
            }
            Solid::Block(b) => b.surface_distance_m(p),
        };
        let mut cap = capture_with_leak(&[solid, table], 0, target_distance, leak_mm / 1000.0, &uncropped(0.0005), &mut rng);
        let n = cap.points.len();
        if n < 60 {
            continue;
        }
        // More than 30 % table is a failed segmentation, not a leaky one.
        let leaked = cap.points.iter().filter(|p| target_distance(**p) > 0.002).count();
        if leaked as f32 > 0.3 * n as f32 {
            continue;
        }
        let (bc, _) = solid.bounds();
        for _ in 0..(scatter_fraction * n as f32) as usize {
            let q = bc + Vec3::new(
                rng.uniform_range(-0.08, 0.08) as f32,
                rng.uniform_range(-0.08, 0.08) as f32,
                rng.uniform_range(-0.05, 0.05) as f32,
            );
            cap.points.push(q);
            cap.normals.push(random_rotation(&mut rng) * Vec3::Z);
        }

        let r = fit_primitives(&cap.points, &cap.normals, &FitParams::default(), seed, false);
        let want = [ModelKind::Sphere, ModelKind::Cylinder, ModelKind::Cylinder, ModelKind::Cuboid][kind];
        total[kind] += 1;
        let got = r.best_fit().map(|f| f.primitive.kind());
        if got == Some(want) {
            right[kind] += 1;
        } else {
            failures.push_str(&format!("  {} (seed {seed}, leak {leak_mm:.1} mm, scatter {scatter_fraction:.3}): {:?}\n", kinds[kind], got));
        }
        let size_err_mm = match (solid, r.fit_of(want).map(|f| f.primitive)) {
            (Solid::Ball { radius, .. }, Some(Primitive::Sphere(s))) => (s.radius_m - radius) * 2000.0,
            (Solid::Can { radius, .. }, Some(Primitive::Cylinder(c))) => (c.radius_m - radius) * 2000.0,
            (Solid::Block(truth), Some(Primitive::Cuboid(fitted))) => aimed_width_error_mm(&truth, &fitted, center),
            _ => f32::INFINITY,
        };
        size_errors[kind].push(size_err_mm.abs());
    }
    let mut report = String::new();
    for k in 0..4 {
        let within = size_errors[k].iter().filter(|e| **e <= 3.0).count();
        let worst = size_errors[k].iter().copied().filter(|e| e.is_finite()).fold(0.0f32, f32::max);
        report.push_str(&format!(
            "{:<13} right {:>3}/{:<3}  size within 3 mm {:>3}/{:<3} (worst finite {:.2} mm)\n",
            kinds[k], right[k], total[k], within, total[k], worst
        ));
    }
    println!("{report}{failures}");
    for k in 0..4 {
        assert!(right[k] as f32 >= 0.97 * total[k] as f32, "{report}{failures}");
        let within = size_errors[k].iter().filter(|e| **e <= 3.0).count();
        assert!(within as f32 >= 0.95 * total[k] as f32, "{report}{failures}");
    }
}
