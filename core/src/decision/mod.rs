//! Decision (paper 2.4): grasp type, size and wrist angle from the fitted primitive.
//!
//! [`decide`] turns one fitted primitive (camera frame), the aimed cuboid face if any, and the
//! `socket_from_camera` transform of the frame into a [`GraspDecision`]: the grasp type from one
//! decision tree per model ([`tree`]), the grasp size (grasping dimension plus a safety offset,
//! clamped to the grasp type's aperture), and the wrist reference from the grasp direction
//! vector ([`direction`]). The decision keeps the path through the tree ([`RuleFired`]) so that
//! the GUI can show why. [`DecisionFilter`] smooths the stream of decisions as the paper does
//! (moving average of 20 samples for wrist and size, majority vote of 10 for the grasp type).
//!
//! Sources: Castro & Dosen 2022 section 2.4 and Figure 3C-D; thresholds from the authors'
//! public code (robin, `control_simple.cpp`), listed in `shared/reference/facts.md`
//! ("Decision").

pub mod direction;
pub mod filters;
pub mod rules;
pub mod tree;

pub use direction::{WristSolution, wrist_for_direction, wrist_from_line};
pub use filters::{
    DecisionFilter, FilterParams, FilteredDecision, LineAverage, MajorityVote, MovingAverage, SampleWindow,
};
pub use rules::{Comparison, Rule, RuleFired, Unit};
pub use tree::{Approach, DirectionSource, Fallback, TreeOutcome};

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::frames::WristRange;
use crate::geometry::{Isometry3, UnitVec3};
use crate::hand::GraspType;
use crate::perception::aimed_face::AimedFace;
use crate::shapes::{ModelKind, Primitive};

/// Thresholds and offsets of the decision.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DecisionParams {
    /// Length threshold `l`, metres. Default 80 mm (robin `control_simple.cpp`,
    /// `length_threshold = 0.080`; facts.md "Decision").
    pub length_threshold_m: f32,
    /// Grasp-size threshold for `d` / `w`, metres. Default 50 mm (robin
    /// `grasp_size_threshold = 0.050`; the paper's `d <= 5` cm rule).
    pub grasp_size_threshold_m: f32,
    /// Approach-angle threshold between frontal and top approach of a cylinder, radians.
    /// Default 45 deg (paper 2.4).
    pub approach_threshold_rad: f32,
    /// Safety offset added to the grasping dimension, millimetres. Default 30 mm (robin
    /// `grasp_size_slack = 0.030`; the paper's "safe zone").
    pub size_offset_mm: f32,
    /// The wrist's range of motion (paper 2.3: 70 deg supination, 90 deg pronation).
    pub wrist_range: WristRange,
    /// Shortest projection of the (unit) grasp direction on the X'OY' plane for its angle to be
    /// used. Default 0.1: the direction is then within 5.7 deg of the optical axis, where one
    /// degree of axis error turns the projected angle by about ten degrees; below it the socket
    /// `X` axis is used ([`Fallback::DirectionAlongOpticalAxis`]).
    pub min_projected_norm: f32,
}

impl Default for DecisionParams {
    fn default() -> Self {
        Self {
            length_threshold_m: 0.080,
            grasp_size_threshold_m: 0.050,
            approach_threshold_rad: 45f32.to_radians(),
            size_offset_mm: 30.0,
            wrist_range: WristRange::default(),
            min_projected_norm: 0.1,
        }
    }
}

/// What the decision gives for one primitive: the reference configuration `x_REF` of paper 2.2
/// (grasp type `x3`, size `x2`, wrist `x1`) and how it was found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspDecision {
    /// The model the primitive is.
    pub model: ModelKind,
    /// The grasp type (`x3`).
    pub grasp_type: GraspType,
    /// The grasping dimension: diameter `d` (sphere, cylinder) or face width `w` (cuboid),
    /// metres.
    pub grasp_dim_m: f32,
    /// The length `l` the tree compared, metres (`None` for spheres and caps).
    pub length_m: Option<f32>,
    /// Cylinders only: frontal or top approach.
    pub approach: Option<Approach>,
    /// Grasp size (`x2`): grasping dimension + offset, clamped to `[0, max aperture]` of the
    /// grasp type, millimetres.
    pub size_mm: f32,
    /// True when the size was clamped to the aperture.
    pub size_clamped: bool,
    /// Wrist reference (`x1`), radians, pronation positive, inside the wrist range.
    pub wrist_rad: f32,
    /// The wrist angle that would align the hand exactly, before clamping (see
    /// [`WristSolution::required_rad`]), radians.
    pub wrist_required_rad: f32,
    /// True when the direction vector was flipped by 180 deg.
    pub wrist_flipped: bool,
    /// True when the wrist reference was clamped into the range.
    pub wrist_clamped: bool,
    /// The grasp direction (turned for lateral grasp, projected on X'OY', flipped), socket
    /// frame, unit: the camera `X'` axis points along it at `wrist_required_rad`.
    pub direction_socket: UnitVec3,
    /// Where the direction came from.
    pub direction_source: DirectionSource,
    /// The rules evaluated, in order.
    pub path: Vec<RuleFired>,
    /// Fallbacks taken.
    pub fallbacks: Vec<Fallback>,
}

/// A primitive, face or transform the decision cannot use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecisionError {
    /// The offending field, e.g. `"cylinder.radius_m"`.
    pub field: &'static str,
    /// What is wrong with it.
    pub problem: &'static str,
}

impl std::fmt::Display for DecisionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "decision input {}: {}", self.field, self.problem)
    }
}

