//! Table 1 of the paper (Castro & Dosen 2022, section 2.6): the sixteen objects, their
//! dimensions, the orientation and approach side in each phase, the Phase II scene place, the
//! model the paper fits and the expected grasp. Read from `drivers/data/table1.json`, which is
//! compiled into the crate.

use dorsal_core::hand::GraspType;
use dorsal_core::shapes::ModelKind;
use serde::{Deserialize, Serialize};

use super::scene::{Approach, SceneError};

/// The JSON text of Table 1 (`drivers/data/table1.json`).
pub const TABLE1_JSON: &str = include_str!("../../data/table1.json");

/// How an object is presented in one phase (Table 1 columns "angle" and "approach").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhasePresentation {
    /// The orientation on the table as the paper words it ("vertical", "horizontal", "on table",
    /// "tilted", "on top of 03").
    pub angle: String,
    /// The side the hand approaches from.
    pub approach: Approach,
    /// Phase II only: the scene letter and place, e.g. `"A2"`.
    #[serde(default)]
    pub scene: Option<String>,
}

/// One row of Table 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table1Entry {
    /// Object number, 1-16.
    pub id: u8,
    /// The paper's object tag, e.g. `"can_wd_spray"`.
    pub tag: String,
    /// Dimensions in millimetres: `[diameter, length]` for cylinders, `[diameter]` for spheres,
    /// the three edges for cuboids (and for the wallet, which the paper fits as a cylinder).
    pub dims_mm: Vec<f32>,
    /// The target grasping dimension (bold in Table 1), millimetres.
    pub grasp_dim_mm: f32,
    /// True for the objects with a transparent part (09, 16).
    #[serde(default)]
    pub transparent: bool,
    /// Phase I presentation; `None` for objects 11-16.
    pub phase1: Option<PhasePresentation>,
    /// Phase II presentation.
    pub phase2: PhasePresentation,
    /// The model the paper fits.
    pub model: ModelKind,
    /// The expected grasp.
    pub grasp: GraspType,
}

#[derive(Deserialize)]
struct Table1File {
    objects: Vec<Table1Entry>,
}

/// Parses Table 1 from JSON text. Errors name the file and what is wrong.
pub fn parse_table1(json: &str) -> Result<Vec<Table1Entry>, SceneError> {
    let file: Table1File = serde_json::from_str(json)
        .map_err(|e| SceneError::Table1(format!("drivers/data/table1.json: {e}")))?;
    for entry in &file.objects {
        if entry.dims_mm.is_empty() || entry.dims_mm.iter().any(|d| !(d.is_finite() && *d > 0.0)) {
            return Err(SceneError::Table1(format!(
                "drivers/data/table1.json: object {} dims_mm {:?} must be positive numbers",
                entry.id, entry.dims_mm
            )));
        }
        if !(entry.grasp_dim_mm.is_finite() && entry.grasp_dim_mm > 0.0) {
            return Err(SceneError::Table1(format!(
                "drivers/data/table1.json: object {} grasp_dim_mm {} must be positive",
                entry.id, entry.grasp_dim_mm
            )));
        }
    }
    Ok(file.objects)
}

/// The sixteen rows of Table 1, in the table's order.
pub fn table1() -> Result<Vec<Table1Entry>, SceneError> {
    parse_table1(TABLE1_JSON)
}

/// The row for object `id` (1-16).
pub fn table1_entry(id: u8) -> Result<Table1Entry, SceneError> {
    table1()?.into_iter().find(|e| e.id == id).ok_or(SceneError::UnknownObject(id))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_sixteen_objects_and_rejects_bad_json() {
        let t = table1().unwrap();
        assert_eq!(t.len(), 16);
        assert_eq!(t[2].tag, "can_wd_spray");
        assert_eq!(t[2].model, ModelKind::Cylinder);
        assert!(t[8].transparent && !t[0].transparent);
        assert!(t[10].phase1.is_none());
        assert_eq!(t[15].phase2.scene.as_deref(), Some("C4"));
        let err = parse_table1("{\"objects\": [1]}").unwrap_err().to_string();
        assert!(err.contains("table1.json"), "{err}");
        let bad = TABLE1_JSON.replacen("[52, 91, 143]", "[52, -1, 143]", 1);
        assert!(parse_table1(&bad).unwrap_err().to_string().contains("object 1"));
        assert!(matches!(table1_entry(17), Err(SceneError::UnknownObject(17))));
    }
}
