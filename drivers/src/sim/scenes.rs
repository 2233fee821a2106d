//! The scene library: Phase I single objects and the four Phase II cluttered scenes (paper
//! section 2.6, Table 1, Figure 4).
//!
//! Areas A (pick-up) and B (drop) are 50 cm apart on the table (paper 2.6): A at
//! [`AREA_A_M`], B at [`AREA_B_M`]. Phase I puts one object at A. Phase II puts four objects
//! (A1..A4 etc., from `table1.json` `phase2.scene`) close together around A, a few centimetres
//! apart and never touching, as in Figure 4B; the layouts below are the simulator's own (the
//! paper shows the scenes only in a photograph). Objects approached from the front stand in the
//! front row, objects approached from the side at the user's right end of the scene, so every
//! target can be reached from its side without another object in the way.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use dorsal_core::geometry::{Isometry3, UnitVec3};

use super::objects::{Phase, approach_of, object_model, spray_can};
use super::scene::{Approach, GroundTruth, Scene, SceneError, SceneId, TargetSpec, Table};
use super::table1::{Table1Entry, table1};

/// Pick-up area A, world frame (centre of the area on the table top), metres: 0.40 m across
/// the table from its near edge, 0.25 m left of the table's centre line.
pub const AREA_A_M: Vec3 = Vec3::new(-0.25, 0.40, 0.0);
/// Drop area B, 50 cm to the right of A (paper 2.6: A and B are 50 cm apart).
pub const AREA_B_M: Vec3 = Vec3::new(0.25, 0.40, 0.0);

/// Downward pitch of front and side approaches: a standing user reaching to a table holds the
/// forearm slightly declined rather than level. Own choice (the paper says only front / side /
/// top); 10 deg keeps the target's front face the dominant one.
pub const FRONT_SIDE_PITCH_DOWN_RAD: f32 = 10.0 * std::f32::consts::PI / 180.0;

/// One object of a Phase II layout: object number and offset of its object frame from area A
/// (x to the right, y away from the user), metres.
#[derive(Clone, Copy, Debug)]
struct Placement {
    object: u8,
    offset_m: Vec2,
}

const fn at(object: u8, x_m: f32, y_m: f32) -> Placement {
    Placement { object, offset_m: Vec2::new(x_m, y_m) }
}

/// Phase II layouts: scene letter and its objects. Object 03 stands for the whole spray can
/// (cap 02 on body 03, places A2 and A3). Gaps between neighbours are 2-7 cm (a test checks
/// them with parry3d distance queries).
const PHASE2_LAYOUTS: [(char, &[Placement]); 4] = [
    ('A', &[at(11, 0.035, 0.0), at(3, -0.06, -0.02), at(12, -0.01, 0.085)]),
    ('B', &[at(13, -0.07, -0.05), at(4, -0.07, 0.04), at(14, 0.08, -0.02), at(8, 0.0, 0.125)]),
    ('C', &[at(7, -0.085, 0.0), at(15, 0.0, -0.04), at(6, 0.085, 0.0), at(16, 0.0, 0.045)]),
    ('D', &[at(9, -0.10, -0.02), at(10, -0.005, 0.0), at(1, 0.085, 0.0), at(5, 0.0, 0.095)]),
];

/// Every library scene: `phase1/01`..`phase1/10`, then `phase2/A`..`phase2/D`.
pub fn scene_ids() -> Vec<SceneId> {
    (1..=10).map(SceneId::Phase1).chain(['A', 'B', 'C', 'D'].map(SceneId::Phase2)).collect()
}

/// The travel direction of the hand for an approach side, world frame.
pub fn approach_direction(approach: Approach, pitch_down_rad: f32) -> UnitVec3 {
    let (s, c) = pitch_down_rad.sin_cos();
    let v = match approach {
        // Away from the user, across the table.
        Approach::Front => Vec3::new(0.0, c, -s),
        // From the user's right towards the left.
        Approach::Side => Vec3::new(-c, 0.0, -s),
        Approach::Top => Vec3::NEG_Z,
    };
    UnitVec3::new(v).unwrap_or(UnitVec3::Z.flipped())
}

fn entry(table: &[Table1Entry], id: u8) -> Result<&Table1Entry, SceneError> {
    table.iter().find(|e| e.id == id).ok_or(SceneError::UnknownObject(id))
}

/// Parts and targets of one placed object; `place_of` gives the target place of an object id.
fn add_object(
    scene: &mut Scene,
    table: &[Table1Entry],
    object: u8,
    phase: Phase,
    world_from_object: Isometry3,
    place_of: &dyn Fn(u8) -> Option<u8>,
) -> Result<(), SceneError> {
    let model = if object == 2 || object == 3 {
        spray_can(entry(table, 3)?, entry(table, 2)?, phase)?
    } else {
        object_model(entry(table, object)?, phase)?
    };
    for p in model.placed(world_from_object).parts {
        let index = scene.parts.len();
        if let Some(gt) = &p.part.ground_truth
            && let Some(place) = place_of(gt.object_id)
        {
            let approach = approach_of(entry(table, gt.object_id)?, phase)?;
            let pitch = p.approach_pitch_override_rad.unwrap_or(FRONT_SIDE_PITCH_DOWN_RAD);
            scene.targets.push(TargetSpec {
                place,
                part: index,
                ground_truth: gt.clone(),
                approach,
                approach_dir: approach_direction(approach, pitch),
                aim_point_m: p.aim_point_m,
            });
        }
        scene.parts.push(p.part);
    }
    Ok(())
}

