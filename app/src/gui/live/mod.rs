//! The real workbench: a [`Backend`] over the threaded loop of [`crate::runtime`] (simulated
//! D435, perception and decision, the controller at 100 Hz, the simulated Michelangelo or the
//! UDP bridge, EMG from the keys), issue 5.
//!
//! ## Threads
//! The GUI thread only reads the runtime's newest-wins slots ([`RuntimeHandle::latest`],
//! [`RuntimeHandle::latest_frame`]) and writes the user's input to another slot and parameter
//! changes to the bounded queue ([`RuntimeHandle::update_params`], applied at the next frame
//! boundary); it never waits for perception or control. Restarting the loop (another scene, the
//! hand link, controller parameters, a new EMG calibration) stops the old threads first
//! ([`RuntimeHandle::stop`], bounded).
//!
//! ## The virtual hand
//! The user moves the socket with the keys (W/S forward and back along the forearm, A/D left
//! and right, R/V up and down, I/K tilt, J/L turn, U/O roll the socket, H back to the approach
//! pose) or the drag values of the Experiment panel; E and F held are the wrist extensor and
//! flexor (takeover, opening and closing). "Run scripted approach" hands the hand to the
//! runtime's scripted user for the current target.

pub mod panels;
pub mod recording;
pub mod scene;
pub mod settings;
pub mod trials;

use std::collections::{BTreeSet, VecDeque};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::{Quat, Vec3};

use dorsal_core::Isometry3;
use dorsal_core::control::{EmgCalibration, EmgCalibrationParams, EmgSample};
use dorsal_core::time::{Clock, MonotonicClock, Timestamp};
use dorsal_drivers::emg::EmgActivation;
use dorsal_drivers::hand::UdpBridgeLink;
use dorsal_drivers::sim::{Scene, SceneId, SceneSummary, build_scene};

use super::app::{Backend, DepthImageRef, PanelId, Repaint};
use super::viewport::ViewportScene;
use crate::runtime::hand_backend::HandBackend;
use crate::runtime::perception_thread::ParamUpdate;
use crate::runtime::trial::{TrialParams, TrialSpec, seeded};
use crate::runtime::world::World;
use crate::runtime::{Runtime, RuntimeConfig, RuntimeHandle, Snapshot, UserInput, UserSource};

pub use scene::{SceneBuilder, SceneParams};
pub use settings::{HandKeyParams, LinkKind, LiveSettings, PointColoring, SETTINGS_KEY, UdpSettings};

/// Timing constants of the live backend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiveParams {
    /// GUI frame interval while the loop runs. Default 33 ms (30 Hz): smooth enough to watch
    /// the hand, and it leaves the two cores to perception and the 90 fps camera.
    pub repaint_interval: Duration,
    /// Length of the EMG plot, seconds. Default 10 s: a takeover and a grasp fit in it.
    pub emg_history_secs: f64,
    /// Window of the packet and perception rate estimates, seconds. Default 1 s.
    pub rate_window_secs: f64,
    /// Far end of the depth inset's colours, millimetres. Default 800 mm (the approach starts
    /// 600 mm from the target).
    pub inset_max_depth_mm: f32,
    /// Extra time a calibration recording runs past the protocol length, seconds. Default 0.2 s:
    /// the recording's span must reach 90 % of 3 s; the GUI samples the 100 Hz states at its
    /// own frame rate, so the margin covers one late frame on a loaded machine several times.
    pub calibration_margin_secs: f64,
}

impl Default for LiveParams {
    fn default() -> Self {
        Self {
            repaint_interval: Duration::from_millis(33),
            emg_history_secs: 10.0,
            rate_window_secs: 1.0,
            inset_max_depth_mm: 800.0,
            calibration_margin_secs: 0.2,
        }
    }
}

/// One of the three EMG calibration recordings (robin: 3 s rest, 3 s maximum contraction per
/// muscle).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CalibrationStep {
    /// Both muscles relaxed.
    Rest,
    /// Maximum flexion.
    Flexor,
    /// Maximum extension.
    Extensor,
}

impl CalibrationStep {
    /// All steps in protocol order.
    pub const ALL: [Self; 3] = [Self::Rest, Self::Flexor, Self::Extensor];

