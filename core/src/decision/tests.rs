//! Tests of [`decide`]: the wrist geometry, the size, and bad input.

use glam::Vec3;
use proptest::prelude::*;

use super::*;
use crate::frames::{CameraMount, socket_from_camera};
use crate::shapes::{Cuboid, Cylinder, Sphere};

fn deg(d: f32) -> f32 {
    d.to_radians()
}

fn pose(wrist_deg: f32) -> Isometry3 {
    socket_from_camera(deg(wrist_deg), &WristRange::default(), &CameraMount::default())
}

/// A cylinder given in the socket frame, expressed in the camera frame of a frame taken at
/// `wrist_deg`.
fn cylinder_seen_at(wrist_deg: f32, axis_socket: Vec3, d_mm: f32, l_mm: f32) -> (Primitive, Isometry3) {
    let s_from_c = pose(wrist_deg);
    let c_from_s = s_from_c.inverse();
    let c = Cylinder {
        center_m: c_from_s.transform_point(Vec3::new(0.0, 0.0, 0.2)),
        axis: UnitVec3::new(c_from_s.transform_vector(axis_socket)).unwrap(),
        radius_m: d_mm * 0.0005,
        length_m: l_mm * 0.001,
    };
    (Primitive::Cylinder(c), s_from_c)
}

fn params() -> DecisionParams {
    DecisionParams::default()
}

/// The hand's closing axis and object axis in the socket frame at wrist `w`.
fn hand_axes_socket(grasp: GraspType, w: f32) -> (Vec3, Vec3) {
    let t = socket_from_camera(w, &WristRange::default(), &CameraMount::default());
    (
        t.transform_vector(direction::closing_axis_camera(grasp).get()),
        t.transform_vector(direction::object_axis_camera(grasp).get()),
    )
}

#[test]
fn vertical_can_from_the_front_is_grasped_with_the_hand_vertical() {
    // Forearm horizontal: socket y is down, so a vertical can's axis is socket Y.
    for capture in [-70.0, -20.0, 0.0, 45.0, 90.0] {
        let (p, t) = cylinder_seen_at(capture, Vec3::Y, 53.0, 132.0);
        let d = decide(&p, None, &t, &params()).unwrap();
        assert_eq!(d.grasp_type, GraspType::Palmar);
        assert_eq!(d.approach, Some(Approach::Frontal));
        assert!(d.wrist_rad.abs() < 1e-4, "captured at {capture}: {} deg", d.wrist_rad.to_degrees());
        assert!(!d.wrist_clamped);
        // At neutral the palm normal (closing axis) is horizontal, across the can.
        let (closing, along) = hand_axes_socket(d.grasp_type, d.wrist_rad);
        assert!(closing.dot(Vec3::Y).abs() < 1e-4);
        assert!(along.dot(Vec3::Y).abs() > 0.9999);
    }
}

#[test]
fn small_cap_from_the_front_turns_the_hand_horizontal_in_lateral_grasp() {
    // Paper Figure 2: the cap on top of the can -> "hand horizontal, lateral grasp".
    let (p, t) = cylinder_seen_at(0.0, Vec3::Y, 34.0, 27.0);
    let d = decide(&p, None, &t, &params()).unwrap();
    assert_eq!(d.grasp_type, GraspType::Lateral);
    assert!((d.wrist_rad - deg(90.0)).abs() < 1e-4, "{}", d.wrist_rad.to_degrees());
    // Lateral closes along X', which is then horizontal, across the upright cap.
    let (closing, _) = hand_axes_socket(d.grasp_type, d.wrist_rad);
    assert!(closing.dot(Vec3::Y).abs() < 1e-4);
    assert!((d.size_mm - 64.0).abs() < 1e-3);
}

#[test]
fn horizontal_cylinder_seen_from_the_top_is_closed_across() {
    // Top approach: the forearm points down at the table; the socket frame is the forearm's.
    // A tube lying left-right along socket X, seen from the top, side on (alpha = 90 deg).
    for capture in [-60.0, 0.0, 30.0, 90.0] {
        let (p, t) = cylinder_seen_at(capture, Vec3::X, 31.0, 150.0);
        let d = decide(&p, None, &t, &params()).unwrap();
        assert_eq!(d.grasp_type, GraspType::Palmar);
        assert!((d.wrist_rad - deg(90.0)).abs() < 1e-4, "{}", d.wrist_rad.to_degrees());
        let (closing, along) = hand_axes_socket(d.grasp_type, d.wrist_rad);
        assert!(closing.dot(Vec3::X).abs() < 1e-4, "the hand must close across the tube");
        assert!(along.dot(Vec3::X).abs() > 0.9999);
    }
    // Lying along socket Y instead: neutral.
    let (p, t) = cylinder_seen_at(45.0, -Vec3::Y, 31.0, 150.0);
    let d = decide(&p, None, &t, &params()).unwrap();
    assert!(d.wrist_rad.abs() < 1e-4);
}

