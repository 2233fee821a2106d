//! Transition-by-transition tests of the controller and its mode machine.

use super::*;
use crate::hand::{GraspType, HandState, VelocityCommand};
use crate::time::Timestamp;

const STEP_NS: u64 = 10_000_000;

fn t(i: u64) -> Timestamp {
    Timestamp::from_ns(5_000_000_000 + i * STEP_NS)
}

fn hand_at(now: Timestamp, wrist_deg: f32, aperture_mm: f32, grip: GraspType, force_n: f32) -> HandState {
    HandState {
        timestamp: now,
        wrist_rad: wrist_deg.to_radians(),
        aperture_mm,
        grasp_type: grip,
        thumb_in_transition: false,
        grip_force_n: force_n,
        main_drive_raw: 0,
        emg_counts: [0; 8],
    }
}

fn reference(now: Timestamp, wrist_deg: f32, size_mm: f32, grip: GraspType) -> Reference {
    Reference { wrist_rad: wrist_deg.to_radians(), size_mm, grasp_type: grip, timestamp: now }
}

/// A little world for the mode tests: the hand does not move by itself; the test sets its
/// aperture and force. Steps at 100 Hz.
struct Rig {
    c: Controller,
    i: u64,
    hand: HandState,
    emg: [f32; 2],
    stop: bool,
    events: Vec<ModeEvent>,
}

impl Rig {
    fn new() -> Self {
        Self {
            c: Controller::new(ControllerParams::default()),
            i: 0,
            hand: hand_at(t(0), 0.0, 60.0, GraspType::Palmar, 0.0),
            emg: [0.0, 0.0],
            stop: false,
            events: Vec::new(),
        }
    }

    fn step(&mut self) -> ControlOutput {
        let now = t(self.i);
        self.hand.timestamp = now;
        let inputs = ControlInputs {
            hand: Some(self.hand),
            reference: Some(reference(now, 0.0, 60.0, self.hand.grasp_type)),
            emg: Some(EmgNormalised { timestamp: now, values: self.emg }),
            stop: self.stop,
        };
        let out = self.c.step(now, &inputs);
        self.events.extend(out.events.iter().copied());
        self.i += 1;
        out
    }

    fn run(&mut self, n: usize) -> ControlOutput {
        let mut last = self.step();
        for _ in 1..n {
            last = self.step();
        }
        last
    }

    /// Extensor burst long enough for a command, then relax.
    fn take_over(&mut self) {
        self.emg = [0.0, 0.5];
        self.run(20);
        assert_eq!(self.c.mode(), Mode::Volitional);
        self.emg = [0.0, 0.0];
        self.run(5);
    }
}

#[test]
fn starts_autonomous_and_tracks() {
    let mut r = Rig::new();
    let out = r.step();
    assert_eq!(out.mode, Mode::Autonomous);
    assert!(matches!(out.status, ControlStatus::Converged | ControlStatus::Tracking));
}

#[test]
fn extension_takes_over_and_is_then_ignored_until_it_relaxes() {
    let mut r = Rig::new();
    r.emg = [0.0, 0.5];
    let outs: Vec<ControlOutput> = (0..30).map(|_| r.step()).collect();
    let k = outs.iter().position(|o| o.mode == Mode::Volitional).unwrap();
    // 150 ms after the onset (the co-contraction window).
    assert_eq!(k, 15);
    let e = outs[k].events[0];
    assert_eq!((e.from, e.to, e.cause), (Mode::Autonomous, Mode::Volitional, ModeCause::ExtensionCommand));
    assert_eq!(e.hand.map(|h| h.grasp_type), Some(GraspType::Palmar));
    assert_eq!(outs[k].dof, VolitionalDof::Palmar);
    // The takeover burst does not open the hand.
    assert!(outs[k..].iter().all(|o| o.command.is_stop()));
    // Relax, extend again: the hand opens in palmar grip, proportionally.
    r.emg = [0.0, 0.0];
    r.run(3);
    r.emg = [0.0, 0.575];
    let out = r.run(10);
    assert!((out.command.palmar_open - 0.5).abs() < 1e-5, "{:?}", out.command);
    assert!(out.command.palmar_close.abs() < 1e-9);
}

