//! The experiment's protocols (paper 2.6): which target each trial of each block has.
//!
//! - [`phase1`]: objects 01-10 one at a time, in the Table 1 order ("devised to maximally
//!   challenge the system": each next object needs another wrist angle), 5 blocks.
//! - [`phase2`]: the 16 objects in the four cluttered scenes A-D (Table 1's "P.II scene" column),
//!   the scenes "in a randomized order per block" (seeded), the four targets of a scene in their
//!   place order (A1..A4; the paper does not give the order within a scene), 3 blocks.
//! - [`Protocol::from_json`]: a custom protocol (objects or parts, order, blocks, randomisation).
//!
//! A custom protocol file:
//! ```json
//! { "name": "caps", "phase": 3, "blocks": 2, "randomise": "items", "seed": 7,
//!   "items": [ {"object": "02"}, {"scene": "A", "place": 2}, {"scene": "B"} ] }
//! ```
//! `{"object": "NN"}` is the Phase I presentation of object NN (01-10: the object alone, the cap
//! 02 on its can); `{"scene": "L", "place": P}` one target (part) of a Phase II scene; `{"scene":
//! "L"}` all four targets of the scene in place order, kept together. `randomise` is `"none"`
//! (the listed order every block), `"items"` (every target shuffled per block) or `"groups"`
//! (the listed entries shuffled per block, a scene's targets staying together in order, as the
//! paper's Phase II); `phase` (default 1) and `seed` (default 0) are optional.

use serde::{Deserialize, Serialize};

use dorsal_core::hand::GraspType;
use dorsal_core::rng::SeededRng;
use dorsal_core::stats::ObjectId;
use dorsal_drivers::sim::SceneId;
use dorsal_drivers::sim::table1::{Table1Entry, table1};

/// Blocks of Phase I (paper 2.6: "five blocks of the ten-objects sequence").
pub const PHASE1_BLOCKS: u32 = 5;
/// Blocks of Phase II (paper 2.6: "three blocks of these four scenes").
pub const PHASE2_BLOCKS: u32 = 3;
/// Noise stream of the Phase II scene order (forked from the protocol seed).
pub const ORDER_STREAM: u64 = 0x4f52_4452;

/// One trial of a protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannedTrial {
    /// Phase number of the trial table.
    pub phase: u32,
    /// Block, from 1.
    pub block: u32,
    /// Trial within the block, from 1.
    pub trial: u32,
    /// The scene.
    pub scene: SceneId,
    /// The target's place in the scene (1 in Phase I scenes).
    pub place: u8,
    /// Table 1 object.
    pub object: ObjectId,
    /// Table 1 grasp type (the experimenter indicates it, paper 2.6).
    pub expected_grasp: GraspType,
    /// Table 1 grasping dimension, millimetres (what the hand must open around).
    pub grasp_dim_mm: f32,
    /// Phase II scene letter for the trial table; `None` for Phase I scenes.
    pub scene_letter: Option<String>,
}

/// A protocol: its trials in the order they are run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// Name, e.g. `"phase1"`.
    pub name: String,
    /// Every trial, block by block.
    pub trials: Vec<PlannedTrial>,
}

/// A protocol that could not be built; the message names the file and field.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ProtocolError(pub String);

impl std::fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ProtocolError {}

/// How a custom protocol reorders its entries per block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Randomise {
    /// The listed order every block.
    #[default]
    None,
    /// Every target shuffled per block.
    Items,
    /// The listed entries shuffled per block; a scene's targets stay together.
    Groups,
}

/// One entry of a custom protocol file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolItem {
    /// Phase I object, `"01"`..`"10"`.
    #[serde(default)]
    pub object: Option<String>,
    /// Phase II scene letter, `"A"`..`"D"`.
    #[serde(default)]
    pub scene: Option<String>,
    /// Place in the scene, 1-4; absent = all four.
    #[serde(default)]
    pub place: Option<u8>,
}

