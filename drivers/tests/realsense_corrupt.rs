//! Damaged RealSense recordings: cut files, flipped bytes and edited messages give errors that
//! name the file and the problem; nothing panics.

#![allow(clippy::unwrap_used, reason = "test helpers: a panic is a failed test, as clippy.toml allows in #[test]s")]

use std::path::{Path, PathBuf};

use dorsal_core::rng::SeededRng;
use dorsal_drivers::realsense::{DepthRecording, RecordingError, RecordingErrorKind};

const FIXTURES: [&str; 4] = ["d435_sdk255_lz4.bag", "d435_sdk255_none.bag", "d435_sdk259_png.db3", "d435_sdk259_raw.db3"];

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/realsense").join(name)
}

/// A scratch copy path, unique per test and process.
fn scratch(tag: &str, name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("rs_corrupt_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{tag}_{name}"))
}

/// Opens and decodes every frame; returns the first error. Panics only if the reader does.
fn read_all(path: &Path) -> Result<usize, RecordingError> {
    let rec = DepthRecording::open(path)?;
    let mut n = 0;
    for f in rec.iter() {
        f?;
        n += 1;
    }
    Ok(n)
}

fn find(haystack: &[u8], needle: &[u8]) -> Vec<usize> {
    haystack.windows(needle.len()).enumerate().filter(|(_, w)| *w == needle).map(|(i, _)| i).collect()
}

#[test]
fn cut_files_give_errors_naming_the_file() {
    for name in FIXTURES {
        let original = std::fs::read(fixture(name)).unwrap();
        let path = scratch("cut", name);
        let step = (original.len() / 40).max(1);
        let mut cuts: Vec<usize> = (0..original.len()).step_by(step).collect();
        cuts.extend([1, 12, 13, 20, 4096, 4200, original.len() - 1]);
        for cut in cuts {
            std::fs::write(&path, &original[..cut]).unwrap();
            let result = read_all(&path);
            if name.ends_with(".bag") || cut < 100 {
                // A bag's index is at its end: every cut bag is refused at open.
                let err = result.expect_err(&format!("{name} cut at {cut} read"));
                let text = err.to_string();
                assert!(text.contains(&path.display().to_string()), "{text}");
                if name.ends_with(".bag") && cut > 4096 {
                    assert!(matches!(err.kind(), RecordingErrorKind::Truncated(_)), "{name} cut at {cut}: {text}");
                }
            } else if let Err(err) = result {
                assert!(err.to_string().contains(&path.display().to_string()), "{err}");
            }
        }
        std::fs::remove_file(&path).unwrap();
    }
}

#[test]
fn flipped_bytes_never_panic() {
    let mut rng = SeededRng::new(0x0435);
    for name in FIXTURES {
        let original = std::fs::read(fixture(name)).unwrap();
        let path = scratch("flip", name);
        let (mut refused, mut read) = (0, 0);
        for _ in 0..120 {
            let mut bytes = original.clone();
            // One to three bytes, biased to the first 8 KiB where the headers, connection
            // records, the first chunk's messages and the SQLite schema are.
            for _ in 0..1 + rng.below(3) {
                let limit = if rng.chance(0.6) { bytes.len().min(8192) } else { bytes.len() };
                let at = rng.below(limit);
                bytes[at] ^= 1 << rng.below(8);
            }
            std::fs::write(&path, &bytes).unwrap();
            match read_all(&path) {
                Ok(_) => read += 1,
                Err(e) => {
                    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
                    refused += 1;
                }
            }
        }
        // Not every flip matters (padding, descriptions), but many must be noticed.
        assert!(refused > 0 && read > 0, "{name}: {refused} refused, {read} read");
        std::fs::remove_file(&path).unwrap();
    }
}

#[test]
fn an_unclosed_bag_is_reported_as_such() {
    let mut bytes = std::fs::read(fixture("d435_sdk255_lz4.bag")).unwrap();
    let at = find(&bytes[..4096], b"index_pos=")[0] + b"index_pos=".len();
    bytes[at..at + 8].copy_from_slice(&0u64.to_le_bytes());
    let path = scratch("unclosed", "d435.bag");
    std::fs::write(&path, &bytes).unwrap();
    let err = DepthRecording::open(&path).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::Truncated(_)), "{err}");
    assert!(err.to_string().contains("not closed"), "{err}");
}

