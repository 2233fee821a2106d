//! One trial of the paper's experiment (2.6), headless: a scripted user grasps one target of a
//! scene at area A, carries it to area B and lets it go; the time to accomplish the task (TAT,
//! 2.7) runs from the start to the loss of contact force.
//!
//! - [`run_lockstep_trial`]: in-process, deterministic for a seed. One thread, a
//!   [`ManualClock`] advanced 10 ms per control tick; every 1/90 s of simulated time the world
//!   renders a frame and perception processes it before the tick's control step, so the result
//!   is the same on any machine. While the controller is in a volitional mode the reference is
//!   not used and, unless [`TrialParams::perceive_when_volitional`], frames are not rendered.
//! - [`run_realtime_trial`]: the same trial on the threaded [`super::Runtime`] with a real clock
//!   (`--link udp` against a `dorsal hand-sim` process).
//!
//! Success: the object was held with the Table 1 grasp type, carried to area B (within
//! [`TrialParams::placement_tolerance_m`]) and released, and the link never failed.

use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use dorsal_core::control::{Mode, ModeCause, TrialSummary};
use dorsal_core::geometry::Isometry3;
use dorsal_core::hand::GraspType;
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::ModelKind;
use dorsal_core::time::{Clock, ManualClock, Timestamp};
use dorsal_drivers::emg::EmgSimParams;
use dorsal_drivers::hand::SimHandParams;
use dorsal_drivers::sim::scenes::{AREA_A_M, AREA_B_M};
use dorsal_drivers::sim::{GroundTruth, SceneId, build_scene};

use super::control_thread::{ControlParams, ControlStage, ControlTick, calibrate_emg};
use super::hand_backend::HandBackend;
use super::messages::{EventLog, EventSource, PerceptionOutput, SimControl, TrialEvent};
use super::perception_thread::{PerceptionParams, PerceptionSource, PerceptionStage};
use super::recording::{RecordingOutcome, RecordingSink, SessionRecorder, session_extra};
use super::scripted_user::{ScriptedUser, UserObservation, UserParams, UserPhase};
use super::world::{ContactPhase, World, WorldEvent, WorldParams};
use super::{Runtime, RuntimeConfig, RuntimeError, UserSource};

/// Noise stream of the camera (forked from the trial seed).
pub const CAMERA_STREAM: u64 = 0x0043_414d;
/// Stream of the RANSAC seeds (forked from the trial seed).
pub const RANSAC_STREAM: u64 = 0x0052_414e;
/// Capacity of a trial's event log (a trial has a few dozen events).
pub const EVENT_LOG_CAPACITY: usize = 10_000;
/// How often a real-time trial looks at the runtime: twice the world's 10 ms period, fine
/// enough for the 1 s link-loss limit and the 30 s trial limit.
const REALTIME_POLL: std::time::Duration = std::time::Duration::from_millis(20);

/// Faults to inject (safety tests).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrialFaults {
    /// Cut the in-process hand link at this time, seconds since the start (a radio loss).
    pub cut_link_at_secs: Option<f64>,
}

/// Everything a trial runs with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrialParams {
    /// The world (camera, approach, contact).
    pub world: WorldParams,
    /// The scripted user.
    pub user: UserParams,
    /// Perception and decision.
    pub perception: PerceptionParams,
    /// Control.
    pub control: ControlParams,
    /// The in-process simulated hand ([`SimHandParams::default`]: starts at neutral wrist,
    /// palmar, fully open).
    pub hand: SimHandParams,
    /// The EMG electrodes ([`EmgSimParams::default`]).
    pub emg: EmgSimParams,
    /// Longest trial, seconds of (simulated or real) time. Default 30 s: three times the
    /// slowest median TAT of the paper's participants (9.9 s in block 1, paper 3.2).
    pub max_trial_secs: f64,
    /// A link down this long ends the trial, seconds. Default 1 s (ten link timeouts).
    pub link_loss_abort_secs: f64,
    /// Largest horizontal distance of the dropped object from its place at area B, metres.
    /// Default 0.05: half the width of a marked area that holds the largest object (the 85 mm
    /// ball) with room to spare (own choice; the paper marks the areas but gives no size).
    pub placement_tolerance_m: f32,
    /// Render and perceive frames also while the controller is volitional (its reference is
    /// then unused). Default false in headless trials, to save time.
    pub perceive_when_volitional: bool,
    /// Lockstep only: the perception pipeline's processing period, seconds. `None` (default):
    /// every camera frame is perceived and its result used in the same tick (no latency).
    /// `Some(p)`: the pipeline takes `p` per frame, pipelined as on the real system: it takes the
    /// newest camera frame when it is free and its result (decision, reference) reaches the
    /// controller `p` after the capture; frames that arrive meanwhile are dropped. The paper's
    /// pipeline ran at 5-16 Hz (3.1).
    pub lockstep_perception_period_secs: Option<f64>,
    /// Places of the scene whose objects were already taken to area B in earlier trials (Phase
    /// II: the four targets of a scene are grasped one after another). Their parts stand at area
    /// B, where the user dropped them. Default none.
    pub removed_places: Vec<u8>,
    /// Faults to inject.
    pub faults: TrialFaults,
}

