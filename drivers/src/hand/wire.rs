//! The Michelangelo bridge's UDP wire format (facts.md "Prosthesis link", from the paper authors'
//! robin `hand_michelangelo.h`; paper 2.1 for the 100 Hz rate and the signals).
//!
//! The vendor bridge relays the hand's Bluetooth link over UDP on the PC: it sends one 35-byte
//! state datagram every 10 ms to port 8052 and takes commands on port 8051.
//!
//! ## State datagram (35 bytes, "dump mode, EMG + sensors")
//! | byte  | field                                                                    |
//! |-------|--------------------------------------------------------------------------|
//! | 0     | main drive position, raw 0-255 (lateral 0..90, transition, palmar 160..255) |
//! | 1     | thumb drive, raw                                                         |
//! | 2     | wrist rotation drive, raw                                                |
//! | 3     | wrist flexion drive, raw                                                 |
//! | 4     | grip force, raw                                                          |
//! | 5     | grasp type: 0 palmar, 1 lateral                                          |
//! | 6     | aperture, int8 (the hand's own estimate; unreliable, not used)           |
//! | 7     | pronation (+) / supination (-), int8 -100..100 %                         |
//! | 8     | flexion (+) / extension (-), int8 -100..100 %                            |
//! | 9     | grip force, int8 0..100 % of the grip's maximum (palmar 70 N, lateral 60 N) |
//! | 10-14 | controller state                                                         |
//! | 15-31 | 8 EMG channels, u16 counts 0-856, plus one spare byte (see below)        |
//! | 32-34 | overhead                                                                 |
//!
//! **EMG placement.** robin reads the EMG block from byte 15 in one place and byte 16 in another,
//! with inconsistent byte order; the 16 EMG bytes fit either way, leaving one spare byte (31 or
//! 15). Dorsal's default [`StateLayout::DORSAL`] puts channel 0 at byte [`EMG_OFFSET_DEFAULT`]
//! = 15, little-endian, spare byte 31. A real bridge that differs is handled by changing the
//! [`StateLayout`] (offset 15 or 16, either byte order), not the code.
//!
//! **Wrist.** Byte 7 is a percentage; robin maps +-100 % to +-160 deg, i.e. 1.6 deg per count,
//! with 0 % = neutral (thumb up). Dorsal uses that linear mapping ([`WireParams::wrist_full_scale_rad`])
//! and keeps its sign convention (pronation positive): Dorsal's paper range, 70 deg supination to
//! 90 deg pronation, is then -43.75 % .. +56.25 %, so every wrist angle Dorsal uses is
//! representable, at 1.6 deg resolution.
//!
//! **Aperture.** The hand's own aperture byte is unreliable (robin); the aperture is computed from
//! the main drive byte with robin's fitted polynomials ([`aperture_from_main_drive`]).
//!
//! ## Commands
//! - Velocity, 9 bytes: `[1, palmar close, palmar open, lateral close, lateral open, pronation,
//!   supination, flexion, extension]`, each 0-255 = 0..1 of full speed; all zero = stop.
//! - Position, 5 signed bytes: `[2, grip (0 palmar, 1 lateral), closure 0..100 %,
//!   pronation (+) / supination (-) -100..100 %, flexion (+) / extension (-) -100..100 %]`.
//!
//! Decoding never panics: a datagram of the wrong length, an unknown command id or an impossible
//! field value gives a [`WireError`] naming the field.

use dorsal_core::hand::{GraspType, HandState, VelocityCommand};
use dorsal_core::time::Timestamp;
use serde::{Deserialize, Serialize};

