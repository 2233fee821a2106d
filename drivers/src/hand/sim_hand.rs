//! The simulated Michelangelo hand (paper 2.1: two degrees of freedom, wrist rotation and
//! open/close in palmar or lateral grip; facts.md "Control" and "Prosthesis link").
//!
//! ## Model
//! The caller steps the hand with explicit time ([`SimHand::step`]); it integrates in fixed ticks
//! of [`SimHandParams::tick_secs`] (10 ms, the hand's 100 Hz) and reports one state per tick.
//!
//! - **Wrist**: angle `w` (pronation positive) with velocity `(pronation - supination) * W`,
//!   `W` = 25 rpm full speed (paper 3.1 caps it at half, 12.5 rpm), stopped at the paper's range
//!   (70 deg supination, 90 deg pronation, [`WristRange`]).
//! - **Main drive**: one position `p` in raw units 0-255, exactly the state datagram's byte 0:
//!   lateral open 0 .. lateral closed 90, thumb transition 90..160, palmar closed 160 .. palmar
//!   open 255. Each velocity channel drives `p` towards its end of that axis at `v * P`:
//!   palmar close -> 160, palmar open -> 255, lateral close -> 90, lateral open -> 0. So within a
//!   grip, open and close move the fingers and stop at the grip's ends; the other grip's command
//!   moves the drive past the end of this grip's range, through the transition region where the
//!   thumb swings over, into the other grip. `P = 95 / 0.37` raw/s: a full palmar close (raw 255
//!   to 160) takes 0.37 s at full speed (facts.md); that is a mean of 297 mm/s over robin's
//!   aperture polynomial, against the 325 mm/s peak finger speed of the paper (3.1).
//! - **Acceleration**: both drives follow their commanded velocity through a first-order lag,
//!   `v += (v_cmd - v) * (1 - exp(-dt / tau))`, tau = 20 ms: small DC gear motors reach speed in a
//!   few tens of milliseconds; it adds about tau to a full close (0.37 s -> about 0.39 s). A drive
//!   that is told to stop coasts no further than the next grip end.
//! - **Position commands** move both drives towards their targets at
//!   [`SimHandParams::position_speed`] of full speed.
//! - **Contact** ([`ContactModel`]): an object of width `d` is between the fingers once the
//!   aperture has been wider than `d` in a grip. Closing below `d` then compresses it:
//!   `F = k * (d - aperture)`, up to the grip's maximum (70 N palmar, 60 N lateral) where the
//!   drive stalls. The object is held while `F >= 5 N` (robin). Once held, it drops (the contact
//!   object is removed and a release is counted) when the hand opens until the fingers leave it.
//! - **Watchdog**: no command for [`SimHandParams::watchdog_secs`] (100 ms) stops both drives.
//!
//! Datagram bytes the sim fills beyond the documented fields: thumb drive (byte 1) 0 in lateral,
//! 255 in palmar, linear through the transition; rotation drive (byte 2) the wrist mapped
//! linearly from -160..160 deg onto 0..255; force raw (byte 4) the force as a fraction of the
//! grip's maximum times 255; flexion (bytes 3, 8) 0, as the paper's hand has no flexion unit
//! (2.1: two degrees of freedom), so flexion and extension commands are ignored; controller state
//! and overhead 0. During the transition the reported grasp type (byte 5) stays the grip the
//! thumb was last fully in.
//!
//! The reported [`HandState`] is what the real hand would report: it is decoded from the state
//! datagram the sim builds ([`SimHand::datagram`]), so the wrist is quantised to byte 7's 1.6 deg
//! and the force to byte 9's 1 %. [`SimHand::truth`] gives the unquantised simulation.

use dorsal_core::frames::WristRange;
use dorsal_core::hand::{GraspType, HandState, VelocityCommand};
use dorsal_core::time::Timestamp;
use serde::{Deserialize, Serialize};

