//! Recording a running session (issue 6): everything the loops see and decide, timestamped,
//! into one MCAP file ([`dorsal_drivers::recording::SessionWriter`]) or into an in-memory ring
//! of the last seconds ([`dorsal_drivers::recording::RingRecorder`]) saved on request.
//!
//! What is written, and from where (channel list in `docs/recording-format.md`):
//! - camera thread: every rendered depth frame (z16, with intrinsics and depth unit);
//! - perception thread: the perception result with the frame's inputs (wrist angle,
//!   `socket_from_camera`, RANSAC seed, parameter generation), the decision before the filters
//!   with its tree path, the decision after the filters, the segmented cloud and the fitted
//!   shapes for Foxglove, `socket_from_camera` on `/tf`;
//! - control thread (100 Hz): the hand state when a new one arrived, the EMG (counts and
//!   normalised), the command sent, controller mode events, and the session's other events
//!   (user phases, object contact, link) as trial events;
//! - [`super::RuntimeHandle`]: parameter updates (in the order the perception stage applies
//!   them, so a replay applies the `n`-th update where the recorded generation says), bookmarks.
//!
//! Logging never blocks a loop: the writer's queue is bounded and a full queue is counted
//! ([`SessionRecorder::stats`], shown by the GUI and the `record` command), never waited on.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use serde::Serialize;
use serde_json::Value;

use dorsal_core::control::{Mode, ModeCause, TrialSummary};
use dorsal_core::geometry::Isometry3;
use dorsal_core::rng::SeededRng;
use dorsal_core::time::{Clock, Timestamp};
use dorsal_drivers::sim::Scene;
use dorsal_drivers::recording::{
    CropBoxMarker, EmgRecord, Frame, LogOutcome, ParamChange, PerceptionRecord, RingParams, RingRecorder,
    RingRecorderHandle, RingSaveJob, SceneMarkers, SegmentedCloud, SessionInfo, SessionLogger, SessionWriter,
    SessionWriterHandle, TransformRecord, TrialEvent as TrialEventRecord, TrialEventKind, WriterParams,
    WriterStats,
};

use super::RuntimeError;
use super::control_thread::ControlTick;
use super::messages::{CameraFrame, EventLog, EventSource, PerceptionOutput, TrialEvent};
use super::perception_thread::{ParamUpdate, PerceptionParams, PerceptionSource};
use super::trial::TrialParams;

/// Name of the parameter change holding the perception stage's full parameters (the initial
/// ones, source [`SOURCE_INITIAL`], and every later [`ParamUpdate::Perception`]).
pub const PARAM_PERCEPTION: &str = "perception";
/// Name of the parameter change recording a [`ParamUpdate::ResetFilters`].
pub const PARAM_RESET_FILTERS: &str = "perception.reset_filters";
/// Name of the parameter change holding the trial's parameters at the start (information).
pub const PARAM_TRIAL: &str = "trial";
/// `source` of the parameter changes written when the runtime starts.
pub const SOURCE_INITIAL: &str = "initial";
/// `source` of the parameter changes queued through [`super::RuntimeHandle::update_params`].
pub const SOURCE_RUNTIME: &str = "runtime";
/// How many recent frames' `socket_from_camera` are kept to complete perception records: the
/// perception thread works on the newest frame, at most a few frames behind the camera (200 ms
/// per frame at worst, paper 3.1, is 18 frames at 90 fps); 256 leaves a wide margin.
pub const FRAME_POSE_MEMORY: usize = 256;
/// Session-info keys the recorder fills in (`extra.<key>` in the MCAP metadata).
pub mod info_keys {
    /// Scene id, e.g. `phase1/03`.
    pub const SCENE: &str = "scene";
    /// Target place.
    pub const PLACE: &str = "place";
    /// Session seed.
    pub const SEED: &str = "seed";
    /// Expected grasp type of the target (Table 1), `palmar` or `lateral`.
    pub const EXPECTED_GRASP: &str = "expected_grasp";
    /// Expected model of the target (Table 1).
    pub const EXPECTED_MODEL: &str = "expected_model";
    /// Table 1 object number of the target.
    pub const OBJECT: &str = "object";
}

