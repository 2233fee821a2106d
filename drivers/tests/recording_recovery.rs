//! Cut-off files: a recording truncated anywhere (mid-chunk, at a chunk boundary, mid-summary,
//! in the footer), padded with zeros, or with a damaged chunk opens without panicking; the reader
//! recovers exactly the messages of the complete chunks and reports what was lost. A file copied
//! while the writer is still running (what a killed process leaves) holds all but the last
//! second.

mod recording_support;

use std::time::{Duration, Instant};

use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::{
    Channel, LogOutcome, RecordedMessage, SessionInfo, SessionReader, SessionWriter, WriterParams,
};
use recording_support::*;

/// Two seconds of depth at 90 fps with hand state and EMG at 100 Hz, in 1 MiB chunks.
fn write_session(name: &str) -> std::path::PathBuf {
    let path = temp_path(name);
    let params =
        WriterParams { chunk_target_bytes: 1 << 20, chunk_max_wall: None, ..WriterParams::default() };
    let info = SessionInfo { session: name.into(), ..SessionInfo::default() };
    let w = SessionWriter::create_with(&path, info, params).expect("create");
    let mut rng = SeededRng::new(11);
    let frames: Vec<_> = (0..6u64).map(|i| synthetic_depth(&mut rng, i, Timestamp::ZERO)).collect();
    let (mut d, mut h) = (0u64, 0u64);
    while d < 180 || h < 200 {
        let (td, th) = (d * DEPTH_PERIOD_NS, h * HAND_PERIOD_NS);
        if d < 180 && td <= th {
            let mut f = frames[(d % 6) as usize].clone();
            f.timestamp = Timestamp::from_ns(td);
            f.frame_index = d;
            assert_eq!(w.log_depth(f), LogOutcome::Queued);
            d += 1;
        } else {
            assert_eq!(w.log_hand_state(&hand_state(h)), LogOutcome::Queued);
            assert_eq!(w.log_emg(&emg(h)), LogOutcome::Queued);
            if h % 50 == 0 {
                w.log_bookmark(Timestamp::from_ns(th), &format!("mark {h}"));
            }
            h += 1;
        }
        // Keep the queue short so nothing is dropped (the test is about the file).
        while w.stats().queue_depth > 512 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let stats = w.finish().expect("finish");
    assert_eq!(stats.dropped_full, 0);
    path
}

fn messages(r: &SessionReader) -> Vec<RecordedMessage> {
    r.all_messages().collect::<Result<_, _>>().expect("messages")
}

/// Messages per chunk, read with the mcap crate's own indexed reader (independent of ours).
fn messages_per_chunk(file: &[u8]) -> Vec<(u64, u64, usize)> {
    let summary = mcap::Summary::read(file).expect("summary").expect("summary present");
    let mut v: Vec<_> = summary
        .chunk_indexes
        .iter()
        .map(|ci| {
            let n = summary.stream_chunk(file, ci).expect("chunk").count();
            (ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length, n)
        })
        .collect();
    v.sort_unstable();
    v
}

#[test]
fn truncated_files_recover_every_complete_chunk() {
    let path = write_session("recovery-source");
    let file = std::fs::read(&path).expect("read");
    let intact = SessionReader::open(&path).expect("open intact");
    assert!(intact.is_intact());
    let all = messages(&intact);
    assert_eq!(all.len() as u64, intact.message_counts().values().sum::<u64>());
    let chunks = messages_per_chunk(&file);
    assert!(chunks.len() >= 8, "want several chunks, got {}", chunks.len());
    assert_eq!(chunks.len(), intact.chunk_count());
    let footer = mcap::read::footer(&file).expect("footer");
    let summary_start = footer.summary_start;
    let data_end = chunks.last().map(|c| c.1).expect("chunks");

    // Cuts: inside each chunk (middle, just after its prefix), exactly at its end, in the
    // summary, in the footer, and with the closing magic missing.
    // (A handful of chunks at both ends and in the middle: every cut rereads the file.)
    let mut cuts = Vec::new();
    let k = chunks.len();
    let picked = [0, 1, 2, k / 2, k - 2, k - 1];
    for &(start, end, _) in picked.iter().map(|&i| &chunks[i]) {
        cuts.push(((start + end) / 2, false));
        cuts.push((start + 5, false));
        cuts.push((end, false));
    }
    let len = file.len() as u64;
    cuts.push((summary_start + (len - summary_start) / 2, true));
    cuts.push((summary_start + 3, true));
    cuts.push((len - 30, true));
    cuts.push((len - 1, true));
    cuts.push((len - 8, true));

    let cut_path = temp_path("recovery-cut");
    for (cut, in_summary) in cuts {
        std::fs::write(&cut_path, &file[..cut as usize]).expect("write cut");
        let r = SessionReader::open(&cut_path).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        let report = r.recovery().unwrap_or_else(|| panic!("cut at {cut} read as intact")).clone();
        let complete: Vec<_> = chunks.iter().filter(|c| c.1 <= cut).collect();
        let expected_n: usize = complete.iter().map(|c| c.2).sum();
        let got = messages(&r);
        assert_eq!(report.complete_chunks, complete.len(), "cut at {cut}: {report:?}");
        assert_eq!(report.damaged_chunks, 0);
        assert_eq!(got.len(), expected_n, "cut at {cut}");
        assert_eq!(got[..], all[..expected_n], "cut at {cut}: recovered messages differ");
        assert_eq!(report.good_end_offset + report.lost_bytes, cut);
        assert_eq!(report.file_len, cut);
        let last_complete_end = complete.last().map_or(8, |c| c.1);
        assert!(report.good_end_offset >= last_complete_end && report.good_end_offset <= cut, "{report:?}");
        if let Some(cut_chunk) = chunks.iter().find(|c| c.0 < cut && cut < c.1) {
            assert!(report.good_end_offset <= cut_chunk.0, "a cut chunk is never counted: {report:?}");
            assert!(report.lost_bytes >= cut - cut_chunk.0);
        }
        assert_eq!(report.last_good_time, got.iter().map(|m| m.log_time).max(), "cut at {cut}");
        assert_eq!(r.message_counts().values().sum::<u64>(), expected_n as u64);
        assert_eq!(report.data_section_complete, in_summary, "cut at {cut}: {report:?}");
        if in_summary {
            assert_eq!(got, all, "a cut in the summary loses no message");
            assert!(report.good_end_offset > data_end);
            assert!(r.session_info().is_some());
        }
        // Typed accessors work on what was recovered.
        let frames = r.depth_frames().expect("depth");
        assert_eq!(frames.len() as u64, r.count(Channel::DepthZ16));
        assert!(frames.iter().enumerate().all(|(i, f)| f.frame_index == i as u64));
        assert_eq!(r.hand_states().expect("hand").len() as u64, r.count(Channel::HandState));
    }

    // Too short for the magic: an error naming the file. Just the magic: nothing, no panic.
    std::fs::write(&cut_path, &file[..5]).expect("write");
    assert!(SessionReader::open(&cut_path).expect_err("too short").to_string().contains("recovery-cut"));
    std::fs::write(&cut_path, &file[..8]).expect("write");
    let r = SessionReader::open(&cut_path).expect("magic only");
    assert_eq!(r.recovery().map(|x| x.complete_chunks), Some(0));
    assert_eq!(messages(&r).len(), 0);
    assert_eq!(r.time_range(), None);
    let _ = std::fs::remove_file(&cut_path);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn zero_padding_and_damaged_chunks_are_reported() {
    let path = write_session("recovery-damage");
    let file = std::fs::read(&path).expect("read");
    let chunks = messages_per_chunk(&file);
    let all = messages(&SessionReader::open(&path).expect("open"));
    let out = temp_path("recovery-damage-out");

    // A crash can leave the file's tail as zeros (space allocated, never written).
    let (s4, e4, _) = chunks[4];
    let mut padded = file[..((s4 + e4) / 2) as usize].to_vec();
    padded.extend(std::iter::repeat_n(0u8, 65_536));
    std::fs::write(&out, &padded).expect("write");
    let r = SessionReader::open(&out).expect("open padded");
    let report = r.recovery().expect("recovered").clone();
    assert_eq!(report.complete_chunks, 4);
    let n: usize = chunks[..4].iter().map(|c| c.2).sum();
    assert_eq!(messages(&r)[..], all[..n]);
    // The zeros follow the cut chunk: they are lost bytes, and the cut chunk too.
    assert!(report.lost_bytes >= 65_536 + (e4 - s4) / 2);

    // Damage inside chunk 2's compressed data (framing intact): that chunk is skipped,
    // everything else is read.
    let (s2, e2, n2) = chunks[2];
    let mut damaged = file.clone();
    for b in &mut damaged[((s2 + e2) / 2) as usize..((s2 + e2) / 2 + 64) as usize] {
        *b ^= 0xA5;
    }
    // Remove the footer magic so the reader scans instead of trusting the summary.
    let cut = damaged.len() - 8;
    std::fs::write(&out, &damaged[..cut]).expect("write");
    let r = SessionReader::open(&out).expect("open damaged");
    let report = r.recovery().expect("scanned").clone();
    assert_eq!(report.damaged_chunks, 1, "{report:?}");
    assert_eq!(report.complete_chunks, chunks.len() - 1);
    assert!(report.data_section_complete);
    let got = messages(&r);
    assert_eq!(got.len(), all.len() - n2);
    let before: usize = chunks[..2].iter().map(|c| c.2).sum();
    assert_eq!(got[..before], all[..before]);
    assert_eq!(got[before..], all[before + n2..]);
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_killed_writer_loses_at_most_the_last_second() {
    // Real time: hand states at 100 Hz and depth at about 30 fps for 1.6 s, timestamps from
    // the wall clock; then the file is copied as the OS has it while the writer still runs,
    // which is what a killed process leaves behind.
    let path = temp_path("recovery-kill");
    let w = SessionWriter::create(&path, SessionInfo::default()).expect("create");
    let mut rng = SeededRng::new(5);
    let frame = synthetic_depth(&mut rng, 0, Timestamp::ZERO);
    let start = Instant::now();
    let mut last = Timestamp::ZERO;
    let mut i = 0u64;
    while start.elapsed() < Duration::from_millis(1600) {
        last = Timestamp::from_ns(start.elapsed().as_nanos() as u64);
        let mut s = hand_state(i);
        s.timestamp = last;
        w.log_hand_state(&s);
        if i.is_multiple_of(3) {
            let mut f = frame.clone();
            f.timestamp = last;
            f.frame_index = i;
            w.log_depth(f);
        }
        i += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
    let copy = temp_path("recovery-kill-copy");
    std::fs::copy(&path, &copy).expect("copy while writing");
    let r = SessionReader::open(&copy).expect("open copy");
    let report = r.recovery().expect("no summary yet").clone();
    let recovered = report.last_good_time.expect("something recovered");
    let lost_secs = last.secs_since(recovered);
    println!("killed writer: recovered up to {lost_secs:.3} s before the last message ({report:?})");
    assert!(lost_secs <= 1.0, "lost {lost_secs:.3} s");
    assert_eq!(r.count(Channel::HandState), r.hand_states().expect("hand").len() as u64);
    let stats = w.finish().expect("finish");
    assert_eq!(stats.dropped_full, 0);
    let full = SessionReader::open(&path).expect("open finished");
    assert!(full.is_intact());
    assert_eq!(full.count(Channel::HandState), i);
    let _ = std::fs::remove_file(&copy);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn corrupted_bytes_anywhere_never_panic() {
    let path = write_session("recovery-fuzz");
    let file = std::fs::read(&path).expect("read");
    let chunks = messages_per_chunk(&file);
    let all = messages(&SessionReader::open(&path).expect("open")).len();
    let out = temp_path("recovery-fuzz-out");
    let mut rng = SeededRng::new(77);
    let mut positions: Vec<usize> = (0..12).map(|_| rng.below(file.len())).collect();
    // The header fields (sizes, CRC, compression name) of one chunk.
    let (s1, _, _) = chunks[1];
    positions.extend((s1 as usize + 1..s1 as usize + 9 + 8 * 3 + 4 + 12).step_by(4));
    for (k, &pos) in positions.iter().enumerate() {
        let mut bad = file.clone();
        bad[pos] ^= 0x5A + (k as u8);
        // Both with the summary (trusted at open, chunk errors surface while reading) and
        // without (scan).
        for keep_footer in [true, false] {
            let end = if keep_footer { bad.len() } else { bad.len() - 8 };
            std::fs::write(&out, &bad[..end]).expect("write");
            let Ok(r) = SessionReader::open(&out) else { continue };
            let read: Vec<_> = r.all_messages().filter_map(Result::ok).collect();
            assert!(read.len() <= all, "byte {pos}: more messages than written");
            for m in read.iter().filter(|m| m.channel == Some(Channel::DepthZ16)) {
                if let Ok(f) = dorsal_drivers::recording::channels::decode_depth_z16(&m.data) {
                    assert_eq!(f.z16.len(), 424 * 240);
                }
            }
        }
    }
    // A chunk claiming an absurd uncompressed size is refused, not allocated.
    let n1 = chunks[1].2;
    let mut huge = file.clone();
    let at = s1 as usize + 9 + 16; // message_start_time, message_end_time, then uncompressed_size
    huge[at..at + 8].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
    std::fs::write(&out, &huge[..huge.len() - 8]).expect("write");
    let r = SessionReader::open(&out).expect("open");
    let report = r.recovery().expect("scanned");
    assert_eq!(report.damaged_chunks, 1, "{report:?}");
    assert_eq!(messages(&r).len(), all - n1);
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&path);
}