use super::wire::{
    self, DriveRegion, EMG_CHANNELS, HandCommand, LATERAL_CLOSED_RAW, LATERAL_OPEN_RAW, PALMAR_CLOSED_RAW,
    PALMAR_OPEN_RAW, PERCENT_FULL_SCALE, PositionCommand, StateDatagram, WireParams,
    aperture_from_main_drive,
};
use crate::emg::{EmgActivation, EmgSimulator};

/// Largest value of a raw drive byte.
const RAW_FULL_SCALE: f32 = 255.0;
/// Bisection steps when finding the stall position (2^-30 of the tick's travel: far below a raw
/// count).
const STALL_BISECTION_STEPS: usize = 30;
/// Distance below which a drive counts as at its target, raw counts / radians.
const AT_TARGET: f32 = 1e-4;
/// Speed below which a decelerating drive with no demand counts as stopped, raw/s and rad/s
/// (the lag decays exponentially and would never reach zero; this is 1e-5 of full speed).
const STOPPED_SPEED: f32 = 1e-3;

/// Parameters of [`SimHand`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimHandParams {
    /// Integration tick and state period, seconds. Default 0.01 s (paper 2.1: 100 Hz).
    pub tick_secs: f64,
    /// Wrist rotation at full speed, rad/s. Default 25 rpm = 2.618 rad/s (paper 3.1: half speed is
    /// 12.5 rpm).
    pub wrist_full_speed_rad_per_s: f32,
    /// Main drive at full speed, raw counts per second. Default 95 / 0.37 = 256.8: palmar full
    /// close (raw 255 -> 160) in 0.37 s (facts.md, Front. Syst. Neurosci. 2015).
    pub main_drive_full_speed_raw_per_s: f32,
    /// Time constant of the drives' velocity lag, seconds. Default 0.02 s (see the module docs).
    pub acceleration_time_constant_secs: f32,
    /// No command for this long stops the hand, seconds. Default 0.1 s (Dorsal's link safety rule:
    /// ten missed 100 Hz commands).
    pub watchdog_secs: f64,
    /// Wrist range of motion. Default the paper's (2.3): 70 deg supination, 90 deg pronation.
    pub wrist_range: WristRange,
    /// Wrist angle at start, radians. Default 0 (neutral, thumb up): own choice.
    pub initial_wrist_rad: f32,
    /// Main drive position at start, raw. Default 255 (palmar, fully open): own choice, the
    /// Michelangelo's usual resting grip.
    pub initial_main_drive_raw: f32,
    /// Grip force from which an object counts as held, newtons. Default 5 N (robin).
    pub hold_force_n: f32,
    /// Speed of position-command moves, fraction of full speed. Default 0.5 (paper 3.1 limits
    /// movements to half the maximum speed).
    pub position_speed: f32,
    /// Most ticks one step integrates; a longer gap is skipped with the hand standing still.
    /// Default 100 (1 s at 100 Hz; the watchdog has long stopped the hand by then).
    pub max_catch_up_ticks: u32,
    /// Wire mapping used to build the reported state. Default [`WireParams::default`].
    pub wire: WireParams,
}

impl Default for SimHandParams {
    fn default() -> Self {
        Self {
            tick_secs: 0.01,
            wrist_full_speed_rad_per_s: 25.0 * std::f32::consts::TAU / 60.0,
            main_drive_full_speed_raw_per_s: (PALMAR_OPEN_RAW - PALMAR_CLOSED_RAW) / 0.37,
            acceleration_time_constant_secs: 0.02,
            watchdog_secs: 0.1,
            wrist_range: WristRange::default(),
            initial_wrist_rad: 0.0,
            initial_main_drive_raw: PALMAR_OPEN_RAW,
            hold_force_n: 5.0,
            position_speed: 0.5,
            max_catch_up_ticks: 100,
            wire: WireParams::default(),
        }
    }
}

