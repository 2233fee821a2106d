//! Every Table 1 object (paper Table 1, `drivers/data/table1.json`) given as its ideal
//! primitive, placed as the paper's approach side says, must come out of the decision trees
//! with the paper's expected grasp type, and with a grasp size and wrist reference that make
//! sense. Primitives are built by hand from the table's dimensions (mm) in the socket frame
//! (x right, y down, z forward along the forearm and the camera's optical axis), then expressed
//! in the camera frame of a depth frame taken at several wrist angles.
//!
//! Approach sides in the socket frame: "front" and "side" have the forearm horizontal, so
//! socket `Y` is vertical (down); "top" has the forearm pointing down at the table, so the
//! table top lies in the socket XY plane. The crop box is 150 mm wide (paper 2.3), so the
//! visible length of a long cylinder is at most 150 mm.

use dorsal_core::Isometry3;
use dorsal_core::decision::{Approach, DecisionParams, GraspDecision, decide};
use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::geometry::UnitVec3;
use dorsal_core::hand::GraspType;
use dorsal_core::perception::aimed_face::AimedFace;
use dorsal_core::shapes::{Cuboid, Cylinder, Primitive, Sphere};
use glam::{Quat, Vec3};

const VISIBLE_MAX_MM: f32 = 150.0;
const OBJECT_CENTRE_M: Vec3 = Vec3::new(0.0, 0.0, 0.22);

/// An object as a primitive in the socket frame (and its aimed face for cuboids).
enum Ideal {
    Sphere {
        d_mm: f32,
    },
    Cylinder {
        d_mm: f32,
        l_mm: f32,
        axis: Vec3,
    },
    /// The box's aimed face: its length and width edges (mm) along `length_axis` and
    /// `width_axis`, and the depth (mm) along the optical axis.
    Cuboid {
        length_mm: f32,
        width_mm: f32,
        depth_mm: f32,
        length_axis: Vec3,
        width_axis: Vec3,
    },
}

struct Case {
    id: u32,
    tag: &'static str,
    phase: &'static str,
    ideal: Ideal,
    grasp: GraspType,
    grasp_dim_mm: f32,
    /// Expected wrist reference, deg, where the pose makes it unambiguous.
    wrist_deg: Option<f32>,
}

fn tilted(from_vertical_deg: f32) -> Vec3 {
    Quat::from_rotation_z(from_vertical_deg.to_radians()) * Vec3::Y
}

