//! The queue never blocks a loop: a burst into a tiny queue is counted as dropped (never
//! silently lost), everything accepted is written, and logging after the writer stopped is
//! counted too. A writer for runs without a deadline waits instead and loses nothing.

mod recording_support;

use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::{
    Channel, LogOutcome, SessionInfo, SessionReader, SessionWriter, WriterParams,
};
use recording_support::*;

#[test]
fn a_burst_into_a_tiny_queue_counts_every_drop() {
    let path = temp_path("queue-burst");
    let params = WriterParams { queue_capacity: 2, ..WriterParams::default() };
    let w = SessionWriter::create_with(&path, SessionInfo::default(), params).expect("create");
    let mut rng = SeededRng::new(1);
    let frame = synthetic_depth(&mut rng, 0, Timestamp::ZERO);
    let mut outcomes = [0u64; 2];
    let n = 400u64;
    let mut longest = std::time::Duration::ZERO;
    for i in 0..n {
        let mut f = frame.clone();
        f.timestamp = Timestamp::from_ns(i * DEPTH_PERIOD_NS);
        f.frame_index = i;
        // A depth frame costs the writer far longer to encode and compress than a clone costs
        // here, so the two-slot queue overflows.
        let t = std::time::Instant::now();
        let o = w.log_depth(f);
        longest = longest.max(t.elapsed());
        match o {
            LogOutcome::Queued => outcomes[0] += 1,
            LogOutcome::DroppedFull => outcomes[1] += 1,
            other => panic!("unexpected {other:?}"),
        }
        let s = w.stats();
        assert!(s.queue_depth <= s.queue_capacity, "{s:?}");
    }
    println!(
        "burst of {n} depth frames: {} queued, {} dropped, longest try_log {longest:?}",
        outcomes[0], outcomes[1]
    );
    let live = w.stats();
    assert_eq!(live.queued, outcomes[0]);
    assert_eq!(live.dropped_full, outcomes[1]);
    assert!(live.dropped_full > 0, "a burst into 2 slots must overflow: {live:?}");
    assert!(live.max_queue_depth <= 2);
    assert_eq!(live.queue_capacity, 2);

    let logger = w.logger();
    let fin = w.finish().expect("finish");
    assert_eq!(fin.written, fin.queued, "everything accepted is written");
    assert_eq!(fin.queued + fin.dropped_full, n);
    assert_eq!(fin.queue_depth, 0);
    assert!(fin.bytes > 0);

    // After the writer has stopped a logger still never blocks, and counts.
    assert_eq!(logger.log_hand_state(&hand_state(0)), LogOutcome::Closed);
    assert_eq!(logger.stats().dropped_closed, 1);

    let r = SessionReader::open(&path).expect("open");
    assert_eq!(r.count(Channel::DepthZ16), fin.queued);
    assert_eq!(std::fs::metadata(&path).expect("meta").len(), fin.bytes);
    // The frames that made it are in order and intact.
    let frames = r.depth_frames().expect("depth");
    assert!(frames.windows(2).all(|p| p[0].frame_index < p[1].frame_index));
    assert!(frames.iter().all(|f| f.z16 == frame.z16));
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_writer_that_waits_when_full_loses_nothing_of_the_same_burst() {
    let path = temp_path("queue-wait");
    let params = WriterParams { queue_capacity: 2, wait_when_full: true, ..WriterParams::default() };
    let w = SessionWriter::create_with(&path, SessionInfo::default(), params).expect("create");
    let mut rng = SeededRng::new(1);
    let frame = synthetic_depth(&mut rng, 0, Timestamp::ZERO);
    let n = 400u64;
    for i in 0..n {
        let mut f = frame.clone();
        f.timestamp = Timestamp::from_ns(i * DEPTH_PERIOD_NS);
        f.frame_index = i;
        assert_eq!(w.log_depth(f), LogOutcome::Queued);
        let s = w.stats();
        assert!(s.queue_depth <= s.queue_capacity, "{s:?}");
    }
    let fin = w.finish().expect("finish");
    assert_eq!(fin.dropped_full, 0);
    assert_eq!(fin.queued, n);
    assert_eq!(fin.written, n);
    let r = SessionReader::open(&path).expect("open");
    assert_eq!(r.count(Channel::DepthZ16), n);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn loggers_on_several_threads_share_the_counters() {
    let path = temp_path("queue-threads");
    let w = SessionWriter::create(&path, SessionInfo::default()).expect("create");
    let threads: Vec<_> = (0..3u64)
        .map(|k| {
            let l = w.logger();
            std::thread::spawn(move || {
                let mut queued = 0;
                for i in 0..300u64 {
                    let o = match k {
                        0 => l.log_hand_state(&hand_state(i)),
                        1 => l.log_emg(&emg(i)),
                        _ => l.log_command(&command(i)),
                    };
                    queued += u64::from(o == LogOutcome::Queued);
                    if i % 64 == 0 {
                        std::thread::yield_now();
                    }
                }
                queued
            })
        })
        .collect();
    let queued: u64 = threads.into_iter().map(|t| t.join().expect("thread")).sum();
    w.flush().expect("flush");
    let s = w.stats();
    assert_eq!(s.written, queued);
    assert_eq!(s.queued + s.dropped_full, 900);
    let fin = w.finish().expect("finish");
    let r = SessionReader::open(&path).expect("open");
    let total: u64 = [Channel::HandState, Channel::Emg, Channel::Command].iter().map(|&c| r.count(c)).sum();
    assert_eq!(total, fin.written);
    // Per channel, messages keep their order.
    let hs = r.hand_states().expect("hand");
    assert!(hs.windows(2).all(|p| p[0].timestamp < p[1].timestamp));
    let _ = std::fs::remove_file(&path);
}
