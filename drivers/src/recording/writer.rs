//! The session writer: a dedicated thread that owns the MCAP file, fed by a bounded queue.
//!
//! Loops call [`SessionLogger::try_log`] (or a typed `log_*` helper). It never blocks: when the
//! queue is full the message is counted in [`WriterStats::dropped_full`] and the call returns
//! [`LogOutcome::DroppedFull`]; nothing is dropped silently.
//!
//! The file is MCAP with zstd-compressed chunks, message indexes after each chunk, and the
//! summary (schemas, channels, chunk indexes, statistics, metadata index) at the end. A chunk is
//! closed, and the file flushed to the OS, when it holds [`WriterParams::chunk_target_bytes`]
//! of uncompressed messages, when its messages span [`WriterParams::chunk_max_log_span_ns`] of
//! log time, or when it has been open for [`WriterParams::chunk_max_wall`] of wall time
//! (checked at least every [`WriterParams::idle_poll`]). A process killed at any moment
//! therefore leaves a file whose complete chunks hold everything but the last half second or
//! so; [`super::SessionReader`] recovers them. (A kill leaves the OS's page cache intact; a power
//! cut can lose what the OS had not yet written to the disk.)
//!
//! Channel and schema ids are fixed ([`Channel::id`]) and no wall-clock value is written, so
//! the same messages give the same file byte for byte when `chunk_max_wall` is `None`; with the
//! wall-time bound on, chunk boundaries (not the messages) depend on timing.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::Serialize;

use dorsal_core::camera::Intrinsics;
use dorsal_core::control::mode::ModeEvent;
use dorsal_core::depth::DepthFrame;
use dorsal_core::hand::{HandState, VelocityCommand};
use dorsal_core::time::Timestamp;

use super::channels::{self, Bookmark, CameraInfoRecord, Channel, DecisionRecord, EmgRecord, ParamChange};
use super::channels::{DepthFilter, PerceptionRecord, TrialEvent};
use super::foxglove::{self, SceneMarkers, SegmentedCloud, TransformRecord};
use super::{Record, RecordingError, SESSION_METADATA_NAME, SessionInfo};

/// How the writer queues, chunks and compresses.
#[derive(Clone, Debug, PartialEq)]
pub struct WriterParams {
    /// Queue length, messages. Default 1024: Dorsal's nominal traffic is about 570 messages/s
    /// (90 depth frames, 100 each of hand state, EMG, commands and transforms, plus perception
    /// and decisions at up to 16 Hz), so the queue rides out a 1.8 s stall of the disk.
    pub queue_capacity: usize,
    /// Close a chunk once it holds this many bytes of (uncompressed) messages. Default 4 MiB:
    /// about 20 raw 424 x 240 depth frames (0.23 s at 90 fps). Measured on the 2-core machine
    /// (`docs/recording-format.md`), 1, 4 and 16 MiB chunks give the same file size within
    /// 0.1 %; 4 MiB keeps the summary small (about 4.4 chunk index entries per second) and the
    /// writes to the OS large, and closes well within the 0.5 s loss bound.
    pub chunk_target_bytes: u64,
    /// Close a chunk once its messages span this much log time, ns. Default 0.5 s: a cut-off
    /// file loses at most about half a second of messages (the target is at most one second).
    pub chunk_max_log_span_ns: u64,
    /// Close a chunk once it has been open this long in wall time (also when no message comes):
    /// Default 0.5 s, for the same reason. `None` leaves chunking to size and log time only,
    /// which makes the file a pure function of the messages (used by the determinism test).
    pub chunk_max_wall: Option<Duration>,
    /// How often the idle writer thread wakes to check the wall-time bound. Default 100 ms
    /// (a fifth of `chunk_max_wall`).
    pub idle_poll: Duration,
    /// zstd level, 1-22. Default 1: measured on the 2-core machine, level 3 makes the file
    /// 2.6 % larger with the delta filter and costs 2.4 times the writer's CPU; level 6 makes it
    /// 4 % smaller for 4.5 times the CPU (0.40 s per second of session, too much beside the
    /// perception loop on two cores).
    pub zstd_level: u32,
    /// zstd worker threads (0 = compress on the writer thread). Default 0: with 2 workers the
    /// writer thread's own CPU drops from 0.09 to 0.03 s per second of session, but the work
    /// moves to two more threads that compete with the loops on a 2-core machine, and one
    /// thread already writes the full stream 4-6 times faster than real time.
    pub zstd_threads: u32,
    /// Log-time interval between `foxglove.RawImage` depth images (and their
    /// `CameraCalibration`), ns, on a fixed grid. Default 100 ms = 10 Hz: enough to look at;
    /// measured, it adds 37 MB per minute (17 %) to the file, where an image per frame would add
    /// 337 MB per minute and triple the writer's CPU (base64 JSON of raw counts compresses
    /// badly). `None` writes no Foxglove depth images. `/dorsal/depth/z16` always has every frame.
    pub foxglove_image_interval_ns: Option<u64>,
    /// Pixel layout of `/dorsal/depth/z16`. Default [`DepthFilter::DeltaPlanes`]: lossless;
    /// measured on the 2-core machine it makes the depth stream 18 % smaller after zstd
    /// (223.5 against 274.1 MB per minute) at the same CPU.
    pub depth_filter: DepthFilter,
    /// Write `foxglove.PointCloud` messages (`/perception/cloud`). Default true. A cloud is the
    /// voxelised scene as base64 JSON (20 bytes per voxel, several thousand voxels near an
    /// object), so at the perception rate it can outweigh the depth stream; small sample
    /// sessions switch it off (Dorsal's replay does not need it).
    pub foxglove_clouds: bool,
    /// Wait for room when the queue is full instead of dropping the message. Default false:
    /// the real-time loops never wait on the disk. Runs without a deadline (a lockstep trial
    /// of the virtual experiment, which produces a session many times faster than real time)
    /// set it, so that nothing they produce is lost; the caller then runs at the writer's pace.
    pub wait_when_full: bool,
}

