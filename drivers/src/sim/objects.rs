//! The sixteen Table 1 objects as composites of primitives (paper section 2.6, Table 1), each
//! built in its **object frame**: world-aligned axes (z up, x to the user's right, y away from
//! the user), origin on the table top under the object's footprint centre.
//!
//! The dimensions come from `table1.json` (`dims_mm`). How each object stands follows Table 1's
//! orientation for the phase, and boxes are turned so that the face the camera sees from the
//! approach side has the grasp dimension as its width (the face's shorter edge):
//!
//! | object | phase I | phase II | face / part seen from the approach |
//! |---|---|---|---|
//! | 01 box 52x91x143 | vertical, side | same | side face 91 (y) x 143 (z) |
//! | 02/03 spray can | vertical, front | same | body 53 x 132, cap 34 x 27 on top |
//! | 04 ball 33 | on table, top | same | sphere |
//! | 05 tube 31x300 | vertical, front | horizontal along x, top | cylinder |
//! | 06 can 75x230 | horizontal along x, top | vertical, front | cylinder |
//! | 07 box 34x67x175 | vertical, side: face 34 (y) x 175 | tilted 20 deg sideways, front: face 34 (x) x 175 | |
//! | 08 box 52x91x143 | horizontal, top: top face 52 (y) x 143 (x) | same | |
//! | 09 bottle | vertical, front | same | opaque label band 63 x 55, clear plastic above and below |
//! | 10 ball 85 | on table, top | same | |
//! | 11 carton 55x55x95 | - | vertical, side: face 55 (y) x 95 | |
//! | 12 ball 65 | - | on table, top | |
//! | 13 box 25x65x101 | - | horizontal, front: face 65 (x) x 25 (z), 101 along y | |
//! | 14 wallet 26x100x200 | - | tilted, front | rounded spine, see [`WALLET_LEAN_RAD`] |
//! | 15 box 17x36x58 | - | vertical, front: face 17 (x) x 58 (z), 36 along y | |
//! | 16 cap sphere 38 | - | on table, top | opaque dome over a clear rim |
//!
//! The extra sizes the paper does not give (the bottle's clear parts, how far box 07 leans,
//! the wallet's lean) are named constants below, each with its reasoning.

use glam::{Mat3, Quat, Vec3};

use dorsal_core::geometry::{Isometry3, UnitVec3};

use super::scene::{Approach, GroundTruth, SceneError, ScenePart};
use super::shapes::{ClipPlane, PartShape, RoundedSlab};
use super::table1::{PhasePresentation, Table1Entry};

/// Millimetres to metres.
const M_PER_MM: f32 = 0.001;

/// Bottle 09: height of the clear plastic below the label, millimetres. A 0.5 L PET bottle
/// of 63-65 mm diameter is about 210 mm tall; the label band (55 mm, Table 1) sits a quarter
/// of the way up. Own estimate from common 0.5 L bottles; the paper gives only the label band.
pub const BOTTLE_BASE_MM: f32 = 55.0;
/// Bottle 09: height of the clear shoulder above the label (full diameter), millimetres.
pub const BOTTLE_SHOULDER_MM: f32 = 40.0;
/// Bottle 09: diameter of the clear neck, millimetres (a PCO 28 mm neck finish).
pub const BOTTLE_NECK_DIAMETER_MM: f32 = 27.0;
/// Bottle 09: height of the clear neck, millimetres.
pub const BOTTLE_NECK_MM: f32 = 45.0;
/// Bottle 09: the opaque screw cap, diameter and height, millimetres (PCO 28 cap).
pub const BOTTLE_CAP_MM: [f32; 2] = [30.0, 15.0];

/// Box 07 in Phase II ("tilted", front approach): it leans sideways by this angle (top towards
/// the user's left), so that the face seen from the front, 34 x 175 mm, is turned in the image
/// and the wrist has to follow. Own choice; the paper shows the scene only in Figure 4B.
pub const SLIM_BOX_LEAN_RAD: f32 = 20.0 * std::f32::consts::PI / 180.0;