/// The session-info entries the runtime knows: scene, place, seed, and the target's expected
/// grasp type, model and Table 1 object (see [`info_keys`]).
pub fn session_extra(scene: &Scene, place: u8, seed: u64) -> Vec<(&'static str, String)> {
    let mut v = vec![(info_keys::SCENE, scene.name()), (info_keys::PLACE, place.to_string()), (info_keys::SEED, seed.to_string())];
    if let Ok(t) = scene.target_or_err(place) {
        let g = &t.ground_truth;
        v.push((info_keys::EXPECTED_GRASP, g.grasp.name().to_string()));
        v.push((info_keys::EXPECTED_MODEL, json(&g.kind).as_str().unwrap_or_default().to_string()));
        v.push((info_keys::OBJECT, format!("{:02}", g.object_id)));
    }
    v
}

/// Where a session is recorded.
#[derive(Clone, Debug, PartialEq)]
pub enum RecordingSink {
    /// One MCAP file written as the session runs.
    File {
        /// The file (created or truncated).
        path: PathBuf,
        /// About the session (the recorder adds scene, place, seed and the expected grasp).
        info: SessionInfo,
        /// Queue, chunks and compression ([`WriterParams::default`]).
        writer: WriterParams,
    },
    /// The last seconds kept in memory, saved with [`super::RuntimeHandle::save_ring`].
    Ring {
        /// Span and byte bound ([`RingParams::default`]: 15 s).
        ring: RingParams,
        /// About the session.
        info: SessionInfo,
        /// How saved files are written.
        writer: WriterParams,
    },
}

impl RecordingSink {
    /// A file with default writer parameters.
    pub fn file(path: impl Into<PathBuf>) -> Self {
        Self::File { path: path.into(), info: SessionInfo::default(), writer: WriterParams::default() }
    }

    /// A ring of the last `seconds` (byte bound from [`RingParams::default`]).
    pub fn ring(seconds: f64) -> Self {
        Self::Ring {
            ring: RingParams { max_span_secs: seconds, ..RingParams::default() },
            info: SessionInfo::default(),
            writer: WriterParams::default(),
        }
    }

    fn info_mut(&mut self) -> &mut SessionInfo {
        match self {
            Self::File { info, .. } | Self::Ring { info, .. } => info,
        }
    }
}

/// What a finished recording left.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingOutcome {
    /// The file (`None` for a ring).
    pub path: Option<PathBuf>,
    /// The writer's counters at the end (`dropped_full` = messages lost to a full queue).
    pub stats: WriterStats,
    /// Why finishing failed, if it did (the file is then left for recovery).
    pub error: Option<String>,
}

enum Target {
    File(Option<SessionWriterHandle>),
    Ring(Option<RingRecorderHandle>),
}

impl std::fmt::Debug for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::File(_) => "File",
            Self::Ring(_) => "Ring",
        })
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

#[derive(Debug, Default)]
struct State {
    /// `socket_from_camera` of recent frames, by index.
    poses: VecDeque<(u64, Isometry3)>,
    /// Pipeline seed in force at each parameter generation (index = generation).
    seeds: Vec<u64>,
    /// Events of the session's log already written.
    events_seen: usize,
    /// The previous control mode (to tell a takeover).
    mode: Mode,
    /// The newest perception parameters logged (JSON), re-logged when a ring is saved.
    current: Value,
}

/// The runtime's recorder (shared by the threads; see the module docs).
pub struct SessionRecorder {
    logger: SessionLogger,
    target: Mutex<Target>,
    state: Mutex<State>,
    /// Held while a parameter update is logged and queued, so the log order is the apply order.
    updates: Mutex<()>,
    events: EventLog,
    source: PerceptionSource,
    crop: CropBoxMarker,
    clock: Arc<dyn Clock>,
}

