//! Every channel type written and read back: depth bit-exact, JSON channels equal, Foxglove
//! messages decodable by the Foxglove conventions (base64 bytes, 16UC1, packed point fields),
//! schemas and encodings as Foxglove expects them, session metadata kept.

#![allow(clippy::float_cmp, reason = "values read back must be bit-identical to those written")]

mod recording_support;

use glam::{Quat, Vec3};
use serde_json::Value;

use dorsal_core::control::mode::{Mode, ModeCause, ModeEvent};
use dorsal_core::control::trial::TrialSummary;
use dorsal_core::decision::{
    DecisionFilter, DecisionParams, FilterParams, FilteredDecision, GraspDecision, decide,
};
use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::geometry::{Isometry3, UnitVec3};
use dorsal_core::perception::aimed_face::AimedFace;
use dorsal_core::perception::model_select::ModelFit;
use dorsal_core::perception::pipeline::{SegmentSummary, StageTimings, TargetSummary};
use dorsal_core::rng::SeededRng;
use dorsal_core::shapes::{Cuboid, Cylinder, ModelKind, Primitive, Sphere};
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::channels::{JSON_ENCODING, JSONSCHEMA_ENCODING, Z16_ENCODING};
use dorsal_drivers::recording::foxglove::{self, CLOUD_POINT_STRIDE, base64_decode};
use dorsal_drivers::recording::{
    Bookmark, Channel, CropBoxMarker, DecisionRecord, DepthFilter, Frame, LogOutcome, ParamChange,
    PerceptionRecord, SceneMarkers, SegmentedCloud, SessionInfo, SessionReader, SessionWriter,
    TransformRecord, TrialEvent, TrialEventKind, WriterParams,
};
use recording_support::*;

fn info() -> SessionInfo {
    let mut s = SessionInfo {
        session: "S01-roundtrip".into(),
        subject: "P07".into(),
        description: "round trip of every channel".into(),
        started_at: "2024-05-01T10:00:00Z".into(),
        ..SessionInfo::default()
    };
    s.extra.insert("seed".into(), "42".into());
    s
}

fn cylinder() -> Cylinder {
    Cylinder {
        center_m: Vec3::new(0.01, 0.0, 0.22),
        axis: UnitVec3::new(Vec3::new(0.0, 1.0, 0.1)).expect("axis"),
        radius_m: 0.035,
        length_m: 0.12,
    }
}

fn cuboid() -> Cuboid {
    Cuboid {
        center_m: Vec3::new(0.0, 0.01, 0.25),
        axes: [UnitVec3::X, UnitVec3::Y, UnitVec3::Z],
        dims_m: [0.06, 0.10, 0.04],
    }
}

fn face() -> AimedFace {
    AimedFace {
        normal_axis: 2,
        center_m: Vec3::new(0.0, 0.01, 0.23),
        normal: UnitVec3::new(Vec3::new(0.0, 0.0, -1.0)).expect("normal"),
        length_axis: UnitVec3::Y,
        width_axis: UnitVec3::X,
        length_m: 0.10,
        width_m: 0.06,
        hit_m: Vec3::new(0.001, 0.002, 0.23),
    }
}

fn perception(t: Timestamp) -> PerceptionRecord {
    let fit = |primitive, score| ModelFit {
        primitive,
        score,
        inlier_fraction: score,
        inliers: 900,
        rms_m: 0.0007,
        cuboid_faces: 0,
    };
    PerceptionRecord {
        timestamp: t,
        frame_index: 4,
        produced_at: Some(Timestamp::from_ns(t.as_ns() + 40_000_000)),
        wrist_rad: 0.25,
        socket_from_camera: Isometry3::new(Quat::from_rotation_z(0.25), Vec3::new(0.0, -0.03, 0.01)),
        seed: 0x1234_5678_9abc,
        source: "pipeline".into(),
        truth: None,
        truth_face: None,
        params_generation: 2,
        decision_error: None,
        segments: vec![
            SegmentSummary { label: 3, points: 1200, centroid_m: Vec3::new(0.0, 0.0, 0.22) },
            SegmentSummary { label: 8, points: 300, centroid_m: Vec3::new(0.05, 0.02, 0.3) },
        ],
        target: Some(TargetSummary {
            segment: 0,
            label: 3,
            points: 1200,
            centroid_m: Vec3::new(0.0, 0.0, 0.22),
            aim_distance_m: 0.004,
        }),
        fits: vec![
            fit(Primitive::Sphere(Sphere::new(Vec3::new(0.0, 0.0, 0.23), 0.04).expect("sphere")), 0.41),
            fit(Primitive::Cylinder(cylinder()), 0.93),
            fit(Primitive::Cuboid(cuboid()), 0.55),
        ],
        chosen: Some(ModelKind::Cylinder),
        face: Some(face()),
        timings: StageTimings {
            crop_ms: 0.4,
            voxel_ms: 2.0,
            segment_ms: 31.5,
            target_ms: 0.1,
            fit_ms: 22.0,
            total_ms: 56.0,
        },
    }
}

