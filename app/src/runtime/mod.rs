//! The loop of the paper's Figure 1: the camera on the hand sees the scene, perception models the
//! aimed object, the decision turns the model into a grasp, the controller drives the hand
//! towards it, the user watches the hand and takes over with EMG (Castro & Dosen 2022, sections
//! 2.2-2.4 and Figure 1).
//!
//! ## Stages
//! - [`world`]: the simulated world (scene, object contact, the virtual hand moving in it, the
//!   D435 rendering from the camera's pose).
//! - [`perception_thread`]: perception ([`dorsal_core::perception::pipeline::perceive`]), decision
//!   and the decision filters after every frame.
//! - [`control_thread`]: the controller at 100 Hz with the newest reference, hand state and EMG.
//! - [`hand_backend`]: the hand in-process or over UDP, with the world's physics.
//! - [`scripted_user`]: the participant of a trial.
//! - [`trial`]: a headless trial, in lockstep or in real time.
//! - [`channels`]: bounded, newest-wins channels between the threads.
//!
//! ## Threads ([`Runtime::start`], real time)
//! `dorsal-world` (100 Hz: the user, the hand's pose and the object contact, the physics sent to
//! the hand), `dorsal-camera` (90 fps: frames rendered from the current camera pose),
//! `dorsal-perception` (as fast as it can, always on the newest frame), `dorsal-control`
//! (100 Hz). Every channel between them is a [`channels::Slot`] (one value, newest wins) or a
//! [`channels::BoundedQueue`]: a slow stage skips work, it never builds a backlog. Every frame,
//! result and command is timestamped by the injected [`Clock`]. [`RuntimeHandle::latest`] gives a
//! snapshot for display; [`RuntimeHandle::update_params`] queues parameter changes that the
//! perception thread applies at the next frame boundary; [`RuntimeHandle::stop`] always returns:
//! it closes every channel, waits a bounded time for the threads, and leaves a thread that does
//! not finish in time (a perception frame still running) detached.
//!
//! ## Lockstep ([`trial::run_lockstep_trial`])
//! The same stages in one thread on a [`dorsal_core::time::ManualClock`]: deterministic for a
//! seed.

pub mod channels;
pub mod control_thread;
pub mod hand_backend;
pub mod messages;
pub mod perception_thread;
pub mod recording;
pub mod scripted_user;
pub mod trial;
pub mod world;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use dorsal_core::control::{EmgCalibration, TrialSummary};
use dorsal_core::geometry::Isometry3;
use dorsal_core::time::{Clock, Timestamp};
use dorsal_drivers::emg::EmgActivation;
use dorsal_drivers::sim::Scene;

use channels::{BoundedQueue, Slot};
use control_thread::{ControlChannels, ControlStage, calibrate_emg, spawn_control_thread};
use hand_backend::HandBackend;
use messages::{
    CameraFrame, ControlSnapshot, EventLog, EventSource, PerceptionOutput, SimControl, TrialEvent,
};
use perception_thread::{ParamUpdate, PerceptionChannels, PerceptionStage, spawn_perception_thread};
use scripted_user::{ScriptedUser, UserObservation, UserPhase};
use trial::{TrialParams, TrialRecorder, TrialSpec, world_event_log};
use recording::{RecordingOutcome, RecordingSink, SessionRecorder};
use world::{ContactPhase, World};

/// Capacity of the parameter-update queue: a GUI slider dragged faster than frames come makes a
/// few updates per frame; older ones are superseded anyway.
pub const PARAM_QUEUE_CAPACITY: usize = 16;
/// How long [`RuntimeHandle::stop`] waits for each thread, seconds: longer than the slowest
/// perception frame the paper reports (200 ms, 3.1) several times over.
pub const STOP_JOIN_SECS: f64 = 2.0;
/// Period of the world thread, seconds (the hand's 100 Hz).
pub const WORLD_PERIOD_SECS: f64 = 0.01;
/// How often [`RuntimeHandle::stop`] looks whether a thread has finished: short against the
/// 10 ms periods of the loops it waits for.
const JOIN_POLL: Duration = Duration::from_millis(2);

