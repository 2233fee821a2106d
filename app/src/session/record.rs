//! Headless recording: a simulated session on the real-time runtime
//! ([`crate::runtime::Runtime`], the scripted user approaching and grasping), recorded to MCAP
//! ([`record_sim`]); and a RealSense recording run through the perception stage and recorded
//! the same way ([`record_depth_file`]), so that it can be replayed and inspected like a
//! simulated one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use dorsal_core::depth::DepthFrame;
use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::time::{Clock, ManualClock, MonotonicClock};
use dorsal_drivers::recording::{SessionInfo, SessionReader, WriterParams, WriterStats};
use dorsal_drivers::sim::{SceneId, build_scene};

use super::source::DepthSource;
use crate::runtime::hand_backend::HandBackend;
use crate::runtime::messages::{CameraFrame, EventLog};
use crate::runtime::perception_thread::{PerceptionParams, PerceptionStage};
use crate::runtime::recording::{RecordingSink, SessionRecorder, info_keys};
use crate::runtime::trial::TrialParams;
use crate::runtime::world::World;
use crate::runtime::{Runtime, RuntimeConfig, UserInput, UserSource};
use dorsal_drivers::emg::EmgActivation;

/// How often [`record_sim`] reports progress, seconds.
pub const PROGRESS_INTERVAL_SECS: f64 = 0.5;
/// [`record_depth_file`] waits while the writer's queue is fuller than this fraction, so a file
/// processed faster than real time loses nothing.
pub const QUEUE_HIGH_WATER: f64 = 0.5;
/// How long [`record_depth_file`] sleeps while the queue drains.
const DRAIN_POLL: Duration = Duration::from_millis(2);

/// Who moves the hand in [`record_sim`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SimUser {
    /// The trial's scripted user: approach, pre-shape, takeover, grasp, carry, release.
    #[default]
    Scripted,
    /// The hand held still at grasping distance, the camera on the target, the muscles at
    /// rest: the controller pre-shapes and holds; the camera sees the object and the table for
    /// the whole session (the load of a long recording at full rate).
    HoldAtTarget,
}

/// What [`record_sim`] records.
#[derive(Clone, Debug)]
pub struct SimRecordOptions {
    /// The scene.
    pub scene: SceneId,
    /// The target place.
    pub place: u8,
    /// Seed of every noise source.
    pub seed: u64,
    /// How long to record, seconds of real time.
    pub seconds: f64,
    /// The output file.
    pub out: PathBuf,
    /// The trial's parameters.
    pub params: TrialParams,
    /// Who moves the hand.
    pub user: SimUser,
    /// The writer's parameters.
    pub writer: WriterParams,
    /// About the session (the runtime adds scene, place, seed and the expected grasp).
    pub info: SessionInfo,
}

/// Progress of a recording.
#[derive(Clone, Debug)]
pub struct RecordProgress {
    /// Seconds recorded.
    pub elapsed_secs: f64,
    /// Seconds to record.
    pub total_secs: f64,
    /// The writer's counters.
    pub stats: WriterStats,
}

/// What a recording made.
#[derive(Clone, Debug)]
pub struct RecordSummary {
    /// The file.
    pub path: PathBuf,
    /// Seconds recorded (log time of the first to the last message).
    pub seconds: f64,
    /// The writer's counters at the end.
    pub stats: WriterStats,
    /// Messages per topic in the file.
    pub counts: BTreeMap<String, u64>,
    /// File size, bytes.
    pub file_bytes: u64,
    /// File size per minute of session, megabytes (10^6 bytes).
    pub mb_per_minute: f64,
    /// Why the scripted user gave up, or the phase it was left in.
    pub user_state: Option<String>,
}

impl RecordSummary {
    /// Reads the counters of the finished file.
    fn of_file(path: &Path, stats: WriterStats, user_state: Option<String>) -> Result<Self> {
        let r = SessionReader::open(path).with_context(|| format!("reading back {}", path.display()))?;
        let seconds = r.time_range().map_or(0.0, |(a, b)| b.secs_since(a));
        let file_bytes = r.file_len();
        let mb_per_minute = if seconds > 0.0 { file_bytes as f64 / 1e6 / (seconds / 60.0) } else { 0.0 };
        Ok(Self {
            path: path.to_path_buf(),
            seconds,
            stats,
            counts: r.message_counts().clone(),
            file_bytes,
            mb_per_minute,
            user_state,
        })
    }

