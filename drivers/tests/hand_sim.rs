//! The simulated Michelangelo: speeds, grip transition, contact, watchdog, position commands.

#![allow(
    clippy::float_cmp,
    reason = "drives stop exactly at their ends and targets: exactness is under test"
)]

use dorsal_core::hand::{GraspType, HandState, VelocityCommand};
use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;
use dorsal_drivers::emg::{EmgActivation, EmgSimParams, EmgSimulator};
use dorsal_drivers::hand::wire::{HandCommand, PositionCommand};
use dorsal_drivers::hand::{ContactModel, GripStatus, SimHand, SimHandParams, SimHandTruth};

const TICK_NS: u64 = 10_000_000;

fn t(k: u64) -> Timestamp {
    Timestamp::from_ns(k * TICK_NS)
}

fn hand() -> SimHand {
    SimHand::new(SimHandParams::default()).expect("default parameters are valid")
}

fn vel(f: impl FnOnce(&mut VelocityCommand)) -> VelocityCommand {
    let mut c = VelocityCommand::default();
    f(&mut c);
    c
}

/// Steps ticks `from..to` sending `cmd` every tick; returns (tick, state, truth) per tick.
fn drive(
    h: &mut SimHand,
    from: u64,
    to: u64,
    cmd: Option<VelocityCommand>,
) -> Vec<(u64, HandState, SimHandTruth)> {
    (from..to)
        .map(|k| {
            let s = match cmd {
                Some(c) => h.step_velocity(t(k), &c),
                None => h.step(t(k), None),
            };
            (k, s, h.truth())
        })
        .collect()
}

#[test]
fn full_palmar_close_takes_about_0_37_s() {
    let mut h = hand();
    let close = vel(|c| c.palmar_close = 1.0);
    let trace = drive(&mut h, 0, 100, Some(close));
    let done = trace.iter().find(|(_, _, tr)| tr.main_drive_raw <= 160.0).expect("closes within 1 s");
    let secs = done.0 as f64 * 0.01;
    // 0.37 s of travel, plus the 20 ms velocity lag and one tick of command latency.
    assert!((0.37..=0.42).contains(&secs), "full close took {secs} s");
    let last = trace.last().unwrap();
    assert_eq!(last.2.main_drive_raw, 160.0, "palmar close stops at palmar closed");
    assert!(!last.1.thumb_in_transition);
    assert_eq!(last.1.grasp_type, GraspType::Palmar);
    assert_eq!(last.1.aperture_mm, 0.0);
    assert_eq!(last.1.main_drive_raw, 160);
}

#[test]
fn speeds_scale_with_the_command() {
    for level in [1.0f32, 0.5] {
        let mut h = hand();
        let trace = drive(&mut h, 0, 30, Some(vel(|c| c.pronation = level)));
        let w = trace.last().unwrap().2.wrist_velocity_rad_per_s;
        let expected = level * 25.0 * std::f32::consts::TAU / 60.0;
        assert!((w - expected).abs() < 1e-3 * expected, "wrist speed {w} rad/s at {level}");
        let mut h = hand();
        let trace = drive(&mut h, 0, 15, Some(vel(|c| c.palmar_close = level)));
        let v = trace.last().unwrap().2.main_drive_velocity_raw_per_s;
        let expected = -level * 95.0 / 0.37;
        assert!((v - expected).abs() < 1e-3 * expected.abs(), "drive speed {v} raw/s at {level}");
    }
}

#[test]
fn wrist_stops_at_the_paper_range() {
    let mut h = hand();
    drive(&mut h, 0, 150, Some(vel(|c| c.pronation = 1.0)));
    assert_eq!(h.truth().wrist_rad, 90f32.to_radians());
    assert_eq!(h.truth().wrist_velocity_rad_per_s, 0.0);
    // Reported through byte 7: 56 % of 160 deg = 89.6 deg.
    assert!((h.state().wrist_rad.to_degrees() - 89.6).abs() < 1e-3);
    drive(&mut h, 150, 350, Some(vel(|c| c.supination = 1.0)));
    assert_eq!(h.truth().wrist_rad, (-70f32).to_radians());
}