/// Who moves the hand and makes the EMG.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UserSource {
    /// The trial's scripted user.
    Scripted,
    /// Someone else (the GUI) through [`RuntimeHandle::set_user_input`].
    External,
}

/// The hand's pose and the muscles, from an external user.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UserInput {
    /// When it was given.
    pub timestamp: Timestamp,
    /// Where the socket is, world frame.
    pub world_from_socket: Isometry3,
    /// The muscle activations.
    pub activation: EmgActivation,
}

/// The world for display.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldSnapshot {
    /// When.
    pub timestamp: Timestamp,
    /// The socket pose.
    pub world_from_socket: Isometry3,
    /// The camera pose.
    pub world_from_camera: Isometry3,
    /// The object contact.
    pub contact: ContactPhase,
    /// The scripted user's phase.
    pub user_phase: Option<UserPhase>,
    /// Frames rendered.
    pub frames: u64,
}

/// A camera frame with the camera's pose at capture, for display (the GUI's cloud and depth
/// inset).
#[derive(Clone, Debug, PartialEq)]
pub struct CapturedFrame {
    /// Where the camera was when it took the frame, world frame.
    pub world_from_camera: Isometry3,
    /// The frame.
    pub frame: CameraFrame,
}

/// The newest of everything, for display.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    /// The control stage after its newest tick.
    pub control: Option<ControlSnapshot>,
    /// The newest perception output.
    pub perception: Option<Arc<PerceptionOutput>>,
    /// The world.
    pub world: Option<WorldSnapshot>,
}

/// What the runtime runs.
pub struct RuntimeConfig {
    /// The scene.
    pub scene: Scene,
    /// The target place (for the world and the scripted user).
    pub place: u8,
    /// Seed of every noise source.
    pub seed: u64,
    /// Parameters (the trial's; `faults` and the trial limits are the caller's business).
    pub params: TrialParams,
    /// The hand.
    pub backend: HandBackend,
    /// The clock (real time: `MonotonicClock`).
    pub clock: Arc<dyn Clock>,
    /// Who moves the hand.
    pub user: UserSource,
    /// Where to record the session, if anywhere ([`recording`]).
    pub recording: Option<RecordingSink>,
}

impl std::fmt::Debug for RuntimeConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RuntimeConfig")
            .field("scene", &self.scene.name())
            .field("place", &self.place)
            .field("seed", &self.seed)
            .field("backend", &self.backend)
            .field("user", &self.user)
            .finish_non_exhaustive()
    }
}

/// A runtime that could not start.
#[derive(Debug)]
pub struct RuntimeError(pub String);

impl std::fmt::Display for RuntimeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RuntimeError {}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

#[derive(Debug, Default)]
struct UserShared {
    finished: bool,
    failure: Option<String>,
}

/// The threads' join handles.
#[derive(Debug)]
struct Threads {
    world: Option<JoinHandle<()>>,
    camera: Option<JoinHandle<()>>,
    perception: Option<JoinHandle<PerceptionStage>>,
    control: Option<JoinHandle<(ControlStage, HandBackend)>>,
}

/// The running loop (see the module docs). Dropping it stops it.
#[derive(Debug)]
pub struct RuntimeHandle {
    stop: Arc<AtomicBool>,
    estop: Arc<AtomicBool>,
    threads: Threads,
    world: Arc<Mutex<World>>,
    frames: Slot<CameraFrame>,
    captured: Slot<Arc<CapturedFrame>>,
    outputs: Slot<Arc<PerceptionOutput>>,
    snapshots: Slot<ControlSnapshot>,
    sim: Slot<SimControl>,
    world_snapshots: Slot<WorldSnapshot>,
    user_input: Slot<UserInput>,
    updates: BoundedQueue<ParamUpdate>,
    events: EventLog,
    recorder: Arc<Mutex<Option<TrialRecorder>>>,
    user: Arc<Mutex<UserShared>>,
    started_at: Timestamp,
    session: Option<Arc<SessionRecorder>>,
}