impl Default for WriterParams {
    fn default() -> Self {
        Self {
            queue_capacity: 1024,
            chunk_target_bytes: 4 * 1024 * 1024,
            chunk_max_log_span_ns: 500_000_000,
            chunk_max_wall: Some(Duration::from_millis(500)),
            idle_poll: Duration::from_millis(100),
            zstd_level: 1,
            zstd_threads: 0,
            foxglove_image_interval_ns: Some(100_000_000),
            depth_filter: DepthFilter::DeltaPlanes,
            foxglove_clouds: true,
            wait_when_full: false,
        }
    }
}

impl WriterParams {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), RecordingError> {
        let bad = |field, problem: &str| Err(RecordingError::Params { field, problem: problem.into() });
        if self.queue_capacity == 0 {
            return bad("queue_capacity", "must be at least 1");
        }
        if self.chunk_target_bytes == 0 || self.chunk_target_bytes > MAX_CHUNK_TARGET_BYTES {
            return bad(
                "chunk_target_bytes",
                "must be in 1..=64 MiB (the reader refuses records over 256 MiB)",
            );
        }
        if self.chunk_max_log_span_ns == 0 {
            return bad("chunk_max_log_span_ns", "must be at least 1 ns");
        }
        if self.idle_poll.is_zero() {
            return bad("idle_poll", "must be longer than zero");
        }
        if !(1..=22).contains(&self.zstd_level) {
            return bad("zstd_level", "must be in 1..=22");
        }
        Ok(())
    }
}

/// Largest [`WriterParams::chunk_target_bytes`]: a chunk can exceed its target by one message,
/// and the reader refuses records over [`super::reader::MAX_RECORD_BYTES`].
pub const MAX_CHUNK_TARGET_BYTES: u64 = 64 * 1024 * 1024;

/// What happened to one message handed to [`SessionLogger::try_log`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogOutcome {
    /// In the queue; the writer thread will write it.
    Queued,
    /// The queue was full; counted in [`WriterStats::dropped_full`].
    DroppedFull,
    /// The writer has stopped; counted in [`WriterStats::dropped_closed`].
    Closed,
    /// Could not be encoded (serialisation failed or a non-JSON channel was given JSON);
    /// counted in [`WriterStats::encode_errors`].
    EncodeFailed,
}

