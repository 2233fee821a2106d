//! The scripted user of a trial: the participant of paper 2.6, reacting to what the hand does.
//!
//! The task (paper 2.6): "(1) they moved the prosthesis from the resting place and approached the
//! object placed at position A; (2) adjusted their aim toward the target ...; (3) when they
//! judged that the prosthesis was properly configured, they took over the control and closed
//! the hand; and (4) finally, they transported and dropped the object at position B". The script:
//!
//! 1. **Approach**: the socket travels along the target's approach path
//!    ([`ApproachPath::pose_at`]) over [`UserParams::approach_secs`], with a smooth start and stop.
//!    All along, the user keeps aiming: the pose is recomputed from the wrist angle the hand has
//!    now, because the camera sits off the wrist axis (the mount offset) and turning the wrist
//!    moves the aim; the socket shifts so that the optical axis stays on the aim point.
//! 2. **Aim**: at the grasping distance, the user keeps aiming and waits until the pre-shape has
//!    settled: the hand in the reference's grasp type, not in a thumb transition, wrist and
//!    aperture within tolerance of the filtered reference, for [`UserParams::settle_secs`]; or
//!    until [`UserParams::settle_timeout_secs`] (then takes over anyway, as an impatient user).
//! 3. **Take over**: a wrist extension at [`UserParams::takeover_level`] until the controller is
//!    in volitional mode (paper 2.2), then relaxes.
//! 4. **Reach**: the hand moves in until its grasp centre is on the target's aim point.
//! 5. **Close**: wrist flexion at [`UserParams::close_level`] until the grip force reaches the
//!    holding force (5 N), then relaxes (the hand holds its position).
//! 6. **Lift, carry, lower**: up by [`UserParams::lift_m`], across to area B (50 cm, paper 2.6),
//!    down again.
//! 7. **Open**: wrist extension at [`UserParams::open_level`] until the controller reports the
//!    release (the loss of contact force, the paper's beep, 2.7), then relaxes.
//!
//! Each phase has a timeout; a user who times out gives up and the trial fails with the reason.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use dorsal_core::control::{Mode, Reference};
use dorsal_core::geometry::Isometry3;
use dorsal_core::hand::{GraspType, HandState};
use dorsal_core::time::Timestamp;
use dorsal_drivers::emg::EmgActivation;
use dorsal_drivers::sim::ApproachPath;
use dorsal_drivers::sim::scenes::{AREA_A_M, AREA_B_M};