impl std::fmt::Debug for SessionRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionRecorder").field("target", &self.target).field("source", &self.source).finish_non_exhaustive()
    }
}

fn json<T: Serialize>(v: &T) -> Value {
    serde_json::to_value(v).unwrap_or(Value::Null)
}

impl SessionRecorder {
    /// Opens the sink and writes the initial parameters. `extra` is added to the session info.
    pub(crate) fn start(
        mut sink: RecordingSink,
        extra: &[(&str, String)],
        clock: Arc<dyn Clock>,
        perception: &PerceptionParams,
        trial: &TrialParams,
        events: EventLog,
    ) -> Result<Arc<Self>, RuntimeError> {
        let t = clock.now();
        let info = sink.info_mut();
        for (k, v) in extra {
            info.extra.entry((*k).to_string()).or_insert_with(|| v.clone());
        }
        let err = |e: dorsal_drivers::recording::RecordingError| RuntimeError(format!("recording: {e}"));
        let (logger, target) = match sink {
            RecordingSink::File { path, info, writer } => {
                let h = SessionWriter::create_with(&path, info, writer).map_err(err)?;
                (h.logger(), Target::File(Some(h)))
            }
            RecordingSink::Ring { ring, info, writer } => {
                let h = RingRecorder::start(info, ring, writer).map_err(err)?;
                (h.logger(), Target::Ring(Some(h)))
            }
        };
        let crop = &perception.pipeline.segmentation.crop;
        let rec = Self {
            logger,
            target: Mutex::new(target),
            state: Mutex::new(State {
                seeds: vec![perception.pipeline.seed],
                current: json(perception),
                ..State::default()
            }),
            updates: Mutex::new(()),
            events,
            source: perception.source,
            crop: CropBoxMarker { min_m: crop.min_m, max_m: crop.max_m },
            clock,
        };
        rec.param(t, PARAM_PERCEPTION, json(perception), SOURCE_INITIAL);
        rec.param(t, PARAM_TRIAL, json(trial), SOURCE_INITIAL);
        rec.logger.log_trial_event(&TrialEventRecord {
            timestamp: t,
            trial: 1,
            kind: TrialEventKind::Start,
            object: extra.iter().find(|(k, _)| *k == info_keys::OBJECT).map(|(_, v)| v.clone()),
            summary: None,
            note: String::new(),
        });
        Ok(Arc::new(rec))
    }

    fn param(&self, t: Timestamp, name: &str, new: Value, source: &str) -> LogOutcome {
        self.logger.log_param_change(&ParamChange {
            timestamp: t,
            name: name.into(),
            old: Value::Null,
            new,
            source: source.into(),
        })
    }

    /// The logger (for callers that write their own messages).
    pub fn logger(&self) -> &SessionLogger {
        &self.logger
    }

    /// The writer's counters now.
    pub fn stats(&self) -> WriterStats {
        self.logger.stats()
    }

    /// A rendered camera frame (camera thread).
    pub(crate) fn frame(&self, frame: &CameraFrame) {
        {
            let mut s = lock(&self.state);
            if s.poses.len() >= FRAME_POSE_MEMORY {
                s.poses.pop_front();
            }
            s.poses.push_back((frame.depth.frame_index, frame.socket_from_camera));
        }
        self.logger.log_depth(frame.depth.clone());
    }