#[test]
fn a_bag_without_camera_info_names_the_missing_topic() {
    // Rename the depth camera_info topic everywhere (connection records in the chunk and index).
    let mut bytes = std::fs::read(fixture("d435_sdk255_none.bag")).unwrap();
    let topic = b"/device_0/sensor_1/Depth_0/info/camera_info";
    let hits = find(&bytes, topic);
    assert!(hits.len() >= 2);
    for at in hits {
        bytes[at + topic.len() - 1] = b'X';
    }
    let path = scratch("noinfo", "d435.bag");
    std::fs::write(&path, &bytes).unwrap();
    let err = DepthRecording::open(&path).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::TopicMissing(_)), "{err}");
    assert!(err.to_string().contains("/device_0/sensor_1/Depth_0/info/camera_info"), "{err}");
}

#[test]
fn a_bag_frame_with_the_wrong_encoding_or_size_is_refused() {
    let original = std::fs::read(fixture("d435_sdk255_none.bag")).unwrap();
    // The depth image message: "mono16" as a length-prefixed string, then is_bigendian, step.
    let enc = find(&original, b"\x06\x00\x00\x00mono16\x00\x50\x03\x00\x00");
    assert_eq!(enc.len(), 1);
    let path = scratch("enc", "d435.bag");

    let mut bytes = original.clone();
    bytes[enc[0] + 4..enc[0] + 10].copy_from_slice(b"bgra16");
    std::fs::write(&path, &bytes).unwrap();
    let err = DepthRecording::open(&path).unwrap_err();
    assert!(err.to_string().contains("bgra16"), "{err}");

    // Width 424 -> 423 (just before the encoding): the intrinsics say 424.
    let mut bytes = original.clone();
    let width_at = enc[0] - 4;
    assert_eq!(&bytes[width_at..width_at + 4], &424u32.to_le_bytes());
    bytes[width_at..width_at + 4].copy_from_slice(&423u32.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = DepthRecording::open(&path).unwrap_err();
    assert!(err.to_string().contains("423x240"), "{err}");

    // Step 848 -> 1000: the pixel data is too short for 240 rows of it.
    let mut bytes = original;
    let step_at = enc[0] + 11;
    bytes[step_at..step_at + 4].copy_from_slice(&1000u32.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let rec = DepthRecording::open(&path).unwrap();
    let err = rec.frame(0).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::Frame { frame: 0, .. }), "{err}");
    assert!(err.to_string().contains("240 rows x 1000 bytes"), "{err}");
}

/// A scratch copy of a db3 fixture edited with SQL.
fn edited_db3(name: &str, tag: &str, sql: &str) -> PathBuf {
    let path = scratch(tag, name);
    std::fs::copy(fixture(name), &path).unwrap();
    let db = rusqlite::Connection::open(&path).unwrap();
    db.execute_batch(sql).unwrap();
    drop(db);
    path
}

#[test]
fn db3_without_camera_info_or_metadata() {
    let path = edited_db3("d435_sdk259_png.db3", "noinfo", "DELETE FROM topics WHERE name LIKE '%camera_info';");
    let err = DepthRecording::open(&path).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::TopicMissing(_)), "{err}");
    assert!(err.to_string().contains("/device_0/sensor_0/Depth_0/image/camera_info"), "{err}");

    // Without the per-frame camera_info, the text stream info gives the same intrinsics.
    let reference = DepthRecording::open(fixture("d435_sdk259_png.db3")).unwrap();
    let path = edited_db3("d435_sdk259_png.db3", "textinfo", "DELETE FROM topics WHERE name LIKE '%image/camera_info';");
    let rec = DepthRecording::open(&path).unwrap();
    let (a, b) = (rec.intrinsics(), reference.intrinsics());
    assert_eq!((a.width_px, a.height_px), (b.width_px, b.height_px));
    assert!((a.fx_px - b.fx_px).abs() < 1e-3 && (a.ppy_px - b.ppy_px).abs() < 1e-3, "{a:?} vs {b:?}");

    // Without metadata, frames fall back to recording time and position numbers.
    let path = edited_db3("d435_sdk259_png.db3", "nometa", "DELETE FROM topics WHERE name LIKE '%image/metadata';");
    let rec = DepthRecording::open(&path).unwrap();
    let numbers: Vec<u64> = rec.frame_infos().iter().map(|f| f.frame_number).collect();
    assert_eq!(numbers, vec![0, 1, 2, 3, 4]);
    assert!(rec.timestamps().zip(reference.timestamps()).all(|(a, b)| a != b));
    assert!(rec.timestamps().collect::<Vec<_>>().windows(2).all(|w| w[0] <= w[1]));
    assert_eq!(rec.frame(2).unwrap().z16, reference.frame(2).unwrap().z16);
}

