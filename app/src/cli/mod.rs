//! The headless subcommands of `dorsal`.

pub mod analyze;
pub mod args;
pub mod bench;
pub mod eval;
pub mod experiment;
pub mod fit;
pub mod hand_sim;
pub mod record;
pub mod render;
pub mod replay;
pub mod report;
pub mod scene;
pub mod sim_view;
pub mod summary;
pub mod sweep;
pub mod trial;
pub mod udp_hand;
pub mod view;