/// Wallet 14 ("tilted", front approach, fitted by the paper as a cylinder of 26 mm diameter):
/// a 26 x 100 x 200 mm slab whose edges are fully rounded (radius 13 mm = half the
/// thickness). It rests on one long edge with the opposite long edge, its spine, raised
/// towards the user, the 100 mm axis at this angle above the table. The front approach for the
/// wallet then comes down at the same angle ([`WALLET_APPROACH_PITCH_RAD`]), so the camera
/// looks along the slab: its two faces are edge-on and what it sees is the rounded spine, a
/// cylinder of 26 mm diameter and 200 mm length, which is how the paper models the wallet.
/// Seen from any horizontal direction a flat face would dominate instead. (The simulator has
/// no gravity; in Figure 4B a real wallet is propped up by its neighbours.)
pub const WALLET_LEAN_RAD: f32 = 30.0 * std::f32::consts::PI / 180.0;
/// The wallet's approach comes down at the slab's lean, see [`WALLET_LEAN_RAD`].
pub const WALLET_APPROACH_PITCH_RAD: f32 = WALLET_LEAN_RAD;

/// Which phase of the experiment (Table 1 has one presentation per phase).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Phase I, single objects.
    One,
    /// Phase II, cluttered scenes.
    Two,
}

/// A part of an object model, in the object frame, with what the approach to it needs.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectPart {
    /// The part; `world_from_part` is `object_from_part` until the object is placed.
    pub part: ScenePart,
    /// Where the optical axis should pass at the end of the approach, object frame, metres
    /// (the part centre, or the wallet's spine axis).
    pub aim_point_m: Vec3,
    /// A downward pitch of the approach that replaces the scene default (the wallet's).
    pub approach_pitch_override_rad: Option<f32>,
}

/// An object model: its parts in the object frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectModel {
    /// The parts; those with ground truth can be targets.
    pub parts: Vec<ObjectPart>,
}

impl ObjectModel {
    /// The model moved to `world_from_object`.
    pub fn placed(self, world_from_object: Isometry3) -> Self {
        Self {
            parts: self
                .parts
                .into_iter()
                .map(|mut p| {
                    p.part.world_from_part = world_from_object * p.part.world_from_part;
                    p.aim_point_m = world_from_object.transform_point(p.aim_point_m);
                    p
                })
                .collect(),
        }
    }
}

/// Rotation taking a cylinder's local y axis to world z (standing).
fn standing() -> Quat {
    Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)
}

/// Rotation taking a cylinder's local y axis to world x (lying across the table).
fn lying_along_x() -> Quat {
    Quat::from_rotation_z(-std::f32::consts::FRAC_PI_2)
}

fn presentation(entry: &Table1Entry, phase: Phase) -> Result<&PhasePresentation, SceneError> {
    match phase {
        Phase::One => entry
            .phase1
            .as_ref()
            .ok_or_else(|| SceneError::Table1(format!("object {:02} is not in Phase I (Table 1)", entry.id))),
        Phase::Two => Ok(&entry.phase2),
    }
}

/// Table 1's ground truth for `entry` in `phase`.
pub fn ground_truth(entry: &Table1Entry, phase: Phase) -> Result<GroundTruth, SceneError> {
    let p = presentation(entry, phase)?;
    Ok(GroundTruth {
        object_id: entry.id,
        tag: entry.tag.clone(),
        kind: entry.model,
        dims_mm: entry.dims_mm.clone(),
        grasp_dim_mm: entry.grasp_dim_mm,
        grasp: entry.grasp,
        approach: p.approach,
        transparent: entry.transparent,
    })
}

fn dims_m(entry: &Table1Entry, n: usize) -> Result<Vec<f32>, SceneError> {
    if entry.dims_mm.len() != n {
        return Err(SceneError::Table1(format!(
            "object {:02} ({}): {} dimensions in table1.json, {n} expected",
            entry.id,
            entry.tag,
            entry.dims_mm.len()
        )));
    }
    Ok(entry.dims_mm.iter().map(|d| d * M_PER_MM).collect())
}