#[test]
fn co_contraction_does_not_take_over() {
    let mut r = Rig::new();
    r.emg = [0.5, 0.5];
    r.run(60);
    assert_eq!(r.c.mode(), Mode::Autonomous);
    // Extensor leading the flexor by 100 ms: still a co-contraction.
    let mut r = Rig::new();
    r.emg = [0.0, 0.5];
    r.run(10);
    r.emg = [0.5, 0.5];
    r.run(60);
    assert_eq!(r.c.mode(), Mode::Autonomous);
    assert!(r.events.is_empty());
}

#[test]
fn volitional_flexion_closes_and_co_contraction_cycles_the_dof() {
    let mut r = Rig::new();
    r.take_over();
    r.emg = [0.405, 0.0];
    let out = r.run(10);
    assert!((out.command.palmar_close - 0.3).abs() < 1e-5);
    assert_eq!(out.status, ControlStatus::Volitional);
    let mut dofs = vec![out.dof];
    for _ in 0..3 {
        r.emg = [0.5, 0.5];
        let during = r.run(10);
        assert!(during.command.is_stop(), "no motion during a co-contraction");
        r.emg = [0.0, 0.0];
        dofs.push(r.run(5).dof);
    }
    assert_eq!(
        dofs,
        vec![VolitionalDof::Palmar, VolitionalDof::Lateral, VolitionalDof::Rotation, VolitionalDof::Palmar]
    );
    assert_eq!(r.c.mode(), Mode::Volitional);
}

#[test]
fn rotation_dof_turns_the_wrist() {
    let mut r = Rig::new();
    r.take_over();
    for _ in 0..2 {
        r.emg = [0.5, 0.5];
        r.run(10);
        r.emg = [0.0, 0.0];
        r.run(5);
    }
    r.emg = [0.5, 0.0];
    let out = r.run(10);
    assert_eq!(out.dof, VolitionalDof::Rotation);
    assert!(out.command.pronation > 0.0 && out.command.supination.abs() < 1e-9);
    r.emg = [0.0, 0.5];
    let out = r.run(10);
    assert!(out.command.supination > 0.0 && out.command.pronation.abs() < 1e-9);
}

#[test]
fn grip_force_holds_and_release_needs_force_loss_and_opening() {
    let mut r = Rig::new();
    r.take_over();
    r.hand.aperture_mm = 40.0;
    r.hand.grip_force_n = 5.0;
    let out = r.step();
    assert_eq!(out.mode, Mode::Holding);
    assert_eq!(out.events[0].cause, ModeCause::GripForce);
    // A force dip with the hand still closed: no release.
    r.hand.grip_force_n = 1.0;
    r.run(100);
    assert_eq!(r.c.mode(), Mode::Holding);
    // Force back, then lost for good at step `lost`, and the hand opens past 80 %.
    r.hand.grip_force_n = 6.0;
    r.run(5);
    r.hand.grip_force_n = 0.5;
    let lost = t(r.i);
    r.run(10);
    assert_eq!(r.c.mode(), Mode::Holding);
    r.hand.aperture_mm = 90.0;
    let out = r.step();
    assert_eq!(out.mode, Mode::Released);
    assert_eq!(out.events[0].cause, ModeCause::ContactReleased { contact_lost_at: lost });
}

#[test]
fn opening_for_half_a_second_releases_even_if_the_hand_is_not_wide() {
    let mut r = Rig::new();
    r.take_over();
    r.hand.grip_force_n = 8.0;
    r.step();
    assert_eq!(r.c.mode(), Mode::Holding);
    r.hand.grip_force_n = 0.0;
    r.emg = [0.0, 0.4];
    // Onset 50 ms, then 500 ms of "open".
    let outs: Vec<ControlOutput> = (0..80).map(|_| r.step()).collect();
    let k = outs.iter().position(|o| o.mode == Mode::Released).unwrap();
    assert!((54..=56).contains(&k), "released at step {k}");
    assert!(outs[k - 1].command.palmar_open > 0.0);
}