    /// Messages lost: to a full queue, after the writer stopped, or unencodable.
    pub fn lost(&self) -> u64 {
        self.stats.dropped_full + self.stats.dropped_closed + self.stats.encode_errors + self.stats.write_errors
    }
}

/// Records a simulated session in real time (see the module docs). `progress` is called about
/// every [`PROGRESS_INTERVAL_SECS`].
pub fn record_sim(opts: &SimRecordOptions, mut progress: impl FnMut(&RecordProgress)) -> Result<RecordSummary> {
    if !(opts.seconds.is_finite() && opts.seconds > 0.0) {
        bail!("--seconds must be a positive number of seconds, got {}", opts.seconds);
    }
    opts.params.validate().map_err(|e| anyhow::anyhow!("trial parameters: {e}"))?;
    let scene = build_scene(opts.scene).map_err(|e| anyhow::anyhow!("scene {}: {e}", opts.scene))?;
    let backend = HandBackend::in_process(opts.params.hand, opts.params.emg, opts.seed)
        .map_err(|e| anyhow::anyhow!("simulated hand: {e}"))?;
    let clock: Arc<dyn Clock> = Arc::new(MonotonicClock::new());
    let hold = match opts.user {
        SimUser::Scripted => None,
        SimUser::HoldAtTarget => {
            let w = World::new(scene.clone(), opts.place, opts.params.world, 0, opts.params.hand.initial_wrist_rad)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            Some(w.path().pose_at(1.0, opts.params.hand.initial_wrist_rad).world_from_socket)
        }
    };
    let sink = RecordingSink::File { path: opts.out.clone(), info: opts.info.clone(), writer: opts.writer.clone() };
    let handle = Runtime::start(RuntimeConfig {
        scene,
        place: opts.place,
        seed: opts.seed,
        params: opts.params.clone(),
        backend,
        clock: Arc::clone(&clock),
        user: if hold.is_some() { UserSource::External } else { UserSource::Scripted },
        recording: Some(sink),
    })
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let start = Instant::now();
    let total = Duration::from_secs_f64(opts.seconds);
    let tick = Duration::from_secs_f64(PROGRESS_INTERVAL_SECS);
    while start.elapsed() < total {
        if let Some(pose) = hold {
            handle.set_user_input(UserInput {
                timestamp: clock.now(),
                world_from_socket: pose,
                activation: EmgActivation::REST,
            });
        }
        std::thread::sleep(tick.min(total.saturating_sub(start.elapsed())));
        if let Some(r) = handle.recording() {
            progress(&RecordProgress {
                elapsed_secs: start.elapsed().as_secs_f64().min(opts.seconds),
                total_secs: opts.seconds,
                stats: r.stats(),
            });
        }
        if let Some(t) = handle.failed_thread() {
            bail!("the {t} thread stopped while recording");
        }
    }
    let outcome = handle.stop();
    let rec = outcome.recording.context("the runtime did not record")?;
    if let Some(e) = rec.error {
        bail!("{}: finishing the recording failed: {e}", opts.out.display());
    }
    RecordSummary::of_file(&opts.out, rec.stats, outcome.user_failure)
}