/// A rejected simulator parameter.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimHandError {
    /// A parameter is out of range.
    #[error("simulated hand parameter {field} = {value} is invalid: {reason}")]
    BadParameter {
        /// The parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// The wire parameters are invalid.
    #[error("simulated hand wire parameters: {0}")]
    Wire(#[from] wire::WireError),
}

fn check(field: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<(), SimHandError> {
    if ok && value.is_finite() { Ok(()) } else { Err(SimHandError::BadParameter { field, value, reason }) }
}

impl SimHandParams {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), SimHandError> {
        check("tick_secs", self.tick_secs, self.tick_secs >= 1e-6, "must be at least 1 us")?;
        let w = f64::from(self.wrist_full_speed_rad_per_s);
        check("wrist_full_speed_rad_per_s", w, w > 0.0, "must be positive")?;
        let p = f64::from(self.main_drive_full_speed_raw_per_s);
        check("main_drive_full_speed_raw_per_s", p, p > 0.0, "must be positive")?;
        let tau = f64::from(self.acceleration_time_constant_secs);
        check("acceleration_time_constant_secs", tau, tau >= 0.0, "must not be negative")?;
        check("watchdog_secs", self.watchdog_secs, self.watchdog_secs > 0.0, "must be positive")?;
        let r = self.wrist_range;
        let (s, pr) = (f64::from(r.supination_max_rad), f64::from(r.pronation_max_rad));
        check("wrist_range.supination_max_rad", s, s >= 0.0, "must not be negative")?;
        check("wrist_range.pronation_max_rad", pr, pr >= 0.0, "must not be negative")?;
        let w0 = f64::from(self.initial_wrist_rad);
        check("initial_wrist_rad", w0, w0 >= -s && w0 <= pr, "must lie in the wrist range")?;
        let d0 = f64::from(self.initial_main_drive_raw);
        check("initial_main_drive_raw", d0, (0.0..=255.0).contains(&d0), "must lie in 0..=255")?;
        let h = f64::from(self.hold_force_n);
        check("hold_force_n", h, h > 0.0, "must be positive")?;
        let ps = f64::from(self.position_speed);
        check("position_speed", ps, ps > 0.0 && ps <= 1.0, "must lie in (0, 1]")?;
        let m = f64::from(self.max_catch_up_ticks);
        check("max_catch_up_ticks", m, self.max_catch_up_ticks > 0, "must be positive")?;
        self.wire.validate()?;
        Ok(())
    }
}

/// The simulated object between the fingers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactModel {
    /// Width of the object part across the grip, millimetres; `None` = nothing to grasp.
    pub object_width_mm: Option<f32>,
    /// Contact stiffness of object and finger pads, N/mm. Default 10 N/mm: own choice for a firm
    /// object with soft pads; 70 N builds up over 7 mm of squeeze, about 25 ms at full speed.
    pub stiffness_n_per_mm: f32,
}

impl Default for ContactModel {
    fn default() -> Self {
        Self { object_width_mm: None, stiffness_n_per_mm: 10.0 }
    }
}

impl ContactModel {
    /// An object of `width_mm` with the default stiffness.
    pub fn object(width_mm: f32) -> Self {
        Self { object_width_mm: Some(width_mm), ..Self::default() }
    }

    /// Checks the width is finite and positive and the stiffness positive.
    pub fn validate(&self) -> Result<(), SimHandError> {
        if let Some(d) = self.object_width_mm {
            check("object_width_mm", f64::from(d), d > 0.0, "must be positive")?;
        }
        let k = f64::from(self.stiffness_n_per_mm);
        check("stiffness_n_per_mm", k, k > 0.0, "must be positive")
    }
}

/// Whether the hand holds the object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum GripStatus {
    /// No contact force.
    Free,
    /// Touching the object with less than the hold force.
    Touching,
    /// Holding it: force at least [`SimHandParams::hold_force_n`].
    Held,
}

