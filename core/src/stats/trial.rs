//! One row of the trial table: what happened in one grasp-and-place trial of the experiment
//! (paper 2.6: Phase I, objects 01-10 alone, 5 blocks; Phase II, the 16 objects in cluttered
//! scenes A-D, 3 blocks). The CSV form lives in `dorsal-drivers` (`drivers::trials`).

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::hand::GraspType;

/// Object number of Table 1, `01`..`16`, written with two digits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObjectId(u8);

impl ObjectId {
    /// Highest object number in Table 1.
    pub const MAX: u8 = 16;

    /// The object with number `n` in `1..=16`.
    pub fn new(n: u8) -> Option<Self> {
        (1..=Self::MAX).contains(&n).then_some(Self(n))
    }

    /// The object number, `1..=16`.
    pub fn number(self) -> u8 {
        self.0
    }

    /// Parses the two-digit form `"01"`..`"16"` (also accepts `"1"`..`"16"`).
    pub fn parse(s: &str) -> Option<Self> {
        if s.is_empty() || s.len() > 2 || !s.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        s.parse::<u8>().ok().and_then(Self::new)
    }
}

impl std::fmt::Display for ObjectId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:02}", self.0)
    }
}

impl Serialize for ObjectId {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for ObjectId {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let s = String::deserialize(deserializer)?;
        Self::parse(&s).ok_or_else(|| serde::de::Error::custom(format!("object id {s:?} is not 01..16")))
    }
}

/// One trial. Field names are the CSV column names (`_s` = seconds, as in the table's header).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Subject identifier, e.g. `"S01"`.
    pub subject: String,
    /// Experiment phase: 1 (objects alone) or 2 (cluttered scenes).
    pub phase: u32,
    /// Block number within the phase, from 1.
    pub block: u32,
    /// Trial number within the block, from 1.
    pub trial: u32,
    /// Target object (Table 1).
    pub object: ObjectId,
    /// Scene of Phase II (`"A"`..`"D"`); `None` in Phase I.
    pub scene: Option<String>,
    /// Time to accomplish the task, seconds (paper 2.7: start command to loss of contact force).
    pub tat_s: f64,
    /// When the user took over from automatic control, seconds after the trial start; `None` if
    /// they never did.
    pub takeover_s: Option<f64>,
    /// Grasp type the hand had at takeover; `None` without takeover.
    pub grasp_at_takeover: Option<GraspType>,
    /// Grasp type Table 1 prescribes for the target.
    pub expected_grasp: GraspType,
    /// Whether the object was placed in the drop area.
    pub success: bool,
    /// Path of the recording of the trial, if one was made.
    pub recording: Option<String>,
    /// Trial start on the session clock, seconds.
    pub t_start_s: f64,
    /// Trial end on the session clock, seconds.
    pub t_end_s: f64,
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;

    #[test]
    fn object_id_round_trips_two_digits() {
        let id = ObjectId::parse("07").unwrap();
        assert_eq!((id.number(), id.to_string()), (7, "07".to_string()));
        assert_eq!(ObjectId::parse("16").map(ObjectId::number), Some(16));
        for bad in ["", "0", "00", "17", "x1", "-1", "001", " 1"] {
            assert_eq!(ObjectId::parse(bad), None, "{bad:?}");
        }
    }
}