impl Default for TrialParams {
    fn default() -> Self {
        Self {
            world: WorldParams::default(),
            user: UserParams::default(),
            perception: PerceptionParams::default(),
            control: ControlParams::default(),
            hand: SimHandParams::default(),
            emg: EmgSimParams::default(),
            max_trial_secs: 30.0,
            link_loss_abort_secs: 1.0,
            placement_tolerance_m: 0.05,
            perceive_when_volitional: false,
            lockstep_perception_period_secs: None,
            removed_places: Vec::new(),
            faults: TrialFaults::default(),
        }
    }
}

/// Longest control period a trial accepts, seconds: slower than 10 Hz the 100 ms safety
/// timeouts would trip between ticks.
pub const MAX_CONTROL_PERIOD_SECS: f64 = 0.1;

impl TrialParams {
    /// Checks the timing fields; the error names the field.
    pub fn validate(&self) -> Result<(), TrialError> {
        let period = self.control.period_secs;
        if !(period.is_finite()
            && (super::control_thread::MIN_PERIOD_SECS..=MAX_CONTROL_PERIOD_SECS).contains(&period))
        {
            return Err(TrialError(format!(
                "TrialParams.control.period_secs = {period} must lie in [{}, {MAX_CONTROL_PERIOD_SECS}] s",
                super::control_thread::MIN_PERIOD_SECS
            )));
        }
        for (name, v) in
            [("max_trial_secs", self.max_trial_secs), ("link_loss_abort_secs", self.link_loss_abort_secs)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(TrialError(format!(
                    "TrialParams.{name} = {v} must be a positive number of seconds"
                )));
            }
        }
        if let Some(p) = self.lockstep_perception_period_secs {
            // Longest gap between two results: the processing time, the wait for the next
            // frame, and the control tick that picks it up.
            let gap = p + 1.0 / self.world.frame_rate_hz + period;
            let max_age = self.control.controller.max_reference_age_secs;
            if !(p.is_finite() && p > 0.0 && gap <= max_age) {
                return Err(TrialError(format!(
                    "TrialParams.lockstep_perception_period_secs = {p} must be positive, and with a frame \
                     and a control period ({gap:.3} s) within control.controller.max_reference_age_secs \
                     ({max_age} s), or autonomous motion stops between results"
                )));
            }
        }
        if !(self.placement_tolerance_m.is_finite() && self.placement_tolerance_m > 0.0) {
            return Err(TrialError(format!(
                "TrialParams.placement_tolerance_m = {} must be positive",
                self.placement_tolerance_m
            )));
        }
        Ok(())
    }
}

/// Which trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialSpec {
    /// The scene.
    pub scene: SceneId,
    /// The target's place in the scene (1 in Phase I).
    pub place: u8,
    /// The seed of every noise source (camera, EMG, RANSAC).
    pub seed: u64,
    /// Parameters.
    pub params: TrialParams,
}

/// A trial that could not run (bad scene, target, parameters, link).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrialError(pub String);

impl std::fmt::Display for TrialError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for TrialError {}

impl From<RuntimeError> for TrialError {
    fn from(e: RuntimeError) -> Self {
        Self(e.to_string())
    }
}

/// An event in the report: seconds since the start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportEvent {
    /// Seconds since the start.
    pub t_s: f64,
    /// What happened.
    pub kind: String,
    /// Who reported it.
    pub source: EventSource,
    /// More about it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

/// The reference the controller was driving to (the filtered decision).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceReport {
    /// Grasp type.
    pub grasp_type: GraspType,
    /// Aperture, millimetres.
    pub size_mm: f32,
    /// Wrist, degrees (pronation positive).
    pub wrist_deg: f32,
}