/// The simulation's own, unquantised state (ground truth for tests and the GUI).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimHandTruth {
    /// Simulation time of the last tick.
    pub timestamp: Timestamp,
    /// Wrist angle, radians, pronation positive.
    pub wrist_rad: f32,
    /// Wrist velocity, rad/s.
    pub wrist_velocity_rad_per_s: f32,
    /// Main drive position, raw units (continuous).
    pub main_drive_raw: f32,
    /// Main drive velocity, raw units per second.
    pub main_drive_velocity_raw_per_s: f32,
    /// Aperture, millimetres.
    pub aperture_mm: f32,
    /// Grip force, newtons.
    pub grip_force_n: f32,
    /// The grip the thumb is in, or was last in while in transition.
    pub grasp_type: GraspType,
    /// True while the main drive is in the transition region.
    pub thumb_in_transition: bool,
    /// Hold status.
    pub grip: GripStatus,
    /// True while the object lies between the fingers.
    pub object_between_fingers: bool,
    /// True when the watchdog has stopped the hand since the last command.
    pub watchdog_tripped: bool,
}

/// What the hand is currently doing.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Demand {
    Stop,
    Velocity(VelocityCommand),
    Position(PositionCommand),
}

/// The simulated hand (see the module docs).
#[derive(Clone, Debug)]
pub struct SimHand {
    params: SimHandParams,
    contact: ContactModel,
    wrist_rad: f32,
    wrist_vel: f32,
    drive_raw: f32,
    drive_vel: f32,
    force_n: f32,
    grip_type: GraspType,
    object_between_fingers: bool,
    was_held: bool,
    releases: u32,
    last_release_at: Option<Timestamp>,
    demand: Demand,
    last_command_at: Option<Timestamp>,
    watchdog_tripped: bool,
    sim_time: Option<Timestamp>,
    ticks: u64,
    emg: Option<EmgSimulator>,
    activation: EmgActivation,
    emg_counts: [u16; EMG_CHANNELS],
    datagram: StateDatagram,
    state: HandState,
}

impl SimHand {
    /// A hand at its initial position with nothing to grasp.
    pub fn new(params: SimHandParams) -> Result<Self, SimHandError> {
        params.validate()?;
        let grip_type =
            DriveRegion::of(params.initial_main_drive_raw).grasp_type().unwrap_or(GraspType::Palmar);
        let mut hand = Self {
            params,
            contact: ContactModel::default(),
            wrist_rad: params.initial_wrist_rad,
            wrist_vel: 0.0,
            drive_raw: params.initial_main_drive_raw,
            drive_vel: 0.0,
            force_n: 0.0,
            grip_type,
            object_between_fingers: false,
            was_held: false,
            releases: 0,
            last_release_at: None,
            demand: Demand::Stop,
            last_command_at: None,
            watchdog_tripped: false,
            sim_time: None,
            ticks: 0,
            emg: None,
            activation: EmgActivation::REST,
            emg_counts: [0; EMG_CHANNELS],
            datagram: empty_datagram(grip_type),
            state: empty_datagram(grip_type).to_hand_state(&params.wire, Timestamp::ZERO),
        };
        hand.report(Timestamp::ZERO);
        Ok(hand)
    }

    /// The parameters.
    pub fn params(&self) -> &SimHandParams {
        &self.params
    }

    /// Puts an object between the fingers (or removes it with `object_width_mm: None`). The
    /// object counts as between the fingers only once the aperture has been wider than it.
    pub fn set_contact(&mut self, contact: ContactModel) -> Result<(), SimHandError> {
        contact.validate()?;
        self.contact = contact;
        self.object_between_fingers = false;
        self.was_held = false;
        self.update_contact_force(self.drive_raw);
        Ok(())
    }

    /// The current contact model (the object is removed when it drops).
    pub fn contact(&self) -> ContactModel {
        self.contact
    }

