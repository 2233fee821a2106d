//! What the hand is and what it is told: grasp types, hand state, velocity commands.
//! Figures from the paper (2.1, 3.1) and `shared/reference/facts.md` (robin's Michelangelo link).

use serde::{Deserialize, Serialize};

use crate::time::Timestamp;

/// The Michelangelo hand's two grasp types (paper 2.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GraspType {
    /// Thumb opposed to the fingers; up to 110 mm aperture, about 70 N.
    Palmar,
    /// Thumb against the side of the index finger; up to 70 mm aperture, about 60 N.
    Lateral,
}

impl GraspType {
    /// Both, in wire order (0 = palmar, 1 = lateral).
    pub const ALL: [Self; 2] = [Self::Palmar, Self::Lateral];

    /// Largest aperture, millimetres (paper 2.1).
    pub fn max_aperture_mm(self) -> f32 {
        match self {
            Self::Palmar => 110.0,
            Self::Lateral => 70.0,
        }
    }

    /// Largest grip force, newtons (facts.md: about 70 N palmar, 60 N lateral).
    pub fn max_force_n(self) -> f32 {
        match self {
            Self::Palmar => 70.0,
            Self::Lateral => 60.0,
        }
    }

    /// Lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Palmar => "palmar",
            Self::Lateral => "lateral",
        }
    }

    /// Parses a lowercase name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|g| g.name() == s)
    }
}

impl std::fmt::Display for GraspType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Velocity command, one value per direction in `[0, 1]` of the hand's full speed, as the
/// Michelangelo bridge takes it (9-byte datagram `[1, palmar close, palmar open, lateral close,
/// lateral open, pronation, supination, flexion, extension]`, each 0-255; all zero = stop).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VelocityCommand {
    /// When the command was made.
    pub timestamp: Timestamp,
    /// Close in palmar grip.
    pub palmar_close: f32,
    /// Open in palmar grip.
    pub palmar_open: f32,
    /// Close in lateral grip.
    pub lateral_close: f32,
    /// Open in lateral grip.
    pub lateral_open: f32,
    /// Turn towards pronation.
    pub pronation: f32,
    /// Turn towards supination.
    pub supination: f32,
    /// Wrist flexion (the Michelangelo's optional flexion joint; unused by the paper).
    pub flexion: f32,
    /// Wrist extension (unused by the paper).
    pub extension: f32,
}

impl VelocityCommand {
    /// All zero: stop.
    pub fn stop(timestamp: Timestamp) -> Self {
        Self { timestamp, ..Self::default() }
    }

    /// True when every channel is zero.
    pub fn is_stop(&self) -> bool {
        self.channels().iter().all(|&v| v == 0.0)
    }

    /// The eight channels in wire order.
    pub fn channels(&self) -> [f32; 8] {
        [
            self.palmar_close,
            self.palmar_open,
            self.lateral_close,
            self.lateral_open,
            self.pronation,
            self.supination,
            self.flexion,
            self.extension,
        ]
    }

    /// From the eight channels in wire order (each clamped to [0, 1]; NaN becomes 0).
    pub fn from_channels(timestamp: Timestamp, c: [f32; 8]) -> Self {
        let k = |v: f32| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
        Self {
            timestamp,
            palmar_close: k(c[0]),
            palmar_open: k(c[1]),
            lateral_close: k(c[2]),
            lateral_open: k(c[3]),
            pronation: k(c[4]),
            supination: k(c[5]),
            flexion: k(c[6]),
            extension: k(c[7]),
        }
    }
}

/// The hand's state as the real hand reports it (facts.md, 35-byte "dump mode" datagram),
/// already in physical units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandState {
    /// When the state was measured.
    pub timestamp: Timestamp,
    /// Wrist angle, radians, pronation positive (see [`crate::frames`]).
    pub wrist_rad: f32,
    /// Aperture between thumb and fingers, millimetres.
    pub aperture_mm: f32,
    /// The grip the thumb is in.
    pub grasp_type: GraspType,
    /// True while the thumb moves between the two grips.
    pub thumb_in_transition: bool,
    /// Grip force, newtons.
    pub grip_force_n: f32,
    /// Main drive position byte (0-255; palmar 160-255, lateral 0-90).
    pub main_drive_raw: u8,
    /// The eight EMG channels as counts 0-856 (Dorsal uses the first two).
    pub emg_counts: [u16; 8],
}