struct PartBuilder<'a> {
    entry: &'a Table1Entry,
}

impl PartBuilder<'_> {
    fn part(&self, what: &str, shape: PartShape, pose: Isometry3, target: Option<GroundTruth>) -> ObjectPart {
        ObjectPart {
            part: ScenePart {
                name: format!("{:02} {}: {what}", self.entry.id, self.entry.tag),
                object_id: self.entry.id,
                shape,
                world_from_part: pose,
                transparent: false,
                clip: None,
                ground_truth: target,
            },
            aim_point_m: pose.translation_m,
            approach_pitch_override_rad: None,
        }
    }

    fn clear(&self, what: &str, shape: PartShape, pose: Isometry3) -> ObjectPart {
        let mut p = self.part(what, shape, pose, None);
        p.part.transparent = true;
        p
    }
}

/// A box with edges `size_m` along the object axes, standing on the table.
fn box_on_table(size_m: Vec3) -> (PartShape, Isometry3) {
    (PartShape::cuboid(size_m), Isometry3::from_translation(Vec3::new(0.0, 0.0, 0.5 * size_m.z)))
}

/// The spray can: body (object 03) with the cap (object 02) on top. Both parts are targets.
pub fn spray_can(body: &Table1Entry, cap: &Table1Entry, phase: Phase) -> Result<ObjectModel, SceneError> {
    let b = dims_m(body, 2)?;
    let c = dims_m(cap, 2)?;
    let body_part = PartBuilder { entry: body }.part(
        "body",
        PartShape::cylinder(0.5 * b[0], b[1]),
        Isometry3::new(standing(), Vec3::new(0.0, 0.0, 0.5 * b[1])),
        Some(ground_truth(body, phase)?),
    );
    let cap_part = PartBuilder { entry: cap }.part(
        "cap",
        PartShape::cylinder(0.5 * c[0], c[1]),
        Isometry3::new(standing(), Vec3::new(0.0, 0.0, b[1] + 0.5 * c[1])),
        Some(ground_truth(cap, phase)?),
    );
    Ok(ObjectModel { parts: vec![body_part, cap_part] })
}

