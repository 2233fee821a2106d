//! The controller in closed loop with a simple hand model: first-order motors (30 ms time
//! constant) behind the velocity commands, the Michelangelo's full speeds (25 rpm, 325 mm/s =
//! command 1.0), the wrist range, a thumb that only changes grip from fully open (300 ms), and
//! an object that stops the fingers and builds up grip force. Stepped at 100 Hz (paper 2.1).
#![allow(clippy::unwrap_used)] // reason: test helpers; a panic is a failed test.

use dorsal_core::control::{
    ControlInputs, ControlOutput, ControlStatus, Controller, ControllerParams, EmgNormalised, Mode,
    ModeCause, Reference, TrialTimer,
};
use dorsal_core::decision::{DecisionFilter, DecisionParams, FilterParams, decide};
use dorsal_core::frames::{CameraMount, WristRange, socket_from_camera};
use dorsal_core::geometry::UnitVec3;
use dorsal_core::hand::{GraspType, HandState, VelocityCommand};
use dorsal_core::shapes::{Cylinder, Primitive};
use dorsal_core::time::Timestamp;
use glam::Vec3;

const DT_SECS: f32 = 0.01;
const DT_NS: u64 = 10_000_000;
const MOTOR_TAU_SECS: f32 = 0.03;
const WRIST_FULL_RAD_S: f32 = 25.0 * std::f32::consts::TAU / 60.0;
const GRIP_FULL_MM_S: f32 = 325.0;
const THUMB_SWITCH_SECS: f32 = 0.3;
const STIFFNESS_N_MM: f32 = 2.0;

struct SimHand {
    range: WristRange,
    wrist_rad: f32,
    wrist_vel: f32,
    aperture_mm: f32,
    drive_mm: f32,
    grip_vel: f32,
    grip: GraspType,
    switching: Option<(GraspType, f32)>,
    object_mm: Option<f32>,
    force_n: f32,
}

impl SimHand {
    fn new(wrist_deg: f32, aperture_mm: f32, grip: GraspType) -> Self {
        Self {
            range: WristRange::default(),
            wrist_rad: wrist_deg.to_radians(),
            wrist_vel: 0.0,
            aperture_mm,
            drive_mm: aperture_mm,
            grip_vel: 0.0,
            grip,
            switching: None,
            object_mm: None,
            force_n: 0.0,
        }
    }

    fn state(&self, now: Timestamp) -> HandState {
        HandState {
            timestamp: now,
            wrist_rad: self.wrist_rad,
            aperture_mm: self.aperture_mm,
            grasp_type: self.grip,
            thumb_in_transition: self.switching.is_some(),
            grip_force_n: self.force_n,
            main_drive_raw: 0,
            emg_counts: [0; 8],
        }
    }

    fn step(&mut self, c: &VelocityCommand) {
        let k = DT_SECS / MOTOR_TAU_SECS;
        // Wrist.
        let target = (c.pronation - c.supination) * WRIST_FULL_RAD_S;
        self.wrist_vel += (target - self.wrist_vel) * k;
        self.wrist_rad += self.wrist_vel * DT_SECS;
        let clamped = self.range.clamp(self.wrist_rad);
        if (clamped - self.wrist_rad).abs() > 0.0 {
            self.wrist_vel = 0.0;
        }
        self.wrist_rad = clamped;
        // Grip.
        let (open_cur, close_cur, open_other) = match self.grip {
            GraspType::Palmar => (c.palmar_open, c.palmar_close, c.lateral_open),
            GraspType::Lateral => (c.lateral_open, c.lateral_close, c.palmar_open),
        };
        if let Some((to, left)) = self.switching {
            let driving = match to {
                GraspType::Palmar => c.palmar_open,
                GraspType::Lateral => c.lateral_open,
            };
            if driving > 0.0 {
                let left = left - DT_SECS;
                if left <= 0.0 {
                    self.grip = to;
                    self.aperture_mm = to.max_aperture_mm();
                    self.drive_mm = self.aperture_mm;
                    self.switching = None;
                } else {
                    self.switching = Some((to, left));
                }
            }
            return;
        }
        let max = self.grip.max_aperture_mm();
        if open_other > 0.0 && self.drive_mm >= max - 1.0 {
            self.switching = Some((other(self.grip), THUMB_SWITCH_SECS));
            self.grip_vel = 0.0;
            return;
        }
        let target = (open_cur - close_cur) * GRIP_FULL_MM_S;
        self.grip_vel += (target - self.grip_vel) * k;
        // `drive_mm` is where the finger drive is; an object stops the fingers, and the
        // drive's travel past the object is the squeeze (a spring of STIFFNESS_N_MM). The
        // drive stalls at the hand's maximum force.
        let lowest = self.object_mm.map_or(0.0, |o| o - self.grip.max_force_n() / STIFFNESS_N_MM);
        let next = (self.drive_mm + self.grip_vel * DT_SECS).clamp(lowest.max(0.0), max);
        if (next - (self.drive_mm + self.grip_vel * DT_SECS)).abs() > 0.0 {
            self.grip_vel = 0.0;
        }
        self.drive_mm = next;
        match self.object_mm {
            Some(o) if self.drive_mm < o => {
                self.aperture_mm = o;
                self.force_n = (o - self.drive_mm) * STIFFNESS_N_MM;
            }
            _ => {
                self.aperture_mm = self.drive_mm;
                self.force_n = 0.0;
            }
        }
    }
}

