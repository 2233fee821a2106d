//! Automatic flags (issue 6): the moments of a session worth looking at, found from what was
//! recorded, each with the time and the frame to jump to.
//!
//! - [`FlagKind::NoTarget`]: the target was lost: a processed frame without a target after
//!   one with a target (the frames before the first target, while the hand is still far away,
//!   are not flagged; a session that never finds a target gets one flag at its first frame).
//! - [`FlagKind::ModelKindFlip`]: the chosen model differs from the previous frame's.
//! - [`FlagKind::GraspVoteFlip`]: the grasp type after the majority vote changed.
//! - [`FlagKind::LowFitScore`]: the chosen model explains less than
//!   [`FlagParams::low_score`] of the target.
//! - [`FlagKind::NearMinDepth`]: the chosen primitive's nearest surface is closer to the
//!   camera than [`FlagParams::min_depth_m`] plus [`FlagParams::min_depth_margin_m`].
//! - [`FlagKind::TakeoverGraspMismatch`]: the user took over (EMG wrist extension, paper 2.2)
//!   with the hand in a grasp type other than the target's expected one (Table 1).

use serde::{Deserialize, Serialize};

use dorsal_core::decision::FilteredDecision;
use dorsal_core::hand::GraspType;
use dorsal_core::shapes::Primitive;
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::{
    Channel, DecisionRecord, PerceptionRecord, SessionReader, TrialEvent, TrialEventKind,
};

use crate::runtime::recording::info_keys;

/// What a flag is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlagKind {
    /// The target was lost (or never found).
    NoTarget,
    /// The chosen model changed kind.
    ModelKindFlip,
    /// The voted grasp type changed.
    GraspVoteFlip,
    /// The chosen model's score is low.
    LowFitScore,
    /// The target is near the camera's minimum depth.
    NearMinDepth,
    /// The user took over with a grasp type other than the expected one.
    TakeoverGraspMismatch,
}

impl FlagKind {
    /// Every kind.
    pub const ALL: [Self; 6] = [
        Self::NoTarget,
        Self::ModelKindFlip,
        Self::GraspVoteFlip,
        Self::LowFitScore,
        Self::NearMinDepth,
        Self::TakeoverGraspMismatch,
    ];

    /// Short name for lists.
    pub fn name(self) -> &'static str {
        match self {
            Self::NoTarget => "no target",
            Self::ModelKindFlip => "model flip",
            Self::GraspVoteFlip => "grasp vote flip",
            Self::LowFitScore => "low fit score",
            Self::NearMinDepth => "near minimum depth",
            Self::TakeoverGraspMismatch => "takeover grasp mismatch",
        }
    }
}

/// One flag.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Flag {
    /// What.
    pub kind: FlagKind,
    /// When (the frame's capture time, or the event's time).
    pub timestamp: Timestamp,
    /// The processed frame, if the flag is about one.
    pub frame_index: Option<u64>,
    /// Human-readable detail with the values.
    pub detail: String,
}

/// Thresholds of the flags.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FlagParams {
    /// A chosen model's score below this is flagged. Default 0.35: on the real PCL captures the
    /// right model explains 38-53 % of the target (`SelectParams::min_inlier_fraction` docs,
    /// `tests/fit_real.rs`); below that the choice is shaky though above the 0.2 acceptance.
    pub low_score: f32,
    /// The D435's minimum depth at 424 x 240, metres. Default 0.084 (facts.md: f * B / 126 px,
    /// about 84 mm; closer, the camera may return ghost depth).
    pub min_depth_m: f32,
    /// Margin above the minimum depth, metres. Default 0.010: the depth noise and 1 mm
    /// quantisation at 100 mm are far below it, so a surface inside the margin is close enough
    /// that the next few millimetres of approach reach the unreliable zone.
    pub min_depth_margin_m: f32,
}

impl Default for FlagParams {
    fn default() -> Self {
        Self { low_score: 0.35, min_depth_m: 0.084, min_depth_margin_m: 0.010 }
    }
}

