//! The controller: proportional control of wrist and aperture in autonomous mode (paper 2.2,
//! Figure 2), direct EMG control in the volitional modes, the thumb transition, and the safety
//! rules. Pure: it is stepped by the caller with explicit timestamps (100 Hz in the paper) and
//! reads no clock.
//!
//! ## Autonomous control (paper 2.2)
//! The state `x = (x1, x2)` is the wrist angle and the aperture normalised to `[0, 1]` of their
//! ranges: `x1 = WristRange::normalise(wrist)`, `x2 = aperture / max aperture of the grip`; the
//! reference `x_REF` comes from the decision the same way. The control law is
//! `u = K (x_REF - x)` per axis with gains `K1` (wrist) and `K2` (aperture), in normalised units
//! per second, zero inside a per-axis deadband. `u` becomes a physical speed
//! (`u1 * 160 deg/s`, `u2 * max aperture mm/s`), is limited to half of the hand's maximum speed
//! (paper 3.1: 12.5 rpm wrist, 162.5 mm/s grip) and is sent as a fraction of the full speed
//! (25 rpm, 325 mm/s = command value 1.0, assuming the hand's speed is linear in the command).
//! A grasp type change goes through the thumb transition ([`super::thumb`]) while the wrist
//! keeps tracking.
//!
//! ## Safety
//! - A stop input always gives zero velocity and [`Mode::Stopped`] until released.
//! - Autonomous motion stops (zero velocity, mode unchanged) when the newest perception result
//!   (the reference) is older than `max_reference_age_secs`, when the hand state is older than
//!   `max_hand_age_secs` (link loss), when either is missing, or when the reference is not
//!   finite. A timestamp more than the same age in the future counts as stale too (clocks out
//!   of step).
//! - EMG older than `max_emg_age_secs` counts as rest: volitional motion stops.
//! - Commands are built with [`VelocityCommand::from_channels`], which clamps every channel to
//!   `[0, 1]` and turns NaN into 0: the output is never NaN.

use serde::{Deserialize, Serialize};

use super::emg::{EmgActivity, EmgDetector, EmgNormalised, EmgParams, secs_to_ns};
use super::mode::{Intent, Mode, ModeEvent, ModeMachine, ModeParams, VolitionalDof};
use super::thumb::{GripAction, ThumbParams, ThumbPhase, ThumbTransition};
use crate::decision::FilteredDecision;
use crate::frames::WristRange;
use crate::hand::{GraspType, HandState, VelocityCommand};
use crate::time::Timestamp;

/// Revolutions per minute to radians per second.
const RPM_TO_RAD_S: f32 = std::f32::consts::TAU / 60.0;

/// The reference configuration `x_REF` (from [`FilteredDecision`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// Wrist reference, radians, pronation positive.
    pub wrist_rad: f32,
    /// Aperture reference, millimetres.
    pub size_mm: f32,
    /// Grasp type reference.
    pub grasp_type: GraspType,
    /// When the perception result behind it was produced.
    pub timestamp: Timestamp,
}

impl Reference {
    /// The reference of a filtered decision.
    pub fn from_filtered(f: &FilteredDecision) -> Self {
        Self { wrist_rad: f.wrist_rad, size_mm: f.size_mm, grasp_type: f.grasp_type, timestamp: f.timestamp }
    }

    fn is_finite(&self) -> bool {
        self.wrist_rad.is_finite() && self.size_mm.is_finite()
    }
}