/// The hand at the takeover: the grasp autonomous control had prepared.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TakeoverReport {
    /// The hand's grasp type.
    pub grasp_type: GraspType,
    /// The hand's aperture, millimetres.
    pub size_mm: f32,
    /// The hand's wrist angle, degrees.
    pub wrist_deg: f32,
    /// The reference at that moment.
    pub reference: Option<ReferenceReport>,
    /// The model of the newest perception result with a primitive.
    pub model: Option<ModelKind>,
}

/// Table 1's expectation for the target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExpectedReport {
    /// Table 1 grasp type.
    pub grasp_type: GraspType,
    /// Table 1 grasping dimension, millimetres.
    pub grasp_dim_mm: f32,
    /// Table 1 model.
    pub model: ModelKind,
    /// Table 1 object number.
    pub object_id: u8,
}

/// Perception over the trial.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PerceptionReport {
    /// Where primitives came from.
    pub source: PerceptionSource,
    /// Frames perceived.
    pub frames: u64,
    /// Frames that produced a decision.
    pub decisions: u64,
    /// Frames per chosen model: sphere, cylinder, cuboid.
    pub models: [u64; 3],
    /// Frames whose decision gave each grasp type: palmar, lateral.
    pub grasp_votes: [u64; 2],
    /// Mean perception + decision wall time per frame, milliseconds.
    pub mean_ms: f32,
    /// Longest, milliseconds.
    pub max_ms: f32,
}

/// The link over the trial.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkReport {
    /// The link went down during the trial.
    pub lost: bool,
    /// Seconds since the start when it went down first.
    pub lost_at_s: Option<f64>,
    /// Malformed datagrams dropped.
    pub malformed: u64,
    /// States received.
    pub states: u64,
    /// Commands with motion sent while the link was down (the safety rules keep this 0).
    pub moving_while_down: u64,
    /// The longest silence between two hand states, seconds (as the control loop saw it).
    pub max_state_gap_s: Option<f64>,
}

/// What a trial gave (the `--json` output of `dorsal trial`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialReport {
    /// The scene, e.g. `phase1/03`.
    pub scene: String,
    /// The target's Table 1 tag.
    pub target: String,
    /// The target's place in the scene.
    pub place: u8,
    /// Held with the Table 1 grasp type, carried to B and released.
    pub success: bool,
    /// Why not, when not.
    pub failure: Option<String>,
    /// Time to accomplish the task, seconds (start to loss of contact force).
    pub tat_s: Option<f64>,
    /// Start to takeover, seconds.
    pub takeover_s: Option<f64>,
    /// Every event, in time order.
    pub events: Vec<ReportEvent>,
    /// The hand at the takeover.
    pub at_takeover: Option<TakeoverReport>,
    /// Table 1's expectation.
    pub expected: ExpectedReport,
    /// The grasp type the object was held with.
    pub held_grasp_type: Option<GraspType>,
    /// Horizontal distance of the dropped object from its place at B, metres.
    pub placement_error_m: Option<f32>,
    /// `sim` or `udp`.
    pub link: String,
    /// The seed.
    pub seed: u64,
    /// Perception statistics.
    pub perception: PerceptionReport,
    /// Link statistics.
    pub link_stats: LinkReport,
    /// The hand at the end of the trial (the next trial starts from it, paper 2.6).
    pub final_hand: Option<FinalHand>,
    /// Changes of the reference's grasp type while autonomous control drove the hand.
    pub decision_flips: u32,
    /// When the pre-shape first settled for good (the start of the user's confirmation look
    /// before the takeover), seconds since the start; `None` if it never settled.
    pub settled_s: Option<f64>,
    /// When the user reached the grasping distance and aimed (end of the approach), seconds.
    pub aiming_s: Option<f64>,
    /// Times the user re-aimed because the settled pre-shape showed the wrong grasp.
    pub aim_corrections: u32,
    /// Trial time, seconds (simulated in lockstep, real otherwise).
    pub trial_secs: f64,
    /// Wall time of the run, seconds.
    pub wall_secs: f64,
}

/// The hand's configuration at the end of a trial.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FinalHand {
    /// Wrist angle, radians (pronation positive).
    pub wrist_rad: f32,
    /// Main drive position, raw counts (palmar 160-255, lateral 0-90; between: thumb moving).
    pub main_drive_raw: u8,
    /// Grasp type.
    pub grasp_type: GraspType,
}

impl FinalHand {
    /// `hand` with its initial wrist and main drive set to this configuration.
    pub fn carried_into(&self, hand: &SimHandParams) -> SimHandParams {
        SimHandParams {
            initial_wrist_rad: self.wrist_rad,
            initial_main_drive_raw: f32::from(self.main_drive_raw),
            ..*hand
        }
    }
}