/// The Phase II place (1-4) of object `id` in scene `letter`, from `table1.json`.
fn phase2_place(table: &[Table1Entry], letter: char, id: u8) -> Option<u8> {
    let e = table.iter().find(|e| e.id == id)?;
    let code = e.phase2.scene.as_deref()?;
    let mut chars = code.chars();
    (chars.next()? == letter).then_some(())?;
    chars.as_str().parse().ok()
}

/// Builds a library scene.
pub fn build_scene(id: SceneId) -> Result<Scene, SceneError> {
    let table = table1()?;
    let mut scene = Scene { id: Some(id), parts: Vec::new(), targets: Vec::new(), table: Some(Table::EXPERIMENT) };
    let at_area = |offset: Vec2| Isometry3::from_translation(AREA_A_M + offset.extend(0.0));
    match id {
        SceneId::Phase1(n) if (1..=10).contains(&n) => {
            // Phase I: the object alone at area A; 02 and 03 are the same spray can.
            add_object(&mut scene, &table, n, Phase::One, at_area(Vec2::ZERO), &|obj| (obj == n).then_some(1))?;
        }
        SceneId::Phase2(letter) => {
            let placements = PHASE2_LAYOUTS
                .iter()
                .find(|(l, _)| *l == letter)
                .map(|(_, p)| *p)
                .ok_or_else(|| SceneError::UnknownScene(id.to_string()))?;
            for p in placements {
                add_object(&mut scene, &table, p.object, Phase::Two, at_area(p.offset_m), &|obj| {
                    phase2_place(&table, letter, obj)
                })?;
            }
        }
        SceneId::Phase1(_) => return Err(SceneError::UnknownScene(id.to_string())),
    }
    scene.targets.sort_by_key(|t| t.place);
    let expected = match id {
        SceneId::Phase1(_) => 1,
        SceneId::Phase2(_) => 4,
    };
    if scene.targets.len() != expected {
        return Err(SceneError::Table1(format!(
            "scene {id}: {} targets found in table1.json, {expected} expected",
            scene.targets.len()
        )));
    }
    Ok(scene)
}

/// One part in a listing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartSummary {
    /// Index into `Scene::parts`.
    pub index: usize,
    /// Part name.
    pub name: String,
    /// Table 1 object number.
    pub object_id: u8,
    /// Primitive the part is made of ("ball", "box", "cylinder", "rounded slab").
    pub shape: String,
    /// Centre, world frame, metres.
    pub center_m: [f32; 3],
    /// Clear plastic.
    pub transparent: bool,
    /// Present when the part can be a target.
    pub ground_truth: Option<GroundTruth>,
}

/// One target in a listing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetSummary {
    /// Place 1-4.
    pub place: u8,
    /// Index of the target part.
    pub part: usize,
    /// Table 1 object number.
    pub object_id: u8,
    /// Table 1 tag.
    pub tag: String,
    /// Approach side.
    pub approach: Approach,
    /// Travel direction of the hand, world frame.
    pub approach_dir: [f32; 3],
    /// Aim point, world frame, metres.
    pub aim_point_m: [f32; 3],
}

/// A scene in a listing (`dorsal scene list`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneSummary {
    /// The scene.
    pub id: SceneId,
    /// All parts.
    pub parts: Vec<PartSummary>,
    /// The targets by place.
    pub targets: Vec<TargetSummary>,
}

impl SceneSummary {
    /// The summary of a scene (hand-built scenes have no id and are not summarised).
    pub fn of(scene: &Scene) -> Option<Self> {
        Some(Self {
            id: scene.id?,
            parts: scene
                .parts
                .iter()
                .enumerate()
                .map(|(index, p)| PartSummary {
                    index,
                    name: p.name.clone(),
                    object_id: p.object_id,
                    shape: p.shape.name().to_string(),
                    center_m: p.center_m().to_array(),
                    transparent: p.transparent,
                    ground_truth: p.ground_truth.clone(),
                })
                .collect(),
            targets: scene
                .targets
                .iter()
                .map(|t| TargetSummary {
                    place: t.place,
                    part: t.part,
                    object_id: t.ground_truth.object_id,
                    tag: t.ground_truth.tag.clone(),
                    approach: t.approach,
                    approach_dir: t.approach_dir.get().to_array(),
                    aim_point_m: t.aim_point_m.to_array(),
                })
                .collect(),
        })
    }
}

/// Every library scene with every part and its ground truth.
pub fn describe_scenes() -> Result<Vec<SceneSummary>, SceneError> {
    scene_ids()
        .into_iter()
        .map(|id| {
            let scene = build_scene(id)?;
            SceneSummary::of(&scene).ok_or_else(|| SceneError::UnknownScene(id.to_string()))
        })
        .collect()
}
