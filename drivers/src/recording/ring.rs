//! Ring-buffer recording: keep the last seconds of messages in memory, bounded by log time and
//! by bytes, and save them to an MCAP file on request (the GUI binds a key), so a failure is
//! caught without recording everything.
//!
//! [`RingBuffer`] is the data structure. [`RingRecorder::start`] runs one on a thread
//! ("dorsal-ring") behind the same non-blocking [`SessionLogger`] the session writer uses;
//! [`RingRecorderHandle::save`] snapshots the ring (shared pointers, no copy) and writes the
//! snapshot on its own thread ("dorsal-ring-save") while the ring keeps recording. The saved
//! file has the same format as a session recording.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use dorsal_core::time::Timestamp;

use super::writer::{Cmd, SessionLogger, Shared, Sink, WriterParams};
use super::{Record, RecordingError, SessionInfo};

/// Bounds of the ring.
#[derive(Clone, Debug, PartialEq)]
pub struct RingParams {
    /// Log time kept, seconds. Default 15 s: one whole trial, start to release (the paper's
    /// median TAT is 6.8-9.9 s with IQR about 2 s, paper 3.2), plus the approach before it.
    pub max_span_secs: f64,
    /// Memory kept, bytes (approximate, [`Record::approx_bytes`]). Default 320 MiB: 15 s of
    /// the full stream is about 280 MB (90 raw 424 x 240 depth frames per second, 18.3 MB/s,
    /// plus 1 % for everything else), with 15 % headroom; the oldest messages go first.
    pub max_bytes: usize,
}

impl Default for RingParams {
    fn default() -> Self {
        Self { max_span_secs: 15.0, max_bytes: 320 * 1024 * 1024 }
    }
}

impl RingParams {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), RecordingError> {
        if !(self.max_span_secs.is_finite() && self.max_span_secs > 0.0) {
            return Err(RecordingError::Params {
                field: "max_span_secs",
                problem: format!("{} must be a positive number of seconds", self.max_span_secs),
            });
        }
        if self.max_bytes == 0 {
            return Err(RecordingError::Params { field: "max_bytes", problem: "must be at least 1".into() });
        }
        Ok(())
    }

    fn span_ns(&self) -> u64 {
        (self.max_span_secs * 1e9).round() as u64
    }
}

/// The last `max_span_secs` of messages (by log time), at most `max_bytes`.
///
/// Messages are kept in arrival order. A message is evicted when it is older than the newest
/// log time minus the span, or when the byte bound needs room (oldest first). A message that
/// arrives already older than that is not kept (counted in [`RingBuffer::stale`]): one stray
/// timestamp cannot wipe the ring. When the caller starts a new time epoch (a replay restarts
/// at zero) it calls [`RingBuffer::clear`].
#[derive(Debug)]
pub struct RingBuffer {
    params: RingParams,
    entries: VecDeque<Arc<Record>>,
    bytes: usize,
    newest_ns: Option<u64>,
    evicted: u64,
    stale: u64,
}

impl RingBuffer {
    /// An empty ring.
    pub fn new(params: RingParams) -> Result<Self, RecordingError> {
        params.validate()?;
        Ok(Self { params, entries: VecDeque::new(), bytes: 0, newest_ns: None, evicted: 0, stale: 0 })
    }

    /// Adds a message and evicts what falls outside the bounds.
    pub fn push(&mut self, record: Record) {
        let t = record.timestamp().as_ns();
        let span = self.params.span_ns();
        if let Some(newest) = self.newest_ns
            && t < newest.saturating_sub(span)
        {
            self.stale += 1;
            return;
        }
        let newest = self.newest_ns.map_or(t, |n| n.max(t));
        self.newest_ns = Some(newest);
        self.bytes += record.approx_bytes();
        self.entries.push_back(Arc::new(record));
        let cutoff = newest.saturating_sub(span);
        while let Some(front) = self.entries.front() {
            let too_old = front.timestamp().as_ns() < cutoff;
            let too_big = self.bytes > self.params.max_bytes && self.entries.len() > 1;
            if !(too_old || too_big) {
                break;
            }
            if let Some(e) = self.entries.pop_front() {
                self.bytes = self.bytes.saturating_sub(e.approx_bytes());
                self.evicted += 1;
            }
        }
    }

    /// Messages held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Approximate bytes held.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// Messages evicted so far.
    pub fn evicted(&self) -> u64 {
        self.evicted
    }

    /// Messages not kept because they arrived older than the span.
    pub fn stale(&self) -> u64 {
        self.stale
    }

    /// Oldest and newest log time held.
    pub fn time_range(&self) -> Option<(Timestamp, Timestamp)> {
        let lo = self.entries.iter().map(|e| e.timestamp()).min()?;
        let hi = self.entries.iter().map(|e| e.timestamp()).max()?;
        Some((lo, hi))
    }