/// What a stopped runtime leaves.
#[derive(Debug)]
pub struct RuntimeOutcome {
    /// Every event.
    pub events: Vec<TrialEvent>,
    /// The trial timer's measurements.
    pub trial: TrialSummary,
    /// Why the scripted user gave up, or the phase it was left in.
    pub user_failure: Option<String>,
    /// Commands with motion sent while the link was down.
    pub moving_while_link_down: u64,
    /// True when the hand link never delivered a state.
    pub link_never_up: bool,
    /// A thread that panicked, failed or did not stop in time.
    pub failed_thread: Option<String>,
    /// Threads left running (detached) because they did not stop in time.
    pub detached: Vec<String>,
    /// The session recording, when one was configured.
    pub recording: Option<RecordingOutcome>,
    pub(crate) recorder: TrialRecorder,
}

fn sleep_until(next: Instant) {
    let now = Instant::now();
    if next > now {
        std::thread::sleep(next - now);
    }
}

/// Advances a periodic deadline; a loop that fell behind resumes from now (no burst).
fn next_deadline(next: Instant, period: Duration) -> Instant {
    let n = next + period;
    let now = Instant::now();
    if n < now { now } else { n }
}

/// The runtime.
#[derive(Debug)]
pub struct Runtime;

impl Runtime {
    /// Starts the four threads (see the module docs).
    pub fn start(config: RuntimeConfig) -> Result<RuntimeHandle, RuntimeError> {
        Self::start_with_calibration(config, None)
    }

