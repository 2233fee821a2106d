//! The Dorsal workbench app as a library; the `dorsal` binary is its command-line front end.
//!
//! - [`runtime`]: the loop of the paper's Figure 1 on named threads (camera, perception,
//!   control, world), and the headless trial runner.
//! - [`gui`]: the eframe window, the shell around the panels and the wgpu 3D viewport.

pub mod gui;
pub mod runtime;
pub mod session;