/// Timing and tolerances of the scripted user.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct UserParams {
    /// Duration of the approach from rest to the grasping distance, seconds. Default 1.5 s: the
    /// brief's 1-2 s for the 0.4 m of the default path, a brisk reach.
    pub approach_secs: f64,
    /// Wrist tolerance around the reference for "settled", radians. Default 5 deg (robin's wrist
    /// tolerance, facts.md "Decision").
    pub settle_wrist_tol_rad: f32,
    /// Aperture tolerance around the reference for "settled", millimetres. Default 10 mm
    /// (robin stops the aperture within 10 mm, facts.md "Decision").
    pub settle_aperture_tol_mm: f32,
    /// How long the pre-shape must stay settled before the takeover, seconds. Default 0.3 s (the
    /// brief): about the human reaction time to a seen event plus a short confirmation look.
    pub settle_secs: f64,
    /// Longest wait for the pre-shape to settle, seconds. Default 5 s: a full wrist turn over
    /// the 160 deg range at half speed (75 deg/s) takes 2.1 s, a grip change through the thumb
    /// transition about 1 s more; a user waits a little longer before taking over regardless.
    pub settle_timeout_secs: f64,
    /// Extensor activation of the takeover burst (fraction of a maximum contraction). Default
    /// 0.6: a moderate contraction, well above robin's 0.15 threshold (the keyboard drive's
    /// level, `KeyDriveParams::default`).
    pub takeover_level: f32,
    /// Longest takeover burst, seconds. Default 1 s: the detector fires 150 ms after the onset
    /// (robin's co-activation window), plus the envelope's 100 ms rise.
    pub takeover_timeout_secs: f64,
    /// Duration of the reach from the grasping distance onto the object, seconds. Default 0.6 s
    /// (a short, careful final movement of about 0.15 m).
    pub reach_secs: f64,
    /// Flexor activation while closing. Default 0.6 (as the takeover level).
    pub close_level: f32,
    /// Longest closing, seconds. Default 2 s: a full close takes 0.37 s at full speed.
    pub close_timeout_secs: f64,
    /// Grip force the user feels as "held", newtons. Default 5 N (robin).
    pub hold_force_n: f32,
    /// Lift above the table before carrying, metres. Default 0.1 (clears the other objects of a
    /// Phase II scene, the tallest of which stands 0.23 m but none in the path).
    pub lift_m: f32,
    /// Duration of the lift and of the lowering, seconds each. Default 0.4 s.
    pub lift_secs: f64,
    /// Duration of the carry from A to B, seconds. Default 1.0 s (0.5 m).
    pub carry_secs: f64,
    /// Extensor activation while opening. Default 0.6.
    pub open_level: f32,
    /// Longest opening, seconds. Default 2 s.
    pub open_timeout_secs: f64,
    /// Longest wait, relaxed, for the controller to return to autonomous mode, seconds.
    /// Default 1 s.
    pub relax_timeout_secs: f64,
    /// Reaction time from the start command to the first movement, seconds. Default 0 (the
    /// scripted user of single trials starts at once; simulated subjects draw their own).
    pub reaction_secs: f64,
    /// Factor on the durations of the approach, reach, lift, carry and lowering. Default 1.
    pub movement_scale: f64,
    /// Aiming error: the optical axis passes this far from the aim point, metres, along two
    /// directions perpendicular to the approach (see [`ScriptedUser::aim_basis`]). Default 0.
    pub aim_offset_m: [f32; 2],
    /// Amplitude of a slow sinusoidal sway of the aim around the offset, metres. Default 0.
    pub aim_sway_m: f32,
    /// Frequency of the sway, hertz. Default 0.5 Hz (postural sway of the arm is below 1 Hz).
    pub aim_sway_hz: f32,
    /// Phases of the sway along the two directions, radians. Default 0.
    pub aim_sway_phase_rad: [f32; 2],
    /// The grasp the experimenter indicated (paper 2.6). When set, the user takes over only once
    /// the settled pre-shape shows it; a settled pre-shape with the other grasp makes them
    /// re-aim (see [`UserParams::correction_fraction`]). Default `None`: any settled pre-shape.
    pub instructed_grasp: Option<GraspType>,
    /// The width of the indicated target, millimetres (the user sees the object). When set, a
    /// settled pre-shape narrower than this does not look right either: the user re-aims.
    /// Default `None`.
    pub instructed_width_mm: Option<f32>,
    /// Part of the aiming error removed at each correction (the user looks at the hand and the
    /// target and moves the aim toward the target). Default 0.6 (own choice: two corrections
    /// remove 84 %).
    pub correction_fraction: f32,
}

impl Default for UserParams {
    fn default() -> Self {
        Self {
            approach_secs: 1.5,
            settle_wrist_tol_rad: 5f32.to_radians(),
            settle_aperture_tol_mm: 10.0,
            settle_secs: 0.3,
            settle_timeout_secs: 5.0,
            takeover_level: 0.6,
            takeover_timeout_secs: 1.0,
            reach_secs: 0.6,
            close_level: 0.6,
            close_timeout_secs: 2.0,
            hold_force_n: 5.0,
            lift_m: 0.1,
            lift_secs: 0.4,
            carry_secs: 1.0,
            open_level: 0.6,
            open_timeout_secs: 2.0,
            relax_timeout_secs: 1.0,
            reaction_secs: 0.0,
            movement_scale: 1.0,
            aim_offset_m: [0.0; 2],
            aim_sway_m: 0.0,
            aim_sway_hz: 0.5,
            aim_sway_phase_rad: [0.0; 2],
            instructed_grasp: None,
            instructed_width_mm: None,
            correction_fraction: 0.6,
        }
    }
}

