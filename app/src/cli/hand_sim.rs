//! `dorsal hand-sim`: the simulated Michelangelo hand behind the bridge's UDP protocol
//! (35-byte states sent to `host:state-port` at 100 Hz, 9-byte velocity commands taken on
//! `command-port`), as its own process, so the real UDP link is tested against it.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::Args;
use dorsal_drivers::hand::server::{HandSimServerConfig, run_hand_sim_server};

/// Options of `dorsal hand-sim`.
#[derive(Debug, Args)]
pub struct HandSimArgs {
    /// Port the hand states are sent to (the bridge's hand-data port).
    #[arg(long, default_value_t = 8052)]
    pub state_port: u16,
    /// Port the velocity commands are taken on (the bridge's command port).
    #[arg(long, default_value_t = 8051)]
    pub command_port: u16,
    /// Host the states are sent to.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: std::net::IpAddr,
    /// Width of an object between the fingers, millimetres (none by default).
    #[arg(long)]
    pub object_width_mm: Option<f32>,
    /// Seed of the simulated EMG noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs until the process is killed.
pub fn run(args: &HandSimArgs) -> Result<()> {
    let config = HandSimServerConfig {
        host: args.host,
        state_port: args.state_port,
        command_port: args.command_port,
        object_width_mm: args.object_width_mm,
        seed: args.seed,
        ..HandSimServerConfig::default()
    };
    eprintln!(
        "dorsal hand-sim: simulated Michelangelo hand; commands on udp/{}, states to {}:{} at {} Hz (Ctrl-C stops)",
        config.command_port, config.host, config.state_port, config.rate_hz
    );
    let stop = Arc::new(AtomicBool::new(false));
    run_hand_sim_server(config, stop).context("hand simulator")
}