    /// Button text.
    pub fn label(self) -> &'static str {
        match self {
            Self::Rest => "Record rest (3 s)",
            Self::Flexor => "Record max flexion (3 s)",
            Self::Extensor => "Record max extension (3 s)",
        }
    }

    fn index(self) -> usize {
        match self {
            Self::Rest => 0,
            Self::Flexor => 1,
            Self::Extensor => 2,
        }
    }

    /// The simulated muscles during the recording (in simulation the GUI is the user).
    fn activation(self) -> EmgActivation {
        match self {
            Self::Rest => EmgActivation::REST,
            Self::Flexor => EmgActivation::new(1.0, 0.0),
            Self::Extensor => EmgActivation::new(0.0, 1.0),
        }
    }
}

/// The EMG calibration in progress.
#[derive(Debug, Default)]
pub struct Calibration {
    /// The recording running: step, start, samples so far.
    pub recording: Option<(CalibrationStep, Instant, Vec<EmgSample>)>,
    /// Finished recordings by step.
    pub recorded: [Option<Vec<EmgSample>>; 3],
    /// The calibration the running loop uses when it came from these recordings.
    pub applied: Option<EmgCalibration>,
    /// The last calibration error.
    pub error: Option<String>,
}

/// Rate of a growing counter over a sliding window.
#[derive(Debug, Default)]
pub struct RateMeter {
    samples: VecDeque<(Instant, u64)>,
}

impl RateMeter {
    /// Adds the counter's value now; returns the rate per second over `window_secs`.
    pub fn push(&mut self, now: Instant, count: u64, window_secs: f64) -> Option<f64> {
        if self.samples.back().is_none_or(|&(_, c)| c != count) || self.samples.len() < 2 {
            self.samples.push_back((now, count));
        }
        while self.samples.len() > 2
            && self.samples.front().is_some_and(|&(t, _)| now.duration_since(t).as_secs_f64() > window_secs)
        {
            self.samples.pop_front();
        }
        let (&(t0, c0), &(_, c1)) = (self.samples.front()?, self.samples.back()?);
        let span = now.duration_since(t0).as_secs_f64();
        (span > 0.0).then(|| c1.saturating_sub(c0) as f64 / span)
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.samples.clear();
    }
}

/// Depth quality of the newest frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DepthQuality {
    /// Fraction of the pixels the crop box covers in the image that have a depth.
    pub crop_valid_fraction: f32,
    /// Fraction of all pixels with a depth.
    pub frame_valid_fraction: f32,
    /// Distance of the target's aim point along the optical axis, metres (ground truth).
    pub target_depth_m: Option<f32>,
}

/// What the loop is running with.
#[derive(Clone, Debug)]
pub struct Running {
    /// Scene id.
    pub scene: SceneId,
    /// Target place.
    pub place: u8,
    /// Parameters the loop started with.
    pub params: TrialParams,
    /// The link.
    pub link: LinkKind,
    /// Who moves the hand.
    pub user: UserSource,
    /// Perception parameters last sent (with the run's RANSAC seed).
    pub perception_sent: crate::runtime::perception_thread::PerceptionParams,
    /// Parameter updates queued.
    pub updates_sent: u64,
    /// When it started.
    pub started: Instant,
}

/// The live backend (see the module docs).
pub struct LiveBackend {
    /// Timing constants.
    pub params: LiveParams,
    /// What the user set (persisted).
    pub settings: LiveSettings,
    pub(crate) ctx: Option<egui::Context>,
    pub(crate) clock: Arc<dyn Clock>,
    pub(crate) handle: Option<RuntimeHandle>,
    pub(crate) running: Option<Running>,
    pub(crate) scene_data: Option<Scene>,
    pub(crate) summaries: Vec<SceneSummary>,
    pub(crate) error: Option<String>,
    pub(crate) notice: Option<String>,
    pub(crate) builder: SceneBuilder,
    pub(crate) snapshot: Snapshot,
    pub(crate) pose: Isometry3,
    pub(crate) home_pose: Isometry3,
    held: BTreeSet<egui::Key>,
    last_update: Option<Instant>,
    pub(crate) stopped: bool,
    pub(crate) emg_trace: VecDeque<[f64; 3]>,
    last_emg_ns: Option<u64>,
    /// The EMG calibration recordings.
    pub calibration: Calibration,
    pub(crate) packet_rate: RateMeter,
    pub(crate) packet_rate_hz: Option<f64>,
    pub(crate) perception_rate: RateMeter,
    pub(crate) perception_rate_hz: Option<f64>,
    perception_count: u64,
    last_perception: Option<Timestamp>,
    pub(crate) depth_quality: Option<DepthQuality>,
    pub(crate) show_ground_truth: bool,
    view_request: Option<crate::gui::viewport::OrbitCamera>,
    /// The session file being recorded, if any (else the loop records into the ring).
    pub(crate) recording_file: Option<std::path::PathBuf>,
    /// A ring save being written.
    pub(crate) ring_save: Option<recording::RingSave>,
    /// The backend that takes over after this frame (an opened recording).
    pub(crate) replacement: Option<Box<dyn Backend>>,
    /// The trial runner's session, while one runs.
    pub(crate) trials: Option<trials::TrialRunner>,
}