    /// A perception output (perception thread).
    pub(crate) fn perceived(&self, out: &PerceptionOutput) {
        let (pose, seed) = {
            let s = lock(&self.state);
            let pose = s.poses.iter().rev().find(|(i, _)| *i == out.frame_index).map(|(_, p)| *p);
            let base = s.seeds.get(out.params_generation as usize).copied();
            (pose, base)
        };
        let frame_seed = seed.map_or(0, |b| SeededRng::new(b).fork(out.frame_index).next_u64());
        let mut record = match &out.detail {
            Some(d) => PerceptionRecord::from_result(d, out.frame_index),
            None => PerceptionRecord {
                timestamp: out.frame_timestamp,
                frame_index: out.frame_index,
                produced_at: None,
                wrist_rad: f32::NAN,
                socket_from_camera: Isometry3::IDENTITY,
                seed: 0,
                source: String::new(),
                truth: None,
                truth_face: None,
                params_generation: 0,
                segments: Vec::new(),
                target: None,
                fits: Vec::new(),
                chosen: out.model,
                face: out.face,
                decision_error: None,
                timings: Default::default(),
            },
        };
        record.timestamp = out.frame_timestamp;
        record.produced_at = Some(out.produced_at);
        record.wrist_rad = out.wrist_rad;
        record.socket_from_camera = pose.unwrap_or(Isometry3::IDENTITY);
        record.seed = frame_seed;
        record.source = self.source.name().into();
        if self.source == PerceptionSource::GroundTruth {
            record.truth = out.primitive;
            record.truth_face = out.face;
        }
        record.params_generation = out.params_generation;
        record.decision_error = out.decision_error.clone();
        let t = out.frame_timestamp;
        self.logger.log_perception(&record);
        if let Some(d) = &out.decision {
            self.logger.log_decision_raw(t, d);
            if let Some(f) = &out.filtered {
                self.logger.log_decision_filtered(t, f);
            }
        }
        if let Some(d) = &out.detail {
            let seg = &d.segmentation;
            self.logger.log_cloud(SegmentedCloud {
                timestamp: t,
                frame: Frame::Camera,
                points_m: seg.voxels_m.clone(),
                labels: seg.voxel_labels.clone(),
                target_label: d.target.map(|x| x.label),
            });
        }
        self.logger.log_scene(SceneMarkers {
            timestamp: t,
            frame: Frame::Camera,
            primitive: out.primitive,
            crop_box: Some(self.crop),
            face: out.face,
        });
        if let Some(p) = pose {
            self.logger.log_transform(TransformRecord {
                timestamp: t,
                parent: Frame::Socket,
                child: Frame::Camera,
                parent_from_child: p,
            });
        }
    }

    /// A control tick (control thread).
    pub(crate) fn ticked(&self, tick: &ControlTick) {
        if tick.fresh_state
            && let Some(h) = &tick.hand
        {
            self.logger.log_hand_state(h);
            self.logger.log_emg(&EmgRecord {
                timestamp: h.timestamp,
                counts: [h.emg_counts[0], h.emg_counts[1]],
                normalised: tick.emg.map(|e| e.values),
            });
        }
        self.logger.log_command(&tick.output.command);
        let mut takeovers = Vec::new();
        for e in &tick.output.events {
            self.logger.log_mode_event(e);
            if e.to == Mode::Volitional && e.cause == ModeCause::ExtensionCommand {
                takeovers.push(e.timestamp);
            }
        }
        let new_events = {
            let mut s = lock(&self.state);
            s.mode = tick.output.mode;
            let events = self.events.since(s.events_seen);
            s.events_seen += events.len();
            events
        };
        for t in takeovers {
            self.logger.log_trial_event(&TrialEventRecord {
                timestamp: t,
                trial: 1,
                kind: TrialEventKind::Takeover,
                object: None,
                summary: None,
                note: tick.hand.map(|h| h.grasp_type.name().to_string()).unwrap_or_default(),
            });
        }
        for e in new_events.iter().filter(|e| e.source != EventSource::Mode) {
            self.event(e);
        }
    }

