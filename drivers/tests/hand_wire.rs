//! The bridge's wire format: layout, polynomials, round trips, and garbage that must not panic.

#![allow(
    clippy::float_cmp,
    reason = "drives stop exactly at their ends and targets: exactness is under test"
)]

use dorsal_core::hand::{GraspType, VelocityCommand};
use dorsal_core::time::Timestamp;
use dorsal_drivers::hand::wire::{
    self, ByteOrder, DriveRegion, HandCommand, PositionCommand, STATE_LEN, StateDatagram, StateLayout,
    WireError, WireParams, aperture_from_main_drive, decode_command, decode_state, decode_velocity,
    encode_velocity,
};
use proptest::prelude::*;

fn sample_datagram() -> StateDatagram {
    StateDatagram {
        main_drive: 200,
        thumb_drive: 255,
        rotation: 128,
        flexion: 3,
        force_raw: 17,
        grasp_type: GraspType::Lateral,
        aperture_mm: 42,
        pronation_percent: -37,
        flexion_percent: 5,
        force_percent: 50,
        controller_state: [1, 2, 3, 4, 5],
        emg_counts: [0x0102, 856, 0, 1, 2, 3, 4, 5],
        spare: 9,
        overhead: [7, 8, 9],
    }
}

#[test]
fn aperture_polynomials_match_robin_end_points() {
    // Palmar: 160 closed (polynomial -2 mm, clamped to 0), 255 open (110.8 mm, clamped to 110).
    assert_eq!(aperture_from_main_drive(160.0), 0.0);
    assert!((aperture_from_main_drive(255.0) - 110.0).abs() < 1e-4);
    // Lateral: 90 closed (0.07 mm), 0 open (0.9855 * 70 = 68.99 mm).
    assert!((aperture_from_main_drive(90.0) - 0.07).abs() < 1e-3);
    assert!((aperture_from_main_drive(0.0) - 68.985).abs() < 0.01);
    // Mid palmar x = 0.5: 0.6524/16 - 2.4145/8 + 2.1337/4 + 0.6547/2 - 0.0187 = 0.58104 -> 63.91 mm.
    assert!((aperture_from_main_drive(207.5) - 63.914).abs() < 0.01);
    // Transition: closed fingers.
    assert_eq!(aperture_from_main_drive(125.0), 0.0);
    assert_eq!(aperture_from_main_drive(f32::NAN), 0.0);
    // Palmar is monotonic in raw.
    let mut last = -1.0;
    for raw in 160..=255 {
        let a = aperture_from_main_drive(raw as f32);
        assert!(a >= last, "palmar aperture not monotonic at {raw}");
        last = a;
    }
    assert_eq!(DriveRegion::of(90.0), DriveRegion::Lateral);
    assert_eq!(DriveRegion::of(90.5), DriveRegion::Transition);
    assert_eq!(DriveRegion::of(160.0), DriveRegion::Palmar);
}

#[test]
fn emg_block_sits_where_the_layout_says() {
    let d = sample_datagram();
    let le = d.encode(&StateLayout::DORSAL).unwrap();
    assert_eq!(le.len(), STATE_LEN);
    assert_eq!((le[15], le[16]), (0x02, 0x01), "channel 0 little-endian at byte 15");
    assert_eq!(u16::from_le_bytes([le[17], le[18]]), 856);
    assert_eq!(le[31], 9, "spare byte 31 with offset 15");
    assert_eq!(&le[32..35], &[7, 8, 9]);
    assert_eq!(le[5], 1, "lateral");
    assert_eq!(le[7] as i8, -37);

    let robin16 = StateLayout { emg_offset: 16, emg_byte_order: ByteOrder::Big };
    let be = d.encode(&robin16).unwrap();
    assert_eq!((be[16], be[17]), (0x01, 0x02), "channel 0 big-endian at byte 16");
    assert_eq!(be[15], 9, "spare byte 15 with offset 16");
    assert_eq!(StateDatagram::decode(&be, &robin16).unwrap(), d);
    // Read with the wrong layout, the counts differ (or are rejected).
    assert_ne!(StateDatagram::decode(&be, &StateLayout::DORSAL).ok(), Some(d));

    for bad in [14, 17] {
        let layout = StateLayout { emg_offset: bad, emg_byte_order: ByteOrder::Little };
        assert!(matches!(layout.validate(), Err(WireError::OutOfRange { field: "EMG offset", .. })));
        assert!(d.encode(&layout).is_err());
    }
}