/// Length of a state datagram, bytes (facts.md).
pub const STATE_LEN: usize = 35;
/// Length of a velocity command, bytes (facts.md).
pub const VELOCITY_COMMAND_LEN: usize = 9;
/// Length of a position command, bytes (facts.md).
pub const POSITION_COMMAND_LEN: usize = 5;
/// First byte of a velocity command (facts.md).
pub const VELOCITY_COMMAND_ID: u8 = 1;
/// First byte of a position command (facts.md).
pub const POSITION_COMMAND_ID: u8 = 2;
/// Number of EMG channels in a state datagram (facts.md).
pub const EMG_CHANNELS: usize = 8;
/// Largest EMG count the hand reports (facts.md: counts 0-856).
pub const EMG_MAX_COUNT: u16 = 856;
/// Full scale of the signed percentage fields (bytes 7, 8, 9 and the position command).
pub const PERCENT_FULL_SCALE: i8 = 100;
/// Dorsal's default byte offset of EMG channel 0 (see the module docs).
pub const EMG_OFFSET_DEFAULT: usize = 15;
/// Largest value of a velocity command byte: full speed.
pub const VELOCITY_FULL_SCALE: u8 = 255;

/// Byte offsets of the state datagram's fields (facts.md).
pub mod offset {
    /// Main drive position, raw.
    pub const MAIN_DRIVE: usize = 0;
    /// Thumb drive, raw.
    pub const THUMB_DRIVE: usize = 1;
    /// Wrist rotation drive, raw.
    pub const ROTATION: usize = 2;
    /// Wrist flexion drive, raw.
    pub const FLEXION: usize = 3;
    /// Grip force, raw.
    pub const FORCE_RAW: usize = 4;
    /// Grasp type (0 palmar, 1 lateral).
    pub const GRASP_TYPE: usize = 5;
    /// Aperture, int8 (unreliable).
    pub const APERTURE: usize = 6;
    /// Pronation/supination, int8 percent.
    pub const PRONATION: usize = 7;
    /// Flexion/extension, int8 percent.
    pub const FLEXION_EXTENSION: usize = 8;
    /// Grip force, int8 percent.
    pub const FORCE_PERCENT: usize = 9;
    /// Controller state, first byte.
    pub const CONTROLLER_STATE: usize = 10;
    /// Controller state, number of bytes.
    pub const CONTROLLER_STATE_LEN: usize = 5;
    /// Overhead, first byte.
    pub const OVERHEAD: usize = 32;
    /// Overhead, number of bytes.
    pub const OVERHEAD_LEN: usize = 3;
}

/// Main drive raw value at lateral fully open (facts.md: lateral raw 0..90, x = (90 - raw) / 90).
pub const LATERAL_OPEN_RAW: f32 = 0.0;
/// Main drive raw value at lateral closed.
pub const LATERAL_CLOSED_RAW: f32 = 90.0;
/// Main drive raw value at palmar closed (facts.md: palmar raw 160..255, x = (raw - 160) / 95).
pub const PALMAR_CLOSED_RAW: f32 = 160.0;
/// Main drive raw value at palmar fully open.
pub const PALMAR_OPEN_RAW: f32 = 255.0;

/// Palmar aperture polynomial in x, ascending powers, as a fraction of 110 mm (facts.md, robin).
pub const PALMAR_APERTURE_POLY: [f32; 5] = [-0.0187, 0.6547, 2.1337, -2.4145, 0.6524];
/// Lateral aperture polynomial in x, ascending powers, as a fraction of 70 mm (facts.md, robin).
pub const LATERAL_APERTURE_POLY: [f32; 5] = [0.001, 0.6082, 4.3496, -6.4698, 2.4965];

/// Where the main drive is: in one of the two grips or in the thumb transition between them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DriveRegion {
    /// Raw 0..=90: lateral grip (0 open, 90 closed).
    Lateral,
    /// Raw strictly between 90 and 160: the thumb moves between the grips.
    Transition,
    /// Raw 160..=255: palmar grip (160 closed, 255 open).
    Palmar,
}

impl DriveRegion {
    /// The region of a main drive position (raw, 0-255; NaN counts as transition).
    pub fn of(raw: f32) -> Self {
        if raw <= LATERAL_CLOSED_RAW {
            Self::Lateral
        } else if raw >= PALMAR_CLOSED_RAW {
            Self::Palmar
        } else {
            Self::Transition
        }
    }

    /// The grip of this region, `None` in the transition.
    pub fn grasp_type(self) -> Option<GraspType> {
        match self {
            Self::Lateral => Some(GraspType::Lateral),
            Self::Palmar => Some(GraspType::Palmar),
            Self::Transition => None,
        }
    }
}