    /// [`Runtime::start`] with an EMG calibration recorded by the caller (the GUI's rest and
    /// maximum-contraction recordings); `None` calibrates from the simulated electrodes.
    pub fn start_with_calibration(
        config: RuntimeConfig,
        calibration: Option<EmgCalibration>,
    ) -> Result<RuntimeHandle, RuntimeError> {
        let RuntimeConfig { scene, place, seed, params, backend, clock, user: source, recording } = config;
        let spec = TrialSpec {
            scene: scene.id.ok_or_else(|| RuntimeError("the runtime needs a library scene".into()))?,
            place,
            seed,
            params: params.clone(),
        };
        let (perception_params, camera_seed) = trial::seeded(&spec);
        let initial_wrist = params.hand.initial_wrist_rad;
        let world = World::new(scene, place, params.world, camera_seed, initial_wrist)
            .map_err(|e| RuntimeError(e.to_string()))?;
        let mut scripted = match source {
            UserSource::Scripted => Some(ScriptedUser::new(
                params.user,
                *world.path(),
                params.world.grasp_center_in_socket_m,
                initial_wrist,
            )),
            UserSource::External => None,
        };
        let calibration = match calibration {
            Some(c) => c,
            None => calibrate_emg(&params.emg, seed).map_err(RuntimeError)?,
        };
        let mut control = ControlStage::new(params.control, calibration);
        let started_at = clock.now();
        control.start_trial(started_at);
        let events = EventLog::new(trial::EVENT_LOG_CAPACITY);
        let session = match recording {
            Some(sink) => Some(SessionRecorder::start(
                sink,
                &recording::session_extra(world.scene(), place, seed),
                Arc::clone(&clock),
                &perception_params,
                &params,
                events.clone(),
            )?),
            None => None,
        };
        let perception = PerceptionStage::new(perception_params);

        let stop = Arc::new(AtomicBool::new(false));
        let estop = Arc::new(AtomicBool::new(false));
        let world = Arc::new(Mutex::new(world));
        let frames: Slot<CameraFrame> = Slot::new();
        let captured: Slot<Arc<CapturedFrame>> = Slot::new();
        let outputs: Slot<Arc<PerceptionOutput>> = Slot::new();
        let snapshots: Slot<ControlSnapshot> = Slot::new();
        let sim: Slot<SimControl> = Slot::new();
        let world_snapshots: Slot<WorldSnapshot> = Slot::new();
        let user_input: Slot<UserInput> = Slot::new();
        let updates = BoundedQueue::new(PARAM_QUEUE_CAPACITY);
        let recorder = Arc::new(Mutex::new(Some(TrialRecorder::new(started_at, params.perception.source))));
        let user = Arc::new(Mutex::new(UserShared::default()));
        let spawn_err =
            |what: &str, e: std::io::Error| RuntimeError(format!("cannot start the {what} thread: {e}"));

        let control_thread = {
            let rec = Arc::clone(&recorder);
            let session = session.clone();
            let observer: control_thread::TickObserver = Box::new(move |tick| {
                if let Some(r) = lock(&rec).as_mut() {
                    r.ticked(tick);
                }
                if let Some(s) = &session {
                    s.ticked(tick);
                }
            });
            let channels = ControlChannels {
                perception: outputs.clone(),
                sim: sim.clone(),
                snapshots: snapshots.clone(),
                events: events.clone(),
                emergency_stop: Arc::clone(&estop),
            };
            spawn_control_thread(
                control,
                backend,
                channels,
                Arc::clone(&clock),
                Arc::clone(&stop),
                Some(observer),
            )
            .map_err(|e| spawn_err("control", e))?
        };

        let perception_thread = {
            let rec = Arc::clone(&recorder);
            let session = session.clone();
            let observer: perception_thread::OutputObserver = Box::new(move |out| {
                if let Some(r) = lock(&rec).as_mut() {
                    r.perceived(out);
                }
                if let Some(s) = &session {
                    s.perceived(out);
                }
            });
            let channels = PerceptionChannels {
                frames: frames.clone(),
                outputs: outputs.clone(),
                updates: updates.clone(),
            };
            spawn_perception_thread(
                perception,
                channels,
                Arc::clone(&clock),
                Arc::clone(&stop),
                Some(observer),
            )
            .map_err(|e| spawn_err("perception", e))?
        };

        let camera_thread = {
            let (world, frames, captured, snapshots, stop, clock) = (
                Arc::clone(&world),
                frames.clone(),
                captured.clone(),
                snapshots.clone(),
                Arc::clone(&stop),
                Arc::clone(&clock),
            );
            let perceive_when_volitional = params.perceive_when_volitional;
            let session = session.clone();
            let (camera, period) = {
                let w = lock(&world);
                (w.camera().clone(), Duration::from_secs_f64(1.0 / w.params().frame_rate_hz))
            };
            std::thread::Builder::new()
                .name("dorsal-camera".into())
                .spawn(move || {
                    let mut index = 0u64;
                    let mut next = Instant::now();
                    while !stop.load(Ordering::Acquire) {
                        let control = snapshots.latest().map(|(_, s)| s);
                        let volitional = control.is_some_and(|c| c.mode.is_volitional());
                        if perceive_when_volitional || !volitional {
                            let wrist = control.and_then(|c| c.hand).map_or(f32::NAN, |h| h.wrist_rad);
                            let job = lock(&world).frame_job(index, clock.now(), wrist);
                            let frame = job.render(&camera);
                            if let Some(s) = &session {
                                s.frame(&frame);
                            }
                            let world_from_camera = job.world_from_camera;
                            captured.publish(Arc::new(CapturedFrame { world_from_camera, frame: frame.clone() }));
                            frames.publish(frame);
                        }
                        index += 1;
                        next = next_deadline(next, period);
                        sleep_until(next);
                    }
                })
                .map_err(|e| spawn_err("camera", e))?
        };

        let world_thread = {
            let (world, snapshots, sim, world_snapshots, user_input, events, stop, clock, rec, shared) = (
                Arc::clone(&world),
                snapshots.clone(),
                sim.clone(),
                world_snapshots.clone(),
                user_input.clone(),
                events.clone(),
                Arc::clone(&stop),
                Arc::clone(&clock),
                Arc::clone(&recorder),
                Arc::clone(&user),
            );
            let period = Duration::from_secs_f64(WORLD_PERIOD_SECS);
            std::thread::Builder::new()
                .name("dorsal-world".into())
                .spawn(move || {
                    let mut next = Instant::now();
                    let mut pose = lock(&world).world_from_socket();
                    while !stop.load(Ordering::Acquire) {
                        let now = clock.now();
                        let control = snapshots.latest().map(|(_, s)| s);
                        let hand = control.and_then(|c| c.hand);
                        let mut activation = EmgActivation::REST;
                        let mut user_phase = None;
                        if let Some(u) = scripted.as_mut() {
                            let obs = UserObservation {
                                now,
                                hand,
                                reference: control.and_then(|c| c.reference),
                                mode: control.map_or(dorsal_core::control::Mode::Autonomous, |c| c.mode),
                            };
                            let action = u.step(&obs);
                            pose = action.world_from_socket;
                            activation = action.activation;
                            user_phase = Some(u.phase());
                            for (t, kind, detail) in u.take_events() {
                                events.push(TrialEvent {
                                    timestamp: t,
                                    source: EventSource::User,
                                    kind: kind.into(),
                                    detail,
                                });
                            }
                            if u.finished() {
                                let mut s = lock(&shared);
                                s.finished = true;
                                s.failure = u.gave_up().map(|w| format!("user gave up: {w}"));
                            } else {
                                lock(&shared).failure = Some(format!("trial ended in phase {:?}", u.phase()));
                            }
                        } else if let Some((_, input)) = user_input.latest() {
                            pose = input.world_from_socket;
                            activation = input.activation;
                        }
                        let (width, snap) = {
                            let mut w = lock(&world);
                            w.set_hand(pose, hand.map_or(f32::NAN, |h| h.wrist_rad));
                            if let Some(e) = w.update_contact(hand.as_ref()) {
                                world_event_log(e, now, &events);
                                if let Some(r) = lock(&rec).as_mut() {
                                    r.world_event(e, &w);
                                }
                            }
                            let snap = WorldSnapshot {
                                timestamp: now,
                                world_from_socket: w.world_from_socket(),
                                world_from_camera: w.world_from_camera(),
                                contact: w.contact_phase(),
                                user_phase,
                                frames: w.frames_rendered(),
                            };
                            (w.object_width_mm(), snap)
                        };
                        sim.publish(SimControl { timestamp: now, object_width_mm: width, activation });
                        world_snapshots.publish(snap);
                        next = next_deadline(next, period);
                        sleep_until(next);
                    }
                })
                .map_err(|e| spawn_err("world", e))?
        };

        Ok(RuntimeHandle {
            stop,
            estop,
            threads: Threads {
                world: Some(world_thread),
                camera: Some(camera_thread),
                perception: Some(perception_thread),
                control: Some(control_thread),
            },
            world,
            frames,
            captured,
            outputs,
            snapshots,
            sim,
            world_snapshots,
            user_input,
            updates,
            events,
            recorder,
            user,
            started_at,
            session,
        })
    }
}