/// Counters of a writer (or ring recorder), readable at any time from any thread.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WriterStats {
    /// Messages accepted into the queue.
    pub queued: u64,
    /// Messages written to the file (or, for a ring recorder, into the ring).
    pub written: u64,
    /// MCAP messages written (a depth frame makes up to four: raw, camera info, Foxglove image
    /// and calibration).
    pub mcap_messages: u64,
    /// Messages dropped because the queue was full.
    pub dropped_full: u64,
    /// Messages dropped because the writer had stopped.
    pub dropped_closed: u64,
    /// Messages rejected by the encoder.
    pub encode_errors: u64,
    /// Messages lost because the file could not be written (see `failure`).
    pub write_errors: u64,
    /// Bytes in the file so far (including what is buffered for the OS).
    pub bytes: u64,
    /// Chunks closed so far.
    pub chunks: u64,
    /// Messages in the queue now.
    pub queue_depth: usize,
    /// Most messages ever in the queue.
    pub max_queue_depth: usize,
    /// Queue length.
    pub queue_capacity: usize,
    /// The first write failure, if any (the writer then keeps draining and counting).
    pub failure: Option<String>,
}

#[derive(Debug, Default)]
pub(crate) struct Shared {
    queued: AtomicU64,
    pub(crate) written: AtomicU64,
    pub(crate) mcap_messages: AtomicU64,
    dropped_full: AtomicU64,
    pub(crate) dropped_closed: AtomicU64,
    encode_errors: AtomicU64,
    pub(crate) write_errors: AtomicU64,
    pub(crate) bytes: AtomicU64,
    pub(crate) chunks: AtomicU64,
    depth: AtomicUsize,
    max_depth: AtomicUsize,
    capacity: usize,
    wait_when_full: bool,
    failure: Mutex<Option<String>>,
}

impl Shared {
    pub(crate) fn new(params: &WriterParams) -> Self {
        Self { capacity: params.queue_capacity, wait_when_full: params.wait_when_full, ..Self::default() }
    }

    pub(crate) fn dequeued(&self) {
        self.depth.fetch_sub(1, Ordering::Relaxed);
    }

    pub(crate) fn fail(&self, e: &RecordingError) {
        let mut g = self.failure.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if g.is_none() {
            *g = Some(e.to_string());
        }
    }

    fn snapshot(&self) -> WriterStats {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        WriterStats {
            queued: l(&self.queued),
            written: l(&self.written),
            mcap_messages: l(&self.mcap_messages),
            dropped_full: l(&self.dropped_full),
            dropped_closed: l(&self.dropped_closed),
            encode_errors: l(&self.encode_errors),
            write_errors: l(&self.write_errors),
            bytes: l(&self.bytes),
            chunks: l(&self.chunks),
            // The counter runs ahead of the channel by the message the writer has just received
            // but not yet counted off (a few nanoseconds); the channel never holds more than
            // its capacity, so neither figure may show more.
            queue_depth: self.depth.load(Ordering::Relaxed).min(self.capacity),
            max_queue_depth: self.max_depth.load(Ordering::Relaxed).min(self.capacity),
            queue_capacity: self.capacity,
            failure: self.failure.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone(),
        }
    }
}

/// A command to a recorder thread.
#[derive(Debug)]
pub(crate) enum Cmd {
    /// Write (or keep) a message.
    Log(Record),
    /// Close the open chunk now and reply.
    Flush(SyncSender<Result<(), String>>),
    /// Ring recorder only: save the ring to a file and reply with the job's result channel.
    Save(PathBuf, SessionInfo, SyncSender<super::ring::SaveReply>),
    /// Ring recorder only: empty the ring.
    ClearRing,
    /// Finish and stop.
    Close,
}

/// The loops' side of a recorder: cheap to clone, `Send`, never blocks.
#[derive(Clone, Debug)]
pub struct SessionLogger {
    tx: SyncSender<Cmd>,
    shared: Arc<Shared>,
}

impl SessionLogger {
    pub(crate) fn new(tx: SyncSender<Cmd>, shared: Arc<Shared>) -> Self {
        Self { tx, shared }
    }

    pub(crate) fn send_control(&self, cmd: Cmd) -> Result<(), RecordingError> {
        self.tx.send(cmd).map_err(|_| RecordingError::Writer("the recorder thread has stopped".into()))
    }