    /// The messages held, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &Record> + '_ {
        self.entries.iter().map(|e| e.as_ref())
    }

    /// A snapshot that shares the messages (no copy): exactly those within the span of the
    /// newest log time.
    pub fn snapshot(&self) -> Vec<Arc<Record>> {
        let cutoff = self.newest_ns.map_or(0, |n| n.saturating_sub(self.params.span_ns()));
        self.entries.iter().filter(|e| e.timestamp().as_ns() >= cutoff).cloned().collect()
    }

    /// Forgets everything (for a new time epoch).
    pub fn clear(&mut self) {
        self.evicted += self.entries.len() as u64;
        self.entries.clear();
        self.bytes = 0;
        self.newest_ns = None;
    }
}

/// What a ring save wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RingSaveReport {
    /// The file.
    pub path: PathBuf,
    /// Messages saved.
    pub records: usize,
    /// MCAP messages written (see [`super::WriterStats::mcap_messages`]).
    pub mcap_messages: u64,
    /// File size, bytes.
    pub bytes: u64,
    /// Log time of the oldest and newest message saved.
    pub time_range: Option<(Timestamp, Timestamp)>,
}

pub(crate) type SaveReply = Result<RingSaveReport, String>;

/// A save in progress.
#[derive(Debug)]
pub struct RingSaveJob {
    rx: Receiver<SaveReply>,
    done: Mutex<Option<SaveReply>>,
}

impl RingSaveJob {
    /// Waits for the save to finish.
    pub fn wait(self) -> Result<RingSaveReport, RecordingError> {
        let stored = self.done.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take();
        let reply = match stored {
            Some(r) => r,
            None => {
                self.rx.recv().map_err(|_| RecordingError::Writer("the ring save thread stopped".into()))?
            }
        };
        reply.map_err(RecordingError::Writer)
    }

    /// True once the save has finished (successfully or not); never blocks.
    pub fn is_done(&self) -> bool {
        let mut done = self.done.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if done.is_some() {
            return true;
        }
        match self.rx.try_recv() {
            Ok(r) => {
                *done = Some(r);
                true
            }
            Err(TryRecvError::Empty) => false,
            Err(TryRecvError::Disconnected) => {
                *done = Some(Err("the ring save thread stopped".into()));
                true
            }
        }
    }
}

/// Occupancy of a running ring, readable from any thread.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RingOccupancy {
    /// Messages held.
    pub messages: usize,
    /// Approximate bytes held.
    pub bytes: usize,
    /// Newest minus oldest log time held, ns.
    pub span_ns: u64,
    /// Messages evicted so far.
    pub evicted: u64,
    /// Messages not kept because they arrived older than the span.
    pub stale: u64,
}

#[derive(Debug, Default)]
struct RingShared {
    messages: AtomicUsize,
    bytes: AtomicUsize,
    span_ns: AtomicU64,
    evicted: AtomicU64,
    stale: AtomicU64,
}

impl RingShared {
    fn update(&self, ring: &RingBuffer) {
        self.messages.store(ring.len(), Ordering::Relaxed);
        self.bytes.store(ring.bytes(), Ordering::Relaxed);
        self.evicted.store(ring.evicted(), Ordering::Relaxed);
        self.stale.store(ring.stale(), Ordering::Relaxed);
        let span = ring.time_range().map_or(0, |(a, b)| b.as_ns() - a.as_ns());
        self.span_ns.store(span, Ordering::Relaxed);
    }
}

/// Starts ring recorders.
#[derive(Debug)]
pub struct RingRecorder;

impl RingRecorder {
    /// Starts the ring thread. `writer` sets the queue length and how saved files are chunked
    /// and compressed.
    pub fn start(
        info: SessionInfo,
        params: RingParams,
        writer: WriterParams,
    ) -> Result<RingRecorderHandle, RecordingError> {
        writer.validate()?;
        let ring = RingBuffer::new(params)?;
        let shared = Arc::new(Shared::new(&writer));
        let ring_shared = Arc::new(RingShared::default());
        let (tx, rx) = std::sync::mpsc::sync_channel(writer.queue_capacity);
        let (s, rs) = (Arc::clone(&shared), Arc::clone(&ring_shared));
        let save_params = writer.clone();
        let thread = std::thread::Builder::new()
            .name("dorsal-ring".into())
            .spawn(move || run_ring(ring, &rx, &s, &rs, &save_params))
            .map_err(|e| RecordingError::Writer(format!("cannot start the ring thread: {e}")))?;
        Ok(RingRecorderHandle {
            logger: SessionLogger::new(tx, shared),
            ring: ring_shared,
            info,
            thread: Some(thread),
        })
    }
}

/// How often the idle ring thread wakes (only to notice a dropped logger quickly).
const RING_IDLE_POLL: Duration = Duration::from_millis(200);

