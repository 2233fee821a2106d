//! # dorsal-drivers
//!
//! Everything that touches the outside world, and the simulators that stand in for it when no
//! device is attached: the simulated D435 depth camera and the paper's scenes, point-cloud files
//! (PCD, PLY), RealSense recordings (`.bag`, `.db3`) and the live camera (feature `realsense`),
//! the hand link and the EMG, and the trial table.

pub mod emg;
pub mod formats;
pub mod hand;
pub mod realsense;
pub mod recording;
pub mod sim;
pub mod trials;