    /// Queues a message without blocking (unless [`WriterParams::wait_when_full`]: then it
    /// waits for room). A full queue or a stopped writer is counted, never silent.
    pub fn try_log(&self, record: Record) -> LogOutcome {
        if let Record::Json { channel, .. } = &record
            && !channel.is_json()
        {
            self.shared.encode_errors.fetch_add(1, Ordering::Relaxed);
            return LogOutcome::EncodeFailed;
        }
        let depth = self.shared.depth.fetch_add(1, Ordering::Relaxed) + 1;
        let sent = if self.shared.wait_when_full {
            self.tx.send(Cmd::Log(record)).map_err(|e| TrySendError::Disconnected(e.0))
        } else {
            self.tx.try_send(Cmd::Log(record))
        };
        match sent {
            Ok(()) => {
                self.shared.queued.fetch_add(1, Ordering::Relaxed);
                self.shared.max_depth.fetch_max(depth, Ordering::Relaxed);
                LogOutcome::Queued
            }
            Err(TrySendError::Full(_)) => {
                self.shared.depth.fetch_sub(1, Ordering::Relaxed);
                self.shared.dropped_full.fetch_add(1, Ordering::Relaxed);
                LogOutcome::DroppedFull
            }
            Err(TrySendError::Disconnected(_)) => {
                self.shared.depth.fetch_sub(1, Ordering::Relaxed);
                self.shared.dropped_closed.fetch_add(1, Ordering::Relaxed);
                LogOutcome::Closed
            }
        }
    }

    /// Serialises `value` to JSON on this thread and queues it on `channel` with log time
    /// `timestamp`.
    pub fn write_json<T: Serialize + ?Sized>(
        &self,
        channel: Channel,
        timestamp: Timestamp,
        value: &T,
    ) -> LogOutcome {
        match serde_json::to_vec(value) {
            Ok(json) => self.try_log(Record::Json { channel, timestamp, json }),
            Err(_) => {
                self.shared.encode_errors.fetch_add(1, Ordering::Relaxed);
                LogOutcome::EncodeFailed
            }
        }
    }

    /// A depth frame (raw stream every frame; Foxglove image at its lower rate).
    pub fn log_depth(&self, frame: DepthFrame) -> LogOutcome {
        self.try_log(Record::Depth(frame))
    }

    /// A hand state on `/dorsal/hand/state`.
    pub fn log_hand_state(&self, state: &HandState) -> LogOutcome {
        self.write_json(Channel::HandState, state.timestamp, state)
    }

    /// EMG on `/dorsal/emg`.
    pub fn log_emg(&self, emg: &EmgRecord) -> LogOutcome {
        self.write_json(Channel::Emg, emg.timestamp, emg)
    }

    /// A command sent to the hand, on `/dorsal/hand/command`.
    pub fn log_command(&self, command: &VelocityCommand) -> LogOutcome {
        self.write_json(Channel::Command, command.timestamp, command)
    }

    /// A perception result on `/dorsal/perception/result`.
    pub fn log_perception(&self, result: &PerceptionRecord) -> LogOutcome {
        self.write_json(Channel::Perception, result.timestamp, result)
    }

    /// A decision before the filters (normally `GraspDecision`, with its tree path).
    pub fn log_decision_raw<T: Serialize>(&self, timestamp: Timestamp, decision: &T) -> LogOutcome {
        self.write_json(Channel::DecisionRaw, timestamp, &DecisionRecord { timestamp, decision })
    }

    /// A decision after the filters (normally `FilteredDecision`).
    pub fn log_decision_filtered<T: Serialize>(&self, timestamp: Timestamp, decision: &T) -> LogOutcome {
        self.write_json(Channel::DecisionFiltered, timestamp, &DecisionRecord { timestamp, decision })
    }

    /// A controller mode transition.
    pub fn log_mode_event(&self, event: &ModeEvent) -> LogOutcome {
        self.write_json(Channel::ControllerMode, event.timestamp, event)
    }

    /// A parameter change.
    pub fn log_param_change(&self, change: &ParamChange) -> LogOutcome {
        self.write_json(Channel::ParamChange, change.timestamp, change)
    }

    /// A trial event.
    pub fn log_trial_event(&self, event: &TrialEvent) -> LogOutcome {
        self.write_json(Channel::Trial, event.timestamp, event)
    }

    /// A bookmark with a note.
    pub fn log_bookmark(&self, timestamp: Timestamp, note: &str) -> LogOutcome {
        self.write_json(Channel::Bookmark, timestamp, &Bookmark { timestamp, note: note.to_string() })
    }

    /// A segmented cloud for Foxglove (`/perception/cloud`).
    pub fn log_cloud(&self, cloud: SegmentedCloud) -> LogOutcome {
        self.try_log(Record::Cloud(cloud))
    }