    /// Attaches an EMG simulator: every tick then samples it at the current activation into EMG
    /// channels 0 and 1.
    pub fn attach_emg(&mut self, emg: EmgSimulator) {
        self.emg = Some(emg);
    }

    /// Detaches the EMG simulator (the channels then read 0).
    pub fn detach_emg(&mut self) -> Option<EmgSimulator> {
        self.emg_counts = [0; EMG_CHANNELS];
        self.emg.take()
    }

    /// Sets the muscle activations the attached EMG simulator sees from now on.
    pub fn set_activation(&mut self, activation: EmgActivation) {
        self.activation = activation.clamped();
    }

    /// Advances the simulation to `now` in whole ticks (the remainder carries over), then, if
    /// `command` is given, takes it as arriving at `now`: it drives the hand from the next tick
    /// on and resets the watchdog. The first call only sets the clock (and samples the EMG).
    /// Returns the newest state.
    pub fn step(&mut self, now: Timestamp, command: Option<&HandCommand>) -> HandState {
        match self.sim_time {
            None => {
                self.sim_time = Some(now);
                // The first state carries an EMG sample too, as every real state does.
                self.sample_emg();
                self.report(now);
            }
            Some(mut t) => {
                let tick_ns = (self.params.tick_secs * 1e9).round().max(1.0) as u64;
                let mut n = 0u32;
                while t.as_ns().saturating_add(tick_ns) <= now.as_ns() {
                    if n >= self.params.max_catch_up_ticks {
                        // Skip the rest of the gap in whole ticks, standing still.
                        let skipped = (now.as_ns() - t.as_ns()) / tick_ns;
                        t = t.plus_ns(skipped * tick_ns);
                        self.wrist_vel = 0.0;
                        self.drive_vel = 0.0;
                        self.report(t);
                        break;
                    }
                    t = t.plus_ns(tick_ns);
                    self.tick(t);
                    n += 1;
                }
                self.sim_time = Some(t);
            }
        }
        if let Some(cmd) = command {
            self.latch(now, cmd);
        }
        self.state
    }

    /// Shorthand for [`SimHand::step`] with a velocity command.
    pub fn step_velocity(&mut self, now: Timestamp, command: &VelocityCommand) -> HandState {
        self.step(now, Some(&HandCommand::Velocity(*command)))
    }

    fn latch(&mut self, now: Timestamp, cmd: &HandCommand) {
        self.demand = match cmd {
            HandCommand::Velocity(v) if v.is_stop() => Demand::Stop,
            HandCommand::Velocity(v) => {
                Demand::Velocity(VelocityCommand::from_channels(v.timestamp, v.channels()))
            }
            HandCommand::Position(p) => Demand::Position(*p),
        };
        self.last_command_at = Some(now);
        self.watchdog_tripped = false;
    }

    /// The newest reported state (decoded from [`SimHand::datagram`]).
    pub fn state(&self) -> HandState {
        self.state
    }

    /// The newest state datagram.
    pub fn datagram(&self) -> StateDatagram {
        self.datagram
    }

    /// The unquantised simulation state.
    pub fn truth(&self) -> SimHandTruth {
        SimHandTruth {
            timestamp: self.sim_time.unwrap_or(Timestamp::ZERO),
            wrist_rad: self.wrist_rad,
            wrist_velocity_rad_per_s: self.wrist_vel,
            main_drive_raw: self.drive_raw,
            main_drive_velocity_raw_per_s: self.drive_vel,
            aperture_mm: aperture_from_main_drive(self.drive_raw),
            grip_force_n: self.force_n,
            grasp_type: self.grip_type,
            thumb_in_transition: DriveRegion::of(self.drive_raw) == DriveRegion::Transition,
            grip: self.grip(),
            object_between_fingers: self.object_between_fingers,
            watchdog_tripped: self.watchdog_tripped,
        }
    }