/// Gains, deadbands, speeds and timeouts of the controller.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ControllerParams {
    /// `K1`, wrist gain, 1/s (normalised units per second per unit of error). Default 4/s:
    /// the closed loop `x' = K (x_REF - x)` has time constant `1/K` = 0.25 s and is within 2 %
    /// of a step after `4/K` = 1 s; at 100 Hz `K dt` = 0.04, far below the 1.0 at which the
    /// discrete loop would overshoot, and a first-order loop with a transport delay `tau`
    /// stays free of overshoot for `K tau < 1/e`, i.e. up to 90 ms of link and motor delay.
    pub wrist_gain_per_s: f32,
    /// `K2`, aperture gain, 1/s. Default 4/s (same reasoning).
    pub size_gain_per_s: f32,
    /// Wrist deadband, radians. Default 3 deg: about two counts of the hand's wrist byte
    /// (facts.md: int8 +-100 % mapped to +-160 deg, 1.6 deg per count), so that the loop does
    /// not chatter on the sensor's last bit.
    pub wrist_deadband_rad: f32,
    /// Aperture deadband, millimetres. Default 3 mm: about two main-drive counts (110 mm over
    /// 95 counts palmar, 70 mm over 90 counts lateral).
    pub size_deadband_mm: f32,
    /// The hand's full wrist speed (command value 1.0), rad/s. Default 25 rpm (paper 3.1).
    pub wrist_full_speed_rad_s: f32,
    /// The hand's full grip speed (command value 1.0), mm/s. Default 325 mm/s (paper 3.1).
    pub grip_full_speed_mm_s: f32,
    /// Autonomous wrist speed limit, rad/s. Default 12.5 rpm, half the maximum (paper 3.1).
    pub wrist_speed_limit_rad_s: f32,
    /// Autonomous grip speed limit, mm/s. Default 162.5 mm/s, half the maximum (paper 3.1).
    pub grip_speed_limit_mm_s: f32,
    /// Command value of a fully driven EMG channel in volitional control. Default 1.0 (robin's
    /// direct control maps the activation above threshold onto the whole command range; the
    /// paper's half-speed limit is stated for the autonomous motion).
    pub volitional_full_command: f32,
    /// Oldest usable reference, seconds. Default 0.1 s (Dorsal's safety rule). The paper's
    /// pipeline produced results at 5-16 Hz (60-200 ms apart, paper 3.1); with a slower
    /// pipeline than 10 Hz autonomous motion pauses between results, so raise this for it.
    pub max_reference_age_secs: f64,
    /// Oldest usable hand state, seconds. Default 0.1 s: ten missed 100 Hz datagrams.
    pub max_hand_age_secs: f64,
    /// Oldest usable EMG sample, seconds. Default 0.1 s (EMG comes in the same 100 Hz datagrams).
    pub max_emg_age_secs: f64,
    /// The wrist's range (paper 2.3).
    pub wrist_range: WristRange,
    /// Thumb transition tolerances.
    pub thumb: ThumbParams,
    /// Mode machine thresholds.
    pub mode: ModeParams,
    /// EMG detection thresholds.
    pub emg: EmgParams,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            wrist_gain_per_s: 4.0,
            size_gain_per_s: 4.0,
            wrist_deadband_rad: 3f32.to_radians(),
            size_deadband_mm: 3.0,
            wrist_full_speed_rad_s: 25.0 * RPM_TO_RAD_S,
            grip_full_speed_mm_s: 325.0,
            wrist_speed_limit_rad_s: 12.5 * RPM_TO_RAD_S,
            grip_speed_limit_mm_s: 162.5,
            volitional_full_command: 1.0,
            max_reference_age_secs: 0.1,
            max_hand_age_secs: 0.1,
            max_emg_age_secs: 0.1,
            wrist_range: WristRange::default(),
            thumb: ThumbParams::default(),
            mode: ModeParams::default(),
            emg: EmgParams::default(),
        }
    }
}

/// What the controller gets each step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControlInputs {
    /// The newest hand state, if any.
    pub hand: Option<HandState>,
    /// The newest reference, if any.
    pub reference: Option<Reference>,
    /// The newest smoothed, normalised EMG, if any.
    pub emg: Option<EmgNormalised>,
    /// The stop input.
    pub stop: bool,
}

/// What the controller is doing, for display.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlStatus {
    /// Stopped by the stop input.
    Stopped,
    /// No hand state, or one with non-finite fields: autonomous motion stopped.
    NoHand,
    /// The hand state is too old (link loss): autonomous motion stopped.
    StaleHand,
    /// No reference yet: autonomous motion stopped.
    NoReference,
    /// The newest perception result is too old: autonomous motion stopped.
    StaleReference,
    /// The reference is not finite: autonomous motion stopped.
    InvalidReference,
    /// Moving towards the reference.
    Tracking,
    /// Both axes inside their deadbands.
    Converged,
    /// Opening fully before a grasp type change.
    ThumbOpening,
    /// Moving the thumb to the other grip.
    ThumbSwitching,
    /// Under EMG control.
    Volitional,
}