    /// Scene shapes for Foxglove (`/perception/scene`).
    pub fn log_scene(&self, scene: SceneMarkers) -> LogOutcome {
        self.try_log(Record::Scene(scene))
    }

    /// A transform for Foxglove (`/tf`), e.g. `world_from_socket` or `socket_from_camera`.
    pub fn log_transform(&self, transform: TransformRecord) -> LogOutcome {
        self.try_log(Record::Transform(transform))
    }

    /// The counters now.
    pub fn stats(&self) -> WriterStats {
        self.shared.snapshot()
    }
}

// ---------------------------------------------------------------------------------------------
// The file side.

/// Tracks the stream position (so `stream_position` costs nothing) and the file's end.
#[derive(Debug)]
struct Counting<W> {
    inner: W,
    pos: u64,
    end: Arc<AtomicU64>,
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.end.fetch_max(self.pos, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counting<W> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(to)?;
        Ok(self.pos)
    }

    fn stream_position(&mut self) -> std::io::Result<u64> {
        Ok(self.pos)
    }
}

#[derive(Debug, Clone, Copy)]
struct OpenChunk {
    since: Instant,
    first_log_ns: u64,
    bytes: u64,
}

/// Bytes of an MCAP message record besides its data: opcode 1, length 8, channel id 2,
/// sequence 4, log time 8, publish time 8.
const MESSAGE_RECORD_OVERHEAD: u64 = 31;

/// Writes records to one MCAP file. Used by the writer thread and by ring saves.
pub(crate) struct Sink {
    path: PathBuf,
    mcap: Option<mcap::Writer<Counting<BufWriter<File>>>>,
    end: Arc<AtomicU64>,
    params: WriterParams,
    sequence: [u32; Channel::ALL.len()],
    chunk: Option<OpenChunk>,
    chunks_closed: u64,
    camera: Option<(Intrinsics, u32)>,
    next_foxglove_image_ns: Option<u64>,
}

impl std::fmt::Debug for Sink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sink").field("path", &self.path).field("chunks_closed", &self.chunks_closed).finish()
    }
}

/// Buffer between the MCAP writer and the file, bytes. 1 MiB: a compressed depth chunk is a
/// few hundred kilobytes, so it goes to the OS in one or two system calls.
const FILE_BUFFER_BYTES: usize = 1 << 20;

impl Sink {
    /// Creates the file, writes the header, every schema and channel (fixed ids), and the
    /// session metadata, and flushes, so even a file cut off at once names its channels.
    pub(crate) fn create(
        path: &Path,
        info: &SessionInfo,
        params: &WriterParams,
    ) -> Result<Self, RecordingError> {
        params.validate()?;
        let file = File::create(path).map_err(|e| RecordingError::io(path, e))?;
        let end = Arc::new(AtomicU64::new(0));
        let out = Counting {
            inner: BufWriter::with_capacity(FILE_BUFFER_BYTES, file),
            pos: 0,
            end: Arc::clone(&end),
        };
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(format!("dorsal-drivers {}", env!("CARGO_PKG_VERSION")))
            .chunk_size(None)
            .compression_level(params.zstd_level)
            .compression_threads(params.zstd_threads);
        let mut mcap = options.create(out).map_err(|e| RecordingError::mcap(path, e))?;
        for c in Channel::ALL {
            let spec = c.spec();
            let schema_id = c.schema_id();
            if let Some(schema) = c.schema() {
                let data = serde_json::to_vec(&schema).map_err(|e| RecordingError::mcap(path, e))?;
                mcap.add_schema_with_id(schema_id, spec.schema_name, spec.schema_encoding, &data)
                    .map_err(|e| RecordingError::mcap(path, e))?;
            }
            let mut meta = BTreeMap::new();
            meta.insert("rate".to_string(), spec.rate.to_string());
            meta.insert("description".to_string(), spec.description.to_string());
            if c == Channel::DepthZ16 {
                meta.insert("layout".to_string(), z16_layout_note());
            }
            mcap.add_channel_with_id(c.id(), schema_id, spec.topic, spec.message_encoding, &meta)
                .map_err(|e| RecordingError::mcap(path, e))?;
        }
        mcap.write_metadata(&mcap::records::Metadata {
            name: SESSION_METADATA_NAME.to_string(),
            metadata: info.to_metadata(),
        })
        .map_err(|e| RecordingError::mcap(path, e))?;
        mcap.flush().map_err(|e| RecordingError::mcap(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            mcap: Some(mcap),
            end,
            params: params.clone(),
            sequence: [0; Channel::ALL.len()],
            chunk: None,
            chunks_closed: 1,
            camera: None,
            next_foxglove_image_ns: None,
        })
    }