/// A custom protocol file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolFile {
    /// Name (default "custom").
    #[serde(default)]
    pub name: Option<String>,
    /// Phase number written to the trial table (default 1).
    #[serde(default)]
    pub phase: Option<u32>,
    /// Number of blocks, at least 1.
    pub blocks: u32,
    /// Reordering per block.
    #[serde(default)]
    pub randomise: Randomise,
    /// Seed of the reordering (default 0).
    #[serde(default)]
    pub seed: u64,
    /// The entries.
    pub items: Vec<ProtocolItem>,
}

/// A target before it is numbered: scene, place, Table 1 row.
#[derive(Clone, Debug)]
struct Target {
    scene: SceneId,
    place: u8,
    object: ObjectId,
    grasp: GraspType,
    grasp_dim_mm: f32,
    letter: Option<String>,
}

fn table() -> Result<Vec<Table1Entry>, ProtocolError> {
    table1().map_err(|e| ProtocolError(e.to_string()))
}

fn phase1_target(entry: &Table1Entry) -> Result<Target, ProtocolError> {
    let object = ObjectId::new(entry.id).ok_or_else(|| ProtocolError(format!("Table 1 id {}", entry.id)))?;
    Ok(Target {
        scene: SceneId::Phase1(entry.id),
        place: 1,
        object,
        grasp: entry.grasp,
        grasp_dim_mm: entry.grasp_dim_mm,
        letter: None,
    })
}

/// The four targets of Phase II scene `letter`, in place order.
fn scene_targets(rows: &[Table1Entry], letter: char) -> Result<Vec<Target>, ProtocolError> {
    let mut targets = Vec::new();
    for e in rows {
        let Some(at) = e.phase2.scene.as_deref() else { continue };
        let mut chars = at.chars();
        let (Some(l), Ok(place)) = (chars.next(), chars.as_str().parse::<u8>()) else { continue };
        if l == letter {
            let object = ObjectId::new(e.id).ok_or_else(|| ProtocolError(format!("Table 1 id {}", e.id)))?;
            targets.push(Target {
                scene: SceneId::Phase2(letter),
                place,
                object,
                grasp: e.grasp,
                grasp_dim_mm: e.grasp_dim_mm,
                letter: Some(letter.to_string()),
            });
        }
    }
    targets.sort_by_key(|t| t.place);
    if targets.is_empty() {
        return Err(ProtocolError(format!("Table 1 has no Phase II scene {letter}")));
    }
    Ok(targets)
}

/// Fisher-Yates shuffle with the project RNG.
fn shuffle<T>(v: &mut [T], rng: &mut SeededRng) {
    for i in (1..v.len()).rev() {
        let j = rng.below(i + 1);
        v.swap(i, j);
    }
}

/// Numbers `groups` (each block reordered by `randomise`) into trials.
fn build(
    name: &str,
    phase: u32,
    blocks: u32,
    groups: &[Vec<Target>],
    randomise: Randomise,
    seed: u64,
) -> Protocol {
    let mut rng = SeededRng::new(seed).fork(ORDER_STREAM);
    let mut trials = Vec::new();
    for block in 1..=blocks {
        let mut order: Vec<Target> = match randomise {
            Randomise::None => groups.iter().flatten().cloned().collect(),
            Randomise::Groups => {
                let mut g = groups.to_vec();
                shuffle(&mut g, &mut rng);
                g.into_iter().flatten().collect()
            }
            Randomise::Items => {
                let mut v: Vec<Target> = groups.iter().flatten().cloned().collect();
                shuffle(&mut v, &mut rng);
                v
            }
        };
        for (i, t) in order.drain(..).enumerate() {
            trials.push(PlannedTrial {
                phase,
                block,
                trial: i as u32 + 1,
                scene: t.scene,
                place: t.place,
                object: t.object,
                expected_grasp: t.grasp,
                grasp_dim_mm: t.grasp_dim_mm,
                scene_letter: t.letter,
            });
        }
    }
    Protocol { name: name.to_string(), trials }
}

/// Phase I (see the module docs).
pub fn phase1() -> Result<Protocol, ProtocolError> {
    let rows = table()?;
    let groups: Vec<Vec<Target>> =
        rows.iter().filter(|e| e.phase1.is_some()).map(|e| phase1_target(e).map(|t| vec![t])).collect::<Result<_, _>>()?;
    Ok(build("phase1", 1, PHASE1_BLOCKS, &groups, Randomise::None, 0))
}