/// Collects what a report needs while a trial runs.
#[derive(Debug)]
pub(crate) struct TrialRecorder {
    start: Timestamp,
    perception: PerceptionReport,
    total_ms: f64,
    last_model: Option<ModelKind>,
    at_takeover: Option<TakeoverReport>,
    held_grasp_type: Option<GraspType>,
    placement_error_m: Option<f32>,
    link: LinkReport,
    last_hand: Option<FinalHand>,
    last_reference_grasp: Option<GraspType>,
    decision_flips: u32,
}

impl TrialRecorder {
    pub(crate) fn new(start: Timestamp, source: PerceptionSource) -> Self {
        Self {
            start,
            perception: PerceptionReport { source, ..PerceptionReport::default() },
            total_ms: 0.0,
            last_model: None,
            at_takeover: None,
            held_grasp_type: None,
            placement_error_m: None,
            link: LinkReport::default(),
            last_hand: None,
            last_reference_grasp: None,
            decision_flips: 0,
        }
    }

    pub(crate) fn perceived(&mut self, out: &PerceptionOutput) {
        let p = &mut self.perception;
        p.frames += 1;
        self.total_ms += f64::from(out.perceive_ms);
        p.max_ms = p.max_ms.max(out.perceive_ms);
        if let Some(m) = out.model {
            p.models[ModelKind::ALL.iter().position(|k| *k == m).unwrap_or(0)] += 1;
            self.last_model = Some(m);
        }
        if let Some(d) = &out.decision {
            p.decisions += 1;
            p.grasp_votes[usize::from(d.grasp_type == GraspType::Lateral)] += 1;
        }
    }

    pub(crate) fn ticked(&mut self, tick: &ControlTick) {
        if let Some(h) = tick.hand {
            self.last_hand =
                Some(FinalHand { wrist_rad: h.wrist_rad, main_drive_raw: h.main_drive_raw, grasp_type: h.grasp_type });
        }
        if tick.output.mode == Mode::Autonomous
            && let Some(r) = tick.reference
        {
            if self.last_reference_grasp.is_some_and(|g| g != r.grasp_type) {
                self.decision_flips += 1;
            }
            self.last_reference_grasp = Some(r.grasp_type);
        }
        for e in &tick.output.events {
            match (e.from, e.to, e.cause) {
                (Mode::Autonomous, Mode::Volitional, ModeCause::ExtensionCommand) => {
                    self.at_takeover = e.hand.map(|h| TakeoverReport {
                        grasp_type: h.grasp_type,
                        size_mm: h.aperture_mm,
                        wrist_deg: h.wrist_rad.to_degrees(),
                        reference: tick.reference.map(|r| ReferenceReport {
                            grasp_type: r.grasp_type,
                            size_mm: r.size_mm,
                            wrist_deg: r.wrist_rad.to_degrees(),
                        }),
                        model: self.last_model,
                    });
                }
                (_, Mode::Holding, ModeCause::GripForce) if self.held_grasp_type.is_none() => {
                    self.held_grasp_type = e.hand.map(|h| h.grasp_type);
                }
                _ => {}
            }
        }
        if tick.link_event == Some(super::control_thread::LinkEvent::Lost) && !self.link.lost {
            self.link.lost = true;
            self.link.lost_at_s = Some(tick.now.secs_since(self.start));
        }
        self.link.malformed = tick.link.malformed;
        self.link.states = tick.link.packets_received;
        self.link.max_state_gap_s = tick.link.max_state_gap_secs;
    }

    pub(crate) fn world_event(&mut self, e: WorldEvent, world: &World) {
        let WorldEvent::Contact { phase } = e;
        if phase == ContactPhase::LetGo {
            let want = world.target().aim_point_m + (AREA_B_M - AREA_A_M);
            let got = world.aim_point_m();
            self.placement_error_m = Some((got - want).truncate().length());
        }
    }