#[test]
fn other_grip_command_moves_the_thumb_through_the_transition() {
    let mut h = hand();
    let trace = drive(&mut h, 0, 150, Some(vel(|c| c.lateral_open = 1.0)));
    let first_transition =
        trace.iter().position(|(_, s, _)| s.thumb_in_transition).expect("passes the transition");
    let first_lateral =
        trace.iter().position(|(_, s, _)| s.grasp_type == GraspType::Lateral).expect("reaches lateral");
    assert!(first_transition < first_lateral);
    // Through the transition the reported grip stays palmar and the aperture is 0.
    for (_, s, _) in trace.iter().filter(|(_, s, _)| s.thumb_in_transition) {
        assert_eq!(s.aperture_mm, 0.0);
        assert!(s.main_drive_raw > 90 && s.main_drive_raw < 160);
    }
    let end = trace.last().unwrap();
    assert_eq!(end.2.main_drive_raw, 0.0, "lateral fully open");
    assert_eq!(end.1.grasp_type, GraspType::Lateral);
    assert!((end.1.aperture_mm - 68.985).abs() < 0.01);
    // 255 raw counts at 256.8 raw/s: about 1 s.
    let arrived = trace.iter().find(|(_, _, tr)| tr.main_drive_raw == 0.0).unwrap().0;
    assert!((99..=106).contains(&arrived), "arrived at tick {arrived}");

    // Lateral close stops at lateral closed; palmar open goes back through.
    drive(&mut h, 150, 250, Some(vel(|c| c.lateral_close = 1.0)));
    assert_eq!(h.truth().main_drive_raw, 90.0);
    assert_eq!(h.state().grasp_type, GraspType::Lateral);
    drive(&mut h, 250, 400, Some(vel(|c| c.palmar_open = 1.0)));
    assert_eq!(h.truth().main_drive_raw, 255.0);
    assert_eq!(h.state().grasp_type, GraspType::Palmar);
}

#[test]
fn closing_on_an_object_builds_force_holds_and_drops_it_on_opening() {
    let mut h = hand();
    h.set_contact(ContactModel::object(60.0)).unwrap();
    let trace = drive(&mut h, 0, 80, Some(vel(|c| c.palmar_close = 0.5)));
    let tr = h.truth();
    assert!((tr.grip_force_n - 70.0).abs() < 1e-3, "stalls at the palmar maximum, {}", tr.grip_force_n);
    assert!((tr.aperture_mm - 53.0).abs() < 0.01, "60 mm - 70 N / 10 N/mm, got {}", tr.aperture_mm);
    assert_eq!(tr.grip, GripStatus::Held);
    assert!((h.state().grip_force_n - 70.0).abs() < 1e-3);
    // Force rises with the squeeze over several ticks.
    let rising: Vec<f32> =
        trace.iter().map(|(_, _, tr)| tr.grip_force_n).filter(|&f| f > 0.0 && f < 70.0).collect();
    assert!(rising.len() >= 2 && rising.windows(2).all(|w| w[1] > w[0]), "force {rising:?}");
    assert!(trace.iter().all(|(_, _, tr)| tr.aperture_mm >= 53.0 - 1e-3));
    assert_eq!(h.releases(), 0);

    let open = drive(&mut h, 80, 120, Some(vel(|c| c.palmar_open = 0.5)));
    assert_eq!(h.releases(), 1);
    let dropped_at = h.last_release_at().unwrap();
    let first_free = open.iter().find(|(_, _, tr)| tr.grip == GripStatus::Free).unwrap();
    assert_eq!(t(first_free.0), dropped_at);
    assert_eq!(h.contact().object_width_mm, None, "the object fell away");

    // Closing again closes on nothing.
    drive(&mut h, 120, 250, Some(vel(|c| c.palmar_close = 1.0)));
    assert_eq!(h.truth().main_drive_raw, 160.0);
    assert_eq!(h.truth().grip_force_n, 0.0);
}

#[test]
fn lateral_force_caps_at_60_n_and_too_wide_objects_never_enter() {
    let mut h = hand();
    drive(&mut h, 0, 150, Some(vel(|c| c.lateral_open = 1.0)));
    h.set_contact(ContactModel::object(30.0)).unwrap();
    drive(&mut h, 150, 300, Some(vel(|c| c.lateral_close = 0.5)));
    assert!((h.truth().grip_force_n - 60.0).abs() < 1e-3);
    assert!((h.state().grip_force_n - 60.0).abs() < 1e-3);
    assert_eq!(h.state().grasp_type, GraspType::Lateral);

    // An 85 mm ball is wider than the 70 mm lateral opening: it is never between the fingers.
    let mut h = hand();
    drive(&mut h, 0, 150, Some(vel(|c| c.lateral_open = 1.0)));
    h.set_contact(ContactModel::object(85.0)).unwrap();
    drive(&mut h, 150, 300, Some(vel(|c| c.lateral_close = 1.0)));
    assert_eq!(h.truth().grip_force_n, 0.0);
    assert_eq!(h.truth().main_drive_raw, 90.0);
}