/// Phase II with the scene order drawn from `seed` (see the module docs).
pub fn phase2(seed: u64) -> Result<Protocol, ProtocolError> {
    let rows = table()?;
    let groups: Vec<Vec<Target>> = ['A', 'B', 'C', 'D'].iter().map(|&l| scene_targets(&rows, l)).collect::<Result<_, _>>()?;
    Ok(build("phase2", 2, PHASE2_BLOCKS, &groups, Randomise::Groups, seed))
}

impl Protocol {
    /// Parses a custom protocol; `file` names it in errors.
    pub fn from_json(text: &str, file: &str) -> Result<Self, ProtocolError> {
        let spec: ProtocolFile = serde_json::from_str(text).map_err(|e| ProtocolError(format!("{file}: {e}")))?;
        if spec.blocks == 0 {
            return Err(ProtocolError(format!("{file}: field blocks must be at least 1")));
        }
        let phase = spec.phase.unwrap_or(1);
        if phase == 0 {
            return Err(ProtocolError(format!("{file}: field phase must be at least 1")));
        }
        if spec.items.is_empty() {
            return Err(ProtocolError(format!("{file}: field items is empty")));
        }
        let rows = table()?;
        let mut groups = Vec::new();
        for (i, item) in spec.items.iter().enumerate() {
            let field = |f: &str| format!("{file}: items[{i}].{f}");
            let group = match (&item.object, &item.scene) {
                (Some(o), None) => {
                    if item.place.is_some() {
                        return Err(ProtocolError(format!("{} goes with scene, not object", field("place"))));
                    }
                    let id = ObjectId::parse(o)
                        .ok_or_else(|| ProtocolError(format!("{} = {o:?} is not an object 01..16", field("object"))))?;
                    let entry = rows.iter().find(|e| e.id == id.number() && e.phase1.is_some()).ok_or_else(|| {
                        ProtocolError(format!(
                            "{} = {o:?} has no Phase I presentation (objects 11-16 appear only in scenes)",
                            field("object")
                        ))
                    })?;
                    vec![phase1_target(entry)?]
                }
                (None, Some(s)) => {
                    let mut chars = s.trim().chars();
                    let letter = match (chars.next(), chars.next()) {
                        (Some(c), None) if ('A'..='D').contains(&c.to_ascii_uppercase()) => c.to_ascii_uppercase(),
                        _ => return Err(ProtocolError(format!("{} = {s:?} is not a scene A..D", field("scene")))),
                    };
                    let all = scene_targets(&rows, letter)?;
                    match item.place {
                        None => all,
                        Some(p) => {
                            let t = all.into_iter().find(|t| t.place == p).ok_or_else(|| {
                                ProtocolError(format!("{} = {p} is not a place 1..4 of scene {letter}", field("place")))
                            })?;
                            vec![t]
                        }
                    }
                }
                (Some(_), Some(_)) => {
                    return Err(ProtocolError(format!("{file}: items[{i}] has both object and scene")));
                }
                (None, None) => {
                    return Err(ProtocolError(format!("{file}: items[{i}] needs object or scene")));
                }
            };
            groups.push(group);
        }
        let name = spec.name.unwrap_or_else(|| "custom".to_string());
        Ok(build(&name, phase, spec.blocks, &groups, spec.randomise, spec.seed))
    }