    /// Hold status now.
    pub fn grip(&self) -> GripStatus {
        if self.force_n >= self.params.hold_force_n {
            GripStatus::Held
        } else if self.force_n > 0.0 {
            GripStatus::Touching
        } else {
            GripStatus::Free
        }
    }

    /// How many times a held object has dropped.
    pub fn releases(&self) -> u32 {
        self.releases
    }

    /// When a held object last dropped (the paper's TAT ends at this loss of contact force, 2.7).
    pub fn last_release_at(&self) -> Option<Timestamp> {
        self.last_release_at
    }

    /// True when the watchdog has stopped the hand since the last command.
    pub fn watchdog_tripped(&self) -> bool {
        self.watchdog_tripped
    }

    /// Ticks integrated so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    fn tick(&mut self, t: Timestamp) {
        let p = self.params;
        let dt = p.tick_secs as f32;
        if let Some(tc) = self.last_command_at
            && t.secs_since(tc) > p.watchdog_secs
            && self.demand != Demand::Stop
        {
            self.demand = Demand::Stop;
            self.watchdog_tripped = true;
        }
        let alpha = if p.acceleration_time_constant_secs > 0.0 {
            1.0 - (-dt / p.acceleration_time_constant_secs).exp()
        } else {
            1.0
        };

        // Wrist.
        let (w_cmd, w_target) = self.wrist_demand();
        self.wrist_vel = lag(self.wrist_vel, w_cmd, alpha);
        let (lo, hi) = (-p.wrist_range.supination_max_rad, p.wrist_range.pronation_max_rad);
        let mut w = self.wrist_rad + self.wrist_vel * dt;
        let mut stop = false;
        if let Some(target) = w_target
            && (self.wrist_rad - target) * (w - target) <= 0.0
            && self.wrist_vel * (target - self.wrist_rad) >= 0.0
        {
            w = target;
            stop = true;
        }
        if w <= lo || w >= hi {
            w = w.clamp(lo, hi);
            stop = true;
        }
        if stop {
            self.wrist_vel = 0.0;
        }
        self.wrist_rad = w;

        // Main drive.
        let targets = self.drive_targets();
        let raw = self.drive_raw;
        let v_cmd: f32 = targets
            .iter()
            .filter(|(target, _)| (target - raw).abs() > AT_TARGET)
            .map(|(target, speed)| speed * p.main_drive_full_speed_raw_per_s * (target - raw).signum())
            .sum();
        self.drive_vel = lag(self.drive_vel, v_cmd, alpha);
        let bound = drive_bound(raw, self.drive_vel, &targets);
        let mut next = raw + self.drive_vel * dt;
        if (self.drive_vel > 0.0 && next >= bound) || (self.drive_vel < 0.0 && next <= bound) {
            next = bound;
            self.drive_vel = 0.0;
        }
        next = next.clamp(LATERAL_OPEN_RAW, RAW_FULL_SCALE);
        next = self.apply_contact(raw, next);
        self.drive_raw = next;
        if let Some(g) = DriveRegion::of(next).grasp_type() {
            self.grip_type = g;
        }

        // Release: a held object drops once the fingers leave it.
        if self.was_held && self.force_n <= 0.0 {
            self.was_held = false;
            self.object_between_fingers = false;
            self.contact.object_width_mm = None;
            self.releases += 1;
            self.last_release_at = Some(t);
        }

