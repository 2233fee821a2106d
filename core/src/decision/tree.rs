//! One decision tree per model (paper 2.4, Figure 3C; thresholds from robin
//! `control_simple.cpp`, see [`super::DecisionParams`]). The trees send long and/or thick
//! targets to palmar grasp and small thin ones to lateral grasp:
//!
//! - **Sphere**: `d < grasp-size threshold` -> lateral, else palmar. Grasp dimension `d`.
//! - **Cylinder**: approach angle `alpha` = angle between the cylinder axis (a line) and the
//!   camera `Z'` axis, in `[0, 90]` deg.
//!   - `alpha > 45 deg`, **frontal** (the side of the cylinder faces the camera): the visible
//!     (covered) length `l` and the diameter `d`: `l < length threshold` and `d < grasp-size
//!     threshold` -> lateral, else palmar. Grasp dimension `d`, direction = the axis.
//!   - `alpha <= 45 deg`, **top** (the camera looks along the axis, at a cap): the cap is grasped
//!     across its diameter whatever its height, so only `d` counts: `d < grasp-size threshold`
//!     -> lateral, else palmar (the paper: palmar "as a surrogate of a three-finger pinch when
//!     the cap is larger"). Grasp dimension `d`. A cap seen end-on is round, so its direction
//!     is the socket `X` axis, as for a sphere.
//! - **Cuboid**: the aimed face's length `l` and width `w` (the longer and the shorter edge;
//!   swapped if given the other way round): `l < length threshold` and `w < grasp-size
//!   threshold` -> lateral, else palmar. Grasp dimension `w`, direction = the face's length
//!   axis. With no aimed face (the ray missed every face) the two largest edges of the cuboid
//!   stand in for the face ([`Fallback::CuboidWithoutFace`]): the largest is `l`, the second
//!   `w`, the direction is the largest edge's axis. This is the face a grasp across the box's
//!   middle dimension would hold, which is what the aimed face gives when the user aims at the
//!   broad side of a box.
//!
//! All comparisons are strict (`<`, `>`), as in robin; the paper writes `d <= 5` (cm) for
//! spheres, which differs only at exactly 50 mm.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::DecisionParams;
use super::rules::{Comparison, Rule, RuleFired, Unit};
use crate::hand::GraspType;
use crate::perception::aimed_face::AimedFace;
use crate::shapes::{Cuboid, Cylinder, Sphere};

/// How a cylinder is approached.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Approach {
    /// The camera sees the cylinder's side (`alpha > threshold`).
    Frontal,
    /// The camera looks along the axis at the end of the cylinder (a cap).
    Top,
}

/// Where the grasp direction vector comes from (before the lateral turn).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DirectionSource {
    /// The cylinder's axis (frontal approach).
    CylinderAxis,
    /// The aimed face's length axis.
    FaceLengthAxis,
    /// The cuboid's largest edge (no aimed face).
    CuboidLongestEdge,
    /// The socket `X` axis (sphere, cap seen from the top, or a fallback).
    SocketX,
}

/// A fallback the decision had to take.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    /// A cuboid came without an aimed face: its two largest edges were used.
    CuboidWithoutFace,
    /// The grasp direction lay too close to the optical axis for its projection to have an
    /// angle: the socket `X` axis was used instead.
    DirectionAlongOpticalAxis,
}

/// What a tree decided, before the wrist and size are worked out.
#[derive(Clone, Debug, PartialEq)]
pub struct TreeOutcome {
    /// The grasp type of the leaf reached.
    pub grasp_type: GraspType,
    /// The grasping dimension (`d` or `w`), metres.
    pub grasp_dim_m: f32,
    /// The length `l` the tree looked at, metres (`None` for spheres and caps).
    pub length_m: Option<f32>,
    /// Cylinders only.
    pub approach: Option<Approach>,
    /// The grasp direction vector in the camera frame (before the lateral turn); `None` means
    /// the socket `X` axis.
    pub direction_camera: Option<Vec3>,
    /// Where the direction comes from.
    pub direction_source: DirectionSource,
    /// The rules evaluated, in order.
    pub path: Vec<RuleFired>,
    /// Fallbacks taken.
    pub fallbacks: Vec<Fallback>,
}