    fn put(&mut self, channel: Channel, log_ns: u64, data: &[u8]) -> Result<(), RecordingError> {
        let seq = &mut self.sequence[channel.index()];
        *seq = seq.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel.id(),
            sequence: *seq,
            log_time: log_ns,
            publish_time: log_ns,
        };
        let Some(mcap) = self.mcap.as_mut() else {
            return Err(RecordingError::Writer(format!("{}: already finished", self.path.display())));
        };
        mcap.write_to_known_channel(&header, data).map_err(|e| RecordingError::mcap(&self.path, e))?;
        let chunk =
            self.chunk.get_or_insert(OpenChunk { since: Instant::now(), first_log_ns: log_ns, bytes: 0 });
        chunk.bytes += data.len() as u64 + MESSAGE_RECORD_OVERHEAD;
        Ok(())
    }

    /// Writes one record (one to four MCAP messages); returns how many MCAP messages.
    pub(crate) fn write(&mut self, record: &Record) -> Result<u64, RecordingError> {
        let log_ns = record.timestamp().as_ns();
        let mut n = 0;
        match record {
            Record::Depth(frame) => {
                let key = (frame.intrinsics, frame.depth_unit_m.to_bits());
                if self.camera != Some(key) {
                    self.camera = Some(key);
                    let info = CameraInfoRecord {
                        timestamp: frame.timestamp,
                        intrinsics: frame.intrinsics,
                        depth_unit_m: frame.depth_unit_m,
                    };
                    let json = serde_json::to_vec(&info).map_err(|e| RecordingError::mcap(&self.path, e))?;
                    self.put(Channel::CameraInfo, log_ns, &json)?;
                    n += 1;
                }
                self.put(
                    Channel::DepthZ16,
                    log_ns,
                    &channels::encode_depth_z16(frame, self.params.depth_filter),
                )?;
                n += 1;
                if let Some(interval) = self.params.foxglove_image_interval_ns {
                    // Images are due on a fixed grid of `interval` (so 10 Hz stays 10 Hz on
                    // average at 90 fps); a jump back in time, or falling a whole interval
                    // behind, restarts the grid at this frame.
                    let due = match self.next_foxglove_image_ns {
                        None => true,
                        Some(next) => log_ns >= next || log_ns < next.saturating_sub(interval),
                    };
                    if due {
                        let base = match self.next_foxglove_image_ns {
                            Some(next) if log_ns >= next && log_ns - next < interval => next,
                            _ => log_ns,
                        };
                        self.next_foxglove_image_ns = Some(base.saturating_add(interval));
                        self.put(Channel::FoxgloveDepthImage, log_ns, &foxglove::raw_image_json(frame))?;
                        let cal = foxglove::camera_calibration_json(frame.timestamp, &frame.intrinsics);
                        self.put(Channel::FoxgloveCalibration, log_ns, &cal)?;
                        n += 2;
                    }
                }
            }
            Record::Json { channel, json, .. } => {
                if !channel.is_json() {
                    return Ok(0);
                }
                self.put(*channel, log_ns, json)?;
                n += 1;
            }
            Record::Raw { channel, data, .. } => {
                self.put(*channel, log_ns, data)?;
                n += 1;
            }
            Record::Cloud(c) => {
                if self.params.foxglove_clouds {
                    self.put(Channel::FoxgloveCloud, log_ns, &foxglove::point_cloud_json(c))?;
                    n += 1;
                }
            }
            Record::Scene(s) => {
                self.put(Channel::FoxgloveScene, log_ns, &foxglove::scene_update_json(s))?;
                n += 1;
            }
            Record::Transform(t) => {
                self.put(Channel::FoxgloveTransform, log_ns, &foxglove::frame_transform_json(t))?;
                n += 1;
            }
        }
        if let Some(c) = self.chunk
            && (c.bytes >= self.params.chunk_target_bytes
                || log_ns.abs_diff(c.first_log_ns) >= self.params.chunk_max_log_span_ns)
        {
            self.close_chunk()?;
        }
        Ok(n)
    }

    /// Closes the open chunk (if any) and flushes the file to the OS.
    pub(crate) fn close_chunk(&mut self) -> Result<(), RecordingError> {
        if self.chunk.take().is_none() {
            return Ok(());
        }
        if let Some(mcap) = self.mcap.as_mut() {
            mcap.flush().map_err(|e| RecordingError::mcap(&self.path, e))?;
        }
        self.chunks_closed += 1;
        Ok(())
    }

    /// Closes the open chunk if it has been open longer than the wall-time bound.
    pub(crate) fn close_chunk_if_due(&mut self, now: Instant) -> Result<(), RecordingError> {
        match (self.chunk, self.params.chunk_max_wall) {
            (Some(c), Some(max)) if now.duration_since(c.since) >= max => self.close_chunk(),
            _ => Ok(()),
        }
    }

    /// Bytes in the file so far.
    pub(crate) fn bytes(&self) -> u64 {
        self.end.load(Ordering::Relaxed)
    }

    /// Chunks closed so far (the first holds the schemas and channels).
    pub(crate) fn chunks(&self) -> u64 {
        self.chunks_closed
    }

    /// Writes the last chunk, the summary and the footer, and syncs the file to disk.
    pub(crate) fn finish(mut self) -> Result<u64, RecordingError> {
        let Some(mut mcap) = self.mcap.take() else { return Ok(0) };
        if self.chunk.take().is_some() {
            self.chunks_closed += 1;
        }
        mcap.finish().map_err(|e| RecordingError::mcap(&self.path, e))?;
        let out = mcap.into_inner();
        let end = self.end.load(Ordering::Relaxed);
        let file = out.inner.into_inner().map_err(|e| RecordingError::io(&self.path, e.into_error()))?;
        file.sync_all().map_err(|e| RecordingError::io(&self.path, e))?;
        Ok(end)
    }
}