impl std::fmt::Debug for LiveBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveBackend")
            .field("settings", &self.settings.scene)
            .field("running", &self.running.as_ref().map(|r| r.scene))
            .field("error", &self.error)
            .finish_non_exhaustive()
    }
}

/// Keys that move the virtual hand, with their axis: `(key, translation axis or rotation axis in
/// the socket frame, sign, is_rotation)`.
const MOVE_KEYS: [(egui::Key, Vec3, f32, bool); 12] = [
    (egui::Key::W, Vec3::Z, 1.0, false),
    (egui::Key::S, Vec3::Z, -1.0, false),
    (egui::Key::D, Vec3::X, 1.0, false),
    (egui::Key::A, Vec3::X, -1.0, false),
    (egui::Key::V, Vec3::Y, 1.0, false),
    (egui::Key::R, Vec3::Y, -1.0, false),
    (egui::Key::I, Vec3::X, 1.0, true),
    (egui::Key::K, Vec3::X, -1.0, true),
    (egui::Key::J, Vec3::Y, -1.0, true),
    (egui::Key::L, Vec3::Y, 1.0, true),
    (egui::Key::U, Vec3::Z, -1.0, true),
    (egui::Key::O, Vec3::Z, 1.0, true),
];

/// The key lines of the Help window.
pub const KEY_HELP: [&str; 9] = [
    "Ctrl + left drag in the 3D view: move the hand;  ctrl + right drag: turn it",
    "W / S: move the hand forward / back along the forearm",
    "A / D: left / right;  R / V: up / down",
    "I / K: tilt down / up;  J / L: turn left / right",
    "U / O: roll the socket",
    "H: back to the approach pose of the target",
    "Hold E: wrist extension (takeover, opens);  hold F: flexion (closes)",
    "E and F together: co-contraction (switches palmar / lateral / rotation)",
    "B: save the ring buffer's last seconds to a recording",
];

impl LiveBackend {
    /// A backend with `settings` (falls back to the defaults for a scene that does not parse);
    /// starts the loop. `ctx` (if any) is asked to repaint when the loop has news.
    pub fn new(ctx: Option<egui::Context>, settings: LiveSettings) -> Self {
        let summaries = dorsal_drivers::sim::describe_scenes().unwrap_or_default();
        let mut me = Self {
            params: LiveParams::default(),
            settings,
            ctx,
            clock: Arc::new(MonotonicClock::new()),
            handle: None,
            running: None,
            scene_data: None,
            summaries,
            error: None,
            notice: None,
            builder: SceneBuilder::default(),
            snapshot: Snapshot::default(),
            pose: Isometry3::IDENTITY,
            home_pose: Isometry3::IDENTITY,
            held: BTreeSet::new(),
            last_update: None,
            stopped: false,
            emg_trace: VecDeque::new(),
            last_emg_ns: None,
            calibration: Calibration::default(),
            packet_rate: RateMeter::default(),
            packet_rate_hz: None,
            perception_rate: RateMeter::default(),
            perception_rate_hz: None,
            perception_count: 0,
            last_perception: None,
            depth_quality: None,
            show_ground_truth: false,
            view_request: None,
            recording_file: None,
            ring_save: None,
            replacement: None,
            trials: None,
        };
        me.restart(true, UserSource::External);
        me
    }

