//! The RealSense readers against recordings written by librealsense itself (pyrealsense2 2.55.1
//! for `.bag`, 2.59.1 for `.db3`; `tools/realsense_fixtures.py`). Every expected value comes from
//! the JSON sidecar the generator wrote after playing the file back through librealsense.

#![allow(clippy::unwrap_used, reason = "test helpers: a panic is a failed test, as clippy.toml allows in #[test]s")]

use std::path::PathBuf;

use dorsal_drivers::realsense::{
    DepthRecording, DepthUnitSource, RecordingErrorKind, RecordingFormat, StreamId, db3::Db3Recording,
    db3::ImageStorage,
};
use serde_json::Value;

const FIXTURES: [&str; 4] = ["d435_sdk255_lz4.bag", "d435_sdk255_none.bag", "d435_sdk259_png.db3", "d435_sdk259_raw.db3"];

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/realsense").join(name)
}

fn sidecar(name: &str) -> Value {
    let json = fixture(name).with_extension("json");
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
}

fn u64_of(v: &Value) -> u64 {
    v.as_u64().unwrap()
}

#[test]
fn every_fixture_matches_its_sidecar() {
    for name in FIXTURES {
        let expect = sidecar(name);
        let rec = DepthRecording::open(fixture(name)).unwrap_or_else(|e| panic!("{e}"));
        let format = if name.ends_with(".bag") { RecordingFormat::Ros1Bag } else { RecordingFormat::Ros2Db3 };
        assert_eq!(rec.format(), format, "{name}");
        let sensor = u64_of(&expect["depth_topic_sensor"]) as u32;
        assert_eq!(rec.stream(), StreamId { device: 0, sensor, stream: 0 }, "{name}");
        assert_eq!(rec.summary().depth_streams, vec![rec.stream()], "{name}");

        let k = rec.intrinsics();
        assert_eq!(k.width_px as u64, u64_of(&expect["width_px"]), "{name}");
        assert_eq!(k.height_px as u64, u64_of(&expect["height_px"]), "{name}");
        // The SDK stores float32; the sidecar holds that float32 widened to f64.
        for (got, key) in [(k.fx_px, "fx_px"), (k.fy_px, "fy_px"), (k.ppx_px, "ppx_px"), (k.ppy_px, "ppy_px")] {
            let want = expect[key].as_f64().unwrap() as f32;
            assert!((got - want).abs() <= 1e-4, "{name}: {key} = {got}, librealsense reads {want}");
        }
        let unit = expect["depth_unit_m"].as_f64().unwrap() as f32;
        assert!((rec.depth_unit_m() - unit).abs() < 1e-9, "{name}: depth unit {}", rec.depth_unit_m());
        assert_eq!(rec.summary().depth_unit_source, DepthUnitSource::Recorded, "{name}");

        let frames = expect["frames"].as_array().unwrap();
        assert_eq!(rec.frame_count() as u64, u64_of(&expect["frame_count"]), "{name}");
        assert_eq!(rec.frame_count(), frames.len(), "{name}");
        let decoded: Vec<_> = rec.iter().collect::<Result<_, _>>().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(decoded.len(), frames.len());
        for (n, (frame, want)) in decoded.iter().zip(frames).enumerate() {
            let info = rec.frame_infos()[n];
            assert_eq!(info.frame_number, u64_of(&want["frame_number"]), "{name} frame {n}");
            assert_eq!(frame.frame_index, info.frame_number);
            let want_ns = u64_of(&want["timestamp_ns"]) as i128;
            // bag: the SDK's ROS time (s, ns); db3: the metadata's ms with 6 decimals.
            assert!((info.timestamp.as_ns() as i128 - want_ns).abs() <= 2, "{name} frame {n}: {:?}", info.timestamp);
            assert_eq!(frame.timestamp, info.timestamp);
            assert_eq!(frame.intrinsics, k);
            assert_eq!(frame.depth_unit_m.to_bits(), rec.depth_unit_m().to_bits());

            let sum: u64 = frame.z16.iter().map(|&c| u64::from(c)).sum();
            let weighted: u64 = frame.z16.iter().enumerate().map(|(i, &c)| (i as u64 + 1) * u64::from(c)).sum();
            let nonzero = frame.z16.iter().filter(|&&c| c != 0).count() as u64;
            assert_eq!(sum, u64_of(&want["sum"]), "{name} frame {n}: sum");
            assert_eq!(weighted, u64_of(&want["weighted_sum"]), "{name} frame {n}: weighted sum");
            assert_eq!(nonzero, u64_of(&want["nonzero_count"]), "{name} frame {n}: nonzero");
            for s in want["samples"].as_array().unwrap() {
                let (u, v, c) = (u64_of(&s[0]) as u32, u64_of(&s[1]) as u32, u64_of(&s[2]) as u16);
                assert_eq!(frame.z16[(v * k.width_px + u) as usize], c, "{name} frame {n} pixel ({u}, {v})");
                let m = frame.depth_m(u, v);
                assert_eq!(m, (c != 0).then(|| f32::from(c) * rec.depth_unit_m()));
            }
            // Random access gives the same frame as iteration.
            assert_eq!(&rec.frame(n).unwrap(), frame, "{name} frame {n}");
        }
        let past = rec.frame(rec.frame_count()).unwrap_err();
        assert!(matches!(past.kind(), RecordingErrorKind::FrameOutOfRange { .. }), "{past}");
        assert!(past.to_string().contains(name), "{past}");
    }
}