impl std::error::Error for DecisionError {}

const NOT_POSITIVE: &str = "must be finite and greater than zero";
const NOT_FINITE: &str = "must be finite";

fn positive(field: &'static str, v: f32) -> Result<(), DecisionError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(DecisionError { field, problem: NOT_POSITIVE }) }
}

fn finite(field: &'static str, v: Vec3) -> Result<(), DecisionError> {
    if v.is_finite() { Ok(()) } else { Err(DecisionError { field, problem: NOT_FINITE }) }
}

fn validate(primitive: &Primitive, face: Option<&AimedFace>, t: &Isometry3) -> Result<(), DecisionError> {
    if !t.rotation.is_finite() || !t.translation_m.is_finite() {
        return Err(DecisionError { field: "socket_from_camera", problem: NOT_FINITE });
    }
    match primitive {
        Primitive::Sphere(s) => {
            finite("sphere.center_m", s.center_m)?;
            positive("sphere.radius_m", s.radius_m)
        }
        Primitive::Cylinder(c) => {
            finite("cylinder.center_m", c.center_m)?;
            finite("cylinder.axis", c.axis.get())?;
            positive("cylinder.radius_m", c.radius_m)?;
            if c.length_m.is_finite() && c.length_m >= 0.0 {
                Ok(())
            } else {
                Err(DecisionError { field: "cylinder.length_m", problem: "must be finite and not negative" })
            }
        }
        Primitive::Cuboid(b) => {
            finite("cuboid.center_m", b.center_m)?;
            for (i, a) in b.axes.iter().enumerate() {
                finite(["cuboid.axes[0]", "cuboid.axes[1]", "cuboid.axes[2]"][i], a.get())?;
            }
            for (i, &d) in b.dims_m.iter().enumerate() {
                positive(["cuboid.dims_m[0]", "cuboid.dims_m[1]", "cuboid.dims_m[2]"][i], d)?;
            }
            if let Some(f) = face {
                positive("face.length_m", f.length_m)?;
                positive("face.width_m", f.width_m)?;
                finite("face.length_axis", f.length_axis.get())?;
                finite("face.width_axis", f.width_axis.get())?;
            }
            Ok(())
        }
    }
}

/// Decides grasp type, size and wrist reference for one primitive.
///
/// `primitive` and `face` are in the camera frame of the depth frame they were fitted in;
/// `socket_from_camera` is that frame's transform (from the wrist angle at capture time, see
/// [`crate::frames::socket_from_camera`]). `face` is used for cuboids only. Steps:
/// 1. the model's decision tree gives the grasp type and grasping dimension ([`tree`]);
/// 2. the grasp direction (cylinder axis, face length axis, or socket `X`) is expressed in the
///    socket frame, turned clockwise by 90 deg for lateral grasp, projected on X'OY', and
///    converted to a wrist angle, flipped and clamped into the range ([`direction`]);
/// 3. size = grasping dimension + `size_offset_mm`, clamped to `[0, max aperture]` of the type
///    (110 mm palmar, 70 mm lateral).
///
/// Errors name the first non-finite or non-positive field.
pub fn decide(
    primitive: &Primitive,
    face: Option<&AimedFace>,
    socket_from_camera: &Isometry3,
    params: &DecisionParams,
) -> Result<GraspDecision, DecisionError> {
    validate(primitive, face, socket_from_camera)?;
    let mut outcome = match primitive {
        Primitive::Sphere(s) => tree::sphere_tree(s, params),
        Primitive::Cylinder(c) => tree::cylinder_tree(c, params),
        Primitive::Cuboid(b) => tree::cuboid_tree(b, face, params),
    };
    let grasp_type = outcome.grasp_type;
    let turn = |v: Vec3| match grasp_type {
        GraspType::Palmar => v,
        GraspType::Lateral => direction::turn_clockwise_quarter(v),
    };
    let range = &params.wrist_range;
    let socket_x = turn(Vec3::X);
    let mut direction_source = outcome.direction_source;
    let from_primitive = outcome
        .direction_camera
        .map(|d| turn(socket_from_camera.transform_vector(d)))
        .and_then(|d| wrist_for_direction(d, range, params.min_projected_norm));
    let solution = match from_primitive {
        Some(s) => s,
        None => {
            if outcome.direction_camera.is_some() {
                outcome.fallbacks.push(Fallback::DirectionAlongOpticalAxis);
                direction_source = DirectionSource::SocketX;
            }
            // The socket X axis always projects to unit length.
            wrist_for_direction(socket_x, range, 0.0)
                .ok_or(DecisionError { field: "decision_params.wrist_range", problem: "must be finite" })?
        }
    };
    let max_mm = grasp_type.max_aperture_mm();
    let raw_size_mm = outcome.grasp_dim_m * 1000.0 + params.size_offset_mm;
    let size_mm = if raw_size_mm.is_finite() { raw_size_mm.clamp(0.0, max_mm) } else { max_mm };
    Ok(GraspDecision {
        model: primitive.kind(),
        grasp_type,
        grasp_dim_m: outcome.grasp_dim_m,
        length_m: outcome.length_m,
        approach: outcome.approach,
        size_mm,
        size_clamped: !(0.0..=max_mm).contains(&raw_size_mm),
        wrist_rad: solution.wrist_rad,
        wrist_required_rad: solution.required_rad,
        wrist_flipped: solution.flipped,
        wrist_clamped: solution.clamped,
        direction_socket: solution.direction_socket,
        direction_source,
        path: outcome.path,
        fallbacks: outcome.fallbacks,
    })
}

#[cfg(test)]
mod tests;