/// Waits up to `secs` for a thread; `Ok(None)` when it did not finish (it is left detached),
/// `Err(())` when it panicked.
fn join_within<T>(handle: JoinHandle<T>, secs: f64) -> Result<Option<T>, ()> {
    let deadline = Instant::now() + Duration::from_secs_f64(secs);
    while !handle.is_finished() {
        if Instant::now() >= deadline {
            return Ok(None);
        }
        std::thread::sleep(JOIN_POLL);
    }
    handle.join().map(Some).map_err(|_| ())
}

impl RuntimeHandle {
    /// When the runtime started (the trial timer's start).
    pub fn started_at(&self) -> Timestamp {
        self.started_at
    }

    /// The newest of everything.
    pub fn latest(&self) -> Snapshot {
        Snapshot {
            control: self.snapshots.latest().map(|(_, s)| s),
            perception: self.outputs.latest().map(|(_, p)| p),
            world: self.world_snapshots.latest().map(|(_, w)| w),
        }
    }

    /// The newest camera frame with its pose (for display; perception takes its own copy).
    pub fn latest_frame(&self) -> Option<Arc<CapturedFrame>> {
        self.captured.latest().map(|(_, f)| f)
    }

    /// A copy of the scene as it is now (for display).
    pub fn scene(&self) -> Scene {
        lock(&self.world).scene().clone()
    }