/// What the controller gives each step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlOutput {
    /// The velocity command (timestamped `now`).
    pub command: VelocityCommand,
    /// The mode after this step.
    pub mode: Mode,
    /// Mode transitions made in this step.
    pub events: Vec<ModeEvent>,
    /// What the controller is doing.
    pub status: ControlStatus,
    /// The volitional DoF.
    pub dof: VolitionalDof,
    /// The thumb transition phase.
    pub thumb: ThumbPhase,
    /// This step's EMG activity, if fresh EMG was given.
    pub emg: Option<EmgActivity>,
    /// Normalised errors `x_REF - x` (wrist, aperture) when autonomous control ran.
    pub error: Option<[f32; 2]>,
}

/// The controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Controller {
    params: ControllerParams,
    detector: EmgDetector,
    modes: ModeMachine,
    thumb: ThumbTransition,
}

/// `|now - t| <= max_secs`, compared in whole nanoseconds.
fn age_ok(now: Timestamp, t: Timestamp, max_secs: f64) -> bool {
    now.as_ns().abs_diff(t.as_ns()) <= secs_to_ns(max_secs)
}

fn hand_is_finite(h: &HandState) -> bool {
    h.wrist_rad.is_finite() && h.aperture_mm.is_finite() && h.grip_force_n.is_finite()
}

/// Channels `[palmar close, palmar open, lateral close, lateral open]` for a signed grip
/// command in `grip` (positive opens).
fn grip_channels(grip: GraspType, signed: f32) -> [f32; 4] {
    let (close, open) = (signed.min(0.0).abs(), signed.max(0.0));
    match grip {
        GraspType::Palmar => [close, open, 0.0, 0.0],
        GraspType::Lateral => [0.0, 0.0, close, open],
    }
}

fn command(now: Timestamp, grip: [f32; 4], wrist_signed: f32) -> VelocityCommand {
    let pro = wrist_signed.max(0.0);
    let sup = wrist_signed.min(0.0).abs();
    VelocityCommand::from_channels(now, [grip[0], grip[1], grip[2], grip[3], pro, sup, 0.0, 0.0])
}

