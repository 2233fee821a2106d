//! Scenes: the parts the simulated camera sees, the table they stand on, and the targets of a
//! trial with their ground truth from Table 1 (paper section 2.6).
//!
//! World frame: z up, metres, the table top at `z = 0`; x to the user's right, y away from the
//! user across the table (the user stands at `y < 0`, facing +y).

use std::fmt;
use std::str::FromStr;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use dorsal_core::geometry::{Isometry3, UnitVec3};
use dorsal_core::hand::GraspType;
use dorsal_core::shapes::{Cuboid, Cylinder, ModelKind, Primitive, Sphere};

use super::shapes::{ClipPlane, PartShape};

/// Errors from building scenes and reading Table 1. Each names the bad input.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SceneError {
    /// Text that is not a scene name.
    #[error("unknown scene {0:?}: expected phase1/01 .. phase1/10 or phase2/A .. phase2/D")]
    BadSceneName(String),
    /// A scene id outside the library.
    #[error("no such scene: {0}")]
    UnknownScene(String),
    /// An object number outside Table 1.
    #[error("object {0} is not in Table 1 (objects are 1-16)")]
    UnknownObject(u8),
    /// A target place the scene does not have.
    #[error("scene {scene} has no target place {place} (places are {available})")]
    UnknownTarget {
        /// The scene.
        scene: String,
        /// The requested place.
        place: u8,
        /// The places it has.
        available: String,
    },
    /// Table 1 is malformed or does not say what a scene needs.
    #[error("{0}")]
    Table1(String),
}

/// One of the paper's scenes: Phase I single objects `phase1/01`..`phase1/10` (Table 1 order;
/// 02 and 03 are the cap and the body of the same spray can) and the Phase II cluttered scenes
/// `phase2/A`..`phase2/D`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SceneId {
    /// Phase I, object 1-10 alone at area A.
    Phase1(u8),
    /// Phase II scene 'A'-'D'.
    Phase2(char),
}

impl fmt::Display for SceneId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Phase1(n) => write!(f, "phase1/{n:02}"),
            Self::Phase2(c) => write!(f, "phase2/{c}"),
        }
    }
}

impl FromStr for SceneId {
    type Err = SceneError;

    /// Parses `phase1/NN` (NN = 1-10, one or two digits) and `phase2/L` (L = A-D, either case).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || SceneError::BadSceneName(s.to_string());
        let (phase, rest) = s.trim().split_once('/').ok_or_else(bad)?;
        match phase {
            "phase1" => {
                let n: u8 = rest.parse().map_err(|_| bad())?;
                if (1..=10).contains(&n) { Ok(Self::Phase1(n)) } else { Err(bad()) }
            }
            "phase2" => {
                let mut chars = rest.chars();
                match (chars.next(), chars.next()) {
                    (Some(c), None) if ('A'..='D').contains(&c.to_ascii_uppercase()) => {
                        Ok(Self::Phase2(c.to_ascii_uppercase()))
                    }
                    _ => Err(bad()),
                }
            }
            _ => Err(bad()),
        }
    }
}

impl Serialize for SceneId {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for SceneId {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let s = String::deserialize(deserializer)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// The side from which the hand approaches a target (Table 1 "approach" columns).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Approach {
    /// From the user's side of the table, forearm roughly horizontal.
    Front,
    /// From the object's side (the user's right), forearm roughly horizontal.
    Side,
    /// From above, forearm pointing down.
    Top,
}

impl Approach {
    /// Lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Front => "front",
            Self::Side => "side",
            Self::Top => "top",
        }
    }
}

impl fmt::Display for Approach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What a target is, from Table 1: what the perception and decision should find.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Table 1 object number (1-16).
    pub object_id: u8,
    /// Table 1 object tag.
    pub tag: String,
    /// The model the paper fits.
    pub kind: ModelKind,
    /// Table 1 dimensions, millimetres (see [`super::table1::Table1Entry::dims_mm`]).
    pub dims_mm: Vec<f32>,
    /// The target grasping dimension, millimetres.
    pub grasp_dim_mm: f32,
    /// The expected grasp.
    pub grasp: GraspType,
    /// The approach side in this scene's phase.
    pub approach: Approach,
    /// True when the object has a transparent part.
    pub transparent: bool,
}

/// One rigid part of a scene object.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenePart {
    /// Human-readable name, e.g. `"03 can_wd_spray: body"`.
    pub name: String,
    /// The Table 1 object this part belongs to (0 for props that are not in Table 1).
    pub object_id: u8,
    /// Geometry in the part frame.
    pub shape: PartShape,
    /// Where the part is.
    pub world_from_part: Isometry3,
    /// True when the camera sees through it (clear plastic).
    pub transparent: bool,
    /// Optional cut: only the kept side of the shape exists.
    pub clip: Option<ClipPlane>,
    /// Present when the part can be a target.
    pub ground_truth: Option<GroundTruth>,
}

impl ScenePart {
    /// The part's centre in the world, metres.
    pub fn center_m(&self) -> Vec3 {
        self.world_from_part.translation_m
    }