    /// Like [`Self::new`], with an EMG calibration already applied (coming back from a
    /// recording keeps the calibration the user made).
    pub fn new_with_calibration(
        ctx: Option<egui::Context>,
        settings: LiveSettings,
        calibration: Option<EmgCalibration>,
    ) -> Self {
        let mut me = Self::new(ctx, settings);
        if calibration.is_some() {
            me.calibration.applied = calibration;
            me.restart(true, UserSource::External);
        }
        me
    }

    /// A backend with the settings saved in `storage` (or the defaults).
    pub fn from_storage(ctx: Option<egui::Context>, storage: Option<&dyn eframe::Storage>) -> Self {
        let settings = storage.and_then(|s| eframe::get_value::<LiveSettings>(s, SETTINGS_KEY)).unwrap_or_default();
        Self::new(ctx, settings)
    }

    /// The running loop, if it started.
    pub fn handle(&self) -> Option<&RuntimeHandle> {
        self.handle.as_ref()
    }

    /// What the loop runs with.
    pub fn running(&self) -> Option<&Running> {
        self.running.as_ref()
    }

    /// The newest snapshot the GUI read.
    pub fn snapshot(&self) -> &Snapshot {
        &self.snapshot
    }

    /// The last error (a loop that could not start, a file that could not be read).
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// The virtual hand's socket pose, world frame.
    pub fn pose(&self) -> Isometry3 {
        self.pose
    }

    /// True while the STOP input is set.
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// The current muscle activation from the keys or a calibration recording.
    pub fn activation(&self) -> EmgActivation {
        if let Some((step, _, _)) = &self.calibration.recording {
            return step.activation();
        }
        let a = self.settings.keys.key_activation;
        let level = |k: egui::Key| if self.held.contains(&k) { a } else { 0.0 };
        EmgActivation::new(level(egui::Key::F), level(egui::Key::E))
    }

    /// The scene summary of the selected scene.
    pub fn summary(&self, id: SceneId) -> Option<&SceneSummary> {
        self.summaries.iter().find(|s| s.id == id)
    }

    /// Stops the loop (bounded wait) and starts it again with the settings. `reset_pose` puts the
    /// hand at the end of the target's approach path.
    pub fn restart(&mut self, reset_pose: bool, user: UserSource) {
        if let Some(h) = self.handle.take() {
            let outcome = h.stop();
            if let Some(t) = outcome.failed_thread {
                self.notice = Some(format!("the previous loop's {t} thread did not stop cleanly"));
            }
        }
        self.running = None;
        self.builder.clear();
        self.snapshot = Snapshot::default();
        self.emg_trace.clear();
        self.last_emg_ns = None;
        self.packet_rate.clear();
        self.perception_rate.clear();
        self.packet_rate_hz = None;
        self.perception_rate_hz = None;
        self.depth_quality = None;
        match self.start(reset_pose, user) {
            Ok(()) => self.error = None,
            Err(e) => self.error = Some(e),
        }
        if let Some(ctx) = &self.ctx {
            ctx.request_repaint();
        }
    }