    /// Queues a parameter update for the next frame boundary; false once stopped. A
    /// recording session logs it in the order the perception stage applies it.
    pub fn update_params(&self, update: ParamUpdate) -> bool {
        match &self.session {
            Some(s) => s.update_params(&update, || self.updates.push(update.clone())),
            None => self.updates.push(update),
        }
    }

    /// The session recorder, when the runtime records ([`RuntimeConfig::recording`]): its
    /// counters (`stats().dropped_full` = messages lost to a full queue), bookmarks, ring saves.
    pub fn recording(&self) -> Option<&SessionRecorder> {
        self.session.as_deref()
    }

    /// Moves the hand and sets the muscles (with [`UserSource::External`]).
    pub fn set_user_input(&self, input: UserInput) {
        self.user_input.publish(input);
    }

    /// Sets or releases the controller's stop input (zero velocity while set).
    pub fn set_emergency_stop(&self, on: bool) {
        self.estop.store(on, Ordering::Release);
    }

    /// Adds an event to the log.
    pub fn log(&self, e: TrialEvent) {
        self.events.push(e);
    }

    /// True once the scripted user is done or has given up.
    pub fn user_finished(&self) -> bool {
        lock(&self.user).finished
    }

    /// The name of a thread that ended before [`RuntimeHandle::stop`] (it panicked or failed).
    pub fn failed_thread(&self) -> Option<&'static str> {
        let t = &self.threads;
        let ended = |h: Option<bool>| h.unwrap_or(false);
        if ended(t.world.as_ref().map(JoinHandle::is_finished)) {
            Some("dorsal-world")
        } else if ended(t.camera.as_ref().map(JoinHandle::is_finished)) {
            Some("dorsal-camera")
        } else if ended(t.perception.as_ref().map(JoinHandle::is_finished)) {
            Some("dorsal-perception")
        } else if ended(t.control.as_ref().map(JoinHandle::is_finished)) {
            Some("dorsal-control")
        } else {
            None
        }
    }

    fn signal_stop(&self) {
        self.stop.store(true, Ordering::Release);
        self.frames.close();
        self.captured.close();
        self.outputs.close();
        self.snapshots.close();
        self.sim.close();
        self.world_snapshots.close();
        self.user_input.close();
        self.updates.close();
    }

    /// Stops every thread (see the module docs) and returns what the run left.
    pub fn stop(mut self) -> RuntimeOutcome {
        self.signal_stop();
        let mut failed: Option<String> = None;
        let mut detached = Vec::new();
        let mut note = |name: &str, r: Result<bool, ()>, failed: &mut Option<String>| match r {
            Ok(true) => {}
            Ok(false) => {
                detached.push(name.to_string());
                failed.get_or_insert_with(|| name.to_string());
            }
            Err(()) => {
                failed.get_or_insert_with(|| name.to_string());
            }
        };
        let control = self.threads.control.take().map(|h| join_within(h, STOP_JOIN_SECS));
        let (trial, moving, link_never_up) = match control {
            Some(Ok(Some((stage, backend)))) => {
                let never = backend.link_ref().stats().packets_received == 0;
                note("dorsal-control", Ok(true), &mut failed);
                (stage.trial(), stage.moving_while_link_down(), never)
            }
            Some(Ok(None)) => {
                note("dorsal-control", Ok(false), &mut failed);
                (TrialSummary::default(), 0, false)
            }
            Some(Err(())) | None => {
                note("dorsal-control", Err(()), &mut failed);
                (TrialSummary::default(), 0, false)
            }
        };
        for (name, h) in
            [("dorsal-world", self.threads.world.take()), ("dorsal-camera", self.threads.camera.take())]
        {
            if let Some(h) = h {
                note(name, join_within(h, STOP_JOIN_SECS).map(|r| r.is_some()), &mut failed);
            }
        }
        if let Some(h) = self.threads.perception.take() {
            note("dorsal-perception", join_within(h, STOP_JOIN_SECS).map(|r| r.is_some()), &mut failed);
        }
        let recording = self.session.take().map(|s| s.finish(&trial));
        let user = lock(&self.user);
        let recorder = lock(&self.recorder)
            .take()
            .unwrap_or_else(|| TrialRecorder::new(self.started_at, Default::default()));
        RuntimeOutcome {
            events: self.events.events(),
            trial,
            user_failure: user.failure.clone(),
            moving_while_link_down: moving,
            link_never_up,
            failed_thread: failed,
            detached,
            recording,
            recorder,
        }
    }
}