    /// Reads a custom protocol file.
    pub fn from_file(path: &std::path::Path) -> Result<Self, ProtocolError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ProtocolError(format!("{file}: {e}")))?;
        Self::from_json(&text, &file)
    }

    /// Number of blocks.
    pub fn blocks(&self) -> u32 {
        self.trials.iter().map(|t| t.block).max().unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids(p: &Protocol, block: u32) -> Vec<u8> {
        p.trials.iter().filter(|t| t.block == block).map(|t| t.object.number()).collect()
    }

    #[test]
    fn phase1_is_table1_order_five_blocks() {
        let p = phase1().unwrap();
        assert_eq!(p.trials.len(), 50);
        for b in 1..=5 {
            assert_eq!(ids(&p, b), (1..=10).collect::<Vec<u8>>());
        }
        let t = &p.trials[11];
        assert_eq!((t.block, t.trial, t.scene, t.place), (2, 2, SceneId::Phase1(2), 1));
        assert_eq!(t.expected_grasp, GraspType::Lateral);
        assert!(p.trials.iter().all(|t| t.phase == 1 && t.scene_letter.is_none()));
    }

    #[test]
    fn phase2_shuffles_whole_scenes_per_block_from_the_seed() {
        let p = phase2(3).unwrap();
        assert_eq!(p.trials.len(), 48);
        let mut all: Vec<u8> = ids(&p, 1);
        all.sort_unstable();
        assert_eq!(all, (1..=16).collect::<Vec<u8>>());
        for b in 1..=3 {
            let block: Vec<&PlannedTrial> = p.trials.iter().filter(|t| t.block == b).collect();
            for scene in block.chunks(4) {
                assert!(scene.iter().all(|t| t.scene == scene[0].scene), "a scene stays together");
                assert_eq!(scene.iter().map(|t| t.place).collect::<Vec<_>>(), vec![1, 2, 3, 4]);
            }
        }
        assert_eq!(p, phase2(3).unwrap(), "deterministic");
        // Some seed gives different orders in different blocks and from another seed.
        let orders = |p: &Protocol| -> Vec<Vec<SceneId>> {
            (1..=3).map(|b| p.trials.iter().filter(|t| t.block == b).step_by(4).map(|t| t.scene).collect()).collect()
        };
        let o = orders(&p);
        assert!(o[0] != o[1] || o[1] != o[2]);
        assert!((0..20).any(|s| orders(&phase2(s).unwrap()) != o));
        // Scene A: 11 (A1), 02 (A2), 03 (A3), 12 (A4).
        let a: Vec<u8> =
            p.trials.iter().filter(|t| t.block == 1 && t.scene == SceneId::Phase2('A')).map(|t| t.object.number()).collect();
        assert_eq!(a, vec![11, 2, 3, 12]);
    }

    #[test]
    fn custom_protocols_and_their_errors() {
        let text = r#"{"name": "x", "phase": 3, "blocks": 2, "randomise": "none",
            "items": [{"object": "02"}, {"scene": "b", "place": 2}, {"scene": "C"}]}"#;
        let p = Protocol::from_json(text, "p.json").unwrap();
        assert_eq!(p.trials.len(), 12);
        assert_eq!(ids(&p, 2), vec![2, 4, 7, 15, 6, 16]);
        assert_eq!(p.trials[1].scene_letter.as_deref(), Some("B"));
        assert!(p.trials.iter().all(|t| t.phase == 3));
        let shuffled = Protocol::from_json(&text.replace("\"none\"", "\"items\""), "p.json").unwrap();
        let mut sorted = ids(&shuffled, 1);
        sorted.sort_unstable();
        assert_eq!(sorted, vec![2, 4, 6, 7, 15, 16]);
        for (bad, want) in [
            (r#"{"blocks": 0, "items": [{"object": "01"}]}"#, "p.json: field blocks"),
            (r#"{"blocks": 1, "items": []}"#, "field items is empty"),
            (r#"{"blocks": 1, "items": [{"object": "12"}]}"#, "items[0].object = \"12\" has no Phase I"),
            (r#"{"blocks": 1, "items": [{"object": "1x"}]}"#, "items[0].object"),
            (r#"{"blocks": 1, "items": [{"object": "01"}, {"scene": "E"}]}"#, "items[1].scene = \"E\""),
            (r#"{"blocks": 1, "items": [{"scene": "A", "place": 5}]}"#, "items[0].place = 5"),
            (r#"{"blocks": 1, "items": [{"object": "01", "scene": "A"}]}"#, "both object and scene"),
            (r#"{"blocks": 1, "items": [{}]}"#, "needs object or scene"),
            (r#"{"blocks": 1, "items": [{"objekt": "01"}]}"#, "unknown field `objekt`"),
            (r#"{"items": []}"#, "missing field `blocks`"),
        ] {
            let e = Protocol::from_json(bad, "p.json").unwrap_err().0;
            assert!(e.contains(want) && e.starts_with("p.json"), "{bad}: {e}");
        }
    }
}