#[test]
fn released_goes_back_to_autonomous_when_the_emg_relaxes() {
    let mut r = Rig::new();
    r.take_over();
    r.hand.grip_force_n = 8.0;
    r.step();
    r.hand.grip_force_n = 0.0;
    r.hand.aperture_mm = 100.0;
    r.emg = [0.0, 0.4];
    let out = r.run(10);
    assert_eq!(out.mode, Mode::Released);
    // Still extending: stays released (the burst is not a new takeover).
    let out = r.run(50);
    assert_eq!(out.mode, Mode::Released);
    r.emg = [0.0, 0.0];
    let out = r.step();
    assert_eq!(out.mode, Mode::Autonomous);
    assert_eq!(out.events[0].cause, ModeCause::Relaxed);
    // And it moves autonomously again (the hand is at 100 mm, the reference 60 mm).
    let out = r.step();
    assert!(out.command.palmar_close > 0.0);
}

#[test]
fn regrasp_while_released_goes_back_to_holding() {
    let mut r = Rig::new();
    r.take_over();
    r.hand.grip_force_n = 8.0;
    r.step();
    r.hand.grip_force_n = 0.0;
    r.hand.aperture_mm = 100.0;
    r.emg = [0.0, 0.4];
    r.run(10);
    assert_eq!(r.c.mode(), Mode::Released);
    r.hand.grip_force_n = 6.0;
    let out = r.step();
    assert_eq!(out.mode, Mode::Holding);
    assert_eq!(out.events[0].cause, ModeCause::GripForce);
}

#[test]
fn opening_fully_without_holding_cancels_the_takeover() {
    let mut r = Rig::new();
    r.take_over();
    r.hand.aperture_mm = 95.0;
    r.emg = [0.0, 0.4];
    let outs: Vec<ControlOutput> = (0..80).map(|_| r.step()).collect();
    let k = outs.iter().position(|o| o.mode == Mode::Autonomous).unwrap();
    assert!((54..=56).contains(&k), "cancelled at step {k}");
    assert_eq!(outs[k].events[0].cause, ModeCause::Cancelled);
    // The ongoing burst is not a new takeover.
    assert!(outs[k..].iter().all(|o| o.mode == Mode::Autonomous));
}

#[test]
fn stop_wins_in_every_mode_and_release_resumes_safely() {
    for setup in 0..4 {
        let mut r = Rig::new();
        match setup {
            0 => {}
            1 => r.take_over(),
            2 => {
                r.take_over();
                r.hand.grip_force_n = 8.0;
                r.step();
            }
            _ => {
                r.take_over();
                r.hand.grip_force_n = 8.0;
                r.step();
                r.hand.grip_force_n = 0.0;
                r.hand.aperture_mm = 100.0;
                r.emg = [0.0, 0.4];
                r.run(10);
                assert_eq!(r.c.mode(), Mode::Released);
            }
        }
        let before = r.c.mode();
        r.stop = true;
        r.emg = [0.6, 0.0];
        let out = r.step();
        assert_eq!(out.mode, Mode::Stopped);
        assert_eq!(out.events[0].from, before);
        assert_eq!(out.events[0].cause, ModeCause::StopPressed);
        assert!(r.run(30).command.is_stop());
        assert_eq!(r.c.mode(), Mode::Stopped);
        r.stop = false;
        r.emg = [0.0, 0.0];
        let out = r.step();
        assert_eq!(out.events[0].cause, ModeCause::StopReleased);
        let expected = if r.hand.grip_force_n >= 5.0 { Mode::Holding } else { Mode::Autonomous };
        assert_eq!(out.mode, expected, "setup {setup}");
    }
}