    #[allow(clippy::too_many_arguments)] // reason: the finished trial's pieces, each used once.
    pub(crate) fn finish(
        mut self,
        spec: &TrialSpec,
        truth: &GroundTruth,
        link: &str,
        events: Vec<TrialEvent>,
        summary: TrialSummary,
        user_failure: Option<String>,
        moving_while_down: u64,
        trial_secs: f64,
        wall_secs: f64,
    ) -> TrialReport {
        let p = &mut self.perception;
        p.mean_ms = if p.frames > 0 { (self.total_ms / p.frames as f64) as f32 } else { 0.0 };
        self.link.moving_while_down = moving_while_down;
        let tolerance = spec.params.placement_tolerance_m;
        let failure = if self.link.lost {
            Some("hand link lost".to_string())
        } else if let Some(why) = user_failure {
            Some(why)
        } else if self.held_grasp_type.is_none() {
            Some("the object was never held".to_string())
        } else if self.held_grasp_type != Some(truth.grasp) {
            Some(format!(
                "held with a {} grasp, Table 1 says {}",
                self.held_grasp_type.map_or("no", GraspType::name),
                truth.grasp
            ))
        } else if summary.tat_secs.is_none() {
            Some("the object was not released".to_string())
        } else if self.placement_error_m.is_none_or(|e| e > tolerance) {
            Some(format!(
                "the object was dropped {:.3} m from its place at B (tolerance {tolerance} m)",
                self.placement_error_m.unwrap_or(f32::NAN)
            ))
        } else {
            None
        };
        let start = self.start;
        let user_event = |kind: &str| {
            events.iter().find(|e| e.source == EventSource::User && e.kind == kind).map(|e| e.timestamp.secs_since(start))
        };
        let settled_s = user_event("settled").map(|t| (t - spec.params.user.settle_secs).max(0.0));
        let aiming_s = user_event("approach_done");
        let aim_corrections =
            events.iter().filter(|e| e.source == EventSource::User && e.kind == "re_aim").count() as u32;
        TrialReport {
            scene: spec.scene.to_string(),
            target: truth.tag.clone(),
            place: spec.place,
            success: failure.is_none(),
            failure,
            tat_s: summary.tat_secs,
            takeover_s: summary.takeover_secs,
            events: events
                .into_iter()
                .map(|e| ReportEvent {
                    t_s: e.timestamp.secs_since(start),
                    kind: e.kind,
                    source: e.source,
                    detail: e.detail,
                })
                .collect(),
            at_takeover: self.at_takeover,
            expected: ExpectedReport {
                grasp_type: truth.grasp,
                grasp_dim_mm: truth.grasp_dim_mm,
                model: truth.kind,
                object_id: truth.object_id,
            },
            held_grasp_type: self.held_grasp_type,
            placement_error_m: self.placement_error_m,
            link: link.to_string(),
            seed: spec.seed,
            perception: self.perception,
            link_stats: self.link,
            final_hand: self.last_hand,
            decision_flips: self.decision_flips,
            settled_s,
            aiming_s,
            aim_corrections,
            trial_secs,
            wall_secs,
        }
    }
}

/// The trial's parameters with the seed forked into the camera, RANSAC and EMG streams.
pub(crate) fn seeded(spec: &TrialSpec) -> (PerceptionParams, u64) {
    let root = SeededRng::new(spec.seed);
    let mut perception = spec.params.perception.clone();
    perception.pipeline.seed = root.fork(RANSAC_STREAM).next_u64();
    let camera_seed = root.fork(CAMERA_STREAM).next_u64();
    (perception, camera_seed)
}

fn user_events(user: &mut ScriptedUser, log: &EventLog) {
    for (t, kind, detail) in user.take_events() {
        log.push(TrialEvent { timestamp: t, source: EventSource::User, kind: kind.to_string(), detail });
    }
}

pub(crate) fn world_event_log(e: WorldEvent, t: Timestamp, log: &EventLog) {
    let WorldEvent::Contact { phase } = e;
    let kind = match phase {
        ContactPhase::Free => "object_left_fingers",
        ContactPhase::BetweenFingers => "object_between_fingers",
        ContactPhase::Held => "object_attached",
        ContactPhase::LetGo => "object_let_go",
    };
    log.push(TrialEvent::new(t, EventSource::World, kind));
}

/// Runs one trial in-process in lockstep (see the module docs). Deterministic for a spec.
pub fn run_lockstep_trial(spec: &TrialSpec) -> Result<TrialReport, TrialError> {
    run_lockstep_trial_recorded(spec, None).map(|(report, _)| report)
}

