//! Ring-buffer mode: only the last N seconds (and at most the byte bound) are kept; a save
//! writes exactly those, as a normal session file, while the ring keeps recording.

mod recording_support;

use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::{
    Channel, LogOutcome, Record, RingBuffer, RingParams, RingRecorder, SessionInfo, SessionReader,
    WriterParams,
};
use recording_support::*;

fn hand_record(i: u64) -> Record {
    let s = hand_state(i);
    Record::Json {
        channel: Channel::HandState,
        timestamp: s.timestamp,
        json: serde_json::to_vec(&s).expect("json"),
    }
}

#[test]
fn the_ring_keeps_only_the_last_seconds() {
    let mut ring = RingBuffer::new(RingParams { max_span_secs: 5.0, max_bytes: usize::MAX }).expect("ring");
    for i in 0..3000u64 {
        ring.push(hand_record(i)); // 30 s at 100 Hz
    }
    let (lo, hi) = ring.time_range().expect("range");
    assert_eq!(hi, Timestamp::from_ns(2999 * HAND_PERIOD_NS));
    assert_eq!(lo, Timestamp::from_ns(2499 * HAND_PERIOD_NS), "exactly 5 s kept");
    assert_eq!(ring.len(), 501);
    assert_eq!(ring.evicted(), 3000 - 501);
    assert_eq!(ring.snapshot().len(), 501);
    // A message older than the span arriving late is not kept in the snapshot.
    ring.push(Record::Json {
        channel: Channel::Bookmark,
        timestamp: Timestamp::from_ns(2000 * HAND_PERIOD_NS),
        json: b"{}".to_vec(),
    });
    assert_eq!(ring.len(), 501);
    assert_eq!(ring.stale(), 1);
    // One late message inside the span is kept.
    ring.push(hand_record(2600));
    assert_eq!(ring.len(), 502);
    assert!(ring.snapshot().iter().all(|r| r.timestamp() >= lo));
    // A new time epoch: the caller clears, and the ring starts over.
    ring.clear();
    ring.push(hand_record(0));
    assert_eq!(ring.len(), 1);
    assert_eq!(ring.time_range(), Some((Timestamp::ZERO, Timestamp::ZERO)));
}

#[test]
fn the_byte_bound_evicts_the_oldest() {
    let mut rng = SeededRng::new(2);
    let frame = synthetic_depth(&mut rng, 0, Timestamp::ZERO);
    let one = Record::Depth(frame.clone()).approx_bytes();
    let mut ring = RingBuffer::new(RingParams { max_span_secs: 60.0, max_bytes: 10 * one }).expect("ring");
    for i in 0..50u64 {
        let mut f = frame.clone();
        f.timestamp = Timestamp::from_ns(i * DEPTH_PERIOD_NS);
        f.frame_index = i;
        ring.push(Record::Depth(f));
        assert!(ring.bytes() <= 10 * one);
    }
    assert_eq!(ring.len(), 10);
    let kept: Vec<u64> = ring
        .iter()
        .map(|r| match r {
            Record::Depth(f) => f.frame_index,
            _ => u64::MAX,
        })
        .collect();
    assert_eq!(kept, (40..50).collect::<Vec<_>>());
    assert!(RingBuffer::new(RingParams { max_span_secs: 0.0, ..RingParams::default() }).is_err());
    assert!(RingBuffer::new(RingParams { max_span_secs: f64::NAN, ..RingParams::default() }).is_err());
    assert!(RingBuffer::new(RingParams { max_bytes: 0, ..RingParams::default() }).is_err());
}

#[test]
fn a_saved_ring_is_a_session_of_the_last_seconds() {
    let info = SessionInfo { session: "ring".into(), ..SessionInfo::default() };
    let ring = RingRecorder::start(
        info.clone(),
        RingParams { max_span_secs: 2.0, ..RingParams::default() },
        WriterParams::default(),
    )
    .expect("start");
    let mut rng = SeededRng::new(4);
    let frames: Vec<_> = (0..3u64).map(|i| synthetic_depth(&mut rng, i, Timestamp::ZERO)).collect();
    // 6 s of hand state and EMG at 100 Hz, depth at 30 fps.
    let mut queued = 0u64;
    for i in 0..600u64 {
        queued += u64::from(ring.log_hand_state(&hand_state(i)) == LogOutcome::Queued);
        queued += u64::from(ring.log_emg(&emg(i)) == LogOutcome::Queued);
        if i % 3 == 0 {
            let mut f = frames[(i / 3 % 3) as usize].clone();
            f.timestamp = Timestamp::from_ns(i * HAND_PERIOD_NS);
            f.frame_index = i / 3;
            queued += u64::from(ring.log_depth(f) == LogOutcome::Queued);
        }
        while ring.stats().queue_depth > 512 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
    assert_eq!(ring.stats().dropped_full, 0);
    let path = temp_path("ring-save");
    let job = ring.save(&path).expect("save");
    // The ring keeps recording while the save runs.
    for i in 600..650u64 {
        ring.log_hand_state(&hand_state(i));
    }
    let report = job.wait().expect("saved");
    let occ = ring.occupancy();
    assert!(occ.messages > 0 && occ.span_ns <= 2_000_000_000, "{occ:?}");
    assert!(occ.evicted > 0);
    assert_eq!(ring.stats().written, queued + 50, "{:?}", ring.stats());

    let r = SessionReader::open(&path).expect("open");
    assert!(r.is_intact());
    assert_eq!(r.session_info(), Some(&info));
    let (lo, hi) = r.time_range().expect("range");
    assert_eq!(hi, Timestamp::from_ns(599 * HAND_PERIOD_NS));
    assert_eq!(lo, Timestamp::from_ns(399 * HAND_PERIOD_NS), "the last 2 s");
    assert_eq!(r.count(Channel::HandState), 201);
    assert_eq!(r.count(Channel::Emg), 201);
    assert_eq!(r.count(Channel::DepthZ16), 67);
    assert_eq!(r.count(Channel::CameraInfo), 1, "a fresh file starts with the camera info");
    assert_eq!(report.records, 201 + 201 + 67);
    assert_eq!(report.time_range, Some((lo, hi)));
    assert_eq!(report.bytes, std::fs::metadata(&path).expect("meta").len());
    let hs = r.hand_states().expect("hand");
    assert_eq!(hs, (399..600).map(hand_state).collect::<Vec<_>>());

    // A second save includes what came after the first.
    let path2 = temp_path("ring-save-2");
    let report2 = ring.save(&path2).expect("save").wait().expect("saved");
    assert_eq!(report2.time_range.map(|r| r.1), Some(Timestamp::from_ns(649 * HAND_PERIOD_NS)));

    // A new time epoch: clear, and the next save holds only the new messages.
    ring.clear().expect("clear");
    ring.log_hand_state(&hand_state(0));
    let path3 = temp_path("ring-save-3");
    let report3 = ring.save(&path3).expect("save").wait().expect("saved");
    assert_eq!(report3.records, 1);
    assert_eq!(ring.occupancy().messages, 1);
    ring.stop();
    let _ = std::fs::remove_file(&path3);
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&path2);
}
