//! # dorsal-core
//!
//! The data types, geometry, perception, decision and control of Dorsal, a workbench for
//! semi-autonomous prosthesis control with a depth camera on the back of the hand
//! (Castro & Dosen 2022, *Continuous semi-autonomous prosthesis control using a depth sensor on
//! the hand*, Front. Neurorobot. 16:814973; "the paper" below).
//!
//! This crate is pure Rust: no GUI, no sockets, no files. A test in `dorsal-tests` reads
//! `cargo metadata` and fails if it ever depends on a GUI, IO or file-format crate.
//!
//! ## Vocabulary
//! - Units are in names: `_m` metres, `_mm` millimetres, `_rad` radians, `_deg` degrees (only at
//!   the edges: user input and display; never inside the maths), `_secs` seconds, `_ns`
//!   nanoseconds, `_px` pixels, `_hz` hertz, `_n` newtons.
//! - Rigid transforms are named `a_from_b`: `a_from_b.transform_point(p_in_b)` gives the point in
//!   frame `a`, and `a_from_b * b_from_c == a_from_c`.
//! - Frames: `camera` is the paper's moving frame X'Y'Z' on the back of the hand (x right, y down,
//!   z forward along the optical axis); `socket` is the paper's static frame XYZ fixed to the
//!   prosthesis socket (forearm); `world` is the simulated room (z up).
//! - Depth frames store raw Z16 counts (`0` = no depth) and the depth unit in metres.
//! - Point clouds store `f32` metres; a NaN coordinate means "no point".

pub mod camera;
pub mod control;
pub mod decision;
pub mod depth;
pub mod frames;
pub mod geometry;
pub mod hand;
pub mod perception;
pub mod point_cloud;
pub mod rng;
pub mod shapes;
pub mod stats;
pub mod time;

pub use camera::Intrinsics;
pub use depth::DepthFrame;
pub use geometry::{Isometry3, UnitVec3};
pub use point_cloud::{CloudLayout, PointCloud};
pub use time::Timestamp;