#[test]
fn watchdog_stops_the_hand_100_ms_after_the_last_command() {
    let mut h = hand();
    h.step(t(0), None);
    h.step_velocity(t(0), &vel(|c| c.palmar_close = 1.0));
    let trace = drive(&mut h, 1, 100, None);
    let stopped = trace.iter().find(|(_, _, tr)| tr.watchdog_tripped).expect("the watchdog trips");
    assert_eq!(stopped.0, 11, "first tick more than 100 ms after the command");
    let end = trace.last().unwrap().2;
    assert_eq!(end.main_drive_velocity_raw_per_s, 0.0);
    // About 0.1 s of motion (less the acceleration), not the 1 s the command would give.
    let travelled = 255.0 - end.main_drive_raw;
    assert!((15.0..=30.0).contains(&travelled), "travelled {travelled} raw");
    // A steady stream keeps it moving.
    let mut h = hand();
    drive(&mut h, 0, 100, Some(vel(|c| c.palmar_close = 1.0)));
    assert!(!h.watchdog_tripped());
    assert_eq!(h.truth().main_drive_raw, 160.0);
}

#[test]
fn position_commands_move_to_targets() {
    let mut h = hand();
    let p = PositionCommand {
        grasp_type: GraspType::Palmar,
        closure_percent: 50,
        pronation_percent: 25,
        flexion_percent: 0,
    };
    for k in 0..200 {
        h.step(t(k), Some(&HandCommand::Position(p)));
    }
    let tr = h.truth();
    assert!((tr.main_drive_raw - 207.5).abs() < 1e-3, "drive at {}", tr.main_drive_raw);
    assert!((tr.wrist_rad - 40f32.to_radians()).abs() < 1e-4, "wrist at {}", tr.wrist_rad.to_degrees());
    let lateral = PositionCommand { grasp_type: GraspType::Lateral, closure_percent: 0, ..p };
    for k in 200..400 {
        h.step(t(k), Some(&HandCommand::Position(lateral)));
    }
    assert_eq!(h.truth().main_drive_raw, 0.0);
    assert_eq!(h.state().grasp_type, GraspType::Lateral);
}

#[test]
fn reported_state_is_the_quantised_truth() {
    let mut h = hand();
    let trace = drive(
        &mut h,
        0,
        60,
        Some(vel(|c| {
            c.pronation = 0.7;
            c.palmar_close = 0.3;
        })),
    );
    for (_, s, tr) in &trace {
        assert!((s.wrist_rad - tr.wrist_rad).abs() <= 0.8f32.to_radians() + 1e-5);
        assert_eq!(s.main_drive_raw, tr.main_drive_raw.round() as u8);
        assert_eq!(s.timestamp, tr.timestamp);
    }
}

#[test]
fn attached_emg_fills_channels_0_and_1_deterministically() {
    let run = || {
        let mut h = hand();
        h.attach_emg(EmgSimulator::new(EmgSimParams::default(), SeededRng::new(3)).unwrap());
        h.set_activation(EmgActivation::new(0.0, 1.0));
        drive(&mut h, 0, 50, Some(VelocityCommand::default()))
            .into_iter()
            .map(|(_, s, _)| s)
            .collect::<Vec<_>>()
    };
    let a = run();
    assert_eq!(a, run());
    let last = a.last().unwrap().emg_counts;
    assert!(last[1] > 450, "extensor {last:?}");
    assert!(last[0] < 130, "flexor only sees cross-talk {last:?}");
    assert!(last[2..].iter().all(|&c| c == 0));
    let without = hand().step(t(0), None).emg_counts;
    assert_eq!(without, [0; 8]);
}

#[test]
fn long_gaps_and_bad_parameters_do_not_panic() {
    let mut h = hand();
    h.step_velocity(t(0), &vel(|c| c.palmar_close = 1.0));
    let s = h.step(Timestamp::from_secs(3600.0), None);
    assert_eq!(h.ticks(), 100, "catch-up is capped at 100 ticks");
    assert_eq!(s.timestamp, Timestamp::from_secs(3600.0));
    // Time going backwards is ignored.
    let before = h.ticks();
    h.step(t(5), None);
    assert_eq!(h.ticks(), before);

    for params in [
        SimHandParams { tick_secs: f64::NAN, ..SimHandParams::default() },
        SimHandParams { initial_main_drive_raw: 300.0, ..SimHandParams::default() },
        SimHandParams { initial_wrist_rad: 2.0, ..SimHandParams::default() },
        SimHandParams { position_speed: 0.0, ..SimHandParams::default() },
    ] {
        assert!(SimHand::new(params).is_err());
    }
    assert!(h.set_contact(ContactModel::object(-1.0)).is_err());
    assert!(
        h.set_contact(ContactModel { object_width_mm: Some(50.0), stiffness_n_per_mm: f32::NAN }).is_err()
    );
    // NaN command channels count as zero.
    let mut h = hand();
    drive(&mut h, 0, 20, Some(vel(|c| c.palmar_close = f32::NAN)));
    assert_eq!(h.truth().main_drive_raw, 255.0);
}
