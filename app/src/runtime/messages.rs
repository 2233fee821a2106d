//! What travels between the loop's stages. Every frame, result and command carries a timestamp
//! (the brief's rule; [`dorsal_core::time`]).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use dorsal_core::control::{ControlStatus, EmgNormalised, Mode, Reference};
use dorsal_core::decision::{FilteredDecision, GraspDecision};
use dorsal_core::depth::DepthFrame;
use dorsal_core::geometry::Isometry3;
use dorsal_core::hand::HandState;
use dorsal_core::perception::aimed_face::AimedFace;
use dorsal_core::perception::pipeline::PerceptionResult;
use dorsal_core::shapes::{ModelKind, Primitive};
use dorsal_core::time::Timestamp;
use dorsal_drivers::emg::EmgActivation;
use dorsal_drivers::hand::LinkStats;

/// The target's true primitive as the camera sees it (ground truth from the scene).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruePercept {
    /// The target part's primitive, camera frame.
    pub primitive: Primitive,
    /// For a cuboid, the face turned towards the camera, camera frame.
    pub face: Option<AimedFace>,
}

/// One depth frame from the camera on the hand, with the hand's pose at capture time.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraFrame {
    /// The depth image (its `timestamp` is the capture time, `frame_index` counts frames).
    pub depth: DepthFrame,
    /// The wrist angle at capture time, radians (pronation positive).
    pub wrist_rad: f32,
    /// `socket_from_camera` at capture time (from the wrist angle, paper 2.3).
    pub socket_from_camera: Isometry3,
    /// The target's true primitive when it lies in the crop box (simulated frames only).
    pub truth: Option<TruePercept>,
}

impl CameraFrame {
    /// The capture time.
    pub fn timestamp(&self) -> Timestamp {
        self.depth.timestamp
    }
}

/// What perception and decision made of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PerceptionOutput {
    /// The frame's capture time.
    pub frame_timestamp: Timestamp,
    /// The frame's index.
    pub frame_index: u64,
    /// When the result was ready (the clock's time after perception and decision).
    pub produced_at: Timestamp,
    /// The wrist angle at capture, radians.
    pub wrist_rad: f32,
    /// The chosen model, if any.
    pub model: Option<ModelKind>,
    /// The chosen primitive (camera frame), if any.
    pub primitive: Option<Primitive>,
    /// The aimed cuboid face, if the model is a cuboid and a face was found.
    pub face: Option<AimedFace>,
    /// The decision for this frame (paper 2.4), if a primitive was found and accepted.
    pub decision: Option<GraspDecision>,
    /// Why the decision refused the primitive, if it did.
    pub decision_error: Option<String>,
    /// The smoothed decision after this frame (20-sample averages, 10-sample vote).
    pub filtered: Option<FilteredDecision>,
    /// The controller's reference from this frame: present only when this frame produced a
    /// decision; its timestamp is `produced_at`, so that "perception produced nothing for
    /// 100 ms" makes the reference stale (the controller then stops autonomous motion).
    pub reference: Option<Reference>,
    /// Wall time of perception plus decision, milliseconds (never used for control).
    pub perceive_ms: f32,
    /// How many parameter updates the stage had applied before this frame (a display can tell
    /// when its change took effect).
    pub params_generation: u64,
    /// The full pipeline result (segments, fits) for display; `None` in ground-truth mode.
    pub detail: Option<Arc<PerceptionResult>>,
}

/// What the simulated world tells the simulated hand: physics, not the hand's protocol.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SimControl {
    /// When the world made it.
    pub timestamp: Timestamp,
    /// Width of the object part between the fingers, millimetres; `None` = nothing to grasp.
    pub object_width_mm: Option<f32>,
    /// The user's muscle activations (the EMG electrodes pick them up on the hand).
    pub activation: EmgActivation,
}

/// The control stage's view after a tick, for the user, the world and the display.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlSnapshot {
    /// The tick's time.
    pub timestamp: Timestamp,
    /// The newest hand state received.
    pub hand: Option<HandState>,
    /// The reference the controller used.
    pub reference: Option<Reference>,
    /// The newest smoothed decision.
    pub filtered: Option<FilteredDecision>,
    /// The mode after the tick.
    pub mode: Mode,
    /// What the controller did.
    pub status: ControlStatus,
    /// True while the hand link delivers states.
    pub link_up: bool,
    /// True when the tick's command was all zero.
    pub command_is_stop: bool,
    /// The link's counters and health after the tick (for display).
    pub link: LinkStats,
    /// The newest smoothed, normalised EMG `[flexor, extensor]` (for display).
    pub emg: Option<EmgNormalised>,
}

/// Who reported a trial event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventSource {
    /// The (scripted) user: phases of the task.
    User,
    /// The simulated world: the object between the fingers, held, let go.
    World,
    /// The controller's mode machine (paper 2.2).
    Mode,
    /// The hand link.
    Link,
    /// The trial runner.
    Trial,
}

/// One event of a trial or session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialEvent {
    /// When it happened.
    pub timestamp: Timestamp,
    /// Who reported it.
    pub source: EventSource,
    /// What happened (`snake_case`, e.g. `mode_volitional`, `object_held`, `link_lost`).
    pub kind: String,
    /// More about it (e.g. the cause of a mode change).
    pub detail: Option<String>,
}

impl TrialEvent {
    /// An event without detail.
    pub fn new(timestamp: Timestamp, source: EventSource, kind: &str) -> Self {
        Self { timestamp, source, kind: kind.to_string(), detail: None }
    }

    /// An event with detail.
    pub fn with_detail(timestamp: Timestamp, source: EventSource, kind: &str, detail: String) -> Self {
        Self { timestamp, source, kind: kind.to_string(), detail: Some(detail) }
    }
}

/// A capped event log shared between threads: it keeps the first `capacity` events (a trial
/// has a few dozen) and counts the rest.
#[derive(Clone, Debug)]
pub struct EventLog {
    inner: Arc<std::sync::Mutex<(Vec<TrialEvent>, u64)>>,
    capacity: usize,
}

impl EventLog {
    /// An empty log keeping at most `capacity` events.
    pub fn new(capacity: usize) -> Self {
        Self { inner: Arc::new(std::sync::Mutex::new((Vec::new(), 0))), capacity }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, (Vec<TrialEvent>, u64)> {
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Records an event (or counts it when full).
    pub fn push(&self, e: TrialEvent) {
        let mut g = self.lock();
        if g.0.len() < self.capacity {
            g.0.push(e);
        } else {
            g.1 += 1;
        }
    }

    /// The events so far, in time order (stable for equal times).
    pub fn events(&self) -> Vec<TrialEvent> {
        let mut v = self.lock().0.clone();
        v.sort_by_key(|e| e.timestamp);
        v
    }

    /// The events pushed since the first `start` ones, in push order (the session recorder
    /// reads the log incrementally with it).
    pub fn since(&self, start: usize) -> Vec<TrialEvent> {
        self.lock().0.get(start..).map(<[TrialEvent]>::to_vec).unwrap_or_default()
    }

    /// Events not recorded because the log was full.
    pub fn dropped(&self) -> u64 {
        self.lock().1
    }
}