impl Controller {
    /// A controller in autonomous mode.
    pub fn new(params: ControllerParams) -> Self {
        Self {
            params,
            detector: EmgDetector::new(params.emg),
            modes: ModeMachine::new(params.mode, params.emg.onset_threshold),
            thumb: ThumbTransition::new(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.modes.mode()
    }

    /// One control step at `now`.
    pub fn step(&mut self, now: Timestamp, inputs: &ControlInputs) -> ControlOutput {
        let p = self.params;
        let (hand, hand_status) = match inputs.hand {
            None => (None, ControlStatus::NoHand),
            Some(h) if !hand_is_finite(&h) => (None, ControlStatus::NoHand),
            Some(h) if !age_ok(now, h.timestamp, p.max_hand_age_secs) => (None, ControlStatus::StaleHand),
            Some(h) => (Some(h), ControlStatus::Tracking),
        };
        let activity = inputs
            .emg
            .filter(|e| age_ok(now, e.timestamp, p.max_emg_age_secs))
            .map(|e| self.detector.push(&e));
        let step = self.modes.step(now, inputs.stop, hand.as_ref(), activity.as_ref());
        if !step.events.is_empty() {
            self.thumb.reset();
        }
        let mode = self.modes.mode();
        let mut error = None;
        let (command, status) = match mode {
            Mode::Stopped => (VelocityCommand::stop(now), ControlStatus::Stopped),
            Mode::Autonomous => match (hand, inputs.reference) {
                (None, _) => (VelocityCommand::stop(now), hand_status),
                (Some(_), None) => (VelocityCommand::stop(now), ControlStatus::NoReference),
                (Some(_), Some(r)) if !r.is_finite() => {
                    (VelocityCommand::stop(now), ControlStatus::InvalidReference)
                }
                (Some(_), Some(r)) if !age_ok(now, r.timestamp, p.max_reference_age_secs) => {
                    (VelocityCommand::stop(now), ControlStatus::StaleReference)
                }
                (Some(h), Some(r)) => {
                    let (c, s, e) = self.autonomous(now, &h, &r);
                    error = Some(e);
                    (c, s)
                }
            },
            Mode::Volitional | Mode::Holding | Mode::Released => {
                (self.volitional(now, hand.as_ref(), step.intent), ControlStatus::Volitional)
            }
        };
        ControlOutput {
            command,
            mode,
            events: step.events,
            status,
            dof: self.modes.dof(),
            thumb: self.thumb.phase(),
            emg: activity,
            error,
        }
    }

    /// `u = K (x_REF - x)` on both axes; returns the command, the status and the errors.
    fn autonomous(
        &mut self,
        now: Timestamp,
        h: &HandState,
        r: &Reference,
    ) -> (VelocityCommand, ControlStatus, [f32; 2]) {
        let p = &self.params;
        let range = &p.wrist_range;
        let span = range.span_rad();
        let e1 = range.normalise(r.wrist_rad) - range.normalise(h.wrist_rad);
        let wrist_converged = e1.abs() * span <= p.wrist_deadband_rad;
        let wrist_rate = if wrist_converged {
            0.0
        } else {
            (p.wrist_gain_per_s * e1 * span).clamp(-p.wrist_speed_limit_rad_s, p.wrist_speed_limit_rad_s)
        };
        let wrist_cmd = wrist_rate / p.wrist_full_speed_rad_s;
        let open_cmd = p.grip_speed_limit_mm_s / p.grip_full_speed_mm_s;
        let (grip, status, e2) = match self.thumb.step(now, h, r.grasp_type, &p.thumb) {
            GripAction::Track(g) => {
                let max = g.max_aperture_mm();
                let e2 = (r.size_mm.clamp(0.0, max) - h.aperture_mm.clamp(0.0, max)) / max;
                let size_converged = e2.abs() * max <= p.size_deadband_mm;
                let rate = if size_converged {
                    0.0
                } else {
                    (p.size_gain_per_s * e2 * max).clamp(-p.grip_speed_limit_mm_s, p.grip_speed_limit_mm_s)
                };
                let status = if size_converged && wrist_converged {
                    ControlStatus::Converged
                } else {
                    ControlStatus::Tracking
                };
                (grip_channels(g, rate / p.grip_full_speed_mm_s), status, e2)
            }
            GripAction::Open(g) => {
                let status = match self.thumb.phase() {
                    ThumbPhase::Opening { .. } => ControlStatus::ThumbOpening,
                    _ => ControlStatus::ThumbSwitching,
                };
                let max = r.grasp_type.max_aperture_mm();
                let e2 = (r.size_mm.clamp(0.0, max) - h.aperture_mm.clamp(0.0, max)) / max;
                (grip_channels(g, open_cmd), status, e2)
            }
        };
        (command(now, grip, wrist_cmd), status, [e1, e2])
    }

    /// Direct proportional control from the user's intent in the current DoF.
    fn volitional(&mut self, now: Timestamp, hand: Option<&HandState>, intent: Intent) -> VelocityCommand {
        let full = self.params.volitional_full_command;
        let dof = self.modes.dof();
        match (dof.grasp(), intent) {
            (_, Intent::Rest) => {
                self.thumb.reset();
                VelocityCommand::stop(now)
            }
            (None, Intent::Flex(d)) => command(now, [0.0; 4], d * full),
            (None, Intent::Extend(d)) => command(now, [0.0; 4], -d * full),
            (Some(g), Intent::Flex(d)) => {
                self.thumb.reset();
                // Close in the grip the hand is in (or is moving to).
                let grip = match hand {
                    Some(h) if !h.thumb_in_transition => h.grasp_type,
                    _ => g,
                };
                command(now, grip_channels(grip, -d * full), 0.0)
            }
            (Some(g), Intent::Extend(d)) => {
                // Opening in another grip goes through the thumb transition.
                let grip = match hand {
                    Some(h) => match self.thumb.step(now, h, g, &self.params.thumb) {
                        GripAction::Track(x) | GripAction::Open(x) => x,
                    },
                    None => g,
                };
                command(now, grip_channels(grip, d * full), 0.0)
            }
        }
    }
}