fn cases() -> Vec<Case> {
    use GraspType::{Lateral, Palmar};
    let c = |id, tag, phase, ideal, grasp, grasp_dim_mm, wrist_deg| Case {
        id,
        tag,
        phase,
        ideal,
        grasp,
        grasp_dim_mm,
        wrist_deg,
    };
    let vertical_face = |length_mm, width_mm, depth_mm| Ideal::Cuboid {
        length_mm,
        width_mm,
        depth_mm,
        length_axis: Vec3::Y,
        width_axis: Vec3::X,
    };
    vec![
        // 01: 52 x 91 x 143 box standing, seen from the side: the 91 x 143 face.
        c(1, "box_rs_front", "I/II side", vertical_face(143.0, 91.0, 52.0), Palmar, 91.0, Some(0.0)),
        // 02: the 34 x 27 spray cap on top of the upright can, from the front.
        c(
            2,
            "cap_wd_spray",
            "I/II front",
            Ideal::Cylinder { d_mm: 34.0, l_mm: 27.0, axis: Vec3::Y },
            Lateral,
            34.0,
            Some(90.0),
        ),
        c(
            3,
            "can_wd_spray",
            "I/II front",
            Ideal::Cylinder { d_mm: 53.0, l_mm: 132.0, axis: Vec3::Y },
            Palmar,
            53.0,
            Some(0.0),
        ),
        c(4, "ball_deo_rolon", "I/II top", Ideal::Sphere { d_mm: 33.0 }, Lateral, 33.0, Some(0.0)),
        c(
            5,
            "tube_paper",
            "I front (vertical)",
            Ideal::Cylinder { d_mm: 31.0, l_mm: VISIBLE_MAX_MM, axis: Vec3::Y },
            Palmar,
            31.0,
            Some(0.0),
        ),
        c(
            5,
            "tube_paper",
            "II top (horizontal)",
            Ideal::Cylinder { d_mm: 31.0, l_mm: VISIBLE_MAX_MM, axis: Vec3::X },
            Palmar,
            31.0,
            Some(90.0),
        ),
        c(
            6,
            "can_potato_chips",
            "I top (horizontal)",
            Ideal::Cylinder { d_mm: 75.0, l_mm: VISIBLE_MAX_MM, axis: Vec3::X },
            Palmar,
            75.0,
            Some(90.0),
        ),
        c(
            6,
            "can_potato_chips",
            "II front (vertical)",
            Ideal::Cylinder { d_mm: 75.0, l_mm: VISIBLE_MAX_MM, axis: Vec3::Y },
            Palmar,
            75.0,
            Some(0.0),
        ),
        // 07: 34 x 67 x 175, standing, the narrow 34 x 175 face towards the hand.
        c(
            7,
            "box_slim_white",
            "I side (vertical)",
            vertical_face(175.0, 34.0, 67.0),
            Palmar,
            34.0,
            Some(0.0),
        ),
        c(
            7,
            "box_slim_white",
            "II front (tilted 30 deg)",
            Ideal::Cuboid {
                length_mm: 175.0,
                width_mm: 34.0,
                depth_mm: 67.0,
                length_axis: tilted(30.0),
                width_axis: tilted(120.0),
            },
            Palmar,
            34.0,
            Some(30.0),
        ),
        // 08: the same box lying on its 52 x 143 side, seen from the top: the 52 x 143 face,
        // long edge along socket Y.
        c(
            8,
            "box_rs_top",
            "I/II top (horizontal)",
            vertical_face(143.0, 52.0, 91.0),
            Palmar,
            52.0,
            Some(0.0),
        ),
        // 09: transparent bottle 63 x 55: short but thick.
        c(
            9,
            "bottle_pepsi_transp",
            "I/II front",
            Ideal::Cylinder { d_mm: 63.0, l_mm: 55.0, axis: Vec3::Y },
            Palmar,
            63.0,
            Some(0.0),
        ),
        c(10, "ball_yarn", "I/II top", Ideal::Sphere { d_mm: 85.0 }, Palmar, 85.0, Some(90.0)),
        c(
            11,
            "mini_milk_carton",
            "II side (vertical)",
            vertical_face(95.0, 55.0, 55.0),
            Palmar,
            55.0,
            Some(0.0),
        ),
        c(12, "ball_blue", "II top", Ideal::Sphere { d_mm: 65.0 }, Palmar, 65.0, Some(90.0)),
        // 13: pill box lying flat with its long edge pointing away: the 65 x 25 end face,
        // 65 left-right, 25 high.
        c(
            13,
            "box_brufen_pills",
            "II front (horizontal)",
            Ideal::Cuboid {
                length_mm: 65.0,
                width_mm: 25.0,
                depth_mm: 101.0,
                length_axis: Vec3::X,
                width_axis: Vec3::Y,
            },
            Lateral,
            25.0,
            Some(0.0),
        ),
        // 14: the wallet is fitted as a cylinder (Table 1), 26 thick, tilted.
        c(
            14,
            "large_wallet",
            "II front (tilted 20 deg)",
            Ideal::Cylinder { d_mm: 26.0, l_mm: VISIBLE_MAX_MM, axis: tilted(-20.0) },
            Palmar,
            26.0,
            Some(-20.0),
        ),
        // 15: matchbox standing on its 17 x 36 end: the 17 x 58 face.
        c(
            15,
            "box_matches",
            "II front (vertical)",
            vertical_face(58.0, 17.0, 36.0),
            Lateral,
            17.0,
            Some(90.0),
        ),
        c(16, "cap_deo_transp", "II top", Ideal::Sphere { d_mm: 38.0 }, Lateral, 38.0, Some(0.0)),
    ]
}