#[test]
fn state_decodes_into_physical_units() {
    let params = WireParams::default();
    let mut d = sample_datagram();
    d.pronation_percent = 100;
    d.force_percent = 100;
    d.main_drive = 120;
    let t = Timestamp::from_secs(2.0);
    let s = d.to_hand_state(&params, t);
    assert!((s.wrist_rad - 160f32.to_radians()).abs() < 1e-5, "robin: +100 % = 160 deg");
    assert!((s.grip_force_n - 60.0).abs() < 1e-4, "lateral 100 % = 60 N");
    assert!(s.thumb_in_transition);
    assert_eq!(s.aperture_mm, 0.0);
    assert_eq!(s.timestamp, t);
    assert_eq!(s.emg_counts, d.emg_counts);
    // Paper range -70..90 deg is representable: -43.75 % .. 56.25 %.
    assert_eq!(params.wrist_percent(90f32.to_radians()), 56);
    assert_eq!(params.wrist_percent((-70f32).to_radians()), -44);
    assert_eq!(params.wrist_percent(f32::NAN), 0);
    assert_eq!(params.wrist_percent(10.0), 100);

    d.grasp_type = GraspType::Palmar;
    d.main_drive = 255;
    d.force_percent = 50;
    let bytes = d.encode(&params.layout).unwrap();
    let s = decode_state(&bytes, &params, t).unwrap();
    assert!((s.grip_force_n - 35.0).abs() < 1e-4, "palmar 50 % = 35 N");
    assert!((s.aperture_mm - 110.0).abs() < 1e-4);
    assert!(!s.thumb_in_transition);
}

#[test]
fn impossible_state_values_are_named_errors() {
    let layout = StateLayout::DORSAL;
    let good = sample_datagram().encode(&layout).unwrap();
    let cases: [(usize, u8, &str); 5] = [
        (5, 2, "grasp type (byte 5)"),
        (7, 101, "pronation percent (byte 7)"),
        (8, (-101i8) as u8, "flexion percent (byte 8)"),
        (9, (-1i8) as u8, "force percent (byte 9)"),
        (9, 101, "force percent (byte 9)"),
    ];
    for (at, value, name) in cases {
        let mut b = good;
        b[at] = value;
        match StateDatagram::decode(&b, &layout) {
            Err(WireError::OutOfRange { field, .. }) => assert_eq!(field, name),
            other => panic!("byte {at} = {value}: {other:?}"),
        }
    }
    let mut b = good;
    b[21..23].copy_from_slice(&857u16.to_le_bytes());
    assert!(matches!(StateDatagram::decode(&b, &layout), Err(WireError::OutOfRange { field: "EMG 3", .. })));
    assert!(matches!(
        StateDatagram::decode(&good[..34], &layout),
        Err(WireError::Length { expected: 35, got: 34, .. })
    ));
    let mut long = good.to_vec();
    long.push(0);
    assert!(matches!(StateDatagram::decode(&long, &layout), Err(WireError::Length { got: 36, .. })));
    let mut d = sample_datagram();
    d.force_percent = 120;
    assert!(d.encode(&layout).is_err(), "encode validates too");
}

#[test]
fn velocity_command_bytes() {
    let t = Timestamp::from_ns(5);
    let stop = encode_velocity(&VelocityCommand::stop(t));
    assert_eq!(stop, [1, 0, 0, 0, 0, 0, 0, 0, 0]);
    let cmd = VelocityCommand {
        palmar_close: 1.0,
        supination: 0.5,
        extension: f32::NAN,
        ..VelocityCommand::stop(t)
    };
    let b = encode_velocity(&cmd);
    assert_eq!(b, [1, 255, 0, 0, 0, 0, 128, 0, 0]);
    let back = decode_velocity(&b, t).unwrap();
    assert_eq!(back.palmar_close, 1.0);
    assert!((back.supination - 128.0 / 255.0).abs() < 1e-6);
    assert!(decode_velocity(&b[..8], t).is_err());
    let mut wrong_id = b;
    wrong_id[0] = 3;
    assert_eq!(decode_velocity(&wrong_id, t), Err(WireError::UnknownCommand(Some(3))));
    assert_eq!(decode_command(&[], t), Err(WireError::UnknownCommand(None)));
    assert_eq!(decode_command(&b, t), Ok(HandCommand::Velocity(back)));
}

#[test]
fn position_command_bytes() {
    let p = PositionCommand {
        grasp_type: GraspType::Lateral,
        closure_percent: 40,
        pronation_percent: -20,
        flexion_percent: 0,
    };
    let b = p.encode().unwrap();
    assert_eq!(b, [2, 1, 40, (-20i8) as u8, 0]);
    assert_eq!(decode_command(&b, Timestamp::ZERO), Ok(HandCommand::Position(p)));
    for (at, v) in [(1usize, 2u8), (2, 101), (2, (-1i8) as u8), (3, (-101i8) as u8), (4, 101)] {
        let mut bad = b;
        bad[at] = v;
        assert!(
            matches!(PositionCommand::decode(&bad), Err(WireError::OutOfRange { .. })),
            "byte {at} = {v}"
        );
    }
    assert!(PositionCommand { closure_percent: 101, ..p }.encode().is_err());
    assert!(matches!(PositionCommand::decode(&b[..4]), Err(WireError::Length { .. })));
}