fn other(g: GraspType) -> GraspType {
    match g {
        GraspType::Palmar => GraspType::Lateral,
        GraspType::Lateral => GraspType::Palmar,
    }
}

fn t(i: u64) -> Timestamp {
    Timestamp::from_ns(i * DT_NS)
}

/// Runs the loop against a fixed reference; returns the outputs and the hand trajectory.
fn track(
    hand: &mut SimHand,
    params: ControllerParams,
    r: (f32, f32, GraspType),
    secs: f32,
) -> Vec<(ControlOutput, HandState)> {
    let mut c = Controller::new(params);
    let n = (secs / DT_SECS).round() as u64;
    (0..n)
        .map(|i| {
            let now = t(i);
            let state = hand.state(now);
            let reference =
                Reference { wrist_rad: r.0.to_radians(), size_mm: r.1, grasp_type: r.2, timestamp: now };
            let out = c.step(
                now,
                &ControlInputs { hand: Some(state), reference: Some(reference), emg: None, stop: false },
            );
            hand.step(&out.command);
            (out, state)
        })
        .collect()
}

fn within_limits(out: &ControlOutput) -> bool {
    out.command.channels().iter().all(|&v| (0.0..=0.5 + 1e-6).contains(&v))
}

#[test]
fn converges_in_about_a_second_without_overshoot() {
    // Linear region: 15 deg and 15 mm of error stay below the speed limits.
    let params =
        ControllerParams { wrist_deadband_rad: 0.0, size_deadband_mm: 0.0, ..ControllerParams::default() };
    let mut hand = SimHand::new(0.0, 60.0, GraspType::Palmar);
    let run = track(&mut hand, params, (15.0, 75.0, GraspType::Palmar), 2.0);
    assert!(run.iter().all(|(o, _)| within_limits(o)));
    // No overshoot on either axis.
    assert!(run.iter().all(|(_, h)| h.wrist_rad.to_degrees() <= 15.0 + 1e-3 && h.aperture_mm <= 75.0 + 1e-3));
    // Within 2 % of the step after 1 s.
    let (_, at_1s) = run[100];
    assert!((at_1s.wrist_rad.to_degrees() - 15.0).abs() < 0.3, "wrist {}", at_1s.wrist_rad.to_degrees());
    assert!((at_1s.aperture_mm - 75.0).abs() < 0.3, "aperture {}", at_1s.aperture_mm);
    // Not much earlier: the gain is not so high that the motion is abrupt.
    let (_, at_300ms) = run[30];
    assert!((at_300ms.wrist_rad.to_degrees() - 15.0).abs() > 2.0);
}

#[test]
fn large_steps_saturate_at_half_speed_and_settle_in_the_deadband() {
    let params = ControllerParams::default();
    let mut hand = SimHand::new(-60.0, 20.0, GraspType::Palmar);
    let run = track(&mut hand, params, (80.0, 110.0, GraspType::Palmar), 3.0);
    assert!(run.iter().all(|(o, _)| within_limits(o)));
    // The measured speeds never exceed the limits (12.5 rpm, 162.5 mm/s).
    let limit_w = 12.5 * std::f32::consts::TAU / 60.0;
    for pair in run.windows(2) {
        let (a, b) = (pair[0].1, pair[1].1);
        assert!((b.wrist_rad - a.wrist_rad).abs() / DT_SECS <= limit_w * 1.001);
        assert!((b.aperture_mm - a.aperture_mm).abs() / DT_SECS <= 162.5 * 1.001);
    }
    // 140 deg at 75 deg/s: about 1.9 s, then the tail.
    let saturated = run.iter().filter(|(o, _)| (o.command.pronation - 0.5).abs() < 1e-6).count();
    assert!(saturated > 150, "saturated for {saturated} steps");
    let (last_out, last) = run.last().unwrap();
    assert!((last.wrist_rad.to_degrees() - 80.0).abs() <= 3.0);
    assert!((last.aperture_mm - 110.0).abs() <= 3.0);
    assert_eq!(last_out.status, ControlStatus::Converged);
    assert!(last_out.command.is_stop());
    assert!(run.iter().all(|(_, h)| h.wrist_rad.to_degrees() <= 80.0 + 0.5));
}