fn run_ring(
    mut ring: RingBuffer,
    rx: &Receiver<Cmd>,
    shared: &Shared,
    occ: &RingShared,
    params: &WriterParams,
) {
    loop {
        match rx.recv_timeout(RING_IDLE_POLL) {
            Ok(Cmd::Log(record)) => {
                shared.dequeued();
                ring.push(record);
                shared.written.fetch_add(1, Ordering::Relaxed);
                occ.update(&ring);
            }
            Ok(Cmd::ClearRing) => {
                ring.clear();
                occ.update(&ring);
            }
            Ok(Cmd::Save(path, info, reply)) => {
                let snapshot = ring.snapshot();
                let params = params.clone();
                let spawned = std::thread::Builder::new().name("dorsal-ring-save".into()).spawn({
                    let reply = reply.clone();
                    move || {
                        let _ = reply
                            .send(save_snapshot(&path, &info, &params, &snapshot).map_err(|e| e.to_string()));
                    }
                });
                if let Err(e) = spawned {
                    let _ = reply.send(Err(format!("cannot start the ring save thread: {e}")));
                }
            }
            Ok(Cmd::Flush(reply)) => {
                let _ = reply.send(Ok(()));
            }
            Ok(Cmd::Close) | Err(RecvTimeoutError::Disconnected) => break,
            Err(RecvTimeoutError::Timeout) => {}
        }
    }
    while let Ok(cmd) = rx.try_recv() {
        if let Cmd::Log(_) = cmd {
            shared.dequeued();
            shared.dropped_closed.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Writes records to a new MCAP file (the format of a session recording).
/// `records` may be borrowed or owned (streamed, e.g. from a [`super::SessionReader`]).
pub fn save_records<R: std::borrow::Borrow<Record>>(
    path: &Path,
    info: &SessionInfo,
    params: &WriterParams,
    records: impl IntoIterator<Item = R>,
) -> Result<RingSaveReport, RecordingError> {
    let mut sink = Sink::create(path, info, params)?;
    let (mut n, mut messages) = (0usize, 0u64);
    let mut range: Option<(Timestamp, Timestamp)> = None;
    for r in records {
        let r = r.borrow();
        messages += sink.write(r)?;
        n += 1;
        let t = r.timestamp();
        range = Some(range.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
    }
    let bytes = sink.finish()?;
    Ok(RingSaveReport {
        path: path.to_path_buf(),
        records: n,
        mcap_messages: messages,
        bytes,
        time_range: range,
    })
}

fn save_snapshot(
    path: &Path,
    info: &SessionInfo,
    params: &WriterParams,
    snapshot: &[Arc<Record>],
) -> Result<RingSaveReport, RecordingError> {
    save_records(path, info, params, snapshot.iter().map(|r| r.as_ref()))
}

/// The owner's side of a ring recorder: logs like a [`SessionLogger`] (it dereferences to one)
/// and saves the ring on request.
#[derive(Debug)]
pub struct RingRecorderHandle {
    logger: SessionLogger,
    ring: Arc<RingShared>,
    info: SessionInfo,
    thread: Option<JoinHandle<()>>,
}

impl std::ops::Deref for RingRecorderHandle {
    type Target = SessionLogger;
    fn deref(&self) -> &SessionLogger {
        &self.logger
    }
}

impl RingRecorderHandle {
    /// A logger for another thread.
    pub fn logger(&self) -> SessionLogger {
        self.logger.clone()
    }

    /// What the ring holds now.
    pub fn occupancy(&self) -> RingOccupancy {
        RingOccupancy {
            messages: self.ring.messages.load(Ordering::Relaxed),
            bytes: self.ring.bytes.load(Ordering::Relaxed),
            span_ns: self.ring.span_ns.load(Ordering::Relaxed),
            evicted: self.ring.evicted.load(Ordering::Relaxed),
            stale: self.ring.stale.load(Ordering::Relaxed),
        }
    }

    /// Empties the ring once every message queued before this call has reached it (for a new
    /// time epoch, e.g. a replay restarting at zero).
    pub fn clear(&self) -> Result<(), RecordingError> {
        self.logger.send_control(Cmd::ClearRing)
    }

    /// Saves what the ring holds once every message queued before this call has reached it.
    /// Returns at once; the file is written on its own thread while the ring keeps recording.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<RingSaveJob, RecordingError> {
        let (tx, rx): (SyncSender<SaveReply>, _) = std::sync::mpsc::sync_channel(1);
        self.logger.send_control(Cmd::Save(path.as_ref().to_path_buf(), self.info.clone(), tx))?;
        Ok(RingSaveJob { rx, done: Mutex::new(None) })
    }

    /// Stops the ring thread (the ring's content is discarded; save first to keep it).
    pub fn stop(mut self) {
        self.stop_thread();
    }

    fn stop_thread(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = self.logger.send_control(Cmd::Close);
            let _ = t.join();
        }
    }
}

impl Drop for RingRecorderHandle {
    fn drop(&mut self) {
        self.stop_thread();
    }
}