/// Depth (camera z) of the primitive's nearest surface, metres: its centre's depth minus its
/// half extent along the camera z axis.
pub fn nearest_depth_m(p: &Primitive) -> f32 {
    match p {
        Primitive::Sphere(s) => s.center_m.z - s.radius_m,
        Primitive::Cylinder(c) => {
            let az = c.axis.get().z.abs().min(1.0);
            c.center_m.z - (c.radius_m * (1.0 - az * az).sqrt() + 0.5 * c.length_m * az)
        }
        Primitive::Cuboid(b) => {
            let half: f32 = b.axes.iter().zip(b.dims_m).map(|(a, d)| 0.5 * d * a.get().z.abs()).sum();
            b.center_m.z - half
        }
    }
}

/// A takeover: when, and the grasp type the hand was in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Takeover {
    /// When.
    pub timestamp: Timestamp,
    /// The hand's grasp type then, if known.
    pub grasp: Option<GraspType>,
}

/// Finds the flags from the recorded series (pure; see the module docs). `filtered` are the
/// filtered decisions in time order; `expected` the target's Table 1 grasp type, if known.
pub fn flags_from(
    perception: &[PerceptionRecord],
    filtered: &[FilteredDecision],
    takeovers: &[Takeover],
    expected: Option<GraspType>,
    params: &FlagParams,
) -> Vec<Flag> {
    let mut flags = Vec::new();
    let mut seen_target = false;
    let mut prev_had_target = false;
    let mut prev_model: Option<dorsal_core::shapes::ModelKind> = None;
    for r in perception {
        let flag = |kind, detail: String| Flag { kind, timestamp: r.timestamp, frame_index: Some(r.frame_index), detail };
        match r.target {
            Some(_) => {
                seen_target = true;
                prev_had_target = true;
            }
            None => {
                if prev_had_target {
                    flags.push(flag(FlagKind::NoTarget, "target lost".into()));
                }
                prev_had_target = false;
            }
        }
        if let Some(m) = r.chosen {
            if let Some(p) = prev_model
                && p != m
            {
                flags.push(flag(FlagKind::ModelKindFlip, format!("{} -> {}", p.name(), m.name())));
            }
            prev_model = Some(m);
        }
        if let Some(fit) = r.chosen_fit() {
            if fit.score < params.low_score {
                flags.push(flag(
                    FlagKind::LowFitScore,
                    format!("{} score {:.2} < {:.2}", fit.primitive.kind().name(), fit.score, params.low_score),
                ));
            }
            let near = nearest_depth_m(&fit.primitive);
            let limit = params.min_depth_m + params.min_depth_margin_m;
            if near.is_finite() && near < limit {
                flags.push(flag(
                    FlagKind::NearMinDepth,
                    format!("nearest surface at {:.0} mm < {:.0} mm", near * 1e3, limit * 1e3),
                ));
            }
        }
    }
    if !seen_target && let Some(r) = perception.first() {
        flags.push(Flag {
            kind: FlagKind::NoTarget,
            timestamp: r.timestamp,
            frame_index: Some(r.frame_index),
            detail: "no target in the whole recording".into(),
        });
    }
    for w in filtered.windows(2) {
        if w[0].grasp_type != w[1].grasp_type {
            flags.push(Flag {
                kind: FlagKind::GraspVoteFlip,
                timestamp: w[1].timestamp,
                frame_index: perception.iter().find(|r| r.timestamp == w[1].timestamp).map(|r| r.frame_index),
                detail: format!(
                    "{} -> {} ({} of {} votes)",
                    w[0].grasp_type.name(),
                    w[1].grasp_type.name(),
                    w[1].vote.votes,
                    w[1].vote.total
                ),
            });
        }
    }
    if let Some(want) = expected {
        for t in takeovers {
            if let Some(got) = t.grasp
                && got != want
            {
                flags.push(Flag {
                    kind: FlagKind::TakeoverGraspMismatch,
                    timestamp: t.timestamp,
                    frame_index: None,
                    detail: format!("took over in {} grasp, expected {}", got.name(), want.name()),
                });
            }
        }
    }
    flags.sort_by_key(|f| (f.timestamp, f.kind));
    flags
}

/// The takeovers of a recording: its trial `takeover` events (their note is the grasp type).
pub fn takeovers(events: &[TrialEvent]) -> Vec<Takeover> {
    events
        .iter()
        .filter(|e| e.kind == TrialEventKind::Takeover)
        .map(|e| Takeover { timestamp: e.timestamp, grasp: GraspType::parse(&e.note) })
        .collect()
}

