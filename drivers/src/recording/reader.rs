//! Reading a session recording back, intact or cut off.
//!
//! [`SessionReader::open`] first tries the summary at the end of the file (footer, chunk
//! indexes, statistics, metadata index): an intact file opens without decompressing anything.
//! When there is no usable summary (the process was killed, the disk filled up, the copy was
//! cut short) it falls back to a linear scan of the data section: every top-level record is
//! framed by its opcode and length, so the scan walks record by record, decompresses and
//! CRC-checks each complete chunk, and stops at the first record that runs past the end of the
//! file (or at zero bytes, which is unwritten space). The [`RecoveryReport`] says how many
//! chunks were recovered, how many bytes were lost, and the last log time recovered.
//!
//! Messages are read chunk by chunk on demand ([`MessageIter`]), so memory stays at one chunk
//! whatever the file size. Within a channel, messages come in the order they were written.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::de::DeserializeOwned;
use serde_json::Value;

use dorsal_core::depth::DepthFrame;
use dorsal_core::hand::{HandState, VelocityCommand};
use dorsal_core::time::Timestamp;

use mcap::records::{Record as McapRecord, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::channels::{self, Bookmark, CameraInfoRecord, Channel, EmgRecord, PerceptionRecord};
use super::foxglove::{self, TransformRecord};
use super::{RecordingError, SESSION_METADATA_NAME, SessionInfo};

/// Length of an MCAP record's opcode and length prefix, bytes.
const RECORD_PREFIX_LEN: u64 = 9;
/// Largest record the reader accepts (top level, a chunk's compressed or uncompressed size, or
/// a record inside a chunk), bytes. Dorsal's chunks close at 4 MiB of messages
/// ([`super::WriterParams::chunk_target_bytes`] is capped at 64 MiB); a length beyond this is
/// damage, not data, and would make the reader allocate it.
pub const MAX_RECORD_BYTES: u64 = 256 * 1024 * 1024;

/// What a linear scan of a file without a usable summary found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecoveryReport {
    /// Chunks read completely (decompressed, CRC checked).
    pub complete_chunks: usize,
    /// Chunks whose framing was complete but whose content did not decode (skipped).
    pub damaged_chunks: usize,
    /// Bytes after the last complete record: the cut-off chunk, or a partial summary.
    pub lost_bytes: u64,
    /// Largest log time among the recovered messages.
    pub last_good_time: Option<Timestamp>,
    /// True when the scan reached the end of the data section: every message is there and only
    /// (part of) the summary is missing.
    pub data_section_complete: bool,
    /// Offset just past the last complete record, bytes.
    pub good_end_offset: u64,
    /// File size, bytes.
    pub file_len: u64,
    /// Why the scan stopped.
    pub reason: String,
}

/// One message as stored.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordedMessage {
    /// Dorsal's channel, if the topic is one of [`Channel::ALL`].
    pub channel: Option<Channel>,
    /// MCAP topic.
    pub topic: String,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// MCAP log time (the message's own timestamp).
    pub log_time: Timestamp,
    /// MCAP publish time.
    pub publish_time: Timestamp,
    /// The message bytes.
    pub data: Vec<u8>,
}

/// Where a readable chunk is and what time it covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkInfo {
    /// Offset of the chunk record in the file, bytes.
    pub offset: u64,
    /// Length of the chunk record (prefix included), bytes.
    pub length: u64,
    /// Log time of its first message (0 for a chunk with no messages).
    pub start: Timestamp,
    /// Log time of its last message.
    pub end: Timestamp,
}

#[derive(Clone, Debug)]
struct ChunkRef {
    offset: u64,
    length: u64,
    start_ns: u64,
    end_ns: u64,
    /// Channel ids with messages in the chunk (`None` = unknown, read it).
    channels: Option<BTreeSet<u16>>,
}