#[test]
fn both_sdk_generations_deliver_the_same_frames() {
    // The generator pushes the same synthetic frames to both SDKs: the ROS1 LZ4 bag and the ROS2
    // PNG database must decode to identical pixels, times and numbers.
    let bag = DepthRecording::open(fixture("d435_sdk255_lz4.bag")).unwrap();
    let db3 = DepthRecording::open(fixture("d435_sdk259_png.db3")).unwrap();
    assert_eq!(bag.frame_count(), db3.frame_count());
    assert_eq!(bag.intrinsics(), db3.intrinsics());
    assert_eq!(bag.frame_infos(), db3.frame_infos());
    for (a, b) in bag.iter().zip(db3.iter()) {
        assert_eq!(a.unwrap(), b.unwrap());
    }
    // Uncompressed variants (depth behind a colour sensor 0) hold the first of those frames.
    let none = DepthRecording::open(fixture("d435_sdk255_none.bag")).unwrap();
    let raw = DepthRecording::open(fixture("d435_sdk259_raw.db3")).unwrap();
    let first = bag.frame(0).unwrap();
    assert_eq!(none.frame(0).unwrap().z16, first.z16);
    assert_eq!(raw.frame(0).unwrap().z16, first.z16);
    assert_eq!(raw.frame(0).unwrap().timestamp, first.timestamp);
}

#[test]
fn frames_deproject_onto_the_recorded_scene() {
    // The generator's scene: pixels in the top right corner see the tilted plane through
    // (0, 0, 0.40) m with normal (0.2, -0.4, -1); with the recorded intrinsics and depth unit
    // the deprojected points must lie on it within the 1 mm quantisation (plus rounding).
    let rec = DepthRecording::open(fixture("d435_sdk259_png.db3")).unwrap();
    let frame = rec.frame(0).unwrap();
    let cloud = frame.to_point_cloud();
    let n = glam::Vec3::new(0.2, -0.4, -1.0).normalize();
    let d = n.dot(glam::Vec3::new(0.0, 0.0, 0.40));
    let w = frame.intrinsics.width_px as usize;
    let mut checked = 0;
    for v in 0..40 {
        for u in 360..424 {
            let p = cloud.points_m[v * w + u];
            assert!(p.is_finite(), "pixel ({u}, {v}) has no depth");
            // Distance along the ray for 0.5 mm of depth rounding, with slack for the tilt.
            assert!((n.dot(p) - d).abs() < 1.0e-3, "pixel ({u}, {v}) at {p} is off the plane");
            checked += 1;
        }
    }
    assert_eq!(checked, 40 * 64);
    // The left stereo-shadow band has no depth, as generated.
    assert!((0..12).all(|u| frame.depth_m(u, 120).is_none()));
}

#[test]
fn reads_the_stream_asked_for_and_says_which_exist() {
    let path = fixture("d435_sdk255_none.bag");
    let rec = DepthRecording::open_stream(&path, StreamId { device: 0, sensor: 1, stream: 0 }).unwrap();
    assert_eq!(rec.frame_count(), 1);
    let err = DepthRecording::open_stream(&path, StreamId::D435_DEPTH).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err.kind(), RecordingErrorKind::StreamNotFound { .. }), "{text}");
    assert!(text.contains("/device_0/sensor_0/Depth_0") && text.contains("/device_0/sensor_1/Depth_0"), "{text}");

    let err = DepthRecording::open_stream(fixture("d435_sdk259_png.db3"), StreamId { device: 0, sensor: 0, stream: 1 })
        .unwrap_err();
    assert!(matches!(err.kind(), RecordingErrorKind::StreamNotFound { .. }), "{err}");
}

#[test]
fn db3_storage_kinds_are_told_apart() {
    let png = Db3Recording::open(&fixture("d435_sdk259_png.db3"), None).unwrap();
    assert_eq!(png.storage(), ImageStorage::CompressedDepth);
    let raw = Db3Recording::open(&fixture("d435_sdk259_raw.db3"), None).unwrap();
    assert_eq!(raw.storage(), ImageStorage::Raw);
}

#[test]
fn a_rosbag2_folder_opens_through_its_db3() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("rs_folder_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(fixture("d435_sdk259_raw.db3"), dir.join("rec_0.db3")).unwrap();
    std::fs::write(dir.join("metadata.yaml"), "rosbag2_bagfile_information: {}\n").unwrap();
    let rec = DepthRecording::open(&dir).unwrap();
    assert_eq!(rec.frame_count(), 1);
    assert_eq!(rec.path(), dir.join("rec_0.db3"));
    std::fs::copy(fixture("d435_sdk259_png.db3"), dir.join("rec_1.db3")).unwrap();
    let err = DepthRecording::open(&dir).unwrap_err();
    assert!(err.to_string().contains("2 .db3 files"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