    fn start(&mut self, reset_pose: bool, user: UserSource) -> Result<(), String> {
        let id: SceneId = self.settings.scene.parse().map_err(|e| format!("scene: {e}"))?;
        let scene = build_scene(id).map_err(|e| e.to_string())?;
        if scene.target(self.settings.place).is_none() {
            self.settings.place = scene.default_target().map_or(1, |t| t.place);
        }
        let place = self.settings.place;
        let params = self.settings.params.clone();
        let seed = self.settings.seed;
        let wrist = params.hand.initial_wrist_rad;
        let world = World::new(scene.clone(), place, params.world, 0, wrist).map_err(|e| e.to_string())?;
        self.home_pose = world.path().pose_at(1.0, wrist).world_from_socket;
        if reset_pose || self.scene_data.as_ref().is_none_or(|s| s.id != Some(id)) {
            self.pose = self.home_pose;
            let camera = scene::framing_camera(&self.home_pose, world.aim_point_m());
            self.builder.set_home_camera(camera);
            self.view_request = Some(camera);
        }
        let backend = match self.settings.link {
            LinkKind::Simulated => {
                HandBackend::in_process(params.hand, params.emg, seed).map_err(|e| format!("simulated hand: {e}"))?
            }
            LinkKind::UdpBridge => {
                let config = self.settings.udp.config()?;
                let host = config.host;
                let link = UdpBridgeLink::connect(config, Arc::clone(&self.clock))
                    .map_err(|e| format!("UDP bridge: {e}"))?;
                let sim = (self.settings.udp.sim_port != 0).then(|| SocketAddr::new(host, self.settings.udp.sim_port));
                HandBackend::udp(link, sim).map_err(|e| format!("UDP bridge: {e}"))?
            }
        };
        let spec = TrialSpec { scene: id, place, seed, params: params.clone() };
        let (perception_sent, _) = seeded(&spec);
        let config =
            RuntimeConfig { scene: scene.clone(), place, seed, params: params.clone(), backend, clock: Arc::clone(&self.clock), user, recording: self.recording_sink() };
        let handle =
            Runtime::start_with_calibration(config, self.calibration.applied).map_err(|e| e.to_string())?;
        handle.set_emergency_stop(self.stopped);
        if user == UserSource::External {
            handle.set_user_input(UserInput {
                timestamp: self.clock.now(),
                world_from_socket: self.pose,
                activation: self.activation(),
            });
        }
        self.handle = Some(handle);
        self.scene_data = Some(scene);
        self.running = Some(Running {
            scene: id,
            place,
            params,
            link: self.settings.link,
            user,
            perception_sent,
            updates_sent: 0,
            started: Instant::now(),
        });
        Ok(())
    }

    /// Restarts the loop with the current settings, keeping the hand where it is and whoever
    /// moves it (the keyboard, or the scripted user).
    pub fn restart_in_place(&mut self) {
        let user = self.running.as_ref().map_or(UserSource::External, |r| r.user);
        self.restart(false, user);
    }

    /// Switches to another scene and place (restarts the loop, the hand goes to the new approach
    /// pose).
    pub fn select_scene(&mut self, scene: SceneId, place: u8) {
        self.settings.scene = scene.to_string();
        self.settings.place = place;
        self.restart(true, UserSource::External);
    }

    /// Sets or releases the STOP input.
    pub fn set_stopped(&mut self, on: bool) {
        self.stopped = on;
        if let Some(h) = &self.handle {
            h.set_emergency_stop(on);
        }
    }

    /// Sends the edited perception parameters if they differ from the ones last sent (keeping
    /// the run's RANSAC seed). Returns true when an update was queued.
    pub fn push_perception_params(&mut self) -> bool {
        let (Some(h), Some(r)) = (&self.handle, &mut self.running) else { return false };
        let mut p = self.settings.params.perception.clone();
        p.pipeline.seed = r.perception_sent.pipeline.seed;
        if p == r.perception_sent {
            return false;
        }
        if h.update_params(ParamUpdate::Perception(Box::new(p.clone()))) {
            r.perception_sent = p;
            r.updates_sent += 1;
            true
        } else {
            false
        }
    }

    /// True when parameters that need a restart (everything but perception) were edited.
    pub fn restart_pending(&self) -> bool {
        self.running.as_ref().is_some_and(|r| {
            let (a, b) = (&self.settings.params, &r.params);
            a.control != b.control || a.hand != b.hand || a.emg != b.emg || a.world != b.world
        })
    }

    /// Starts a calibration recording.
    pub fn start_calibration(&mut self, step: CalibrationStep) {
        self.calibration.recording = Some((step, Instant::now(), Vec::new()));
        self.calibration.error = None;
    }

    /// Computes the calibration from the three recordings and restarts the loop with it.
    pub fn apply_calibration(&mut self) {
        let [Some(rest), Some(flex), Some(ext)] = &self.calibration.recorded else {
            self.calibration.error = Some("record rest, flexion and extension first".into());
            return;
        };
        match EmgCalibration::from_recordings(rest, [flex, ext], &EmgCalibrationParams::default()) {
            Ok(c) => {
                self.calibration.applied = Some(c);
                self.calibration.error = None;
                self.restart(false, UserSource::External);
            }
            Err(e) => self.calibration.error = Some(e.to_string()),
        }
    }

    /// Runs the scripted user's approach of the current target (restarts the loop).
    pub fn run_scripted(&mut self) {
        self.restart(true, UserSource::Scripted);
    }