/// An opened recording.
#[derive(Debug)]
pub struct SessionReader {
    path: PathBuf,
    file_len: u64,
    topics: Arc<BTreeMap<u16, String>>,
    chunks: Arc<Vec<ChunkRef>>,
    counts: BTreeMap<String, u64>,
    time_range: Option<(Timestamp, Timestamp)>,
    info: Option<SessionInfo>,
    recovery: Option<RecoveryReport>,
}

fn topic_of(topics: &BTreeMap<u16, String>, id: u16) -> String {
    topics
        .get(&id)
        .cloned()
        .or_else(|| Channel::from_id(id).map(|c| c.topic().to_string()))
        .unwrap_or_else(|| format!("<channel {id}>"))
}

struct DecodedChunk {
    channels: Vec<(u16, String)>,
    messages: Vec<(u16, mcap::records::MessageHeader, Vec<u8>)>,
    start_ns: u64,
    end_ns: u64,
}

/// Decodes a whole chunk record (prefix included), keeping messages of `wanted` channels. The
/// chunk is decompressed and CRC-checked before any record in it is parsed, and no length in it
/// may exceed [`MAX_RECORD_BYTES`], so damaged content is an error, never a panic or a huge
/// allocation.
fn decode_chunk(record: &[u8], wanted: Option<&BTreeSet<u16>>) -> Result<DecodedChunk, String> {
    if record.len() < RECORD_PREFIX_LEN as usize || record[0] != op::CHUNK {
        return Err("not a chunk record".into());
    }
    let (start_ns, end_ns) = match mcap::parse_record(op::CHUNK, &record[RECORD_PREFIX_LEN as usize..]) {
        Ok(McapRecord::Chunk { header, .. }) => (header.message_start_time, header.message_end_time),
        Ok(_) => return Err("not a chunk record".into()),
        Err(e) => return Err(e.to_string()),
    };
    let mut out = DecodedChunk { channels: Vec::new(), messages: Vec::new(), start_ns, end_ns };
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(MAX_RECORD_BYTES as usize),
    );
    let mut input = record;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(n) => {
                let k = n.min(input.len());
                reader.insert(k).copy_from_slice(&input[..k]);
                reader.notify_read(k);
                input = &input[k..];
            }
            LinearReadEvent::Record { data, opcode } => {
                match mcap::parse_record(opcode, data).map_err(|e| e.to_string())? {
                    McapRecord::Channel(c) => out.channels.push((c.id, c.topic)),
                    McapRecord::Message { header, data }
                        if wanted.is_none_or(|w| w.contains(&header.channel_id)) =>
                    {
                        out.messages.push((header.channel_id, header, data.into_owned()));
                    }
                    _ => {}
                }
            }
        }
    }
    Ok(out)
}

fn read_at(file: &mut File, path: &Path, offset: u64, len: u64) -> Result<Vec<u8>, RecordingError> {
    file.seek(SeekFrom::Start(offset)).map_err(|e| RecordingError::io(path, e))?;
    let mut buf = vec![0u8; len as usize];
    file.read_exact(&mut buf).map_err(|e| RecordingError::io(path, e))?;
    Ok(buf)
}

fn parse_session_metadata(record_body: &[u8]) -> Option<SessionInfo> {
    match mcap::parse_record(op::METADATA, record_body).ok()? {
        McapRecord::Metadata(m) if m.name == SESSION_METADATA_NAME => {
            Some(SessionInfo::from_metadata(&m.metadata))
        }
        _ => None,
    }
}