    fn event(&self, e: &TrialEvent) {
        let source = serde_json::to_value(e.source)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        let kind = if e.kind == "object_let_go" { TrialEventKind::Release } else { TrialEventKind::Event };
        let note = match &e.detail {
            Some(d) => format!("{source}/{}: {d}", e.kind),
            None => format!("{source}/{}", e.kind),
        };
        self.logger.log_trial_event(&TrialEventRecord {
            timestamp: e.timestamp,
            trial: 1,
            kind,
            object: None,
            summary: None,
            note,
        });
    }

    /// Logs a parameter update and queues it with `push`, under one lock so that the order in
    /// the file is the order the perception stage applies them. Returns what `push` returned.
    pub(crate) fn update_params(
        &self,
        update: &ParamUpdate,
        push: impl FnOnce() -> bool,
    ) -> bool {
        let _order = lock(&self.updates);
        let t = self.clock.now();
        let queued = push();
        if queued {
            let mut s = lock(&self.state);
            let last = s.seeds.last().copied().unwrap_or(0);
            match update {
                ParamUpdate::Perception(p) => {
                    s.seeds.push(p.pipeline.seed);
                    s.current = json(p.as_ref());
                    drop(s);
                    self.param(t, PARAM_PERCEPTION, json(p.as_ref()), SOURCE_RUNTIME);
                }
                ParamUpdate::ResetFilters => {
                    s.seeds.push(last);
                    drop(s);
                    self.param(t, PARAM_RESET_FILTERS, Value::Bool(true), SOURCE_RUNTIME);
                }
            }
        }
        queued
    }

    /// A bookmark with a note.
    pub fn bookmark(&self, note: &str) -> LogOutcome {
        self.logger.log_bookmark(self.clock.now(), note)
    }

    /// Saves the ring's last seconds to `path` (ring sinks only; an error for a file sink).
    /// The parameters in force are logged again first (source [`SOURCE_INITIAL`]), since the
    /// ring has long dropped the ones written at the start; a replay of a saved ring starts
    /// from them, with filters that begin empty where the live ones were already full.
    pub fn save_ring(&self, path: &Path) -> Result<RingSaveJob, RuntimeError> {
        let target = lock(&self.target);
        if let Target::Ring(Some(_)) = &*target {
            let current = lock(&self.state).current.clone();
            self.param(self.clock.now(), PARAM_PERCEPTION, current, SOURCE_INITIAL);
        }
        match &*target {
            Target::Ring(Some(h)) => h.save(path).map_err(|e| RuntimeError(format!("recording: {e}"))),
            Target::Ring(None) => Err(RuntimeError("recording: the ring has stopped".into())),
            Target::File(_) => Err(RuntimeError("recording: the session records to a file, not a ring".into())),
        }
    }

    /// Writes the trial's end with its summary and closes the sink (after the loops stopped).
    pub(crate) fn finish(&self, trial: &TrialSummary) -> RecordingOutcome {
        let t = self.clock.now();
        for e in self.events.since(lock(&self.state).events_seen).iter().filter(|e| e.source != EventSource::Mode)
        {
            self.event(e);
        }
        self.logger.log_trial_event(&TrialEventRecord {
            timestamp: t,
            trial: 1,
            kind: TrialEventKind::End,
            object: None,
            summary: Some(*trial),
            note: String::new(),
        });
        let mut target = lock(&self.target);
        match &mut *target {
            Target::File(h) => match h.take() {
                Some(h) => {
                    let path = Some(h.path().to_path_buf());
                    match h.finish() {
                        Ok(stats) => RecordingOutcome { path, stats, error: None },
                        Err(e) => RecordingOutcome { path, stats: self.stats(), error: Some(e.to_string()) },
                    }
                }
                None => RecordingOutcome { path: None, stats: self.stats(), error: None },
            },
            Target::Ring(h) => {
                let stats = self.stats();
                if let Some(h) = h.take() {
                    h.stop();
                }
                RecordingOutcome { path: None, stats, error: None }
            }
        }
    }
}