        self.sample_emg();
        self.ticks += 1;
        self.report(t);
    }

    fn sample_emg(&mut self) {
        if let Some(emg) = self.emg.as_mut() {
            let counts = emg.sample(self.activation);
            self.emg_counts[..counts.len()].copy_from_slice(&counts);
        }
    }

    /// Commanded wrist velocity and, for position commands, the target to stop at.
    fn wrist_demand(&self) -> (f32, Option<f32>) {
        let full = self.params.wrist_full_speed_rad_per_s;
        match self.demand {
            Demand::Stop => (0.0, None),
            Demand::Velocity(v) => ((v.pronation - v.supination) * full, None),
            Demand::Position(pc) => {
                let target = self.params.wrist_range.clamp(self.params.wire.wrist_rad(pc.pronation_percent));
                let err = target - self.wrist_rad;
                if err.abs() <= AT_TARGET {
                    (0.0, Some(target))
                } else {
                    (err.signum() * full * self.params.position_speed, Some(target))
                }
            }
        }
    }

    /// (target raw position, speed fraction) per active drive demand.
    fn drive_targets(&self) -> Vec<(f32, f32)> {
        match self.demand {
            Demand::Stop => Vec::new(),
            Demand::Velocity(v) => [
                (PALMAR_CLOSED_RAW, v.palmar_close),
                (PALMAR_OPEN_RAW, v.palmar_open),
                (LATERAL_CLOSED_RAW, v.lateral_close),
                (LATERAL_OPEN_RAW, v.lateral_open),
            ]
            .into_iter()
            .filter(|&(_, s)| s > 0.0)
            .collect(),
            Demand::Position(pc) => {
                let closure = f32::from(pc.closure_percent) / f32::from(PERCENT_FULL_SCALE);
                let target = match pc.grasp_type {
                    GraspType::Palmar => PALMAR_OPEN_RAW - closure * (PALMAR_OPEN_RAW - PALMAR_CLOSED_RAW),
                    GraspType::Lateral => {
                        LATERAL_OPEN_RAW + closure * (LATERAL_CLOSED_RAW - LATERAL_OPEN_RAW)
                    }
                };
                vec![(target, self.params.position_speed)]
            }
        }
    }

    /// Contact with the object during a move of the main drive from `from` to `to`; returns the
    /// position after contact (stalled where the force reaches the grip's maximum) and updates
    /// the force.
    fn apply_contact(&mut self, from: f32, to: f32) -> f32 {
        let Some(width) = self.contact.object_width_mm else {
            self.force_n = 0.0;
            self.object_between_fingers = false;
            return to;
        };
        let region = DriveRegion::of(to);
        let Some(grip) = region.grasp_type() else {
            // The thumb swinging between grips cannot hold anything.
            self.object_between_fingers = false;
            self.force_n = 0.0;
            return to;
        };
        let aperture = aperture_from_main_drive(to);
        if aperture >= width {
            self.object_between_fingers = true;
        }
        if !self.object_between_fingers {
            self.force_n = 0.0;
            return to;
        }
        let k = self.contact.stiffness_n_per_mm;
        let max_force = grip.max_force_n();
        let stall_aperture = width - max_force / k;
        let mut out = to;
        let mut stalled = false;
        if aperture < stall_aperture && DriveRegion::of(from) == region {
            // Closing past the stall point: find where the aperture equals it.
            let (mut a, mut b) = (from, to);
            for _ in 0..STALL_BISECTION_STEPS {
                let mid = 0.5 * (a + b);
                if aperture_from_main_drive(mid) >= stall_aperture {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            out = a;
            stalled = true;
            self.drive_vel = 0.0;
        }
        self.update_contact_force(out);
        if stalled {
            // The bisection stops a hair short of the stall point; the motor pushes at its limit.
            self.force_n = max_force;
        }
        out
    }

    fn update_contact_force(&mut self, raw: f32) {
        self.force_n = match (self.contact.object_width_mm, DriveRegion::of(raw).grasp_type()) {
            (Some(width), Some(grip)) if self.object_between_fingers => {
                let squeeze = (width - aperture_from_main_drive(raw)).max(0.0);
                (self.contact.stiffness_n_per_mm * squeeze).min(grip.max_force_n())
            }
            _ => 0.0,
        };
        if self.force_n >= self.params.hold_force_n {
            self.was_held = true;
        }
    }

    /// Builds the datagram and the reported state for time `t`.
    fn report(&mut self, t: Timestamp) {
        let raw = self.drive_raw;
        let wire = &self.params.wire;
        let thumb = match DriveRegion::of(raw) {
            DriveRegion::Palmar => RAW_FULL_SCALE,
            DriveRegion::Lateral => 0.0,
            DriveRegion::Transition => {
                (raw - LATERAL_CLOSED_RAW) / (PALMAR_CLOSED_RAW - LATERAL_CLOSED_RAW) * RAW_FULL_SCALE
            }
        };
        let full_force = self.grip_type.max_force_n();
        let rotation = (self.wrist_rad / wire.wrist_full_scale_rad).clamp(-1.0, 1.0);
        self.datagram = StateDatagram {
            main_drive: to_byte(raw),
            thumb_drive: to_byte(thumb),
            rotation: to_byte((rotation + 1.0) * 0.5 * RAW_FULL_SCALE),
            flexion: 0,
            force_raw: to_byte(self.force_n / full_force * RAW_FULL_SCALE),
            grasp_type: self.grip_type,
            aperture_mm: aperture_from_main_drive(raw).round().clamp(0.0, f32::from(i8::MAX)) as i8,
            pronation_percent: wire.wrist_percent(self.wrist_rad),
            flexion_percent: 0,
            force_percent: wire::force_percent(self.force_n, self.grip_type),
            controller_state: [0; wire::offset::CONTROLLER_STATE_LEN],
            emg_counts: self.emg_counts,
            spare: 0,
            overhead: [0; wire::offset::OVERHEAD_LEN],
        };
        self.state = self.datagram.to_hand_state(wire, t);
    }
}

/// The position where a drive moving at `vel` from `raw` must stop: the nearest active target in
/// the direction of motion, or, with none there, the next grip end (a coasting drive never
/// crosses into the transition by itself).
fn drive_bound(raw: f32, vel: f32, targets: &[(f32, f32)]) -> f32 {
    const ENDS: [f32; 4] = [LATERAL_OPEN_RAW, LATERAL_CLOSED_RAW, PALMAR_CLOSED_RAW, PALMAR_OPEN_RAW];
    if vel > 0.0 {
        let t =
            targets.iter().map(|&(t, _)| t).filter(|&t| t > raw + AT_TARGET).fold(f32::INFINITY, f32::min);
        if t.is_finite() {
            t
        } else {
            ENDS.into_iter().filter(|&e| e > raw + AT_TARGET).fold(PALMAR_OPEN_RAW, f32::min)
        }
    } else {
        let t = targets
            .iter()
            .map(|&(t, _)| t)
            .filter(|&t| t < raw - AT_TARGET)
            .fold(f32::NEG_INFINITY, f32::max);
        if t.is_finite() {
            t
        } else {
            ENDS.into_iter().filter(|&e| e < raw - AT_TARGET).fold(LATERAL_OPEN_RAW, f32::max)
        }
    }
}

/// One step of the first-order velocity lag; snaps to zero when stopping and slow enough.
fn lag(v: f32, v_cmd: f32, alpha: f32) -> f32 {
    let next = v + (v_cmd - v) * alpha;
    if v_cmd == 0.0 && next.abs() < STOPPED_SPEED { 0.0 } else { next }
}

fn to_byte(v: f32) -> u8 {
    if v.is_finite() { v.round().clamp(0.0, RAW_FULL_SCALE) as u8 } else { 0 }
}

fn empty_datagram(grasp_type: GraspType) -> StateDatagram {
    StateDatagram {
        main_drive: 0,
        thumb_drive: 0,
        rotation: 0,
        flexion: 0,
        force_raw: 0,
        grasp_type,
        aperture_mm: 0,
        pronation_percent: 0,
        flexion_percent: 0,
        force_percent: 0,
        controller_state: [0; wire::offset::CONTROLLER_STATE_LEN],
        emg_counts: [0; EMG_CHANNELS],
        spare: 0,
        overhead: [0; wire::offset::OVERHEAD_LEN],
    }
}