/// [`run_lockstep_trial`], recording the session to `recording` when given: every rendered
/// frame, perception result, control tick and event, as the threaded runtime records them
/// (`docs/recording-format.md`), stamped with the trial's mocked clock. Set
/// [`dorsal_drivers::recording::WriterParams::wait_when_full`] in the sink: a lockstep trial
/// runs many times faster than real time and would otherwise overflow the writer's queue. The
/// decisions are the same with or without a recording.
pub fn run_lockstep_trial_recorded(
    spec: &TrialSpec,
    recording: Option<RecordingSink>,
) -> Result<(TrialReport, Option<RecordingOutcome>), TrialError> {
    let wall = Instant::now();
    let params = &spec.params;
    params.validate()?;
    let mut scene = build_scene(spec.scene).map_err(|e| TrialError(e.to_string()))?;
    remove_places(&mut scene, spec.place, &params.removed_places)?;
    let (perception_params, camera_seed) = seeded(spec);
    let initial_wrist = params.hand.initial_wrist_rad;
    let mut world = World::new(scene, spec.place, params.world, camera_seed, initial_wrist)
        .map_err(|e| TrialError(e.to_string()))?;
    let truth = world.target().ground_truth.clone();
    let mut user =
        ScriptedUser::new(params.user, *world.path(), params.world.grasp_center_in_socket_m, initial_wrist);
    let calibration = calibrate_emg(&params.emg, spec.seed).map_err(TrialError)?;
    let mut control = ControlStage::new(params.control, calibration);
    let mut backend =
        HandBackend::in_process(params.hand, params.emg, spec.seed).map_err(|e| TrialError(e.to_string()))?;
    let clock = Arc::new(ManualClock::new(Timestamp::ZERO));
    let period_ns = (params.control.period_secs * 1e9).round().max(1.0) as u64;
    let log = EventLog::new(EVENT_LOG_CAPACITY);
    let session = match recording {
        Some(sink) => Some(
            SessionRecorder::start(
                sink,
                &session_extra(world.scene(), spec.place, spec.seed),
                Arc::clone(&clock) as Arc<dyn Clock>,
                &perception_params,
                params,
                log.clone(),
            )
            .map_err(|e| TrialError(e.0))?,
        ),
        None => None,
    };
    let mut perception = PerceptionStage::new(perception_params);
    let start = Timestamp::ZERO;
    control.start_trial(start);
    let mut recorder = TrialRecorder::new(start, params.perception.source);
    let mut last: Option<ControlTick> = None;
    let mut next_frame = 0u64;
    let mut link_down_since: Option<Timestamp> = None;
    let mut cut = false;
    let mut now = start;
    let processing_ns = params.lockstep_perception_period_secs.map(|p| (p * 1e9).round().max(1.0) as u64);
    // A result in the pipeline: (ready at, output).
    let mut pending: Option<(Timestamp, PerceptionOutput)> = None;
    loop {
        clock.set(now);
        let hand = last.as_ref().and_then(|t| t.hand);
        let obs = UserObservation {
            now,
            hand,
            reference: last.as_ref().and_then(|t| t.reference),
            mode: control.mode(),
        };
        let action = user.step(&obs);
        user_events(&mut user, &log);
        let wrist = backend.true_wrist_rad().or(hand.map(|h| h.wrist_rad)).unwrap_or(initial_wrist);
        world.set_hand(action.world_from_socket, wrist);
        if let Some(e) = world.update_contact(hand.as_ref()) {
            world_event_log(e, now, &log);
            recorder.world_event(e, &world);
        }
        if let Some(at) = params.faults.cut_link_at_secs
            && !cut
            && now.secs_since(start) >= at
        {
            cut = backend.set_link_cut(true);
            log.push(TrialEvent::new(now, EventSource::Trial, "link_cut"));
        }
        backend.apply_sim(&SimControl {
            timestamp: now,
            object_width_mm: world.object_width_mm(),
            activation: action.activation,
        });
        backend.advance(now);
        if let Some(w) = backend.true_wrist_rad() {
            world.set_hand(action.world_from_socket, w);
        }
        let perceive = params.perceive_when_volitional || !control.mode().is_volitional();
        let reported_wrist = hand.map_or(f32::NAN, |h| h.wrist_rad);
        let mut newest: Option<PerceptionOutput> = None;
        match processing_ns {
            None => {
                while world.frame_time(next_frame) <= now {
                    if perceive {
                        let frame = world.render(next_frame, world.frame_time(next_frame), reported_wrist);
                        let out = perception.process(&frame, &*clock);
                        log_perceived(&mut recorder, session.as_deref(), &frame, &out);
                        newest = Some(out);
                    }
                    next_frame += 1;
                }
            }
            Some(processing_ns) => {
                if pending.as_ref().is_some_and(|(ready, _)| *ready <= now) {
                    newest = pending.take().map(|(_, out)| out);
                }
                // The newest frame captured by now; older ones were dropped while busy.
                while world.frame_time(next_frame + 1) <= now {
                    next_frame += 1;
                }
                if pending.is_none() && perceive && world.frame_time(next_frame) <= now {
                    let captured = world.frame_time(next_frame);
                    let ready = captured.plus_ns(processing_ns);
                    let frame = world.render(next_frame, captured, reported_wrist);
                    clock.set(ready);
                    let out = perception.process(&frame, &*clock);
                    clock.set(now);
                    log_perceived(&mut recorder, session.as_deref(), &frame, &out);
                    pending = Some((ready, out));
                    next_frame += 1;
                }
            }
        }
        let tick = control.tick(now, &mut backend, newest.as_ref(), false);
        recorder.ticked(&tick);
        if let Some(s) = &session {
            s.ticked(&tick);
        }
        for e in tick.events() {
            log.push(e);
        }
        link_down_since = match (tick.link.link_up, link_down_since) {
            (true, _) => None,
            (false, since) if control.ticks() > 1 => Some(since.unwrap_or(now)),
            (false, since) => since,
        };
        last = Some(tick);
        let elapsed = now.secs_since(start);
        if user.finished() {
            break;
        }
        if link_down_since.is_some_and(|t| now.secs_since(t) >= params.link_loss_abort_secs) {
            log.push(TrialEvent::new(now, EventSource::Trial, "aborted_link_lost"));
            break;
        }
        if elapsed >= params.max_trial_secs {
            log.push(TrialEvent::new(now, EventSource::Trial, "timeout"));
            break;
        }
        now = now.plus_ns(period_ns);
    }
    let user_failure = match (user.phase(), user.gave_up()) {
        (_, Some(why)) => Some(format!("user gave up: {why}")),
        (UserPhase::Done, None) => None,
        (phase, None) => Some(format!("trial ended in phase {phase:?}")),
    };
    let recorded = session.map(|s| s.finish(&control.trial()));
    let report = recorder.finish(
        spec,
        &truth,
        "sim",
        log.events(),
        control.trial(),
        user_failure,
        control.moving_while_link_down(),
        now.secs_since(start),
        wall.elapsed().as_secs_f64(),
    );
    Ok((report, recorded))
}