fn z16_layout_note() -> String {
    format!(
        "little-endian; {}-byte header: magic 'DZ16', version u16 = {}, header_len u16, width u32, height u32, \
         fx f32, fy f32, ppx f32, ppy f32 (px), depth_unit_m f32, filter u32, frame_index u64, \
         timestamp_ns u64; then 2*width*height bytes of counts (0 = no depth): filter 0 = u16 row-major, \
         filter 1 = left-neighbour deltas (row start: the pixel above) wrapping in u16, low-byte plane \
         then high-byte plane; see docs/recording-format.md",
        channels::Z16_HEADER_LEN,
        channels::Z16_VERSION
    )
}

// ---------------------------------------------------------------------------------------------
// The writer thread and its handle.

/// Starts session writers.
#[derive(Debug)]
pub struct SessionWriter;

impl SessionWriter {
    /// Creates `path` and starts the writer thread with the default [`WriterParams`].
    pub fn create(path: impl AsRef<Path>, info: SessionInfo) -> Result<SessionWriterHandle, RecordingError> {
        Self::create_with(path, info, WriterParams::default())
    }

    /// Creates `path` and starts the writer thread ("dorsal-recorder").
    pub fn create_with(
        path: impl AsRef<Path>,
        info: SessionInfo,
        params: WriterParams,
    ) -> Result<SessionWriterHandle, RecordingError> {
        let path = path.as_ref().to_path_buf();
        let sink = Sink::create(&path, &info, &params)?;
        let shared = Arc::new(Shared::new(&params));
        shared.bytes.store(sink.bytes(), Ordering::Relaxed);
        shared.chunks.store(sink.chunks(), Ordering::Relaxed);
        let (tx, rx) = std::sync::mpsc::sync_channel(params.queue_capacity);
        let thread_shared = Arc::clone(&shared);
        let poll = params.idle_poll;
        let thread = std::thread::Builder::new()
            .name("dorsal-recorder".into())
            .spawn(move || run_writer(sink, &rx, &thread_shared, poll))
            .map_err(|e| RecordingError::io(&path, e))?;
        Ok(SessionWriterHandle { logger: SessionLogger::new(tx, shared), thread: Some(thread), path })
    }
}

