//! Same messages, same recording: with chunking by size and log time only the file is
//! byte-identical; with the wall-time bound on, the messages are identical (only chunk
//! boundaries may differ).

mod recording_support;

use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::{RecordedMessage, SessionInfo, SessionReader, SessionWriter, WriterParams};
use recording_support::*;

fn record(name: &str, params: WriterParams) -> std::path::PathBuf {
    let path = temp_path(name);
    let w = SessionWriter::create_with(
        &path,
        SessionInfo { session: "det".into(), ..SessionInfo::default() },
        params,
    )
    .expect("create");
    let mut rng = SeededRng::new(9);
    for i in 0..200u64 {
        w.log_hand_state(&hand_state(i));
        w.log_emg(&emg(i));
        w.log_command(&command(i));
        if i % 4 == 0 {
            w.log_depth(synthetic_depth(&mut rng, i / 4, Timestamp::from_ns(i * HAND_PERIOD_NS)));
        }
        if i % 20 == 0 {
            w.log_bookmark(Timestamp::from_ns(i * HAND_PERIOD_NS), "tick");
        }
        while w.stats().queue_depth > 512 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
    let s = w.finish().expect("finish");
    assert_eq!(s.dropped_full, 0);
    path
}

fn messages(path: &std::path::Path) -> Vec<RecordedMessage> {
    SessionReader::open(path).expect("open").all_messages().collect::<Result<_, _>>().expect("messages")
}

#[test]
fn same_messages_same_file() {
    let p = WriterParams { chunk_max_wall: None, chunk_target_bytes: 1 << 20, ..WriterParams::default() };
    let a = record("det-a", p.clone());
    let b = record("det-b", p);
    let (fa, fb) = (std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    assert!(fa.len() > 1 << 20);
    assert!(fa == fb, "recordings of the same messages differ ({} vs {} bytes)", fa.len(), fb.len());

    // Default parameters (wall-time chunk bound on): same messages, in the same order.
    let c = record("det-c", WriterParams::default());
    let (ma, mc) = (messages(&a), messages(&c));
    // 600 at 100 Hz, 50 frames, 10 bookmarks, one camera info, 20 Foxglove images (10 Hz over 2 s)
    // each with its calibration.
    assert_eq!(ma.len(), 200 * 3 + 50 + 10 + 1 + 2 * 20);
    assert_eq!(ma, mc);
    for p in [a, b, c] {
        let _ = std::fs::remove_file(p);
    }
}
