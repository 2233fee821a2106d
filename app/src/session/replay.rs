//! What-if replay (issue 6): the recorded frames run again through the real perception stage
//! ([`PerceptionStage::process`]: pipeline, decision, filters), with the recorded inputs of
//! each frame (depth frame, frame index and so the RANSAC seed fork, wrist angle,
//! `socket_from_camera`, the mocked clock at the recorded `produced_at`) and the recorded
//! parameters, applied at the recorded generations; or with parameters edited on top of them.
//! With the recorded parameters the replay reproduces every recorded decision exactly: the
//! comparison is of the serialised decisions, byte for byte.
//!
//! Frames are matched by index: the depth stream is read once, in order, alongside the
//! perception records, so memory stays at one frame.

use std::collections::HashMap;

use anyhow::{Context, Result, bail};
use serde::Serialize;
use serde_json::Value;

use dorsal_core::decision::{FilteredDecision, GraspDecision};
use dorsal_core::shapes::ModelKind;
use dorsal_core::time::{ManualClock, Timestamp};
use dorsal_drivers::recording::{
    Channel, DecisionRecord, ParamChange, PerceptionRecord, RecordingError, SessionReader,
};

use crate::runtime::messages::{CameraFrame, PerceptionOutput, TruePercept};
use crate::runtime::perception_thread::{ParamUpdate, PerceptionParams, PerceptionStage};
use crate::runtime::recording::{PARAM_PERCEPTION, PARAM_RESET_FILTERS, SOURCE_INITIAL};

/// Which parameters the replay runs with.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum ReplayParams {
    /// The recorded ones (initial and every recorded update): zero differences expected.
    #[default]
    Recorded,
    /// JSON merged over the recorded parameters (initial and every recorded update): only the
    /// fields given change, e.g. `{"decision": {"size_offset_mm": 20}}`.
    Override(Value),
}

/// The decisions of one frame, recorded or re-run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FrameDecisions {
    /// The chosen model.
    pub model: Option<ModelKind>,
    /// The chosen model's score.
    pub score: Option<f32>,
    /// The decision before the filters.
    pub raw: Option<GraspDecision>,
    /// The decision after the filters (only on frames that produced a decision).
    pub filtered: Option<FilteredDecision>,
}

/// One frame of the replay.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameComparison {
    /// Position among the processed frames.
    pub position: usize,
    /// The depth frame's index.
    pub frame_index: u64,
    /// The frame's capture time.
    pub timestamp: Timestamp,
    /// What was recorded.
    pub recorded: FrameDecisions,
    /// What the replay made.
    pub replayed: FrameDecisions,
    /// What differs: `model`, `raw`, `filtered` (empty = the same).
    pub differences: Vec<&'static str>,
}

impl FrameComparison {
    /// True when the replay differs from the recording on this frame.
    pub fn differs(&self) -> bool {
        !self.differences.is_empty()
    }
}

/// The replay of a session.
#[derive(Clone, Debug, Serialize)]
pub struct ReplayReport {
    /// Processed frames replayed.
    pub frames: usize,
    /// Frames whose decisions differ.
    pub differences: usize,
    /// Indices of the differing frames.
    pub differing_frames: Vec<u64>,
    /// Processed frames whose depth frame is missing from the file (not replayed).
    pub missing_frames: Vec<u64>,
    /// Recorded parameter updates the replay could not apply (missing from the file).
    pub missing_updates: u64,
    /// The parameters the replay started with.
    pub params: PerceptionParams,
    /// Frame by frame.
    pub comparisons: Vec<FrameComparison>,
}

/// Deep merge: every field of `over` replaces the same field of `base` (objects recursively).
pub fn merge_json(base: &mut Value, over: &Value) {
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(k) {
                    Some(slot) => merge_json(slot, v),
                    None => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (b, o) => *b = o.clone(),
    }
}

fn params_from(value: &Value, mode: &ReplayParams) -> Result<PerceptionParams> {
    let mut v = value.clone();
    if let ReplayParams::Override(o) = mode {
        merge_json(&mut v, o);
    }
    serde_json::from_value(v).context("perception parameters")
}

/// The recorded parameter changes the perception stage applied, in order.
enum Update {
    Perception(Value),
    Reset,
}

fn decode<T: serde::de::DeserializeOwned>(topic: &str, t: Timestamp, data: &[u8]) -> Result<T> {
    serde_json::from_slice(data).map_err(|e| {
        anyhow::Error::from(RecordingError::Decode {
            topic: topic.into(),
            problem: format!("message at log time {} ns: {e}", t.as_ns()),
        })
    })
}

/// The recorded messages of a channel by log time (raw bytes).
fn by_time(reader: &SessionReader, channel: Channel) -> Result<HashMap<u64, Vec<u8>>> {
    let mut m = HashMap::new();
    for msg in reader.messages(channel) {
        let msg = msg?;
        m.insert(msg.log_time.as_ns(), msg.data);
    }
    Ok(m)
}

fn serialise<T: Serialize>(t: Timestamp, d: &T) -> Vec<u8> {
    serde_json::to_vec(&DecisionRecord { timestamp: t, decision: d }).unwrap_or_default()
}

/// Replays a session (see the module docs).
pub fn replay(reader: &SessionReader, mode: &ReplayParams) -> Result<ReplayReport> {
    replay_with_progress(reader, mode, |_, _| true)
}