fn type_if(lateral: bool) -> GraspType {
    if lateral { GraspType::Lateral } else { GraspType::Palmar }
}

/// `l < length threshold` and then `size < size threshold` -> lateral; records the rules
/// evaluated (the second only when the first held).
fn length_and_size(
    length_rule: Rule,
    length_m: f32,
    size_rule: Rule,
    size_m: f32,
    params: &DecisionParams,
    path: &mut Vec<RuleFired>,
) -> GraspType {
    let short =
        RuleFired::evaluate(length_rule, length_m, Comparison::Less, params.length_threshold_m, Unit::Metre);
    path.push(short);
    if !short.outcome {
        return GraspType::Palmar;
    }
    let thin =
        RuleFired::evaluate(size_rule, size_m, Comparison::Less, params.grasp_size_threshold_m, Unit::Metre);
    path.push(thin);
    type_if(thin.outcome)
}

/// The sphere tree.
pub fn sphere_tree(sphere: &Sphere, params: &DecisionParams) -> TreeOutcome {
    let d = sphere.diameter_m();
    let r = RuleFired::evaluate(
        Rule::SphereDiameter,
        d,
        Comparison::Less,
        params.grasp_size_threshold_m,
        Unit::Metre,
    );
    TreeOutcome {
        grasp_type: type_if(r.outcome),
        grasp_dim_m: d,
        length_m: None,
        approach: None,
        direction_camera: None,
        direction_source: DirectionSource::SocketX,
        path: vec![r],
        fallbacks: Vec::new(),
    }
}

/// The approach angle `alpha` between the cylinder axis (a line) and the camera `Z'` axis,
/// radians in `[0, pi/2]`. The axis is in the camera frame.
pub fn approach_angle_rad(axis_camera: Vec3) -> f32 {
    let c = axis_camera.normalize_or_zero().dot(Vec3::Z).abs().min(1.0);
    c.acos()
}

/// The cylinder tree. The cylinder is in the camera frame.
pub fn cylinder_tree(cylinder: &Cylinder, params: &DecisionParams) -> TreeOutcome {
    let d = cylinder.diameter_m();
    let alpha = approach_angle_rad(cylinder.axis.get());
    let approach_rule = RuleFired::evaluate(
        Rule::CylinderApproach,
        alpha,
        Comparison::Greater,
        params.approach_threshold_rad,
        Unit::Radian,
    );
    let mut path = vec![approach_rule];
    if approach_rule.outcome {
        let l = cylinder.length_m;
        let grasp_type =
            length_and_size(Rule::CylinderLength, l, Rule::CylinderDiameter, d, params, &mut path);
        TreeOutcome {
            grasp_type,
            grasp_dim_m: d,
            length_m: Some(l),
            approach: Some(Approach::Frontal),
            direction_camera: Some(cylinder.axis.get()),
            direction_source: DirectionSource::CylinderAxis,
            path,
            fallbacks: Vec::new(),
        }
    } else {
        let cap = RuleFired::evaluate(
            Rule::CapDiameter,
            d,
            Comparison::Less,
            params.grasp_size_threshold_m,
            Unit::Metre,
        );
        path.push(cap);
        TreeOutcome {
            grasp_type: type_if(cap.outcome),
            grasp_dim_m: d,
            length_m: None,
            approach: Some(Approach::Top),
            direction_camera: None,
            direction_source: DirectionSource::SocketX,
            path,
            fallbacks: Vec::new(),
        }
    }
}