    /// Back to the keyboard at the hand's current pose (restarts the loop).
    pub fn end_scripted(&mut self) {
        if let Some(w) = self.snapshot.world {
            self.pose = w.world_from_socket;
        }
        self.restart(false, UserSource::External);
    }

    /// Loads settings from a JSON text and restarts the loop with them.
    pub fn load_settings_json(&mut self, text: &str) -> Result<(), String> {
        let s = LiveSettings::from_json(text)?;
        self.settings = s;
        self.restart(true, UserSource::External);
        self.error.clone().map_or(Ok(()), Err)
    }

    fn move_hand(&mut self, dt_secs: f32) {
        let keys = self.settings.keys;
        let mut translate = Vec3::ZERO;
        let mut rotate = Vec3::ZERO;
        for (key, axis, sign, is_rot) in MOVE_KEYS {
            if self.held.contains(&key) {
                if is_rot {
                    rotate += axis * sign;
                } else {
                    translate += axis * sign;
                }
            }
        }
        if translate == Vec3::ZERO && rotate == Vec3::ZERO {
            return;
        }
        let r = self.pose.rotation;
        let t = self.pose.translation_m + r * (translate * keys.translate_m_per_s * dt_secs);
        let angle = keys.turn_deg_per_s.to_radians() * dt_secs;
        let turn = rotate.try_normalize().map_or(Quat::IDENTITY, |a| Quat::from_axis_angle(a, angle * rotate.length()));
        self.pose = Isometry3::new((r * turn).normalize(), t);
    }

    fn record_calibration(&mut self) {
        let Some((step, started, samples)) = self.calibration.recording.as_mut() else { return };
        if let Some(h) = self.snapshot.control.and_then(|c| c.hand)
            && samples.last().is_none_or(|s| s.timestamp < h.timestamp)
        {
            samples.push(EmgSample { timestamp: h.timestamp, counts: [h.emg_counts[0], h.emg_counts[1]] });
        }
        let p = EmgCalibrationParams::default();
        let length = if *step == CalibrationStep::Rest { p.rest_secs } else { p.contraction_secs };
        if started.elapsed().as_secs_f64() >= length + self.params.calibration_margin_secs {
            let step = *step;
            let samples = std::mem::take(samples);
            self.calibration.recording = None;
            if samples.is_empty() {
                self.calibration.error = Some("no hand states arrived during the recording".into());
            } else {
                self.calibration.recorded[step.index()] = Some(samples);
            }
        }
    }

    fn read_loop(&mut self) {
        let Some(h) = &self.handle else { return };
        let now = Instant::now();
        if self.running.as_ref().is_some_and(|r| r.user == UserSource::External) {
            h.set_user_input(UserInput {
                timestamp: self.clock.now(),
                world_from_socket: self.pose,
                activation: self.activation(),
            });
        }
        self.snapshot = h.latest();
        let frame = h.latest_frame();
        if let Some(t) = h.failed_thread() {
            self.error = Some(format!("the loop's {t} thread ended"));
        }
        let window = self.params.rate_window_secs;
        if let Some(c) = self.snapshot.control {
            self.packet_rate_hz = self.packet_rate.push(now, c.link.packets_received, window);
            if let Some(e) = c.emg
                && self.last_emg_ns.is_none_or(|t| t < e.timestamp.as_ns())
            {
                self.last_emg_ns = Some(e.timestamp.as_ns());
                let started = h.started_at();
                let t = e.timestamp.secs_since(started);
                self.emg_trace.push_back([t, f64::from(e.values[0]), f64::from(e.values[1])]);
                while self.emg_trace.front().is_some_and(|s| t - s[0] > self.params.emg_history_secs) {
                    self.emg_trace.pop_front();
                }
            }
        }
        if let Some(p) = &self.snapshot.perception
            && self.last_perception != Some(p.produced_at)
        {
            self.last_perception = Some(p.produced_at);
            self.perception_count += 1;
        }
        self.perception_rate_hz = self.perception_rate.push(now, self.perception_count, window);
        let world_from_socket = self.snapshot.world.map_or(self.pose, |w| w.world_from_socket);
        let overlay = scene::OverlayInputs {
            world_from_socket,
            // Only what the hand model shows: a state that differs in its time or EMG alone
            // does not rebuild the overlay (and so does not redraw the 3D view).
            hand: self.snapshot.control.and_then(|c| c.hand).map(|mut h| {
                h.timestamp = Timestamp::default();
                h.emg_counts = [0; 8];
                h.main_drive_raw = 0;
                h
            }),
            crop: self.settings.params.perception.pipeline.segmentation.crop,
            table: self.scene_data.as_ref().and_then(|s| s.table),
        };
        let drawn = self.builder.frame().cloned();
        self.builder.update(frame, self.snapshot.perception.clone(), self.settings.coloring, overlay);
        let new_frame = match (self.builder.frame(), &drawn) {
            (Some(a), Some(b)) => !Arc::ptr_eq(a, b),
            (a, b) => a.is_some() != b.is_some(),
        };
        if new_frame {
            self.depth_quality = self.measure_depth_quality();
        }
    }