#[test]
fn db3_damaged_depth_payloads() {
    let topic = "(SELECT id FROM topics WHERE name LIKE '%compressedDepth')";
    // Overwrite bytes inside the PNG (past the CDR header, the format string and ConfigHeader).
    let path = edited_db3(
        "d435_sdk259_png.db3",
        "png",
        &format!(
            "UPDATE messages SET data = CAST(substr(data, 1, 200) || zeroblob(40) || substr(data, 241) AS BLOB) \
             WHERE topic_id = {topic};"
        ),
    );
    let rec = DepthRecording::open(&path).unwrap();
    let err = rec.frame(3).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::Frame { frame: 3, .. }), "{err}");
    assert!(err.to_string().contains("PNG"), "{err}");

    // Cut messages.
    let path = edited_db3(
        "d435_sdk259_png.db3",
        "cutmsg",
        &format!("UPDATE messages SET data = substr(data, 1, 1000) WHERE topic_id = {topic};"),
    );
    let err = DepthRecording::open(&path).unwrap().frame(0).unwrap_err();
    assert!(err.to_string().contains("compressedDepth"), "{err}");

    // A codec this reader does not decode.
    let path = edited_db3(
        "d435_sdk259_png.db3",
        "rvl",
        &format!(
            "UPDATE messages SET data = CAST(replace(CAST(data AS TEXT), 'compressedDepth png', \
             'compressedDepth rvl') AS BLOB) WHERE topic_id = {topic};"
        ),
    );
    let err = DepthRecording::open(&path).unwrap().frame(0).unwrap_err();
    assert!(err.to_string().contains("RVL"), "{err}");

    // A raw image whose pixel data was cut.
    let path = edited_db3(
        "d435_sdk259_raw.db3",
        "rawcut",
        "UPDATE messages SET data = substr(data, 1, 5000) \
         WHERE topic_id = (SELECT id FROM topics WHERE name LIKE '%Depth_0/image/data');",
    );
    let err = DepthRecording::open(&path).unwrap().frame(0).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::Message { .. }), "{err}");
    assert!(err.to_string().contains("data announces 203520 elements"), "{err}");
}

#[test]
fn files_that_are_not_recordings() {
    let path = scratch("text", "notes.bag");
    std::fs::write(&path, "hello, this is not a bag\n").unwrap();
    let err = DepthRecording::open(&path).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::UnknownFormat(_)), "{err}");
    assert!(err.to_string().contains("#ROSBAG V2.0"), "{err}");

    let missing = scratch("missing", "nothing.db3");
    let err = DepthRecording::open(&missing).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::Io(_)), "{err}");
    assert!(err.to_string().contains("nothing.db3"), "{err}");

    // A SQLite database that is not a rosbag2 file.
    let path = scratch("plain", "plain.db3");
    let _ = std::fs::remove_file(&path);
    rusqlite::Connection::open(&path).unwrap().execute_batch("CREATE TABLE t(x INTEGER);").unwrap();
    let err = DepthRecording::open(&path).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::Sqlite(_)), "{err}");
    assert!(err.to_string().contains("topics"), "{err}");

    // A rosbag2 file without depth.
    let path = edited_db3("d435_sdk259_raw.db3", "nodepth", "DELETE FROM topics WHERE name LIKE '%Depth_0/image/data';");
    let err = DepthRecording::open(&path).unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::NoDepthStream(_)), "{err}");
    assert!(err.to_string().contains("/device_0/sensor_0/Color_0/image/data"), "{err}");
}