/// The ideal primitive in the camera frame of a frame taken at `wrist_deg`.
fn seen_at(ideal: &Ideal, wrist_deg: f32) -> (Primitive, Option<AimedFace>, Isometry3) {
    let s_from_c =
        socket_from_camera(wrist_deg.to_radians(), &WristRange::default(), &CameraMount::default());
    let c_from_s = s_from_c.inverse();
    let p = |v: Vec3| c_from_s.transform_point(v);
    let u = |v: Vec3| {
        UnitVec3::new(c_from_s.transform_vector(v)).unwrap_or_else(|| panic!("degenerate axis {v}"))
    };
    match *ideal {
        Ideal::Sphere { d_mm } => {
            let s =
                Sphere::new(p(OBJECT_CENTRE_M), d_mm * 0.0005).unwrap_or_else(|| panic!("bad sphere {d_mm}"));
            (Primitive::Sphere(s), None, s_from_c)
        }
        Ideal::Cylinder { d_mm, l_mm, axis } => (
            Primitive::Cylinder(Cylinder {
                center_m: p(OBJECT_CENTRE_M),
                axis: u(axis),
                radius_m: d_mm * 0.0005,
                length_m: l_mm * 0.001,
            }),
            None,
            s_from_c,
        ),
        Ideal::Cuboid { length_mm, width_mm, depth_mm, length_axis, width_axis } => {
            let depth_axis = length_axis.cross(width_axis).normalize();
            let cuboid = Cuboid {
                center_m: p(OBJECT_CENTRE_M),
                axes: [u(length_axis), u(width_axis), u(depth_axis)],
                dims_m: [length_mm * 0.001, width_mm * 0.001, depth_mm * 0.001],
            };
            let face_centre = OBJECT_CENTRE_M - Vec3::Z * (depth_mm * 0.0005);
            let face = AimedFace {
                normal_axis: 2,
                center_m: p(face_centre),
                normal: u(-Vec3::Z),
                length_axis: u(length_axis),
                width_axis: u(width_axis),
                length_m: length_mm * 0.001,
                width_m: width_mm * 0.001,
                hit_m: p(face_centre),
            };
            (Primitive::Cuboid(cuboid), Some(face), s_from_c)
        }
    }
}

fn run(case: &Case, wrist_deg: f32) -> GraspDecision {
    let (prim, face, t) = seen_at(&case.ideal, wrist_deg);
    decide(&prim, face.as_ref(), &t, &DecisionParams::default())
        .unwrap_or_else(|e| panic!("{:02} {}: {e}", case.id, case.tag))
}

#[test]
fn every_table1_object_gets_its_expected_grasp_type() {
    for case in cases() {
        for capture_deg in [-70.0, -30.0, 0.0, 40.0, 90.0] {
            let d = run(&case, capture_deg);
            let why: Vec<String> = d.path.iter().map(ToString::to_string).collect();
            assert_eq!(
                d.grasp_type, case.grasp,
                "{:02} {} ({}), captured at {capture_deg} deg: {why:?}",
                case.id, case.tag, case.phase
            );
            assert!((d.grasp_dim_m * 1000.0 - case.grasp_dim_mm).abs() < 1e-3, "{:02} {}", case.id, case.tag);
            let expected_size = (case.grasp_dim_mm + 30.0).min(case.grasp.max_aperture_mm());
            assert!(
                (d.size_mm - expected_size).abs() < 1e-3,
                "{:02} {}: size {}",
                case.id,
                case.tag,
                d.size_mm
            );
            if let Some(w) = case.wrist_deg {
                assert!(
                    (d.wrist_rad.to_degrees() - w).abs() < 0.05,
                    "{:02} {} ({}): wrist {} deg, expected {w}",
                    case.id,
                    case.tag,
                    case.phase,
                    d.wrist_rad.to_degrees()
                );
            }
            if let Primitive::Cylinder(_) = seen_at(&case.ideal, 0.0).0 {
                assert_eq!(d.approach, Some(Approach::Frontal), "{:02} {}", case.id, case.tag);
            }
        }
    }
}

#[test]
fn the_cases_cover_all_sixteen_objects() {
    let mut ids: Vec<u32> = cases().iter().map(|c| c.id).collect();
    ids.dedup();
    assert_eq!(ids, (1..=16).collect::<Vec<_>>());
}