#[test]
fn grasp_type_change_goes_through_the_thumb_transition() {
    let mut hand = SimHand::new(0.0, 50.0, GraspType::Palmar);
    let run = track(&mut hand, ControllerParams::default(), (0.0, 45.0, GraspType::Lateral), 3.0);
    assert!(run.iter().all(|(o, _)| within_limits(o)));
    // The statuses come in order: opening, switching, then tracking / converged.
    let mut phases: Vec<ControlStatus> = Vec::new();
    for (o, _) in &run {
        if phases.last() != Some(&o.status) {
            phases.push(o.status);
        }
    }
    assert_eq!(
        phases,
        vec![
            ControlStatus::ThumbOpening,
            ControlStatus::ThumbSwitching,
            ControlStatus::Tracking,
            ControlStatus::Converged
        ]
    );
    // Opening is "palmar open"; the switch is "lateral open" from a fully open palmar hand.
    let first_switch = run.iter().position(|(o, _)| o.status == ControlStatus::ThumbSwitching).unwrap();
    assert!(
        run[..first_switch].iter().all(|(o, _)| o.command.palmar_open > 0.0 && o.command.lateral_open <= 0.0)
    );
    assert!(run[first_switch].1.aperture_mm >= 107.0);
    assert!(run[first_switch].0.command.lateral_open > 0.0);
    let (_, last) = run.last().unwrap();
    assert_eq!(last.grasp_type, GraspType::Lateral);
    assert!((last.aperture_mm - 45.0).abs() <= 3.0, "{}", last.aperture_mm);
}

/// The whole trial: perception at 10 Hz through `decide` and the filters, autonomous
/// pre-shaping, takeover by wrist extension, closing on the object, holding, opening,
/// release, back to autonomous; the trial timer measures the TAT.
#[test]
fn a_whole_trial_from_pre_shaping_to_release() {
    let range = WristRange::default();
    let mount = CameraMount::default();
    let decision_params = DecisionParams::default();
    let mut filter = DecisionFilter::new(FilterParams::default(), range);
    let mut controller = Controller::new(ControllerParams::default());
    let mut timer = TrialTimer::new();
    // Object 03, the 53 mm spray can, upright in front of a horizontal forearm.
    let can_axis_socket = Vec3::Y;
    let can_centre_socket = Vec3::new(0.0, 0.0, 0.22);
    let mut hand = SimHand::new(-40.0, 30.0, GraspType::Palmar);
    let mut reference: Option<Reference> = None;
    let mut emg = [0.0f32, 0.0];
    let mut events = Vec::new();
    timer.start(t(0));
    for i in 0..1200u64 {
        let now = t(i);
        let secs = i as f32 * DT_SECS;
        // The user: waits 2.5 s, extends for 0.3 s (takeover), relaxes, flexes for 1 s to
        // close, relaxes (holding), then extends to open from 5 s.
        emg = match secs {
            s if (2.5..2.8).contains(&s) => [0.0, 0.6],
            s if (3.0..4.0).contains(&s) => [0.6, 0.0],
            s if (5.0..5.8).contains(&s) => [0.0, 0.5],
            _ => [0.0, 0.0],
        };
        // The can sits between the fingers once the user starts closing.
        if secs >= 3.0 {
            hand.object_mm = Some(53.0);
        }
        if i % 10 == 0 {
            let s_from_c = socket_from_camera(hand.wrist_rad, &range, &mount);
            let c_from_s = s_from_c.inverse();
            let can = Primitive::Cylinder(Cylinder {
                center_m: c_from_s.transform_point(can_centre_socket),
                axis: UnitVec3::new(c_from_s.transform_vector(can_axis_socket)).unwrap(),
                radius_m: 0.0265,
                length_m: 0.132,
            });
            let d = decide(&can, None, &s_from_c, &decision_params).unwrap();
            reference = Some(Reference::from_filtered(&filter.push(now, &d)));
        }
        let out = controller.step(
            now,
            &ControlInputs {
                hand: Some(hand.state(now)),
                reference,
                emg: Some(EmgNormalised { timestamp: now, values: emg }),
                stop: false,
            },
        );
        for e in &out.events {
            timer.observe(e);
        }
        events.extend(out.events.iter().copied());
        hand.step(&out.command);
    }
    let path: Vec<(Mode, Mode)> = events.iter().map(|e| (e.from, e.to)).collect();
    assert_eq!(
        path,
        vec![
            (Mode::Autonomous, Mode::Volitional),
            (Mode::Volitional, Mode::Holding),
            (Mode::Holding, Mode::Released),
            (Mode::Released, Mode::Autonomous),
        ]
    );
    let s = timer.summary();
    // Takeover 150 ms after the extension onset at 2.5 s.
    assert!((s.takeover_secs.unwrap() - 2.65).abs() < 0.011, "{:?}", s.takeover_secs);
    // By then autonomous control had pre-shaped: hand vertical, palmar, 53 + 30 mm.
    let g = s.grasp_at_takeover.unwrap();
    assert_eq!(g.grasp_type, GraspType::Palmar);
    assert!(g.wrist_rad.to_degrees().abs() <= 3.5, "wrist {}", g.wrist_rad.to_degrees());
    assert!((g.aperture_mm - 83.0).abs() <= 3.5, "aperture {}", g.aperture_mm);
    // The TAT ends when the force is lost, after the user starts opening at 5 s.
    let tat = s.tat_secs.unwrap();
    assert!((5.0..5.5).contains(&tat), "TAT {tat}");
    assert!(matches!(events[2].cause, ModeCause::ContactReleased { .. }));
    assert_eq!(events[3].cause, ModeCause::Relaxed);
    assert_eq!(controller.mode(), Mode::Autonomous);
    let _ = emg;
}