fn any_grasp() -> impl Strategy<Value = GraspType> {
    prop_oneof![Just(GraspType::Palmar), Just(GraspType::Lateral)]
}

fn any_layout() -> impl Strategy<Value = StateLayout> {
    (15usize..=16, prop_oneof![Just(ByteOrder::Little), Just(ByteOrder::Big)])
        .prop_map(|(emg_offset, emg_byte_order)| StateLayout { emg_offset, emg_byte_order })
}

prop_compose! {
    fn any_datagram()(
        raws in prop::array::uniform5(any::<u8>()),
        grasp_type in any_grasp(),
        aperture_mm in any::<i8>(),
        pronation_percent in -100i8..=100,
        flexion_percent in -100i8..=100,
        force_percent in 0i8..=100,
        controller_state in prop::array::uniform5(any::<u8>()),
        emg_counts in prop::array::uniform8(0u16..=856),
        spare in any::<u8>(),
        overhead in prop::array::uniform3(any::<u8>()),
    ) -> StateDatagram {
        StateDatagram {
            main_drive: raws[0], thumb_drive: raws[1], rotation: raws[2], flexion: raws[3], force_raw: raws[4],
            grasp_type, aperture_mm, pronation_percent, flexion_percent, force_percent,
            controller_state, emg_counts, spare, overhead,
        }
    }
}

proptest! {
    #[test]
    fn state_round_trips(d in any_datagram(), layout in any_layout()) {
        let bytes = d.encode(&layout).unwrap();
        prop_assert_eq!(StateDatagram::decode(&bytes, &layout).unwrap(), d);
    }

    #[test]
    fn garbage_never_panics_and_accepted_bytes_round_trip(
        bytes in prop::collection::vec(any::<u8>(), 0..80),
        layout in any_layout(),
    ) {
        if let Ok(d) = StateDatagram::decode(&bytes, &layout) {
            prop_assert_eq!(d.encode(&layout).unwrap().to_vec(), bytes.clone());
        }
        let _ = decode_state(&bytes, &WireParams { layout, ..WireParams::default() }, Timestamp::ZERO);
        if let Ok(cmd) = decode_command(&bytes, Timestamp::ZERO) {
            prop_assert_eq!(cmd.encode().unwrap(), bytes);
        }
    }

    #[test]
    fn state_sized_garbage_never_panics(
        bytes in prop::array::uniform32(any::<u8>()),
        tail in prop::array::uniform3(any::<u8>()),
    ) {
        let mut b = bytes.to_vec();
        b.extend_from_slice(&tail);
        let r = StateDatagram::decode(&b, &StateLayout::DORSAL);
        let grasp_ok = b[5] <= 1;
        let pct_ok = (-100..=100).contains(&(b[7] as i8)) && (-100..=100).contains(&(b[8] as i8))
            && (0..=100).contains(&(b[9] as i8));
        let emg_ok = (0..8).all(|k| u16::from_le_bytes([b[15 + 2 * k], b[16 + 2 * k]]) <= 856);
        prop_assert_eq!(r.is_ok(), grasp_ok && pct_ok && emg_ok);
    }

    #[test]
    fn velocity_round_trips_within_quantisation(c in prop::array::uniform8(0.0f32..=1.0)) {
        let cmd = VelocityCommand::from_channels(Timestamp::ZERO, c);
        let back = decode_velocity(&encode_velocity(&cmd), Timestamp::ZERO).unwrap();
        for (a, b) in cmd.channels().iter().zip(back.channels()) {
            prop_assert!((a - b).abs() <= 0.5 / 255.0 + 1e-6);
        }
    }

    #[test]
    fn position_round_trips(
        grasp_type in any_grasp(), closure_percent in 0i8..=100,
        pronation_percent in -100i8..=100, flexion_percent in -100i8..=100,
    ) {
        let p = PositionCommand { grasp_type, closure_percent, pronation_percent, flexion_percent };
        prop_assert_eq!(PositionCommand::decode(&p.encode().unwrap()).unwrap(), p);
    }

    #[test]
    fn wrist_percent_round_trips_within_a_count(w in -2.7f32..2.7) {
        let params = WireParams::default();
        let back = params.wrist_rad(params.wrist_percent(w));
        prop_assert!((back - w).abs() <= 0.5 * 1.6f32.to_radians() + 1e-5);
    }
}

#[test]
fn force_percent_clamps() {
    assert_eq!(wire::force_percent(35.0, GraspType::Palmar), 50);
    assert_eq!(wire::force_percent(80.0, GraspType::Lateral), 100);
    assert_eq!(wire::force_percent(-3.0, GraspType::Lateral), 0);
    assert_eq!(wire::force_percent(f32::NAN, GraspType::Palmar), 0);
}