/// The phase of the task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UserPhase {
    /// Moving towards the object.
    Approach,
    /// Aiming, waiting for the pre-shape.
    Aim,
    /// Extending the wrist to take over.
    TakeOver,
    /// Moving onto the object.
    Reach,
    /// Flexing to close.
    Close,
    /// Lifting.
    Lift,
    /// Carrying to B.
    Carry,
    /// Lowering at B.
    Lower,
    /// Extending to open.
    Open,
    /// Relaxed, waiting for autonomous mode.
    Relax,
    /// Done.
    Done,
    /// Gave up.
    GaveUp,
}

/// What the user sees at a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UserObservation {
    /// Now.
    pub now: Timestamp,
    /// The hand's newest state.
    pub hand: Option<HandState>,
    /// The controller's reference (what the hand is being driven to).
    pub reference: Option<Reference>,
    /// The controller's mode (the user feels the takeover and hears the release beep).
    pub mode: Mode,
}

/// What the user does at a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UserAction {
    /// Where the socket is.
    pub world_from_socket: Isometry3,
    /// The muscle activations.
    pub activation: EmgActivation,
}

/// Progress `elapsed / duration` of a timed phase; a phase of no (or invalid) duration is
/// complete at once.
pub fn progress(elapsed_secs: f64, duration_secs: f64) -> f64 {
    if duration_secs > 0.0 { (elapsed_secs / duration_secs).clamp(0.0, 1.0) } else { 1.0 }
}

/// A smooth point-to-point profile on `[0, 1]`: `3 s^2 - 2 s^3` (zero speed at both ends).
pub fn ease(s: f64) -> f32 {
    let s = s.clamp(0.0, 1.0);
    (s * s * (3.0 - 2.0 * s)) as f32
}