impl SessionReader {
    /// Opens a recording: through its summary when intact, by a linear scan otherwise (see
    /// [`SessionReader::recovery`]). Errors only when the file cannot be read or is not MCAP.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        let path = path.as_ref().to_path_buf();
        let mut file = File::open(&path).map_err(|e| RecordingError::io(&path, e))?;
        let file_len = file.metadata().map_err(|e| RecordingError::io(&path, e))?.len();
        let mut magic = [0u8; 8];
        if file_len < magic.len() as u64 {
            return Err(RecordingError::NotMcap { path, problem: format!("only {file_len} bytes") });
        }
        file.read_exact(&mut magic).map_err(|e| RecordingError::io(&path, e))?;
        if magic != mcap::MAGIC {
            return Err(RecordingError::NotMcap { path, problem: "no MCAP magic at the start".into() });
        }
        if let Some(reader) = Self::open_indexed(&path, &mut file, file_len) {
            return Ok(reader);
        }
        Self::open_by_scan(path, file, file_len)
    }

    fn open_indexed(path: &Path, file: &mut File, file_len: u64) -> Option<Self> {
        let mut tail = [0u8; 8];
        file.seek(SeekFrom::End(-8)).ok()?;
        file.read_exact(&mut tail).ok()?;
        if tail != mcap::MAGIC {
            return None;
        }
        file.seek(SeekFrom::Start(0)).ok()?;
        let mut summary_reader = mcap::sans_io::SummaryReader::new_with_options(
            mcap::sans_io::SummaryReaderOptions::default().with_file_size(file_len),
        );
        while let Some(event) = summary_reader.next_event() {
            match event.ok()? {
                mcap::sans_io::SummaryReadEvent::ReadRequest(n) => {
                    let got = file.read(summary_reader.insert(n)).ok()?;
                    summary_reader.notify_read(got);
                }
                mcap::sans_io::SummaryReadEvent::SeekRequest(to) => {
                    let pos = file.seek(to).ok()?;
                    summary_reader.notify_seeked(pos);
                }
            }
        }
        let summary = summary_reader.finish()?;
        let stats = summary.stats.as_ref()?;
        let topics: BTreeMap<u16, String> =
            summary.channels.iter().map(|(&id, c)| (id, c.topic.clone())).collect();
        let mut chunks = Vec::with_capacity(summary.chunk_indexes.len());
        for ci in &summary.chunk_indexes {
            if ci.chunk_start_offset.checked_add(ci.chunk_length)? > file_len {
                return None;
            }
            chunks.push(ChunkRef {
                offset: ci.chunk_start_offset,
                length: ci.chunk_length,
                start_ns: ci.message_start_time,
                end_ns: ci.message_end_time,
                channels: Some(ci.message_index_offsets.keys().copied().collect()),
            });
        }
        chunks.sort_by_key(|c| c.offset);
        let mut counts = BTreeMap::new();
        for (&id, &n) in &stats.channel_message_counts {
            *counts.entry(topic_of(&topics, id)).or_insert(0) += n;
        }
        let time_range = (stats.message_count > 0).then(|| {
            (Timestamp::from_ns(stats.message_start_time), Timestamp::from_ns(stats.message_end_time))
        });
        let info = summary.metadata_indexes.iter().find(|m| m.name == SESSION_METADATA_NAME).and_then(|m| {
            let rec = read_at(file, path, m.offset, m.length).ok()?;
            parse_session_metadata(rec.get(RECORD_PREFIX_LEN as usize..)?)
        });
        Some(Self {
            path: path.to_path_buf(),
            file_len,
            topics: Arc::new(topics),
            chunks: Arc::new(chunks),
            counts,
            time_range,
            info,
            recovery: None,
        })
    }

    fn open_by_scan(path: PathBuf, file: File, file_len: u64) -> Result<Self, RecordingError> {
        let mut r = BufReader::new(file);
        r.seek(SeekFrom::Start(mcap::MAGIC.len() as u64)).map_err(|e| RecordingError::io(&path, e))?;
        let mut offset = mcap::MAGIC.len() as u64;
        let mut good_end = offset;
        let mut topics = BTreeMap::new();
        let mut chunks = Vec::new();
        let mut counts_by_id: BTreeMap<u16, u64> = BTreeMap::new();
        let (mut damaged, mut complete) = (0usize, 0usize);
        let mut data_section_complete = false;
        let mut info = None;
        let mut range: Option<(u64, u64)> = None;
        let reason = loop {
            let left = file_len - offset;
            if left == 0 {
                break "the file ends after a complete record, without a summary or footer".to_string();
            }
            if left < RECORD_PREFIX_LEN {
                break format!("{left} bytes of a record prefix at offset {offset}");
            }
            let mut prefix = [0u8; RECORD_PREFIX_LEN as usize];
            r.read_exact(&mut prefix).map_err(|e| RecordingError::io(&path, e))?;
            let opcode = prefix[0];
            let mut len_bytes = [0u8; 8];
            len_bytes.copy_from_slice(&prefix[1..]);
            let len = u64::from_le_bytes(len_bytes);
            if opcode == 0 {
                break format!("zero bytes (unwritten space) at offset {offset}");
            }
            let end = match offset.checked_add(RECORD_PREFIX_LEN).and_then(|o| o.checked_add(len)) {
                Some(e) if e <= file_len => e,
                _ => {
                    break format!(
                        "record 0x{opcode:02x} at offset {offset} is cut off ({len} bytes declared, {} in the file)",
                        left - RECORD_PREFIX_LEN
                    );
                }
            };
            if len > MAX_RECORD_BYTES {
                break format!(
                    "record 0x{opcode:02x} at offset {offset} declares {len} bytes, more than any Dorsal record"
                );
            }
            match opcode {
                op::CHUNK | op::METADATA => {
                    let mut rec = vec![0u8; (RECORD_PREFIX_LEN + len) as usize];
                    rec[..RECORD_PREFIX_LEN as usize].copy_from_slice(&prefix);
                    r.read_exact(&mut rec[RECORD_PREFIX_LEN as usize..])
                        .map_err(|e| RecordingError::io(&path, e))?;
                    if opcode == op::METADATA {
                        if let Some(i) = parse_session_metadata(&rec[RECORD_PREFIX_LEN as usize..]) {
                            info = Some(i);
                        }
                    } else {
                        match decode_chunk(&rec, None) {
                            Ok(d) => {
                                complete += 1;
                                topics.extend(d.channels);
                                let mut ids = BTreeSet::new();
                                for (id, h, _) in &d.messages {
                                    ids.insert(*id);
                                    *counts_by_id.entry(*id).or_insert(0) += 1;
                                    range = Some(range.map_or((h.log_time, h.log_time), |(a, b)| {
                                        (a.min(h.log_time), b.max(h.log_time))
                                    }));
                                }
                                chunks.push(ChunkRef {
                                    offset,
                                    length: RECORD_PREFIX_LEN + len,
                                    start_ns: d.start_ns,
                                    end_ns: d.end_ns,
                                    channels: Some(ids),
                                });
                            }
                            Err(_) => damaged += 1,
                        }
                    }
                }
                _ => {
                    r.seek_relative(len as i64).map_err(|e| RecordingError::io(&path, e))?;
                }
            }
            good_end = end;
            offset = end;
            if opcode == op::DATA_END {
                data_section_complete = true;
                break "the data section is complete; the summary is missing or damaged".to_string();
            }
            if opcode == op::FOOTER {
                break "reached the footer; the summary is missing or damaged".to_string();
            }
        };
        let counts = counts_by_id.iter().map(|(&id, &n)| (topic_of(&topics, id), n)).fold(
            BTreeMap::new(),
            |mut m: BTreeMap<String, u64>, (t, n)| {
                *m.entry(t).or_insert(0) += n;
                m
            },
        );
        let recovery = RecoveryReport {
            complete_chunks: complete,
            damaged_chunks: damaged,
            lost_bytes: file_len - good_end,
            last_good_time: range.map(|(_, b)| Timestamp::from_ns(b)),
            data_section_complete,
            good_end_offset: good_end,
            file_len,
            reason,
        };
        Ok(Self {
            path,
            file_len,
            topics: Arc::new(topics),
            chunks: Arc::new(chunks),
            counts,
            time_range: range.map(|(a, b)| (Timestamp::from_ns(a), Timestamp::from_ns(b))),
            info,
            recovery: Some(recovery),
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// File size, bytes.
    pub fn file_len(&self) -> u64 {
        self.file_len
    }

    /// `None` for an intact file read through its summary; the scan's report otherwise.
    pub fn recovery(&self) -> Option<&RecoveryReport> {
        self.recovery.as_ref()
    }

    /// True when the file was read through its summary.
    pub fn is_intact(&self) -> bool {
        self.recovery.is_none()
    }

    /// The session metadata, if the record survived.
    pub fn session_info(&self) -> Option<&SessionInfo> {
        self.info.as_ref()
    }

    /// Oldest and newest log time.
    pub fn time_range(&self) -> Option<(Timestamp, Timestamp)> {
        self.time_range
    }

    /// Messages per topic (topics without messages are left out).
    pub fn message_counts(&self) -> &BTreeMap<String, u64> {
        &self.counts
    }

    /// Messages on one channel.
    pub fn count(&self, channel: Channel) -> u64 {
        self.counts.get(channel.topic()).copied().unwrap_or(0)
    }

    /// Readable chunks.
    pub fn chunk_count(&self) -> usize {
        self.chunks.len()
    }

    /// The readable chunks in file order.
    pub fn chunks(&self) -> Vec<ChunkInfo> {
        self.chunks
            .iter()
            .map(|c| ChunkInfo {
                offset: c.offset,
                length: c.length,
                start: Timestamp::from_ns(c.start_ns),
                end: Timestamp::from_ns(c.end_ns),
            })
            .collect()
    }

    fn ids_for_topic(&self, topic: &str) -> BTreeSet<u16> {
        let mut ids: BTreeSet<u16> =
            self.topics.iter().filter(|(_, t)| t.as_str() == topic).map(|(&id, _)| id).collect();
        if ids.is_empty()
            && let Some(c) = Channel::from_topic(topic)
        {
            ids.insert(c.id());
        }
        ids
    }

    fn iter_ids(&self, wanted: Option<BTreeSet<u16>>) -> MessageIter {
        MessageIter {
            path: self.path.clone(),
            file: None,
            chunks: Arc::clone(&self.chunks),
            topics: Arc::clone(&self.topics),
            next_chunk: 0,
            pending: VecDeque::new(),
            wanted,
        }
    }

    /// Every message, in file order.
    pub fn all_messages(&self) -> MessageIter {
        self.iter_ids(None)
    }

    /// The messages of one channel, in the order written.
    pub fn messages(&self, channel: Channel) -> MessageIter {
        self.iter_ids(Some(self.ids_for_topic(channel.topic())))
    }

    /// The messages on any topic (Dorsal's or not).
    pub fn messages_on_topic(&self, topic: &str) -> MessageIter {
        self.iter_ids(Some(self.ids_for_topic(topic)))
    }

    /// Depth frames from `/dorsal/depth/z16`, one at a time (bit-exact).
    pub fn iter_depth_frames(&self) -> impl Iterator<Item = Result<DepthFrame, RecordingError>> {
        self.messages(Channel::DepthZ16).map(|m| m.and_then(|m| channels::decode_depth_z16(&m.data)))
    }

    /// All depth frames (bit-exact). For long sessions prefer [`SessionReader::iter_depth_frames`].
    pub fn depth_frames(&self) -> Result<Vec<DepthFrame>, RecordingError> {
        self.iter_depth_frames().collect()
    }

    /// The messages of a JSON channel decoded as `T`; an error names the topic and log time.
    pub fn json<T: DeserializeOwned>(&self, channel: Channel) -> Result<Vec<T>, RecordingError> {
        self.messages(channel)
            .map(|m| {
                let m = m?;
                serde_json::from_slice(&m.data).map_err(|e| RecordingError::Decode {
                    topic: m.topic.clone(),
                    problem: format!("message at log time {} ns: {e}", m.log_time.as_ns()),
                })
            })
            .collect()
    }

    /// The messages of a JSON channel as generic JSON with their log times.
    pub fn json_values(&self, channel: Channel) -> Result<Vec<(Timestamp, Value)>, RecordingError> {
        self.messages(channel)
            .map(|m| {
                let m = m?;
                let v = serde_json::from_slice(&m.data).map_err(|e| RecordingError::Decode {
                    topic: m.topic.clone(),
                    problem: format!("message at log time {} ns: {e}", m.log_time.as_ns()),
                })?;
                Ok((m.log_time, v))
            })
            .collect()
    }

    /// Hand states.
    pub fn hand_states(&self) -> Result<Vec<HandState>, RecordingError> {
        self.json(Channel::HandState)
    }

    /// Commands sent.
    pub fn commands(&self) -> Result<Vec<VelocityCommand>, RecordingError> {
        self.json(Channel::Command)
    }

    /// EMG samples.
    pub fn emg(&self) -> Result<Vec<EmgRecord>, RecordingError> {
        self.json(Channel::Emg)
    }

    /// Camera intrinsics and depth unit, as they changed.
    pub fn camera_infos(&self) -> Result<Vec<CameraInfoRecord>, RecordingError> {
        self.json(Channel::CameraInfo)
    }

    /// Perception results.
    pub fn perception(&self) -> Result<Vec<PerceptionRecord>, RecordingError> {
        self.json(Channel::Perception)
    }

    /// Bookmarks.
    pub fn bookmarks(&self) -> Result<Vec<Bookmark>, RecordingError> {
        self.json(Channel::Bookmark)
    }

    /// Transforms published on `/tf`.
    pub fn transforms(&self) -> Result<Vec<TransformRecord>, RecordingError> {
        self.messages(Channel::FoxgloveTransform)
            .map(|m| {
                let m = m?;
                foxglove::parse_frame_transform(&m.data).ok_or_else(|| RecordingError::Decode {
                    topic: m.topic.clone(),
                    problem: format!("message at log time {} ns is not a FrameTransform", m.log_time.as_ns()),
                })
            })
            .collect()
    }
}

/// Messages read chunk by chunk. Yields an error (and then stops) if a chunk cannot be read.
#[derive(Debug)]
pub struct MessageIter {
    path: PathBuf,
    file: Option<File>,
    chunks: Arc<Vec<ChunkRef>>,
    topics: Arc<BTreeMap<u16, String>>,
    next_chunk: usize,
    pending: VecDeque<RecordedMessage>,
    wanted: Option<BTreeSet<u16>>,
}

impl MessageIter {
    fn load(&mut self, c: &ChunkRef) -> Result<(), RecordingError> {
        let file = match self.file.as_mut() {
            Some(f) => f,
            None => self.file.insert(File::open(&self.path).map_err(|e| RecordingError::io(&self.path, e))?),
        };
        let rec = read_at(file, &self.path, c.offset, c.length)?;
        let d = decode_chunk(&rec, self.wanted.as_ref()).map_err(|e| RecordingError::Mcap {
            path: self.path.clone(),
            message: format!("chunk at offset {} ({}..{} ns): {e}", c.offset, c.start_ns, c.end_ns),
        })?;
        for (id, h, data) in d.messages {
            let topic = topic_of(&self.topics, id);
            self.pending.push_back(RecordedMessage {
                channel: Channel::from_topic(&topic),
                topic,
                sequence: h.sequence,
                log_time: Timestamp::from_ns(h.log_time),
                publish_time: Timestamp::from_ns(h.publish_time),
                data,
            });
        }
        Ok(())
    }
}

impl Iterator for MessageIter {
    type Item = Result<RecordedMessage, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(m) = self.pending.pop_front() {
                return Some(Ok(m));
            }
            let chunks = Arc::clone(&self.chunks);
            let c = chunks.get(self.next_chunk)?;
            self.next_chunk += 1;
            if let (Some(w), Some(have)) = (&self.wanted, &c.channels)
                && w.is_disjoint(have)
            {
                continue;
            }
            if let Err(e) = self.load(c) {
                self.next_chunk = chunks.len();
                return Some(Err(e));
            }
        }
    }
}
