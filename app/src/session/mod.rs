//! Recorded sessions as data (issue 6), independent of the GUI and the command line: record a
//! simulated session headless ([`record`]), read any depth recording ([`source`]: Dorsal MCAP,
//! RealSense `.bag` / `.db3`), re-run the recorded frames through the real pipeline, decision and
//! filters ([`replay`]), find the frames worth looking at ([`flags`]), add bookmarks to a file
//! ([`bookmarks`]) and export frames and time ranges ([`export`]).
//!
//! The recording format is `docs/recording-format.md`; the runtime side that writes it is
//! [`crate::runtime::recording`].

pub mod bookmarks;
pub mod export;
pub mod flags;
pub mod record;
pub mod replay;
pub mod source;


pub use flags::{Flag, FlagKind, FlagParams, find_flags};
pub use replay::{FrameComparison, FrameDecisions, ReplayParams, ReplayReport, replay};
pub use source::DepthSource;