mod erased {
    /// Serialises anything to JSON bytes (lets a closure take different record types).
    pub trait Ser {
        fn value(&self) -> Vec<u8>;
    }
    impl<T: serde::Serialize> Ser for T {
        fn value(&self) -> Vec<u8> {
            serde_json::to_vec(self).expect("serialisable")
        }
    }
}

#[test]
fn every_channel_round_trips() {
    let path = temp_path("roundtrip");
    let writer = SessionWriter::create(&path, info()).expect("create");
    let mut rng = SeededRng::new(7);

    // Depth: five frames, the depth unit changes at the fourth (a second camera-info record).
    let mut frames = Vec::new();
    for i in 0..5u64 {
        let mut f = synthetic_depth(&mut rng, i, Timestamp::from_ns(1_000_000 + i * DEPTH_PERIOD_NS));
        f.z16[0] = 65535;
        f.z16[1] = 1;
        if i >= 3 {
            f.depth_unit_m = 0.000_25;
        }
        frames.push(f);
    }
    for f in &frames {
        assert_eq!(writer.log_depth(f.clone()), LogOutcome::Queued);
    }

    let hands: Vec<_> = (0..10).map(hand_state).collect();
    let emgs: Vec<_> = (0..10).map(emg).collect();
    let cmds: Vec<_> = (0..10).map(command).collect();
    for i in 0..10 {
        writer.log_hand_state(&hands[i]);
        writer.log_emg(&emgs[i]);
        writer.log_command(&cmds[i]);
    }

    let t_perc = Timestamp::from_ns(40_000_000);
    let perc = perception(t_perc);
    writer.log_perception(&perc);

    let range = WristRange::default();
    let socket_from_cam = socket_from_camera(0.3, &range, &CameraMount::default());
    let decision =
        decide(&Primitive::Cylinder(cylinder()), None, &socket_from_cam, &DecisionParams::default())
            .expect("decision");
    assert!(!decision.path.is_empty());
    let filtered = DecisionFilter::new(FilterParams::default(), range).push(t_perc, &decision);
    writer.log_decision_raw(t_perc, &decision);
    writer.log_decision_filtered(t_perc, &filtered);

    let mode = ModeEvent {
        timestamp: Timestamp::from_ns(50_000_000),
        from: Mode::Autonomous,
        to: Mode::Volitional,
        cause: ModeCause::ExtensionCommand,
        hand: Some(hands[5]),
    };
    writer.log_mode_event(&mode);
    let released = ModeEvent {
        timestamp: Timestamp::from_ns(60_000_000),
        from: Mode::Holding,
        to: Mode::Released,
        cause: ModeCause::ContactReleased { contact_lost_at: Timestamp::from_ns(59_000_000) },
        hand: None,
    };
    writer.log_mode_event(&released);

    let param = ParamChange {
        timestamp: Timestamp::from_ns(55_000_000),
        name: "decision.size_offset_mm".into(),
        old: serde_json::json!(30.0),
        new: serde_json::json!(25.0),
        source: "gui".into(),
    };
    writer.log_param_change(&param);
    let trial_start = TrialEvent {
        timestamp: Timestamp::from_ns(45_000_000),
        trial: 3,
        kind: TrialEventKind::Start,
        object: Some("07".into()),
        summary: None,
        note: String::new(),
    };
    let trial_end = TrialEvent {
        timestamp: Timestamp::from_ns(65_000_000),
        kind: TrialEventKind::End,
        summary: Some(TrialSummary {
            started_at: Some(Timestamp::from_ns(45_000_000)),
            tat_secs: Some(0.014),
            takeovers: 1,
            ..TrialSummary::default()
        }),
        note: "clean grasp".into(),
        ..trial_start.clone()
    };
    writer.log_trial_event(&trial_start);
    writer.log_trial_event(&trial_end);
    writer.log_bookmark(Timestamp::from_ns(61_000_000), "thumb hit the rim");

    let cloud = SegmentedCloud {
        timestamp: t_perc,
        frame: Frame::Camera,
        points_m: vec![
            Vec3::new(0.01, 0.02, 0.2),
            Vec3::NAN,
            Vec3::new(-0.03, 0.0, 0.25),
            Vec3::new(0.0, 0.0, 0.3),
        ],
        labels: vec![3, 3, 8],
        target_label: Some(3),
    };
    writer.log_cloud(cloud.clone());
    let scene = SceneMarkers {
        timestamp: t_perc,
        frame: Frame::Camera,
        primitive: Some(Primitive::Cuboid(cuboid())),
        crop_box: Some(CropBoxMarker {
            min_m: Vec3::new(-0.075, -0.075, 0.115),
            max_m: Vec3::new(0.075, 0.075, 0.365),
        }),
        face: Some(face()),
    };
    writer.log_scene(scene);
    writer.log_scene(SceneMarkers {
        timestamp: Timestamp::from_ns(41_000_000),
        primitive: None,
        crop_box: None,
        face: None,
        frame: Frame::Camera,
    });
    let tf_world = TransformRecord {
        timestamp: t_perc,
        parent: Frame::World,
        child: Frame::Socket,
        parent_from_child: Isometry3::new(Quat::from_rotation_x(0.2), Vec3::new(0.3, 0.1, 0.9)),
    };
    let tf_cam = TransformRecord {
        timestamp: t_perc,
        parent: Frame::Socket,
        child: Frame::Camera,
        parent_from_child: socket_from_cam,
    };
    writer.log_transform(tf_world);
    writer.log_transform(tf_cam);
    // A JSON value on the depth channel is refused, not written.
    assert_eq!(writer.write_json(Channel::DepthZ16, t_perc, &1u8), LogOutcome::EncodeFailed);

    let stats = writer.finish().expect("finish");
    assert_eq!(stats.dropped_full, 0);
    assert_eq!(stats.encode_errors, 1);
    assert_eq!(stats.written, stats.queued);
    assert_eq!(stats.failure, None);

    let r = SessionReader::open(&path).expect("open");
    assert!(r.is_intact(), "{:?}", r.recovery());
    assert_eq!(r.session_info(), Some(&info()));

    // Depth, bit-exact, and the camera info written on change.
    let back = r.depth_frames().expect("depth");
    assert_eq!(back.len(), frames.len());
    for (a, b) in back.iter().zip(&frames) {
        assert_eq!(a.z16, b.z16);
        assert_eq!(a.depth_unit_m.to_bits(), b.depth_unit_m.to_bits());
        assert_eq!(a, b);
    }
    let infos = r.camera_infos().expect("camera info");
    assert_eq!(infos.len(), 2);
    assert_eq!(infos[1].timestamp, frames[3].timestamp);
    assert_eq!(infos[1].depth_unit_m, 0.000_25);

    assert_eq!(r.hand_states().expect("hand"), hands);
    assert_eq!(r.emg().expect("emg"), emgs);
    assert_eq!(r.commands().expect("commands"), cmds);
    // Records holding unit vectors: the stored JSON is exactly the serialised value; decoding
    // renormalises `UnitVec3` (its `Deserialize` goes through `UnitVec3::new`), which may move
    // the last bit, so typed values are compared through their JSON.
    let stored = |c: Channel| -> Vec<Vec<u8>> { r.messages(c).map(|m| m.expect("message").data).collect() };
    let as_json = |v: &dyn erased::Ser| v.value();
    assert_eq!(stored(Channel::Perception), vec![as_json(&perc)]);
    let typed = r.perception().expect("perception");
    assert_eq!(typed.len(), 1);
    assert_eq!((typed[0].chosen, typed[0].fits.len(), typed[0].timings), (perc.chosen, 3, perc.timings));
    let raw_rec = DecisionRecord { timestamp: t_perc, decision: decision.clone() };
    assert_eq!(stored(Channel::DecisionRaw), vec![as_json(&raw_rec)]);
    let raw: Vec<DecisionRecord<GraspDecision>> = r.json(Channel::DecisionRaw).expect("raw decisions");
    assert_eq!(raw[0].decision.path, decision.path);
    assert_eq!(raw[0].decision.size_mm, decision.size_mm);
    let filt: Vec<DecisionRecord<FilteredDecision>> = r.json(Channel::DecisionFiltered).expect("filtered");
    assert_eq!(filt, vec![DecisionRecord { timestamp: t_perc, decision: filtered }]);
    assert_eq!(r.json::<ModeEvent>(Channel::ControllerMode).expect("modes"), vec![mode, released]);
    assert_eq!(r.json::<ParamChange>(Channel::ParamChange).expect("params"), vec![param]);
    assert_eq!(r.json::<TrialEvent>(Channel::Trial).expect("trials"), vec![trial_start, trial_end]);
    assert_eq!(
        r.bookmarks().expect("bookmarks"),
        vec![Bookmark { timestamp: Timestamp::from_ns(61_000_000), note: "thumb hit the rim".into() }]
    );
    let tfs = r.transforms().expect("tf");
    assert_eq!(tfs.len(), 2);
    assert_eq!((tfs[1].parent, tfs[1].child), (Frame::Socket, Frame::Camera));
    assert!((tfs[1].parent_from_child.translation_m - socket_from_cam.translation_m).length() < 1e-6);

    // Log time = each message's own timestamp.
    for m in r.messages(Channel::HandState) {
        let m = m.expect("message");
        let v: Value = serde_json::from_slice(&m.data).expect("json");
        assert_eq!(v["timestamp"]["ns"].as_u64(), Some(m.log_time.as_ns()));
    }
    let counts = r.message_counts();
    assert_eq!(counts.get("/dorsal/depth/z16"), Some(&5));
    assert_eq!(counts.get("/dorsal/hand/state"), Some(&10));
    assert_eq!(r.count(Channel::FoxgloveScene), 2);
    let (t0, t1) = r.time_range().expect("range");
    assert_eq!(t0, Timestamp::ZERO, "the first hand state");
    assert_eq!(t1, Timestamp::from_ns(90_000_000));

    // Foxglove: the five frames span 44 ms, so at 10 Hz only the first became a RawImage.
    let images: Vec<_> = r.messages(Channel::FoxgloveDepthImage).map(|m| m.expect("image")).collect();
    assert_eq!(images.len(), 1);
    let img: Value = serde_json::from_slice(&images[0].data).expect("json");
    assert_eq!(img["encoding"], "16UC1");
    assert_eq!(img["width"], 424);
    assert_eq!(img["step"], 848);
    assert_eq!(img["frame_id"], "camera");
    assert_eq!(img["timestamp"]["sec"], 0);
    assert_eq!(img["timestamp"]["nsec"], 1_000_000);
    let bytes = base64_decode(img["data"].as_str().expect("data")).expect("base64");
    let counts16: Vec<u16> = bytes.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect();
    assert_eq!(counts16, frames[0].z16);
    let cal: Value = serde_json::from_slice(
        &r.messages(Channel::FoxgloveCalibration).next().expect("cal").expect("cal").data,
    )
    .expect("json");
    assert_eq!(cal["K"][0].as_f64().map(|v| v as f32), Some(frames[0].intrinsics.fx_px));
    assert_eq!(cal["K"][5].as_f64().map(|v| v as f32), Some(frames[0].intrinsics.ppy_px));

    let pc: Value =
        serde_json::from_slice(&r.messages(Channel::FoxgloveCloud).next().expect("pc").expect("pc").data)
            .expect("json");
    assert_eq!(pc["point_stride"], CLOUD_POINT_STRIDE);
    let data = base64_decode(pc["data"].as_str().expect("data")).expect("base64");
    assert_eq!(data.len(), 3 * CLOUD_POINT_STRIDE, "the NaN point is left out");
    let f = |o: usize| f32::from_le_bytes([data[o], data[o + 1], data[o + 2], data[o + 3]]);
    assert_eq!((f(0), f(4), f(8)), (0.01, 0.02, 0.2));
    assert_eq!(data[15], 255, "target segment opaque");
    assert_eq!(u32::from_le_bytes([data[36], data[37], data[38], data[39]]), 8);
    assert_eq!(u32::from_le_bytes([data[56], data[57], data[58], data[59]]), SegmentedCloud::UNLABELLED);
    assert_eq!(&data[52..55], &foxglove::segment_color(SegmentedCloud::UNLABELLED));

    let scenes: Vec<Value> = r
        .messages(Channel::FoxgloveScene)
        .map(|m| serde_json::from_slice(&m.expect("scene").data).expect("json"))
        .collect();
    let ids: Vec<&str> = scenes[0]["entities"]
        .as_array()
        .expect("entities")
        .iter()
        .map(|e| e["id"].as_str().unwrap_or(""))
        .collect();
    assert_eq!(ids, ["primitive", "crop_box", "aimed_face"]);
    assert_eq!(scenes[0]["entities"][0]["cubes"][0]["size"]["y"].as_f64().map(|v| v as f32), Some(0.10));
    assert_eq!(scenes[0]["entities"][1]["lines"][0]["points"].as_array().map(Vec::len), Some(24));
    assert_eq!(scenes[1]["entities"].as_array().map(Vec::len), Some(0));
    assert_eq!(scenes[1]["deletions"].as_array().map(Vec::len), Some(3));

    // Schemas and encodings as Foxglove expects them, straight from the MCAP summary.
    let file = std::fs::read(&path).expect("read");
    let summary = mcap::Summary::read(&file).expect("summary").expect("has a summary");
    for c in Channel::ALL {
        let ch = summary.channels.get(&c.id()).expect("channel");
        assert_eq!(ch.topic, c.topic());
        match c.schema() {
            Some(_) => {
                assert_eq!(ch.message_encoding, JSON_ENCODING);
                let s = ch.schema.as_ref().expect("schema");
                assert_eq!(s.encoding, JSONSCHEMA_ENCODING);
                assert_eq!(s.name, c.spec().schema_name);
                let parsed: Value = serde_json::from_slice(&s.data).expect("schema is JSON");
                assert_eq!(parsed["type"], "object");
            }
            None => {
                assert_eq!(ch.message_encoding, Z16_ENCODING);
                assert!(ch.schema.is_none());
            }
        }
    }
    let names: Vec<String> = summary.schemas.values().map(|s| s.name.clone()).collect();
    for n in [
        "foxglove.RawImage",
        "foxglove.CameraCalibration",
        "foxglove.PointCloud",
        "foxglove.SceneUpdate",
        "foxglove.FrameTransform",
    ] {
        assert!(names.iter().any(|s| s == n), "{n} missing");
    }
    let chunk = summary.chunk_indexes.first().expect("chunks");
    let header_compression = {
        let start = chunk.chunk_start_offset as usize + 9;
        match mcap::parse_record(0x06, &file[start..(chunk.chunk_start_offset + chunk.chunk_length) as usize])
        {
            Ok(mcap::records::Record::Chunk { header, .. }) => header.compression,
            other => panic!("not a chunk: {other:?}"),
        }
    };
    assert_eq!(header_compression, "zstd");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn foxglove_images_follow_their_interval_and_can_be_switched_off() {
    let mut rng = SeededRng::new(3);
    let frames: Vec<_> =
        (0..90u64).map(|i| synthetic_depth(&mut rng, i, Timestamp::from_ns(i * DEPTH_PERIOD_NS))).collect();
    let cases = [
        (Some(100_000_000), 10, DepthFilter::DeltaPlanes),
        (Some(0), 90, DepthFilter::Raw),
        (None, 0, DepthFilter::Raw),
    ];
    for (interval, expected, depth_filter) in cases {
        let path = temp_path(&format!("fox-interval-{expected}"));
        let params =
            WriterParams { foxglove_image_interval_ns: interval, depth_filter, ..WriterParams::default() };
        let w = SessionWriter::create_with(&path, SessionInfo::default(), params).expect("create");
        for f in &frames {
            assert_eq!(w.log_depth(f.clone()), LogOutcome::Queued);
        }
        w.finish().expect("finish");
        let r = SessionReader::open(&path).expect("open");
        assert_eq!(r.count(Channel::FoxgloveDepthImage), expected, "interval {interval:?}");
        assert_eq!(r.count(Channel::FoxgloveCalibration), expected);
        assert_eq!(r.count(Channel::DepthZ16), 90);
        assert_eq!(r.count(Channel::CameraInfo), 1);
        assert!(r.depth_frames().expect("depth") == frames, "{depth_filter:?} is not bit-exact");
        let _ = std::fs::remove_file(&path);
    }
}

#[test]
fn bad_files_and_params_are_errors_not_panics() {
    let path = temp_path("not-mcap");
    std::fs::write(&path, b"hello, this is not an MCAP file").expect("write");
    let e = SessionReader::open(&path).expect_err("not mcap");
    assert!(e.to_string().contains("not an MCAP file"), "{e}");
    std::fs::write(&path, b"\x89MC").expect("write");
    assert!(SessionReader::open(&path).is_err());
    assert!(SessionReader::open(temp_path("does-not-exist")).is_err());
    let bad = WriterParams { zstd_level: 0, ..WriterParams::default() };
    let e = SessionWriter::create_with(temp_path("bad-params"), SessionInfo::default(), bad)
        .expect_err("bad level");
    assert!(e.to_string().contains("zstd_level"), "{e}");
    let e = SessionWriter::create(std::env::temp_dir().join("no/such/dir/x.mcap"), SessionInfo::default())
        .expect_err("no dir");
    assert!(e.to_string().contains("x.mcap"), "{e}");
    let _ = std::fs::remove_file(&path);
}
