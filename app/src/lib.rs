//! The Dorsal workbench app as a library; the `dorsal` binary is its command-line front end.
//!
//! - [`gui`]: the eframe window, the shell around the panels and the wgpu 3D viewport.

pub mod gui;