/// A perceived frame into the trial's report and, when recording, into the session.
fn log_perceived(
    recorder: &mut TrialRecorder,
    session: Option<&SessionRecorder>,
    frame: &super::messages::CameraFrame,
    out: &PerceptionOutput,
) {
    recorder.perceived(out);
    if let Some(s) = session {
        s.frame(frame);
        s.perceived(out);
    }
}

/// Moves the objects at `removed` places (not `place` itself) of `scene` to area B, where the
/// user dropped them in earlier trials.
fn remove_places(scene: &mut dorsal_drivers::sim::Scene, place: u8, removed: &[u8]) -> Result<(), TrialError> {
    for &r in removed {
        if r == place {
            return Err(TrialError(format!("TrialParams.removed_places lists the target's own place {r}")));
        }
        let object = scene.target_or_err(r).map_err(|e| TrialError(format!("TrialParams.removed_places: {e}")))?;
        let object_id = object.ground_truth.object_id;
        for part in scene.parts.iter_mut().filter(|p| p.object_id == object_id) {
            part.world_from_part = Isometry3::new(
                part.world_from_part.rotation,
                part.world_from_part.translation_m + (AREA_B_M - AREA_A_M),
            );
        }
    }
    Ok(())
}

/// Runs one trial on the threaded runtime in real time against `backend` (see the module
/// docs). `clock` must be a real clock (e.g. `MonotonicClock`).
pub fn run_realtime_trial(
    spec: &TrialSpec,
    backend: HandBackend,
    clock: Arc<dyn Clock>,
    link_name: &str,
) -> Result<TrialReport, TrialError> {
    run_realtime_trial_recorded(spec, backend, clock, link_name, None).map(|(report, _)| report)
}

