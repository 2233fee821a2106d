//! The Dorsal workbench app as a library; the `dorsal` binary is its command-line front end.
//!
//! - [`runtime`]: the loop of the paper's Figure 1 on named threads (camera, perception,
//!   control, world), and the headless trial runner.
//! - [`plots`], [`results`]: box plots like the paper's Figures 8-10 (SVG, PNG) and the
//!   results files of an analysed trial table.
//! - [`experiment`]: the virtual experiment (protocols, simulated subjects, system facts).
//! - [`gui`]: the eframe window, the shell around the panels and the wgpu 3D viewport.

pub mod experiment;
pub mod gui;
pub mod plots;
pub mod results;
pub mod runtime;
pub mod session;