/// Finds the flags of a recorded session.
pub fn find_flags(reader: &SessionReader, params: &FlagParams) -> anyhow::Result<Vec<Flag>> {
    let perception = reader.perception()?;
    let filtered: Vec<FilteredDecision> = reader
        .json::<DecisionRecord<FilteredDecision>>(Channel::DecisionFiltered)?
        .into_iter()
        .map(|d| d.decision)
        .collect();
    let events: Vec<TrialEvent> = reader.json(Channel::Trial)?;
    let expected = reader
        .session_info()
        .and_then(|i| i.extra.get(info_keys::EXPECTED_GRASP))
        .and_then(|g| GraspType::parse(g));
    Ok(flags_from(&perception, &filtered, &takeovers(&events), expected, params))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dorsal_core::geometry::Isometry3;
    use dorsal_core::perception::model_select::ModelFit;
    use dorsal_core::perception::pipeline::{StageTimings, TargetSummary};
    use dorsal_core::shapes::{ModelKind, Sphere};
    use glam::Vec3;

    fn rec(i: u64, target: bool, sphere_z: Option<(f32, f32)>) -> PerceptionRecord {
        let fit = sphere_z.map(|(z, score)| ModelFit {
            primitive: Primitive::Sphere(Sphere { center_m: Vec3::new(0.0, 0.0, z), radius_m: 0.03 }),
            score,
            inlier_fraction: score,
            inliers: 100,
            rms_m: 0.001,
            cuboid_faces: 0,
        });
        PerceptionRecord {
            timestamp: Timestamp::from_ns(i * 10_000_000),
            frame_index: i,
            produced_at: None,
            wrist_rad: 0.0,
            socket_from_camera: Isometry3::IDENTITY,
            seed: 0,
            source: "pipeline".into(),
            truth: None,
            truth_face: None,
            params_generation: 0,
            segments: Vec::new(),
            target: target.then_some(TargetSummary {
                segment: 0,
                label: 1,
                points: 100,
                centroid_m: Vec3::new(0.0, 0.0, 0.2),
                aim_distance_m: 0.0,
            }),
            fits: fit.into_iter().collect(),
            chosen: sphere_z.map(|_| ModelKind::Sphere),
            face: None,
            decision_error: None,
            timings: StageTimings::default(),
        }
    }

    #[test]
    fn each_kind_is_found_where_it_happens_and_only_there() {
        let p = FlagParams::default();
        let records = vec![
            rec(0, false, None),              // far away: not flagged
            rec(1, true, Some((0.20, 0.8))),  // fine
            rec(2, true, Some((0.20, 0.3))),  // low score
            rec(3, false, None),              // lost
            rec(4, true, Some((0.11, 0.9))),  // nearest surface 80 mm < 94 mm
        ];
        let flags = flags_from(&records, &[], &[], None, &p);
        let kinds: Vec<(FlagKind, Option<u64>)> = flags.iter().map(|f| (f.kind, f.frame_index)).collect();
        assert_eq!(
            kinds,
            vec![(FlagKind::LowFitScore, Some(2)), (FlagKind::NoTarget, Some(3)), (FlagKind::NearMinDepth, Some(4))]
        );
        let never = flags_from(&[rec(0, false, None), rec(1, false, None)], &[], &[], None, &p);
        assert_eq!(never.len(), 1);
        assert!(never[0].detail.contains("whole recording"));
        let t = Takeover { timestamp: Timestamp::from_secs(1.0), grasp: Some(GraspType::Lateral) };
        let m = flags_from(&[], &[], &[t], Some(GraspType::Palmar), &p);
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].kind, FlagKind::TakeoverGraspMismatch);
        assert!(flags_from(&[], &[], &[t], Some(GraspType::Lateral), &p).is_empty());
    }

    #[test]
    fn nearest_depth_follows_the_orientation() {
        use dorsal_core::geometry::UnitVec3;
        use dorsal_core::shapes::Cylinder;
        let along_z = Cylinder { center_m: Vec3::new(0.0, 0.0, 0.3), axis: UnitVec3::Z, radius_m: 0.03, length_m: 0.1 };
        let across = Cylinder { axis: UnitVec3::Y, ..along_z };
        assert!((nearest_depth_m(&Primitive::Cylinder(along_z)) - 0.25).abs() < 1e-6);
        assert!((nearest_depth_m(&Primitive::Cylinder(across)) - 0.27).abs() < 1e-6);
    }
}