fn horner(poly: &[f32; 5], x: f32) -> f32 {
    poly.iter().rev().fold(0.0, |acc, &c| acc * x + c)
}

/// The aperture for a main drive position, millimetres (facts.md, robin's polynomials):
/// palmar `x = (raw - 160) / 95`, `w = p_palmar(x) * 110 mm`; lateral `x = (90 - raw) / 90`,
/// `w = p_lateral(x) * 70 mm`; 0 in the transition (the fingers are closed while the thumb moves
/// between the two closed ends). The polynomials overshoot slightly (-2 mm palmar closed,
/// 110.8 mm palmar open), so the result is clamped to `[0, max aperture]`. NaN gives 0.
pub fn aperture_from_main_drive(raw: f32) -> f32 {
    if !raw.is_finite() {
        return 0.0;
    }
    let raw = raw.clamp(LATERAL_OPEN_RAW, PALMAR_OPEN_RAW);
    match DriveRegion::of(raw) {
        DriveRegion::Palmar => {
            let x = (raw - PALMAR_CLOSED_RAW) / (PALMAR_OPEN_RAW - PALMAR_CLOSED_RAW);
            let max = GraspType::Palmar.max_aperture_mm();
            (horner(&PALMAR_APERTURE_POLY, x) * max).clamp(0.0, max)
        }
        DriveRegion::Lateral => {
            let x = (LATERAL_CLOSED_RAW - raw) / (LATERAL_CLOSED_RAW - LATERAL_OPEN_RAW);
            let max = GraspType::Lateral.max_aperture_mm();
            (horner(&LATERAL_APERTURE_POLY, x) * max).clamp(0.0, max)
        }
        DriveRegion::Transition => 0.0,
    }
}

/// Byte order of the EMG counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ByteOrder {
    /// Least significant byte first (Dorsal's default).
    Little,
    /// Most significant byte first.
    Big,
}

/// Where the EMG block sits in the state datagram (see the module docs: robin is inconsistent).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct StateLayout {
    /// Byte offset of EMG channel 0: 15 or 16 (the block must sit between the controller state
    /// and the overhead).
    pub emg_offset: usize,
    /// Byte order of each count.
    pub emg_byte_order: ByteOrder,
}

impl StateLayout {
    /// Dorsal's choice: offset 15, little-endian; byte 31 is spare.
    pub const DORSAL: Self = Self { emg_offset: EMG_OFFSET_DEFAULT, emg_byte_order: ByteOrder::Little };
    /// Smallest valid EMG offset: just after the controller state.
    pub const MIN_EMG_OFFSET: usize = offset::CONTROLLER_STATE + offset::CONTROLLER_STATE_LEN;
    /// Largest valid EMG offset: the block ends where the overhead starts.
    pub const MAX_EMG_OFFSET: usize = offset::OVERHEAD - 2 * EMG_CHANNELS;

    /// Checks the offset.
    pub fn validate(&self) -> Result<(), WireError> {
        if (Self::MIN_EMG_OFFSET..=Self::MAX_EMG_OFFSET).contains(&self.emg_offset) {
            Ok(())
        } else {
            Err(WireError::OutOfRange {
                field: "EMG offset",
                value: self.emg_offset as i64,
                min: Self::MIN_EMG_OFFSET as i64,
                max: Self::MAX_EMG_OFFSET as i64,
            })
        }
    }

    /// The index of the one byte between the controller state and the overhead that the EMG block
    /// does not use.
    pub fn spare_byte(&self) -> usize {
        if self.emg_offset == Self::MIN_EMG_OFFSET { offset::OVERHEAD - 1 } else { Self::MIN_EMG_OFFSET }
    }
}

impl Default for StateLayout {
    fn default() -> Self {
        Self::DORSAL
    }
}

/// How raw wire values map to physical units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WireParams {
    /// The wrist angle at +100 % on byte 7, radians. Default 160 deg (robin maps +-100 % to
    /// +-160 deg).
    pub wrist_full_scale_rad: f32,
    /// Where the EMG block is. Default [`StateLayout::DORSAL`].
    pub layout: StateLayout,
}