impl Drop for RuntimeHandle {
    fn drop(&mut self) {
        // `stop` took the handles; otherwise the threads see the flag and end by themselves.
        self.signal_stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dorsal_core::time::MonotonicClock;
    use dorsal_drivers::sim::{SceneId, build_scene};

    #[test]
    fn the_runtime_runs_in_real_time_takes_updates_and_stops_promptly() {
        let params = TrialParams::default();
        let scene = build_scene(SceneId::Phase1(3)).expect("scene");
        let path_pose = {
            let w = World::new(scene.clone(), 1, params.world, 0, 0.0).expect("world");
            w.path().pose_at(1.0, 0.0).world_from_socket
        };
        let backend = HandBackend::in_process(params.hand, params.emg, 0).expect("hand");
        let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
        let handle = Runtime::start(RuntimeConfig {
            scene,
            place: 1,
            seed: 0,
            params,
            backend,
            clock: Arc::clone(&clock),
            user: UserSource::External,
            recording: None,
        })
        .expect("starts");
        handle.set_user_input(UserInput {
            timestamp: clock.now(),
            world_from_socket: path_pose,
            activation: EmgActivation::REST,
        });
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut decided = None;
        while Instant::now() < deadline {
            let snap = handle.latest();
            if let Some(p) = snap.perception.as_ref().filter(|p| p.reference.is_some()) {
                decided = Some(Arc::clone(p));
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let out = decided.expect("perception decided on the can within 20 s");
        // The control and world threads publish their snapshots on their own ticks, which a
        // loaded machine may hold back behind the perception that used the frame: wait for them
        // (a fixed order between the threads is not part of the contract).
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut snap = handle.latest();
        while Instant::now() < deadline
            && !(snap.control.as_ref().is_some_and(|c| c.link_up) && snap.world.as_ref().is_some_and(|w| w.frames > 0))
        {
            std::thread::sleep(Duration::from_millis(10));
            snap = handle.latest();
        }
        let control = snap.control.expect("control ticks");
        assert!(control.link_up);
        assert!(snap.world.is_some_and(|w| w.frames > 0), "the world counts the rendered frames within 20 s");
        assert!(out.produced_at >= out.frame_timestamp);
        assert!(handle.update_params(ParamUpdate::ResetFilters));
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline && handle.latest().perception.is_none_or(|p| p.params_generation == 0)
        {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(
            handle.latest().perception.is_some_and(|p| p.params_generation == 1),
            "the update took effect"
        );
        let t = Instant::now();
        let outcome = handle.stop();
        assert!(t.elapsed() < Duration::from_secs_f64(STOP_JOIN_SECS), "stopped in {:?}", t.elapsed());
        assert_eq!(outcome.failed_thread, None);
        assert!(outcome.detached.is_empty());
        assert!(!outcome.link_never_up);
        assert!(outcome.events.iter().any(|e| e.kind == "link_up"));
    }
}
