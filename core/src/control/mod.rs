//! Control (paper 2.2, 3.1): proportional control of wrist and aperture, and the mode machine.
//!
//! - [`controller`]: [`Controller::step`] turns the hand state, the reference from the
//!   decision, EMG and a stop input into a [`crate::hand::VelocityCommand`] at every step
//!   (100 Hz in the paper), with the proportional law `u = K (x_REF - x)`, the speed limits,
//!   the thumb transition and the safety rules. Pure: the caller passes `now`.
//! - [`mode`]: autonomous -> volitional (EMG takeover) -> holding -> released -> autonomous,
//!   plus stop; every transition is a [`ModeEvent`].
//! - [`emg`]: calibration, normalisation, smoothing, onset and co-contraction detection.
//! - [`thumb`]: the grasp type change through the thumb transition.
//! - [`trial`]: the time to accomplish the task (TAT, paper 2.7) from mode events.
//!
//! Sources: Castro & Dosen 2022 sections 2.2, 2.7 and 3.1; robin's constants in
//! `shared/reference/facts.md` ("Control", "EMG").

pub mod controller;
pub mod emg;
pub mod mode;
pub mod thumb;
pub mod trial;

pub use controller::{ControlInputs, ControlOutput, ControlStatus, Controller, ControllerParams, Reference};
pub use emg::{
    EXTENSOR, EmgActivity, EmgCalibration, EmgCalibrationError, EmgCalibrationParams, EmgDetector,
    EmgNormalised, EmgParams, EmgProcessor, EmgSample, FLEXOR,
};
pub use mode::{Intent, Mode, ModeCause, ModeEvent, ModeMachine, ModeParams, VolitionalDof};
pub use thumb::{GripAction, ThumbParams, ThumbPhase, ThumbTransition};
pub use trial::{TrialSummary, TrialTimer};

#[cfg(test)]
mod tests;