impl Default for WireParams {
    fn default() -> Self {
        Self { wrist_full_scale_rad: 160f32.to_radians(), layout: StateLayout::DORSAL }
    }
}

impl WireParams {
    /// Checks the full scale is finite and positive and the layout valid.
    pub fn validate(&self) -> Result<(), WireError> {
        if !(self.wrist_full_scale_rad.is_finite() && self.wrist_full_scale_rad > 0.0) {
            return Err(WireError::BadParameter { field: "wrist_full_scale_rad" });
        }
        self.layout.validate()
    }

    /// Byte 7's percentage for a wrist angle (pronation positive), rounded and clamped to
    /// +-100 %; NaN gives 0.
    pub fn wrist_percent(&self, wrist_rad: f32) -> i8 {
        percent_from_fraction(wrist_rad / self.wrist_full_scale_rad, -1.0)
    }

    /// The wrist angle for byte 7's percentage, radians.
    pub fn wrist_rad(&self, percent: i8) -> f32 {
        f32::from(percent) / f32::from(PERCENT_FULL_SCALE) * self.wrist_full_scale_rad
    }
}

/// Rounds `fraction * 100` into `[lo * 100, 100]`; NaN gives 0.
fn percent_from_fraction(fraction: f32, lo: f32) -> i8 {
    if !fraction.is_finite() {
        return 0;
    }
    let full = f32::from(PERCENT_FULL_SCALE);
    (fraction.clamp(lo, 1.0) * full).round() as i8
}

/// Why a datagram or parameter was rejected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The datagram is not the length its kind has.
    #[error("{what}: expected {expected} bytes, got {got}")]
    Length {
        /// Which datagram.
        what: &'static str,
        /// Its length.
        expected: usize,
        /// The length received.
        got: usize,
    },
    /// A command whose first byte is neither 1 (velocity) nor 2 (position); `None` when empty.
    #[error("unknown command id {0:?} (1 = velocity, 2 = position)")]
    UnknownCommand(Option<u8>),
    /// A field holds a value the hand cannot report or take.
    #[error("{field} = {value} is outside {min}..={max}")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// Its value.
        value: i64,
        /// Smallest valid value.
        min: i64,
        /// Largest valid value.
        max: i64,
    },
    /// A wire parameter is not finite or not positive.
    #[error("wire parameter {field} must be finite and positive")]
    BadParameter {
        /// The parameter.
        field: &'static str,
    },
}

const EMG_FIELD_NAMES: [&str; EMG_CHANNELS] =
    ["EMG 0", "EMG 1", "EMG 2", "EMG 3", "EMG 4", "EMG 5", "EMG 6", "EMG 7"];

fn check_range(field: &'static str, value: i64, min: i64, max: i64) -> Result<(), WireError> {
    if (min..=max).contains(&value) { Ok(()) } else { Err(WireError::OutOfRange { field, value, min, max }) }
}

fn grasp_byte(g: GraspType) -> u8 {
    match g {
        GraspType::Palmar => 0,
        GraspType::Lateral => 1,
    }
}

fn grasp_from_byte(field: &'static str, b: u8) -> Result<GraspType, WireError> {
    match b {
        0 => Ok(GraspType::Palmar),
        1 => Ok(GraspType::Lateral),
        other => Err(WireError::OutOfRange { field, value: i64::from(other), min: 0, max: 1 }),
    }
}