/// Runs every frame of a RealSense recording (or another Dorsal session) through the
/// perception stage with `params` and records frames, perception results and decisions to
/// `out`, in lockstep (as fast as the pipeline goes; the writer is waited for, so nothing is
/// lost). The frames' own timestamps are kept; `wrist_rad` is the wrist angle perception is
/// told (a recording from a camera held by hand has none: 90 deg pronation, camera frame =
/// socket frame, is the default of `dorsal fit`).
pub fn record_depth_file(
    input: &Path,
    out: &Path,
    params: &PerceptionParams,
    wrist_rad: f32,
    max_frames: Option<usize>,
    progress: impl FnMut(usize, usize),
) -> Result<RecordSummary> {
    let source = DepthSource::open(input)?;
    let total = max_frames.map_or(source.frame_count(), |m| m.min(source.frame_count()));
    let mut info = SessionInfo { description: format!("depth frames of {}", input.display()), ..SessionInfo::default() };
    info.extra.insert("source".into(), input.display().to_string());
    record_frames(source.frames().take(total), total, out, info, params, wrist_rad, progress)
}

/// Records depth frames from any source through the perception stage (see
/// [`record_depth_file`]); `total` is for progress only.
pub fn record_frames(
    frames: impl Iterator<Item = Result<DepthFrame>>,
    total: usize,
    out: &Path,
    info: SessionInfo,
    params: &PerceptionParams,
    wrist_rad: f32,
    mut progress: impl FnMut(usize, usize),
) -> Result<RecordSummary> {
    let mut frames = frames.peekable();
    let first = match frames.peek() {
        Some(Ok(f)) => f.timestamp,
        _ => Default::default(),
    };
    let manual = Arc::new(ManualClock::new(first));
    let clock: Arc<dyn Clock> = Arc::clone(&manual) as Arc<dyn Clock>;
    let sink = RecordingSink::File { path: out.to_path_buf(), info, writer: WriterParams::default() };
    let extra = [(info_keys::SEED, params.pipeline.seed.to_string())];
    let events = EventLog::new(1);
    let recorder = SessionRecorder::start(sink, &extra, Arc::clone(&clock), params, &TrialParams::default(), events)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut stage = PerceptionStage::new(params.clone());
    let range = WristRange::default();
    let pose = socket_from_camera(wrist_rad, &range, &CameraMount::default());
    for (i, frame) in frames.enumerate() {
        let depth = frame?;
        manual.set(depth.timestamp);
        let frame = CameraFrame { depth, wrist_rad, socket_from_camera: pose, truth: None };
        wait_for_queue(&recorder);
        recorder.frame(&frame);
        let out = stage.process(&frame, manual.as_ref());
        wait_for_queue(&recorder);
        recorder.perceived(&out);
        progress(i + 1, total);
    }
    let rec = recorder.finish(&Default::default());
    if let Some(e) = rec.error {
        bail!("{}: finishing the recording failed: {e}", out.display());
    }
    RecordSummary::of_file(out, rec.stats, None)
}

/// Records `seconds` of the live RealSense camera ([`dorsal_drivers::realsense::live`]) through
/// the perception stage (see [`record_frames`]); frames the pipeline is too slow for are
/// dropped by the camera's own queue, as live.
#[cfg(feature = "realsense")]
pub fn record_live_realsense(
    out: &Path,
    params: &PerceptionParams,
    seconds: f64,
    wrist_rad: f32,
    progress: impl FnMut(usize, usize),
) -> Result<RecordSummary> {
    use dorsal_drivers::realsense::live::{LiveCamera, LiveParams};
    if !(seconds.is_finite() && seconds > 0.0) {
        bail!("--seconds must be a positive number of seconds, got {seconds}");
    }
    let mut camera = LiveCamera::open(LiveParams::default()).context("opening the RealSense camera")?;
    let info = SessionInfo {
        description: format!("live RealSense {}", camera.camera().name),
        ..SessionInfo::default()
    };
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let frames = std::iter::from_fn(move || {
        (Instant::now() < deadline).then(|| camera.next_frame().map_err(anyhow::Error::from))
    });
    let nominal = (seconds * f64::from(LiveParams::default().fps_hz)).round() as usize;
    record_frames(frames, nominal, out, info, params, wrist_rad, progress)
}

fn wait_for_queue(r: &SessionRecorder) {
    loop {
        let s = r.stats();
        if (s.queue_depth as f64) <= QUEUE_HIGH_WATER * s.queue_capacity as f64 || s.failure.is_some() {
            return;
        }
        std::thread::sleep(DRAIN_POLL);
    }
}
