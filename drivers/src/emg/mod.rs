//! The simulated surface EMG of the paper's myoelectric interface (paper 2.1: two Ottobock
//! 13E200=50 electrodes over the wrist flexors and extensors, rectified and amplified on board,
//! read through the hand at 100 Hz as counts 0-856; facts.md "EMG").
//!
//! - [`sim`]: activations in `[0, 1]` to electrode counts (shaped Gaussian noise with
//!   activation-set variance, Furui et al. 2017; rectified, smoothed over 100 ms, sampled at
//!   100 Hz, cross-talk, baseline noise, electrode gains), plus the 3 s calibration recordings.
//! - [`user`]: who makes the activations: a scripted user (timed segments) and a keyboard drive
//!   for the GUI.
//!
//! Dorsal's channel order: channel 0 is the flexor electrode (closes the hand in direct
//! control), channel 1 the extensor (opens it; a wrist extension takes over from the automatic
//! controller, paper 2.2). The hand reports eight channels; Dorsal uses these two.

pub mod sim;
pub mod user;

pub use sim::{EmgSimParams, EmgSimulator};
pub use user::{HeldKeys, KeyDrive, KeyDriveParams, ScriptedUser, ScriptedUserParams, Segment};

use serde::{Deserialize, Serialize};

/// Number of electrodes Dorsal uses (paper 2.1).
pub const EMG_USED_CHANNELS: usize = 2;

/// Length of each calibration recording, seconds (robin: baseline from 3 s rest, normalised to a
/// 3 s maximum contraction; facts.md "Control").
pub const CALIBRATION_SECS: f64 = 3.0;

/// One of Dorsal's two electrodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EmgChannel {
    /// Wrist flexor electrode, channel 0.
    Flexor,
    /// Wrist extensor electrode, channel 1.
    Extensor,
}

impl EmgChannel {
    /// Both, in channel order.
    pub const ALL: [Self; 2] = [Self::Flexor, Self::Extensor];

    /// Channel index in the hand's EMG block.
    pub fn index(self) -> usize {
        match self {
            Self::Flexor => 0,
            Self::Extensor => 1,
        }
    }
}

/// Muscle activation of the two muscles, each in `[0, 1]` of a maximum voluntary contraction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EmgActivation {
    /// Wrist flexors.
    pub flexor: f32,
    /// Wrist extensors.
    pub extensor: f32,
}

impl EmgActivation {
    /// Both muscles relaxed.
    pub const REST: Self = Self { flexor: 0.0, extensor: 0.0 };

    /// From two levels, each clamped to `[0, 1]` (NaN = 0).
    pub fn new(flexor: f32, extensor: f32) -> Self {
        Self { flexor: unit(flexor), extensor: unit(extensor) }
    }

    /// Only `channel` active at `level`.
    pub fn only(channel: EmgChannel, level: f32) -> Self {
        match channel {
            EmgChannel::Flexor => Self::new(level, 0.0),
            EmgChannel::Extensor => Self::new(0.0, level),
        }
    }

    /// This activation with both levels clamped to `[0, 1]` (NaN = 0).
    pub fn clamped(self) -> Self {
        Self::new(self.flexor, self.extensor)
    }

    /// The level of one channel.
    pub fn get(&self, channel: EmgChannel) -> f32 {
        match channel {
            EmgChannel::Flexor => self.flexor,
            EmgChannel::Extensor => self.extensor,
        }
    }

    /// The two levels in channel order.
    pub fn as_array(&self) -> [f32; EMG_USED_CHANNELS] {
        [self.flexor, self.extensor]
    }

    /// Per-channel maximum of two activations.
    pub fn max(self, other: Self) -> Self {
        Self { flexor: self.flexor.max(other.flexor), extensor: self.extensor.max(other.extensor) }
    }
}

pub(crate) fn unit(v: f32) -> f32 {
    if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 }
}

/// A rejected EMG parameter or script.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EmgError {
    /// A parameter is out of its range.
    #[error("EMG parameter {field} = {value} is invalid: {reason}")]
    BadParameter {
        /// The parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// A scripted segment is malformed.
    #[error("scripted EMG segment {index}: {reason}")]
    BadSegment {
        /// Its index in the script.
        index: usize,
        /// What is wrong.
        reason: &'static str,
    },
}

pub(crate) fn check_param(
    field: &'static str,
    value: f64,
    ok: bool,
    reason: &'static str,
) -> Result<(), EmgError> {
    if ok && value.is_finite() { Ok(()) } else { Err(EmgError::BadParameter { field, value, reason }) }
}