    /// The primitive the paper would ideally fit to this part, in the world frame: the ball,
    /// the cylinder or the box itself; for the wallet's rounded slab, the cylinder of its
    /// rounded spine (the edge at local +y). `None` for degenerate sizes.
    pub fn true_primitive(&self) -> Option<Primitive> {
        let t = &self.world_from_part;
        let axis = |v: Vec3| UnitVec3::new(t.transform_vector(v));
        match &self.shape {
            PartShape::Ball(b) => Sphere::new(t.translation_m, b.radius).map(Primitive::Sphere),
            PartShape::Cylinder(c) => Some(Primitive::Cylinder(Cylinder {
                center_m: t.translation_m,
                axis: axis(Vec3::Y)?,
                radius_m: c.radius_m,
                length_m: 2.0 * c.half_height_m,
            })),
            PartShape::Cuboid(b) => Some(Primitive::Cuboid(Cuboid {
                center_m: t.translation_m,
                axes: [axis(Vec3::X)?, axis(Vec3::Y)?, axis(Vec3::Z)?],
                dims_m: (b.half_extents * 2.0).to_array(),
            })),
            PartShape::RoundedSlab(s) => Some(Primitive::Cylinder(Cylinder {
                center_m: t.transform_point(Vec3::new(0.0, s.half_y_m, 0.0)),
                axis: axis(Vec3::Z)?,
                radius_m: s.radius_m,
                length_m: 2.0 * (s.half_z_m + s.radius_m),
            })),
        }
    }
}

/// A target of a trial: which part, what it is, and how the hand comes to it.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetSpec {
    /// Place in the scene, 1-4 (Phase I scenes have one target, place 1).
    pub place: u8,
    /// Index into [`Scene::parts`].
    pub part: usize,
    /// Table 1's description.
    pub ground_truth: GroundTruth,
    /// The approach side.
    pub approach: Approach,
    /// The direction the hand travels in on its way in, world frame: the camera's optical axis
    /// at the end of the approach.
    pub approach_dir: UnitVec3,
    /// The point the optical axis passes through at the end, world frame, metres: the part's
    /// centre (for the wallet, the axis of its rounded spine).
    pub aim_point_m: Vec3,
}

/// The table top: a rectangle at height `z_m`, and the floor below it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Table extent along world x, metres.
    pub x_range_m: [f32; 2],
    /// Table extent along world y, metres.
    pub y_range_m: [f32; 2],
    /// Height of the table top, metres (0 by the world's definition).
    pub z_m: f32,
    /// Height of the floor, metres (negative: below the table top).
    pub floor_z_m: f32,
}

impl Table {
    /// The experiment table: 1.6 m x 0.8 m, its near edge at `y = 0`, centred on x between
    /// areas A and B, top at z = 0, floor 0.75 m below (a standard 75 cm office table; the paper
    /// gives no table size, only that A and B are 50 cm apart on it).
    pub const EXPERIMENT: Self = Self { x_range_m: [-0.8, 0.8], y_range_m: [0.0, 0.8], z_m: 0.0, floor_z_m: -0.75 };

    /// True when the world point (x, y) lies over the table top.
    pub fn covers(&self, x_m: f32, y_m: f32) -> bool {
        (self.x_range_m[0]..=self.x_range_m[1]).contains(&x_m) && (self.y_range_m[0]..=self.y_range_m[1]).contains(&y_m)
    }
}

/// A scene: parts, the optional table, and the targets.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Which library scene this is; `None` for scenes built by hand ([`Scene::custom`]).
    pub id: Option<SceneId>,
    /// All parts, opaque and transparent.
    pub parts: Vec<ScenePart>,
    /// The targets, by place.
    pub targets: Vec<TargetSpec>,
    /// The table and floor (absent in hand-built test scenes).
    pub table: Option<Table>,
}

impl Scene {
    /// A scene built by hand: the given parts, no targets, optional table.
    pub fn custom(parts: Vec<ScenePart>, table: Option<Table>) -> Self {
        Self { id: None, parts, targets: Vec::new(), table }
    }

    /// The target at `place`.
    pub fn target(&self, place: u8) -> Option<&TargetSpec> {
        self.targets.iter().find(|t| t.place == place)
    }

    /// The target at `place`, or an error naming the scene and its places.
    pub fn target_or_err(&self, place: u8) -> Result<&TargetSpec, SceneError> {
        self.target(place).ok_or_else(|| SceneError::UnknownTarget {
            scene: self.name(),
            place,
            available: self.targets.iter().map(|t| t.place.to_string()).collect::<Vec<_>>().join(", "),
        })
    }

    /// The first target (place 1 in library scenes).
    pub fn default_target(&self) -> Option<&TargetSpec> {
        self.targets.iter().min_by_key(|t| t.place)
    }

    /// The scene's name for messages (`"custom"` for hand-built scenes).
    pub fn name(&self) -> String {
        self.id.map_or_else(|| "custom".to_string(), |id| id.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_ids_parse_and_print() {
        assert_eq!("phase1/03".parse::<SceneId>().unwrap(), SceneId::Phase1(3));
        assert_eq!("phase1/3".parse::<SceneId>().unwrap(), SceneId::Phase1(3));
        assert_eq!("phase2/b".parse::<SceneId>().unwrap(), SceneId::Phase2('B'));
        assert_eq!(SceneId::Phase1(3).to_string(), "phase1/03");
        assert_eq!(SceneId::Phase2('D').to_string(), "phase2/D");
        for bad in ["phase1/11", "phase1/00", "phase2/E", "phase3/A", "phase2/AB", "", "phase1/x"] {
            let err = bad.parse::<SceneId>().unwrap_err().to_string();
            assert!(err.contains(&format!("{bad:?}")), "{err}");
        }
        let json = serde_json::to_string(&SceneId::Phase2('C')).unwrap();
        assert_eq!(json, "\"phase2/C\"");
        assert_eq!(serde_json::from_str::<SceneId>(&json).unwrap(), SceneId::Phase2('C'));
    }
}