    fn measure_depth_quality(&self) -> Option<DepthQuality> {
        let f = self.builder.frame()?;
        let depth = &f.frame.depth;
        let intr = depth.intrinsics;
        let crop = self.settings.params.perception.pipeline.segmentation.crop;
        // The crop box's footprint in the image: its near face projected (the widest section
        // of a box in front of a pinhole camera).
        let near = crop.min_m.z.max(1e-3);
        let corners = [
            Vec3::new(crop.min_m.x, crop.min_m.y, near),
            Vec3::new(crop.max_m.x, crop.max_m.y, near),
        ];
        let (u0, v0) = intr.project(corners[0])?;
        let (u1, v1) = intr.project(corners[1])?;
        let clamp_u = |u: f32| u.clamp(0.0, intr.width_px as f32) as usize;
        let clamp_v = |v: f32| v.clamp(0.0, intr.height_px as f32) as usize;
        let (ua, ub) = (clamp_u(u0.min(u1)), clamp_u(u0.max(u1)));
        let (va, vb) = (clamp_v(v0.min(v1)), clamp_v(v0.max(v1)));
        let w = intr.width_px as usize;
        let (mut total, mut valid) = (0usize, 0usize);
        for v in va..vb {
            for u in ua..ub {
                total += 1;
                if depth.z16.get(v * w + u).is_some_and(|&z| z > 0) {
                    valid += 1;
                }
            }
        }
        let target_depth_m = self.scene_data.as_ref().and_then(|s| s.target(self.settings.place)).map(|t| {
            f.world_from_camera.inverse().transform_point(t.aim_point_m).z
        });
        Some(DepthQuality {
            crop_valid_fraction: if total > 0 { valid as f32 / total as f32 } else { 0.0 },
            frame_valid_fraction: depth.valid_fraction(),
            target_depth_m,
        })
    }
}

impl Drop for LiveBackend {
    fn drop(&mut self) {
        if let Some(h) = self.handle.take() {
            h.stop();
        }
    }
}

impl Backend for LiveBackend {
    fn update(&mut self, ctx: &egui::Context) -> Repaint {
        if self.ctx.is_none() {
            self.ctx = Some(ctx.clone());
        }
        // Keys released while a text field had the keyboard never reach `on_key`: forget the
        // held keys then, so that the hand does not keep moving and the muscles relax.
        if ctx.egui_wants_keyboard_input() {
            self.held.clear();
        }
        let now = Instant::now();
        let dt = self.last_update.map_or(0.0, |t| now.duration_since(t).as_secs_f32()).min(0.1);
        self.last_update = Some(now);
        self.move_hand(dt);
        self.record_calibration();
        self.read_loop();
        self.poll_ring_save();
        self.poll_trials();
        if self.handle.is_some() { Repaint::After(self.params.repaint_interval) } else { Repaint::OnInput }
    }

    fn scene(&self) -> &ViewportScene {
        self.builder.scene()
    }