/// Builds object `entry` (any Table 1 object but the spray can's two parts, see
/// [`spray_can`]) as presented in `phase`.
pub fn object_model(entry: &Table1Entry, phase: Phase) -> Result<ObjectModel, SceneError> {
    let gt = Some(ground_truth(entry, phase)?);
    let pb = PartBuilder { entry };
    let whole = |shape: PartShape, pose: Isometry3| ObjectModel { parts: vec![pb.part("whole", shape, pose, gt.clone())] };
    let ball = |d: &[f32]| whole(PartShape::ball(0.5 * d[0]), Isometry3::from_translation(Vec3::new(0.0, 0.0, 0.5 * d[0])));
    let cuboid = |size: Vec3| {
        let (shape, pose) = box_on_table(size);
        whole(shape, pose)
    };
    let model = match (entry.id, phase) {
        // Box 01: the side face (seen from the user's right) is 91 x 143.
        (1, _) => {
            let d = dims_m(entry, 3)?;
            cuboid(Vec3::new(d[0], d[1], d[2]))
        }
        (2 | 3, _) => {
            return Err(SceneError::Table1(format!(
                "object {:02} is part of the spray can: build it with spray_can()",
                entry.id
            )));
        }
        (4 | 10 | 12, _) => ball(&dims_m(entry, 1)?),
        // Tube 05: vertical in Phase I, lying across the table in Phase II.
        (5, _) | (6, _) => {
            let d = dims_m(entry, 2)?;
            let vertical = matches!((entry.id, phase), (5, Phase::One) | (6, Phase::Two));
            if vertical {
                whole(PartShape::cylinder(0.5 * d[0], d[1]), Isometry3::new(standing(), Vec3::new(0.0, 0.0, 0.5 * d[1])))
            } else {
                whole(PartShape::cylinder(0.5 * d[0], d[1]), Isometry3::new(lying_along_x(), Vec3::new(0.0, 0.0, 0.5 * d[0])))
            }
        }
        // Slim box 07: Phase I side face 34 (y) x 175; Phase II front face 34 (x) x 175, leaning.
        (7, Phase::One) => {
            let d = dims_m(entry, 3)?;
            cuboid(Vec3::new(d[1], d[0], d[2]))
        }
        (7, Phase::Two) => {
            let d = dims_m(entry, 3)?;
            let size = Vec3::new(d[0], d[1], d[2]);
            // Lean the top towards -x about the y axis; the box then rests on a bottom edge.
            let lean = Quat::from_rotation_y(-SLIM_BOX_LEAN_RAD);
            let z_c = 0.5 * size.x * SLIM_BOX_LEAN_RAD.sin() + 0.5 * size.z * SLIM_BOX_LEAN_RAD.cos();
            whole(PartShape::cuboid(size), Isometry3::new(lean, Vec3::new(0.0, 0.0, z_c)))
        }
        // Box 08 lying: top face 52 (y) x 143 (x), 91 high.
        (8, _) => {
            let d = dims_m(entry, 3)?;
            cuboid(Vec3::new(d[2], d[0], d[1]))
        }
        (9, _) => return bottle(entry, phase),
        // Carton 11 standing: side face 55 (y) x 95.
        (11, _) => {
            let d = dims_m(entry, 3)?;
            cuboid(Vec3::new(d[1], d[0], d[2]))
        }
        // Pill box 13 lying: front face 65 (x) x 25 (z), the 101 edge pointing away.
        (13, _) => {
            let d = dims_m(entry, 3)?;
            cuboid(Vec3::new(d[1], d[2], d[0]))
        }
        (14, _) => return wallet(entry, phase),
        // Match box 15 standing: front face 17 (x) x 58 (z), 36 deep.
        (15, _) => {
            let d = dims_m(entry, 3)?;
            cuboid(Vec3::new(d[0], d[1], d[2]))
        }
        (16, _) => return deodorant_cap(entry, phase),
        (id, _) => return Err(SceneError::UnknownObject(id)),
    };
    Ok(model)
}

/// Bottle 09: clear base, opaque label band (the target, 63 x 55 mm), clear shoulder and neck,
/// opaque cap.
fn bottle(entry: &Table1Entry, phase: Phase) -> Result<ObjectModel, SceneError> {
    let d = dims_m(entry, 2)?;
    let (radius, label_h) = (0.5 * d[0], d[1]);
    let pb = PartBuilder { entry };
    let base_h = BOTTLE_BASE_MM * M_PER_MM;
    let shoulder_h = BOTTLE_SHOULDER_MM * M_PER_MM;
    let neck_h = BOTTLE_NECK_MM * M_PER_MM;
    let neck_r = 0.5 * BOTTLE_NECK_DIAMETER_MM * M_PER_MM;
    let (cap_r, cap_h) = (0.5 * BOTTLE_CAP_MM[0] * M_PER_MM, BOTTLE_CAP_MM[1] * M_PER_MM);
    let at = |z: f32| Isometry3::new(standing(), Vec3::new(0.0, 0.0, z));
    let mut z = 0.0;
    let mut parts = Vec::new();
    parts.push(pb.clear("clear base", PartShape::cylinder(radius, base_h), at(z + 0.5 * base_h)));
    z += base_h;
    parts.push(pb.part("label", PartShape::cylinder(radius, label_h), at(z + 0.5 * label_h), Some(ground_truth(entry, phase)?)));
    z += label_h;
    parts.push(pb.clear("clear shoulder", PartShape::cylinder(radius, shoulder_h), at(z + 0.5 * shoulder_h)));
    z += shoulder_h;
    parts.push(pb.clear("clear neck", PartShape::cylinder(neck_r, neck_h), at(z + 0.5 * neck_h)));
    z += neck_h;
    parts.push(pb.part("screw cap", PartShape::cylinder(cap_r, cap_h), at(z + 0.5 * cap_h), None));
    Ok(ObjectModel { parts })
}