/// One state datagram, field by field, in wire units. Valid when the percentages are in range
/// and the EMG counts at most 856 ([`StateDatagram::validate`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StateDatagram {
    /// Byte 0: main drive position, raw.
    pub main_drive: u8,
    /// Byte 1: thumb drive, raw.
    pub thumb_drive: u8,
    /// Byte 2: wrist rotation drive, raw.
    pub rotation: u8,
    /// Byte 3: wrist flexion drive, raw.
    pub flexion: u8,
    /// Byte 4: grip force, raw.
    pub force_raw: u8,
    /// Byte 5: the grip the thumb is in.
    pub grasp_type: GraspType,
    /// Byte 6: the hand's own aperture estimate, millimetres (unreliable).
    pub aperture_mm: i8,
    /// Byte 7: wrist rotation, percent, pronation positive, -100..=100.
    pub pronation_percent: i8,
    /// Byte 8: wrist flexion, percent, flexion positive, -100..=100.
    pub flexion_percent: i8,
    /// Byte 9: grip force, percent of the grip's maximum, 0..=100.
    pub force_percent: i8,
    /// Bytes 10-14: controller state.
    pub controller_state: [u8; offset::CONTROLLER_STATE_LEN],
    /// The eight EMG channels, counts 0..=856.
    pub emg_counts: [u16; EMG_CHANNELS],
    /// The byte the EMG block leaves free ([`StateLayout::spare_byte`]).
    pub spare: u8,
    /// Bytes 32-34: overhead.
    pub overhead: [u8; offset::OVERHEAD_LEN],
}

impl StateDatagram {
    /// Checks every field against the range the hand reports.
    pub fn validate(&self) -> Result<(), WireError> {
        let full = i64::from(PERCENT_FULL_SCALE);
        check_range("pronation percent (byte 7)", i64::from(self.pronation_percent), -full, full)?;
        check_range("flexion percent (byte 8)", i64::from(self.flexion_percent), -full, full)?;
        check_range("force percent (byte 9)", i64::from(self.force_percent), 0, full)?;
        for (name, &c) in EMG_FIELD_NAMES.iter().zip(&self.emg_counts) {
            check_range(name, i64::from(c), 0, i64::from(EMG_MAX_COUNT))?;
        }
        Ok(())
    }

    /// The 35 bytes of this datagram.
    pub fn encode(&self, layout: &StateLayout) -> Result<[u8; STATE_LEN], WireError> {
        layout.validate()?;
        self.validate()?;
        let mut b = [0u8; STATE_LEN];
        b[offset::MAIN_DRIVE] = self.main_drive;
        b[offset::THUMB_DRIVE] = self.thumb_drive;
        b[offset::ROTATION] = self.rotation;
        b[offset::FLEXION] = self.flexion;
        b[offset::FORCE_RAW] = self.force_raw;
        b[offset::GRASP_TYPE] = grasp_byte(self.grasp_type);
        b[offset::APERTURE] = self.aperture_mm.to_ne_bytes()[0];
        b[offset::PRONATION] = self.pronation_percent.to_ne_bytes()[0];
        b[offset::FLEXION_EXTENSION] = self.flexion_percent.to_ne_bytes()[0];
        b[offset::FORCE_PERCENT] = self.force_percent.to_ne_bytes()[0];
        let cs = offset::CONTROLLER_STATE;
        b[cs..cs + offset::CONTROLLER_STATE_LEN].copy_from_slice(&self.controller_state);
        for (k, &c) in self.emg_counts.iter().enumerate() {
            let at = layout.emg_offset + 2 * k;
            let bytes = match layout.emg_byte_order {
                ByteOrder::Little => c.to_le_bytes(),
                ByteOrder::Big => c.to_be_bytes(),
            };
            b[at..at + 2].copy_from_slice(&bytes);
        }
        b[layout.spare_byte()] = self.spare;
        b[offset::OVERHEAD..offset::OVERHEAD + offset::OVERHEAD_LEN].copy_from_slice(&self.overhead);
        Ok(b)
    }