/// [`replay`] that calls `progress(done, total)` after every frame; returning false stops the
/// replay early (the report covers the frames done).
pub fn replay_with_progress(
    reader: &SessionReader,
    mode: &ReplayParams,
    mut progress: impl FnMut(usize, usize) -> bool,
) -> Result<ReplayReport> {
    let path = reader.path().display().to_string();
    let mut initial: Option<Value> = None;
    let mut updates: Vec<Update> = Vec::new();
    for msg in reader.messages(Channel::ParamChange) {
        let msg = msg?;
        let c: ParamChange = decode(&msg.topic, msg.log_time, &msg.data)?;
        match c.name.as_str() {
            PARAM_PERCEPTION if c.source == SOURCE_INITIAL && initial.is_none() => initial = Some(c.new),
            PARAM_PERCEPTION => updates.push(Update::Perception(c.new)),
            PARAM_RESET_FILTERS => updates.push(Update::Reset),
            _ => {}
        }
    }
    let Some(initial) = initial else {
        bail!("{path}: no initial perception parameters on {} (not a runtime recording?)", Channel::ParamChange.topic());
    };
    let params = params_from(&initial, mode)?;
    let records: Vec<PerceptionRecord> = reader.perception()?;
    let raw = by_time(reader, Channel::DecisionRaw)?;
    let filtered = by_time(reader, Channel::DecisionFiltered)?;
    let mut stage = PerceptionStage::new(params.clone());
    let mut next_update = updates.into_iter();
    let mut missing_updates = 0u64;
    let clock = ManualClock::new(Timestamp::ZERO);
    let mut depth = reader.iter_depth_frames().peekable();
    let mut comparisons = Vec::with_capacity(records.len());
    let mut missing_frames = Vec::new();
    let total = records.len();
    for (position, rec) in records.iter().enumerate() {
        // The depth stream is in frame order; skip to this record's frame.
        let mut found = None;
        while let Some(f) = depth.peek() {
            match f {
                Ok(f) if f.frame_index < rec.frame_index => {
                    depth.next();
                }
                Ok(f) if f.frame_index == rec.frame_index => {
                    found = depth.next().and_then(Result::ok);
                    break;
                }
                Ok(_) => break,
                Err(_) => {
                    if let Some(Err(e)) = depth.next() {
                        return Err(anyhow::Error::from(e).context(format!("{path}: reading depth frames")));
                    }
                }
            }
        }
        let Some(frame) = found else {
            missing_frames.push(rec.frame_index);
            continue;
        };
        while stage.generation() < rec.params_generation {
            match next_update.next() {
                Some(Update::Perception(v)) => stage.apply(ParamUpdate::Perception(Box::new(params_from(&v, mode)?))),
                Some(Update::Reset) => stage.apply(ParamUpdate::ResetFilters),
                None => {
                    missing_updates += rec.params_generation - stage.generation();
                    break;
                }
            }
        }
        clock.set(rec.produced_at.unwrap_or(rec.timestamp));
        let camera = CameraFrame {
            depth: frame,
            wrist_rad: rec.wrist_rad,
            socket_from_camera: rec.socket_from_camera,
            truth: rec.truth.map(|primitive| TruePercept { primitive, face: rec.truth_face }),
        };
        let out = stage.process(&camera, &clock);
        comparisons.push(compare(position, rec, &out, &raw, &filtered)?);
        if !progress(position + 1, total) {
            break;
        }
    }
    let differing_frames: Vec<u64> =
        comparisons.iter().filter(|c| c.differs()).map(|c| c.frame_index).collect();
    Ok(ReplayReport {
        frames: comparisons.len(),
        differences: differing_frames.len(),
        differing_frames,
        missing_frames,
        missing_updates,
        params,
        comparisons,
    })
}

fn compare(
    position: usize,
    rec: &PerceptionRecord,
    out: &PerceptionOutput,
    raw: &HashMap<u64, Vec<u8>>,
    filtered: &HashMap<u64, Vec<u8>>,
) -> Result<FrameComparison> {
    let t = rec.timestamp;
    let rec_raw = raw.get(&t.as_ns());
    let rec_filtered = filtered.get(&t.as_ns());
    let new_raw = out.decision.as_ref().map(|d| serialise(t, d));
    let new_filtered = out.decision.as_ref().and(out.filtered.as_ref()).map(|f| serialise(t, f));
    let mut differences = Vec::new();
    let replayed_model = out.model;
    if rec.chosen != replayed_model {
        differences.push("model");
    }
    if rec_raw != new_raw.as_ref() {
        differences.push("raw");
    }
    if rec_filtered != new_filtered.as_ref() {
        differences.push("filtered");
    }
    let topic_raw = Channel::DecisionRaw.topic();
    let topic_f = Channel::DecisionFiltered.topic();
    let recorded = FrameDecisions {
        model: rec.chosen,
        score: rec.chosen_fit().map(|f| f.score),
        raw: rec_raw
            .map(|b| decode::<DecisionRecord<GraspDecision>>(topic_raw, t, b).map(|d| d.decision))
            .transpose()?,
        filtered: rec_filtered
            .map(|b| decode::<DecisionRecord<FilteredDecision>>(topic_f, t, b).map(|d| d.decision))
            .transpose()?,
    };
    let replayed = FrameDecisions {
        model: replayed_model,
        score: out.detail.as_ref().and_then(|d| d.model()).map(|m| m.score),
        raw: out.decision.clone(),
        filtered: out.decision.as_ref().and(out.filtered),
    };
    Ok(FrameComparison { position, frame_index: rec.frame_index, timestamp: t, recorded, replayed, differences })
}
