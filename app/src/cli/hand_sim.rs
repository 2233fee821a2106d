//! `dorsal hand-sim`: the simulated Michelangelo hand behind the bridge's UDP protocol
//! (35-byte states sent to `host:state-port` at 100 Hz, 9-byte velocity commands taken on
//! `command-port`), as its own process, so the real UDP link is tested against it.
//!
//! `--sim-port P` opens the simulation-control socket (not part of the Michelangelo protocol: it
//! stands for physics, see `dorsal_drivers::hand::server`): the simulated world sets the object
//! between the fingers and the user's muscle activations there, and the EMG goes back in the
//! state datagrams. `--stop-on-stdin-eof` ends the process when its standard input closes, so a
//! parent that started it (`dorsal trial --link udp`) never leaves it running.

use std::io::Read;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use clap::Args;
use dorsal_drivers::hand::server::{HandSimServerConfig, run_hand_sim_server};

/// Bytes read from standard input at a time while waiting for its end (the content is ignored).
const STDIN_CHUNK: usize = 256;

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
    /// Port of the simulation-control socket (object width, muscle activations; 8053 by
    /// convention). None by default.
    #[arg(long)]
    pub sim_port: Option<u16>,
    /// Stop when standard input reaches its end (the parent closed it or died).
    #[arg(long)]
    pub stop_on_stdin_eof: bool,
}

/// Runs until the process is killed.
pub fn run(args: &HandSimArgs) -> Result<()> {
    let config = HandSimServerConfig {
        host: args.host,
        state_port: args.state_port,
        command_port: args.command_port,
        object_width_mm: args.object_width_mm,
        seed: args.seed,
        sim_port: args.sim_port,
        ..HandSimServerConfig::default()
    };
    eprintln!(
        "dorsal hand-sim: simulated Michelangelo hand; commands on udp/{}, states to {}:{} at {} Hz (Ctrl-C stops)",
        config.command_port, config.host, config.state_port, config.rate_hz
    );
    if let Some(p) = config.sim_port {
        eprintln!("dorsal hand-sim: simulation control on udp/{p}");
    }
    let stop = Arc::new(AtomicBool::new(false));
    if args.stop_on_stdin_eof {
        let stop = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("dorsal-hand-sim-stdin".into())
            .spawn(move || {
                let mut sink = [0u8; STDIN_CHUNK];
                let mut stdin = std::io::stdin();
                // Read until the end or an error; either means the parent is gone.
                while matches!(stdin.read(&mut sink), Ok(n) if n > 0) {}
                stop.store(true, Ordering::Release);
            })
            .context("cannot start the stdin watcher")?;
    }
    run_hand_sim_server(config, stop).context("hand simulator")
}