fn far_hand(now: Timestamp) -> HandState {
    hand_at(now, -40.0, 30.0, GraspType::Palmar, 0.0)
}

#[test]
fn stale_or_missing_inputs_stop_autonomous_motion() {
    let p = ControllerParams::default();
    let now = t(100);
    let mut c = Controller::new(p);
    let fresh = ControlInputs {
        hand: Some(far_hand(now)),
        reference: Some(reference(now, 40.0, 80.0, GraspType::Palmar)),
        ..ControlInputs::default()
    };
    let out = c.step(now, &fresh);
    assert!(!out.command.is_stop());
    assert_eq!(out.status, ControlStatus::Tracking);
    let cases = [
        (
            ControlInputs { reference: Some(reference(t(89), 40.0, 80.0, GraspType::Palmar)), ..fresh },
            ControlStatus::StaleReference,
        ),
        (
            ControlInputs { reference: Some(reference(t(111), 40.0, 80.0, GraspType::Palmar)), ..fresh },
            ControlStatus::StaleReference,
        ),
        (ControlInputs { hand: Some(far_hand(t(89))), ..fresh }, ControlStatus::StaleHand),
        (ControlInputs { hand: None, ..fresh }, ControlStatus::NoHand),
        (ControlInputs { reference: None, ..fresh }, ControlStatus::NoReference),
        (
            ControlInputs {
                reference: Some(Reference {
                    wrist_rad: f32::NAN,
                    ..reference(now, 0.0, 80.0, GraspType::Palmar)
                }),
                ..fresh
            },
            ControlStatus::InvalidReference,
        ),
        (
            ControlInputs {
                reference: Some(Reference {
                    size_mm: f32::INFINITY,
                    ..reference(now, 0.0, 80.0, GraspType::Palmar)
                }),
                ..fresh
            },
            ControlStatus::InvalidReference,
        ),
        (
            ControlInputs { hand: Some(HandState { aperture_mm: f32::NAN, ..far_hand(now) }), ..fresh },
            ControlStatus::NoHand,
        ),
    ];
    for (inputs, status) in cases {
        let out = c.step(now, &inputs);
        assert!(out.command.is_stop(), "{status:?}");
        assert_eq!(out.status, status);
        assert_eq!(out.mode, Mode::Autonomous);
    }
    // Exactly at the age limit is still fresh.
    let edge = ControlInputs { reference: Some(reference(t(90), 40.0, 80.0, GraspType::Palmar)), ..fresh };
    assert!(!c.step(now, &edge).command.is_stop());
}

#[test]
fn stale_emg_stops_volitional_motion() {
    let mut r = Rig::new();
    r.take_over();
    r.emg = [0.5, 0.0];
    assert!(r.run(10).command.palmar_close > 0.0);
    let now = t(r.i);
    let old = ControlInputs {
        hand: Some(HandState { timestamp: now, ..r.hand }),
        emg: Some(EmgNormalised { timestamp: t(r.i - 20), values: [0.5, 0.0] }),
        ..ControlInputs::default()
    };
    let out = r.c.step(now, &old);
    assert!(out.command.is_stop());
    assert_eq!(out.mode, Mode::Volitional);
}