#[test]
fn spheres_use_the_socket_x_axis() {
    let t = pose(20.0);
    let big = Primitive::Sphere(Sphere::new(Vec3::new(0.0, 0.0, 0.2), 0.0425).unwrap());
    let d = decide(&big, None, &t, &params()).unwrap();
    assert_eq!(d.grasp_type, GraspType::Palmar);
    assert!((d.wrist_rad - deg(90.0)).abs() < 1e-5);
    assert_eq!(d.direction_source, DirectionSource::SocketX);
    assert!((d.size_mm - 110.0).abs() < 1e-4);
    assert!(d.size_clamped);
    // Lateral: turned by 90 deg -> neutral.
    let small = Primitive::Sphere(Sphere::new(Vec3::new(0.0, 0.0, 0.2), 0.0165).unwrap());
    let d = decide(&small, None, &t, &params()).unwrap();
    assert_eq!(d.grasp_type, GraspType::Lateral);
    assert!(d.wrist_rad.abs() < 1e-5);
    assert!((d.size_mm - 63.0).abs() < 1e-3);
    assert!(!d.size_clamped);
}

#[test]
fn cap_from_the_top_uses_the_socket_x_axis() {
    // Axis along the optical axis: alpha = 0, top approach.
    let (p, t) = cylinder_seen_at(10.0, Vec3::Z, 38.0, 20.0);
    let d = decide(&p, None, &t, &params()).unwrap();
    assert_eq!(d.approach, Some(Approach::Top));
    assert_eq!(d.grasp_type, GraspType::Lateral);
    assert_eq!(d.direction_source, DirectionSource::SocketX);
    assert!(d.wrist_rad.abs() < 1e-5);
    assert!(d.fallbacks.is_empty());
}

#[test]
fn cuboid_follows_the_face_length_axis_and_falls_back_near_the_optical_axis() {
    let t = pose(90.0);
    let b = Cuboid {
        center_m: Vec3::new(0.0, 0.0, 0.2),
        axes: [UnitVec3::X, UnitVec3::Y, UnitVec3::Z],
        dims_m: [0.091, 0.143, 0.052],
    };
    let face = AimedFace {
        normal_axis: 2,
        center_m: Vec3::new(0.0, 0.0, 0.174),
        normal: -UnitVec3::Z,
        length_axis: UnitVec3::new(Vec3::new(1.0, 1.0, 0.0)).unwrap(),
        width_axis: UnitVec3::new(Vec3::new(-1.0, 1.0, 0.0)).unwrap(),
        length_m: 0.143,
        width_m: 0.091,
        hit_m: Vec3::new(0.0, 0.0, 0.174),
    };
    let d = decide(&Primitive::Cuboid(b), Some(&face), &t, &params()).unwrap();
    assert_eq!(d.grasp_type, GraspType::Palmar);
    // Length axis at 45 deg in the socket frame (camera = socket at full pronation):
    // X' must point there, i.e. wrist - 90 deg = 45 deg - 180 deg -> wrist = -45 deg.
    assert!((d.wrist_rad - deg(-45.0)).abs() < 1e-4, "{}", d.wrist_rad.to_degrees());
    assert!((d.grasp_dim_m - 0.091).abs() < 1e-6);
    // A face seen edge-on, its length axis along the optical axis.
    let edge_on = AimedFace { length_axis: UnitVec3::Z, width_axis: UnitVec3::X, ..face };
    let d = decide(&Primitive::Cuboid(b), Some(&edge_on), &t, &params()).unwrap();
    assert_eq!(d.fallbacks, vec![Fallback::DirectionAlongOpticalAxis]);
    assert_eq!(d.direction_source, DirectionSource::SocketX);
    assert!((d.wrist_rad - deg(90.0)).abs() < 1e-5);
}