fn run_writer(
    mut sink: Sink,
    rx: &Receiver<Cmd>,
    shared: &Shared,
    poll: Duration,
) -> Result<(), RecordingError> {
    let mut failed = false;
    let record_failure = |e: RecordingError, failed: &mut bool| {
        shared.fail(&e);
        *failed = true;
    };
    loop {
        match rx.recv_timeout(poll) {
            Ok(Cmd::Log(record)) => {
                shared.dequeued();
                if failed {
                    shared.write_errors.fetch_add(1, Ordering::Relaxed);
                } else {
                    match sink.write(&record) {
                        Ok(n) => {
                            shared.written.fetch_add(1, Ordering::Relaxed);
                            shared.mcap_messages.fetch_add(n, Ordering::Relaxed);
                        }
                        Err(e) => {
                            shared.write_errors.fetch_add(1, Ordering::Relaxed);
                            record_failure(e, &mut failed);
                        }
                    }
                }
            }
            Ok(Cmd::Flush(reply)) => {
                let r = if failed {
                    Err("the file failed earlier".to_string())
                } else {
                    sink.close_chunk().map_err(|e| e.to_string())
                };
                if let Err(e) = &r
                    && !failed
                {
                    record_failure(RecordingError::Writer(e.clone()), &mut failed);
                }
                let _ = reply.send(r);
            }
            Ok(Cmd::Save(_, _, reply)) => {
                let _ = reply.send(Err("a session writer has no ring to save".to_string()));
            }
            Ok(Cmd::ClearRing) => {}
            Ok(Cmd::Close) | Err(RecvTimeoutError::Disconnected) => break,
            Err(RecvTimeoutError::Timeout) => {}
        }
        if !failed && let Err(e) = sink.close_chunk_if_due(Instant::now()) {
            record_failure(e, &mut failed);
        }
        shared.bytes.store(sink.bytes(), Ordering::Relaxed);
        shared.chunks.store(sink.chunks(), Ordering::Relaxed);
    }
    // Anything queued after the close is counted, not lost silently.
    while let Ok(cmd) = rx.try_recv() {
        if let Cmd::Log(_) = cmd {
            shared.dequeued();
            shared.dropped_closed.fetch_add(1, Ordering::Relaxed);
        }
    }
    if failed {
        // The summary cannot be trusted after a failed write; leave the file for recovery.
        return Err(RecordingError::Writer(shared.snapshot().failure.unwrap_or_default()));
    }
    let bytes = sink.finish()?;
    shared.bytes.store(bytes, Ordering::Relaxed);
    Ok(())
}

/// The owner's side of a session writer: logs like a [`SessionLogger`] (it dereferences to
/// one), flushes, and finishes the file. Dropping it finishes the file too (errors are then
/// only visible in [`WriterStats::failure`]).
#[derive(Debug)]
pub struct SessionWriterHandle {
    logger: SessionLogger,
    thread: Option<JoinHandle<Result<(), RecordingError>>>,
    path: PathBuf,
}

impl std::ops::Deref for SessionWriterHandle {
    type Target = SessionLogger;
    fn deref(&self) -> &SessionLogger {
        &self.logger
    }
}

impl SessionWriterHandle {
    /// A logger for another thread.
    pub fn logger(&self) -> SessionLogger {
        self.logger.clone()
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Waits until everything queued so far is written and the open chunk is closed and
    /// flushed to the OS. Blocks the caller (not for the loops).
    pub fn flush(&self) -> Result<(), RecordingError> {
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        self.logger.send_control(Cmd::Flush(tx))?;
        rx.recv()
            .map_err(|_| RecordingError::Writer("the recorder thread stopped during a flush".into()))?
            .map_err(RecordingError::Writer)
    }

    /// Writes everything queued, the summary and the footer; stops the thread; returns the
    /// final counters.
    pub fn finish(mut self) -> Result<WriterStats, RecordingError> {
        self.stop()?;
        Ok(self.logger.stats())
    }

    fn stop(&mut self) -> Result<(), RecordingError> {
        let Some(thread) = self.thread.take() else { return Ok(()) };
        // A send error means the thread already ended; join reports why.
        let _ = self.logger.send_control(Cmd::Close);
        thread.join().map_err(|_| RecordingError::Writer("the recorder thread panicked".into()))?
    }
}

impl Drop for SessionWriterHandle {
    fn drop(&mut self) {
        if let Err(e) = self.stop() {
            self.logger.shared.fail(&e);
        }
    }
}