    /// Parses 35 bytes; wrong length or an impossible value is an error.
    pub fn decode(bytes: &[u8], layout: &StateLayout) -> Result<Self, WireError> {
        layout.validate()?;
        if bytes.len() != STATE_LEN {
            return Err(WireError::Length { what: "state datagram", expected: STATE_LEN, got: bytes.len() });
        }
        let i8_at = |i: usize| i8::from_ne_bytes([bytes[i]]);
        let mut controller_state = [0u8; offset::CONTROLLER_STATE_LEN];
        let cs = offset::CONTROLLER_STATE;
        controller_state.copy_from_slice(&bytes[cs..cs + offset::CONTROLLER_STATE_LEN]);
        let mut emg_counts = [0u16; EMG_CHANNELS];
        for (k, c) in emg_counts.iter_mut().enumerate() {
            let at = layout.emg_offset + 2 * k;
            let pair = [bytes[at], bytes[at + 1]];
            *c = match layout.emg_byte_order {
                ByteOrder::Little => u16::from_le_bytes(pair),
                ByteOrder::Big => u16::from_be_bytes(pair),
            };
        }
        let mut overhead = [0u8; offset::OVERHEAD_LEN];
        overhead.copy_from_slice(&bytes[offset::OVERHEAD..offset::OVERHEAD + offset::OVERHEAD_LEN]);
        let d = Self {
            main_drive: bytes[offset::MAIN_DRIVE],
            thumb_drive: bytes[offset::THUMB_DRIVE],
            rotation: bytes[offset::ROTATION],
            flexion: bytes[offset::FLEXION],
            force_raw: bytes[offset::FORCE_RAW],
            grasp_type: grasp_from_byte("grasp type (byte 5)", bytes[offset::GRASP_TYPE])?,
            aperture_mm: i8_at(offset::APERTURE),
            pronation_percent: i8_at(offset::PRONATION),
            flexion_percent: i8_at(offset::FLEXION_EXTENSION),
            force_percent: i8_at(offset::FORCE_PERCENT),
            controller_state,
            emg_counts,
            spare: bytes[layout.spare_byte()],
            overhead,
        };
        d.validate()?;
        Ok(d)
    }

    /// The state in physical units: wrist from byte 7 ([`WireParams::wrist_rad`]), aperture from
    /// the main drive ([`aperture_from_main_drive`]), force from byte 9 times the grip's maximum
    /// force, transition when the main drive lies strictly between 90 and 160.
    pub fn to_hand_state(&self, params: &WireParams, timestamp: Timestamp) -> HandState {
        let raw = f32::from(self.main_drive);
        HandState {
            timestamp,
            wrist_rad: params.wrist_rad(self.pronation_percent),
            aperture_mm: aperture_from_main_drive(raw),
            grasp_type: self.grasp_type,
            thumb_in_transition: DriveRegion::of(raw) == DriveRegion::Transition,
            grip_force_n: f32::from(self.force_percent.max(0)) / f32::from(PERCENT_FULL_SCALE)
                * self.grasp_type.max_force_n(),
            main_drive_raw: self.main_drive,
            emg_counts: self.emg_counts,
        }
    }
}

/// Parses a state datagram straight into a [`HandState`] stamped `timestamp`.
pub fn decode_state(bytes: &[u8], params: &WireParams, timestamp: Timestamp) -> Result<HandState, WireError> {
    Ok(StateDatagram::decode(bytes, &params.layout)?.to_hand_state(params, timestamp))
}

/// Byte 9's percentage for a grip force in newtons, rounded and clamped to 0..=100 %.
pub fn force_percent(grip_force_n: f32, grasp_type: GraspType) -> i8 {
    percent_from_fraction(grip_force_n / grasp_type.max_force_n(), 0.0)
}

fn speed_byte(v: f32) -> u8 {
    if v.is_finite() { (v.clamp(0.0, 1.0) * f32::from(VELOCITY_FULL_SCALE)).round() as u8 } else { 0 }
}

/// The 9 bytes of a velocity command: each channel `round(v * 255)`, clamped to `[0, 1]`
/// first (NaN = 0).
pub fn encode_velocity(cmd: &VelocityCommand) -> [u8; VELOCITY_COMMAND_LEN] {
    let mut b = [0u8; VELOCITY_COMMAND_LEN];
    b[0] = VELOCITY_COMMAND_ID;
    for (slot, v) in b[1..].iter_mut().zip(cmd.channels()) {
        *slot = speed_byte(v);
    }
    b
}