/// The cuboid tree. The cuboid and the face are in the camera frame.
pub fn cuboid_tree(cuboid: &Cuboid, face: Option<&AimedFace>, params: &DecisionParams) -> TreeOutcome {
    let mut fallbacks = Vec::new();
    let (l, w, dir, source) = match face {
        Some(f) => {
            if f.length_m >= f.width_m {
                (f.length_m, f.width_m, f.length_axis.get(), DirectionSource::FaceLengthAxis)
            } else {
                (f.width_m, f.length_m, f.width_axis.get(), DirectionSource::FaceLengthAxis)
            }
        }
        None => {
            fallbacks.push(Fallback::CuboidWithoutFace);
            let mut order = [0usize, 1, 2];
            // Largest first; ties keep the axis order (deterministic).
            order.sort_by(|&a, &b| cuboid.dims_m[b].total_cmp(&cuboid.dims_m[a]).then(a.cmp(&b)));
            (
                cuboid.dims_m[order[0]],
                cuboid.dims_m[order[1]],
                cuboid.axes[order[0]].get(),
                DirectionSource::CuboidLongestEdge,
            )
        }
    };
    let mut path = Vec::new();
    let grasp_type = length_and_size(Rule::CuboidLength, l, Rule::CuboidWidth, w, params, &mut path);
    TreeOutcome {
        grasp_type,
        grasp_dim_m: w,
        length_m: Some(l),
        approach: None,
        direction_camera: Some(dir),
        direction_source: source,
        path,
        fallbacks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::UnitVec3;

    fn params() -> DecisionParams {
        DecisionParams::default()
    }

    fn sphere(d_mm: f32) -> Sphere {
        Sphere::new(Vec3::new(0.0, 0.0, 0.2), d_mm * 0.0005).unwrap()
    }

    fn cylinder(d_mm: f32, l_mm: f32, axis: Vec3) -> Cylinder {
        Cylinder {
            center_m: Vec3::new(0.0, 0.0, 0.2),
            axis: UnitVec3::new(axis).unwrap(),
            radius_m: d_mm * 0.0005,
            length_m: l_mm * 0.001,
        }
    }

    fn cuboid(dims_mm: [f32; 3]) -> Cuboid {
        Cuboid {
            center_m: Vec3::new(0.0, 0.0, 0.2),
            axes: [UnitVec3::X, UnitVec3::Y, UnitVec3::Z],
            dims_m: dims_mm.map(|d| d * 0.001),
        }
    }

    fn face(l_mm: f32, w_mm: f32) -> AimedFace {
        AimedFace {
            normal_axis: 2,
            center_m: Vec3::new(0.0, 0.0, 0.2),
            normal: -UnitVec3::Z,
            length_axis: UnitVec3::Y,
            width_axis: UnitVec3::X,
            length_m: l_mm * 0.001,
            width_m: w_mm * 0.001,
            hit_m: Vec3::new(0.0, 0.0, 0.2),
        }
    }

    #[test]
    fn sphere_leaves() {
        let small = sphere_tree(&sphere(33.0), &params());
        assert_eq!(small.grasp_type, GraspType::Lateral);
        assert_eq!(small.path.len(), 1);
        assert_eq!(small.path[0].rule, Rule::SphereDiameter);
        assert!(small.path[0].outcome);
        let large = sphere_tree(&sphere(85.0), &params());
        assert_eq!(large.grasp_type, GraspType::Palmar);
        assert!(!large.path[0].outcome);
        assert!((large.grasp_dim_m - 0.085).abs() < 1e-6);
        // Exactly at the threshold: strict comparison -> palmar.
        assert_eq!(sphere_tree(&sphere(50.0), &params()).grasp_type, GraspType::Palmar);
    }

    #[test]
    fn cylinder_frontal_leaves() {
        // Short and thin -> lateral (both rules evaluated).
        let t = cylinder_tree(&cylinder(34.0, 27.0, Vec3::Y), &params());
        assert_eq!(t.approach, Some(Approach::Frontal));
        assert_eq!(t.grasp_type, GraspType::Lateral);
        let rules: Vec<_> = t.path.iter().map(|r| (r.rule, r.outcome)).collect();
        assert_eq!(
            rules,
            vec![
                (Rule::CylinderApproach, true),
                (Rule::CylinderLength, true),
                (Rule::CylinderDiameter, true)
            ]
        );
        // Short and thick -> palmar.
        let t = cylinder_tree(&cylinder(63.0, 55.0, Vec3::Y), &params());
        assert_eq!(t.grasp_type, GraspType::Palmar);
        assert_eq!(t.path.len(), 3);
        assert!(!t.path[2].outcome);
        // Long -> palmar, the diameter rule is not evaluated.
        let t = cylinder_tree(&cylinder(31.0, 300.0, Vec3::Y), &params());
        assert_eq!(t.grasp_type, GraspType::Palmar);
        assert_eq!(t.path.len(), 2);
        assert!(!t.path[1].outcome);
        assert_eq!(t.direction_source, DirectionSource::CylinderAxis);
    }

    #[test]
    fn cylinder_top_leaves() {
        // Axis 30 deg off the optical axis: top approach.
        let axis = Vec3::new(30f32.to_radians().sin(), 0.0, 30f32.to_radians().cos());
        let small = cylinder_tree(&cylinder(34.0, 27.0, axis), &params());
        assert_eq!(small.approach, Some(Approach::Top));
        assert_eq!(small.grasp_type, GraspType::Lateral);
        assert_eq!(small.path[1].rule, Rule::CapDiameter);
        assert_eq!(small.direction_source, DirectionSource::SocketX);
        // A large cap is grasped palmar even though it is short.
        let large = cylinder_tree(&cylinder(75.0, 20.0, axis), &params());
        assert_eq!(large.grasp_type, GraspType::Palmar);
        // Exactly 45 deg counts as top (alpha <= 45).
        let a45 = approach_angle_rad(Vec3::new(1.0, 0.0, 1.0));
        assert!((a45 - 45f32.to_radians()).abs() < 1e-6);
    }

    #[test]
    fn approach_angle_ignores_the_axis_sign() {
        let a = approach_angle_rad(Vec3::new(0.0, 0.5, 0.8));
        let b = approach_angle_rad(Vec3::new(0.0, -0.5, -0.8));
        assert!((a - b).abs() < 1e-6);
        assert!((approach_angle_rad(Vec3::X) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn cuboid_leaves() {
        let b = cuboid([52.0, 91.0, 143.0]);
        // Short, thin face -> lateral.
        let t = cuboid_tree(&b, Some(&face(58.0, 17.0)), &params());
        assert_eq!(t.grasp_type, GraspType::Lateral);
        assert_eq!(t.path.len(), 2);
        assert!((t.grasp_dim_m - 0.017).abs() < 1e-6);
        // Short, wide face -> palmar.
        let t = cuboid_tree(&b, Some(&face(70.0, 55.0)), &params());
        assert_eq!(t.grasp_type, GraspType::Palmar);
        assert!(!t.path[1].outcome);
        // Long face -> palmar at the first rule.
        let t = cuboid_tree(&b, Some(&face(143.0, 25.0)), &params());
        assert_eq!(t.grasp_type, GraspType::Palmar);
        assert_eq!(t.path.len(), 1);
        assert_eq!(t.direction_camera, Some(Vec3::Y));
        assert!(t.fallbacks.is_empty());
    }

    #[test]
    fn cuboid_face_with_swapped_edges_is_read_the_right_way() {
        let t = cuboid_tree(&cuboid([20.0, 60.0, 30.0]), Some(&face(17.0, 58.0)), &params());
        assert!((t.length_m.unwrap() - 0.058).abs() < 1e-6);
        assert!((t.grasp_dim_m - 0.017).abs() < 1e-6);
        assert_eq!(t.direction_camera, Some(Vec3::X));
    }

    #[test]
    fn cuboid_without_face_uses_the_two_largest_edges() {
        let t = cuboid_tree(&cuboid([36.0, 17.0, 58.0]), None, &params());
        assert_eq!(t.fallbacks, vec![Fallback::CuboidWithoutFace]);
        assert!((t.length_m.unwrap() - 0.058).abs() < 1e-6);
        assert!((t.grasp_dim_m - 0.036).abs() < 1e-6);
        assert_eq!(t.direction_camera, Some(Vec3::Z));
        assert_eq!(t.direction_source, DirectionSource::CuboidLongestEdge);
        assert_eq!(t.grasp_type, GraspType::Lateral);
    }
}