/// Wallet 14: a rounded slab resting on one long edge, spine raised towards the user (see
/// [`WALLET_LEAN_RAD`]). Local frame of the slab: thickness along x, the 100 mm width along y
/// (spine at +y), the 200 mm length along z; placed with z along world x.
fn wallet(entry: &Table1Entry, phase: Phase) -> Result<ObjectModel, SceneError> {
    let d = dims_m(entry, 3)?;
    let (thickness, width, length) = (d[0], d[1], d[2]);
    let r = 0.5 * thickness;
    let slab = RoundedSlab { half_y_m: 0.5 * width - r, half_z_m: 0.5 * length - r, radius_m: r };
    let (s, c) = WALLET_LEAN_RAD.sin_cos();
    // Columns: local x (face normal, up and away), local y (towards the spine: up and towards
    // the user), local z (world x).
    let y_axis = Vec3::new(0.0, -c, s);
    let z_axis = Vec3::X;
    let x_axis = y_axis.cross(z_axis);
    let rot = Quat::from_mat3(&Mat3::from_cols(x_axis, y_axis, z_axis));
    // The lower edge's rounding centre is r above the table.
    let centre_z = r + slab.half_y_m * s;
    let pose = Isometry3::new(rot, Vec3::new(0.0, 0.0, centre_z));
    let mut part = PartBuilder { entry }.part("slab", PartShape::RoundedSlab(slab), pose, Some(ground_truth(entry, phase)?));
    part.aim_point_m = pose.transform_point(Vec3::new(0.0, slab.half_y_m, 0.0));
    part.approach_pitch_override_rad = Some(WALLET_APPROACH_PITCH_RAD);
    Ok(ObjectModel { parts: vec![part] })
}

/// Deodorant cap 16: a sphere of 38 mm whose lower rim is clear plastic: opaque above
/// [`DEO_CAP_CLEAR_RIM_FRACTION`] of the radius below the equator, clear below it. The paper
/// marks the cap as "containing a transparent part" without saying which, and fits it as a
/// sphere (3.1: its size over-estimated by about 1 cm, never its kind), so from the top
/// approach the camera must see an opaque convex dome: a clear dome would show the concave
/// inside of the lower half instead, which no sphere fit sees. The rim reads through to the
/// table (or gives no depth). The opaque part carries the ground truth.
fn deodorant_cap(entry: &Table1Entry, phase: Phase) -> Result<ObjectModel, SceneError> {
    let d = dims_m(entry, 1)?;
    let r = 0.5 * d[0];
    let pose = Isometry3::from_translation(Vec3::new(0.0, 0.0, r));
    let pb = PartBuilder { entry };
    let cut_m = DEO_CAP_CLEAR_RIM_FRACTION * r;
    // Kept side: normal . p <= offset. The opaque part keeps z >= -cut, the clear rim z <= -cut.
    let mut opaque = pb.part("opaque dome", PartShape::ball(r), pose, Some(ground_truth(entry, phase)?));
    opaque.part.clip = Some(ClipPlane { normal: UnitVec3::Z.flipped(), offset_m: cut_m });
    let mut rim = pb.clear("clear rim", PartShape::ball(r), pose);
    rim.part.clip = Some(ClipPlane { normal: UnitVec3::Z, offset_m: -cut_m });
    Ok(ObjectModel { parts: vec![opaque, rim] })
}

/// How far below the deodorant cap's equator its clear rim starts, as a fraction of the radius
/// (a modelling choice: about a third of the cap's height is a clear rim).
const DEO_CAP_CLEAR_RIM_FRACTION: f32 = 0.3;

/// The approach the phase uses for `entry`.
pub fn approach_of(entry: &Table1Entry, phase: Phase) -> Result<Approach, SceneError> {
    Ok(presentation(entry, phase)?.approach)
}