/// [`run_realtime_trial`], recording the session to `recording` when given
/// ([`RuntimeConfig::recording`]).
pub fn run_realtime_trial_recorded(
    spec: &TrialSpec,
    backend: HandBackend,
    clock: Arc<dyn Clock>,
    link_name: &str,
    recording: Option<RecordingSink>,
) -> Result<(TrialReport, Option<RecordingOutcome>), TrialError> {
    let wall = Instant::now();
    spec.params.validate()?;
    let scene = build_scene(spec.scene).map_err(|e| TrialError(e.to_string()))?;
    let truth = scene.target_or_err(spec.place).map_err(|e| TrialError(e.to_string()))?.ground_truth.clone();
    let handle = Runtime::start(RuntimeConfig {
        scene,
        place: spec.place,
        seed: spec.seed,
        params: spec.params.clone(),
        backend,
        clock: Arc::clone(&clock),
        user: UserSource::Scripted,
        recording,
    })?;
    let params = &spec.params;
    let start = handle.started_at();
    let mut link_down_since: Option<Timestamp> = None;
    loop {
        std::thread::sleep(REALTIME_POLL);
        let now = clock.now();
        if handle.user_finished() {
            break;
        }
        let snap = handle.latest();
        let up = snap.control.is_some_and(|c| c.link_up);
        link_down_since = if up { None } else { Some(link_down_since.unwrap_or(now)) };
        if link_down_since.is_some_and(|t| now.secs_since(t) >= params.link_loss_abort_secs) {
            handle.log(TrialEvent::new(now, EventSource::Trial, "aborted_link_lost"));
            break;
        }
        if now.secs_since(start) >= params.max_trial_secs {
            handle.log(TrialEvent::new(now, EventSource::Trial, "timeout"));
            break;
        }
        if handle.failed_thread().is_some() {
            break;
        }
    }
    let end = clock.now();
    let outcome = handle.stop();
    let mut recorder = outcome.recorder;
    if let Some(t) = outcome.failed_thread {
        return Err(TrialError(format!("runtime thread {t} failed")));
    }
    // A link that never came up is a loss too.
    if outcome.link_never_up {
        recorder.link.lost = true;
    }
    let report = recorder.finish(
        spec,
        &truth,
        link_name,
        outcome.events,
        outcome.trial,
        outcome.user_failure,
        outcome.moving_while_link_down,
        end.secs_since(start),
        wall.elapsed().as_secs_f64(),
    );
    Ok((report, outcome.recording))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(scene: &str, place: u8, seed: u64) -> TrialSpec {
        TrialSpec { scene: scene.parse().expect("scene"), place, seed, params: TrialParams::default() }
    }

    #[test]
    fn a_lockstep_trial_is_deterministic_for_a_seed() {
        let a = run_lockstep_trial(&spec("phase1/05", 1, 7)).expect("runs");
        let b = run_lockstep_trial(&spec("phase1/05", 1, 7)).expect("runs");
        assert!(a.success, "{:?}", a.failure);
        assert_eq!(a.events, b.events);
        assert_eq!(a.tat_s, b.tat_s);
        assert_eq!(a.at_takeover, b.at_takeover);
        assert_eq!(a.perception.models, b.perception.models);
        assert_eq!(a.perception.grasp_votes, b.perception.grasp_votes);
        // The TAT is the trial timer's: from the start to the loss of contact force, which comes
        // before the controller sees the release.
        let released = a.events.iter().find(|e| e.kind == "mode_released").expect("released").t_s;
        let tat = a.tat_s.expect("a TAT");
        assert!(tat > 3.0 && tat <= released, "TAT {tat}, released at {released}");
    }

    #[test]
    fn a_cut_link_ends_the_trial_without_motion() {
        let mut s = spec("phase1/03", 1, 1);
        s.params.faults.cut_link_at_secs = Some(1.0);
        let r = run_lockstep_trial(&s).expect("runs to the end");
        assert!(!r.success);
        assert_eq!(r.failure.as_deref(), Some("hand link lost"));
        assert!(r.link_stats.lost);
        let lost_at = r.link_stats.lost_at_s.expect("when");
        assert!((1.0..=1.12).contains(&lost_at), "lost at {lost_at}");
        assert_eq!(r.link_stats.moving_while_down, 0);
        let kinds: Vec<&str> = r.events.iter().map(|e| e.kind.as_str()).collect();
        for k in ["link_cut", "link_lost", "aborted_link_lost"] {
            assert!(kinds.contains(&k), "{kinds:?}");
        }
        assert!(
            (r.trial_secs - (lost_at + 1.0)).abs() < 0.05,
            "aborted 1 s after the loss: {}",
            r.trial_secs
        );
        assert_eq!(r.tat_s, None);
    }

    #[test]
    fn bad_targets_and_parameters_are_errors_naming_them() {
        let e = run_lockstep_trial(&spec("phase1/03", 2, 0)).expect_err("phase I has one place");
        assert!(e.0.contains("place 2"), "{e}");
        let mut s = spec("phase1/03", 1, 0);
        s.params.control.period_secs = f64::NAN;
        assert!(run_lockstep_trial(&s).expect_err("NaN period").0.contains("period_secs"));
        let mut s = spec("phase1/03", 1, 0);
        s.params.max_trial_secs = -1.0;
        assert!(run_lockstep_trial(&s).expect_err("negative limit").0.contains("max_trial_secs"));
    }
}