/// The scripted user (see the module docs).
#[derive(Clone, Debug)]
pub struct ScriptedUser {
    params: UserParams,
    path: ApproachPath,
    grasp_center_in_socket_m: Vec3,
    phase: UserPhase,
    start: Option<Timestamp>,
    phase_since: Timestamp,
    settled_since: Option<Timestamp>,
    /// The socket pose the current phase moves from.
    anchor: Isometry3,
    pose: Isometry3,
    reach_m: Vec3,
    was_holding: bool,
    /// Current aiming error (shrinks with each correction), metres.
    aim_offset_m: [f32; 2],
    /// Two unit vectors perpendicular to the approach direction.
    aim_basis: [Vec3; 2],
    /// When the pre-shape first settled (and stayed settled) in the current aim.
    first_settled: Option<Timestamp>,
    corrections: u32,
    gave_up: Option<String>,
    events: Vec<(Timestamp, &'static str, Option<String>)>,
}

impl ScriptedUser {
    /// A user about to approach along `path`; `grasp_center_in_socket_m` is where the hand holds
    /// objects (the world's [`super::world::WorldParams::grasp_center_in_socket_m`]).
    pub fn new(
        params: UserParams,
        path: ApproachPath,
        grasp_center_in_socket_m: Vec3,
        initial_wrist_rad: f32,
    ) -> Self {
        let pose = path.pose_at(0.0, initial_wrist_rad).world_from_socket;
        let aim_basis = Self::aim_basis(&path);
        Self {
            params,
            path,
            grasp_center_in_socket_m,
            phase: UserPhase::Approach,
            start: None,
            phase_since: Timestamp::ZERO,
            settled_since: None,
            anchor: pose,
            pose,
            reach_m: Vec3::ZERO,
            was_holding: false,
            aim_offset_m: params.aim_offset_m,
            aim_basis,
            first_settled: None,
            corrections: 0,
            gave_up: None,
            events: Vec::new(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &UserParams {
        &self.params
    }

    /// The current phase.
    pub fn phase(&self) -> UserPhase {
        self.phase
    }

    /// True once done or given up.
    pub fn finished(&self) -> bool {
        matches!(self.phase, UserPhase::Done | UserPhase::GaveUp)
    }

    /// Why the user gave up, if they did.
    pub fn gave_up(&self) -> Option<&str> {
        self.gave_up.as_deref()
    }

    /// Two unit vectors perpendicular to the path's approach direction: the first horizontal
    /// (world z up), the second completing a right-handed frame; for a vertical approach world x
    /// and y.
    pub fn aim_basis(path: &ApproachPath) -> [Vec3; 2] {
        let d = path.approach_dir().get();
        let u = d.cross(Vec3::Z);
        let u = if u.length() > 1e-3 { u.normalize() } else { Vec3::X };
        [u, d.cross(u).normalize_or(Vec3::Y)]
    }

    /// Aim corrections made so far.
    pub fn corrections(&self) -> u32 {
        self.corrections
    }

    /// When the pre-shape first settled in the final aim (the start of the confirmation look).
    pub fn first_settled(&self) -> Option<Timestamp> {
        self.first_settled
    }

    /// The aiming error now (offset plus sway), world frame, metres.
    fn aim_error_m(&self, now: Timestamp) -> Vec3 {
        let p = &self.params;
        let t = self.start.map_or(0.0, |s| now.secs_since(s)) as f32;
        let w = std::f32::consts::TAU * p.aim_sway_hz * t;
        let e = [
            self.aim_offset_m[0] + p.aim_sway_m * (w + p.aim_sway_phase_rad[0]).sin(),
            self.aim_offset_m[1] + p.aim_sway_m * (w + p.aim_sway_phase_rad[1]).sin(),
        ];
        self.aim_basis[0] * e[0] + self.aim_basis[1] * e[1]
    }

    /// The path pose at `progress`, shifted by the aiming error.
    fn aimed_pose(&self, progress: f32, wrist_rad: f32, now: Timestamp) -> Isometry3 {
        let pose = self.path.pose_at(progress, wrist_rad).world_from_socket;
        Isometry3::new(pose.rotation, pose.translation_m + self.aim_error_m(now))
    }

    /// Events since the last call: (time, kind, detail).
    pub fn take_events(&mut self) -> Vec<(Timestamp, &'static str, Option<String>)> {
        std::mem::take(&mut self.events)
    }

    fn go(&mut self, now: Timestamp, phase: UserPhase, event: &'static str) {
        self.phase = phase;
        self.phase_since = now;
        self.anchor = self.pose;
        self.events.push((now, event, None));
    }

    fn give_up(&mut self, now: Timestamp, why: &str) {
        self.gave_up = Some(why.to_string());
        self.phase = UserPhase::GaveUp;
        self.phase_since = now;
        self.events.push((now, "gave_up", Some(why.to_string())));
    }

    fn settled(&self, obs: &UserObservation) -> bool {
        let (Some(h), Some(r)) = (obs.hand, obs.reference) else { return false };
        obs.mode == Mode::Autonomous
            && !h.thumb_in_transition
            && h.grasp_type == r.grasp_type
            && (h.wrist_rad - r.wrist_rad).abs() <= self.params.settle_wrist_tol_rad
            && (h.aperture_mm - r.size_mm).abs() <= self.params.settle_aperture_tol_mm
    }

    fn moved(&self, offset_m: Vec3) -> Isometry3 {
        Isometry3::new(self.anchor.rotation, self.anchor.translation_m + offset_m)
    }

    /// One step: the pose and the muscles at `obs.now`.
    pub fn step(&mut self, obs: &UserObservation) -> UserAction {
        let now = obs.now;
        let p = self.params;
        if self.start.is_none() {
            self.start = Some(now);
            self.phase_since = now;
            self.events.push((now, "start", None));
        }
        let in_phase = now.secs_since(self.phase_since);
        let wrist = obs.hand.map_or(self.path.range().pronation_max_rad, |h| h.wrist_rad);
        let mut activation = EmgActivation::REST;
        if obs.mode == Mode::Holding {
            self.was_holding = true;
        }
        let scale = if p.movement_scale.is_finite() && p.movement_scale > 0.0 { p.movement_scale } else { 1.0 };
        match self.phase {
            UserPhase::Approach => {
                let moving = in_phase - p.reaction_secs.max(0.0);
                let s = ease(progress(moving, p.approach_secs * scale));
                self.pose = self.aimed_pose(s, wrist, now);
                if moving >= p.approach_secs * scale {
                    self.go(now, UserPhase::Aim, "approach_done");
                }
            }
            UserPhase::Aim => {
                self.pose = self.aimed_pose(1.0, wrist, now);
                if self.settled(obs) {
                    let since = *self.settled_since.get_or_insert(now);
                    self.first_settled.get_or_insert(since);
                    if now.secs_since(since) >= p.settle_secs {
                        let wrong_grasp = p.instructed_grasp.zip(obs.hand).is_some_and(|(g, h)| h.grasp_type != g);
                        let too_narrow = p.instructed_width_mm.zip(obs.hand).is_some_and(|(w, h)| h.aperture_mm < w);
                        let wrong = wrong_grasp || too_narrow;
                        if wrong && in_phase < p.settle_timeout_secs {
                            // The hand shows the other grasp: aim closer to the target, look again.
                            let keep = 1.0 - p.correction_fraction.clamp(0.0, 1.0);
                            self.aim_offset_m = self.aim_offset_m.map(|o| o * keep);
                            self.corrections += 1;
                            self.settled_since = None;
                            self.first_settled = None;
                            self.events.push((now, "re_aim", Some(match obs.hand {
                                Some(h) => format!("hand shows {} at {:.0} mm", h.grasp_type.name(), h.aperture_mm),
                                None => "no hand state".to_string(),
                            })));
                        } else {
                            self.go(now, UserPhase::TakeOver, "settled");
                        }
                    }
                } else {
                    self.settled_since = None;
                    self.first_settled = None;
                    if in_phase >= p.settle_timeout_secs {
                        self.go(now, UserPhase::TakeOver, "settle_timeout");
                    }
                }
            }
            UserPhase::TakeOver => {
                if obs.mode.is_volitional() {
                    let grasp_now = self.pose.transform_point(self.grasp_center_in_socket_m);
                    self.go(now, UserPhase::Reach, "took_over");
                    self.reach_m = self.path.aim_point_m() - grasp_now;
                } else if in_phase >= p.takeover_timeout_secs {
                    self.give_up(now, "the extension burst did not take over");
                } else {
                    self.pose = self.aimed_pose(1.0, wrist, now);
                    activation = EmgActivation::new(0.0, p.takeover_level);
                }
            }
            UserPhase::Reach => {
                self.pose = self.moved(self.reach_m * ease(progress(in_phase, p.reach_secs * scale)));
                if in_phase >= p.reach_secs * scale {
                    self.go(now, UserPhase::Close, "reached");
                }
            }
            UserPhase::Close => {
                let held = obs.hand.is_some_and(|h| h.grip_force_n >= p.hold_force_n);
                if held {
                    self.go(now, UserPhase::Lift, "object_held");
                } else if in_phase >= p.close_timeout_secs {
                    self.give_up(now, "closing did not hold the object");
                } else {
                    activation = EmgActivation::new(p.close_level, 0.0);
                }
            }
            UserPhase::Lift => {
                self.pose = self.moved(Vec3::Z * (p.lift_m * ease(progress(in_phase, p.lift_secs * scale))));
                if in_phase >= p.lift_secs * scale {
                    self.go(now, UserPhase::Carry, "lifted");
                }
            }
            UserPhase::Carry => {
                self.pose = self.moved((AREA_B_M - AREA_A_M) * ease(progress(in_phase, p.carry_secs * scale)));
                if in_phase >= p.carry_secs * scale {
                    self.go(now, UserPhase::Lower, "at_area_b");
                }
            }
            UserPhase::Lower => {
                self.pose = self.moved(Vec3::NEG_Z * (p.lift_m * ease(progress(in_phase, p.lift_secs * scale))));
                if in_phase >= p.lift_secs * scale {
                    self.go(now, UserPhase::Open, "lowered");
                }
            }
            UserPhase::Open => {
                let released = self.was_holding && matches!(obs.mode, Mode::Released | Mode::Autonomous);
                if released {
                    self.go(now, UserPhase::Relax, "released");
                } else if in_phase >= p.open_timeout_secs {
                    self.give_up(now, "opening did not release the object");
                } else {
                    activation = EmgActivation::new(0.0, p.open_level);
                }
            }
            UserPhase::Relax => {
                if obs.mode == Mode::Autonomous || in_phase >= p.relax_timeout_secs {
                    self.go(now, UserPhase::Done, "done");
                }
            }
            UserPhase::Done | UserPhase::GaveUp => {}
        }
        if obs.mode == Mode::Holding {
            self.was_holding = true;
        }
        UserAction { world_from_socket: self.pose, activation }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dorsal_core::frames::{CameraMount, WristRange};
    use dorsal_core::hand::GraspType;
    use dorsal_drivers::sim::{ApproachParams, SceneId, build_scene};

    fn user() -> ScriptedUser {
        let scene = build_scene(SceneId::Phase1(3)).expect("scene");
        let target = scene.target(1).expect("target");
        let path = ApproachPath::new(
            target,
            &ApproachParams::default(),
            WristRange::default(),
            CameraMount::default(),
        )
        .expect("path");
        ScriptedUser::new(UserParams::default(), path, Vec3::new(0.0, 0.0, 0.1), 0.0)
    }

    fn hand(wrist_rad: f32, aperture_mm: f32, force_n: f32) -> HandState {
        HandState {
            timestamp: Timestamp::ZERO,
            wrist_rad,
            aperture_mm,
            grasp_type: GraspType::Palmar,
            thumb_in_transition: false,
            grip_force_n: force_n,
            main_drive_raw: 200,
            emg_counts: [0; 8],
        }
    }

    fn obs(t_secs: f64, h: HandState, r: Option<Reference>, mode: Mode) -> UserObservation {
        UserObservation { now: Timestamp::from_secs(t_secs), hand: Some(h), reference: r, mode }
    }

    #[test]
    fn approaches_waits_for_the_pre_shape_and_takes_over() {
        let mut u = user();
        let r = Reference {
            wrist_rad: 0.0,
            size_mm: 83.0,
            grasp_type: GraspType::Palmar,
            timestamp: Timestamp::ZERO,
        };
        let far = hand(0.0, 40.0, 0.0);
        let a0 = u.step(&obs(0.0, far, None, Mode::Autonomous));
        let path = u.path;
        assert!(
            (a0.world_from_socket.translation_m - path.pose_at(0.0, 0.0).world_from_socket.translation_m)
                .length()
                < 1e-5
        );
        let mid = u.step(&obs(0.75, far, None, Mode::Autonomous));
        let half = path.pose_at(0.5, 0.0).world_from_socket.translation_m;
        assert!((mid.world_from_socket.translation_m - half).length() < 1e-4, "eased half way at half time");
        u.step(&obs(1.5, far, None, Mode::Autonomous));
        assert_eq!(u.phase(), UserPhase::Aim);
        // Not settled: aperture 40 mm against 83.
        u.step(&obs(1.6, far, Some(r), Mode::Autonomous));
        assert_eq!(u.phase(), UserPhase::Aim);
        let good = hand(0.02, 80.0, 0.0);
        u.step(&obs(1.7, good, Some(r), Mode::Autonomous));
        u.step(&obs(1.9, good, Some(r), Mode::Autonomous));
        assert_eq!(u.phase(), UserPhase::Aim, "settled for 0.2 s only");
        u.step(&obs(2.0, good, Some(r), Mode::Autonomous));
        assert_eq!(u.phase(), UserPhase::TakeOver);
        let burst = u.step(&obs(2.01, good, Some(r), Mode::Autonomous));
        assert!(burst.activation.extensor > 0.5 && burst.activation.flexor == 0.0);
        let relaxed = u.step(&obs(2.2, good, Some(r), Mode::Volitional));
        assert_eq!(relaxed.activation, EmgActivation::REST);
        assert_eq!(u.phase(), UserPhase::Reach);
        let kinds: Vec<&str> = u.take_events().into_iter().map(|e| e.1).collect();
        assert_eq!(kinds, vec!["start", "approach_done", "settled", "took_over"]);
    }

    #[test]
    fn re_aims_when_the_pre_shape_shows_the_wrong_grasp_or_is_too_narrow() {
        let scene = build_scene(SceneId::Phase1(3)).expect("scene");
        let path = ApproachPath::new(
            scene.target(1).expect("target"),
            &ApproachParams::default(),
            WristRange::default(),
            CameraMount::default(),
        )
        .expect("path");
        let params = UserParams {
            aim_offset_m: [0.02, 0.0],
            instructed_grasp: Some(GraspType::Lateral),
            instructed_width_mm: Some(53.0),
            ..UserParams::default()
        };
        let mut u = ScriptedUser::new(params, path, Vec3::new(0.0, 0.0, 0.1), 0.0);
        let r = |g| Reference { wrist_rad: 0.0, size_mm: 83.0, grasp_type: g, timestamp: Timestamp::ZERO };
        let palmar = hand(0.0, 83.0, 0.0);
        // Aiming 20 mm off: the optical axis misses the aim point by the offset.
        let a = u.step(&obs(0.0, palmar, None, Mode::Autonomous));
        let on_target = path.pose_at(0.0, 0.0).world_from_socket.translation_m;
        assert!(((a.world_from_socket.translation_m - on_target).length() - 0.02).abs() < 1e-4);
        let mut t = 1.5;
        while t < 2.0 {
            u.step(&obs(t, palmar, Some(r(GraspType::Palmar)), Mode::Autonomous));
            t += 0.01;
        }
        assert_eq!(u.phase(), UserPhase::Aim, "a settled palmar pre-shape is not the lateral one asked for");
        assert!(u.corrections() >= 1);
        let kinds: Vec<&str> = u.take_events().into_iter().map(|e| e.1).collect();
        assert!(kinds.contains(&"re_aim"), "{kinds:?}");
        let b = u.step(&obs(t, palmar, Some(r(GraspType::Palmar)), Mode::Autonomous));
        let aimed = path.pose_at(1.0, 0.0).world_from_socket.translation_m;
        assert!((b.world_from_socket.translation_m - aimed).length() < 0.02 * 0.4 + 1e-4, "the aim moved closer");
        // A lateral pre-shape narrower than the 53 mm object does not look right either.
        let mut lateral_narrow = hand(0.0, 40.0, 0.0);
        lateral_narrow.grasp_type = GraspType::Lateral;
        let narrow_ref = Reference { size_mm: 40.0, ..r(GraspType::Lateral) };
        let before = u.corrections();
        for _ in 0..60 {
            t += 0.01;
            u.step(&obs(t, lateral_narrow, Some(narrow_ref), Mode::Autonomous));
        }
        assert_eq!(u.phase(), UserPhase::Aim);
        assert!(u.corrections() > before);
        let mut lateral_wide = lateral_narrow;
        lateral_wide.aperture_mm = 70.0;
        let wide_ref = Reference { size_mm: 70.0, ..narrow_ref };
        for _ in 0..60 {
            t += 0.01;
            u.step(&obs(t, lateral_wide, Some(wide_ref), Mode::Autonomous));
        }
        assert_eq!(u.phase(), UserPhase::TakeOver);
    }

    #[test]
    fn re_aims_when_the_wrist_turns() {
        let mut u = user();
        let h0 = hand(0.0, 40.0, 0.0);
        let a = u.step(&obs(0.5, h0, None, Mode::Autonomous));
        let mut u2 = user();
        let turned = hand(1.2, 40.0, 0.0);
        let b = u2.step(&obs(0.5, turned, None, Mode::Autonomous));
        // Same orientation of the socket, shifted so that the offset camera still aims.
        assert!(a.world_from_socket.rotation.angle_between(b.world_from_socket.rotation) < 1e-5);
        assert!((a.world_from_socket.translation_m - b.world_from_socket.translation_m).length() > 0.01);
    }

    #[test]
    fn gives_up_when_the_takeover_never_comes() {
        let mut u = user();
        let h = hand(0.0, 40.0, 0.0);
        let mut t = 0.0;
        while !u.finished() && t < 20.0 {
            u.step(&obs(t, h, None, Mode::Autonomous));
            t += 0.01;
        }
        assert_eq!(u.phase(), UserPhase::GaveUp);
        assert!(u.gave_up().is_some_and(|w| w.contains("take over")));
        // Approach 1.5 s + settle timeout 5 s + takeover timeout 1 s.
        assert!((t - 7.5).abs() < 0.05, "gave up at {t}");
    }
}