/// Parses a velocity command (`byte / 255` per channel), stamped `timestamp`.
pub fn decode_velocity(bytes: &[u8], timestamp: Timestamp) -> Result<VelocityCommand, WireError> {
    if bytes.len() != VELOCITY_COMMAND_LEN {
        return Err(WireError::Length {
            what: "velocity command",
            expected: VELOCITY_COMMAND_LEN,
            got: bytes.len(),
        });
    }
    if bytes[0] != VELOCITY_COMMAND_ID {
        return Err(WireError::UnknownCommand(Some(bytes[0])));
    }
    let mut c = [0f32; 8];
    for (v, &b) in c.iter_mut().zip(&bytes[1..]) {
        *v = f32::from(b) / f32::from(VELOCITY_FULL_SCALE);
    }
    Ok(VelocityCommand::from_channels(timestamp, c))
}

/// A position command: drive the hand to a grip, closure and wrist position (facts.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct PositionCommand {
    /// The grip to be in.
    pub grasp_type: GraspType,
    /// Closure within that grip, percent: 0 = fully open, 100 = closed.
    pub closure_percent: i8,
    /// Wrist rotation, percent, pronation positive, -100..=100 (same scale as state byte 7).
    pub pronation_percent: i8,
    /// Wrist flexion, percent, flexion positive, -100..=100.
    pub flexion_percent: i8,
}

impl PositionCommand {
    /// Checks the percentages.
    pub fn validate(&self) -> Result<(), WireError> {
        let full = i64::from(PERCENT_FULL_SCALE);
        check_range("closure percent", i64::from(self.closure_percent), 0, full)?;
        check_range("pronation percent", i64::from(self.pronation_percent), -full, full)?;
        check_range("flexion percent", i64::from(self.flexion_percent), -full, full)
    }

    /// The 5 bytes of this command.
    pub fn encode(&self) -> Result<[u8; POSITION_COMMAND_LEN], WireError> {
        self.validate()?;
        Ok([
            POSITION_COMMAND_ID,
            grasp_byte(self.grasp_type),
            self.closure_percent.to_ne_bytes()[0],
            self.pronation_percent.to_ne_bytes()[0],
            self.flexion_percent.to_ne_bytes()[0],
        ])
    }

    /// Parses 5 bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        if bytes.len() != POSITION_COMMAND_LEN {
            return Err(WireError::Length {
                what: "position command",
                expected: POSITION_COMMAND_LEN,
                got: bytes.len(),
            });
        }
        if bytes[0] != POSITION_COMMAND_ID {
            return Err(WireError::UnknownCommand(Some(bytes[0])));
        }
        let c = Self {
            grasp_type: grasp_from_byte("position grip", bytes[1])?,
            closure_percent: i8::from_ne_bytes([bytes[2]]),
            pronation_percent: i8::from_ne_bytes([bytes[3]]),
            flexion_percent: i8::from_ne_bytes([bytes[4]]),
        };
        c.validate()?;
        Ok(c)
    }
}

/// Any command the bridge takes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum HandCommand {
    /// Move at these speeds.
    Velocity(VelocityCommand),
    /// Move to this position.
    Position(PositionCommand),
}

impl From<VelocityCommand> for HandCommand {
    fn from(v: VelocityCommand) -> Self {
        Self::Velocity(v)
    }
}

impl From<PositionCommand> for HandCommand {
    fn from(p: PositionCommand) -> Self {
        Self::Position(p)
    }
}

impl HandCommand {
    /// The bytes of this command.
    pub fn encode(&self) -> Result<Vec<u8>, WireError> {
        match self {
            Self::Velocity(v) => Ok(encode_velocity(v).to_vec()),
            Self::Position(p) => Ok(p.encode()?.to_vec()),
        }
    }
}

/// Parses a command by its first byte; velocity commands are stamped `timestamp`.
pub fn decode_command(bytes: &[u8], timestamp: Timestamp) -> Result<HandCommand, WireError> {
    match bytes.first() {
        Some(&VELOCITY_COMMAND_ID) => decode_velocity(bytes, timestamp).map(HandCommand::Velocity),
        Some(&POSITION_COMMAND_ID) => PositionCommand::decode(bytes).map(HandCommand::Position),
        other => Err(WireError::UnknownCommand(other.copied())),
    }
}
