//! A recorded session loaded for playback: the light channels whole, the depth frames up to a
//! memory budget ([`PlaybackParams::max_loaded_frames`]; a longer recording keeps every
//! `k`-th frame, evenly).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use dorsal_core::control::ModeEvent;
use dorsal_core::decision::{FilteredDecision, GraspDecision};
use dorsal_core::depth::DepthFrame;
use dorsal_core::hand::HandState;
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::{
    Bookmark, Channel, DecisionRecord, EmgRecord, ParamChange, PerceptionRecord, SessionInfo, SessionReader,
    TrialEvent,
};

use crate::runtime::perception_thread::PerceptionParams;
use crate::runtime::recording::{PARAM_PERCEPTION, SOURCE_INITIAL};
use crate::session::flags::{Flag, FlagParams, find_flags};

/// Playback settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaybackParams {
    /// Most depth frames held in memory. Default 1200: 240 MB of 424 x 240 Z16 frames, 13 s at
    /// 90 fps (every frame of the sample sessions and of a trial; a longer session is thinned).
    pub max_loaded_frames: usize,
    /// Depth mapped to the far end of the inset's and the cloud's colormap, metres. Default
    /// 0.6 m: beyond the crop box's far end (0.365 m) with the table behind it in view.
    pub max_depth_m: f32,
    /// Playback speeds offered. Default quarter to four times real time.
    pub speeds: [f64; 5],
}

impl Default for PlaybackParams {
    fn default() -> Self {
        Self { max_loaded_frames: 1200, max_depth_m: 0.6, speeds: [0.25, 0.5, 1.0, 2.0, 4.0] }
    }
}

/// A recorded event on the timeline.
#[derive(Clone, Debug, PartialEq)]
pub struct TimelineEvent {
    /// When.
    pub timestamp: Timestamp,
    /// What, one line.
    pub text: String,
}

/// The session.
#[derive(Debug)]
pub struct SessionData {
    /// The file.
    pub path: PathBuf,
    /// About the session.
    pub info: SessionInfo,
    /// First and last log time.
    pub start: Timestamp,
    /// Last log time.
    pub end: Timestamp,
    /// Depth frames held (every `frame_stride`-th).
    pub frames: Vec<DepthFrame>,
    /// 1 = every frame held.
    pub frame_stride: usize,
    /// Depth frames in the file.
    pub total_frames: usize,
    /// Perception records, by time.
    pub perception: Vec<PerceptionRecord>,
    /// Decisions before the filters.
    pub raw: Vec<DecisionRecord<GraspDecision>>,
    /// Decisions after the filters.
    pub filtered: Vec<DecisionRecord<FilteredDecision>>,
    /// Hand states.
    pub hand: Vec<HandState>,
    /// EMG.
    pub emg: Vec<EmgRecord>,
    /// Trial and mode events.
    pub events: Vec<TimelineEvent>,
    /// Bookmarks in the file.
    pub bookmarks: Vec<Bookmark>,
    /// Automatic flags.
    pub flags: Vec<Flag>,
    /// The recorded initial perception parameters.
    pub initial_params: PerceptionParams,
    /// Why the file was cut off, if it was.
    pub recovery: Option<String>,
}

impl SessionData {
    /// Loads `path` (see the module docs).
    pub fn load(path: &Path, params: &PlaybackParams) -> Result<Self> {
        let reader = SessionReader::open(path).with_context(|| format!("opening {}", path.display()))?;
        let Some((start, end)) = reader.time_range() else { bail!("{}: the recording is empty", path.display()) };
        let total_frames = reader.count(Channel::DepthZ16) as usize;
        let stride = total_frames.div_ceil(params.max_loaded_frames.max(1)).max(1);
        let mut frames = Vec::with_capacity(total_frames / stride + 1);
        for (i, f) in reader.iter_depth_frames().enumerate() {
            if i % stride == 0 {
                frames.push(f.with_context(|| format!("{}: depth frame {i}", path.display()))?);
            }
        }
        let mut initial = None;
        for c in reader.json::<ParamChange>(Channel::ParamChange)? {
            if c.name == PARAM_PERCEPTION && c.source == SOURCE_INITIAL {
                initial = Some(serde_json::from_value(c.new).context("recorded perception parameters")?);
                break;
            }
        }
        let mut events: Vec<TimelineEvent> = reader
            .json::<TrialEvent>(Channel::Trial)?
            .into_iter()
            .map(|e| {
                let kind = serde_json::to_value(e.kind).ok().and_then(|v| v.as_str().map(str::to_string));
                let text = match (kind.as_deref(), e.note.is_empty()) {
                    (Some("event"), _) => e.note,
                    (Some(k), true) => k.to_string(),
                    (Some(k), false) => format!("{k}: {}", e.note),
                    (None, _) => e.note,
                };
                TimelineEvent { timestamp: e.timestamp, text }
            })
            .collect();
        for m in reader.json::<ModeEvent>(Channel::ControllerMode)? {
            events.push(TimelineEvent { timestamp: m.timestamp, text: format!("mode {} -> {}", m.from.name(), m.to.name()) });
        }
        events.sort_by_key(|e| e.timestamp);
        let mut perception = reader.perception()?;
        perception.sort_by_key(|p| p.timestamp);
        Ok(Self {
            path: path.to_path_buf(),
            info: reader.session_info().cloned().unwrap_or_default(),
            start,
            end,
            frames,
            frame_stride: stride,
            total_frames,
            perception,
            raw: reader.json(Channel::DecisionRaw)?,
            filtered: reader.json(Channel::DecisionFiltered)?,
            hand: reader.hand_states()?,
            emg: reader.emg()?,
            events,
            bookmarks: reader.bookmarks()?,
            flags: find_flags(&reader, &FlagParams::default())?,
            initial_params: initial.unwrap_or_default(),
            recovery: reader.recovery().map(|r| r.reason.clone()),
        })
    }

    /// Seconds since the start.
    pub fn secs(&self, t: Timestamp) -> f64 {
        t.secs_since(self.start)
    }

    /// Duration, seconds.
    pub fn duration_secs(&self) -> f64 {
        self.secs(self.end)
    }

    /// The held frame shown at `s` seconds: the last one captured at or before it (the first
    /// frame before any).
    pub fn frame_at(&self, s: f64) -> Option<usize> {
        if self.frames.is_empty() {
            return None;
        }
        let n = self.frames.partition_point(|f| self.secs(f.timestamp) <= s + 1e-9);
        Some(n.saturating_sub(1))
    }

    /// The perception record in force at `s`: the last processed frame captured at or before it.
    pub fn perception_at(&self, s: f64) -> Option<&PerceptionRecord> {
        let n = self.perception.partition_point(|p| self.secs(p.timestamp) <= s + 1e-9);
        n.checked_sub(1).and_then(|i| self.perception.get(i))
    }

    /// The recorded decisions of the frame captured at `t`.
    pub fn decisions_at(&self, t: Timestamp) -> (Option<&GraspDecision>, Option<&FilteredDecision>) {
        (
            self.raw.iter().find(|d| d.timestamp == t).map(|d| &d.decision),
            self.filtered.iter().find(|d| d.timestamp == t).map(|d| &d.decision),
        )
    }
}