#[test]
fn bad_input_names_the_field() {
    let t = pose(0.0);
    let mut c =
        Cylinder { center_m: Vec3::new(0.0, 0.0, 0.2), axis: UnitVec3::Y, radius_m: f32::NAN, length_m: 0.1 };
    let e = decide(&Primitive::Cylinder(c), None, &t, &params()).unwrap_err();
    assert_eq!(e.field, "cylinder.radius_m");
    assert!(e.to_string().contains("cylinder.radius_m"));
    c.radius_m = 0.02;
    c.length_m = -1.0;
    assert_eq!(decide(&Primitive::Cylinder(c), None, &t, &params()).unwrap_err().field, "cylinder.length_m");
    let bad_pose = Isometry3 { translation_m: Vec3::NAN, ..t };
    c.length_m = 0.1;
    assert_eq!(
        decide(&Primitive::Cylinder(c), None, &bad_pose, &params()).unwrap_err().field,
        "socket_from_camera"
    );
    let b = Cuboid {
        center_m: Vec3::ZERO,
        axes: [UnitVec3::X, UnitVec3::Y, UnitVec3::Z],
        dims_m: [0.1, 0.0, 0.1],
    };
    assert_eq!(decide(&Primitive::Cuboid(b), None, &t, &params()).unwrap_err().field, "cuboid.dims_m[1]");
}

#[test]
fn the_path_is_recorded_for_display() {
    let (p, t) = cylinder_seen_at(0.0, Vec3::Y, 34.0, 27.0);
    let d = decide(&p, None, &t, &params()).unwrap();
    let shown: Vec<String> = d.path.iter().map(ToString::to_string).collect();
    assert_eq!(
        shown,
        vec![
            "cylinder approach angle 90 deg > 45 deg: yes",
            "cylinder length 27 mm < 80 mm: yes",
            "cylinder diameter 34 mm < 50 mm: yes",
        ]
    );
}

fn unit_dir() -> impl Strategy<Value = Vec3> {
    (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0).prop_filter_map("non-degenerate", |(x, y, z)| {
        let v = Vec3::new(x, y, z);
        (v.length() > 0.2).then(|| v.normalize())
    })
}

proptest! {
    #[test]
    fn reference_does_not_depend_on_the_capture_wrist(
        axis in unit_dir(),
        d_mm in 10.0f32..90.0,
        l_mm in 10.0f32..200.0,
        w1 in -70.0f32..90.0,
        w2 in -70.0f32..90.0,
    ) {
        let (p1, t1) = cylinder_seen_at(w1, axis, d_mm, l_mm);
        let (p2, t2) = cylinder_seen_at(w2, axis, d_mm, l_mm);
        let a = decide(&p1, None, &t1, &params()).unwrap();
        let b = decide(&p2, None, &t2, &params()).unwrap();
        prop_assert_eq!(a.grasp_type, b.grasp_type);
        prop_assert_eq!(a.approach, b.approach);
        // Near the middle of the unreachable gap the two ends are equally valid; elsewhere the
        // references agree.
        let gap_mid = deg(100.0);
        let near_gap_mid = (direction::wrap_line(a.wrist_required_rad - gap_mid)).abs() < 1e-3;
        if !near_gap_mid {
            prop_assert!((a.wrist_rad - b.wrist_rad).abs() < 1e-3,
                "{} vs {}", a.wrist_rad.to_degrees(), b.wrist_rad.to_degrees());
        }
        prop_assert!((a.size_mm - b.size_mm).abs() < 1e-3);
    }

    #[test]
    fn at_the_reference_the_hand_closes_across_the_object(
        axis in unit_dir(),
        d_mm in 10.0f32..90.0,
        l_mm in 10.0f32..200.0,
        w in -70.0f32..90.0,
    ) {
        let (p, t) = cylinder_seen_at(w, axis, d_mm, l_mm);
        let dec = decide(&p, None, &t, &params()).unwrap();
        prop_assume!(dec.approach == Some(Approach::Frontal) && !dec.wrist_clamped);
        let (closing, along) = hand_axes_socket(dec.grasp_type, dec.wrist_rad);
        let projected = Vec3::new(axis.x, axis.y, 0.0).normalize();
        prop_assert!(closing.dot(projected).abs() < 1e-3, "closing axis not across the object");
        prop_assert!(along.dot(projected).abs() > 0.999);
        prop_assert!(dec.wrist_rad >= deg(-70.0) - 1e-6 && dec.wrist_rad <= deg(90.0) + 1e-6);
    }
}