#[test]
fn proportional_law_deadband_and_speed_limit() {
    let p = ControllerParams::default();
    let now = t(0);
    let run = |hand_wrist_deg: f32, ref_wrist_deg: f32, aperture: f32, size: f32| {
        let mut c = Controller::new(p);
        c.step(
            now,
            &ControlInputs {
                hand: Some(hand_at(now, hand_wrist_deg, aperture, GraspType::Palmar, 0.0)),
                reference: Some(reference(now, ref_wrist_deg, size, GraspType::Palmar)),
                ..ControlInputs::default()
            },
        )
    };
    // 10 deg of error: 4/s * 10 deg = 40 deg/s = 0.698 rad/s of 2.618 rad/s full speed.
    let out = run(0.0, 10.0, 60.0, 60.0);
    let expected = 40f32.to_radians() / p.wrist_full_speed_rad_s;
    assert!((out.command.pronation - expected).abs() < 1e-4, "{}", out.command.pronation);
    assert!(out.command.supination.abs() < 1e-9);
    let e = out.error.unwrap();
    assert!((e[0] - 10.0 / 160.0).abs() < 1e-5);
    // Towards supination.
    let out = run(10.0, 0.0, 60.0, 60.0);
    assert!((out.command.supination - expected).abs() < 1e-4);
    // Large error: saturates at half speed.
    let out = run(-70.0, 90.0, 60.0, 60.0);
    assert!((out.command.pronation - 0.5).abs() < 1e-6);
    // Inside the deadband: no motion, converged.
    let out = run(0.0, 2.5, 60.0, 62.0);
    assert!(out.command.is_stop());
    assert_eq!(out.status, ControlStatus::Converged);
    // Aperture: 10 mm to open -> 40 mm/s of 325.
    let out = run(0.0, 0.0, 60.0, 70.0);
    assert!((out.command.palmar_open - 40.0 / 325.0).abs() < 1e-5);
    // 100 mm to close: saturates at 162.5 mm/s = 0.5.
    let out = run(0.0, 0.0, 110.0, 10.0);
    assert!((out.command.palmar_close - 0.5).abs() < 1e-6);
}

#[test]
fn grasp_type_change_opens_then_switches_then_tracks() {
    let mut c = Controller::new(ControllerParams::default());
    let mut i = 0;
    let mut go = |hand: HandState| {
        let now = t(i);
        i += 1;
        c.step(
            now,
            &ControlInputs {
                hand: Some(HandState { timestamp: now, ..hand }),
                reference: Some(reference(now, 0.0, 45.0, GraspType::Lateral)),
                ..ControlInputs::default()
            },
        )
    };
    let palmar = |a: f32| hand_at(t(0), 0.0, a, GraspType::Palmar, 0.0);
    let out = go(palmar(50.0));
    assert_eq!(out.status, ControlStatus::ThumbOpening);
    assert!((out.command.palmar_open - 0.5).abs() < 1e-6);
    assert!(out.command.lateral_open.abs() < 1e-9);
    let out = go(palmar(108.0));
    assert_eq!(out.status, ControlStatus::ThumbSwitching);
    assert!((out.command.lateral_open - 0.5).abs() < 1e-6);
    assert!(out.command.palmar_open.abs() < 1e-9);
    let out = go(HandState { thumb_in_transition: true, ..palmar(108.0) });
    assert_eq!(out.status, ControlStatus::ThumbSwitching);
    assert!(out.command.lateral_open > 0.0);
    let out = go(hand_at(t(0), 0.0, 69.0, GraspType::Lateral, 0.0));
    assert_eq!(out.status, ControlStatus::Tracking);
    assert!(out.command.lateral_close > 0.0);
    assert_eq!(out.thumb, ThumbPhase::Settled);
}

#[test]
fn output_is_never_nan() {
    let mut c = Controller::new(ControllerParams::default());
    let weird = [f32::NAN, f32::INFINITY, -f32::INFINITY, 1e30, -1e30, 0.0];
    let mut i = 0;
    for &a in &weird {
        for &b in &weird {
            let now = t(i);
            i += 1;
            let out = c.step(
                now,
                &ControlInputs {
                    hand: Some(HandState {
                        wrist_rad: a,
                        aperture_mm: b,
                        ..hand_at(now, 0.0, 0.0, GraspType::Lateral, b)
                    }),
                    reference: Some(Reference {
                        wrist_rad: b,
                        size_mm: a,
                        grasp_type: GraspType::Palmar,
                        timestamp: now,
                    }),
                    emg: Some(EmgNormalised { timestamp: now, values: [a, b] }),
                    stop: false,
                },
            );
            assert!(out.command.channels().iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
            let _: VelocityCommand = out.command;
        }
    }
}