    fn depth_image(&self) -> Option<DepthImageRef<'_>> {
        let f = self.builder.frame()?;
        let d = &f.frame.depth;
        Some(DepthImageRef {
            width_px: d.intrinsics.width_px as usize,
            height_px: d.intrinsics.height_px as usize,
            z16: &d.z16,
            max_depth_mm: self.params.inset_max_depth_mm,
        })
    }

    fn panels(&self) -> Vec<PanelId> {
        vec![
            PanelId::Source,
            PanelId::Perception,
            PanelId::Decision,
            PanelId::Hand,
            PanelId::Control,
            PanelId::Emg,
            PanelId::Experiment,
        ]
    }

    fn panel_ui(&mut self, ui: &mut egui::Ui, panel: PanelId) {
        match panel {
            PanelId::Source => panels::source::ui(ui, self),
            PanelId::Perception => panels::pipeline::ui(ui, self),
            PanelId::Decision => panels::decision::ui(ui, self),
            PanelId::Hand => panels::hand_link::ui(ui, self),
            PanelId::Control => panels::controller::ui(ui, self),
            PanelId::Emg => panels::emg::ui(ui, self),
            PanelId::Experiment => {
                panels::virtual_hand::ui(ui, self);
                trials::ui(ui, self);
            }
        }
    }

    fn stop(&mut self) {
        self.set_stopped(true);
    }

    /// Moves the virtual hand as dragged in the viewport (not while the scripted user has it).
    fn move_hand(&mut self, hand_move: crate::gui::viewport::HandMove) {
        let scripted = self.running.as_ref().is_some_and(|r| r.user == UserSource::Scripted);
        if !scripted {
            self.pose = hand_move.apply(&self.pose);
        }
    }

    fn on_key(&mut self, key: egui::Key, pressed: bool, _modifiers: egui::Modifiers) {
        if pressed {
            if key == egui::Key::H {
                self.pose = self.home_pose;
            }
            if key == egui::Key::B {
                self.save_ring();
            }
            self.held.insert(key);
        } else {
            self.held.remove(&key);
        }
    }

    fn status(&self) -> String {
        let mut s = match &self.running {
            Some(r) => {
                let tag = self
                    .summary(r.scene)
                    .and_then(|sum| sum.targets.iter().find(|t| t.place == r.place))
                    .map_or(String::new(), |t| format!(" {:02} {}", t.object_id, t.tag));
                format!("{} place {}{}", r.scene, r.place, tag)
            }
            None => "loop not running".to_owned(),
        };
        if let Some(c) = self.snapshot.control {
            s.push_str(&format!(" | {}", c.mode.name()));
            if !c.link.link_up {
                s.push_str(" | LINK LOST");
            }
        }
        if let Some(hz) = self.perception_rate_hz {
            s.push_str(&format!(" | perception {hz:.1} Hz"));
        }
        if self.stopped {
            s.push_str(" | STOPPED");
        }
        if let Some(e) = &self.error {
            s.push_str(&format!(" | error: {e}"));
        }
        s
    }

    fn file_menu_ui(&mut self, ui: &mut egui::Ui) {
        if ui.button("Save parameters…").clicked() {
            ui.close();
            let path = rfd::FileDialog::new().add_filter("JSON", &["json"]).set_file_name("dorsal.json").save_file();
            if let Some(path) = path {
                let written = self.settings.to_json().and_then(|j| {
                    std::fs::write(&path, j).map_err(|e| format!("cannot write {}: {e}", path.display()))
                });
                match written {
                    Ok(()) => self.notice = Some(format!("parameters saved to {}", path.display())),
                    Err(e) => self.error = Some(e),
                }
            }
        }
        if ui.button("Load parameters…").clicked() {
            ui.close();
            if let Some(path) = rfd::FileDialog::new().add_filter("JSON", &["json"]).pick_file() {
                let loaded = std::fs::read_to_string(&path)
                    .map_err(|e| format!("cannot read {}: {e}", path.display()))
                    .and_then(|t| self.load_settings_json(&t).map_err(|e| format!("{}: {e}", path.display())));
                match loaded {
                    Ok(()) => self.notice = Some(format!("parameters loaded from {}", path.display())),
                    Err(e) => self.error = Some(e),
                }
            }
        }
        ui.separator();
    }

    fn help_ui(&mut self, ui: &mut egui::Ui) {
        ui.strong("Virtual hand (simulation)");
        for line in KEY_HELP {
            ui.label(line);
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, SETTINGS_KEY, &self.settings);
    }

    fn take_view_request(&mut self) -> Option<crate::gui::viewport::OrbitCamera> {
        self.view_request.take()
    }

    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        Some(self)
    }

    fn take_replacement(&mut self) -> Option<Box<dyn Backend>> {
        self.replacement.take()
    }
}
